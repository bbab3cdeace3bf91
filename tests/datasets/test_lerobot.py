"""LeRobot v2.1 / v3.0 reading through field mappings: the real SO-101 recording and tiny datasets built here.

The tiny datasets follow the documented layouts (``/work/shared/DATASETS.md``) and the way the
LeRobot writer stores columns: vectors as fixed-size (v3.0) or plain (v2.1) lists, shape-[1]
features as scalar columns, float32 timestamps, ``meta/tasks.parquet`` with the task text as the
pandas index.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from phaselabel.config import EpisodeConfig
from phaselabel.datasets.behavior import load_annotation_file, open_behavior1k, parse_annotations
from phaselabel.datasets.galaxea import open_galaxea
from phaselabel.datasets.lerobot import SUPPORTED_VERSIONS, LeRobotDataset, open_lerobot
from phaselabel.datasets.lerobot_meta import near_path
from phaselabel.datasets.mapping import builtin_profile, load_mapping, parse_mapping
from phaselabel.errors import ConfigError, DatasetError, EpisodeError
from phaselabel.export.episode import phases_extra
from phaselabel.segment.pipeline import segment_episode
from support.named_datasets import write_dataset

SO_NAMES = [
    "shoulder_pan.pos",
    "shoulder_lift.pos",
    "elbow_flex.pos",
    "wrist_flex.pos",
    "wrist_roll.pos",
    "gripper.pos",
]
SO101_TASK = "Pick the orange cube and place it in the box"


def _so101_root() -> Path | None:
    name = "lerobot-v3-so101-record-test"
    here = Path(__file__).resolve()
    candidates = [
        os.environ.get("PHASELABEL_SO101_FIXTURE", ""),
        str(here.parents[1] / "fixtures" / name),
        str(here.parents[2] / "shared" / "fixtures" / name),
        str(here.parents[3] / "shared" / "fixtures" / name),
    ]
    return next((Path(c) for c in candidates if c and (Path(c) / "meta" / "info.json").is_file()), None)


SO101 = _so101_root()
needs_so101 = pytest.mark.skipif(SO101 is None, reason="the SO-101 LeRobot v3.0 fixture is not available")


# ---------------------------------------------------------------------- writing helpers
def _json(path: Path, obj: object) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, ensure_ascii=False, indent=2), encoding="utf-8")


def _jsonl(path: Path, rows: Sequence[object]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(json.dumps(r, ensure_ascii=False) + "\n" for r in rows), encoding="utf-8")


def _fixed(values: np.ndarray, typ: pa.DataType | None = None) -> pa.Array:
    """A fixed-size-list column (how LeRobot v3.0 stores vectors)."""
    values = np.asarray(values)
    flat = pa.array(values.reshape(-1), type=typ or pa.float64())
    return pa.FixedSizeListArray.from_arrays(flat, values.shape[1])


def _listed(values: np.ndarray, typ: pa.DataType | None = None) -> pa.Array:
    """A plain list column (how v2.1 datasets written through HF datasets often store vectors)."""
    return pa.array([list(map(float, row)) for row in np.asarray(values)], type=pa.list_(typ or pa.float64()))


def _feature(dtype: str, shape: Sequence[int | None], names: object = None) -> dict[str, Any]:
    return {"dtype": dtype, "shape": list(shape), "names": names}


def _video_feature(height: int, width: int, fps: float) -> dict[str, Any]:
    return {
        "dtype": "video",
        "shape": [height, width, 3],
        "names": ["height", "width", "channels"],
        "info": {"video.height": height, "video.width": width, "video.codec": "av1", "video.fps": fps},
    }


def _write_parquet(path: Path, columns: dict[str, pa.Array], *, row_group_size: int | None = None) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table(columns), path, row_group_size=row_group_size, compression="none", use_dictionary=False)


def _ramp(t: int, start: int, end: int, a: float, b: float) -> np.ndarray:
    """(T,) a until ``start``, a smooth move to b until ``end``, then b."""
    u = np.clip((np.arange(t) - start) / max(end - start, 1), 0.0, 1.0)
    return a + (b - a) * (10 * u**3 - 15 * u**4 + 6 * u**5)


def _corrupt_column(path: Path, column: str) -> None:
    """Overwrite every page of one column with garbage, keeping the footer (and other columns) intact."""
    md = pq.ParquetFile(path).metadata
    data = bytearray(path.read_bytes())
    for rg in range(md.num_row_groups):
        group = md.row_group(rg)
        for j in range(group.num_columns):
            chunk = group.column(j)
            if chunk.path_in_schema == column or chunk.path_in_schema.startswith(column + "."):
                start = chunk.data_page_offset
                data[start : start + chunk.total_compressed_size] = b"\xff" * chunk.total_compressed_size
    path.write_bytes(bytes(data))


@pytest.fixture
def video_calls(monkeypatch: pytest.MonkeyPatch) -> list[tuple[Path, dict[str, Any]]]:
    """Replace the reader's ``VideoFrameSource`` with a recorder of ``VideoFrameSource(...)`` calls."""
    calls: list[tuple[Path, dict[str, Any]]] = []

    class RecordingFrameSource:
        def __init__(self, path: Path, **kwargs: Any) -> None:
            calls.append((Path(path), kwargs))

        def frames_at(self, times_s: Sequence[float]) -> list[np.ndarray]:
            raise AssertionError("no frame should be decoded while loading")

    monkeypatch.setattr("phaselabel.datasets.lerobot.VideoFrameSource", RecordingFrameSource)
    return calls


@pytest.fixture
def read_table_calls(monkeypatch: pytest.MonkeyPatch) -> list[dict[str, Any]]:
    """Record every ``pyarrow.parquet.read_table`` call (path, columns, filters)."""
    calls: list[dict[str, Any]] = []
    original: Callable[..., pa.Table] = pq.read_table

    def spy(source: Any, *args: Any, **kwargs: Any) -> pa.Table:
        calls.append({"path": Path(source), "columns": kwargs.get("columns"), "filters": kwargs.get("filters")})
        return original(source, *args, **kwargs)

    monkeypatch.setattr(pq, "read_table", spy)
    return calls


# ---------------------------------------------------------------------- Galaxea-like v2.1
GALAXEA_TASKS = ["null", "拿起杯子@Pick up the cup", "放下杯子@Put down the cup", "整理桌面@Tidy the table"]


