"""Cut an arm's rows at its gripper events (a step beyond the paper; see :class:`AggregateConfig`).

Shaping (design §2.5) folds the short pause in which a gripper closes or opens into the motion around
it, so one phase of a moving arm can hold a reach, a grasp, a carry and a release. The events inside
it are kinematic facts, so the row is cut at them and each piece gets the class the events imply:

- a piece that contains an open event: ``release`` (event ``RELEASE``);
- a piece that contains a close event: ``grasp`` (event ``ACQUIRE``); the grasp piece runs from the
  close event for :attr:`~phaselabel.config.AggregateConfig.grasp_settle_s`;
- otherwise, while the object is held (after a close, before an open): ``hold``;
- before a close event with nothing held: ``approach``;
- after an open event: ``retract``.

No cut leaves a piece shorter than ``min_piece_s``. Pieces keep the phase id, object and
description; their verb is the answer's verb when it names the piece's class, else the class's
plain verb. The later design §4 rules then merge them like any other rows (the approach piece and the
grasp piece become one grasp row; the release piece absorbs the retract).
"""

from __future__ import annotations

import itertools
from collections import Counter
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from phaselabel.aggregate.rows import StreamRow
from phaselabel.config import AggregateConfig, frames
from phaselabel.segment.gripper import GripperEvent

__all__ = ["SPLIT_RULE", "split_at_events"]

#: Provenance entry (and rule count key) of a row made by cutting at gripper events.
SPLIT_RULE = "split:gripper-event"

_PLAIN_VERB = {"approach": "reach", "grasp": "grasp", "hold": "hold", "release": "release", "retract": "retract"}
_EVENT = {"grasp": "ACQUIRE", "release": "RELEASE", "approach": "OTHERS", "hold": "OTHERS", "retract": "OTHERS"}


def _cuts(row: StreamRow, events: Sequence[GripperEvent], settle: int, min_len: int) -> list[int]:
    """Frames at which to cut ``row`` (sorted, each piece at least ``min_len`` frames)."""
    wanted: list[int] = []
    for e in events:
        wanted.append(e.frame)
        if e.kind == "close":
            wanted.append(e.frame + settle)
    cuts: list[int] = []
    last = row.start_frame
    for f in sorted(set(wanted)):
        if f - last >= min_len and row.end_frame - f >= min_len:
            cuts.append(f)
            last = f
    return cuts


def _piece_kind(inside: Sequence[GripperEvent], holding: bool, next_event: GripperEvent | None) -> str:
    if inside:
        return "release" if inside[-1].kind == "open" else "grasp"
    if holding:
        return "hold"
    if next_event is not None and next_event.kind == "close":
        return "approach"
    return "retract"


def split_at_events(
    rows: Sequence[StreamRow],
    times: NDArray[np.float64],
    fps: float,
    *,
    active: Sequence[bool],
    config: AggregateConfig | None = None,
    counts: Counter[str] | None = None,
) -> list[StreamRow]:
    """Cut every row of an active phase at its gripper events (rules in the module docstring).

    Args:
        rows: one raw row per phase, in order, with their ``gripper_events``.
        times: (T+1,) frame times with the episode end appended, seconds.
        fps: frame rate, Hz (converts the config's seconds to frames).
        active: per row, whether this arm moves in the row's phase; rows of still phases (where a
            pause of one second or more was kept as its own phase) are left whole.
        config: the settle time and minimum piece length.
        counts: rule counter (``split:gripper-event`` += one per row cut).

    Returns:
        The rows, cut; rows without events or of inactive phases unchanged.
    """
    cfg = config or AggregateConfig()
    if not cfg.split_at_events:
        return list(rows)
    settle = frames(cfg.grasp_settle_s, fps)
    min_len = frames(cfg.min_piece_s, fps)
    out: list[StreamRow] = []
    for row, is_active in zip(rows, active, strict=True):
        events = sorted(row.gripper_events, key=lambda e: e.frame)
        cuts = _cuts(row, events, settle, min_len) if (is_active and events) else []
        if not cuts:
            out.append(row)
            continue
        bounds = [row.start_frame, *cuts, row.end_frame]
        # held at the row start when the first event is an open
        holding = events[0].kind == "open"
        for s, e in itertools.pairwise(bounds):
            inside = [ev for ev in events if s <= ev.frame < e]
            kind = _piece_kind(inside, holding, next((ev for ev in events if ev.frame >= e), None))
            if inside:
                holding = inside[-1].kind == "close"
            same = row.kind == kind
            verb = row.verb if same else _PLAIN_VERB[kind]
            out.append(
                replace(
                    row,
                    start_frame=s,
                    end_frame=e,
                    start_s=float(times[s]),
                    end_s=float(times[e]),
                    kind=kind,
                    verbs=(verb,),
                    event=_EVENT[kind],
                    gripper_events=tuple(inside),
                    provenance=(*row.provenance, SPLIT_RULE),
                    extra=row.extra if same else {**row.extra, "lemmas": (verb,)},
                )
            )
        if counts is not None:
            counts[SPLIT_RULE] += 1
    return out
