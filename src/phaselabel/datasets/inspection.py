"""What a LeRobot dataset holds, for ``phaselabel inspect``: features, value ranges, the mapping and what is missing.

:func:`inspect_lerobot` reads ``meta/info.json``, the value range of every numeric feature (from
``meta/stats.json``, or from one episode where the statistics do not cover a feature) and the field
mapping (given, a built-in profile, or guessed by the ``generic`` profile), and lists what the mapping
does not give (:func:`~phaselabel.datasets.mapping.missing_parts`). The mapping is written as the
TOML that ``--mapping FILE`` reads (:func:`~phaselabel.datasets.mapping.mapping_to_toml`): saved and
passed back, it loads the same episodes as the guess.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from phaselabel.datasets.lerobot import LeRobotDataset, open_lerobot
from phaselabel.datasets.lerobot_meta import read_info, read_stats
from phaselabel.datasets.mapping import (
    FieldMapping,
    builtin_profile,
    guess_mapping,
    mapping_fix,
    mapping_to_toml,
    missing_parts,
    parse_mapping,
)
from phaselabel.datasets.names import feature_names
from phaselabel.errors import DatasetError

__all__ = ["DatasetInspection", "FeatureSummary", "inspect_lerobot"]

log = logging.getLogger(__name__)

_NUMERIC = frozenset({"float16", "float32", "float64", "int8", "int16", "int32", "int64", "uint8", "bool"})


@dataclass(frozen=True, kw_only=True)
class FeatureSummary:
    """One feature of ``meta/info.json``.

    Attributes:
        key: the feature key.
        dtype: its ``dtype`` (``float32``, ``video``, …).
        shape: its ``shape``.
        names: the names of its values (every form LeRobot writes, flattened), if any.
        minimum, maximum: per value, the smallest and largest value (numeric features whose range is known).
        range_from: where the range comes from (``meta/stats.json`` or ``episode N``), or ``None``.
        video: for a video feature, its ``info`` block (codec, size, fps) as written.
    """

    key: str
    dtype: str
    shape: tuple[Any, ...]
    names: tuple[str, ...] | None = None
    minimum: tuple[float, ...] | None = None
    maximum: tuple[float, ...] | None = None
    range_from: str | None = None
    video: Mapping[str, Any] | None = None


@dataclass(frozen=True, kw_only=True)
class DatasetInspection:
    """A LeRobot dataset as ``phaselabel inspect`` shows it.

    Attributes:
        root: the dataset folder.
        version, robot_type, fps: from ``meta/info.json``.
        n_episodes: episodes listed in the metadata.
        features: every feature, in ``meta/info.json`` order.
        mapping: the mapping given or guessed; ``None`` when none could be guessed.
        mapping_from: ``given (ORIGIN)``, ``profile NAME`` or ``guessed by the generic profile``.
        notes: the guesses made and other remarks.
        error: why no mapping could be guessed (with what to do next), when ``mapping`` is ``None``.
        missing: what the mapping does not give, one line each.
    """

    root: Path
    version: str
    robot_type: str
    fps: float
    n_episodes: int
    features: tuple[FeatureSummary, ...]
    mapping: FieldMapping | None
    mapping_from: str
    notes: tuple[str, ...]
    error: str | None
    missing: tuple[str, ...]

    def mapping_toml(self) -> str:
        """The mapping as a TOML file for ``--mapping FILE`` (the notes as comments); a commented skeleton if none."""
        if self.mapping is not None:
            header = [
                f"field mapping of {self.root}, {self.mapping_from}; written by phaselabel inspect",
                "pass it with: phaselabel segment|label DATASET --mapping FILE",
                *(f"- {n}" for n in self.notes),
            ]
            return mapping_to_toml(self.mapping, header=header)
        lines = [
            f"# no field mapping could be guessed for {self.root}:",
            *(f"#   {line}" for line in (self.error or "").splitlines()),
            "# fill in at least one arm (end-effector position or joint positions) and remove the leading '#'.",
            "# e.g. (columns and slices of this dataset's features are listed by phaselabel inspect):",
        ]
        vector = next((f for f in self.features if f.dtype in _NUMERIC and f.key.startswith("observation")), None)
        column = vector.key if vector is not None else "observation.state"
        lines += [
            "#",
            "# [left_arm_q]",
            f'# column = "{column}"',
            "# slice = [0, 7]",
            '# unit = "rad"',
            "#",
            "# [left_gripper]",
            '# column = "action"',
            "# slice = [7, 8]",
            "# closed = 0.0",
            "# open = 1.0",
        ]
        return "\n".join(lines) + "\n"

    def to_text(self) -> str:
        """Everything, as readable lines: dataset, features with ranges, mapping notes, what is missing, the TOML."""
        lines = [
            f"LeRobot dataset {self.root.name!r} ({self.version}) at {self.root}",
            f"  robot: {self.robot_type or 'unknown'}; fps {self.fps:g}; {self.n_episodes} episodes",
            "features:",
        ]
        for f in self.features:
            lines.extend(_feature_lines(f))
        lines.append(f"mapping: {self.mapping_from}")
        if self.error is not None:
            lines.append(f"  cannot guess a mapping: {self.error}")
        lines.extend(f"  - {n}" for n in self.notes)
        if self.mapping is not None:
            lines.append("missing:" + ("" if self.missing else " nothing"))
            lines.extend(f"  - {m}" for m in self.missing)
        lines.append("mapping TOML (save it with --out FILE, pass it back with --mapping FILE):")
        lines.extend("  " + line if line else "" for line in self.mapping_toml().splitlines())
        return "\n".join(lines)


def _feature_lines(f: FeatureSummary) -> list[str]:
    shape = "×".join(str(s) for s in f.shape)
    if f.dtype == "video":
        info = f.video or {}
        extra = ", ".join(
            str(v) for v in (info.get("video.codec"), info.get("video.fps") and f"{info['video.fps']} fps") if v
        )
        return [f"  {f.key}  video {shape}" + (f" ({extra})" if extra else "")]
    head = f"  {f.key}  {f.dtype} [{shape}]"
    if f.range_from:
        head += f"  (ranges from {f.range_from})"
    elif f.dtype in _NUMERIC:
        head += "  (no range known)"
    lines = [head]
    width = len(f.minimum) if f.minimum is not None else len(f.names) if f.names is not None else 0
    for i in range(width):
        name = f.names[i] if f.names is not None and i < len(f.names) else ""
        rng = ""
        if f.minimum is not None and f.maximum is not None:
            rng = f"{f.minimum[i]:.4g} … {f.maximum[i]:.4g}"
        lines.append(f"      {i:>3}  {name:<32} {rng}".rstrip())
    return lines


def _ranges(
    dataset: LeRobotDataset, features: Mapping[str, Any], stats: Mapping[str, Any]
) -> dict[str, tuple[tuple[float, ...], tuple[float, ...], str]]:
    """``(min, max, source)`` per numeric feature: ``meta/stats.json``, else the first episode's own values."""
    out: dict[str, tuple[tuple[float, ...], tuple[float, ...], str]] = {}
    need: list[str] = []
    for key, feat in features.items():
        if not isinstance(feat, Mapping) or str(feat.get("dtype")) not in _NUMERIC:
            continue
        entry = stats.get(key)
        try:
            lo = np.asarray(entry["min"], dtype=np.float64).reshape(-1) if isinstance(entry, Mapping) else None
            hi = np.asarray(entry["max"], dtype=np.float64).reshape(-1) if isinstance(entry, Mapping) else None
        except (KeyError, TypeError, ValueError):
            lo = hi = None
        if lo is not None and hi is not None and lo.shape == hi.shape and lo.size:
            out[key] = (tuple(float(v) for v in lo), tuple(float(v) for v in hi), "meta/stats.json")
        else:
            need.append(key)
    if need and dataset.indices():
        first = dataset.indices()[0]
        try:
            values = dataset.read_columns(first, need)
        except DatasetError as exc:
            log.warning("%s: value ranges from episode %d not read: %s", dataset.name, first, exc)
            values = {}
        for key, v in values.items():
            with np.errstate(all="ignore"):
                lo, hi = np.nanmin(v, axis=0), np.nanmax(v, axis=0)
            out[key] = (tuple(float(x) for x in lo), tuple(float(x) for x in hi), f"episode {first}")
    return out


