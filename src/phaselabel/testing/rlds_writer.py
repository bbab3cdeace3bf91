"""Write synthetic episodes as Galaxea RLDS builds (TFDS ``tfrecord`` layout), for tests.

:func:`write_rlds` writes the layout that :mod:`phaselabel.datasets.rlds` reads (described there):
``dataset_info.json``, ``features.json`` as TFDS serialises a ``FeaturesDict``, and shards of
TFRecord-framed ``tf.train.Example`` records, one per episode, with JPEG camera images (drawn by
:func:`phaselabel.testing.render.render_frames`, or :func:`pattern_frames`) and PNG wrist depth.

Needs the ``rlds`` extra (``tfrecord``, ``crc32c``, ``protobuf``, Pillow); it is imported when a
build is written.
"""

from __future__ import annotations

import io
import re
import struct
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol, cast

import numpy as np
from numpy.typing import NDArray

from phaselabel._shared.arrays import FloatArray
from phaselabel._shared.atomic import atomic_write_bytes, atomic_write_json
from phaselabel.datasets.rlds import (
    ACTION_KEY,
    ACTION_LEFT_GRIPPER,
    ACTION_WIDTH,
    BASE_VELOCITY_KEY,
    CAMERA_FEATURES,
    FILE_PATH_KEY,
    FILENAME_TEMPLATE,
    GRIPPER_CLOSED_VALUE,
    GRIPPER_OPEN_VALUE,
    INSTRUCTION_KEY,
    INSTRUCTION_SEPARATOR,
    IS_FIRST_KEY,
    LEFT_ARM_Q_KEY,
    LEFT_GRIPPER_STATE_KEY,
    RIGHT_ARM_Q_KEY,
    RIGHT_GRIPPER_STATE_KEY,
    TORSO_KEY,
    RldsExtra,
    masked_crc,
    pil_image,
    rlds_extra,
    shard_filename,
    text_runs,
)
from phaselabel.datasets.synthetic import SyntheticEpisode
from phaselabel.episode import ARMS
from phaselabel.errors import ConfigError
from phaselabel.testing.render import render_frames

__all__ = ["FrameRenderer", "pattern_frames", "synthetic_instructions", "write_rlds"]

# Keys of the features the writer fills but the reader does not use.
_LEFT_QD = "steps/observation/joint_velocity_arm_left"
_RIGHT_QD = "steps/observation/joint_velocity_arm_right"
_LAST_ACTION = "steps/observation/last_action"
_DEPTH_LEFT = "steps/observation/depth_camera_wrist_left"
_DEPTH_RIGHT = "steps/observation/depth_camera_wrist_right"
_IS_LAST = "steps/is_last"
_SEGMENT = "steps/segment_idx"
_VARIANT = "steps/variant_idx"

_TFDS_NAME = re.compile(r"^[a-zA-Z]\w*$")
_VERSION = re.compile(r"^\d+\.\d+\.\d+$")
_TFDS = "tensorflow_datasets.core.features."


class FrameRenderer(Protocol):
    """Renders one camera of a synthetic episode: T (height, width, 3) uint8 RGB frames."""

    def __call__(
        self, item: SyntheticEpisode, camera: str, *, width: int, height: int
    ) -> Iterable[NDArray[np.uint8]]: ...


_CAMERA_INDEX = {"head": 0, "left_wrist": 1, "right_wrist": 2}
_JPEG_QUALITY = 90
_ZH_LABELS = {"approach": "靠近", "grasp": "抓取", "hold": "拿着", "release": "放下", "retract": "收回"}
_ZH_ARMS = {"left": "左臂", "right": "右臂"}


