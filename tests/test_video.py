from __future__ import annotations

import io
import itertools
import pickle
import sys
from collections.abc import Iterator
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from phaselabel import video
from phaselabel.config import FramesConfig
from phaselabel.episode import Episode
from phaselabel.errors import MissingExtraError, VideoError
from phaselabel.reason.images import encode_jpeg, phase_time_points, phase_triptychs, triptych
from phaselabel.video import CODECS, VideoFrameSource, available_codecs, write_video

av = pytest.importorskip("av")
Image = pytest.importorskip("PIL.Image")

FPS = 15.0
W, H = 64, 48
CAN = available_codecs()


# ------------------------------------------------------------------ fixtures: frames that say their index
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


@pytest.fixture
def h264(tmp_path: Path) -> Path:
    return make_video(tmp_path, 60)


# ------------------------------------------------------------------ write_video
def test_write_video_gives_frame_i_the_time_i_over_fps(tmp_path: Path) -> None:
    path = write_video(tmp_path / "a.mp4", frames(0, 20), fps=FPS, codec="h264")
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        times = [f.pts * stream.time_base for f in container.decode(stream)]
    assert times == [Fraction(i, 15) for i in range(20)]
    assert [p.name for p in tmp_path.iterdir()] == ["a.mp4"]  # no temporary file left behind


def test_write_video_rejects_bad_input_and_leaves_nothing(tmp_path: Path) -> None:
    with pytest.raises(VideoError, match=r"unknown codec 'vp9'.*use one of av1, h264, hevc"):
        write_video(tmp_path / "a.mp4", frames(0, 2), fps=FPS, codec="vp9")
    with pytest.raises(VideoError, match="even height and width"):
        write_video(tmp_path / "a.mp4", [np.zeros((47, 64, 3), np.uint8)], fps=FPS)
    with pytest.raises(VideoError, match="frame 1 has shape"):
        write_video(tmp_path / "a.mp4", [frame_for(0), np.zeros((48, 32, 3), np.uint8)], fps=FPS)
    with pytest.raises(VideoError, match="no frames"):
        write_video(tmp_path / "a.mp4", [], fps=FPS)
    with pytest.raises(VideoError, match="must be uint8"):
        write_video(tmp_path / "a.mp4", [frame_for(0).astype(np.float32)], fps=FPS)
    with pytest.raises(VideoError, match="not a pixel format"):
        write_video(tmp_path / "a.mp4", [frame_for(0)], fps=FPS, pix_fmt="bogus")
    with pytest.raises(VideoError, match="output format"):
        write_video(tmp_path / "a.zzz", [frame_for(0)], fps=FPS)
    assert list(tmp_path.iterdir()) == []


def test_missing_extras_say_which_pip_install_fixes_them(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "av", None)  # import av now fails
    with pytest.raises(MissingExtraError, match=r"'av' is not installed.*pip install 'phaselabel\[video\]'"):
        write_video(tmp_path / "a.mp4", frames(0, 2), fps=FPS)
    with pytest.raises(MissingExtraError, match="'av'"):
        VideoFrameSource(tmp_path / "a.mp4", fps=FPS).frames_at([0.0])
    monkeypatch.setitem(sys.modules, "PIL.Image", None)
    with pytest.raises(MissingExtraError, match="'pillow'"):
        encode_jpeg(frame_for(0), quality=80)


def test_available_codecs_covers_our_codecs() -> None:
    assert set(CAN) == set(CODECS) == {"h264", "hevc", "av1"}
    assert all(set(v) == {"decode", "encode"} for v in CAN.values())
    assert CAN["h264"]["decode"]


# ------------------------------------------------------------------ frames_at
def test_exact_frames_including_first_and_last(h264: Path) -> None:
    with VideoFrameSource(h264, fps=FPS) as src:
        got = src.frames_at([0.0, 1.0, 17 / FPS, 59 / FPS])
        assert [index_of(f) for f in got] == [0, 15, 17, 59]
        assert all(f.shape == (H, W, 3) and f.dtype == np.uint8 for f in got)
        assert src.codec == "h264"
        assert src.video_duration_s == pytest.approx(4.0)
        assert src.duration_s == pytest.approx(4.0)


