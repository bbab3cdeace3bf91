"""Base rows cut at the base's own active runs: exact pieces, and rows left alone."""

from __future__ import annotations

from collections import Counter

import numpy as np

from phaselabel.aggregate.base_motion import MOTION_SPLIT_RULE, split_base_at_motion
from phaselabel.aggregate.rows import StreamRow

FPS = 10.0
N = 100
TIMES = np.arange(N + 1) / FPS
THRESHOLDS = np.array([0.05, 0.05, 0.1])


def _row(start: int, end: int, kind: str, direction: str | None, obj: str | None = None) -> StreamRow:
    return StreamRow(
        stream="base",
        start_frame=start,
        end_frame=end,
        start_s=start / FPS,
        end_s=end / FPS,
        kind=kind,
        verbs=("go",),
        object=obj,
        event="OTHERS" if kind != "idle" else "STABLE",
        description="",
        phase_ids=(0,),
        provenance=("kinematic",),
        direction=direction,
    )


def _motion(*runs: tuple[int, int, int, float]) -> tuple[np.ndarray, np.ndarray]:
    """(mask, velocity) with ``(start, end, axis, value)`` runs of motion."""
    mask = np.zeros(N, dtype=bool)
    velocity = np.zeros((N, 3))
    for start, end, axis, value in runs:
        mask[start:end] = True
        velocity[start:end, axis] = value
    return mask, velocity


def _cut(rows: list[StreamRow], mask: np.ndarray, velocity: np.ndarray) -> tuple[list[tuple], Counter[str]]:
    counts: Counter[str] = Counter()
    out = split_base_at_motion(rows, mask, velocity, THRESHOLDS, TIMES, min_frames=4, counts=counts)
    return [(r.kind, r.start_frame, r.end_frame, r.direction, r.object, r.provenance[-1]) for r in out], counts


def test_a_turn_a_stop_and_a_strafe_in_one_row_become_three_rows() -> None:
    mask, velocity = _motion((20, 50, 2, 0.5), (56, 80, 1, -0.2))  # turn left, 0.6 s still, strafe right
    rows = [_row(0, 20, "idle", None), _row(20, 80, "turn", "turn_left", "shelf"), _row(80, N, "idle", None)]
    got, counts = _cut(rows, mask, velocity)
    assert got == [
        ("idle", 0, 20, None, None, "kinematic"),
        ("turn", 20, 50, "turn_left", "shelf", MOTION_SPLIT_RULE),
        ("idle", 50, 56, None, None, MOTION_SPLIT_RULE),
        ("navigate", 56, 80, "right", "shelf", MOTION_SPLIT_RULE),
        ("idle", 80, N, None, None, "kinematic"),
    ]
    assert counts[MOTION_SPLIT_RULE] == 1


def test_a_still_end_becomes_idle_and_a_short_gap_joins_the_run_before() -> None:
    mask, velocity = _motion((10, 30, 0, 0.3), (32, 60, 0, 0.3))  # forward, a 0.2 s dip, forward; still to 90
    got, _ = _cut(
        [_row(0, 10, "idle", None), _row(10, 90, "navigate", "forward"), _row(90, N, "idle", None)], mask, velocity
    )
    assert got == [
        ("idle", 0, 10, None, None, "kinematic"),
        ("navigate", 10, 60, "forward", None, MOTION_SPLIT_RULE),
        ("idle", 60, 90, None, None, MOTION_SPLIT_RULE),
        ("idle", 90, N, None, None, "kinematic"),
    ]


def test_rows_that_move_one_way_throughout_are_left_alone() -> None:
    mask, velocity = _motion((10, 90, 0, 0.3))
    rows = [_row(0, 10, "idle", None), _row(10, 90, "navigate", "forward"), _row(90, N, "idle", None)]
    got, counts = _cut(rows, mask, velocity)
    assert [g[:4] for g in got] == [("idle", 0, 10, None), ("navigate", 10, 90, "forward"), ("idle", 90, N, None)]
    assert counts == Counter()
