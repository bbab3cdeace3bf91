"""Scores on the synthetic benchmark suite against exact ground truth: what the benches print and the tests pin.

Segmentation (:func:`score_segmentation`): phase-boundary precision / recall / F1 at each margin
against the ground-truth phases (:func:`~phaselabel.evaluate.truth.truth_boundaries_s`; on the
continuous-motion suite, :func:`continuous_episodes`, split at every sub-step change too), false arm
segments per minute of still hand (overall and on ``tremor_still`` episodes), gripper-event recall,
per-stream activity IoU, and the segmenter's run time.

Labels (:func:`score_labels`): per stream and per way of building the rows (``raw``: one row per
phase, classed by the lexicon before any merge; or a named aggregation config), the row-boundary
precision / recall / F1 at one margin and the time-weighted class accuracy against
:func:`~phaselabel.evaluate.truth.truth_stream_labels`, with the offline kinematic reasoner.

Totals add the matching counts (micro average) and the agreeing frames of every episode.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from phaselabel._shared.arrays import BoolArray, FloatArray
from phaselabel._shared.runs import true_runs
from phaselabel.aggregate.rows import STREAMS, Stream
from phaselabel.aggregate.streams import raw_class
from phaselabel.config import AggregateConfig, LabelConfig, SegmentConfig, frames
from phaselabel.datasets.synthetic import SyntheticEpisode, benchmark_suite, continuous_suite, generate
from phaselabel.episode import ARMS
from phaselabel.errors import ConfigError
from phaselabel.evaluate.boundaries import BoundaryScore, activity_iou, boundary_score, event_recall, phase_boundaries
from phaselabel.evaluate.compare import class_accuracy
from phaselabel.evaluate.truth import truth_boundaries_s, truth_masks, truth_stream_labels
from phaselabel.pipeline import label
from phaselabel.reason.backends.base import Backend
from phaselabel.reason.schema import PhaseAnswer
from phaselabel.segment.pipeline import Phase, segment_episode

__all__ = [
    "RAW",
    "LabelScores",
    "RawRow",
    "RowScore",
    "SegmentationScore",
    "SuiteConfig",
    "continuous_episodes",
    "false_segments",
    "raw_rows",
    "row_score",
    "score_labels",
    "score_segmentation",
    "suite_episodes",
]

#: The name under which :func:`score_labels` reports the unmerged one-row-per-phase streams.
RAW = "raw"


@dataclass(frozen=True, kw_only=True)
class SuiteConfig:
    """How the suite is scored.

    Attributes:
        margins_s: phase-boundary matching margins, seconds (each > 0).
        event_margin_s: a detected gripper event matches a true one of the same arm and kind within
            this, seconds.
        false_segment_margin_s: a detected arm-activity run with no true activity within this of it
            is a false segment, seconds.
        row_margin_s: row-boundary matching margin of the label streams, seconds.
    """

    margins_s: tuple[float, ...] = (0.25, 0.5, 1.0)
    event_margin_s: float = 0.1
    false_segment_margin_s: float = 0.5
    row_margin_s: float = 1.0

    def __post_init__(self) -> None:
        if not self.margins_s or any(not (m > 0 and math.isfinite(m)) for m in self.margins_s):
            raise ConfigError(f"SuiteConfig.margins_s must be positive seconds, got {self.margins_s!r}")
        for name in ("event_margin_s", "false_segment_margin_s", "row_margin_s"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not (value >= 0 and math.isfinite(value)):
                raise ConfigError(f"SuiteConfig.{name} must be finite seconds >= 0, got {value!r}")


def suite_episodes(
    *, seeds: Sequence[int] = (0, 1, 2), fps_values: Sequence[float] = (15.0, 30.0)
) -> list[SyntheticEpisode]:
    """Every episode of :func:`~phaselabel.datasets.synthetic.benchmark_suite`, generated, scenario-major."""
    return [generate(s, seed=seed, fps=fps) for s, seed, fps in benchmark_suite(seeds=seeds, fps_values=fps_values)]


def continuous_episodes(
    *,
    seeds: Sequence[int] = (0, 1, 2),
    fps_values: Sequence[float] = (15.0, 30.0),
    scenarios: Sequence[str] | None = None,
) -> list[SyntheticEpisode]:
    """Every episode of :func:`~phaselabel.datasets.synthetic.continuous_suite`, generated, scenario-major.

    Args:
        seeds: script seeds.
        fps_values: frame rates, Hz.
        scenarios: only these of :data:`~phaselabel.datasets.synthetic.CONTINUOUS_SCENARIOS` (default: all).
    """
    return [
        generate(s, seed=seed, fps=fps)
        for s, seed, fps in continuous_suite(seeds=seeds, fps_values=fps_values)
        if scenarios is None or s in scenarios
    ]


# ---------------------------------------------------------------------------------------------- segmentation
@dataclass
class SegmentationScore:
    """Scores of one segmenter accumulated over episodes.

    Attributes:
        margins_s: the phase-boundary margins, seconds.
        boundaries: per margin (s), the summed phase-boundary matching counts.
        false_segments: detected arm-activity runs with no true activity nearby (both arms).
        still_minutes: minutes of truly still hand (both arms).
        tremor_false: ``false_segments`` on ``tremor_still`` episodes.
        tremor_minutes: ``still_minutes`` on ``tremor_still`` episodes.
        events_matched: true gripper events matched one-to-one by a detected one.
        events_total: true gripper events.
        iou: per stream (``left``, ``right``, ``base``, ``torso``), each episode's activity IoU.
        seconds: time spent segmenting, seconds (benches; 0 when not measured).
    """

    margins_s: tuple[float, ...] = SuiteConfig().margins_s
    boundaries: dict[float, BoundaryScore] = field(default_factory=dict)
    false_segments: int = 0
    still_minutes: float = 0.0
    tremor_false: int = 0
    tremor_minutes: float = 0.0
    events_matched: int = 0
    events_total: int = 0
    iou: dict[str, list[float]] = field(default_factory=dict)
    seconds: float = 0.0

    def __post_init__(self) -> None:
        for m in self.margins_s:
            self.boundaries.setdefault(m, BoundaryScore(m, 0, 0, 0))

    def add_boundaries(self, pred_s: Sequence[float] | FloatArray, true_s: Sequence[float] | FloatArray) -> None:
        """Add one episode's predicted and true boundaries (seconds) at every margin."""
        for m in self.margins_s:
            self.boundaries[m] = self.boundaries[m] + boundary_score(pred_s, true_s, m)

    def add_events(
        self, pred: Iterable[tuple[str, str, float]], true: Iterable[tuple[str, str, float]], margin_s: float
    ) -> None:
        """Add one episode's gripper events, each ``(arm, kind, t_s)``, matched within ``margin_s`` seconds."""
        got, total = event_recall(pred, true, margin_s)
        self.events_matched += got
        self.events_total += total

    @property
    def false_per_minute(self) -> float:
        """False arm segments per minute of still hand (0 without still time)."""
        return self.false_segments / self.still_minutes if self.still_minutes else 0.0

    @property
    def tremor_false_per_minute(self) -> float:
        """The same on ``tremor_still`` episodes only (0 without any)."""
        return self.tremor_false / self.tremor_minutes if self.tremor_minutes else 0.0

    def mean_iou(self) -> dict[str, float]:
        """Per stream, the mean activity IoU over episodes."""
        return {k: float(np.mean(v)) for k, v in self.iou.items()}


