"""Joint-only LeRobot layouts written from synthetic episodes (``phaselabel.testing.joint_layouts``).

Each layout is written once per module (tiny videos) and checked against the names, shapes, units
and ranges the published datasets use, the hand behaviour visible in the written arrays, the exact
ground truth of chosen scenarios, missing videos, and a read back through ``open_lerobot`` with a
mapping written here.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from numpy.typing import NDArray

from phaselabel.datasets.lerobot import open_lerobot
from phaselabel.datasets.mapping import load_mapping
from phaselabel.datasets.synthetic import (
    DEX3_LEFT_HAND,
    DEX3_RIGHT_HAND,
    DEX10_HAND,
    INSPIRE_HAND,
    SCENARIOS,
    SyntheticEpisode,
    generate,
)
from phaselabel.errors import ConfigError, DatasetError
from phaselabel.testing.joint_layouts import (
    JOINT_LAYOUTS,
    layout_episode,
    layout_names,
    smooth_joint_map,
    write_joint_dataset,
)

av = pytest.importorskip("av")

SIZE = (32, 24)
G1_INSPIRE_NAMES = [
    "kLeftShoulderPitch",
    "kLeftShoulderRoll",
    "kLeftShoulderYaw",
    "kLeftElbow",
    "kLeftWristRoll",
    "kLeftWristPitch",
    "kLeftWristYaw",
    "kRightShoulderPitch",
    "kRightShoulderRoll",
    "kRightShoulderYaw",
    "kRightElbow",
    "kRightWristRoll",
    "kRightWristPitch",
    "kRightWristYaw",
    "kLeftHandPinky",
    "kLeftHandRing",
    "kLeftHandMiddle",
    "kLeftHandIndex",
    "kLeftHandThumbBend",
    "kLeftHandThumbRotation",
    "kRightHandPinky",
    "kRightHandRing",
    "kRightHandMiddle",
    "kRightHandIndex",
    "kRightHandThumbBend",
    "kRightHandThumbRotation",
]
G1_DEX3_HANDS = [
    "kLeftHandThumb0",
    "kLeftHandThumb1",
    "kLeftHandThumb2",
    "kLeftHandMiddle0",
    "kLeftHandMiddle1",
    "kLeftHandIndex0",
    "kLeftHandIndex1",
    "kRightHandThumb0",
    "kRightHandThumb1",
    "kRightHandThumb2",
    "kRightHandIndex0",
    "kRightHandIndex1",
    "kRightHandMiddle0",
    "kRightHandMiddle1",
]
ARM7_HAND10_NAMES = (
    [f"left.joint_{i}.pos" for i in range(1, 8)]
    + [f"right.joint_{i}.pos" for i in range(1, 8)]
    + [f"left_hand.joint_{i}.pos" for i in range(1, 11)]
    + [f"right_hand.joint_{i}.pos" for i in range(1, 11)]
)
ALOHA_NAMES = [
    f"{arm}_{j}"
    for arm in ("left", "right")
    for j in ("waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate", "gripper")
]
SO101_NAMES = [
    f"{j}.pos" for j in ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper")
]
SO101_FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "lerobot-v3-so101-record-test"

# What each written dataset holds: layout, version, (scenario, seed) per episode, write options.
DATASETS: dict[str, tuple[str, str, list[tuple[str, int]], dict[str, Any]]] = {
    "g1_inspire": ("g1_inspire", "v2.1", [("missed_grasp", 2), ("regrasp", 10)], {"missing_videos": [1]}),
    "g1_dex3": ("g1_dex3", "v2.1", [("regrasp", 10)], {"videos": False}),
    "arm7_hand10": (
        "arm7_hand10",
        "v3.0",
        [("handover", 1), ("missed_grasp", 2)],
        {"episodes_per_video_file": 1, "missing_videos": [0]},
    ),
    "aloha-v2.1": ("aloha", "v2.1", [("regrasp", 10)], {}),
    "aloha-v3.0": ("aloha", "v3.0", [("regrasp", 10)], {}),
    "so101": ("so101", "v3.0", [("pick_place", 1), ("missed_grasp", 2)], {}),
}


@pytest.fixture(scope="module")
def items() -> dict[str, list[SyntheticEpisode]]:
    return {
        name: [layout_episode(layout, sc, seed=seed) for sc, seed in episodes]
        for name, (layout, _, episodes, _) in DATASETS.items()
    }


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory, items: dict[str, list[SyntheticEpisode]]) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("layouts")
    return {
        name: write_joint_dataset(items[name], base / name, layout=layout, version=version, video_size=SIZE, **options)
        for name, (layout, version, _, options) in DATASETS.items()
    }


def _info(root: Path) -> dict[str, Any]:
    info: dict[str, Any] = json.loads((root / "meta" / "info.json").read_text(encoding="utf-8"))
    return info


def _table(root: Path, episode: int = 0) -> pa.Table:
    info = _info(root)
    if info["codebase_version"] == "v2.1":
        return pq.read_table(root / info["data_path"].format(episode_chunk=0, episode_index=episode))
    table = pq.read_table(root / "data" / "chunk-000" / "file-000.parquet")
    return table.filter(pa.compute.equal(table["episode_index"], episode))


def _vector(table: pa.Table, key: str) -> NDArray[np.float64]:
    column = table[key].combine_chunks()
    width = column.type.list_size
    return np.asarray(column.values.to_numpy(), dtype=np.float64).reshape(-1, width)


def _state_action(root: Path, episode: int = 0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One episode's ``observation.state`` and ``action`` rows."""
    table = _table(root, episode)
    return _vector(table, "observation.state"), _vector(table, "action")


