"""LeRobot dataset metadata (v2.0/v2.1 and v3.0): the files under ``meta/`` and the path templates.

The reader (:mod:`phaselabel.datasets.lerobot`), the write-back (:mod:`phaselabel.export.lerobot_writeback`)
and the test-data writers (:mod:`phaselabel.testing.lerobot_writer`) share what is here, so that each file
name and path template is written down once:

* ``meta/info.json``: ``codebase_version``, ``fps``, ``chunks_size``, ``features`` and the ``data_path`` /
  ``video_path`` templates (:func:`read_info`);
* the episode list: v2.x ``meta/episodes.jsonl`` (``episode_index``, ``tasks``, ``length``), v3.0
  ``meta/episodes/chunk-*/file-*.parquet`` rows that also give each episode's data file, global row range
  ``dataset_from_index`` … ``dataset_to_index`` (end exclusive) and per camera its mp4 and time window
  (:func:`read_episodes`);
* the task table: v2.x ``meta/tasks.jsonl`` (``task_index``, ``task``), v3.0 ``meta/tasks.parquet`` with the
  task text as its (pandas) index (:func:`read_tasks`, :func:`text_index_table`);
* statistics: ``meta/stats.json``, or per episode ``meta/episodes_stats.jsonl`` (:func:`read_stats`);
* the default path templates LeRobot writes (:data:`V2_DATA_PATH`, :data:`V3_DATA_PATH`, …), with
  ``episode_chunk = episode_index // chunks_size`` (:data:`DEFAULT_CHUNKS_SIZE`).

Metadata files are written as LeRobot writes them: JSON indented by 4 (:func:`write_json`), JSON Lines
(:func:`write_jsonl`), parquet (:func:`write_parquet`); each atomically (a temporary file, then a rename).
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa  # type: ignore[import-untyped, unused-ignore]
import pyarrow.parquet as pq  # type: ignore[import-untyped, unused-ignore]
from numpy.typing import NDArray

from phaselabel._shared.atomic import atomic_write_text
from phaselabel.errors import DatasetError

__all__ = [
    "DEFAULT_CHUNKS_SIZE",
    "INFO_PATH",
    "STATS_PATH",
    "SUBTASKS_PATH",
    "V2_DATA_PATH",
    "V2_EPISODES_PATH",
    "V2_EPISODES_STATS_PATH",
    "V2_SUBTASKS_PATH",
    "V2_TASKS_PATH",
    "V2_VIDEO_PATH",
    "V3_DATA_PATH",
    "V3_EPISODES_DIR",
    "V3_EPISODES_PATH",
    "V3_TASKS_PATH",
    "V3_VIDEO_PATH",
    "EpisodeEntry",
    "LazyStats",
    "VideoLocation",
    "int_or_none",
    "jsonl_rows",
    "near_path",
    "read_episodes",
    "read_info",
    "read_stats",
    "read_tasks",
    "text_index_table",
    "v3_episode_files",
    "write_json",
    "write_jsonl",
    "write_parquet",
]

log = logging.getLogger(__name__)

INFO_PATH = "meta/info.json"
"""The dataset description, relative to the dataset root."""
STATS_PATH = "meta/stats.json"
"""Per-feature dataset statistics (v3.0; some v2.x datasets have it too)."""
V2_EPISODES_PATH = "meta/episodes.jsonl"
"""v2.x episode list, one JSON object per line."""
V2_TASKS_PATH = "meta/tasks.jsonl"
"""v2.x task table, one ``{"task_index", "task"}`` per line."""
V2_EPISODES_STATS_PATH = "meta/episodes_stats.jsonl"
"""v2.1 per-episode statistics, one ``{"episode_index", "stats"}`` per line."""
V3_TASKS_PATH = "meta/tasks.parquet"
"""v3.0 task table: ``task_index`` with the task text as the pandas index."""
V3_EPISODES_DIR = "meta/episodes"
"""v3.0 folder of the episode metadata parquet files."""
V3_EPISODES_PATH = V3_EPISODES_DIR + "/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
"""v3.0 episode metadata file template."""
SUBTASKS_PATH = "meta/subtasks.parquet"
"""Subtask table, indexed by ``subtask_index`` (lerobot's ``DEFAULT_SUBTASKS_PATH``)."""
V2_SUBTASKS_PATH = "meta/subtasks.jsonl"
"""The subtask table as v2.x JSON Lines, one ``{"subtask_index", "subtask"}`` per line."""
V2_DATA_PATH = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
"""v2.x data file template: one parquet file per episode."""
V2_VIDEO_PATH = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
"""v2.x video file template: one mp4 per camera per episode."""
V3_DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
"""v3.0 data file template: many episodes per parquet file."""
V3_VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
"""v3.0 video file template: many episodes per mp4, one after the other."""
DEFAULT_CHUNKS_SIZE = 1000
"""LeRobot's default ``chunks_size``: episodes per chunk folder (v2.x), files per chunk folder (v3.0)."""


@dataclass(frozen=True, kw_only=True)
class VideoLocation:
    """Where one camera's frames of one episode are (v3.0 episode metadata).

    Attributes:
        chunk_index, file_index: the mp4 file (``video_path`` template fields).
        from_s: time of the episode's first frame in that mp4, seconds.
        to_s: time of the episode's end in that mp4, seconds (``None`` if not recorded).
    """

    chunk_index: int
    file_index: int
    from_s: float = 0.0
    to_s: float | None = None


@dataclass(frozen=True, kw_only=True)
class EpisodeEntry:
    """One episode as listed in the dataset metadata.

    Attributes:
        index: ``episode_index``.
        length: number of frames, if listed.
        tasks: task texts of the episode.
        data_chunk, data_file: v3.0 data file indices.
        from_index, to_index: v3.0 global row range ``[from, to)``.
        videos: v3.0 per camera key, where its frames are.
    """

    index: int
    length: int | None = None
    tasks: tuple[str, ...] = ()
    data_chunk: int | None = None
    data_file: int | None = None
    from_index: int | None = None
    to_index: int | None = None
    videos: Mapping[str, VideoLocation] = field(default_factory=dict)


# ---------------------------------------------------------------------- statistics
class LazyStats(Mapping[str, Any]):
    """``meta/stats.json`` (or the min/max over ``episodes_stats.jsonl``), read on first access."""

    def __init__(self, root: Path) -> None:
        self._root = root
        self._data: dict[str, Any] | None = None

    def _load(self) -> dict[str, Any]:
        if self._data is None:
            self._data = read_stats(self._root)
        return self._data

    def __getitem__(self, key: str) -> Any:
        return self._load()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._load())

    def __len__(self) -> int:
        return len(self._load())


