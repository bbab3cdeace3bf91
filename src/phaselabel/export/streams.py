"""``streams.json`` (design §7): the schema of the labelled streams, its writer and a validating reader.

Version 2 (this writer) adds, per row, ``composition`` (``handover``/``bimanual``/null), ``role``
(``give``/``receive``/null), ``partner`` (``{"stream", "index"}`` of the other arm's row, or null), ``flags``
(contradictions left for review), ``confidence`` and ``confidence_reasons``; and at the top level
``objects`` (the episode's canonical object names with their synonyms), ``holders`` (the possession graph:
who holds which object when) and ``consistency`` (contradictions repaired or flagged, by rule). Arm rows'
``description`` is one sentence about that arm alone. Version 1 files are still read: their rows get
the version 2 defaults (no composition, no partner, no flags, confidence unknown) and the top-level
lists are empty.

The top-level ``absent`` lists the streams the robot does not have (``left``/``right`` arm, ``base``: a
one-armed SO-101 without a base has ``["base", "left"]``); their rows are still written, covering the
episode and saying so. It came later within version 2: a file without it reads as ``[]``.
"""

from __future__ import annotations

import os
from collections.abc import Collection, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from phaselabel._shared.atomic import atomic_write_json
from phaselabel._version import __version__
from phaselabel.aggregate.graph import PossessionGraph
from phaselabel.aggregate.rows import STREAMS, Stream, StreamRow
from phaselabel.export.document import read_document
from phaselabel.export.phases import EventRecord, HoldRecord, PossessionSourceRecord, hold_records, possession_sources
from phaselabel.reason.schema import UNNAMED_OBJECT
from phaselabel.segment.possession import Hold, PossessionTrack

__all__ = [
    "STREAMS_READABLE_VERSIONS",
    "STREAMS_SCHEMA_VERSION",
    "HolderRecord",
    "ObjectRecord",
    "PartnerRecord",
    "RowRecord",
    "StreamsFile",
    "held_object",
    "read_streams",
    "row_dict",
    "rows_from_file",
    "streams_document",
    "write_streams",
]

#: Version of the ``streams.json`` layout; bump it (and keep a reader) when a field is renamed or removed.
STREAMS_SCHEMA_VERSION = 2
#: Every version :func:`read_streams` reads.
STREAMS_READABLE_VERSIONS = (1, 2)


class PartnerRecord(BaseModel):
    """The other arm's row a composed row pairs with: its stream and its index in that stream."""

    stream: Literal["left", "right"]
    index: int = Field(ge=0)


class ObjectRecord(BaseModel):
    """One object of the episode: its canonical name and the other names it went by."""

    name: str
    synonyms: list[str] = Field(default_factory=list)


class HolderRecord(BaseModel):
    """One interval of the possession graph: ``holder`` (``left``, ``right`` or ``both``) holds ``object``."""

    object: str | None
    holder: Literal["left", "right", "both"]
    start_frame: int = Field(ge=0)
    end_frame: int = Field(ge=1)
    start_s: float
    end_s: float


class RowRecord(BaseModel):
    """One stream row as stored: the design §7 keys (``verbs``, ``direction`` and others are extra fields)."""

    model_config = ConfigDict(extra="allow")
    start_frame: int = Field(ge=0)
    end_frame: int = Field(ge=1)
    start_s: float
    end_s: float
    kind: str
    verb: str
    object: str | None
    event: str
    description: str
    phase_ids: list[int]
    gripper_events: list[EventRecord]
    provenance: list[str]
    composition: Literal["handover", "bimanual"] | None = None
    role: Literal["give", "receive"] | None = None
    partner: PartnerRecord | None = None
    flags: list[str] = Field(default_factory=list)
    confidence: float | None = Field(default=None, ge=0.0, le=1.0)
    confidence_reasons: list[str] = Field(default_factory=list)


