"""End-effector poses of a dataset's arms from their joints: the entry the dataset readers call (design §2.6).

::

    spec = KinematicsSpec(robot="g1_29dof_with_hand_rev_1_0")
    poses = ee_from_joints(spec, {"left": (left_names, left_q), "right": (right_names, right_q)})
    episode = Episode.build(..., **poses.episode_fields())   # left_ee, left_ee_quat, right_ee, right_ee_quat

For many episodes of one dataset, :func:`build_arms` once and :func:`poses_from_arms` per episode.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TypedDict

from numpy.typing import ArrayLike

from phaselabel._shared.arrays import FloatArray
from phaselabel.episode import Arm
from phaselabel.kinematics.fk import ArmKinematics
from phaselabel.kinematics.model import load_robot
from phaselabel.kinematics.spec import KinematicsSpec

__all__ = ["ArmPoses", "EndEffectorFields", "EndEffectorPoses", "build_arms", "ee_from_joints", "poses_from_arms"]


@dataclass(frozen=True)
class ArmPoses:
    """One arm's end-effector poses.

    Attributes:
        positions: (T, 3) m, in the arm's reference frame.
        quaternions: (T, 4) x, y, z, w, sign-continuous.
        provenance: the model, frames and joint pairs that produced them (:meth:`ArmKinematics.describe`).
    """

    positions: FloatArray
    quaternions: FloatArray
    provenance: dict[str, object]


class EndEffectorFields(TypedDict, total=False):
    """The :class:`~phaselabel.episode.Episode` fields forward kinematics fills (``Episode.build(**fields)``)."""

    left_ee: FloatArray
    left_ee_quat: FloatArray
    right_ee: FloatArray
    right_ee_quat: FloatArray


@dataclass(frozen=True)
class EndEffectorPoses:
    """Forward-kinematics poses per arm.

    Attributes:
        arms: arm -> its poses, for the arms that had joints.
    """

    arms: dict[Arm, ArmPoses]

    def episode_fields(self) -> EndEffectorFields:
        """The Episode fields these poses fill: ``{arm}_ee`` and ``{arm}_ee_quat`` per arm."""
        out = EndEffectorFields()
        if "left" in self.arms:
            out["left_ee"], out["left_ee_quat"] = self.arms["left"].positions, self.arms["left"].quaternions
        if "right" in self.arms:
            out["right_ee"], out["right_ee_quat"] = self.arms["right"].positions, self.arms["right"].quaternions
        return out


def build_arms(spec: KinematicsSpec, joint_names: Mapping[Arm, Sequence[str]]) -> dict[Arm, ArmKinematics]:
    """Load the robot once and set up each arm's kinematics.

    Args:
        spec: the robot, frames and correspondence.
        joint_names: arm -> the dataset's names of that arm's joint columns.

    Raises:
        KinematicsError: unknown robot or frame; JointMatchError: names that cannot be matched.
        MissingExtraError: the ``kinematics`` extra is not installed.
    """
    robot = load_robot(spec.robot)
    arms: dict[Arm, ArmKinematics] = {}
    for arm, names in joint_names.items():
        arm_spec = spec.left if arm == "left" else spec.right
        arms[arm] = ArmKinematics(
            robot,
            dataset_joints=names,
            ee_frame=arm_spec.ee_frame,
            reference_frame=arm_spec.reference_frame or spec.reference_frame,
            side=arm,
            joints=arm_spec.joints,
            match_names=arm_spec.match_names,
            config=spec.config,
        )
    return arms


def poses_from_arms(arms: Mapping[Arm, ArmKinematics], q: Mapping[Arm, ArrayLike]) -> EndEffectorPoses:
    """Each arm's poses from its (T, k) joint positions (rad, the dataset's column order).

    Raises:
        JointUnitsError, JointLimitError: values outside the model's limits (degrees given as radians).
        KeyError: an arm in ``q`` that ``arms`` has not.
    """
    out: dict[Arm, ArmPoses] = {}
    for arm, values in q.items():
        kinematics = arms[arm]
        positions, quaternions = kinematics.poses(values)
        out[arm] = ArmPoses(positions, quaternions, kinematics.describe())
    return EndEffectorPoses(out)


def ee_from_joints(spec: KinematicsSpec, joints: Mapping[Arm, tuple[Sequence[str], ArrayLike]]) -> EndEffectorPoses:
    """End-effector poses of each arm from its joints, through the robot description ``spec`` names.

    Args:
        spec: the robot, frames and correspondence.
        joints: arm -> (the dataset's joint names, (T, k) joint positions in rad in that order).

    Returns:
        Per arm: positions (T, 3) m and quaternions (T, 4) in the reference frame, and their provenance.

    Raises:
        KinematicsError: unknown robot or frame; JointMatchError: names that cannot be matched;
        JointUnitsError / JointLimitError: values outside the model's limits. MissingExtraError: no extra.
    """
    arms = build_arms(spec, {arm: names for arm, (names, _) in joints.items()})
    return poses_from_arms(arms, {arm: values for arm, (_, values) in joints.items()})
