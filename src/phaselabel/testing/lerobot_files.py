"""LeRobot dataset files from an in-memory plan: what every test-data layout shares.

A layout (:mod:`~phaselabel.testing.lerobot_writer` for Galaxea and BEHAVIOR-1K,
:mod:`~phaselabel.testing.joint_layouts` for joint-only arms, hands and humanoids) turns synthetic
episodes into a :class:`Plan` — features with their per-episode arrays, cameras, tasks and v2.1 path
templates — and :func:`write_plan` writes it the way the official LeRobot writer does:

* **v2.1**: one parquet per episode and one mp4 per camera per episode at the plan's ``data_path`` /
  ``video_path`` templates; ``meta/info.json``, ``meta/episodes.jsonl``, ``meta/tasks.jsonl``,
  ``meta/episodes_stats.jsonl`` (min, max, mean, std, count per feature).
* **v3.0**: many episodes per parquet file and per mp4 (``data/chunk-XXX/file-XXX.parquet``,
  ``videos/<key>/chunk-XXX/file-XXX.mp4``; episodes concatenated in time, so frame ``i`` of
  episode ``e`` lies at ``from_timestamp(e) + i / fps`` in its mp4), ``meta/episodes/chunk-000/
  file-000.parquet`` (one row per episode with its data and video locations and its stats),
  ``meta/tasks.parquet`` (task text as the pandas index), ``meta/stats.json`` (with quantiles).

Row columns: ``timestamp`` float32 (seconds from the episode start), ``frame_index``,
``episode_index``, ``index`` (global row) and ``task_index`` int64; vector features are
fixed-size lists; a feature of shape ``[1]`` is a plain scalar column, as LeRobot stores it. Videos
are drawn by :func:`phaselabel.testing.render.render_frames` and encoded by
:func:`phaselabel.video.write_video`; statistics follow LeRobot's ``compute_stats``.
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Collection, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from itertools import chain
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pyarrow as pa  # type: ignore[import-untyped]
import pyarrow.parquet as pq  # type: ignore[import-untyped]
from numpy.typing import NDArray

from phaselabel._shared.arrays import IntArray
from phaselabel.datasets.lerobot_meta import (
    INFO_PATH,
    STATS_PATH,
    V2_EPISODES_PATH,
    V2_EPISODES_STATS_PATH,
    V2_TASKS_PATH,
    V3_DATA_PATH,
    V3_EPISODES_PATH,
    V3_TASKS_PATH,
    V3_VIDEO_PATH,
    text_index_table,
    write_json,
    write_jsonl,
    write_parquet,
)
from phaselabel.datasets.synthetic import SyntheticEpisode
from phaselabel.errors import ConfigError, DatasetError, MissingExtraError
from phaselabel.testing.render import render_frames
from phaselabel.video import write_video

__all__ = [
    "CODEBASE_VERSIONS",
    "CODECS",
    "Camera",
    "EpisodeData",
    "Feature",
    "Plan",
    "Version",
    "VideoOptions",
    "check_video_size",
    "check_write_options",
    "common_fps",
    "fps_json",
    "new_dataset_root",
    "write_plan",
]

Version = Literal["v2.1", "v3.0"]

CODEBASE_VERSIONS: tuple[Version, ...] = ("v2.1", "v3.0")
"""Dataset format versions :func:`write_plan` writes."""
CODECS: tuple[str, ...] = ("h264", "hevc", "av1")
"""Video codecs the writers accept."""

_DATA_FILES_SIZE_MB = 100.0  # LeRobot v3.0 defaults
_VIDEO_FILES_SIZE_MB = 500.0
_QUANTILES = (("q01", 0.01), ("q10", 0.10), ("q50", 0.50), ("q90", 0.90), ("q99", 0.99))


# ---------------------------------------------------------------- records
@dataclass(frozen=True)
class Feature:
    """One ``info.json`` feature: dtype, shape and ``names`` as the dataset writes them.

    ``names`` is any JSON value: a flat list, a list of lists (Unitree), ``{"motors": [...]}``
    (ALOHA) or ``None``.
    """

    dtype: str
    shape: tuple[int, ...]
    names: Any = None

    def arrow_type(self) -> pa.DataType:
        """Parquet column type: scalar for shape [1] (as LeRobot writes it), else a fixed-size list."""
        value = pa.from_numpy_dtype(np.dtype(self.dtype))
        return value if self.shape == (1,) else pa.list_(value, self.shape[0])

    def hf(self, version: Version) -> dict[str, Any]:
        """The ``datasets`` feature description stored in the parquet schema metadata."""
        value = {"dtype": self.dtype, "_type": "Value"}
        if self.shape == (1,):
            return value
        return {"feature": value, "length": self.shape[0], "_type": "Sequence" if version == "v2.1" else "List"}


@dataclass(frozen=True)
class Camera:
    """One video feature: its key, the rendered view and the frame size, pixels."""

    key: str
    view: str
    width: int
    height: int


@dataclass
class EpisodeData:
    """One episode ready to write: per-feature arrays and its metadata.

    ``annotation``, when given, is ``(path relative to the root, JSON document)`` (BEHAVIOR-1K's
    per-episode annotation file).
    """

    item: SyntheticEpisode
    index: int
    chunk: int
    columns: dict[str, NDArray[Any]]  # feature key -> (T,) or (T, n), in feature order (no defaults)
    task_index: IntArray
    tasks: list[str]
    extra: dict[str, Any] = field(default_factory=dict)  # extra episodes.jsonl fields
    annotation: tuple[str, dict[str, Any]] | None = None

    @property
    def length(self) -> int:
        return int(self.task_index.shape[0])


@dataclass
class Plan:
    """What one layout writes: robot, features, cameras, tasks, episodes, v2.1 path templates and chunk size."""

    robot_type: str
    fps: float
    features: dict[str, Feature]
    cameras: list[Camera]
    tasks: dict[int, str]
    episodes: list[EpisodeData]
    data_path: str
    video_path: str
    chunks_size: int


@dataclass(frozen=True)
class VideoOptions:
    """How videos are encoded: codec, constant rate factor (``None``: the encoder's) and keyframe interval, s."""

    codec: str
    crf: int | None
    gop_s: float | None


# ---------------------------------------------------------------- public API
def write_plan(
    plan: Plan,
    root: Path,
    *,
    version: Version,
    options: VideoOptions,
    chunks_size: int,
    episodes_per_file: int | None = None,
    episodes_per_video_file: int | None = None,
    data_files_size_in_mb: float = _DATA_FILES_SIZE_MB,
    missing_videos: Collection[int] = (),
) -> None:
    """Write a planned dataset into ``root`` (created; the caller checks it is new or empty).

    Args:
        plan: the layout's features, cameras, tasks and episodes.
        root: the dataset folder.
        version: ``v2.1`` or ``v3.0``.
        options: video encoding.
        chunks_size: v3.0: files per chunk folder (v2.1 uses the plan's).
        episodes_per_file: v3.0: at most this many episodes per parquet file and per mp4.
        episodes_per_video_file: v3.0: at most this many episodes per mp4 (default: ``episodes_per_file``).
        data_files_size_in_mb: v3.0: a new parquet file starts when adding the next episode would
            pass this size, MB (stored in ``info.json``).
        missing_videos: episode indices whose videos are left out, as in published datasets where
            some files are missing: ``info.json``, the statistics and (v3.0) the episode rows still
            describe them. In v3.0 a packed mp4 is left out when every episode in it is listed.

    Raises:
        ConfigError: v3.0 ``missing_videos`` that share an mp4 with episodes that are not listed.
        VideoError: the encoder failed or is missing.
    """
    root.mkdir(parents=True, exist_ok=True)
    skip = {int(i) for i in missing_videos}
    if version == "v2.1":
        _write_v21(plan, root, options, skip)
    else:
        _write_v30(
            plan,
            root,
            options,
            chunks_size=chunks_size,
            episodes_per_file=episodes_per_file,
            episodes_per_video_file=episodes_per_video_file or episodes_per_file,
            data_files_size_in_mb=float(data_files_size_in_mb),
            skip=skip,
        )


def check_video_size(size: object, *, who: str) -> None:
    """Reject a ``video_size`` that is not ``(width, height)`` of even integers >= 16 (``who`` names the caller)."""
    if not (
        isinstance(size, tuple)
        and len(size) == 2
        and all(isinstance(v, int) and not isinstance(v, bool) and v >= 16 and v % 2 == 0 for v in size)
    ):
        raise ConfigError(f"{who} video_size must be (width, height) of even integers >= 16, got {size!r}")


def common_fps(items: Sequence[SyntheticEpisode], *, who: str) -> float:
    """The frame rate every episode shares, Hz; each needs at least 2 frames (``who`` names the caller).

    Raises:
        ConfigError: no episodes, different rates, or an episode of fewer than 2 frames.
    """
    if len(items) == 0:
        raise ConfigError(f"{who} needs at least one episode, got none")
    fps = float(items[0].episode.fps)
    for i, item in enumerate(items):
        if abs(float(item.episode.fps) - fps) > 1e-9:
            raise ConfigError(
                f"{who}: every episode needs the same fps; episode {i} has {item.episode.fps:g} Hz, "
                f"episode 0 has {fps:g} Hz"
            )
        if item.episode.n_frames < 2:
            raise ConfigError(f"{who}: episode {i} has {item.episode.n_frames} frame(s); at least 2 needed")
    return fps


def check_write_options(
    who: str,
    *,
    version: object,
    codec: object,
    video_size: object,
    gop_s: object,
    chunks_size: object,
    episodes_per_file: object,
    episodes_per_video_file: object,
    data_files_size_in_mb: object,
) -> None:
    """Reject write options every layout shares, naming the caller ``who``, the option and its value.

    Raises:
        ConfigError: an unknown version or codec, a bad video size, keyframe interval, count or file size.
    """
    if version not in CODEBASE_VERSIONS:
        raise ConfigError(f"{who} version must be one of {', '.join(CODEBASE_VERSIONS)}, got {version!r}")
    if codec not in CODECS:
        raise ConfigError(f"{who} codec must be one of {', '.join(CODECS)}, got {codec!r}")
    if video_size is not None:
        check_video_size(video_size, who=who)
    for name, value in (
        ("chunks_size", chunks_size),
        ("episodes_per_file", episodes_per_file),
        ("episodes_per_video_file", episodes_per_video_file),
    ):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            raise ConfigError(f"{who} {name} must be an integer >= 1 or None, got {value!r}")
    if not (
        isinstance(data_files_size_in_mb, (int, float))
        and not isinstance(data_files_size_in_mb, bool)
        and data_files_size_in_mb > 0
    ):
        raise ConfigError(f"{who} data_files_size_in_mb must be > 0 MB, got {data_files_size_in_mb!r}")
    if gop_s is not None and not (isinstance(gop_s, (int, float)) and math.isfinite(gop_s) and gop_s > 0):
        raise ConfigError(f"{who} gop_s must be a positive number of seconds or None, got {gop_s!r}")


def new_dataset_root(root: str | Path) -> Path:
    """``root`` as a path, checked to be new or an empty folder.

    Raises:
        DatasetError: ``root`` exists and is not an empty folder.
    """
    target = Path(root)
    if target.exists() and (not target.is_dir() or any(target.iterdir())):
        raise DatasetError(
            "the output folder exists and is not empty", dataset=str(target), fix="choose a new or empty folder"
        )
    return target


def fps_json(fps: float) -> int | float:
    """A rate as ``info.json`` writes it: an integer when it is one."""
    return int(fps) if float(fps).is_integer() else fps


# ---------------------------------------------------------------- statistics (LeRobot compute_stats)
def _sample_indices(n: int) -> list[int]:
    """Frames LeRobot samples for image statistics: 100 (or all, when fewer) up to ``n ** 0.75``."""
    num = max(min(100, n), min(int(n**0.75), 10_000))
    return [int(i) for i in np.round(np.linspace(0, n - 1, num)).astype(int)]


def _array_stats(values: NDArray[Any], *, quantiles: bool) -> dict[str, NDArray[Any]]:
    """Per-feature stats over frames; 1-D data keeps a leading axis of 1 (as LeRobot's keepdims)."""
    data = values[:, None] if values.ndim == 1 else values
    out: dict[str, NDArray[Any]] = {
        "min": np.asarray(np.min(data, axis=0)),
        "max": np.asarray(np.max(data, axis=0)),
        "mean": np.asarray(np.mean(data, axis=0, dtype=np.float64)),
        "std": np.asarray(np.std(data, axis=0, dtype=np.float64)),
        "count": np.array([values.shape[0]], dtype=np.int64),
    }
    if quantiles:
        as_float = data.astype(np.float64)
        for name, q in _QUANTILES:
            out[name] = np.asarray(np.quantile(as_float, q, axis=0))
    return out


def _image_stats(frames: Sequence[NDArray[np.uint8]], *, quantiles: bool) -> dict[str, NDArray[Any]]:
    """Per-channel stats of sampled RGB frames scaled to [0, 1], each (3, 1, 1) (count: frames)."""
    stack = np.stack(frames)
    per: dict[str, list[float]] = {}
    for ch in range(3):
        hist = np.bincount(stack[..., ch].ravel(), minlength=256).astype(np.float64)
        values = np.arange(256, dtype=np.float64)
        total = hist.sum()
        mean = float((hist * values).sum() / total)
        stats = {
            "min": float(np.flatnonzero(hist)[0]),
            "max": float(np.flatnonzero(hist)[-1]),
            "mean": mean,
            "std": float(np.sqrt((hist * (values - mean) ** 2).sum() / total)),
        }
        if quantiles:
            cum = np.cumsum(hist)
            for name, q in _QUANTILES:  # numpy's linear interpolation between order statistics
                pos = q * (total - 1.0)
                lo, hi = math.floor(pos), math.ceil(pos)
                v_lo = float(np.searchsorted(cum, lo + 1))
                v_hi = float(np.searchsorted(cum, hi + 1))
                stats[name] = v_lo + (pos - lo) * (v_hi - v_lo)
        for key, value in stats.items():
            per.setdefault(key, []).append(value / 255.0)
    out: dict[str, NDArray[Any]] = {k: np.array(v, dtype=np.float64).reshape(3, 1, 1) for k, v in per.items()}
    out["count"] = np.array([len(frames)], dtype=np.int64)
    return out


def _aggregate(stats_list: Sequence[Mapping[str, NDArray[Any]]]) -> dict[str, NDArray[Any]]:
    """Dataset stats from episode stats: weighted mean, pooled variance, min/max, count-weighted quantiles."""
    counts = np.array([float(s["count"][0]) for s in stats_list])
    total = counts.sum()

    def weights(like: NDArray[Any]) -> NDArray[np.float64]:
        return counts.reshape((-1,) + (1,) * like.ndim)

    means = np.stack([s["mean"] for s in stats_list])
    w = weights(stats_list[0]["mean"])
    mean = (means * w).sum(axis=0) / total
    var = ((np.stack([s["std"] for s in stats_list]) ** 2 + (means - mean) ** 2) * w).sum(axis=0) / total
    out: dict[str, NDArray[Any]] = {
        "min": np.min(np.stack([s["min"] for s in stats_list]), axis=0),
        "max": np.max(np.stack([s["max"] for s in stats_list]), axis=0),
        "mean": np.asarray(mean, dtype=np.float64),
        "std": np.sqrt(np.asarray(var, dtype=np.float64)),
        "count": np.array([int(total)], dtype=np.int64),
    }
    for name, _ in _QUANTILES:
        if all(name in s for s in stats_list):
            out[name] = (np.stack([s[name] for s in stats_list]) * w).sum(axis=0) / total
    return out


def _jsonable(stats: Mapping[str, Mapping[str, NDArray[Any]]]) -> dict[str, dict[str, Any]]:
    return {key: {k: v.tolist() for k, v in s.items()} for key, s in stats.items()}


# ---------------------------------------------------------------- table building
def _info_features(plan: Plan) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for key, f in plan.features.items():
        out[key] = {"dtype": f.dtype, "shape": list(f.shape), "names": f.names}
    for cam in plan.cameras:
        out[cam.key] = {
            "dtype": "video",
            "shape": [cam.height, cam.width, 3],
            "names": ["height", "width", "channels"],
            "info": None,  # filled from the written file, as LeRobot does
        }
    for key, dtype in _DEFAULTS.items():
        out[key] = {"dtype": dtype, "shape": [1], "names": None}
    return out


_DEFAULTS: dict[str, str] = {
    "timestamp": "float32",
    "frame_index": "int64",
    "episode_index": "int64",
    "index": "int64",
    "task_index": "int64",
}


def _schema(plan: Plan, version: Version) -> pa.Schema:
    fields = [pa.field(k, f.arrow_type()) for k, f in plan.features.items()]
    fields += [pa.field(k, pa.from_numpy_dtype(np.dtype(d))) for k, d in _DEFAULTS.items()]
    hf: dict[str, Any] = {k: f.hf(version) for k, f in plan.features.items()}
    hf.update({k: {"dtype": d, "_type": "Value"} for k, d in _DEFAULTS.items()})
    meta = {b"huggingface": json.dumps({"info": {"features": hf}}).encode()}
    return pa.schema(fields, metadata=meta)


def _default_columns(ep: EpisodeData, first_index: int) -> dict[str, NDArray[Any]]:
    n = ep.length
    ts = ep.item.episode.timestamps
    return {
        "timestamp": (ts - ts[0]).astype(np.float32),
        "frame_index": np.arange(n, dtype=np.int64),
        "episode_index": np.full(n, ep.index, dtype=np.int64),
        "index": np.arange(first_index, first_index + n, dtype=np.int64),
        "task_index": ep.task_index.astype(np.int64),
    }


def _episode_table(plan: Plan, ep: EpisodeData, schema: pa.Schema, first_index: int) -> pa.Table:
    arrays: list[pa.Array] = []
    for key, f in plan.features.items():
        values = np.asarray(ep.columns[key], dtype=np.dtype(f.dtype))
        if f.shape == (1,):
            arrays.append(pa.array(values.reshape(-1)))
        else:
            if values.shape != (ep.length, f.shape[0]):
                raise DatasetError(
                    f"has shape {values.shape}, expected {(ep.length, f.shape[0])}", episode=ep.index, field=key
                )
            arrays.append(pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), f.shape[0]))
    arrays += [pa.array(v) for v in _default_columns(ep, first_index).values()]
    return pa.Table.from_arrays(arrays, schema=schema)


