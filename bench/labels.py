"""Label streams against ground truth: raw per-phase rows versus aggregated rows (design §4).

Over the synthetic benchmark suite, with the offline kinematic reasoner, prints per stream the
row-boundary precision/recall/F1 at ±1 s and the time-weighted class accuracy for

- ``raw``: one row per phase, class from the lexicon (what the reasoner said, unmerged);
- ``SPEC rules``: design §4 merges and repairs only (no gripper-event cut, no own-activity cut);
- ``no own-edge cut``: the default without ending rows at each arm's own activity edges;
- ``aggregated``: the default aggregation (gripper-event cut, then the design §4 rules).

The scores come from :func:`phaselabel.evaluate.suite.score_labels` (each episode labelled by
:func:`phaselabel.label`).

Then, across the streams (design §4.1), with the scripted model of :mod:`phaselabel.testing.scripted`
making every slip once per episode where it can (synonyms, a name change inside a hold, a wrong
``same_object``, a release of nothing held; the object lists name each object twice): composed rows
(handover give/receive, bimanual) against the truth at ±0.5 s with partner and object; objects named once;
the contradictions found and repaired per rule, and those left flagged; class accuracy per scenario with
the scripted model. The ground truth is :func:`phaselabel.evaluate.truth.truth_stream_labels`:
the generator's motion primitives read in the rows' vocabulary (approach+grasp of one object is a
grasp row, release and the withdrawal after it one release row; base NAV split into navigate/turn).

    python bench/labels.py [--seeds 0,1,2] [--by-scenario] [--no-composition]
"""

from __future__ import annotations

import argparse
import dataclasses
from collections import Counter
from collections.abc import Sequence

from phaselabel.config import AggregateConfig
from phaselabel.datasets.synthetic import (
    DEX3_LEFT_HAND,
    DEX3_RIGHT_HAND,
    DEX10_HAND,
    INSPIRE_HAND,
    POSSESSION_SCENARIOS,
    HandModel,
    SyntheticEpisode,
    benchmark_suite,
    generate,
)
from phaselabel.evaluate.composition import CompositionScore, composition_score, object_names
from phaselabel.evaluate.possession import PossessionScore, possession_score
from phaselabel.evaluate.suite import RAW, SuiteConfig, score_labels, suite_episodes
from phaselabel.pipeline import label
from phaselabel.testing.scripted import ScriptedBackend, slips_for, with_synonyms

STREAMS = ("left", "right", "base")
#: What closes at the end of the arms: parallel grippers, or one of the dexterous hands the generator models.
LAYOUTS: dict[str, HandModel | dict[str, HandModel] | None] = {
    "parallel grippers": None,
    "Inspire hands (6 joints)": INSPIRE_HAND,
    "Dex3 hands (7 joints)": {"left": DEX3_LEFT_HAND, "right": DEX3_RIGHT_HAND},
    "10-joint hands": DEX10_HAND,
}
AGGREGATIONS = {
    "SPEC rules": AggregateConfig(split_at_events=False, end_at_own_activity=False),
    "no own-edge cut": AggregateConfig(end_at_own_activity=False),
    "aggregated": AggregateConfig(),
}
MODES = (RAW, *AGGREGATIONS)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1,2", help="suite seeds (comma separated)")
    parser.add_argument("--by-scenario", action="store_true", help="also print class accuracy per scenario")
    parser.add_argument("--no-composition", action="store_true", help="skip the composition tables")
    args = parser.parse_args(argv)
    seeds = tuple(int(s) for s in args.seeds.split(","))
    items = suite_episodes(seeds=seeds)
    result = score_labels(items, aggregations=AGGREGATIONS, suite=SuiteConfig())
    print(f"suite: {len(items)} episodes (seeds {seeds}, 15/30 Hz), kinematic reasoner")
    print(f"| stream | rows | P/R/F1 ±{result.margin_s:g} s | class accuracy (time-weighted) |")
    print("|---|---|---|---|")
    for stream in STREAMS:
        for mode in MODES:
            total = result.totals[(mode, stream)]
            b = total.boundaries
            print(f"| {stream} | {mode} | {b.precision:.3f}/{b.recall:.3f}/{b.f1:.3f} | {total.accuracy:.3f} |")
    if args.by_scenario:
        print()
        print("| scenario | " + " | ".join(f"{s} raw / agg" for s in STREAMS) + " |")
        print("|---|" + "---|" * len(STREAMS))
        for scenario in dict.fromkeys(i.truth.scenario for i in items):
            cells = []
            for stream in STREAMS:
                r = result.by_scenario[(scenario, RAW, stream)]
                a = result.by_scenario[(scenario, "aggregated", stream)]
                cells.append(f"{r.accuracy:.3f} / {a.accuracy:.3f}")
            print(f"| {scenario} | " + " | ".join(cells) + " |")
    print()
    print(f"hands: seeds {seeds}, 15/30 Hz, aggregated rows; the same scripts with grippers or with hands")
    print(
        "| arms end in | episodes | left F1 / acc. | right F1 / acc. | releases of nothing | grasps of nothing "
        "| rows at true events |"
    )
    print("|---|---|---|---|---|---|---|")
    sets = {
        "suite": list(benchmark_suite(seeds=seeds)),
        "+".join(POSSESSION_SCENARIOS): [
            (s, seed, fps) for s in POSSESSION_SCENARIOS for seed in seeds for fps in (15.0, 30.0)
        ],
    }
    for name, hand in LAYOUTS.items():
        for set_name, specs in sets.items():
            layout_items = [generate(s, seed=seed, fps=fps, hand=hand) for s, seed, fps in specs]
            scores = score_labels(layout_items, suite=SuiteConfig())
            held = sum((possession_score(label(i.episode).streams, i.truth) for i in layout_items), PossessionScore())
            cells = []
            for arm in ("left", "right"):
                total = scores.totals[("aggregated", arm)]
                cells.append(f"{total.boundaries.f1:.3f} / {total.accuracy:.3f}")
            print(
                f"| {name} | {set_name} | {cells[0]} | {cells[1]} | {held.releases_of_nothing} | "
                f"{held.grasps_of_nothing} | {held.events_right}/{held.events} ({held.right_rate:.3f}) |"
            )
    if not args.no_composition:
        composition_tables(seeds)
    return 0


