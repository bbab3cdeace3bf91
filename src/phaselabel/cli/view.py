"""The ``view`` command: a rerun.io recording of one labelled episode (export/rerun_view.py)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from phaselabel.cli.common import add_one_episode_args, check_episode
from phaselabel.datasets.source import open_source
from phaselabel.errors import ConfigError
from phaselabel.export.rerun_view import ViewConfig, write_rerun

if TYPE_CHECKING:
    from phaselabel.cli.common import Subparsers

__all__ = ["register", "view"]


def register(sub: Subparsers) -> None:
    """Add ``view`` to the ``phaselabel`` subparsers object ``sub``."""
    p = sub.add_parser(
        "view",
        help="write (or spawn) a rerun.io recording of one labelled episode",
        description="Log the cameras, the arm, base and gripper signals, the phases, the gripper events and the "
        "three label streams of one episode on one timeline, to a .rrd file that `rerun FILE.rrd` opens "
        "(needs pip install 'phaselabel[rerun]').",
    )
    add_one_episode_args(p)
    p.add_argument("--out", default=None, help="recording to write, e.g. episode.rrd (needed unless --spawn)")
    p.add_argument("--spawn", action="store_true", help="also spawn a rerun viewer and stream to it")
    p.add_argument("--every-s", type=float, default=0.5, help="seconds between logged camera frames (default 0.5)")
    p.set_defaults(func=view)


def view(args: argparse.Namespace) -> int:
    """Write the recording; bad input (no such episode, no labels, no --out) exits with code 2."""
    config = ViewConfig(every_s=args.every_s)
    out = Path(args.out) if args.out is not None else None
    if out is None and not args.spawn:
        raise ConfigError("give --out FILE.rrd, --spawn, or both")
    if out is not None and out.is_dir():
        raise ConfigError(f"--out {out} is a folder; give a recording file such as episode.rrd")
    if out is not None and not out.parent.is_dir():
        raise ConfigError(f"--out {out}: the folder {out.parent} does not exist")
    source = open_source(args.dataset, profile=args.profile, mapping=args.mapping)
    try:
        check_episode(source, args.episode, args.dataset)
        episode = source.load(args.episode)
        try:
            result = write_rerun(args.labels_dir, episode, args.episode, out, spawn=args.spawn, config=config)
        finally:
            episode.close()
    finally:
        source.close()
    where = f"wrote {result.path}" if result.path is not None else "streamed to the rerun viewer"
    rows = ", ".join(f"{s} {n}" for s, n in result.rows.items())
    print(f"{where}: {result.images} images, {result.phases} phases, rows {rows}, {result.events} gripper events")
    return 0
