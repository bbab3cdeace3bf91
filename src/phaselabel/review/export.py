"""Export of every review answer, joined with its clip and the reviewer's profile, as CSV or JSON."""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from phaselabel._shared.atomic import atomic_write_text

__all__ = ["EXPORT_COLUMNS", "EXPORT_SCHEMA_VERSION", "answers_csv", "answers_json", "write_answers"]

#: Version of the exported layout.
EXPORT_SCHEMA_VERSION = 1

#: Columns of the export, in order (times in seconds from the episode start; ``answered_at`` ISO 8601 UTC).
EXPORT_COLUMNS: tuple[str, ...] = (
    "reviewer_id",
    "name",
    "robotics_experience",
    "annotation_experience",
    "dataset_familiarity",
    "seed",
    "position",
    "clip_id",
    "dataset",
    "task",
    "episode_index",
    "start_s",
    "end_s",
    "question",
    "answer",
    "answered_at",
    "client_id",
)


def answers_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """The answers as CSV text with a header row of :data:`EXPORT_COLUMNS` (missing values empty)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(EXPORT_COLUMNS), extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if row.get(k) is None else row.get(k) for k in EXPORT_COLUMNS})
    return buf.getvalue()


def answers_json(rows: Sequence[Mapping[str, Any]]) -> str:
    """The answers as a JSON document ``{"schema_version", "columns", "answers": [...]}``."""
    doc = {
        "schema_version": EXPORT_SCHEMA_VERSION,
        "columns": list(EXPORT_COLUMNS),
        "answers": [{k: row.get(k) for k in EXPORT_COLUMNS} for row in rows],
    }
    return json.dumps(doc, indent=2, ensure_ascii=False) + "\n"


def write_answers(path: str | Path, rows: Sequence[Mapping[str, Any]]) -> Path:
    """Write the answers atomically; the format follows the suffix (``.csv`` or ``.json``).

    Raises:
        ValueError: another suffix.
    """
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix == ".csv":
        return atomic_write_text(target, answers_csv(rows))
    if suffix == ".json":
        return atomic_write_text(target, answers_json(rows))
    raise ValueError(f"export to .csv or .json, not {target.name!r}")
