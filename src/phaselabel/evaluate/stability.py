"""Same-input stability of the reasoner (design §5, paper §V-A, Table I).

The same phases of the same episodes are reasoned R times; repeats are numbered 1..R (repeat 0 is the
normal ``reasoning.json`` run, so a stability run never reuses it). The repeat index is part of the
response-cache key, so each repeat asks the model again while everything else (phases, frames,
prompts, parameters) is identical; rerunning the same stability run is served from the cache.

Per phase and field the R values are classed as

* ``full``: all R equal;
* ``split``: all R different (the paper's hard three-way split for R = 3);
* ``majority``: anything in between (for R = 3: exactly two agree).

Fields (:data:`FIELDS`): ``base_target`` (the answer's ``nav_target``; by default only for phases in
which the base moves), per arm the raw ``verb`` (the text as answered), its normalised class
``verb_class`` (:func:`phaselabel.aggregate.lexicon.canonical_class`, the normalisation the aggregation
uses), ``object``, ``event``, and ``possession`` (what ``holding`` says the hand holds). The aggregate
rates pool every counted (phase, field) pair of the paper's fields (:data:`PAPER_FIELDS`: raw verbs);
``aggregate_normalised`` does the same with the verb classes in place of the raw verbs.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from phaselabel._shared.atomic import atomic_write_json, atomic_write_text
from phaselabel.aggregate.lexicon import canonical_class
from phaselabel.errors import ConfigError, PhaselabelError
from phaselabel.export.phases import read_phases
from phaselabel.export.reasoning import read_reasoning
from phaselabel.export.tables import format_table
from phaselabel.layout import episode_dir, reasoning_file_name
from phaselabel.reason.schema import PhaseAnswer

__all__ = [
    "FIELDS",
    "PAPER_FIELDS",
    "Agreement",
    "FieldCounts",
    "StabilityConfig",
    "StabilityReport",
    "answer_fields",
    "classify",
    "stability_counts",
    "stability_from_dir",
    "write_stability",
]

Agreement = Literal["full", "majority", "split"]

#: Every field counted, in table order.
FIELDS: tuple[str, ...] = (
    "base_target",
    "left_verb",
    "left_verb_class",
    "left_object",
    "left_event",
    "right_verb",
    "right_verb_class",
    "right_object",
    "right_event",
    "left_possession",
    "right_possession",
)
#: The fields of the paper's table (raw verbs); the aggregate rates pool these.
PAPER_FIELDS: tuple[str, ...] = tuple(f for f in FIELDS if not f.endswith("_verb_class"))
_NORMALISED_FIELDS: tuple[str, ...] = tuple(f for f in FIELDS if f not in ("left_verb", "right_verb"))
_NAMES = {
    "base_target": "base target",
    "left_verb": "left verb",
    "left_verb_class": "left verb (normalised)",
    "left_object": "left object",
    "left_event": "left event type",
    "right_verb": "right verb",
    "right_verb_class": "right verb (normalised)",
    "right_object": "right object",
    "right_event": "right event type",
    "left_possession": "left possession",
    "right_possession": "right possession",
}


@dataclass(frozen=True, kw_only=True)
class StabilityConfig:
    """Settings of a stability run.

    Attributes:
        repeats: R, the number of identical-input runs (>= 2); repeats are numbered 1..R.
        base_target: ``moving``: count ``base_target`` only for phases whose base moves (primary label
            ``NAV``, ``NAV`` in the context, or ``base_label`` ``NAV``); ``always``: for every phase.
    """

    repeats: int = 3
    base_target: Literal["moving", "always"] = "moving"

    def __post_init__(self) -> None:
        if isinstance(self.repeats, bool) or not isinstance(self.repeats, int) or self.repeats < 2:
            raise ConfigError(f"repeats must be an integer >= 2, got {self.repeats!r}")
        if self.base_target not in ("moving", "always"):
            raise ConfigError(f"base_target must be 'moving' or 'always', got {self.base_target!r}")

    @property
    def repeat_indices(self) -> tuple[int, ...]:
        """The repeat indices used: 1..R."""
        return tuple(range(1, self.repeats + 1))


def classify(values: Sequence[Hashable]) -> Agreement:
    """``full`` when all values are equal, ``split`` when all differ, else ``majority`` (needs >= 2 values)."""
    if len(values) < 2:
        raise ValueError(f"agreement needs at least 2 values, got {len(values)}")
    distinct = len(set(values))
    if distinct == 1:
        return "full"
    return "split" if distinct == len(values) else "majority"


def answer_fields(answer: PhaseAnswer) -> dict[str, str | None]:
    """The value of every field of :data:`FIELDS` in one answer (raw text; verb classes normalised)."""
    out: dict[str, str | None] = {"base_target": answer.nav_target}
    for arm in ("left", "right"):
        a = answer.left if arm == "left" else answer.right
        out[f"{arm}_verb"] = a.verb
        out[f"{arm}_verb_class"] = canonical_class(a.verb, a.event, contact=a.contact)[0]
        out[f"{arm}_object"] = a.object
        out[f"{arm}_event"] = a.event
    out["left_possession"] = answer.holding.left
    out["right_possession"] = answer.holding.right
    return out


@dataclass(frozen=True)
class FieldCounts:
    """Agreement counts of one field over phases (``full + majority + split`` phases were counted)."""

    full: int = 0
    majority: int = 0
    split: int = 0

    @property
    def n(self) -> int:
        """Phases counted."""
        return self.full + self.majority + self.split

    def rate(self, name: Agreement = "full") -> float | None:
        """Share of counted phases in class ``name``, fraction (None when nothing was counted)."""
        return int(getattr(self, name)) / self.n if self.n else None

    def __add__(self, other: FieldCounts) -> FieldCounts:
        return FieldCounts(self.full + other.full, self.majority + other.majority, self.split + other.split)

    def add(self, agreement: Agreement) -> FieldCounts:
        """These counts with one more phase of class ``agreement``."""
        return self + FieldCounts(**{agreement: 1})


def stability_counts(
    repeats: Sequence[Sequence[PhaseAnswer]], *, counted: Mapping[str, Sequence[bool]] | None = None
) -> dict[str, FieldCounts]:
    """Agreement counts per field for one episode.

    Args:
        repeats: ``repeats[r][p]``: the answer of repeat ``r`` for phase ``p``; every repeat has every phase.
        counted: per field, which phases count (default: every phase for every field).

    Returns:
        :class:`FieldCounts` per field of :data:`FIELDS`.

    Raises:
        ValueError: fewer than 2 repeats, or repeats of different lengths.
    """
    if len(repeats) < 2:
        raise ValueError(f"stability needs at least 2 repeats, got {len(repeats)}")
    n = len(repeats[0])
    if any(len(r) != n for r in repeats):
        raise ValueError(f"repeats have different phase counts: {[len(r) for r in repeats]}")
    counted = counted or {}
    counts = {f: FieldCounts() for f in FIELDS}
    for p in range(n):
        values = [answer_fields(r[p]) for r in repeats]
        for f in FIELDS:
            if f not in counted or counted[f][p]:
                counts[f] = counts[f].add(classify([v[f] for v in values]))
    return counts


def _pool(counts: Mapping[str, FieldCounts], fields: Sequence[str]) -> FieldCounts:
    return sum((counts[f] for f in fields), FieldCounts())


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100.0 * x:.1f}%"


@dataclass(frozen=True, kw_only=True)
class StabilityReport:
    """Agreement counts of a stability run.

    Attributes:
        repeats: the repeat indices compared.
        episodes: per episode index, the counts per field.
        failed: episodes left out (a repeat failed or is missing), with why.
    """

    repeats: tuple[int, ...]
    episodes: Mapping[int, Mapping[str, FieldCounts]]
    failed: Mapping[int, str] = field(default_factory=dict)

    @property
    def totals(self) -> dict[str, FieldCounts]:
        """Counts per field over every episode."""
        return {f: sum((counts[f] for counts in self.episodes.values()), FieldCounts()) for f in FIELDS}

    @property
    def aggregate(self) -> FieldCounts:
        """Every counted (phase, field) pair of :data:`PAPER_FIELDS` pooled (raw verbs)."""
        return _pool(self.totals, PAPER_FIELDS)

    @property
    def aggregate_normalised(self) -> FieldCounts:
        """The same with the normalised verb classes in place of the raw verbs."""
        return _pool(self.totals, _NORMALISED_FIELDS)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready document: counts and rates in total and per episode (rates are fractions)."""

        def block(counts: Mapping[str, FieldCounts]) -> dict[str, Any]:
            return {
                f: {
                    "full": c.full,
                    "majority": c.majority,
                    "split": c.split,
                    "phases": c.n,
                    "full_rate": c.rate("full"),
                    "split_rate": c.rate("split"),
                }
                for f, c in counts.items()
            }

        agg, norm = self.aggregate, self.aggregate_normalised
        return {
            "schema_version": 1,
            "repeats": list(self.repeats),
            "fields": block(self.totals),
            "aggregate": {"full_rate": agg.rate("full"), "split_rate": agg.rate("split"), "pairs": agg.n},
            "aggregate_normalised": {
                "full_rate": norm.rate("full"),
                "split_rate": norm.rate("split"),
                "pairs": norm.n,
            },
            "episodes": {str(i): block(c) for i, c in sorted(self.episodes.items())},
            "failed": {str(i): why for i, why in sorted(self.failed.items())},
        }

    def csv_text(self) -> str:
        """One CSV line per field in total (``episode`` = ``all``) and per episode."""
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(["episode", "field", "phases", "full", "majority", "split", "full_rate", "split_rate"])
        blocks: list[tuple[str, Mapping[str, FieldCounts]]] = [("all", self.totals)]
        blocks += [(str(i), c) for i, c in sorted(self.episodes.items())]
        for name, counts in blocks:
            for f, c in counts.items():
                rates = [("" if r is None else round(r, 6)) for r in (c.rate("full"), c.rate("split"))]
                writer.writerow([name, f, c.n, c.full, c.majority, c.split, *rates])
        return buf.getvalue()

    def format(self, *, per_episode: bool = False) -> str:
        """Printed tables: counts per field, the paper-style summary and (optionally) each episode's rates."""
        t = self.totals
        rows = [
            [_NAMES[f], str(c.n), str(c.full), str(c.majority), str(c.split), _pct(c.rate("full"))]
            for f, c in t.items()
        ]
        n_ep = len(self.episodes)
        blocks = [
            f"stability over {n_ep} episode(s), repeats {', '.join(map(str, self.repeats))}\n"
            + format_table(["field", "phases", "full", "majority", "split", "full agreement"], rows)
        ]

        def trio(arm: str) -> str:
            return " / ".join(_pct(t[f"{arm}_{k}"].rate("full")) for k in ("verb", "object", "event"))

        agg, norm = self.aggregate, self.aggregate_normalised
        paper = [
            ["base target", _pct(t["base_target"].rate("full"))],
            ["left verb / object / event type", trio("left")],
            ["right verb / object / event type", trio("right")],
            [
                "left / right possession",
                f"{_pct(t['left_possession'].rate('full'))} / {_pct(t['right_possession'].rate('full'))}",
            ],
            ["aggregate (full)", _pct(agg.rate("full"))],
            ["aggregate (hard split)", _pct(agg.rate("split"))],
            ["aggregate, normalised verbs (full)", _pct(norm.rate("full"))],
            ["aggregate, normalised verbs (hard split)", _pct(norm.rate("split"))],
        ]
        blocks.append("full-agreement rates (paper Table I layout)\n" + format_table(["schema field", "rate"], paper))
        if per_episode:
            header = ["episode", *(_NAMES[f] for f in PAPER_FIELDS), "aggregate", "hard split"]
            ep_rows = []
            for i, c in sorted(self.episodes.items()):
                pooled = _pool(c, PAPER_FIELDS)
                ep_rows.append(
                    [
                        str(i),
                        *(_pct(c[f].rate("full")) for f in PAPER_FIELDS),
                        _pct(pooled.rate("full")),
                        _pct(pooled.rate("split")),
                    ]
                )
            blocks.append("full-agreement rates per episode\n" + format_table(header, ep_rows))
        if self.failed:
            blocks.append("left out: " + "; ".join(f"episode {i}: {why}" for i, why in sorted(self.failed.items())))
        return "\n\n".join(blocks)


