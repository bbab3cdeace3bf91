from __future__ import annotations

import numpy as np
import pytest

from phaselabel.config import SegmentConfig
from phaselabel.datasets.synthetic import minimum_jerk
from phaselabel.segment.signed import (
    MotionSegment,
    Piece,
    bridge_segments,
    compatible,
    filtered_velocity,
    refine_segments,
    segment_signal,
    signature_runs,
    signature_text,
    signed_labels,
)


def test_filtered_velocity_of_a_ramp_is_its_slope_with_v0_zero() -> None:
    fps = 15.0
    t = np.arange(60) / fps
    x = np.stack([0.1 * t, -0.2 * t], axis=1)
    smoothed, vel = filtered_velocity(x, t, fps, sg_window_s=0.6, sg_order=2, ma_window_s=0.3)
    np.testing.assert_allclose(smoothed, x, atol=1e-12)  # SG preserves polynomials of its order
    # v0 = 0, then a centred 5-frame average with edge replication: (0 + 0 + 0 + 0.1 + 0.1) / 5
    np.testing.assert_allclose(vel[0], [0.04, -0.08], atol=1e-12)
    np.testing.assert_allclose(vel[5:-5], np.tile([0.1, -0.2], (50, 1)), atol=1e-9)


def test_filtered_velocity_passes_velocities_through_without_differencing() -> None:
    t = np.arange(30) / 15.0
    v = np.full((30, 3), 0.2)
    smoothed, vel = filtered_velocity(v, t, 15.0, sg_window_s=0.6, sg_order=2, ma_window_s=0.3, is_velocity=True)
    np.testing.assert_allclose(vel, v)
    assert smoothed is v


def test_signed_labels_threshold_is_strict() -> None:
    v = np.array([[0.031, -0.03, 0.0], [-0.05, 0.029, 0.3]])
    assert signed_labels(v, np.array([0.03, 0.03, 0.03])).tolist() == [[1, 0, 0], [-1, 0, 1]]


def test_signature_runs_split_on_any_axis_change() -> None:
    labels = np.array([[0, 0], [1, 0], [1, 0], [1, 1], [0, 0]], dtype=np.int8)
    assert signature_runs(labels) == (
        Piece(0, 1, (0, 0)),
        Piece(1, 3, (1, 0)),
        Piece(3, 4, (1, 1)),
        Piece(4, 5, (0, 0)),
    )
    assert signature_text((1, 0, -1), ("x", "y", "z")) == "x+ y0 z-"


@pytest.mark.parametrize(
    ("a", "b", "expected"),
    [
        ((1, 0, 0), (1, 1, 0), True),  # shares x+, no conflict
        ((1, 0, 0), (0, 1, 0), False),  # nothing shared
        ((1, 1, 0), (1, -1, 0), False),  # y conflicts
        ((0, 0, -1), (0, 0, -1), True),
        ((1, 0, 0), (-1, 0, 0), False),  # reversal
    ],
)
def test_compatible(a: tuple[int, ...], b: tuple[int, ...], expected: bool) -> None:
    assert compatible(a, b) is expected


def _runs(*spec: tuple[int, int, tuple[int, ...]]) -> list[Piece]:
    return [Piece(s, e, sig) for s, e, sig in spec]


def test_bridging_accepts_a_short_compatible_gap() -> None:
    runs = _runs((0, 5, (0, 0)), (5, 15, (1, 0)), (15, 18, (0, 0)), (18, 30, (1, 1)), (30, 40, (0, 0)))
    segs = bridge_segments(runs, max_gap_frames=6)
    assert len(segs) == 1
    seg = segs[0]
    assert (seg.start, seg.end, seg.bridged) == (5, 30, True)
    assert seg.signatures == ((1, 0), (1, 1))
    assert seg.pieces[1] == Piece(15, 18, (0, 0), bridged=True)


@pytest.mark.parametrize(
    ("gap_end", "after", "reason"),
    [
        (21, (1, 0), "gap of 6 frames is not shorter than 6"),
        (18, (-1, 0), "opposite sign"),
        (18, (0, 1), "no shared axis"),
        (18, (1, -1), "shared x+ but a conflicting axis"),
    ],
)
def test_bridging_refuses(gap_end: int, after: tuple[int, ...], reason: str) -> None:
    before = (1, 1) if reason.startswith("shared") else (1, 0)
    runs = _runs((0, 15, before), (15, gap_end, (0, 0)), (gap_end, 40, after))
    segs = bridge_segments(runs, max_gap_frames=6)
    assert [(s.start, s.end) for s in segs] == [(0, 15), (gap_end, 40)], reason
    assert not any(s.bridged for s in segs)


