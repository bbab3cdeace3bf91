"""Across the streams (design §4.1): one name per object, the possession graph, composition and a consistency check.

Each arm's stream is aggregated on its own (design §4). This module adds what only both arms together show,
under one rule: the kinematics decide *when* something is held and *whether* (each arm's possession track,
built from its gripper or hand), the model decides *what* (its object names and ``holding`` answers).

1. **Names** (:func:`identify`, before the arm streams are aggregated): every hold of every arm collects the
   names the answers give what is held in it (``holding.<arm>`` of the phases that end inside it, and the
   arm's ``object`` where its class is grasp or hold). Names used in one hold name one object; so do the
   names of two holds that are one object passed or shared (below). Each group of names gets one canonical
   name — an inventory name first, then the name the object was given first (a later name is the change) —
   and the others become its synonyms. Every arm row then
   carries the canonical name (rule ``consistency:name-change`` when the name changed inside a hold,
   ``consistency:two-names`` when the two arms named one object differently, ``consistency:synonym``
   otherwise), so merging no longer stops at a synonym.
2. **Pairs of holds**: a left and a right hold that overlap in time, or follow within
   ``AggregateConfig.handover_gap_s``, are one object when their names agree, when the model says
   ``same_object`` for most of the phases they overlap in (names that disagree are then repaired), or — with
   no names at all — when they form a handover. Kinematics then say how: both holds start within
   ``bimanual_start_s`` and end within ``bimanual_end_s`` of each other — ``bimanual``; one starts and ends
   first, overlapping the other by at most ``handover_max_overlap_s`` — ``handover`` (give, receive). A
   ``same_object`` answer the pairing contradicts, or one given while the grippers say not both hands hold
   something, is counted as ``consistency:same-object`` (and ignored).
3. **Composition** (:func:`compose`, after aggregation): a handover marks the giver's release row (role
   ``give``) and the receiver's grasp row (``receive``), each naming the other as ``partner``; a handover
   without a both-holding overlap is flagged ``handover-without-overlap`` for review. A bimanual act marks
   each arm's grasp, hold and release rows in the shared hold, partnered with the other arm's row of the
   same kind. Base rows in which the arms act together say so in their description.
4. **Consistency**: a grasp row lying inside a hold that began before it, with no grasp of its own, is a
   hold (``consistency:grasp-while-holding``); the contradictions the possession repairs already settled
   (a release of nothing held, a hold with the gripper open, …) are counted with them. What no rule can
   settle is flagged on the row (``flags``).
5. **Descriptions**: each arm row gets one sentence from that arm's own verbs and object (no other arm's
   text, repeats removed); each base row one about the robot as a whole (how the base moves, and what the
   arms do together in it). The model's phase summaries stay in ``reasoning.json``.

The graph (:class:`~phaselabel.aggregate.graph.PossessionGraph`) lists the objects with their synonyms and
who holds which when; :attr:`PossessionGraph.consistency` counts every contradiction by rule.
"""

from __future__ import annotations

import itertools
from collections import Counter
from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from phaselabel._shared.arrays import FloatArray
from phaselabel.aggregate.graph import Holder, HolderSpan, ObjectName, PossessionGraph
from phaselabel.aggregate.lexicon import canonical_class
from phaselabel.aggregate.merge import merge_compatible, with_rule
from phaselabel.aggregate.rows import StreamRow
from phaselabel.config import AggregateConfig, frames
from phaselabel.reason.schema import UNNAMED_OBJECT, PhaseAnswer
from phaselabel.segment.pipeline import Phase
from phaselabel.segment.possession import Hold, PossessionTrack

__all__ = [
    "CONSISTENCY_RULES",
    "FLAG_HANDOVER_WITHOUT_OVERLAP",
    "GRASP_WHILE_HOLDING_RULE",
    "IDLE_WHILE_HOLDING_RULE",
    "NAME_CHANGE_RULE",
    "SAME_OBJECT_RULE",
    "SYNONYM_RULE",
    "TWO_NAMES_RULE",
    "HoldNames",
    "Identity",
    "Pair",
    "canonical_rows",
    "compose",
    "describe_arm_row",
    "describe_base_row",
    "identify",
]

