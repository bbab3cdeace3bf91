"""Accuracy floors on the synthetic benchmark suite: a quality regression fails here, not only in a bench.

The floors sit a little under what the suite measured when they were pinned (every scenario x seeds
0-2 x 15/30 Hz: the numbers ``bench/segmentation.py`` and ``bench/labels.py`` print), measured -> floor:

- phase-boundary F1: 0.944 -> 0.935 at ±0.25 s, 0.956 -> 0.95 at ±0.5 s, 0.963 -> 0.955 at ±1.0 s;
- gripper events found: 348 of 348 -> at most 3 missed; false arm segments per still minute 0 -> 0.05;
- activity IoU: left 0.973 -> 0.965, right 0.971 -> 0.965, base 0.979 -> 0.97, torso 0.988 -> 0.98;
- aggregated rows (kinematic reasoner), F1 at ±1 s: left 0.944 -> 0.935, right 0.947 -> 0.94,
  base 0.910 -> 0.90; time-weighted class accuracy: left 0.975 -> 0.97, right 0.968 -> 0.96,
  base 0.981 -> 0.975.

The whole suite takes about two seconds, so it runs in the fast tier. Each floor is also shown to
fail on a known-worse setting (no boundary refinement; no gripper-event cut), so none is vacuous.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from phaselabel.config import AggregateConfig, SegmentConfig
from phaselabel.datasets.synthetic import LabelInterval, SyntheticEpisode
from phaselabel.errors import ConfigError
from phaselabel.evaluate.boundaries import BoundaryScore
from phaselabel.evaluate.suite import (
    RAW,
    LabelScores,
    RawRow,
    RowScore,
    SegmentationScore,
    SuiteConfig,
    false_segments,
    row_score,
    score_labels,
    score_segmentation,
    suite_episodes,
)

PHASE_F1_FLOORS = {0.25: 0.935, 0.5: 0.95, 1.0: 0.955}
IOU_FLOORS = {"left": 0.965, "right": 0.965, "base": 0.97, "torso": 0.98}
ROW_F1_FLOORS = {"left": 0.935, "right": 0.94, "base": 0.90}
ACCURACY_FLOORS = {"left": 0.97, "right": 0.96, "base": 0.975}


@cache
def _suite() -> tuple[SyntheticEpisode, ...]:
    return tuple(suite_episodes())


@cache
def _segmentation(refine: bool = True) -> SegmentationScore:
    return score_segmentation(_suite(), SegmentConfig(refine_boundaries=refine))


@cache
def _labels(split_at_events: bool = True) -> LabelScores:
    return score_labels(_suite(), aggregations={"aggregated": AggregateConfig(split_at_events=split_at_events)})


def _segmentation_shortfalls(sc: SegmentationScore) -> list[str]:
    out = [
        f"phase F1 ±{m:g} s {sc.boundaries[m].f1:.3f} < {floor}"
        for m, floor in PHASE_F1_FLOORS.items()
        if sc.boundaries[m].f1 < floor
    ]
    if sc.events_matched < sc.events_total - 3:
        out.append(f"gripper events {sc.events_matched}/{sc.events_total}")
    if sc.false_per_minute > 0.05:
        out.append(f"false segments per still minute {sc.false_per_minute:.3f} > 0.05")
    iou = sc.mean_iou()
    out += [f"{s} IoU {iou[s]:.3f} < {floor}" for s, floor in IOU_FLOORS.items() if iou[s] < floor]
    return out


def _label_shortfalls(scores: LabelScores) -> list[str]:
    out = []
    for stream in ROW_F1_FLOORS:
        total = scores.totals[("aggregated", stream)]
        if total.boundaries.f1 < ROW_F1_FLOORS[stream]:
            out.append(f"{stream} rows F1 {total.boundaries.f1:.3f} < {ROW_F1_FLOORS[stream]}")
        if total.accuracy < ACCURACY_FLOORS[stream]:
            out.append(f"{stream} class accuracy {total.accuracy:.3f} < {ACCURACY_FLOORS[stream]}")
    return out


# ---------------------------------------------------------------------------------------------- the floors
def test_segmentation_holds_its_accuracy_floor_on_the_suite() -> None:
    sc = _segmentation()
    assert len(_suite()) == 66 and sc.events_total == 348 and sc.boundaries[0.5].n_true == 741
    assert not _segmentation_shortfalls(sc), _segmentation_shortfalls(sc)
    assert sc.tremor_false_per_minute <= 0.05


def test_label_streams_hold_their_accuracy_floor_on_the_suite() -> None:
    scores = _labels()
    assert not _label_shortfalls(scores), _label_shortfalls(scores)
    for stream in ("left", "right"):  # aggregation is what earns the accuracy: the raw rows are far below
        raw, agg = scores.totals[(RAW, stream)], scores.totals[("aggregated", stream)]
        assert agg.accuracy > raw.accuracy + 0.1 and agg.boundaries.f1 > raw.boundaries.f1 + 0.3


def test_the_floors_catch_a_known_regression() -> None:
    unrefined = _segmentation_shortfalls(_segmentation(refine=False))
    assert any(s.startswith("phase F1 ±0.5 s") for s in unrefined), unrefined  # measured 0.799
    uncut = _label_shortfalls(_labels(split_at_events=False))
    assert any(s.startswith("left class accuracy") for s in uncut), uncut  # measured 0.895
    assert any(s.startswith("right rows F1") for s in uncut), uncut  # measured 0.718


# ---------------------------------------------------------------------------------------------- the scoring pieces
def test_false_segments_count_runs_far_from_any_true_activity() -> None:
    truth = np.zeros(300, dtype=bool)
    truth[100:150] = True
    active = np.zeros(300, dtype=bool)
    active[152:160] = True  # 2 frames after a true run: near it at ±0.5 s (15 frames at 30 Hz)
    active[200:210] = True  # 50 frames away: false
    active[280:290] = True  # false
    count, minutes = false_segments(active, truth, 30.0, margin_s=0.5)
    assert count == 2 and minutes == pytest.approx(250 / 30 / 60)
    assert false_segments(active, truth, 30.0, margin_s=2.0)[0] == 1


def test_row_scores_add_boundaries_and_agreeing_frames() -> None:
    ts = np.arange(10) / 10.0
    truth = [
        LabelInterval(start_s=0.0, end_s=0.5, label="approach", target="cup"),
        LabelInterval(start_s=0.5, end_s=1.0, label="grasp", target="cup"),
    ]
    rows = [RawRow(0.0, 0.3, "approach"), RawRow(0.3, 1.0, "grasp")]
    one = row_score(rows, truth, ts, margin_s=0.1)
    assert one == RowScore(boundaries=BoundaryScore(0.1, 0, 1, 1), agree_frames=8, frames=10)
    two = one + one
    assert (two.agree_frames, two.frames, two.accuracy) == (16, 20, 0.8)
    wider = row_score(rows, truth, ts, margin_s=0.2)
    assert wider.boundaries.matched == 1
    with pytest.raises(ValueError, match="margins"):
        one + wider


def test_suite_scores_reject_bad_settings() -> None:
    with pytest.raises(ConfigError, match="margins_s"):
        SuiteConfig(margins_s=())
    with pytest.raises(ConfigError, match="row_margin_s"):
        SuiteConfig(row_margin_s=-1.0)
    with pytest.raises(ValueError, match="unmerged rows"):
        score_labels([], aggregations={RAW: AggregateConfig()})
    assert score_labels([]).totals == {}
