"""Dataset runs as library calls: ``segment`` or ``label`` the selected episodes of one source.

Both go through the one batch runner (:func:`phaselabel.batch.runner.run_batch`): every episode is one
task (:mod:`phaselabel.batch.tasks`), run by an executor (inline, a process pool or Ray), and one bad
episode is recorded in the :class:`~phaselabel.batch.runner.RunSummary` while the run goes on.
To label one in-memory episode without writing anything, use :func:`phaselabel.pipeline.label`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

from phaselabel.batch.executors import Executor, InlineExecutor, ThreadExecutor
from phaselabel.batch.runner import DatasetJob, RunSummary, run_batch
from phaselabel.batch.tasks import BackendSpec, BatchTaskConfig, EpisodeResult, SourceSpec, StageSink
from phaselabel.config import AggregateConfig, FramesConfig, ReasonConfig, SegmentConfig
from phaselabel.datasets.base import EpisodeSource
from phaselabel.datasets.lerobot import LeRobotDataset
from phaselabel.errors import PhaselabelError
from phaselabel.evaluate.stability import StabilityConfig, StabilityReport, stability_from_dir
from phaselabel.export.lerobot_writeback import Version, write_back
from phaselabel.export.streams import read_streams, rows_from_file
from phaselabel.layout import STREAMS_FILE, episode_dir
from phaselabel.reason.backends.base import Backend
from phaselabel.reason.cache import ResponseCache

__all__ = ["label_dataset", "reason_dataset", "run_stability", "segment_dataset", "write_back_labels"]


def _job(source: EpisodeSource | SourceSpec, out_dir: str | Path, indices: Sequence[int]) -> DatasetJob:
    spec = source if isinstance(source, SourceSpec) else SourceSpec(source=source)
    return DatasetJob(name=spec.name, source=spec, out_dir=str(out_dir), indices=tuple(indices))


def segment_dataset(
    source: EpisodeSource | SourceSpec,
    out_dir: str | Path,
    *,
    indices: Sequence[int],
    config: SegmentConfig | None = None,
    figures: bool = True,
    on_episode: Callable[[EpisodeResult], None] | None = None,
    executor: Executor | None = None,
    force: bool = True,
) -> RunSummary:
    """Segment the selected episodes; one bad episode is recorded and the run goes on.

    Writes ``DIR/episode_{index:06d}/phases.json`` (with figures, and ``truth.json`` for synthetic
    episodes) per episode, and ``DIR/manifest.json`` and ``DIR/run_summary.json`` for the run.

    Args:
        source: the dataset, or a spec naming it (worker processes reopen it).
        out_dir: the output folder (a path or an fsspec URL).
        indices: the selected episodes.
        config: segmentation settings; defaults when None.
        figures: write the segmentation figures.
        on_episode: told each episode's result as it finishes.
        executor: who runs the tasks; default in this process, one episode after the other
            (segmentation takes milliseconds per episode).
        force: redo every episode (default); False skips the episodes whose ``phases.json`` was made
            with the same settings (they are listed as skipped in the summary).

    Returns:
        The run's summary.
    """
    task_config = BatchTaskConfig(stage="segment", segment=config, figures=figures)
    batch = run_batch(
        [_job(source, out_dir, indices)],
        executor=executor or InlineExecutor(),
        config=task_config,
        force=force,
        on_result=on_episode,
    )
    return batch.datasets[0]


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
    on_episode: Callable[[EpisodeResult], None] | None = None,
    on_stage: StageSink | None = None,
    executor: Executor | None = None,
    aggregate_config: AggregateConfig | None = None,
) -> RunSummary:
    """segment → reason → aggregate → write, for the selected episodes (design §7 ``label``).

    Each episode is one task (:func:`phaselabel.pipeline.label`, then its files) run by ``executor``;
    episodes whose ``streams.json`` exists are skipped unless ``force`` (so a crashed run resumes), and
    paid reasoning calls are never repeated either way when a cache is given. One bad episode is recorded
    and the run goes on. Writes per episode ``phases.json``, ``reasoning.json``, ``streams.json``,
    ``labels.eaf`` (and figures), and for the dataset ``labels.jsonl``, ``labels.csv``, ``manifest.json``
    and ``run_summary.json``.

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
        on_episode: told each episode's result as it finishes.
        on_stage: told the progress inside episodes (segmented, each phase reasoned, aggregated).
        executor: who runs the tasks; default :class:`~phaselabel.batch.executors.LocalExecutor` (a process
            pool sized to the machine).
        aggregate_config: aggregation settings (the gripper-event cut); defaults when None.

    Returns:
        The run's summary (also written as ``run_summary.json``).
    """
    job = _job(source, out_dir, indices)
    task_config = BatchTaskConfig(
        backend=backend,
        reason=reason_config,
        frames=frames,
        segment=config,
        cache_path=_cache_path(cache),
        figures=figures,
        aggregate=aggregate_config,
    )
    batch = run_batch(
        [job], executor=executor, config=task_config, force=force, on_result=on_episode, on_stage=on_stage
    )
    return batch.datasets[0]


def reason_dataset(
    source: EpisodeSource | SourceSpec,
    out_dir: str | Path,
    *,
    indices: Sequence[int],
    backend: Backend | BackendSpec,
    config: ReasonConfig | None = None,
    frames: FramesConfig | None = None,
    seg_config: SegmentConfig | None = None,
    cache: ResponseCache | str | Path | None = None,
    repeat: int = 0,
    executor: Executor | None = None,
    on_episode: Callable[[EpisodeResult], None] | None = None,
    on_stage: StageSink | None = None,
) -> RunSummary:
    """Segment and reason the selected episodes (the ``reason`` stage); one bad episode never stops the run.

    Per episode: load, segment, write ``phases.json`` when missing (or when it no longer matches),
    reason every phase in order, write ``reasoning.json`` (``reasoning_repeat{K}.json`` for a repeat
    index K > 0). At the end ``DIR/reason_summary.json`` (``reason_summary_repeat{K}.json``).

    Args:
        source: the dataset, or a spec naming it.
        out_dir: the output folder (``DIR/episode_{index:06d}/``).
        indices: the episodes.
        backend: who answers (shared by the threads of the default executor, so it must be thread-safe;
            both built-in backends are).
        config: generation, reliability, limits and prices.
        frames: time points and image size.
        seg_config: segmentation settings.
        cache: the response cache (or its path), or None to ask every time.
        repeat: the repeat index of every request (part of the cache key: a new index asks again).
        executor: who runs the tasks; default :class:`~phaselabel.batch.executors.ThreadExecutor` (model
            calls wait on I/O; twice ``max_in_flight`` episodes at once).
        on_episode: told each episode's result as it finishes.
        on_stage: told the progress inside episodes (segmented, each phase reasoned).

    Returns:
        The run's summary (also written as ``reason_summary.json``).
    """
    task_config = BatchTaskConfig(
        stage="reason",
        backend=backend,
        reason=config,
        frames=frames,
        segment=seg_config,
        cache_path=_cache_path(cache),
        repeat=repeat,
    )
    batch = run_batch(
        [_job(source, out_dir, indices)],
        executor=executor or ThreadExecutor(),
        config=task_config,
        force=True,
        on_result=on_episode,
        on_stage=on_stage,
    )
    return batch.datasets[0]


def run_stability(
    source: EpisodeSource | SourceSpec,
    out_dir: str | Path,
    *,
    indices: Sequence[int],
    backend: Backend | BackendSpec,
    config: StabilityConfig | None = None,
    reason_config: ReasonConfig | None = None,
    frames: FramesConfig | None = None,
    seg_config: SegmentConfig | None = None,
    cache: ResponseCache | str | Path | None = None,
    executor: Executor | None = None,
    on_stage: StageSink | None = None,
) -> tuple[StabilityReport, list[RunSummary]]:
    """Reason the selected episodes R times with identical inputs (repeat indices 1..R), then count agreement.

    Every repeat is one ``reason`` run (existing ``reasoning_repeat{K}.json`` files are overwritten); only
    the response cache may answer, and only a request identical to one already asked with the same repeat.

    Args:
        source: the dataset.
        out_dir: output folder (``episode_XXXXXX/reasoning_repeat{K}.json`` per repeat).
        indices: the episodes.
        backend: who answers.
        config: repeats and the base-target rule.
        reason_config: generation, limits, prices.
        frames: time points and image size.
        seg_config: segmentation settings (the same for every repeat).
        cache: the response cache (or its path), or None.
        executor: who runs each repeat's tasks (default: threads, see :func:`reason_dataset`).
        on_stage: told the progress inside episodes.

    Returns:
        The agreement counts and each repeat's summary.
    """
    cfg = config or StabilityConfig()
    summaries = [
        reason_dataset(
            source,
            out_dir,
            indices=indices,
            backend=backend,
            config=reason_config,
            frames=frames,
            seg_config=seg_config,
            cache=cache,
            repeat=k,
            executor=executor,
            on_stage=on_stage,
        )
        for k in cfg.repeat_indices
    ]
    failed_runs = {
        i: f"repeat {k}: {e}" for k, s in zip(cfg.repeat_indices, summaries, strict=True) for i, e in s.failed
    }
    report = stability_from_dir(out_dir, indices=[i for i in indices if i not in failed_runs], config=cfg)
    return replace(report, failed={**failed_runs, **report.failed}), summaries


def _cache_path(cache: ResponseCache | str | Path | None) -> str | None:
    """The path every worker opens the response cache at."""
    if cache is None:
        return None
    return str(cache.path if isinstance(cache, ResponseCache) else cache)


def write_back_labels(
    source: EpisodeSource,
    out_dir: str | Path,
    dest: str | Path,
    *,
    indices: Sequence[int],
    overwrite: bool = False,
    version: Version | None = None,
    link_videos: bool = False,
) -> Path:
    """Write a copy of a LeRobot ``source`` with the labelled episodes' streams as subtask annotations.

    See :func:`phaselabel.export.lerobot_writeback.write_back` for the layout, ``version`` (``"v3.0"``
    converts a v2.1 copy with LeRobot's own converter) and ``link_videos`` (hard links instead of copies).

    Raises:
        PhaselabelError: the source is not a LeRobot folder, an episode has no ``streams.json``, ``dest``
            exists and may not be replaced, or the conversion needs ``lerobot``, which is not installed.
    """
    if not isinstance(source, LeRobotDataset):
        raise PhaselabelError(f"--write-back needs a LeRobot dataset folder; {source.name!r} is not one")
    streams = {i: rows_from_file(read_streams(episode_dir(out_dir, i) / STREAMS_FILE)) for i in indices}
    name = getattr(source.mapping, "name", None)
    profile = name if name in ("galaxea", "behavior1k") else None
    return write_back(
        source.root,
        Path(dest),
        streams,
        overwrite=overwrite,
        profile=profile,
        version=version,
        link_videos=link_videos,
    )
