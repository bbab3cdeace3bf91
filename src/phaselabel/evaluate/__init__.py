"""Evaluation tools (design §5): boundary agreement with references and ground truth, same-input stability
of the reasoner, and statistics of the human review."""

from __future__ import annotations

from phaselabel.evaluate.boundaries import (
    BoundaryScore,
    activity_iou,
    boundary_score,
    event_recall,
    hausdorff_s,
    phase_boundaries,
)
from phaselabel.evaluate.compare import CompareConfig, CompareReport, class_accuracy, compare_labels
from phaselabel.evaluate.review_stats import BootstrapConfig, ReviewStats, load_review, review_stats
from phaselabel.evaluate.stability import StabilityConfig, StabilityReport, stability_from_dir

__all__ = [
    "BootstrapConfig",
    "BoundaryScore",
    "CompareConfig",
    "CompareReport",
    "ReviewStats",
    "StabilityConfig",
    "StabilityReport",
    "activity_iou",
    "boundary_score",
    "class_accuracy",
    "compare_labels",
    "event_recall",
    "hausdorff_s",
    "load_review",
    "phase_boundaries",
    "review_stats",
    "stability_from_dir",
]
