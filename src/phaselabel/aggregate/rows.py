"""Stream rows (design §4, §7): the merged, repaired output of within-stream aggregation."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from phaselabel.segment.gripper import GripperEvent

__all__ = ["ARM_KINDS", "MISSED_GRASP_RULE", "STREAMS", "Composition", "Role", "Stream", "StreamRow"]

Stream = Literal["base", "left", "right"]
#: How an arm row acts with the other arm (design §4.1).
Composition = Literal["handover", "bimanual"]
#: An arm's part in a handover.
Role = Literal["give", "receive"]
STREAMS: tuple[Stream, Stream, Stream] = ("base", "left", "right")
#: Canonical classes of an arm row.
ARM_KINDS = ("approach", "grasp", "hold", "release", "retract", "contact", "tool-use", "idle")
#: Provenance entry of a missed-grasp row: kind ``grasp``, event ``OTHERS``, a close on nothing (design §2.3).
MISSED_GRASP_RULE = "possession:missed-grasp"


@dataclass(frozen=True, kw_only=True)
class StreamRow:
    """One row of a stream: a half-open frame range and its meaning.

    Attributes:
        stream: ``base``, ``left`` or ``right``.
        start_frame, end_frame: half-open frame range.
        start_s, end_s: time range, seconds.
        kind: canonical class (arm: one of :data:`ARM_KINDS`; base: ``navigate``, ``turn`` or ``idle``).
        verbs: the verbs of the merged phases, in order, repeats collapsed.
        object: target object (inventory name, the unnamed placeholder, or None).
        event: ``ACQUIRE``, ``RELEASE``, ``OTHERS`` or ``STABLE``.
        description: the phase summaries (or a description made from them).
        phase_ids: indices of the phases the row was made from.
        gripper_events: the gripper events of this stream's arm inside the row.
        provenance: how the row came to be: the answers' provenance and every rule that shaped it
            (e.g. ``merge:compatible``, ``approach+acquire->grasp``, ``R2``).
        direction: for base rows, the facing/motion direction (``forward``, ``turn_left``, …).
        composition: how the row acts with the other arm (design §4.1): ``handover``, ``bimanual`` or None
            (the arm works alone or in parallel with the other).
        role: in a handover, ``give`` or ``receive``; else None.
        partner: the other stream's row the composition pairs this one with, as ``(stream, row index)``.
        flags: contradictions the consistency check could not repair, left for review (``name-change``, …).
        confidence: how sure the row is, 0–1 (design §5.1), or None before it is computed.
        confidence_reasons: what lowered (or set) :attr:`confidence`, short stable strings.
    """

    stream: Stream
    start_frame: int
    end_frame: int
    start_s: float
    end_s: float
    kind: str
    verbs: tuple[str, ...]
    object: str | None
    event: str
    description: str
    phase_ids: tuple[int, ...]
    gripper_events: tuple[GripperEvent, ...] = ()
    provenance: tuple[str, ...] = ()
    direction: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    composition: Composition | None = None
    role: Role | None = None
    partner: tuple[Stream, int] | None = None
    flags: tuple[str, ...] = ()
    confidence: float | None = None
    confidence_reasons: tuple[str, ...] = ()

    @property
    def verb(self) -> str:
        """The row's main verb (the first of :attr:`verbs`)."""
        return self.verbs[0] if self.verbs else ""

    @property
    def missed_grasp(self) -> bool:
        """Whether the row is a missed grasp (the gripper closed on nothing after an approach)."""
        return MISSED_GRASP_RULE in self.provenance
