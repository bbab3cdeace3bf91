"""The possession graph of one episode (design §4.1): which object each arm holds when, under one name.

Built after both arm streams are aggregated (:mod:`phaselabel.aggregate.compose`) from each arm's
possession track (the gripper or hand evidence: *when* and *whether* something is held), the model's
``holding`` answers and the rows' object names (*what* is held). Every object has one canonical name per
episode; the other names the model used for it are kept as its synonyms.

:class:`HolderSpan` rows tile the time in which something is held: for each object, the intervals in which
``left``, ``right`` or ``both`` arms hold it (a handover's overlap and a bimanual lift are ``both``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

__all__ = ["Holder", "HolderSpan", "ObjectName", "PossessionGraph"]

#: Who holds an object: one arm, or both at once.
Holder = Literal["left", "right", "both"]


@dataclass(frozen=True)
class ObjectName:
    """One object of the episode under its canonical name.

    Attributes:
        name: the canonical name (an inventory name when the inventory has it).
        synonyms: the other names rows or answers gave the same object, in first-seen order.
    """

    name: str
    synonyms: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """The ``streams.json`` record: ``{"name", "synonyms"}``."""
        return {"name": self.name, "synonyms": list(self.synonyms)}


@dataclass(frozen=True)
class HolderSpan:
    """One interval in which ``holder`` holds ``object``.

    Attributes:
        object: the canonical object name, or None when nobody ever named what is held.
        holder: ``left``, ``right`` or ``both``.
        start_frame, end_frame: half-open frame range.
        start_s, end_s: time range, seconds.
    """

    object: str | None
    holder: Holder
    start_frame: int
    end_frame: int
    start_s: float
    end_s: float

    def to_dict(self) -> dict[str, Any]:
        """The ``streams.json`` record (times rounded to microseconds)."""
        return {
            "object": self.object,
            "holder": self.holder,
            "start_frame": self.start_frame,
            "end_frame": self.end_frame,
            "start_s": round(self.start_s, 6),
            "end_s": round(self.end_s, 6),
        }


@dataclass(frozen=True)
class PossessionGraph:
    """The objects of one episode and who holds each when.

    Attributes:
        objects: every object named or held, canonical names first-seen first.
        spans: the holder intervals, ordered by start frame then object.
        inventory_source: where the names the model could use came from (``dataset``, ``model``,
            ``task-text``, ``none``).
        consistency: rule or flag name → number of contradictions it repaired or flagged.
    """

    objects: tuple[ObjectName, ...] = ()
    spans: tuple[HolderSpan, ...] = ()
    inventory_source: str = "none"
    consistency: dict[str, int] = field(default_factory=dict)

    def canonical(self, name: str | None) -> str | None:
        """The canonical name of ``name`` (itself or one of its synonyms), or ``name`` when unknown."""
        if name is None:
            return None
        key = name.strip().lower()
        for obj in self.objects:
            if obj.name.lower() == key or key in (s.lower() for s in obj.synonyms):
                return obj.name
        return name

    def holder_at(self, frame: int, obj: str) -> Holder | None:
        """Who holds ``obj`` at ``frame``, or None."""
        for span in self.spans:
            if span.object == obj and span.start_frame <= frame < span.end_frame:
                return span.holder
        return None
