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

import numpy as np
from numpy.typing import NDArray

from phaselabel.aggregate.lexicon import base_class, canonical_class
from phaselabel.aggregate.streams import aggregate
from phaselabel.config import AggregateConfig
from phaselabel.datasets.synthetic import benchmark_suite, generate
from phaselabel.evaluate.boundaries import BoundaryScore, boundary_score
from phaselabel.evaluate.truth import truth_stream_labels
from phaselabel.reason.backends.kinematic import kinematic_answer
from phaselabel.reason.evidence import build_evidence
from phaselabel.reason.schema import PhaseAnswer
from phaselabel.segment import Phase, segment_episode

MARGIN_S = 1.0
STREAMS = ("left", "right", "base")
MODES = ("raw", "SPEC rules", "aggregated")


def _per_frame(starts: Sequence[int], ends: Sequence[int], kinds: Sequence[str], n: int) -> NDArray[np.str_]:
    out = np.full(n, "idle", dtype=object)
    for s, e, k in zip(starts, ends, kinds, strict=True):
        out[s:e] = k
    return out.astype(str)


def _raw_kind(stream: str, phase: Phase, answer: PhaseAnswer) -> str:
    if stream == "base":
        direction = phase.motion.get("base", {}).get("direction")
        moving = phase.base_label == "NAV"
        return base_class(answer.nav_target, moving, direction if isinstance(direction, str) else None)[0]
    a = answer.left if stream == "left" else answer.right
    return canonical_class(a.verb, a.event, contact=a.contact)[0]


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
            gt_frames = np.searchsorted(t, [iv.start_s for iv in gt]).tolist()
            gt_kinds = _per_frame(gt_frames, [*gt_frames[1:], n], [iv.label for iv in gt], n)
            gt_bounds = [iv.start_s for iv in gt][1:]
            predicted: dict[str, tuple[list[float], NDArray[np.str_]]] = {
                "raw": (
                    [p.start_s for p in seg.phases][1:],
                    _per_frame(
                        [p.start_frame for p in seg.phases],
                        [p.end_frame for p in seg.phases],
                        [_raw_kind(stream, p, a) for p, a in zip(seg.phases, answers, strict=True)],
                        n,
                    ),
                )
            }
            for mode, streams in rows_by_mode.items():
                rows = streams[stream]
                predicted[mode] = (
                    [r.start_s for r in rows][1:],
                    _per_frame([r.start_frame for r in rows], [r.end_frame for r in rows], [r.kind for r in rows], n),
                )
            for mode, (bounds, kinds) in predicted.items():
                scores[(mode, stream)] += boundary_score(bounds, gt_bounds, MARGIN_S)
                agree = int((kinds == gt_kinds).sum())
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
