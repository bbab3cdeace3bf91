"""Camera frames by timestamp (PyAV) (design §1 cameras).

* :class:`VideoFrameSource` is the lazy, seekable :class:`~phaselabel.episode.FrameSource` of one
  camera of one episode, also inside a packed LeRobot v3.0 file (``offset_s``). A batch of times is
  decoded in one forward pass from the keyframe before the first time; it never decodes a whole
  video to return a few frames.
* :func:`write_video` encodes RGB frames to an mp4 (H.264, HEVC or AV1) atomically: the review
  app's browser-playable copies, and the videos of tests and benchmarks.
* :func:`available_codecs` says which codecs this PyAV build decodes and encodes.

The images shown to the reasoner are composed from these frames in :mod:`phaselabel.reason.images`.

PyAV (``av``) is an optional dependency (``pip install 'phaselabel[video]'``); it is imported when
first needed.
"""

from __future__ import annotations

import bisect
import ctypes
import logging
import math
import os
import sys
import tempfile
import threading
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from types import ModuleType, TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from phaselabel._shared.atomic import new_file_mode
from phaselabel.errors import MissingExtraError, VideoError

if TYPE_CHECKING:
    from av.container import InputContainer
    from av.video.frame import VideoFrame
    from av.video.stream import VideoStream

__all__ = ["CODECS", "VideoFrameSource", "available_codecs", "write_video"]

log = logging.getLogger(__name__)

CODECS: dict[str, str] = {"h264": "libx264", "hevc": "libx265", "av1": "libsvtav1"}
"""Our codec names mapped to the encoder :func:`write_video` uses for each."""

SEEK_GAP_S = 2.0
"""Without a keyframe index, a requested time more than this far (seconds, or one observed keyframe
interval if longer) beyond the last decoded frame is reached by seeking instead of decoding forward."""

# Fast encoder settings: test fixtures and benchmarks, not archival quality.
_ENCODER_OPTIONS: dict[str, dict[str, str]] = {
    "libx264": {"preset": "ultrafast"},
    "libx265": {"preset": "ultrafast", "x265-params": "log-level=error"},
    "libsvtav1": {"preset": "11"},
}
_AV1_SOFTWARE_DECODERS = ("libdav1d", "libaom-av1")
_DECODE_FIX = (
    "install a PyAV wheel built with {lib} (pip install --force-reinstall av) "
    "or transcode the video to H.264 with ffmpeg -c:v libx264"
)
_SEEK_TRIES = 6
# Keyframes at most this many frames apart on average (LeRobot writes one every 2): decode with slice
# threads only and without dav1d's frame delay, as a fetch then decodes only a frame or two.
_SHORT_GOP_FRAMES = 8
# Seek to the keyframe at or before the requested time plus this many frame periods: a frame that
# close to the time is the nearest one, and float32 jitter must not send us back a whole GOP.
_SEEK_SLACK_FRAMES = 0.1


# ---------------------------------------------------------------------------------------------- imports
def _import_av() -> ModuleType:
    try:
        import av
    except ImportError:
        raise MissingExtraError("av", "video") from None
    return av


# ---------------------------------------------------------------------------------------------- codecs
def _decoder_available(codec: str) -> bool:
    """Whether this PyAV build can decode ``codec`` (our name or FFmpeg's canonical name) in software."""
    av = _import_av()
    if codec == "av1":  # FFmpeg's native av1 decoder needs hardware acceleration
        return any(name in av.codecs_available for name in _AV1_SOFTWARE_DECODERS)
    try:
        av.codec.Codec(codec, "r")
    except Exception:  # UnknownCodecError and friends
        return False
    return True


def _encoder_available(encoder: str) -> bool:
    av = _import_av()
    try:
        av.codec.Codec(encoder, "w")
    except Exception:
        return False
    return True


def available_codecs() -> dict[str, dict[str, bool]]:
    """Which of :data:`CODECS` this PyAV build can decode and encode.

    Returns:
        ``{codec: {"decode": bool, "encode": bool}}`` for ``h264``, ``hevc`` and ``av1``.

    Raises:
        MissingExtraError: PyAV is not installed.
    """
    return {c: {"decode": _decoder_available(c), "encode": _encoder_available(e)} for c, e in CODECS.items()}


def _decode_fix(codec: str) -> str:
    lib = "dav1d" if codec == "av1" else f"an FFmpeg {codec} decoder"
    return _DECODE_FIX.format(lib=lib)


