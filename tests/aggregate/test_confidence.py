"""Per-row confidence (aggregate/confidence.py): the formula's exact values and every reason."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from phaselabel.aggregate.confidence import (
    OFFLINE_REASON,
    SINGLE_REASON,
    RowEvidence,
    kinematic_doubts,
    repair_doubts,
    row_confidence,
    sample_doubt,
    score_rows,
)
from phaselabel.aggregate.rows import StreamRow
from phaselabel.config import ConfidenceConfig, LabelConfig
from phaselabel.datasets.synthetic import generate
from phaselabel.errors import ConfigError
from phaselabel.pipeline import label
from phaselabel.reason.vote import VOTE_FIELDS, Share
from phaselabel.segment.gripper import GripperEvent

CFG = ConfidenceConfig()
N = 100  # frames; 10 Hz


def _row(kind: str, start: int = 0, end: int = 30, **kw: object) -> StreamRow:
    fields: dict[str, object] = {
        "stream": "left",
        "start_frame": start,
        "end_frame": end,
        "start_s": start / 10,
        "end_s": end / 10,
        "kind": kind,
        "verbs": (kind,),
        "object": "cup",
        "event": "OTHERS",
        "description": "",
        "phase_ids": (0,),
        "provenance": ("vl",),
    }
    fields.update(kw)
    return StreamRow(**fields)  # type: ignore[arg-type]


def _evidence(
    *, moving: bool = True, held: bool = False, shares: dict[int, dict[str, Share]] | None = None
) -> RowEvidence:
    return RowEvidence(
        shares=shares or {},
        moving=np.full(N, moving),
        held=np.full(N, held),
    )


def _shares(**low: Share) -> dict[str, Share]:
    out = {name: Share(3, 3) for name in VOTE_FIELDS}
    out.update({k.replace("__", "."): v for k, v in low.items()})
    return out


def _close(frame: int, role: str = "grasp") -> GripperEvent:
    return GripperEvent(arm="left", kind="close", frame=frame, t_s=frame / 10, role=role)  # type: ignore[arg-type]


def _open(frame: int, role: str = "release") -> GripperEvent:
    return GripperEvent(arm="left", kind="open", frame=frame, t_s=frame / 10, role=role)  # type: ignore[arg-type]


def test_a_row_nothing_doubts_is_certain_and_says_how_it_was_answered() -> None:
    assert row_confidence(_row("approach"), _evidence(), CFG) == (1.0, (SINGLE_REASON,))
    offline = _row("approach", provenance=("kinematic",))
    assert row_confidence(offline, _evidence(), CFG) == (1.0, (OFFLINE_REASON,))
    unanimous = _evidence(shares={0: _shares()})
    assert row_confidence(_row("approach"), unanimous, CFG) == (1.0, ())


def test_the_lowest_sample_share_over_phases_and_fields_sets_the_sample_factor() -> None:
    shares = {0: _shares(left__object=Share(2, 3)), 1: _shares(left__verb=Share(1, 3), right__verb=Share(0, 3))}
    row = _row("approach", phase_ids=(0, 1))
    assert sample_doubt(row, shares) == (pytest.approx(1 / 3), "samples:verb 1/3")  # right.verb is not this row's
    value, reasons = row_confidence(row, _evidence(shares=shares), CFG)
    assert value == pytest.approx((1 / 3) ** 0.5) and reasons == ("samples:verb 1/3",)  # default exponent 0.5
    linear = dataclasses.replace(CFG, sample_exponent=1.0)
    assert row_confidence(row, _evidence(shares=shares), linear)[0] == pytest.approx(1 / 3)
    ignored = dataclasses.replace(CFG, sample_exponent=0.0)
    assert row_confidence(row, _evidence(shares=shares), ignored) == (1.0, ("samples:verb 1/3",))
    assert sample_doubt(_row("approach", phase_ids=(0,)), shares) == (pytest.approx(2 / 3), "samples:object 2/3")
    assert sample_doubt(_row("approach", phase_ids=(5,)), shares) == (1.0, None)  # no samples for phase 5
    base = dataclasses.replace(_row("idle"), stream="base")
    assert sample_doubt(base, {0: _shares(nav_target=Share(1, 2))}) == (0.5, "samples:nav_target 1/2")


@pytest.mark.parametrize(
    ("kind", "moving", "held", "events", "expected"),
    [
        ("grasp", True, True, (), ["kinematics:no close event"]),
        ("grasp", True, True, (_close(10),), []),
        ("grasp", True, False, (_close(10, "missed_grasp"),), []),
        ("release", True, False, (), ["kinematics:no open event"]),
        ("release", True, False, (_open(10),), []),
        ("hold", False, False, (), ["kinematics:nothing held"]),
        ("hold", True, True, (), []),
        ("idle", False, True, (), ["kinematics:held while idle"]),
        ("idle", True, False, (), ["kinematics:arm moves"]),
        ("approach", False, False, (), ["kinematics:arm still"]),
        ("retract", False, False, (_open(5),), ["kinematics:arm still", "kinematics:unexplained open"]),
        ("approach", True, False, (_close(10),), ["kinematics:unexplained close"]),
        ("approach", True, False, (_close(10, "relax"), _open(20, "pre_grasp")), []),  # no act: nothing to explain
    ],
)
def test_kinematic_doubts(
    kind: str, moving: bool, held: bool, events: tuple[GripperEvent, ...], expected: list[str]
) -> None:
    row = _row(kind, gripper_events=events)
    assert kinematic_doubts(row, _evidence(moving=moving, held=held), CFG) == expected


def test_kinematic_fractions_use_the_rows_own_frames() -> None:
    moving = np.zeros(N, dtype=bool)
    moving[0:5] = True  # 5 of the 30 frames of the row: 0.167 < 0.2
    ev = RowEvidence(shares={}, moving=moving, held=None)
    assert kinematic_doubts(_row("approach"), ev, CFG) == ["kinematics:arm still"]
    moving[5:6] = True  # 6 of 30: 0.2, not below
    assert kinematic_doubts(_row("approach"), ev, CFG) == []
    base = dataclasses.replace(_row("navigate"), stream="base")
    assert kinematic_doubts(base, RowEvidence(shares={}, moving=np.zeros(N, dtype=bool)), CFG) == [
        "kinematics:base still"
    ]
    idle = dataclasses.replace(_row("idle"), stream="base")
    assert kinematic_doubts(idle, RowEvidence(shares={}, moving=np.ones(N, dtype=bool)), CFG) == [
        "kinematics:base moves"
    ]


def test_repairs_count_once_per_rule_and_fallbacks_and_flags_apart() -> None:
    row = _row(
        "hold",
        provenance=("vl", "vl_failed", "kinematic", "R4:hold", "R4:retract", "possession:hold-of-nothing", "R2x"),
        flags=("name-change", "name-change", "holder-mismatch"),
    )
    assert repair_doubts(row, CFG) == (["repair:R4", "repair:possession:hold-of-nothing"], True)
    value, reasons = row_confidence(row, _evidence(held=True), CFG)
    assert reasons == (
        SINGLE_REASON,
        "repair:R4",
        "repair:possession:hold-of-nothing",
        "repair:vl_failed",
        "flag:name-change",
        "flag:holder-mismatch",
    )
    assert value == pytest.approx(0.8 * 0.8 * 0.5 * 0.6 * 0.6)


def test_the_whole_product_with_a_short_row() -> None:
    # sqrt(2/3) agreement x one contradiction (0.5) x one repair (0.8) x one flag (0.6) x a 0.3 s row (0.5 + 0.5 * 0.3)
    row = _row("grasp", start=40, end=43, provenance=("vl", "R1:approach"), flags=("name-change",))
    ev = _evidence(shares={0: _shares(left__event=Share(2, 3))}, held=True)
    value, reasons = row_confidence(row, ev, CFG)
    assert reasons == (
        "samples:event 2/3",
        "kinematics:no close event",
        "repair:R1",
        "flag:name-change",
        "short:0.3 s",
    )
    assert value == pytest.approx((2 / 3) ** 0.5 * 0.5 * 0.8 * 0.6 * 0.65)
    rows = score_rows({"left": [row]}, shares=ev.shares, moving={"left": ev.moving}, held={"left": ev.held})  # type: ignore[dict-item]
    assert rows["left"][0].confidence == round((2 / 3) ** 0.5 * 0.5 * 0.8 * 0.6 * 0.65, 4) == 0.1274


def test_config_is_checked() -> None:
    for bad in ({"kinematics_factor": 0.0}, {"flag_factor": 1.5}, {"short_row_s": 0.0}, {"sample_exponent": -1.0}):
        with pytest.raises(ConfigError, match=r"ConfidenceConfig\."):
            ConfidenceConfig(**bad)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="repair_rules"):
        ConfidenceConfig(repair_rules=("R1", ""))


def test_label_gives_every_row_a_confidence_and_the_offline_reasoner_says_so() -> None:
    item = generate("pick_place", seed=0)
    labels = label(item.episode, config=LabelConfig())
    rows = [r for rows in labels.streams.values() for r in rows]
    assert rows and all(r.confidence is not None and 0.0 <= r.confidence <= 1.0 for r in rows)
    assert all(OFFLINE_REASON in r.confidence_reasons for r in rows)
    assert not any(r.startswith("samples:") for row in rows for r in row.confidence_reasons)


def test_an_approach_before_and_a_retract_after_a_row_hiding_an_act_are_doubted() -> None:
    hides_close = _row("hold", 30, 60, gripper_events=(_close(40),))
    hides_open = _row("hold", 30, 60, gripper_events=(_open(50),))
    ev = _evidence(held=True)
    approach, retract = _row("approach", 0, 30), _row("retract", 60, 90)
    assert kinematic_doubts(approach, ev, CFG, following=hides_close) == [
        "kinematics:approach before unexplained close"
    ]
    assert kinematic_doubts(approach, ev, CFG, following=hides_open) == []
    assert kinematic_doubts(retract, ev, CFG, previous=hides_open) == ["kinematics:retract after unexplained open"]
    released = _row("release", 30, 60, gripper_events=(_open(50),))
    assert kinematic_doubts(retract, ev, CFG, previous=released) == []
    rows = score_rows(
        {"left": [approach, hides_close, retract]},
        shares={},
        moving={"left": np.ones(90, dtype=bool)},
        held={"left": np.ones(90, dtype=bool)},
    )["left"]
    assert [r.confidence for r in rows] == [0.5, 0.5, 1.0]
    assert rows[1].confidence_reasons == (SINGLE_REASON, "kinematics:unexplained close")
