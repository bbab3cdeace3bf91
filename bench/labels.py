"""Label streams against ground truth: raw per-phase rows versus aggregated rows (design §4).

Over the synthetic benchmark suite, with the offline kinematic reasoner, prints per stream the
row-boundary precision/recall/F1 at ±1 s and the time-weighted class accuracy for

- ``raw``: one row per phase, class from the lexicon (what the reasoner said, unmerged);
- ``SPEC rules``: design §4 merges and repairs only (no gripper-event cut, no own-activity cut);
- ``no own-edge cut``: the default without ending rows at each arm's own activity edges;
- ``aggregated``: the default aggregation (gripper-event cut, then the design §4 rules).

The scores come from :func:`phaselabel.evaluate.suite.score_labels` (each episode labelled by
:func:`phaselabel.label`). The ground truth is :func:`phaselabel.evaluate.truth.truth_stream_labels`:
the generator's motion primitives read in the rows' vocabulary (approach+grasp of one object is a
grasp row, release and the withdrawal after it one release row; base NAV split into navigate/turn).

    python bench/labels.py [--seeds 0,1,2] [--by-scenario]
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from phaselabel.config import AggregateConfig
from phaselabel.datasets.synthetic import (
    DEX3_LEFT_HAND,
    DEX3_RIGHT_HAND,
    DEX10_HAND,
    INSPIRE_HAND,
    POSSESSION_SCENARIOS,
    HandModel,
    benchmark_suite,
    generate,
)
from phaselabel.evaluate.possession import PossessionScore, possession_score
from phaselabel.evaluate.suite import RAW, SuiteConfig, score_labels, suite_episodes
from phaselabel.pipeline import label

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
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
