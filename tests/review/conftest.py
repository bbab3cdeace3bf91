"""Fixtures of the review app tests: a labelled synthetic LeRobot dataset with videos and a real server."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from support.review_process import free_port as _free_port
from support.review_process import wait_until_up

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


@dataclass(frozen=True)
class Labelled:
    """A dataset folder and the labels made from it."""

    dataset: Path
    labels: Path


@pytest.fixture(scope="session")
def labelled(tmp_path_factory: pytest.TempPathFactory) -> Labelled:
    """Two synthetic episodes (pick_place, handover; 15 Hz) as a LeRobot v3.0 dataset sharing one AV1 mp4 per
    camera, labelled with the offline kinematic reasoner."""
    from phaselabel.datasets import synthetic
    from phaselabel.datasets.lerobot import open_lerobot
    from phaselabel.reason.backends.kinematic import KinematicBackend
    from phaselabel.run import label_dataset
    from phaselabel.testing.lerobot_writer import write_lerobot

    root = tmp_path_factory.mktemp("review")
    items = [
        synthetic.generate("pick_place", seed=0, fps=15.0, episode_index=0),
        synthetic.generate("handover", seed=1, fps=15.0, episode_index=1),
    ]
    ds = write_lerobot(items, root / "ds", version="v3.0", episodes_per_file=2, codec="av1")
    source = open_lerobot(ds, profile="galaxea")
    summary = label_dataset(
        source, root / "labels", indices=source.indices(), backend=KinematicBackend(), figures=False
    )
    assert summary.to_dict()["episodes_done"] == 2
    return Labelled(dataset=ds, labels=root / "labels")


@pytest.fixture
def labels_copy(labelled: Labelled, tmp_path: Path) -> Path:
    """A private copy of the labels folder (the video cache is written inside it)."""
    import shutil

    target = tmp_path / "labels"
    shutil.copytree(labelled.labels, target, ignore=shutil.ignore_patterns(".review_cache"))
    return target


@pytest.fixture
def free_port() -> int:
    """A loopback TCP port that was free a moment ago."""
    return _free_port()


@contextmanager
def running(app: Any) -> Iterator[str]:
    """Serve an ASGI app with uvicorn in a thread on a free loopback port; yields the base URL."""
    import uvicorn

    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    config = uvicorn.Config(app, log_level="warning", lifespan="off", ws="none", access_log=False)
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 10
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise RuntimeError("the review server did not start")
        time.sleep(0.02)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(10)
        sock.close()


@dataclass
class Served:
    """A running review server: its URL, the review state behind it and the database file."""

    url: str
    review: Any
    db: Path


@pytest.fixture
def serve_review(labelled: Labelled, labels_copy: Path, tmp_path: Path) -> Iterator[Callable[..., Served]]:
    """A factory starting the review app (threaded uvicorn) on a fresh study; stopped at teardown."""
    from contextlib import ExitStack

    from phaselabel.datasets.lerobot import open_lerobot
    from phaselabel.review.server import create_app, open_review
    from phaselabel.review.study import ClipConfig, PlaybackConfig, Study, StudyConfig

    stack = ExitStack()

    def start(
        *,
        token: str | None = None,
        loopback: bool = True,
        reviewers: tuple[str, ...] = ("r1",),
        study_config: StudyConfig | None = None,
        clip_config: ClipConfig | None = None,
        playback: PlaybackConfig | None = None,
        db_name: str = "review.sqlite",
    ) -> Served:
        db = tmp_path / db_name
        study = stack.enter_context(Study(db, config=study_config or StudyConfig(seed=11)))
        source = open_lerobot(labelled.dataset, profile="galaxea")
        review = open_review(
            labels_copy,
            source,
            db,
            study=study,
            reviewers=reviewers,
            clip_config=clip_config or ClipConfig(clip_s=8.0, min_clip_s=4.0, max_clip_s=16.0),
            playback=playback,
        )
        url = stack.enter_context(running(create_app(review, token=token, loopback=loopback)))
        return Served(url=url, review=review, db=db)

    with stack:
        yield start


@pytest.fixture
def chromium() -> Path:
    """The Debian Chromium binary; skips (or fails with ``PHASELABEL_REQUIRE_BROWSER=1``) when it is missing."""
    if not CHROMIUM.exists():
        if os.environ.get("PHASELABEL_REQUIRE_BROWSER") == "1":
            pytest.fail(f"{CHROMIUM} is missing and PHASELABEL_REQUIRE_BROWSER=1")
        pytest.skip(f"{CHROMIUM} is not installed")
    return CHROMIUM


@pytest.fixture
def artifacts() -> Path:
    """Where tests keep screenshots: ``$PHASELABEL_ARTIFACTS`` or ``tests/artifacts``."""
    folder = Path(os.environ.get("PHASELABEL_ARTIFACTS") or Path(__file__).resolve().parent.parent / "artifacts")
    folder.mkdir(parents=True, exist_ok=True)
    return folder


@pytest.fixture
def page(chromium: Path) -> Iterator[Any]:
    """A Playwright page in headless Chromium, 1440x900; fails the test on an uncaught page error."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(chromium), args=CHROMIUM_ARGS)
        context = browser.new_context(viewport={"width": 1440, "height": 900})
        pg = context.new_page()
        errors: list[str] = []
        pg.on("pageerror", lambda e: errors.append(str(e)))
        pg.set_default_timeout(15_000)
        yield pg
        context.close()
        browser.close()
        assert errors == []


