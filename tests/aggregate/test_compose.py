"""Across the streams (design §4.1, :mod:`phaselabel.aggregate.compose`): exact rows and graph for every rule and case.

Phases, answers and classified gripper events are hand-built (10 Hz, 100 frames); each arm's possession track
holds what the events' roles imply. Every phase summary talks about both arms, as a model's does, so a row's
description must not repeat it. The row tuples are
``(kind, start, end, object, composition, role, partner, flags, provenance without the answer's "vl")``.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import hypothesis
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from phaselabel.aggregate.compose import (
    FLAG_HANDOVER_WITHOUT_OVERLAP,
    GRASP_WHILE_HOLDING_RULE,
    IDLE_WHILE_HOLDING_RULE,
    NAME_CHANGE_RULE,
    SAME_OBJECT_RULE,
    TWO_NAMES_RULE,
    describe_arm_row,
    describe_base_row,
)
from phaselabel.aggregate.graph import ObjectName, PossessionGraph
from phaselabel.aggregate.possession import HOLD_OF_NOTHING_RULE, RELEASE_OF_NOTHING_RULE
from phaselabel.aggregate.rows import MISSED_GRASP_RULE, StreamRow
from phaselabel.aggregate.split import SPLIT_RULE
from phaselabel.aggregate.streams import Aggregation, check_cover
from phaselabel.config import AggregateConfig
from phaselabel.reason.schema import UNNAMED_OBJECT, ArmAnswer, Holding, PhaseAnswer
from phaselabel.segment.gripper import GripperEvent
from support.aggregate_builders import FPS, aggregate_spans, track

N = 100
SUMMARY = "The left arm does one thing; the right arm does another."
MERGE = "merge:compatible"
A2G = "approach+acquire->grasp"
R2R = "release+retract"
BLOCKED = "possession:blocked"
Row = tuple[str, int, int, str | None, str | None, str | None, tuple[str, int] | None, tuple[str, ...], tuple[str, ...]]
IDLE = ArmAnswer(verb="idle", object=None, contact=False, event="STABLE")


def _ev(arm: str, kind: str, frame: int, role: str) -> GripperEvent:
    evidence = "blocked" if kind == "close" and role in ("grasp", "regrasp") else None
    return GripperEvent(arm=arm, kind=kind, frame=frame, t_s=frame / FPS, role=role, evidence=evidence)  # type: ignore[arg-type]


def _grasp(arm: str, frame: int) -> GripperEvent:
    return _ev(arm, "close", frame, "grasp")


def _release(arm: str, frame: int) -> GripperEvent:
    return _ev(arm, "open", frame, "release")


def _arm(verb: str, obj: str | None = None, event: str = "OTHERS") -> ArmAnswer:
    return ArmAnswer(verb=verb, object=obj, contact=obj is not None, event=event)  # type: ignore[arg-type]


def _answer(
    left: ArmAnswer, right: ArmAnswer, held_left: str | None = None, held_right: str | None = None, same: bool = False
) -> PhaseAnswer:
    return PhaseAnswer(
        summary=SUMMARY,
        nav_target=None,
        left=left,
        right=right,
        holding=Holding(left=held_left, right=held_right, same_object=same),
    )


def _label(
    spans: Sequence[tuple[int, int, str]],
    answers: Sequence[PhaseAnswer],
    events: Sequence[GripperEvent],
    config: AggregateConfig | None = None,
) -> Aggregation:
    possession = {arm: track(arm, events, spans[-1][1]) for arm in ("left", "right")}
    return aggregate_spans(spans, answers, events, possession=possession, config=config)


def _rows(agg: Aggregation, stream: str) -> list[Row]:
    return [
        (r.kind, r.start_frame, r.end_frame, r.object, r.composition, r.role, r.partner, r.flags, r.provenance[1:])
        for r in agg.streams[stream]
    ]


def _spans(graph: PossessionGraph) -> list[tuple[str | None, str, int, int]]:
    """The holder spans as ``(object, holder, start, end)`` (their seconds checked against the frames)."""
    for s in graph.spans:
        assert (s.start_s, s.end_s) == pytest.approx((s.start_frame / FPS, s.end_frame / FPS))
    return [(s.object, s.holder, s.start_frame, s.end_frame) for s in graph.spans]


def _assert_partners_symmetric(streams: dict[str, list[StreamRow]]) -> None:
    for stream in ("left", "right"):
        for i, row in enumerate(streams[stream]):
            # every partnered row is composed; a handover row always has its partner, a bimanual row only when
            # the other arm has a row left to match it one to one
            assert row.partner is None or row.composition is not None, (stream, i)
            assert row.composition != "handover" or row.partner is not None, (stream, i)
            if row.partner is None:
                continue
            other, j = row.partner
            assert other != stream and 0 <= j < len(streams[other]), (stream, i, row.partner)
            back = streams[other][j]
            assert back.partner == (stream, i), (stream, i, row.partner, back.partner)
            assert back.composition == row.composition, (stream, i)


# ------------------------------------------------------------------------------------------------ handover
HANDOVER_SPANS = [(0, 20, "LEFT"), (20, 40, "LEFT"), (40, 60, "BOTH"), (60, 70, "BOTH"), (70, 100, "RIGHT")]


def _handover_answers() -> list[PhaseAnswer]:
    return [
        _answer(_arm("reach toward", "cup"), IDLE),
        _answer(_arm("pick up", "cup", "ACQUIRE"), IDLE, held_left="cup"),
        _answer(_arm("carry", "cup"), _arm("reach toward", "cup"), held_left="cup"),
        _answer(_arm("let go of", "cup", "RELEASE"), _arm("take hold of", "cup", "ACQUIRE"), held_right="cup"),
        _answer(_arm("pull back"), _arm("carry", "cup"), held_right="cup"),
    ]


def test_a_handover_with_overlap_gives_and_receives_with_partners_both_ways() -> None:
    # left grasps at 25; right grasps at 62, left lets go at 66: both hold the cup in [62, 66)
    events = [_grasp("left", 25), _grasp("right", 62), _release("left", 66)]
    agg = _label(HANDOVER_SPANS, _handover_answers(), events)
    assert _rows(agg, "left") == [
        ("grasp", 0, 31, "cup", None, None, None, (), (SPLIT_RULE, MERGE, A2G, BLOCKED)),
        ("hold", 31, 66, "cup", None, None, None, (), (SPLIT_RULE, MERGE, BLOCKED)),
        ("release", 66, 100, "cup", "handover", "give", ("right", 1), (), (SPLIT_RULE, R2R, BLOCKED)),
    ]
    assert _rows(agg, "right") == [
        ("idle", 0, 40, None, None, None, None, (), (MERGE,)),
        ("grasp", 40, 70, "cup", "handover", "receive", ("left", 2), (), (A2G, BLOCKED)),
        ("hold", 70, 100, "cup", None, None, None, (), (BLOCKED,)),
    ]
    _assert_partners_symmetric(agg.streams)
    assert [r.description for r in agg.streams["left"]] == [
        "Left arm: reach toward, then pick up the cup.",
        "Left arm: hold the cup.",  # "hold" and "carry" name one class: one verb
        "Left arm: let go of the cup, then pull back, handing it to the right arm.",
    ]
    assert [r.description for r in agg.streams["right"]] == [
        "Right arm: idle.",
        "Right arm: reach toward, then take hold of the cup, taking it from the left arm.",
        "Right arm: carry the cup.",
    ]
    (base,) = agg.streams["base"]
    assert base.description == "The robot's base stays in place. The arms hand the cup from one to the other."
    assert agg.graph.objects == (ObjectName("cup", ()),)
    assert _spans(agg.graph) == [("cup", "left", 25, 62), ("cup", "both", 62, 66), ("cup", "right", 66, 100)]
    assert agg.graph.consistency == {}
    assert agg.graph.holder_at(64, "cup") == "both"


def test_a_handover_without_overlap_is_flagged_on_both_rows() -> None:
    # left lets go at 60, right takes the cup at 65 (0.5 s later, within handover_gap_s): nobody holds it between
    events = [_grasp("left", 25), _release("left", 60), _grasp("right", 65)]
    agg = _label(HANDOVER_SPANS, _handover_answers(), events)
    flag = (FLAG_HANDOVER_WITHOUT_OVERLAP,)
    assert _rows(agg, "left") == [
        ("grasp", 0, 31, "cup", None, None, None, (), (SPLIT_RULE, MERGE, A2G, BLOCKED)),
        ("hold", 31, 60, "cup", None, None, None, (), (SPLIT_RULE, MERGE, BLOCKED)),
        ("release", 60, 100, "cup", "handover", "give", ("right", 1), flag, (R2R, BLOCKED)),
    ]
    assert _rows(agg, "right") == [
        ("idle", 0, 40, None, None, None, None, (), (MERGE,)),
        ("grasp", 40, 70, "cup", "handover", "receive", ("left", 2), flag, (SPLIT_RULE, MERGE, A2G, BLOCKED)),
        ("hold", 70, 100, "cup", None, None, None, (), (BLOCKED,)),
    ]
    _assert_partners_symmetric(agg.streams)
    assert _spans(agg.graph) == [("cup", "left", 25, 60), ("cup", "right", 65, 100)]
    assert agg.graph.consistency == {f"flag:{FLAG_HANDOVER_WITHOUT_OVERLAP}": 1}
    assert agg.streams["base"][0].description.endswith("The arms hand the cup from one to the other.")


# ------------------------------------------------------------------------------------------------ bimanual
def test_a_bimanual_lift_partners_the_grasp_hold_and_release_rows_by_kind() -> None:
    events = [_grasp("left", 22), _grasp("right", 24), _release("left", 70), _release("right", 72)]
    spans = [(0, 20, "BOTH"), (20, 30, "BOTH"), (30, 65, "BOTH"), (65, 80, "BOTH"), (80, 100, "BOTH")]
    answers = [
        _answer(_arm("reach toward", "box"), _arm("reach toward", "box")),
        _answer(_arm("grab", "box", "ACQUIRE"), _arm("grab", "box", "ACQUIRE"), "box", "box", same=True),
        _answer(_arm("lift", "box"), _arm("lift", "box"), "box", "box", same=True),
        _answer(_arm("set down", "box", "RELEASE"), _arm("set down", "box", "RELEASE")),
        _answer(_arm("pull back"), _arm("pull back")),
    ]
    agg = _label(spans, answers, events)
    assert _rows(agg, "left") == [
        ("grasp", 0, 30, "box", "bimanual", None, ("right", 0), (), (A2G, BLOCKED)),
        ("hold", 30, 70, "box", "bimanual", None, ("right", 1), (), (SPLIT_RULE, MERGE, BLOCKED)),
        ("release", 70, 100, "box", "bimanual", None, ("right", 2), (), (SPLIT_RULE, R2R, BLOCKED)),
    ]
    assert _rows(agg, "right") == [
        ("grasp", 0, 30, "box", "bimanual", None, ("left", 0), (), (SPLIT_RULE, MERGE, A2G, BLOCKED)),
        ("hold", 30, 72, "box", "bimanual", None, ("left", 1), (), (SPLIT_RULE, MERGE, BLOCKED)),
        ("release", 72, 100, "box", "bimanual", None, ("left", 2), (), (SPLIT_RULE, R2R, BLOCKED)),
    ]
    _assert_partners_symmetric(agg.streams)
    assert agg.streams["left"][1].description == "Left arm: lift the box, together with the right arm."
    assert agg.streams["right"][2].description == (
        "Right arm: set down the box, then pull back, together with the left arm."
    )
    assert agg.streams["base"][0].description == "The robot's base stays in place. Both arms carry the box together."
    assert agg.graph.objects == (ObjectName("box", ()),)
    assert _spans(agg.graph) == [("box", "left", 22, 24), ("box", "both", 24, 70), ("box", "right", 70, 72)]
    assert agg.graph.consistency == {}


# ------------------------------------------------------------------------------------------------ parallel work
PARALLEL_SPANS = [
    (0, 10, "LEFT"),
    (10, 20, "LEFT"),
    (20, 40, "BOTH"),
    (40, 50, "RIGHT"),
    (50, 75, "BOTH"),
    (75, 85, "LEFT"),
    (85, 100, "RIGHT"),
]
#: Left holds [15, 80), right holds [45, 90): starts 3 s apart (not bimanual), overlapping 3.5 s (no handover).
PARALLEL_EVENTS = [_grasp("left", 15), _grasp("right", 45), _release("left", 80), _release("right", 90)]


@pytest.mark.parametrize(("first", "second"), [("cup", "box"), (UNNAMED_OBJECT, UNNAMED_OBJECT)])
def test_two_arms_holding_different_objects_in_parallel_are_not_composed(first: str, second: str) -> None:
    named = first != UNNAMED_OBJECT
    hl, hr = (first, second) if named else (None, None)
    answers = [
        _answer(_arm("reach toward", first), IDLE),
        _answer(_arm("pick up", first, "ACQUIRE"), IDLE, hl),
        _answer(_arm("carry", first), _arm("reach toward", second), hl),
        _answer(_arm("carry", first), _arm("grab", second, "ACQUIRE"), hl, hr),
        _answer(_arm("carry", first), _arm("carry", second), hl, hr),
        _answer(_arm("put down", first, "RELEASE"), _arm("carry", second), None, hr),
        _answer(IDLE, _arm("put down", second, "RELEASE")),
    ]
    agg = _label(PARALLEL_SPANS, answers, PARALLEL_EVENTS)
    assert _rows(agg, "left") == [
        ("grasp", 0, 20, first, None, None, None, (), (SPLIT_RULE, MERGE, A2G, BLOCKED)),
        ("hold", 20, 80, first, None, None, None, (), (SPLIT_RULE, MERGE, BLOCKED)),
        ("release", 80, 85, first, None, None, None, (), (SPLIT_RULE, BLOCKED)),
        ("idle", 85, 100, None, None, None, None, (), ()),
    ]
    assert _rows(agg, "right") == [
        ("idle", 0, 20, None, None, None, None, (), (MERGE,)),
        ("grasp", 20, 50, second, None, None, None, (), (SPLIT_RULE, MERGE, A2G, BLOCKED)),
        ("hold", 50, 90, second, None, None, None, (), (SPLIT_RULE, MERGE, BLOCKED)),
        ("release", 90, 100, second, None, None, None, (), (SPLIT_RULE, BLOCKED)),
    ]
    assert agg.streams["base"][0].description == "The robot's base stays in place."
    # two things, one in each hand: never "both", even when neither has a name
    if named:
        assert agg.graph.objects == (ObjectName("cup", ()), ObjectName("box", ()))
        assert _spans(agg.graph) == [("cup", "left", 15, 80), ("box", "right", 45, 90)]
        assert agg.streams["left"][1].description == "Left arm: carry the cup."
    else:
        assert agg.graph.objects == ()
        assert _spans(agg.graph) == [(None, "left", 15, 80), (None, "right", 45, 90)]
        assert agg.streams["left"][1].description == "Left arm: carry an unnamed object."
    assert agg.graph.consistency == {}


# ------------------------------------------------------------------------------------------------ names
def test_a_name_change_during_a_hold_keeps_the_first_name() -> None:
    events = [_grasp("left", 15), _release("left", 80)]
    spans = [(0, 10, "LEFT"), (10, 20, "LEFT"), (20, 50, "LEFT"), (50, 75, "LEFT"), (75, 100, "LEFT")]
    answers = [
        _answer(_arm("reach toward", "cup"), IDLE),
        _answer(_arm("pick up", "cup", "ACQUIRE"), IDLE, "cup"),
        _answer(_arm("carry", "cup"), IDLE, "cup"),
        _answer(_arm("carry", "mug"), IDLE, "mug"),  # the same cup, named anew
        _answer(_arm("put down", "mug", "RELEASE"), IDLE),
    ]
    agg = _label(spans, answers, events)
    assert _rows(agg, "left") == [
        ("grasp", 0, 20, "cup", None, None, None, (), (SPLIT_RULE, MERGE, A2G, BLOCKED)),
        ("hold", 20, 80, "cup", None, None, None, (), (NAME_CHANGE_RULE, SPLIT_RULE, MERGE, BLOCKED)),
        ("release", 80, 100, "cup", None, None, None, (), (NAME_CHANGE_RULE, SPLIT_RULE, BLOCKED)),
    ]
    assert agg.graph.objects == (ObjectName("cup", ("mug",)),)
    assert _spans(agg.graph) == [("cup", "left", 15, 80)]
    assert agg.graph.consistency == {NAME_CHANGE_RULE: 2}  # the two raw rows that said "mug"
    assert agg.report.rules[NAME_CHANGE_RULE] == 2
    assert agg.graph.canonical("Mug") == "cup"


def _handover_named(right_name: str, same: bool) -> list[PhaseAnswer]:
    """A handover whose phase [60, 64) ends while both hold the cup (close 62, open 66)."""
    return [
        _answer(_arm("reach toward", "cup"), IDLE),
        _answer(_arm("pick up", "cup", "ACQUIRE"), IDLE, "cup"),
        _answer(_arm("carry", "cup"), _arm("reach toward", right_name), "cup"),
        _answer(_arm("carry", "cup"), _arm("take hold of", right_name, "ACQUIRE"), "cup", right_name, same=same),
        _answer(_arm("let go of", "cup", "RELEASE"), _arm("carry", right_name), None, right_name),
        _answer(_arm("pull back"), _arm("carry", right_name), None, right_name),
    ]


NAMED_SPANS = [
    (0, 20, "LEFT"),
    (20, 40, "LEFT"),
    (40, 60, "BOTH"),
    (60, 64, "BOTH"),
    (64, 70, "BOTH"),
    (70, 100, "RIGHT"),
]
NAMED_EVENTS = [_grasp("left", 25), _grasp("right", 62), _release("left", 66)]
NAMED_LEFT: list[Row] = [
    ("grasp", 0, 31, "cup", None, None, None, (), (SPLIT_RULE, MERGE, A2G, BLOCKED)),
    ("hold", 31, 64, "cup", None, None, None, (), (SPLIT_RULE, MERGE, BLOCKED)),
    ("release", 64, 100, "cup", "handover", "give", ("right", 1), (), (R2R, BLOCKED)),
]
NAMED_SPANS_OF_THE_CUP = [("cup", "left", 25, 62), ("cup", "both", 62, 66), ("cup", "right", 66, 100)]


def test_two_names_for_one_handed_over_object_become_the_first() -> None:
    # the right arm calls the cup a mug; the model says both hold the same object at the end of [60, 64)
    agg = _label(NAMED_SPANS, _handover_named("mug", same=True), NAMED_EVENTS)
    assert _rows(agg, "left") == NAMED_LEFT
    assert _rows(agg, "right") == [
        ("idle", 0, 40, None, None, None, None, (), (MERGE,)),
        ("grasp", 40, 64, "cup", "handover", "receive", ("left", 2), (), (TWO_NAMES_RULE, A2G, BLOCKED)),
        ("hold", 64, 100, "cup", None, None, None, (), (TWO_NAMES_RULE, MERGE, BLOCKED)),
    ]
    assert agg.graph.objects == (ObjectName("cup", ("mug",)),)
    assert _spans(agg.graph) == NAMED_SPANS_OF_THE_CUP
    assert agg.graph.consistency == {TWO_NAMES_RULE: 4}  # the right arm's four raw rows that said "mug"


def test_a_wrong_same_object_is_counted_and_the_names_decide() -> None:
    # both arms say "cup" but the model answers same_object false while both hold it: still one cup, handed over
    agg = _label(NAMED_SPANS, _handover_named("cup", same=False), NAMED_EVENTS)
    assert _rows(agg, "left") == NAMED_LEFT
    assert _rows(agg, "right") == [
        ("idle", 0, 40, None, None, None, None, (), (MERGE,)),
        ("grasp", 40, 64, "cup", "handover", "receive", ("left", 2), (), (A2G, BLOCKED)),
        ("hold", 64, 100, "cup", None, None, None, (), (MERGE, BLOCKED)),
    ]
    assert agg.graph.objects == (ObjectName("cup", ()),)
    assert _spans(agg.graph) == NAMED_SPANS_OF_THE_CUP
    assert agg.graph.consistency == {SAME_OBJECT_RULE: 1}


# ------------------------------------------------------------------------------------------------ consistency
GRASP_WHILE_SPANS = [
    (0, 10, "LEFT"),
    (10, 20, "LEFT"),
    (20, 40, "LEFT"),
    (40, 60, "LEFT"),
    (60, 75, "LEFT"),
    (75, 100, "LEFT"),
]
GRASP_WHILE_ANSWERS = [
    _answer(_arm("reach toward", "cup"), IDLE),
    _answer(_arm("pick up", "cup", "ACQUIRE"), IDLE, "cup"),
    _answer(_arm("carry", "cup"), IDLE, "cup"),
    _answer(_arm("grab", "cup", "ACQUIRE"), IDLE, "cup"),  # a grasp while the cup is held since 15, no close
    _answer(_arm("carry", "cup"), IDLE, "cup"),
    _answer(_arm("put down", "cup", "RELEASE"), IDLE),
]
GRASP_WHILE_EVENTS = [_grasp("left", 15), _release("left", 80)]


def test_a_grasp_inside_a_hold_without_a_close_of_its_own_is_a_hold() -> None:
    agg = _label(GRASP_WHILE_SPANS, GRASP_WHILE_ANSWERS, GRASP_WHILE_EVENTS)
    rows = _rows(agg, "left")
    assert rows[0] == ("grasp", 0, 20, "cup", None, None, None, (), (SPLIT_RULE, MERGE, A2G, BLOCKED))
    assert rows[-1] == ("release", 80, 100, "cup", None, None, None, (), (SPLIT_RULE, BLOCKED))
    # between them nothing but hold: the phase the model called a grasp is repaired
    assert [r[0] for r in rows[1:-1]] == ["hold"] * (len(rows) - 2)
    # the repaired phase merges into the hold around it
    (repaired,) = [r for r in agg.streams["left"] if GRASP_WHILE_HOLDING_RULE in r.provenance]
    assert (repaired.kind, repaired.event, repaired.start_frame, repaired.end_frame) == ("hold", "OTHERS", 20, 80)
    assert GRASP_WHILE_HOLDING_RULE in repaired.provenance and MERGE in repaired.provenance
    assert agg.graph.consistency == {GRASP_WHILE_HOLDING_RULE: 1}
    assert _spans(agg.graph) == [("cup", "left", 15, 80)]
    # a real grasp (with its close) is left alone
    assert not any(GRASP_WHILE_HOLDING_RULE in r.provenance for r in agg.streams["left"][:1])


def test_the_repaired_grasp_merges_into_the_hold_around_it() -> None:
    agg = _label(GRASP_WHILE_SPANS, GRASP_WHILE_ANSWERS, GRASP_WHILE_EVENTS)
    assert [(r.kind, r.start_frame, r.end_frame) for r in agg.streams["left"]] == [
        ("grasp", 0, 20),
        ("hold", 20, 80),
        ("release", 80, 100),
    ]


def test_a_release_of_nothing_and_a_hold_with_the_gripper_open_are_counted() -> None:
    # the left gripper never closes: its "let go of" and its "carry the cup" contradict the track
    events = [_grasp("right", 15), _release("right", 80)]
    spans = [(0, 20, "STABLE"), (20, 40, "STABLE"), (40, 60, "RIGHT"), (60, 100, "RIGHT")]
    answers = [
        _answer(_arm("let go of", "cup", "RELEASE"), _arm("pick up", "box", "ACQUIRE"), None, "box"),
        _answer(_arm("carry", "cup"), _arm("carry", "box"), "cup", "box"),
        _answer(IDLE, _arm("carry", "box"), None, "box"),
        _answer(IDLE, _arm("put down", "box", "RELEASE")),
    ]
    agg = _label(spans, answers, events)
    assert _rows(agg, "left") == [
        ("idle", 0, 100, None, None, None, None, (), (RELEASE_OF_NOTHING_RULE, HOLD_OF_NOTHING_RULE, MERGE)),
    ]
    assert agg.streams["left"][0].description == "Left arm: idle."
    assert _rows(agg, "right") == [
        ("grasp", 0, 20, "box", None, None, None, (), (SPLIT_RULE, A2G, BLOCKED)),
        ("hold", 20, 80, "box", None, None, None, (), (SPLIT_RULE, MERGE, BLOCKED)),
        ("release", 80, 100, "box", None, None, None, (), (SPLIT_RULE, BLOCKED)),
    ]
    assert agg.graph.objects == (ObjectName("cup", ()), ObjectName("box", ()))
    assert _spans(agg.graph) == [("box", "right", 15, 80)]
    assert agg.graph.consistency == {RELEASE_OF_NOTHING_RULE: 1, HOLD_OF_NOTHING_RULE: 1}


# ------------------------------------------------------------------------------------------------ descriptions
def _row(
    stream: str = "left", kind: str = "grasp", verbs: tuple[str, ...] = ("pick up",), **fields: object
) -> StreamRow:
    values: dict[str, object] = {
        "stream": stream,
        "start_frame": 0,
        "end_frame": 10,
        "start_s": 0.0,
        "end_s": 1.0,
        "kind": kind,
        "verbs": verbs,
        "object": "cup",
        "event": "OTHERS",
        "description": SUMMARY,
        "phase_ids": (0,),
    }
    values.update(fields)
    return StreamRow(**values)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("row", "sentence"),
    [
        # repeats removed (also around blanks), at most three verbs, the object after the last when none names the class
        (
            _row(verbs=("reach toward", "pick up", " pick up ", "reach toward")),
            "Left arm: reach toward, then pick up the cup.",
        ),
        # one verb per class ("pick up", not "pick up, then grab"); unknown verbs each their own
        (_row(verbs=("pick up", "grab", "take hold of")), "Left arm: pick up the cup."),
        (_row(kind="hold", verbs=("carry", "hold", "lift", "wobble")), "Left arm: carry the cup, then wobble."),
        (_row(verbs=("a", "b", "c", "d")), "Left arm: a, then b, then c the cup."),
        # the object follows the verb that names the row's class
        (_row(kind="release", verbs=("let go of", "pull back")), "Left arm: let go of the cup, then pull back."),
        (_row(verbs=(), kind="hold"), "Left arm: hold the cup."),
        (_row(object=UNNAMED_OBJECT), "Left arm: pick up an unnamed object."),
        (_row(stream="right", kind="approach", verbs=("move to",), object=None), "Right arm: move to."),
        (
            _row(kind="release", verbs=("set down",), composition="handover", role="give", partner=("right", 3)),
            "Left arm: set down the cup, handing it to the right arm.",
        ),
        (
            _row(stream="right", composition="handover", role="receive", partner=("left", 2)),
            "Right arm: pick up the cup, taking it from the left arm.",
        ),
        (
            _row(
                stream="right", kind="hold", verbs=("lift",), object="box", composition="bimanual", partner=("left", 1)
            ),
            "Right arm: lift the box, together with the left arm.",
        ),
        (_row(kind="idle", verbs=("idle", "wait"), object=None), "Left arm: idle."),
    ],
)
def test_an_arm_row_is_described_by_its_own_verbs_in_one_sentence(row: StreamRow, sentence: str) -> None:
    assert describe_arm_row(row) == sentence
    assert SUMMARY not in sentence


def test_relax_and_regrasp_are_asides_once_each() -> None:
    relax = GripperEvent(arm="left", kind="close", frame=25, t_s=2.5, role="relax")
    loosen = GripperEvent(arm="left", kind="open", frame=42, t_s=4.2, role="regrasp")
    again = GripperEvent(arm="left", kind="close", frame=44, t_s=4.4, role="regrasp")
    idle = _row(kind="idle", verbs=("idle",), object=None, gripper_events=(relax, relax))
    assert describe_arm_row(idle) == "Left arm: idle; the hand relaxes (closes on nothing) at 2.50 s."
    hold = _row(kind="hold", verbs=("carry",), gripper_events=(loosen, again))
    # a regrasp's open and close are one regrasp: mentioned once, at its first event
    assert describe_arm_row(hold) == "Left arm: carry the cup; it regrasps at 4.20 s."


def test_a_missed_grasp_keeps_its_own_description() -> None:
    missed = _row(
        description="Missed grasp: the left gripper closed on nothing at 2.50 s", provenance=(MISSED_GRASP_RULE,)
    )
    assert describe_arm_row(missed) == "Missed grasp: the left gripper closed on nothing at 2.50 s"


@pytest.mark.parametrize(
    ("kind", "direction", "obj", "sentence"),
    [
        ("idle", None, None, "The robot's base stays in place."),
        ("navigate", "forward", "kitchen", "The robot drives forward toward the kitchen."),
        ("navigate", None, None, "The robot drives."),
        ("turn", "turn_left", None, "The robot turns left."),
        ("turn", "turn_right", "door", "The robot turns right toward the door."),
        ("turn", None, None, "The robot turns."),
    ],
)
def test_a_base_row_describes_the_robot_as_a_whole(
    kind: str, direction: str | None, obj: str | None, sentence: str
) -> None:
    row = _row(stream="base", kind=kind, verbs=("forward 1.8 m",), object=obj, direction=direction)
    assert describe_base_row(row) == sentence


# ------------------------------------------------------------------------------------------------ switched off
def test_compose_arms_off_leaves_the_rows_as_before_composition() -> None:
    # the two-names handover: without composition the right arm keeps "mug" and nothing is paired
    agg = _label(NAMED_SPANS, _handover_named("mug", same=True), NAMED_EVENTS, AggregateConfig(compose_arms=False))
    plain = [(*row[:4], None, None, None, (), row[8]) for row in NAMED_LEFT]
    assert _rows(agg, "left") == plain
    assert _rows(agg, "right") == [
        ("idle", 0, 40, None, None, None, None, (), (MERGE,)),
        ("grasp", 40, 64, "mug", None, None, None, (), (A2G, BLOCKED)),
        ("hold", 64, 100, "mug", None, None, None, (), (MERGE, BLOCKED)),
    ]
    # descriptions stay the phase summaries, and there is no graph
    assert {r.description for rows in agg.streams.values() for r in rows} == {SUMMARY}
    assert agg.graph == PossessionGraph()
    assert not any(rule.startswith("consistency:") for rule in agg.report.rules)


# ------------------------------------------------------------------------------------------------ invariants
_VERBS = {
    "approach": ("reach toward", None, "OTHERS"),
    "grasp": ("pick up", None, "ACQUIRE"),
    "hold": ("carry", None, "OTHERS"),
    "release": ("put down", None, "RELEASE"),
    "retract": ("pull back", None, "OTHERS"),
    "idle": ("idle", None, "STABLE"),
}
_NAMES = ("cup", "mug", "box", UNNAMED_OBJECT, None)


@st.composite
def _episodes(draw: st.DrawFn) -> tuple[list[tuple[int, int, str]], list[PhaseAnswer], list[GripperEvent]]:
    """Random phases of both arms, random answers (some names synonyms of others) and random holds."""
    n = N
    cuts = sorted(draw(st.sets(st.integers(5, n - 5), min_size=1, max_size=8)))
    bounds = [0, *cuts, n]
    spans = [
        (lo, hi, draw(st.sampled_from(("LEFT", "RIGHT", "BOTH", "STABLE")))) for lo, hi in itertools.pairwise(bounds)
    ]
    events: list[GripperEvent] = []
    for arm in ("left", "right"):
        frames = sorted(draw(st.sets(st.integers(1, n - 2), max_size=4)))
        for k, frame in enumerate(frames):
            events.append(_grasp(arm, frame) if k % 2 == 0 else _release(arm, frame))
    events.sort(key=lambda e: e.frame)

    def arm_answer() -> ArmAnswer:
        kind = draw(st.sampled_from(sorted(_VERBS)))
        verb, _, event = _VERBS[kind]
        obj = None if kind == "idle" else draw(st.sampled_from(_NAMES))
        return _arm(verb, obj, event)

    answers = []
    for _ in spans:
        left, right = arm_answer(), arm_answer()
        held = st.sampled_from((*_NAMES[:3], None))
        answers.append(_answer(left, right, draw(held), draw(held), same=draw(st.booleans())))
    return spans, answers, events


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_episodes())
def test_composition_keeps_the_streams_whole_and_one_name_per_hold(
    episode: tuple[list[tuple[int, int, str]], list[PhaseAnswer], list[GripperEvent]],
) -> None:
    spans, answers, events = episode
    agg = _label(spans, answers, events)
    for rows in agg.streams.values():
        check_cover(rows, N)  # every stream still tiles [0, T)
    graph = agg.graph
    # holder spans of one named object never overlap
    for obj in {s.object for s in graph.spans if s.object is not None}:
        mine = sorted((s.start_frame, s.end_frame) for s in graph.spans if s.object == obj)
        assert all(a[1] <= b[0] for a, b in itertools.pairwise(mine)), (obj, mine)
    # every hold of every arm is held under exactly one name (or none at all), a canonical one
    canonical = {o.name for o in graph.objects}
    synonyms = {s for o in graph.objects for s in o.synonyms}
    for arm in ("left", "right"):
        for hold in track(arm, events, N).holds:
            covering = [
                s
                for s in graph.spans
                if s.holder in (arm, "both") and s.start_frame < hold.end_frame and hold.start_frame < s.end_frame
            ]
            assert len({s.object for s in covering}) == 1, (arm, hold, covering)
            assert sum(min(s.end_frame, hold.end_frame) - max(s.start_frame, hold.start_frame) for s in covering) == (
                hold.end_frame - hold.start_frame
            )
            (name,) = {s.object for s in covering}
            assert name is None or name in canonical
    for stream in ("left", "right"):
        for row in agg.streams[stream]:
            assert row.object not in synonyms, row


@settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    phases=(hypothesis.Phase.explicit, hypothesis.Phase.generate),  # fails anyway: no time spent shrinking
    suppress_health_check=[HealthCheck.too_slow],
)
@given(_episodes())
def test_composed_rows_are_partnered_both_ways(
    episode: tuple[list[tuple[int, int, str]], list[PhaseAnswer], list[GripperEvent]],
) -> None:
    spans, answers, events = episode
    _assert_partners_symmetric(_label(spans, answers, events).streams)


def test_a_bimanual_row_without_a_counterpart_of_its_kind_is_not_partnered_one_way() -> None:
    # both close on the cup (right at 1, left at 4) and hold it to the end; the model calls the left arm idle after 8
    events = [_grasp("right", 1), _grasp("left", 4)]
    answers = [
        _answer(_arm("reach toward", "cup"), _arm("reach toward", "cup"), "cup", "cup"),
        _answer(IDLE, _arm("pick up", "cup", "ACQUIRE"), "cup", "cup"),
    ]
    agg = _label([(0, 8, "LEFT"), (8, 100, "LEFT")], answers, events)
    # the gripper holds the cup throughout, so the model's idle is a hold (consistency:idle-while-holding); the
    # partners are matched one to one, by kind
    assert [(r.kind, r.start_frame, r.end_frame, r.partner) for r in agg.streams["left"]] == [
        ("grasp", 0, 8, ("right", 0)),
        ("hold", 8, 100, ("right", 1)),
    ]
    assert IDLE_WHILE_HOLDING_RULE in agg.streams["left"][1].provenance
    assert [(r.kind, r.start_frame, r.end_frame, r.partner) for r in agg.streams["right"]] == [
        ("grasp", 0, 7, ("left", 0)),
        ("hold", 7, 100, ("left", 1)),
    ]
    _assert_partners_symmetric(agg.streams)


def test_a_second_name_inside_a_hold_from_any_answer_is_repaired_or_flagged() -> None:
    # held from 25 to 70; the last phase's answer says "reach toward the bottle" (it missed the hold going on)
    events = [_grasp("left", 25), _release("left", 70)]
    answers = [
        _answer(_arm("reach toward", "cup"), IDLE),
        _answer(_arm("pick up", "cup", "ACQUIRE"), IDLE, "cup"),
        _answer(_arm("reach toward", "bottle"), IDLE),
    ]
    agg = _label([(0, 20, "LEFT"), (20, 60, "LEFT"), (60, 100, "LEFT")], answers, events)
    assert _spans(agg.graph) == [("cup", "left", 25, 70)]
    held = [r for r in agg.streams["left"] if r.kind in ("grasp", "hold", "release")]
    # the event cut's hold and release pieces from the "bottle" answer are renamed to the hold's one name
    assert all(r.object == "cup" or r.flags for r in held), [(r.kind, r.object, r.flags) for r in held]
