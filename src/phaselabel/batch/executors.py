"""Who runs the episode tasks: this process, a local process pool, or a Ray cluster — one interface.

Every executor takes a :class:`~phaselabel.batch.tasks.RunContext` and an iterable of
:class:`~phaselabel.batch.tasks.EpisodeTask` and yields one
:class:`~phaselabel.batch.tasks.EpisodeResult` per task as tasks finish (in completion order). Tasks
are pulled from the iterable lazily, a few per worker at a time, so a 10,000-episode run never holds
10,000 pending futures.

VL request limits (``ReasonConfig.max_in_flight`` and ``requests_per_minute``) hold over all workers
together, through one :class:`~phaselabel.reason.limits.RequestLimiter`:

* :class:`InlineExecutor`: a plain limiter in this process.
* :class:`ThreadExecutor`: a plain limiter in this process, shared by its threads (model calls wait on
  I/O, so threads keep many requests in flight without a process per request).
* :class:`LocalExecutor`: the limiter lives in a :mod:`multiprocessing` manager process; every worker
  holds a proxy and asks it for each slot (one round trip per request, negligible next to a VL call).
  Dividing the budget per worker was rejected: it wastes slots whenever workers are busy loading or
  segmenting, and a requests-per-minute budget does not divide into integer in-flight counts.
* :class:`RayExecutor`: the limiter lives in one threaded Ray actor that every task calls.

The manager process or actor is only started when the backend is visual (the offline reasoner makes
no requests).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import pickle
import queue
import threading
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, ThreadPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import replace
from itertools import islice
from multiprocessing.managers import BaseManager
from typing import Any, Protocol

from phaselabel.batch.tasks import (
    EpisodeResult,
    EpisodeTask,
    RunContext,
    StageSink,
    close_worker_state,
    run_episode_task,
)
from phaselabel.errors import ConfigError, MissingExtraError, PhaselabelError
from phaselabel.reason.limits import LimiterStats, RequestLimiter

__all__ = [
    "Executor",
    "InlineExecutor",
    "LocalExecutor",
    "ProxyLimiter",
    "RayExecutor",
    "ThreadExecutor",
    "make_executor",
]

log = logging.getLogger(__name__)


class Executor(Protocol):
    """Runs episode tasks and yields their results as they finish.

    Attributes:
        limiter_stats: the request limiter's statistics of the last run (peak in flight, …), when the
            executor can read them; None before a run or when it cannot.
    """

    limiter_stats: LimiterStats | None

    def describe(self) -> str:
        """What runs the tasks, in words (for the end-of-run line)."""
        ...

    def run(
        self,
        context: RunContext,
        tasks: Iterable[EpisodeTask],
        *,
        n_tasks: int | None = None,
        on_stage: StageSink | None = None,
    ) -> Iterator[EpisodeResult]:
        """Run every task; one result per task, in completion order.

        Args:
            context: the run's datasets and configs (sent to each worker once).
            tasks: the episodes, pulled lazily.
            n_tasks: how many tasks there are, when known (to size the pool).
            on_stage: told the tasks' :class:`~phaselabel.batch.tasks.StageEvent` progress, in this
                process (inline and local executors; Ray reports whole episodes only).
        """
        ...


def _check_int(name: str, value: object, minimum: int = 1) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(f"{name} must be an integer >= {minimum}, got {value!r}")


def _limits(context: RunContext) -> tuple[int, float]:
    """The run's request limits: ``(max_in_flight, requests_per_minute)``."""
    rc = context.config.reason_config
    return rc.max_in_flight, rc.requests_per_minute


def _limiter(context: RunContext) -> RequestLimiter:
    return RequestLimiter(*_limits(context))


def _shared_limiter(context: RunContext, acquire: Any, release: Any, stats: Any) -> RequestLimiter:
    """A worker's handle on the run's one limiter in another process (manager proxy or Ray actor)."""
    max_in_flight, requests_per_minute = _limits(context)
    return ProxyLimiter(acquire, release, stats, max_in_flight=max_in_flight, requests_per_minute=requests_per_minute)


