"""Command line: parse arguments, build the config, call one library function, print the outcome."""

from __future__ import annotations

import argparse
import logging
import os
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from phaselabel import __version__
from phaselabel.config import AggregateConfig, FramesConfig, ReasonConfig, SegmentConfig
from phaselabel.errors import ConfigError, PhaselabelError

if TYPE_CHECKING:
    from phaselabel.reason.backends.base import Backend
    from phaselabel.reason.run import PhaseReasoning, ReasonOutcome

__all__ = ["main"]

#: Modules that add their own subcommands: each has ``register(sub)`` taking the subparsers object
#: and setting ``func`` on every parser it adds (kept apart so each command's code lives with its package).
_COMMAND_MODULES: tuple[str, ...] = ("phaselabel.review.cli", "phaselabel.evaluate.cli")


def _segment_config(args: argparse.Namespace) -> SegmentConfig:
    overrides: dict[str, object] = {}
    if args.no_refine:
        overrides["refine_boundaries"] = False
    if args.min_phase_s is not None:
        overrides["min_phase_s"] = args.min_phase_s
    return SegmentConfig(**overrides)  # type: ignore[arg-type]


def _cmd_segment(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from phaselabel.datasets.selection import select
    from phaselabel.datasets.source import open_source
    from phaselabel.run import segment_dataset

    source = open_source(args.dataset, profile=args.profile, mapping=args.mapping)
    for note in getattr(source, "notes", ()):
        print(f"note: {note}", file=sys.stderr)
    indices = select(source.indices(), args.episodes)
    cfg = _segment_config(args)
    out = Path(args.out)
    bar = tqdm(total=len(indices), desc="segment", unit="episode", disable=args.quiet or None)

    def progress(outcome: object) -> None:
        bar.update(1)

    try:
        summary = segment_dataset(
            source, out, indices=indices, config=cfg, figures=not args.no_figures, on_episode=progress
        )
    finally:
        bar.close()
    d = summary.to_dict()
    print(
        f"segmented {d['episodes_done']} episode(s) into {d['phases']} phases "
        f"({d['gripper_events']} gripper events); {d['episodes_failed']} failed"
    )
    for f in summary.failed:
        print(f"  episode {f.index}: {f.error}", file=sys.stderr)
    first = next((o for o in summary.outcomes if o.ok), None)
    if first is not None:
        print(f"outputs: {out}/episode_XXXXXX/ (first: {out / first.files[0]})")
    print(f"summary: {out / 'segment_summary.json'}")
    return 1 if summary.failed else 0


def _reason_config(args: argparse.Namespace) -> ReasonConfig:
    overrides: dict[str, Any] = {}
    for flag, name in (
        ("max_in_flight", "max_in_flight"),
        ("rpm", "requests_per_minute"),
        ("timeout_s", "timeout_s"),
        ("temperature", "temperature"),
        ("seed", "seed"),
        ("max_tokens", "max_tokens"),
        ("max_retries", "max_retries"),
        ("price_in", "price_in_per_mtok"),
        ("price_out", "price_out_per_mtok"),
    ):
        value = getattr(args, flag)
        if value is not None:
            overrides[name] = value
    if args.no_seed:
        overrides["seed"] = None
    return ReasonConfig(**overrides)


def _backend(args: argparse.Namespace, config: ReasonConfig) -> Backend:
    """The backend the flags ask for; the API key is read here, from the variable ``--api-key-env`` names."""
    kind = args.backend or ("openai" if args.model else "kinematic")
    if kind == "kinematic":
        if args.model or args.base_url:
            raise ConfigError("--model/--base-url apply to --backend openai, not to the offline kinematic reasoner")
        from phaselabel.reason.backends.kinematic import KinematicBackend

        return KinematicBackend()
    if not args.model:
        raise ConfigError("--backend openai needs --model NAME (the model the endpoint serves)")
    from phaselabel.reason.backends.openai_compat import OpenAICompatBackend

    api_key = os.environ.get(args.api_key_env) or None
    if api_key is None:
        print(
            f"note: ${args.api_key_env} is not set; sending no API key (fine for local servers)",
            file=sys.stderr,
        )
    return OpenAICompatBackend(
        model=args.model, base_url=args.base_url, api_key=api_key, config=config, structured=args.structured
    )


class _Bars:
    """Two progress bars, episodes and phases, fed from the worker threads."""

    def __init__(self, n_episodes: int, *, disable: bool) -> None:
        from tqdm import tqdm

        self._lock = threading.Lock()
        self.episodes = tqdm(total=n_episodes, desc="episodes", unit="episode", position=0, disable=disable or None)
        self.phases = tqdm(total=0, desc="phases", unit="phase", position=1, disable=disable or None)

    def episode_started(self, index: int, n_phases: int) -> None:
        with self._lock:
            self.phases.total = (self.phases.total or 0) + n_phases
            self.phases.refresh()

    def phase_done(self, index: int, record: PhaseReasoning) -> None:
        with self._lock:
            self.phases.update(1)

    def episode_done(self, outcome: ReasonOutcome) -> None:
        with self._lock:
            self.episodes.update(1)

    def close(self) -> None:
        self.phases.close()
        self.episodes.close()


class _Session:
    """What ``reason`` and ``label`` both set up from the flags: config, backend, source, cache, progress bars."""

    def __init__(self, args: argparse.Namespace) -> None:
        from phaselabel.datasets.selection import select
        from phaselabel.datasets.source import open_source
        from phaselabel.reason.cache import ResponseCache

        self.config = _reason_config(args)
        self.backend = _backend(args, self.config)
        self.source = open_source(args.dataset, profile=args.profile, mapping=args.mapping)
        for note in getattr(self.source, "notes", ()):
            print(f"note: {note}", file=sys.stderr)
        self.indices = select(self.source.indices(), args.episodes)
        self.out = Path(args.out)
        self.cache = None
        if self.backend.visual and not args.no_cache:
            self.cache = ResponseCache(Path(args.cache) if args.cache else self.out / "vl_cache.sqlite")
        self.bars = _Bars(len(self.indices), disable=args.quiet)

    def close(self) -> None:
        self.bars.close()
        if self.cache is not None:
            self.cache.close()
        close = getattr(self.backend, "close", None)
        if callable(close):
            close()


def _cmd_reason(args: argparse.Namespace) -> int:
    from phaselabel.reason.run import reason_dataset

    run = _Session(args)
    config, out = run.config, run.out
    try:
        summary = reason_dataset(
            run.source,
            out,
            indices=run.indices,
            backend=run.backend,
            config=config,
            frames=FramesConfig(),
            seg_config=_segment_config(args),
            cache=run.cache,
            repeat=args.repeat,
            progress=run.bars,
        )
    finally:
        run.close()
    d = summary.to_dict()
    fallbacks = ", ".join(f"{n} {reason}" for reason, n in sorted(summary.totals.fallbacks.items())) or "none"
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
    from phaselabel.layout import reason_summary_file_name

    print(f"summary: {out / reason_summary_file_name(args.repeat)}")
    return 1 if summary.failed else 0


def _label_out(out: str, name: str) -> str:
    """The output folder of dataset ``name`` of a several-dataset run: ``OUT/NAME`` (a path or a URL)."""
    from phaselabel.batch.store import is_url

    if is_url(out):
        return f"{out.rstrip('/')}/{name}"
    return str(Path(out) / name)


def _label_datasets(args: argparse.Namespace) -> list[tuple[str, str]]:
    """``(name, dataset)`` of every dataset the ``label`` arguments name (with ``--discover``: found below them)."""
    from phaselabel.batch import discover_datasets

    given = [args.dataset, *args.more_datasets]
    if not args.discover:
        named: list[tuple[str, str]] = []
        taken: set[str] = set()
        for ds in given:
            base = Path(ds).name or ds
            name, n = base, 1
            while name in taken:
                n += 1
                name = f"{base}-{n}"
            taken.add(name)
            named.append((name, ds))
        return named
    found = []
    for root in given:
        for d in discover_datasets(root):
            name = d.name if len(given) == 1 else f"{Path(root).name}/{d.name}"
            found.append((name, str(d.path)))
    return found


def _cmd_label(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from phaselabel.batch import BackendSpec, BatchTaskConfig, DatasetJob, SourceSpec, make_executor, plan_run
    from phaselabel.batch.runner import DatasetPlan, run_batch
    from phaselabel.batch.store import is_url
    from phaselabel.batch.tasks import EpisodeResult, StageEvent
    from phaselabel.datasets.selection import select
    from phaselabel.datasets.source import EpisodeSource, open_source

    config = _reason_config(args)
    backend = _backend(args, config)  # checks the flags (and says when no API key is set)
    close = getattr(backend, "close", None)
    if callable(close):
        close()
    spec = BackendSpec(
        kind="openai" if backend.name == "openai" else "kinematic",
        model=args.model,
        base_url=args.base_url,
        api_key=(os.environ.get(args.api_key_env) or None) if backend.visual else None,
        structured=args.structured,
    )
    executor = make_executor(args.executor, workers=args.workers, address=args.address)
    out: str = args.out
    named = _label_datasets(args)
    several = args.discover or len(named) > 1
    if several and args.write_back:
        raise ConfigError("--write-back applies to a run over one LeRobot dataset")
    jobs: list[DatasetJob] = []
    only: EpisodeSource | None = None
    for name, ds in named:
        source = open_source(ds, profile=args.profile, mapping=args.mapping)
        for note in getattr(source, "notes", ()):
            print(f"note: {note}" if not several else f"note: {name}: {note}", file=sys.stderr)
        indices = select(source.indices(), args.episodes)
        jobs.append(
            DatasetJob(
                name=name,
                source=SourceSpec(dataset=ds, profile=args.profile, mapping=args.mapping),
                out_dir=_label_out(out, name) if several else out,
                indices=tuple(indices),
            )
        )
        only = None if several else source
    cache_path: str | None = None
    if backend.visual and not args.no_cache:
        if args.cache:
            cache_path = args.cache
        elif is_url(out):
            raise ConfigError("--out is a URL: give --cache FILE, a local (or shared-disk) SQLite file")
        else:
            cache_path = str(Path(out) / "vl_cache.sqlite")
    task_config = BatchTaskConfig(
        backend=spec,
        reason=config,
        frames=FramesConfig(),
        segment=_segment_config(args),
        cache_path=cache_path,
        figures=not args.no_figures,
        aggregate=AggregateConfig(split_at_events=not args.no_event_cut),
    )

    def show_plan(plans: Sequence[DatasetPlan]) -> None:
        todo = sum(len(p.todo) for p in plans)
        done = sum(len(p.done) for p in plans)
        if several or args.dry_run:
            print(f"manifest: {len(plans)} dataset(s), {todo} episode(s) to label, {done} already done")
            for p in plans:
                print(f"  {p.job.name}: {len(p.todo)} to do, {len(p.done)} done ({len(p.job.indices)} selected)")

    if args.dry_run:
        show_plan(plan_run(jobs, force=args.force))
        return 0
    quiet = args.quiet or None
    bar = tqdm(total=0, desc="episodes", unit="episode", position=0, disable=quiet)
    # stages inside the episodes: episodes segmented, phases reasoned (of the phases found so far), aggregated
    stage_bars = {
        "segment": tqdm(total=0, desc="segmented", unit="episode", position=1, disable=quiet),
        "phase": tqdm(total=0, desc="phases reasoned", unit="phase", position=2, disable=quiet),
        "aggregate": tqdm(total=0, desc="aggregated", unit="episode", position=3, disable=quiet),
    }
    n_failed = 0

    def planned(plans: Sequence[DatasetPlan]) -> None:
        show_plan(plans)
        bar.total = sum(len(p.todo) for p in plans)
        for key in ("segment", "aggregate"):
            stage_bars[key].total = bar.total
        for b in (bar, *stage_bars.values()):
            b.refresh()

    def staged(event: StageEvent) -> None:
        if event.stage == "segment":
            phases = stage_bars["phase"]
            phases.total = (phases.total or 0) + event.count
            phases.refresh()
            stage_bars["segment"].update(1)
        elif event.stage == "phase":
            stage_bars["phase"].update(event.count)
        elif event.stage == "aggregate":
            stage_bars["aggregate"].update(1)

    def finished(result: EpisodeResult) -> None:
        nonlocal n_failed
        n_failed += not result.ok
        bar.update(1)
        if n_failed:
            bar.set_postfix(failed=n_failed)

    try:
        batch = run_batch(
            jobs,
            config=task_config,
            executor=executor,
            force=args.force,
            out_dir=out,
            on_plan=planned,
            on_result=finished,
            on_stage=staged,
        )
    finally:
        for b in (*stage_bars.values(), bar):
            b.close()
    for name, summary in zip(batch.names, batch.datasets, strict=True):
        d = summary.to_dict()
        rows = d["rows"]
        assert isinstance(rows, dict)
        head = f"{name}: " if several else ""
        print(
            f"{head}labelled {d['episodes_done']} episode(s) ({d['episodes_skipped']} already done, "
            f"{d['episodes_failed']} failed): {d['phases']} phases -> rows base {rows.get('base', 0)}, "
            f"left {rows.get('left', 0)}, right {rows.get('right', 0)}"
        )
        repairs = ", ".join(f"{k} {v}" for k, v in dict(d["repairs"]).items()) or "none"  # type: ignore[call-overload]
        unknown = sum(summary.unknown_verbs.values())
        print(f"  repairs applied: {repairs}; unknown verbs: {unknown}")
        if summary.reasoning is not None:
            r = summary.reasoning
            print(
                f"  reasoning with {backend.name} ({backend.model}): VL calls {r.get('vl_calls')}, cached hits "
                f"{r.get('cached_hits')}, tokens in {r.get('tokens_in')}, out {r.get('tokens_out')}, "
                f"estimated cost {r.get('estimated_cost', 0.0)}"
            )
    done = sum(len(s.done) for s in batch.datasets)
    print(
        f"{done} episode(s) in {batch.wall_s:.1f} s ({done / max(batch.wall_s, 1e-9):.2f} episodes/s) with {executor!r}"
    )
    failures = batch.failed
    if failures:
        print(f"{len(failures)} episode(s) failed:", file=sys.stderr)
    for name, index, error in failures:
        print(f"  {name + ' ' if several else ''}episode {index}: {error}", file=sys.stderr)
    where = f"{out}/NAME" if several else out
    print(f"outputs: {where}/episode_XXXXXX/streams.json, {where}/labels.jsonl, {where}/labels.csv")
    print(f"summary: {out.rstrip('/')}/run_summary.json, manifest: {out.rstrip('/')}/manifest.json")
    if args.write_back and only is not None:
        from phaselabel.run import write_back_labels

        s = batch.datasets[0]
        labelled = sorted(set(s.done) | set(s.skipped))
        dest = write_back_labels(only, out, args.write_back, indices=labelled)
        print(f"labelled copy of the dataset: {dest}")
    return 1 if failures else 0


def _cmd_demo(args: argparse.Namespace) -> int:
    parser = build_parser()
    argv = ["label", "sample", "--out", args.out] + (["-q"] if args.quiet else [])
    code = _cmd_label(parser.parse_args(argv))
    folder = Path(args.out) / "episode_000000"
    print(
        "\nlook at:\n"
        f"  {folder / 'streams.png'}   phases, per-phase answers and the merged label streams\n"
        f"  {folder / 'phases.png'}    how the kinematic phases were built\n"
        f"  {folder / 'streams.json'}  the labels (also {Path(args.out) / 'labels.csv'}, {folder / 'labels.eaf'})\n"
        "the answers come from the offline kinematic reasoner; add --model/--base-url to `phaselabel label` "
        "for a vision-language model"
    )
    return code


def _add_reason_args(p: argparse.ArgumentParser) -> None:
    """Flags shared by ``reason`` and ``label``."""
    p.add_argument("dataset", help="a LeRobot or RLDS dataset folder, 'sample' or 'synthetic:…' (as for segment)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--episodes", default=None, help="episode selection, e.g. 0-2,7 (default: all)")
    p.add_argument("--profile", default=None, help="built-in field mapping: galaxea, behavior1k or generic")
    p.add_argument("--mapping", default=None, help="field mapping file (TOML) for dataset folders")
    p.add_argument(
        "--backend",
        choices=("kinematic", "openai"),
        default=None,
        help="who answers (default: openai when --model is given, else the offline kinematic reasoner)",
    )
    p.add_argument("--model", default=None, help="model name for --backend openai")
    p.add_argument("--base-url", default=None, help="OpenAI-compatible endpoint, e.g. http://localhost:8000/v1")
    p.add_argument(
        "--api-key-env",
        default="OPENAI_API_KEY",
        metavar="VAR",
        help="environment variable holding the API key (default OPENAI_API_KEY; unset: no key)",
    )
    p.add_argument(
        "--structured",
        choices=("auto", "json_schema", "json_object", "guided_json", "none"),
        default="auto",
        help="how the answer schema is requested (default auto: the first the server accepts)",
    )
    p.add_argument("--max-in-flight", type=int, default=None, help="most requests in flight at once (default 4)")
    p.add_argument("--rpm", type=float, default=None, help="most requests per minute (default: no limit)")
    p.add_argument("--timeout-s", type=float, default=None, help="per-request timeout, seconds (default 60)")
    p.add_argument("--max-retries", type=int, default=None, help="retries on 429/5xx/timeouts (default 4)")
    p.add_argument("--temperature", type=float, default=None, help="sampling temperature (default 0)")
    p.add_argument("--seed", type=int, default=None, help="sampling seed sent to the model (default 0)")
    p.add_argument("--no-seed", action="store_true", help="send no sampling seed")
    p.add_argument("--max-tokens", type=int, default=None, help="most tokens per reply (default 700)")
    p.add_argument(
        "--repeat",
        type=int,
        default=0,
        metavar="K",
        help="repeat index K for stability runs: a new K asks every phase again (the cache is keyed by it); "
        "writes reasoning_repeatK.json for K > 0",
    )
    p.add_argument("--cache", default=None, metavar="FILE", help="response cache (default DIR/vl_cache.sqlite)")
    p.add_argument("--no-cache", action="store_true", help="ask every phase, store nothing")
    p.add_argument("--price-in", type=float, default=None, metavar="X", help="price per million input tokens")
    p.add_argument("--price-out", type=float, default=None, metavar="Y", help="price per million output tokens")
    p.add_argument("--no-refine", action="store_true", help="switch off boundary refinement (SPEC §2.1)")
    p.add_argument("--min-phase-s", type=float, default=None, help="minimum phase duration, seconds (default 1.0)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bars")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``phaselabel`` command."""
    parser = argparse.ArgumentParser(prog="phaselabel", description=__doc__)
    parser.add_argument("--version", action="version", version=f"phaselabel {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    sub = parser.add_subparsers(dest="command", required=True)

    seg = sub.add_parser(
        "segment",
        help="kinematic segmentation: write phases.json and figures per episode",
        description="Segment episodes into activity phases (SPEC §2) and write DIR/episode_XXXXXX/phases.json.",
    )
    seg.add_argument(
        "dataset",
        help="a LeRobot or RLDS dataset folder, 'sample', 'synthetic:SCENARIO[:SEED][@FPS]' or 'synthetic:suite'",
    )
    seg.add_argument("--out", required=True, help="output folder")
    seg.add_argument("--episodes", default=None, help="episode selection, e.g. 0-2,7 (default: all)")
    seg.add_argument("--profile", default=None, help="built-in field mapping: galaxea, behavior1k or generic")
    seg.add_argument("--mapping", default=None, help="field mapping file (TOML) for dataset folders")
    seg.add_argument("--no-figures", action="store_true", help="write phases.json only")
    seg.add_argument("--no-refine", action="store_true", help="switch off boundary refinement (SPEC §2.1)")
    seg.add_argument("--min-phase-s", type=float, default=None, help="minimum phase duration, seconds (default 1.0)")
    seg.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    seg.set_defaults(func=_cmd_segment)

    rea = sub.add_parser(
        "reason",
        help="phase-localised reasoning: write reasoning.json (raw phase answers) per episode",
        description="Segment episodes and describe each phase in order with a vision-language model or the "
        "offline kinematic reasoner (SPEC §3); writes DIR/episode_XXXXXX/reasoning.json next to phases.json.",
    )
    _add_reason_args(rea)
    rea.set_defaults(func=_cmd_reason)

    lab = sub.add_parser(
        "label",
        help="segment, reason and aggregate: write streams.json (and phases, reasoning, ELAN, tables) per episode",
        description="The whole pipeline (SPEC §2-§4): kinematic phases, one description per phase, merged and "
        "repaired base/left/right label streams. Finished episodes are skipped unless --force.",
    )
    _add_reason_args(lab)
    lab.add_argument(
        "more_datasets",
        nargs="*",
        metavar="DATASET",
        help="more datasets for the same run: each is labelled into DIR/NAME/ (NAME: the folder's name)",
    )
    lab.add_argument(
        "--discover",
        action="store_true",
        help="DATASET is a root folder: label every LeRobot/RLDS dataset below it, into DIR/RELATIVE/PATH/",
    )
    lab.add_argument(
        "--executor",
        choices=("local", "ray", "inline"),
        default="local",
        help="local: a process pool on this machine (default); ray: tasks on a Ray cluster (--address); "
        "inline: this process only",
    )
    lab.add_argument(
        "--workers", type=int, default=None, help="worker processes for --executor local (default: one per CPU)"
    )
    lab.add_argument(
        "--address", default=None, help="Ray cluster for --executor ray: auto (default) or ray://HOST:10001"
    )
    lab.add_argument("--dry-run", action="store_true", help="print the manifest (what would be labelled) and stop")
    lab.add_argument("--force", action="store_true", help="redo episodes whose streams.json exists")
    lab.add_argument("--no-figures", action="store_true", help="write no streams.png")
    lab.add_argument(
        "--no-event-cut",
        action="store_true",
        help="aggregate by the SPEC §4 rules alone: do not cut a moving arm's rows at its gripper events",
    )
    lab.add_argument(
        "--write-back",
        default=None,
        metavar="DEST",
        help="also write a copy of the LeRobot dataset at DEST with the labels as subtask annotations",
    )
    lab.set_defaults(func=_cmd_label)

    demo = sub.add_parser(
        "demo",
        help="label the bundled sample offline and say where to look",
        description="Run `phaselabel label sample` with the offline kinematic reasoner.",
    )
    demo.add_argument("--out", default="phaselabel-demo", help="output folder (default ./phaselabel-demo)")
    demo.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    demo.set_defaults(func=_cmd_demo)

    import importlib

    for name in _COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``phaselabel`` command; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(args.func(args))
    except PhaselabelError as exc:
        print(f"phaselabel: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
