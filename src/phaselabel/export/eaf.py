"""ELAN ``.eaf`` export (EAF 3.0): the episode's video, the streams as tier trees, the phases and the reference.

What ELAN shows when the file is opened:

* the head camera as the main video and the other cameras as further videos (``MEDIA_DESCRIPTOR``
  elements, each with an absolute ``file://`` URL, a URL relative to the ``.eaf`` and its MIME type; a
  LeRobot v3.0 episode sits inside a shared file, so its offset is the descriptor's ``TIME_ORIGIN``);
* one time-aligned tier per stream (``base``, ``left``, ``right``) whose annotations are the rows' kinds,
  taken from a controlled vocabulary (``base-kind`` or ``arm-kind``), and below each the child tiers
  ``STREAM:verb``, ``STREAM:object``, ``STREAM:event`` (controlled vocabulary ``event``),
  ``STREAM:provenance``, ``STREAM:confidence`` (the row's confidence and its reasons, design §5.1) and for
  the base ``base:direction``: Symbolic_Association tiers whose
  annotations each refer to their row's annotation (a row without a value, e.g. no object, has no child
  annotation there);
* in the ELAN file of corrected labels, under each stream tier also ``STREAM:review``: the reviewers' marks
  (a row's ``review_flag``, controlled vocabulary ``review``: ``wrong`` or ``unsure``), one annotation per
  marked row referring to the row's annotation; unmarked rows have none there;
* the ``phases`` tier and one ``reference:LEVEL`` tier per level of the dataset's own annotation.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from phaselabel._shared.atomic import atomic_write_bytes
from phaselabel.aggregate.rows import ARM_KINDS, STREAMS, StreamRow
from phaselabel.episode import ReferenceAnnotation
from phaselabel.export.media import EpisodeVideo, video_mime_type
from phaselabel.segment.pipeline import Phase

__all__ = [
    "BASE_KINDS",
    "CHILD_FIELDS",
    "EAF_CONSTRAINTS",
    "EVENTS",
    "PHASES_TIER",
    "REVIEW_FIELD",
    "REVIEW_MARKS",
    "MediaLink",
    "child_tier_id",
    "child_values",
    "eaf_bytes",
    "eaf_element",
    "media_link",
    "phase_value",
    "reference_tier_id",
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
#: Tier id of the phases.
PHASES_TIER = "phases"
#: Kinds of a base row (design §4).
BASE_KINDS: tuple[str, ...] = ("navigate", "turn", "idle")
#: Values of a row's ``event`` (design §4).
EVENTS: tuple[str, ...] = ("ACQUIRE", "RELEASE", "OTHERS", "STABLE")
#: The child tiers of every stream tier, in order (``direction`` only under ``base``).
CHILD_FIELDS: tuple[str, ...] = ("verb", "object", "event", "direction", "provenance", "confidence")
#: The child tier of a stream's review marks (``STREAM:review``, after the :data:`CHILD_FIELDS`), its linguistic
#: type and its vocabulary; only in the ELAN file of corrected labels.
REVIEW_FIELD = "review"
#: Values of a row's review mark (``review_flag``), as the review page's ``mark`` sets them.
REVIEW_MARKS: tuple[str, ...] = ("wrong", "unsure")

_XSI = "http://www.w3.org/2001/XMLSchema-instance"
_SCHEMA = "http://www.mpi.nl/tools/elan/EAFv3.0.xsd"
# the language ELAN gives a vocabulary nobody assigned one to ("undetermined", ISO 639-3 und)
_LANG_ID = "und"
_LANG_DEF = "http://cdb.iso.org/lg/CDB-00130975-001"
_LANG_LABEL = "undetermined (und)"
_CV_DESCRIPTIONS = {
    "base-kind": "what the mobile base does (design §4)",
    "arm-kind": "what an arm does (design §4)",
    "event": "the gripper event of a row: ACQUIRE, RELEASE, OTHERS or STABLE",
    REVIEW_FIELD: "a reviewer's mark of a row: wrong or unsure",
}


@dataclass(frozen=True, kw_only=True)
class MediaLink:
    """One ``MEDIA_DESCRIPTOR``: a video as ELAN links it.

    Attributes:
        url: absolute ``file://`` URL.
        relative_url: the URL relative to the ``.eaf`` file, e.g. ``./head.mp4`` or ``../videos/head.mp4``.
        mime_type: e.g. ``video/mp4``.
        time_origin_ms: the media time of the document's time 0, milliseconds (0: none written).
    """

    url: str
    relative_url: str | None = None
    mime_type: str = "video/mp4"
    time_origin_ms: int = 0

    def attributes(self) -> dict[str, str]:
        attrs = {"MEDIA_URL": self.url, "MIME_TYPE": self.mime_type}
        if self.relative_url is not None:
            attrs["RELATIVE_MEDIA_URL"] = self.relative_url
        if self.time_origin_ms:
            attrs["TIME_ORIGIN"] = str(self.time_origin_ms)
        return attrs


@dataclass
class _Tier:
    tier_id: str
    linguistic_type: str
    parent: str | None = None
    # alignable: (start_ms, end_ms, value); reference: (index of the parent's annotation, value)
    intervals: list[tuple[int, int, str]] = field(default_factory=list)
    refs: list[tuple[int, str]] = field(default_factory=list)


def to_ms(t_s: float) -> int:
    """Seconds to whole milliseconds (rounded half to even), as EAF time slots hold them."""
    return round(t_s * 1000.0)


def child_tier_id(stream: str, name: str) -> str:
    """Tier id of one field of a stream's rows, e.g. ``left:verb``."""
    return f"{stream}:{name}"


