"""Write stream rows back into a copy of a LeRobot dataset as per-frame subtask annotations.

What the official ``lerobot`` package does with such a copy (the ``lerobot``-marked tests of
``tests/export/test_lerobot_writeback.py`` run against ``lerobot==0.4.4`` in CI, ``.ci/run``):

* ``lerobot.datasets.lerobot_dataset.LeRobotDataset(repo_id, root=copy)`` loads a v3.0 copy offline
  (``HF_HUB_OFFLINE=1``; ``repo_id`` is then only a name). It falls back to the Hub — and so fails
  offline — when ``meta/info.json``, ``meta/tasks.parquet`` or ``meta/episodes/*/*.parquet`` is missing,
  when ``data/*/*.parquet`` is empty, or when the data's ``episode_index`` values are not
  ``0 … total_episodes - 1``. Its features come from ``meta/info.json`` (a ``[1]``-shaped feature is a
  scalar ``datasets.Value``; a ``string`` one reaches the sample as a Python ``str``).
* Subtasks (``lerobot/datasets/utils.py`` ``DEFAULT_SUBTASKS_PATH``, ``load_subtasks``;
  ``LeRobotDataset.__getitem__``): ``meta/subtasks.parquet`` is read with ``pandas.read_parquet``
  into ``dataset.meta.subtasks``, a frame indexed by the subtask text (index name ``subtask``, as the
  tools that write it do: ``pd.DataFrame({"subtask_index": …}, index=texts)``, ``index.name =
  "subtask"``). When ``"subtask_index"`` is a feature, each sample gets ``item["subtask"] =
  meta.subtasks.iloc[item["subtask_index"]].name`` — a *positional* lookup, so row ``i`` of the table
  must be subtask ``i``, and an index of -1 would silently give the last row: every frame gets a valid
  ``subtask_index``.
* Statistics: LeRobot computes ``min``, ``max``, ``mean``, ``std`` (population) and ``count`` for every
  non-string feature of each episode (``compute_episode_stats``; strings are skipped) and aggregates
  them over episodes (``aggregate_stats``: weighted mean, pooled variance); quantiles are optional
  there. The new integer columns get exactly these five, as one-element lists.
* v2.x: ``lerobot`` 0.4 refuses any v2.1 dataset (``BackwardCompatibilityError``) and points to
  ``lerobot.datasets.v30.convert_dataset_v21_to_v30``. That converter (``convert_dataset(name,
  root=parent, push_to_hub=False)`` works offline) keeps every data column and the extra
  ``meta/episodes.jsonl`` keys, turns ``meta/episodes_stats.jsonl`` into the ``stats/*`` episode columns
  and ``meta/stats.json``, but rebuilds ``meta/`` from scratch and leaves ``meta/subtasks*`` behind.
  :func:`write_back` with ``version="v3.0"`` runs it on the annotated v2.1 copy and puts the subtask
  tables back.
* Per-episode subtask lists: the only ones lerobot code reads are SARM's (``{sparse,dense}_subtask_*``
  columns with ``meta/temporal_proportions_*.json``), a reward-model training format not written here;
  the ``subtasks…`` episode columns below are this module's own, kept untouched in ``meta.episodes``.
  Newer lerobot main moved on to ``language_persistent`` / ``language_events`` columns ("v3.1"); that
  format is not released and is not written here.

What :func:`write_back` writes, in a copy (the original is never modified; videos are copied, or
hard-linked with ``link_videos=True``):

* ``subtask_index`` int64 in every data file — one natural-language sentence per frame for what the
  robot does then, made from the three streams by :func:`subtask_sentence` (``"Grasp the apple with the
  left hand while the right arm holds the cup"``, ``"Move forward 1.8 m"``, ``"Stay still"``; ``""``
  only for frames no stream has a row for); ``meta/subtasks.parquet`` holds one row per distinct
  sentence of the dataset (``subtask_index`` int64, the text as the index named ``subtask``).
* Per stream ``s`` (``base``, ``left``, ``right``): ``annotation.s`` string, the stream's row label
  ``"kind: verb (object)"`` (:func:`row_label`; ``""`` where the stream has no row), and
  ``subtask_index.s`` int64 into the stream's own table ``meta/subtasks.s.parquet`` (same layout;
  -1 where the stream has no row). v2.x copies also get each table as JSON Lines
  (``meta/subtasks.jsonl``, ``meta/subtasks.s.jsonl``: ``{"subtask_index", "subtask"}`` lines).
* ``meta/info.json`` features gain the seven columns (``string`` / ``int64``, shape ``[1]``, names
  ``null``); the data files keep every column, row order and schema metadata (the ``huggingface``
  features entry gains the new columns).
* Statistics of the four integer columns: ``meta/stats.json`` (when the dataset has one), per episode
  v3.0 ``stats/<column>/<stat>`` episode columns or v2.1 ``meta/episodes_stats.jsonl`` entries.
* Per-episode lists: ``subtasks`` (the sentences in order), ``subtasks/from_frame``,
  ``subtasks/to_frame`` (half-open episode frames), and per stream ``subtasks/s``, ``subtasks/s/from_frame``,
  ``subtasks/s/to_frame``: v3.0 ``meta/episodes/*/*.parquet`` list columns, v2.x ``meta/episodes.jsonl``
  keys.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import json
import logging
import os
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pyarrow as pa  # type: ignore[import-untyped, unused-ignore]
import pyarrow.parquet as pq  # type: ignore[import-untyped, unused-ignore]
from numpy.typing import NDArray

from phaselabel.aggregate.rows import STREAMS, Stream, StreamRow
from phaselabel.datasets.lerobot import LeRobotDataset, open_lerobot
from phaselabel.datasets.lerobot_meta import (
    INFO_PATH,
    STATS_PATH,
    V2_EPISODES_PATH,
    V2_EPISODES_STATS_PATH,
    jsonl_rows,
    read_info,
    v3_episode_files,
    write_json,
    write_jsonl,
    write_parquet,
)
from phaselabel.errors import ConfigError, DatasetError, PhaselabelError
from phaselabel.reason.schema import UNNAMED_OBJECT

__all__ = [
    "ANNOTATION_COLUMNS",
    "INDEX_COLUMNS",
    "SUBTASK_INDEX",
    "SUBTASK_TABLES",
    "DestinationError",
    "LeRobotMissingError",
    "check_destination",
    "episode_segments",
    "needs_conversion",
    "require_converter",
    "row_label",
    "subtask_sentence",
    "subtask_table",
    "write_back",
]

log = logging.getLogger(__name__)

#: LeRobot's per-frame subtask column (into ``meta/subtasks.parquet``).
SUBTASK_INDEX = "subtask_index"
#: Per-stream label columns.
ANNOTATION_COLUMNS: dict[Stream, str] = {s: f"annotation.{s}" for s in STREAMS}
#: Per-stream index columns (into ``meta/subtasks.<stream>.parquet``; -1: no row).
INDEX_COLUMNS: dict[Stream, str] = {s: f"subtask_index.{s}" for s in STREAMS}
#: The subtask tables: ``None`` is LeRobot's (the sentences), a stream its own labels.
SUBTASK_TABLES: dict[Stream | None, str] = {None: "meta/subtasks.parquet"} | {
    s: f"meta/subtasks.{s}.parquet" for s in STREAMS
}
#: The text column of the subtask tables (their pandas index) and of their JSON Lines form.
SUBTASK_TEXT = "subtask"
#: The statistics LeRobot computes for an integer column, in its order.
STAT_NAMES = ("min", "max", "mean", "std", "count")
#: The sentence of a frame on which no stream moves.
STILL = "Stay still"

Version = Literal["v2.1", "v3.0"]
_CONVERTER = "lerobot.datasets.v30.convert_dataset_v21_to_v30"


class DestinationError(PhaselabelError, FileExistsError):
    """The write-back destination exists and may not (or cannot safely) be replaced."""


class LeRobotMissingError(PhaselabelError, ImportError):
    """The official ``lerobot`` package, needed for a conversion, is not installed."""


# ---------------------------------------------------------------------------------------------- texts
def row_label(row: StreamRow) -> str:
    """The text of one row: ``"kind: verb (object)"`` (parts that are missing are left out)."""
    text = f"{row.kind}: {row.verb}" if row.verb else row.kind
    return f"{text} ({row.object})" if row.object else text


def _third_person(phrase: str) -> str:
    """``"hold the cup"`` -> ``"holds the cup"`` (the first word conjugated)."""
    first, _, rest = phrase.partition(" ")
    if first.endswith(("s", "sh", "ch", "x", "z")):
        first += "es"
    elif first.endswith("y") and first[-2:-1] not in ("a", "e", "i", "o", "u"):
        first = first[:-1] + "ies"
    else:
        first += "s"
    return f"{first} {rest}" if rest else first


def _the(obj: str | None) -> str:
    if obj is None or not obj.strip() or obj.strip() == UNNAMED_OBJECT:
        return "the object"
    text = obj.strip()
    return text if text.lower().startswith(("the ", "a ", "an ")) else f"the {text}"


@dataclass(frozen=True)
class _Clause:
    """One arm's action: ``action`` (base form) on ``obj``, and how the sentence names the limb."""

    action: str
    obj: str
    priority: int  # lower: more worth the main clause
    limb: str = "hand"  # "hand", "arm", or "" (the limb is the object: "retract the left arm")

    @property
    def verb(self) -> str:
        return f"{self.action} {self.obj}".strip()


