"""ELAN ``.eaf`` export (EAF 3.0): the streams, the phases and the reference annotation as time-aligned tiers."""

from __future__ import annotations

import mimetypes
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from phaselabel._shared.atomic import atomic_write_bytes
from phaselabel.aggregate.rows import STREAMS, StreamRow
from phaselabel.episode import ReferenceAnnotation
from phaselabel.segment.pipeline import Phase

__all__ = [
    "EAF_CONSTRAINTS",
    "LINGUISTIC_TYPE",
    "PHASES_TIER",
    "eaf_bytes",
    "eaf_element",
    "phase_value",
    "reference_tier_id",
    "row_value",
    "to_ms",
    "write_eaf",
]

#: The constraint stereotypes and descriptions, exactly as ELAN writes them into every document.
EAF_CONSTRAINTS: tuple[tuple[str, str], ...] = (
    (
        "Time_Subdivision",
        "Time subdivision of parent annotation's time interval, no time gaps allowed within this interval",
    ),
    (
        "Symbolic_Subdivision",
        "Symbolic subdivision of a parent annotation. Annotations refering to the same parent are ordered",
    ),
    ("Symbolic_Association", "1-1 association with a parent annotation"),
    ("Included_In", "Time alignable annotations within the parent annotation's time interval, gaps are allowed"),
)
#: The one linguistic type of every tier (time-alignable, no constraint).
LINGUISTIC_TYPE = "default-lt"
#: Tier id of the phases.
PHASES_TIER = "phases"

_XSI = "http://www.w3.org/2001/XMLSchema-instance"
_SCHEMA = "http://www.mpi.nl/tools/elan/EAFv3.0.xsd"


@dataclass(frozen=True)
class _Interval:
    start_ms: int
    end_ms: int
    value: str


def to_ms(t_s: float) -> int:
    """Seconds to whole milliseconds (rounded half to even), as EAF time slots hold them."""
    return round(t_s * 1000.0)


def row_value(row: StreamRow) -> str:
    """The annotation text of a stream row: ``kind: verb (object)``, e.g. ``grasp: pick up (cup)``.

    The verb and the object part are left out when empty; a base row's direction follows in brackets,
    e.g. ``navigate: drive [forward]``.
    """
    value = row.kind
    if row.verb:
        value += f": {row.verb}"
    if row.object:
        value += f" ({row.object})"
    if row.stream == "base" and row.direction:
        value += f" [{row.direction}]"
    return value


def phase_value(phase: Phase) -> str:
    """The annotation text of a phase: its label, then its context in parentheses, e.g. ``LEFT (NAV, TORSO)``."""
    return f"{phase.label} ({', '.join(phase.context)})" if phase.context else phase.label


def reference_tier_id(level: str) -> str:
    """Tier id of one reference annotation level, e.g. ``reference:subtask``."""
    return f"reference:{level}"


def _interval(start_s: float, end_s: float, value: str) -> _Interval:
    start = to_ms(start_s)
    # ELAN needs end > start; a sub-millisecond interval keeps one millisecond
    return _Interval(start, max(to_ms(end_s), start + 1), value)


