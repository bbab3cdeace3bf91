"""Galaxea Open-World RLDS builds: TFDS ``tfrecord`` shards read without TensorFlow (design §1, §6).

An RLDS dataset is a TensorFlow Datasets (TFDS) build. Its *version folder*
(``NAME/1.0.0/``) holds:

* ``dataset_info.json``: ``name``, ``version``, ``fileFormat`` (``tfrecord``) and
  ``splits[]``, each with ``name``, ``shardLengths`` (episodes per shard, as
  strings) and ``filepathTemplate`` (default ``{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}``,
  so shards are named ``NAME-train.tfrecord-00000-of-00002``; at least five digits).
* ``features.json``: the ``FeaturesDict`` as TFDS serialises it: nested
  ``featuresDict.features``; the ``steps`` entry is a ``Dataset`` (``sequence.feature``,
  ``length`` ``"-1"``); leaves are ``tensor`` (``shape.dimensions``, ``dtype``),
  ``image`` (``shape``, ``dtype``, ``encodingFormat``) or ``text``.
* the shards: TFRecord files (per record: little-endian uint64 length, masked
  CRC-32C of the length, the payload, masked CRC-32C of the payload). Each
  record is one episode serialised as one ``tf.train.Example`` whose keys are
  the feature paths joined with ``/`` (``steps/observation/image_camera_head``,
  ``episode_metadata/file_path``). A step feature of per-step shape ``S`` is one
  flat list of ``T × prod(S)`` values: floats (float64 stored as float32) in a
  ``float_list``, integers and booleans in an ``int64_list``, text and encoded
  images (one JPEG/PNG per step) in a ``bytes_list``.

Galaxea steps hold ``observation/{base_velocity (3), gripper_state_left/right (1),
image_camera_head, image_camera_wrist_left/right, depth_camera_wrist_left/right,
joint_position_arm_left/right (6), joint_velocity_arm_left/right, joint_position_torso (4),
last_action (26)}``, ``action`` (26 = left arm 6, left gripper 1, right arm 6, right
gripper 1, torso 6, base 6), ``language_instruction`` (``high@low_zh@low_en``),
``segment_idx``, ``variant_idx``, ``is_first``, ``is_last``. There are no
end-effector poses: each arm's activity signal is its joint positions.

Mapping to :class:`~phaselabel.episode.Episode`: ``left_arm_q``/``right_arm_q`` from the
joint positions; ``left_gripper``/``right_gripper`` from ``action[6]`` and ``action[13]``
(commands) normalised with :data:`GRIPPER_CLOSED_VALUE` … :data:`GRIPPER_OPEN_VALUE`
(0 … 100, *unsure*: the dataset card documents it for the gripper state only);
the measured ``gripper_state_*`` as the raw state; ``base_velocity`` from
``observation/base_velocity``; ``torso`` from ``joint_position_torso``; timestamps
``arange(T) / fps`` with ``fps`` = :data:`DEFAULT_FPS` unless given; the task is the
high-level part of the first instruction; reference annotations are the runs of
equal ``language_instruction`` (level ``subtask``, English text) and the runs of
its high-level part (level ``task``); cameras ``head``, ``left_wrist`` and
``right_wrist`` decode only the requested steps.

The shards are read with the ``tfrecord`` package's ``example_pb2`` (protobuf) and
this module's own record framing: ``tfrecord.reader.tfrecord_iterator`` neither
checks the CRCs nor reports record offsets, which the lazy index needs.
:func:`phaselabel.testing.rlds_writer.write_rlds` writes small builds of the same layout
from synthetic episodes, for tests.
"""

from __future__ import annotations

import importlib
import io
import json
import logging
import math
import struct
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np
from numpy.typing import NDArray

from phaselabel._shared.arrays import FloatArray
from phaselabel._shared.runs import value_runs
from phaselabel.config import EpisodeConfig
from phaselabel.datasets.base import EpisodeSource
from phaselabel.episode import Episode, ReferenceAnnotation
from phaselabel.errors import ConfigError, DatasetError, MissingExtraError

__all__ = [
    "ACTION_KEY",
    "ACTION_LEFT_GRIPPER",
    "ACTION_RIGHT_GRIPPER",
    "ACTION_WIDTH",
    "BASE_VELOCITY_KEY",
    "CAMERA_FEATURES",
    "DEFAULT_FPS",
    "FILENAME_TEMPLATE",
    "FILE_PATH_KEY",
    "GRIPPER_CLOSED_VALUE",
    "GRIPPER_OPEN_VALUE",
    "INSTRUCTION_KEY",
    "INSTRUCTION_SEPARATOR",
    "IS_FIRST_KEY",
    "LEFT_ARM_Q_KEY",
    "LEFT_GRIPPER_STATE_KEY",
    "RIGHT_ARM_Q_KEY",
    "RIGHT_GRIPPER_STATE_KEY",
    "TORSO_KEY",
    "EncodedFrames",
    "FeatureSpec",
    "RldsDataset",
    "RldsExtra",
    "instruction_references",
    "masked_crc",
    "open_rlds",
    "parse_features",
    "pil_image",
    "rlds_extra",
    "shard_filename",
    "split_instruction",
    "text_runs",
]

log = logging.getLogger(__name__)


DEFAULT_FPS = 15.0
"""Frame rate of the Galaxea recordings, Hz (RLDS stores no timestamps)."""

