"""Reasoning throughput and payload: concurrent episodes against a slow OpenAI-compatible server.

Throughput: the test server (``tests/support/oai_server.py``, a real HTTP server on 127.0.0.1,
request checks on) answers every call after an artificial latency (default 1 s). ``--episodes``
synthetic ``kitchen`` episodes (seeds 0, 1, …), each cut at the start of its ``--phases``-th phase
so that segmentation gives that many phases, are reasoned by :func:`phaselabel.run.reason_dataset`
through the real ``openai`` backend, without cache, with 1, 4 and 16 requests in flight. No cameras:
each picture is a small placeholder (the payload is measured separately, below). Prints the wall time,
the speedup over one request in flight, the ideal wall time ``max(E·P/c, P) · latency`` (phases of
one episode run in order) and the peak number of requests the limiter let through.

Payload: one ``pick_place`` episode written as a LeRobot dataset with three H.264 cameras at 640x480
(cached in ``bench/.cache/``), reasoned at the default FramesConfig; per phase: images, JPEG bytes,
prompt characters and the tokens the test server counts (text characters / 4 + 85 per image: an
estimate, real models count image tokens their own way); and the picture's size in pixels, from which
a model's image tokens follow (README, "Describing each phase").

    python bench/reasoning.py [--latency-s 1.0] [--episodes 20] [--phases 20] [--concurrency 1,4,16]
                              [--no-payload] [--json results.json]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import dataclasses
import io
import json
import statistics
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from phaselabel.batch.runner import RunSummary
from phaselabel.config import FramesConfig, ReasonConfig, SegmentConfig
from phaselabel.datasets import synthetic
from phaselabel.datasets.base import EpisodeSource
from phaselabel.episode import Episode
from phaselabel.export.reasoning import read_reasoning
from phaselabel.reason.backends.openai_compat import OpenAICompatBackend
from phaselabel.run import reason_dataset
from phaselabel.segment.pipeline import segment_episode
from support.oai_server import OpenAITestServer

CACHE = Path(__file__).resolve().parent / ".cache"
PAYLOAD_SIZE = (640, 480)
PAYLOAD_TARGET_BYTES = 300_000


def _head(episode: Episode, n_frames: int) -> Episode:
    """The first ``n_frames`` frames of an episode (every per-frame array cut; annotations dropped)."""
    cut: dict[str, object] = {}
    for f in dataclasses.fields(episode):
        value = getattr(episode, f.name)
        if isinstance(value, np.ndarray) and value.shape[:1] == (episode.n_frames,):
            cut[f.name] = value[:n_frames]
    return dataclasses.replace(episode, **cut, reference=())  # type: ignore[arg-type]


class CutKitchen(EpisodeSource):
    """``kitchen`` episodes, seed = index, each cut where its ``phases``-th phase starts."""

    def __init__(self, episodes: int, phases: int) -> None:
        self.name = f"kitchen x{episodes} cut to {phases} phases"
        self._episodes: list[Episode] = []
        cfg = SegmentConfig()
        for seed in range(episodes):
            ep = synthetic.generate("kitchen", seed=seed, episode_index=seed).episode
            seg = segment_episode(ep, cfg)
            cut = seg.phases[phases].start_frame if len(seg.phases) > phases else ep.n_frames
            self._episodes.append(_head(ep, cut))

    def indices(self) -> list[int]:
        return list(range(len(self._episodes)))

    def load(self, index: int) -> Episode:
        return self._episodes[index]


def throughput(source: CutKitchen, latency_s: float, concurrency: int, out: Path) -> tuple[RunSummary, int, int]:
    """One run; returns the summary, the server's request count and the problems its checks found."""
    config = ReasonConfig(max_in_flight=concurrency, timeout_s=30.0 + 5 * latency_s)
    with (
        OpenAITestServer(latency_s=latency_s) as srv,
        OpenAICompatBackend(model="test-vl", base_url=srv.url, api_key=None, config=config) as backend,
    ):
        summary = reason_dataset(source, out, indices=source.indices(), backend=backend, config=config)
        problems = sum(len(r.problems) for r in srv.requests)
        if srv.errors:
            raise RuntimeError(f"test server errors: {srv.errors[:3]}")
        return summary, len(srv.requests), problems