NAME_CHANGE_RULE = "consistency:name-change"
TWO_NAMES_RULE = "consistency:two-names"
SYNONYM_RULE = "consistency:synonym"
SAME_OBJECT_RULE = "consistency:same-object"
GRASP_WHILE_HOLDING_RULE = "consistency:grasp-while-holding"
IDLE_WHILE_HOLDING_RULE = "consistency:idle-while-holding"
#: Flag of a handover whose giver lets go before the receiver holds (no both-holding overlap).
FLAG_HANDOVER_WITHOUT_OVERLAP = "handover-without-overlap"
#: The possession repairs (design §2.3) that settle a contradiction between a row and the gripper.
_POSSESSION_CONTRADICTIONS = (
    "possession:release-of-nothing",
    "possession:hold-of-nothing",
    "possession:grasp-of-nothing",
)
#: Every rule counted in :attr:`PossessionGraph.consistency` (flags are counted as ``flag:<name>``).
CONSISTENCY_RULES = (
    NAME_CHANGE_RULE,
    TWO_NAMES_RULE,
    SYNONYM_RULE,
    SAME_OBJECT_RULE,
    GRASP_WHILE_HOLDING_RULE,
    IDLE_WHILE_HOLDING_RULE,
    *_POSSESSION_CONTRADICTIONS,
)
_ARMS: tuple[Literal["left"], Literal["right"]] = ("left", "right")
_HELD_KINDS = ("grasp", "hold", "release")


def _key(name: str) -> str:
    return " ".join(name.strip().lower().split())


def _named(name: str | None) -> bool:
    return name is not None and name != UNNAMED_OBJECT and bool(name.strip())


@dataclass
class HoldNames:
    """One hold of one arm and the names the answers gave what it holds.

    Attributes:
        arm: the holding arm.
        hold: the hold (frames, evidence).
        names: name key → weight (frames of the phases that used it).
    """

    arm: Literal["left", "right"]
    hold: Hold
    names: Counter[str] = field(default_factory=Counter)


@dataclass(frozen=True)
class Pair:
    """A left and a right hold of one object, and how the arms act on it together.

    Attributes:
        kind: ``handover`` or ``bimanual``; None when both hold it without either pattern.
        first, second: the two holds (a handover: the giver's, then the receiver's).
        overlap: whether both hold it at once at some frame.
    """

    kind: Literal["handover", "bimanual"] | None
    first: HoldNames
    second: HoldNames
    overlap: bool


@dataclass
class Identity:
    """What :func:`identify` found: the holds with their names, the pairs, and one name per object.

    Attributes:
        holds: every arm's holds in time order.
        pairs: the holds that are one object in both hands.
        canonical: name key → canonical name.
        synonyms: canonical name → its other names, first seen first.
        name_rule: name key → the rule a row renamed from it records.
        order: canonical names, first seen first.
        same_object_contradictions: pairs whose ``same_object`` answers the pairing contradicts.
    """

    holds: list[HoldNames] = field(default_factory=list)
    pairs: list[Pair] = field(default_factory=list)
    canonical: dict[str, str] = field(default_factory=dict)
    synonyms: dict[str, list[str]] = field(default_factory=dict)
    name_rule: dict[str, str] = field(default_factory=dict)
    order: list[str] = field(default_factory=list)
    same_object_contradictions: int = 0

    def name_of(self, name: str | None) -> str | None:
        """The canonical name of ``name`` (itself when not known, None for None)."""
        if not _named(name):
            return name
        assert name is not None
        return self.canonical.get(_key(name), name)

    def hold_object(self, hold: HoldNames) -> str | None:
        """The canonical name of what ``hold`` holds (its most used name), or None when it was never named."""
        if not hold.names:
            for pair in self.pairs:
                other = pair.second if pair.first is hold else pair.first if pair.second is hold else None
                if other is not None and other.names:
                    return self.canonical.get(other.names.most_common(1)[0][0])
            return None
        return self.canonical.get(hold.names.most_common(1)[0][0])


