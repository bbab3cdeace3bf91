"""The ``label`` command's printed report, dry run and flag checks (inline executor: no process pool).

The label pipeline's outputs are checked in ``tests/test_label.py`` and the batch runs in ``tests/batch``.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from phaselabel.cli import main

DATASET = "synthetic:pick_place:0@15"


def test_label_prints_the_summary_it_wrote(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert main(["label", DATASET, "--out", str(out), "--no-figures", "-q", "--executor", "inline"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    s = json.loads((out / "run_summary.json").read_text())
    assert (s["stage"], s["episodes_done"], s["episodes_skipped"], s["episodes_failed"]) == ("label", 1, 0, 0)
    assert s["phases"] == 9 and s["rows"] == {"base": 1, "left": 5, "right": 9} and s["repairs"] == {}
    r = s["reasoning"]
    lines = captured.out.splitlines()
    assert lines[:3] == [
        "labelled 1 episode(s) (0 already done, 0 failed): 9 phases -> rows base 1, left 5, right 9",
        "  repairs applied: none; unknown verbs: 0",
        f"  reasoning with kinematic (kinematic-v1): VL calls {r['vl_calls']}, cached hits {r['cached_hits']}, "
        f"tokens in {r['tokens_in']}, out {r['tokens_out']}, estimated cost {r['estimated_cost']}",
    ]
    assert re.fullmatch(r"1 episode\(s\) in \d+\.\d s \(\d+\.\d\d episodes/s\) on one process \(inline\)", lines[3])
    assert lines[4:] == [
        f"outputs: {out}/episode_XXXXXX/streams.json, {out}/labels.jsonl, {out}/labels.csv",
        f"summary: {out}/run_summary.json, manifest: {out}/manifest.json",
    ]


def test_a_dry_run_prints_the_manifest_and_writes_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    base = ["label", DATASET, "--out", str(out), "--no-figures", "-q", "--executor", "inline"]
    assert main([*base, "--dry-run"]) == 0
    assert capsys.readouterr().out == (
        f"manifest: 1 dataset(s), 1 episode(s) to label, 0 already done\n  {DATASET}: 1 to do, 0 done (1 selected)\n"
        "no model calls: the offline kinematic reasoner answers from the signals\n"
    )
    assert not out.exists()
    assert main(base) == 0
    capsys.readouterr()
    assert main([*base, "--dry-run"]) == 0
    assert capsys.readouterr().out == (
        f"manifest: 1 dataset(s), 0 episode(s) to label, 1 already done\n  {DATASET}: 0 to do, 1 done (1 selected)\n"
    )
    assert main([*base, "--dry-run", "--force"]) == 0
    assert "1 episode(s) to label, 0 already done" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        ([DATASET, DATASET, "--write-back", "copy"], "--write-back applies to a run over one LeRobot dataset"),
        (["sample", "--model", "m"], "--out is a URL: give --cache FILE, a local (or shared-disk) SQLite file"),
        (["sample", "--address", "auto", "--executor", "local"], "--address applies to --executor ray, not local"),
        (["sample", "--workers", "2", "--executor", "ray"], "--workers applies to --executor local"),
        (["sample", "--backend", "openai"], "--backend openai needs --model NAME"),
        ([DATASET, "--write-back", "copy"], "--write-back needs a LeRobot dataset folder"),
    ],
)
def test_label_flag_errors(
    flags: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    out = "memory://labels" if "--model" in flags else str(tmp_path / "out")
    executor = [] if "--executor" in flags else ["--executor", "inline"]
    assert main(["label", *flags, "--out", out, "--no-figures", "-q", *executor]) == 2
    err = capsys.readouterr().err
    assert f"phaselabel: error: {message}" in err
    assert ("note: $OPENAI_API_KEY is not set" in err) == ("--model" in flags)


def test_several_datasets_print_one_report_each(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["label", DATASET, "synthetic:handover:1@15", "--out", str(tmp_path), "--no-figures", "-q"]
    assert main([*args, "--executor", "inline"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[:3] == [
        "manifest: 2 dataset(s), 2 episode(s) to label, 0 already done",
        f"  {DATASET}: 1 to do, 0 done (1 selected)",
        "  synthetic:handover:1@15: 1 to do, 0 done (1 selected)",
    ]
    assert [line.split(": labelled")[0] for line in lines if ": labelled " in line] == [
        DATASET,
        "synthetic:handover:1@15",
    ]
    assert lines[-2:] == [
        f"outputs: {tmp_path}/NAME/episode_XXXXXX/streams.json, {tmp_path}/NAME/labels.jsonl, "
        f"{tmp_path}/NAME/labels.csv",
        f"summary: {tmp_path}/run_summary.json, manifest: {tmp_path}/manifest.json",
    ]
