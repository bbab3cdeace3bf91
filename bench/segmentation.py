"""Segmentation accuracy and speed on the synthetic suite, against two baselines.

Prints one table: boundary precision / recall / F1 at ±0.25, ±0.5 and ±1.0 s
against exact ground truth (phaselabel with and without boundary refinement,
ruptures Pelt, the RLBench-style keyframe rule), false arm segments per minute
of still (tremor) hands, gripper-event recall, per-stream activity IoU and run
time; then the splitting of continuous motion (design §2.7: valley splitting on and off, and with
held turns, on the stop-and-go suite, the continuous scenarios and two kinds of hesitation), per arm
signal: the recorded EE path and, with pinocchio, both arms as SO-101s by inverse kinematics (the mapped
path as recorded, joint-only fallback, joint-only + FK; issue 14 item 5) and the IK residual; then
the throughput on a one-hour 15 Hz episode on one core.

    python bench/segmentation.py [--seeds 0,1,2] [--json results.json] [--no-ruptures]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core

import argparse
import importlib.util
import json
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from phaselabel.config import SegmentConfig, frames
from phaselabel.datasets.synthetic import SyntheticEpisode, generate
from phaselabel.episode import ARMS, Episode
from phaselabel.evaluate.suite import (
    SegmentationScore,
    SuiteConfig,
    continuous_episodes,
    score_segmentation,
    suite_episodes,
)
from phaselabel.evaluate.truth import truth_boundaries_s
from phaselabel.segment import segment_episode
from phaselabel.segment.gripper import gripper_events
from phaselabel.segment.signed import filtered_velocity

SUITE = SuiteConfig()
MARGINS = SUITE.margins_s
PENALTY_GRID = (1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0)
TUNE_SEEDS = (100, 101)
TREMOR_SWEEP_M = (0.002, 0.004, 0.006, 0.008, 0.010)
#: Design §2.7 rows: how the valley and turn splitting of continuous motion is set in each.
SPLITTING: dict[str, SegmentConfig] = {
    "valleys (default)": SegmentConfig(),
    "off": SegmentConfig(split_valleys=False),
    "valleys + turns": SegmentConfig(split_turns=True),
}
#: The arm signal the segmenter sees, as a copy of each episode: a name and the function that makes it; the
#: splitting table prints every set for each. Issue 14 item 5 (with pinocchio): both arms as SO-101s whose
#: joints come from inverse kinematics of the generator's path mapped into their workspace
#: (:mod:`phaselabel.testing.ik`; scale 0.45, so m/s thresholds see 0.45 x the scripted speeds): that mapped
#: path as if recorded, the IK joints alone (joint-speed fallback), and the FK of the IK joints.
SIGNALS: dict[str, Callable[[SyntheticEpisode], SyntheticEpisode]] = {"EE-recorded": lambda item: item}
IK_MAP = None
if importlib.util.find_spec("pinocchio") is not None:
    from phaselabel.testing.ik import IKJointMap, IKSignal, signal_copy

    IK_MAP = IKJointMap()

    def _ik_view(ik: IKJointMap, signal: IKSignal) -> Callable[[SyntheticEpisode], SyntheticEpisode]:
        return lambda item: signal_copy(item, ik, signal)

    SIGNALS["SO-101 IK: EE-recorded (mapped path)"] = _ik_view(IK_MAP, "ee")
    SIGNALS["SO-101 IK: joint-only fallback"] = _ik_view(IK_MAP, "joints")
    SIGNALS["SO-101 IK: joint-only + FK"] = _ik_view(IK_MAP, "fk")


def _stacked_velocity(ep: Episode, cfg: SegmentConfig) -> NDArray[np.float64]:
    """All streams' filtered velocities, each divided by its activity threshold: (T, k)."""
    cols = []
    kw: dict[str, Any] = {"sg_window_s": cfg.sg_window_s, "sg_order": cfg.sg_order, "ma_window_s": cfg.ma_window_s}
    for arm in ARMS:
        ee = ep.ee(arm)
        if ee is not None:
            cols.append(filtered_velocity(ee, ep.timestamps, ep.fps, **kw)[1] / cfg.arm_theta_mps)
    if ep.base_velocity is not None:
        v = filtered_velocity(ep.base_velocity, ep.timestamps, ep.fps, is_velocity=True, **kw)[1]
        cols.append(v / [cfg.base_linear_theta_mps, cfg.base_linear_theta_mps, cfg.base_yaw_theta_radps])
    if ep.torso is not None:
        cols.append(filtered_velocity(ep.torso, ep.timestamps, ep.fps, **kw)[1] / cfg.torso_theta_radps)
    return np.concatenate(cols, axis=1)