def _refill(
    pending: dict[Any, tuple[EpisodeTask, int]],
    cap: int,
    todo: Iterator[EpisodeTask],
    submit: Callable[[EpisodeTask], Any],
    retry: deque[tuple[EpisodeTask, int]] | None = None,
) -> None:
    """Submit tasks until ``cap`` are pending: queued retries ``(task, attempt)`` first, then new tasks from ``todo``.

    ``pending`` maps each submission to its ``(task, attempt)``; ``todo`` is pulled lazily, only as far as needed.
    """
    free = cap - len(pending)
    queued = [retry.popleft() for _ in range(min(free, len(retry)))] if retry else []
    queued += [(task, 1) for task in islice(todo, free - len(queued))]
    for task, attempt in queued:
        pending[submit(task)] = (task, attempt)


def default_workers(context: RunContext) -> int:
    """Worker processes by default: one per CPU; for a VL backend at least ``max_in_flight`` (requests wait on I/O)."""
    cpus = os.cpu_count() or 1
    if context.config.visual:
        return max(cpus, context.config.reason_config.max_in_flight)
    return cpus


class InlineExecutor:
    """Runs every task in this process, one after another (debugging, one-episode runs, fsspec ``memory://``)."""

    def __init__(self) -> None:
        self.limiter_stats: LimiterStats | None = None

    def __repr__(self) -> str:
        return "InlineExecutor()"

    def describe(self) -> str:
        """What runs the tasks, in words."""
        return "one process (inline)"

    def run(
        self,
        context: RunContext,
        tasks: Iterable[EpisodeTask],
        *,
        n_tasks: int | None = None,
        on_stage: StageSink | None = None,
    ) -> Iterator[EpisodeResult]:
        """See :meth:`Executor.run`."""
        limiter = _limiter(context)
        try:
            for task in tasks:
                yield run_episode_task(context, task, limiter, on_stage)
        finally:
            self.limiter_stats = limiter.stats()
            close_worker_state()


class ThreadExecutor:
    """Runs tasks on threads of this process, sharing one backend, one cache and one request limiter.

    Suited to model-bound stages (``reason``, or ``label`` with a hosted model): each episode spends
    most of its time waiting on requests, so a few dozen threads keep ``max_in_flight`` requests busy
    while other episodes load and segment. Episode loading is serialised (readers are not promised to
    be thread-safe); CPU-bound work runs one thread at a time under the GIL, so for the offline
    reasoner prefer :class:`LocalExecutor`.

    Args:
        workers: threads; default twice ``ReasonConfig.max_in_flight`` (so the in-flight slots stay
            busy while other episodes load, segment and render images), never more than tasks.

    Raises:
        ConfigError: ``workers`` is not an integer >= 1.
    """

    def __init__(self, *, workers: int | None = None) -> None:
        if workers is not None:
            _check_int("ThreadExecutor workers", workers)
        self.workers = workers
        self.limiter_stats: LimiterStats | None = None

    def __repr__(self) -> str:
        return f"ThreadExecutor(workers={self.workers})"

    def describe(self) -> str:
        """What runs the tasks, in words."""
        return f"{self.workers} threads" if self.workers else "threads (twice the requests in flight)"

    def run(
        self,
        context: RunContext,
        tasks: Iterable[EpisodeTask],
        *,
        n_tasks: int | None = None,
        on_stage: StageSink | None = None,
    ) -> Iterator[EpisodeResult]:
        """See :meth:`Executor.run`."""
        workers = self.workers or 2 * context.config.reason_config.max_in_flight
        if n_tasks is not None:
            workers = max(1, min(workers, n_tasks))
        limiter = _limiter(context)
        todo = iter(tasks)
        pending: dict[Future[EpisodeResult], tuple[EpisodeTask, int]] = {}
        pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="phaselabel-task")

        def submit(task: EpisodeTask) -> Future[EpisodeResult]:
            return pool.submit(run_episode_task, context, task, limiter, on_stage)

        try:
            while True:
                _refill(pending, 2 * workers, todo, submit)
                if not pending:
                    return
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    pending.pop(fut)
                    yield fut.result()  # run_episode_task turns every error into a failed result
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
            self.limiter_stats = limiter.stats()
            close_worker_state()


