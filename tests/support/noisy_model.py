"""A scripted *weak* model for the OpenAI test server: right on most phases, unsure and often wrong on some.

Built like :class:`~support.scripted_model.ScriptedModel` (it knows the synthetic ground truth, reads the
phase's time range from the prompt, words every class in turn with free-form phrasings), but as a weak
vision-language model behaves when sampled K times at a temperature above 0:

- on a seeded ``unsure_fraction`` of the phases it has one wrong reading of one arm (the arm that acts, if
  one does): a wrong object from the inventory (with probability ``object_share``), or a confused class
  (approach for retract and back, hold for grasp, release for hold, hold for release, approach for idle);
  each sample gives that wrong reading with probability ``p_wrong``, else the true one, so samples disagree
  and the majority may be wrong;
- on a seeded ``steady_wrong_fraction`` of the phases every sample gives the wrong reading (a confident
  mistake, invisible to sample agreement);
- elsewhere every sample is right.

Which phases are unsure, which reading is wrong and what each sample says are pure functions of ``seed``,
the phase's time range and the request's sampling seed (``seed + k`` for sample k), so reruns and
threads give identical answers.
"""

from __future__ import annotations

import hashlib
import random
from dataclasses import dataclass, field
from typing import Any

from phaselabel.datasets.synthetic import GroundTruth
from support.oai_server import RecordedRequest, answer_dict, schema_inventory
from support.scripted_model import ScriptedModel, phase_range, salient

__all__ = ["CONFUSIONS", "NoisyModel", "WrongReading"]

#: The class a weak model confuses each true primitive with.
CONFUSIONS: dict[str, str] = {
    "approach": "retract",
    "retract": "approach",
    "grasp": "hold",
    "hold": "release",
    "release": "hold",
    "idle": "approach",
}


def _rng(*parts: object) -> random.Random:
    digest = hashlib.sha256("|".join(str(p) for p in parts).encode("utf-8")).digest()
    return random.Random(int.from_bytes(digest[:8], "big"))


@dataclass(frozen=True)
class WrongReading:
    """The wrong reading of one phase: which arm, and the primitive and object it says instead.

    Attributes:
        arm: ``left`` or ``right``.
        primitive: the primitive it says.
        target: the object it names.
        steady: every sample says it (else each with probability ``p_wrong``).
    """

    arm: str
    primitive: str
    target: str | None
    steady: bool


@dataclass
class NoisyModel:
    """Answer function for :class:`~support.oai_server.OpenAITestServer` (``answer=NoisyModel(truth, seed=…)``).

    Attributes:
        truth: the episode's ground truth.
        seed: chooses the unsure phases, their wrong readings and the samples' choices.
        unsure_fraction: share of phases on which samples disagree, in [0, 1].
        p_wrong: probability that a sample of an unsure phase gives the wrong reading.
        steady_wrong_fraction: share of phases on which every sample gives the wrong reading.
        object_share: chance that a wrong reading names a wrong object (where the arm acts on one and the
            inventory has another), else it confuses the class, in [0, 1].
        readings: per phase range, its wrong reading (None: a phase it gets right), as decided.
    """

    truth: GroundTruth
    seed: int = 0
    unsure_fraction: float = 0.2
    p_wrong: float = 0.5
    steady_wrong_fraction: float = 0.0
    object_share: float = 0.5
    readings: dict[tuple[float, float], WrongReading | None] = field(default_factory=dict)
    _words: ScriptedModel = field(init=False)

    def __post_init__(self) -> None:
        self._words = ScriptedModel(self.truth)

    def reading(self, lo: float, hi: float, inventory: list[str]) -> WrongReading | None:
        """The wrong reading of the phase ``[lo, hi)``, or None when the model gets it right."""
        if (lo, hi) in self.readings:
            return self.readings[lo, hi]
        rng = _rng("phase", self.seed, f"{lo:.3f}", f"{hi:.3f}")
        draw = rng.random()
        wrong: WrongReading | None = None
        if draw < self.unsure_fraction + self.steady_wrong_fraction:
            acting = [arm for arm in ("left", "right") if salient(self.truth, arm, lo, hi)[0] != "idle"]
            arm = rng.choice(acting or ["left", "right"])
            primitive, target = salient(self.truth, arm, lo, hi)
            others = [name for name in inventory if name != target]
            if primitive != "idle" and others and rng.random() < self.object_share:
                wrong_primitive, wrong_target = primitive, rng.choice(others)
            else:
                wrong_primitive = CONFUSIONS[primitive]
                wrong_target = target if target is not None else (rng.choice(inventory) if inventory else None)
            wrong = WrongReading(arm, wrong_primitive, wrong_target, steady=draw < self.steady_wrong_fraction)
        self.readings[lo, hi] = wrong
        return wrong

    def __call__(self, request: RecordedRequest) -> dict[str, Any]:
        lo, hi = phase_range(request)
        wrong = self.reading(lo, hi, schema_inventory(request))
        says_wrong = wrong is not None and (
            wrong.steady
            or _rng("sample", self.seed, f"{lo:.3f}", f"{hi:.3f}", request.body.get("seed")).random() < self.p_wrong
        )
        arms: dict[str, tuple[dict[str, Any], str | None]] = {}
        for arm in ("left", "right"):
            if says_wrong and wrong is not None and wrong.arm == arm:
                primitive, target = wrong.primitive, wrong.target
            else:
                primitive, target = salient(self.truth, arm, lo, hi)
            arms[arm] = self._words.say(arm, primitive, target, holding=primitive in ("grasp", "hold"))
        (left, held_left), (right, held_right) = arms["left"], arms["right"]
        summary = f"The left arm does '{left['verb']}'; the right arm does '{right['verb']}'."
        return answer_dict(summary, left, right, held_left, held_right)
