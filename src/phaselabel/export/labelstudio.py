"""Label Studio round trip: tasks with the rows as predictions out, people's annotations back as corrected streams.

The format is Label Studio's video timeline labelling (the ``TimelineLabels`` control on a ``Video``, Label
Studio >= 1.13): a result ``{"type": "timelinelabels", "from_name": STREAM, "to_name": "video", "value":
{"ranges": [{"start": F1, "end": F2}], "timelinelabels": [KIND]}}`` covers the video frames ``F1..F2``,
numbered from 1 and both included. A row's half-open range ``[start_frame, end_frame)`` is therefore
``{"start": start_frame + 1, "end": end_frame}``, shifted by the episode's first frame in the video file
(``data.frame_offset``; a LeRobot v3.0 episode sits inside a file shared with other episodes).

Export (:func:`export_tasks`): one task per labelled episode, ``data`` holding the video URL, the episode,
``fps`` and ``frame_offset``, and one prediction whose results are the rows (``id`` ``STREAM-K`` for row
``K``); the labelling config (:func:`labeling_config`) has one timeline per stream with its kind vocabulary.

Import (:func:`import_annotations`): Label Studio's JSON export (a list of tasks with ``annotations[].result[]``).
Per task the newest annotation that was not cancelled is read; a region whose range and kind equal its row's
keeps the row as it was; a changed region changes its row's frames, times and kind and adds
``human:<annotator>`` (the annotation's ``completed_by`` email, else its user id) to the row's provenance; a
new region becomes a row that takes its other fields from the row it overlaps most; a row without a region
is dropped. The corrected ``streams.json`` files are written by
:func:`~phaselabel.export.corrected.write_corrected_streams`.
"""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import quote

from phaselabel._shared.atomic import atomic_write_json, atomic_write_text
from phaselabel._version import __version__
from phaselabel.aggregate.rows import ARM_KINDS, STREAMS
from phaselabel.datasets.base import EpisodeSource
from phaselabel.errors import PhaselabelError
from phaselabel.export.corrected import human_provenance, write_corrected_streams, write_corrected_tables
from phaselabel.export.eaf import BASE_KINDS
from phaselabel.export.media import EpisodeVideo, episode_videos
from phaselabel.export.streams import StreamsFile, read_streams
from phaselabel.layout import STREAMS_FILE

__all__ = [
    "LOCAL_FILES_PREFIX",
    "VIDEO_NAME",
    "ImportSummary",
    "export_tasks",
    "import_annotations",
    "labeling_config",
    "region_frames",
    "row_range",
    "task_for",
    "video_url",
]

#: URL prefix of Label Studio's local file storage (``LOCAL_FILES_SERVING_ENABLED``; paths relative to
#: ``LOCAL_FILES_DOCUMENT_ROOT``).
LOCAL_FILES_PREFIX = "/data/local-files/?d="
#: Name of the ``Video`` object tag (the results' ``to_name``).
VIDEO_NAME = "video"
#: Result type of a ``TimelineLabels`` region.
_TIMELINE = "timelinelabels"
_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22")


def _kinds(stream: str) -> tuple[str, ...]:
    return BASE_KINDS if stream == "base" else ARM_KINDS


def labeling_config(streams: Sequence[str] = STREAMS) -> str:
    """The labelling config: the video (frame rate from the task's ``fps``) and one ``TimelineLabels`` per stream.

    Args:
        streams: the stream names, each a control (``name`` = stream) with its kinds as labels.

    Returns:
        The XML text.
    """
    view = ET.Element("View")
    ET.SubElement(view, "Header", {"value": "Episode $episode_index of $dataset: correct the rows of each stream"})
    ET.SubElement(view, "Video", {"name": VIDEO_NAME, "value": "$video", "frameRate": "$fps", "timelineHeight": "200"})
    for stream in streams:
        ET.SubElement(view, "Header", {"value": f"{stream}: what the {'base' if stream == 'base' else 'arm'} does"})
        control = ET.SubElement(view, "TimelineLabels", {"name": stream, "toName": VIDEO_NAME})
        for k, kind in enumerate(_kinds(stream)):
            ET.SubElement(control, "Label", {"value": kind, "background": _COLOURS[k % len(_COLOURS)]})
    ET.indent(view, space="  ")
    return ET.tostring(view, encoding="unicode") + "\n"


