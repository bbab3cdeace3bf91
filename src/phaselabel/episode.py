"""The Episode record (design §1): the one in-memory type every dataset adapter produces.

Build episodes with :meth:`Episode.build`, which validates every stream and
repairs what may be repaired (short NaN gaps, gripper values marginally
outside [0, 1]); every repair is recorded in :attr:`Episode.repairs`.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from phaselabel._shared.arrays import FloatArray
from phaselabel._shared.runs import true_runs
from phaselabel.config import EpisodeConfig
from phaselabel.errors import EpisodeError

__all__ = [
    "ARMS",
    "CARTESIAN_ARM_SIGNALS",
    "Arm",
    "ArmSignal",
    "Episode",
    "FrameSource",
    "ReferenceAnnotation",
    "base_pose_from_velocity",
    "base_velocity_from_pose",
]

log = logging.getLogger(__name__)

Arm = Literal["left", "right"]
#: What closes at the end of an arm.
Effector = Literal["gripper", "hand"]
EFFECTORS: tuple[Effector, ...] = ("gripper", "hand")
ARMS: tuple[Arm, Arm] = ("left", "right")
#: What drives an arm's activity: a recorded end-effector pose (``ee``), one computed from the joints by
#: forward kinematics (``fk``, design §2.6) or the joint positions themselves (``joints``).
ArmSignal = Literal["ee", "fk", "joints"]
#: The arm signals that are end-effector positions in metres (segmented per x, y, z axis).
CARTESIAN_ARM_SIGNALS: tuple[ArmSignal, ...] = ("ee", "fk")


class FrameSource(Protocol):
    """Lazy access to one camera's frames by time (seconds from the episode start)."""

    def frames_at(self, times_s: Sequence[float]) -> list[NDArray[np.uint8]]:
        """Return one (H, W, 3) uint8 RGB image per requested time."""
        ...


@dataclass(frozen=True, kw_only=True)
class ReferenceAnnotation:
    """One interval of a dataset's own annotation, kept for comparison only.

    Attributes:
        start_s: interval start, seconds from the episode start.
        end_s: interval end (exclusive), seconds.
        text: the annotation text.
        level: which annotation layer it came from (e.g. ``"subtask"``, ``"task"``).
    """

    start_s: float
    end_s: float
    text: str
    level: str = "subtask"


