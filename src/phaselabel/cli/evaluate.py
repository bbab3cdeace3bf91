"""The evaluation commands (design §5): ``stability``, ``review-stats`` and ``compare``.

Each parses, calls one library function, prints the tables and says which files it wrote.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

from phaselabel.cli.common import ReasonSession, add_reason_args, frames_config, reason_totals, segment_config
from phaselabel.datasets.selection import parse_selection
from phaselabel.evaluate.compare import CompareConfig, compare_labels, write_compare
from phaselabel.evaluate.review_stats import BootstrapConfig, load_review, review_stats, write_review_stats
from phaselabel.evaluate.stability import StabilityConfig, stability_from_dir, write_stability
from phaselabel.run import run_stability

if TYPE_CHECKING:
    from phaselabel.cli.common import Subparsers

__all__ = ["compare", "register", "review_stats_command", "stability"]


def register(sub: Subparsers) -> None:
    """Add ``stability``, ``review-stats`` and ``compare`` to the ``phaselabel`` subparsers object ``sub``."""
    sta = sub.add_parser(
        "stability",
        help="same-input VL stability: reason the same phases R times and count agreement per field",
        description="Reason every selected episode R times with identical inputs (repeat indices 1..R, which "
        "the response cache keys on) and count, per phase and field, full agreement, majority and split "
        "(paper Table I). Writes DIR/episode_XXXXXX/reasoning_repeatK.json and stability.json/.csv/.txt.",
    )
    add_reason_args(sta)
    sta.add_argument("--repeats", type=int, default=3, metavar="R", help="identical-input runs (default 3)")
    sta.add_argument(
        "--base-target",
        choices=("moving", "always"),
        default="moving",
        help="count the base target only in phases where the base moves (default) or in every phase",
    )
    sta.add_argument("--per-episode", action="store_true", help="also print each episode's rates")
    sta.add_argument(
        "--from-files",
        action="store_true",
        help="reason nothing: count the reasoning_repeatK.json files already in --out",
    )
    sta.add_argument("--report", default=None, metavar="DIR", help="where the tables go (default --out)")
    sta.set_defaults(func=stability)

    rev = sub.add_parser(
        "review-stats",
        help="fair rates, consensus, profile and task tables from a review database",
        description="Judgeable fair rate F/(F+N) with raw counts and the cannot-judge rate per episode group "
        "and question, reviewer consensus, equal-reviewer profile means and equal-episode task means, with "
        "bootstrap intervals (paper Tables II and III); with corrections, the correction rate per class and per "
        "confidence band and the boundary shifts. Prints the tables and writes JSON, CSV and bar charts.",
    )
    rev.add_argument("--db", required=True, help="the review database (SQLite) the review app wrote")
    rev.add_argument("--out", default=None, help="output folder (default: review_stats/ beside the database)")
    rev.add_argument("--n-boot", type=int, default=2000, help="bootstrap resamples (0: no intervals; default 2000)")
    rev.add_argument("--confidence", type=float, default=0.95, help="interval coverage (default 0.95)")
    rev.add_argument("--seed", type=int, default=0, help="bootstrap seed (default 0)")
    rev.add_argument("--no-figures", action="store_true", help="write no bar charts")
    rev.add_argument(
        "--labels",
        default=None,
        metavar="LABELS_DIR",
        help="the labels the study reviewed, for the correction tables (default: the folder the study records)",
    )
    rev.set_defaults(func=review_stats_command)

    cmp = sub.add_parser(
        "compare",
        help="boundary, activity and class agreement of written phases/rows with a reference",
        description="Compare DIR/episode_XXXXXX/phases.json (and streams.json) with ground truth (synthetic "
        "sources, or each folder's truth.json with --reference truth) or the dataset's own subtask "
        "annotations: boundary precision/recall/F1, Hausdorff distance, activity IoU, class accuracy.",
    )
    cmp.add_argument("labels_dir", help="output folder of segment or label")
    cmp.add_argument(
        "--reference",
        required=True,
        help="a dataset (folder, 'sample', 'synthetic:…'), a truth.json file, or 'truth' (each folder's truth.json)",
    )
    cmp.add_argument("--profile", default=None, help="built-in field mapping for dataset folders")
    cmp.add_argument("--mapping", default=None, help="field mapping file (TOML) for dataset folders")
    cmp.add_argument("--episodes", default=None, help="episode selection, e.g. 0-2,7 (default: every folder)")
    cmp.add_argument("--margins", type=_margins, default=(0.5, 1.0), help="boundary margins, seconds (default 0.5,1.0)")
    cmp.add_argument("--level", default="subtask", help="annotation layer of a dataset reference (default subtask)")
    cmp.add_argument("--out", default=None, help="where compare.json/.csv/.txt go (default LABELS_DIR)")
    cmp.set_defaults(func=compare)


def _written(paths: Iterable[Path]) -> str:
    return f"written: {', '.join(str(p) for p in paths)}"


def _margins(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"--margins takes seconds separated by commas, got {text!r}") from None


def stability(args: argparse.Namespace) -> int:
    """Reason the selected episodes R times (or read the repeats written) and count agreement."""
    config = StabilityConfig(repeats=args.repeats, base_target=args.base_target)
    out = Path(args.out)
    if args.from_files:
        indices = parse_selection(args.episodes) if args.episodes else None
        report = stability_from_dir(out, indices=indices, config=config)
    else:
        run = ReasonSession(args)
        try:
            report, summaries = run_stability(
                run.source,
                out,
                indices=run.indices,
                backend=run.spec,
                config=config,
                reason_config=run.config,
                frames=frames_config(args),
                seg_config=segment_config(args),
                cache=run.cache,
                on_stage=run.bars.staged,
            )
        finally:
            run.close()
        totals = [reason_totals(s) for s in summaries]
        calls = sum(t.requests for t in totals)
        hits = sum(t.cached_hits for t in totals)
        print(
            f"reasoned {len(report.episodes)} episode(s) {config.repeats} times with {run.backend.name} "
            f"({run.backend.model}); backend calls {calls}, cached hits {hits}"
        )
        if not run.backend.visual:
            print("note: the kinematic reasoner is deterministic; its answers always agree", file=sys.stderr)
    print(report.format(per_episode=args.per_episode))
    report_dir = Path(args.report) if args.report else out
    written = write_stability(report, report_dir)
    print(_written(written))
    return 1 if report.failed else 0


def review_stats_command(args: argparse.Namespace) -> int:
    """Print and write the review database's tables."""
    boot = BootstrapConfig(n_boot=args.n_boot, confidence=args.confidence, seed=args.seed)
    stats = review_stats(load_review(args.db, labels_dir=args.labels), bootstrap=boot)
    print(stats.format())
    out = Path(args.out) if args.out else Path(args.db).resolve().parent / "review_stats"
    written = write_review_stats(stats, out, figures=not args.no_figures)
    print("\n" + _written(written))
    return 0


def compare(args: argparse.Namespace) -> int:
    """Print and write the agreement of written phases/rows with the reference."""
    config = CompareConfig(margins_s=args.margins, reference_level=args.level)
    report = compare_labels(
        args.labels_dir,
        args.reference,
        profile=args.profile,
        mapping=args.mapping,
        indices=parse_selection(args.episodes) if args.episodes else None,
        config=config,
    )
    print(report.format())
    written = write_compare(report, Path(args.out) if args.out else Path(args.labels_dir))
    print(_written(written))
    return 0
