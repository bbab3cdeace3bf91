"""The ``reason`` command: one answer per kinematic phase (design §3), written as reasoning.json per episode."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from typing import TYPE_CHECKING

from phaselabel.batch.tasks import BackendSpec
from phaselabel.cli.common import ReasonSession, add_reason_args, frames_config, reason_totals, segment_config
from phaselabel.config import ReasonConfig
from phaselabel.layout import episode_dir, reason_summary_file_name, reasoning_file_name
from phaselabel.run import reason_dataset

if TYPE_CHECKING:
    from phaselabel.cli.common import Subparsers

__all__ = ["add_samples_args", "reason", "register", "with_samples"]


def add_samples_args(p: argparse.ArgumentParser) -> None:
    """``--samples K`` and ``--sample-temperature T`` (read by :func:`with_samples`)."""
    p.add_argument(
        "--samples",
        type=int,
        default=None,
        metavar="K",
        help="answers asked per phase (default 1); K > 1 samples each phase K times at --sample-temperature and "
        "majority-votes every field (the shares set the rows' confidence); each sample is cached on its own. "
        "The offline kinematic reasoner is deterministic and answers once",
    )
    p.add_argument(
        "--sample-temperature",
        type=float,
        default=None,
        metavar="T",
        help="temperature of each of K > 1 samples (default 0.7; with one answer --temperature applies)",
    )


def with_samples(config: ReasonConfig, args: argparse.Namespace, spec: BackendSpec) -> ReasonConfig:
    """``config`` with ``--samples`` and ``--sample-temperature`` applied; a note on stderr when the offline
    reasoner is asked for samples it will not take."""
    out = replace(
        config,
        samples=config.samples if args.samples is None else args.samples,
        sample_temperature=config.sample_temperature if args.sample_temperature is None else args.sample_temperature,
    )
    if out.samples > 1 and not spec.visual:
        print(
            f"note: --samples {out.samples} applies to a model backend; the offline kinematic reasoner is "
            "deterministic and answers each phase once",
            file=sys.stderr,
        )
    return out


def register(sub: Subparsers) -> None:
    """Add ``reason`` to the ``phaselabel`` subparsers object ``sub``."""
    rea = sub.add_parser(
        "reason",
        help="phase-localised reasoning: write reasoning.json (raw phase answers) per episode",
        description="Segment episodes and describe each phase in order with a vision-language model or the "
        "offline kinematic reasoner (design §3); writes DIR/episode_XXXXXX/reasoning.json next to phases.json.",
    )
    add_reason_args(rea, repeat=True)
    add_samples_args(rea)
    rea.set_defaults(func=reason)


def reason(args: argparse.Namespace) -> int:
    """Reason the selected episodes into ``--out``; exit code 1 when an episode failed."""
    run = ReasonSession(args)
    config, out = with_samples(run.config, args, run.spec), run.out
    try:
        summary = reason_dataset(
            run.source,
            out,
            indices=run.indices,
            backend=run.spec,
            config=config,
            frames=frames_config(args),
            seg_config=segment_config(args),
            cache=run.cache,
            repeat=args.repeat,
            on_episode=run.bars.finished,
            on_stage=run.bars.staged,
        )
    finally:
        run.close()
    d = summary.to_dict()
    totals = reason_totals(summary)
    backend = run.backend
    vl_calls = totals.requests if backend.visual else 0
    fallbacks = ", ".join(f"{n} {why}" for why, n in sorted(totals.fallbacks.items())) or "none"
    who = f"{backend.name} ({backend.model})" + ("" if backend.visual else ", kinematic evidence only, not visual")
    if backend.visual and config.samples > 1:
        who += f", {config.samples} samples per phase at temperature {config.sample_temperature:g}, majority-voted"
    print(f"reasoned {d['episodes_done']} episode(s), {d['phases']} phases with {who}; {d['episodes_failed']} failed")
    print(
        f"  VL calls {vl_calls}, cached hits {totals.cached_hits}, fallbacks {fallbacks}; "
        f"tokens in {totals.tokens_in}, out {totals.tokens_out}; "
        f"estimated cost {totals.cost(config):.4f} (at {config.price_in_per_mtok:g} in / "
        f"{config.price_out_per_mtok:g} out per million tokens); wall {summary.wall_s:.1f} s"
    )
    for index, error in summary.failed:
        print(f"  episode {index}: {error}", file=sys.stderr)
    done = set(summary.done)
    first = next((i for i in run.indices if i in done), None)
    if first is not None:
        print(f"outputs: {out}/episode_XXXXXX/ (first: {episode_dir(out, first) / reasoning_file_name(args.repeat)})")
    print(f"summary: {out / reason_summary_file_name(args.repeat)}")
    return 1 if summary.failed else 0
