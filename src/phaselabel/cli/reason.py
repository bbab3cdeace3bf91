"""The ``reason`` command: one answer per kinematic phase (SPEC §3), written as reasoning.json per episode."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from phaselabel.cli.common import ReasonSession, add_reason_args, frames_config, segment_config
from phaselabel.layout import reason_summary_file_name
from phaselabel.reason.run import reason_dataset

if TYPE_CHECKING:
    from phaselabel.cli.common import Subparsers

__all__ = ["reason", "register"]


def register(sub: Subparsers) -> None:
    """Add ``reason`` to the ``phaselabel`` subparsers object ``sub``."""
    rea = sub.add_parser(
        "reason",
        help="phase-localised reasoning: write reasoning.json (raw phase answers) per episode",
        description="Segment episodes and describe each phase in order with a vision-language model or the "
        "offline kinematic reasoner (SPEC §3); writes DIR/episode_XXXXXX/reasoning.json next to phases.json.",
    )
    add_reason_args(rea)
    rea.set_defaults(func=reason)


def reason(args: argparse.Namespace) -> int:
    """Reason the selected episodes into ``--out``; exit code 1 when an episode failed."""
    run = ReasonSession(args)
    config, out = run.config, run.out
    try:
        summary = reason_dataset(
            run.source,
            out,
            indices=run.indices,
            backend=run.backend,
            config=config,
            frames=frames_config(args),
            seg_config=segment_config(args),
            cache=run.cache,
            repeat=args.repeat,
            progress=run.bars,
        )
    finally:
        run.close()
    d = summary.to_dict()
    fallbacks = ", ".join(f"{n} {why}" for why, n in sorted(summary.totals.fallbacks.items())) or "none"
    who = f"{summary.backend} ({summary.model})" + ("" if summary.visual else ", kinematic evidence only, not visual")
    print(f"reasoned {d['episodes_done']} episode(s), {d['phases']} phases with {who}; {d['episodes_failed']} failed")
    print(
        f"  VL calls {d['vl_calls']}, cached hits {d['cached_hits']}, fallbacks {fallbacks}; "
        f"tokens in {d['tokens_in']}, out {d['tokens_out']}; "
        f"estimated cost {summary.estimated_cost:.4f} (at {config.price_in_per_mtok:g} in / "
        f"{config.price_out_per_mtok:g} out per million tokens); wall {summary.wall_s:.1f} s"
    )
    for f in summary.failed:
        print(f"  episode {f.index}: {f.error}", file=sys.stderr)
    first = next((o for o in summary.outcomes if o.ok and o.files), None)
    if first is not None:
        print(f"outputs: {out}/episode_XXXXXX/ (first: {out / first.files[-1]})")
    print(f"summary: {out / reason_summary_file_name(args.repeat)}")
    return 1 if summary.failed else 0
