"""Cross-stream combination (design §2.4): per-frame primary label by priority, context sets, initial phases."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from phaselabel._shared.arrays import BoolArray
from phaselabel._shared.runs import value_runs
from phaselabel.segment.gripper import GripperEvent

__all__ = [
    "ARM_LABELS",
    "LABELS",
    "ArmState",
    "PhaseLabel",
    "RawPhase",
    "attach_events",
    "combine_streams",
    "primary_codes",
    "priority",
]

#: A phase's primary label.
PhaseLabel = Literal["STABLE", "NAV", "TORSO", "LEFT", "RIGHT", "BOTH"]
#: Which arms move in a phase.
ArmState = Literal["LEFT", "RIGHT", "BOTH", "STABLE"]

#: Primary labels, in code order (index = code). Priority tiers: ARM ≻ TORSO ≻ NAV ≻ STABLE.
LABELS: tuple[PhaseLabel, ...] = ("STABLE", "NAV", "TORSO", "LEFT", "RIGHT", "BOTH")
ARM_LABELS: frozenset[PhaseLabel] = frozenset({"LEFT", "RIGHT", "BOTH"})
_TIER = {"STABLE": 0, "NAV": 1, "TORSO": 2, "LEFT": 3, "RIGHT": 3, "BOTH": 3}
_NAV_BIT, _TORSO_BIT = 1, 2


def priority(label: PhaseLabel) -> int:
    """Priority tier of a primary label: 3 arm, 2 torso, 1 navigation, 0 stable."""
    return _TIER[label]


class RawPhase(NamedTuple):
    """A phase before it is finalised: a frame range, its primary label, context and events.

    Attributes:
        start: first frame.
        end: frame after the last.
        label: primary label (one of :data:`LABELS`).
        context: lower-priority activity seen inside the phase.
        events: gripper events whose frame lies in ``[start, end)``.
    """

    start: int
    end: int
    label: PhaseLabel
    context: frozenset[str]
    events: tuple[GripperEvent, ...] = ()

    @property
    def n_frames(self) -> int:
        """Length in frames."""
        return self.end - self.start


def primary_codes(left: BoolArray, right: BoolArray, torso_only: BoolArray, nav: BoolArray) -> NDArray[np.int8]:
    """Per-frame primary label code (index into :data:`LABELS`) by ARM ≻ TORSO ≻ NAV ≻ STABLE."""
    code = np.zeros(left.shape[0], np.int8)
    code[nav] = 1
    code[torso_only] = 2
    code[left] = 3
    code[right] = 4
    code[left & right] = 5
    return code


def combine_streams(
    left: BoolArray,
    right: BoolArray,
    torso_only: BoolArray,
    torso_active: BoolArray,
    nav: BoolArray,
    events: Sequence[GripperEvent] = (),
) -> list[RawPhase]:
    """Initial phases: maximal runs of the per-frame primary label, with context sets.

    Context holds concurrent lower-priority activity: ``NAV`` and ``TORSO`` (the torso
    moving, torso-only or not) during an arm phase, ``NAV`` during a ``TORSO`` phase.

    Args:
        left, right: (T,) torso-filtered arm activity.
        torso_only: (T,) torso moving while both arms are still.
        torso_active: (T,) torso moving at all.
        nav: (T,) base moving.
        events: gripper events, attached to the phase containing their frame.

    Returns:
        Phases that are mutually exclusive and cover ``[0, T)``.
    """
    code = primary_codes(left, right, torso_only, nav)
    starts, ends = value_runs(code)
    ctx_bits = np.where(code >= 2, nav.astype(np.int8) * _NAV_BIT, 0).astype(np.int8)
    ctx_bits |= np.where(code >= 3, torso_active.astype(np.int8) * _TORSO_BIT, 0).astype(np.int8)
    # OR-reduce the context bits over each run
    any_nav = np.add.reduceat((ctx_bits & _NAV_BIT) > 0, starts) > 0
    any_torso = np.add.reduceat((ctx_bits & _TORSO_BIT) > 0, starts) > 0
    phases = []
    for s, e, c, n, tq in zip(
        starts.tolist(), ends.tolist(), code[starts].tolist(), any_nav.tolist(), any_torso.tolist(), strict=True
    ):
        ctx = frozenset(name for name, on in (("NAV", n), ("TORSO", tq)) if on)
        phases.append(RawPhase(s, e, LABELS[c], ctx))
    return attach_events(phases, events)


def attach_events(phases: Sequence[RawPhase], events: Sequence[GripperEvent]) -> list[RawPhase]:
    """Give every phase the events whose frame it contains (each event lands in exactly one phase)."""
    if not phases:
        return []
    starts = np.array([p.start for p in phases])
    ordered = sorted(events, key=lambda e: (e.frame, e.arm))
    frames_ = np.array([e.frame for e in ordered], dtype=np.intp)
    if frames_.size and (frames_.min() < 0 or frames_.max() >= phases[-1].end):
        bad = int(frames_[(frames_ < 0) | (frames_ >= phases[-1].end)][0])
        raise ValueError(f"gripper event at frame {bad} lies outside the phases [0, {phases[-1].end})")
    owner = (np.searchsorted(starts, frames_, side="right") - 1).tolist()
    buckets: list[list[GripperEvent]] = [[] for _ in phases]
    for k, ev in zip(owner, ordered, strict=True):
        buckets[k].append(ev)
    return [
        p if not b and not p.events else RawPhase(p.start, p.end, p.label, p.context, tuple(b))
        for p, b in zip(phases, buckets, strict=True)
    ]