class StreamsFile(BaseModel):
    """The whole ``streams.json`` document; ``streams`` holds at least ``base``, ``left`` and ``right``.

    ``possession`` holds, per arm, the intervals in which it holds something (design §2.3) with their
    evidence and the held object's name from the rows; ``possession_sources`` what each track rests on.
    Files written before possession was inferred have neither.
    """

    model_config = ConfigDict(extra="allow")
    schema_version: Literal[1, 2]
    episode_index: int
    streams: dict[str, list[RowRecord]]
    objects: list[ObjectRecord] = Field(default_factory=list, description="canonical object names (version 2)")
    holders: list[HolderRecord] = Field(default_factory=list, description="the possession graph (version 2)")
    consistency: dict[str, int] = Field(default_factory=dict, description="contradictions by rule (version 2)")
    possession: dict[str, list[HoldRecord]] = Field(default_factory=dict)
    possession_sources: dict[str, PossessionSourceRecord] = Field(default_factory=dict)
    fallback_phases: list[int] = Field(
        default_factory=list, description="phases whose model answer failed and the offline answer stands in"
    )
    absent: list[Stream] = Field(
        default_factory=list, description="the streams the robot does not have (none in files without the field)"
    )

    @model_validator(mode="after")
    def _has_every_stream(self) -> StreamsFile:
        missing = [name for name in STREAMS if name not in self.streams]
        if missing:
            raise ValueError(f"streams misses {', '.join(missing)}")
        return self


def row_dict(row: StreamRow) -> dict[str, Any]:
    """The JSON-ready dict of one row: the design §7 keys plus ``stream``, ``verbs`` and (base rows) ``direction``.

    Args:
        row: the row to serialise.

    Returns:
        A dict with times rounded to microseconds, tuples as lists and gripper events as dicts; a non-empty
        :attr:`StreamRow.extra` is kept under ``extra``.
    """
    out: dict[str, Any] = {
        "stream": row.stream,
        "start_frame": row.start_frame,
        "end_frame": row.end_frame,
        "start_s": round(row.start_s, 6),
        "end_s": round(row.end_s, 6),
        "kind": row.kind,
        "verb": row.verb,
        "verbs": list(row.verbs),
        "object": row.object,
        "event": row.event,
        "description": row.description,
        "phase_ids": list(row.phase_ids),
        "gripper_events": [e.to_dict() for e in row.gripper_events],
        "provenance": list(row.provenance),
        "composition": row.composition,
        "role": row.role,
        "partner": None if row.partner is None else {"stream": row.partner[0], "index": row.partner[1]},
        "flags": list(row.flags),
        "confidence": None if row.confidence is None else round(row.confidence, 4),
        "confidence_reasons": list(row.confidence_reasons),
    }
    if row.stream == "base":
        out["direction"] = row.direction
    if row.extra:
        out["extra"] = dict(row.extra)
    return out


def held_object(hold: Hold, rows: Sequence[StreamRow]) -> str | None:
    """The name the arm's rows give what it holds in ``hold``: the first named object of its grasp, hold
    and release rows that overlap it (a release row from the hold's last frame on), else the unnamed
    placeholder if one of them has it, else None."""
    names = [
        r.object
        for r in rows
        if r.kind in ("grasp", "hold", "release")
        and not r.missed_grasp
        and r.start_frame <= hold.end_frame
        and hold.start_frame < r.end_frame
        and r.object is not None
    ]
    return next((n for n in names if n != UNNAMED_OBJECT), names[0] if names else None)


def streams_document(
    episode_index: int,
    episode_id: str,
    fps: float,
    n_frames: int,
    streams: Mapping[str, Sequence[StreamRow]],
    *,
    extra: Mapping[str, object] | None = None,
    possession: Mapping[str, PossessionTrack] | None = None,
    graph: PossessionGraph | None = None,
    absent: Collection[str] = (),
) -> dict[str, object]:
    """The JSON document for one labelled episode (design §7 keys plus provenance).

    Args:
        episode_index: index of the episode in the dataset.
        episode_id: stable identifier of the episode.
        fps: frame rate, Hz.
        n_frames: number of frames of the episode.
        streams: rows per stream name; ``base``, ``left`` and ``right`` are always written (empty when absent),
            other names are kept after them.
        extra: further top-level fields (they may not replace the contract keys).
        possession: per arm, its possession track; written as ``possession`` (the holds, each with its
            evidence and :func:`held_object`) and ``possession_sources``.
        graph: the episode's possession graph (design §4.1); written as ``objects``, ``holders`` and
            ``consistency`` (empty lists without one).
        absent: the streams the robot does not have (:attr:`phaselabel.pipeline.Labels.absent`); written as
            ``absent``, in :data:`~phaselabel.aggregate.rows.STREAMS` order.

    Returns:
        The document, ready for :func:`json.dumps`.

    Raises:
        ValueError: a row sits under another stream's name, ``absent`` names no stream (``base``, ``left``,
            ``right``), or ``extra`` names a contract key.
    """
    unknown = sorted(set(absent) - set(STREAMS))
    if unknown:
        raise ValueError(f"absent names no stream: {', '.join(map(repr, unknown))} (streams: {', '.join(STREAMS)})")
    names = list(STREAMS) + [name for name in streams if name not in STREAMS]
    out_streams: dict[str, list[dict[str, Any]]] = {}
    for name in names:
        rows = streams.get(name, ())
        for row in rows:
            if row.stream != name:
                raise ValueError(f"a {row.stream!r} row is listed under stream {name!r}")
        out_streams[name] = [row_dict(row) for row in rows]
    doc: dict[str, object] = {
        "schema_version": STREAMS_SCHEMA_VERSION,
        "episode_index": episode_index,
        "episode_id": episode_id,
        "fps": fps,
        "n_frames": n_frames,
        "streams": out_streams,
        "objects": [] if graph is None else [o.to_dict() for o in graph.objects],
        "holders": [] if graph is None else [h.to_dict() for h in graph.spans],
        "consistency": {} if graph is None else dict(sorted(graph.consistency.items())),
        "absent": [name for name in STREAMS if name in absent],
        "generator": f"phaselabel {__version__}",
    }
    if graph is not None:
        doc["inventory_source"] = graph.inventory_source
    if possession is not None:
        doc["possession"] = {
            arm: hold_records(track, [held_object(h, streams.get(arm, ())) for h in track.holds])
            for arm, track in possession.items()
        }
        doc["possession_sources"] = possession_sources(possession)
    if extra:
        reserved = {"schema_version", "episode_index", "streams", "possession", "possession_sources"}
        clash = sorted((reserved | {"objects", "holders", "consistency", "absent"}) & set(extra))
        if clash:
            raise ValueError(f"extra may not replace {', '.join(clash)}")
        doc.update(extra)
    return doc