class _Groups:
    """Union–find over name keys."""

    def __init__(self) -> None:
        self.parent: dict[str, str] = {}

    def add(self, key: str) -> None:
        self.parent.setdefault(key, key)

    def find(self, key: str) -> str:
        self.add(key)
        root = key
        while self.parent[root] != root:
            root = self.parent[root]
        while self.parent[key] != root:
            self.parent[key], key = root, self.parent[key]
        return root

    def union(self, a: str, b: str) -> bool:
        ra, rb = self.find(a), self.find(b)
        if ra == rb:
            return False
        self.parent[rb] = ra
        return True


def _hold_names(
    arm: Literal["left", "right"], hold: Hold, phases: Sequence[Phase], answers: Sequence[PhaseAnswer]
) -> HoldNames:
    """The names of what ``hold`` holds: ``holding.<arm>`` of the phases ending inside it, the arm's object where
    its class is grasp, hold or release, and its object in the approach that leads into the grasp."""
    out = HoldNames(arm=arm, hold=hold)
    for phase, answer in zip(phases, answers, strict=True):
        overlap = min(phase.end_frame, hold.end_frame) - max(phase.start_frame, hold.start_frame)
        leads_in = phase.start_frame < hold.start_frame <= phase.end_frame
        if overlap <= 0 and not leads_in:
            continue
        held = answer.holding.left if arm == "left" else answer.holding.right
        if _named(held) and hold.start_frame < phase.end_frame <= hold.end_frame:
            out.names[_key(held)] += phase.end_frame - phase.start_frame  # type: ignore[arg-type]
        mine = answer.left if arm == "left" else answer.right
        kind = canonical_class(mine.verb, mine.event, contact=mine.contact)[0]
        if _named(mine.object) and (kind in _HELD_KINDS or (leads_in and kind == "approach")):
            out.names[_key(mine.object)] += max(overlap, 1)  # type: ignore[arg-type]
    return out


def _said_same(a: HoldNames, b: HoldNames, phases: Sequence[Phase], answers: Sequence[PhaseAnswer]) -> bool | None:
    """The majority of the ``same_object`` answers of the phases in which both holds overlap (None: no phase)."""
    lo, hi = max(a.hold.start_frame, b.hold.start_frame), min(a.hold.end_frame, b.hold.end_frame)
    votes = [
        answer.holding.same_object
        for phase, answer in zip(phases, answers, strict=True)
        if lo < phase.end_frame <= hi and answer.holding.left is not None and answer.holding.right is not None
    ]
    if not votes:
        return None
    return sum(votes) * 2 > len(votes)


def _pattern(
    a: HoldNames, b: HoldNames, fps: float, config: AggregateConfig
) -> tuple[str | None, HoldNames, HoldNames]:
    """How two holds of both arms relate in time: ``bimanual``, ``handover`` (giver first) or None."""
    ha, hb = a.hold, b.hold
    if abs(ha.start_s - hb.start_s) <= config.bimanual_start_s and abs(ha.end_s - hb.end_s) <= config.bimanual_end_s:
        return "bimanual", a, b
    giver, receiver = (a, b) if ha.start_frame <= hb.start_frame else (b, a)
    g, r = giver.hold, receiver.hold
    overlap_s = g.end_s - r.start_s
    if g.end_frame < r.end_frame and -config.handover_gap_s <= overlap_s <= config.handover_max_overlap_s:
        return "handover", giver, receiver
    return None, a, b