# ---------------------------------------------------------------- info.json and parquet schema
@pytest.mark.parametrize(
    ("name", "names", "style", "robot_type", "fps", "cameras"),
    [
        ("g1_inspire", G1_INSPIRE_NAMES, "list_of_lists", "Unitree_G1_Inspire", 30, ["cam_high"]),
        ("g1_dex3", G1_INSPIRE_NAMES[:14] + G1_DEX3_HANDS, "list_of_lists", "Unitree_G1_Dex3", 30, []),
        ("arm7_hand10", ARM7_HAND10_NAMES, "flat", "arm7_dexhand10", 30, ["head", "left_wrist", "right_wrist"]),
        ("aloha-v2.1", ALOHA_NAMES, "motors", "aloha", 50, ["cam_high", "cam_left_wrist", "cam_right_wrist"]),
        ("aloha-v3.0", ALOHA_NAMES, "motors", "aloha", 50, ["cam_high", "cam_left_wrist", "cam_right_wrist"]),
        ("so101", SO101_NAMES, "flat", "so101_follower", 30, ["front", "top"]),
    ],
)
def test_info_names_shapes_dtypes(
    written: dict[str, Path], name: str, names: list[str], style: str, robot_type: str, fps: int, cameras: list[str]
) -> None:
    root = written[name]
    info = _info(root)
    layout, version, episodes, _ = DATASETS[name]
    assert layout_names(layout) == names
    assert (info["codebase_version"], info["robot_type"], info["fps"]) == (version, robot_type, fps)
    expected_names: Any = {"list_of_lists": [names], "motors": {"motors": names}, "flat": names}[style]
    for key in ("observation.state", "action"):
        assert info["features"][key] == {"dtype": "float32", "shape": [len(names)], "names": expected_names}
    videos = [k.removeprefix("observation.images.") for k, f in info["features"].items() if f["dtype"] == "video"]
    assert videos == cameras
    for cam in cameras:
        feature = info["features"][f"observation.images.{cam}"]
        assert feature["shape"] == [SIZE[1], SIZE[0], 3]
        assert feature["info"]["video.codec"] == "av1" and feature["info"]["video.fps"] == fps
    assert info["total_episodes"] == len(episodes)
    table = _table(root)
    for key in ("observation.state", "action"):
        assert table.schema.field(key).type == pa.list_(pa.float32(), len(names))
    assert table.num_rows == DATASETS_FRAMES[name]
    # no end-effector pose, base or torso: joints only
    assert {k for k, f in info["features"].items() if f["dtype"] != "video"} == {
        "observation.state",
        "action",
        "timestamp",
        "frame_index",
        "episode_index",
        "index",
        "task_index",
    }


DATASETS_FRAMES = {"g1_inspire": 534, "g1_dex3": 522, "arm7_hand10": 630, "aloha-v2.1": 870, "aloha-v3.0": 870}
DATASETS_FRAMES["so101"] = 750


