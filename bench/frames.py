"""Frame access for the reasoner: fetching triptych frames by time against decoding whole videos.

An episode at 15 Hz with three 1280x720 cameras (head, left and right wrist; content moves every
frame) is encoded once per codec and keyframe interval into ``bench/.cache/``. Phases like the
segmenter's (one every 2–6 s, ~150 per 10 minutes) get the reasoner's time points
(:func:`phaselabel.reason.images.phase_time_points`, default FramesConfig). For each video set it measures,
each in a fresh process so that peak memory is its own:

* fetch: one :class:`~phaselabel.video.VideoFrameSource` per camera, phases in chronological order,
  one ``frames_at`` call per phase per camera (frames converted to RGB), its wall time and peak RSS;
  then the same phases through :func:`~phaselabel.reason.images.phase_triptychs` (fetch + compose + JPEG);
* full decode: every frame of the three videos decoded in order (no RGB conversion; the cheapest
  way to touch every frame).

Keyframe intervals: ``2f`` is LeRobot's encoder default (a keyframe every 2 frames), ``2s`` is
:func:`~phaselabel.video.write_video`'s default (every 2 s).

    python bench/frames.py [--minutes 2,10] [--codecs h264,av1] [--gops 2f,2s] [--json results.json]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # numpy stays out of the decoder's way

import argparse
import json
import resource
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from phaselabel.config import FramesConfig
from phaselabel.episode import Episode
from phaselabel.reason.images import CAMERAS, phase_time_points, phase_triptychs
from phaselabel.video import VideoFrameSource, available_codecs, write_video

FPS = 15.0
WIDTH, HEIGHT = 1280, 720
CRF = 30  # LeRobot's default
GOPS = {"2f": 2 / FPS, "2s": 2.0}
CACHE = Path(__file__).resolve().parent / ".cache"
PHASE_S = (2.0, 6.0)


# ------------------------------------------------------------------ synthetic videos
def camera_frames(n: int, seed: int) -> Iterator[NDArray[np.uint8]]:
    """``n`` (720, 1280, 3) frames: a scrolling textured background and three moving boxes."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:HEIGHT, 0:WIDTH]
    phase = rng.uniform(0, 2 * np.pi, 3)
    base = np.stack(
        [
            127 + 100 * np.sin(xx / (40 + 20 * seed) + phase[0]),
            127 + 100 * np.sin(yy / 35 + phase[1]),
            (xx + 2 * yy + 50 * seed) % 256,
        ],
        axis=-1,
    ).astype(np.uint8)
    background = np.concatenate([base, base[:, ::-1]], axis=1)  # twice as wide: scrolls seamlessly
    speed = 5 + 3 * seed
    for i in range(n):
        x0 = (i * speed) % WIDTH
        frame = np.ascontiguousarray(background[:, x0 : x0 + WIDTH])
        for k in range(3):
            cx = int((WIDTH - 200) * (0.5 + 0.5 * np.sin(0.05 * i * (k + 1) + k + seed)))
            cy = int((HEIGHT - 150) * (0.5 + 0.5 * np.cos(0.07 * i * (k + 1) + seed)))
            frame[cy : cy + 150, cx : cx + 200] = (255 * (k == 0), 255 * (k == 1), 255 * (k == 2))
        yield frame


