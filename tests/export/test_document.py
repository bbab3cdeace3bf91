"""Every artifact reader turns every kind of bad file into a PhaselabelError that names the file and field."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from phaselabel.errors import PhaselabelError
from phaselabel.export.phases import read_phases
from phaselabel.export.reasoning import read_reasoning
from phaselabel.export.streams import read_streams

READERS: list[tuple[str, Callable[[Path], Any], dict[str, int]]] = [
    ("phases.json", read_phases, {"schema_version": 1}),
    ("reasoning.json", read_reasoning, {"schema_version": 1, "answer_schema_version": 1}),
    ("streams.json", read_streams, {"schema_version": 2}),
]
#: What each reader says it reads.
READS = {"phases.json": "1", "reasoning.json": "1", "streams.json": "1 and 2"}


@pytest.mark.parametrize(("name", "reader", "versions"), READERS)
def test_a_missing_field_is_a_phaselabel_error_naming_it(
    tmp_path: Path, name: str, reader: Callable[[Path], Any], versions: dict[str, int]
) -> None:
    path = tmp_path / name
    path.write_text(json.dumps({**versions, "episode_index": "seven"}))
    with pytest.raises(
        PhaselabelError, match=rf"{name}: invalid {name}: episode_index: Input should be a valid integer"
    ):
        reader(path)


@pytest.mark.parametrize(("name", "reader", "versions"), READERS)
def test_other_versions_non_objects_and_broken_json_are_phaselabel_errors(
    tmp_path: Path, name: str, reader: Callable[[Path], Any], versions: dict[str, int]
) -> None:
    path = tmp_path / name
    path.write_text(json.dumps({**versions, "schema_version": 99}))
    reads = READS[name]
    with pytest.raises(PhaselabelError, match=rf"schema_version 99 is not supported \(this phaselabel reads {reads}\)"):
        reader(path)
    path.write_text("[1, 2]")
    with pytest.raises(PhaselabelError, match=rf"{name} must hold a JSON object, got list"):
        reader(path)
    path.write_text("{not json")
    with pytest.raises(PhaselabelError, match=rf"cannot read {name}: Expecting property name"):
        reader(path)
    with pytest.raises(PhaselabelError, match=rf"cannot read {name}: .*No such file"):
        reader(tmp_path / "missing" / name)
