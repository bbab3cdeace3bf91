from __future__ import annotations

import math
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest

from phaselabel.config import EvidenceConfig, KinematicReasonerConfig, ReasonConfig
from phaselabel.datasets.synthetic import (
    DEX3_LEFT_HAND,
    INSPIRE_HAND,
    POSSESSION_SCENARIOS,
    GroundTruth,
    benchmark_suite,
    generate,
)
from phaselabel.episode import ARMS, Episode
from phaselabel.errors import ConfigError, EpisodeError
from phaselabel.reason.backends.base import Backend
from phaselabel.reason.backends.kinematic import NOT_VISUAL, KinematicBackend, kinematic_answer, nav_phrase
from phaselabel.reason.evidence import ArmEvidence, PhaseEvidence, build_evidence, possession_text
from phaselabel.reason.prompt import build_request
from phaselabel.reason.schema import UNNAMED_OBJECT, ArmAnswer, Holding, PhaseAnswer, parse_answer
from phaselabel.segment.gripper import GripperEvent
from phaselabel.segment.pipeline import Phase, segment_episode
from support.hands import hand_pick_episode


# ------------------------------------------------------------------ hand-built evidence
def _arm(**changes: object) -> ArmEvidence:
    fields: dict[str, object] = {"present": True, "moving": False, "closed_at_start": False, "closed_at_end": False}
    fields.update(changes)
    return ArmEvidence(**fields)  # type: ignore[arg-type]


def _close(arm: str, t_s: float) -> GripperEvent:
    return GripperEvent(arm=arm, kind="close", frame=round(t_s * 15), t_s=t_s)  # type: ignore[arg-type]


def _open(arm: str, t_s: float) -> GripperEvent:
    return GripperEvent(arm=arm, kind="open", frame=round(t_s * 15), t_s=t_s)  # type: ignore[arg-type]


def _ev(
    left: ArmEvidence | None = None,
    right: ArmEvidence | None = None,
    *,
    previous: PhaseAnswer | None = None,
    **changes: object,
) -> PhaseEvidence:
    left, right = left or _arm(), right or _arm()
    events = tuple(sorted((*left.events, *right.events), key=lambda e: e.frame))
    phase = Phase(
        index=0,
        start_frame=0,
        end_frame=60,
        start_s=0.0,
        end_s=4.0,
        label="STABLE",
        arm_state="STABLE",
        base_label="STABLE",
        torso_label="STABLE",
        context=(),
        events=events,
    )
    fields: dict[str, object] = {
        "phase": phase,
        "task": "t",
        "inventory": ("cup", "box"),
        "arms": {"left": left, "right": right},
        "base_moving": False,
        "previous": previous,
    }
    fields.update(changes)
    return PhaseEvidence(**fields)  # type: ignore[arg-type]


def _previous(left: str | None = None, right: str | None = None, *, same: bool = False) -> PhaseAnswer:
    idle = ArmAnswer(verb="idle", object=None, contact=False, event="STABLE")
    return PhaseAnswer(
        summary="before", left=idle, right=idle, holding=Holding(left=left, right=right, same_object=same)
    )


def _arm_tuple(a: ArmAnswer) -> tuple[str, str, bool, str | None]:
    return (a.event, a.verb, a.contact, a.object)


def test_a_close_event_is_an_acquire_of_an_unnamed_object() -> None:
    ans = kinematic_answer(_ev(_arm(events=(_close("left", 1.0),), closed_at_end=True)))
    assert _arm_tuple(ans.left) == ("ACQUIRE", "grasp", True, UNNAMED_OBJECT)
    assert ans.holding == Holding(left=UNNAMED_OBJECT, right=None, same_object=False)
    assert ans.summary == f"The left arm grasps an object; the right arm stays idle {NOT_VISUAL}"


def test_an_open_event_releases_the_carried_over_name() -> None:
    left = _arm(events=(_open("left", 2.0),), holding_before=True, closed_at_start=True)
    ans = kinematic_answer(_ev(left, previous=_previous(left="cup")))
    assert _arm_tuple(ans.left) == ("RELEASE", "release", True, "cup")
    assert ans.holding.left is None
    assert "the left arm releases the cup" in ans.summary.lower()


def test_a_release_without_a_known_name_says_unnamed() -> None:
    left = _arm(events=(_open("left", 2.0),), holding_before=True, closed_at_start=True)
    assert kinematic_answer(_ev(left)).left.object == UNNAMED_OBJECT


