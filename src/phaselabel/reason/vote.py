"""Majority vote over K sampled answers of one phase (design §3, ``ReasonConfig.samples``).

A weak model sampled K times at a temperature above 0 answers a clear phase the same way every time and a
doubtful one in several ways. :func:`vote` turns the K valid answers into one answer and keeps, per field,
how many samples agree with the voted value (the per-row confidence reads these shares, design §5.1).

Fields and how values are compared:

* ``nav_target``: lower-cased words without articles and punctuation (``"The table."`` = ``"table"``);
  null is a value of its own.
* per arm ``verb``: the canonical class of the whole arm answer
  (:func:`~phaselabel.aggregate.lexicon.canonical_class` of verb, event and contact), so synonyms agree
  ("grab" and "pick up" are both ``grasp``); the voted verb is the most frequent normalised verb
  (:func:`~phaselabel.aggregate.lexicon.normalise_verb`) among the samples of the voted class, written as
  the first of them wrote it. ``event`` and ``contact`` are voted among the samples of the voted class too,
  so the voted arm answer never mixes one sample's verb with another's contradicting event; their shares
  are counted over all K samples.
* per arm ``object``: case-insensitive names, null a value of its own, counted over all samples.
* ``holding.left``, ``holding.right`` (case-insensitive names or null) and ``holding.same_object``.

Ties go to the value the earliest sample gave. The summary is the one of the sample that agrees with the
voted values in the most fields (the earliest among equals).
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass
from typing import TypeVar

from phaselabel.aggregate.lexicon import canonical_class, normalise_verb
from phaselabel.reason.schema import ArmAnswer, Holding, PhaseAnswer

__all__ = ["VOTE_FIELDS", "Share", "Vote", "arm_fields", "vote"]

#: Every voted field, in this order in ``reasoning.json``.
VOTE_FIELDS: tuple[str, ...] = (
    "nav_target",
    "left.verb",
    "left.object",
    "left.contact",
    "left.event",
    "right.verb",
    "right.object",
    "right.contact",
    "right.event",
    "holding.left",
    "holding.right",
    "holding.same_object",
)

T = TypeVar("T")
K = TypeVar("K", bound=Hashable)

_ARTICLES = frozenset({"the", "a", "an"})


def arm_fields(stream: str) -> tuple[str, ...]:
    """The voted fields of one stream's rows: ``nav_target`` for the base; verb, object and event for an arm."""
    if stream == "base":
        return ("nav_target",)
    return (f"{stream}.verb", f"{stream}.object", f"{stream}.event")


@dataclass(frozen=True)
class Share:
    """How many of the valid samples agree with a voted value.

    Attributes:
        agree: samples giving the voted value.
        of: valid samples (>= 1).
    """

    agree: int
    of: int

    @property
    def fraction(self) -> float:
        """``agree / of``, in (0, 1]."""
        return self.agree / self.of

    def __str__(self) -> str:
        return f"{self.agree}/{self.of}"


@dataclass(frozen=True)
class Vote:
    """The voted answer of one phase and the agreement behind each of its fields.

    Attributes:
        answer: the voted answer.
        shares: field (:data:`VOTE_FIELDS`) -> share of the samples agreeing with the voted value.
        representative: the sample whose summary the voted answer carries (index into the samples).
    """

    answer: PhaseAnswer
    shares: Mapping[str, Share]
    representative: int

    def to_dict(self) -> dict[str, list[int]]:
        """JSON-ready ``{field: [agree, of]}``."""
        return {name: [self.shares[name].agree, self.shares[name].of] for name in VOTE_FIELDS}


def _winner(keys: Sequence[K]) -> K:
    """The most frequent key; a tie goes to the key that occurs first."""
    counts = Counter(keys)
    best = max(counts.values())
    return next(k for k in keys if counts[k] == best)


def _name_key(name: str | None) -> str | None:
    return None if name is None else name.strip().lower()


def _nav_key(target: str | None) -> str | None:
    if target is None:
        return None
    words = [w for w in re.findall(r"[a-z0-9]+", target.lower()) if w not in _ARTICLES]
    return " ".join(words)


