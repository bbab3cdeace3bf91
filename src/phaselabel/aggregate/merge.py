"""Merges of adjacent stream rows (design §4).

Rules (each application is recorded in the merged row's provenance and counted):

* ``merge:compatible``: adjacent rows of the same class with the same target become one row.
  Compatible means equal classes (approach/approach, hold/hold, idle/idle, retract/retract, contact/contact,
  tool-use/tool-use, grasp/grasp, release/release), except that two grasp rows, or two release rows, that
  each carry a gripper event of the arm stay apart: they are two distinct acts; and a missed grasp
  (:attr:`~phaselabel.aggregate.rows.StreamRow.missed_grasp`) merges with no row that is not one. Targets agree when the
  objects are equal, or when either is None or :data:`~phaselabel.reason.schema.UNNAMED_OBJECT` (an
  unknown target agrees with any).
* ``approach+acquire->grasp``: the approach rows right before a grasp row whose event is ``ACQUIRE``,
  with the same target, become part of one grasp row; ``approach+missed->grasp``: the same before a
  missed grasp, whose row stays a missed grasp (event ``OTHERS``, no object): the attempt, reach and miss.
* ``release+retract``: a release row absorbs every retract row that directly follows it.
* ``base:merge``: adjacent base rows of the same kind, direction and destination become one row.

A merged row spans its first to its last part, keeps every part's verbs (repeats collapsed), phase ids,
gripper events and provenance, names the first named object, and takes the event that fits its class
(``ACQUIRE`` for grasp, ``RELEASE`` for release) when a part has it, else the first ``ACQUIRE``/``RELEASE``,
else ``OTHERS`` when a part has it, else ``STABLE``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import replace
from itertools import pairwise
from typing import TypeVar

from phaselabel.aggregate.rows import StreamRow
from phaselabel.reason.schema import UNNAMED_OBJECT

__all__ = [
    "approach_acquire_to_grasp",
    "collapse",
    "combine",
    "compatible",
    "merge_base",
    "merge_compatible",
    "release_absorbs_retract",
    "same_target",
    "with_rule",
]

_T = TypeVar("_T")
_KIND_EVENT = {"grasp": "ACQUIRE", "release": "RELEASE"}


def collapse(items: Iterable[_T]) -> tuple[_T, ...]:
    """``items`` with consecutive repeats collapsed."""
    out: list[_T] = []
    for item in items:
        if not out or out[-1] != item:
            out.append(item)
    return tuple(out)


def _unique(items: Iterable[str]) -> tuple[str, ...]:
    return tuple(dict.fromkeys(items))


def with_rule(row: StreamRow, rule: str, counts: Counter[str] | None = None, **changes: object) -> StreamRow:
    """``row`` with ``rule`` appended to its provenance (and counted), and ``changes`` applied."""
    if counts is not None:
        counts[rule] += 1
    return replace(row, provenance=_unique((*row.provenance, rule)), **changes)  # type: ignore[arg-type]


def same_target(a: StreamRow, b: StreamRow) -> bool:
    """Whether two rows act on the same target (None and the unnamed placeholder agree with anything)."""
    unknown = (None, UNNAMED_OBJECT)
    return a.object in unknown or b.object in unknown or a.object == b.object


def compatible(a: StreamRow, b: StreamRow) -> bool:
    """Whether two adjacent arm rows may merge (see the module docstring)."""
    if a.kind != b.kind or not same_target(a, b):
        return False
    if a.missed_grasp != b.missed_grasp:
        return False
    return not (a.kind in ("grasp", "release") and a.gripper_events and b.gripper_events)


def _event(kind: str, events: Sequence[str]) -> str:
    fitting = _KIND_EVENT.get(kind)
    if fitting is not None and fitting in events:
        return fitting
    for e in events:
        if e in ("ACQUIRE", "RELEASE"):
            return e
    return "OTHERS" if "OTHERS" in events else "STABLE"


def _object(rows: Sequence[StreamRow]) -> str | None:
    named = [r.object for r in rows if r.object is not None]
    return next((o for o in named if o != UNNAMED_OBJECT), named[0] if named else None)


def combine(
    rows: Sequence[StreamRow], rule: str, counts: Counter[str] | None = None, *, kind: str | None = None
) -> StreamRow:
    """One row made of contiguous ``rows``, shaped by ``rule``.

    Args:
        rows: contiguous rows, in order (at least one).
        rule: the rule name to record (and count once).
        counts: rule counter to update, if any.
        kind: the merged row's class; default the first row's.

    Returns:
        The merged row (a single row is returned unchanged, without the rule).

    Raises:
        ValueError: ``rows`` is empty or not contiguous.
    """
    if not rows:
        raise ValueError("combine needs at least one row")
    if len(rows) == 1 and kind in (None, rows[0].kind):
        return rows[0]
    for a, b in pairwise(rows):
        if a.end_frame != b.start_frame:
            raise ValueError(f"rows are not contiguous: {a.end_frame} != {b.start_frame}")
    first, last = rows[0], rows[-1]
    new_kind = kind if kind is not None else first.kind
    extra = dict(first.extra)
    extra["lemmas"] = collapse(lem for r in rows for lem in r.extra.get("lemmas", ()))
    merged = replace(
        first,
        end_frame=last.end_frame,
        end_s=last.end_s,
        kind=new_kind,
        verbs=collapse(v for r in rows for v in r.verbs),
        object=_object(rows),
        event=_event(new_kind, [r.event for r in rows]),
        description="; ".join(_unique(r.description for r in rows if r.description)),
        phase_ids=tuple(i for r in rows for i in r.phase_ids),
        gripper_events=tuple(e for r in rows for e in r.gripper_events),
        provenance=_unique(p for r in rows for p in r.provenance),
        direction=next((r.direction for r in rows if r.direction is not None), None),
        extra={**{k: v for r in rows for k, v in r.extra.items()}, **extra},
    )
    return with_rule(merged, rule, counts)


def _runs(rows: Sequence[StreamRow], joins: Callable[[StreamRow, StreamRow], bool]) -> list[list[StreamRow]]:
    """``rows`` split into runs whose neighbours satisfy ``joins(run_last, next)``."""
    runs: list[list[StreamRow]] = []
    for row in rows:
        if runs and joins(runs[-1][-1], row) and joins(runs[-1][0], row):
            runs[-1].append(row)
        else:
            runs.append([row])
    return runs


def merge_compatible(rows: Sequence[StreamRow], counts: Counter[str] | None = None) -> list[StreamRow]:
    """Merge adjacent compatible arm rows (``merge:compatible``)."""
    return [combine(run, "merge:compatible", counts) for run in _runs(rows, compatible)]


def approach_acquire_to_grasp(rows: Sequence[StreamRow], counts: Counter[str] | None = None) -> list[StreamRow]:
    """Fold same-target approach rows right before an ``ACQUIRE`` grasp row into it (``approach+acquire->grasp``),
    and those before a missed grasp into the missed grasp (``approach+missed->grasp``)."""
    out: list[StreamRow] = []
    for row in rows:
        missed = row.kind == "grasp" and row.missed_grasp
        if row.kind == "grasp" and (row.event == "ACQUIRE" or missed):
            k = len(out)
            while k > 0 and out[k - 1].kind == "approach" and same_target(out[k - 1], row):
                k -= 1
            if k < len(out):
                rule = "approach+missed->grasp" if missed else "approach+acquire->grasp"
                row = combine([*out[k:], row], rule, counts, kind="grasp")
                if missed:  # a close on nothing: no object, and the description that says it missed first
                    row = replace(row, object=None, event="OTHERS", description=_missed_first(row.description))
                del out[k:]
        out.append(row)
    return out


def _missed_first(description: str) -> str:
    """``description`` with its "Missed grasp: …" part first."""
    parts = description.split("; ")
    missed = [p for p in parts if p.startswith("Missed grasp:")]
    return "; ".join([*missed, *(p for p in parts if not p.startswith("Missed grasp:"))])


def release_absorbs_retract(rows: Sequence[StreamRow], counts: Counter[str] | None = None) -> list[StreamRow]:
    """A release row absorbs the retract rows that directly follow it (``release+retract``)."""
    out: list[StreamRow] = []
    for row in rows:
        if row.kind == "retract" and out and out[-1].kind == "release":
            out[-1] = combine([out[-1], row], "release+retract", counts, kind="release")
        else:
            out.append(row)
    return out


def _base_joins(a: StreamRow, b: StreamRow) -> bool:
    return a.kind == b.kind and a.direction == b.direction and a.object == b.object


def merge_base(rows: Sequence[StreamRow], counts: Counter[str] | None = None) -> list[StreamRow]:
    """Merge adjacent base rows of the same kind, direction and destination (``base:merge``).

    The merged row keeps the facing direction at its end (``extra["facing_deg"]`` of its last part).
    """
    out: list[StreamRow] = []
    for run in _runs(rows, _base_joins):
        merged = combine(run, "base:merge", counts)
        if len(run) > 1 and "facing_deg" in run[-1].extra:
            merged = replace(merged, extra={**merged.extra, "facing_deg": run[-1].extra["facing_deg"]})
        out.append(merged)
    return out
