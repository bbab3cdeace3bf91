"""What a mapping says about forward kinematics: the robot, the frames, the joint correspondence (design §2.6).

These records carry no pinocchio object, so a mapping can be parsed and validated without the
``kinematics`` extra. Proposed mapping keys (one table each)::

    [kinematics]
    robot = "g1_29dof_with_hand_rev_1_0"      # built-in name or alias, or a URDF/MJCF path
    reference_frame = "torso_link"            # optional: the robot's default, else its root link
    limit_tolerance_rad = 0.1                 # optional

    [kinematics.left]
    ee_frame = "left_hand_palm_link"          # optional for robots with defaults
    joints = { kLeftElbow = "left_elbow_joint" }   # optional: the rest is matched by name
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

from phaselabel.errors import ConfigError

__all__ = ["ArmSpec", "KinematicsConfig", "KinematicsSpec"]


@dataclass(frozen=True, kw_only=True)
class KinematicsConfig:
    """Checks applied to the joint values fed to forward kinematics.

    Attributes:
        check_limits: compare the values with the model's joint limits before computing poses.
        limit_tolerance_rad: allowed excursion past a joint limit, rad (m for a prismatic joint); values
            past it are an error, and a units error where degrees explain them.
    """

    check_limits: bool = True
    limit_tolerance_rad: float = 0.1

    def __post_init__(self) -> None:
        if not math.isfinite(self.limit_tolerance_rad) or self.limit_tolerance_rad < 0:
            raise ConfigError(f"limit_tolerance_rad must be finite and >= 0, got {self.limit_tolerance_rad!r}")


@dataclass(frozen=True, kw_only=True)
class ArmSpec:
    """One arm's frames and joint correspondence.

    Attributes:
        ee_frame: the end-effector frame (a link or fixed-joint name); ``None``: the robot's default.
        reference_frame: the frame its poses are expressed in, overriding the robot-wide one (a bimanual rig
            of two one-arm models: each arm's own base); ``None``: the robot-wide one.
        joints: dataset joint name -> model joint name, for the pairs named explicitly.
        match_names: match the dataset joints not in ``joints`` by normalised names
            (:func:`~phaselabel.kinematics.match_joints`).
    """

    ee_frame: str | None = None
    reference_frame: str | None = None
    joints: Mapping[str, str] = field(default_factory=dict)
    match_names: bool = True

    def __post_init__(self) -> None:
        for what, value in (("ee_frame", self.ee_frame), ("reference_frame", self.reference_frame)):
            if value is not None and not value.strip():
                raise ConfigError(f"ArmSpec.{what} must be a frame name or None, got {value!r}")
        object.__setattr__(self, "joints", MappingProxyType(dict(self.joints)))


@dataclass(frozen=True, kw_only=True)
class KinematicsSpec:
    """Forward kinematics of a dataset's arms.

    Attributes:
        robot: a built-in description's name or alias, or the path of a URDF (MJCF: ``.xml``) file.
        reference_frame: the frame every arm's poses are expressed in (the robot's torso or base link);
            ``None``: the built-in robot's default, else the model's root link.
        left, right: per-arm frames and correspondence; an arm with joints but no spec uses ``ArmSpec()``.
        config: the checks on joint values.
    """

    robot: str | Path
    reference_frame: str | None = None
    left: ArmSpec = field(default_factory=ArmSpec)
    right: ArmSpec = field(default_factory=ArmSpec)
    config: KinematicsConfig = field(default_factory=KinematicsConfig)

    def __post_init__(self) -> None:
        if not str(self.robot).strip():
            raise ConfigError(f"KinematicsSpec.robot must name a robot description, got {self.robot!r}")
        if self.reference_frame is not None and not self.reference_frame.strip():
            raise ConfigError(
                f"KinematicsSpec.reference_frame must be a frame name or None, got {self.reference_frame!r}"
            )