def test_close_then_open_in_one_phase_is_a_release_and_the_summary_says_both() -> None:
    left = _arm(events=(_close("left", 0.5), _open("left", 3.0)))
    ans = kinematic_answer(_ev(left))
    assert _arm_tuple(ans.left) == ("RELEASE", "release", True, UNNAMED_OBJECT)
    assert ans.holding.left is None
    assert ans.summary.startswith("The left arm grasps and then releases an object; ")


def test_open_then_close_in_one_phase_is_an_acquire() -> None:
    right = _arm(events=(_open("right", 0.5), _close("right", 3.0)), holding_before=True, closed_at_start=True)
    ans = kinematic_answer(_ev(right=right, previous=_previous(right="box")))
    assert _arm_tuple(ans.right) == ("ACQUIRE", "grasp", True, UNNAMED_OBJECT)
    assert ans.holding.right == UNNAMED_OBJECT  # a new grasp: the old name is not carried over
    assert "; the right arm releases and then grasps an object " in ans.summary


def test_still_arms_hold_or_idle() -> None:
    holding = _arm(holding_before=True, closed_at_start=True, closed_at_end=True)
    ans = kinematic_answer(_ev(holding, _arm(), previous=_previous(left="box")))
    assert _arm_tuple(ans.left) == ("STABLE", "hold", True, "box")
    assert _arm_tuple(ans.right) == ("STABLE", "idle", False, None)
    assert ans.holding == Holding(left="box", right=None, same_object=False)
    assert ans.summary == f"The left arm holds the box still; the right arm stays idle {NOT_VISUAL}"
    unnamed = kinematic_answer(_ev(holding))
    assert unnamed.left.object == UNNAMED_OBJECT and unnamed.holding.left == UNNAMED_OBJECT


def test_a_previous_name_is_not_used_for_an_arm_that_holds_nothing() -> None:
    ans = kinematic_answer(_ev(_arm(), previous=_previous(left="cup")))
    assert ans.left.object is None and ans.holding.left is None


@pytest.mark.parametrize(
    ("toward", "away", "verb"),
    [
        (0.05, None, "approach"),
        (KinematicReasonerConfig().motion_evidence_m, None, "move"),  # not more than the threshold
        (0.01, -0.2, "move"),
        (None, 0.05, "retract"),
        (-0.1, 0.05, "retract"),
        (0.05, 0.08, "retract"),  # both: the larger change wins
        (0.10, 0.05, "approach"),
        (None, None, "move"),
    ],
)
def test_moving_arms_approach_retract_or_move(toward: float | None, away: float | None, verb: str) -> None:
    arm = _arm(moving=True, toward_next_close_m=toward, away_from_last_open_m=away)
    ans = kinematic_answer(_ev(arm))
    assert _arm_tuple(ans.left) == ("OTHERS", verb, False, None)
    assert ans.holding.left is None


def test_moving_while_holding_is_carry() -> None:
    arm = _arm(moving=True, holding_before=True, closed_at_start=True, closed_at_end=True, toward_next_close_m=0.3)
    ans = kinematic_answer(_ev(right=arm, previous=_previous(right="cup")))
    assert _arm_tuple(ans.right) == ("OTHERS", "carry", True, "cup")
    assert ans.holding.right == "cup"
    assert "the right arm moves while holding the cup" in ans.summary


def test_a_missing_arm_is_idle() -> None:
    ans = kinematic_answer(
        _ev(right=ArmEvidence(present=False, moving=False, closed_at_start=None, closed_at_end=None))
    )
    assert _arm_tuple(ans.right) == ("STABLE", "idle", False, None)
    assert "there is no right arm" in ans.summary


def test_same_object_when_both_close_close_together() -> None:
    left = _arm(events=(_close("left", 1.0),), moving=True)
    right = _arm(events=(_close("right", 1.0 + KinematicReasonerConfig().same_object_window_s),), moving=True)
    ans = kinematic_answer(_ev(left, right))
    assert ans.holding == Holding(left=UNNAMED_OBJECT, right=UNNAMED_OBJECT, same_object=True)
    apart = kinematic_answer(_ev(_arm(events=(_close("left", 0.2),)), _arm(events=(_close("right", 3.9),))))
    assert apart.holding == Holding(left=UNNAMED_OBJECT, right=UNNAMED_OBJECT, same_object=False)


