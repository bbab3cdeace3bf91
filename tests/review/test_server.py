from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import httpx
import pytest

from phaselabel.review.study import hidden_questions

JSON = {"Content-Type": "application/json"}


def _answer_clip(served) -> str:  # type: ignore[no-untyped-def]
    """A clip of reviewer r1 where time and left are asked."""
    return next(c.clip_id for c in served.review.study.clips.values() if not hidden_questions(c) & {"time", "left"})


def test_the_api_serves_study_reviewer_episode_and_upserts_answers(serve_review) -> None:  # type: ignore[no-untyped-def]
    served = serve_review()
    clip = _answer_clip(served)
    with httpx.Client(base_url=served.url) as client:
        page = client.get("/")
        assert page.status_code == 200 and "<title>phaselabel review</title>" in page.text
        assert client.get("/static/app.js").status_code == 200
        study = client.get("/api/study").json()
        assert study["questions"] == ["time", "left", "right", "base"] and study["n_episodes"] == 2
        assert study["playback"] == {"still_speed": 4.0, "still_min_s": 1.0, "still_margin_s": 0.5}
        me = client.get("/api/reviewers/r1").json()
        assert me["n_clips"] == study["n_clips"] == len(me["clips"]) and me["profile"] is None
        ep = client.get("/api/episodes/0").json()
        assert [c["name"] for c in ep["cameras"]] == ["head", "left_wrist", "right_wrist"]
        assert set(ep["streams"]) == {"left", "right", "base"} and ep["phases"] and ep["reference"]
        body = {"reviewer_id": "r1", "clip_id": clip, "answers": {"time": "fair"}, "client_id": "c1"}
        r = client.post("/api/answers", json=body)
        assert r.status_code == 200 and r.json()["answers"] == {"time": "fair", "base": "not_applicable"}
        r = client.post(
            "/api/answers", json={**body, "answers": {"time": "not_fair", "left": "fair"}, "client_id": "c2"}
        )
        assert r.json()["answers"] == {"time": "not_fair", "left": "fair", "base": "not_applicable"}
        assert client.get(f"/api/reviewers/r1/answers/{clip}").json()["answers"]["time"] == "not_fair"
        prof = {"robotics_experience": "regular", "annotation_experience": "some", "dataset_familiarity": "no"}
        assert client.put("/api/reviewers/r1/profile", json=prof).json()["profile"] == prof
        rows = client.get("/api/export.json").json()["answers"]
        assert len(rows) == 3 and {r["robotics_experience"] for r in rows} == {"regular"}
        csv_text = client.get("/api/export.csv").text
        assert csv_text.splitlines()[0].startswith("reviewer_id,") and len(csv_text.splitlines()) == 4
        new = client.post("/api/reviewers", json={"reviewer_id": "r2", "name": "Ann"}).json()
        assert new["name"] == "Ann" and new["n_clips"] == study["n_clips"]


def test_videos_are_h264_cuts_of_each_episode_served_with_ranges(serve_review, labelled) -> None:  # type: ignore[no-untyped-def]
    import av

    from phaselabel.datasets.lerobot import open_lerobot

    served = serve_review()
    source = open_lerobot(labelled.dataset, profile="galaxea")
    with httpx.Client(base_url=served.url) as client:
        for index in (0, 1):
            full = client.get(f"/video/{index}/head.mp4")
            assert full.status_code == 200 and full.headers["content-type"] == "video/mp4"
            size = len(full.content)
            part = client.get(f"/video/{index}/head.mp4", headers={"Range": "bytes=100-199"})
            assert part.status_code == 206 and part.content == full.content[100:200]
            assert part.headers["content-range"] == f"bytes 100-199/{size}"
            tail = client.get(f"/video/{index}/head.mp4", headers={"Range": f"bytes={size - 10}-"})
            assert tail.status_code == 206 and tail.content == full.content[-10:]
            assert client.get(f"/video/{index}/head.mp4", headers={"Range": f"bytes={size}-"}).status_code == 416
            cached = served.review.videos.path(index, "head")
            assert cached.is_relative_to(served.review.labels_dir) and cached.read_bytes() == full.content
            episode = source.load(index)
            with av.open(str(cached)) as container:
                stream = container.streams.video[0]
                assert stream.codec_context.name == "h264"
                frames = [f.to_ndarray(format="rgb24") for f in container.decode(stream)]
            assert len(frames) == episode.n_frames  # the episode's own window of the shared v3.0 mp4
            want = episode.cameras["head"].frames_at([float(episode.timestamps[-1])])[0]
            assert abs(frames[-1].astype(int) - want.astype(int)).mean() < 8.0
            episode.close()


