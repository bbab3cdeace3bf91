"""Stream rows written back into a copy of a LeRobot dataset (``phaselabel.export.lerobot_writeback``)."""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import json
import logging
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa  # type: ignore[import-untyped, unused-ignore]
import pyarrow.parquet as pq  # type: ignore[import-untyped, unused-ignore]
import pytest

from phaselabel.aggregate.rows import STREAMS, StreamRow
from phaselabel.cli import main
from phaselabel.datasets.lerobot import open_lerobot
from phaselabel.datasets.synthetic import SyntheticEpisode, generate
from phaselabel.errors import ConfigError, DatasetError
from phaselabel.export.lerobot_writeback import (
    ANNOTATION_COLUMNS,
    INDEX_COLUMNS,
    SUBTASK_INDEX,
    SUBTASK_TABLES,
    DestinationError,
    LeRobotMissingError,
    check_destination,
    row_label,
    subtask_sentence,
    write_back,
)
from phaselabel.testing.lerobot_writer import write_lerobot

Rows = dict[int, dict[str, list[StreamRow]]]


def _row(
    stream: str, start: int, end: int, kind: str, verb: str, obj: str | None, direction: str | None = None
) -> StreamRow:
    return StreamRow(
        stream=stream,  # type: ignore[arg-type]
        start_frame=start,
        end_frame=end,
        start_s=start / 15.0,
        end_s=end / 15.0,
        kind=kind,
        verbs=(verb,) if verb else (),
        object=obj,
        event="STABLE",
        description="",
        phase_ids=(),
        direction=direction,
    )


def _rows_for(lengths: Mapping[int, int]) -> Rows:
    """Rows covering each episode: base idle all along; left in two halves; right only in the first third."""
    out: Rows = {}
    for ep, n in lengths.items():
        half, third = n // 2, n // 3
        out[ep] = {
            "base": [_row("base", 0, n, "idle", "", None)],
            "left": [
                _row("left", 0, half, "approach", "reach", f"cup{ep}"),
                _row("left", half, n, "grasp", "pick", f"cup{ep}"),
            ],
            "right": [_row("right", 0, third, "hold", "hold", None)],
        }
    return out


def _expected(ep: int, n: int) -> dict[int, tuple[str, tuple[str, str, str]]]:
    """The sentence and per-stream labels that :func:`_rows_for` gives at some frames of an ``n``-frame episode."""
    half, third = n // 2, n // 3
    approach, pick = f"approach: reach (cup{ep})", f"grasp: pick (cup{ep})"
    both = f"Approach the cup{ep} with the left arm while the right arm holds the object"
    return {
        0: (both, ("idle", approach, "hold: hold")),
        third - 1: (both, ("idle", approach, "hold: hold")),
        third: (f"Approach the cup{ep} with the left arm", ("idle", approach, "")),
        half: (f"Pick up the cup{ep} with the left hand", ("idle", pick, "")),
        n - 1: (f"Pick up the cup{ep} with the left hand", ("idle", pick, "")),
    }


