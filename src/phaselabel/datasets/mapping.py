"""Field mappings: which dataset column (and slice, unit, range) is each stream of the Episode record.

A mapping is a TOML file; every top-level table is one Episode stream::

    name = "my-robot"

    [right_arm_q]                    # (T, k) arm joint positions
    column = "observation.state"     # or a list of candidate columns: the first one present wins
    slice = [0, 5]                   # [start, end) of the vector, Python-style
    unit = "deg"                     # converted to rad

    [right_gripper]                  # (T,) gripper command, normalised to 0 = closed ... 1 = open
    column = "action"
    slice = [5, 6]
    closed = 0.0                     # raw value when fully closed
    open = 100.0                     # raw value when fully open

    [cameras]
    head = "observation.images.top"

    [[reference]]                    # the dataset's own annotations (comparison only)
    column = "task_index"
    level = "subtask"

Units are converted to SI on load: positions ``m``/``cm``/``mm`` to metres, angles ``deg``/``rad``
to radians (for ``base_velocity`` the same names mean per second). Gripper commands are
normalised with ``(v - closed) / (open - closed)``; values slightly outside [0, 1] are clipped
with :attr:`phaselabel.config.EpisodeConfig.gripper_range_tolerance`. Quaternions are stored
``x, y, z, w``.

Built-in profiles live as TOML files beside this module (:data:`PROFILES`); ``generic`` is not a
file but :func:`guess_mapping`, which guesses a mapping from ``meta/info.json`` feature names and
returns a note for every guess. A single-arm dataset is always mapped to the **right** arm.
"""

from __future__ import annotations

import logging
import math
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from phaselabel._shared.arrays import FloatArray
from phaselabel.errors import ConfigError, DatasetError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "PROFILES",
    "SINGLE_ARM",
    "STREAMS",
    "STREAM_KINDS",
    "CameraSpec",
    "FieldMapping",
    "ObjectSpec",
    "PathSpec",
    "ReferenceSpec",
    "StreamShapeError",
    "StreamSpec",
    "TaskSpec",
    "builtin_profile",
    "guess_mapping",
    "load_mapping",
    "parse_mapping",
]

log = logging.getLogger(__name__)

StreamKind = Literal["position", "quaternion", "joints", "gripper", "gripper_state", "base_velocity", "base_pose"]

#: Every Episode stream a mapping may fill, with its kind.
STREAM_KINDS: dict[str, StreamKind] = {
    "left_ee": "position",
    "right_ee": "position",
    "left_ee_quat": "quaternion",
    "right_ee_quat": "quaternion",
    "left_arm_q": "joints",
    "right_arm_q": "joints",
    "left_gripper": "gripper",
    "right_gripper": "gripper",
    "left_gripper_state": "gripper_state",
    "right_gripper_state": "gripper_state",
    "base_velocity": "base_velocity",
    "base_pose": "base_pose",
    "torso": "joints",
}
STREAMS: tuple[str, ...] = tuple(STREAM_KINDS)

#: Built-in profile names: two TOML files and the guessing ``generic`` profile.
PROFILES: tuple[str, ...] = ("galaxea", "behavior1k", "generic")

#: The arm a single-arm dataset is mapped to.
SINGLE_ARM: Literal["right"] = "right"

_LENGTH_TO_M = {"m": 1.0, "cm": 0.01, "mm": 0.001}
_ANGLE_TO_RAD = {"rad": 1.0, "deg": math.pi / 180.0}
#: Width of the selected values each kind needs (after ``slice``, before ``reduce``); None = any.
_KIND_WIDTH: dict[StreamKind, int | None] = {
    "position": 3,
    "quaternion": 4,
    "joints": None,
    "gripper": 1,
    "gripper_state": 1,
    "base_velocity": 3,
    "base_pose": 3,
}
_UNITS_BY_KIND: dict[StreamKind, frozenset[str]] = {
    "position": frozenset(_LENGTH_TO_M),
    "joints": frozenset(_ANGLE_TO_RAD),
    "base_velocity": frozenset(_LENGTH_TO_M),
    "base_pose": frozenset(_LENGTH_TO_M),
}