def child_values(row: StreamRow) -> dict[str, str]:
    """The child annotations of a row: field name to value, fields without a value left out.

    ``verb`` is the row's main verb, ``provenance`` its provenance joined by ``", "``; ``direction``
    only for base rows; ``confidence`` (design §5.1) the row's confidence with three decimals, then its reasons
    in parentheses joined by ``"; "`` (``0.667 (samples:verb 2/3; repair:R4)``), when it has one.
    """
    values = {
        "verb": row.verb,
        "object": row.object or "",
        "event": row.event,
        "direction": (row.direction or "") if row.stream == "base" else "",
        "provenance": ", ".join(row.provenance),
        "confidence": _confidence_value(row),
    }
    return {k: v for k, v in values.items() if v}


def _confidence_value(row: StreamRow) -> str:
    if row.confidence is None:
        return ""
    reasons = "; ".join(row.confidence_reasons)
    return f"{row.confidence:.3f}" + (f" ({reasons})" if reasons else "")


def phase_value(phase: Phase) -> str:
    """The annotation text of a phase: its label, then its context in parentheses, e.g. ``LEFT (NAV, TORSO)``."""
    return f"{phase.label} ({', '.join(phase.context)})" if phase.context else phase.label


def reference_tier_id(level: str) -> str:
    """Tier id of one reference annotation level, e.g. ``reference:subtask``."""
    return f"reference:{level}"


def _interval(start_s: float, end_s: float, value: str) -> tuple[int, int, str]:
    start = to_ms(start_s)
    # ELAN needs end > start; a sub-millisecond interval keeps one millisecond
    return start, max(to_ms(end_s), start + 1), value


def _kind_type(stream: str) -> str:
    return "base-kind" if stream == "base" else "arm-kind"


def _vocabularies(
    streams: Mapping[str, Sequence[StreamRow]], names: Sequence[str], marks: Mapping[str, Mapping[int, str]] | None
) -> dict[str, list[str]]:
    """The vocabularies (``review`` only with ``marks``): the design's values, then any other value the rows use
    (so every annotation is in its vocabulary)."""
    cvs = {"base-kind": list(BASE_KINDS), "arm-kind": list(ARM_KINDS), "event": list(EVENTS)}
    for name in names:
        for row in streams.get(name, ()):
            for cv, value in ((_kind_type(name), row.kind), ("event", row.event)):
                if value and value not in cvs[cv]:
                    cvs[cv].append(value)
    if marks is not None:
        cvs[REVIEW_FIELD] = list(REVIEW_MARKS)
        for name in names:
            for _, mark in sorted(marks.get(name, {}).items()):
                if mark not in cvs[REVIEW_FIELD]:
                    cvs[REVIEW_FIELD].append(mark)
    return cvs


