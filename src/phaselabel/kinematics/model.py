"""A loaded robot model: pinocchio's kinematic tree of a URDF (or MJCF) file, without geometry (design §2.6).

Only the kinematic tree is read (joints, their placements, axes and limits, and the frames of links and
fixed joints); meshes are never opened, so a description whose meshes are missing still loads.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from phaselabel._shared.arrays import FloatArray
from phaselabel.errors import MissingExtraError
from phaselabel.kinematics.errors import KinematicsError
from phaselabel.kinematics.robots import ArmDefaults, find_robot

__all__ = ["RobotModel", "import_pinocchio", "load_robot"]

_MJCF_SUFFIXES = (".xml", ".mjcf")


def import_pinocchio() -> Any:
    """The ``pinocchio`` module (PyPI: ``pin``).

    Raises:
        MissingExtraError: it is not installed (``pip install 'phaselabel[kinematics]'``).
    """
    try:
        import pinocchio
    except ImportError:
        raise MissingExtraError("pinocchio", "kinematics") from None
    return pinocchio


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A robot's kinematic tree.

    Attributes:
        name: the built-in description's name, or the file's stem.
        path: the description file it was read from.
        model: the ``pinocchio.Model``.
        defaults: the arms' frames of a built-in description, where known.
        builtin: whether it is one of the built-in descriptions (example-robot-data).
    """

    name: str
    path: Path
    model: Any
    defaults: ArmDefaults | None = None
    builtin: bool = False
    _frame_ids: dict[str, int] = field(default_factory=dict, init=False, repr=False)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The movable joints' names, in the model's order (pinocchio's ``universe`` left out)."""
        return tuple(self.model.names)[1:]

    @property
    def frame_names(self) -> tuple[str, ...]:
        """Every frame's name (links, joints, fixed joints), in the model's order."""
        return tuple(f.name for f in self.model.frames)

    def joint_id(self, name: str) -> int:
        """Pinocchio's index of the movable joint ``name``.

        Raises:
            KinematicsError: the model has no such movable joint.
        """
        if name in self.joint_names:
            return int(self.model.getJointId(name))
        close = difflib.get_close_matches(name, self.joint_names, n=3, cutoff=0.5)
        raise KinematicsError(
            f"robot {self.name!r} has no movable joint {name!r}",
            fix=f"did you mean {', '.join(close)}?" if close else "its joints: " + ", ".join(self.joint_names),
        )

    def frame_id(self, name: str) -> int:
        """Pinocchio's index of the frame ``name``; a link's frame wins over a joint's of the same name.

        Raises:
            KinematicsError: the model has no such frame.
        """
        if name not in self._frame_ids:
            pin = import_pinocchio()
            ids = [i for i, f in enumerate(self.model.frames) if f.name == name]
            if not ids:
                close = difflib.get_close_matches(name, self.frame_names, n=4, cutoff=0.5)
                raise KinematicsError(
                    f"robot {self.name!r} has no frame {name!r}",
                    fix=f"did you mean {', '.join(close)}?" if close else "link names are frame names",
                )
            order = (pin.FrameType.BODY, pin.FrameType.OP_FRAME, pin.FrameType.FIXED_JOINT, pin.FrameType.JOINT)
            ids.sort(key=lambda i: order.index(self.model.frames[i].type) if self.model.frames[i].type in order else 9)
            self._frame_ids[name] = ids[0]
        return self._frame_ids[name]

    def limits(self, joint: str) -> tuple[float, float]:
        """The joint's position limits (rad, or m for a prismatic joint); ±inf where it has none.

        A continuous joint (stored by pinocchio as cos, sin) has none.
        """
        jid = self.joint_id(joint)
        j = self.model.joints[jid]
        if j.nq != 1:
            return (-np.inf, np.inf)
        lo = float(self.model.lowerPositionLimit[j.idx_q])
        hi = float(self.model.upperPositionLimit[j.idx_q])
        return (lo if lo > -1e30 else -np.inf, hi if hi < 1e30 else np.inf)

    def neutral_value(self, joint: str) -> float:
        """The value a joint the dataset does not drive is held at: 0, clipped to its limits."""
        lo, hi = self.limits(joint)
        return float(np.clip(0.0, lo, hi))

    def configuration(self, values: dict[str, float]) -> FloatArray:
        """Pinocchio's (nq,) configuration with the named joints at ``values`` (rad/m), the rest neutral.

        Args:
            values: joint name -> angle (rad) or displacement (m); continuous joints take an angle too.
        """
        q: FloatArray = np.asarray(import_pinocchio().neutral(self.model), dtype=np.float64).copy()
        for name in self.joint_names:
            jid = self.joint_id(name)
            j = self.model.joints[jid]
            value = values.get(name, self.neutral_value(name))
            if j.nq == 1:
                q[j.idx_q] = value
            elif j.nq == 2 and j.nv == 1:  # unbounded revolute: cos, sin
                q[j.idx_q : j.idx_q + 2] = (np.cos(value), np.sin(value))
            elif name in values:
                raise KinematicsError(f"joint {name!r} of robot {self.name!r} is not a one-value joint")
        return q


def load_robot(robot: str | Path) -> RobotModel:
    """Load a robot's kinematic tree.

    Args:
        robot: a built-in description's name or alias (:func:`~phaselabel.kinematics.builtin_robots`), or the
            path of a URDF file (an ``.xml``/``.mjcf`` file is read as MJCF).

    Raises:
        KinematicsError: the name is unknown, the file is missing or pinocchio cannot read it.
        MissingExtraError: the ``kinematics`` extra is not installed.
    """
    pin = import_pinocchio()
    text = str(robot)
    is_path = isinstance(robot, Path) or text.lower().endswith((".urdf", *_MJCF_SUFFIXES))
    defaults, builtin = None, not is_path
    if is_path:
        path = Path(text).expanduser()
        if not path.is_file():
            raise KinematicsError(f"robot description file {str(path)!r} does not exist")
        name = path.stem
    else:
        description = find_robot(text)
        path, name, defaults = description.path, description.name, description.defaults
    try:
        if path.suffix.lower() in _MJCF_SUFFIXES:
            model = pin.buildModelFromMJCF(str(path))
        else:
            model = pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as exc:
        raise KinematicsError(f"pinocchio cannot read the robot description {str(path)!r}: {exc}") from exc
    return RobotModel(name=name, path=path, model=model, defaults=defaults, builtin=builtin)
