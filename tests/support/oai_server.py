"""A small, real OpenAI-compatible HTTP server for tests and benches (127.0.0.1 only, stdlib only).

It speaks enough of the chat-completions API for the official ``openai`` SDK: ``POST /v1/chat/completions``
and ``GET /v1/models``. Every chat request is recorded (body, headers, decoded JPEG images, the user prompt
text) and checked against what phaselabel promises to send; a scripted list of faults makes it misbehave
one request at a time.

Faults (consumed one per chat request, in order, then ``"ok"`` forever):

- ``"ok"``: a normal answer from ``answer`` (default :func:`default_answer`).
- ``"429"`` / ``("429", 2.0)``: HTTP 429, with ``Retry-After: 2`` when a number is given; a string is sent as
  the ``Retry-After`` value verbatim (e.g. an HTTP date).
- ``"500"``: HTTP 500. Any other status works in the tuple form: ``("503",)``, ``("400", "message")``; a number
  as the second item is sent as ``Retry-After`` and a string (for statuses other than 429) as the message.
- ``"hang"`` / ``("hang", 5.0)``: wait that long (default 30 s, cut short by :meth:`stop`), then answer normally.
- ``"malformed"``: 200 with reply text that is not valid JSON (``("malformed", text)`` sends ``text``).
- ``"schema_break"``: 200 with a JSON object that breaks the answer schema (``("schema_break", obj)``).
- ``"bad_object"``: 200 with a valid answer whose ``left.object`` is outside the inventory, ``"unicorn"`` by
  default (``("bad_object", "name")``).
- ``("drop",)``: close the connection without answering (the SDK raises a connection error).

``reject_structured=["json_schema", …]`` makes the server answer 400
``{"error": {"message": "response_format json_schema is not supported"}}`` to every request that uses one of
those modes (``json_schema``, ``json_object``, ``guided_json``, ``none``); such requests are recorded but
consume no fault.

Checks (``check=True``), written to :attr:`RecordedRequest.problems`: a model name; at least one image part;
every image a ``data:image/jpeg;base64,`` URL that decodes to a JPEG wider than tall (a triptych); the answer
schema in ``response_format`` (``json_schema``), in ``guided_json``, or — for ``json_object`` and ``none`` —
written into the prompt; and, for every phase prompt that does not contain ``"first phase"``, the previous
answer (a JSON object with a string ``"summary"``) in the prompt text.

An episode's inventory call (its schema asks for ``objects``, not ``summary``) is recorded with
``kind="inventory"``; its default answer is :data:`DEFAULT_OBJECTS`.
"""

from __future__ import annotations

import base64
import hashlib
import io
import json
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any, Literal

__all__ = [
    "DEFAULT_OBJECTS",
    "Fault",
    "OpenAITestServer",
    "RecordedRequest",
    "answer_dict",
    "default_answer",
    "schema_inventory",
]

Fault = Literal["ok", "429", "500", "hang", "malformed", "schema_break", "bad_object"] | tuple[Any, ...]

#: Verbs the default answer picks from (by a hash of the prompt).
VERBS = ("reach", "grasp", "lift", "carry", "place", "release", "retract", "hold", "idle")
_EVENTS = {"grasp": "ACQUIRE", "release": "RELEASE", "hold": "STABLE", "idle": "STABLE"}
_HOLDING_VERBS = {"grasp", "lift", "carry", "place", "hold"}
_CONTACT_VERBS = _HOLDING_VERBS | {"release"}
_JPEG_DATA_URL = "data:image/jpeg;base64,"
_DEFAULT_HANG_S = 30.0
_MODES = ("json_schema", "json_object", "guided_json", "none")
MALFORMED_TEXT = '{"summary": "the left arm reaches for the cup", "left": {"verb": "reach",, }'
SCHEMA_BREAK = {
    "summary": "the left arm grabs the cup",
    "left": {"verb": "grab", "object": None, "contact": "maybe", "event": "GRAB"},
    "right": {"verb": "idle", "object": None, "contact": False, "event": "STABLE"},
}
BAD_OBJECT = "unicorn"
#: What the default answer to an inventory call lists.
DEFAULT_OBJECTS = ("cup", "box", "table")


