"""Write synthetic episodes as real LeRobot datasets (v2.1 and v3.0), laid out like Galaxea or BEHAVIOR-1K.

:func:`write_lerobot` turns :func:`phaselabel.datasets.synthetic.generate` episodes into a
dataset on disk that looks like what the official LeRobot writer produces — parquet files
written with pyarrow, real mp4 videos and the metadata files (:mod:`~phaselabel.testing.lerobot_files`
writes them) — so that readers are tested on the real thing. File names and path templates are
those of :mod:`phaselabel.datasets.lerobot_meta` (BEHAVIOR-1K's: the ``behavior1k`` profile's
``[paths]``). Joint-only layouts (humanoids, dexterous hands, ALOHA, SO-101) are in
:mod:`~phaselabel.testing.joint_layouts`.

Layouts (feature keys, shapes and dtypes are listed in :func:`write_lerobot`):

* ``galaxea``: Galaxea Open-World (R1 Lite, or R1 Pro with 7 arm joints), per-part float64
  state and action columns, per-frame ``coarse_task_index`` / ``task_index`` /
  ``coarse_quality_index`` / ``quality_index`` into ``tasks`` (subtask texts ``中文@English``
  derived from the ground-truth labels), ``raw_file_name`` per episode, four AV1 cameras.
* ``behavior1k``: BEHAVIOR-1K challenge demonstrations (R1 Pro): ``observation.state``
  float32[256] and ``action`` float32[23] with the documented slices filled, its own path
  templates (a chunk is a task; ``episode_index = task_id * 10000 + n``), one annotation JSON per
  episode (``skill_annotation[]``, ``primitive_annotation[]``), three HEVC cameras.

:func:`write_sample` writes the small demo dataset bundled for documentation and smoke tests.
"""

from __future__ import annotations

import logging
import math
import zlib
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from phaselabel._shared.arrays import FloatArray, IntArray
from phaselabel._shared.runs import true_runs
from phaselabel.datasets.lerobot_meta import DEFAULT_CHUNKS_SIZE, V2_DATA_PATH, V2_VIDEO_PATH
from phaselabel.datasets.mapping import PathSpec, builtin_profile
from phaselabel.datasets.synthetic import SCENARIOS, SyntheticEpisode, generate
from phaselabel.episode import ARMS, Arm, Episode
from phaselabel.errors import ConfigError, DatasetError
from phaselabel.testing.lerobot_files import (
    CODEBASE_VERSIONS,
    Camera,
    EpisodeData,
    Feature,
    Plan,
    Version,
    VideoOptions,
    check_write_options,
    common_fps,
    new_dataset_root,
    write_plan,
)
from phaselabel.testing.render import shoulder_centre

__all__ = [
    "CODEBASE_VERSIONS",
    "LAYOUTS",
    "write_lerobot",
    "write_sample",
]

log = logging.getLogger(__name__)

Layout = Literal["galaxea", "behavior1k"]
Robot = Literal["r1lite", "r1pro"]

LAYOUTS: tuple[Layout, ...] = ("galaxea", "behavior1k")
"""Dataset layouts :func:`write_lerobot` writes."""

_DATA_FILES_SIZE_MB = 100.0  # LeRobot v3.0 default
_SURFACES = ("table", "counter", "shelf")
_STEER_MIN_MPS = 0.02  # wheel speed below which a steering angle holds its last value
_GRAVITY_MPS2 = 9.81
_QUALITY = "合格@qualified"

# Chinese names used in Galaxea-style subtask texts (English fallback for others).
_ZH_OBJECT = {"cup": "杯子", "box": "箱子", "plate": "盘子", "bottle": "瓶子", "tray": "托盘"}
_ZH_HAND = {"left": "左手", "right": "右手"}
_NAV_TEXT = {
    "forward": "向前移动底盘@move the base forward",
    "backward": "向后移动底盘@move the base backward",
    "left": "向左平移底盘@move the base to the left",
    "right": "向右平移底盘@move the base to the right",
    "turn_left": "向左转@turn left",
    "turn_right": "向右转@turn right",
}


@dataclass(frozen=True)
class _Skill:
    """A stretch of one activity in frames ``[start, end)``, derived from the ground-truth labels.

    ``kind``: pick (approach and grasp), place (carry, release, retract), handover (the giver's
    place while the other hand takes over), nav (one base move), torso (raise or lower).
    """

    start: int
    end: int
    kind: Literal["pick", "place", "handover", "nav", "torso"]
    arms: tuple[Arm, ...] = ()
    target: str | None = None
    partner: Arm | None = None


