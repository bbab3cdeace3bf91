"""The review web app (design §5): a Starlette application serving the page, labels, videos and answers.

Routes (every error is JSON ``{"error": message, "status": code}``):

``GET /``                                   the page (``static/index.html``); ``/static/*`` its script and style
``GET /api/study``                          questions, answer choices, profile levels, clip and episode counts
``POST /api/reviewers``                     ``{"reviewer_id", "name"?}``: register (or resume) a reviewer
``GET /api/reviewers/{id}``                 the reviewer, profile and clips in order with progress
``PUT /api/reviewers/{id}/profile``         ``{"robotics_experience", "annotation_experience", "dataset_familiarity"}``
``GET /api/reviewers/{id}/answers/{clip}``  the reviewer's answers to one clip
``POST /api/answers``                       ``{"reviewer_id", "clip_id", "answers": {question: answer}, "client_id"?}``
``GET /api/corrections/{id}/{index}``       the reviewer's log for an episode and the corrected rows it gives
``POST /api/corrections``                   ``{"reviewer_id", "clip_id", "stream", "row", "action", "payload",
                                            "client_id", "expect"?}``: append one correction (once per client id)
``GET /api/episodes/{index}``               streams (with frames, confidence and reasons), phases, events, reference
                                            annotations, cameras, the object inventory and the verb lexicon
``GET /video/{index}/{camera}.mp4``         H.264 video of one camera (range requests)
``GET /api/export.json``, ``/api/export.csv`` every answer

Bound to a loopback address the app accepts only loopback ``Host`` headers (no DNS rebinding); bound
elsewhere it needs the access token on every request (``Authorization: Bearer``, ``X-Review-Token``,
``?token=`` or the cookie set when the page is opened with ``?token=``).
"""

from __future__ import annotations

import asyncio
import ipaddress
import json
import logging
import re
import secrets
import threading
from collections.abc import Awaitable, Callable, MutableMapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar
from urllib.parse import parse_qs

from pydantic import BaseModel, ConfigDict, Field, ValidationError
from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from phaselabel.aggregate.lexicon import LEXICON
from phaselabel.datasets.base import EpisodeSource
from phaselabel.errors import ConfigError
from phaselabel.layout import episode_dir
from phaselabel.review.corrections import EDIT_ACTIONS, FLAGS, LABEL_FIELDS, kinds_of
from phaselabel.review.export import answers_csv, answers_json
from phaselabel.review.media import VideoCache
from phaselabel.review.schema import ANSWERS, CORRECTION_ACTIONS, EXPERIENCE_LEVELS, FAMILIARITY, QUESTIONS
from phaselabel.review.study import (
    ClipConfig,
    PlaybackConfig,
    ReviewError,
    Study,
    build_clips,
    labelled_episodes,
    meta_for,
    row_confidence,
)

__all__ = ["MAX_BODY_BYTES", "ReviewApp", "create_app", "is_loopback", "open_review", "serve"]

log = logging.getLogger(__name__)

#: Largest request body accepted, bytes.
MAX_BODY_BYTES = 64 * 1024

STATIC_DIR = Path(__file__).resolve().parent / "static"
_COOKIE = "phaselabel_review_token"
_TOKEN = re.compile(r"^[A-Za-z0-9_-]{8,256}$")
_LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1", "[::1]"})

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]
RouteHandler = Callable[[Request], Awaitable[Response]]
M = TypeVar("M", bound=BaseModel)


def is_loopback(host: str) -> bool:
    """Whether ``host`` (an address or ``localhost``) is a loopback address."""
    if host.strip("[]") in {"localhost", "::1"}:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


# ---------------------------------------------------------------------------------------------- request bodies
class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", str_max_length=4096)


class ReviewerIn(_Strict):
    reviewer_id: str = Field(min_length=1, max_length=64)
    name: str = Field(default="", max_length=200)


class ProfileIn(_Strict):
    robotics_experience: str
    annotation_experience: str
    dataset_familiarity: str


class AnswersIn(_Strict):
    reviewer_id: str = Field(min_length=1, max_length=64)
    clip_id: str = Field(min_length=1, max_length=64)
    answers: dict[str, str] = Field(max_length=len(QUESTIONS))
    client_id: str | None = Field(default=None, max_length=128)


