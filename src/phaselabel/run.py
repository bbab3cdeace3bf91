"""Run a stage over the selected episodes of a source, isolating failures; one episode's whole ``label`` job.

The batch machinery (executors, resume, progress, several datasets) is :mod:`phaselabel.batch`.
"""

from __future__ import annotations

import logging
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from phaselabel import __version__
from phaselabel._shared.atomic import atomic_write_json
from phaselabel.config import AggregateConfig, FramesConfig, ReasonConfig, SegmentConfig
from phaselabel.datasets.source import EpisodeSource
from phaselabel.episode import Episode
from phaselabel.errors import PhaselabelError
from phaselabel.export.phases import write_phases
from phaselabel.layout import episode_dir
from phaselabel.segment.pipeline import Segmentation, segment_episode

if TYPE_CHECKING:
    from phaselabel.aggregate.streams import AggregationReport
    from phaselabel.batch.executors import Executor
    from phaselabel.batch.tasks import BackendSpec, SourceSpec
    from phaselabel.reason.backends.base import Backend
    from phaselabel.reason.cache import ResponseCache
    from phaselabel.reason.limits import RequestLimiter
    from phaselabel.reason.run import ReasonProgress, ReasonTotals

__all__ = [
    "EpisodeLabels",
    "EpisodeOutcome",
    "LabelSummary",
    "RunSummary",
    "episode_dir",
    "label_dataset",
    "label_episode",
    "label_one",
    "segment_dataset",
    "segment_one",
    "write_back_labels",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class EpisodeOutcome:
    """What happened to one episode.

    Attributes:
        index: episode index.
        ok: whether every output was written.
        n_phases: phases written (0 on failure).
        n_events: gripper events found.
        files: files written, relative to the run's output folder.
        error: the error message on failure.
    """

    index: int
    ok: bool
    n_phases: int = 0
    n_events: int = 0
    files: tuple[str, ...] = ()
    error: str | None = None


@dataclass
class RunSummary:
    """Episodes done and failed in one run."""

    source: str
    out_dir: str
    outcomes: list[EpisodeOutcome] = field(default_factory=list)

    @property
    def failed(self) -> list[EpisodeOutcome]:
        """Outcomes of failed episodes."""
        return [o for o in self.outcomes if not o.ok]

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary."""
        done = [o for o in self.outcomes if o.ok]
        return {
            "schema_version": 1,
            "generator": f"phaselabel {__version__}",
            "source": self.source,
            "episodes_done": len(done),
            "episodes_failed": len(self.failed),
            "phases": sum(o.n_phases for o in done),
            "gripper_events": sum(o.n_events for o in done),
            "failures": [{"episode_index": o.index, "error": o.error} for o in self.failed],
            "episodes": [
                {"episode_index": o.index, "ok": o.ok, "phases": o.n_phases, "files": list(o.files)}
                for o in self.outcomes
            ],
        }


def _write_phases(source: EpisodeSource, episode: Episode, seg: Segmentation, folder: Path) -> Path:
    """``folder/phases.json`` with where the episode came from and what its record repaired."""
    extra: dict[str, object] = {
        "source": source.name,
        "episode_source": episode.source,
        "repairs": list(episode.repairs),
    }
    return write_phases(folder / "phases.json", seg, extra=extra)


def segment_one(
    source: EpisodeSource, index: int, out_dir: str | Path, config: SegmentConfig, *, figures: bool = True
) -> tuple[Episode, Segmentation, list[Path]]:
    """Load, segment and write one episode: ``phases.json``, figures and (synthetic) ``truth.json``."""
    episode = source.load(index)
    seg = segment_episode(episode, config)
    folder = episode_dir(out_dir, index)
    written = [_write_phases(source, episode, seg, folder)]
    truth = source.truth(index)
    truth_times = None
    if truth is not None:
        from phaselabel.evaluate.truth import truth_phase_times, truth_phases

        truth_times = truth_phase_times(truth_phases(truth, episode, config), episode)
        written.append(
            atomic_write_json(
                folder / "truth.json",
                {
                    "schema_version": 1,
                    "episode_index": index,
                    "scenario": truth.scenario,
                    "seed": truth.seed,
                    "fps": truth.fps,
                    "phases": [
                        {"start_s": round(s, 6), "end_s": round(e, 6), "label": lab} for s, e, lab in truth_times
                    ],
                    "activity": {k: [list(iv) for iv in v] for k, v in truth.activity.items()},
                    "events": [{"arm": e.arm, "kind": e.kind, "frame": e.frame, "t_s": e.t_s} for e in truth.events],
                    "labels": {
                        k: [
                            {"start_s": iv.start_s, "end_s": iv.end_s, "label": iv.label, "target": iv.target}
                            for iv in v
                        ]
                        for k, v in truth.labels.items()
                    },
                },
            )
        )
    if figures:
        from phaselabel.plots import write_figures

        written += write_figures(seg, folder, reference=episode.reference, truth_phases=truth_times)
    return episode, seg, written


def segment_dataset(
    source: EpisodeSource,
    out_dir: str | Path,
    *,
    indices: Sequence[int],
    config: SegmentConfig | None = None,
    figures: bool = True,
    on_episode: Callable[[EpisodeOutcome], None] | None = None,
) -> RunSummary:
    """Segment the selected episodes; one bad episode is recorded and the run goes on.

    Writes ``DIR/episode_{index:06d}/phases.json`` (and figures) per episode and
    ``DIR/segment_summary.json`` at the end.
    """
    cfg = config or SegmentConfig()
    out = Path(out_dir)
    summary = RunSummary(source=source.name, out_dir=str(out))
    for index in indices:
        try:
            _, seg, written = segment_one(source, index, out, cfg, figures=figures)
            outcome = EpisodeOutcome(
                index=index,
                ok=True,
                n_phases=len(seg.phases),
                n_events=len(seg.events),
                files=tuple(str(p.relative_to(out)) for p in written),
            )
        except PhaselabelError as exc:
            log.error("episode %d failed: %s", index, exc)
            outcome = EpisodeOutcome(index=index, ok=False, error=str(exc))
        except Exception as exc:
            log.error("episode %d failed unexpectedly:\n%s", index, traceback.format_exc())
            outcome = EpisodeOutcome(index=index, ok=False, error=f"{type(exc).__name__}: {exc}")
        summary.outcomes.append(outcome)
        if on_episode is not None:
            on_episode(outcome)
    atomic_write_json(out / "segment_summary.json", summary.to_dict())
    return summary


# ---------------------------------------------------------------------------------------------- label


@dataclass
class LabelSummary:
    """What one ``label`` run did for one dataset: reasoning totals plus the aggregation counts.

    Only counts, episode indices and failures are kept (no per-episode documents), so the summary of a
    10,000-episode run stays small.

    Attributes:
        source: the dataset's name.
        out_dir: the output folder.
        skipped: episodes whose ``streams.json`` already existed (not redone without ``force``).
        done: episodes labelled in this run.
        failed: ``(episode index, error)`` of every episode that failed, at any stage.
        phases: phases of the episodes labelled in this run.
        rows: rows written per stream.
        rules: aggregation rule -> number of applications.
        unknown_verbs: verb -> number of arm answers whose verb the lexicon does not know.
        reasoning: the reasoning stage's totals (calls, cache hits, tokens, cost), when it ran.
        wall_s: wall time of the run, seconds.
    """

    source: str
    out_dir: str
    skipped: list[int] = field(default_factory=list)
    done: list[int] = field(default_factory=list)
    failed: list[tuple[int, str]] = field(default_factory=list)
    phases: int = 0
    rows: dict[str, int] = field(default_factory=lambda: {"base": 0, "left": 0, "right": 0})
    rules: dict[str, int] = field(default_factory=dict)
    unknown_verbs: dict[str, int] = field(default_factory=dict)
    reasoning: dict[str, object] | None = None
    wall_s: float = 0.0

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary (``run_summary.json``)."""
        return {
            "schema_version": 1,
            "generator": f"phaselabel {__version__}",
            "source": self.source,
            "episodes_done": len(self.done),
            "episodes_skipped": len(self.skipped),
            "episodes_failed": len(self.failed),
            "phases": self.phases,
            "rows": self.rows,
            "repairs": {k: v for k, v in sorted(self.rules.items()) if k.startswith("R")},
            "rules": dict(sorted(self.rules.items())),
            "unknown_verbs": dict(sorted(self.unknown_verbs.items())),
            "failures": [{"episode_index": i, "error": e} for i, e in sorted(self.failed)],
            "reasoning": self.reasoning,
            "wall_s": round(self.wall_s, 3),
        }


def _streams_done(folder: Path) -> bool:
    from phaselabel.export.streams import read_streams

    try:
        read_streams(folder / "streams.json")
    except PhaselabelError:
        return False
    return True


@dataclass(frozen=True)
class EpisodeLabels:
    """What :func:`label_one` wrote for one episode.

    Attributes:
        files: the files written.
        phases: phases referenced by the streams.
        events: gripper events of the segmentation.
        rows: rows per stream.
        report: the aggregation's rule and unknown-verb counts.
        reasoning: the reasoning stage's counts (calls, cache hits, tokens) of this episode.
    """

    files: list[Path]
    phases: int
    events: int
    rows: dict[str, int]
    report: AggregationReport
    reasoning: ReasonTotals


def _aggregate_and_write(
    episode: Episode, seg: Segmentation, folder: Path, *, figures: bool, aggregate_config: AggregateConfig | None = None
) -> tuple[list[Path], AggregationReport, dict[str, int], int]:
    """Aggregate ``folder/reasoning.json`` with the phases; write ``streams.json``, ``labels.eaf``, figures."""
    from phaselabel.aggregate.streams import aggregate
    from phaselabel.export.eaf import write_eaf
    from phaselabel.export.reasoning import read_reasoning
    from phaselabel.export.streams import write_streams

    reasoning = read_reasoning(folder / "reasoning.json")
    if len(reasoning.phases) != len(seg.phases):
        raise PhaselabelError(
            f"{folder / 'reasoning.json'} has {len(reasoning.phases)} phases but the segmentation has "
            f"{len(seg.phases)}; rerun with --force"
        )
    result = aggregate(
        seg.phases,
        [p.answer for p in reasoning.phases],
        [p.provenance for p in reasoning.phases],
        seg.events,
        timestamps=episode.timestamps,
        fps=episode.fps,
        config=aggregate_config,
    )
    extra = {
        "backend": reasoning.backend,
        "model": reasoning.model,
        "visual": reasoning.visual,
        "aggregate_config": (aggregate_config or AggregateConfig()).to_dict(),
    }
    # streams.json marks the episode done, so it is written last: a run killed before it redoes the episode
    written = [write_eaf(folder / "labels.eaf", result.streams, phases=seg.phases, references=episode.reference)]
    if figures:
        from phaselabel import plots

        written += plots.write_figures(seg, folder, reference=episode.reference)
        written.append(
            plots.plot_streams(
                seg.phases,
                [p.answer for p in reasoning.phases],
                result.streams,
                folder / "streams.png",
                reference=episode.reference,
                title=f"Episode {episode.episode_id}: phases and label streams",
            )
        )
    written.append(
        write_streams(
            folder / "streams.json",
            episode.episode_index,
            episode.episode_id,
            episode.fps,
            episode.n_frames,
            result.streams,
            extra=extra,
        )
    )
    rows = {stream: len(r) for stream, r in result.streams.items()}
    n_phases = len({pid for r in result.streams.values() for row in r for pid in row.phase_ids})
    return written, result.report, rows, n_phases


def label_episode(
    source: EpisodeSource,
    index: int,
    out_dir: str | Path,
    config: SegmentConfig,
    *,
    figures: bool = True,
    aggregate_config: AggregateConfig | None = None,
) -> tuple[list[Path], AggregationReport]:
    """Aggregate one reasoned episode: ``streams.json``, ``labels.eaf`` and the streams figure.

    Reads the episode's ``reasoning.json`` (written by the reasoning stage) and segments the
    episode again (deterministic and fast) to get its phases and gripper events.

    Returns:
        The files written and the :class:`~phaselabel.aggregate.streams.AggregationReport`.

    Raises:
        PhaselabelError: ``reasoning.json`` is missing or does not match the phases.
    """
    episode = source.load(index)
    try:
        seg = segment_episode(episode, config)
        written, report, _, _ = _aggregate_and_write(
            episode, seg, episode_dir(out_dir, index), figures=figures, aggregate_config=aggregate_config
        )
        return written, report
    finally:
        episode.close()


def label_one(
    source: EpisodeSource,
    index: int,
    out_dir: str | Path,
    *,
    backend: Backend,
    limiter: RequestLimiter,
    reason_config: ReasonConfig | None = None,
    frames: FramesConfig | None = None,
    config: SegmentConfig | None = None,
    cache: ResponseCache | None = None,
    figures: bool = True,
    aggregate_config: AggregateConfig | None = None,
    on_stage: Callable[[str, int], None] | None = None,
) -> EpisodeLabels:
    """One episode's whole ``label`` job: load → segment → reason → aggregate → write (SPEC §7).

    Runs in whichever process calls it (a batch worker, or the caller itself); it holds one episode's
    signals and the frames of the phase being reasoned, and releases them when it returns. Every file is
    written atomically; ``streams.json`` is written after ``phases.json`` and ``reasoning.json``, so its
    presence marks the episode done.

    Args:
        source: the dataset.
        index: the episode index.
        out_dir: the output folder (``DIR/episode_{index:06d}/`` is written).
        backend: who answers.
        limiter: in-flight and rate limits of VL requests (shared across workers by the batch executors).
        reason_config: generation, reliability and limit settings.
        frames: time points and image size.
        config: segmentation settings.
        cache: the response cache, or None.
        figures: also write ``phases.png`` and ``streams.png``.
        aggregate_config: aggregation settings (the gripper-event cut); defaults when None.
        on_stage: told ``("segment", phases)`` once segmented, ``("phase", 1)`` as each phase is
            reasoned and ``("aggregate", rows)`` once the streams are written (progress display).

    Returns:
        The files written and the episode's counts.

    Raises:
        PhaselabelError: bad episode data, or a request cannot be built.
    """
    from phaselabel.export.reasoning import write_reasoning
    from phaselabel.reason.run import ReasonTotals, reason_episode

    cfg = config or SegmentConfig()
    folder = episode_dir(out_dir, index)
    # a redone episode is not done until its new streams.json is written (the last file)
    (folder / "streams.json").unlink(missing_ok=True)
    episode = source.load(index)
    try:
        seg = segment_episode(episode, cfg)
        written = [_write_phases(source, episode, seg, folder)]
        if on_stage is not None:
            on_stage("segment", len(seg.phases))
        result = reason_episode(
            episode,
            seg,
            backend,
            config=reason_config or ReasonConfig(),
            frames=frames or FramesConfig(),
            cache=cache,
            limiter=limiter,
            on_phase=None if on_stage is None else (lambda _record: on_stage("phase", 1)),
        )
        written.append(write_reasoning(folder / "reasoning.json", result, extra={"source": source.name}))
        files, report, rows, n_phases = _aggregate_and_write(
            episode, seg, folder, figures=figures, aggregate_config=aggregate_config
        )
        if on_stage is not None:
            on_stage("aggregate", sum(rows.values()))
        return EpisodeLabels(
            files=written + files,
            phases=n_phases,
            events=len(seg.events),
            rows=rows,
            report=report,
            reasoning=ReasonTotals.of(result.phases),
        )
    finally:
        episode.close()


def label_dataset(
    source: EpisodeSource | SourceSpec,
    out_dir: str | Path,
    *,
    indices: Sequence[int],
    backend: Backend | BackendSpec,
    reason_config: ReasonConfig | None = None,
    frames: FramesConfig | None = None,
    config: SegmentConfig | None = None,
    cache: ResponseCache | str | Path | None = None,
    force: bool = False,
    figures: bool = True,
    progress: ReasonProgress | None = None,
    on_episode: Callable[[int, bool], None] | None = None,
    executor: Executor | None = None,
    aggregate_config: AggregateConfig | None = None,
) -> LabelSummary:
    """segment → reason → aggregate → write, for the selected episodes (SPEC §7 ``label``).

    Each episode is one task (:func:`label_one`) run by ``executor``; episodes whose ``streams.json``
    exists are skipped unless ``force`` (so a crashed run resumes), and paid reasoning calls are never
    repeated either way when a cache is given. One bad episode is recorded and the run goes on. Writes per
    episode ``phases.json``, ``reasoning.json``, ``streams.json``, ``labels.eaf`` (and figures), and for the
    dataset ``labels.jsonl``, ``labels.csv``, ``manifest.json`` and ``run_summary.json``.

    Args:
        source: the dataset, or a :class:`~phaselabel.batch.tasks.SourceSpec` naming it (worker processes
            reopen it; a source object is pickled to them).
        out_dir: the output folder; a local path, or an fsspec URL (``file://``, ``s3://``, …).
        indices: the selected episodes.
        backend: who answers; a :class:`~phaselabel.batch.tasks.BackendSpec` is built in each worker, a
            backend object must be picklable (the offline reasoner is).
        reason_config: generation, reliability, limits (global over all workers) and prices.
        frames: time points and image size.
        config: segmentation settings.
        cache: the response cache (or its path): every worker opens the same SQLite file.
        force: redo finished episodes.
        figures: write figures.
        progress: told ``episode_started``/``episode_done`` as each episode finishes (no per-phase reports).
        on_episode: told ``(index, ok)`` as each episode finishes.
        executor: who runs the tasks; default :class:`~phaselabel.batch.executors.LocalExecutor` (a process
            pool sized to the machine).
        aggregate_config: aggregation settings (the gripper-event cut); defaults when None.

    Returns:
        The run's summary (also written as ``run_summary.json``).
    """
    from phaselabel.batch.runner import DatasetJob, run_batch
    from phaselabel.batch.tasks import BatchTaskConfig, EpisodeResult, SourceSpec

    spec = source if isinstance(source, SourceSpec) else SourceSpec(source=source)
    job = DatasetJob(name=spec.name, source=spec, out_dir=str(out_dir), indices=tuple(indices))

    def told(result: EpisodeResult) -> None:
        if on_episode is not None:
            on_episode(result.index, result.ok)
        if progress is not None:
            from phaselabel.reason.run import ReasonOutcome, ReasonTotals

            progress.episode_started(result.index, result.phases)
            progress.episode_done(
                ReasonOutcome(
                    index=result.index, ok=result.ok, totals=result.reasoning or ReasonTotals(), error=result.error
                )
            )

    task_config = BatchTaskConfig(
        backend=backend,
        reason=reason_config,
        frames=frames,
        segment=config,
        cache_path=None if cache is None else str(getattr(cache, "path", cache)),
        figures=figures,
        aggregate=aggregate_config,
    )
    batch = run_batch([job], executor=executor, config=task_config, force=force, on_result=told)
    return batch.datasets[0]


def write_back_labels(
    source: EpisodeSource, out_dir: str | Path, dest: str | Path, *, indices: Sequence[int], overwrite: bool = False
) -> Path:
    """Write a copy of a LeRobot ``source`` with the labelled episodes' streams as subtask annotations.

    Raises:
        PhaselabelError: the source is not a LeRobot folder, or an episode has no ``streams.json``.
    """
    from phaselabel.datasets.lerobot import LeRobotDataset
    from phaselabel.export.lerobot_writeback import write_back
    from phaselabel.export.streams import read_streams, rows_from_file

    if not isinstance(source, LeRobotDataset):
        raise PhaselabelError(f"--write-back needs a LeRobot dataset folder; {source.name!r} is not one")
    streams = {i: rows_from_file(read_streams(episode_dir(out_dir, i) / "streams.json")) for i in indices}
    name = getattr(source.mapping, "name", None)
    profile = name if name in ("galaxea", "behavior1k") else None
    return write_back(source.root, Path(dest), streams, overwrite=overwrite, profile=profile)
