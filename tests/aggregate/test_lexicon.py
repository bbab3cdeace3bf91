from __future__ import annotations

import pytest

from phaselabel.aggregate.lexicon import (
    AMBIGUOUS,
    ARM_CLASSES,
    LEXICON,
    PLACE,
    base_class,
    canonical_class,
    lemma,
    normalise_verb,
)
from phaselabel.aggregate.rows import ARM_KINDS

VERBS = {
    "approach": [
        "reach",
        "reaching",
        "reaches for the cup",
        "hover",
        "hovering over",
        "move to",
        "moves toward the mug",
        "is moving towards the cup",
        "extend",
        "extending",
        "approach",
        "approaching",
        "slowly approaches the bowl",
        "starts to reach",
        "move",
        "moves",
    ],
    "grasp": ["grab", "grabbed", "grabbing", "grasp", "grasps", "pick up", "picked up", "picking up the cup", "takes"],
    "hold": [
        "lift",
        "lifting",
        "lifted",
        "carry",
        "carrying",
        "carries",
        "transport",
        "transporting",
        "hold",
        "holds",
        "holding",
        "held",
        "moving while holding",
        "is holding onto the cup",
    ],
    "release": [
        "drop",
        "dropped",
        "let go",
        "lets go of",
        "letting go",
        "release",
        "released",
        "releasing",
        "place",
        "placing",
        "placed",
        "put down",
        "puts down",
        "putting down",
        "set down",
        "carefully placed the cup on the table",
    ],
    "retract": [
        "withdraw",
        "withdrew",
        "withdrawing",
        "rest",
        "resting",
        "back off",
        "backing off",
        "pull back",
        "pulled back",
        "pulling back",
        "retract",
        "retracting",
        "retracted",
        "returning",
        "moves away",
    ],
    "contact": [
        "press",
        "pressing",
        "pressed",
        "push",
        "pushing",
        "touch",
        "touches",
        "touching",
        "fold",
        "folding",
        "open",
        "opening",
        "opened",
        "close",
        "closing",
        "rotate",
        "rotating",
        "adjust",
        "adjusting",
        "tapping",
    ],
    "tool-use": ["wipe", "wiping", "pour", "pouring", "poured", "stir", "stirring", "cut", "cutting", "sliced"],
    "idle": ["idle", "wait", "waiting", "stays still", "remains stationary", "the arm is idle"],
}
CASES = [(verb, cls) for cls, verbs in VERBS.items() for verb in verbs]


def test_classes_match_row_kinds() -> None:
    assert ARM_CLASSES == ARM_KINDS
    assert set(LEXICON.values()) <= set(ARM_CLASSES)


@pytest.mark.parametrize(("verb", "cls"), CASES)
def test_verb_classes(verb: str, cls: str) -> None:
    assert canonical_class(verb, "OTHERS") == (cls, True)


@pytest.mark.parametrize(
    ("verb", "lemma"),
    [
        ("picked up", "pick up"),
        ("is moving towards the cup", "move toward"),
        ("lets go of", "let go of"),
        ("Reaching!", "reach"),
        ("put down", PLACE),
        ("Setting down the bowl", PLACE),
        ("placed", PLACE),
        ("pressing", "press"),
        ("withdrew", "withdraw"),
        ("grabbing", "grab"),
        ("frobnicate the widget", "frobnicate widget"),
    ],
)
def test_normalise_verb(verb: str, lemma: str) -> None:
    assert normalise_verb(verb) == lemma


def test_ambiguous_verbs_are_contacts() -> None:
    for verb in AMBIGUOUS:
        assert canonical_class(verb, "OTHERS") == ("contact", True)


@pytest.mark.parametrize("verb", ["idle", "reach", "xyzzy", "place", "hold"])
def test_event_overrides(verb: str) -> None:
    assert canonical_class(verb, "ACQUIRE") == ("grasp", True)
    assert canonical_class(verb, "RELEASE") == ("release", True)


def test_unknown_verb_defaults() -> None:
    assert canonical_class("xyzzy", "OTHERS") == ("idle", False)
    assert canonical_class("xyzzy", "STABLE", contact=True) == ("contact", False)
    assert canonical_class("", "STABLE") == ("idle", False)
    assert canonical_class("frobnicates the widget", "OTHERS", contact=True) == ("contact", False)


@pytest.mark.parametrize(
    ("target", "moving", "motion", "expected"),
    [
        ("forward 1.2 m", True, None, ("navigate", "forward")),
        ("backward 0.6 m", True, None, ("navigate", "backward")),
        ("strafe left 0.4 m", True, None, ("navigate", "left")),
        ("strafe right 0.3 m", True, None, ("navigate", "right")),
        ("turn right 45°", True, None, ("turn", "turn_right")),
        ("turn left 90°", True, None, ("turn", "turn_left")),
        ("rotate clockwise", True, None, ("turn", "turn_right")),
        ("rotate counterclockwise", True, None, ("turn", "turn_left")),
        ("to the kitchen table", True, None, ("navigate", "forward")),
        ("somewhere", True, "turn_left", ("turn", "turn_left")),
        ("somewhere", True, "backward", ("navigate", "backward")),
        (None, False, None, ("idle", None)),
        ("", False, None, ("idle", None)),
        (None, True, "left", ("navigate", "left")),
        (None, True, None, ("navigate", None)),
        (None, True, "turn_right", ("turn", "turn_right")),
        ("move", True, None, ("navigate", None)),
    ],
)
def test_base_class(target: str | None, moving: bool, motion: str | None, expected: tuple[str, str | None]) -> None:
    assert base_class(target, moving, motion) == expected


@pytest.mark.parametrize(
    ("word", "expected"),
    [
        ("picking", "pick"),  # -ing
        ("placed", "place"),  # -ed, stem + e
        ("grabbing", "grab"),  # doubled consonant undone
        ("carries", "carry"),  # -ies as -y
        ("reaches", "reach"),  # irregular table
        ("held", "hold"),
        ("towards", "toward"),  # spelling variant
        ("lifts", "lift"),
        ("lift", "lift"),  # a lexicon word is its own lemma
        ("table", "table"),  # nothing found: the word as it is
        ("cups", "cups"),  # "cup" is no lexicon word
    ],
)
def test_lemma_of_one_word(word: str, expected: str) -> None:
    assert lemma(word) == expected


def test_lemma_over_another_vocabulary() -> None:
    assert lemma("stacking", frozenset({"stack"})) == "stack"
    assert lemma("stacking") == "stacking"  # not a lexicon word
    assert lemma("cups", {"cup"}) == "cup"
    assert lemma("picking", {"stack"}) == "picking"  # a stem the vocabulary does not know is no lemma
    assert lemma("held", {"stack"}) == "hold"  # irregular forms whatever the vocabulary