class CorrectionIn(_Strict):
    reviewer_id: str = Field(min_length=1, max_length=64)
    clip_id: str = Field(min_length=1, max_length=64)
    stream: str = Field(min_length=1, max_length=16)
    row: int | None = Field(default=None, ge=0)
    action: str = Field(min_length=1, max_length=16)
    payload: dict[str, Any] = Field(default_factory=dict, max_length=8)
    client_id: str = Field(min_length=1, max_length=128)
    expect: tuple[int, int] | None = None


async def _json_body(request: Request, model: type[M], limit: int) -> M:
    """Read, size-check, parse and validate a JSON request body (413, 415, 400 or 422 on failure)."""
    ctype = request.headers.get("content-type", "")
    if "json" not in ctype.split(";")[0]:
        raise HTTPException(415, f"send the body as application/json, not {ctype or 'no content type'!r}")
    declared = request.headers.get("content-length")
    if declared is not None and (not declared.isdigit() or int(declared) > limit):
        raise HTTPException(413, f"request body is larger than {limit} bytes")
    chunks: list[bytes] = []
    size = 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise HTTPException(413, f"request body is larger than {limit} bytes")
        chunks.append(chunk)
    try:
        data = json.loads(b"".join(chunks))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise HTTPException(400, f"request body is not valid JSON: {exc}") from None
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        detail = "; ".join(f"{'.'.join(str(p) for p in e['loc']) or 'body'}: {e['msg']}" for e in exc.errors())
        raise HTTPException(422, f"invalid {model.__name__.removesuffix('In').lower()}: {detail}") from None