def make_galaxea(
    root: Path,
    *,
    lengths: Sequence[int] = (90, 96),
    arm_width: int = 6,
    fps: float = 15.0,
    state_chassis: bool = False,
    gripper_as_list: bool = False,
    videos: Sequence[int] = (0,),
) -> Path:
    """A Galaxea Open-World style LeRobot v2.1 dataset; the left gripper closes at frame 45 of every episode."""
    f64 = "float64"
    features: dict[str, Any] = {
        "observation.state.left_arm": _feature(f64, [arm_width]),
        "observation.state.right_arm": _feature(f64, [arm_width]),
        "observation.state.left_ee_pose": _feature(f64, [7]),
        "observation.state.right_ee_pose": _feature(f64, [7]),
        "observation.state.left_gripper": _feature(f64, [1]),
        "observation.state.right_gripper": _feature(f64, [1]),
        "observation.state.torso": _feature(f64, [4]),
        "action.left_gripper": _feature(f64, [1]),
        "action.right_gripper": _feature(f64, [1]),
        "action.chassis.velocities": _feature(f64, [6]),
        "observation.images.head_rgb": _video_feature(720, 1280, fps),
        "observation.images.left_wrist_rgb": _video_feature(720, 1280, fps),
        "timestamp": _feature("float32", [1]),
        "frame_index": _feature("int64", [1]),
        "episode_index": _feature("int64", [1]),
        "index": _feature("int64", [1]),
        "task_index": _feature("int64", [1]),
        "coarse_task_index": _feature("int64", [1]),
    }
    if state_chassis:
        features["observation.state.chassis.velocities"] = _feature(f64, [3])
    _json(
        root / "meta/info.json",
        {
            "codebase_version": "v2.1",
            "robot_type": "R1Lite",
            "total_episodes": len(lengths),
            "total_frames": int(sum(lengths)),
            "chunks_size": 1000,
            "fps": fps,
            "splits": {"train": f"0:{len(lengths)}"},
            "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
            "video_path": "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4",
            "features": features,
        },
    )
    _jsonl(root / "meta/tasks.jsonl", [{"task_index": i, "task": t} for i, t in enumerate(GALAXEA_TASKS)])
    episodes = []
    offset = 0
    for e, t in enumerate(lengths):
        frames = np.arange(t)
        left_x = _ramp(t, 20, 50, 0.30, 0.60)
        left_pose = np.stack([left_x, np.full(t, 0.2), np.full(t, 0.9), *np.tile([[0.0], [0.0], [0.0], [1.0]], t)], 1)
        right_pose = np.tile([0.3, -0.2, 0.9, 0.0, 0.0, 0.0, 1.0], (t, 1))
        arm = np.zeros((t, arm_width))
        arm[:, 0] = _ramp(t, 20, 50, 0.0, 0.8)
        grip_cmd = _ramp(t, 45, 50, 100.0, 0.0)
        grip_state = _ramp(t, 47, 53, 100.0, 30.0)
        chassis = np.zeros((t, 6))
        chassis[:, 0] = np.where((frames >= 60) & (frames < 80), 0.2, 0.0)
        task_index = np.select([frames < 10, frames < 50, frames < 80], [0, 1, 2], 0)
        cols: dict[str, pa.Array] = {
            "observation.state.left_arm": _listed(arm),
            "observation.state.right_arm": _listed(np.zeros((t, arm_width))),
            "observation.state.left_ee_pose": _fixed(left_pose),
            "observation.state.right_ee_pose": _fixed(right_pose),
            "observation.state.left_gripper": _fixed(grip_state[:, None]),
            "observation.state.right_gripper": _fixed(np.full((t, 1), 100.0)),
            "observation.state.torso": _fixed(np.zeros((t, 4))),
            "action.left_gripper": _fixed(grip_cmd[:, None]) if gripper_as_list else pa.array(grip_cmd),
            "action.right_gripper": _fixed(np.full((t, 1), 100.0)) if gripper_as_list else pa.array(np.full(t, 100.0)),
            "action.chassis.velocities": _fixed(chassis),
            "timestamp": pa.array((frames / fps).astype(np.float32)),
            "frame_index": pa.array(frames, type=pa.int64()),
            "episode_index": pa.array(np.full(t, e), type=pa.int64()),
            "index": pa.array(offset + frames, type=pa.int64()),
            "task_index": pa.array(task_index, type=pa.int64()),
            "coarse_task_index": pa.array(np.full(t, 3), type=pa.int64()),
        }
        if state_chassis:
            cols["observation.state.chassis.velocities"] = _fixed(chassis[:, :3] * 0.5)
        _write_parquet(root / f"data/chunk-000/episode_{e:06d}.parquet", cols)
        episodes.append({"episode_index": e, "tasks": GALAXEA_TASKS[1:], "length": t, "raw_file_name": f"r{e}.mcap"})
        offset += t
        if e in videos:
            for key in ("observation.images.head_rgb", "observation.images.left_wrist_rgb"):
                video = root / f"videos/chunk-000/{key}/episode_{e:06d}.mp4"
                video.parent.mkdir(parents=True, exist_ok=True)
                video.write_bytes(b"\x00" * 16)
    _jsonl(root / "meta/episodes.jsonl", episodes)
    return root


def test_galaxea_loads_every_stream(tmp_path: Path, video_calls: list[tuple[Path, dict[str, Any]]]) -> None:
    ds = open_galaxea(make_galaxea(tmp_path / "galaxea_task"))
    assert isinstance(ds, LeRobotDataset) and ds.version == "v2.1" and ds.fps == 15.0
    assert ds.indices() == [0, 1]
    ep = ds.load(0)
    assert ep.episode_id == "galaxea_task/episode_000000" and ep.episode_index == 0
    assert ep.n_frames == 90 and ep.timestamps.dtype == np.float64
    np.testing.assert_allclose(ep.timestamps, np.arange(90) / 15.0, atol=1e-6)
    assert ep.left_ee is not None and ep.left_ee.shape == (90, 3)
    np.testing.assert_allclose(ep.left_ee[[0, -1], 0], [0.30, 0.60])
    assert ep.left_ee_quat is not None and np.allclose(ep.left_ee_quat, [0.0, 0.0, 0.0, 1.0])
    assert ep.left_arm_q is not None and ep.left_arm_q.shape == (90, 6)
    assert ep.left_gripper is not None and ep.left_gripper[0] == 1.0 and ep.left_gripper[-1] == 0.0
    assert ep.left_gripper_state is not None and ep.left_gripper_state[-1] == pytest.approx(30.0)
    assert ep.right_gripper is not None and np.all(ep.right_gripper == 1.0)
    assert ep.base_measured == "velocity" and ep.base_velocity is not None
    assert ep.base_velocity[65, 0] == pytest.approx(0.2) and ep.base_velocity[30, 0] == 0.0
    assert ep.torso is not None and ep.torso.shape == (90, 4)
    assert ep.task == "Tidy the table"
    assert ep.arm_signal("left") == "ee"
    # cameras: lazily created with the episode's time range; missing videos are skipped
    assert set(ep.cameras) == {"head", "left_wrist"}
    (head_path, head_kwargs), _ = video_calls
    assert head_path == tmp_path / "galaxea_task/videos/chunk-000/observation.images.head_rgb/episode_000000.mp4"
    assert head_kwargs == {
        "fps": 15.0,
        "offset_s": 0.0,
        "duration_s": pytest.approx(6.0),
        "dataset": "galaxea_task",
        "episode": 0,
        "key": "observation.images.head_rgb",
    }
    assert ds.load(1).cameras == {}


def test_galaxea_reference_annotations(tmp_path: Path) -> None:
    ep = open_galaxea(make_galaxea(tmp_path / "g")).load(0)
    subtasks = [(r.start_s, r.end_s, r.text) for r in ep.reference if r.level == "subtask"]
    assert subtasks == [
        (pytest.approx(10 / 15), pytest.approx(50 / 15), "Pick up the cup"),
        (pytest.approx(50 / 15), pytest.approx(80 / 15), "Put down the cup"),
    ]
    tasks = [(r.start_s, r.end_s, r.text) for r in ep.reference if r.level == "task"]
    assert tasks == [(0.0, pytest.approx(90 / 15), "Tidy the table")]