# the main clause goes to the most telling action (a grasp over an approach over a hold)
_PRIORITY = {"grasp": 0, "release": 1, "tool-use": 2, "contact": 3, "approach": 4, "retract": 5, "hold": 6}
_HOLD = _PRIORITY["hold"]
_BASE_WORDS = ("forward", "backward", "back", "ahead", "left", "right", "sideways")
_CONTACT_VERBS = ("press", "push", "touch", "adjust", "wipe")


def _arm_clause(row: StreamRow) -> _Clause | None:
    verbs = {v.lower() for v in row.verbs}
    obj = _the(row.object)
    if row.kind == "approach":
        return _Clause("approach", obj, 4, "arm") if row.object else _Clause("reach out", "", 4, "arm")
    if row.kind == "grasp":
        return _Clause("pick up" if verbs & {"pick", "pick up"} else "grasp", obj, 0)
    if row.kind == "hold":
        return _Clause("carry" if verbs & {"carry", "transport", "lift"} else "hold", obj, _HOLD)
    if row.kind == "release":
        placed = verbs & {"place", "put", "put down", "set down", "lay down"}
        return _Clause("place" if placed else "release", obj, 1)
    if row.kind == "retract":
        return _Clause("retract", "", 5, "")
    if row.kind == "contact":
        verb = next((v.lower() for v in row.verbs if v.lower() in _CONTACT_VERBS), "touch")
        return _Clause(verb, obj, 3)
    if row.kind == "tool-use":
        return _Clause("use", obj if row.object else "the tool", 2)
    if row.kind == "idle":
        return None
    return _Clause(row.verb or row.kind, obj if row.object else "", 3)  # a class this table does not know


