"""A batch run: plan (what is done, what is left), a manifest, the executor's results, summaries and tables.

The parent process keeps only counts, episode indices and failures; every per-episode document
stays on disk, and the dataset tables (``labels.jsonl``, ``labels.csv``) are written episode by
episode from the ``streams.json`` files, so the run's memory does not grow with the number of episodes.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

from phaselabel._version import __version__
from phaselabel.batch.executors import Executor, LocalExecutor
from phaselabel.batch.store import OutputStore
from phaselabel.batch.tables import TableSpool, write_tables
from phaselabel.batch.tasks import (
    BatchTaskConfig,
    DatasetTarget,
    EpisodeResult,
    EpisodeTask,
    RunContext,
    SourceSpec,
    StageSink,
)
from phaselabel.config import SegmentConfig
from phaselabel.errors import ConfigError
from phaselabel.layout import MANIFEST_FILE, RUN_SUMMARY_FILE, summary_file_name
from phaselabel.reason.inventory import INVENTORY_SOURCES
from phaselabel.reason.run import ReasonTotals

__all__ = ["BatchSummary", "DatasetJob", "DatasetPlan", "RunSummary", "plan_run", "run_batch"]


@dataclass
class RunSummary:
    """What one run did for one dataset, whatever its stage (``run_summary.json``).

    Only counts, episode indices and failures are kept (no per-episode documents), so the summary of a
    10,000-episode run stays small.

    Attributes:
        source: the dataset's name.
        out_dir: the output folder.
        stage: ``segment``, ``reason`` or ``label``.
        skipped: episodes already finished (not redone without ``force``; ``label`` only).
        done: episodes finished in this run.
        failed: ``(episode index, error)`` of every episode that failed, at any stage.
        phases: phases of the episodes finished in this run.
        events: gripper events of the episodes finished in this run.
        rows: rows written per stream (``label``).
        rules: aggregation rule -> number of applications (``label``).
        unknown_verbs: verb -> number of arm answers whose verb the lexicon does not know (``label``).
        consistency: contradictions across the streams (design §4.1) by the rule that repaired them, and
            ``flag:NAME`` for those left on rows for review (``label``).
        fallbacks: episode -> the phases whose model answer failed, so the offline answer stands in.
        reasoning: the reasoning stage's totals (calls, cache hits, tokens, cost), when it ran.
        inventory_sources: episodes finished in this run by where their object inventory came from, every
            source listed (``dataset``, ``model``, ``task-text``, ``none``), when the reasoning stage ran.
        wall_s: wall time of the run, seconds.
    """

    source: str
    out_dir: str
    stage: str = "label"
    skipped: list[int] = field(default_factory=list)
    done: list[int] = field(default_factory=list)
    failed: list[tuple[int, str]] = field(default_factory=list)
    phases: int = 0
    events: int = 0
    rows: dict[str, int] = field(default_factory=lambda: {"base": 0, "left": 0, "right": 0})
    rules: dict[str, int] = field(default_factory=dict)
    unknown_verbs: dict[str, int] = field(default_factory=dict)
    consistency: dict[str, int] = field(default_factory=dict)
    fallbacks: dict[int, list[int]] = field(default_factory=dict)
    reasoning: dict[str, object] | None = None
    inventory_sources: dict[str, int] | None = None
    wall_s: float = 0.0

    @property
    def n_fallback_phases(self) -> int:
        """Phases, over every episode, whose model answer failed."""
        return sum(len(v) for v in self.fallbacks.values())

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary (``run_summary.json``)."""
        return {
            "schema_version": 1,
            "generator": f"phaselabel {__version__}",
            "source": self.source,
            "stage": self.stage,
            "episodes_done": len(self.done),
            "episodes_skipped": len(self.skipped),
            "episodes_failed": len(self.failed),
            "phases": self.phases,
            "gripper_events": self.events,
            "rows": self.rows,
            "repairs": {k: v for k, v in sorted(self.rules.items()) if k.startswith("R")},
            "rules": dict(sorted(self.rules.items())),
            "unknown_verbs": dict(sorted(self.unknown_verbs.items())),
            "consistency": {
                "repaired": {k: v for k, v in sorted(self.consistency.items()) if not k.startswith("flag:")},
                "flagged": {k[5:]: v for k, v in sorted(self.consistency.items()) if k.startswith("flag:")},
            },
            "failures": [{"episode_index": i, "error": e} for i, e in sorted(self.failed)],
            "fallback_phases": self.n_fallback_phases,
            "fallbacks": [{"episode_index": i, "phases": self.fallbacks[i]} for i in sorted(self.fallbacks)],
            "reasoning": self.reasoning,
            "inventory_sources": self.inventory_sources,
            "wall_s": round(self.wall_s, 3),
        }


