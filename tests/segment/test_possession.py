"""Possession tracks (design §2.3): hand-built command/state arrays with exact roles and held intervals.

Every case is run for a parallel gripper and for a dexterous hand, with the measured state and with the
command alone. At 10 Hz a ramp written ``(frame, value, n)`` leaves the previous value at ``frame`` and
reaches ``value`` at ``frame + n``, so its event is at ``frame + 1``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from phaselabel.config import PossessionConfig, SegmentConfig
from phaselabel.episode import Episode
from phaselabel.errors import ConfigError
from phaselabel.export.phases import phases_document
from phaselabel.segment.gripper import GripperEvent, gripper_events
from phaselabel.segment.pipeline import segment_episode
from phaselabel.segment.possession import (
    PossessionTrack,
    comparable_state,
    holds_from_events,
    judge_close,
    possession_track,
    track_from_events,
)

FPS = 10.0
EFFECTORS = ("gripper", "hand")


def _command(n: int, start: float, ramps: Sequence[tuple[int, float, int]]) -> np.ndarray:
    """A command that holds each value until the next ramp ``(frame, value, frames)`` moves it linearly."""
    xs, ys, value = [0.0], [start], start
    for frame, target, length in ramps:
        xs += [frame, frame + length]
        ys += [value, target]
        value = target
    xs.append(n - 1)
    ys.append(value)
    return np.interp(np.arange(n), xs, ys)


def _stopped(command: np.ndarray, spans: Sequence[tuple[int, int, float]]) -> np.ndarray:
    """The measured state: the command, except that an object of closure ``level`` stops it in ``[a, b)``."""
    state = command.copy()
    for a, b, level in spans:
        state[a:b] = np.maximum(state[a:b], level)
    return state


def _moving(n: int, runs: Sequence[tuple[int, int]]) -> np.ndarray:
    mask = np.zeros(n, dtype=bool)
    for a, b in runs:
        mask[a:b] = True
    return mask


def _track(
    command: np.ndarray | None,
    state: np.ndarray | None,
    moving: np.ndarray,
    effector: str,
    config: PossessionConfig | None = None,
) -> PossessionTrack:
    signal = command if command is not None else state
    assert signal is not None
    ts = np.arange(moving.shape[0]) / FPS
    events = gripper_events(signal, ts, arm="left", min_change=0.2, deadband=1e-3, onset_tolerance=0.05)
    return possession_track(
        events,
        ts,
        FPS,
        arm="left",
        moving=moving,
        command=command,
        state=state,
        effector=effector,  # type: ignore[arg-type]
        ramp_tolerance=0.05,
        config=config,
    )


def _roles(track: PossessionTrack) -> list[tuple[str, int, str | None, str | None]]:
    return [(e.kind, e.frame, e.role, e.evidence) for e in track.events]


def _holds(track: PossessionTrack) -> list[tuple[int, int, str]]:
    return [(h.start_frame, h.end_frame, h.evidence) for h in track.holds]


# ------------------------------------------------------------------ pre-grasp opening, grasp, hold, release
def _pick() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rest 0.7 open, open wider at 1.2 s during the reach, close at 3.0 s on an object (it stops at 0.4),
    let go at 6.0 s."""
    n = 100
    cmd = _command(n, 0.7, [(12, 1.0, 3), (30, 0.0, 4), (60, 0.7, 4)])
    return cmd, _stopped(cmd, [(31, 61, 0.4)]), _moving(n, [(5, 35), (65, 80)])


@pytest.mark.parametrize("effector", EFFECTORS)
def test_pre_grasp_opening_then_a_blocked_grasp_held_until_the_release(effector: str) -> None:
    cmd, state, moving = _pick()
    track = _track(cmd, state, moving, effector)
    assert track.sources == "command+state"
    assert _roles(track) == [
        ("open", 13, "pre_grasp", None),
        ("close", 31, "grasp", "blocked"),
        ("open", 61, "release", None),
    ]
    assert _holds(track) == [(31, 61, "blocked")]
    (judged,) = track.judgements
    # the ramp ends at frame 34; 0.5 s to settle, then 0.3 s judged
    assert (judged.from_frame, judged.to_frame, judged.command, judged.closure) == (39, 42, 0.0, 0.4)
    assert judged.shortfall == pytest.approx(0.4)
    assert track.held_mask().sum() == 30 and track.holding_at(31) and not track.holding_at(61)


