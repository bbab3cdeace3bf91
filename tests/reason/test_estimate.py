"""The dry-run estimate (reason/estimate.py): token rules with exact values, calls per phase and sample."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Sequence

import numpy as np
import pytest
from numpy.typing import NDArray

from phaselabel.config import FramesConfig, ReasonConfig, SegmentConfig
from phaselabel.datasets import synthetic
from phaselabel.reason.backends.openai_compat import OpenAICompatBackend
from phaselabel.reason.estimate import RunEstimate, TokenRule, estimate_episode
from phaselabel.reason.images import phase_time_points
from phaselabel.segment.pipeline import segment_episode


@pytest.fixture
def backend() -> Iterator[OpenAICompatBackend]:
    """A backend that is never called: it names the cache keys."""
    with OpenAICompatBackend(model="m", base_url="http://127.0.0.1:9/v1", api_key="k", config=ReasonConfig()) as b:
        yield b


def test_token_rules() -> None:
    rule = TokenRule()
    assert rule.text(0) == 0 and rule.text(4) == 1 and rule.text(5) == 2
    assert rule.picture(597, 448) == 22 * 16 == 352  # README: a 597x448 head view is 352 tokens at 28 px
    assert rule.picture(1199, 448) == 43 * 16 == 688
    assert TokenRule(image_token_px=14).picture(597, 448) == 43 * 32
    for bad in ({"chars_per_token": 0.0}, {"image_token_px": 0}, {"image_token_px": 2.5}):
        with pytest.raises(ValueError, match="TokenRule"):
            TokenRule(**bad)  # type: ignore[arg-type]


def test_without_a_cache_every_phase_costs_k_calls_of_its_pictures(backend: OpenAICompatBackend) -> None:
    ep = synthetic.generate("pick_place", seed=0).episode
    seg = segment_episode(ep, SegmentConfig())
    frames = FramesConfig()
    points = [len(phase_time_points(p.start_s, p.end_s, fps=ep.fps, config=frames)) for p in seg.phases]
    one = estimate_episode(ep, seg, backend=backend, config=ReasonConfig(), frames=frames)
    three = estimate_episode(ep, seg, backend=backend, config=ReasonConfig(samples=3), frames=frames)
    assert one.phases == len(seg.phases) and one.calls == len(seg.phases) and one.cached == 0
    assert one.pictures == sum(points) and three.pictures == 3 * sum(points)
    assert three.calls == 3 * one.calls and three.prompt_tokens == 3 * one.prompt_tokens
    assert one.image_tokens % one.pictures == 0 and one.text_tokens > 0 and one.answer_tokens > 0
    schema = estimate_episode(ep, seg, backend=backend, config=ReasonConfig(), frames=frames, schema_in_prompt=True)
    assert schema.text_tokens > one.text_tokens and schema.image_tokens == one.image_tokens
    total = one + three
    assert total.calls == 4 * one.calls and total.episodes == 2
    priced = ReasonConfig(price_in_per_mtok=2.0, price_out_per_mtok=10.0)
    assert RunEstimate(text_tokens=400_000, image_tokens=100_000, answer_tokens=10_000).cost(priced) == 1.1


class GreyCamera:
    """A fake 64x48 camera."""

    def frames_at(self, times_s: Sequence[float]) -> list[NDArray[np.uint8]]:
        return [np.full((48, 64, 3), 128, np.uint8) for _ in times_s]


def test_an_episode_without_an_object_list_counts_its_inventory_call(backend: OpenAICompatBackend) -> None:
    ep = synthetic.generate("pick_place", seed=0).episode
    ep = dataclasses.replace(ep, objects=(), cameras={"head": GreyCamera()})
    seg = segment_episode(ep, SegmentConfig())
    config = ReasonConfig(samples=2)
    est = estimate_episode(ep, seg, backend=backend, config=config, frames=FramesConfig())
    assert est.inventory_calls == 1 and est.calls == 2 * len(seg.phases) + 1
    assert (
        est.pictures
        == 2 * sum(len(phase_time_points(p.start_s, p.end_s, fps=ep.fps, config=FramesConfig())) for p in seg.phases)
        + config.inventory.head_points
    )