def identify(
    phases: Sequence[Phase],
    answers: Sequence[PhaseAnswer],
    tracks: Mapping[str, PossessionTrack],
    *,
    fps: float,
    inventory: Sequence[str] = (),
    config: AggregateConfig | None = None,
) -> Identity:
    """Name every held object once and pair the holds both arms share (steps 1–2 of the module docstring).

    Args:
        phases: the episode's phases.
        answers: one answer per phase.
        tracks: per arm, its possession track (an arm without one holds nothing).
        fps: frame rate, Hz.
        inventory: the object names the model could use (its names win a tie).
        config: the pairing thresholds.

    Returns:
        The holds, the pairs and the canonical names.
    """
    cfg = config or AggregateConfig()
    ident = Identity()
    for arm in _ARMS:
        track = tracks.get(arm)
        if track is not None:
            ident.holds.extend(_hold_names(arm, h, phases, answers) for h in track.holds)
    ident.holds.sort(key=lambda h: (h.hold.start_frame, h.arm))
    groups = _groups_of_holds(ident.holds)
    weight: Counter[str] = Counter()
    first_seen: dict[str, int] = {}
    for phase, answer in zip(phases, answers, strict=True):
        for name in (answer.left.object, answer.right.object, answer.holding.left, answer.holding.right):
            if _named(name):
                key = _key(name)  # type: ignore[arg-type]
                groups.add(key)
                weight[key] += phase.end_frame - phase.start_frame
                first_seen.setdefault(key, len(first_seen))
                ident.canonical.setdefault(key, name.strip())  # type: ignore[union-attr]
    rules: dict[str, str] = {}
    for hold in ident.holds:
        keys = list(hold.names)
        for ka, kb in itertools.pairwise(keys):
            if groups.union(ka, kb):
                rules.setdefault(kb, NAME_CHANGE_RULE)
                rules.setdefault(ka, NAME_CHANGE_RULE)
    left = [h for h in ident.holds if h.arm == "left"]
    right = [h for h in ident.holds if h.arm == "right"]
    gap = frames(cfg.handover_gap_s, fps)
    for a in left:
        for b in right:
            if a.hold.end_frame + gap < b.hold.start_frame or b.hold.end_frame + gap < a.hold.start_frame:
                continue
            kind, first, second = _pattern(a, b, fps, cfg)
            said = _said_same(a, b, phases, answers)
            roots_a = {groups.find(k) for k in a.names}
            roots_b = {groups.find(k) for k in b.names}
            if roots_a and roots_b:
                same = bool(roots_a & roots_b) or said is True
                if same and not roots_a & roots_b:
                    for ka, kb in itertools.product(a.names, b.names):
                        if groups.union(ka, kb):
                            rules[ka] = rules[kb] = TWO_NAMES_RULE
                if same and said is False:
                    ident.same_object_contradictions += 1
            else:
                same = kind == "handover" or (kind == "bimanual" and said is True)
            if not same:
                continue
            overlap = min(a.hold.end_frame, b.hold.end_frame) > max(a.hold.start_frame, b.hold.start_frame)
            ident.pairs.append(Pair(kind=kind, first=first, second=second, overlap=overlap))  # type: ignore[arg-type]
    for phase, answer in zip(phases, answers, strict=True):
        # "both hold one object" while the grippers say one hand (or none) holds anything
        end = phase.end_frame - 1
        both_hold = all(tracks[arm].holding_at(end) for arm in _ARMS if arm in tracks) and len(tracks) == 2
        if answer.holding.same_object and not both_hold:
            ident.same_object_contradictions += 1
    inventory_rank = {_key(n): i for i, n in enumerate(inventory)}
    members: dict[str, list[str]] = {}
    for key in sorted(groups.parent, key=lambda k: first_seen.get(k, len(first_seen))):
        members.setdefault(groups.find(key), []).append(key)
    for keys in members.values():
        best = min(keys, key=lambda k: (k not in inventory_rank, first_seen.get(k, len(first_seen)), -weight[k]))
        name = ident.canonical.get(best, best)
        for k in keys:
            if k != best:
                ident.name_rule[k] = rules.get(k, SYNONYM_RULE)
        ident.synonyms[name] = [ident.canonical.get(k, k) for k in keys if k != best]
        ident.order.append(name)
        for k in keys:
            ident.canonical[k] = name
    return ident


def _groups_of_holds(holds: Iterable[HoldNames]) -> _Groups:
    groups = _Groups()
    for hold in holds:
        for key in hold.names:
            groups.add(key)
    return groups


