"""Splitting continuous motion (design §2.7): valleys and turns on hand-built profiles, shaping, a scenario."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from phaselabel.config import SegmentConfig
from phaselabel.datasets.synthetic import CONTINUOUS_SCENARIOS, SyntheticEpisode, continuous_suite, generate
from phaselabel.errors import ConfigError
from phaselabel.evaluate.boundaries import boundary_score, phase_boundaries
from phaselabel.evaluate.suite import continuous_episodes, score_segmentation
from phaselabel.evaluate.truth import truth_boundaries_s
from phaselabel.segment import segment_episode
from phaselabel.segment.combine import RawPhase
from phaselabel.segment.gripper import GripperEvent
from phaselabel.segment.shape import shape_phases, split_at
from phaselabel.segment.valleys import Valley, find_turns, find_valleys, motion_regions, split_frames, split_motion

X, Z = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
#: find_valleys settings of these tests (the defaults' ratios; hold run in frames)
KW = {"depth_ratio": 0.5, "hold_ratio": 0.5, "peak_min": 2.0, "min_turn_deg": 20.0}


def _profile(knots: list[tuple[int, float]]) -> np.ndarray:
    """Piecewise-linear speed through ``(frame, value)`` knots, one value per frame."""
    f, v = zip(*knots, strict=True)
    return np.asarray(np.interp(np.arange(f[-1] + 1), f, v), dtype=np.float64)


def _velocity(speed: np.ndarray, turn_at: int | None, before: np.ndarray = X, after: np.ndarray = Z) -> np.ndarray:
    """(T, 3) velocity of that speed: along ``before`` up to ``turn_at``, along ``after`` from there."""
    direction = np.tile(before, (speed.shape[0], 1))
    if turn_at is not None:
        direction[turn_at:] = after
    return np.asarray(speed[:, None] * direction, dtype=np.float64)


# two peaks of 5 (threshold units) at frames 10 and 30, a V-shaped valley down to 1 at frame 20
REACH_LIFT = _profile([(0, 0.0), (10, 5.0), (20, 1.0), (30, 5.0), (40, 0.0)])


def _valleys(speed: np.ndarray, velocity: np.ndarray | None, min_hold_frames: int) -> list[Valley]:
    return find_valleys(speed, velocity, 0, speed.shape[0], min_hold_frames=min_hold_frames, **KW)


# ---------------------------------------------------------------------------------------------- valleys
def test_a_real_valley_between_two_peaks_splits_at_its_minimum() -> None:
    (v,) = _valleys(REACH_LIFT, _velocity(REACH_LIFT, 20), 9)
    # hysteresis level halfway from the minimum (1) up to the lower peak (5): 3, passed at 15 and 25
    assert (v.kind, v.frame, v.verdict, v.used) == ("valley", 20, "split", True)
    assert (v.left, v.right, v.hold_start, v.hold_end) == (10, 30, 16, 25)
    assert v.depth_ratio == pytest.approx(0.2) and v.turn_deg == pytest.approx(90.0)
    assert split_frames([v]).tolist() == [20]


def test_a_valley_held_too_briefly_is_refused_as_short() -> None:
    (v,) = _valleys(REACH_LIFT, _velocity(REACH_LIFT, 20), 10)  # 9 frames below the level
    assert (v.frame, v.verdict, v.hold_start, v.hold_end) == (20, "short", 16, 25)
    narrow = _profile([(0, 0.0), (10, 5.0), (12, 1.0), (14, 5.0), (24, 0.0)])
    (w,) = _valleys(narrow, _velocity(narrow, 12), 3)
    assert (w.frame, w.verdict, w.hold_start, w.hold_end) == (12, "short", 12, 13)  # only frame 12 lies below 3
    assert split_frames([v, w]).size == 0


def test_a_shallow_dip_is_refused_and_a_ripple_is_no_candidate() -> None:
    shallow = _profile([(0, 0.0), (10, 5.0), (20, 3.5), (30, 5.0), (40, 0.0)])  # 0.7 of the peaks
    (v,) = _valleys(shallow, _velocity(shallow, 20), 1)
    assert (v.frame, v.verdict) == (20, "shallow") and v.depth_ratio == pytest.approx(0.7)
    ripple = _profile([(0, 0.0), (10, 5.0), (20, 4.5), (30, 5.0), (40, 0.0)])  # 0.9: above (1 + 0.5) / 2
    assert _valleys(ripple, _velocity(ripple, 20), 1) == []


def test_tremor_on_a_still_hand_never_splits() -> None:
    t = np.arange(150) / 15.0
    tremor = np.abs(0.6 * np.sin(2 * np.pi * 5.0 * t) + 0.3 * np.sin(2 * np.pi * 3.3 * t + 1.0))
    found = _valleys(tremor, _velocity(tremor, None), 1)
    assert found and all(v.verdict == "low_peak" for v in found)  # deep dips, but no real peak on either side
    assert split_frames(found).size == 0


def test_a_slowdown_that_goes_on_the_same_way_is_a_hesitation_not_a_split() -> None:
    (v,) = _valleys(REACH_LIFT, _velocity(REACH_LIFT, None), 9)
    assert (v.frame, v.verdict) == (20, "same_direction") and v.turn_deg == pytest.approx(0.0)
    # without the direction test it splits
    (w,) = find_valleys(REACH_LIFT, None, 0, 41, min_hold_frames=9, **{**KW, "min_turn_deg": 0.0})
    assert (w.frame, w.verdict) == (20, "split")


def test_valleys_are_searched_per_motion_region_joined_across_short_pauses() -> None:
    mask = np.zeros(60, bool)
    mask[5:20] = mask[23:40] = mask[50:58] = True  # pauses of 3 and 10 frames
    starts, ends = motion_regions(mask, 4)
    assert starts.tolist() == [5, 50] and ends.tolist() == [40, 58]
    assert [s.tolist() for s in motion_regions(mask, 0)] == [[5, 23, 50], [20, 40, 58]]
    # a hesitation: the speed stops inside the pause, the direction turns across it
    speed = _profile([(0, 0.0), (5, 0.0), (12, 5.0), (21, 0.0), (22, 0.0), (31, 5.0), (40, 0.0), (59, 0.0)])
    velocity = _velocity(speed, 22)
    labels = np.zeros((60, 3), np.int8)
    kw = {"labels": labels, "valleys": True, "turns": False, "min_turn_frames": 5, **KW}
    (v,) = split_motion(velocity, mask=mask, max_pause_frames=4, min_hold_frames=5, **kw)  # type: ignore[arg-type]
    assert (v.frame, v.verdict, v.hold_start, v.hold_end) == (21, "split", 17, 27)
    assert split_motion(velocity, mask=mask, max_pause_frames=3, min_hold_frames=5, **kw) == ()  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------- turns
def _labels(*runs: tuple[int, tuple[int, int, int]]) -> np.ndarray:
    return np.concatenate([np.tile(np.array(sig, np.int8), (n, 1)) for n, sig in runs])


def test_a_signature_turn_that_holds_splits_at_its_start() -> None:
    labels = _labels((3, (0, 0, 0)), (10, (1, 0, 0)), (2, (1, 0, 1)), (10, (0, 0, 1)), (3, (0, 0, 0)))
    (v,) = find_turns(labels, 0, labels.shape[0], min_turn_frames=6)
    # x+ held 10 frames, z+ held 10: the turn starts where x+ stops holding (the x+z+ run is a blend)
    assert (v.kind, v.frame, v.verdict, v.left, v.right, v.hold_start, v.hold_end) == (
        "turn",
        13,
        "split",
        3,
        25,
        13,
        15,
    )
    # a held signature that is compatible with the one before is no turn
    same = _labels((10, (1, 0, 0)), (10, (1, 0, 1)))
    assert find_turns(same, 0, 20, min_turn_frames=6) == []


def test_a_signature_that_flickers_does_not_split() -> None:
    labels = _labels((10, (1, 0, 0)), (2, (0, 0, 1)), (10, (1, 0, 0)))
    (v,) = find_turns(labels, 0, 22, min_turn_frames=6)
    assert (v.frame, v.verdict, v.hold_start, v.hold_end) == (10, "flicker", 10, 12)
    assert split_frames([v]).size == 0
    assert find_turns(labels, 0, 22, min_turn_frames=2)[0].verdict == "split"  # held long enough at 2 frames


# ---------------------------------------------------------------------------------------------- shaping
def _p(s: int, e: int, label: str, events: tuple[GripperEvent, ...] = ()) -> RawPhase:
    return RawPhase(s, e, label, frozenset(), events)  # type: ignore[arg-type]


def test_a_split_starts_a_phase_that_shaping_keeps() -> None:
    ev = GripperEvent(arm="left", kind="close", frame=40, t_s=40 / 15)
    phases = [_p(0, 10, "STABLE"), _p(10, 80, "LEFT", (ev,)), _p(80, 100, "STABLE")]
    assert [(p.start, p.end, len(p.events)) for p in split_at(phases, [35, 80])] == [
        (0, 10, 0),
        (10, 35, 0),
        (35, 80, 1),
        (80, 100, 0),
    ]
    shaped = shape_phases(phases, 15, [35])
    assert [(p.start, p.end, p.label, len(p.events)) for p in shaped] == [
        (0, 35, "LEFT", 0),
        (35, 80, "LEFT", 1),
        (80, 100, "STABLE", 0),
    ]
    assert [(p.start, p.end, p.label) for p in shape_phases(phases, 15)] == [(0, 80, "LEFT"), (80, 100, "STABLE")]


def test_a_short_piece_goes_to_the_neighbour_it_is_not_split_from() -> None:
    # a hesitation: LEFT, a short pause split in its middle, LEFT; the halves join their own side
    phases = [_p(0, 30, "LEFT"), _p(30, 36, "STABLE"), _p(36, 70, "LEFT")]
    shaped = shape_phases(phases, 15, [33])
    assert [(p.start, p.end, p.label) for p in shaped] == [(0, 33, "LEFT"), (33, 70, "LEFT")]


@st.composite
def _phases_events_splits(draw: st.DrawFn) -> tuple[list[RawPhase], list[GripperEvent], list[int], int]:
    labels = ["STABLE", "NAV", "TORSO", "LEFT", "RIGHT", "BOTH"]
    bounds = sorted(set(draw(st.lists(st.integers(1, 199), max_size=12))))
    edges = [0, *bounds, 200]
    phases = [_p(a, b, draw(st.sampled_from(labels))) for a, b in itertools.pairwise(edges)]
    frames_ = sorted(draw(st.lists(st.integers(0, 199), max_size=6, unique=True)))
    events = [GripperEvent(arm="left", kind="close", frame=f, t_s=f / 15.0) for f in frames_]
    starts = np.array([p.start for p in phases])
    owner = np.searchsorted(starts, frames_, side="right") - 1
    phases = [
        p._replace(events=tuple(e for e, k in zip(events, owner, strict=True) if k == i)) for i, p in enumerate(phases)
    ]
    splits = draw(st.lists(st.integers(0, 205), max_size=8))
    return phases, events, splits, draw(st.integers(0, 40))


@settings(max_examples=300, deadline=None)
@given(_phases_events_splits())
def test_shaping_with_splits_still_covers_everything_and_keeps_every_event(
    case: tuple[list[RawPhase], list[GripperEvent], list[int], int],
) -> None:
    phases, events, splits, min_frames = case
    shaped = shape_phases(phases, min_frames, splits)
    assert shaped[0].start == 0 and shaped[-1].end == 200
    assert all(a.end == b.start and a.end > a.start for a, b in itertools.pairwise(shaped))
    assert [e for p in shaped for e in p.events] == events
    assert all(p.start <= e.frame < p.end for p in shaped for e in p.events)
    if len(shaped) > 1:
        assert all(p.n_frames >= min_frames for p in shaped)
    # equal neighbours are separated only by a split
    assert all(a.label != b.label or b.start in splits for a, b in itertools.pairwise(shaped))


# ---------------------------------------------------------------------------------------------- the pipeline
def test_a_continuous_pick_and_place_splits_at_its_sub_steps() -> None:
    item = generate("continuous_pick_place", seed=0, fps=15.0)
    ep, truth = item.episode, item.truth
    assert [len(v) for v in truth.substeps.values()] == [10]  # two pick and places of five sub-step changes
    true_s = truth_boundaries_s(truth, ep)
    seg = segment_episode(ep)
    pred_s = phase_boundaries(p.start_s for p in seg.phases)
    # pinned: one phase per sub-step, each boundary within 0.34 s of the truth (13 of 14 within 0.14 s)
    assert pred_s.shape == true_s.shape == (14,)
    error_s = np.abs(pred_s - true_s)
    assert error_s.max() <= 0.34 and int((error_s <= 0.14).sum()) == 13
    assert boundary_score(pred_s, true_s, 0.5).matched == 14
    used = [v for v in seg.arms["left"].valleys if v.used]
    assert len(used) == 10 and {v.kind for v in used} == {"valley"}
    off = segment_episode(ep, SegmentConfig(split_valleys=False))
    assert len(off.phases) == 5 and all(not s.valleys for s in off.arms.values())  # one phase per pick and place
    assert [p.label for p in off.phases] == ["STABLE", "LEFT", "STABLE", "LEFT", "STABLE"]


def test_hesitations_inside_one_reach_are_refused_and_kept_for_the_figure() -> None:
    seg = segment_episode(generate("hesitation", seed=0, fps=15.0).episode)
    hesitations = {a: [v.frame for v in s.valleys if v.verdict == "same_direction"] for a, s in seg.arms.items()}
    assert hesitations == {"left": [69, 92], "right": [308, 380]}  # slowdowns at 4.6, 6.1, 20.5, 25.3 s
    assert all(s.splits.size == 0 for s in seg.arms.values())
    assert {v.verdict for s in seg.arms.values() for v in s.valleys} == {
        "same_direction",
        "short",
        "shallow",
        "low_peak",
    }


def test_the_continuous_suite_lists_its_scenarios() -> None:
    suite = continuous_suite(seeds=[4], fps_values=[30])
    assert suite == [(s, 4, 30.0) for s in CONTINUOUS_SCENARIOS]


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("split_valleys", 1),
        ("valley_depth_ratio", 0.0),
        ("valley_depth_ratio", 1.5),
        ("valley_hold_ratio", 1.0),
        ("valley_min_s", -0.1),
        ("valley_peak_ratio", 0.5),
        ("valley_min_turn_deg", 200.0),
        ("valley_max_pause_s", float("nan")),
        ("turn_min_s", -1.0),
    ],
)
def test_splitting_settings_are_validated(field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=field):
        SegmentConfig(**{field: value})  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------- floors
@pytest.mark.parametrize("scenario", CONTINUOUS_SCENARIOS)
@pytest.mark.parametrize("seed", [0, 7])
def test_sub_step_changes_lie_inside_the_arm_activity(scenario: str, seed: int) -> None:
    truth = generate(scenario, seed=seed, fps=30.0).truth
    assert sum(len(v) for v in truth.substeps.values()) == 10  # two pick and places, five changes each
    for arm, times in truth.substeps.items():
        assert all(any(a < t < b for a, b in truth.activity[arm]) for t in times)
        assert all(b - a > 0.8 for a, b in itertools.pairwise(times))


def _f1(items: list[SyntheticEpisode], margin_s: float, **kw: object) -> float:
    return score_segmentation(items, SegmentConfig(**kw)).boundaries[margin_s].f1  # type: ignore[arg-type]


def test_continuous_and_hesitation_floors_and_what_splitting_earns() -> None:
    """Floors a little under what seeds 0-2 x 15/30 Hz measured (bench/segmentation.py), each shown to fail off."""
    continuous = continuous_episodes(scenarios=("continuous_pick_place", "continuous_bimanual"))
    hesitation = continuous_episodes(scenarios=("hesitation_substeps",))
    assert _f1(continuous, 0.5) >= 0.93  # measured 0.945
    assert _f1(hesitation, 1.0) >= 0.98  # measured 1.000
    assert _f1(continuous, 0.5, split_valleys=False) < 0.6  # measured 0.512
    assert _f1(hesitation, 1.0, split_valleys=False) < 0.5  # measured 0.444
