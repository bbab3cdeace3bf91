"""An annotated video of one episode, for sharing: a camera with the label streams drawn on it.

Each output frame is the episode's camera frame at that time (the head view, or the first camera the
episode has), scaled to :attr:`RenderConfig.width_px`, above a panel that shows

* the frame's subtask sentence (:func:`phaselabel.export.lerobot_writeback.subtask_sentence`);
* per stream (base, left, right) the current row: kind, verb and object, and ``[close]`` / ``[open]``
  for :attr:`RenderConfig.event_show_s` after each gripper event of that arm;
* a timeline bar: one stripe per stream coloured by row kind, gripper events as ticks, and a cursor
  at the current time.

Frames are decoded in batches of :attr:`RenderConfig.batch_frames` and encoded as they are made
(:func:`phaselabel.video.write_video` consumes them lazily), so memory stays flat whatever the
episode's length. The text panels are drawn once per distinct content.

Needs PyAV and Pillow (``pip install 'phaselabel[video]'``).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from phaselabel.aggregate.rows import STREAMS, StreamRow
from phaselabel.episode import Episode
from phaselabel.errors import ConfigError, DatasetError, MissingExtraError
from phaselabel.export.lerobot_writeback import subtask_sentence
from phaselabel.segment.gripper import GripperEvent
from phaselabel.video import CODECS, write_video

if TYPE_CHECKING:
    from PIL.ImageFont import FreeTypeFont, ImageFont

__all__ = ["KIND_COLOURS", "RenderConfig", "RenderResult", "render_episode"]

#: Stripe colour (RGB) of each row kind on the timeline; unknown kinds are grey.
KIND_COLOURS: dict[str, tuple[int, int, int]] = {
    "idle": (70, 70, 70),
    "approach": (66, 133, 244),
    "grasp": (219, 68, 55),
    "hold": (244, 160, 0),
    "release": (15, 157, 88),
    "retract": (0, 172, 193),
    "contact": (171, 71, 188),
    "tool-use": (255, 112, 67),
    "navigate": (124, 179, 66),
    "turn": (141, 110, 99),
}
_EVENT_COLOURS = {"close": (255, 255, 255), "open": (0, 0, 0)}
_BACKGROUND = (24, 24, 24)
_TEXT = (235, 235, 235)
_CURSOR = (255, 255, 255)


@dataclass(frozen=True, kw_only=True)
class RenderConfig:
    """How the annotated video looks.

    Attributes:
        width_px: output width in pixels (even, >= 160); the camera frame is scaled to it.
        font_px: text height in pixels (>= 8).
        stripe_px: height of each stream's timeline stripe, pixels (>= 2).
        event_show_s: how long a gripper event stays written after it happens, seconds (>= 0).
        batch_frames: camera frames decoded per request (>= 1).
        codec: video codec (``h264``, ``hevc``, ``av1``).
    """

    width_px: int = 640
    font_px: int = 14
    stripe_px: int = 8
    event_show_s: float = 1.0
    batch_frames: int = 32
    codec: str = "h264"

    def __post_init__(self) -> None:
        if self.width_px < 160 or self.width_px % 2:
            raise ConfigError(f"RenderConfig.width_px must be an even number >= 160, got {self.width_px!r}")
        if self.font_px < 8:
            raise ConfigError(f"RenderConfig.font_px must be >= 8, got {self.font_px!r}")
        if self.stripe_px < 2:
            raise ConfigError(f"RenderConfig.stripe_px must be >= 2, got {self.stripe_px!r}")
        if not (math.isfinite(self.event_show_s) and self.event_show_s >= 0):
            raise ConfigError(f"RenderConfig.event_show_s must be a number >= 0, got {self.event_show_s!r}")
        if self.batch_frames < 1:
            raise ConfigError(f"RenderConfig.batch_frames must be >= 1, got {self.batch_frames!r}")
        if self.codec not in CODECS:
            raise ConfigError(f"RenderConfig.codec must be one of {', '.join(sorted(CODECS))}, got {self.codec!r}")


@dataclass(frozen=True, kw_only=True)
class RenderResult:
    """What :func:`render_episode` wrote.

    Attributes:
        path: the video file.
        camera: the camera drawn.
        frames: number of frames (one per episode frame).
        width, height: frame size, pixels.
        fps: frame rate, Hz.
    """

    path: Path
    camera: str
    frames: int
    width: int
    height: int
    fps: float


def _pil() -> Any:
    try:
        from PIL import Image, ImageDraw, ImageFont
    except ImportError as exc:
        raise MissingExtraError("PIL", "video") from exc
    return Image, ImageDraw, ImageFont


def _font(size: int) -> FreeTypeFont | ImageFont:
    _, _, image_font = _pil()
    try:
        return image_font.load_default(size=size)  # type: ignore[no-any-return]
    except TypeError:  # Pillow < 10.1: one bitmap size
        return image_font.load_default()  # type: ignore[no-any-return]


def _row_at(rows: Sequence[StreamRow], frame: int) -> StreamRow | None:
    return next((r for r in rows if r.start_frame <= frame < r.end_frame), None)


def _row_text(stream: str, row: StreamRow | None) -> str:
    if row is None:
        return f"{stream}: -"
    parts = [row.kind, row.verb if row.verb != row.kind else "", row.object or ""]
    return f"{stream}: " + " · ".join(p for p in parts if p)


class _Layout:
    """Sizes of the output frame: the scaled camera image, then the text lines, then the timeline."""

    def __init__(self, width: int, height: int, config: RenderConfig) -> None:
        self.width = config.width_px
        self.video_h = max(2, round(height * self.width / width / 2) * 2)
        self.line_h = config.font_px + 6
        self.text_h = 4 * self.line_h + 4
        self.bar_h = 3 * config.stripe_px + 6
        panel = self.text_h + self.bar_h
        self.height = self.video_h + panel + (panel % 2)


def _timeline(
    rows: Mapping[str, Sequence[StreamRow]], events: Sequence[GripperEvent], n: int, layout: _Layout, stripe: int
) -> NDArray[np.uint8]:
    """The timeline bar without its cursor: (bar height, width, 3)."""
    bar = np.empty((layout.height - layout.video_h - layout.text_h, layout.width, 3), dtype=np.uint8)
    bar[:] = _BACKGROUND

    def x(frame: int) -> int:
        return min(layout.width - 1, round(frame * layout.width / n))

    for k, stream in enumerate(STREAMS):
        top = 3 + k * stripe
        for row in rows.get(stream, ()):
            bar[top : top + stripe - 1, x(row.start_frame) : max(x(row.end_frame), x(row.start_frame) + 1)] = (
                KIND_COLOURS.get(row.kind, (128, 128, 128))
            )
    for e in events:
        k = STREAMS.index(e.arm)
        top = 3 + k * stripe
        bar[top : top + stripe - 1, max(0, x(e.frame) - 1) : x(e.frame) + 1] = _EVENT_COLOURS[e.kind]
    return bar


def render_episode(
    episode: Episode,
    rows: Mapping[str, Sequence[StreamRow]],
    out: str | Path,
    *,
    camera: str | None = None,
    config: RenderConfig | None = None,
) -> RenderResult:
    """Write an mp4 of one camera of ``episode`` with its label streams drawn on it.

    Args:
        episode: the episode (its cameras are read lazily; one output frame per episode frame).
        rows: per stream (``base``, ``left``, ``right``), its rows (e.g. from ``streams.json``).
        out: the video file to write (atomically).
        camera: the camera to draw; default ``head``, else the first camera the episode has.
        config: sizes, timing and codec.

    Returns:
        What was written.

    Raises:
        DatasetError: the episode has no cameras, or not the one asked for (a
            :class:`~phaselabel.errors.VideoError` when its video cannot be decoded).
        MissingExtraError: PyAV or Pillow is not installed.
    """
    cfg = config or RenderConfig()
    image_mod, draw_mod, _ = _pil()
    if not episode.cameras:
        raise DatasetError(
            "the episode has no cameras, so there is nothing to render",
            episode=episode.episode_id,
            fix="render an episode of a dataset with videos",
        )
    key = camera or ("head" if "head" in episode.cameras else next(iter(episode.cameras)))
    if key not in episode.cameras:
        raise DatasetError(
            f"no camera {key!r}; the episode has {', '.join(episode.cameras)}", episode=episode.episode_id
        )
    source = episode.cameras[key]
    times = np.asarray(episode.timestamps, dtype=np.float64)
    times = times - times[0]
    n = len(times)
    first = source.frames_at([float(times[0])])[0]
    layout = _Layout(first.shape[1], first.shape[0], cfg)
    ordered: dict[str, list[StreamRow]] = {s: sorted(rows.get(s, ()), key=lambda r: r.start_frame) for s in STREAMS}
    events = sorted(
        {(e.arm, e.kind, e.frame): e for s in ("left", "right") for r in ordered[s] for e in r.gripper_events}.values(),
        key=lambda e: e.frame,
    )
    bar = _timeline(ordered, events, n, layout, cfg.stripe_px)
    font = _font(cfg.font_px)
    name_sides = bool(ordered["left"]) and bool(ordered["right"])
    show_frames = round(cfg.event_show_s * episode.fps)
    panels: dict[tuple[str, ...], NDArray[np.uint8]] = {}

    def panel(lines: tuple[str, ...]) -> NDArray[np.uint8]:
        if lines not in panels:
            img = image_mod.new("RGB", (layout.width, layout.text_h), _BACKGROUND)
            draw = draw_mod.Draw(img)
            for i, line in enumerate(lines):
                draw.text((6, 2 + i * layout.line_h), line, fill=_TEXT, font=font)
            panels[lines] = np.asarray(img, dtype=np.uint8)
        return panels[lines]

    def lines_at(frame: int) -> tuple[str, ...]:
        here: dict[str, StreamRow | None] = {s: _row_at(ordered[s], frame) for s in STREAMS}
        out_lines = [subtask_sentence(here, name_sides=name_sides) if any(here.values()) else ""]
        for s in STREAMS:
            text = _row_text(s, here[s])
            recent = [e.kind for e in events if e.arm == s and 0 <= frame - e.frame < max(show_frames, 1)]
            if recent:
                text += f"  [{recent[-1]}]"
            out_lines.append(text)
        return tuple(out_lines)

    def frames() -> Iterator[NDArray[np.uint8]]:
        for start in range(0, n, cfg.batch_frames):
            batch = source.frames_at([float(t) for t in times[start : start + cfg.batch_frames]])
            for offset, image in enumerate(batch):
                frame = start + offset
                canvas = np.empty((layout.height, layout.width, 3), dtype=np.uint8)
                scaled = image_mod.fromarray(image).resize((layout.width, layout.video_h), image_mod.BILINEAR)
                canvas[: layout.video_h] = np.asarray(scaled, dtype=np.uint8)
                canvas[layout.video_h : layout.video_h + layout.text_h] = panel(lines_at(frame))
                rest = canvas[layout.video_h + layout.text_h :]
                rest[: bar.shape[0]] = bar
                rest[bar.shape[0] :] = _BACKGROUND
                cursor = min(layout.width - 1, round(frame * layout.width / n))
                rest[: bar.shape[0], cursor] = _CURSOR
                yield canvas

    path = write_video(out, frames(), fps=episode.fps, codec=cfg.codec)
    return RenderResult(path=path, camera=key, frames=n, width=layout.width, height=layout.height, fps=episode.fps)
