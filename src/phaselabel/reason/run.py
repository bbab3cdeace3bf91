"""Phase-localised reasoning of one episode (design §3): order, cache, limits, retries, fallback.

* :func:`reason_episode` describes the phases of one episode strictly in chronological order; each
  request carries the previous phase's final answer. A visual backend gets the phase's JPEG
  triptychs; a cached reply costs nothing; otherwise the call runs under a
  :class:`~phaselabel.reason.limits.RequestLimiter` slot with bounded retries, an invalid answer is
  asked again with its validation error, and a phase that still fails gets the kinematic answer
  (provenance ``vl_failed``) while the run goes on. Only valid answers are cached, so an interrupted
  episode resumes without repeating a paid call.
* With ``ReasonConfig.samples`` K > 1 a visual backend is asked each phase K times (:func:`sample_requests`;
  sample k: its own cache entry, seed ``seed + k``, temperature ``sample_temperature``) and the valid answers are
  majority-voted per field (:func:`phaselabel.reason.vote.vote`); the next phase's prompt carries the voted
  answer, and the record keeps the samples and the per-field shares. A phase falls back only when every
  sample failed. The offline kinematic reasoner is deterministic and answers once whatever K.
* Before the first phase the episode's object inventory is settled (:mod:`phaselabel.reason.inventory`: the
  dataset's list, one model call, or the task text's nouns); every phase request lists it and its schema
  limits object names to it. The inventory call is one answer whatever K: sent at ``temperature``, with a
  cache key that does not depend on ``samples`` or ``sample_temperature``.

Whole datasets are reasoned by the batch runner's ``reason`` stage (:func:`phaselabel.run.reason_dataset`),
which writes the files; nothing here touches the disk.
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any, Literal

from phaselabel.config import FramesConfig, ReasonConfig
from phaselabel.episode import Episode
from phaselabel.errors import VideoError
from phaselabel.reason.backends.base import Backend, BackendError, BackendReply, PhaseRequest
from phaselabel.reason.backends.kinematic import kinematic_answer
from phaselabel.reason.cache import ResponseCache
from phaselabel.reason.evidence import PhaseEvidence, build_evidence
from phaselabel.reason.images import phase_triptychs
from phaselabel.reason.inventory import InventoryCall, episode_inventory
from phaselabel.reason.limits import RequestLimiter
from phaselabel.reason.prompt import build_request
from phaselabel.reason.retry import call_with_retries
from phaselabel.reason.schema import AnswerError, PhaseAnswer, parse_answer
from phaselabel.reason.vote import Vote, vote
from phaselabel.segment.pipeline import Segmentation

__all__ = [
    "FALLBACK_REASONS",
    "CallRecord",
    "EpisodeReasoning",
    "PhaseReasoning",
    "ReasonTotals",
    "SampleRecord",
    "reason_episode",
    "sample_requests",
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
class SampleRecord:
    """One of the K sampled answers of a phase (``ReasonConfig.samples`` > 1).

    Attributes:
        sample: the sample index k (0 … K - 1).
        answer: the valid answer, or None when this sample failed.
        provenance: ``("vl",)``, ``("vl", "reasked")``, ``("vl", "cached")``, or ``("vl_failed",)``.
        cached: the answer came from the response cache.
        request_hash: this sample's cache key.
        fallback: why the sample failed (one of :data:`FALLBACK_REASONS`), None when it has an answer.
        error: the last error of a failed sample.
        calls: its backend calls.
    """

    sample: int
    answer: PhaseAnswer | None
    provenance: tuple[str, ...]
    cached: bool = False
    request_hash: str = ""
    fallback: Fallback | None = None
    error: str | None = None
    calls: tuple[CallRecord, ...] = ()

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict (an entry of a phase's ``samples[]`` in ``reasoning.json``)."""
        return {
            "sample": self.sample,
            "answer": None if self.answer is None else self.answer.model_dump(mode="json"),
            "provenance": list(self.provenance),
            "cached": self.cached,
            "request_hash": self.request_hash,
            "fallback": self.fallback,
            "error": self.error,
            "attempts": len(self.calls),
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
        calls: every backend call (of every sample, in sample order).
        samples: with ``ReasonConfig.samples`` K > 1, the K sampled answers (empty for one answer).
        vote: with K > 1, the voted answer's per-field agreement (None otherwise, and when every sample failed).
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
    samples: tuple[SampleRecord, ...] = ()
    vote: Vote | None = None

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict (the ``phases[]`` entry of ``reasoning.json``; ``samples`` and ``votes`` only for K > 1)."""
        out: dict[str, object] = {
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
        if self.samples:
            out["samples"] = [s.to_dict() for s in self.samples]
            out["votes"] = None if self.vote is None else self.vote.to_dict()
        return out


@dataclass(frozen=True, kw_only=True)
class ReasonTotals:
    """Counts over phases (of an episode, or of a whole run).

    Attributes:
        phases: phases answered.
        requests: backend calls made (retries and re-asks included; an episode's inventory call too).
        cached_hits: replies taken from the cache (phases, and inventory calls).
        fallbacks: phases that fell back to the kinematic answer, by reason.
        tokens_in: input tokens of every call (the inventory call's included).
        tokens_out: output tokens of every call.
        inventory_sources: episodes by where their object inventory came from (``dataset``, ``model``,
            ``task-text``, ``none``; :mod:`phaselabel.reason.inventory`).
    """

    phases: int = 0
    requests: int = 0
    cached_hits: int = 0
    fallbacks: Mapping[str, int] = field(default_factory=dict)
    tokens_in: int = 0
    tokens_out: int = 0
    inventory_sources: Mapping[str, int] = field(default_factory=dict)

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
            inventory_sources=dict(Counter(self.inventory_sources) + Counter(other.inventory_sources)),
        )

    @classmethod
    def of_inventory(cls, source: str, call: InventoryCall | None) -> ReasonTotals:
        """The counts of one episode's inventory: its source, and its call (None when none was due)."""
        call = call or InventoryCall()
        return cls(
            requests=call.attempts,
            cached_hits=int(call.cached),
            tokens_in=call.tokens_in,
            tokens_out=call.tokens_out,
            inventory_sources={source: 1},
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
            "inventory_sources": dict(self.inventory_sources),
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
        params: the backend's generation parameters (those of a single answer: the inventory call and, with
            one answer per phase, every phase), with ``sample_temperature`` added when a visual backend was
            asked K > 1 samples per phase (the temperature they were sent at).
        phases: one record per phase, in order.
        inventory: the object names every phase answer could use (empty: names were free).
        inventory_source: where they came from: ``dataset``, ``model``, ``task-text`` or ``none``
            (:mod:`phaselabel.reason.inventory`).
        inventory_call: the episode's inventory call, when one was due (None otherwise).
    """

    episode_index: int
    episode_id: str
    backend: str
    model: str
    visual: bool
    repeat: int
    params: Mapping[str, Any]
    phases: tuple[PhaseReasoning, ...]
    inventory: tuple[str, ...] = ()
    inventory_source: str = "none"
    inventory_call: InventoryCall | None = None

    @property
    def totals(self) -> ReasonTotals:
        """Calls, cache hits, fallbacks and tokens over every phase and the inventory call; the inventory's source."""
        return ReasonTotals.of(self.phases) + ReasonTotals.of_inventory(self.inventory_source, self.inventory_call)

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


def sample_requests(request: PhaseRequest, config: ReasonConfig) -> tuple[PhaseRequest, ...]:
    """The requests one phase is asked with: ``request`` itself for one answer (``config.samples`` 1); for K > 1
    its K samples, sample k with index k and the temperature ``config.sample_temperature`` (a backend that
    samples sends seed ``seed + k``). Each has its own cache key; sample 0's is that of the K > 1 runs before."""
    if config.samples == 1:
        return (request,)
    return tuple(replace(request, sample=k, temperature=config.sample_temperature) for k in range(config.samples))


def _offline_phase(episode: Episode, evidence: PhaseEvidence, backend: Backend, repeat: int) -> PhaseReasoning:
    """A phase answered by a non-visual (local, free) backend: no images, cache, limiter or retries."""
    request = build_request(episode, evidence, images=(), image_times_s=(), repeat=repeat, inventory=evidence.inventory)
    reply = backend.complete(request)
    answer = parse_answer(reply.text, request.inventory)
    return PhaseReasoning(**_phase_fields(evidence), answer=answer, provenance=(backend.name,), visual=False)


def _ask_sample(
    episode: Episode,
    request: PhaseRequest,
    *,
    backend: Backend,
    params: dict[str, Any],
    config: ReasonConfig,
    cache: ResponseCache | None,
    limiter: RequestLimiter,
) -> SampleRecord:
    """One answer to ``request``: from the cache, or asked (retries, re-asks); only valid answers are stored."""
    key = request.cache_key(backend.name, backend.model, params)
    where = f"episode {episode.episode_id} phase {request.phase_index}" + (
        f" sample {request.sample}" if request.sample else ""
    )
    if cache is not None:
        hit = cache.get(key)
        if hit is not None:
            try:
                answer = parse_answer(hit.text, request.inventory)
            except AnswerError as exc:
                log.warning("%s: cached reply is invalid now (%s)", where, exc)
            else:
                return SampleRecord(
                    sample=request.sample, answer=answer, provenance=("vl", "cached"), cached=True, request_hash=key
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
            answer = parse_answer(reply.text, request.inventory)
        except AnswerError as exc:
            calls.mark_invalid(str(exc))
            feedback = error = str(exc)
            log.info("%s: invalid answer (%s)", where, exc)
            continue
        if cache is not None:
            cache.put(key, reply)
        return SampleRecord(
            sample=request.sample,
            answer=answer,
            provenance=("vl", "reasked") if ask else ("vl",),
            request_hash=key,
            calls=tuple(calls.calls),
        )
    return SampleRecord(
        sample=request.sample,
        answer=None,
        provenance=("vl_failed",),
        request_hash=key,
        fallback=fallback,
        error=error,
        calls=tuple(calls.calls),
    )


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
            answer=kinematic_answer(evidence, config=config.kinematic),
            provenance=("vl_failed", "kinematic"),
            visual=False,
            fallback="images",
            error=str(exc),
        )
    images = tuple(jpeg for _, jpeg in shots)
    times = tuple(t for t, _ in shots)
    request = build_request(
        episode, evidence, images=images, image_times_s=times, repeat=repeat, inventory=evidence.inventory
    )
    # the K samples share the pictures and the prompt (it carries the previous phase's voted answer)
    ask = partial(_ask_sample, episode, backend=backend, params=params, config=config, cache=cache, limiter=limiter)
    requests = sample_requests(request, config)
    if len(requests) == 1 or config.max_in_flight == 1:
        samples = [ask(r) for r in requests]
    else:  # the K samples are independent: asked at once, within the limiter's slots
        with ThreadPoolExecutor(max_workers=min(len(requests), config.max_in_flight)) as pool:
            samples = list(pool.map(ask, requests))
    calls = [c for s in samples for c in s.calls]
    shown: dict[str, Any] = {
        "request_hash": samples[0].request_hash,
        "image_times_s": times,
        "image_bytes": sum(len(b) for b in images),
    }
    if config.samples > 1:
        shown["samples"] = tuple(samples)
    valid = [s for s in samples if s.answer is not None]
    for failed in (s for s in samples if s.answer is None and valid):
        log.warning(
            "episode %s phase %d sample %d: %s (%s); voting over the other samples",
            episode.episode_id,
            phase.index,
            failed.sample,
            failed.fallback,
            failed.error,
        )
    if not valid:
        last = samples[-1]
        assert last.fallback is not None
        log.warning(
            "episode %s phase %d: %s (%s); kinematic answer", episode.episode_id, phase.index, last.fallback, last.error
        )
        return _with_calls(
            PhaseReasoning(
                **fields,
                **shown,
                answer=kinematic_answer(evidence, config=config.kinematic),
                provenance=("vl_failed", "kinematic"),
                visual=False,
                fallback=last.fallback,
                error=last.error,
            ),
            calls,
        )
    cached = all(s.cached for s in samples)
    if cached:
        provenance: tuple[str, ...] = ("vl", "cached")
    elif any("reasked" in s.provenance for s in valid):
        provenance = ("vl", "reasked")
    else:
        provenance = ("vl",)
    if config.samples == 1:
        answer = valid[0].answer
        assert answer is not None
        return _with_calls(
            PhaseReasoning(**fields, **shown, answer=answer, provenance=provenance, visual=True, cached=cached),
            calls,
        )
    voted = vote([s.answer for s in valid if s.answer is not None], of=config.samples)
    return _with_calls(
        PhaseReasoning(
            **fields, **shown, answer=voted.answer, provenance=provenance, visual=True, cached=cached, vote=voted
        ),
        calls,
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
    """Describe every phase of one episode, in chronological order, after settling its object inventory.

    The inventory (:func:`~phaselabel.reason.inventory.episode_inventory`: the dataset's list, one model call,
    or the task text's nouns) is the object list of every phase request: the prompt lists it and the schema
    limits object names to it.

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
            the cache key, so a new index asks again by design). ``config.samples`` K > 1 asks each phase
            K times within each repeat (sample indices are cache-key parts of their own).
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
    inventory = episode_inventory(
        episode, backend, config=config, frames=frames, cache=cache, limiter=limiter, repeat=repeat
    )
    previous: PhaseAnswer | None = None
    records: list[PhaseReasoning] = []
    for evidence in build_evidence(episode, seg, config=config.evidence):
        ev = replace(evidence, previous=previous, inventory=inventory.names)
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
    recorded = dict(params)
    if backend.visual and config.samples > 1:  # the phases' samples went at their own temperature
        recorded["sample_temperature"] = config.sample_temperature
    return EpisodeReasoning(
        episode_index=episode.episode_index,
        episode_id=episode.episode_id,
        backend=backend.name,
        model=backend.model,
        visual=any(r.visual for r in records),
        repeat=repeat,
        params=recorded,
        phases=tuple(records),
        inventory=inventory.names,
        inventory_source=inventory.source,
        inventory_call=inventory.call,
    )