# ---------------------------------------------------------------- public API
def write_lerobot(
    items: Sequence[SyntheticEpisode],
    root: str | Path,
    *,
    version: Version = "v2.1",
    layout: Layout = "galaxea",
    codec: str | None = None,
    video_size: tuple[int, int] | None = None,
    videos: bool = True,
    robot: Robot | None = None,
    crf: int | None = None,
    gop_s: float | None = 2.0,
    chunks_size: int | None = None,
    episodes_per_file: int | None = None,
    episodes_per_video_file: int | None = None,
    data_files_size_in_mb: float = _DATA_FILES_SIZE_MB,
    missing_videos: Collection[int] = (),
) -> Path:
    """Write synthetic episodes as a LeRobot dataset.

    Galaxea features (float64; ``J`` = 6 arm joints for R1 Lite, 7 for R1 Pro; ``[1]`` features are
    scalar columns):

    * ``observation.state.{left,right}_arm`` [J] joint positions, rad, and ``….velocities`` [J], rad/s;
    * ``observation.state.{left,right}_gripper`` [1] measured opening, 0 closed … 100 open;
    * ``observation.state.{left,right}_ee_pose`` [7] x, y, z (m, robot base) and quaternion x, y, z, w;
    * ``observation.state.torso`` [4], rad, and ``observation.state.torso.velocities`` [4], rad/s;
    * ``observation.state.chassis`` [3] wheel-module steering angles, rad;
      ``observation.state.chassis.velocities`` [3] robot-frame twist (m/s, m/s, rad/s);
      ``observation.state.chassis.imu`` [10] orientation quaternion x, y, z, w, angular velocity
      (rad/s, 3), linear acceleration with gravity (m/s², 3);
    * ``action.{left,right}_arm`` [J] joint targets (the next frame's positions), rad;
      ``action.{left,right}_gripper`` [1] command, 0 closed … 100 open;
      ``action.chassis.velocities`` [6] linear x, linear y, angular z, then 3 zeros;
      ``action.torso.velocities`` [6] trunk twist: linear x, y, z (m/s), angular x, y, z (rad/s);
    * int64 [1]: ``coarse_task_index``, ``coarse_quality_index``, ``quality_index`` (and the
      default ``task_index``) index ``tasks``;
    * videos ``observation.images.head_rgb``, ``head_right_rgb``, ``left_wrist_rgb``,
      ``right_wrist_rgb`` (default AV1, 160x96 head, 96x96 wrists).

    BEHAVIOR-1K features (float32, names ``null``): ``observation.state`` [256] with left
    end-effector 186:189, quaternion 189:193, finger positions 193:195 (m), right 225:228,
    228:232, 232:234, torso joints 236:240 and velocities 240:244, base joints x, y, yaw 244:247
    (world frame of the first pose) and their velocities 253:256, left arm joints 158:165, right
    197:204, robot-frame linear / angular velocity 152:155 / 155:158, every other entry 0;
    ``action`` [23]: base twist 0:3, torso joint targets 3:7, left arm targets 7:14, left gripper
    14, right arm 15:22, right gripper 22 (−1 closed … 1 open); videos
    ``observation.images.rgb.head``, ``.rgb.left_wrist``, ``.rgb.right_wrist`` (default HEVC,
    144x144 head, 96x96 wrists). ``episode_index = task_id * 10000 + n`` with ``task_id`` the
    scenario's position in :data:`phaselabel.datasets.synthetic.SCENARIOS` and ``n = 10, 20, …``
    in the order given; the task index is the task id.

    Args:
        items: generated episodes (the same fps for all), written in this order.
        root: dataset folder; created, and it must not exist or be empty.
        version: ``v2.1`` or ``v3.0``.
        layout: ``galaxea`` or ``behavior1k``.
        codec: ``av1``, ``hevc`` or ``h264``; ``None`` = the layout's (Galaxea AV1, BEHAVIOR HEVC).
        video_size: ``(width, height)`` in pixels for every camera (even, >= 16);
            ``None`` = the layout's small defaults.
        videos: write the cameras (``False``: no video features at all).
        robot: ``r1lite`` or ``r1pro``; ``None`` = R1 Lite for Galaxea, R1 Pro for BEHAVIOR
            (which only has the R1 Pro).
        crf: encoder constant rate factor; ``None`` = the encoder's default.
        gop_s: keyframe interval, seconds (LeRobot's own encoder uses 2 frames); ``None`` = encoder default.
        chunks_size: v2.1: episodes per chunk folder; v3.0: files per chunk folder
            (default 1000; BEHAVIOR-1K v2.1 always uses 10000).
        episodes_per_file: v3.0: at most this many episodes per parquet file and per mp4.
        episodes_per_video_file: v3.0: at most this many episodes per mp4 (default: ``episodes_per_file``).
        data_files_size_in_mb: v3.0: a new parquet file starts when adding the next episode would
            pass this size, MB (stored in ``info.json``).
        missing_videos: episode indices (as written) whose video files are left out while
            ``info.json`` still declares them (v3.0: only whole packed files; see
            :func:`~phaselabel.testing.lerobot_files.write_plan`).

    Returns:
        The dataset root.

    Raises:
        ConfigError: an invalid argument or combination (the message names it).
        DatasetError: ``root`` exists and is not empty, or an episode lacks a stream the layout needs.
        VideoError: the encoder failed or is missing.
    """
    if layout not in LAYOUTS:
        raise ConfigError(f"write_lerobot layout must be one of {', '.join(LAYOUTS)}, got {layout!r}")
    if robot is not None and robot not in ("r1lite", "r1pro"):
        raise ConfigError(f"write_lerobot robot must be 'r1lite', 'r1pro' or None, got {robot!r}")
    if layout == "behavior1k" and robot == "r1lite":
        raise ConfigError("write_lerobot: the behavior1k layout only has the R1 Pro robot; use robot='r1pro' or None")

    def check_chunks() -> None:
        task_chunks = _behavior_chunks_size()
        if layout == "behavior1k" and version == "v2.1" and chunks_size not in (None, task_chunks):
            raise ConfigError(
                f"write_lerobot: behavior1k v2.1 chunks are tasks (chunks_size {task_chunks}), got {chunks_size}"
            )

    def plan(fps: float) -> Plan:
        if layout == "galaxea":
            return _galaxea_plan(items, fps, robot or "r1lite", video_size, chunks_size or DEFAULT_CHUNKS_SIZE)
        return _behavior_plan(items, fps, video_size, version, chunks_size)

    return write_layout(
        items,
        root,
        plan,
        who="write_lerobot",
        layout=layout,
        version=version,
        codec=codec if codec is not None else ("av1" if layout == "galaxea" else "hevc"),
        video_size=video_size,
        videos=videos,
        crf=crf,
        gop_s=gop_s,
        chunks_size=chunks_size,
        episodes_per_file=episodes_per_file,
        episodes_per_video_file=episodes_per_video_file,
        data_files_size_in_mb=data_files_size_in_mb,
        missing_videos=missing_videos,
        check_arguments=check_chunks,
    )