def _pick(values: Sequence[T], key: Callable[[T], Hashable]) -> tuple[T, int]:
    """The first value with the winning key, and how many values share that key."""
    keys = [key(v) for v in values]
    won = _winner(keys)
    return values[keys.index(won)], keys.count(won)


def _arm(arms: Sequence[ArmAnswer], prefix: str, shares: dict[str, Share], n: int) -> ArmAnswer:
    classes = [canonical_class(a.verb, a.event, contact=a.contact)[0] for a in arms]
    cls = _winner(classes)
    shares[f"{prefix}.verb"] = Share(classes.count(cls), n)
    members = [a for a, c in zip(arms, classes, strict=True) if c == cls]
    verb = _pick(members, lambda a: normalise_verb(a.verb))[0].verb
    event = _winner([a.event for a in members])
    contact = _winner([a.contact for a in members])
    obj, _ = _pick(arms, lambda a: _name_key(a.object))
    shares[f"{prefix}.object"] = Share(sum(_name_key(a.object) == _name_key(obj.object) for a in arms), n)
    shares[f"{prefix}.event"] = Share(sum(a.event == event for a in arms), n)
    shares[f"{prefix}.contact"] = Share(sum(a.contact == contact for a in arms), n)
    return ArmAnswer(verb=verb, object=obj.object, contact=contact, event=event)


def _agreement(sample: PhaseAnswer, voted: PhaseAnswer) -> int:
    """How many voted fields ``sample`` agrees with (for choosing whose summary to keep)."""
    same = [_nav_key(sample.nav_target) == _nav_key(voted.nav_target)]
    for mine, theirs in ((sample.left, voted.left), (sample.right, voted.right)):
        same += [
            canonical_class(mine.verb, mine.event, contact=mine.contact)[0]
            == canonical_class(theirs.verb, theirs.event, contact=theirs.contact)[0],
            _name_key(mine.object) == _name_key(theirs.object),
            mine.contact == theirs.contact,
            mine.event == theirs.event,
        ]
    h, v = sample.holding, voted.holding
    same += [
        _name_key(h.left) == _name_key(v.left),
        _name_key(h.right) == _name_key(v.right),
        h.same_object == v.same_object,
    ]
    return sum(same)


def vote(samples: Sequence[PhaseAnswer], *, of: int | None = None) -> Vote:
    """The majority answer of one phase's valid samples (rules in the module docstring).

    Args:
        samples: the valid answers, in sample order (at least one).
        of: the samples asked (default ``len(samples)``); a failed sample counts as disagreeing with every
            voted value, so 2 agreeing answers of 3 asked are ``2/3`` even when the third failed.

    Returns:
        The voted answer, the share of every field (:data:`VOTE_FIELDS`) and whose summary it carries.

    Raises:
        ValueError: ``samples`` is empty, or ``of`` is smaller than their number.
    """
    if not samples:
        raise ValueError("vote needs at least one sample")
    n = len(samples) if of is None else of
    if n < len(samples):
        raise ValueError(f"vote: of ({of!r}) must be at least the number of samples ({len(samples)})")
    shares: dict[str, Share] = {}
    nav, agree = _pick([s.nav_target for s in samples], _nav_key)
    shares["nav_target"] = Share(agree, n)
    left = _arm([s.left for s in samples], "left", shares, n)
    right = _arm([s.right for s in samples], "right", shares, n)
    held_left, agree_left = _pick([s.holding.left for s in samples], _name_key)
    held_right, agree_right = _pick([s.holding.right for s in samples], _name_key)
    same = _winner([s.holding.same_object for s in samples])
    shares["holding.left"] = Share(agree_left, n)
    shares["holding.right"] = Share(agree_right, n)
    shares["holding.same_object"] = Share(sum(s.holding.same_object == same for s in samples), n)
    draft = PhaseAnswer(
        summary=samples[0].summary,
        nav_target=nav,
        left=left,
        right=right,
        holding=Holding(left=held_left, right=held_right, same_object=same),
    )
    scores = [_agreement(s, draft) for s in samples]
    best = scores.index(max(scores))
    answer = draft.model_copy(update={"summary": samples[best].summary})
    return Vote(answer=answer, shares={name: shares[name] for name in VOTE_FIELDS}, representative=best)
