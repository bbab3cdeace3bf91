"""Per-signal signed segmentation (design §2.1), one pure function per step.

filter chain → signed labels → constant-signature runs → bridging → boundary refinement
(→ for arms, the splits of continuous motion of design §2.7, :mod:`phaselabel.segment.valleys`).
The same procedure serves the arms (x, y, z end-effector positions, or joint
positions when no pose is recorded) and the base (forward, lateral, yaw).

``compatible`` (the bridging test) is defined with the splitting step and re-exported here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import uniform_filter1d
from scipy.signal import savgol_filter

from phaselabel._shared.arrays import FloatArray
from phaselabel._shared.runs import mask_from_runs, value_runs
from phaselabel.config import SegmentConfig, frames, odd_frames
from phaselabel.segment.valleys import Valley, compatible, split_frames, split_motion

__all__ = [
    "MotionSegment",
    "Piece",
    "PieceArrays",
    "SignalSegmentation",
    "bridge_segments",
    "compatible",
    "filtered_velocity",
    "refine_segments",
    "segment_signal",
    "segment_velocity",
    "signature_runs",
    "signature_text",
    "signed_labels",
    "split_continuous",
    "threshold_speed",
]

Signature = tuple[int, ...]


class Piece(NamedTuple):
    """A constant-signature run ``[start, end)`` inside a motion segment.

    Attributes:
        start: first frame.
        end: frame after the last.
        signature: per-axis sign (-1, 0, +1); all zeros for a bridged interruption.
        bridged: ``True`` for an interruption absorbed by bridging.
    """

    start: int
    end: int
    signature: Signature
    bridged: bool = False


class MotionSegment(NamedTuple):
    """One active motion segment after bridging and refinement.

    Attributes:
        start: first frame (after refinement).
        end: frame after the last (after refinement).
        pieces: the constant-signature runs (and bridged gaps) it is made of, in order;
            they span ``[pieces[0].start, pieces[-1].end)``, the unrefined extent.
    """

    start: int
    end: int
    pieces: tuple[Piece, ...]

    @property
    def bridged(self) -> bool:
        """Whether bridging joined several active runs into this segment."""
        return any(p.bridged for p in self.pieces)

    @property
    def signatures(self) -> tuple[Signature, ...]:
        """Signatures of the active pieces, in order."""
        return tuple(p.signature for p in self.pieces if not p.bridged)


@dataclass(frozen=True)
class PieceArrays:
    """The pieces of all final segments of one signal, as arrays (the fast form of :class:`MotionSegment`).

    Attributes:
        start: (n,) first frame of each piece.
        end: (n,) frame after the last.
        signature: (n, k) int8 per-axis signs (zeros for bridged interruptions).
        bridged: (n,) piece is a bridged interruption.
        segment: (n,) index of the segment the piece belongs to (non-decreasing).
        segment_start: (m,) refined first frame of each segment.
        segment_end: (m,) refined end frame of each segment.
    """

    start: NDArray[np.intp]
    end: NDArray[np.intp]
    signature: NDArray[np.int8]
    bridged: NDArray[np.bool_]
    segment: NDArray[np.intp]
    segment_start: NDArray[np.intp]
    segment_end: NDArray[np.intp]

    def to_segments(self) -> tuple[MotionSegment, ...]:
        """The segments as :class:`MotionSegment` objects."""
        st, en, br = self.start.tolist(), self.end.tolist(), self.bridged.tolist()
        sg = [tuple(row) for row in self.signature.tolist()]
        bounds = np.searchsorted(self.segment, np.arange(self.segment_start.shape[0] + 1)).tolist()
        return tuple(
            MotionSegment(a, b, tuple(Piece(st[j], en[j], sg[j], br[j]) for j in range(lo, hi)))
            for a, b, lo, hi in zip(
                self.segment_start.tolist(), self.segment_end.tolist(), bounds[:-1], bounds[1:], strict=True
            )
        )


@dataclass(frozen=True)
class SignalSegmentation:
    """Everything one signed segmentation computed (kept for figures and outputs).

    Attributes:
        axes: axis names, e.g. ``("x", "y", "z")``.
        smoothed: (T, k) Savitzky–Golay smoothed signal (the raw velocity signal for velocity inputs).
        velocity: (T, k) filtered velocity, units/s.
        thresholds: (k,) activity thresholds, units/s.
        labels: (T, k) int8 signed labels in {-1, 0, +1}.
        pieces: the final segments and their pieces, as arrays.
        mask: (T,) frames covered by a final active segment.
        valleys: the candidate splits of continuous motion (design §2.7), used and refused, in time
            order; empty when splitting is off or for a signal that is not split (the base).
    """

    axes: tuple[str, ...]
    smoothed: FloatArray
    velocity: FloatArray
    thresholds: FloatArray
    labels: NDArray[np.int8]
    pieces: PieceArrays
    mask: NDArray[np.bool_]
    valleys: tuple[Valley, ...] = ()

    @cached_property
    def segments(self) -> tuple[MotionSegment, ...]:
        """Final active segments (bridged and refined), each with its constant-signature pieces."""
        return self.pieces.to_segments()

    @cached_property
    def runs(self) -> tuple[Piece, ...]:
        """Every constant-signature run ``(start, end, signature)`` before bridging, active or not."""
        return signature_runs(self.labels)

    @property
    def normalised_speed(self) -> FloatArray:
        """(T,) largest per-axis ``|v| / threshold``; 1 is the activity threshold."""
        return np.asarray(np.max(np.abs(self.velocity) / self.thresholds, axis=1), dtype=np.float64)

    @property
    def speed(self) -> FloatArray:
        """(T,) norm of the per-axis ``v / threshold`` (direction-free speed; a single axis at θ gives 1)."""
        return threshold_speed(self.velocity, self.thresholds)

    @property
    def splits(self) -> NDArray[np.intp]:
        """Sorted frames where a used valley or turn splits the motion (design §2.7)."""
        return split_frames(self.valleys)


def filtered_velocity(
    signal: FloatArray,
    timestamps: FloatArray,
    fps: float,
    *,
    sg_window_s: float,
    sg_order: int,
    ma_window_s: float,
    is_velocity: bool = False,
) -> tuple[FloatArray, FloatArray]:
    """Savitzky–Golay smoothing, backward difference (v₀ = 0) and centred moving average.

    Args:
        signal: (T, k) positions (or velocities when ``is_velocity``).
        timestamps: (T,) seconds.
        fps: frame rate, Hz (converts the windows to frames).
        sg_window_s: smoothing window, seconds.
        sg_order: smoothing polynomial order.
        ma_window_s: moving-average window, seconds.
        is_velocity: the signal already is a velocity: smooth and average it, no differencing.

    Returns:
        ``(smoothed, velocity)``, both (T, k); velocity in units/s.
    """
    t = signal.shape[0]
    win = odd_frames(sg_window_s, fps, minimum=sg_order + 2 - (sg_order % 2))
    if win > t:
        win = t if t % 2 == 1 else t - 1
    # filter along the last axis of a (k, T) copy: contiguous rows are much faster than strided columns
    rows = np.ascontiguousarray(signal.T, dtype=np.float64)
    smoothed = savgol_filter(rows, win, sg_order, axis=-1) if win > sg_order else rows.copy()
    if is_velocity:
        vel = smoothed
    else:
        vel = np.empty_like(smoothed)
        vel[:, 0] = 0.0
        np.divide(np.diff(smoothed, axis=-1), np.diff(timestamps), out=vel[:, 1:])
    ma = odd_frames(ma_window_s, fps, minimum=1)  # odd: centred, no lag
    if ma > 1:
        vel = uniform_filter1d(vel, ma, axis=-1, mode="nearest")
    smoothed_out = signal if is_velocity else smoothed.T
    return smoothed_out, vel.T


def threshold_speed(velocity: FloatArray, thresholds: FloatArray) -> FloatArray:
    """(T,) norm of the (T, k) velocity divided per axis by its (k,) threshold: speed in threshold units."""
    return np.asarray(np.sqrt(np.square(velocity / thresholds).sum(axis=1)), dtype=np.float64)


def signed_labels(velocity: FloatArray, thresholds: FloatArray) -> NDArray[np.int8]:
    """ℓ = sign(v̄)·[|v̄| > θ] per axis: (T, k) int8 in {-1, 0, +1}."""
    out = np.sign(velocity).astype(np.int8)
    out[np.abs(velocity) <= thresholds] = 0
    return out


def signature_runs(labels: NDArray[np.int8]) -> tuple[Piece, ...]:
    """Maximal runs of constant per-axis signature, active or not."""
    starts, ends = value_runs(labels)
    sigs = labels[starts]
    return tuple(
        Piece(int(s), int(e), tuple(int(v) for v in sig)) for s, e, sig in zip(starts, ends, sigs, strict=True)
    )


def bridge_segments(runs: Sequence[Piece], max_gap_frames: int) -> tuple[MotionSegment, ...]:
    """Group active runs into motion segments, bridging short compatible interruptions.

    An inactive run strictly shorter than ``max_gap_frames`` between two active runs is
    absorbed when the run before it and the run after it are :func:`compatible`.
    Adjacent active runs with different signatures stay separate segments
    (direction-aware); every signature is kept in the segment's pieces.

    Args:
        runs: consecutive constant-signature runs covering the signal (from :func:`signature_runs`).
        max_gap_frames: interruptions shorter than this many frames may be bridged.

    Returns:
        Active segments in time order (unrefined: ``start``/``end`` equal the pieces' extent).
    """
    if not runs:
        return ()
    starts = np.array([r.start for r in runs], dtype=np.intp)
    ends = np.array([r.end for r in runs], dtype=np.intp)
    sigs = np.array([r.signature for r in runs], dtype=np.int8)
    return _bridge_arrays(starts, ends, sigs, max_gap_frames)


def _bridge_arrays(
    starts: NDArray[np.intp], ends: NDArray[np.intp], sigs: NDArray[np.int8], max_gap_frames: int
) -> tuple[MotionSegment, ...]:
    """:func:`bridge_segments` on run arrays: (n,) starts and ends, (n, k) signatures."""
    return _bridge_pieces(starts, ends, sigs, max_gap_frames).to_segments()


def _bridge_pieces(
    starts: NDArray[np.intp], ends: NDArray[np.intp], sigs: NDArray[np.int8], max_gap_frames: int
) -> PieceArrays:
    """Bridging on run arrays; returns the kept runs grouped into (unrefined) segments."""
    n = starts.shape[0]
    active = (sigs != 0).any(axis=1)
    bridged = np.zeros(n, bool)
    if n >= 3:
        before, after = sigs[:-2], sigs[2:]
        share = ((before == after) & (before != 0)).any(axis=1)
        conflict = ((before.astype(np.int16) * after) < 0).any(axis=1)
        mid = slice(1, n - 1)
        bridged[mid] = (
            ~active[mid] & active[:-2] & active[2:] & ((ends - starts)[mid] < max_gap_frames) & share & ~conflict
        )
    kept = active | bridged
    prev_active = np.r_[False, active[:-1]]
    prev_kept = np.r_[False, kept[:-1]]
    # a kept active run opens a new segment after a gap that was not bridged or after another direction
    opens = active & (~prev_kept | prev_active)
    idx = np.flatnonzero(kept)
    segment = (np.cumsum(opens)[idx] - 1).astype(np.intp)
    first = np.flatnonzero(np.r_[True, np.diff(segment) > 0]) if idx.size else np.zeros(0, np.intp)
    last = np.r_[first[1:], idx.size] - 1 if idx.size else np.zeros(0, np.intp)
    return PieceArrays(
        start=starts[idx],
        end=ends[idx],
        signature=sigs[idx],
        bridged=bridged[idx],
        segment=segment,
        segment_start=starts[idx][first],
        segment_end=ends[idx][last],
    )


def refine_segments(
    segments: Sequence[MotionSegment], normalised_speed: FloatArray, ratio: float
) -> tuple[MotionSegment, ...]:
    """Grow each segment outward while the normalised speed stays above ``ratio`` (hysteresis).

    A segment never grows into its neighbour: the growth stops at the previous
    segment's (refined) end and the next segment's start.

    Args:
        segments: time-ordered, non-overlapping segments.
        normalised_speed: (T,) ``max_j |v_j| / θ_j``.
        ratio: the lower threshold as a fraction of θ (e.g. 0.3).

    Returns:
        The segments with refined ``start``/``end`` (pieces unchanged).
    """
    if not segments:
        return ()
    s0 = np.array([g.start for g in segments], dtype=np.intp)
    e0 = np.array([g.end for g in segments], dtype=np.intp)
    s1, e1 = _refine_bounds(s0, e0, normalised_speed, ratio)
    return tuple(
        MotionSegment(int(a), int(b), g.pieces) for a, b, g in zip(s1.tolist(), e1.tolist(), segments, strict=True)
    )


def _refine_bounds(
    s0: NDArray[np.intp], e0: NDArray[np.intp], normalised_speed: FloatArray, ratio: float
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """:func:`refine_segments` on (m,) start and end arrays."""
    if s0.size == 0:
        return s0, e0
    t = normalised_speed.shape[0]
    low = normalised_speed > ratio
    run_starts, run_ends = value_runs(low)
    run_id = np.repeat(np.arange(run_starts.shape[0]), run_ends - run_starts)
    next_start = np.r_[s0[1:], t]
    e1 = np.where(low[e0 - 1], np.minimum(run_ends[run_id[e0 - 1]], next_start), e0)
    prev_end = np.r_[0, e1[:-1]]
    s1 = np.where(low[s0], np.maximum(run_starts[run_id[s0]], prev_end), s0)
    return s1.astype(np.intp), e1.astype(np.intp)


_SIGN = {-1: "-", 0: "0", 1: "+"}


def signature_text(signature: Signature, axes: Sequence[str]) -> str:
    """Readable signature, e.g. ``"x+ y0 z-"``."""
    return " ".join(f"{a}{_SIGN[v]}" for a, v in zip(axes, signature, strict=True))


def split_continuous(
    velocity: FloatArray,
    thresholds: FloatArray,
    labels: NDArray[np.int8],
    mask: NDArray[np.bool_],
    fps: float,
    config: SegmentConfig,
) -> tuple[Valley, ...]:
    """Design §2.7: the valley and turn candidates of one arm, with the thresholds of ``config`` in frames.

    Args:
        velocity: (T, k) filtered velocity, units/s.
        thresholds: (k,) activity thresholds, units/s.
        labels: (T, k) signed labels.
        mask: (T,) activity after bridging and refinement.
        fps: frame rate, Hz.
        config: ``split_valleys``, ``split_turns`` and the ``valley_*`` / ``turn_min_s`` settings.
    """
    if not (config.split_valleys or config.split_turns):
        return ()
    return split_motion(
        velocity / thresholds,
        labels,
        mask,
        valleys=config.split_valleys,
        turns=config.split_turns,
        max_pause_frames=frames(config.valley_max_pause_s, fps, minimum=0),
        depth_ratio=config.valley_depth_ratio,
        hold_ratio=config.valley_hold_ratio,
        min_hold_frames=frames(config.valley_min_s, fps, minimum=1),
        peak_min=config.valley_peak_ratio,
        min_turn_deg=config.valley_min_turn_deg,
        min_turn_frames=frames(config.turn_min_s, fps, minimum=1),
    )


def segment_signal(
    signal: FloatArray,
    timestamps: FloatArray,
    fps: float,
    thresholds: Sequence[float] | FloatArray,
    *,
    axes: Sequence[str],
    config: SegmentConfig,
    is_velocity: bool = False,
    split: bool = False,
) -> SignalSegmentation:
    """Run the whole design §2.1 chain on one (T, k) signal.

    Args:
        signal: (T, k) positions (or velocities when ``is_velocity``).
        timestamps: (T,) seconds.
        fps: frame rate, Hz.
        thresholds: (k,) activity thresholds in signal units per second.
        axes: k axis names used in signatures.
        config: segmentation settings.
        is_velocity: the signal is already a velocity (base recorded as velocity).
        split: look for the splits of continuous motion (design §2.7; arms), as ``config`` says.
    """
    smoothed, vel = filtered_velocity(
        signal,
        timestamps,
        fps,
        sg_window_s=config.sg_window_s,
        sg_order=config.sg_order,
        ma_window_s=config.ma_window_s,
        is_velocity=is_velocity,
    )
    return segment_velocity(smoothed, vel, fps, thresholds, axes=axes, config=config, split=split)


def segment_velocity(
    smoothed: FloatArray,
    vel: FloatArray,
    fps: float,
    thresholds: Sequence[float] | FloatArray,
    *,
    axes: Sequence[str],
    config: SegmentConfig,
    split: bool = False,
) -> SignalSegmentation:
    """Signed labels, runs, bridging and refinement of an already filtered (T, k) velocity.

    Args:
        smoothed: (T, k) the smoothed signal (kept for figures and displacements).
        vel: (T, k) filtered velocity, units/s.
        fps: frame rate, Hz.
        thresholds: (k,) activity thresholds, units/s.
        axes: k axis names.
        config: segmentation settings.
        split: look for the splits of continuous motion (design §2.7; arms), as ``config`` says.
    """
    thr = np.asarray(thresholds, dtype=np.float64)
    labels = signed_labels(vel, thr)
    starts, ends = value_runs(labels)
    gap = frames(config.bridge_max_gap_s, fps, minimum=0)
    pieces = _bridge_pieces(starts, ends, labels[starts], gap)
    if config.refine_boundaries:
        s1, e1 = _refine_bounds(
            pieces.segment_start, pieces.segment_end, np.max(np.abs(vel) / thr, axis=1), config.refine_ratio
        )
        pieces = replace(pieces, segment_start=s1, segment_end=e1)
    mask = mask_from_runs(pieces.segment_start, pieces.segment_end, vel.shape[0])
    valleys = split_continuous(vel, thr, labels, mask, fps, config) if split else ()
    return SignalSegmentation(tuple(axes), smoothed, vel, thr, labels, pieces, mask, valleys)
