"""Verb lexicon (design §4): free-form arm verbs to canonical classes, base targets to navigation kinds.

Normalisation of a verb phrase, in order:

1. lowercase, punctuation to spaces, split into words;
2. drop articles, auxiliaries and fillers (``the``, ``is``, ``starts to``, ``slowly``, ``gripper``, …);
3. lemmatise each word with a small rule set: a few irregular forms (``held``, ``took``, ``withdrew``),
   then ``-ing``/``-ed``/``-es``/``-s`` stripped, trying the bare stem, the stem plus ``e`` and the stem
   with a doubled final consonant undone, keeping the first candidate the lexicon knows;
4. look for the longest lexicon phrase (three, two, then one word) starting at each word, left to
   right: the first hit decides. ``"is moving towards the cup"`` → ``move toward`` → ``approach``;
   ``"lets go of the cup"`` → ``let go`` → ``release``.

The event field overrides the verb: ``ACQUIRE`` → ``grasp``, ``RELEASE`` → ``release``. Otherwise the
lexicon class is used. ``place`` (``place``, ``put down``, ``set down``, ``lay down``) is on the release
side (class ``release``) but stays recognisable through :func:`normalise_verb`, because repair R2 turns
a place next to a hold without a release event into a hold. ``press``, ``touch`` and ``adjust`` are
:data:`AMBIGUOUS` contacts (class ``contact``) that repair R1 may reinterpret.

An unknown verb (no lexicon phrase and no deciding event) falls to ``contact`` when the answer says the
gripper touches something, else ``idle``, and is reported as unknown.
"""

from __future__ import annotations

import re
from collections.abc import Collection
from typing import Literal

__all__ = [
    "AMBIGUOUS",
    "ARM_CLASSES",
    "BASE_KINDS",
    "LEXICON",
    "PLACE",
    "BaseKind",
    "base_class",
    "canonical_class",
    "lemma",
    "normalise_verb",
]

#: The canonical arm classes.
ARM_CLASSES = ("approach", "grasp", "hold", "release", "retract", "contact", "tool-use", "idle")
#: The base kinds.
BASE_KINDS = ("navigate", "turn", "idle")
BaseKind = Literal["navigate", "turn", "idle"]
#: Lemma of every place-like verb (repair R2).
PLACE = "place"
#: Lemmas of the ambiguous contact verbs (repair R1).
AMBIGUOUS = frozenset({"press", "touch", "adjust"})

_CLASS_WORDS: dict[str, tuple[str, ...]] = {
    "approach": (
        "approach",
        "reach",
        "reach for",
        "reach toward",
        "reach out",
        "hover",
        "hover over",
        "move to",
        "move toward",
        "move near",
        "move over",
        "move",
        "go to",
        "head to",
        "head toward",
        "extend",
        "extend toward",
        "align",
        "align with",
        "position",
        "orient",
        "aim",
        "prepare",
        "prepare to grasp",
        "lower toward",
        "come close",
        "get close",
        "near",
    ),
    "grasp": (
        "grasp",
        "grab",
        "grip",
        "pick",
        "pick up",
        "take",
        "take hold",
        "seize",
        "clutch",
        "catch",
        "acquire",
        "close on",
        "clamp",
        "pinch",
        "secure",
        "collect",
        "fetch",
        "retrieve",
    ),
    "hold": (
        "hold",
        "carry",
        "transport",
        "lift",
        "lift up",
        "raise",
        "keep",
        "keep hold",
        "maintain",
        "support",
        "bring",
        "move with",
        "move while hold",
        "handle",
        "steady",
        "stabilise",
        "stabilize",
        "elevate",
        "hand over",
        "pass",
        "transfer",
        "shake",
        "present",
        "show",
        "lower",
    ),
    "release": (
        "release",
        "let go",
        "let go of",
        "drop",
        "drop off",
        "ungrasp",
        "unclamp",
        "open gripper",
        "free",
        "relinquish",
        "hand off",
        "deposit",
        "leave",
        "let loose",
        # place-like verbs: release side, recognised by repair R2
        PLACE,
        "put down",
        "put",
        "set down",
        "set",
        "lay down",
        "lay",
        "put back",
        "place down",
        "rest on",
    ),
    "retract": (
        "retract",
        "withdraw",
        "rest",
        "back off",
        "back away",
        "pull back",
        "pull away",
        "move away",
        "move back",
        "move off",
        "return",
        "go back",
        "come back",
        "retreat",
        "lift away",
        "reset",
        "park",
        "home",
        "step back",
        "recede",
    ),
    "contact": (
        "press",
        "push",
        "touch",
        "tap",
        "poke",
        "adjust",
        "rotate",
        "turn",
        "twist",
        "flip",
        "slide",
        "pull",
        "nudge",
        "open",
        "close",
        "fold",
        "unfold",
        "tilt",
        "insert",
        "plug",
        "unplug",
        "squeeze",
        "contact",
        "straighten",
        "arrange",
        "tuck",
    ),
    "tool-use": (
        "wipe",
        "pour",
        "stir",
        "cut",
        "slice",
        "chop",
        "scoop",
        "sweep",
        "scrub",
        "brush",
        "spread",
        "hammer",
        "screw",
        "unscrew",
        "drill",
        "mix",
        "whisk",
        "spray",
        "clean",
        "scrape",
        "write",
        "draw",
        "paint",
        "sprinkle",
        "use",
        "operate",
        "flip with",
    ),
    "idle": (
        "idle",
        "wait",
        "stay",
        "remain",
        "pause",
        "stop",
        "rest idle",
        "do nothing",
        "nothing",
        "none",
        "no action",
        "stationary",
        "still",
        "stand by",
        "stand",
        "observe",
        "freeze",
        "inactive",
        "n/a",
    ),
}

