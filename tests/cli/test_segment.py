from __future__ import annotations

import json
from pathlib import Path

import pytest

from phaselabel.cli import main
from phaselabel.export import read_phases


def test_segment_a_synthetic_episode_writes_phases_truth_and_summary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["segment", "synthetic:pick_place:1", "--out", str(tmp_path), "--no-figures", "-q"]) == 0
    folder = tmp_path / "episode_000000"
    doc = read_phases(folder / "phases.json")
    assert doc.schema_version == 1 and doc.episode_index == 0 and doc.fps == 15.0
    assert doc.phases[0].start_frame == 0 and doc.phases[-1].end_frame == doc.n_frames
    assert sum(len(p.events) for p in doc.phases) == len(doc.events) > 0
    truth = json.loads((folder / "truth.json").read_text())
    assert truth["scenario"] == "pick_place" and truth["seed"] == 1
    summary = json.loads((tmp_path / "run_summary.json").read_text())
    assert summary["stage"] == "segment" and summary["episodes_done"] == 1 and summary["episodes_failed"] == 0
    assert summary["phases"] == len(doc.phases) and summary["gripper_events"] == len(doc.events)
    out = capsys.readouterr().out
    assert f"segmented 1 episode(s) into {len(doc.phases)} phases" in out
    assert out == (
        f"segmented 1 episode(s) into {len(doc.phases)} phases ({len(doc.events)} gripper events); 0 failed\n"
        f"outputs: {tmp_path}/episode_XXXXXX/ (first: {folder / 'phases.json'})\n"
        f"summary: {tmp_path / 'run_summary.json'}\n"
    )


def test_segment_the_suite_with_a_selection(tmp_path: Path) -> None:
    assert (
        main(["segment", "synthetic:suite@30", "--out", str(tmp_path), "--episodes", "0-1,5", "--no-figures", "-q"])
        == 0
    )
    assert sorted(p.name for p in tmp_path.glob("episode_*")) == ["episode_000000", "episode_000001", "episode_000005"]
    assert read_phases(tmp_path / "episode_000005" / "phases.json").fps == 30.0


def test_sample_writes_figures(tmp_path: Path) -> None:
    assert main(["segment", "sample", "--out", str(tmp_path), "-q"]) == 0
    names = sorted(p.name for p in (tmp_path / "episode_000000").iterdir())
    assert names == [
        "base_torso.png",
        "phases.json",
        "phases.png",
        "segmentation_left.png",
        "segmentation_right.png",
    ]
    doc = json.loads((tmp_path / "episode_000000" / "phases.json").read_text())
    assert doc["episode_id"] == "sample/episode_000000" and doc["fps"] == 15.0 and doc["n_frames"] == 1503


def test_no_refinement_flag_is_recorded(tmp_path: Path) -> None:
    assert main(["segment", "synthetic:hesitation", "--out", str(tmp_path), "--no-figures", "--no-refine", "-q"]) == 0
    doc = json.loads((tmp_path / "episode_000000" / "phases.json").read_text())
    assert doc["segment_config"]["refine_boundaries"] is False


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["segment", "synthetic:juggling", "--out", "x"], "unknown scenario 'juggling'"),
        (["segment", "synthetic:suite", "--out", "x", "--episodes", "2-1"], "'2-1' is not a valid range"),
        (["segment", "synthetic:pick_place", "--out", "x", "--episodes", "3"], "episode(s) 3 not in the dataset"),
        (["segment", "/no/such/dataset", "--out", "x"], "dataset '/no/such/dataset': no such dataset folder"),
        (["segment", "sample", "--out", "x", "--profile", "galaxea", "--mapping", "m.toml"], "not both"),
        (["segment", "synthetic:pick_place", "--out", "x", "--profile", "galaxea"], "apply to dataset folders"),
    ],
)
def test_bad_input_is_a_clear_error(args: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(args) == 2
    assert message in capsys.readouterr().err


def test_segment_reads_written_lerobot_and_rlds_datasets(tmp_path: Path) -> None:
    from phaselabel.datasets.synthetic import generate
    from phaselabel.testing.lerobot_writer import write_lerobot
    from phaselabel.testing.rlds_writer import write_rlds

    items = [generate("pick_place", seed=0, fps=15.0), generate("navigate_then_pick", seed=1, fps=15.0)]
    lerobot = write_lerobot(items, tmp_path / "lerobot", version="v3.0", layout="galaxea", videos=False)
    write_rlds(items, tmp_path / "rlds", shards=2, image_size=16)
    assert (
        main(
            [
                "segment",
                str(lerobot),
                "--profile",
                "galaxea",
                "--out",
                str(tmp_path / "a"),
                "--no-figures",
                "-q",
                "--episodes",
                "1",
            ]
        )
        == 0
    )
    assert main(["segment", str(tmp_path / "rlds"), "--out", str(tmp_path / "b"), "--no-figures", "-q"]) == 0
    a = read_phases(tmp_path / "a" / "episode_000001" / "phases.json")
    b = read_phases(tmp_path / "b" / "episode_000001" / "phases.json")
    assert a.n_frames == b.n_frames == items[1].episode.n_frames
    # RLDS has no end-effector poses: its arms are segmented on joints, and say so
    assert json.loads((tmp_path / "b" / "episode_000001" / "phases.json").read_text())["arm_signal"] == {
        "left": "joints",
        "right": "joints",
    }
    assert [p.label for p in a.phases if p.label == "NAV"] == [p.label for p in b.phases if p.label == "NAV"]


def test_segment_skips_what_it_made_with_the_same_settings_and_redoes_on_force_or_new_settings(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["segment", "synthetic:pick_place:0@15", "--out", str(tmp_path), "--no-figures", "-q"]
    assert main(args) == 0
    phases = tmp_path / "episode_000000" / "phases.json"
    first = phases.stat().st_mtime_ns
    capsys.readouterr()
    assert main(args) == 0
    assert "0 episode(s) into 0 phases (0 gripper events); 0 failed, 1 already done (--force redoes them)" in (
        capsys.readouterr().out
    )
    assert phases.stat().st_mtime_ns == first
    assert main([*args, "--force"]) == 0 and "segmented 1 episode(s)" in capsys.readouterr().out
    assert main([*args, "--min-phase-s", "0.8"]) == 0 and "segmented 1 episode(s)" in capsys.readouterr().out
    assert json.loads(phases.read_text())["segment_config"]["min_phase_s"] == 0.8


def test_segment_on_the_process_pool_writes_what_the_inline_run_writes(tmp_path: Path) -> None:
    base = ["segment", "synthetic:suite", "--episodes", "0-3", "--no-figures", "-q"]
    assert main([*base, "--out", str(tmp_path / "inline")]) == 0
    assert main([*base, "--out", str(tmp_path / "pool"), "--executor", "local", "--workers", "2"]) == 0
    for index in range(4):
        a = json.loads((tmp_path / "inline" / f"episode_{index:06d}" / "phases.json").read_text())
        b = json.loads((tmp_path / "pool" / f"episode_{index:06d}" / "phases.json").read_text())
        assert a["phases"] == b["phases"] and a["events"] == b["events"]
