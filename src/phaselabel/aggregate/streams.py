"""Within-stream aggregation of one episode (design §4): per-phase answers to base, left and right rows.

Each stream is aggregated independently. Arm streams (``left``, ``right``):

1. one raw row per phase: class from :func:`~phaselabel.aggregate.lexicon.canonical_class` (verb, event,
   contact), the normalised verb kept in ``extra["lemmas"]``, this arm's gripper events inside the phase,
   the answer's provenance (``lexicon:unknown`` added for an unknown verb); then (beyond the paper, on by
   default) the rows of phases in which the arm moves are cut at its gripper events
   (:mod:`phaselabel.aggregate.split`, :class:`~phaselabel.config.AggregateConfig`);
2. the rows that contradict the arm's possession track are repaired (:mod:`phaselabel.aggregate.possession`:
   a missed grasp is a row of its own; no release of nothing held, no hold or grasp of nothing);
   then repairs R1 (ambiguous press/touch/adjust) and R2 (place next to hold);
3. ``merge:compatible``; repairs R4 (hold–release–hold) then R3 (release–hold–release); ``merge:compatible``.
   R4 goes first because it checks a release against the gripper: a release the gripper never made
   (a hallucination inside a long hold) must become hold, not be joined by R3 to the real release after it;
4. ``approach+acquire->grasp`` (and ``approach+missed->grasp``), then ``release+retract``; a grasp row that
   outlasts its close by more than the settle time ends there, the rest a hold (``split:grasp-settle``);
   then a last ``merge:compatible``; grasp, hold and release rows name the evidence of the hold they overlap
   (``possession:blocked``, …).

One possession track per arm decides what is held: the segmentation's (design §2.3), passed as
``possession``; without it, one rebuilt from the classified events (an arm without events then has
nothing to repair against; unclassified events drive the cut as before possession was inferred).

The base stream: one raw row per phase with kind and direction from
:func:`~phaselabel.aggregate.lexicon.base_class` (``nav_target``, the phase's base label and kinematic
direction), the destination named by ``nav_target`` (if any words remain once direction and amount are
removed) as its object, and the facing direction (cumulative yaw since the episode start, degrees) at the
row's end in ``extra["facing_deg"]``; then ``base:merge``.

The rows of every stream are exclusive and cover ``[0, T)`` exactly (checked).
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from phaselabel._shared.arrays import BoolArray, FloatArray
from phaselabel.aggregate.activity import end_at_own_activity
from phaselabel.aggregate.base_motion import split_base_at_motion
from phaselabel.aggregate.compose import canonical_rows, compose, identify
from phaselabel.aggregate.graph import PossessionGraph
from phaselabel.aggregate.lexicon import base_class, canonical_class, normalise_verb
from phaselabel.aggregate.merge import (
    approach_acquire_to_grasp,
    merge_base,
    merge_compatible,
    release_absorbs_retract,
)
from phaselabel.aggregate.possession import repair_possession, tag_evidence
from phaselabel.aggregate.repair import repair_r1, repair_r2, repair_r3, repair_r4
from phaselabel.aggregate.rows import STREAMS, Stream, StreamRow
from phaselabel.aggregate.split import end_grasp_at_settle, split_at_events
from phaselabel.config import AggregateConfig, frames
from phaselabel.reason.schema import PhaseAnswer
from phaselabel.segment.gripper import GripperEvent
from phaselabel.segment.pipeline import Phase
from phaselabel.segment.possession import PossessionTrack, track_from_events
from phaselabel.segment.signed import SignalSegmentation

__all__ = [
    "Aggregation",
    "AggregationReport",
    "AnsweredPhase",
    "aggregate",
    "aggregate_arm",
    "aggregate_base",
    "check_cover",
    "raw_class",
]


@dataclass
class AggregationReport:
    """Counts of one aggregation.

    Attributes:
        unknown_verbs: normalised unknown verb → number of arm answers that used it.
        rules: rule name → number of applications (``merge:compatible``, ``R2``, …).
    """

    unknown_verbs: Counter[str] = field(default_factory=Counter)
    rules: Counter[str] = field(default_factory=Counter)

    @property
    def n_unknown(self) -> int:
        """Total number of arm answers with an unknown verb."""
        return sum(self.unknown_verbs.values())


@dataclass(frozen=True)
class Aggregation:
    """Result of :func:`aggregate`: the rows of every stream, the report and the possession graph."""

    streams: dict[str, list[StreamRow]]
    report: AggregationReport
    graph: PossessionGraph = field(default_factory=PossessionGraph)


def check_cover(rows: Sequence[StreamRow], n_frames: int) -> None:
    """Check that ``rows`` are exclusive, ordered and cover ``[0, n_frames)`` exactly.

    Raises:
        AssertionError: a gap, an overlap, an empty row or a wrong end.
    """
    problem = _cover_problem([(f"{r.stream} row", r.start_frame, r.end_frame) for r in rows], n_frames)
    if problem:
        raise AssertionError(problem)


def _cover_problem(ranges: Sequence[tuple[str, int, int]], n_frames: int) -> str | None:
    """Why the ``(name, start, end)`` ranges do not tile ``[0, n_frames)`` in order, or None when they do."""
    expected = 0
    for name, start, end in ranges:
        if start != expected or end <= start:
            return f"{name} [{start}, {end}) does not start at frame {expected}"
        expected = end
    if expected != n_frames:
        return f"the ranges end at frame {expected}, not {n_frames} (the episode end)"
    return None


def _times(timestamps: ArrayLike, fps: float) -> FloatArray:
    ts = np.asarray(timestamps, dtype=np.float64)
    if ts.ndim != 1 or ts.size == 0:
        raise ValueError("timestamps must be a non-empty 1-D array")
    out: FloatArray = np.r_[ts, ts[-1] + 1.0 / fps]
    return out


def _validate(phases: Sequence[Phase], n: int) -> None:
    problem = _cover_problem([(f"phase {p.index}", p.start_frame, p.end_frame) for p in phases], n)
    if problem:
        raise ValueError(problem)


def _raw_arm_rows(
    arm: Stream,
    phases: Sequence[Phase],
    answers: Sequence[PhaseAnswer],
    provenance: Sequence[Sequence[str]],
    events: Sequence[GripperEvent],
    times: FloatArray,
    report: AggregationReport,
) -> list[StreamRow]:
    mine = sorted((e for e in events if e.arm == arm), key=lambda e: e.frame)
    rows: list[StreamRow] = []
    for phase, answer, prov in zip(phases, answers, provenance, strict=True):
        ans = answer.left if arm == "left" else answer.right
        kind, known = canonical_class(ans.verb, ans.event, contact=ans.contact)
        lemma = normalise_verb(ans.verb)
        extra_prov: tuple[str, ...] = ()
        if not known:
            report.unknown_verbs[lemma] += 1
            extra_prov = ("lexicon:unknown",)
        rows.append(
            StreamRow(
                stream=arm,
                start_frame=phase.start_frame,
                end_frame=phase.end_frame,
                start_s=float(times[phase.start_frame]),
                end_s=float(times[phase.end_frame]),
                kind=kind,
                verbs=(ans.verb,),
                object=ans.object,
                event=ans.event,
                description=answer.summary,
                phase_ids=(phase.index,),
                gripper_events=tuple(e for e in mine if phase.start_frame <= e.frame < phase.end_frame),
                provenance=(*dict.fromkeys(prov), *extra_prov),
                extra={"lemmas": (lemma,)},
            )
        )
    return rows


def aggregate_arm(
    rows: Sequence[StreamRow],
    counts: Counter[str] | None = None,
    *,
    track: PossessionTrack | None = None,
    settle: tuple[FloatArray, float, AggregateConfig] | None = None,
) -> list[StreamRow]:
    """Merge and repair the raw rows of one arm (the steps are in the module docstring).

    ``track`` is the arm's possession track; without one (or with one that is not classified) nothing is
    repaired against it. ``settle`` — the frame times (with the end appended), fps and settings — ends each
    grasp row ``grasp_settle_s`` after its close (:func:`~phaselabel.aggregate.split.end_grasp_at_settle`).
    """
    out = list(rows) if track is None else repair_possession(rows, track, counts)
    out = repair_r2(repair_r1(out, counts), counts)
    out = merge_compatible(out, counts)
    out = repair_r3(repair_r4(out, counts), counts)
    out = merge_compatible(out, counts)
    out = release_absorbs_retract(approach_acquire_to_grasp(out, counts), counts)
    if track is not None and settle is not None:
        out = end_grasp_at_settle(out, settle[0], settle[1], track=track, config=settle[2], counts=counts)
    out = merge_compatible(out, counts)
    return out if track is None else tag_evidence(out, track)


_AMOUNT_RE = re.compile(r"[-+]?\d+(?:\.\d+)?\s*(?:cm|mm|m|°|deg|degrees|rad)?")
_NAV_WORDS = re.compile(
    r"\b(?:forward|forwards|backward|backwards|back|ahead|straight|strafe|strafes|turn|turns|turning|rotate|"
    r"rotates|left|right|clockwise|counterclockwise|anticlockwise|move|moves|moving|go|goes|drive|drives|"
    r"navigate|navigates|to|toward|towards|the|a|an|by|about|approximately|base|robot|slightly|reverse)\b"
)


def _destination(nav_target: str | None) -> str | None:
    """The destination words of a ``nav_target`` (None when only direction and amount remain)."""
    if nav_target is None:
        return None
    words = _NAV_WORDS.sub(" ", _AMOUNT_RE.sub(" ", nav_target.lower()))
    text = " ".join(re.findall(r"[a-z]+", words))
    return text or None


def _yaw(phase: Phase) -> float:
    value = phase.motion.get("base", {}).get("yaw_rad", 0.0)
    return float(value) if isinstance(value, (int, float)) else 0.0


def raw_class(stream: Stream, phase: Phase, answer: PhaseAnswer) -> tuple[str, str | None]:
    """The canonical class of one phase's answer for ``stream`` before any merge, and for the base its direction.

    Arms: :func:`~phaselabel.aggregate.lexicon.canonical_class` of the arm's verb, event and contact
    (direction None). Base: :func:`~phaselabel.aggregate.lexicon.base_class` of the nav target, whether
    the base moves in the phase and its kinematic direction.
    """
    if stream == "base":
        motion_dir = phase.motion.get("base", {}).get("direction")
        moving = phase.base_label == "NAV"
        return base_class(answer.nav_target, moving, motion_dir if isinstance(motion_dir, str) else None)
    arm = answer.left if stream == "left" else answer.right
    return canonical_class(arm.verb, arm.event, contact=arm.contact)[0], None


def aggregate_base(
    phases: Sequence[Phase],
    answers: Sequence[PhaseAnswer],
    provenance: Sequence[Sequence[str]],
    times: FloatArray,
    counts: Counter[str] | None = None,
) -> list[StreamRow]:
    """The base rows: one per phase, then ``base:merge`` (see the module docstring)."""
    rows: list[StreamRow] = []
    facing = 0.0
    for phase, answer, prov in zip(phases, answers, provenance, strict=True):
        kind, direction = raw_class("base", phase, answer)
        facing += math.degrees(_yaw(phase))
        rows.append(
            StreamRow(
                stream="base",
                start_frame=phase.start_frame,
                end_frame=phase.end_frame,
                start_s=float(times[phase.start_frame]),
                end_s=float(times[phase.end_frame]),
                kind=kind,
                verbs=(answer.nav_target or "idle",),
                object=_destination(answer.nav_target) if kind != "idle" else None,
                event="OTHERS" if kind != "idle" else "STABLE",
                description=answer.summary,
                phase_ids=(phase.index,),
                provenance=tuple(dict.fromkeys(prov)),
                direction=direction,
                extra={"facing_deg": round(facing, 1)},
            )
        )
    return merge_base(rows, counts)


@dataclass(frozen=True)
class AnsweredPhase:
    """One phase with the answer that describes it: the unit the aggregation reads.

    Attributes:
        phase: the kinematic phase.
        answer: its answer (from a model, the cache or the kinematic reasoner).
        provenance: how the answer was obtained (``kinematic``, ``vl``, ``vl_failed``, …).
    """

    phase: Phase
    answer: PhaseAnswer
    provenance: tuple[str, ...] = ()


def aggregate(
    answered: Sequence[AnsweredPhase],
    events: Sequence[GripperEvent],
    *,
    timestamps: ArrayLike,
    fps: float,
    config: AggregateConfig | None = None,
    possession: Mapping[str, PossessionTrack] | None = None,
    activity: Mapping[str, BoolArray] | None = None,
    inventory: Sequence[str] = (),
    inventory_source: str = "none",
    base: SignalSegmentation | None = None,
    absent: Collection[str] = (),
) -> Aggregation:
    """Aggregate one episode's answered phases into base, left and right rows (design §4).

    Args:
        answered: the episode's phases P with their answers, contiguous from frame 0 to ``T``.
        events: every gripper event of the episode (each arm's stream uses its own), classified by the
            possession tracks (:attr:`~phaselabel.segment.pipeline.Segmentation.events`).
        timestamps: (T,) frame times, seconds.
        fps: frame rate, Hz (the end time of the last frame).
        config: aggregation settings (the gripper-event cut); defaults when None.
        possession: per arm, its possession track (:attr:`~phaselabel.segment.pipeline.Segmentation.possession`);
            an arm without one gets a track rebuilt from ``events``.
        activity: per arm, (T,) whether it moves by itself
            (:attr:`~phaselabel.segment.pipeline.Segmentation.arm_active`); its moving rows then end at its
            own activity edges (:mod:`phaselabel.aggregate.activity`).
        inventory: the object names the model could use (they win a tie for an object's canonical name).
        inventory_source: where the inventory came from (``dataset``, ``model``, ``task-text``, ``none``).
        base: the base's signed segmentation (:attr:`~phaselabel.segment.pipeline.Segmentation.base`); its
            navigate/turn rows are then cut where the base's own runs change direction
            (:mod:`phaselabel.aggregate.base_motion`).
        absent: the streams the robot does not have (an arm, the base); their descriptions say so.

    Across the streams (``config.compose_arms``, design §4.1, :mod:`phaselabel.aggregate.compose`): each
    held object gets one name before the arms are aggregated, and afterwards the composed rows are marked,
    the consistency check runs and every arm row gets its own one-sentence description.

    Returns:
        The rows of each stream (keys ``base``, ``left``, ``right``), the counts of unknown verbs
        and of rule applications, and the possession graph.

    Raises:
        ValueError: the phases do not cover ``[0, T)`` contiguously.
    """
    times = _times(timestamps, fps)
    n = times.size - 1
    phases = [a.phase for a in answered]
    answers = [a.answer for a in answered]
    provenance = [a.provenance for a in answered]
    _validate(phases, n)
    cfg = config or AggregateConfig()
    report = AggregationReport()
    streams: dict[str, list[StreamRow]] = {}
    tracks: dict[str, PossessionTrack] = {}
    for arm in ("left", "right"):
        given = (possession or {}).get(arm)
        tracks[arm] = given if given is not None else track_from_events(arm, events, times[:-1], fps)
    identity = identify(phases, answers, tracks, fps=fps, inventory=inventory, config=cfg) if cfg.compose_arms else None
    for stream in STREAMS:
        if stream == "base":
            rows = aggregate_base(phases, answers, provenance, times, report.rules)
            if base is not None and cfg.end_at_own_activity:
                rows = split_base_at_motion(
                    rows,
                    base.mask,
                    base.velocity,
                    base.thresholds,
                    times,
                    min_frames=frames(cfg.min_piece_s, fps),
                    counts=report.rules,
                )
                rows = merge_base(rows, report.rules)
        else:
            track = tracks[stream]
            raw = _raw_arm_rows(stream, phases, answers, provenance, track.events, times, report)
            if identity is not None:
                raw = canonical_rows(raw, identity, report.rules)
            active = [p.arm_state in (stream.upper(), "BOTH") for p in phases]
            raw = split_at_events(raw, times, fps, active=active, config=config, counts=report.rules, track=track)
            rows = aggregate_arm(raw, report.rules, track=track, settle=(times, fps, cfg))
            own = (activity or {}).get(stream)
            if own is not None and cfg.end_at_own_activity:
                min_frames = frames(cfg.min_piece_s, fps)
                rows = end_at_own_activity(
                    rows, own, track.held_mask(), times, min_frames=min_frames, counts=report.rules
                )
                rows = merge_compatible(rows, report.rules)
        check_cover(rows, n)
        streams[stream] = rows
    if identity is None:
        return Aggregation(streams=streams, report=report)
    streams, graph = compose(
        streams, identity, tracks, times=times, rules=report.rules, inventory_source=inventory_source, absent=absent
    )
    for rows in streams.values():
        check_cover(rows, n)
    return Aggregation(streams=streams, report=report, graph=graph)