def canonical_rows(
    rows: Sequence[StreamRow], identity: Identity, counts: Counter[str] | None = None
) -> list[StreamRow]:
    """``rows`` with every object under its canonical name; a renamed row records why (and is counted)."""
    out: list[StreamRow] = []
    for row in rows:
        name = identity.name_of(row.object)
        if name == row.object or row.object is None:
            out.append(row)
            continue
        rule = identity.name_rule.get(_key(row.object), SYNONYM_RULE)
        out.append(with_rule(row, rule, counts, object=name))
    return out


# ------------------------------------------------------------------------------------------ after aggregation
def _row_at(rows: Sequence[StreamRow], frame: int, kinds: Sequence[str]) -> int | None:
    """Index of the row of one of ``kinds`` containing ``frame`` (else the row containing it, else None)."""
    hit = None
    for i, row in enumerate(rows):
        if row.start_frame <= frame < row.end_frame:
            if row.kind in kinds:
                return i
            hit = i
    return hit


def _overlap(a: StreamRow, lo: int, hi: int) -> int:
    return max(0, min(a.end_frame, hi) - max(a.start_frame, lo))


def _grasp_while_holding(
    rows: list[StreamRow], track: PossessionTrack | None, counts: Counter[str] | None
) -> list[StreamRow]:
    """A grasp row inside a hold that began before it, with no grasp close in the row, is a hold."""
    if track is None or not track.classified:
        return rows
    out = []
    for row in rows:
        hold = track.hold_at(row.start_frame)
        grasps = [e for e in row.gripper_events if e.kind == "close" and e.role in ("grasp", "missed_grasp", None)]
        if (
            row.kind == "grasp"
            and not row.missed_grasp
            and hold is not None
            and hold.start_frame < row.start_frame
            and row.end_frame <= hold.end_frame
            and not grasps
        ):
            row = with_rule(row, GRASP_WHILE_HOLDING_RULE, counts, kind="hold", event="OTHERS")
        out.append(row)
    return out


def _hold_of(row: StreamRow, identity: Identity, arm: str) -> HoldNames | None:
    """The hold of ``arm`` a row acts on: the one a grasp row starts or a release row ends, else the one that
    covers more than half of the row."""
    for hold in identity.holds:
        h = hold.hold
        if hold.arm != arm:
            continue
        if row.kind == "grasp" and row.start_frame <= h.start_frame < row.end_frame:
            return hold
        if row.kind == "release" and row.start_frame <= h.end_frame <= row.end_frame and h.end_frame > h.start_frame:
            return hold
        if _overlap(row, h.start_frame, h.end_frame) * 2 > row.end_frame - row.start_frame:
            return hold
    return None


def _idle_while_holding(
    rows: list[StreamRow], track: PossessionTrack | None, identity: Identity, arm: str, counts: Counter[str] | None
) -> list[StreamRow]:
    """An idle row throughout which the gripper holds something is a hold (the kinematics decide whether)."""
    if track is None or not track.classified:
        return rows
    held = track.held_mask()
    out = []
    for row in rows:
        if row.kind == "idle" and held[row.start_frame : row.end_frame].all():
            hold = _hold_of(row, identity, arm)
            obj = identity.hold_object(hold) if hold is not None else None
            row = with_rule(
                row, IDLE_WHILE_HOLDING_RULE, counts, kind="hold", event="OTHERS", verbs=("hold",), object=obj
            )
        out.append(row)
    return out


def _rows_name_their_hold(
    rows: list[StreamRow], identity: Identity, arm: str, counts: Counter[str] | None
) -> list[StreamRow]:
    """Grasp, hold and release rows inside a hold carry the hold's one name (a row the event cut made from an
    answer about another object inside the hold is renamed, ``consistency:name-change``)."""
    out = []
    for row in rows:
        hold = _hold_of(row, identity, arm) if row.kind in _HELD_KINDS and not row.missed_grasp else None
        name = identity.hold_object(hold) if hold is not None else None
        if name is not None and row.object != name:
            if _named(row.object):
                row = with_rule(row, NAME_CHANGE_RULE, counts, object=name)
            else:
                row = replace(row, object=name)
        out.append(row)
    return out


