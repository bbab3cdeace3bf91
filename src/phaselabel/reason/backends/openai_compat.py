"""Backend for any OpenAI-compatible chat-completions endpoint (design §3).

Hosted models, vLLM, SGLang, Ollama, llama.cpp server, LM Studio. Images travel as JPEG data URLs; the answer
schema as structured output. Servers differ in how (or whether) they accept a schema, so ``structured="auto"``
walks a chain of request shapes and keeps the first one the server takes:

1. ``json_schema``: ``response_format={"type": "json_schema", "json_schema": {"name", "schema", "strict"}}``
   (OpenAI, vLLM since its 0.6 series, SGLang, Ollama >= 0.5, llama.cpp server, LM Studio);
2. ``json_object``: ``response_format={"type": "json_object"}`` with the schema written into the prompt
   (servers with JSON mode only);
3. ``guided_json``: vLLM's own ``guided_json`` request field, for vLLM releases from before ``json_schema``
   (vLLM 0.12 removed the field in favour of ``structured_outputs``; those releases take step 1);
4. ``none``: no constraint; the schema is written into the prompt and the reply parsed leniently.

A step is skipped only when the server answers 400/422 with a message about the format
(``response_format``, ``json_schema``, ``unsupported`` …); the mode that worked is kept for the backend's
lifetime. Retries are not done here: the SDK runs with ``max_retries=0`` and errors come out as
:class:`~phaselabel.reason.backends.base.BackendError` for :func:`phaselabel.reason.retry.call_with_retries`.
"""

from __future__ import annotations

import base64
import email.utils
import json
import logging
import math
import threading
import time
from datetime import datetime, timezone
from typing import TYPE_CHECKING, Any, Literal, get_args

from phaselabel.config import ReasonConfig
from phaselabel.errors import ConfigError, MissingExtraError
from phaselabel.reason.backends.base import BackendError, BackendReply, PhaseRequest, Usage

if TYPE_CHECKING:
    import openai
    from openai.types.chat import ChatCompletion

__all__ = [
    "API_KEY_PLACEHOLDER",
    "AUTO_CHAIN",
    "SCHEMA_NAME",
    "OpenAICompatBackend",
    "StructuredMode",
    "schema_instructions",
]

logger = logging.getLogger(__name__)

StructuredMode = Literal["auto", "json_schema", "json_object", "guided_json", "none"]
#: The request shapes ``structured="auto"`` tries, in order.
AUTO_CHAIN: tuple[str, ...] = ("json_schema", "json_object", "guided_json", "none")
#: ``json_schema.name`` sent with the schema.
SCHEMA_NAME = "phase_answer"
#: API key sent when none is given (local servers ignore it; the SDK insists on one).
API_KEY_PLACEHOLDER = "not-needed"

#: Words in a 400/422 error that mark it as a rejection of the structured-output request, not of the rest.
_FORMAT_WORDS = (
    "response_format",
    "json_schema",
    "json_object",
    "guided",
    "structured",
    "grammar",
    "schema",
    "format",
    "unsupported",
    "not supported",
    "extra inputs",
    "extra_forbidden",
)
#: Statuses worth retrying besides 5xx: request timeout and rate limit.
_RETRYABLE_STATUS = (408, 429)


class _StatusError(BackendError):
    """A :class:`BackendError` from an HTTP error status that keeps the server's own words apart."""

    def __init__(self, message: str, *, server_text: str, retryable: bool, retry_after_s: float | None, status: int):
        super().__init__(message, retryable=retryable, retry_after_s=retry_after_s, status=status)
        self.server_text = server_text


def _import_openai() -> Any:
    try:
        import openai
    except ImportError:
        raise MissingExtraError("openai", "vl") from None
    return openai


def _parse_retry_after(headers: Any) -> float | None:
    """Seconds to wait from ``retry-after-ms`` or ``Retry-After`` (seconds or an HTTP date); None if absent."""
    if headers is None:
        return None
    for name, divisor in (("retry-after-ms", 1000.0), ("retry-after", 1.0)):
        value = headers.get(name)
        if value is None:
            continue
        try:
            seconds = float(value) / divisor
        except ValueError:
            if name == "retry-after-ms":
                continue
            try:
                when = email.utils.parsedate_to_datetime(value)
            except (TypeError, ValueError, IndexError):
                return None
            if when.tzinfo is None:
                when = when.replace(tzinfo=timezone.utc)
            seconds = (when - datetime.now(timezone.utc)).total_seconds()
        if not math.isfinite(seconds):
            return None
        return max(seconds, 0.0)
    return None


