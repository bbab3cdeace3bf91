"""Every file a run writes gets the mode the umask gives (not mkstemp's 0600), so others can read the labels."""

from __future__ import annotations

import os
import stat
from collections.abc import Iterator
from pathlib import Path

import pytest

from phaselabel._shared.atomic import atomic_write_text, new_file_mode
from phaselabel.batch.executors import InlineExecutor
from phaselabel.datasets.source import open_source
from phaselabel.reason.backends.kinematic import KinematicBackend
from phaselabel.run import label_dataset


@pytest.fixture
def umask() -> Iterator[None]:
    old = os.umask(0o022)
    try:
        yield
    finally:
        os.umask(old)


def _modes(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): stat.S_IMODE(p.stat().st_mode) for p in root.rglob("*") if p.is_file()}


def test_a_label_run_writes_every_file_0644_under_umask_022(tmp_path: Path, umask: None) -> None:
    source = open_source("synthetic:pick_place:0@15")
    label_dataset(source, tmp_path, indices=[0], backend=KinematicBackend(), executor=InlineExecutor())
    modes = _modes(tmp_path)
    assert {"episode_000000/streams.json", "episode_000000/phases.png", "labels.csv", "run_summary.json"} <= set(modes)
    assert {name: mode for name, mode in modes.items() if mode != 0o644} == {}


def test_the_mode_follows_a_stricter_umask(tmp_path: Path, umask: None) -> None:
    os.umask(0o077)
    assert new_file_mode() == 0o600
    atomic_write_text(tmp_path / "private.txt", "x")
    os.umask(0o002)
    assert new_file_mode() == 0o664
    atomic_write_text(tmp_path / "group.txt", "x")
    assert _modes(tmp_path) == {"private.txt": 0o600, "group.txt": 0o664}