def false_segments(active: BoolArray, truth: BoolArray, fps: float, *, margin_s: float = 0.5) -> tuple[int, float]:
    """Detected runs with no true activity within ``margin_s`` seconds, and minutes of true stillness.

    Args:
        active: (T,) detected activity of one arm.
        truth: (T,) its exact activity.
        fps: frame rate, Hz.
        margin_s: how near a true activity must be for a detected run not to be false, seconds.
    """
    pad = frames(margin_s, fps)
    near = np.convolve(truth.astype(np.int32), np.ones(2 * pad + 1, np.int32), mode="same") > 0
    starts, ends = true_runs(active)
    false = sum(1 for s, e in zip(starts, ends, strict=True) if not near[s:e].any())
    return false, float((~truth).sum()) / fps / 60.0


def score_segmentation(
    items: Iterable[SyntheticEpisode], config: SegmentConfig | None = None, *, suite: SuiteConfig | None = None
) -> SegmentationScore:
    """Segment every episode with ``config`` and score it against its ground truth.

    Ground-truth phases are those of the default segmentation config on the exact activity, whatever
    ``config`` is, so configs are compared against one truth.

    Args:
        items: synthetic episodes with their ground truth (e.g. :func:`suite_episodes`).
        config: the segmentation settings (default :class:`~phaselabel.config.SegmentConfig`).
        suite: margins of the scores.

    Returns:
        The totals; ``seconds`` is the time :func:`~phaselabel.segment.pipeline.segment_episode` took.
    """
    cfg = config or SegmentConfig()
    sc_cfg = suite or SuiteConfig()
    sc = SegmentationScore(margins_s=sc_cfg.margins_s)
    for item in items:
        ep, truth = item.episode, item.truth
        t0 = time.perf_counter()
        seg = segment_episode(ep, cfg)
        sc.seconds += time.perf_counter() - t0
        sc.add_boundaries(phase_boundaries(p.start_s for p in seg.phases), truth_boundaries_s(truth, ep))
        m = truth_masks(truth, ep.timestamps)
        for arm in ARMS:
            f, minutes = false_segments(seg.arm_active[arm], m[arm], ep.fps, margin_s=sc_cfg.false_segment_margin_s)
            sc.false_segments += f
            sc.still_minutes += minutes
            if truth.scenario == "tremor_still":
                sc.tremor_false += f
                sc.tremor_minutes += minutes
            sc.iou.setdefault(arm, []).append(activity_iou(seg.arm_active[arm], m[arm]))
        if seg.base is not None:
            sc.iou.setdefault("base", []).append(activity_iou(seg.base.mask, m["base"]))
        sc.iou.setdefault("torso", []).append(activity_iou(seg.torso.torso_only, m["torso_only"]))
        sc.add_events(
            [(e.arm, e.kind, e.t_s) for e in seg.events],
            [(e.arm, e.kind, e.t_s) for e in truth.events],
            sc_cfg.event_margin_s,
        )
    return sc


