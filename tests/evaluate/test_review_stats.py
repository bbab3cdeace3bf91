from __future__ import annotations

import csv
import io
import json
import math
import sqlite3
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from phaselabel.errors import ConfigError, PhaselabelError
from phaselabel.evaluate.review_stats import (
    BootstrapConfig,
    ReviewClip,
    ReviewData,
    Reviewer,
    is_excluded,
    load_review,
    review_stats,
    write_review_stats,
)
from phaselabel.review.schema import QUESTIONS, connect

NO_CI = BootstrapConfig(n_boot=0)


def _add_reviewer(
    con: sqlite3.Connection, rid: str, robotics: str | None, annotation: str | None, fam: str | None
) -> None:
    con.execute(
        "INSERT INTO reviewers (reviewer_id, robotics_experience, annotation_experience, dataset_familiarity, seed,"
        " created_at) VALUES (?, ?, ?, ?, 0, '2026-01-01T00:00:00Z')",
        (rid, robotics, annotation, fam),
    )


def _add_clip(
    con: sqlite3.Connection, cid: str, dataset: str, task: str, episode: int, idle: tuple[int, int, int]
) -> None:
    con.execute(
        "INSERT INTO clips (clip_id, dataset, task, episode_index, start_s, end_s, idle_left, idle_right, idle_base)"
        " VALUES (?, ?, ?, ?, 0.0, 10.0, ?, ?, ?)",
        (cid, dataset, task, episode, *idle),
    )


def _answer(con: sqlite3.Connection, rid: str, cid: str, question: str, answer: str) -> None:
    con.execute("INSERT OR IGNORE INTO assignments (reviewer_id, clip_id, position) VALUES (?, ?, 0)", (rid, cid))
    con.execute(
        "INSERT INTO answers (reviewer_id, clip_id, question, answer, answered_at) VALUES (?, ?, ?, ?, 'now')",
        (rid, cid, question, answer),
    )


# ------------------------------------------------------------------------------------------ paper Table II
#: (F, N, C) per episode and question, as printed in the paper's Table II.
TABLE_II = {
    0: {"base": (98, 10, 0), "left": (167, 54, 1), "right": (212, 51, 1), "time": (304, 25, 7)},
    1: {"base": (95, 7, 0), "left": (161, 42, 1), "right": (181, 62, 3), "time": (308, 40, 3)},
    2: {"base": (71, 10, 0), "left": (161, 40, 0), "right": (192, 42, 0), "time": (291, 30, 0)},
}
PRINTED = {
    "0": {"base": "90.7", "left": "75.6", "right": "80.6", "time": "92.4"},
    "1": {"base": "93.1", "left": "79.3", "right": "74.5", "time": "88.5"},
    "2": {"base": "87.7", "left": "80.1", "right": "82.1", "time": "90.7"},
    "all": {"base": "90.7", "left": "78.2", "right": "79.1", "time": "90.5"},
}
ALL_COUNTS = {"base": (264, 27, 0), "left": (489, 136, 2), "right": (585, 155, 4), "time": (903, 95, 10)}


def _table_ii_db(path: Path) -> Path:
    """Three reviewers per episode; answers fill (clip, reviewer) slots in order; idle noise is excluded."""
    con = connect(path)
    con.execute("BEGIN")
    for episode, per_question in TABLE_II.items():
        reviewers = [f"e{episode}r{k}" for k in range(3)]
        for rid in reviewers:
            _add_reviewer(con, rid, "regular", "none", "no")
        n_clips = max(math.ceil(sum(c) / 3) for c in per_question.values())
        for k in range(n_clips):
            _add_clip(con, f"e{episode}c{k:03d}", f"task{k % 29}", f"task {k % 29}", episode, (0, 0, 0))
        for question, (f, n, c) in per_question.items():
            answers = ["fair"] * f + ["not_fair"] * n + ["cannot_judge"] * c
            for slot, answer in enumerate(answers):
                _answer(con, reviewers[slot % 3], f"e{episode}c{slot // 3:03d}", question, answer)
            for slot in range(len(answers), 3 * n_clips):  # the rest: hidden questions
                _answer(con, reviewers[slot % 3], f"e{episode}c{slot // 3:03d}", question, "not_applicable")
        # a wholly idle clip whose answers must all be excluded
        _add_clip(con, f"e{episode}idle", "idle", "idle task", episode, (1, 1, 1))
        for rid in reviewers:
            for question in QUESTIONS:
                _answer(con, rid, f"e{episode}idle", question, "not_fair")
    con.execute("COMMIT")
    con.close()
    return path