@dataclass(frozen=True, kw_only=True)
class DatasetJob:
    """One dataset of a run.

    Attributes:
        name: its name in the manifest and summaries (e.g. its folder relative to a datasets root).
        source: how workers open it.
        out_dir: its output folder (a path or an fsspec URL).
        indices: the selected episodes.
    """

    name: str
    source: SourceSpec
    out_dir: str
    indices: tuple[int, ...]


@dataclass(frozen=True, kw_only=True)
class DatasetPlan:
    """What a run will do for one dataset.

    Attributes:
        job: the dataset.
        done: selected episodes already finished (skipped).
        todo: selected episodes to run, in index order.
    """

    job: DatasetJob
    done: tuple[int, ...]
    todo: tuple[int, ...]

    def to_dict(self) -> dict[str, object]:
        """A manifest entry."""
        return {
            "name": self.job.name,
            "source": self.job.source.name,
            "out_dir": self.job.out_dir,
            "episodes_selected": len(self.job.indices),
            "episodes_done": len(self.done),
            "episodes_to_do": len(self.todo),
        }


def plan_run(
    jobs: Sequence[DatasetJob],
    *,
    force: bool = False,
    stage: str = "label",
    allow_fallback: bool = False,
    segment_config: SegmentConfig | None = None,
) -> list[DatasetPlan]:
    """Read each dataset's finished episodes from its output folder and list what is left.

    ``label``: an episode is finished when its ``streams.json`` is valid and none of its phases fell back to
    the offline answer (unless ``allow_fallback``). ``segment``: when its ``phases.json`` is valid and was
    made with ``segment_config`` (other settings redo it). With ``force`` nothing is finished. The
    ``reason`` stage always redoes every episode (model answers come from the cache).
    """
    plans = []
    for job in jobs:
        store = OutputStore(job.out_dir)
        if force or stage == "reason":
            done: set[int] = set()
        elif stage == "segment":
            done = store.segmented(job.indices, segment_config=(segment_config or SegmentConfig()).to_dict())
        else:
            done = store.done(job.indices, allow_fallback=allow_fallback)
        plans.append(
            DatasetPlan(
                job=job,
                done=tuple(i for i in job.indices if i in done),
                todo=tuple(i for i in job.indices if i not in done),
            )
        )
    return plans