@dataclass(frozen=True, kw_only=True)
class Episode:
    """One recorded demonstration, with every signal sampled on ``timestamps``.

    Arrays have ``T`` rows. Positions are metres in the robot-base frame, angles
    radians, gripper commands normalised to 0 = closed … 1 = open. Optional
    streams are ``None``. Use :meth:`build` rather than the constructor.

    Attributes:
        episode_id: stable identifier used in every message.
        episode_index: integer index in the dataset (output folder name).
        fps: nominal frame rate, Hz.
        timestamps: (T,) seconds from the episode start, strictly increasing.
        task: task instruction text.
        left_ee, right_ee: (T, 3) end-effector positions, m.
        left_ee_quat, right_ee_quat: (T, 4) end-effector orientation quaternions (x, y, z, w).
        left_arm_q, right_arm_q: (T, k) arm joint positions, rad.
        left_gripper, right_gripper: (T,) normalised gripper commands.
        left_gripper_state, right_gripper_state: (T,) measured gripper state; normalised like the command
            (0 = closed … 1 = open) when the dataset's closed/open values are known, else raw units.
        left_effector, right_effector: what closes at the end of each arm: a parallel ``gripper`` or a
            dexterous ``hand`` (whose closure was reduced from several finger joints).
        base_velocity: (T, 3) robot-frame forward m/s, lateral m/s, yaw rate rad/s.
        base_pose: (T, 3) planar pose x m, y m, yaw rad (yaw unwrapped).
        base_measured: which base stream was recorded (the other is derived).
        torso: (T, k) torso joint positions, rad.
        cameras: camera name (``head``, ``left_wrist``, ``right_wrist``) to lazy frame source.
        objects: task-relevant object inventory.
        reference: the dataset's own annotations (never an input to labelling).
        repairs: human-readable notes: what the reader left out or assumed (``notes`` of :meth:`build`), then
            every repair made while building.
        source: free-form description of where the episode came from.
        arm_kinematics: per arm whose ``{arm}_ee`` (and quaternion) was computed from its joints by forward
            kinematics, what computed it: robot, frames, joint pairs
            (:meth:`~phaselabel.kinematics.ArmKinematics.describe`); such an arm's signal is ``fk``.
    """

    episode_id: str
    episode_index: int
    fps: float
    timestamps: FloatArray
    task: str = ""
    left_ee: FloatArray | None = None
    right_ee: FloatArray | None = None
    left_ee_quat: FloatArray | None = None
    right_ee_quat: FloatArray | None = None
    left_arm_q: FloatArray | None = None
    right_arm_q: FloatArray | None = None
    left_gripper: FloatArray | None = None
    right_gripper: FloatArray | None = None
    left_gripper_state: FloatArray | None = None
    right_gripper_state: FloatArray | None = None
    left_effector: Effector = "gripper"
    right_effector: Effector = "gripper"
    base_velocity: FloatArray | None = None
    base_pose: FloatArray | None = None
    base_measured: Literal["velocity", "pose"] | None = None
    torso: FloatArray | None = None
    cameras: Mapping[str, FrameSource] = field(default_factory=dict)
    objects: tuple[str, ...] = ()
    reference: tuple[ReferenceAnnotation, ...] = ()
    repairs: tuple[str, ...] = ()
    source: str = ""
    arm_kinematics: Mapping[Arm, Mapping[str, object]] = field(default_factory=dict)

    # ------------------------------------------------------------------ access
    @property
    def n_frames(self) -> int:
        """Number of frames ``T``."""
        return int(self.timestamps.shape[0])

    @property
    def duration_s(self) -> float:
        """Episode duration: last timestamp plus one frame period, seconds."""
        return float(self.timestamps[-1] - self.timestamps[0] + 1.0 / self.fps)

    def ee(self, arm: Arm) -> FloatArray | None:
        """End-effector positions of ``arm`` or ``None``."""
        return self.left_ee if arm == "left" else self.right_ee

    def arm_q(self, arm: Arm) -> FloatArray | None:
        """Arm joint positions of ``arm`` or ``None``."""
        return self.left_arm_q if arm == "left" else self.right_arm_q

    def gripper(self, arm: Arm) -> FloatArray | None:
        """Normalised gripper command of ``arm`` or ``None``."""
        return self.left_gripper if arm == "left" else self.right_gripper

    def arm_signal(self, arm: Arm) -> ArmSignal | None:
        """Which signal drives ``arm``'s activity: its end-effector pose (recorded, or by FK), else its joints."""
        if self.ee(arm) is not None:
            return "fk" if arm in self.arm_kinematics else "ee"
        if self.arm_q(arm) is not None:
            return "joints"
        return None

    @property
    def arms(self) -> tuple[Arm, ...]:
        """The arms this episode has a motion signal for."""
        return tuple(a for a in ARMS if self.arm_signal(a) is not None)

    def close(self) -> None:
        """Release what the camera sources hold open (video decoders); they reopen lazily if used again."""
        for camera in self.cameras.values():
            close = getattr(camera, "close", None)
            if callable(close):
                close()

    def frame_time(self, frame: int) -> float:
        """Time of ``frame`` in seconds; ``frame == T`` gives the episode end."""
        if frame >= self.n_frames:
            return float(self.timestamps[-1] + 1.0 / self.fps)
        return float(self.timestamps[frame])

    # ------------------------------------------------------------------ build
    @classmethod
    def build(
        cls,
        *,
        episode_id: str,
        fps: float,
        timestamps: ArrayLike | None = None,
        episode_index: int = 0,
        config: EpisodeConfig | None = None,
        left_ee: ArrayLike | None = None,
        right_ee: ArrayLike | None = None,
        left_ee_quat: ArrayLike | None = None,
        right_ee_quat: ArrayLike | None = None,
        left_arm_q: ArrayLike | None = None,
        right_arm_q: ArrayLike | None = None,
        left_gripper: ArrayLike | None = None,
        right_gripper: ArrayLike | None = None,
        left_gripper_state: ArrayLike | None = None,
        right_gripper_state: ArrayLike | None = None,
        left_effector: Effector = "gripper",
        right_effector: Effector = "gripper",
        base_velocity: ArrayLike | None = None,
        base_pose: ArrayLike | None = None,
        torso: ArrayLike | None = None,
        cameras: Mapping[str, FrameSource] | None = None,
        task: str = "",
        objects: Sequence[str] = (),
        reference: Sequence[ReferenceAnnotation] = (),
        source: str = "",
        n_frames: int | None = None,
        notes: Sequence[str] = (),
        arm_kinematics: Mapping[Arm, Mapping[str, object]] | None = None,
    ) -> Episode:
        """Validate, repair and assemble an episode.

        Args:
            episode_id: identifier used in error messages.
            fps: nominal frame rate, Hz (> 0).
            timestamps: (T,) seconds; if omitted, ``arange(T) / fps`` with ``T`` taken from
                ``n_frames`` or the first given stream.
            config: validation settings (NaN-gap interpolation, gripper tolerance).
            n_frames: expected ``T`` when no timestamps are given.
            notes: the reader's notes on this episode (streams, cameras or annotations left out, values
                assumed); kept first in :attr:`repairs`.
            arm_kinematics: per arm whose end-effector pose came from forward kinematics, its provenance.
            Other arguments: the streams documented on :class:`Episode`.

        Raises:
            EpisodeError: naming the episode and field for wrong shapes, NaN/inf runs longer
                than ``config.max_nan_gap_s``, non-increasing or duplicated timestamps, a
                gripper outside its range, or no arm motion signal at all.
        """
        cfg = config or EpisodeConfig()
        eid = str(episode_id)
        if not (isinstance(fps, (int, float)) and np.isfinite(fps) and fps > 0):
            raise EpisodeError(eid, "fps", f"must be a positive finite number, got {fps!r}")
        fps = float(fps)
        repairs: list[str] = [str(n) for n in notes]
        streams_in = {
            "left_ee": (left_ee, 3),
            "right_ee": (right_ee, 3),
            "left_ee_quat": (left_ee_quat, 4),
            "right_ee_quat": (right_ee_quat, 4),
            "left_arm_q": (left_arm_q, None),
            "right_arm_q": (right_arm_q, None),
            "left_gripper": (left_gripper, 0),
            "right_gripper": (right_gripper, 0),
            "left_gripper_state": (left_gripper_state, 0),
            "right_gripper_state": (right_gripper_state, 0),
            "base_velocity": (base_velocity, 3),
            "base_pose": (base_pose, 3),
            "torso": (torso, None),
        }
        if timestamps is None:
            t_count = n_frames
            if t_count is None:
                for value, _ in streams_in.values():
                    if value is not None:
                        t_count = int(np.asarray(value).shape[0])
                        break
            if t_count is None:
                raise EpisodeError(eid, "timestamps", "no timestamps and no stream to infer the frame count from")
            ts = np.arange(t_count, dtype=np.float64) / fps
        else:
            ts = _timestamps(eid, timestamps, fps, cfg)
        t = ts.shape[0]
        arrays: dict[str, FloatArray | None] = {}
        for name, (value, width) in streams_in.items():
            arrays[name] = None if value is None else _stream(eid, name, value, t, width, fps, cfg, repairs)
        for arm in ARMS:
            g = arrays[f"{arm}_gripper"]
            if g is not None:
                arrays[f"{arm}_gripper"] = _gripper(eid, f"{arm}_gripper", g, cfg, repairs)
            if g is not None and arrays[f"{arm}_ee"] is None and arrays[f"{arm}_arm_q"] is None:
                raise EpisodeError(
                    eid,
                    f"{arm}_ee",
                    f"the {arm} gripper is given but the {arm} arm has no motion signal",
                    fix=f"map {arm}_ee (end-effector position) or {arm}_arm_q (joint positions)",
                )
        if all(arrays[f"{a}_ee"] is None and arrays[f"{a}_arm_q"] is None for a in ARMS):
            raise EpisodeError(
                eid,
                "left_ee/right_ee",
                "missing required stream: no arm has an end-effector pose or joint positions",
                fix="map at least one arm's end-effector position or joint positions",
            )
        fk = dict(arm_kinematics or {})
        for arm, provenance in fk.items():
            if arm not in ARMS or arrays[f"{arm}_ee"] is None:
                raise EpisodeError(
                    eid,
                    "arm_kinematics",
                    f"forward-kinematics provenance for {arm!r}, which has no end-effector position",
                    fix=f"give arm_kinematics only for arms whose {arm}_ee was computed from their joints",
                )
            fk[arm] = dict(provenance)
        measured: Literal["velocity", "pose"] | None = None
        bv, bp = arrays["base_velocity"], arrays["base_pose"]
        if bv is not None:
            measured = "velocity"
            if bp is None:
                arrays["base_pose"] = base_pose_from_velocity(bv, ts)
        elif bp is not None:
            measured = "pose"
            bp = bp.copy()
            bp[:, 2] = np.unwrap(bp[:, 2])
            arrays["base_pose"] = bp
            arrays["base_velocity"] = base_velocity_from_pose(bp, ts)
        for note in repairs:
            log.info("episode %s: %s", eid, note)
        return cls(
            episode_id=eid,
            episode_index=int(episode_index),
            fps=fps,
            timestamps=ts,
            task=task,
            base_measured=measured,
            cameras=dict(cameras or {}),
            objects=tuple(objects),
            reference=tuple(reference),
            repairs=tuple(repairs),
            source=source,
            left_effector=_effector(eid, "left_effector", left_effector),
            right_effector=_effector(eid, "right_effector", right_effector),
            arm_kinematics=fk,
            **arrays,
        )


