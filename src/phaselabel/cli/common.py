"""What every command shares: flags to configs and a backend spec, dataset opening, progress bars, errors.

The command modules (:mod:`~phaselabel.cli.segment`, :mod:`~phaselabel.cli.reason`, …) add their
parsers with these flag groups and turn the parsed namespace into library objects here, so each
command is: parse, build, call one library function, print.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO, TypeAlias

from tqdm import tqdm

from phaselabel.batch.runner import RunSummary
from phaselabel.batch.store import is_url
from phaselabel.batch.tasks import BackendSpec, EpisodeResult, StageEvent
from phaselabel.config import AggregateConfig, FramesConfig, ReasonConfig, SegmentConfig
from phaselabel.datasets.base import EpisodeSource
from phaselabel.datasets.mapping import PROFILES
from phaselabel.datasets.selection import select
from phaselabel.datasets.source import open_source
from phaselabel.errors import ConfigError, DatasetError, PhaselabelError
from phaselabel.reason.backends.base import Backend
from phaselabel.reason.cache import ResponseCache
from phaselabel.reason.run import ReasonTotals

if TYPE_CHECKING:
    #: The object ``ArgumentParser.add_subparsers`` returns; each command module's ``register`` takes it.
    Subparsers: TypeAlias = argparse._SubParsersAction[argparse.ArgumentParser]

__all__ = [
    "ERROR_EXIT",
    "BatchBars",
    "Command",
    "LogProgress",
    "ReasonBars",
    "ReasonSession",
    "add_reason_args",
    "add_segment_args",
    "add_source_args",
    "aggregate_config",
    "backend_spec",
    "checked_backend",
    "error_exit",
    "frames_config",
    "open_dataset",
    "reason_config",
    "reason_totals",
    "run_command",
    "segment_config",
    "setup_logging",
]

#: A command: takes the parsed arguments, returns the exit code.
Command: TypeAlias = Callable[[argparse.Namespace], int]

#: Exit code of a run that stopped on bad input (a :class:`~phaselabel.errors.PhaselabelError`).
ERROR_EXIT = 2


# --- flags ----------------------------------------------------------------------------------------


def out_folder(value: str) -> str:
    """``--out``: a folder (made when missing) or an fsspec URL; an existing file is refused before any work."""
    if not is_url(value) and Path(value).exists() and not Path(value).is_dir():
        raise argparse.ArgumentTypeError(f"{value} is a file; --out takes a folder (it is made when missing)")
    return value


def add_source_args(p: argparse.ArgumentParser, *, dataset_help: str) -> None:
    """The dataset, output folder, episode selection and field mapping flags of a per-episode command."""
    p.add_argument("dataset", help=dataset_help)
    p.add_argument("--out", required=True, type=out_folder, help="output folder")
    p.add_argument("--episodes", default=None, help="episode selection, e.g. 0-2,7 (default: all)")
    p.add_argument("--profile", default=None, choices=PROFILES, help="built-in field mapping (default: guessed)")
    p.add_argument("--mapping", default=None, help="field mapping file (TOML) for dataset folders")


def add_one_episode_args(p: argparse.ArgumentParser) -> None:
    """``LABELS_DIR --dataset D [--profile NAME | --mapping FILE] --episode N``: one labelled episode and its data
    (``render``, ``view``)."""
    p.add_argument("labels_dir", metavar="LABELS_DIR", help="output folder of phaselabel label")
    p.add_argument("--dataset", required=True, help="the dataset the labels were made from (folder, sample, ...)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--profile", choices=PROFILES, help="built-in field mapping (default: guessed)")
    group.add_argument("--mapping", help="field mapping TOML file")
    p.add_argument("--episode", type=int, required=True, help="episode index")


def check_episode(source: EpisodeSource, index: int, dataset: str) -> None:
    """Raise a :class:`DatasetError` naming the first episodes when ``source`` has no episode ``index``."""
    indices = source.indices()
    if index not in indices:
        shown = ", ".join(map(str, indices[:10])) + (", …" if len(indices) > 10 else "")
        raise DatasetError(f"no episode {index} (episodes: {shown})", dataset=dataset)


def add_segment_args(p: argparse.ArgumentParser) -> None:
    """The segmentation flags (read by :func:`segment_config`)."""
    p.add_argument("--no-refine", action="store_true", help="switch off boundary refinement (design §2.1)")
    p.add_argument("--min-phase-s", type=float, default=None, help="minimum phase duration, seconds (default 1.0)")


def add_reason_args(p: argparse.ArgumentParser, *, repeat: bool = False) -> None:
    """Flags shared by ``reason``, ``label`` and ``stability`` (read by :func:`reason_config`, :func:`backend_spec`).

    ``repeat``: also ``--repeat K`` (``reason`` only; ``stability`` numbers its own repeats with ``--repeats``).
    """
    add_source_args(p, dataset_help="a LeRobot or RLDS dataset folder, 'sample' or 'synthetic:…' (as for segment)")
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
    if repeat:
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
    add_segment_args(p)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bars")


# --- flags to configs -----------------------------------------------------------------------------


def segment_config(args: argparse.Namespace) -> SegmentConfig:
    """The segmentation config of ``--no-refine`` and ``--min-phase-s`` (the defaults where not given)."""
    overrides: dict[str, Any] = {}
    if args.no_refine:
        overrides["refine_boundaries"] = False
    if args.min_phase_s is not None:
        overrides["min_phase_s"] = args.min_phase_s
    return SegmentConfig(**overrides)


#: ``(flag attribute, ReasonConfig field)`` of every reasoning flag that overrides a default when given.
_REASON_FLAGS: tuple[tuple[str, str], ...] = (
    ("max_in_flight", "max_in_flight"),
    ("rpm", "requests_per_minute"),
    ("timeout_s", "timeout_s"),
    ("temperature", "temperature"),
    ("seed", "seed"),
    ("max_tokens", "max_tokens"),
    ("max_retries", "max_retries"),
    ("price_in", "price_in_per_mtok"),
    ("price_out", "price_out_per_mtok"),
)


def reason_config(args: argparse.Namespace) -> ReasonConfig:
    """The reasoning config of the :func:`add_reason_args` flags (the defaults where not given)."""
    overrides: dict[str, Any] = {}
    for flag, name in _REASON_FLAGS:
        value = getattr(args, flag)
        if value is not None:
            overrides[name] = value
    if args.no_seed:
        overrides["seed"] = None
    return ReasonConfig(**overrides)


def frames_config(args: argparse.Namespace) -> FramesConfig:
    """The prompt-frame config (no flags yet: the defaults)."""
    return FramesConfig()


def aggregate_config(args: argparse.Namespace) -> AggregateConfig:
    """The aggregation config of ``label``'s ``--no-event-cut``."""
    return AggregateConfig(split_at_events=not args.no_event_cut)