def _episode_stats(
    plan: Plan, ep: EpisodeData, first_index: int, *, quantiles: bool
) -> dict[str, dict[str, NDArray[Any]]]:
    stats = {
        key: _array_stats(np.asarray(ep.columns[key], dtype=np.dtype(f.dtype)), quantiles=quantiles)
        for key, f in plan.features.items()
    }
    stats.update({k: _array_stats(v, quantiles=quantiles) for k, v in _default_columns(ep, first_index).items()})
    return stats


def _ordered_stats(plan: Plan, stats: Mapping[str, dict[str, NDArray[Any]]]) -> dict[str, dict[str, NDArray[Any]]]:
    order = [*plan.features, *(c.key for c in plan.cameras), *_DEFAULTS]
    return {k: stats[k] for k in order if k in stats}


# ---------------------------------------------------------------- file writing
def _tap(
    frames: Iterator[NDArray[np.uint8]], keep: Sequence[int], out: list[NDArray[np.uint8]]
) -> Iterator[NDArray[np.uint8]]:
    """Pass frames through, copying the ones at ``keep`` into ``out`` (image statistics)."""
    wanted = set(keep)
    for i, frame in enumerate(frames):
        if i in wanted:
            out.append(frame)
        yield frame


def _encode(path: Path, frames: Iterable[NDArray[np.uint8]], fps: float, options: VideoOptions) -> None:
    write_video(path, frames, fps=fps, codec=options.codec, crf=options.crf, gop_s=options.gop_s)


