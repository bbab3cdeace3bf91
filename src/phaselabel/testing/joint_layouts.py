"""Write synthetic episodes as joint-only LeRobot datasets: humanoids, dexterous hands, ALOHA, SO-101.

Every layout records joints only — no end-effector pose, no base, no torso — with the feature
keys, ``names`` and units those datasets publish (``/work/shared/DATASETS.md``, "Humanoids and
dexterous hands"). :func:`write_joint_dataset` writes them (real parquet, real mp4 videos, the
metadata files, through :func:`~phaselabel.testing.lerobot_files.write_plan`);
:func:`layout_episode` generates an episode with the layout's effectors and frame rate.

Layouts (default version, frame rate; ``observation.state`` and ``action`` float32 vectors of the
same ``names``; cameras):

* ``g1_inspire`` (v2.1, 30 Hz): 26 values, ``names`` a list of lists: ``kLeftShoulderPitch``,
  ``kLeftShoulderRoll``, ``kLeftShoulderYaw``, ``kLeftElbow``, ``kLeftWristRoll``, ``kLeftWristPitch``,
  ``kLeftWristYaw``, the same ``kRight…`` (rad), ``kLeftHandPinky``, ``kLeftHandRing``,
  ``kLeftHandMiddle``, ``kLeftHandIndex``, ``kLeftHandThumbBend``, ``kLeftHandThumbRotation``, the same
  ``kRightHand…`` (Inspire, [0, 1], 1 = open); camera ``cam_high``.
* ``g1_dex3`` (v2.1, 30 Hz): 28 values, the 14 arm joints, then ``kLeftHandThumb0``, ``…Thumb1``,
  ``…Thumb2``, ``…Middle0``, ``…Middle1``, ``…Index0``, ``…Index1`` and ``kRightHandThumb0`` …
  ``kRightHandIndex0``, ``…Index1``, ``…Middle0``, ``…Middle1`` (Dex3, rad; Unitree's order);
  camera ``cam_high``.
* ``arm7_hand10`` (v3.0, 30 Hz): 34 values, a flat list: ``left.joint_1.pos`` … ``left.joint_7.pos``,
  ``right.joint_1.pos`` … (deg), ``left_hand.joint_1.pos`` … ``left_hand.joint_10.pos``,
  ``right_hand.…`` (device units 0–250, direction per joint; joints 3 and 9 inverted); cameras
  ``head``, ``left_wrist``, ``right_wrist``.
* ``aloha`` (v2.1 or v3.0, 50 Hz): 14 values, ``{"motors": [...]}``: ``left_waist``,
  ``left_shoulder``, ``left_elbow``, ``left_forearm_roll``, ``left_wrist_angle``,
  ``left_wrist_rotate`` (rad), ``left_gripper`` (0 closed … 1 open), the same ``right_…``; cameras
  ``cam_high``, ``cam_left_wrist``, ``cam_right_wrist``.
* ``so101`` (v3.0, 30 Hz; one arm, like ``tests/fixtures/lerobot-v3-so101-record-test``): 6 values,
  a flat list: ``shoulder_pan.pos``, ``shoulder_lift.pos``, ``elbow_flex.pos``, ``wrist_flex.pos``,
  ``wrist_roll.pos`` (deg), ``gripper.pos`` (0 closed … 100 open); ``action`` before
  ``observation.state``; cameras ``front``, ``top``.

Camera keys are ``observation.images.<name>``. ``observation.state`` holds measured values, ``action``
the commands: arm joints of the next frame, the hand's joint commands, the gripper command. Hands are
those of :mod:`phaselabel.datasets.synthetic` (``INSPIRE_HAND``, ``DEX3_LEFT_HAND`` /
``DEX3_RIGHT_HAND``, ``DEX10_HAND``); each joint's direction and ends are in the episode's
``truth.hands``. ``robot_type``: ``Unitree_G1_Inspire``, ``Unitree_G1_Dex3``, ``arm7_dexhand10``,
``aloha``, ``so101_follower``.

**Arm joints are not the robots' kinematics.** The generator scripts end-effector paths; the joints
are :func:`smooth_joint_map` of the path relative to the shoulder: a fixed, smooth map of full rank
(Jacobian singular values 2.8–3.7 rad/m over the scripted workspace: the joints move exactly while
the hand moves by itself, and stay still otherwise, also while the torso carries the hand), so
joint-speed segmentation has the ground truth of the Cartesian script. A real model's inverse
kinematics (e.g. pinocchio on the URDFs of ``example-robot-data``) can replace it:
``write_joint_dataset(..., joint_map=my_ik)`` with any :data:`JointMap`.
"""