@pytest.fixture
def serve_synthetic(tmp_path: Path) -> Iterator[Served]:
    """The review app on a labelled synthetic source, which has no camera video (reviewer ``s1``)."""
    from phaselabel.datasets.source import open_source
    from phaselabel.reason.backends.kinematic import KinematicBackend
    from phaselabel.review.server import create_app, open_review
    from phaselabel.review.study import ClipConfig, Study
    from phaselabel.run import label_dataset

    source = open_source("synthetic:handover:2")
    label_dataset(source, tmp_path / "labels", indices=[0], backend=KinematicBackend(), figures=False)
    db = tmp_path / "synthetic.sqlite"
    with Study(db) as study:
        review = open_review(tmp_path / "labels", source, db, study=study, reviewers=("s1",), clip_config=ClipConfig())
        with running(create_app(review)) as url:
            yield Served(url=url, review=review, db=db)


@pytest.fixture
def browser_pages(chromium: Path) -> Iterator[Callable[[int], list[Any]]]:
    """A factory of Playwright pages, each in its own browser context (own storage: one reviewer each);
    fails the test on an uncaught page error."""
    from playwright.sync_api import sync_playwright

    errors: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(chromium), args=CHROMIUM_ARGS)

        def make(n: int) -> list[Any]:
            pages = []
            for _ in range(n):
                pg = browser.new_context(viewport={"width": 1440, "height": 900}).new_page()
                pg.on("pageerror", lambda e: errors.append(str(e)))
                pg.set_default_timeout(15_000)
                pages.append(pg)
            return pages

        yield make
        browser.close()
    assert errors == []


def _start_cli(args: list[str], port: int, env: dict[str, str]) -> subprocess.Popen[bytes]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "phaselabel", "review", *args, "--port", str(port)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    state = wait_until_up(proc, f"http://127.0.0.1:{port}", timeout_s=30)
    if state == "up":
        return proc
    if state == "exited":
        raise RuntimeError(proc.stderr.read().decode() if proc.stderr else "server exited")
    proc.kill()
    raise RuntimeError("server did not come up")


def _stop_cli(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait(10)
    if proc.stderr:
        proc.stderr.close()


@dataclass(frozen=True)
class ReviewProcess:
    """Start ``phaselabel review ARGS --port PORT`` as a subprocess (waits for /api/health) and kill it."""

    start: Callable[[list[str], int, dict[str, str]], subprocess.Popen[bytes]]
    stop: Callable[[subprocess.Popen[bytes]], None]


@pytest.fixture
def review_process() -> ReviewProcess:
    """The review command as a real subprocess (for kill-and-restart tests)."""
    return ReviewProcess(start=_start_cli, stop=_stop_cli)