GRIPPER_CLOSED_VALUE = 0.0
"""Raw gripper command meaning fully closed (*unsure*; the card documents 0 = closed for the state)."""

GRIPPER_OPEN_VALUE = 100.0
"""Raw gripper command meaning fully open (*unsure*; the card documents 100 = open for the state)."""

ACTION_WIDTH = 26
"""Entries of the Galaxea ``action``: left arm 6, left gripper 1, right arm 6, right gripper 1, torso 6, base 6."""

ACTION_LEFT_GRIPPER = 6
"""Column of the left gripper command in ``action``."""

ACTION_RIGHT_GRIPPER = 13
"""Column of the right gripper command in ``action``."""

FILENAME_TEMPLATE = "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}"
"""TFDS's default shard file name template (used when a split names none)."""

CAMERA_FEATURES: Mapping[str, str] = {
    "head": "steps/observation/image_camera_head",
    "left_wrist": "steps/observation/image_camera_wrist_left",
    "right_wrist": "steps/observation/image_camera_wrist_right",
}
"""Episode camera name to the flat RLDS feature key of its encoded per-step images."""

INSTRUCTION_SEPARATOR = "@"
"""Separator of the parts of a Galaxea ``language_instruction``: ``high@low_zh@low_en``."""

# Flat tf.train.Example keys of the Galaxea features this reader uses (the writer of test builds shares them).
LEFT_ARM_Q_KEY = "steps/observation/joint_position_arm_left"
"""Left arm joint positions, (T, 6)."""
RIGHT_ARM_Q_KEY = "steps/observation/joint_position_arm_right"
"""Right arm joint positions, (T, 6)."""
LEFT_GRIPPER_STATE_KEY = "steps/observation/gripper_state_left"
"""Measured left gripper, (T, 1), 0 = closed … 100 = open."""
RIGHT_GRIPPER_STATE_KEY = "steps/observation/gripper_state_right"
"""Measured right gripper, (T, 1), 0 = closed … 100 = open."""
BASE_VELOCITY_KEY = "steps/observation/base_velocity"
"""Base velocity, (T, 3): forward m/s, lateral m/s, yaw rad/s."""
TORSO_KEY = "steps/observation/joint_position_torso"
"""Torso joint positions, (T, 4)."""
ACTION_KEY = "steps/action"
"""The action, (T, :data:`ACTION_WIDTH`)."""
INSTRUCTION_KEY = "steps/language_instruction"
"""Per-step ``high@low_zh@low_en`` instruction text."""
IS_FIRST_KEY = "steps/is_first"
"""True on the episode's first step (counts the steps)."""
FILE_PATH_KEY = "episode_metadata/file_path"
"""The recording the episode came from."""
_REQUIRED = (LEFT_ARM_Q_KEY, RIGHT_ARM_Q_KEY, ACTION_KEY)

_HEADER_BYTES = 12  # uint64 length + uint32 masked CRC of the length
_FOOTER_BYTES = 4  # uint32 masked CRC of the payload
_CRC_MASK_DELTA = 0xA282EAD8

Storage = Literal["float_list", "int64_list", "bytes_list"]


# ---------------------------------------------------------------- optional dependencies
@dataclass(frozen=True)
class RldsExtra:
    """The pieces of the ``rlds`` extra: the Example proto module and CRC-32C."""

    example_pb2: Any
    crc32c: Callable[[bytes], int]
    decode_error: type[Exception]


def rlds_extra() -> RldsExtra:
    """Import ``tfrecord`` (its ``example_pb2``), ``crc32c`` and ``protobuf``, or raise :class:`MissingExtraError`."""
    try:
        example_pb2 = importlib.import_module("tfrecord.example_pb2")
        crc_module = importlib.import_module("crc32c")
        message = importlib.import_module("google.protobuf.message")
    except ImportError as exc:
        top = (exc.name or "tfrecord").split(".")[0]
        raise MissingExtraError({"google": "protobuf"}.get(top, top), "rlds") from exc
    return RldsExtra(
        example_pb2=example_pb2,
        crc32c=cast(Callable[[bytes], int], crc_module.crc32c),
        decode_error=cast(type[Exception], message.DecodeError),
    )


def pil_image() -> Any:
    """The ``PIL.Image`` module, or :class:`MissingExtraError`."""
    try:
        return importlib.import_module("PIL.Image")
    except ImportError as exc:
        raise MissingExtraError("PIL", "rlds") from exc


def masked_crc(extra: RldsExtra, data: bytes) -> int:
    """TFRecord's masked CRC-32C of ``data``."""
    crc = extra.crc32c(data)
    return (((crc >> 15) | (crc << 17)) + _CRC_MASK_DELTA) & 0xFFFFFFFF


