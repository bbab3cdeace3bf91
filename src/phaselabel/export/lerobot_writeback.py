"""Write stream rows back into a copy of a LeRobot dataset as per-frame subtask annotations.

What the official ``lerobot`` package does with such a copy (checked by running
``tests/export/test_lerobot_writeback.py``'s ``lerobot``-marked tests against ``lerobot==0.4.4``, the
newest release on PyPI in December 2026, with torch 2.10.0, and by reading its installed source):

* ``lerobot.datasets.lerobot_dataset.LeRobotDataset(repo_id, root=copy)`` loads a v3.0 copy offline
  (``HF_HUB_OFFLINE=1``; ``repo_id`` is then only a name). It falls back to the Hub — and so fails
  offline — when ``meta/info.json``, ``meta/tasks.parquet`` or ``meta/episodes/*/*.parquet`` is missing,
  when ``data/*/*.parquet`` is empty, or when the data's ``episode_index`` values are not
  ``0 … total_episodes - 1``. Its features come from ``meta/info.json`` (a ``[1]``-shaped feature is a
  scalar ``datasets.Value``; a ``string`` one reaches the sample as a Python ``str``).
* Subtasks (``lerobot/datasets/utils.py`` ``DEFAULT_SUBTASKS_PATH``, ``load_subtasks``;
  ``LeRobotDataset.__getitem__``): ``meta/subtasks.parquet`` is read with ``pandas.read_parquet``
  into ``dataset.meta.subtasks`` (the text is the frame's index); when ``"subtask_index"`` is a feature,
  each sample gets ``item["subtask"] = meta.subtasks.iloc[item["subtask_index"]].name`` — a
  *positional* lookup, so row ``i`` of the table must be subtask ``i`` (the ``subtask_index`` column is
  not consulted). Nothing else in ``lerobot.datasets`` reads subtasks; ``stats.json`` needs no entry for
  the new columns (policies take only ``observation.*`` / ``action*`` features).
* Per-episode subtask lists: the only ones any lerobot code reads are SARM's
  (``lerobot/data_processing/sarm_annotations/subtask_annotation.py``,
  ``lerobot/policies/sarm/processor_sarm.py``): ``meta/episodes`` columns
  ``{sparse,dense}_subtask_names``, ``…_subtask_start_times`` / ``…_end_times`` (seconds) and
  ``…_subtask_start_frames`` / ``…_end_frames``, one sequence of stages per episode, together with
  ``meta/temporal_proportions_{sparse,dense}.json``. That is a reward-model training format, not written
  here. The ``subtasks/<stream>…`` columns below are this module's own: ``LeRobotDataset`` keeps them in
  ``dataset.meta.episodes`` untouched.
* v2.x: ``lerobot`` 0.4 refuses any v2.1 dataset (``BackwardCompatibilityError``) and points to
  ``python -m lerobot.datasets.v30.convert_dataset_v21_to_v30``; ``lerobot`` 0.3.x (the v2.1 releases)
  has no subtask concept at all. That converter (``convert_dataset(name, root=parent,
  push_to_hub=False)`` works offline) keeps every data column and the extra ``meta/episodes.jsonl``
  keys but rebuilds ``meta/`` from scratch, so ``meta/subtasks.*`` is left behind in the
  ``<name>_old`` folder: copy its ``meta/subtasks.parquet`` into the converted dataset and
  ``item["subtask"]`` is back.
* Newer lerobot main (commit 000c716dee659050ca18aac456316325302d937c) moved on to
  ``language_persistent`` / ``language_events`` columns (LeRobot "v3.1", ``lerobot-annotate``); that
  format is not released and is not written here.

What :func:`write_back` writes, in a copy (the original is never modified; videos are hard-linked
or copied untouched):

* ``meta/subtasks.parquet`` (``subtask_index`` int64 and the text as the pandas index, as LeRobot
  writes ``tasks.parquet``; row ``i`` is subtask ``i``). v2.x copies also get ``meta/subtasks.jsonl``
  (``{"subtask_index", "subtask"}`` lines, as ``tasks.jsonl``) and keep the parquet for after the
  official conversion to v3.0. The table holds every per-stream label and every combined label.
* In every data parquet file, keeping all columns, row order and schema metadata (the
  ``huggingface`` features entry is extended with the new columns):

  - ``subtask_index`` int64 — LeRobot's own column: the combined label of the frame,
    ``"base: <label> | left: <label> | right: <label>"`` over the streams that have a row there
    (``""`` when none has; that text is in the table too), so the official loader gives a
    ``subtask`` for every frame;
  - ``annotation.base``, ``annotation.left``, ``annotation.right`` string — the stream's row label
    ``"kind: verb (object)"`` (``"kind: verb"`` without an object, ``"kind"`` without a verb), or
    ``""`` where the stream has no row;
  - ``subtask_index.base``, ``subtask_index.left``, ``subtask_index.right`` int64 — the label's
    index in the subtask table, ``-1`` where the stream has no row.

* ``meta/info.json`` features gain those columns (``string`` / ``int64``, shape ``[1]``, names
  ``null``, as LeRobot declares string and index features).
* Per-episode lists: v3.0 ``meta/episodes/*/*.parquet`` gain list columns
  ``subtasks/<stream>`` (labels), ``subtasks/<stream>/from_frame`` and ``subtasks/<stream>/to_frame``
  (half-open, episode frame numbers); v2.x ``meta/episodes.jsonl`` lines gain the same keys.

Not updated: ``meta/stats.json``, ``meta/episodes_stats.jsonl`` and the ``stats/*`` episode columns
have no entries for the new integer columns (LeRobot computes them when it records a dataset).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa  # type: ignore[import-untyped, unused-ignore]
import pyarrow.parquet as pq  # type: ignore[import-untyped, unused-ignore]
from numpy.typing import NDArray

from phaselabel.aggregate.rows import STREAMS, Stream, StreamRow
from phaselabel.datasets.lerobot import LeRobotDataset, open_lerobot
from phaselabel.datasets.lerobot_meta import (
    INFO_PATH,
    SUBTASKS_PATH,
    V2_EPISODES_PATH,
    V2_SUBTASKS_PATH,
    jsonl_rows,
    read_info,
    text_index_table,
    v3_episode_files,
    write_json,
    write_jsonl,
    write_parquet,
)
from phaselabel.errors import DatasetError

__all__ = [
    "ANNOTATION_COLUMNS",
    "INDEX_COLUMNS",
    "SUBTASK_INDEX",
    "combined_label",
    "row_label",
    "write_back",
]

#: LeRobot's per-frame subtask column (into ``meta/subtasks``).
SUBTASK_INDEX = "subtask_index"
#: Per-stream label columns.
ANNOTATION_COLUMNS: dict[Stream, str] = {s: f"annotation.{s}" for s in STREAMS}
#: Per-stream index columns (into ``meta/subtasks``; -1: no row).
INDEX_COLUMNS: dict[Stream, str] = {s: f"subtask_index.{s}" for s in STREAMS}


def row_label(row: StreamRow) -> str:
    """The text of one row: ``"kind: verb (object)"`` (parts that are missing are left out)."""
    text = f"{row.kind}: {row.verb}" if row.verb else row.kind
    return f"{text} ({row.object})" if row.object else text


def combined_label(labels: Mapping[str, str]) -> str:
    """The frame's combined text: ``"base: … | left: … | right: …"`` over the non-empty labels."""
    return " | ".join(f"{s}: {labels[s]}" for s in STREAMS if labels.get(s))


