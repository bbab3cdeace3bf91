"""The whole kinematic segmentation of one episode (design §2): streams → initial phases → shaped phases P."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from phaselabel._shared.arrays import BoolArray, FloatArray
from phaselabel.config import SegmentConfig, frames
from phaselabel.episode import ARMS, CARTESIAN_ARM_SIGNALS, Episode
from phaselabel.segment.combine import ArmState, PhaseLabel, RawPhase, combine_streams
from phaselabel.segment.gripper import GripperEvent, gripper_events
from phaselabel.segment.possession import PossessionTrack, comparable_state, possession_track
from phaselabel.segment.shape import shape_phases, split_at
from phaselabel.segment.signed import (
    SignalSegmentation,
    filtered_velocity,
    segment_signal,
    segment_velocity,
    signature_text,
)
from phaselabel.segment.torso import TorsoSegmentation, remove_torso_carried, segment_torso

__all__ = ["BASE_AXES", "NAV_DIRECTIONS", "Phase", "Segmentation", "build_phases", "nav_direction", "segment_episode"]

log = logging.getLogger(__name__)

#: The arm state of a phase with each primary label (arms that do not lead the phase count as still).
_ARM_STATE: dict[PhaseLabel, ArmState] = {
    "LEFT": "LEFT",
    "RIGHT": "RIGHT",
    "BOTH": "BOTH",
    "TORSO": "STABLE",
    "NAV": "STABLE",
    "STABLE": "STABLE",
}

BASE_AXES = ("fwd", "lat", "yaw")
#: Navigation directions, indexed by (axis, sign > 0).
NAV_DIRECTIONS = {
    (0, True): "forward",
    (0, False): "backward",
    (1, True): "left",
    (1, False): "right",
    (2, True): "turn_left",
    (2, False): "turn_right",
}


@dataclass(frozen=True, kw_only=True)
class Phase:
    """One activity phase of P (design §2.5).

    Attributes:
        index: position in the episode's phase list.
        start_frame, end_frame: half-open frame range.
        start_s, end_s: time range, seconds (``end_s`` of the last phase is the episode end).
        label: primary label ``LEFT|RIGHT|BOTH|TORSO|NAV|STABLE``.
        arm_state: ``LEFT|RIGHT|BOTH|STABLE``.
        base_label: ``NAV`` when the base moves in the phase, else ``STABLE``.
        torso_label: ``TORSO`` when the torso moves in the phase, else ``STABLE``.
        context: other activity inside the phase (sorted).
        events: gripper events inside the phase.
        signatures: per stream (``left``, ``right``, ``base``), the signed signatures of the
            motion pieces overlapping the phase, e.g. ``"x+ y0 z-"``.
        motion: per stream, net displacement over the phase (base: ``forward_m``, ``lateral_m``,
            ``yaw_rad`` in the robot frame at the phase start, plus ``direction``; arms: ``dx_m``,
            ``dy_m``, ``dz_m``, or ``joint_delta_rad`` for joint-driven arms).
    """

    index: int
    start_frame: int
    end_frame: int
    start_s: float
    end_s: float
    label: PhaseLabel
    arm_state: ArmState
    base_label: Literal["NAV", "STABLE"]
    torso_label: Literal["TORSO", "STABLE"]
    context: tuple[str, ...]
    events: tuple[GripperEvent, ...]
    signatures: dict[str, tuple[str, ...]] = field(default_factory=dict)
    motion: dict[str, dict[str, float | str]] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        """Phase duration, seconds."""
        return self.end_s - self.start_s

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict with the design §7 keys (and the extra fields)."""
        return {
            "index": self.index,
            "start_frame": self.start_frame,
            "end_frame": self.end_frame,
            "start_s": round(self.start_s, 6),
            "end_s": round(self.end_s, 6),
            "label": self.label,
            "arm_state": self.arm_state,
            "base_label": self.base_label,
            "torso_label": self.torso_label,
            "context": list(self.context),
            "events": [e.to_dict() for e in self.events],
            "signatures": {k: list(v) for k, v in self.signatures.items()},
            "motion": self.motion,
        }


