"""Cut base rows where the base itself changes what it does (design §4.1; beyond the paper).

Shaping (design §2.5) folds a pause shorter than the minimum phase duration into the phases around it, so
one NAV phase can hold a turn, a short stop and a strafe, and its row gets the dominant direction of all of
it, and a NAV phase runs on while only an arm still moves. The base's own signed segmentation
(:attr:`Segmentation.base`) knows its active runs, so a navigate or turn row is cut at them: each run of one
direction becomes a row of its own (``turn`` for a turn, else ``navigate``), a still stretch of at least
``AggregateConfig.min_piece_s`` before, between or after the runs ``idle`` (a shorter one joins the run
before it), and the pieces record ``base:motion-split``; the rows are then merged again (``base:merge``).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import replace

from phaselabel._shared.arrays import BoolArray, FloatArray
from phaselabel._shared.runs import true_runs
from phaselabel.aggregate.rows import StreamRow
from phaselabel.segment.pipeline import nav_direction

__all__ = ["MOTION_SPLIT_RULE", "split_base_at_motion"]

#: Provenance entry (and rule count key) of a base row cut at the base's own runs.
MOTION_SPLIT_RULE = "base:motion-split"
_TURNS = ("turn_left", "turn_right")


def _pieces(
    row: StreamRow,
    starts: Sequence[int],
    ends: Sequence[int],
    velocity: FloatArray,
    thresholds: FloatArray,
    min_frames: int,
) -> list[tuple[int, int, str]]:
    """``(start, end, direction or "idle")`` pieces of one row: one per run of one direction, still stretches
    of at least ``min_frames`` idle (shorter ones join the run before, or the first run)."""
    pieces: list[tuple[int, int, str]] = []
    cursor = row.start_frame
    for s, e in zip(starts, ends, strict=True):
        d = nav_direction(velocity[s:e], thresholds)
        if s - cursor >= min_frames:
            pieces.append((cursor, s, "idle"))
        elif pieces:
            pieces[-1] = (pieces[-1][0], s, pieces[-1][2])
        else:
            s = cursor
        if pieces and pieces[-1][2] == d:
            pieces[-1] = (pieces[-1][0], e, d)
        else:
            pieces.append((pieces[-1][1] if pieces else s, e, d))
        cursor = e
    if not pieces:
        return [(row.start_frame, row.end_frame, row.direction or "idle")]
    if row.end_frame - cursor >= min_frames:
        pieces.append((cursor, row.end_frame, "idle"))
    else:
        pieces[-1] = (pieces[-1][0], row.end_frame, pieces[-1][2])
    return pieces


def split_base_at_motion(
    rows: Sequence[StreamRow],
    mask: BoolArray,
    velocity: FloatArray,
    thresholds: FloatArray,
    times: FloatArray,
    *,
    min_frames: int,
    counts: Counter[str] | None = None,
) -> list[StreamRow]:
    """Cut navigate/turn rows at the base's own active runs when the runs go different ways.

    Args:
        rows: the merged base rows, covering ``[0, T)``.
        mask: (T,) the base moves (its final active segments).
        velocity: (T, 3) robot-frame base velocity (forward, lateral, yaw).
        thresholds: (3,) the activity thresholds of the three components.
        times: (T+1,) frame times with the episode end appended, seconds.
        min_frames: the shortest still gap that becomes an idle row, frames.
        counts: rule counter (``base:motion-split`` += one per row cut).

    Returns:
        The rows, cut (not yet merged with their neighbours); every other row unchanged.
    """
    out: list[StreamRow] = []
    for row in rows:
        if row.kind not in ("navigate", "turn"):
            out.append(row)
            continue
        starts, ends = true_runs(mask[row.start_frame : row.end_frame])
        starts, ends = starts + row.start_frame, ends + row.start_frame
        pieces = _pieces(row, starts.tolist(), ends.tolist(), velocity, thresholds, min_frames)
        if len(pieces) < 2:
            out.append(row)
            continue
        for s, e, d in pieces:
            kind = "idle" if d == "idle" else "turn" if d in _TURNS else "navigate"
            out.append(
                replace(
                    row,
                    start_frame=s,
                    end_frame=e,
                    start_s=float(times[s]),
                    end_s=float(times[e]),
                    kind=kind,
                    direction=None if d == "idle" else d,
                    object=None if d == "idle" else row.object,
                    event="STABLE" if d == "idle" else "OTHERS",
                    provenance=(*row.provenance, MOTION_SPLIT_RULE),
                )
            )
        if counts is not None:
            counts[MOTION_SPLIT_RULE] += 1
    return out
