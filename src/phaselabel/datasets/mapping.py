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

    [left_gripper]                   # a dexterous hand: several finger joints reduced to one closure
    column = "action"
    slice = [14, 20]                 # or names = ["kLeftHandPinky", ...] (meta/info.json names)
    exclude = ["kLeftHandThumbRotation"]
    reduce = "mean"                  # or "min", "max" (each joint normalised first), "sum" (raw values)
    closed = 0.0                     # one value for all joints, or a list with one per joint
    open = 1.0                       # without closed/open: meta/stats.json min/max, else the episode's
    effector = "hand"                # range, with open_at = "max" (default) | "min" | "zero" | "start"

    [cameras]
    head = "observation.images.top"

    [kinematics]                     # joint-only arms: end-effector poses by forward kinematics
    robot = "so101"                  # built-in description, URDF/MJCF path, or "auto" (info.json robot_type)

    [[reference]]                    # the dataset's own annotations (comparison only)
    column = "task_index"
    level = "subtask"

Units are converted to SI on load: positions ``m``/``cm``/``mm`` to metres, angles ``deg``/``rad``
to radians (for ``base_velocity`` the same names mean per second). Gripper commands are
normalised with ``(v - closed) / (open - closed)``; values slightly outside [0, 1] are clipped
with :attr:`phaselabel.config.EpisodeConfig.gripper_range_tolerance`. A gripper of several values
(a hand's finger joints, or two finger positions) is reduced to one closure (:class:`StreamSpec`);
a measured state with ``closed``/``open`` (or, over the same joints, the command's ends) is
normalised the same way, so command and state are comparable. Quaternions are stored ``x, y, z, w``.

Built-in profiles live as TOML files beside this module (:data:`PROFILES`); ``generic`` is not a
file but :func:`guess_mapping`, which guesses a mapping from ``meta/info.json`` feature names (read
by :mod:`phaselabel.datasets.names`) and returns a note for every guess; :func:`mapping_to_toml`
writes any mapping back as a file :func:`load_mapping` reads. A single-arm dataset is always mapped
to the **right** arm.

The ``[kinematics]`` table (:class:`KinematicsSection`) turns the joints of an arm that records no
end-effector position into end-effector poses by forward kinematics (design §2.6; the ``kinematics``
extra): the reader fills ``{arm}_ee`` and ``{arm}_ee_quat`` and the arm is segmented as ``arm_signal
= "fk"``. Its keys::

    [kinematics]
    robot = "g1_29dof_with_hand_rev_1_0"   # built-in name or alias, a URDF/MJCF path, or "auto"
    reference_frame = "torso_link"          # optional: the robot's default, else the model's root link
    limit_tolerance_rad = 0.1               # optional: allowed excursion past a joint limit
    check_limits = true                     # optional: compare joint values with the limits (units)

    [kinematics.left]                       # optional, the same for [kinematics.right]
    ee_frame = "left_hand_palm_link"        # optional for built-in robots with defaults
    reference_frame = "torso_link"          # optional: this arm's own frame (two one-arm models)
    joints = { kLeftShoulderPitch = "left_shoulder_pitch_joint" }   # optional; the rest matched by name
    match_names = true                      # optional: match the other joints by normalised names
"""

from __future__ import annotations

import json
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
from phaselabel.datasets.names import Component, components, feature_names, side_of, words
from phaselabel.errors import ConfigError, DatasetError
from phaselabel.kinematics.spec import ArmSpec, KinematicsConfig, KinematicsSpec

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "AUTO_ROBOT",
    "MAX_ARM_JOINTS",
    "PROFILES",
    "SINGLE_ARM",
    "STREAMS",
    "STREAM_KINDS",
    "CameraSpec",
    "FieldMapping",
    "GripperSignal",
    "JointEnds",
    "KinematicsArmSection",
    "KinematicsSection",
    "ObjectSpec",
    "PathSpec",
    "ReferenceSpec",
    "StreamShapeError",
    "StreamSpec",
    "TaskSpec",
    "builtin_profile",
    "guess_mapping",
    "load_mapping",
    "mapping_fix",
    "mapping_to_toml",
    "missing_parts",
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
    """The values read for a stream do not fit its mapping (width, slice, names); the caller adds dataset context."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


Reduce = Literal["mean", "sum", "min", "max"]
OpenAt = Literal["max", "min", "zero", "start"]
Effector = Literal["gripper", "hand"]
_GRIPPER_KINDS: frozenset[StreamKind] = frozenset({"gripper", "gripper_state"})
#: Relative span below which a joint's range (statistics or episode) counts as "never moved".
_FLAT_SPAN = 1e-9


@dataclass(frozen=True)
class JointEnds:
    """Raw values of each selected joint of a gripper stream when fully closed and fully open.

    Attributes:
        closed: (k,) raw value of each joint when closed.
        open: (k,) raw value of each joint when open (per joint ``open != closed``, except for
            joints that never moved, which :meth:`StreamSpec.combine` leaves out).
        source: where the ends came from: ``mapping`` (``closed``/``open``), ``statistics``
            (``meta/stats.json`` min/max), ``episode`` (this episode's own min/max) or ``command``
            (the same arm's command, for a measured state over the same joints).
    """

    closed: tuple[float, ...]
    open: tuple[float, ...]
    source: Literal["mapping", "statistics", "episode", "command"]

    @property
    def flat(self) -> tuple[int, ...]:
        """Positions (in the selection) of joints whose closed and open ends coincide."""
        return tuple(
            i
            for i, (c, o) in enumerate(zip(self.closed, self.open, strict=True))
            if abs(o - c) <= _FLAT_SPAN * max(1.0, abs(c), abs(o))
        )


@dataclass(frozen=True)
class GripperSignal:
    """A gripper stream as read: the signal and how it was made.

    Attributes:
        values: (T,) the signal: 0 = closed … 1 = open where ``ends`` are known, else raw.
        ends: the ends each selected value was normalised by (``None``: taken as it is).
        names: the selected values' names in ``meta/info.json``, if the column has names.
        effector: ``gripper`` or ``hand`` (:meth:`StreamSpec.effector_of`).
    """

    values: FloatArray
    ends: JointEnds | None
    names: tuple[str, ...] | None
    effector: Effector


class StreamSpec(_Model):
    """Where one Episode stream comes from and how its raw values become SI values.

    Which options apply depends on the stream (see :data:`STREAM_KINDS`): ``unit`` for positions
    (m, cm, mm), joints (rad, deg) and the base's linear part; ``angle_unit`` for the base's yaw;
    ``quat_order`` for quaternions; ``closed``/``open``, ``open_at``, ``reduce``, ``weights`` and
    ``effector`` for grippers. ``names`` and ``exclude`` select values by the feature's ``names``
    in ``meta/info.json`` and work for every stream.

    A gripper given as several values (a dexterous hand's finger joints, or a parallel gripper
    recorded as two finger positions) is combined into one closure signal: with ``reduce =
    "mean"`` (or ``"min"``, ``"max"``) each joint is first normalised to 0 = closed … 1 = open by
    its own ends, then combined (``weights`` weigh the mean); ``reduce = "sum"`` adds the raw
    values (an aperture from two finger positions) and then applies scalar ``closed``/``open``.
    A joint's ends are, in order: ``closed``/``open`` (one value for all joints or one per joint);
    the min/max of ``meta/stats.json`` for that joint; the joint's min/max in the episode itself.
    Without explicit ends, ``open_at`` says which end of the range is open (default ``max``: the
    larger value is open — true for Inspire hands, where 1 = open, and assumed for device units).
    A measured state of several values over the same joints (same names) as the arm's command, given
    no ends of its own, is normalised with the command's ends, so command and state are comparable
    (a single-value state is normalised only by its own ``closed``/``open``). A single gripper column
    without ``closed``/``open`` is taken as already normalised (command) or kept in raw units (state).
    """

    column: str | list[str] = Field(
        description="parquet column, or candidate columns of which the first one present is used"
    )
    slice: tuple[int, int] | None = Field(
        default=None, description="[start, end) of the column's vector (end exclusive); whole column if absent"
    )
    names: list[str] | None = Field(
        default=None,
        description="values selected by their names in meta/info.json, in this order (instead of 'slice')",
    )
    exclude: list[str] = Field(
        default_factory=list,
        description="names (meta/info.json) of values left out of the selection, e.g. a thumb rotation",
    )
    width: int | list[int] | None = Field(
        default=None,
        description="accepted number(s) of values after selection, e.g. [6, 7] for R1 Lite / R1 Pro arm joints",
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
    closed: float | list[float] | None = Field(
        default=None, description="gripper: raw value when fully closed (one for all values, or one per value)"
    )
    open: float | list[float] | None = Field(
        default=None, description="gripper: raw value when fully open (one for all values, or one per value)"
    )
    open_at: OpenAt | list[OpenAt] | None = Field(
        default=None,
        description="gripper without closed/open: which end of each value's range is open: 'max' (default), "
        "'min', 'zero' (the end nearer 0: joint angles whose zero pose is the open hand) or 'start' (the end "
        "nearer the episode's first frame: hands that start open); one for all values, or one per value",
    )
    quat_order: Literal["xyzw", "wxyz"] | None = Field(
        default=None, description="quaternion component order in the data; stored as x, y, z, w"
    )
    reduce: Reduce | None = Field(
        default=None,
        description="gripper given as several values: 'mean' (or 'min', 'max') of the values normalised one by "
        "one, or 'sum' of the raw values",
    )
    weights: list[float] | None = Field(
        default=None, description="reduce = 'mean': one positive weight per selected value"
    )
    effector: Effector | None = Field(
        default=None,
        description="gripper: 'gripper' (parallel) or 'hand' (dexterous); default 'hand' when a mean/min/max "
        "combines more than two values",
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

    @field_validator("names")
    @classmethod
    def _names_not_empty(cls, value: list[str] | None) -> list[str] | None:
        if value is not None and (not value or any(not n.strip() for n in value)):
            raise ValueError("must list at least one non-empty name")
        if value is not None and len(set(value)) != len(value):
            raise ValueError(f"names a value twice: {value!r}")
        return value

    @field_validator("width", "column_width")
    @classmethod
    def _widths_positive(cls, value: int | list[int] | None) -> int | list[int] | None:
        widths = [] if value is None else [value] if isinstance(value, int) else value
        if value is not None and (not widths or any(w < 1 for w in widths)):
            raise ValueError(f"must be a positive integer or a non-empty list of them, got {value!r}")
        return value

    @field_validator("weights")
    @classmethod
    def _weights_positive(cls, value: list[float] | None) -> list[float] | None:
        if value is not None and (not value or any(not (math.isfinite(w) and w > 0) for w in value)):
            raise ValueError(f"must be a non-empty list of positive finite numbers, got {value!r}")
        return value

    @model_validator(mode="after")
    def _consistent(self) -> StreamSpec:
        if self.slice is not None and self.names is not None:
            raise ValueError("give 'slice' or 'names', not both")
        if (self.closed is None) != (self.open is None):
            raise ValueError("'closed' and 'open' must be given together")
        if self.closed is not None and self.open is not None:
            closed = [self.closed] if isinstance(self.closed, (int, float)) else list(self.closed)
            opened = [self.open] if isinstance(self.open, (int, float)) else list(self.open)
            if isinstance(self.closed, list) != isinstance(self.open, list) or len(closed) != len(opened):
                raise ValueError(
                    f"'closed' and 'open' must both be numbers or lists of one length, got {self.closed!r} and "
                    f"{self.open!r}"
                )
            if not closed:
                raise ValueError("'closed' and 'open' lists must not be empty")
            if not all(math.isfinite(v) for v in (*closed, *opened)):
                raise ValueError(f"'closed' and 'open' must be finite, got {self.closed!r} and {self.open!r}")
            same = [i for i, (c, o) in enumerate(zip(closed, opened, strict=True)) if c == o]
            if same:
                where = "" if not isinstance(self.closed, list) else f" at position(s) {same}"
                raise ValueError(f"'closed' and 'open' must differ{where} (both {closed[same[0]]!r})")
            if self.open_at is not None:
                raise ValueError("'open_at' applies only without 'closed'/'open' (they already say which end is open)")
            if isinstance(self.closed, list) and self.reduce == "sum":
                raise ValueError("reduce = 'sum' adds raw values: give one 'closed' and one 'open' for the sum")
        if self.weights is not None and self.reduce != "mean":
            raise ValueError("'weights' apply to reduce = 'mean' only")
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
        if kind in _GRIPPER_KINDS and self.reduce is not None:
            return None
        return None if need is None else (need,)

    def effector_of(self, n_values: int) -> Effector:
        """What closes at the arm's end: ``effector``, else ``hand`` for a mean/min/max of more than two values."""
        if self.effector is not None:
            return self.effector
        return "hand" if n_values > 2 and self.reduce in ("mean", "min", "max") else "gripper"

    def describe(self, column: str | None = None) -> str:
        """Readable source, e.g. ``observation.state[0:5] (deg)``."""
        col = column or " | ".join(self.candidates)
        text = col + (f"[{self.slice[0]}:{self.slice[1]}]" if self.slice else "")
        if self.names is not None:
            text += "[" + ", ".join(self.names) + "]"
        extras: list[str] = [u for u in (self.unit, self.angle_unit) if u]
        if self.exclude:
            extras.append("without " + ", ".join(self.exclude))
        if self.closed is not None and self.open is not None:
            extras.append(f"closed {_numbers(self.closed)}, open {_numbers(self.open)}")
        if self.open_at is not None:
            extras.append(f"open at {self.open_at if isinstance(self.open_at, str) else '/'.join(self.open_at)}")
        if self.quat_order:
            extras.append(self.quat_order)
        if self.reduce:
            extras.append(self.reduce)
        if self.effector:
            extras.append(self.effector)
        return text + (f" ({', '.join(extras)})" if extras else "")

    # ------------------------------------------------------------------ selection
    def indices(self, width: int, names: Sequence[str] | None = None) -> list[int]:
        """Positions in the column of the selected values (``slice`` or ``names``, less ``exclude``).

        Args:
            width: the column's number of values per frame.
            names: the column's names from ``meta/info.json`` (``None`` when it has none).

        Raises:
            StreamShapeError: the column does not fit ``column_width`` or the slice, a name is not
                among the column's names, or names are needed and the column has none.
        """
        if self.column_width is not None:
            ok = (self.column_width,) if isinstance(self.column_width, int) else tuple(self.column_width)
            if width not in ok:
                raise StreamShapeError(f"column has {width} values per frame, the mapping expects {_or(ok)}")
        if (self.names or self.exclude) and (names is None or len(names) != width):
            what = "'names'" if self.names else "'exclude'"
            raise StreamShapeError(
                f"{what} selects values by name, but the column has no names in meta/info.json "
                + ("" if names is None else f"for its {width} values ")
                + "(use 'slice')"
            )
        if self.names is not None:
            assert names is not None
            missing = [n for n in self.names if n not in names]
            if missing:
                raise StreamShapeError(f"names {missing!r} are not among the column's names ({', '.join(names)})")
            chosen = [list(names).index(n) for n in self.names]
        elif self.slice is not None:
            start, end = self.slice
            if end > width:
                raise StreamShapeError(
                    f"column has {width} values per frame but the mapping slices [{start}:{end}] (needs {end})"
                )
            chosen = list(range(start, end))
        else:
            chosen = list(range(width))
        if self.exclude:
            assert names is not None
            unknown = [n for n in self.exclude if n not in names]
            if unknown:
                raise StreamShapeError(f"exclude {unknown!r}: not among the column's names ({', '.join(names)})")
            chosen = [i for i in chosen if names[i] not in self.exclude]
            if not chosen:
                raise StreamShapeError("'exclude' leaves no value selected")
        return chosen

    def _where(self) -> str:
        if self.names is not None:
            return "the named values"
        return f"slice [{self.slice[0]}:{self.slice[1]}] of the column" if self.slice else "the column"

    # ------------------------------------------------------------------ grippers
    def ends(
        self,
        stream: str,
        selected: FloatArray,
        *,
        stats: tuple[Sequence[float], Sequence[float]] | None = None,
    ) -> JointEnds | None:
        """The closed and open ends of each selected value of a gripper stream, or ``None`` (kept as is).

        Args:
            stream: the gripper stream (``left_gripper``, ``right_gripper_state``, …).
            selected: (T, k) the selected raw values of the episode.
            stats: the selected values' ``(min, max)`` from ``meta/stats.json``, if known.

        Returns:
            ``closed``/``open`` of the mapping; else, for a mean/min/max of several values, their
            range from ``stats`` or from ``selected`` itself, oriented by ``open_at``; else ``None``.

        Raises:
            StreamShapeError: a per-value list (``closed``, ``open_at``) does not have one entry per value.
        """
        k = selected.shape[1]
        if self.closed is not None and self.open is not None:
            return JointEnds(
                closed=_per_value(self.closed, k, "closed"), open=_per_value(self.open, k, "open"), source="mapping"
            )
        if not (STREAM_KINDS[stream] in _GRIPPER_KINDS and k > 1 and self.reduce in ("mean", "min", "max")):
            return None
        if stats is not None:
            lo, hi, source = tuple(float(v) for v in stats[0]), tuple(float(v) for v in stats[1]), "statistics"
        else:
            with np.errstate(all="ignore"):
                lo = tuple(float(v) for v in np.nanmin(selected, axis=0))
                hi = tuple(float(v) for v in np.nanmax(selected, axis=0))
            source = "episode"
        at = _per_value(self.open_at or "max", k, "open_at")
        first = [float(v[np.isfinite(v)][0]) if np.isfinite(v).any() else math.nan for v in selected.T]
        pairs = [_oriented(low, high, a, f) for low, high, a, f in zip(lo, hi, at, first, strict=True)]
        return JointEnds(
            closed=tuple(c for c, _ in pairs),
            open=tuple(o for _, o in pairs),
            source=source,  # type: ignore[arg-type]
        )

    def combine(self, stream: str, selected: FloatArray, ends: JointEnds | None) -> FloatArray:
        """One gripper signal (T,) from the selected values (T, k) and their ends.

        With ends, each value becomes ``(v - closed) / (open - closed)`` (0 = closed … 1 = open),
        then the values are combined by ``reduce``; values whose ends coincide (a joint that never
        moved) are left out, and a hand none of whose joints moved reads 1 (open) throughout.
        ``reduce = "sum"`` adds the raw values first and normalises the sum.

        Raises:
            StreamShapeError: ``weights`` do not have one entry per value.
        """
        out = np.array(selected, dtype=np.float64)
        k = out.shape[1]
        if self.weights is not None and len(self.weights) != k:
            raise StreamShapeError(f"'weights' has {len(self.weights)} entries for {k} selected values")
        if self.reduce == "sum":
            out = out.sum(axis=1, keepdims=True)
            if ends is not None:
                out = (out - ends.closed[0]) / (ends.open[0] - ends.closed[0])
            return np.asarray(out[:, 0], dtype=np.float64)
        if ends is None:
            return np.asarray(out.mean(axis=1) if k > 1 else out[:, 0], dtype=np.float64)
        keep = [i for i in range(k) if i not in ends.flat]
        if not keep:
            return np.ones(out.shape[0], dtype=np.float64)
        closed = np.asarray(ends.closed, dtype=np.float64)[keep]
        opened = np.asarray(ends.open, dtype=np.float64)[keep]
        norm = (out[:, keep] - closed) / (opened - closed)
        if self.reduce == "min":
            return np.asarray(norm.min(axis=1), dtype=np.float64)
        if self.reduce == "max":
            return np.asarray(norm.max(axis=1), dtype=np.float64)
        weights = np.ones(len(keep)) if self.weights is None else np.asarray(self.weights, dtype=np.float64)[keep]
        return np.asarray(norm @ weights / weights.sum(), dtype=np.float64)

    def gripper_signal(
        self,
        stream: str,
        values: FloatArray,
        *,
        names: Sequence[str] | None = None,
        stats: tuple[Sequence[float], Sequence[float]] | None = None,
        command: GripperSignal | None = None,
    ) -> GripperSignal:
        """One gripper stream's signal from a column's values, with the ends it was normalised by.

        Args:
            stream: a gripper stream (``left_gripper``, ``right_gripper_state``, …).
            values: (T, w) raw column values.
            names: the column's names from ``meta/info.json``, if it has them.
            stats: the column's ``(min, max)`` per value from ``meta/stats.json``, if known.
            command: for a measured state, the same arm's command signal: a state of several values
                with no ``closed``/``open`` of its own, over the same (named) joints, takes its ends.

        Raises:
            StreamShapeError: the column does not fit the selection, or the selected width is not accepted.
        """
        chosen = self.indices(values.shape[1], names)
        sel = np.array(values[:, chosen], dtype=np.float64)
        self.check_width(stream, sel.shape[1])
        sel_names = None if names is None else tuple(names[i] for i in chosen)
        ends: JointEnds | None = None
        if (
            command is not None
            and command.ends is not None
            and self.closed is None
            and len(chosen) > 1
            and sel_names is not None
            and sel_names == command.names
        ):
            ends = JointEnds(closed=command.ends.closed, open=command.ends.open, source="command")
        if ends is None:
            sel_stats = None if stats is None else ([stats[0][i] for i in chosen], [stats[1][i] for i in chosen])
            ends = self.ends(stream, sel, stats=sel_stats)
        return GripperSignal(
            values=self.combine(stream, sel, ends), ends=ends, names=sel_names, effector=self.effector_of(len(chosen))
        )

    # ------------------------------------------------------------------ conversion
    def extract(
        self,
        stream: str,
        values: FloatArray,
        *,
        names: Sequence[str] | None = None,
        stats: tuple[Sequence[float], Sequence[float]] | None = None,
    ) -> FloatArray:
        """Select, convert and normalise one stream from a column's values.

        Args:
            stream: the Episode stream name (decides the kind).
            values: (T, w) raw column values (a scalar column is (T, 1)).
            names: the column's names from ``meta/info.json`` (needed by ``names``/``exclude``).
            stats: the column's ``(min, max)`` per value from ``meta/stats.json``, if known (gripper ends).

        Returns:
            SI values: (T,) for grippers, else (T, k).

        Raises:
            StreamShapeError: the column does not fit the slice or names, or the selected width is not accepted.
        """
        kind = STREAM_KINDS[stream]
        if kind in _GRIPPER_KINDS:
            return self.gripper_signal(stream, values, names=names, stats=stats).values
        chosen = self.indices(values.shape[1], names)
        out = np.array(values[:, chosen], dtype=np.float64)
        self.check_width(stream, out.shape[1])
        if kind in ("position", "joints") and self.unit is not None:
            out *= _LENGTH_TO_M[self.unit] if kind == "position" else _ANGLE_TO_RAD[self.unit]
        elif kind in ("base_velocity", "base_pose"):
            out[:, :2] *= _LENGTH_TO_M[self.unit or "m"]
            out[:, 2] *= _ANGLE_TO_RAD[self.angle_unit or "rad"]
        elif kind == "quaternion" and self.quat_order == "wxyz":
            out = out[:, [1, 2, 3, 0]]
        return out

    def check_width(self, stream: str, n_values: int) -> None:
        """Raise :class:`StreamShapeError` when ``n_values`` selected values do not fit the stream."""
        kind = STREAM_KINDS[stream]
        accepted = self.accepted_widths(kind)
        if accepted is not None and n_values not in accepted:
            raise StreamShapeError(
                f"{self._where()} has {n_values} values per frame, {stream} needs {_or(accepted)}"
                + (" (set 'reduce' to combine several gripper values)" if kind in _GRIPPER_KINDS else "")
            )


def _oriented(low: float, high: float, open_at: OpenAt, first: float = math.nan) -> tuple[float, float]:
    """``(closed, open)`` of a range ``[low, high]`` whose open end is ``open_at``.

    ``first`` is the value in the episode's first frame (``open_at = "start"``: the end nearer it is open).
    """
    nearer_low = {"zero": abs(low) < abs(high), "start": abs(first - low) < abs(first - high)}
    if open_at == "min" or nearer_low.get(open_at, False):
        return high, low
    return low, high


def _per_value(value: Any, k: int, key: str) -> tuple[Any, ...]:
    """A scalar repeated ``k`` times, or a list checked to have ``k`` entries."""
    if isinstance(value, list):
        if len(value) != k:
            raise StreamShapeError(f"'{key}' has {len(value)} entries for {k} selected values")
        return tuple(value)
    return (value,) * k


def _numbers(value: float | list[float]) -> str:
    return f"{value:g}" if not isinstance(value, list) else "[" + ", ".join(f"{v:g}" for v in value) + "]"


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


#: ``[kinematics] robot`` value that takes the robot from ``meta/info.json`` ``robot_type``.
AUTO_ROBOT = "auto"


def _frame_name(value: str | None) -> str | None:
    if value is not None and not value.strip():
        raise ValueError(f"must be a frame name (a link or fixed-joint name), got {value!r}")
    return value


class KinematicsArmSection(_Model):
    """``[kinematics.left]`` / ``[kinematics.right]``: one arm's frames and joint correspondence."""

    ee_frame: str | None = Field(
        default=None, description="end-effector frame (link name); default: the built-in robot's frame for the arm"
    )
    reference_frame: str | None = Field(
        default=None, description="frame this arm's poses are expressed in, overriding [kinematics] reference_frame"
    )
    joints: dict[str, str] = Field(
        default_factory=dict, description="dataset joint name -> model joint name, for the pairs named explicitly"
    )
    match_names: bool = Field(default=True, description="match the other dataset joints by normalised names")

    @field_validator("ee_frame", "reference_frame")
    @classmethod
    def _frames_named(cls, value: str | None) -> str | None:
        return _frame_name(value)

    @field_validator("joints")
    @classmethod
    def _joints_named(cls, value: dict[str, str]) -> dict[str, str]:
        empty = [k for k, v in value.items() if not k.strip() or not v.strip()]
        if empty:
            raise ValueError(f"joint names must not be empty, got {empty[0]!r} = {value[empty[0]]!r}")
        seen: dict[str, str] = {}
        for dataset, model in value.items():
            if model in seen:
                raise ValueError(f"model joint {model!r} is given for both {seen[model]!r} and {dataset!r}")
            seen[model] = dataset
        return value

    def spec(self) -> ArmSpec:
        """The kinematics package's record of this arm."""
        return ArmSpec(
            ee_frame=self.ee_frame,
            reference_frame=self.reference_frame,
            joints=dict(self.joints),
            match_names=self.match_names,
        )


class KinematicsSection(_Model):
    """``[kinematics]``: forward kinematics for arms that record joints but no end-effector position (design §2.6).

    ``robot = "auto"`` takes the robot from ``meta/info.json`` ``robot_type``
    (:func:`~phaselabel.kinematics.match_robot_type`), only when that names one description unambiguously;
    otherwise the arms stay on their joints (a warning and a note say why).
    """

    robot: str = Field(description="built-in description name or alias, a URDF/MJCF path, or 'auto'")
    reference_frame: str | None = Field(
        default=None, description="frame every arm's poses are expressed in (torso or base link); default: the robot's"
    )
    limit_tolerance_rad: float = Field(
        default=KinematicsConfig().limit_tolerance_rad,
        description="allowed excursion past a joint limit, rad (m for prismatic joints)",
    )
    check_limits: bool = Field(
        default=KinematicsConfig().check_limits,
        description="compare joint values with the model's limits (degrees recorded as radians is an error)",
    )
    left: KinematicsArmSection = Field(default_factory=KinematicsArmSection, description="the left arm")
    right: KinematicsArmSection = Field(default_factory=KinematicsArmSection, description="the right arm")

    @field_validator("robot")
    @classmethod
    def _robot_named(cls, value: str) -> str:
        if not value.strip():
            raise ValueError(f"must name a robot description (a built-in name, a URDF path or 'auto'), got {value!r}")
        return value

    @field_validator("reference_frame")
    @classmethod
    def _frame_named(cls, value: str | None) -> str | None:
        return _frame_name(value)

    @field_validator("limit_tolerance_rad")
    @classmethod
    def _tolerance(cls, value: float) -> float:
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"must be finite and >= 0, got {value!r}")
        return value

    @property
    def auto(self) -> bool:
        """Whether the robot is taken from the dataset's ``robot_type``."""
        return self.robot.strip().lower() == AUTO_ROBOT

    def spec(self, robot: str | None = None) -> KinematicsSpec:
        """The kinematics package's record of this section.

        Args:
            robot: the description to use instead of :attr:`robot` (what ``"auto"`` resolved to).

        Raises:
            ConfigError: ``robot`` is ``"auto"`` and no resolved robot is given.
        """
        name = robot if robot is not None else self.robot
        if name.strip().lower() == AUTO_ROBOT:
            raise ConfigError("kinematics.robot = 'auto' must be resolved from the dataset's robot_type first")
        return KinematicsSpec(
            robot=name,
            reference_frame=self.reference_frame,
            left=self.left.spec(),
            right=self.right.spec(),
            config=KinematicsConfig(check_limits=self.check_limits, limit_tolerance_rad=self.limit_tolerance_rad),
        )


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
    left_gripper: StreamSpec | None = Field(
        default=None, description="(T,) left gripper or hand command, normalised 0 = closed … 1 = open"
    )
    right_gripper: StreamSpec | None = Field(default=None, description="(T,) right gripper or hand command, normalised")
    left_gripper_state: StreamSpec | None = Field(
        default=None, description="(T,) measured left gripper or hand; normalised where its ends are known, else raw"
    )
    right_gripper_state: StreamSpec | None = Field(
        default=None, description="(T,) measured right gripper or hand; normalised or raw"
    )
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
    kinematics: KinematicsSection | None = Field(
        default=None, description="forward kinematics of arms with joints but no end-effector position"
    )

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
            if spec.quat_order is not None and kind != "quaternion":
                raise _KeyError(f"{stream}.quat_order", "only quaternion streams take a quat_order")
            if kind not in _GRIPPER_KINDS:
                for key in ("closed", "open_at", "reduce", "weights", "effector"):
                    if getattr(spec, key) is not None:
                        raise _KeyError(f"{stream}.{key}", f"only gripper streams take '{key}'")
        if not any(getattr(self, s) is not None for s in ("left_ee", "right_ee", "left_arm_q", "right_arm_q")):
            raise _KeyError(
                "left_ee/right_ee/left_arm_q/right_arm_q",
                "the mapping gives no arm signal: map at least one arm's end-effector position or joint positions",
            )
        if self.task.from_level is not None and self.task.from_level not in self.reference_levels():
            raise _KeyError("task.from_level", f"no [[reference]] has level {self.task.from_level!r}")
        if self.kinematics is not None and self.left_arm_q is None and self.right_arm_q is None:
            raise _KeyError(
                "kinematics",
                "forward kinematics needs joint positions: map left_arm_q or right_arm_q, or drop [kinematics]",
            )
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
        if "kinematics" in data and all(s in drop or getattr(self, s) is None for s in ("left_arm_q", "right_arm_q")):
            del data["kinematics"]
            notes.append("kinematics: no joint positions in the dataset; not used")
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
_UNION_MEMBER = re.compile(r"(float|int|str|bool|list\[.*\]|literal\[.*\])")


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
        seen: set[str] = set()
        for err in exc.errors():
            # the members of a union (float | list[float]) add their type to the location: one problem per key
            parts = [str(p) for p in err["loc"] if not _UNION_MEMBER.fullmatch(str(p))]
            loc = ".".join(parts) or "(top level)"
            if loc in seen and err["type"] != "value_error":
                continue
            seen.add(loc)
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


def mapping_to_toml(mapping: FieldMapping, *, header: Sequence[str] = ()) -> str:
    """The mapping as TOML text that :func:`load_mapping` reads back to an equal mapping (``origin`` aside).

    Only values that differ from the defaults are written; floats are written exactly (``repr``).

    Args:
        mapping: the mapping to write.
        header: lines written first as ``#`` comments (e.g. the notes of a guess).
    """
    data = mapping.model_dump(mode="python", exclude_defaults=True, exclude={"origin"})
    lines = [f"# {line}".rstrip() for text in header for line in text.splitlines()]
    if lines:
        lines.append("")
    for key in ("name", "description"):
        if key in data:
            lines.append(f"{key} = {_toml_value(data.pop(key))}")
    for key, value in data.items():
        if isinstance(value, list):
            for item in value:
                lines += ["", f"[[{key}]]", *(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in item.items())]
        elif key == "kinematics":
            arms = {arm: value.pop(arm) for arm in ("left", "right") if arm in value}
            lines += ["", f"[{key}]", *(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items())]
            for arm, table in arms.items():
                lines += ["", f"[{key}.{arm}]", *(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in table.items())]
        elif isinstance(value, dict) and value:
            lines += ["", f"[{key}]", *(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items())]
    return "\n".join(lines).lstrip("\n") + "\n"


def _toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key, ensure_ascii=False)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"TOML mapping values must be finite, got {value!r}")
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"cannot write {value!r} ({type(value).__name__}) as a TOML mapping value")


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
_SO_ARM_ROBOTS = ("so100", "so101", "so_100", "so_101", "koch", "lekiwi", "moss")
_CAMERA_HEAD_WORDS = ("head", "top", "front", "high", "overhead", "ego", "main", "scene", "exterior", "third", "base")
#: Most joints one arm has (7 for Franka, xArm7, Kinova Gen3, the Unitree G1 arm): a longer run of joints without
#: a side in their names may be two arms, so the guess stops instead of calling it one arm.
MAX_ARM_JOINTS = 7


