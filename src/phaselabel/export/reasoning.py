"""``reasoning.json``: the raw per-phase answers of one episode (design §3), its writer and a validating reader.

The document has ``schema_version`` (this layout), ``answer_schema_version`` (the answer layout of
:mod:`phaselabel.reason.schema`), ``episode_index``, ``episode_id``, ``backend``, ``model``, ``visual``
(whether any answer came from images), ``repeat`` and ``phases[]``: per phase its index, frame and
time range, label, the answer, its provenance (``vl``, ``cached``, ``reasked``, ``kinematic``,
``vl_failed``), the backend calls made (``attempts``, ``calls[]``), whether it was a cache hit,
tokens in/out, latency, the request hash, the image times and bytes, and the error and fallback
reason when the kinematic answer replaced a failed VL answer.

The object inventory the phases could name (:mod:`phaselabel.reason.inventory`) is ``inventory`` (the names)
and ``inventory_source`` (``dataset``, ``model``, ``task-text`` or ``none``), with ``inventory_call`` (cache hit,
calls, tokens, request hash, head-picture times, fallback reason and error) when a model call was due, else
null. Files written before the inventory was recorded read as ``inventory: []`` and ``inventory_source:
"none"`` (the names those runs used, the dataset's own list, were not written down); a file that lists names
but no source reads as ``"dataset"``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from phaselabel._shared.atomic import atomic_write_json
from phaselabel._version import __version__
from phaselabel.export.document import read_document
from phaselabel.export.phases import PhaseSpan
from phaselabel.reason.inventory import InventoryCall, InventorySource
from phaselabel.reason.schema import ANSWER_SCHEMA_VERSION, PhaseAnswer

if TYPE_CHECKING:
    from phaselabel.reason.run import EpisodeReasoning

__all__ = [
    "REASONING_SCHEMA_VERSION",
    "CallRecordModel",
    "PhaseReasoningRecord",
    "ReasoningFile",
    "read_reasoning",
    "reasoning_document",
    "write_reasoning",
]

#: Version of the ``reasoning.json`` layout; bump it (and keep a reader) when a field is renamed or removed.
REASONING_SCHEMA_VERSION = 1


class CallRecordModel(BaseModel):
    """One backend call of a phase (retries and re-asks are separate calls)."""

    model_config = ConfigDict(extra="allow")
    ask: int = Field(ge=0)
    outcome: Literal["ok", "invalid", "error"]
    tokens_in: int = Field(ge=0)
    tokens_out: int = Field(ge=0)
    latency_s: float = Field(ge=0)
    error: str | None = None


class PhaseReasoningRecord(PhaseSpan):
    """One phase's answer and how it was obtained."""

    label: str
    answer: PhaseAnswer
    provenance: list[str]
    visual: bool
    attempts: int = Field(ge=0)
    cached: bool
    tokens_in: int = Field(ge=0)
    tokens_out: int = Field(ge=0)
    latency_s: float = Field(ge=0)
    request_hash: str | None
    image_times_s: list[float]
    image_bytes: int = Field(ge=0)
    fallback: str | None = None
    error: str | None = None
    calls: list[CallRecordModel] = Field(default_factory=list)


class ReasoningFile(BaseModel):
    """The whole ``reasoning.json`` document."""

    model_config = ConfigDict(extra="allow")
    schema_version: Literal[1]
    answer_schema_version: Literal[1]
    episode_index: int
    episode_id: str
    backend: str
    model: str
    visual: bool
    repeat: int = 0
    inventory: list[str] = Field(default_factory=list)
    inventory_source: InventorySource = "none"
    inventory_call: InventoryCall | None = None
    phases: list[PhaseReasoningRecord]

    @model_validator(mode="before")
    @classmethod
    def _inventory_defaults(cls, data: object) -> object:
        """A file with names but no source (none is written so) had them from the dataset."""
        if isinstance(data, dict) and "inventory_source" not in data and data.get("inventory"):
            return {**data, "inventory_source": "dataset"}
        return data


def reasoning_document(result: EpisodeReasoning, *, extra: dict[str, object] | None = None) -> dict[str, object]:
    """The JSON document of one episode's reasoning (the keys above plus totals and provenance)."""
    doc: dict[str, object] = {
        "schema_version": REASONING_SCHEMA_VERSION,
        "answer_schema_version": ANSWER_SCHEMA_VERSION,
        "episode_index": result.episode_index,
        "episode_id": result.episode_id,
        "backend": result.backend,
        "model": result.model,
        "visual": result.visual,
        "repeat": result.repeat,
        "inventory": list(result.inventory),
        "inventory_source": result.inventory_source,
        "inventory_call": None if result.inventory_call is None else result.inventory_call.model_dump(mode="json"),
        "generation_params": dict(result.params),
        "totals": result.totals.to_dict(),
        "phases": [p.to_dict() for p in result.phases],
        "generator": f"phaselabel {__version__}",
    }
    if extra:
        doc.update(extra)
    return doc


def write_reasoning(
    path: str | os.PathLike[str], result: EpisodeReasoning, *, extra: dict[str, object] | None = None
) -> Path:
    """Write ``reasoning.json`` atomically and return its path."""
    return atomic_write_json(path, reasoning_document(result, extra=extra))


def read_reasoning(path: str | os.PathLike[str]) -> ReasoningFile:
    """Read and validate a ``reasoning.json``.

    Raises:
        PhaselabelError: the file is not valid JSON, has an unknown schema version or breaks the layout.
    """
    return read_document(
        path,
        ReasoningFile,
        what="reasoning.json",
        versions={"schema_version": REASONING_SCHEMA_VERSION, "answer_schema_version": ANSWER_SCHEMA_VERSION},
    )