def _digest(root: Path) -> dict[str, str]:
    return {
        p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def _items() -> list[SyntheticEpisode]:
    return [generate("pick_place", seed=0, fps=15.0), generate("navigate_then_pick", seed=1, fps=15.0)]


@pytest.fixture(params=["v2.1", "v3.0"])
def dataset(request: pytest.FixtureRequest, tmp_path: Path) -> Path:
    return write_lerobot(_items(), tmp_path / "src", version=request.param, layout="galaxea", videos=False)


def _lengths(root: Path) -> dict[int, int]:
    ds = open_lerobot(root, profile="galaxea")
    return {i: ds.load(i).n_frames for i in ds.indices()}


def _frames(root: Path, episode: int) -> dict[str, list[object]]:
    ds = open_lerobot(root, profile="galaxea")
    table = pq.read_table(ds.data_path(episode))
    if "episode_index" in table.column_names:
        mask = np.asarray(table["episode_index"].to_numpy()) == episode
        table = table.filter(pa.array(mask))
    return {name: table[name].to_pylist() for name in table.column_names}


def _table(root: Path, stream: str | None) -> list[str]:
    """A subtask table's texts, checked to be in LeRobot's layout (row i is subtask i, index named ``subtask``)."""
    table = pq.read_table(root / SUBTASK_TABLES[stream])  # type: ignore[index]
    assert table.column_names == ["subtask_index", "subtask"]
    assert table["subtask_index"].to_pylist() == list(range(table.num_rows))
    pandas_meta = json.loads(table.schema.metadata[b"pandas"])
    assert pandas_meta["index_columns"] == ["subtask"]
    return [str(t) for t in table["subtask"].to_pylist()]


def _stats(values: Sequence[int]) -> dict[str, list[Any]]:
    v = np.asarray(values, dtype=np.float64)
    return {
        "min": [int(v.min())],
        "max": [int(v.max())],
        "mean": [float(v.mean())],
        "std": [float(v.std())],
        "count": [len(v)],
    }


def _same_stats(got: Mapping[str, Any], want: Mapping[str, list[Any]]) -> None:
    """Equal statistics: the same keys, integers exactly (and of int type), floats to 1e-12."""
    assert set(got) == set(want)
    for key, value in want.items():
        if key in ("mean", "std"):
            np.testing.assert_allclose(got[key], value, rtol=1e-12, atol=1e-12, err_msg=key)
        else:
            assert got[key] == value and all(isinstance(v, int) for v in got[key]), key


# ---------------------------------------------------------------------------------------------- sentences
def test_labels() -> None:
    assert row_label(_row("left", 0, 1, "grasp", "pick", "cup")) == "grasp: pick (cup)"
    assert row_label(_row("base", 0, 1, "navigate", "drive", None)) == "navigate: drive"
    assert row_label(_row("base", 0, 1, "idle", "", None)) == "idle"


@pytest.mark.parametrize(
    ("base", "left", "right", "sentence"),
    [
        (
            None,
            ("grasp", "grasp", "apple"),
            ("hold", "hold", "cup"),
            "Grasp the apple with the left hand while the right arm holds the cup",
        ),
        (("navigate", "forward 1.8 m", None), None, None, "Move forward 1.8 m"),
        (("turn", "turn left 70°", None), ("idle", "idle", None), ("idle", "idle", None), "Turn left 70°"),
        (("navigate", "", None), None, None, "Move forward"),  # verb missing: the direction says it
        (
            ("navigate", "drive to the table", None),
            ("hold", "carry", "box"),
            ("hold", "carry", "box"),
            "Drive to the table while both arms carry the box",
        ),
        (
            ("navigate", "strafe right 0.3 m", None),
            ("grasp", "grasp", "cup"),
            None,
            "Grasp the cup with the left hand while the base strafes right 0.3 m",
        ),
        (
            None,
            ("grasp", "grasp", "cup"),
            ("grasp", "grasp", "plate"),
            "Grasp the cup with the left hand and the plate with the right hand",
        ),
        (
            None,
            ("release", "place", "unnamed object"),
            ("release", "place", "unnamed object"),
            "Place the object with both hands",
        ),
        (
            None,
            ("approach", "reach", None),
            ("retract", "retract", None),
            "Reach out with the left arm while the right arm retracts",
        ),
        (None, ("idle", "idle", None), ("retract", "withdraw", None), "Retract the right arm"),
        (None, ("contact", "press", "button"), None, "Press the button with the left hand"),
        (
            None,
            ("tool-use", "use", "sponge"),
            ("hold", "hold", "plate"),
            "Use the sponge with the left hand while the right arm holds the plate",
        ),
        (("idle", "idle", None), ("idle", "idle", None), ("idle", "idle", None), "Stay still"),
    ],
)
def test_sentences(
    base: tuple[str, str, str | None] | None,
    left: tuple[str, str, str | None] | None,
    right: tuple[str, str, str | None] | None,
    sentence: str,
) -> None:
    rows: dict[str, StreamRow | None] = {}
    for stream, spec in (("base", base), ("left", left), ("right", right)):
        if spec is not None:
            direction = "forward" if stream == "base" and spec[0] == "navigate" else None
            rows[stream] = _row(stream, 0, 1, spec[0], spec[1], spec[2], direction)
    assert subtask_sentence(rows) == sentence


def test_one_arm_sentences_name_no_side() -> None:
    rows: dict[str, StreamRow | None] = {"right": _row("right", 0, 1, "approach", "reach", "apple")}
    assert subtask_sentence(rows, name_sides=False) == "Approach the apple"
    rows["base"] = _row("base", 0, 1, "navigate", "forward 0.5 m", None)
    rows["right"] = _row("right", 0, 1, "hold", "hold", "apple")
    assert subtask_sentence(rows, name_sides=False) == "Move forward 0.5 m while the arm holds the apple"


# ---------------------------------------------------------------------------------------------- the copy
def test_write_back_copy(dataset: Path, tmp_path: Path) -> None:
    video = dataset / "videos" / "chunk-000" / "observation.images.head_rgb" / "episode_000000.mp4"
    video.parent.mkdir(parents=True)
    video.write_bytes(b"not really a video")
    before = _digest(dataset)
    lengths = _lengths(dataset)
    dest = write_back(dataset, tmp_path / "out", _rows_for(lengths))
    assert dest == tmp_path / "out"
    version = json.loads((dataset / "meta" / "info.json").read_text())["codebase_version"]

    # the original is byte-identical; the video is a copy, not a link into it
    assert _digest(dataset) == before
    copied = dest / video.relative_to(dataset)
    assert copied.read_bytes() == video.read_bytes()
    assert not os.path.samefile(copied, video) and video.stat().st_nlink == 1

    # every episode loads with identical signals
    orig_ds, copy_ds = open_lerobot(dataset, profile="galaxea"), open_lerobot(dest, profile="galaxea")
    assert copy_ds.indices() == orig_ds.indices()
    for i in orig_ds.indices():
        a, b = orig_ds.load(i), copy_ds.load(i)
        for f in dataclasses.fields(a):
            va, vb = getattr(a, f.name), getattr(b, f.name)
            if isinstance(va, np.ndarray):
                np.testing.assert_array_equal(va, vb, err_msg=f.name)

    # the tables: one row per distinct sentence (in order of first use), per stream its labels
    sentences = _table(dest, None)
    assert sentences == [
        "Approach the cup0 with the left arm while the right arm holds the object",
        "Approach the cup0 with the left arm",
        "Pick up the cup0 with the left hand",
        "Approach the cup1 with the left arm while the right arm holds the object",
        "Approach the cup1 with the left arm",
        "Pick up the cup1 with the left hand",
    ]
    if importlib.util.find_spec("pandas") is not None:  # read as lerobot's load_subtasks reads it
        import pandas as pd  # type: ignore[import-untyped, unused-ignore]

        frame = pd.read_parquet(dest / "meta" / "subtasks.parquet")
        assert frame.index.name == "subtask" and list(frame.columns) == ["subtask_index"]
        assert [frame.iloc[i].name for i in range(len(frame))] == sentences
    labels = {s: _table(dest, s) for s in STREAMS}
    assert labels == {
        "base": ["idle"],
        "left": ["approach: reach (cup0)", "grasp: pick (cup0)", "approach: reach (cup1)", "grasp: pick (cup1)"],
        "right": ["hold: hold"],
    }
    if version != "v3.0":  # v2.x: also as JSON Lines, like tasks.jsonl
        lines = (dest / "meta" / "subtasks.jsonl").read_text().splitlines()
        assert [json.loads(x) for x in lines] == [{"subtask_index": i, "subtask": t} for i, t in enumerate(sentences)]
        lines = (dest / "meta" / "subtasks.left.jsonl").read_text().splitlines()
        assert [json.loads(x)["subtask"] for x in lines] == labels["left"]

    # the new columns hold the expected per-frame values; old columns, order and metadata are kept
    everything: dict[str, list[int]] = {}
    for ep, n in lengths.items():
        cols, old = _frames(dest, ep), _frames(dataset, ep)
        for name, values in old.items():
            assert cols[name] == values, name
        assert list(cols) == [*old, SUBTASK_INDEX, *ANNOTATION_COLUMNS.values(), *INDEX_COLUMNS.values()]
        for frame, (sentence, want) in _expected(ep, n).items():
            assert sentences[int(cols[SUBTASK_INDEX][frame])] == sentence, (ep, frame)  # type: ignore[call-overload]
            assert tuple(cols[ANNOTATION_COLUMNS[s]][frame] for s in STREAMS) == want, (ep, frame)
            for s, text in zip(STREAMS, want, strict=True):
                idx = int(cols[INDEX_COLUMNS[s]][frame])  # type: ignore[call-overload]
                assert (idx == -1) if not text else (labels[s][idx] == text)
        ep_stats = {name: _stats(cols[name]) for name in (SUBTASK_INDEX, *INDEX_COLUMNS.values())}  # type: ignore[arg-type]
        for name in ep_stats:
            everything.setdefault(name, []).extend(cols[name])  # type: ignore[arg-type]
        if version == "v3.0":
            meta = next(
                r
                for f in (dest / "meta" / "episodes").glob("*/*.parquet")
                for r in pq.read_table(f).to_pylist()
                if r["episode_index"] == ep
            )
            for name, stats in ep_stats.items():
                _same_stats({k: meta[f"stats/{name}/{k}"] for k in stats}, stats)
        else:
            lines = (dest / "meta" / "episodes_stats.jsonl").read_text().splitlines()
            entry = next(o for o in map(json.loads, lines) if o["episode_index"] == ep)
            for name, stats in ep_stats.items():
                _same_stats(entry["stats"][name], stats)
    assert _stats(everything[SUBTASK_INDEX])["min"] == [0]
    assert _stats(everything[INDEX_COLUMNS["right"]])["min"] == [-1]
    if (dataset / "meta" / "stats.json").is_file():
        stats_json = json.loads((dest / "meta" / "stats.json").read_text())
        for name, every in everything.items():
            _same_stats(stats_json[name], _stats(every))
        old_stats = json.loads((dataset / "meta" / "stats.json").read_text())
        assert {k: stats_json[k] for k in old_stats} == old_stats
    src_file = open_lerobot(dataset, profile="galaxea").data_path(0)
    old_schema, new_schema = pq.read_schema(src_file), pq.read_schema(dest / src_file.relative_to(dataset))
    assert set(old_schema.metadata or {}) <= set(new_schema.metadata or {})

    # info.json lists the new columns
    features = json.loads((dest / "meta" / "info.json").read_text())["features"]
    for s in STREAMS:
        assert features[ANNOTATION_COLUMNS[s]] == {"dtype": "string", "shape": [1], "names": None}
        assert features[INDEX_COLUMNS[s]] == {"dtype": "int64", "shape": [1], "names": None}
    assert features[SUBTASK_INDEX] == {"dtype": "int64", "shape": [1], "names": None}

    # per-episode lists
    if version == "v3.0":
        meta_rows = [
            r for f in sorted((dest / "meta" / "episodes").glob("*/*.parquet")) for r in pq.read_table(f).to_pylist()
        ]
    else:
        meta_rows = [json.loads(x) for x in (dest / "meta" / "episodes.jsonl").read_text().splitlines()]
    by_ep = {int(r["episode_index"]): r for r in meta_rows}
    for ep, n in lengths.items():
        half, third = n // 2, n // 3
        assert by_ep[ep]["subtasks"] == sentences[3 * ep : 3 * ep + 3]
        assert by_ep[ep]["subtasks/from_frame"] == [0, third, half]
        assert by_ep[ep]["subtasks/to_frame"] == [third, half, n]
        assert by_ep[ep]["subtasks/left"] == [f"approach: reach (cup{ep})", f"grasp: pick (cup{ep})"]
        assert by_ep[ep]["subtasks/left/from_frame"] == [0, half]
        assert by_ep[ep]["subtasks/right/to_frame"] == [third]


def test_sentences_of_the_bundled_sample(tmp_path: Path) -> None:
    """Labelled by the offline reasoner: every frame's sentence, none a stream combination."""
    from phaselabel.datasets.source import sample_path

    before = _digest(sample_path())
    out, dest = tmp_path / "labels", tmp_path / "copy"
    args = [
        "label",
        "sample",
        "--out",
        str(out),
        "--no-figures",
        "-q",
        "--executor",
        "inline",
        "--write-back",
        str(dest),
    ]
    assert main(args) == 0
    sentences = _table(dest, None)
    assert "Move forward 1.8 m" in sentences and "Turn left 70°" in sentences and "Stay still" in sentences
    assert "Grasp the object with the right hand while the left arm carries the object" in sentences
    assert all(s and s[0].isupper() and "|" not in s and ":" not in s for s in sentences)
    assert len(sentences) == len(set(sentences))
    frames = pq.read_table(next((dest / "data").rglob("*.parquet")), columns=[SUBTASK_INDEX])
    assert sorted(set(frames[SUBTASK_INDEX].to_pylist())) == list(range(len(sentences)))
    assert _digest(sample_path()) == before


def test_link_videos(dataset: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    video = dataset / "videos" / "chunk-000" / "observation.images.head_rgb" / "episode_000000.mp4"
    video.parent.mkdir(parents=True)
    video.write_bytes(b"not really a video")
    with caplog.at_level(logging.WARNING, logger="phaselabel.export.lerobot_writeback"):
        dest = write_back(dataset, tmp_path / "out", _rows_for(_lengths(dataset)), link_videos=True)
    assert os.path.samefile(dest / video.relative_to(dataset), video)
    assert "hard links to the source dataset's" in caplog.text
    assert not (dest / "meta" / "info.json").samefile(dataset / "meta" / "info.json")


def test_destination_checks(dataset: Path, tmp_path: Path) -> None:
    rows = _rows_for(_lengths(dataset))
    dest = tmp_path / "out"
    dest.mkdir()
    write_back(dataset, dest, rows)  # an empty folder is fine
    with pytest.raises(DestinationError, match="exists and is not empty"):
        write_back(dataset, dest, rows)
    with pytest.raises(FileExistsError):  # DestinationError is one
        check_destination(dataset, dest)
    (dest / "marker").write_text("x")
    write_back(dataset, dest, rows, overwrite=True)  # an earlier copy (a LeRobot folder) is replaced
    assert not (dest / "marker").exists() and (dest / "meta" / "info.json").is_file()

    other = tmp_path / "notes"
    other.mkdir()
    (other / "keep.txt").write_text("x")
    with pytest.raises(DestinationError, match="not a LeRobot dataset folder"):
        write_back(dataset, other, rows, overwrite=True)  # never deletes what is not a dataset
    assert (other / "keep.txt").read_text() == "x"
    with pytest.raises(DestinationError, match="not a folder"):
        check_destination(dataset, other / "keep.txt", overwrite=True)
    with pytest.raises(ConfigError, match="overlaps the dataset folder"):
        write_back(dataset, dataset, rows, overwrite=True)
    with pytest.raises(ConfigError, match="overlaps the dataset folder"):
        check_destination(dataset, dataset / "meta" / "copy")
    with pytest.raises(DatasetError):  # already annotated
        write_back(dest, tmp_path / "again", rows)


def test_conversion_needs_lerobot(dataset: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    version = json.loads((dataset / "meta" / "info.json").read_text())["codebase_version"]
    rows = _rows_for(_lengths(dataset))
    if version == "v3.0":
        with pytest.raises(ConfigError, match=r"cannot write a v2\.1 copy of a v3\.0 dataset"):
            write_back(dataset, tmp_path / "out", rows, version="v2.1")
        write_back(dataset, tmp_path / "out", rows, version="v3.0")  # the source's version: no conversion
        return
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "lerobot" else real(name, *a))
    with pytest.raises(LeRobotMissingError, match="pip install lerobot"):
        write_back(dataset, tmp_path / "out", rows, version="v3.0")
    assert not (tmp_path / "out").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["src"]  # no work folder left behind


@pytest.mark.parametrize(
    "rows",
    [
        {0: {"torso": []}},
        {0: {"left": [_row("right", 0, 2, "hold", "hold", None)]}},
        {0: {"left": [_row("left", 0, 5, "hold", "hold", None), _row("left", 4, 8, "hold", "hold", None)]}},
        {0: {"left": [_row("left", 0, 100_000, "hold", "hold", None)]}},
    ],
)
def test_bad_rows_are_rejected(
    dataset: Path, tmp_path: Path, rows: Mapping[int, Mapping[str, Sequence[StreamRow]]]
) -> None:
    with pytest.raises((ValueError, DatasetError)):
        write_back(dataset, tmp_path / "out", rows)
    assert not (tmp_path / "out").exists()


def test_unknown_episode(dataset: Path, tmp_path: Path) -> None:
    with pytest.raises(DatasetError):
        write_back(dataset, tmp_path / "out", {99: {}})


# ---------------------------------------------------------------------------------------------- the label command
@pytest.fixture
def v21(tmp_path: Path) -> Path:
    return write_lerobot(_items()[:1], tmp_path / "ds", version="v2.1", layout="galaxea", videos=False)


def _label(root: Path, out: Path, *flags: str) -> list[str]:
    return [
        "label",
        str(root),
        "--profile",
        "galaxea",
        "--out",
        str(out),
        "--no-figures",
        "-q",
        "--executor",
        "inline",
        *flags,
    ]


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--write-back", "{dest}"], "exists and is not empty; choose a new folder, or replace it"),
        (["--write-back", "{dest}", "--force"], "is not a LeRobot dataset folder"),
        (["--write-back", "{root}/copy"], "overlaps the dataset folder"),
        (["--write-back", "memory://copy"], "--write-back takes a local folder, not a URL"),
        (["--write-back-version", "v3.0"], "--write-back-version and --link-videos apply to --write-back DEST"),
        (["--link-videos"], "--write-back-version and --link-videos apply to --write-back DEST"),
    ],
)
def test_write_back_flag_errors_stop_before_labelling(
    v21: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list[str], message: str
) -> None:
    dest = tmp_path / "taken"
    dest.mkdir()
    (dest / "keep.txt").write_text("x")
    out = tmp_path / "out"
    argv = _label(v21, out, *(f.format(dest=dest, root=v21) for f in flags))
    assert main(argv) == 2
    err = capsys.readouterr().err
    line = next(x for x in err.splitlines() if x.startswith("phaselabel: error: "))
    assert message in line and "Traceback" not in err
    assert not out.exists()  # nothing labelled
    assert (dest / "keep.txt").read_text() == "x"


