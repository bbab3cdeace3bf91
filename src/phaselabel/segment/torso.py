"""Torso-only motion (design §2.2) and removal of torso-carried hand motion from the arm streams."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from phaselabel._shared.arrays import BoolArray, FloatArray
from phaselabel._shared.runs import mask_from_runs, true_runs
from phaselabel.config import SegmentConfig
from phaselabel.segment.signed import filtered_velocity

__all__ = [
    "TorsoSegmentation",
    "hysteresis_mask",
    "joint_speed",
    "remove_torso_carried",
    "segment_torso",
    "torso_only_mask",
]


@dataclass(frozen=True)
class TorsoSegmentation:
    """Torso activity and the torso-only classification.

    Attributes:
        speed: (T,) torso joint-speed norm, rad/s (zeros when the episode has no torso).
        active: (T,) torso above its threshold (after hysteresis refinement).
        left_speed, right_speed: (T,) arm joint-speed norms, rad/s; ``None`` without arm joints or
            when the torso never moves (the arm-still test is not needed then).
        torso_only: (T,) torso active while both arms are still: the ``TORSO`` frames.
    """

    speed: FloatArray
    active: BoolArray
    left_speed: FloatArray | None
    right_speed: FloatArray | None
    torso_only: BoolArray


def joint_speed(q: FloatArray, timestamps: FloatArray, fps: float, config: SegmentConfig) -> FloatArray:
    """(T,) norm of the filtered joint velocity of (T, k) joint positions, rad/s."""
    _, vel = filtered_velocity(
        q, timestamps, fps, sg_window_s=config.sg_window_s, sg_order=config.sg_order, ma_window_s=config.ma_window_s
    )
    return np.asarray(np.linalg.norm(vel, axis=1), dtype=np.float64)


def hysteresis_mask(speed: FloatArray, theta: float, *, refine: bool, ratio: float) -> BoolArray:
    """``speed > theta``, each run grown while ``speed > ratio * theta`` when ``refine``."""
    high = speed > theta
    if not refine or not high.any():
        return high
    low = speed > ratio * theta
    ls, le = true_runs(low)
    hs, _ = true_runs(high)
    # keep the low runs that contain a high frame
    idx = np.searchsorted(ls, hs, side="right") - 1
    keep = np.unique(idx)
    return mask_from_runs(ls[keep], le[keep], speed.shape[0])


def torso_only_mask(
    torso_active: BoolArray,
    left_speed: FloatArray | None,
    right_speed: FloatArray | None,
    still_theta: float,
) -> BoolArray:
    """Frames where the torso moves while both arms' joint speeds stay below ``still_theta``.

    An arm without joint positions cannot be tested and counts as still.
    """
    out = torso_active.copy()
    for speed in (left_speed, right_speed):
        if speed is not None:
            out &= speed < still_theta
    return out


def remove_torso_carried(arm_mask: BoolArray, torso_only: BoolArray, fragment_frames: int) -> BoolArray:
    """Remove arm activity inside torso-only runs, and the short leftovers touching them.

    The torso carried the hand there; the arm did not move by itself. Filtering
    spreads the carried motion slightly past the torso run, so an arm-activity
    fragment shorter than ``fragment_frames`` that touches a removed region is
    dropped too.

    Args:
        arm_mask: (T,) arm activity.
        torso_only: (T,) torso-only frames.
        fragment_frames: leftover fragments shorter than this are dropped.

    Returns:
        (T,) filtered arm activity.
    """
    out = arm_mask & ~torso_only
    if not (arm_mask & torso_only).any():
        return out
    starts, ends = true_runs(out)
    t = out.shape[0]
    for s, e in zip(starts, ends, strict=True):
        if e - s >= fragment_frames:
            continue
        touches = (s > 0 and torso_only[s - 1] and arm_mask[s - 1]) or (e < t and torso_only[e] and arm_mask[e])
        if touches:
            out[s:e] = False
    return out


def segment_torso(
    torso: FloatArray | None,
    left_q: FloatArray | None,
    right_q: FloatArray | None,
    timestamps: FloatArray,
    fps: float,
    config: SegmentConfig,
) -> TorsoSegmentation:
    """Torso speed, torso activity and the torso-only mask of one episode."""
    t = timestamps.shape[0]
    if torso is None:
        none = np.zeros(t, bool)
        return TorsoSegmentation(np.zeros(t), none, None, None, none)
    speed = joint_speed(torso, timestamps, fps, config)
    active = hysteresis_mask(
        speed, config.torso_theta_radps, refine=config.refine_boundaries, ratio=config.refine_ratio
    )
    # the arm-still test matters only where the torso moves
    moving = bool(active.any())
    ls = joint_speed(left_q, timestamps, fps, config) if left_q is not None and moving else None
    rs = joint_speed(right_q, timestamps, fps, config) if right_q is not None and moving else None
    only = torso_only_mask(active, ls, rs, config.arm_still_theta_radps)
    return TorsoSegmentation(speed, active, ls, rs, only)