@pytest.mark.parametrize("effector", EFFECTORS)
def test_pre_grasp_opening_then_grasp_with_the_command_only(effector: str) -> None:
    cmd, _, moving = _pick()
    track = _track(cmd, None, moving, effector)
    assert track.sources == "command"
    assert _roles(track) == [
        ("open", 13, "pre_grasp", None),
        ("close", 31, "grasp", "command-only"),
        ("open", 61, "release", None),
    ]
    assert _holds(track) == [(31, 61, "command-only")]
    assert "command-only" in track.notes[0]


# ------------------------------------------------------------------ relax at the end
def _relax() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grasp at 2.0 s (stopped at 0.4), release at 4.0 s, withdraw 4.5–6.0 s, still; close to 0.6 at 10 s on nothing."""
    n = 120
    cmd = _command(n, 1.0, [(20, 0.0, 4), (40, 1.0, 4), (100, 0.6, 4)])
    return cmd, _stopped(cmd, [(21, 41, 0.4)]), _moving(n, [(5, 20), (45, 60)])


@pytest.mark.parametrize("effector", EFFECTORS)
def test_a_close_on_nothing_with_no_approach_is_relaxing(effector: str) -> None:
    cmd, state, moving = _relax()
    track = _track(cmd, state, moving, effector)
    assert _roles(track) == [
        ("close", 21, "grasp", "blocked"),
        ("open", 41, "release", None),
        ("close", 101, "relax", "unblocked"),
    ]
    assert _holds(track) == [(21, 41, "blocked")]


def test_relax_with_the_command_only() -> None:
    cmd, _, moving = _relax()
    # a hand's close with the command alone counts only after an approach: the withdrawal is none
    hand = _track(cmd, None, moving, "hand")
    assert [e.role for e in hand.events] == ["grasp", "release", "relax"]
    assert _holds(hand) == [(21, 41, "command-only")]
    # a parallel gripper with the command alone keeps the behaviour before possession: every close grasps
    gripper = _track(cmd, None, moving, "gripper")
    assert [e.role for e in gripper.events] == ["grasp", "release", "grasp"]
    assert _holds(gripper) == [(21, 41, "command-only"), (101, 120, "command-only")]


def test_the_withdrawal_after_a_release_is_not_an_approach_but_later_motion_is() -> None:
    cmd, state, _ = _relax()
    # the arm withdraws 4.5–6.0 s, then moves again 9.5–10.0 s: that is an approach, so the close missed
    moving = _moving(120, [(5, 20), (45, 60), (95, 100)])
    assert [e.role for e in _track(cmd, state, moving, "hand").events] == ["grasp", "release", "missed_grasp"]
    # motion only within the window but before it (8.0–8.9 s, window 9.0–10.0 s) does not count
    early = _moving(120, [(5, 20), (45, 60), (80, 89)])
    assert _track(cmd, state, early, "hand").events[-1].role == "relax"
    wide = PossessionConfig(approach_window_s=2.5)
    assert _track(cmd, state, early, "hand", wide).events[-1].role == "missed_grasp"


# ------------------------------------------------------------------ missed grasp, then a retry
def _retry() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reach 0.5–2.5 s and close at 2.5 s on nothing; reopen at 4.0 s, reach again 5.0–6.5 s and close on it."""
    n = 120
    cmd = _command(n, 1.0, [(25, 0.0, 4), (40, 1.0, 4), (65, 0.0, 4)])
    return cmd, _stopped(cmd, [(66, 120, 0.4)]), _moving(n, [(5, 25), (50, 65)])


@pytest.mark.parametrize("effector", EFFECTORS)
def test_a_close_on_nothing_after_an_approach_is_a_missed_grasp(effector: str) -> None:
    cmd, state, moving = _retry()
    track = _track(cmd, state, moving, effector)
    assert _roles(track) == [
        ("close", 26, "missed_grasp", "unblocked"),
        ("open", 41, "pre_grasp", None),
        ("close", 66, "grasp", "blocked"),
    ]
    assert _holds(track) == [(66, 120, "blocked")]


def test_a_missed_grasp_cannot_be_seen_with_the_command_only() -> None:
    cmd, _, moving = _retry()
    gripper = _track(cmd, None, moving, "gripper")
    assert [e.role for e in gripper.events] == ["grasp", "release", "grasp"]
    assert _holds(gripper) == [(26, 41, "command-only"), (66, 120, "command-only")]
    # a hand: the miss looks like a grasp; the reach after the "release" is taken for its withdrawal
    hand = _track(cmd, None, moving, "hand")
    assert [e.role for e in hand.events] == ["grasp", "release", "relax"]
    assert _holds(hand) == [(26, 41, "command-only")]


