"""The in-memory pipeline: one episode labelled with nothing written, equal to what a batch run writes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import phaselabel
from phaselabel.batch.executors import InlineExecutor
from phaselabel.config import AggregateConfig, LabelConfig
from phaselabel.errors import ConfigError
from phaselabel.export.episode import streams_model
from phaselabel.layout import episode_dir
from phaselabel.reason.backends.kinematic import KinematicBackend
from phaselabel.run import label_dataset


def test_label_in_memory_gives_the_rows_of_a_pick_and_place(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    episode = phaselabel.open_source("synthetic:pick_place:0@15").load(0)
    labels = phaselabel.label(episode)
    left = [(r.kind, r.start_frame, r.end_frame, r.event) for r in labels.streams["left"]]
    assert left == [
        ("idle", 0, 215, "STABLE"),
        ("grasp", 215, 261, "ACQUIRE"),
        ("hold", 261, 306, "OTHERS"),
        ("release", 306, 358, "RELEASE"),
        ("idle", 358, 582, "STABLE"),
    ]
    right = [(r.kind, r.start_frame, r.end_frame) for r in labels.streams["right"]]
    assert right[:5] == [
        ("idle", 0, 26),
        ("grasp", 26, 77),
        ("hold", 77, 127),
        ("release", 127, 174),
        ("idle", 174, 391),
    ]
    assert right[5:] == [("grasp", 391, 441), ("hold", 441, 484), ("release", 484, 546), ("idle", 546, 582)]
    assert [(r.kind, r.start_frame, r.end_frame) for r in labels.streams["base"]] == [("idle", 0, 582)]
    assert labels.reasoning.backend == "kinematic" and not labels.reasoning.visual
    assert labels.rows == {"base": 1, "left": 5, "right": 9}
    assert labels.phases_used == len(labels.segmentation.phases)
    assert labels.totals.requests == 0
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_label_reports_its_stages_in_order() -> None:
    episode = phaselabel.open_source("synthetic:handover:0@15").load(0)
    seen: list[tuple[str, int]] = []
    labels = phaselabel.label(episode, on_stage=lambda stage, n: seen.append((stage, n)))
    n_phases = len(labels.segmentation.phases)
    assert seen[0] == ("segment", n_phases)
    assert seen[1:-1] == [("phase", 1)] * n_phases
    assert seen[-1] == ("aggregate", sum(labels.rows.values()))


def test_label_in_memory_equals_the_streams_a_batch_run_writes(tmp_path: Path) -> None:
    source = phaselabel.open_source("synthetic:kitchen:1@30")
    config = LabelConfig(aggregate=AggregateConfig(split_at_events=False))
    labels = phaselabel.label(source.load(0), KinematicBackend(), config)
    label_dataset(
        source,
        tmp_path,
        indices=[0],
        backend=KinematicBackend(),
        figures=False,
        executor=InlineExecutor(),
        aggregate_config=config.aggregate,
    )
    written = json.loads((episode_dir(tmp_path, 0) / "streams.json").read_text())
    in_memory = streams_model(labels, aggregate_config=config.aggregate).model_dump(mode="json")
    assert in_memory["streams"] == written["streams"]
    assert written["aggregate_config"]["split_at_events"] is False


def test_label_config_rejects_a_wrong_stage_config() -> None:
    with pytest.raises(ConfigError, match=r"LabelConfig\.segment must be a SegmentConfig, got AggregateConfig"):
        LabelConfig(segment=AggregateConfig())  # type: ignore[arg-type]


def test_a_one_armed_robot_without_a_base_says_so_in_its_descriptions() -> None:
    """The real SO-101 recording (one right arm, no base): the missing streams are not described as an idle arm
    and a base that stays in place, and the arm it has is described by its own rows."""
    from pathlib import Path

    fixture = Path(__file__).parent / "fixtures" / "lerobot-v3-so101-record-test"
    source = phaselabel.open_source(str(fixture))
    labels = phaselabel.label(source.load(source.indices()[0]))
    assert {r.description for r in labels.streams["left"]} == {"This robot has no left arm."}
    assert {r.description for r in labels.streams["base"]} == {"The robot has no mobile base."}
    assert [r.kind for r in labels.streams["right"]] == ["grasp", "hold", "release", "idle"]
    assert all(r.description.startswith("Right arm: ") for r in labels.streams["right"])


def test_label_writes_the_streams_a_robot_lacks_and_draws_no_rails_for_them(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """``label`` on the SO-101 recording: streams.json lists the missing base and left arm, and the streams
    figure is asked to leave them out (the figure's own test pins which rails that draws)."""
    from pathlib import Path

    from phaselabel import plots
    from phaselabel.export.streams import read_streams
    from phaselabel.layout import STREAMS_FILE, episode_dir
    from phaselabel.reason.backends.kinematic import KinematicBackend
    from phaselabel.run import label_dataset

    drawn: list[object] = []
    real = plots.plot_streams

    def spy(*args, **kwargs):  # type: ignore[no-untyped-def]
        drawn.append(kwargs.get("absent"))
        return real(*args, **kwargs)

    monkeypatch.setattr(plots, "plot_streams", spy)
    fixture = Path(__file__).parent / "fixtures" / "lerobot-v3-so101-record-test"
    source = phaselabel.open_source(str(fixture))
    index = source.indices()[0]
    label_dataset(source, tmp_path, indices=[index], backend=KinematicBackend(), figures=True)
    folder = episode_dir(tmp_path, index)
    assert read_streams(folder / STREAMS_FILE).absent == ["base", "left"]
    assert drawn == [("base", "left")] and (folder / "streams.png").stat().st_size > 0
