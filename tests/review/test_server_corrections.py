"""The corrections API: append once per client id, refuse what cannot apply, replay on read; a layout-1 database
migrated with its answers kept; a killed server loses no acknowledged correction."""

from __future__ import annotations

import os
import signal
import sqlite3
from pathlib import Path
from typing import Any

import httpx
import pytest

from phaselabel.review.schema import REVIEW_SCHEMA_VERSION, connect


def _inner(served: Any, stream: str = "left") -> tuple[str, int, dict[str, Any]]:
    study = served.review.study
    for c in study.clips.values():
        rows = study.original(c.episode_index).streams[stream]
        for k, r in enumerate(rows[1:-1], start=1):
            if c.start_s <= r["start_s"] and r["end_s"] <= c.end_s and r["end_frame"] - r["start_frame"] > 12:
                return c.clip_id, k, r
    raise AssertionError("no inner row")


def test_corrections_are_appended_once_replayed_on_read_and_refused_when_they_cannot_apply(serve_review) -> None:  # type: ignore[no-untyped-def]
    served = serve_review()
    study = served.review.study
    clip, k, r = _inner(served)
    ep = study.clip(clip).episode_index
    body = {
        "reviewer_id": "r1",
        "clip_id": clip,
        "stream": "left",
        "row": k,
        "action": "move_end",
        "payload": {"frame": r["end_frame"] - 3},
        "client_id": "c-1",
        "expect": [r["start_frame"], r["end_frame"]],
    }
    with httpx.Client(base_url=served.url) as client:
        info = client.get("/api/study").json()
        assert info["kinds"]["base"] == ["navigate", "turn", "idle"] and "reach for" in info["verbs"]
        assert info["low_confidence"] == 0.5 and info["order"] == "shuffled" and info["flags"] == ["wrong", "unsure"]
        doc = client.get(f"/api/episodes/{ep}").json()
        row = doc["streams"]["left"][k]
        assert (row["start_frame"], row["end_frame"]) == (r["start_frame"], r["end_frame"])
        assert {"confidence", "confidence_reasons", "provenance", "gripper_events", "verbs"} <= set(row)
        assert doc["n_frames"] > 0 and doc["fps"] == study.original(ep).fps
        assert {o["name"] for o in doc["objects"]} >= {x["object"] for x in doc["streams"]["left"] if x["object"]}

        first = client.post("/api/corrections", json=body)
        assert first.status_code == 200 and first.json()["duplicate"] is False
        again = client.post("/api/corrections", json=body)  # an offline resend: stored once
        assert again.json()["duplicate"] is True and again.json()["entry"]["seq"] == first.json()["entry"]["seq"]
        got = client.get(f"/api/corrections/r1/{ep}").json()
        assert [e["client_id"] for e in got["entries"]] == ["c-1"]
        assert (
            got["streams"]["left"][k]["end_frame"] == r["end_frame"] - 3 == got["streams"]["left"][k + 1]["start_frame"]
        )
        assert got["changed"]["left"] == [k, k + 1] and got["done"] == ["c-1"] and got["undone"] == []

        cases = [
            ({"client_id": "c-2"}, 409, "is not the row the page showed"),  # expect is the old range
            ({"client_id": "c-3", "expect": None, "payload": {"frame": 10**6}}, 422, "must lie after the row's start"),
            ({"client_id": "c-4", "expect": None, "action": "explode"}, 422, "unknown action 'explode'"),
            ({"client_id": "c-5", "expect": None, "stream": "tail"}, 422, "unknown stream 'tail'"),
            ({"client_id": "c-6", "action": "undo", "row": None, "payload": {"target": "nope"}}, 409, "latest change"),
            ({"client_id": "c-7", "action": "redo", "row": None, "payload": {"target": "c-1"}}, 409, "nothing to redo"),
            ({"client_id": "c-8", "clip_id": "e000099c000"}, 404, "no clip 'e000099c000'"),
            ({"client_id": "c-9", "reviewer_id": "ghost"}, 404, "no reviewer 'ghost'"),
            ({"client_id": "c-10", "colour": "red"}, 422, "Extra inputs are not permitted"),
            ({"client_id": ""}, 422, "client_id"),
        ]
        for change, status, message in cases:
            res = client.post("/api/corrections", json={**body, **change})
            assert res.status_code == status, (change, res.text)
            assert message in res.json()["error"], (change, res.json())
        undo = {**body, "client_id": "c-11", "action": "undo", "row": None, "payload": {"target": "c-1"}}
        undo.pop("expect")
        assert client.post("/api/corrections", json=undo).status_code == 200
        got = client.get(f"/api/corrections/r1/{ep}").json()
        assert [e["action"] for e in got["entries"]] == ["move_end", "undo"]
        assert got["changed"]["left"] == [] and got["done"] == [] and got["undone"] == ["c-1"]
        assert client.get("/api/corrections/ghost/0").status_code == 404
        assert client.get("/api/corrections/r1/42").status_code == 404
    # the log is append-only in the database itself
    con = connect(served.db)
    with pytest.raises(sqlite3.IntegrityError, match="append-only"):
        con.execute("UPDATE corrections SET action = 'merge'")
    with pytest.raises(sqlite3.IntegrityError, match="append-only"):
        con.execute("DELETE FROM corrections")
    con.close()
    assert study.check() == []


