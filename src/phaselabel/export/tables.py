"""Dataset-level tables of stream rows: JSON Lines and CSV, one line per row, written atomically."""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeAlias

from phaselabel._shared.atomic import atomic_write_text
from phaselabel.export.streams import StreamsFile

__all__ = ["CSV_COLUMNS", "append_jsonl", "csv_cell", "format_table", "table_rows", "write_csv", "write_jsonl"]

#: Column order of :func:`write_csv`: every key a table row can have (:func:`table_rows`), so the CSV has the
#: columns of the JSON Lines; new columns go at the end. ``review_flag`` is a reviewer's mark of the row
#: (``wrong`` or ``unsure``), set only in corrected labels (:mod:`phaselabel.export.corrected`); every other table
#: has the column empty, so the corrected tables and those of ``label`` share one layout.
CSV_COLUMNS: tuple[str, ...] = (
    "episode_index",
    "episode_id",
    "stream",
    "start_frame",
    "end_frame",
    "start_s",
    "end_s",
    "kind",
    "verb",
    "verbs",
    "object",
    "event",
    "description",
    "direction",
    "phase_ids",
    "gripper_events",
    "provenance",
    "extra",
    "fps",
    "composition",
    "role",
    "partner",
    "flags",
    "confidence",
    "confidence_reasons",
    "review_flag",
)

#: Keys that identify a row's episode and stream; they come first in every table line.
_KEY_FIELDS = ("episode_index", "episode_id", "stream")

Episode: TypeAlias = Mapping[str, Any] | StreamsFile


def table_rows(episodes: Iterable[Episode]) -> list[dict[str, Any]]:
    """Flatten streams documents into table rows.

    Args:
        episodes: ``streams.json`` documents, as built by :func:`~phaselabel.export.streams.streams_document`,
            parsed from JSON, or read by :func:`~phaselabel.export.streams.read_streams`.

    Returns:
        One dict per row, episode by episode and stream by stream in document order, starting with
        ``episode_index``, ``episode_id`` (None when the document has none) and ``stream``, then the row's fields,
        then the episode's ``fps`` (None when the document has none).
    """
    out: list[dict[str, Any]] = []
    for episode in episodes:
        doc: Mapping[str, Any] = (
            # what the file holds: fields a reader model defaults (and the file lacks) stay out
            episode.model_dump(exclude_unset=True) if isinstance(episode, StreamsFile) else episode
        )
        streams: Mapping[str, Iterable[Mapping[str, Any]]] = doc["streams"]
        for name, rows in streams.items():
            for row in rows:
                line: dict[str, Any] = {
                    "episode_index": doc["episode_index"],
                    "episode_id": doc.get("episode_id"),
                    "stream": name,
                }
                line.update((k, v) for k, v in row.items() if k not in _KEY_FIELDS and k != "fps")
                line["fps"] = doc.get("fps")
                out.append(line)
    return out


def _jsonl(episodes: Iterable[Episode]) -> str:
    return "".join(json.dumps(line, ensure_ascii=False) + "\n" for line in table_rows(episodes))


def write_jsonl(path: str | os.PathLike[str], episodes: Iterable[Episode]) -> Path:
    """Write the rows of ``episodes`` as JSON Lines (UTF-8, one object per row), replacing the file atomically.

    Args:
        path: the ``.jsonl`` file.
        episodes: see :func:`table_rows`.

    Returns:
        The path written.
    """
    return atomic_write_text(path, _jsonl(episodes))


def append_jsonl(path: str | os.PathLike[str], episodes: Iterable[Episode]) -> Path:
    """Add the rows of ``episodes`` to a JSON Lines file; the whole new file replaces the old one atomically.

    Args:
        path: the ``.jsonl`` file (created when missing).
        episodes: see :func:`table_rows`.

    Returns:
        The path written.
    """
    p = Path(path)
    old = p.read_text(encoding="utf-8") if p.exists() else ""
    if old and not old.endswith("\n"):
        old += "\n"
    return atomic_write_text(p, old + _jsonl(episodes))


def csv_cell(column: str, value: Any) -> str:
    """One CSV cell: empty for None, gripper events as ``arm:kind@frame;…``, a partner as ``stream:index``, lists
    joined, mappings (``extra``) as compact JSON, the rest as text."""
    if value is None:
        return ""
    if column == "gripper_events":
        return ";".join(f"{e['arm']}:{e['kind']}@{e['frame']}" for e in value)
    if column == "partner" and isinstance(value, Mapping):
        return f"{value['stream']}:{value['index']}"
    if isinstance(value, Mapping):
        return json.dumps(value, ensure_ascii=False, sort_keys=True, separators=(",", ":"))
    if isinstance(value, list | tuple):
        return ";".join(str(v) for v in value)
    return str(value)


def write_csv(path: str | os.PathLike[str], rows: Iterable[Mapping[str, Any]]) -> Path:
    """Write table rows as CSV (UTF-8, ``\\n`` line ends, header line first), atomically.

    Columns are :data:`CSV_COLUMNS` in that order; other keys are left out. Missing values and None are empty
    cells; lists are joined with ``;`` (gripper events as ``arm:kind@frame``); ``extra`` is compact JSON.

    Args:
        path: the ``.csv`` file.
        rows: table rows, e.g. from :func:`table_rows`.

    Returns:
        The path written.
    """
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for row in rows:
        writer.writerow([csv_cell(column, row.get(column)) for column in CSV_COLUMNS])
    return atomic_write_text(path, buf.getvalue())


def format_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """An aligned plain-text table: first column left-aligned, the others right-aligned.

    Args:
        header: the column names.
        rows: the cells of each row, as many as ``header`` has.

    Returns:
        The header line, a rule of dashes and one line per row (trailing spaces stripped), joined by newlines.
    """
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]

    def line(cells: Sequence[str]) -> str:
        parts = [
            str(c).ljust(w) if i == 0 else str(c).rjust(w) for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        ]
        return "  ".join(parts).rstrip()

    rule = "  ".join("-" * w for w in widths)
    return "\n".join([line(header), rule, *(line(r) for r in rows)])
