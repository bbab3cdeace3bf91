"""Conservative repairs of arm rows (design §4, R1–R4), each recorded in the row's provenance and counted.

* ``R1:approach`` / ``R1:retract``: a run of ambiguous contact rows (verb ``press``, ``touch`` or
  ``adjust``, no ``ACQUIRE``/``RELEASE`` event) becomes approach when the row right after the run is an
  ``ACQUIRE`` grasp; otherwise it becomes retract when the row right before the run is a retract that
  (over any further retract rows) follows a release. Without such an anchor it stays contact.
* ``R2``: a place row (verb normalised to ``place``) next to a hold row, with neither a ``RELEASE`` event
  nor an opening of this arm's gripper that releases something, becomes hold.
* ``R3``: release–hold–release where the hold row has no gripper event becomes one release row.
* ``R4:retract`` / ``R4:hold``: in hold–release–hold, when the release row holds an opening event of
  this arm that releases something the later hold becomes retract; without one the release is
  unsupported and becomes hold (event ``STABLE``), to be merged with its neighbours.

An opening counts only when the arm's possession track calls it a release (design §2.3): a pre-grasp
opening or the loosening of a regrasp lets nothing go (an unclassified open still counts).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

from phaselabel.aggregate.lexicon import AMBIGUOUS, PLACE
from phaselabel.aggregate.merge import combine, with_rule
from phaselabel.aggregate.possession import releases
from phaselabel.aggregate.rows import StreamRow

__all__ = ["is_ambiguous", "is_place", "repair_r1", "repair_r2", "repair_r3", "repair_r4"]


def _lemma(row: StreamRow) -> str:
    lemmas = row.extra.get("lemmas", ())
    return str(lemmas[0]) if lemmas else ""


def _opens(row: StreamRow) -> bool:
    """Whether ``row`` holds an opening of this arm that releases something."""
    return bool(releases(row.gripper_events))


def is_ambiguous(row: StreamRow) -> bool:
    """Whether ``row`` is an ambiguous press/touch/adjust contact."""
    return row.kind == "contact" and row.event not in ("ACQUIRE", "RELEASE") and _lemma(row) in AMBIGUOUS


def is_place(row: StreamRow) -> bool:
    """Whether ``row``'s verb is place-like."""
    return _lemma(row) == PLACE


def _is_acquire(row: StreamRow) -> bool:
    return row.kind == "grasp" and row.event == "ACQUIRE"


def _after_release_retract(rows: Sequence[StreamRow], i: int) -> bool:
    """Whether ``rows[i]`` is a retract that follows a release over retract rows only."""
    if i < 0 or rows[i].kind != "retract":
        return False
    while i >= 0 and rows[i].kind == "retract":
        i -= 1
    return i >= 0 and rows[i].kind == "release"


def repair_r1(rows: Sequence[StreamRow], counts: Counter[str] | None = None) -> list[StreamRow]:
    """R1: ambiguous press/touch/adjust runs → approach before an acquire, → retract after a release–retract."""
    out = list(rows)
    i = 0
    while i < len(out):
        if not is_ambiguous(out[i]):
            i += 1
            continue
        j = i
        while j < len(out) and is_ambiguous(out[j]):
            j += 1
        if j < len(out) and _is_acquire(out[j]):
            out[i:j] = [with_rule(r, "R1:approach", counts, kind="approach") for r in out[i:j]]
        elif _after_release_retract(out, i - 1):
            out[i:j] = [with_rule(r, "R1:retract", counts, kind="retract") for r in out[i:j]]
        i = j
    return out


def repair_r2(rows: Sequence[StreamRow], counts: Counter[str] | None = None) -> list[StreamRow]:
    """R2: a place row next to a hold row, without a release event or gripper opening → hold."""
    out = list(rows)
    for i, row in enumerate(out):
        if not is_place(row) or row.kind == "hold" or row.event == "RELEASE" or _opens(row):
            continue
        neighbours = [out[k] for k in (i - 1, i + 1) if 0 <= k < len(out)]
        if any(n.kind == "hold" for n in neighbours):
            out[i] = with_rule(row, "R2", counts, kind="hold")
    return out


def repair_r3(rows: Sequence[StreamRow], counts: Counter[str] | None = None) -> list[StreamRow]:
    """R3: release–hold–release with no gripper event in the hold → one release row."""
    out = list(rows)
    i = 0
    while i + 2 < len(out):
        a, b, c = out[i : i + 3]
        if a.kind == "release" and b.kind == "hold" and c.kind == "release" and not b.gripper_events:
            out[i : i + 3] = [combine([a, b, c], "R3", counts, kind="release")]
            continue  # the merged release may start another window
        i += 1
    return out


def repair_r4(rows: Sequence[StreamRow], counts: Counter[str] | None = None) -> list[StreamRow]:
    """R4: hold–release–hold → later hold becomes retract (with an opening), else the release becomes hold."""
    out = list(rows)
    for i in range(len(out) - 2):
        a, b, c = out[i : i + 3]
        if not (a.kind == "hold" and b.kind == "release" and c.kind == "hold"):
            continue
        if _opens(b):
            out[i + 2] = with_rule(c, "R4:retract", counts, kind="retract")
        else:
            out[i + 1] = with_rule(b, "R4:hold", counts, kind="hold", event="STABLE")
    return out
