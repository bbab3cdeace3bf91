from __future__ import annotations

import json
from pathlib import Path

import pytest

from phaselabel.cli import build_parser, main
from phaselabel.review.schema import connect


def test_the_three_commands_are_registered() -> None:
    parser = build_parser()
    commands = (
        ["stability", "sample", "--out", "x"],
        ["review-stats", "--db", "db"],
        ["compare", "d", "--reference", "r"],
    )
    for argv in commands:
        assert callable(parser.parse_args(argv).func)


def test_review_stats_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    db = tmp_path / "review.sqlite"
    con = connect(db)
    con.execute(
        "INSERT INTO reviewers (reviewer_id, annotation_experience, seed, created_at) VALUES ('r', 'none', 0, 't')"
    )
    con.execute(
        "INSERT INTO clips (clip_id, task, episode_index, start_s, end_s, idle_left, idle_right, idle_base)"
        " VALUES ('c', 'task', 0, 0, 5, 0, 1, 1)"
    )
    con.execute("INSERT INTO assignments VALUES ('r', 'c', 0)")
    for question, answer in (("time", "fair"), ("left", "not_fair"), ("right", "fair")):
        con.execute(
            "INSERT INTO answers (reviewer_id, clip_id, question, answer, answered_at) VALUES ('r', 'c', ?, ?, 't')",
            (question, answer),
        )
    con.close()
    assert main(["review-stats", "--db", str(db), "--n-boot", "20", "--no-figures"]) == 0
    printed = capsys.readouterr().out
    assert "100.0% (1/0/0)" in printed and "0.0% (0/1/0)" in printed
    doc = json.loads((tmp_path / "review_stats" / "review_stats.json").read_text())
    right = next(r for r in doc["questions"] if r["group"] == "all" and r["question"] == "right")
    assert (right["fair"], right["excluded"]) == (0, 1)  # idle right stream: excluded
    assert main(["review-stats", "--db", str(tmp_path / "nope.sqlite")]) == 2
    assert "nope.sqlite" in capsys.readouterr().err


def test_compare_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["segment", "synthetic:handover:0", "--out", str(tmp_path), "--no-figures", "-q"]) == 0
    capsys.readouterr()
    assert main(["compare", str(tmp_path), "--reference", "synthetic:handover:0", "--margins", "0.25,0.5"]) == 0
    printed = capsys.readouterr().out
    assert "P/R/F1 ±0.25 s" in printed and "phases" in printed
    doc = json.loads((tmp_path / "compare.json").read_text())
    assert doc["margins_s"] == [0.25, 0.5] and doc["summary"]["episodes"] == 1
    assert main(["compare", str(tmp_path / "empty"), "--reference", "truth"]) == 2