def ruptures_boundaries(ep: Episode, penalty: float, cfg: SegmentConfig) -> list[float]:
    """Pelt (l2 cost) change points on the stacked, threshold-normalised velocities."""
    import ruptures as rpt

    signal = _stacked_velocity(ep, cfg)
    algo = rpt.Pelt(model="l2", min_size=frames(cfg.min_phase_s, ep.fps), jump=1).fit(signal)
    bkps = algo.predict(pen=penalty)
    return [ep.frame_time(b) for b in bkps if b < ep.n_frames]


def score_ruptures(items: Sequence[SyntheticEpisode], penalty: float, cfg: SegmentConfig) -> SegmentationScore:
    sc = SegmentationScore(margins_s=MARGINS)
    for item in items:
        t0 = time.perf_counter()
        pred = ruptures_boundaries(item.episode, penalty, cfg)
        sc.seconds += time.perf_counter() - t0
        sc.add_boundaries(pred, truth_boundaries_s(item.truth, item.episode))
    return sc


def keyframe_boundaries(
    ep: Episode, cfg: SegmentConfig, *, atol_mps: float = 0.01, atol_radps: float = 0.02, stopping_buffer: int = 4
) -> tuple[list[float], list[tuple[str, str, float]]]:
    """RLBench-style keyframes: a gripper change, or all velocities near zero after moving.

    Velocities are raw finite differences (as RLBench reads joint velocities); a stop
    counts once the robot has been near-still for ``stopping_buffer`` frames.
    """
    t = ep.timestamps
    dt = np.diff(t, prepend=t[0] - 1.0 / ep.fps)[:, None]
    parts = []
    for arm in ARMS:
        ee = ep.ee(arm)
        if ee is not None:
            parts.append(np.abs(np.diff(ee, axis=0, prepend=ee[:1])) / dt / atol_mps)
    if ep.base_velocity is not None:
        parts.append(np.abs(ep.base_velocity) / [atol_mps, atol_mps, atol_radps])
    if ep.torso is not None:
        parts.append(np.abs(np.diff(ep.torso, axis=0, prepend=ep.torso[:1])) / dt / atol_radps)
    still = np.all(np.concatenate(parts, axis=1) < 1.0, axis=1)
    keys: list[int] = []
    events: list[tuple[str, str, float]] = []
    run = 0
    moved = False
    for arm in ARMS:
        g = ep.gripper(arm)
        if g is not None:
            evs = gripper_events(
                g,
                t,
                arm=arm,
                min_change=cfg.gripper_min_change,
                deadband=cfg.gripper_deadband,
                onset_tolerance=cfg.gripper_onset_tolerance,
            )
            keys += [e.frame for e in evs]
            events += [(e.arm, e.kind, e.t_s) for e in evs]
    for i, s in enumerate(still.tolist()):
        run = run + 1 if s else 0
        if not s:
            moved = True
        if moved and run == stopping_buffer:
            keys.append(i)
            moved = False
    keys = sorted(set(keys))
    return [float(t[k]) for k in keys if k > 0], events


def score_keyframes(items: Sequence[SyntheticEpisode], cfg: SegmentConfig) -> SegmentationScore:
    sc = SegmentationScore(margins_s=MARGINS)
    for item in items:
        t0 = time.perf_counter()
        pred, events = keyframe_boundaries(item.episode, cfg)
        sc.seconds += time.perf_counter() - t0
        sc.add_boundaries(pred, truth_boundaries_s(item.truth, item.episode))
        sc.add_events(events, [(e.arm, e.kind, e.t_s) for e in item.truth.events], SUITE.event_margin_s)
    return sc


def tune_penalty(cfg: SegmentConfig) -> float:
    """Pelt penalty with the best F1 at ±0.5 s on seeds kept apart from the suite."""
    tune = suite_episodes(seeds=TUNE_SEEDS)
    best = max(PENALTY_GRID, key=lambda pen: score_ruptures(tune, pen, cfg).boundaries[0.5].f1)
    return best