def test_bad_requests_get_a_clear_4xx_and_change_nothing(serve_review) -> None:  # type: ignore[no-untyped-def]
    served = serve_review()
    clip = _answer_clip(served)
    good = {"reviewer_id": "r1", "clip_id": clip, "answers": {"time": "fair"}}
    with httpx.Client(base_url=served.url) as client:
        assert client.post("/api/answers", json=good).status_code == 200
        before = client.get("/api/export.json").json()
        cases = [
            (("POST", "/api/answers"), {"content": b"{not json", "headers": JSON}, 400, "not valid JSON"),
            (("POST", "/api/answers"), {"content": b"x" * 70_000, "headers": JSON}, 413, "larger than 65536 bytes"),
            (
                ("POST", "/api/answers"),
                {"content": json.dumps(good), "headers": {"Content-Type": "text/plain"}},
                415,
                "application/json",
            ),
            (("POST", "/api/answers"), {"json": {**good, "extra": 1}}, 422, "extra: Extra inputs are not permitted"),
            (("POST", "/api/answers"), {"json": {**good, "answers": {"time": "meh"}}}, 422, "unknown answer 'meh'"),
            (("POST", "/api/answers"), {"json": {**good, "clip_id": "e000042c000"}}, 404, "no clip 'e000042c000'"),
            (("POST", "/api/answers"), {"json": {**good, "reviewer_id": "ghost"}}, 404, "no reviewer 'ghost'"),
            (("POST", "/api/answers"), {"json": [1, 2]}, 422, "invalid answers"),
            (("GET", "/api/reviewers/ghost"), {}, 404, "no reviewer 'ghost'"),
            (("GET", "/api/episodes/7"), {}, 404, "episode 7 is not part of this study"),
            (("GET", "/video/0/..%2F..%2Fetc%2Fpasswd"), {}, 404, "no such resource"),
            (("GET", "/video/0/back.mp4"), {}, 404, "episode 0 has no camera 'back'"),
            (("GET", "/video/9/head.mp4"), {}, 404, "episode 9 is not part of this study"),
            (("GET", "/static/../schema.py"), {}, 404, ""),
            (("DELETE", "/api/answers"), {}, 405, "DELETE is not allowed"),
            (("POST", "/api/reviewers"), {"json": {"reviewer_id": "../../etc"}}, 422, "is not valid"),
        ]
        for (method, path), kwargs, status, message in cases:
            r = client.request(method, path, **kwargs)
            assert r.status_code == status, (path, r.text)
            assert r.headers["content-type"].startswith("application/json"), path
            assert message in r.json()["error"], (path, r.json())
        with httpx.Client(base_url=served.url) as raw:
            r = raw.get("/video/0/../../etc/passwd")  # httpx normalises the dots away: the route does not exist
            assert r.status_code == 404
        r = client.get("/api/study", headers={"Host": "evil.example"})
        assert r.status_code == 421 and "not served" in r.json()["error"]
        assert client.get("/api/export.json").json() == before
    assert served.review.study.check() == []


