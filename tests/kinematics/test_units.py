"""Joint values against the model's limits: degrees declared as radians, and small excursions."""

from __future__ import annotations

import numpy as np
import pytest

from phaselabel.errors import ConfigError
from phaselabel.kinematics import JointLimitError, JointUnitsError, KinematicsConfig, check_joint_limits

NAMES = ["shoulder", "elbow", "slide"]
LOWER = [-1.5, 0.0, 0.0]
UPPER = [1.5, 2.5, 0.3]
PRISMATIC = [False, False, True]


def test_values_within_the_limits_or_a_tolerance_past_them_pass() -> None:
    q = np.array([[-1.5, 0.0, 0.0], [1.55, 2.55, 0.33], [np.nan, 1.0, 0.1]])
    check_joint_limits(q, NAMES, LOWER, UPPER, tolerance=0.1, prismatic=PRISMATIC)
    check_joint_limits(np.zeros((0, 3)), NAMES, LOWER, UPPER, tolerance=0.0)
    check_joint_limits([[5.0]], ["free"], [-1e308], [1e308], tolerance=0.0)  # unbounded (continuous) joint


def test_degrees_declared_as_radians_name_the_joint_the_values_and_the_fix() -> None:
    q = np.array([[-40.0, 10.0, 0.1], [60.0, 120.0, 0.2]])
    with pytest.raises(JointUnitsError) as info:
        check_joint_limits(q, NAMES, LOWER, UPPER, tolerance=0.1, prismatic=PRISMATIC)
    assert str(info.value) == (
        "joint values look like degrees declared as radians: "
        "'shoulder' values -40 … 60 rad, limits -1.5 … 1.5 rad (as degrees -0.6981 … 1.047 rad); "
        "'elbow' values 10 … 120 rad, limits 0 … 2.5 rad (as degrees 0.1745 … 2.094 rad) "
        '(set unit = "deg" on the stream that holds these joints, e.g. [left_arm_q] unit = "deg")'
    )
    assert isinstance(info.value, ConfigError)


def test_an_excursion_degrees_do_not_explain_is_a_limit_error() -> None:
    # 0.4 rad past the shoulder's limit: converted it would fit, but degrees would overshoot grossly
    with pytest.raises(
        JointLimitError, match=r"leave the model's limits by more than 0.1: 'shoulder' values 0 … 1.9 rad"
    ) as info:
        check_joint_limits([[0.0, 1.0, 0.0], [1.9, 1.0, 0.0]], NAMES, LOWER, UPPER, tolerance=0.1)
    assert not isinstance(info.value, JointUnitsError)
    assert "check the joint correspondence, the joints' zero and sign" in str(info.value)
    # a prismatic joint is never judged for degrees
    with pytest.raises(JointLimitError, match=r"'slide' values 0 … 30 m, limits 0 … 0.3 m"):
        check_joint_limits([[0.0, 1.0, 0.0], [0.0, 1.0, 30.0]], NAMES, LOWER, UPPER, tolerance=0.1, prismatic=PRISMATIC)
    # far beyond the limits even as degrees
    with pytest.raises(JointLimitError, match=r"'elbow' values 1000 … 1000 rad"):
        check_joint_limits([[0.0, 1000.0, 0.0]], NAMES, LOWER, UPPER, tolerance=0.1)


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match=r"2 columns, 3 names"):
        check_joint_limits(np.zeros((4, 2)), NAMES, LOWER, UPPER, tolerance=0.1)
    with pytest.raises(ValueError, match=r"tolerance must be finite and >= 0, got -1"):
        check_joint_limits(np.zeros((4, 3)), NAMES, LOWER, UPPER, tolerance=-1)
    with pytest.raises(ConfigError, match=r"limit_tolerance_rad must be finite and >= 0, got nan"):
        KinematicsConfig(limit_tolerance_rad=float("nan"))


def test_an_arm_fed_degrees_raises_with_the_dataset_and_model_names() -> None:
    pytest.importorskip("pinocchio", reason="the kinematics extra is not installed")
    from phaselabel.kinematics import ArmKinematics

    names = ["kLeftShoulderPitch", "kLeftElbow"]
    arm = ArmKinematics("g1_29dof_with_hand_rev_1_0", dataset_joints=names, side="left")
    degrees = np.array([[-30.0, 10.0], [45.0, 90.0]])
    with pytest.raises(
        JointUnitsError, match=r"'kLeftShoulderPitch \(left_shoulder_pitch_joint\)' values -30 … 45 rad"
    ):
        arm.positions(degrees)
    assert arm.positions(np.radians(degrees)).shape == (2, 3)
    unchecked = ArmKinematics(
        "g1_29dof_with_hand_rev_1_0", dataset_joints=names, side="left", config=KinematicsConfig(check_limits=False)
    )
    assert np.isfinite(unchecked.positions(degrees)).all()
