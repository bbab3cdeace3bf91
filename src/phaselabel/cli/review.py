"""The ``review`` command (serve the human-review web app) and ``review-export`` (its answers to a file, its
corrections as corrected labels)."""

from __future__ import annotations

import argparse
import os
import secrets
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from phaselabel.cli.common import error_exit
from phaselabel.datasets.lerobot import LeRobotDataset
from phaselabel.datasets.mapping import PROFILES
from phaselabel.datasets.source import open_source
from phaselabel.errors import ConfigError
from phaselabel.export.lerobot_writeback import check_destination, needs_conversion, require_converter
from phaselabel.layout import STREAMS_FILE
from phaselabel.review.export import WINNER_RULE, export_corrected, write_answers
from phaselabel.review.schema import CLIP_ORDERS
from phaselabel.review.study import ClipConfig, PlaybackConfig, Study, StudyConfig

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
    p.add_argument(
        "--order",
        choices=CLIP_ORDERS,
        default="shuffled",
        help="order of a new reviewer's clips: shuffled (default) or confidence (least confident clips first; a "
        "clip's confidence is its least row confidence, clips without one last)",
    )
    p.add_argument(
        "--low-confidence",
        type=float,
        default=0.5,
        help="rows below this confidence are marked on the page with their reasons (default 0.5)",
    )
    p.add_argument(
        "--conflict-tolerance-s",
        type=float,
        default=0.5,
        help="two reviewers' boundaries more than this apart disagree and the clip goes to a third, s (default 0.5)",
    )
    p.add_argument(
        "--still-speed",
        type=float,
        default=4.0,
        help="still stretches (every stream idle) play this many times faster than the chosen speed; 1 = as the "
        "rest (default 4)",
    )
    p.add_argument("--still-min-s", type=float, default=1.0, help="shortest still stretch played faster, s (default 1)")
    p.add_argument(
        "--still-margin-s",
        type=float,
        default=0.5,
        help="time kept at the chosen speed at each end of a still stretch, s (default 0.5)",
    )
    p.add_argument("--reviewer", action="append", default=[], metavar="ID", help="register a reviewer now (repeat)")
    p.set_defaults(func=review)

    e = sub.add_parser(
        "review-export",
        help="export every review answer to CSV or JSON, and the corrections as corrected labels",
        description="Write every answer (--out), and/or the labels as the reviewers corrected them (--labels, "
        f"--corrected): per corrected episode streams.json, labels.eaf, and labels.jsonl/labels.csv; {WINNER_RULE}.",
    )
    e.add_argument("db_path", nargs="?", metavar="DB", help="review database file (or --db)")
    e.add_argument("--db", help="review database file")
    e.add_argument("--out", help="answers file, .csv or .json")
    e.add_argument("--labels", metavar="LABELS_DIR", help="the labels folder the study reviewed")
    e.add_argument("--corrected", metavar="OUT", help="folder for the corrected labels (with --labels)")
    e.add_argument("--dataset", help="the dataset the labels came from: ELAN files link its videos; for --write-back")
    group = e.add_mutually_exclusive_group()
    group.add_argument("--profile", choices=PROFILES, help="built-in field mapping of --dataset (default: guessed)")
    group.add_argument("--mapping", help="field mapping TOML file of --dataset")
    e.add_argument(
        "--write-back", metavar="DEST", help="also write a LeRobot copy of --dataset with the corrected rows"
    )
    e.add_argument("--write-back-version", choices=("v2.1", "v3.0"), help="codebase version of the copy")
    e.add_argument("--link-videos", action="store_true", help="hard-link the copy's videos instead of copying them")
    e.add_argument("--force", action="store_true", help="replace an earlier LeRobot copy at --write-back")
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
        order=args.order,
        low_confidence=args.low_confidence,
        conflict_tolerance_s=args.conflict_tolerance_s,
    )
    playback = PlaybackConfig(
        still_speed=args.still_speed, still_min_s=args.still_min_s, still_margin_s=args.still_margin_s
    )
    source = open_source(args.dataset, profile=args.profile, mapping=args.mapping)
    study = Study(args.db, config=study_config)
    try:
        app_state = open_review(
            Path(args.labels_dir),
            source,
            args.db,
            clip_config=clip_config,
            study=study,
            reviewers=tuple(args.reviewer),
            playback=playback,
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


def _export_args(args: argparse.Namespace) -> Path:
    """The database path; every flag combination checked before anything is read (ConfigError: exit 2)."""
    if args.db_path and args.db and Path(args.db_path) != Path(args.db):
        raise ConfigError(f"two databases given: {args.db_path} and --db {args.db}")
    db = args.db_path or args.db
    if not db:
        raise ConfigError("give the review database: phaselabel review-export DB ...")
    if args.out is None and args.corrected is None:
        raise ConfigError("nothing to export: give --out FILE (answers) and/or --labels DIR --corrected OUT")
    if (args.labels is None) != (args.corrected is None):
        raise ConfigError("--labels and --corrected go together (the labels reviewed, the folder to write)")
    if args.corrected is not None:
        labels, out = Path(args.labels), Path(args.corrected)
        if not any(labels.glob(f"episode_*/{STREAMS_FILE}")):
            raise ConfigError(f"--labels {labels} holds no labelled episode (episode_*/{STREAMS_FILE})")
        if out.exists() and not out.is_dir():
            raise ConfigError(f"--corrected {out} is a file; give a folder for the corrected labels")
        if out.resolve() == labels.resolve():
            raise ConfigError(
                "--corrected must differ from --labels (the corrected labels go to a folder of their own)"
            )
    if args.write_back is not None and (args.corrected is None or args.dataset is None):
        raise ConfigError("--write-back needs --labels, --corrected and --dataset (the LeRobot dataset labelled)")
    if args.write_back is None and (args.write_back_version or args.link_videos or args.force):
        raise ConfigError("--write-back-version, --link-videos and --force apply to --write-back DEST")
    if (args.profile or args.mapping) and args.dataset is None:
        raise ConfigError("--profile and --mapping describe --dataset; give --dataset too")
    if not Path(db).is_file():
        raise ConfigError(f"review database {db} does not exist")
    return Path(db)


def review_export(args: argparse.Namespace) -> int:
    """Write the answers of the review database to a CSV or JSON file and/or its corrections as corrected labels."""
    db = _export_args(args)
    source = None
    if args.dataset is not None:
        source = open_source(args.dataset, profile=args.profile, mapping=args.mapping)
    if args.write_back is not None:
        if not isinstance(source, LeRobotDataset):
            raise ConfigError(f"--write-back needs a LeRobot dataset folder; {args.dataset!r} is not one")
        check_destination(source.root, Path(args.write_back), overwrite=args.force)
        if needs_conversion(source.version, args.write_back_version):
            require_converter()
    try:
        with Study(db, labels_dir=args.labels) as study:
            if args.out is not None:
                rows = study.all_answers()
                try:
                    path = write_answers(args.out, rows)
                except ValueError as exc:
                    return error_exit(exc)
                print(f"exported {len(rows)} answer(s) to {path}")
            if args.corrected is not None:
                summary = export_corrected(
                    study,
                    args.corrected,
                    source=source,
                    write_back=args.write_back,
                    write_back_version=args.write_back_version,
                    link_videos=args.link_videos,
                    overwrite=args.force,
                )
                changed = sum(summary.changed.values())
                print(
                    f"corrected labels of {len(summary.episodes)} episode(s), {changed} changed row(s): "
                    f"{args.corrected}"
                )
                for index in summary.episodes:
                    who = ", ".join(f"{s} by {r}" for s, r in summary.winners[index].items())
                    print(f"  episode {index}: {who}")
                if summary.write_back is not None:
                    print(f"labelled copy of the dataset with the corrected rows: {summary.write_back}")
    finally:
        if source is not None:
            source.close()
    return 0
