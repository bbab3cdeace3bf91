from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

import phaselabel
from phaselabel.aggregate.rows import MISSED_GRASP_RULE, StreamRow
from phaselabel.datasets.synthetic import generate
from phaselabel.errors import PhaselabelError
from phaselabel.export.episode import streams_model
from phaselabel.export.streams import (
    STREAMS_SCHEMA_VERSION,
    StreamsFile,
    held_object,
    read_streams,
    rows_from_file,
    streams_document,
    write_streams,
)
from phaselabel.reason.schema import UNNAMED_OBJECT
from phaselabel.segment.gripper import GripperEvent
from phaselabel.segment.possession import Hold, PossessionTrack
from support.hands import hand_pick_episode

CONTRACT_ROW_KEYS = {
    "start_frame",
    "end_frame",
    "start_s",
    "end_s",
    "kind",
    "verb",
    "object",
    "event",
    "description",
    "phase_ids",
    "gripper_events",
    "provenance",
}


def _streams() -> dict[str, list[StreamRow]]:
    base = StreamRow(
        stream="base",
        start_frame=0,
        end_frame=30,
        start_s=0.0,
        end_s=1.0,
        kind="navigate",
        verbs=("drive",),
        object=None,
        event="OTHERS",
        description="Drive to the table.",
        phase_ids=(0,),
        provenance=("kinematic",),
        direction="forward",
    )
    grasp = StreamRow(
        stream="right",
        start_frame=30,
        end_frame=75,
        start_s=1.0,
        end_s=2.5,
        kind="grasp",
        verbs=("pick up", "lift"),
        object="cup",
        event="ACQUIRE",
        description="Pick up the cup.",
        phase_ids=(1, 2),
        gripper_events=(GripperEvent(arm="right", kind="close", frame=50, t_s=1.6666666666),),
        provenance=("llm", "approach+acquire->grasp"),
        extra={"confidence": 0.9},
    )
    idle = StreamRow(
        stream="left",
        start_frame=0,
        end_frame=75,
        start_s=0.0,
        end_s=2.5,
        kind="idle",
        verbs=(),
        object=None,
        event="STABLE",
        description="",
        phase_ids=(0, 1, 2),
    )
    return {"base": [base], "left": [idle], "right": [grasp]}


def test_document_has_the_contract_fields_and_values() -> None:
    doc = streams_document(4, "ep-4", 30.0, 75, _streams(), extra={"backend": "kinematic"})
    assert doc["schema_version"] == STREAMS_SCHEMA_VERSION == 2
    assert (doc["objects"], doc["holders"], doc["consistency"]) == ([], [], {})
    assert doc["episode_index"] == 4
    assert doc["episode_id"] == "ep-4"
    assert doc["backend"] == "kinematic"
    streams = doc["streams"]
    assert isinstance(streams, dict)
    assert list(streams) == ["base", "left", "right"]
    right = streams["right"][0]
    assert set(right) >= CONTRACT_ROW_KEYS
    assert right == {
        "stream": "right",
        "start_frame": 30,
        "end_frame": 75,
        "start_s": 1.0,
        "end_s": 2.5,
        "kind": "grasp",
        "verb": "pick up",
        "verbs": ["pick up", "lift"],
        "object": "cup",
        "event": "ACQUIRE",
        "description": "Pick up the cup.",
        "phase_ids": [1, 2],
        "gripper_events": [{"arm": "right", "kind": "close", "frame": 50, "t_s": 1.666667}],
        "provenance": ["llm", "approach+acquire->grasp"],
        "composition": None,
        "role": None,
        "partner": None,
        "flags": [],
        "confidence": None,
        "confidence_reasons": [],
        "extra": {"confidence": 0.9},
    }
    assert "direction" not in right
    assert streams["base"][0]["direction"] == "forward"
    assert streams["left"][0]["verb"] == ""


def test_missing_streams_are_written_empty() -> None:
    doc = streams_document(0, "e", 10.0, 5, {"right": _streams()["right"], "torso": []})
    streams = doc["streams"]
    assert isinstance(streams, dict)
    assert list(streams) == ["base", "left", "right", "torso"]
    assert (streams["base"], streams["left"], streams["torso"], len(streams["right"])) == ([], [], [], 1)