def test_reproduces_paper_table_ii(tmp_path: Path) -> None:
    stats = review_stats(load_review(_table_ii_db(tmp_path / "review.sqlite")), bootstrap=NO_CI)
    for group, printed in PRINTED.items():
        for question, rate in printed.items():
            row = stats.question(group, question)
            assert f"{100 * row.fair_rate:.1f}" == rate, (group, question)  # type: ignore[operator]
            counts = ALL_COUNTS[question] if group == "all" else TABLE_II[int(group)][question]
            assert (row.fair, row.not_fair, row.cannot_judge) == counts
            assert row.excluded == (9 if group == "all" else 3)
    assert stats.question("all", "time").cannot_judge_rate == pytest.approx(10 / 1008)
    # the prose: 78.7 % of judgeable active arm labels
    assert f"{100 * stats.question('all', 'arms').fair_rate:.1f}" == "78.7"  # type: ignore[operator]
    text = stats.format()
    for needle in ("90.7% (98/10/0)", "90.5% (903/95/10)", "78.2% (489/136/2)", "74.5% (181/62/3)"):
        assert needle in text
    # consensus item counts: every retained (clip, question) with an answer; the idle clip yields none
    # with three answers per item these are the item counts of the paper's Table III(a)
    assert [stats.consensus_row(c).items for c in ("time", "base", "arms")] == [336, 97, 457]


def _hand_db(path: Path) -> Path:
    con = connect(path)
    con.execute("BEGIN")
    _add_reviewer(con, "r1", "regular", "none", "no")
    _add_reviewer(con, "r2", "none", "some", "yes")
    _add_reviewer(con, "r3", "some", "regular", "no")
    _add_clip(con, "c1", "dA", "task A", 0, (0, 0, 0))
    _add_clip(con, "c2", "dA", "task A", 0, (1, 0, 0))
    _add_clip(con, "c3", "dA", "task A", 1, (1, 1, 1))
    _add_clip(con, "c4", "dB", "task B", 0, (0, 1, 1))
    _add_clip(con, "c5", "dA", "task A", 1, (1, 1, 0))
    rows = [
        ("c1", "time", "fair", "fair", "fair"),
        ("c1", "left", "fair", "not_fair", "cannot_judge"),
        ("c1", "right", "not_fair", "not_fair", "not_fair"),
        ("c1", "base", "fair", "fair", "not_applicable"),
        ("c2", "time", "not_fair", "fair", None),
        ("c2", "left", "fair", "fair", "fair"),
        ("c2", "right", "fair", "fair", None),
        ("c2", "base", "cannot_judge", None, None),
        ("c3", "time", "fair", "not_fair", None),
        ("c3", "left", "not_applicable", None, None),
        ("c4", "time", None, None, "fair"),
        ("c4", "left", None, None, "not_fair"),
        ("c4", "right", None, None, "fair"),
        ("c4", "base", None, None, "not_fair"),
        ("c5", "time", "fair", "fair", None),
        ("c5", "base", "not_fair", "fair", None),
    ]
    for clip, question, *answers in rows:
        for rid, answer in zip(("r1", "r2", "r3"), answers, strict=True):
            if answer is not None:
                _answer(con, rid, clip, question, answer)
    con.execute("COMMIT")
    con.close()
    return path