def _effector(eid: str, name: str, value: object) -> Effector:
    if value not in EFFECTORS:
        raise EpisodeError(eid, name, f"must be one of {', '.join(EFFECTORS)}, got {value!r}")
    return value


def _timestamps(eid: str, value: ArrayLike, fps: float, cfg: EpisodeConfig) -> FloatArray:
    ts = np.asarray(value, dtype=np.float64)
    if ts.ndim != 1:
        raise EpisodeError(eid, "timestamps", f"must be one-dimensional, got shape {ts.shape}")
    if ts.shape[0] < 2:
        raise EpisodeError(eid, "timestamps", f"needs at least 2 frames, got {ts.shape[0]}")
    bad = ~np.isfinite(ts)
    if bad.any():
        raise EpisodeError(
            eid, "timestamps", f"{int(bad.sum())} non-finite value(s), first at frame {int(np.argmax(bad))}"
        )
    d = np.diff(ts)
    if (d <= 0).any():
        k = int(np.argmax(d <= 0))
        kind = "duplicated" if d[k] == 0 else "decreasing"
        raise EpisodeError(
            eid,
            "timestamps",
            f"must be strictly increasing; {kind} at frame {k + 1} ({ts[k]:.6f} s -> {ts[k + 1]:.6f} s)",
        )
    off = np.abs(d * fps - 1.0)
    if (off > cfg.timestamp_tolerance_frames).any():
        k = int(np.argmax(off > cfg.timestamp_tolerance_frames))
        log.warning(
            "episode %s: timestamps jump by %.3f s at frame %d (fps %.3g); frames may be missing", eid, d[k], k + 1, fps
        )
    return ts