class StreamShapeError(ValueError):
    """The values read for a stream do not fit its mapping (width, slice); the caller adds dataset context."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class StreamSpec(_Model):
    """Where one Episode stream comes from and how its raw values become SI values.

    Which options apply depends on the stream (see :data:`STREAM_KINDS`): ``unit`` for positions
    (m, cm, mm), joints (rad, deg) and the base's linear part; ``angle_unit`` for the base's yaw;
    ``closed``/``open`` for gripper commands; ``quat_order`` for quaternions; ``reduce`` for
    grippers given as several finger values.
    """

    column: str | list[str] = Field(
        description="parquet column, or candidate columns of which the first one present is used"
    )
    slice: tuple[int, int] | None = Field(
        default=None, description="[start, end) of the column's vector (end exclusive); whole column if absent"
    )
    width: int | list[int] | None = Field(
        default=None,
        description="accepted number(s) of values after slicing, e.g. [6, 7] for R1 Lite / R1 Pro arm joints",
    )
    column_width: int | list[int] | None = Field(
        default=None, description="accepted width(s) of the whole column before slicing (guards the slice offsets)"
    )
    unit: Literal["m", "cm", "mm", "rad", "deg"] | None = Field(
        default=None,
        description="unit of the raw values: m/cm/mm for positions and the base's x, y (per second for "
        "base_velocity), rad/deg for joints; converted to m and rad",
    )
    angle_unit: Literal["rad", "deg"] | None = Field(
        default=None, description="unit of the base's yaw (base_pose) or yaw rate (base_velocity); converted to rad"
    )
    closed: float | None = Field(default=None, description="gripper command: raw value when fully closed")
    open: float | None = Field(default=None, description="gripper command: raw value when fully open")
    quat_order: Literal["xyzw", "wxyz"] | None = Field(
        default=None, description="quaternion component order in the data; stored as x, y, z, w"
    )
    reduce: Literal["mean", "sum"] | None = Field(
        default=None, description="gripper given as several values (e.g. two finger positions): combine them"
    )
    optional: bool = Field(default=False, description="skip the stream (logged) when no candidate column exists")

    @field_validator("column")
    @classmethod
    def _columns_not_empty(cls, value: str | list[str]) -> str | list[str]:
        names = [value] if isinstance(value, str) else value
        if not names or any(not n.strip() for n in names):
            raise ValueError("must name at least one non-empty column")
        return value

    @field_validator("slice")
    @classmethod
    def _slice_ordered(cls, value: tuple[int, int] | None) -> tuple[int, int] | None:
        if value is not None and not 0 <= value[0] < value[1]:
            raise ValueError(f"must be [start, end) with 0 <= start < end, got {list(value)}")
        return value

    @field_validator("width", "column_width")
    @classmethod
    def _widths_positive(cls, value: int | list[int] | None) -> int | list[int] | None:
        widths = [] if value is None else [value] if isinstance(value, int) else value
        if value is not None and (not widths or any(w < 1 for w in widths)):
            raise ValueError(f"must be a positive integer or a non-empty list of them, got {value!r}")
        return value

    @model_validator(mode="after")
    def _closed_open(self) -> StreamSpec:
        if (self.closed is None) != (self.open is None):
            raise ValueError("'closed' and 'open' must be given together")
        if self.closed is not None and self.open is not None:
            if not (math.isfinite(self.closed) and math.isfinite(self.open)):
                raise ValueError(f"'closed' and 'open' must be finite, got {self.closed!r} and {self.open!r}")
            if self.closed == self.open:
                raise ValueError(f"'closed' and 'open' must differ (both {self.closed!r})")
        return self

    # ------------------------------------------------------------------ access
    @property
    def candidates(self) -> tuple[str, ...]:
        """Candidate columns in order of preference."""
        return (self.column,) if isinstance(self.column, str) else tuple(self.column)

    def accepted_widths(self, kind: StreamKind) -> tuple[int, ...] | None:
        """Accepted widths of the selected values (``None``: any)."""
        if self.width is not None:
            return (self.width,) if isinstance(self.width, int) else tuple(self.width)
        need = _KIND_WIDTH[kind]
        if kind in ("gripper", "gripper_state") and self.reduce is not None:
            return None
        return None if need is None else (need,)

    def describe(self, column: str | None = None) -> str:
        """Readable source, e.g. ``observation.state[0:5] (deg)``."""
        col = column or " | ".join(self.candidates)
        text = col + (f"[{self.slice[0]}:{self.slice[1]}]" if self.slice else "")
        extras: list[str] = [u for u in (self.unit, self.angle_unit) if u]
        if self.closed is not None:
            extras.append(f"closed {self.closed:g}, open {self.open:g}")
        if self.quat_order:
            extras.append(self.quat_order)
        if self.reduce:
            extras.append(self.reduce)
        return text + (f" ({', '.join(extras)})" if extras else "")

    # ------------------------------------------------------------------ conversion
    def extract(self, stream: str, values: FloatArray) -> FloatArray:
        """Select, convert and normalise one stream from a column's values.

        Args:
            stream: the Episode stream name (decides the kind).
            values: (T, w) raw column values (a scalar column is (T, 1)).

        Returns:
            SI values: (T,) for grippers, else (T, k).

        Raises:
            StreamShapeError: the column is narrower than the slice, or the selected width is not accepted.
        """
        kind = STREAM_KINDS[stream]
        width = values.shape[1]
        if self.column_width is not None:
            ok = (self.column_width,) if isinstance(self.column_width, int) else tuple(self.column_width)
            if width not in ok:
                raise StreamShapeError(f"column has {width} values per frame, the mapping expects {_or(ok)}")
        sel = values
        if self.slice is not None:
            start, end = self.slice
            if end > width:
                raise StreamShapeError(
                    f"column has {width} values per frame but the mapping slices [{start}:{end}] (needs {end})"
                )
            sel = values[:, start:end]
        accepted = self.accepted_widths(kind)
        if accepted is not None and sel.shape[1] not in accepted:
            where = f"slice [{self.slice[0]}:{self.slice[1]}] of the column" if self.slice else "the column"
            raise StreamShapeError(
                f"{where} has {sel.shape[1]} values per frame, {stream} needs {_or(accepted)}"
                + (" (set 'reduce' to combine several gripper values)" if kind.startswith("gripper") else "")
            )
        out = np.array(sel, dtype=np.float64)
        if kind in ("gripper", "gripper_state"):
            if self.reduce == "sum":
                out = out.sum(axis=1, keepdims=True)
            elif self.reduce == "mean":
                out = out.mean(axis=1, keepdims=True)
        if kind in ("position", "joints") and self.unit is not None:
            out *= _LENGTH_TO_M[self.unit] if kind == "position" else _ANGLE_TO_RAD[self.unit]
        elif kind in ("base_velocity", "base_pose"):
            out[:, :2] *= _LENGTH_TO_M[self.unit or "m"]
            out[:, 2] *= _ANGLE_TO_RAD[self.angle_unit or "rad"]
        elif kind == "quaternion" and self.quat_order == "wxyz":
            out = out[:, [1, 2, 3, 0]]
        if kind == "gripper" and self.closed is not None and self.open is not None:
            out = (out - self.closed) / (self.open - self.closed)
        return out[:, 0] if kind in ("gripper", "gripper_state") else out


def _or(values: Sequence[int]) -> str:
    return " or ".join(str(v) for v in values)


class CameraSpec(_Model):
    """Video feature keys of the three cameras the reasoner uses (each optional)."""

    head: str | None = Field(default=None, description="video feature of the head (or scene) camera")
    left_wrist: str | None = Field(default=None, description="video feature of the left wrist camera")
    right_wrist: str | None = Field(default=None, description="video feature of the right wrist camera")

    def items(self) -> list[tuple[str, str]]:
        """``(camera name, video key)`` of the mapped cameras."""
        pairs = (("head", self.head), ("left_wrist", self.left_wrist), ("right_wrist", self.right_wrist))
        return [(name, key) for name, key in pairs if key]


class ReferenceSpec(_Model):
    """One layer of the dataset's own annotations, read for comparison only.

    ``source = "column"``: a per-frame column; every run of equal values is one interval, its text
    the value itself (``lookup = "value"``) or the dataset's task text with that index
    (``lookup = "tasks"``, e.g. Galaxea's ``task_index``). ``source = "behavior_json"``: the
    BEHAVIOR-1K annotation file (``paths.annotation``) with its ``skill_annotation`` and
    ``primitive_annotation`` lists (levels ``skill`` and ``primitive``).
    """

    source: Literal["column", "behavior_json"] = Field(default="column", description="where the annotation is")
    column: str | None = Field(default=None, description="per-frame column (source 'column')")
    lookup: Literal["tasks", "value"] = Field(
        default="tasks", description="'tasks': values index the dataset's task table; 'value': values are the text"
    )
    split: str | None = Field(
        default=None, description="separator of bilingual texts; the part after the last one is kept (Galaxea '@')"
    )
    level: str = Field(default="subtask", description="annotation layer name given to every interval (column)")
    keys: dict[str, str] = Field(
        default_factory=lambda: {"skill_annotation": "skill", "primitive_annotation": "primitive"},
        description="behavior_json: annotation list keys of the file and the level each becomes",
    )
    ignore: list[str] = Field(
        default_factory=list, description="texts (compared case-insensitively) that mark 'no annotation'"
    )

    @model_validator(mode="after")
    def _column_needed(self) -> ReferenceSpec:
        if self.source == "column" and not self.column:
            raise ValueError("a 'column' reference needs 'column'")
        return self


class TaskSpec(_Model):
    """Where the episode's task text comes from."""

    from_level: str | None = Field(
        default=None,
        description="take the task text from the first reference interval of this level (Galaxea 'task'); "
        "otherwise the episode's tasks in the dataset metadata",
    )


class PathSpec(_Model):
    """File path templates, overriding ``meta/info.json`` (Python ``str.format`` fields as in LeRobot)."""

    data: str | None = Field(default=None, description="data parquet template, e.g. 'data/chunk-{episode_chunk:03d}/…'")
    video: str | None = Field(default=None, description="video template with {video_key}")
    annotation: str | None = Field(default=None, description="per-episode annotation file template (BEHAVIOR-1K)")
    chunks_size: int | None = Field(default=None, ge=1, description="episodes per chunk: episode_chunk = index // it")


class ObjectSpec(_Model):
    """The task-relevant object inventory O."""

    names: list[str] = Field(default_factory=list, description="fixed object names for every episode")
    from_annotation: bool = Field(default=False, description="add the object ids named in the annotation file")


class FieldMapping(_Model):
    """For every Episode stream, where it is in a dataset; plus cameras, annotations, paths and objects.

    Every stream is optional; at least one arm needs an end-effector position or joint positions.
    """

    name: str = Field(default="custom", description="mapping name shown in outputs")
    description: str = Field(default="", description="free text")
    origin: str = Field(default="", description="where the mapping came from (file, built-in profile, guess)")
    left_ee: StreamSpec | None = Field(default=None, description="(T, 3) left end-effector position; unit m|cm|mm")
    right_ee: StreamSpec | None = Field(default=None, description="(T, 3) right end-effector position; m|cm|mm")
    left_ee_quat: StreamSpec | None = Field(default=None, description="(T, 4) left end-effector quaternion")
    right_ee_quat: StreamSpec | None = Field(default=None, description="(T, 4) right end-effector quaternion")
    left_arm_q: StreamSpec | None = Field(default=None, description="(T, k) left arm joint positions; rad|deg")
    right_arm_q: StreamSpec | None = Field(default=None, description="(T, k) right arm joint positions; rad|deg")
    left_gripper: StreamSpec | None = Field(default=None, description="(T,) left gripper command; closed/open raw")
    right_gripper: StreamSpec | None = Field(default=None, description="(T,) right gripper command; closed/open")
    left_gripper_state: StreamSpec | None = Field(default=None, description="(T,) measured left gripper, raw units")
    right_gripper_state: StreamSpec | None = Field(default=None, description="(T,) measured right gripper, raw")
    base_velocity: StreamSpec | None = Field(
        default=None, description="(T, 3) robot-frame forward, lateral (m/s|cm/s|mm/s), yaw rate (rad/s|deg/s)"
    )
    base_pose: StreamSpec | None = Field(default=None, description="(T, 3) planar x, y (m|cm|mm), yaw (rad|deg)")
    torso: StreamSpec | None = Field(default=None, description="(T, k) torso joint positions; rad|deg")
    cameras: CameraSpec = Field(default_factory=CameraSpec, description="camera video features")
    reference: list[ReferenceSpec] = Field(default_factory=list, description="the dataset's own annotations")
    task: TaskSpec = Field(default_factory=TaskSpec, description="task text source")
    paths: PathSpec = Field(
        default_factory=PathSpec, description="path templates tried when the files info.json names do not exist"
    )
    objects: ObjectSpec = Field(default_factory=ObjectSpec, description="object inventory")

    @model_validator(mode="after")
    def _check(self) -> FieldMapping:
        for stream, spec in self.streams().items():
            kind = STREAM_KINDS[stream]
            if spec.unit is not None and spec.unit not in _UNITS_BY_KIND.get(kind, frozenset()):
                allowed = sorted(_UNITS_BY_KIND.get(kind, frozenset()))
                raise _KeyError(
                    f"{stream}.unit",
                    f"{spec.unit!r} is not a unit of a {kind} stream"
                    + (f" (use one of {', '.join(allowed)})" if allowed else " (it takes no unit)"),
                )
            if spec.angle_unit is not None and kind not in ("base_velocity", "base_pose"):
                raise _KeyError(f"{stream}.angle_unit", "only base_velocity and base_pose take an angle_unit")
            if spec.closed is not None and kind != "gripper":
                raise _KeyError(f"{stream}.closed", "only gripper commands take closed/open values")
            if spec.quat_order is not None and kind != "quaternion":
                raise _KeyError(f"{stream}.quat_order", "only quaternion streams take a quat_order")
            if spec.reduce is not None and kind not in ("gripper", "gripper_state"):
                raise _KeyError(f"{stream}.reduce", "only gripper streams take 'reduce'")
        if not any(getattr(self, s) is not None for s in ("left_ee", "right_ee", "left_arm_q", "right_arm_q")):
            raise _KeyError(
                "left_ee/right_ee/left_arm_q/right_arm_q",
                "the mapping gives no arm signal: map at least one arm's end-effector position or joint positions",
            )
        if self.task.from_level is not None and self.task.from_level not in self.reference_levels():
            raise _KeyError("task.from_level", f"no [[reference]] has level {self.task.from_level!r}")
        return self

    def reference_levels(self) -> set[str]:
        """Every annotation level the references produce."""
        levels: set[str] = set()
        for r in self.reference:
            levels.update(r.keys.values() if r.source == "behavior_json" else (r.level,))
        return levels

    def streams(self) -> dict[str, StreamSpec]:
        """The mapped streams, in :data:`STREAMS` order."""
        out: dict[str, StreamSpec] = {}
        for s in STREAMS:
            spec = getattr(self, s)
            if spec is not None:
                out[s] = spec
        return out

    def restricted_to(self, available: Sequence[str]) -> tuple[FieldMapping, list[str]]:
        """A copy without the streams, cameras and references whose columns are all absent, and notes on each."""
        have = set(available)
        drop: dict[str, Any] = {}
        notes: list[str] = []
        for stream, spec in self.streams().items():
            if not any(c in have for c in spec.candidates):
                drop[stream] = None
                notes.append(f"{stream}: none of {', '.join(spec.candidates)} in the dataset; not mapped")
        cams = {}
        for cam, key in self.cameras.items():
            if key in have:
                cams[cam] = key
            else:
                notes.append(f"camera {cam}: {key} not in the dataset; not mapped")
        refs = [r for r in self.reference if r.source != "column" or r.column in have]
        for r in self.reference:
            if r not in refs:
                notes.append(f"reference {r.level}: column {r.column} not in the dataset; not mapped")
        task = self.task
        if task.from_level is not None and all(
            task.from_level not in (r.keys.values() if r.source == "behavior_json" else (r.level,)) for r in refs
        ):
            task = TaskSpec()
        data = self.model_dump(exclude_none=True)
        for stream in drop:
            data.pop(stream, None)
        data["cameras"] = cams
        data["reference"] = [r.model_dump() for r in refs]
        data["task"] = task.model_dump(exclude_none=True)
        return parse_mapping(data, origin=self.origin or self.name), notes


class _KeyError(ValueError):
    """A mapping-level validation problem at one key (becomes part of a ConfigError)."""

    def __init__(self, key: str, problem: str) -> None:
        super().__init__(f"{key}: {problem}")
        self.key = key
        self.problem = problem


# ---------------------------------------------------------------------- loading
def parse_mapping(data: Mapping[str, Any], *, origin: str) -> FieldMapping:
    """Validate a mapping given as a dict (parsed TOML).

    Args:
        data: the mapping's tables and keys.
        origin: the file (or profile) it came from, used in error messages and kept on the mapping.

    Raises:
        ConfigError: naming the origin, the key and the problem for every invalid value.
    """
    content = dict(data)
    content.setdefault("origin", origin)
    try:
        return FieldMapping.model_validate(content)
    except ValidationError as exc:
        problems = []
        for err in exc.errors():
            loc = ".".join(str(p) for p in err["loc"]) or "(top level)"
            msg = err["msg"].removeprefix("Value error, ")
            cause = (err.get("ctx") or {}).get("error")
            if isinstance(cause, _KeyError):
                loc = ".".join(p for p in (loc if err["loc"] else "", cause.key) if p)
                msg = cause.problem
            if err["type"] == "extra_forbidden":
                msg = "unknown key" + (f" (streams: {', '.join(STREAMS)})" if len(err["loc"]) == 1 else "")
            elif "input" in err and err["type"] not in ("missing", "value_error", "assertion_error"):
                msg += f" (got {err['input']!r})"
            problems.append(f"key '{loc}': {msg}")
        raise ConfigError(f"field mapping {origin}: " + "; ".join(problems)) from None


def load_mapping(path: str | Path) -> FieldMapping:
    """Read and validate a field mapping TOML file.

    Raises:
        ConfigError: the file is missing, is not valid TOML, or has an invalid key (file and key named).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"field mapping {p}: cannot read the file ({exc.strerror or exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"field mapping {p}: not valid TOML: {exc}") from None
    return parse_mapping(data, origin=str(p))


def builtin_profile(name: str) -> FieldMapping:
    """A built-in profile shipped as a TOML file (``galaxea``, ``behavior1k``).

    Raises:
        ConfigError: an unknown name, or ``generic`` (which is guessed per dataset by :func:`guess_mapping`).
    """
    if name == "generic":
        raise ConfigError(
            "profile 'generic' is guessed from each dataset's meta/info.json: call guess_mapping(info) "
            "(open_lerobot(root, profile='generic') does it)"
        )
    if name not in PROFILES:
        raise ConfigError(f"unknown profile {name!r}; choose one of {', '.join(PROFILES)}")
    resource = resources.files("phaselabel.datasets.profiles").joinpath(f"{name}.toml")
    data = tomllib.loads(resource.read_text(encoding="utf-8"))
    return parse_mapping(data, origin=f"profile {name}")


# ---------------------------------------------------------------------- guessing
_DEFAULT_COLUMNS = frozenset({"timestamp", "frame_index", "episode_index", "index", "task_index"})
_NUMERIC_DTYPES = frozenset({"float16", "float32", "float64", "int8", "int16", "int32", "int64", "uint8", "bool"})
_DERIVATIVE_TOKENS = frozenset(
    {"vel", "velocity", "velocities", "effort", "efforts", "torque", "current", "force", "acc", "qvel"}
)
#: parts of the robot that are not an arm (their joints must not become arm joints)
_NOT_ARM_TOKENS = frozenset(
    {"base", "chassis", "odom", "wheel", "head", "neck", "camera", "leg", "hip", "knee", "ankle", "foot", "lidar"}
)
_GRIPPER_TOKENS = ("gripper", "grip", "finger", "claw", "jaw")
_TORSO_TOKENS = frozenset({"torso", "trunk", "spine"})
_EE_TOKENS = frozenset({"ee", "eef", "tcp", "end_effector", "endeffector", "effector"})
_QUAT_TOKENS = frozenset({"qx", "qy", "qz", "qw", "quat", "quaternion"})
_JOINT_HINTS = (
    "joint", "shoulder", "elbow", "wrist", "waist", "forearm", "pan", "lift", "flex", "roll", "yaw", "pitch",
    "qpos", "arm", "motor",
)  # fmt: skip
_SO_ARM_ROBOTS = ("so100", "so101", "so_100", "so_101", "koch", "lekiwi", "moss")
_CAMERA_HEAD_WORDS = ("head", "top", "front", "high", "overhead", "ego", "main", "scene", "exterior", "third", "base")


@dataclass(frozen=True)
class _Element:
    """One classified component of a vector feature."""

    feature: str
    position: int
    name: str
    side: Literal["left", "right"] | None
    kind: Literal["joint", "gripper", "ee", "quat", "torso", "other"]


def _tokens(text: str) -> list[str]:
    return [t for t in re.split(r"[^0-9a-z]+", text.lower()) if t]


def _side(tokens: Sequence[str]) -> Literal["left", "right"] | None:
    left = any(t in ("left", "l") or t.startswith("left") for t in tokens)
    right = any(t in ("right", "r") or t.startswith("right") for t in tokens)
    if left == right:
        return None
    return "left" if left else "right"


def _kind(name: str, tokens: Sequence[str]) -> Literal["joint", "gripper", "ee", "quat", "torso", "other"]:
    low = name.lower()
    if any(t in _DERIVATIVE_TOKENS or t in _NOT_ARM_TOKENS for t in tokens):
        return "other"
    if any(t.startswith(g) for t in tokens for g in _GRIPPER_TOKENS):
        return "gripper"
    if any(t in _QUAT_TOKENS for t in tokens):
        return "quat"
    if any(t in _TORSO_TOKENS for t in tokens):
        return "torso"
    if any(t in _EE_TOKENS for t in tokens) or (tokens and tokens[-1] in ("x", "y", "z") and len(tokens) <= 2):
        return "ee"
    if any(h in low for h in _JOINT_HINTS) or low.endswith(".pos"):
        return "joint"
    return "other"


def _flat_names(names: object) -> list[str] | None:
    if names is None:
        return None
    if isinstance(names, Mapping):
        lists = [v for v in names.values() if isinstance(v, list)]
        return _flat_names(lists[0]) if len(lists) == 1 else None
    if isinstance(names, list):
        out: list[str] = []
        for item in names:
            if isinstance(item, str):
                out.append(item)
            elif isinstance(item, list):
                sub = _flat_names(item)
                if sub is None:
                    return None
                out.extend(sub)
            else:
                return None
        return out
    return None


def _runs(elements: Sequence[_Element]) -> list[list[_Element]]:
    """Maximal runs of consecutive elements of one feature with the same (side, kind)."""
    runs: list[list[_Element]] = []
    for e in elements:
        last = runs[-1][-1] if runs else None
        if (
            last is not None
            and last.feature == e.feature
            and last.position + 1 == e.position
            and (last.side, last.kind) == (e.side, e.kind)
        ):
            runs[-1].append(e)
        else:
            runs.append([e])
    return runs


def _stat(stats: Mapping[str, Any] | None, feature: str, key: str) -> list[float] | None:
    if not stats or feature not in stats or not isinstance(stats[feature], Mapping):
        return None
    value = stats[feature].get(key)
    if value is None:
        return None
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    return [float(v) for v in arr]


def _angle_unit(
    stats: Mapping[str, Any] | None, feature: str, start: int, end: int, names: Sequence[str], robot: str
) -> tuple[Literal["rad", "deg"], str]:
    lo, hi = _stat(stats, feature, "min"), _stat(stats, feature, "max")
    if lo is not None and hi is not None and len(lo) >= end and len(hi) >= end:
        peak = max(max(abs(v) for v in lo[start:end]), max(abs(v) for v in hi[start:end]))
        if peak > 2 * math.pi * 1.05:
            return "deg", f"deg (|value| up to {peak:.1f} in meta/stats.json exceeds 2π)"
        return "rad", f"rad (|value| at most {peak:.2f} in meta/stats.json)"
    if any(r in robot.lower() for r in _SO_ARM_ROBOTS) or all(n.endswith(".pos") for n in names):
        return "deg", "deg (LeRobot '.pos' joint names; no statistics to check)"
    return "rad", "rad (assumed; no statistics to check)"


def _feature_elements(key: str, feature: Mapping[str, Any], notes: list[str]) -> list[_Element]:
    shape = feature.get("shape") or [1]
    width = int(shape[0]) if len(shape) == 1 and isinstance(shape[0], int) else 0
    if width < 1:
        return []
    key_tokens = _tokens(key.removeprefix("observation.").removeprefix("action"))
    names = _flat_names(feature.get("names"))
    if names is not None and len(names) != width:
        notes.append(f"{key}: {len(names)} names for {width} values; names ignored")
        names = None
    if names is None:
        side, kind = _side(key_tokens), _kind(key, key_tokens)
        if kind == "other" and key in ("observation.state", "action"):
            return []
        return [_Element(key, i, f"{key}[{i}]", side, kind) for i in range(width)]
    out = []
    key_side = _side(key_tokens)
    for i, n in enumerate(names):
        tok = _tokens(n)
        side = _side(tok) or key_side
        kind = _kind(n, tok)
        if kind == "other" and key not in ("observation.state", "action"):
            kind = _kind(key, key_tokens)
        out.append(_Element(key, i, n, side, kind))
    return out


def _detect_profile(features: Mapping[str, Any]) -> str | None:
    if "observation.state.left_arm" in features and (
        "observation.state.left_ee_pose" in features or "action.left_gripper" in features
    ):
        return "galaxea"
    state = features.get("observation.state", {})
    action = features.get("action", {})
    if (
        isinstance(state, Mapping)
        and isinstance(action, Mapping)
        and list(state.get("shape") or []) == [256]
        and list(action.get("shape") or []) == [23]
    ):
        return "behavior1k"
    return None


def guess_mapping(info: Mapping[str, Any], *, stats: Mapping[str, Any] | None = None) -> tuple[FieldMapping, list[str]]:
    """Guess a field mapping from a LeRobot ``meta/info.json`` (the ``generic`` profile).

    Feature keys and their ``names`` (a list, ``{"motors": [...]}`` or nested lists) are split
    into runs of joints, grippers, end-effector positions and quaternions per side. Measured
    values come from ``observation.*`` features, the gripper command from ``action`` (falling
    back to the measured gripper). Joint units are judged from ``meta/stats.json`` magnitudes
    when ``stats`` is given, gripper closed/open values from its min/max. Unsided arms are
    mapped to the right arm (:data:`SINGLE_ARM`). Galaxea and BEHAVIOR-1K layouts are recognised
    and get their built-in profile.

    Args:
        info: the parsed ``meta/info.json``.
        stats: the parsed ``meta/stats.json`` (per feature ``min``/``max`` lists), if available.

    Returns:
        The mapping and one human-readable note per guess.

    Raises:
        DatasetError: no feature looks like an arm signal.
    """
    features: Mapping[str, Any] = info.get("features") or {}
    notes: list[str] = []
    profile = _detect_profile(features)
    if profile is not None:
        mapping, dropped = builtin_profile(profile).restricted_to(list(features))
        notes.append(f"features look like the {profile} layout: using the built-in '{profile}' profile (guessed)")
        notes.extend(dropped)
        detected = mapping.model_dump(exclude_none=True)
        detected["origin"] = f"guessed: profile {profile}"
        return parse_mapping(detected, origin=f"guessed profile {profile}"), notes
    robot = str(info.get("robot_type") or "")
    elements: list[_Element] = []
    for key, feat in features.items():
        if key in _DEFAULT_COLUMNS or not isinstance(feat, Mapping):
            continue
        if str(feat.get("dtype")) not in _NUMERIC_DTYPES:
            continue
        if not (key.startswith("observation") or key.startswith("action")):
            continue
        elements.extend(_feature_elements(key, feat, notes))
    sided = any(e.side is not None and e.kind in ("joint", "gripper", "ee") for e in elements)
    streams: dict[str, dict[str, Any]] = {}

    def measured(e: _Element) -> bool:
        return e.feature.startswith("observation")

    def pick(kind: str, side: str, *, command: bool) -> list[_Element] | None:
        def side_ok(e: _Element) -> bool:
            return e.side == side or (not sided and e.side is None and side == SINGLE_ARM)

        runs = [r for r in _runs([e for e in elements if e.kind == kind and side_ok(e)])]
        preferred = [r for r in runs if measured(r[0]) != command] or runs
        return preferred[0] if preferred else None

    def describe_run(run: Sequence[_Element]) -> str:
        first, last = run[0], run[-1]
        names = first.name if len(run) == 1 else f"{first.name}…{last.name}"
        return f"{first.feature}[{first.position}:{last.position + 1}] ({names})"

    for side in ("left", "right"):
        joints = pick("joint", side, command=False)
        if joints is not None:
            f, a, b = joints[0].feature, joints[0].position, joints[-1].position + 1
            unit, why = _angle_unit(stats, f, a, b, [e.name for e in joints], robot)
            streams[f"{side}_arm_q"] = {"column": f, "slice": [a, b], "unit": unit}
            notes.append(f"{describe_run(joints)} -> {side}_arm_q in {why} (guessed from names)")
        ee = pick("ee", side, command=False)
        if ee is not None and len(ee) >= 3:
            f, a = ee[0].feature, ee[0].position
            peak = max((abs(v) for v in (_stat(stats, f, "max") or [])[a : a + 3]), default=0.0)
            unit_ee = "mm" if peak > 10.0 else "m"
            streams[f"{side}_ee"] = {"column": f, "slice": [a, a + 3], "unit": unit_ee}
            notes.append(f"{describe_run(ee[:3])} -> {side}_ee in {unit_ee} (guessed from names)")
        quat = pick("quat", side, command=False)
        if quat is not None and len(quat) == 4:
            f, a = quat[0].feature, quat[0].position
            order = "wxyz" if quat[0].name.lower().endswith("w") else "xyzw"
            streams[f"{side}_ee_quat"] = {"column": f, "slice": [a, a + 4], "quat_order": order}
            notes.append(f"{describe_run(quat)} -> {side}_ee_quat, order {order} (guessed from names)")
        cmd = pick("gripper", side, command=True)
        state = pick("gripper", side, command=False)
        if cmd is not None:
            g = cmd[:1]
            f, a = g[0].feature, g[0].position
            lo, hi = _stat(stats, f, "min"), _stat(stats, f, "max")
            if lo is not None and hi is not None and len(lo) > a and len(hi) > a and hi[a] > lo[a]:
                closed, opened, why = lo[a], hi[a], "from meta/stats.json min/max"
            elif g[0].name.endswith(".pos"):
                closed, opened, why = 0.0, 100.0, "0 … 100 (LeRobot '.pos' gripper convention; no statistics)"
            else:
                closed, opened, why = 0.0, 1.0, "0 … 1 (assumed; no statistics)"
            streams[f"{side}_gripper"] = {"column": f, "slice": [a, a + 1], "closed": closed, "open": opened}
            source = "command" if not measured(g[0]) else "measured value (no gripper command found)"
            notes.append(
                f"{describe_run(g)} -> {side}_gripper ({source}), closed {closed:g} / open {opened:g} {why} (guessed)"
            )
        if state is not None and measured(state[0]) and (cmd is None or state[0].feature != cmd[0].feature):
            f, a = state[0].feature, state[0].position
            streams[f"{side}_gripper_state"] = {"column": f, "slice": [a, a + 1]}
            notes.append(f"{describe_run(state[:1])} -> {side}_gripper_state, raw units (guessed)")
    torso_runs = [r for r in _runs([e for e in elements if e.kind == "torso"]) if measured(r[0])]
    if torso_runs:
        torso = torso_runs[0]
        f, a, b = torso[0].feature, torso[0].position, torso[-1].position + 1
        unit, why = _angle_unit(stats, f, a, b, [e.name for e in torso], robot)
        streams["torso"] = {"column": f, "slice": [a, b], "unit": unit}
        notes.append(f"{describe_run(torso)} -> torso in {why} (guessed from names)")
    if not any(s in streams for s in ("left_ee", "right_ee", "left_arm_q", "right_arm_q")):
        raise DatasetError(
            "cannot guess a field mapping: no feature of meta/info.json looks like joint positions or an "
            "end-effector position (features: " + ", ".join(sorted(features)) + ")",
            field="meta/info.json",
            fix="write a mapping TOML file (see phaselabel.datasets.mapping) and pass it with --mapping",
        )
    for arm in ("left", "right"):
        if f"{arm}_gripper" in streams and f"{arm}_ee" not in streams and f"{arm}_arm_q" not in streams:
            del streams[f"{arm}_gripper"]
            notes.append(f"{arm}_gripper: dropped, the {arm} arm has no motion signal")
    cameras = _guess_cameras(features, notes, sided=sided)
    data: dict[str, Any] = {"name": "generic", "origin": "guessed: generic", **streams, "cameras": cameras}
    mapping = parse_mapping(data, origin="guessed generic mapping")
    for n in notes:
        log.info("generic profile: %s", n)
    return mapping, notes


def _guess_cameras(features: Mapping[str, Any], notes: list[str], *, sided: bool) -> dict[str, str]:
    videos = [k for k, f in features.items() if isinstance(f, Mapping) and f.get("dtype") == "video"]
    videos = [k for k in videos if not any(w in k.lower() for w in ("depth", "seg", "mask"))]
    cams: dict[str, str] = {}
    for key in videos:
        tok = _tokens(key.removeprefix("observation.images."))
        wrist = any(t.startswith(w) for t in tok for w in ("wrist", "hand", "gripper"))
        side = _side(tok)
        if wrist:
            role = f"{side or SINGLE_ARM}_wrist"
            if role not in cams and (side is not None or not sided):
                cams[role] = key
    rest = [k for k in videos if k not in cams.values()]
    for word in _CAMERA_HEAD_WORDS:
        hit = next((k for k in rest if word in _tokens(k.removeprefix("observation.images."))), None)
        if hit is not None:
            cams["head"] = hit
            break
    if "head" not in cams and rest:
        cams["head"] = rest[0]
    for role, key in cams.items():
        notes.append(f"camera {role} <- {key} (guessed from the key)")
    unused = [k for k in videos if k not in cams.values()]
    if unused:
        notes.append(f"cameras not used: {', '.join(unused)}")
    return cams