def test_hand_built_database_exact_values(tmp_path: Path) -> None:
    stats = review_stats(load_review(_hand_db(tmp_path / "r.sqlite")), bootstrap=NO_CI)

    def counts(group: str, q: str) -> tuple[int, int, int, int]:
        r = stats.question(group, q)
        return r.fair, r.not_fair, r.cannot_judge, r.excluded

    assert counts("all", "time") == (7, 1, 0, 2)  # c3 wholly idle: its time answers excluded
    assert counts("all", "left") == (1, 2, 1, 3)  # c2 idle left: excluded; not_applicable ignored
    assert counts("all", "right") == (2, 3, 0, 1)
    assert counts("all", "base") == (3, 1, 1, 1)
    assert counts("all", "arms") == (3, 5, 1, 4)
    assert counts("all", "semantics") == (6, 6, 2, 5)
    assert stats.question("all", "time").fair_rate == pytest.approx(7 / 8)
    assert stats.question("all", "left").fair_rate == pytest.approx(1 / 3)
    assert stats.question("all", "left").cannot_judge_rate == pytest.approx(1 / 4)
    assert stats.question("all", "base").cannot_judge_rate == pytest.approx(1 / 5)
    assert stats.question("all", "semantics").fair_rate == pytest.approx(0.5)
    assert counts("0", "time") == (5, 1, 0, 0) and counts("1", "time") == (2, 0, 0, 2)
    assert stats.question("1", "left").fair_rate is None and stats.question("1", "left").cannot_judge_rate is None
    assert stats.question("1", "base").fair_rate == pytest.approx(0.5)

    def cons(component: str, group: str = "all") -> tuple[int, int, int, int]:
        r = stats.consensus_row(component, group)
        return r.items, r.all_fair, r.split, r.all_not_fair

    assert cons("time") == (4, 3, 1, 0)
    assert cons("base") == (3, 1, 2, 0)  # a Cannot-judge-only item is split
    assert cons("arms") == (4, 1, 1, 2)  # left and right items of each clip together
    assert cons("time", "1") == (1, 1, 0, 0) and cons("arms", "1") == (0, 0, 0, 0)
    assert stats.consensus_row("arms").rate("all_not_fair") == pytest.approx(0.5)

    def prof(profile: str, group: str) -> tuple[int, float | None, float | None]:
        r = stats.profile(profile, group)
        return r.n, r.semantics_rate, r.time_rate

    # reviewers' own rates: semantics r1 3/5, r2 3/5, r3 0/2; time r1 2/3, r2 3/3, r3 2/2
    assert prof("annotation", "yes") == (2, pytest.approx(0.3), pytest.approx(1.0))
    assert prof("annotation", "no") == (1, pytest.approx(0.6), pytest.approx(2 / 3))
    assert prof("familiarity", "yes") == (1, pytest.approx(0.6), pytest.approx(1.0))
    assert prof("familiarity", "no") == (2, pytest.approx(0.3), pytest.approx(5 / 6))
    assert prof("robotics", "yes") == (2, pytest.approx(0.3), pytest.approx(5 / 6))
    assert prof("robotics", "no") == (1, pytest.approx(0.6), pytest.approx(1.0))

    a, b = stats.task("task A"), stats.task("task B")
    assert a.episodes == 2 and a.temporal_rate == pytest.approx((0.8 + 1.0) / 2)  # pooled would be 6/7
    assert a.semantic_rate == pytest.approx((5 / 9 + 0.5) / 2)
    assert (b.episodes, b.temporal_rate, b.semantic_rate) == (1, pytest.approx(1.0), pytest.approx(0.0))


def test_bootstrap_is_seeded_and_bounded(tmp_path: Path) -> None:
    data = load_review(_hand_db(tmp_path / "r.sqlite"))
    cfg = BootstrapConfig(n_boot=300, confidence=0.9, seed=3)
    one, two = review_stats(data, bootstrap=cfg), review_stats(data, bootstrap=cfg)
    assert one == two
    row = one.question("all", "time")
    assert row.ci_low is not None and row.ci_high is not None and 0.0 <= row.ci_low <= row.ci_high <= 1.0
    assert one.question("1", "left").ci_low is None  # nothing judgeable
    other = review_stats(data, bootstrap=BootstrapConfig(n_boot=300, seed=4))
    assert other.question("all", "semantics").ci_low is not None
    with pytest.raises(ConfigError, match="confidence"):
        BootstrapConfig(confidence=1.0)
    with pytest.raises(ConfigError, match="n_boot"):
        BootstrapConfig(n_boot=-1)


