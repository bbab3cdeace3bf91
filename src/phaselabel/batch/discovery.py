"""Finding the datasets under a root folder (e.g. the 227 Galaxea task folders) for one run over all of them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from phaselabel.errors import DatasetError

__all__ = ["DiscoveredDataset", "discover_datasets"]


@dataclass(frozen=True)
class DiscoveredDataset:
    """A dataset folder found below a root.

    Attributes:
        name: its path relative to the root, with ``/`` separators (also its output sub-folder).
        path: the folder to open.
        kind: ``lerobot`` (has ``meta/info.json``) or ``rlds`` (a TFDS build with ``dataset_info.json``).
    """

    name: str
    path: Path
    kind: Literal["lerobot", "rlds"]


def _kind(folder: Path) -> Literal["lerobot", "rlds"] | None:
    if (folder / "meta" / "info.json").is_file():
        return "lerobot"
    if (folder / "dataset_info.json").is_file():
        return "rlds"
    return None


def discover_datasets(root: str | Path, *, max_depth: int = 4) -> list[DiscoveredDataset]:
    """Every LeRobot or RLDS dataset folder at or below ``root``, sorted by name.

    A dataset folder is not searched further (its sub-folders are its own data). Hidden folders
    (``.cache``, ``.git``) are skipped.

    Args:
        root: the folder holding the datasets.
        max_depth: how many folder levels below ``root`` are searched.

    Returns:
        The datasets found, sorted by relative path (the root itself has name ``.``).

    Raises:
        DatasetError: ``root`` is not a folder, or holds no dataset.
    """
    base = Path(root)
    if not base.is_dir():
        raise DatasetError("not a folder; give the folder that holds the datasets", dataset=str(base))
    found: list[DiscoveredDataset] = []
    level = [base]
    for _ in range(max_depth + 1):
        deeper: list[Path] = []
        for folder in level:
            kind = _kind(folder)
            if kind is not None:
                found.append(DiscoveredDataset(folder.relative_to(base).as_posix(), folder, kind))
                continue
            deeper += sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith("."))
        level = deeper
    if not found:
        raise DatasetError(
            f"no dataset below this folder (looked {max_depth} levels deep for meta/info.json or dataset_info.json)",
            dataset=str(base),
        )
    return sorted(found, key=lambda d: d.name)