def write_streams(
    path: str | os.PathLike[str],
    episode_index: int,
    episode_id: str,
    fps: float,
    n_frames: int,
    streams: Mapping[str, Sequence[StreamRow]],
    *,
    extra: Mapping[str, object] | None = None,
    possession: Mapping[str, PossessionTrack] | None = None,
    graph: PossessionGraph | None = None,
    absent: Collection[str] = (),
) -> Path:
    """Write ``streams.json`` atomically (see :func:`streams_document`) and return its path."""
    doc = streams_document(
        episode_index,
        episode_id,
        fps,
        n_frames,
        streams,
        extra=extra,
        possession=possession,
        graph=graph,
        absent=absent,
    )
    return atomic_write_json(path, doc)


def read_streams(path: str | os.PathLike[str]) -> StreamsFile:
    """Read and validate a ``streams.json`` of any readable version (:data:`STREAMS_READABLE_VERSIONS`).

    A version 1 file reads as it was written; the version 2 fields take their defaults (``absent``: ``[]``, also
    for a version 2 file written before the field).

    Args:
        path: the file.

    Returns:
        The validated document.

    Raises:
        PhaselabelError: the file cannot be read, is not valid JSON, has an unknown schema version or misses fields;
            the message names the file.
    """
    return read_document(path, StreamsFile, what="streams.json", versions={"schema_version": STREAMS_READABLE_VERSIONS})


def rows_from_file(doc: StreamsFile) -> dict[str, list[StreamRow]]:
    """The :class:`StreamRow` objects of a read ``streams.json`` (for write-back and comparisons)."""
    from phaselabel.segment.gripper import GripperEvent

    out: dict[str, list[StreamRow]] = {}
    for stream, records in doc.streams.items():
        rows = []
        for r in records:
            extra = r.model_extra or {}
            verbs = extra.get("verbs")
            rows.append(
                StreamRow(
                    stream=stream,  # type: ignore[arg-type]
                    start_frame=r.start_frame,
                    end_frame=r.end_frame,
                    start_s=r.start_s,
                    end_s=r.end_s,
                    kind=r.kind,
                    verbs=tuple(verbs) if isinstance(verbs, list) else ((r.verb,) if r.verb else ()),
                    object=r.object,
                    event=r.event,
                    description=r.description,
                    phase_ids=tuple(r.phase_ids),
                    gripper_events=tuple(
                        GripperEvent(arm=e.arm, kind=e.kind, frame=e.frame, t_s=e.t_s, role=e.role, evidence=e.evidence)
                        for e in r.gripper_events
                    ),
                    provenance=tuple(r.provenance),
                    direction=extra.get("direction") if isinstance(extra.get("direction"), str) else None,
                    composition=r.composition,
                    role=r.role,
                    partner=None if r.partner is None else (r.partner.stream, r.partner.index),
                    flags=tuple(r.flags),
                    confidence=r.confidence,
                    confidence_reasons=tuple(r.confidence_reasons),
                )
            )
        out[stream] = rows
    return out