def video_paths(codec: str, gop: str, minutes: float) -> dict[str, Path]:
    """The cached three-camera video set, encoded on first use."""
    n = round(minutes * 60 * FPS)
    paths = {cam: CACHE / f"{codec}_gop{gop}_{minutes:g}min_{cam}.mp4" for cam in CAMERAS}
    for seed, path in enumerate(paths.values()):
        if not path.exists():
            print(f"  encoding {path.name} ({n} frames) …", file=sys.stderr, flush=True)
            t0 = time.perf_counter()
            write_video(path, camera_frames(n, seed), fps=FPS, codec=codec, crf=CRF, gop_s=GOPS[gop])
            print(f"    {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    return paths


def phases(minutes: float, seed: int = 0) -> list[tuple[float, float]]:
    """Dense, chronological phases of 2–6 s (frame-aligned) covering the episode."""
    rng = np.random.default_rng(seed)
    n_frames = round(minutes * 60 * FPS)
    out: list[tuple[float, float]] = []
    start = 0
    while start < n_frames:
        end = min(n_frames, start + round(rng.uniform(*PHASE_S) * FPS))
        if n_frames - end < PHASE_S[0] * FPS:
            end = n_frames
        out.append((start / FPS, end / FPS))
        start = end
    return out


# ------------------------------------------------------------------ measurements (each in its own process)
def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _peak_rss_mb() -> float:
    """Peak RSS of this process. VmHWM, not ru_maxrss: that one keeps the parent's peak across fork + exec."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux


def measure_fetch(paths: dict[str, str], minutes: float) -> dict[str, float]:
    cfg = FramesConfig()
    todo = [phase_time_points(s, e, fps=FPS, config=cfg) for s, e in phases(minutes)]
    before = _rss_mb()
    sources = {cam: VideoFrameSource(p, fps=FPS, key=cam) for cam, p in paths.items()}
    n = 0
    t0 = time.perf_counter()
    for times in todo:
        for src in sources.values():
            n += len(src.frames_at(times))
    fetch_s = time.perf_counter() - t0
    peak = _peak_rss_mb()
    decoded = sum(src.frames_decoded for src in sources.values())
    for src in sources.values():
        src.close()
    sources = {cam: VideoFrameSource(p, fps=FPS, key=cam) for cam, p in paths.items()}
    ep = Episode.build(episode_id="bench", fps=FPS, left_ee=np.zeros((round(minutes * 60 * FPS), 3)), cameras=sources)
    t0 = time.perf_counter()
    images = sum(len(phase_triptychs(ep, s, e, cfg)) for s, e in phases(minutes))
    triptych_s = time.perf_counter() - t0
    return {
        "fetch_s": fetch_s,
        "frames": n,
        "decoded": decoded,
        "time_points": sum(len(t) for t in todo),
        "rss_before_mb": before,
        "peak_rss_mb": peak,
        "triptych_s": triptych_s,
        "images": images,
    }


def measure_full_decode(paths: dict[str, str]) -> dict[str, float]:
    import av

    n = 0
    t0 = time.perf_counter()
    for p in paths.values():
        with av.open(p) as container:
            stream = container.streams.video[0]
            stream.thread_type = "AUTO"
            for _ in container.decode(stream):
                n += 1
    return {"decode_s": time.perf_counter() - t0, "decoded": n, "peak_rss_mb": _peak_rss_mb()}


def in_subprocess(kind: str, paths: dict[str, Path], minutes: float) -> dict[str, float]:
    job = json.dumps({"kind": kind, "paths": {k: str(v) for k, v in paths.items()}, "minutes": minutes})
    done = subprocess.run(
        [sys.executable, __file__, "--worker", job], check=True, capture_output=True, text=True, env=os.environ.copy()
    )
    result: dict[str, float] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def worker(job_json: str) -> None:
    job = json.loads(job_json)
    if job["kind"] == "fetch":
        result = measure_fetch(job["paths"], job["minutes"])
    else:
        result = measure_full_decode(job["paths"])
    print(json.dumps(result))


# ------------------------------------------------------------------ table
@dataclass
class Row:
    codec: str
    gop: str
    minutes: float
    phases: int
    time_points: int
    frames: int
    decoded: int
    video_frames: int
    fetch_s: float
    decode_s: float
    speedup: float
    fetch_peak_rss_mb: float
    fetch_rss_growth_mb: float
    decode_peak_rss_mb: float
    triptych_s: float


def best_of(repeat: int, kind: str, paths: dict[str, Path], minutes: float, key: str) -> dict[str, float]:
    """The run with the smallest ``key`` (seconds) out of ``repeat``; peak memory is the largest seen."""
    runs = [in_subprocess(kind, paths, minutes) for _ in range(repeat)]
    best = min(runs, key=lambda r: r[key])
    return {**best, "peak_rss_mb": max(r["peak_rss_mb"] for r in runs)}


def run(minutes: list[float], codecs: list[str], gops: list[str], repeat: int) -> list[Row]:
    rows = []
    for codec in codecs:
        for gop in gops:
            for m in minutes:
                paths = video_paths(codec, gop, m)
                fetch = best_of(repeat, "fetch", paths, m, "fetch_s")
                full = best_of(repeat, "decode", paths, m, "decode_s")
                rows.append(
                    Row(
                        codec=codec,
                        gop=gop,
                        minutes=m,
                        phases=len(phases(m)),
                        time_points=int(fetch["time_points"]),
                        frames=int(fetch["frames"]),
                        decoded=int(fetch["decoded"]),
                        video_frames=int(full["decoded"]),
                        fetch_s=fetch["fetch_s"],
                        decode_s=full["decode_s"],
                        speedup=full["decode_s"] / fetch["fetch_s"],
                        fetch_peak_rss_mb=fetch["peak_rss_mb"],
                        fetch_rss_growth_mb=fetch["peak_rss_mb"] - fetch["rss_before_mb"],
                        decode_peak_rss_mb=full["peak_rss_mb"],
                        triptych_s=fetch["triptych_s"],
                    )
                )
                print_row(rows[-1])
    return rows


HEADER = (
    f"{'codec':<5} {'gop':>3} {'min':>4} {'phases':>6} {'points':>6} {'frames':>6} {'decoded':>15} "
    f"{'fetch s':>8} {'full s':>8} {'speedup':>7} {'peak MB':>8} {'+MB':>6} {'full MB':>8} {'tript s':>8}"
)


def print_row(r: Row) -> None:
    print(
        f"{r.codec:<5} {r.gop:>3} {r.minutes:>4g} {r.phases:>6} {r.time_points:>6} {r.frames:>6} "
        f"{f'{r.decoded}/{r.video_frames}':>15} "
        f"{r.fetch_s:>8.2f} {r.decode_s:>8.2f} {r.speedup:>6.1f}x {r.fetch_peak_rss_mb:>8.0f} "
        f"{r.fetch_rss_growth_mb:>6.0f} {r.decode_peak_rss_mb:>8.0f} {r.triptych_s:>8.2f}",
        flush=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", default="2,10", help="episode lengths, comma-separated (default 2,10)")
    parser.add_argument("--codecs", default="h264,av1", help="codecs, comma-separated (h264, hevc, av1)")
    parser.add_argument("--gops", default="2f,2s", help="keyframe intervals: 2f (LeRobot) and/or 2s")
    parser.add_argument("--repeat", type=int, default=1, help="best of this many runs of each measurement")
    parser.add_argument("--json", type=Path, help="also write the rows to this JSON file")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args.worker)
        return
    minutes = [float(m) for m in args.minutes.split(",")]
    gops = args.gops.split(",")
    can = available_codecs()
    codecs = []
    for c in args.codecs.split(","):
        if c not in can or not (can[c]["encode"] and can[c]["decode"]):
            print(f"skipping {c}: this PyAV build cannot encode and decode it", file=sys.stderr)
        else:
            codecs.append(c)
    for g in gops:
        if g not in GOPS:
            parser.error(f"--gops: unknown keyframe interval {g!r}; use {', '.join(GOPS)}")
    print(
        f"{FPS:g} Hz, three {WIDTH}x{HEIGHT} cameras, CRF {CRF}, {os.cpu_count()} CPU(s), best of {args.repeat}; "
        f"phases of {PHASE_S[0]:g}–{PHASE_S[1]:g} s with FramesConfig() time points.\n"
        "fetch = frames_at per phase per camera (RGB); decoded = frames the fetch decoded / frames in the three "
        "videos; full = decode every frame;\npeak MB = peak RSS of the fetch process, +MB = its growth over the RSS "
        "before opening the videos; tript s = phase_triptychs (fetch + compose + JPEG)"
    )
    print(HEADER)
    rows = run(minutes, codecs, gops, max(1, args.repeat))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps([asdict(r) for r in rows], indent=2) + "\n")


if __name__ == "__main__":
    main()