@dataclass
class RecordedRequest:
    """One chat-completions request as the server saw it.

    Attributes:
        body: the JSON body.
        headers: the HTTP headers, names lower-cased.
        problems: what the checks found wrong (empty when all is well or ``check=False``).
        prompt_text: the text of the user messages, parts joined with newlines.
        images: the decoded JPEG bytes of every image part that decoded.
        structured: the structured-output mode the request used: ``json_schema``, ``json_object``,
            ``guided_json`` or ``none``.
        schema: the answer schema found in the request (body or prompt), or None.
        fault: the fault applied to it (``"ok"``, ``"429"``, …; ``"rejected"`` for ``reject_structured``).
        kind: ``phase`` for a phase request, ``inventory`` for an episode's inventory call.
    """

    body: dict[str, Any]
    headers: dict[str, str]
    problems: list[str] = field(default_factory=list)
    prompt_text: str = ""
    images: list[bytes] = field(default_factory=list)
    structured: str = "none"
    schema: dict[str, Any] | None = None
    fault: str = "ok"
    kind: Literal["phase", "inventory"] = "phase"


# ---------------------------------------------------------------------------------------------- answers
def schema_inventory(request: RecordedRequest) -> list[str]:
    """The object names the request's schema allows (``left.object`` enum without null); empty when none."""
    try:
        enum = request.schema["properties"]["left"]["properties"]["object"]["enum"]  # type: ignore[index]
    except (KeyError, TypeError):
        return []
    return [name for name in enum if isinstance(name, str)]


def default_answer(request: RecordedRequest) -> dict[str, Any]:
    """A valid PhaseAnswer, a pure function of the prompt text and the schema's inventory.

    Verbs come from :data:`VERBS` by a SHA-256 of the prompt, objects from the inventory (null without one),
    so identical requests get identical answers. An inventory call gets ``{"objects": DEFAULT_OBJECTS}``.
    """
    if request.kind == "inventory":
        return {"objects": list(DEFAULT_OBJECTS)}
    digest = hashlib.sha256(request.prompt_text.encode("utf-8")).digest()
    inventory = schema_inventory(request)

    def arm(i: int) -> dict[str, Any]:
        verb = VERBS[digest[i] % len(VERBS)]
        obj = inventory[digest[i + 2] % len(inventory)] if inventory and verb != "idle" else None
        return {
            "verb": verb,
            "object": obj,
            "contact": obj is not None and verb in _CONTACT_VERBS,
            "event": _EVENTS.get(verb, "OTHERS"),
        }

    left, right = arm(0), arm(1)
    held_left = left["object"] if left["verb"] in _HOLDING_VERBS else None
    held_right = right["object"] if right["verb"] in _HOLDING_VERBS else None
    summary = f"The left arm does '{left['verb']}' and the right arm does '{right['verb']}'."
    return answer_dict(summary, left, right, held_left, held_right)


def answer_dict(
    summary: str, left: dict[str, Any], right: dict[str, Any], held_left: str | None, held_right: str | None
) -> dict[str, Any]:
    """A PhaseAnswer as JSON: the summary, both arm answers and what each hand holds (no nav target)."""
    return {
        "summary": summary,
        "nav_target": None,
        "left": left,
        "right": right,
        "holding": {
            "left": held_left,
            "right": held_right,
            "same_object": held_left is not None and held_left == held_right,
        },
    }


