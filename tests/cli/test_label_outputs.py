from __future__ import annotations

import itertools
import json
from pathlib import Path

import pytest

from phaselabel.cli import main
from phaselabel.export.streams import read_streams


def test_label_writes_every_output_and_skips_finished_episodes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    args = ["label", "synthetic:suite@15", "--episodes", "0,3", "--out", str(out), "--no-figures", "-q"]
    assert main(args) == 0
    for index in (0, 3):
        folder = out / f"episode_{index:06d}"
        assert {p.name for p in folder.iterdir()} >= {"phases.json", "reasoning.json", "streams.json", "labels.eaf"}
        doc = read_streams(folder / "streams.json")
        n_frames = json.loads((folder / "phases.json").read_text())["n_frames"]
        for stream in ("base", "left", "right"):
            rows = doc.streams[stream]
            assert rows[0].start_frame == 0 and rows[-1].end_frame == n_frames
            assert all(a.end_frame == b.start_frame for a, b in itertools.pairwise(rows))
    summary = json.loads((out / "run_summary.json").read_text())
    assert summary["episodes_done"] == 2 and summary["episodes_skipped"] == 0 and summary["episodes_failed"] == 0
    n_rows = sum(summary["rows"].values())
    assert len((out / "labels.jsonl").read_text().splitlines()) == n_rows
    assert len((out / "labels.csv").read_text().splitlines()) == n_rows + 1  # header
    assert "labelled 2 episode(s) (0 already done, 0 failed)" in capsys.readouterr().out
    # a rerun skips both; --force redoes them
    assert main(args) == 0
    assert "labelled 0 episode(s) (2 already done, 0 failed)" in capsys.readouterr().out
    assert len((out / "labels.jsonl").read_text().splitlines()) == n_rows  # the dataset tables keep every episode
    assert main([*args, "--force"]) == 0
    assert "labelled 2 episode(s) (0 already done, 0 failed)" in capsys.readouterr().out


def test_label_with_an_openai_endpoint_pays_each_phase_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from support.oai_server import OpenAITestServer

    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    out = tmp_path / "out"
    with OpenAITestServer() as server:
        args = [
            "label",
            "synthetic:pick_place",
            "--out",
            str(out),
            "--model",
            "test-vl",
            "--base-url",
            server.url,
            "--no-figures",
            "-q",
        ]
        assert main(args) == 0
        first = len(server.requests)
        n_phases = len(json.loads((out / "episode_000000" / "phases.json").read_text())["phases"])
        assert first == n_phases and not any(r.problems for r in server.requests)
        assert main([*args, "--force"]) == 0  # redone from the response cache: no new request
        assert len(server.requests) == first
    doc = read_streams(out / "episode_000000" / "streams.json")
    assert doc.model_extra is not None and doc.model_extra["backend"] == "openai"
    assert all("vl" in row.provenance for rows in doc.streams.values() for row in rows)


def test_demo_labels_the_sample_and_says_where_to_look(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--out", str(tmp_path / "demo"), "-q"]) == 0
    text = capsys.readouterr().out
    assert "labelled 1 episode(s)" in text and "look at:" in text
    folder = tmp_path / "demo" / "episode_000000"
    assert (folder / "streams.json").exists() and (folder / "phases.png").exists()


def test_label_writes_back_a_labelled_copy_of_a_lerobot_dataset(tmp_path: Path) -> None:
    import hashlib

    from phaselabel.datasets.lerobot import open_lerobot
    from phaselabel.datasets.synthetic import generate
    from phaselabel.testing.lerobot_writer import write_lerobot

    items = [generate("pick_place", seed=0, fps=15.0), generate("handover", seed=1, fps=15.0)]
    root = write_lerobot(items, tmp_path / "ds", version="v3.0", layout="galaxea", videos=False)

    def digest() -> dict[str, str]:
        return {
            str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*"))
            if p.is_file()
        }

    before = digest()
    out, dest = tmp_path / "out", tmp_path / "labelled"
    assert (
        main(
            [
                "label",
                str(root),
                "--profile",
                "galaxea",
                "--out",
                str(out),
                "--no-figures",
                "-q",
                "--write-back",
                str(dest),
            ]
        )
        == 0
    )
    assert digest() == before  # the user's dataset is never modified
    copy = open_lerobot(dest, profile="galaxea")
    assert copy.indices() == [0, 1]
    ep = copy.load(1)
    assert ep.n_frames == items[1].episode.n_frames
    doc = read_streams(out / "episode_000001" / "streams.json")
    first = doc.streams["left"][0]
    import pyarrow.parquet as pq

    table = pq.read_table(
        dest / "data" / "chunk-000" / "file-000.parquet", columns=["episode_index", "annotation.left"]
    )
    left = [
        a
        for e, a in zip(
            table.column("episode_index").to_pylist(), table.column("annotation.left").to_pylist(), strict=True
        )
        if e == 1
    ]
    assert len(left) == ep.n_frames
    assert left[first.start_frame].startswith(first.kind)


def test_no_event_cut_aggregates_by_the_spec_rules_alone(tmp_path: Path) -> None:
    from phaselabel.config import AggregateConfig

    rows = {}
    for flag in ([], ["--no-event-cut"]):
        out = tmp_path / ("spec" if flag else "default")
        assert main(["label", "synthetic:pick_place:0@15", "--out", str(out), "--no-figures", "-q", *flag]) == 0
        doc = json.loads((out / "episode_000000" / "streams.json").read_text())
        assert doc["aggregate_config"] == AggregateConfig(split_at_events=not flag).to_dict()
        rows[bool(flag)] = [(r["kind"], "split:gripper-event" in r["provenance"]) for r in doc["streams"]["left"]]
    # one LEFT phase spans the whole pick and place: cut into grasp, hold, release by default ...
    assert rows[False] == [("idle", False), ("grasp", True), ("hold", True), ("release", True), ("idle", False)]
    # ... and one row for it by the SPEC rules alone
    assert rows[True] == [("idle", False), ("release", False), ("idle", False)]