# ---------------------------------------------------------------------------------------------- writing
def _frame_rate(fps: float) -> Fraction:
    """``fps`` as an exact small fraction (15 -> 15/1, 29.97 -> 2997/100, 30000/1001 Hz -> 30000/1001)."""
    rate = Fraction(fps).limit_denominator(1001)
    if abs(float(rate) - fps) > 1e-9 * fps:
        rate = Fraction(fps).limit_denominator(1_000_000)
    return rate


def write_video(
    path: str | Path,
    frames: Iterable[NDArray[np.uint8]],
    *,
    fps: float,
    codec: str = "h264",
    crf: int | None = None,
    gop_s: float | None = 2.0,
    pix_fmt: str = "yuv420p",
) -> Path:
    """Encode RGB frames to a video file, atomically (temporary file in the same folder, then rename).

    Frame ``i`` gets the presentation time ``i / fps`` exactly. Encoders run with fast presets
    (x264/x265 ``ultrafast``, SVT-AV1 preset 11): meant for fixtures and benchmarks.

    Args:
        path: output file; the container format follows the suffix (``.mp4`` for LeRobot).
        frames: (H, W, 3) uint8 RGB images, all the same shape; H and W even for ``yuv420p``.
            Consumed lazily, one frame at a time.
        fps: frame rate, Hz (> 0).
        codec: one of :data:`CODECS` (``h264``, ``hevc``, ``av1``).
        crf: constant rate factor (encoder-specific scale; lower is better); ``None`` = encoder default.
        gop_s: keyframe interval, seconds (``round(gop_s * fps)`` frames, at least 1);
            ``None`` = encoder default. LeRobot itself writes a keyframe every 2 frames.
        pix_fmt: encoded pixel format.

    Returns:
        The path written.

    Raises:
        VideoError: unknown codec, encoder missing from this PyAV build, no frames, a frame of the
            wrong shape or dtype, or an encoder failure.
        MissingExtraError: PyAV is not installed.
    """
    av = _import_av()
    target = Path(path)
    if codec not in CODECS:
        raise VideoError(
            f"cannot write {target}: unknown codec {codec!r}", fix=f"use one of {', '.join(sorted(CODECS))}"
        )
    encoder = CODECS[codec]
    if not _encoder_available(encoder):
        usable = [c for c, e in CODECS.items() if _encoder_available(e)]
        raise VideoError(
            f"cannot write {target}: this PyAV build has no {encoder} encoder for {codec}",
            fix="install the PyAV wheel from PyPI (pip install --force-reinstall av), which bundles it, "
            f"or use codec={usable[0]!r}"
            if usable
            else "install the PyAV wheel from PyPI (pip install --force-reinstall av)",
        )
    if not (math.isfinite(fps) and fps > 0):
        raise VideoError(f"cannot write {target}: fps must be a positive finite number, got {fps!r}")
    if gop_s is not None and not (math.isfinite(gop_s) and gop_s > 0):
        raise VideoError(f"cannot write {target}: gop_s must be a positive number of seconds or None, got {gop_s!r}")
    rate = _frame_rate(fps)
    time_base = 1 / rate
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=f".tmp{target.suffix}", dir=target.parent)
    os.fchmod(fd, new_file_mode())
    os.close(fd)
    tmp = Path(tmp_name)
    container = None
    try:
        container = av.open(tmp_name, "w")
        stream: VideoStream | None = None
        shape: tuple[int, ...] | None = None
        n = 0
        for i, frame in enumerate(frames):
            image = np.asarray(frame)
            if shape is None:
                shape = image.shape
                if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] < 2 or image.shape[1] < 2:
                    raise VideoError(f"cannot write {target}: frames must be (H, W, 3) RGB, frame 0 is {image.shape}")
                if pix_fmt.startswith(("yuv420", "yuv422", "nv12")) and (image.shape[0] % 2 or image.shape[1] % 2):
                    raise VideoError(
                        f"cannot write {target}: {pix_fmt} needs even height and width, got {image.shape[:2]}",
                        fix="crop or pad the frames by one pixel",
                    )
                stream = container.add_stream(encoder, rate=rate, options=dict(_ENCODER_OPTIONS.get(encoder, {})))
                stream.height, stream.width = image.shape[0], image.shape[1]
                stream.pix_fmt = pix_fmt
                stream.codec_context.time_base = time_base
                if gop_s is not None:
                    stream.codec_context.gop_size = max(1, round(gop_s * fps))
                if crf is not None:
                    stream.options = {**stream.options, "crf": str(int(crf))}
            elif image.shape != shape:
                raise VideoError(f"cannot write {target}: frame {i} has shape {image.shape}, frame 0 had {shape}")
            if image.dtype != np.uint8:
                raise VideoError(f"cannot write {target}: frames must be uint8, frame {i} is {image.dtype}")
            assert stream is not None
            vf = av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="rgb24")
            vf.pts = i
            vf.time_base = time_base
            container.mux(stream.encode(vf))
            n = i + 1
        if stream is None or n == 0:
            raise VideoError(f"cannot write {target}: no frames given")
        container.mux(stream.encode(None))
        container.close()
        container = None
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except (av.error.FFmpegError, ValueError) as exc:  # PyAV raises ValueError for unknown formats / pix_fmts
        raise VideoError(f"cannot write {target} with {encoder}: {exc}") from exc
    finally:
        if container is not None:
            try:
                container.close()
            except Exception:  # already failing; keep the first error
                log.debug("closing %s after an error failed", tmp, exc_info=True)
        tmp.unlink(missing_ok=True)
    log.debug("wrote %s: %d frames, %s, %.6g fps", target, n, codec, fps)
    return target


