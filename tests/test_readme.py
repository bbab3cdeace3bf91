"""The README's layout table names exactly the package's top-level modules and folders."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "phaselabel"
#: Package entries the layout table need not name (package plumbing and bundled data).
UNLISTED = {"__init__.py", "__main__.py", "py.typed", "data", "__pycache__"}


def _layout_table() -> list[str]:
    """The rows of the README's layout table (header and separator left out)."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start = text.index("| where | what |", text.index("Layout (the pipeline is visible from"))
    return text[start : text.index("\n\n", start)].splitlines()[2:]


def _layout_entries() -> set[str]:
    entries: set[str] = set()
    for line in _layout_table():
        first = line.split("|")[1]
        entries |= {name.rstrip("/") for name in re.findall(r"`([^`]+)`", first)}
    return entries


def test_the_layout_table_matches_the_package_tree() -> None:
    listed = _layout_entries()
    present = {p.name.removesuffix("/") for p in PACKAGE.iterdir()} - UNLISTED
    assert sorted(listed - present) == [], "the README names modules that do not exist"
    assert sorted(present - listed) == [], "the README's layout table misses modules"


def test_every_file_a_layout_row_names_in_a_folder_exists() -> None:
    missing = []
    for line in _layout_table():
        cells = line.split("|")
        folders = [f.rstrip("/") for f in re.findall(r"`([^`]+/)`", cells[1])]
        if len(folders) != 1:
            continue
        for name in re.findall(r"`([a-z_]+\.py)`", cells[2]):
            if not list((PACKAGE / folders[0]).rglob(name)):
                missing.append(f"{folders[0]}/{name}")
    assert missing == []