def video_url(
    path: str | os.PathLike[str], *, url_prefix: str = LOCAL_FILES_PREFIX, document_root: str | None = None
) -> str:
    """The URL Label Studio loads a video from.

    Args:
        path: the video file.
        url_prefix: put before the path: Label Studio's local storage (:data:`LOCAL_FILES_PREFIX`) or any URL of a
            server that serves ``document_root``.
        document_root: the folder the path is given relative to (Label Studio's ``LOCAL_FILES_DOCUMENT_ROOT``);
            None: the filesystem root.

    Raises:
        PhaselabelError: the video is not inside ``document_root``.
    """
    video = Path(path).resolve()
    root = Path(document_root).resolve() if document_root is not None else Path(video.anchor)
    if not video.is_relative_to(root):
        raise PhaselabelError(f"video {video} is not inside the document root {root} (--document-root)")
    return url_prefix + quote(video.relative_to(root).as_posix(), safe="/")


def row_range(start_frame: int, end_frame: int, *, frame_offset: int = 0) -> dict[str, int]:
    """Label Studio's ``ranges`` entry of the half-open frame range ``[start_frame, end_frame)``."""
    return {"start": start_frame + 1 + frame_offset, "end": end_frame + frame_offset}


def region_frames(frame_range: Mapping[str, Any], *, frame_offset: int = 0) -> tuple[int, int]:
    """The half-open episode frame range ``[start, end)`` of a ``ranges`` entry (see :func:`row_range`).

    Raises:
        PhaselabelError: ``start``/``end`` are not whole numbers or ``end < start``.
    """
    start, end = frame_range.get("start"), frame_range.get("end")
    if not isinstance(start, int) or not isinstance(end, int) or isinstance(start, bool) or end < start:
        raise PhaselabelError(f"a timeline range must have whole frames start <= end, got {dict(frame_range)!r}")
    return start - 1 - frame_offset, end - frame_offset


def task_for(
    doc: StreamsFile,
    *,
    dataset: str,
    video: EpisodeVideo | None,
    url: str | None,
    model_version: str | None = None,
) -> dict[str, Any]:
    """One Label Studio task: the episode's video and its rows as one prediction.

    Args:
        doc: the episode's ``streams.json``.
        dataset: the dataset name (``data.dataset``).
        video: the camera whose video is shown (its offset gives ``data.frame_offset``), or None.
        url: the video's URL (``data.video``).
        model_version: the prediction's ``model_version`` (default: phaselabel's version and the backend).
    """
    extra = doc.model_extra or {}
    fps = float(extra.get("fps") or 0.0)
    offset = round(video.offset_s * fps) if video is not None else 0
    results = []
    for stream, rows in doc.streams.items():
        for k, row in enumerate(rows):
            results.append(
                {
                    "id": f"{stream}-{k}",
                    "from_name": stream,
                    "to_name": VIDEO_NAME,
                    "type": _TIMELINE,
                    "origin": "prediction",
                    "value": {
                        "ranges": [row_range(row.start_frame, row.end_frame, frame_offset=offset)],
                        _TIMELINE: [row.kind],
                    },
                }
            )
    backend = " ".join(str(extra[k]) for k in ("backend", "model") if extra.get(k))
    return {
        "data": {
            "video": url,
            "dataset": dataset,
            "episode_index": doc.episode_index,
            "episode_id": extra.get("episode_id"),
            "fps": fps,
            "n_frames": extra.get("n_frames"),
            "frame_offset": offset,
            "camera": video.camera if video is not None else None,
        },
        "predictions": [
            {"model_version": model_version or f"phaselabel {__version__} {backend}".strip(), "result": results}
        ],
    }


