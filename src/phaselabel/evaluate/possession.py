"""Possession agreement of label rows with a synthetic episode's ground truth (design §2.3, §4).

Three counts per arm, over the rows ``phaselabel.label`` made:

* **releases of nothing held**: a ``release`` row that contains no true release (the end of a true
  possession interval) — e.g. a hand's pre-grasp opening labelled as a release;
* **grasps of nothing**: a ``grasp`` row with event ``ACQUIRE`` that contains no true grasp (the start
  of a true possession interval) — e.g. a hand relaxing at the end labelled as a grasp;
* **rows right at true events**: of the true grasp and release events, how many fall in a row of the
  matching kind (``grasp`` at a grasp, ``release`` at a release).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from phaselabel.aggregate.rows import StreamRow
from phaselabel.datasets.synthetic import GroundTruth

__all__ = ["PossessionScore", "possession_score"]

ARMS = ("left", "right")


@dataclass(frozen=True)
class PossessionScore:
    """Possession counts of one or more episodes (they add up).

    Attributes:
        releases_of_nothing: release rows with no true release inside.
        grasps_of_nothing: acquiring grasp rows with no true grasp inside.
        events: true grasp and release events.
        events_right: of those, the ones inside a row of the matching kind.
    """

    releases_of_nothing: int = 0
    grasps_of_nothing: int = 0
    events: int = 0
    events_right: int = 0

    def __add__(self, other: PossessionScore) -> PossessionScore:
        return PossessionScore(
            self.releases_of_nothing + other.releases_of_nothing,
            self.grasps_of_nothing + other.grasps_of_nothing,
            self.events + other.events,
            self.events_right + other.events_right,
        )

    @property
    def right_rate(self) -> float:
        """Share of true events inside a row of the matching kind (1.0 without events)."""
        return self.events_right / self.events if self.events else 1.0


def possession_score(streams: Mapping[str, Sequence[StreamRow]], truth: GroundTruth) -> PossessionScore:
    """Count releases of nothing, grasps of nothing and rows right at true events, for both arms."""
    score = PossessionScore()
    for arm in ARMS:
        rows = streams.get(arm, ())
        held = truth.possession.get(arm, ())
        end = rows[-1].end_frame if rows else 0  # a possession interval ending at the episode end was never released
        grasps = [p.start_frame for p in held]
        releases = [p.end_frame for p in held if p.end_frame < end]
        nothing_released = sum(1 for r in rows if r.kind == "release" and not _contains(r, releases))
        nothing_grasped = sum(
            1 for r in rows if r.kind == "grasp" and r.event == "ACQUIRE" and not _contains(r, grasps)
        )
        right = sum(
            any(r.kind == kind and r.start_frame <= f < r.end_frame for r in rows)
            for frames, kind in ((grasps, "grasp"), (releases, "release"))
            for f in frames
        )
        score = score + PossessionScore(nothing_released, nothing_grasped, len(grasps) + len(releases), right)
    return score


def _contains(row: StreamRow, frames: Sequence[int]) -> bool:
    return any(row.start_frame <= f < row.end_frame for f in frames)
