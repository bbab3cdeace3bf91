"""A scripted "model" for the OpenAI test server that answers like a real vision-language model would.

It knows the synthetic episode's ground truth (as if it saw the pictures) and reads the phase's time
range from the prompt. Like real models it

- describes each phase by its most salient action: a grasp when the arm closes on an object in it,
  a release when it lets go, else the action that fills most of the phase;
- never uses the canonical class names consistently: each class has several free-form phrasings
  ("pick up", "grab", "move toward", "carry", "set down", "pull back", "rest", …), and adjacent phases
  get different ones;
- names objects from the inventory;
- and can be told to hallucinate a release (``spurious_release_s``: the phase containing that time
  is described as "let go of" with a RELEASE event although the gripper never opens).
"""

from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from phaselabel.datasets.synthetic import GroundTruth, LabelInterval
from support.oai_server import RecordedRequest, answer_dict

__all__ = ["PHRASES", "ScriptedModel", "phase_range", "salient"]

#: Free-form phrasings per primitive, used in turn (adjacent phases disagree in wording).
PHRASES: dict[str, tuple[str, ...]] = {
    "approach": ("reach toward", "move to", "extend toward", "approaching"),
    "grasp": ("pick up", "grab", "grasps", "take hold of"),
    "hold": ("carry", "lift", "holding", "transport"),
    "release": ("set down", "let go of", "put down", "drop"),
    "retract": ("pull back", "withdraw", "back off", "retracting"),
    "idle": ("stay still", "wait", "remain still", "no action"),
}
_EVENT = {"grasp": "ACQUIRE", "release": "RELEASE", "idle": "STABLE"}
_RANGE_RE = re.compile(r"This phase lasts from ([0-9.]+) s to ([0-9.]+) s")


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
        truth: the episode's ground truth (its primitive labels per arm).
        spurious_release_s: time (s) whose phase gets a hallucinated left-arm release, or None.
        verbs: every (arm, verb) the model said, in order.
    """

    truth: GroundTruth
    spurious_release_s: float | None = None
    verbs: list[tuple[str, str]] = field(default_factory=list)
    _turn: Counter[str] = field(default_factory=Counter)

    def _arm(self, arm: str, lo: float, hi: float, hallucinate: bool) -> tuple[dict[str, Any], str | None]:
        if hallucinate:
            rows = [iv for iv in self.truth.labels[arm] if _overlap(iv, lo, hi) > 0]
            primitive, target = "release", next((iv.target for iv in rows if iv.target), None)
        else:
            primitive, target = salient(self.truth, arm, lo, hi)
        return self.say(arm, primitive, target, holding=primitive in ("grasp", "hold"))

    def say(self, arm: str, primitive: str, target: str | None, *, holding: bool) -> tuple[dict[str, Any], str | None]:
        """The arm answer for ``primitive`` on ``target`` in the next phrasing of it, and what the hand holds."""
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
        hallucinate = self.spurious_release_s is not None and lo <= self.spurious_release_s < hi
        left, held_left = self._arm("left", lo, hi, hallucinate)
        right, held_right = self._arm("right", lo, hi, False)
        summary = f"The left arm does '{left['verb']}'; the right arm does '{right['verb']}'."
        return answer_dict(summary, left, right, held_left, held_right)
