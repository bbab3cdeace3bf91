"""Synthetic episode -> written LeRobot dataset (each layout and version) -> read back: same signals, same frames."""

from __future__ import annotations

import json
from collections.abc import Iterator

import numpy as np
import pytest

from phaselabel.datasets.lerobot import LeRobotDataset, open_lerobot
from phaselabel.datasets.source import REFERENCE_READERS
from phaselabel.datasets.synthetic import SyntheticEpisode, generate
from phaselabel.segment import segment_episode
from phaselabel.testing.lerobot_writer import write_lerobot
from phaselabel.testing.render import render_frames

#: real datasets with encoded videos, written and read back (about 40 s on 2 cores)
pytestmark = pytest.mark.slow

pytest.importorskip("av")

CASES = [
    ("galaxea", "v2.1", 15.0),
    ("galaxea", "v3.0", 15.0),
    ("behavior1k", "v2.1", 30.0),
    ("behavior1k", "v3.0", 30.0),
]
CAMERA_KEYS = {
    "galaxea": {
        "head": "observation.images.head_rgb",
        "left_wrist": "observation.images.left_wrist_rgb",
        "right_wrist": "observation.images.right_wrist_rgb",
    },
    "behavior1k": {
        "head": "observation.images.rgb.head",
        "left_wrist": "observation.images.rgb.left_wrist",
        "right_wrist": "observation.images.rgb.right_wrist",
    },
}


@pytest.fixture(scope="module", params=CASES, ids=[f"{lay}-{ver}" for lay, ver, _ in CASES])
def written(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[tuple[str, list[SyntheticEpisode], LeRobotDataset]]:
    layout, version, fps = request.param
    items = [generate("pick_place", seed=0, fps=fps), generate("handover", seed=1, fps=fps)]
    root = write_lerobot(
        items, tmp_path_factory.mktemp(layout) / "ds", version=version, layout=layout, codec="h264", crf=16
    )
    yield layout, items, open_lerobot(root, profile=layout, reference_readers=REFERENCE_READERS)


def test_signals_come_back_identical(written: tuple[str, list[SyntheticEpisode], LeRobotDataset]) -> None:
    layout, items, ds = written
    assert len(ds.indices()) == 2
    # galaxea stores float64, BEHAVIOR-1K float32
    tol = 0.0 if layout == "galaxea" else 2e-6
    for index, item in zip(ds.indices(), items, strict=True):
        ep, orig = ds.load(index), item.episode
        assert ep.n_frames == orig.n_frames and ep.fps == orig.fps
        np.testing.assert_allclose(ep.timestamps, orig.timestamps, atol=1e-5)  # float32 timestamps on disk
        for name in ("left_ee", "right_ee", "left_gripper", "right_gripper", "torso"):
            np.testing.assert_allclose(
                getattr(ep, name), getattr(orig, name), rtol=0, atol=tol + 1e-12, err_msg=f"{layout} {name}"
            )
        if layout == "galaxea":
            np.testing.assert_array_equal(ep.left_arm_q, orig.left_arm_q)
            np.testing.assert_array_equal(ep.base_velocity, orig.base_velocity)
            assert ep.base_measured == "velocity"
        else:
            assert ep.base_measured == "pose"
            np.testing.assert_allclose(ep.base_pose, orig.base_pose, atol=2e-5)
        assert ep.arm_signal("left") == "ee" and ep.arm_signal("right") == "ee"
        assert {r.level for r in ep.reference} >= ({"subtask", "task"} if layout == "galaxea" else {"skill"})


def test_segmentation_of_the_read_back_episode_matches(
    written: tuple[str, list[SyntheticEpisode], LeRobotDataset],
) -> None:
    layout, items, ds = written
    for index, item in zip(ds.indices(), items, strict=True):
        a = segment_episode(item.episode).phases
        b = segment_episode(ds.load(index)).phases
        assert [p.label for p in b] == [p.label for p in a]
        worst = max(abs(p.start_frame - q.start_frame) for p, q in zip(a, b, strict=True))
        assert worst == 0 if layout == "galaxea" else worst <= 1  # float32 and a derived base velocity


def _err(a: np.ndarray, b: np.ndarray) -> float:
    """Mean absolute luma difference (chroma subsampling of yuv420p blurs colour edges of tiny frames)."""
    luma = np.array([0.299, 0.587, 0.114])
    return float(np.abs(a.astype(np.float64) @ luma - b.astype(np.float64) @ luma).mean())


def test_frames_by_time_are_the_right_pictures(written: tuple[str, list[SyntheticEpisode], LeRobotDataset]) -> None:
    layout, items, ds = written
    info = json.loads((ds.root / "meta" / "info.json").read_text())
    for index, item in zip(ds.indices(), items, strict=True):
        ep = ds.load(index)
        assert set(ep.cameras) == {"head", "left_wrist", "right_wrist"}
        for camera, key in CAMERA_KEYS[layout].items():
            feat = info["features"][key]
            h, w = feat["shape"][0], feat["shape"][1]
            rendered = list(render_frames(item, camera, width=w, height=h))
            other = list(render_frames(items[1 - items.index(item)], camera, width=w, height=h))
            # the frame where this view changes most: an off-by-one there is unmistakable
            change = [_err(rendered[k - 1], rendered[k + 1]) for k in range(1, len(rendered) - 1)]
            moving = 1 + int(np.argmax(change))
            # first, moving and LAST frame (in a packed v3.0 file the next episode's frames follow it)
            frames = [0, moving, ep.n_frames - 1]
            got = ep.cameras[camera].frames_at([f / ep.fps for f in frames])
            for f, image in zip(frames, got, strict=True):
                assert image.shape == (h, w, 3)
                ours = _err(image, rendered[f])
                assert ours < 3.0, (layout, index, camera, f)  # compression noise only
                # never the other episode's picture (a forgotten v3.0 offset would give exactly that)
                assert ours < 0.6 * min(_err(image, other[0]), _err(image, other[-1])), (layout, index, camera, f)
            neighbours = {k: _err(got[1], rendered[k]) for k in range(moving - 2, moving + 3)}
            assert min(neighbours, key=neighbours.__getitem__) == moving, (layout, index, camera, neighbours)


def test_times_with_float32_jitter_still_find_the_frame(
    written: tuple[str, list[SyntheticEpisode], LeRobotDataset],
) -> None:
    _, _, ds = written
    ep = ds.load(ds.indices()[1])
    f = 17
    exact, jittered = ep.cameras["head"].frames_at([f / ep.fps, float(np.float32(f / ep.fps)) + 0.3 / ep.fps])
    np.testing.assert_array_equal(exact, jittered)