# ---------------------------------------------------------------------------------------------- local
class ProxyLimiter(RequestLimiter):
    """A :class:`RequestLimiter` whose slots come from a limiter in another process (manager proxy or Ray actor).

    Args:
        acquire: blocks until the shared limiter grants a slot.
        release: gives the slot back.
        stats: the shared limiter's statistics.
        max_in_flight: the shared limiter's bound (for display).
        requests_per_minute: the shared limiter's rate (for display).
    """

    def __init__(
        self,
        acquire: Any,
        release: Any,
        stats: Any,
        *,
        max_in_flight: int,
        requests_per_minute: float,
    ) -> None:
        super().__init__(max_in_flight, requests_per_minute)
        self._remote_acquire = acquire
        self._remote_release = release
        self._remote_stats = stats

    @property
    def in_flight(self) -> int:
        """Slots held now, over every worker."""
        return self.stats().in_flight

    def stats(self) -> LimiterStats:
        """The shared limiter's statistics."""
        stats: LimiterStats = self._remote_stats()
        return stats

    def acquire(self) -> None:
        """Wait for a slot of the shared limiter."""
        self._remote_acquire()

    def release(self) -> None:
        """Give the slot back to the shared limiter."""
        self._remote_release()


class _LimiterManager(BaseManager):
    """A manager process hosting the run's one :class:`RequestLimiter` (one thread per connection)."""


_LimiterManager.register("RequestLimiter", RequestLimiter, exposed=("acquire", "release", "stats"))

#: Modules the fork server imports once, so that forked workers start with them loaded.
_WORKER_MODULES = (
    "phaselabel.batch.executors",
    "phaselabel.batch.tasks",
    "phaselabel.pipeline",
    "phaselabel.reason.run",
    "phaselabel.aggregate.streams",
    "phaselabel.export.eaf",
    "phaselabel.datasets.source",
)

_POOL_CONTEXT: RunContext | None = None
_POOL_LIMITER: RequestLimiter | None = None
_POOL_REPORT: StageSink | None = None


def _init_pool_worker(context: RunContext, proxy: Any, events: Any = None) -> None:
    global _POOL_CONTEXT, _POOL_LIMITER, _POOL_REPORT
    _POOL_CONTEXT = context
    _POOL_REPORT = None if events is None else events.put
    _POOL_LIMITER = (
        _limiter(context) if proxy is None else _shared_limiter(context, proxy.acquire, proxy.release, proxy.stats)
    )


def _pool_task(task: EpisodeTask) -> EpisodeResult:
    assert _POOL_CONTEXT is not None and _POOL_LIMITER is not None, "worker not initialised"
    return run_episode_task(_POOL_CONTEXT, task, _POOL_LIMITER, _POOL_REPORT)


class _EventPump:
    """Hands the workers' stage events (a multiprocessing queue) to ``on_stage`` from a thread of this process."""

    def __init__(self, mp: Any, on_stage: StageSink) -> None:
        self.queue = mp.Queue()
        self.on_stage = on_stage
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._pump, name="phaselabel-stage-events", daemon=True)
        self._thread.start()

    def _pump(self) -> None:
        while True:
            try:
                event = self.queue.get(timeout=0.1)
            except queue.Empty:
                if self._stop.is_set():
                    return
                continue
            except (EOFError, OSError):
                return
            try:
                self.on_stage(event)
            except Exception:
                log.debug("on_stage failed", exc_info=True)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.queue.close()
        self.queue.join_thread()


def _check_picklable(context: RunContext) -> None:
    """Refuse a run whose context cannot be pickled, before any worker starts (else every episode would fail)."""
    try:
        pickle.dumps(context)
    except Exception as exc:
        raise ConfigError(
            f"the run's dataset or backend cannot be sent to worker processes ({type(exc).__name__}: {exc}); "
            "name the dataset with SourceSpec(dataset=...) and the backend with BackendSpec(...), or use "
            "InlineExecutor"
        ) from exc


def _died(task: EpisodeTask, attempts: int, why: str) -> EpisodeResult:
    return EpisodeResult.failure(
        task, f"worker process died ({why}) after {attempts} attempt(s); rerun to resume", attempts=attempts
    )


