"""Corrected labels: ``streams.json`` files whose rows people changed, in a folder of their own.

One writer for every correction tool (the Label Studio import, the review app): the corrected document is
the source ``streams.json`` with its rows replaced, validated against the same schema, plus a
``correction`` record saying who changed what. Rows a person changed carry ``human:<annotator>`` as their
last provenance entry; everything else is kept as it was.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from phaselabel._shared.atomic import atomic_write_json
from phaselabel.export.streams import StreamsFile
from phaselabel.export.tables import table_rows, write_csv, write_jsonl
from phaselabel.layout import LABELS_CSV, LABELS_JSONL, STREAMS_FILE, episode_dir

__all__ = [
    "HUMAN_PREFIX",
    "corrected_document",
    "human_provenance",
    "write_corrected_streams",
    "write_corrected_tables",
]

#: Provenance prefix of a row a person changed: ``human:<annotator>``.
HUMAN_PREFIX = "human:"


def human_provenance(annotator: str) -> str:
    """The provenance entry of a row ``annotator`` changed, e.g. ``human:ann@example.com``."""
    return f"{HUMAN_PREFIX}{annotator}"


def corrected_document(
    source: StreamsFile,
    streams: Mapping[str, Sequence[Mapping[str, Any]]],
    *,
    correction: Mapping[str, object],
) -> dict[str, Any]:
    """The corrected ``streams.json`` document, validated.

    Args:
        source: the document the corrections were made to.
        streams: the corrected rows per stream (row dicts as in ``streams.json``); streams not given keep their rows.
        correction: who corrected what, e.g. ``{"tool": "labelstudio", "annotator": …, "changed": {…}}``; stored
            under ``correction``.

    Returns:
        The document: every field of ``source`` as it was, ``streams`` replaced, ``correction`` added.

    Raises:
        pydantic.ValidationError: a row misses a ``streams.json`` field or has a wrong value.
    """
    doc = source.model_dump(mode="json", exclude_unset=True)
    for name, rows in streams.items():
        doc["streams"][name] = [dict(row) for row in rows]
    doc["correction"] = dict(correction)
    StreamsFile.model_validate(doc)
    return doc


def write_corrected_streams(
    out_dir: str | os.PathLike[str],
    source: StreamsFile,
    streams: Mapping[str, Sequence[Mapping[str, Any]]],
    *,
    correction: Mapping[str, object],
) -> Path:
    """Write ``OUT_DIR/episode_XXXXXX/streams.json`` of the corrected rows (see :func:`corrected_document`) atomically.

    Returns:
        The path written.
    """
    doc = corrected_document(source, streams, correction=correction)
    return atomic_write_json(episode_dir(Path(out_dir), source.episode_index) / STREAMS_FILE, doc)


def write_corrected_tables(
    out_dir: str | os.PathLike[str], documents: Sequence[Mapping[str, Any]]
) -> tuple[Path, Path]:
    """``labels.jsonl`` and ``labels.csv`` of the corrected folder (the same tables ``label`` writes).

    Args:
        out_dir: the corrected folder.
        documents: the corrected documents, in episode order.
    """
    out = Path(out_dir)
    return write_jsonl(out / LABELS_JSONL, documents), write_csv(out / LABELS_CSV, table_rows(documents))
