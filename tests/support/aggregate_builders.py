"""Hand-built phases, possession tracks and aggregations of them (test helper).

The aggregation tests spell an episode as phase spans ``(start, end, arm_state)`` with answers and classified
gripper events at :data:`FPS`; these build what :func:`phaselabel.aggregate.streams.aggregate` reads from them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from phaselabel.aggregate.streams import Aggregation, aggregate
from phaselabel.config import AggregateConfig
from phaselabel.reason.schema import PhaseAnswer
from phaselabel.segment.gripper import GripperEvent
from phaselabel.segment.pipeline import Phase
from phaselabel.segment.possession import PossessionTrack, holds_from_events
from support.answered import answered

#: The hand-built episodes' frame rate.
FPS = 10.0
Span = tuple[int, int, str]


def phases(spans: Sequence[Span], events: Sequence[GripperEvent]) -> list[Phase]:
    """One still-base phase per span, its ``label`` and ``arm_state`` the span's state, with the events inside it."""
    return [
        Phase(
            index=i,
            start_frame=lo,
            end_frame=hi,
            start_s=lo / FPS,
            end_s=hi / FPS,
            label=state,  # type: ignore[arg-type]
            arm_state=state,  # type: ignore[arg-type]
            base_label="STABLE",
            torso_label="STABLE",
            context=(),
            events=tuple(e for e in events if lo <= e.frame < hi),
        )
        for i, (lo, hi, state) in enumerate(spans)
    ]


def track(
    arm: str,
    events: Sequence[GripperEvent],
    n: int,
    *,
    effector: str = "gripper",
    sources: str = "command+state",
) -> PossessionTrack:
    """``arm``'s possession track over ``n`` frames: its own events and the holds they imply."""
    mine = tuple(e for e in events if e.arm == arm)
    return PossessionTrack(
        arm=arm,  # type: ignore[arg-type]
        effector=effector,  # type: ignore[arg-type]
        sources=sources,  # type: ignore[arg-type]
        n_frames=n,
        events=mine,
        holds=holds_from_events(mine, np.arange(n) / FPS, FPS),
    )


def aggregate_spans(
    spans: Sequence[Span],
    answers: Sequence[PhaseAnswer],
    events: Sequence[GripperEvent],
    *,
    possession: Mapping[str, PossessionTrack] | None = None,
    config: AggregateConfig | None = None,
) -> Aggregation:
    """Aggregate the spans' phases with one answer each (provenance ``vl``) over the spans' frames."""
    n = spans[-1][1]
    return aggregate(
        answered(phases(spans, events), answers, [["vl"]] * len(spans)),
        events,
        timestamps=np.arange(n) / FPS,
        fps=FPS,
        config=config,
        possession=possession,
    )
