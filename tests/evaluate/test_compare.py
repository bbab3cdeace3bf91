from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from phaselabel.config import SegmentConfig
from phaselabel.datasets.source import open_source
from phaselabel.datasets.synthetic import benchmark_suite, generate
from phaselabel.episode import ReferenceAnnotation
from phaselabel.errors import ConfigError, PhaselabelError
from phaselabel.evaluate.compare import (
    CompareConfig,
    Reference,
    class_accuracy,
    compare_episode,
    compare_labels,
    reference_from_annotations,
    write_compare,
)
from phaselabel.evaluate.suite import score_segmentation
from phaselabel.export.phases import PhasesFile
from phaselabel.export.streams import StreamsFile
from phaselabel.layout import episode_dir
from phaselabel.run import segment_dataset

REPO = Path(__file__).resolve().parents[2]
FPS = 10.0
TS = np.arange(100, dtype=np.float64) / FPS


def _phases(starts: list[int], n_frames: int = 100, arm_states: list[str] | None = None) -> PhasesFile:
    ends = [*starts[1:], n_frames]
    states = arm_states or ["STABLE"] * len(starts)
    return PhasesFile.model_validate(
        {
            "schema_version": 1,
            "episode_index": 0,
            "fps": FPS,
            "n_frames": n_frames,
            "events": [],
            "phases": [
                {
                    "index": i,
                    "start_frame": s,
                    "end_frame": e,
                    "start_s": s / FPS,
                    "end_s": e / FPS,
                    "label": st if st != "STABLE" else "STABLE",
                    "arm_state": st,
                    "base_label": "STABLE",
                    "context": [],
                    "events": [],
                }
                for i, (s, e, st) in enumerate(zip(starts, ends, states, strict=True))
            ],
        }
    )


def _row(start: int, end: int, kind: str) -> dict[str, Any]:
    return {
        "start_frame": start,
        "end_frame": end,
        "start_s": start / FPS,
        "end_s": end / FPS,
        "kind": kind,
        "verb": kind,
        "object": None,
        "event": "OTHERS",
        "description": "",
        "phase_ids": [],
        "gripper_events": [],
        "provenance": [],
    }


def _streams(rows: dict[str, list[tuple[int, int, str]]]) -> StreamsFile:
    return StreamsFile.model_validate(
        {"schema_version": 1, "episode_index": 0, "streams": {k: [_row(*r) for r in v] for k, v in rows.items()}}
    )


def test_boundaries_against_annotations_by_hand() -> None:
    annotations = [
        ReferenceAnnotation(start_s=0.0, end_s=2.3, text="a"),
        ReferenceAnnotation(start_s=2.3, end_s=6.0, text="b"),
        ReferenceAnnotation(start_s=6.0, end_s=7.6, text="c"),
        ReferenceAnnotation(start_s=7.6, end_s=10.0, text="d"),
        ReferenceAnnotation(start_s=0.0, end_s=10.0, text="whole task", level="task"),  # another layer: ignored
    ]
    ref = reference_from_annotations(annotations, duration_s=10.0, timestamps=TS)
    assert ref.boundaries_s == (2.3, 6.0, 7.6)
    result = compare_episode(_phases([0, 20, 50, 80, 95]), None, ref)  # boundaries 2, 5, 8, 9.5 s
    p05, p10 = result.phases[0.5], result.phases[1.0]
    assert (p05.matched, p05.n_pred, p05.n_true) == (2, 4, 3)
    assert p05.precision == pytest.approx(0.5) and p05.recall == pytest.approx(2 / 3)
    assert (p10.matched, p10.precision, p10.recall) == (3, pytest.approx(0.75), pytest.approx(1.0))
    assert result.phases_hausdorff_s == pytest.approx(1.9)  # 9.5 s is 1.9 s from 7.6 s
    assert result.phase_iou == {} and result.accuracy == {}  # annotations carry no per-stream truth
    # a gap between annotations makes both its edges boundaries
    gappy = reference_from_annotations(
        [ReferenceAnnotation(start_s=1.0, end_s=3.0, text="x"), ReferenceAnnotation(start_s=4.0, end_s=10.0, text="y")],
        duration_s=10.0,
        timestamps=TS,
    )
    assert gappy.boundaries_s == (1.0, 3.0, 4.0)