from __future__ import annotations

import logging
import math
import zlib
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from phaselabel._shared.arrays import FloatArray
from phaselabel.datasets.lerobot_meta import DEFAULT_CHUNKS_SIZE, V2_DATA_PATH, V2_VIDEO_PATH
from phaselabel.datasets.synthetic import (
    DEX3_LEFT_HAND,
    DEX3_RIGHT_HAND,
    DEX10_HAND,
    INSPIRE_HAND,
    HandModel,
    SyntheticEpisode,
    generate,
)
from phaselabel.episode import ARMS, Arm
from phaselabel.errors import ConfigError, DatasetError
from phaselabel.testing.lerobot_files import Camera, EpisodeData, Feature, Plan, Version
from phaselabel.testing.lerobot_writer import write_layout

__all__ = [
    "JOINT_LAYOUTS",
    "JointLayout",
    "JointMap",
    "layout_episode",
    "layout_names",
    "smooth_joint_map",
    "write_joint_dataset",
]

log = logging.getLogger(__name__)

JointLayout = Literal["g1_inspire", "g1_dex3", "arm7_hand10", "aloha", "so101"]
JOINT_LAYOUTS: tuple[JointLayout, ...] = ("g1_inspire", "g1_dex3", "arm7_hand10", "aloha", "so101")
"""Layouts :func:`write_joint_dataset` writes."""

JointMap = Callable[[str, Arm, FloatArray], FloatArray]
"""End effector to arm joints: ``(layout, arm, ee_in_shoulder_m)`` → joints.

``ee_in_shoulder_m`` is (T, 3), the end-effector position relative to the arm's shoulder in the trunk
frame (x forward, y left, z up), m (:attr:`~phaselabel.datasets.synthetic.SyntheticEpisode.ee_in_shoulder_m`);
the result is (T, k) joint angles in rad, ``k`` the layout's arm joints (7, 7, 7, 6, 5)."""

_UNITREE_ARM = ("ShoulderPitch", "ShoulderRoll", "ShoulderYaw", "Elbow", "WristRoll", "WristPitch", "WristYaw")
_ALOHA_ARM = ("waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate")
_SO101_ARM = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll")
_JOINT_NOISE_RAD = 1e-4

# smooth_joint_map: q = Q0 + A d + C (d * d), d = mirrored shoulder-relative position - P_REF; the
# first k rows serve an arm of k joints. Singular values of the Jacobian over the suite's workspace:
# 2.8-3.7 rad/m for k = 5, 6, 7 (tests/testing/test_layouts.py checks > 2.5 and < 4).
_MAP_A = np.array(
    [
        [0.4, 2.9, 0.3],
        [-2.1, 0.2, 1.5],
        [1.8, -0.3, 2.4],
        [0.5, 0.9, -1.1],
        [-0.6, 1.2, 0.8],
        [0.3, -1.0, 0.6],
        [0.9, 0.4, -0.7],
    ]
)
_MAP_C = np.array(
    [
        [0.3, -0.2, 0.4],
        [-0.4, 0.3, 0.2],
        [0.2, 0.5, -0.3],
        [-0.3, 0.2, 0.3],
        [0.4, -0.3, 0.2],
        [0.2, 0.3, -0.4],
        [-0.2, 0.3, 0.2],
    ]
)
_MAP_P_REF = np.array([0.30, 0.0, -0.25])
_MAP_MIRROR = np.array([-1.0, 1.0, 1.0, -1.0, 1.0, -1.0, -1.0])  # right-arm joint signs

Block = tuple[Literal["arm", "hand", "gripper"], Arm]


