from __future__ import annotations

import logging
from collections.abc import Iterator
from pathlib import Path

import pytest

from phaselabel.batch import (
    BackendSpec,
    BatchTaskConfig,
    LocalExecutor,
    RayExecutor,
    SourceSpec,
    run_batch,
)
from phaselabel.config import ReasonConfig

from .conftest import INDICES, SUITE, CountingServer, read_tree, run_killing_episode_7, suite_job

ray = pytest.importorskip("ray")

pytestmark = [pytest.mark.ray, pytest.mark.slow]


@pytest.fixture(scope="module", autouse=True)
def cluster() -> Iterator[None]:
    """A local two-CPU Ray cluster for this module."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR)
    yield
    ray.shutdown()


def test_ray_writes_exactly_what_the_local_executor_writes(tmp_path: Path, reference_tree: dict[str, bytes]) -> None:
    ray_out, local_out = tmp_path / "ray", tmp_path / "local"
    on_ray = run_batch([suite_job(ray_out)], config=BatchTaskConfig(figures=False), executor=RayExecutor())
    locally = run_batch(
        [suite_job(local_out)], config=BatchTaskConfig(figures=False), executor=LocalExecutor(workers=2)
    )
    assert on_ray.datasets[0].done == locally.datasets[0].done == list(INDICES)
    assert on_ray.datasets[0].to_dict() | {"wall_s": 0} == locally.datasets[0].to_dict() | {"wall_s": 0}
    assert read_tree(ray_out) == read_tree(local_out) == reference_tree


def test_ray_retries_the_task_of_a_killed_worker(tmp_path: Path, reference_tree: dict[str, bytes]) -> None:
    out, batch = run_killing_episode_7(tmp_path, RayExecutor(max_retries=1))
    assert batch.datasets[0].done == list(INDICES) and batch.failed == []
    assert read_tree(out) == reference_tree


def test_a_killed_ray_run_resumes_and_finishes_every_episode_exactly_once(
    tmp_path: Path, reference_tree: dict[str, bytes]
) -> None:
    out, first = run_killing_episode_7(tmp_path, RayExecutor(max_retries=0))
    assert [(i, e.split(" (")[0]) for _, i, e in first.failed] == [(7, "worker process died")]
    assert first.datasets[0].done == [i for i in INDICES if i != 7]
    second = run_batch([suite_job(out)], config=BatchTaskConfig(figures=False), executor=RayExecutor())
    s = second.datasets[0]
    assert (s.done, s.skipped, s.failed) == ([7], [i for i in INDICES if i != 7], [])
    assert not list(out.rglob("*.tmp"))
    assert read_tree(out) == reference_tree


def test_one_limiter_actor_bounds_vl_requests_over_every_ray_task(tmp_path: Path) -> None:
    from phaselabel.run import label_dataset

    with CountingServer(latency_s=0.05) as server:
        summary = label_dataset(
            SourceSpec(dataset=SUITE),
            tmp_path,
            indices=[0, 1, 2],
            backend=BackendSpec(kind="openai", model="test-vl", base_url=server.url),
            reason_config=ReasonConfig(max_in_flight=1),
            figures=False,
            executor=RayExecutor(),
        )
    assert summary.done == [0, 1, 2] and summary.failed == []
    assert server.peak == 1  # two CPUs busy, one slot
    assert summary.reasoning is not None and summary.reasoning["vl_calls"] == len(server.requests)