def read_stats(root: Path) -> dict[str, Any]:
    """Per-feature statistics: ``meta/stats.json``, else the min/max over ``meta/episodes_stats.jsonl``, else ``{}``.

    An unreadable file is logged and treated as absent (the statistics only inform guesses).
    """
    path = root / STATS_PATH
    if path.is_file():
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            return data if isinstance(data, dict) else {}
        except (OSError, json.JSONDecodeError) as exc:
            log.warning("%s: cannot read %s (%s); guessing without statistics", root.name, STATS_PATH, exc)
            return {}
    path = root / V2_EPISODES_STATS_PATH
    if not path.is_file():
        return {}
    lo: dict[str, NDArray[np.float64]] = {}
    hi: dict[str, NDArray[np.float64]] = {}
    try:
        with path.open(encoding="utf-8") as fh:
            for line in fh:
                if not line.strip():
                    continue
                stats = json.loads(line).get("stats") or {}
                for key, s in stats.items():
                    if not isinstance(s, dict) or "min" not in s or "max" not in s:
                        continue
                    try:
                        mn = np.asarray(s["min"], dtype=np.float64).reshape(-1)
                        mx = np.asarray(s["max"], dtype=np.float64).reshape(-1)
                    except (TypeError, ValueError):
                        continue
                    if key in lo and lo[key].shape == mn.shape:
                        lo[key] = np.minimum(lo[key], mn)
                        hi[key] = np.maximum(hi[key], mx)
                    elif key not in lo:
                        lo[key], hi[key] = mn, mx
    except (OSError, json.JSONDecodeError) as exc:
        log.warning("%s: cannot read %s (%s); guessing without statistics", root.name, V2_EPISODES_STATS_PATH, exc)
        return {}
    return {k: {"min": lo[k].tolist(), "max": hi[k].tolist()} for k in lo}