def test_adjacent_runs_with_other_signatures_stay_separate_segments() -> None:
    runs = _runs((0, 10, (1, 0)), (10, 20, (-1, 0)))
    assert [(s.start, s.end) for s in bridge_segments(runs, 6)] == [(0, 10), (10, 20)]


def test_refinement_grows_to_the_low_threshold_but_not_into_a_neighbour() -> None:
    speed = np.array([0, 0.5, 0.8, 2, 2, 0.9, 0.4, 0.35, 2, 2, 0.5, 0.1], dtype=float)
    segs = (MotionSegment(3, 5, (Piece(3, 5, (1,)),)), MotionSegment(8, 10, (Piece(8, 10, (1,)),)))
    out = refine_segments(segs, speed, 0.3)
    # first grows left to frame 1 and right over 5..7 (all > 0.3); the second may not re-enter it
    assert [(s.start, s.end) for s in out] == [(1, 8), (8, 11)]
    assert out[0].pieces == segs[0].pieces


def test_segment_signal_on_a_minimum_jerk_reach() -> None:
    fps = 30.0
    t = np.arange(int(6 * fps)) / fps
    tau = np.clip((t - 2.0) / 2.0, 0, 1)
    x = 0.3 * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    sig = np.stack([x, np.zeros_like(x), np.zeros_like(x)], axis=1)
    cfg = SegmentConfig()
    on = segment_signal(sig, t, fps, [0.03] * 3, axes=("x", "y", "z"), config=cfg)
    off = segment_signal(sig, t, fps, [0.03] * 3, axes=("x", "y", "z"), config=SegmentConfig(refine_boundaries=False))
    assert len(on.segments) == len(off.segments) == 1
    assert on.segments[0].signatures == ((1, 0, 0),)
    s_on, e_on = on.segments[0].start / fps, on.segments[0].end / fps
    s_off, e_off = off.segments[0].start / fps, off.segments[0].end / fps
    # the fixed threshold fires late and stops early; refinement moves both ends towards 2 s and 4 s
    assert s_on < s_off and e_on > e_off
    assert abs(s_on - 2.0) < 0.15 and abs(e_on - 4.0) < 0.15
    assert abs(s_off - 2.0) > 0.15


def _reach_then_lift(fps: float) -> tuple[np.ndarray, np.ndarray]:
    """A forward reach (0.3 m, 1-3 s) and, after a 0.3 s stop, a lift (0.15 m, 3.3-4.8 s): positions (T, 3)."""
    t = np.arange(int(7 * fps)) / fps
    reach = np.clip((t - 1.0) / 2.0, 0, 1)
    lift = np.clip((t - 3.3) / 1.5, 0, 1)
    return t, np.stack([0.3 * minimum_jerk(reach), np.zeros_like(t), 0.15 * minimum_jerk(lift)], axis=1)


def test_arm_signals_are_split_only_when_asked_and_configured() -> None:
    fps = 30.0
    t, sig = _reach_then_lift(fps)
    kw = {"axes": ("x", "y", "z"), "config": SegmentConfig()}
    arm = segment_signal(sig, t, fps, [0.03] * 3, split=True, **kw)  # type: ignore[arg-type]
    # one motion region (the stop is shorter than valley_max_pause_s), split once at the stop
    (used,) = [v for v in arm.valleys if v.used]
    assert used.kind == "valley" and abs(used.frame / fps - 3.15) < 0.1 and used.turn_deg == pytest.approx(90, abs=5)
    assert arm.splits.tolist() == [used.frame]
    assert segment_signal(sig, t, fps, [0.03] * 3, **kw).valleys == ()  # type: ignore[arg-type]
    off = SegmentConfig(split_valleys=False)
    assert segment_signal(sig, t, fps, [0.03] * 3, axes=("x", "y", "z"), config=off, split=True).valleys == ()
    # the speed the valleys are measured on is the norm in threshold units
    assert arm.speed[used.left] == pytest.approx(float(np.linalg.norm(arm.velocity[used.left] / 0.03)))