def _video_info(path: Path, version: Version) -> dict[str, Any]:
    """The ``info`` block of a video feature, read from a written file (as LeRobot's ``get_video_info``)."""
    try:
        import av
    except ImportError:  # pragma: no cover - PyAV ships with the video extra
        raise MissingExtraError("av", "video") from None
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        rate = stream.base_rate or stream.average_rate
        fps = float(rate) if rate is not None else 0.0
        return {
            "video.height": int(stream.height),
            "video.width": int(stream.width),
            "video.codec": str(stream.codec.canonical_name),
            "video.pix_fmt": str(stream.pix_fmt),
            "video.is_depth_map": False,
            "video.fps": fps if version == "v2.1" else (int(fps) if float(fps).is_integer() else fps),
            "video.channels": 3,
            "has_audio": len(container.streams.audio) > 0,
        }


def _write_annotation(root: Path, ep: EpisodeData) -> None:
    if ep.annotation is not None:
        rel, document = ep.annotation
        write_json(root / rel, document)


def _declared_video_info(cam: Camera, options: VideoOptions, fps: float, version: Version) -> dict[str, Any]:
    """The ``info`` block of a camera none of whose files was written (every one of them missing)."""
    return {
        "video.height": cam.height,
        "video.width": cam.width,
        "video.codec": options.codec,
        "video.pix_fmt": "yuv420p",
        "video.is_depth_map": False,
        "video.fps": float(fps) if version == "v2.1" else fps_json(fps),
        "video.channels": 3,
        "has_audio": False,
    }