def _base_clause(row: StreamRow) -> str | None:
    if row.kind not in ("navigate", "turn"):
        return None
    verb = row.verb.strip()
    if not verb or verb.lower() in ("idle", "navigate", "turn"):
        direction = (row.direction or "").replace("_", " ")
        if row.kind == "turn":
            return direction if direction.startswith("turn") else "turn"
        return f"move {direction}".strip()
    if verb.split()[0].lower() in _BASE_WORDS:
        return f"move {verb}"
    return verb


def _capital(text: str) -> str:
    return text[:1].upper() + text[1:]


def subtask_sentence(rows: Mapping[str, StreamRow | None], *, name_sides: bool = True) -> str:
    """One sentence for what the robot does while the given rows hold.

    The most telling arm action is the main clause (a grasp before a release, a tool use, a
    contact, an approach, a retract, a hold); the base's motion leads when the arms only hold or
    rest; what the other streams do follows after "while". Both arms doing the same to the same
    object make one clause ("with both hands").

    Args:
        rows: per stream (``base``, ``left``, ``right``), its row at that time, or None.
        name_sides: say which arm ("with the left hand"); False for a one-arm robot.

    Returns:
        E.g. ``"Grasp the apple with the left hand while the right arm holds the cup"``,
        ``"Approach the apple"``, ``"Move forward 1.8 m"``; :data:`STILL` when no stream moves.
    """
    arms: list[tuple[str | None, _Clause]] = []  # side None: both arms
    for arm in ("left", "right"):
        row = rows.get(arm)
        found = _arm_clause(row) if row is not None else None
        if found is not None:
            arms.append((arm, found))
    base_row = rows.get("base")
    base = _base_clause(base_row) if base_row is not None else None
    if len(arms) == 2 and arms[0][1] == arms[1][1]:
        arms = [(None, arms[0][1])]
    arms.sort(key=lambda a: a[1].priority)

    def limb(side: str | None, clause: _Clause) -> str:
        word = clause.limb or "arm"
        if side is None:
            return f"both {word}s"
        return f"the {side} {word}" if name_sides else f"the {word}"

    def imperative(side: str | None, clause: _Clause) -> str:
        if not clause.limb:
            return f"{clause.action} {limb(side, clause)}"
        if side is not None and not name_sides:
            return clause.verb
        return f"{clause.verb} with {limb(side, clause)}"

    def third(side: str | None, clause: _Clause) -> str:
        if side is None:
            return f"both arms {clause.verb}"
        subject = f"the {side} arm" if name_sides else "the arm"
        return f"{subject} {_third_person(clause.verb)}"

    others: list[str] = []
    if arms and (base is None or arms[0][1].priority < _HOLD):
        (side, clause), rest = arms[0], arms[1:]
        if rest and rest[0][1].action == clause.action and clause.obj and rest[0][1].obj and clause.limb:
            # one action on two objects: "grasp the cup with the left hand and the plate with the right hand"
            second_side, second = rest[0]
            main = f"{imperative(side, clause)} and {second.obj} with {limb(second_side, second)}"
            rest = []
        else:
            main = imperative(side, clause)
        others = [third(s, c) for s, c in rest]
        if base is not None:
            others.append(f"the base {_third_person(base)}")
    elif base is not None:
        main = base
        others = [third(s, c) for s, c in arms]
    else:
        return STILL
    return _capital(main if not others else f"{main} while {' and '.join(others)}")


