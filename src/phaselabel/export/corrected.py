"""Corrected labels: ``streams.json`` files whose rows people changed, in a folder of their own.

One writer for every correction tool (the Label Studio import, the review app): the corrected document is
the source ``streams.json`` with its rows replaced, validated against the same schema, plus a
``correction`` record saying who changed what. Rows a person changed carry ``human:<annotator>`` as their
last provenance entry; everything else is kept as it was; a row a reviewer marked carries the mark as
``review_flag`` (``wrong`` or ``unsure``). Beside ``streams.json`` the folder can hold the episode's ELAN file
(:func:`write_corrected_eaf`, the marks on ``STREAM:review`` tiers), the tables of every corrected episode
(:func:`write_corrected_tables`, the marks in their ``review_flag`` column) and a LeRobot copy of the dataset with
the corrected rows (:func:`write_back_corrected`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from phaselabel._shared.atomic import atomic_write_json
from phaselabel.datasets.lerobot import LeRobotDataset
from phaselabel.episode import ReferenceAnnotation
from phaselabel.errors import PhaselabelError
from phaselabel.export.eaf import write_eaf
from phaselabel.export.lerobot_writeback import Version, write_back
from phaselabel.export.media import EpisodeVideo
from phaselabel.export.phases import PhasesFile
from phaselabel.export.streams import StreamsFile, read_streams, rows_from_file
from phaselabel.export.tables import table_rows, write_csv, write_jsonl
from phaselabel.layout import EAF_FILE, LABELS_CSV, LABELS_JSONL, STREAMS_FILE, episode_dir
from phaselabel.segment.pipeline import Phase

__all__ = [
    "HUMAN_PREFIX",
    "corrected_document",
    "human_provenance",
    "review_marks",
    "write_back_corrected",
    "write_corrected_eaf",
    "write_corrected_streams",
    "write_corrected_tables",
]

#: Provenance prefix of a row a person changed: ``human:<annotator>``.
HUMAN_PREFIX = "human:"


def human_provenance(annotator: str) -> str:
    """The provenance entry of a row ``annotator`` changed, e.g. ``human:ann@example.com``."""
    return f"{HUMAN_PREFIX}{annotator}"


def corrected_document(
    source: StreamsFile,
    streams: Mapping[str, Sequence[Mapping[str, Any]]],
    *,
    correction: Mapping[str, object],
) -> dict[str, Any]:
    """The corrected ``streams.json`` document, validated.

    Args:
        source: the document the corrections were made to.
        streams: the corrected rows per stream (row dicts as in ``streams.json``); streams not given keep their rows.
        correction: who corrected what, e.g. ``{"tool": "labelstudio", "annotator": …, "changed": {…}}``; stored
            under ``correction``.

    Returns:
        The document: every field of ``source`` as it was, ``streams`` replaced, ``correction`` added.

    Raises:
        pydantic.ValidationError: a row misses a ``streams.json`` field or has a wrong value.
    """
    doc = source.model_dump(mode="json", exclude_unset=True)
    for name, rows in streams.items():
        doc["streams"][name] = [dict(row) for row in rows]
    doc["correction"] = dict(correction)
    StreamsFile.model_validate(doc)
    return doc


def write_corrected_streams(
    out_dir: str | os.PathLike[str],
    source: StreamsFile,
    streams: Mapping[str, Sequence[Mapping[str, Any]]],
    *,
    correction: Mapping[str, object],
) -> Path:
    """Write ``OUT_DIR/episode_XXXXXX/streams.json`` of the corrected rows (see :func:`corrected_document`) atomically.

    Returns:
        The path written.
    """
    doc = corrected_document(source, streams, correction=correction)
    return atomic_write_json(episode_dir(Path(out_dir), source.episode_index) / STREAMS_FILE, doc)


def write_corrected_tables(
    out_dir: str | os.PathLike[str], documents: Sequence[Mapping[str, Any]]
) -> tuple[Path, Path]:
    """``labels.jsonl`` and ``labels.csv`` of the corrected folder (the same tables ``label`` writes).

    A marked row's ``review_flag`` is a key of its JSON Lines object and fills the CSV's ``review_flag`` column
    (empty for an unmarked row, as in every table of ``label``).

    Args:
        out_dir: the corrected folder.
        documents: the corrected documents, in episode order.
    """
    out = Path(out_dir)
    return write_jsonl(out / LABELS_JSONL, documents), write_csv(out / LABELS_CSV, table_rows(documents))


def _phases(doc: PhasesFile | None) -> list[Phase]:
    """The phases of a read ``phases.json`` as the ELAN writer takes them (only span, label and context are used)."""
    out = []
    for p in doc.phases if doc is not None else ():
        arm = p.label if p.label in ("LEFT", "RIGHT", "BOTH") else "STABLE"
        out.append(
            Phase(
                index=p.index,
                start_frame=p.start_frame,
                end_frame=p.end_frame,
                start_s=p.start_s,
                end_s=p.end_s,
                label=p.label,
                arm_state=arm,
                base_label="NAV" if p.label == "NAV" or "NAV" in p.context else "STABLE",
                torso_label="TORSO" if p.label == "TORSO" or "TORSO" in p.context else "STABLE",
                context=tuple(p.context),
                events=(),
            )
        )
    return out


def review_marks(document: StreamsFile) -> dict[str, dict[int, str]]:
    """The reviewers' marks of a corrected document: per stream (every stream, possibly empty), row index to the
    row's ``review_flag``; rows without one (or with an empty one) are left out."""
    out: dict[str, dict[int, str]] = {}
    for name, rows in document.streams.items():
        out[name] = {}
        for k, row in enumerate(rows):
            flag = (row.model_extra or {}).get("review_flag")
            if flag:
                out[name][k] = str(flag)
    return out