def _check_marks(streams: Mapping[str, Sequence[StreamRow]], marks: Mapping[str, Mapping[int, str]]) -> None:
    for name, by_row in marks.items():
        n = len(streams.get(name, ()))
        for k, mark in by_row.items():
            if not 0 <= k < n:
                raise ValueError(f"a review mark for {name} row {k}, which does not exist (the stream has {n} rows)")
            if not mark:
                raise ValueError(f"the review mark of {name} row {k} is empty")


def _tiers(
    streams: Mapping[str, Sequence[StreamRow]],
    phases: Sequence[Phase],
    references: Sequence[ReferenceAnnotation],
    marks: Mapping[str, Mapping[int, str]] | None,
) -> list[_Tier]:
    tiers: list[_Tier] = []
    for name in list(STREAMS) + [n for n in streams if n not in STREAMS]:
        rows = streams.get(name, ())
        parent = _Tier(name, _kind_type(name), intervals=[_interval(r.start_s, r.end_s, r.kind) for r in rows])
        tiers.append(parent)
        for fname in CHILD_FIELDS:
            if fname == "direction" and name != "base":
                continue
            child = _Tier(child_tier_id(name, fname), fname, parent=name)
            for k, row in enumerate(rows):
                value = child_values(row).get(fname)
                if value:
                    child.refs.append((k, value))
            tiers.append(child)
        if marks is not None:
            review = _Tier(child_tier_id(name, REVIEW_FIELD), REVIEW_FIELD, parent=name)
            review.refs = sorted(marks.get(name, {}).items())
            tiers.append(review)
    tiers.append(_Tier(PHASES_TIER, "phase", intervals=[_interval(p.start_s, p.end_s, phase_value(p)) for p in phases]))
    by_level: dict[str, _Tier] = {}
    for ref in references:
        tier = by_level.get(ref.level)
        if tier is None:
            tier = by_level[ref.level] = _Tier(reference_tier_id(ref.level), "reference")
            tiers.append(tier)
        tier.intervals.append(_interval(ref.start_s, ref.end_s, ref.text))
    return tiers


#: Linguistic types: id -> (time-alignable, constraint, vocabulary).
_LINGUISTIC_TYPES: dict[str, tuple[bool, str | None, str | None]] = {
    "base-kind": (True, None, "base-kind"),
    "arm-kind": (True, None, "arm-kind"),
    "verb": (False, "Symbolic_Association", None),
    "object": (False, "Symbolic_Association", None),
    "event": (False, "Symbolic_Association", "event"),
    "direction": (False, "Symbolic_Association", None),
    "provenance": (False, "Symbolic_Association", None),
    "confidence": (False, "Symbolic_Association", None),
    REVIEW_FIELD: (False, "Symbolic_Association", REVIEW_FIELD),  # only with review marks
    "phase": (True, None, None),
    "reference": (True, None, None),
}


def _cve_id(cv: str, value: str) -> str:
    # CVE ids are XML ids in ELAN's files: letters, digits, '-', '_', '.'
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in value)
    return f"cve-{cv}-{safe}"