#: Normalised phrase → class; the place-like phrases normalise to :data:`PLACE`.
LEXICON: dict[str, str] = {p: cls for cls, phrases in _CLASS_WORDS.items() for p in phrases}

_PLACE_PHRASES = frozenset(
    {PLACE, "put down", "put", "set down", "set", "lay down", "lay", "put back", "place down", "rest on"}
)
_SYNONYM = {"towards": "toward", "onto": "on", "upwards": "up", "backwards": "back", "stabilising": "stabilise"}
_IRREGULAR = {
    "held": "hold",
    "holds": "hold",
    "took": "take",
    "taken": "take",
    "withdrew": "withdraw",
    "withdrawn": "withdraw",
    "brought": "bring",
    "caught": "catch",
    "laid": "lay",
    "lets": "let",
    "letting": "let",
    "putting": "put",
    "puts": "put",
    "setting": "set",
    "sets": "set",
    "cutting": "cut",
    "cuts": "cut",
    "went": "go",
    "goes": "go",
    "going": "go",
    "kept": "keep",
    "swept": "sweep",
    "drew": "draw",
    "drawn": "draw",
    "stood": "stand",
    "came": "come",
    "comes": "come",
    "reaches": "reach",
    "pushes": "push",
    "touches": "touch",
    "grasps": "grasp",
    "presses": "press",
    "does": "do",
    "did": "do",
    "done": "do",
    "is": "be",
    "are": "be",
    "was": "be",
    "were": "be",
    "stays": "stay",
    "brushes": "brush",
    "fetches": "fetch",
    "catches": "catch",
    "mixes": "mix",
    "rests": "rest",
    "rested": "rest",
    "resting": "rest",
}
_DROP = frozenset(
    {
        "a",
        "an",
        "the",
        "its",
        "his",
        "her",
        "their",
        "this",
        "that",
        "it",
        "be",
        "being",
        "been",
        "start",
        "begin",
        "continue",
        "try",
        "then",
        "and",
        "slowly",
        "quickly",
        "carefully",
        "gently",
        "arm",
        "hand",
        "robot",
        "again",
        "further",
        "now",
        "s",
    }
)
_WORD_RE = re.compile(r"[a-z/]+")
_VOCAB = frozenset(w for phrase in LEXICON for w in phrase.split()) | frozenset(
    {"of", "up", "down", "for", "with", "on", "over", "toward", "away", "back", "off", "out", "hold", "go"}
)


def lemma(word: str, vocabulary: Collection[str] | None = None) -> str:
    """The lemma of one lowercase word, by the small rule set of step 3 (module docstring).

    A few spelling variants (``towards`` → ``toward``) and irregular forms (``held`` → ``hold``, ``took`` →
    ``take``) first; then a word the vocabulary knows is its own lemma; otherwise ``-ing``/``-ed``/``-es``/``-s``
    are stripped, trying the bare stem, the stem plus ``e``, the stem with a doubled final consonant undone
    and ``-i`` as ``-y``, and the first candidate the vocabulary knows wins (``picking`` → ``pick``,
    ``placed`` → ``place``, ``grabbing`` → ``grab``, ``carries`` → ``carry``). A word none of this finds is
    returned as it is.

    Args:
        word: one lowercase word.
        vocabulary: the words a stem must be to count; None: every word of the :data:`LEXICON` phrases and
            the particles they go with (``up``, ``of``, ``away`` …).
    """
    known = _VOCAB if vocabulary is None else vocabulary
    word = _SYNONYM.get(word, word)
    if word in _IRREGULAR:
        return _IRREGULAR[word]
    if word in known:
        return word
    candidates: list[str] = []
    for suffix in ("ing", "ed", "es", "s"):
        if word.endswith(suffix) and len(word) > len(suffix) + 2:
            stem = word[: -len(suffix)]
            candidates.append(stem)
            if suffix in ("ing", "ed"):
                candidates.append(stem + "e")
                if len(stem) > 2 and stem[-1] == stem[-2]:
                    candidates.append(stem[:-1])
            if suffix in ("ed", "es") and stem.endswith("i"):
                candidates.append(stem[:-1] + "y")
    for cand in candidates:
        if cand in known:
            return cand
    return word


