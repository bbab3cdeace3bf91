"""Arm rows follow the possession track (design §2.3, §4): exact rows for every possession case.

Phases, answers and classified events are hand-built (10 Hz); the track holds what the events' roles
imply. The answers are a model's, some of them wrong the way the issue reports (a pre-grasp opening
taken for a release, a hand relaxing taken for a second grasp), so the rows show what the track repairs.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

import pytest

import phaselabel
from phaselabel.aggregate.possession import (
    GRASP_OF_NOTHING_RULE,
    HOLD_OF_NOTHING_RULE,
    RELAX_RULE,
    RELEASE_OF_NOTHING_RULE,
    repair_possession,
    tag_evidence,
)
from phaselabel.aggregate.rows import MISSED_GRASP_RULE, StreamRow
from phaselabel.aggregate.split import SPLIT_RULE
from phaselabel.config import AggregateConfig
from phaselabel.reason.schema import ArmAnswer, Holding, PhaseAnswer
from phaselabel.segment.gripper import GripperEvent
from phaselabel.segment.possession import PossessionTrack
from support.aggregate_builders import FPS, aggregate_spans, track
from support.hands import hand_pick_episode

#: Still phases left whole: the tests of a rule on one phase's row, not of the gripper-event cut.
WHOLE_STILL = AggregateConfig(split_still_phases=False)
Row = tuple[str, int, int, str, str | None, tuple[str, ...]]


def _ev(kind: str, frame: int, role: str, evidence: str | None = None) -> GripperEvent:
    return GripperEvent(arm="left", kind=kind, frame=frame, t_s=frame / FPS, role=role, evidence=evidence)  # type: ignore[arg-type]


def _close(frame: int, role: str, evidence: str = "blocked") -> GripperEvent:
    return _ev("close", frame, role, evidence)


def _open(frame: int, role: str) -> GripperEvent:
    return _ev("open", frame, role)


def _answer(verb: str, event: str = "OTHERS", obj: str | None = "cup") -> PhaseAnswer:
    return PhaseAnswer(
        summary=f"left {verb}",
        nav_target=None,
        left=ArmAnswer(verb=verb, object=obj, contact=obj is not None, event=event),  # type: ignore[arg-type]
        right=ArmAnswer(verb="idle", object=None, contact=False, event="STABLE"),
        holding=Holding(left=None, right=None, same_object=False),
    )


def _rows(
    spans: Sequence[tuple[int, int, str]],
    answers: Sequence[PhaseAnswer],
    events: Sequence[GripperEvent],
    *,
    effector: str = "hand",
    sources: str = "command+state",
    config: AggregateConfig | None = None,
) -> tuple[list[Row], list[StreamRow], Counter[str]]:
    """The left rows as (kind, start, end, event, object, provenance without the answer's ``vl``)."""
    left = track("left", events, spans[-1][1], effector=effector, sources=sources)
    agg = aggregate_spans(spans, answers, events, possession={"left": left}, config=config)
    rows = agg.streams["left"]
    summary = [(r.kind, r.start_frame, r.end_frame, r.event, r.object, r.provenance[1:]) for r in rows]
    return summary, rows, agg.report.rules


# ------------------------------------------------------------------ pre-grasp opening, grasp, hold, release
@pytest.mark.parametrize(("sources", "evidence"), [("command+state", "blocked"), ("command", "command-only")])
def test_a_pre_grasp_opening_inside_the_reach_is_part_of_the_grasp_row(sources: str, evidence: str) -> None:
    events = [_open(10, "pre_grasp"), _close(30, "grasp", evidence), _open(55, "release")]
    rows, _, _ = _rows([(0, 70, "LEFT")], [_answer("move")], events, sources=sources)
    tag = f"possession:{evidence}"
    assert rows == [
        ("grasp", 0, 36, "ACQUIRE", "cup", (SPLIT_RULE, "approach+acquire->grasp", tag)),
        ("hold", 36, 55, "OTHERS", "cup", (SPLIT_RULE, tag)),
        ("release", 55, 70, "RELEASE", "cup", (SPLIT_RULE, tag)),
    ]


def test_a_pre_grasp_opening_the_model_calls_a_release_is_repaired_to_approach() -> None:
    events = [_open(10, "pre_grasp"), _close(30, "grasp"), _open(80, "release")]
    spans = [(0, 20, "STABLE"), (20, 50, "LEFT"), (50, 75, "STABLE"), (75, 100, "LEFT")]
    answers = [_answer("open the gripper", "RELEASE"), _answer("reach"), _answer("hold", "STABLE"), _answer("lower")]
    rows, _, rules = _rows(spans, answers, events)
    assert rows == [
        (
            "grasp",
            0,
            36,
            "ACQUIRE",
            "cup",
            (RELEASE_OF_NOTHING_RULE, SPLIT_RULE, "merge:compatible", "approach+acquire->grasp", "possession:blocked"),
        ),
        ("hold", 36, 80, "OTHERS", "cup", (SPLIT_RULE, "merge:compatible", "possession:blocked")),
        ("release", 80, 100, "RELEASE", "cup", (SPLIT_RULE, "possession:blocked")),
    ]
    assert rules[RELEASE_OF_NOTHING_RULE] == 1
    # without the track's roles the opening is a release of nothing held, as the issue reports
    legacy = [GripperEvent(arm="left", kind=e.kind, frame=e.frame, t_s=e.t_s) for e in events]
    old = aggregate_spans(spans, answers, legacy)
    assert [(r.kind, r.start_frame) for r in old.streams["left"][:2]] == [("hold", 0), ("release", 10)]


# ------------------------------------------------------------------ missed grasp, then a retry
def test_a_missed_grasp_is_a_row_of_its_own() -> None:
    events = [_close(25, "missed_grasp", "unblocked"), _open(45, "pre_grasp"), _close(70, "grasp")]
    spans = [(0, 40, "LEFT"), (40, 60, "STABLE"), (60, 90, "LEFT"), (90, 100, "STABLE")]
    answers = [_answer("reach"), _answer("release", "RELEASE"), _answer("grasp", "ACQUIRE"), _answer("hold", "STABLE")]
    rows, out, rules = _rows(spans, answers, events, effector="gripper")
    # the reach and the close on nothing are one attempt: a missed-grasp row (no object, event OTHERS)
    assert rows == [
        ("grasp", 0, 31, "OTHERS", None, (SPLIT_RULE, MISSED_GRASP_RULE, "approach+missed->grasp")),
        ("retract", 31, 40, "OTHERS", "cup", (SPLIT_RULE,)),
        (
            "grasp",
            40,
            76,
            "ACQUIRE",
            "cup",
            (RELEASE_OF_NOTHING_RULE, SPLIT_RULE, "merge:compatible", "approach+acquire->grasp", "possession:blocked"),
        ),
        ("hold", 76, 100, "OTHERS", "cup", (SPLIT_RULE, "merge:compatible", "possession:blocked")),
    ]
    missed = out[0]
    assert missed.missed_grasp and missed.verbs == ("reach", "grasp")
    assert missed.description == (
        "Missed grasp: the left gripper closed on nothing at 2.50 s (the measured closure reached the command); "
        "left reach"
    )
    assert rules[MISSED_GRASP_RULE] == 1


def test_a_missed_grasp_the_model_calls_an_acquire_grasps_nothing() -> None:
    events = [_close(25, "missed_grasp", "unblocked")]
    spans = [(0, 20, "LEFT"), (20, 40, "STABLE"), (40, 60, "STABLE")]
    rows, out, _ = _rows(
        spans, [_answer("reach"), _answer("grasp", "ACQUIRE"), _answer("grasp", "ACQUIRE")], events, config=WHOLE_STILL
    )
    assert rows == [
        ("grasp", 0, 40, "OTHERS", None, (MISSED_GRASP_RULE, "approach+missed->grasp")),
        ("approach", 40, 60, "OTHERS", "cup", (GRASP_OF_NOTHING_RULE,)),
    ]
    assert out[0].description.startswith("Missed grasp: the left hand closed on nothing at 2.50 s")


# ------------------------------------------------------------------ relax at the end
@pytest.mark.parametrize(("sources", "evidence"), [("command+state", "blocked"), ("command", "command-only")])
def test_a_hand_relaxing_at_the_end_is_not_a_second_grasp(sources: str, evidence: str) -> None:
    events = [_close(20, "grasp", evidence), _open(40, "release"), _close(80, "relax", evidence)]
    spans = [(0, 30, "LEFT"), (30, 50, "LEFT"), (50, 60, "LEFT"), (60, 100, "STABLE")]
    answers = [_answer("reach"), _answer("carry"), _answer("withdraw", obj=None), _answer("grasp", "ACQUIRE")]
    rows, _, rules = _rows(spans, answers, events, sources=sources)
    tag = f"possession:{evidence}"
    assert rows == [
        ("grasp", 0, 26, "ACQUIRE", "cup", (SPLIT_RULE, "approach+acquire->grasp", tag)),
        ("hold", 26, 40, "OTHERS", "cup", (SPLIT_RULE, "merge:compatible", tag)),
        ("release", 40, 60, "RELEASE", "cup", (SPLIT_RULE, "release+retract", tag)),
        ("idle", 60, 100, "STABLE", None, (RELAX_RULE,)),
    ]
    assert rules[RELAX_RULE] == 1


# ------------------------------------------------------------------ regrasp during a hold
@pytest.mark.parametrize(("sources", "evidence"), [("command+state", "blocked"), ("command", "command-only")])
def test_a_regrasp_the_model_calls_a_release_stays_a_hold(sources: str, evidence: str) -> None:
    events = [
        _close(20, "grasp", evidence),
        _open(45, "regrasp"),
        _close(52, "regrasp", evidence),
        _open(80, "release"),
    ]
    spans = [(0, 30, "LEFT"), (30, 70, "STABLE"), (70, 100, "LEFT")]
    answers = [_answer("reach"), _answer("release", "RELEASE"), _answer("lower")]
    rows, _, rules = _rows(spans, answers, events, sources=sources)
    tag = f"possession:{evidence}"
    assert rows == [
        ("grasp", 0, 26, "ACQUIRE", "cup", (SPLIT_RULE, "approach+acquire->grasp", tag)),
        ("hold", 26, 80, "OTHERS", "cup", (SPLIT_RULE, "R4:hold", "merge:compatible", tag)),
        ("release", 80, 100, "RELEASE", "cup", (SPLIT_RULE, tag)),
    ]
    assert rules["R4:hold"] == 1 and rules["R4:retract"] == 0


def test_a_regrasp_inside_a_moving_phase_makes_no_cut() -> None:
    events = [_close(20, "grasp"), _open(45, "regrasp"), _close(52, "regrasp"), _open(80, "release")]
    rows, _, _ = _rows([(0, 100, "LEFT")], [_answer("move")], events)
    assert [(k, a, b) for k, a, b, *_ in rows] == [("grasp", 0, 26), ("hold", 26, 80), ("release", 80, 100)]


# ------------------------------------------------------------------ holds and grasps of nothing
def test_a_hold_or_grasp_while_the_track_holds_nothing_is_repaired() -> None:
    events = [_close(30, "grasp"), _open(60, "release")]
    spans = [(0, 20, "STABLE"), (20, 50, "LEFT"), (50, 70, "LEFT"), (70, 90, "STABLE"), (90, 100, "STABLE")]
    answers = [
        _answer("hold", "STABLE"),
        _answer("reach"),
        _answer("lower"),
        _answer("hold", "STABLE"),
        _answer("release", "RELEASE"),
    ]
    rows, _, rules = _rows(spans, answers, events)
    assert rows == [
        ("idle", 0, 20, "STABLE", None, (HOLD_OF_NOTHING_RULE,)),
        ("grasp", 20, 36, "ACQUIRE", "cup", (SPLIT_RULE, "approach+acquire->grasp", "possession:blocked")),
        ("hold", 36, 60, "OTHERS", "cup", (SPLIT_RULE, "merge:compatible", "possession:blocked")),
        (
            "release",
            60,
            100,
            "RELEASE",
            "cup",
            (
                SPLIT_RULE,
                HOLD_OF_NOTHING_RULE,
                RELEASE_OF_NOTHING_RULE,
                "merge:compatible",
                "release+retract",
                "possession:blocked",
            ),
        ),
    ]
    assert rules[HOLD_OF_NOTHING_RULE] == 2 and rules[RELEASE_OF_NOTHING_RULE] == 1


def test_a_grasp_before_the_close_folds_into_the_grasp_row() -> None:
    events = [_close(30, "grasp")]
    rows, _, _ = _rows([(0, 20, "STABLE"), (20, 50, "LEFT")], [_answer("grasp", "ACQUIRE"), _answer("reach")], events)
    assert rows == [
        (
            "grasp",
            0,
            36,
            "ACQUIRE",
            "cup",
            (GRASP_OF_NOTHING_RULE, SPLIT_RULE, "merge:compatible", "approach+acquire->grasp", "possession:blocked"),
        ),
        ("hold", 36, 50, "OTHERS", "cup", (SPLIT_RULE, "possession:blocked")),
    ]


def test_rows_are_not_repaired_without_a_gripper_signal() -> None:
    rows, _, rules = _rows(
        [(0, 20, "STABLE"), (20, 40, "STABLE")],
        [_answer("hold", "STABLE"), _answer("release", "RELEASE")],
        [],
        sources="none",
    )
    assert rows == [("hold", 0, 20, "STABLE", "cup", ()), ("release", 20, 40, "RELEASE", "cup", ())]
    assert not any(rule.startswith("possession:") for rule in rules)


def test_repairs_and_tags_need_a_classified_track() -> None:
    row = StreamRow(
        stream="left",
        start_frame=0,
        end_frame=10,
        start_s=0.0,
        end_s=1.0,
        kind="hold",
        verbs=("hold",),
        object="cup",
        event="STABLE",
        description="d",
        phase_ids=(0,),
    )
    rebuilt = PossessionTrack(arm="left", effector="gripper", sources="events", n_frames=10)
    assert repair_possession([row], rebuilt) == [row] and tag_evidence([row], rebuilt) == [row]
    empty = PossessionTrack(arm="left", effector="gripper", sources="command", n_frames=10)
    (fixed,) = repair_possession([row], empty)
    assert (fixed.kind, fixed.event, fixed.object, fixed.provenance) == (
        "idle",
        "STABLE",
        None,
        (HOLD_OF_NOTHING_RULE,),
    )


# ------------------------------------------------------------------ end to end, through phaselabel.label
@pytest.mark.parametrize(("with_state", "evidence"), [(True, "blocked"), (False, "command-only")])
def test_a_hand_pick_is_labelled_grasp_hold_release_idle(with_state: bool, evidence: str) -> None:
    """The issue's hand: its pre-grasp opening is no release and its relaxing at the end no second grasp."""
    labels = phaselabel.label(hand_pick_episode(with_state=with_state))
    track = labels.segmentation.possession["left"]
    (hold,) = track.holds
    rows = labels.streams["left"]
    assert [(r.kind, r.event) for r in rows] == [
        ("idle", "STABLE"),
        ("grasp", "ACQUIRE"),
        ("hold", "OTHERS"),
        ("release", "RELEASE"),
        ("idle", "STABLE"),
    ]
    still, grasp, held, release, idle = rows
    # the hand rests until its reach starts at 0.5 s (design §4.1: rows start at the arm's own activity); the
    # smooth ramp is detected as motion from frame 10 (0.67 s)
    assert (still.start_frame, grasp.start_frame) == (0, 10)
    assert grasp.start_frame <= hold.start_frame < grasp.end_frame
    assert release.start_frame <= hold.end_frame < release.end_frame
    assert [e.role for e in grasp.gripper_events] == ["pre_grasp", "grasp"]
    assert [e.role for e in idle.gripper_events] == ["relax"]
    assert all(f"possession:{evidence}" in r.provenance for r in (grasp, held, release))
    assert "relaxes (closes on nothing)" in idle.description


def test_a_missed_grasp_merges_with_no_other_grasp_row() -> None:
    events = [_close(25, "missed_grasp", "unblocked")]
    spans = [(0, 20, "LEFT"), (20, 40, "STABLE"), (40, 60, "STABLE")]
    # the last phase's grasp row holds something by the end (a hold the track has from a later close)
    track_events = [*events, _open(45, "pre_grasp"), _close(50, "grasp")]
    rows, _, _ = _rows(
        spans,
        [_answer("reach"), _answer("grasp", "ACQUIRE"), _answer("grasp", "ACQUIRE")],
        track_events,
        config=WHOLE_STILL,
    )
    # the grasp row ends grasp_settle_s (6 frames) after its close at 50; the held rest is a hold
    assert [(k, a, b, ev, obj) for k, a, b, ev, obj, _ in rows] == [
        ("grasp", 0, 40, "OTHERS", None),
        ("grasp", 40, 56, "ACQUIRE", "cup"),
        ("hold", 56, 60, "OTHERS", "cup"),
    ]