# ---------------------------------------------------------------- features.json
@dataclass(frozen=True, kw_only=True)
class FeatureSpec:
    """One leaf of a TFDS ``FeaturesDict``, under its flat ``/``-joined key.

    Attributes:
        key: flat feature key, e.g. ``steps/observation/joint_position_arm_left``.
        kind: ``tensor`` (Tensor, Scalar, ClassLabel), ``image``, ``text``, or
            ``unsupported`` (a feature this reader cannot use, e.g. a nested sequence).
        dtype: declared dtype (``float32``, ``int64``, ``bool``, ``uint8``, ``string``, …).
        shape: declared shape of one element (per step for step features); ``None`` is unknown.
        encoding_format: image encoding (``jpeg``, ``png``) or ``None``.
        encoding: tensor encoding (``none``, ``bytes``, ``zlib``) or ``None``.
        per_step: whether the feature lies inside the ``steps`` sequence.
    """

    key: str
    kind: Literal["tensor", "image", "text", "unsupported"]
    dtype: str
    shape: tuple[int | None, ...] = ()
    encoding_format: str | None = None
    encoding: str | None = None
    per_step: bool = False

    @property
    def storage(self) -> Storage:
        """Which ``tf.train.Feature`` list TFDS stores this feature in."""
        if self.kind in ("image", "text") or self.dtype == "string" or self.encoding in ("bytes", "zlib"):
            return "bytes_list"
        if self.dtype.startswith(("float", "bfloat")):
            return "float_list"
        return "int64_list"

    @property
    def size(self) -> int | None:
        """Values per element (``prod(shape)``), or ``None`` when a dimension is unknown."""
        if any(d is None for d in self.shape):
            return None
        return math.prod(cast(tuple[int, ...], self.shape))


def parse_features(doc: Mapping[str, Any], *, dataset: str = "features.json") -> dict[str, FeatureSpec]:
    """Flatten a TFDS ``features.json`` document to its leaves.

    Args:
        doc: the parsed JSON (a ``FeaturesDict`` with ``featuresDict.features``).
        dataset: name used in error messages.

    Returns:
        Flat key (``steps/observation/image_camera_head``) to :class:`FeatureSpec`.

    Raises:
        DatasetError: the document is not a TFDS ``FeaturesDict``.
    """
    if not isinstance(doc, Mapping) or "featuresDict" not in doc:
        raise DatasetError(
            "is not a TFDS FeaturesDict (no top-level 'featuresDict' entry)",
            dataset=dataset,
            field="features.json",
            fix="rebuild the dataset with tensorflow_datasets >= 4.6, which writes features.json in this form",
        )
    out: dict[str, FeatureSpec] = {}
    _walk_features(doc, "", False, out, dataset)
    return out


def _walk_features(node: Any, prefix: str, per_step: bool, out: dict[str, FeatureSpec], dataset: str) -> None:
    if not isinstance(node, Mapping):
        raise DatasetError(f"entry {prefix!r} is not an object", dataset=dataset, field="features.json")
    if "featuresDict" in node:
        children = node["featuresDict"].get("features", {}) if isinstance(node["featuresDict"], Mapping) else None
        if not isinstance(children, Mapping):
            raise DatasetError(f"entry {prefix!r} has no 'features' object", dataset=dataset, field="features.json")
        for name, child in children.items():
            _walk_features(child, f"{prefix}/{name}" if prefix else str(name), per_step, out, dataset)
    elif "sequence" in node:
        inner = node["sequence"].get("feature") if isinstance(node["sequence"], Mapping) else None
        if per_step:  # a sequence inside the steps is ragged; this reader does not need one
            out[prefix] = FeatureSpec(key=prefix, kind="unsupported", dtype="", per_step=True)
        else:
            _walk_features(inner, prefix, True, out, dataset)
    elif "tensor" in node:
        spec = node["tensor"]
        out[prefix] = FeatureSpec(
            key=prefix,
            kind="tensor",
            dtype=str(spec.get("dtype", "")),
            shape=_dimensions(spec.get("shape"), prefix, dataset),
            encoding=spec.get("encoding"),
            per_step=per_step,
        )
    elif "image" in node:
        spec = node["image"]
        out[prefix] = FeatureSpec(
            key=prefix,
            kind="image",
            dtype=str(spec.get("dtype", "uint8")),
            shape=_dimensions(spec.get("shape"), prefix, dataset),
            encoding_format=spec.get("encodingFormat"),
            per_step=per_step,
        )
    elif "text" in node:
        out[prefix] = FeatureSpec(key=prefix, kind="text", dtype="string", per_step=per_step)
    elif "classLabel" in node:
        out[prefix] = FeatureSpec(key=prefix, kind="tensor", dtype="int64", per_step=per_step)
    else:
        out[prefix] = FeatureSpec(key=prefix, kind="unsupported", dtype="", per_step=per_step)


def _dimensions(shape: Any, key: str, dataset: str) -> tuple[int | None, ...]:
    if shape is None:
        return ()
    try:
        dims = [int(d) for d in shape.get("dimensions", [])]
    except (AttributeError, TypeError, ValueError):
        raise DatasetError(
            f"entry {key!r} has a malformed shape {shape!r}", dataset=dataset, field="features.json"
        ) from None
    return tuple(None if d < 0 else d for d in dims)


# ---------------------------------------------------------------- shards
def shard_filename(
    template: str, *, dataset: str, split: str, file_format: str, shard_index: int, num_shards: int
) -> str:
    """Fill a TFDS ``filepathTemplate`` (``{DATASET}``, ``{SPLIT}``, ``{FILEFORMAT}``, ``{SHARD_X_OF_Y}``, …).

    Shard numbers have at least five digits, more when ``num_shards`` needs them (as TFDS writes them).
    """
    digits = max(5, len(str(num_shards)))
    return (
        template.replace("{DATASET}", dataset)
        .replace("{SPLIT}", split)
        .replace("{FILEFORMAT}", file_format)
        .replace("{SHARD_X_OF_Y}", f"{shard_index:0{digits}d}-of-{num_shards:0{digits}d}")
        .replace("{SHARD_INDEX}", f"{shard_index:0{digits}d}")
        .replace("{NUM_SHARDS}", f"{num_shards:0{digits}d}")
    )