def test_batch_keeps_caller_order_and_equals_one_by_one(h264: Path) -> None:
    times = [50 / FPS, 3 / FPS, 3 / FPS, 59 / FPS, 0.0, 31 / FPS, 3 / FPS]
    with VideoFrameSource(h264, fps=FPS) as src:
        batch = src.frames_at(times)
        single = [src.frames_at([t])[0] for t in times]
    assert [index_of(f) for f in batch] == [50, 3, 3, 59, 0, 31, 3]
    for a, b in zip(batch, single, strict=True):
        np.testing.assert_array_equal(a, b)
    assert batch[1] is not batch[2]  # duplicates are separate arrays


def test_float32_timestamps_with_jitter_within_half_a_frame(h264: Path) -> None:
    rng = np.random.default_rng(0)
    idx = np.arange(60)
    times = (idx / FPS).astype(np.float32) + rng.uniform(-0.45, 0.45, 60).astype(np.float32) / FPS
    times[0] = np.float32(-0.4 / FPS)  # slightly before the first frame is still frame 0
    with VideoFrameSource(h264, fps=FPS) as src:
        assert [index_of(f) for f in src.frames_at(times.tolist())] == idx.tolist()


def test_offset_into_a_packed_file_gives_each_episode_its_own_frames(tmp_path: Path) -> None:
    # two episodes back to back, as LeRobot v3.0 packs them: A = frames 0..44, B = frames 45..74
    path = write_video(tmp_path / "file-000.mp4", frames(0, 75), fps=FPS, gop_s=1.0)
    from_b = float(np.float32(45 / FPS))
    a = VideoFrameSource(path, fps=FPS, duration_s=3.0, episode=0, key="head")
    b = VideoFrameSource(path, fps=FPS, offset_s=from_b, duration_s=2.0, episode=1, key="head")
    assert [index_of(f) for f in a.frames_at([0.0, 44 / FPS])] == [0, 44]
    assert [index_of(f) for f in b.frames_at([0.0, 29 / FPS, 10 / FPS])] == [45, 74, 55]
    assert b.duration_s == 2.0
    # just before A's end: the nearest frame is B's first, which must not be returned as A's
    with pytest.raises(VideoError, match=r"episode 0, field 'head': video has no frame within ±0\.0333 s of t = 2\.99"):
        a.frames_at([2.99])
    with pytest.raises(VideoError, match=r"outside the episode's video \[0, 2\.0000\) s"):
        b.frames_at([2.0])
    a.close()
    b.close()


def test_out_of_range_time_names_dataset_episode_and_key(h264: Path) -> None:
    src = VideoFrameSource(h264, fps=FPS, dataset="demo", episode=7, key="observation.images.head")
    with pytest.raises(
        VideoError, match=r"dataset 'demo', episode 7, field 'observation.images.head': time 4\.0000 s is outside"
    ):
        src.frames_at([1.0, 4.0])
    with pytest.raises(VideoError, match=r"time -0\.1000 s is outside the episode's video \[0, 4\.0000\) s"):
        src.frames_at([-0.1])
    with pytest.raises(VideoError, match="not a finite number"):
        src.frames_at([float("nan")])
    assert src.frames_at([]) == []
    assert index_of(src.frames_at([2.0])[0]) == 30  # still usable after errors
    src.close()


def test_missing_file_is_reported_lazily(tmp_path: Path) -> None:
    src = VideoFrameSource(tmp_path / "nope.mp4", fps=FPS, episode=2, key="head")  # opens nothing
    with pytest.raises(VideoError, match=r"episode 2, field 'head': video file is missing: .*nope\.mp4"):
        src.frames_at([0.0])
    with pytest.raises(VideoError, match="missing"):
        _ = src.codec