def eaf_element(
    streams: Mapping[str, Sequence[StreamRow]],
    *,
    phases: Sequence[Phase] = (),
    references: Sequence[ReferenceAnnotation] = (),
    media_url: str | None = None,
    relative_media_url: str | None = None,
    mime_type: str | None = None,
    author: str = "phaselabel",
    date: datetime | None = None,
) -> ET.Element:
    """Build the ``ANNOTATION_DOCUMENT`` element.

    Tiers, in order: ``base``, ``left``, ``right`` (always, possibly empty), any further stream, ``phases``
    (always), then one ``reference:LEVEL`` tier per reference level in order of first appearance. Every
    annotation has its own pair of time slots, numbered in time order.

    Args:
        streams: rows per stream name.
        phases: the episode's phases.
        references: the dataset's own annotation, if any.
        media_url: absolute ``file://`` URL of the video; without it there is no ``MEDIA_DESCRIPTOR``.
        relative_media_url: the video's URL relative to the ``.eaf`` file, e.g. ``./episode.mp4``.
        mime_type: MIME type of the video (guessed from ``media_url`` when None, else ``video/mp4``).
        author: the document's ``AUTHOR``.
        date: the document's ``DATE`` (now, UTC, when None).

    Returns:
        The root element.
    """
    tiers: dict[str, list[_Interval]] = {}
    for name in list(STREAMS) + [n for n in streams if n not in STREAMS]:
        tiers[name] = [_interval(r.start_s, r.end_s, row_value(r)) for r in streams.get(name, ())]
    tiers[PHASES_TIER] = [_interval(p.start_s, p.end_s, phase_value(p)) for p in phases]
    for ref in references:
        tiers.setdefault(reference_tier_id(ref.level), []).append(_interval(ref.start_s, ref.end_s, ref.text))

    # time slots: two per annotation, ids in time order (ties: tier order, then annotation order)
    slots: list[tuple[int, int, int]] = []  # (time, sequence, slot index)
    n_ann = sum(len(v) for v in tiers.values())
    seq = 0
    for intervals in tiers.values():
        for iv in intervals:
            slots.append((iv.start_ms, seq, len(slots)))
            slots.append((iv.end_ms, seq + 1, len(slots)))
            seq += 2
    slot_id = {index: f"ts{k + 1}" for k, (_, _, index) in enumerate(sorted(slots))}

    stamp = (date or datetime.now(timezone.utc)).isoformat(timespec="seconds")
    root = ET.Element(
        "ANNOTATION_DOCUMENT",
        {
            "AUTHOR": author,
            "DATE": stamp,
            "FORMAT": "3.0",
            "VERSION": "3.0",
            f"{{{_XSI}}}noNamespaceSchemaLocation": _SCHEMA,
        },
    )
    header = ET.SubElement(root, "HEADER", {"MEDIA_FILE": "", "TIME_UNITS": "milliseconds"})
    if media_url is not None:
        mime = mime_type or mimetypes.guess_type(media_url)[0] or "video/mp4"
        attrs = {"MEDIA_URL": media_url, "MIME_TYPE": mime}
        if relative_media_url is not None:
            attrs["RELATIVE_MEDIA_URL"] = relative_media_url
        ET.SubElement(header, "MEDIA_DESCRIPTOR", attrs)
    ET.SubElement(header, "PROPERTY", {"NAME": "lastUsedAnnotationId"}).text = str(n_ann)

    time_order = ET.SubElement(root, "TIME_ORDER")
    for k, (time, _, _) in enumerate(sorted(slots)):
        ET.SubElement(time_order, "TIME_SLOT", {"TIME_SLOT_ID": f"ts{k + 1}", "TIME_VALUE": str(time)})

    ann = 0
    for tier_id, intervals in tiers.items():
        tier = ET.SubElement(root, "TIER", {"LINGUISTIC_TYPE_REF": LINGUISTIC_TYPE, "TIER_ID": tier_id})
        for iv in intervals:
            slot = 2 * ann
            ann += 1
            alignable = ET.SubElement(
                ET.SubElement(tier, "ANNOTATION"),
                "ALIGNABLE_ANNOTATION",
                {"ANNOTATION_ID": f"a{ann}", "TIME_SLOT_REF1": slot_id[slot], "TIME_SLOT_REF2": slot_id[slot + 1]},
            )
            ET.SubElement(alignable, "ANNOTATION_VALUE").text = iv.value

    ET.SubElement(
        root,
        "LINGUISTIC_TYPE",
        {"GRAPHIC_REFERENCES": "false", "LINGUISTIC_TYPE_ID": LINGUISTIC_TYPE, "TIME_ALIGNABLE": "true"},
    )
    for stereotype, description in EAF_CONSTRAINTS:
        ET.SubElement(root, "CONSTRAINT", {"DESCRIPTION": description, "STEREOTYPE": stereotype})
    return root


def eaf_bytes(root: ET.Element) -> bytes:
    """Serialise a document element as indented UTF-8 XML with a declaration (indents ``root`` in place)."""
    ET.register_namespace("xsi", _XSI)
    tree = ET.ElementTree(root)
    ET.indent(tree, space="    ")
    data: bytes = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    return data + b"\n"


def write_eaf(
    path: str | os.PathLike[str],
    streams: Mapping[str, Sequence[StreamRow]],
    *,
    phases: Sequence[Phase] = (),
    references: Sequence[ReferenceAnnotation] = (),
    media: str | os.PathLike[str] | None = None,
    mime_type: str | None = None,
    author: str = "phaselabel",
    date: datetime | None = None,
) -> Path:
    """Write an ELAN ``.eaf`` file atomically (see :func:`eaf_element`) and return its path.

    Args:
        path: the ``.eaf`` file.
        streams: rows per stream name.
        phases: the episode's phases.
        references: the dataset's own annotation, if any.
        media: the episode's video; linked by absolute URL and by a URL relative to ``path``.
        mime_type: MIME type of the video (guessed from its name when None).
        author: the document's ``AUTHOR``.
        date: the document's ``DATE`` (now, UTC, when None).
    """
    target = Path(path)
    media_url = relative = None
    if media is not None:
        video = Path(media).resolve()
        media_url = video.as_uri()
        rel = Path(os.path.relpath(video, target.resolve().parent)).as_posix()
        relative = rel if rel.startswith("../") else f"./{rel}"
    root = eaf_element(
        streams,
        phases=phases,
        references=references,
        media_url=media_url,
        relative_media_url=relative,
        mime_type=mime_type,
        author=author,
        date=date,
    )
    return atomic_write_bytes(target, eaf_bytes(root))