@dataclass
class _Shard:
    """One shard file; ``offsets`` (byte offset of every record) is filled on first use."""

    path: Path
    declared: int | None
    offsets: list[int] | None = None


# ---------------------------------------------------------------- language
def split_instruction(text: str) -> tuple[str, str, str]:
    """Split a Galaxea ``language_instruction`` ``high@low_zh@low_en`` into its three parts.

    Text with more than two ``@`` keeps the first part as the high level and the last as
    the English low level; two parts are read as ``high@low_en``; one part is the high level.

    Returns:
        ``(high, low_zh, low_en)``, each stripped; missing parts are ``""``.
    """
    parts = text.split(INSTRUCTION_SEPARATOR)
    if len(parts) >= 3:
        return parts[0].strip(), INSTRUCTION_SEPARATOR.join(parts[1:-1]).strip(), parts[-1].strip()
    if len(parts) == 2:
        return parts[0].strip(), "", parts[1].strip()
    return text.strip(), "", ""


def text_runs(values: Sequence[str]) -> list[tuple[int, int]]:
    """Maximal runs ``[start, end)`` of equal consecutive texts."""
    starts, ends = value_runs(np.fromiter(values, dtype=object, count=len(values)))
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def instruction_references(instructions: Sequence[str], fps: float) -> tuple[str, tuple[ReferenceAnnotation, ...]]:
    """Task text and reference annotations from per-step ``high@low_zh@low_en`` instructions.

    Args:
        instructions: (T,) per-step instruction text.
        fps: frame rate, Hz; step ``k`` is at ``k / fps`` seconds.

    Returns:
        The high-level part of the first step that has one (``""`` if none), and the
        annotations sorted by start: one ``level="subtask"`` per run of equal instructions
        (English low-level text; runs without one are left out) and one ``level="task"``
        per run of equal high-level parts. Intervals are ``[start / fps, end / fps)``.
    """
    parts = [split_instruction(text) for text in instructions]
    highs = [p[0] for p in parts]
    refs: list[ReferenceAnnotation] = []
    for start, end in text_runs(instructions):
        low_en = parts[start][2]
        if low_en:
            refs.append(ReferenceAnnotation(start_s=start / fps, end_s=end / fps, text=low_en, level="subtask"))
    for start, end in text_runs(highs):
        high = highs[start]
        if high:
            refs.append(ReferenceAnnotation(start_s=start / fps, end_s=end / fps, text=high, level="task"))
    task = next((h for h in highs if h), "")
    return task, tuple(sorted(refs, key=lambda r: (r.start_s, r.level)))


# ---------------------------------------------------------------- frames
class EncodedFrames:
    """Lazy frames of one camera: the per-step encoded images (JPEG/PNG) of one episode.

    Only the requested steps are decoded (with Pillow). Implements
    :class:`phaselabel.episode.FrameSource`.

    Args:
        images: (T,) encoded image bytes, one per step.
        fps: frame rate, Hz; step ``k`` is at ``k / fps`` seconds.
        dataset: dataset name for error messages.
        episode: episode index or id for error messages.
        field: feature key for error messages.
    """

    def __init__(self, images: Sequence[bytes], *, fps: float, dataset: str, episode: int | str, field: str) -> None:
        self._images = images
        self._fps = float(fps)
        self._dataset = dataset
        self._episode = episode
        self._field = field

    @property
    def n_frames(self) -> int:
        """Number of steps ``T``."""
        return len(self._images)

    def step_at(self, time_s: float) -> int:
        """The step nearest to ``time_s`` seconds.

        Raises:
            DatasetError: no step lies within half a frame of ``time_s``.
        """
        position = float(time_s) * self._fps
        step = round(position) if math.isfinite(position) else -1
        if not (0 <= step < len(self._images)) or abs(position - step) > 0.5 + 1e-6:
            raise DatasetError(
                f"no frame within half a frame of t = {time_s!r} s (the episode has {len(self._images)} frames "
                f"at {self._fps:g} fps, 0 … {(len(self._images) - 1) / self._fps:.3f} s)",
                dataset=self._dataset,
                episode=self._episode,
                field=self._field,
            )
        return step

    def decode(self, step: int) -> NDArray[np.uint8]:
        """Decode step ``step`` to an (H, W, 3) uint8 RGB image.

        Raises:
            DatasetError: the bytes are not a decodable image.
        """
        image_module = pil_image()
        data = self._images[step]
        try:
            with image_module.open(io.BytesIO(data)) as image:
                image.load()
                rgb = np.array(image.convert("RGB"), dtype=np.uint8)
        except (OSError, ValueError, SyntaxError, image_module.DecompressionBombError) as exc:
            raise DatasetError(
                f"step {step}: {len(data)} bytes are not a decodable image ({type(exc).__name__}: {exc})",
                dataset=self._dataset,
                episode=self._episode,
                field=self._field,
            ) from None
        return rgb

    def frames_at(self, times_s: Sequence[float]) -> list[NDArray[np.uint8]]:
        """Return one (H, W, 3) uint8 RGB image per requested time (the nearest step within half a frame)."""
        return [self.decode(self.step_at(t)) for t in times_s]


