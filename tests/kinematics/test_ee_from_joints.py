"""The entry for dataset readers: a spec and each arm's joints in, Episode fields and provenance out."""

from __future__ import annotations

import numpy as np
import pytest

from phaselabel.episode import Episode
from phaselabel.errors import ConfigError
from phaselabel.kinematics import (
    ArmKinematics,
    ArmSpec,
    JointUnitsError,
    KinematicsSpec,
    build_arms,
    ee_from_joints,
    poses_from_arms,
)

pytest.importorskip("pinocchio", reason="the kinematics extra is not installed: pip install 'phaselabel[kinematics]'")

UNITREE = ["ShoulderPitch", "ShoulderRoll", "ShoulderYaw", "Elbow", "WristRoll", "WristPitch", "WristYaw"]
SO = ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper"]


def unitree(side: str) -> list[str]:
    return [f"k{side.capitalize()}{j}" for j in UNITREE]


def test_g1_arms_fill_the_episode_fields_and_say_where_they_came_from() -> None:
    t = np.linspace(0, 1, 50)[:, None]
    left_q = 0.3 * np.sin(2 * np.pi * t + np.arange(7))
    right_q = 0.2 * np.cos(2 * np.pi * t + np.arange(7))
    spec = KinematicsSpec(robot="g1_29dof_with_hand_rev_1_0")
    poses = ee_from_joints(spec, {"left": (unitree("left"), left_q), "right": (unitree("right"), right_q)})
    fields = poses.episode_fields()
    assert sorted(fields) == ["left_ee", "left_ee_quat", "right_ee", "right_ee_quat"]
    assert fields["left_ee"].shape == (50, 3) and fields["right_ee_quat"].shape == (50, 4)
    direct = ArmKinematics("g1_29dof_with_hand_rev_1_0", dataset_joints=unitree("left"), side="left")
    np.testing.assert_array_equal(fields["left_ee"], direct.positions(left_q))
    assert fields["left_ee"][:, 1].mean() > 0 > fields["right_ee"][:, 1].mean()  # y points to the robot's left
    provenance = poses.arms["right"].provenance
    assert (provenance["robot"], provenance["source"]) == ("g1_29dof_with_hand_rev_1_0", "example-robot-data")
    assert (provenance["reference_frame"], provenance["ee_frame"]) == ("torso_link", "right_hand_palm_link")
    assert provenance["joints"] == {
        f"kRight{j}": f"right_{n}_joint"
        for j, n in zip(
            UNITREE,
            ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_roll", "wrist_pitch", "wrist_yaw"],
            strict=True,
        )
    }
    assert provenance["held"] == {}
    episode = Episode.build(episode_id="g1", fps=50.0, **fields)
    assert episode.arm_signal("left") == "ee"


def test_a_bimanual_rig_of_one_arm_models_uses_the_model_once_per_arm() -> None:
    names = {arm: [f"{arm}_{j}.pos" for j in SO] for arm in ("left", "right")}
    arms = build_arms(KinematicsSpec(robot="so100"), names)  # type: ignore[arg-type]
    assert arms["left"].robot is arms["right"].robot
    assert arms["left"].match.as_dict() == {f"left_{j}.pos": j for j in SO}
    q = np.radians([[0.0, 90.0, -90.0, 0.0, 0.0, 20.0], [10.0, 80.0, -60.0, 20.0, 30.0, 5.0]])
    poses = poses_from_arms(arms, {"left": q, "right": q})
    np.testing.assert_array_equal(poses.arms["left"].positions, poses.arms["right"].positions)


def test_given_joints_frames_and_checks_come_from_the_spec() -> None:
    spec = KinematicsSpec(
        robot="g1_with_hands",
        reference_frame="pelvis",
        left=ArmSpec(ee_frame="left_wrist_yaw_link", joints={"a": "left_elbow_joint"}, match_names=False),
        right=ArmSpec(reference_frame="torso_link"),
    )
    arms = build_arms(spec, {"left": ["a", "kLeftShoulderPitch"], "right": unitree("right")})
    assert arms["left"].match.as_dict() == {"a": "left_elbow_joint"}  # no name matching on the left
    assert (arms["left"].reference_frame, arms["left"].ee_frame) == ("pelvis", "left_wrist_yaw_link")
    assert arms["right"].reference_frame == "torso_link"
    with pytest.raises(JointUnitsError, match=r"'a \(left_elbow_joint\)' values 10 … 90 rad"):
        poses_from_arms(arms, {"left": np.array([[10.0, 0.0], [90.0, 0.0]])})


def test_the_spec_rejects_empty_names() -> None:
    with pytest.raises(ConfigError, match=r"KinematicsSpec.robot must name a robot description, got ''"):
        KinematicsSpec(robot="")
    with pytest.raises(ConfigError, match=r"ArmSpec.ee_frame must be a frame name or None, got ' '"):
        ArmSpec(ee_frame=" ")
    frozen = ArmSpec(joints={"a": "b"})
    with pytest.raises(TypeError):
        frozen.joints["c"] = "d"  # type: ignore[index]