def test_a_non_local_bind_needs_the_token(serve_review) -> None:  # type: ignore[no-untyped-def]
    served = serve_review(token="s3cret-token", loopback=False)
    with httpx.Client(base_url=served.url) as client:
        for path in ("/", "/api/study", "/video/0/head.mp4", "/static/app.js"):
            r = client.get(path)
            assert r.status_code == 401 and "access token" in r.json()["error"], path
        r = client.post("/api/answers", json={"reviewer_id": "r1", "clip_id": "x", "answers": {}})
        assert r.status_code == 401
        assert client.get("/api/study", headers={"X-Review-Token": "wrong"}).status_code == 401
        assert client.get("/api/study", headers={"Authorization": "Bearer s3cret-token"}).status_code == 200
        assert client.get("/api/study", headers={"X-Review-Token": "s3cret-token"}).status_code == 200
        page = client.get("/?token=s3cret-token")
        assert page.status_code == 200 and "HttpOnly" in page.headers["set-cookie"]
        assert client.get("/api/study").status_code == 200  # the cookie now carries the token
    assert served.review.study.all_answers() == []


def test_a_non_local_bind_without_a_good_token_is_refused(serve_review) -> None:  # type: ignore[no-untyped-def]
    from phaselabel.errors import ConfigError
    from phaselabel.review.server import create_app, is_loopback

    review = serve_review().review
    with pytest.raises(ConfigError, match="non-loopback address needs an access token"):
        create_app(review, token=None, loopback=False)
    with pytest.raises(ConfigError, match="at least 8 letters"):
        create_app(review, token="a;b=c", loopback=False)
    assert [
        is_loopback(h) for h in ("127.0.0.1", "127.0.0.2", "::1", "localhost", "0.0.0.0", "10.1.2.3", "example.org")
    ] == [
        True,
        True,
        True,
        True,
        False,
        False,
        False,
    ]


@pytest.mark.slow
def test_a_killed_server_loses_no_acknowledged_answer(
    labelled, labels_copy: Path, tmp_path: Path, free_port: int, review_process
) -> None:  # type: ignore[no-untyped-def]
    _start, _stop = review_process.start, review_process.stop
    db = tmp_path / "kill.sqlite"
    args = [str(labels_copy), "--dataset", str(labelled.dataset), "--profile", "galaxea", "--db", str(db)]
    args += ["--clip-s", "8", "--min-clip-s", "4", "--max-clip-s", "16", "--reviewer", "k1", "--seed", "3"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = _start(args, free_port, env)
    acked: dict[tuple[str, str], str] = {}
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{free_port}", timeout=5) as client:
            clips = [c for c in client.get("/api/reviewers/k1").json()["clips"] if "time" not in c["hidden"]]
            for i in range(40):
                clip = clips[i % len(clips)]["clip_id"]
                answer = ("fair", "not_fair", "cannot_judge")[i % 3]
                r = client.post(
                    "/api/answers", json={"reviewer_id": "k1", "clip_id": clip, "answers": {"time": answer}}
                )
                assert r.status_code == 200
                acked[(clip, "time")] = answer
        proc.send_signal(signal.SIGKILL)
    finally:
        _stop(proc)
    # the same database: the study is kept, not rebuilt (and the page's playback set from the command line)
    proc = _start([*args, "--still-speed", "2", "--still-min-s", "1.5", "--still-margin-s", "0.25"], free_port, env)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{free_port}", timeout=5) as client:
            playback = client.get("/api/study").json()["playback"]
            assert playback == {"still_speed": 2.0, "still_min_s": 1.5, "still_margin_s": 0.25}
            rows = client.get("/api/export.json").json()["answers"]
            stored = {(r["clip_id"], r["question"]): r["answer"] for r in rows if r["question"] == "time"}
            assert stored == acked
            assert client.get("/api/reviewers/k1").json()["n_clips"] == len(
                client.get("/api/reviewers/k1").json()["clips"]
            )
    finally:
        _stop(proc)


def test_the_short_load_run_loses_and_duplicates_nothing(serve_review) -> None:  # type: ignore[no-untyped-def]
    import importlib.util

    path = Path(__file__).resolve().parents[2] / "bench" / "review_load.py"
    spec = importlib.util.spec_from_file_location("review_load", path)
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    served = serve_review(reviewers=())
    report = bench.run_load(served.url, reviewers=8, duration_s=2.0)
    assert report["errors"] == 0 and report["requests"] > 20
    assert report["lost"] == 0 and report["duplicated"] == 0 and report["mismatched"] == 0
    assert served.review.study.check() == []
