"""Arm rows against the arm's possession track (design §2.3, §4): one track says what is held, rows follow it.

The track (:mod:`phaselabel.segment.possession`) classifies every gripper event; a row that says
otherwise is repaired, each rule recorded in the row's provenance and counted:

* ``possession:missed-grasp``: a row whose last act is a missed grasp (a close on nothing after an
  approach) becomes a row of its own: kind ``grasp``, event ``OTHERS``, no object, a description that
  says it missed (people look for failed attempts);
* ``possession:relax``: a grasp row whose only closes are the hand relaxing (a close on nothing with no
  approach before it), with nothing held at its end, becomes ``idle``;
* ``possession:grasp-of-nothing``: a grasp row without a close that grasps or misses, with nothing held
  at its end, becomes ``approach`` (an approach row right before an acquire folds into it later);
* ``possession:release-of-nothing``: a release row without a release, where nothing is held at its
  first frame or the frame before (a pre-grasp opening, or a model's release of nothing), becomes
  ``approach`` when it holds a pre-grasp opening or a grasp row follows, ``retract`` after a release or
  retract row, else ``idle``;
* ``possession:hold-of-nothing``: a hold row in which nothing is held becomes ``retract`` after a release
  or retract row, ``approach`` before a grasp row, else ``idle``.

Last, every grasp, hold and release row that overlaps a hold names the hold's evidence in its provenance
(``possession:blocked``, ``possession:aperture``, ``possession:command-only``, ``possession:state-only``;
not counted as rules). Only a :attr:`~phaselabel.segment.possession.PossessionTrack.classified` track
repairs or tags rows (one inferred from a gripper signal, or rebuilt from classified events); unclassified
events only drive the event cut, as before possession was inferred.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import replace

from phaselabel.aggregate.merge import with_rule
from phaselabel.aggregate.rows import MISSED_GRASP_RULE, StreamRow
from phaselabel.segment.gripper import GripperEvent
from phaselabel.segment.possession import ACT_ROLES, EVIDENCE_WORDS, PossessionTrack

__all__ = [
    "GRASP_OF_NOTHING_RULE",
    "HOLD_OF_NOTHING_RULE",
    "MISSED_GRASP_RULE",
    "RELAX_RULE",
    "RELEASE_OF_NOTHING_RULE",
    "acts",
    "missed_grasp_row",
    "releases",
    "repair_possession",
    "tag_evidence",
]

RELAX_RULE = "possession:relax"
GRASP_OF_NOTHING_RULE = "possession:grasp-of-nothing"
RELEASE_OF_NOTHING_RULE = "possession:release-of-nothing"
HOLD_OF_NOTHING_RULE = "possession:hold-of-nothing"
_EVENT = {"approach": "OTHERS", "retract": "OTHERS", "idle": "STABLE"}


def acts(events: Sequence[GripperEvent]) -> list[GripperEvent]:
    """The events that act on what is held: grasps, missed grasps, releases (and unclassified events)."""
    return [e for e in events if e.role is None or e.role in ACT_ROLES]


def releases(events: Sequence[GripperEvent]) -> list[GripperEvent]:
    """The opens that let go of something (``release``, or an unclassified open)."""
    return [e for e in events if e.kind == "open" and e.role in (None, "release")]


def missed_grasp_row(
    row: StreamRow, event: GripperEvent, track: PossessionTrack, counts: Counter[str] | None = None
) -> StreamRow:
    """``row`` as the missed grasp at ``event``: kind grasp, event OTHERS, no object, says it missed."""
    who = track.effector if track.has_evidence else "arm"
    why = f" ({EVIDENCE_WORDS[event.evidence]})" if event.evidence is not None else ""
    return with_rule(
        row,
        MISSED_GRASP_RULE,
        counts,
        kind="grasp",
        event="OTHERS",
        object=None,
        verbs=("grasp",),
        description=f"Missed grasp: the {row.stream} {who} closed on nothing at {event.t_s:.2f} s{why}",
        extra={**row.extra, "lemmas": ("grasp",)},
    )


def _empty_kind(rows: Sequence[StreamRow], i: int) -> str:
    """What a row in which nothing is held is, from its neighbours (see the module docstring)."""
    row = rows[i]
    after = rows[i + 1].kind if i + 1 < len(rows) else None
    before = rows[i - 1].kind if i > 0 else None
    if any(e.role == "pre_grasp" for e in row.gripper_events) or after == "grasp":
        return "approach"
    if before in ("release", "retract"):
        return "retract"
    return "idle"


def _emptied(row: StreamRow, kind: str, rule: str, counts: Counter[str] | None) -> StreamRow:
    obj = row.object if kind == "approach" else None
    return with_rule(row, rule, counts, kind=kind, event=_EVENT[kind], object=obj)


def repair_possession(
    rows: Sequence[StreamRow], track: PossessionTrack, counts: Counter[str] | None = None
) -> list[StreamRow]:
    """Repair the rows of one arm that contradict its possession track (rules in the module docstring).

    Args:
        rows: the arm's rows in order (after the event cut).
        track: the arm's possession track.
        counts: rule counter to update.

    Returns:
        The rows, repaired; unchanged when the track is not classified.
    """
    if not track.classified:
        return list(rows)
    held = track.held_mask()
    out = list(rows)
    for i, row in enumerate(out):
        mine = acts(row.gripper_events)
        if mine and mine[-1].role == "missed_grasp":
            if not row.missed_grasp:
                out[i] = missed_grasp_row(row, mine[-1], track, counts)
            continue
        span = held[row.start_frame : row.end_frame]
        before = row.start_frame > 0 and bool(held[row.start_frame - 1])
        closes = [e for e in row.gripper_events if e.kind == "close"]
        if row.kind == "grasp" and not span[-1]:
            if any(e.role in (None, "grasp", "regrasp", "missed_grasp") for e in closes):
                continue
            if any(e.role == "relax" for e in closes):
                out[i] = _emptied(row, "idle", RELAX_RULE, counts)
            else:
                out[i] = _emptied(row, "approach", GRASP_OF_NOTHING_RULE, counts)
        elif row.kind == "release" and not releases(row.gripper_events) and not before and not span.any():
            out[i] = _emptied(row, _empty_kind(out, i), RELEASE_OF_NOTHING_RULE, counts)
        elif row.kind == "hold" and not span.any():
            out[i] = _emptied(row, _empty_kind(out, i), HOLD_OF_NOTHING_RULE, counts)
    return out


def tag_evidence(rows: Sequence[StreamRow], track: PossessionTrack) -> list[StreamRow]:
    """Name in each grasp, hold and release row's provenance the evidence of the hold it overlaps.

    A release row overlaps the hold it ends (its first frame is the hold's end). Not counted as a rule.
    """
    if not track.classified or not track.holds:
        return list(rows)
    out: list[StreamRow] = []
    for row in rows:
        hold = None
        if row.kind in ("grasp", "hold", "release") and not row.missed_grasp:
            reach = 1 if row.kind == "release" else 0
            hold = next(
                (h for h in track.holds if h.start_frame < row.end_frame and row.start_frame < h.end_frame + reach),
                None,
            )
        tag = None if hold is None else f"possession:{hold.evidence}"
        if tag is None or tag in row.provenance:
            out.append(row)
        else:
            out.append(replace(row, provenance=(*row.provenance, tag)))
    return out
