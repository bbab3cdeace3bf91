"""Reasoning runs against the real test server and the real openai backend (no mocks of the HTTP client)."""

from __future__ import annotations

import dataclasses
import io
import json
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray
from PIL import Image

from phaselabel.batch.executors import ThreadExecutor
from phaselabel.config import FramesConfig, ReasonConfig, SegmentConfig
from phaselabel.datasets import synthetic
from phaselabel.datasets.source import SyntheticSource
from phaselabel.episode import Episode
from phaselabel.export.phases import read_phases
from phaselabel.export.reasoning import read_reasoning
from phaselabel.reason.backends.kinematic import KinematicBackend, kinematic_answer
from phaselabel.reason.backends.openai_compat import OpenAICompatBackend
from phaselabel.reason.cache import ResponseCache
from phaselabel.reason.evidence import build_evidence
from phaselabel.reason.limits import RequestLimiter
from phaselabel.reason.run import EpisodeReasoning, PhaseReasoning, reason_episode
from phaselabel.run import reason_dataset
from phaselabel.segment.pipeline import Segmentation, segment_episode
from support.oai_server import OpenAITestServer, RecordedRequest, default_answer

CONFIG = ReasonConfig(timeout_s=1.0, max_retries=2, backoff_base_s=0.01, backoff_max_s=0.5, reask_on_invalid=1)
FRAMES = FramesConfig(head_height_px=48, wrist_height_px=48, max_points=3)  # small images keep the tests fast


class StripeCamera:
    """A fake camera: each frame is a 64x48 image whose colour follows the time; ``changed`` windows differ."""

    def __init__(self, changed: Sequence[tuple[float, float]] = ()) -> None:
        self.changed = list(changed)

    def frames_at(self, times_s: Sequence[float]) -> list[NDArray[np.uint8]]:
        out = []
        for t in times_s:
            img = np.zeros((48, 64, 3), np.uint8)
            img[:, :, 0] = int(t * 20) % 256
            if any(a <= t < b for a, b in self.changed):
                img[:, :, 1] = 255
            out.append(img)
        return out


@pytest.fixture(scope="module")
def pick_place() -> tuple[Episode, Segmentation]:
    ep = synthetic.generate("pick_place", seed=0).episode
    return ep, segment_episode(ep, SegmentConfig())


@pytest.fixture
def server() -> Iterator[OpenAITestServer]:
    with OpenAITestServer() as srv:
        yield srv
    assert srv.errors == []


def _backend(srv: OpenAITestServer, config: ReasonConfig = CONFIG) -> OpenAICompatBackend:
    return OpenAICompatBackend(model="test-vl", base_url=srv.url, api_key="sk-test", config=config)


def _run(
    srv: OpenAITestServer,
    episode: Episode,
    seg: Segmentation,
    *,
    cache: ResponseCache | None = None,
    repeat: int = 0,
    config: ReasonConfig = CONFIG,
    **kwargs: Any,
) -> EpisodeReasoning:
    with _backend(srv, config) as backend:
        return reason_episode(
            episode,
            seg,
            backend,
            config=config,
            frames=FRAMES,
            cache=cache,
            limiter=RequestLimiter(2),
            repeat=repeat,
            **kwargs,
        )


def _problems(srv: OpenAITestServer) -> list[str]:
    return [p for r in srv.requests for p in r.problems]


def test_phases_run_in_order_and_each_prompt_carries_the_previous_answer(
    server: OpenAITestServer, pick_place: tuple[Episode, Segmentation]
) -> None:
    ep, seg = pick_place
    result = _run(server, ep, seg)
    n = len(seg.phases)
    assert [p.index for p in result.phases] == list(range(n)) and len(server.requests) == n
    assert _problems(server) == []
    for i, (req, rec) in enumerate(zip(server.requests, result.phases, strict=True)):
        assert rec.provenance == ("vl",) and rec.visual and rec.attempts == 1 and not rec.cached
        assert rec.answer.model_dump() == default_answer(req)  # the answer to *this* request
        assert len(req.images) == len(rec.image_times_s) >= 2
        assert rec.tokens_in > 0 and rec.tokens_out > 0 and rec.request_hash and rec.image_bytes > 0
        if i:
            assert result.phases[i - 1].answer.summary in req.prompt_text  # previous final answer
        else:
            assert "first phase" in req.prompt_text.lower()
    assert result.totals.requests == n and result.totals.fallbacks == {} and result.visual


