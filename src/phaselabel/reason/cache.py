"""The response cache (design §3): SQLite, keyed by the request hash, so reruns cost nothing and resume.

One row per request hash (:meth:`~phaselabel.reason.backends.base.PhaseRequest.cache_key`: backend,
model, prompts, images, generation parameters and repeat index) holds the reply text, its token usage
and latency, the model that answered, how structured output was requested and when it was stored.

The database runs in WAL mode with a busy timeout; each thread gets its own connection, and every
write is one short transaction, so threads of one process and several processes may read and write
the same file at once without losing rows. Only valid answers should be stored (the reasoner does so),
so a rerun of an interrupted episode hits the cache for every phase already answered.
"""

from __future__ import annotations

import logging
import os
import sqlite3
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

from phaselabel.errors import PhaselabelError
from phaselabel.reason.backends.base import BackendReply, Usage

__all__ = ["CACHE_SCHEMA_VERSION", "CacheError", "CacheStats", "ResponseCache"]

log = logging.getLogger(__name__)

#: Layout version of the cache database (``PRAGMA user_version``); a different one is refused.
CACHE_SCHEMA_VERSION = 1

_CREATE = """
CREATE TABLE IF NOT EXISTS replies (
    key TEXT PRIMARY KEY,
    text TEXT NOT NULL,
    tokens_in INTEGER NOT NULL,
    tokens_out INTEGER NOT NULL,
    latency_s REAL NOT NULL,
    model TEXT NOT NULL,
    structured TEXT NOT NULL,
    created_s REAL NOT NULL
)
"""


class CacheError(PhaselabelError):
    """The cache file cannot be opened or has an unknown layout."""


