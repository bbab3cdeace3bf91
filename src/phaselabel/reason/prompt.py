"""Prompts for phase-localised reasoning (design §3): the system prompt and one request per phase.

The wording lives in text files beside this module (``prompts/system.txt``, ``prompts/phase.txt``,
``prompts/stable.txt``). Both prompts describe the robot as recorded (:class:`Robot`): its arms and
what each ends in (a gripper or a dexterous hand), a mobile base and a torso or not, and the camera
views the pictures hold; a robot without a base is told nothing about driving. The user prompt is
plain, deterministic text: keys in a fixed order, numbers rounded to fixed decimals, no phase index
or count, so the same phase facts always give the same text and the response cache (keyed by the
prompt) stays valid when other phases change.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from importlib.resources import files
from string import Template

from phaselabel.episode import ARMS, Arm, Effector, Episode
from phaselabel.errors import PhaselabelError
from phaselabel.reason.backends.base import PhaseRequest
from phaselabel.reason.evidence import ArmEvidence, PhaseEvidence, possession_text
from phaselabel.reason.images import CAMERAS, Camera, picture_views
from phaselabel.reason.schema import PhaseAnswer, answer_json_schema
from phaselabel.segment.gripper import GripperEvent

__all__ = [
    "FIRST_PHASE",
    "FULL_ROBOT",
    "PHASE_TEMPLATE",
    "STABLE_TEMPLATE",
    "SYSTEM_TEMPLATE",
    "PromptError",
    "Robot",
    "base_motion_text",
    "build_request",
    "event_line",
    "images_text",
    "previous_text",
    "render_prompt",
    "robot_text",
    "stable_instruction",
    "system_prompt",
]


def _load(name: str) -> str:
    return files("phaselabel.reason").joinpath("prompts", name).read_text(encoding="utf-8").strip()


#: The system prompt, a :class:`string.Template` text: the role, the robot, the pictures and the answer rules.
SYSTEM_TEMPLATE = _load("system.txt")
#: The per-phase user prompt, a :class:`string.Template` text.
PHASE_TEMPLATE = _load("phase.txt")
#: The extra instruction of a ``STABLE`` phase, a :class:`string.Template` text (see :func:`stable_instruction`).
STABLE_TEMPLATE = _load("stable.txt")
#: What the prompt says in place of the previous answer for the first phase.
FIRST_PHASE = "none: this is the first phase"

_BLANK_LINES = re.compile(r"\n{3,}")
_EFFECTOR_WORDS: dict[Effector, str] = {"gripper": "a gripper", "hand": "a dexterous hand"}
_COUNT_WORDS = ("no", "one", "two", "three")


class PromptError(PhaselabelError, ValueError):
    """The inputs of a request are inconsistent (e.g. a different number of images and image times)."""


@dataclass(frozen=True, kw_only=True)
class Robot:
    """The robot as recorded, as both prompts describe it (design §3).

    Attributes:
        arms: the arms with a motion signal (:attr:`Episode.arms`), left first.
        left_effector, right_effector: what each arm ends in, a parallel ``gripper`` or a dexterous ``hand``.
        closure: the arms of ``arms`` whose gripper or hand closure is recorded (a command or a measured state).
        base: the robot has a mobile base (a base velocity or pose is recorded).
        torso: torso joints are recorded.
        views: the cameras the pictures hold, left to right (:func:`~phaselabel.reason.images.picture_views`).
    """

    arms: tuple[Arm, ...]
    left_effector: Effector = "gripper"
    right_effector: Effector = "gripper"
    closure: tuple[Arm, ...] = ()
    base: bool = False
    torso: bool = False
    views: tuple[Camera, ...] = ()

    @classmethod
    def of(cls, episode: Episode) -> Robot:
        """What ``episode`` records: arms, effectors, closure signals, base, torso and cameras."""
        state = {"left": episode.left_gripper_state, "right": episode.right_gripper_state}
        return cls(
            arms=episode.arms,
            left_effector=episode.left_effector,
            right_effector=episode.right_effector,
            closure=tuple(a for a in episode.arms if episode.gripper(a) is not None or state[a] is not None),
            base=episode.base_velocity is not None or episode.base_pose is not None,
            torso=episode.torso is not None,
            views=picture_views(episode.cameras),
        )

    def effector(self, arm: str) -> Effector:
        """What ``arm`` ends in."""
        return self.left_effector if arm == "left" else self.right_effector

    @property
    def effector_noun(self) -> str:
        """``gripper``, ``hand``, or ``gripper or hand`` when the arms differ (absent arms do not count)."""
        kinds = {self.effector(a) for a in self.arms} or {"gripper"}
        return "gripper or hand" if len(kinds) == 2 else kinds.pop()


#: The robot the prompts were first written for (Galaxea R1-like): base, torso, two grippers, three cameras.
FULL_ROBOT = Robot(arms=ARMS, closure=ARMS, base=True, torso=True, views=CAMERAS)


def _join(items: Sequence[str]) -> str:
    """``a``, ``a and b``, ``a, b and c``."""
    return items[0] if len(items) == 1 else f"{', '.join(items[:-1])} and {items[-1]}"


def _caption(camera: Camera) -> str:
    return camera.replace("_", " ")


def robot_text(robot: Robot) -> str:
    """The robot's description in the system prompt.

    Example (:data:`FULL_ROBOT`): ``The robot has a mobile base, a torso and two arms, each arm ending
    in a gripper.``; a humanoid with two hands and no base: ``The robot has two arms, each arm ending in
    a dexterous hand. It has no mobile base (it stays in one place), and no torso motion is recorded.``
    """
    parts = (["a mobile base"] if robot.base else []) + (["a torso"] if robot.torso else [])
    ends = [robot.effector(a) for a in robot.arms]
    if len(robot.arms) == 2 and ends[0] == ends[1]:
        parts.append(f"two arms, each arm ending in {_EFFECTOR_WORDS[ends[0]]}")
    elif len(robot.arms) == 2:
        parts.append(
            f"two arms, the left ending in {_EFFECTOR_WORDS[ends[0]]} and the right in {_EFFECTOR_WORDS[ends[1]]}"
        )
    elif robot.arms:
        parts.append(f"a single arm, the {robot.arms[0]} one, ending in {_EFFECTOR_WORDS[ends[0]]}")
    else:
        parts.append("no arm")
    text = f"The robot has {_join(parts)}."
    if not robot.base and not robot.torso:
        text += " It has no mobile base (it stays in one place), and no torso motion is recorded."
    elif not robot.base:
        text += " It has no mobile base (it stays in one place)."
    elif not robot.torso:
        text += " No torso motion is recorded."
    silent = [f"the {a} {robot.effector(a)}" for a in robot.arms if a not in robot.closure]
    if silent:
        whose = "its" if len(silent) == 1 else "their"
        shown = f"{whose} opening and closing show only in the pictures"
        text += f" No closure signal is recorded for {_join(silent)}: {shown}."
    return text


def _pictures_text(views: Sequence[Camera]) -> str:
    """What each picture of the system prompt shows."""
    cameras = [f"the {_caption(v)} camera" for v in views]
    if not views:
        return "The recording has no camera: each picture is a placeholder with the time printed on it."
    if len(views) == 1:
        return f"Each picture is the view of {cameras[0]}, with the time printed on it."
    return (
        f"Each picture puts {_COUNT_WORDS[len(views)]} views side by side: {_join(cameras)}, "
        "with the time printed on it."
    )


def system_prompt(robot: Robot) -> str:
    """The system prompt for ``robot``: role, robot, pictures and answer rules (deterministic).

    For :data:`FULL_ROBOT` it is the text the prompts were first written with.
    """
    noun = robot.effector_noun
    facts = ["which parts move"]
    if robot.closure:
        facts.append(f"when a {noun} closes or opens")
    if robot.base:
        facts.append("how far the base travels")
    if len(robot.arms) == 1:
        job = "what the arm does and with which object, and what it is holding when the phase ends."
    else:
        job = "what each arm does and with which object, and what each hand is holding when the phase ends."
    extra: list[str] = []
    hands = [a for a in robot.arms if robot.effector(a) == "hand"]
    if hands and len(hands) == len(robot.arms):
        extra.append("Where the answer schema says gripper, it means the hand.")
    elif hands:
        extra.append(f"Where the answer schema says gripper, it means the hand of the {hands[0]} arm.")
    for arm in ARMS:
        if arm not in robot.arms:
            extra.append(
                f'This robot has no {arm} arm: answer {arm} with verb "idle", object null, contact false and '
                f"event STABLE, and set holding.{arm} to null and same_object to false."
            )
    nav = (
        "nav_target says where the base goes, or null when the base does not move."
        if robot.base
        else "nav_target is always null: this robot has no mobile base."
    )
    return Template(SYSTEM_TEMPLATE).substitute(
        robot=robot_text(robot),
        facts=", ".join(facts),
        pictures=_pictures_text(robot.views),
        job=job,
        effector=noun,
        effectors="hands" if noun == "gripper or hand" else f"{noun}s",
        extra_rules="".join(f"- {line}\n" for line in extra),
        nav_rule=nav,
    )


def _num(value: float, decimals: int) -> str:
    """Fixed-decimal text of ``value`` without a negative zero."""
    return f"{round(value, decimals) + 0.0:.{decimals}f}"


def _signed(value: float, decimals: int) -> str:
    """Like :func:`_num` with an explicit sign (``+0.00`` for zero)."""
    text = _num(value, decimals)
    return text if text.startswith("-") else f"+{text}"


def event_line(event: GripperEvent, *, effector: Effector = "gripper") -> str:
    """One gripper event as a prompt line.

    Examples: ``- 12.47 s: left gripper closes``; for a hand ``- 12.47 s: left hand closes its fingers``.
    """
    verb = "closes" if event.kind == "close" else "opens"
    if effector == "hand":
        return f"- {_num(event.t_s, 2)} s: {event.arm} hand {verb} its fingers"
    return f"- {_num(event.t_s, 2)} s: {event.arm} gripper {verb}"


def base_motion_text(evidence: PhaseEvidence) -> str:
    """The base motion summary: direction and robot-frame displacement, or that the base does not move.

    Example: ``direction forward, forward +1.23 m, lateral -0.04 m, yaw +12.5°``.
    """
    if not evidence.base_moving:
        return "the base does not move"
    direction = (evidence.base_direction or "unknown").replace("_", " ")
    if evidence.base_displacement is None:
        return f"direction {direction}"
    forward_m, lateral_m, yaw_rad = evidence.base_displacement
    return (
        f"direction {direction}, forward {_signed(forward_m, 2)} m, lateral {_signed(lateral_m, 2)} m, "
        f"yaw {_signed(math.degrees(yaw_rad), 1)}°"
    )


def _gripper_text(closed: bool | None) -> str:
    return "unknown" if closed is None else ("closed" if closed else "open")


def _arm_line(arm: str, ev: ArmEvidence | None, effector: Effector = "gripper") -> str:
    """One arm's kinematic facts, e.g. ``- left: moves by itself, net 0.23 m; gripper open at start, closed at end``.

    ``effector`` names what closes (``gripper`` or ``hand``).
    """
    if ev is None or not ev.present:
        return f"- {arm}: no such arm in this recording"
    motion = "moves by itself" if ev.moving else "does not move by itself"
    if ev.displacement_m is not None:
        motion += f", net {_num(ev.displacement_m, 2)} m"
    if ev.closed_at_start is None:
        grip = f"no {effector} signal"
    else:
        grip = f"{effector} {_gripper_text(ev.closed_at_start)} at start, {_gripper_text(ev.closed_at_end)} at end"
    if ev.holding_before:
        grip += " (closed since an earlier close event)"
    held = possession_text(ev)  # what the possession track says: held since when, pre-grasp opening, missed grasp
    return f"- {arm}: {motion}; {grip}" + (f"; {held}" if held else "")


def previous_text(previous: PhaseAnswer | None) -> str:
    """The previous answer as compact JSON with sorted keys, or :data:`FIRST_PHASE`."""
    if previous is None:
        return FIRST_PHASE
    return json.dumps(previous.model_dump(mode="json"), sort_keys=True, separators=(",", ":"), ensure_ascii=False)


def images_text(image_times_s: Sequence[float], *, views: Sequence[Camera]) -> str:
    """What the attached pictures are: one per time point, holding ``views``, with the times listed.

    Example (three views): ``2 pictures follow, in time order. Each is a triptych of three views side
    by side (left wrist | head | right wrist) with its time written on it: picture 1 at 3.20 s, …``.
    """
    if not image_times_s:
        return "No pictures are attached for this phase; answer from the facts above and keep to what they show."
    n = len(image_times_s)
    listed = ", ".join(f"picture {i} at {_num(t, 2)} s" for i, t in enumerate(image_times_s, start=1))
    noun = "picture follows" if n == 1 else "pictures follow, in time order"
    layout = " | ".join(_caption(v) for v in views)
    if len(views) == 3:
        each = f"Each is a triptych of three views side by side ({layout})"
    elif len(views) == 2:
        each = f"Each puts two views side by side ({layout})"
    elif views:
        each = f"Each is the {layout} view"
    else:
        each = "Each is a placeholder (this recording has no camera)"
    return f"{n} {noun}. {each} with its time written on it: {listed}."


def stable_instruction(robot: Robot) -> str:
    """The extra instruction of a ``STABLE`` phase: carry the previous description forward."""
    return Template(STABLE_TEMPLATE).substitute(effector=robot.effector_noun)


def _motion_labels(evidence: PhaseEvidence, robot: Robot) -> str:
    """``arm LEFT, base STABLE, torso STABLE (primary label LEFT)``, without the parts the robot lacks."""
    phase = evidence.phase
    labels = [f"arm {phase.arm_state}"]
    if robot.base:
        labels.append(f"base {phase.base_label}")
    if robot.torso:
        labels.append(f"torso {phase.torso_label}")
    return f"{', '.join(labels)} (primary label {phase.label})"


def _events_title(robot: Robot) -> str:
    noun = robot.effector_noun
    return "Gripper and hand events" if noun == "gripper or hand" else f"{noun.capitalize()} events"


def render_prompt(
    evidence: PhaseEvidence, *, task: str, inventory: Sequence[str], image_times_s: Sequence[float], robot: Robot
) -> str:
    """The user prompt text of one phase (deterministic for the same inputs).

    Args:
        evidence: the phase's kinematic facts, ``previous`` included.
        task: the episode's task text.
        inventory: the object names answers may use.
        image_times_s: the time of each attached picture, seconds.
        robot: what the recording has (effector words; no base or torso facts for a robot without them).

    Returns:
        The prompt text.
    """
    phase = evidence.phase
    if inventory:
        names = ", ".join(inventory)
        rule = "Every object in the answer must be one of these names, written exactly as listed, or null."
    else:
        names = "(none given)"
        rule = "No object list is given: name objects with one or two plain words, or use null."
    ordered = sorted(phase.events, key=lambda e: (e.frame, e.arm))
    events = "\n".join(event_line(e, effector=robot.effector(e.arm)) for e in ordered) or "- none"
    text = Template(PHASE_TEMPLATE).substitute(
        task=task.strip() or "(not given)",
        inventory=names,
        inventory_rule=rule,
        start_s=_num(phase.start_s, 2),
        end_s=_num(phase.end_s, 2),
        duration_s=_num(phase.end_s - phase.start_s, 2),
        motion_labels=_motion_labels(evidence, robot),
        context=", ".join(sorted(phase.context)) or "none",
        events_title=_events_title(robot),
        events=events,
        arms="\n".join(_arm_line(arm, evidence.arms.get(arm), robot.effector(arm)) for arm in ARMS),
        base_line=f"Base motion: {base_motion_text(evidence)}" if robot.base else "",
        previous=previous_text(evidence.previous),
        images=images_text(image_times_s, views=robot.views),
        stable=stable_instruction(robot) if phase.label == "STABLE" else "",
        effector=robot.effector_noun,
    )
    return _BLANK_LINES.sub("\n\n", text).strip() + "\n"


def build_request(
    episode: Episode,
    evidence: PhaseEvidence,
    *,
    images: Sequence[bytes],
    image_times_s: Sequence[float],
    repeat: int = 0,
    inventory: Sequence[str] | None = None,
) -> PhaseRequest:
    """The request for one phase: system prompt, user prompt, images, schema and evidence.

    Both prompts describe the robot as ``episode`` records it (:meth:`Robot.of`).

    Args:
        episode: the episode (task text, ids, arms, effectors, base, torso, cameras).
        evidence: the phase's evidence with ``previous`` filled in (None for the first phase).
        images: JPEG pictures of the episode's views in the order [left wrist | head | right wrist]
            (:func:`~phaselabel.reason.images.phase_triptychs`), one per time point, in time order.
        image_times_s: the time of each image, seconds from the episode start.
        repeat: repeat index (0 normally; stability runs use 1, 2, …).
        inventory: the object names answers may use: the episode's inventory
            (:func:`~phaselabel.reason.inventory.episode_inventory`); None: ``episode.objects``.

    Returns:
        The request; the prompt's object list and the schema's object enum are ``inventory``.

    Raises:
        PromptError: ``images`` and ``image_times_s`` differ in length, or ``repeat`` is negative.
    """
    if len(images) != len(image_times_s):
        raise PromptError(
            f"episode {episode.episode_id!r}, phase {evidence.phase.index}: {len(images)} image(s) but "
            f"{len(image_times_s)} image time(s); pass one time per image"
        )
    if repeat < 0:
        raise PromptError(f"episode {episode.episode_id!r}: repeat must be >= 0, got {repeat!r}")
    inventory = tuple(episode.objects if inventory is None else inventory)
    times = tuple(float(t) for t in image_times_s)
    robot = Robot.of(episode)
    return PhaseRequest(
        episode_id=episode.episode_id,
        episode_index=episode.episode_index,
        phase_index=evidence.phase.index,
        system=system_prompt(robot),
        prompt=render_prompt(evidence, task=episode.task, inventory=inventory, image_times_s=times, robot=robot),
        images=tuple(images),
        image_times_s=times,
        inventory=inventory,
        schema=answer_json_schema(inventory),
        evidence=evidence,
        repeat=repeat,
    )
