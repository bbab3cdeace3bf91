"""Possession (design §2.3): whether an arm holds something, per frame, from the gripper's evidence.

Whether an arm holds something is inferred, never assumed from the next event. Each close is judged once
its closing ramp has ended and :attr:`~phaselabel.config.PossessionConfig.settle_s` has passed, on the
median of the next :attr:`~phaselabel.config.PossessionConfig.judge_window_s` (cut at the next event):

* command and measured state recorded: ``blocked`` when the measured closure stays at least
  ``blocked_margin`` more open than the command (an object stops the fingers); else, for a parallel
  gripper, ``aperture`` when it stopped above ``fully_closed_below`` and at least ``aperture_margin``
  short of the command (something thin between the fingers); else ``unblocked`` (nothing in the hand:
  it reached its command, even a partial one);
* only the command: ``command-only``. A parallel gripper's close is taken as a grasp held until the next
  open (the behaviour before possession was inferred); a hand's only when an approach preceded it;
* only the measured state (the events then come from it): ``state-only``, on something when it stopped
  above ``fully_closed_below``; for a hand only when an approach preceded it.

Then, in order, with ``holding`` false at the start:

* a close while not holding: ``grasp`` when it ended on something (the hold starts at its frame);
  otherwise ``missed_grasp`` when an approach preceded it, else ``relax`` (a hand relaxing, a gripper
  closing at rest). An approach preceded it when the event before it was a pre-grasp opening, or the arm
  moved by itself within ``approach_window_s`` before it, not counting the withdrawal after a release (the
  first run of motion after the release);
* an open while holding: ``regrasp`` (a loosening) when a close that ends on something follows within
  ``regrasp_within_s``, and that close is a ``regrasp`` too: the hold goes on; else ``release`` (the hold
  ends at its frame);
* an open while not holding: ``pre_grasp``, part of the approach, never a release.

Holds are half-open frame ranges ``[start_frame, end_frame)``: disjoint, sorted, inside ``[0, T)``, each
starting at a ``grasp`` close. A measured state outside ``[-tol, 1 + tol]`` (raw units) or one that does
not follow the open command is not compared; the track says so in its notes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Literal, get_args

import numpy as np

from phaselabel._shared.arrays import BoolArray, FloatArray
from phaselabel.config import PossessionConfig, frames
from phaselabel.episode import Arm, Effector
from phaselabel.segment.gripper import CloseEvidence, EventRole, GripperEvent, HoldEvidence

__all__ = [
    "ACT_ROLES",
    "EVIDENCE_WORDS",
    "HOLDING_ROLES",
    "CloseEvidence",
    "CloseJudgement",
    "EventRole",
    "Hold",
    "HoldEvidence",
    "PossessionTrack",
    "Sources",
    "classify_events",
    "comparable_state",
    "holds_from_events",
    "judge_close",
    "possession_track",
    "track_from_events",
]

#: Which signals a track was inferred from: ``events`` is a track rebuilt from already classified (or
#: unclassified) events, without the signals.
Sources = Literal["command+state", "command", "state", "events", "none"]
#: Roles of the events that act on what is held (the others leave it as it was).
ACT_ROLES: frozenset[EventRole] = frozenset({"grasp", "missed_grasp", "release"})
#: Roles after which the arm holds something.
HOLDING_ROLES: frozenset[EventRole] = frozenset({"grasp", "regrasp"})
_HOLD_EVIDENCE: frozenset[str] = frozenset(get_args(HoldEvidence))
#: Each judgement's evidence in words (prompt facts, row descriptions).
EVIDENCE_WORDS: dict[CloseEvidence, str] = {
    "blocked": "the measured closure stopped short of the command",
    "aperture": "the gripper stopped before fully closed",
    "unblocked": "the measured closure reached the command",
    "command-only": "only the command is recorded",
    "state-only": "only the measured state is recorded",
}


@dataclass(frozen=True, slots=True, kw_only=True)
class Hold:
    """One interval in which an arm holds something.

    Attributes:
        start_frame, end_frame: half-open frame range; it starts at a ``grasp`` close and ends at the
            ``release`` open (or the episode end).
        start_s, end_s: the same in seconds (``end_s`` is the episode end when it lasts to the end).
        evidence: what the grasp's judgement rested on.
    """

    start_frame: int
    end_frame: int
    start_s: float
    end_s: float
    evidence: HoldEvidence


@dataclass(frozen=True, slots=True, kw_only=True)
class CloseJudgement:
    """How one close was judged.

    Attributes:
        frame: the close event's frame.
        from_frame, to_frame: the judged frames ``[from_frame, to_frame)``.
        command: median normalised command there (None without a command).
        closure: median measured closure there, normalised (None without a comparable state).
        on_object: the close ended on something.
        firm: the evidence decides by itself; a hand judged from one signal only is on an object only when
            an approach preceded the close.
        evidence: what the judgement rests on.
    """

    frame: int
    from_frame: int
    to_frame: int
    command: float | None
    closure: float | None
    on_object: bool
    firm: bool
    evidence: CloseEvidence

    @property
    def shortfall(self) -> float | None:
        """How far the measured closure stayed more open than the command, normalised (None without both)."""
        if self.command is None or self.closure is None:
            return None
        return self.closure - self.command


@dataclass(frozen=True, kw_only=True)
class PossessionTrack:
    """What one arm holds over an episode, with the classified gripper events it was inferred from.

    Attributes:
        arm: ``left`` or ``right``.
        effector: ``gripper`` or ``hand``.
        sources: which signals were used.
        n_frames: ``T``.
        events: this arm's gripper events, classified (``role`` and, for closes, ``evidence`` set), by frame.
        holds: the held intervals, disjoint and sorted.
        judgements: one per close, in order.
        notes: what was used and what was not, in words (for provenance and the prompt).
    """

    arm: Arm
    effector: Effector
    sources: Sources
    n_frames: int
    events: tuple[GripperEvent, ...] = ()
    holds: tuple[Hold, ...] = ()
    judgements: tuple[CloseJudgement, ...] = ()
    notes: tuple[str, ...] = ()

    @property
    def has_evidence(self) -> bool:
        """Whether the track was inferred from a recorded gripper signal (not rebuilt from events)."""
        return self.sources in ("command+state", "command", "state")

    @property
    def classified(self) -> bool:
        """Whether its events carry possession roles: inferred from a signal, or rebuilt from classified events."""
        return self.has_evidence or any(e.role is not None for e in self.events)

    def held_mask(self) -> BoolArray:
        """(T,) whether the arm holds something at each frame."""
        mask = np.zeros(self.n_frames, dtype=bool)
        for h in self.holds:
            mask[h.start_frame : h.end_frame] = True
        return mask

    def hold_at(self, frame: int) -> Hold | None:
        """The hold that covers ``frame``, or None."""
        return next((h for h in self.holds if h.start_frame <= frame < h.end_frame), None)

    def holding_at(self, frame: int) -> bool:
        """Whether the arm holds something at ``frame``."""
        return self.hold_at(frame) is not None

    def judgement(self, frame: int) -> CloseJudgement | None:
        """The judgement of the close at ``frame``, or None."""
        return next((j for j in self.judgements if j.frame == frame), None)


def comparable_state(
    command: FloatArray | None, state: FloatArray | None, *, config: PossessionConfig
) -> tuple[FloatArray | None, str | None]:
    """The measured state as a normalised closure, when it can be compared with the command.

    Args:
        command: (T,) normalised command, or None.
        state: (T,) measured state, or None.
        config: the range tolerance and the blocked margin (the largest median gap from an open command).

    Returns:
        ``(closure, note)``: the state clipped to [0, 1], or None with a note that says why it is not used
        (raw units, or it does not follow the command while the command is open).
    """
    if state is None:
        return None, None
    s = np.asarray(state, dtype=np.float64)
    tol = config.state_range_tolerance
    lo, hi = float(s.min()), float(s.max())
    if lo < -tol or hi > 1 + tol:
        return None, f"measured state in raw units ({lo:.3g} to {hi:.3g}, outside [0, 1]): not compared"
    if command is not None:
        open_ = command >= 1.0 - config.blocked_margin
        if open_.any():
            gap = float(np.median(np.abs(s[open_] - command[open_])))
            if gap > config.blocked_margin:
                return None, f"measured state does not follow the open command (median gap {gap:.2f}): not compared"
    return np.clip(s, 0.0, 1.0), None


def judge_close(
    frame: int,
    end_frame: int,
    *,
    command: FloatArray | None,
    closure: FloatArray | None,
    effector: Effector,
    ramp_tolerance: float,
    settle_frames: int,
    window_frames: int,
    config: PossessionConfig,
) -> CloseJudgement:
    """Judge one close: did it end on something (rules in the module docstring)?

    Args:
        frame: the close event's frame.
        end_frame: the next event's frame, or ``T``.
        command: (T,) normalised command, or None.
        closure: (T,) comparable measured closure (:func:`comparable_state`), or None.
        effector: ``gripper`` or ``hand``.
        ramp_tolerance: the ramp has ended at the first frame within this of the run's lowest value,
            normalised units.
        settle_frames: frames after the ramp's end before the judged frames.
        window_frames: how many frames are judged.
        config: the blocked and aperture margins and the fully-closed level.

    Raises:
        ValueError: neither signal is given, or the frame range is empty.
    """
    signal = command if command is not None else closure
    if signal is None or not 0 <= frame < end_frame:
        raise ValueError(f"a close needs a signal and frame < end_frame, got frames {frame} and {end_frame}")
    run = signal[frame:end_frame]
    ramp_end = frame + int(np.argmax(run <= float(run.min()) + ramp_tolerance))
    lo = min(ramp_end + settle_frames, end_frame - 1)
    hi = max(min(lo + window_frames, end_frame), lo + 1)
    cmd = None if command is None else float(np.median(command[lo:hi]))
    got = None if closure is None else float(np.median(closure[lo:hi]))
    gripper = effector == "gripper"
    evidence: CloseEvidence
    if cmd is not None and got is not None:
        firm = True
        if got - cmd >= config.blocked_margin:
            on, evidence = True, "blocked"
        elif gripper and got > config.fully_closed_below and got - cmd >= config.aperture_margin:
            on, evidence = True, "aperture"
        else:
            on, evidence = False, "unblocked"
    elif cmd is not None:
        on, firm, evidence = True, gripper, "command-only"
    else:
        assert got is not None
        on, firm, evidence = got > config.fully_closed_below, gripper, "state-only"
    return CloseJudgement(
        frame=frame,
        from_frame=lo,
        to_frame=hi,
        command=cmd,
        closure=got,
        on_object=on,
        firm=firm,
        evidence=evidence,
    )


def _withdrawal_end(moving: BoolArray, release_frame: int) -> int:
    """End of the withdrawal after a release: the first run of motion from ``release_frame`` on.

    Returns ``release_frame`` when the arm does not move again.
    """
    after = moving[release_frame:]
    if not after.any():
        return release_frame
    first = release_frame + int(np.argmax(after))
    rest = ~moving[first:]
    return first + int(np.argmax(rest)) if rest.any() else moving.shape[0]


def classify_events(
    events: Sequence[GripperEvent],
    *,
    moving: BoolArray,
    command: FloatArray | None,
    closure: FloatArray | None,
    fps: float,
    effector: Effector = "gripper",
    ramp_tolerance: float,
    config: PossessionConfig,
) -> tuple[list[GripperEvent], list[CloseJudgement]]:
    """Classify one arm's gripper events (rules in the module docstring).

    Args:
        events: the arm's events, sorted by frame (from the command, or from the state without one).
        moving: (T,) whether the arm moves by itself.
        command: (T,) normalised command, or None.
        closure: (T,) comparable measured closure, or None.
        fps: frame rate, Hz (converts the config's seconds).
        effector: ``gripper`` or ``hand``.
        ramp_tolerance: see :func:`judge_close`, normalised units.
        config: the thresholds.

    Returns:
        The events with ``role`` (and, for closes, ``evidence``) set, and one judgement per close.
    """
    n_frames = moving.shape[0]
    ordered = sorted(events, key=lambda e: e.frame)
    if ordered and command is None and closure is None:
        raise ValueError("gripper events need the command or the measured state they came from")
    settle = frames(config.settle_s, fps, minimum=0)
    window = frames(config.judge_window_s, fps)
    approach_frames = frames(config.approach_window_s, fps, minimum=0)
    ends = [e.frame for e in ordered[1:]] + [n_frames]
    judged: dict[int, CloseJudgement] = {
        i: judge_close(
            e.frame,
            max(ends[i], e.frame + 1),
            command=command,
            closure=closure,
            effector=effector,
            ramp_tolerance=ramp_tolerance,
            settle_frames=settle,
            window_frames=window,
            config=config,
        )
        for i, e in enumerate(ordered)
        if e.kind == "close"
    }
    out: list[GripperEvent] = []
    holding = False
    last_release: int | None = None
    for i, e in enumerate(ordered):
        role: EventRole
        if e.kind == "open":
            if not holding:
                role = "pre_grasp"
            else:
                nxt = judged.get(i + 1)
                soon = nxt is not None and ordered[i + 1].t_s - e.t_s <= config.regrasp_within_s
                if soon and nxt is not None and nxt.on_object:
                    role = "regrasp"
                else:
                    role, holding, last_release = "release", False, e.frame
            out.append(replace(e, role=role, evidence=None))
            continue
        jd = judged[i]
        if holding:
            role = "regrasp"
        else:
            approach = (i > 0 and out[i - 1].role == "pre_grasp") or _moved_before(
                moving, e.frame, approach_frames, last_release
            )
            if jd.on_object and (jd.firm or approach):
                role, holding = "grasp", True
            else:
                role = "missed_grasp" if approach else "relax"
        out.append(replace(e, role=role, evidence=jd.evidence))
    return out, [judged[i] for i in sorted(judged)]


def _moved_before(moving: BoolArray, frame: int, window: int, last_release: int | None) -> bool:
    """Whether the arm moved by itself in the ``window`` frames before ``frame``, the withdrawal excluded."""
    lo = max(0, frame - window)
    if last_release is not None:
        lo = max(lo, _withdrawal_end(moving, last_release))
    return bool(moving[lo:frame].any())


def _frame_time(timestamps: FloatArray, fps: float, frame: int) -> float:
    return float(timestamps[frame]) if frame < timestamps.shape[0] else float(timestamps[-1] + 1.0 / fps)


def holds_from_events(events: Sequence[GripperEvent], timestamps: FloatArray, fps: float) -> tuple[Hold, ...]:
    """The held intervals that one arm's events imply.

    A ``grasp`` close starts a hold, a ``release`` open ends it; the other roles leave it as it was.
    Unclassified events are read as before possession was inferred: a close holds until the next open, and
    a first event that is an open ends a hold held since the recording began (evidence ``command-only``).

    Args:
        events: one arm's events, sorted by frame.
        timestamps: (T,) seconds.
        fps: frame rate, Hz (the end time of the last frame).

    Returns:
        Disjoint, sorted holds inside ``[0, T)``.
    """
    n_frames = timestamps.shape[0]
    spans: list[tuple[int, int, HoldEvidence]] = []
    start: int | None = None
    evidence: HoldEvidence = "command-only"
    for k, e in enumerate(sorted(events, key=lambda x: x.frame)):
        starts = e.role == "grasp" or (e.role is None and e.kind == "close")
        ends = e.role == "release" or (e.role is None and e.kind == "open")
        if starts and start is None:
            start = e.frame
            evidence = e.evidence if e.evidence in _HOLD_EVIDENCE else "command-only"  # type: ignore[assignment]
        elif ends and start is not None:
            spans.append((start, e.frame, evidence))
            start = None
        elif ends and k == 0 and e.role is None and e.frame > 0:
            spans.append((0, e.frame, "command-only"))
    if start is not None:
        spans.append((start, n_frames, evidence))
    return tuple(
        Hold(
            start_frame=a,
            end_frame=b,
            start_s=_frame_time(timestamps, fps, a),
            end_s=_frame_time(timestamps, fps, b),
            evidence=ev,
        )
        for a, b, ev in spans
        if b > a
    )


def _notes(sources: Sources, effector: Effector, config: PossessionConfig) -> tuple[str, ...]:
    who = "hand" if effector == "hand" else "gripper"
    if sources == "command+state":
        return (
            f"possession from the {who} command and its measured state (blocked at a shortfall of "
            f"{config.blocked_margin:g}"
            + (f", aperture above {config.fully_closed_below:g}" if effector == "gripper" else "")
            + ")",
        )
    if sources == "command":
        rule = (
            "a close is taken as a grasp held until the next open"
            if effector == "gripper"
            else "a close after an approach is taken as a grasp held until the next open, one without as relaxing"
        )
        return (f"possession from the {who} command only (command-only): {rule}",)
    if sources == "state":
        return (
            f"possession from the measured {who} state only (state-only, events from it): a close that stops "
            f"above {config.fully_closed_below:g} is taken as a grasp"
            + (" after an approach" if effector == "hand" else ""),
        )
    return (f"no {who} signal: possession unknown",)


def possession_track(
    events: Sequence[GripperEvent],
    timestamps: FloatArray,
    fps: float,
    *,
    arm: Arm,
    moving: BoolArray,
    command: FloatArray | None,
    state: FloatArray | None,
    effector: Effector = "gripper",
    ramp_tolerance: float,
    config: PossessionConfig | None = None,
) -> PossessionTrack:
    """The possession track of one arm (rules in the module docstring).

    Args:
        events: this arm's gripper events, sorted by frame; from the command, or from the (comparable)
            measured state when there is no command.
        timestamps: (T,) seconds.
        fps: frame rate, Hz.
        arm: ``left`` or ``right``.
        moving: (T,) whether the arm moves by itself (activity after torso filtering).
        command: (T,) normalised command, or None.
        state: (T,) measured state, or None; used only when :func:`comparable_state` accepts it.
        effector: ``gripper`` or ``hand``.
        ramp_tolerance: a closing ramp has ended within this of its lowest value, normalised units.
        config: the thresholds (default :class:`~phaselabel.config.PossessionConfig`).

    Returns:
        The classified events, the holds, the judgements and notes on what was used.
    """
    cfg = config or PossessionConfig()
    closure, rejected = comparable_state(command, state, config=cfg)
    sources: Sources
    if command is not None:
        sources = "command+state" if closure is not None else "command"
    else:
        sources = "state" if closure is not None else "none"
    notes = _notes(sources, effector, cfg) + ((rejected,) if rejected else ())
    if sources == "none":
        return PossessionTrack(arm=arm, effector=effector, sources=sources, n_frames=moving.shape[0], notes=notes)
    classified, judgements = classify_events(
        events,
        moving=moving,
        command=command,
        closure=closure,
        fps=fps,
        effector=effector,
        ramp_tolerance=ramp_tolerance,
        config=cfg,
    )
    return PossessionTrack(
        arm=arm,
        effector=effector,
        sources=sources,
        n_frames=moving.shape[0],
        events=tuple(classified),
        holds=holds_from_events(classified, timestamps, fps),
        judgements=tuple(judgements),
        notes=notes,
    )


def track_from_events(arm: Arm, events: Sequence[GripperEvent], timestamps: FloatArray, fps: float) -> PossessionTrack:
    """A track rebuilt from events alone (sources ``events``), for callers that have no track.

    Classified events give the holds their roles imply (the track is then :attr:`~PossessionTrack.classified`);
    unclassified ones are read as before possession was inferred (:func:`holds_from_events`).
    """
    mine = tuple(sorted((e for e in events if e.arm == arm), key=lambda e: e.frame))
    return PossessionTrack(
        arm=arm,
        effector="gripper",
        sources="events",
        n_frames=int(timestamps.shape[0]),
        events=mine,
        holds=holds_from_events(mine, timestamps, fps),
    )