_V1 = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE clips (clip_id TEXT PRIMARY KEY, dataset TEXT NOT NULL DEFAULT '', task TEXT NOT NULL DEFAULT '',
    episode_index INTEGER NOT NULL, start_s REAL NOT NULL, end_s REAL NOT NULL CHECK (end_s > start_s),
    idle_left INTEGER NOT NULL, idle_right INTEGER NOT NULL, idle_base INTEGER NOT NULL);
CREATE TABLE reviewers (reviewer_id TEXT PRIMARY KEY, name TEXT NOT NULL DEFAULT '', robotics_experience TEXT,
    annotation_experience TEXT, dataset_familiarity TEXT, seed INTEGER NOT NULL, created_at TEXT NOT NULL);
CREATE TABLE assignments (reviewer_id TEXT NOT NULL REFERENCES reviewers (reviewer_id),
    clip_id TEXT NOT NULL REFERENCES clips (clip_id), position INTEGER NOT NULL, PRIMARY KEY (reviewer_id, clip_id));
CREATE TABLE answers (reviewer_id TEXT NOT NULL, clip_id TEXT NOT NULL, question TEXT NOT NULL,
    answer TEXT NOT NULL, answered_at TEXT NOT NULL, client_id TEXT, PRIMARY KEY (reviewer_id, clip_id, question),
    FOREIGN KEY (reviewer_id, clip_id) REFERENCES assignments (reviewer_id, clip_id));