def test_so101_follows_the_real_recording(written: dict[str, Path]) -> None:
    """Feature order, dtypes, names, shapes, robot type, fps and path templates as LeRobot's own SO-101 record."""
    real, ours = _info(SO101_FIXTURE), _info(written["so101"])
    for key in ("codebase_version", "robot_type", "fps", "data_path", "video_path", "chunks_size"):
        assert ours[key] == real[key], key
    assert list(ours["features"]) == list(real["features"])
    for key, feature in real["features"].items():
        mine = ours["features"][key]
        assert (mine["dtype"], mine["names"]) == (feature["dtype"], feature["names"]), key
        if feature["dtype"] != "video":
            assert mine["shape"] == feature["shape"], key
    real_rows = pq.read_table(SO101_FIXTURE / "data" / "chunk-000" / "file-000.parquet")
    assert _table(written["so101"]).schema.names == real_rows.schema.names


# ---------------------------------------------------------------- units and ranges
def test_g1_units_and_ranges(written: dict[str, Path], items: dict[str, list[SyntheticEpisode]]) -> None:
    state, action = _state_action(written["g1_inspire"])
    arms = state[:, :14]
    assert np.abs(arms).max() < math.pi and np.ptp(arms, axis=0).max() > 0.3  # rad, moving
    for values in (state[:, 14:], action[:, 14:]):
        assert values.min() >= 0.0 and values.max() <= 1.0  # Inspire: [0, 1]
    # at rest (frame 0) every flexing joint is partly open; the thumb rotation rests near 1
    rest = action[0, 14:19]
    assert np.ptp(rest) == 0.0 and 0.60 <= rest[0] <= 0.72
    assert 0.80 <= action[0, 19] <= 0.95
    # arm joints: measured = the joint map plus 1e-4 rad noise; commanded = the next frame's
    item = items["g1_inspire"][0]
    q = smooth_joint_map("g1_inspire", "left", item.ee_in_shoulder_m["left"])
    assert np.abs(state[:, :7] - q).max() < 6e-4
    np.testing.assert_allclose(action[:-1, :7], q[1:], atol=1e-6)


def test_dex3_units_and_directions(written: dict[str, Path]) -> None:
    _, action = _state_action(written["g1_dex3"])
    left, right = action[:, 14:21], action[:, 21:28]
    for hand, values in ((DEX3_LEFT_HAND, left), (DEX3_RIGHT_HAND, right)):
        for j, finger in enumerate(hand.fingers):
            lo, hi = sorted((finger.open_value, finger.closed_value))
            assert lo - 1e-6 <= values[:, j].min() and values[:, j].max() <= hi + 1e-6, finger.name
    # the hands mirror each other: left fingers close towards negative angles, right towards positive
    assert left[-1, 3] < left[0, 3] < 0.0  # the left middle_0 relaxes towards negative angles
    assert right[:, 5].max() > 1.2  # the right middle_0 (6th, after index) grasps towards positive ones


def test_arm7_hand10_degrees_and_device_units(written: dict[str, Path]) -> None:
    state, action = _state_action(written["arm7_hand10"])
    arms = state[:, :14]
    assert np.abs(arms).max() < 180.0 and np.ptp(arms, axis=0).max() > 20.0  # degrees
    hands = np.concatenate([state[:, 14:], action[:, 14:]])
    assert hands.min() >= 0.0 and hands.max() <= 250.0
    # at rest, the normal flexing joints read low and the inverted ones (joints 3 and 9) high
    rest = action[0, 14:24]
    openness = 1.0 - rest[1] / 250.0
    assert 0.60 <= openness <= 0.72
    assert rest[2] == pytest.approx(250.0 * openness, abs=1e-3) and rest[8] == pytest.approx(250.0 * openness, abs=1e-3)
    for j in (3, 4, 5, 6, 7):
        assert rest[j] == pytest.approx(rest[1], abs=1e-3)
    assert DEX10_HAND.fingers[2].open_value == 250.0 and DEX10_HAND.fingers[8].open_value == 250.0