def test_same_object_when_both_holding_hands_move_together() -> None:
    both = _arm(holding_before=True, closed_at_start=True, closed_at_end=True, moving=True)
    lift: dict[str, float | str] = {"dx_m": 0.01, "dy_m": 0.08, "dz_m": 0.18}
    ev = _ev(both, both, previous=_previous(left="box", right=UNNAMED_OBJECT))
    together = replace(ev, phase=replace(ev.phase, motion={"left": lift, "right": {**lift, "dx_m": 0.02}}))
    assert kinematic_answer(together).holding == Holding(left="box", right="box", same_object=True)
    apart = replace(ev, phase=replace(ev.phase, motion={"left": lift, "right": {**lift, "dy_m": -0.08}}))
    assert kinematic_answer(apart).holding == Holding(left="box", right=UNNAMED_OBJECT, same_object=False)
    small: dict[str, float | str] = {"dx_m": 0.0, "dy_m": 0.0, "dz_m": KinematicReasonerConfig().rigid_min_move_m / 2}
    still = replace(ev, phase=replace(ev.phase, motion={"left": small, "right": small}))
    assert kinematic_answer(still).holding.same_object is False
    joints = replace(ev, phase=replace(ev.phase, motion={"left": {"joint_delta_rad": 0.4}, "right": lift}))
    assert kinematic_answer(joints).holding.same_object is False


def test_a_handover_grasp_is_not_claimed_as_the_same_object() -> None:
    giver = _arm(holding_before=True, closed_at_start=True, closed_at_end=True)
    receiver = _arm(events=(_close("right", 1.0),))
    ans = kinematic_answer(_ev(giver, receiver, previous=_previous(left="cup")))
    assert ans.holding == Holding(left="cup", right=UNNAMED_OBJECT, same_object=False)


def test_same_object_carries_over_while_both_keep_holding() -> None:
    both = _arm(holding_before=True, closed_at_start=True, closed_at_end=True)
    prev = _previous(left="box", right=UNNAMED_OBJECT, same=True)
    ans = kinematic_answer(_ev(both, replace(both, moving=True), previous=prev))
    assert ans.holding == Holding(left="box", right="box", same_object=True)  # one object, one name
    assert ans.right.verb == "carry"
    released = kinematic_answer(_ev(both, replace(both, events=(_open("right", 1.0),)), previous=prev))
    assert released.holding == Holding(left="box", right=None, same_object=False)


def test_two_separate_holds_are_not_the_same_object() -> None:
    both = _arm(holding_before=True, closed_at_start=True, closed_at_end=True)
    ans = kinematic_answer(_ev(both, both, previous=_previous(left="cup", right="box")))
    assert ans.holding == Holding(left="cup", right="box", same_object=False)


@pytest.mark.parametrize(
    ("direction", "displacement", "phrase"),
    [
        ("forward", (1.234, 0.01, 0.0), "forward 1.2 m"),
        ("backward", (-0.64, 0.0, 0.0), "backward 0.6 m"),
        ("left", (0.0, 0.42, 0.0), "strafe left 0.4 m"),
        ("right", (0.0, -0.38, 0.0), "strafe right 0.4 m"),
        ("turn_left", (0.0, 0.0, math.pi / 2), "turn left 90°"),
        ("turn_right", (0.01, 0.0, -math.radians(45.2)), "turn right 45°"),
        ("turn_right", None, "turn right"),
        (None, None, "move"),
    ],
)
def test_nav_phrases(direction: str | None, displacement: tuple[float, float, float] | None, phrase: str) -> None:
    assert nav_phrase(direction, displacement) == phrase


def test_nav_target_only_when_the_base_moves() -> None:
    moving = _ev(base_moving=True, base_direction="turn_left", base_displacement=(0.0, 0.0, math.pi / 2))
    ans = kinematic_answer(moving)
    assert ans.nav_target == "turn left 90°"
    assert (
        ans.summary == f"The left arm stays idle; the right arm stays idle; the base moves (turn left 90°) {NOT_VISUAL}"
    )
    assert kinematic_answer(replace(moving, base_moving=False)).nav_target is None


def test_torso_motion_is_in_the_summary() -> None:
    assert kinematic_answer(_ev(torso_moving=True)).summary.endswith(f"; the torso moves {NOT_VISUAL}")


def test_kinematic_answer_is_pure() -> None:
    ev = _ev(_arm(events=(_close("left", 1.0),)), previous=_previous())
    assert kinematic_answer(ev) == kinematic_answer(ev)
    assert ev.previous == _previous()


# ------------------------------------------------------------------ the thresholds come from the config
def test_the_default_thresholds() -> None:
    assert KinematicReasonerConfig() == KinematicReasonerConfig(
        motion_evidence_m=0.02, same_object_window_s=1.0, rigid_tolerance_m=0.02, rigid_min_move_m=0.05
    )
    assert EvidenceConfig().gripper_closed_below == 0.5
    assert ReasonConfig().kinematic == KinematicReasonerConfig() and ReasonConfig().evidence == EvidenceConfig()