# ---------------------------------------------------------------------------------------------- checks
def _is_empty_dir(path: Path) -> bool:
    return path.is_dir() and not path.is_symlink() and next(path.iterdir(), None) is None


def check_destination(dataset_root: Path, dest: Path, *, overwrite: bool = False) -> None:
    """Check that ``dest`` may receive the copy of ``dataset_root``; call it before any work.

    ``dest`` may be missing or an empty folder. An existing, non-empty ``dest`` is replaced only with
    ``overwrite`` and only when it is itself a LeRobot dataset folder (it has ``meta/info.json``), so
    that a mistyped path never deletes anything else.

    Raises:
        DestinationError: ``dest`` exists (not an empty folder) and ``overwrite`` is false, or it is a
            file, or it is not a LeRobot dataset folder.
        ConfigError: ``dest`` is, or lies inside, the dataset folder, or contains it.
    """
    src_abs, dst_abs = Path(dataset_root).resolve(), Path(dest).resolve()
    if dst_abs == src_abs or dst_abs.is_relative_to(src_abs) or src_abs.is_relative_to(dst_abs):
        raise ConfigError(f"the write-back destination {dest} is or overlaps the dataset folder {dataset_root}")
    if not dest.exists() and not dest.is_symlink():
        return
    if _is_empty_dir(dest):
        return
    if not dest.is_dir() or dest.is_symlink():
        raise DestinationError(f"the write-back destination {dest} exists and is not a folder; choose a new folder")
    if not overwrite:
        raise DestinationError(
            f"the write-back destination {dest} exists and is not empty; choose a new folder, or replace it "
            "(overwrite=True; --force on the command line)"
        )
    if not (dest / INFO_PATH).is_file():
        raise DestinationError(
            f"the write-back destination {dest} is not a LeRobot dataset folder (no {INFO_PATH}); it is not "
            "replaced even when asked to: choose a new folder or empty it yourself"
        )


def require_converter() -> None:
    """Check that LeRobot's v2.1 -> v3.0 converter can be imported (without importing it).

    Raises:
        LeRobotMissingError: ``lerobot`` is not installed.
    """
    if importlib.util.find_spec("lerobot") is None:
        raise LeRobotMissingError(
            "writing a v3.0 copy of a v2.1 dataset uses LeRobot's own converter, and lerobot is not installed: "
            "pip install lerobot (0.4 or newer), or write a v2.1 copy (the default) and convert it later with "
            f"python -m {_CONVERTER}"
        )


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


