"""Phase-localised reasoning of episodes and datasets (SPEC §3): order, cache, limits, retries, fallback.

* :func:`reason_episode` describes the phases of one episode strictly in chronological order; each
  request carries the previous phase's final answer. A visual backend gets the phase's JPEG
  triptychs; a cached reply costs nothing; otherwise the call runs under a
  :class:`~phaselabel.reason.limits.RequestLimiter` slot with bounded retries, an invalid answer is
  asked again with its validation error, and a phase that still fails gets the kinematic answer
  (provenance ``vl_failed``) while the run goes on. Only valid answers are cached, so an interrupted
  episode resumes without repeating a paid call.
* :func:`reason_dataset` runs episodes concurrently (one thread each, all sharing one limiter),
  writes ``DIR/episode_{index:06d}/reasoning.json`` next to ``phases.json`` and
  ``DIR/reason_summary.json``; one bad episode is recorded and the run goes on.
"""

from __future__ import annotations

import logging
import threading
import time
import traceback
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any, Literal, Protocol

from phaselabel._shared.atomic import atomic_write_json
from phaselabel._version import __version__
from phaselabel.config import FramesConfig, ReasonConfig, SegmentConfig
from phaselabel.datasets.source import EpisodeSource
from phaselabel.episode import Episode
from phaselabel.errors import PhaselabelError, VideoError
from phaselabel.export.phases import read_phases, write_phases
from phaselabel.export.reasoning import write_reasoning
from phaselabel.layout import reason_summary_file_name, reasoning_file_name
from phaselabel.reason.backends.base import Backend, BackendError, BackendReply, PhaseRequest
from phaselabel.reason.backends.kinematic import kinematic_answer
from phaselabel.reason.cache import CacheStats, ResponseCache
from phaselabel.reason.evidence import PhaseEvidence, build_evidence
from phaselabel.reason.limits import RequestLimiter
from phaselabel.reason.prompt import build_request
from phaselabel.reason.retry import call_with_retries
from phaselabel.reason.schema import AnswerError, PhaseAnswer, parse_answer
from phaselabel.segment.pipeline import Segmentation, segment_episode
from phaselabel.video import phase_triptychs

__all__ = [
    "FALLBACK_REASONS",
    "CallRecord",
    "EpisodeReasoning",
    "PhaseReasoning",
    "ReasonOutcome",
    "ReasonProgress",
    "ReasonSummary",
    "ReasonTotals",
    "reason_dataset",
    "reason_episode",
]

log = logging.getLogger(__name__)

#: Why a phase fell back to the kinematic answer: the answer stayed invalid after the re-asks, the
#: retries ran out (429/5xx/timeouts), the backend failed without retry, or the images could not be made.
FALLBACK_REASONS = ("invalid_answer", "retries_exhausted", "backend_error", "images")
Fallback = Literal["invalid_answer", "retries_exhausted", "backend_error", "images"]