def test_row_under_the_wrong_stream_is_refused() -> None:
    with pytest.raises(ValueError, match="'right' row is listed under stream 'left'"):
        streams_document(0, "e", 10.0, 5, {"left": _streams()["right"]})


def test_extra_may_not_replace_contract_keys() -> None:
    with pytest.raises(ValueError, match="schema_version"):
        streams_document(0, "e", 10.0, 5, {}, extra={"schema_version": 2})


def test_write_then_read_round_trip(tmp_path: Path) -> None:
    path = write_streams(tmp_path / "ep" / "streams.json", 4, "ep-4", 30.0, 75, _streams())
    assert path == tmp_path / "ep" / "streams.json"
    assert [p.name for p in path.parent.iterdir()] == ["streams.json"]  # no temporary file left
    doc = read_streams(path)
    assert isinstance(doc, StreamsFile)
    assert doc.episode_index == 4
    right = doc.streams["right"][0]
    assert (right.kind, right.verb, right.object, right.phase_ids) == ("grasp", "pick up", "cup", [1, 2])
    assert right.gripper_events[0].frame == 50
    assert right.model_extra is not None and right.model_extra["verbs"] == ["pick up", "lift"]
    assert doc.streams["base"][0].model_extra == {"stream": "base", "verbs": ["drive"], "direction": "forward"}
    assert json.loads(path.read_text(encoding="utf-8"))["generator"].startswith("phaselabel ")


def test_unknown_schema_version_names_the_file(tmp_path: Path) -> None:
    path = write_streams(tmp_path / "streams.json", 0, "e", 10.0, 5, _streams())
    raw = json.loads(path.read_text(encoding="utf-8"))
    raw["schema_version"] = 99
    path.write_text(json.dumps(raw), encoding="utf-8")
    with pytest.raises(PhaselabelError, match=r"streams\.json: schema_version 99 is not supported"):
        read_streams(path)


