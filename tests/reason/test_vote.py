"""The majority vote over K sampled answers (reason/vote.py): exact voted values and shares."""

from __future__ import annotations

from typing import Any

import pytest

from phaselabel.reason.schema import PhaseAnswer
from phaselabel.reason.vote import VOTE_FIELDS, Share, arm_fields, vote


def _arm(verb: str, obj: str | None = None, *, contact: bool = False, event: str = "OTHERS") -> dict[str, Any]:
    return {"verb": verb, "object": obj, "contact": contact, "event": event}


def _answer(
    summary: str,
    left: dict[str, Any],
    right: dict[str, Any] | None = None,
    *,
    nav: str | None = None,
    held: tuple[str | None, str | None, bool] = (None, None, False),
) -> PhaseAnswer:
    return PhaseAnswer.model_validate(
        {
            "summary": summary,
            "nav_target": nav,
            "left": left,
            "right": right or _arm("idle", event="STABLE"),
            "holding": {"left": held[0], "right": held[1], "same_object": held[2]},
        }
    )


def test_synonyms_agree_on_the_class_and_the_voted_verb_is_the_most_frequent_normalised_one() -> None:
    samples = [
        _answer("a", _arm("grab", "cup", contact=True, event="ACQUIRE"), held=("cup", None, False)),
        _answer("b", _arm("picks up", "Cup", contact=True, event="ACQUIRE"), held=("cup", None, False)),
        _answer("c", _arm("picked up", "cup", contact=True, event="ACQUIRE"), held=("cup", None, False)),
    ]
    v = vote(samples)
    # "picks up" and "picked up" normalise to "pick up" (2 of the 3 grasp-class samples): the first spelling wins
    assert v.answer.left.verb == "picks up"
    assert v.answer.left.object == "cup"  # case-insensitive agreement, the first spelling kept
    assert v.shares["left.verb"] == Share(3, 3) and v.shares["left.object"] == Share(3, 3)
    assert v.answer.left.event == "ACQUIRE" and v.answer.left.contact is True
    assert v.answer.holding.left == "cup" and v.shares["holding.left"] == Share(3, 3)
    assert list(v.shares) == list(VOTE_FIELDS)
    assert v.representative == 0 and v.answer.summary == "a"


def test_a_two_to_one_split_keeps_the_majority_and_its_shares() -> None:
    samples = [
        _answer("reach", _arm("reach toward", "cup")),
        _answer("release", _arm("let go of", "bowl", contact=True, event="RELEASE")),
        _answer("approach", _arm("approach", "cup"), nav="The kitchen table."),
    ]
    v = vote(samples)
    assert v.answer.left.verb == "reach toward" and v.answer.left.event == "OTHERS"
    assert v.answer.left.object == "cup" and v.answer.left.contact is False
    assert v.shares["left.verb"] == Share(2, 3)
    assert v.shares["left.object"] == Share(2, 3)
    assert v.shares["left.event"] == Share(2, 3)
    assert v.shares["left.contact"] == Share(2, 3)
    assert v.shares["right.verb"] == Share(3, 3)
    assert v.answer.nav_target is None and v.shares["nav_target"] == Share(2, 3)
    assert v.representative == 0  # sample 0 agrees with every voted field; sample 2 differs in nav_target
    assert v.to_dict()["left.verb"] == [2, 3]
    assert str(v.shares["left.verb"]) == "2/3" and v.shares["left.verb"].fraction == pytest.approx(2 / 3)


def test_event_and_contact_are_voted_within_the_winning_class_so_the_arm_answer_stays_coherent() -> None:
    # two grasp-class samples (one by its verb, one by its event) and one release: the voted arm is a grasp,
    # and its event comes from the grasp samples only (ACQUIRE 1, OTHERS 1 -> the earlier, OTHERS)
    samples = [
        _answer("x", _arm("grab", "cup", contact=True, event="OTHERS")),
        _answer("y", _arm("put down", "cup", contact=True, event="RELEASE")),
        _answer("z", _arm("move", "cup", contact=True, event="ACQUIRE")),
    ]
    v = vote(samples)
    assert v.answer.left.verb == "grab" and v.answer.left.event == "OTHERS"
    assert v.shares["left.verb"] == Share(2, 3)
    assert v.shares["left.event"] == Share(1, 3)  # OTHERS: 1 of all 3
    assert v.shares["left.object"] == Share(3, 3)


def test_a_three_way_split_goes_to_the_earliest_sample_and_failed_samples_count_against() -> None:
    samples = [_answer("1", _arm("reach")), _answer("2", _arm("grab", event="ACQUIRE")), _answer("3", _arm("wait"))]
    v = vote(samples)
    assert v.answer.left.verb == "reach" and v.shares["left.verb"] == Share(1, 3)
    two = vote(samples[:2], of=3)  # a third sample failed
    assert two.shares["left.verb"] == Share(1, 3) and two.shares["right.verb"] == Share(2, 3)
    with pytest.raises(ValueError, match="at least one"):
        vote([])
    with pytest.raises(ValueError, match="at least the number"):
        vote(samples, of=2)


def test_the_summary_is_the_sample_agreeing_most_with_the_vote() -> None:
    samples = [
        _answer("odd one", _arm("release", event="RELEASE"), held=("cup", None, False)),
        _answer("typical", _arm("reach", "cup")),
        _answer("also typical", _arm("reach", "cup")),
    ]
    v = vote(samples)
    assert v.answer.summary == "typical" and v.representative == 1


def test_row_fields_per_stream() -> None:
    assert arm_fields("base") == ("nav_target",)
    assert arm_fields("left") == ("left.verb", "left.object", "left.event")
