"""The ``inspect`` command: what a LeRobot dataset holds and the field mapping phaselabel would use for it."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from phaselabel._shared.atomic import atomic_write_text
from phaselabel.datasets.inspection import inspect_lerobot
from phaselabel.datasets.lerobot_meta import INFO_PATH
from phaselabel.datasets.mapping import PROFILES, load_mapping
from phaselabel.datasets.source import sample_path
from phaselabel.errors import DatasetError

if TYPE_CHECKING:
    from phaselabel.cli.common import Subparsers

__all__ = ["inspect", "register"]


def register(sub: Subparsers) -> None:
    """Add ``inspect`` to the ``phaselabel`` subparsers object ``sub``."""
    p = sub.add_parser(
        "inspect",
        help="show a LeRobot dataset's features, value ranges and the field mapping phaselabel guesses for it",
        description="Print a LeRobot dataset's features, shapes and value ranges (meta/stats.json, or one "
        "episode), the field mapping phaselabel uses (guessed by the generic profile unless --profile or "
        "--mapping is given) as ready-to-save TOML, and what the mapping does not give. Saved with --out and "
        "passed back with --mapping FILE, the TOML loads the same episodes as the guess.",
    )
    p.add_argument("dataset", help="a LeRobot dataset folder (or 'sample')")
    p.add_argument("--profile", default=None, choices=PROFILES, help="built-in field mapping (default: guessed)")
    p.add_argument("--mapping", default=None, help="field mapping file (TOML) to check instead of the guess")
    p.add_argument("--out", default=None, type=_toml_file, metavar="FILE", help="write the mapping TOML to FILE")
    p.set_defaults(func=inspect)


def _toml_file(value: str) -> str:
    """``--out``: a file; an existing folder is refused before any work."""
    if Path(value).is_dir():
        raise argparse.ArgumentTypeError(f"{value} is a folder; --out takes the mapping file to write")
    return value


def inspect(args: argparse.Namespace) -> int:
    """Print the inspection; exit code 1 when no mapping could be guessed (the skeleton is still written)."""
    if args.profile is not None and args.mapping is not None:
        raise DatasetError("give either --profile or --mapping, not both", dataset=args.dataset)
    root = sample_path() if args.dataset == "sample" else Path(args.dataset)
    if not (root / INFO_PATH).is_file() and root.is_dir():
        raise DatasetError(
            "inspect reads LeRobot dataset folders (with meta/info.json)", dataset=args.dataset, field=INFO_PATH
        )
    mapping = load_mapping(args.mapping) if args.mapping is not None else None
    report = inspect_lerobot(root, mapping=mapping, profile=args.profile)
    print(report.to_text())
    if args.out is not None:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out, report.mapping_toml())
        print(f"mapping written to {out} (pass it with --mapping {out})", file=sys.stderr)
    return 0 if report.mapping is not None else 1
