"""A scripted "model" that answers phases of synthetic episodes as a vision-language model would.

It knows the episode's ground truth (as if it saw the pictures). Like a real model it describes each
phase by its most salient action (a grasp when the arm closes on an object in it, a release when it
lets go, else the action that fills most of the phase), never words the classes consistently (each has
several free-form phrasings, used in turn), says what each hand holds at the end of the phase and
whether both hold the same object. It can also be told to make the mistakes real models make
(:class:`Slips`), which the consistency check (design §4.1) must repair or flag:

* ``synonyms``: the same object named differently from phase to phase ("cup", "mug");
* ``name_change_s``: from the phase holding that time to the end of the hold, the held object goes by
  another name;
* ``wrong_same_object_s``: the phase holding that time gets ``same_object`` the wrong way round;
* ``spurious_release_s``: the phase holding that time is described as a release of the left hand
  although the gripper never opens (a release of nothing held, or inside a hold).

Names are only used when the request's inventory has them. :class:`ScriptedBackend` is the in-process
:class:`~phaselabel.reason.backends.base.Backend` (for benches); the OpenAI-compatible test server of the
test suite serves the same answers over HTTP.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from phaselabel.datasets.synthetic import GroundTruth, LabelInterval
from phaselabel.reason.backends.base import BackendReply, PhaseRequest

__all__ = ["PHRASES", "SYNONYMS", "ScriptedAnswers", "ScriptedBackend", "Slips", "slips_for", "with_synonyms"]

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
#: The other names the scripted model gives the synthetic objects.
SYNONYMS: dict[str, tuple[str, ...]] = {"cup": ("mug",), "box": ("container",), "tray": ("platter",)}
_ARMS = ("left", "right")


@dataclass(frozen=True)
class Slips:
    """The mistakes the scripted model makes (all off by default).

    Attributes:
        synonyms: object → other names for it, used in turn with the object's own name (only names the
            request's inventory has).
        name_change_s: times, s: the hold around each is named by the object's first synonym from that phase on.
        wrong_same_object_s: times, s: the phase holding each answers ``same_object`` wrongly.
        spurious_release_s: times, s: the phase holding each describes a left-hand release that never happens.
    """

    synonyms: Mapping[str, Sequence[str]] = field(default_factory=dict)
    name_change_s: tuple[float, ...] = ()
    wrong_same_object_s: tuple[float, ...] = ()
    spurious_release_s: tuple[float, ...] = ()


def _overlap(iv: LabelInterval, lo: float, hi: float) -> float:
    return max(0.0, min(iv.end_s, hi) - max(iv.start_s, lo))


@dataclass
class ScriptedAnswers:
    """The answers of one synthetic episode, phase by phase (call :meth:`answer` in phase order).

    Attributes:
        truth: the episode's ground truth.
        slips: the mistakes to make.
        verbs: every (arm, verb) said so far, in order.
    """

    truth: GroundTruth
    slips: Slips = field(default_factory=Slips)
    verbs: list[tuple[str, str]] = field(default_factory=list)
    _turn: Counter[str] = field(default_factory=Counter)

    def _held(self, arm: str, t: float) -> tuple[str | None, tuple[float, float] | None]:
        """What ``arm`` holds at time ``t`` and the hold's interval."""
        for p in self.truth.possession.get(arm, ()):
            if p.start_s <= t < p.end_s:
                return p.target, (p.start_s, p.end_s)
        return None, None

    def _name(self, obj: str | None, lo: float, hi: float, arm: str, inventory: Sequence[str]) -> str | None:
        """The name this phase gives ``obj``: a name change inside its hold, else a synonym in turn."""
        if obj is None:
            return None
        allowed = {n.lower() for n in inventory}
        others = [n for n in self.slips.synonyms.get(obj, ()) if not allowed or n.lower() in allowed]
        held, span = self._held(arm, (lo + hi) / 2)
        if others and held == obj and span is not None:
            if any(span[0] <= t < span[1] and t < hi for t in self.slips.name_change_s):
                return others[0]
        if not others:
            return obj
        names = [obj, obj, *others]  # the model's own name twice as often as each synonym
        key = f"name:{obj}"
        name = names[self._turn[key] % len(names)]
        self._turn[key] += 1
        return name

    def _arm(self, arm: str, lo: float, hi: float, spurious: bool, inventory: Sequence[str]) -> dict[str, Any]:
        rows = [iv for iv in self.truth.labels[arm] if _overlap(iv, lo, hi) > 0]
        if spurious:
            primitive = "release"
            target = next((iv.target for iv in rows if iv.target), None)
        else:
            labels = {iv.label for iv in rows}
            if "grasp" in labels:
                primitive = "grasp"
            elif "release" in labels:
                primitive = "release"
            else:
                primitive = max(rows, key=lambda iv: _overlap(iv, lo, hi)).label
            target = next((iv.target for iv in rows if iv.label == primitive), None)
        phrases = PHRASES[primitive]
        verb = phrases[self._turn[primitive] % len(phrases)]
        self._turn[primitive] += 1
        self.verbs.append((arm, verb))
        obj = self._name(target if primitive != "idle" else None, lo, hi, arm, inventory)
        return {
            "verb": verb,
            "object": obj,
            "contact": obj is not None and primitive in ("grasp", "hold", "release"),
            "event": _EVENT.get(primitive, "OTHERS"),
        }

    def answer(self, lo: float, hi: float, inventory: Sequence[str] = ()) -> dict[str, Any]:
        """The answer (as JSON-ready dict) for the phase ``[lo, hi)`` seconds."""

        def inside(times: Sequence[float]) -> bool:
            return any(lo <= t < hi for t in times)

        arms = {
            arm: self._arm(arm, lo, hi, arm == "left" and inside(self.slips.spurious_release_s), inventory)
            for arm in _ARMS
        }
        end = max(lo, hi - 1e-6)
        held = {}
        for arm in _ARMS:
            obj, _ = self._held(arm, end)
            held[arm] = self._name(obj, lo, hi, arm, inventory) if obj is not None else None
        truly_same = (
            self._held("left", end)[0] is not None and self._held("left", end)[0] == self._held("right", end)[0]
        )
        same = truly_same != inside(self.slips.wrong_same_object_s)
        summary = f"The left arm does '{arms['left']['verb']}'; the right arm does '{arms['right']['verb']}'."
        return {
            "summary": summary,
            "nav_target": None,
            "left": arms["left"],
            "right": arms["right"],
            "holding": {"left": held["left"], "right": held["right"], "same_object": same},
        }