# ---------------------------------------------------------------------------------------------- reading
@dataclass
class _Open:
    """The open container of a :class:`VideoFrameSource` and where its decoder stands."""

    container: InputContainer
    stream: VideoStream
    time_base: Fraction
    start_pts: int
    end_s: float | None
    key_s: list[float]
    half_frame_s: float
    frames: Iterator[VideoFrame] | None = None
    prev: VideoFrame | None = None
    cur: VideoFrame | None = None
    eof: bool = False
    last_key_s: float | None = None
    max_gop_s: float = 0.0


class VideoFrameSource:
    """Frames of one camera of one episode, fetched by time (a :class:`~phaselabel.episode.FrameSource`).

    The episode occupies ``[offset_s, offset_s + duration_s)`` of the file (LeRobot v3.0 packs many
    episodes into one mp4: ``offset_s`` is the episode's ``videos/<key>/from_timestamp``). Nothing is
    opened until the first frame or property is asked for; the container then stays open, and the
    decoder's position is kept between calls, until :meth:`close`.

    Args:
        path: the video file.
        fps: the episode's frame rate, Hz; sets the default tolerance and the episode boundary checks.
        offset_s: file time of the episode's first frame, seconds.
        duration_s: the episode's duration, seconds; default: what the file holds after ``offset_s``.
        tolerance_s: a decoded frame matches a requested time when within this many seconds;
            default half a frame, ``0.5 / fps`` (float32 timestamps are off by a little).
        dataset: dataset name or root, for error messages.
        episode: episode index or id, for error messages.
        key: the camera's feature key (e.g. ``observation.images.head_rgb``), for error messages.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        fps: float,
        offset_s: float = 0.0,
        duration_s: float | None = None,
        tolerance_s: float | None = None,
        dataset: str | None = None,
        episode: int | str | None = None,
        key: str | None = None,
    ) -> None:
        self.path = Path(path)
        self.dataset = dataset
        self.episode = episode
        self.key = key
        try:
            fps = float(fps)
        except (TypeError, ValueError):
            raise self._error(f"fps must be a positive finite number, got {fps!r}") from None
        if not (math.isfinite(fps) and fps > 0):
            raise self._error(f"fps must be a positive finite number, got {fps!r}")
        if not math.isfinite(offset_s) or offset_s < 0:
            raise self._error(f"offset_s must be a finite number >= 0, got {offset_s!r}")
        if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
            raise self._error(f"duration_s must be a positive number of seconds or None, got {duration_s!r}")
        if tolerance_s is not None and not (math.isfinite(tolerance_s) and tolerance_s > 0):
            raise self._error(f"tolerance_s must be a positive number of seconds or None, got {tolerance_s!r}")
        self.fps = float(fps)
        self.offset_s = float(offset_s)
        self._duration_s = None if duration_s is None else float(duration_s)
        self.tolerance_s = 0.5 / self.fps if tolerance_s is None else float(tolerance_s)
        self._state: _Open | None = None
        self._lock = threading.Lock()
        self._decoded = 0

    def __repr__(self) -> str:
        return (
            f"VideoFrameSource({str(self.path)!r}, fps={self.fps:g}, offset_s={self.offset_s:g}, "
            f"duration_s={self._duration_s!r}, key={self.key!r})"
        )

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> VideoFrameSource:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def __getstate__(self) -> dict[str, Any]:
        """Pickle without the open container and the lock (a copy reopens lazily)."""
        state = self.__dict__.copy()
        state["_state"] = None
        del state["_lock"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._lock = threading.Lock()

    def close(self) -> None:
        """Close the file (a later call reopens it)."""
        with self._lock:
            self._close()

    def _close(self) -> None:
        state, self._state = self._state, None
        if state is not None:
            self._reset(state)
            try:
                state.container.close()
            except Exception:
                log.debug("closing %s failed", self.path, exc_info=True)
            _free_memory.now()

    # ------------------------------------------------------------------ properties
    @property
    def codec(self) -> str:
        """The video stream's codec, FFmpeg's canonical name (``h264``, ``hevc``, ``av1``, …)."""
        with self._lock:
            return self._codec_name(self._open().stream)

    @property
    def video_duration_s(self) -> float:
        """Seconds the whole file holds: the end of its last frame (``inf`` if the file does not say)."""
        with self._lock:
            end = self._open().end_s
        return math.inf if end is None else end

    @property
    def frames_decoded(self) -> int:
        """How many frames this source has decoded so far (all calls together; a cost diagnostic)."""
        return self._decoded

    @property
    def duration_s(self) -> float:
        """The episode's duration, seconds: as given, else what the file holds after ``offset_s``."""
        if self._duration_s is not None:
            return self._duration_s
        return self.video_duration_s - self.offset_s

    # ------------------------------------------------------------------ errors
    def _error(self, problem: str, fix: str | None = None) -> VideoError:
        return VideoError(
            problem, dataset=self.dataset, episode=self.episode, field=self.key or self.path.name, fix=fix
        )

    @staticmethod
    def _codec_name(stream: VideoStream) -> str:
        ctx = getattr(stream, "codec_context", None)
        if ctx is None:
            return "unknown"
        return str(ctx.codec.canonical_name)

    # ------------------------------------------------------------------ opening
    def _open(self) -> _Open:
        if self._state is not None:
            return self._state
        av = _import_av()
        if not self.path.is_file():
            raise self._error(
                f"video file is missing: {self.path}",
                fix="check the dataset's video_path template and that the videos were downloaded",
            )
        try:
            container = av.open(str(self.path), "r")
        except av.error.FFmpegError as exc:
            raise self._error(
                f"cannot open video {self.path}: {exc}", fix="the file is truncated or corrupt; download it again"
            ) from exc
        try:
            state = self._inspect(container)
        except BaseException:
            container.close()
            raise
        self._state = state
        return state

    def _inspect(self, container: InputContainer) -> _Open:
        if not container.streams.video:
            raise self._error(f"{self.path} has no video stream")
        stream = container.streams.video[0]
        codec = self._codec_name(stream)
        ctx = getattr(stream, "codec_context", None)
        native_av1_only = codec == "av1" and ctx is not None and ctx.codec.name == "av1"
        if ctx is None or native_av1_only or not _decoder_available(codec):
            raise self._error(f"this PyAV build cannot decode {codec} ({self.path})", fix=_decode_fix(codec))
        time_base = stream.time_base
        if time_base is None:  # pragma: no cover - FFmpeg always sets one for demuxed streams
            raise self._error(f"{self.path}: the video stream has no time base")
        start_pts = int(stream.start_time or 0)
        end_s: float | None = None
        if stream.duration:
            end_s = float((start_pts + stream.duration) * time_base)
        elif container.duration:
            end_s = container.duration / 1_000_000
        elif stream.frames and stream.average_rate:
            end_s = float(start_pts * time_base + stream.frames / stream.average_rate)
        key_s = sorted(float(e.timestamp * time_base) for e in stream.index_entries if e.is_keyframe)
        rate = float(stream.average_rate) if stream.average_rate else self.fps
        short_gop = len(key_s) >= 2 and float(np.median(np.diff(key_s))) * rate <= _SHORT_GOP_FRAMES
        if short_gop:  # random access: every fetch decodes a frame or two; frame threads would only add delay
            stream.thread_type = "SLICE"
            if ctx.codec.name == "libdav1d":
                ctx.options = {**ctx.options, "max_frame_delay": "1"}
        else:  # long forward decodes from each keyframe: frame threads pay
            stream.thread_type = "AUTO"
        return _Open(
            container=container,
            stream=stream,
            time_base=time_base,
            start_pts=start_pts,
            end_s=end_s,
            key_s=key_s,
            half_frame_s=0.5 / max(rate, self.fps),
        )

    # ------------------------------------------------------------------ decoding
    def frames_at(self, times_s: Sequence[float]) -> list[NDArray[np.uint8]]:
        """Decode the frames nearest to the given times, in one forward pass per stretch of video.

        Args:
            times_s: seconds from the episode start (any order, duplicates allowed), each within
                ``[0, duration_s)`` up to the tolerance.

        Returns:
            One (H, W, 3) uint8 RGB image per requested time, in the caller's order.

        Raises:
            VideoError: a time outside the episode, no frame within the tolerance of a time, the
                video ends before a time, the file is missing, truncated or corrupt, or its codec
                cannot be decoded by this PyAV build.
            MissingExtraError: PyAV is not installed.
        """
        times = [float(t) for t in times_s]
        if not times:
            return []
        for t in times:
            if not math.isfinite(t):
                raise self._error(f"requested time {t!r} is not a finite number of seconds")
        av = _import_av()
        with self._lock:
            state = self._open()
            duration = self._duration_s if self._duration_s is not None else self._file_duration(state)
            tol = self.tolerance_s
            for t in times:
                if t < -tol or t >= duration:
                    raise self._error(
                        f"time {t:.4f} s is outside the episode's video [0, {duration:.4f}) s "
                        f"(file {self.path.name}, episode starts at {self.offset_s:.4f} s of the file)",
                        fix="ask for times within the episode",
                    )
            order = sorted(range(len(times)), key=times.__getitem__)
            out: list[NDArray[np.uint8] | None] = [None] * len(times)
            last: tuple[int, NDArray[np.uint8]] | None = None
            try:
                for i in order:
                    frame = self._frame_near(state, times[i], duration)
                    pts = int(frame.pts or 0)
                    if last is not None and last[0] == pts:
                        out[i] = last[1].copy()
                    else:
                        image = np.asarray(frame.to_ndarray(format="rgb24"), dtype=np.uint8)
                        last = (pts, image)
                        out[i] = image
            except av.error.FFmpegError as exc:
                self._close()
                raise self._error(
                    f"cannot decode video {self.path}: {exc}",
                    fix="the file is truncated or corrupt; download it again",
                ) from exc
            except VideoError:
                self._reset(state)
                raise
        return [image for image in out if image is not None]

    def _file_duration(self, state: _Open) -> float:
        return math.inf if state.end_s is None else state.end_s - self.offset_s

    @staticmethod
    def _reset(state: _Open) -> None:
        """Forget the decoder position (the next request seeks)."""
        _close_iterator(state.frames)
        state.frames = state.prev = state.cur = None
        state.eof = False

    def _frame_near(self, state: _Open, t: float, duration: float) -> VideoFrame:
        """The decoded frame nearest to episode time ``t`` (seconds), advancing or seeking the decoder."""
        tol = self.tolerance_s
        ft = self.offset_s + t
        if state.end_s is not None and ft > state.end_s + tol:
            raise self._shorter(state.end_s, t)
        if self._must_seek(state, ft):
            self._seek(state, ft + _SEEK_SLACK_FRAMES / self.fps)
        while not state.eof and (state.cur is None or _time(state.cur) < ft):
            self._advance(state)
        # episode frames lie in [offset, offset + duration); the ones beyond belong to the neighbours
        lo, hi = self.offset_s - state.half_frame_s, self.offset_s + duration - state.half_frame_s
        best: VideoFrame | None = None
        for cand in (state.prev, state.cur):
            if cand is None or not lo <= _time(cand) < hi:
                continue
            if best is None or abs(_time(cand) - ft) < abs(_time(best) - ft):
                best = cand
        if best is not None and abs(_time(best) - ft) <= tol + 1e-9:
            return best
        last = state.cur
        if state.eof and (last is None or _time(last) < ft - tol):
            end = self.offset_s if last is None else _time(last) + 1.0 / self.fps
            raise self._shorter(end, t)
        near = "" if best is None else f"; the nearest is at {_time(best) - self.offset_s:.4f} s"
        raise self._error(
            f"video has no frame within ±{tol:.4f} s of t = {t:.4f} s (file time {ft:.4f} s){near}",
            fix="check fps and the episode's video offset (from_timestamp), or raise the tolerance",
        )

    def _shorter(self, end_file_s: float, t: float) -> VideoError:
        return self._error(
            f"video is shorter than the episode: ends at {end_file_s - self.offset_s:.4f} s "
            f"(file {self.path.name} ends at {end_file_s:.4f} s), but t = {t:.4f} s was requested",
            fix="check the episode's length and video offset (from_timestamp/to_timestamp)",
        )

    def _must_seek(self, state: _Open, ft: float) -> bool:
        """Whether to reach file time ``ft`` by seeking rather than by decoding forward."""
        if state.frames is None or state.cur is None:
            return True
        held = state.prev if state.prev is not None else state.cur
        if ft < _time(held) - 0.5 / self.fps and int(held.pts or 0) > state.start_pts:
            return True  # an earlier frame than the ones held may be the nearest
        if state.eof:
            return False
        cur_s = _time(state.cur)
        target = ft + _SEEK_SLACK_FRAMES / self.fps
        if state.key_s:  # seek when a keyframe lies between here and the target
            k = bisect.bisect_right(state.key_s, target + 1e-9) - 1
            return k >= 0 and state.key_s[k] > cur_s + 1e-9
        return ft - cur_s > max(SEEK_GAP_S, state.max_gop_s)

    def _seek(self, state: _Open, target_s: float) -> None:
        """Seek to the keyframe at or before file time ``target_s`` and decode its first frame.

        The nearest frame to a time ``t`` is never before the last keyframe at or before ``t`` (that
        keyframe would be nearer), so seeking there and decoding forward finds it.
        """
        tb = state.time_base
        target_pts = math.floor(target_s / tb + 1e-6)
        seek_pts = target_pts
        step = max(1, round(1 / (self.fps * tb)))
        _free_memory.after_seek()
        for attempt in range(_SEEK_TRIES):
            self._reset(state)
            state.container.seek(max(seek_pts, state.start_pts), backward=True, any_frame=False, stream=state.stream)
            state.frames = state.container.decode(state.stream)
            state.last_key_s = None
            first = self._advance(state)
            if first is None or int(first.pts or 0) <= max(target_pts, state.start_pts) or seek_pts <= state.start_pts:
                return
            # landed after the target (a reordered stream's keyframe): seek before this frame's decode time
            back = first.dts if first.dts is not None else first.pts
            seek_pts = min(seek_pts, int(back or 0)) - step * 2**attempt
            log.debug("%s: seek to %.4f s landed at %.4f s; seeking earlier", self.path, target_s, _time(first))

    def _advance(self, state: _Open) -> VideoFrame | None:
        """Decode the next frame into ``state.cur`` (keeping the previous one) and return it, or mark the end."""
        assert state.frames is not None
        for frame in state.frames:
            if frame.pts is None:
                continue
            if frame.key_frame:
                t = _time(frame)
                if state.last_key_s is not None:
                    state.max_gop_s = max(state.max_gop_s, t - state.last_key_s)
                state.last_key_s = t
            state.prev, state.cur = state.cur, frame
            self._decoded += 1
            return frame
        state.eof = True
        return None