def write_sample(root: str | Path) -> Path:
    """Write the bundled demo dataset: the ``kitchen`` scenario, seed 0, at 15 Hz.

    Galaxea layout, LeRobot v2.1, one episode of 1503 frames (100.2 s) with four tiny AV1
    cameras (160x96 head, 96x96 wrists); about 2.4 MB in all.

    Args:
        root: dataset folder; created, and it must not exist or be empty.

    Returns:
        The dataset root.
    """
    return write_lerobot([generate("kitchen", seed=0, fps=15.0)], root, version="v2.1", layout="galaxea")


def _no_check() -> None:
    """A check that passes."""


def write_layout(
    items: Sequence[SyntheticEpisode],
    root: str | Path,
    make_plan: Callable[[float], Plan],
    *,
    who: str,
    layout: str,
    version: Version,
    codec: str,
    video_size: tuple[int, int] | None,
    videos: bool,
    crf: int | None,
    gop_s: float | None,
    chunks_size: int | None,
    episodes_per_file: int | None,
    episodes_per_video_file: int | None,
    data_files_size_in_mb: float,
    missing_videos: Collection[int],
    check_arguments: Callable[[], None] = _no_check,
    check_items: Callable[[], None] = _no_check,
    logger: logging.Logger = log,
) -> Path:
    """Write a dataset as every layout writer does (:func:`write_lerobot`, ``joint_layouts.write_joint_dataset``).

    In this order: check the write options every layout shares (naming the writer ``who``), run the
    layout's ``check_arguments``, find the episodes' common frame rate, run ``check_items``, check that
    ``root`` is new or empty, plan the dataset with ``make_plan(fps)``, drop its cameras when not
    ``videos``, write it (:func:`~phaselabel.testing.lerobot_files.write_plan`) and log that to ``logger``.
    The options are the writers' own (see :func:`write_lerobot`); ``chunks_size`` ``None`` = 1000.

    Returns:
        The dataset root.

    Raises:
        ConfigError: an invalid option, or what the checks raise.
        DatasetError: ``root`` exists and is not empty, or what the checks or the plan raise.
        VideoError: the encoder failed or is missing.
    """
    check_write_options(
        who,
        version=version,
        codec=codec,
        video_size=video_size,
        gop_s=gop_s,
        chunks_size=chunks_size,
        episodes_per_file=episodes_per_file,
        episodes_per_video_file=episodes_per_video_file,
        data_files_size_in_mb=data_files_size_in_mb,
    )
    check_arguments()
    fps = common_fps(items, who=who)
    check_items()
    target = new_dataset_root(root)
    plan = make_plan(fps)
    if not videos:
        plan.cameras = []
    write_plan(
        plan,
        target,
        version=version,
        options=VideoOptions(codec=codec, crf=crf, gop_s=gop_s),
        chunks_size=chunks_size or DEFAULT_CHUNKS_SIZE,
        episodes_per_file=episodes_per_file,
        episodes_per_video_file=episodes_per_video_file,
        data_files_size_in_mb=data_files_size_in_mb,
        missing_videos=missing_videos,
    )
    logger.info("wrote %s %s dataset with %d episode(s) to %s", layout, version, len(plan.episodes), target)
    return target


# ---------------------------------------------------------------- validation helpers
def _need(ep: Episode, value: FloatArray | None, name: str) -> FloatArray:
    if value is None:
        raise DatasetError(
            "the stream is missing; the layout needs it", episode=ep.episode_id, field=name, fix="generate it"
        )
    return np.asarray(value, dtype=np.float64)


# ---------------------------------------------------------------- kinematic helpers
def _grad(a: FloatArray, ts: FloatArray) -> FloatArray:
    """Time derivative along frames (central differences), per second."""
    return np.asarray(np.gradient(a, ts, axis=0), dtype=np.float64)


def _next(a: FloatArray) -> FloatArray:
    """The next frame's values (the last frame repeats): absolute position targets."""
    return np.concatenate([a[1:], a[-1:]], axis=0)


def _arm_joints(ep: Episode, arm: Arm, joints: int) -> FloatArray:
    """(T, joints) arm joint positions; the R1 Pro's 7th joint is a fixed blend of two synthetic joints."""
    q = _need(ep, ep.arm_q(arm), f"{arm}_arm_q")
    if joints == q.shape[1]:
        return q
    if joints == 7 and q.shape[1] == 6:
        return np.concatenate([q, 0.5 * (q[:, 1:2] - q[:, 4:5])], axis=1)
    raise DatasetError(
        f"has {q.shape[1]} joints; cannot map them to {joints}", episode=ep.episode_id, field=f"{arm}_arm_q"
    )