def eaf_element(
    streams: Mapping[str, Sequence[StreamRow]],
    *,
    phases: Sequence[Phase] = (),
    references: Sequence[ReferenceAnnotation] = (),
    media: Sequence[MediaLink] = (),
    marks: Mapping[str, Mapping[int, str]] | None = None,
    author: str = "phaselabel",
    date: datetime | None = None,
) -> ET.Element:
    """Build the ``ANNOTATION_DOCUMENT`` element.

    Tiers, in order: for each of ``base``, ``left``, ``right`` (always, possibly empty) and any further stream,
    the stream tier and its child tiers (:data:`CHILD_FIELDS`, then ``STREAM:review`` when ``marks`` is given);
    then ``phases`` (always) and one ``reference:LEVEL`` tier per reference level in order of first appearance.
    Annotation ids run ``a1, a2, …`` tier by tier; every time-aligned annotation has its own pair of time slots,
    numbered in time order.

    Args:
        streams: rows per stream name.
        phases: the episode's phases.
        references: the dataset's own annotation, if any.
        media: the videos, the main one first; none: no ``MEDIA_DESCRIPTOR``.
        marks: the review marks of corrected labels: per stream, row index to mark (:data:`REVIEW_MARKS`; another
            value joins the ``review`` vocabulary after them). Given, even empty, every stream tier gets its
            ``STREAM:review`` tier (linguistic type and vocabulary ``review``), one annotation per marked row;
            None (labels nobody reviewed): no review tier, type or vocabulary.
        author: the document's ``AUTHOR``.
        date: the document's ``DATE`` (now, UTC, when None).

    Returns:
        The root element.

    Raises:
        ValueError: a mark names a row its stream does not have, or is empty.
    """
    names = list(STREAMS) + [n for n in streams if n not in STREAMS]
    if marks is not None:
        _check_marks(streams, marks)
    tiers = _tiers(streams, phases, references, marks)
    vocabularies = _vocabularies(streams, names, marks)

    # time slots: two per time-aligned annotation, ids in time order (ties: tier order, then annotation order)
    slots: list[tuple[int, int]] = []  # (time, sequence)
    for tier in tiers:
        for start, end, _ in tier.intervals:
            slots += [(start, len(slots)), (end, len(slots) + 1)]
    slot_id = {seq: f"ts{k + 1}" for k, (_, seq) in enumerate(sorted(slots))}
    n_ann = sum(len(t.intervals) + len(t.refs) for t in tiers)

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
    for link in media:
        ET.SubElement(header, "MEDIA_DESCRIPTOR", link.attributes())
    ET.SubElement(header, "PROPERTY", {"NAME": "lastUsedAnnotationId"}).text = str(n_ann)

    time_order = ET.SubElement(root, "TIME_ORDER")
    for k, (time, _) in enumerate(sorted(slots)):
        ET.SubElement(time_order, "TIME_SLOT", {"TIME_SLOT_ID": f"ts{k + 1}", "TIME_VALUE": str(time)})

    ann = 0
    slot = 0
    ids: dict[str, list[str]] = {}  # tier id -> annotation ids of its time-aligned annotations
    for tier in tiers:
        attrs = {"LINGUISTIC_TYPE_REF": tier.linguistic_type, "TIER_ID": tier.tier_id}
        if tier.parent is not None:
            attrs["PARENT_REF"] = tier.parent
        el = ET.SubElement(root, "TIER", attrs)
        cv = _LINGUISTIC_TYPES[tier.linguistic_type][2]
        own = ids.setdefault(tier.tier_id, [])
        for _start, _end, value in tier.intervals:
            ann += 1
            own.append(f"a{ann}")
            a_attrs = {"ANNOTATION_ID": f"a{ann}", "TIME_SLOT_REF1": slot_id[slot], "TIME_SLOT_REF2": slot_id[slot + 1]}
            if cv is not None:
                a_attrs["CVE_REF"] = _cve_id(cv, value)
            slot += 2
            alignable = ET.SubElement(ET.SubElement(el, "ANNOTATION"), "ALIGNABLE_ANNOTATION", a_attrs)
            ET.SubElement(alignable, "ANNOTATION_VALUE").text = value
        parent_ids = ids[tier.parent] if tier.parent is not None else []  # refs exist on child tiers only
        for parent_index, value in tier.refs:
            ann += 1
            r_attrs = {"ANNOTATION_ID": f"a{ann}", "ANNOTATION_REF": parent_ids[parent_index]}
            if cv is not None:
                r_attrs["CVE_REF"] = _cve_id(cv, value)
            ref = ET.SubElement(ET.SubElement(el, "ANNOTATION"), "REF_ANNOTATION", r_attrs)
            ET.SubElement(ref, "ANNOTATION_VALUE").text = value

    for lt_id, (time_alignable, constraint, cv) in _LINGUISTIC_TYPES.items():
        if lt_id == REVIEW_FIELD and marks is None:
            continue
        lt = {"GRAPHIC_REFERENCES": "false", "LINGUISTIC_TYPE_ID": lt_id, "TIME_ALIGNABLE": str(time_alignable).lower()}
        if constraint is not None:
            lt["CONSTRAINTS"] = constraint
        if cv is not None:
            lt["CONTROLLED_VOCABULARY_REF"] = cv
        ET.SubElement(root, "LINGUISTIC_TYPE", lt)
    ET.SubElement(root, "LANGUAGE", {"LANG_DEF": _LANG_DEF, "LANG_ID": _LANG_ID, "LANG_LABEL": _LANG_LABEL})
    for stereotype, description in EAF_CONSTRAINTS:
        ET.SubElement(root, "CONSTRAINT", {"DESCRIPTION": description, "STEREOTYPE": stereotype})
    for cv_id, values in vocabularies.items():
        cv_el = ET.SubElement(root, "CONTROLLED_VOCABULARY", {"CV_ID": cv_id})
        ET.SubElement(cv_el, "DESCRIPTION", {"LANG_REF": _LANG_ID}).text = _CV_DESCRIPTIONS[cv_id]
        for value in values:
            entry = ET.SubElement(cv_el, "CV_ENTRY_ML", {"CVE_ID": _cve_id(cv_id, value)})
            ET.SubElement(entry, "CVE_VALUE", {"LANG_REF": _LANG_ID}).text = value
    return root


