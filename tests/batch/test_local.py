from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from phaselabel.batch import (
    BackendSpec,
    BatchTaskConfig,
    DatasetJob,
    InlineExecutor,
    LocalExecutor,
    OutputStore,
    SourceSpec,
    discover_datasets,
    make_executor,
    run_batch,
)
from phaselabel.batch.runner import RunSummary
from phaselabel.cli import main
from phaselabel.config import ReasonConfig
from phaselabel.errors import ConfigError, DatasetError, PhaselabelError

from .conftest import INDICES, SUITE, CountingServer, read_tree, run_killing_episode_7, suite_job


def test_the_process_pool_writes_exactly_what_the_inline_run_writes(
    tmp_path: Path, reference_tree: dict[str, bytes]
) -> None:
    batch = run_batch([suite_job(tmp_path)], config=BatchTaskConfig(figures=False), executor=LocalExecutor(workers=2))
    s = batch.datasets[0]
    assert (s.done, s.skipped, s.failed, batch.retried) == (list(INDICES), [], [], 0)
    assert read_tree(tmp_path) == reference_tree
    summary = json.loads((tmp_path / "run_summary.json").read_text())
    assert (summary["episodes_done"], summary["episodes_failed"], summary["failures"]) == (20, 0, [])
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["episodes_to_do"] == 20
    assert manifest["datasets"] == [
        {
            "name": "suite",
            "source": SUITE,
            "out_dir": str(tmp_path),
            "episodes_selected": 20,
            "episodes_done": 0,
            "episodes_to_do": 20,
        }
    ]


def test_a_killed_worker_is_retried_on_a_fresh_pool(tmp_path: Path, reference_tree: dict[str, bytes]) -> None:
    out, batch = run_killing_episode_7(tmp_path, LocalExecutor(workers=2, max_attempts=2))
    assert batch.datasets[0].done == list(INDICES) and batch.failed == []
    assert 1 <= batch.retried <= 4  # episode 7 and whatever else was in flight on the broken pool
    assert read_tree(out) == reference_tree


