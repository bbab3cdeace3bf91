"""Forward-kinematics speed per arm on one core: the batched NumPy chain against pinocchio's per-frame loop.

For each arm, random joint configurations inside the model's limits (seeded) go through
:class:`~phaselabel.kinematics.ArmKinematics`:

* batched, positions: :meth:`~phaselabel.kinematics.ArmKinematics.positions` on all frames at once;
* batched, poses: :meth:`~phaselabel.kinematics.ArmKinematics.poses` (positions and quaternions), the
  call the dataset readers make; both include the joint-limit check;
* pinocchio loop: ``forwardKinematics`` + ``updateFramePlacement`` of the two frames per frame in Python
  (:meth:`~phaselabel.kinematics.ArmKinematics.poses_pinocchio`), on fewer frames.

Each figure is the best of ``--repeats`` runs, in frames per second; the largest difference between the
batched and pinocchio positions is printed as a check. Target: >= 200 k frames/s per arm (issue 14).

    python bench/kinematics.py [--frames 100000] [--loop-frames 20000] [--repeats 5] [--json results.json]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core

import argparse
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from phaselabel.kinematics import ArmKinematics

UNITREE = ["ShoulderPitch", "ShoulderRoll", "ShoulderYaw", "Elbow", "WristRoll", "WristPitch", "WristYaw"]
SO = ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper"]


@dataclass(frozen=True)
class Row:
    arm: str
    chain_joints: int
    batched_positions_fps: float
    batched_poses_fps: float
    pinocchio_loop_fps: float
    max_error_m: float


def arms() -> dict[str, ArmKinematics]:
    g1 = "g1_29dof_with_hand_rev_1_0"
    left = [f"kLeft{j}" for j in UNITREE]
    right = [f"kRight{j}" for j in UNITREE]
    return {
        "G1 left arm (torso_link -> left_hand_palm_link)": ArmKinematics(g1, dataset_joints=left, side="left"),
        "G1 right arm (torso_link -> right_hand_palm_link)": ArmKinematics(g1, dataset_joints=right, side="right"),
        "G1 left arm, waist held (pelvis -> left_hand_palm_link)": ArmKinematics(
            g1, dataset_joints=left, side="left", reference_frame="pelvis"
        ),
        "SO-101 (base_link -> gripper_frame_link)": ArmKinematics("so101", dataset_joints=[f"{j}.pos" for j in SO]),
        "SO-100 (base -> gripper)": ArmKinematics("so100", dataset_joints=[f"{j}.pos" for j in SO]),
    }


def configurations(arm: ArmKinematics, n: int, seed: int) -> NDArray[np.float64]:
    rng = np.random.default_rng(seed)
    q = np.zeros((n, len(arm.dataset_joints)))
    for p in arm.match.pairs:
        lo, hi = arm.robot.limits(p.model)
        q[:, arm.dataset_joints.index(p.dataset)] = rng.uniform(max(lo, -np.pi), min(hi, np.pi), n)
    return q


def best_rate(run: Callable[[], object], frames: int, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return frames / best


def measure(name: str, arm: ArmKinematics, *, frames: int, loop_frames: int, repeats: int) -> Row:
    q = configurations(arm, frames, seed=0)
    arm.poses(q[:100])  # warm-up
    positions_fps = best_rate(lambda: arm.positions(q), frames, repeats)
    poses_fps = best_rate(lambda: arm.poses(q), frames, repeats)
    loop_q = q[:loop_frames]
    loop_fps = best_rate(lambda: arm.poses_pinocchio(loop_q), loop_frames, max(1, repeats // 2))
    error = float(np.abs(arm.positions(loop_q) - arm.poses_pinocchio(loop_q)[0]).max())
    return Row(name, len(arm.chain_joints), positions_fps, poses_fps, loop_fps, error)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=100_000, help="frames per batched call")
    parser.add_argument("--loop-frames", type=int, default=20_000, help="frames through the pinocchio loop")
    parser.add_argument("--repeats", type=int, default=5, help="runs per figure (the best is kept)")
    parser.add_argument("--json", help="also write the rows to this JSON file")
    args = parser.parse_args()
    rows = [
        measure(name, arm, frames=args.frames, loop_frames=args.loop_frames, repeats=args.repeats)
        for name, arm in arms().items()
    ]
    print(f"FK frames/s per arm, one core ({args.frames} frames per batched call, {args.loop_frames} in the loop)\n")
    print("| arm | chain joints | batched positions | batched poses | pinocchio loop | speed-up | max error (m) |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r.arm} | {r.chain_joints} | {r.batched_positions_fps:,.0f} | {r.batched_poses_fps:,.0f} | "
            f"{r.pinocchio_loop_fps:,.0f} | {r.batched_poses_fps / r.pinocchio_loop_fps:.1f}x | {r.max_error_m:.1e} |"
        )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump([asdict(r) for r in rows], fh, indent=2)


if __name__ == "__main__":
    main()