def _ee_quat(ep: Episode, arm: Arm) -> FloatArray:
    """(T, 4) end-effector quaternion x, y, z, w: the episode's own, else pitched 0.9 rad down, yawed with the reach."""
    own = ep.left_ee_quat if arm == "left" else ep.right_ee_quat
    if own is not None:
        return np.asarray(own, dtype=np.float64)
    ee = _need(ep, ep.ee(arm), f"{arm}_ee")
    side = 1.0 if arm == "left" else -1.0
    yaw = 0.5 * np.arctan2(ee[:, 1] - side * 0.2, ee[:, 0] - 0.1)
    cz, sz = np.cos(yaw / 2.0), np.sin(yaw / 2.0)
    cp, sp = math.cos(0.45), math.sin(0.45)
    return np.stack([-sz * sp, cz * sp, sz * cp, cz * cp], axis=1)  # q_z(yaw) * q_y(pitch)


def _gripper_state_mm(ep: Episode, arm: Arm) -> FloatArray:
    """(T,) measured opening 0 … 100 (the command scaled when no measurement exists)."""
    state = ep.left_gripper_state if arm == "left" else ep.right_gripper_state
    if state is None:
        state = 100.0 * _need(ep, ep.gripper(arm), f"{arm}_gripper")
    return np.clip(np.asarray(state, dtype=np.float64), 0.0, 100.0)


def _base_velocity(ep: Episode) -> FloatArray:
    return np.zeros((ep.n_frames, 3)) if ep.base_velocity is None else np.asarray(ep.base_velocity, dtype=np.float64)


def _base_pose(ep: Episode) -> FloatArray:
    return np.zeros((ep.n_frames, 3)) if ep.base_pose is None else np.asarray(ep.base_pose, dtype=np.float64)


def _torso(ep: Episode) -> FloatArray:
    return np.zeros((ep.n_frames, 4)) if ep.torso is None else np.asarray(ep.torso, dtype=np.float64)


def _steering(velocity: FloatArray) -> FloatArray:
    """(T, 3) steering angles of three wheel modules (0.25 m from the centre, 120° apart), rad.

    A module's angle holds its last value while its wheel is slower than 0.02 m/s.
    """
    angles = np.deg2rad([0.0, 120.0, 240.0])
    rx, ry = 0.25 * np.cos(angles), 0.25 * np.sin(angles)
    vx = velocity[:, :1] - velocity[:, 2:3] * ry[None, :]
    vy = velocity[:, 1:2] + velocity[:, 2:3] * rx[None, :]
    steer = np.arctan2(vy, vx)
    moving = np.hypot(vx, vy) >= _STEER_MIN_MPS
    out = np.zeros_like(steer)
    for j in range(3):
        idx = np.where(moving[:, j], np.arange(steer.shape[0]), -1)
        last = np.maximum.accumulate(idx)
        out[:, j] = np.where(last >= 0, steer[np.maximum(last, 0), j], 0.0)
    return out


def _imu(ep: Episode) -> FloatArray:
    """(T, 10) orientation quaternion x, y, z, w (yaw only), angular velocity, linear acceleration with gravity."""
    ts = ep.timestamps
    v = _base_velocity(ep)
    yaw = _base_pose(ep)[:, 2]
    acc = _grad(v, ts)
    n = ep.n_frames
    zeros = np.zeros(n)
    return np.stack(
        [
            zeros,
            zeros,
            np.sin(yaw / 2.0),
            np.cos(yaw / 2.0),
            zeros,
            zeros,
            v[:, 2],
            acc[:, 0] - v[:, 2] * v[:, 1],
            acc[:, 1] + v[:, 2] * v[:, 0],
            np.full(n, _GRAVITY_MPS2),
        ],
        axis=1,
    )


def _trunk_twist(ep: Episode) -> FloatArray:
    """(T, 6) trunk twist: shoulder-centre linear velocity (m/s) and trunk pitch rate about y (rad/s)."""
    torso = _torso(ep)
    ts = ep.timestamps
    linear = _grad(shoulder_centre(torso, ep.n_frames), ts)
    pitch_rate = _grad(torso[:, 2] - torso[:, 0], ts)  # synthetic torso: q2 = crouch + pitch
    zeros = np.zeros(ep.n_frames)
    return np.stack([linear[:, 0], linear[:, 1], linear[:, 2], zeros, pitch_rate, zeros], axis=1)


# ---------------------------------------------------------------- skills from the ground truth
def _frame_at(ts: FloatArray, t_s: float) -> int:
    """First frame whose time is >= ``t_s`` (``T`` past the end)."""
    return int(np.searchsorted(ts, t_s - 1e-9, side="left"))


