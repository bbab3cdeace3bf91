"""Prompt images (design §3): time points per phase, pictures of the cameras an episode has, JPEG."""

from __future__ import annotations

import io
import itertools
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from phaselabel.config import FramesConfig
from phaselabel.episode import Episode
from phaselabel.errors import ConfigError, VideoError
from phaselabel.reason.images import CAMERAS, encode_jpeg, phase_time_points, phase_triptychs, picture_views, triptych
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
GREY = (48, 48, 48)  # the colour of a blank panel


def _camera(rgb: tuple[int, int, int], size: tuple[int, int] = (640, 480)) -> NDArray[np.uint8]:
    """A size[0] x size[1] frame: a flat colour with a darker grid, so scaling shows in the pixels."""
    a = np.empty((size[1], size[0], 3), np.uint8)
    a[:] = rgb
    a[::16] //= 2
    a[:, ::16] //= 2
    return a


def _scaled(image: NDArray[np.uint8], height: int) -> NDArray[np.uint8]:
    """``image`` scaled to ``height`` the way a picture scales a view (aspect kept, bilinear)."""
    width = round(image.shape[1] * height / image.shape[0])
    return np.asarray(
        Image.fromarray(image).resize((width, height), Image.Resampling.BILINEAR, reducing_gap=1.5), dtype=np.uint8
    )


def _has_blank_panel(img: NDArray[np.uint8]) -> bool:
    """Whether some 16x16 block is blank-panel grey (anti-aliased text alone has a few grey pixels)."""
    grey = (img == GREY).all(axis=2)
    return bool(np.lib.stride_tricks.sliding_window_view(grey, (16, 16)).all(axis=(2, 3)).any())


LEFT, HEAD, RIGHT = _camera((200, 170, 150)), _camera((210, 220, 200)), _camera((150, 170, 210))


def test_default_view_heights_read_a_640x480_head_view_at_448_px() -> None:
    cfg = FramesConfig()
    assert (cfg.head_height_px, cfg.wrist_height_px) == (448, 224)
    for bad in (15, 0, 300.0, True):
        with pytest.raises(ConfigError, match=r"FramesConfig\.head_height_px must be an integer >= 16"):
            FramesConfig(head_height_px=bad)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"FramesConfig\.wrist_height_px must be an integer >= 16, got 8"):
        FramesConfig(wrist_height_px=8)


def test_picture_views_keep_the_left_wrist_head_right_wrist_order() -> None:
    assert CAMERAS == ("left_wrist", "head", "right_wrist")
    assert picture_views({"right_wrist": 1, "head": 2, "left_wrist": 3}) == CAMERAS
    assert picture_views(["right_wrist", "head"]) == ("head", "right_wrist")
    assert picture_views({"head": 0, "front": 1}) == ("head",)  # other cameras are not shown
    assert picture_views({}) == ()


def test_head_only_picture_is_the_head_view_scaled_to_the_head_height() -> None:
    img = triptych({"head": HEAD}, time_s=3.0, config=FramesConfig())
    assert img.shape == (448, 597, 3)  # 640x480 at 448 px high; no other panel, no separator
    view = _scaled(HEAD, 448)
    # away from the time label (top left) and the caption (bottom left) the picture is the view itself
    np.testing.assert_array_equal(img[60:400], view[60:400])
    np.testing.assert_array_equal(img[:, 200:], view[:, 200:])
    assert not _has_blank_panel(img)
    assert (img[:12, :40] == 0).any() and (img[:40, :100] == 255).any()  # time on a dark box, top left
    small = triptych({"head": HEAD}, time_s=None, config=FramesConfig(head_height_px=96))
    np.testing.assert_array_equal(small[:, 40:], _scaled(HEAD, 96)[:, 40:])
    assert small.shape == (96, 128, 3)


def test_three_view_picture_sizes_and_layout() -> None:
    cfg = FramesConfig()
    img = triptych({"right_wrist": RIGHT, "head": HEAD, "left_wrist": LEFT}, time_s=12.4, config=cfg)
    assert img.shape == (448, 299 + 2 + 597 + 2 + 299, 3)
    assert not _has_blank_panel(img)
    assert (img[:, 299:301] == 255).all() and (img[:, 898:900] == 255).all()  # white separators
    # wrist views 299x224, centred on black strips; the head view in the middle at full height
    # (captions sit bottom left in each view, so the comparisons start 100 px into a view)
    np.testing.assert_array_equal(img[112:336, 100:299], _scaled(LEFT, 224)[:, 100:])
    np.testing.assert_array_equal(img[112:336, 1000:], _scaled(RIGHT, 224)[:, 100:])
    np.testing.assert_array_equal(img[:, 401:898], _scaled(HEAD, 448)[:, 100:])
    assert (img[:112, 900:] == 0).all() and (img[336:, 900:] == 0).all()
    assert (img[336:, :299] == 0).all() and (img[:112, 150:299] == 0).all()
    assert (img[:40, :100] == 255).any()  # the time is written top left, over the black strip


