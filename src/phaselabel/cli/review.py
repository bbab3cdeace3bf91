"""The ``review`` command (serve the human-review web app) and ``review-export`` (its answers to a file)."""

from __future__ import annotations

import argparse
import os
import secrets
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from phaselabel.cli.common import error_exit
from phaselabel.datasets.mapping import PROFILES
from phaselabel.datasets.source import open_source
from phaselabel.review.export import write_answers
from phaselabel.review.study import ClipConfig, Study, StudyConfig

if TYPE_CHECKING:
    from phaselabel.cli.common import Subparsers

__all__ = ["register", "review", "review_export"]

#: The environment variable holding the review app's access token.
TOKEN_ENV = "PHASELABEL_REVIEW_TOKEN"


def register(sub: Subparsers) -> None:
    """Add ``review`` and ``review-export`` to the ``phaselabel`` subparsers object ``sub``."""
    p = sub.add_parser(
        "review",
        help="serve the human-review web page for a labels folder",
        description="Serve the review page: head and wrist videos, synchronised stream timelines, four questions "
        "per clip; answers go to an SQLite database.",
    )
    p.add_argument("labels_dir", metavar="LABELS_DIR", help="output folder of phaselabel label")
    p.add_argument("--dataset", required=True, help="the dataset the labels were made from (folder, sample, ...)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--profile", choices=PROFILES, help="built-in field mapping (default: guessed)")
    group.add_argument("--mapping", help="field mapping TOML file")
    p.add_argument("--db", required=True, help="review database file (created on first use)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1; others need a token)")
    p.add_argument("--port", type=int, default=8765, help="port (default 8765)")
    p.add_argument("--token", help=f"access token (default ${TOKEN_ENV}; generated for a non-loopback host)")
    p.add_argument("--clip-s", type=float, default=20.0, help="target clip length, s (new study; default 20)")
    p.add_argument("--min-clip-s", type=float, default=8.0, help="shortest clip, s (new study; default 8)")
    p.add_argument("--max-clip-s", type=float, default=40.0, help="longest clip, s (new study; default 40)")
    p.add_argument("--reviewers-per-episode", type=int, default=3, help="reviewers wanted per episode (default 3)")
    p.add_argument("--episodes-per-reviewer", type=int, help="episodes per reviewer (default: all)")
    p.add_argument("--shuffle-clips", action="store_true", help="also shuffle clips inside an episode")
    p.add_argument("--seed", type=int, help="study seed (reviewer shuffles derived from it; default random)")
    p.add_argument("--reviewer", action="append", default=[], metavar="ID", help="register a reviewer now (repeat)")
    p.set_defaults(func=review)

    e = sub.add_parser("review-export", help="export every review answer to CSV or JSON")
    e.add_argument("--db", required=True, help="review database file")
    e.add_argument("--out", required=True, help="output file, .csv or .json")
    e.set_defaults(func=review_export)


def review(args: argparse.Namespace) -> int:
    """Serve the review app until interrupted."""
    # the server module is the review extra (starlette, uvicorn): imported only by the command that serves
    from phaselabel.review.server import create_app, is_loopback, open_review, serve

    loopback = is_loopback(args.host)
    token = args.token or os.environ.get(TOKEN_ENV) or None
    if not loopback and token is None:
        token = secrets.token_urlsafe(24)
    clip_config = ClipConfig(clip_s=args.clip_s, min_clip_s=args.min_clip_s, max_clip_s=args.max_clip_s)
    study_config = StudyConfig(
        reviewers_per_episode=args.reviewers_per_episode,
        episodes_per_reviewer=args.episodes_per_reviewer,
        shuffle_clips=args.shuffle_clips,
        seed=args.seed,
    )
    source = open_source(args.dataset, profile=args.profile, mapping=args.mapping)
    study = Study(args.db, config=study_config)
    try:
        app_state = open_review(
            Path(args.labels_dir), source, args.db, clip_config=clip_config, study=study, reviewers=tuple(args.reviewer)
        )
        app = create_app(app_state, token=token, loopback=loopback)
        shown = f"[{args.host}]" if ":" in args.host else args.host
        url = f"http://{shown}:{args.port}/" + (f"?token={token}" if token else "")
        print(f"review: {len(study.clips)} clips; answers in {Path(args.db).resolve()}")
        sep = "&" if token else "?"
        print(f"open {url}  (or {url}{sep}reviewer=ID to open one reviewer's clips directly; Ctrl-C stops)")
        sys.stdout.flush()
        serve(app, host=args.host, port=args.port, log_level="warning" if args.verbose == 0 else "info")
    finally:
        study.close()
    return 0


def review_export(args: argparse.Namespace) -> int:
    """Write every answer of the review database to a CSV or JSON file."""
    if not Path(args.db).is_file():
        return error_exit(f"review database {args.db} does not exist")
    with Study(args.db) as study:
        rows = study.all_answers()
    try:
        path = write_answers(args.out, rows)
    except ValueError as exc:
        return error_exit(exc)
    print(f"exported {len(rows)} answer(s) to {path}")
    return 0
