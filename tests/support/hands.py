"""A hand-built episode of one dexterous hand picking and placing, for possession tests (test helper)."""

from __future__ import annotations

import numpy as np

from phaselabel.episode import Episode


def hand_pick_episode(*, with_state: bool = True, fps: float = 15.0) -> Episode:
    """A left hand: rest 0.7 open; reach 0.5–3.0 s, opening wider at 1.2 s (a pre-grasp opening); close on a
    cup at 3.0 s (it stops the fingers at 0.4); carry 4.0–6.0 s; let go at 6.5 s; withdraw 7.0–8.5 s; still;
    relax to 0.4 open at 11.5 s (a close on nothing, with no approach). The right arm is still, without a gripper.
    """
    t = np.arange(int(13 * fps)) / fps

    def ramp(t0: float, t1: float) -> np.ndarray:
        u = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
        return np.asarray(u * u * u * (10 - 15 * u + 6 * u * u))

    ee = np.zeros((t.shape[0], 3))
    ee[:, 0] = 0.3 * ramp(0.5, 3.0) - 0.2 * ramp(7.0, 8.5)
    ee[:, 2] = 0.15 * ramp(4.0, 6.0)
    grip = 0.7 + 0.3 * ramp(1.2, 1.5) - 1.0 * ramp(3.0, 3.3) + 0.7 * ramp(6.5, 6.8) - 0.3 * ramp(11.5, 11.8)
    state = np.where((t >= 3.0) & (t < 6.6), np.maximum(grip, 0.4), grip)
    return Episode.build(
        episode_id="hand-pick",
        fps=fps,
        timestamps=t,
        left_ee=ee,
        right_ee=np.zeros((t.shape[0], 3)),
        left_gripper=grip,
        left_gripper_state=state if with_state else None,
        left_effector="hand",
        objects=("cup",),
    )