def test_every_rule_reads_its_threshold_from_the_config() -> None:
    reach = _ev(_arm(moving=True, toward_next_close_m=0.05))
    assert kinematic_answer(reach).left.verb == "approach"
    assert kinematic_answer(reach, config=KinematicReasonerConfig(motion_evidence_m=0.05)).left.verb == "move"
    both_close = _ev(_arm(events=(_close("left", 1.0),)), _arm(events=(_close("right", 1.8),)))
    assert kinematic_answer(both_close).holding.same_object is True
    narrow = KinematicReasonerConfig(same_object_window_s=0.5)
    assert kinematic_answer(both_close, config=narrow).holding.same_object is False
    both = _arm(holding_before=True, closed_at_start=True, closed_at_end=True, moving=True)
    ev = _ev(both, both)
    lift: dict[str, float | str] = {"dx_m": 0.0, "dy_m": 0.0, "dz_m": 0.1}
    lifted = replace(ev, phase=replace(ev.phase, motion={"left": lift, "right": {**lift, "dx_m": 0.03}}))
    assert kinematic_answer(lifted).holding.same_object is False  # 3 cm apart > 2 cm
    loose = KinematicReasonerConfig(rigid_tolerance_m=0.04)
    assert kinematic_answer(lifted, config=loose).holding.same_object is True
    assert kinematic_answer(lifted, config=replace(loose, rigid_min_move_m=0.2)).holding.same_object is False
    backend = KinematicBackend(config=KinematicReasonerConfig(motion_evidence_m=0.05))
    episode = Episode.build(episode_id="e", fps=15.0, n_frames=60, left_ee=np.zeros((60, 3)))
    reply = backend.complete(build_request(episode, reach, images=[], image_times_s=[]))
    assert parse_answer(reply.text, ()).left.verb == "move"


@pytest.mark.parametrize(
    "bad",
    [
        {"motion_evidence_m": -0.01},
        {"same_object_window_s": float("nan")},
        {"rigid_tolerance_m": "2 cm"},
        {"rigid_min_move_m": -1.0},
    ],
)
def test_kinematic_config_rejects_bad_thresholds(bad: dict[str, object]) -> None:
    name = next(iter(bad))
    with pytest.raises(ConfigError, match=f"KinematicReasonerConfig.{name} must be a number >= 0"):
        KinematicReasonerConfig(**bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", [0.0, -0.5, 1.5, float("nan")])
def test_evidence_config_rejects_a_closed_threshold_outside_the_gripper_range(bad: float) -> None:
    with pytest.raises(ConfigError, match="gripper_closed_below must be in \\(0, 1\\]"):
        EvidenceConfig(gripper_closed_below=bad)


def test_reason_config_checks_its_nested_configs() -> None:
    with pytest.raises(ConfigError, match=r"ReasonConfig\.kinematic must be a KinematicReasonerConfig"):
        ReasonConfig(kinematic=EvidenceConfig())  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"ReasonConfig\.evidence must be a EvidenceConfig"):
        ReasonConfig(evidence={"gripper_closed_below": 0.5})  # type: ignore[arg-type]


# ------------------------------------------------------------------ the backend
def test_backend_answers_from_the_request_evidence() -> None:
    backend: Backend = KinematicBackend()
    assert (backend.name, backend.model, backend.visual) == ("kinematic", "kinematic-v1", False)
    assert backend.generation_params() == {}
    episode = Episode.build(episode_id="e", fps=15.0, n_frames=60, left_ee=np.zeros((60, 3)), objects=("cup",))
    ev = _ev(_arm(events=(_close("left", 1.0),)))
    request = build_request(episode, ev, images=[], image_times_s=[])
    reply = backend.complete(request, feedback="ignored")
    assert (reply.model, reply.structured) == ("kinematic-v1", "kinematic")
    assert parse_answer(reply.text, request.inventory) == kinematic_answer(ev)


# ------------------------------------------------------------------ build_evidence on a hand-built episode
def _reach_episode(right_gripper: float = 1.0) -> Episode:
    """Left hand: still 2 s, reaches 0.3 m along x in 2 s, still 1 s (gripper closes at 4.5 s), carries it back
    0.3 m in 2 s, opens at 9 s, then withdraws 0.2 m along z in 1.5 s. Right arm still throughout, its
    gripper command constant at ``right_gripper``. 15 Hz."""
    fps = 15.0
    t = np.arange(int(13 * fps)) / fps

    def ramp(t0: float, t1: float) -> np.ndarray:
        u = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
        return np.asarray(u * u * u * (10 - 15 * u + 6 * u * u))

    left = np.zeros((t.shape[0], 3))
    left[:, 0] = 0.3 * ramp(2.0, 4.0) - 0.3 * ramp(5.5, 7.5)
    left[:, 2] = 0.2 * ramp(9.5, 11.0)
    grip = 1.0 - ramp(4.5, 4.9) + ramp(9.0, 9.4)
    return Episode.build(
        episode_id="reach",
        fps=fps,
        timestamps=t,
        left_ee=left,
        right_ee=np.zeros((t.shape[0], 3)),
        left_gripper=grip,
        right_gripper=np.full(t.shape[0], right_gripper),
        task="take the cup",
        objects=("cup",),
    )


