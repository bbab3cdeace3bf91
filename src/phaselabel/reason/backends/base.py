"""The one small interface every reasoning backend implements, and the request/reply types."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import Any, Protocol

from phaselabel.errors import PhaselabelError
from phaselabel.reason.evidence import PhaseEvidence

__all__ = ["INVENTORY_PHASE_INDEX", "Backend", "BackendError", "BackendReply", "PhaseRequest", "Usage"]

#: ``phase_index`` of an episode's object-inventory request (:mod:`phaselabel.reason.inventory`); no phase has
#: a negative index, and backends name this request as the inventory request, not as a phase, in their errors.
INVENTORY_PHASE_INDEX = -1


class BackendError(PhaselabelError):
    """A backend call failed.

    Args:
        message: what happened.
        retryable: a later retry may succeed (429, 5xx, timeouts, connection errors).
        retry_after_s: the server's ``Retry-After``, seconds, when it gave one.
        status: the HTTP status, when there was one.
    """

    def __init__(
        self, message: str, *, retryable: bool, retry_after_s: float | None = None, status: int | None = None
    ) -> None:
        super().__init__(message)
        self.retryable = retryable
        self.retry_after_s = retry_after_s
        self.status = status


@dataclass(frozen=True, kw_only=True)
class PhaseRequest:
    """One phase to describe (or an episode's object-inventory request, :attr:`is_inventory`).

    Attributes:
        episode_id: the episode (for messages and logs).
        episode_index: its index in the dataset.
        phase_index: the phase's index in the episode; :data:`INVENTORY_PHASE_INDEX` for the inventory request.
        system: the system prompt.
        prompt: the user prompt text (task, inventory, phase facts, previous answer, instructions).
        images: JPEG triptychs [left wrist | head | right wrist], one per time point.
        image_times_s: the time of each image, seconds from the episode start.
        inventory: the object names answers may use.
        schema: the JSON schema of the answer (objects limited to the inventory).
        evidence: the kinematic facts (used by the offline reasoner and as the fallback).
        repeat: repeat index: 0 normally; stability runs ask the same request again with 1, 2, …
        sample: sample index k of ``ReasonConfig.samples`` K answers per phase (0, 1, …, K - 1); a backend
            that samples sends seed ``seed + k``, so the K answers differ.
        temperature: the sampling temperature of one of K > 1 sampled answers (``ReasonConfig.sample_temperature``,
            set by :func:`phaselabel.reason.run.sample_requests`); it replaces the backend's own ``temperature``
            in what is sent and in the cache key. None: a single answer at the backend's ordinary temperature
            (``ReasonConfig.temperature``), as for every phase of a one-answer run and for the inventory request
            whatever K.
    """

    episode_id: str
    episode_index: int
    phase_index: int
    system: str
    prompt: str
    images: tuple[bytes, ...]
    image_times_s: tuple[float, ...]
    inventory: tuple[str, ...]
    schema: dict[str, Any]
    evidence: PhaseEvidence
    repeat: int = 0
    sample: int = 0
    temperature: float | None = None

    @property
    def is_inventory(self) -> bool:
        """Whether this is an episode's object-inventory request rather than a phase's."""
        return self.phase_index == INVENTORY_PHASE_INDEX

    def sent_params(self, params: dict[str, Any]) -> dict[str, Any]:
        """The generation parameters this request is answered with: the backend's ``params``, with this request's
        own :attr:`temperature` in place of ``temperature`` when it has one (a sampled answer)."""
        return dict(params) if self.temperature is None else {**params, "temperature": self.temperature}

    def cache_key(self, backend: str, model: str, params: dict[str, Any]) -> str:
        """SHA-256 of everything that determines the answer: backend, model, prompts, images, parameters, repeat
        and sample index.

        ``params`` are the backend's generation parameters; they are hashed as this request is sent with them
        (:meth:`sent_params`: a sampled answer's own temperature in place of the backend's). Sample 0 hashes
        exactly as before samples existed (the cache entries of one-answer runs stay valid);
        sample k > 0 adds ``sample=k``, a part no repeat index can spell, so sample k of repeat r and sample
        0 of repeat k never share a key.
        """
        h = hashlib.sha256()
        parts = [
            backend,
            model,
            self.system,
            self.prompt,
            json.dumps(self.sent_params(params), sort_keys=True),
            json.dumps(self.schema, sort_keys=True),
            str(self.repeat),
        ]
        if self.sample:
            parts.append(f"sample={self.sample}")
        for part in parts:
            h.update(part.encode("utf-8"))
            h.update(b"\x00")
        for image in self.images:
            h.update(hashlib.sha256(image).digest())
        return h.hexdigest()


@dataclass(frozen=True)
class Usage:
    """Token counts of one call."""

    tokens_in: int = 0
    tokens_out: int = 0


@dataclass(frozen=True)
class BackendReply:
    """A backend's raw reply.

    Attributes:
        text: the reply text (a JSON object, possibly wrapped in prose or fences).
        usage: tokens counted by the server (zeros when it reports none).
        latency_s: wall time of the call, seconds.
        model: the model that answered.
        structured: how structured output was requested: ``json_schema``, ``json_object``, ``guided_json``,
            ``none``, or ``kinematic``.
    """

    text: str
    usage: Usage = field(default_factory=Usage)
    latency_s: float = 0.0
    model: str = ""
    structured: str = "none"


class Backend(Protocol):
    """A reasoning backend: one method that answers one phase request."""

    name: str
    model: str
    visual: bool

    def generation_params(self) -> dict[str, Any]:
        """The generation parameters that change answers (part of the cache key), those of a single answer: a
        sampled request's own temperature takes the place of ``temperature`` (:meth:`PhaseRequest.sent_params`)."""
        ...

    def complete(self, request: PhaseRequest, *, feedback: str | None = None) -> BackendReply:
        """Answer one request; ``feedback`` carries the validation error of a previous reply to fix.

        Raises:
            BackendError: the call failed (``retryable`` says whether to try again).
        """
        ...
