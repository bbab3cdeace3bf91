"""Ground-truth phases of synthetic episodes: the same combination and shaping, on exact activity."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from phaselabel.config import SegmentConfig
from phaselabel.datasets.synthetic import GroundTruth, LabelInterval
from phaselabel.episode import Episode
from phaselabel.evaluate.boundaries import phase_boundaries
from phaselabel.segment.combine import RawPhase
from phaselabel.segment.gripper import GripperEvent
from phaselabel.segment.pipeline import build_phases

__all__ = [
    "stream_label_rows",
    "truth_boundaries_s",
    "truth_events",
    "truth_masks",
    "truth_phase_times",
    "truth_phases",
    "truth_stream_labels",
]


def truth_masks(truth: GroundTruth, timestamps: NDArray[np.float64]) -> dict[str, NDArray[np.bool_]]:
    """Exact per-frame activity of ``left``, ``right``, ``base``, ``torso`` and ``torso_only``."""
    m = {k: truth.activity_mask(k, timestamps) for k in ("left", "right", "base", "torso")}
    m["torso_only"] = m["torso"] & ~m["left"] & ~m["right"]
    return m


def truth_events(truth: GroundTruth) -> list[GripperEvent]:
    """Ground-truth gripper events as :class:`GripperEvent`."""
    return [GripperEvent(arm=e.arm, kind=e.kind, frame=e.frame, t_s=e.t_s) for e in truth.events]


def truth_phases(truth: GroundTruth, episode: Episode, config: SegmentConfig | None = None) -> list[RawPhase]:
    """The phases design §2.4–§2.5 give for the exact activity and events of a synthetic episode.

    Every sub-step change (:attr:`GroundTruth.substeps`, at its nearest frame) splits the phases as a
    detected valley does (design §2.7), whatever ``config`` says about splitting.
    """
    cfg = config or SegmentConfig()
    m = truth_masks(truth, episode.timestamps)
    ts = episode.timestamps
    times = np.array(sorted(t for arm_times in truth.substeps.values() for t in arm_times), dtype=np.float64)
    splits = np.searchsorted(ts, times - 0.5 / episode.fps)
    _, shaped = build_phases(
        left=m["left"],
        right=m["right"],
        torso_only=m["torso_only"],
        torso_active=m["torso"],
        nav=m["base"],
        events=truth_events(truth),
        timestamps=ts,
        fps=episode.fps,
        config=cfg,
        splits=splits[splits < ts.shape[0]],
    )
    return shaped


def truth_boundaries_s(
    truth: GroundTruth, episode: Episode, config: SegmentConfig | None = None
) -> NDArray[np.float64]:
    """Internal boundaries of the :func:`truth_phases`, seconds: the episode's frame times at their starts.

    Returns:
        (k,) sorted boundary times, the first phase's start (0 s) left out.
    """
    return phase_boundaries(episode.frame_time(p.start) for p in truth_phases(truth, episode, config))


def truth_phase_times(phases: Sequence[RawPhase], episode: Episode) -> list[tuple[float, float, str]]:
    """``(start_s, end_s, label)`` of raw phases, for figures and comparisons."""
    return [(episode.frame_time(p.start), episode.frame_time(p.end), p.label) for p in phases]


def _fold(
    rows: Sequence[LabelInterval], first: str, second: str, into: str, *, same_target: bool
) -> list[LabelInterval]:
    """Join each ``first`` row directly followed by a ``second`` row into one ``into`` row."""
    out: list[LabelInterval] = []
    for row in rows:
        prev = out[-1] if out else None
        if (
            prev is not None
            and prev.label == first
            and row.label == second
            and (not same_target or prev.target == row.target)
        ):
            out[-1] = LabelInterval(start_s=prev.start_s, end_s=row.end_s, label=into, target=row.target)
        else:
            out.append(row)
    return out


def truth_stream_labels(truth: GroundTruth) -> dict[str, list[LabelInterval]]:
    """:func:`stream_label_rows` of a synthetic episode's :attr:`GroundTruth.labels`."""
    return stream_label_rows(truth.labels)


def stream_label_rows(labels: Mapping[str, Sequence[LabelInterval]]) -> dict[str, list[LabelInterval]]:
    """Ground-truth label streams in the vocabulary of the aggregated rows (design §4).

    The synthetic :attr:`GroundTruth.labels` mark motion primitives (approach, grasp, hold, release, retract,
    idle). Aggregated rows follow design §4, where a same-target approach that ends in an acquire
    *is* the grasp and a release takes in the withdrawal after it, so the truth is read the same
    way: approach followed by a grasp of the same object becomes one ``grasp`` row; a release
    followed by a retract one ``release`` row. Base ``NAV`` rows become ``turn`` when their
    direction is a turn and ``navigate`` otherwise.

    Args:
        labels: per stream (``left``, ``right``, ``base``), primitive label rows in time order.

    Returns:
        Per stream, contiguous rows covering the same time.
    """
    out: dict[str, list[LabelInterval]] = {}
    for stream, rows in labels.items():
        if stream == "base":
            out[stream] = [
                LabelInterval(
                    start_s=r.start_s,
                    end_s=r.end_s,
                    label=("turn" if r.target in ("turn_left", "turn_right") else "navigate")
                    if r.label == "NAV"
                    else r.label,
                    target=r.target,
                )
                for r in rows
            ]
            continue
        folded = _fold(rows, "approach", "grasp", "grasp", same_target=True)
        out[stream] = _fold(folded, "release", "retract", "release", same_target=False)
    return out
