"""The pictures of a phase shown to the reasoner (design §3 frames): time points, pictures, JPEG.

:func:`phase_time_points` picks the times at which a phase is shown; :func:`triptych` composes one
time point's picture from the views the episode has, in the order [left wrist | head | right wrist],
labelled with its time; :func:`encode_jpeg` encodes it; :func:`phase_triptychs` does all three for
one phase of an episode, asking each camera (a :class:`~phaselabel.episode.FrameSource`, e.g.
:class:`phaselabel.video.VideoFrameSource`) once.

Pillow is an optional dependency (``pip install 'phaselabel[video]'``); it is imported when first needed.
"""

from __future__ import annotations

import io
import math
from collections.abc import Iterable, Mapping
from functools import lru_cache
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from phaselabel.config import FramesConfig
from phaselabel.errors import MissingExtraError, VideoError

if TYPE_CHECKING:
    from PIL import Image, ImageFont

    from phaselabel.episode import Episode

__all__ = [
    "CAMERAS",
    "Camera",
    "encode_jpeg",
    "phase_time_points",
    "phase_triptychs",
    "picture_views",
    "triptych",
    "view_height_px",
]

Camera = Literal["left_wrist", "head", "right_wrist"]
CAMERAS: tuple[Camera, Camera, Camera] = ("left_wrist", "head", "right_wrist")
"""Camera names in picture order, left to right."""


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
_PAD_RGB = (0, 0, 0)
_BLANK_RGB = (48, 48, 48)
_SEPARATOR_RGB = (255, 255, 255)
_TEXT_RGB = (255, 255, 255)
_BOX_RGB = (0, 0, 0)
_BLANK_TEXT_RGB = (200, 200, 200)


def picture_views(cameras: Iterable[str]) -> tuple[Camera, ...]:
    """The views a picture holds: the cameras of :data:`CAMERAS` among ``cameras``, left to right.

    Example: ``picture_views({"head": ..., "right_wrist": ...})`` is ``("head", "right_wrist")``.
    """
    have = set(cameras)
    return tuple(c for c in CAMERAS if c in have)


def view_height_px(camera: Camera, config: FramesConfig) -> int:
    """The height of ``camera``'s view in a picture, pixels."""
    return config.head_height_px if camera == "head" else config.wrist_height_px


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


