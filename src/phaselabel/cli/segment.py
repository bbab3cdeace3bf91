"""The ``segment`` command: kinematic phases (design §2) per episode, with figures."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from tqdm import tqdm

from phaselabel.batch.executors import make_executor
from phaselabel.batch.tasks import EpisodeResult, SourceSpec
from phaselabel.cli.common import add_segment_args, add_source_args, open_dataset, segment_config
from phaselabel.layout import PHASES_FILE, RUN_SUMMARY_FILE, episode_dir
from phaselabel.run import segment_dataset

if TYPE_CHECKING:
    from phaselabel.cli.common import Subparsers

__all__ = ["register", "segment"]


def register(sub: Subparsers) -> None:
    """Add ``segment`` to the ``phaselabel`` subparsers object ``sub``."""
    seg = sub.add_parser(
        "segment",
        help="kinematic segmentation: write phases.json and figures per episode",
        description="Segment episodes into activity phases (design §2) and write DIR/episode_XXXXXX/phases.json.",
    )
    add_source_args(
        seg,
        dataset_help="a LeRobot or RLDS dataset folder, 'sample', 'synthetic:SCENARIO[:SEED][@FPS]' or "
        "'synthetic:suite'",
    )
    seg.add_argument("--no-figures", action="store_true", help="write phases.json only")
    seg.add_argument(
        "--force",
        action="store_true",
        help="redo episodes whose phases.json was already made with these settings (default: skip them)",
    )
    seg.add_argument(
        "--executor",
        choices=("inline", "local", "ray"),
        default="inline",
        help="inline: this process, one episode after the other (default; an episode takes milliseconds); "
        "local: a process pool (--workers); ray: a Ray cluster (--address)",
    )
    seg.add_argument("--workers", type=int, default=None, help="worker processes for --executor local")
    seg.add_argument(
        "--address", default=None, help="Ray cluster for --executor ray: auto (default) or ray://HOST:10001"
    )
    add_segment_args(seg)
    seg.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    seg.set_defaults(func=segment)


def segment(args: argparse.Namespace) -> int:
    """Segment the selected episodes into ``--out``; exit code 1 when an episode failed."""
    executor = make_executor(args.executor, workers=args.workers, address=args.address)
    source, indices = open_dataset(args, args.dataset)
    cfg = segment_config(args)
    out = Path(args.out)
    bar = tqdm(total=len(indices), desc="segment", unit="episode", disable=args.quiet or None)

    def progress(result: EpisodeResult) -> None:
        bar.update(1)

    try:
        summary = segment_dataset(
            SourceSpec(dataset=args.dataset, profile=args.profile, mapping=args.mapping)
            if args.executor != "inline"
            else source,
            out,
            indices=indices,
            config=cfg,
            figures=not args.no_figures,
            on_episode=progress,
            executor=executor,
            force=args.force,
        )
    finally:
        bar.close()
    d = summary.to_dict()
    skipped = f", {d['episodes_skipped']} already done (--force redoes them)" if d["episodes_skipped"] else ""
    print(
        f"segmented {d['episodes_done']} episode(s) into {d['phases']} phases "
        f"({d['gripper_events']} gripper events); {d['episodes_failed']} failed{skipped}"
    )
    for index, error in summary.failed:
        print(f"  episode {index}: {error}", file=sys.stderr)
    done = set(summary.done)
    first = next((i for i in indices if i in done), None)
    if first is not None:
        print(f"outputs: {out}/episode_XXXXXX/ (first: {episode_dir(out, first) / PHASES_FILE})")
    print(f"summary: {out / RUN_SUMMARY_FILE}")
    return 1 if summary.failed else 0
