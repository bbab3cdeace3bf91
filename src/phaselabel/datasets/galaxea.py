"""Galaxea Open-World Dataset (R1 Lite / R1 Pro) in LeRobot format: text conventions and a shortcut to open it.

Per-frame ``task_index`` (low-level subtask) and ``coarse_task_index`` (high-level instruction)
index ``meta/tasks.jsonl``, whose subtask texts are written ``中文@English``; ``null`` marks
frames without a subtask and ``qualified``/``unqualified`` are quality labels, not annotations.
The field mapping is the built-in ``galaxea`` profile (``profiles/galaxea.toml``).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

from phaselabel.config import EpisodeConfig
from phaselabel.datasets.lerobot import LeRobotDataset, open_lerobot
from phaselabel.datasets.mapping import FieldMapping

__all__ = ["NOT_ANNOTATIONS", "open_galaxea", "robot_variant", "split_bilingual"]

#: Texts (compared case-insensitively after stripping) that are not subtask annotations.
NOT_ANNOTATIONS: frozenset[str] = frozenset({"", "null", "none", "qualified", "unqualified"})


def split_bilingual(text: str, separator: str = "@") -> tuple[str, str]:
    """Split a ``中文@English`` text into its Chinese and English parts.

    Everything after the last separator is the English part; a text without a separator is
    taken as English (Chinese part empty).

    Examples:
        >>> split_bilingual("拿起杯子@Pick up the cup")
        ('拿起杯子', 'Pick up the cup')
        >>> split_bilingual("Pick up the cup")
        ('', 'Pick up the cup')
    """
    head, sep, tail = text.rpartition(separator)
    if not sep:
        return "", text.strip()
    return head.strip(), tail.strip()


def robot_variant(info: Mapping[str, Any]) -> Literal["R1 Lite", "R1 Pro"] | None:
    """``R1 Lite`` (6 arm joints) or ``R1 Pro`` (7) from ``meta/info.json``; ``None`` if not recognisable."""
    feature = (info.get("features") or {}).get("observation.state.left_arm")
    if not isinstance(feature, Mapping):
        return None
    shape = list(feature.get("shape") or [])
    if shape == [6]:
        return "R1 Lite"
    if shape == [7]:
        return "R1 Pro"
    return None


def open_galaxea(
    root: str | Path, *, mapping: FieldMapping | None = None, config: EpisodeConfig | None = None
) -> LeRobotDataset:
    """Open one Galaxea per-task LeRobot dataset folder with the ``galaxea`` profile (or ``mapping``)."""
    if mapping is not None:
        return open_lerobot(root, mapping=mapping, config=config)
    return open_lerobot(root, profile="galaxea", config=config)
