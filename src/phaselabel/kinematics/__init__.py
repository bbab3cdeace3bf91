"""Forward kinematics: end-effector poses of joint-only arms from a robot description (design §2.6).

Needs the ``kinematics`` extra (``pip install 'phaselabel[kinematics]'``: pinocchio and the URDFs of
``example-robot-data``) to load a model; importing this package does not import pinocchio, and name
matching (:func:`match_joints`, :func:`match_robot_type`) works without it.

- :mod:`~phaselabel.kinematics.robots`: built-in descriptions, their default frames, ``robot_type`` matching;
- :mod:`~phaselabel.kinematics.names`: dataset joint names to model joint names;
- :mod:`~phaselabel.kinematics.units`: joint values against the model's limits (degrees given as radians);
- :mod:`~phaselabel.kinematics.model`: loading a model (kinematic tree only);
- :mod:`~phaselabel.kinematics.fk`: :class:`ArmKinematics`, vectorised FK of one arm;
- :mod:`~phaselabel.kinematics.pipeline`: :func:`ee_from_joints`, the entry for dataset readers.
"""

from __future__ import annotations

from phaselabel.kinematics.errors import JointLimitError, JointMatchError, JointUnitsError, KinematicsError
from phaselabel.kinematics.fk import ArmKinematics, quaternions_from_rotations
from phaselabel.kinematics.model import RobotModel, load_robot
from phaselabel.kinematics.names import JointMatch, JointPair, match_joints, name_words
from phaselabel.kinematics.pipeline import (
    ArmPoses,
    EndEffectorFields,
    EndEffectorPoses,
    build_arms,
    ee_from_joints,
    poses_from_arms,
)
from phaselabel.kinematics.robots import (
    ArmDefaults,
    RobotDescription,
    RobotTypeMatch,
    builtin_robots,
    find_robot,
    match_robot_type,
)
from phaselabel.kinematics.spec import ArmSpec, KinematicsConfig, KinematicsSpec
from phaselabel.kinematics.units import check_joint_limits

__all__ = [
    "ArmDefaults",
    "ArmKinematics",
    "ArmPoses",
    "ArmSpec",
    "EndEffectorFields",
    "EndEffectorPoses",
    "JointLimitError",
    "JointMatch",
    "JointMatchError",
    "JointPair",
    "JointUnitsError",
    "KinematicsConfig",
    "KinematicsError",
    "KinematicsSpec",
    "RobotDescription",
    "RobotModel",
    "RobotTypeMatch",
    "build_arms",
    "builtin_robots",
    "check_joint_limits",
    "ee_from_joints",
    "find_robot",
    "load_robot",
    "match_joints",
    "match_robot_type",
    "name_words",
    "poses_from_arms",
    "quaternions_from_rotations",
]