# ---------------------------------------------------------------------------------------------- the app state
@dataclass
class ReviewApp:
    """What the web app serves: a study, the labels folder, the dataset and its video cache."""

    study: Study
    labels_dir: Path
    source: EpisodeSource
    videos: VideoCache
    dataset: str
    playback: PlaybackConfig = field(default_factory=PlaybackConfig)
    _episodes: dict[int, dict[str, Any]] = field(default_factory=dict, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def episode_document(self, index: int) -> dict[str, Any]:
        """Streams, phases, gripper events, reference annotations and cameras of one labelled episode."""
        from phaselabel.export.phases import read_phases
        from phaselabel.export.streams import read_streams

        with self._lock:
            if index in self._episodes:
                return self._episodes[index]
        self.videos.check_episode(index)
        folder = episode_dir(self.labels_dir, index)
        streams = read_streams(folder / "streams.json")
        phases = read_phases(folder / "phases.json") if (folder / "phases.json").is_file() else None
        episode = self.source.load(index)
        try:
            task, fps, duration = episode.task, episode.fps, episode.duration_s
            reference = [
                {"start_s": r.start_s, "end_s": r.end_s, "text": r.text, "level": r.level} for r in episode.reference
            ]
        finally:
            episode.close()
        keep: tuple[str, ...] = ("start_frame", "end_frame", "start_s", "end_s", "kind", "verb", "object")
        keep += ("event", "description", "phase_ids")
        original = self.study.original(index)

        def row_doc(r: Any) -> dict[str, Any]:
            extra = r.model_extra or {}
            reasons = getattr(r, "confidence_reasons", None) or extra.get("confidence_reasons") or []
            return {
                **{k: getattr(r, k) for k in keep},
                "verbs": list(extra.get("verbs") or ([r.verb] if r.verb else [])),
                "gripper_events": [e.model_dump(mode="json", exclude_unset=True) for e in r.gripper_events],
                "provenance": list(r.provenance),
                **r.model_dump(mode="json", include={"composition", "role", "partner", "flags"}),
                "confidence": row_confidence(r),
                "confidence_reasons": [str(x) for x in reasons] if isinstance(reasons, list) else [],
            }

        doc = {
            "episode_index": index,
            "task": task,
            "fps": original.fps,
            "video_fps": fps,
            "n_frames": original.n_frames,
            "duration_s": duration,
            "streams": {name: [row_doc(r) for r in streams.streams[name]] for name in ("left", "right", "base")},
            "objects": [{"name": n, "synonyms": list(syn)} for n, syn in original.objects],
            "holders": [h.model_dump(mode="json") for h in streams.holders],  # the possession graph
            "phases": [
                {"index": p.index, "start_s": p.start_s, "end_s": p.end_s, "label": p.label, "context": p.context}
                for p in (phases.phases if phases else [])
            ],
            "events": [{"arm": e.arm, "kind": e.kind, "t_s": e.t_s} for e in (phases.events if phases else [])],
            "reference": reference,
            "cameras": [{"name": c, "url": f"/video/{index}/{c}.mp4"} for c in self.videos.cameras(index)],
        }
        with self._lock:
            self._episodes[index] = doc
        return doc


def open_review(
    labels_dir: str | Path,
    source: EpisodeSource,
    db_path: str | Path,
    *,
    clip_config: ClipConfig | None = None,
    study: Study | None = None,
    reviewers: tuple[str, ...] = (),
    playback: PlaybackConfig | None = None,
) -> ReviewApp:
    """Open (or set up, on first use) the review study of a labels folder.

    Args:
        labels_dir: the ``phaselabel label`` output folder.
        source: the dataset the labels were made from (for videos, task texts and reference annotations).
        db_path: the review database; a new one is filled with the clips of every labelled episode.
        clip_config: clip lengths for a new study (an existing study keeps its clips).
        study: an open study on ``db_path`` with its own :class:`StudyConfig` (default: a new default one).
        reviewers: reviewer ids to register now (in this order).
        playback: how the page plays clips (default: :class:`PlaybackConfig`'s defaults).

    Raises:
        ReviewError: the labels folder has no labelled episode.
    """
    root = Path(labels_dir)
    episodes = labelled_episodes(root)
    if not episodes:
        raise ReviewError(f"{root} holds no labelled episode (episode_XXXXXX/streams.json); run phaselabel label")
    study = study or Study(db_path, labels_dir=root)
    study.set_labels_dir(root)
    name = getattr(source, "name", "") or str(root)
    if not study.clips:
        tasks: dict[int, str] = {}
        for index in episodes:
            episode = source.load(index)
            try:
                tasks[index] = episode.task
            finally:
                episode.close()
        cfg = clip_config or ClipConfig()
        clips = build_clips(root, dataset=name, tasks=tasks, config=cfg)
        study.set_up(clips, meta_for(labels_dir=root, dataset=name, clip_config=cfg))
        log.info("new study: %d clips from %d episodes", len(clips), len(episodes))
    else:
        known = study.meta().get("labels_dir")
        if known and Path(known) != root.resolve():
            log.warning("the review database was set up for %s, serving labels from %s", known, root.resolve())
    changed = study.refresh_confidence()
    if changed:
        log.info("clip confidence set from the labels for %d clip(s)", changed)
    study_episodes = sorted({c.episode_index for c in study.clips.values()})
    for rid in reviewers:
        study.register(rid)
    return ReviewApp(
        study=study,
        labels_dir=root,
        source=source,
        videos=VideoCache(source, root, episodes=study_episodes),
        dataset=name,
        playback=playback or PlaybackConfig(),
    )


# ---------------------------------------------------------------------------------------------- middleware
def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse({"error": message, "status": status}, status_code=status)


def _host_name(header: str) -> str:
    """The name part of a ``Host`` header (``[::1]:8765`` -> ``[::1]``, ``localhost:80`` -> ``localhost``)."""
    if header.startswith("["):
        return header.split("]")[0] + "]"
    return header.rsplit(":", 1)[0]


class _Guard:
    """ASGI middleware: the access token (when one is set) and, on loopback binds, loopback Host headers."""

    def __init__(self, app: ASGIApp, *, token: str | None, loopback: bool) -> None:
        self.app = app
        self.token = token
        self.loopback = loopback

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        request = Request(scope)
        if self.loopback:
            host = _host_name(request.headers.get("host", ""))
            if host not in _LOOPBACK_NAMES:
                await _error(421, f"host {host!r} is not served; open the page at http://127.0.0.1")(
                    scope, receive, send
                )
                return
        if self.token is None:
            await self.app(scope, receive, send)
            return
        auth = request.headers.get("authorization", "")
        query = parse_qs(scope.get("query_string", b"").decode("latin-1")).get("token", [""])[0]
        given = [
            auth.removeprefix("Bearer ") if auth.startswith("Bearer ") else "",
            request.headers.get("x-review-token", ""),
            query,
            request.cookies.get(_COOKIE, ""),
        ]
        if not any(g and secrets.compare_digest(g.encode(), self.token.encode()) for g in given):
            await _error(401, "an access token is needed: open the link with ?token=... printed by the server")(
                scope, receive, send
            )
            return
        if query and scope["path"] == "/":

            async def send_with_cookie(message: Message) -> None:
                if message["type"] == "http.response.start":
                    headers = list(message.get("headers", []))
                    cookie = f"{_COOKIE}={self.token}; Path=/; HttpOnly; SameSite=Strict"
                    headers.append((b"set-cookie", cookie.encode("latin-1")))
                    message["headers"] = headers
                await send(message)

            await self.app(scope, receive, send_with_cookie)
            return
        await self.app(scope, receive, send)


# ---------------------------------------------------------------------------------------------- the app
def create_app(
    review: ReviewApp, *, token: str | None = None, loopback: bool = True, max_body_bytes: int = MAX_BODY_BYTES
) -> ASGIApp:
    """The ASGI application serving ``review``.

    Args:
        review: the study and its data.
        token: access token every request must carry (8+ letters, digits, ``-`` or ``_``); ``None`` = none
            needed, allowed on loopback binds only.
        loopback: the server is bound to a loopback address (then only loopback Host headers are accepted).
        max_body_bytes: largest request body, bytes.

    Raises:
        ConfigError: no token for a non-loopback bind, or a token that is too short or has other characters.
    """
    if token is None and not loopback:
        raise ConfigError("a server bound to a non-loopback address needs an access token")
    if token is not None and not _TOKEN.match(token):
        raise ConfigError("the access token must be at least 8 letters, digits, '-' or '_'")
    study = review.study

    async def page(request: Request) -> Response:
        return FileResponse(STATIC_DIR / "index.html", media_type="text/html", headers={"Cache-Control": "no-store"})

    async def study_info(request: Request) -> Response:
        return JSONResponse(
            {
                "dataset": review.dataset,
                "questions": list(QUESTIONS),
                "answers": list(ANSWERS),
                "experience_levels": list(EXPERIENCE_LEVELS),
                "familiarity": list(FAMILIARITY),
                "n_clips": len(study.clips),
                "n_episodes": len(review.videos.episodes),
                "max_body_bytes": max_body_bytes,
                "kinds": {s: list(kinds_of(s)) for s in ("left", "right", "base")},
                "verbs": sorted(LEXICON),
                "actions": list(CORRECTION_ACTIONS),
                "edit_actions": list(EDIT_ACTIONS),
                "label_fields": list(LABEL_FIELDS),
                "flags": list(FLAGS),
                "low_confidence": study.config.low_confidence,
                "order": study.config.order,
                "conflict_tolerance_s": study.config.conflict_tolerance_s,
                "playback": review.playback.to_dict(),
            }
        )

    async def register(request: Request) -> Response:
        body = await _json_body(request, ReviewerIn, max_body_bytes)
        return JSONResponse(await run_in_threadpool(study.register, body.reviewer_id, name=body.name))

    async def reviewer(request: Request) -> Response:
        rid = request.path_params["reviewer_id"]
        record = await run_in_threadpool(study.reviewer, rid)
        record["clips"] = await run_in_threadpool(study.assignments, rid)
        return JSONResponse(record)

    async def handed(request: Request) -> Response:
        rid = request.path_params["reviewer_id"]
        return JSONResponse({"clips": await run_in_threadpool(study.handed, rid)})

    async def profile(request: Request) -> Response:
        body = await _json_body(request, ProfileIn, max_body_bytes)
        rid = request.path_params["reviewer_id"]
        return JSONResponse(await run_in_threadpool(lambda: study.set_profile(rid, **body.model_dump())))

    async def clip_answers(request: Request) -> Response:
        rid, cid = request.path_params["reviewer_id"], request.path_params["clip_id"]
        await run_in_threadpool(study.reviewer, rid)
        study.clip(cid)
        return JSONResponse(
            {"reviewer_id": rid, "clip_id": cid, "answers": await run_in_threadpool(study.answers, rid, cid)}
        )

    async def post_answers(request: Request) -> Response:
        body = await _json_body(request, AnswersIn, max_body_bytes)
        stored = await run_in_threadpool(
            lambda: study.save_answers(body.reviewer_id, body.clip_id, body.answers, client_id=body.client_id)
        )
        return JSONResponse(
            {"reviewer_id": body.reviewer_id, "clip_id": body.clip_id, "answers": stored, "client_id": body.client_id}
        )

    async def corrections(request: Request) -> Response:
        rid, index = request.path_params["reviewer_id"], request.path_params["index"]
        state = await run_in_threadpool(study.corrected, rid, index)
        entries = await run_in_threadpool(study.corrections, rid, index)
        return JSONResponse(
            {
                "reviewer_id": rid,
                "episode_index": index,
                "entries": [e.to_dict() for e in entries],
                "streams": state.streams,
                "changed": state.changed,
                "flagged": state.flagged,
                "done": list(state.done),
                "undone": list(state.undone),
                "skipped": [list(x) for x in state.skipped],
            }
        )

    async def post_correction(request: Request) -> Response:
        body = await _json_body(request, CorrectionIn, max_body_bytes)
        stored = await run_in_threadpool(
            lambda: study.append_correction(
                body.reviewer_id,
                body.clip_id,
                stream=body.stream,
                row_index=body.row,
                action=body.action,
                payload=body.payload,
                client_id=body.client_id,
                expect=body.expect,
            )
        )
        return JSONResponse(stored)

    async def episode(request: Request) -> Response:
        return JSONResponse(await run_in_threadpool(review.episode_document, request.path_params["index"]))

    async def video(request: Request) -> Response:
        path = await run_in_threadpool(review.videos.path, request.path_params["index"], request.path_params["camera"])
        return FileResponse(path, media_type="video/mp4", headers={"Cache-Control": "private, max-age=3600"})

    def exporter(render: Callable[[list[dict[str, Any]]], str], media_type: str, filename: str) -> RouteHandler:
        async def export(request: Request) -> Response:
            text = render(await run_in_threadpool(study.all_answers))
            return Response(
                text, media_type=media_type, headers={"Content-Disposition": f'attachment; filename="{filename}"'}
            )

        return export

    async def health(request: Request) -> Response:
        return JSONResponse({"ok": True})

    async def on_http_error(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, HTTPException)
        message = str(exc.detail)
        if exc.status_code in (404, 405) and exc.detail in ("Not Found", "Method Not Allowed"):  # Starlette's own
            path = request.url.path
            not_allowed = f"{request.method} is not allowed on {path}"
            message = f"no such resource: {path}" if exc.status_code == 404 else not_allowed
        return _error(exc.status_code, message)

    async def on_review_error(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, ReviewError)
        return _error(exc.status, exc.message)

    async def on_crash(request: Request, exc: Exception) -> Response:
        log.exception("request %s %s failed", request.method, request.url.path, exc_info=exc)
        return _error(500, f"internal error: {type(exc).__name__}: {exc}")

    routes = [
        Route("/", page, methods=["GET"]),
        Route("/api/health", health, methods=["GET"]),
        Route("/api/study", study_info, methods=["GET"]),
        Route("/api/reviewers", register, methods=["POST"]),
        Route("/api/reviewers/{reviewer_id}", reviewer, methods=["GET"]),
        Route("/api/reviewers/{reviewer_id}/profile", profile, methods=["PUT"]),
        Route("/api/reviewers/{reviewer_id}/handed", handed, methods=["GET"]),
        Route("/api/reviewers/{reviewer_id}/answers/{clip_id}", clip_answers, methods=["GET"]),
        Route("/api/answers", post_answers, methods=["POST"]),
        Route("/api/corrections/{reviewer_id}/{index:int}", corrections, methods=["GET"]),
        Route("/api/corrections", post_correction, methods=["POST"]),
        Route("/api/episodes/{index:int}", episode, methods=["GET"]),
        Route("/video/{index:int}/{camera}.mp4", video, methods=["GET", "HEAD"]),
        Route("/api/export.json", exporter(answers_json, "application/json", "answers.json"), methods=["GET"]),
        Route("/api/export.csv", exporter(answers_csv, "text/csv", "answers.csv"), methods=["GET"]),
        Mount("/static", StaticFiles(directory=STATIC_DIR), name="static"),
    ]
    app = Starlette(
        routes=routes,
        exception_handlers={HTTPException: on_http_error, ReviewError: on_review_error, Exception: on_crash},
    )
    return _Guard(app, token=token, loopback=loopback)


def serve(app: ASGIApp, *, host: str = "127.0.0.1", port: int = 8765, log_level: str = "info") -> None:
    """Run ``app`` with uvicorn until interrupted (Ctrl-C)."""
    import uvicorn

    config = uvicorn.Config(app, host=host, port=port, log_level=log_level, access_log=False, lifespan="off", ws="none")
    server = uvicorn.Server(config)
    asyncio.run(server.serve())