@dataclass(frozen=True)
class _Spec:
    """What one layout writes.

    ``blocks`` give the vector's order; ``arm_names``, ``hand_name`` and ``gripper_name`` name its
    entries; ``q0_rad`` is the arm's joint offset (added to :func:`smooth_joint_map`); ``gripper_scale``
    turns a normalised gripper value into the dataset's (1 or 100).
    """

    robot_type: str
    versions: tuple[Version, ...]
    fps: float
    blocks: tuple[Block, ...]
    arm_names: Callable[[Arm], list[str]]
    q0_rad: tuple[float, ...]
    degrees: bool
    names_style: Literal["list_of_lists", "flat", "motors"]
    cameras: tuple[tuple[str, str, tuple[int, int]], ...]  # (key, rendered view, default size)
    hands: Mapping[Arm, HandModel] | None = None
    hand_name: Callable[[Arm, str], str] | None = None
    gripper_name: Callable[[Arm], str] | None = None
    gripper_scale: float = 1.0
    action_first: bool = False

    @property
    def arms(self) -> tuple[Arm, ...]:
        return tuple(dict.fromkeys(arm for _, arm in self.blocks))


def _camel(name: str) -> str:
    return "".join(part[:1].upper() + part[1:] for part in name.split("_"))


def _k(arm: Arm) -> str:
    return "kLeft" if arm == "left" else "kRight"


_HEAD, _WRIST = (160, 120), (96, 96)
_G1_BLOCKS: tuple[Block, ...] = (("arm", "left"), ("arm", "right"), ("hand", "left"), ("hand", "right"))


def _g1_spec(robot_type: str, hands: Mapping[Arm, HandModel]) -> _Spec:
    """A Unitree G1 layout: both 7-joint arms (rad), then ``hands``; camera ``cam_high``."""
    return _Spec(
        robot_type=robot_type,
        versions=("v2.1", "v3.0"),
        fps=30.0,
        blocks=_G1_BLOCKS,
        arm_names=lambda arm: [_k(arm) + j for j in _UNITREE_ARM],
        q0_rad=(0.25, 0.2, 0.0, 0.9, 0.0, 0.0, 0.0),
        degrees=False,
        names_style="list_of_lists",
        cameras=(("observation.images.cam_high", "head", _HEAD),),
        hands=hands,
        hand_name=lambda arm, finger: f"{_k(arm)}Hand{_camel(finger)}",
    )


_SPECS: dict[str, _Spec] = {
    "g1_inspire": _g1_spec("Unitree_G1_Inspire", {"left": INSPIRE_HAND, "right": INSPIRE_HAND}),
    "g1_dex3": _g1_spec("Unitree_G1_Dex3", {"left": DEX3_LEFT_HAND, "right": DEX3_RIGHT_HAND}),
    "arm7_hand10": _Spec(
        robot_type="arm7_dexhand10",
        versions=("v3.0", "v2.1"),
        fps=30.0,
        blocks=_G1_BLOCKS,
        arm_names=lambda arm: [f"{arm}.joint_{i + 1}.pos" for i in range(7)],
        q0_rad=(0.0, -0.4, 0.0, 1.4, 0.0, 0.3, 0.0),
        degrees=True,
        names_style="flat",
        cameras=(
            ("observation.images.head", "head", _HEAD),
            ("observation.images.left_wrist", "left_wrist", _WRIST),
            ("observation.images.right_wrist", "right_wrist", _WRIST),
        ),
        hands={"left": DEX10_HAND, "right": DEX10_HAND},
        hand_name=lambda arm, finger: f"{arm}_hand.{finger}.pos",
    ),
    "aloha": _Spec(
        robot_type="aloha",
        versions=("v2.1", "v3.0"),
        fps=50.0,
        blocks=(("arm", "left"), ("gripper", "left"), ("arm", "right"), ("gripper", "right")),
        arm_names=lambda arm: [f"{arm}_{j}" for j in _ALOHA_ARM],
        q0_rad=(0.0, -0.6, 0.9, 0.0, 0.5, 0.0),
        degrees=False,
        names_style="motors",
        cameras=(
            ("observation.images.cam_high", "head", _HEAD),
            ("observation.images.cam_left_wrist", "left_wrist", _WRIST),
            ("observation.images.cam_right_wrist", "right_wrist", _WRIST),
        ),
        gripper_name=lambda arm: f"{arm}_gripper",
    ),
    "so101": _Spec(
        robot_type="so101_follower",
        versions=("v3.0", "v2.1"),
        fps=30.0,
        blocks=(("arm", "right"), ("gripper", "right")),
        arm_names=lambda arm: [f"{j}.pos" for j in _SO101_ARM],
        q0_rad=(-0.25, -1.1, 1.1, 1.0, -1.0),
        degrees=True,
        names_style="flat",
        cameras=(("observation.images.front", "head", _HEAD), ("observation.images.top", "head_right", _HEAD)),
        gripper_name=lambda arm: "gripper.pos",
        gripper_scale=100.0,
        action_first=True,
    ),
}


