"""Command line: parse arguments, build the config, call one library function, print the outcome."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from phaselabel._version import __version__
from phaselabel.cli import evaluate, export, inspect, label, reason, render, review, segment, view
from phaselabel.cli.common import run_command, setup_logging

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``phaselabel`` command."""
    parser = argparse.ArgumentParser(prog="phaselabel", description=__doc__)
    parser.add_argument("--version", action="version", version=f"phaselabel {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    sub = parser.add_subparsers(dest="command", required=True)
    # the order of the commands in --help: the pipeline's stages, then the review app, then evaluation
    for group in (inspect, segment, reason, label, render, view, review, evaluate, export):
        group.register(sub)
    # no abbreviated flags: `stability --repeat 2` must be an error, not a silent `--repeats 2`
    parser.allow_abbrev = False
    for command in sub.choices.values():
        command.allow_abbrev = False
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``phaselabel`` command; returns the exit code."""
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    return run_command(args.func, args)
