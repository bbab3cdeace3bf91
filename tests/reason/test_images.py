"""Prompt images (design §3): time points per phase, triptychs, JPEG."""

from __future__ import annotations

import io
import itertools
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from phaselabel.config import FramesConfig
from phaselabel.episode import Episode
from phaselabel.reason.images import encode_jpeg, phase_time_points, phase_triptychs, triptych
from phaselabel.video import VideoFrameSource
from support.videos import FPS, W, make_video

Image = pytest.importorskip("PIL.Image")
pytest.importorskip("av")


# ------------------------------------------------------------------ time points
def test_phase_time_points_exact_values() -> None:
    cfg = FramesConfig()
    assert phase_time_points(0.0, 4.0, fps=15, config=cfg) == pytest.approx([0.0, 2.0, 59 / 15])
    assert phase_time_points(10.0, 11.0, fps=15, config=cfg) == pytest.approx([10.0, 10.0 + 14 / 15])
    assert phase_time_points(2.0, 2.0 + 1 / 15, fps=15, config=cfg) == [2.0]  # one frame: one point
    assert phase_time_points(0.0, 2 / 15, fps=15, config=cfg) == pytest.approx([0.0, 1 / 15])
    assert phase_time_points(0.0, 3 / 30, fps=30, config=FramesConfig(min_points=3)) == pytest.approx(
        [0.0, 1 / 30, 2 / 30]
    )
    # long phase: capped at max_points; inner points on the frame grid
    assert phase_time_points(0.0, 20.0, fps=15, config=cfg) == pytest.approx(
        [0.0, 60 / 15, 120 / 15, 179 / 15, 239 / 15, 299 / 15]
    )
    assert phase_time_points(0.0, 6.0, fps=30, config=cfg) == pytest.approx([0.0, 45 / 30, 90 / 30, 134 / 30, 179 / 30])
    with pytest.raises(ValueError, match="start_s < end_s"):
        phase_time_points(1.0, 1.0, fps=15, config=cfg)


@settings(max_examples=200, deadline=None)
@given(
    start_frame=st.integers(0, 10_000),
    n_frames=st.integers(1, 2_000),
    fps=st.sampled_from([10.0, 15.0, 30.0, 29.97]),
    step_s=st.floats(0.2, 5.0),
    min_points=st.integers(1, 4),
    extra=st.integers(0, 6),
)
def test_phase_time_points_invariants(
    start_frame: int, n_frames: int, fps: float, step_s: float, min_points: int, extra: int
) -> None:
    cfg = FramesConfig(step_s=step_s, min_points=min_points, max_points=min_points + extra)
    start, end = start_frame / fps, (start_frame + n_frames) / fps
    points = phase_time_points(start, end, fps=fps, config=cfg)
    wanted = min(max(int(np.floor(n_frames / fps / step_s + 1e-9)) + 1, min_points), min_points + extra)
    assert len(points) == min(wanted, n_frames) or (wanted == 1 and len(points) == 1)
    assert points[0] == start
    assert points[-1] == pytest.approx(end - 1 / fps) or len(points) == 1
    assert all(b > a for a, b in itertools.pairwise(points))
    frame_offsets = (np.asarray(points) - start) * fps
    np.testing.assert_allclose(frame_offsets, np.round(frame_offsets), atol=1e-6)


# ------------------------------------------------------------------ images
def test_triptych_shapes_and_blank_panels() -> None:
    cfg = FramesConfig(panel_height_px=96)
    head = np.full((720, 1280, 3), 200, np.uint8)
    wrist = np.full((48, 64, 3), 120, np.uint8)
    img = triptych(wrist, head, None, time_s=12.4, config=cfg)
    sep = 2
    assert img.dtype == np.uint8
    assert img.shape == (96, 128 + sep + 171 + sep + 96, 3)
    blank = img[:, -96:]
    assert np.median(blank) == 48  # dark grey
    assert blank.max() > 150  # with a readable label
    assert (img[:, 128:130] == 255).all()  # white separator
    # the time label sits top-left on a dark box
    assert (img[:8, :60] < 40).any() and (img[:30, :80] > 200).any()
    nothing = triptych(None, None, None, time_s=None, config=FramesConfig(panel_height_px=16))
    assert nothing.shape == (16, 3 * 16 + 2 * 2, 3)
    grey = triptych(np.zeros((40, 40), np.uint8), None, None, time_s=0.0, config=cfg)
    assert grey.shape[0] == 96
    with pytest.raises(ValueError, match=r"left wrist image must be \(H, W, 3\)"):
        triptych(np.zeros((4, 4, 2), np.uint8), None, None, time_s=None, config=cfg)


def test_encode_jpeg_round_trips_through_pillow() -> None:
    image = np.zeros((30, 40, 3), np.uint8)
    image[:, :20] = (250, 10, 10)
    data = encode_jpeg(image, quality=90)
    assert data[:2] == b"\xff\xd8"
    back = np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
    assert back.shape == (30, 40, 3)
    assert abs(int(back[15, 5, 0]) - 250) < 12 and int(back[15, 35].max()) < 12
    with pytest.raises(ValueError, match="quality"):
        encode_jpeg(image, quality=100)


def test_phase_triptychs_with_one_camera_missing(tmp_path: Path) -> None:
    head_path = make_video(tmp_path, 90, name="head.mp4")
    left_path = make_video(tmp_path, 90, name="left.mp4")
    t = 90
    head = VideoFrameSource(head_path, fps=FPS, key="head")
    left = VideoFrameSource(left_path, fps=FPS, key="left_wrist")
    ep = Episode.build(episode_id="v", fps=15, left_ee=np.zeros((t, 3)), cameras={"head": head, "left_wrist": left})
    cfg = FramesConfig(panel_height_px=48)
    out = phase_triptychs(ep, 1.0, 5.0, cfg)
    assert [round(ts, 4) for ts, _ in out] == [round(x, 4) for x in phase_time_points(1.0, 5.0, fps=15, config=cfg)]
    assert len(out) == 3
    for ts, jpeg in out:
        img = np.asarray(Image.open(io.BytesIO(jpeg)).convert("RGB"))
        assert img.shape == (48, 64 + 2 + 64 + 2 + 48, 3)
        head_panel = img[:, 66:130]
        column = int(np.argmax(head_panel[:, :, 0].astype(np.int64).sum(axis=0)))
        assert column == round(ts * FPS) % W  # the head panel shows the frame at ts
        assert abs(float(np.median(img[:, -48:])) - 48) < 8  # right wrist: blank panel
    head.close()
    left.close()