# ---------------------------------------------------------------- the dataset
class RldsDataset(EpisodeSource):
    """A Galaxea RLDS (TFDS ``tfrecord``) build: episodes in shard order. Use :func:`open_rlds`.

    The index is built lazily: shard sizes come from ``dataset_info.json`` where it lists
    them, and a shard's record offsets are found on its first use by reading only the
    record headers (no payload is decoded).

    Attributes:
        name: the version folder, as used in messages.
        root: the version folder.
        dataset_name: ``name`` from ``dataset_info.json``.
        version: ``version`` from ``dataset_info.json``.
        split: the split read.
        features: flat feature key to :class:`FeatureSpec`, from ``features.json``.
        fps: frame rate assigned to the steps, Hz.
        gripper_closed_value: raw gripper command meaning closed.
        gripper_open_value: raw gripper command meaning open.
    """

    def __init__(
        self,
        root: Path,
        *,
        info: Mapping[str, Any],
        features: Mapping[str, FeatureSpec],
        shards: Sequence[_Shard],
        split: str,
        fps: float,
        config: EpisodeConfig,
        gripper_closed_value: float,
        gripper_open_value: float,
    ) -> None:
        self.root = root
        self.name = str(root)
        self.dataset_name = str(info.get("name", root.parent.name))
        self.version = str(info.get("version", root.name))
        self.split = split
        self.features = dict(features)
        self.fps = fps
        self.config = config
        self.gripper_closed_value = gripper_closed_value
        self.gripper_open_value = gripper_open_value
        self._shards = list(shards)
        self._extra = rlds_extra()

    # ------------------------------------------------------------ index
    def __len__(self) -> int:
        return sum(self._counts())

    def indices(self) -> list[int]:
        """Episode indices ``0 … N-1`` in shard order."""
        return list(range(len(self)))

    def _counts(self) -> list[int]:
        """Episodes per shard: declared in ``dataset_info.json`` or found by scanning the record headers."""
        counts: list[int] = []
        for shard in self._shards:
            if shard.offsets is not None:
                counts.append(len(shard.offsets))
            elif shard.declared is not None:
                counts.append(shard.declared)
            else:
                counts.append(len(self._scan(shard, sum(counts))))
        return counts

    def _locate(self, index: int) -> tuple[_Shard, int]:
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
            raise DatasetError(f"episode index must be an integer, got {index!r}", dataset=self.name)
        counts = self._counts()
        total = sum(counts)
        if not 0 <= index < total:
            raise DatasetError(
                f"no such episode (the split {self.split!r} has {total}: 0 … {total - 1})",
                dataset=self.name,
                episode=int(index),
            )
        first = 0
        for shard, count in zip(self._shards, counts, strict=True):
            if index < first + count:
                self._scan(shard, first)  # raises unless the shard holds exactly ``count`` records
                return shard, int(index) - first
            first += count
        raise AssertionError("unreachable: index checked against the total")  # pragma: no cover

    def _scan(self, shard: _Shard, first_index: int) -> list[int]:
        """Byte offsets of the records of ``shard``, read once from the record headers."""
        if shard.offsets is not None:
            return shard.offsets
        try:
            size = shard.path.stat().st_size
            fh = shard.path.open("rb")
        except OSError as exc:
            raise DatasetError(f"cannot read the shard: {exc}", dataset=self.name, field=shard.path.name) from None
        offsets: list[int] = []
        with fh:
            position = 0
            while position < size:
                episode = first_index + len(offsets)
                fh.seek(position)
                header = fh.read(_HEADER_BYTES)
                if len(header) < _HEADER_BYTES:
                    raise DatasetError(
                        f"truncated shard: {size - position} stray byte(s) at offset {position} after "
                        f"{len(offsets)} complete record(s)",
                        dataset=self.name,
                        episode=episode,
                        field=shard.path.name,
                        fix="re-copy or rebuild the shard",
                    )
                (length,) = struct.unpack("<Q", header[:8])
                (length_crc,) = struct.unpack("<I", header[8:])
                if masked_crc(self._extra, header[:8]) != length_crc:
                    raise DatasetError(
                        f"record {len(offsets)} at offset {position}: the length field fails its CRC check "
                        "(corrupt shard or not a TFRecord file)",
                        dataset=self.name,
                        episode=episode,
                        field=shard.path.name,
                        fix="re-copy or rebuild the shard",
                    )
                end = position + _HEADER_BYTES + length + _FOOTER_BYTES
                if end > size:
                    raise DatasetError(
                        f"truncated shard: record {len(offsets)} at offset {position} needs {length} payload "
                        f"bytes but the file ends {size - position - _HEADER_BYTES} byte(s) later",
                        dataset=self.name,
                        episode=episode,
                        field=shard.path.name,
                        fix="re-copy or rebuild the shard",
                    )
                offsets.append(position)
                position = end
        if shard.declared is not None and len(offsets) != shard.declared:
            raise DatasetError(
                f"the shard holds {len(offsets)} record(s) but dataset_info.json declares {shard.declared}",
                dataset=self.name,
                field=shard.path.name,
                fix="re-copy the shard or correct shardLengths in dataset_info.json",
            )
        shard.offsets = offsets
        return offsets

    def _record(self, index: int) -> tuple[bytes, _Shard, int]:
        """The verified payload of episode ``index``, its shard and its record number there."""
        shard, local = self._locate(index)
        assert shard.offsets is not None
        with shard.path.open("rb") as fh:
            fh.seek(shard.offsets[local])
            header = fh.read(_HEADER_BYTES)
            (length,) = struct.unpack("<Q", header[:8])
            payload = fh.read(length)
            footer = fh.read(_FOOTER_BYTES)
        if len(payload) != length or len(footer) != _FOOTER_BYTES:  # pragma: no cover - file changed under us
            raise DatasetError("truncated record", dataset=self.name, episode=index, field=shard.path.name)
        if masked_crc(self._extra, payload) != struct.unpack("<I", footer)[0]:
            raise DatasetError(
                f"record {local} ({length} bytes at offset {shard.offsets[local]}) fails its CRC check: the data "
                "is corrupt",
                dataset=self.name,
                episode=index,
                field=shard.path.name,
                fix="re-copy or rebuild the shard",
            )
        return payload, shard, local

    def example(self, index: int) -> Any:
        """The decoded ``tf.train.Example`` proto of episode ``index`` (images stay encoded)."""
        return self._example(index)[0]

    def _example(self, index: int) -> tuple[Any, _Shard, int]:
        payload, shard, local = self._record(index)
        example = self._extra.example_pb2.Example()
        try:
            example.ParseFromString(payload)
        except self._extra.decode_error as exc:
            raise DatasetError(
                f"the record is not a tf.train.Example ({exc})", dataset=self.name, episode=index
            ) from None
        return example, shard, local

    # ------------------------------------------------------------ features
    def _feature(self, feats: Any, key: str, index: int) -> tuple[FeatureSpec, Any]:
        """Spec and stored value list of ``key``; errors when it is missing or stored in the wrong list."""
        spec = self.features[key]
        if key not in feats:
            raise DatasetError(
                "missing from the episode's tf.train.Example although features.json declares it",
                dataset=self.name,
                episode=index,
                field=key,
            )
        feature = feats[key]
        stored = feature.WhichOneof("kind")
        if stored is None:
            return spec, []
        if stored != spec.storage:
            raise DatasetError(
                f"stored as {stored} but features.json declares {spec.kind} of dtype {spec.dtype!r}, which TFDS "
                f"stores as {spec.storage}",
                dataset=self.name,
                episode=index,
                field=key,
            )
        return spec, getattr(feature, stored).value

    def _step_count(self, feats: Any, index: int) -> int:
        key = IS_FIRST_KEY if IS_FIRST_KEY in self.features else ACTION_KEY
        spec, values = self._feature(feats, key, index)
        per = spec.size
        if not per:
            raise DatasetError(
                f"cannot count the steps: shape {spec.shape} has an unknown or zero dimension",
                dataset=self.name,
                episode=index,
                field=key,
            )
        if len(values) % per:
            raise DatasetError(
                f"has {len(values)} values, not a multiple of the {per} per step that features.json declares "
                f"(shape {spec.shape})",
                dataset=self.name,
                episode=index,
                field=key,
            )
        steps = len(values) // per
        if steps == 0:
            raise DatasetError("the episode has no steps", dataset=self.name, episode=index, field=key)
        return steps

    def _numeric(self, feats: Any, key: str, steps: int, index: int) -> FloatArray:
        """(T, *shape) float64 values of step feature ``key``."""
        spec, values = self._feature(feats, key, index)
        if spec.kind != "tensor" or spec.storage == "bytes_list" or spec.size is None:
            raise DatasetError(
                f"expected a numeric tensor of known shape, features.json declares {spec.kind} {spec.dtype!r} "
                f"shape {spec.shape} encoding {spec.encoding!r}",
                dataset=self.name,
                episode=index,
                field=key,
            )
        array = np.asarray(values, dtype=np.float64)
        if array.size != steps * spec.size:
            raise DatasetError(
                f"has {array.size} values for {steps} steps; features.json declares shape {spec.shape} per step "
                f"({steps * spec.size} values)",
                dataset=self.name,
                episode=index,
                field=key,
                fix="the shard and features.json disagree: rebuild the dataset",
            )
        return array.reshape((steps, *cast(tuple[int, ...], spec.shape)))

    def _width(self, array: FloatArray, key: str, index: int, *, exactly: int | None = None, at_least: int = 1) -> None:
        width = int(np.prod(array.shape[1:]))
        ok = width == exactly if exactly is not None else width >= at_least
        if not ok:
            want = f"{exactly}" if exactly is not None else f"at least {at_least}"
            raise DatasetError(
                f"has {width} values per step, expected {want} (features.json shape {self.features[key].shape})",
                dataset=self.name,
                episode=index,
                field=key,
            )

    def _optional(self, feats: Any, key: str, steps: int, index: int, width: int) -> FloatArray | None:
        """(T,) when ``width`` is 1, else (T, width); ``None`` when features.json does not declare ``key``."""
        if key not in self.features:
            return None
        array = self._numeric(feats, key, steps, index)
        self._width(array, key, index, exactly=width)
        return array.reshape(steps) if width == 1 else array.reshape(steps, width)

    def _texts(self, feats: Any, key: str, steps: int | None, index: int) -> list[str]:
        _, values = self._feature(feats, key, index)
        if steps is not None and len(values) != steps:
            raise DatasetError(
                f"has {len(values)} entries for {steps} steps", dataset=self.name, episode=index, field=key
            )
        try:
            return [bytes(v).decode("utf-8") for v in values]
        except UnicodeDecodeError as exc:
            raise DatasetError(f"is not UTF-8 text ({exc})", dataset=self.name, episode=index, field=key) from None

    def _gripper(self, raw: FloatArray, column: int, index: int) -> FloatArray:
        closed, opened = self.gripper_closed_value, self.gripper_open_value
        g = (raw - closed) / (opened - closed)
        tol = self.config.gripper_range_tolerance
        bad = (g < -tol) | (g > 1.0 + tol)
        if bad.any():
            k = int(np.argmax(bad))
            raise DatasetError(
                f"gripper command {raw[k]:.6g} at step {k} lies outside the assumed range {closed:g} (closed) … "
                f"{opened:g} (open)",
                dataset=self.name,
                episode=index,
                field=f"{ACTION_KEY}[{column}]",
                fix="pass gripper_closed_value= and gripper_open_value= to open_rlds",
            )
        if abs(opened - closed) > 2.0 and raw.max() > raw.min() and raw.max() <= 1.0 + 1e-6 and raw.min() >= -1e-6:
            log.warning(
                "dataset %s, episode %d, field %s[%d]: gripper commands stay within 0 … 1 although %g … %g is "
                "assumed; if this dataset uses 0 … 1, pass gripper_open_value=1",
                self.name,
                index,
                ACTION_KEY,
                column,
                closed,
                opened,
            )
        return g

    # ------------------------------------------------------------ episodes
    def load(self, index: int) -> Episode:
        """Decode episode ``index`` (signals now, camera images lazily).

        Raises:
            DatasetError: naming the dataset, episode and field for a corrupt or truncated
                record, a feature missing from the example, a wrong width, or an out-of-range gripper.
            EpisodeError: the assembled streams fail :meth:`Episode.build`'s validation.
        """
        example, shard, local = self._example(index)
        feats = example.features.feature
        steps = self._step_count(feats, index)
        arm_q: dict[str, FloatArray] = {}
        for arm, key in (("left", LEFT_ARM_Q_KEY), ("right", RIGHT_ARM_Q_KEY)):
            arm_q[arm] = _columns(self._numeric(feats, key, steps, index))
            self._width(arm_q[arm], key, index, at_least=1)
        action = _columns(self._numeric(feats, ACTION_KEY, steps, index))
        self._width(action, ACTION_KEY, index, at_least=ACTION_RIGHT_GRIPPER + 1)
        grippers = {
            arm: self._gripper(action[:, column], column, index)
            for arm, column in (("left", ACTION_LEFT_GRIPPER), ("right", ACTION_RIGHT_GRIPPER))
        }
        torso = None
        if TORSO_KEY in self.features:
            torso = _columns(self._numeric(feats, TORSO_KEY, steps, index))
        task, reference = "", tuple[ReferenceAnnotation, ...]()
        if INSTRUCTION_KEY in self.features:
            task, reference = instruction_references(self._texts(feats, INSTRUCTION_KEY, steps, index), self.fps)
        cameras: dict[str, EncodedFrames] = {}
        for camera, key in CAMERA_FEATURES.items():
            if key in self.features:
                _, images = self._feature(feats, key, index)
                if len(images) != steps:
                    raise DatasetError(
                        f"has {len(images)} images for {steps} steps", dataset=self.name, episode=index, field=key
                    )
                cameras[camera] = EncodedFrames(list(images), fps=self.fps, dataset=self.name, episode=index, field=key)
        file_path = ""
        if FILE_PATH_KEY in self.features and FILE_PATH_KEY in feats:
            file_path = ", ".join(self._texts(feats, FILE_PATH_KEY, None, index))
        return Episode.build(
            episode_id=f"{self.dataset_name}/{self.version}:{index}",
            episode_index=index,
            fps=self.fps,
            n_frames=steps,
            config=self.config,
            left_arm_q=arm_q["left"],
            right_arm_q=arm_q["right"],
            left_gripper=grippers["left"],
            right_gripper=grippers["right"],
            left_gripper_state=self._optional(feats, LEFT_GRIPPER_STATE_KEY, steps, index, 1),
            right_gripper_state=self._optional(feats, RIGHT_GRIPPER_STATE_KEY, steps, index, 1),
            base_velocity=self._optional(feats, BASE_VELOCITY_KEY, steps, index, 3),
            torso=torso,
            cameras=cameras,
            task=task,
            reference=reference,
            source=f"phaselabel.datasets.rlds: {shard.path} record {local}"
            + (f"; episode_metadata/file_path={file_path}" if file_path else ""),
        )


