"""K sampled answers per phase (``ReasonConfig.samples``) against the real test server and openai backend."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from phaselabel.aggregate.lexicon import canonical_class
from phaselabel.config import FramesConfig, ReasonConfig, SegmentConfig
from phaselabel.datasets import synthetic
from phaselabel.episode import Episode
from phaselabel.errors import ConfigError
from phaselabel.reason.backends.base import PhaseRequest
from phaselabel.reason.backends.kinematic import KinematicBackend
from phaselabel.reason.backends.openai_compat import OpenAICompatBackend
from phaselabel.reason.cache import ResponseCache
from phaselabel.reason.limits import RequestLimiter
from phaselabel.reason.run import EpisodeReasoning, reason_episode, sample_requests
from phaselabel.reason.vote import Share
from phaselabel.segment.pipeline import Segmentation, segment_episode
from support.oai_server import OpenAITestServer, RecordedRequest, default_answer

CONFIG = ReasonConfig(timeout_s=2.0, max_retries=0, backoff_base_s=0.01, reask_on_invalid=0, samples=3)
FRAMES = FramesConfig(head_height_px=48, wrist_height_px=48, max_points=2)


@pytest.fixture(scope="module")
def pick_place() -> tuple[Episode, Segmentation]:
    ep = synthetic.generate("pick_place", seed=0).episode
    return ep, segment_episode(ep, SegmentConfig())


def by_seed(request: RecordedRequest) -> dict[str, Any]:
    """The default answer, but sample 2 (seed 2) says the left arm lets go of something: a 2-to-1 split."""
    answer = default_answer(request)
    if request.body.get("seed") == 2:
        answer["left"] = {"verb": "let go", "object": None, "contact": False, "event": "RELEASE"}
    return answer


@pytest.fixture
def server() -> Iterator[OpenAITestServer]:
    with OpenAITestServer(answer=by_seed) as srv:
        yield srv
    assert srv.errors == []


def _run(
    srv: OpenAITestServer, ep: Episode, seg: Segmentation, config: ReasonConfig, cache: ResponseCache | None = None
) -> EpisodeReasoning:
    with OpenAICompatBackend(model="test-vl", base_url=srv.url, api_key="k", config=config) as backend:
        return reason_episode(ep, seg, backend, config=config, frames=FRAMES, cache=cache, limiter=RequestLimiter(2))


def test_k_samples_are_asked_at_the_sample_temperature_with_distinct_seeds_and_a_rerun_is_free(
    server: OpenAITestServer, pick_place: tuple[Episode, Segmentation], tmp_path: Path
) -> None:
    ep, seg = pick_place
    n = len(seg.phases)
    with ResponseCache(tmp_path / "c.sqlite") as cache:
        first = _run(server, ep, seg, CONFIG, cache)
        assert len(server.requests) == 3 * n and len(cache) == 3 * n
        assert all(not r.problems for r in server.requests)
        assert {r.body["temperature"] for r in server.requests} == {0.7}
        # phases in order; the K samples of a phase at once (any order among them)
        assert [sorted(r.body["seed"] for r in server.requests[3 * i : 3 * i + 3]) for i in range(n)] == [[0, 1, 2]] * n
        assert all(len({r.prompt_text for r in server.requests[3 * i : 3 * i + 3]}) == 1 for i in range(n))
        for i, rec in enumerate(first.phases):
            assert rec.attempts == 3 and len(rec.samples) == 3 and rec.provenance == ("vl",)
            assert [s.sample for s in rec.samples] == [0, 1, 2]
            assert len({s.request_hash for s in rec.samples}) == 3 and rec.request_hash == rec.samples[0].request_hash
            s0 = rec.samples[0].answer
            assert s0 is not None and rec.samples[1].answer == s0  # seeds 0 and 1 answer alike; seed 2 lets go
            assert rec.answer == s0 and rec.vote is not None  # the voted answer is the majority's
            unanimous = canonical_class(s0.left.verb, s0.left.event)[0] == "release"
            assert rec.vote.shares["left.verb"] == (Share(3, 3) if unanimous else Share(2, 3))
            assert rec.vote.shares["right.verb"] == Share(3, 3)
            if i:  # the next prompt carries the voted answer
                prompt = server.requests[3 * i].prompt_text
                assert json.dumps(first.phases[i - 1].answer.summary)[1:-1] in prompt
        doc = first.phases[0].to_dict()
        assert [s["sample"] for s in doc["samples"]] == [0, 1, 2]  # type: ignore[index]
        assert doc["votes"]["left.verb"] in ([2, 3], [3, 3])  # type: ignore[index]

        again = _run(server, ep, seg, CONFIG, cache)  # everything cached: no request
        assert len(server.requests) == 3 * n
        assert all(p.cached and p.attempts == 0 and p.provenance == ("vl", "cached") for p in again.phases)
        assert again.answers == first.answers and again.totals.cached_hits == n and again.totals.requests == 0

        five = _run(server, ep, seg, dataclasses.replace(CONFIG, samples=5), cache)  # 2 more samples per phase
        assert len(server.requests) == 5 * n and five.answers == first.answers
        assert [
            sorted(r.body["seed"] for r in server.requests[3 * n + 2 * i : 3 * n + 2 * i + 2]) for i in range(n)
        ] == [[3, 4]] * n


def test_one_sample_keeps_the_temperature_and_the_cache_keys_of_before(
    server: OpenAITestServer, pick_place: tuple[Episode, Segmentation]
) -> None:
    ep, seg = pick_place
    one = _run(server, ep, seg, dataclasses.replace(CONFIG, samples=1))
    assert {r.body["temperature"] for r in server.requests} == {0.0} and len(server.requests) == len(seg.phases)
    assert all(p.samples == () and p.vote is None for p in one.phases)
    assert "samples" not in one.phases[0].to_dict() and "votes" not in one.phases[0].to_dict()


def _legacy_key(request: PhaseRequest, params: dict[str, Any]) -> str:
    """The cache key exactly as it was computed before samples existed."""
    h = hashlib.sha256()
    for part in (
        "openai",
        "m",
        request.system,
        request.prompt,
        json.dumps(params, sort_keys=True),
        json.dumps(request.schema, sort_keys=True),
        str(request.repeat),
    ):
        h.update(part.encode("utf-8"))
        h.update(b"\x00")
    for image in request.images:
        h.update(hashlib.sha256(image).digest())
    return h.hexdigest()


def test_sample_and_repeat_indices_are_distinct_cache_keys_and_sample_0_keeps_the_old_key(
    pick_place: tuple[Episode, Segmentation],
) -> None:
    ep, _ = pick_place
    from phaselabel.reason.evidence import build_evidence
    from phaselabel.reason.prompt import build_request

    ev = build_evidence(ep, pick_place[1], config=CONFIG.evidence)[0]
    req = build_request(ep, ev, images=(b"jpeg",), image_times_s=(0.0,))
    params = {"temperature": 0.0, "seed": 0}
    keys = {
        (r, k): dataclasses.replace(req, repeat=r, sample=k).cache_key("openai", "m", params)
        for r in range(3)
        for k in range(3)
    }
    assert len(set(keys.values())) == 9
    assert keys[0, 0] == _legacy_key(req, params)
    assert keys[1, 0] == _legacy_key(dataclasses.replace(req, repeat=1), params)


def test_sampled_requests_carry_the_sample_temperature_and_keep_the_keys_of_before(
    pick_place: tuple[Episode, Segmentation],
) -> None:
    from phaselabel.reason.evidence import build_evidence
    from phaselabel.reason.prompt import build_request

    ep, seg = pick_place
    req = build_request(ep, build_evidence(ep, seg, config=CONFIG.evidence)[0], images=(b"jpeg",), image_times_s=(0.0,))
    params = {"temperature": 0.0, "seed": 0, "max_tokens": 700, "structured": "auto"}
    three = sample_requests(req, CONFIG)
    assert [(r.sample, r.temperature) for r in three] == [(0, 0.7), (1, 0.7), (2, 0.7)]
    assert three[1].sent_params(params) == {**params, "temperature": 0.7} and req.sent_params(params) == params
    # sample 0 of K > 1 hashes as it did when the backend sent the sample temperature with every request
    assert three[0].cache_key("openai", "m", params) == _legacy_key(req, {**params, "temperature": 0.7})
    assert req.cache_key("openai", "m", params) == _legacy_key(req, params)
    assert sample_requests(req, dataclasses.replace(CONFIG, samples=1)) == (req,)


def _breaks(seeds: set[int]) -> Any:
    """An answer function whose first-phase replies to the samples of these seeds are not JSON."""

    def answer(request: RecordedRequest) -> dict[str, Any] | str:
        if "first phase" in request.prompt_text.lower() and request.body.get("seed") in seeds:
            return "no JSON here"
        return default_answer(request)

    return answer


def test_a_failed_sample_counts_against_the_vote_and_all_failed_falls_back(
    pick_place: tuple[Episode, Segmentation],
) -> None:
    ep, seg = pick_place
    n = len(seg.phases)
    with OpenAITestServer(answer=_breaks({1})) as srv:  # sample 1 of phase 0 answers nonsense (no re-ask)
        result = _run(srv, ep, seg, CONFIG)
    first = result.phases[0]
    assert first.fallback is None and first.visual and [s.answer is None for s in first.samples] == [False, True, False]
    assert first.samples[1].fallback == "invalid_answer" and first.vote is not None
    assert first.vote.shares["left.verb"] == Share(2, 3)  # the two answers agree; the failure counts against
    assert len(srv.requests) == 3 * n
    with OpenAITestServer(answer=_breaks({0, 1, 2})) as srv:
        result = _run(srv, ep, seg, CONFIG)
    assert result.phases[0].fallback == "invalid_answer" and result.phases[0].provenance == ("vl_failed", "kinematic")
    assert result.phases[0].vote is None and len(result.phases[0].samples) == 3
    assert all(p.vote is not None for p in result.phases[1:])


def test_the_offline_reasoner_ignores_samples(pick_place: tuple[Episode, Segmentation]) -> None:
    ep, seg = pick_place
    result = reason_episode(ep, seg, KinematicBackend(), config=CONFIG, frames=FRAMES)
    assert all(p.samples == () and p.vote is None and p.provenance == ("kinematic",) for p in result.phases)


def test_samples_and_sample_temperature_are_checked() -> None:
    assert ReasonConfig().samples == 1 and ReasonConfig().answer_temperature == 0.0
    assert ReasonConfig(samples=2).answer_temperature == 0.7
    for bad in ({"samples": 0}, {"samples": True}, {"samples": 2.0}, {"sample_temperature": 0.0}):
        with pytest.raises(ConfigError, match=r"ReasonConfig\.(samples|sample_temperature)"):
            ReasonConfig(**bad)  # type: ignore[arg-type]


def test_the_k_samples_of_a_phase_are_asked_at_once_within_the_limits(
    pick_place: tuple[Episode, Segmentation],
) -> None:
    ep, seg = pick_place
    n = len(seg.phases)
    latency_s = 0.25
    limiter = RequestLimiter(3)
    with OpenAITestServer(latency_s=latency_s) as srv:
        with OpenAICompatBackend(model="test-vl", base_url=srv.url, api_key="k", config=CONFIG) as backend:
            started = time.perf_counter()
            reason_episode(ep, seg, backend, config=CONFIG, frames=FRAMES, limiter=limiter)
            wall_s = time.perf_counter() - started
    assert len(srv.requests) == 3 * n and limiter.stats().peak_in_flight == 3
    assert wall_s < 2 * n * latency_s  # one after the other would take 3 * n * latency_s