@pytest.mark.parametrize("arm_width", [6, 7])
def test_galaxea_r1_lite_and_pro_widths(tmp_path: Path, arm_width: int) -> None:
    ep = open_galaxea(make_galaxea(tmp_path / "g", lengths=(60,), arm_width=arm_width)).load(0)
    assert ep.left_arm_q is not None and ep.left_arm_q.shape == (60, arm_width)


def test_wrong_vector_width_is_a_dataset_error(tmp_path: Path) -> None:
    ds = open_galaxea(make_galaxea(tmp_path / "g", lengths=(60,), arm_width=5))
    with pytest.raises(
        DatasetError, match=r"left_arm_q <- observation\.state\.left_arm.*5 values.*needs 6 or 7"
    ) as err:
        ds.load(0)
    assert err.value.dataset == "g" and err.value.episode == 0 and err.value.field == "observation.state.left_arm"


def test_base_velocity_prefers_the_measured_column(tmp_path: Path) -> None:
    ep = open_galaxea(make_galaxea(tmp_path / "g", lengths=(90,), state_chassis=True)).load(0)
    assert ep.base_velocity is not None and ep.base_velocity[65, 0] == pytest.approx(0.1)


def test_scalar_and_list_shape_one_columns_read_the_same(tmp_path: Path) -> None:
    scalar = open_galaxea(make_galaxea(tmp_path / "s", lengths=(60,))).load(0)
    listed = open_galaxea(make_galaxea(tmp_path / "l", lengths=(60,), gripper_as_list=True)).load(0)
    assert scalar.left_gripper is not None and listed.left_gripper is not None
    np.testing.assert_array_equal(scalar.left_gripper, listed.left_gripper)
    table = pq.read_table(tmp_path / "s/data/chunk-000/episode_000000.parquet", columns=["action.left_gripper"])
    assert pa.types.is_floating(table.schema.field("action.left_gripper").type)


def test_galaxea_gripper_event_from_the_command(tmp_path: Path) -> None:
    ep = open_galaxea(make_galaxea(tmp_path / "g", lengths=(90,))).load(0)
    events = [(e.arm, e.kind, e.frame) for e in segment_episode(ep).events]
    assert events == [("left", "close", 46)]  # the command leaves 100 at frame 46 (smooth ramp from 45)