def _columns(array: FloatArray) -> FloatArray:
    """(T, *shape) as (T, prod(shape))."""
    return array.reshape(array.shape[0], math.prod(array.shape[1:]))


def _resolve_version_folder(path: Path) -> Path:
    if not path.exists():
        raise DatasetError("no such folder", dataset=str(path))
    if not path.is_dir():
        raise DatasetError(
            "is a file; pass the TFDS version folder (holding dataset_info.json, features.json and the shards)",
            dataset=str(path),
        )
    if (path / "dataset_info.json").is_file():
        return path
    versions = sorted(p for p in path.iterdir() if p.is_dir() and (p / "dataset_info.json").is_file())
    if len(versions) == 1:
        return versions[0]
    if not versions:
        raise DatasetError(
            "no dataset_info.json in this folder nor in a version folder below it",
            dataset=str(path),
            field="dataset_info.json",
            fix="pass the TFDS version folder, e.g. NAME/1.0.0, holding dataset_info.json, features.json and "
            "the NAME-train.tfrecord-XXXXX-of-YYYYY shards",
        )
    raise DatasetError(
        f"holds {len(versions)} versions ({', '.join(p.name for p in versions)}); pass one version folder",
        dataset=str(path),
    )


def _read_json(path: Path, dataset: str) -> Any:
    if not path.is_file():
        raise DatasetError(
            "missing: a TFDS build folder holds dataset_info.json, features.json and the shards",
            dataset=dataset,
            field=path.name,
        )
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(f"cannot be read as JSON: {exc}", dataset=dataset, field=path.name) from None