def test_build_evidence_fills_every_field_from_the_signals() -> None:
    episode = _reach_episode()
    seg = segment_episode(episode)
    evidence = build_evidence(episode, seg)
    assert [e.phase for e in evidence] == list(seg.phases)
    assert all(e.task == "take the cup" and e.inventory == ("cup",) and e.previous is None for e in evidence)
    reach = next(e for e in evidence if e.phase.start_s <= 3.0 < e.phase.end_s)
    carry = next(e for e in evidence if e.phase.start_s <= 6.5 < e.phase.end_s)
    back = next(e for e in evidence if e.phase.start_s <= 10.2 < e.phase.end_s)
    assert reach.arms["left"].moving and not reach.arms["right"].moving
    assert reach.arms["left"].toward_next_close_m is not None and reach.arms["left"].toward_next_close_m > 0.2
    assert reach.arms["left"].away_from_last_open_m is None  # no open before it
    assert reach.arms["left"].closed_at_start is False
    assert carry.arms["left"].holding_before or any(e.kind == "close" for e in carry.arms["left"].events)
    assert carry.arms["left"].closed_at_end is True
    assert back.arms["left"].away_from_last_open_m is not None and back.arms["left"].away_from_last_open_m > 0.1
    assert back.arms["left"].toward_next_close_m is None  # it never closes again
    assert back.arms["left"].holding_before is False or back.arms["left"].events
    for e in evidence:
        p = e.phase
        left = e.arms["left"]
        assert left.events == tuple(x for x in p.events if x.arm == "left")
        assert left.displacement_m == pytest.approx(
            float(
                np.linalg.norm(seg.arms["left"].smoothed[p.end_frame - 1] - seg.arms["left"].smoothed[p.start_frame])
            ),
            abs=1e-4,
        )
        assert left.closed_at_start == bool(episode.left_gripper[p.start_frame] < 0.5)  # type: ignore[index]
        assert e.arms["right"].toward_next_close_m is None and e.arms["right"].away_from_last_open_m is None
        assert e.base_moving is False and e.base_direction is None and e.torso_moving is False
    answers = [kinematic_answer(e) for e in evidence]
    events = [(a.left.event, a.left.verb) for a in answers if a.left.event in ("ACQUIRE", "RELEASE")]
    assert events == [("ACQUIRE", "grasp"), ("RELEASE", "release")]


def test_the_closed_threshold_comes_from_the_evidence_config() -> None:
    episode = _reach_episode(right_gripper=0.3)  # the right gripper rests a third open
    seg = segment_episode(episode)
    default = build_evidence(episode, seg)
    assert default == build_evidence(episode, seg, config=EvidenceConfig(gripper_closed_below=0.5))
    assert {(e.arms["right"].closed_at_start, e.arms["right"].closed_at_end) for e in default} == {(True, True)}
    tight = build_evidence(episode, seg, config=EvidenceConfig(gripper_closed_below=0.25))
    assert {(e.arms["right"].closed_at_start, e.arms["right"].closed_at_end) for e in tight} == {(False, False)}
    # the left arm's gripper is fully open or closed at every phase edge: the threshold does not move it
    assert [e.arms["left"] for e in tight] == [e.arms["left"] for e in default]


def test_build_evidence_rejects_a_foreign_segmentation() -> None:
    a = generate("pick_place", seed=0, fps=15.0).episode
    b = _reach_episode()
    with pytest.raises(EpisodeError, match="segmentation"):
        build_evidence(a, segment_episode(b))


def test_base_evidence_comes_from_the_phase_labels() -> None:
    episode = generate("navigate_then_pick", seed=0, fps=15.0).episode
    for ev in build_evidence(episode, segment_episode(episode)):
        base = ev.phase.motion["base"]
        assert ev.base_moving == (ev.phase.base_label == "NAV")
        assert ev.base_direction == (base["direction"] if ev.base_moving else None)
        assert ev.base_displacement == (base["forward_m"], base["lateral_m"], base["yaw_rad"])
        assert ev.torso_moving == (ev.phase.torso_label == "TORSO")