def _skills(item: SyntheticEpisode) -> list[_Skill]:
    """Pick, place, handover, base and torso activities of an episode, sorted by start frame."""
    ts = item.episode.timestamps
    n = item.episode.n_frames
    labels = item.truth.labels
    raw: list[_Skill] = []
    holds: dict[Arm, list[tuple[int, int, str | None]]] = {arm: [] for arm in ARMS}
    for arm in ARMS:
        pick: tuple[int, str | None] | None = None
        place: tuple[int, str | None] | None = None
        for row in labels.get(arm, ()):
            start, end = _frame_at(ts, row.start_s), _frame_at(ts, row.end_s)
            if row.label == "approach":
                pick = (start, row.target)
            elif row.label == "hold":
                holds[arm].append((start, end, row.target))
                if pick is not None:
                    raw.append(_Skill(pick[0], start, "pick", (arm,), pick[1]))
                    pick = None
                if place is None:
                    place = (start, row.target)
            elif row.label == "retract" and place is not None:
                raw.append(_Skill(place[0], end, "place", (arm,), place[1]))
                place = None
            elif row.label == "idle" and place is not None:
                raw.append(_Skill(place[0], start, "place", (arm,), place[1]))
                place = None
        if pick is not None:
            raw.append(_Skill(pick[0], n, "pick", (arm,), pick[1]))
        if place is not None:
            raw.append(_Skill(place[0], n, "place", (arm,), place[1]))
    skills: list[_Skill] = []
    taken: set[int] = set()  # the receiver's picks, part of a handover
    for s in raw:  # a place during which the other hand starts holding the same object is a handover
        other: Arm = "right" if s.arms[0] == "left" else "left"
        takes = any(s.start < a < s.end and obj == s.target for a, _, obj in holds[other])
        if s.kind == "place" and takes:
            skills.append(_Skill(s.start, s.end, "handover", s.arms, s.target, other))
            taken.update(
                id(p)
                for p in raw
                if p.kind == "pick" and p.arms == (other,) and p.target == s.target and s.start < p.end <= s.end
            )
        else:
            skills.append(s)
    skills = [s for s in skills if id(s) not in taken]
    skills = _merge_bimanual(skills)
    for row in labels.get("base", ()):
        if row.label == "NAV":
            skills.append(_Skill(_frame_at(ts, row.start_s), _frame_at(ts, row.end_s), "nav", (), row.target))
    torso = item.episode.torso
    for start_s, end_s in item.truth.activity.get("torso", ()):
        a, b = _frame_at(ts, start_s), _frame_at(ts, end_s)
        if torso is not None and b > a:
            rise = float(torso[min(b, n - 1), 0] - torso[a, 0]) < 0.0  # the crouch joint decreases
            skills.append(_Skill(a, b, "torso", (), "raise" if rise else "lower"))
    return sorted((s for s in skills if s.end > s.start), key=lambda s: (s.start, s.end))


def _merge_bimanual(skills: list[_Skill]) -> list[_Skill]:
    """One two-handed skill where both arms pick (or place) the same object at overlapping times."""
    out: list[_Skill] = []
    used: set[int] = set()
    for i, s in enumerate(skills):
        if i in used:
            continue
        for j in range(i + 1, len(skills)):
            o = skills[j]
            if j in used or o.kind != s.kind or s.kind not in ("pick", "place") or o.target != s.target:
                continue
            if o.arms != s.arms and o.start < s.end and s.start < o.end:
                used.add(j)
                s = _Skill(min(s.start, o.start), max(s.end, o.end), s.kind, ARMS, s.target)
                break
        out.append(s)
    return out