@dataclass(frozen=True, kw_only=True)
class CallRecord:
    """One backend call of a phase (every retry and re-ask is one).

    Attributes:
        ask: 0 for the first question, 1, 2, … for re-asks with the validation error.
        outcome: ``ok`` (a valid answer), ``invalid`` (a reply that failed validation) or ``error``.
        tokens_in: input tokens the server counted (0 on an error).
        tokens_out: output tokens the server counted.
        latency_s: wall time of the call, seconds.
        error: the validation or backend error, for ``invalid`` and ``error``.
    """

    ask: int
    outcome: Literal["ok", "invalid", "error"]
    tokens_in: int = 0
    tokens_out: int = 0
    latency_s: float = 0.0
    error: str | None = None

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict."""
        return {
            "ask": self.ask,
            "outcome": self.outcome,
            "tokens_in": self.tokens_in,
            "tokens_out": self.tokens_out,
            "latency_s": round(self.latency_s, 6),
            "error": self.error,
        }


@dataclass(frozen=True, kw_only=True)
class PhaseReasoning:
    """One phase's final answer and how it was obtained.

    Attributes:
        index: the phase index.
        start_frame: first frame of the phase.
        end_frame: end frame (exclusive).
        start_s: phase start, seconds.
        end_s: phase end (exclusive), seconds.
        label: the primary kinematic label.
        answer: the final answer (the model's, a cached one, or the kinematic one).
        provenance: ``("vl",)``, ``("vl", "reasked")``, ``("vl", "cached")``, ``("kinematic",)`` from the
            offline backend, or ``("vl_failed", "kinematic")`` when the kinematic answer replaced a failure.
        visual: whether the answer came from a model that saw the images.
        attempts: backend calls made for this phase (retries and re-asks included; 0 for a cache hit).
        cached: the answer came from the response cache.
        tokens_in: input tokens of every call of this phase.
        tokens_out: output tokens of every call of this phase.
        latency_s: wall time of every call of this phase together, seconds.
        request_hash: the cache key of the request (None for the offline backend).
        image_times_s: times of the images sent, seconds from the episode start.
        image_bytes: JPEG bytes of the images sent (per call).
        fallback: why the kinematic answer replaced the model's (one of :data:`FALLBACK_REASONS`).
        error: the last error when the phase fell back.
        calls: every backend call.
    """

    index: int
    start_frame: int
    end_frame: int
    start_s: float
    end_s: float
    label: str
    answer: PhaseAnswer
    provenance: tuple[str, ...]
    visual: bool
    attempts: int = 0
    cached: bool = False
    tokens_in: int = 0
    tokens_out: int = 0
    latency_s: float = 0.0
    request_hash: str | None = None
    image_times_s: tuple[float, ...] = ()
    image_bytes: int = 0
    fallback: Fallback | None = None
    error: str | None = None
    calls: tuple[CallRecord, ...] = ()

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict (the ``phases[]`` entry of ``reasoning.json``)."""
        return {
            "index": self.index,
            "start_frame": self.start_frame,
            "end_frame": self.end_frame,
            "start_s": round(self.start_s, 6),
            "end_s": round(self.end_s, 6),
            "label": self.label,
            "answer": self.answer.model_dump(mode="json"),
            "provenance": list(self.provenance),
            "visual": self.visual,
            "attempts": self.attempts,
            "cached": self.cached,
            "tokens_in": self.tokens_in,
            "tokens_out": self.tokens_out,
            "latency_s": round(self.latency_s, 6),
            "request_hash": self.request_hash,
            "image_times_s": [round(t, 6) for t in self.image_times_s],
            "image_bytes": self.image_bytes,
            "fallback": self.fallback,
            "error": self.error,
            "calls": [c.to_dict() for c in self.calls],
        }


@dataclass(frozen=True, kw_only=True)
class ReasonTotals:
    """Counts over phases (of an episode, or of a whole run).

    Attributes:
        phases: phases answered.
        requests: backend calls made (retries and re-asks included).
        cached_hits: phases answered from the cache.
        fallbacks: phases that fell back to the kinematic answer, by reason.
        tokens_in: input tokens of every call.
        tokens_out: output tokens of every call.
    """

    phases: int = 0
    requests: int = 0
    cached_hits: int = 0
    fallbacks: Mapping[str, int] = field(default_factory=dict)
    tokens_in: int = 0
    tokens_out: int = 0

    @classmethod
    def of(cls, records: Sequence[PhaseReasoning]) -> ReasonTotals:
        """The totals of these phase records."""
        return cls(
            phases=len(records),
            requests=sum(r.attempts for r in records),
            cached_hits=sum(r.cached for r in records),
            fallbacks=dict(Counter(r.fallback for r in records if r.fallback is not None)),
            tokens_in=sum(r.tokens_in for r in records),
            tokens_out=sum(r.tokens_out for r in records),
        )

    def __add__(self, other: ReasonTotals) -> ReasonTotals:
        return ReasonTotals(
            phases=self.phases + other.phases,
            requests=self.requests + other.requests,
            cached_hits=self.cached_hits + other.cached_hits,
            fallbacks=dict(Counter(self.fallbacks) + Counter(other.fallbacks)),
            tokens_in=self.tokens_in + other.tokens_in,
            tokens_out=self.tokens_out + other.tokens_out,
        )

    def cost(self, config: ReasonConfig) -> float:
        """Tokens priced with ``config.price_in_per_mtok`` / ``price_out_per_mtok`` (per million tokens)."""
        return (self.tokens_in * config.price_in_per_mtok + self.tokens_out * config.price_out_per_mtok) / 1e6

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict."""
        return {
            "phases": self.phases,
            "requests": self.requests,
            "cached_hits": self.cached_hits,
            "fallbacks": dict(self.fallbacks),
            "tokens_in": self.tokens_in,
            "tokens_out": self.tokens_out,
        }


@dataclass(frozen=True, kw_only=True)
class EpisodeReasoning:
    """The reasoning of one episode: every phase in order, and who answered.

    Attributes:
        episode_index: the episode's index.
        episode_id: the episode's id.
        backend: the backend's name (``openai``, ``kinematic``).
        model: the model name.
        visual: whether any answer came from images.
        repeat: the repeat index the requests carried.
        params: the backend's generation parameters.
        phases: one record per phase, in order.
    """

    episode_index: int
    episode_id: str
    backend: str
    model: str
    visual: bool
    repeat: int
    params: Mapping[str, Any]
    phases: tuple[PhaseReasoning, ...]

    @property
    def totals(self) -> ReasonTotals:
        """Calls, cache hits, fallbacks and tokens over every phase."""
        return ReasonTotals.of(self.phases)

    @property
    def answers(self) -> list[PhaseAnswer]:
        """The final answers, in phase order."""
        return [p.answer for p in self.phases]


class _CallLog:
    """Runs backend calls under the limiter, timing and recording each one."""

    def __init__(self, backend: Backend, request: PhaseRequest, limiter: RequestLimiter) -> None:
        self.backend = backend
        self.request = request
        self.limiter = limiter
        self.calls: list[CallRecord] = []

    def call(self, ask: int, feedback: str | None) -> BackendReply:
        with self.limiter.slot():
            started = time.perf_counter()
            try:
                reply = self.backend.complete(self.request, feedback=feedback)
            except BackendError as exc:
                self.calls.append(
                    CallRecord(ask=ask, outcome="error", latency_s=time.perf_counter() - started, error=str(exc))
                )
                raise
        self.calls.append(
            CallRecord(
                ask=ask,
                outcome="ok",
                tokens_in=reply.usage.tokens_in,
                tokens_out=reply.usage.tokens_out,
                latency_s=time.perf_counter() - started,
            )
        )
        return reply

    def mark_invalid(self, error: str) -> None:
        self.calls[-1] = replace(self.calls[-1], outcome="invalid", error=error)


def _phase_fields(evidence: PhaseEvidence) -> dict[str, Any]:
    p = evidence.phase
    return {
        "index": p.index,
        "start_frame": p.start_frame,
        "end_frame": p.end_frame,
        "start_s": p.start_s,
        "end_s": p.end_s,
        "label": p.label,
    }


def _offline_phase(episode: Episode, evidence: PhaseEvidence, backend: Backend, repeat: int) -> PhaseReasoning:
    """A phase answered by a non-visual (local, free) backend: no images, cache, limiter or retries."""
    request = build_request(episode, evidence, images=(), image_times_s=(), repeat=repeat)
    reply = backend.complete(request)
    answer = parse_answer(reply.text, episode.objects)
    return PhaseReasoning(**_phase_fields(evidence), answer=answer, provenance=(backend.name,), visual=False)


def _reason_phase(
    episode: Episode,
    evidence: PhaseEvidence,
    backend: Backend,
    params: dict[str, Any],
    *,
    config: ReasonConfig,
    frames: FramesConfig,
    cache: ResponseCache | None,
    limiter: RequestLimiter,
    repeat: int,
) -> PhaseReasoning:
    fields = _phase_fields(evidence)
    phase = evidence.phase
    try:
        shots = phase_triptychs(episode, phase.start_s, phase.end_s, frames)
    except VideoError as exc:
        log.warning("episode %s phase %d: no images (%s); kinematic answer", episode.episode_id, phase.index, exc)
        return PhaseReasoning(
            **fields,
            answer=kinematic_answer(evidence),
            provenance=("vl_failed", "kinematic"),
            visual=False,
            fallback="images",
            error=str(exc),
        )
    images = tuple(jpeg for _, jpeg in shots)
    times = tuple(t for t, _ in shots)
    request = build_request(episode, evidence, images=images, image_times_s=times, repeat=repeat)
    key = request.cache_key(backend.name, backend.model, params)
    shown: dict[str, Any] = {"request_hash": key, "image_times_s": times, "image_bytes": sum(len(b) for b in images)}
    if cache is not None:
        hit = cache.get(key)
        if hit is not None:
            try:
                answer = parse_answer(hit.text, episode.objects)
            except AnswerError as exc:
                log.warning(
                    "episode %s phase %d: cached reply is invalid now (%s)", episode.episode_id, phase.index, exc
                )
            else:
                return PhaseReasoning(
                    **fields, **shown, answer=answer, provenance=("vl", "cached"), visual=True, cached=True
                )
    calls = _CallLog(backend, request, limiter)
    feedback: str | None = None
    fallback: Fallback = "invalid_answer"
    error = ""
    for ask in range(config.reask_on_invalid + 1):
        try:
            reply = call_with_retries(partial(calls.call, ask, feedback), config=config)
        except BackendError as exc:
            fallback, error = ("retries_exhausted" if exc.retryable else "backend_error"), str(exc)
            break
        try:
            answer = parse_answer(reply.text, episode.objects)
        except AnswerError as exc:
            calls.mark_invalid(str(exc))
            feedback = error = str(exc)
            log.info("episode %s phase %d: invalid answer (%s)", episode.episode_id, phase.index, exc)
            continue
        if cache is not None:
            cache.put(key, reply)
        return _with_calls(
            PhaseReasoning(
                **fields, **shown, answer=answer, provenance=("vl", "reasked") if ask else ("vl",), visual=True
            ),
            calls.calls,
        )
    log.warning("episode %s phase %d: %s (%s); kinematic answer", episode.episode_id, phase.index, fallback, error)
    return _with_calls(
        PhaseReasoning(
            **fields,
            **shown,
            answer=kinematic_answer(evidence),
            provenance=("vl_failed", "kinematic"),
            visual=False,
            fallback=fallback,
            error=error,
        ),
        calls.calls,
    )


def _with_calls(record: PhaseReasoning, calls: Sequence[CallRecord]) -> PhaseReasoning:
    return replace(
        record,
        calls=tuple(calls),
        attempts=len(calls),
        tokens_in=sum(c.tokens_in for c in calls),
        tokens_out=sum(c.tokens_out for c in calls),
        latency_s=sum(c.latency_s for c in calls),
    )


def reason_episode(
    episode: Episode,
    seg: Segmentation,
    backend: Backend,
    *,
    config: ReasonConfig,
    frames: FramesConfig,
    cache: ResponseCache | None = None,
    limiter: RequestLimiter | None = None,
    repeat: int = 0,
    on_phase: Callable[[PhaseReasoning], None] | None = None,
) -> EpisodeReasoning:
    """Describe every phase of one episode, in chronological order.

    Args:
        episode: the episode (cameras optional: a missing camera is a blank panel).
        seg: its segmentation.
        backend: who answers; a non-visual backend (the offline reasoner) gets no images and skips the
            cache, the limiter and the retries.
        config: retries, re-asks and generation settings.
        frames: time points and image size.
        cache: the response cache, or None to ask every time.
        limiter: the in-flight and rate limits shared with other episodes; None: a limiter of this
            episode's own from ``config`` (made only when the backend is visual).
        repeat: the repeat index sent with every request (stability runs use 1, 2, …; it is part of
            the cache key, so a new index asks again by design).
        on_phase: told each phase's record as soon as it is final (an exception from it stops the
            episode; the answers so far stay cached).

    Returns:
        The per-phase records, in phase order.

    Raises:
        PhaselabelError: the evidence or a request cannot be built (bad episode data).
    """
    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 0:
        raise ValueError(f"repeat must be an integer >= 0, got {repeat!r}")
    params = dict(backend.generation_params())
    if backend.visual and limiter is None:
        limiter = RequestLimiter(config.max_in_flight, config.requests_per_minute)
    previous: PhaseAnswer | None = None
    records: list[PhaseReasoning] = []
    for evidence in build_evidence(episode, seg):
        ev = replace(evidence, previous=previous)
        if backend.visual:
            assert limiter is not None
            record = _reason_phase(
                episode, ev, backend, params, config=config, frames=frames, cache=cache, limiter=limiter, repeat=repeat
            )
        else:
            record = _offline_phase(episode, ev, backend, repeat)
        records.append(record)
        previous = record.answer
        if on_phase is not None:
            on_phase(record)
    return EpisodeReasoning(
        episode_index=episode.episode_index,
        episode_id=episode.episode_id,
        backend=backend.name,
        model=backend.model,
        visual=any(r.visual for r in records),
        repeat=repeat,
        params=params,
        phases=tuple(records),
    )


# ---------------------------------------------------------------------------------------------- datasets
@dataclass(frozen=True, kw_only=True)
class ReasonOutcome:
    """What happened to one episode of a dataset run.

    Attributes:
        index: the episode index.
        ok: whether ``reasoning.json`` was written.
        totals: phases, calls, cache hits, fallbacks and tokens (on failure: of the phases before it).
        files: files written, relative to the run's output folder.
        wall_s: wall time of the episode, seconds.
        error: the error message on failure.
    """

    index: int
    ok: bool
    totals: ReasonTotals = field(default_factory=ReasonTotals)
    files: tuple[str, ...] = ()
    wall_s: float = 0.0
    error: str | None = None

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict (an ``episodes[]`` entry of ``reason_summary.json``)."""
        return {
            "episode_index": self.index,
            "ok": self.ok,
            **self.totals.to_dict(),
            "wall_s": round(self.wall_s, 3),
            "files": list(self.files),
            "error": self.error,
        }


