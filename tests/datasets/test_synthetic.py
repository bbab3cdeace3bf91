from __future__ import annotations

import math
from functools import cache
from itertools import pairwise

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from phaselabel.datasets.synthetic import (
    ARM_LABELS,
    DEX3_LEFT_HAND,
    DEX3_RIGHT_HAND,
    DEX10_HAND,
    EVENT_ROLES,
    HANDS,
    INSPIRE_HAND,
    NAV_DIRECTIONS,
    POSSESSION_SCENARIOS,
    SCENARIOS,
    Finger,
    GroundTruth,
    HandModel,
    SyntheticEpisode,
    benchmark_suite,
    generate,
    minimum_jerk,
    minimum_jerk_rate,
    smoothstep,
)
from phaselabel.episode import ARMS
from phaselabel.errors import ConfigError

REQUIRED = (
    "pick_place",
    "handover",
    "bimanual_lift",
    "navigate_then_pick",
    "torso_raise",
    "async_bimanual",
    "mobile_manipulation",
    "long_hold",
    "hesitation",
    "tremor_still",
    "kitchen",
)
ARRAY_FIELDS = (
    "timestamps",
    "left_ee",
    "right_ee",
    "left_arm_q",
    "right_arm_q",
    "left_gripper",
    "right_gripper",
    "left_gripper_state",
    "right_gripper_state",
    "base_velocity",
    "base_pose",
    "torso",
)


@cache
def _gen(
    scenario: str, seed: int = 0, fps: float = 15.0, tremor_m: float | None = None, noise_m: float = 0.0005
) -> SyntheticEpisode:
    return generate(scenario, seed=seed, fps=fps, tremor_m=tremor_m, noise_m=noise_m)


def _a(value: np.ndarray | None) -> np.ndarray:
    assert value is not None
    return value


def _mask(ts: np.ndarray, intervals: tuple[tuple[float, float], ...]) -> np.ndarray:
    m = np.zeros(ts.shape, dtype=bool)
    for a, b in intervals:
        m |= (ts >= a) & (ts < b)
    return m