def test_no_cameras_gives_blank_panels_and_a_kinematic_backend_answers_offline(
    server: OpenAITestServer, pick_place: tuple[Episode, Segmentation]
) -> None:
    ep, seg = pick_place
    assert not ep.cameras
    result = _run(server, ep, seg)
    assert len(server.requests) == len(seg.phases) and _problems(server) == []  # blank triptychs still decode
    offline = reason_episode(
        ep, seg, KinematicBackend(), config=CONFIG, frames=FRAMES, cache=None, limiter=RequestLimiter(1)
    )
    assert all(p.provenance == ("kinematic",) and not p.visual and p.attempts == 0 for p in offline.phases)
    assert not offline.visual and offline.model == "kinematic-v1"
    assert len(server.requests) == len(result.phases)  # the offline run sent nothing


@pytest.mark.parametrize(
    ("faults", "requests_phase0", "outcomes", "provenance", "fallback"),
    [
        (["500"], 2, ["error", "ok"], ("vl",), None),
        ([("hang", 3.0)], 2, ["error", "ok"], ("vl",), None),
        (["malformed"], 2, ["invalid", "ok"], ("vl", "reasked"), None),
        (["schema_break"], 2, ["invalid", "ok"], ("vl", "reasked"), None),
        (["bad_object"], 2, ["invalid", "ok"], ("vl", "reasked"), None),
        (["malformed", "bad_object"], 2, ["invalid", "invalid"], ("vl_failed", "kinematic"), "invalid_answer"),
        (["500", "500", "500"], 3, ["error"] * 3, ("vl_failed", "kinematic"), "retries_exhausted"),
        ([("400", "no such thing")], 1, ["error"], ("vl_failed", "kinematic"), "backend_error"),
    ],
)
def test_each_fault_ends_as_specified_with_exact_request_counts(
    server: OpenAITestServer,
    pick_place: tuple[Episode, Segmentation],
    faults: list[Any],
    requests_phase0: int,
    outcomes: list[str],
    provenance: tuple[str, ...],
    fallback: str | None,
) -> None:
    ep, seg = pick_place
    server.add_faults(faults)
    result = _run(server, ep, seg)
    n = len(seg.phases)
    assert len(server.requests) == n - 1 + requests_phase0  # the run continues after phase 0
    first = result.phases[0]
    assert [c.outcome for c in first.calls] == outcomes and first.attempts == requests_phase0
    assert first.provenance == provenance and first.fallback == fallback
    assert all(p.provenance == ("vl",) for p in result.phases[1:])
    if fallback is not None:
        assert first.answer == kinematic_answer(build_evidence(ep, seg)[0]) and first.error
        assert not first.visual
        assert result.totals.fallbacks == {fallback: 1}
    if "reasked" in provenance or fallback == "invalid_answer":
        reask = server.requests[1].prompt_text
        assert "previous answer was invalid" in reask and (first.calls[0].error or "") in reask
    if faults == [("hang", 3.0)]:
        assert "timeout" in (first.calls[0].error or "")
    assert _problems(server) == []


def test_429_honours_retry_after(server: OpenAITestServer, pick_place: tuple[Episode, Segmentation]) -> None:
    ep, seg = pick_place
    server.add_faults([("429", 0.4)])
    config = dataclasses.replace(CONFIG, backoff_base_s=0.001)  # jitter alone would wait ~nothing
    started = time.perf_counter()
    result = _run(server, ep, seg, config=config)
    assert time.perf_counter() - started >= 0.4
    assert len(server.requests) == len(seg.phases) + 1
    assert [c.outcome for c in result.phases[0].calls] == ["error", "ok"]
    assert "429" in (result.phases[0].calls[0].error or "") and result.phases[0].provenance == ("vl",)


