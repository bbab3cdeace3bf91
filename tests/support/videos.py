"""Test videos whose frames say their index (shared by the video and prompt-image tests)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from phaselabel.video import CODECS, available_codecs, write_video

FPS = 15.0
W, H = 64, 48
CAN = available_codecs()


def frame_for(index: int) -> NDArray[np.uint8]:
    """A (48, 64, 3) frame whose bright red column is ``index % 64`` and whose green level is ``index // 64``."""
    a = np.zeros((H, W, 3), np.uint8)
    a[:, index % W, 0] = 255
    a[:, :, 1] = 40 * (index // W)
    return a


def index_of(image: NDArray[np.uint8]) -> int:
    """Read back the index :func:`frame_for` drew, despite compression."""
    column = int(np.argmax(image[:, :, 0].astype(np.int64).sum(axis=0)))
    return column + W * round(float(image[:, :, 1].mean()) / 40)


def frames(start: int, stop: int) -> Iterator[NDArray[np.uint8]]:
    return (frame_for(i) for i in range(start, stop))


def make_video(
    folder: Path, n: int = 60, *, codec: str = "h264", gop_s: float | None = 1.0, name: str | None = None
) -> Path:
    if not CAN[codec]["encode"]:
        pytest.skip(f"this PyAV build cannot encode {codec} ({CODECS[codec]})")
    return write_video(folder / (name or f"{codec}.mp4"), frames(0, n), fps=FPS, codec=codec, gop_s=gop_s)