def test_rows_against_truth_by_hand() -> None:
    ref = Reference(
        kind="truth",
        boundaries_s=(3.0, 6.0),
        stream_boundaries_s={"left": (3.0, 6.0), "right": (), "base": ()},
        timestamps=TS,
        activity={"left": TS >= 3.0, "right": np.zeros(100, bool), "base": np.zeros(100, bool)},
        labels={
            "left": [
                {"start_s": 0.0, "end_s": 3.0, "label": "idle"},
                {"start_s": 3.0, "end_s": 6.0, "label": "approach"},
                {"start_s": 6.0, "end_s": 10.0, "label": "hold"},
            ],
            "right": [{"start_s": 0.0, "end_s": 10.0, "label": "idle"}],
            "base": [{"start_s": 0.0, "end_s": 10.0, "label": "idle"}],
        },
    )
    streams = _streams(
        {
            "left": [(0, 20, "idle"), (20, 60, "approach"), (60, 100, "grasp")],
            "right": [(0, 100, "idle")],
            "base": [(0, 50, "idle"), (50, 100, "navigate")],
        }
    )
    phases = _phases([0, 20, 60], arm_states=["STABLE", "LEFT", "BOTH"])
    r = compare_episode(phases, streams, ref)
    assert r.accuracy["left"] == pytest.approx(0.5)  # 20 idle + 30 approach frames right of 100
    assert r.row_iou["left"] == pytest.approx(70 / 80)
    assert r.rows["left"][0.5].matched == 1 and r.rows["left"][1.0].matched == 2
    assert r.rows_hausdorff_s["left"] == pytest.approx(1.0)
    assert r.accuracy["base"] == pytest.approx(0.5) and r.row_iou["base"] == 0.0  # navigate -> NAV != idle
    assert r.rows["base"][1.0].f1 == 0.0 and math.isinf(r.rows_hausdorff_s["base"])
    assert r.accuracy["right"] == 1.0 and r.row_iou["right"] == 1.0 and r.rows_hausdorff_s["right"] == 0.0
    assert r.phase_iou["left"] == pytest.approx(70 / 80)  # phases 1 and 2 move the left arm: frames 20..99
    assert r.phase_iou["right"] == 0.0  # BOTH in 60..99, the right arm never moves
    assert r.phases[0.5].matched == 1 and r.phases[1.0].matched == 2


def test_class_accuracy_weights_time_and_skips_unlabelled_frames() -> None:
    ts = np.array([0.0, 1.0, 3.0])
    truth = [{"start_s": 0.0, "end_s": 10.0, "label": "A"}]
    rows = [{"start_s": 0.0, "end_s": 2.0, "kind": "A"}, {"start_s": 2.0, "end_s": 10.0, "kind": "B"}]
    assert class_accuracy(rows, truth, ts) == pytest.approx(3 / 5)  # frame weights 1, 2, 2
    assert class_accuracy(rows, [{"start_s": 0.0, "end_s": 0.5, "label": "A"}], ts) == 1.0
    assert class_accuracy(rows, [], ts) is None
    assert class_accuracy([], truth, ts) == 0.0  # uncovered frames are wrong
    assert class_accuracy([{"start_s": 0, "end_s": 9, "kind": "b"}], truth, ts, mapping={"b": "A"}) == 1.0


@settings(max_examples=40, deadline=None)
@given(st.lists(st.sampled_from("ab"), min_size=1, max_size=8), st.lists(st.sampled_from("ab"), min_size=1, max_size=8))
def test_class_accuracy_is_a_fraction_and_one_on_itself(pred: list[str], true: list[str]) -> None:
    def cover(labels: list[str], key: str) -> list[dict[str, Any]]:
        step = 10.0 / len(labels)
        return [{"start_s": i * step, "end_s": (i + 1) * step, key: lab} for i, lab in enumerate(labels)]

    acc = class_accuracy(cover(pred, "kind"), cover(true, "label"), TS)
    assert acc is not None and 0.0 <= acc <= 1.0
    assert class_accuracy(cover(true, "kind"), cover(true, "label"), TS) == 1.0