def test_aloha_and_so101_units(written: dict[str, Path]) -> None:
    for name in ("aloha-v2.1", "aloha-v3.0"):
        state, action = _state_action(written[name])
        grippers = [6, 13]
        assert 0.0 <= action[:, grippers].min() and action[:, grippers].max() == 1.0
        assert 0.0 <= state[:, grippers].min() and state[:, grippers].max() <= 1.0
        joints = np.delete(state, grippers, axis=1)
        assert np.abs(joints).max() < math.pi  # rad
    state, action = _state_action(written["so101"])
    assert action[:, 5].max() == pytest.approx(100.0) and action[:, 5].min() >= 0.0  # 0 closed ... 100 open
    assert 0.0 <= state[:, 5].min() and state[:, 5].max() <= 100.0
    assert np.abs(state[:, :5]).max() < 180.0 and np.ptp(state[:, :5], axis=0).max() > 20.0  # degrees


# ---------------------------------------------------------------- hand behaviour in the written arrays
def test_inspire_hand_pre_shapes_stops_short_and_relaxes(
    written: dict[str, Path], items: dict[str, list[SyntheticEpisode]]
) -> None:
    """missed_grasp seed 2: the left hand pre-shapes, misses, reopens, grasps, releases; both relax."""
    state, action = _state_action(written["g1_inspire"], 0)
    truth = items["g1_inspire"][0].truth
    left_cmd, left_meas = action[:, 14:19], state[:, 14:19]
    rotation_cmd = action[:, 19]
    rest = left_cmd[0, 0]
    events = {(e.arm, e.role, e.frame) for e in truth.events}
    grasp = next(f for arm, role, f in events if (arm, role) == ("left", "grasp"))
    pre = max(f for arm, role, f in events if (arm, role) == ("left", "pre_grasp") and f < grasp)
    # before the close the hand opens wider than at rest (pre-shape), and the thumb turns the other way
    assert left_cmd[grasp - 1].min() > rest + 0.25 and left_cmd[grasp - 1].min() > 0.97
    first_pre = min(f for arm, role, f in events if (arm, role) == ("left", "pre_grasp"))
    assert rotation_cmd[first_pre + 15] < rotation_cmd[first_pre - 1] - 0.4
    assert left_cmd[pre + 15].min() > left_cmd[pre - 1].max() + 0.25
    # while holding, every flexing joint's measurement stays short of the command by > 0.1
    (held,) = truth.possession["left"]
    hold = slice(held.start_frame + 30, held.end_frame)
    assert left_cmd[hold].max() <= 0.15
    assert (left_meas[hold] - left_cmd[hold]).min() > 0.1
    # the missed close is not blocked: the measurement follows the command down
    missed = next(f for arm, role, f in events if (arm, role) == ("left", "missed_grasp"))
    assert np.abs(left_meas[missed + 25] - left_cmd[missed + 25]).max() < 0.05 and left_cmd[missed + 25].max() < 0.2
    # at the end both hands relax: they close by >= 0.28 on nothing, and the measurement follows
    for arm, cols in (("left", slice(14, 19)), ("right", slice(20, 25))):
        relax = next(f for a, role, f in events if (a, role) == (arm, "relax"))
        assert action[relax - 1, cols].min() - action[-1, cols].max() >= 0.28
        assert np.abs(state[-1, cols] - action[-1, cols]).max() < 0.02
    assert rotation_cmd[-1] > 0.75  # turned back to rest


def test_regrasp_is_visible_while_the_hold_goes_on(
    written: dict[str, Path], items: dict[str, list[SyntheticEpisode]]
) -> None:
    """regrasp seed 10: the right hand loosens on the bottle and closes on it again; the hold goes on."""
    state, action = _state_action(written["g1_inspire"], 1)
    truth = items["g1_inspire"][1].truth
    (held,) = truth.possession["right"]
    opening, closing = (e for e in truth.events if e.role == "regrasp")
    assert held.start_frame < opening.frame < closing.frame < held.end_frame
    cmd, meas = action[:, 20:25].mean(axis=1), state[:, 20:25].mean(axis=1)
    loosest = int(np.argmax(cmd[opening.frame : closing.frame + 1])) + opening.frame
    assert cmd[loosest] - cmd[opening.frame - 1] > 0.25  # the command opens ...
    assert meas[loosest + 2] > meas[opening.frame - 1] + 0.05  # ... the fingers leave the object ...
    assert meas[closing.frame + 20] == pytest.approx(meas[opening.frame - 1], abs=0.03)  # ... and are stopped again
    assert (meas[closing.frame + 20] - cmd[closing.frame + 20]) > 0.1