def test_writes_tables_and_figures(tmp_path: Path) -> None:
    stats = review_stats(load_review(_hand_db(tmp_path / "r.sqlite")), bootstrap=BootstrapConfig(n_boot=50))
    written = {p.name for p in write_review_stats(stats, tmp_path / "out")}
    assert {"review_stats.json", "review_questions.csv", "review_consensus.csv", "review_profiles.csv"} <= written
    assert {"review_tasks.csv", "review_stats.txt", "review_questions.png", "review_tasks.png"} <= written
    doc = json.loads((tmp_path / "out" / "review_stats.json").read_text())
    assert doc["n_clips"] == 5 and doc["bootstrap"]["n_boot"] == 50
    rows = list(csv.DictReader(io.StringIO((tmp_path / "out" / "review_profiles.csv").read_text())))
    assert {"semantics_ci_low", "semantics_ci_high", "time_rate"} <= set(rows[0])
    assert (tmp_path / "out" / "review_questions.png").read_bytes()[:4] == b"\x89PNG"


def test_bad_inputs_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(PhaselabelError, match=r"missing\.sqlite"):
        load_review(tmp_path / "missing.sqlite")
    bad = tmp_path / "bad.sqlite"
    sqlite3.connect(bad).execute("CREATE TABLE x (y)").connection.close()
    with pytest.raises(PhaselabelError, match=r"bad\.sqlite"):
        load_review(bad)
    with pytest.raises(ValueError, match="question"):
        is_excluded(
            ReviewClip(clip_id="c", dataset="", task="", episode_index=0, idle_left=1, idle_right=1, idle_base=1), "x"
        )  # type: ignore[arg-type]


# ------------------------------------------------------------------------------------------ invariants
_answers = st.sampled_from(("fair", "not_fair", "cannot_judge", "not_applicable"))


@st.composite
def _review_data(draw: st.DrawFn) -> ReviewData:
    n_clips = draw(st.integers(1, 6))
    n_rev = draw(st.integers(1, 4))
    clips = tuple(
        ReviewClip(
            clip_id=f"c{i}",
            dataset=f"d{draw(st.integers(0, 1))}",
            task=f"t{draw(st.integers(0, 1))}",
            episode_index=draw(st.integers(0, 2)),
            idle_left=draw(st.booleans()),
            idle_right=draw(st.booleans()),
            idle_base=draw(st.booleans()),
        )
        for i in range(n_clips)
    )
    levels = st.sampled_from((None, "none", "some", "regular"))
    reviewers = tuple(
        Reviewer(
            reviewer_id=f"r{j}",
            robotics_experience=draw(levels),
            annotation_experience=draw(levels),
            dataset_familiarity=draw(st.sampled_from((None, "no", "yes"))),
        )
        for j in range(n_rev)
    )
    answers = []
    for c in clips:
        for r in reviewers:
            for q in QUESTIONS:
                a = draw(st.one_of(st.none(), _answers))
                if a is not None:
                    answers.append((r.reviewer_id, c.clip_id, q, a))
    return ReviewData(clips=clips, reviewers=reviewers, answers=tuple(answers))


