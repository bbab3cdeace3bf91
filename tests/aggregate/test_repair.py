"""Repairs R1–R4, exactly, through the whole aggregation of hand-built phases and answers.

These are the design §4 rules alone, so the gripper-event cut (tested in ``test_split.py``) is off.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from phaselabel.aggregate.streams import Aggregation, aggregate
from phaselabel.config import AggregateConfig
from phaselabel.reason.schema import ArmAnswer, Holding, PhaseAnswer
from phaselabel.segment.gripper import GripperEvent
from phaselabel.segment.pipeline import Phase
from support.aggregate_builders import FPS, phases
from support.answered import answered

SPEC_ONLY = AggregateConfig(split_at_events=False)
N = 10  # frames per phase


def _episode(
    left: Sequence[tuple[str, str | None, str]], grips: Sequence[tuple[int, str]] = ()
) -> tuple[list[Phase], list[PhaseAnswer], list[GripperEvent]]:
    """Phases of N frames; left answers (verb, object, event); left gripper events (frame, kind)."""
    events = [GripperEvent(arm="left", kind=k, frame=f, t_s=f / FPS) for f, k in grips]  # type: ignore[arg-type]
    spans = [(i * N, (i + 1) * N, "LEFT") for i in range(len(left))]
    answers = [
        PhaseAnswer(
            summary=f"phase {i}",
            nav_target=None,
            left=ArmAnswer(verb=verb, object=obj, contact=obj is not None, event=event),  # type: ignore[arg-type]
            right=ArmAnswer(verb="idle", object=None, contact=False, event="STABLE"),
            holding=Holding(left=None, right=None, same_object=False),
        )
        for i, (verb, obj, event) in enumerate(left)
    ]
    return phases(spans, events), answers, events


def _run(left: Sequence[tuple[str, str | None, str]], grips: Sequence[tuple[int, str]] = ()) -> Aggregation:
    phases, answers, events = _episode(left, grips)
    ts = np.arange(len(phases) * N) / FPS
    return aggregate(
        answered(phases, answers, [["vl"]] * len(phases)), events, timestamps=ts, fps=FPS, config=SPEC_ONLY
    )


def _left(agg: Aggregation) -> list[tuple[str, tuple[int, ...], tuple[str, ...]]]:
    return [(r.kind, r.phase_ids, r.provenance) for r in agg.streams["left"]]


def test_r1_press_before_acquire_becomes_approach() -> None:
    agg = _run(
        [("idle", None, "STABLE"), ("press", "cup", "OTHERS"), ("touch", "cup", "OTHERS"), ("grasp", "cup", "ACQUIRE")],
        [(35, "close")],
    )
    assert _left(agg) == [
        ("idle", (0,), ("vl",)),
        ("grasp", (1, 2, 3), ("vl", "R1:approach", "merge:compatible", "approach+acquire->grasp")),
    ]
    assert agg.report.rules["R1:approach"] == 2
    assert agg.streams["left"][1].verbs == ("press", "touch", "grasp")


def test_r1_adjust_after_release_retract_becomes_retract() -> None:
    agg = _run(
        [
            ("release", "cup", "RELEASE"),
            ("withdraw", None, "OTHERS"),
            ("adjust", None, "OTHERS"),
            ("idle", None, "STABLE"),
        ],
        [(5, "open")],
    )
    assert _left(agg) == [
        ("release", (0, 1, 2), ("vl", "R1:retract", "merge:compatible", "release+retract")),
        ("idle", (3,), ("vl",)),
    ]
    assert agg.report.rules["R1:retract"] == 1


def test_r1_without_anchor_stays_contact() -> None:
    agg = _run([("idle", None, "STABLE"), ("press", "button", "OTHERS"), ("idle", None, "STABLE")])
    assert _left(agg) == [("idle", (0,), ("vl",)), ("contact", (1,), ("vl",)), ("idle", (2,), ("vl",))]
    # a release directly before (no retract) is no release–retract anchor
    agg = _run([("release", "cup", "RELEASE"), ("press", "button", "OTHERS")], [(5, "open")])
    assert [r.kind for r in agg.streams["left"]] == ["release", "contact"]
    assert "R1:approach" not in agg.report.rules and "R1:retract" not in agg.report.rules


def test_r2_place_next_to_hold_without_release_becomes_hold() -> None:
    agg = _run([("hold", "cup", "STABLE"), ("place", "cup", "OTHERS"), ("idle", None, "STABLE")])
    assert _left(agg) == [("hold", (0, 1), ("vl", "R2", "merge:compatible")), ("idle", (2,), ("vl",))]
    assert agg.report.rules["R2"] == 1


def test_r2_needs_no_release() -> None:
    # the gripper opens inside the place phase: a real release
    agg = _run([("hold", "cup", "STABLE"), ("put down", "cup", "OTHERS")], [(15, "open")])
    assert [r.kind for r in agg.streams["left"]] == ["hold", "release"]
    # the answer says RELEASE: a real release
    agg = _run([("hold", "cup", "STABLE"), ("place", "cup", "RELEASE")])
    assert [r.kind for r in agg.streams["left"]] == ["hold", "release"]
    # no hold next to it: stays on the release side
    agg = _run([("idle", None, "STABLE"), ("place", "cup", "OTHERS")])
    assert [r.kind for r in agg.streams["left"]] == ["idle", "release"]
    assert "R2" not in agg.report.rules


def test_r3_release_hold_release_becomes_one_release() -> None:
    agg = _run(
        [
            ("release", "cup", "RELEASE"),
            ("hold", "cup", "STABLE"),
            ("release", "cup", "RELEASE"),
            ("idle", None, "STABLE"),
        ],
        [(5, "open")],
    )
    assert _left(agg) == [("release", (0, 1, 2), ("vl", "R3")), ("idle", (3,), ("vl",))]
    assert len(agg.streams["left"][0].gripper_events) == 1
    assert agg.report.rules["R3"] == 1


def test_r3_not_across_a_gripper_event() -> None:
    agg = _run(
        [("release", "cup", "RELEASE"), ("hold", "cup", "STABLE"), ("release", "cup", "RELEASE")],
        [(5, "open"), (15, "close"), (25, "open")],
    )
    assert "R3" not in agg.report.rules
    assert [r.kind for r in agg.streams["left"]] == ["release", "hold", "release"]


def test_r4_with_opening_later_hold_becomes_retract() -> None:
    agg = _run(
        [("hold", "cup", "STABLE"), ("release", "cup", "RELEASE"), ("hold", "cup", "STABLE")],
        [(15, "open")],
    )
    assert _left(agg) == [("hold", (0,), ("vl",)), ("release", (1, 2), ("vl", "R4:retract", "release+retract"))]
    assert agg.report.rules["R4:retract"] == 1


def test_r4_without_opening_release_becomes_hold() -> None:
    agg = _run([("hold", "cup", "STABLE"), ("release", "cup", "RELEASE"), ("hold", "cup", "STABLE")])
    assert _left(agg) == [("hold", (0, 1, 2), ("vl", "R4:hold", "merge:compatible"))]
    assert agg.streams["left"][0].event == "STABLE"
    assert agg.report.rules["R4:hold"] == 1


def test_r4_ignores_the_other_arms_opening() -> None:
    phases, answers, _ = _episode([("hold", "cup", "STABLE"), ("release", "cup", "RELEASE"), ("hold", "cup", "STABLE")])
    events = [GripperEvent(arm="right", kind="open", frame=15, t_s=1.5)]
    agg = aggregate(
        answered(phases, answers, [["vl"]] * 3), events, timestamps=np.arange(30) / FPS, fps=FPS, config=SPEC_ONLY
    )
    assert [r.kind for r in agg.streams["left"]] == ["hold"]
    assert agg.streams["left"][0].gripper_events == ()
