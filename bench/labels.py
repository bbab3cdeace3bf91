"""Label streams against ground truth: raw per-phase rows versus aggregated rows (SPEC §4).

Over the synthetic benchmark suite, with the offline kinematic reasoner, prints per stream the
row-boundary precision/recall/F1 at ±1 s and the time-weighted class accuracy for

- ``raw``: one row per phase, class from the lexicon (what the reasoner said, unmerged);
- ``SPEC rules``: SPEC §4 merges and repairs only (no gripper-event cut);
- ``aggregated``: the default aggregation (gripper-event cut, then the SPEC §4 rules).

The ground truth is :func:`phaselabel.evaluate.truth.truth_stream_labels`: the generator's motion
primitives read in the rows' vocabulary (approach+grasp of one object is a grasp row, release and
the withdrawal after it one release row; base NAV split into navigate/turn).

    python bench/labels.py [--seeds 0,1,2] [--by-scenario]
"""

from __future__ import annotations

import argparse
import dataclasses
from collections import defaultdict
from collections.abc import Sequence
from types import SimpleNamespace
from typing import Any

from phaselabel.aggregate.streams import aggregate, raw_class
from phaselabel.config import AggregateConfig
from phaselabel.datasets.synthetic import benchmark_suite, generate
from phaselabel.evaluate.boundaries import BoundaryScore, boundary_score
from phaselabel.evaluate.compare import class_accuracy
from phaselabel.evaluate.truth import truth_stream_labels
from phaselabel.reason.backends.kinematic import kinematic_answer
from phaselabel.reason.evidence import build_evidence
from phaselabel.reason.schema import PhaseAnswer
from phaselabel.segment import segment_episode

MARGIN_S = 1.0
STREAMS = ("left", "right", "base")
MODES = ("raw", "SPEC rules", "aggregated")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1,2", help="suite seeds (comma separated)")
    parser.add_argument("--by-scenario", action="store_true", help="also print class accuracy per scenario")
    args = parser.parse_args(argv)
    seeds = tuple(int(s) for s in args.seeds.split(","))
    suite = benchmark_suite(seeds=seeds)
    scores = {(m, s): BoundaryScore(MARGIN_S, 0, 0, 0) for m in MODES for s in STREAMS}
    hits: dict[tuple[str, str], int] = defaultdict(int)
    per_scenario: dict[tuple[str, str, str], list[int]] = defaultdict(lambda: [0, 0])
    frames_total = dict.fromkeys(STREAMS, 0)
    configs = {"SPEC rules": AggregateConfig(split_at_events=False), "aggregated": AggregateConfig()}
    for scenario, seed, fps in suite:
        item = generate(scenario, seed=seed, fps=fps)
        ep, truth = item.episode, item.truth
        seg = segment_episode(ep)
        answers: list[PhaseAnswer] = []
        prev: PhaseAnswer | None = None
        for ev in build_evidence(ep, seg):
            prev = kinematic_answer(dataclasses.replace(ev, previous=prev))
            answers.append(prev)
        provenance = [["kinematic"]] * len(answers)
        rows_by_mode = {
            mode: aggregate(
                seg.phases, answers, provenance, seg.events, timestamps=ep.timestamps, fps=ep.fps, config=cfg
            ).streams
            for mode, cfg in configs.items()
        }
        t, n = ep.timestamps, ep.n_frames
        truth_rows = truth_stream_labels(truth)
        for stream in STREAMS:
            gt = truth_rows[stream]
            raw = [
                SimpleNamespace(start_s=p.start_s, end_s=p.end_s, kind=raw_class(stream, p, a)[0])
                for p, a in zip(seg.phases, answers, strict=True)
            ]
            predicted: dict[str, Sequence[Any]] = {
                "raw": raw,
                **{mode: streams[stream] for mode, streams in rows_by_mode.items()},
            }
            for mode, rows in predicted.items():
                bounds = [r.start_s for r in rows][1:]
                scores[(mode, stream)] += boundary_score(bounds, [iv.start_s for iv in gt][1:], MARGIN_S)
                # every frame of a synthetic episode lasts 1/fps: accuracy × frames counts the right ones
                acc = class_accuracy(rows, gt, t)
                agree = round((acc or 0.0) * n)
                hits[(mode, stream)] += agree
                cell = per_scenario[(scenario, mode, stream)]
                cell[0] += agree
                cell[1] += n
            frames_total[stream] += n
    print(f"suite: {len(suite)} episodes (seeds {seeds}, 15/30 Hz), kinematic reasoner")
    print(f"| stream | rows | P/R/F1 ±{MARGIN_S:g} s | class accuracy (time-weighted) |")
    print("|---|---|---|---|")
    for stream in STREAMS:
        for mode in MODES:
            b = scores[(mode, stream)]
            acc = hits[(mode, stream)] / frames_total[stream]
            print(f"| {stream} | {mode} | {b.precision:.3f}/{b.recall:.3f}/{b.f1:.3f} | {acc:.3f} |")
    if args.by_scenario:
        print()
        print("| scenario | " + " | ".join(f"{s} raw / agg" for s in STREAMS) + " |")
        print("|---|" + "---|" * len(STREAMS))
        for scenario in dict.fromkeys(sc for sc, _, _ in suite):
            cells = []
            for stream in STREAMS:
                r = per_scenario[(scenario, "raw", stream)]
                a = per_scenario[(scenario, "aggregated", stream)]
                cells.append(f"{r[0] / r[1]:.3f} / {a[0] / a[1]:.3f}")
            print(f"| {scenario} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
