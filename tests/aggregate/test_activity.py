"""Arm rows end at the arm's own activity edges, not where the other arm stops (aggregate/activity.py)."""

from __future__ import annotations

from collections import Counter

import numpy as np

from phaselabel.aggregate.activity import OWN_EDGE_RULE, end_at_own_activity
from phaselabel.aggregate.rows import StreamRow
from phaselabel.segment.gripper import GripperEvent

FPS = 10.0
T = 60
TIMES = np.arange(T + 1) / FPS


def _row(
    kind: str, start: int, end: int, *, obj: str | None = "cup", events: tuple[GripperEvent, ...] = ()
) -> StreamRow:
    return StreamRow(
        stream="left", start_frame=start, end_frame=end, start_s=start / FPS, end_s=end / FPS, kind=kind,
        verbs=(kind,), object=obj, event="RELEASE" if kind == "release" else "OTHERS", description="",
        phase_ids=(0,), gripper_events=events, provenance=("vl",),
    )  # fmt: skip


def _spans(rows: list[StreamRow]) -> list[tuple[str, int, int, str | None]]:
    return [(r.kind, r.start_frame, r.end_frame, r.object) for r in rows]


def test_a_withdrawal_ends_where_the_arm_stops_and_the_rest_is_idle() -> None:
    active = np.zeros(T, bool)
    active[10:30] = True  # the arm withdraws 1-3 s; the shared phase runs on to 6 s (the other arm moves)
    held = np.zeros(T, bool)
    counts: Counter[str] = Counter()
    rows = end_at_own_activity(
        [_row("idle", 0, 10, obj=None), _row("retract", 10, 60)], active, held, TIMES, min_frames=4, counts=counts
    )
    assert _spans(rows) == [("idle", 0, 10, None), ("retract", 10, 30, "cup"), ("idle", 30, 60, None)]
    assert rows[2].provenance[-1] == OWN_EDGE_RULE and rows[2].event == "STABLE" and counts[OWN_EDGE_RULE] == 1


def test_an_approach_starts_where_the_arm_starts_and_a_still_hand_that_holds_is_a_hold() -> None:
    active = np.zeros(T, bool)
    active[25:60] = True
    held = np.ones(T, bool)
    rows = end_at_own_activity([_row("approach", 0, 60)], active, held, TIMES, min_frames=4)
    assert _spans(rows) == [("hold", 0, 25, "cup"), ("approach", 25, 60, "cup")]


def test_short_still_ends_rows_of_other_kinds_and_still_parts_with_events_stay_whole() -> None:
    active = np.zeros(T, bool)
    active[0:57] = True  # still for 0.3 s only: shorter than the 0.4 s minimum
    assert _spans(end_at_own_activity([_row("retract", 0, 60)], active, np.zeros(T, bool), TIMES, min_frames=4)) == [
        ("retract", 0, 60, "cup")
    ]
    active[:] = False
    active[0:20] = True
    hold = [_row("hold", 0, 60)]  # only moving kinds are cut
    assert _spans(end_at_own_activity(hold, active, np.ones(T, bool), TIMES, min_frames=4)) == _spans(hold)
    opened = (GripperEvent(arm="left", kind="open", frame=40, t_s=4.0),)
    release = [_row("release", 0, 60, events=opened)]  # the still part holds the open event: kept
    assert _spans(end_at_own_activity(release, active, np.zeros(T, bool), TIMES, min_frames=4)) == _spans(release)
