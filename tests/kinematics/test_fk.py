"""Vectorised forward kinematics against pinocchio's own frame placements (design §2.6)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from phaselabel.kinematics import ArmKinematics, KinematicsError, RobotModel, load_robot, quaternions_from_rotations

pin = pytest.importorskip(
    "pinocchio", reason="the kinematics extra is not installed: pip install 'phaselabel[kinematics]'"
)

# the conftest fixture pinocchio_placement: (model, {joint: value}, reference, ee) -> (position, rotation)
Placement = Callable[[Any, Mapping[str, float], str, str], tuple[NDArray[np.float64], NDArray[np.float64]]]
EXACT = 1e-9
UNITREE = ["ShoulderPitch", "ShoulderRoll", "ShoulderYaw", "Elbow", "WristRoll", "WristPitch", "WristYaw"]
SO = ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper"]


def unitree_names(side: str) -> list[str]:
    return [f"k{side.capitalize()}{j}" for j in UNITREE]


def random_within_limits(arm: ArmKinematics, n: int, seed: int) -> NDArray[np.float64]:
    """(n, k) values uniformly inside each driven joint's limits (±π where unbounded); undriven columns 0."""
    rng = np.random.default_rng(seed)
    q = np.zeros((n, len(arm.dataset_joints)))
    for p in arm.match.pairs:
        lo, hi = arm.robot.limits(p.model)
        q[:, arm.dataset_joints.index(p.dataset)] = rng.uniform(max(lo, -np.pi), min(hi, np.pi), n)
    return q


def rotation_of(quat: NDArray[np.float64]) -> NDArray[np.float64]:
    x, y, z, w = quat
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def assert_matches_pinocchio(arm: ArmKinematics, q: NDArray[np.float64], placement: Placement) -> None:
    positions, quaternions = arm.poses(q)
    rotations = arm.rotations(q)
    assert positions.shape == (len(q), 3) and quaternions.shape == (len(q), 4) and rotations.shape == (len(q), 3, 3)
    for t in range(len(q)):
        values = {p.model: float(q[t, arm.dataset_joints.index(p.dataset)]) for p in arm.match.pairs}
        position, rotation = placement(arm.robot.model, values, arm.reference_frame, arm.ee_frame)
        np.testing.assert_allclose(positions[t], position, rtol=0, atol=EXACT)
        np.testing.assert_allclose(rotations[t], rotation, rtol=0, atol=EXACT)
        np.testing.assert_allclose(rotation_of(quaternions[t]), rotation, rtol=0, atol=EXACT)
        expected = pin.Quaternion(rotation).coeffs()  # x, y, z, w
        assert abs(abs(float(np.dot(quaternions[t], expected))) - 1.0) < EXACT


# ------------------------------------------------------------------------------------------ built-in robots
@pytest.mark.parametrize("side", ["left", "right"])
def test_g1_arm_matches_pinocchio_in_the_torso_frame(side: str, pinocchio_placement: Placement) -> None:
    arm = ArmKinematics("g1_29dof_with_hand_rev_1_0", dataset_joints=unitree_names(side), side=side)  # type: ignore[arg-type]
    assert (arm.reference_frame, arm.ee_frame) == ("torso_link", f"{side}_hand_palm_link")
    assert arm.chain_joints == tuple(
        f"{side}_{j}_joint"
        for j in ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_roll", "wrist_pitch", "wrist_yaw")
    )
    assert_matches_pinocchio(arm, random_within_limits(arm, 60, seed=1 if side == "left" else 2), pinocchio_placement)


def test_g1_arm_in_the_pelvis_frame_holds_the_waist_at_zero(pinocchio_placement: Placement) -> None:
    arm = ArmKinematics("g1_with_hands", dataset_joints=unitree_names("left"), side="left", reference_frame="pelvis")
    assert arm.chain_joints[:3] == ("waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint")
    assert arm.describe()["held"] == {"waist_yaw_joint": 0.0, "waist_roll_joint": 0.0, "waist_pitch_joint": 0.0}
    assert_matches_pinocchio(arm, random_within_limits(arm, 20, seed=3), pinocchio_placement)


def test_a_moving_reference_frame_is_composed_too(pinocchio_placement: Placement) -> None:
    # the right palm in the left palm's frame: both chains move
    names = unitree_names("left") + unitree_names("right") + ["kWaistYaw"]
    arm = ArmKinematics(
        "g1_29dof_with_hand_rev_1_0",
        dataset_joints=names,
        ee_frame="right_hand_palm_link",
        reference_frame="left_hand_palm_link",
    )
    assert len(arm.chain_joints) == 7 and len(arm.reference_chain_joints) == 7
    assert_matches_pinocchio(arm, random_within_limits(arm, 30, seed=4), pinocchio_placement)