def _labelled(labels_dir: Path) -> dict[int, Path]:
    out = {}
    for path in sorted(labels_dir.glob(f"episode_*/{STREAMS_FILE}")):
        try:
            out[int(path.parent.name.removeprefix("episode_"))] = path
        except ValueError:
            continue
    return out


def export_tasks(
    labels_dir: str | os.PathLike[str],
    source: EpisodeSource,
    out: str | os.PathLike[str],
    *,
    indices: Sequence[int] | None = None,
    camera: str = "head",
    url_prefix: str = LOCAL_FILES_PREFIX,
    document_root: str | None = None,
) -> tuple[Path, Path, int]:
    """Write Label Studio tasks (``out``) and the labelling config (``out`` with suffix ``.xml``).

    Args:
        labels_dir: the ``label`` output folder.
        source: the dataset the labels were made from (for the videos).
        out: the tasks file (JSON list of tasks, Label Studio's import format).
        indices: the episodes (default: every labelled one).
        camera: the camera shown (falls back to the episode's first video when it has no such camera).
        url_prefix: see :func:`video_url`.
        document_root: see :func:`video_url`.

    Returns:
        The tasks file, the config file and the number of tasks.

    Raises:
        PhaselabelError: no labelled episode; a selected episode is not labelled; a video lies outside the root.
    """
    folder = Path(labels_dir)
    labelled = _labelled(folder)
    chosen = list(labelled) if indices is None else list(indices)
    missing = [i for i in chosen if i not in labelled]
    if missing:
        raise PhaselabelError(f"{folder}: episode(s) {missing} have no {STREAMS_FILE} (label them first)")
    if not chosen:
        raise PhaselabelError(f"{folder} holds no labelled episode (episode_*/{STREAMS_FILE}); run label first")
    tasks = []
    for index in chosen:
        doc = read_streams(labelled[index])
        episode = source.load(index)
        try:
            videos = episode_videos(episode)
        finally:
            episode.close()
        video = next((v for v in videos if v.camera == camera), videos[0] if videos else None)
        url = video_url(video.path, url_prefix=url_prefix, document_root=document_root) if video is not None else None
        tasks.append(task_for(doc, dataset=source.name, video=video, url=url))
    target = Path(out)
    config = atomic_write_text(target.with_suffix(".xml"), labeling_config())
    return atomic_write_json(target, tasks), config, len(tasks)


# --- import ---------------------------------------------------------------------------------------


@dataclass
class ImportSummary:
    """What :func:`import_annotations` did.

    Attributes:
        written: the corrected ``streams.json`` files.
        changed: per episode, the rows people changed or added (``stream``, index in the corrected rows).
        removed: per episode, the number of rows people deleted.
        unannotated: episodes whose task had no annotation (copied unchanged).
    """

    written: list[Path] = field(default_factory=list)
    changed: dict[int, list[tuple[str, int]]] = field(default_factory=dict)
    removed: dict[int, int] = field(default_factory=dict)
    unannotated: list[int] = field(default_factory=list)


def _annotator(annotation: Mapping[str, Any]) -> str:
    who = annotation.get("completed_by")
    if isinstance(who, Mapping):
        who = who.get("email") or who.get("id")
    return "unknown" if who is None or who == "" else str(who)


def _latest(annotations: Iterable[Any]) -> Mapping[str, Any] | None:
    kept = [a for a in annotations if isinstance(a, Mapping) and not a.get("was_cancelled")]
    if not kept:
        return None
    # newest last: updated_at (ISO 8601, Label Studio writes one format) then the export's order
    order = sorted(range(len(kept)), key=lambda k: (str(kept[k].get("updated_at") or ""), k))
    return kept[order[-1]]


@dataclass(frozen=True)
class _Region:
    stream: str
    start_frame: int
    end_frame: int
    kind: str
    result_id: str | None


