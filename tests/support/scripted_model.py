"""The scripted "model" of :mod:`phaselabel.testing.scripted`, served by the OpenAI test server.

:class:`ScriptedModel` answers every phase request with
:class:`~phaselabel.testing.scripted.ScriptedAnswers` (the in-process backend's answers, so the test server
and :class:`~phaselabel.testing.scripted.ScriptedBackend` say the same), reading the phase's time range from
the prompt and the inventory from the request's schema. It knows the synthetic episode's ground truth (as if
it saw the pictures) and words it like a real model: the most salient action of each phase, a different
free-form phrasing in adjacent phases, what each hand holds at the phase end, and (where asked) the slips
of :class:`~phaselabel.testing.scripted.Slips`: synonyms, a name change during a hold, a wrong
``same_object``, a hallucinated release.

:func:`salient` and :meth:`ScriptedModel.say` are the pieces other scripted test models
(:mod:`support.noisy_model`) build their own answers from.
"""

from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass, field, replace
from typing import Any

from phaselabel.datasets.synthetic import GroundTruth, LabelInterval
from phaselabel.testing.scripted import PHRASES, ScriptedAnswers, Slips
from support.oai_server import RecordedRequest, schema_inventory

__all__ = ["ScriptedModel", "phase_range", "salient"]

_RANGE_RE = re.compile(r"This phase lasts from ([0-9.]+) s to ([0-9.]+) s")
#: The event a phrasing of each primitive comes with (the others are ``OTHERS``), as the scripted answers say.
_EVENT = {"grasp": "ACQUIRE", "release": "RELEASE", "idle": "STABLE"}


def _overlap(iv: LabelInterval, lo: float, hi: float) -> float:
    return max(0.0, min(iv.end_s, hi) - max(iv.start_s, lo))


def phase_range(request: RecordedRequest) -> tuple[float, float]:
    """The phase's time range ``(start_s, end_s)`` as the prompt states it."""
    found = _RANGE_RE.search(request.prompt_text)
    if found is None:
        raise ValueError("the prompt does not say the phase's time range")
    return float(found.group(1)), float(found.group(2))


def salient(truth: GroundTruth, arm: str, lo: float, hi: float) -> tuple[str, str | None]:
    """The phase's most salient true primitive of ``arm`` and its target: a grasp when the arm closes on an
    object in ``[lo, hi)``, a release when it lets go, else the primitive that fills most of it."""
    rows = [iv for iv in truth.labels[arm] if _overlap(iv, lo, hi) > 0]
    labels = {iv.label for iv in rows}
    if "grasp" in labels:
        primitive = "grasp"
    elif "release" in labels:
        primitive = "release"
    else:
        primitive = max(rows, key=lambda iv: _overlap(iv, lo, hi)).label
    return primitive, next((iv.target for iv in rows if iv.label == primitive), None)


@dataclass
class ScriptedModel:
    """Answer function for :class:`~support.oai_server.OpenAITestServer` (``answer=ScriptedModel(truth)``).

    Attributes:
        truth: the episode's ground truth.
        spurious_release_s: a time (s) whose phase gets a hallucinated left-arm release, or None (added to
            the ``spurious_release_s`` of ``slips``).
        slips: the mistakes to make (:func:`~phaselabel.testing.scripted.slips_for` makes every kind once);
            none by default.
        answers: the scripted answers every phase request is answered with.
    """

    truth: GroundTruth
    spurious_release_s: float | None = None
    slips: Slips = field(default_factory=Slips)
    answers: ScriptedAnswers = field(init=False)
    _turn: Counter[str] = field(default_factory=Counter, init=False)

    def __post_init__(self) -> None:
        slips = self.slips
        if self.spurious_release_s is not None:
            slips = replace(slips, spurious_release_s=(*slips.spurious_release_s, self.spurious_release_s))
        self.answers = ScriptedAnswers(self.truth, slips)

    @property
    def verbs(self) -> list[tuple[str, str]]:
        """Every (arm, verb) the model said, in order."""
        return self.answers.verbs

    def say(self, arm: str, primitive: str, target: str | None, *, holding: bool) -> tuple[dict[str, Any], str | None]:
        """The arm answer for ``primitive`` on ``target`` in the next phrasing of it, and what the hand holds.

        For answer functions that choose the primitive themselves (:mod:`support.noisy_model`); the words are
        the scripted answers' (:data:`~phaselabel.testing.scripted.PHRASES`), used in turn.
        """
        phrases = PHRASES[primitive]
        verb = phrases[self._turn[primitive] % len(phrases)]
        self._turn[primitive] += 1
        self.verbs.append((arm, verb))
        obj = target if primitive != "idle" else None
        return (
            {
                "verb": verb,
                "object": obj,
                "contact": obj is not None and primitive in ("grasp", "hold", "release"),
                "event": _EVENT.get(primitive, "OTHERS"),
            },
            obj if holding and primitive != "release" else None,
        )

    def __call__(self, request: RecordedRequest) -> dict[str, Any]:
        lo, hi = phase_range(request)
        return self.answers.answer(lo, hi, schema_inventory(request))
