from __future__ import annotations

import json
from pathlib import Path

from phaselabel.aggregate.rows import StreamRow
from phaselabel.export.streams import read_streams, streams_document, write_streams
from phaselabel.export.tables import CSV_COLUMNS, append_jsonl, table_rows, write_csv, write_jsonl
from phaselabel.segment.gripper import GripperEvent


def _base() -> StreamRow:
    return StreamRow(
        stream="base",
        start_frame=0,
        end_frame=10,
        start_s=0.0,
        end_s=1.0,
        kind="navigate",
        verbs=("drive",),
        object=None,
        event="OTHERS",
        description="Drive, then stop.",
        phase_ids=(0,),
        provenance=("kinematic",),
        direction="forward",
    )


def _right() -> StreamRow:
    return StreamRow(
        stream="right",
        start_frame=10,
        end_frame=25,
        start_s=1.0,
        end_s=2.5,
        kind="grasp",
        verbs=("pick up", "lift"),
        object="tasse «bleue»",
        event="ACQUIRE",
        description='Pick up the "cup",\ncarefully.',
        phase_ids=(1, 2),
        gripper_events=(
            GripperEvent(arm="right", kind="close", frame=12, t_s=1.2),
            GripperEvent(arm="right", kind="open", frame=20, t_s=2.0),
        ),
        provenance=("llm", "R2"),
        extra={"lemmas": ["pick up"], "facing_deg": 12.5},
    )


def _episodes() -> list[dict[str, object]]:
    return [
        streams_document(3, "ep-3", 10.0, 25, {"base": [_base()], "right": [_right()]}),
        streams_document(7, "ep-7", 10.0, 10, {"base": [_base()]}),
    ]


RIGHT_LINE = (
    '{"episode_index": 3, "episode_id": "ep-3", "stream": "right", "start_frame": 10, "end_frame": 25, '
    '"start_s": 1.0, "end_s": 2.5, "kind": "grasp", "verb": "pick up", "verbs": ["pick up", "lift"], '
    '"object": "tasse «bleue»", "event": "ACQUIRE", "description": "Pick up the \\"cup\\",\\ncarefully.", '
    '"phase_ids": [1, 2], "gripper_events": [{"arm": "right", "kind": "close", "frame": 12, "t_s": 1.2}, '
    '{"arm": "right", "kind": "open", "frame": 20, "t_s": 2.0}], "provenance": ["llm", "R2"], '
    '"composition": null, "role": null, "partner": null, "flags": [], "confidence": null, '
    '"confidence_reasons": [], "extra": {"lemmas": ["pick up"], "facing_deg": 12.5}, "fps": 10.0}\n'
)


def _base_line(index: int) -> str:
    return (
        f'{{"episode_index": {index}, "episode_id": "ep-{index}", "stream": "base", "start_frame": 0, '
        '"end_frame": 10, "start_s": 0.0, "end_s": 1.0, "kind": "navigate", "verb": "drive", "verbs": ["drive"], '
        '"object": null, "event": "OTHERS", "description": "Drive, then stop.", "phase_ids": [0], '
        '"gripper_events": [], "provenance": ["kinematic"], "composition": null, "role": null, "partner": null, '
        '"flags": [], "confidence": null, "confidence_reasons": [], "direction": "forward", "fps": 10.0}\n'
    )


def test_table_rows_lead_with_episode_and_stream() -> None:
    rows = table_rows(_episodes())
    assert [(r["episode_index"], r["stream"]) for r in rows] == [(3, "base"), (3, "right"), (7, "base")]
    assert list(rows[1])[:4] == ["episode_index", "episode_id", "stream", "start_frame"]


def test_write_jsonl_exact_content(tmp_path: Path) -> None:
    path = write_jsonl(tmp_path / "rows.jsonl", _episodes())
    text = path.read_bytes().decode("utf-8")
    assert text == _base_line(3) + RIGHT_LINE + _base_line(7)
    assert [json.loads(line)["stream"] for line in text.splitlines()] == ["base", "right", "base"]
    # rewriting replaces the file
    write_jsonl(path, _episodes()[1:])
    assert path.read_text(encoding="utf-8") == _base_line(7)
    assert [p.name for p in tmp_path.iterdir()] == ["rows.jsonl"]