def _owners(spans: Sequence[tuple[int, int]], n: int) -> IntArray:
    """Per frame, the span that started last among those covering it (-1 where none does)."""
    owner = np.full(n, -1, dtype=np.int64)
    start_of = np.full(n, -1, dtype=np.int64)
    for k, (a, b) in enumerate(spans):
        a, b = max(0, a), min(n, b)
        if b <= a:
            continue
        take = start_of[a:b] <= a
        owner[a:b][take] = k
        start_of[a:b][take] = a
    return owner


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Half-open ``[start, end)`` runs of True, as a list."""
    starts, ends = true_runs(mask)
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


# ---------------------------------------------------------------- galaxea layout
def _zh(obj: str | None) -> str:
    return _ZH_OBJECT.get(obj or "", obj or "物体")


def _galaxea_text(s: _Skill) -> str:
    """A subtask text ``中文@English``."""
    o = s.target or "object"
    if s.kind == "nav":
        return _NAV_TEXT.get(s.target or "", "移动底盘@move the base")
    if s.kind == "torso":
        return "升高躯干@raise the torso" if s.target == "raise" else "降低躯干@lower the torso"
    if s.kind == "handover" and s.partner is not None:
        giver = s.arms[0]
        zh = f"把{_zh(o)}从{_ZH_HAND[giver]}递到{_ZH_HAND[s.partner]}"
        return f"{zh}@hand the {o} from the {giver} hand to the {s.partner} hand"
    verb_zh, verb = ("抓取", "pick up") if s.kind == "pick" else ("放下", "put down")
    if len(s.arms) == 2:
        return f"双手{verb_zh}{_zh(o)}@{verb} the {o} with both hands"
    arm = s.arms[0]
    return f"用{_ZH_HAND[arm]}{verb_zh}{_zh(o)}@{verb} the {o} with the {arm} hand"


def _raw_file_name(item: SyntheticEpisode) -> str:
    return f"synthetic_{item.truth.scenario}_seed{item.truth.seed:04d}_{item.truth.fps:g}hz.mcap"


def _galaxea_features(joints: int) -> dict[str, Feature]:
    f: dict[str, Feature] = {}
    for arm in ARMS:
        names = [f"{arm}_arm_joint{i + 1}" for i in range(joints)]
        f[f"observation.state.{arm}_arm"] = Feature("float64", (joints,), names)
        f[f"observation.state.{arm}_arm.velocities"] = Feature("float64", (joints,), names)
    for arm in ARMS:
        f[f"observation.state.{arm}_gripper"] = Feature("float64", (1,), [f"{arm}_gripper"])
    for arm in ARMS:
        f[f"observation.state.{arm}_ee_pose"] = Feature("float64", (7,), ["x", "y", "z", "qx", "qy", "qz", "qw"])
    torso = [f"torso_joint{i + 1}" for i in range(4)]
    f["observation.state.torso"] = Feature("float64", (4,), torso)
    f["observation.state.torso.velocities"] = Feature("float64", (4,), torso)
    f["observation.state.chassis"] = Feature("float64", (3,), [f"wheel{i + 1}_steering" for i in range(3)])
    f["observation.state.chassis.velocities"] = Feature("float64", (3,), ["linear_x", "linear_y", "angular_z"])
    imu = ["orientation_x", "orientation_y", "orientation_z", "orientation_w"]
    imu += [f"angular_velocity_{a}" for a in "xyz"] + [f"linear_acceleration_{a}" for a in "xyz"]
    f["observation.state.chassis.imu"] = Feature("float64", (10,), imu)
    for arm in ARMS:
        f[f"action.{arm}_arm"] = Feature("float64", (joints,), [f"{arm}_arm_joint{i + 1}" for i in range(joints)])
    for arm in ARMS:
        f[f"action.{arm}_gripper"] = Feature("float64", (1,), [f"{arm}_gripper"])
    twist = ["linear_x", "linear_y", "angular_z", "unused_1", "unused_2", "unused_3"]
    f["action.chassis.velocities"] = Feature("float64", (6,), twist)
    trunk = [f"linear_{a}" for a in "xyz"] + [f"angular_{a}" for a in "xyz"]
    f["action.torso.velocities"] = Feature("float64", (6,), trunk)
    for key in ("coarse_task_index", "coarse_quality_index", "quality_index"):
        f[key] = Feature("int64", (1,), None)
    return f


def _galaxea_columns(ep: Episode, joints: int) -> dict[str, NDArray[Any]]:
    ts = ep.timestamps
    c: dict[str, NDArray[Any]] = {}
    q = {arm: _arm_joints(ep, arm, joints) for arm in ARMS}
    for arm in ARMS:
        c[f"observation.state.{arm}_arm"] = q[arm]
        c[f"observation.state.{arm}_arm.velocities"] = _grad(q[arm], ts)
    for arm in ARMS:
        c[f"observation.state.{arm}_gripper"] = _gripper_state_mm(ep, arm)
    for arm in ARMS:
        c[f"observation.state.{arm}_ee_pose"] = np.concatenate(
            [_need(ep, ep.ee(arm), f"{arm}_ee"), _ee_quat(ep, arm)], axis=1
        )
    torso = _torso(ep)
    c["observation.state.torso"] = torso
    c["observation.state.torso.velocities"] = _grad(torso, ts)
    velocity = _base_velocity(ep)
    c["observation.state.chassis"] = _steering(velocity)
    c["observation.state.chassis.velocities"] = velocity
    c["observation.state.chassis.imu"] = _imu(ep)
    for arm in ARMS:
        c[f"action.{arm}_arm"] = _next(q[arm])
    for arm in ARMS:
        c[f"action.{arm}_gripper"] = 100.0 * np.clip(_need(ep, ep.gripper(arm), f"{arm}_gripper"), 0.0, 1.0)
    c["action.chassis.velocities"] = np.concatenate([velocity, np.zeros_like(velocity)], axis=1)
    c["action.torso.velocities"] = _trunk_twist(ep)
    return c


def _galaxea_plan(
    items: Sequence[SyntheticEpisode],
    fps: float,
    robot: Robot,
    video_size: tuple[int, int] | None,
    chunks_size: int,
) -> Plan:
    joints = 7 if robot == "r1pro" else 6
    head = video_size or (160, 96)
    wrist = video_size or (96, 96)
    cameras = [
        Camera("observation.images.head_rgb", "head", *head),
        Camera("observation.images.head_right_rgb", "head_right", *head),
        Camera("observation.images.left_wrist_rgb", "left_wrist", *wrist),
        Camera("observation.images.right_wrist_rgb", "right_wrist", *wrist),
    ]
    registry: dict[str, int] = {}

    def task_id(text: str) -> int:
        return registry.setdefault(text, len(registry))

    episodes: list[EpisodeData] = []
    for k, item in enumerate(items):
        ep = item.episode
        n = ep.n_frames
        coarse = ep.task or item.truth.scenario
        coarse_id = task_id(coarse)
        quality_id = task_id(_QUALITY)
        skills = _skills(item)
        owner = _owners([(s.start, s.end) for s in skills], n)
        if (owner >= 0).any():  # frames between subtasks keep the previous one; leading frames the first
            idx = np.where(owner >= 0, np.arange(n), -1)
            last = np.maximum.accumulate(idx)
            last[last < 0] = int(np.argmax(owner >= 0))
            owner = owner[last]
            texts = [_galaxea_text(s) for s in skills]
            ids = np.array([task_id(t) for t in texts], dtype=np.int64)
            subtask = ids[owner]
            used = [texts[int(i)] for i in dict.fromkeys(owner.tolist())]
        else:
            subtask = np.full(n, coarse_id, dtype=np.int64)
            used = []
        columns = _galaxea_columns(ep, joints)
        columns["coarse_task_index"] = np.full(n, coarse_id, dtype=np.int64)
        columns["coarse_quality_index"] = np.full(n, quality_id, dtype=np.int64)
        columns["quality_index"] = np.full(n, quality_id, dtype=np.int64)
        episodes.append(
            EpisodeData(
                item=item,
                index=k,
                chunk=k // chunks_size,
                columns=columns,
                task_index=subtask,
                tasks=list(dict.fromkeys([coarse, *used])),
                extra={"raw_file_name": _raw_file_name(item)},
            )
        )
    return Plan(
        robot_type="R1Pro" if robot == "r1pro" else "R1Lite",
        fps=fps,
        features=_galaxea_features(joints),
        cameras=cameras,
        tasks={v: t for t, v in registry.items()},
        episodes=episodes,
        data_path=V2_DATA_PATH,
        video_path=V2_VIDEO_PATH,
        chunks_size=chunks_size,
    )


# ---------------------------------------------------------------- behavior1k layout
@cache
def _behavior_paths() -> PathSpec:
    """BEHAVIOR-1K's path templates and chunk size: the ``[paths]`` of the ``behavior1k`` profile."""
    return builtin_profile("behavior1k").paths