def _mark(
    streams: dict[str, list[StreamRow]],
    arm: str,
    index: int,
    *,
    composition: Literal["handover", "bimanual"],
    role: Literal["give", "receive"] | None,
    partner: tuple[Literal["left", "right"], int] | None,
    obj: str | None,
    flags: tuple[str, ...] = (),
) -> None:
    row = streams[arm][index]
    named = obj if obj is not None and row.kind in _HELD_KINDS and row.object in (None, UNNAMED_OBJECT) else row.object
    streams[arm][index] = replace(
        row,
        composition=composition,
        role=role,
        partner=partner,
        object=named,
        flags=tuple(dict.fromkeys((*row.flags, *flags))),
    )


def _match(
    rows_a: Sequence[StreamRow], mine_a: Sequence[int], rows_b: Sequence[StreamRow], mine_b: Sequence[int]
) -> list[tuple[int | None, int | None]]:
    """One-to-one partners between two arms' rows of a bimanual act: rows of the same kind that overlap most
    first, then any overlapping rows; a row left over gets no partner (``(i, None)`` or ``(None, j)``)."""
    scored = sorted(
        (
            (rows_a[i].kind == rows_b[j].kind, _overlap(rows_a[i], rows_b[j].start_frame, rows_b[j].end_frame), i, j)
            for i in mine_a
            for j in mine_b
        ),
        reverse=True,
    )
    pairs: list[tuple[int | None, int | None]] = []
    free_a, free_b = set(mine_a), set(mine_b)
    for same, overlap, i, j in scored:
        if i in free_a and j in free_b and (same or overlap > 0):
            pairs.append((i, j))
            free_a.discard(i)
            free_b.discard(j)
    pairs += [(i, None) for i in sorted(free_a)] + [(None, j) for j in sorted(free_b)]
    return pairs


def _compose_pairs(
    streams: dict[str, list[StreamRow]], identity: Identity, flags: Counter[str]
) -> list[tuple[str, str | None, int, int]]:
    """Mark the composed rows; returns ``(kind, object, start, end)`` of every act, for the base rows."""
    acts: list[tuple[str, str | None, int, int]] = []
    for pair in identity.pairs:
        if pair.kind is None:
            continue
        obj = identity.hold_object(pair.first) or identity.hold_object(pair.second)
        a, b = pair.first, pair.second
        if pair.kind == "handover":
            give = _row_at(streams[a.arm], a.hold.end_frame, ("release",))
            take = _row_at(streams[b.arm], b.hold.start_frame, ("grasp",))
            if give is None or take is None:
                continue
            if streams[a.arm][give].composition is not None or streams[b.arm][take].composition is not None:
                continue  # a row acts in one composition only (the first in time)
            extra: tuple[str, ...] = ()
            if not pair.overlap:
                extra = (FLAG_HANDOVER_WITHOUT_OVERLAP,)
                flags[f"flag:{FLAG_HANDOVER_WITHOUT_OVERLAP}"] += 1
            _mark(
                streams, a.arm, give, composition="handover", role="give", partner=(b.arm, take), obj=obj, flags=extra
            )
            _mark(
                streams,
                b.arm,
                take,
                composition="handover",
                role="receive",
                partner=(a.arm, give),
                obj=obj,
                flags=extra,
            )
            acts.append(
                (
                    "handover",
                    obj,
                    min(a.hold.end_frame, b.hold.start_frame),
                    max(a.hold.end_frame, b.hold.start_frame) + 1,
                )
            )
            continue
        lo = min(a.hold.start_frame, b.hold.start_frame)
        hi = max(a.hold.end_frame, b.hold.end_frame)
        mine = {
            h.arm: [
                i
                for i, r in enumerate(streams[h.arm])
                if r.kind in _HELD_KINDS
                and r.composition is None
                and _overlap(r, h.hold.start_frame, h.hold.end_frame + 1) > 0
            ]
            for h in (a, b)
        }
        for i, j in _match(streams[a.arm], mine[a.arm], streams[b.arm], mine[b.arm]):
            if i is not None and j is not None:
                _mark(streams, a.arm, i, composition="bimanual", role=None, partner=(b.arm, j), obj=obj)
                _mark(streams, b.arm, j, composition="bimanual", role=None, partner=(a.arm, i), obj=obj)
            elif i is not None:
                _mark(streams, a.arm, i, composition="bimanual", role=None, partner=None, obj=obj)
            elif j is not None:
                _mark(streams, b.arm, j, composition="bimanual", role=None, partner=None, obj=obj)
        acts.append(("bimanual", obj, lo, hi))
    return acts


