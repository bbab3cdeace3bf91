"""The prompts (design §3): the robot as recorded, the phase facts, the previous answer, the pictures."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import replace
from functools import lru_cache
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from phaselabel.datasets.synthetic import generate
from phaselabel.episode import Episode
from phaselabel.reason.backends.kinematic import kinematic_answer
from phaselabel.reason.evidence import ArmEvidence, PhaseEvidence, build_evidence
from phaselabel.reason.images import CAMERAS
from phaselabel.reason.prompt import (
    FIRST_PHASE,
    FULL_ROBOT,
    PromptError,
    Robot,
    base_motion_text,
    build_request,
    event_line,
    images_text,
    previous_text,
    robot_text,
    stable_instruction,
    system_prompt,
)
from phaselabel.reason.schema import Holding, PhaseAnswer, answer_json_schema
from phaselabel.segment.gripper import GripperEvent
from phaselabel.segment.pipeline import Phase, segment_episode

NO_CLAIM = "Do not report a grasp or a release that the pictures do not show"
STABLE_INSTRUCTION = stable_instruction(FULL_ROBOT)


class _Camera:
    """A camera stand-in: the prompt only asks which cameras an episode has."""

    def frames_at(self, times_s: Sequence[float]) -> list[NDArray[np.uint8]]:
        return [np.zeros((48, 64, 3), np.uint8) for _ in times_s]


def _cameras(*names: str) -> dict[str, Any]:
    return {name: _Camera() for name in names}


THREE_CAMERAS = _cameras("head", "left_wrist", "right_wrist")


@lru_cache(maxsize=1)
def _kitchen() -> tuple[Episode, tuple[PhaseEvidence, ...]]:
    """The kitchen scenario (navigation, torso, handover, bimanual carry) with previous answers filled in.

    Given three cameras, it is the Galaxea-like full robot: base, torso, two grippers, three views.
    """
    episode = replace(generate("kitchen", seed=0, fps=15.0).episode, cameras=THREE_CAMERAS)
    chained: list[PhaseEvidence] = []
    previous: PhaseAnswer | None = None
    for ev in build_evidence(episode, segment_episode(episode)):
        ev = replace(ev, previous=previous)
        chained.append(ev)
        previous = kinematic_answer(ev)
    return episode, tuple(chained)


def _request_text(episode: Episode, ev: PhaseEvidence) -> str:
    times = [ev.phase.start_s, ev.phase.end_s - 1.0 / episode.fps]
    return build_request(episode, ev, images=[b"a", b"b"], image_times_s=times).prompt


def _phase(**changes: object) -> Phase:
    fields: dict[str, object] = {
        "index": 3,
        "start_frame": 150,
        "end_frame": 195,
        "start_s": 10.0,
        "end_s": 13.0,
        "label": "LEFT",
        "arm_state": "LEFT",
        "base_label": "STABLE",
        "torso_label": "STABLE",
        "context": (),
        "events": (),
    }
    fields.update(changes)
    return Phase(**fields)  # type: ignore[arg-type]


def _evidence(phase: Phase, **changes: object) -> PhaseEvidence:
    still = ArmEvidence(present=True, moving=False, closed_at_start=False, closed_at_end=False)
    fields: dict[str, object] = {
        "phase": phase,
        "task": "tidy the table",
        "inventory": ("cup", "box"),
        "arms": {"left": still, "right": still},
        "base_moving": False,
    }
    fields.update(changes)
    return PhaseEvidence(**fields)  # type: ignore[arg-type]


T = 300


def _episode(objects: tuple[str, ...] = ("cup", "box"), task: str = "tidy the table") -> Episode:
    """A hand-built full robot: two arms with grippers, a base, a torso and three cameras."""
    return Episode.build(
        episode_id="hand-built",
        fps=15.0,
        n_frames=T,
        left_ee=np.zeros((T, 3)),
        right_ee=np.zeros((T, 3)),
        left_gripper=np.ones(T),
        right_gripper=np.ones(T),
        base_velocity=np.zeros((T, 3)),
        torso=np.zeros((T, 4)),
        cameras=THREE_CAMERAS,
        task=task,
        objects=objects,
    )


def _humanoid() -> Episode:
    """A G1-like humanoid: two arms with dexterous hands, no base, no torso, one head camera."""
    return Episode.build(
        episode_id="g1",
        fps=30.0,
        n_frames=T,
        left_arm_q=np.zeros((T, 7)),
        right_arm_q=np.zeros((T, 7)),
        left_gripper=np.ones(T),
        right_gripper=np.ones(T),
        left_effector="hand",
        right_effector="hand",
        cameras=_cameras("head"),
        task="put the apple in the bowl",
        objects=("apple", "bowl"),
    )


def _one_arm() -> Episode:
    """An SO-101-like robot: one (right) arm with a gripper, a head and a right wrist camera."""
    return Episode.build(
        episode_id="so101",
        fps=30.0,
        n_frames=T,
        right_arm_q=np.zeros((T, 6)),
        right_gripper=np.ones(T),
        cameras=_cameras("right_wrist", "head"),
        task="pick up the cube",
        objects=("cube",),
    )


# ------------------------------------------------------------------ system prompt
FULL_SYSTEM_PROMPT = """\
You label recorded robot demonstrations. The robot has a mobile base, a torso and two arms, each arm ending in a \
gripper. A recording has already been cut into phases by its motion signals; you describe one phase at a time, in \
order, and the description of the phase before is given to you.

