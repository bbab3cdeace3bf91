"""The dataset tables of a batch run (``labels.jsonl``, ``labels.csv``), written without holding the run in memory.

The content is exactly that of :func:`~phaselabel.export.tables.write_jsonl` and
:func:`~phaselabel.export.tables.write_csv` over the episodes in index order. Workers turn their own
episode into table text (:func:`episode_table_text`, in parallel); the parent appends it to a spool
file as results arrive, remembering only where each episode's text lies, and at the end copies the
pieces in index order. Episodes finished by an earlier run are read from their ``streams.json``.
"""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import IO

from phaselabel._shared.atomic import new_file_mode
from phaselabel.batch.store import OutputStore
from phaselabel.export.streams import StreamsFile
from phaselabel.export.tables import CSV_COLUMNS, csv_cell, table_rows

__all__ = ["TableSpool", "episode_table_text", "write_tables"]


def _csv_line(values: Sequence[str]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(values)
    return buf.getvalue()


def episode_table_text(doc: StreamsFile) -> tuple[str, str]:
    """The JSON Lines text and the CSV lines (no header) of one episode's rows."""

    rows = table_rows([doc])
    jsonl = "".join(json.dumps(row, ensure_ascii=False) + "\n" for row in rows)
    text = "".join(_csv_line([csv_cell(c, row.get(c)) for c in CSV_COLUMNS]) for row in rows)
    return jsonl, text


class TableSpool:
    """Episode table texts in arrival order, in two temporary files, with their offsets by episode.

    Args:
        folder: where the spool files live (the dataset's output folder, or a local temporary folder).
    """

    def __init__(self, folder: Path) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self._files: tuple[IO[bytes], IO[bytes]] = (
            tempfile.TemporaryFile(dir=folder, prefix=".labels-jsonl-"),
            tempfile.TemporaryFile(dir=folder, prefix=".labels-csv-"),
        )
        self._where: dict[int, tuple[int, int, int, int]] = {}

    def __enter__(self) -> TableSpool:
        return self

    def __exit__(self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        """Delete the spool files."""
        for fh in self._files:
            fh.close()

    def add(self, index: int, jsonl: str, csv_text: str) -> None:
        """Keep one episode's texts (a later add of the same episode replaces it)."""
        where: list[int] = []
        for fh, text in zip(self._files, (jsonl, csv_text), strict=True):
            data = text.encode("utf-8")
            fh.seek(0, os.SEEK_END)
            where += [fh.tell(), len(data)]
            fh.write(data)
        self._where[index] = (where[0], where[1], where[2], where[3])

    def texts(self, index: int) -> tuple[str, str] | None:
        """One episode's texts, or None when it was not added."""
        where = self._where.get(index)
        if where is None:
            return None
        out = []
        for fh, off, n in zip(self._files, where[0::2], where[1::2], strict=True):
            fh.seek(off)
            out.append(fh.read(n).decode("utf-8"))
        return out[0], out[1]


def _named_temp(folder: Path, name: str) -> IO[str]:
    fh = tempfile.NamedTemporaryFile("w", encoding="utf-8", dir=folder, prefix=f".{name}.", delete=False, newline="")
    os.fchmod(fh.fileno(), new_file_mode())  # renamed into place later: readable as the umask says
    return fh


def write_tables(out_dir: str, indices: Sequence[int], spool: TableSpool | None = None) -> tuple[str, str] | None:
    """Write ``labels.jsonl`` and ``labels.csv`` of the episodes ``indices`` (atomically for a local folder).

    Args:
        out_dir: the dataset's output folder (a path or an fsspec URL).
        indices: the episodes, in the tables' order.
        spool: texts of episodes of this run; the others are read from their ``streams.json``.

    Returns:
        The two paths (or URLs), or None when there are no episodes (nothing is written).
    """

    if not indices:
        return None
    store = OutputStore(out_dir)
    local = store.local_path
    if local is None:
        handles = (store.open_text_writer("labels.jsonl"), store.open_text_writer("labels.csv"))
        base = store.url.rstrip("/")
        targets = (f"{base}/labels.jsonl", f"{base}/labels.csv")
    else:
        local.mkdir(parents=True, exist_ok=True)
        handles = (_named_temp(local, "labels.jsonl"), _named_temp(local, "labels.csv"))
        targets = (str(local / "labels.jsonl"), str(local / "labels.csv"))
    try:
        with handles[0] as fj, handles[1] as fc:
            fc.write(_csv_line(CSV_COLUMNS))
            for index in indices:
                texts = spool.texts(index) if spool is not None else None
                jsonl, text = texts if texts is not None else episode_table_text(store.read_streams(index))
                fj.write(jsonl)
                fc.write(text)
        if local is not None:
            for fh, target in zip(handles, targets, strict=True):
                os.replace(fh.name, target)
    except BaseException:
        if local is not None:
            for fh in handles:
                Path(fh.name).unlink(missing_ok=True)
        raise
    return targets