CREATE INDEX answers_by_clip ON answers (clip_id);
"""


def test_a_layout_1_database_is_migrated_and_keeps_its_answers(labels_copy: Path, tmp_path: Path) -> None:
    from phaselabel.review.study import Study

    db = tmp_path / "v1.sqlite"
    con = sqlite3.connect(db)
    con.executescript(_V1)
    con.execute("PRAGMA user_version=1")
    con.executemany(
        "INSERT INTO meta VALUES (?, ?)", [("schema_version", "1"), ("labels_dir", str(labels_copy.resolve()))]
    )
    con.execute("INSERT INTO clips VALUES ('e000000c000', 'ds', 't', 0, 0.0, 8.0, 0, 0, 1)")
    con.execute("INSERT INTO reviewers VALUES ('old', '', 'some', 'none', 'no', 7, '2026-01-01T00:00:00Z')")
    con.execute("INSERT INTO assignments VALUES ('old', 'e000000c000', 0)")
    con.execute("INSERT INTO answers VALUES ('old', 'e000000c000', 'time', 'fair', '2026-01-01T00:00:01Z', 'x')")
    con.commit()
    con.close()
    with Study(db) as study:
        assert study.answers("old", "e000000c000") == {"time": "fair"}
        assert study.reviewer("old")["clip_order"] == "shuffled" and study.clip("e000000c000").confidence is None
        assert study.meta()["schema_version"] == "2" and study.meta()["migrated_from"] == "1"
        row = study.original(0).streams["left"][0]
        out = study.append_correction(
            "old", "e000000c000", stream="left", row_index=0, action="mark", payload={"flag": "wrong"}, client_id="m"
        )
        assert out["duplicate"] is False and study.corrected("old", 0).streams["left"][0]["review_flag"] == "wrong"
        assert row.get("review_flag") is None  # the original rows are not touched
        assert study.check() == []
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA user_version").fetchone()[0] == REVIEW_SCHEMA_VERSION == 2
    con.close()
    with Study(db) as study:  # opening it again changes nothing
        assert [e.client_id for e in study.corrections()] == ["m"]


@pytest.mark.slow
def test_a_killed_server_loses_no_acknowledged_correction(
    labelled, labels_copy: Path, tmp_path: Path, free_port: int, review_process
) -> None:  # type: ignore[no-untyped-def]
    _start, _stop = review_process.start, review_process.stop
    db = tmp_path / "kill.sqlite"
    args = [str(labels_copy), "--dataset", str(labelled.dataset), "--profile", "galaxea", "--db", str(db)]
    args += ["--clip-s", "8", "--min-clip-s", "4", "--max-clip-s", "16", "--reviewer", "k1", "--seed", "3"]
    args += ["--order", "confidence", "--low-confidence", "0.3", "--conflict-tolerance-s", "0.25"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    url = f"http://127.0.0.1:{free_port}"
    proc = _start(args, free_port, env)
    acked: list[str] = []
    try:
        with httpx.Client(base_url=url, timeout=5) as client:
            info = client.get("/api/study").json()
            assert (info["order"], info["low_confidence"], info["conflict_tolerance_s"]) == ("confidence", 0.3, 0.25)
            assert client.get("/api/reviewers/k1").json()["clip_order"] == "confidence"
            clip = client.get("/api/reviewers/k1").json()["clips"][0]
            ep = clip["episode_index"]
            n_base = len(client.get(f"/api/episodes/{ep}").json()["streams"]["base"])
            flags = ["wrong", "unsure", None]
            for i in range(30):
                body: dict[str, Any] = {
                    "reviewer_id": "k1",
                    "clip_id": clip["clip_id"],
                    "stream": "base",
                    "row": i % n_base if n_base > 1 else 0,
                    "action": "mark",
                    "client_id": f"k-{i}",
                }
                current = client.get(f"/api/corrections/k1/{ep}").json()["streams"]["base"][body["row"]]
                flag = next(f for f in flags if f != current.get("review_flag"))
                body["payload"] = {"flag": flag}
                if i % 7 == 6:
                    top = client.get(f"/api/corrections/k1/{ep}").json()["done"][-1]
                    body.update(action="undo", row=None, payload={"target": top})
                r = client.post("/api/corrections", json=body)
                assert r.status_code == 200, r.text
                acked.append(body["client_id"])
            before = client.get(f"/api/corrections/k1/{ep}").json()
        proc.send_signal(signal.SIGKILL)
    finally:
        _stop(proc)
    proc = _start(args, free_port, env)  # the same database
    try:
        with httpx.Client(base_url=url, timeout=5) as client:
            after = client.get(f"/api/corrections/k1/{ep}").json()
            assert [e["client_id"] for e in after["entries"]] == acked
            assert after["streams"] == before["streams"] and after["done"] == before["done"]
    finally:
        _stop(proc)
