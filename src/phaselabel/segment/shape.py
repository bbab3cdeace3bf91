"""Duration-aware shaping (design §2.5): cluster short event-free runs, then absorb remaining short phases.

*Splits* (design §2.7) are frames where an arm's continuous motion changes sub-step: :func:`split_at`
starts a new phase there, and shaping keeps them as boundaries: equal neighbours are not merged across a
split, a cluster of short phases ends at one, and a short phase goes, among the neighbours of equal
priority, to the one it is not split from. A split disappears only when a short phase is absorbed across it.
"""

from __future__ import annotations

import heapq
from collections.abc import Collection, Iterable, Sequence

from phaselabel.segment.combine import ARM_LABELS, PhaseLabel, RawPhase, priority
from phaselabel.segment.gripper import GripperEvent

__all__ = ["absorb_short", "cluster_label", "cluster_short", "merge_equal", "shape_phases", "split_at"]


def _join(label: str, parts: Iterable[RawPhase]) -> tuple[frozenset[str], tuple[GripperEvent, ...]]:
    """Context and (time-ordered) events of phases merged under ``label``."""
    ctx: set[str] = set()
    events: list[GripperEvent] = []
    for p in parts:
        ctx |= p.context
        if p.label not in ("STABLE", label) and not (label == "BOTH" and p.label in ARM_LABELS):
            ctx.add(p.label)
        events.extend(p.events)
    ctx.discard(label)
    return frozenset(ctx), tuple(sorted(events, key=lambda e: (e.frame, e.arm)))


def _merged(label: PhaseLabel, parts: Sequence[RawPhase]) -> RawPhase:
    ctx, events = _join(label, parts)
    return RawPhase(parts[0].start, parts[-1].end, label, ctx, events)


def split_at(phases: Sequence[RawPhase], splits: Iterable[int]) -> list[RawPhase]:
    """Start a new phase at every split frame that lies strictly inside a phase (label, context kept).

    Events go with the part that contains their frame.
    """
    cuts = sorted(set(splits))
    out: list[RawPhase] = []
    k = 0
    for p in phases:
        while k < len(cuts) and cuts[k] <= p.start:
            k += 1
        start = p.start
        while k < len(cuts) and cuts[k] < p.end:
            c = cuts[k]
            out.append(RawPhase(start, c, p.label, p.context, tuple(e for e in p.events if start <= e.frame < c)))
            start = c
            k += 1
        if start == p.start:
            out.append(p)
        else:
            out.append(RawPhase(start, p.end, p.label, p.context, tuple(e for e in p.events if e.frame >= start)))
    return out


def merge_equal(phases: Sequence[RawPhase], splits: Collection[int] = ()) -> list[RawPhase]:
    """Merge adjacent phases that carry the same primary label (maximal runs), never across a split frame."""
    out: list[RawPhase] = []
    group: list[RawPhase] = []
    for p in phases:
        if group and (p.label != group[-1].label or p.start in splits):
            out.append(group[0] if len(group) == 1 else _merged(group[0].label, group))
            group = []
        group.append(p)
    if group:
        out.append(group[0] if len(group) == 1 else _merged(group[0].label, group))
    return out


def cluster_label(labels: Iterable[PhaseLabel]) -> PhaseLabel:
    """Label of a cluster: its highest-priority label; arm activity of both arms gives ``BOTH``."""
    present = set(labels)
    arms = present & ARM_LABELS
    if arms:
        return "BOTH" if "BOTH" in arms or arms == {"LEFT", "RIGHT"} else next(iter(arms))
    return max(present, key=priority)


def cluster_short(phases: Sequence[RawPhase], min_frames: int, splits: Collection[int] = ()) -> list[RawPhase]:
    """Step (a): each run of two or more consecutive short phases without events becomes one phase.

    The cluster carries :func:`cluster_label` of its members and the union of their
    contexts (member labels of lower priority join the context). A split frame ends a run.
    """
    out: list[RawPhase] = []
    run: list[RawPhase] = []

    def flush() -> None:
        if len(run) >= 2:
            out.append(_merged(cluster_label(p.label for p in run), run))
        else:
            out.extend(run)
        run.clear()

    for p in phases:
        if p.start in splits:
            flush()
        if p.n_frames < min_frames and not p.events:
            run.append(p)
        else:
            flush()
            out.append(p)
    flush()
    return merge_equal(out, splits)


def absorb_short(phases: Sequence[RawPhase], min_frames: int, splits: Collection[int] = ()) -> list[RawPhase]:
    """Step (b): absorb every remaining short phase into a neighbour, shortest first.

    The receiving neighbour is the one with the higher-priority label; on a tie the one
    not split from it (design §2.7), then the longer one, then the earlier one. Events move
    with the absorbed frames; the absorbed label joins the receiver's context unless it is
    ``STABLE``. Neighbours that end up with the same label are merged unless a split
    separates them. Stops when no phase is short or one phase is left.
    """
    ph: list[RawPhase | None] = list(phases)
    n = len(ph)
    prev = list(range(-1, n - 1))
    nxt = [*range(1, n), -1] if n else []
    heap = [(p.n_frames, p.start, i) for i, p in enumerate(phases) if p.n_frames < min_frames]
    heapq.heapify(heap)
    alive = n

    def unlink(i: int) -> None:
        nonlocal alive
        a, b = prev[i], nxt[i]
        if a >= 0:
            nxt[a] = b
        if b >= 0:
            prev[b] = a
        ph[i] = None
        alive -= 1

    while heap and alive > 1:
        length, start, i = heapq.heappop(heap)
        p = ph[i]
        if p is None or p.n_frames != length or p.start != start:
            continue  # stale entry
        cands = [j for j in (prev[i], nxt[i]) if j >= 0]
        target = max(cands, key=lambda j: _receiver_key(ph[j], p, splits))
        q = ph[target]
        assert q is not None
        parts = [q, p] if target == prev[i] else [p, q]
        ph[target] = _merged(q.label, parts)
        unlink(i)
        # the receiver may now touch a phase with the same label
        for j in (prev[target], nxt[target]):
            r, q2 = (ph[j] if j >= 0 else None), ph[target]
            if r is not None and q2 is not None and r.label == q2.label and max(r.start, q2.start) not in splits:
                pair = [r, q2] if j == prev[target] else [q2, r]
                ph[target] = _merged(q2.label, pair)
                unlink(j)
        q2 = ph[target]
        if q2 is not None and q2.n_frames < min_frames:
            heapq.heappush(heap, (q2.n_frames, q2.start, target))
    return [p for p in ph if p is not None]


def _receiver_key(q: RawPhase | None, p: RawPhase, splits: Collection[int]) -> tuple[int, bool, int, int]:
    """Sort key of a neighbour ``q`` that may absorb the short phase ``p`` (the largest key receives it)."""
    assert q is not None
    boundary = max(p.start, q.start)
    return (priority(q.label), boundary not in splits, q.n_frames, -q.start)


def shape_phases(phases: Sequence[RawPhase], min_frames: int, splits: Iterable[int] = ()) -> list[RawPhase]:
    """Both shaping steps: :func:`cluster_short` then :func:`absorb_short`; events are kept.

    Args:
        phases: dense, exclusive phases covering ``[0, T)``.
        min_frames: the minimum phase length, frames.
        splits: frames where continuous motion changes sub-step (design §2.7), kept as boundaries
            where shaping allows; a split inside a phase starts a new one (:func:`split_at`).
    """
    cut = frozenset(splits)
    parts = split_at(phases, cut) if cut else list(phases)
    return absorb_short(cluster_short(merge_equal(parts, cut), min_frames, cut), min_frames, cut)