# ---------------------------------------------------------------------------------------------- per episode
@dataclass(frozen=True)
class _Segment:
    """A frame range ``[start, end)`` over which no stream changes row, and its sentence."""

    start: int
    end: int
    sentence: str


def episode_segments(rows: Mapping[Stream, Sequence[StreamRow]]) -> list[_Segment]:
    """The episode's sentence segments: one per stretch of frames with the same rows, equal neighbours merged."""
    cuts = sorted({f for rs in rows.values() for r in rs for f in (r.start_frame, r.end_frame)})
    name_sides = bool(rows.get("left")) and bool(rows.get("right"))
    out: list[_Segment] = []
    for start, end in pairwise(cuts):
        here: dict[str, StreamRow | None] = {
            s: next((r for r in rows.get(s, ()) if r.start_frame <= start < r.end_frame), None) for s in STREAMS
        }
        if all(r is None for r in here.values()):
            continue
        sentence = subtask_sentence(here, name_sides=name_sides)
        if out and out[-1].sentence == sentence and out[-1].end == start:
            out[-1] = _Segment(out[-1].start, end, sentence)
        else:
            out.append(_Segment(start, end, sentence))
    return out


class _Table:
    """Texts in order of first use; ``index(text)`` is the row of the text in its subtask table."""

    def __init__(self) -> None:
        self.texts: dict[str, int] = {}

    def index(self, text: str) -> int:
        return self.texts.setdefault(text, len(self.texts))


@dataclass
class _Columns:
    """The new columns of some data rows."""

    sentence: NDArray[np.int64]
    text: dict[Stream, NDArray[np.object_]]
    index: dict[Stream, NDArray[np.int64]]

    @classmethod
    def empty(cls, n: int) -> _Columns:
        return cls(
            sentence=np.zeros(n, dtype=np.int64),
            text={s: np.full(n, "", dtype=object) for s in STREAMS},
            index={s: np.full(n, -1, dtype=np.int64) for s in STREAMS},
        )

    def integers(self) -> dict[str, NDArray[np.int64]]:
        return {SUBTASK_INDEX: self.sentence} | {INDEX_COLUMNS[s]: self.index[s] for s in STREAMS}


def _episode_columns(
    rows: Mapping[Stream, Sequence[StreamRow]], frames: NDArray[np.int64], tables: Mapping[Stream | None, _Table]
) -> _Columns:
    """The new columns of one episode's data rows (``frames``: each row's episode frame number)."""
    cols = _Columns.empty(len(frames))
    sentence = np.full(len(frames), -1, dtype=np.int64)
    for seg in episode_segments(rows):
        sentence[(frames >= seg.start) & (frames < seg.end)] = tables[None].index(seg.sentence)
    if (sentence < 0).any():  # frames no stream has a row for: lerobot needs a valid index on every frame
        sentence[sentence < 0] = tables[None].index("")
    cols.sentence = sentence
    for stream in STREAMS:
        for row in rows.get(stream, ()):
            sel = (frames >= row.start_frame) & (frames < row.end_frame)
            label = row_label(row)
            cols.text[stream][sel] = label
            cols.index[stream][sel] = tables[stream].index(label)
    return cols


def _stats(values: NDArray[np.int64]) -> dict[str, list[float] | list[int]]:
    """LeRobot's statistics of an integer column: one-element lists (population std)."""
    if len(values) == 0:
        return {"min": [0], "max": [0], "mean": [0.0], "std": [0.0], "count": [0]}
    v = values.astype(np.float64)
    return {
        "min": [int(values.min())],
        "max": [int(values.max())],
        "mean": [float(v.mean())],
        "std": [float(v.std())],
        "count": [len(values)],
    }


# ---------------------------------------------------------------------------------------------- files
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


def _int_columns() -> list[str]:
    return [name for name, dtype in _new_columns().items() if dtype == "int64"]