# ---------------------------------------------------------------------------------------------- label rows
@dataclass(frozen=True, slots=True)
class RawRow:
    """One phase as a row of one stream, before any merge.

    Attributes:
        start_s: the phase start, seconds.
        end_s: the phase end, seconds.
        kind: the lexicon's class of the phase's answer for the stream.
    """

    start_s: float
    end_s: float
    kind: str


def raw_rows(stream: Stream, phases: Sequence[Phase], answers: Sequence[PhaseAnswer]) -> list[RawRow]:
    """One row per phase with :func:`~phaselabel.aggregate.streams.raw_class` of its answer for ``stream``."""
    return [RawRow(p.start_s, p.end_s, raw_class(stream, p, a)[0]) for p, a in zip(phases, answers, strict=True)]


@dataclass(frozen=True, kw_only=True)
class RowScore:
    """Agreement of a stream's rows with its true rows, summed over episodes.

    Attributes:
        boundaries: row-boundary matching counts (the first row's start left out).
        agree_frames: frames whose row class equals the true class.
        frames: frames scored.
    """

    boundaries: BoundaryScore
    agree_frames: int = 0
    frames: int = 0

    @property
    def accuracy(self) -> float:
        """Share of agreeing frames (the time-weighted class accuracy at a constant frame rate)."""
        return self.agree_frames / self.frames if self.frames else 0.0

    def __add__(self, other: RowScore) -> RowScore:
        return RowScore(
            boundaries=self.boundaries + other.boundaries,
            agree_frames=self.agree_frames + other.agree_frames,
            frames=self.frames + other.frames,
        )