def backend_spec(args: argparse.Namespace) -> BackendSpec:
    """The backend the flags ask for; the API key is read here, from the variable ``--api-key-env`` names.

    Raises:
        ConfigError: ``--model``/``--base-url`` with the kinematic reasoner, or ``--backend openai`` without a model.
    """
    kind = args.backend or ("openai" if args.model else "kinematic")
    if kind == "kinematic":
        if args.model or args.base_url:
            raise ConfigError("--model/--base-url apply to --backend openai, not to the offline kinematic reasoner")
        return BackendSpec(kind="kinematic", structured=args.structured)
    if not args.model:
        raise ConfigError("--backend openai needs --model NAME (the model the endpoint serves)")
    api_key = os.environ.get(args.api_key_env) or None
    if api_key is None:
        print(
            f"note: ${args.api_key_env} is not set; sending no API key (fine for local servers)",
            file=sys.stderr,
        )
    return BackendSpec(
        kind="openai", model=args.model, base_url=args.base_url, api_key=api_key, structured=args.structured
    )


def checked_backend(spec: BackendSpec, config: ReasonConfig, *, preflight: bool = True) -> Backend:
    """Build the backend of ``spec``, check it, and close it again: before a run starts, never during it.

    A backend with a ``preflight()`` (the OpenAI-compatible one) is asked once whether its server answers,
    takes the key and serves the model; a failure stops the command with exit code 2 before any episode.
    The runs build their own backends from the spec (one per worker); the one returned here still tells
    its ``name``, ``model`` and ``visual``. ``preflight=False`` checks the settings only (no request).

    Raises:
        PhaselabelError: the check failed (a :class:`~phaselabel.reason.backends.base.BackendError`).
    """
    backend = spec.build(config)
    try:
        check = getattr(backend, "preflight", None)
        if preflight and callable(check):
            check()
    finally:
        close = getattr(backend, "close", None)
        if callable(close):
            close()
    return backend