def test_missing_and_truncated_files_fail_only_their_episode(tmp_path: Path) -> None:
    root = make_galaxea(tmp_path / "g", lengths=(60, 60, 60))
    (root / "data/chunk-000/episode_000001.parquet").unlink()
    bad = root / "data/chunk-000/episode_000002.parquet"
    bad.write_bytes(bad.read_bytes()[: bad.stat().st_size // 2])
    ds = open_galaxea(root)
    with pytest.raises(DatasetError, match=r"data file data/chunk-000/episode_000001\.parquet is missing") as missing:
        ds.load(1)
    assert missing.value.episode == 1 and missing.value.dataset == "g"
    with pytest.raises(DatasetError, match=r"cannot read parquet file data/chunk-000/episode_000002\.parquet") as cut:
        ds.load(2)
    assert cut.value.field == "data/chunk-000/episode_000002.parquet"
    assert ds.load(0).n_frames == 60


def test_corrupt_mapped_column_is_a_dataset_error(tmp_path: Path) -> None:
    root = make_galaxea(tmp_path / "g", lengths=(60, 60))
    _corrupt_column(root / "data/chunk-000/episode_000001.parquet", "observation.state.left_ee_pose")
    ds = open_galaxea(root)
    with pytest.raises(DatasetError, match="truncated or corrupt"):
        ds.load(1)
    assert ds.load(0).n_frames == 60


def test_episode_not_in_dataset(tmp_path: Path) -> None:
    ds = open_galaxea(make_galaxea(tmp_path / "g", lengths=(60, 60)))
    with pytest.raises(DatasetError, match=r"no episode 7 in the dataset \(2 episodes, indices 0\.\.1\)") as err:
        ds.load(7)
    assert err.value.episode == 7 and err.value.field == "episode_index"


def test_missing_column_lists_similar_columns(tmp_path: Path) -> None:
    root = make_galaxea(tmp_path / "g", lengths=(60,))
    mapping = parse_mapping(
        {"left_arm_q": {"column": "observation.state.left_arms"}, "left_gripper": {"column": "action.left_grip"}},
        origin="test mapping",
    )
    with pytest.raises(DatasetError, match=r"left_arm_q: column 'observation\.state\.left_arms' not in") as err:
        open_lerobot(root, mapping=mapping).load(0)
    msg = str(err.value)
    assert "similar columns: " in msg and "observation.state.left_arm" in msg and "test mapping" in msg
    assert err.value.field == "observation.state.left_arms"


def test_optional_stream_is_skipped_when_absent(tmp_path: Path) -> None:
    root = make_galaxea(tmp_path / "g", lengths=(60,))
    mapping = parse_mapping(
        {
            "left_arm_q": {"column": "observation.state.left_arm"},
            "torso": {"column": "observation.state.spine", "optional": True},
        },
        origin="m",
    )
    ep = open_lerobot(root, mapping=mapping).load(0)
    assert ep.torso is None and ep.left_arm_q is not None


def _rewrite_column(path: Path, name: str, array: pa.Array) -> None:
    table = pq.read_table(path)
    table = table.set_column(table.column_names.index(name), name, array)
    pq.write_table(table, path)


def test_nan_run_in_state_is_an_episode_error(tmp_path: Path) -> None:
    root = make_galaxea(tmp_path / "g", lengths=(60, 60))
    path = root / "data/chunk-000/episode_000001.parquet"
    pose = np.array(pq.read_table(path)["observation.state.left_ee_pose"].to_pylist())
    pose[20:35, 0] = np.nan
    _rewrite_column(path, "observation.state.left_ee_pose", _fixed(pose))
    ds = open_galaxea(root)
    with pytest.raises(EpisodeError, match="15 consecutive NaN") as err:
        ds.load(1)
    assert err.value.episode_id == "g/episode_000001" and err.value.field == "left_ee"
    lenient = open_galaxea(root, config=EpisodeConfig(max_nan_gap_s=2.0)).load(1)
    assert lenient.left_ee is not None and np.isfinite(lenient.left_ee).all() and lenient.repairs
    assert ds.load(0).n_frames == 60


def test_non_monotonic_timestamps_are_an_episode_error(tmp_path: Path) -> None:
    root = make_galaxea(tmp_path / "g", lengths=(60,))
    path = root / "data/chunk-000/episode_000000.parquet"
    ts = np.arange(60, dtype=np.float32) / 15
    ts[[30, 31]] = ts[[31, 30]]
    _rewrite_column(path, "timestamp", pa.array(ts))
    with pytest.raises(EpisodeError, match="strictly increasing; decreasing at frame 31") as err:
        open_galaxea(root).load(0)
    assert err.value.field == "timestamps" and "g/episode_000000" in str(err.value)


def test_column_projection_reads_only_mapped_columns(tmp_path: Path, read_table_calls: list[dict[str, Any]]) -> None:
    root = make_galaxea(tmp_path / "g", lengths=(60,))
    _corrupt_column(root / "data/chunk-000/episode_000000.parquet", "action.chassis.velocities")
    mapping = parse_mapping(
        {
            "left_ee": {"column": "observation.state.left_ee_pose", "slice": [0, 3]},
            "left_gripper": {"column": "action.left_gripper", "closed": 0.0, "open": 100.0},
            "reference": [{"column": "task_index", "split": "@", "ignore": ["null"]}],
        },
        origin="m",
    )
    ep = open_lerobot(root, mapping=mapping).load(0)  # the corrupt, unmapped column is never read
    assert ep.left_ee is not None and [r.text for r in ep.reference] == ["Pick up the cup", "Put down the cup"]
    data_reads = [c for c in read_table_calls if c["path"].suffix == ".parquet" and "data" in c["path"].parts]
    assert [c["columns"] for c in data_reads] == [
        ["timestamp", "observation.state.left_ee_pose", "action.left_gripper", "task_index"]
    ]
    with pytest.raises((OSError, pa.ArrowException)):
        pq.read_table(root / "data/chunk-000/episode_000000.parquet")


# ---------------------------------------------------------------------- generic v3.0, several episodes per file
V3_TASKS = ["Pick the cube", "Stack the cubes"]


def make_v3(root: Path, *, lengths: Sequence[int] = (40, 50, 30), fps: float = 30.0) -> Path:
    """A LeRobot v3.0 dataset: episodes 0 and 1 packed in file-000 (one row group each), episode 2 in file-001."""
    state_feature = _feature("float32", [6], SO_NAMES)
    features = {
        "action": state_feature,
        "observation.state": state_feature,
        "observation.junk": _feature("float32", [3], ["a", "b", "c"]),
        "observation.images.top": _video_feature(480, 640, fps),
        "timestamp": _feature("float32", [1]),
        "frame_index": _feature("int64", [1]),
        "episode_index": _feature("int64", [1]),
        "index": _feature("int64", [1]),
        "task_index": _feature("int64", [1]),
    }
    _json(
        root / "meta/info.json",
        {
            "codebase_version": "v3.0",
            "robot_type": "so101_follower",
            "total_episodes": len(lengths),
            "total_frames": int(sum(lengths)),
            "total_tasks": len(V3_TASKS),
            "chunks_size": 1000,
            "data_files_size_in_mb": 100,
            "video_files_size_in_mb": 500,
            "fps": fps,
            "splits": {"train": f"0:{len(lengths)}"},
            "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
            "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
            "features": features,
        },
    )
    files = {0: [0, 1], 1: [2]}
    task_of = {0: 0, 1: 1, 2: 0}
    rows: list[dict[str, Any]] = []
    global_index = 0
    for file_index, eps in files.items():
        parts: dict[str, list[np.ndarray]] = {k: [] for k in ("action", "state", "junk", "ts", "fi", "ei", "ix", "ti")}
        video_time = 0.0
        for e in eps:
            t = lengths[e]
            frames = np.arange(t)
            joints = np.stack([_ramp(t, 5, 25, -20.0 + 3 * j, 30.0 - 2 * j) for j in range(5)], 1)
            gripper = _ramp(t, 10, 14, 2.0, 40.0) - _ramp(t, 24, 28, 0.0, 38.0)
            state = np.column_stack([joints, gripper])
            parts["state"].append(state)
            parts["action"].append(state + 0.5)
            parts["junk"].append(np.zeros((t, 3)))
            parts["ts"].append((frames / fps).astype(np.float32))
            parts["fi"].append(frames)
            parts["ei"].append(np.full(t, e))
            parts["ix"].append(global_index + frames)
            parts["ti"].append(np.full(t, task_of[e]))
            rows.append(
                {
                    "episode_index": e,
                    "tasks": [V3_TASKS[task_of[e]]],
                    "length": t,
                    "data/chunk_index": 0,
                    "data/file_index": file_index,
                    "dataset_from_index": global_index,
                    "dataset_to_index": global_index + t,
                    "videos/observation.images.top/chunk_index": 0,
                    "videos/observation.images.top/file_index": file_index,
                    "videos/observation.images.top/from_timestamp": video_time,
                    "videos/observation.images.top/to_timestamp": video_time + t / fps,
                    "stats/observation.state/min": state.min(0).tolist(),
                    "stats/observation.state/max": state.max(0).tolist(),
                    "meta/episodes/chunk_index": 0,
                    "meta/episodes/file_index": 0,
                }
            )
            global_index += t
            video_time += t / fps
        cat = {k: np.concatenate(v) for k, v in parts.items()}
        _write_parquet(
            root / f"data/chunk-000/file-{file_index:03d}.parquet",
            {
                "action": _fixed(cat["action"], pa.float32()),
                "observation.state": _fixed(cat["state"], pa.float32()),
                "observation.junk": _fixed(cat["junk"], pa.float32()),
                "timestamp": pa.array(cat["ts"], type=pa.float32()),
                "frame_index": pa.array(cat["fi"], type=pa.int64()),
                "episode_index": pa.array(cat["ei"], type=pa.int64()),
                "index": pa.array(cat["ix"], type=pa.int64()),
                "task_index": pa.array(cat["ti"], type=pa.int64()),
            },
            row_group_size=min(lengths),
        )
        video = root / f"videos/observation.images.top/chunk-000/file-{file_index:03d}.mp4"
        video.parent.mkdir(parents=True, exist_ok=True)
        video.write_bytes(b"\x00" * 16)
    episodes = pa.Table.from_pylist(rows)
    (root / "meta/episodes/chunk-000").mkdir(parents=True, exist_ok=True)
    pq.write_table(episodes, root / "meta/episodes/chunk-000/file-000.parquet")
    pandas_meta = {
        "index_columns": ["__index_level_0__"],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64"},
            {"name": None, "field_name": "__index_level_0__", "pandas_type": "unicode"},
        ],
    }
    tasks = pa.table(
        {"task_index": pa.array(range(len(V3_TASKS)), type=pa.int64()), "__index_level_0__": pa.array(V3_TASKS)}
    ).replace_schema_metadata({"pandas": json.dumps(pandas_meta)})
    pq.write_table(tasks, root / "meta/tasks.parquet")
    all_state = np.concatenate([np.array(r["stats/observation.state/min"]) for r in rows])
    _json(
        root / "meta/stats.json",
        {
            "observation.state": {"min": [-20.0, -17.0, -14.0, -11.0, -8.0, 2.0], "max": [30.0, 28.0, 26, 24, 22, 40]},
            "action": {"min": [-19.5, -16.5, -13.5, -10.5, -7.5, 2.5], "max": [30.5, 28.5, 26.5, 24.5, 22.5, 40.5]},
            "_unused": {"min": all_state.min().item()},
        },
    )
    return root


def test_v3_packed_file_loads_each_episode(tmp_path: Path, read_table_calls: list[dict[str, Any]]) -> None:
    ds = open_lerobot(make_v3(tmp_path / "packed"))
    assert ds.version == "v3.0" and ds.indices() == [0, 1, 2] and ds.fps == 30.0
    ep = ds.load(1)
    assert ep.n_frames == 50 and ep.task == "Stack the cubes"
    np.testing.assert_allclose(ep.timestamps, np.arange(50) / 30.0, atol=1e-6)
    assert ep.right_arm_q is not None and ep.arm_signal("right") == "joints" and ep.left_arm_q is None
    np.testing.assert_allclose(ep.right_arm_q[0], np.deg2rad([-20.0, -17.0, -14.0, -11.0, -8.0]), rtol=1e-6)
    assert ep.right_gripper is not None and 0.0 <= ep.right_gripper.min() and ep.right_gripper.max() <= 1.0
    # the measured gripper is normalised with the command's ends: the min/max of action and state together
    assert ds.mapping.right_gripper_state is not None and ds.mapping.right_gripper_state.closed == 2.0
    assert ds.mapping.right_gripper_state.open == 40.5
    assert ep.right_gripper_state is not None and ep.right_gripper_state[0] == pytest.approx(0.0)
    assert ds.load(2).n_frames == 30 and ds.load(2).task == "Pick the cube"
    data_reads = [c for c in read_table_calls if "data" in c["path"].parts]
    assert data_reads[0]["columns"] == ["timestamp", "observation.state", "action"]
    assert data_reads[0]["filters"] == [("episode_index", "==", 1)]
    assert data_reads[0]["path"].name == "file-000.parquet"
    assert data_reads[-1]["path"].name == "file-001.parquet"


def test_v3_unmapped_corrupt_column_is_never_read(tmp_path: Path) -> None:
    root = make_v3(tmp_path / "packed")
    _corrupt_column(root / "data/chunk-000/file-000.parquet", "observation.junk")
    ds = open_lerobot(root)
    assert [ds.load(i).n_frames for i in (0, 1)] == [40, 50]
    with pytest.raises((OSError, pa.ArrowException)):
        pq.read_table(root / "data/chunk-000/file-000.parquet")


def test_v3_cameras_use_the_episode_offset(tmp_path: Path, video_calls: list[tuple[Path, dict[str, Any]]]) -> None:
    ds = open_lerobot(make_v3(tmp_path / "packed"))
    ds.load(1)
    ds.load(2)
    (path1, kw1), (path2, kw2) = video_calls
    assert path1 == tmp_path / "packed/videos/observation.images.top/chunk-000/file-000.mp4"
    assert kw1["offset_s"] == pytest.approx(40 / 30) and kw1["duration_s"] == pytest.approx(50 / 30)
    assert kw1["key"] == "observation.images.top" and kw1["episode"] == 1 and kw1["fps"] == 30.0
    assert path2.name == "file-001.mp4" and kw2["offset_s"] == 0.0 and kw2["duration_s"] == pytest.approx(1.0)


def test_v3_describe_and_guesses(tmp_path: Path) -> None:
    ds = open_lerobot(make_v3(tmp_path / "packed"))
    text = ds.describe()
    assert "'packed' (v3.0)" in text and "fps 30" in text and "3 episodes (0..2)" in text
    assert "right_arm_q <- observation.state[0:5] (deg)" in text
    assert "guesses and notes:" in text and "meta/stats.json" in text
    assert any("right_gripper" in n for n in ds.notes)


def test_v3_filter_by_global_index_without_episode_column(tmp_path: Path) -> None:
    root = make_v3(tmp_path / "packed")
    for f in ("file-000", "file-001"):
        path = root / f"data/chunk-000/{f}.parquet"
        table = pq.read_table(path)
        pq.write_table(table.drop_columns(["episode_index"]), path)
    ep = open_lerobot(root).load(1)
    assert ep.n_frames == 50 and ep.right_arm_q is not None


# ---------------------------------------------------------------------- metadata errors
def test_missing_info_json(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match=r"meta/info\.json not found") as err:
        open_lerobot(tmp_path / "empty")
    assert err.value.field == "meta/info.json" and err.value.dataset == "empty"


def test_unknown_version_lists_the_supported_ones(tmp_path: Path) -> None:
    root = make_v3(tmp_path / "packed")
    info = json.loads((root / "meta/info.json").read_text())
    info["codebase_version"] = "v1.6"
    _json(root / "meta/info.json", info)
    with pytest.raises(DatasetError, match=r"'v1\.6' is not supported; supported: v2\.0, v2\.1, v3\.0"):
        open_lerobot(root)
    assert SUPPORTED_VERSIONS == ("v2.0", "v2.1", "v3.0")


def test_missing_episode_list(tmp_path: Path) -> None:
    root = make_galaxea(tmp_path / "g", lengths=(30,))
    (root / "meta/episodes.jsonl").unlink()
    with pytest.raises(DatasetError, match=r"meta/episodes\.jsonl not found"):
        open_galaxea(root)


def test_mapping_and_profile_are_exclusive(tmp_path: Path) -> None:
    root = make_galaxea(tmp_path / "g", lengths=(30,))
    with pytest.raises(ConfigError, match="not both"):
        open_lerobot(root, mapping=builtin_profile("galaxea"), profile="galaxea")


def test_mapping_file_with_units(tmp_path: Path) -> None:
    root = make_galaxea(tmp_path / "g", lengths=(60,))
    path = tmp_path / "mm.toml"
    path.write_text(
        '[left_ee]\ncolumn = "observation.state.left_ee_pose"\nslice = [0, 3]\nunit = "cm"\n'
        '[left_arm_q]\ncolumn = "observation.state.left_arm"\nunit = "deg"\n'
        '[left_ee_quat]\ncolumn = "observation.state.left_ee_pose"\nslice = [3, 7]\nquat_order = "wxyz"\n',
        encoding="utf-8",
    )
    ep = open_lerobot(root, mapping=load_mapping(path)).load(0)
    assert ep.left_ee is not None and ep.left_ee[0, 0] == pytest.approx(0.003)
    assert ep.left_arm_q is not None and ep.left_arm_q[-1, 0] == pytest.approx(math.radians(0.8))
    assert ep.left_ee_quat is not None and np.allclose(ep.left_ee_quat[0], [0.0, 0.0, 1.0, 0.0])


# ---------------------------------------------------------------------- BEHAVIOR-1K
B1K_ANNOTATION = {
    "task_name": "picking_up_trash",
    "skill_annotation": [
        {
            "skill_idx": 0,
            "skill_description": ["move to"],
            "skill_type": ["navigation"],
            "object_id": [["trash_can_1"]],
            "manipulating_object_id": [],
            "frame_duration": [0, 20],
        },
        {
            "skill_idx": 1,
            "skill_description": ["pick up from"],
            "skill_type": ["uncoordinated"],
            "object_id": [["trash_3", "floors_2"]],
            "manipulating_object_id": [["trash_3"]],
            "frame_duration": [[20, 40], [50, 60]],
        },
        {"skill_description": ["broken"], "frame_duration": [9]},
    ],
    "primitive_annotation": [
        {"primitive_description": ["reach"], "object_id": ["trash_3"], "frame_duration": [20, 30]},
        {"primitive_description": ["grasp"], "object_id": ["trash_3"], "frame_duration": [30, 200]},
    ],
    "meta_data": {"task_duration": 90},
}


def make_behavior(
    root: Path, *, episodes: Sequence[int] = (10010, 10011), t: int = 90, info_paths: bool = True
) -> Path:
    """A BEHAVIOR-1K style v2.1 dataset (task 1); the left gripper command goes from +1 to -1 at frame 45."""
    fps = 30.0
    features = {
        "observation.images.rgb.head": _video_feature(720, 720, fps),
        "observation.images.rgb.left_wrist": _video_feature(480, 480, fps),
        "observation.images.rgb.right_wrist": _video_feature(480, 480, fps),
        "action": _feature("float32", [23]),
        "timestamp": _feature("float64", [1]),
        "episode_index": _feature("int64", [1]),
        "index": _feature("int64", [1]),
        "observation.state": _feature("float32", [256]),
        "observation.task_info": _feature("float32", [None]),
    }
    info: dict[str, Any] = {
        "codebase_version": "v2.1",
        "robot_type": "R1Pro",
        "total_episodes": len(episodes),
        "total_frames": t * len(episodes),
        "total_tasks": 50,
        "chunks_size": 10000,
        "fps": fps,
        "splits": {"train": f"0:{len(episodes)}"},
        "features": features,
    }
    if info_paths:
        info["data_path"] = "data/task-{episode_chunk:04d}/episode_{episode_index:08d}.parquet"
        info["video_path"] = "videos/task-{episode_chunk:04d}/{video_key}/episode_{episode_index:08d}.mp4"
        info["annotation_path"] = "annotations/task-{episode_chunk:04d}/episode_{episode_index:08d}.json"
    else:  # LeRobot's defaults, which do not match BEHAVIOR-1K's files: the profile's paths must win
        info["data_path"] = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
        info["video_path"] = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
    _json(root / "meta/info.json", info)
    _jsonl(root / "meta/tasks.jsonl", [{"task_index": 1, "task_name": "picking_up_trash", "task": "Pick up trash"}])
    frames = np.arange(t)
    for n, e in enumerate(episodes):
        state = np.zeros((t, 256), dtype=np.float32)
        state[:, 186:189] = np.stack([_ramp(t, 10, 40, 0.4, 0.7), np.full(t, 0.2), np.full(t, 1.0)], 1)
        state[:, 189:193] = [0.0, 0.0, 0.0, 1.0]
        state[:, 225:228] = [0.4, -0.2, 1.0]
        state[:, 228:232] = [0.0, 0.0, 0.0, 1.0]
        state[:, 193:195] = np.stack([_ramp(t, 45, 50, 0.04, 0.01)] * 2, 1)
        state[:, 244] = _ramp(t, 60, 85, 0.0, 1.0)  # base x in the world frame
        state[:, 246] = 0.5  # yaw
        state[:, 236:240] = 0.1
        state[:, 158:165] = 0.2
        state[:, 197:204] = -0.2
        state[:, 112:140] = 1e6  # joint efforts: known to be wrong, never mapped
        action = np.zeros((t, 23), dtype=np.float32)
        action[:, 14] = _ramp(t, 45, 47, 1.0, -1.0)
        action[:, 22] = 1.0
        task_info = pa.array([[float(i)] * (1 + i % 3) for i in range(t)], type=pa.list_(pa.float32()))
        _write_parquet(
            root / f"data/task-0001/episode_{e:08d}.parquet",
            {
                "action": _listed(action, pa.float32()),
                "timestamp": pa.array(frames / fps + (0.001 if n else 0.0)),
                "episode_index": pa.array(np.full(t, e), type=pa.int64()),
                "index": pa.array(n * t + frames, type=pa.int64()),
                "observation.state": _listed(state, pa.float32()),
                "observation.task_info": task_info,
            },
        )
        if n == 0:
            _json(root / f"annotations/task-0001/episode_{e:08d}.json", B1K_ANNOTATION)
            video = root / f"videos/task-0001/observation.images.rgb.head/episode_{e:08d}.mp4"
            video.parent.mkdir(parents=True, exist_ok=True)
            video.write_bytes(b"\x00")
    _jsonl(
        root / "meta/episodes.jsonl", [{"episode_index": e, "tasks": ["Pick up trash"], "length": t} for e in episodes]
    )
    return root


def test_behavior1k_loads_slices_and_annotations(
    tmp_path: Path, video_calls: list[tuple[Path, dict[str, Any]]]
) -> None:
    ds = open_behavior1k(make_behavior(tmp_path / "b1k"))
    assert ds.indices() == [10010, 10011] and ds.chunks_size == 10000
    ep = ds.load(10010)
    assert ep.episode_id == "b1k/episode_010010" and ep.task == "Pick up trash"
    assert ep.left_ee is not None and ep.left_ee[-1] == pytest.approx([0.7, 0.2, 1.0])
    assert ep.right_ee_quat is not None and np.allclose(ep.right_ee_quat, [0, 0, 0, 1])
    assert ep.left_arm_q is not None and ep.left_arm_q.shape == (90, 7) and np.allclose(ep.left_arm_q, 0.2)
    assert ep.torso is not None and ep.torso.shape == (90, 4)
    assert ep.left_gripper is not None and ep.left_gripper[0] == 1.0 and ep.left_gripper[-1] == 0.0
    assert ep.left_gripper_state is not None and ep.left_gripper_state[0] == pytest.approx(0.08)
    assert ep.base_measured == "pose" and ep.base_pose is not None and ep.base_pose[-1, 0] == pytest.approx(1.0)
    assert ep.base_velocity is not None and ep.base_velocity[70, 0] > 0  # world x at yaw 0.5: mostly forward
    skills = [(r.start_s * 30, r.end_s * 30, r.text) for r in ep.reference if r.level == "skill"]
    assert skills == [
        (0.0, pytest.approx(20), "move to (trash_can_1)"),
        (pytest.approx(20), pytest.approx(40), "pick up from (trash_3, floors_2)"),
        (pytest.approx(50), pytest.approx(60), "pick up from (trash_3, floors_2)"),
    ]
    primitives = [(round(r.start_s * 30), round(r.end_s * 30), r.text) for r in ep.reference if r.level == "primitive"]
    assert primitives == [(20, 30, "reach (trash_3)"), (30, 90, "grasp (trash_3)")]  # clipped to the episode
    assert ep.objects == ("trash_can_1", "trash_3", "floors_2")
    assert set(ep.cameras) == {"head"}
    path, kwargs = video_calls[0]
    assert path == tmp_path / "b1k/videos/task-0001/observation.images.rgb.head/episode_00010010.mp4"
    assert kwargs["offset_s"] == 0.0 and kwargs["duration_s"] == pytest.approx(3.0)
    other = ds.load(10011)  # no annotation file: no reference, still loads
    assert other.reference == () and other.objects == () and other.timestamps[0] == pytest.approx(0.001)
    events = [(e.arm, e.kind, e.frame) for e in segment_episode(ep).events]
    assert events == [("left", "close", 46)]


def test_behavior1k_profile_paths_override_info_json(tmp_path: Path) -> None:
    root = make_behavior(tmp_path / "b1k", info_paths=False)
    ds = open_lerobot(root, profile="behavior1k")
    assert ds.data_path(10010) == root / "data/task-0001/episode_00010010.parquet"
    assert ds.load(10010).n_frames == 90
    guessed = open_lerobot(root)  # the generic profile recognises the layout
    assert guessed.mapping.origin == "guessed: profile behavior1k" and guessed.load(10011).left_ee is not None


def test_behavior_annotation_parsing(tmp_path: Path) -> None:
    parsed = parse_annotations(B1K_ANNOTATION, source="ep.json")
    assert parsed.task_name == "picking_up_trash"
    skill = parsed.annotations[1]
    assert skill.level == "skill" and skill.descriptions == ("pick up from",) and skill.type == "uncoordinated"
    assert skill.object_ids == ("trash_3", "floors_2") and skill.manipulating_object_ids == ("trash_3",)
    assert skill.intervals == ((20, 40), (50, 60))
    assert [a.level for a in parsed.annotations] == ["skill", "skill", "primitive", "primitive"]
    assert parsed.problems == ("ep.json: skill_annotation[2]: frame_duration must be [start, end] or a list of "
                               "such intervals, got [9]; skipped",)  # fmt: skip
    bad = tmp_path / "bad.json"
    bad.write_text("{not json", encoding="utf-8")
    with pytest.raises(DatasetError, match="not valid JSON"):
        load_annotation_file(bad)
    with pytest.raises(DatasetError, match="must be a list"):
        parse_annotations({"skill_annotation": {"a": 1}})


# ---------------------------------------------------------------------- the real SO-101 recording (v3.0)
#: Frames where the SO-101 gripper command visibly starts to open / close (looked up in the signal: the
#: first frame of the clear rise or fall after a plateau; the follower's measured gripper follows 2-8 frames later).
SO101_VISIBLE_EVENTS = {
    0: [("open", 90), ("close", 125), ("open", 247), ("close", 280)],
    1: [("open", 96), ("close", 150), ("open", 308), ("close", 333)],
    2: [("open", 155), ("close", 180), ("open", 238), ("close", 255)],
    3: [("open", 122), ("close", 176), ("open", 253), ("close", 272)],
}


@needs_so101
def test_so101_loads_with_the_generic_profile() -> None:
    assert SO101 is not None
    ds = open_lerobot(SO101)
    assert ds.version == "v3.0" and ds.fps == 30.0 and ds.indices() == [0, 1, 2, 3]
    assert ds.mapping.origin == "guessed: generic"
    lengths = []
    for i in ds.indices():
        ep = ds.load(i)
        lengths.append(ep.n_frames)
        assert ep.task == SO101_TASK
        assert ep.arms == ("right",) and ep.arm_signal("right") == "joints"
        assert ep.left_arm_q is None and ep.left_ee is None and ep.right_ee is None
        assert ep.right_arm_q is not None and ep.right_arm_q.shape == (ep.n_frames, 5)
        assert np.abs(ep.right_arm_q).max() < math.pi  # degrees converted to radians
        assert ep.right_gripper is not None and 0.0 <= ep.right_gripper.min() and ep.right_gripper.max() <= 1.0
        assert ep.right_gripper_state is not None  # gripper.pos normalised with the command's ends
        assert 0.0 <= ep.right_gripper_state.min() and ep.right_gripper_state.max() <= 1.0
        assert ep.timestamps[0] == 0.0 and ep.timestamps[-1] == pytest.approx((ep.n_frames - 1) / 30, abs=1e-5)
    assert lengths == [373, 374, 372, 373]
    first = ds.load(0)
    raw = pq.read_table(SO101 / "data/chunk-000/file-000.parquet", columns=["observation.state"])
    state0 = np.array(raw["observation.state"].to_pylist()[0])
    assert first.right_arm_q is not None
    np.testing.assert_allclose(first.right_arm_q[0], np.deg2rad(state0[:5]), rtol=1e-6)
    stats = json.loads((SO101 / "meta/stats.json").read_text())
    closed = min(stats["action"]["min"][5], stats["observation.state"]["min"][5])
    opened = max(stats["action"]["max"][5], stats["observation.state"]["max"][5])
    assert first.right_gripper_state is not None
    assert first.right_gripper_state[0] == pytest.approx((state0[5] - closed) / (opened - closed), rel=1e-6)


@needs_so101
@pytest.mark.parametrize("episode", [0, 1, 2, 3])
def test_so101_gripper_signal_changes_at_the_visible_frames(episode: int) -> None:
    assert SO101 is not None
    g = open_lerobot(SO101).load(episode).right_gripper
    assert g is not None
    for kind, frame in SO101_VISIBLE_EVENTS[episode]:
        before, after = g[frame - 1], g[frame + 3]
        step = after - before
        assert (step > 0.04) if kind == "open" else (step < -0.04), (kind, frame, before, after)
        assert np.ptp(g[frame - 4 : frame]) < 0.03, (kind, frame)  # a plateau before the change


@needs_so101
def test_so101_segment_events_at_the_visible_frames() -> None:
    assert SO101 is not None
    ds = open_lerobot(SO101)
    for episode, expected in SO101_VISIBLE_EVENTS.items():
        events = segment_episode(ds.load(episode)).events
        assert [e.kind for e in events] == [k for k, _ in expected]
        for e, (_, frame) in zip(events, expected, strict=True):
            assert abs(e.frame - frame) <= 5, (episode, e.kind, e.frame, frame)


@needs_so101
def test_so101_segment_events_alternate() -> None:
    assert SO101 is not None
    ds = open_lerobot(SO101)
    for episode in ds.indices():
        events = segment_episode(ds.load(episode)).events
        assert [e.kind for e in events] == ["open", "close", "open", "close"]
        assert all(e.arm == "right" for e in events)


# ---------------------------------------------------------------------- optional parts stay optional
def _galaxea_v3(root: Path, *, n_episodes: int = 2, t: int = 40, videos: dict[int, list[str]] | None = None) -> Path:
    """A LeRobot v3.0 dataset in the Galaxea layout without ``coarse_task_index`` (a real published variant)."""
    f64 = "float64"
    features = {
        "observation.state.left_arm": _feature(f64, [6]),
        "observation.state.right_arm": _feature(f64, [6]),
        "observation.state.left_ee_pose": _feature(f64, [7]),
        "observation.state.right_ee_pose": _feature(f64, [7]),
        "observation.state.left_gripper": _feature(f64, [1]),
        "observation.state.right_gripper": _feature(f64, [1]),
        "action.left_gripper": _feature(f64, [1]),
        "action.right_gripper": _feature(f64, [1]),
        "observation.images.head_rgb": _video_feature(720, 1280, 15.0),
    }
    episodes = []
    for _ in range(n_episodes):
        pose = np.tile([0.3, 0.2, 0.9, 0.0, 0.0, 0.0, 1.0], (t, 1))
        pose[:, 0] = _ramp(t, 5, 30, 0.3, 0.6)
        episodes.append(
            {
                "observation.state.left_arm": np.zeros((t, 6)),
                "observation.state.right_arm": np.zeros((t, 6)),
                "observation.state.left_ee_pose": pose,
                "observation.state.right_ee_pose": pose,
                "observation.state.left_gripper": np.full(t, 80.0),
                "observation.state.right_gripper": np.full(t, 80.0),
                "action.left_gripper": _ramp(t, 20, 25, 100.0, 0.0),
                "action.right_gripper": np.full(t, 100.0),
            }
        )
    return write_dataset(root, features=features, episodes=episodes, version="v3.0", fps=15.0, videos=videos)


def _warnings(caplog: pytest.LogCaptureFixture, text: str) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING and text in r.getMessage()]


