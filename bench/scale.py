"""Batch scaling: episodes/s of the executors and the run's peak memory, on long synthetic episodes.

Prints markdown tables of
* episodes/s for the local executor with 1 and 2 worker processes and for Ray with 2 CPUs, for the
  ``segment`` stage (``phases.json`` only) and the whole ``label`` stage with the offline kinematic
  reasoner (no figures);
* the peak resident memory (RSS, summed over the whole process tree: the parent and every worker) of a
  ``label`` run with 2 workers at a small and a large episode count.

Episodes are ``--duration-s`` long (default 300 s at 15 Hz: 4,500 frames), built by concatenating
synthetic ``kitchen`` episodes (generated once per worker process, so the benchmark measures the
pipeline and the executors rather than the generator). Every run starts its worker processes inside
the timed region, as a user's run does.

Usage::

    python bench/scale.py                      # 500 episodes of 5 minutes, memory at 100 and 500
    python bench/scale.py --episodes 50 --duration-s 60 --memory-episodes 20,50   # a quick look
"""

from __future__ import annotations

import argparse
import logging
import os
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import psutil  # type: ignore[import-untyped]
from numpy.typing import NDArray

from phaselabel.batch import (
    BatchTaskConfig,
    DatasetJob,
    EpisodeResult,
    Executor,
    LocalExecutor,
    RayExecutor,
    SourceSpec,
    run_batch,
)
from phaselabel.datasets.base import EpisodeSource
from phaselabel.datasets.synthetic import generate
from phaselabel.episode import Episode

#: Kitchen episodes (seeds) a worker concatenates into long episodes.
PARTS = 4

_FIELDS = (
    "left_ee",
    "right_ee",
    "left_arm_q",
    "right_arm_q",
    "left_gripper",
    "right_gripper",
    "left_gripper_state",
    "right_gripper_state",
    "base_velocity",
    "torso",
)

_PART_CACHE: dict[float, list[Episode]] = {}


def _parts(fps: float) -> list[Episode]:
    if fps not in _PART_CACHE:
        _PART_CACHE[fps] = [generate("kitchen", seed=s, fps=fps).episode for s in range(PARTS)]
    return _PART_CACHE[fps]


@dataclass
class LongSyntheticSource(EpisodeSource):
    """``n_episodes`` synthetic episodes of ``duration_s`` seconds each (kitchen episodes end to end).

    Episode ``i`` starts with kitchen seed ``i % PARTS`` and cycles through the others; every episode
    has exactly ``round(duration_s * fps)`` frames.
    """

    n_episodes: int
    duration_s: float = 300.0
    fps: float = 15.0
    name: str = field(default="")

    def __post_init__(self) -> None:
        self.name = self.name or f"long-synthetic:{self.n_episodes}x{self.duration_s:g}s@{self.fps:g}Hz"

    def indices(self) -> list[int]:
        return list(range(self.n_episodes))

    def load(self, index: int) -> Episode:
        parts = _parts(self.fps)
        n = round(self.duration_s * self.fps)
        chosen: list[Episode] = []
        total, k = 0, index % PARTS
        while total < n:
            chosen.append(parts[k % PARTS])
            total += chosen[-1].n_frames
            k += 1

        def cat(name: str) -> NDArray[np.float64]:
            return np.concatenate([getattr(p, name) for p in chosen])[:n]

        return Episode.build(
            episode_id=f"long:{index}",
            episode_index=index,
            fps=self.fps,
            n_frames=n,
            task=chosen[0].task,
            **{name: cat(name) for name in _FIELDS},  # type: ignore[arg-type]
        )


class PeakRSS:
    """Samples the summed RSS of this process and all its descendants every ``period_s`` seconds."""

    def __init__(self, period_s: float = 0.05) -> None:
        self.period_s = period_s
        self.peak_bytes = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _sample(self) -> int:
        me = psutil.Process()
        total = 0
        for p in [me, *me.children(recursive=True)]:
            try:
                total += p.memory_info().rss
            except psutil.Error:
                continue
        return total

    def _run(self) -> None:
        while not self._stop.is_set():
            self.peak_bytes = max(self.peak_bytes, self._sample())
            self._stop.wait(self.period_s)

    def __enter__(self) -> PeakRSS:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self.peak_bytes = max(self.peak_bytes, self._sample())


@dataclass
class Timing:
    stage: str
    executor: str
    cpus: int
    episodes: int
    wall_s: float
    steady: float
    task_ms: float

    @property
    def rate(self) -> float:
        return self.episodes / self.wall_s


