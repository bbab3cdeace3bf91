"""Where a run's outputs live: a local folder, or any fsspec URL (``file://``, ``memory://``, ``s3://``, …).

The set of finished episodes is read from the store itself (``episode_*/streams.json`` that parse
as valid streams documents), so a crashed or pre-empted run resumes where it stopped. Local folders
use :mod:`pathlib` directly; URLs need ``fsspec`` (``pip install 'phaselabel[ray]'``) and the
filesystem's own package (e.g. ``s3fs``).
"""

from __future__ import annotations

import json
import os
from collections.abc import Collection, Iterator, Mapping
from pathlib import Path
from typing import Any

from phaselabel._shared.atomic import atomic_write_text
from phaselabel.errors import MissingExtraError, PhaselabelError
from phaselabel.export.document import parse_document
from phaselabel.export.phases import PHASES_SCHEMA_VERSION, PhasesFile, read_phases
from phaselabel.export.streams import STREAMS_SCHEMA_VERSION, StreamsFile, read_streams
from phaselabel.layout import PHASES_FILE, STREAMS_FILE, episode_dir_name, episode_index_of

__all__ = ["OutputStore", "is_url"]


def is_url(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a URL with a scheme (``file://…``, ``s3://…``) rather than a plain path."""
    return "://" in str(path)


def _fsspec() -> Any:
    try:
        import fsspec  # type: ignore[import-untyped]
    except ImportError as exc:  # pragma: no cover - fsspec comes with the ray extra
        raise MissingExtraError("fsspec", "ray") from exc
    return fsspec


class OutputStore:
    """A run's output folder, local or behind fsspec.

    Args:
        url: a local path, or an fsspec URL. ``file://`` URLs are treated as local paths.
    """

    def __init__(self, url: str | os.PathLike[str]) -> None:
        self.url = str(url)
        self._fs: Any = None
        self._root = ""
        self.local_path: Path | None = None
        if not is_url(self.url):
            self.local_path = Path(self.url)
            return
        fs, root = _fsspec().core.url_to_fs(self.url)
        protocols = fs.protocol if isinstance(fs.protocol, tuple) else (fs.protocol,)
        if "file" in protocols:
            self.local_path = Path(root)
            return
        self._fs, self._root = fs, root.rstrip("/")

    def __repr__(self) -> str:
        return f"OutputStore({self.url!r})"

    def _remote(self, rel: str) -> str:
        return f"{self._root}/{rel}"

    def episode_name(self, index: int) -> str:
        """The episode's folder name, ``episode_{index:06d}`` (design §7, :func:`phaselabel.run.episode_dir`)."""
        return episode_dir_name(index)

    def _listed(self, file_name: str = STREAMS_FILE) -> Iterator[int]:
        """Indices of episode folders that hold ``file_name`` (default ``streams.json``)."""
        if self.local_path is not None:
            if not self.local_path.is_dir():
                return
            paths = [p.parent.name for p in self.local_path.glob(f"episode_*/{file_name}")]
        else:
            paths = [p.rstrip("/").split("/")[-2] for p in self._fs.glob(self._remote(f"episode_*/{file_name}"))]
        for name in paths:
            index = episode_index_of(name)
            if index is not None:
                yield index

    def read_streams(self, index: int) -> StreamsFile:
        """Read and validate one episode's ``streams.json``.

        Raises:
            PhaselabelError: missing, unreadable or invalid.
        """

        rel = f"{self.episode_name(index)}/{STREAMS_FILE}"
        if self.local_path is not None:
            return read_streams(self.local_path / rel)
        where = f"{self.url.rstrip('/')}/{rel}"
        try:
            text = self._fs.cat_file(self._remote(rel)).decode("utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise PhaselabelError(f"{where}: cannot read {STREAMS_FILE}: {exc}") from exc
        return parse_document(
            text, StreamsFile, where=where, what=STREAMS_FILE, versions={"schema_version": STREAMS_SCHEMA_VERSION}
        )

    def done(self, indices: Collection[int], *, allow_fallback: bool = False) -> set[int]:
        """The episodes among ``indices`` whose ``streams.json`` exists and is valid (one listing, then reads).

        An episode some of whose phases fell back to the offline answer (the model failed) is not done, so a
        rerun asks the model again, unless ``allow_fallback``.
        """
        wanted = set(indices)
        found: set[int] = set()
        for index in self._listed():
            if index not in wanted:
                continue
            try:
                doc = self.read_streams(index)
            except PhaselabelError:
                continue
            if doc.fallback_phases and not allow_fallback:
                continue
            found.add(index)
        return found

    def segmented(self, indices: Collection[int], *, segment_config: Mapping[str, object]) -> set[int]:
        """The episodes among ``indices`` whose ``phases.json`` is valid and was made with ``segment_config``.

        An episode segmented with other settings is not done: a rerun with a new ``--min-phase-s`` redoes it.
        """
        wanted = set(indices)
        found: set[int] = set()
        for index in self._listed(PHASES_FILE):
            if index not in wanted:
                continue
            rel = f"{self.episode_name(index)}/{PHASES_FILE}"
            try:
                if self.local_path is not None:
                    doc = read_phases(self.local_path / rel)
                else:
                    text = self._fs.cat_file(self._remote(rel)).decode("utf-8")
                    versions = {"schema_version": PHASES_SCHEMA_VERSION}
                    doc = parse_document(text, PhasesFile, where=rel, what=PHASES_FILE, versions=versions)
            except (PhaselabelError, OSError, UnicodeDecodeError):
                continue
            if (doc.model_extra or {}).get("segment_config") == dict(segment_config):
                found.add(index)
        return found

    def write_text(self, rel: str, text: str) -> str:
        """Write a file of the run (``run_summary.json``, ``manifest.json``): atomically for a local folder.

        Returns:
            Where it was written (a path or a URL).
        """
        if self.local_path is not None:
            return str(atomic_write_text(self.local_path / rel, text))
        self._fs.makedirs(self._root, exist_ok=True)
        with self._fs.open(self._remote(rel), "w", encoding="utf-8") as fh:
            fh.write(text)
        return f"{self.url.rstrip('/')}/{rel}"

    def write_json(self, rel: str, obj: object) -> str:
        """:meth:`write_text` of indented UTF-8 JSON."""
        return self.write_text(rel, json.dumps(obj, indent=2, ensure_ascii=False) + "\n")

    def open_text_writer(self, rel: str) -> Any:
        """A text file handle for a remote file (object stores publish a file whole, on close)."""
        self._fs.makedirs(self._root, exist_ok=True)
        return self._fs.open(self._remote(rel), "w", encoding="utf-8")

    def upload_episode(self, staging: Path, index: int) -> None:
        """Upload one episode's files from a local staging folder, ``streams.json`` (the done marker) last."""
        folder = staging / self.episode_name(index)
        files = sorted((p for p in folder.rglob("*") if p.is_file()), key=lambda p: (p.name == "streams.json", p))
        for path in files:
            rel = f"{self.episode_name(index)}/{path.relative_to(folder).as_posix()}"
            self._fs.makedirs(self._remote(rel).rsplit("/", 1)[0], exist_ok=True)
            self._fs.put_file(str(path), self._remote(rel))