# --- datasets -------------------------------------------------------------------------------------


def open_dataset(args: argparse.Namespace, dataset: str, *, name: str | None = None) -> tuple[EpisodeSource, list[int]]:
    """Open ``dataset`` with the ``--profile``/``--mapping`` flags and select the ``--episodes`` of it.

    The source's notes go to stderr, prefixed with ``name`` when given (a run over several datasets).
    """
    source = open_source(dataset, profile=args.profile, mapping=args.mapping)
    for note in getattr(source, "notes", ()):
        print(f"note: {note}" if name is None else f"note: {name}: {note}", file=sys.stderr)
    return source, select(source.indices(), args.episodes)


# --- summaries ------------------------------------------------------------------------------------


def reason_totals(summary: RunSummary) -> ReasonTotals:
    """The reasoning counts of a run's summary (``summary.reasoning``); zeros when no episode was reasoned."""
    r = summary.reasoning or {}

    def count(key: str) -> int:
        value = r.get(key, 0)
        if not isinstance(value, int):
            raise TypeError(f"run summary reasoning {key!r} must be an integer, got {value!r}")
        return value

    fallbacks = r.get("fallbacks", {})
    if not isinstance(fallbacks, dict):
        raise TypeError(f"run summary reasoning 'fallbacks' must be a mapping, got {fallbacks!r}")
    return ReasonTotals(
        phases=count("phases"),
        requests=count("requests"),
        cached_hits=count("cached_hits"),
        fallbacks={str(k): int(v) for k, v in fallbacks.items()},
        tokens_in=count("tokens_in"),
        tokens_out=count("tokens_out"),
    )


# --- progress -------------------------------------------------------------------------------------