def _check_truth(sample: SyntheticEpisode) -> None:
    """Every ground-truth invariant the module promises."""
    ep, gt = sample.episode, sample.truth
    duration = ep.n_frames / ep.fps
    assert set(gt.activity) == {"left", "right", "base", "torso"}
    for intervals in gt.activity.values():
        flat = [x for iv in intervals for x in iv]
        assert all(a < b for a, b in intervals)
        assert flat == sorted(flat) and len(set(flat)) == len(flat)  # sorted and disjoint
        assert all(0.0 < x < duration for x in flat)
    assert set(gt.labels) == {"left", "right", "base"}
    for stream, rows in gt.labels.items():
        assert rows[0].start_s == 0.0 and rows[-1].end_s == pytest.approx(duration, abs=1e-12)
        assert all(a.end_s == b.start_s for a, b in pairwise(rows))
        assert all(r.start_s < r.end_s for r in rows)
        assert all((a.label, a.target) != (b.label, b.target) for a, b in pairwise(rows))
        for r in rows:
            if stream == "base":
                assert r.target in NAV_DIRECTIONS if r.label == "NAV" else (r.label, r.target) == ("idle", None)
            else:
                assert r.label in ARM_LABELS
                assert (r.target is None) == (r.label == "idle")
                assert r.target is None or r.target in ep.objects
    frames = [(e.frame, e.arm) for e in gt.events]
    assert frames == sorted(frames)
    for e in gt.events:
        g = _a(ep.gripper(e.arm))
        assert e.t_s == e.frame / ep.fps
        assert g[e.frame] != g[e.frame - 1] and g[e.frame - 1] == g[e.frame - 2]  # first frame of the ramp
        after = g[min(e.frame + math.ceil(0.6 * ep.fps), ep.n_frames - 1)]
        change = after - g[e.frame - 1]
        assert abs(change) >= 0.2 and (change < 0) == (e.kind == "close")
        assert abs(g[e.frame] - g[e.frame - 1]) > 1e-3  # visible through a 1e-3 dead band
        row = next(r for r in gt.labels[e.arm] if r.start_s <= e.t_s < r.end_s)
        assert row.label == ("grasp" if e.kind == "close" else "release")
    for arm in ARMS:
        kinds = [e.kind for e in gt.events if e.arm == arm]
        assert kinds == ["close", "open"] * (len(kinds) // 2)  # alternate, every grasp released


# ------------------------------------------------------------------ profiles
def test_profiles_exact_values() -> None:
    assert minimum_jerk(0.5) == 0.5 and smoothstep(0.5) == 0.5
    np.testing.assert_array_equal(minimum_jerk([-1.0, 0.0, 1.0, 2.0]), [0.0, 0.0, 1.0, 1.0])
    np.testing.assert_array_equal(smoothstep([-1.0, 0.0, 1.0, 2.0]), [0.0, 0.0, 1.0, 1.0])
    assert minimum_jerk(0.25) == pytest.approx(10 / 64 - 15 / 256 + 6 / 1024)
    assert minimum_jerk_rate(0.5) == 1.875 and minimum_jerk_rate(0.0) == 0.0 and minimum_jerk_rate(1.5) == 0.0
    u = np.linspace(0.01, 0.99, 50)
    h = 1e-6
    np.testing.assert_allclose((minimum_jerk(u + h) - minimum_jerk(u - h)) / (2 * h), minimum_jerk_rate(u), atol=1e-6)


# ------------------------------------------------------------------ API
def test_scenarios_and_suite() -> None:
    assert set(REQUIRED) <= set(SCENARIOS) and len(set(SCENARIOS)) == len(SCENARIOS)
    suite = benchmark_suite()
    assert len(suite) == len(SCENARIOS) * 3 * 2 == len(set(suite))
    assert suite[0] == (SCENARIOS[0], 0, 15.0)
    assert benchmark_suite(seeds=[5], fps_values=[30]) == [(s, 5, 30.0) for s in SCENARIOS]


def test_unknown_scenario_lists_valid_names() -> None:
    with pytest.raises(ConfigError, match="valid scenarios") as info:
        generate("juggling")
    assert all(name in str(info.value) for name in SCENARIOS)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"fps": 0.0}, "fps"),
        ({"fps": 2.0}, "fps"),
        ({"seed": -1}, "seed"),
        ({"tremor_m": -0.1}, "tremor_m"),
        ({"noise_m": float("nan")}, "noise_m"),
    ],
)
def test_bad_arguments(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        generate("pick_place", **kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize("fps", [15.0, 30.0])
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_scenario_builds(scenario: str, fps: float) -> None:
    sample = _gen(scenario, 0, fps)
    ep, gt = sample.episode, sample.truth
    t = ep.n_frames
    assert ep.episode_id == f"synthetic:{scenario}:0@{fps:g}Hz" and ep.fps == fps
    assert (gt.scenario, gt.seed, gt.fps) == (scenario, 0, fps)
    np.testing.assert_array_equal(ep.timestamps, np.arange(t) / fps)
    for name in ("left_ee", "right_ee", "base_velocity", "base_pose"):
        assert getattr(ep, name).shape == (t, 3)
    for name, width in (("left_arm_q", 6), ("right_arm_q", 6), ("torso", 4)):
        assert getattr(ep, name).shape == (t, width)
    for arm in ARMS:
        g, state = _a(ep.gripper(arm)), getattr(ep, f"{arm}_gripper_state")
        assert g.shape == state.shape == (t,) and 0.0 <= g.min() and g.max() == 1.0 and g[0] == 1.0
        assert 0.0 <= state.min() and state.max() < 102.0
    assert ep.base_measured == "velocity" and ep.repairs == ()
    assert ep.task and ep.objects and {"idle"} <= {r.label for r in gt.labels["left"]}
    assert all(r.level in ("left", "right", "base") for r in ep.reference)
    long_ok = 90.0 <= ep.duration_s <= 120.0 if scenario == "kitchen" else 15.0 <= ep.duration_s <= 70.0
    assert long_ok, ep.duration_s
    _check_truth(sample)


@settings(max_examples=15, deadline=None)
@given(scenario=st.sampled_from(SCENARIOS), seed=st.integers(0, 2**31), fps=st.sampled_from([10.0, 15.0, 20.0, 30.0]))
def test_invariants_hold_for_any_seed(scenario: str, seed: int, fps: float) -> None:
    _check_truth(generate(scenario, seed=seed, fps=fps))


# ------------------------------------------------------------------ determinism and rate independence
def test_same_seed_identical_different_seed_differs() -> None:
    a, b = _gen("kitchen", 4, 15.0), generate("kitchen", seed=4, fps=15.0)
    for name in ARRAY_FIELDS:
        np.testing.assert_array_equal(getattr(a.episode, name), getattr(b.episode, name))
    assert a.truth == b.truth and a.episode.objects == b.episode.objects
    c = generate("kitchen", seed=5, fps=15.0)
    assert c.truth.activity != a.truth.activity
    n = min(a.episode.n_frames, c.episode.n_frames)
    assert not np.allclose(_a(a.episode.left_ee)[:n], _a(c.episode.left_ee)[:n])


@pytest.mark.parametrize("scenario", ["hesitation", "kitchen", "mobile_manipulation"])
def test_15_and_30_hz_describe_the_same_motion(scenario: str) -> None:
    lo, hi = _gen(scenario, 2, 15.0, None, 0.0), _gen(scenario, 2, 30.0, None, 0.0)
    assert lo.truth.activity == hi.truth.activity and lo.truth.labels == hi.truth.labels
    assert hi.episode.n_frames == 2 * lo.episode.n_frames
    assert lo.truth.labels["base"][-1].end_s == hi.truth.labels["base"][-1].end_s
    # noise-free end effectors (tremor included) agree exactly on the shared frame times
    for arm in ARMS:
        np.testing.assert_allclose(_a(hi.episode.ee(arm))[::2], _a(lo.episode.ee(arm)), atol=1e-12)
        np.testing.assert_array_equal(_a(hi.episode.gripper(arm))[::2], _a(lo.episode.gripper(arm)))
    for arm in ARMS:  # the same events, the 30 Hz one at most one 15 Hz frame earlier
        ev15, ev30 = ([e for e in x.truth.events if e.arm == arm] for x in (lo, hi))
        assert [e.kind for e in ev15] == [e.kind for e in ev30]
        for e15, e30 in zip(ev15, ev30, strict=True):
            assert 0.0 <= e15.t_s - e30.t_s < 1 / 15 + 1e-9


# ------------------------------------------------------------------ activity is exactly the scripted self-motion
@pytest.mark.parametrize("scenario", ["pick_place", "hesitation", "async_bimanual", "torso_raise", "kitchen"])
def test_arm_joints_move_only_inside_arm_activity(scenario: str) -> None:
    sample = _gen(scenario, 1, 30.0, 0.0)  # no tremor: outside activity only noise remains
    ep, gt = sample.episode, sample.truth
    ts = ep.timestamps
    for arm in ARMS:
        q = _a(ep.arm_q(arm))
        speed = np.linalg.norm(np.gradient(q, ts, axis=0), axis=1)
        active = gt.activity_mask(arm, ts)
        assert np.array_equal(active, _mask(ts, gt.activity[arm]))
        assert speed[~active].max() < 0.02  # joint noise of 1e-4 rad only
        for a, b in gt.activity[arm]:
            inside = (ts >= a) & (ts < b)
            assert speed[inside].max() > 0.3  # rad/s: clearly moving by itself
            gap = ~active & (ts < a) & (ts > a - 0.5)
            if gap.any():  # still up to the scripted onset
                assert np.abs(q[gap] - q[np.flatnonzero(inside)[0]]).max() < 1e-3


@pytest.mark.parametrize("scenario", ["navigate_then_pick", "mobile_manipulation", "kitchen"])
def test_base_velocity_is_zero_outside_base_activity(scenario: str) -> None:
    sample = _gen(scenario, 3, 15.0)
    ep, gt = sample.episode, sample.truth
    active = gt.activity_mask("base", ep.timestamps)
    v = _a(ep.base_velocity)
    assert np.all(np.abs(v[~active]) < np.array([0.005, 0.005, 0.01]) * 5.5)
    assert gt.activity["base"]
    for a, b in gt.activity["base"]:
        inside = (ep.timestamps >= a) & (ep.timestamps < b)
        assert (np.abs(v[inside]) / np.array([0.05, 0.05, 0.10])).max() > 3.0  # peaks well above thresholds
    nav = [r for r in gt.labels["base"] if r.label == "NAV"]
    assert [(r.start_s, r.end_s) for r in nav] == list(gt.activity["base"])
    assert all(r.target in NAV_DIRECTIONS for r in nav)


def test_torso_carries_the_hands_while_the_arm_joints_stay_fixed() -> None:
    sample = _gen("torso_raise", 0, 15.0)
    ep, gt = sample.episode, sample.truth
    assert len(gt.activity["torso"]) == 2  # raise, then lower
    z_change = []
    for a, b in gt.activity["torso"]:
        inside = (ep.timestamps >= a) & (ep.timestamps < b)
        for arm in ARMS:
            assert not (gt.activity_mask(arm, ep.timestamps) & inside).any()  # arms still themselves
            assert np.ptp(_a(ep.arm_q(arm))[inside], axis=0).max() < 1e-3
            z_change.append(_a(ep.ee(arm))[inside][-1, 2] - _a(ep.ee(arm))[inside][0, 2])
        assert np.ptp(_a(ep.torso)[inside], axis=0).max() > 0.2
        torso_speed = np.linalg.norm(np.gradient(_a(ep.torso)[inside], ep.timestamps[inside], axis=0), axis=1)
        assert torso_speed.max() > 0.2
    assert min(z_change[:2]) > 0.08 and max(z_change[2:]) < -0.08  # up, then down
    outside = ~gt.activity_mask("torso", ep.timestamps)
    assert np.ptp(_a(ep.torso)[outside & (ep.timestamps < gt.activity["torso"][0][0])], axis=0).max() < 1e-3


def test_hesitation_pause_lies_inside_one_activity_interval() -> None:
    sample = _gen("hesitation", 0, 30.0, 0.0, 0.0)
    ep, gt = sample.episode, sample.truth
    ts = ep.timestamps
    found = 0
    for arm in ARMS:
        p = _a(ep.ee(arm))
        still = np.r_[True, np.linalg.norm(np.diff(p, axis=0), axis=1) < 1e-9]
        for a, b in gt.activity[arm]:
            idx = np.flatnonzero((ts >= a) & (ts < b))
            s = still[idx]
            # interior still runs (not the first/last frames of the interval)
            d = np.diff(np.r_[0, s[1:-1].astype(int), 0])
            for r0, r1 in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True):
                dur = (r1 - r0 + 1) / ep.fps
                assert 0.1 <= dur <= 0.35
                k0, k1 = idx[1 + r0], idx[1 + r1]
                before, after = p[k0] - p[idx[0]], p[min(k1 + 3, idx[-1])] - p[k0]
                assert before @ after > 0  # the reach continues in the same direction
                found += 1
    assert found >= 2


def test_handover_receiver_closes_before_giver_opens() -> None:
    for seed in range(4):
        gt = _gen("handover", seed, 15.0).truth
        closed: set[str] = set()
        handovers = 0
        for e in gt.events:
            if e.kind == "close":
                closed.add(e.arm)
            else:
                other = "left" if e.arm == "right" else "right"
                handovers += other in closed
                closed.discard(e.arm)
        assert handovers >= 1
        assert gt.events[0].kind == "close" and gt.events[1].kind == "close" and gt.events[1].arm != gt.events[0].arm


def test_overlaps_in_async_mobile_and_bimanual_scenarios() -> None:
    def overlaps(x: GroundTruth, s1: str, s2: str) -> list[tuple[float, float, float, float]]:
        return [(a, b, c, d) for a, b in x.activity[s1] for c, d in x.activity[s2] if c < b and d > a]

    asy = _gen("async_bimanual", 0, 15.0).truth
    assert overlaps(asy, "left", "right") and abs(asy.activity["left"][0][0] - asy.activity["right"][0][0]) >= 0.5
    mob = _gen("mobile_manipulation", 0, 15.0).truth
    assert overlaps(mob, "base", "left") or overlaps(mob, "base", "right")
    bim = _gen("bimanual_lift", 0, 15.0).truth
    assert set(bim.activity["left"]) & set(bim.activity["right"])  # lifted and lowered together
    hold = [
        r
        for r in _gen("long_hold", 0, 15.0).truth.labels["left"] + _gen("long_hold", 0, 15.0).truth.labels["right"]
        if r.label == "hold"
    ]
    assert max(r.end_s - r.start_s for r in hold) >= 10.0


def test_gripper_state_lags_and_stops_at_the_object() -> None:
    sample = _gen("pick_place", 0, 30.0)
    ep, gt = sample.episode, sample.truth
    for arm in ARMS:
        ev = [e for e in gt.events if e.arm == arm]
        state, cmd = _a(getattr(ep, f"{arm}_gripper_state")), _a(ep.gripper(arm))
        for close, opening in zip(ev[::2], ev[1::2], strict=True):
            assert state[close.frame] > 95.0  # not yet moved: delayed
            held = slice(close.frame + 30, opening.frame)
            assert cmd[held].max() <= 0.3 and 15.0 < state[held].min() and state[held].max() < 90.0
            assert state[opening.frame + 30] > 95.0


def test_tremor_is_band_limited_with_the_requested_rms() -> None:
    sample = _gen("tremor_still", 0, 30.0, 0.003, 0.0)
    ep, gt = sample.episode, sample.truth
    still_arm = next(arm for arm in ARMS if not gt.activity[arm])
    x = _a(ep.ee(still_arm)) - _a(ep.ee(still_arm)).mean(axis=0)
    np.testing.assert_allclose(np.sqrt((x**2).mean(axis=0)), 0.003, rtol=0.35)
    spec = np.abs(np.fft.rfft(x, axis=0)) ** 2
    f = np.fft.rfftfreq(x.shape[0], 1 / ep.fps)
    band = (f >= 2.9) & (f <= 8.1)
    assert spec[band].sum() / spec.sum() > 0.95
    quiet = _a(_gen("tremor_still", 0, 30.0, 0.0, 0.0).episode.ee(still_arm))
    assert np.ptp(quiet, axis=0).max() < 1e-12  # without tremor and noise the hand is exactly still
    default = _a(_gen("tremor_still", 0, 30.0, None, 0.0).episode.ee(still_arm))
    assert 0.0015 < float(np.sqrt(((default - default.mean(axis=0)) ** 2).mean())) < 0.006
    assert _gen("pick_place", 0, 30.0, None, 0.0).episode.source.count("tremor_m=0 ") == 1


# ------------------------------------------------------------------ dexterous hands, event roles, possession
HANDS_BY_NAME = {
    "gripper": None,
    "inspire": INSPIRE_HAND,
    "dex10": DEX10_HAND,
    "dex3": {"left": DEX3_LEFT_HAND, "right": DEX3_RIGHT_HAND},
}
STILL_STREAMS = ("left_ee", "right_ee", "left_arm_q", "right_arm_q", "base_velocity", "base_pose", "torso")


@cache
def _hand(
    scenario: str, seed: int = 0, fps: float = 30.0, hand: str = "inspire", noise_m: float = 0.0005
) -> SyntheticEpisode:
    return generate(scenario, seed=seed, fps=fps, hand=HANDS_BY_NAME[hand], noise_m=noise_m)  # type: ignore[arg-type]


def _state(sample: SyntheticEpisode, arm: str) -> np.ndarray:
    """Measured closure normalised like the command: hands' mean openness, grippers' mm / 100."""
    ep = sample.episode
    raw = _a(ep.left_gripper_state if arm == "left" else ep.right_gripper_state)
    return raw if arm in sample.truth.hands else raw / 100.0


def _check_roles_and_possession(sample: SyntheticEpisode) -> None:
    """Every event's role agrees with what is held; possession runs from each grasp to its release."""
    ep, gt = sample.episode, sample.truth
    n = ep.n_frames
    last_activity = max(b for intervals in gt.activity.values() for _, b in intervals)
    assert set(gt.possession) == set(ARMS)
    for e in gt.events:  # first frame of a ramp, visible through a 1e-3 dead band, a change >= 0.2
        g = _a(ep.gripper(e.arm))
        assert g[e.frame] != g[e.frame - 1] and g[e.frame - 1] == g[e.frame - 2]
        assert abs(g[e.frame] - g[e.frame - 1]) > 1e-3
        change = g[min(e.frame + math.ceil(0.6 * ep.fps), n - 1)] - g[e.frame - 1]
        assert abs(change) >= 0.2 and (change < 0) == (e.kind == "close")
        assert e.role in EVENT_ROLES
    for arm in ARMS:
        held: str | None = None
        intervals = []
        start = 0
        for e in (e for e in gt.events if e.arm == arm):
            row = next(r for r in gt.labels[arm] if r.start_s <= e.t_s < r.end_s)
            kind_of = {"grasp": "close", "release": "open", "pre_grasp": "open", "missed_grasp": "close"}
            if e.role in kind_of:
                assert e.kind == kind_of[e.role]
            if e.role == "grasp":
                assert held is None and row.label == "grasp"
                held, start = row.target, e.frame
            elif e.role == "release":
                assert held is not None and row.label == "release"
                intervals.append((held, start, e.frame))
                held = None
            elif e.role == "regrasp":
                assert held is not None and row.label == "hold"
            elif e.role == "pre_grasp":
                assert held is None and row.label == "approach"
            elif e.role == "missed_grasp":
                assert held is None and row.label == "grasp"
            else:  # relax: a hand, after everything, on nothing
                assert e.kind == "close" and held is None and arm in gt.hands and e.t_s > last_activity
        assert held is None  # every grasp is released
        truth = [(p.target, p.start_frame, p.end_frame) for p in gt.possession[arm]]
        assert truth == intervals
        for p in gt.possession[arm]:
            assert p.arm == arm and p.start_s == p.start_frame / ep.fps and p.end_s == p.end_frame / ep.fps
            assert p.target in ep.objects
        flat = [x for p in gt.possession[arm] for x in (p.start_frame, p.end_frame)]
        assert flat == sorted(flat) and all(0 < x <= n for x in flat)  # disjoint, inside the episode


@settings(max_examples=25, deadline=None)
@given(
    scenario=st.sampled_from(SCENARIOS + POSSESSION_SCENARIOS),
    seed=st.integers(0, 2**31),
    fps=st.sampled_from([10.0, 15.0, 20.0, 30.0]),
    hand=st.sampled_from(sorted(HANDS_BY_NAME)),
)
def test_roles_and_possession_hold_for_any_seed(scenario: str, seed: int, fps: float, hand: str) -> None:
    _check_roles_and_possession(generate(scenario, seed=seed, fps=fps, hand=HANDS_BY_NAME[hand]))  # type: ignore[arg-type]


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_suite_grippers_grasp_and_release_only(scenario: str) -> None:
    sample = _gen(scenario, 0, 15.0)
    assert {e.role for e in sample.truth.events} <= {"grasp", "release"}
    assert all(e.role == ("grasp" if e.kind == "close" else "release") for e in sample.truth.events)
    assert sample.truth.hands == {} and sample.episode.left_effector == sample.episode.right_effector == "gripper"
    _check_roles_and_possession(sample)


@pytest.mark.parametrize("scenario", [*SCENARIOS, *POSSESSION_SCENARIOS])
def test_hands_play_the_same_script(scenario: str) -> None:
    """With hands the arms, base and torso move exactly as with grippers; labels and holds are the same."""
    grip, hand = generate(scenario, seed=1, fps=15.0), _hand(scenario, 1, 15.0, "inspire")
    for name in STILL_STREAMS:
        np.testing.assert_array_equal(getattr(grip.episode, name), getattr(hand.episode, name))
    assert (grip.truth.labels, grip.truth.activity) == (hand.truth.labels, hand.truth.activity)
    assert grip.truth.possession == hand.truth.possession
    assert hand.episode.left_effector == hand.episode.right_effector == "hand"
    assert hand.truth.hands == {"left": INSPIRE_HAND, "right": INSPIRE_HAND}
    assert "left_hand=inspire right_hand=inspire" in hand.episode.source
    grasps = [(e.arm, e.frame) for e in grip.truth.events if e.role == "grasp"]
    assert grasps == [(e.arm, e.frame) for e in hand.truth.events if e.role == "grasp"]


def test_possession_scenarios_are_outside_the_suite() -> None:
    assert POSSESSION_SCENARIOS == ("missed_grasp", "regrasp")
    assert not set(POSSESSION_SCENARIOS) & {sc for sc, _, _ in benchmark_suite()}
    with pytest.raises(ConfigError, match="missed_grasp, regrasp"):
        generate("juggling")


def test_hand_pre_shapes_stops_short_releases_partly_and_relaxes() -> None:
    """pick_place seed 0, Inspire hands at 30 Hz, read from the episode and the per-joint signals."""
    sample = _hand("pick_place", 0, 30.0, "inspire")
    ep, gt = sample.episode, sample.truth
    assert [(e.arm, e.role) for e in gt.events] == [
        ("right", "pre_grasp"),
        ("right", "grasp"),
        ("right", "release"),
        ("left", "pre_grasp"),
        ("left", "grasp"),
        ("left", "release"),
        ("right", "pre_grasp"),
        ("right", "grasp"),
        ("right", "release"),
        ("left", "relax"),
        ("right", "relax"),
    ]
    for arm in ARMS:
        cmd, state = _a(ep.gripper(arm)), _state(sample, arm)
        fingers = sample.fingers[arm]
        assert fingers.command.shape == fingers.measured.shape == (ep.n_frames, 6)
        flex = list(INSPIRE_HAND.flex_indices)
        assert flex == [0, 1, 2, 3, 4]
        np.testing.assert_array_equal(fingers.command[:, flex], np.repeat(cmd[:, None], 5, axis=1))
        np.testing.assert_allclose(fingers.measured[:, flex].mean(axis=1), state, atol=1e-12)
        rest = cmd[0]
        assert 0.60 <= rest <= 0.72
        events = [e for e in gt.events if e.arm == arm]
        for pre, grasp, release in zip(events[0::3], events[1::3], events[2::3], strict=False):
            if grasp.role != "grasp":
                break
            assert pre.role == "pre_grasp" and release.role == "release"
            assert cmd[grasp.frame - 1] >= 0.97 > rest + 0.25  # wider than at rest
            assert cmd[grasp.frame + 20] <= 0.15  # the grasp command
            hold = slice(grasp.frame + 25, release.frame)
            assert (state[hold] - cmd[hold]).min() > 0.1  # stopped short by the object
            assert (fingers.measured[hold][:, flex] - fingers.command[hold][:, flex]).min() > 0.05  # every finger
            assert 0.62 <= cmd[release.frame + 20] <= 0.72  # a partial opening
        relax = events[-1]
        assert relax.role == "relax" and relax.t_s > max(b for iv in gt.activity.values() for _, b in iv)
        assert cmd[relax.frame - 1] - cmd[-1] >= 0.28
        assert abs(state[-1] - cmd[-1]) < 0.02  # nothing blocks it: the measurement follows
        rotation = fingers.command[:, 5]
        first_pre = events[0].frame
        assert 0.80 <= rotation[0] <= 0.95 and rotation[first_pre + 15] <= 0.35  # turns while the fingers open
        assert rotation[-1] == pytest.approx(rotation[0])  # back at rest after the relax


def test_missed_grasp_closes_on_nothing_then_holds() -> None:
    for hand in ("gripper", "inspire"):
        sample = _hand("missed_grasp", 0, 30.0, hand)
        gt = sample.truth
        arm = gt.events[0].arm
        roles = [e.role for e in gt.events if e.arm == arm]
        first = roles[: roles.index("release") + 1]
        assert first == (["missed_grasp", "pre_grasp", "grasp", "release"] if hand == "gripper" else
                         ["pre_grasp", "missed_grasp", "pre_grasp", "grasp", "release"])  # fmt: skip
        missed = next(e for e in gt.events if e.role == "missed_grasp")
        grasp = next(e for e in gt.events if e.role == "grasp" and e.arm == arm)
        cmd, state = _a(sample.episode.gripper(arm)), _state(sample, arm)
        k = missed.frame + 35
        assert abs(state[k] - cmd[k]) < 0.05  # closed on nothing: the measurement reaches the command
        assert state[grasp.frame + 30] - cmd[grasp.frame + 30] > 0.1  # the second close is stopped
        assert [r.label for r in gt.labels[arm][:6]] == ["idle", "approach", "grasp", "approach", "grasp", "hold"]


def test_regrasp_loosens_and_closes_while_holding() -> None:
    for hand in ("gripper", "inspire"):
        sample = _hand("regrasp", 0, 30.0, hand)
        gt = sample.truth
        regrasps = [e for e in gt.events if e.role == "regrasp"]
        assert len(regrasps) == 4  # seed 0: on the table, then lifted
        opening, closing = regrasps[:2]
        assert [e.kind for e in regrasps] == ["open", "close"] * 2 and {e.arm for e in regrasps} == {opening.arm}
        (held, *_) = gt.possession[opening.arm]
        assert held.start_frame < opening.frame < closing.frame < held.end_frame and held.target == "bottle"
        cmd, state = _a(sample.episode.gripper(opening.arm)), _state(sample, opening.arm)
        assert cmd[opening.frame - 1] == cmd[closing.frame + 15]  # back to the same grasp command
        assert state[closing.frame - 1] > state[opening.frame - 1] + 0.04  # the fingers left the object


def test_device_units_and_directions() -> None:
    sample = _hand("handover", 1, 30.0, "dex10")
    fingers = sample.fingers["left"]
    rest = sample.episode.left_gripper[0]  # type: ignore[index]
    assert sample.truth.hands["left"] is DEX10_HAND and fingers.command.shape[1] == 10
    assert fingers.command[0, 1] == pytest.approx(250.0 * (1.0 - rest))  # joint_2: 0 open ... 250 closed
    assert fingers.command[0, 2] == pytest.approx(250.0 * rest)  # joint_3 inverted: 250 open
    assert fingers.command[0, 8] == pytest.approx(250.0 * rest)  # joint_9 inverted
    assert 0.0 <= fingers.measured.min() and fingers.measured.max() <= 250.0
    for f in DEX10_HAND.fingers:
        np.testing.assert_allclose(f.openness(f.to_device([0.0, 0.3, 1.0])), [0.0, 0.3, 1.0])
    dex3 = _hand("pick_place", 0, 30.0, "dex3")
    assert dex3.truth.hands == {"left": DEX3_LEFT_HAND, "right": DEX3_RIGHT_HAND}
    left, right = dex3.fingers["left"].command, dex3.fingers["right"].command
    assert (
        left[:, 3].min() < -1.0 < 1.0 < right[:, 5].max()
    )  # the left middle finger closes negative, the right positive


def test_one_hand_and_one_gripper() -> None:
    sample = generate("handover", seed=1, fps=30.0, hand={"right": INSPIRE_HAND})
    ep = sample.episode
    assert (ep.left_effector, ep.right_effector) == ("gripper", "hand") and set(sample.fingers) == {"right"}
    assert _a(ep.left_gripper_state).max() > 90.0  # still mm
    assert {e.role for e in sample.truth.events if e.arm == "left"} == {"grasp", "release"}
    assert "relax" in {e.role for e in sample.truth.events if e.arm == "right"}


def test_hand_arguments_are_checked() -> None:
    with pytest.raises(ConfigError, match="synthetic hand must be a HandModel"):
        generate("pick_place", hand="inspire")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="needs at least one 'flex' joint"):
        HandModel(name="thumb", fingers=(Finger(name="r", role="rotation", open_value=0.0, closed_value=1.0),))
    with pytest.raises(ConfigError, match="joint 'x': open_value and closed_value must be finite and differ"):
        HandModel(name="bad", fingers=(Finger(name="x", open_value=1.0, closed_value=1.0),))
    assert HANDS["inspire"] is INSPIRE_HAND and INSPIRE_HAND.n_joints == 6


def test_ee_in_shoulder_is_what_the_joints_follow() -> None:
    sample = _gen("pick_place", 0, 15.0, 0.0, 0.0)
    for arm in ARMS:
        p = sample.ee_in_shoulder_m[arm]
        assert p.shape == (sample.episode.n_frames, 3)
        active = sample.truth.activity_mask(arm, sample.episode.timestamps)
        edges = np.flatnonzero(np.diff(active.astype(int))) + 1
        for run in np.split(np.arange(active.size), edges):
            if not active[run[0]]:  # exactly still between activities (no tremor, no noise)
                assert np.ptp(p[run], axis=0).max() < 1e-12
            else:
                assert np.ptp(p[run], axis=0).max() > 0.08
