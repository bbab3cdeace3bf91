"""Splitting continuous motion (design §2.7, beyond the paper): speed valleys and held direction turns.

People rarely stop between the sub-steps of a manipulation (reach, grasp, lift, carry, place,
withdraw), so one active segment of §2.1 can span several of them. Inside each *motion region* of
one arm — a maximal run of its activity, joined across pauses shorter than ``max_pause_frames`` —
this module finds the frames where the motion should be split:

* a **valley** of the arm's speed: a local minimum whose neighbouring peaks on both sides are real
  (each at least ``peak_min`` times the activity threshold), that lies at most ``depth_ratio`` times
  the lower of them, around which the speed stays below a hysteresis level (``hold_ratio`` of the
  way up from the minimum to that peak) for at least ``min_hold_frames``, and across which the
  direction turns by at least ``min_turn_deg`` (a slowdown that goes on the same way is a
  hesitation inside one movement). The split is at the minimum.
* a **turn** of the direction signature: two consecutive signature runs, each held for at least
  ``min_turn_frames``, that are not :func:`compatible`; the split is at the turn's start (the end of
  the first run). A run shorter than that is a flicker and splits nothing; a turn inside the hold
  run of a valley that splits is left to the valley.

Every candidate is kept with its verdict (:class:`Valley`), so the figures can mark the splits used
and those refused, and why. Pure functions on arrays; frames everywhere, half-open ranges.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.signal import find_peaks, peak_prominences

from phaselabel._shared.arrays import BoolArray, FloatArray, IntArray
from phaselabel._shared.runs import mask_from_runs, true_runs, value_runs

__all__ = [
    "SPLIT",
    "Valley",
    "ValleyKind",
    "Verdict",
    "compatible",
    "find_turns",
    "find_valleys",
    "motion_regions",
    "split_frames",
    "split_motion",
]

#: What kind of split a candidate is.
ValleyKind = Literal["valley", "turn"]
#: The verdict on a candidate: ``split`` (used), or why it was refused.
Verdict = Literal["split", "low_peak", "shallow", "short", "same_direction", "flicker", "in_valley"]
#: The verdict of a candidate that splits the motion.
SPLIT: Verdict = "split"


class Valley(NamedTuple):
    """One candidate split inside a motion region, used or refused.

    Attributes:
        kind: ``valley`` (speed minimum) or ``turn`` (direction change).
        frame: the split frame: the speed minimum, or the first frame after the held run before the turn.
        verdict: ``split`` when used; otherwise why not: ``low_peak`` (a neighbouring peak is not a real
            motion), ``shallow`` (the minimum is not low enough), ``short`` (the speed does not stay below
            the hysteresis level long enough), ``same_direction`` (the motion goes on the same way after
            it: a hesitation inside one movement), ``flicker`` (the new signature does not hold),
            ``in_valley`` (a turn inside the hold run of a valley that splits already).
        left: valley: frame of the peak before it; turn: first frame of the run before it.
        right: valley: frame of the peak after it; turn: frame after the run after it.
        hold_start, hold_end: valley: the frames ``[hold_start, hold_end)`` around the minimum below the
            hysteresis level; turn: the turn's transition (the frames between the two runs, often empty).
        depth_ratio: valley: speed at the minimum over the lower peak; turn: ``nan``.
        turn_deg: valley: angle between the velocities right before and after it, degrees (``nan``
            when not measured); turn: ``nan``.
    """

    kind: ValleyKind
    frame: int
    verdict: Verdict
    left: int
    right: int
    hold_start: int
    hold_end: int
    depth_ratio: float
    turn_deg: float = float("nan")

    @property
    def used(self) -> bool:
        """Whether this candidate splits the motion."""
        return self.verdict == SPLIT


def compatible(a: Sequence[int] | NDArray[np.int8], b: Sequence[int] | NDArray[np.int8]) -> bool:
    """Same test as bridging (design §2.1): some axis has the same non-zero sign and none has opposite signs."""
    x, y = np.asarray(a, dtype=np.int16), np.asarray(b, dtype=np.int16)
    return bool(((x == y) & (x != 0)).any() and not (x * y < 0).any())


# Why hesitations were lost, and why regions span short pauses. Measured on ``hesitation_substeps``
# (seeds 0-2 x 15/30 Hz, 84 true boundaries, 60 of them at a 0.15-0.4 s pause between sub-steps,
# 2-4 mm tremor) without splitting: recall 0.286 at +-1 s, every pause lost. Each pause leaves an
# inactive run of 0.07-0.47 s in the refined activity (none is bridged: the direction changes across
# it, so the runs are not compatible); §2.5 then absorbs that STABLE phase, shorter than
# min_phase_s, into a neighbour and merges the equal arm phases on both sides. Shaping, not bridging,
# swallows them. Joining the activity runs across pauses shorter than max_pause_frames makes such a
# pause one valley of the motion region (speed near 0, wide, direction turning): F1 1.000. The stops
# of the stop-and-go suite leave inactive runs of 0.6 s or more (grasp and release stops, gaps between
# actions) and must stay unsplit there (its truth absorbs them), hence the 0.55 s default; its pauses
# inside one reach (``hesitation``: 0.13-0.33 s) keep the direction and are refused as
# ``same_direction``, as its truth wants.
def motion_regions(mask: BoolArray, max_pause_frames: int) -> tuple[IntArray, IntArray]:
    """Maximal activity runs of ``mask``, joined across inactive pauses strictly shorter than ``max_pause_frames``.

    Args:
        mask: (T,) activity of one arm.
        max_pause_frames: interruptions shorter than this many frames lie inside one region (0: none).

    Returns:
        ``(starts, ends)`` of the regions, (m,) each.
    """
    starts, ends = true_runs(mask)
    if starts.size <= 1 or max_pause_frames <= 0:
        return starts, ends
    join = (starts[1:] - ends[:-1]) < max_pause_frames
    keep_start = np.r_[True, ~join]
    keep_end = np.r_[~join, True]
    return starts[keep_start], ends[keep_end]


def _hold_run(x: FloatArray, i: int, level: float, lo: int, hi: int) -> tuple[int, int]:
    """The frames ``[a, b)`` around ``i`` (within ``[lo, hi]``) where ``x`` stays below ``level``."""
    below = x[lo : hi + 1] < level
    k = i - lo
    before = np.flatnonzero(~below[:k])
    after = np.flatnonzero(~below[k:])
    a = lo + (int(before[-1]) + 1 if before.size else 0)
    b = lo + k + (int(after[0]) if after.size else below.size - k)
    return a, b


def _flanks(x: FloatArray, a: int, b: int) -> tuple[int, int]:
    """The nearest local maxima of ``x`` before ``a`` and from ``b`` on: the motion right around a valley."""
    i = max(a - 1, 0)
    while i > 0 and x[i - 1] >= x[i]:
        i -= 1
    j = min(b, x.shape[0] - 1)
    while j < x.shape[0] - 1 and x[j + 1] >= x[j]:
        j += 1
    return i, j


def _turn_deg(velocity: FloatArray, i: int, j: int) -> float:
    """Angle between the velocities at frames ``i`` and ``j``, degrees (0 without motion at either)."""
    a, b = velocity[i], velocity[j]
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if na == 0.0 or nb == 0.0:
        return 0.0
    return float(np.degrees(np.arccos(np.clip(float(a @ b) / (na * nb), -1.0, 1.0))))


def find_valleys(
    speed: FloatArray,
    velocity: FloatArray | None,
    start: int,
    end: int,
    *,
    depth_ratio: float,
    hold_ratio: float,
    min_hold_frames: int,
    peak_min: float,
    min_turn_deg: float,
) -> list[Valley]:
    """Valley candidates of ``speed`` inside ``[start, end)``, each with its verdict.

    The peaks of a local minimum are the highest speeds on each side before the speed falls below
    the minimum again or the region ends (its topographic prominence); ``lower peak`` is the lower
    of the two. Only minima below ``(1 + depth_ratio) / 2`` times the lower peak are candidates
    (shallower ripples are not recorded). The hysteresis level lies ``hold_ratio`` of the way from
    the minimum up to the lower peak (0.5: the valley's width at half its prominence). The verdicts,
    checked in this order: ``low_peak`` when the lower peak is below ``peak_min``; ``shallow`` when
    the minimum is above ``depth_ratio`` times it; ``short`` when the speed stays below the
    hysteresis level for fewer than ``min_hold_frames``; ``same_direction`` when the velocities at
    the nearest speed maxima on either side of that hold run (the motion right before and after the
    valley) differ by less than ``min_turn_deg``; else ``split``.

    Args:
        speed: (T,) arm speed in units of its activity threshold (1 = the threshold); a negative value
            marks a frame outside every motion region (no candidate there, and no peak beyond it).
        velocity: (T, k) velocity in threshold units (for the direction test); ``None`` skips it.
        start, end: the motion region, frames.
        depth_ratio: the minimum must be at most this fraction of the lower peak, in (0, 1].
        hold_ratio: where the hysteresis level lies between the minimum (0) and the lower peak (1).
        min_hold_frames: fewest frames below the hysteresis level.
        peak_min: each peak at least this, in threshold units.
        min_turn_deg: the direction must turn by at least this across the valley, degrees (0: no test).

    Returns:
        The candidates in time order.
    """
    x = np.asarray(speed[start:end], dtype=np.float64)
    if x.size < 3:
        return []
    mins, _ = find_peaks(-x)
    mins = mins[x[mins] >= 0.0]
    if mins.size == 0:
        return []
    _, left_base, right_base = peak_prominences(-x, mins)
    lower = np.minimum(x[left_base], x[right_base])
    keep = x[mins] < 0.5 * (1.0 + depth_ratio) * lower  # the others are ripples, not valleys
    out: list[Valley] = []
    for i, lb, rb, lo_peak in zip(
        mins[keep].tolist(), left_base[keep].tolist(), right_base[keep].tolist(), lower[keep].tolist(), strict=True
    ):
        depth = float(x[i] / lo_peak)
        a, b = _hold_run(x, i, x[i] + hold_ratio * (lo_peak - x[i]), lb, rb)
        fl, fr = _flanks(x, a, b)
        turn = _turn_deg(velocity, start + fl, start + fr) if velocity is not None else float("nan")
        verdict: Verdict
        if lo_peak < peak_min:
            verdict = "low_peak"
        elif depth > depth_ratio:
            verdict = "shallow"
        elif b - a < min_hold_frames:
            verdict = "short"
        elif velocity is not None and turn < min_turn_deg:
            verdict = "same_direction"
        else:
            verdict = SPLIT
        out.append(Valley("valley", start + i, verdict, start + lb, start + rb, start + a, start + b, depth, turn))
    return out


def find_turns(labels: NDArray[np.int8], start: int, end: int, *, min_turn_frames: int) -> list[Valley]:
    """Turn candidates of the signed labels inside ``[start, end)``, each with its verdict.

    The active signature runs (any axis non-zero) held for at least ``min_turn_frames`` are the
    directions the arm keeps; between two consecutive held runs that are not :func:`compatible` the
    motion turns (``split``, at the end of the first). An active run that is not held, is not
    compatible with the held run before it, and lies between two held runs is a ``flicker``.

    Args:
        labels: (T, k) signed labels.
        start, end: the motion region, frames.
        min_turn_frames: fewest frames a signature must hold on each side of a turn.

    Returns:
        The candidates in time order.
    """
    if end - start < 2:
        return []
    rs, re_ = value_runs(labels[start:end])
    sigs = labels[start:end][rs]
    active = (sigs != 0).any(axis=1)
    held = active & ((re_ - rs) >= min_turn_frames)
    out: list[Valley] = []
    prev: int | None = None  # index of the last held run
    flickers: list[int] = []
    for j in range(rs.shape[0]):
        if held[j]:
            if prev is not None:
                if not compatible(sigs[prev], sigs[j]):
                    e0, s1 = int(re_[prev]), int(rs[j])
                    out.append(
                        Valley(
                            "turn",
                            start + e0,
                            SPLIT,
                            start + int(rs[prev]),
                            start + int(re_[j]),
                            start + e0,
                            start + s1,
                            float("nan"),
                        )
                    )
                for f in flickers:
                    out.append(
                        Valley(
                            "turn",
                            start + int(rs[f]),
                            "flicker",
                            start + int(rs[prev]),
                            start + int(re_[j]),
                            start + int(rs[f]),
                            start + int(re_[f]),
                            float("nan"),
                        )
                    )
            prev = j
            flickers = []
        elif active[j] and prev is not None and not compatible(sigs[prev], sigs[j]):
            flickers.append(j)
    return sorted(out, key=lambda v: v.frame)


def split_motion(
    velocity: FloatArray,
    labels: NDArray[np.int8],
    mask: BoolArray,
    *,
    valleys: bool,
    turns: bool,
    max_pause_frames: int,
    depth_ratio: float,
    hold_ratio: float,
    min_hold_frames: int,
    peak_min: float,
    min_turn_deg: float,
    min_turn_frames: int,
) -> tuple[Valley, ...]:
    """Every valley and turn candidate in every motion region of one arm (:func:`motion_regions`).

    Args:
        velocity: (T, k) filtered velocity divided per axis by its activity threshold; its norm is
            the speed of the valleys (a single axis at its threshold gives 1).
        labels: (T, k) signed labels.
        mask: (T,) the arm's activity (after bridging and refinement).
        valleys: look for speed valleys (:func:`find_valleys`).
        turns: look for held direction turns (:func:`find_turns`).
        max_pause_frames: pauses shorter than this lie inside one motion region.
        depth_ratio, hold_ratio, min_hold_frames, peak_min, min_turn_deg: see :func:`find_valleys`.
        min_turn_frames: see :func:`find_turns`.

    Returns:
        The candidates in time order (valleys before turns at the same frame).
    """
    starts, ends = motion_regions(mask, max_pause_frames)
    out: list[Valley] = []
    if valleys:
        # one search over the whole signal: frames outside every region get speed -1, where the
        # prominence search of a minimum stops as at a region's end (same result, one call)
        inside = mask_from_runs(starts, ends, mask.shape[0])
        speed = np.where(inside, np.sqrt(np.square(velocity).sum(axis=1)), -1.0)
        out = find_valleys(
            speed,
            velocity,
            0,
            speed.shape[0],
            depth_ratio=depth_ratio,
            hold_ratio=hold_ratio,
            min_hold_frames=min_hold_frames,
            peak_min=peak_min,
            min_turn_deg=min_turn_deg,
        )
    if turns:
        used = [(v.hold_start, v.hold_end) for v in out if v.used]
        for s, e in zip(starts.tolist(), ends.tolist(), strict=True):
            out += [
                v._replace(verdict="in_valley") if v.used and any(a <= v.frame < b for a, b in used) else v
                for v in find_turns(labels, s, e, min_turn_frames=min_turn_frames)
            ]
    return tuple(sorted(out, key=lambda v: (v.frame, v.kind != "valley")))


def split_frames(candidates: Sequence[Valley]) -> IntArray:
    """The sorted, distinct frames of the candidates that split (``verdict == "split"``)."""
    return np.unique(np.array([v.frame for v in candidates if v.used], dtype=np.intp))