def _regions(annotation: Mapping[str, Any], streams: Sequence[str], frame_offset: int, where: str) -> list[_Region]:
    results = annotation.get("result")
    if not isinstance(results, list):
        raise PhaselabelError(f"{where}: annotation result must be a list, got {results!r}")
    out = []
    for r in results:
        if not isinstance(r, Mapping) or r.get("type") != _TIMELINE or r.get("from_name") not in streams:
            continue  # other controls of a bigger config, relations, …
        value = r.get("value")
        labels = value.get(_TIMELINE) if isinstance(value, Mapping) else None
        ranges = value.get("ranges") if isinstance(value, Mapping) else None
        if not isinstance(labels, list) or not labels or not isinstance(labels[0], str) or not isinstance(ranges, list):
            raise PhaselabelError(f"{where}: region {r.get('id')!r} needs value.ranges and value.timelinelabels")
        for rng in ranges:
            if not isinstance(rng, Mapping):
                raise PhaselabelError(f"{where}: region {r.get('id')!r} has a range that is not an object: {rng!r}")
            start, end = region_frames(rng, frame_offset=frame_offset)
            rid = r.get("id")
            out.append(_Region(str(r["from_name"]), start, end, labels[0], rid if isinstance(rid, str) else None))
    return out


def _events_in(pool: Sequence[Mapping[str, Any]], start: int, end: int) -> list[dict[str, Any]]:
    return [dict(e) for e in pool if start <= int(e["frame"]) < end]


def _corrected_rows(
    rows: Sequence[Mapping[str, Any]],
    regions: Sequence[_Region],
    stream: str,
    *,
    fps: float,
    n_frames: int,
    annotator: str,
) -> tuple[list[dict[str, Any]], list[int], int]:
    """The stream's rows after the people's regions: rows, indices of changed rows, number removed."""
    pool = sorted((e for r in rows for e in r.get("gripper_events", [])), key=lambda e: int(e["frame"]))
    used: set[int] = set()
    matched: list[tuple[_Region, int | None]] = []
    for region in regions:  # the row a region came from: its id, else the same range and kind
        k: int | None = None
        if region.result_id is not None and region.result_id.startswith(f"{stream}-"):
            tail = region.result_id.removeprefix(f"{stream}-")
            if tail.isdigit() and int(tail) < len(rows) and int(tail) not in used:
                k = int(tail)
        if k is None:
            k = next(
                (
                    j
                    for j, r in enumerate(rows)
                    if j not in used
                    and (r["start_frame"], r["end_frame"], r["kind"])
                    == (region.start_frame, region.end_frame, region.kind)
                ),
                None,
            )
        if k is not None:
            used.add(k)
        matched.append((region, k))
    out: list[tuple[int, int, dict[str, Any], bool]] = []
    for region, k in matched:
        start, end = max(0, region.start_frame), min(n_frames, region.end_frame) if n_frames else region.end_frame
        if end <= start:
            continue  # a region outside the episode
        if k is not None and (rows[k]["start_frame"], rows[k]["end_frame"], rows[k]["kind"]) == (
            start,
            end,
            region.kind,
        ):
            out.append((start, end, dict(rows[k]), False))
            continue
        base_index = k
        if base_index is None:  # a new region: the other fields of the row it overlaps most
            overlaps = [(min(end, r["end_frame"]) - max(start, r["start_frame"]), j) for j, r in enumerate(rows)]
            best = max(overlaps, default=(0, None))
            base_index = best[1] if best[0] > 0 else None
        row: dict[str, Any] = (
            dict(rows[base_index])
            if base_index is not None
            else {
                "stream": stream,
                "verb": "",
                "verbs": [],
                "object": None,
                "event": "OTHERS",
                "description": "",
                "phase_ids": [],
                "provenance": [],
            }
        )
        # a boundary a person moved gets the time of its frame; one they left keeps its measured time
        if row.get("start_frame") != start or "start_s" not in row:
            row["start_s"] = round(start / fps, 6)
        if row.get("end_frame") != end or "end_s" not in row:
            row["end_s"] = round(end / fps, 6)
        if (row.get("start_frame"), row.get("end_frame")) != (start, end):
            row["gripper_events"] = _events_in(pool, start, end)
        row.update(
            start_frame=start,
            end_frame=end,
            kind=region.kind,
            provenance=[*row.get("provenance", []), human_provenance(annotator)],
        )
        row.setdefault("gripper_events", _events_in(pool, start, end))
        out.append((start, end, row, True))
    out.sort(key=lambda t: (t[0], t[1]))
    removed = sum(1 for j in range(len(rows)) if j not in used)
    return [t[2] for t in out], [i for i, t in enumerate(out) if t[3]], removed


