"""BEHAVIOR-1K challenge demonstrations: the per-episode annotation JSON and a shortcut to open the dataset.

An annotation file (``annotations/task-XXXX/episode_XXXXXXXX.json``) holds ``skill_annotation[]``
and ``primitive_annotation[]``; each entry has a description list (e.g. ``["pick up from"]``),
a type (navigation / uncoordinated / coordinated), object ids and ``frame_duration`` — one
``[start, end]`` frame interval, or a list of them when the skill was interrupted. Key names
follow the public BEHAVIOR-1K analysis scripts (``skill_description``, ``skill_type``,
``object_id``, ``manipulating_object_id``, ``frame_duration``); the primitive list uses the
``primitive_`` prefix, and unprefixed ``description``/``type`` keys are accepted too.
``frame_duration`` intervals are taken as half-open ``[start, end)`` frames.

:func:`read_reference` is the reader of the ``behavior_json`` reference source of a field mapping
(:class:`~phaselabel.datasets.lerobot.ReferenceReader`); :func:`open_behavior1k` opens a dataset with it.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from phaselabel.config import EpisodeConfig
from phaselabel.datasets.lerobot import LeRobotDataset, ReferenceReader, open_lerobot
from phaselabel.datasets.mapping import FieldMapping, ReferenceSpec
from phaselabel.episode import ReferenceAnnotation
from phaselabel.errors import DatasetError

__all__ = [
    "DEFAULT_KEYS",
    "READERS",
    "BehaviorAnnotation",
    "BehaviorAnnotationFile",
    "load_annotation_file",
    "open_behavior1k",
    "parse_annotations",
    "read_reference",
]

log = logging.getLogger(__name__)

#: Annotation list keys of the file and the reference level each becomes.
DEFAULT_KEYS: Mapping[str, str] = {"skill_annotation": "skill", "primitive_annotation": "primitive"}


@dataclass(frozen=True, kw_only=True)
class BehaviorAnnotation:
    """One skill or primitive of a BEHAVIOR-1K episode.

    Attributes:
        level: ``"skill"`` or ``"primitive"`` (the list it came from).
        descriptions: the description list, e.g. ``("pick up from",)``.
        type: navigation / uncoordinated / coordinated, where given.
        object_ids: the object ids it involves, in file order (nested lists flattened).
        manipulating_object_ids: ids of the manipulated objects, where given.
        intervals: half-open ``[start, end)`` frame intervals (several when interrupted).
    """

    level: str
    descriptions: tuple[str, ...]
    type: str | None = None
    object_ids: tuple[str, ...] = ()
    manipulating_object_ids: tuple[str, ...] = ()
    intervals: tuple[tuple[int, int], ...] = ()

    @property
    def text(self) -> str:
        """Readable text: the descriptions and the objects, e.g. ``"pick up from (box_1, table_2)"``."""
        desc = "; ".join(self.descriptions) or "(no description)"
        return f"{desc} ({', '.join(self.object_ids)})" if self.object_ids else desc

    def to_reference(self, timestamps: NDArray[np.float64], fps: float) -> list[ReferenceAnnotation]:
        """One :class:`ReferenceAnnotation` per interval, clipped to the episode's frames.

        Args:
            timestamps: (T,) episode timestamps, seconds.
            fps: frame rate, Hz (for the end of the last frame).
        """
        t = int(timestamps.shape[0])
        out = []
        for start, end in self.intervals:
            a, b = max(0, start), min(t, end)
            if b <= a:
                continue
            start_s = float(timestamps[a])
            end_s = float(timestamps[b]) if b < t else float(timestamps[-1] + 1.0 / fps)
            out.append(ReferenceAnnotation(start_s=start_s, end_s=end_s, text=self.text, level=self.level))
        return out


@dataclass(frozen=True, kw_only=True)
class BehaviorAnnotationFile:
    """The parsed annotation file of one episode.

    Attributes:
        task_name: the file's ``task_name``, where given.
        annotations: skills and primitives in file order.
        problems: entries that were skipped, with the reason (for logs).
    """

    task_name: str | None = None
    annotations: tuple[BehaviorAnnotation, ...] = ()
    problems: tuple[str, ...] = field(default=())

    @property
    def object_ids(self) -> tuple[str, ...]:
        """Every object id named by any annotation, first appearance first."""
        seen: dict[str, None] = {}
        for a in self.annotations:
            for o in (*a.object_ids, *a.manipulating_object_ids):
                seen.setdefault(o, None)
        return tuple(seen)

    def to_reference(self, timestamps: NDArray[np.float64], fps: float) -> list[ReferenceAnnotation]:
        """All intervals as reference annotations, sorted by start time then level."""
        refs = [r for a in self.annotations for r in a.to_reference(timestamps, fps)]
        return sorted(refs, key=lambda r: (r.start_s, r.level, r.end_s))


def _strings(value: object) -> list[str]:
    """Flatten a string, or a (nested) list of strings, to a list of strings."""
    if value is None:
        return []
    if isinstance(value, str):
        return [value] if value.strip() else []
    if isinstance(value, (int, float)):
        return [str(value)]
    if isinstance(value, list):
        return [s for item in value for s in _strings(item)]
    raise ValueError(f"expected text or a list of texts, got {type(value).__name__}")


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _intervals(value: object) -> list[tuple[int, int]]:
    """``[s, e]`` or ``[[s, e], ...]`` to a list of half-open frame intervals."""
    if isinstance(value, list) and len(value) == 2 and all(_is_int(v) for v in value):
        pairs: Sequence[object] = [value]
    elif isinstance(value, list) and value and all(isinstance(v, list) for v in value):
        pairs = value
    else:
        raise ValueError(f"frame_duration must be [start, end] or a list of such intervals, got {value!r}")
    out = []
    for pair in pairs:
        if not (isinstance(pair, list) and len(pair) == 2 and all(_is_int(v) for v in pair)):
            raise ValueError(f"frame_duration interval must be two integer frames, got {pair!r}")
        start, end = int(pair[0]), int(pair[1])
        if end < start or start < 0:
            raise ValueError(f"frame_duration interval [{start}, {end}] is not a valid frame range")
        out.append((start, end))
    return out


def _first(entry: Mapping[str, Any], keys: Iterable[str]) -> object:
    for k in keys:
        if k in entry:
            return entry[k]
    return None


def parse_annotations(
    data: Mapping[str, Any], *, keys: Mapping[str, str] = DEFAULT_KEYS, source: str = "annotation"
) -> BehaviorAnnotationFile:
    """Parse a BEHAVIOR-1K annotation document.

    A malformed entry is skipped and described in :attr:`BehaviorAnnotationFile.problems`;
    the other entries are kept.

    Args:
        data: the parsed JSON document.
        keys: annotation list key -> level (default ``skill_annotation`` -> ``skill``,
            ``primitive_annotation`` -> ``primitive``).
        source: name used in problem messages (the file).

    Raises:
        DatasetError: the document is not a JSON object, or a listed key is not a list.
    """
    if not isinstance(data, Mapping):
        raise DatasetError(f"annotation document must be a JSON object, got {type(data).__name__}", field=source)
    annotations: list[BehaviorAnnotation] = []
    problems: list[str] = []
    for key, level in keys.items():
        entries = data.get(key)
        if entries is None:
            continue
        if not isinstance(entries, list):
            raise DatasetError(f"{key} must be a list, got {type(entries).__name__}", field=f"{source}:{key}")
        prefix = key.removesuffix("_annotation")
        for i, entry in enumerate(entries):
            where = f"{source}: {key}[{i}]"
            if not isinstance(entry, Mapping):
                problems.append(f"{where}: not an object; skipped")
                continue
            try:
                if "frame_duration" not in entry:
                    raise ValueError("no frame_duration")
                intervals = _intervals(entry["frame_duration"])
                descriptions = _strings(_first(entry, (f"{prefix}_description", "description", "descriptions")))
                kind = _strings(_first(entry, (f"{prefix}_type", "type")))
                objects = _strings(_first(entry, ("object_id", "object_ids", "objects")))
                manipulated = _strings(_first(entry, ("manipulating_object_id", "manipulating_object_ids")))
            except ValueError as exc:
                problems.append(f"{where}: {exc}; skipped")
                continue
            annotations.append(
                BehaviorAnnotation(
                    level=level,
                    descriptions=tuple(descriptions),
                    type="; ".join(kind) or None,
                    object_ids=tuple(dict.fromkeys(objects)),
                    manipulating_object_ids=tuple(dict.fromkeys(manipulated)),
                    intervals=tuple(intervals),
                )
            )
    task_name = data.get("task_name")
    return BehaviorAnnotationFile(
        task_name=task_name if isinstance(task_name, str) else None,
        annotations=tuple(annotations),
        problems=tuple(problems),
    )


def load_annotation_file(path: str | Path, *, keys: Mapping[str, str] = DEFAULT_KEYS) -> BehaviorAnnotationFile:
    """Read and parse one annotation JSON file.

    Raises:
        DatasetError: the file cannot be read or is not valid JSON (naming the file).
    """
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise DatasetError(f"cannot read annotation file: {exc.strerror or exc}", field=str(p)) from None
    except json.JSONDecodeError as exc:
        raise DatasetError(f"annotation file is not valid JSON: {exc}", field=str(p)) from None
    parsed = parse_annotations(data, keys=keys, source=str(p))
    for problem in parsed.problems:
        log.warning("%s", problem)
    return parsed


def read_reference(path: Path, spec: ReferenceSpec) -> BehaviorAnnotationFile:
    """The ``behavior_json`` reference reader: one episode's annotation file, the lists named by ``spec.keys``.

    Raises:
        DatasetError: the file cannot be read or is not valid JSON (naming the file).
    """
    return load_annotation_file(path, keys=spec.keys)


READERS: Mapping[str, ReferenceReader] = {"behavior_json": read_reference}
"""The reference readers of this dataset, by mapping ``[[reference]]`` source."""


def open_behavior1k(
    root: str | Path, *, mapping: FieldMapping | None = None, config: EpisodeConfig | None = None
) -> LeRobotDataset:
    """Open a BEHAVIOR-1K dataset folder with the ``behavior1k`` profile (or ``mapping``) and its annotation files."""
    if mapping is not None:
        return open_lerobot(root, mapping=mapping, config=config, reference_readers=READERS)
    return open_lerobot(root, profile="behavior1k", config=config, reference_readers=READERS)