def _stream(
    eid: str,
    name: str,
    value: ArrayLike,
    t: int,
    width: int | None,
    fps: float,
    cfg: EpisodeConfig,
    repairs: list[str],
) -> FloatArray:
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise EpisodeError(eid, name, f"is not numeric: {exc}") from None
    if width == 0:
        if a.ndim == 2 and a.shape[1] == 1:
            a = a[:, 0]
        if a.ndim != 1:
            raise EpisodeError(eid, name, f"expected shape ({t},), got {a.shape}")
    else:
        if a.ndim != 2:
            expected = f"({t}, {width})" if width else f"({t}, k)"
            raise EpisodeError(eid, name, f"expected shape {expected}, got {a.shape}")
        if width is not None and a.shape[1] != width:
            raise EpisodeError(eid, name, f"expected shape ({t}, {width}), got {a.shape}")
        if a.shape[1] == 0:
            raise EpisodeError(eid, name, f"has no columns (shape {a.shape})")
    if a.shape[0] != t:
        raise EpisodeError(eid, name, f"has {a.shape[0]} rows but the episode has {t} timestamps")
    bad = ~np.isfinite(a)
    if bad.any():
        a = _interpolate_gaps(eid, name, a, bad, fps, cfg, repairs)
    return a


def _interpolate_gaps(
    eid: str,
    name: str,
    a: FloatArray,
    bad: NDArray[np.bool_],
    fps: float,
    cfg: EpisodeConfig,
    repairs: list[str],
) -> FloatArray:
    """Linearly fill NaN/inf runs no longer than ``cfg.max_nan_gap_s``; longer runs are errors."""
    max_run = int(np.floor(cfg.max_nan_gap_s * fps + 1e-9))
    cols = a.reshape(a.shape[0], -1)
    badc = bad.reshape(a.shape[0], -1)
    idx = np.arange(a.shape[0])
    for j in range(cols.shape[1]):
        m = badc[:, j]
        if not m.any():
            continue
        starts, ends = true_runs(m)
        longest = int((ends - starts).max())
        if longest > max_run or m.all():
            k = int(np.argmax(ends - starts))
            raise EpisodeError(
                eid,
                name,
                f"{longest} consecutive NaN/inf samples in column {j} from frame {int(starts[k])} "
                f"(longer than max_nan_gap_s={cfg.max_nan_gap_s} s = {max_run} frames)",
                fix="raise EpisodeConfig.max_nan_gap_s or clean the data",
            )
        cols[m, j] = np.interp(idx[m], idx[~m], cols[~m, j])
        repairs.append(
            f"{name}[:, {j}]: interpolated {int(m.sum())} NaN/inf sample(s) in {len(starts)} gap(s)"
            if a.ndim > 1
            else f"{name}: interpolated {int(m.sum())} NaN/inf sample(s) in {len(starts)} gap(s)"
        )
    return np.asarray(cols.reshape(a.shape), dtype=np.float64)


