"""Dataset joint names to model joint names, matched by normalised names (design §2.6).

Datasets and robot descriptions spell the same joint differently: Unitree's ``kLeftShoulderPitch`` is the
URDF's ``left_shoulder_pitch_joint``, a vendor's ``left.joint_3.pos`` is ``left_joint3`` or
``left_arm_joint_3``, ALOHA's ``left_waist`` is the ViperX arm's ``waist``. Names are split into lower-case
words (at separators, camel-case humps and digit runs; Unitree's ``k`` prefix dropped; ``l``/``r`` read as
``left``/``right``; a trailing ``pos``/``position`` dropped; the word ``joint`` dropped unless a number follows
it) and matched in stages, each looser than the one before, among the names still unmatched:

1. ``exact``: the same words;
2. ``loose``: the same words once the filler words ``arm`` and ``joint`` are dropped (TIAGo's
   ``arm_left_1_joint`` is a vendor's ``left.joint_1.pos``);
3. ``side``: the same words once the arm's side (``left``/``right``) is dropped, for a model of one arm used
   on either side of a bimanual dataset (both sides are dropped when no side is given);
4. ``synonym``: the same words once known aliases are replaced (SO-100 URDFs that call ``shoulder_pan``
   ``Rotation``, ``shoulder_lift`` ``Pitch``, ``elbow_flex`` ``Elbow``, ``wrist_flex`` ``Wrist_Pitch``,
   ``gripper`` ``Jaw``).

A name that matches more than one candidate at a stage, or two names that match the same candidate, is an
error listing the candidates: a wrong guess would silently move the wrong joint.
"""

from __future__ import annotations

import difflib
import re
from collections import Counter, defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

from phaselabel.kinematics.errors import JointMatchError

__all__ = ["MATCH_STAGES", "JointMatch", "JointPair", "MatchStage", "match_joints", "name_words"]

MatchStage = Literal["given", "exact", "loose", "side", "synonym"]
Side = Literal["left", "right"]

MATCH_STAGES: tuple[MatchStage, ...] = ("exact", "loose", "side", "synonym")
"""The automatic stages, strictest first (``given`` marks a pair the caller named)."""

_WORD = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+")
_SIDE_WORDS = {"l": "left", "r": "right"}
_FILLER = frozenset({"arm", "joint"})
_SYNONYMS: dict[tuple[str, ...], tuple[str, ...]] = {
    # SO-100 URDFs from the arm's original CAD export name the joints after their motion
    ("rotation",): ("shoulder", "pan"),
    ("pitch",): ("shoulder", "lift"),
    ("elbow",): ("elbow", "flex"),
    ("wrist", "pitch"): ("wrist", "flex"),
    ("jaw",): ("gripper",),
}

Key = tuple[str, ...]


def name_words(name: str) -> Key:
    """The normalised words of a joint name: ``"kLeftShoulderPitch"`` -> ``("left", "shoulder", "pitch")``.

    Args:
        name: a dataset or model joint name.

    Returns:
        Lower-case words; numbers without leading zeros; ``l``/``r`` as ``left``/``right``; a trailing
        ``pos``/``position`` and the word ``joint`` (unless a number follows it) left out.
    """
    name = re.sub(r"^k(?=[A-Z])", "", name)
    words = [w.lower() for part in re.split(r"[^A-Za-z0-9]+", name) for w in _WORD.findall(part)]
    words = [str(int(w)) if w.isdigit() else _SIDE_WORDS.get(w, w) for w in words]
    if words and words[-1] in ("pos", "position"):
        words.pop()
    return tuple(w for i, w in enumerate(words) if w != "joint" or (i + 1 < len(words) and words[i + 1].isdigit()))


def _loose(key: Key) -> Key:
    return tuple(w for w in key if w not in _FILLER)


def _stage_keys(side: Side | None) -> dict[MatchStage, Callable[[str], Key]]:
    sides = {side} if side is not None else {"left", "right"}

    def exact(name: str) -> Key:
        return name_words(name)

    def loose(name: str) -> Key:
        return _loose(name_words(name))

    def unsided(name: str) -> Key:
        return tuple(w for w in loose(name) if w not in sides)

    def synonym(name: str) -> Key:
        key = unsided(name)
        return _SYNONYMS.get(key, key)

    return {"exact": exact, "loose": loose, "side": unsided, "synonym": synonym}


@dataclass(frozen=True)
class JointPair:
    """One dataset joint and the model joint it drives.

    Attributes:
        dataset: the dataset's joint name.
        model: the model's joint name.
        how: the stage that matched them (``given`` when the caller named the pair).
    """

    dataset: str
    model: str
    how: MatchStage