def _spans(identity: Identity, times: FloatArray, n_frames: int) -> tuple[HolderSpan, ...]:
    """The holder intervals per object: left, right or both.

    Holds never named are one object only with the holds they are paired with (two unnamed things held at
    once by both hands are not "both" unless they were handed over or shared).
    """
    unnamed = _Groups()
    for pair in identity.pairs:
        unnamed.union(str(id(pair.first)), str(id(pair.second)))
    by_object: dict[tuple[str | None, str], dict[str, np.ndarray]] = {}
    for hold in identity.holds:
        obj = identity.hold_object(hold)
        key = (obj, "" if obj is not None else unnamed.find(str(id(hold))))
        masks = by_object.setdefault(key, {arm: np.zeros(n_frames, dtype=bool) for arm in _ARMS})
        masks[hold.arm][hold.hold.start_frame : hold.hold.end_frame] = True
    out: list[HolderSpan] = []
    for (obj, _), masks in by_object.items():
        code = masks["left"].astype(np.int8) + 2 * masks["right"].astype(np.int8)
        edges = np.flatnonzero(np.diff(code)) + 1
        bounds = [0, *edges.tolist(), n_frames]
        for s, e in itertools.pairwise(bounds):
            c = int(code[s])
            if c == 0:
                continue
            holder: Holder = "left" if c == 1 else "right" if c == 2 else "both"
            out.append(HolderSpan(obj, holder, s, e, float(times[s]), float(times[e])))
    out.sort(key=lambda h: (h.start_frame, h.object or ""))
    return tuple(out)


_ARM_NAME = {"left": "Left arm", "right": "Right arm"}
#: At most this many verbs of the merged phases name an arm row's action in its description.
_MAX_VERBS = 3
_TURNS = {"turn_left": "turns left", "turn_right": "turns right"}
#: Gripper events an arm row's description mentions beside its action.
_ASIDES = {"relax": "the hand relaxes (closes on nothing)", "regrasp": "it regrasps"}


def describe_arm_row(row: StreamRow) -> str:
    """One sentence about one arm row from that arm's own verbs and object (design §4.1, item 6).

    ``"Left arm: reach toward, then pick up the cup."``, the object after the verb that names the row's class
    (``"release the cup, then retract"``); a handover adds whom the object goes to or comes from, a bimanual row
    that the other arm acts with it; a missed grasp keeps its own description.
    """
    if row.missed_grasp:
        return row.description
    first: dict[str, float] = {}
    for e in row.gripper_events:
        if e.role in _ASIDES:
            first.setdefault(e.role, e.t_s)  # a regrasp's open and close: one mention
    aside = "; " + ", ".join(f"{_ASIDES[role]} at {t:.2f} s" for role, t in first.items()) if first else ""
    if row.kind == "idle":
        return f"{_ARM_NAME.get(row.stream, row.stream)}: idle{aside}."
    by_class: dict[str, str] = {}
    for verb in (v.strip() for v in row.verbs if v.strip()):
        kind, known = canonical_class(verb, "OTHERS")
        by_class.setdefault(kind if known else verb, verb)  # one verb per class: "pick up", not "pick up, grab"
    verbs = (list(by_class.values()) or [row.kind])[:_MAX_VERBS]
    if row.object is not None:
        # the object follows the verb that names the row's class ("release the cup, then retract")
        main = next((i for i, v in enumerate(verbs) if canonical_class(v, "OTHERS")[0] == row.kind), len(verbs) - 1)
        verbs[main] += f" the {row.object}" if row.object != UNNAMED_OBJECT else " an unnamed object"
    text = ", then ".join(verbs)
    other = "right arm" if row.stream == "left" else "left arm"
    if row.composition == "handover" and row.role == "give":
        text += f", handing it to the {other}"
    elif row.composition == "handover":
        text += f", taking it from the {other}"
    elif row.composition == "bimanual":
        text += f", together with the {other}"
    return f"{_ARM_NAME.get(row.stream, row.stream)}: {text}{aside}."