def _blank_panel(label: str, width: int, height: int) -> Image.Image:
    """A dark grey ``width`` x ``height`` panel saying ``label``, word-wrapped and shrunk to fit."""
    _require_pil()
    from PIL import Image, ImageDraw

    panel = Image.new("RGB", (width, height), _BLANK_RGB)
    draw = ImageDraw.Draw(panel)
    words = label.split()
    size = min(width, height)
    for font_px in range(max(8, size // 14), 5, -1):
        font = _font(font_px)
        lines: list[str] = []
        for word in words:
            trial = f"{lines[-1]} {word}" if lines else word
            if lines and draw.textlength(trial, font=font) <= 0.9 * width:
                lines[-1] = trial
            else:
                lines.append(word)
        if max(draw.textlength(line, font=font) for line in lines) <= 0.95 * width:
            break
    text = "\n".join(lines)
    draw.multiline_text((width / 2, height / 2), text, font=font, fill=_BLANK_TEXT_RGB, anchor="mm", align="center")
    return panel


def triptych(
    views: Mapping[Camera, NDArray[np.uint8] | None], *, time_s: float | None, config: FramesConfig
) -> NDArray[np.uint8]:
    """Compose one time point's picture: the given views side by side, labelled with its time.

    Named for the full layout [left wrist | head | right wrist]; a picture holds only the cameras
    in ``views``, in that order, so a head camera alone gives a picture of the head view alone.
    Each view is scaled (aspect kept) to :func:`view_height_px` high (``config.head_height_px``
    for the head, ``config.wrist_height_px`` for a wrist) and centred vertically on a black strip
    as high as the tallest view; a thin white line separates views. A view whose frame is
    ``None`` (the camera exists but gave no frame) is a dark grey square saying so. Each view
    carries a small caption bottom-left; the time is written top-left on a dark box
    (``t = 12.40 s``). With no view at all the picture is a dark grey placeholder,
    ``config.wrist_height_px`` high and twice as wide, saying that the recording has no camera.

    Args:
        views: camera name (of :data:`CAMERAS`) to its (H, W, 3) uint8 RGB frame, or ``None``
            when that camera's frame is missing; cameras the episode lacks are left out.
        time_s: the time to print, seconds from the episode start; ``None`` prints none.
        config: view heights.

    Returns:
        (H, W, 3) uint8 RGB picture: ``H`` the tallest view's height, ``W`` the sum of the view
        widths plus one separator between each two.
    """
    _require_pil()
    from PIL import Image, ImageDraw

    unknown = sorted(set(views) - set(CAMERAS))
    if unknown:
        raise ValueError(f"unknown camera(s) {unknown}; a picture holds only {', '.join(CAMERAS)}")
    order = picture_views(views)
    panels: list[tuple[str, Image.Image, bool]] = []  # (caption, panel, shows a frame)
    for camera in order:
        caption = camera.replace("_", " ")
        h = view_height_px(camera, config)
        image = views[camera]
        if image is None:
            panels.append((caption, _blank_panel(f"no {caption} frame", h, h), False))
            continue
        a = _as_rgb(image, caption)
        w = max(1, round(a.shape[1] * h / a.shape[0]))
        panels.append((caption, Image.fromarray(a).resize((w, h), Image.Resampling.BILINEAR, reducing_gap=1.5), True))
    if not panels:
        h = config.wrist_height_px
        panels.append(("", _blank_panel("no camera in this recording", 2 * h, h), False))
    height = max(p.height for _, p, _ in panels)
    text_px = min(height, config.wrist_height_px)  # separators, captions, time: one size on every picture
    sep = max(2, text_px // 80)
    pad = max(1, text_px // 112)
    width = sum(p.width for _, p, _ in panels) + sep * (len(panels) - 1)
    canvas = Image.new("RGB", (width, height), _SEPARATOR_RGB)
    draw = ImageDraw.Draw(canvas)
    small = _font(max(8, text_px // 18))
    x = 0
    for caption, panel, shows in panels:
        y = (height - panel.height) // 2
        if panel.height < height:
            draw.rectangle((x, 0, x + panel.width - 1, height - 1), fill=_PAD_RGB)
        canvas.paste(panel, (x, y))
        if shows:
            cb = draw.textbbox((0, 0), caption, font=small)
            bottom = y + panel.height
            _text_box(draw, (x + 2 * pad, bottom - (cb[3] - cb[1]) - 3 * pad - cb[1]), caption, small, pad)
        x += panel.width + sep
    if time_s is not None:
        big = _font(max(10, text_px // 10))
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
    """The JPEG pictures of one phase, one per time point of :func:`phase_time_points`.

    Each picture holds the views of the cameras of :data:`CAMERAS` that ``episode.cameras`` has
    (see :func:`triptych`); each of them is asked once, for all time points together. Cameras the
    episode lacks take no room; an episode with no camera gets a placeholder per time point.

    Args:
        episode: the episode (``fps`` and ``cameras`` are used).
        start_s: phase start, seconds from the episode start.
        end_s: phase end (exclusive), seconds.
        config: time points, view heights and JPEG quality.

    Returns:
        ``[(time_s, jpeg_bytes), ...]`` in time order.

    Raises:
        VideoError: a camera cannot deliver a frame (see :meth:`phaselabel.video.VideoFrameSource.frames_at`).
    """
    times = phase_time_points(start_s, end_s, fps=episode.fps, config=config)
    per_camera: dict[Camera, list[NDArray[np.uint8]]] = {}
    for name in picture_views(episode.cameras):
        frames = episode.cameras[name].frames_at(times)
        if len(frames) != len(times):
            raise VideoError(
                f"camera {name!r} returned {len(frames)} frames for {len(times)} times",
                episode=episode.episode_id,
                field=name,
            )
        per_camera[name] = frames
    out: list[tuple[float, bytes]] = []
    for i, t in enumerate(times):
        views: dict[Camera, NDArray[np.uint8] | None] = {name: frames[i] for name, frames in per_camera.items()}
        image = triptych(views, time_s=t, config=config)
        out.append((t, encode_jpeg(image, quality=config.jpeg_quality)))
    return out
