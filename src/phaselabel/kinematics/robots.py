"""Built-in robot descriptions: the URDFs the ``example-robot-data`` package ships (design §2.6).

The package (``pip install 'phaselabel[kinematics]'``) installs its URDFs as data files under
``share/example-robot-data/robots/<folder>/{urdf,robots}/<name>.urdf``; they are found through the
package's installed-file record, so nothing of it is imported. A description is named by its URDF's
file stem (``g1_29dof_with_hand_rev_1_0``, ``so101``, ``tiago_dual``) or by the short name the package's
own loaders use (``g1_with_hands``, ``ur5``, ``talos``); see :data:`ALIASES`.

:data:`ARM_DEFAULTS` gives, for the descriptions whose arms we know, the end-effector frame of each arm
and the reference frame the arms are expressed in: the robot's own torso or base link, so that base
motion (and, for humanoids and TIAGo, torso motion, which design §2.2 handles on its own) does not move
the hands. :func:`match_robot_type` maps a LeRobot ``robot_type`` to a description only when that is
unambiguous, and always says why.
"""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass
from functools import cache
from importlib import metadata
from pathlib import Path

from phaselabel.errors import MissingExtraError
from phaselabel.kinematics.errors import KinematicsError

__all__ = [
    "ALIASES",
    "ARM_DEFAULTS",
    "ArmDefaults",
    "RobotDescription",
    "RobotTypeMatch",
    "builtin_robots",
    "find_robot",
    "match_robot_type",
]

_DISTRIBUTION = "example-robot-data"
_ROBOTS_DIR = "share/example-robot-data/robots/"

ALIASES: dict[str, str] = {
    # the short names of example-robot-data's own loaders -> the URDF's file stem
    "g1": "g1_29dof_rev_1_0",
    "g1_with_hands": "g1_29dof_with_hand_rev_1_0",
    "talos": "talos_reduced",
    "talos_full": "talos_full_v2",
    "talos_arm": "talos_left_arm",
    "ur5": "ur5_robot",
    "ur10": "ur10_robot",
    "ur3_limited": "ur3_joint_limited_robot",
    "ur5_limited": "ur5_joint_limited_robot",
    "ur10_limited": "ur10_joint_limited_robot",
    "anymal": "anymal_b_simple_description/anymal",
    "anymal_c": "anymal_c_simple_description/anymal",
    "hector": "quadrotor_base",
}
"""Loader short name -> description name (a file stem, or ``folder/stem`` where stems repeat)."""


@dataclass(frozen=True)
class ArmDefaults:
    """Where a description's arms start and end.

    Attributes:
        reference_frame: the frame poses are expressed in (a link of the robot's torso or base).
        left_ee_frame, right_ee_frame: the end-effector frame of each arm; a one-arm robot has the same
            frame on both sides (a bimanual rig of two such arms uses the model once per arm).
    """

    reference_frame: str
    left_ee_frame: str
    right_ee_frame: str

    @property
    def one_arm(self) -> bool:
        """Whether the description is a single arm (used for either side)."""
        return self.left_ee_frame == self.right_ee_frame


def _one_arm(reference: str, ee: str) -> ArmDefaults:
    return ArmDefaults(reference_frame=reference, left_ee_frame=ee, right_ee_frame=ee)


ARM_DEFAULTS: dict[str, ArmDefaults] = {
    # humanoids: the torso link (the waist joints sit between pelvis and torso)
    "g1_29dof_with_hand_rev_1_0": ArmDefaults(
        reference_frame="torso_link", left_ee_frame="left_hand_palm_link", right_ee_frame="right_hand_palm_link"
    ),
    "g1_29dof_rev_1_0": ArmDefaults(
        reference_frame="torso_link", left_ee_frame="left_rubber_hand", right_ee_frame="right_rubber_hand"
    ),
    "talos_reduced": ArmDefaults(
        reference_frame="torso_2_link", left_ee_frame="gripper_left_base_link", right_ee_frame="gripper_right_base_link"
    ),
    # mobile manipulators: the link the arms are mounted on (above the torso lift)
    "tiago_dual": ArmDefaults(
        reference_frame="torso_lift_link", left_ee_frame="arm_left_tool_link", right_ee_frame="arm_right_tool_link"
    ),
    "tiago_pro": ArmDefaults(
        reference_frame="torso_lift_link", left_ee_frame="arm_left_tool_link", right_ee_frame="arm_right_tool_link"
    ),
    "pr2": ArmDefaults(
        reference_frame="torso_lift_link", left_ee_frame="l_gripper_tool_frame", right_ee_frame="r_gripper_tool_frame"
    ),
    "baxter": ArmDefaults(reference_frame="torso", left_ee_frame="left_gripper", right_ee_frame="right_gripper"),
    # single arms: their own base link
    "so100": _one_arm("base", "gripper"),
    "so101": _one_arm("base_link", "gripper_frame_link"),
    "panda": _one_arm("panda_link0", "panda_hand"),
    "ur3_robot": _one_arm("base_link", "tool0"),
    "ur5_robot": _one_arm("base_link", "tool0"),
    "ur10_robot": _one_arm("base_link", "tool0"),
    "xarm7": _one_arm("link_base", "link_eef"),
    "z1": _one_arm("link00", "gripperStator"),
}
"""Description name -> reference and end-effector frames (others need them named in the mapping)."""