# ---------------------------------------------------------------- ground truth, exactly
def test_ground_truth_events_and_possession_exact(items: dict[str, list[SyntheticEpisode]]) -> None:
    missed, regrasp = (x.truth for x in items["g1_inspire"])
    assert [(e.arm, e.kind, e.role, e.frame) for e in missed.events] == [
        ("left", "open", "pre_grasp", 60),
        ("left", "close", "missed_grasp", 126),
        ("left", "open", "pre_grasp", 157),
        ("left", "close", "grasp", 212),
        ("left", "open", "release", 321),
        ("right", "close", "relax", 454),
        ("left", "close", "relax", 462),
    ]
    assert [(p.arm, p.target, p.start_frame, p.end_frame) for p in missed.possession["left"]] == [
        ("left", "cup", 212, 321)
    ]
    assert missed.possession["right"] == ()
    assert [(r.label, r.target) for r in missed.labels["left"]] == [
        ("idle", None),
        ("approach", "cup"),
        ("grasp", "cup"),
        ("approach", "cup"),
        ("grasp", "cup"),
        ("hold", "cup"),
        ("release", "cup"),
        ("retract", "cup"),
        ("idle", None),
    ]
    assert [(e.arm, e.kind, e.role, e.frame) for e in regrasp.events] == [
        ("right", "open", "pre_grasp", 59),
        ("right", "close", "grasp", 120),
        ("right", "open", "regrasp", 152),
        ("right", "close", "regrasp", 173),
        ("right", "open", "release", 349),
        ("left", "close", "relax", 472),
        ("right", "close", "relax", 479),
    ]
    assert [(p.target, p.start_frame, p.end_frame, p.start_s) for p in regrasp.possession["right"]] == [
        ("bottle", 120, 349, 120 / 30)
    ]
    assert regrasp.possession["left"] == ()
    handover = items["arm7_hand10"][0].truth
    assert {a: [(p.target, p.start_frame, p.end_frame) for p in ps] for a, ps in handover.possession.items()} == {
        "left": [("cup", 253, 438)],
        "right": [("cup", 126, 289)],
    }
    assert handover.hands == {"left": DEX10_HAND, "right": DEX10_HAND}
    assert [e.role for e in handover.events] == [
        "pre_grasp",
        "grasp",
        "pre_grasp",
        "grasp",
        "release",
        "release",
        "relax",
        "relax",
    ]


def test_gripper_layouts_keep_the_gripper_ground_truth(items: dict[str, list[SyntheticEpisode]]) -> None:
    """ALOHA and SO-101 episodes are the parallel-gripper episodes: same seed, same truth as generate()."""
    aloha = items["aloha-v2.1"][0]
    plain = generate("regrasp", seed=10, fps=50.0)
    assert aloha.truth == plain.truth and aloha.truth.hands == {}
    assert [(e.kind, e.role) for e in aloha.truth.events] == [
        ("close", "grasp"),
        ("open", "regrasp"),
        ("close", "regrasp"),
        ("open", "release"),
    ]
    so101 = items["so101"][0]
    assert so101.truth == generate("pick_place", seed=1, fps=30.0).truth


# ---------------------------------------------------------------- joints follow the end effector
@pytest.mark.parametrize(("name", "degrees"), [("g1_inspire", False), ("arm7_hand10", True), ("so101", True)])
def test_joints_move_exactly_when_the_hand_moves(
    written: dict[str, Path], items: dict[str, list[SyntheticEpisode]], name: str, degrees: bool
) -> None:
    table = _table(written[name], 0)
    item = items[name][0]
    ts = item.episode.timestamps
    state = _vector(table, "observation.state") * (math.pi / 180.0 if degrees else 1.0)
    arms = {"so101": [("right", slice(0, 5))]}.get(name, [("left", slice(0, 7)), ("right", slice(7, 14))])
    for arm, cols in arms:
        speed = np.linalg.norm(np.gradient(state[:, cols], ts, axis=0), axis=1)
        active = item.truth.activity_mask(arm, ts)
        assert speed[~active].max() < 0.02  # joint noise only
        for a, b in item.truth.activity[arm]:
            assert speed[(ts >= a) & (ts < b)].max() > 0.3