def test_pictures_hold_only_the_cameras_the_episode_has() -> None:
    cfg = FramesConfig()
    one_arm = triptych({"head": HEAD, "right_wrist": RIGHT}, time_s=1.0, config=cfg)
    assert one_arm.shape == (448, 597 + 2 + 299, 3) and not _has_blank_panel(one_arm)
    np.testing.assert_array_equal(one_arm[112:336, 699:], _scaled(RIGHT, 224)[:, 100:])
    wrists = triptych({"left_wrist": LEFT, "right_wrist": RIGHT}, time_s=1.0, config=cfg)
    assert wrists.shape == (224, 299 + 2 + 299, 3) and not _has_blank_panel(wrists)
    np.testing.assert_array_equal(wrists[:, 401:], _scaled(RIGHT, 224)[:, 100:])
    wide = triptych({"head": _camera((90, 90, 90), (1280, 720))}, time_s=None, config=cfg)
    assert wide.shape == (448, 796, 3)
    sized = triptych(
        {"head": HEAD, "left_wrist": LEFT}, time_s=None, config=FramesConfig(head_height_px=480, wrist_height_px=120)
    )
    assert sized.shape == (480, 160 + 2 + 640, 3)
    np.testing.assert_array_equal(sized[:, 162:][:, 100:], HEAD[:, 100:])  # 640x480 at 480 px: the frame itself


def test_a_missing_frame_of_an_existing_camera_is_a_grey_square() -> None:
    img = triptych({"head": HEAD, "right_wrist": None}, time_s=None, config=FramesConfig())
    assert img.shape == (448, 597 + 2 + 224, 3)
    blank = img[112:336, 599:]
    assert np.median(blank) == 48 and blank.max() > 150  # dark grey with a readable label
    assert (img[:112, 599:] == 0).all()
    nothing = triptych({}, time_s=2.0, config=FramesConfig())
    assert nothing.shape == (224, 448, 3)  # no camera at all: one placeholder, wider than tall
    assert np.median(nothing) == 48 and (nothing[:30, :80] > 200).any()
    grey = triptych({"head": np.zeros((40, 40), np.uint8)}, time_s=0.0, config=FramesConfig(head_height_px=96))
    assert grey.shape == (96, 96, 3)
    with pytest.raises(ValueError, match=r"head image must be \(H, W, 3\)"):
        triptych({"head": np.zeros((4, 4, 2), np.uint8)}, time_s=None, config=FramesConfig())
    with pytest.raises(ValueError, match=r"unknown camera\(s\) \['front'\]"):
        triptych({"front": HEAD}, time_s=None, config=FramesConfig())  # type: ignore[dict-item]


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


def test_phase_triptychs_show_only_the_cameras_present(tmp_path: Path) -> None:
    head_path = make_video(tmp_path, 90, name="head.mp4")
    left_path = make_video(tmp_path, 90, name="left.mp4")
    t = 90
    head = VideoFrameSource(head_path, fps=FPS, key="head")
    left = VideoFrameSource(left_path, fps=FPS, key="left_wrist")
    ep = Episode.build(episode_id="v", fps=15, left_ee=np.zeros((t, 3)), cameras={"head": head, "left_wrist": left})
    cfg = FramesConfig(head_height_px=96, wrist_height_px=48)
    out = phase_triptychs(ep, 1.0, 5.0, cfg)
    assert [round(ts, 4) for ts, _ in out] == [round(x, 4) for x in phase_time_points(1.0, 5.0, fps=15, config=cfg)]
    assert len(out) == 3
    for ts, jpeg in out:
        img = np.asarray(Image.open(io.BytesIO(jpeg)).convert("RGB"))
        assert img.shape == (96, 64 + 2 + 128, 3)  # [left wrist | head]: no room for the missing right wrist
        head_panel = img[:, 66:]
        column = int(np.argmax(head_panel[:, :, 0].astype(np.int64).sum(axis=0)))
        assert column // 2 == round(ts * FPS) % W  # the head view shows the frame at ts (scaled 2x)
        left_panel = img[24:72, :64]
        column = int(np.argmax(left_panel[:, :, 0].astype(np.int64).sum(axis=0)))
        assert column == round(ts * FPS) % W  # the left wrist view too, centred at its own height
    head_only = Episode.build(episode_id="h", fps=15, left_ee=np.zeros((t, 3)), cameras={"head": head})
    for _, jpeg in phase_triptychs(head_only, 1.0, 2.0, cfg):
        with Image.open(io.BytesIO(jpeg)) as img:
            assert img.size == (128, 96)  # the head view alone
    blank = Episode.build(episode_id="b", fps=15, left_ee=np.zeros((t, 3)))
    for _, jpeg in phase_triptychs(blank, 1.0, 2.0, cfg):
        with Image.open(io.BytesIO(jpeg)) as img:
            assert img.size == (96, 48)  # no camera: the placeholder
    head.close()
    left.close()


def test_a_camera_that_cannot_deliver_its_frames_is_an_error(tmp_path: Path) -> None:
    head = VideoFrameSource(tmp_path / "missing.mp4", fps=FPS, key="head")
    ep = Episode.build(episode_id="m", fps=15, left_ee=np.zeros((90, 3)), cameras={"head": head})
    with pytest.raises(VideoError):
        phase_triptychs(ep, 1.0, 2.0, FramesConfig())