def _split_shards(root: Path, info: Mapping[str, Any], split: str) -> list[_Shard]:
    dataset = str(root)
    name = str(info.get("name", root.parent.name))
    file_format = str(info.get("fileFormat", "tfrecord") or "tfrecord")
    if file_format != "tfrecord":
        raise DatasetError(
            f"fileFormat {file_format!r} is not supported; this reader reads tfrecord builds",
            dataset=dataset,
            field="dataset_info.json",
        )
    splits = info.get("splits", [])
    if not isinstance(splits, list):
        raise DatasetError("'splits' is not a list", dataset=dataset, field="dataset_info.json")
    entry = next((s for s in splits if isinstance(s, Mapping) and s.get("name") == split), None)
    if entry is None:
        names = [str(s.get("name")) for s in splits if isinstance(s, Mapping)]
        raise DatasetError(
            f"has no split {split!r} (splits: {', '.join(names) or 'none'})",
            dataset=dataset,
            field="dataset_info.json",
            fix="choose one of the listed splits",
        )
    lengths = entry.get("shardLengths")
    if lengths:
        try:
            declared = [int(n) for n in lengths]
        except (TypeError, ValueError):
            raise DatasetError(
                f"shardLengths {lengths!r} are not integers", dataset=dataset, field="dataset_info.json"
            ) from None
        template = str(entry.get("filepathTemplate") or FILENAME_TEMPLATE)
        shards = []
        for i, count in enumerate(declared):
            filename = shard_filename(
                template, dataset=name, split=split, file_format=file_format, shard_index=i, num_shards=len(declared)
            )
            if not (root / filename).is_file():
                raise DatasetError(
                    f"shard {i} of {len(declared)} is missing (dataset_info.json lists it)",
                    dataset=dataset,
                    field=filename,
                )
            shards.append(_Shard(path=root / filename, declared=count))
        return shards
    found = sorted(root.glob(f"{name}-{split}.{file_format}-*"))
    if not found:
        raise DatasetError(
            f"no shards: dataset_info.json lists no shardLengths and no {name}-{split}.{file_format}-* file exists",
            dataset=dataset,
            field="dataset_info.json",
        )
    return [_Shard(path=p, declared=None) for p in found]


