"""Forward kinematics of one arm, vectorised over frames (design §2.6).

:class:`ArmKinematics` takes the kinematic chain from the reference frame to the end-effector frame out of a
pinocchio model once: per joint its fixed placement (``model.jointPlacements``), its axis and whether it
turns or slides. Joints the dataset does not drive are held at their neutral value (0 clipped to the
limits) and folded with the placements around them into constant transforms, and an axis that is not a
coordinate axis is turned onto z by a constant rotation on either side. What remains per driven joint is
one rotation about (or translation along) a coordinate axis, applied to all T frames at once with NumPy:
rotating the running rotation's two affected columns by the joint's angle, then composing the next
constant transform (a 3 × 3T matrix product). The result equals pinocchio's own frame placements to
rounding (the tests hold it to 1e-9); :meth:`ArmKinematics.poses_pinocchio` is that per-frame reference.

Poses are expressed in the reference frame, positions in m, orientations as unit quaternions (x, y, z, w)
whose sign is kept continuous over time (the first frame has w >= 0), so their differences are smooth.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from phaselabel._shared.arrays import FloatArray
from phaselabel.kinematics.errors import KinematicsError
from phaselabel.kinematics.model import RobotModel, import_pinocchio, load_robot
from phaselabel.kinematics.names import JointMatch, match_joints
from phaselabel.kinematics.spec import KinematicsConfig
from phaselabel.kinematics.units import check_joint_limits

__all__ = ["ArmKinematics", "quaternions_from_rotations"]

Side = Literal["left", "right"]
JointKind = Literal["revolute", "prismatic"]

_AXIS_OF = {"X": 0, "Y": 1, "Z": 2}
# the two columns a rotation about axis k mixes, in the order (a, b) with e_a x e_b = e_k
_MIXED = {0: (1, 2), 1: (2, 0), 2: (0, 1)}
_EYE = np.eye(3)
_CHUNK = 4096  # frames per pass through the chain


@dataclass(frozen=True)
class _Transform:
    rotation: FloatArray  # (3, 3)
    translation: FloatArray  # (3,)

    def __mul__(self, other: _Transform) -> _Transform:
        return _Transform(self.rotation @ other.rotation, self.rotation @ other.translation + self.translation)

    def inverse(self) -> _Transform:
        return _Transform(self.rotation.T, -self.rotation.T @ self.translation)


_IDENTITY = _Transform(_EYE, np.zeros(3))


@dataclass(frozen=True)
class _Step:
    """One driven joint: its motion (about or along a coordinate axis), then a constant transform."""

    column: int  # the dataset column of its value
    axis: int  # 0, 1, 2
    sign: float  # +1 or -1: the joint's axis is sign * e_axis
    kind: JointKind
    after: _Transform


@dataclass(frozen=True)
class _Chain:
    """``first``, then each step's motion and constant: the placement of a frame in the chain's root joint."""

    first: _Transform
    steps: tuple[_Step, ...]


def _rotation_about(axis: FloatArray, angle: float) -> FloatArray:
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.asarray(_EYE + s * k + (1.0 - c) * (k @ k), dtype=np.float64)


def _onto_z(axis: FloatArray) -> FloatArray:
    """A rotation A with A @ e_z = axis (unit)."""
    z = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _joint_motion(joint: Any, name: str) -> tuple[JointKind, FloatArray]:
    """Whether a pinocchio joint model turns or slides, and its unit axis in its own frame."""
    short = str(joint.shortname())
    kind: JointKind
    for prefix, kind in (("JointModelRUB", "revolute"), ("JointModelR", "revolute"), ("JointModelP", "prismatic")):
        tail = short.removeprefix(prefix)
        if tail in _AXIS_OF:
            return kind, _EYE[_AXIS_OF[tail]].copy()
    for prefix, kind in (
        ("JointModelRevoluteUnboundedUnaligned", "revolute"),
        ("JointModelRevoluteUnaligned", "revolute"),
        ("JointModelPrismaticUnaligned", "prismatic"),
    ):
        if short == prefix:
            axis = np.asarray(joint.extract().axis, dtype=np.float64)
            return kind, axis / np.linalg.norm(axis)
    raise KinematicsError(
        f"joint {name!r} ({short}) lies between the reference and end-effector frames, and only one-axis "
        "revolute and prismatic joints can be",
        fix="choose a reference frame past it, nearer the end effector",
    )


def _se3(placement: Any) -> _Transform:
    return _Transform(np.array(placement.rotation, dtype=np.float64), np.array(placement.translation, dtype=np.float64))


def _path(model: Any, joint: int) -> list[int]:
    """Joint indices from the root (excluded: universe) down to ``joint``."""
    out = []
    while joint != 0:
        out.append(joint)
        joint = int(model.parents[joint])
    return out[::-1]


def _quaternions_from_columns(columns: FloatArray) -> FloatArray:
    """Unit quaternions (x, y, z, w), of either sign, of rotations given by columns: (3, T, 3) -> (T, 4).

    The 4 × 4 matrix 4·qqᵀ is linear in the rotation's entries; its row with the largest diagonal entry,
    divided by that entry's square root, is ±2q (Shepperd's choice: never divide by a small number).
    """
    m = columns  # m[k, t, i] is entry (i, k) of frame t's rotation
    n = m.shape[1]
    outer = np.empty((n, 4, 4))
    outer[:, 0, 0] = 1.0 + m[0, :, 0] - m[1, :, 1] - m[2, :, 2]
    outer[:, 1, 1] = 1.0 - m[0, :, 0] + m[1, :, 1] - m[2, :, 2]
    outer[:, 2, 2] = 1.0 - m[0, :, 0] - m[1, :, 1] + m[2, :, 2]
    outer[:, 3, 3] = 1.0 + m[0, :, 0] + m[1, :, 1] + m[2, :, 2]
    for (a, b), value in (
        ((0, 1), m[1, :, 0] + m[0, :, 1]),  # 4xy = r01 + r10
        ((0, 2), m[2, :, 0] + m[0, :, 2]),  # 4xz = r02 + r20
        ((1, 2), m[2, :, 1] + m[1, :, 2]),  # 4yz = r12 + r21
        ((0, 3), m[1, :, 2] - m[2, :, 1]),  # 4xw = r21 - r12
        ((1, 3), m[2, :, 0] - m[0, :, 2]),  # 4yw = r02 - r20
        ((2, 3), m[0, :, 1] - m[1, :, 0]),  # 4zw = r10 - r01
    ):
        outer[:, a, b] = outer[:, b, a] = value
    diagonal = np.einsum("tii->ti", outer)
    pick = np.argmax(diagonal, axis=1)
    rows = np.take_along_axis(outer, pick[:, None, None], axis=1)[:, 0, :]
    quaternions = rows / np.sqrt(np.take_along_axis(diagonal, pick[:, None], axis=1))
    return np.asarray(quaternions / np.linalg.norm(quaternions, axis=1, keepdims=True), dtype=np.float64)


def _continuous_signs(quaternions: FloatArray, *, previous: FloatArray | None = None) -> FloatArray:
    """Flip signs so that consecutive quaternions have non-negative dot products; in place, returned.

    The first follows ``previous`` (the last of an earlier chunk) or, without one, gets w >= 0.
    """
    if quaternions.shape[0] == 0:
        return quaternions
    flips = np.empty(quaternions.shape[0])
    first_dot = float(quaternions[0] @ previous) if previous is not None else float(quaternions[0, 3])
    flips[0] = -1.0 if first_dot < 0 else 1.0
    flips[1:] = np.where(np.einsum("ij,ij->i", quaternions[1:], quaternions[:-1]) < 0, -1.0, 1.0)
    quaternions *= np.cumprod(flips)[:, None]
    return quaternions


def quaternions_from_rotations(rotations: ArrayLike, *, continuous: bool = True) -> FloatArray:
    """Unit quaternions (x, y, z, w) of rotation matrices.

    Args:
        rotations: (T, 3, 3) rotation matrices.
        continuous: choose each sign so that consecutive quaternions have a non-negative dot product (the
            first has w >= 0); otherwise every quaternion has w >= 0.

    Returns:
        (T, 4) quaternions.
    """
    quaternions = _quaternions_from_columns(np.transpose(np.asarray(rotations, dtype=np.float64), (2, 0, 1)))
    if continuous:
        return _continuous_signs(quaternions)
    quaternions[quaternions[:, 3] < 0] *= -1.0
    return quaternions


class ArmKinematics:
    """End-effector poses of one arm from its recorded joint positions.

    Args:
        robot: a loaded model, a built-in description's name or alias, or a URDF/MJCF path.
        dataset_joints: the dataset's names of the k joint columns this arm's ``q`` will have.
        ee_frame: the end-effector frame; default: the built-in robot's frame for ``side``.
        reference_frame: the frame poses are expressed in; default: the built-in robot's reference frame,
            else the model's root link.
        side: the arm (for the default end-effector frame and for name matching, see
            :func:`~phaselabel.kinematics.match_joints`).
        joints: dataset name -> model name pairs given explicitly.
        match_names: match the other dataset joints by normalised names.
        config: the joint-value checks.

    Raises:
        KinematicsError: an unknown robot or frame, no default frame, a chain joint that is not one-axis.
        JointMatchError: the joint names cannot be matched unambiguously.
    """

    def __init__(
        self,
        robot: RobotModel | str | Path,
        *,
        dataset_joints: Sequence[str],
        ee_frame: str | None = None,
        reference_frame: str | None = None,
        side: Side | None = None,
        joints: Mapping[str, str] | None = None,
        match_names: bool = True,
        config: KinematicsConfig | None = None,
    ) -> None:
        self.robot = robot if isinstance(robot, RobotModel) else load_robot(robot)
        self.config = config if config is not None else KinematicsConfig()
        self.dataset_joints = tuple(dataset_joints)
        self.side = side
        defaults = self.robot.defaults
        if ee_frame is None:
            if defaults is None or (side is None and not defaults.one_arm):
                raise KinematicsError(
                    f"robot {self.robot.name!r} has no default end-effector frame"
                    + (" without the arm's side" if defaults is not None else ""),
                    fix="name ee_frame (a link name) for the arm",
                )
            ee_frame = defaults.right_ee_frame if side == "right" or side is None else defaults.left_ee_frame
        if reference_frame is None:
            reference_frame = defaults.reference_frame if defaults is not None else self._root_link()
        self.ee_frame = ee_frame
        self.reference_frame = reference_frame
        self.match: JointMatch = match_joints(
            self.dataset_joints, self.robot.joint_names, side=side, given=joints, auto=match_names
        )
        self._column_of = {p.model: self.dataset_joints.index(p.dataset) for p in self.match.pairs}
        model = self.robot.model
        ee_id, ref_id = self.robot.frame_id(ee_frame), self.robot.frame_id(reference_frame)
        ee_path = _path(model, int(model.frames[ee_id].parentJoint))
        ref_path = _path(model, int(model.frames[ref_id].parentJoint))
        common = 0
        while common < min(len(ee_path), len(ref_path)) and ee_path[common] == ref_path[common]:
            common += 1
        self.chain_joints: tuple[str, ...] = tuple(model.names[j] for j in ee_path[common:])
        self.reference_chain_joints: tuple[str, ...] = tuple(model.names[j] for j in ref_path[common:])
        self._ee = self._compile(ee_path[common:], _se3(model.frames[ee_id].placement))
        self._ref = self._compile(ref_path[common:], _se3(model.frames[ref_id].placement))
        if not self._ref.steps:  # fixed reference: fold its inverse into the chain's first transform
            self._ee = _Chain(self._ref.first.inverse() * self._ee.first, self._ee.steps)

    # ------------------------------------------------------------------------------------------ set-up
    def _root_link(self) -> str:
        pin = import_pinocchio()
        for frame in self.robot.model.frames:
            if frame.type == pin.FrameType.BODY and int(frame.parentJoint) == 0:
                return str(frame.name)
        raise KinematicsError(f"robot {self.robot.name!r} has no root link", fix="name reference_frame")

    def _compile(self, joints: Sequence[int], tail: _Transform) -> _Chain:
        model = self.robot.model
        first: _Transform | None = None
        steps: list[_Step] = []
        pending = _IDENTITY
        driven: tuple[int, int, float, JointKind] | None = None  # the step waiting for its constant
        for j in joints:
            name = str(model.names[j])
            pending = pending * _se3(model.jointPlacements[j])
            kind, axis = _joint_motion(model.joints[j], name)
            column = self._column_of.get(name)
            if column is None:
                value = self.robot.neutral_value(name)
                motion = (
                    _Transform(_rotation_about(axis, value), np.zeros(3))
                    if kind == "revolute"
                    else _Transform(_EYE, axis * value)
                )
                pending = pending * motion
                continue
            aligned = np.flatnonzero(np.abs(axis) > 1.0 - 1e-12)
            turn = _EYE if aligned.size else _onto_z(axis)
            pending = pending * _Transform(turn, np.zeros(3))
            if driven is None:
                first = pending
            else:
                steps.append(_Step(*driven, after=pending))
            index = int(aligned[0]) if aligned.size else 2
            driven = (column, index, float(np.sign(axis[index])) if aligned.size else 1.0, kind)
            pending = _Transform(turn.T, np.zeros(3))
        pending = pending * tail
        if driven is None:
            return _Chain(pending, ())
        steps.append(_Step(*driven, after=pending))
        assert first is not None
        return _Chain(first, tuple(steps))

    # ------------------------------------------------------------------------------------------ evaluation
    def _values(self, q: ArrayLike) -> FloatArray:
        values = np.asarray(q, dtype=np.float64)
        if values.ndim == 1:
            values = values[None, :]
        if values.ndim != 2 or values.shape[1] != len(self.dataset_joints):
            raise KinematicsError(
                f"joint positions have shape {np.shape(q)}; this arm expects (T, {len(self.dataset_joints)}) "
                f"columns {', '.join(self.dataset_joints)}"
            )
        if self.config.check_limits:
            self.check_limits(values)
        return values

    def check_limits(self, q: ArrayLike) -> None:
        """Raise when the driven joints' values leave the model's limits (see :mod:`~phaselabel.kinematics.units`).

        Args:
            q: (T, k) joint positions in the dataset's column order, rad (m for prismatic joints).
        """
        values = np.asarray(q, dtype=np.float64).reshape(-1, len(self.dataset_joints))
        pairs = self.match.pairs
        limits = [self.robot.limits(p.model) for p in pairs]
        joints = [self.robot.model.joints[self.robot.joint_id(p.model)] for p in pairs]
        check_joint_limits(
            values[:, [self._column_of[p.model] for p in pairs]],
            [f"{p.dataset}" if p.dataset == p.model else f"{p.dataset} ({p.model})" for p in pairs],
            [lo for lo, _ in limits],
            [hi for _, hi in limits],
            tolerance=self.config.limit_tolerance_rad,
            prismatic=[str(j.shortname()).startswith("JointModelP") for j in joints],
        )

    @staticmethod
    def _evaluate(chain: _Chain, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The chain's frame for every row of q: positions (T, 3) and rotation columns (3, T, 3).

        ``columns[k, t]`` is column k of frame t's rotation matrix, so that composing a constant rotation is
        one (3 × 3) @ (3 × 3T) product and a joint's rotation mixes two contiguous (T, 3) arrays.
        """
        n = q.shape[0]
        columns = np.repeat(chain.first.rotation.T[:, None, :], n, axis=1)
        positions = np.tile(chain.first.translation, (n, 1))
        for step in chain.steps:
            value = q[:, step.column] if step.sign > 0 else -q[:, step.column]
            if step.kind == "prismatic":
                positions += value[:, None] * columns[step.axis]
            else:
                a, b = _MIXED[step.axis]
                c, s = np.cos(value)[:, None], np.sin(value)[:, None]
                col_a, col_b = columns[a], columns[b]
                columns[a], columns[b] = c * col_a + s * col_b, c * col_b - s * col_a
            positions += np.tensordot(step.after.translation, columns, axes=(0, 0))
            columns = np.tensordot(step.after.rotation, columns, axes=(0, 0))
        return positions, columns

    def _chunk(self, values: FloatArray) -> tuple[FloatArray, FloatArray]:
        positions, columns = self._evaluate(self._ee, values)
        if self._ref.steps:  # a driven joint moves the reference frame too: express the chain in it
            ref_positions, ref_columns = self._evaluate(self._ref, values)
            positions = np.einsum("itm,tm->ti", ref_columns, positions - ref_positions)
            columns = np.einsum("itm,jtm->jti", ref_columns, columns)
        return positions, columns

    def _frames(self, values: FloatArray, *, quaternions: bool) -> tuple[FloatArray, FloatArray]:
        """Positions (T, 3) and either sign-continuous quaternions (T, 4) or rotations (T, 3, 3).

        Frames go through the chain in chunks of ``_CHUNK``: the running arrays of a chunk stay in the CPU
        cache, which is what bounds the speed (measured by bench/kinematics.py).
        """
        n = values.shape[0]
        positions = np.empty((n, 3))
        orientations = np.empty((n, 4) if quaternions else (n, 3, 3))
        previous: FloatArray | None = None
        for start in range(0, n, _CHUNK):
            stop = min(start + _CHUNK, n)
            positions[start:stop], columns = self._chunk(values[start:stop])
            if quaternions:
                chunk = _continuous_signs(_quaternions_from_columns(columns), previous=previous)
                orientations[start:stop] = chunk
                previous = chunk[-1]
            else:
                orientations[start:stop] = np.transpose(columns, (1, 2, 0))
        return positions, orientations

    def positions(self, q: ArrayLike) -> FloatArray:
        """End-effector positions in the reference frame.

        Args:
            q: (T, k) joint positions in the dataset's column order, rad (m for prismatic joints).

        Returns:
            (T, 3) positions, m.
        """
        values = self._values(q)
        positions = np.empty((values.shape[0], 3))
        for start in range(0, values.shape[0], _CHUNK):
            positions[start : start + _CHUNK] = self._chunk(values[start : start + _CHUNK])[0]
        return positions

    def rotations(self, q: ArrayLike) -> FloatArray:
        """End-effector rotation matrices in the reference frame: (T, 3, 3) for (T, k) joint positions (rad)."""
        return self._frames(self._values(q), quaternions=False)[1]

    def orientations(self, q: ArrayLike) -> FloatArray:
        """End-effector orientations in the reference frame: (T, 4) quaternions x, y, z, w, sign-continuous."""
        return self._frames(self._values(q), quaternions=True)[1]

    def poses(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Positions (T, 3) m and orientations (T, 4) x, y, z, w of the end effector, from (T, k) q (rad)."""
        return self._frames(self._values(q), quaternions=True)

    # ------------------------------------------------------------------------------------------ reference
    def configuration(self, row: ArrayLike) -> FloatArray:
        """Pinocchio's full (nq,) configuration for one row of dataset joint values (undriven joints neutral)."""
        values = np.asarray(row, dtype=np.float64).reshape(len(self.dataset_joints))
        return self.robot.configuration({p.model: float(values[self._column_of[p.model]]) for p in self.match.pairs})

    def poses_pinocchio(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The same poses as :meth:`poses` (rotation matrices instead of quaternions) through pinocchio, frame by
        frame: ``forwardKinematics`` + ``updateFramePlacement``. For tests and benchmarks: slow.

        Returns:
            (T, 3) positions, m, and (T, 3, 3) rotation matrices, in the reference frame.
        """
        pin = import_pinocchio()
        values = self._values(q)
        model = self.robot.model
        data = model.createData()
        ee_id, ref_id = self.robot.frame_id(self.ee_frame), self.robot.frame_id(self.reference_frame)
        base = self.configuration(np.zeros(len(self.dataset_joints)))
        slots = []  # (q index, column, unbounded) for each driven joint
        for p in self.match.pairs:
            joint = model.joints[self.robot.joint_id(p.model)]
            slots.append((int(joint.idx_q), self._column_of[p.model], joint.nq == 2))
        positions = np.empty((values.shape[0], 3))
        rotations = np.empty((values.shape[0], 3, 3))
        config = base.copy()
        for t in range(values.shape[0]):
            for index, column, unbounded in slots:
                if unbounded:
                    config[index : index + 2] = (np.cos(values[t, column]), np.sin(values[t, column]))
                else:
                    config[index] = values[t, column]
            pin.forwardKinematics(model, data, config)
            pin.updateFramePlacement(model, data, ee_id)
            pin.updateFramePlacement(model, data, ref_id)
            placement = data.oMf[ref_id].actInv(data.oMf[ee_id])
            positions[t] = placement.translation
            rotations[t] = placement.rotation
        return positions, rotations

    def describe(self) -> dict[str, object]:
        """What ``phases.json`` records for an ``arm_signal: "fk"`` arm: the model, the frames, the joints.

        ``source`` is ``example-robot-data`` for a built-in description, else the file it was read from;
        ``held`` gives the chain joints the dataset does not drive and the value they were held at.
        """
        return {
            "robot": self.robot.name,
            "source": "example-robot-data" if self.robot.builtin else str(self.robot.path),
            "reference_frame": self.reference_frame,
            "ee_frame": self.ee_frame,
            "joints": self.match.as_dict(),
            "chain": list(self.chain_joints),
            "held": {
                name: self.robot.neutral_value(name)
                for name in (*self.reference_chain_joints, *self.chain_joints)
                if name not in self._column_of
            },
        }
