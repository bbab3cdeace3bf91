from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from phaselabel.datasets.source import SyntheticSource
from phaselabel.episode import Episode
from phaselabel.run import segment_dataset


class _OneBadEpisode(SyntheticSource):
    """Episode 1 has a NaN run in its left end-effector stream."""

    def load(self, index: int) -> Episode:
        ep = super().load(index)
        if index != 1:
            return ep
        assert ep.left_ee is not None
        bad = ep.left_ee.copy()
        bad[10:40, 0] = np.nan
        return Episode.build(
            episode_id=ep.episode_id, fps=ep.fps, timestamps=ep.timestamps, left_ee=bad, right_ee=ep.right_ee
        )


def test_one_bad_episode_never_stops_the_batch(tmp_path: Path) -> None:
    source = _OneBadEpisode("test", [("pick_place", 0, 15.0), ("handover", 0, 15.0), ("long_hold", 0, 15.0)])
    seen: list[int] = []
    summary = segment_dataset(
        source, tmp_path, indices=[0, 1, 2], figures=False, on_episode=lambda o: seen.append(o.index)
    )
    assert seen == [0, 1, 2]
    assert (summary.stage, summary.done, [i for i, _ in summary.failed]) == ("segment", [0, 2], [1])
    err = summary.failed[0][1]
    assert "episode 'synthetic:handover:0@15Hz', field 'left_ee'" in err and "30 consecutive NaN/inf" in err
    assert (tmp_path / "episode_000000" / "phases.json").exists()
    assert not (tmp_path / "episode_000001").exists()
    assert (tmp_path / "episode_000002" / "phases.json").exists()
    doc = json.loads((tmp_path / "run_summary.json").read_text())
    assert (doc["stage"], doc["episodes_done"], doc["episodes_failed"]) == ("segment", 2, 1)
    assert doc["failures"][0]["episode_index"] == 1


def test_a_label_task_writes_streams_json_last_and_clears_a_stale_one(tmp_path: Path) -> None:
    from phaselabel.batch.executors import InlineExecutor
    from phaselabel.datasets.source import open_source
    from phaselabel.errors import DatasetError
    from phaselabel.export.episode import write_labels
    from phaselabel.layout import episode_dir
    from phaselabel.pipeline import label
    from phaselabel.reason.backends.kinematic import KinematicBackend
    from phaselabel.run import label_dataset

    source = open_source("synthetic:pick_place:0@15")
    stale = episode_dir(tmp_path, 0) / "streams.json"
    stale.parent.mkdir(parents=True)
    stale.write_text("{}")

    class Unreadable(SyntheticSource):
        def load(self, index: int) -> Episode:
            raise DatasetError("cannot read", episode=index, field="observation.state")

    # a run that dies before the end leaves no streams.json, so the episode counts as not done
    broken = Unreadable("bad", [])
    summary = label_dataset(
        broken, tmp_path, indices=[0], backend=KinematicBackend(), figures=False, executor=InlineExecutor()
    )
    assert [i for i, _ in summary.failed] == [0] and "observation.state" in summary.failed[0][1]
    assert not stale.exists()
    episode = source.load(0)
    files = write_labels(episode_dir(tmp_path, 0), label(episode), episode, source_name=source.name, figures=True)
    names = [p.name for p in files]
    assert names[-1] == "streams.json" and {"labels.eaf", "streams.png", "phases.json", "reasoning.json"} <= set(names)


def test_a_backend_and_source_the_caller_passes_stay_open_across_runs(tmp_path: Path) -> None:
    from phaselabel.config import ReasonConfig
    from phaselabel.evaluate.stability import StabilityConfig
    from phaselabel.reason.backends.openai_compat import OpenAICompatBackend
    from phaselabel.run import reason_dataset, run_stability
    from support.oai_server import OpenAITestServer

    source = SyntheticSource("test", [("pick_place", 0, 15.0)])
    with (
        OpenAITestServer() as srv,
        OpenAICompatBackend(model="test-vl", base_url=srv.url, api_key="sk-test", config=ReasonConfig()) as backend,
    ):
        first = reason_dataset(source, tmp_path, indices=[0], backend=backend)
        report, summaries = run_stability(source, tmp_path, indices=[0], backend=backend, config=StabilityConfig())
        assert srv.errors == []
    assert first.failed == [] and [s.failed for s in summaries] == [[], [], []]
    assert [s.reasoning["repeat"] for s in summaries if s.reasoning] == [1, 2, 3]
    assert report.failed == {} and sorted(report.episodes) == [0]
    names = sorted(p.name for p in (tmp_path / "episode_000000").iterdir())
    assert names == ["phases.json", "reasoning.json", "reasoning_repeat1.json", "reasoning_repeat2.json",
                     "reasoning_repeat3.json"]  # fmt: skip