class ReasonProgress(Protocol):
    """Progress reports of :func:`reason_dataset`; called from the worker threads."""

    def episode_started(self, index: int, n_phases: int) -> None:
        """An episode is segmented and its ``n_phases`` phases are about to be reasoned."""
        ...

    def phase_done(self, index: int, record: PhaseReasoning) -> None:
        """A phase of episode ``index`` has its final answer."""
        ...

    def episode_done(self, outcome: ReasonOutcome) -> None:
        """An episode finished (or failed)."""
        ...


@dataclass
class ReasonSummary:
    """Episodes, calls, cache hits, fallbacks, tokens and cost of one :func:`reason_dataset` run.

    Attributes:
        source: the dataset's name.
        out_dir: the output folder.
        backend: the backend's name.
        model: the model name.
        visual: whether the backend looks at images.
        repeat: the repeat index.
        config: the reasoning settings (prices, limits).
        outcomes: one per episode, in the order of the selection.
        wall_s: wall time of the run, seconds.
        peak_in_flight: most requests that were in flight at once.
        cache: the cache's statistics at the end (None without a cache).
    """

    source: str
    out_dir: str
    backend: str
    model: str
    visual: bool
    repeat: int
    config: ReasonConfig
    outcomes: list[ReasonOutcome] = field(default_factory=list)
    wall_s: float = 0.0
    peak_in_flight: int = 0
    cache: CacheStats | None = None

    @property
    def done(self) -> list[ReasonOutcome]:
        """Outcomes of the episodes that were written."""
        return [o for o in self.outcomes if o.ok]

    @property
    def failed(self) -> list[ReasonOutcome]:
        """Outcomes of failed episodes."""
        return [o for o in self.outcomes if not o.ok]

    @property
    def totals(self) -> ReasonTotals:
        """Phases of the written episodes; calls, cache hits, fallbacks and tokens of every episode (failed too)."""
        total = sum((o.totals for o in self.outcomes), ReasonTotals())
        return replace(total, phases=sum(o.totals.phases for o in self.done))

    @property
    def estimated_cost(self) -> float:
        """Tokens priced with ``config.price_in_per_mtok`` / ``price_out_per_mtok`` (per million tokens)."""
        return self.totals.cost(self.config)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary (``reason_summary.json``)."""
        totals = self.totals
        return {
            "schema_version": 1,
            "generator": f"phaselabel {__version__}",
            "source": self.source,
            "backend": self.backend,
            "model": self.model,
            "visual": self.visual,
            "repeat": self.repeat,
            "episodes_done": len(self.done),
            "episodes_failed": len(self.failed),
            "failures": [{"episode_index": o.index, "error": o.error} for o in self.failed],
            **totals.to_dict(),
            "vl_calls": totals.requests if self.visual else 0,
            "price_in_per_mtok": self.config.price_in_per_mtok,
            "price_out_per_mtok": self.config.price_out_per_mtok,
            "estimated_cost": round(totals.cost(self.config), 6),
            "wall_s": round(self.wall_s, 3),
            "max_in_flight": self.config.max_in_flight,
            "peak_in_flight": self.peak_in_flight,
            "requests_per_minute": self.config.requests_per_minute,
            "cache": None if self.cache is None else self.cache.to_dict(),
            "episodes": [o.to_dict() for o in self.outcomes],
        }


class _Stopped(Exception):
    """The run was interrupted; the episode stops after its current phase."""


def _ensure_phases(folder: Path, seg: Segmentation, source: EpisodeSource, episode: Episode) -> Path | None:
    """Write ``phases.json`` when it is missing or describes other phases; returns the path when written."""
    path = folder / "phases.json"
    if path.exists():
        try:
            old = read_phases(path)
            same = [(p.start_frame, p.end_frame, p.label) for p in old.phases] == [
                (p.start_frame, p.end_frame, p.label) for p in seg.phases
            ]
        except PhaselabelError:
            same = False
        if same:
            return None
        log.warning("%s: its phases differ from this segmentation; rewriting it to match reasoning.json", path)
    extra: dict[str, object] = {
        "source": source.name,
        "episode_source": episode.source,
        "repairs": list(episode.repairs),
    }
    return write_phases(path, seg, extra=extra)


def reason_dataset(
    source: EpisodeSource,
    out_dir: str | Path,
    *,
    indices: Sequence[int],
    backend: Backend,
    config: ReasonConfig | None = None,
    frames: FramesConfig | None = None,
    seg_config: SegmentConfig | None = None,
    cache: ResponseCache | None = None,
    repeat: int = 0,
    max_workers: int | None = None,
    progress: ReasonProgress | None = None,
    limiter: RequestLimiter | None = None,
) -> ReasonSummary:
    """Segment and reason the selected episodes concurrently; one bad episode is recorded and the run goes on.

    Per episode: load, segment, write ``phases.json`` when missing (or when it no longer matches),
    reason (:func:`reason_episode`), write ``reasoning.json`` (``reasoning_repeat{K}.json`` for a
    repeat index K > 0) atomically. At the end ``DIR/reason_summary.json`` (``reason_summary_repeat{K}.json``).

    Args:
        source: the dataset.
        out_dir: the output folder (``DIR/episode_{index:06d}/``).
        indices: the episodes, in order.
        backend: who answers (shared by every worker; it must be thread-safe).
        config: generation, reliability, limits and prices.
        frames: time points and image size.
        seg_config: segmentation settings.
        cache: the response cache, or None.
        repeat: the repeat index of every request.
        max_workers: episodes reasoned at once; default twice ``config.max_in_flight`` (so that the
            in-flight slots stay busy while other episodes load, segment and render images).
        progress: progress reports (called from worker threads).
        limiter: the request limiter; default one from ``config.max_in_flight`` and
            ``config.requests_per_minute``.

    Returns:
        The run's summary (also written as ``reason_summary.json``).
    """
    cfg = config or ReasonConfig()
    frames_cfg = frames or FramesConfig()
    seg_cfg = seg_config or SegmentConfig()
    lim = limiter or RequestLimiter(cfg.max_in_flight, cfg.requests_per_minute)
    workers = max_workers if max_workers is not None else 2 * cfg.max_in_flight
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"max_workers must be an integer >= 1, got {max_workers!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = reasoning_file_name(repeat)
    load_lock = threading.Lock()  # dataset readers are not promised to be thread-safe
    stop = threading.Event()

    def one(index: int) -> ReasonOutcome:
        started = time.perf_counter()
        records: list[PhaseReasoning] = []

        def fail(error: str) -> ReasonOutcome:
            totals = ReasonTotals.of(records)
            return ReasonOutcome(
                index=index, ok=False, totals=totals, error=error, wall_s=time.perf_counter() - started
            )

        def on_phase(record: PhaseReasoning) -> None:
            records.append(record)
            if progress is not None:
                progress.phase_done(index, record)
            if stop.is_set():
                raise _Stopped("interrupted")

        episode: Episode | None = None
        try:
            with load_lock:
                episode = source.load(index)
            seg = segment_episode(episode, seg_cfg)
            folder = out / f"episode_{index:06d}"
            written = [p for p in (_ensure_phases(folder, seg, source, episode),) if p is not None]
            if progress is not None:
                progress.episode_started(index, len(seg.phases))
            result = reason_episode(
                episode,
                seg,
                backend,
                config=cfg,
                frames=frames_cfg,
                cache=cache,
                limiter=lim,
                repeat=repeat,
                on_phase=on_phase,
            )
            written.append(write_reasoning(folder / name, result, extra={"source": source.name}))
            return ReasonOutcome(
                index=index,
                totals=ReasonTotals.of(records),
                ok=True,
                files=tuple(str(p.relative_to(out)) for p in written),
                wall_s=time.perf_counter() - started,
            )
        except _Stopped:
            return fail("interrupted")
        except PhaselabelError as exc:
            log.error("episode %d failed: %s", index, exc)
            return fail(str(exc))
        except Exception as exc:
            log.error("episode %d failed unexpectedly:\n%s", index, traceback.format_exc())
            return fail(f"{type(exc).__name__}: {exc}")
        finally:
            if episode is not None:
                episode.close()

    summary = ReasonSummary(
        source=source.name,
        out_dir=str(out),
        backend=backend.name,
        model=backend.model,
        visual=backend.visual,
        repeat=repeat,
        config=cfg,
    )
    started = time.perf_counter()
    results: dict[int, ReasonOutcome] = {}
    pool = ThreadPoolExecutor(max_workers=max(1, min(workers, len(indices))), thread_name_prefix="reason")
    try:
        pending: set[Future[ReasonOutcome]] = {pool.submit(one, i) for i in indices}
        while pending:
            finished, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            for fut in finished:
                outcome = fut.result()
                results[outcome.index] = outcome
                if progress is not None:
                    progress.episode_done(outcome)
    except BaseException:
        stop.set()  # running episodes stop after their current phase; queued ones never start
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
    summary.outcomes = [results[i] for i in indices]
    summary.wall_s = time.perf_counter() - started
    summary.peak_in_flight = lim.stats().peak_in_flight
    summary.cache = cache.stats() if cache is not None else None
    atomic_write_json(out / reason_summary_file_name(repeat), summary.to_dict())
    return summary