def test_galaxea_v3_without_coarse_task_index_loads_every_episode(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    root = _galaxea_v3(tmp_path / "gv3", n_episodes=3)
    ds = open_lerobot(root, profile="galaxea")  # the built-in profile asks for coarse_task_index, base and torso
    with caplog.at_level(logging.INFO):
        episodes = [ds.load(i) for i in ds.indices()]
    assert [ep.n_frames for ep in episodes] == [40, 40, 40]
    ep = episodes[0]
    assert ep.left_ee is not None and ep.left_gripper is not None and ep.task == "pick up the cup"
    assert [r.level for r in ep.reference] == ["subtask"]  # task_index is there, coarse_task_index is not
    assert ep.repairs == (
        "base_velocity: column observation.state.chassis.velocities / action.chassis.velocities absent; not loaded",
        "torso: column observation.state.torso absent; not loaded",
        "reference task: column coarse_task_index absent; not read",
    )
    assert ep.base_velocity is None and ep.torso is None
    assert len(_warnings(caplog, "coarse_task_index")) == 1  # once per dataset, not once per episode
    assert len(_warnings(caplog, "base_velocity")) == 1 and _warnings(caplog, "torso") == []  # torso is optional
    assert (
        "reference task: column 'coarse_task_index' is not in the data (e.g. data/chunk-000/file-000.parquet); "
        "episodes without it load without these annotations" in ds.notes
    )
    assert phases_extra("gv3", ep)["repairs"] == list(ep.repairs)  # what phases.json records


def test_galaxea_v3_guessed_profile_leaves_the_absent_reference_out(tmp_path: Path) -> None:
    ds = open_lerobot(_galaxea_v3(tmp_path / "gv3"))
    assert ds.mapping.origin == "guessed: profile galaxea"
    assert [r.column for r in ds.mapping.reference] == ["task_index"]
    assert "reference task: column coarse_task_index not in the dataset; not mapped" in ds.notes
    assert ds.load(1).n_frames == 40


def test_absent_gripper_state_torso_and_base_are_notes_but_an_absent_arm_is_an_error(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    root = make_galaxea(tmp_path / "g", lengths=(60, 60))
    absent = {
        "left_arm_q": {"column": "observation.state.left_arm"},
        "left_gripper": {"column": "action.left_gripper", "closed": 0.0, "open": 100.0},
        "left_gripper_state": {"column": "observation.state.left_gripper_position"},
        "right_gripper": {"column": "action.right_gripper"},
        "torso": {"column": "observation.state.waist"},
        "base_velocity": {"column": "observation.base_velocity"},
        "cameras": {"head": "observation.images.front"},
    }
    ds = open_lerobot(root, mapping=parse_mapping(absent, origin="absent.toml"))
    with caplog.at_level(logging.INFO):
        ep0, ep1 = ds.load(0), ds.load(1)
    assert ep0.left_arm_q is not None and ep0.left_gripper is not None and ep0.left_gripper_state is None
    assert ep0.right_gripper is None  # the right arm has no motion signal: its gripper is left out
    assert ep0.torso is None and ep0.base_velocity is None and ep0.cameras == {}
    assert (
        ep1.repairs
        == ep0.repairs
        == (
            "left_gripper_state: column observation.state.left_gripper_position absent; not loaded",
            "base_velocity: column observation.base_velocity absent; not loaded",
            "torso: column observation.state.waist absent; not loaded",
            "right_gripper: not loaded, the right arm has no motion signal in this episode",
        )
    )
    for stream in ("left_gripper_state", "torso", "base_velocity"):
        assert len(_warnings(caplog, f"{stream}: column")) == 1
    assert "camera head: observation.images.front is not a video feature of this dataset; not used" in ds.notes
    missing_arm = parse_mapping({"left_ee": {"column": "observation.state.left_hand_pose"}}, origin="arm.toml")
    with pytest.raises(DatasetError, match=r"left_ee: column 'observation\.state\.left_hand_pose' not in"):
        open_lerobot(root, mapping=missing_arm).load(0)


def test_a_missing_video_is_a_warning_once_and_a_note(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    root = make_galaxea(tmp_path / "g", lengths=(30, 30, 30), videos=(0,))
    ds = open_galaxea(root)
    with caplog.at_level(logging.WARNING):
        eps = [ds.load(i) for i in ds.indices()]
    assert set(eps[0].cameras) == {"head", "left_wrist"} and eps[1].cameras == {} and eps[2].cameras == {}
    assert eps[1].repairs == (
        "camera head: video videos/chunk-000/observation.images.head_rgb/episode_000001.mp4 missing; not used",
        "camera left_wrist: video videos/chunk-000/observation.images.left_wrist_rgb/episode_000001.mp4 missing; "
        "not used",
    )
    assert len(_warnings(caplog, "camera head")) == 1 and len(_warnings(caplog, "camera left_wrist")) == 1


@pytest.mark.parametrize(("version", "folder"), [("v2.1", "video"), ("v3.0", "Videos")])
def test_videos_under_a_near_named_folder_are_found_with_a_warning(
    tmp_path: Path,
    caplog: pytest.LogCaptureFixture,
    video_calls: list[tuple[Path, dict[str, Any]]],
    version: str,
    folder: str,
) -> None:
    features = {
        "observation.state": _feature("float32", [6], SO_NAMES),
        "action": _feature("float32", [6], SO_NAMES),
        "observation.images.top": _video_feature(480, 640, 30.0),
    }
    values = np.zeros((20, 6))
    root = write_dataset(
        tmp_path / "near",
        features=features,
        episodes=[{"observation.state": values, "action": values}] * 2,
        version=version,  # type: ignore[arg-type]
        video_dir=folder,
    )
    ds = open_lerobot(root)
    with caplog.at_level(logging.WARNING):
        assert set(ds.load(0).cameras) == {"head"} and set(ds.load(1).cameras) == {"head"}
    found = _warnings(caplog, "video_path")
    assert found == [
        f"near: video_path in meta/info.json leads to videos/, which does not exist; the videos are read from "
        f"{folder}/ (the folder found)"
    ]
    assert all(folder in path.parts for path, _ in video_calls) and len(video_calls) == 2
    assert ds.load(0).repairs == ()


def test_near_names_never_swap_one_chunk_for_another(tmp_path: Path) -> None:
    (tmp_path / "videos/chunk-001/cam").mkdir(parents=True)
    (tmp_path / "videos/chunk-001/cam/episode_000000.mp4").write_bytes(b"")
    assert near_path(tmp_path, "videos/chunk-000/cam/episode_000000.mp4") is None
    (tmp_path / "Video/chunk-000/cam").mkdir(parents=True)
    (tmp_path / "Video/chunk-000/cam/episode_000000.mp4").write_bytes(b"")
    assert near_path(tmp_path, "videos/chunk-000/cam/episode_000001.mp4") is None  # the file name must match
    assert near_path(tmp_path, "videos/chunk-000/cam/episode_000000.mp4") is None  # two near folders: no guess
    (tmp_path / "videos/chunk-001/cam/episode_000000.mp4").unlink()
    (tmp_path / "videos/chunk-001/cam").rmdir()
    (tmp_path / "videos/chunk-001").rmdir()
    (tmp_path / "videos").rmdir()
    found = near_path(tmp_path, "videos/chunk-000/cam/episode_000000.mp4")
    assert found == (tmp_path / "Video/chunk-000/cam/episode_000000.mp4", [("videos", "Video")])
