"""What ``review-export`` writes: every review answer (CSV or JSON), and the corrected labels of a study.

Answers are joined with their clip and the reviewer's profile. Corrected labels (:func:`export_corrected`)
are the corrections log replayed per reviewer; where several reviewers corrected a stream of an episode,
:data:`WINNER_RULE` decides whose rows are written.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from phaselabel._shared.atomic import atomic_write_text
from phaselabel.datasets.base import EpisodeSource
from phaselabel.datasets.lerobot import LeRobotDataset
from phaselabel.errors import PhaselabelError
from phaselabel.export.corrected import (
    write_back_corrected,
    write_corrected_eaf,
    write_corrected_streams,
    write_corrected_tables,
)
from phaselabel.export.lerobot_writeback import Version
from phaselabel.export.media import episode_videos
from phaselabel.export.phases import read_phases
from phaselabel.export.streams import read_streams
from phaselabel.layout import PHASES_FILE, STREAMS_FILE, episode_dir
from phaselabel.review.corrections import CorrectionEntry, Replay
from phaselabel.review.study import Study

__all__ = [
    "EXPORT_COLUMNS",
    "EXPORT_SCHEMA_VERSION",
    "WINNER_RULE",
    "CorrectedExport",
    "StreamWinner",
    "answers_csv",
    "answers_json",
    "export_corrected",
    "stream_winners",
    "write_answers",
]

#: Version of the exported layout.
EXPORT_SCHEMA_VERSION = 1

#: Columns of the export, in order (times in seconds from the episode start; ``answered_at`` ISO 8601 UTC).
EXPORT_COLUMNS: tuple[str, ...] = (
    "reviewer_id",
    "name",
    "robotics_experience",
    "annotation_experience",
    "dataset_familiarity",
    "seed",
    "position",
    "clip_id",
    "dataset",
    "task",
    "episode_index",
    "start_s",
    "end_s",
    "question",
    "answer",
    "answered_at",
    "client_id",
)


def answers_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """The answers as CSV text with a header row of :data:`EXPORT_COLUMNS` (missing values empty)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(EXPORT_COLUMNS), extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if row.get(k) is None else row.get(k) for k in EXPORT_COLUMNS})
    return buf.getvalue()


def answers_json(rows: Sequence[Mapping[str, Any]]) -> str:
    """The answers as a JSON document ``{"schema_version", "columns", "answers": [...]}``."""
    doc = {
        "schema_version": EXPORT_SCHEMA_VERSION,
        "columns": list(EXPORT_COLUMNS),
        "answers": [{k: row.get(k) for k in EXPORT_COLUMNS} for row in rows],
    }
    return json.dumps(doc, indent=2, ensure_ascii=False) + "\n"


def write_answers(path: str | Path, rows: Sequence[Mapping[str, Any]]) -> Path:
    """Write the answers atomically; the format follows the suffix (``.csv`` or ``.json``).

    Raises:
        ValueError: another suffix.
    """
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix == ".csv":
        return atomic_write_text(target, answers_csv(rows))
    if suffix == ".json":
        return atomic_write_text(target, answers_json(rows))
    raise ValueError(f"export to .csv or .json, not {target.name!r}")


# ---------------------------------------------------------------------------------------------- corrected labels
#: Which reviewer's rows a corrected stream takes (see :func:`stream_winners`).
WINNER_RULE = (
    "per episode and stream: the third reviewer's rows where two reviewers disagreed there and the third has "
    "reviewed a disputed clip (the latest such dispute), else the rows of the reviewer whose latest correction "
    "of that stream is the latest"
)


@dataclass(frozen=True, kw_only=True)
class StreamWinner:
    """Whose corrected rows a stream of an episode takes, and why (``third`` or ``latest``)."""

    reviewer_id: str
    rule: str
    replay: Replay


def stream_winners(study: Study, episode_index: int) -> dict[str, StreamWinner]:
    """Per corrected stream of an episode, whose rows win (rule: :data:`WINNER_RULE`).

    A reviewer has corrected a stream when a change of it is in effect in the reviewer's log (marks count;
    changes all undone do not). Streams nobody corrected are left out.
    """
    entries = study.corrections(episode_index=episode_index)
    by_reviewer: dict[str, list[CorrectionEntry]] = {}
    for e in entries:
        by_reviewer.setdefault(e.reviewer_id, []).append(e)
    replays = {rid: study.corrected(rid, episode_index) for rid in sorted(by_reviewer)}
    disputes = [c for c in study.conflicts() if c["episode_index"] == episode_index and c["assigned_to"]]
    out: dict[str, StreamWinner] = {}
    for stream in ("base", "left", "right"):
        for c in reversed([c for c in disputes if c["stream"] == stream]):  # the latest dispute first
            third = str(c["assigned_to"])
            if study.seen(third, str(c["clip_id"])):
                state = replays.get(third) or study.corrected(third, episode_index)
                out[stream] = StreamWinner(reviewer_id=third, rule="third", replay=state)
                break
        if stream in out:
            continue
        latest = [
            (max(e.seq for e in by_reviewer[rid] if e.stream == stream), rid)
            for rid, state in replays.items()
            if stream in state.edited_streams
        ]
        if latest:
            rid = max(latest)[1]
            out[stream] = StreamWinner(reviewer_id=rid, rule="latest", replay=replays[rid])
    return out


