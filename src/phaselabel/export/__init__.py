"""Schema-versioned, atomically written outputs."""

from __future__ import annotations

from phaselabel._shared.atomic import atomic_write_bytes, atomic_write_json, atomic_write_text
from phaselabel.export.phases import PHASES_SCHEMA_VERSION, PhasesFile, phases_document, read_phases, write_phases

__all__ = [
    "PHASES_SCHEMA_VERSION",
    "PhasesFile",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "phases_document",
    "read_phases",
    "write_phases",
]
