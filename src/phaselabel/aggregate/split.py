"""Cut an arm's rows at its gripper events (a step beyond the paper; see :class:`AggregateConfig`).

Shaping (design §2.5) folds the short pause in which a gripper closes or opens into the motion around
it, so one phase of a moving arm can hold a reach, a grasp, a carry and a release. The events inside
it are kinematic facts, so the row is cut at the events that act on what is held (grasps, missed
grasps, releases: the roles the arm's possession track gave them) and each piece gets the class the
events and the track imply:

- a piece that contains a release: ``release`` (event ``RELEASE``);
- a piece that contains a grasp: ``grasp`` (event ``ACQUIRE``); the grasp piece runs from the close
  event for :attr:`~phaselabel.config.AggregateConfig.grasp_settle_s`;
- a piece that contains a missed grasp: the same span, a missed-grasp row (kind ``grasp``, event
  ``OTHERS``, no object, :data:`~phaselabel.aggregate.possession.MISSED_GRASP_RULE`);
- otherwise, while the track holds something: ``hold`` (a regrasp inside a hold makes no cut);
- before a grasp, a missed grasp or a pre-grasp opening with nothing held: ``approach`` (a pre-grasp
  opening is part of the approach, never a release);
- otherwise (after a release; a hand relaxing): ``retract``.

Unclassified events (no track) are read as before: a close is a grasp, an open a release.

Rows of phases in which the arm is still are cut the same way (``split_still_phases``, on by default): a
handover is mostly still arms whose grippers act — the giver holds until it opens, the receiver grasps
from its close on — and a still arm that opens holds until the open. ``bench/labels.py`` on the
synthetic suite with the offline reasoner: row F1 ±1 s left 0.944 → 0.997, right 0.963 → 0.992; class
accuracy on handovers 0.904/0.929 → 0.952/0.972 (left/right).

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

from phaselabel.aggregate.possession import acts, missed_grasp_row
from phaselabel.aggregate.rows import StreamRow
from phaselabel.config import AggregateConfig, frames
from phaselabel.episode import Arm
from phaselabel.segment.gripper import GripperEvent
from phaselabel.segment.possession import PossessionTrack, track_from_events

__all__ = ["RELEASE_AT_OPEN_RULE", "SETTLE_RULE", "SPLIT_RULE", "end_grasp_at_settle", "split_at_events"]

#: Provenance entry (and rule count key) of a row made by cutting at gripper events.
SPLIT_RULE = "split:gripper-event"
#: Provenance entry (and rule count key) of the hold cut off a grasp row that outlasts its settle time.
SETTLE_RULE = "split:grasp-settle"
#: Provenance entry (and rule count key) of the hold cut off a release row that starts before its open.
RELEASE_AT_OPEN_RULE = "split:release-at-open"

_PLAIN_VERB = {"approach": "reach", "grasp": "grasp", "hold": "hold", "release": "release", "retract": "retract"}
_EVENT = {"grasp": "ACQUIRE", "release": "RELEASE", "approach": "OTHERS", "hold": "OTHERS", "retract": "OTHERS"}


def _cuts(row: StreamRow, events: Sequence[GripperEvent], settle: int, min_len: int) -> list[int]:
    """Frames at which to cut ``row`` at its acts (sorted, each piece at least ``min_len`` frames)."""
    wanted: list[int] = []
    for e in acts(events):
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


def _leads_to_grasp(event: GripperEvent) -> bool:
    """Whether an approach leads to ``event``: a try to grasp (hit or miss) or the opening before one."""
    if event.kind == "close":
        return event.role in (None, "grasp", "missed_grasp")
    return event.role == "pre_grasp"


def _piece_kind(inside: Sequence[GripperEvent], holding: bool, ahead: GripperEvent | None) -> str:
    """The class of one piece from its acts, whether the track holds something, and the next act ahead."""
    done = acts(inside)
    if done:
        return "release" if done[-1].kind == "open" else "grasp"
    if holding:
        return "hold"
    if ahead is not None and _leads_to_grasp(ahead):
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
    track: PossessionTrack | None = None,
) -> list[StreamRow]:
    """Cut every row of an active phase at its gripper events (rules in the module docstring).

    Args:
        rows: one raw row per phase, in order, with their ``gripper_events``.
        times: (T+1,) frame times with the episode end appended, seconds.
        fps: frame rate, Hz (converts the config's seconds to frames).
        active: per row, whether this arm moves in the row's phase; rows of still phases (where a
            pause of one second or more was kept as its own phase) are left whole unless
            ``config.split_still_phases``.
        config: the settle time and minimum piece length.
        counts: rule counter (``split:gripper-event`` += one per row cut, and the missed grasps).
        track: this arm's possession track (what is held, the events' roles); None: rebuilt from the
            rows' events (:func:`~phaselabel.segment.possession.track_from_events`).

    Returns:
        The rows, cut; rows without events or of inactive phases unchanged.
    """
    cfg = config or AggregateConfig()
    if not cfg.split_at_events:
        return list(rows)
    if track is None:
        arm: Arm = "right" if rows and rows[0].stream == "right" else "left"
        track = track_from_events(arm, [e for r in rows for e in r.gripper_events], times[:-1], fps)
    held = track.held_mask()
    settle = frames(cfg.grasp_settle_s, fps)
    min_len = frames(cfg.min_piece_s, fps)
    out: list[StreamRow] = []
    for row, is_active in zip(rows, active, strict=True):
        events = sorted(row.gripper_events, key=lambda e: e.frame)
        cuts = _cuts(row, events, settle, min_len) if ((is_active or cfg.split_still_phases) and events) else []
        if not cuts:
            out.append(row)
            continue
        bounds = [row.start_frame, *cuts, row.end_frame]
        for s, e in itertools.pairwise(bounds):
            inside = [ev for ev in events if s <= ev.frame < e]
            ahead = next((ev for ev in events if ev.frame >= e and (acts([ev]) or _leads_to_grasp(ev))), None)
            kind = _piece_kind(inside, bool(held[s]), ahead)
            same = row.kind == kind
            verb = row.verb if same else _PLAIN_VERB[kind]
            piece = replace(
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
            done = acts(inside)
            if done and done[-1].role == "missed_grasp":
                piece = missed_grasp_row(piece, done[-1], track, counts)
            out.append(piece)
        if counts is not None:
            counts[SPLIT_RULE] += 1
    return out


def end_grasp_at_settle(
    rows: Sequence[StreamRow],
    times: NDArray[np.float64],
    fps: float,
    *,
    track: PossessionTrack,
    config: AggregateConfig | None = None,
    counts: Counter[str] | None = None,
) -> list[StreamRow]:
    """Start every release row at its release open and end every grasp row ``grasp_settle_s`` after its grasp
    close; the cut-off pieces, while held, are holds.

    The cut inside one phase (:func:`split_at_events`) cannot see a grasp whose close falls at the end of a
    phase: the next phase's answer still says grasp and the merged row runs on into the hold; nor a release
    whose open comes early in a phase after one the model already called a release (the lowering before
    it). Rows are cut only where the cut-off piece is at least ``min_piece_s`` long and the track holds
    throughout it.
    """
    cfg = config or AggregateConfig()
    if not cfg.split_at_events:
        return list(rows)
    settle = frames(cfg.grasp_settle_s, fps)
    min_len = frames(cfg.min_piece_s, fps)
    held = track.held_mask()
    out: list[StreamRow] = []
    for row in _release_at_open(rows, times, held, min_len, counts):
        closes = [e.frame for e in row.gripper_events if e.kind == "close" and e.role == "grasp"]
        cut = closes[-1] + settle if closes and row.kind == "grasp" and not row.missed_grasp else row.end_frame
        if row.end_frame - cut < min_len or not held[cut : row.end_frame].all():
            out.append(row)
            continue
        out += _cut_off_hold(row, cut, times, SETTLE_RULE, hold_first=False)
        if counts is not None:
            counts[SETTLE_RULE] += 1
    return out


def _cut_off_hold(
    row: StreamRow, cut: int, times: NDArray[np.float64], rule: str, *, hold_first: bool
) -> tuple[StreamRow, StreamRow]:
    """``row`` cut at frame ``cut`` into two rows, each with the gripper events on its side; the piece before
    the cut (``hold_first``) or the one after it becomes a hold that carries ``rule``."""
    before = replace(
        row,
        end_frame=cut,
        end_s=float(times[cut]),
        gripper_events=tuple(e for e in row.gripper_events if e.frame < cut),
    )
    after = replace(
        row,
        start_frame=cut,
        start_s=float(times[cut]),
        gripper_events=tuple(e for e in row.gripper_events if e.frame >= cut),
    )

    def hold(piece: StreamRow) -> StreamRow:
        return replace(
            piece,
            kind="hold",
            verbs=("hold",),
            event="OTHERS",
            provenance=(*row.provenance, rule),
            extra={**row.extra, "lemmas": ("hold",)},
        )

    return (hold(before), after) if hold_first else (before, hold(after))


def _release_at_open(
    rows: Sequence[StreamRow],
    times: NDArray[np.float64],
    held: NDArray[np.bool_],
    min_len: int,
    counts: Counter[str] | None,
) -> list[StreamRow]:
    out: list[StreamRow] = []
    for row in rows:
        opens = [e.frame for e in row.gripper_events if e.kind == "open" and e.role == "release"]
        cut = opens[0] if opens and row.kind == "release" else row.start_frame
        if cut - row.start_frame < min_len or not held[row.start_frame : cut].all():
            out.append(row)
            continue
        out += _cut_off_hold(row, cut, times, RELEASE_AT_OPEN_RULE, hold_first=True)
        if counts is not None:
            counts[RELEASE_AT_OPEN_RULE] += 1
    return out
