"""The labels of a run as one pandas DataFrame (:func:`read_labels`); pandas is the optional extra ``pandas``."""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from phaselabel.aggregate.rows import ARM_KINDS, STREAMS
from phaselabel.errors import MissingExtraError, PhaselabelError
from phaselabel.export.eaf import BASE_KINDS, EVENTS
from phaselabel.export.streams import read_streams
from phaselabel.export.tables import table_rows
from phaselabel.layout import LABELS_JSONL, MANIFEST_FILE, STREAMS_FILE, episode_dir

if TYPE_CHECKING:
    import pandas as pd  # type: ignore[import-untyped, unused-ignore]  # no stubs without pandas-stubs

__all__ = ["FRAME_DTYPES", "read_labels"]

#: The columns of :func:`read_labels` and their dtypes, in order; columns a row has beyond these follow them
#: (``object``). ``category`` columns list the design's values first, then any other value found.
#: ``string`` columns hold ``<NA>`` where a row has no value; list columns hold Python lists
#: (``verbs``, ``phase_ids``, ``provenance``, ``flags``, ``confidence_reasons`` of str/int, ``gripper_events`` of
#: dicts), ``extra`` and ``partner`` a dict or None; ``confidence`` is NaN where unknown.
FRAME_DTYPES: dict[str, str] = {
    "dataset": "category",
    "episode_index": "Int64",
    "episode_id": "string",
    "stream": "category",
    "start_frame": "Int64",
    "end_frame": "Int64",
    "start_s": "float64",
    "end_s": "float64",
    "duration_s": "float64",
    "fps": "float64",
    "kind": "category",
    "verb": "string",
    "verbs": "object",
    "object": "string",
    "event": "category",
    "description": "string",
    "direction": "string",
    "phase_ids": "object",
    "gripper_events": "object",
    "provenance": "object",
    "extra": "object",
    "composition": "category",
    "role": "category",
    "partner": "object",
    "flags": "object",
    "confidence": "float64",
    "confidence_reasons": "object",
    "review_flag": "category",
}

_FIRST_CATEGORIES: dict[str, Sequence[str]] = {
    "stream": STREAMS,
    "kind": tuple(dict.fromkeys((*ARM_KINDS, *BASE_KINDS))),
    "event": EVENTS,
    "composition": ("handover", "bimanual"),
    "role": ("give", "receive"),
    "review_flag": ("wrong", "unsure"),
}


def _pandas() -> Any:
    try:
        import pandas
    except ImportError:  # pragma: no cover - the extra is installed in the test environment
        raise MissingExtraError("pandas", "pandas") from None
    return pandas


def _has_labels(folder: Path) -> bool:
    return (folder / LABELS_JSONL).is_file() or any(folder.glob(f"episode_*/{STREAMS_FILE}"))


def _dataset_names(folder: Path) -> dict[str, str]:
    """Output folder name -> dataset name, from a run's ``manifest.json`` (empty when there is none)."""
    try:
        manifest = json.loads((folder / MANIFEST_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    out: dict[str, str] = {}
    for entry in manifest.get("datasets", []) if isinstance(manifest, dict) else []:
        if isinstance(entry, dict) and isinstance(entry.get("out_dir"), str):
            name = entry.get("source") or entry.get("name")
            if isinstance(name, str):
                out[Path(entry["out_dir"]).name] = name
    return out


def _datasets(root: Path) -> list[tuple[str, Path]]:
    """``(dataset name, output folder)`` of a run folder: the folder itself, or each ``DIR/NAME/`` of a run over
    several datasets."""
    names = _dataset_names(root)
    if _has_labels(root):
        return [(names.get(root.name) or (next(iter(names.values())) if len(names) == 1 else root.name), root)]
    subs = sorted(p for p in root.iterdir() if p.is_dir() and _has_labels(p))
    return [(names.get(p.name) or _dataset_names(p).get(p.name) or p.name, p) for p in subs]


def _rows(folder: Path) -> Iterator[dict[str, Any]]:
    """The table rows of one dataset folder: ``labels.jsonl`` when there is one, else every ``streams.json``."""
    jsonl = folder / LABELS_JSONL
    if jsonl.is_file():
        fps_of: dict[int, float | None] = {}
        with jsonl.open(encoding="utf-8") as fh:
            for n, line in enumerate(fh, start=1):
                if not line.strip():
                    continue
                try:
                    row = json.loads(line)
                except ValueError as exc:
                    raise PhaselabelError(f"{jsonl}: line {n} is not JSON ({exc})") from None
                if row.get("fps") is None:  # tables written before they had an fps column
                    index = int(row["episode_index"])
                    if index not in fps_of:
                        doc = episode_dir(folder, index) / STREAMS_FILE
                        fps_of[index] = read_streams(doc).model_dump().get("fps") if doc.is_file() else None
                    row["fps"] = fps_of[index]
                yield row
        return
    for path in sorted(folder.glob(f"episode_*/{STREAMS_FILE}")):
        yield from table_rows([read_streams(path)])


def read_labels(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Every label row of a labels folder as a DataFrame, one row per stream row of every episode.

    Reads ``labels.jsonl`` when the folder has one, else every ``episode_*/streams.json``; a folder of a run
    over several datasets (``DIR/NAME/``) gives the rows of each. Columns and dtypes: :data:`FRAME_DTYPES`
    (``dataset`` from the run's ``manifest.json``, else the folder name; ``duration_s = end_s - start_s``), then
    any further key a row has, as ``object``.

    Args:
        path: the ``--out`` folder of ``label`` (or of ``import labelstudio``).

    Returns:
        The DataFrame, rows in table order (dataset, episode, stream, time), index ``0..n-1``.

    Raises:
        MissingExtraError: pandas is not installed.
        PhaselabelError: the folder does not exist or holds no labels; a file cannot be read.
    """
    pd = _pandas()
    root = Path(path)
    if not root.is_dir():
        raise PhaselabelError(f"labels folder {root} does not exist (give the --out folder of label)")
    datasets = _datasets(root)
    if not datasets:
        raise PhaselabelError(f"{root} holds no labels ({LABELS_JSONL} or episode_*/{STREAMS_FILE}); run label first")
    records: list[dict[str, Any]] = []
    for name, folder in datasets:
        for row in _rows(folder):
            row["dataset"] = name
            records.append(row)
    columns = list(FRAME_DTYPES) + [k for k in dict.fromkeys(k for r in records for k in r) if k not in FRAME_DTYPES]
    data: dict[str, list[Any]] = {c: [r.get(c) for r in records] for c in columns}
    data["duration_s"] = [
        None if s is None or e is None else float(e) - float(s)
        for s, e in zip(data["start_s"], data["end_s"], strict=True)
    ]
    frame = pd.DataFrame({c: pd.Series(v, dtype="object") for c, v in data.items()}, columns=columns)
    for column, dtype in FRAME_DTYPES.items():
        values = frame[column]
        if dtype == "category":
            seen = [v for v in dict.fromkeys(values) if v is not None]
            first = list(_FIRST_CATEGORIES.get(column, ()))
            if column == "dataset":
                first = [n for n, _ in datasets]
            frame[column] = pd.Categorical(values, categories=first + [v for v in seen if v not in first])
        elif dtype == "object":
            continue
        elif dtype == "float64":
            frame[column] = pd.to_numeric(values, errors="coerce").astype("float64")
        else:
            frame[column] = values.astype(dtype)
    return frame
