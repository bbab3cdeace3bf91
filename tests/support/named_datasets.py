"""Tiny LeRobot datasets with the joint names real datasets publish (Unitree, dotted vendors, ALOHA, SO-100/101).

:func:`write_dataset` writes ``meta/info.json`` with the features (and ``names``) it is given, the
parquet files (v2.1: one per episode with plain list columns; v3.0: all episodes packed in one file
with fixed-size lists), the episode and task tables, optionally ``meta/stats.json`` (min/max over
every episode) and placeholder mp4 files (the reader opens videos lazily). The names below are the
published ones, exactly as those datasets write them.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from phaselabel.datasets.lerobot_meta import text_index_table

UNITREE_ARM = ["ShoulderPitch", "ShoulderRoll", "ShoulderYaw", "Elbow", "WristRoll", "WristPitch", "WristYaw"]
INSPIRE = ["Pinky", "Ring", "Middle", "Index", "ThumbBend", "ThumbRotation"]
DEX3_LEFT = ["Thumb0", "Thumb1", "Thumb2", "Middle0", "Middle1", "Index0", "Index1"]
DEX3_RIGHT = ["Thumb0", "Thumb1", "Thumb2", "Index0", "Index1", "Middle0", "Middle1"]
UNITREE_LEG = ["HipPitch", "HipRoll", "HipYaw", "Knee", "AnklePitch", "AnkleRoll"]


def unitree_names(hand: Literal["inspire", "dex3"] = "inspire") -> list[str]:
    """Unitree G1 names: seven joints per arm (left, right), then each hand (Inspire 6, Dex3 7 joints)."""
    arms = [f"kLeft{j}" for j in UNITREE_ARM] + [f"kRight{j}" for j in UNITREE_ARM]
    if hand == "inspire":
        return arms + [f"kLeftHand{f}" for f in INSPIRE] + [f"kRightHand{f}" for f in INSPIRE]
    return arms + [f"kLeftHand{f}" for f in DEX3_LEFT] + [f"kRightHand{f}" for f in DEX3_RIGHT]


def dotted_names() -> list[str]:
    """Dotted per-part names: 7 joints per arm and 10 per hand (``left.joint_1.pos`` … ``right_hand.joint_10.pos``)."""
    return (
        [f"left.joint_{i}.pos" for i in range(1, 8)]
        + [f"right.joint_{i}.pos" for i in range(1, 8)]
        + [f"left_hand.joint_{i}.pos" for i in range(1, 11)]
        + [f"right_hand.joint_{i}.pos" for i in range(1, 11)]
    )


ALOHA_JOINTS = ["waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate", "gripper"]
ALOHA_NAMES = [f"left_{j}" for j in ALOHA_JOINTS] + [f"right_{j}" for j in ALOHA_JOINTS]
SO_NAMES = [
    "shoulder_pan.pos",
    "shoulder_lift.pos",
    "elbow_flex.pos",
    "wrist_flex.pos",
    "wrist_roll.pos",
    "gripper.pos",
]

DEFAULT_COLUMNS = ("timestamp", "frame_index", "episode_index", "index", "task_index")


def vector(dtype: str, width: int, names: object = None) -> dict[str, Any]:
    """An ``info.json`` vector feature."""
    return {"dtype": dtype, "shape": [width], "names": names}


def video(height: int = 480, width: int = 640, fps: float = 30.0) -> dict[str, Any]:
    """An ``info.json`` video feature."""
    return {
        "dtype": "video",
        "shape": [height, width, 3],
        "names": ["height", "width", "channels"],
        "info": {"video.height": height, "video.width": width, "video.codec": "av1", "video.fps": fps},
    }


def ramp(t: int, start: int, end: int, a: float, b: float) -> np.ndarray:
    """(T,) ``a`` until ``start``, a smooth move to ``b`` until ``end``, then ``b``."""
    u = np.clip((np.arange(t) - start) / max(end - start, 1), 0.0, 1.0)
    return a + (b - a) * (10 * u**3 - 15 * u**4 + 6 * u**5)


def _column(values: np.ndarray, *, packed: bool, dtype: pa.DataType) -> pa.Array:
    values = np.asarray(values)
    if values.ndim == 1:
        return pa.array(values.astype(np.float64), type=dtype)
    if packed:
        return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1), type=dtype), values.shape[1])
    return pa.array([list(map(float, row)) for row in values], type=pa.list_(dtype))


def _arrow_type(dtype: str) -> pa.DataType:
    return {"float32": pa.float32(), "float64": pa.float64(), "int64": pa.int64()}.get(dtype, pa.float64())


def write_dataset(
    root: Path,
    *,
    features: Mapping[str, Mapping[str, Any]],
    episodes: Sequence[Mapping[str, np.ndarray]],
    version: Literal["v2.1", "v3.0"] = "v2.1",
    fps: float = 30.0,
    robot_type: str = "",
    stats: bool = True,
    videos: Mapping[int, Sequence[str]] | None = None,
    video_dir: str = "videos",
    task: str = "pick up the cup",
) -> Path:
    """Write a LeRobot dataset folder with these features and per-episode columns.

    Args:
        root: the dataset folder (made).
        features: ``info.json`` features other than the default columns (vectors and videos).
        episodes: per episode, column -> (T,) or (T, w) values (only features listed are written).
        version: ``v2.1`` (one parquet per episode) or ``v3.0`` (all packed in ``file-000``).
        fps: frame rate; timestamps are ``frame / fps`` (float32).
        robot_type: ``info.json`` ``robot_type``.
        stats: write ``meta/stats.json`` (min/max per numeric feature over all episodes).
        videos: per episode index, the video keys whose file is written (default: every video, every episode).
        video_dir: the folder the video files are written under (``info.json`` always says ``videos``).
        task: the one task text.
    """
    root.mkdir(parents=True, exist_ok=True)
    numeric = {k: f for k, f in features.items() if f.get("dtype") != "video"}
    video_keys = [k for k, f in features.items() if f.get("dtype") == "video"]
    all_features: dict[str, Any] = dict(features)
    for name in DEFAULT_COLUMNS:
        all_features[name] = {"dtype": "float32" if name == "timestamp" else "int64", "shape": [1], "names": None}
    if version == "v3.0":
        data_path = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
        video_path = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    else:
        data_path = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
        video_path = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
    lengths = [int(next(iter(ep.values())).shape[0]) for ep in episodes]
    info = {
        "codebase_version": version,
        "robot_type": robot_type,
        "total_episodes": len(episodes),
        "total_frames": int(sum(lengths)),
        "total_tasks": 1,
        "chunks_size": 1000,
        "fps": fps,
        "splits": {"train": f"0:{len(episodes)}"},
        "data_path": data_path,
        "video_path": video_path,
        "features": all_features,
    }
    (root / "meta").mkdir(exist_ok=True)
    (root / "meta/info.json").write_text(json.dumps(info, indent=4), encoding="utf-8")
    tables = []
    start = 0
    for e, ep in enumerate(episodes):
        t = lengths[e]
        frames = np.arange(t)
        cols: dict[str, pa.Array] = {
            k: _column(ep[k], packed=version == "v3.0", dtype=_arrow_type(str(numeric[k]["dtype"])))
            for k in numeric
            if k in ep
        }
        cols["timestamp"] = pa.array((frames / fps).astype(np.float32))
        cols["frame_index"] = pa.array(frames, type=pa.int64())
        cols["episode_index"] = pa.array(np.full(t, e), type=pa.int64())
        cols["index"] = pa.array(start + frames, type=pa.int64())
        cols["task_index"] = pa.array(np.zeros(t, dtype=np.int64), type=pa.int64())
        table = pa.table(cols)
        if version == "v2.1":
            path = root / f"data/chunk-000/episode_{e:06d}.parquet"
            path.parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(table, path)
        else:
            tables.append(table)
        start += t
    if version == "v3.0":
        path = root / "data/chunk-000/file-000.parquet"
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.concat_tables(tables), path)
    with_video = videos if videos is not None else {e: video_keys for e in range(len(episodes))}
    rows = []
    start = 0
    for e, t in enumerate(lengths):
        row: dict[str, Any] = {"episode_index": e, "tasks": [task], "length": t}
        if version == "v3.0":
            row.update(
                {
                    "data/chunk_index": 0,
                    "data/file_index": 0,
                    "dataset_from_index": start,
                    "dataset_to_index": start + t,
                }
            )
            for key in video_keys:
                row.update(
                    {
                        f"videos/{key}/chunk_index": 0,
                        f"videos/{key}/file_index": 0,
                        f"videos/{key}/from_timestamp": start / fps,
                        f"videos/{key}/to_timestamp": (start + t) / fps,
                    }
                )
        rows.append(row)
        start += t
        for key in with_video.get(e, ()):
            if version == "v3.0":
                rel = f"{video_dir}/{key}/chunk-000/file-000.mp4"
            else:
                rel = f"{video_dir}/chunk-000/{key}/episode_{e:06d}.mp4"
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            (root / rel).write_bytes(b"\x00" * 16)
    if version == "v3.0":
        (root / "meta/episodes/chunk-000").mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pylist(rows), root / "meta/episodes/chunk-000/file-000.parquet")
        pq.write_table(text_index_table({0: task}, "task_index"), root / "meta/tasks.parquet")
    else:
        (root / "meta/episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows), encoding="utf-8")
        (root / "meta/tasks.jsonl").write_text(json.dumps({"task_index": 0, "task": task}) + "\n", encoding="utf-8")
    if stats:
        out = {}
        for key in numeric:
            stored = np.float32 if numeric[key]["dtype"] == "float32" else np.float64
            values = [np.asarray(ep[key]).astype(stored).astype(np.float64) for ep in episodes if key in ep]
            if not values:
                continue
            cat = np.concatenate([v.reshape(v.shape[0], -1) for v in values])
            out[key] = {"min": cat.min(axis=0).tolist(), "max": cat.max(axis=0).tolist()}
        (root / "meta/stats.json").write_text(json.dumps(out, indent=4), encoding="utf-8")
    return root