@pytest.mark.parametrize(
    ("robot", "ee", "reference"), [("so101", "gripper_frame_link", "base_link"), ("so100", "gripper", "base")]
)
def test_so_arm_matches_pinocchio(robot: str, ee: str, reference: str, pinocchio_placement: Placement) -> None:
    arm = ArmKinematics(robot, dataset_joints=[f"{j}.pos" for j in SO], side="right")
    assert (arm.ee_frame, arm.reference_frame) == (ee, reference)
    assert arm.match.as_dict() == {f"{j}.pos": j for j in SO}
    assert "gripper" not in arm.chain_joints  # the gripper joint moves the jaw, not the gripper frame
    assert_matches_pinocchio(arm, random_within_limits(arm, 60, seed=5), pinocchio_placement)


def test_the_provenance_names_the_model_the_frames_and_the_joints() -> None:
    arm = ArmKinematics("so101", dataset_joints=[f"{j}.pos" for j in SO], side="right")
    assert arm.describe() == {
        "robot": "so101",
        "source": "example-robot-data",
        "reference_frame": "base_link",
        "ee_frame": "gripper_frame_link",
        "joints": {f"{j}.pos": j for j in SO},
        "chain": ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll"],
        "held": {},
    }


def test_the_pinocchio_loop_gives_the_same_poses() -> None:
    arm = ArmKinematics("so101", dataset_joints=[f"{j}.pos" for j in SO])
    q = random_within_limits(arm, 25, seed=6)
    positions, rotations = arm.poses_pinocchio(q)
    np.testing.assert_allclose(arm.positions(q), positions, rtol=0, atol=EXACT)
    np.testing.assert_allclose(arm.rotations(q), rotations, rtol=0, atol=EXACT)


def test_every_built_in_default_frame_resolves_to_a_chain_of_one_axis_joints() -> None:
    from phaselabel.kinematics import builtin_robots

    checked = 0
    for description in builtin_robots():
        if description.defaults is None:
            continue
        robot = load_robot(description.name)
        for side in ("left", "right"):
            arm = ArmKinematics(robot, dataset_joints=robot.joint_names, side=side)
            assert arm.chain_joints, (description.name, side)
            q = random_within_limits(arm, 5, seed=7)
            positions, rotations = arm.poses_pinocchio(q)
            np.testing.assert_allclose(arm.positions(q), positions, rtol=0, atol=EXACT)
            np.testing.assert_allclose(arm.rotations(q), rotations, rtol=0, atol=EXACT)
            checked += 1
    assert checked >= 30


# ------------------------------------------------------------------------------------------ files of our own
PLANAR = """<?xml version="1.0"?>
<robot name="planar">
  <link name="base"/><link name="upper"/><link name="lower"/><link name="tip"/>
  <joint name="Rotation" type="revolute">
    <parent link="base"/><child link="upper"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-3.2" upper="3.2" effort="1" velocity="1"/>
  </joint>
  <joint name="Elbow" type="revolute">
    <parent link="upper"/><child link="lower"/><origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.2" upper="3.2" effort="1" velocity="1"/>
  </joint>
  <joint name="tip_joint" type="fixed"><parent link="lower"/><child link="tip"/><origin xyz="0.2 0 0"/></joint>
</robot>
"""

MIXED = """<?xml version="1.0"?>
<robot name="mixed">
  <link name="base"/><link name="a"/><link name="b"/><link name="c"/><link name="d"/><link name="e"/><link name="tool"/>
  <joint name="lift" type="prismatic">
    <parent link="base"/><child link="a"/><origin xyz="0 0 0.5" rpy="0.1 0 0"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.4" effort="1" velocity="1"/>
  </joint>
  <joint name="tilted" type="revolute">
    <parent link="a"/><child link="b"/><origin xyz="0.1 0.2 0" rpy="0.3 -0.2 0.5"/><axis xyz="0 0.6 0.8"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/>
  </joint>
  <joint name="flipped" type="revolute">
    <parent link="b"/><child link="c"/><origin xyz="0 0 0.25"/><axis xyz="0 -1 0"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/>
  </joint>
  <joint name="spin" type="continuous">
    <parent link="c"/><child link="d"/><origin xyz="0.2 0 0" rpy="0 1.2 0"/><axis xyz="1 0 0"/>
  </joint>
  <joint name="offset" type="revolute">
    <parent link="d"/><child link="e"/><origin xyz="0 0.1 0"/><axis xyz="1 0 0"/>
    <limit lower="0.5" upper="1.0" effort="1" velocity="1"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="e"/><child link="tool"/><origin xyz="0.05 0 0.02" rpy="0 0 0.7"/>
  </joint>
</robot>
"""