def test_cache_reruns_are_free_and_changes_cost_exactly_the_affected_requests(
    server: OpenAITestServer, pick_place: tuple[Episode, Segmentation], tmp_path: Path
) -> None:
    base, seg = pick_place
    n = len(seg.phases)
    ep = dataclasses.replace(base, cameras={"head": StripeCamera()})
    with ResponseCache(tmp_path / "c.sqlite") as cache:
        first = _run(server, ep, seg, cache=cache)
        assert len(server.requests) == n and len(cache) == n

        again = _run(server, ep, seg, cache=cache)  # identical: zero requests
        assert len(server.requests) == n
        assert all(p.cached and p.provenance == ("vl", "cached") and p.attempts == 0 for p in again.phases)
        assert again.answers == first.answers and again.totals.tokens_in == 0
        assert [p.request_hash for p in again.phases] == [p.request_hash for p in first.phases]

        k = 3  # new pixels inside phase k only: exactly one request (its answer, hence later prompts, unchanged)
        p = seg.phases[k]
        changed = dataclasses.replace(base, cameras={"head": StripeCamera([(p.start_s, p.end_s)])})
        third = _run(server, changed, seg, cache=cache)
        assert len(server.requests) == n + 1
        assert [q.index for q in third.phases if not q.cached] == [k]

        retasked = dataclasses.replace(ep, task="put the cup in the box")  # every prompt changes
        _run(server, retasked, seg, cache=cache)
        assert len(server.requests) == 2 * n + 1

        repeated = _run(server, ep, seg, cache=cache, repeat=1)  # a repeat index asks again by design
        assert len(server.requests) == 3 * n + 1 and not any(q.cached for q in repeated.phases)
        _run(server, ep, seg, cache=cache, repeat=1)  # ... and is itself cached
        assert len(server.requests) == 3 * n + 1
    assert _problems(server) == []


def test_only_valid_answers_are_cached(
    server: OpenAITestServer, pick_place: tuple[Episode, Segmentation], tmp_path: Path
) -> None:
    ep, seg = pick_place
    n = len(seg.phases)
    server.add_faults(["malformed", "malformed"])  # phase 0 falls back
    with ResponseCache(tmp_path / "c.sqlite") as cache:
        first = _run(server, ep, seg, cache=cache)
        assert len(server.requests) == n + 1 and len(cache) == n - 1
        assert first.phases[0].request_hash not in cache
        assert all(p.request_hash in cache for p in first.phases[1:])
        second = _run(server, ep, seg, cache=cache)  # phase 0 is asked again (and later prompts follow its answer)
        assert second.phases[0].provenance == ("vl",) and not second.phases[0].cached
        assert second.phases[0].request_hash == first.phases[0].request_hash
        count = len(server.requests)
        third = _run(server, ep, seg, cache=cache)
    assert len(server.requests) == count and all(p.cached for p in third.phases)


def test_an_interrupted_episode_resumes_with_exactly_the_remaining_requests(
    server: OpenAITestServer, pick_place: tuple[Episode, Segmentation], tmp_path: Path
) -> None:
    ep, seg = pick_place
    n, k = len(seg.phases), 4

    def stop_after_k(record: PhaseReasoning) -> None:
        if record.index == k - 1:
            raise KeyboardInterrupt

    with ResponseCache(tmp_path / "c.sqlite") as cache:
        with pytest.raises(KeyboardInterrupt):
            _run(server, ep, seg, cache=cache, on_phase=stop_after_k)
        assert len(server.requests) == k
        resumed = _run(server, ep, seg, cache=cache)
    assert len(server.requests) == n
    assert [p.cached for p in resumed.phases] == [True] * k + [False] * (n - k)


class _OneBadEpisode(SyntheticSource):
    def load(self, index: int) -> Episode:
        if index == 2:
            raise ValueError("corrupt episode")
        return super().load(index)


