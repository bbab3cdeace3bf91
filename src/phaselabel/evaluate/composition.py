"""Composition and object identity against the synthetic ground truth (design §4.1).

* :func:`truth_composed_rows`: the rows a perfect labeller would mark, in the rows' vocabulary
  (:func:`~phaselabel.evaluate.truth.truth_stream_labels`): for a handover the giver's release row (role
  ``give``) and the receiver's grasp row (``receive``); for a bimanual act each arm's grasp, hold and release
  rows of the shared object; each with its partner's stream and the object.
* :func:`composition_score`: predicted composed rows against those: a hit has the same stream, composition,
  role, partner stream and object, and starts and ends within the margin (±0.5 s by default) of the true row.
* :func:`object_names`: for every object the truth holds, the canonical names the rows gave it while it was
  held (a perfect run gives exactly one per object).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from phaselabel.aggregate.rows import StreamRow
from phaselabel.datasets.synthetic import GroundTruth
from phaselabel.evaluate.truth import truth_stream_labels
from phaselabel.reason.schema import UNNAMED_OBJECT

__all__ = ["ComposedRow", "CompositionScore", "composition_score", "object_names", "truth_composed_rows"]

_HELD = ("grasp", "hold", "release")


@dataclass(frozen=True)
class ComposedRow:
    """One composed row, true or predicted.

    Attributes:
        stream: ``left`` or ``right``.
        start_s, end_s: the row's time range, seconds.
        composition: ``handover`` or ``bimanual``.
        role: ``give``/``receive`` in a handover, else None.
        partner: the partner row's stream.
        object: the object (None when the run did not name it).
    """

    stream: str
    start_s: float
    end_s: float
    composition: str
    role: str | None
    partner: str
    object: str | None


@dataclass(frozen=True)
class CompositionScore:
    """Matching counts of composed rows, summed over episodes.

    Attributes:
        hits: predicted rows that match a true row (each true row matched once).
        predicted: predicted composed rows.
        true: true composed rows.
    """

    hits: int = 0
    predicted: int = 0
    true: int = 0

    @property
    def precision(self) -> float:
        """hits / predicted (1 when nothing was predicted and nothing was true)."""
        return self.hits / self.predicted if self.predicted else float(self.true == 0)

    @property
    def recall(self) -> float:
        """hits / true (1 when nothing was true)."""
        return self.hits / self.true if self.true else 1.0

    @property
    def f1(self) -> float:
        """Harmonic mean of precision and recall."""
        p, r = self.precision, self.recall
        return 2 * p * r / (p + r) if p + r else 0.0

    def __add__(self, other: CompositionScore) -> CompositionScore:
        return CompositionScore(self.hits + other.hits, self.predicted + other.predicted, self.true + other.true)


def truth_composed_rows(truth: GroundTruth) -> list[ComposedRow]:
    """The composed rows of a synthetic episode's ground truth (see the module docstring)."""
    rows = truth_stream_labels(truth)
    out: list[ComposedRow] = []
    for act in truth.compositions:
        if act.kind == "handover" and act.giver is not None and act.receiver is not None:
            give = next(
                (r for r in rows[act.giver] if r.label == "release" and r.start_s <= act.end_s + 1e-9 < r.end_s), None
            )
            take = next(
                (r for r in rows[act.receiver] if r.label == "grasp" and r.start_s <= act.start_s + 1e-9 < r.end_s),
                None,
            )
            if give is not None:
                out.append(
                    ComposedRow(act.giver, give.start_s, give.end_s, "handover", "give", act.receiver, act.object)
                )
            if take is not None:
                out.append(
                    ComposedRow(act.receiver, take.start_s, take.end_s, "handover", "receive", act.giver, act.object)
                )
            continue
        for arm, other in (("left", "right"), ("right", "left")):
            for r in rows[arm]:
                if r.label in _HELD and r.target == act.object and r.end_s > act.start_s and r.start_s <= act.end_s:
                    out.append(ComposedRow(arm, r.start_s, r.end_s, "bimanual", None, other, act.object))
    return out


def predicted_composed_rows(streams: Mapping[str, Sequence[StreamRow]]) -> list[ComposedRow]:
    """The rows a run marked as composed, as :class:`ComposedRow`."""
    return [
        ComposedRow(
            r.stream,
            r.start_s,
            r.end_s,
            r.composition,
            r.role,
            r.partner[0] if r.partner else "",
            None if r.object == UNNAMED_OBJECT else r.object,
        )
        for arm in ("left", "right")
        for r in streams.get(arm, ())
        if r.composition is not None
    ]


def composition_score(
    streams: Mapping[str, Sequence[StreamRow]], truth: GroundTruth, *, margin_s: float = 0.5, objects: bool = True
) -> CompositionScore:
    """One episode's composed rows against the truth's (see the module docstring).

    Args:
        streams: the labelled rows per stream.
        truth: the episode's ground truth.
        margin_s: how far a hit's start and end may lie from the true row's, seconds.
        objects: require the right object (off for a run that cannot name objects, e.g. the offline reasoner).
    """
    true = truth_composed_rows(truth)
    pred = predicted_composed_rows(streams)
    free = list(true)
    hits = 0
    for p in pred:
        for t in free:
            if (
                (p.stream, p.composition, p.role, p.partner) == (t.stream, t.composition, t.role, t.partner)
                and (not objects or p.object == t.object)
                and abs(p.start_s - t.start_s) <= margin_s
                and abs(p.end_s - t.end_s) <= margin_s
            ):
                free.remove(t)
                hits += 1
                break
    return CompositionScore(hits=hits, predicted=len(pred), true=len(true))


def object_names(streams: Mapping[str, Sequence[StreamRow]], truth: GroundTruth) -> dict[str, set[str]]:
    """For every object the truth holds, the names the grasp/hold/release rows gave it while it was held.

    A row counts for a true hold when it overlaps it by more than half the row; unnamed rows count as nothing.
    """
    out: dict[str, set[str]] = {}
    for arm in ("left", "right"):
        for hold in truth.possession.get(arm, ()):
            names = out.setdefault(hold.target, set())
            for r in streams.get(arm, ()):
                overlap = min(r.end_s, hold.end_s) - max(r.start_s, hold.start_s)
                if r.kind in _HELD and overlap > 0.5 * (r.end_s - r.start_s) and r.object not in (None, UNNAMED_OBJECT):
                    names.add(r.object)
    return out
