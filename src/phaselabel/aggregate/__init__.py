"""Within-stream aggregation (design §4): lexicon, merges and repairs, independently per stream."""

from __future__ import annotations

from phaselabel.aggregate.lexicon import base_class, canonical_class, normalise_verb
from phaselabel.aggregate.rows import ARM_KINDS, STREAMS, StreamRow
from phaselabel.aggregate.streams import Aggregation, AggregationReport, AnsweredPhase, aggregate

__all__ = [
    "ARM_KINDS",
    "STREAMS",
    "Aggregation",
    "AggregationReport",
    "AnsweredPhase",
    "StreamRow",
    "aggregate",
    "base_class",
    "canonical_class",
    "normalise_verb",
]