def test_joints_stay_still_while_the_torso_carries_the_hand() -> None:
    sample = generate("torso_raise", seed=0, fps=15.0, tremor_m=0.0)
    ts = sample.episode.timestamps
    for a, b in sample.truth.activity["torso"]:
        inside = (ts >= a) & (ts < b)
        for arm in ("left", "right"):
            q = smooth_joint_map("g1_inspire", arm, sample.ee_in_shoulder_m[arm])
            assert np.ptp(q[inside], axis=0).max() < 1e-12
            assert np.ptp(np.asarray(sample.episode.ee(arm))[inside, 2]) > 0.05  # while the hand rises or sinks


def test_joint_map_has_full_rank_over_the_workspace() -> None:
    """Every layout's arm joints see every hand motion: Jacobian singular values 2.5-4 rad/m."""
    points = {
        arm: np.concatenate([generate(sc, seed=0).ee_in_shoulder_m[arm] for sc in SCENARIOS])
        for arm in ("left", "right")
    }
    for layout in JOINT_LAYOUTS:
        for arm, p in points.items():
            h = 1e-5
            jac = np.stack(
                [
                    (smooth_joint_map(layout, arm, p + h * e) - smooth_joint_map(layout, arm, p - h * e)) / (2 * h)
                    for e in np.eye(3)
                ],
                axis=2,
            )
            sv = np.linalg.svd(jac[::25], compute_uv=False)
            assert sv[:, -1].min() > 2.5 and sv[:, 0].max() < 4.0, (layout, arm)


def test_joint_map_is_replaceable(tmp_path: Path, items: dict[str, list[SyntheticEpisode]]) -> None:
    item = items["so101"][0]

    def straight(layout: str, arm: str, ee: np.ndarray) -> np.ndarray:
        return np.concatenate([ee, ee[:, :2]], axis=1)  # 5 joints: x, y, z, x, y

    root = write_joint_dataset([item], tmp_path / "ik", layout="so101", joint_map=straight, videos=False)
    state = _vector(_table(root), "observation.state")
    expected = np.degrees(straight("so101", "right", item.ee_in_shoulder_m["right"]))
    assert np.abs(state[:, :5] - expected).max() < 0.035  # noise 1e-4 rad = 0.0057 deg
    with pytest.raises(DatasetError, match=r"joint_map returned shape .* expected \(750, 5\)"):
        write_joint_dataset([item], tmp_path / "bad", layout="so101", joint_map=lambda la, a, ee: ee, videos=False)


