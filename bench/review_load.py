"""Load on the review server: many reviewers posting answers at once, then a check that nothing was lost.

The script labels two synthetic episodes (a LeRobot v3.0 dataset with videos, the offline kinematic
reasoner) in a temporary folder, starts the real server (``phaselabel review`` in a subprocess, on
loopback) and lets ``--reviewers`` simulated reviewers (one thread and one HTTP connection each)
register, answer their profile and then post answers to random questions of their clips for
``--duration`` seconds, each waiting for the reply before the next post (no think time). At the end
every acknowledged answer must be in the database with the last value acknowledged, no answer may be
there twice and SQLite's integrity and foreign-key checks must pass. It prints request counts and
latency percentiles (milliseconds, wall time of one POST /api/answers including its fsync'd commit).

    python bench/review_load.py [--reviewers 30] [--duration 120] [--json results.json]

:func:`run_load` is the same loop against any running server (the test suite runs it for 2 s).
"""

from __future__ import annotations

import argparse
import json
import random
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from phaselabel.review.schema import ANSWERS, QUESTIONS
from support.review_process import free_port, wait_until_up

CHOICES = tuple(a for a in ANSWERS if a != "not_applicable")


def _percentile(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    k = min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))
    return ordered[k]


def _reviewer(url: str, rid: str, seed: int, stop_at: float, out: dict[str, Any]) -> None:
    rng = random.Random(seed)
    acked: dict[tuple[str, str, str], str] = {}
    latencies: list[float] = []
    errors = 0
    with httpx.Client(base_url=url, timeout=30) as client:
        client.post("/api/reviewers", json={"reviewer_id": rid, "name": f"load {rid}"}).raise_for_status()
        profile = {"robotics_experience": "some", "annotation_experience": "none", "dataset_familiarity": "no"}
        client.put(f"/api/reviewers/{rid}/profile", json=profile).raise_for_status()
        clips = [c for c in client.get(f"/api/reviewers/{rid}").json()["clips"] if len(c["hidden"]) < 4]
        n = 0
        while time.monotonic() < stop_at and clips:
            clip = rng.choice(clips)
            visible = [q for q in QUESTIONS if q not in clip["hidden"]]
            picked = rng.sample(visible, rng.randint(1, len(visible)))
            answers = {q: rng.choice(CHOICES) for q in picked}
            body = {"reviewer_id": rid, "clip_id": clip["clip_id"], "answers": answers, "client_id": f"{rid}-{n}"}
            n += 1
            t0 = time.perf_counter()
            try:
                r = client.post("/api/answers", json=body)
            except httpx.TransportError:
                errors += 1
                continue
            latencies.append(time.perf_counter() - t0)
            if r.status_code != 200:
                errors += 1
                continue
            for q, a in answers.items():
                acked[(rid, clip["clip_id"], q)] = a
            for q in clip["hidden"]:
                acked[(rid, clip["clip_id"], q)] = "not_applicable"
    out[rid] = {"acked": acked, "latencies": latencies, "errors": errors}


