"""One episode as one picklable task, and the code a worker process runs for it.

A run sends every worker one :class:`RunContext` (datasets, stage, backend, configs) and then small
:class:`EpisodeTask` records ``(dataset, index)``. The worker reopens each dataset from its
:class:`SourceSpec` (once per process, a few kept open), builds the backend from its
:class:`BackendSpec` and opens the response cache (once per process), runs the episode
(:func:`phaselabel.pipeline.label` then :func:`phaselabel.export.episode.write_labels`, or the
segmentation alone) and returns a small
:class:`EpisodeResult` of counts: the signals and frames never leave the worker.
"""

from __future__ import annotations

import logging
import os
import tempfile
import threading
import time
import traceback
import uuid
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

from phaselabel.batch.store import OutputStore
from phaselabel.batch.tables import episode_table_text
from phaselabel.config import AggregateConfig, FramesConfig, LabelConfig, ReasonConfig, SegmentConfig
from phaselabel.datasets.base import EpisodeSource
from phaselabel.datasets.source import open_source
from phaselabel.episode import Episode
from phaselabel.errors import ConfigError, PhaselabelError
from phaselabel.evaluate.truth import truth_phase_times, truth_phases
from phaselabel.export.episode import phases_extra, streams_model, write_labels, write_segmentation
from phaselabel.export.phases import read_phases, write_phases
from phaselabel.export.reasoning import write_reasoning
from phaselabel.layout import PHASES_FILE, STREAMS_FILE, episode_dir, reasoning_file_name
from phaselabel.pipeline import label
from phaselabel.reason.backends.base import Backend
from phaselabel.reason.backends.kinematic import KinematicBackend
from phaselabel.reason.backends.openai_compat import OpenAICompatBackend
from phaselabel.reason.cache import ResponseCache
from phaselabel.reason.limits import RequestLimiter
from phaselabel.reason.run import ReasonTotals, reason_episode
from phaselabel.segment.pipeline import Segmentation, segment_episode

__all__ = [
    "BackendSpec",
    "BatchTaskConfig",
    "DatasetTarget",
    "EpisodeResult",
    "EpisodeTask",
    "FaultInjection",
    "RunContext",
    "SourceSpec",
    "StageEvent",
    "StageSink",
    "close_worker_state",
    "run_episode_task",
]

log = logging.getLogger(__name__)

#: What a task does: ``segment`` (phases.json), ``reason`` (phases.json + reasoning.json, the stability
#: repeats included) or ``label`` (segment → reason → aggregate → every file).
Stage = Literal["segment", "reason", "label"]
STAGES: tuple[Stage, ...] = ("segment", "reason", "label")

#: Datasets a worker process keeps open at once (least recently used ones are closed first).
SOURCES_PER_WORKER = 4


@dataclass(frozen=True, kw_only=True)
class SourceSpec:
    """How a worker process opens a dataset: a name for :func:`~phaselabel.datasets.source.open_source`, or an object.

    Attributes:
        dataset: a dataset folder, ``sample`` or a ``synthetic:`` name (as on the command line).
        profile: built-in field mapping for LeRobot folders.
        mapping: field-mapping TOML file for LeRobot folders.
        source: an already opened source instead of ``dataset``; it is pickled to the workers (so it
            must be picklable, and cheap to pickle: prefer ``dataset`` for real datasets).

    Raises:
        ConfigError: neither or both of ``dataset`` and ``source`` are given.
    """

    dataset: str | None = None
    profile: str | None = None
    mapping: str | None = None
    source: EpisodeSource | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if (self.dataset is None) == (self.source is None):
            raise ConfigError(
                f"SourceSpec needs exactly one of dataset or source, got dataset={self.dataset!r}, "
                f"source={self.source!r}"
            )

    @property
    def name(self) -> str:
        """The dataset's name (the spec string, or the source object's name)."""
        if self.source is not None:
            return self.source.name
        assert self.dataset is not None
        return self.dataset

    def open(self) -> EpisodeSource:
        """Open the dataset (in the calling process)."""
        if self.source is not None:
            return self.source
        assert self.dataset is not None
        return open_source(self.dataset, profile=self.profile, mapping=self.mapping)