def _checked_rows(
    ds: LeRobotDataset, streams_by_episode: Mapping[int, Mapping[str, Sequence[StreamRow]]]
) -> dict[int, dict[Stream, list[StreamRow]]]:
    out: dict[int, dict[Stream, list[StreamRow]]] = {}
    for episode, streams in streams_by_episode.items():
        entry = ds.entry(episode)  # raises DatasetError for an unknown episode
        per: dict[Stream, list[StreamRow]] = {}
        for stream, rows in streams.items():
            if stream not in STREAMS:
                raise ValueError(f"episode {episode}: unknown stream {stream!r}; expected one of {', '.join(STREAMS)}")
            ordered = sorted(rows, key=lambda r: (r.start_frame, r.end_frame))
            previous_end = 0
            for row in ordered:
                if row.stream != stream:
                    raise ValueError(f"episode {episode}: a {row.stream!r} row is listed under stream {stream!r}")
                if not 0 <= row.start_frame < row.end_frame:
                    raise ValueError(
                        f"episode {episode}, {stream}: bad frame range [{row.start_frame}, {row.end_frame})"
                    )
                if entry.length is not None and row.end_frame > entry.length:
                    raise ValueError(
                        f"episode {episode}, {stream}: row [{row.start_frame}, {row.end_frame}) ends after the "
                        f"episode's {entry.length} frames"
                    )
                if row.start_frame < previous_end:
                    raise ValueError(f"episode {episode}, {stream}: rows overlap at frame {row.start_frame}")
                previous_end = row.end_frame
            per[stream] = ordered
        out[episode] = per
    return out