#: The scenarios in which both arms act on one object (or work side by side).
COMPOSED = ("handover", "bimanual_lift", "async_bimanual", "kitchen")


def _with_synonyms(item: SyntheticEpisode) -> SyntheticEpisode:
    episode = dataclasses.replace(item.episode, objects=with_synonyms(item.episode.objects))
    return dataclasses.replace(item, episode=episode)


def composition_tables(seeds: Sequence[int]) -> None:
    """Print the composition, naming and consistency tables (scripted model with slips)."""
    items = [
        _with_synonyms(generate(s, seed=seed, fps=fps)) for s in COMPOSED for seed in seeds for fps in (15.0, 30.0)
    ]
    total = CompositionScore()
    found: Counter[str] = Counter()
    flagged: Counter[str] = Counter()
    one_name = objects = extra_names = 0
    for item in items:
        labels = label(item.episode, ScriptedBackend(item.truth, slips_for(item.truth)))
        total += composition_score(labels.streams, item.truth)
        found.update({k: v for k, v in labels.graph.consistency.items() if not k.startswith("flag:")})
        for rows in labels.streams.values():
            for row in rows:
                flagged.update(row.flags)
        for names in object_names(labels.streams, item.truth).values():
            objects += 1
            one_name += len(names) == 1
            extra_names += max(0, len(names) - 1)
    print()
    print(f"composition: {', '.join(COMPOSED)}; seeds {tuple(seeds)}, 15/30 Hz; {len(items)} episodes")
    print("scripted model with slips (synonyms, a name change in a hold, a wrong same_object, a release of nothing)")
    print("| composed rows (handover give/receive, bimanual) | P / R / F1 ±0.5 s | true objects named once |")
    print("|---|---|---|")
    print(
        f"| {total.hits} hits, {total.predicted} predicted, {total.true} true | "
        f"{total.precision:.3f} / {total.recall:.3f} / {total.f1:.3f} | {one_name}/{objects} "
        f"({extra_names} extra names) |"
    )
    print()
    print("| contradiction rule | found and repaired | left flagged for review |")
    print("|---|---|---|")
    for rule, n in sorted(found.items()):
        print(f"| {rule} | {n} | 0 |")
    for flag, n in sorted(flagged.items()):
        print(f"| flag: {flag} | 0 | {n} |")
    print(f"| total | {sum(found.values())} | {sum(flagged.values())} |")
    suite = suite_episodes(seeds=seeds)
    scripted = score_labels(
        [_with_synonyms(i) for i in suite],
        suite=SuiteConfig(),
        backend=lambda item: ScriptedBackend(item.truth, slips_for(item.truth)),
    )
    print()
    print("class accuracy per scenario, scripted model with slips (time-weighted, aggregated rows)")
    print("| scenario | left | right | base |")
    print("|---|---|---|---|")
    for scenario in dict.fromkeys(i.truth.scenario for i in suite):
        cells = [f"{scripted.by_scenario[(scenario, 'aggregated', s)].accuracy:.3f}" for s in STREAMS]
        print(f"| {scenario} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    raise SystemExit(main())
