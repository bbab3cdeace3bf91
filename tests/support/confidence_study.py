"""The scripted-noise study of the row confidence (issue 17): label synthetic episodes with a weak model, score rows.

Each episode is labelled by :func:`phaselabel.label` through a real :class:`~support.oai_server.OpenAITestServer`
answering with a :class:`~support.noisy_model.NoisyModel`, K samples per phase. Every arm row is then scored
against the synthetic ground truth in the rows' vocabulary (:func:`~phaselabel.evaluate.truth.truth_stream_labels`):
a row is **wrong** when, over more than half of its frames, its kind differs from the true label or (where the
truth is not idle) its object differs from the true target (names compared case-insensitively). Base rows are
scored on their kind alone (the noisy model does not touch the base).

:func:`wrong_share_in_doubt` measures how much of the wrong rows the least confident rows hold, by count, with
ties in confidence at the cut shared evenly (the expected value of a random order among equals).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from phaselabel.aggregate.rows import StreamRow
from phaselabel.config import FramesConfig, LabelConfig, ReasonConfig
from phaselabel.datasets.synthetic import SyntheticEpisode
from phaselabel.evaluate.compare import frame_labels
from phaselabel.evaluate.truth import truth_stream_labels
from phaselabel.pipeline import Labels, label
from phaselabel.reason.backends.openai_compat import OpenAICompatBackend
from support.noisy_model import NoisyModel
from support.oai_server import OpenAITestServer

__all__ = ["STUDY_FRAMES", "ScoredRow", "label_with_noise", "mean", "scored_rows", "wrong_share_in_doubt"]

#: Small pictures keep the study fast (the noisy model does not look at them).
STUDY_FRAMES = FramesConfig(head_height_px=48, wrist_height_px=48, max_points=2)


@dataclass(frozen=True, kw_only=True)
class ScoredRow:
    """One row of the study: its confidence and whether it is wrong.

    Attributes:
        episode: ``scenario:seed``.
        row: the row.
        wrong: its kind or object disagrees with the truth over most of its time.
    """

    episode: str
    row: StreamRow
    wrong: bool

    @property
    def confidence(self) -> float:
        """The row's confidence (0 when unset)."""
        return self.row.confidence if self.row.confidence is not None else 0.0


def label_with_noise(
    item: SyntheticEpisode, *, samples: int, model: dict[str, Any], config: LabelConfig | None = None
) -> tuple[Labels, NoisyModel, int]:
    """Label one synthetic episode through the test server answering as a :class:`NoisyModel`.

    Args:
        item: the episode with its truth.
        samples: K answers per phase.
        model: keyword arguments of :class:`NoisyModel` besides the truth (``seed``, ``unsure_fraction``, …).
        config: label settings (default: small pictures, no retries); ``samples`` replaces its K.

    Returns:
        The labels, the model (its decided readings) and the number of requests the server answered.
    """
    base = config or LabelConfig(frames=STUDY_FRAMES, reason=ReasonConfig(max_retries=0, timeout_s=5.0))
    cfg = dataclasses.replace(base, reason=dataclasses.replace(base.reason, samples=samples))
    noisy = NoisyModel(item.truth, **model)
    with OpenAITestServer(answer=noisy) as server:
        with OpenAICompatBackend(model="test-vl", base_url=server.url, api_key="k", config=cfg.reason) as backend:
            labels = label(item.episode, backend, cfg)
    if server.errors or any(r.problems for r in server.requests):
        raise AssertionError(f"test server: {server.errors or [r.problems for r in server.requests if r.problems]}")
    return labels, noisy, len(server.requests)


def _same(a: object, b: object) -> bool:
    return (a.lower() if isinstance(a, str) else a) == (b.lower() if isinstance(b, str) else b)


def scored_rows(
    name: str, item: SyntheticEpisode, labels: Labels, *, streams: Sequence[str] = ("left", "right")
) -> list[ScoredRow]:
    """Every row of ``streams`` of the episode called ``name`` with whether it is wrong (module docstring)."""
    ts = np.asarray(item.episode.timestamps, dtype=np.float64)
    truth = truth_stream_labels(item.truth)
    out: list[ScoredRow] = []
    for stream in streams:
        kinds = frame_labels(truth[stream], ts, key="label")
        targets = frame_labels(truth[stream], ts, key="target")
        for row in labels.streams[stream]:
            frames = range(row.start_frame, row.end_frame)
            if stream == "base":
                right = [kinds[f] == row.kind for f in frames]
            else:
                right = [kinds[f] == row.kind and (kinds[f] == "idle" or _same(targets[f], row.object)) for f in frames]
            out.append(ScoredRow(episode=name, row=row, wrong=sum(right) * 2 <= len(right)))
    return out


def wrong_share_in_doubt(rows: Sequence[ScoredRow], fraction: float) -> float:
    """The share of the wrong rows that the least confident ``ceil(fraction * N)`` rows hold (1.0 without wrong rows).

    Rows tied in confidence at the cut count in proportion to the places left for them.
    """
    wrong_total = sum(r.wrong for r in rows)
    if not wrong_total:
        return 1.0
    budget = math.ceil(fraction * len(rows))
    caught = 0.0
    values = sorted({r.confidence for r in rows})
    for value in values:
        tied = [r for r in rows if r.confidence == value]
        take = min(budget, len(tied))
        caught += sum(r.wrong for r in tied) * take / len(tied)
        budget -= take
        if budget <= 0:
            break
    return caught / wrong_total


def mean(values: Sequence[float]) -> float:
    """The mean, NaN for no values."""
    return float(sum(values) / len(values)) if values else float("nan")