def test_episodes_in_parallel_respect_max_in_flight_and_write_outputs(tmp_path: Path) -> None:
    lock = threading.Lock()
    now = peak = 0

    def slow_answer(request: RecordedRequest) -> dict[str, Any]:
        nonlocal now, peak
        with lock:
            now += 1
            peak = max(peak, now)
        time.sleep(0.03)
        with lock:
            now -= 1
        return default_answer(request)

    items = [("pick_place", s, 15.0) for s in range(3)] + [("long_hold", 0, 15.0), ("hesitation", 0, 15.0)]
    source = _OneBadEpisode("test", items)
    config = dataclasses.replace(CONFIG, max_in_flight=2)
    with (
        OpenAITestServer(answer=slow_answer) as srv,
        _backend(srv, config) as backend,
        ResponseCache(tmp_path / "c.sqlite") as cache,
    ):
        summary = reason_dataset(
            source,
            tmp_path,
            indices=[0, 1, 2, 3, 4],
            backend=backend,
            config=config,
            frames=FRAMES,
            cache=cache,
            executor=ThreadExecutor(workers=5),
        )
        assert srv.errors == [] and _problems(srv) == []
        n_requests = len(srv.requests)
    assert peak == 2 and summary.reasoning is not None and summary.reasoning["peak_in_flight"] == 2
    assert (summary.stage, summary.done, [i for i, _ in summary.failed]) == ("reason", [0, 1, 3, 4], [2])
    assert "corrupt episode" in summary.failed[0][1]
    doc = json.loads((tmp_path / "reason_summary.json").read_text())
    assert doc["stage"] == "reason" and doc["episodes_done"] == 4 and doc["episodes_failed"] == 1
    r = doc["reasoning"]
    assert r["vl_calls"] == r["requests"] == n_requests == r["phases"] == doc["phases"] and r["cached_hits"] == 0
    assert r["tokens_in"] > 0 and r["peak_in_flight"] == 2 and doc["failures"][0]["episode_index"] == 2
    assert (r["backend"], r["model"], r["visual"], r["repeat"]) == ("openai", "test-vl", True, 0)
    for index in summary.done:
        folder = tmp_path / f"episode_{index:06d}"
        phases = read_phases(folder / "phases.json")
        reasoning = read_reasoning(folder / "reasoning.json")
        assert [p.index for p in reasoning.phases] == [p.index for p in phases.phases]
        assert [(p.start_frame, p.end_frame) for p in reasoning.phases] == [
            (p.start_frame, p.end_frame) for p in phases.phases
        ]
        assert reasoning.backend == "openai" and reasoning.model == "test-vl" and reasoning.visual
        assert reasoning.episode_index == index and all(p.provenance == ["vl"] for p in reasoning.phases)
    assert not (tmp_path / "episode_000002").exists()


def test_real_video_triptychs(tmp_path: Path) -> None:
    from phaselabel.datasets.lerobot import open_lerobot
    from phaselabel.testing.lerobot_writer import write_lerobot
    from phaselabel.video import available_codecs

    if not available_codecs().get("h264", {}).get("encode"):
        pytest.skip("no H.264 encoder in this PyAV build")
    item = synthetic.generate("tremor_still", seed=0)
    root = write_lerobot([item], tmp_path / "ds", codec="h264")
    source = open_lerobot(root, profile="galaxea")
    with OpenAITestServer() as srv, _backend(srv) as backend:
        summary = reason_dataset(
            source, tmp_path / "out", indices=source.indices(), backend=backend, config=CONFIG, frames=FramesConfig()
        )
        assert srv.errors == [] and _problems(srv) == []
        requests = list(srv.requests)
    assert summary.failed == [] and summary.reasoning is not None
    assert summary.reasoning["requests"] == len(requests) > 0
    first_phase = next(r for r in requests if r.kind == "phase")  # after the episode's inventory call
    with Image.open(io.BytesIO(first_phase.images[0])) as img:
        width, height = img.size
        pixels = np.asarray(img.convert("RGB"))
    assert height == FramesConfig().head_height_px and width > 2 * height  # [left wrist | head | right wrist]
    assert pixels.std() > 10  # real camera content, not blank panels
    reasoning = read_reasoning(tmp_path / "out" / "episode_000000" / "reasoning.json")
    assert all(p.image_bytes < 300_000 for p in reasoning.phases)