# ---------------------------------------------------------------------------------------------- inspection
def _top_level_json_objects(text: str) -> list[dict[str, Any]]:
    """Every JSON object embedded in ``text`` (outermost ones only)."""
    decoder = json.JSONDecoder()
    found: list[dict[str, Any]] = []
    i = text.find("{")
    while i >= 0:
        try:
            value, end = decoder.raw_decode(text, i)
        except json.JSONDecodeError:
            i = text.find("{", i + 1)
            continue
        if isinstance(value, dict):
            found.append(value)
        i = text.find("{", end)
    return found


def _has_answer(value: Any) -> bool:
    """A dict anywhere in ``value`` with a string ``summary`` (an answer, not a schema)."""
    if isinstance(value, dict):
        if isinstance(value.get("summary"), str):
            return True
        return any(_has_answer(v) for v in value.values())
    if isinstance(value, list):
        return any(_has_answer(v) for v in value)
    return False


def _is_answer_schema(value: Any) -> bool:
    return isinstance(value, dict) and isinstance(value.get("properties"), dict) and "summary" in value["properties"]


def _is_inventory_schema(value: Any) -> bool:
    return isinstance(value, dict) and isinstance(value.get("properties"), dict) and "objects" in value["properties"]


def _structured_mode(body: dict[str, Any]) -> str:
    fmt = body.get("response_format")
    if isinstance(fmt, dict) and fmt.get("type") in ("json_schema", "json_object"):
        return str(fmt["type"])
    if "guided_json" in body:
        return "guided_json"
    return "none"


def _inspect(body: dict[str, Any], headers: dict[str, str]) -> RecordedRequest:
    """Record a request and list what is wrong with it."""
    record = RecordedRequest(body=body, headers=headers, structured=_structured_mode(body))
    problems = record.problems
    model = body.get("model")
    if not isinstance(model, str) or not model:
        problems.append(f"no model name (got {model!r})")
    messages = body.get("messages")
    if not isinstance(messages, list) or not messages:
        problems.append("no messages")
        messages = []
    texts: list[str] = []
    image_parts = 0
    for message in messages:
        if not isinstance(message, dict) or message.get("role") != "user":
            continue
        content = message.get("content")
        parts = [{"type": "text", "text": content}] if isinstance(content, str) else content
        for part in parts if isinstance(parts, list) else []:
            if not isinstance(part, dict):
                continue
            if part.get("type") == "text" and isinstance(part.get("text"), str):
                texts.append(part["text"])
            elif part.get("type") == "image_url":
                image_parts += 1
                _check_image(part, image_parts, record)
    record.prompt_text = "\n".join(texts)
    if image_parts == 0:
        problems.append("no image part in the user message")

    in_prompt = [
        obj
        for obj in _top_level_json_objects(record.prompt_text)
        if _is_answer_schema(obj) or _is_inventory_schema(obj)
    ]
    mode = record.structured
    if mode == "json_schema":
        spec = body["response_format"].get("json_schema")
        schema = spec.get("schema") if isinstance(spec, dict) else None
        if not isinstance(spec, dict) or not spec.get("name"):
            problems.append("response_format json_schema has no name")
    elif mode == "guided_json":
        schema = body.get("guided_json")
        if isinstance(schema, str):
            try:
                schema = json.loads(schema)
            except json.JSONDecodeError:
                schema = None
    else:
        schema = in_prompt[0] if in_prompt else None
    if _is_answer_schema(schema) or _is_inventory_schema(schema):
        record.schema = schema
        record.kind = "phase" if _is_answer_schema(schema) else "inventory"
    else:
        where = "in the prompt" if mode in ("json_object", "none") else f"in the {mode} field"
        problems.append(f"structured mode {mode}: no answer schema {where}")

    if (
        record.kind == "phase"
        and "first phase" not in record.prompt_text.lower()
        and not any(_has_answer(obj) for obj in _top_level_json_objects(record.prompt_text))
    ):
        problems.append("not the first phase, but the previous answer (JSON with 'summary') is not in the prompt")
    return record


