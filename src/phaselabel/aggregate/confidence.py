"""Per-row confidence (design §5.1): how sure each aggregated row is, in [0, 1], and why.

Computed after aggregation (and after the consistency check that sets the rows' ``flags``) from four kinds
of doubt, each a factor in (0, 1] of one product (:class:`~phaselabel.config.ConfidenceConfig`):

* **samples**: with K > 1 sampled answers per phase (``--samples``), the lowest share of samples agreeing
  with the voted value, over the row's phases and its stream's fields (an arm: verb class, object, event;
  the base: ``nav_target``), to the power ``sample_exponent``; reason ``samples:verb 2/3`` (the field and
  phase of the lowest share; ties: the earlier phase, then verb, object, event). Rows whose phases have no
  samples get no factor and say ``samples:single answer`` (one model answer) or ``kinematic:offline answer``
  (the offline kinematic reasoner, which is deterministic).
* **kinematics**: the row against the signals, ``kinematics_factor`` per contradiction: a grasp row without
  a close of this arm (``kinematics:no close event``), a release row without an open
  (``kinematics:no open event``), a hold row in which the possession track holds nothing most of the time
  (``kinematics:nothing held``), an idle row while something is held (``kinematics:held while idle``), an
  approach or retract row of an arm that does not move (``kinematics:arm still``), an idle row of an arm
  that moves (``kinematics:arm moves``), a grasping or missed close in a row that is not a grasp
  (``kinematics:unexplained close``), a releasing open in a row that is not a release
  (``kinematics:unexplained open``), an approach right before a row hiding such a close
  (``kinematics:approach before unexplained close``) and a retract right after one hiding such an open
  (``kinematics:retract after unexplained open``); for the base a navigate/turn row without base motion
  (``kinematics:base still``) and an idle row with it (``kinematics:base moves``).
* **repairs and flags**: ``repair_factor`` per distinct rule of ``repair_rules`` in the row's provenance
  (``repair:R4``, ``repair:possession:hold-of-nothing``), ``fallback_factor`` when a phase's answer fell
  back to the kinematic one (``repair:vl_failed``), ``flag_factor`` per review flag (``flag:handover-without-overlap``).
* **shortness**: a row shorter than ``short_row_s`` gets ``short_floor + (1 - short_floor) * d /
  short_row_s``; reason ``short:0.3 s``.

Reasons come in that order; a row nothing doubts has confidence 1 and only the informational reasons.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from phaselabel._shared.arrays import BoolArray
from phaselabel.aggregate.rows import StreamRow
from phaselabel.config import ConfidenceConfig
from phaselabel.reason.run import EpisodeReasoning
from phaselabel.reason.vote import Share, arm_fields
from phaselabel.segment.pipeline import Phase, Segmentation

__all__ = [
    "OFFLINE_REASON",
    "SINGLE_REASON",
    "RowEvidence",
    "base_motion",
    "kinematic_doubts",
    "repair_doubts",
    "row_confidence",
    "sample_doubt",
    "score_labels",
    "score_rows",
]

#: Reason of a row answered by the offline kinematic reasoner (no samples to agree).
OFFLINE_REASON = "kinematic:offline answer"
#: Reason of a row whose phases have one model answer each (no samples to agree).
SINGLE_REASON = "samples:single answer"
#: Arm kinds that move the arm.
_MOVING_KINDS = frozenset({"approach", "retract"})
#: Event roles of a close that grasps (or tries to).
_CLOSE_ACTS = frozenset({"grasp", "missed_grasp"})


@dataclass(frozen=True, kw_only=True)
class RowEvidence:
    """What the confidence of one stream's rows is judged on, besides the rows themselves.

    Attributes:
        shares: per phase index, the share of each voted field (:data:`~phaselabel.reason.vote.VOTE_FIELDS`);
            a phase without samples is absent.
        moving: (T,) whether this stream's arm moves by itself (the base: whether the base drives or turns).
        held: (T,) whether the possession track holds something (arms; None for the base or without a track).
    """

    shares: Mapping[int, Mapping[str, Share]]
    moving: BoolArray
    held: BoolArray | None = None


def sample_doubt(row: StreamRow, shares: Mapping[int, Mapping[str, Share]]) -> tuple[float, str | None]:
    """The lowest share of agreeing samples over the row's phases and its stream's fields, with its reason.

    Returns:
        ``(fraction, reason)``: ``(1.0, None)`` when no phase of the row has samples; otherwise the lowest
        fraction and ``samples:FIELD AGREE/OF`` (``FIELD`` without the stream: ``verb``, ``object``, ``event``,
        ``nav_target``).
    """
    worst: tuple[float, str] | None = None
    for pid in row.phase_ids:
        phase = shares.get(pid)
        if not phase:
            continue
        for name in arm_fields(row.stream):
            share = phase[name]
            if worst is None or share.fraction < worst[0]:
                worst = (share.fraction, f"samples:{name.split('.')[-1]} {share}")
    return (1.0, None) if worst is None else worst


def _fraction(mask: BoolArray, row: StreamRow) -> float:
    part = mask[row.start_frame : row.end_frame]
    return float(part.mean()) if part.size else 0.0


def _unexplained_close(row: StreamRow) -> bool:
    return row.kind != "grasp" and any(e.kind == "close" and e.role in _CLOSE_ACTS for e in row.gripper_events)


def _unexplained_open(row: StreamRow) -> bool:
    return row.kind != "release" and any(e.kind == "open" and e.role == "release" for e in row.gripper_events)


def kinematic_doubts(
    row: StreamRow,
    evidence: RowEvidence,
    config: ConfidenceConfig,
    *,
    previous: StreamRow | None = None,
    following: StreamRow | None = None,
) -> list[str]:
    """The row's contradictions with the kinematic evidence (reasons in the module docstring), in a fixed order.

    ``previous`` and ``following`` are the stream's rows around it: an approach right before a row that hides a
    grasping close, or a retract right after one that hides a releasing open, is doubted too (in the rows'
    vocabulary that approach belongs to the grasp, that retract to the release).
    """
    moving = _fraction(evidence.moving, row)
    if row.stream == "base":
        if row.kind in ("navigate", "turn") and moving < config.moving_fraction:
            return ["kinematics:base still"]
        if row.kind == "idle" and moving > config.idle_moving_fraction:
            return ["kinematics:base moves"]
        return []
    out: list[str] = []
    kinds = {e.kind for e in row.gripper_events}
    if row.kind == "grasp" and "close" not in kinds:
        out.append("kinematics:no close event")
    if row.kind == "release" and "open" not in kinds:
        out.append("kinematics:no open event")
    if evidence.held is not None:
        held = _fraction(evidence.held, row)
        if row.kind == "hold" and held < config.held_fraction:
            out.append("kinematics:nothing held")
        if row.kind == "idle" and held >= config.held_fraction:
            out.append("kinematics:held while idle")
    if row.kind in _MOVING_KINDS and moving < config.moving_fraction:
        out.append("kinematics:arm still")
    if row.kind == "idle" and moving > config.idle_moving_fraction:
        out.append("kinematics:arm moves")
    if _unexplained_close(row):
        out.append("kinematics:unexplained close")
    if _unexplained_open(row):
        out.append("kinematics:unexplained open")
    if row.kind == "approach" and following is not None and _unexplained_close(following):
        out.append("kinematics:approach before unexplained close")
    if row.kind == "retract" and previous is not None and _unexplained_open(previous):
        out.append("kinematics:retract after unexplained open")
    return out


def repair_doubts(row: StreamRow, config: ConfidenceConfig) -> tuple[list[str], bool]:
    """The repair rules of ``config.repair_rules`` in the row's provenance (``repair:RULE``, each once), and whether
    a phase of it fell back to the kinematic answer (``vl_failed``)."""
    found: list[str] = []
    for entry in row.provenance:
        for rule in config.repair_rules:
            if (entry == rule or entry.startswith(rule + ":")) and f"repair:{rule}" not in found:
                found.append(f"repair:{rule}")
    return found, "vl_failed" in row.provenance


def row_confidence(
    row: StreamRow,
    evidence: RowEvidence,
    config: ConfidenceConfig,
    *,
    previous: StreamRow | None = None,
    following: StreamRow | None = None,
) -> tuple[float, tuple[str, ...]]:
    """One row's confidence in [0, 1] and its reasons (formula: :class:`~phaselabel.config.ConfidenceConfig`).

    Args:
        row: the aggregated row (its ``flags`` set by the consistency check, if any).
        evidence: the samples' shares, the stream's motion and possession masks.
        config: weights and thresholds.
        previous: the stream's row before it, if any.
        following: the stream's row after it, if any.

    Returns:
        ``(confidence, reasons)``.
    """
    reasons: list[str] = []
    value = 1.0
    agreement, why = sample_doubt(row, evidence.shares)
    if why is not None:
        value *= agreement**config.sample_exponent
        if agreement < 1.0:
            reasons.append(why)
    elif "vl" in row.provenance:
        reasons.append(SINGLE_REASON)
    elif "kinematic" in row.provenance and "vl_failed" not in row.provenance:
        reasons.append(OFFLINE_REASON)
    doubts = kinematic_doubts(row, evidence, config, previous=previous, following=following)
    value *= config.kinematics_factor ** len(doubts)
    reasons += doubts
    repairs, fell_back = repair_doubts(row, config)
    value *= config.repair_factor ** len(repairs)
    reasons += repairs
    if fell_back:
        value *= config.fallback_factor
        reasons.append("repair:vl_failed")
    flags = list(dict.fromkeys(row.flags))
    value *= config.flag_factor ** len(flags)
    reasons += [f"flag:{f}" for f in flags]
    duration_s = row.end_s - row.start_s
    if duration_s < config.short_row_s:
        value *= config.short_floor + (1.0 - config.short_floor) * max(duration_s, 0.0) / config.short_row_s
        reasons.append(f"short:{duration_s:.1f} s")
    return float(min(max(value, 0.0), 1.0)), tuple(reasons)


def score_rows(
    streams: Mapping[str, Sequence[StreamRow]],
    *,
    shares: Mapping[int, Mapping[str, Share]],
    moving: Mapping[str, BoolArray],
    held: Mapping[str, BoolArray],
    config: ConfidenceConfig | None = None,
) -> dict[str, list[StreamRow]]:
    """Every row with its :attr:`~StreamRow.confidence` and :attr:`~StreamRow.confidence_reasons` set.

    Args:
        streams: the aggregated rows per stream.
        shares: per phase index, the voted fields' shares (phases without samples absent).
        moving: per stream, (T,) whether it moves (arms: their own activity; ``base``: base motion); a stream
            without a mask counts as still.
        held: per arm, (T,) whether its possession track holds something.
        config: weights and thresholds; defaults when None.

    Returns:
        New rows, same order; nothing else changed.
    """
    cfg = config or ConfidenceConfig()
    out: dict[str, list[StreamRow]] = {}
    for name, rows in streams.items():
        n = max((r.end_frame for r in rows), default=0)
        evidence = RowEvidence(
            shares=shares,
            moving=moving[name] if name in moving else np.zeros(n, dtype=bool),
            held=held.get(name),
        )
        scored = []
        for i, row in enumerate(rows):
            around = {"previous": rows[i - 1] if i else None, "following": rows[i + 1] if i + 1 < len(rows) else None}
            value, reasons = row_confidence(row, evidence, cfg, **around)
            scored.append(replace(row, confidence=round(value, 4), confidence_reasons=reasons))
        out[name] = scored
    return out


def base_motion(phases: Sequence[Phase], n_frames: int) -> BoolArray:
    """(T,) whether the base drives or turns: the frames of the phases whose base label is ``NAV``."""
    mask = np.zeros(n_frames, dtype=bool)
    for p in phases:
        if p.base_label == "NAV":
            mask[p.start_frame : p.end_frame] = True
    return mask


def score_labels(
    streams: Mapping[str, Sequence[StreamRow]],
    seg: Segmentation,
    reasoning: EpisodeReasoning,
    config: ConfidenceConfig | None = None,
) -> dict[str, list[StreamRow]]:
    """:func:`score_rows` of one labelled episode: shares from its reasoning, motion and holds from its segmentation.

    Args:
        streams: the episode's rows (after the consistency check).
        seg: its segmentation (arm activity, possession tracks, phases for the base motion).
        reasoning: its per-phase reasoning (the votes of K > 1 samples).
        config: weights and thresholds; defaults when None.

    Returns:
        The rows with confidence and reasons.
    """
    shares = {p.index: p.vote.shares for p in reasoning.phases if p.vote is not None}
    moving: dict[str, BoolArray] = {name: np.asarray(mask, dtype=bool) for name, mask in seg.arm_active.items()}
    moving["base"] = base_motion(seg.phases, seg.n_frames)
    held = {name: track.held_mask() for name, track in seg.possession.items()}
    return score_rows(streams, shares=shares, moving=moving, held=held, config=config)
