"""The Label Studio round trip, against the JSON Label Studio documents and writes.

Formats followed (Label Studio's own docs and code): ``docs/source/tags/timelinelabels.md`` (result
``{"value": {"ranges": [{"start": 3, "end": 5}], "timelinelabels": ["Moving"]}}``, ``type`` ``timelinelabels``),
the TimelineRegion model (``ranges`` of whole frames, a one-frame region has ``start == end``; video frames
count from 1) and ``docs/source/includes/task_format.md`` (the JSON export: tasks with ``id``, ``data``,
``annotations[]`` with ``id``, ``result``, ``was_cancelled``, ``ground_truth``, ``created_at``, ``updated_at``,
``lead_time``, ``task``, ``completed_by``, and ``predictions[]``). The export below is built the way Label
Studio writes it after an annotator opened each task, took over the predictions and submitted.
"""

from __future__ import annotations

import copy
import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from phaselabel.aggregate.rows import ARM_KINDS
from phaselabel.errors import PhaselabelError
from phaselabel.export.labelstudio import (
    LOCAL_FILES_PREFIX,
    export_tasks,
    import_annotations,
    labeling_config,
    region_frames,
    row_range,
    video_url,
)
from phaselabel.export.media import episode_videos
from phaselabel.export.streams import read_streams

FPS = 15.0


@dataclass(frozen=True)
class Labelled:
    dataset: Path
    labels: Path
    n_frames_0: int


@pytest.fixture(scope="module")
def labelled(tmp_path_factory: pytest.TempPathFactory) -> Labelled:
    """Two synthetic episodes as a LeRobot v3.0 dataset sharing one mp4 per camera, labelled offline."""
    from phaselabel.batch.executors import InlineExecutor
    from phaselabel.datasets import synthetic
    from phaselabel.datasets.source import open_source
    from phaselabel.reason.backends.kinematic import KinematicBackend
    from phaselabel.run import label_dataset
    from phaselabel.testing.lerobot_writer import write_lerobot

    root = tmp_path_factory.mktemp("labelstudio")
    items = [
        synthetic.generate("pick_place", seed=0, fps=FPS, episode_index=0),
        synthetic.generate("handover", seed=1, fps=FPS, episode_index=1),
    ]
    ds = write_lerobot(items, root / "ds", version="v3.0", episodes_per_file=2, video_size=(32, 32))
    source = open_source(str(ds), profile="galaxea")
    summary = label_dataset(
        source, root / "labels", indices=[0, 1], backend=KinematicBackend(), figures=False, executor=InlineExecutor()
    )
    assert summary.to_dict()["episodes_done"] == 2
    return Labelled(dataset=ds, labels=root / "labels", n_frames_0=items[0].episode.n_frames)


def _export(labelled: Labelled, out: Path) -> list[dict[str, Any]]:
    from phaselabel.datasets.source import open_source

    source = open_source(str(labelled.dataset), profile="galaxea")
    tasks_path, config_path, n = export_tasks(labelled.labels, source, out, document_root=str(labelled.dataset.parent))
    assert (tasks_path, config_path, n) == (out, out.with_suffix(".xml"), 2)
    tasks: list[dict[str, Any]] = json.loads(out.read_text(encoding="utf-8"))
    return tasks


def _as_label_studio_exports(tasks: list[dict[str, Any]], completed_by: object = 7) -> list[dict[str, Any]]:
    """What Label Studio's JSON export holds once each task was annotated by taking over its prediction."""
    out = []
    for n, task in enumerate(tasks, start=1):
        result = copy.deepcopy(task["predictions"][0]["result"])
        out.append(
            {
                "id": 100 + n,
                "annotations": [
                    {
                        "id": 500 + n,
                        "completed_by": completed_by,
                        "result": result,
                        "was_cancelled": False,
                        "ground_truth": False,
                        "created_at": "2026-03-09T21:52:49.513742Z",
                        "updated_at": "2026-03-09T22:16:08.746926Z",
                        "draft_created_at": None,
                        "lead_time": 40.2,
                        "prediction": {},
                        "result_count": len(result),
                        "unique_id": f"u-{n}",
                        "import_id": None,
                        "last_action": None,
                        "task": 100 + n,
                        "project": 83,
                        "updated_by": completed_by,
                        "parent_prediction": 900 + n,
                        "parent_annotation": None,
                        "last_created_by": None,
                    }
                ],
                "file_upload": None,
                "drafts": [],
                "predictions": [900 + n],
                "data": task["data"],
                "meta": {},
                "created_at": "2026-03-09T21:50:00.000000Z",
                "updated_at": "2026-03-09T22:16:08.746926Z",
                "inner_id": n,
                "total_annotations": 1,
                "cancelled_annotations": 0,
                "total_predictions": 1,
                "comment_count": 0,
                "unresolved_comment_count": 0,
                "last_comment_updated_at": None,
                "project": 83,
                "updated_by": completed_by,
                "comment_authors": [],
            }
        )
    return out


