from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

import phaselabel
from phaselabel.errors import PhaselabelError
from phaselabel.export.frame import FRAME_DTYPES
from phaselabel.export.streams import read_streams
from phaselabel.export.tables import CSV_COLUMNS

pd = pytest.importorskip("pandas")

DATASET = "synthetic:pick_place:0@15"


@pytest.fixture(scope="module")
def labels_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``label`` of one synthetic episode with the offline reasoner (labels.jsonl, labels.csv, streams.json)."""
    from phaselabel.reason.backends.kinematic import KinematicBackend
    from phaselabel.run import label_dataset

    out = tmp_path_factory.mktemp("frame") / "labels"
    source = phaselabel.open_source(DATASET)
    summary = label_dataset(source, out, indices=source.indices(), backend=KinematicBackend(), figures=False)
    assert summary.to_dict()["episodes_done"] == 1
    return out


def _expected(labels_dir: Path) -> list[dict[str, object]]:
    """The rows of every streams.json, field by field, as read_labels should give them."""
    out: list[dict[str, object]] = []
    for path in sorted(labels_dir.glob("episode_*/streams.json")):
        doc = read_streams(path)
        raw = json.loads(path.read_text(encoding="utf-8"))
        for stream, rows in raw["streams"].items():
            for row in rows:
                out.append({"episode_index": doc.episode_index, "stream": stream, "fps": raw["fps"], **row})
    return out


def test_dtypes_and_every_value(labels_dir: Path) -> None:
    df = phaselabel.read_labels(labels_dir)
    assert {c: str(t) for c, t in df.dtypes.items()} == FRAME_DTYPES
    assert list(df.columns) == list(FRAME_DTYPES)
    assert list(df["stream"].cat.categories) == ["base", "left", "right"]
    kinds = ["approach", "grasp", "hold", "release", "retract", "contact", "tool-use", "idle", "navigate", "turn"]
    assert list(df["kind"].cat.categories) == kinds
    assert list(df["event"].cat.categories) == ["ACQUIRE", "RELEASE", "OTHERS", "STABLE"]
    assert list(df["review_flag"].cat.categories) == ["wrong", "unsure"] and df["review_flag"].isna().all()
    assert list(df["dataset"].cat.categories) == [DATASET] and set(df["dataset"]) == {DATASET}
    expected = _expected(labels_dir)
    assert len(df) == len(expected) > 3
    for (_, got), want in zip(df.iterrows(), expected, strict=True):
        assert got["episode_index"] == want["episode_index"]
        assert got["stream"] == want["stream"]
        for key in ("start_frame", "end_frame", "kind", "verb", "event", "description", "start_s", "end_s", "fps"):
            assert got[key] == want[key], key
        assert got["duration_s"] == pytest.approx(float(want["end_s"]) - float(want["start_s"]))  # type: ignore[arg-type]
        for key in ("verbs", "phase_ids", "gripper_events", "provenance"):
            assert type(got[key]) is list and got[key] == want[key], key
        assert (got["object"] if got["object"] is not pd.NA else None) == want["object"]
        direction = got["direction"] if got["direction"] is not pd.NA else None
        assert direction == want.get("direction")


def test_without_labels_jsonl_the_streams_files_give_the_same_frame(labels_dir: Path, tmp_path: Path) -> None:
    copy = tmp_path / "labels"
    shutil.copytree(labels_dir, copy)
    (copy / "labels.jsonl").unlink()
    pd.testing.assert_frame_equal(phaselabel.read_labels(copy), phaselabel.read_labels(labels_dir))


def test_a_run_over_several_datasets_gives_each_its_rows(labels_dir: Path, tmp_path: Path) -> None:
    for name in ("a", "b"):
        shutil.copytree(labels_dir, tmp_path / "run" / name)
        (tmp_path / "run" / name / "manifest.json").unlink()
    df = phaselabel.read_labels(tmp_path / "run")
    n = len(phaselabel.read_labels(labels_dir))
    assert list(df["dataset"].cat.categories) == ["a", "b"]
    assert list(df["dataset"]) == ["a"] * n + ["b"] * n


def test_every_table_column_has_a_dtype() -> None:
    assert set(CSV_COLUMNS) <= set(FRAME_DTYPES)


def test_a_missing_or_empty_folder_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(PhaselabelError, match="does not exist"):
        phaselabel.read_labels(tmp_path / "nope")
    with pytest.raises(PhaselabelError, match="holds no labels"):
        phaselabel.read_labels(tmp_path)
