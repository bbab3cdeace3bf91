"""Component names as LeRobot datasets write them: the words, side and body part of each value (design §6).

LeRobot's ``meta/info.json`` gives each vector feature ``names`` in one of several forms: a flat
list (SO-100/101, ALOHA), a list of lists (Unitree writes ``[["kLeftShoulderPitch", ...]]``), a
dict of lists (``{"motors": [...]}``, or one list per part), or nothing (``null`` or absent).
:func:`feature_names` reads them all.

A name is split into lower-case words: punctuation and underscores separate words, so do
camelCase humps and letter-digit boundaries, and Unitree's ``k`` enum prefix is dropped
(``kLeftHandThumbBend`` → ``left hand thumb bend``, ``left_hand.joint_3.pos`` → ``left hand joint 3
pos``). From the words come a :data:`Side` (``left``/``l``, ``right``/``r``) and a :data:`Part`:

=========== ============================================================================
part        words (first match wins, in this order)
=========== ============================================================================
``rate``    vel, velocity, effort, torque, current, force, acc, speed — not positions
``gripper`` gripper, grip, claw, jaw; a ``finger`` without ``hand``
``hand``    hand, palm, pinky, little, ring, middle, index, thumb (finger joints of a dexterous hand)
``leg``     leg, hip, knee, ankle, foot, toe
``head``    head, neck
``base``    base, chassis, odom, wheel, mobile
``quat``    qx, qy, qz, qw, quat, quaternion
``torso``   torso, trunk, spine, chest, pelvis; ``waist`` **without** a side (Unitree ``kWaistYaw``)
``ee``      ee, eef, tcp, end effector; a lone ``x``/``y``/``z`` coordinate
``arm``     joint, shoulder, elbow, wrist, forearm, arm, pan, lift, flex, roll, yaw, pitch, qpos,
            motor, a **sided** ``waist`` (ALOHA's ``left_waist`` is the arm's base rotation); any
            name ending in ``.pos``
``other``   anything else (cameras, lidar, unknown names)
=========== ============================================================================

Legs, head and fingers are therefore never arm joints. A feature's own key (``observation.state.left_hand``)
and, for a dict of lists, the dict key of each list give the side and part where a name does not
(``joint_1`` inside ``left_hand`` is a finger joint of the left hand).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

__all__ = ["PARTS", "Component", "Part", "Side", "components", "feature_names", "part_of", "side_of", "words"]

Side = Literal["left", "right"]
Part = Literal["rate", "gripper", "hand", "leg", "head", "base", "quat", "torso", "ee", "arm", "other"]
#: Every part, in the order the rules are tried.
PARTS: tuple[Part, ...] = ("rate", "gripper", "hand", "leg", "head", "base", "quat", "torso", "ee", "arm", "other")

_RATE = frozenset(
    {
        "vel", "velocity", "velocities", "effort", "efforts", "torque", "torques", "current", "currents",
        "force", "forces", "acc", "accel", "acceleration", "qvel", "speed", "dq", "tau",
    }
)  # fmt: skip
_GRIPPER = frozenset({"gripper", "grippers", "grip", "claw", "jaw"})
_FINGERS = frozenset({"palm", "pinky", "little", "ring", "middle", "index", "thumb"})
_LEG = frozenset({"leg", "legs", "hip", "knee", "ankle", "foot", "feet", "toe"})
_HEAD = frozenset({"head", "neck"})
_BASE = frozenset({"base", "chassis", "odom", "odometry", "wheel", "wheels", "mobile"})
_QUAT = frozenset({"qx", "qy", "qz", "qw", "quat", "quaternion"})
_TORSO = frozenset({"torso", "trunk", "spine", "chest", "pelvis"})
_EE = frozenset({"ee", "eef", "tcp", "effector", "endeffector"})
_ARM = frozenset(
    {"joint", "shoulder", "elbow", "wrist", "forearm", "arm", "pan", "lift", "flex", "roll", "yaw", "pitch", "qpos",
     "motor"}
)  # fmt: skip
_NOT_PARTS = frozenset({"camera", "cam", "image", "images", "lidar", "depth"})
#: Parts a feature key may impose on names that only say "joint" (``left_hand`` + ``joint_1``).
_SPECIFIC: frozenset[Part] = frozenset({"gripper", "hand", "leg", "head", "base", "torso"})


def words(text: str) -> list[str]:
    """The lower-case words of a name, e.g. ``kLeftHandThumbBend`` → ``["left", "hand", "thumb", "bend"]``."""
    out: list[str] = []
    for piece in re.split(r"[^0-9A-Za-z]+", text):
        piece = re.sub(r"^k(?=[A-Z])", "", piece)  # Unitree's enum prefix: kLeftShoulderPitch
        piece = re.sub(r"(?<=[a-z0-9])(?=[A-Z])", " ", piece)  # camelCase humps
        piece = re.sub(r"(?<=[A-Z])(?=[A-Z][a-z])", " ", piece)  # an acronym before a word: EEPos -> EE Pos
        piece = re.sub(r"(?<=[A-Za-z])(?=[0-9])|(?<=[0-9])(?=[A-Za-z])", " ", piece)  # joint1 -> joint 1
        out.extend(w for w in piece.lower().split() if w)
    return out


def side_of(ws: Sequence[str]) -> Side | None:
    """``left`` or ``right`` when the words name exactly one side, else ``None``."""
    left = any(w in ("left", "l", "lft") or w.startswith("left") for w in ws)
    right = any(w in ("right", "r", "rgt") or w.startswith("right") for w in ws)
    if left == right:
        return None
    return "left" if left else "right"


def part_of(ws: Sequence[str], *, side: Side | None, name: str = "") -> Part:
    """The body part the words name (table in the module docstring); ``side`` decides ``waist``.

    Args:
        ws: the words of the name (:func:`words`).
        side: the side the component has (from its name or its feature); a sided waist is an arm joint.
        name: the name itself, for the ``.pos`` suffix LeRobot gives joint positions.
    """
    s = set(ws)
    if s & _RATE:
        return "rate"
    if s & _NOT_PARTS:
        return "other"
    if s & _GRIPPER or any(w.startswith("gripper") for w in ws):
        return "gripper"
    if "hand" in s or "hands" in s or s & _FINGERS:
        return "hand"
    if "finger" in s or "fingers" in s:
        return "gripper"
    if s & _LEG:
        return "leg"
    if s & _HEAD:
        return "head"
    if s & _BASE:
        return "base"
    if s & _QUAT:
        return "quat"
    if s & _TORSO or ("waist" in s and side is None):
        return "torso"
    if s & _EE or ("end" in s and "effector" in s) or (ws and ws[-1] in ("x", "y", "z") and len(ws) <= 2):
        return "ee"
    if s & _ARM or "waist" in s or any(w.startswith("joint") for w in ws) or name.endswith(".pos"):
        return "arm"
    return "other"


def feature_names(names: object) -> list[str] | None:
    """The flat list of a feature's ``names``, in every form LeRobot writes; ``None`` when there are none.

    A flat list is itself; a list of lists is flattened; a dict gives its list values one after the
    other (``{"motors": [...]}``); anything else (``null``, numbers) is ``None``.
    """
    groups = _name_groups(names)
    return None if groups is None else [n for _, n in groups]


def _name_groups(names: object, group: str = "") -> list[tuple[str, str]] | None:
    """``(dict key or "", name)`` of every name; ``None`` when the value holds no list of strings."""
    if isinstance(names, str):
        return [(group, names)]
    if isinstance(names, Mapping):
        out: list[tuple[str, str]] = []
        for key, value in names.items():
            if isinstance(value, (list, tuple, Mapping)):
                sub = _name_groups(value, str(key) if group == "" else f"{group}.{key}")
                if sub is None:
                    return None
                out.extend(sub)
        return out or None
    if isinstance(names, (list, tuple)):
        out = []
        for item in names:
            if isinstance(item, (str, list, tuple, Mapping)):
                sub = _name_groups(item, group)
                if sub is None:
                    return None
                out.extend(sub)
            else:
                return None
        return out or None
    return None


@dataclass(frozen=True)
class Component:
    """One value of a vector feature, classified by its name.

    Attributes:
        feature: the feature key, e.g. ``observation.state``.
        position: index of the value in the feature's vector.
        name: its name in ``meta/info.json`` (``feature[position]`` when the feature has none).
        side: the side its name (or its feature) names, if any.
        part: the body part (:data:`Part`).
        named: whether the name comes from ``meta/info.json`` (False: made up from the key).
    """

    feature: str
    position: int
    name: str
    side: Side | None
    part: Part
    named: bool = True

    @property
    def measured(self) -> bool:
        """An observation (measured) rather than an action (command)."""
        return self.feature.startswith("observation")


_GENERIC_KEYS = ("observation.state", "action", "observation.action", "observation")


def components(key: str, feature: Mapping[str, Any], notes: list[str]) -> list[Component]:
    """Every value of one numeric vector feature, classified by its name and by the feature key.

    A feature without names is classified by its key alone (``observation.state.left_arm``); the
    generic vectors (``observation.state``, ``action``) without names give no components, since
    nothing says what their values are. A names list of the wrong length is ignored (with a note).

    Args:
        key: the feature key.
        feature: its ``meta/info.json`` entry (``shape``, ``names``).
        notes: receives a readable line for every problem with the names.
    """
    shape = feature.get("shape") or [1]
    width = int(shape[0]) if len(shape) == 1 and isinstance(shape[0], int) else 0
    if width < 1:
        return []
    key_words = words(key.removeprefix("observation").removeprefix("action"))
    key_side = side_of(key_words)
    key_part = part_of(key_words, side=key_side)
    groups = _name_groups(feature.get("names"))
    if groups is not None and len(groups) != width:
        notes.append(f"{key}: {len(groups)} names for {width} values; names ignored")
        groups = None
    if groups is None:
        if key in _GENERIC_KEYS or key_part == "other":
            return []
        return [Component(key, i, f"{key}[{i}]", key_side, key_part, named=False) for i in range(width)]
    out = []
    for i, (group, name) in enumerate(groups):
        ws, group_words = words(name), words(group)
        side = side_of(ws) or side_of(group_words) or key_side
        part = part_of(ws, side=side, name=name)
        context = part_of(group_words, side=side) if group_words else key_part
        if context == "other" and group_words:
            context = key_part
        if key_part == "rate" or context == "rate":
            part = "rate"
        elif context in _SPECIFIC and part in ("arm", "other"):
            part = context
        elif part == "other" and context != "other":
            part = context
        out.append(Component(key, i, name, side, part))
    return out