def test_frame_ranges_are_one_based_and_inclusive() -> None:
    assert row_range(0, 10) == {"start": 1, "end": 10}
    assert row_range(5, 6, frame_offset=100) == {"start": 106, "end": 106}  # one frame: start == end
    assert region_frames({"start": 106, "end": 106}, frame_offset=100) == (5, 6)
    assert region_frames(row_range(17, 42, frame_offset=3), frame_offset=3) == (17, 42)
    with pytest.raises(PhaselabelError, match="start <= end"):
        region_frames({"start": 5, "end": 4})
    with pytest.raises(PhaselabelError, match="whole frames"):
        region_frames({"start": 1.5, "end": 4})


def test_video_url(tmp_path: Path) -> None:
    video = tmp_path / "ds" / "videos" / "a b.mp4"
    assert video_url(video, document_root=str(tmp_path)) == LOCAL_FILES_PREFIX + "ds/videos/a%20b.mp4"
    assert video_url(video, url_prefix="http://127.0.0.1:8081/", document_root=str(tmp_path / "ds")) == (
        "http://127.0.0.1:8081/videos/a%20b.mp4"
    )
    assert video_url(video) == LOCAL_FILES_PREFIX + video.resolve().as_posix().lstrip("/").replace(" ", "%20")
    with pytest.raises(PhaselabelError, match="not inside the document root"):
        video_url(video, document_root=str(tmp_path / "elsewhere"))


def test_labeling_config_has_a_timeline_per_stream_with_its_kinds() -> None:
    root = ET.fromstring(labeling_config())
    assert root.tag == "View"
    (video,) = root.findall("Video")
    assert video.attrib == {"name": "video", "value": "$video", "frameRate": "$fps", "timelineHeight": "200"}
    controls = root.findall("TimelineLabels")
    assert [(c.get("name"), c.get("toName")) for c in controls] == [
        ("base", "video"),
        ("left", "video"),
        ("right", "video"),
    ]
    kinds = {c.get("name"): [label.get("value") for label in c.findall("Label")] for c in controls}
    assert kinds == {"base": ["navigate", "turn", "idle"], "left": list(ARM_KINDS), "right": list(ARM_KINDS)}


def test_export_writes_the_video_and_every_row_as_a_prediction(labelled: Labelled, tmp_path: Path) -> None:
    out = tmp_path / "tasks.json"
    tasks = _export(labelled, out)
    assert ET.fromstring(out.with_suffix(".xml").read_text(encoding="utf-8")).tag == "View"
    from phaselabel.datasets.source import open_source

    source = open_source(str(labelled.dataset), profile="galaxea")
    offsets = [0, labelled.n_frames_0]  # the second episode starts after the first in the shared file
    for index, task in enumerate(tasks):
        doc = read_streams(labelled.labels / f"episode_{index:06d}" / "streams.json")
        extra = doc.model_extra or {}
        episode = source.load(index)
        head = episode_videos(episode)[0]
        episode.close()
        assert head.camera == "head"
        rel = head.path.relative_to(labelled.dataset.parent.resolve()).as_posix()
        assert task["data"] == {
            "video": LOCAL_FILES_PREFIX + rel,
            "dataset": source.name,
            "episode_index": index,
            "episode_id": extra["episode_id"],
            "fps": FPS,
            "n_frames": extra["n_frames"],
            "frame_offset": offsets[index],
            "camera": "head",
        }
        (prediction,) = task["predictions"]
        assert prediction["model_version"].startswith("phaselabel ")
        expected = [
            {
                "id": f"{stream}-{k}",
                "from_name": stream,
                "to_name": "video",
                "type": "timelinelabels",
                "origin": "prediction",
                "value": {
                    "ranges": [{"start": r.start_frame + 1 + offsets[index], "end": r.end_frame + offsets[index]}],
                    "timelinelabels": [r.kind],
                },
            }
            for stream, rows in doc.streams.items()
            for k, r in enumerate(rows)
        ]
        assert prediction["result"] == expected and len(expected) > 3