# ------------------------------------------------------------------ the key check: the whole benchmark suite
def _truth_holds(truth: GroundTruth, arm: str, frame: int) -> bool:
    """Whether ``arm`` really holds an object at ``frame``, from the label rows and the scripted events.

    Holding means: the label is ``hold``; or ``grasp`` after the row's close event; or ``release``
    before the row's open event (the gripper is closed on the object in all three).
    """
    t = frame / truth.fps
    row = next(r for r in truth.labels[arm] if r.start_s - 1e-9 <= t < r.end_s)
    kinds = {e.kind for e in truth.events if e.arm == arm and row.start_s - 1e-9 <= e.t_s and e.frame <= frame}
    if row.label == "hold":
        return True
    if row.label == "grasp":
        return "close" in kinds
    if row.label == "release":
        return "open" not in kinds
    return False


def _truth_shared(truth: GroundTruth, frame: int) -> bool:
    """Whether both hands really hold one object at ``frame`` (both hold, with the same target)."""
    t = frame / truth.fps
    targets = [
        next(r for r in truth.labels[arm] if r.start_s - 1e-9 <= t < r.end_s).target
        if _truth_holds(truth, arm, frame)
        else None
        for arm in ARMS
    ]
    return targets[0] is not None and targets[0] == targets[1]


def _truth_event(truth: GroundTruth, arm: str, start: int, end: int) -> str | None:
    """``ACQUIRE``/``RELEASE`` from the last true event of ``arm`` in ``[start, end)``, or None."""
    inside = [e for e in truth.events if e.arm == arm and start <= e.frame < end]
    if not inside:
        return None
    return "ACQUIRE" if inside[-1].kind == "close" else "RELEASE"


@pytest.mark.slow
def test_kinematic_answers_agree_with_ground_truth_on_every_phase_of_the_suite() -> None:
    suite = benchmark_suite()  # every scenario, seeds 0-2, 15 and 30 Hz
    tally: Counter[str] = Counter()
    disagreements: list[str] = []
    for scenario, seed, fps in suite:
        sample = generate(scenario, seed=seed, fps=fps)
        episode, truth = sample.episode, sample.truth
        previous: PhaseAnswer | None = None
        for ev in build_evidence(episode, segment_episode(episode)):
            answer = kinematic_answer(replace(ev, previous=previous))
            previous = answer
            p = ev.phase
            assert answer.summary.endswith(NOT_VISUAL)
            assert parse_answer(answer.model_dump_json(), episode.objects) == answer
            assert set(answer.objects()) <= {None, UNNAMED_OBJECT}  # never an invented name
            shared = _truth_shared(truth, p.end_frame - 1)
            tally[f"shared {shared} said {answer.holding.same_object}"] += 1
            for arm in ARMS:
                got: ArmAnswer = getattr(answer, arm)
                expected_event = _truth_event(truth, arm, p.start_frame, p.end_frame)
                event_ok = got.event == expected_event if expected_event else got.event in ("OTHERS", "STABLE")
                holds = _truth_holds(truth, arm, p.end_frame - 1)
                possession_ok = (getattr(answer.holding, arm) is not None) == holds
                tally["arm-phases"] += 1
                tally[expected_event or "no event"] += 1
                tally["holding" if holds else "empty"] += 1
                if not (event_ok and possession_ok):
                    disagreements.append(
                        f"{episode.episode_id} phase {p.index} [{p.start_s:.2f}, {p.end_s:.2f}) {arm}: "
                        f"event {got.event} vs {expected_event}, holding {getattr(answer.holding, arm)} vs {holds}"
                    )
    assert not disagreements, f"{len(disagreements)} of {tally['arm-phases']} arm-phases disagree:\n" + "\n".join(
        disagreements[:20]
    )
    assert len(suite) == 66 and tally["arm-phases"] > 1500
    assert tally["ACQUIRE"] > 100 and tally["RELEASE"] > 100 and tally["holding"] > 300
    # same_object is a heuristic (bimanual grasps and lifts; handovers are not recognised): loose bounds
    hits, misses = tally["shared True said True"], tally["shared True said False"]
    false_alarms = tally["shared False said True"]
    assert hits >= 0.85 * (hits + misses), tally
    assert false_alarms <= 0.05 * (hits + false_alarms), tally