# ---------------------------------------------------------------------- paths
def _near_name(found: str, wanted: str) -> bool:
    """Whether folder ``found`` is a near name of ``wanted``: other case, ``-`` for ``_``, a plural ``s`` more or less.

    Deliberately no edit distance: ``chunk-001`` is near ``chunk-000`` by any distance, and another chunk is
    another episode's data.
    """

    def norm(s: str) -> str:
        return s.lower().replace("-", "_")

    a, b = norm(found), norm(wanted)
    return found != wanted and (a == b or a + "s" == b or a == b + "s")


def near_path(root: Path, relative: str) -> tuple[Path, list[tuple[str, str]]] | None:
    """An existing file at ``relative`` below ``root`` where folders on the way are named slightly differently.

    Published datasets sometimes keep their videos under ``video/`` while ``info.json`` says ``videos/``, or
    change a folder's case. Each missing folder is replaced by the one sibling with a near name (other case,
    ``-``/``_``, a plural ``s`` more or less); the file name itself must match exactly.

    Returns:
        The file found and the ``(folder named, folder found)`` substitutions (paths relative to ``root``,
        POSIX style), or ``None`` when there is no such file or a folder has no single near-named sibling.
    """
    parts = Path(relative).parts
    here = root
    fixes: list[tuple[str, str]] = []
    for i, part in enumerate(parts):
        nxt = here / part
        last = i == len(parts) - 1
        if nxt.is_file() if last else nxt.is_dir():
            here = nxt
            continue
        if last or not here.is_dir():
            return None
        try:
            siblings = [c for c in sorted(here.iterdir()) if c.is_dir() and _near_name(c.name, part)]
        except OSError:
            return None
        if len(siblings) != 1:
            return None
        fixes.append(((here / part).relative_to(root).as_posix(), siblings[0].relative_to(root).as_posix()))
        here = siblings[0]
    return here, fixes


# ---------------------------------------------------------------------- metadata readers
def read_info(root: Path, name: str) -> dict[str, Any]:
    """The parsed ``meta/info.json``.

    Raises:
        DatasetError: the file is missing, unreadable or not a JSON object.
    """
    path = root / INFO_PATH
    if not path.is_file():
        raise DatasetError(
            f"{INFO_PATH} not found in {root}: this is not a LeRobot dataset folder",
            dataset=name,
            field=INFO_PATH,
        )
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise DatasetError(f"cannot read {INFO_PATH}: {exc}", dataset=name, field=INFO_PATH) from None
    if not isinstance(info, dict):
        raise DatasetError(f"{INFO_PATH} must be a JSON object", dataset=name, field=INFO_PATH)
    return info


def int_or_none(value: object) -> int | None:
    """A metadata value as an integer, or ``None`` when it is missing, a boolean or not a number."""
    if value is None or isinstance(value, bool):
        return None
    try:
        return int(value)  # type: ignore[call-overload, no-any-return]
    except (TypeError, ValueError):
        return None


def _tasks_of(value: object) -> tuple[str, ...]:
    if isinstance(value, str):
        return (value,)
    if isinstance(value, (list, tuple)):
        return tuple(str(v) for v in value if v is not None)
    return ()


def jsonl_rows(path: Path, rel: str, name: str) -> Iterator[tuple[int, dict[str, Any]]]:
    """``(line number, object)`` of every non-blank line of a JSON Lines metadata file.

    Raises:
        DatasetError: the file cannot be read, or a line is not a JSON object (naming the line).
    """
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise DatasetError(f"cannot read {rel}: {exc}", dataset=name, field=rel) from None
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as exc:
            raise DatasetError(f"line {number} of {rel} is not valid JSON: {exc}", dataset=name, field=rel) from None
        if not isinstance(row, dict):
            raise DatasetError(f"line {number} of {rel} is not a JSON object", dataset=name, field=rel)
        yield number, row