@dataclass(frozen=True, kw_only=True)
class BackendSpec:
    """How a worker process builds its reasoning backend.

    Attributes:
        kind: ``kinematic`` (the offline reasoner) or ``openai`` (an OpenAI-compatible endpoint).
        model: the model name (``openai``).
        base_url: the endpoint (``openai``); None: the SDK's default.
        api_key: the API key (``openai``); it travels to the workers with the task context (on Ray: the
            cluster's object store), never to any file.
        structured: how the answer schema is requested (see :mod:`phaselabel.reason.backends.openai_compat`).

    Raises:
        ConfigError: an unknown kind, or ``openai`` without a model.
    """

    kind: Literal["kinematic", "openai"] = "kinematic"
    model: str | None = None
    base_url: str | None = None
    api_key: str | None = field(default=None, repr=False)
    structured: str = "auto"

    def __post_init__(self) -> None:
        if self.kind not in ("kinematic", "openai"):
            raise ConfigError(f"BackendSpec kind must be 'kinematic' or 'openai', got {self.kind!r}")
        if self.kind == "openai" and not self.model:
            raise ConfigError("BackendSpec kind 'openai' needs a model name")

    @property
    def visual(self) -> bool:
        """Whether the backend looks at images (and so uses the cache and the request limits)."""
        return self.kind == "openai"

    def build(self, config: ReasonConfig) -> Backend:
        """Build the backend (in the calling process)."""
        if self.kind == "kinematic":
            return KinematicBackend(config=config.kinematic)
        assert self.model is not None
        return OpenAICompatBackend(
            model=self.model,
            base_url=self.base_url,
            api_key=self.api_key,
            config=config,
            structured=self.structured,  # type: ignore[arg-type]
        )


@dataclass(frozen=True, kw_only=True)
class FaultInjection:
    """Test hook: the process running episode ``episode_index`` dies the first time it starts it.

    The first attempt creates ``marker`` (exclusively) and calls ``os._exit(exit_code)``, as a killed
    or pre-empted worker would; later attempts find the marker and run normally.

    Attributes:
        episode_index: the episode that kills its worker.
        marker: a file path; its existence means the fault already happened.
        dataset: the dataset's position in the run.
        exit_code: the dying process's exit status.
    """

    episode_index: int
    marker: str
    dataset: int = 0
    exit_code: int = 86


@dataclass(frozen=True, kw_only=True)
class BatchTaskConfig:
    """What every episode task of a run does.

    Attributes:
        stage: ``label`` (segment → reason → aggregate → write), ``reason`` (``phases.json`` and
            ``reasoning.json``) or ``segment`` (``phases.json`` and figures).
        backend: who answers: a spec built in each worker, or a picklable backend object.
        reason: generation, reliability, limits and prices; the limits hold over all workers together.
        frames: time points and image size.
        segment: segmentation settings.
        cache_path: the SQLite response cache every worker opens (a local or shared-disk path), or None.
        figures: write figures.
        aggregate: aggregation settings (the gripper-event cut), or None for the defaults.
        repeat: the repeat index of every model request (``reason``; stability runs ask again with 1, 2, …
            and write ``reasoning_repeat{K}.json``).
        fault: fault injection for tests, or None.
    """

    stage: Stage = "label"
    backend: Backend | BackendSpec = field(default_factory=BackendSpec)
    reason: ReasonConfig | None = None
    frames: FramesConfig | None = None
    segment: SegmentConfig | None = None
    cache_path: str | None = None
    figures: bool = True
    aggregate: AggregateConfig | None = None
    repeat: int = 0
    fault: FaultInjection | None = None

    def __post_init__(self) -> None:
        if self.stage not in STAGES:
            raise ConfigError(f"BatchTaskConfig stage must be one of {', '.join(STAGES)}, got {self.stage!r}")
        if isinstance(self.repeat, bool) or not isinstance(self.repeat, int) or self.repeat < 0:
            raise ConfigError(f"BatchTaskConfig repeat must be an integer >= 0, got {self.repeat!r}")

    @property
    def reason_config(self) -> ReasonConfig:
        """The reasoning settings (defaults when none were given)."""
        return self.reason or ReasonConfig()

    @property
    def label_config(self) -> LabelConfig:
        """Every stage's settings of one ``label`` task (defaults where none were given)."""
        return LabelConfig(
            segment=self.segment or SegmentConfig(),
            frames=self.frames or FramesConfig(),
            reason=self.reason_config,
            aggregate=self.aggregate or AggregateConfig(),
        )

    @property
    def visual(self) -> bool:
        """Whether tasks make VL requests (and so need the shared request limiter)."""
        return self.stage != "segment" and bool(self.backend.visual)