def _write_v21(plan: Plan, root: Path, options: VideoOptions, skip: set[int]) -> None:
    schema = _schema(plan, "v2.1")
    features = _info_features(plan)
    first_video: dict[str, Path] = {}
    episode_rows: list[dict[str, Any]] = []
    stats_rows: list[dict[str, Any]] = []
    index = 0
    for ep in plan.episodes:
        write_parquet(
            root / plan.data_path.format(episode_chunk=ep.chunk, episode_index=ep.index),
            _episode_table(plan, ep, schema, index),
        )
        stats = _episode_stats(plan, ep, index, quantiles=False)
        for cam in plan.cameras:
            path = root / plan.video_path.format(episode_chunk=ep.chunk, video_key=cam.key, episode_index=ep.index)
            sampled: list[NDArray[np.uint8]] = []
            frames = _tap(
                render_frames(ep.item, cam.view, width=cam.width, height=cam.height),
                _sample_indices(ep.length),
                sampled,
            )
            if ep.index in skip:  # the statistics were computed when it was recorded; the file is gone
                for _ in frames:
                    pass
            else:
                _encode(path, frames, plan.fps, options)
                first_video.setdefault(cam.key, path)
            stats[cam.key] = _image_stats(sampled, quantiles=False)
        _write_annotation(root, ep)
        episode_rows.append({"episode_index": ep.index, "tasks": ep.tasks, "length": ep.length, **ep.extra})
        stats_rows.append({"episode_index": ep.index, "stats": _jsonable(_ordered_stats(plan, stats))})
        index += ep.length
    for cam in plan.cameras:
        features[cam.key]["info"] = (
            _video_info(first_video[cam.key], "v2.1")
            if cam.key in first_video
            else _declared_video_info(cam, options, plan.fps, "v2.1")
        )
    n_chunks = len({ep.chunk for ep in plan.episodes})
    info = {
        "codebase_version": "v2.1",
        "robot_type": plan.robot_type,
        "total_episodes": len(plan.episodes),
        "total_frames": index,
        "total_tasks": len(plan.tasks),
        "total_videos": len(plan.episodes) * len(plan.cameras),
        "total_chunks": n_chunks,
        "chunks_size": plan.chunks_size,
        "fps": fps_json(plan.fps),
        "splits": {"train": f"0:{len(plan.episodes)}"},
        "data_path": plan.data_path,
        "video_path": plan.video_path if plan.cameras else None,
        "features": features,
    }
    write_jsonl(root / V2_TASKS_PATH, ({"task_index": k, "task": t} for k, t in plan.tasks.items()))
    write_jsonl(root / V2_EPISODES_PATH, episode_rows)
    write_jsonl(root / V2_EPISODES_STATS_PATH, stats_rows)
    write_json(root / INFO_PATH, info)