def test_truncated_file_is_a_video_error(h264: Path) -> None:
    data = h264.read_bytes()
    h264.write_bytes(data[: len(data) // 2])
    with pytest.raises(VideoError, match="truncated or corrupt"):
        VideoFrameSource(h264, fps=FPS).frames_at([1.0])


def test_corrupt_middle_is_a_video_error(h264: Path) -> None:
    data = bytearray(h264.read_bytes())
    mid = len(data) // 2
    data[mid - 1000 : mid + 1000] = bytes(2000)
    h264.write_bytes(bytes(data))
    with pytest.raises(VideoError, match="truncated or corrupt"):
        VideoFrameSource(h264, fps=FPS).frames_at([i / FPS for i in range(60)])


def test_video_shorter_than_the_episode(h264: Path) -> None:
    src = VideoFrameSource(h264, fps=FPS, duration_s=6.0)
    assert index_of(src.frames_at([59 / FPS])[0]) == 59
    with pytest.raises(VideoError, match=r"video is shorter than the episode: ends at 4\.0000 s.*t = 4\.5000 s"):
        src.frames_at([1.0, 4.5])


def test_packed_episode_past_the_end_of_the_file(h264: Path) -> None:
    src = VideoFrameSource(h264, fps=FPS, offset_s=3.0, duration_s=2.0)
    assert index_of(src.frames_at([14 / FPS])[0]) == 59
    with pytest.raises(VideoError, match="video is shorter than the episode"):
        src.frames_at([1.5])


@pytest.mark.parametrize("gop_frames", [2, 10])
@pytest.mark.parametrize("codec", ["h264", "hevc", "av1"])
def test_each_codec_decodes_every_frame_in_any_order(tmp_path: Path, codec: str, gop_frames: int) -> None:
    if not CAN[codec]["decode"]:
        pytest.skip(f"this PyAV build cannot decode {codec}")
    # 2 frames: LeRobot's keyframe interval (decoded without frame threads); 10 frames: HEVC reorders
    # frames, so some seeks land past their target and retry
    path = make_video(tmp_path, 90, codec=codec, gop_s=gop_frames / FPS)
    order = np.random.default_rng(1).permutation(90)
    with VideoFrameSource(path, fps=FPS) as src:
        assert src.codec == codec
        assert [index_of(src.frames_at([i / FPS])[0]) for i in order] == order.tolist()
        assert [index_of(f) for f in src.frames_at([i / FPS for i in order])] == order.tolist()


def test_decoding_is_local_not_the_whole_video(tmp_path: Path) -> None:
    path = write_video(tmp_path / "long.mp4", frames(0, 300), fps=FPS, gop_s=1.0)  # 20 s, keyframe every 15
    with VideoFrameSource(path, fps=FPS) as src:
        got = src.frames_at([18.0, 1.0, 1.2, 10.0])
        assert [index_of(f) for f in got] == [270, 15, 18, 150]
        assert src.frames_decoded <= 8  # 15..18, 150 and 270: each keyframe is where a time falls
        before = src.frames_decoded
        assert index_of(src.frames_at([10.4])[0]) == 156  # a later call continues forward from 10 s
        assert src.frames_decoded - before <= 7
        before = src.frames_decoded
        assert index_of(src.frames_at([19.8])[0]) == 297  # far ahead: seek, do not decode 10..19 s
        assert src.frames_decoded - before <= 14  # from the keyframe at 19 s


def test_long_keyframe_interval_decodes_forward_rather_than_seeking_back(tmp_path: Path) -> None:
    path = write_video(tmp_path / "gop.mp4", frames(0, 150), fps=FPS, gop_s=10.0)
    with VideoFrameSource(path, fps=FPS) as src:
        got = src.frames_at([1.0, 4.0, 8.0])  # one keyframe at 0 s: one pass of 121 frames, no re-decoding
        assert [index_of(f) for f in got] == [15, 60, 120]
        assert src.frames_decoded <= 121 + 4
        assert index_of(src.frames_at([8.4])[0]) == 126  # the next call goes on from 8 s
        assert src.frames_decoded <= 127 + 4


def test_codec_without_decoder_says_how_to_fix(h264: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(video, "_decoder_available", lambda codec: False)
    with pytest.raises(VideoError, match=r"this PyAV build cannot decode h264.*pip install --force-reinstall av.*"):
        VideoFrameSource(h264, fps=FPS).frames_at([0.0])
    assert "dav1d" in video._decode_fix("av1")


def test_source_survives_pickling_and_reopens(h264: Path) -> None:
    src = VideoFrameSource(h264, fps=FPS, episode=1)
    src.frames_at([1.0])
    copy = pickle.loads(pickle.dumps(src))
    assert index_of(copy.frames_at([2.0])[0]) == 30
    src.close()
    src.close()
    assert index_of(src.frames_at([0.0])[0]) == 0  # reopens after close
    src.close()
    copy.close()


def test_constructor_validates_arguments(h264: Path) -> None:
    with pytest.raises(VideoError, match="fps must be"):
        VideoFrameSource(h264, fps=0)
    with pytest.raises(VideoError, match="offset_s must be"):
        VideoFrameSource(h264, fps=FPS, offset_s=-1)
    with pytest.raises(VideoError, match="duration_s must be"):
        VideoFrameSource(h264, fps=FPS, duration_s=0)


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
