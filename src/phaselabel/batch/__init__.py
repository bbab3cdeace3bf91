"""Batch runs that scale (design §7 ``label --executor local|ray``): one task per episode, resumable.

* :mod:`~phaselabel.batch.tasks`: the picklable task and run context, and what a worker runs.
* :mod:`~phaselabel.batch.executors`: :class:`InlineExecutor`, :class:`LocalExecutor` (process pool),
  :class:`RayExecutor` (Ray cluster), with VL request limits shared by every worker.
* :mod:`~phaselabel.batch.store`: output folders, local or fsspec URLs; the done set of a resumed run.
* :mod:`~phaselabel.batch.discovery`: the datasets below a root folder.
* :mod:`~phaselabel.batch.runner`: plan, manifest, results, per-dataset summaries and tables.
"""

from __future__ import annotations

from phaselabel.batch.discovery import DiscoveredDataset, discover_datasets
from phaselabel.batch.executors import Executor, InlineExecutor, LocalExecutor, RayExecutor, make_executor
from phaselabel.batch.runner import BatchSummary, DatasetJob, DatasetPlan, plan_run, run_batch
from phaselabel.batch.store import OutputStore
from phaselabel.batch.tasks import (
    BackendSpec,
    BatchTaskConfig,
    EpisodeResult,
    EpisodeTask,
    FaultInjection,
    RunContext,
    SourceSpec,
)

__all__ = [
    "BackendSpec",
    "BatchSummary",
    "BatchTaskConfig",
    "DatasetJob",
    "DatasetPlan",
    "DiscoveredDataset",
    "EpisodeResult",
    "EpisodeTask",
    "Executor",
    "FaultInjection",
    "InlineExecutor",
    "LocalExecutor",
    "OutputStore",
    "RayExecutor",
    "RunContext",
    "SourceSpec",
    "discover_datasets",
    "make_executor",
    "plan_run",
    "run_batch",
]