def _annotate_data_file(
    ds: LeRobotDataset,
    path: Path,
    rel: str,
    episodes: Sequence[int],
    rows: Mapping[int, Mapping[Stream, Sequence[StreamRow]]],
    tables: Mapping[Stream | None, _Table],
    values: dict[int, dict[str, list[NDArray[np.int64]]]],
) -> None:
    """Append the new columns to one data file; collect each episode's integer values in ``values``."""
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
    cols = _Columns.empty(n)
    frame_col = (
        np.asarray(table["frame_index"].to_numpy(), dtype=np.int64).reshape(n) if "frame_index" in names else None
    )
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
        c = _episode_columns(ep_rows, frames, tables)
        cols.sentence[where] = c.sentence
        for s in STREAMS:
            cols.text[s][where] = c.text[s]
            cols.index[s][where] = c.index[s]
        for name, v in c.integers().items():
            values.setdefault(episode, {}).setdefault(name, []).append(v)
    out = table.append_column(SUBTASK_INDEX, pa.array(cols.sentence, type=pa.int64()))
    for s in STREAMS:
        out = out.append_column(ANNOTATION_COLUMNS[s], pa.array([str(t) for t in cols.text[s]], type=pa.string()))
    for s in STREAMS:
        out = out.append_column(INDEX_COLUMNS[s], pa.array(cols.index[s], type=pa.int64()))
    out = out.replace_schema_metadata(_hf_metadata(table.schema.metadata, _new_columns()))
    write_parquet(path, out)


