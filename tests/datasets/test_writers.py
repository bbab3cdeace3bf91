"""LeRobot dataset writers and the synthetic camera renderer (``phaselabel.testing.lerobot_writer`` / ``.render``)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
from numpy.typing import NDArray

from phaselabel.datasets.synthetic import SyntheticEpisode, generate
from phaselabel.errors import ConfigError, DatasetError
from phaselabel.testing.lerobot_writer import write_lerobot, write_sample
from phaselabel.testing.render import CAMERAS, render_frames

av = pytest.importorskip("av")

GALAXEA_VIDEOS = (
    "observation.images.head_rgb",
    "observation.images.head_right_rgb",
    "observation.images.left_wrist_rgb",
    "observation.images.right_wrist_rgb",
)
BEHAVIOR_VIDEOS = (
    "observation.images.rgb.head",
    "observation.images.rgb.left_wrist",
    "observation.images.rgb.right_wrist",
)
DEFAULTS = {"timestamp": pa.float32(), "frame_index": pa.int64(), "episode_index": pa.int64(), "index": pa.int64()}
SKILL_TYPES = {"navigation", "uncoordinated", "coordinated"}
ARM_RGB = {"left": (40, 110, 230), "right": (240, 130, 30)}


# ---------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def galaxea_items() -> list[SyntheticEpisode]:
    return [generate("navigate_then_pick", seed=0, fps=15.0), generate("bimanual_lift", seed=0, fps=15.0)]


@pytest.fixture(scope="module")
def behavior_items() -> list[SyntheticEpisode]:
    return [generate("pick_place", seed=0, fps=10.0), generate("handover", seed=1, fps=10.0)]


@pytest.fixture(scope="module")
def written(
    tmp_path_factory: pytest.TempPathFactory,
    galaxea_items: list[SyntheticEpisode],
    behavior_items: list[SyntheticEpisode],
) -> dict[tuple[str, str], Path]:
    """Every layout x version, written once: v3.0 Galaxea packs both episodes in one file, v3.0 BEHAVIOR splits."""
    base = tmp_path_factory.mktemp("datasets")
    return {
        ("galaxea", "v2.1"): write_lerobot(galaxea_items, base / "galaxea-v2.1", layout="galaxea", version="v2.1"),
        ("galaxea", "v3.0"): write_lerobot(galaxea_items, base / "galaxea-v3.0", layout="galaxea", version="v3.0"),
        ("behavior1k", "v2.1"): write_lerobot(
            behavior_items, base / "behavior1k-v2.1", layout="behavior1k", version="v2.1"
        ),
        ("behavior1k", "v3.0"): write_lerobot(
            behavior_items,
            base / "behavior1k-v3.0",
            layout="behavior1k",
            version="v3.0",
            episodes_per_file=1,
            chunks_size=1,
        ),
    }


COMBOS = [("galaxea", "v2.1"), ("galaxea", "v3.0"), ("behavior1k", "v2.1"), ("behavior1k", "v3.0")]


def _info(root: Path) -> dict[str, Any]:
    info: dict[str, Any] = json.loads((root / "meta" / "info.json").read_text(encoding="utf-8"))
    return info


def _jsonl(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]


def _decode(path: Path) -> NDArray[np.uint8]:
    with av.open(str(path)) as container:
        return np.stack([f.to_ndarray(format="rgb24") for f in container.decode(video=0)])


def _items(layout: str, galaxea: list[SyntheticEpisode], behavior: list[SyntheticEpisode]) -> list[SyntheticEpisode]:
    return galaxea if layout == "galaxea" else behavior


def _data_table(root: Path) -> pa.Table:
    files = sorted((root / "data").rglob("*.parquet"))
    tables = [pq.read_table(f) for f in files]
    table = pa.concat_tables(tables)
    return table.sort_by("index")


def _episode_rows(root: Path, version: str) -> list[dict[str, Any]]:
    if version == "v2.1":
        return _jsonl(root / "meta" / "episodes.jsonl")
    rows: list[dict[str, Any]] = pq.read_table(
        root / "meta" / "episodes" / "chunk-000" / "file-000.parquet"
    ).to_pylist()
    return rows


def _video_files(root: Path, info: dict[str, Any], version: str, key: str, row: dict[str, Any]) -> Path:
    if version == "v2.1":
        chunk = row["episode_index"] // info["chunks_size"]
        rel = info["video_path"].format(episode_chunk=chunk, video_key=key, episode_index=row["episode_index"])
    else:
        rel = info["video_path"].format(
            video_key=key, chunk_index=row[f"videos/{key}/chunk_index"], file_index=row[f"videos/{key}/file_index"]
        )
    return root / str(rel)


# ---------------------------------------------------------------- info.json
@pytest.mark.parametrize(("layout", "version"), COMBOS)
def test_info_fields_and_totals(
    written: dict[tuple[str, str], Path],
    galaxea_items: list[SyntheticEpisode],
    behavior_items: list[SyntheticEpisode],
    layout: str,
    version: str,
) -> None:
    root = written[layout, version]
    info = _info(root)
    items = _items(layout, galaxea_items, behavior_items)
    assert info["codebase_version"] == version
    assert info["robot_type"] == ("R1Lite" if layout == "galaxea" else "R1Pro")
    assert info["total_episodes"] == 2
    assert info["total_frames"] == sum(it.episode.n_frames for it in items)
    assert info["fps"] == int(items[0].episode.fps)
    assert info["splits"] == {"train": "0:2"}
    assert isinstance(info["chunks_size"], int)
    if version == "v2.1":
        tasks = _jsonl(root / "meta" / "tasks.jsonl")
        assert info["total_videos"] == 2 * (4 if layout == "galaxea" else 3)
        assert info["total_chunks"] == (1 if layout == "galaxea" else 2)
        if layout == "galaxea":
            assert info["data_path"] == "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
            assert info["video_path"] == "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
        else:
            assert info["chunks_size"] == 10000
            assert info["data_path"] == "data/task-{episode_chunk:04d}/episode_{episode_index:08d}.parquet"
            assert info["video_path"] == "videos/task-{episode_chunk:04d}/{video_key}/episode_{episode_index:08d}.mp4"
    else:
        tasks = [
            {"task_index": r["task_index"], "task": r["__index_level_0__"]}
            for r in pq.read_table(root / "meta" / "tasks.parquet").to_pylist()
        ]
        assert json.loads(pq.read_schema(root / "meta" / "tasks.parquet").metadata[b"pandas"])["index_columns"] == [
            "__index_level_0__"
        ]
        assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
        assert info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
        assert info["data_files_size_in_mb"] == 100
        assert info["video_files_size_in_mb"] == 500
        assert "total_chunks" not in info
    assert info["total_tasks"] == len(tasks) == len({t["task_index"] for t in tasks})
    features = info["features"]
    for key, dtype in (("timestamp", "float32"), ("frame_index", "int64"), ("index", "int64"), ("task_index", "int64")):
        assert features[key] == {"dtype": dtype, "shape": [1], "names": None}
    videos = GALAXEA_VIDEOS if layout == "galaxea" else BEHAVIOR_VIDEOS
    codec = "av1" if layout == "galaxea" else "hevc"
    for key in videos:
        ft = features[key]
        assert ft["dtype"] == "video"
        assert ft["names"] == ["height", "width", "channels"]
        height, width, channels = ft["shape"]
        assert channels == 3
        vi = ft["info"]
        assert vi["video.height"] == height and vi["video.width"] == width
        assert vi["video.codec"] == codec
        assert vi["video.pix_fmt"] == "yuv420p"
        assert vi["video.is_depth_map"] is False
        assert vi["video.channels"] == 3
        assert vi["has_audio"] is False
        assert float(vi["video.fps"]) == float(info["fps"])
    if layout == "galaxea":
        assert features["observation.state.left_arm"]["shape"] == [6]
        assert features["observation.state.left_ee_pose"]["shape"] == [7]
        assert features["observation.state.chassis.imu"]["shape"] == [10]
        assert features["action.chassis.velocities"]["shape"] == [6]
        assert features["observation.state.left_gripper"] == {
            "dtype": "float64",
            "shape": [1],
            "names": ["left_gripper"],
        }
        assert features["observation.images.head_rgb"]["shape"] == [96, 160, 3]
    else:
        assert features["observation.state"] == {"dtype": "float32", "shape": [256], "names": None}
        assert features["action"] == {"dtype": "float32", "shape": [23], "names": None}


# ---------------------------------------------------------------- parquet
@pytest.mark.parametrize(("layout", "version"), COMBOS)
def test_parquet_schema_and_rows(
    written: dict[tuple[str, str], Path],
    galaxea_items: list[SyntheticEpisode],
    behavior_items: list[SyntheticEpisode],
    layout: str,
    version: str,
) -> None:
    root = written[layout, version]
    info = _info(root)
    table = _data_table(root)
    schema = table.schema
    for key, ft in info["features"].items():
        if ft["dtype"] == "video":
            assert key not in schema.names
            continue
        typ = schema.field(key).type
        value = pa.from_numpy_dtype(np.dtype(ft["dtype"]))
        if ft["shape"] == [1]:
            assert typ == value, key  # shape-[1] features are plain scalar columns, as LeRobot writes them
        else:
            assert pa.types.is_fixed_size_list(typ), key
            assert typ.list_size == ft["shape"][0] and typ.value_type == value, key
    for key, typ in DEFAULTS.items():
        assert schema.field(key).type == typ
    assert b"huggingface" in pq.read_schema(next((root / "data").rglob("*.parquet"))).metadata
    items = _items(layout, galaxea_items, behavior_items)
    rows = _episode_rows(root, version)
    assert [r["length"] for r in rows] == [it.episode.n_frames for it in _ordered(layout, items)]
    index = table.column("index").to_numpy()
    np.testing.assert_array_equal(index, np.arange(info["total_frames"]))
    episode = table.column("episode_index").to_numpy()
    frame = table.column("frame_index").to_numpy()
    ts = table.column("timestamp").to_numpy()
    assert ts.dtype == np.float32
    for r in rows:
        mask = episode == r["episode_index"]
        assert int(mask.sum()) == r["length"]
        np.testing.assert_array_equal(frame[mask], np.arange(r["length"]))
        np.testing.assert_allclose(ts[mask], np.arange(r["length"]) / info["fps"], atol=0.5 / info["fps"])
    if layout == "galaxea":
        grip = table.column("observation.state.left_gripper").to_numpy()
        assert grip.min() >= 0.0 and grip.max() <= 100.0 and grip.max() - grip.min() > 20.0
        cmd = table.column("action.right_gripper").to_numpy()
        assert cmd.min() >= 0.0 and cmd.max() == pytest.approx(100.0)
        pose = np.stack(table.column("observation.state.left_ee_pose").to_numpy(zero_copy_only=False))
        np.testing.assert_allclose(np.linalg.norm(pose[:, 3:], axis=1), 1.0, atol=1e-9)
        chassis = np.stack(table.column("action.chassis.velocities").to_numpy(zero_copy_only=False))
        assert np.all(chassis[:, 3:] == 0.0) and np.abs(chassis[:, 0]).max() > 0.1
    else:
        state = np.stack(table.column("observation.state").to_numpy(zero_copy_only=False))
        action = np.stack(table.column("action").to_numpy(zero_copy_only=False))
        assert state.shape[1] == 256 and action.shape[1] == 23
        filled = np.zeros(256, dtype=bool)
        for a, b in ((152, 154), (157, 158), (158, 165), (186, 195), (197, 204), (225, 234), (236, 247), (253, 256)):
            filled[a:b] = True
        assert np.all(state[:, ~filled] == 0.0)
        np.testing.assert_allclose(np.linalg.norm(state[:, 189:193], axis=1), 1.0, atol=1e-5)
        assert state[:, 193:195].min() >= 0.0 and state[:, 193:195].max() <= 0.051
        for grip in (action[:, 14], action[:, 22]):
            assert grip.min() >= -1.0 and grip.max() == pytest.approx(1.0) and grip.min() < 0.0


def _ordered(layout: str, items: list[SyntheticEpisode]) -> list[SyntheticEpisode]:
    """Episodes in dataset order (BEHAVIOR-1K sorts by task id, i.e. scenario)."""
    if layout == "galaxea":
        return items
    from phaselabel.datasets.synthetic import SCENARIOS

    return sorted(items, key=lambda it: SCENARIOS.index(it.truth.scenario))


def test_v21_meta_files(written: dict[tuple[str, str], Path]) -> None:
    root = written["galaxea", "v2.1"]
    rows = _jsonl(root / "meta" / "episodes.jsonl")
    tasks = {t["task_index"]: t["task"] for t in _jsonl(root / "meta" / "tasks.jsonl")}
    stats = _jsonl(root / "meta" / "episodes_stats.jsonl")
    table = _data_table(root)
    assert [r["episode_index"] for r in rows] == [0, 1] == [s["episode_index"] for s in stats]
    for r, s in zip(rows, stats, strict=True):
        assert r["raw_file_name"].endswith(".mcap")
        assert r["tasks"][0] in tasks.values() and "@" not in r["tasks"][0]
        ft = s["stats"]
        assert ft["timestamp"]["count"] == [r["length"]]
        assert set(ft["observation.state.left_arm"]) == {"min", "max", "mean", "std", "count"}
        assert len(ft["observation.state.left_arm"]["mean"]) == 6
        assert len(ft["observation.state.left_gripper"]["mean"]) == 1
        head = np.array(ft["observation.images.head_rgb"]["mean"])
        assert head.shape == (3, 1, 1) and np.all((head > 0.0) & (head < 1.0))
        assert ft["observation.images.head_rgb"]["count"] == [max(100, int(r["length"] ** 0.75))]  # LeRobot sampling
        ep = table.filter(pc.equal(table.column("episode_index"), r["episode_index"]))
        coarse = set(ep.column("coarse_task_index").to_pylist())
        assert len(coarse) == 1 and tasks[coarse.pop()] == r["tasks"][0]
        quality = set(ep.column("quality_index").to_pylist()) | set(ep.column("coarse_quality_index").to_pylist())
        assert [tasks[q] for q in quality] == ["合格@qualified"]
        subtasks = ep.column("task_index").to_numpy()
        texts = [tasks[int(i)] for i in subtasks]
        assert all("@" in t for t in texts)
        changes = int(np.count_nonzero(np.diff(subtasks)))
        assert changes >= 2  # several subtasks per episode: boundaries where task_index changes
        assert set(texts) <= set(r["tasks"])
    all_texts = set(tasks.values())
    assert any("both hands" in t for t in all_texts)  # bimanual lift
    assert any(t.endswith("@move the base forward") for t in all_texts)  # navigate_then_pick


@pytest.mark.parametrize("layout", ["galaxea", "behavior1k"])
def test_v30_offsets(written: dict[tuple[str, str], Path], galaxea_items: list[SyntheticEpisode], layout: str) -> None:
    root = written[layout, "v3.0"]
    info = _info(root)
    rows = _episode_rows(root, "v3.0")
    fps = info["fps"]
    start = 0
    for r in rows:
        assert r["dataset_from_index"] == start
        assert r["dataset_to_index"] - r["dataset_from_index"] == r["length"]
        start = r["dataset_to_index"]
        assert r["stats/timestamp/count"] == [r["length"]]
        assert len(r["stats/observation.images." + ("head_rgb" if layout == "galaxea" else "rgb.head") + "/q50"]) == 3
        assert (r["meta/episodes/chunk_index"], r["meta/episodes/file_index"]) == (0, 0)
    assert start == info["total_frames"]
    videos = GALAXEA_VIDEOS if layout == "galaxea" else BEHAVIOR_VIDEOS
    for key in videos:
        by_file: dict[tuple[int, int], list[dict[str, Any]]] = {}
        for r in rows:
            by_file.setdefault((r[f"videos/{key}/chunk_index"], r[f"videos/{key}/file_index"]), []).append(r)
        for members in by_file.values():
            offset = 0
            for r in members:  # frame i of episode e is at from_timestamp(e) + i / fps in the packed file
                assert r[f"videos/{key}/from_timestamp"] == pytest.approx(offset / fps, abs=1e-9)
                assert r[f"videos/{key}/to_timestamp"] - r[f"videos/{key}/from_timestamp"] == pytest.approx(
                    r["length"] / fps, abs=1e-9
                )
                offset += r["length"]
            path = _video_files(root, info, "v3.0", key, members[0])
            with av.open(str(path)) as container:
                assert sum(1 for _ in container.decode(video=0)) == offset
    data = sorted(p.relative_to(root).as_posix() for p in (root / "data").rglob("*.parquet"))
    if layout == "galaxea":  # both episodes packed in one file, one row group each (as LeRobot)
        key = "observation.images.left_wrist_rgb"
        packed = _decode(_video_files(root, info, "v3.0", key, rows[1])).astype(np.float64)
        second = next(render_frames(galaxea_items[1], "left_wrist", width=96, height=96)).astype(np.float64)
        at = round(rows[1][f"videos/{key}/from_timestamp"] * fps)  # episode 1, frame 0
        assert np.abs(packed[at] - second).mean() < 4.0 < np.abs(packed[at - 1] - second).mean()
        assert data == ["data/chunk-000/file-000.parquet"]
        assert pq.ParquetFile(root / data[0]).metadata.num_row_groups == 2
        assert rows[1][f"videos/{GALAXEA_VIDEOS[0]}/from_timestamp"] == pytest.approx(rows[0]["length"] / fps)
    else:  # episodes_per_file=1, chunks_size=1: one file per chunk
        assert data == ["data/chunk-000/file-000.parquet", "data/chunk-001/file-000.parquet"]
        assert [(r["data/chunk_index"], r["data/file_index"]) for r in rows] == [(0, 0), (1, 0)]
        assert all(r[f"videos/{key}/from_timestamp"] == 0.0 for r in rows for key in videos)
    stats = json.loads((root / "meta" / "stats.json").read_text(encoding="utf-8"))
    assert stats["index"]["count"] == [info["total_frames"]]
    assert stats["index"]["min"] == [0] and stats["index"]["max"] == [info["total_frames"] - 1]
    assert {"q01", "q10", "q50", "q90", "q99"} <= set(stats["timestamp"])


# ---------------------------------------------------------------- videos
@pytest.mark.parametrize("layout", ["galaxea", "behavior1k"])
def test_v21_videos_frames_and_views(written: dict[tuple[str, str], Path], layout: str) -> None:
    root = written[layout, "v2.1"]
    info = _info(root)
    rows = _episode_rows(root, "v2.1")
    videos = GALAXEA_VIDEOS if layout == "galaxea" else BEHAVIOR_VIDEOS
    for r in rows:
        decoded = {}
        for key in videos:
            frames = _decode(_video_files(root, info, "v2.1", key, r))
            height, width, _ = info["features"][key]["shape"]
            assert frames.shape == (r["length"], height, width, 3)
            decoded[key] = frames.astype(np.float64)
            # the view changes over time: some frame differs clearly from the first
            assert np.abs(decoded[key] - decoded[key][:1]).mean(axis=(1, 2, 3)).max() > 3.0, key
        head, left, right = (decoded[k] for k in (videos[0], videos[-2], videos[-1]))
        assert np.abs(left - right).mean() > 10.0  # the wrist views differ
        colour = {k: v.mean(axis=(0, 1, 2)) for k, v in (("head", head), ("left", left), ("right", right))}
        assert np.abs(colour["head"] - colour["left"]).max() > 5.0
        assert np.abs(colour["head"] - colour["right"]).max() > 5.0
        if layout == "galaxea":  # the second head eye sees nearly, not exactly, the same
            other = decoded["observation.images.head_right_rgb"]
            assert 2.0 < np.abs(other - head).mean() < 25.0


def _finger_gap(frame: NDArray[np.uint8], arm: str) -> float:
    """Distance between the inner edges of the two fingers in a wrist frame, in image widths."""
    h, w, _ = frame.shape
    band = frame[int(0.6 * h) : int(0.85 * h)].astype(np.int32)
    target = np.array(ARM_RGB[arm])
    finger = (np.abs(band - target).max(axis=2) < 40).mean(axis=0) > 0.5
    cols = np.flatnonzero(finger)
    left, right = cols[cols < w / 2], cols[cols >= w / 2]
    assert left.size and right.size, "both fingers are visible"
    return float(right.min() - left.max()) / float(w)


def test_gripper_closing_changes_the_wrist_view(
    written: dict[tuple[str, str], Path], galaxea_items: list[SyntheticEpisode]
) -> None:
    root = written["galaxea", "v2.1"]
    info = _info(root)
    item = galaxea_items[0]
    close = next(e for e in item.truth.events if e.kind == "close")
    key = f"observation.images.{close.arm}_wrist_rgb"
    frames = _decode(_video_files(root, info, "v2.1", key, {"episode_index": 0}))
    fps = item.episode.fps
    before = frames[close.frame - 2]
    after = frames[min(close.frame + int(1.2 * fps), len(frames) - 1)]
    open_gap, closed_gap = _finger_gap(before, close.arm), _finger_gap(after, close.arm)
    assert open_gap - closed_gap > 0.08
    assert np.abs(after.astype(np.float64) - before).mean() > 5.0


# ---------------------------------------------------------------- BEHAVIOR-1K annotations
@pytest.mark.parametrize("version", ["v2.1", "v3.0"])
def test_behavior_annotations(written: dict[tuple[str, str], Path], version: str) -> None:
    root = written["behavior1k", version]
    rows = _episode_rows(root, version)
    assert [r["episode_index"] for r in rows] == [10, 10010]  # task_id * 10000 + n
    for r in rows:
        idx = r["episode_index"]
        path = root / f"annotations/task-{idx // 10000:04d}/episode_{idx:08d}.json"
        doc = json.loads(path.read_text(encoding="utf-8"))
        assert doc["meta_data"]["task_duration"] == r["length"]
        interrupted = 0
        for key, prefix in (("skill_annotation", "skill"), ("primitive_annotation", "primitive")):
            entries = doc[key]
            assert entries, key
            owned = np.zeros(r["length"], dtype=np.int64)
            for i, e in enumerate(entries):
                assert e[f"{prefix}_idx"] == i
                assert isinstance(e[f"{prefix}_description"], list) and all(
                    isinstance(d, str) for d in e[f"{prefix}_description"]
                )
                assert set(e[f"{prefix}_type"]) <= SKILL_TYPES
                assert isinstance(e["object_id"], list)
                fd = e["frame_duration"]
                spans = [fd] if isinstance(fd[0], int) else fd
                if not isinstance(fd[0], int):
                    assert len(fd) >= 2
                    interrupted += key == "skill_annotation"
                for a, b in spans:
                    assert isinstance(a, int) and isinstance(b, int) and 0 <= a < b <= r["length"]
                    owned[a:b] += 1
            assert owned.max() == 1  # sequential: no two entries share a frame
            firsts = [
                e["frame_duration"][0] if isinstance(e["frame_duration"][0], int) else e["frame_duration"][0][0]
                for e in entries
            ]
            assert firsts == sorted(firsts)
        assert interrupted >= 1
        skills = {d for e in doc["skill_annotation"] for d in e["skill_description"]}
        assert {"pick up from", "place on"} <= skills
    handover = json.loads((root / "annotations/task-0001/episode_00010010.json").read_text(encoding="utf-8"))
    kinds = {(e["skill_description"][0], e["skill_type"][0]) for e in handover["skill_annotation"]}
    assert ("hand over", "coordinated") in kinds


# ---------------------------------------------------------------- options and errors
def test_r1pro_without_videos(tmp_path: Path, galaxea_items: list[SyntheticEpisode]) -> None:
    root = write_lerobot(galaxea_items[:1], tmp_path / "pro", robot="r1pro", videos=False, chunks_size=1)
    info = _info(root)
    assert info["robot_type"] == "R1Pro"
    assert info["video_path"] is None and info["total_videos"] == 0
    assert not any(ft["dtype"] == "video" for ft in info["features"].values())
    assert not (root / "videos").exists()
    table = _data_table(root)
    for key in ("observation.state.left_arm", "action.right_arm", "observation.state.right_arm.velocities"):
        assert info["features"][key]["shape"] == [7]
        assert table.schema.field(key).type.list_size == 7
    q = np.stack(table.column("observation.state.left_arm").to_numpy(zero_copy_only=False))
    assert np.ptp(q[:, 6]) > 0.0  # the 7th joint moves with the arm


@pytest.mark.parametrize("layout", ["galaxea", "behavior1k"])
def test_v30_without_videos(tmp_path: Path, galaxea_items: list[SyntheticEpisode], layout: str) -> None:
    root = write_lerobot(galaxea_items, tmp_path / "v3", layout=layout, version="v3.0", videos=False)  # type: ignore[arg-type]
    info = _info(root)
    assert info["video_path"] is None
    assert not any(ft["dtype"] == "video" for ft in info["features"].values())
    rows = _episode_rows(root, "v3.0")
    assert not any(k.startswith("videos/") for k in rows[0])
    assert [r["data/file_index"] for r in rows] == [0, 0]


def test_missing_videos_are_declared_but_not_written(tmp_path: Path, galaxea_items: list[SyntheticEpisode]) -> None:
    """As in published sets: info.json and the statistics describe videos whose files are gone."""
    root = write_lerobot(galaxea_items, tmp_path / "gone", codec="h264", video_size=(32, 32), missing_videos=[0])
    info = _info(root)
    for key in GALAXEA_VIDEOS:
        assert info["features"][key]["info"]["video.codec"] == "h264"  # read from episode 1's file
        files = [root / info["video_path"].format(episode_chunk=0, video_key=key, episode_index=i) for i in (0, 1)]
        assert [f.is_file() for f in files] == [False, True]
    assert info["total_videos"] == 8
    stats = _jsonl(root / "meta" / "episodes_stats.jsonl")
    assert all(key in row["stats"] for row in stats for key in GALAXEA_VIDEOS)
    v3 = write_lerobot(
        galaxea_items, tmp_path / "gone3", version="v3.0", codec="h264", video_size=(32, 32), missing_videos=[0, 1]
    )
    assert not list(v3.rglob("*.mp4"))
    assert _info(v3)["features"][GALAXEA_VIDEOS[0]]["info"]["video.width"] == 32  # declared from the options
    with pytest.raises(ConfigError, match="can only be missing for all of them"):
        write_lerobot(galaxea_items, tmp_path / "mixed", version="v3.0", video_size=(32, 32), missing_videos=[1])


def test_video_size_and_codec_options(tmp_path: Path, galaxea_items: list[SyntheticEpisode]) -> None:
    item = galaxea_items[0]
    root = write_lerobot([item], tmp_path / "small", layout="behavior1k", codec="h264", video_size=(64, 48), gop_s=None)
    info = _info(root)
    for key in BEHAVIOR_VIDEOS:
        assert info["features"][key]["shape"] == [48, 64, 3]
        assert info["features"][key]["info"]["video.codec"] == "h264"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"layout": "behavior1k", "robot": "r1lite"}, "R1 Pro"),
        ({"version": "v2.0"}, "version"),
        ({"layout": "rlds"}, "layout"),
        ({"codec": "vp9"}, "codec"),
        ({"video_size": (63, 48)}, "video_size"),
        ({"episodes_per_file": 0}, "episodes_per_file"),
        ({"layout": "behavior1k", "chunks_size": 5}, "chunks_size"),
    ],
)
def test_bad_arguments(
    tmp_path: Path, galaxea_items: list[SyntheticEpisode], kwargs: dict[str, Any], match: str
) -> None:
    with pytest.raises(ConfigError, match=match):
        write_lerobot(galaxea_items[:1], tmp_path / "x", **kwargs)
    assert not (tmp_path / "x").exists()


def test_refuses_mixed_fps_empty_input_and_non_empty_root(
    tmp_path: Path, galaxea_items: list[SyntheticEpisode]
) -> None:
    with pytest.raises(ConfigError, match="same fps"):
        write_lerobot([galaxea_items[0], generate("pick_place", seed=0, fps=30.0)], tmp_path / "a", videos=False)
    with pytest.raises(ConfigError, match="at least one episode"):
        write_lerobot([], tmp_path / "b")
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "keep.txt").write_text("user data", encoding="utf-8")
    with pytest.raises(DatasetError, match="not empty"):
        write_lerobot(galaxea_items[:1], tmp_path / "c", videos=False)
    assert (tmp_path / "c" / "keep.txt").read_text(encoding="utf-8") == "user data"


def test_write_sample_is_small(tmp_path: Path) -> None:
    root = write_sample(tmp_path / "sample")
    size = sum(p.stat().st_size for p in root.rglob("*") if p.is_file())
    assert size < 5 * 1024 * 1024
    info = _info(root)
    assert (info["codebase_version"], info["total_episodes"], info["fps"]) == ("v2.1", 1, 15)
    assert info["total_frames"] == generate("kitchen", seed=0, fps=15.0).episode.n_frames
    assert len(list(root.rglob("*.mp4"))) == 4
    assert not list(root.rglob(".*"))  # no temporary files left behind


# ---------------------------------------------------------------- renderer
def _frames(item: SyntheticEpisode, camera: str, **size: int) -> Iterator[NDArray[np.uint8]]:
    return render_frames(item, camera, width=size.get("width", 96), height=size.get("height", 64))


def test_render_shapes_and_determinism(galaxea_items: list[SyntheticEpisode]) -> None:
    item = galaxea_items[0]
    for camera in CAMERAS:
        a = np.stack(list(_frames(item, camera)))
        assert a.shape == (item.episode.n_frames, 64, 96, 3) and a.dtype == np.uint8
        b = np.stack(list(_frames(item, camera)))
        np.testing.assert_array_equal(a, b)


def test_render_rejects_bad_arguments(galaxea_items: list[SyntheticEpisode]) -> None:
    with pytest.raises(ConfigError, match="unknown camera"):
        next(render_frames(galaxea_items[0], "top", width=32, height=32))
    with pytest.raises(ConfigError, match="width"):
        next(render_frames(galaxea_items[0], "head", width=8, height=32))


def test_held_object_moves_with_the_hand() -> None:
    item = generate("pick_place", seed=0, fps=15.0)
    rows = [r for arm in ("left", "right") for r in item.truth.labels[arm] if r.label == "hold" and r.target == "cup"]
    hold = rows[0]
    frames = np.stack(list(render_frames(item, "head", width=160, height=96))).astype(np.int32)
    red = (frames[..., 0] > 180) & (frames[..., 1] < 80) & (frames[..., 2] < 90)  # the cup

    def centre(t: int) -> NDArray[np.float64]:
        ys, xs = np.nonzero(red[t])
        assert xs.size, f"the cup is visible at frame {t}"
        return np.array([xs.mean(), ys.mean()])

    fps = item.episode.fps
    start, end = int(np.ceil(hold.start_s * fps)), int(hold.end_s * fps) - 1
    assert np.linalg.norm(centre(end) - centre(start)) > 5.0  # carried with the gripper
    np.testing.assert_allclose(centre(0), centre(start), atol=2.0)  # at rest until picked up
