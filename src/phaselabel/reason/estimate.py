"""What a reasoning run would spend, without calling any model (``label --dry-run``, design §3).

:func:`estimate_episode` walks one episode's phases in order as :func:`~phaselabel.reason.run.reason_episode`
would, builds each phase's request and counts, per phase, the K = ``ReasonConfig.samples`` calls it needs
(retries and re-asks aside) less the samples the response cache already holds, with their tokens:

* **text**: the characters of the system prompt, the phase prompt and the picture labels the OpenAI-compatible
  backend adds (and the answer schema when it is written into the prompt), divided by
  :attr:`TokenRule.chars_per_token` (4 characters per token, the usual rule of thumb for English; models
  count their own way);
* **images**: per picture ``ceil(width / p) * ceil(height / p)`` tokens with ``p`` =
  :attr:`TokenRule.image_token_px` (28 px, one token per 28x28 px as Qwen2.5-VL merges its 14-px patches;
  README "Describing each phase" compares other models' rules), the picture size taken from the episode's
  first picture;
* **answers**: the characters of a compact JSON answer (the offline answer of the phase stands in) divided by
  ``chars_per_token``.

An episode without an object list first needs one inventory call (:mod:`phaselabel.reason.inventory`)
unless the cache holds its answer; it is counted with its own prompt and head pictures (its answer at 12
characters per allowed name), and since every phase prompt lists the names it returns, the phases of such an
episode count as calls (the task text's nouns stand in for the names). A phase's prompt carries the previous
phase's answer. While every sample of every phase so far is cached the
walk knows that answer (the cached replies, voted as a run would) and so the exact request, images included, and
asks the cache; from the first phase that needs a call on, later prompts carry an answer nobody knows yet, so
those phases count as calls with the offline answer standing in for the previous one (it has about the same
length). Without a cache, or with an empty one, no picture is made besides the first.
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace

from phaselabel.config import FramesConfig, ReasonConfig, SegmentConfig
from phaselabel.datasets.base import EpisodeSource
from phaselabel.episode import Episode
from phaselabel.errors import VideoError
from phaselabel.reason.backends.base import Backend, PhaseRequest
from phaselabel.reason.backends.kinematic import kinematic_answer
from phaselabel.reason.backends.openai_compat import schema_instructions
from phaselabel.reason.cache import ResponseCache
from phaselabel.reason.evidence import build_evidence
from phaselabel.reason.images import phase_time_points, phase_triptychs
from phaselabel.reason.inventory import inventory_request, known_inventory, task_nouns
from phaselabel.reason.prompt import build_request
from phaselabel.reason.run import sample_requests
from phaselabel.reason.schema import AnswerError, PhaseAnswer, parse_answer
from phaselabel.reason.vote import vote
from phaselabel.segment.pipeline import Segmentation, segment_episode

__all__ = ["RunEstimate", "TokenRule", "estimate_episode", "estimate_episodes"]


@dataclass(frozen=True, kw_only=True)
class TokenRule:
    """How tokens are estimated without a tokenizer.

    Attributes:
        chars_per_token: characters of prompt or answer text per token (> 0).
        image_token_px: side of the square of pixels that makes one image token, px (>= 1).
    """

    chars_per_token: float = 4.0
    image_token_px: int = 28

    def __post_init__(self) -> None:
        if not (isinstance(self.chars_per_token, (int, float)) and self.chars_per_token > 0):
            raise ValueError(f"TokenRule.chars_per_token must be > 0, got {self.chars_per_token!r}")
        if isinstance(self.image_token_px, bool) or not isinstance(self.image_token_px, int) or self.image_token_px < 1:
            raise ValueError(f"TokenRule.image_token_px must be an integer >= 1, got {self.image_token_px!r}")

    def text(self, chars: int) -> int:
        """Tokens of ``chars`` characters of text (rounded up)."""
        return math.ceil(chars / self.chars_per_token)

    def picture(self, width_px: int, height_px: int) -> int:
        """Tokens of one picture of ``width_px`` x ``height_px`` pixels."""
        p = self.image_token_px
        return math.ceil(width_px / p) * math.ceil(height_px / p)


@dataclass(frozen=True, kw_only=True)
class RunEstimate:
    """Calls and tokens a reasoning run would spend (one episode, or a sum).

    Attributes:
        episodes: episodes counted.
        phases: phases counted.
        calls: model calls still to make (K per phase, less the cached samples; inventory calls included).
        inventory_calls: of those, inventory calls (one per episode without an object list, unless cached).
        cached: sample answers the cache already holds (no call).
        pictures: pictures sent by those calls.
        text_tokens: prompt text tokens of those calls.
        image_tokens: image tokens of those calls.
        answer_tokens: answer tokens of those calls (estimated from an offline answer's length).
    """

    episodes: int = 0
    phases: int = 0
    calls: int = 0
    inventory_calls: int = 0
    cached: int = 0
    pictures: int = 0
    text_tokens: int = 0
    image_tokens: int = 0
    answer_tokens: int = 0

    @property
    def prompt_tokens(self) -> int:
        """Text and image tokens together (what the server counts as input)."""
        return self.text_tokens + self.image_tokens

    def __add__(self, other: RunEstimate) -> RunEstimate:
        return RunEstimate(
            episodes=self.episodes + other.episodes,
            phases=self.phases + other.phases,
            calls=self.calls + other.calls,
            inventory_calls=self.inventory_calls + other.inventory_calls,
            cached=self.cached + other.cached,
            pictures=self.pictures + other.pictures,
            text_tokens=self.text_tokens + other.text_tokens,
            image_tokens=self.image_tokens + other.image_tokens,
            answer_tokens=self.answer_tokens + other.answer_tokens,
        )

    def cost(self, config: ReasonConfig) -> float:
        """The tokens priced with ``config.price_in_per_mtok`` / ``price_out_per_mtok`` (per million tokens)."""
        return (self.prompt_tokens * config.price_in_per_mtok + self.answer_tokens * config.price_out_per_mtok) / 1e6


def _picture_tokens(episode: Episode, seg: Segmentation, frames: FramesConfig, rule: TokenRule) -> int:
    """Tokens of one picture of this episode (its first phase's first picture; 0 when it cannot be made)."""
    from PIL import Image

    first = seg.phases[0]
    try:
        shots = phase_triptychs(episode, first.start_s, first.end_s, replace(frames, min_points=1, max_points=1))
    except VideoError:
        return 0
    with Image.open(io.BytesIO(shots[0][1])) as img:
        width, height = img.size
    return rule.picture(width, height)


def _text_chars(request: PhaseRequest, schema_in_prompt: bool) -> int:
    labels = sum(len(f"Picture {i} at {t:.2f} s:") for i, t in enumerate(request.image_times_s, start=1))
    schema = len(schema_instructions(request.schema)) if schema_in_prompt else 0
    return len(request.system) + len(request.prompt) + labels + schema


def _cached_answers(
    cache: ResponseCache, request: PhaseRequest, backend: Backend, config: ReasonConfig
) -> list[PhaseAnswer]:
    """The valid cached answers of the samples of ``request`` (:func:`~phaselabel.reason.run.sample_requests`;
    a sample whose reply is missing or invalid: none)."""
    out = []
    params = dict(backend.generation_params())
    for sample in sample_requests(request, config):
        key = sample.cache_key(backend.name, backend.model, params)
        if key not in cache:
            continue
        hit = cache.get(key)
        if hit is None:
            continue
        try:
            out.append(parse_answer(hit.text, tuple(request.inventory)))
        except AnswerError:
            continue
    return out


def _inventory_call(episode: Episode, config: ReasonConfig, frames: FramesConfig, rule: TokenRule) -> RunEstimate:
    """The estimate of one inventory call (its own prompt and head pictures); zero when its pictures fail."""
    from PIL import Image

    try:
        request = inventory_request(episode, config=config.inventory, frames=frames)
    except VideoError:
        return RunEstimate()
    image_tokens = 0
    for jpeg in request.images:
        with Image.open(io.BytesIO(jpeg)) as img:
            image_tokens += rule.picture(*img.size)
    return RunEstimate(
        calls=1,
        inventory_calls=1,
        pictures=len(request.images),
        text_tokens=rule.text(_text_chars(request, schema_in_prompt=False)),
        image_tokens=image_tokens,
        answer_tokens=rule.text(12 * config.inventory.max_objects),
    )


def estimate_episode(
    episode: Episode,
    seg: Segmentation,
    *,
    backend: Backend,
    config: ReasonConfig,
    frames: FramesConfig,
    cache: ResponseCache | None = None,
    schema_in_prompt: bool = False,
    rule: TokenRule | None = None,
) -> RunEstimate:
    """The calls and tokens reasoning this episode with a visual backend would spend (module docstring).

    Args:
        episode: the episode.
        seg: its segmentation.
        backend: the visual backend a run would use (its name, model and generation parameters make the cache
            keys; it is not called).
        config: ``samples`` (K calls per phase), the evidence and inventory settings.
        frames: time points and picture size.
        cache: the response cache a run would use, or None.
        schema_in_prompt: the answer schema travels in the prompt (``--structured json_object`` or ``none``).
        rule: how tokens are counted; default :class:`TokenRule`.

    Returns:
        The episode's estimate.
    """
    tokens = rule or TokenRule()
    picture = _picture_tokens(episode, seg, frames, tokens)
    k = config.samples
    known = cache is not None and len(cache) > 0
    total = RunEstimate(episodes=1)
    inventory = known_inventory(episode, backend, config=config, frames=frames, cache=cache)
    if inventory is None:  # one call, whose names every phase prompt will list: unknown until it is made
        total += _inventory_call(episode, config, frames, tokens)
        names = task_nouns(episode.task)[: config.inventory.max_objects]
        known = False
    else:
        names = inventory.names
    previous: PhaseAnswer | None = None
    for evidence in build_evidence(episode, seg, config=config.evidence):
        ev = replace(evidence, previous=previous, inventory=names)
        phase = ev.phase
        times = phase_time_points(phase.start_s, phase.end_s, fps=episode.fps, config=frames)
        answers: list[PhaseAnswer] = []
        if known and cache is not None:
            try:
                shots = phase_triptychs(episode, phase.start_s, phase.end_s, frames)
            except VideoError:
                shots = [(t, b"") for t in times]
            request = build_request(
                episode, ev, images=[b for _, b in shots], image_times_s=[t for t, _ in shots], inventory=names
            )
            answers = _cached_answers(cache, request, backend, config)
        else:
            request = build_request(episode, ev, images=[b""] * len(times), image_times_s=times, inventory=names)
        calls = k - len(answers)
        stand_in = kinematic_answer(ev, config=config.kinematic)
        if calls == 0:
            previous = answers[0] if k == 1 else vote(answers).answer
        else:
            known = False  # later prompts carry an answer not known yet
            previous = stand_in
        answer_chars = len(json.dumps(stand_in.model_dump(mode="json"), separators=(",", ":")))
        total += RunEstimate(
            phases=1,
            calls=calls,
            cached=len(answers),
            pictures=calls * len(times),
            text_tokens=calls * tokens.text(_text_chars(request, schema_in_prompt)),
            image_tokens=calls * len(times) * picture,
            answer_tokens=calls * tokens.text(answer_chars),
        )
    return total


def estimate_episodes(
    source: EpisodeSource,
    indices: Sequence[int],
    *,
    backend: Backend,
    config: ReasonConfig,
    frames: FramesConfig,
    segment: SegmentConfig,
    cache: ResponseCache | None = None,
    schema_in_prompt: bool = False,
    rule: TokenRule | None = None,
) -> Iterator[tuple[int, RunEstimate]]:
    """:func:`estimate_episode` of each episode of ``indices`` (loaded and segmented one at a time), in order."""
    for index in indices:
        episode = source.load(index)
        try:
            seg = segment_episode(episode, segment)
            yield (
                index,
                estimate_episode(
                    episode,
                    seg,
                    backend=backend,
                    config=config,
                    frames=frames,
                    cache=cache,
                    schema_in_prompt=schema_in_prompt,
                    rule=rule,
                ),
            )
        finally:
            episode.close()