def import_annotations(
    export: str | os.PathLike[str],
    labels_dir: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
) -> ImportSummary:
    """Read a Label Studio JSON export into corrected ``streams.json`` files (rules in the module docstring).

    Args:
        export: Label Studio's JSON export of the tasks :func:`export_tasks` wrote.
        labels_dir: the labels the tasks were made from.
        out_dir: the corrected folder: ``episode_XXXXXX/streams.json`` per task, ``labels.jsonl`` and ``labels.csv``.

    Returns:
        What was written and changed.

    Raises:
        PhaselabelError: the export cannot be read or is not a list of tasks; a task names no episode or one
            ``labels_dir`` does not hold; a region is malformed.
    """
    path = Path(export)
    try:
        tasks = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise PhaselabelError(f"cannot read the Label Studio export {path}: {exc}") from None
    if not isinstance(tasks, list):
        raise PhaselabelError(f"{path}: a Label Studio JSON export is a list of tasks, got {type(tasks).__name__}")
    labelled = _labelled(Path(labels_dir))
    plans = []
    for n, task in enumerate(tasks):
        where = f"{path}: task {task.get('id', n) if isinstance(task, Mapping) else n}"
        data = task.get("data") if isinstance(task, Mapping) else None
        if not isinstance(data, Mapping):
            data = {}
        index = data.get("episode_index")
        if not isinstance(index, int):
            raise PhaselabelError(f"{where} has no data.episode_index (export the tasks with phaselabel export)")
        if index not in labelled:
            raise PhaselabelError(f"{where}: episode {index} has no {STREAMS_FILE} in {labels_dir}")
        offset = data.get("frame_offset", 0)
        plans.append((index, task, int(offset) if isinstance(offset, int) else 0, where))
    summary = ImportSummary()
    documents = []
    for index, task, offset, where in sorted(plans, key=lambda p: p[0]):
        source = read_streams(labelled[index])
        extra = source.model_extra or {}
        annotation = _latest(task.get("annotations") or [])
        streams: dict[str, list[dict[str, Any]]] = {}
        correction: dict[str, object] = {"tool": "labelstudio", "task_id": task.get("id"), "export": path.name}
        if annotation is None:
            summary.unannotated.append(index)
            correction["annotation_id"] = None
        else:
            annotator = _annotator(annotation)
            regions = _regions(annotation, list(source.streams), offset, where)
            changed: list[tuple[str, int]] = []
            removed = 0
            for stream, records in source.streams.items():
                rows = [r.model_dump(mode="json", exclude_unset=True) for r in records]
                new, changed_k, n_removed = _corrected_rows(
                    rows,
                    [r for r in regions if r.stream == stream],
                    stream,
                    fps=float(extra.get("fps") or 1.0),
                    n_frames=int(extra.get("n_frames") or 0),
                    annotator=annotator,
                )
                streams[stream] = new
                changed += [(stream, k) for k in changed_k]
                removed += n_removed
            summary.changed[index] = changed
            summary.removed[index] = removed
            correction.update(
                annotation_id=annotation.get("id"),
                annotator=annotator,
                changed={s: [k for t, k in changed if t == s] for s in source.streams},
                removed=removed,
            )
        target = write_corrected_streams(out_dir, source, streams, correction=correction)
        summary.written.append(target)
        documents.append(json.loads(target.read_text(encoding="utf-8")))
    if documents:
        write_corrected_tables(out_dir, documents)
    return summary