@dataclass(frozen=True)
class Segmentation:
    """Result of :func:`segment_episode`: the phases and every intermediate (for figures).

    Attributes:
        episode_id, episode_index, fps, timestamps: copied from the episode.
        phases: the shaped phases P.
        events: every gripper event, sorted by frame, classified by the possession tracks (``role`` set).
        initial_phases: phases before duration-aware shaping.
        arms: per arm, its signed segmentation (end-effector or joints).
        arm_signal: per arm, which signal was segmented: ``"ee"`` (recorded end-effector position), ``"fk"``
            (end-effector position from the joints by forward kinematics) or ``"joints"``.
        arm_active: per arm, (T,) activity after removal of torso-carried motion.
        base: the base's signed segmentation, or ``None`` without a base.
        torso: torso speed, activity and the torso-only mask.
        config: the settings used.
        possession: per arm (``left``, ``right``), what it holds when (design §2.3); every user of
            "holding" reads it.
        arm_kinematics: per ``"fk"`` arm, the robot, frames and joint pairs its positions came from
            (:attr:`Episode.arm_kinematics`).
    """

    episode_id: str
    episode_index: int
    fps: float
    timestamps: FloatArray
    phases: tuple[Phase, ...]
    events: tuple[GripperEvent, ...]
    initial_phases: tuple[RawPhase, ...]
    arms: dict[str, SignalSegmentation]
    arm_signal: dict[str, str]
    arm_active: dict[str, BoolArray]
    base: SignalSegmentation | None
    torso: TorsoSegmentation
    config: SegmentConfig
    possession: dict[str, PossessionTrack] = field(default_factory=dict)
    arm_kinematics: dict[str, dict[str, object]] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        """Number of frames ``T``."""
        return int(self.timestamps.shape[0])


def nav_direction(velocity: FloatArray, thresholds: Sequence[float] | FloatArray) -> str:
    """Dominant navigation direction of (n, 3) robot-frame base velocities.

    The axis with the largest mean ``|v| / θ`` wins; its mean sign gives the direction
    (``forward``, ``backward``, ``left``, ``right``, ``turn_left``, ``turn_right``).
    """
    if velocity.shape[0] == 0:
        return "none"
    mean = velocity.mean(axis=0) / np.asarray(thresholds)
    axis = int(np.argmax(np.abs(mean)))
    return NAV_DIRECTIONS[(axis, bool(mean[axis] > 0))]


def _nav_directions(base: SignalSegmentation, starts: NDArray[np.intp]) -> list[str]:
    """:func:`nav_direction` of the active base frames of every phase (phases start at ``starts``)."""
    v = np.where(base.mask[:, None], base.velocity, 0.0) / base.thresholds
    sums = np.add.reduceat(v, starts, axis=0)
    counts = np.add.reduceat(base.mask.astype(np.intp), starts)
    axis = np.argmax(np.abs(sums), axis=1)
    positive = sums[np.arange(sums.shape[0]), axis] > 0
    return [
        NAV_DIRECTIONS[(a, p)] if c else "none"
        for a, p, c in zip(axis.tolist(), positive.tolist(), counts.tolist(), strict=True)
    ]


def build_phases(
    *,
    left: BoolArray,
    right: BoolArray,
    torso_only: BoolArray,
    torso_active: BoolArray,
    nav: BoolArray,
    events: Sequence[GripperEvent],
    timestamps: FloatArray,
    fps: float,
    config: SegmentConfig,
    splits: Sequence[int] | NDArray[np.intp] = (),
) -> tuple[list[RawPhase], list[RawPhase]]:
    """Cross-stream combination then shaping, on per-frame activity masks.

    Used by :func:`segment_episode` and, on exact activity, for ground-truth phases.

    Args:
        splits: frames where an arm's continuous motion changes sub-step (design §2.7): each starts a
            new initial phase and shaping keeps it where it can.

    Returns:
        ``(initial, shaped)`` raw phases.
    """
    cut = [int(c) for c in splits]
    initial = split_at(combine_streams(left, right, torso_only, torso_active, nav, events), cut)
    shaped = shape_phases(initial, frames(config.min_phase_s, fps, minimum=0), cut)
    return initial, shaped


class _PieceIndex:
    """Active pieces of one stream as arrays, for fast lookup of the pieces overlapping frame ranges."""

    def __init__(self, seg: SignalSegmentation) -> None:
        pa = seg.pieces
        keep = ~pa.bridged
        self.starts = pa.start[keep]
        self.ends = pa.end[keep]
        sigs = pa.signature[keep]
        # one text per distinct signature, looked up by a base-3 code
        codes = ((sigs.astype(np.int64) + 1) * (3 ** np.arange(sigs.shape[1]))).sum(axis=1)
        uniq, inverse = np.unique(codes, return_inverse=True)
        first = [int(np.argmax(codes == u)) for u in uniq.tolist()]
        table = [signature_text(tuple(int(v) for v in sigs[i]), seg.axes) for i in first]
        self.texts = [table[i] for i in inverse.tolist()]

    def overlapping(self, starts: NDArray[np.intp], ends: NDArray[np.intp]) -> list[tuple[str, ...]]:
        """Per range ``[starts[i], ends[i])``, the signatures of the overlapping pieces (repeats collapsed)."""
        lo = np.searchsorted(self.ends, starts, side="right").tolist()
        hi = np.searchsorted(self.starts, ends, side="left").tolist()
        out: list[tuple[str, ...]] = []
        for a, b in zip(lo, hi, strict=True):
            texts: list[str] = []
            for text in self.texts[a:b]:
                if not texts or texts[-1] != text:
                    texts.append(text)
            out.append(tuple(texts))
        return out