class LocalExecutor:
    """A pool of worker processes on this machine.

    Args:
        workers: worker processes; default :func:`default_workers` (one per CPU), never more than tasks.
        max_tasks_per_child: tasks a worker runs before it is replaced by a fresh process (bounds the
            memory a worker can accumulate, e.g. through allocator fragmentation or leaks in decoders).
            A worker's own memory was measured flat (±4 MiB over 300 five-minute episodes), so this is a
            safety net; each replacement costs a process start and briefly runs one extra process.
        max_attempts: starts of an episode whose worker died (killed, out of memory, segfault) before it
            is recorded as failed. A dead worker breaks the whole pool, so every episode in flight at that
            moment counts one attempt and is retried on a fresh pool.
        tasks_per_worker: tasks queued per worker (keeps workers busy without queuing the whole run).
        start_method: ``forkserver`` (default where available: workers fork from a clean server process
            that imported phaselabel once, so starting or replacing one costs milliseconds) or ``spawn``
            (a fresh interpreter per worker, about 1 s of imports each). Never ``fork``: workers must not
            inherit the parent's threads or open files.
        inline_when_single: run in this process (no pool) when only one worker would be used.

    Raises:
        ConfigError: an argument is out of range.
    """

    def __init__(
        self,
        *,
        workers: int | None = None,
        max_tasks_per_child: int = 1000,
        max_attempts: int = 2,
        tasks_per_worker: int = 2,
        start_method: str | None = None,
        inline_when_single: bool = True,
    ) -> None:
        if workers is not None:
            _check_int("LocalExecutor workers", workers)
        _check_int("LocalExecutor max_tasks_per_child", max_tasks_per_child)
        _check_int("LocalExecutor max_attempts", max_attempts)
        _check_int("LocalExecutor tasks_per_worker", tasks_per_worker)
        if start_method is None:
            start_method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
        if start_method not in ("spawn", "forkserver"):
            raise ConfigError(f"LocalExecutor start_method must be 'spawn' or 'forkserver', got {start_method!r}")
        self.workers = workers
        self.max_tasks_per_child = max_tasks_per_child
        self.max_attempts = max_attempts
        self.tasks_per_worker = tasks_per_worker
        self.start_method = start_method
        self.inline_when_single = inline_when_single
        self.limiter_stats: LimiterStats | None = None

    def __repr__(self) -> str:
        return f"LocalExecutor(workers={self.workers}, max_tasks_per_child={self.max_tasks_per_child})"

    def describe(self) -> str:
        """What runs the tasks, in words."""
        n = self.workers or os.cpu_count() or 1
        return f"{n} local worker process{'es' if n != 1 else ''}" + ("" if self.workers else " (one per CPU)")

    def run(
        self,
        context: RunContext,
        tasks: Iterable[EpisodeTask],
        *,
        n_tasks: int | None = None,
        on_stage: StageSink | None = None,
    ) -> Iterator[EpisodeResult]:
        """See :meth:`Executor.run`."""
        workers = self.workers or default_workers(context)
        if n_tasks is not None:
            workers = max(1, min(workers, n_tasks))
        if workers == 1 and self.inline_when_single:
            inline = InlineExecutor()
            try:
                yield from inline.run(context, tasks, n_tasks=n_tasks, on_stage=on_stage)
            finally:
                self.limiter_stats = inline.limiter_stats
            return
        _check_picklable(context)
        mp = multiprocessing.get_context(self.start_method)
        if self.start_method == "forkserver":
            mp.set_forkserver_preload(list(_WORKER_MODULES))  # used when the server starts (once per process)
        manager: _LimiterManager | None = None
        proxy: Any = None
        if context.config.visual:
            manager = _LimiterManager(ctx=mp)
            manager.start()
            proxy = manager.RequestLimiter(*_limits(context))  # type: ignore[attr-defined]
        pump = _EventPump(mp, on_stage) if on_stage is not None else None

        def new_pool() -> ProcessPoolExecutor:
            return ProcessPoolExecutor(
                max_workers=workers,
                mp_context=mp,
                initializer=_init_pool_worker,
                initargs=(context, proxy, None if pump is None else pump.queue),
                max_tasks_per_child=self.max_tasks_per_child,
            )

        todo = iter(tasks)
        retry: deque[tuple[EpisodeTask, int]] = deque()
        pending: dict[Future[EpisodeResult], tuple[EpisodeTask, int]] = {}
        pool = new_pool()

        def submit(task: EpisodeTask) -> Future[EpisodeResult]:
            # the current pool; a pool a worker just died in may refuse the task before a future says so: the
            # task then fails as not taken, and the pool is replaced below
            try:
                return pool.submit(_pool_task, task)
            except BrokenProcessPool as exc:
                refused: Future[EpisodeResult] = Future()
                refused.set_exception(_NotTaken(str(exc) or type(exc).__name__))
                return refused

        try:
            while True:
                _refill(pending, workers * self.tasks_per_worker, todo, submit, retry)
                if not pending:
                    return
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                broken: str | None = None
                lost: deque[tuple[EpisodeTask, int]] = deque()  # in flight when the pool broke
                not_taken: deque[tuple[EpisodeTask, int]] = deque()  # refused by the broken pool: never ran
                for fut in finished:
                    task, attempt = pending.pop(fut)
                    try:
                        result = fut.result()
                    except _NotTaken as exc:
                        broken = str(exc)
                        not_taken.append((task, attempt))
                        continue
                    except BrokenProcessPool as exc:
                        broken = str(exc) or type(exc).__name__
                        lost.append((task, attempt))
                        continue
                    except Exception as exc:  # the task could not be sent or its result not returned
                        result = EpisodeResult.failure(task, f"{type(exc).__name__}: {exc}")
                    yield result if attempt == 1 else replace(result, attempts=attempt)
                if broken is None:
                    continue
                # every future of a broken pool fails: the episodes in flight each count one attempt; the ones it
                # refused and the retries still queued are sent again as they are
                lost.extend(pending.values())
                pending.clear()
                pool.shutdown(wait=True, cancel_futures=True)
                log.warning("a worker process died (%s); %d episode(s) in flight are retried", broken, len(lost))
                survivors: deque[tuple[EpisodeTask, int]] = deque()
                for task, attempt in lost:
                    if attempt >= self.max_attempts:
                        yield _died(task, attempt, broken)
                    else:
                        survivors.append((task, attempt + 1))
                retry = survivors + not_taken + retry
                pool = new_pool()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
            if pump is not None:
                pump.close()
            if manager is not None:
                self.limiter_stats = proxy.stats()
                manager.shutdown()