def test_a_gripper_that_reaches_a_partial_command_holds_nothing() -> None:
    n = 60
    cmd = _command(n, 1.0, [(20, 0.2, 4)])
    moving = _moving(n, [(5, 20)])
    track = _track(cmd, cmd.copy(), moving, "gripper")
    assert _roles(track) == [("close", 21, "missed_grasp", "unblocked")]
    assert track.holds == ()


@pytest.mark.parametrize(
    ("effector", "role", "evidence"), [("gripper", "grasp", "aperture"), ("hand", "missed_grasp", "unblocked")]
)
def test_a_thin_object_is_an_aperture_hold_for_a_gripper_only(effector: str, role: str, evidence: str) -> None:
    n = 60
    cmd = _command(n, 1.0, [(20, 0.0, 4)])
    state = _stopped(cmd, [(21, 60, 0.08)])  # above fully closed (0.05), short of the blocked margin (0.1)
    track = _track(cmd, state, _moving(n, [(5, 20)]), effector)
    assert _roles(track) == [("close", 21, role, evidence)]
    assert len(track.holds) == (1 if role == "grasp" else 0)


# ------------------------------------------------------------------ regrasp during a hold
def _regrasp() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grasp at 2.0 s (stopped at 0.4), loosen to 0.6 at 4.5 s, close on it again at 5.2 s, release at 8.0 s."""
    n = 120
    cmd = _command(n, 1.0, [(20, 0.0, 4), (45, 0.6, 3), (52, 0.0, 3), (80, 1.0, 4)])
    return cmd, _stopped(cmd, [(21, 81, 0.4)]), _moving(n, [(5, 20), (60, 75), (90, 105)])


@pytest.mark.parametrize("effector", EFFECTORS)
@pytest.mark.parametrize("with_state", [True, False])
def test_a_regrasp_during_a_hold_keeps_holding(effector: str, with_state: bool) -> None:
    cmd, state, moving = _regrasp()
    track = _track(cmd, state if with_state else None, moving, effector)
    evidence = "blocked" if with_state else "command-only"
    assert _roles(track) == [
        ("close", 21, "grasp", evidence),
        ("open", 46, "regrasp", None),
        ("close", 53, "regrasp", evidence),
        ("open", 81, "release", None),
    ]
    assert _holds(track) == [(21, 81, evidence)]


def test_an_open_followed_late_by_a_close_is_a_release_and_a_new_grasp() -> None:
    cmd, state, moving = _regrasp()
    short = PossessionConfig(regrasp_within_s=0.5)  # the close comes 0.7 s after the opening
    track = _track(cmd, state, moving, "gripper", short)
    assert [e.role for e in track.events] == ["grasp", "release", "grasp", "release"]
    assert _holds(track) == [(21, 46, "blocked"), (53, 81, "blocked")]


def test_a_loosening_whose_close_ends_on_nothing_released_the_object() -> None:
    cmd, state, moving = _regrasp()
    dropped = state.copy()
    dropped[46:] = cmd[46:]  # the object fell while the grip was loose
    track = _track(cmd, dropped, moving, "gripper")
    assert [e.role for e in track.events] == ["grasp", "release", "relax", "pre_grasp"]
    assert _holds(track) == [(21, 46, "blocked")]


# ------------------------------------------------------------------ only the measured state
@pytest.mark.parametrize(
    ("effector", "moving_runs", "roles"),
    [
        ("gripper", [], ["grasp", "release"]),  # a gripper that stops above fully closed holds something
        ("hand", [(5, 20)], ["grasp", "release"]),
        ("hand", [], ["relax", "pre_grasp"]),  # a hand judged from one signal needs an approach
    ],
)
def test_only_the_measured_state(effector: str, moving_runs: list[tuple[int, int]], roles: list[str]) -> None:
    n = 80
    state = _stopped(_command(n, 1.0, [(20, 0.0, 4), (50, 1.0, 4)]), [(21, 51, 0.3)])
    track = _track(None, state, _moving(n, moving_runs), effector)
    assert track.sources == "state"
    assert [e.role for e in track.events] == roles
    assert all(e.evidence == "state-only" for e in track.events if e.kind == "close")
    assert "state-only" in track.notes[0]


def test_only_the_measured_state_closing_fully_is_a_missed_grasp() -> None:
    n = 60
    state = _command(n, 1.0, [(20, 0.02, 4)])
    track = _track(None, state, _moving(n, [(5, 20)]), "gripper")
    assert _roles(track) == [("close", 21, "missed_grasp", "state-only")]


# ------------------------------------------------------------------ which state is compared
def test_a_state_in_raw_units_is_not_compared() -> None:
    cmd, state, moving = _pick()
    closure, note = comparable_state(cmd, 85.0 * state, config=PossessionConfig())
    assert closure is None and note == "measured state in raw units (14.9 to 85, outside [0, 1]): not compared"
    track = _track(cmd, 85.0 * state, moving, "gripper")
    assert track.sources == "command"
    assert track.notes == (
        "possession from the gripper command only (command-only): a close is taken as a grasp held until the next open",
        "measured state in raw units (14.9 to 85, outside [0, 1]): not compared",
    )


def test_a_state_that_does_not_follow_the_open_command_is_not_compared() -> None:
    cmd, state, _ = _pick()
    closure, note = comparable_state(cmd, 0.08 * state, config=PossessionConfig())  # metres, not normalised
    assert closure is None and note is not None and note.startswith("measured state does not follow the open command")
    ok, none = comparable_state(cmd, np.clip(state + 0.03, 0, 1), config=PossessionConfig())
    assert none is None and ok is not None


def test_no_gripper_signal_gives_an_empty_track() -> None:
    track = possession_track(
        [],
        np.arange(10) / FPS,
        FPS,
        arm="right",
        moving=np.zeros(10, bool),
        command=None,
        state=None,
        ramp_tolerance=0.05,
    )
    assert (track.sources, track.events, track.holds, track.notes) == (
        "none",
        (),
        (),
        ("no gripper signal: possession unknown",),
    )
    assert not track.has_evidence and not track.classified


def test_judge_close_needs_a_signal() -> None:
    with pytest.raises(ValueError, match="a close needs a signal"):
        judge_close(
            3,
            10,
            command=None,
            closure=None,
            effector="gripper",
            ramp_tolerance=0.05,
            settle_frames=2,
            window_frames=2,
            config=PossessionConfig(),
        )


def test_the_judged_window_is_cut_at_the_next_event() -> None:
    cmd = _command(40, 1.0, [(10, 0.0, 4)])
    got = judge_close(
        11,
        16,
        command=cmd,
        closure=cmd,
        effector="gripper",
        ramp_tolerance=0.05,
        settle_frames=5,
        window_frames=3,
        config=PossessionConfig(),
    )
    assert (got.from_frame, got.to_frame) == (15, 16)


# ------------------------------------------------------------------ events without a track
def test_unclassified_events_hold_from_a_close_to_the_next_open() -> None:
    ts = np.arange(50) / FPS
    events = [
        GripperEvent(arm="left", kind="open", frame=5, t_s=0.5),
        GripperEvent(arm="left", kind="close", frame=20, t_s=2.0),
        GripperEvent(arm="left", kind="open", frame=30, t_s=3.0),
        GripperEvent(arm="left", kind="close", frame=40, t_s=4.0),
    ]
    holds = holds_from_events(events, ts, FPS)
    assert [(h.start_frame, h.end_frame, h.evidence) for h in holds] == [
        (0, 5, "command-only"),
        (20, 30, "command-only"),
        (40, 50, "command-only"),
    ]
    assert holds[-1].end_s == pytest.approx(5.0)
    rebuilt = track_from_events("left", events, ts, FPS)
    assert rebuilt.sources == "events" and not rebuilt.classified


def test_classified_events_hold_by_their_roles() -> None:
    cmd, state, moving = _retry()
    track = _track(cmd, state, moving, "gripper")
    rebuilt = track_from_events("left", track.events, np.arange(120) / FPS, FPS)
    assert rebuilt.holds == track.holds and rebuilt.classified and not rebuilt.has_evidence


# ------------------------------------------------------------------ config
def test_possession_config_defaults_and_checks() -> None:
    assert PossessionConfig() == PossessionConfig(
        blocked_margin=0.1,
        fully_closed_below=0.05,
        aperture_margin=0.02,
        settle_s=0.5,
        judge_window_s=0.3,
        approach_window_s=1.0,
        regrasp_within_s=1.0,
        state_range_tolerance=0.05,
    )
    assert SegmentConfig().possession == PossessionConfig()
    assert SegmentConfig().to_dict()["possession"] == PossessionConfig().to_dict()
    with pytest.raises(ConfigError, match=r"PossessionConfig.blocked_margin must be in \(0, 1\), got 0"):
        PossessionConfig(blocked_margin=0)
    with pytest.raises(ConfigError, match=r"PossessionConfig.fully_closed_below must be in \[0, 1\), got 1.0"):
        PossessionConfig(fully_closed_below=1.0)
    with pytest.raises(ConfigError, match=r"aperture_margin must be in \[0, blocked_margin \(0.1\)\], got 0.2"):
        PossessionConfig(aperture_margin=0.2)
    with pytest.raises(ConfigError, match=r"PossessionConfig\.judge_window_s must be a number > 0"):
        PossessionConfig(judge_window_s=0.0)
    with pytest.raises(ConfigError, match=r"PossessionConfig\.settle_s must be a number >= 0"):
        PossessionConfig(settle_s=-1.0)
    with pytest.raises(ConfigError, match=r"SegmentConfig\.possession must be a PossessionConfig, got dict"):
        SegmentConfig(possession={})  # type: ignore[arg-type]


def test_every_threshold_is_read_from_the_config() -> None:
    cmd, state, moving = _pick()
    # blocked at a shortfall of 0.4: with a margin of 0.5 a hand closed on nothing, a gripper on something thin
    wide = PossessionConfig(blocked_margin=0.5)
    assert _roles(_track(cmd, state, moving, "hand", wide))[1] == ("close", 31, "missed_grasp", "unblocked")
    assert _roles(_track(cmd, state, moving, "gripper", wide))[1] == ("close", 31, "grasp", "aperture")
    strict = PossessionConfig(blocked_margin=0.5, aperture_margin=0.5)
    assert _roles(_track(cmd, state, moving, "gripper", strict))[1] == ("close", 31, "missed_grasp", "unblocked")
    thin = _command(60, 1.0, [(20, 0.0, 4)])
    thin_state = _stopped(thin, [(21, 60, 0.08)])
    closed = PossessionConfig(fully_closed_below=0.1)
    assert _track(thin, thin_state, _moving(60, [(5, 20)]), "gripper", closed).events[0].role == "missed_grasp"
    # a lagging measurement: judged too early it still looks blocked
    lag = thin.copy()
    lag[21:] = np.maximum(lag[21:], np.interp(np.arange(21, 60), [21, 26, 27], [1.0, 0.3, 0.0]))
    assert _track(thin, lag, _moving(60, [(5, 20)]), "hand").events[0].role == "missed_grasp"
    early = PossessionConfig(settle_s=0.0, judge_window_s=0.1)
    assert _track(thin, lag, _moving(60, [(5, 20)]), "hand", early).events[0].role == "grasp"


# ------------------------------------------------------------------ the invariants
@settings(max_examples=150, deadline=None)
@given(
    n=st.integers(min_value=20, max_value=160),
    knots=st.lists(
        st.tuples(st.integers(min_value=0, max_value=159), st.floats(min_value=0.0, max_value=1.0)), max_size=10
    ),
    stops=st.lists(st.tuples(st.integers(0, 159), st.integers(1, 60), st.floats(0.0, 0.9)), max_size=4),
    runs=st.lists(st.tuples(st.integers(0, 159), st.integers(1, 40)), max_size=4),
    effector=st.sampled_from(EFFECTORS),
    signals=st.sampled_from(["both", "command", "state"]),
)
def test_holds_are_disjoint_sorted_inside_the_episode_and_start_at_grasps(
    n: int,
    knots: list[tuple[int, float]],
    stops: list[tuple[int, int, float]],
    runs: list[tuple[int, int]],
    effector: str,
    signals: str,
) -> None:
    points = sorted({min(f, n - 1): v for f, v in knots}.items())
    cmd = np.interp(np.arange(n), [p[0] for p in points], [p[1] for p in points]) if points else np.ones(n)
    state = _stopped(cmd, [(a, a + w, level) for a, w, level in stops])
    moving = _moving(n, [(a, a + w) for a, w in runs])
    track = _track(cmd if signals != "state" else None, state if signals != "command" else None, moving, effector)
    closes = {e.frame: e for e in track.events if e.kind == "close"}
    opens = {e.frame: e for e in track.events if e.kind == "open"}
    previous_end = 0
    for h in track.holds:
        assert previous_end <= h.start_frame < h.end_frame <= n
        assert closes[h.start_frame].role == "grasp"
        assert h.end_frame == n or opens[h.end_frame].role == "release"
        previous_end = h.end_frame
    assert all(e.role in ("grasp", "regrasp", "missed_grasp", "relax") for e in closes.values())
    assert all(e.role in ("release", "pre_grasp", "regrasp") for e in opens.values())
    held = track.held_mask()
    for e in track.events:  # what each role says about holding, just before and at the event
        before = e.frame > 0 and bool(held[e.frame - 1])
        if e.role in ("pre_grasp", "missed_grasp", "relax", "grasp"):
            assert not before
        if e.role == "release":
            assert before and not held[e.frame]
        if e.role == "regrasp":
            assert before and held[e.frame]


# ------------------------------------------------------------------ in the segmentation
def _hand_episode(*, with_state: bool = True) -> Episode:
    """A left hand: rest 0.7, reach 0.5–3.0 s opening wider at 1.2 s, close on a cup at 3.0 s (stopped at 0.4),
    carry 4.0–6.0 s, release at 6.5 s, withdraw 7.0–8.5 s, still; relax to 0.4 at 12.0 s. Right arm still, no
    gripper."""
    n = 140
    t = np.arange(n) / FPS

    def ramp(t0: float, t1: float) -> np.ndarray:
        u = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
        return np.asarray(u * u * u * (10 - 15 * u + 6 * u * u))

    ee = np.zeros((n, 3))
    ee[:, 0] = 0.3 * ramp(0.5, 3.0) - 0.2 * ramp(7.0, 8.5)
    ee[:, 2] = 0.15 * ramp(4.0, 6.0)
    cmd = _command(n, 0.7, [(12, 1.0, 3), (30, 0.0, 4), (65, 0.7, 4), (120, 0.4, 4)])
    return Episode.build(
        episode_id="hand",
        fps=FPS,
        timestamps=t,
        left_ee=ee,
        right_ee=np.zeros((n, 3)),
        left_gripper=cmd,
        left_gripper_state=_stopped(cmd, [(31, 66, 0.4)]) if with_state else None,
        left_effector="hand",
    )


def test_segment_episode_carries_the_possession_tracks() -> None:
    seg = segment_episode(_hand_episode())
    left, right = seg.possession["left"], seg.possession["right"]
    assert (left.effector, left.sources, right.sources) == ("hand", "command+state", "none")
    assert _roles(left) == [
        ("open", 13, "pre_grasp", None),
        ("close", 31, "grasp", "blocked"),
        ("open", 66, "release", None),
        ("close", 121, "relax", "unblocked"),
    ]
    assert _holds(left) == [(31, 66, "blocked")]
    assert seg.events == left.events  # the segmentation's events are the classified ones
    assert {e for p in seg.phases for e in p.events} == set(left.events)
    doc: dict[str, Any] = phases_document(seg)
    assert doc["possession"] == {
        "left": [
            {"start_frame": 31, "end_frame": 66, "start_s": 3.1, "end_s": 6.6, "evidence": "blocked", "object": None}
        ],
        "right": [],
    }
    assert doc["possession_sources"]["right"] == {
        "effector": "gripper",
        "sources": "none",
        "notes": ["no gripper signal: possession unknown"],
    }
    assert doc["events"][0] == {
        "arm": "left",
        "kind": "open",
        "frame": 13,
        "t_s": 1.3,
        "role": "pre_grasp",
        "evidence": None,
    }


def test_segment_episode_without_a_state_says_command_only() -> None:
    seg = segment_episode(_hand_episode(with_state=False))
    left = seg.possession["left"]
    assert left.sources == "command"
    assert [e.role for e in left.events] == ["pre_grasp", "grasp", "release", "relax"]
    assert _holds(left) == [(31, 66, "command-only")]


def test_segment_episode_reads_events_from_the_state_when_there_is_no_command() -> None:
    ep = _hand_episode()
    state_only = Episode.build(
        episode_id="state",
        fps=FPS,
        timestamps=ep.timestamps,
        left_ee=ep.left_ee,
        right_ee=ep.right_ee,
        left_gripper_state=ep.left_gripper_state,
        left_effector="hand",
    )
    left = segment_episode(state_only).possession["left"]
    assert left.sources == "state"
    assert [(e.kind, e.role, e.evidence) for e in left.events] == [
        ("open", "pre_grasp", None),
        ("close", "grasp", "state-only"),
        ("open", "release", None),
        ("close", "relax", "state-only"),
    ]
