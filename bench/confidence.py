"""Does the per-row confidence find the wrong rows? The scripted-noise study (issue 17, design §5.1).

The synthetic benchmark suite (:func:`phaselabel.datasets.synthetic.benchmark_suite`, ``--seeds`` at 15 Hz)
is labelled by :func:`phaselabel.label` through the OpenAI-compatible test server
(``tests/support/oai_server.py``, a real HTTP server on 127.0.0.1) answering as a weak model
(``tests/support/noisy_model.py``): right on most phases, but on ``--unsure`` of them one arm has a wrong
reading (a wrong object, with probability ``--object-share``, or a confused class) that each sample gives with
probability ``--p-wrong``, and on ``--steady`` of them every sample gives it. Each episode has its own model
seed (its position in the suite).

Every arm row is scored against the ground truth (``tests/support/confidence_study.py``): wrong when its kind,
or its object where the truth is not idle, disagrees with the truth over more than half of its frames. Rows
are ranked by confidence (ties at a cut shared evenly). Per setting (K samples per phase; K = 1 has no sample
term, so only kinematics, repairs, flags and shortness speak) it prints the rows, the wrong rows, the share of
the wrong rows held by the least confident 10 / 20 / 30 % of the rows (by count), and the mean confidence of
right and of wrong rows; ``--base`` also counts the base rows.

    python bench/confidence.py [--seeds 0,1,2] [--samples 1,3,5] [--unsure 0.2] [--p-wrong 0.5] [--steady 0.0]
                               [--object-share 0.5] [--base] [--reasons]
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from phaselabel.datasets.synthetic import benchmark_suite, generate
from phaselabel.export.tables import format_table
from support.confidence_study import ScoredRow, label_with_noise, mean, scored_rows, wrong_share_in_doubt

CUTS = (0.1, 0.2, 0.3)


def _kind(reason: str) -> str:
    """A reason without its numbers (``samples:verb 2/3`` -> ``samples:verb``, ``short:0.3 s`` -> ``short``)."""
    return re.sub(r"( \d+/\d+|:\d+(\.\d+)? s)$", "", reason)


def _ints(text: str) -> tuple[int, ...]:
    return tuple(int(x) for x in text.split(",") if x.strip())


def study(
    samples: int,
    *,
    seeds: tuple[int, ...],
    unsure: float,
    p_wrong: float,
    steady: float,
    object_share: float,
    base: bool,
) -> tuple[list[ScoredRow], int, int, float]:
    """Label the suite once with K = ``samples``; the scored rows, phases, requests and wall time."""
    started = time.perf_counter()
    rows: list[ScoredRow] = []
    phases = requests = 0
    streams = ("left", "right", "base") if base else ("left", "right")
    for i, (scenario, seed, fps) in enumerate(benchmark_suite(seeds=seeds, fps_values=(15.0,))):
        item = generate(scenario, seed=seed, fps=fps)
        model = {
            "seed": i,
            "unsure_fraction": unsure,
            "p_wrong": p_wrong,
            "steady_wrong_fraction": steady,
            "object_share": object_share,
        }
        labels, _, n = label_with_noise(item, samples=samples, model=model)
        rows += scored_rows(f"{scenario}:{seed}", item, labels, streams=streams)
        phases += len(labels.reasoning.phases)
        requests += n
    return rows, phases, requests, time.perf_counter() - started


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=_ints, default=(0, 1, 2), help="suite seeds (default 0,1,2)")
    parser.add_argument("--samples", type=_ints, default=(1, 3, 5), help="K values to compare (default 1,3,5)")
    parser.add_argument("--unsure", type=float, default=0.2, help="share of phases the samples disagree on")
    parser.add_argument("--p-wrong", type=float, default=0.5, help="chance a sample of an unsure phase is wrong")
    parser.add_argument("--steady", type=float, default=0.0, help="share of phases every sample gets wrong")
    parser.add_argument(
        "--object-share", type=float, default=0.5, help="chance a wrong reading is a wrong object, not a class"
    )
    parser.add_argument("--base", action="store_true", help="count the base rows too")
    parser.add_argument("--reasons", action="store_true", help="also print the reasons of right and wrong rows")
    args = parser.parse_args(argv)

    header = (
        "K",
        "rows",
        "wrong",
        "in 10 %",
        "in 20 %",
        "in 30 %",
        "mean conf right",
        "mean conf wrong",
        "calls",
        "wall",
    )
    table = []
    reasons: dict[int, Counter[tuple[str, bool]]] = {}
    for k in args.samples:
        rows, phases, requests, wall = study(
            k,
            seeds=args.seeds,
            unsure=args.unsure,
            p_wrong=args.p_wrong,
            steady=args.steady,
            object_share=args.object_share,
            base=args.base,
        )
        wrong = [r for r in rows if r.wrong]
        table.append(
            (
                str(k),
                str(len(rows)),
                str(len(wrong)),
                *(f"{wrong_share_in_doubt(rows, cut):.0%}" for cut in CUTS),
                f"{mean([r.confidence for r in rows if not r.wrong]):.3f}",
                f"{mean([r.confidence for r in wrong]):.3f}",
                f"{requests} ({requests / max(phases, 1):.1f}/phase)",
                f"{wall:.1f} s",
            )
        )
        reasons[k] = Counter(
            (_kind(reason), r.wrong) for r in rows for reason in r.row.confidence_reasons or ("(none)",)
        )
    streams = "arm and base rows" if args.base else "arm rows"
    print(
        f"scripted-noise study: {len(benchmark_suite(seeds=args.seeds, fps_values=(15.0,)))} suite episodes "
        f"(seeds {','.join(map(str, args.seeds))}, 15 Hz), {streams}; unsure phases {args.unsure:.0%} "
        f"(each sample wrong with p {args.p_wrong:g}), steadily wrong phases {args.steady:.0%}, wrong readings "
        f"naming a wrong object {args.object_share:.0%}"
    )
    print("'in N %': share of the wrong rows among the least confident N % of the rows (by count)\n")
    print(format_table(header, table))
    if args.reasons:
        for k, counts in reasons.items():
            print(f"\nreasons at K = {k} (rows with the reason: right / wrong)")
            names = sorted({name for name, _ in counts})
            print(
                format_table(
                    ("reason", "right", "wrong"), [(n, str(counts[n, False]), str(counts[n, True])) for n in names]
                )
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
