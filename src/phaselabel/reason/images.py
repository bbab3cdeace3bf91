"""The pictures of a phase shown to the reasoner (design §3 frames): time points, triptychs, JPEG.

:func:`phase_time_points` picks the times at which a phase is shown; :func:`triptych` composes one
time point's [left wrist | head | right wrist] image, labelled with its time; :func:`encode_jpeg`
encodes it; :func:`phase_triptychs` does all three for one phase of an episode, asking each camera
(a :class:`~phaselabel.episode.FrameSource`, e.g. :class:`phaselabel.video.VideoFrameSource`) once.

Pillow is an optional dependency (``pip install 'phaselabel[video]'``); it is imported when first needed.
"""

from __future__ import annotations

import io
import math
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from phaselabel.config import FramesConfig
from phaselabel.errors import MissingExtraError, VideoError

if TYPE_CHECKING:
    from PIL import Image, ImageFont

    from phaselabel.episode import Episode

__all__ = ["CAMERAS", "encode_jpeg", "phase_time_points", "phase_triptychs", "triptych"]

CAMERAS: tuple[str, str, str] = ("left_wrist", "head", "right_wrist")
"""Camera names in triptych order, left to right."""


def _require_pil() -> None:
    try:
        import PIL.Image  # noqa: F401
    except ImportError:
        raise MissingExtraError("pillow", "video") from None


# ---------------------------------------------------------------------------------------------- time points
def phase_time_points(start_s: float, end_s: float, *, fps: float, config: FramesConfig) -> list[float]:
    """The times at which a phase is shown to the reasoner (design §3).

    ``n = clamp(floor((end_s - start_s) / step_s) + 1, min_points, max_points)`` points, evenly
    spaced from the phase's first frame ``start_s`` to its last frame ``end_s - 1/fps``; inner points
    are rounded to the nearest frame time ``start_s + k / fps`` (halves round up) so that each point
    is a frame that exists. Repeated times are dropped, so a phase shorter than ``n`` frames gives
    fewer points (a one-frame phase gives ``[start_s]``).

    Args:
        start_s: phase start, seconds (the time of its first frame).
        end_s: phase end (exclusive), seconds.
        fps: frame rate, Hz.
        config: step, min and max points.

    Returns:
        Increasing times, seconds.
    """
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive finite number, got {fps!r}")
    if not (math.isfinite(start_s) and math.isfinite(end_s) and end_s > start_s):
        raise ValueError(f"a phase needs finite start_s < end_s, got [{start_s!r}, {end_s!r})")
    duration = end_s - start_s
    n = math.floor(duration / config.step_s + 1e-9) + 1
    n = min(max(n, config.min_points), config.max_points)
    last = max(start_s, end_s - 1.0 / fps)
    span_frames = (last - start_s) * fps
    points = [start_s]
    for k in range(1, n):
        t = last if k == n - 1 else start_s + math.floor(k * span_frames / (n - 1) + 0.5 + 1e-9) / fps
        t = min(t, last)
        if t > points[-1] + 1e-9:
            points.append(t)
    return points


# ---------------------------------------------------------------------------------------------- images
_BLANK_RGB = (48, 48, 48)
_SEPARATOR_RGB = (255, 255, 255)
_TEXT_RGB = (255, 255, 255)
_BOX_RGB = (0, 0, 0)
_BLANK_TEXT_RGB = (200, 200, 200)


@lru_cache(maxsize=32)
def _font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError):  # Pillow < 10.1 or no FreeType: the fixed bitmap font
        return ImageFont.load_default()


def _as_rgb(image: NDArray[np.uint8], name: str) -> NDArray[np.uint8]:
    a = np.asarray(image)
    if a.dtype != np.uint8:
        raise ValueError(f"{name} image must be uint8, got {a.dtype}")
    if a.ndim == 2:
        return np.repeat(a[:, :, None], 3, axis=2)
    if a.ndim == 3 and a.shape[2] == 3:
        return a
    if a.ndim == 3 and a.shape[2] == 4:
        return a[:, :, :3]
    if a.ndim == 3 and a.shape[2] == 1:
        return np.repeat(a, 3, axis=2)
    raise ValueError(f"{name} image must be (H, W, 3) RGB, got shape {a.shape}")


def _text_box(
    draw: Any, xy: tuple[float, float], text: str, font: ImageFont.FreeTypeFont | ImageFont.ImageFont, pad: int
) -> None:
    """Draw ``text`` with its top-left at ``xy`` on a solid dark box."""
    x0, y0, x1, y1 = draw.textbbox(xy, text, font=font)
    draw.rectangle((x0 - pad, y0 - pad, x1 + pad, y1 + pad), fill=_BOX_RGB)
    draw.text(xy, text, font=font, fill=_TEXT_RGB)