def _finalise(
    raw: Sequence[RawPhase],
    episode: Episode,
    arms: dict[str, SignalSegmentation],
    arm_signal: dict[str, str],
    base: SignalSegmentation | None,
) -> tuple[Phase, ...]:
    ts, fps = episode.timestamps, episode.fps
    starts = np.array([p.start for p in raw], dtype=np.intp)
    ends = np.array([p.end for p in raw], dtype=np.intp)
    lasts = ends - 1
    times = np.r_[ts, ts[-1] + 1.0 / fps]
    start_s, end_s = times[starts].tolist(), times[ends].tolist()
    n = len(raw)
    sigs: list[dict[str, tuple[str, ...]]] = [{} for _ in range(n)]
    motion: list[dict[str, dict[str, float | str]]] = [{} for _ in range(n)]
    for a, seg in arms.items():
        for d, sg in zip(sigs, _PieceIndex(seg).overlapping(starts, ends), strict=True):
            d[a] = sg
        delta = seg.smoothed[lasts] - seg.smoothed[starts]
        if arm_signal[a] in CARTESIAN_ARM_SIGNALS:
            rows = np.round(delta[:, :3], 4).tolist()
            for m, (dx, dy, dz) in zip(motion, rows, strict=True):
                m[a] = {"dx_m": dx, "dy_m": dy, "dz_m": dz}
        else:
            for m, dq in zip(motion, np.round(np.linalg.norm(delta, axis=1), 4).tolist(), strict=True):
                m[a] = {"joint_delta_rad": dq}
    moving = [p.label == "NAV" or "NAV" in p.context for p in raw]
    pose = episode.base_pose
    if base is not None and pose is not None:
        for d, sg in zip(sigs, _PieceIndex(base).overlapping(starts, ends), strict=True):
            d["base"] = sg
        dxy = pose[lasts, :2] - pose[starts, :2]
        yaw0 = pose[starts, 2]
        c, s_ = np.cos(yaw0), np.sin(yaw0)
        fwd = np.round(c * dxy[:, 0] + s_ * dxy[:, 1], 4).tolist()
        lat = np.round(-s_ * dxy[:, 0] + c * dxy[:, 1], 4).tolist()
        yaw = np.round(pose[lasts, 2] - yaw0, 4).tolist()
        directions = _nav_directions(base, starts)
        for i in range(n):
            m_base: dict[str, float | str] = {"forward_m": fwd[i], "lateral_m": lat[i], "yaw_rad": yaw[i]}
            if moving[i]:
                m_base["direction"] = directions[i]
            motion[i]["base"] = m_base
    return tuple(
        Phase(
            index=i,
            start_frame=p.start,
            end_frame=p.end,
            start_s=start_s[i],
            end_s=end_s[i],
            label=p.label,
            arm_state=_ARM_STATE[p.label],
            base_label="NAV" if moving[i] else "STABLE",
            torso_label="TORSO" if (p.label == "TORSO" or "TORSO" in p.context) else "STABLE",
            context=tuple(sorted(p.context)),
            events=p.events,
            signatures=sigs[i],
            motion=motion[i],
        )
        for i, p in enumerate(raw)
    )


def _segment_base(episode: Episode, cfg: SegmentConfig) -> SignalSegmentation | None:
    """Signed segmentation of the base in the robot frame (forward, lateral, yaw rate).

    A measured velocity is smoothed and averaged directly; a measured pose (yaw
    unwrapped at build time) is smoothed, differentiated, and rotated into the robot frame.
    """
    thr = [cfg.base_linear_theta_mps, cfg.base_linear_theta_mps, cfg.base_yaw_theta_radps]
    ts, fps = episode.timestamps, episode.fps
    if episode.base_measured == "velocity" and episode.base_velocity is not None:
        return segment_signal(episode.base_velocity, ts, fps, thr, axes=BASE_AXES, config=cfg, is_velocity=True)
    if episode.base_measured == "pose" and episode.base_pose is not None:
        smoothed, world = filtered_velocity(
            episode.base_pose, ts, fps, sg_window_s=cfg.sg_window_s, sg_order=cfg.sg_order, ma_window_s=cfg.ma_window_s
        )
        c, s = np.cos(smoothed[:, 2]), np.sin(smoothed[:, 2])
        robot = np.stack([c * world[:, 0] + s * world[:, 1], -s * world[:, 0] + c * world[:, 1], world[:, 2]], axis=1)
        return segment_velocity(smoothed, robot, fps, thr, axes=BASE_AXES, config=cfg)
    return None


