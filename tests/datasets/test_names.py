"""Arms, hands and the rest of the body told apart by name: every ``names`` form and the naming conventions of
real datasets (Unitree G1 with Inspire and Dex3 hands, dotted and underscored per-part names, ALOHA, SO-100/101,
LeKiwi), each pinned to the exact mapping and notes the generic profile guesses."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from phaselabel.datasets.lerobot import open_lerobot
from phaselabel.datasets.mapping import MAX_ARM_JOINTS, FieldMapping, guess_mapping
from phaselabel.datasets.names import components, feature_names, part_of, side_of, words
from phaselabel.errors import DatasetError
from support.named_datasets import (
    ALOHA_NAMES,
    SO_NAMES,
    UNITREE_LEG,
    dotted_names,
    unitree_names,
    vector,
    video,
    write_dataset,
)

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "lerobot-v3-so101-record-test"
INSPIRE_ENDS = {"closed": 0.0, "open": 1.0, "reduce": "mean", "effector": "hand"}


def _info(names: object, width: int, *, dtype: str = "float32", **extra: Any) -> dict[str, Any]:
    feat = vector(dtype, width, names)
    return {"fps": 30, "features": {"observation.state": feat, "action": feat, **extra}}


def _streams(m: FieldMapping) -> dict[str, dict[str, Any]]:
    """Every mapped stream as the values that differ from the defaults (what the TOML would hold)."""
    return {s: spec.model_dump(exclude_defaults=True) for s, spec in m.streams().items()}


def _stats(lo: list[float], hi: list[float]) -> dict[str, Any]:
    return {"observation.state": {"min": lo, "max": hi}, "action": {"min": lo, "max": hi}}


# ---------------------------------------------------------------------- words, sides, parts
@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("kLeftHandThumbBend", ["left", "hand", "thumb", "bend"]),
        ("kRightShoulderPitch", ["right", "shoulder", "pitch"]),
        ("kLeftHandThumb0", ["left", "hand", "thumb", "0"]),
        ("kWaistYaw", ["waist", "yaw"]),
        ("left_hand.joint_10.pos", ["left", "hand", "joint", "10", "pos"]),
        ("l_arm_joint1", ["l", "arm", "joint", "1"]),
        ("shoulder_pan.pos", ["shoulder", "pan", "pos"]),
        ("EEPosX", ["ee", "pos", "x"]),
        ("kinect_depth", ["kinect", "depth"]),  # a leading k is a prefix only before a capital
    ],
)
def test_names_split_into_words(name: str, expected: list[str]) -> None:
    assert words(name) == expected


@pytest.mark.parametrize(
    ("name", "side", "part"),
    [
        ("kLeftShoulderPitch", "left", "arm"),
        ("kRightElbow", "right", "arm"),
        ("kLeftHandPinky", "left", "hand"),
        ("kRightHandThumbRotation", "right", "hand"),
        ("kLeftHandIndex1", "left", "hand"),
        ("kWaistYaw", None, "torso"),
        ("left_waist", "left", "arm"),  # ALOHA: the arm's base rotation, not a torso
        ("kLeftHipPitch", "left", "leg"),
        ("kRightKnee", "right", "leg"),
        ("kLeftAnkleRoll", "left", "leg"),
        ("head_pan", None, "head"),
        ("neck_pitch", None, "head"),
        ("base_yaw", None, "base"),
        ("left.joint_3.pos", "left", "arm"),
        ("left_hand.joint_3.pos", "left", "hand"),
        ("r_arm_elbow", "right", "arm"),
        ("left_gripper", "left", "gripper"),
        ("gripper.pos", None, "gripper"),
        ("finger_joint", None, "gripper"),  # a Robotiq-style finger is a parallel gripper
        ("left_arm_joint_1_velocity", "left", "rate"),
        ("x.vel", None, "rate"),
        ("qw", None, "quat"),
        ("ee_x", None, "ee"),
        ("torso_joint1", None, "torso"),
        ("shoulder_pan.pos", None, "arm"),
        ("battery", None, "other"),
    ],
)
def test_side_and_part_of_a_name(name: str, side: str | None, part: str) -> None:
    ws = words(name)
    assert side_of(ws) == side
    assert part_of(ws, side=side_of(ws), name=name) == part


def test_every_names_form_lerobot_writes() -> None:
    flat = ["a", "b"]
    assert feature_names(flat) == ["a", "b"]
    assert feature_names([flat]) == ["a", "b"]  # Unitree: a list of lists
    assert feature_names({"motors": flat}) == ["a", "b"]
    assert feature_names({"left_arm": ["j1"], "right_arm": ["j1", "j2"]}) == ["j1", "j1", "j2"]
    assert feature_names(None) is None and feature_names(3) is None and feature_names([1, 2]) is None


def test_the_key_of_a_dict_of_names_gives_the_side() -> None:
    feat = {"dtype": "float32", "shape": [4], "names": {"left_arm": ["joint_1", "joint_2"], "right_hand": ["a", "b"]}}
    got = [(c.name, c.side, c.part) for c in components("observation.state", feat, [])]
    assert got == [
        ("joint_1", "left", "arm"),
        ("joint_2", "left", "arm"),
        ("a", "right", "hand"),
        ("b", "right", "hand"),
    ]


def test_names_of_the_wrong_length_are_ignored_with_a_note() -> None:
    notes: list[str] = []
    feat = {"dtype": "float32", "shape": [3], "names": ["a", "b"]}
    assert components("observation.state", feat, notes) == []
    assert notes == ["observation.state: 2 names for 3 values; names ignored"]


# ---------------------------------------------------------------------- Unitree
def test_unitree_g1_inspire_list_of_lists() -> None:
    names = unitree_names("inspire")
    info = _info([names], 26, **{"observation.images.cam_high": video()})
    info["robot_type"] = "Unitree_G1_Inspire"
    lo = [-1.2] * 14 + [0.0] * 12
    hi = [1.3] * 14 + [1.0] * 12
    m, notes = guess_mapping(info, stats=_stats(lo, hi))
    assert _streams(m) == {
        "left_arm_q": {"column": "observation.state", "slice": (0, 7), "unit": "rad"},
        "right_arm_q": {"column": "observation.state", "slice": (7, 14), "unit": "rad"},
        "left_gripper": {"column": "action", "slice": (14, 20), "exclude": ["kLeftHandThumbRotation"], **INSPIRE_ENDS},
        "right_gripper": {
            "column": "action",
            "slice": (20, 26),
            "exclude": ["kRightHandThumbRotation"],
            **INSPIRE_ENDS,
        },
        "left_gripper_state": {
            "column": "observation.state",
            "slice": (14, 20),
            "exclude": ["kLeftHandThumbRotation"],
            **INSPIRE_ENDS,
        },
        "right_gripper_state": {
            "column": "observation.state",
            "slice": (20, 26),
            "exclude": ["kRightHandThumbRotation"],
            **INSPIRE_ENDS,
        },
    }
    assert m.cameras.items() == [("head", "observation.images.cam_high")]
    assert notes == [
        "observation.state[0:7] (kLeftShoulderPitch…kLeftWristYaw) -> left_arm_q in rad (|value| at most 1.30 in "
        "meta/stats.json) (guessed from names)",
        "observation.state[7:14] (kRightShoulderPitch…kRightWristYaw) -> right_arm_q in rad (|value| at most 1.30 in "
        "meta/stats.json) (guessed from names)",
        "action[14:20] (kLeftHandPinky…kLeftHandThumbRotation) -> left_gripper (hand command), Inspire hand: each "
        "finger 0 = closed … 1 = open, mean of the fingers; without kLeftHandThumbRotation (it turns the thumb, it "
        "does not close the hand) (guessed from names)",
        "observation.state[14:20] (kLeftHandPinky…kLeftHandThumbRotation) -> left_gripper_state, normalised with "
        "the command's ends (guessed from names)",
        "action[20:26] (kRightHandPinky…kRightHandThumbRotation) -> right_gripper (hand command), Inspire hand: each "
        "finger 0 = closed … 1 = open, mean of the fingers; without kRightHandThumbRotation (it turns the thumb, it "
        "does not close the hand) (guessed from names)",
        "observation.state[20:26] (kRightHandPinky…kRightHandThumbRotation) -> right_gripper_state, normalised with "
        "the command's ends (guessed from names)",
        "camera head <- observation.images.cam_high (guessed from the key)",
    ]


def test_unitree_names_as_motors_dict_guess_the_same() -> None:
    names = unitree_names("inspire")
    as_lists, _ = guess_mapping(_info([names], 26))
    as_dict, _ = guess_mapping(_info({"motors": names}, 26))
    flat, _ = guess_mapping(_info(names, 26))
    assert _streams(as_lists) == _streams(as_dict) == _streams(flat)


def test_unitree_dex3_hands_open_at_the_zero_pose() -> None:
    # Dex3-1 joint ranges (rad): the left fingers close to negative angles, the right ones to positive angles
    left = ([-1.05, -0.61, 0.0, -1.57, -1.75, -1.57, -1.75], [1.05, 1.05, 1.75, 0.0, 0.0, 0.0, 0.0])
    right = ([-1.05, -1.05, -1.75, 0.0, 0.0, 0.0, 0.0], [1.05, 0.72, 0.0, 1.57, 1.75, 1.57, 1.75])
    lo = [-1.0] * 14 + left[0] + right[0]
    hi = [1.0] * 14 + left[1] + right[1]
    m, notes = guess_mapping(_info([unitree_names("dex3")], 28), stats=_stats(lo, hi))
    streams = _streams(m)
    assert streams["left_gripper"] == {
        "column": "action",
        "slice": (14, 21),
        "exclude": ["kLeftHandThumb0"],
        "closed": [1.05, 1.75, -1.57, -1.75, -1.57, -1.75],
        "open": [-0.61, 0.0, 0.0, 0.0, 0.0, 0.0],
        "reduce": "mean",
        "effector": "hand",
    }
    assert streams["right_gripper"] == {
        "column": "action",
        "slice": (21, 28),
        "exclude": ["kRightHandThumb0"],
        "closed": [-1.05, -1.75, 1.57, 1.75, 1.57, 1.75],
        "open": [0.72, 0.0, 0.0, 0.0, 0.0, 0.0],
        "reduce": "mean",
        "effector": "hand",
    }
    assert streams["left_gripper_state"] == {**streams["left_gripper"], "column": "observation.state"}
    assert streams["left_arm_q"] == {"column": "observation.state", "slice": (0, 7), "unit": "rad"}
    assert (
        "action[14:21] (kLeftHandThumb0…kLeftHandIndex1) -> left_gripper (hand command), each joint from its "
        "meta/stats.json min/max, the end nearer 0 is open (Dex3 joint angles; the zero pose is the open hand), "
        "assumed; mean of the joints; without kLeftHandThumb0 (it turns the thumb, it does not close the hand) "
        "(guessed from names)" in notes
    )


def test_unitree_body_waist_is_the_torso_and_legs_are_not_arms() -> None:
    legs = [f"kLeft{j}" for j in UNITREE_LEG] + [f"kRight{j}" for j in UNITREE_LEG]
    names = [*legs, "kWaistYaw", "kWaistRoll", "kWaistPitch", *unitree_names("inspire")]
    m, notes = guess_mapping(_info([names], len(names)))
    streams = _streams(m)
    assert streams["left_arm_q"]["slice"] == (15, 22) and streams["right_arm_q"]["slice"] == (22, 29)
    assert streams["torso"] == {"column": "observation.state", "slice": (12, 15), "unit": "rad"}
    assert streams["left_gripper"]["slice"] == (29, 35) and streams["right_gripper"]["slice"] == (35, 41)
    assert (
        "observation.state[0:6] (kLeftHipPitch…kLeftAnkleRoll): leg joints, not used (no Episode stream for them)"
        in notes
    )
    assert (
        "observation.state[12:15] (kWaistYaw…kWaistPitch) -> torso in rad (assumed; no statistics to check) "
        "(guessed from names)" in notes
    )


# ---------------------------------------------------------------------- dotted and underscored per-part names
def test_dotted_arms_and_ten_joint_hands_in_degrees_and_device_units() -> None:
    lo = [-90.0] * 14 + [0.0] * 20
    hi = [90.0] * 14 + [250.0] * 20
    m, notes = guess_mapping(_info(dotted_names(), 34), stats=_stats(lo, hi))
    hand = {"reduce": "mean", "effector": "hand", "open_at": "start"}
    assert _streams(m) == {
        "left_arm_q": {"column": "observation.state", "slice": (0, 7), "unit": "deg"},
        "right_arm_q": {"column": "observation.state", "slice": (7, 14), "unit": "deg"},
        "left_gripper": {"column": "action", "slice": (14, 24), **hand},
        "right_gripper": {"column": "action", "slice": (24, 34), **hand},
        "left_gripper_state": {"column": "observation.state", "slice": (14, 24), **hand},
        "right_gripper_state": {"column": "observation.state", "slice": (24, 34), **hand},
    }
    assert notes[0] == (
        "observation.state[0:7] (left.joint_1.pos…left.joint_7.pos) -> left_arm_q in deg (|value| up to 90.0 in "
        "meta/stats.json exceeds 2π) (guessed from names)"
    )
    assert notes[2] == (
        "action[14:24] (left_hand.joint_1.pos…left_hand.joint_10.pos) -> left_gripper (hand command), each joint "
        "from its meta/stats.json min/max, the end the episode starts nearer is open (assumed: episodes start with "
        "the hand open; set open_at or closed/open per joint otherwise); mean of the joints (guessed from names)"
    )


def test_dotted_without_statistics_uses_each_episodes_range_and_lerobot_degrees() -> None:
    m, notes = guess_mapping(_info(dotted_names(), 34))
    streams = _streams(m)
    assert streams["left_arm_q"] == {"column": "observation.state", "slice": (0, 7), "unit": "deg"}
    assert streams["left_gripper"] == {
        "column": "action",
        "slice": (14, 24),
        "reduce": "mean",
        "effector": "hand",
        "open_at": "start",
    }
    assert "LeRobot '.pos' joint names are degrees; no statistics to check" in notes[0]
    assert (
        "no statistics: each joint's ends from each episode's own range, the end the episode starts nearer open "
        "(assumed)" in (notes[2])
    )


def test_underscored_and_single_letter_sides() -> None:
    names = [f"left_arm_joint_{i}" for i in range(1, 7)] + ["left_gripper"]
    names += [
        f"r_arm_{j}" for j in ("shoulder_pitch", "shoulder_roll", "elbow", "wrist_yaw", "wrist_pitch", "wrist_roll")
    ]
    names += ["r_gripper"]
    m, _ = guess_mapping(_info(names, 14, dtype="float64"))
    grip = {"closed": 0.0, "open": 1.0}
    assert _streams(m) == {
        "left_arm_q": {"column": "observation.state", "slice": (0, 6), "unit": "rad"},
        "right_arm_q": {"column": "observation.state", "slice": (7, 13), "unit": "rad"},
        "left_gripper": {"column": "action", "slice": (6, 7), **grip},
        "right_gripper": {"column": "action", "slice": (13, 14), **grip},
        "left_gripper_state": {"column": "observation.state", "slice": (6, 7), **grip},
        "right_gripper_state": {"column": "observation.state", "slice": (13, 14), **grip},
    }


def test_per_part_columns_without_names_are_read_by_their_keys() -> None:
    f32 = "float32"
    info = {
        "fps": 30,
        "features": {
            "observation.state.left_arm": vector(f32, 7),
            "observation.state.right_arm": vector(f32, 7),
            "observation.state.left_hand": vector(f32, 6),
            "action.left_hand": vector(f32, 6),
            "observation.state.head": vector(f32, 2),
        },
    }
    m, notes = guess_mapping(info)
    assert _streams(m) == {
        "left_arm_q": {"column": "observation.state.left_arm", "slice": (0, 7), "unit": "rad"},
        "right_arm_q": {"column": "observation.state.right_arm", "slice": (0, 7), "unit": "rad"},
        "left_gripper": {
            "column": "action.left_hand",
            "slice": (0, 6),
            "reduce": "mean",
            "effector": "hand",
            "open_at": "start",
        },
        "left_gripper_state": {
            "column": "observation.state.left_hand",
            "slice": (0, 6),
            "reduce": "mean",
            "effector": "hand",
            "open_at": "start",
        },
    }
    assert notes[0] == (
        "observation.state.left_arm[0:7] (no names) -> left_arm_q in rad (assumed; no statistics to check) "
        "(guessed from the feature key)"
    )
    assert "observation.state.head[0:2] (no names): head joints, not used (no Episode stream for them)" in notes


# ---------------------------------------------------------------------- ALOHA, SO-100/101, LeKiwi
def test_aloha_waist_is_an_arm_joint() -> None:
    cams = {f"observation.images.{k}": video() for k in ("cam_high", "cam_low", "cam_left_wrist", "cam_right_wrist")}
    lo = [-3.0] * 6 + [0.05] + [-3.0] * 6 + [0.1]
    hi = [3.0] * 6 + [0.95] + [3.0] * 6 + [0.9]
    m, notes = guess_mapping(_info(ALOHA_NAMES, 14, **cams), stats=_stats(lo, hi))
    assert _streams(m) == {
        "left_arm_q": {"column": "observation.state", "slice": (0, 6), "unit": "rad"},
        "right_arm_q": {"column": "observation.state", "slice": (7, 13), "unit": "rad"},
        "left_gripper": {"column": "action", "slice": (6, 7), "closed": 0.05, "open": 0.95},
        "right_gripper": {"column": "action", "slice": (13, 14), "closed": 0.1, "open": 0.9},
        "left_gripper_state": {"column": "observation.state", "slice": (6, 7), "closed": 0.05, "open": 0.95},
        "right_gripper_state": {"column": "observation.state", "slice": (13, 14), "closed": 0.1, "open": 0.9},
    }
    assert m.cameras.items() == [
        ("head", "observation.images.cam_high"),
        ("left_wrist", "observation.images.cam_left_wrist"),
        ("right_wrist", "observation.images.cam_right_wrist"),
    ]
    assert notes[0] == (
        "observation.state[0:6] (left_waist…left_wrist_rotate) -> left_arm_q in rad (|value| at most 3.00 in "
        "meta/stats.json) (guessed from names)"
    )
    assert (
        "action[6:7] (left_gripper) -> left_gripper (gripper command), closed 0.05 / open 0.95 from "
        "meta/stats.json min/max (guessed from names)" in notes
    )
    assert "cameras not used: observation.images.cam_low" in notes


def test_so100_one_arm_is_the_right_arm_without_statistics() -> None:
    m, notes = guess_mapping(_info(SO_NAMES, 6) | {"robot_type": "so100_follower"})
    assert _streams(m) == {
        "right_arm_q": {"column": "observation.state", "slice": (0, 5), "unit": "deg"},
        "right_gripper": {"column": "action", "slice": (5, 6), "closed": 0.0, "open": 100.0},
        "right_gripper_state": {"column": "observation.state", "slice": (5, 6), "closed": 0.0, "open": 100.0},
    }
    assert notes[:3] == [
        "observation.state[0:5] (shoulder_pan.pos…wrist_roll.pos) -> right_arm_q in deg (LeRobot '.pos' joint names "
        "are degrees; no statistics to check) (guessed from names)",
        "one arm, and its names give no side: it is called the right arm (phaselabel maps a single arm to the right "
        "arm)",
        "action[5:6] (gripper.pos) -> right_gripper (gripper command), closed 0 / open 100 (LeRobot's '.pos' gripper "
        "convention; no statistics) (guessed from names)",
    ]


def test_so101_fixture_one_right_arm_in_radians_gripper_from_gripper_pos() -> None:
    ds = open_lerobot(FIXTURE)
    stats = json.loads((FIXTURE / "meta/stats.json").read_text())
    closed = min(stats["action"]["min"][5], stats["observation.state"]["min"][5])
    opened = max(stats["action"]["max"][5], stats["observation.state"]["max"][5])
    assert (closed, opened) == pytest.approx((0.16090104, 39.58165741))
    assert _streams(ds.mapping) == {
        "right_arm_q": {"column": "observation.state", "slice": (0, 5), "unit": "deg"},
        "right_gripper": {"column": "action", "slice": (5, 6), "closed": closed, "open": opened},
        "right_gripper_state": {"column": "observation.state", "slice": (5, 6), "closed": closed, "open": opened},
    }
    assert ds.notes[:2] == [
        "observation.state[0:5] (shoulder_pan.pos…wrist_roll.pos) -> right_arm_q in deg (|value| up to 99.5 in "
        "meta/stats.json exceeds 2π) (guessed from names)",
        "one arm, and its names give no side: it is called the right arm (phaselabel maps a single arm to the right "
        "arm)",
    ]
    ep = ds.load(0)
    assert ep.arms == ("right",) and ep.right_effector == "gripper" and ep.left_gripper is None
    raw = pq.read_table(FIXTURE / "data/chunk-000/file-000.parquet", columns=["observation.state", "action"])
    state0 = np.array(raw["observation.state"].to_pylist()[0])
    action0 = np.array(raw["action"].to_pylist()[0])
    assert ep.right_arm_q is not None and ep.right_arm_q.shape == (373, 5)
    np.testing.assert_allclose(ep.right_arm_q[0], np.deg2rad(state0[:5]), rtol=1e-6)
    assert ep.right_gripper is not None and ep.right_gripper_state is not None
    assert ep.right_gripper[0] == pytest.approx((action0[5] - closed) / (opened - closed), rel=1e-6)
    assert ep.right_gripper_state[0] == pytest.approx((state0[5] - closed) / (opened - closed), rel=1e-6)


def test_lekiwi_base_velocity_from_its_names() -> None:
    names = ["arm_shoulder_pan.pos", "arm_shoulder_lift.pos", "arm_elbow_flex.pos", "arm_wrist_flex.pos"]
    names += ["arm_wrist_roll.pos", "arm_gripper.pos", "x.vel", "y.vel", "theta.vel"]
    m, notes = guess_mapping(_info(names, 9) | {"robot_type": "lekiwi"})
    streams = _streams(m)
    assert streams["right_arm_q"] == {"column": "observation.state", "slice": (0, 5), "unit": "deg"}
    assert streams["base_velocity"] == {
        "column": "observation.state",
        "slice": (6, 9),
        "unit": "m",
        "angle_unit": "deg",
    }
    assert (
        "observation.state[6:9] (x.vel…theta.vel) -> base_velocity: x, y in m/s (assumed), yaw in deg/s (LeRobot's "
        "LeKiwi writes theta.vel in deg/s; no statistics) (guessed from names)" in notes
    )


# ---------------------------------------------------------------------- when the names do not decide
def test_unnamed_values_stop_with_the_features_and_the_next_command() -> None:
    with pytest.raises(DatasetError) as err:
        guess_mapping(_info(None, 14))
    msg = str(err.value)
    assert "cannot guess a field mapping" in msg
    assert "observation.state shape [14] (no names)" in msg and "action shape [14] (no names)" in msg
    assert "phaselabel inspect DATASET" in msg and "--mapping FILE" in msg


def test_unsided_joints_longer_than_one_arm_stop() -> None:
    names = [f"joint_{i}" for i in range(14)]
    with pytest.raises(DatasetError) as err:
        guess_mapping(_info(names, 14))
    msg = str(err.value)
    assert "observation.state[0:14] (joint_0…joint_13) holds 14 joint values whose names name no side" in msg
    assert f"one arm has at most {MAX_ARM_JOINTS} joints" in msg and "joint_0, joint_1" in msg
    assert "phaselabel inspect DATASET" in msg


def test_opening_an_unguessable_dataset_names_the_folder_in_the_next_command(tmp_path: Path) -> None:
    t = 10
    root = write_dataset(
        tmp_path / "unnamed",
        features={"observation.state": vector("float32", 14), "action": vector("float32", 14)},
        episodes=[{"observation.state": np.zeros((t, 14)), "action": np.zeros((t, 14))}],
    )
    with pytest.raises(DatasetError) as err:
        open_lerobot(root)
    assert f"phaselabel inspect {root}" in str(err.value) and err.value.dataset == "unnamed"
