"""Arm joints of synthetic episodes by inverse kinematics on a shipped robot model (issue 14 item 5).

:class:`IKJointMap` is a :data:`~phaselabel.testing.joint_layouts.JointMap`: it maps the generator's
end-effector path (``SyntheticEpisode.ee_in_shoulder_m``, relative to the shoulder in the trunk frame)
into the robot's reachable workspace by a fixed affine map (:class:`Workspace`) and solves position-only
inverse kinematics per frame by damped least squares, warm-started from the previous frame's solution,
with pinocchio's frame Jacobian; joints are kept inside the model's limits. The forward kinematics of the
result (:class:`~phaselabel.kinematics.ArmKinematics`) reproduces the mapped path to
:attr:`IKJointMap.tolerance_m` (checked on every call: :class:`~phaselabel.errors.DatasetError` otherwise),
so segmentation on FK positions has the ground truth of the Cartesian script.

The solver is deterministic (fixed start pose, fixed iteration rule) and caches its last results per
path, so several copies of one episode (EE-recorded, joint-only, joint-only + FK) cost one solve.

Supported layout: ``so101`` (one SO-101 per arm, as ``bi_so101`` sets have; the left arm's path is
mirrored in y so that both arms reach alike). :func:`signal_copy` makes the copies the segmentation
bench and tests compare: EE-recorded (the mapped path), joint-only (the IK joints) and joint-only + FK.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from phaselabel._shared.arrays import FloatArray
from phaselabel.datasets.synthetic import SyntheticEpisode
from phaselabel.episode import ARMS, Arm
from phaselabel.errors import ConfigError, DatasetError
from phaselabel.kinematics import ArmKinematics
from phaselabel.kinematics.model import import_pinocchio
from phaselabel.testing.joint_layouts import layout_names

__all__ = ["IK_LAYOUTS", "IKJointMap", "IKSignal", "IKSolution", "Workspace", "signal_copy"]


@dataclass(frozen=True)
class Workspace:
    """The fixed map of the synthetic shoulder-relative path into the robot's reference frame.

    ``target = centre + scale * (mirror * p - source_centre)``, with ``mirror`` = (1, -1, 1) for the
    arm named in ``mirror_arm`` (else 1). Positions in m; ``scale`` multiplies speeds as well (the
    segmenter's m/s thresholds then see ``scale`` times the scripted speeds).

    Attributes:
        source_centre: a point near the middle of the generator's workspace (shoulder frame), m.
        centre: where it lands in the robot's reference frame, m.
        scale: the uniform scale (> 0).
        mirror_arm: the arm whose y is mirrored first (``None``: neither).
    """

    source_centre: tuple[float, float, float]
    centre: tuple[float, float, float]
    scale: float
    mirror_arm: Arm | None = None

    def apply(self, arm: Arm, ee_in_shoulder_m: FloatArray) -> FloatArray:
        """(T, 3) shoulder-relative positions to (T, 3) target positions in the reference frame, m."""
        p = np.asarray(ee_in_shoulder_m, dtype=np.float64)
        if arm == self.mirror_arm:
            p = p * np.array([1.0, -1.0, 1.0])
        return np.asarray(np.asarray(self.centre) + self.scale * (p - np.asarray(self.source_centre)), np.float64)


@dataclass(frozen=True)
class _Robot:
    robot: str
    workspace: Workspace
    sides: bool  # the model has both arms (side-specific frames and joint names)


# The suite's shoulder-relative path spans x 0.09-0.60, y -0.19-0.22, z -0.33-0.13 m (both arms). SO-101
# (reach about 0.45 m from base_link): scaled by 0.45 into a 0.22 x 0.17 x 0.21 m box in front of and
# above the base, where IK converges on every frame of the stop-and-go and continuous suites (residual
# <= solve_tol_m; 0.5 or a centre nearer the base leaves frames at the joint limits).
_ROBOTS: dict[str, _Robot] = {
    "so101": _Robot("so101", Workspace((0.335, 0.0, -0.10), (0.26, 0.0, 0.18), 0.45, mirror_arm="left"), False),
}
IK_LAYOUTS: tuple[str, ...] = tuple(_ROBOTS)
"""Layouts :class:`IKJointMap` solves for."""


@dataclass(frozen=True)
class IKSolution:
    """One arm's solve: joints (T, k) rad, the mapped target path (T, 3) m, the max FK residual, m."""

    joints: FloatArray
    target: FloatArray
    max_residual_m: float


class _ArmSolver:
    """Damped least squares for one arm of one robot."""

    def __init__(self, layout: str, arm: Arm, robot: _Robot) -> None:
        names = layout_names(layout)
        k = {"so101": 5}.get(layout, 7)
        if robot.sides:
            start = 0 if arm == "left" else 7
            joints = names[start : start + 7]
        else:
            joints = names[:k]
        self.kinematics = ArmKinematics(robot.robot, dataset_joints=joints, side=arm if robot.sides else None)
        self.pin = import_pinocchio()
        model = self.kinematics.robot.model
        self.model = model
        self.data = model.createData()
        self.ee_id = self.kinematics.robot.frame_id(self.kinematics.ee_frame)
        self.ref_id = self.kinematics.robot.frame_id(self.kinematics.reference_frame)
        pairs = {p.dataset: p.model for p in self.kinematics.match.pairs}
        model_joints = [pairs[j] for j in joints]
        ids = [self.kinematics.robot.joint_id(m) for m in model_joints]
        self.iq = np.array([int(model.joints[i].idx_q) for i in ids])
        self.iv = np.array([int(model.joints[i].idx_v) for i in ids])
        limits = [self.kinematics.robot.limits(m) for m in model_joints]
        margin = 0.02
        self.lo = np.array([lo + margin for lo, _ in limits])
        self.hi = np.array([hi - margin for _, hi in limits])
        self.mid = 0.5 * (self.lo + self.hi)
        self.q_full = np.asarray(self.kinematics.configuration(np.zeros(len(joints))), dtype=np.float64).copy()

    def _position(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """EE position in the reference frame and its (3, k) Jacobian with respect to the arm joints."""
        pin = self.pin
        full = self.q_full.copy()
        full[self.iq] = q
        pin.computeJointJacobians(self.model, self.data, full)
        pin.updateFramePlacements(self.model, self.data)
        ref = self.data.oMf[self.ref_id]
        rot = np.asarray(ref.rotation)
        p = rot.T @ (np.asarray(self.data.oMf[self.ee_id].translation) - np.asarray(ref.translation))
        jac = pin.getFrameJacobian(self.model, self.data, self.ee_id, pin.LOCAL_WORLD_ALIGNED)
        return p, rot.T @ np.asarray(jac)[:3, self.iv]

    def solve(self, target: FloatArray, q0: FloatArray, *, tol_m: float, damping: float, max_iter: int) -> FloatArray:
        """Per frame: damped least-squares steps from the previous frame's joints until within ``tol_m``."""
        out = np.empty((target.shape[0], q0.shape[0]))
        q = q0.copy()
        eye = np.eye(3)
        for t in range(target.shape[0]):
            for _ in range(max_iter):
                p, jac = self._position(q)
                err = target[t] - p
                if float(np.linalg.norm(err)) < tol_m:
                    break
                step = jac.T @ np.linalg.solve(jac @ jac.T + damping**2 * eye, err)
                q = np.clip(q + step, self.lo, self.hi)
            out[t] = q
        return out


class IKJointMap:
    """A :data:`~phaselabel.testing.joint_layouts.JointMap` by damped-least-squares inverse kinematics.

    Args:
        tolerance_m: the largest FK residual accepted on any frame, m (checked after solving).
        solve_tol_m: each frame is iterated until its residual is below this, m (far below
            ``tolerance_m``: a residual that varies from frame to frame is velocity noise; at 1 µm one
            suite episode, ``async_bimanual`` seed 2 at 30 Hz, still had an arm onset 84 frames apart
            from the mapped path's, where the scaled speed sits at the activity threshold; 1 nm
            leaves none on the stop-and-go and continuous suites).
        damping: the damping of the least-squares step, m.
        max_iter: iterations per frame at most.
        cache_size: solved paths kept (per path content).

    Call it as ``ik(layout, arm, ee_in_shoulder_m)`` → (T, k) joints, rad; :meth:`solve` also returns the
    mapped target path and the residual.
    """

    def __init__(
        self,
        *,
        tolerance_m: float = 1e-3,
        solve_tol_m: float = 1e-9,
        damping: float = 0.01,
        max_iter: int = 100,
        cache_size: int = 512,
    ) -> None:
        self.tolerance_m = tolerance_m
        self.solve_tol_m = solve_tol_m
        self.damping = damping
        self.max_iter = max_iter
        self.cache_size = cache_size
        self._solvers: dict[tuple[str, Arm], _ArmSolver] = {}
        self._cache: OrderedDict[tuple[str, Arm, str], IKSolution] = OrderedDict()

    def workspace(self, layout: str) -> Workspace:
        """The fixed map of ``layout``'s robot."""
        return _robot(layout).workspace

    def kinematics(self, layout: str, arm: Arm) -> ArmKinematics:
        """The forward kinematics of ``layout``'s ``arm`` (dataset joint names of the layout)."""
        return self._solver(layout, arm).kinematics

    def _solver(self, layout: str, arm: Arm) -> _ArmSolver:
        key = (layout, arm)
        if key not in self._solvers:
            self._solvers[key] = _ArmSolver(layout, arm, _robot(layout))
        return self._solvers[key]

    def solve(self, layout: str, arm: Arm, ee_in_shoulder_m: FloatArray) -> IKSolution:
        """Joints, target path and max residual for one arm's path (cached per path content).

        Raises:
            ConfigError: a layout without a shipped model here (see :data:`IK_LAYOUTS`).
            DatasetError: some frame's FK residual is above ``tolerance_m`` (the message gives it).
        """
        path = np.ascontiguousarray(ee_in_shoulder_m, dtype=np.float64)
        key = (layout, arm, hashlib.sha1(path.tobytes() + str(path.shape).encode()).hexdigest())
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        solver = self._solver(layout, arm)
        target = _robot(layout).workspace.apply(arm, path)
        start = self._start(solver, target[0])
        q = solver.solve(target, start, tol_m=self.solve_tol_m, damping=self.damping, max_iter=self.max_iter)
        residual = float(np.max(np.linalg.norm(solver.kinematics.positions(q) - target, axis=1), initial=0.0))
        if not residual < self.tolerance_m:
            raise DatasetError(
                f"inverse kinematics of the {layout} {arm} arm left a residual of {residual * 1000:.2f} mm "
                f"(limit {self.tolerance_m * 1000:.2f} mm)",
                field=f"{arm} arm joints",
                fix="move the workspace map (phaselabel.testing.ik.Workspace) into the robot's reach",
            )
        out = IKSolution(q, target, residual)
        self._cache[key] = out
        if len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return out

    def _start(self, solver: _ArmSolver, first: FloatArray) -> FloatArray:
        """The first frame's start: the mid-range pose, solved onto ``first`` with small steps."""
        q = solver.mid.copy()
        solved = solver.solve(first[None, :], q, tol_m=self.solve_tol_m, damping=0.05, max_iter=2000)
        return np.asarray(solved[0], dtype=np.float64)

    def solutions(self) -> list[IKSolution]:
        """The cached solves, oldest first (for reports: residuals, frame counts)."""
        return list(self._cache.values())

    def __call__(self, layout: str, arm: Arm, ee_in_shoulder_m: FloatArray) -> FloatArray:
        return self.solve(layout, arm, ee_in_shoulder_m).joints


def _robot(layout: str) -> _Robot:
    if layout not in _ROBOTS:
        raise ConfigError(f"no inverse kinematics for the joint layout {layout!r}; layouts: {', '.join(IK_LAYOUTS)}")
    return _ROBOTS[layout]


IKSignal = Literal["ee", "joints", "fk"]
"""What :func:`signal_copy` leaves the segmenter: the mapped EE path, the IK joints, or their FK."""


def signal_copy(item: SyntheticEpisode, ik: IKJointMap, signal: IKSignal, *, layout: str = "so101") -> SyntheticEpisode:
    """A copy of ``item`` whose arms are ``layout``'s robot following the mapped end-effector path.

    Every copy has both arms' IK joints as ``{arm}_arm_q`` (rad) and no orientations; ``ee``: ``{arm}_ee``
    is the mapped path itself (as if recorded exactly); ``joints``: no ``{arm}_ee`` (joint-speed
    fallback); ``fk``: ``{arm}_ee`` is the FK of the joints, with ``arm_kinematics`` provenance. Ground
    truth, grippers, base and torso are the original's.
    """
    ep = item.episode
    fields: dict[str, object] = {"left_ee_quat": None, "right_ee_quat": None}
    provenance: dict[Arm, dict[str, object]] = {}
    for arm in ARMS:
        solution = ik.solve(layout, arm, item.ee_in_shoulder_m[arm])
        fields[f"{arm}_arm_q"] = solution.joints
        if signal == "ee":
            fields[f"{arm}_ee"] = solution.target
        elif signal == "joints":
            fields[f"{arm}_ee"] = None
        else:
            fields[f"{arm}_ee"] = ik.kinematics(layout, arm).positions(solution.joints)
            provenance[arm] = dict(ik.kinematics(layout, arm).describe())
    return replace(item, episode=replace(ep, arm_kinematics=provenance, **fields))  # type: ignore[arg-type]
