"""Schema-versioned, atomically written outputs."""

from __future__ import annotations

from phaselabel.export.phases import PHASES_SCHEMA_VERSION, PhasesFile, phases_document, read_phases, write_phases

__all__ = [
    "PHASES_SCHEMA_VERSION",
    "PhasesFile",
    "phases_document",
    "read_phases",
    "write_phases",
]