@dataclass(frozen=True, kw_only=True)
class DatasetTarget:
    """One dataset of a run and where its outputs go.

    Attributes:
        source: how to open it.
        out_dir: its output folder: a local path or an fsspec URL.
    """

    source: SourceSpec
    out_dir: str


@dataclass(frozen=True, kw_only=True)
class RunContext:
    """Everything a worker needs besides the episode: sent once per worker (or once to the object store).

    Attributes:
        datasets: the run's datasets, by position.
        config: what each task does.
        run_id: distinguishes runs in long-lived workers (a Ray worker serves several runs).
    """

    datasets: tuple[DatasetTarget, ...]
    config: BatchTaskConfig
    run_id: str = field(default_factory=lambda: uuid.uuid4().hex)


@dataclass(frozen=True)
class StageEvent:
    """Progress inside one episode task, for display: a stage finished or one more phase reasoned.

    Attributes:
        dataset: the dataset's position in :attr:`RunContext.datasets`.
        index: the episode index.
        stage: ``segment`` (``count`` = phases), ``phase`` (one phase reasoned, ``count`` = 1) or
            ``aggregate`` (``count`` = rows written).
        count: see ``stage``.
    """

    dataset: int
    index: int
    stage: str
    count: int


#: Receives :class:`StageEvent` objects (a callback, or a queue's ``put`` in worker processes).
StageSink = Callable[[StageEvent], None]


@dataclass(frozen=True)
class EpisodeTask:
    """One episode of one dataset of the run.

    Attributes:
        dataset: the dataset's position in :attr:`RunContext.datasets`.
        index: the episode index.
    """

    dataset: int
    index: int


@dataclass(frozen=True, kw_only=True)
class EpisodeResult:
    """What a worker reports about one episode (counts only; the outputs are on disk).

    Attributes:
        dataset: the dataset's position in the run.
        index: the episode index.
        ok: whether every output was written.
        error: the error message on failure.
        phases: phases written.
        events: gripper events found.
        rows: rows per stream (``label``).
        rules: aggregation rule -> applications (``label``).
        unknown_verbs: verb -> arm answers with that unknown verb (``label``).
        consistency: contradiction rule or ``flag:NAME`` -> count, across the streams (``label``, design §4.1).
        reasoning: the reasoning counts (``label``; on failure None).
        answered_by: ``(backend name, model, visual)`` (``label``).
        fallback_phases: phases whose model answer failed, so the offline answer stands in (``reason``, ``label``).
        table: the episode's ``labels.jsonl`` and ``labels.csv`` text (``label``), made by the worker.
        attempts: how many times the episode was started (> 1 after a worker died and it was retried).
        wall_s: wall time of the episode in the worker, seconds.
    """

    dataset: int
    index: int
    ok: bool
    error: str | None = None
    phases: int = 0
    events: int = 0
    rows: dict[str, int] = field(default_factory=dict)
    rules: dict[str, int] = field(default_factory=dict)
    unknown_verbs: dict[str, int] = field(default_factory=dict)
    consistency: dict[str, int] = field(default_factory=dict)
    reasoning: ReasonTotals | None = None
    answered_by: tuple[str, str, bool] | None = None
    fallback_phases: tuple[int, ...] = ()
    table: tuple[str, str] | None = None
    attempts: int = 1
    wall_s: float = 0.0

    @classmethod
    def failure(cls, task: EpisodeTask, error: str, *, attempts: int = 1) -> EpisodeResult:
        """The result of a task that failed with ``error``."""
        return cls(dataset=task.dataset, index=task.index, ok=False, error=error, attempts=attempts)