# ---------------------------------------------------------------- public API
def layout_names(layout: str) -> list[str]:
    """The names of ``observation.state`` (and ``action``) of ``layout``, flat, in column order.

    Raises:
        ConfigError: an unknown layout.
    """
    spec = _spec(layout)
    names: list[str] = []
    for kind, arm in spec.blocks:
        if kind == "arm":
            names += spec.arm_names(arm)
        elif kind == "hand":
            assert spec.hands is not None and spec.hand_name is not None
            names += [spec.hand_name(arm, f.name) for f in spec.hands[arm].fingers]
        else:
            assert spec.gripper_name is not None
            names.append(spec.gripper_name(arm))
    return names


def smooth_joint_map(layout: str, arm: Arm, ee_in_shoulder_m: FloatArray) -> FloatArray:
    """Arm joints of ``layout`` as a fixed smooth function of the end-effector position (the default :data:`JointMap`).

    ``q = q0 + A d + C (d * d)`` with ``d`` the shoulder-relative position (y mirrored for the right
    arm) minus a reference point, ``A`` and ``C`` fixed ``k x 3`` matrices, the right arm's roll and
    yaw joints sign-flipped, ``q0`` the layout's neutral pose. It is a stand-in with the right
    timing, not the robot's kinematics.

    Args:
        layout: one of :data:`JOINT_LAYOUTS` (decides ``k`` and ``q0``).
        arm: which arm.
        ee_in_shoulder_m: (T, 3) position relative to the shoulder, trunk frame, m.

    Returns:
        (T, k) joint angles, rad.
    """
    spec = _spec(layout)
    k = len(spec.q0_rad)
    side = 1.0 if arm == "left" else -1.0
    d = np.asarray(ee_in_shoulder_m, dtype=np.float64) * np.array([1.0, side, 1.0]) - _MAP_P_REF
    q = d @ _MAP_A[:k].T + (d * d) @ _MAP_C[:k].T
    if arm == "right":
        q = q * _MAP_MIRROR[:k]
    return np.asarray(q + np.asarray(spec.q0_rad), dtype=np.float64)


def layout_episode(
    layout: str,
    scenario: str,
    *,
    seed: int = 0,
    fps: float | None = None,
    episode_index: int = 0,
    tremor_m: float | None = None,
    noise_m: float = 0.0005,
) -> SyntheticEpisode:
    """Generate a synthetic episode with ``layout``'s effectors (its hands, or grippers) and frame rate.

    Args:
        layout: one of :data:`JOINT_LAYOUTS`.
        scenario: a scenario of :func:`~phaselabel.datasets.synthetic.generate`.
        seed: script seed.
        fps: frame rate, Hz; ``None`` = the layout's (30, or 50 for ALOHA).
        episode_index: index stored in the episode.
        tremor_m: hand tremor RMS per axis, m (``None``: the scenario default).
        noise_m: end-effector measurement noise, m.

    Raises:
        ConfigError: an unknown layout or a bad generator argument.
    """
    spec = _spec(layout)
    return generate(
        scenario,
        seed=seed,
        fps=spec.fps if fps is None else fps,
        hand=dict(spec.hands) if spec.hands is not None else None,
        episode_index=episode_index,
        tremor_m=tremor_m,
        noise_m=noise_m,
    )


