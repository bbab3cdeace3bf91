"""The ``render`` command: an annotated mp4 of one labelled episode (export/render.py)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from phaselabel.cli.common import add_one_episode_args, check_episode
from phaselabel.datasets.source import open_source
from phaselabel.errors import ConfigError
from phaselabel.export.render import RenderConfig, render_episode
from phaselabel.export.streams import read_streams, rows_from_file
from phaselabel.layout import STREAMS_FILE, episode_dir
from phaselabel.video import CODECS

if TYPE_CHECKING:
    from phaselabel.cli.common import Subparsers

__all__ = ["register", "render"]


def register(sub: Subparsers) -> None:
    """Add ``render`` to the ``phaselabel`` subparsers object ``sub``."""
    p = sub.add_parser(
        "render",
        help="write an mp4 of one episode with its label streams and gripper events drawn on it",
        description="Draw the current row of each stream (kind, verb, object), the frame's subtask sentence, "
        "gripper events and a timeline bar under the head camera (or the first camera the episode has).",
    )
    add_one_episode_args(p)
    p.add_argument("--out", required=True, help="video file to write, e.g. clip.mp4")
    p.add_argument("--camera", default=None, help="camera to draw (head, left_wrist, right_wrist; default head)")
    p.add_argument("--width", type=int, default=640, help="output width in pixels (default 640)")
    p.add_argument("--codec", choices=sorted(CODECS), default="h264", help="video codec (default h264)")
    p.set_defaults(func=render)


def render(args: argparse.Namespace) -> int:
    """Render the episode; bad input (no such episode, no labels, no camera) exits with code 2."""
    config = RenderConfig(width_px=args.width, codec=args.codec)
    out = Path(args.out)
    if out.is_dir():
        raise ConfigError(f"--out {out} is a folder; give a video file such as clip.mp4")
    streams_path = episode_dir(args.labels_dir, args.episode) / STREAMS_FILE if args.episode >= 0 else None
    source = open_source(args.dataset, profile=args.profile, mapping=args.mapping)
    try:
        check_episode(source, args.episode, args.dataset)
        if streams_path is None or not streams_path.is_file():
            raise ConfigError(
                f"{streams_path} not found: episode {args.episode} is not labelled in {args.labels_dir} "
                "(run phaselabel label first)"
            )
        rows = rows_from_file(read_streams(streams_path))
        episode = source.load(args.episode)
        try:
            result = render_episode(episode, rows, out, camera=args.camera, config=config)
        finally:
            episode.close()
    finally:
        source.close()
    print(
        f"wrote {result.path}: {result.frames} frames, {result.width}x{result.height}, {result.fps:g} fps, "
        f"camera {result.camera}, {config.codec}"
    )
    return 0