def _gripper(eid: str, name: str, g: FloatArray, cfg: EpisodeConfig, repairs: list[str]) -> FloatArray:
    lo, hi = float(g.min()), float(g.max())
    tol = cfg.gripper_range_tolerance
    if lo < -tol or hi > 1 + tol:
        k = int(np.argmax((g < -tol) | (g > 1 + tol)))
        raise EpisodeError(
            eid,
            name,
            f"normalised gripper command must lie in [0, 1] (0 = closed, 1 = open); frame {k} is {g[k]:.4g}",
            fix="set the gripper's closed/open values in the field mapping",
        )
    if lo < 0 or hi > 1:
        repairs.append(f"{name}: clipped values within {tol} of [0, 1]")
        g = np.clip(g, 0.0, 1.0)
    return g


def base_pose_from_velocity(velocity: FloatArray, timestamps: FloatArray) -> FloatArray:
    """Integrate robot-frame base velocity (forward, lateral, yaw rate) to a planar pose.

    Args:
        velocity: (T, 3) forward m/s, lateral m/s, yaw rate rad/s in the robot frame.
        timestamps: (T,) seconds.

    Returns:
        (T, 3) x m, y m, yaw rad in the frame of the first pose (trapezoidal yaw, forward Euler position).
    """
    dt = np.diff(timestamps, prepend=timestamps[0])
    yaw = np.concatenate(([0.0], np.cumsum(0.5 * (velocity[1:, 2] + velocity[:-1, 2]) * dt[1:])))
    c, s = np.cos(yaw), np.sin(yaw)
    vx = c * velocity[:, 0] - s * velocity[:, 1]
    vy = s * velocity[:, 0] + c * velocity[:, 1]
    x = np.concatenate(([0.0], np.cumsum(0.5 * (vx[1:] + vx[:-1]) * dt[1:])))
    y = np.concatenate(([0.0], np.cumsum(0.5 * (vy[1:] + vy[:-1]) * dt[1:])))
    return np.stack([x, y, yaw], axis=1)


def base_velocity_from_pose(pose: FloatArray, timestamps: FloatArray) -> FloatArray:
    """Differentiate a planar pose (x, y, unwrapped yaw) to robot-frame velocity.

    Args:
        pose: (T, 3) x m, y m, yaw rad (unwrapped).
        timestamps: (T,) seconds.

    Returns:
        (T, 3) forward m/s, lateral m/s, yaw rate rad/s (central differences).
    """
    d = np.gradient(pose, timestamps, axis=0)
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    fwd = c * d[:, 0] + s * d[:, 1]
    lat = -s * d[:, 0] + c * d[:, 1]
    return np.stack([fwd, lat, d[:, 2]], axis=1)