def test_invalid_json_and_missing_fields_are_phaselabel_errors(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{not json", encoding="utf-8")
    with pytest.raises(PhaselabelError, match=r"bad\.json: cannot read"):
        read_streams(bad)
    with pytest.raises(PhaselabelError, match=r"missing\.json: cannot read"):
        read_streams(tmp_path / "missing.json")
    partial = tmp_path / "partial.json"
    partial.write_text(json.dumps({"schema_version": 1, "episode_index": 0, "streams": {"base": []}}), encoding="utf-8")
    with pytest.raises(
        PhaselabelError, match=r"(?s)partial\.json: invalid streams\.json: .*streams misses left, right"
    ):
        read_streams(partial)
    row = streams_document(0, "e", 10.0, 5, _streams())["streams"]["right"][0]  # type: ignore[index]
    del row["verb"]
    partial.write_text(
        json.dumps({"schema_version": 1, "episode_index": 0, "streams": {"base": [], "left": [], "right": [row]}}),
        encoding="utf-8",
    )
    with pytest.raises(PhaselabelError, match="verb"):
        read_streams(partial)


# ------------------------------------------------------------------ possession (design §2.3)
def _right_track() -> PossessionTrack:
    close = GripperEvent(arm="right", kind="close", frame=50, t_s=50 / 30, role="grasp", evidence="blocked")
    return PossessionTrack(
        arm="right",
        effector="hand",
        sources="command+state",
        n_frames=75,
        events=(close,),
        holds=(Hold(start_frame=50, end_frame=75, start_s=50 / 30, end_s=2.5, evidence="blocked"),),
        notes=("possession from the hand command and its measured state (blocked at a shortfall of 0.1)",),
    )


def test_possession_is_written_per_arm_with_evidence_and_object(tmp_path: Path) -> None:
    streams = _streams()
    tracks = {
        "left": PossessionTrack(arm="left", effector="gripper", sources="none", n_frames=75),
        "right": _right_track(),
    }
    doc = streams_document(4, "ep-4", 30.0, 75, streams, possession=tracks)
    assert doc["possession"] == {
        "left": [],
        "right": [
            {
                "start_frame": 50,
                "end_frame": 75,
                "start_s": 1.666667,
                "end_s": 2.5,
                "evidence": "blocked",
                "object": "cup",
            }
        ],
    }
    assert doc["possession_sources"] == {
        "left": {"effector": "gripper", "sources": "none", "notes": []},
        "right": {
            "effector": "hand",
            "sources": "command+state",
            "notes": ["possession from the hand command and its measured state (blocked at a shortfall of 0.1)"],
        },
    }
    path = write_streams(tmp_path / "streams.json", 4, "ep-4", 30.0, 75, streams, possession=tracks)
    read = read_streams(path)
    (held,) = read.possession["right"]
    assert (held.start_frame, held.end_frame, held.evidence, held.object) == (50, 75, "blocked", "cup")
    assert read.possession_sources["right"].effector == "hand"
    with pytest.raises(ValueError, match="extra may not replace possession"):
        streams_document(0, "e", 10.0, 5, {}, extra={"possession": {}})


def test_a_file_without_possession_still_reads() -> None:
    doc = StreamsFile.model_validate(streams_document(0, "e", 30.0, 75, _streams()))
    assert doc.possession == {} and doc.possession_sources == {}


def test_the_held_object_comes_from_the_rows_over_the_hold() -> None:
    hold = Hold(start_frame=50, end_frame=60, start_s=5.0, end_s=6.0, evidence="command-only")
    base = _streams()["right"][0]
    rows = [
        replace(base, start_frame=40, end_frame=55, kind="grasp", object=UNNAMED_OBJECT),
        replace(base, start_frame=55, end_frame=60, kind="hold", object="cup"),
        replace(base, start_frame=60, end_frame=70, kind="release", object="mug"),
    ]
    assert held_object(hold, rows) == "cup"
    assert held_object(hold, rows[:1]) == UNNAMED_OBJECT
    assert held_object(hold, [rows[2]]) == "mug"  # the release that ends it, from the hold's end frame
    missed = replace(rows[1], provenance=(MISSED_GRASP_RULE,))
    assert held_object(hold, [missed]) is None


def test_classified_events_keep_their_role_through_the_file(tmp_path: Path) -> None:
    streams = _streams()
    close = GripperEvent(arm="right", kind="close", frame=50, t_s=50 / 30, role="missed_grasp", evidence="unblocked")
    streams["right"] = [replace(streams["right"][0], gripper_events=(close,))]
    path = write_streams(tmp_path / "streams.json", 0, "e", 30.0, 75, streams)
    raw = json.loads(path.read_text(encoding="utf-8"))
    assert raw["streams"]["right"][0]["gripper_events"] == [
        {"arm": "right", "kind": "close", "frame": 50, "t_s": 1.666667, "role": "missed_grasp", "evidence": "unblocked"}
    ]
    (event,) = rows_from_file(read_streams(path))["right"][0].gripper_events
    assert (event.role, event.evidence) == ("missed_grasp", "unblocked")


def test_labels_write_the_segmentation_possession() -> None:
    labels = phaselabel.label(hand_pick_episode())
    doc = streams_model(labels)
    (held,) = doc.possession["left"]
    (hold,) = labels.segmentation.possession["left"].holds
    assert (held.start_frame, held.end_frame, held.evidence, held.object) == (
        hold.start_frame,
        hold.end_frame,
        "blocked",
        UNNAMED_OBJECT,
    )
    assert doc.possession["right"] == [] and doc.possession_sources["right"].sources == "none"


def test_a_version_1_file_still_reads_with_the_version_2_defaults(tmp_path: Path) -> None:
    """A ``streams.json`` written before composition (schema_version 1, no version 2 keys) reads; its rows
    have no composition, partner or flags and an unknown confidence, the top-level lists are empty."""
    doc = streams_document(4, "ep-4", 30.0, 75, _streams())
    v1 = json.loads(json.dumps(doc))
    v1["schema_version"] = 1
    for key in ("objects", "holders", "consistency"):
        del v1[key]
    for rows in v1["streams"].values():
        for row in rows:
            for key in ("composition", "role", "partner", "flags", "confidence", "confidence_reasons"):
                del row[key]
    path = tmp_path / "streams.json"
    path.write_text(json.dumps(v1), encoding="utf-8")
    read = read_streams(path)
    assert read.schema_version == 1
    assert (read.objects, read.holders, read.consistency) == ([], [], {})
    right = read.streams["right"][0]
    assert (right.composition, right.role, right.partner, right.flags, right.confidence) == (None, None, None, [], None)
    rows = rows_from_file(read)
    assert [(r.kind, r.object, r.partner, r.flags) for r in rows["right"]] == [("grasp", "cup", None, ())]


def test_version_2_composition_fields_round_trip(tmp_path: Path) -> None:
    from phaselabel.aggregate.graph import HolderSpan, ObjectName, PossessionGraph

    streams = _streams()
    streams["right"] = [
        replace(
            streams["right"][0],
            composition="handover",
            role="receive",
            partner=("left", 0),
            flags=("name-change",),
            confidence=0.61234,
            confidence_reasons=("samples:verb 2/3",),
        )
    ]
    graph = PossessionGraph(
        objects=(ObjectName("cup", ("mug",)),),
        spans=(HolderSpan("cup", "right", 50, 75, 1.666667, 2.5),),
        inventory_source="task-text",
        consistency={"name-change": 1},
    )
    path = write_streams(tmp_path / "streams.json", 4, "ep-4", 30.0, 75, streams, graph=graph)
    raw = json.loads(path.read_text(encoding="utf-8"))
    assert raw["objects"] == [{"name": "cup", "synonyms": ["mug"]}]
    assert raw["holders"] == [
        {"object": "cup", "holder": "right", "start_frame": 50, "end_frame": 75, "start_s": 1.666667, "end_s": 2.5}
    ]
    assert (raw["consistency"], raw["inventory_source"]) == ({"name-change": 1}, "task-text")
    row = raw["streams"]["right"][0]
    assert row["partner"] == {"stream": "left", "index": 0}
    assert row["confidence"] == 0.6123
    back = rows_from_file(read_streams(path))["right"][0]
    assert (back.composition, back.role, back.partner) == ("handover", "receive", ("left", 0))
    assert back.flags == ("name-change",)
    assert (back.confidence, back.confidence_reasons) == (0.6123, ("samples:verb 2/3",))


def test_absent_streams_are_listed_in_stream_order_and_read_back(tmp_path: Path) -> None:
    doc = streams_document(4, "ep-4", 30.0, 75, _streams(), absent=["left", "base"])
    assert doc["absent"] == ["base", "left"]
    assert list(doc).index("absent") == list(doc).index("consistency") + 1
    assert streams_document(4, "ep-4", 30.0, 75, _streams())["absent"] == []
    path = write_streams(tmp_path / "streams.json", 4, "ep-4", 30.0, 75, _streams(), absent=("left",))
    assert json.loads(path.read_text(encoding="utf-8"))["absent"] == ["left"]
    assert read_streams(path).absent == ["left"]
    with pytest.raises(ValueError, match=r"^absent names no stream: 'torso' \(streams: base, left, right\)$"):
        streams_document(0, "e", 10.0, 5, _streams(), absent=["left", "torso"])
    with pytest.raises(ValueError, match=r"^extra may not replace absent$"):
        streams_document(0, "e", 10.0, 5, _streams(), extra={"absent": ["left"]})


def test_a_file_without_absent_reads_as_every_stream_present(tmp_path: Path) -> None:
    doc = json.loads(json.dumps(streams_document(4, "ep-4", 30.0, 75, _streams(), absent=["base"])))
    del doc["absent"]
    path = tmp_path / "streams.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    read = read_streams(path)
    assert read.absent == [] and "absent" not in read.model_dump(exclude_unset=True)
    doc["schema_version"] = 1
    path.write_text(json.dumps(doc), encoding="utf-8")
    assert read_streams(path).absent == []
    doc["absent"] = ["torso"]
    path.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(PhaselabelError, match="absent"):
        read_streams(path)


def test_labels_know_the_streams_a_one_armed_robot_lacks() -> None:
    fixture = Path(__file__).parents[1] / "fixtures" / "lerobot-v3-so101-record-test"
    source = phaselabel.open_source(str(fixture))
    labels = phaselabel.label(source.load(source.indices()[0]))
    assert labels.absent == ("base", "left")
    doc = streams_document(
        labels.episode_index, labels.episode_id, labels.fps, labels.n_frames, labels.streams, absent=labels.absent
    )
    assert doc["absent"] == ["base", "left"]
    assert phaselabel.label(hand_pick_episode()).absent == ("base",)  # two hands, no base
    assert phaselabel.label(generate("pick_place", seed=0, fps=15.0).episode).absent == ()
