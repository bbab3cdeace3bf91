from __future__ import annotations

import re
import threading
from pathlib import Path
from typing import Any

import pytest

from phaselabel.batch import (
    BatchSummary,
    BatchTaskConfig,
    DatasetJob,
    Executor,
    FaultInjection,
    InlineExecutor,
    SourceSpec,
    run_batch,
)
from support.oai_server import OpenAITestServer

#: 20 synthetic episodes (the suite at 15 Hz: scenarios × seeds), the batch tests' dataset.
SUITE = "synthetic:suite@15"
INDICES = tuple(range(20))

#: Files of a run that legitimately differ between runs (timings, the run's own bookkeeping).
RUN_FILES = frozenset({"run_summary.json", "manifest.json"})

_EAF_DATE = re.compile(rb' DATE="[^"]*"')


def read_tree(out: Path) -> dict[str, bytes]:
    """Every output file under ``out`` by relative path (ELAN's creation date blanked), run files left out."""
    tree = {}
    for path in sorted(out.rglob("*")):
        rel = path.relative_to(out).as_posix()
        if path.is_file() and rel not in RUN_FILES:
            data = path.read_bytes()
            tree[rel] = _EAF_DATE.sub(b' DATE=""', data) if path.suffix == ".eaf" else data
    return tree


def suite_job(out: Path | str, indices: tuple[int, ...] = INDICES) -> DatasetJob:
    """The suite's episodes ``indices`` into ``out`` (a folder or an fsspec URL)."""
    return DatasetJob(name="suite", source=SourceSpec(dataset=SUITE), out_dir=str(out), indices=indices)


def run_killing_episode_7(tmp_path: Path, executor: Executor) -> tuple[Path, BatchSummary]:
    """Run the suite into ``tmp_path/out``; the first worker to start episode 7 dies. Returns the folder and summary."""
    out, marker = tmp_path / "out", tmp_path / "killed"
    fault = FaultInjection(episode_index=7, marker=str(marker))
    batch = run_batch([suite_job(out)], config=BatchTaskConfig(figures=False, fault=fault), executor=executor)
    assert marker.exists()  # the worker did die
    return out, batch


@pytest.fixture(scope="session")
def reference_tree(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    """The outputs of a clean in-process run over the 20 episodes."""
    out = tmp_path_factory.mktemp("reference")
    summary = run_batch([suite_job(out)], config=BatchTaskConfig(figures=False), executor=InlineExecutor())
    assert summary.datasets[0].done == list(INDICES)
    tree = read_tree(out)
    assert len([p for p in tree if p.endswith("/streams.json")]) == len(INDICES)
    return tree


class CountingServer(OpenAITestServer):
    """The OpenAI-compatible test server, counting the most chat requests it handled at once (:attr:`peak`)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.now = 0
        self.peak = 0
        self.guard = threading.Lock()

    def _chat(self, handler: Any) -> None:
        with self.guard:
            self.now += 1
            self.peak = max(self.peak, self.now)
        done = False
        send = handler.send_json

        def leave() -> None:
            nonlocal done
            if not done:
                done = True
                with self.guard:
                    self.now -= 1

        def send_json(*args: Any, **kwargs: Any) -> None:
            # the request stops counting before its reply goes out: once the client has the reply it may
            # release its slot and another worker may start, before this handler thread runs again
            leave()
            send(*args, **kwargs)

        handler.send_json = send_json
        try:
            super()._chat(handler)
        finally:
            leave()
