"""Kinematic evidence per phase: what the signals say, for the prompt and for the offline reasoner.

:func:`build_evidence` turns one episode and its segmentation into one :class:`PhaseEvidence` per phase.
Everything numeric is computed for all phases at once (episodes may have thousands of phases); only the
final records are built in a loop.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from phaselabel._shared.arrays import FloatArray, IntArray
from phaselabel.config import EvidenceConfig
from phaselabel.episode import ARMS, CARTESIAN_ARM_SIGNALS, Arm, Episode
from phaselabel.errors import EpisodeError
from phaselabel.reason.schema import PhaseAnswer
from phaselabel.segment.gripper import GripperEvent, HoldEvidence
from phaselabel.segment.pipeline import Phase, Segmentation
from phaselabel.segment.possession import EVIDENCE_WORDS, PossessionTrack, track_from_events

__all__ = ["ArmEvidence", "PhaseEvidence", "build_evidence", "possession_sentences", "possession_text"]


@dataclass(frozen=True, kw_only=True)
class ArmEvidence:
    """Kinematic facts about one arm in one phase.

    Attributes:
        present: the episode has this arm.
        moving: the arm moves by itself during the phase (after torso filtering).
        closed_at_start: gripper command below :attr:`EvidenceConfig.gripper_closed_below` at the phase
            start (None without a gripper).
        closed_at_end: the same at the phase end.
        events: this arm's gripper events inside the phase (classified: each has its ``role``).
        holding_before: the arm's possession track holds something at the frame before the phase (design
            §2.3): a grasp earlier, not released since.
        toward_next_close_m: decrease of the distance to where the gripper next tries to grasp (its next close
            that is a grasp or a missed grasp), m (positive = approaching; None when it never does again or
            the arm has no end-effector position).
        away_from_last_open_m: increase of the distance to where the gripper last released something, m
            (positive = retracting; None when it never released before).
        displacement_m: net end-effector displacement over the phase, m (None for joint-driven arms).
        toward_next_close_rad, away_from_last_open_rad: for a joint-driven arm, the same two changes measured
            in joint space (the norm over the arm's joints), rad (None for arms with end-effector positions).
        hold_evidence: what the hold under way before the phase rests on (None when nothing is held).
        possession: what the possession track says about the phase, in words, for the prompt: what is held
            since when and on what evidence, and what each event in the phase is (a pre-grasp opening, a
            grasp, a missed grasp, a hand relaxing, a regrasp, a release).
    """

    present: bool
    moving: bool
    closed_at_start: bool | None
    closed_at_end: bool | None
    events: tuple[GripperEvent, ...] = ()
    holding_before: bool = False
    toward_next_close_m: float | None = None
    away_from_last_open_m: float | None = None
    displacement_m: float | None = None
    toward_next_close_rad: float | None = None
    away_from_last_open_rad: float | None = None
    hold_evidence: HoldEvidence | None = None
    possession: tuple[str, ...] = ()


@dataclass(frozen=True, kw_only=True)
class PhaseEvidence:
    """Everything the kinematics say about one phase.

    Attributes:
        phase: the segmentation phase.
        task: the episode's task text.
        inventory: the task-relevant object names.
        arms: ``left`` and ``right`` evidence.
        base_moving: the base drives during the phase.
        base_direction: dominant robot-frame direction when it drives (``forward``, ``turn_left``, …).
        base_displacement: forward m, lateral m, yaw rad over the phase (robot frame at its start).
        torso_moving: the torso moves during the phase.
        previous: the previous phase's answer, if any.
    """

    phase: Phase
    task: str
    inventory: tuple[str, ...]
    arms: dict[str, ArmEvidence]
    base_moving: bool
    base_direction: str | None = None
    base_displacement: tuple[float, float, float] | None = None
    torso_moving: bool = False
    previous: PhaseAnswer | None = field(default=None)


def _any_in_ranges(mask: NDArray[np.bool_], starts: IntArray, ends: IntArray) -> NDArray[np.bool_]:
    """Per half-open range ``[starts[i], ends[i])``: whether ``mask`` is True anywhere in it."""
    counts = np.concatenate(([0], np.cumsum(mask, dtype=np.intp)))
    return np.asarray(counts[ends] - counts[starts] > 0)


def _pick(frames: IntArray, index: IntArray, valid: NDArray[np.bool_]) -> IntArray:
    """``frames[index]`` where ``valid``, frame 0 elsewhere (a placeholder the caller ignores)."""
    if frames.size == 0:
        return np.zeros(index.shape, dtype=np.intp)
    return np.where(valid, frames[np.clip(index, 0, frames.size - 1)], 0).astype(np.intp)


def _distance_change(
    pos: FloatArray, starts: IntArray, lasts: IntArray, targets: IntArray, valid: NDArray[np.bool_]
) -> list[float | None]:
    """``|pos[start] - pos[target]| - |pos[last] - pos[target]|`` per phase (None where not ``valid``).

    Args:
        pos: (T, k) positions: end-effector xyz in m, or joint positions in rad.
        starts, lasts, targets: (n,) frame indices (first frame, last frame, reference point).
        valid: (n,) whether the phase has a reference point.
    """
    point = pos[targets]
    d_start = np.linalg.norm(pos[starts] - point, axis=1)
    d_end = np.linalg.norm(pos[lasts] - point, axis=1)
    change = np.round(d_start - d_end, 4) + 0.0
    return [float(c) if v else None for c, v in zip(change.tolist(), valid.tolist(), strict=True)]


def possession_sentences(track: PossessionTrack, start_frame: int, end_frame: int) -> tuple[str, ...]:
    """What ``track`` says about the frames ``[start_frame, end_frame)``, in words (the prompt's possession facts).

    Example: ``("holds something since 4.53 s (the measured closure stopped short of the command)",
    "9.00 s: opens and lets go of what it held")``. Unclassified events say nothing.
    """
    who = "hand" if track.effector == "hand" else "gripper"
    out: list[str] = []
    hold = track.hold_at(start_frame - 1) if start_frame > 0 else None
    if hold is not None:
        out.append(f"holds something since {hold.start_s:.2f} s ({EVIDENCE_WORDS[hold.evidence]})")
    for e in track.events:
        if not start_frame <= e.frame < end_frame or e.role is None:
            continue
        because = f" ({EVIDENCE_WORDS[e.evidence]})" if e.evidence is not None else ""
        text = {
            "grasp": f"closes on an object{because}",
            "regrasp": (
                "closes on it again (a regrasp: still holding)"
                if e.kind == "close"
                else "loosens its grip to regrasp (still holding)"
            ),
            "missed_grasp": f"closes on nothing: a missed grasp{because}",
            "relax": f"the {who} relaxes, closing on nothing with no approach before it{because}",
            "release": "opens and lets go of what it held",
            "pre_grasp": f"the {who} opens before grasping, with nothing held (part of the approach)",
        }[e.role]
        out.append(f"{e.t_s:.2f} s: {text}")
    return tuple(out)


def possession_text(evidence: ArmEvidence) -> str:
    """The possession facts of one arm in one phase as one clause (empty when there are none)."""
    return "; ".join(evidence.possession)


def _arm_evidence(
    arm: Arm, episode: Episode, seg: Segmentation, starts: IntArray, ends: IntArray, *, closed_below: float
) -> list[ArmEvidence]:
    """The evidence of one arm for every phase of ``seg`` (phases start at ``starts``, end before ``ends``).

    ``closed_below`` is the normalised gripper command below which the gripper counts as closed. Holding
    comes from the arm's possession track (rebuilt from the events when the segmentation has none).
    """
    n = starts.shape[0]
    lasts = ends - 1
    present = episode.arm_signal(arm) is not None
    moving = _any_in_ranges(seg.arm_active[arm], starts, ends).tolist()
    g = episode.gripper(arm)
    closed_start: list[bool | None] = [None] * n
    closed_end: list[bool | None] = [None] * n
    if g is not None:
        closed_start = [bool(v) for v in (g[starts] < closed_below).tolist()]
        closed_end = [bool(v) for v in (g[lasts] < closed_below).tolist()]
    track = seg.possession.get(arm) or track_from_events(arm, seg.events, seg.timestamps, seg.fps)
    arm_events = list(track.events)
    frames = np.array([e.frame for e in arm_events], dtype=np.intp)
    # holding before the phase: the track holds something at the frame before its first frame. The
    # command itself is not tested: a phase may start while the closing ramp is still under way, with the
    # command above closed_below but the object in hand.
    held = np.r_[False, track.held_mask()]
    holding_before = held[starts].tolist()
    hold_evidence: list[HoldEvidence | None] = []
    for s, h in zip(starts.tolist(), holding_before, strict=True):
        hold = track.hold_at(s - 1) if h else None
        hold_evidence.append(None if hold is None else hold.evidence)
    # the approach heads for the next attempt to grasp; the withdrawal leaves the last release
    tries = np.array([e.kind == "close" and e.role in (None, "grasp", "missed_grasp") for e in arm_events], bool)
    lets_go = np.array([e.kind == "open" and e.role in (None, "release") for e in arm_events], bool)
    toward: list[float | None] = [None] * n
    away: list[float | None] = [None] * n
    displacement: list[float | None] = [None] * n
    signal = seg.arm_signal.get(arm)
    cartesian = signal in CARTESIAN_ARM_SIGNALS  # recorded end-effector positions, or computed by FK
    if cartesian or signal == "joints":
        # end-effector positions (m), or, for an arm recorded as joints only, its joint configuration (rad):
        # approaching the next grasp and withdrawing from the last release are read in whichever space is recorded
        pos = seg.arms[arm].smoothed[:, :3] if cartesian else seg.arms[arm].smoothed
        closes, opens = frames[tries], frames[lets_go]
        nxt = np.searchsorted(closes, starts, side="left")  # first close at or after the phase start
        has_next = nxt < closes.size
        toward = _distance_change(pos, starts, lasts, _pick(closes, nxt, has_next), has_next)
        last = np.searchsorted(opens, ends, side="left") - 1  # last open before the phase end
        has_last = last >= 0
        away_gain = _distance_change(pos, starts, lasts, _pick(opens, last, has_last), has_last)
        away = [None if v is None else -v + 0.0 for v in away_gain]
        if cartesian:
            disp = np.round(np.linalg.norm(pos[lasts] - pos[starts], axis=1), 4)
            displacement = [float(v) for v in disp.tolist()]
    in_metres = cartesian
    return [
        ArmEvidence(
            present=present,
            moving=bool(moving[i]),
            closed_at_start=closed_start[i],
            closed_at_end=closed_end[i],
            events=tuple(e for e in phase.events if e.arm == arm),
            holding_before=bool(holding_before[i]),
            toward_next_close_m=toward[i] if in_metres else None,
            away_from_last_open_m=away[i] if in_metres else None,
            toward_next_close_rad=None if in_metres else toward[i],
            away_from_last_open_rad=None if in_metres else away[i],
            displacement_m=displacement[i],
            hold_evidence=hold_evidence[i],
            possession=possession_sentences(track, phase.start_frame, phase.end_frame),
        )
        for i, phase in enumerate(seg.phases)
    ]


def _base_displacement(phase: Phase) -> tuple[float, float, float] | None:
    base = phase.motion.get("base")
    if base is None:
        return None
    return (float(base["forward_m"]), float(base["lateral_m"]), float(base["yaw_rad"]))


def build_evidence(episode: Episode, seg: Segmentation, *, config: EvidenceConfig | None = None) -> list[PhaseEvidence]:
    """Kinematic evidence for every phase of a segmentation, in phase order.

    Per arm: ``moving`` from the arm's activity (after torso filtering) anywhere in the phase; gripper
    closed when the normalised command is below ``config.gripper_closed_below`` at the phase's first / last frame;
    the arm's (classified) gripper events in the phase; ``holding_before`` when its possession track holds
    something at the frame before the phase, with the hold's evidence; the change of the (smoothed)
    end-effector distance to where the gripper next tries to grasp (first grasp or missed-grasp close at
    or after the phase start) and to where it last released (last release before the phase end), between
    the phase's first and last frame; the net end-effector displacement; the possession facts in words.
    Base and torso facts come from the phase's labels and motion summary. ``previous`` is left ``None``:
    the caller fills it with :func:`dataclasses.replace` as the answers come in.

    Args:
        episode: the episode that was segmented.
        seg: its segmentation (:func:`phaselabel.segment.pipeline.segment_episode`).
        config: the evidence thresholds (default :class:`~phaselabel.config.EvidenceConfig`).

    Returns:
        One :class:`PhaseEvidence` per phase of ``seg``.

    Raises:
        EpisodeError: the segmentation belongs to another episode (different id or frame count).
    """
    if seg.episode_id != episode.episode_id or seg.n_frames != episode.n_frames:
        raise EpisodeError(
            episode.episode_id,
            "segmentation",
            f"belongs to episode {seg.episode_id!r} with {seg.n_frames} frames, "
            f"not to this one with {episode.n_frames} frames",
            fix="segment this episode with segment_episode(episode)",
        )
    if not seg.phases:
        return []
    starts = np.array([p.start_frame for p in seg.phases], dtype=np.intp)
    ends = np.array([p.end_frame for p in seg.phases], dtype=np.intp)
    cfg = config or EvidenceConfig()
    per_arm = {
        arm: _arm_evidence(arm, episode, seg, starts, ends, closed_below=cfg.gripper_closed_below) for arm in ARMS
    }
    objects = tuple(episode.objects)
    out: list[PhaseEvidence] = []
    for i, phase in enumerate(seg.phases):
        direction = phase.motion.get("base", {}).get("direction")
        moving = phase.base_label == "NAV"
        out.append(
            PhaseEvidence(
                phase=phase,
                task=episode.task,
                inventory=objects,
                arms={arm: per_arm[arm][i] for arm in ARMS},
                base_moving=moving,
                base_direction=str(direction) if moving and direction not in (None, "none") else None,
                base_displacement=_base_displacement(phase),
                torso_moving=phase.torso_label == "TORSO",
            )
        )
    return out