def test_the_label_pipeline_passes_the_reasoner_thresholds_on() -> None:
    from phaselabel import LabelConfig, label

    episode = generate("pick_place", seed=0, fps=15.0).episode

    def verbs(config: LabelConfig) -> set[str]:
        answers = [p.answer for p in label(episode, config=config).reasoning.phases]
        return {a.left.verb for a in answers} | {a.right.verb for a in answers}

    assert "retract" in verbs(LabelConfig())
    blunt = LabelConfig(reason=ReasonConfig(kinematic=KinematicReasonerConfig(motion_evidence_m=10.0)))
    assert not {"approach", "retract"} & verbs(blunt)  # no hand moves 10 m toward a grasp


# ------------------------------------------------------------------ the possession track decides what is held
def _role(kind: str, role: str, arm: str, t_s: float, evidence: str | None = None) -> GripperEvent:
    return GripperEvent(arm=arm, kind=kind, frame=round(t_s * 15), t_s=t_s, role=role, evidence=evidence)  # type: ignore[arg-type]


def test_a_pre_grasp_opening_is_part_of_the_approach_never_a_release() -> None:
    still = kinematic_answer(_ev(_arm(events=(_role("open", "pre_grasp", "left", 1.0),))))
    assert _arm_tuple(still.left) == ("OTHERS", "approach", False, None)
    assert still.holding.left is None
    assert still.summary == f"The left arm opens before grasping; the right arm stays idle {NOT_VISUAL}"
    then_grasp = _arm(
        events=(_role("open", "pre_grasp", "left", 1.0), _role("close", "grasp", "left", 3.0, "blocked")),
        moving=True,
    )
    ans = kinematic_answer(_ev(then_grasp))
    assert _arm_tuple(ans.left) == ("ACQUIRE", "grasp", True, UNNAMED_OBJECT)
    assert ans.holding.left == UNNAMED_OBJECT
    assert ans.summary.startswith("The left arm opens before grasping and then grasps an object; ")


def test_a_missed_grasp_grasps_nothing() -> None:
    missed = _arm(events=(_role("close", "missed_grasp", "left", 2.0, "unblocked"),), moving=True)
    ans = kinematic_answer(_ev(missed, previous=_previous(left="cup")))
    assert _arm_tuple(ans.left) == ("OTHERS", "grasp", False, None)
    assert ans.holding.left is None
    assert ans.summary == f"The left arm closes on nothing (a missed grasp); the right arm stays idle {NOT_VISUAL}"


def test_a_hand_relaxing_is_idle_and_holds_nothing() -> None:
    relax = _arm(events=(_role("close", "relax", "right", 3.0, "unblocked"),), closed_at_end=True)
    ans = kinematic_answer(_ev(right=relax))
    assert _arm_tuple(ans.right) == ("STABLE", "idle", False, None)
    assert ans.holding.right is None
    assert ans.summary == f"The left arm stays idle; the right arm relaxes (closes on nothing) {NOT_VISUAL}"
    after_release = _arm(
        events=(_role("open", "release", "right", 1.0), _role("close", "relax", "right", 3.0, "unblocked")),
        holding_before=True,
    )
    released = kinematic_answer(_ev(right=after_release, previous=_previous(right="box")))
    assert _arm_tuple(released.right) == ("RELEASE", "release", True, "box")
    assert released.holding.right is None
    assert "the right arm releases and then relaxes (closes on nothing) " in released.summary


def test_a_regrasp_keeps_the_held_object() -> None:
    events = (_role("open", "regrasp", "left", 1.0), _role("close", "regrasp", "left", 1.6, "blocked"))
    still = kinematic_answer(_ev(_arm(events=events, holding_before=True), previous=_previous(left="cup")))
    assert _arm_tuple(still.left) == ("STABLE", "hold", True, "cup")
    assert still.holding.left == "cup"
    assert still.summary.startswith("The left arm regrasps and then regrasps; ")
    moving = _arm(events=events, holding_before=True, moving=True)
    carry = kinematic_answer(_ev(moving, previous=_previous(left="cup")))
    assert _arm_tuple(carry.left) == ("OTHERS", "carry", True, "cup")