def _check_image(part: dict[str, Any], number: int, record: RecordedRequest) -> None:
    from PIL import Image

    image_url = part.get("image_url")
    url = image_url.get("url") if isinstance(image_url, dict) else None
    if not isinstance(url, str) or not url.startswith(_JPEG_DATA_URL):
        record.problems.append(f"image {number}: not a JPEG data URL ({str(url)[:40]!r})")
        return
    try:
        data = base64.b64decode(url[len(_JPEG_DATA_URL) :], validate=True)
        with Image.open(io.BytesIO(data)) as img:
            fmt, (width, height) = img.format, img.size
            img.load()
    except Exception as exc:
        record.problems.append(f"image {number}: does not decode ({type(exc).__name__}: {exc})")
        return
    record.images.append(data)
    if fmt != "JPEG":
        record.problems.append(f"image {number}: format {fmt}, not JPEG")
    if width <= height:
        record.problems.append(f"image {number}: {width}x{height} is not a triptych (width must exceed height)")


# ---------------------------------------------------------------------------------------------- server
def _normalise(fault: Fault) -> tuple[str, Any]:
    kind: str
    arg: Any
    if isinstance(fault, str):
        kind, arg = fault, None
    elif isinstance(fault, tuple) and fault:
        kind, arg = str(fault[0]), (fault[1] if len(fault) > 1 else None)
    else:
        raise ValueError(f"a fault is a name or a (name, argument) tuple, got {fault!r}")
    if kind not in ("ok", "hang", "malformed", "schema_break", "bad_object", "drop") and not (
        kind.isdigit() and 400 <= int(kind) <= 599
    ):
        raise ValueError(f"unknown fault {fault!r}")
    return kind, arg


class _HTTPServer(ThreadingHTTPServer):
    daemon_threads = True
    owner: OpenAITestServer

    def handle_error(self, request: Any, client_address: Any) -> None:
        """Connection errors from clients that gave up are expected; everything else is kept for the test."""
        import sys

        exc = sys.exc_info()[1]
        if not isinstance(exc, (ConnectionError, TimeoutError)):
            self.owner.errors.append(repr(exc))


class _Handler(BaseHTTPRequestHandler):
    server: _HTTPServer
    server_version = "phaselabel-oai-test/1"

    def log_message(self, format: str, *args: Any) -> None:
        """Silence the per-request log lines."""

    def _refused(self) -> bool:
        """Answer 401 (and say so) when the server wants a key this request does not carry."""
        key = self.server.owner.api_key
        if key is None or self.headers.get("Authorization") == f"Bearer {key}":
            return False
        self.send_json(401, {"error": {"message": "Incorrect API key provided", "type": "invalid_request_error"}})
        return True

    def do_GET(self) -> None:
        if self._refused():
            return
        if self.path.rstrip("/") == "/v1/models":
            model = self.server.owner.model
            payload = {"object": "list", "data": [{"id": model, "object": "model", "created": 0, "owned_by": "test"}]}
            self.send_json(200, payload)
        else:
            self.send_json(404, {"error": {"message": f"no route GET {self.path}", "type": "not_found"}})

    def do_POST(self) -> None:
        if self._refused():
            return
        if self.path.rstrip("/") != "/v1/chat/completions":
            self.send_json(404, {"error": {"message": f"no route POST {self.path}", "type": "not_found"}})
            return
        try:
            self.server.owner._chat(self)
        except (ConnectionError, TimeoutError):
            pass
        except Exception as exc:  # a bug in the test server: make it loud in the test, not on stderr
            self.server.owner.errors.append(repr(exc))
            self.send_json(500, {"error": {"message": f"test server bug: {exc!r}", "type": "server_error"}})

    def send_json(self, status: int, payload: Any, headers: Sequence[tuple[str, str]] = ()) -> None:
        data = json.dumps(payload).encode("utf-8")
        try:
            self.send_response(status)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            for name, value in headers:
                self.send_header(name, value)
            self.end_headers()
            self.wfile.write(data)
        except (ConnectionError, TimeoutError, ValueError):
            pass  # the client gave up (timeout) or the server is closing