def _counted_fields(phases: Sequence[Any], config: StabilityConfig) -> dict[str, list[bool]]:
    if config.base_target == "always":
        return {}
    moving = []
    for p in phases:
        extra = p.model_extra or {}
        context = getattr(p, "context", None) or extra.get("context") or ()
        moving.append(p.label == "NAV" or "NAV" in context or extra.get("base_label") == "NAV")
    return {"base_target": moving}


def stability_from_dir(
    out_dir: str | os.PathLike[str],
    *,
    indices: Sequence[int] | None = None,
    config: StabilityConfig | None = None,
) -> StabilityReport:
    """Count agreement from the ``reasoning_repeat{K}.json`` files (K = 1..R) of every episode folder.

    Args:
        out_dir: the folder ``reason --repeat K`` (or :func:`phaselabel.run.run_stability`) wrote.
        indices: only these episodes (default: every ``episode_XXXXXX`` folder).
        config: repeats and the base-target rule.

    Returns:
        The counts; an episode with a missing repeat, or whose repeats describe different phases, is
        left out and listed in ``failed``.

    Raises:
        PhaselabelError: no episode has every repeat.
    """
    cfg = config or StabilityConfig()
    root = Path(out_dir)
    if indices is None:
        found = []
        for d in sorted(root.glob("episode_*")):
            try:
                found.append(int(d.name.removeprefix("episode_")))
            except ValueError:
                continue
        indices = found
    episodes: dict[int, dict[str, FieldCounts]] = {}
    failed: dict[int, str] = {}
    for index in indices:
        folder = episode_dir(root, index)
        paths = [folder / reasoning_file_name(k) for k in cfg.repeat_indices]
        missing = [p.name for p in paths if not p.is_file()]
        if missing:
            failed[index] = f"missing {', '.join(missing)}"
            continue
        docs = [read_reasoning(p) for p in paths]
        spans = [[(p.index, p.start_frame, p.end_frame) for p in d.phases] for d in docs]
        if any(s != spans[0] for s in spans):
            failed[index] = "the repeats describe different phases (segmentation changed between repeats)"
            continue
        phase_path = folder / "phases.json"
        # phases.json has the context (NAV during arm phases); without it the reasoning's labels decide
        phases: Sequence[Any] = read_phases(phase_path).phases if phase_path.is_file() else docs[0].phases
        if [(p.index, p.start_frame, p.end_frame) for p in phases] != spans[0]:
            failed[index] = f"{phase_path} lists other phases than the reasoning files"
            continue
        counted = _counted_fields(phases, cfg)
        episodes[index] = stability_counts([[p.answer for p in d.phases] for d in docs], counted=counted)
    if not episodes:
        detail = "; ".join(f"episode {i}: {w}" for i, w in sorted(failed.items())) or "no episode folders"
        raise PhaselabelError(f"{root}: no episode has every stability repeat ({detail})")
    return StabilityReport(repeats=cfg.repeat_indices, episodes=episodes, failed=failed)


def write_stability(report: StabilityReport, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write ``stability.json``, ``stability.csv`` and ``stability.txt`` (with the per-episode table)."""
    out = Path(out_dir)
    return [
        atomic_write_json(out / "stability.json", report.to_dict()),
        atomic_write_text(out / "stability.csv", report.csv_text()),
        atomic_write_text(out / "stability.txt", report.format(per_episode=True) + "\n"),
    ]