def run_once(
    source: LongSyntheticSource, stage: Literal["label", "segment"], executor: Executor, n: int
) -> tuple[float, float, float]:
    """One run over the first ``n`` episodes into a fresh folder.

    Returns:
        The run's wall time (worker start, plan, tasks, tables, summaries), seconds; the steady
        rate, episodes/s, between the first and the last episode result (no worker start, no tables);
        and the mean in-task time per episode (:attr:`EpisodeResult.wall_s`, in the worker), ms.
    """
    stamps: list[float] = []
    in_task: list[float] = []

    def on_result(result: EpisodeResult) -> None:
        stamps.append(time.perf_counter())
        in_task.append(result.wall_s)

    with tempfile.TemporaryDirectory(prefix="phaselabel-scale-") as out:
        job = DatasetJob(name="long", source=SourceSpec(source=source), out_dir=out, indices=tuple(range(n)))
        started = time.perf_counter()
        batch = run_batch(
            [job],
            config=BatchTaskConfig(stage=stage, figures=False),
            executor=executor,
            on_result=on_result,
        )
        wall = time.perf_counter() - started
    if batch.failed:
        raise SystemExit(f"{len(batch.failed)} episode(s) failed, first: {batch.failed[0]}")
    steady = (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 1 else float("nan")
    task_ms = 1000.0 * sum(in_task) / len(in_task) if in_task else float("nan")
    return wall, steady, task_ms


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=500, help="episodes per timed run (default 500)")
    parser.add_argument("--duration-s", type=float, default=300.0, help="episode length, seconds (default 300)")
    parser.add_argument("--fps", type=float, default=15.0, help="frame rate, Hz (default 15)")
    parser.add_argument(
        "--memory-episodes", default="100,500", help="episode counts of the memory runs (default 100,500)"
    )
    parser.add_argument("--no-ray", action="store_true", help="skip the Ray rows")
    parser.add_argument(
        "--start-method",
        choices=("forkserver", "spawn"),
        default=None,
        help="how the local executor starts workers (default: its own default, forkserver on Linux)",
    )
    parser.add_argument(
        "--repeat", type=int, default=2, help="timed runs per row, interleaved; the best is shown (default 2)"
    )
    args = parser.parse_args()
    source = LongSyntheticSource(args.episodes, args.duration_s, args.fps)
    memory_counts = [int(x) for x in args.memory_episodes.split(",") if x]
    source_mem = LongSyntheticSource(max(memory_counts, default=1), args.duration_s, args.fps)
    print(
        f"machine: {os.cpu_count()} CPUs, {psutil.virtual_memory().total / 2**30:.1f} GiB; "
        f"episodes of {args.duration_s:g} s at {args.fps:g} Hz ({round(args.duration_s * args.fps)} frames)\n"
    )

    # memory first, before Ray starts its own daemons under this process
    peaks: list[tuple[int, float, float]] = []
    for n in memory_counts:
        with PeakRSS() as rss:
            wall, _, _ = run_once(source_mem, "label", LocalExecutor(workers=2, start_method=args.start_method), n)
        peaks.append((n, rss.peak_bytes / 2**20, wall))

    runs: list[tuple[str, int, Callable[[], Executor]]] = [
        ("local", 1, lambda: LocalExecutor(workers=1, inline_when_single=False, start_method=args.start_method)),
        ("local", 2, lambda: LocalExecutor(workers=2, start_method=args.start_method)),
    ]
    if not args.no_ray:
        import ray

        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR)
        run_once(source, "label", RayExecutor(), 4)  # start the Ray workers outside the timing
        runs.append(("ray", 2, lambda: RayExecutor()))
    stages: tuple[Literal["segment", "label"], ...] = ("segment", "label")
    best: dict[tuple[str, str, int], tuple[float, float, float]] = {}
    for _ in range(args.repeat):  # interleaved, so that a noisy spell on a shared machine hits every row
        for stage in stages:
            for name, cpus, make in runs:
                wall, steady, task_ms = run_once(source, stage, make(), args.episodes)
                key = (stage, name, cpus)
                old = best.get(key, (wall, steady, task_ms))
                best[key] = (min(old[0], wall), max(old[1], steady), min(old[2], task_ms))
    timings = [Timing(stage, n, c, args.episodes, w, r, ms) for (stage, n, c), (w, r, ms) in best.items()]

    print(
        "| stage | executor | CPUs | episodes | wall (s) | episodes/s | vs local×1 | vs local×2 "
        "| steady episodes/s | steady vs local×1 | steady vs local×2 | in-task ms/episode |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for t in timings:
        one = next(x for x in timings if x.stage == t.stage and x.executor == "local" and x.cpus == 1)
        two = next(x for x in timings if x.stage == t.stage and x.executor == "local" and x.cpus == 2)
        print(
            f"| {t.stage} | {t.executor} | {t.cpus} | {t.episodes} | {t.wall_s:.1f} | {t.rate:.2f} | "
            f"{t.rate / one.rate:.2f}× | {t.rate / two.rate:.2f}× | {t.steady:.2f} | "
            f"{t.steady / one.steady:.2f}× | {t.steady / two.steady:.2f}× | {t.task_ms:.1f} |"
        )
    if not peaks:
        return
    print("\n| label run, 2 workers | peak RSS, process tree (MiB) | vs first | wall (s) |")
    print("|---:|---:|---:|---:|")
    for n, mib, wall in peaks:
        print(f"| {n} episodes | {mib:.0f} | {mib / peaks[0][1]:.3f} | {wall:.1f} |")


if __name__ == "__main__":
    main()