def _behavior_chunks_size() -> int:
    """Episodes per BEHAVIOR-1K chunk: a chunk is a task, ``episode_index = task_id * chunks_size + n``."""
    return int(_behavior_paths().chunks_size or DEFAULT_CHUNKS_SIZE)


def _behavior_state(ep: Episode) -> NDArray[np.float32]:
    n = ep.n_frames
    ts = ep.timestamps
    s = np.zeros((n, 256), dtype=np.float64)
    v = _base_velocity(ep)
    s[:, 152:154] = v[:, :2]
    s[:, 157] = v[:, 2]
    slots: tuple[tuple[Arm, int, int, int], ...] = (("left", 158, 186, 193), ("right", 197, 225, 232))
    for arm, q_at, ee_at, grip_at in slots:
        s[:, q_at : q_at + 7] = _arm_joints(ep, arm, 7)
        s[:, ee_at : ee_at + 3] = _need(ep, ep.ee(arm), f"{arm}_ee")
        s[:, ee_at + 3 : ee_at + 7] = _ee_quat(ep, arm)
        s[:, grip_at : grip_at + 2] = (_gripper_state_mm(ep, arm) / 2000.0)[:, None]  # per finger, m
    torso = _torso(ep)
    s[:, 236:240] = torso
    s[:, 240:244] = _grad(torso, ts)
    pose = _base_pose(ep)
    s[:, 244:247] = pose
    s[:, 253:256] = _grad(pose, ts)
    return s.astype(np.float32)


def _behavior_action(ep: Episode) -> NDArray[np.float32]:
    a = np.zeros((ep.n_frames, 23), dtype=np.float64)
    a[:, 0:3] = _base_velocity(ep)
    a[:, 3:7] = _next(_torso(ep))
    slots: tuple[tuple[Arm, int, int], ...] = (("left", 7, 14), ("right", 15, 22))
    for arm, q_at, grip_at in slots:
        a[:, q_at : q_at + 7] = _next(_arm_joints(ep, arm, 7))
        a[:, grip_at] = 2.0 * np.clip(_need(ep, ep.gripper(arm), f"{arm}_gripper"), 0.0, 1.0) - 1.0
    return a.astype(np.float32)


def _object_id(name: str | None) -> str:
    base = name or "object"
    return f"{base}_{zlib.crc32(base.encode()) % 90 + 10}"


def _behavior_entries(
    spans: Sequence[tuple[int, int]],
    n: int,
    make: Callable[[int], dict[str, Any]],
    prefix: str,
    *,
    force_split: Callable[[list[list[tuple[int, int]]]], list[list[tuple[int, int]]]] | None = None,
) -> list[dict[str, Any]]:
    """Annotation entries of sequential spans: a span that starts later interrupts the one it overlaps.

    Args:
        spans: ``[start, end)`` frames of each entry.
        n: number of frames.
        make: the entry's fields (without index and ``frame_duration``) for span ``k``.
        prefix: ``skill`` or ``primitive`` (the index key is ``{prefix}_idx``).
        force_split: called with every span's frame runs when no span was interrupted; may split one.

    Returns:
        Entries ordered by first frame; ``frame_duration`` is ``[start, end]`` or, for an
        interrupted entry, a list of such intervals (half-open frames).
    """
    owner = _owners(spans, n)
    runs = [_runs(owner == k) for k in range(len(spans))]
    if force_split is not None and not any(len(r) > 1 for r in runs):
        runs = force_split(runs)
    entries = []
    order = sorted((k for k in range(len(spans)) if runs[k]), key=lambda k: runs[k][0][0])
    for i, k in enumerate(order):
        entry = {f"{prefix}_idx": i, **make(k)}
        entry["frame_duration"] = list(runs[k][0]) if len(runs[k]) == 1 else [list(r) for r in runs[k]]
        entries.append(entry)
    return entries