def row_score(rows: Sequence[Any], truth: Sequence[Any], timestamps: FloatArray, *, margin_s: float) -> RowScore:
    """One episode's rows of one stream against the true rows.

    Args:
        rows: predicted rows with ``start_s``, ``end_s`` (seconds) and ``kind``, in time order.
        truth: true rows with ``start_s``, ``end_s`` (seconds) and ``label``, in time order.
        timestamps: (T,) frame times, seconds; every frame counts as ``1/fps`` (synthetic episodes).
        margin_s: row-boundary matching margin, seconds.
    """
    bounds = boundary_score([r.start_s for r in rows][1:], [iv.start_s for iv in truth][1:], margin_s)
    acc = class_accuracy(rows, truth, timestamps)
    n = int(np.asarray(timestamps).shape[0])
    return RowScore(boundaries=bounds, agree_frames=round((acc or 0.0) * n), frames=n)


@dataclass(frozen=True, kw_only=True)
class LabelScores:
    """Row agreement of every way of building the rows, over the suite.

    Attributes:
        margin_s: the row-boundary margin, seconds.
        totals: per ``(mode, stream)``, the summed :class:`RowScore`.
        by_scenario: per ``(scenario, mode, stream)``, the same over that scenario's episodes.
    """

    margin_s: float
    totals: Mapping[tuple[str, str], RowScore]
    by_scenario: Mapping[tuple[str, str, str], RowScore]


def score_labels(
    items: Iterable[SyntheticEpisode],
    *,
    aggregations: Mapping[str, AggregateConfig] | None = None,
    config: LabelConfig | None = None,
    suite: SuiteConfig | None = None,
    backend: Callable[[SyntheticEpisode], Backend] | None = None,
) -> LabelScores:
    """Label every episode with the offline kinematic reasoner and score its rows against the ground truth.

    Each episode runs through :func:`phaselabel.label`; the rows of each named aggregation are those
    of a run with that :class:`~phaselabel.config.AggregateConfig`, and :data:`RAW` names the
    unmerged rows (one per phase, :func:`raw_rows`).

    Args:
        items: synthetic episodes with their ground truth (e.g. :func:`suite_episodes`).
        aggregations: name → aggregation settings (default: ``{"aggregated": config.aggregate}``).
        config: every other setting (default :class:`~phaselabel.config.LabelConfig`).
        suite: the row-boundary margin.
        backend: makes the answering backend of each run of an episode (e.g. a scripted model); None: the
            offline kinematic reasoner.

    Returns:
        Per ``(mode, stream)`` and per ``(scenario, mode, stream)``, the summed scores; the modes are
        :data:`RAW` and the names of ``aggregations``.
    """
    cfg = config or LabelConfig()
    margin_s = (suite or SuiteConfig()).row_margin_s
    aggs = dict(aggregations) if aggregations is not None else {"aggregated": cfg.aggregate}
    if RAW in aggs:
        raise ValueError(f"{RAW!r} names the unmerged rows; give the aggregation another name")
    empty = RowScore(boundaries=BoundaryScore(margin_s, 0, 0, 0))
    totals: dict[tuple[str, str], RowScore] = {}
    by_scenario: dict[tuple[str, str, str], RowScore] = {}
    for item in items:
        ep = item.episode

        def ask(item: SyntheticEpisode = item) -> Backend | None:
            return None if backend is None else backend(item)

        first = label(ep, ask(), config=cfg)
        answers = [p.answer for p in first.reasoning.phases]
        streams = {
            name: first.streams
            if agg == cfg.aggregate
            else label(ep, ask(), config=replace(cfg, aggregate=agg)).streams
            for name, agg in aggs.items()
        }
        truth_rows = truth_stream_labels(item.truth)
        for stream in STREAMS:
            predicted: dict[str, Sequence[Any]] = {
                RAW: raw_rows(stream, first.segmentation.phases, answers),
                **{name: rows[stream] for name, rows in streams.items()},
            }
            for mode, rows in predicted.items():
                score = row_score(rows, truth_rows[stream], ep.timestamps, margin_s=margin_s)
                totals[(mode, stream)] = totals.get((mode, stream), empty) + score
                key = (item.truth.scenario, mode, stream)
                by_scenario[key] = by_scenario.get(key, empty) + score
    return LabelScores(margin_s=margin_s, totals=totals, by_scenario=by_scenario)
