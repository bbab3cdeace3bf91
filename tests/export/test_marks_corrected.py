"""Reviewers' marks (``review_flag``) in the corrected folder: the tables' column, read_labels, the ELAN tiers."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import pytest

import phaselabel
from phaselabel.aggregate.rows import StreamRow
from phaselabel.export.corrected import (
    corrected_document,
    review_marks,
    write_corrected_eaf,
    write_corrected_streams,
    write_corrected_tables,
)
from phaselabel.export.streams import StreamsFile, read_streams, streams_document
from phaselabel.export.tables import CSV_COLUMNS

FPS = 10.0


def _row(stream: str, start: int, end: int, kind: str, verb: str, obj: str | None) -> StreamRow:
    return StreamRow(
        stream=stream,  # type: ignore[arg-type]
        start_frame=start,
        end_frame=end,
        start_s=start / FPS,
        end_s=end / FPS,
        kind=kind,
        verbs=(verb,),
        object=obj,
        event="OTHERS",
        description=f"{kind} row",
        phase_ids=(0,),
        provenance=("kinematic",),
    )


def _source(index: int) -> StreamsFile:
    streams = {
        "base": [_row("base", 0, 30, "idle", "stay", None)],
        "left": [_row("left", 0, 30, "idle", "rest", None)],
        "right": [
            _row("right", 0, 10, "approach", "reach", "cup"),
            _row("right", 10, 20, "grasp", "pick up", "cup"),
            _row("right", 20, 30, "hold", "hold", "cup"),
        ],
    }
    return StreamsFile.model_validate(streams_document(index, f"ep-{index}", FPS, 30, streams))


def _corrected(index: int, flags: dict[int, str]) -> dict[str, Any]:
    source = _source(index)
    rows = [r.model_dump(mode="json", exclude_unset=True) for r in source.streams["right"]]
    for k, flag in flags.items():
        rows[k]["review_flag"] = flag
    correction = {"tool": "review", "streams": {"right": {"flagged": sorted(flags)}}}
    return corrected_document(source, {"right": rows}, correction=correction)


def test_marks_corrected_csv_has_the_review_flag_column_and_the_jsonl_the_key(tmp_path: Path) -> None:
    docs = [_corrected(0, {1: "wrong", 2: "unsure"}), _corrected(4, {})]
    jsonl, csv_path = write_corrected_tables(tmp_path, docs)
    with csv_path.open(newline="", encoding="utf-8") as f:
        table = list(csv.DictReader(f))
    assert list(table[0]) == list(CSV_COLUMNS) and list(CSV_COLUMNS)[-1] == "review_flag"
    assert [(r["episode_index"], r["stream"], r["start_frame"], r["review_flag"]) for r in table] == [
        ("0", "base", "0", ""),
        ("0", "left", "0", ""),
        ("0", "right", "0", ""),
        ("0", "right", "10", "wrong"),
        ("0", "right", "20", "unsure"),
        ("4", "base", "0", ""),
        ("4", "left", "0", ""),
        ("4", "right", "0", ""),
        ("4", "right", "10", ""),
        ("4", "right", "20", ""),
    ]
    # the marked row's whole CSV line, the mark in the last cell
    lines = csv_path.read_text(encoding="utf-8").splitlines()
    assert lines[4] == (
        "0,ep-0,right,10,20,1.0,2.0,grasp,pick up,pick up,cup,OTHERS,grasp row,,0,,kinematic,,10.0,,,,,,,wrong"
    )
    objects = [json.loads(x) for x in jsonl.read_text(encoding="utf-8").splitlines()]
    assert [o.get("review_flag") for o in objects] == [None, None, None, "wrong", "unsure"] + [None] * 5
    assert ["review_flag" in o for o in objects] == [False] * 3 + [True, True] + [False] * 5


def test_marks_read_labels_reads_the_marks_of_the_corrected_tables_back(tmp_path: Path) -> None:
    pd = pytest.importorskip("pandas")
    write_corrected_tables(tmp_path, [_corrected(0, {1: "wrong", 2: "unsure"})])
    df = phaselabel.read_labels(tmp_path)
    assert str(df["review_flag"].dtype) == "category" and list(df["review_flag"].cat.categories) == ["wrong", "unsure"]
    assert [(s, None if pd.isna(f) else f) for s, f in zip(df["stream"], df["review_flag"], strict=True)] == [
        ("base", None),
        ("left", None),
        ("right", None),
        ("right", "wrong"),
        ("right", "unsure"),
    ]


def test_marks_review_marks_of_a_written_and_read_document(tmp_path: Path) -> None:
    doc = _corrected(2, {0: "unsure", 2: "wrong"})
    path = write_corrected_streams(tmp_path, _source(2), {"right": doc["streams"]["right"]}, correction={})
    assert review_marks(read_streams(path)) == {"base": {}, "left": {}, "right": {0: "unsure", 2: "wrong"}}


def test_marks_corrected_eaf_shows_each_mark_on_its_stream_review_tier(tmp_path: Path) -> None:
    pympi = pytest.importorskip("pympi")
    path = write_corrected_eaf(tmp_path, _corrected(3, {1: "wrong", 2: "unsure"}))
    assert path == tmp_path / "episode_000003" / "labels.eaf"
    eaf = pympi.Elan.Eaf(str(path))
    assert [t for t in eaf.get_tier_names() if t.endswith(":review")] == ["base:review", "left:review", "right:review"]
    assert eaf.get_ref_annotation_data_for_tier("right:review") == [
        (1000, 2000, "wrong", "grasp"),
        (2000, 3000, "unsure", "hold"),
    ]
    assert eaf.get_ref_annotation_data_for_tier("left:review") == []
    assert eaf.get_ref_annotation_data_for_tier("base:review") == []
    assert eaf.get_parameters_for_tier("right:review")["PARENT_REF"] == "right"
    assert eaf.linguistic_types["review"]["CONTROLLED_VOCABULARY_REF"] == "review"
    # an unmarked corrected document still has the (empty) review tiers: every corrected ELAN file has one layout
    plain = pympi.Elan.Eaf(str(write_corrected_eaf(tmp_path, _corrected(5, {}))))
    assert [plain.get_ref_annotation_data_for_tier(f"{s}:review") for s in ("base", "left", "right")] == [[], [], []]


def test_marks_the_elan_vocabulary_is_the_review_page_flags() -> None:
    from phaselabel.export.eaf import REVIEW_MARKS
    from phaselabel.review.corrections import FLAGS

    assert REVIEW_MARKS == FLAGS == ("wrong", "unsure")
