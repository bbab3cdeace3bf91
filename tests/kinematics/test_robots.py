"""Built-in robot descriptions and LeRobot ``robot_type`` matching."""

from __future__ import annotations

from importlib import metadata

import pytest

from phaselabel.errors import MissingExtraError
from phaselabel.kinematics import KinematicsError, builtin_robots, find_robot, match_robot_type
from phaselabel.kinematics import robots as robots_module
from phaselabel.kinematics.robots import ALIASES, ARM_DEFAULTS

try:
    metadata.distribution("example-robot-data")
    HAVE_ROBOTS = True
except metadata.PackageNotFoundError:
    HAVE_ROBOTS = False
needs_robots = pytest.mark.skipif(not HAVE_ROBOTS, reason="the kinematics extra (example-robot-data) is not installed")


@pytest.mark.parametrize(
    ("robot_type", "robot"),
    [
        ("so101_follower", "so101"),
        ("so101", "so101"),
        ("so100", "so100"),
        ("so100_follower", "so100"),
        ("SO-100", "so100"),
        ("bi_so100_follower", "so100"),
        ("Unitree_G1_Inspire", "g1_29dof_with_hand_rev_1_0"),
        ("Unitree_G1_Dex3", "g1_29dof_with_hand_rev_1_0"),
        ("tiago_dual", "tiago_dual"),
        ("franka_panda", "panda"),
        ("ur5", "ur5_robot"),
        ("xarm7", "xarm7"),
    ],
)
def test_robot_types_that_name_one_description(robot_type: str, robot: str) -> None:
    match = match_robot_type(robot_type)
    assert match.robot == robot
    assert match.reason.startswith(f"robot_type {robot_type!r} is ") and match.reason.endswith(
        f"built-in description {robot!r}"
    )


def test_the_g1_with_inspire_hands_says_the_hands_are_not_modelled() -> None:
    assert match_robot_type("Unitree_G1_Inspire").reason == (
        "robot_type 'Unitree_G1_Inspire' is Unitree G1 with hands; FK uses the arms: "
        "built-in description 'g1_29dof_with_hand_rev_1_0'"
    )


@pytest.mark.parametrize(
    ("robot_type", "reason", "candidates"),
    [
        ("aloha", "robot_type 'aloha': no ViperX/WidowX description is built in", ()),
        ("bi_aloha", "robot_type 'bi_aloha': no ViperX/WidowX description is built in", ()),
        ("koch", "robot_type 'koch': no Koch arm description is built in", ()),
        ("koch_follower", "robot_type 'koch_follower': no Koch arm description is built in", ()),
        ("Unitree_H1_Dex3", "robot_type 'Unitree_H1_Dex3': no Unitree H1 description is built in", ()),
        (
            "Unitree_G1",
            "robot_type 'Unitree_G1' could be any of g1_29dof_rev_1_0, g1_29dof_with_hand_rev_1_0; "
            "name one as the mapping's robot",
            ("g1_29dof_rev_1_0", "g1_29dof_with_hand_rev_1_0"),
        ),
        (
            "tiago",
            "robot_type 'tiago' could be any of tiago, tiago_dual, tiago_no_hand, tiago_pro; "
            "name one as the mapping's robot",
            ("tiago", "tiago_dual", "tiago_no_hand", "tiago_pro"),
        ),
        ("franka", "robot_type 'franka' matches no built-in description", ()),
        ("", "the dataset gives no robot_type", ()),
        (
            "so100_so101",
            "robot_type 'so100_so101' fits several rules: SO-101 arm; SO-100 arm",
            ("so100", "so101"),
        ),
    ],
)
def test_robot_types_that_are_ambiguous_or_unknown_match_nothing(
    robot_type: str, reason: str, candidates: tuple[str, ...]
) -> None:
    match = match_robot_type(robot_type)
    assert (match.robot, match.reason, match.candidates) == (None, reason, candidates)


@needs_robots
def test_the_built_in_descriptions_include_the_robots_we_name() -> None:
    names = {d.name for d in builtin_robots()}
    assert {"g1_29dof_with_hand_rev_1_0", "g1_29dof_rev_1_0", "so100", "so101", "tiago_dual", "pr2", "baxter"} <= names
    assert {"talos_reduced", "ur5_robot", "panda", "xarm7", "z1"} <= names
    # every rule's and every default's description exists, and aliases do not hide a description
    assert {r for _, r, _ in robots_module._RULES if r is not None} <= names
    assert set(ARM_DEFAULTS) <= names and set(ALIASES.values()) <= names
    assert not set(ALIASES) & names
    g1 = find_robot("G1_with_hands")
    assert g1.name == "g1_29dof_with_hand_rev_1_0" and g1.aliases == ("g1_with_hands",)
    assert g1.path.name == "g1_29dof_with_hand_rev_1_0.urdf" and g1.path.is_file()
    assert g1.path.parent.parent.name == "g1_description"
    assert (g1.package_dirs[0] / "example-robot-data" / "robots" / "g1_description").is_dir()
    assert g1.defaults is not None and g1.defaults.left_ee_frame == "left_hand_palm_link"
    assert find_robot("so101").defaults == ARM_DEFAULTS["so101"] and ARM_DEFAULTS["so101"].one_arm
    # two URDFs called anymal.urdf: each is named by its folder
    assert find_robot("anymal").name == "anymal_b_simple_description/anymal"


@needs_robots
def test_an_unknown_name_lists_close_ones() -> None:
    with pytest.raises(
        KinematicsError, match=r"no built-in robot description is called 'tiago_duel' \(did you mean tiago_dual"
    ):
        find_robot("tiago_duel")


def test_a_missing_extra_says_which_install_fixes_it(monkeypatch: pytest.MonkeyPatch) -> None:
    def missing(name: str) -> None:
        raise metadata.PackageNotFoundError(name)

    robots_module._descriptions.cache_clear()
    monkeypatch.setattr(metadata, "files", missing)  # the module robots.py reads the installed files through
    try:
        with pytest.raises(MissingExtraError, match=r"'example-robot-data' is not installed.*phaselabel\[kinematics\]"):
            builtin_robots()
    finally:
        robots_module._descriptions.cache_clear()