def mapping_fix(dataset: str = "DATASET") -> str:
    """What to do when no mapping can be guessed: the next commands, for ``dataset``."""
    return (
        f"run `phaselabel inspect {dataset}` to see the features, their names and value ranges, then write a "
        f"field mapping TOML (or edit the one `phaselabel inspect {dataset} --out mapping.toml` writes) and pass "
        "it with --mapping FILE"
    )


_BASE_AXES = (frozenset({"x", "vx", "forward"}), frozenset({"y", "vy", "lateral"}))
_BASE_YAW = frozenset({"theta", "yaw", "wz", "z", "omega", "rz"})
_BASE_FILLER = frozenset(
    {"base", "chassis", "odom", "odometry", "mobile", "wheel", "linear", "angular", "vel", "velocity", "velocities",
     "speed", "cmd", "pos", "position", "pose"}
)  # fmt: skip


def _runs(elements: Sequence[Component]) -> list[list[Component]]:
    """Maximal runs of consecutive components of one feature with the same side and part."""
    runs: list[list[Component]] = []
    for e in elements:
        last = runs[-1][-1] if runs else None
        if (
            last is not None
            and last.feature == e.feature
            and last.position + 1 == e.position
            and (last.side, last.part) == (e.side, e.part)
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
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        return None
    return [float(v) for v in arr]


def _stat_range(stats: Mapping[str, Any] | None, run: Sequence[Component]) -> tuple[list[float], list[float]] | None:
    """``(min, max)`` per component of a run from ``meta/stats.json``, or ``None`` when not there."""
    feature = run[0].feature
    lo, hi = _stat(stats, feature, "min"), _stat(stats, feature, "max")
    end = run[-1].position + 1
    if lo is None or hi is None or len(lo) < end or len(hi) < end:
        return None
    pos = [c.position for c in run]
    return [lo[i] for i in pos], [hi[i] for i in pos]


def _angle_unit(
    stats: Mapping[str, Any] | None, run: Sequence[Component], robot: str
) -> tuple[Literal["rad", "deg"], str]:
    """The unit of a run of joint angles: from ``meta/stats.json`` magnitudes, else from LeRobot's conventions."""
    rng = _stat_range(stats, run)
    if rng is not None:
        peak = max(max(abs(v) for v in rng[0]), max(abs(v) for v in rng[1]))
        if peak > 2 * math.pi * 1.05:
            return "deg", f"deg (|value| up to {peak:.1f} in meta/stats.json exceeds 2π)"
        return "rad", f"rad (|value| at most {peak:.2f} in meta/stats.json)"
    if all(c.name.endswith(".pos") for c in run if c.named) and any(c.named for c in run):
        return "deg", "deg (LeRobot '.pos' joint names are degrees; no statistics to check)"
    if any(r in robot.lower() for r in _SO_ARM_ROBOTS):
        return "deg", f"deg (robot_type {robot!r} records degrees; no statistics to check)"
    return "rad", "rad (assumed; no statistics to check)"


def _describe_run(run: Sequence[Component]) -> str:
    first, last = run[0], run[-1]
    names = first.name if len(run) == 1 else f"{first.name}…{last.name}"
    return f"{first.feature}[{first.position}:{last.position + 1}] " + (f"({names})" if first.named else "(no names)")


def _by(run: Sequence[Component]) -> str:
    return "(guessed from names)" if run[0].named else "(guessed from the feature key)"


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


def _is_rotation(c: Component) -> bool:
    """A thumb joint that turns the thumb across the palm rather than flexing it (left out of a hand's closure)."""
    ws = set(words(c.name))
    return "thumb" in ws and bool(ws & {"rotation", "rot", "yaw", "swing"})


def _hand_model(run: Sequence[Component]) -> Literal["inspire", "dex3", "other"]:
    """Unitree's two hands by their joint names: Inspire (six values in [0, 1]) and Dex3 (seven joint angles)."""
    ws = [words(c.name) for c in run]
    if len(run) == 6 and any(set(w) >= {"thumb", "bend"} for w in ws) and any("pinky" in w for w in ws):
        return "inspire"
    if len(run) == 7 and all(w and w[-1].isdigit() for w in ws) and sum("thumb" in w for w in ws) == 3:
        return "dex3"
    return "other"


@dataclass
class _Guess:
    """The state of one guess: classified components, statistics, the streams found so far and the notes."""

    comps: list[Component]
    stats: Mapping[str, Any] | None
    robot: str
    notes: list[str]

    def __post_init__(self) -> None:
        self.streams: dict[str, dict[str, Any]] = {}
        self.sided = any(c.side is not None and c.part in ("arm", "gripper", "hand", "ee") for c in self.comps)

    def on_side(self, c: Component, side: str) -> bool:
        return c.side == side or (not self.sided and c.side is None and side == SINGLE_ARM)

    def pick(self, parts: Sequence[str], side: str | None, *, command: bool) -> list[Component] | None:
        """The first run of these parts on ``side`` (any side for ``None``), from actions for a command."""
        chosen = [c for c in self.comps if c.part in parts and (side is None or self.on_side(c, side))]
        runs = _runs(chosen)
        preferred = [r for r in runs if r[0].measured != command] or runs
        return preferred[0] if preferred else None

    # ------------------------------------------------------------------ arms
    def arms(self) -> None:
        if not self.sided:
            unsided = [r for r in _runs([c for c in self.comps if c.part == "arm"]) if r[0].side is None]
            too_long = [r for r in unsided if len(r) > MAX_ARM_JOINTS]
            if too_long:
                run = too_long[0]
                raise DatasetError(
                    f"cannot guess a field mapping: {_describe_run(run)} holds {len(run)} joint values whose names "
                    f"name no side (left/right); one arm has at most {MAX_ARM_JOINTS} joints, so these may be two "
                    "arms, and the names do not say which joint belongs to which (names: "
                    + ", ".join(c.name for c in run)
                    + ")",
                    field="meta/info.json",
                    fix=mapping_fix(),
                )
        else:
            loose = [c for c in self.comps if c.part == "arm" and c.side is None]
            if loose:
                self.notes.append(
                    f"{_describe_run(loose)}: joint values with no side in their names; not used as an arm"
                )
        for side in ("left", "right"):
            joints = self.pick(("arm",), side, command=False)
            if joints is not None:
                f, a, b = joints[0].feature, joints[0].position, joints[-1].position + 1
                unit, why = _angle_unit(self.stats, joints, self.robot)
                self.streams[f"{side}_arm_q"] = {"column": f, "slice": [a, b], "unit": unit}
                self.notes.append(f"{_describe_run(joints)} -> {side}_arm_q in {why} {_by(joints)}")
            ee = self.pick(("ee",), side, command=False)
            if ee is not None and len(ee) >= 3:
                f, a = ee[0].feature, ee[0].position
                peak = max((abs(v) for v in (_stat(self.stats, f, "max") or [])[a : a + 3]), default=0.0)
                unit_ee = "mm" if peak > 10.0 else "m"
                self.streams[f"{side}_ee"] = {"column": f, "slice": [a, a + 3], "unit": unit_ee}
                self.notes.append(f"{_describe_run(ee[:3])} -> {side}_ee in {unit_ee} {_by(ee)}")
            quat = self.pick(("quat",), side, command=False)
            if quat is not None and len(quat) == 4:
                f, a = quat[0].feature, quat[0].position
                order = "wxyz" if quat[0].name.lower().endswith("w") else "xyzw"
                self.streams[f"{side}_ee_quat"] = {"column": f, "slice": [a, a + 4], "quat_order": order}
                self.notes.append(f"{_describe_run(quat)} -> {side}_ee_quat, order {order} {_by(quat)}")
        if not self.sided and any(s in self.streams for s in (f"{SINGLE_ARM}_arm_q", f"{SINGLE_ARM}_ee")):
            self.notes.append(
                "one arm, and its names give no side: it is called the right arm (phaselabel maps a single arm to "
                "the right arm)"
            )

    # ------------------------------------------------------------------ grippers and hands
    def grippers(self) -> None:
        for side in ("left", "right"):
            cmd = self.pick(("gripper", "hand"), side, command=True)
            state = self.pick(("gripper", "hand"), side, command=False)
            if state is not None and (
                not state[0].measured or (cmd is not None and state[0].feature == cmd[0].feature)
            ):
                state = None
            if cmd is None:
                continue
            same_joints = state is not None and [c.name for c in state] == [c.name for c in cmd]
            # the command's statistics, widened by the state's over the same joints (so that both normalise
            # into [0, 1]); a command without statistics borrows none (its units may differ from the state's)
            cmd_range = _stat_range(self.stats, cmd)
            state_range = _stat_range(self.stats, state) if state is not None and same_joints else None
            ranges = [r for r in (cmd_range, state_range if cmd_range else None) if r]
            spec, why = self.gripper_spec(cmd, ranges)
            self.streams[f"{side}_gripper"] = spec
            source = "command" if not cmd[0].measured else "measured value (no command found)"
            what = "hand" if spec.get("effector") == "hand" else "gripper"
            self.notes.append(f"{_describe_run(cmd)} -> {side}_gripper ({what} {source}), {why} {_by(cmd)}")
            if state is None:
                continue
            if same_joints:
                state_spec = {**spec, "column": state[0].feature, "slice": [state[0].position, state[-1].position + 1]}
                self.streams[f"{side}_gripper_state"] = state_spec
                ends = "normalised with the command's ends" if "closed" in spec or "reduce" in spec else "raw units"
                self.notes.append(f"{_describe_run(state)} -> {side}_gripper_state, {ends} {_by(state)}")
            else:
                state_spec, why = self.gripper_spec(state, [r for r in [_stat_range(self.stats, state)] if r])
                if len(state) == 1:
                    state_spec = {k: v for k, v in state_spec.items() if k not in ("closed", "open")}
                    why = "raw units (its joint is not named like the command's)"
                self.streams[f"{side}_gripper_state"] = state_spec
                self.notes.append(f"{_describe_run(state)} -> {side}_gripper_state, {why} {_by(state)}")

    def gripper_spec(
        self, run: list[Component], ranges: list[tuple[list[float], list[float]]]
    ) -> tuple[dict[str, Any], str]:
        """The mapping entry of one gripper or hand run and what it assumes.

        ``ranges`` are the run's (min, max) from ``meta/stats.json`` (command and state over the same joints).
        """
        f, a, b = run[0].feature, run[0].position, run[-1].position + 1
        spec: dict[str, Any] = {"column": f, "slice": [a, b]}
        hand = any(c.part == "hand" for c in run)
        lo = [min(r[0][i] for r in ranges) for i in range(len(run))] if ranges else None
        hi = [max(r[1][i] for r in ranges) for i in range(len(run))] if ranges else None
        if len(run) == 1:
            if lo is not None and hi is not None and hi[0] > lo[0]:
                closed, opened, why = lo[0], hi[0], "from meta/stats.json min/max"
            elif run[0].name.endswith(".pos"):
                closed, opened, why = 0.0, 100.0, "(LeRobot's '.pos' gripper convention; no statistics)"
            else:
                closed, opened, why = 0.0, 1.0, "(assumed normalised; no statistics)"
            spec.update(closed=closed, open=opened)
            if hand:
                spec["effector"] = "hand"
            return spec, f"closed {closed:g} / open {opened:g} {why}"
        model = _hand_model(run) if hand else "other"
        keep = list(range(len(run)))
        left_out = [
            i for i in keep if _is_rotation(run[i]) or (model == "dex3" and words(run[i].name)[-2:] == ["thumb", "0"])
        ]
        why_parts: list[str] = []
        if left_out and all(run[i].named for i in left_out):
            spec["exclude"] = [run[i].name for i in left_out]
            keep = [i for i in keep if i not in left_out]
            why_parts.append(f"without {', '.join(spec['exclude'])} (it turns the thumb, it does not close the hand)")
        spec["reduce"] = "mean"
        # Dex3 joint angles: the zero pose is the open hand. Other hands record device units whose direction per
        # finger is undocumented (fingers of one hand may even run opposite ways): teleoperated episodes start with
        # the hand open or relaxed, so each joint's open end is the one the episode starts nearer ("start").
        open_at: OpenAt = "zero" if model == "dex3" else "start"
        if lo is not None and hi is not None:
            flat = [i for i in keep if not hi[i] > lo[i]]
            if len(flat) == len(keep):
                why_parts.append("it never moves in meta/stats.json")
                lo = hi = None
            elif flat and all(run[i].named for i in flat):
                spec["exclude"] = [*spec.get("exclude", []), *(run[i].name for i in flat)]
                keep = [i for i in keep if i not in flat]
                why_parts.append(f"without {', '.join(run[i].name for i in flat)} (never moves in meta/stats.json)")
        if model == "inspire" and (
            lo is None or hi is None or (min(lo[i] for i in keep) >= -0.01 and max(hi[i] for i in keep) <= 1.01)
        ):
            spec.update(closed=0.0, open=1.0)
            why_parts.insert(0, "Inspire hand: each finger 0 = closed … 1 = open, mean of the fingers")
        elif open_at == "start" and lo is not None and hi is not None:
            spec["open_at"] = "start"  # the ends from meta/stats.json, each oriented per episode when it is read
            why_parts.insert(
                0,
                "each joint from its meta/stats.json min/max, the end the episode starts nearer is open (assumed: "
                "episodes start with the hand open; set open_at or closed/open per joint otherwise); "
                "mean of the joints",
            )
        elif lo is not None and hi is not None and all(hi[i] > lo[i] for i in keep):
            pairs = [_oriented(lo[i], hi[i], open_at) for i in keep]
            closed_v, open_v = [c for c, _ in pairs], [o for _, o in pairs]
            if len(set(closed_v)) == 1 and len(set(open_v)) == 1:
                spec.update(closed=closed_v[0], open=open_v[0])
            else:
                spec.update(closed=closed_v, open=open_v)
            rule = (
                "the end nearer 0 is open (Dex3 joint angles; the zero pose is the open hand), assumed"
                if open_at == "zero"
                else "the larger value is open (assumed; set open_at or closed/open per joint where a joint closes "
                "the other way)"
            )
            why_parts.insert(0, f"each joint from its meta/stats.json min/max, {rule}; mean of the joints")
        else:
            if open_at != "max":
                spec["open_at"] = open_at
            why_parts.insert(
                0,
                "no statistics: each joint's ends from each episode's own range, "
                + {"zero": "the end nearer 0 open", "start": "the end the episode starts nearer open"}.get(
                    open_at, "the larger value open"
                )
                + " (assumed); mean of the joints",
            )
        if hand:
            spec["effector"] = "hand"
        return spec, "; ".join(why_parts)

    # ------------------------------------------------------------------ the rest of the body
    def body(self) -> None:
        torso = self.pick(("torso",), None, command=False)
        if torso is not None and torso[0].measured:
            f, a, b = torso[0].feature, torso[0].position, torso[-1].position + 1
            unit, why = _angle_unit(self.stats, torso, self.robot)
            self.streams["torso"] = {"column": f, "slice": [a, b], "unit": unit}
            self.notes.append(f"{_describe_run(torso)} -> torso in {why} {_by(torso)}")
        base = self.base()
        for part, what in (("leg", "leg joints"), ("head", "head joints")):
            runs = [r for r in _runs([c for c in self.comps if c.part == part]) if r[0].measured]
            for run in runs:
                self.notes.append(f"{_describe_run(run)}: {what}, not used (no Episode stream for them)")
        if base is None:
            loose = [r for r in _runs([c for c in self.comps if c.part == "base"]) if r[0].measured]
            for run in loose:
                self.notes.append(f"{_describe_run(run)}: base values not recognised as x, y, yaw; not used")

    def base(self) -> str | None:
        """Map a planar base velocity (or pose) named as three consecutive x, y, yaw values; the stream or None."""
        found: list[tuple[bool, bool, list[Component]]] = []
        for key in dict.fromkeys(c.feature for c in self.comps):
            comps = [c for c in self.comps if c.feature == key]
            for i in range(len(comps) - 2):
                trio = comps[i : i + 3]
                if trio[2].position - trio[0].position != 2:
                    continue
                axes = [[w for w in words(c.name) if w not in _BASE_FILLER] for c in trio]
                if not all(len(w) == 1 for w in axes):
                    continue
                if not (axes[0][0] in _BASE_AXES[0] and axes[1][0] in _BASE_AXES[1] and axes[2][0] in _BASE_YAW):
                    continue
                rate = all(c.part == "rate" for c in trio)
                named_base = all(c.part == "base" for c in trio) or any(
                    set(words(c.name)) & {"base", "chassis", "odom", "odometry", "mobile"} for c in trio
                )
                lekiwi = rate and [c.name for c in trio] == ["x.vel", "y.vel", "theta.vel"]
                if named_base or lekiwi or (rate and any(w in words(key) for w in ("base", "chassis", "odom"))):
                    found.append((trio[0].measured, rate, trio))
        if not found:
            return None
        found.sort(key=lambda item: not item[0])  # measured first
        _, rate, trio = found[0]
        stream = "base_velocity" if rate else "base_pose"
        f, a = trio[0].feature, trio[0].position
        rng = _stat_range(self.stats, trio)
        per_s = "/s" if rate else ""
        if rng is not None and max(abs(rng[0][2]), abs(rng[1][2])) > 2 * math.pi * 1.05:
            angle, why = "deg", f"deg{per_s} (|yaw| in meta/stats.json exceeds 2π)"
        elif rng is None and trio[2].name == "theta.vel":
            angle, why = "deg", "deg/s (LeRobot's LeKiwi writes theta.vel in deg/s; no statistics)"
        else:
            angle, why = "rad", f"rad{per_s}" + (" (assumed; no statistics)" if rng is None else "")
        self.streams[stream] = {"column": f, "slice": [a, a + 3], "unit": "m", "angle_unit": angle}
        self.notes.append(f"{_describe_run(trio)} -> {stream}: x, y in m{per_s} (assumed), yaw in {why} {_by(trio)}")
        return stream


def guess_mapping(info: Mapping[str, Any], *, stats: Mapping[str, Any] | None = None) -> tuple[FieldMapping, list[str]]:
    """Guess a field mapping from a LeRobot ``meta/info.json`` (the ``generic`` profile).

    Every value of the ``observation.*`` and ``action*`` vectors is classified by its name (in every
    form LeRobot writes ``names``; :mod:`phaselabel.datasets.names`) and by its feature key into a
    side and a body part: arm joints, gripper or hand, end-effector position and quaternion, torso,
    head, legs, base. Runs of one side and part become streams: measured values from
    ``observation.*``, the gripper command from ``action`` (falling back to the measured value).
    Joints of two sides never end in one arm; legs, head and fingers are never arm joints. Joint
    units are judged from ``meta/stats.json`` magnitudes when ``stats`` is given, else from LeRobot's
    conventions (``.pos`` names are degrees). A gripper's closed/open values come from the min/max of
    its command and state in ``stats``; a hand (several finger values) becomes a gripper stream
    with ``reduce = "mean"`` (Inspire: 0 = closed … 1 = open, thumb rotation left out; other hands:
    per-joint ends from ``stats``, the larger value open unless the names say otherwise). The
    measured state of the same joints gets the command's ends. A single arm without a side is the
    right arm (:data:`SINGLE_ARM`). Galaxea and BEHAVIOR-1K layouts are recognised and get their
    built-in profile.

    Args:
        info: the parsed ``meta/info.json``.
        stats: the parsed ``meta/stats.json`` (per feature ``min``/``max`` lists), if available.

    Returns:
        The mapping and one human-readable note per guess (each also logged at info level).

    Raises:
        DatasetError: no feature's names say it is an arm signal, or the names do not decide which
            joints belong to which arm (the message lists the features, names and shapes, and the
            fix points to ``phaselabel inspect`` and ``--mapping``).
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
    comps: list[Component] = []
    for key, feat in features.items():
        if key in _DEFAULT_COLUMNS or not isinstance(feat, Mapping):
            continue
        if str(feat.get("dtype")) not in _NUMERIC_DTYPES:
            continue
        if not (key.startswith("observation") or key.startswith("action")):
            continue
        comps.extend(components(key, feat, notes))
    guess = _Guess(comps, stats, robot, notes)
    guess.arms()
    streams = guess.streams
    if not any(s in streams for s in ("left_ee", "right_ee", "left_arm_q", "right_arm_q")):
        raise DatasetError(
            "cannot guess a field mapping: no feature's names say it holds arm joint positions or an "
            "end-effector position (numeric features: " + _feature_summary(features) + ")",
            field="meta/info.json",
            fix=mapping_fix(),
        )
    guess.grippers()
    guess.body()
    for arm in ("left", "right"):
        if f"{arm}_ee" not in streams and f"{arm}_arm_q" not in streams:
            for s in (f"{arm}_gripper", f"{arm}_gripper_state"):
                if s in streams:
                    del streams[s]
                    notes.append(f"{s}: dropped, the {arm} arm has no motion signal")
    cameras = _guess_cameras(features, notes, sided=guess.sided)
    data: dict[str, Any] = {"name": "generic", "origin": "guessed: generic", **streams, "cameras": cameras}
    mapping = parse_mapping(data, origin="guessed generic mapping")
    for n in notes:
        log.info("generic profile: %s", n)
    return mapping, notes


def _feature_summary(features: Mapping[str, Any]) -> str:
    parts = []
    for key, feat in features.items():
        if key in _DEFAULT_COLUMNS or not isinstance(feat, Mapping) or str(feat.get("dtype")) not in _NUMERIC_DTYPES:
            continue
        shape = feat.get("shape")
        names = feature_names(feat.get("names"))
        shown = "no names" if names is None else "names " + ", ".join(names[:8]) + (", …" if len(names) > 8 else "")
        parts.append(f"{key} shape {list(shape) if isinstance(shape, list) else shape} ({shown})")
    return "; ".join(parts) or "none"


def missing_parts(mapping: FieldMapping) -> list[str]:
    """What the mapping does not give, one readable line each (for ``phaselabel inspect``)."""
    out: list[str] = []
    for arm in ("left", "right"):
        if getattr(mapping, f"{arm}_ee") is None and getattr(mapping, f"{arm}_arm_q") is None:
            out.append(f"no {arm} arm")
            continue
        if getattr(mapping, f"{arm}_ee") is None:
            out.append(f"no {arm} end-effector position (the {arm} arm is segmented on its joints)")
        if getattr(mapping, f"{arm}_gripper") is None:
            out.append(f"no {arm} gripper or hand command (no grasp/release events on the {arm} arm)")
        if getattr(mapping, f"{arm}_gripper_state") is None:
            out.append(f"no measured {arm} gripper or hand state")
    if mapping.base_velocity is None and mapping.base_pose is None:
        out.append("no base (a fixed base: no NAV phases)")
    if mapping.torso is None:
        out.append("no torso")
    cams = dict(mapping.cameras.items())
    if not cams:
        out.append("no cameras (the reasoner sees no pictures)")
    else:
        out.extend(f"no {c.replace('_', ' ')} camera" for c in ("head", "left_wrist", "right_wrist") if c not in cams)
    if not mapping.reference:
        out.append("no reference annotations")
    return out


def _guess_cameras(features: Mapping[str, Any], notes: list[str], *, sided: bool) -> dict[str, str]:
    videos = [k for k, f in features.items() if isinstance(f, Mapping) and f.get("dtype") == "video"]
    videos = [k for k in videos if not any(w in k.lower() for w in ("depth", "seg", "mask"))]
    cams: dict[str, str] = {}
    for key in videos:
        tok = words(key.removeprefix("observation.images."))
        wrist = any(t.startswith(w) for t in tok for w in ("wrist", "hand", "gripper"))
        side = side_of(tok)
        if wrist:
            role = f"{side or SINGLE_ARM}_wrist"
            if role not in cams and (side is not None or not sided):
                cams[role] = key
    rest = [k for k in videos if k not in cams.values()]
    for word in _CAMERA_HEAD_WORDS:
        hit = next((k for k in rest if word in words(k.removeprefix("observation.images."))), None)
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
