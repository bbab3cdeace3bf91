"""A rerun.io recording of one labelled episode: cameras, signals, phases and label streams on one timeline.

Every entity is logged on two timelines: ``time`` (seconds from the episode start, a duration) and
``frame`` (the frame index). The recording holds

* ``cameras/{name}``: one :class:`rerun.Image` every :attr:`ViewConfig.every_s` seconds per camera,
  decoded in batches of :attr:`ViewConfig.batch_frames` and logged as they come (memory stays flat);
* ``signals/{arm}/ee/{x,y,z}`` (m) or ``signals/{arm}/joints/q{k}`` (rad), ``signals/{arm}/gripper/command``
  and ``signals/{arm}/gripper/state``, ``signals/base/velocity/{forward,lateral,yaw_rate}``,
  ``signals/torso/q{k}``: scalars at every frame;
* ``phases``: a :class:`rerun.TextLog` at the start of each phase (label and context);
* ``labels/{stream}`` (base, left, right): a text log at the start of each row (kind, verb, object and
  its end time), and ``labels/{stream}/kind``: the row's kind as a number (:data:`KIND_CODES`) at its start;
* ``events/{arm}``: each gripper event as a marker (1 = close, 0 = open) and ``events/{arm}/text`` its log.

Needs the rerun SDK (``pip install 'phaselabel[rerun]'``); cameras also need PyAV (``[video]``).
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from phaselabel._shared.atomic import new_file_mode
from phaselabel.aggregate.rows import STREAMS, StreamRow
from phaselabel.episode import ARMS, Episode
from phaselabel.errors import ConfigError, MissingExtraError
from phaselabel.export.phases import PhasesFile, read_phases
from phaselabel.export.streams import read_streams, rows_from_file
from phaselabel.layout import PHASES_FILE, STREAMS_FILE, episode_dir

__all__ = ["KIND_CODES", "ViewConfig", "ViewResult", "write_rerun"]

#: The number each row kind is plotted as on ``labels/{stream}/kind``; unknown kinds are -1.
KIND_CODES: dict[str, int] = {
    kind: code
    for code, kind in enumerate(
        ("idle", "approach", "grasp", "hold", "release", "retract", "contact", "tool-use", "navigate", "turn")
    )
}
_BASE_AXES = ("forward", "lateral", "yaw_rate")
_XYZ = ("x", "y", "z")


@dataclass(frozen=True, kw_only=True)
class ViewConfig:
    """What the recording samples.

    Attributes:
        every_s: seconds between logged camera frames (> 0); at most one image per episode frame.
        batch_frames: camera frames decoded per request (>= 1).
    """

    every_s: float = 0.5
    batch_frames: int = 16

    def __post_init__(self) -> None:
        if not (math.isfinite(self.every_s) and self.every_s > 0):
            raise ConfigError(f"ViewConfig.every_s must be a number of seconds > 0, got {self.every_s!r}")
        if self.batch_frames < 1:
            raise ConfigError(f"ViewConfig.batch_frames must be >= 1, got {self.batch_frames!r}")


@dataclass(frozen=True, kw_only=True)
class ViewResult:
    """What :func:`write_rerun` logged.

    Attributes:
        path: the ``.rrd`` file written (None when only a viewer was spawned).
        images: camera images logged, all cameras together.
        rows: rows logged per stream.
        phases: phases logged.
        events: gripper events logged.
    """

    path: Path | None
    images: int
    rows: dict[str, int]
    phases: int
    events: int


def _rerun() -> Any:
    try:
        import rerun as rr
    except ImportError as exc:
        raise MissingExtraError("rerun", "rerun") from exc
    return rr


def _row_text(row: StreamRow) -> str:
    verb = row.verb if row.verb and row.verb != row.kind else ""
    what = " ".join(p for p in (row.kind, verb, row.object or "") if p)
    return f"{what} [{row.start_s:.2f}, {row.end_s:.2f}) s"


def _signals(episode: Episode) -> Iterator[tuple[str, NDArray[np.float64]]]:
    """``(entity path, (T,) values)`` of every signal the episode has."""
    for arm in ARMS:
        ee = episode.ee(arm)
        if ee is not None:
            for k, axis in enumerate(_XYZ):
                yield f"signals/{arm}/ee/{axis}", ee[:, k]
        else:
            q = episode.arm_q(arm)
            if q is not None:
                for k in range(q.shape[1]):
                    yield f"signals/{arm}/joints/q{k}", q[:, k]
        command = episode.gripper(arm)
        if command is not None:
            yield f"signals/{arm}/gripper/command", command
        state = episode.left_gripper_state if arm == "left" else episode.right_gripper_state
        if state is not None:
            yield f"signals/{arm}/gripper/state", state
    if episode.base_velocity is not None:
        for k, axis in enumerate(_BASE_AXES):
            yield f"signals/base/velocity/{axis}", episode.base_velocity[:, k]
    if episode.torso is not None:
        for k in range(episode.torso.shape[1]):
            yield f"signals/torso/q{k}", episode.torso[:, k]


def _image_frames(n_frames: int, fps: float, every_s: float) -> list[int]:
    step = max(1, round(every_s * fps))
    return list(range(0, n_frames, step))


def write_rerun(
    labels_dir: str | Path,
    episode: Episode,
    index: int,
    out_path: str | Path | None,
    *,
    spawn: bool = False,
    config: ViewConfig | None = None,
) -> ViewResult:
    """Log one labelled episode to a rerun recording: a ``.rrd`` file, a spawned viewer, or both.

    Args:
        labels_dir: output folder of ``phaselabel label`` (its ``episode_{index:06d}/`` is read).
        episode: the episode the labels were made from (cameras are read lazily).
        index: the episode's index in the labels folder.
        out_path: the ``.rrd`` file to write (atomically); None to only spawn a viewer.
        spawn: also spawn a rerun viewer and stream the recording to it.
        config: camera sampling.

    Returns:
        What was logged.

    Raises:
        ConfigError: neither ``out_path`` nor ``spawn``, or the episode is not labelled in ``labels_dir``.
        MissingExtraError: the rerun SDK (or, for the cameras, PyAV) is not installed.
        VideoError: a camera's video cannot be decoded.
    """
    cfg = config or ViewConfig()
    if out_path is None and not spawn:
        raise ConfigError("write_rerun needs an out_path (a .rrd file), spawn=True, or both")
    folder = episode_dir(labels_dir, index)
    streams_path, phases_path = folder / STREAMS_FILE, folder / PHASES_FILE
    for path in (streams_path, phases_path):
        if not path.is_file():
            raise ConfigError(
                f"{path} not found: episode {index} is not labelled in {labels_dir} (run phaselabel label first)"
            )
    rows = {
        s: sorted(r, key=lambda row: row.start_frame) for s, r in rows_from_file(read_streams(streams_path)).items()
    }
    phases = read_phases(phases_path)
    rr = _rerun()

    rec = rr.RecordingStream("phaselabel", recording_id=f"{episode.episode_id}")
    out = Path(out_path) if out_path is not None else None
    tmp: Path | None = None
    sinks: list[Any] = []
    if spawn:
        rec.spawn(connect=False)
        sinks.append(rr.GrpcSink())
    if out is not None:
        fd, name = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
        os.close(fd)
        tmp = Path(name)
        sinks.append(rr.FileSink(str(tmp)))
    try:
        rec.set_sinks(*sinks)
        times = np.asarray(episode.timestamps, dtype=np.float64)
        times = times - times[0]
        if episode.task:
            rec.log("task", rr.TextDocument(episode.task), static=True)
        indexes = [rr.TimeColumn("time", duration=times), rr.TimeColumn("frame", sequence=np.arange(len(times)))]
        for entity, values in _signals(episode):
            rr.send_columns(
                entity, indexes=indexes, columns=rr.Scalars.columns(scalars=np.asarray(values, float)), recording=rec
            )

        def at(frame: int) -> None:
            rec.set_time("frame", sequence=frame)
            rec.set_time("time", duration=float(times[min(frame, len(times) - 1)]))

        for p in phases.phases:
            at(p.start_frame)
            context = f" ({', '.join(p.context)})" if p.context else ""
            rec.log("phases", rr.TextLog(f"phase {p.index}: {p.label}{context} [{p.start_s:.2f}, {p.end_s:.2f}) s"))
        for stream in STREAMS:
            for row in rows.get(stream, ()):
                at(row.start_frame)
                rec.log(f"labels/{stream}", rr.TextLog(_row_text(row)))
                rec.log(f"labels/{stream}/kind", rr.Scalars(float(KIND_CODES.get(row.kind, -1))))
        n_events = _log_events(rr, rec, phases, at)
        images = _log_cameras(rr, rec, episode, times, cfg, at)
        rec.flush()
    except BaseException:
        rec.disconnect()
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        raise
    rec.disconnect()
    if out is not None and tmp is not None:
        os.chmod(tmp, new_file_mode())
        os.replace(tmp, out)
    return ViewResult(
        path=out,
        images=images,
        rows={s: len(rows.get(s, ())) for s in STREAMS},
        phases=len(phases.phases),
        events=n_events,
    )


def _log_events(rr: Any, rec: Any, phases: PhasesFile, at: Any) -> int:
    for arm in ARMS:
        rec.log(f"events/{arm}", rr.SeriesPoints(markers="diamond", names=f"{arm} gripper events"), static=True)
    for e in phases.events:
        at(e.frame)
        rec.log(f"events/{e.arm}", rr.Scalars(1.0 if e.kind == "close" else 0.0))
        rec.log(f"events/{e.arm}/text", rr.TextLog(f"{e.arm} gripper {e.kind}" + (f" ({e.role})" if e.role else "")))
    return len(phases.events)


def _log_cameras(rr: Any, rec: Any, episode: Episode, times: NDArray[np.float64], cfg: ViewConfig, at: Any) -> int:
    frames = _image_frames(len(times), episode.fps, cfg.every_s)
    n = 0
    for name, source in episode.cameras.items():
        for start in range(0, len(frames), cfg.batch_frames):
            batch: Sequence[int] = frames[start : start + cfg.batch_frames]
            for frame, image in zip(batch, source.frames_at([float(times[f]) for f in batch]), strict=True):
                at(frame)
                rec.log(f"cameras/{name}", rr.Image(image))
                n += 1
    return n