class _Labels:
    """Per-episode, per-frame labels and the subtask table they index."""

    def __init__(self) -> None:
        self.texts: dict[str, int] = {}

    def index(self, text: str) -> int:
        return self.texts.setdefault(text, len(self.texts))


def _episode_columns(
    rows: Mapping[Stream, Sequence[StreamRow]], frames: NDArray[np.int64], labels: _Labels
) -> tuple[dict[Stream, list[str]], dict[Stream, list[int]], list[int]]:
    """Label and index columns of one episode's rows (``frames``: each row's episode frame number)."""
    n = len(frames)
    text: dict[Stream, list[str]] = {}
    index: dict[Stream, list[int]] = {}
    for stream in STREAMS:
        values = np.full(n, "", dtype=object)
        ids = np.full(n, -1, dtype=np.int64)
        for row in rows.get(stream, ()):
            label = row_label(row)
            sel = (frames >= row.start_frame) & (frames < row.end_frame)
            values[sel] = label
            ids[sel] = labels.index(label)
        text[stream] = [str(v) for v in values]
        index[stream] = [int(v) for v in ids]
    combined = [labels.index(combined_label({s: text[s][i] for s in STREAMS})) for i in range(n)]
    return text, index, combined


def _hf_metadata(metadata: Mapping[bytes, bytes] | None, new: Mapping[str, str]) -> dict[bytes, bytes]:
    """The schema metadata with the new columns added to the ``huggingface`` features entry, if any."""
    out = dict(metadata or {})
    raw = out.get(b"huggingface")
    if raw is None:
        return out
    try:
        hf = json.loads(raw)
        features = hf["info"]["features"]
    except (ValueError, KeyError, TypeError):
        return out
    if isinstance(features, dict):
        for name, dtype in new.items():
            features[name] = {"dtype": dtype, "_type": "Value"}
        out[b"huggingface"] = json.dumps(hf).encode()
    return out


def _new_columns() -> dict[str, str]:
    cols = {SUBTASK_INDEX: "int64"}
    for s in STREAMS:
        cols[ANNOTATION_COLUMNS[s]] = "string"
    for s in STREAMS:
        cols[INDEX_COLUMNS[s]] = "int64"
    return cols