def _retry_after_value(arg: Any) -> str:
    if isinstance(arg, bool) or not isinstance(arg, (int, float)):
        return str(arg)
    return str(int(arg)) if float(arg).is_integer() else repr(float(arg))


class OpenAITestServer:
    """A real HTTP server on ``127.0.0.1`` (a free port) that answers like an OpenAI-compatible endpoint.

    Args:
        answer: makes the reply of an ``"ok"`` request from its record: a dict (sent as JSON) or the reply
            text itself; default :func:`default_answer`.
        faults: the fault script (see the module docstring).
        latency_s: wait this long before handling every chat request, seconds.
        model: the model name the server reports (``/v1/models`` and every reply).
        reject_structured: structured modes answered with 400 (``json_schema``, ``json_object``,
            ``guided_json``, ``none``).
        check: run the request checks (problems go to :attr:`RecordedRequest.problems`).
        api_key: when set, every request without ``Authorization: Bearer <api_key>`` gets 401.

    Attributes:
        url: ``http://127.0.0.1:PORT/v1`` once started.
        requests: every chat request, in arrival order.
        errors: exceptions the server itself raised (should stay empty).

    Thread safe; use it as a context manager or call :meth:`start` and :meth:`stop`.
    """

    def __init__(
        self,
        *,
        answer: Callable[[RecordedRequest], dict[str, Any] | str] | None = None,
        faults: Sequence[Fault] = (),
        latency_s: float = 0.0,
        model: str = "test-vl",
        reject_structured: Sequence[str] = (),
        check: bool = True,
        api_key: str | None = None,
    ) -> None:
        unknown = [mode for mode in reject_structured if mode not in _MODES]
        if unknown:
            raise ValueError(f"reject_structured takes modes from {list(_MODES)}, got {unknown}")
        self.answer = answer if answer is not None else default_answer
        self.latency_s = latency_s
        self.model = model
        self.reject_structured = frozenset(reject_structured)
        self.check = check
        self.api_key = api_key
        self.url = ""
        self.requests: list[RecordedRequest] = []
        self.errors: list[str] = []
        self._faults: deque[tuple[str, Any]] = deque(_normalise(f) for f in faults)
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._httpd: _HTTPServer | None = None
        self._thread: threading.Thread | None = None
        self._count = 0

    # ------------------------------------------------------------------ lifetime
    def start(self) -> OpenAITestServer:
        """Bind a free port on 127.0.0.1 and serve in a background thread; returns ``self``."""
        if self._httpd is not None:
            return self
        self._stopping.clear()
        httpd = _HTTPServer(("127.0.0.1", 0), _Handler)
        httpd.owner = self
        self._httpd = httpd
        self._thread = threading.Thread(
            target=httpd.serve_forever, kwargs={"poll_interval": 0.05}, name="oai-test-server", daemon=True
        )
        self._thread.start()
        self.url = f"http://127.0.0.1:{httpd.server_address[1]}/v1"
        return self

    def stop(self) -> None:
        """Stop serving, end hung requests early, close the socket."""
        httpd, thread = self._httpd, self._thread
        if httpd is None:
            return
        self._stopping.set()
        httpd.shutdown()
        httpd.server_close()
        if thread is not None:
            thread.join(timeout=5.0)
        self._httpd = self._thread = None

    def __enter__(self) -> OpenAITestServer:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    def add_faults(self, faults: Sequence[Fault]) -> None:
        """Append to the fault script (after those not yet consumed)."""
        normalised = [_normalise(f) for f in faults]
        with self._lock:
            self._faults.extend(normalised)

    # ------------------------------------------------------------------ handling
    def _chat(self, handler: _Handler) -> None:
        length = int(handler.headers.get("Content-Length") or 0)
        raw = handler.rfile.read(length)
        headers = {name.lower(): value for name, value in handler.headers.items()}
        try:
            body = json.loads(raw)
        except json.JSONDecodeError as exc:
            body = None
            message = f"request body is not JSON: {exc}"
        else:
            message = "request body must be a JSON object"
        if not isinstance(body, dict):
            with self._lock:
                self.requests.append(RecordedRequest(body={}, headers=headers, problems=[message], fault="rejected"))
            handler.send_json(400, {"error": {"message": message, "type": "invalid_request_error"}})
            return
        record = _inspect(body, headers)
        if not self.check:
            record.problems.clear()
        with self._lock:
            self.requests.append(record)
        if self.latency_s > 0:
            self._stopping.wait(self.latency_s)
        if record.structured in self.reject_structured:
            record.fault = "rejected"
            error = {
                "message": f"response_format {record.structured} is not supported",
                "type": "invalid_request_error",
            }
            handler.send_json(400, {"error": error})
            return
        with self._lock:
            kind, arg = self._faults.popleft() if self._faults else ("ok", None)
            self._count += 1
            number = self._count
        record.fault = kind
        if kind.isdigit():
            self._send_status(handler, int(kind), arg)
            return
        if kind == "drop":
            handler.close_connection = True
            return
        if kind == "hang":
            self._stopping.wait(_DEFAULT_HANG_S if arg is None else float(arg))
        if kind == "malformed":
            text = MALFORMED_TEXT if arg is None else str(arg)
        elif kind == "schema_break":
            broken = SCHEMA_BREAK if arg is None else arg
            text = broken if isinstance(broken, str) else json.dumps(broken)
        else:
            reply = self.answer(record)
            if kind == "bad_object":
                reply = default_answer(record) if isinstance(reply, str) else dict(reply)
                reply["left"] = {**reply["left"], "object": BAD_OBJECT if arg is None else str(arg)}
            text = reply if isinstance(reply, str) else json.dumps(reply)
        handler.send_json(200, self._completion(body, record, text, number))

    def _send_status(self, handler: _Handler, status: int, arg: Any) -> None:
        headers: list[tuple[str, str]] = []
        message = {429: "rate limit reached (test server)", 500: "internal server error (test server)"}.get(
            status, f"error {status} (test server)"
        )
        if arg is not None and (status == 429 or not isinstance(arg, str)):
            headers.append(("Retry-After", _retry_after_value(arg)))
        elif isinstance(arg, str):
            message = arg
        kind = "rate_limit_error" if status == 429 else ("server_error" if status >= 500 else "invalid_request_error")
        handler.send_json(status, {"error": {"message": message, "type": kind, "code": status}}, headers)

    def _completion(self, body: dict[str, Any], record: RecordedRequest, text: str, number: int) -> dict[str, Any]:
        all_text = 0
        n_images = 0
        for message in body.get("messages") or []:
            content = message.get("content") if isinstance(message, dict) else None
            if isinstance(content, str):
                all_text += len(content)
            elif isinstance(content, list):
                for part in content:
                    if isinstance(part, dict) and part.get("type") == "text":
                        all_text += len(str(part.get("text", "")))
                    elif isinstance(part, dict) and part.get("type") == "image_url":
                        n_images += 1
        prompt_tokens = all_text // 4 + 85 * n_images
        completion_tokens = max(1, len(text) // 4)
        return {
            "id": f"chatcmpl-test-{number}",
            "object": "chat.completion",
            "created": int(time.time()),
            "model": self.model,
            "choices": [
                {
                    "index": 0,
                    "message": {"role": "assistant", "content": text},
                    "finish_reason": "stop",
                    "logprobs": None,
                }
            ],
            "usage": {
                "prompt_tokens": prompt_tokens,
                "completion_tokens": completion_tokens,
                "total_tokens": prompt_tokens + completion_tokens,
            },
        }