def _server_text(status: int, message: str, body: object) -> str:
    """The SDK's ``Error code: N - message`` plus the body when the SDK found no ``message`` field in it."""
    text = message if str(status) in message else f"Error code: {status} - {message}"
    if isinstance(body, dict) and isinstance(body.get("message"), str):
        return text
    if body is not None:
        body_text = body if isinstance(body, str) else json.dumps(body, default=str)
        if body_text and body_text not in text:
            text += f" - {body_text[:500]}"
    return text


def schema_instructions(schema: dict[str, Any]) -> str:
    """The text that asks for the answer schema in the prompt (structured modes other than ``json_schema``)."""
    schema_text = json.dumps(schema, separators=(", ", ": "))
    return f"Answer with one JSON object only (no prose, no code fences) that follows this JSON schema:\n{schema_text}"


def _feedback_text(feedback: str) -> str:
    return (
        f"Your previous answer was invalid: {feedback}\n"
        "Reply with the corrected JSON object only, following the schema, with no other text."
    )


class OpenAICompatBackend:
    """Answers phase requests with a vision-language model behind an OpenAI-compatible endpoint.

    Args:
        model: the model name the server knows.
        base_url: the endpoint, e.g. ``http://localhost:8000/v1``; None: the SDK's default (OpenAI).
        api_key: the API key; None for local servers that need none (a placeholder is sent).
        config: temperature, seed, max_tokens, timeout_s.
        structured: how the answer schema is requested (see the module docstring); ``auto`` finds out.

    Raises:
        MissingExtraError: the ``openai`` package is not installed.
        ConfigError: ``structured`` is not one of the modes.

    The backend is safe to share between threads; close it with :meth:`close` (or use it as a context manager).
    """

    name = "openai"
    visual = True

    def __init__(
        self,
        *,
        model: str,
        base_url: str | None,
        api_key: str | None,
        config: ReasonConfig,
        structured: StructuredMode = "auto",
    ) -> None:
        if structured not in get_args(StructuredMode):
            raise ConfigError(f"structured must be one of {list(get_args(StructuredMode))}, got {structured!r}")
        if not model:
            raise ConfigError(f"model must be a non-empty model name, got {model!r}")
        self._openai = _import_openai()
        self.model = model
        self.base_url = base_url
        self.config = config
        self.structured: StructuredMode = structured
        self._client: openai.OpenAI = self._openai.OpenAI(
            api_key=api_key or API_KEY_PLACEHOLDER,
            base_url=base_url,
            max_retries=0,
            timeout=config.timeout_s,
        )
        self._lock = threading.Lock()
        self._resolved: str | None = None if structured == "auto" else structured

    # ------------------------------------------------------------------ Backend protocol
    def generation_params(self) -> dict[str, Any]:
        """Temperature, seed, max_tokens and the configured structured mode (part of the cache key).

        They are those of a single answer, whatever ``config.samples``: the temperature is ``config.temperature``
        and the seed the base seed. What a request is sent with is :meth:`PhaseRequest.sent_params` of these: one
        of K > 1 sampled answers carries its own temperature (``sample_temperature``) and sample k sends seed
        ``seed + k`` (its cache key holds k); the inventory request, one answer whatever K, is sent as they are.
        """
        return {
            "temperature": self.config.temperature,
            "seed": self.config.seed,
            "max_tokens": self.config.max_tokens,
            "structured": self.structured,
        }

    @property
    def structured_mode(self) -> str | None:
        """The request shape in use: the configured one, or what ``auto`` settled on (None: not yet known)."""
        with self._lock:
            return self._resolved

    def complete(self, request: PhaseRequest, *, feedback: str | None = None) -> BackendReply:
        """Ask the model about one phase.

        Args:
            request: the phase request (system and user prompts, JPEG triptychs, answer schema).
            feedback: the validation error of the previous reply; the re-ask quotes it and asks for
                corrected JSON only.

        Returns:
            The reply text unparsed (the caller runs :func:`~phaselabel.reason.schema.parse_answer`), the
            server's token counts, the wall time of the call, the answering model and the structured mode.

        Raises:
            BackendError: the call failed; ``retryable`` is True for 429, 408, 5xx, timeouts and connection errors.
        """
        with self._lock:
            chain = (self._resolved,) if self._resolved is not None else AUTO_CHAIN
        rejected: list[tuple[str, str]] = []
        for position, mode in enumerate(chain):
            try:
                reply = self._request(request, feedback, mode)
            except BackendError as exc:
                last = position == len(chain) - 1
                if self.structured == "auto" and not last and self._rejects_format(exc):
                    logger.debug("%s rejected structured mode %s: %s", self._where(), mode, exc)
                    rejected.append((mode, exc.server_text if isinstance(exc, _StatusError) else str(exc)))
                    continue
                if rejected and exc.status in (400, 422):
                    tried = ", ".join(m for m, _ in rejected)
                    raise BackendError(
                        f"{exc} (after the server also rejected structured modes {tried})",
                        retryable=exc.retryable,
                        retry_after_s=exc.retry_after_s,
                        status=exc.status,
                    ) from exc
                raise
            if rejected:
                self._settle(mode, rejected)
            elif self.structured == "auto":
                with self._lock:
                    if self._resolved is None:
                        self._resolved = mode
            return reply
        raise AssertionError("unreachable: the last mode either returns or raises")  # pragma: no cover

    def preflight(self) -> None:
        """Check before any episode that the server answers, accepts the key and serves the model.

        Asks ``GET /models`` (cheap, no tokens); a server without that route is asked one tiny text
        completion instead.

        Raises:
            BackendError: the server cannot be reached, refuses the key, or does not serve the model;
                the message says which and what to check.
        """
        oai = self._openai
        where = self._where()
        try:
            served = [m.id for m in self._client.models.list()]
        except oai.APIConnectionError as exc:
            cause = exc.__cause__ or exc.__context__
            detail = f": {type(cause).__name__}: {cause}" if cause is not None else ""
            raise BackendError(
                f"cannot reach the model server at {self.base_url or 'the OpenAI API'}{detail} "
                "(is it running, and is --base-url right?)",
                retryable=False,
            ) from exc
        except oai.APIStatusError as exc:
            status = int(exc.status_code)
            if status in (401, 403):
                raise BackendError(
                    f"{where}: the server refused the API key ({_server_text(status, exc.message, exc.body)}); "
                    "check --api-key-env and the key it names",
                    retryable=False,
                    status=status,
                ) from exc
            if status not in (404, 405, 501):
                raise BackendError(
                    f"{where}: {_server_text(status, exc.message, exc.body)}", retryable=False, status=status
                ) from exc
            self._ping()
            return
        except oai.OpenAIError as exc:
            raise BackendError(f"{where}: {type(exc).__name__}: {exc}", retryable=False) from exc
        if served and self.model not in served:
            shown = ", ".join(served[:10]) + (" …" if len(served) > 10 else "")
            raise BackendError(
                f"{where}: the server does not serve this model (it serves: {shown}); check --model",
                retryable=False,
                status=404,
            )

    def _ping(self) -> None:
        """One tiny text completion: the check for servers without ``GET /models``."""
        try:
            self._client.chat.completions.create(
                model=self.model, messages=[{"role": "user", "content": "ping"}], max_tokens=1
            )
        except self._openai.OpenAIError as exc:
            raise self._backend_error(exc, None) from exc

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Close the HTTP connections."""
        self._client.close()

    def __enter__(self) -> OpenAICompatBackend:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"OpenAICompatBackend(model={self.model!r}, base_url={self.base_url!r}, structured={self.structured!r})"

    # ------------------------------------------------------------------ internals
    def _where(self) -> str:
        return f"model {self.model!r} at {self.base_url or 'the OpenAI API'}"

    def _settle(self, mode: str, rejected: list[tuple[str, str]]) -> None:
        with self._lock:
            if self._resolved is not None:
                return
            self._resolved = mode
        reasons = "; ".join(f"{m}: {why}" for m, why in rejected)
        logger.warning(
            "%s does not take structured output %s (%s); using %s from now on",
            self._where(),
            " or ".join(m for m, _ in rejected),
            reasons,
            mode,
        )

    @staticmethod
    def _rejects_format(exc: BackendError) -> bool:
        if not isinstance(exc, _StatusError) or exc.status not in (400, 422):
            return False
        text = exc.server_text.lower()
        return any(word in text for word in _FORMAT_WORDS)

    def _messages(self, request: PhaseRequest, feedback: str | None, mode: str) -> list[dict[str, Any]]:
        content: list[dict[str, Any]] = [{"type": "text", "text": request.prompt}]
        if mode != "json_schema":
            content.append({"type": "text", "text": schema_instructions(request.schema)})
        times = request.image_times_s
        for number, image in enumerate(request.images, start=1):
            label = f"Picture {number}" + (f" at {times[number - 1]:.2f} s:" if number <= len(times) else ":")
            content.append({"type": "text", "text": label})
            url = "data:image/jpeg;base64," + base64.b64encode(image).decode("ascii")
            content.append({"type": "image_url", "image_url": {"url": url}})
        if feedback is not None:
            content.append({"type": "text", "text": _feedback_text(feedback)})
        return [{"role": "system", "content": request.system}, {"role": "user", "content": content}]

    def _request(self, request: PhaseRequest, feedback: str | None, mode: str) -> BackendReply:
        params = request.sent_params(self.generation_params())
        kwargs: dict[str, Any] = {
            "model": self.model,
            "messages": self._messages(request, feedback, mode),
            "temperature": params["temperature"],
            "max_tokens": params["max_tokens"],
        }
        if params["seed"] is not None:
            kwargs["seed"] = params["seed"] + request.sample
        if mode == "json_schema":
            kwargs["response_format"] = {
                "type": "json_schema",
                "json_schema": {"name": SCHEMA_NAME, "schema": request.schema, "strict": True},
            }
        elif mode == "json_object":
            kwargs["response_format"] = {"type": "json_object"}
        elif mode == "guided_json":
            kwargs["extra_body"] = {"guided_json": request.schema}
        started = time.perf_counter()
        try:
            response: ChatCompletion = self._client.chat.completions.create(**kwargs)
        except self._openai.OpenAIError as exc:
            raise self._backend_error(exc, request) from exc
        latency_s = time.perf_counter() - started
        return self._reply(response, request, mode, latency_s)

    def _reply(self, response: Any, request: PhaseRequest, mode: str, latency_s: float) -> BackendReply:
        choices = getattr(response, "choices", None)
        if not choices:
            raise BackendError(
                f"{self._where()}: {self._phase(request)}: the server's reply has no choices: {str(response)[:300]!r}",
                retryable=False,
            )
        message = choices[0].message
        usage = getattr(response, "usage", None)
        return BackendReply(
            text=message.content or "",
            usage=Usage(
                tokens_in=int(getattr(usage, "prompt_tokens", 0) or 0),
                tokens_out=int(getattr(usage, "completion_tokens", 0) or 0),
            ),
            latency_s=latency_s,
            model=getattr(response, "model", None) or self.model,
            structured=mode,
        )

    @staticmethod
    def _phase(request: PhaseRequest) -> str:
        """What the request is, for error texts: a phase of an episode, or an episode's inventory request."""
        if request.is_inventory:
            return f"the object-inventory request of episode {request.episode_id!r}"
        return f"episode {request.episode_id!r} phase {request.phase_index}"

    def _backend_error(self, exc: Exception, request: PhaseRequest | None) -> BackendError:
        oai = self._openai
        where = self._where() if request is None else f"{self._where()}: {self._phase(request)}"
        if isinstance(exc, oai.APITimeoutError):
            return BackendError(f"{where}: no answer within {self.config.timeout_s:g} s (timeout)", retryable=True)
        if isinstance(exc, oai.APIConnectionError):
            cause = exc.__cause__ or exc.__context__
            detail = f" ({type(cause).__name__}: {cause})" if cause is not None else ""
            return BackendError(f"{where}: connection failed: {exc}{detail}", retryable=True)
        if isinstance(exc, oai.APIStatusError):
            status = int(exc.status_code)
            text = _server_text(status, exc.message, exc.body)
            return _StatusError(
                f"{where}: {text}",
                server_text=text,
                retryable=status >= 500 or status in _RETRYABLE_STATUS,
                retry_after_s=_parse_retry_after(exc.response.headers),
                status=status,
            )
        return BackendError(f"{where}: {type(exc).__name__}: {exc}", retryable=False)