def _annotate_data_file(
    ds: LeRobotDataset,
    path: Path,
    rel: str,
    episodes: Sequence[int],
    rows: Mapping[int, Mapping[Stream, Sequence[StreamRow]]],
    labels: _Labels,
) -> None:
    table = pq.read_table(path)
    names = table.column_names
    for col in _new_columns():
        if col in names:
            raise DatasetError(f"{rel} already has a {col!r} column", dataset=ds.name, field=col)
    n = table.num_rows
    if "episode_index" in names:
        eps = np.asarray(table["episode_index"].to_numpy(), dtype=np.int64).reshape(n)
    elif len(episodes) == 1:
        eps = np.full(n, episodes[0], dtype=np.int64)
    else:
        raise DatasetError(f"{rel} packs several episodes but has no episode_index column", dataset=ds.name)
    text = {s: np.full(n, "", dtype=object) for s in STREAMS}
    index = {s: np.full(n, -1, dtype=np.int64) for s in STREAMS}
    combined = np.zeros(n, dtype=np.int64)
    has_frame = "frame_index" in names
    frame_col = np.asarray(table["frame_index"].to_numpy(), dtype=np.int64).reshape(n) if has_frame else None
    for episode in sorted({int(e) for e in eps}):
        where = np.flatnonzero(eps == episode)
        frames = frame_col[where] if frame_col is not None else np.arange(len(where), dtype=np.int64)
        ep_rows = rows.get(episode, {})
        last = max((r.end_frame for rs in ep_rows.values() for r in rs), default=0)
        if last > (int(frames.max()) + 1 if len(frames) else 0):
            raise DatasetError(
                f"rows reach frame {last} but {rel} has {len(frames)} frames of this episode",
                dataset=ds.name,
                episode=episode,
                field=rel,
            )
        t, i, c = _episode_columns(ep_rows, frames, labels)
        for s in STREAMS:
            text[s][where] = t[s]
            index[s][where] = i[s]
        combined[where] = c
    new = _new_columns()
    out = table.append_column(SUBTASK_INDEX, pa.array(combined, type=pa.int64()))
    for s in STREAMS:
        out = out.append_column(ANNOTATION_COLUMNS[s], pa.array(list(text[s]), type=pa.string()))
    for s in STREAMS:
        out = out.append_column(INDEX_COLUMNS[s], pa.array(index[s], type=pa.int64()))
    out = out.replace_schema_metadata(_hf_metadata(table.schema.metadata, new))
    write_parquet(path, out)


def _episode_lists(rows: Mapping[Stream, Sequence[StreamRow]]) -> dict[str, list[Any]]:
    out: dict[str, list[Any]] = {}
    for s in STREAMS:
        rs = rows.get(s, ())
        out[f"subtasks/{s}"] = [row_label(r) for r in rs]
        out[f"subtasks/{s}/from_frame"] = [r.start_frame for r in rs]
        out[f"subtasks/{s}/to_frame"] = [r.end_frame for r in rs]
    return out


def _subtasks_table(texts: Sequence[str]) -> pa.Table:
    """``meta/subtasks.parquet`` as pandas writes a frame indexed by the text (like ``tasks.parquet``)."""
    return text_index_table(dict(enumerate(texts)), SUBTASK_INDEX)


def _write_episode_meta(
    ds: LeRobotDataset, root: Path, rows: Mapping[int, Mapping[Stream, Sequence[StreamRow]]]
) -> None:
    if ds.version == "v3.0":
        for f in v3_episode_files(root):
            table = pq.read_table(f)
            eps = [int(e) for e in table["episode_index"].to_pylist()]
            lists = [_episode_lists(rows.get(e, {})) for e in eps]
            out = table
            for key in _episode_lists({}):
                if key in table.column_names:
                    raise DatasetError(f"meta/episodes already has a {key!r} column", dataset=ds.name, field=key)
                typ = pa.list_(pa.int64()) if key.endswith("_frame") else pa.list_(pa.string())
                out = out.append_column(key, pa.array([item[key] for item in lists], type=typ))
            out = out.replace_schema_metadata(table.schema.metadata)
            write_parquet(f, out)
        return
    path = root / V2_EPISODES_PATH
    episodes = []
    for _, obj in jsonl_rows(path, V2_EPISODES_PATH, ds.name):
        obj.update(_episode_lists(rows.get(int(obj["episode_index"]), {})))
        episodes.append(obj)
    write_jsonl(path, episodes)


