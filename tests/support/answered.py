"""Phases and their answers as the aggregation reads them (test helper)."""

from __future__ import annotations

from collections.abc import Sequence

from phaselabel.aggregate.streams import AnsweredPhase
from phaselabel.reason.schema import PhaseAnswer
from phaselabel.segment.pipeline import Phase


def answered(
    phases: Sequence[Phase], answers: Sequence[PhaseAnswer], provenance: Sequence[Sequence[str]]
) -> list[AnsweredPhase]:
    """One :class:`AnsweredPhase` per phase (the three sequences must have one entry per phase)."""
    return [AnsweredPhase(p, a, tuple(v)) for p, a, v in zip(phases, answers, provenance, strict=True)]