def write_corrected_eaf(
    out_dir: str | os.PathLike[str],
    document: Mapping[str, Any],
    *,
    phases: PhasesFile | None = None,
    references: Sequence[ReferenceAnnotation] = (),
    media: Sequence[EpisodeVideo | str | os.PathLike[str]] = (),
) -> Path:
    """``OUT_DIR/episode_XXXXXX/labels.eaf`` of a corrected document: the ELAN file ``label`` writes, plus under
    every stream tier a ``STREAM:review`` tier with the marked rows' marks (:func:`review_marks`; see
    :func:`~phaselabel.export.eaf.eaf_element`).

    Args:
        out_dir: the corrected folder.
        document: a corrected ``streams.json`` document (:func:`corrected_document`).
        phases: the episode's ``phases.json`` (the phases tier), if there is one.
        references: the dataset's own annotation of the episode.
        media: the episode's videos, the head camera first.
    """
    doc = StreamsFile.model_validate(document)
    target = episode_dir(Path(out_dir), doc.episode_index) / EAF_FILE
    return write_eaf(
        target,
        rows_from_file(doc),
        phases=_phases(phases),
        references=references,
        media=media,
        marks=review_marks(doc),
    )


def write_back_corrected(
    source: LeRobotDataset,
    labels_dir: str | os.PathLike[str],
    corrected_dir: str | os.PathLike[str],
    dest: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    version: Version | None = None,
    link_videos: bool = False,
) -> Path:
    """A LeRobot copy of ``source`` with every labelled episode's rows as subtasks, corrected ones where corrected.

    Episodes with a ``streams.json`` in ``corrected_dir`` take those rows, the other labelled episodes of
    ``labels_dir`` keep theirs (see :func:`phaselabel.export.lerobot_writeback.write_back`).

    Raises:
        PhaselabelError: a ``streams.json`` cannot be read; the write-back's own errors.
    """
    labels, corrected = Path(labels_dir), Path(corrected_dir)
    streams = {}
    for path in sorted(labels.glob(f"episode_*/{STREAMS_FILE}")):
        fixed = corrected / path.parent.name / STREAMS_FILE
        doc = read_streams(fixed if fixed.is_file() else path)
        streams[doc.episode_index] = rows_from_file(doc)
    if not streams:
        raise PhaselabelError(f"{labels} holds no labelled episode (episode_*/{STREAMS_FILE})")
    name = getattr(source.mapping, "name", None)
    profile = name if name in ("galaxea", "behavior1k") else None
    return write_back(
        source.root,
        Path(dest),
        streams,
        overwrite=overwrite,
        profile=profile,
        version=version,
        link_videos=link_videos,
    )