@settings(max_examples=60, deadline=None)
@given(_review_data())
def test_invariants(data: ReviewData) -> None:
    stats = review_stats(data, bootstrap=BootstrapConfig(n_boot=20))
    for q in QUESTIONS:
        row = stats.question("all", q)
        total = sum(1 for _, _, qq, a in data.answers if qq == q and a != "not_applicable")
        assert row.fair + row.not_fair + row.cannot_judge + row.excluded == total
        per_group = [r for r in stats.questions if r.question == q and r.group != "all"]
        assert sum(r.fair for r in per_group) == row.fair
    for r in stats.questions:
        for x in (r.fair_rate, r.cannot_judge_rate, r.ci_low, r.ci_high):
            assert x is None or 0.0 <= x <= 1.0
    for c in stats.consensus:
        assert c.all_fair + c.split + c.all_not_fair == c.items
    for p in stats.profiles:
        for x in (p.semantics_rate, p.time_rate):
            assert x is None or 0.0 <= x <= 1.0
    assert sum(p.n for p in stats.profiles if p.profile == "annotation") == len(data.reviewers)


# ------------------------------------------------------------------------------------------ corrections
def _labels(root: Path) -> Path:
    """One 10 s episode at 10 Hz: left idle/grasp/hold/idle with confidences 0.9/0.2/0.6/none, right idle 0.95,
    base idle without a confidence."""

    def row(stream: str, start: int, end: int, kind: str, conf: float | None, obj: str | None = None) -> dict:  # type: ignore[type-arg]
        r = {
            "stream": stream,
            "start_frame": start,
            "end_frame": end,
            "start_s": start / 10,
            "end_s": end / 10,
            "kind": kind,
            "verb": kind,
            "object": obj,
            "event": "OTHERS",
            "description": "",
            "phase_ids": [],
            "gripper_events": [],
            "provenance": ["kinematic"],
        }
        if conf is not None or stream != "base":
            r["confidence"] = conf
            r["confidence_reasons"] = ["samples disagree"] if conf is not None and conf < 0.5 else []
        return r

    doc = {
        "schema_version": 1,
        "episode_index": 0,
        "fps": 10.0,
        "n_frames": 100,
        "streams": {
            "left": [
                row("left", 0, 20, "idle", 0.9),
                row("left", 20, 50, "grasp", 0.2, "cup"),
                row("left", 50, 80, "hold", 0.6, "cup"),
                row("left", 80, 100, "idle", None),
            ],
            "right": [row("right", 0, 100, "idle", 0.95)],
            "base": [row("base", 0, 100, "idle", None)],
        },
    }
    folder = root / "labels" / "episode_000000"
    folder.mkdir(parents=True)
    (folder / "streams.json").write_text(json.dumps(doc))
    return root / "labels"