def _blank_panel(label: str, size: int) -> Image.Image:
    """A dark grey ``size`` x ``size`` panel saying ``label``, word-wrapped and shrunk to fit."""
    _require_pil()
    from PIL import Image, ImageDraw

    panel = Image.new("RGB", (size, size), _BLANK_RGB)
    draw = ImageDraw.Draw(panel)
    words = label.split()
    for font_px in range(max(8, size // 14), 5, -1):
        font = _font(font_px)
        lines: list[str] = []
        for word in words:
            trial = f"{lines[-1]} {word}" if lines else word
            if lines and draw.textlength(trial, font=font) <= 0.9 * size:
                lines[-1] = trial
            else:
                lines.append(word)
        if max(draw.textlength(line, font=font) for line in lines) <= 0.95 * size:
            break
    text = "\n".join(lines)
    draw.multiline_text((size / 2, size / 2), text, font=font, fill=_BLANK_TEXT_RGB, anchor="mm", align="center")
    return panel


def triptych(
    left: NDArray[np.uint8] | None,
    head: NDArray[np.uint8] | None,
    right: NDArray[np.uint8] | None,
    *,
    time_s: float | None,
    config: FramesConfig,
) -> NDArray[np.uint8]:
    """Compose one time point's image: [left wrist | head | right wrist], labelled with its time.

    Each panel is scaled (aspect kept) to ``config.panel_height_px`` high; a thin white line
    separates panels; a missing camera is a dark grey square panel saying so. The time is written
    top-left on a dark box (``t = 12.40 s``), and each panel carries a small caption.

    Args:
        left: (H, W, 3) uint8 RGB left-wrist frame, or ``None`` when that camera is missing.
        head: (H, W, 3) uint8 RGB head frame, or ``None``.
        right: (H, W, 3) uint8 RGB right-wrist frame, or ``None``.
        time_s: the time to print, seconds from the episode start; ``None`` prints none.
        config: panel height.

    Returns:
        (panel_height_px, W, 3) uint8 RGB image, ``W`` the sum of the panel widths plus two separators.
    """
    _require_pil()
    from PIL import Image, ImageDraw

    h = config.panel_height_px
    sep = max(2, h // 80)
    captions = ("left wrist", "head", "right wrist")
    panels: list[Image.Image] = []
    for caption, image in zip(captions, (left, head, right), strict=True):
        if image is None:
            panels.append(_blank_panel(f"no {caption} camera", h))
            continue
        a = _as_rgb(image, caption)
        w = max(1, round(a.shape[1] * h / a.shape[0]))
        panels.append(Image.fromarray(a).resize((w, h), Image.Resampling.BILINEAR, reducing_gap=1.5))
    width = sum(p.width for p in panels) + sep * (len(panels) - 1)
    canvas = Image.new("RGB", (width, h), _SEPARATOR_RGB)
    draw = ImageDraw.Draw(canvas)
    small = _font(max(8, h // 18))
    pad = max(1, h // 112)
    x = 0
    for caption, image, panel in zip(captions, (left, head, right), panels, strict=True):
        canvas.paste(panel, (x, 0))
        if image is not None:
            cb = draw.textbbox((0, 0), caption, font=small)
            _text_box(draw, (x + 2 * pad, h - (cb[3] - cb[1]) - 3 * pad - cb[1]), caption, small, pad)
        x += panel.width + sep
    if time_s is not None:
        big = _font(max(10, h // 10))
        label = f"t = {time_s:.2f} s"
        tb = draw.textbbox((0, 0), label, font=big)
        _text_box(draw, (2 * pad - tb[0] + pad, 2 * pad - tb[1] + pad), label, big, 2 * pad)
    return np.asarray(canvas, dtype=np.uint8)


def encode_jpeg(image: NDArray[np.uint8], *, quality: int) -> bytes:
    """Encode an (H, W, 3) uint8 RGB image as JPEG.

    Args:
        image: (H, W, 3) uint8 RGB.
        quality: JPEG quality, 1–95.

    Returns:
        The JPEG file's bytes.
    """
    if not (isinstance(quality, int) and 1 <= quality <= 95):
        raise ValueError(f"JPEG quality must be an integer in 1..95, got {quality!r}")
    _require_pil()
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(_as_rgb(image, "JPEG")).save(buf, format="JPEG", quality=quality)
    return buf.getvalue()


def phase_triptychs(episode: Episode, start_s: float, end_s: float, config: FramesConfig) -> list[tuple[float, bytes]]:
    """The JPEG triptychs of one phase, one per time point of :func:`phase_time_points`.

    Each camera of :data:`CAMERAS` present in ``episode.cameras`` is asked once, for all time
    points together; a missing camera becomes a blank panel.

    Args:
        episode: the episode (``fps`` and ``cameras`` are used).
        start_s: phase start, seconds from the episode start.
        end_s: phase end (exclusive), seconds.
        config: time points, panel height and JPEG quality.

    Returns:
        ``[(time_s, jpeg_bytes), ...]`` in time order.

    Raises:
        VideoError: a camera cannot deliver a frame (see :meth:`phaselabel.video.VideoFrameSource.frames_at`).
    """
    times = phase_time_points(start_s, end_s, fps=episode.fps, config=config)
    per_camera: dict[str, list[NDArray[np.uint8]] | None] = {}
    for name in CAMERAS:
        source = episode.cameras.get(name)
        if source is None:
            per_camera[name] = None
            continue
        frames = source.frames_at(times)
        if len(frames) != len(times):
            raise VideoError(
                f"camera {name!r} returned {len(frames)} frames for {len(times)} times",
                episode=episode.episode_id,
                field=name,
            )
        per_camera[name] = frames
    out: list[tuple[float, bytes]] = []
    for i, t in enumerate(times):
        panels = [None if (f := per_camera[name]) is None else f[i] for name in CAMERAS]
        image = triptych(panels[0], panels[1], panels[2], time_s=t, config=config)
        out.append((t, encode_jpeg(image, quality=config.jpeg_quality)))
    return out