def _pack(sizes: Sequence[int], *, per_file: int | None, limit_bytes: float | None) -> list[list[int]]:
    """Group consecutive episodes into files: at most ``per_file`` each, a new file before passing ``limit_bytes``."""
    files: list[list[int]] = []
    current: list[int] = []
    used = 0
    for k, size in enumerate(sizes):
        full = per_file is not None and len(current) >= per_file
        over = limit_bytes is not None and current and used + size > limit_bytes
        if current and (full or over):
            files.append(current)
            current, used = [], 0
        current.append(k)
        used += size
    if current:
        files.append(current)
    return files


def _parquet_size(table: pa.Table) -> int:
    buf = io.BytesIO()
    pq.write_table(table, buf)
    return buf.tell()


def _write_v30(
    plan: Plan,
    root: Path,
    options: VideoOptions,
    *,
    chunks_size: int,
    episodes_per_file: int | None,
    episodes_per_video_file: int | None,
    data_files_size_in_mb: float,
    skip: set[int],
) -> None:
    video_files = _pack([ep.length for ep in plan.episodes], per_file=episodes_per_video_file, limit_bytes=None)
    for members in video_files if plan.cameras else []:
        listed = [plan.episodes[k].index in skip for k in members]
        if any(listed) and not all(listed):
            raise ConfigError(
                "missing_videos: in v3.0 an mp4 holds several episodes and can only be missing for all of them; "
                f"episodes {[plan.episodes[k].index for k in members]} share one, of which only "
                f"{[plan.episodes[k].index for k, x in zip(members, listed, strict=True) if x]} are listed "
                "(set episodes_per_video_file=1)"
            )
    schema = _schema(plan, "v3.0")
    features = _info_features(plan)
    firsts = np.cumsum([0] + [ep.length for ep in plan.episodes])
    tables = [_episode_table(plan, ep, schema, int(firsts[k])) for k, ep in enumerate(plan.episodes)]
    rows: list[dict[str, Any]] = [
        {
            "episode_index": ep.index,
            "tasks": ep.tasks,
            "length": ep.length,
            "dataset_from_index": int(firsts[k]),
            "dataset_to_index": int(firsts[k + 1]),
        }
        for k, ep in enumerate(plan.episodes)
    ]
    stats = [_episode_stats(plan, ep, int(firsts[k]), quantiles=True) for k, ep in enumerate(plan.episodes)]

    data_files = _pack(
        [_parquet_size(t) for t in tables], per_file=episodes_per_file, limit_bytes=data_files_size_in_mb * 1e6
    )
    for f, members in enumerate(data_files):
        chunk, file = divmod(f, chunks_size)
        write_parquet(root / V3_DATA_PATH.format(chunk_index=chunk, file_index=file), *(tables[k] for k in members))
        for k in members:
            rows[k]["data/chunk_index"], rows[k]["data/file_index"] = chunk, file

    for cam in plan.cameras:
        first_path: Path | None = None
        for f, members in enumerate(video_files):
            chunk, file = divmod(f, chunks_size)
            path = root / V3_VIDEO_PATH.format(video_key=cam.key, chunk_index=chunk, file_index=file)
            sampled: dict[int, list[NDArray[np.uint8]]] = {k: [] for k in members}
            offset = 0
            for k in members:
                ep = plan.episodes[k]
                rows[k][f"videos/{cam.key}/chunk_index"] = chunk
                rows[k][f"videos/{cam.key}/file_index"] = file
                rows[k][f"videos/{cam.key}/from_timestamp"] = offset / plan.fps
                rows[k][f"videos/{cam.key}/to_timestamp"] = (offset + ep.length) / plan.fps
                offset += ep.length
            frames = chain.from_iterable(
                _tap(
                    render_frames(plan.episodes[k].item, cam.view, width=cam.width, height=cam.height),
                    _sample_indices(plan.episodes[k].length),
                    sampled[k],
                )
                for k in members
            )
            if all(plan.episodes[k].index in skip for k in members):
                for _ in frames:  # statistics as recorded; the file is gone
                    pass
            else:
                _encode(path, frames, plan.fps, options)
                first_path = first_path or path
            for k in members:
                stats[k][cam.key] = _image_stats(sampled[k], quantiles=True)
        features[cam.key]["info"] = (
            _video_info(first_path, "v3.0")
            if first_path is not None
            else _declared_video_info(cam, options, plan.fps, "v3.0")
        )

    for k, ep in enumerate(plan.episodes):
        rows[k].update(ep.extra)
        for key, s in _ordered_stats(plan, stats[k]).items():
            for name, value in s.items():
                rows[k][f"stats/{key}/{name}"] = value.tolist()
        rows[k]["meta/episodes/chunk_index"] = 0
        rows[k]["meta/episodes/file_index"] = 0
        _write_annotation(root, ep)
    write_parquet(root / V3_EPISODES_PATH.format(chunk_index=0, file_index=0), _episodes_table(rows))
    write_parquet(root / V3_TASKS_PATH, _tasks_table(plan.tasks))
    dataset_stats = {key: _aggregate([s[key] for s in stats]) for key in stats[0]}
    write_json(root / STATS_PATH, _jsonable(_ordered_stats(plan, dataset_stats)))
    info = {
        "codebase_version": "v3.0",
        "robot_type": plan.robot_type,
        "total_episodes": len(plan.episodes),
        "total_frames": int(firsts[-1]),
        "total_tasks": len(plan.tasks),
        "chunks_size": chunks_size,
        "data_files_size_in_mb": fps_json(data_files_size_in_mb),
        "video_files_size_in_mb": fps_json(_VIDEO_FILES_SIZE_MB),
        "fps": fps_json(plan.fps),
        "splits": {"train": f"0:{len(plan.episodes)}"},
        "data_path": V3_DATA_PATH,
        "video_path": V3_VIDEO_PATH if plan.cameras else None,
        "features": features,
    }
    write_json(root / INFO_PATH, info)