def _read_v2_episodes(root: Path, name: str) -> dict[int, EpisodeEntry]:
    path = root / V2_EPISODES_PATH
    if not path.is_file():
        raise DatasetError(
            f"{V2_EPISODES_PATH} not found: cannot list the episodes", dataset=name, field=V2_EPISODES_PATH
        )
    entries: dict[int, EpisodeEntry] = {}
    for number, row in jsonl_rows(path, V2_EPISODES_PATH, name):
        index = int_or_none(row.get("episode_index"))
        if index is None:
            raise DatasetError(
                f"line {number} of {V2_EPISODES_PATH} has no integer episode_index",
                dataset=name,
                field=V2_EPISODES_PATH,
            )
        entries[index] = EpisodeEntry(
            index=index, length=int_or_none(row.get("length")), tasks=_tasks_of(row.get("tasks"))
        )
    return entries


def _read_v3_episodes(root: Path, name: str) -> dict[int, EpisodeEntry]:
    files = v3_episode_files(root)
    if not files:
        raise DatasetError(
            "no meta/episodes/chunk-*/file-*.parquet files: cannot list the episodes",
            dataset=name,
            field=V3_EPISODES_DIR,
        )
    entries: dict[int, EpisodeEntry] = {}
    for f in files:
        rel = f.relative_to(root).as_posix()
        try:
            names = pq.read_schema(f).names
            wanted = [c for c in names if not c.startswith("stats/")]
            rows = pq.read_table(f, columns=wanted).to_pylist()
        except (pa.ArrowException, OSError) as exc:
            raise DatasetError(f"cannot read episode metadata {rel}: {exc}", dataset=name, field=rel) from None
        video_keys = sorted(
            {
                c.removeprefix("videos/").rsplit("/", 1)[0]
                for c in wanted
                if c.startswith("videos/") and c.count("/") >= 2
            }
        )
        for row in rows:
            index = int_or_none(row.get("episode_index"))
            if index is None:
                raise DatasetError(f"{rel}: a row has no integer episode_index", dataset=name, field=rel)
            videos: dict[str, VideoLocation] = {}
            for key in video_keys:
                chunk = int_or_none(row.get(f"videos/{key}/chunk_index"))
                file = int_or_none(row.get(f"videos/{key}/file_index"))
                if chunk is None or file is None:
                    continue
                start = row.get(f"videos/{key}/from_timestamp")
                end = row.get(f"videos/{key}/to_timestamp")
                videos[key] = VideoLocation(
                    chunk_index=chunk,
                    file_index=file,
                    from_s=float(start) if start is not None else 0.0,
                    to_s=float(end) if end is not None else None,
                )
            entries[index] = EpisodeEntry(
                index=index,
                length=int_or_none(row.get("length")),
                tasks=_tasks_of(row.get("tasks")),
                data_chunk=int_or_none(row.get("data/chunk_index")),
                data_file=int_or_none(row.get("data/file_index")),
                from_index=int_or_none(row.get("dataset_from_index")),
                to_index=int_or_none(row.get("dataset_to_index")),
                videos=videos,
            )
    return entries