def _possession(episode: Episode, arm_active: dict[str, BoolArray], cfg: SegmentConfig) -> dict[str, PossessionTrack]:
    """Per arm, the gripper events and the possession track they are classified by (design §2.3).

    The events come from the command; an arm with only a measured state that reads as a normalised
    closure gets them from the state.
    """
    ts, fps = episode.timestamps, episode.fps
    out: dict[str, PossessionTrack] = {}
    for arm in ARMS:
        command = episode.gripper(arm)
        state = episode.left_gripper_state if arm == "left" else episode.right_gripper_state
        signal = command if command is not None else comparable_state(None, state, config=cfg.possession)[0]
        found = (
            []
            if signal is None
            else gripper_events(
                signal,
                ts,
                arm=arm,
                min_change=cfg.gripper_min_change,
                deadband=cfg.gripper_deadband,
                onset_tolerance=cfg.gripper_onset_tolerance,
            )
        )
        out[arm] = possession_track(
            found,
            ts,
            fps,
            arm=arm,
            moving=arm_active[arm],
            command=command,
            state=state,
            effector=episode.left_effector if arm == "left" else episode.right_effector,
            ramp_tolerance=cfg.gripper_onset_tolerance,
            config=cfg.possession,
        )
    return out


def _arm_splits(arms: dict[str, SignalSegmentation], torso_only: BoolArray) -> NDArray[np.intp]:
    """Sorted frames where an arm's continuous motion changes sub-step (design §2.7), outside torso-only frames."""
    found: NDArray[np.intp] = np.unique(np.concatenate([seg.splits for seg in arms.values()] or [np.zeros(0, np.intp)]))
    return found[~torso_only[found]]


def segment_episode(episode: Episode, config: SegmentConfig | None = None) -> Segmentation:
    """Kinematic segmentation of one episode into dense, exclusive, event-preserving phases.

    Args:
        episode: a validated episode.
        config: segmentation settings (defaults from design §2).

    Returns:
        The phases P with every intermediate result.
    """
    cfg = config or SegmentConfig()
    ts, fps, t = episode.timestamps, episode.fps, episode.n_frames
    arms: dict[str, SignalSegmentation] = {}
    arm_signal: dict[str, str] = {}
    for arm in ARMS:
        kind = episode.arm_signal(arm)
        if kind in CARTESIAN_ARM_SIGNALS:
            ee = episode.ee(arm)
            assert ee is not None
            arms[arm] = segment_signal(
                ee, ts, fps, [cfg.arm_theta_mps] * 3, axes=("x", "y", "z"), config=cfg, split=True
            )
        elif kind == "joints":
            q = episode.arm_q(arm)
            assert q is not None
            arms[arm] = segment_signal(
                q,
                ts,
                fps,
                [cfg.arm_joint_theta_radps] * q.shape[1],
                axes=tuple(f"q{j}" for j in range(q.shape[1])),
                config=cfg,
                split=True,
            )
        if kind is not None:
            arm_signal[arm] = kind
    base = _segment_base(episode, cfg)
    torso = segment_torso(episode.torso, episode.left_arm_q, episode.right_arm_q, ts, fps, cfg)
    frag = frames(cfg.torso_fragment_s, fps, minimum=0)
    none = np.zeros(t, bool)
    arm_active: dict[str, BoolArray] = {
        a: remove_torso_carried(arms[a].mask, torso.torso_only, frag) if a in arms else none for a in ARMS
    }
    possession = _possession(episode, arm_active, cfg)
    events = sorted((e for track in possession.values() for e in track.events), key=lambda e: (e.frame, e.arm))
    nav = base.mask if base is not None else none
    initial, shaped = build_phases(
        left=arm_active["left"],
        right=arm_active["right"],
        torso_only=torso.torso_only,
        torso_active=torso.active,
        nav=nav,
        events=events,
        timestamps=ts,
        fps=fps,
        config=cfg,
        splits=_arm_splits(arms, torso.torso_only),
    )
    phases = _finalise(shaped, episode, arms, arm_signal, base)
    return Segmentation(
        episode_id=episode.episode_id,
        episode_index=episode.episode_index,
        fps=fps,
        timestamps=ts,
        phases=phases,
        events=tuple(events),
        initial_phases=tuple(initial),
        arms=arms,
        arm_signal=arm_signal,
        arm_active=arm_active,
        base=base,
        torso=torso,
        config=cfg,
        possession=possession,
        arm_kinematics={arm: dict(p) for arm, p in episode.arm_kinematics.items() if arm in arm_signal},
    )
