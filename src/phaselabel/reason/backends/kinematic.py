"""The offline reasoner (design §3 backend 2): fills the answer schema from kinematic evidence alone.

It never looks at images and never names an object it cannot know: a held object keeps the name an
earlier answer gave it, or is :data:`~phaselabel.reason.schema.UNNAMED_OBJECT`. Every summary ends
with :data:`NOT_VISUAL` so no reader mistakes it for a visual description.

Rules, per arm (:func:`kinematic_answer`). What is held follows the arm's possession track (design
§2.3): ``holding_before`` and the roles of the events in the phase; an unclassified event is read as
before (a close grasps, an open releases).

* an event that acts on what is held decides the event: the last one wins (a grasp → ``ACQUIRE``,
  verb ``grasp``; a release → ``RELEASE``, verb ``release``; a missed grasp → ``OTHERS``, verb ``grasp``,
  no object, no contact); every event of the phase is named in the summary;
* otherwise a pre-grasp opening with nothing held → ``OTHERS``, verb ``approach`` (never a release); a
  hand relaxing or a regrasp (loosening and closing again) change nothing held and are read like no event;
* no event and not moving → ``STABLE``, verb ``hold`` while holding, else ``idle``;
* moving without an event → ``OTHERS``, verb ``carry`` while holding; otherwise ``approach`` when the
  hand got more than ``motion_evidence_m`` closer to where the gripper next closes, ``retract``
  when it got that much farther from where it last opened (the larger change wins when both hold),
  else ``move``;
* holding at the phase end: the track's holding after the phase's events (a grasp starts a hold, a
  release ends it, the others leave it); the held object is the name carried over from the previous answer, else
  :data:`~phaselabel.reason.schema.UNNAMED_OBJECT`; ``contact`` is true while anything is held or
  an event happens;
* ``same_object`` (kept simple; it only ever claims a shared object on positive evidence): both
  hands hold at the end, and either both closed in this phase within ``same_object_window_s`` of
  each other (a bimanual grasp), or neither gripper had an event in the phase and the previous answer
  said so or the two hands moved by the same net displacement (within ``rigid_tolerance_m``, each
  at least ``rigid_min_move_m``: a bimanual lift). A handover, where one hand closes while the
  other still holds, is not recognised: ``same_object`` stays false. When both hands share one
  object they report one name;
* ``nav_target``: the base direction and amount when the base moves (``forward 1.2 m``,
  ``turn left 90°``), else null.

The thresholds are the fields of :class:`~phaselabel.config.KinematicReasonerConfig`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from phaselabel.config import KinematicReasonerConfig
from phaselabel.episode import ARMS
from phaselabel.reason.backends.base import BackendReply, PhaseRequest
from phaselabel.reason.evidence import ArmEvidence, PhaseEvidence
from phaselabel.reason.schema import UNNAMED_OBJECT, ArmAnswer, Holding, PhaseAnswer
from phaselabel.segment.gripper import GripperEvent
from phaselabel.segment.possession import ACT_ROLES, HOLDING_ROLES

__all__ = [
    "MODEL",
    "NOT_VISUAL",
    "KinematicBackend",
    "kinematic_answer",
    "nav_phrase",
]

#: Model name of the offline reasoner (part of cache keys and provenance).
MODEL = "kinematic-v1"
#: Suffix of every summary the offline reasoner writes.
NOT_VISUAL = "(kinematic evidence only, not visual)"

_DIRECTION_WORDS = {
    "forward": "forward",
    "backward": "backward",
    "left": "strafe left",
    "right": "strafe right",
    "turn_left": "turn left",
    "turn_right": "turn right",
}


@dataclass(frozen=True)
class _ArmFacts:
    """What the rules conclude about one arm, before it is written as an answer.

    ``kinds`` are the kinds of the events that act on what is held; ``events`` every event in the phase.
    """

    answer: ArmAnswer
    holding_end: str | None
    kinds: tuple[str, ...]
    close_t_s: float | None
    events: tuple[GripperEvent, ...] = ()


def _acts(event: GripperEvent) -> bool:
    """Whether ``event`` acts on what is held (a grasp, a missed grasp, a release, or unclassified)."""
    return event.role is None or event.role in ACT_ROLES


def _holds_after(holding: bool, event: GripperEvent) -> bool:
    """Whether the arm holds something after ``event``, holding ``holding`` before it."""
    if event.role is None:
        return event.kind == "close"
    if event.role in HOLDING_ROLES:
        return True
    return False if event.role == "release" else holding


def nav_phrase(direction: str | None, displacement: tuple[float, float, float] | None) -> str:
    """A short phrase for a base move: ``forward 1.2 m``, ``strafe left 0.4 m``, ``turn right 90°``.

    Args:
        direction: dominant direction (``forward``, ``backward``, ``left``, ``right``, ``turn_left``,
            ``turn_right``) or None when unknown.
        displacement: forward m, lateral m, yaw rad over the phase, or None.

    Returns:
        The direction words followed by the amount along that direction when it is known.
    """
    if direction is None:
        return "move"
    words = _DIRECTION_WORDS.get(direction, direction.replace("_", " "))
    if displacement is None:
        return words
    forward_m, lateral_m, yaw_rad = displacement
    if direction in ("forward", "backward"):
        return f"{words} {abs(forward_m):.1f} m"
    if direction in ("left", "right"):
        return f"{words} {abs(lateral_m):.1f} m"
    if direction in ("turn_left", "turn_right"):
        return f"{words} {abs(math.degrees(yaw_rad)):.0f}°"
    return words


def _previous_name(evidence: PhaseEvidence, arm: str) -> str | None:
    """The name the previous answer gave to what ``arm`` held, if any."""
    prev = evidence.previous
    if prev is None:
        return None
    name: str | None = prev.holding.left if arm == "left" else prev.holding.right
    return name


def _moving_verb(ev: ArmEvidence, cfg: KinematicReasonerConfig) -> str:
    """Verb of an arm that moves without a gripper event and holds nothing."""
    if ev.toward_next_close_m is None and ev.away_from_last_open_m is None:
        # an arm recorded as joints only: the same reading in joint space
        toward_v, away_v, least = ev.toward_next_close_rad, ev.away_from_last_open_rad, cfg.motion_evidence_rad
    else:
        toward_v, away_v, least = ev.toward_next_close_m, ev.away_from_last_open_m, cfg.motion_evidence_m
    toward = toward_v if toward_v is not None else -math.inf
    away = away_v if away_v is not None else -math.inf
    if max(toward, away) <= least:
        return "move"
    return "approach" if toward >= away else "retract"


def _arm_facts(evidence: PhaseEvidence, arm: str, cfg: KinematicReasonerConfig) -> _ArmFacts:
    ev = evidence.arms.get(arm)
    if ev is None or not ev.present:
        return _ArmFacts(ArmAnswer(verb="idle", object=None, contact=False, event="STABLE"), None, (), None)
    events = tuple(sorted(ev.events, key=lambda e: e.frame))
    done = tuple(e for e in events if _acts(e))
    kinds = tuple(e.kind for e in done)
    holding = ev.holding_before
    for e in events:
        holding = _holds_after(holding, e)
    carried = (_previous_name(evidence, arm) or UNNAMED_OBJECT) if ev.holding_before else None
    if done:
        last = done[-1]
        # an object taken in this phase is new, so its name is unknown; a released one keeps its name
        # when it was held since before the phase
        if last.role == "missed_grasp":
            answer = ArmAnswer(verb="grasp", object=None, contact=False, event="OTHERS")
            return _ArmFacts(answer, UNNAMED_OBJECT if holding else None, kinds, None, events)
        if last.kind == "close":
            answer = ArmAnswer(verb="grasp", object=UNNAMED_OBJECT, contact=True, event="ACQUIRE")
            return _ArmFacts(answer, UNNAMED_OBJECT, kinds, last.t_s, events)
        released = carried if kinds[0] == "open" and carried is not None else UNNAMED_OBJECT
        answer = ArmAnswer(verb="release", object=released, contact=True, event="RELEASE")
        return _ArmFacts(answer, None, kinds, None, events)
    if not holding and any(e.role == "pre_grasp" for e in events):
        answer = ArmAnswer(verb="approach", object=None, contact=False, event="OTHERS")
        return _ArmFacts(answer, None, (), None, events)
    if not ev.moving:
        verb = "hold" if carried is not None else "idle"
        answer = ArmAnswer(verb=verb, object=carried, contact=carried is not None, event="STABLE")
        return _ArmFacts(answer, carried, (), None, events)
    if carried is not None:
        return _ArmFacts(
            ArmAnswer(verb="carry", object=carried, contact=True, event="OTHERS"), carried, (), None, events
        )
    answer = ArmAnswer(verb=_moving_verb(ev, cfg), object=None, contact=False, event="OTHERS")
    return _ArmFacts(answer, None, (), None, events)


def _moved_together(evidence: PhaseEvidence, cfg: KinematicReasonerConfig) -> bool:
    """Whether both hands moved together, as when they carry one rigid thing between them.

    True when their net displacements differ by at most ``cfg.rigid_tolerance_m`` and each is at least
    ``cfg.rigid_min_move_m`` (end-effector arms only).
    """
    deltas = []
    for arm in ARMS:
        motion = evidence.phase.motion.get(arm, {})
        if not all(isinstance(motion.get(k), (int, float)) for k in ("dx_m", "dy_m", "dz_m")):
            return False
        deltas.append([float(motion[k]) for k in ("dx_m", "dy_m", "dz_m")])
    (lx, ly, lz), (rx, ry, rz) = deltas
    gap = math.dist((lx, ly, lz), (rx, ry, rz))
    moved = min(math.hypot(lx, ly, lz), math.hypot(rx, ry, rz))
    return gap <= cfg.rigid_tolerance_m and moved >= cfg.rigid_min_move_m


def _same_object(evidence: PhaseEvidence, left: _ArmFacts, right: _ArmFacts, cfg: KinematicReasonerConfig) -> bool:
    if left.holding_end is None or right.holding_end is None:
        return False
    if left.close_t_s is not None and right.close_t_s is not None:  # both grasped in this phase
        return abs(left.close_t_s - right.close_t_s) <= cfg.same_object_window_s
    if left.kinds or right.kinds:  # one hand grasped anew: not known to share the other's object
        return False
    prev = evidence.previous
    return (prev is not None and prev.holding.same_object) or _moved_together(evidence, cfg)


_PRESENT = {
    "grasp": "grasps {obj}",
    "release": "releases {obj}",
    "hold": "holds {obj} still",
    "idle": "stays idle",
    "carry": "moves while holding {obj}",
    "approach": "moves toward where its gripper closes next",
    "retract": "moves away from where its gripper last opened",
    "move": "moves",
}


def _object_words(name: str | None) -> str:
    if name is None or name == UNNAMED_OBJECT:
        return "an object"
    return f"the {name}"


#: What each classified event does, in the summary (an unclassified one by its kind).
_EVENT_WORDS = {
    "grasp": "grasps",
    "release": "releases",
    "missed_grasp": "closes on nothing (a missed grasp)",
    "relax": "relaxes (closes on nothing)",
    "pre_grasp": "opens before grasping",
    "regrasp": "regrasps",
    "close": "grasps",
    "open": "releases",
}


def _present(evidence: PhaseEvidence, arm: str) -> bool:
    ev = evidence.arms.get(arm)
    return ev is not None and ev.present


def _arm_clause(arm: str, evidence: PhaseEvidence, facts: _ArmFacts) -> str:
    if not _present(evidence, arm):
        return f"there is no {arm} arm"
    ans = facts.answer
    words = [_EVENT_WORDS[e.role or e.kind] for e in facts.events]
    if len(words) > 1:  # several events: say them in order
        tail = " an object" if words[-1] in ("grasps", "releases") else ""
        return f"the {arm} arm {', '.join(words[:-1])} and then {words[-1]}{tail}"
    if facts.events and facts.events[0].role not in (None, "grasp", "release"):
        return f"the {arm} arm {words[0]}"
    return f"the {arm} arm " + _PRESENT[ans.verb].format(obj=_object_words(ans.object))


def _summary(evidence: PhaseEvidence, left: _ArmFacts, right: _ArmFacts, nav_target: str | None) -> str:
    # arms the robot has come first: a one-armed robot's summary opens with what that arm does (the streams
    # figure shows a phase's first clause when the whole summary does not fit)
    arms = sorted((("left", left), ("right", right)), key=lambda a: not _present(evidence, a[0]))
    clauses = [_arm_clause(arm, evidence, facts) for arm, facts in arms]
    if nav_target is not None:
        clauses.append(f"the base moves ({nav_target})")
    if evidence.torso_moving:
        clauses.append("the torso moves")
    text = "; ".join(clauses)
    return f"{text[0].upper()}{text[1:]} {NOT_VISUAL}"


def kinematic_answer(evidence: PhaseEvidence, *, config: KinematicReasonerConfig | None = None) -> PhaseAnswer:
    """Answer one phase from its kinematic evidence only (the rules are in the module docstring).

    Args:
        evidence: the phase's evidence; ``previous`` (the previous answer) supplies held-object names.
        config: the rules' thresholds (default :class:`~phaselabel.config.KinematicReasonerConfig`).

    Returns:
        A schema-valid answer whose summary ends with :data:`NOT_VISUAL`.
    """
    cfg = config or KinematicReasonerConfig()
    facts = {arm: _arm_facts(evidence, arm, cfg) for arm in ARMS}
    left, right = facts["left"], facts["right"]
    nav_target = nav_phrase(evidence.base_direction, evidence.base_displacement) if evidence.base_moving else None
    same = _same_object(evidence, left, right, cfg)
    left_held, right_held = left.holding_end, right.holding_end
    if same and left_held is not None and right_held is not None:  # one object: one name
        named = next((n for n in (left_held, right_held) if n != UNNAMED_OBJECT), UNNAMED_OBJECT)
        left_held = right_held = named
    return PhaseAnswer(
        summary=_summary(evidence, left, right, nav_target),
        nav_target=nav_target,
        left=left.answer,
        right=right.answer,
        holding=Holding(left=left_held, right=right_held, same_object=same),
    )


class KinematicBackend:
    """The offline backend: answers every request with :func:`kinematic_answer` of its evidence.

    It is the default when no model is configured; it ignores the images and the prompt, so its
    answers are marked as not visual.

    Args:
        config: the rules' thresholds (default :class:`~phaselabel.config.KinematicReasonerConfig`).
    """

    name = "kinematic"
    model = MODEL
    visual = False

    def __init__(self, *, config: KinematicReasonerConfig | None = None) -> None:
        self.config = config or KinematicReasonerConfig()

    def generation_params(self) -> dict[str, Any]:
        """No generation parameters: the answer depends on the evidence and :attr:`config` only."""
        return {}

    def complete(self, request: PhaseRequest, *, feedback: str | None = None) -> BackendReply:
        """Answer ``request`` from ``request.evidence``; ``feedback`` is ignored (the answer is always valid)."""
        answer = kinematic_answer(request.evidence, config=self.config)
        return BackendReply(text=answer.model_dump_json(), model=MODEL, structured="kinematic")