def payload(frames: FramesConfig) -> dict[str, Any]:
    """Images, bytes, characters and tokens per phase on a 640x480 H.264 episode."""
    from phaselabel.datasets.lerobot import open_lerobot
    from phaselabel.testing.lerobot_writer import write_lerobot

    root = CACHE / f"reasoning_pick_place_{PAYLOAD_SIZE[0]}x{PAYLOAD_SIZE[1]}_h264"
    if not (root / "meta" / "info.json").exists():
        CACHE.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(dir=CACHE, prefix=".tmp-"))
        write_lerobot([synthetic.generate("pick_place", seed=0)], tmp / "ds", codec="h264", video_size=PAYLOAD_SIZE)
        (tmp / "ds").rename(root)
        tmp.rmdir()
    source = open_lerobot(root, profile="galaxea")
    config = ReasonConfig(max_in_flight=4)
    with (
        tempfile.TemporaryDirectory() as out,
        OpenAITestServer() as srv,
        OpenAICompatBackend(model="test-vl", base_url=srv.url, api_key=None, config=config) as backend,
    ):
        summary = reason_dataset(source, out, indices=source.indices(), backend=backend, config=config, frames=frames)
        if summary.failed:
            raise RuntimeError(f"payload run failed: {summary.failed[0][1]}")
        doc = read_reasoning(Path(out) / "episode_000000" / "reasoning.json")
        chars = [len(r.prompt_text) for r in srv.requests]
        problems = sum(len(r.problems) for r in srv.requests)
        sizes: set[tuple[int, int]] = set()
        for r in srv.requests:
            for data in r.images:
                with Image.open(io.BytesIO(data)) as img:
                    sizes.add(img.size)
    per_image = [p.image_bytes / max(1, len(p.image_times_s)) for p in doc.phases]
    return {
        "phases": len(doc.phases),
        "images_per_phase": statistics.mean(len(p.image_times_s) for p in doc.phases),
        "image_bytes_mean": statistics.mean(p.image_bytes for p in doc.phases),
        "image_bytes_max": max(p.image_bytes for p in doc.phases),
        "bytes_per_image": statistics.mean(per_image),
        "prompt_chars_mean": statistics.mean(chars),
        "tokens_in_mean": statistics.mean(p.tokens_in for p in doc.phases),
        "tokens_out_mean": statistics.mean(p.tokens_out for p in doc.phases),
        "problems": problems,
        "picture_px": " ".join(f"{w}x{h}" for w, h in sorted(sizes)),
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--latency-s", type=float, default=1.0, help="server latency per call, seconds")
    parser.add_argument("--episodes", type=int, default=20, help="episodes")
    parser.add_argument("--phases", type=int, default=20, help="phases per episode")
    parser.add_argument("--concurrency", default="1,4,16", help="requests in flight to compare (comma separated)")
    parser.add_argument("--no-payload", action="store_true", help="skip the payload measurement")
    parser.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    args = parser.parse_args(argv)
    levels = [int(c) for c in args.concurrency.split(",")]
    source = CutKitchen(args.episodes, args.phases)
    n_phases = sum(len(segment_episode(source.load(i), SegmentConfig()).phases) for i in source.indices())
    print(
        f"throughput: {args.episodes} episodes, {n_phases} phases ({n_phases / args.episodes:.1f} per episode), "
        f"server latency {args.latency_s:g} s per call, no cache, no cameras (placeholder pictures)"
    )
    print("| requests in flight | wall time | speedup vs 1 | ideal wall | peak in flight | requests | fallbacks |")
    print("|---|---|---|---|---|---|---|")
    rows: list[dict[str, object]] = []
    base: float | None = None
    for c in levels:
        with tempfile.TemporaryDirectory() as out:
            summary, requests, problems = throughput(source, args.latency_s, c, Path(out))
        if problems or summary.failed:
            raise RuntimeError(f"concurrency {c}: {problems} request problems, {len(summary.failed)} failed episodes")
        wall = summary.wall_s
        base = wall if c == 1 or base is None else base
        per_episode = n_phases / args.episodes
        ideal = max(n_phases / c, per_episode) * args.latency_s
        speedup = base / wall if levels[0] == 1 else float("nan")
        r: dict[str, Any] = summary.reasoning or {}
        fallbacks = sum(r["fallbacks"].values())
        print(
            f"| {c} | {wall:.1f} s | {speedup:.1f}x | {ideal:.1f} s | {r['peak_in_flight']} | {requests} | "
            f"{fallbacks} |"
        )
        rows.append(
            {
                "concurrency": c,
                "wall_s": round(wall, 3),
                "speedup": round(speedup, 2),
                "ideal_wall_s": round(ideal, 3),
                "peak_in_flight": r["peak_in_flight"],
                "requests": requests,
                "tokens_in": r["tokens_in"],
                "tokens_out": r["tokens_out"],
            }
        )
    result: dict[str, object] = {"latency_s": args.latency_s, "episodes": args.episodes, "phases": n_phases}
    result["throughput"] = rows
    if not args.no_payload:
        frames = FramesConfig()
        p = payload(frames)
        result["payload"] = p
        ok = "under" if p["image_bytes_max"] < PAYLOAD_TARGET_BYTES else "OVER"
        print(
            f"\npayload per phase at the default FramesConfig (step {frames.step_s:g} s, {frames.min_points}-"
            f"{frames.max_points} points, head view {frames.head_height_px} px and wrist views "
            f"{frames.wrist_height_px} px high, JPEG q{frames.jpeg_quality}; "
            f"pick_place with {PAYLOAD_SIZE[0]}x{PAYLOAD_SIZE[1]} H.264 cameras, {p['phases']:.0f} phases):"
        )
        print(
            "| images | picture px | JPEG bytes mean | max | per image | prompt chars | tokens in (server est.) "
            "| tokens out |"
        )
        print("|---|---|---|---|---|---|---|---|")
        print(
            f"| {p['images_per_phase']:.1f} | {p['picture_px']} | {p['image_bytes_mean'] / 1000:.1f} kB | "
            f"{p['image_bytes_max'] / 1000:.1f} kB "
            f"| {p['bytes_per_image'] / 1000:.1f} kB | {p['prompt_chars_mean']:.0f} | {p['tokens_in_mean']:.0f} | "
            f"{p['tokens_out_mean']:.0f} |"
        )
        print(
            f"image payload per phase {ok} the {PAYLOAD_TARGET_BYTES / 1000:.0f} kB target; request problems: "
            f"{p['problems']:.0f}"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
