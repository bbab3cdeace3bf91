"""Prompts for phase-localised reasoning (design §3): the system prompt and one request per phase.

The wording lives in text files beside this module (``prompts/system.txt``, ``prompts/phase.txt``,
``prompts/stable.txt``). The user prompt is plain, deterministic text: keys in a fixed order,
numbers rounded to fixed decimals, no phase index or count, so the same phase facts always give the
same text and the response cache (keyed by the prompt) stays valid when other phases change.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from importlib.resources import files
from string import Template

from phaselabel.episode import ARMS, Episode
from phaselabel.errors import PhaselabelError
from phaselabel.reason.backends.base import PhaseRequest
from phaselabel.reason.evidence import ArmEvidence, PhaseEvidence
from phaselabel.reason.schema import PhaseAnswer, answer_json_schema
from phaselabel.segment.gripper import GripperEvent

__all__ = [
    "FIRST_PHASE",
    "PHASE_TEMPLATE",
    "STABLE_INSTRUCTION",
    "SYSTEM_PROMPT",
    "PromptError",
    "base_motion_text",
    "build_request",
    "event_line",
    "images_text",
    "previous_text",
    "render_prompt",
]


def _load(name: str) -> str:
    return files("phaselabel.reason").joinpath("prompts", name).read_text(encoding="utf-8").strip()


#: The system prompt: the role, the picture layout and the answer rules.
SYSTEM_PROMPT = _load("system.txt")
#: The per-phase user prompt, a :class:`string.Template` text.
PHASE_TEMPLATE = _load("phase.txt")
#: The extra instruction of a ``STABLE`` phase.
STABLE_INSTRUCTION = _load("stable.txt")
#: What the prompt says in place of the previous answer for the first phase.
FIRST_PHASE = "none: this is the first phase"

_CAMERA_LAYOUT = "left wrist | head | right wrist"
_BLANK_LINES = re.compile(r"\n{3,}")


class PromptError(PhaselabelError, ValueError):
    """The inputs of a request are inconsistent (e.g. a different number of images and image times)."""


def _num(value: float, decimals: int) -> str:
    """Fixed-decimal text of ``value`` without a negative zero."""
    return f"{round(value, decimals) + 0.0:.{decimals}f}"


def _signed(value: float, decimals: int) -> str:
    """Like :func:`_num` with an explicit sign (``+0.00`` for zero)."""
    text = _num(value, decimals)
    return text if text.startswith("-") else f"+{text}"


def event_line(event: GripperEvent) -> str:
    """One gripper event as a prompt line, e.g. ``- 12.47 s: left gripper closes``."""
    verb = "closes" if event.kind == "close" else "opens"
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


def _arm_line(arm: str, ev: ArmEvidence | None) -> str:
    """One arm's kinematic facts, e.g. ``- left: moves by itself, net 0.23 m; gripper open at start, closed at end``."""
    if ev is None or not ev.present:
        return f"- {arm}: no such arm in this recording"
    motion = "moves by itself" if ev.moving else "does not move by itself"
    if ev.displacement_m is not None:
        motion += f", net {_num(ev.displacement_m, 2)} m"
    if ev.closed_at_start is None:
        grip = "no gripper signal"
    else:
        grip = f"gripper {_gripper_text(ev.closed_at_start)} at start, {_gripper_text(ev.closed_at_end)} at end"
    if ev.holding_before:
        grip += " (closed since an earlier close event)"
    return f"- {arm}: {motion}; {grip}"


def previous_text(previous: PhaseAnswer | None) -> str:
    """The previous answer as compact JSON with sorted keys, or :data:`FIRST_PHASE`."""
    if previous is None:
        return FIRST_PHASE
    return json.dumps(previous.model_dump(mode="json"), sort_keys=True, separators=(",", ":"), ensure_ascii=False)


def images_text(image_times_s: Sequence[float]) -> str:
    """What the attached pictures are: one triptych per time point, with the times listed."""
    if not image_times_s:
        return "No pictures are attached for this phase; answer from the facts above and keep to what they show."
    n = len(image_times_s)
    listed = ", ".join(f"picture {i} at {_num(t, 2)} s" for i, t in enumerate(image_times_s, start=1))
    noun = "picture follows" if n == 1 else "pictures follow, in time order"
    return (
        f"{n} {noun}. Each is a triptych of three views side by side ({_CAMERA_LAYOUT}) "
        f"with its time written on it: {listed}."
    )


def render_prompt(
    evidence: PhaseEvidence, *, task: str, inventory: Sequence[str], image_times_s: Sequence[float]
) -> str:
    """The user prompt text of one phase (deterministic for the same inputs).

    Args:
        evidence: the phase's kinematic facts, ``previous`` included.
        task: the episode's task text.
        inventory: the object names answers may use.
        image_times_s: the time of each attached triptych, seconds.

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
    events = "\n".join(event_line(e) for e in sorted(phase.events, key=lambda e: (e.frame, e.arm))) or "- none"
    text = Template(PHASE_TEMPLATE).substitute(
        task=task.strip() or "(not given)",
        inventory=names,
        inventory_rule=rule,
        start_s=_num(phase.start_s, 2),
        end_s=_num(phase.end_s, 2),
        duration_s=_num(phase.end_s - phase.start_s, 2),
        arm_state=phase.arm_state,
        base_label=phase.base_label,
        torso_label=phase.torso_label,
        label=phase.label,
        context=", ".join(sorted(phase.context)) or "none",
        events=events,
        arms="\n".join(_arm_line(arm, evidence.arms.get(arm)) for arm in ARMS),
        base_motion=base_motion_text(evidence),
        previous=previous_text(evidence.previous),
        images=images_text(image_times_s),
        stable=STABLE_INSTRUCTION if phase.label == "STABLE" else "",
    )
    return _BLANK_LINES.sub("\n\n", text).strip() + "\n"


def build_request(
    episode: Episode,
    evidence: PhaseEvidence,
    *,
    images: Sequence[bytes],
    image_times_s: Sequence[float],
    repeat: int = 0,
) -> PhaseRequest:
    """The request for one phase: system prompt, user prompt, images, schema and evidence.

    Args:
        episode: the episode (task text, object inventory, ids).
        evidence: the phase's evidence with ``previous`` filled in (None for the first phase).
        images: JPEG triptychs [left wrist | head | right wrist], one per time point, in time order.
        image_times_s: the time of each image, seconds from the episode start.
        repeat: repeat index (0 normally; stability runs use 1, 2, …).

    Returns:
        The request; its schema limits object names to ``episode.objects``.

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
    inventory = tuple(episode.objects)
    times = tuple(float(t) for t in image_times_s)
    return PhaseRequest(
        episode_id=episode.episode_id,
        episode_index=episode.episode_index,
        phase_index=evidence.phase.index,
        system=SYSTEM_PROMPT,
        prompt=render_prompt(evidence, task=episode.task, inventory=inventory, image_times_s=times),
        images=tuple(images),
        image_times_s=times,
        inventory=inventory,
        schema=answer_json_schema(inventory),
        evidence=evidence,
        repeat=repeat,
    )