@dataclass
class BatchSummary:
    """A whole run over one or more datasets.

    Attributes:
        out_dir: the run's root output folder.
        datasets: one summary per dataset, in the order given.
        names: the datasets' names.
        wall_s: wall time, seconds.
        retried: episodes that were started more than once (a worker died under them).
    """

    out_dir: str
    datasets: list[RunSummary] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    retried: int = 0

    @property
    def failed(self) -> list[tuple[str, int, str]]:
        """``(dataset, episode index, error)`` of every failed episode."""
        return [(n, i, e) for n, s in zip(self.names, self.datasets, strict=True) for i, e in sorted(s.failed)]

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary of the run (the root ``run_summary.json`` of a several-dataset run)."""
        done = sum(len(s.done) for s in self.datasets)
        wall = max(self.wall_s, 1e-9)
        return {
            "schema_version": 1,
            "generator": f"phaselabel {__version__}",
            "datasets": [
                {
                    "name": n,
                    "out_dir": s.out_dir,
                    "episodes_done": len(s.done),
                    "episodes_skipped": len(s.skipped),
                    "episodes_failed": len(s.failed),
                    "phases": s.phases,
                    "rows": s.rows,
                }
                for n, s in zip(self.names, self.datasets, strict=True)
            ],
            "episodes_done": done,
            "episodes_skipped": sum(len(s.skipped) for s in self.datasets),
            "episodes_failed": sum(len(s.failed) for s in self.datasets),
            "episodes_retried": self.retried,
            "episodes_per_s": round(done / wall, 4),
            "wall_s": round(self.wall_s, 3),
            "failures": [{"dataset": n, "episode_index": i, "error": e} for n, i, e in self.failed],
        }


def _add_counts(into: dict[str, int], more: Mapping[str, int]) -> None:
    for key, n in more.items():
        into[key] = into.get(key, 0) + n


class _Tally:
    """Per-dataset counts folded from results as they arrive."""

    def __init__(self, summary: RunSummary) -> None:
        self.summary = summary
        self.totals: ReasonTotals | None = None  # None until an episode reports reasoning
        self.answered_by: tuple[str, str, bool] | None = None

    def add(self, result: EpisodeResult) -> None:
        s = self.summary
        if not result.ok:
            s.failed.append((result.index, result.error or "failed"))
            return
        s.done.append(result.index)
        if result.fallback_phases:
            s.fallbacks[result.index] = list(result.fallback_phases)
        s.phases += result.phases
        s.events += result.events
        _add_counts(s.rows, result.rows)
        _add_counts(s.rules, result.rules)
        _add_counts(s.unknown_verbs, result.unknown_verbs)
        _add_counts(s.consistency, result.consistency)
        if result.reasoning is not None:
            self.totals = (self.totals or ReasonTotals()) + result.reasoning
        if result.answered_by is not None:
            self.answered_by = result.answered_by

    def inventory_sources(self) -> dict[str, int] | None:
        if self.totals is None:
            return None
        return {source: self.totals.inventory_sources.get(source, 0) for source in INVENTORY_SOURCES}

    def reasoning(self, config: BatchTaskConfig) -> dict[str, object] | None:
        if self.totals is None:
            return None
        rc = config.reason_config
        name, model, visual = self.answered_by or ("", "", False)
        totals = self.totals.to_dict()
        del totals["inventory_sources"]  # the summary's own top-level entry (see inventory_sources)
        return {
            "backend": name,
            "model": model,
            "visual": visual,
            "repeat": config.repeat,
            **totals,
            "vl_calls": self.totals.requests if visual else 0,
            "price_in_per_mtok": rc.price_in_per_mtok,
            "price_out_per_mtok": rc.price_out_per_mtok,
            "estimated_cost": round(self.totals.cost(rc), 6),
            "max_in_flight": rc.max_in_flight,
            "requests_per_minute": rc.requests_per_minute,
        }


def _tasks(plans: Sequence[DatasetPlan]) -> Iterator[EpisodeTask]:
    for d, plan in enumerate(plans):
        for index in plan.todo:
            yield EpisodeTask(d, index)


def run_batch(
    jobs: Sequence[DatasetJob],
    *,
    config: BatchTaskConfig,
    executor: Executor | None = None,
    force: bool = False,
    allow_fallback: bool = False,
    out_dir: str | None = None,
    on_plan: Callable[[Sequence[DatasetPlan]], None] | None = None,
    on_result: Callable[[EpisodeResult], None] | None = None,
    on_stage: StageSink | None = None,
) -> BatchSummary:
    """Run every selected episode of ``jobs`` that is not done yet; one bad episode never stops the run.

    Writes ``manifest.json`` (what will be processed) before the first task, then per dataset
    ``run_summary.json`` (and for ``label`` the tables) when the tasks are done; with several datasets
    also a root ``run_summary.json`` with the per-dataset summary.

    Args:
        jobs: the datasets.
        config: what each task does.
        executor: who runs the tasks (default :class:`~phaselabel.batch.executors.LocalExecutor`).
        force: redo finished episodes.
        allow_fallback: count an episode as finished even when some of its phases fell back to the offline
            answer (by default a rerun asks the model again for them).
        out_dir: the run's root folder (manifest, root summary); default the only job's output folder.
        on_plan: told the plans once, before any task runs.
        on_result: told each episode's result as it arrives (in completion order).
        on_stage: told the stage progress inside episodes as it happens (segmented, each phase
            reasoned, aggregated; not with Ray).

    Returns:
        The run's summary.

    Raises:
        ConfigError: no jobs, or several without ``out_dir``.
    """
    if not jobs:
        raise ConfigError("run_batch needs at least one dataset")
    if out_dir is None:
        if len(jobs) > 1:
            raise ConfigError("run_batch over several datasets needs out_dir (the run's root folder)")
        out_dir = jobs[0].out_dir
    started = time.perf_counter()
    plans = plan_run(
        jobs, force=force, stage=config.stage, allow_fallback=allow_fallback, segment_config=config.segment
    )
    remaining = [len(p.todo) for p in plans]
    n_tasks = sum(remaining)
    root = OutputStore(out_dir)
    root.write_json(
        MANIFEST_FILE,
        {
            "schema_version": 1,
            "generator": f"phaselabel {__version__}",
            "stage": config.stage,
            "force": force,
            "episodes_to_do": n_tasks,
            "datasets": [p.to_dict() for p in plans],
        },
    )
    if on_plan is not None:
        on_plan(plans)
    tallies = [
        _Tally(RunSummary(source=p.job.source.name, out_dir=p.job.out_dir, stage=config.stage, skipped=list(p.done)))
        for p in plans
    ]
    context = RunContext(
        datasets=tuple(DatasetTarget(source=p.job.source, out_dir=p.job.out_dir) for p in plans), config=config
    )
    summary = BatchSummary(out_dir=out_dir, names=[p.job.name for p in plans])
    summary_name = summary_file_name(config.stage, config.repeat)
    runner = executor or LocalExecutor()
    spools: dict[int, TableSpool] = {}
    run_started = time.perf_counter()

    def spool(d: int) -> TableSpool:
        if d not in spools:
            local = OutputStore(plans[d].job.out_dir).local_path
            folder = local if local is not None else Path(stack.enter_context(tempfile.TemporaryDirectory()))
            spools[d] = stack.enter_context(TableSpool(folder))
        return spools[d]

    def finish(d: int) -> None:
        """A dataset's last episode is in: its tables and summary now (tasks run dataset by dataset)."""
        s = tallies[d].summary
        s.done.sort()
        s.reasoning = tallies[d].reasoning(config)
        s.inventory_sources = tallies[d].inventory_sources()
        s.wall_s = time.perf_counter() - run_started
        if config.stage == "label":
            write_tables(plans[d].job.out_dir, sorted(set(s.done) | set(s.skipped)), spools.get(d))
        if d in spools:
            spools.pop(d).close()  # a run over 227 datasets keeps only a few spools open at once
        OutputStore(plans[d].job.out_dir).write_json(summary_name, s.to_dict())

    with ExitStack() as stack:
        for d, left in enumerate(remaining):
            if left == 0:
                finish(d)
        if n_tasks:
            for result in runner.run(context, _tasks(plans), n_tasks=n_tasks, on_stage=on_stage):
                d = result.dataset
                tallies[d].add(result)
                summary.retried += result.attempts > 1
                if result.ok and result.table is not None:
                    spool(d).add(result.index, *result.table)
                if on_result is not None:
                    on_result(result)
                remaining[d] -= 1
                if remaining[d] == 0:
                    finish(d)
    summary.datasets = [t.summary for t, left in zip(tallies, remaining, strict=True) if left == 0]
    stats = runner.limiter_stats if n_tasks else None
    if stats is not None and config.visual:
        # the peak is known once the executor has finished: add it to the summaries written above
        for tally, plan, left in zip(tallies, plans, remaining, strict=True):
            if left == 0 and tally.summary.reasoning is not None:
                tally.summary.reasoning["peak_in_flight"] = stats.peak_in_flight
                OutputStore(plan.job.out_dir).write_json(summary_name, tally.summary.to_dict())
    summary.wall_s = time.perf_counter() - started
    if len(jobs) > 1 or jobs[0].out_dir != out_dir:
        root.write_json(RUN_SUMMARY_FILE, summary.to_dict())
    return summary