def subtask_table(texts: Sequence[str]) -> pa.Table:
    """A subtask table as ``pandas.DataFrame({"subtask_index": range(n)}, index=texts)`` with ``index.name =
    "subtask"`` writes it: an int64 ``subtask_index`` column and the text column ``subtask``, the pandas index."""
    pandas_meta = {
        "index_columns": [SUBTASK_TEXT],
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
            {
                "name": SUBTASK_INDEX,
                "field_name": SUBTASK_INDEX,
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {
                "name": SUBTASK_TEXT,
                "field_name": SUBTASK_TEXT,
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
        [pa.field(SUBTASK_INDEX, pa.int64()), pa.field(SUBTASK_TEXT, pa.string())],
        metadata={b"pandas": json.dumps(pandas_meta).encode()},
    )
    return pa.Table.from_arrays(
        [pa.array(range(len(texts)), type=pa.int64()), pa.array(list(texts), type=pa.string())], schema=schema
    )


def _write_tables(root: Path, tables: Mapping[Stream | None, _Table], *, jsonl: bool) -> None:
    for stream, path in SUBTASK_TABLES.items():
        texts = list(tables[stream].texts)
        # lerobot looks a subtask up by position (``meta.subtasks.iloc[subtask_index]``): row i is subtask i
        write_parquet(root / path, subtask_table(texts))
        if jsonl:
            write_jsonl(
                root / (path.removesuffix(".parquet") + ".jsonl"),
                ({SUBTASK_INDEX: i, SUBTASK_TEXT: t} for i, t in enumerate(texts)),
            )


def _episode_lists(rows: Mapping[Stream, Sequence[StreamRow]]) -> dict[str, list[Any]]:
    segments = episode_segments(rows)
    out: dict[str, list[Any]] = {
        "subtasks": [s.sentence for s in segments],
        "subtasks/from_frame": [s.start for s in segments],
        "subtasks/to_frame": [s.end for s in segments],
    }
    for s in STREAMS:
        rs = rows.get(s, ())
        out[f"subtasks/{s}"] = [row_label(r) for r in rs]
        out[f"subtasks/{s}/from_frame"] = [r.start_frame for r in rs]
        out[f"subtasks/{s}/to_frame"] = [r.end_frame for r in rs]
    return out


def _episode_stats(values: Mapping[str, Sequence[NDArray[np.int64]]]) -> dict[str, dict[str, list[Any]]]:
    return {
        name: _stats(np.concatenate(list(values.get(name, [])) or [np.zeros(0, dtype=np.int64)]))
        for name in _int_columns()
    }


def _write_episode_meta(
    ds: LeRobotDataset,
    root: Path,
    rows: Mapping[int, Mapping[Stream, Sequence[StreamRow]]],
    values: Mapping[int, Mapping[str, Sequence[NDArray[np.int64]]]],
) -> None:
    """Per-episode lists, and per-episode statistics (v3.0 ``stats/*`` columns, v2.1 ``episodes_stats.jsonl``)."""
    stats = {e: _episode_stats(v) for e, v in values.items()}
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
            for name in _int_columns():
                for stat in STAT_NAMES:
                    key = f"stats/{name}/{stat}"
                    typ = pa.list_(pa.float64() if stat in ("mean", "std") else pa.int64())
                    ep_stats = [stats.get(e, _episode_stats({}))[name][stat] for e in eps]
                    if key in out.column_names:
                        raise DatasetError(f"meta/episodes already has a {key!r} column", dataset=ds.name, field=key)
                    out = out.append_column(key, pa.array(ep_stats, type=typ))
            out = out.replace_schema_metadata(table.schema.metadata)
            write_parquet(f, out)
        return
    path = root / V2_EPISODES_PATH
    episodes = []
    for _, obj in jsonl_rows(path, V2_EPISODES_PATH, ds.name):
        obj.update(_episode_lists(rows.get(int(obj["episode_index"]), {})))
        episodes.append(obj)
    write_jsonl(path, episodes)
    path = root / V2_EPISODES_STATS_PATH
    if path.is_file():
        lines = []
        for _, obj in jsonl_rows(path, V2_EPISODES_STATS_PATH, ds.name):
            ep = int(obj["episode_index"])
            obj.setdefault("stats", {}).update(stats.get(ep, _episode_stats({})))
            lines.append(obj)
        write_jsonl(path, lines)


def _write_dataset_stats(root: Path, values: Mapping[int, Mapping[str, Sequence[NDArray[np.int64]]]]) -> None:
    path = root / STATS_PATH
    if not path.is_file():
        return
    stats = json.loads(path.read_text(encoding="utf-8"))
    every: dict[str, list[NDArray[np.int64]]] = {}
    for ep_values in values.values():
        for name, parts in ep_values.items():
            every.setdefault(name, []).extend(parts)
    stats.update(_episode_stats(every))
    write_json(path, stats)


def _copy_tree(src: Path, dst: Path, *, link_videos: bool) -> None:
    """Copy ``src`` to ``dst``; with ``link_videos``, files under ``videos/`` are hard-linked where possible."""
    linked: list[str] = []

    def copy(a: str, b: str) -> object:
        if link_videos and Path(a).relative_to(src).parts[:1] == ("videos",):
            try:
                os.link(a, b)
                linked.append(b)
                return b
            except OSError as exc:
                log.warning("cannot hard-link %s (%s); copying it", a, exc)
        return shutil.copy2(a, b)

    shutil.copytree(src, dst, copy_function=copy)
    if linked:
        log.warning(
            "%d video file(s) of %s are hard links to the source dataset's: editing them in place edits the source",
            len(linked),
            dst,
        )


def _convert_to_v30(parent: Path, name: str) -> None:
    """Convert the v2.1 dataset ``parent/name`` in place with LeRobot's converter (``parent/name_old`` is removed)."""
    require_converter()
    try:
        converter = importlib.import_module(_CONVERTER)
    except ImportError as exc:
        raise LeRobotMissingError(
            f"cannot import LeRobot's converter {_CONVERTER} ({exc}); pip install 'lerobot>=0.4'"
        ) from exc
    keep = {path: (parent / name / path).read_bytes() for path in SUBTASK_TABLES.values()}
    # lerobot 0.4.x takes the folder holding the dataset (``root / repo_id``); later releases take the
    # dataset folder itself (``Path(root)``)
    try:
        joins = "/ repo_id" in inspect.getsource(converter.convert_dataset)
    except (OSError, TypeError):
        joins = True
    converter.convert_dataset(repo_id=name, root=str(parent if joins else parent / name), push_to_hub=False)
    shutil.rmtree(parent / f"{name}_old", ignore_errors=True)
    for path, data in keep.items():  # the converter rebuilds meta/ without the subtask tables
        (parent / name / path).write_bytes(data)


def write_back(
    dataset_root: Path,
    dest: Path,
    streams_by_episode: Mapping[int, Mapping[str, Sequence[StreamRow]]],
    *,
    overwrite: bool = False,
    profile: str | None = "galaxea",
    version: Version | None = None,
    link_videos: bool = False,
) -> Path:
    """Write a copy of a LeRobot dataset (v2.x or v3.0) with the stream rows as per-frame subtask annotations.

    The layout written is described in the module docstring. Episodes missing from
    ``streams_by_episode`` (or streams missing from an episode) get empty labels and index -1; every
    frame still gets a valid ``subtask_index``.

    Args:
        dataset_root: the LeRobot dataset folder (read only).
        dest: the folder to create (missing or empty; see :func:`check_destination`).
        streams_by_episode: per episode index, per stream (``base``, ``left``, ``right``), its rows
            (half-open episode frame ranges; within a stream they must not overlap).
        overwrite: replace ``dest`` when it is an existing LeRobot dataset folder.
        profile: the :func:`~phaselabel.datasets.lerobot.open_lerobot` profile used to locate files.
        version: the copy's codebase version; default the source's. ``"v3.0"`` for a v2.1 source
            converts the copy with LeRobot's own converter (``pip install lerobot``).
        link_videos: hard-link the videos instead of copying them (fast, no extra disk; but editing a
            video of the copy in place edits the source's).

    Returns:
        ``dest``.

    Raises:
        DestinationError: ``dest`` exists and may not be replaced (a ``FileExistsError``).
        LeRobotMissingError: a conversion was asked for and ``lerobot`` is not installed.
        ConfigError: ``dest`` overlaps the dataset, or the version asked for cannot be made from the source.
        DatasetError: the dataset cannot be opened, an episode is unknown, or the data already holds
            one of the new columns.
        ValueError: a stream name, a row's stream or frame range is wrong, or rows overlap.
    """
    root = Path(dataset_root)
    dest = Path(dest)
    ds = open_lerobot(root, profile=profile)
    check_destination(root, dest, overwrite=overwrite)
    convert = needs_conversion(ds.version, version)
    if convert:
        require_converter()
    rows = _checked_rows(ds, streams_by_episode)
    files: dict[Path, list[int]] = {}
    for episode in ds.indices():
        path = ds.data_path(episode)
        if not path.is_file():
            raise DatasetError(f"data file {path} is missing", dataset=ds.name, episode=episode)
        files.setdefault(path.resolve(), []).append(episode)

    src_abs = root.resolve()
    dest.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", dir=dest.parent))
    try:
        copy = work / "dataset"
        _copy_tree(root, copy, link_videos=link_videos)
        tables: dict[Stream | None, _Table] = {key: _Table() for key in SUBTASK_TABLES}
        values: dict[int, dict[str, list[NDArray[np.int64]]]] = {}
        for path, episodes in sorted(files.items()):
            rel = path.relative_to(src_abs)
            _annotate_data_file(ds, copy / rel, rel.as_posix(), episodes, rows, tables, values)
        _write_tables(copy, tables, jsonl=ds.version != "v3.0")
        info = read_info(copy, ds.name)
        features = info.setdefault("features", {})
        for name, dtype in _new_columns().items():
            features[name] = {"dtype": dtype, "shape": [1], "names": None}
        write_json(copy / INFO_PATH, info)
        _write_episode_meta(ds, copy, rows, values)
        _write_dataset_stats(copy, values)
        if convert:
            _convert_to_v30(work, "dataset")
        if dest.exists():
            shutil.rmtree(dest)  # an empty folder, or a LeRobot dataset with overwrite (check_destination)
        os.replace(copy, dest)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return dest


def needs_conversion(source: str, wanted: str | None) -> bool:
    """Whether a copy of a ``source``-version dataset must be converted to give version ``wanted``.

    Raises:
        ConfigError: that version cannot be made from the source (only v2.1 -> v3.0 is converted).
    """
    if wanted is None or wanted == source:
        return False
    if wanted == "v3.0" and source == "v2.1":
        return True
    if wanted == "v3.0":
        raise ConfigError(
            f"the dataset is {source}; LeRobot's converter to v3.0 reads v2.1: convert it to v2.1 first "
            "(python -m lerobot.datasets.v21.convert_dataset_v20_to_v21)"
        )
    raise ConfigError(f"cannot write a {wanted} copy of a {source} dataset (only v2.1 -> v3.0 is converted)")