def pattern_frames(item: SyntheticEpisode, camera: str, *, width: int, height: int) -> Iterator[NDArray[np.uint8]]:
    """A deterministic test pattern per camera that changes with the frame index.

    Frame ``k`` of camera ``c`` (``head`` 0, ``left_wrist`` 1, ``right_wrist`` 2): red rises
    left to right (top to bottom for the left wrist, right to left for the right wrist),
    green rises top to bottom (left to right for the left wrist), blue is
    ``30 + (37 k + 67 c) mod 200`` everywhere, and a white bar ``max(2, width // 8)`` pixels
    wide starts at column ``4 k mod width``.

    Args:
        item: the synthetic episode (only its frame count is used).
        camera: ``head``, ``left_wrist`` or ``right_wrist``.
        width: image width, pixels.
        height: image height, pixels.

    Yields:
        T frames of shape (height, width, 3), uint8.
    """
    if camera not in _CAMERA_INDEX:
        raise ConfigError(f"unknown camera {camera!r}; choose one of {', '.join(_CAMERA_INDEX)}")
    c = _CAMERA_INDEX[camera]
    across = np.broadcast_to(np.linspace(0.0, 255.0, width)[None, :], (height, width))
    down = np.broadcast_to(np.linspace(0.0, 255.0, height)[:, None], (height, width))
    red, green = {0: (across, down), 1: (down, across), 2: (255.0 - across, down)}[c]
    base = np.stack([red, green, np.zeros((height, width))], axis=-1).round().astype(np.uint8)
    bar = max(2, width // 8)
    for k in range(item.episode.n_frames):
        frame = base.copy()
        frame[..., 2] = 30 + (37 * k + 67 * c) % 200
        x0 = (4 * k) % width
        frame[:, x0 : x0 + bar] = 255
        yield frame


def synthetic_instructions(item: SyntheticEpisode) -> list[str]:
    """Per-step Galaxea-style instructions ``high@low_zh@low_en`` for a synthetic episode.

    The high level is the episode's task; the low level names what each arm does at the
    step, from the ground-truth labels (e.g. ``left arm grasp the cup, right arm hold the box``;
    ``both arms idle`` when neither works), so the instruction changes exactly where an
    arm's ground-truth label changes.

    Returns:
        (T,) instruction strings.
    """
    episode = item.episode
    ts = episode.timestamps
    high = (episode.task or item.truth.scenario).replace(INSTRUCTION_SEPARATOR, " ")
    english: list[list[str]] = [[] for _ in range(episode.n_frames)]
    chinese: list[list[str]] = [[] for _ in range(episode.n_frames)]
    for arm in ARMS:
        for row in item.truth.labels.get(arm, ()):
            if row.label == "idle":
                continue
            target = (row.target or "object").replace(INSTRUCTION_SEPARATOR, " ")
            for k in np.flatnonzero((ts >= row.start_s) & (ts < row.end_s)):
                english[k].append(f"{arm} arm {row.label} the {target}")
                chinese[k].append(f"{_ZH_ARMS[arm]}{_ZH_LABELS.get(row.label, row.label)}{target}")
    sep = INSTRUCTION_SEPARATOR
    return [
        f"{high}{sep}{'，'.join(zh) or '双臂静止'}{sep}{', '.join(en) or 'both arms idle'}"
        for zh, en in zip(chinese, english, strict=True)
    ]


def _tensor_json(shape: Sequence[int], dtype: str, description: str, *, scalar: bool = False) -> dict[str, Any]:
    return {
        "pythonClassName": _TFDS + ("scalar.Scalar" if scalar else "tensor_feature.Tensor"),
        "tensor": {
            "shape": {"dimensions": [str(d) for d in shape]} if shape else {},
            "dtype": dtype,
            "encoding": "none",
        },
        "description": description,
    }


def _image_json(shape: Sequence[int], dtype: str, encoding_format: str, description: str) -> dict[str, Any]:
    return {
        "pythonClassName": _TFDS + "image_feature.Image",
        "image": {"shape": {"dimensions": [str(d) for d in shape]}, "dtype": dtype, "encodingFormat": encoding_format},
        "description": description,
    }


def _text_json(description: str) -> dict[str, Any]:
    return {"pythonClassName": _TFDS + "text_feature.Text", "text": {}, "description": description}


def _dict_json(features: Mapping[str, Any]) -> dict[str, Any]:
    return {"pythonClassName": _TFDS + "features_dict.FeaturesDict", "featuresDict": {"features": dict(features)}}


def _features_json(*, arm_width: int, torso_width: int, image_size: int) -> dict[str, Any]:
    """``features.json`` of a Galaxea RLDS build, in the form TFDS writes it."""
    rgb = (image_size, image_size, 3)
    depth = (image_size, image_size, 1)
    observation = {
        "base_velocity": _tensor_json([3], "float32", "Robot base velocity: forward m/s, lateral m/s, yaw rad/s."),
        "gripper_state_left": _tensor_json([1], "float32", "Left gripper state, 0 = closed and 100 = open."),
        "gripper_state_right": _tensor_json([1], "float32", "Right gripper state, 0 = closed and 100 = open."),
        "depth_camera_wrist_left": _image_json(depth, "uint16", "png", "Left wrist camera depth, mm."),
        "depth_camera_wrist_right": _image_json(depth, "uint16", "png", "Right wrist camera depth, mm."),
        "image_camera_head": _image_json(rgb, "uint8", "jpeg", "Head camera RGB."),
        "image_camera_wrist_left": _image_json(rgb, "uint8", "jpeg", "Left wrist camera RGB."),
        "image_camera_wrist_right": _image_json(rgb, "uint8", "jpeg", "Right wrist camera RGB."),
        "joint_position_arm_left": _tensor_json([arm_width], "float32", "Joint positions of the left arm."),
        "joint_position_arm_right": _tensor_json([arm_width], "float32", "Joint positions of the right arm."),
        "joint_position_torso": _tensor_json([torso_width], "float32", "Joint positions of the torso."),
        "joint_velocity_arm_left": _tensor_json([arm_width], "float32", "Joint velocities of the left arm."),
        "joint_velocity_arm_right": _tensor_json([arm_width], "float32", "Joint velocities of the right arm."),
        "last_action": _tensor_json([ACTION_WIDTH], "float32", "The previous step's action."),
    }
    steps = {
        "action": _tensor_json(
            [ACTION_WIDTH],
            "float32",
            "Left arm 6, left gripper 1, right arm 6, right gripper 1, torso 6, base 6.",
        ),
        "is_first": _tensor_json([], "bool", "True on the first step of the episode.", scalar=True),
        "is_last": _tensor_json([], "bool", "True on the last step of the episode.", scalar=True),
        "language_instruction": _text_json("Language instruction: high level@low level Chinese@low level English."),
        "observation": _dict_json(observation),
        "segment_idx": _tensor_json([], "int32", "Index of the segment in the episode.", scalar=True),
        "variant_idx": _tensor_json([], "int32", "Variant index.", scalar=True),
    }
    return _dict_json(
        {
            "episode_metadata": _dict_json({"file_path": _text_json("Path to the original data file.")}),
            "steps": {
                "pythonClassName": _TFDS + "dataset_feature.Dataset",
                "sequence": {"feature": _dict_json(steps), "length": "-1"},
            },
        }
    )


def _encode_image(image_module: Any, array: NDArray[Any], encoding_format: str) -> bytes:
    buffer = io.BytesIO()
    image = image_module.fromarray(array)
    if encoding_format == "JPEG":
        image.save(buffer, format="JPEG", quality=_JPEG_QUALITY)
    else:
        image.save(buffer, format="PNG")
    return buffer.getvalue()


def _rendered(renderer: FrameRenderer, item: SyntheticEpisode, camera: str, size: int) -> list[NDArray[np.uint8]]:
    frames: list[NDArray[np.uint8]] = []
    for frame in renderer(item, camera, width=size, height=size):
        if len(frames) == item.episode.n_frames:
            break
        array = np.asarray(frame)
        if array.shape != (size, size, 3) or array.dtype != np.uint8:
            raise ConfigError(
                f"renderer gave a {array.dtype} frame of shape {array.shape} for camera {camera!r}, "
                f"expected uint8 ({size}, {size}, 3)"
            )
        frames.append(array)
    if len(frames) != item.episode.n_frames:
        raise ConfigError(
            f"renderer gave {len(frames)} frames for camera {camera!r} of episode {item.episode.episode_id!r}, "
            f"expected {item.episode.n_frames}"
        )
    return frames


def _depth_frames(n_frames: int, size: int, side: int) -> Iterator[NDArray[np.uint16]]:
    rows = np.broadcast_to(np.linspace(300.0, 900.0, size)[:, None], (size, size))
    for k in range(n_frames):
        yield (rows + 5.0 * ((k + 25 * side) % 50)).round().astype(np.uint16)


def _next_step(a: FloatArray) -> FloatArray:
    return np.concatenate([a[1:], a[-1:]], axis=0)


def _pad(a: FloatArray, width: int) -> FloatArray:
    return np.concatenate([a, np.zeros((a.shape[0], width - a.shape[1]))], axis=1)


def _episode_example(
    extra: RldsExtra,
    image_module: Any,
    item: SyntheticEpisode,
    instructions: Sequence[str],
    renderer: FrameRenderer,
    image_size: int,
    torso_width: int,
) -> bytes:
    """One episode serialised as TFDS does: one tf.train.Example, step features flattened."""
    episode = item.episode
    steps = episode.n_frames
    eid = episode.episode_id
    arms = {}
    for arm in ARMS:
        q, g = episode.arm_q(arm), episode.gripper(arm)
        if q is None or q.shape[1] != ACTION_LEFT_GRIPPER:
            raise ConfigError(f"episode {eid!r}: {arm}_arm_q must have {ACTION_LEFT_GRIPPER} joints for the layout")
        if g is None:
            raise ConfigError(f"episode {eid!r}: {arm}_gripper is needed for the action")
        state = episode.left_gripper_state if arm == "left" else episode.right_gripper_state
        arms[arm] = (q, g, GRIPPER_OPEN_VALUE * g if state is None else state)
    torso = episode.torso if episode.torso is not None else np.zeros((steps, torso_width))
    if torso.shape[1] != torso_width:
        raise ConfigError(f"episode {eid!r}: torso has {torso.shape[1]} joints, the first episode {torso_width}")
    base = episode.base_velocity if episode.base_velocity is not None else np.zeros((steps, 3))
    torso_velocity = np.gradient(torso, axis=0) * episode.fps if steps > 1 else np.zeros_like(torso)
    span = GRIPPER_OPEN_VALUE - GRIPPER_CLOSED_VALUE
    action = np.concatenate(
        [
            _next_step(arms["left"][0]),
            (GRIPPER_CLOSED_VALUE + span * arms["left"][1])[:, None],
            _next_step(arms["right"][0]),
            (GRIPPER_CLOSED_VALUE + span * arms["right"][1])[:, None],
            _pad(torso_velocity, 6),
            _pad(base, 6),
        ],
        axis=1,
    )
    last_action = np.concatenate([np.zeros((1, ACTION_WIDTH)), action[:-1]], axis=0)
    segment = np.zeros(steps, dtype=np.int64)
    for number, (start, end) in enumerate(text_runs(instructions)):
        segment[start:end] = number
    floats: dict[str, FloatArray] = {
        ACTION_KEY: action,
        BASE_VELOCITY_KEY: base,
        LEFT_GRIPPER_STATE_KEY: arms["left"][2],
        RIGHT_GRIPPER_STATE_KEY: arms["right"][2],
        LEFT_ARM_Q_KEY: arms["left"][0],
        RIGHT_ARM_Q_KEY: arms["right"][0],
        TORSO_KEY: torso,
        _LEFT_QD: np.gradient(arms["left"][0], axis=0) * episode.fps,
        _RIGHT_QD: np.gradient(arms["right"][0], axis=0) * episode.fps,
        _LAST_ACTION: last_action,
    }
    ints: dict[str, NDArray[np.int64]] = {
        IS_FIRST_KEY: (np.arange(steps) == 0).astype(np.int64),
        _IS_LAST: (np.arange(steps) == steps - 1).astype(np.int64),
        _SEGMENT: segment,
        _VARIANT: np.zeros(steps, dtype=np.int64),
    }
    texts: dict[str, list[bytes]] = {
        INSTRUCTION_KEY: [text.encode("utf-8") for text in instructions],
        FILE_PATH_KEY: [f"synthetic/{eid}".encode()],
    }
    for camera, key in CAMERA_FEATURES.items():
        texts[key] = [_encode_image(image_module, f, "JPEG") for f in _rendered(renderer, item, camera, image_size)]
    for side, key in enumerate((_DEPTH_LEFT, _DEPTH_RIGHT)):
        texts[key] = [_encode_image(image_module, d, "PNG") for d in _depth_frames(steps, image_size, side)]
    example = extra.example_pb2.Example()
    feature_map = example.features.feature
    for key, values in floats.items():
        feature_map[key].float_list.value.extend(np.asarray(values, dtype=np.float32).ravel().tolist())
    for key, ivalues in ints.items():
        feature_map[key].int64_list.value.extend(ivalues.ravel().tolist())
    for key, blobs in texts.items():
        feature_map[key].bytes_list.value.extend(blobs)
    return cast(bytes, example.SerializeToString())


def _framed(extra: RldsExtra, payload: bytes) -> bytes:
    """One TFRecord: length, masked CRC of the length, payload, masked CRC of the payload."""
    length = struct.pack("<Q", len(payload))
    return (
        length + struct.pack("<I", masked_crc(extra, length)) + payload + struct.pack("<I", masked_crc(extra, payload))
    )


def write_rlds(
    items: Sequence[SyntheticEpisode],
    root: str | Path,
    *,
    name: str = "galaxea_synthetic",
    version: str = "1.0.0",
    image_size: int = 64,
    shards: int = 1,
    instructions: Sequence[Sequence[str]] | None = None,
    renderer: FrameRenderer | None = None,
) -> Path:
    """Write synthetic episodes as a Galaxea RLDS build in the TFDS layout (for tests).

    Writes ``root/name/version/`` with ``dataset_info.json``, ``features.json`` (the
    Galaxea FeaturesDict as TFDS serialises it) and ``shards`` shards named
    ``{name}-train.tfrecord-{i:05d}-of-{shards:05d}`` holding contiguous runs of the
    episodes, one ``tf.train.Example`` per episode, with JPEG camera images and PNG
    (uint16, mm) wrist depth of ``image_size`` × ``image_size`` pixels. Gripper commands
    are written as ``action[6]``/``action[13]`` = 100 × the normalised command, arm action
    entries are the next step's joint positions, and the torso and base action entries are
    the torso joint velocities and the base velocity, zero-padded to 6.

    Args:
        items: synthetic episodes (6 joints per arm, as on the R1 Lite).
        root: folder to write the build under.
        name: TFDS dataset name (letters, digits, underscores; starts with a letter).
        version: ``MAJOR.MINOR.PATCH``.
        image_size: image side, pixels (>= 16).
        shards: number of shard files (1 … ``len(items)``).
        instructions: per episode, (T,) ``high@low_zh@low_en`` texts; default
            :func:`synthetic_instructions`.
        renderer: camera images; default :func:`phaselabel.testing.render.render_frames`
            (:func:`pattern_frames` is a plainer, faster one).

    Returns:
        The version folder.

    Raises:
        ConfigError: an argument is out of range or an episode lacks a stream the layout needs.
        MissingExtraError: the ``rlds`` extra is not installed.
    """
    items = list(items)
    if not items:
        raise ConfigError("write_rlds needs at least one episode")
    if not _TFDS_NAME.match(name):
        raise ConfigError(f"write_rlds name must be a TFDS dataset name ([a-zA-Z][a-zA-Z0-9_]*), got {name!r}")
    if not _VERSION.match(version):
        raise ConfigError(f"write_rlds version must look like 1.0.0, got {version!r}")
    if isinstance(image_size, bool) or not isinstance(image_size, int) or image_size < 16:
        raise ConfigError(f"write_rlds image_size must be an integer >= 16 pixels, got {image_size!r}")
    if isinstance(shards, bool) or not isinstance(shards, int) or not 1 <= shards <= len(items):
        raise ConfigError(f"write_rlds shards must be an integer in 1 … {len(items)} (the episodes), got {shards!r}")
    if instructions is not None and len(instructions) != len(items):
        raise ConfigError(f"write_rlds got {len(instructions)} instruction lists for {len(items)} episodes")
    texts = [list(t) for t in instructions] if instructions is not None else [synthetic_instructions(i) for i in items]
    for item, text in zip(items, texts, strict=True):
        if len(text) != item.episode.n_frames:
            raise ConfigError(
                f"episode {item.episode.episode_id!r}: {len(text)} instructions for {item.episode.n_frames} steps"
            )
    extra = rlds_extra()
    image_module = pil_image()
    render = renderer or render_frames
    first_torso = items[0].episode.torso
    torso_width = 4 if first_torso is None else int(first_torso.shape[1])
    if torso_width > 6:
        raise ConfigError(f"write_rlds: the torso has {torso_width} joints; the action layout holds 6")
    folder = Path(root) / name / version
    groups = np.array_split(np.arange(len(items)), shards)
    total_bytes = 0
    for shard_index, group in enumerate(groups):
        records = bytearray()
        for i in group:
            payload = _episode_example(extra, image_module, items[i], texts[i], render, image_size, torso_width)
            total_bytes += len(payload)
            records += _framed(extra, payload)
        filename = shard_filename(
            FILENAME_TEMPLATE,
            dataset=name,
            split="train",
            file_format="tfrecord",
            shard_index=shard_index,
            num_shards=shards,
        )
        atomic_write_bytes(folder / filename, bytes(records))
    atomic_write_json(
        folder / "features.json", _features_json(arm_width=6, torso_width=torso_width, image_size=image_size)
    )
    atomic_write_json(
        folder / "dataset_info.json",
        {
            "citation": "",
            "description": "Synthetic episodes in the layout of the Galaxea Open-World Dataset (RLDS), "
            "written by phaselabel for tests.",
            "fileFormat": "tfrecord",
            "moduleName": "phaselabel.testing.rlds_writer",
            "name": name,
            "releaseNotes": {version: "Synthetic build written by phaselabel.testing.rlds_writer.write_rlds."},
            "splits": [
                {
                    "filepathTemplate": FILENAME_TEMPLATE,
                    "name": "train",
                    "numBytes": str(total_bytes),
                    "shardLengths": [str(len(group)) for group in groups],
                }
            ],
            "version": version,
        },
    )
    return folder
