from __future__ import annotations

import pickle
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from phaselabel import video
from phaselabel.errors import MissingExtraError, VideoError
from phaselabel.reason.images import encode_jpeg
from phaselabel.video import CODECS, VideoFrameSource, write_video
from support.videos import CAN, FPS, H, W, frame_for, frames, index_of, make_video

av = pytest.importorskip("av")
Image = pytest.importorskip("PIL.Image")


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