@dataclass
class CorrectedExport:
    """What :func:`export_corrected` wrote.

    Attributes:
        episodes: the corrected episodes, ascending.
        written: every file written.
        winners: per episode, per corrected stream, the reviewer whose rows were taken.
        changed: per episode, the number of changed rows.
        write_back: the LeRobot copy, when one was written.
    """

    episodes: list[int] = field(default_factory=list)
    written: list[Path] = field(default_factory=list)
    winners: dict[int, dict[str, str]] = field(default_factory=dict)
    changed: dict[int, int] = field(default_factory=dict)
    write_back: Path | None = None


def export_corrected(
    study: Study,
    out_dir: str | Path,
    *,
    source: EpisodeSource | None = None,
    write_back: str | Path | None = None,
    write_back_version: Version | None = None,
    link_videos: bool = False,
    overwrite: bool = False,
) -> CorrectedExport:
    """Write the corrected labels of every corrected episode of a study (through :mod:`phaselabel.export.corrected`).

    Per corrected episode ``OUT/episode_XXXXXX/streams.json`` (a changed row ends its provenance with
    ``human:REVIEWER``, a marked row has ``review_flag``; a ``correction`` record says, per stream, whose rows
    were taken by which rule and which rows changed) and ``labels.eaf`` (the marks on ``STREAM:review`` tiers);
    ``OUT/labels.jsonl`` and ``labels.csv`` of those episodes (the marks in ``review_flag``); with
    ``write_back`` a LeRobot copy of ``source`` with every labelled episode's rows (corrected ones where
    corrected).

    Args:
        study: the study, opened on its labels folder.
        out_dir: the corrected folder (not the labels folder).
        source: the dataset the labels came from: the ELAN files then link its videos and hold its own
            annotation; needed for ``write_back``.
        write_back: where to write the LeRobot copy.
        write_back_version: the copy's codebase version (``v3.0`` converts a v2.1 source).
        link_videos: hard-link the copy's videos.
        overwrite: replace an earlier LeRobot copy at ``write_back``.

    Raises:
        PhaselabelError: ``out_dir`` is the labels folder, ``write_back`` without a LeRobot ``source``, or a
            file cannot be read or written.
    """
    labels = study.labels_dir
    out = Path(out_dir)
    if out.resolve() == labels.resolve():
        raise PhaselabelError("the corrected labels go to a folder of their own, not the labels folder")
    if write_back is not None and not isinstance(source, LeRobotDataset):
        raise PhaselabelError("the LeRobot write-back needs the LeRobot dataset the labels were made from")
    summary = CorrectedExport()
    documents = []
    for index in sorted({c.episode_index for c in study.clips.values()}):
        winners = stream_winners(study, index)
        if not winners:
            continue
        folder = episode_dir(labels, index)
        original = read_streams(folder / STREAMS_FILE)
        streams = {s: w.replay.streams[s] for s, w in winners.items()}
        correction: dict[str, object] = {
            "tool": "review",
            "database": study.path.name,
            "rule": WINNER_RULE,
            "streams": {
                s: {
                    "reviewer": w.reviewer_id,
                    "rule": w.rule,
                    "changed": w.replay.changed[s],
                    "flagged": w.replay.flagged[s],
                }
                for s, w in winners.items()
            },
        }
        target = write_corrected_streams(out, original, streams, correction=correction)
        doc = json.loads(target.read_text(encoding="utf-8"))
        phases = read_phases(folder / PHASES_FILE) if (folder / PHASES_FILE).is_file() else None
        references: list[Any] = []
        media: list[Any] = []
        if source is not None:
            episode = source.load(index)
            try:
                references, media = list(episode.reference), episode_videos(episode)
            finally:
                episode.close()
        summary.written += [target, write_corrected_eaf(out, doc, phases=phases, references=references, media=media)]
        documents.append(doc)
        summary.episodes.append(index)
        summary.winners[index] = {s: w.reviewer_id for s, w in winners.items()}
        summary.changed[index] = sum(len(w.replay.changed[s]) for s, w in winners.items())
    if documents:
        summary.written += list(write_corrected_tables(out, documents))
    if write_back is not None:
        assert isinstance(source, LeRobotDataset)
        summary.write_back = write_back_corrected(
            source,
            labels,
            out,
            write_back,
            overwrite=overwrite,
            version=write_back_version,
            link_videos=link_videos,
        )
    return summary