@dataclass(frozen=True)
class JointMatch:
    """The correspondence between a dataset's joints and a model's.

    Attributes:
        pairs: matched pairs, in the dataset's order.
        unmatched_dataset: dataset joints with no model joint (they do not drive the model).
        unmatched_model: model joints no dataset joint drives (held at their neutral value by FK).
    """

    pairs: tuple[JointPair, ...]
    unmatched_dataset: tuple[str, ...]
    unmatched_model: tuple[str, ...]

    def as_dict(self) -> dict[str, str]:
        """Dataset name -> model name."""
        return {p.dataset: p.model for p in self.pairs}

    def describe(self) -> list[str]:
        """One printable line per pair (``dataset -> model (stage)``), then the unmatched dataset joints."""
        lines = [f"{p.dataset} -> {p.model} ({p.how})" for p in self.pairs]
        if self.unmatched_dataset:
            lines.append("unmatched dataset joints: " + ", ".join(self.unmatched_dataset))
        return lines


def _check_unique(names: Sequence[str], what: str) -> None:
    dup = sorted(n for n, count in Counter(names).items() if count > 1)
    if dup:
        raise JointMatchError(f"{what} joint names are not unique: {', '.join(map(repr, dup))}")


def _unknown(name: str, names: Sequence[str], what: str) -> JointMatchError:
    close = difflib.get_close_matches(name, names, n=3, cutoff=0.5)
    hint = f"did you mean {', '.join(map(repr, close))}?" if close else f"{what} joints: {', '.join(names)}"
    return JointMatchError(f"{name!r} is not a {what} joint", fix=hint)


def match_joints(
    dataset_names: Sequence[str],
    model_names: Sequence[str],
    *,
    side: Side | None = None,
    given: Mapping[str, str] | None = None,
    auto: bool = True,
) -> JointMatch:
    """Match dataset joint names to model joint names.

    Args:
        dataset_names: the dataset's joint names, in column order.
        model_names: the model's movable joint names.
        side: the arm these dataset joints belong to; the ``side`` stage then drops only that side's word
            (so ``left_waist`` matches a one-arm model's ``waist`` but ``right_waist`` does not match
            ``left_...``). ``None`` drops both sides' words at that stage.
        given: pairs the caller names (dataset name -> model name); they are checked and kept as ``given``.
        auto: match the remaining names by the stages of the module docstring; ``False`` keeps only ``given``.

    Returns:
        The pairs (in dataset order) and what stayed unmatched on either side.

    Raises:
        JointMatchError: duplicate names; a given name that is not a dataset or model joint; a name that
            matches several candidates at one stage, or a candidate that several names match.
    """
    _check_unique(dataset_names, "dataset")
    _check_unique(model_names, "model")
    found: dict[str, tuple[str, MatchStage]] = {}
    for d, m in (given or {}).items():
        if d not in dataset_names:
            raise _unknown(d, dataset_names, "dataset")
        if m not in model_names:
            raise _unknown(m, model_names, "model")
        if m in {v for v, _ in found.values()}:
            raise JointMatchError(f"model joint {m!r} is given for more than one dataset joint")
        found[d] = (m, "given")
    if auto:
        for stage, key in _stage_keys(side).items():
            taken = {m for m, _ in found.values()}
            free_d = [d for d in dataset_names if d not in found]
            free_m = [m for m in model_names if m not in taken]
            by_key_m: dict[Key, list[str]] = defaultdict(list)
            by_key_d: dict[Key, list[str]] = defaultdict(list)
            for m in free_m:
                by_key_m[key(m)].append(m)
            for d in free_d:
                by_key_d[key(d)].append(d)
            for d in free_d:
                k = key(d)
                candidates = by_key_m.get(k, []) if k else []
                if len(candidates) > 1:
                    raise JointMatchError(
                        f"dataset joint {d!r} matches several model joints by {stage} name "
                        f"{'_'.join(k)!r}: {', '.join(map(repr, candidates))}",
                        fix="name the model joint in the mapping's joints table, or give the arm's side",
                    )
                if candidates:
                    if len(by_key_d[k]) > 1:
                        raise JointMatchError(
                            f"dataset joints {', '.join(map(repr, by_key_d[k]))} all match model joint "
                            f"{candidates[0]!r} by {stage} name {'_'.join(k)!r}",
                            fix="name the model joint in the mapping's joints table, or give the arm's side",
                        )
                    found[d] = (candidates[0], stage)
    pairs = tuple(JointPair(d, found[d][0], found[d][1]) for d in dataset_names if d in found)
    taken = {p.model for p in pairs}
    return JointMatch(
        pairs=pairs,
        unmatched_dataset=tuple(d for d in dataset_names if d not in found),
        unmatched_model=tuple(m for m in model_names if m not in taken),
    )