def write_joint_dataset(
    items: Sequence[SyntheticEpisode],
    root: str | Path,
    *,
    layout: str,
    version: Version | None = None,
    codec: str = "av1",
    video_size: tuple[int, int] | None = None,
    videos: bool = True,
    missing_videos: Collection[int] = (),
    arm: Arm | None = None,
    joint_map: JointMap = smooth_joint_map,
    crf: int | None = None,
    gop_s: float | None = 2.0,
    chunks_size: int | None = None,
    episodes_per_file: int | None = None,
    episodes_per_video_file: int | None = None,
    data_files_size_in_mb: float = 100.0,
) -> Path:
    """Write synthetic episodes as a joint-only LeRobot dataset in ``layout`` (see the module table).

    Episodes are numbered 0, 1, … in the order given; each has one task (the episode's task text).
    Hand layouts need episodes generated with the layout's hands (:func:`layout_episode`), gripper
    layouts episodes with grippers on the arms they write.

    Args:
        items: generated episodes (the same fps for all), written in this order.
        root: dataset folder; created, and it must not exist or be empty.
        layout: one of :data:`JOINT_LAYOUTS`.
        version: ``v2.1`` or ``v3.0``; ``None`` = the layout's usual one.
        codec: ``av1`` (LeRobot's default), ``hevc`` or ``h264``.
        video_size: ``(width, height)`` for every camera (even, >= 16); ``None`` = small defaults
            (160x120 head views, 96x96 wrists).
        videos: write the cameras (``False``: no video features at all).
        missing_videos: episode indices whose video files are left out while ``info.json`` declares
            them, as in published sets (v3.0: whole packed files only; use ``episodes_per_video_file=1``).
        arm: single-arm layouts (``so101``): which synthetic arm to write (default ``right``, its
            ground truth is ``truth.labels[arm]``); must be ``None`` for two-arm layouts.
        joint_map: end effector to arm joints (:data:`JointMap`; default :func:`smooth_joint_map`).
        crf: encoder constant rate factor; ``None`` = the encoder's default.
        gop_s: keyframe interval, s; ``None`` = encoder default.
        chunks_size: v2.1: episodes per chunk folder; v3.0: files per chunk folder (default 1000).
        episodes_per_file: v3.0: at most this many episodes per parquet file and per mp4.
        episodes_per_video_file: v3.0: at most this many episodes per mp4 (default: ``episodes_per_file``).
        data_files_size_in_mb: v3.0: parquet file size limit, MB.

    Returns:
        The dataset root.

    Raises:
        ConfigError: an invalid argument or combination (the message names it).
        DatasetError: ``root`` exists and is not empty; an episode's effectors do not fit the layout,
            or ``joint_map`` returns the wrong shape.
        VideoError: the encoder failed or is missing.
    """
    spec = _spec(layout)
    single = len(spec.arms) == 1
    source_arm: Arm = arm or "right"

    def check_arm() -> None:
        if arm is not None and (not single or arm not in ARMS):
            raise ConfigError(
                f"write_joint_dataset arm must be None for the two-arm layout {layout!r}, got {arm!r}"
                if not single
                else f"write_joint_dataset arm must be 'left' or 'right', got {arm!r}"
            )

    def check_effectors() -> None:
        for i, item in enumerate(items):
            _check_effectors(spec, layout, item, i, source_arm if single else None)

    def plan(fps: float) -> Plan:
        return _plan(spec, layout, items, fps, video_size, chunks_size or DEFAULT_CHUNKS_SIZE, joint_map, source_arm)

    return write_layout(
        items,
        root,
        plan,
        who="write_joint_dataset",
        layout=layout,
        version=spec.versions[0] if version is None else version,
        codec=codec,
        video_size=video_size,
        videos=videos,
        crf=crf,
        gop_s=gop_s,
        chunks_size=chunks_size,
        episodes_per_file=episodes_per_file,
        episodes_per_video_file=episodes_per_video_file,
        data_files_size_in_mb=data_files_size_in_mb,
        missing_videos=missing_videos,
        check_arguments=check_arm,
        check_items=check_effectors,
        logger=log,
    )


# ---------------------------------------------------------------- plan
def _spec(layout: str) -> _Spec:
    if layout not in _SPECS:
        raise ConfigError(f"unknown joint layout {layout!r}; valid layouts: {', '.join(JOINT_LAYOUTS)}")
    return _SPECS[layout]


def _check_effectors(spec: _Spec, layout: str, item: SyntheticEpisode, i: int, single: Arm | None) -> None:
    """An episode fits the layout: the layout's hand on every hand arm, a gripper on every gripper arm."""
    for kind, arm in spec.blocks:
        source = single or arm
        have = item.fingers.get(source)
        if kind == "hand":
            assert spec.hands is not None
            want = spec.hands[arm]
            if have is None or have.hand != want:
                raise DatasetError(
                    f"the {layout} layout needs the {want.name} hand on the {source} arm, the episode has "
                    f"{'a gripper' if have is None else 'the ' + have.hand.name + ' hand'}",
                    episode=i,
                    field=f"{source}_effector",
                    fix=f"generate it with phaselabel.testing.joint_layouts.layout_episode({layout!r}, ...)",
                )
        elif kind == "gripper" and have is not None:
            raise DatasetError(
                f"the {layout} layout has a parallel gripper on the {source} arm, the episode has a "
                f"{have.hand.name} hand",
                episode=i,
                field=f"{source}_effector",
                fix="generate it without hand=",
            )