@dataclass(frozen=True)
class RobotDescription:
    """One robot description file.

    Attributes:
        name: the description's name (the URDF's file stem, ``folder/stem`` where stems repeat).
        path: the URDF file.
        package_dirs: folders that ``package://`` mesh URIs resolve against (meshes are not needed for FK).
        aliases: other names it is found by.
        defaults: its arms' frames, where known.
    """

    name: str
    path: Path
    package_dirs: tuple[Path, ...]
    aliases: tuple[str, ...] = ()
    defaults: ArmDefaults | None = None


@cache
def _descriptions() -> tuple[RobotDescription, ...]:
    try:
        files = metadata.files(_DISTRIBUTION)
    except metadata.PackageNotFoundError:
        raise MissingExtraError(_DISTRIBUTION, "kinematics") from None
    urdfs = sorted(
        (Path(str(f.locate())) for f in files or () if _ROBOTS_DIR in f.as_posix() and f.name.endswith(".urdf")),
        key=lambda p: p.as_posix(),
    )
    stems: dict[str, int] = {}
    for path in urdfs:
        stems[path.stem] = stems.get(path.stem, 0) + 1
    out = []
    for path in urdfs:
        folder = next(p for p in path.parents if p.parent.name == "robots")
        name = path.stem if stems[path.stem] == 1 else f"{folder.name}/{path.stem}"
        aliases = tuple(sorted(a for a, target in ALIASES.items() if target == name and a != name))
        share = folder.parent.parent.parent  # .../share, which holds example-robot-data/robots/...
        out.append(RobotDescription(name, path, (share,), aliases, ARM_DEFAULTS.get(name)))
    if not out:
        raise KinematicsError(
            f"the installed {_DISTRIBUTION} package lists no URDF under {_ROBOTS_DIR}",
            fix=f"reinstall it: pip install --force-reinstall {_DISTRIBUTION}",
        )
    return tuple(out)


def builtin_robots() -> tuple[RobotDescription, ...]:
    """Every robot description ``example-robot-data`` ships, sorted by name.

    Raises:
        MissingExtraError: ``example-robot-data`` is not installed.
    """
    return tuple(sorted(_descriptions(), key=lambda d: d.name))


def find_robot(name: str) -> RobotDescription:
    """The built-in description called ``name`` (a description name or an alias, case-insensitive).

    Raises:
        KinematicsError: no description has that name (the message lists close names).
        MissingExtraError: ``example-robot-data`` is not installed.
    """
    by_name = {d.name.lower(): d for d in _descriptions()}
    key = name.strip().lower()
    key = ALIASES.get(key, key).lower()
    if key in by_name:
        return by_name[key]
    names = sorted({*by_name, *ALIASES})
    close = difflib.get_close_matches(name.lower(), names, n=4, cutoff=0.5)
    raise KinematicsError(
        f"no built-in robot description is called {name!r}",
        fix=(f"did you mean {', '.join(close)}? " if close else "")
        + "phaselabel.kinematics.builtin_robots() lists them; or give a URDF path",
    )


# ------------------------------------------------------------------------------------------- robot_type
@dataclass(frozen=True)
class RobotTypeMatch:
    """What a dataset's ``robot_type`` says about its robot description.

    Attributes:
        robot_type: the string as the dataset wrote it.
        robot: the description it maps to, or ``None`` when none does unambiguously.
        reason: why (printable): the rule that matched, the candidates, or that no description is known.
        candidates: the descriptions an ambiguous ``robot_type`` could mean.
    """

    robot_type: str
    robot: str | None
    reason: str
    candidates: tuple[str, ...] = ()