# ---------------------------------------------------------------------------------------------- worker side
class _WorkerState:
    """What one process keeps between tasks of one run: open sources, the backend, the cache."""

    def __init__(self, run_id: str) -> None:
        self.run_id = run_id
        self.sources: OrderedDict[int, EpisodeSource] = OrderedDict()
        self.backend: Backend | None = None
        self._owns_backend = False  # a backend object the caller passed is the caller's to close
        self._owned_sources: set[int] = set()
        self.cache: ResponseCache | None = None
        # tasks of the thread executor share this state; dataset readers are not promised to be thread-safe
        self._lock = threading.RLock()
        self._load_lock = threading.Lock()

    def source(self, context: RunContext, dataset: int) -> EpisodeSource:
        with self._lock:
            if dataset in self.sources:
                self.sources.move_to_end(dataset)
                return self.sources[dataset]
            spec = context.datasets[dataset].source
            opened = spec.open()
            self.sources[dataset] = opened
            if spec.source is None:  # a source object the caller passed is the caller's to close
                self._owned_sources.add(id(opened))
            while len(self.sources) > SOURCES_PER_WORKER:
                _, old = self.sources.popitem(last=False)
                self._close_source(old)
            return opened

    def _close_source(self, source: EpisodeSource) -> None:
        if id(source) in self._owned_sources:
            self._owned_sources.discard(id(source))
            _close(source)

    def load(self, source: EpisodeSource, index: int) -> Episode:
        """Load one episode (one load at a time per process)."""
        with self._load_lock:
            return source.load(index)

    def backend_for(self, config: BatchTaskConfig) -> Backend:
        with self._lock:
            if self.backend is None:
                spec = config.backend
                self._owns_backend = isinstance(spec, BackendSpec)
                self.backend = spec.build(config.reason_config) if isinstance(spec, BackendSpec) else spec
            return self.backend

    def cache_for(self, config: BatchTaskConfig) -> ResponseCache | None:
        if config.cache_path is None or not config.visual:
            return None
        with self._lock:
            if self.cache is None:
                self.cache = ResponseCache(config.cache_path)
            return self.cache

    def close(self) -> None:
        for opened in self.sources.values():
            self._close_source(opened)
        self.sources.clear()
        if self.cache is not None:
            self.cache.close()
            self.cache = None
        if self.backend is not None:
            if self._owns_backend:
                _close(self.backend)
            self.backend = None


def _close(obj: object) -> None:
    close = getattr(obj, "close", None)
    if callable(close):
        try:
            close()
        except Exception:  # closing is best effort; the task's result is already known
            log.warning("closing %r failed", obj, exc_info=True)


_STATE: _WorkerState | None = None


_STATE_LOCK = threading.Lock()


def _state(context: RunContext) -> _WorkerState:
    global _STATE
    with _STATE_LOCK:
        if _STATE is None or _STATE.run_id != context.run_id:
            if _STATE is not None:
                _STATE.close()
            _STATE = _WorkerState(context.run_id)
        return _STATE


def close_worker_state() -> None:
    """Close what this process keeps open for tasks (sources, backend, cache); the next task reopens them."""
    global _STATE
    with _STATE_LOCK:
        if _STATE is not None:
            _STATE.close()
            _STATE = None