def _episodes_table(rows: Sequence[Mapping[str, Any]]) -> pa.Table:
    """``meta/episodes`` rows as a table: location columns first, then extras, stats, meta location."""
    keys = list(rows[0])
    fixed = ["episode_index", "tasks", "length", "data/chunk_index", "data/file_index"]
    fixed += ["dataset_from_index", "dataset_to_index"]
    videos = [k for k in keys if k.startswith("videos/")]
    stats = [k for k in keys if k.startswith("stats/")]
    meta = ["meta/episodes/chunk_index", "meta/episodes/file_index"]
    extra = [k for k in keys if k not in fixed and k not in videos and k not in stats and k not in meta]
    columns = {}
    for key in [*fixed, *videos, *extra, *stats, *meta]:
        values = [r[key] for r in rows]
        if key == "tasks":
            columns[key] = pa.array(values, type=pa.list_(pa.string()))
        elif key.endswith("_timestamp"):
            columns[key] = pa.array(values, type=pa.float64())
        elif key in fixed or key in meta or key.endswith(("/chunk_index", "/file_index")):
            columns[key] = pa.array(values, type=pa.int64())
        else:
            columns[key] = pa.array(values)
    return pa.table(columns)


def _tasks_table(tasks: Mapping[int, str]) -> pa.Table:
    """``meta/tasks.parquet``: ``task_index`` with the task text as the pandas index (as LeRobot writes it)."""
    return text_index_table(tasks, "task_index")