def inspect_lerobot(
    root: str | Path, *, mapping: FieldMapping | None = None, profile: str | None = None
) -> DatasetInspection:
    """Inspect a LeRobot dataset folder: features, value ranges, the mapping (given or guessed), what is missing.

    Unlike :func:`~phaselabel.datasets.lerobot.open_lerobot`, a mapping that cannot be guessed is not an
    error here: the inspection says why (``error``) and :meth:`DatasetInspection.mapping_toml` gives a
    skeleton to fill in.

    Args:
        root: the dataset folder.
        mapping: a field mapping to check instead of the guess.
        profile: a built-in profile instead (``galaxea``, ``behavior1k``; ``generic`` is the guess).

    Raises:
        DatasetError: the folder is not a LeRobot dataset (no or bad ``meta/info.json``, no episode list).
    """
    path = Path(root)
    name = path.resolve().name or str(path)
    info = read_info(path, name)
    stats = read_stats(path)
    features: Mapping[str, Any] = info.get("features") or {}
    notes: list[str] = []
    error: str | None = None
    chosen: FieldMapping | None = mapping
    source = f"given ({mapping.origin})" if mapping is not None else "given"
    if chosen is None and profile not in (None, "generic"):
        assert profile is not None
        chosen, source = builtin_profile(profile), f"profile {profile}"
    elif chosen is None:
        source = "guessed by the generic profile"
        try:
            chosen, notes = guess_mapping(info, stats=stats)
        except DatasetError as exc:
            error = exc.problem + f" ({mapping_fix(str(path))})"
    reading = chosen
    if reading is None:
        # A placeholder mapping, only to find the data files (it reads nothing by itself).
        column = next((k for k, f in features.items() if isinstance(f, Mapping) and f.get("dtype") in _NUMERIC), "x")
        reading = parse_mapping({"right_arm_q": {"column": column}}, origin="inspect (no mapping)")
    dataset = open_lerobot(path, mapping=reading)
    if chosen is not None:
        notes = [*notes, *(n for n in dataset.notes if n not in notes)]
    ranges = _ranges(dataset, features, stats)
    summaries = []
    for key, feat in features.items():
        if not isinstance(feat, Mapping):
            continue
        dtype = str(feat.get("dtype"))
        shape = tuple(feat.get("shape") or ())
        names = feature_names(feat.get("names")) if dtype != "video" else None
        lo, hi, where = ranges.get(key, (None, None, None))
        summaries.append(
            FeatureSummary(
                key=key,
                dtype=dtype,
                shape=shape,
                names=tuple(names) if names is not None else None,
                minimum=lo,
                maximum=hi,
                range_from=where,
                video=feat.get("info") if dtype == "video" and isinstance(feat.get("info"), Mapping) else None,
            )
        )
    return DatasetInspection(
        root=path,
        version=str(info.get("codebase_version") or ""),
        robot_type=str(info.get("robot_type") or ""),
        fps=float(info.get("fps") or 0.0),
        n_episodes=len(dataset.indices()),
        features=tuple(summaries),
        mapping=chosen,
        mapping_from=source,
        notes=tuple(notes),
        error=error,
        missing=tuple(missing_parts(chosen)) if chosen is not None else (),
    )