def run_load(url: str, *, reviewers: int = 30, duration_s: float = 120.0, seed: int = 0) -> dict[str, Any]:
    """Let ``reviewers`` threads post answers to a running review server for ``duration_s`` seconds, then check.

    Returns:
        ``requests``, ``errors``, ``answers`` (distinct acknowledged (reviewer, clip, question)), ``lost``
        (acknowledged but missing), ``mismatched`` (stored value is not the last acknowledged one),
        ``duplicated`` (a key stored more than once), ``p50_ms``/``p95_ms``/``p99_ms``/``max_ms`` latency,
        ``throughput_rps`` and ``duration_s``.
    """
    out: dict[str, Any] = {}
    start = time.monotonic()
    stop_at = start + duration_s
    threads = [
        threading.Thread(target=_reviewer, args=(url, f"load{i:03d}", seed * 1000 + i, stop_at, out), daemon=True)
        for i in range(reviewers)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join(duration_s + 120)
    elapsed = time.monotonic() - start
    if len(out) != reviewers:
        raise RuntimeError(f"{reviewers - len(out)} reviewer thread(s) failed; see the traceback above")
    acked: dict[tuple[str, str, str], str] = {}
    latencies: list[float] = []
    errors = 0
    for result in out.values():
        acked.update(result["acked"])
        latencies += result["latencies"]
        errors += result["errors"]
    with httpx.Client(base_url=url, timeout=60) as client:
        rows = client.get("/api/export.json").json()["answers"]
    rows = [r for r in rows if r["reviewer_id"] in out]
    keys = [(r["reviewer_id"], r["clip_id"], r["question"]) for r in rows]
    stored = {(r["reviewer_id"], r["clip_id"], r["question"]): r["answer"] for r in rows}
    lost = sum(1 for k in acked if k not in stored)
    mismatched = sum(1 for k, a in acked.items() if k in stored and stored[k] != a)
    ms = [x * 1000 for x in latencies]
    return {
        "reviewers": reviewers,
        "duration_s": round(elapsed, 2),
        "requests": len(latencies),
        "errors": errors,
        "answers": len(acked),
        "stored": len(stored),
        "lost": lost,
        "mismatched": mismatched,
        "duplicated": len(keys) - len(set(keys)),
        "unexpected": len(set(stored) - set(acked)),
        "throughput_rps": round(len(latencies) / elapsed, 1),
        "p50_ms": round(_percentile(ms, 50), 2),
        "p95_ms": round(_percentile(ms, 95), 2),
        "p99_ms": round(_percentile(ms, 99), 2),
        "max_ms": round(max(ms, default=float("nan")), 2),
    }


def _labelled(root: Path) -> tuple[Path, Path]:
    from phaselabel.datasets import synthetic
    from phaselabel.datasets.lerobot import open_lerobot
    from phaselabel.reason.backends.kinematic import KinematicBackend
    from phaselabel.run import label_dataset
    from phaselabel.testing.lerobot_writer import write_lerobot

    items = [
        synthetic.generate("kitchen", seed=0, fps=15.0, episode_index=0),
        synthetic.generate("handover", seed=1, fps=15.0, episode_index=1),
    ]
    ds = write_lerobot(items, root / "ds", version="v3.0", episodes_per_file=2, codec="h264")
    source = open_lerobot(ds, profile="galaxea")
    label_dataset(source, root / "labels", indices=source.indices(), backend=KinematicBackend(), figures=False)
    return ds, root / "labels"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reviewers", type=int, default=30, help="simulated reviewers (default 30)")
    parser.add_argument("--duration", type=float, default=120.0, help="seconds of posting (default 120)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", help="also write the report to this file")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="review-load-") as tmp:
        root = Path(tmp)
        ds, labels = _labelled(root)
        port = free_port()
        db = root / "review.sqlite"
        cmd = [sys.executable, "-m", "phaselabel", "review", str(labels), "--dataset", str(ds), "--profile", "galaxea"]
        cmd += ["--db", str(db), "--port", str(port), "--episodes-per-reviewer", "1", "--clip-s", "10"]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
        try:
            url = f"http://127.0.0.1:{port}"
            if wait_until_up(proc, url, timeout_s=60) != "up":
                print("the review server did not start", file=sys.stderr)
                return 1
            report = run_load(url, reviewers=args.reviewers, duration_s=args.duration, seed=args.seed)
        finally:
            proc.terminate()
            proc.wait(30)
        from phaselabel.review.study import Study

        with Study(db) as study:
            report["integrity_problems"] = study.check()
    width = max(len(k) for k in report)
    for key, value in report.items():
        print(f"{key:<{width}}  {value}")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
    bad = report["lost"] or report["duplicated"] or report["mismatched"] or report["integrity_problems"]
    return 1 if bad or report["errors"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
