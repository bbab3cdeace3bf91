"""End an arm's rows at that arm's own activity edges (design §4.1; beyond the paper).

Phases are shared by both arms: when one arm withdraws while the other still moves, the phase — and
so the withdrawing arm's ``approach``/``retract``/``release`` row — runs on until the *other* arm
stops. The segmentation knows each arm's own activity (:attr:`Segmentation.arm_active`), so a
moving row is cut where its arm is still for at least ``AggregateConfig.min_piece_s`` at the row's
end (approach, retract and release rows) or at its start (approach, retract and grasp rows: a receiver
that waits while the giver brings the object starts its grasp when it starts to move) with no gripper
event of that arm inside: the
still piece becomes ``hold`` while the arm holds something, else ``idle`` (provenance
``activity:own-edge``), and the rows are merged again.

Measured by ``bench/labels.py`` on the synthetic suite with the offline reasoner (rows "no own-edge cut" vs
"aggregated", both with the still-phase event cut): left arm row F1 / class accuracy 0.997 / 0.983 → 1.000 /
0.989, right 0.976 / 0.975 → 0.997 / 0.986. The base's own runs cut its rows the same way
(:mod:`phaselabel.aggregate.base_motion`).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from phaselabel._shared.arrays import BoolArray, FloatArray
from phaselabel.aggregate.rows import StreamRow

__all__ = ["OWN_EDGE_RULE", "end_at_own_activity"]

#: Provenance entry (and rule count key) of a still piece cut from a moving row.
OWN_EDGE_RULE = "activity:own-edge"

#: Row kinds of a moving arm that can outlast the arm's own motion (their still end is cut off).
_MOVING = ("approach", "retract", "release")
#: Row kinds that can start before the arm itself moves (their still start is cut off).
_STARTS_MOVING = ("approach", "retract", "grasp")


def _still_piece(row: StreamRow, start: int, end: int, held: BoolArray, times: FloatArray) -> StreamRow:
    holding = bool(held[start:end].all())
    return replace(
        row,
        start_frame=start,
        end_frame=end,
        start_s=float(times[start]),
        end_s=float(times[end]),
        kind="hold" if holding else "idle",
        verbs=("hold",) if holding else ("idle",),
        object=row.object if holding else None,
        event="OTHERS" if holding else "STABLE",
        gripper_events=(),
        provenance=(*row.provenance, OWN_EDGE_RULE),
    )


def end_at_own_activity(
    rows: Sequence[StreamRow],
    active: BoolArray,
    held: BoolArray,
    times: FloatArray,
    *,
    min_frames: int,
    counts: Counter[str] | None = None,
) -> list[StreamRow]:
    """Cut the still ends off this arm's moving rows (rules in the module docstring).

    Args:
        rows: the arm's aggregated rows, covering ``[0, T)``.
        active: (T,) this arm moves by itself.
        held: (T,) this arm holds something (its possession track).
        times: (T+1,) frame times with the episode end appended, seconds.
        min_frames: the shortest still piece that is cut off, frames.
        counts: rule counter (``activity:own-edge`` += one per piece cut off).

    Returns:
        The rows with still pieces cut off (not yet merged with their neighbours).
    """
    out: list[StreamRow] = []
    for row in rows:
        span = active[row.start_frame : row.end_frame]
        if row.kind not in (*_MOVING, *_STARTS_MOVING) or not span.any() or span.all():
            out.append(row)
            continue
        moving = np.flatnonzero(span)
        first, last = row.start_frame + int(moving[0]), row.start_frame + int(moving[-1]) + 1
        events = [e.frame for e in row.gripper_events]
        start, end = row.start_frame, row.end_frame
        if row.kind in _STARTS_MOVING and first - start >= min_frames and not any(start <= f < first for f in events):
            start = first
        if row.kind in _MOVING and end - last >= min_frames and not any(last <= f < end for f in events):
            end = last
        if start > row.start_frame:
            out.append(_still_piece(row, row.start_frame, start, held, times))
        out.append(replace(row, start_frame=start, end_frame=end, start_s=float(times[start]), end_s=float(times[end])))
        if end < row.end_frame:
            out.append(_still_piece(row, end, row.end_frame, held, times))
        if counts is not None:
            counts[OWN_EDGE_RULE] += (start > row.start_frame) + (end < row.end_frame)
    return out