_RULES: tuple[tuple[str, str | None, str], ...] = (
    # (pattern on the normalised robot_type, description or None, why)
    (r"(^|_)so_?101(_|$)", "so101", "SO-101 arm"),
    (r"(^|_)so_?100(_|$)", "so100", "SO-100 arm"),
    (r"(^|_)g1(_|$).*(inspire|dex_?3|hand)", "g1_29dof_with_hand_rev_1_0", "Unitree G1 with hands; FK uses the arms"),
    (r"(^|_)(aloha|viper_?x|vx_?300s?|widow_?x|wx_?250s?)(_|$)", None, "no ViperX/WidowX description is built in"),
    (r"(^|_)koch(_|$)", None, "no Koch arm description is built in"),
    (r"(^|_)h1(_|$)", None, "no Unitree H1 description is built in"),
    (r"(^|_)(tiago_?dual|tiago_?\+\+)(_|$)", "tiago_dual", "PAL TIAGo dual-arm"),
    (r"(^|_)tiago_?pro(_|$)", "tiago_pro", "PAL TIAGo Pro"),
    (r"(^|_)pr_?2(_|$)", "pr2", "Willow Garage PR2"),
    (r"(^|_)baxter(_|$)", "baxter", "Rethink Baxter"),
    (r"(^|_)(franka_)?panda(_|$)", "panda", "Franka Emika Panda"),
    (r"(^|_)ur_?5(_|$)", "ur5_robot", "Universal Robots UR5 (not the e-series)"),
    (r"(^|_)ur_?3(_|$)", "ur3_robot", "Universal Robots UR3 (not the e-series)"),
    (r"(^|_)ur_?10(_|$)", "ur10_robot", "Universal Robots UR10 (not the e-series)"),
    (r"(^|_)x_?arm_?7(_|$)", "xarm7", "UFactory xArm7"),
    (r"(^|_)z_?1(_|$)", "z1", "Unitree Z1 arm"),
)
# robot_types that name a family with several built-in descriptions of different arms or hands
_FAMILIES: tuple[tuple[str, tuple[str, ...]], ...] = (
    (r"(^|_)g1(_|$)", ("g1_29dof_rev_1_0", "g1_29dof_with_hand_rev_1_0")),
    (r"(^|_)tiago(_|$)", ("tiago", "tiago_dual", "tiago_no_hand", "tiago_pro")),
    (r"(^|_)talos(_|$)", ("talos_reduced", "talos_full_v2", "talos_left_arm")),
)


def _normalised(robot_type: str) -> str:
    spaced = re.sub(r"([a-z])([A-Z])", r"\1_\2", robot_type.strip())
    return "_".join(w for w in re.split(r"[^a-z0-9+]+", spaced.lower()) if w)


def match_robot_type(robot_type: str) -> RobotTypeMatch:
    """Map a LeRobot ``robot_type`` (``info.json``) to a built-in description, only when unambiguous.

    Works without the ``kinematics`` extra (it only compares names). Examples: ``so101_follower`` ->
    ``so101``; ``bi_so100_follower`` -> ``so100`` (one model per arm); ``Unitree_G1_Inspire`` ->
    ``g1_29dof_with_hand_rev_1_0`` (the arms; its hands are Dex3, not Inspire, and FK does not use
    them); ``Unitree_G1`` -> none (with or without hands?); ``aloha``, ``koch`` -> none (no description).

    Args:
        robot_type: the dataset's ``robot_type``.

    Returns:
        The match, or ``robot=None``, with the reason either way.
    """
    key = _normalised(robot_type)
    if not key:
        return RobotTypeMatch(robot_type, None, "the dataset gives no robot_type")
    hits = [(robot, why) for pattern, robot, why in _RULES if re.search(pattern, key)]
    if len(hits) > 1:
        names = tuple(sorted({r for r, _ in hits if r is not None}))
        return RobotTypeMatch(
            robot_type, None, f"robot_type {robot_type!r} fits several rules: {'; '.join(w for _, w in hits)}", names
        )
    if hits:
        robot, why = hits[0]
        if robot is None:
            return RobotTypeMatch(robot_type, None, f"robot_type {robot_type!r}: {why}")
        return RobotTypeMatch(robot_type, robot, f"robot_type {robot_type!r} is {why}: built-in description {robot!r}")
    for pattern, names in _FAMILIES:
        if re.search(pattern, key):
            return RobotTypeMatch(
                robot_type,
                None,
                f"robot_type {robot_type!r} could be any of {', '.join(names)}; name one as the mapping's robot",
                names,
            )
    return RobotTypeMatch(robot_type, None, f"robot_type {robot_type!r} matches no built-in description")