def _maybe_die(fault: FaultInjection | None, task: EpisodeTask) -> None:
    if fault is None or (fault.dataset, fault.episode_index) != (task.dataset, task.index):
        return
    try:
        fd = os.open(fault.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return
    os.close(fd)
    log.warning("fault injection: the worker running episode %d dies now", task.index)
    os._exit(fault.exit_code)


def _segment_task(
    source: EpisodeSource, task: EpisodeTask, cfg: BatchTaskConfig, state: _WorkerState, out_dir: Path
) -> EpisodeResult:
    """Load and segment one episode; write ``phases.json``, ``truth.json`` (synthetic) and figures."""
    seg_cfg = cfg.segment or SegmentConfig()
    episode = state.load(source, task.index)
    try:
        seg = segment_episode(episode, seg_cfg)
        truth = source.truth(task.index)
        truth_times = None if truth is None else truth_phase_times(truth_phases(truth, episode, seg_cfg), episode)
        write_segmentation(
            episode_dir(out_dir, task.index),
            seg,
            episode,
            source_name=source.name,
            truth=truth,
            truth_times=truth_times,
            figures=cfg.figures,
        )
    finally:
        episode.close()
    return EpisodeResult(
        dataset=task.dataset, index=task.index, ok=True, phases=len(seg.phases), events=len(seg.events)
    )


def _stage_sink(report: StageSink | None, task: EpisodeTask) -> Callable[[str, int], None]:
    """``(stage, count)`` progress of ``task``, sent to ``report`` as :class:`StageEvent` objects (if any)."""

    def sink(stage: str, n: int) -> None:
        if report is not None:
            report(StageEvent(task.dataset, task.index, stage, n))

    return sink


def _phases_match(path: Path, seg: Segmentation) -> bool:
    """Whether the ``phases.json`` at ``path`` describes the phases of ``seg``."""
    try:
        old = read_phases(path)
    except PhaselabelError:
        return False
    return [(p.start_frame, p.end_frame, p.label) for p in old.phases] == [
        (p.start_frame, p.end_frame, p.label) for p in seg.phases
    ]


def _reason_task(
    source: EpisodeSource,
    task: EpisodeTask,
    cfg: BatchTaskConfig,
    state: _WorkerState,
    limiter: RequestLimiter,
    out_dir: Path,
    report: StageSink | None,
) -> EpisodeResult:
    """Segment and reason one episode; write ``phases.json`` (when missing or stale) and its reasoning file."""
    folder = episode_dir(out_dir, task.index)
    backend = state.backend_for(cfg)
    config = cfg.label_config
    sink = _stage_sink(report, task)

    episode = state.load(source, task.index)
    try:
        seg = segment_episode(episode, config.segment)
        phases_path = folder / PHASES_FILE
        if not (phases_path.exists() and _phases_match(phases_path, seg)):
            if phases_path.exists():
                log.warning("%s: its phases differ from this segmentation; rewriting it to match", phases_path)
            write_phases(phases_path, seg, extra=phases_extra(source.name, episode))
        sink("segment", len(seg.phases))
        reasoning = reason_episode(
            episode,
            seg,
            backend,
            config=config.reason,
            frames=config.frames,
            cache=state.cache_for(cfg),
            limiter=limiter,
            repeat=cfg.repeat,
            on_phase=lambda _record: sink("phase", 1),
        )
        write_reasoning(folder / reasoning_file_name(cfg.repeat), reasoning, extra={"source": source.name})
    finally:
        episode.close()
    return EpisodeResult(
        dataset=task.dataset,
        index=task.index,
        ok=True,
        phases=len(seg.phases),
        events=len(seg.events),
        reasoning=reasoning.totals,
        answered_by=(backend.name, backend.model, bool(backend.visual)),
        fallback_phases=tuple(p.index for p in reasoning.phases if p.fallback is not None),
    )


def _label_task(
    source: EpisodeSource,
    task: EpisodeTask,
    cfg: BatchTaskConfig,
    state: _WorkerState,
    limiter: RequestLimiter,
    out_dir: Path,
    report: StageSink | None,
) -> EpisodeResult:
    """Label one episode in memory (:func:`phaselabel.pipeline.label`), then write it (``streams.json`` last)."""
    folder = episode_dir(out_dir, task.index)
    # a redone episode is not done until its new streams.json is written (the last file)
    (folder / STREAMS_FILE).unlink(missing_ok=True)
    backend = state.backend_for(cfg)
    config = cfg.label_config
    sink = _stage_sink(report, task)

    episode = state.load(source, task.index)
    try:
        labels = label(
            episode,
            backend,
            config,
            cache=state.cache_for(cfg),
            limiter=limiter,
            on_stage=sink,
        )
        write_labels(
            folder, labels, episode, source_name=source.name, figures=cfg.figures, aggregate_config=config.aggregate
        )
    finally:
        episode.close()
    return EpisodeResult(
        dataset=task.dataset,
        index=task.index,
        ok=True,
        phases=labels.phases_used,
        events=len(labels.segmentation.events),
        rows=labels.rows,
        rules=dict(labels.report.rules),
        unknown_verbs=dict(labels.report.unknown_verbs),
        consistency=dict(labels.graph.consistency),
        reasoning=labels.totals,
        answered_by=(backend.name, backend.model, bool(backend.visual)),
        fallback_phases=tuple(p.index for p in labels.reasoning.phases if p.fallback is not None),
        table=episode_table_text(streams_model(labels, aggregate_config=config.aggregate)),
    )


def _run(
    context: RunContext, task: EpisodeTask, limiter: RequestLimiter, out_dir: Path, report: StageSink | None = None
) -> EpisodeResult:
    """Run the task's stage with outputs under the local folder ``out_dir``."""
    cfg = context.config
    state = _state(context)
    source = state.source(context, task.dataset)
    if cfg.stage == "segment":
        return _segment_task(source, task, cfg, state, out_dir)
    if cfg.stage == "reason":
        return _reason_task(source, task, cfg, state, limiter, out_dir, report)
    return _label_task(source, task, cfg, state, limiter, out_dir, report)


def _safe(report: StageSink | None) -> StageSink | None:
    """``report`` with its errors logged, not raised: progress display must never fail an episode."""
    if report is None:
        return None

    def send(event: StageEvent) -> None:
        try:
            report(event)
        except Exception:
            log.debug("progress report failed", exc_info=True)

    return send


def _remove_partial_files(folder: Path) -> None:
    """Delete temporary files an earlier, killed attempt left mid-write (the episode's folder is this task's alone)."""
    if folder.is_dir():
        for tmp in folder.glob(".*.tmp"):
            tmp.unlink(missing_ok=True)


def run_episode_task(
    context: RunContext, task: EpisodeTask, limiter: RequestLimiter, report: StageSink | None = None
) -> EpisodeResult:
    """Run one episode task in this process; an error becomes a failed :class:`EpisodeResult`, never an exception.

    Outputs go straight to a local output folder; for an fsspec URL they are written to a local
    staging folder first and uploaded with ``streams.json`` (the done marker) last.

    Args:
        context: the run's datasets and configs.
        task: the episode.
        limiter: the VL request limiter shared by every worker of the run.
        report: told the episode's :class:`StageEvent` progress (display only; never raises into the task).

    Returns:
        The episode's counts, or its error.
    """
    _maybe_die(context.config.fault, task)
    started = time.perf_counter()
    store = OutputStore(context.datasets[task.dataset].out_dir)
    report = _safe(report)
    try:
        if store.local_path is not None:
            _remove_partial_files(episode_dir(store.local_path, task.index))
            result = _run(context, task, limiter, store.local_path, report)
        else:
            with tempfile.TemporaryDirectory(prefix="phaselabel-") as staging:
                result = _run(context, task, limiter, Path(staging), report)
                store.upload_episode(Path(staging), task.index)
    except PhaselabelError as exc:
        log.error("episode %d failed: %s", task.index, exc)
        result = EpisodeResult.failure(task, str(exc))
    except Exception as exc:
        log.error("episode %d failed unexpectedly:\n%s", task.index, traceback.format_exc())
        result = EpisodeResult.failure(task, f"{type(exc).__name__}: {exc}")
    return replace(result, wall_s=time.perf_counter() - started)
