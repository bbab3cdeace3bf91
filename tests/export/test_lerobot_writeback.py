"""Stream rows written back into a copy of a LeRobot dataset (``phaselabel.export.lerobot_writeback``)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa  # type: ignore[import-untyped, unused-ignore]
import pyarrow.parquet as pq  # type: ignore[import-untyped, unused-ignore]
import pytest

from phaselabel.aggregate.rows import STREAMS, StreamRow
from phaselabel.datasets.lerobot import open_lerobot
from phaselabel.datasets.synthetic import SyntheticEpisode, generate
from phaselabel.errors import DatasetError
from phaselabel.export.lerobot_writeback import (
    ANNOTATION_COLUMNS,
    INDEX_COLUMNS,
    SUBTASK_INDEX,
    combined_label,
    row_label,
    write_back,
)
from phaselabel.testing.lerobot_writer import write_lerobot

Rows = dict[int, dict[str, list[StreamRow]]]


def _row(stream: str, start: int, end: int, kind: str, verb: str, obj: str | None) -> StreamRow:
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


def _digest(root: Path) -> dict[str, str]:
    return {
        p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(params=["v2.1", "v3.0"])
def dataset(request: pytest.FixtureRequest, tmp_path: Path) -> Path:
    items = [generate("pick_place", seed=0, fps=15.0), generate("navigate_then_pick", seed=1, fps=15.0)]
    return write_lerobot(items, tmp_path / "src", version=request.param, layout="galaxea", videos=False)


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


def test_labels() -> None:
    assert row_label(_row("left", 0, 1, "grasp", "pick", "cup")) == "grasp: pick (cup)"
    assert row_label(_row("base", 0, 1, "navigate", "drive", None)) == "navigate: drive"
    assert row_label(_row("base", 0, 1, "idle", "", None)) == "idle"
    assert combined_label({"base": "idle", "left": "", "right": "hold: hold"}) == "base: idle | right: hold: hold"
    assert combined_label({}) == ""


def test_write_back_copy(dataset: Path, tmp_path: Path) -> None:
    video = dataset / "videos" / "chunk-000" / "observation.images.head_rgb" / "episode_000000.mp4"
    video.parent.mkdir(parents=True)
    video.write_bytes(b"not really a video")
    before = _digest(dataset)
    lengths = _lengths(dataset)
    rows = _rows_for(lengths)
    dest = write_back(dataset, tmp_path / "out", rows)
    assert dest == tmp_path / "out"

    # (1) the original is byte-identical
    assert _digest(dataset) == before

    assert (dest / video.relative_to(dataset)).read_bytes() == video.read_bytes()  # copied or hard-linked

    # (2) every episode loads with identical signals
    orig_ds, copy_ds = open_lerobot(dataset, profile="galaxea"), open_lerobot(dest, profile="galaxea")
    assert copy_ds.indices() == orig_ds.indices()
    for i in orig_ds.indices():
        a, b = orig_ds.load(i), copy_ds.load(i)
        assert a.n_frames == b.n_frames
        for f in dataclasses.fields(a):
            va, vb = getattr(a, f.name), getattr(b, f.name)
            if isinstance(va, np.ndarray):
                np.testing.assert_array_equal(va, vb, err_msg=f.name)

    # (3) the new columns hold the expected per-frame strings; old columns, order and metadata are kept
    version = json.loads((dataset / "meta" / "info.json").read_text())["codebase_version"]
    if version == "v3.0":
        subtasks = pq.read_table(dest / "meta" / "subtasks.parquet").to_pylist()
        texts = {int(r[SUBTASK_INDEX]): str(r["__index_level_0__"]) for r in subtasks}
    else:
        lines = (dest / "meta" / "subtasks.jsonl").read_text().splitlines()
        texts = {int(o[SUBTASK_INDEX]): str(o["subtask"]) for o in map(json.loads, lines)}
    for ep, n in lengths.items():
        cols = _frames(dest, ep)
        old = _frames(dataset, ep)
        for name, values in old.items():
            assert cols[name] == values, name
        half, third = n // 2, n // 3
        expected = {
            0: ("idle", f"approach: reach (cup{ep})", "hold: hold"),
            third - 1: ("idle", f"approach: reach (cup{ep})", "hold: hold"),
            third: ("idle", f"approach: reach (cup{ep})", ""),
            half: ("idle", f"grasp: pick (cup{ep})", ""),
            n - 1: ("idle", f"grasp: pick (cup{ep})", ""),
        }
        for frame, want in expected.items():
            got = tuple(cols[ANNOTATION_COLUMNS[s]][frame] for s in STREAMS)
            assert got == want, (ep, frame)
            for s, text in zip(STREAMS, want, strict=True):
                idx = cols[INDEX_COLUMNS[s]][frame]
                assert (idx == -1) if not text else (texts[int(idx)] == text)  # type: ignore[call-overload]
            combined = texts[int(cols[SUBTASK_INDEX][frame])]  # type: ignore[call-overload]
            assert combined == combined_label(dict(zip(STREAMS, want, strict=True)))
    src_file = open_lerobot(dataset, profile="galaxea").data_path(0)
    rel = src_file.relative_to(dataset)
    old_schema, new_schema = pq.read_schema(src_file), pq.read_schema(dest / rel)
    assert new_schema.names[: len(old_schema.names)] == old_schema.names
    assert set(old_schema.metadata or {}) <= set(new_schema.metadata or {})

    # (4) info.json lists the new columns
    features = json.loads((dest / "meta" / "info.json").read_text())["features"]
    for s in STREAMS:
        assert features[ANNOTATION_COLUMNS[s]] == {"dtype": "string", "shape": [1], "names": None}
        assert features[INDEX_COLUMNS[s]]["dtype"] == "int64"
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
        assert by_ep[ep]["subtasks/left"] == [f"approach: reach (cup{ep})", f"grasp: pick (cup{ep})"]
        assert by_ep[ep]["subtasks/left/from_frame"] == [0, n // 2]
        assert by_ep[ep]["subtasks/right/to_frame"] == [n // 3]


def test_refuses_existing_destination(dataset: Path, tmp_path: Path) -> None:
    dest = tmp_path / "out"
    dest.mkdir()
    (dest / "keep.txt").write_text("x")
    rows = _rows_for(_lengths(dataset))
    with pytest.raises(FileExistsError):
        write_back(dataset, dest, rows)
    assert (dest / "keep.txt").is_file()
    write_back(dataset, dest, rows, overwrite=True)
    assert not (dest / "keep.txt").exists()
    assert (dest / "meta" / "info.json").is_file()
    with pytest.raises(DatasetError):
        write_back(dataset, dataset, rows, overwrite=True)
    with pytest.raises(DatasetError):  # already annotated
        write_back(dest, tmp_path / "again", rows)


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


# --- the official ``lerobot`` package (optional: ``pip install lerobot``; these tests skip without it) ---
#
# Checked against lerobot 0.4.4 (codebase v3.0). What it reads is summed up in the docstring of
# ``phaselabel.export.lerobot_writeback``.


def _items() -> list[SyntheticEpisode]:
    return [generate("pick_place", seed=0, fps=15.0), generate("navigate_then_pick", seed=1, fps=15.0)]


@pytest.fixture
def official(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Any:
    """``lerobot.datasets.lerobot_dataset``, never reaching the Hub and caching under ``tmp_path``."""
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")  # read when huggingface_hub is first imported ...
    module = pytest.importorskip("lerobot.datasets.lerobot_dataset")
    import datasets.config
    import huggingface_hub.constants

    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", True)  # ... and looked up at each call
    monkeypatch.setattr(datasets.config, "HF_DATASETS_CACHE", tmp_path / "hf-datasets-cache")
    return module


def _expected(ep: int, n: int) -> dict[int, tuple[str, str, str]]:
    """Per-stream labels that :func:`_rows_for` gives at some frames of an ``n``-frame episode."""
    half, third = n // 2, n // 3
    return {
        0: ("idle", f"approach: reach (cup{ep})", "hold: hold"),
        third - 1: ("idle", f"approach: reach (cup{ep})", "hold: hold"),
        third: ("idle", f"approach: reach (cup{ep})", ""),
        half: ("idle", f"grasp: pick (cup{ep})", ""),
        n - 1: ("idle", f"grasp: pick (cup{ep})", ""),
    }


_NEW_COLUMNS = [SUBTASK_INDEX, *ANNOTATION_COLUMNS.values(), *INDEX_COLUMNS.values()]


@pytest.mark.lerobot
def test_official_lerobot_loads_the_copy(official: Any, tmp_path: Path) -> None:
    torch = pytest.importorskip("torch")
    src = write_lerobot(_items(), tmp_path / "src", version="v3.0", layout="galaxea", videos=False)
    lengths = _lengths(src)
    dest = write_back(src, tmp_path / "out", _rows_for(lengths))
    orig = official.LeRobotDataset("local/src", root=src)
    ds = official.LeRobotDataset("local/annotated", root=dest)

    # frames and columns intact, the new columns declared
    assert len(ds) == len(orig) == sum(lengths.values())
    assert ds.num_episodes == len(lengths)
    assert list(ds.features) == [*orig.features, *_NEW_COLUMNS]
    for s in STREAMS:
        assert ds.features[ANNOTATION_COLUMNS[s]]["dtype"] == "string"
        assert ds.features[INDEX_COLUMNS[s]]["dtype"] == "int64"
    assert ds.features[SUBTASK_INDEX]["dtype"] == "int64"
    old_table, new_table = orig.hf_dataset.data, ds.hf_dataset.data
    assert new_table.column_names == [*old_table.column_names, *_NEW_COLUMNS]
    for name in old_table.column_names:
        assert new_table.column(name).to_pylist() == old_table.column(name).to_pylist(), name

    # lerobot resolves item["subtask"] as meta.subtasks.iloc[subtask_index]: row i must be subtask i
    subtasks = ds.meta.subtasks
    assert subtasks is not None
    assert [int(i) for i in subtasks["subtask_index"]] == list(range(len(subtasks)))
    texts = [str(t) for t in subtasks.index]

    for ep, n in lengths.items():
        start = int(ds.meta.episodes[ep]["dataset_from_index"])
        for frame, want in _expected(ep, n).items():
            item, before = ds[start + frame], orig[start + frame]
            assert (int(item["episode_index"]), int(item["frame_index"])) == (ep, frame)
            for key, value in before.items():
                assert torch.equal(item[key], value) if isinstance(value, torch.Tensor) else item[key] == value, key
            assert tuple(item[ANNOTATION_COLUMNS[s]] for s in STREAMS) == want, (ep, frame)
            for s, text in zip(STREAMS, want, strict=True):
                idx = int(item[INDEX_COLUMNS[s]])
                assert (idx == -1) if not text else (texts[idx] == text)
            assert item["subtask"] == combined_label(dict(zip(STREAMS, want, strict=True)))
            assert texts[int(item[SUBTASK_INDEX])] == item["subtask"]
        # the per-episode lists ride along in meta.episodes
        meta = ds.meta.episodes[ep]
        assert meta["subtasks/left"] == [f"approach: reach (cup{ep})", f"grasp: pick (cup{ep})"]
        assert meta["subtasks/left/from_frame"] == [0, n // 2]
        assert meta["subtasks/left/to_frame"] == [n // 2, n]
        assert meta["subtasks/right/to_frame"] == [n // 3]

    assert ds[0]["subtask"] == "base: idle | left: approach: reach (cup0) | right: hold: hold"
    # one episode only; a training batch collates the strings into lists
    one = official.LeRobotDataset("local/annotated", root=dest, episodes=[1])
    assert len(one) == lengths[1]
    assert one[0]["subtask"] == combined_label(dict(zip(STREAMS, _expected(1, lengths[1])[0], strict=True)))
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=4)))
    assert batch["subtask"] == [ds[0]["subtask"]] * 4
    assert batch[ANNOTATION_COLUMNS["left"]] == ["approach: reach (cup0)"] * 4
    assert tuple(batch[SUBTASK_INDEX].shape) == (4,)


@pytest.mark.lerobot
@pytest.mark.filterwarnings("ignore:The video decoding and encoding capabilities of torchvision:UserWarning")
def test_official_lerobot_decodes_the_copied_videos(official: Any, tmp_path: Path) -> None:
    # pyav: the default torchcodec backend needs FFmpeg's shared libraries (libavutil) on the system
    torch = pytest.importorskip("torch")
    pytest.importorskip("av")
    items = _items()
    src = write_lerobot(items, tmp_path / "src", version="v3.0", layout="galaxea", video_size=(32, 32))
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
    assert ds[start]["subtask"] == combined_label(dict(zip(STREAMS, _expected(1, lengths[1])[0], strict=True)))


@pytest.mark.lerobot
def test_official_converter_keeps_the_v21_annotations(official: Any, tmp_path: Path) -> None:
    convert = pytest.importorskip("lerobot.datasets.v30.convert_dataset_v21_to_v30")
    compat = pytest.importorskip("lerobot.datasets.backward_compatibility")
    src = write_lerobot(_items(), tmp_path / "src", version="v2.1", layout="galaxea", videos=False)
    lengths = _lengths(src)
    parent = tmp_path / "hub"
    dest = write_back(src, parent / "annotated", _rows_for(lengths))
    with pytest.raises(compat.BackwardCompatibilityError):  # lerobot 0.4 reads v3.0 only
        official.LeRobotDataset("local/annotated", root=dest)

    convert.convert_dataset("annotated", root=parent, push_to_hub=False)  # offline; the v2.1 copy -> annotated_old
    assert json.loads((dest / "meta" / "info.json").read_text())["codebase_version"] == "v3.0"
    ds = official.LeRobotDataset("local/annotated", root=dest)
    assert len(ds) == sum(lengths.values())
    assert all(name in ds.features for name in _NEW_COLUMNS)
    assert ds[0][ANNOTATION_COLUMNS["left"]] == "approach: reach (cup0)"
    assert ds.meta.episodes[0]["subtasks/left/from_frame"] == [0, lengths[0] // 2]
    # the converter rebuilds meta/ and leaves the subtask table behind ...
    assert ds.meta.subtasks is None
    assert "subtask" not in ds[0]
    # ... which write_back also wrote as parquet for this step
    shutil.copy2(parent / "annotated_old" / "meta" / "subtasks.parquet", dest / "meta" / "subtasks.parquet")
    ds = official.LeRobotDataset("local/annotated", root=dest)
    for ep, n in lengths.items():
        start = int(ds.meta.episodes[ep]["dataset_from_index"])
        for frame, want in _expected(ep, n).items():
            assert ds[start + frame]["subtask"] == combined_label(dict(zip(STREAMS, want, strict=True)))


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
