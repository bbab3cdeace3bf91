"""Possession agreement of rows with the truth: the counts bench/labels.py prints for the hand layouts."""

from __future__ import annotations

from dataclasses import replace

import pytest

from phaselabel import label
from phaselabel.datasets.synthetic import DEX10_HAND, INSPIRE_HAND, POSSESSION_SCENARIOS, benchmark_suite, generate
from phaselabel.evaluate.possession import PossessionScore, possession_score


@pytest.mark.parametrize("hand", [None, INSPIRE_HAND, DEX10_HAND], ids=["grippers", "inspire", "dex10"])
def test_no_release_or_grasp_of_nothing_and_every_true_event_in_its_row(hand: object) -> None:
    total = PossessionScore()
    for scenario, seed, fps in benchmark_suite(seeds=(0,), fps_values=(15.0,)):
        item = generate(scenario, seed=seed, fps=fps, hand=hand)  # type: ignore[arg-type]
        total = total + possession_score(label(item.episode).streams, item.truth)
    assert total == PossessionScore(releases_of_nothing=0, grasps_of_nothing=0, events=60, events_right=60)


def test_hands_see_a_missed_grasp_that_a_command_only_gripper_cannot() -> None:
    scenario = POSSESSION_SCENARIOS[0]
    hand = generate(scenario, seed=0, fps=15.0, hand=INSPIRE_HAND)
    gripper = generate(scenario, seed=0, fps=15.0)
    assert possession_score(label(hand.episode).streams, hand.truth).grasps_of_nothing == 0
    # the synthetic gripper state is not normalised, so only the command is read: the miss looks like a grasp
    missed = possession_score(label(gripper.episode).streams, gripper.truth)
    assert (missed.releases_of_nothing, missed.grasps_of_nothing) == (1, 1)


def test_a_release_row_without_a_true_release_is_counted() -> None:
    item = generate("pick_place", seed=0, fps=15.0)
    streams = {k: list(v) for k, v in label(item.episode).streams.items()}
    idle = next(i for i, r in enumerate(streams["left"]) if r.kind == "idle")
    streams["left"][idle] = replace(streams["left"][idle], kind="release")
    score = possession_score(streams, item.truth)
    assert score.releases_of_nothing == 1 and score.grasps_of_nothing == 0