# ---------------------------------------------------------------- videos present and missing
def test_videos_present_and_missing(written: dict[str, Path]) -> None:
    g1 = written["g1_inspire"]
    info = _info(g1)
    video = g1 / info["video_path"].format(episode_chunk=0, video_key="observation.images.cam_high", episode_index=0)
    missing = g1 / info["video_path"].format(episode_chunk=0, video_key="observation.images.cam_high", episode_index=1)
    assert video.is_file() and not missing.exists()
    assert info["total_videos"] == 2  # declared for both, as published sets say
    stats = [json.loads(line) for line in (g1 / "meta" / "episodes_stats.jsonl").read_text().splitlines()]
    assert all("observation.images.cam_high" in row["stats"] for row in stats)
    with av.open(str(video)) as container:
        assert sum(1 for _ in container.decode(video=0)) == 534
    arm7 = written["arm7_hand10"]
    files = sorted(p.relative_to(arm7).as_posix() for p in arm7.rglob("*.mp4"))
    assert files == [
        f"videos/observation.images.{cam}/chunk-000/file-001.mp4" for cam in ("head", "left_wrist", "right_wrist")
    ]
    episodes = pq.read_table(arm7 / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    assert [row["videos/observation.images.head/file_index"] for row in episodes] == [0, 1]
    assert all(row["videos/observation.images.head/from_timestamp"] == 0.0 for row in episodes)


def test_v30_missing_videos_must_cover_whole_files(tmp_path: Path, items: dict[str, list[SyntheticEpisode]]) -> None:
    with pytest.raises(ConfigError, match="episodes_per_video_file=1"):
        write_joint_dataset(items["so101"], tmp_path / "x", layout="so101", missing_videos=[1], video_size=SIZE)
    everything = write_joint_dataset(
        items["so101"], tmp_path / "none", layout="so101", missing_videos=[0, 1], video_size=SIZE
    )
    assert not list(everything.rglob("*.mp4"))
    declared = _info(everything)["features"]["observation.images.front"]["info"]
    assert (declared["video.codec"], declared["video.width"], declared["video.height"]) == ("av1", 32, 24)


# ---------------------------------------------------------------- read back with an explicit mapping
STATE, ACTION = "observation.state", "action"


def _joints(column: str, lo: int, hi: int, **fields: object) -> dict[str, object]:
    """A mapping table reading ``column[lo:hi]``, with the table's other fields."""
    return {"column": column, "slice": [lo, hi], **fields}


def _cameras(**features: str) -> dict[str, object]:
    """The ``[cameras]`` table: each role read from its ``observation.images.*`` feature."""
    return {role: f"observation.images.{feature}" for role, feature in features.items()}


def _toml_value(value: object) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return json.dumps(value)  # strings, ints and floats read the same in TOML


def _mapping_toml(name: str, tables: dict[str, dict[str, object]]) -> str:
    """A mapping file: its ``name``, then one TOML table per entry."""
    lines = [f"name = {_toml_value(name)}"]
    for table, fields in tables.items():
        lines += [f"[{table}]", *(f"{key} = {_toml_value(value)}" for key, value in fields.items())]
    return "\n".join(lines) + "\n"


MAPPINGS = {
    "g1_inspire": _mapping_toml(
        "g1-inspire-test",
        {
            "left_arm_q": _joints(STATE, 0, 7, unit="rad"),
            "right_arm_q": _joints(STATE, 7, 14, unit="rad"),
            # the five flexing joints; the thumb rotation (19) left out
            "left_gripper": _joints(ACTION, 14, 19, reduce="mean", closed=0.0, open=1.0),
            "right_gripper": _joints(ACTION, 20, 25, reduce="mean", closed=0.0, open=1.0),
            "left_gripper_state": _joints(STATE, 14, 19, reduce="mean"),
            "right_gripper_state": _joints(STATE, 20, 25, reduce="mean"),
            "cameras": _cameras(head="cam_high"),
        },
    ),
    "arm7_hand10": _mapping_toml(
        "arm7-hand10-test",
        {
            "left_arm_q": _joints(STATE, 0, 7, unit="deg"),
            "right_arm_q": _joints(STATE, 7, 14, unit="deg"),
            # joints 4-8 flex the same way (0 open ... 250 closed)
            "left_gripper": _joints(ACTION, 17, 22, reduce="mean", closed=250.0, open=0.0),
            "right_gripper": _joints(ACTION, 27, 32, reduce="mean", closed=250.0, open=0.0),
            "cameras": _cameras(head="head", left_wrist="left_wrist", right_wrist="right_wrist"),
        },
    ),
    "aloha": _mapping_toml(
        "aloha-test",
        {
            "left_arm_q": _joints(STATE, 0, 6, unit="rad"),
            "left_gripper": _joints(ACTION, 6, 7, closed=0.0, open=1.0),
            "left_gripper_state": _joints(STATE, 6, 7),
            "right_arm_q": _joints(STATE, 7, 13, unit="rad"),
            "right_gripper": _joints(ACTION, 13, 14, closed=0.0, open=1.0),
            "cameras": _cameras(head="cam_high", left_wrist="cam_left_wrist", right_wrist="cam_right_wrist"),
        },
    ),
    "so101": _mapping_toml(
        "so101-test",
        {
            "right_arm_q": _joints(STATE, 0, 5, unit="deg"),
            "right_gripper": _joints(ACTION, 5, 6, closed=0.0, open=100.0),
            "cameras": _cameras(head="front"),
        },
    ),
}


@pytest.mark.parametrize("name", ["g1_inspire", "arm7_hand10", "aloha-v2.1", "aloha-v3.0", "so101"])
def test_read_back_with_a_mapping(
    tmp_path: Path, written: dict[str, Path], items: dict[str, list[SyntheticEpisode]], name: str
) -> None:
    layout = DATASETS[name][0]
    toml = tmp_path / "mapping.toml"
    toml.write_text(MAPPINGS[layout], encoding="utf-8")
    dataset = open_lerobot(written[name], mapping=load_mapping(toml))
    try:
        assert dataset.indices() == list(range(len(items[name])))
        for index, item in enumerate(items[name]):
            ep = dataset.load(index)
            src = item.episode
            assert ep.n_frames == src.n_frames and ep.fps == src.fps
            np.testing.assert_allclose(ep.timestamps, src.timestamps, atol=1e-5)
            arms = ("right",) if layout == "so101" else ("left", "right")
            assert ep.arms == arms
            for arm in arms:
                np.testing.assert_allclose(ep.gripper(arm), src.gripper(arm), atol=2e-6)  # float32 of the command
                q = smooth_joint_map(layout, arm, item.ee_in_shoulder_m[arm])
                assert np.abs(ep.arm_q(arm) - q).max() < 6e-4
            if layout == "g1_inspire":
                np.testing.assert_allclose(ep.left_gripper_state, src.left_gripper_state, atol=2e-6)
            expected_cameras = {
                "g1_inspire": ["head"] if index == 0 else [],
                "arm7_hand10": [] if index == 0 else ["head", "left_wrist", "right_wrist"],
            }
            cams = expected_cameras.get(
                layout, ["head"] if layout == "so101" else ["head", "left_wrist", "right_wrist"]
            )
            assert sorted(ep.cameras) == sorted(cams)
            if cams:
                frames = ep.cameras[cams[0]].frames_at([0.0, src.timestamps[-1]])
                assert len(frames) == 2 and frames[0].shape == (SIZE[1], SIZE[0], 3)
            ep.close()
    finally:
        dataset.close()


# ---------------------------------------------------------------- argument checks
def test_effectors_must_fit_the_layout(tmp_path: Path) -> None:
    gripper_episode = generate("regrasp", seed=10, fps=30.0)
    with pytest.raises(DatasetError, match="needs the inspire hand on the left arm, the episode has a gripper"):
        write_joint_dataset([gripper_episode], tmp_path / "a", layout="g1_inspire", videos=False)
    with pytest.raises(DatasetError, match=r"needs the dex10 hand .* the inspire hand"):
        write_joint_dataset(
            [generate("regrasp", seed=10, fps=30.0, hand=INSPIRE_HAND)], tmp_path / "b", layout="arm7_hand10"
        )
    with pytest.raises(DatasetError, match="parallel gripper on the left arm, the episode has a inspire hand"):
        write_joint_dataset([layout_episode("g1_inspire", "regrasp", seed=10)], tmp_path / "c", layout="aloha")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"layout": "h1"}, "unknown joint layout 'h1'; valid layouts: g1_inspire, g1_dex3, arm7_hand10, aloha, so101"),
        ({"layout": "aloha", "version": "v1.6"}, "version must be one of v2.1, v3.0"),
        ({"layout": "aloha", "codec": "vp9"}, "codec must be one of"),
        ({"layout": "aloha", "arm": "left"}, "arm must be None for the two-arm layout 'aloha'"),
        ({"layout": "so101", "arm": "middle"}, "arm must be 'left' or 'right'"),
        ({"layout": "aloha", "video_size": (15, 16)}, "video_size"),
    ],
)
def test_bad_arguments(tmp_path: Path, kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        write_joint_dataset([generate("regrasp", seed=10, fps=50.0)], tmp_path / "x", **kwargs)


def test_single_arm_layout_writes_the_chosen_arm(tmp_path: Path, items: dict[str, list[SyntheticEpisode]]) -> None:
    item = items["so101"][0]  # pick_place seed 1: the left arm picks the cup, the right the box
    root = write_joint_dataset([item], tmp_path / "left", layout="so101", arm="left", videos=False)
    action = _vector(_table(root), "action")
    np.testing.assert_allclose(action[:, 5], 100.0 * np.asarray(item.episode.left_gripper), atol=1e-4)
    assert layout_episode("so101", "pick_place", seed=1).truth.labels["left"][1].target == "cup"