def read_tasks(root: Path, name: str, version: str) -> dict[int, str]:
    """``task_index`` -> task text, from ``meta/tasks.parquet`` (v3.0) or ``meta/tasks.jsonl`` (v2.x); ``{}`` if absent.

    Raises:
        DatasetError: the task table cannot be read or lacks its columns.
    """
    if version == "v3.0":
        path = root / V3_TASKS_PATH
        if not path.is_file():
            return {}
        try:
            table = pq.read_table(path)
        except (pa.ArrowException, OSError) as exc:
            raise DatasetError(f"cannot read {V3_TASKS_PATH}: {exc}", dataset=name, field=V3_TASKS_PATH) from None
        text_col = "task" if "task" in table.column_names else None
        meta = table.schema.metadata or {}
        if text_col is None and b"pandas" in meta:
            try:
                index_cols = json.loads(meta[b"pandas"]).get("index_columns") or []
            except json.JSONDecodeError:
                index_cols = []
            text_col = next((c for c in index_cols if isinstance(c, str) and c in table.column_names), None)
        if text_col is None:
            text_col = next((c for c in table.column_names if c != "task_index"), None)
        if text_col is None or "task_index" not in table.column_names:
            raise DatasetError(
                f"{V3_TASKS_PATH} needs a task_index column and the task text (its index)",
                dataset=name,
                field=V3_TASKS_PATH,
            )
        return {
            int(i): str(t)
            for i, t in zip(table["task_index"].to_pylist(), table[text_col].to_pylist(), strict=True)
            if i is not None
        }
    path = root / V2_TASKS_PATH
    if not path.is_file():
        return {}
    tasks: dict[int, str] = {}
    for number, row in jsonl_rows(path, V2_TASKS_PATH, name):
        try:
            tasks[int(row["task_index"])] = str(row["task"])
        except (KeyError, TypeError, ValueError) as exc:
            raise DatasetError(
                f"line {number} of {V2_TASKS_PATH} needs task_index and task ({exc})", dataset=name, field=V2_TASKS_PATH
            ) from None
    return tasks


def read_episodes(root: Path, name: str, version: str) -> dict[int, EpisodeEntry]:
    """The episode list by ``episode_index``: ``meta/episodes/*/*.parquet`` (v3.0) or ``meta/episodes.jsonl`` (v2.x).

    Raises:
        DatasetError: the episode list is missing or unreadable, or an entry has no integer ``episode_index``.
    """
    return _read_v3_episodes(root, name) if version == "v3.0" else _read_v2_episodes(root, name)


def v3_episode_files(root: Path) -> list[Path]:
    """The v3.0 episode metadata files (``meta/episodes/chunk-*/file-*.parquet``), in file order."""
    return sorted((root / V3_EPISODES_DIR).glob("*/*.parquet"))


# ---------------------------------------------------------------------- writing
def text_index_table(texts: Mapping[int, str], column: str) -> Any:
    """A table like LeRobot's ``meta/tasks.parquet``: an int64 ``column`` with the text as the pandas index.

    Args:
        texts: index value -> text, e.g. ``{0: "pick up the cup"}``.
        column: the index column's name (``task_index``, ``subtask_index``).

    Returns:
        A ``pyarrow.Table`` whose pandas metadata makes ``pandas.read_parquet`` give the text as the index.
    """
    pandas_meta = {
        "index_columns": ["__index_level_0__"],
        "column_indexes": [
            {
                "name": None,
                "field_name": None,
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": {"encoding": "UTF-8"},
            }
        ],
        "columns": [
            {"name": column, "field_name": column, "pandas_type": "int64", "numpy_type": "int64", "metadata": None},
            {
                "name": None,
                "field_name": "__index_level_0__",
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": None,
            },
        ],
        "attributes": {},
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.3.3",
    }
    schema = pa.schema(
        [pa.field(column, pa.int64()), pa.field("__index_level_0__", pa.string())],
        metadata={b"pandas": json.dumps(pandas_meta).encode()},
    )
    return pa.Table.from_arrays(
        [pa.array(list(texts), type=pa.int64()), pa.array(list(texts.values()), type=pa.string())], schema=schema
    )


def write_json(path: Path, obj: object) -> None:
    """Write ``obj`` as LeRobot writes its JSON metadata (indented by 4, UTF-8), atomically."""
    atomic_write_text(path, json.dumps(obj, indent=4, ensure_ascii=False) + "\n")


def write_jsonl(path: Path, rows: Iterable[Mapping[str, Any]]) -> None:
    """Write one JSON object per line (UTF-8), atomically."""
    atomic_write_text(path, "".join(json.dumps(r, ensure_ascii=False) + "\n" for r in rows))


def write_parquet(path: Path, *tables: pa.Table) -> None:
    """Write tables of one schema as one parquet file, in order, atomically (temporary file, then rename).

    Each table is written as ``pyarrow.parquet.write_table`` writes it, so one table gives the same file.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        with pq.ParquetWriter(tmp, tables[0].schema) as writer:
            for table in tables:
                writer.write_table(table)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
