"""The annotated video (``phaselabel.export.render``): frames, size, and the text that follows the rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from phaselabel.aggregate.rows import StreamRow
from phaselabel.datasets.lerobot import open_lerobot
from phaselabel.datasets.synthetic import generate
from phaselabel.errors import ConfigError, DatasetError
from phaselabel.export.render import RenderConfig, render_episode
from phaselabel.segment.gripper import GripperEvent
from phaselabel.testing.lerobot_writer import write_lerobot

av = pytest.importorskip("av")
pytest.importorskip("PIL")

FPS = 15.0
VIDEO_H = 480  # the 64x48 head video scaled to 640 wide
LINE_H = 14 + 6  # font_px + 6
TEXT_H = 4 * LINE_H + 4


def _row(
    stream: str, start: int, end: int, kind: str, verb: str, obj: str | None, events: tuple[GripperEvent, ...] = ()
) -> StreamRow:
    return StreamRow(
        stream=stream,  # type: ignore[arg-type]
        start_frame=start,
        end_frame=end,
        start_s=start / FPS,
        end_s=end / FPS,
        kind=kind,
        verbs=(verb,),
        object=obj,
        event="STABLE",
        description="",
        phase_ids=(),
        gripper_events=events,
    )


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("render") / "ds"
    return write_lerobot(
        [generate("pick_place", seed=0, fps=FPS)],
        root,
        version="v3.0",
        layout="galaxea",
        video_size=(64, 48),
        codec="h264",
    )


def _decode(path: Path) -> list[NDArray[np.uint8]]:
    with av.open(str(path)) as container:
        return [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]


def _line(frame: NDArray[np.uint8], k: int) -> NDArray[np.float64]:
    """Text line ``k`` of the panel (0: the sentence, 1-3: base, left, right) as floats."""
    top = VIDEO_H + 2 + k * LINE_H
    return frame[top : top + LINE_H, :, :].astype(np.float64)


def _differ(a: NDArray[np.uint8], b: NDArray[np.uint8], k: int) -> int:
    """Pixels of text line ``k`` that differ by more than codec noise (text is ~200 levels off the background)."""
    return int((np.abs(_line(a, k) - _line(b, k)).max(axis=2) > 64).sum())


def test_render_draws_the_current_rows(dataset: Path, tmp_path: Path) -> None:
    source = open_lerobot(dataset, profile="galaxea")
    episode = source.load(0)
    n = episode.n_frames
    close = GripperEvent(arm="left", kind="close", frame=150, t_s=150 / FPS)
    rows = {
        "base": [_row("base", 0, n, "idle", "idle", None)],
        "left": [
            _row("left", 0, 100, "approach", "reach", "cup"),
            _row("left", 100, n, "grasp", "grasp", "cup", (close,)),
        ],
        "right": [_row("right", 0, n, "hold", "hold", "plate")],
    }
    result = render_episode(episode, rows, tmp_path / "clip.mp4")
    episode.close()
    assert (result.camera, result.frames, result.width, result.fps) == ("head", n, 640, FPS)
    assert result.height == VIDEO_H + TEXT_H + 3 * 8 + 6  # text lines, then the three timeline stripes

    frames = _decode(result.path)
    assert len(frames) == n
    assert {f.shape for f in frames} == {(result.height, 640, 3)}

    same, changed = 10, 100  # changed pixels of a text line: codec noise vs other text
    # frames 90 and 95 show the same rows; at 100 the left row changes (and so the sentence), not the others
    assert _differ(frames[90], frames[95], 2) < same and _differ(frames[90], frames[95], 0) < same
    assert _differ(frames[95], frames[105], 2) > changed
    assert _differ(frames[95], frames[105], 0) > changed
    assert _differ(frames[95], frames[105], 1) < same and _differ(frames[95], frames[105], 3) < same
    # the gripper event is written on the left line for one second after it
    assert _differ(frames[149], frames[151], 2) > changed
    assert _differ(frames[151], frames[160], 2) < same
    assert _differ(frames[149], frames[170], 2) < same
    # the timeline's cursor moves: the bar differs between frames, the panel background stays dark
    bar = slice(VIDEO_H + TEXT_H, result.height)
    assert float(np.abs(frames[10][bar].astype(float) - frames[300][bar].astype(float)).mean()) > 0.5
    assert float(frames[95][VIDEO_H + TEXT_H - 2 : VIDEO_H + TEXT_H, :].mean()) < 40


def test_render_errors(dataset: Path, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="width_px"):
        RenderConfig(width_px=101)
    source = open_lerobot(dataset, profile="galaxea")
    episode = source.load(0)
    with pytest.raises(DatasetError, match="no camera 'top'"):
        render_episode(episode, {}, tmp_path / "clip.mp4", camera="top")
    episode.close()
    plain = write_lerobot([generate("pick_place", seed=0, fps=FPS)], tmp_path / "plain", version="v2.1", videos=False)
    episode = open_lerobot(plain, profile="galaxea").load(0)
    with pytest.raises(DatasetError, match="the episode has no cameras"):
        render_episode(episode, {}, tmp_path / "clip.mp4")
    assert not (tmp_path / "clip.mp4").exists()