def test_synthetic_suite_equals_the_benchmark(tmp_path: Path) -> None:
    source = open_source("synthetic:suite")
    segment_dataset(source, tmp_path, indices=source.indices(), figures=False)
    report = compare_labels(tmp_path, "synthetic:suite")
    items = [generate(s, seed=seed, fps=fps) for s, seed, fps in benchmark_suite()]
    bench = score_segmentation(items, SegmentConfig())
    for margin in (0.5, 1.0):
        assert report.phase_total(margin) == bench.boundaries[margin]
    # phases.json carries the segmenter's own activity runs, so the IoU is the bench's too
    summary = report.summary()
    for stream in ("left", "right", "base"):
        assert summary["phase_iou"][stream] == pytest.approx(float(np.mean(bench.iou[stream])), abs=1e-12)
    # the truth.json files segment writes give the same totals without regenerating episodes
    from_files = compare_labels(tmp_path, "truth")
    assert [from_files.phase_total(m) for m in (0.5, 1.0)] == [report.phase_total(m) for m in (0.5, 1.0)]
    assert len(report.episodes) == len(items) == 66


def _truth_rows(labels: Any, fps: float) -> list[dict[str, Any]]:
    rows = []
    for iv in labels:
        kind = {"NAV": "navigate"}.get(iv.label, iv.label)
        r = _row(0, 1, kind)
        r.update(start_frame=round(iv.start_s * fps), end_frame=round(iv.end_s * fps), start_s=iv.start_s)
        r["end_s"] = iv.end_s
        rows.append(r)
    return rows


def test_rows_equal_to_the_truth_score_perfectly(tmp_path: Path) -> None:
    from phaselabel.evaluate.truth import truth_stream_labels

    source = open_source("synthetic:handover:2")
    segment_dataset(source, tmp_path, indices=[0], figures=False)
    truth = source.truth(0)
    # rows in the row vocabulary (approach+grasp -> grasp, release+retract -> release)
    labels = truth_stream_labels(truth)
    doc = {
        "schema_version": 1,
        "episode_index": 0,
        "streams": {s: _truth_rows(labels[s], truth.fps) for s in ("base", "left", "right")},
    }
    (episode_dir(tmp_path, 0) / "streams.json").write_text(json.dumps(doc))
    report = compare_labels(tmp_path, "synthetic:handover:2", config=CompareConfig(margins_s=(0.25, 1.0)))
    s = report.summary()
    assert s["accuracy"] == {"base": 1.0, "left": 1.0, "right": 1.0}
    assert s["row_iou"] == {"base": 1.0, "left": 1.0, "right": 1.0}
    for stream in ("left", "right"):
        # row times are frame times: within half a frame of the continuous true times
        assert s["rows"][stream]["0.25"]["f1"] == 1.0 and s["rows_hausdorff_s"][stream] <= 0.5 / truth.fps
    written = {p.name for p in write_compare(report, tmp_path / "cmp")}
    assert written == {"compare.json", "compare.csv", "compare.txt"}
    assert "rows: left" in (tmp_path / "cmp" / "compare.txt").read_text()
    assert (
        (tmp_path / "cmp" / "compare.csv").read_text().splitlines()[0].startswith("episode_index,item,precision_0.25s")
    )


def test_dataset_annotations_as_reference(tmp_path: Path) -> None:
    source = open_source("sample")
    segment_dataset(source, tmp_path, indices=[0], figures=False)
    report = compare_labels(tmp_path, "sample")
    (episode,) = report.episodes
    assert episode.reference == "annotations"
    ep = source.load(0)
    subtasks = [a for a in ep.reference if a.level == "subtask"]
    n_true = len({round(x, 9) for a in subtasks for x in (a.start_s, a.end_s)} - {0.0, round(ep.duration_s, 9)})
    assert episode.phases[1.0].n_true == n_true and 0 < episode.phases[1.0].matched <= n_true


def test_errors(tmp_path: Path) -> None:
    with pytest.raises(PhaselabelError, match="no episode_XXXXXX"):
        compare_labels(tmp_path, "synthetic:suite")
    source = open_source("synthetic:pick_place:0")
    segment_dataset(source, tmp_path, indices=[0], figures=False)
    with pytest.raises(PhaselabelError, match="n_frames"):
        compare_labels(tmp_path, "synthetic:kitchen:0")
    (episode_dir(tmp_path, 0) / "truth.json").write_text("{}")
    with pytest.raises(PhaselabelError, match=r"truth\.json"):
        compare_labels(tmp_path, "truth")
    with pytest.raises(ConfigError, match="margins_s"):
        CompareConfig(margins_s=(0.0,))