class ScriptedBackend:
    """In-process backend answering with :class:`ScriptedAnswers` (no HTTP, no images: ``visual`` False).

    Args:
        truth: the episode's ground truth.
        slips: the mistakes to make.
    """

    name = "scripted"
    model = "scripted-truth"
    visual = False

    def __init__(self, truth: GroundTruth, slips: Slips | None = None) -> None:
        self.answers = ScriptedAnswers(truth, slips or Slips())

    def generation_params(self) -> dict[str, Any]:
        """No generation parameters."""
        return {}

    def complete(self, request: PhaseRequest, *, feedback: str | None = None) -> BackendReply:
        """Answer the request's phase (its time range comes from the request's evidence)."""
        phase = request.evidence.phase
        answer = self.answers.answer(phase.start_s, phase.end_s, request.inventory)
        return BackendReply(text=json.dumps(answer), model=self.model, structured="json_schema")


def slips_for(truth: GroundTruth) -> Slips:
    """Every kind of slip once where the episode allows it (deterministic in the truth).

    Synonyms for the objects of :data:`SYNONYMS`; a name change in the middle of the first right-arm hold; a
    wrong ``same_object`` in the middle of the first time both arms hold something (else of the first hold);
    a spurious left release in the middle of the first idle left row after the first second.
    """
    holds = [p for arm in _ARMS for p in truth.possession.get(arm, ())]
    right = list(truth.possession.get("right", ()))
    change = (0.5 * (right[0].start_s + right[0].end_s),) if right else ()
    both = [
        (max(a.start_s, b.start_s), min(a.end_s, b.end_s))
        for a in truth.possession.get("left", ())
        for b in truth.possession.get("right", ())
        if min(a.end_s, b.end_s) > max(a.start_s, b.start_s)
    ]
    if both:
        wrong: tuple[float, ...] = (0.5 * (both[0][0] + both[0][1]),)
    elif holds:
        wrong = (0.5 * (holds[0].start_s + holds[0].end_s),)
    else:
        wrong = ()
    idle = [
        iv for iv in truth.labels["left"] if iv.label == "idle" and iv.start_s >= 1.0 and iv.end_s - iv.start_s > 1.0
    ]
    spurious = (0.5 * (idle[0].start_s + idle[0].end_s),) if idle else ()
    return Slips(synonyms=SYNONYMS, name_change_s=change, wrong_same_object_s=wrong, spurious_release_s=spurious)


def with_synonyms(objects: Sequence[str]) -> tuple[str, ...]:
    """``objects`` followed by the :data:`SYNONYMS` of each (an object list that names things twice)."""
    extra = [syn for obj in objects for syn in SYNONYMS.get(obj, ())]
    return tuple(dict.fromkeys((*objects, *extra)))