def describe_base_row(row: StreamRow) -> str:
    """What the robot as a whole does in one base row: ``"The robot drives forward toward the kitchen."``."""
    if row.kind == "idle":
        return "The robot's base stays in place."
    if row.kind == "turn":
        what = _TURNS.get(row.direction or "", "turns")
    else:
        what = f"drives {row.direction}" if row.direction else "drives"
    where = f" toward the {row.object}" if row.object else ""
    return f"The robot {what}{where}."


def _base_descriptions(
    rows: list[StreamRow], acts: Sequence[tuple[str, str | None, int, int]], *, moves: bool = True
) -> list[StreamRow]:
    out = []
    for row in rows:
        said = [describe_base_row(row) if moves else "The robot has no mobile base."]
        for kind, obj, lo, hi in acts:
            if min(row.end_frame, hi) > max(row.start_frame, lo):
                what = f"the {obj}" if obj and obj != UNNAMED_OBJECT else "an object"
                if kind == "handover":
                    said.append(f"The arms hand {what} from one to the other.")
                else:
                    said.append(f"Both arms carry {what} together.")
        out.append(replace(row, description=" ".join(dict.fromkeys(said))))
    return out


def compose(
    streams: Mapping[str, Sequence[StreamRow]],
    identity: Identity,
    tracks: Mapping[str, PossessionTrack],
    *,
    times: FloatArray,
    rules: Counter[str],
    inventory_source: str = "none",
    absent: Collection[str] = (),
) -> tuple[dict[str, list[StreamRow]], PossessionGraph]:
    """Steps 3–5 of the module docstring on the aggregated streams.

    Args:
        streams: the aggregated rows per stream (``base``, ``left``, ``right``).
        identity: what :func:`identify` found before the aggregation.
        tracks: per arm, its possession track.
        times: (T+1,) frame times with the episode end appended, seconds.
        rules: the aggregation's rule counter (new repairs are added; the possession contradictions are read).
        inventory_source: where the inventory came from (recorded in the graph).
        absent: the streams this robot does not have (``left``/``right`` arm, ``base``): their rows say so
            instead of describing an idle arm or a base that stays in place.

    Returns:
        The streams (arm rows composed, repaired and described; base rows described) and the graph.
    """
    out = {name: list(rows) for name, rows in streams.items()}
    for arm in _ARMS:
        if arm in out:
            repaired = _grasp_while_holding(out[arm], tracks.get(arm), rules)
            repaired = _idle_while_holding(repaired, tracks.get(arm), identity, arm, rules)
            repaired = _rows_name_their_hold(repaired, identity, arm, rules)
            out[arm] = merge_compatible(repaired, rules) if repaired != out[arm] else repaired
    flags: Counter[str] = Counter()
    acts = _compose_pairs(out, identity, flags) if all(arm in out for arm in _ARMS) else []
    for arm in _ARMS:
        if arm in out:
            if arm in absent:
                out[arm] = [replace(r, description=f"This robot has no {arm} arm.") for r in out[arm]]
            else:
                out[arm] = [replace(r, description=describe_arm_row(r)) for r in out[arm]]
    if "base" in out:
        out["base"] = _base_descriptions(out["base"], acts, moves="base" not in absent)
    consistency = {rule: rules[rule] for rule in CONSISTENCY_RULES if rules.get(rule)}
    if identity.same_object_contradictions:
        consistency[SAME_OBJECT_RULE] = identity.same_object_contradictions
    consistency.update(flags)
    n_frames = times.size - 1
    graph = PossessionGraph(
        objects=tuple(ObjectName(name, tuple(identity.synonyms.get(name, ()))) for name in identity.order),
        spans=_spans(identity, times, n_frames),
        inventory_source=inventory_source,
        consistency=consistency,
    )
    return out, graph