def test_a_task_a_broken_pool_refuses_is_sent_again_without_spending_an_attempt(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # a worker that just died breaks the pool before any future says so: submit itself raises (the race CI met)
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    from phaselabel.batch import executors

    submitted: list[int] = []

    class RefusingOnce(ProcessPoolExecutor):
        def submit(self, fn, /, *args, **kwargs):  # type: ignore[no-untyped-def]
            submitted.append(args[0].index)
            if len(submitted) == 5:
                raise BrokenProcessPool("A child process terminated abruptly")
            return super().submit(fn, *args, **kwargs)

    monkeypatch.setattr(executors, "ProcessPoolExecutor", RefusingOnce)
    batch = run_batch(
        [suite_job(tmp_path)], config=BatchTaskConfig(figures=False), executor=LocalExecutor(workers=2, max_attempts=1)
    )
    refused = submitted[4]
    assert submitted.count(refused) == 2  # refused once, then taken by the new pool
    done, failed = batch.datasets[0].done, sorted(i for _, i, _ in batch.failed)
    # with one attempt each, the episodes in flight on the replaced pool are lost; the refused one never ran, so
    # it keeps its attempt and is done
    assert refused in done and refused not in failed and 1 <= len(failed) <= 4
    assert sorted([*done, *failed]) == list(INDICES)
    assert all("worker process died" in e for _, _, e in batch.failed)


def test_a_killed_run_resumes_and_finishes_every_episode_exactly_once(
    tmp_path: Path, reference_tree: dict[str, bytes]
) -> None:
    out, first = run_killing_episode_7(tmp_path, LocalExecutor(workers=2, max_attempts=1))
    lost = sorted(i for _, i, _ in first.failed)
    assert 7 in lost and len(lost) <= 4
    assert all("worker process died" in e for _, _, e in first.failed)
    assert sorted(first.datasets[0].done) == sorted(set(INDICES) - set(lost))
    # an episode killed with the pool may have written its (atomic) streams.json before its result was lost
    written = OutputStore(str(out)).done(lost)
    assert 7 not in written
    summary = json.loads((out / "run_summary.json").read_text())
    assert [f["episode_index"] for f in summary["failures"]] == lost
    # the rerun (same command, no fault) does exactly the episodes without a valid streams.json
    second = run_batch([suite_job(out)], config=BatchTaskConfig(figures=False), executor=LocalExecutor(workers=2))
    s = second.datasets[0]
    redo = sorted(set(lost) - written)
    assert (s.done, s.skipped, s.failed) == (redo, sorted(set(INDICES) - set(redo)), [])
    assert not list(out.rglob("*.tmp"))
    assert read_tree(out) == reference_tree


def test_label_exits_1_and_lists_failures_when_an_episode_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import phaselabel.batch.tasks

    real = phaselabel.batch.tasks.label

    def label(episode: Any, *args: Any, **kwargs: Any) -> Any:
        if episode.episode_index == 2:
            raise PhaselabelError("episode 2 is broken on purpose")
        return real(episode, *args, **kwargs)

    monkeypatch.setattr(phaselabel.batch.tasks, "label", label)
    args = ["label", SUITE, "--episodes", "0-3", "--out", str(tmp_path), "--no-figures", "-q", "--executor", "inline"]
    assert main(args) == 1
    captured = capsys.readouterr()
    assert "labelled 3 episode(s) (0 already done, 1 failed)" in captured.out
    assert "1 episode(s) failed:\n  episode 2: episode 2 is broken on purpose\n" in captured.err
    summary = json.loads((tmp_path / "run_summary.json").read_text())
    assert summary["failures"] == [{"episode_index": 2, "error": "episode 2 is broken on purpose"}]
    monkeypatch.setattr(phaselabel.batch.tasks, "label", real)
    assert main(args) == 0  # the rerun does the failed episode only
    assert "labelled 1 episode(s) (3 already done, 0 failed)" in capsys.readouterr().out


def _two_lerobot_datasets(root: Path) -> None:
    from phaselabel.datasets.synthetic import generate
    from phaselabel.testing.lerobot_writer import write_lerobot

    write_lerobot([generate("pick_place", seed=0, fps=15.0)], root / "task_a", layout="galaxea", videos=False)
    write_lerobot(
        [generate("handover", seed=1, fps=15.0), generate("pick_place", seed=2, fps=15.0)],
        root / "group" / "task_b",
        layout="galaxea",
        videos=False,
    )
    (root / ".cache" / "meta").mkdir(parents=True)  # hidden: never a dataset
    (root / ".cache" / "meta" / "info.json").write_text("{}")


def test_discovery_finds_every_dataset_folder_below_a_root(tmp_path: Path) -> None:
    _two_lerobot_datasets(tmp_path)
    found = discover_datasets(tmp_path)
    assert [(d.name, d.path, d.kind) for d in found] == [
        ("group/task_b", tmp_path / "group" / "task_b", "lerobot"),
        ("task_a", tmp_path / "task_a", "lerobot"),
    ]
    with pytest.raises(DatasetError, match="no dataset below this folder"):
        discover_datasets(tmp_path / "group" / "task_b" / "data")


def test_label_a_root_of_datasets_in_one_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root, out = tmp_path / "root", tmp_path / "out"
    _two_lerobot_datasets(root)
    base = ["label", str(root), "--discover", "--profile", "galaxea", "--out", str(out), "--no-figures", "-q"]
    assert main([*base, "--dry-run"]) == 0
    assert capsys.readouterr().out == (
        "manifest: 2 dataset(s), 3 episode(s) to label, 0 already done\n"
        "  group/task_b: 2 to do, 0 done (2 selected)\n"
        "  task_a: 1 to do, 0 done (1 selected)\n"
        "no model calls: the offline kinematic reasoner answers from the signals\n"
    )
    assert not out.exists()
    assert main([*base, "--workers", "2"]) == 0
    text = capsys.readouterr().out
    assert "group/task_b: labelled 2 episode(s) (0 already done, 0 failed)" in text
    assert "task_a: labelled 1 episode(s) (0 already done, 0 failed)" in text
    for name, n in (("group/task_b", 2), ("task_a", 1)):
        summary = json.loads((out / name / "run_summary.json").read_text())
        assert (summary["episodes_done"], summary["episodes_failed"]) == (n, 0)
        assert sorted(p.name for p in (out / name).glob("episode_*")) == [f"episode_{i:06d}" for i in range(n)]
    overall = json.loads((out / "run_summary.json").read_text())
    assert [(d["name"], d["episodes_done"]) for d in overall["datasets"]] == [("group/task_b", 2), ("task_a", 1)]
    assert (overall["episodes_done"], overall["episodes_failed"], overall["failures"]) == (3, 0, [])
    manifest = json.loads((out / "manifest.json").read_text())
    assert [(d["name"], d["episodes_to_do"]) for d in manifest["datasets"]] == [("group/task_b", 2), ("task_a", 1)]
    assert main(base) == 0  # resumed: nothing left
    assert "manifest: 2 dataset(s), 0 episode(s) to label, 3 already done" in capsys.readouterr().out


def test_several_positional_datasets_go_to_named_subfolders(tmp_path: Path) -> None:
    args = ["label", "synthetic:pick_place", "synthetic:handover:1", "--out", str(tmp_path), "--no-figures", "-q"]
    assert main(args) == 0
    for name in ("synthetic:pick_place", "synthetic:handover:1"):
        assert (tmp_path / name / "episode_000000" / "streams.json").exists()
        assert json.loads((tmp_path / name / "run_summary.json").read_text())["episodes_done"] == 1


def test_the_done_set_and_outputs_behind_an_fsspec_url(tmp_path: Path) -> None:
    import fsspec

    url = f"memory://phaselabel-test-{tmp_path.name}/out"
    fs = fsspec.filesystem("memory")
    job = suite_job(url, (0, 1, 2))
    batch = run_batch([job], config=BatchTaskConfig(figures=False), executor=InlineExecutor())
    assert batch.datasets[0].done == [0, 1, 2]
    root = url.removeprefix("memory://")
    assert sorted(fs.ls(f"/{root}/episode_000001", detail=False)) == [
        f"/{root}/episode_000001/{name}" for name in ("labels.eaf", "phases.json", "reasoning.json", "streams.json")
    ]
    assert fs.exists(f"/{root}/labels.csv") and fs.exists(f"/{root}/run_summary.json")
    store = OutputStore(url)
    assert store.done(range(5)) == {0, 1, 2}
    fs.pipe_file(f"/{root}/episode_000001/streams.json", b'{"schema_version": 1}')  # truncated / invalid
    assert store.done(range(5)) == {0, 2}
    again = run_batch([job], config=BatchTaskConfig(figures=False), executor=InlineExecutor())
    assert (again.datasets[0].done, again.datasets[0].skipped) == ([1], [0, 2])
    # a file:// URL is a local folder: the same files as a plain path
    local = tmp_path / "local"
    file_job = suite_job(f"file://{local}", (0, 1, 2))
    run_batch([file_job], config=BatchTaskConfig(figures=False), executor=LocalExecutor(workers=2))
    assert OutputStore(f"file://{local}").done(range(5)) == {0, 1, 2}
    assert {p for p in read_tree(local) if p.endswith("streams.json")} == {
        f"episode_{i:06d}/streams.json" for i in range(3)
    }


def test_vl_request_limits_hold_across_worker_processes(tmp_path: Path) -> None:
    from phaselabel.run import label_dataset

    def run(server: CountingServer, *, force: bool) -> RunSummary:
        return label_dataset(
            SourceSpec(dataset=SUITE),
            tmp_path,
            indices=[0, 1],
            backend=BackendSpec(kind="openai", model="test-vl", base_url=server.url),
            reason_config=ReasonConfig(max_in_flight=1),
            cache=tmp_path / "cache.sqlite",
            figures=False,
            force=force,
            executor=LocalExecutor(workers=2),
        )

    with CountingServer(latency_s=0.02) as server:
        summary = run(server, force=False)
        assert summary.done == [0, 1] and summary.failed == []
        assert server.peak == 1  # two workers, one slot
        assert summary.reasoning is not None and summary.reasoning["vl_calls"] == len(server.requests)
        assert summary.reasoning["phases"] == summary.phases == len(server.requests)
        paid = len(server.requests)
        again = run(server, force=True)  # every worker reads the one SQLite cache: nothing is asked twice
        assert again.done == [0, 1] and len(server.requests) == paid
        assert again.reasoning is not None and again.reasoning["cached_hits"] == paid


def test_executor_settings_are_checked() -> None:
    with pytest.raises(ConfigError, match="LocalExecutor workers must be an integer >= 1, got 0"):
        LocalExecutor(workers=0)
    with pytest.raises(ConfigError, match="start_method must be 'spawn' or 'forkserver', got 'fork'"):
        LocalExecutor(start_method="fork")
    with pytest.raises(ConfigError, match="SourceSpec needs exactly one of dataset or source"):
        SourceSpec()
    with pytest.raises(ConfigError, match="--workers applies to --executor local; Ray uses the cluster's CPUs"):
        make_executor("ray", workers=2)
    with pytest.raises(ConfigError, match="--address applies to --executor ray, not local"):
        make_executor("local", address="auto")
    assert repr(make_executor("local", workers=3)) == "LocalExecutor(workers=3, max_tasks_per_child=1000)"


def test_a_source_that_cannot_reach_worker_processes_is_refused_before_the_run(tmp_path: Path) -> None:
    import threading

    from phaselabel.datasets.source import open_source

    source = open_source(SUITE)
    source.lock = threading.Lock()  # type: ignore[attr-defined]  # not picklable
    job = DatasetJob(name="suite", source=SourceSpec(source=source), out_dir=str(tmp_path), indices=(0, 1))
    with pytest.raises(ConfigError, match="cannot be sent to worker processes"):
        run_batch([job], config=BatchTaskConfig(figures=False), executor=LocalExecutor(workers=2))


@pytest.mark.parametrize("workers", [1, 2])
def test_stage_progress_reaches_the_parent_from_every_worker(tmp_path: Path, workers: int) -> None:
    from phaselabel.batch.tasks import StageEvent

    events: list[StageEvent] = []
    indices = INDICES[:6]
    batch = run_batch(
        [suite_job(tmp_path, indices)],
        config=BatchTaskConfig(figures=False),
        executor=LocalExecutor(workers=workers),
        on_stage=events.append,
    )
    summary = batch.datasets[0]
    assert summary.done == list(indices)
    by_stage: dict[str, list[StageEvent]] = {}
    for e in events:
        by_stage.setdefault(e.stage, []).append(e)
    # each episode: segmented once (with its phase count), one event per reasoned phase, aggregated once
    assert sorted(e.index for e in by_stage["segment"]) == list(indices)
    assert sorted(e.index for e in by_stage["aggregate"]) == list(indices)
    assert sum(e.count for e in by_stage["segment"]) == sum(e.count for e in by_stage["phase"]) == summary.phases
    for index in indices:
        mine = [e.stage for e in events if e.index == index]
        assert mine[0] == "segment" and mine[-1] == "aggregate" and set(mine[1:-1]) == {"phase"}