def _copy_tree(src: Path, dst: Path) -> None:
    """Copy ``src`` to ``dst``: files under ``videos/`` hard-linked where possible, the rest copied."""

    def copy(a: str, b: str) -> object:
        if Path(a).relative_to(src).parts[:1] == ("videos",):
            try:
                os.link(a, b)
                return b
            except OSError:
                pass
        return shutil.copy2(a, b)

    shutil.copytree(src, dst, copy_function=copy)


def write_back(
    dataset_root: Path,
    dest: Path,
    streams_by_episode: Mapping[int, Mapping[str, Sequence[StreamRow]]],
    *,
    overwrite: bool = False,
    profile: str | None = "galaxea",
) -> Path:
    """Write a copy of a LeRobot dataset (v2.x or v3.0) with the stream rows as per-frame subtask annotations.

    The layout written is described in the module docstring. Episodes missing from
    ``streams_by_episode`` (or streams missing from an episode) get empty labels and index -1; every
    frame still gets a valid ``subtask_index``.

    Args:
        dataset_root: the LeRobot dataset folder (read only).
        dest: the folder to create.
        streams_by_episode: per episode index, per stream (``base``, ``left``, ``right``), its rows
            (half-open episode frame ranges; within a stream they must not overlap).
        overwrite: replace ``dest`` when it exists.
        profile: the :func:`~phaselabel.datasets.lerobot.open_lerobot` profile used to locate files.

    Returns:
        ``dest``.

    Raises:
        FileExistsError: ``dest`` exists and ``overwrite`` is false.
        DatasetError: the dataset cannot be opened, an episode is unknown, ``dest`` is or overlaps the
            dataset folder, or the data already holds one of the new columns.
        ValueError: a stream name, a row's stream or frame range is wrong, or rows overlap.
    """
    root = Path(dataset_root)
    dest = Path(dest)
    ds = open_lerobot(root, profile=profile)
    src_abs, dst_abs = root.resolve(), dest.resolve()
    if dst_abs == src_abs or dst_abs.is_relative_to(src_abs) or src_abs.is_relative_to(dst_abs):
        raise DatasetError(f"destination {dest} is or overlaps the dataset folder", dataset=ds.name)
    if dest.exists() and not overwrite:
        raise FileExistsError(f"{dest} exists; pass overwrite=True to replace it")
    rows = _checked_rows(ds, streams_by_episode)
    files: dict[Path, list[int]] = {}
    for episode in ds.indices():
        path = ds.data_path(episode)
        if not path.is_file():
            raise DatasetError(f"data file {path} is missing", dataset=ds.name, episode=episode)
        files.setdefault(path.resolve(), []).append(episode)

    dest.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", dir=dest.parent))
    try:
        copy = work / "dataset"
        _copy_tree(root, copy)
        labels = _Labels()
        for path, episodes in sorted(files.items()):
            rel = path.relative_to(src_abs)
            _annotate_data_file(ds, copy / rel, rel.as_posix(), episodes, rows, labels)
        texts = list(labels.texts)
        # lerobot looks a subtask up by position (``meta.subtasks.iloc[subtask_index]``): row i is subtask i.
        write_parquet(copy / SUBTASKS_PATH, _subtasks_table(texts))
        if ds.version != "v3.0":
            write_jsonl(copy / V2_SUBTASKS_PATH, ({SUBTASK_INDEX: i, "subtask": t} for i, t in enumerate(texts)))
        info = read_info(copy, ds.name)
        features = info.setdefault("features", {})
        for name, dtype in _new_columns().items():
            features[name] = {"dtype": dtype, "shape": [1], "names": None}
        write_json(copy / INFO_PATH, info)
        _write_episode_meta(ds, copy, rows)
        if dest.exists():
            if dest.is_dir() and not dest.is_symlink():
                shutil.rmtree(dest)
            else:
                dest.unlink()
        os.replace(copy, dest)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return dest