def test_correction_rates_by_class_and_confidence_band_auc_and_boundary_shifts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from phaselabel.evaluate.review_stats import CorrectionConfig
    from phaselabel.review.study import ClipConfig, Study, build_clips, meta_for

    labels = _labels(tmp_path)
    db = tmp_path / "r.sqlite"
    with Study(db, labels_dir=labels) as study:
        clips = build_clips(labels, dataset="d", tasks={}, config=ClipConfig())
        study.set_up(clips, meta_for(labels_dir=labels, dataset="d", clip_config=ClipConfig()))
        (clip,) = study.clips
        for rid in ("ann", "bob", "cat"):
            study.register(rid)
            study.save_answers(rid, clip, {"time": "fair"})

        def do(rid: str, stream: str, row: int, action: str, **payload: object) -> None:
            study.append_correction(
                rid, clip, stream=stream, row_index=row, action=action, payload=payload, client_id=f"{rid}{row}{action}"
            )

        do("ann", "left", 2, "move_start", frame=53)  # grasp and hold changed, their boundary +0.3 s
        do("ann", "left", 3, "mark", flag="wrong")  # the last idle judged wrong
        do("cat", "left", 1, "split", frame=30)  # the grasp split: a boundary added
        do("cat", "right", 0, "set", kind="hold")
    stats = review_stats(load_review(db), bootstrap=NO_CI)
    c = stats.corrections
    assert c is not None
    got = {(r.by, r.group): (r.reviewed, r.corrected) for r in c.rates}
    assert got == {
        ("class", "grasp"): (3, 2),
        ("class", "hold"): (3, 1),
        ("class", "idle"): (12, 2),
        ("confidence", "[0.00, 0.25)"): (3, 2),
        ("confidence", "[0.50, 0.75)"): (3, 1),
        ("confidence", "[0.75, 1.00]"): (6, 1),
        ("confidence", "unknown"): (6, 1),
        ("all", "all"): (18, 5),
    }
    assert [r.group for r in c.rates if r.by == "class"] == ["grasp", "hold", "idle"]
    assert c.rate("class", "grasp").rate == pytest.approx(2 / 3)
    assert c.auc == pytest.approx(22 / 32)  # corrected rows are the less confident ones, mostly
    assert (c.shifts_s, c.unchanged, c.removed, c.added) == ((0.3,), 8, 0, 1)
    assert [n for lo, _, n in c.histogram if lo == 0.25] == [1] and sum(n for *_, n in c.histogram) == 1
    assert c.shift_summary() == {"moved": 1, "mean_s": 0.3, "median_s": 0.3, "median_abs_s": 0.3, "p90_abs_s": 0.3}

    text = stats.format()
    assert "correction rate of the reviewed rows" in text and "AUC of low confidence for corrected rows: 0.688" in text
    assert "boundary shifts (corrected - original)" in text and "+0.30 s" in text
    doc = stats.to_dict()["corrections"]
    assert doc["auc"] == pytest.approx(0.6875) and doc["boundaries"]["added"] == 1
    assert {r["group"]: r["corrected"] for r in doc["rates"] if r["by"] == "confidence"}["unknown"] == 1
    out = tmp_path / "stats"
    written = {p.name for p in write_review_stats(stats, out)}
    assert {"review_correction_rates.csv", "review_boundary_shifts.csv", "review_corrections.png"} <= written
    table = list(csv.DictReader(io.StringIO((out / "review_correction_rates.csv").read_text())))
    assert next((r["by"], r["group"], r["reviewed"], r["corrected"]) for r in table) == ("class", "grasp", "3", "2")
    # the bands are a config value; bootstrapped intervals hold the rate
    stats = review_stats(
        load_review(db), bootstrap=BootstrapConfig(n_boot=200), corrections=CorrectionConfig(band_edges=(0.5,))
    )
    assert stats.corrections is not None
    assert [r.group for r in stats.corrections.rates if r.by == "confidence"] == [
        "[0.00, 0.50)",
        "[0.50, 1.00]",
        "unknown",
    ]
    grasp = stats.corrections.rate("class", "grasp")
    assert grasp.ci is not None and grasp.ci[0] <= grasp.rate <= grasp.ci[1]

    # the command, with the labels named (here the folder the study records, moved away)
    from phaselabel.cli import main

    moved = labels.rename(tmp_path / "moved")
    assert review_stats(load_review(db), bootstrap=NO_CI).corrections is None  # no labels, no correction tables
    assert (
        main(["review-stats", "--db", str(db), "--labels", str(moved), "--out", str(tmp_path / "cli"), "--no-figures"])
        == 0
    )
    printed = capsys.readouterr().out
    assert "AUC of low confidence for corrected rows: 0.688" in printed
    assert json.loads((tmp_path / "cli" / "review_stats.json").read_text())["corrections"]["boundaries"]["moved"] == 1


def test_a_study_without_corrections_has_no_correction_tables(tmp_path: Path) -> None:
    from phaselabel.evaluate.review_stats import CorrectionConfig

    db = tmp_path / "plain.sqlite"
    con = connect(db)
    _add_reviewer(con, "r", None, None, None)
    _add_clip(con, "c", "d", "t", 0, (0, 0, 0))
    _answer(con, "r", "c", "time", "fair")
    con.close()
    stats = review_stats(load_review(db), bootstrap=NO_CI)
    assert stats.corrections is None and stats.to_dict()["corrections"] is None
    assert "correction rate" not in stats.format()
    with pytest.raises(ConfigError, match="band_edges must be increasing fractions"):
        CorrectionConfig(band_edges=(0.6, 0.3))
    assert CorrectionConfig().band(1.0) == "[0.75, 1.00]" and CorrectionConfig().band(0.25) == "[0.25, 0.50)"