MJCF = """<mujoco model="two">
  <worldbody>
    <body name="base" pos="0 0 0.1">
      <body name="upper" pos="0 0 0.2">
        <joint name="shoulder" type="hinge" axis="0 1 0" range="-90 90"/>
        <geom type="capsule" size="0.02" fromto="0 0 0 0.3 0 0"/>
        <body name="lower" pos="0.3 0 0">
          <joint name="elbow" type="hinge" axis="0 0.6 0.8" range="-80 80"/>
          <geom type="capsule" size="0.02" fromto="0 0 0 0.25 0 0"/>
          <site name="tip" pos="0.25 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_a_planar_arm_has_the_positions_of_its_geometry(tmp_path: Path) -> None:
    arm = ArmKinematics(
        write(tmp_path, "planar.urdf", PLANAR), dataset_joints=["shoulder_pan.pos", "elbow_flex.pos"], ee_frame="tip"
    )
    assert arm.reference_frame == "base"  # the root link when the robot has no defaults
    assert arm.describe()["source"] == str(tmp_path / "planar.urdf")
    assert [(p.model, p.how) for p in arm.match.pairs] == [("Rotation", "synonym"), ("Elbow", "synonym")]
    q = np.array([[0.0, 0.0], [np.pi / 2, 0.0], [np.pi / 2, -np.pi / 2], [np.pi, np.pi / 2]])
    np.testing.assert_allclose(
        arm.positions(q),
        [[0.5, 0.0, 0.1], [0.0, 0.5, 0.1], [0.2, 0.3, 0.1], [-0.3, -0.2, 0.1]],
        rtol=0,
        atol=EXACT,
    )
    half = np.sqrt(0.5)
    np.testing.assert_allclose(arm.orientations(q[:2]), [[0, 0, 0, 1], [0, 0, half, half]], rtol=0, atol=EXACT)


def test_prismatic_unaligned_negative_continuous_and_held_joints(
    tmp_path: Path, pinocchio_placement: Placement
) -> None:
    robot = load_robot(write(tmp_path, "mixed.urdf", MIXED))
    kinds = [robot.model.joints[robot.joint_id(n)].shortname() for n in robot.joint_names]
    assert kinds == [
        "JointModelPZ",
        "JointModelRevoluteUnaligned",
        "JointModelRevoluteUnaligned",
        "JointModelRUBX",
        "JointModelRX",
    ]
    arm = ArmKinematics(robot, dataset_joints=["lift", "tilted", "flipped", "spin"], ee_frame="tool")
    assert arm.describe()["held"] == {"offset": 0.5}  # 0 clipped to the limits [0.5, 1.0]
    q = random_within_limits(arm, 40, seed=8)
    assert_matches_pinocchio_with(arm, q, pinocchio_placement, held={"offset": 0.5})


def assert_matches_pinocchio_with(
    arm: ArmKinematics, q: NDArray[np.float64], placement: Placement, *, held: dict[str, float]
) -> None:
    positions, rotations = arm.positions(q), arm.rotations(q)
    for t in range(len(q)):
        values = {p.model: float(q[t, arm.dataset_joints.index(p.dataset)]) for p in arm.match.pairs} | held
        position, rotation = placement(arm.robot.model, values, arm.reference_frame, arm.ee_frame)
        np.testing.assert_allclose(positions[t], position, rtol=0, atol=EXACT)
        np.testing.assert_allclose(rotations[t], rotation, rtol=0, atol=EXACT)


def test_an_mjcf_model_with_a_site_as_end_effector(tmp_path: Path, pinocchio_placement: Placement) -> None:
    arm = ArmKinematics(write(tmp_path, "two.xml", MJCF), dataset_joints=["shoulder", "elbow"], ee_frame="tip")
    assert arm.robot.limits("shoulder") == pytest.approx((-np.pi / 2, np.pi / 2))  # MJCF ranges are degrees
    assert_matches_pinocchio(arm, random_within_limits(arm, 20, seed=9), pinocchio_placement)


# ------------------------------------------------------------------------------------------ errors
def test_frames_and_shapes_are_checked(tmp_path: Path) -> None:
    path = write(tmp_path, "planar.urdf", PLANAR)
    with pytest.raises(KinematicsError, match=r"robot 'planar' has no frame 'tipp' \(did you mean tip"):
        ArmKinematics(path, dataset_joints=["Rotation"], ee_frame="tipp")
    with pytest.raises(KinematicsError, match=r"no default end-effector frame \(name ee_frame"):
        ArmKinematics(path, dataset_joints=["Rotation"])
    with pytest.raises(KinematicsError, match=r"no default end-effector frame without the arm's side"):
        ArmKinematics("g1_29dof_with_hand_rev_1_0", dataset_joints=["kLeftElbow"])
    arm = ArmKinematics(path, dataset_joints=["Rotation", "Elbow"], ee_frame="tip")
    with pytest.raises(KinematicsError, match=r"shape \(4, 3\); this arm expects \(T, 2\) columns Rotation, Elbow"):
        arm.positions(np.zeros((4, 3)))
    assert arm.positions(np.zeros(2)).shape == (1, 3)
    with pytest.raises(KinematicsError, match=r"file '.*missing.urdf' does not exist"):
        load_robot(tmp_path / "missing.urdf")
    with pytest.raises(
        KinematicsError, match=r"no built-in robot description is called 'so102' \(did you mean so101, so100"
    ):
        load_robot("so102")


def test_a_joint_of_more_than_one_axis_in_the_chain_is_refused() -> None:
    model = pin.Model()
    ball = model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    hinge = model.addJoint(ball, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([0.1, 0, 0])), "hinge")
    model.addFrame(pin.Frame("base", 0, pin.SE3.Identity(), pin.FrameType.BODY))
    model.addFrame(pin.Frame("hand", hinge, pin.SE3.Identity(), pin.FrameType.BODY))
    robot = RobotModel(name="ball", path=Path("ball.urdf"), model=model)
    with pytest.raises(
        KinematicsError,
        match=r"joint 'ball' \(JointModelSpherical\) lies between .*\(choose a reference frame past it, nearer",
    ):
        ArmKinematics(robot, dataset_joints=["hinge"], ee_frame="hand", reference_frame="base")


# ------------------------------------------------------------------------------------------ quaternions
def test_quaternions_keep_their_sign_continuous_over_a_full_turn() -> None:
    angles = np.linspace(0, 2 * np.pi, 73)
    rotations = np.array([[[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]] for a in angles])
    quats = quaternions_from_rotations(rotations)
    np.testing.assert_allclose(quats[:, 2], np.sin(angles / 2), rtol=0, atol=EXACT)
    np.testing.assert_allclose(quats[:, 3], np.cos(angles / 2), rtol=0, atol=EXACT)  # w goes negative past π
    assert quats[-1, 3] == pytest.approx(-1.0)
    canonical = quaternions_from_rotations(rotations, continuous=False)
    assert (canonical[:, 3] >= 0).all()
    np.testing.assert_allclose(np.abs(canonical), np.abs(quats), rtol=0, atol=EXACT)


def test_long_episodes_go_through_in_chunks_with_continuous_quaternions(pinocchio_placement: Placement) -> None:
    arm = ArmKinematics("g1_29dof_with_hand_rev_1_0", dataset_joints=unitree_names("left"), side="left")
    t = np.linspace(0.0, 1.0, 10_001)[:, None]  # more frames than one chunk
    lo, hi = np.array([arm.robot.limits(p.model) for p in arm.match.pairs]).T
    q = lo + (hi - lo) * (0.5 + 0.45 * np.sin(2 * np.pi * (3 * t + np.arange(7) / 7)))
    positions, quaternions = arm.poses(q)
    assert (np.einsum("ij,ij->i", quaternions[1:], quaternions[:-1]) > 0).all() and quaternions[0, 3] >= 0
    np.testing.assert_array_equal(positions, arm.positions(q))
    rotations = arm.rotations(q)
    for frame in (0, 4095, 4096, 8191, 8192, 10_000):
        values = {p.model: float(q[frame, i]) for i, p in enumerate(arm.match.pairs)}
        position, rotation = pinocchio_placement(arm.robot.model, values, arm.reference_frame, arm.ee_frame)
        np.testing.assert_allclose(positions[frame], position, rtol=0, atol=EXACT)
        np.testing.assert_allclose(rotations[frame], rotation, rtol=0, atol=EXACT)
        np.testing.assert_allclose(rotation_of(quaternions[frame]), rotation, rtol=0, atol=EXACT)


# ------------------------------------------------------------------------------------------ property
G1_RIGHT = ArmKinematics("g1_29dof_with_hand_rev_1_0", dataset_joints=unitree_names("right"), side="right")
G1_LIMITS = [G1_RIGHT.robot.limits(p.model) for p in G1_RIGHT.match.pairs]


@settings(max_examples=60, deadline=None)
@given(st.tuples(*(st.floats(lo, hi, allow_nan=False) for lo, hi in G1_LIMITS)))
def test_positions_equal_pinocchio_for_any_configuration_within_limits(values: tuple[float, ...]) -> None:
    model = G1_RIGHT.robot.model
    q = pin.neutral(model)
    for p, value in zip(G1_RIGHT.match.pairs, values, strict=True):
        q[model.joints[model.getJointId(p.model)].idx_q] = value
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    expected = data.oMf[model.getFrameId("torso_link")].actInv(data.oMf[model.getFrameId("right_hand_palm_link")])
    positions, quaternions = G1_RIGHT.poses(np.array([values]))
    np.testing.assert_allclose(positions[0], expected.translation, rtol=0, atol=EXACT)
    np.testing.assert_allclose(rotation_of(quaternions[0]), expected.rotation, rtol=0, atol=EXACT)
