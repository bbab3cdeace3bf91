from __future__ import annotations

import multiprocessing
import pickle
import sqlite3
import threading
from pathlib import Path

import pytest

from phaselabel.reason.backends.base import BackendReply, Usage
from phaselabel.reason.cache import CacheError, ResponseCache


def _reply(i: int) -> BackendReply:
    return BackendReply(
        text=f'{{"n": {i}}}', usage=Usage(10 + i, 5), latency_s=0.25, model="m", structured="json_schema"
    )


def test_put_get_round_trip_and_stats(tmp_path: Path) -> None:
    with ResponseCache(tmp_path / "sub" / "c.sqlite") as cache:
        assert cache.get("k0") is None
        cache.put("k0", _reply(0))
        got = cache.get("k0")
        assert got == _reply(0)
        cache.put("k0", _reply(1))  # replacing keeps one row
        assert cache.get("k0") == _reply(1)
        assert "k0" in cache and "k1" not in cache and len(cache) == 1
        stats = cache.stats()
        assert (stats.entries, stats.hits, stats.misses, stats.puts) == (1, 2, 1, 2)
        assert (stats.tokens_in, stats.tokens_out) == (11, 5)
    with ResponseCache(tmp_path / "sub" / "c.sqlite") as again:  # persisted
        assert again.get("k0") == _reply(1)
        assert again.stats().hits == 1
        mode = sqlite3.connect(again.path).execute("PRAGMA journal_mode").fetchone()[0]
        assert mode == "wal"


def test_a_foreign_database_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "other.sqlite"
    conn = sqlite3.connect(path)
    conn.execute("CREATE TABLE t (x)")
    conn.commit()
    conn.close()
    with pytest.raises(CacheError, match="not a phaselabel response cache"):
        ResponseCache(path)
    (tmp_path / "junk.sqlite").write_bytes(b"this is not sqlite at all" * 100)
    with pytest.raises(CacheError, match="cannot open"):
        ResponseCache(tmp_path / "junk.sqlite")


def test_a_busy_journal_switch_is_tried_again_and_a_real_error_is_not(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # processes opening a new cache together can get SQLITE_BUSY from the WAL switch with no busy wait (CI met it)
    real = ResponseCache._setup_once
    calls: list[int] = []

    def busy_twice(self: ResponseCache) -> None:
        calls.append(1)
        if len(calls) <= 2:
            try:
                raise sqlite3.OperationalError("database is locked")
            except sqlite3.OperationalError as exc:
                raise CacheError(f"cannot open the response cache {self.path}: {exc}") from exc
        real(self)

    monkeypatch.setattr(ResponseCache, "_setup_once", busy_twice)
    with ResponseCache(tmp_path / "c.sqlite", busy_timeout_s=5) as cache:
        cache.put("k", _reply(0))
        assert cache.get("k") == _reply(0)
    assert len(calls) == 3

    def failing(message: str):  # type: ignore[no-untyped-def]
        def setup(self: ResponseCache) -> None:
            calls.append(1)
            try:
                raise sqlite3.OperationalError(message)
            except sqlite3.OperationalError as exc:
                raise CacheError(f"cannot open the response cache {self.path}: {exc}") from exc

        return setup

    calls.clear()
    monkeypatch.setattr(ResponseCache, "_setup_once", failing("database is locked"))
    with pytest.raises(CacheError, match="database is locked"):  # still busy when busy_timeout_s has passed
        ResponseCache(tmp_path / "d.sqlite", busy_timeout_s=0.1)
    assert 2 <= len(calls) <= 6  # pauses of 10, 20, 40 ms ... within the 0.1 s

    calls.clear()
    monkeypatch.setattr(ResponseCache, "_setup_once", failing("disk I/O error"))
    with pytest.raises(CacheError, match="disk I/O error"):
        ResponseCache(tmp_path / "e.sqlite", busy_timeout_s=5)
    assert len(calls) == 1  # not a lock: no second try


def test_concurrent_thread_writers_lose_nothing(tmp_path: Path) -> None:
    cache = ResponseCache(tmp_path / "c.sqlite")
    barrier = threading.Barrier(8)
    errors: list[BaseException] = []

    def writer(t: int) -> None:
        try:
            barrier.wait()
            for i in range(50):
                key = f"t{t}-{i}"
                cache.put(key, _reply(i))
                assert cache.get(key) == _reply(i)
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=writer, args=(t,)) for t in range(8)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors
    assert len(cache) == 400
    assert cache.stats().puts == 400
    cache.close()


def _process_writer(cache: ResponseCache, prefix: str, n: int, start: object) -> None:
    start.wait()  # type: ignore[attr-defined]
    for i in range(n):
        cache.put(f"{prefix}-{i}", _reply(i))
    cache.close()


def test_concurrent_process_writers_lose_nothing(tmp_path: Path) -> None:
    cache = ResponseCache(tmp_path / "c.sqlite")
    assert pickle.loads(pickle.dumps(cache)).path == cache.path
    # fork where there is one: a spawned child would spend seconds importing numpy and scipy
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    start = ctx.Event()
    procs = [ctx.Process(target=_process_writer, args=(cache, f"p{p}", 150, start)) for p in range(2)]  # type: ignore[attr-defined]
    for proc in procs:
        proc.start()
    start.set()
    for i in range(150):  # and this process writes at the same time
        cache.put(f"main-{i}", _reply(i))
    for proc in procs:
        proc.join(timeout=60)
        assert proc.exitcode == 0
    assert len(cache) == 450
    assert all(cache.get(f"p{p}-{i}") == _reply(i) for p in range(2) for i in range(150))
    cache.close()
