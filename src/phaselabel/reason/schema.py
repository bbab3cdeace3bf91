"""The per-phase answer schema (design §3): pydantic models, the JSON schema sent to models, lenient parsing."""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from phaselabel.errors import PhaselabelError

__all__ = [
    "ANSWER_SCHEMA_VERSION",
    "EVENTS",
    "UNNAMED_OBJECT",
    "AnswerError",
    "ArmAnswer",
    "Holding",
    "PhaseAnswer",
    "answer_json_schema",
    "extract_json",
    "parse_answer",
]

#: Version of the answer layout in ``reasoning.json``; bump it (and keep a reader) on any rename or removal.
ANSWER_SCHEMA_VERSION = 1
#: Object name the offline (kinematic) reasoner uses for something held whose identity it cannot know.
UNNAMED_OBJECT = "unnamed object"
EVENTS = ("ACQUIRE", "RELEASE", "OTHERS", "STABLE")
Event = Literal["ACQUIRE", "RELEASE", "OTHERS", "STABLE"]


class AnswerError(PhaselabelError, ValueError):
    """A model answer is not valid JSON or breaks the schema; the message is fit to send back to the model."""


class ArmAnswer(BaseModel):
    """What one arm does in the phase."""

    model_config = ConfigDict(extra="forbid")
    verb: str = Field(description="what the arm does, a short verb phrase such as 'reach', 'grasp', 'lift', 'idle'")
    object: str | None = Field(description="the inventory object the arm acts on or holds, or null")
    contact: bool = Field(description="whether the gripper touches an object")
    event: Event = Field(
        description="ACQUIRE when the gripper takes hold of an object in this phase, RELEASE when it lets go, "
        "STABLE when the arm keeps its state, OTHERS otherwise"
    )


class Holding(BaseModel):
    """The simplified scene graph: what each hand holds at the end of the phase."""

    model_config = ConfigDict(extra="forbid")
    left: str | None = Field(description="object held by the left gripper, or null")
    right: str | None = Field(description="object held by the right gripper, or null")
    same_object: bool = Field(description="whether both grippers hold the same physical object")


class PhaseAnswer(BaseModel):
    """One phase's description (design §3)."""

    model_config = ConfigDict(extra="forbid")
    summary: str = Field(description="one sentence describing what happens in the phase")
    nav_target: str | None = Field(default=None, description="where the base moves to, or null when it does not move")
    left: ArmAnswer
    right: ArmAnswer
    holding: Holding

    def objects(self) -> list[str | None]:
        """Every object the answer names (for the inventory check)."""
        return [self.left.object, self.right.object, self.holding.left, self.holding.right]


def answer_json_schema(inventory: Sequence[str]) -> dict[str, Any]:
    """JSON schema of :class:`PhaseAnswer` with every object field limited to ``inventory`` or null.

    The schema is self-contained (no ``$ref``), has ``additionalProperties: false`` everywhere and lists
    every property as required, as strict structured-output endpoints demand.
    """
    obj: dict[str, Any] = {"type": ["string", "null"], "description": "an object of the inventory, or null"}
    if inventory:
        obj["enum"] = [*dict.fromkeys(inventory), None]

    def arm() -> dict[str, Any]:
        return {
            "type": "object",
            "additionalProperties": False,
            "required": ["verb", "object", "contact", "event"],
            "properties": {
                "verb": {"type": "string", "description": ArmAnswer.model_fields["verb"].description},
                "object": dict(obj),
                "contact": {"type": "boolean"},
                "event": {"type": "string", "enum": list(EVENTS)},
            },
        }

    return {
        "type": "object",
        "additionalProperties": False,
        "required": ["summary", "nav_target", "left", "right", "holding"],
        "properties": {
            "summary": {"type": "string", "description": "one sentence"},
            "nav_target": {"type": ["string", "null"], "description": "base destination or null"},
            "left": arm(),
            "right": arm(),
            "holding": {
                "type": "object",
                "additionalProperties": False,
                "required": ["left", "right", "same_object"],
                "properties": {"left": dict(obj), "right": dict(obj), "same_object": {"type": "boolean"}},
            },
        },
    }


_FENCE = re.compile(r"```(?:json|JSON)?\s*(.*?)```", re.DOTALL)
_THINK = re.compile(r"<(think|thinking|reasoning)>.*?</\1>", re.DOTALL | re.IGNORECASE)


def extract_json(text: str) -> Any:
    """Parse the JSON object in a model reply, tolerating thinking blocks, code fences and surrounding prose.

    Raises:
        AnswerError: no JSON object can be found.
    """
    body = _THINK.sub("", text).strip()
    fenced = _FENCE.search(body)
    if fenced:
        body = fenced.group(1).strip()
    try:
        return json.loads(body)
    except json.JSONDecodeError:
        pass
    start, end = body.find("{"), body.rfind("}")
    if start >= 0 and end > start:
        try:
            return json.loads(body[start : end + 1])
        except json.JSONDecodeError as exc:
            raise AnswerError(f"the reply is not valid JSON: {exc.msg} at character {exc.pos}") from None
    raise AnswerError("the reply contains no JSON object")


def parse_answer(data: str | dict[str, Any], inventory: Sequence[str]) -> PhaseAnswer:
    """Validate a reply (text or parsed JSON) against the schema and the object inventory.

    Object names are matched to the inventory case-insensitively; ``"null"``/``"none"``/``""`` mean null;
    :data:`UNNAMED_OBJECT` (the offline reasoner's placeholder) is always accepted.

    Raises:
        AnswerError: with a message that says which field is wrong and why.
    """
    raw = extract_json(data) if isinstance(data, str) else data
    if not isinstance(raw, dict):
        raise AnswerError(f"the reply must be a JSON object, got {type(raw).__name__}")
    try:
        answer = PhaseAnswer.model_validate(raw)
    except ValidationError as exc:
        problems = "; ".join(f"{'.'.join(map(str, e['loc'])) or '(root)'}: {e['msg']}" for e in exc.errors()[:6])
        raise AnswerError(f"the reply breaks the schema: {problems}") from None
    if not inventory:
        return answer
    canon = {name.lower(): name for name in inventory}

    def fix(value: str | None, where: str) -> str | None:
        if value is None or value.strip().lower() in ("", "null", "none"):
            return None
        if value == UNNAMED_OBJECT:
            return value
        name = canon.get(value.strip().lower())
        if name is None:
            raise AnswerError(f"{where}: {value!r} is not in the object inventory {list(inventory)} (use null)")
        return name

    return answer.model_copy(
        update={
            "left": answer.left.model_copy(update={"object": fix(answer.left.object, "left.object")}),
            "right": answer.right.model_copy(update={"object": fix(answer.right.object, "right.object")}),
            "holding": answer.holding.model_copy(
                update={
                    "left": fix(answer.holding.left, "holding.left"),
                    "right": fix(answer.holding.right, "holding.right"),
                }
            ),
        }
    )