class _FreeMemory:
    """Give freed heap memory back to the OS now and then (glibc only).

    Thousands of seek + decode cycles leave FFmpeg's freed packet and frame buffers scattered over
    glibc's heap, which then keeps them resident: RSS grows by ~100 MB per few thousand seeks
    although nothing leaks. ``malloc_trim(0)`` (well under a millisecond here) returns those pages.
    """

    every_seeks = 128

    def __init__(self) -> None:
        self.seeks = 0
        self._trim: Any = None
        if sys.platform.startswith("linux"):
            try:
                self._trim = ctypes.CDLL(None).malloc_trim
            except (OSError, AttributeError):  # not glibc (musl, …)
                self._trim = None

    def after_seek(self) -> None:
        self.seeks += 1
        if self.seeks % self.every_seeks == 0:
            self.now()

    def now(self) -> None:
        if self._trim is not None:
            self._trim(0)


_free_memory = _FreeMemory()


def _close_iterator(frames: Iterator[VideoFrame] | None) -> None:
    """Close an abandoned ``container.decode()`` generator: left to the garbage collector, PyAV's
    generators keep their packets and frames alive (hundreds of MB over a few thousand seeks)."""
    close = getattr(frames, "close", None)
    if close is not None:
        close()


def _time(frame: VideoFrame) -> float:
    """A decoded frame's presentation time, seconds of the file."""
    t = frame.time
    return math.nan if t is None else float(t)