def open_rlds(
    path: str | Path,
    *,
    config: EpisodeConfig | None = None,
    fps: float = DEFAULT_FPS,
    split: str = "train",
    gripper_closed_value: float = GRIPPER_CLOSED_VALUE,
    gripper_open_value: float = GRIPPER_OPEN_VALUE,
) -> RldsDataset:
    """Open a Galaxea RLDS build (a TFDS ``tfrecord`` version folder).

    Args:
        path: the version folder (holding ``dataset_info.json``), or its parent when that
            holds exactly one version folder.
        config: episode validation settings.
        fps: frame rate assigned to the steps, Hz (RLDS stores no timestamps).
        split: which split of ``dataset_info.json`` to read.
        gripper_closed_value: raw ``action`` gripper value meaning closed (*unsure* convention).
        gripper_open_value: raw ``action`` gripper value meaning open (*unsure* convention).

    Returns:
        The dataset; episodes are indexed in shard order.

    Raises:
        MissingExtraError: ``tfrecord``, ``crc32c`` or ``protobuf`` is not installed (``phaselabel[rlds]``).
        ConfigError: ``fps`` is not positive or the gripper values are equal.
        DatasetError: no ``dataset_info.json`` or ``features.json``, an unknown split, a missing
            shard, or a ``features.json`` without the Galaxea joint positions and action.
    """
    rlds_extra()
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise ConfigError(f"open_rlds fps must be a positive number of Hz, got {fps!r}")
    if not (math.isfinite(gripper_closed_value) and math.isfinite(gripper_open_value)) or (
        gripper_closed_value == gripper_open_value
    ):
        raise ConfigError(
            f"open_rlds gripper_closed_value and gripper_open_value must be distinct finite numbers, got "
            f"{gripper_closed_value!r} and {gripper_open_value!r}"
        )
    root = _resolve_version_folder(Path(path))
    dataset = str(root)
    info = _read_json(root / "dataset_info.json", dataset)
    if not isinstance(info, Mapping):
        raise DatasetError("is not a JSON object", dataset=dataset, field="dataset_info.json")
    features = parse_features(_read_json(root / "features.json", dataset), dataset=dataset)
    for key in _REQUIRED:
        if key not in features:
            raise DatasetError(
                "features.json does not declare this feature; this reader needs the Galaxea RLDS joint positions "
                "and action",
                dataset=dataset,
                field=key,
            )
    shards = _split_shards(root, info, split)
    return RldsDataset(
        root,
        info=info,
        features=features,
        shards=shards,
        split=split,
        fps=float(fps),
        config=config or EpisodeConfig(),
        gripper_closed_value=float(gripper_closed_value),
        gripper_open_value=float(gripper_open_value),
    )