def test_write_back_version_without_lerobot(
    v21: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "lerobot" else real(name, *a))
    out = tmp_path / "out"
    assert main(_label(v21, out, "--write-back", str(tmp_path / "copy"), "--write-back-version", "v3.0")) == 2
    err = capsys.readouterr().err
    assert "uses LeRobot's own converter, and lerobot is not installed: pip install lerobot" in err
    assert not out.exists() and not (tmp_path / "copy").exists()


def test_label_writes_back_and_replaces_with_force(
    v21: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, dest = tmp_path / "out", tmp_path / "copy"
    assert main(_label(v21, out, "--write-back", str(dest))) == 0
    assert capsys.readouterr().out.splitlines()[-1] == f"labelled copy of the dataset: {dest}"
    first = _table(dest, None)
    assert main(_label(v21, out, "--write-back", str(dest))) == 2  # DEST taken now
    assert "exists and is not empty" in capsys.readouterr().err
    assert main(_label(v21, out, "--write-back", str(dest), "--force")) == 0
    assert _table(dest, None) == first


# --- the official ``lerobot`` package (optional: ``pip install lerobot``; these tests skip without it) ---
#
# Run by ``.ci/run`` against lerobot 0.4.4 (codebase v3.0). What it reads is summed up in the docstring of
# ``phaselabel.export.lerobot_writeback``.


@pytest.fixture
def official(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Any:
    """``lerobot.datasets.lerobot_dataset``, never reaching the Hub and caching under ``tmp_path``."""
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")  # read when huggingface_hub is first imported ...
    module = pytest.importorskip("lerobot.datasets.lerobot_dataset")
    import datasets.config  # type: ignore[import-not-found, unused-ignore]
    import huggingface_hub.constants  # type: ignore[import-not-found, unused-ignore]

    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", True)  # ... and looked up at each call
    monkeypatch.setattr(datasets.config, "HF_DATASETS_CACHE", tmp_path / "hf-datasets-cache")
    return module


_NEW_COLUMNS = [SUBTASK_INDEX, *ANNOTATION_COLUMNS.values(), *INDEX_COLUMNS.values()]


def _check_official(ds: Any, lengths: Mapping[int, int], torch: Any, orig: Any | None = None) -> None:
    """``item["subtask"]`` is the frame's sentence, the per-stream columns ride along, the stats are there."""
    subtasks = ds.meta.subtasks
    assert subtasks is not None and subtasks.index.name == "subtask"
    assert [int(i) for i in subtasks["subtask_index"]] == list(range(len(subtasks)))
    for ep, n in lengths.items():
        start = int(ds.meta.episodes[ep]["dataset_from_index"])
        for frame, (sentence, want) in _expected(ep, n).items():
            item = ds[start + frame]
            assert (int(item["episode_index"]), int(item["frame_index"])) == (ep, frame)
            assert item["subtask"] == sentence
            assert tuple(item[ANNOTATION_COLUMNS[s]] for s in STREAMS) == want, (ep, frame)
            if orig is not None:
                for key, value in orig[start + frame].items():
                    same = torch.equal(item[key], value) if isinstance(value, torch.Tensor) else item[key] == value
                    assert same, key
        meta = ds.meta.episodes[ep]
        assert meta["subtasks"][0] == _expected(ep, n)[0][0]
        assert meta["subtasks/left/from_frame"] == [0, n // 2]
        assert meta["subtasks/right/to_frame"] == [n // 3]
    for name in (SUBTASK_INDEX, *INDEX_COLUMNS.values()):
        assert set(ds.meta.stats[name]) >= {"min", "max", "mean", "std", "count"}, name
    assert int(ds.meta.stats[SUBTASK_INDEX]["count"][0]) == sum(lengths.values())


@pytest.mark.lerobot
def test_official_lerobot_loads_the_copy(official: Any, tmp_path: Path) -> None:
    torch = pytest.importorskip("torch")
    src = write_lerobot(_items(), tmp_path / "src", version="v3.0", layout="galaxea", videos=False)
    lengths = _lengths(src)
    dest = write_back(src, tmp_path / "out", _rows_for(lengths))
    orig = official.LeRobotDataset("local/src", root=src)
    ds = official.LeRobotDataset("local/annotated", root=dest)

    assert len(ds) == len(orig) == sum(lengths.values())
    assert ds.num_episodes == len(lengths)
    assert list(ds.features) == [*orig.features, *_NEW_COLUMNS]
    old_table, new_table = orig.hf_dataset.data, ds.hf_dataset.data
    assert new_table.column_names == [*old_table.column_names, *_NEW_COLUMNS]
    for name in old_table.column_names:
        assert new_table.column(name).to_pylist() == old_table.column(name).to_pylist(), name
    _check_official(ds, lengths, torch, orig)

    # one episode only; a training batch collates the strings into lists
    one = official.LeRobotDataset("local/annotated", root=dest, episodes=[1])
    assert len(one) == lengths[1]
    assert one[0]["subtask"] == _expected(1, lengths[1])[0][0]
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=4)))
    assert batch["subtask"] == [_expected(0, lengths[0])[0][0]] * 4
    assert batch[ANNOTATION_COLUMNS["left"]] == ["approach: reach (cup0)"] * 4
    assert tuple(batch[SUBTASK_INDEX].shape) == (4,)


@pytest.mark.lerobot
@pytest.mark.filterwarnings("ignore:The video decoding and encoding capabilities of torchvision:UserWarning")
def test_official_lerobot_decodes_the_copied_videos(official: Any, tmp_path: Path) -> None:
    # pyav: the default torchcodec backend needs FFmpeg's shared libraries (libavutil) on the system
    torch = pytest.importorskip("torch")
    pytest.importorskip("av")
    src = write_lerobot(_items(), tmp_path / "src", version="v3.0", layout="galaxea", video_size=(32, 32))
    lengths = _lengths(src)
    dest = write_back(src, tmp_path / "out", _rows_for(lengths))
    orig = official.LeRobotDataset("local/src", root=src, video_backend="pyav")
    ds = official.LeRobotDataset("local/annotated", root=dest, video_backend="pyav")
    assert ds.meta.video_keys == orig.meta.video_keys
    assert ds.meta.video_keys
    start = int(ds.meta.episodes[1]["dataset_from_index"])
    for index in (0, start - 1, start, len(ds) - 1):
        item, before = ds[index], orig[index]
        for key in ds.meta.video_keys:
            assert torch.equal(item[key], before[key]), (index, key)
        assert isinstance(item["subtask"], str)
    assert ds[start]["subtask"] == _expected(1, lengths[1])[0][0]


@pytest.mark.lerobot
def test_official_converter_makes_a_v30_copy_of_a_v21_dataset(official: Any, tmp_path: Path) -> None:
    """``write_back(version="v3.0")`` (``--write-back-version v3.0``) runs LeRobot's converter on the copy."""
    torch = pytest.importorskip("torch")
    compat = pytest.importorskip("lerobot.datasets.backward_compatibility")
    work = tmp_path / "work"
    src = write_lerobot(_items(), work / "src", version="v2.1", layout="galaxea", videos=False)
    lengths = _lengths(src)
    plain = write_back(src, work / "plain", _rows_for(lengths))
    with pytest.raises(compat.BackwardCompatibilityError):  # lerobot 0.4 reads v3.0 only
        official.LeRobotDataset("local/plain", root=plain)

    dest = write_back(src, work / "annotated", _rows_for(lengths), version="v3.0")
    assert json.loads((dest / "meta" / "info.json").read_text())["codebase_version"] == "v3.0"
    assert sorted(p.name for p in work.iterdir()) == ["annotated", "plain", "src"]  # no _old / _v30 left
    ds = official.LeRobotDataset("local/annotated", root=dest)
    assert len(ds) == sum(lengths.values())
    assert all(name in ds.features for name in _NEW_COLUMNS)
    _check_official(ds, lengths, torch)
    assert _table(dest, "left") == _table(plain, "left")


@pytest.mark.lerobot
def test_official_lerobot_reads_our_writer(official: Any, tmp_path: Path) -> None:
    """``write_lerobot`` galaxea v3.0 loads with every column value as written; v2.1 is refused."""
    torch = pytest.importorskip("torch")
    compat = pytest.importorskip("lerobot.datasets.backward_compatibility")
    src = write_lerobot(_items(), tmp_path / "v30", version="v3.0", layout="galaxea", videos=False)
    ds = official.LeRobotDataset("local/v30", root=src)
    ours = open_lerobot(src, profile="galaxea")
    assert ds.num_episodes == len(ours.indices())
    assert len(ds) == sum(ours.load(i).n_frames for i in ours.indices())
    table = pa.concat_tables([pq.read_table(f) for f in sorted((src / "data").glob("*/*.parquet"))])
    assert ds.hf_dataset.data.column_names == table.column_names
    for index in (0, 1, int(ds.meta.episodes[1]["dataset_from_index"]), len(ds) - 1):
        item = ds[index]
        for name in table.column_names:
            want = np.asarray(table[name][index].as_py(), dtype=np.float64).reshape(-1)
            np.testing.assert_allclose(item[name].to(torch.float64).numpy().reshape(-1), want, rtol=1e-6, err_msg=name)
        assert item["task"] == ds.meta.tasks.index[int(item["task_index"])]

    old = write_lerobot(_items(), tmp_path / "v21", version="v2.1", layout="galaxea", videos=False)
    with pytest.raises(compat.BackwardCompatibilityError):
        official.LeRobotDataset("local/v21", root=old)


@pytest.mark.lerobot
def test_official_lerobot_needs_dense_episode_indices(official: Any, tmp_path: Path) -> None:
    """A discrepancy of ``write_lerobot(layout="behavior1k")`` v3.0 (reported, not fixed here).

    BEHAVIOR-1K numbers episodes ``task * 10000 + n`` (here 10 and 30010). ``LeRobotDataset`` expects
    ``episode_index`` to be ``0 … total_episodes - 1`` (``_check_cached_episodes_sufficient``); otherwise
    it takes the local copy as incomplete and goes to the Hub, which offline is an error. If this test
    fails because the writer now numbers episodes densely, check that the copy loads and drop this test.
    """
    hub_errors = pytest.importorskip("huggingface_hub.errors")
    src = write_lerobot(_items(), tmp_path / "b1k", version="v3.0", layout="behavior1k", videos=False)
    eps = sorted(
        {int(e) for f in (src / "data").glob("*/*.parquet") for e in pq.read_table(f)["episode_index"].to_pylist()}
    )
    total = json.loads((src / "meta" / "info.json").read_text())["total_episodes"]
    assert eps != list(range(total)), eps
    with pytest.raises(hub_errors.OfflineModeIsEnabled):
        official.LeRobotDataset("local/b1k", root=src)