For each phase you receive the facts the motion signals give (which parts move, when a gripper closes or opens, how \
far the base travels) and a few camera pictures taken during the phase. Each picture puts three views side by side: \
the left wrist camera, the head camera and the right wrist camera, with the time printed on it.

Your job is to say what each arm does and with which object, and what each hand is holding when the phase ends.

Rules:
- Object names must be copied exactly from the object list of the request. When the object is not on the list, or \
you cannot tell which one it is, use null.
- Only report a grasp (event ACQUIRE) or a release (event RELEASE) when the pictures show the gripper taking or \
letting go of the object. A gripper that closes on nothing is not a grasp. When the pictures are unclear, describe \
the motion (reach, lift, move, withdraw) instead.
- Use event STABLE for an arm that keeps doing what it did before (holding still, resting), and OTHERS for any other \
motion.
- contact is true only while the gripper touches an object.
- holding names what each gripper holds at the end of the phase; same_object is true only when both grippers hold \
one and the same physical object.
- nav_target says where the base goes, or null when the base does not move.
- summary is a single sentence about what happens in the phase.

Reply with one JSON object that follows the given schema and nothing else."""


def test_the_full_robot_system_prompt_is_exact() -> None:
    """The Galaxea-like robot (base, torso, two grippers, three cameras) is told what it always was."""
    assert Robot.of(_episode()) == FULL_ROBOT == Robot.of(_kitchen()[0])
    assert FULL_ROBOT == Robot(
        arms=("left", "right"),
        closure=("left", "right"),
        base=True,
        torso=True,
        views=("left_wrist", "head", "right_wrist"),
    )
    assert system_prompt(FULL_ROBOT) == FULL_SYSTEM_PROMPT
    assert robot_text(FULL_ROBOT) == "The robot has a mobile base, a torso and two arms, each arm ending in a gripper."


def test_a_humanoid_with_hands_and_a_head_camera_is_described_as_it_is() -> None:
    robot = Robot.of(_humanoid())
    assert robot == Robot(
        arms=("left", "right"), left_effector="hand", right_effector="hand", closure=("left", "right"), views=("head",)
    )
    text = system_prompt(robot)
    assert text.startswith(
        "You label recorded robot demonstrations. The robot has two arms, each arm ending in a dexterous hand. "
        "It has no mobile base (it stays in one place), and no torso motion is recorded. A recording has already "
        "been cut into phases"
    )
    assert (
        "the facts the motion signals give (which parts move, when a hand closes or opens) and a few camera "
        "pictures taken during the phase. Each picture is the view of the head camera, with the time printed on it.\n"
    ) in text
    assert "what each arm does and with which object, and what each hand is holding when the phase ends." in text
    assert "when the pictures show the hand taking or letting go of the object. A hand that closes on nothing" in text
    assert "- contact is true only while the hand touches an object.\n" in text
    assert "same_object is true only when both hands hold one and the same physical object.\n" in text
    assert "- Where the answer schema says gripper, it means the hand.\n" in text
    assert "- nav_target is always null: this robot has no mobile base.\n" in text
    assert "gripper" not in text.replace("schema says gripper", "")
    assert "base travels" not in text and "base goes" not in text and "wrist" not in text
    assert text.count("base") == 2  # "no mobile base", twice: nothing about driving


def test_a_one_armed_robot_with_two_cameras_is_described_as_it_is() -> None:
    robot = Robot.of(_one_arm())
    assert robot == Robot(arms=("right",), closure=("right",), views=("head", "right_wrist"))
    text = system_prompt(robot)
    assert text.startswith(
        "You label recorded robot demonstrations. The robot has a single arm, the right one, ending in a gripper. "
        "It has no mobile base (it stays in one place), and no torso motion is recorded. A recording"
    )
    assert (
        "(which parts move, when a gripper closes or opens) and a few camera pictures taken during the phase. "
        "Each picture puts two views side by side: the head camera and the right wrist camera, with the time "
        "printed on it.\n"
    ) in text
    assert (
        "Your job is to say what the arm does and with which object, and what it is holding when the phase ends."
        in text
    )
    assert (
        '- This robot has no left arm: answer left with verb "idle", object null, contact false and event STABLE, '
        "and set holding.left to null and same_object to false.\n- nav_target is always null"
    ) in text
    assert "left wrist" not in text and "hand" not in text.replace("each hand", "")


def test_mixed_effectors_and_missing_closure_signals_are_named() -> None:
    robot = Robot(arms=("left", "right"), right_effector="hand", closure=("left",), base=True, torso=True, views=())
    assert robot_text(robot) == (
        "The robot has a mobile base, a torso and two arms, the left ending in a gripper and the right in a dexterous "
        "hand. No closure signal is recorded for the right hand: its opening and closing show only in the pictures."
    )
    text = system_prompt(robot)
    assert "(which parts move, when a gripper or hand closes or opens, how far the base travels)" in text
    assert "- Where the answer schema says gripper, it means the hand of the right arm.\n" in text
    assert "The recording has no camera: each picture is a placeholder with the time printed on it." in text
    silent = Robot(arms=("left", "right"), views=("head",))
    assert robot_text(silent) == (
        "The robot has two arms, each arm ending in a gripper. It has no mobile base (it stays in one place), and "
        "no torso motion is recorded. No closure signal is recorded for the left gripper and the right gripper: "
        "their opening and closing show only in the pictures."
    )
    assert "(which parts move) and a few camera pictures" in system_prompt(silent)
    assert robot_text(Robot(arms=("left", "right"), closure=("left", "right"), base=True, views=("head",))) == (
        "The robot has a mobile base and two arms, each arm ending in a gripper. No torso motion is recorded."
    )
    no_base = Robot(arms=("left",), closure=("left",), torso=True, views=("head",))
    assert robot_text(no_base) == (
        "The robot has a torso and a single arm, the left one, ending in a gripper. "
        "It has no mobile base (it stays in one place)."
    )


# ------------------------------------------------------------------ every element, on a synthetic episode
def test_every_required_element_is_in_the_prompt_of_chosen_phases() -> None:
    episode, evidence = _kitchen()
    chosen = {
        "first": evidence[0],
        "stable": next(e for e in evidence[1:] if e.phase.label == "STABLE"),
        "nav": next(e for e in evidence if e.base_moving),
        "event": next(e for e in evidence if e.phase.events),
        "torso": next(e for e in evidence if e.phase.torso_label == "TORSO"),
        "arm": next(e for e in evidence if e.phase.label in ("LEFT", "RIGHT", "BOTH")),
    }
    for name, ev in chosen.items():
        text = _request_text(episode, ev)
        p = ev.phase
        assert f"Task of the demonstration: {episode.task}\n" in text, name
        assert "Object list: cup, box, plate, counter, shelf, table\n" in text, name
        assert "must be one of these names, written exactly as listed, or null" in text, name
        assert f"from {p.start_s:.2f} s to {p.end_s:.2f} s ({p.end_s - p.start_s:.2f} s)" in text, name
        labels = (
            f"Motion labels: arm {p.arm_state}, base {p.base_label}, torso {p.torso_label} (primary label {p.label})"
        )
        assert labels in text, name
        assert f"Other activity during the phase: {', '.join(p.context) or 'none'}\n" in text, name
        for event in p.events:
            verb = "closes" if event.kind == "close" else "opens"
            assert f"- {event.t_s:.2f} s: {event.arm} gripper {verb}\n" in text, name
        if not p.events:
            assert "Gripper events in this phase:\n- none\n" in text, name
        if ev.base_moving:
            assert f"Base motion: direction {ev.base_direction.replace('_', ' ')}, forward " in text, name  # type: ignore[union-attr]
        else:
            assert "Base motion: the base does not move\n" in text, name
        assert NO_CLAIM in text, name
        assert "(left wrist | head | right wrist)" in text, name
        t0, t1 = p.start_s, p.end_s - 1.0 / episode.fps
        assert f"picture 1 at {t0:.2f} s, picture 2 at {t1:.2f} s." in text, name
        assert "-0.00" not in text and "-0.0°" not in text, name
    assert f"Answer for the previous phase: {FIRST_PHASE}\n" in _request_text(episode, chosen["first"])


def test_the_stable_instruction_appears_exactly_in_stable_phases() -> None:
    episode, evidence = _kitchen()
    labels = {e.phase.label for e in evidence}
    assert {"STABLE", "NAV", "TORSO"} <= labels and labels & {"LEFT", "RIGHT", "BOTH"}
    for ev in evidence:
        assert (STABLE_INSTRUCTION in _request_text(episode, ev)) == (ev.phase.label == "STABLE")


def test_the_previous_answer_is_embedded_as_compact_sorted_json() -> None:
    episode, evidence = _kitchen()
    ev = next(e for e in evidence if e.previous is not None and e.previous.holding.left is not None)
    assert ev.previous is not None
    text = _request_text(episode, ev)
    line = next(x for x in text.splitlines() if x.startswith("Answer for the previous phase: "))
    embedded = line.removeprefix("Answer for the previous phase: ")
    assert json.loads(embedded) == ev.previous.model_dump(mode="json")
    assert embedded == json.dumps(ev.previous.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    assert embedded.startswith('{"holding":{"left":')


def test_request_fields() -> None:
    episode, evidence = _kitchen()
    ev = evidence[5]
    req = build_request(episode, ev, images=[b"one", b"two", b"three"], image_times_s=[1, 2.5, 4], repeat=2)
    assert req.system == system_prompt(FULL_ROBOT) == FULL_SYSTEM_PROMPT
    assert req.inventory == episode.objects
    assert req.schema == answer_json_schema(episode.objects)
    assert req.images == (b"one", b"two", b"three") and req.image_times_s == (1.0, 2.5, 4.0)
    assert (req.episode_id, req.episode_index, req.phase_index, req.repeat) == (
        episode.episode_id,
        episode.episode_index,
        ev.phase.index,
        2,
    )
    assert req.evidence is ev


def test_prompt_text_is_deterministic_and_free_of_the_phase_index() -> None:
    episode, evidence = _kitchen()
    ev = evidence[7]
    a = build_request(episode, ev, images=[b"x"], image_times_s=[ev.phase.start_s])
    b = build_request(episode, ev, images=[b"x"], image_times_s=[ev.phase.start_s])
    assert a.prompt == b.prompt
    assert a.cache_key("m", "m1", {}) == b.cache_key("m", "m1", {})
    moved = replace(ev, phase=replace(ev.phase, index=ev.phase.index + 40))
    c = build_request(episode, moved, images=[b"x"], image_times_s=[ev.phase.start_s])
    assert c.prompt == a.prompt
    assert a.cache_key("m", "m1", {}) != build_request(
        episode, ev, images=[b"x"], image_times_s=[ev.phase.start_s], repeat=1
    ).cache_key("m", "m1", {})


# ------------------------------------------------------------------ exact renderings, hand-built
def test_event_lines_are_exact() -> None:
    assert event_line(GripperEvent(arm="left", kind="close", frame=187, t_s=12.466667)) == (
        "- 12.47 s: left gripper closes"
    )
    assert event_line(GripperEvent(arm="right", kind="open", frame=30, t_s=1.0)) == "- 1.00 s: right gripper opens"


def test_events_are_listed_in_time_order_in_the_prompt() -> None:
    events = (
        GripperEvent(arm="right", kind="open", frame=180, t_s=12.0),
        GripperEvent(arm="left", kind="close", frame=160, t_s=10.666667),
    )
    text = _request_text(_episode(), _evidence(_phase(events=events)))
    assert (
        "Gripper events in this phase:\n- 10.67 s: left gripper closes\n- 12.00 s: right gripper opens\nArms:" in text
    )


def test_base_motion_is_exact() -> None:
    ev = _evidence(
        _phase(label="NAV", arm_state="STABLE", base_label="NAV"),
        base_moving=True,
        base_direction="turn_left",
        base_displacement=(0.0004, -0.0512, math.pi / 2),
    )
    assert base_motion_text(ev) == "direction turn left, forward +0.00 m, lateral -0.05 m, yaw +90.0°"
    fwd = replace(ev, base_direction="forward", base_displacement=(1.234, 0.0, -0.02))
    assert base_motion_text(fwd) == "direction forward, forward +1.23 m, lateral +0.00 m, yaw -1.1°"
    assert base_motion_text(replace(ev, base_displacement=None)) == "direction turn left"
    assert base_motion_text(replace(ev, base_moving=False)) == "the base does not move"
    text = _request_text(_episode(), ev)
    assert "Base motion: direction turn left, forward +0.00 m, lateral -0.05 m, yaw +90.0°\n" in text
    assert "Motion labels: arm STABLE, base NAV, torso STABLE (primary label NAV)" in text


def test_arm_facts_lines_are_exact() -> None:
    left = ArmEvidence(
        present=True, moving=True, closed_at_start=True, closed_at_end=False, holding_before=True, displacement_m=0.2349
    )
    right = ArmEvidence(present=False, moving=False, closed_at_start=None, closed_at_end=None)
    text = _request_text(_episode(), _evidence(_phase(), arms={"left": left, "right": right}))
    assert (
        "Arms:\n- left: moves by itself, net 0.23 m; gripper closed at start, open at end "
        "(closed since an earlier close event)\n- right: no such arm in this recording\n"
    ) in text


def test_images_text_is_exact() -> None:
    three = CAMERAS
    assert images_text([3.2, 4.7], views=three) == (
        "2 pictures follow, in time order. Each is a triptych of three views side by side "
        "(left wrist | head | right wrist) with its time written on it: picture 1 at 3.20 s, picture 2 at 4.70 s."
    )
    assert images_text([5.0], views=three).startswith("1 picture follows. Each is a triptych")
    assert images_text([3.2, 4.7], views=("head", "right_wrist")) == (
        "2 pictures follow, in time order. Each puts two views side by side (head | right wrist) with its time "
        "written on it: picture 1 at 3.20 s, picture 2 at 4.70 s."
    )
    assert images_text([5.0], views=("head",)) == (
        "1 picture follows. Each is the head view with its time written on it: picture 1 at 5.00 s."
    )
    assert images_text([5.0], views=()) == (
        "1 picture follows. Each is a placeholder (this recording has no camera) with its time written on it: "
        "picture 1 at 5.00 s."
    )
    assert images_text([], views=three).startswith("No pictures are attached")


def test_previous_text() -> None:
    assert previous_text(None) == FIRST_PHASE == "none: this is the first phase"
    answer = kinematic_answer(_evidence(_phase()))
    assert json.loads(previous_text(answer)) == answer.model_dump(mode="json")
    assert " " not in previous_text(
        answer.model_copy(update={"summary": "x", "holding": Holding(left=None, right=None, same_object=False)})
    )


def test_context_and_empty_inventory_and_task() -> None:
    ev = _evidence(_phase(context=("NAV", "TORSO")), inventory=())
    text = _request_text(_episode(objects=(), task=""), ev)
    assert "Other activity during the phase: NAV, TORSO\n" in text
    assert "Object list: (none given)\n" in text and "No object list is given" in text
    assert "Task of the demonstration: (not given)\n" in text


def test_stable_phase_gets_the_instruction_and_others_do_not() -> None:
    stable = _request_text(_episode(), _evidence(_phase(label="STABLE", arm_state="STABLE")))
    moving = _request_text(_episode(), _evidence(_phase()))
    assert STABLE_INSTRUCTION in stable and STABLE_INSTRUCTION not in moving
    assert NO_CLAIM in stable and NO_CLAIM in moving
    assert "\n\n\n" not in stable and "\n\n\n" not in moving


def test_mismatched_images_and_times_are_an_error() -> None:
    ev = _evidence(_phase())
    with pytest.raises(PromptError, match=r"2 image\(s\) but 1 image time\(s\)"):
        build_request(_episode(), ev, images=[b"a", b"b"], image_times_s=[1.0])
    with pytest.raises(PromptError, match="repeat must be >= 0"):
        build_request(_episode(), ev, images=[], image_times_s=[], repeat=-1)


# ------------------------------------------------------------------ the phase prompt of other robots
def _hand_phase_prompt(episode: Episode, *, previous: PhaseAnswer | None, **phase: object) -> str:
    left = ArmEvidence(
        present="left" in episode.arms, moving=True, closed_at_start=False, closed_at_end=True, displacement_m=0.1234
    )
    right = ArmEvidence(present=True, moving=False, closed_at_start=False, closed_at_end=False)
    events: tuple[GripperEvent, ...] = (GripperEvent(arm="right", kind="open", frame=180, t_s=12.0),)
    if "left" in episode.arms:
        events += (GripperEvent(arm="left", kind="close", frame=160, t_s=10.666667),)
    ev = _evidence(_phase(events=events, **phase), arms={"left": left, "right": right}, previous=previous)
    return build_request(episode, ev, images=[b"a", b"b"], image_times_s=[10.0, 12.9]).prompt


def test_a_humanoid_phase_prompt_speaks_of_hands_and_nothing_of_a_base() -> None:
    answer = kinematic_answer(_evidence(_phase()))
    text = _hand_phase_prompt(_humanoid(), previous=answer)
    assert "This phase lasts from 10.00 s to 13.00 s (3.00 s).\nMotion labels: arm LEFT (primary label LEFT).\n" in text
    assert (
        "Hand events in this phase:\n- 10.67 s: left hand closes its fingers\n- 12.00 s: right hand opens its fingers\n"
        "Arms:\n- left: moves by itself, net 0.12 m; hand open at start, closed at end\n"
        "- right: does not move by itself; hand open at start, open at end\n\nAnswer for the previous phase: "
    ) in text
    assert f"Answer for the previous phase: {previous_text(answer)}\n\n" in text  # the previous answer as before
    assert (
        "2 pictures follow, in time order. Each is the head view with its time written on it: "
        "picture 1 at 10.00 s, picture 2 at 12.90 s.\n"
    ) in text
    assert "a hand event alone is not proof that an object was taken or let go.\n" in text
    assert "base" not in text and "torso" not in text and "gripper" not in text and "NAV" not in text
    stable = _hand_phase_prompt(_humanoid(), previous=answer, label="STABLE", arm_state="STABLE")
    assert "unless the pictures show that something changed, such as a hand event listed above" in stable


def test_a_one_armed_phase_prompt_names_the_missing_arm_and_its_two_views() -> None:
    text = _hand_phase_prompt(_one_arm(), previous=None, arm_state="RIGHT", label="RIGHT")
    assert "Motion labels: arm RIGHT (primary label RIGHT).\n" in text
    assert (
        "Gripper events in this phase:\n- 12.00 s: right gripper opens\nArms:\n- left: no such arm in this recording\n"
        "- right: does not move by itself; gripper open at start, open at end\n\n"
        f"Answer for the previous phase: {FIRST_PHASE}\n\n"
        "2 pictures follow, in time order. Each puts two views side by side (head | right wrist) with its time "
        "written on it: picture 1 at 10.00 s, picture 2 at 12.90 s.\n"
    ) in text
    assert "Base motion" not in text and "base" not in text and "torso" not in text


def test_the_full_robot_phase_prompt_keeps_every_part() -> None:
    text = _hand_phase_prompt(_episode(), previous=None)
    assert "Motion labels: arm LEFT, base STABLE, torso STABLE (primary label LEFT).\n" in text
    assert (
        "Gripper events in this phase:\n- 10.67 s: left gripper closes\n- 12.00 s: right gripper opens\n"
        "Arms:\n- left: moves by itself, net 0.12 m; gripper open at start, closed at end\n"
        "- right: does not move by itself; gripper open at start, open at end\n"
        "Base motion: the base does not move\n\n"
        f"Answer for the previous phase: {FIRST_PHASE}\n\n"
        "2 pictures follow, in time order. Each is a triptych of three views side by side "
        "(left wrist | head | right wrist) with its time written on it: picture 1 at 10.00 s, picture 2 at 12.90 s.\n"
    ) in text
    assert "a gripper event alone is not proof" in text
    assert event_line(GripperEvent(arm="left", kind="open", frame=3, t_s=0.2), effector="hand") == (
        "- 0.20 s: left hand opens its fingers"
    )