class LogProgress:
    """Progress as plain log lines, for runs whose stderr is not a terminal (a log file, a batch job).

    tqdm draws nothing there, so a long run would go silent: one line goes to stderr every
    ``max(1, total // 20)`` episodes (and at the last one), with the rate, the time left and the failures.

    Args:
        total: episodes to do (0 until known; :attr:`total` may be set later).
        disable: no lines (``-q``), and none on a terminal, where the bars show progress.
        stream: where the lines go (default stderr).
    """

    def __init__(self, total: int, *, disable: bool, stream: TextIO | None = None) -> None:
        self.stream = stream or sys.stderr
        self.active = not disable and not self.stream.isatty()
        self.total = total
        self.done = 0
        self.failed = 0
        self.phases = 0
        self.started = time.monotonic()

    def finished(self, ok: bool) -> None:
        """One more episode finished (``ok`` False: it failed); maybe write a line."""
        self.done += 1
        self.failed += not ok
        every = max(1, self.total // 20)
        if self.active and (self.done % every == 0 or self.done == self.total):
            elapsed = max(time.monotonic() - self.started, 1e-9)
            rate = self.done / elapsed
            total = f"/{self.total}" if self.total else ""
            left = f", about {(self.total - self.done) / rate:.0f} s left" if self.total > self.done else ""
            print(
                f"progress: {self.done}{total} episodes ({rate:.2f}/s{left}), {self.phases} phases reasoned, "
                f"{self.failed} failed",
                file=self.stream,
                flush=True,
            )


class ReasonBars:
    """Two progress bars, episodes and phases, fed from the worker threads of a reasoning run."""

    def __init__(self, n_episodes: int, *, disable: bool) -> None:
        self._lock = threading.Lock()
        self.episodes = tqdm(total=n_episodes, desc="episodes", unit="episode", position=0, disable=disable or None)
        # how many phases there are is known only once every episode is segmented: a count, not a moving total
        self.phases = tqdm(total=None, desc="phases reasoned", unit="phase", position=1, disable=disable or None)
        self.log = LogProgress(n_episodes, disable=disable)

    def staged(self, event: StageEvent) -> None:
        """An episode is segmented (its phases are about to be reasoned), or one more phase has its answer."""
        with self._lock:
            if event.stage == "phase":
                self.phases.update(event.count)
                self.log.phases += event.count

    def finished(self, result: EpisodeResult) -> None:
        """An episode finished (or failed)."""
        with self._lock:
            self.episodes.update(1)
            self.log.finished(result.ok)

    def close(self) -> None:
        self.phases.close()
        self.episodes.close()


class BatchBars:
    """Progress of a batch run: episodes finished and, inside them, episodes segmented, phases reasoned
    (of the phases found so far) and episodes aggregated."""

    def __init__(self, *, disable: bool) -> None:
        quiet = disable or None
        self.episodes = tqdm(total=0, desc="episodes", unit="episode", position=0, disable=quiet)
        self.stages = {
            "segment": tqdm(total=0, desc="segmented", unit="episode", position=1, disable=quiet),
            # the number of phases is known only once every episode is segmented: a count, not a moving total
            "phase": tqdm(total=None, desc="phases reasoned", unit="phase", position=2, disable=quiet),
            "aggregate": tqdm(total=0, desc="aggregated", unit="episode", position=3, disable=quiet),
        }
        self.n_failed = 0
        self.log = LogProgress(0, disable=disable)

    def planned(self, n_todo: int) -> None:
        """The run has ``n_todo`` episodes to do."""
        self.episodes.total = n_todo
        self.log.total = n_todo
        for key in ("segment", "aggregate"):
            self.stages[key].total = n_todo
        for b in (self.episodes, *self.stages.values()):
            b.refresh()

    def staged(self, event: StageEvent) -> None:
        if event.stage == "segment":
            self.stages["segment"].update(1)
        elif event.stage == "phase":
            self.stages["phase"].update(event.count)
            self.log.phases += event.count
        elif event.stage == "aggregate":
            self.stages["aggregate"].update(1)

    def finished(self, result: EpisodeResult) -> None:
        self.n_failed += not result.ok
        self.episodes.update(1)
        self.log.finished(result.ok)
        if self.n_failed:
            self.episodes.set_postfix(failed=self.n_failed)

    def close(self) -> None:
        for b in (*self.stages.values(), self.episodes):
            b.close()


# --- a reasoning session --------------------------------------------------------------------------


class ReasonSession:
    """What ``reason`` and ``stability`` both set up from the flags: config, backend, source, cache, progress bars.

    The run is given :attr:`spec` and builds its own backend; :attr:`backend` is built (and closed) here
    only to check the settings before any episode is read and to name who answers.
    """

    def __init__(self, args: argparse.Namespace) -> None:
        self.config = reason_config(args)
        self.spec = backend_spec(args)
        self.backend = checked_backend(self.spec, self.config)
        self.source, self.indices = open_dataset(args, args.dataset)
        self.out = Path(args.out)
        self.cache: ResponseCache | None = None
        if self.backend.visual and not args.no_cache:
            self.cache = ResponseCache(Path(args.cache) if args.cache else self.out / "vl_cache.sqlite")
        self.bars = ReasonBars(len(self.indices), disable=args.quiet)

    def close(self) -> None:
        self.bars.close()
        if self.cache is not None:
            self.cache.close()


# --- running a command ----------------------------------------------------------------------------


def setup_logging(verbose: int) -> None:
    """Log warnings, or with ``-v`` info and ``-vv`` debug, to stderr."""
    level = logging.WARNING - 10 * min(verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")


def error_exit(message: object) -> int:
    """Print ``message`` as the command's error and return the exit code of bad input."""
    print(f"phaselabel: error: {message}", file=sys.stderr)
    return ERROR_EXIT


def run_command(command: Command, args: argparse.Namespace) -> int:
    """Run ``command``; a :class:`~phaselabel.errors.PhaselabelError` is printed and exits with code 2."""
    try:
        return int(command(args))
    except PhaselabelError as exc:
        return error_exit(exc)