def _behavior_annotation(item: SyntheticEpisode, task_id: int, episode_index: int) -> dict[str, Any]:
    """The episode's annotation document: ``skill_annotation[]`` and ``primitive_annotation[]``."""
    ep = item.episode
    n = ep.n_frames
    ts = ep.timestamps
    surfaces = [o for o in ep.objects if o in _SURFACES]
    surface = _object_id("table" if "table" in surfaces else (surfaces[0] if surfaces else "table"))
    skills = [s for s in _skills(item) if s.kind != "torso"]

    def coordinated(s: _Skill) -> bool:
        if len(s.arms) == 2 or s.kind == "handover":
            return True
        return any(
            o is not s
            and o.target == s.target
            and o.kind in ("handover", "pick", "place")
            and set(o.arms) != set(s.arms)
            and o.start < s.end
            and s.start < o.end
            for o in skills
        )

    def skill(k: int) -> dict[str, Any]:
        s = skills[k]
        if s.kind == "nav":
            later = [o for o in skills if o.start >= s.start and o.kind == "pick"]
            goal = _object_id(later[0].target) if later else surface
            return {
                "skill_id": "move_to",
                "skill_description": ["move to"],
                "skill_type": ["navigation"],
                "object_id": [[goal]],
                "manipulating_object_id": [],
            }
        obj = _object_id(s.target)
        desc = {"pick": "pick up from", "place": "place on", "handover": "hand over"}[s.kind]
        return {
            "skill_id": desc.replace(" ", "_"),
            "skill_description": [desc],
            "skill_type": ["coordinated" if coordinated(s) else "uncoordinated"],
            "object_id": [[obj] if s.kind == "handover" else [obj, surface]],
            "manipulating_object_id": [obj],
        }

    def split_longest(runs: list[list[tuple[int, int]]]) -> list[list[tuple[int, int]]]:
        """Interrupt the one-arm skill holding its arm's longest pause strictly inside it, at that pause."""
        best: tuple[int, int, int, int] | None = None  # (gap length, skill, gap start, gap end)
        for k, s in enumerate(skills):
            if len(s.arms) != 1 or len(runs[k]) != 1:
                continue
            a, b = runs[k][0]
            active = np.zeros(n, dtype=bool)
            for start_s, end_s in item.truth.activity.get(s.arms[0], ()):
                active[_frame_at(ts, start_s) : _frame_at(ts, end_s)] = True
            for g0, g1 in _runs(~active[a:b]):
                if g0 > 0 and a + g1 < b and (best is None or g1 - g0 > best[0]):
                    best = (g1 - g0, k, a + g0, a + g1)
        if best is not None:
            _, k, g0, g1 = best
            (a, b) = runs[k][0]
            runs[k] = [(a, g0), (g1, b)]
        return runs

    skill_entries = _behavior_entries([(s.start, s.end) for s in skills], n, skill, "skill", force_split=split_longest)

    prims: list[tuple[int, int, str, str, str | None]] = []  # start, end, description, type, object
    names = {"approach": "reach", "grasp": "grasp", "hold": "move", "release": "release", "retract": "retract"}
    for arm in ARMS:
        for row in item.truth.labels.get(arm, ()):
            if row.label in names:
                a, b = _frame_at(ts, row.start_s), _frame_at(ts, row.end_s)
                host = [s for s in skills if arm in s.arms and s.start <= a < s.end]
                kind = "coordinated" if host and coordinated(host[0]) else "uncoordinated"
                prims.append((a, b, names[row.label], kind, row.target))
    for row in item.truth.labels.get("base", ()):
        if row.label == "NAV":
            prims.append((_frame_at(ts, row.start_s), _frame_at(ts, row.end_s), "navigate", "navigation", None))
    prims = sorted((p for p in prims if p[1] > p[0]), key=lambda p: (p[0], p[1]))

    def primitive(k: int) -> dict[str, Any]:
        _, _, desc, kind, obj = prims[k]
        return {
            "primitive_id": desc,
            "primitive_description": [desc],
            "primitive_type": [kind],
            "object_id": [[_object_id(obj)]] if obj else [],
            "manipulating_object_id": [_object_id(obj)] if obj and desc != "reach" else [],
        }

    prim_entries = _behavior_entries([(p[0], p[1]) for p in prims], n, primitive, "primitive")
    return {
        "task_name": item.truth.scenario,
        "task_id": task_id,
        "episode_index": episode_index,
        "meta_data": {"task_duration": n, "valid_duration": [0, n], "fps": item.episode.fps},
        "skill_annotation": skill_entries,
        "primitive_annotation": prim_entries,
    }


def _behavior_plan(
    items: Sequence[SyntheticEpisode],
    fps: float,
    video_size: tuple[int, int] | None,
    version: Version,
    chunks_size: int | None,
) -> Plan:
    task_chunks = _behavior_chunks_size()
    head = video_size or (144, 144)
    wrist = video_size or (96, 96)
    cameras = [
        Camera("observation.images.rgb.head", "head", *head),
        Camera("observation.images.rgb.left_wrist", "left_wrist", *wrist),
        Camera("observation.images.rgb.right_wrist", "right_wrist", *wrist),
    ]
    per_task: dict[int, int] = {}
    numbered = []
    for item in items:
        scenario = item.truth.scenario
        tid = SCENARIOS.index(scenario) if scenario in SCENARIOS else 50 + zlib.crc32(scenario.encode()) % 950
        per_task[tid] = per_task.get(tid, 0) + 1
        numbered.append((tid * task_chunks + 10 * per_task[tid], tid, item))
    numbered.sort(key=lambda x: x[0])
    tasks: dict[int, str] = {}
    episodes = []
    for index, tid, item in numbered:
        text = item.episode.task or item.truth.scenario
        tasks.setdefault(tid, text)
        n = item.episode.n_frames
        episodes.append(
            EpisodeData(
                item=item,
                index=index,
                chunk=tid,
                columns={"observation.state": _behavior_state(item.episode), "action": _behavior_action(item.episode)},
                task_index=np.full(n, tid, dtype=np.int64),
                tasks=[tasks[tid]],
                annotation=(
                    str(_behavior_paths().annotation).format(episode_chunk=index // task_chunks, episode_index=index),
                    _behavior_annotation(item, tid, index),
                ),
            )
        )
    return Plan(
        robot_type="R1Pro",
        fps=fps,
        features={"observation.state": Feature("float32", (256,)), "action": Feature("float32", (23,))},
        cameras=cameras,
        tasks=dict(sorted(tasks.items())),
        episodes=episodes,
        data_path=str(_behavior_paths().data),
        video_path=str(_behavior_paths().video),
        chunks_size=task_chunks if version == "v2.1" else (chunks_size or DEFAULT_CHUNKS_SIZE),
    )
