"""Where every output lives: the run folder's layout (design §7), in one place.

Every writer and reader (segment, label, reason, stability, review, compare, batch) names its files
through this module, so the layout changes here or nowhere::

    DIR/
      manifest.json  run_summary.json  labels.jsonl  labels.csv
      episode_{index:06d}/
        phases.json  reasoning.json  streams.json  labels.eaf  truth.json  figures (*.png)
"""

from __future__ import annotations

import re
from pathlib import Path

__all__ = [
    "EAF_FILE",
    "LABELS_CSV",
    "LABELS_JSONL",
    "MANIFEST_FILE",
    "PHASES_FILE",
    "REASONING_FILE",
    "RUN_SUMMARY_FILE",
    "STREAMS_FILE",
    "TRUTH_FILE",
    "episode_dir",
    "episode_dir_name",
    "episode_index_of",
    "reason_summary_file_name",
    "reasoning_file_name",
    "summary_file_name",
]

PHASES_FILE = "phases.json"
"""The kinematic phases of one episode."""
REASONING_FILE = "reasoning.json"
"""The raw per-phase answers of one episode (repeat 0)."""
STREAMS_FILE = "streams.json"
"""The three label streams of one episode; written last, so its presence marks the episode done."""
EAF_FILE = "labels.eaf"
"""The ELAN file of one episode."""
TRUTH_FILE = "truth.json"
"""Exact ground truth of a synthetic episode."""
RUN_SUMMARY_FILE = "run_summary.json"
"""What a run did for one dataset."""
MANIFEST_FILE = "manifest.json"
"""What a run set out to do."""
LABELS_JSONL = "labels.jsonl"
"""Every row of every episode, one JSON object per line."""
LABELS_CSV = "labels.csv"
"""Every row of every episode, as CSV."""

_EPISODE_DIR = re.compile(r"^episode_(\d{6,})$")


def episode_dir_name(index: int) -> str:
    """The folder name of episode ``index``: ``episode_{index:06d}``."""
    if isinstance(index, bool) or not isinstance(index, int) or index < 0:
        raise ValueError(f"episode index must be an integer >= 0, got {index!r}")
    return f"episode_{index:06d}"


def episode_dir(out_dir: str | Path, index: int) -> Path:
    """Output folder of one episode, ``DIR/episode_{index:06d}``."""
    return Path(out_dir) / episode_dir_name(index)


def episode_index_of(name: str) -> int | None:
    """The episode index of a folder named ``episode_NNNNNN``, or None for any other name."""
    m = _EPISODE_DIR.match(name)
    return int(m.group(1)) if m else None


def _repeat_name(stem: str, repeat: int) -> str:
    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 0:
        raise ValueError(f"repeat must be an integer >= 0, got {repeat!r}")
    return f"{stem}.json" if repeat == 0 else f"{stem}_repeat{repeat}.json"


def reasoning_file_name(repeat: int = 0) -> str:
    """``reasoning.json`` for the normal run (repeat 0), ``reasoning_repeat{K}.json`` for stability repeats."""
    return _repeat_name("reasoning", repeat)


def reason_summary_file_name(repeat: int = 0) -> str:
    """``reason_summary.json`` for the normal run (repeat 0), ``reason_summary_repeat{K}.json`` for repeats."""
    return _repeat_name("reason_summary", repeat)


def summary_file_name(stage: str, repeat: int = 0) -> str:
    """The run summary of a stage: ``run_summary.json`` (``segment``, ``label``), ``reason_summary.json``
    (``reason``; ``reason_summary_repeat{K}.json`` for stability repeats, so they do not overwrite it)."""
    return reason_summary_file_name(repeat) if stage == "reason" else RUN_SUMMARY_FILE