def test_append_jsonl_adds_lines(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "rows.jsonl"
    append_jsonl(path, _episodes()[:1])
    append_jsonl(path, _episodes()[1:])
    assert path.read_text(encoding="utf-8") == _base_line(3) + RIGHT_LINE + _base_line(7)


def test_append_jsonl_completes_a_last_line_without_newline(tmp_path: Path) -> None:
    path = tmp_path / "rows.jsonl"
    path.write_text(_base_line(3).rstrip("\n"), encoding="utf-8")
    append_jsonl(path, _episodes()[1:])
    assert path.read_text(encoding="utf-8") == _base_line(3) + _base_line(7)


def test_jsonl_from_read_streams_matches_the_documents(tmp_path: Path) -> None:
    files = [
        write_streams(tmp_path / "a.json", 3, "ep-3", 10.0, 25, {"base": [_base()], "right": [_right()]}),
        write_streams(tmp_path / "b.json", 7, "ep-7", 10.0, 10, {"base": [_base()]}),
    ]
    from_files = write_jsonl(tmp_path / "from_files.jsonl", [read_streams(f) for f in files])
    direct = write_jsonl(tmp_path / "direct.jsonl", _episodes())
    as_dicts = [json.loads(line) for line in from_files.read_text(encoding="utf-8").splitlines()]
    assert as_dicts == [json.loads(line) for line in direct.read_text(encoding="utf-8").splitlines()]


def test_write_csv_exact_content(tmp_path: Path) -> None:
    """The table of ``label``: its rows carry no reviewer's mark, so the last column (``review_flag``) is empty."""
    path = write_csv(tmp_path / "rows.csv", table_rows(_episodes()))
    expected = (
        "episode_index,episode_id,stream,start_frame,end_frame,start_s,end_s,kind,verb,verbs,object,event,"
        "description,direction,phase_ids,gripper_events,provenance,extra,fps,"
        "composition,role,partner,flags,confidence,confidence_reasons,review_flag\n"
        '3,ep-3,base,0,10,0.0,1.0,navigate,drive,drive,,OTHERS,"Drive, then stop.",forward,0,,kinematic,,10.0,'
        ",,,,,,\n"
        "3,ep-3,right,10,25,1.0,2.5,grasp,pick up,pick up;lift,tasse «bleue»,ACQUIRE,"
        '"Pick up the ""cup"",\ncarefully.",,1;2,right:close@12;right:open@20,llm;R2,'
        '"{""facing_deg"":12.5,""lemmas"":[""pick up""]}",10.0,,,,,,,\n'
        '7,ep-7,base,0,10,0.0,1.0,navigate,drive,drive,,OTHERS,"Drive, then stop.",forward,0,,kinematic,,10.0,'
        ",,,,,,\n"
    )
    assert path.read_bytes() == expected.encode("utf-8")
    assert expected.splitlines()[0].split(",") == list(CSV_COLUMNS)


def test_write_csv_without_rows_is_the_header(tmp_path: Path) -> None:
    path = write_csv(tmp_path / "empty.csv", [])
    assert path.read_text(encoding="utf-8") == ",".join(CSV_COLUMNS) + "\n"


def test_the_csv_has_every_column_of_the_jsonl() -> None:
    """A row with every field (a base row with ``direction`` and ``extra``, an arm row with gripper events and, as
    in corrected labels, a reviewer's mark): each key of its JSON Lines object is a CSV column, and the CSV has no
    column the JSON Lines lack."""
    base = StreamRow(**{**_base().__dict__, "extra": {"facing_deg": 90.0}})
    doc = streams_document(1, "ep-1", 10.0, 25, {"base": [base], "right": [_right()]})
    doc["streams"]["right"][0]["review_flag"] = "wrong"  # type: ignore[index]
    rows = table_rows([doc])
    keys = {k for row in rows for k in row}
    assert keys == set(CSV_COLUMNS), (sorted(keys - set(CSV_COLUMNS)), sorted(set(CSV_COLUMNS) - keys))
    assert CSV_COLUMNS[-1] == "review_flag"  # new columns go at the end
