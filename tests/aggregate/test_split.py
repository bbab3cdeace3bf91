"""The gripper-event cut before the design §4 rules: exact pieces, the rows they become, and its invariants."""

from __future__ import annotations

import itertools
from collections import Counter
from collections.abc import Sequence

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from phaselabel.aggregate.rows import StreamRow
from phaselabel.aggregate.split import SPLIT_RULE, split_at_events
from phaselabel.aggregate.streams import aggregate
from phaselabel.config import AggregateConfig
from phaselabel.reason.schema import ArmAnswer, Holding, PhaseAnswer
from phaselabel.segment.gripper import GripperEvent
from phaselabel.segment.pipeline import Phase
from support.answered import answered

FPS = 10.0


def _ev(frame: int, kind: str, arm: str = "left") -> GripperEvent:
    return GripperEvent(arm=arm, kind=kind, frame=frame, t_s=frame / FPS)  # type: ignore[arg-type]


def _phase(i: int, lo: int, hi: int, events: Sequence[GripperEvent], arm_state: str = "LEFT") -> Phase:
    return Phase(
        index=i,
        start_frame=lo,
        end_frame=hi,
        start_s=lo / FPS,
        end_s=hi / FPS,
        label=arm_state if arm_state != "STABLE" else "STABLE",
        arm_state=arm_state,
        base_label="STABLE",
        torso_label="STABLE",
        context=(),
        events=tuple(e for e in events if lo <= e.frame < hi),
    )


def _answer(verb: str, event: str = "OTHERS", obj: str | None = "cup") -> PhaseAnswer:
    return PhaseAnswer(
        summary=f"left {verb}",
        nav_target=None,
        left=ArmAnswer(verb=verb, object=obj, contact=obj is not None, event=event),  # type: ignore[arg-type]
        right=ArmAnswer(verb="idle", object=None, contact=False, event="STABLE"),
        holding=Holding(left=None, right=None, same_object=False),
    )


def _raw_row(n: int, kind: str, verb: str, events: Sequence[GripperEvent]) -> StreamRow:
    """One raw left-arm row over frames ``[0, n)`` with ``events`` inside it."""
    return StreamRow(
        stream="left",
        start_frame=0,
        end_frame=n,
        start_s=0.0,
        end_s=n / FPS,
        kind=kind,
        verbs=(verb,),
        object="cup",
        event="OTHERS",
        description="d",
        phase_ids=(0,),
        gripper_events=tuple(events),
        provenance=("vl",),
    )


def _rows(
    spans: Sequence[tuple[int, int, str]],
    answers: Sequence[PhaseAnswer],
    events: Sequence[GripperEvent],
    config: AggregateConfig | None = None,
) -> list[tuple[str, int, int, str, tuple[str, ...]]]:
    phases = [_phase(i, lo, hi, events, state) for i, (lo, hi, state) in enumerate(spans)]
    n = spans[-1][1]
    agg = aggregate(
        answered(phases, answers, [["vl"]] * len(phases)), events, timestamps=np.arange(n) / FPS, fps=FPS, config=config
    )
    return [(r.kind, r.start_frame, r.end_frame, r.verb, r.provenance) for r in agg.streams["left"]]


def test_one_phase_pick_and_place_becomes_grasp_hold_release() -> None:
    events = [_ev(15, "close"), _ev(40, "open")]
    rows = _rows([(0, 60, "LEFT")], [_answer("move")], events)
    assert rows == [
        ("grasp", 0, 21, "move", ("vl", SPLIT_RULE, "approach+acquire->grasp")),
        ("hold", 21, 40, "hold", ("vl", SPLIT_RULE)),
        ("release", 40, 60, "release", ("vl", SPLIT_RULE)),
    ]


def test_spec_rules_alone_keep_the_phase_whole() -> None:
    events = [_ev(15, "close"), _ev(40, "open")]
    rows = _rows([(0, 60, "LEFT")], [_answer("move")], events, AggregateConfig(split_at_events=False))
    assert rows == [("approach", 0, 60, "move", ("vl",))]