def one_hour_episode(fps: float = 15.0) -> Episode:
    """About one hour of synthetic activity: kitchen episodes of successive seeds, end to end."""
    parts = []
    total = 0
    seed = 0
    while total < 3600 * fps:
        ep = generate("kitchen", seed=seed, fps=fps).episode
        parts.append(ep)
        total += ep.n_frames
        seed += 1

    def cat(get: Callable[[Episode], NDArray[np.float64] | None]) -> NDArray[np.float64] | None:
        arrays = [get(p) for p in parts]
        return None if any(a is None for a in arrays) else np.concatenate(arrays)  # type: ignore[arg-type]

    return Episode.build(
        episode_id="one-hour",
        fps=fps,
        left_ee=cat(lambda e: e.left_ee),
        right_ee=cat(lambda e: e.right_ee),
        left_arm_q=cat(lambda e: e.left_arm_q),
        right_arm_q=cat(lambda e: e.right_arm_q),
        left_gripper=cat(lambda e: e.left_gripper),
        right_gripper=cat(lambda e: e.right_gripper),
        base_velocity=cat(lambda e: e.base_velocity),
        torso=cat(lambda e: e.torso),
    )


def _row(name: str, sc: SegmentationScore, n_frames: int, with_extras: bool) -> str:
    b = sc.boundaries
    cells = [name]
    for m in MARGINS:
        cells.append(f"{b[m].precision:.3f}/{b[m].recall:.3f}/{b[m].f1:.3f}")
    if with_extras:
        cells.append(f"{sc.false_per_minute:.3f} ({sc.tremor_false_per_minute:.3f})")
        cells.append(f"{sc.events_matched}/{sc.events_total}" if sc.events_total else "-")
        cells.append(" ".join(f"{k}={v:.3f}" for k, v in sorted(sc.mean_iou().items())) or "-")
    else:
        cells += ["-", f"{sc.events_matched}/{sc.events_total}" if sc.events_total else "-", "-"]
    cells.append(f"{sc.seconds:.2f} s ({n_frames / sc.seconds / 1e6:.2f} Mfr/s)")
    return "| " + " | ".join(cells) + " |"


def splitting_sets(seeds: Sequence[int]) -> dict[str, list[SyntheticEpisode]]:
    """The episode sets of the design §2.7 rows (seeds x 15/30 Hz each)."""
    return {
        "stop-and-go (the suite)": suite_episodes(seeds=seeds),
        "continuous": continuous_episodes(seeds=seeds, scenarios=("continuous_pick_place", "continuous_bimanual")),
        "hesitation in one reach": [generate("hesitation", seed=s, fps=f) for s in seeds for f in (15.0, 30.0)],
        "hesitation between sub-steps": continuous_episodes(seeds=seeds, scenarios=("hesitation_substeps",)),
    }