def eaf_bytes(root: ET.Element) -> bytes:
    """Serialise a document element as indented UTF-8 XML with a declaration (indents ``root`` in place)."""
    ET.register_namespace("xsi", _XSI)
    tree = ET.ElementTree(root)
    ET.indent(tree, space="    ")
    data: bytes = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    return data + b"\n"


def media_link(video: EpisodeVideo | str | os.PathLike[str], eaf_path: str | os.PathLike[str]) -> MediaLink:
    """How the ``.eaf`` at ``eaf_path`` links ``video``: absolute URL, relative URL, MIME type, time origin.

    Args:
        video: a camera's video (its offset becomes ``TIME_ORIGIN``), or a video file.
        eaf_path: the ``.eaf`` file the link is written into.
    """
    path, offset_s = (video.path, video.offset_s) if isinstance(video, EpisodeVideo) else (Path(video), 0.0)
    target = Path(path).resolve()
    rel = Path(os.path.relpath(target, Path(eaf_path).resolve().parent)).as_posix()
    return MediaLink(
        url=target.as_uri(),
        relative_url=rel if rel.startswith("../") else f"./{rel}",
        mime_type=video_mime_type(target),
        time_origin_ms=to_ms(offset_s),
    )


def write_eaf(
    path: str | os.PathLike[str],
    streams: Mapping[str, Sequence[StreamRow]],
    *,
    phases: Sequence[Phase] = (),
    references: Sequence[ReferenceAnnotation] = (),
    media: Sequence[EpisodeVideo | str | os.PathLike[str]] = (),
    marks: Mapping[str, Mapping[int, str]] | None = None,
    author: str = "phaselabel",
    date: datetime | None = None,
) -> Path:
    """Write an ELAN ``.eaf`` file atomically (see :func:`eaf_element`) and return its path.

    Args:
        path: the ``.eaf`` file.
        streams: rows per stream name.
        phases: the episode's phases.
        references: the dataset's own annotation, if any.
        media: the episode's videos, the main one (head camera) first, e.g. from
            :func:`~phaselabel.export.media.episode_videos`; each linked by :func:`media_link`.
        marks: the review marks of corrected labels, per stream row index to mark (see :func:`eaf_element`).
        author: the document's ``AUTHOR``.
        date: the document's ``DATE`` (now, UTC, when None).
    """
    target = Path(path)
    root = eaf_element(
        streams,
        phases=phases,
        references=references,
        media=[media_link(v, target) for v in media],
        marks=marks,
        author=author,
        date=date,
    )
    return atomic_write_bytes(target, eaf_bytes(root))