class _NotTaken(BrokenProcessPool):
    """A task a broken process pool refused at submission (it never ran)."""


# ---------------------------------------------------------------------------------------------- ray
def _import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise MissingExtraError("ray", "ray") from exc
    return ray


def _ray_limiter(context: RunContext, actor: Any) -> RequestLimiter:
    if actor is None:
        return _limiter(context)
    ray = _import_ray()
    return _shared_limiter(
        context,
        lambda: ray.get(actor.acquire.remote()),
        lambda: ray.get(actor.release.remote()),
        lambda: ray.get(actor.stats.remote()),
    )


_RAY_CONTEXT: tuple[str, RunContext, RequestLimiter] | None = None


def _ray_task(run_id: str, context_ref: list[Any], task: EpisodeTask, actor: Any) -> EpisodeResult:
    """One episode on a Ray worker; the run context is fetched and unpickled once per worker process and run."""
    global _RAY_CONTEXT
    if _RAY_CONTEXT is None or _RAY_CONTEXT[0] != run_id:
        context: RunContext = _import_ray().get(context_ref[0])
        _RAY_CONTEXT = (run_id, context, _ray_limiter(context, actor))
    _, context, limiter = _RAY_CONTEXT
    return run_episode_task(context, task, limiter)


class RayExecutor:
    """Tasks on a Ray cluster (``ray.init(address=...)``; an already initialised Ray is used as it is).

    On a cluster of several machines every worker must reach the datasets and the output folder: give
    paths on a shared filesystem, or an fsspec URL for the output (``s3://…``; each worker stages an
    episode locally and uploads it). The SQLite response cache needs a local or shared disk with
    working file locks (not NFS); without one, run without ``--cache`` reuse across nodes.

    Args:
        address: ``auto`` (the cluster this machine belongs to), ``ray://host:10001``, or None (an
            initialised Ray, else a new local one).
        num_cpus_per_task: CPUs Ray reserves per episode task.
        max_retries: restarts of a task whose worker died (Ray retries it on another worker).
        tasks_per_cpu: tasks kept submitted per cluster CPU.
        max_calls: tasks a Ray worker process runs before it is replaced (bounded memory, as
            ``LocalExecutor.max_tasks_per_child``; 0: never). A replacement costs a fresh interpreter.
        init_kwargs: more :func:`ray.init` arguments when this executor starts Ray.

    Raises:
        ConfigError: an argument is out of range.
    """

    def __init__(
        self,
        *,
        address: str | None = None,
        num_cpus_per_task: float = 1.0,
        max_retries: int = 1,
        tasks_per_cpu: int = 4,
        max_calls: int = 1000,
        init_kwargs: dict[str, Any] | None = None,
    ) -> None:
        if not num_cpus_per_task > 0:
            raise ConfigError(f"RayExecutor num_cpus_per_task must be > 0, got {num_cpus_per_task!r}")
        _check_int("RayExecutor max_retries", max_retries, minimum=0)
        _check_int("RayExecutor tasks_per_cpu", tasks_per_cpu)
        _check_int("RayExecutor max_calls", max_calls, minimum=0)
        self.address = address
        self.num_cpus_per_task = num_cpus_per_task
        self.max_retries = max_retries
        self.tasks_per_cpu = tasks_per_cpu
        self.max_calls = max_calls
        self.init_kwargs = dict(init_kwargs or {})
        self.limiter_stats: LimiterStats | None = None

    def __repr__(self) -> str:
        return f"RayExecutor(address={self.address!r}, num_cpus_per_task={self.num_cpus_per_task:g})"

    def describe(self) -> str:
        """What runs the tasks, in words."""
        return f"the Ray cluster at {self.address}"

    def run(
        self,
        context: RunContext,
        tasks: Iterable[EpisodeTask],
        *,
        n_tasks: int | None = None,
        on_stage: StageSink | None = None,
    ) -> Iterator[EpisodeResult]:
        """See :meth:`Executor.run` (``on_stage`` is not called: Ray tasks report whole episodes)."""
        ray = _import_ray()
        started = False
        if not ray.is_initialized():
            try:
                ray.init(address=self.address, **self.init_kwargs)
            except ConnectionError as exc:
                raise PhaselabelError(
                    f"no Ray cluster at address {self.address!r} ({exc}); start one with `ray start --head` "
                    "or use --executor local"
                ) from exc
            started = True
        actor: Any = None
        pending: dict[Any, tuple[EpisodeTask, int]] = {}
        try:
            if context.config.visual:
                # a threaded actor: each waiting acquire blocks one of its threads
                max_in_flight, requests_per_minute = _limits(context)
                actor = (
                    ray.remote(num_cpus=0)(RequestLimiter)
                    .options(max_concurrency=max(64, 4 * max_in_flight))
                    .remote(max_in_flight, requests_per_minute)
                )
            remote = ray.remote(
                num_cpus=self.num_cpus_per_task, max_retries=self.max_retries, max_calls=self.max_calls
            )(_ray_task)
            context_ref = ray.put(context)
            cpus = float(ray.cluster_resources().get("CPU", 1.0))
            cap = max(1, int(cpus / self.num_cpus_per_task)) * self.tasks_per_cpu
            todo = iter(tasks)

            def submit(task: EpisodeTask) -> Any:
                # the ref inside a list is not resolved by Ray: workers fetch the context once, not per task
                return remote.remote(context.run_id, [context_ref], task, actor)

            while True:
                _refill(pending, cap, todo, submit)
                if not pending:
                    return
                ready, _ = ray.wait(list(pending), num_returns=1)
                for ref in ready:
                    task, _ = pending.pop(ref)
                    try:
                        yield ray.get(ref)
                    except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError) as exc:
                        yield _died(task, self.max_retries + 1, type(exc).__name__)
                    except ray.exceptions.RayError as exc:  # e.g. the task could not be deserialised there
                        first = str(exc).strip().splitlines()[-1] if str(exc).strip() else ""
                        yield EpisodeResult.failure(task, f"{type(exc).__name__}: {first}")
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)
            if actor is not None:
                ray.kill(actor)
            if started:
                ray.shutdown()


def make_executor(kind: str, *, workers: int | None = None, address: str | None = None) -> Executor:
    """The executor the command line names: ``local`` (default), ``threads``, ``ray`` or ``inline``.

    Raises:
        ConfigError: an unknown kind, or an option that does not apply to it.
    """
    if kind == "local":
        if address is not None:
            raise ConfigError("--address applies to --executor ray, not local")
        return LocalExecutor(workers=workers)
    if kind == "inline":
        return InlineExecutor()
    if kind == "threads":
        if address is not None:
            raise ConfigError("--address applies to --executor ray, not threads")
        return ThreadExecutor(workers=workers)
    if kind == "ray":
        if workers is not None:
            raise ConfigError("--workers applies to --executor local; Ray uses the cluster's CPUs")
        return RayExecutor(address=address or "auto")
    raise ConfigError(f"executor must be 'local', 'threads', 'ray' or 'inline', got {kind!r}")
