from __future__ import annotations

import json
from pathlib import Path

import pytest

from phaselabel._shared.atomic import atomic_write_json
from phaselabel.datasets.synthetic import generate
from phaselabel.errors import PhaselabelError
from phaselabel.export import phases_document, read_phases, write_phases
from phaselabel.segment import segment_episode


def test_phases_json_round_trip_has_the_contract_fields(tmp_path: Path) -> None:
    seg = segment_episode(generate("navigate_then_pick", seed=2).episode)
    path = write_phases(tmp_path / "phases.json", seg)
    doc = read_phases(path)
    raw = json.loads(path.read_text())
    assert set(raw) >= {"schema_version", "episode_index", "fps", "n_frames", "phases", "events"}
    assert set(raw["phases"][0]) >= {
        "index",
        "start_frame",
        "end_frame",
        "start_s",
        "end_s",
        "label",
        "context",
        "events",
    }
    assert [p.label for p in doc.phases] == [p.label for p in seg.phases]
    assert [(e.arm, e.kind, e.frame) for e in doc.events] == [(e.arm, e.kind, e.frame) for e in seg.events]
    assert raw == phases_document(seg)
    nav = [p for p in raw["phases"] if p["label"] == "NAV"]
    assert nav and all("direction" in p["motion"]["base"] for p in nav)


def test_unknown_schema_version_is_refused(tmp_path: Path) -> None:
    atomic_write_json(tmp_path / "phases.json", {"schema_version": 99})
    with pytest.raises(PhaselabelError, match="schema_version 99 is not supported"):
        read_phases(tmp_path / "phases.json")


def test_atomic_write_leaves_no_temporary_files(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "a.json"
    atomic_write_json(target, {"a": 1})
    atomic_write_json(target, {"a": 2})
    assert json.loads(target.read_text()) == {"a": 2}
    assert [p.name for p in target.parent.iterdir()] == ["a.json"]