def _names_json(spec: _Spec, names: list[str]) -> Any:
    if spec.names_style == "list_of_lists":
        return [names]
    if spec.names_style == "motors":
        return {"motors": names}
    return names


def _arm_joints(
    spec: _Spec, layout: str, item: SyntheticEpisode, arm: Arm, source: Arm, joint_map: JointMap, i: int
) -> FloatArray:
    """(T, k) noise-free joints of ``arm`` (from the synthetic arm ``source``), rad."""
    q = np.asarray(joint_map(layout, arm, item.ee_in_shoulder_m[source]), dtype=np.float64)
    want = (item.episode.n_frames, len(spec.arm_names(arm)))
    if q.shape != want:
        raise DatasetError(f"joint_map returned shape {q.shape}, expected {want}", episode=i, field=f"{arm} arm joints")
    return q


def _vectors(
    spec: _Spec, layout: str, item: SyntheticEpisode, joint_map: JointMap, source_arm: Arm, i: int
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """``observation.state`` and ``action`` (T, n) of one episode in the layout's units."""
    ep = item.episode
    rng = np.random.default_rng(
        [item.truth.seed, zlib.crc32(f"{item.truth.scenario}|{layout}".encode()), round(ep.fps * 1000)]
    )
    to_unit = (180.0 / math.pi) if spec.degrees else 1.0
    state: list[FloatArray] = []
    action: list[FloatArray] = []
    single = len(spec.arms) == 1
    for kind, arm in spec.blocks:
        source: Arm = source_arm if single else arm
        if kind == "arm":
            q = _arm_joints(spec, layout, item, arm, source, joint_map, i)
            state.append(to_unit * (q + rng.normal(0.0, _JOINT_NOISE_RAD, q.shape)))
            action.append(to_unit * np.concatenate([q[1:], q[-1:]], axis=0))
        elif kind == "hand":
            signals = item.fingers[source]
            state.append(signals.measured)
            action.append(signals.command)
        else:
            measured = ep.left_gripper_state if source == "left" else ep.right_gripper_state
            command = ep.gripper(source)
            if measured is None or command is None:
                raise DatasetError("the gripper is missing", episode=i, field=f"{source}_gripper")
            opening = np.clip(np.asarray(measured, dtype=np.float64) / 100.0, 0.0, 1.0)  # synthetic: mm of 100
            state.append(spec.gripper_scale * opening[:, None])
            action.append(spec.gripper_scale * np.asarray(command, dtype=np.float64)[:, None])
    return (
        np.concatenate(state, axis=1).astype(np.float32),
        np.concatenate(action, axis=1).astype(np.float32),
    )


def _plan(
    spec: _Spec,
    layout: str,
    items: Sequence[SyntheticEpisode],
    fps: float,
    video_size: tuple[int, int] | None,
    chunks_size: int,
    joint_map: JointMap,
    source_arm: Arm,
) -> Plan:
    names = layout_names(layout)
    vector = Feature("float32", (len(names),), _names_json(spec, names))
    keys = ("action", "observation.state") if spec.action_first else ("observation.state", "action")
    registry: dict[str, int] = {}
    episodes: list[EpisodeData] = []
    for k, item in enumerate(items):
        text = item.episode.task or item.truth.scenario
        task = registry.setdefault(text, len(registry))
        state, action = _vectors(spec, layout, item, joint_map, source_arm, k)
        columns = {"observation.state": state, "action": action}
        episodes.append(
            EpisodeData(
                item=item,
                index=k,
                chunk=k // chunks_size,
                columns={key: columns[key] for key in keys},
                task_index=np.full(item.episode.n_frames, task, dtype=np.int64),
                tasks=[text],
            )
        )
    return Plan(
        robot_type=spec.robot_type,
        fps=fps,
        features={key: vector for key in keys},
        cameras=[Camera(key, view, *(video_size or size)) for key, view, size in spec.cameras],
        tasks={v: t for t, v in registry.items()},
        episodes=episodes,
        data_path=V2_DATA_PATH,
        video_path=V2_VIDEO_PATH,
        chunks_size=chunks_size,
    )