def test_build_evidence_reads_holding_from_the_possession_track() -> None:
    episode = hand_pick_episode()
    seg = segment_episode(episode)
    track = seg.possession["left"]
    assert [(e.role, round(e.t_s, 2)) for e in track.events] == [
        ("pre_grasp", 1.27),
        ("grasp", 3.07),
        ("release", 6.53),
        ("relax", 11.53),
    ]
    (hold,) = track.holds
    evidence = build_evidence(episode, seg)
    for e in evidence:
        left = e.arms["left"]
        p = e.phase
        assert left.holding_before == (hold.start_frame < p.start_frame <= hold.end_frame)
        assert left.hold_evidence == ("blocked" if left.holding_before else None)
        if left.holding_before:
            assert (
                left.possession[0]
                == f"holds something since {hold.start_s:.2f} s (the measured closure stopped short of the command)"
            )
        # the relax is no attempt to grasp: moving toward it is not an approach
        if p.start_frame > hold.end_frame:
            assert left.toward_next_close_m is None
    sentences = [s for e in evidence for s in e.arms["left"].possession if not s.startswith("holds")]
    assert sentences == [
        "1.27 s: the hand opens before grasping, with nothing held (part of the approach)",
        "3.07 s: closes on an object (the measured closure stopped short of the command)",
        "6.53 s: opens and lets go of what it held",
        "11.53 s: the hand relaxes, closing on nothing with no approach before it"
        " (the measured closure reached the command)",
    ]
    letting_go = next(e for e in evidence if e.phase.start_frame < hold.end_frame < e.phase.end_frame)
    assert possession_text(letting_go.arms["left"]) == (
        "holds something since 3.07 s (the measured closure stopped short of the command); "
        "6.53 s: opens and lets go of what it held"
    )
    answers = [kinematic_answer(e) for e in evidence]
    assert [(a.left.event, a.left.verb) for a in answers if a.left.event in ("ACQUIRE", "RELEASE")] == [
        ("ACQUIRE", "grasp"),
        ("RELEASE", "release"),
    ]
    assert all(
        a.holding.left is None for e, a in zip(evidence, answers, strict=True) if e.phase.end_frame > hold.end_frame
    )


def test_build_evidence_with_the_command_only_says_so() -> None:
    episode = hand_pick_episode(with_state=False)
    evidence = build_evidence(episode, segment_episode(episode))
    sentences = [s for e in evidence for s in e.arms["left"].possession]
    assert "3.07 s: closes on an object (only the command is recorded)" in sentences
    assert any(s.startswith("holds something since 3.07 s (only the command is recorded)") for s in sentences)


def _truth_possession_event(truth: GroundTruth, arm: str, start: int, end: int) -> str | None:
    """The event of the last true act of ``arm`` in ``[start, end)``: grasp, release or missed grasp."""
    acts = {"grasp": "ACQUIRE", "release": "RELEASE", "missed_grasp": "OTHERS"}
    inside = [e for e in truth.events if e.arm == arm and start <= e.frame < end and e.role in acts]
    return acts[inside[-1].role] if inside else None


@pytest.mark.slow
@pytest.mark.parametrize("hand", ["gripper", "inspire", "dex3"])
def test_kinematic_answers_follow_possession_on_hands_and_possession_scenarios(hand: str) -> None:
    """Pre-grasp openings, missed grasps, regrasps and relaxing hands: the event and what is held at each phase
    end agree with the generator's roles and possession intervals (a gripper's state normalised by its 100 mm)."""
    models = {"gripper": None, "inspire": INSPIRE_HAND, "dex3": DEX3_LEFT_HAND}
    tally: Counter[str] = Counter()
    disagreements: list[str] = []
    for scenario in (*POSSESSION_SCENARIOS, "pick_place", "handover", "kitchen"):
        for seed, fps in ((0, 15.0), (1, 30.0), (2, 15.0)):
            sample = generate(scenario, seed=seed, fps=fps, hand=models[hand])
            episode, truth = sample.episode, sample.truth
            if hand == "gripper":
                left, right = episode.left_gripper_state, episode.right_gripper_state
                assert left is not None and right is not None
                episode = replace(episode, left_gripper_state=left / 100.0, right_gripper_state=right / 100.0)
            previous: PhaseAnswer | None = None
            for ev in build_evidence(episode, segment_episode(episode)):
                answer = kinematic_answer(replace(ev, previous=previous))
                previous = answer
                p = ev.phase
                for arm in ARMS:
                    got: ArmAnswer = getattr(answer, arm)
                    expected = _truth_possession_event(truth, arm, p.start_frame, p.end_frame)
                    event_ok = got.event == expected if expected else got.event in ("OTHERS", "STABLE")
                    last = p.end_frame - 1
                    holds = any(h.start_frame <= last < h.end_frame for h in truth.possession[arm])
                    tally[expected or "no act"] += 1
                    if not (event_ok and (getattr(answer.holding, arm) is not None) == holds):
                        disagreements.append(f"{episode.episode_id} phase {p.index} {arm}: {got.event} vs {expected}")
    assert not disagreements, "\n".join(disagreements[:20])
    assert tally["ACQUIRE"] >= 20 and tally["RELEASE"] >= 20 and tally["OTHERS"] >= 3
