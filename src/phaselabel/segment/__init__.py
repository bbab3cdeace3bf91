"""Kinematic segmentation (design §2): one module per step, :func:`segment_episode` runs them all."""

from __future__ import annotations

from phaselabel.segment.gripper import GripperEvent, gripper_events
from phaselabel.segment.pipeline import Phase, Segmentation, build_phases, segment_episode

__all__ = ["GripperEvent", "Phase", "Segmentation", "build_phases", "gripper_events", "segment_episode"]
