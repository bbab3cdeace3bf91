"""The ``export`` and ``import`` commands: the labels to and from other tools (``labelstudio``)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from phaselabel.datasets.mapping import PROFILES
from phaselabel.datasets.selection import select
from phaselabel.datasets.source import open_source
from phaselabel.errors import ConfigError
from phaselabel.export.labelstudio import LOCAL_FILES_PREFIX, export_tasks, import_annotations
from phaselabel.layout import STREAMS_FILE

if TYPE_CHECKING:
    from phaselabel.cli.common import Subparsers

__all__ = ["export_labelstudio", "import_labelstudio", "register"]


def register(sub: Subparsers) -> None:
    """Add ``export labelstudio`` and ``import labelstudio`` to the ``phaselabel`` subparsers object ``sub``."""
    export = sub.add_parser("export", help="write the labels in another tool's format (labelstudio)")
    tools = export.add_subparsers(dest="tool", required=True)
    p = tools.add_parser(
        "labelstudio",
        help="Label Studio tasks (video + rows as predictions) and the labelling config",
        description="Write Label Studio tasks, one per labelled episode: the head video and the rows of each "
        "stream as predictions on a video timeline (TimelineLabels); the labelling config goes beside the "
        "tasks file with the suffix .xml.",
    )
    p.add_argument("labels_dir", metavar="LABELS_DIR", help="output folder of phaselabel label")
    p.add_argument("--dataset", required=True, help="the dataset the labels were made from (for the videos)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--profile", choices=PROFILES, help="built-in field mapping (default: guessed)")
    group.add_argument("--mapping", help="field mapping TOML file")
    p.add_argument("--out", required=True, help="tasks file to write (.json)")
    p.add_argument("--episodes", default=None, help="episode selection, e.g. 0-2,7 (default: every labelled one)")
    p.add_argument("--camera", default="head", help="camera to show (default head)")
    p.add_argument(
        "--url-prefix",
        default=LOCAL_FILES_PREFIX,
        help=f"put before each video path (default {LOCAL_FILES_PREFIX!r}, Label Studio's local storage; "
        "or the URL of a server of --document-root)",
    )
    p.add_argument(
        "--document-root",
        default=None,
        help="video paths are given relative to this folder: Label Studio's LOCAL_FILES_DOCUMENT_ROOT "
        "(default: the filesystem root)",
    )
    p.set_defaults(func=export_labelstudio)

    imp = sub.add_parser("import", help="read corrections made in another tool (labelstudio)")
    tools = imp.add_subparsers(dest="tool", required=True)
    q = tools.add_parser(
        "labelstudio",
        help="Label Studio's JSON export back into corrected streams.json files",
        description="Read the annotations of a Label Studio JSON export (tasks written by export labelstudio) "
        "into OUT/episode_XXXXXX/streams.json, labels.jsonl and labels.csv: rows people changed carry the "
        "provenance human:<annotator>, everything else is kept.",
    )
    q.add_argument("export", metavar="EXPORT.json", help="Label Studio's JSON export")
    q.add_argument("--labels", required=True, metavar="LABELS_DIR", help="the labels the tasks were made from")
    q.add_argument("--out", required=True, metavar="CORRECTED_DIR", help="folder for the corrected labels")
    q.set_defaults(func=import_labelstudio)


def _labels_dir(value: str) -> Path:
    folder = Path(value)
    if not folder.is_dir():
        raise ConfigError(f"labels folder {folder} does not exist (give the --out folder of phaselabel label)")
    if not any(folder.glob(f"episode_*/{STREAMS_FILE}")):
        raise ConfigError(f"{folder} holds no labelled episode (episode_*/{STREAMS_FILE}); run phaselabel label first")
    return folder


def export_labelstudio(args: argparse.Namespace) -> int:
    """Write the tasks and the config; exit code 0, or 2 on bad input (nothing written)."""
    labels = _labels_dir(args.labels_dir)
    out = Path(args.out)
    if out.is_dir():
        raise ConfigError(f"--out {out} is a folder; give the tasks file to write, e.g. {out / 'tasks.json'}")
    if out.suffix.lower() != ".json":
        raise ConfigError(f"--out {out} must be a .json file (Label Studio imports JSON tasks)")
    if not out.parent.is_dir():
        raise ConfigError(f"--out {out}: folder {out.parent} does not exist")
    if args.document_root is not None and not Path(args.document_root).is_dir():
        raise ConfigError(f"--document-root {args.document_root} is not a folder")
    source = open_source(args.dataset, profile=args.profile, mapping=args.mapping)
    try:
        labelled = sorted(int(p.parent.name.removeprefix("episode_")) for p in labels.glob(f"episode_*/{STREAMS_FILE}"))
        indices = select(labelled, args.episodes)
        tasks, config, n = export_tasks(
            labels,
            source,
            out,
            indices=indices,
            camera=args.camera,
            url_prefix=args.url_prefix,
            document_root=args.document_root,
        )
    finally:
        source.close()
    print(f"wrote {n} Label Studio task(s): {tasks}")
    print(f"labelling config: {config} (paste it under Settings > Labeling Interface > Code)")
    return 0


def import_labelstudio(args: argparse.Namespace) -> int:
    """Write the corrected labels; exit code 0, or 2 on bad input."""
    export = Path(args.export)
    if not export.is_file():
        raise ConfigError(f"Label Studio export {export} is not a file")
    labels = _labels_dir(args.labels)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file; give a folder for the corrected labels")
    if out.resolve() == labels.resolve():
        raise ConfigError("--out must differ from --labels (the corrected labels go to a folder of their own)")
    summary = import_annotations(export, labels, out)
    changed = sum(len(v) for v in summary.changed.values())
    removed = sum(summary.removed.values())
    print(
        f"read {len(summary.written)} task(s): {changed} row(s) changed or added, {removed} removed; "
        f"{len(summary.unannotated)} task(s) without an annotation kept as they were"
    )
    print(f"corrected labels: {out}/episode_XXXXXX/streams.json, {out}/labels.jsonl, {out}/labels.csv")
    return 0
