"""Dataset runs as library calls: ``segment`` or ``label`` the selected episodes of one source.

Both go through the one batch runner (:func:`phaselabel.batch.runner.run_batch`): every episode is one
task (:mod:`phaselabel.batch.tasks`), run by an executor (inline, a process pool or Ray), and one bad
episode is recorded in the :class:`~phaselabel.batch.runner.RunSummary` while the run goes on.
To label one in-memory episode without writing anything, use :func:`phaselabel.pipeline.label`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from phaselabel.batch.executors import Executor, InlineExecutor
from phaselabel.batch.runner import DatasetJob, RunSummary, run_batch
from phaselabel.batch.tasks import BackendSpec, BatchTaskConfig, EpisodeResult, SourceSpec
from phaselabel.config import AggregateConfig, FramesConfig, ReasonConfig, SegmentConfig
from phaselabel.datasets.lerobot import LeRobotDataset
from phaselabel.datasets.source import EpisodeSource
from phaselabel.errors import PhaselabelError
from phaselabel.export.lerobot_writeback import write_back
from phaselabel.export.streams import read_streams, rows_from_file
from phaselabel.layout import STREAMS_FILE, episode_dir
from phaselabel.reason.backends.base import Backend
from phaselabel.reason.cache import ResponseCache
from phaselabel.reason.run import ReasonOutcome, ReasonProgress, ReasonTotals

__all__ = ["label_dataset", "segment_dataset", "write_back_labels"]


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

    Returns:
        The run's summary.
    """
    task_config = BatchTaskConfig(stage="segment", segment=config, figures=figures)
    batch = run_batch(
        [_job(source, out_dir, indices)],
        executor=executor or InlineExecutor(),
        config=task_config,
        force=True,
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
    progress: ReasonProgress | None = None,
    on_episode: Callable[[int, bool], None] | None = None,
    executor: Executor | None = None,
    aggregate_config: AggregateConfig | None = None,
) -> RunSummary:
    """segment → reason → aggregate → write, for the selected episodes (SPEC §7 ``label``).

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
        progress: told ``episode_started``/``episode_done`` as each episode finishes (no per-phase reports).
        on_episode: told ``(index, ok)`` as each episode finishes.
        executor: who runs the tasks; default :class:`~phaselabel.batch.executors.LocalExecutor` (a process
            pool sized to the machine).
        aggregate_config: aggregation settings (the gripper-event cut); defaults when None.

    Returns:
        The run's summary (also written as ``run_summary.json``).
    """
    job = _job(source, out_dir, indices)

    def told(result: EpisodeResult) -> None:
        if on_episode is not None:
            on_episode(result.index, result.ok)
        if progress is not None:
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
    if not isinstance(source, LeRobotDataset):
        raise PhaselabelError(f"--write-back needs a LeRobot dataset folder; {source.name!r} is not one")
    streams = {i: rows_from_file(read_streams(episode_dir(out_dir, i) / STREAMS_FILE)) for i in indices}
    name = getattr(source.mapping, "name", None)
    profile = name if name in ("galaxea", "behavior1k") else None
    return write_back(source.root, Path(dest), streams, overwrite=overwrite, profile=profile)