def _words(verb: str) -> list[str]:
    """Lemmatised content words of a verb phrase (articles, auxiliaries and fillers dropped)."""
    return [lem for w in _WORD_RE.findall(verb.lower()) if (lem := lemma(w)) not in _DROP]


def _lookup(words: list[str]) -> str | None:
    """The first (longest at each position) lexicon phrase in ``words``, or None."""
    for i in range(len(words)):
        for n in (4, 3, 2, 1):
            if i + n <= len(words):
                phrase = " ".join(words[i : i + n])
                if phrase in LEXICON:
                    return phrase
    return None


def normalise_verb(verb: str) -> str:
    """The normalised verb: the lexicon phrase found in ``verb`` (place-like ones as :data:`PLACE`).

    Args:
        verb: a free-form verb phrase (``"picked up"``, ``"is moving towards the cup"``).

    Returns:
        The lexicon phrase (``"pick up"``, ``"move toward"``), :data:`PLACE` for any place-like phrase,
        or, for an unknown verb, its lemmatised content words joined by spaces.
    """
    words = _words(verb)
    phrase = _lookup(words)
    if phrase is None:
        return " ".join(words)
    return PLACE if phrase in _PLACE_PHRASES else phrase


def canonical_class(verb: str, event: str, *, contact: bool = False) -> tuple[str, bool]:
    """The canonical class of one arm answer.

    Args:
        verb: the answer's free-form verb.
        event: its event field (``ACQUIRE``, ``RELEASE``, ``OTHERS``, ``STABLE``).
        contact: its contact field (decides the fallback of an unknown verb).

    Returns:
        ``(class, known)``: ``ACQUIRE`` gives ``grasp`` and ``RELEASE`` gives ``release`` whatever the verb;
        otherwise the lexicon class. ``known`` is False only when neither the event nor the lexicon
        decided; the class is then ``contact`` if ``contact`` is true, else ``idle``.
    """
    phrase = _lookup(_words(verb))
    if event == "ACQUIRE":
        return "grasp", True
    if event == "RELEASE":
        return "release", True
    if phrase is None:
        return ("contact" if contact else "idle"), False
    return LEXICON[phrase], True


_TURN_RE = re.compile(r"\b(?:turn|rotate|yaw|spin|pivot)(?:s|ing|ed)?\b")
_SIDE_RE = re.compile(r"\b(left|right|clockwise|counterclockwise|anticlockwise|counter-clockwise)\b")
_BACK_RE = re.compile(r"\b(?:backward|backwards|back|reverse|reversing|retreat)\b")
_FORWARD_RE = re.compile(r"\b(?:forward|forwards|ahead|straight|toward|towards|to)\b")


def base_class(
    nav_target: str | None, moving: bool, motion_direction: str | None = None
) -> tuple[BaseKind, str | None]:
    """The base kind and direction of one phase.

    The direction is read from ``nav_target`` (``"forward 1.2 m"``, ``"backward 0.6 m"``,
    ``"strafe left 0.4 m"``, ``"turn right 45°"``, ``"rotate clockwise"``, ``"to the table"`` → forward);
    when the text names none, ``motion_direction`` (the phase's ``motion["base"]["direction"]``) is used.

    Args:
        nav_target: the answer's ``nav_target`` (None when the base does not move).
        moving: whether the phase's base moves (its base label is ``NAV``).
        motion_direction: the kinematic direction of the base, if known.

    Returns:
        ``(kind, direction)``: ``("idle", None)`` without a target and without motion; ``turn`` with
        ``turn_left``/``turn_right``; ``navigate`` with ``forward``/``backward``/``left``/``right`` (or
        None when no direction is known).
    """
    if nav_target is None or not nav_target.strip():
        if not moving:
            return "idle", None
        return _from_motion(motion_direction)
    text = nav_target.lower()
    side = _SIDE_RE.search(text)
    side_word = side.group(1) if side else None
    if side_word in ("clockwise",):
        side_word = "right"
    elif side_word is not None and side_word != "left" and side_word != "right":
        side_word = "left"
    if _TURN_RE.search(text) or (side is not None and side.group(1).endswith("clockwise")):
        if side_word is not None:
            return "turn", f"turn_{side_word}"
        return _from_motion(motion_direction) if motion_direction else ("turn", None)
    if side_word is not None:
        return "navigate", side_word
    if _BACK_RE.search(text):
        return "navigate", "backward"
    if _FORWARD_RE.search(text):
        return "navigate", "forward"
    return _from_motion(motion_direction)


def _from_motion(direction: str | None) -> tuple[BaseKind, str | None]:
    """Kind and direction from a kinematic direction string alone."""
    if direction in ("turn_left", "turn_right"):
        return "turn", direction
    return "navigate", direction
