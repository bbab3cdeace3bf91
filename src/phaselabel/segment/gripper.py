"""Gripper close/open events from the normalised command (design §2.3).

An event found here has no ``role`` yet; :mod:`phaselabel.segment.possession` classifies it (grasp,
release, pre-grasp opening, missed grasp, …) from the gripper's evidence, and the segmentation carries
the classified events from then on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

__all__ = ["CloseEvidence", "EventRole", "GripperEvent", "HoldEvidence", "gripper_events"]

#: What a classified event is to the arm's possession (design §2.3): ``grasp`` (a close that starts a hold),
#: ``missed_grasp`` (a close on nothing after an approach), ``relax`` (a close on nothing with no approach
#: before it), ``release`` (an open that ends a hold), ``pre_grasp`` (an open with nothing held), ``regrasp``
#: (an open while holding that a close on the object soon follows, and that close: the hold goes on).
EventRole = Literal["grasp", "missed_grasp", "relax", "release", "pre_grasp", "regrasp"]
#: What a hold rests on: ``blocked`` (measured closure stopped short of the command), ``aperture`` (a
#: parallel gripper stopped before fully closed), ``command-only`` / ``state-only`` (only one recorded).
HoldEvidence = Literal["blocked", "aperture", "command-only", "state-only"]
#: What the judgement of a close rests on: a hold's evidence, or ``unblocked`` (the measured closure
#: reached the command, and a parallel gripper closed fully).
CloseEvidence = Literal["blocked", "aperture", "unblocked", "command-only", "state-only"]


@dataclass(frozen=True, slots=True, kw_only=True)
class GripperEvent:
    """A one-frame gripper event.

    Attributes:
        arm: ``"left"`` or ``"right"``.
        kind: ``"close"`` (command decreasing towards 0) or ``"open"``.
        frame: first frame of the closing/opening run.
        t_s: time of that frame, seconds.
        role: what the event is to the arm's possession, once classified (None: not classified).
        evidence: for a classified close, what its judgement rests on (None for opens and unclassified events).
    """

    arm: Literal["left", "right"]
    kind: Literal["close", "open"]
    frame: int
    t_s: float
    role: EventRole | None = None
    evidence: CloseEvidence | None = None

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict with the design §7 keys, plus ``role`` and ``evidence`` (null for opens) once classified."""
        out: dict[str, object] = {"arm": self.arm, "kind": self.kind, "frame": self.frame, "t_s": round(self.t_s, 6)}
        if self.role is not None:
            out["role"] = self.role
            out["evidence"] = self.evidence
        return out


def gripper_events(
    command: NDArray[np.float64],
    timestamps: NDArray[np.float64],
    *,
    arm: Literal["left", "right"],
    min_change: float,
    deadband: float,
    onset_tolerance: float,
) -> list[GripperEvent]:
    """Close and open events of one normalised gripper command (0 = closed … 1 = open).

    A closing (opening) run is a monotone decrease (increase) of at least
    ``min_change`` from the preceding extreme; wiggles smaller than that, in either
    direction, do not end a run and are not events. The event frame is where the
    command leaves the plateau for good: the first frame after it last lay within
    ``onset_tolerance`` of that extreme, moved back over the frames just before that
    already moved the same way by more than ``deadband`` (a gentle start of the ramp).
    Small tremor on a teleoperated plateau therefore does not pull the event early. Per-frame
    changes of at most ``deadband`` count as no change.

    Args:
        command: (T,) normalised command.
        timestamps: (T,) seconds.
        arm: which arm the command belongs to.
        min_change: smallest run amplitude, normalised units.
        deadband: per-frame change treated as none, normalised units.
        onset_tolerance: how far from the extreme the command may wander before the run starts,
            normalised units.

    Returns:
        Events sorted by frame; close and open events alternate.
    """
    g = np.asarray(command, dtype=np.float64)
    d = np.diff(g)
    steps = np.flatnonzero(np.abs(d) > deadband)
    events: list[GripperEvent] = []
    if steps.size == 0:
        return events
    hi = lo = float(g[0])
    hi_frame = lo_frame = 0
    direction = 0  # +1 after an open, -1 after a close, 0 before the first event

    def onset(extreme_frame: int, near: NDArray[np.bool_], sign: int) -> int:
        # first frame beyond the tolerance band around the extreme ...
        frame = extreme_frame + int(np.flatnonzero(near)[-1]) + 1
        # ... moved back over the frames that already moved the same way (a gentle start of the ramp)
        while frame - 1 > extreme_frame and sign * (g[frame - 1] - g[frame - 2]) > deadband:
            frame -= 1
        return frame

    for k, v in zip(steps.tolist(), g[steps + 1].tolist(), strict=True):
        if direction != -1 and v > hi:
            hi, hi_frame = v, k + 1
        if direction != 1 and v < lo:
            lo, lo_frame = v, k + 1
        if direction != -1 and hi - v >= min_change:
            frame = onset(hi_frame, g[hi_frame : k + 2] >= hi - onset_tolerance, -1)
            events.append(GripperEvent(arm=arm, kind="close", frame=frame, t_s=float(timestamps[frame])))
            direction, lo, lo_frame = -1, v, k + 1
        elif direction != 1 and v - lo >= min_change:
            frame = onset(lo_frame, g[lo_frame : k + 2] <= lo + onset_tolerance, 1)
            events.append(GripperEvent(arm=arm, kind="open", frame=frame, t_s=float(timestamps[frame])))
            direction, hi, hi_frame = 1, v, k + 1
    return events
