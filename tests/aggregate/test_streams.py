"""Whole-episode aggregation: cover, report, base stream, properties and synthetic end-to-end accuracy."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from phaselabel.aggregate.rows import ARM_KINDS, STREAMS, StreamRow
from phaselabel.aggregate.streams import aggregate, check_cover
from phaselabel.datasets.synthetic import SyntheticEpisode, generate
from phaselabel.reason.backends.kinematic import kinematic_answer
from phaselabel.reason.evidence import build_evidence
from phaselabel.reason.schema import EVENTS, UNNAMED_OBJECT, ArmAnswer, Holding, PhaseAnswer
from phaselabel.segment.gripper import GripperEvent
from phaselabel.segment.pipeline import Phase, segment_episode
from support.answered import answered

FPS = 10.0
VERBS = [
    "reach", "grasp", "picked up", "hold", "carrying", "place", "put down", "release", "lets go of", "withdraw",
    "retract", "press", "touch", "adjust", "wipe", "idle", "move", "approach", "xyzzy", "back off",
]  # fmt: skip
OBJECTS = [None, "cup", "bowl", UNNAMED_OBJECT]
NAVS = [None, "forward 1.2 m", "backward 0.6 m", "strafe left 0.4 m", "turn right 45°", "to the table"]


def _phase(i: int, lo: int, hi: int, moving: bool = False, yaw: float = 0.0) -> Phase:
    return Phase(
        index=i,
        start_frame=lo,
        end_frame=hi,
        start_s=lo / FPS,
        end_s=hi / FPS,
        label="NAV" if moving else "STABLE",
        arm_state="STABLE",
        base_label="NAV" if moving else "STABLE",
        torso_label="STABLE",
        context=(),
        events=(),
        motion={"base": {"forward_m": 0.0, "lateral_m": 0.0, "yaw_rad": yaw}},
    )


def _answer(left: ArmAnswer, right: ArmAnswer, nav: str | None = None) -> PhaseAnswer:
    return PhaseAnswer(
        summary="s", nav_target=nav, left=left, right=right, holding=Holding(left=None, right=None, same_object=False)
    )


def _idle() -> ArmAnswer:
    return ArmAnswer(verb="idle", object=None, contact=False, event="STABLE")


arm_answers = st.builds(
    ArmAnswer,
    verb=st.sampled_from(VERBS),
    object=st.sampled_from(OBJECTS),
    contact=st.booleans(),
    event=st.sampled_from(EVENTS),
)


@settings(max_examples=200, deadline=None)
@given(
    data=st.lists(
        st.tuples(st.integers(1, 6), arm_answers, arm_answers, st.sampled_from(NAVS), st.booleans()),
        min_size=1,
        max_size=14,
    ),
    grips=st.lists(st.tuples(st.sampled_from(["left", "right"]), st.sampled_from(["open", "close"]), st.floats(0, 1))),
)
def test_rows_cover_and_partition(
    data: list[tuple[int, ArmAnswer, ArmAnswer, str | None, bool]], grips: list[tuple[str, str, float]]
) -> None:
    phases, answers, lo = [], [], 0
    for i, (n, left, right, nav, moving) in enumerate(data):
        phases.append(_phase(i, lo, lo + n, moving))
        answers.append(_answer(left, right, nav))
        lo += n
    events = sorted(
        (GripperEvent(arm=a, kind=k, frame=min(int(u * lo), lo - 1), t_s=0.0) for a, k, u in grips),  # type: ignore[arg-type]
        key=lambda e: e.frame,
    )
    agg = aggregate(answered(phases, answers, [["vl"]] * len(phases)), events, timestamps=np.arange(lo) / FPS, fps=FPS)
    assert set(agg.streams) == set(STREAMS)
    for stream, rows in agg.streams.items():
        check_cover(rows, lo)
        assert [i for r in rows for i in r.phase_ids] == list(range(len(phases)))
        assert rows[-1].end_s == pytest.approx(lo / FPS)
        for r in rows:
            assert r.start_s == pytest.approx(r.start_frame / FPS)
            assert "vl" in r.provenance
            if stream == "base":
                assert r.kind in ("navigate", "turn", "idle")
                continue
            assert r.kind in ARM_KINDS
            assert all(e.arm == stream and r.start_frame <= e.frame < r.end_frame for e in r.gripper_events)
        if stream != "base":
            assert sum(len(r.gripper_events) for r in rows) == sum(e.arm == stream for e in events)
    n_unknown = sum(
        a.verb == "xyzzy" and a.event not in ("ACQUIRE", "RELEASE") for ans in answers for a in (ans.left, ans.right)
    )
    assert agg.report.n_unknown == n_unknown


def test_unknown_verbs_are_counted_and_marked() -> None:
    phases = [_phase(0, 0, 5), _phase(1, 5, 10)]
    odd = ArmAnswer(verb="frobnicates", object="cup", contact=True, event="OTHERS")
    answers = [
        _answer(odd, _idle()),
        _answer(_idle(), ArmAnswer(verb="xyzzy", object=None, contact=False, event="STABLE")),
    ]
    agg = aggregate(
        answered(phases, answers, [["vl"], ["vl_failed", "kinematic"]]), [], timestamps=np.arange(10) / FPS, fps=FPS
    )
    assert agg.report.unknown_verbs == {"frobnicates": 1, "xyzzy": 1}  # unknown words are left as written
    assert agg.report.n_unknown == 2
    left = agg.streams["left"]
    assert [(r.kind, r.provenance) for r in left] == [
        ("contact", ("vl", "lexicon:unknown")),
        ("idle", ("vl_failed", "kinematic")),
    ]
    right = agg.streams["right"]
    assert [(r.kind, r.phase_ids) for r in right] == [("idle", (0, 1))]
    assert right[0].provenance == ("vl", "vl_failed", "kinematic", "lexicon:unknown", "merge:compatible")


def test_base_stream_merges_and_faces() -> None:
    phases = [
        _phase(0, 0, 5),
        _phase(1, 5, 10, True),
        _phase(2, 10, 15, True),
        _phase(3, 15, 20, True, yaw=np.pi / 4),
        _phase(4, 20, 25, True, yaw=np.pi / 4),
        _phase(5, 25, 30),
    ]
    navs = [None, "forward 1.2 m", "forward 0.4 m", "turn left 45°", "turn left 45°", None]
    answers = [_answer(_idle(), _idle(), nav) for nav in navs]
    streams = aggregate(
        answered(phases, answers, [["kinematic"]] * 6), [], timestamps=np.arange(30) / FPS, fps=FPS
    ).streams
    base = streams["base"]
    assert [(r.kind, r.direction, r.phase_ids, r.extra["facing_deg"]) for r in base] == [
        ("idle", None, (0,), 0.0),
        ("navigate", "forward", (1, 2), 0.0),
        ("turn", "turn_left", (3, 4), 90.0),
        ("idle", None, (5,), 90.0),
    ]
    assert base[1].verbs == ("forward 1.2 m", "forward 0.4 m")
    assert base[1].object is None
    assert "base:merge" in base[1].provenance


def test_base_destinations_stay_apart() -> None:
    phases = [_phase(0, 0, 5, True), _phase(1, 5, 10, True)]
    answers = [_answer(_idle(), _idle(), "to the table"), _answer(_idle(), _idle(), "to the sink")]
    base = aggregate(answered(phases, answers, [["vl"]] * 2), [], timestamps=np.arange(10) / FPS, fps=FPS).streams[
        "base"
    ]
    assert [(r.kind, r.direction, r.object) for r in base] == [
        ("navigate", "forward", "table"),
        ("navigate", "forward", "sink"),
    ]


def test_invalid_inputs() -> None:
    phases = [_phase(0, 0, 5), _phase(1, 5, 10)]
    answers = [_answer(_idle(), _idle())] * 2
    ts = np.arange(10) / FPS
    with pytest.raises(ValueError, match="episode end"):
        aggregate(answered(phases, answers, [["vl"]] * 2), [], timestamps=np.arange(12) / FPS, fps=FPS)
    with pytest.raises(ValueError, match="does not start"):
        aggregate(answered([phases[1], phases[0]], answers, [["vl"]] * 2), [], timestamps=ts, fps=FPS)
    with pytest.raises(ValueError, match="non-empty"):
        aggregate(answered(phases, answers, [["vl"]] * 2), [], timestamps=np.array([]), fps=FPS)


def test_check_cover() -> None:
    row = StreamRow(
        stream="left", start_frame=0, end_frame=5, start_s=0, end_s=0.5, kind="idle", verbs=(), object=None,
        event="STABLE", description="", phase_ids=(0,),
    )  # fmt: skip
    check_cover([row], 5)
    with pytest.raises(AssertionError, match="not 6"):
        check_cover([row], 6)
    with pytest.raises(AssertionError, match="does not start"):
        check_cover([row, row], 10)


# ------------------------------------------------------------------ synthetic end to end
def _accuracy(syn: SyntheticEpisode) -> tuple[int, int, int]:
    """Time-weighted class agreement of the kinematic answers' aggregated arm rows with the truth labels.

    Returns the plain agreement, the agreement once truth retracts that follow a release count as release
    (the release absorbs them by design), and the number of frames (both arms).
    """
    ep = syn.episode
    seg = segment_episode(ep)
    answers: list[PhaseAnswer] = []
    prev: PhaseAnswer | None = None
    for ev in build_evidence(ep, seg):
        prev = kinematic_answer(replace(ev, previous=prev))
        answers.append(prev)
    agg = aggregate(
        answered(seg.phases, answers, [["kinematic"]] * len(answers)), seg.events, timestamps=ep.timestamps, fps=ep.fps
    )
    assert agg.report.n_unknown == 0
    ts = ep.timestamps
    plain = absorbed = 0
    for arm in ("left", "right"):
        pred = np.empty(ts.size, dtype=object)
        for r in agg.streams[arm]:
            pred[r.start_frame : r.end_frame] = r.kind
        labels = syn.truth.labels[arm]
        truth, truth_abs = np.empty(ts.size, dtype=object), np.empty(ts.size, dtype=object)
        for i, lab in enumerate(labels):
            mask = (ts >= lab.start_s) & (ts < lab.end_s)
            truth[mask] = lab.label
            j = i
            while j > 0 and labels[j].label == "retract":
                j -= 1
            truth_abs[mask] = "release" if lab.label == "retract" and labels[j].label == "release" else lab.label
        plain += int((pred == truth).sum())
        absorbed += int((pred == truth_abs).sum())
    return plain, absorbed, 2 * ts.size


EPISODES: Sequence[tuple[str, int]] = [
    ("pick_place", 0),
    ("navigate_then_pick", 0),
    ("long_hold", 0),
    ("mobile_manipulation", 0),
    ("kitchen", 0),
    ("torso_raise", 0),
]


@pytest.mark.slow
def test_synthetic_accuracy() -> None:
    plain = absorbed = total = 0
    for scenario, seed in EPISODES:
        p, a, n = _accuracy(generate(scenario, seed=seed))
        plain, absorbed, total = plain + p, absorbed + a, total + n
    # measured: plain 0.78, with retract-after-release counted as release 0.86
    assert plain / total >= 0.75
    assert absorbed / total >= 0.82