@dataclass(frozen=True)
class CacheStats:
    """What the cache holds and how this object was used.

    Attributes:
        path: the database file.
        entries: rows stored (by every writer so far).
        hits: :meth:`ResponseCache.get` calls that found a reply (this object, this process).
        misses: :meth:`ResponseCache.get` calls that found none.
        puts: replies stored through this object.
        tokens_in: input tokens of every stored reply (what the cache saves on a full rerun).
        tokens_out: output tokens of every stored reply.
    """

    path: str
    entries: int
    hits: int
    misses: int
    puts: int
    tokens_in: int
    tokens_out: int

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict."""
        return {
            "path": self.path,
            "entries": self.entries,
            "hits": self.hits,
            "misses": self.misses,
            "puts": self.puts,
            "tokens_in": self.tokens_in,
            "tokens_out": self.tokens_out,
        }


def _is_busy(exc: sqlite3.OperationalError) -> bool:
    """Whether SQLite refused because another connection holds the file (busy or locked), not a real error."""
    name = str(getattr(exc, "sqlite_errorname", ""))
    if name:
        return name.startswith(("SQLITE_BUSY", "SQLITE_LOCKED"))
    return "database is locked" in str(exc) or "database is busy" in str(exc)


class ResponseCache:
    """A SQLite cache of backend replies, safe under concurrent writers (threads and processes).

    Args:
        path: the database file; created (with its folder) when missing.
        busy_timeout_s: how long a writer waits for another's lock before failing, seconds.

    Raises:
        CacheError: the file is not a cache database, or one of another layout version.

    The object may be shared by threads (one connection per thread) and pickled to other processes
    (each opens its own connections). Use it as a context manager or call :meth:`close`.
    """

    def __init__(self, path: str | os.PathLike[str], *, busy_timeout_s: float = 60.0) -> None:
        self._open(path, busy_timeout_s)

    def _open(self, path: str | os.PathLike[str], busy_timeout_s: float) -> None:
        if not busy_timeout_s > 0:
            raise CacheError(f"ResponseCache busy_timeout_s must be > 0 seconds, got {busy_timeout_s!r}")
        self.path = Path(path)
        self.busy_timeout_s = float(busy_timeout_s)
        self._local = threading.local()
        self._lock = threading.Lock()
        self._connections: list[sqlite3.Connection] = []
        self._pid = os.getpid()
        self._hits = 0
        self._misses = 0
        self._puts = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._setup()

    # ------------------------------------------------------------------ connections
    def _connect(self) -> sqlite3.Connection:
        try:
            conn = sqlite3.connect(
                self.path, timeout=self.busy_timeout_s, isolation_level=None, check_same_thread=False
            )
            conn.execute(f"PRAGMA busy_timeout = {int(self.busy_timeout_s * 1000)}")
            conn.execute("PRAGMA synchronous = NORMAL")
        except sqlite3.Error as exc:
            raise CacheError(f"cannot open the response cache {self.path}: {exc}") from exc
        return conn

    def _conn(self) -> sqlite3.Connection:
        if self._pid != os.getpid():  # a forked child must not use its parent's connections
            self._pid = os.getpid()
            self._local = threading.local()
            self._lock = threading.Lock()
            self._connections = []
        conn: sqlite3.Connection | None = getattr(self._local, "conn", None)
        if conn is None:
            conn = self._connect()
            self._local.conn = conn
            with self._lock:
                self._connections.append(conn)
        return conn

    def _setup(self) -> None:
        """Switch the file to WAL and create (or check) its table. Several processes opening a new cache at once
        can get SQLITE_BUSY from the journal-mode switch without SQLite waiting on its busy handler: that is
        tried again, with growing pauses, until ``busy_timeout_s`` has passed."""
        deadline = time.monotonic() + self.busy_timeout_s
        pause = 0.01
        while True:
            try:
                self._setup_once()
                return
            except CacheError as exc:
                cause = exc.__cause__
                if not (isinstance(cause, sqlite3.OperationalError) and _is_busy(cause)):
                    raise
                if time.monotonic() + pause > deadline:
                    raise
                time.sleep(pause)
                pause = min(1.0, pause * 2)

    def _setup_once(self) -> None:
        conn = self._conn()
        try:
            mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()
            if mode is None or str(mode[0]).lower() != "wal":
                log.warning("response cache %s: WAL mode unavailable (journal mode %s)", self.path, mode)
            conn.execute("BEGIN IMMEDIATE")
            try:
                version = int(conn.execute("PRAGMA user_version").fetchone()[0])
                tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
                if version == 0 and not tables:
                    conn.execute(_CREATE)
                    conn.execute(f"PRAGMA user_version = {CACHE_SCHEMA_VERSION}")
                elif version != CACHE_SCHEMA_VERSION or "replies" not in tables:
                    raise CacheError(
                        f"{self.path} is not a phaselabel response cache of layout {CACHE_SCHEMA_VERSION} "
                        f"(user_version {version}, tables {sorted(tables)}); give another --cache file"
                    )
                conn.execute("COMMIT")
            except BaseException:
                conn.execute("ROLLBACK")
                raise
        except sqlite3.DatabaseError as exc:
            raise CacheError(f"cannot open the response cache {self.path}: {exc}") from exc

    def close(self) -> None:
        """Close every connection this object opened (the file stays)."""
        with self._lock:
            connections, self._connections = self._connections, []
        for conn in connections:
            conn.close()
        self._local = threading.local()

    def __enter__(self) -> ResponseCache:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def __getstate__(self) -> dict[str, Any]:
        return {"path": self.path, "busy_timeout_s": self.busy_timeout_s}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._open(state["path"], state["busy_timeout_s"])

    def __repr__(self) -> str:
        return f"ResponseCache({str(self.path)!r})"

    # ------------------------------------------------------------------ access
    def get(self, key: str) -> BackendReply | None:
        """The stored reply for a request hash, or ``None``."""
        try:
            row = (
                self._conn()
                .execute(
                    "SELECT text, tokens_in, tokens_out, latency_s, model, structured FROM replies WHERE key = ?",
                    (key,),
                )
                .fetchone()
            )
        except sqlite3.Error as exc:
            raise CacheError(f"response cache {self.path}: cannot read: {exc}") from exc
        with self._lock:
            if row is None:
                self._misses += 1
            else:
                self._hits += 1
        if row is None:
            return None
        text, tokens_in, tokens_out, latency_s, model, structured = row
        return BackendReply(
            text=str(text),
            usage=Usage(int(tokens_in), int(tokens_out)),
            latency_s=float(latency_s),
            model=str(model),
            structured=str(structured),
        )

    def put(self, key: str, reply: BackendReply) -> None:
        """Store (or replace) the reply for a request hash; one short transaction."""
        try:
            self._conn().execute(
                "INSERT OR REPLACE INTO replies "
                "(key, text, tokens_in, tokens_out, latency_s, model, structured, created_s) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    key,
                    reply.text,
                    int(reply.usage.tokens_in),
                    int(reply.usage.tokens_out),
                    float(reply.latency_s),
                    reply.model,
                    reply.structured,
                    time.time(),
                ),
            )
        except sqlite3.Error as exc:
            raise CacheError(f"response cache {self.path}: cannot write: {exc}") from exc
        with self._lock:
            self._puts += 1

    def __contains__(self, key: object) -> bool:
        if not isinstance(key, str):
            return False
        row = self._conn().execute("SELECT 1 FROM replies WHERE key = ?", (key,)).fetchone()
        return row is not None

    def __len__(self) -> int:
        return int(self._conn().execute("SELECT COUNT(*) FROM replies").fetchone()[0])

    def stats(self) -> CacheStats:
        """Rows and stored token totals of the whole file, and this object's hits, misses and puts."""
        entries, tokens_in, tokens_out = (
            self._conn()
            .execute("SELECT COUNT(*), COALESCE(SUM(tokens_in), 0), COALESCE(SUM(tokens_out), 0) FROM replies")
            .fetchone()
        )
        with self._lock:
            return CacheStats(
                path=str(self.path),
                entries=int(entries),
                hits=self._hits,
                misses=self._misses,
                puts=self._puts,
                tokens_in=int(tokens_in),
                tokens_out=int(tokens_out),
            )