def test_an_unchanged_annotation_gives_the_source_rows(labelled: Labelled, tmp_path: Path) -> None:
    exported = tmp_path / "export.json"
    exported.write_text(json.dumps(_as_label_studio_exports(_export(labelled, tmp_path / "tasks.json"))), "utf-8")
    summary = import_annotations(exported, labelled.labels, tmp_path / "corrected")
    assert summary.changed == {0: [], 1: []} and summary.removed == {0: 0, 1: 0} and summary.unannotated == []
    for index in (0, 1):
        name = f"episode_{index:06d}/streams.json"
        source = json.loads((labelled.labels / name).read_text(encoding="utf-8"))
        corrected = json.loads((tmp_path / "corrected" / name).read_text(encoding="utf-8"))
        assert corrected.pop("correction") == {
            "tool": "labelstudio",
            "task_id": 101 + index,
            "export": "export.json",
            "annotation_id": 501 + index,
            "annotator": "7",
            "changed": {"base": [], "left": [], "right": []},
            "removed": 0,
        }
        assert corrected == source
        read_streams(tmp_path / "corrected" / name)  # valid for the schema's own reader
    assert (tmp_path / "corrected" / "labels.jsonl").read_text("utf-8") == (labelled.labels / "labels.jsonl").read_text(
        "utf-8"
    )


def _adjacent(rows: list[dict[str, Any]]) -> int:
    """Index k of two touching rows k, k+1 each longer than 6 frames."""
    for k in range(len(rows) - 1):
        a, b = rows[k], rows[k + 1]
        if (
            a["end_frame"] == b["start_frame"]
            and a["end_frame"] - a["start_frame"] > 6
            and b["end_frame"] - b["start_frame"] > 6
        ):
            return k
    raise AssertionError("no two touching rows")


def test_a_moved_boundary_and_a_changed_kind_change_exactly_those_rows(labelled: Labelled, tmp_path: Path) -> None:
    tasks = _export(labelled, tmp_path / "tasks.json")
    export = _as_label_studio_exports(tasks, completed_by={"id": 3, "email": "ann@example.com"})
    source = json.loads((labelled.labels / "episode_000001/streams.json").read_text(encoding="utf-8"))
    streams = source["streams"]
    arm = max(("left", "right"), key=lambda s: len(streams[s]))
    k = _adjacent(streams[arm])
    result = export[1]["annotations"][0]["result"]
    by_id = {r["id"]: r for r in result}
    # the annotator drags the boundary between rows k and k+1 three frames later, and relabels the first base row
    for rid, key in ((f"{arm}-{k}", "end"), (f"{arm}-{k + 1}", "start")):
        by_id[rid]["value"]["ranges"][0][key] += 3
        by_id[rid]["origin"] = "prediction-changed"
    base_kind = streams["base"][0]["kind"]
    new_kind = "turn" if base_kind != "turn" else "navigate"
    by_id["base-0"]["value"]["timelinelabels"] = [new_kind]
    by_id["base-0"]["origin"] = "prediction-changed"
    # a newer annotation that was skipped is not read
    skipped = copy.deepcopy(export[1]["annotations"][0])
    skipped.update(id=999, was_cancelled=True, result=[], updated_at="2026-03-10T00:00:00.000000Z")
    export[1]["annotations"].append(skipped)
    path = tmp_path / "export.json"
    path.write_text(json.dumps(export), encoding="utf-8")

    summary = import_annotations(path, labelled.labels, tmp_path / "corrected")
    assert summary.changed == {0: [], 1: [("base", 0), (arm, k), (arm, k + 1)]}
    corrected = json.loads((tmp_path / "corrected/episode_000001/streams.json").read_text(encoding="utf-8"))
    assert corrected["correction"]["annotator"] == "ann@example.com"
    assert corrected["correction"]["changed"] == {"base": [0], arm: [k, k + 1], ({"left", "right"} - {arm}).pop(): []}
    human = "human:ann@example.com"
    fps = source["fps"]
    for stream, rows in streams.items():
        got = corrected["streams"][stream]
        assert len(got) == len(rows)
        for j, (old, new) in enumerate(zip(rows, got, strict=True)):
            if (stream, j) == ("base", 0):
                assert new == {**old, "kind": new_kind, "provenance": [*old["provenance"], human]}
            elif (stream, j) in ((arm, k), (arm, k + 1)):
                key = "end_frame" if j == k else "start_frame"
                frame = old[key] + 3
                moved = {**old, key: frame, key.replace("frame", "s"): round(frame / fps, 6)}
                pool = [e for r in rows for e in r["gripper_events"]]
                moved["gripper_events"] = [e for e in pool if moved["start_frame"] <= e["frame"] < moved["end_frame"]]
                assert new == {**moved, "provenance": [*old["provenance"], human]}
            else:
                assert new == old and not any(p.startswith("human:") for p in new["provenance"])
    # the untouched episode is the source, byte for byte apart from the correction record
    zero = json.loads((tmp_path / "corrected/episode_000000/streams.json").read_text(encoding="utf-8"))
    zero.pop("correction")
    assert zero == json.loads((labelled.labels / "episode_000000/streams.json").read_text(encoding="utf-8"))