def splitting_table(seeds: Sequence[int]) -> dict[tuple[str, str, str], SegmentationScore]:
    """Print (and return) boundary P/R/F1 and false segments per still minute with each :data:`SPLITTING`."""
    sets = splitting_sets(seeds)
    print("\nsplitting continuous motion (design §2.7), per arm signal, set and setting:")
    print(
        "| arm signal | set (episodes) | splitting | P/R/F1 ±0.25 s | P/R/F1 ±0.5 s | P/R/F1 ±1.0 s | "
        "false seg/min still (tremor) | events |"
    )
    print("|---|---|---|---|---|---|---|---|")
    out: dict[tuple[str, str, str], SegmentationScore] = {}
    for signal, view in SIGNALS.items():
        for set_name, items in sets.items():
            seen = [view(item) for item in items]
            for mode, cfg in SPLITTING.items():
                sc = score_segmentation(seen, cfg)
                out[(signal, set_name, mode)] = sc
                cells = [signal, f"{set_name} ({len(items)})", mode]
                cells += [
                    f"{sc.boundaries[m].precision:.3f}/{sc.boundaries[m].recall:.3f}/{sc.boundaries[m].f1:.3f}"
                    for m in MARGINS
                ]
                cells += [
                    f"{sc.false_per_minute:.3f} ({sc.tremor_false_per_minute:.3f})",
                    f"{sc.events_matched}/{sc.events_total}",
                ]
                print("| " + " | ".join(cells) + " |")
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1,2", help="suite seeds (comma separated)")
    parser.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    parser.add_argument("--no-ruptures", action="store_true", help="skip the (slow) ruptures baseline")
    args = parser.parse_args(argv)
    seeds = tuple(int(s) for s in args.seeds.split(","))
    cfg = SegmentConfig()
    items = suite_episodes(seeds=seeds)
    n_frames = sum(i.episode.n_frames for i in items)
    minutes = sum(i.episode.duration_s for i in items) / 60
    print(
        f"suite: {len(items)} episodes ({len({i.truth.scenario for i in items})} scenarios x seeds {seeds} "
        f"x 15/30 Hz), {minutes:.1f} min, {n_frames} frames"
    )
    results: dict[str, SegmentationScore] = {
        "phaselabel (refined)": score_segmentation(items, cfg),
        "phaselabel (no refinement)": score_segmentation(items, SegmentConfig(refine_boundaries=False)),
        "RLBench keyframes": score_keyframes(items, cfg),
    }
    penalty = None
    if not args.no_ruptures:
        penalty = tune_penalty(cfg)
        results[f"ruptures Pelt (pen={penalty:g})"] = score_ruptures(items, penalty, cfg)
    header = (
        "| method | P/R/F1 ±0.25 s | P/R/F1 ±0.5 s | P/R/F1 ±1.0 s | false seg/min still (tremor) | "
        "events | activity IoU | run time |"
    )
    print(header)
    print("|---|---|---|---|---|---|---|---|")
    for name, sc in results.items():
        print(_row(name, sc, n_frames, name.startswith("phaselabel")))
    print("\nfalse arm segments per minute of still hand, tremor_still episodes (seeds x 15/30 Hz), by tremor RMS:")
    print("| tremor RMS | refined | no refinement |")
    print("|---|---|---|")
    for tremor in TREMOR_SWEEP_M:
        sweep = [
            generate("tremor_still", seed=seed, fps=fps, tremor_m=tremor) for seed in seeds for fps in (15.0, 30.0)
        ]
        cells = []
        for c in (cfg, SegmentConfig(refine_boundaries=False)):
            sc = score_segmentation(sweep, c)
            cells.append(f"{sc.false_segments / sc.still_minutes:.3f}")
        print(f"| {tremor * 1000:.0f} mm | {cells[0]} | {cells[1]} |")
    t_ik = time.perf_counter()
    splitting = splitting_table(seeds)
    if IK_MAP is not None:
        solved = IK_MAP.solutions()
        print(
            f"IK (SO-101, damped least squares, warm-started): {len(solved)} arm paths, "
            f"{sum(s.joints.shape[0] for s in solved)} frames, max FK residual "
            f"{max(s.max_residual_m for s in solved):.1e} m; splitting table with IK in "
            f"{time.perf_counter() - t_ik:.1f} s"
        )
    hour = one_hour_episode()
    segment_episode(hour, cfg)
    runs = []
    for _ in range(5):
        t0 = time.perf_counter()
        segment_episode(hour, cfg)
        runs.append(time.perf_counter() - t0)
    best = min(runs)
    print(
        f"\none-hour episode: {hour.n_frames} frames at 15 Hz ({hour.duration_s / 60:.1f} min) segmented in "
        f"{best * 1000:.1f} ms (best of 5) = {hour.n_frames / best / 1e6:.2f} M frames/s on one core"
    )
    pl = results["phaselabel (refined)"]
    if penalty is not None:
        rp = results[f"ruptures Pelt (pen={penalty:g})"]
        print(f"speed vs ruptures on the suite: {rp.seconds / pl.seconds:.1f}x faster")
    if args.json:
        out: dict[str, Any] = {
            name: {
                "boundaries": {
                    str(m): {"precision": b.precision, "recall": b.recall, "f1": b.f1} for m, b in sc.boundaries.items()
                },
                "events": [sc.events_matched, sc.events_total],
                "seconds": sc.seconds,
                "false_segments_per_min": sc.false_segments / sc.still_minutes if sc.still_minutes else None,
                "iou": sc.mean_iou(),
            }
            for name, sc in results.items()
        }
        out["one_hour"] = {"frames": hour.n_frames, "seconds": best, "frames_per_s": hour.n_frames / best}
        out["splitting"] = {
            f"{signal} | {set_name} | {mode}": {
                "boundaries": {
                    str(m): {"precision": b.precision, "recall": b.recall, "f1": b.f1} for m, b in sc.boundaries.items()
                },
                "false_segments_per_min": sc.false_per_minute,
                "tremor_false_segments_per_min": sc.tremor_false_per_minute,
                "events": [sc.events_matched, sc.events_total],
            }
            for (signal, set_name, mode), sc in splitting.items()
        }
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
