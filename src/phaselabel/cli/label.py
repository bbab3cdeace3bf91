"""The ``label`` command (the whole pipeline, design §2-§4, as a resumable batch run) and ``demo``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from phaselabel.batch import BatchTaskConfig, DatasetJob, SourceSpec, discover_datasets, make_executor, plan_run
from phaselabel.batch.runner import DatasetPlan, run_batch
from phaselabel.batch.store import is_url
from phaselabel.cli.common import (
    BatchBars,
    add_reason_args,
    aggregate_config,
    backend_spec,
    checked_backend,
    frames_config,
    open_dataset,
    reason_config,
    segment_config,
)
from phaselabel.cli.reason import add_samples_args, with_samples
from phaselabel.config import FramesConfig, ReasonConfig, SegmentConfig
from phaselabel.datasets.base import EpisodeSource
from phaselabel.datasets.lerobot import LeRobotDataset
from phaselabel.errors import ConfigError
from phaselabel.export.lerobot_writeback import check_destination, needs_conversion, require_converter
from phaselabel.reason.backends.base import Backend
from phaselabel.reason.cache import ResponseCache
from phaselabel.reason.estimate import RunEstimate, TokenRule, estimate_episodes
from phaselabel.run import write_back_labels

if TYPE_CHECKING:
    from phaselabel.cli.common import Subparsers

__all__ = ["demo", "label", "register"]


def register(sub: Subparsers) -> None:
    """Add ``label`` and ``demo`` to the ``phaselabel`` subparsers object ``sub``."""
    lab = sub.add_parser(
        "label",
        help="segment, reason and aggregate: write streams.json (and phases, reasoning, ELAN, tables) per episode",
        description="The whole pipeline (design §2-§4): kinematic phases, one description per phase, merged and "
        "repaired base/left/right label streams. Finished episodes are skipped unless --force.",
    )
    _add_label_args(lab)
    lab.set_defaults(func=label)

    demo_parser = sub.add_parser(
        "demo",
        help="label the bundled sample offline and say where to look",
        description="Run `phaselabel label sample` with the offline kinematic reasoner.",
    )
    demo_parser.add_argument("--out", default="phaselabel-demo", help="output folder (default ./phaselabel-demo)")
    demo_parser.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    demo_parser.set_defaults(func=demo)


def _add_label_args(p: argparse.ArgumentParser) -> None:
    add_reason_args(p)
    add_samples_args(p)
    p.add_argument(
        "more_datasets",
        nargs="*",
        metavar="DATASET",
        help="more datasets for the same run: each is labelled into DIR/NAME/ (NAME: the folder's name)",
    )
    p.add_argument(
        "--discover",
        action="store_true",
        help="DATASET is a root folder: label every LeRobot/RLDS dataset below it, into DIR/RELATIVE/PATH/",
    )
    p.add_argument(
        "--executor",
        choices=("local", "threads", "ray", "inline"),
        default="local",
        help="local: a process pool on this machine (default); threads: threads of this process (model-bound "
        "runs); ray: tasks on a Ray cluster (--address); inline: this process only",
    )
    p.add_argument(
        "--workers", type=int, default=None, help="worker processes for --executor local (default: one per CPU)"
    )
    p.add_argument("--address", default=None, help="Ray cluster for --executor ray: auto (default) or ray://HOST:10001")
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="print the manifest (what would be labelled) and, for a model backend, the calls and tokens each "
        "episode would spend (--samples counted, cached answers subtracted), then stop: no model is called",
    )
    p.add_argument("--force", action="store_true", help="redo episodes whose streams.json exists")
    p.add_argument(
        "--allow-fallback",
        action="store_true",
        help="exit 0 although some phases fell back to the offline answer (the model failed), and count such "
        "episodes as done on a rerun (by default a rerun asks the model again for them)",
    )
    p.add_argument("--no-figures", action="store_true", help="write no figures")
    p.add_argument(
        "--no-event-cut",
        action="store_true",
        help="aggregate by the design §4 rules alone: do not cut a moving arm's rows at its gripper events",
    )
    p.add_argument(
        "--write-back",
        default=None,
        metavar="DEST",
        help="also write a copy of the LeRobot dataset at DEST with the labels as subtask annotations "
        "(DEST: a new or empty folder; with --force an earlier copy there is replaced)",
    )
    p.add_argument(
        "--write-back-version",
        choices=("v2.1", "v3.0"),
        default=None,
        help="codebase version of the --write-back copy (default: the dataset's); v3.0 converts a v2.1 dataset "
        "with LeRobot's own converter (pip install lerobot)",
    )
    p.add_argument(
        "--link-videos",
        action="store_true",
        help="hard-link the --write-back copy's videos to the dataset's instead of copying them (no extra disk, "
        "but editing a video of the copy in place edits the original)",
    )


def _label_out(out: str, name: str) -> str:
    """The output folder of dataset ``name`` of a several-dataset run: ``OUT/NAME`` (a path or a URL)."""
    if is_url(out):
        return f"{out.rstrip('/')}/{name}"
    return str(Path(out) / name)


def _label_datasets(args: argparse.Namespace) -> list[tuple[str, str]]:
    """``(name, dataset)`` of every dataset the ``label`` arguments name (with ``--discover``: found below them)."""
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


def _check_write_back(args: argparse.Namespace, source: EpisodeSource | None) -> None:
    """The ``--write-back`` checks, before any episode is labelled: a LeRobot source, a usable DEST, the converter."""
    if not isinstance(source, LeRobotDataset):
        name = source.name if source is not None else args.dataset
        raise ConfigError(f"--write-back needs a LeRobot dataset folder; {name!r} is not one")
    if is_url(args.write_back):
        raise ConfigError(f"--write-back takes a local folder, not a URL: {args.write_back}")
    check_destination(source.root, Path(args.write_back), overwrite=args.force)
    if needs_conversion(source.version, args.write_back_version):
        require_converter()


def label(args: argparse.Namespace) -> int:
    """Label the selected episodes of every named dataset; exit code 1 when an episode failed."""
    spec = backend_spec(args)
    config = with_samples(reason_config(args), args, spec)
    backend = checked_backend(spec, config, preflight=False)  # the server is asked once the flags are checked
    executor = make_executor(args.executor, workers=args.workers, address=args.address)
    out: str = args.out
    named = _label_datasets(args)
    several = args.discover or len(named) > 1
    if several and args.write_back:
        raise ConfigError("--write-back applies to a run over one LeRobot dataset")
    if args.write_back is None and (args.write_back_version or args.link_videos):
        raise ConfigError("--write-back-version and --link-videos apply to --write-back DEST")
    jobs: list[DatasetJob] = []
    only: EpisodeSource | None = None
    for name, ds in named:
        source, indices = open_dataset(args, ds, name=name if several else None)
        jobs.append(
            DatasetJob(
                name=name,
                source=SourceSpec(dataset=ds, profile=args.profile, mapping=args.mapping),
                out_dir=_label_out(out, name) if several else out,
                indices=tuple(indices),
            )
        )
        only = None if several else source
    if args.write_back is not None:
        _check_write_back(args, only)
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
        frames=frames_config(args),
        segment=segment_config(args),
        cache_path=cache_path,
        figures=not args.no_figures,
        aggregate=aggregate_config(args),
    )

    def show_plan(plans: Sequence[DatasetPlan]) -> None:
        todo = sum(len(p.todo) for p in plans)
        done = sum(len(p.done) for p in plans)
        if several or args.dry_run:
            print(f"manifest: {len(plans)} dataset(s), {todo} episode(s) to label, {done} already done")
            for p in plans:
                print(f"  {p.job.name}: {len(p.todo)} to do, {len(p.done)} done ({len(p.job.indices)} selected)")

    if args.dry_run:
        plans = plan_run(jobs, force=args.force, allow_fallback=args.allow_fallback)
        show_plan(plans)
        _print_estimate(args, plans, backend, config, task_config, cache_path, several=several)
        return 0
    checked_backend(spec, config)
    bars = BatchBars(disable=args.quiet)

    def planned(plans: Sequence[DatasetPlan]) -> None:
        show_plan(plans)
        bars.planned(sum(len(p.todo) for p in plans))

    try:
        batch = run_batch(
            jobs,
            config=task_config,
            executor=executor,
            force=args.force,
            allow_fallback=args.allow_fallback,
            out_dir=out,
            on_plan=planned,
            on_result=bars.finished,
            on_stage=bars.staged,
        )
    finally:
        bars.close()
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
        f"{done} episode(s) in {batch.wall_s:.1f} s ({done / max(batch.wall_s, 1e-9):.2f} episodes/s) "
        f"on {executor.describe()}"
    )
    failures = batch.failed
    if failures:
        print(f"{len(failures)} episode(s) failed:", file=sys.stderr)
    for name, index, error in failures:
        print(f"  {name + ' ' if several else ''}episode {index}: {error}", file=sys.stderr)
    fell_back = [(name, s) for name, s in zip(batch.names, batch.datasets, strict=True) if s.fallbacks]
    n_fell = sum(s.n_fallback_phases for _, s in fell_back)
    if n_fell:
        print(
            f"{n_fell} phase(s) of {sum(len(s.fallbacks) for _, s in fell_back)} episode(s) fell back to the offline "
            "answer because the model failed (reasons in run_summary.json; a rerun asks again"
            + (")" if not args.allow_fallback else "; --allow-fallback: counted as done)"),
            file=sys.stderr,
        )
        for name, s in fell_back:
            for index in sorted(s.fallbacks)[:20]:
                phases = ", ".join(map(str, s.fallbacks[index]))
                print(f"  {name + ' ' if several else ''}episode {index}: phases {phases}", file=sys.stderr)
    where = f"{out}/NAME" if several else out
    print(f"outputs: {where}/episode_XXXXXX/streams.json, {where}/labels.jsonl, {where}/labels.csv")
    print(f"summary: {out.rstrip('/')}/run_summary.json, manifest: {out.rstrip('/')}/manifest.json")
    if args.write_back and only is not None:
        s = batch.datasets[0]
        labelled = sorted(set(s.done) | set(s.skipped))
        dest = write_back_labels(
            only,
            out,
            args.write_back,
            indices=labelled,
            overwrite=args.force,
            version=args.write_back_version,
            link_videos=args.link_videos,
        )
        print(f"labelled copy of the dataset: {dest}")
    return 1 if failures or (n_fell and not args.allow_fallback) else 0


def _print_estimate(
    args: argparse.Namespace,
    plans: Sequence[DatasetPlan],
    backend: Backend,
    config: ReasonConfig,
    task: BatchTaskConfig,
    cache_path: str | None,
    *,
    several: bool,
) -> None:
    """``--dry-run``: the model calls and tokens each episode to do would spend (:mod:`phaselabel.reason.estimate`)."""
    if not any(plan.todo for plan in plans):
        return
    if not backend.visual:
        print("no model calls: the offline kinematic reasoner answers from the signals")
        return
    rule = TokenRule()
    # a dry run creates nothing: an existing cache is read, a missing one stays missing
    cache = ResponseCache(cache_path) if cache_path is not None and Path(cache_path).is_file() else None
    total = RunEstimate()
    try:
        for plan in plans:
            source = plan.job.source.open()
            try:
                for index, est in estimate_episodes(
                    source,
                    plan.todo,
                    backend=backend,
                    config=config,
                    frames=task.frames or FramesConfig(),
                    segment=task.segment or SegmentConfig(),
                    cache=cache,
                    schema_in_prompt=args.structured in ("json_object", "none"),
                    rule=rule,
                ):
                    head = f"{plan.job.name} " if several else ""
                    print(
                        f"  {head}episode {index}: {est.phases} phases, {est.calls} calls ({est.cached} cached"
                        + (", 1 for the object inventory" if est.inventory_calls else "")
                        + f"), {est.pictures} pictures; tokens in {est.prompt_tokens:,} (text {est.text_tokens:,}, "
                        f"images {est.image_tokens:,}), out about {est.answer_tokens:,}"
                    )
                    total += est
            finally:
                close = getattr(source, "close", None)
                if callable(close):
                    close()
    finally:
        if cache is not None:
            cache.close()
    k = config.samples
    print(
        f"would spend: {total.calls} model calls for {total.phases} phases of {total.episodes} episode(s) "
        f"({k} sample(s) per phase, {total.cached} answer(s) already cached"
        + (f", {total.inventory_calls} object inventory call(s)" if total.inventory_calls else "")
        + f"), {total.pictures} pictures; tokens in "
        f"{total.prompt_tokens:,} (text {total.text_tokens:,}, images {total.image_tokens:,}), out about "
        f"{total.answer_tokens:,}; estimated cost {total.cost(config):.4f} (at {config.price_in_per_mtok:g} in / "
        f"{config.price_out_per_mtok:g} out per million tokens)"
    )
    print(
        f"tokens are estimates: text at {rule.chars_per_token:g} characters per token; each picture "
        f"ceil(w/{rule.image_token_px})*ceil(h/{rule.image_token_px}) tokens (one per {rule.image_token_px}x"
        f"{rule.image_token_px} px, as Qwen2.5-VL counts); answers at the length of an offline answer; retries and "
        "re-asks not counted; after the first phase that needs a call, an episode's later phases count as calls "
        "(their prompts carry an answer not known yet)"
    )


def demo(args: argparse.Namespace) -> int:
    """``phaselabel label sample`` into ``--out`` with the offline reasoner, then say which files to open."""
    parser = argparse.ArgumentParser(prog="phaselabel label")
    _add_label_args(parser)
    code = label(parser.parse_args(["sample", "--out", args.out] + (["-q"] if args.quiet else [])))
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