def test_a_deleted_region_drops_its_row_and_a_new_one_adds_a_row(labelled: Labelled, tmp_path: Path) -> None:
    tasks = _export(labelled, tmp_path / "tasks.json")
    export = _as_label_studio_exports(tasks)
    source = json.loads((labelled.labels / "episode_000000/streams.json").read_text(encoding="utf-8"))
    result = export[0]["annotations"][0]["result"]
    last = len(source["streams"]["base"]) - 1
    result[:] = [r for r in result if r["id"] != f"base-{last}"]
    row = source["streams"]["base"][last]
    result.append(
        {
            "id": "Xy7_aB91IS",  # Label Studio's own region id
            "from_name": "base",
            "to_name": "video",
            "type": "timelinelabels",
            "origin": "manual",
            "value": {"ranges": [row_range(row["start_frame"], row["end_frame"])], "timelinelabels": ["turn"]},
        }
    )
    path = tmp_path / "export.json"
    path.write_text(json.dumps(export), encoding="utf-8")
    summary = import_annotations(path, labelled.labels, tmp_path / "corrected")
    expected = {**row, "kind": "turn", "provenance": [*row["provenance"], "human:7"]}
    if row["kind"] == "turn":  # same range and kind: the region is the row again
        expected = row
    got = json.loads((tmp_path / "corrected/episode_000000/streams.json").read_text(encoding="utf-8"))
    assert got["streams"]["base"][last] == expected
    assert summary.removed[0] == (0 if row["kind"] == "turn" else 1)


def test_a_task_without_annotation_is_kept_and_bad_exports_are_clear_errors(labelled: Labelled, tmp_path: Path) -> None:
    tasks = _export(labelled, tmp_path / "tasks.json")
    export = _as_label_studio_exports(tasks)
    export[0]["annotations"] = []
    path = tmp_path / "export.json"
    path.write_text(json.dumps(export), encoding="utf-8")
    summary = import_annotations(path, labelled.labels, tmp_path / "corrected")
    assert summary.unannotated == [0]
    path.write_text(json.dumps({"tasks": []}), encoding="utf-8")
    with pytest.raises(PhaselabelError, match="list of tasks"):
        import_annotations(path, labelled.labels, tmp_path / "c2")
    path.write_text(json.dumps([{"id": 5, "data": {"video": "x"}}]), encoding="utf-8")
    with pytest.raises(PhaselabelError, match=r"task 5 has no data\.episode_index"):
        import_annotations(path, labelled.labels, tmp_path / "c2")
    path.write_text(json.dumps([{"id": 5, "data": {"episode_index": 42}}]), encoding="utf-8")
    with pytest.raises(PhaselabelError, match=r"episode 42 has no streams\.json"):
        import_annotations(path, labelled.labels, tmp_path / "c2")
    assert not (tmp_path / "c2").exists()