def test_no_cut_leaves_a_piece_shorter_than_the_minimum() -> None:
    # close 2 frames after the start: no cut there (min 4 frames), the settle cut at 8 stays
    events = [_ev(2, "close")]
    cfg = AggregateConfig()
    raw = [_raw_row(30, "approach", "reach", events)]
    counts: Counter[str] = Counter()
    out = split_at_events(raw, np.arange(31) / FPS, FPS, active=[True], config=cfg, counts=counts)
    assert [(r.kind, r.start_frame, r.end_frame, r.event, len(r.gripper_events)) for r in out] == [
        ("grasp", 0, 8, "ACQUIRE", 1),
        ("hold", 8, 30, "OTHERS", 0),
    ]
    assert out[0].verb == "grasp"  # the answer's verb names another class
    assert counts[SPLIT_RULE] == 1


def test_answer_verb_kept_where_it_names_the_piece_class() -> None:
    # held from the start (first event is an open): hold piece, then release
    events = [_ev(20, "open")]
    rows = _rows([(0, 30, "LEFT")], [_answer("carry")], events)
    assert rows == [
        ("hold", 0, 20, "carry", ("vl", SPLIT_RULE)),
        ("release", 20, 30, "release", ("vl", SPLIT_RULE)),
    ]


def test_other_arm_events_are_not_cut_and_still_phases_only_by_choice() -> None:
    events = [_ev(15, "close"), _ev(45, "close", arm="right")]
    spans = [(0, 30, "STABLE"), (30, 60, "LEFT")]
    answers = [_answer("grasp", "ACQUIRE"), _answer("lift")]
    assert _rows(spans, answers, events, AggregateConfig(split_still_phases=False)) == [
        ("grasp", 0, 30, "grasp", ("vl",)),
        ("hold", 30, 60, "lift", ("vl",)),
    ]
    # by default a still phase is cut too: the grasp ends grasp_settle_s after the close, the hold follows
    assert _rows(spans, answers, events) == [
        ("grasp", 0, 21, "reach", ("vl", SPLIT_RULE, "approach+acquire->grasp")),
        ("hold", 21, 60, "hold", ("vl", SPLIT_RULE, "merge:compatible")),
    ]


def test_a_still_giver_holds_until_it_opens() -> None:
    """A handover's giver stands still while the receiver closes; its row is hold up to its own open event,
    release from it (the phase is still for both arms)."""
    events = [_ev(12, "close", arm="right"), _ev(20, "open")]
    rows = _rows([(0, 10, "LEFT"), (10, 30, "STABLE")], [_answer("carry"), _answer("let go of", "RELEASE")], events)
    assert [(k, a, b) for k, a, b, _, _ in rows] == [("hold", 0, 20), ("release", 20, 30)]


def test_release_piece_absorbs_the_retract_after_it() -> None:
    events = [_ev(10, "open")]
    rows = _rows([(0, 20, "LEFT"), (20, 40, "LEFT")], [_answer("lower"), _answer("withdraw", obj=None)], events)
    assert rows == [
        ("hold", 0, 10, "lower", ("vl", SPLIT_RULE)),
        ("release", 10, 40, "release", ("vl", SPLIT_RULE, "release+retract")),
    ]


@settings(max_examples=80, deadline=None)
@given(
    n=st.integers(min_value=5, max_value=80),
    marks=st.lists(st.tuples(st.integers(min_value=0, max_value=79), st.sampled_from(["close", "open"])), max_size=4),
    settle=st.floats(min_value=0.1, max_value=1.5),
    min_piece=st.floats(min_value=0.1, max_value=1.0),
)
def test_pieces_tile_the_row_and_keep_every_event(
    n: int, marks: list[tuple[int, str]], settle: float, min_piece: float
) -> None:
    events = sorted({f: _ev(f, k) for f, k in marks if f < n}.values(), key=lambda e: e.frame)
    row = _raw_row(n, "contact", "move", events)
    cfg = AggregateConfig(grasp_settle_s=settle, min_piece_s=min_piece)
    out = split_at_events([row], np.arange(n + 1) / FPS, FPS, active=[True], config=cfg)
    assert out[0].start_frame == 0 and out[-1].end_frame == n
    assert all(a.end_frame == b.start_frame for a, b in itertools.pairwise(out))
    assert [e for r in out for e in r.gripper_events] == events
    if len(out) > 1:
        min_len = max(1, round(min_piece * FPS))
        assert all(r.end_frame - r.start_frame >= min_len for r in out)
        assert all(r.phase_ids == (0,) and SPLIT_RULE in r.provenance for r in out)
