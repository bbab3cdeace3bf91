from __future__ import annotations

import xml.etree.ElementTree as ET
from datetime import datetime, timezone
from pathlib import Path

import pytest

from phaselabel.aggregate.rows import ARM_KINDS, StreamRow
from phaselabel.episode import ReferenceAnnotation
from phaselabel.export.eaf import (
    BASE_KINDS,
    EAF_CONSTRAINTS,
    EVENTS,
    REVIEW_MARKS,
    child_values,
    eaf_element,
    phase_value,
    write_eaf,
)
from phaselabel.export.media import EpisodeVideo, episode_videos
from phaselabel.segment.gripper import GripperEvent
from phaselabel.segment.pipeline import Phase

pympi = pytest.importorskip("pympi")


def _row(
    stream: str, start: int, end: int, kind: str, verbs: tuple[str, ...], obj: str | None, **kw: object
) -> StreamRow:
    fields: dict[str, object] = {"event": "OTHERS", "provenance": ()}
    fields.update(kw)
    return StreamRow(
        stream=stream,  # type: ignore[arg-type]
        start_frame=start,
        end_frame=end,
        start_s=start / 30.0,
        end_s=end / 30.0,
        kind=kind,
        verbs=verbs,
        object=obj,
        description="",
        phase_ids=(0,),
        **fields,  # type: ignore[arg-type]
    )


def _streams() -> dict[str, list[StreamRow]]:
    return {
        "base": [_row("base", 0, 45, "navigate", ("drive",), None, direction="forward", provenance=("kinematic",))],
        "left": [],
        "right": [
            _row("right", 0, 20, "approach", ("reach",), "cup"),
            _row(
                "right",
                20,
                50,
                "grasp",
                ("pick up", "lift"),
                "cup",
                event="ACQUIRE",
                provenance=("llm", "R2"),
                gripper_events=(GripperEvent(arm="right", kind="close", frame=25, t_s=25 / 30),),
                confidence=0.8,
                confidence_reasons=("repair:R2",),
            ),
            _row("right", 50, 61, "idle", (), None),
        ],
    }


def _phases() -> list[Phase]:
    return [
        Phase(
            index=0,
            start_frame=0,
            end_frame=20,
            start_s=0.0,
            end_s=0.6666667,
            label="NAV",
            arm_state="RIGHT",
            base_label="NAV",
            torso_label="STABLE",
            context=("RIGHT",),
            events=(),
        ),
        Phase(
            index=1,
            start_frame=20,
            end_frame=61,
            start_s=0.6666667,
            end_s=2.0333333,
            label="RIGHT",
            arm_state="RIGHT",
            base_label="STABLE",
            torso_label="STABLE",
            context=(),
            events=(),
        ),
    ]


def _references() -> list[ReferenceAnnotation]:
    return [
        ReferenceAnnotation(start_s=0.0, end_s=1.5, text="go to the table", level="subtask"),
        ReferenceAnnotation(start_s=0.0, end_s=2.0, text="fetch the cup", level="task"),
        ReferenceAnnotation(start_s=1.5, end_s=2.0, text="pick up the cup", level="subtask"),
    ]


DATE = datetime(2026, 1, 2, 3, 4, 5, tzinfo=timezone.utc)
CHILDREN = {
    "base": ["base:verb", "base:object", "base:event", "base:direction", "base:provenance", "base:confidence"],
    "left": ["left:verb", "left:object", "left:event", "left:provenance", "left:confidence"],
    "right": ["right:verb", "right:object", "right:event", "right:provenance", "right:confidence"],
}
TIERS = [
    "base",
    *CHILDREN["base"],
    "left",
    *CHILDREN["left"],
    "right",
    *CHILDREN["right"],
    "phases",
    "reference:subtask",
    "reference:task",
]


def check_eaf_structure(path: Path) -> None:
    """What ELAN needs of an EAF 3.0 document beyond well-formed XML (the rules ELAN enforces when opening it).

    Element order as the EAF 3.0 schema gives it; unique annotation ids and time slots that exist; every tier's
    linguistic type exists; a tier with a Symbolic_Association type has a parent tier, holds only reference
    annotations, each referring to an annotation of its parent tier and at most one per parent annotation; a
    vocabulary type's annotations are entries of its vocabulary (with the matching ``CVE_REF``); every
    vocabulary's entries name a declared language.
    """
    root = ET.parse(path).getroot()
    order = ["HEADER", "TIME_ORDER", "TIER", "LINGUISTIC_TYPE", "LOCALE", "LANGUAGE", "CONSTRAINT"]
    order += ["CONTROLLED_VOCABULARY", "LEXICON_REF", "EXTERNAL_REF"]
    ranks = [order.index(child.tag) for child in root]
    assert ranks == sorted(ranks), [c.tag for c in root]
    header = root.find("HEADER")
    assert header is not None
    tags = [c.tag for c in header]
    assert tags == sorted(tags, key=["MEDIA_DESCRIPTOR", "LINKED_FILE_DESCRIPTOR", "PROPERTY"].index)
    slots = {ts.get("TIME_SLOT_ID") for ts in root.iter("TIME_SLOT")}
    types = {lt.get("LINGUISTIC_TYPE_ID"): lt.attrib for lt in root.iter("LINGUISTIC_TYPE")}
    languages = {lang.get("LANG_ID") for lang in root.iter("LANGUAGE")}
    cvs: dict[str | None, dict[str | None, str | None]] = {}
    for cv in root.iter("CONTROLLED_VOCABULARY"):
        entries = {}
        for entry in cv.iter("CV_ENTRY_ML"):
            (value,) = entry.findall("CVE_VALUE")
            assert value.get("LANG_REF") in languages
            entries[entry.get("CVE_ID")] = value.text
        cvs[cv.get("CV_ID")] = entries
    tiers = {t.get("TIER_ID"): t for t in root.iter("TIER")}
    owner: dict[str | None, str | None] = {}  # annotation id -> tier id
    for tier_id, tier in tiers.items():
        for ann in tier.iter("ALIGNABLE_ANNOTATION"):
            assert ann.get("ANNOTATION_ID") not in owner
            owner[ann.get("ANNOTATION_ID")] = tier_id
            assert ann.get("TIME_SLOT_REF1") in slots and ann.get("TIME_SLOT_REF2") in slots
        for ann in tier.iter("REF_ANNOTATION"):
            assert ann.get("ANNOTATION_ID") not in owner
            owner[ann.get("ANNOTATION_ID")] = tier_id
    last = max(int(str(a)[1:]) for a in owner)
    assert ("lastUsedAnnotationId", str(last)) in [(p.get("NAME"), p.text) for p in header.iter("PROPERTY")]
    for tier_id, tier in tiers.items():
        lt = types[tier.get("LINGUISTIC_TYPE_REF")]
        constraint = lt.get("CONSTRAINTS")
        annotations = [a for wrapper in tier.findall("ANNOTATION") for a in wrapper]
        if constraint == "Symbolic_Association":
            parent = tier.get("PARENT_REF")
            assert parent in tiers, f"{tier_id}: a Symbolic_Association tier needs a parent tier"
            assert lt.get("TIME_ALIGNABLE") == "false"
            assert all(a.tag == "REF_ANNOTATION" for a in annotations)
            refs = [a.get("ANNOTATION_REF") for a in annotations]
            assert all(owner.get(r) == parent for r in refs), f"{tier_id}: a reference outside its parent tier"
            assert len(refs) == len(set(refs)), f"{tier_id}: two annotations for one parent annotation"
        else:
            assert constraint is None and tier.get("PARENT_REF") is None
            assert lt.get("TIME_ALIGNABLE") == "true"
            assert all(a.tag == "ALIGNABLE_ANNOTATION" for a in annotations)
        cv_ref = lt.get("CONTROLLED_VOCABULARY_REF")
        if cv_ref is not None:
            for a in annotations:
                entries = cvs[cv_ref]
                value = a.findtext("ANNOTATION_VALUE")
                assert value in entries.values(), f"{tier_id}: {value!r} is not in vocabulary {cv_ref}"
                assert entries[a.get("CVE_REF")] == value


def test_child_values() -> None:
    right = _streams()["right"]
    assert [child_values(r) for r in right] == [
        {"verb": "reach", "object": "cup", "event": "OTHERS"},
        {
            "verb": "pick up",
            "object": "cup",
            "event": "ACQUIRE",
            "provenance": "llm, R2",
            "confidence": "0.800 (repair:R2)",
        },
        {"event": "OTHERS"},
    ]
    assert child_values(_streams()["base"][0]) == {
        "verb": "drive",
        "event": "OTHERS",
        "direction": "forward",
        "provenance": "kinematic",
    }
    assert [phase_value(p) for p in _phases()] == ["NAV (RIGHT)", "RIGHT"]


def test_pympi_reads_media_types_vocabularies_tiers_and_every_value(tmp_path: Path) -> None:
    head = tmp_path / "videos" / "head" / "episode_000003.mp4"
    wrist = tmp_path / "videos" / "wrist" / "file-000.mkv"
    path = write_eaf(
        tmp_path / "labels" / "episode.eaf",
        _streams(),
        phases=_phases(),
        references=_references(),
        media=[head, EpisodeVideo(camera="left_wrist", path=wrist, offset_s=12.3456)],
        date=DATE,
    )
    assert sorted(p.name for p in path.parent.iterdir()) == ["episode.eaf"]
    check_eaf_structure(path)
    eaf = pympi.Elan.Eaf(str(path))
    assert eaf.header == {"MEDIA_FILE": "", "TIME_UNITS": "milliseconds"}
    assert eaf.adocument["FORMAT"] == eaf.adocument["VERSION"] == "3.0"
    assert eaf.adocument["DATE"] == "2026-01-02T03:04:05+00:00"
    assert eaf.media_descriptors == [
        {
            "MEDIA_URL": head.resolve().as_uri(),
            "MIME_TYPE": "video/mp4",
            "RELATIVE_MEDIA_URL": "../videos/head/episode_000003.mp4",
        },
        {
            "MEDIA_URL": wrist.resolve().as_uri(),
            "MIME_TYPE": "video/x-matroska",
            "RELATIVE_MEDIA_URL": "../videos/wrist/file-000.mkv",
            "TIME_ORIGIN": "12346",
        },
    ]
    # linguistic types: time-aligned kinds with their vocabularies, symbolic associations for the fields
    assert eaf.linguistic_types == {
        "base-kind": {
            "GRAPHIC_REFERENCES": "false",
            "LINGUISTIC_TYPE_ID": "base-kind",
            "TIME_ALIGNABLE": "true",
            "CONTROLLED_VOCABULARY_REF": "base-kind",
        },
        "arm-kind": {
            "GRAPHIC_REFERENCES": "false",
            "LINGUISTIC_TYPE_ID": "arm-kind",
            "TIME_ALIGNABLE": "true",
            "CONTROLLED_VOCABULARY_REF": "arm-kind",
        },
        **{
            name: {
                "GRAPHIC_REFERENCES": "false",
                "LINGUISTIC_TYPE_ID": name,
                "TIME_ALIGNABLE": "false",
                "CONSTRAINTS": "Symbolic_Association",
                **({"CONTROLLED_VOCABULARY_REF": "event"} if name == "event" else {}),
            }
            for name in ("verb", "object", "event", "direction", "provenance", "confidence")
        },
        "phase": {"GRAPHIC_REFERENCES": "false", "LINGUISTIC_TYPE_ID": "phase", "TIME_ALIGNABLE": "true"},
        "reference": {"GRAPHIC_REFERENCES": "false", "LINGUISTIC_TYPE_ID": "reference", "TIME_ALIGNABLE": "true"},
    }
    assert eaf.constraints == dict(EAF_CONSTRAINTS) == pympi.Elan.Eaf.CONSTRAINTS
    assert eaf.languages == {"und": ("http://cdb.iso.org/lg/CDB-00130975-001", "undetermined (und)")}
    assert list(eaf.get_controlled_vocabulary_names()) == ["base-kind", "arm-kind", "event"]
    assert [v[0][0][0] for v in eaf.get_cv_entries("base-kind").values()] == list(BASE_KINDS)
    assert [v[0][0][0] for v in eaf.get_cv_entries("arm-kind").values()] == list(ARM_KINDS)
    assert [v[0][0][0] for v in eaf.get_cv_entries("event").values()] == list(EVENTS)
    assert all(
        v[0][0][1] == "und" for cv in ("base-kind", "arm-kind", "event") for v in eaf.get_cv_entries(cv).values()
    )
    assert eaf.get_cv_entries("event")["cve-event-ACQUIRE"] == ([("ACQUIRE", "und", None)], None)
    assert eaf.get_cv_descriptions("arm-kind") == [("und", "what an arm does (design §4)")]
    # tiers, their types and parents
    assert list(eaf.get_tier_names()) == TIERS
    types = {t: eaf.get_parameters_for_tier(t)["LINGUISTIC_TYPE_REF"] for t in TIERS}
    assert types == {
        "base": "base-kind",
        "left": "arm-kind",
        "right": "arm-kind",
        **{c: c.split(":")[1] for cs in CHILDREN.values() for c in cs},
        "phases": "phase",
        "reference:subtask": "reference",
        "reference:task": "reference",
    }
    for stream, children in CHILDREN.items():
        assert eaf.get_child_tiers_for(stream) == children
        assert all(eaf.get_parameters_for_tier(c)["PARENT_REF"] == stream for c in children)
    assert not any("PARENT_REF" in eaf.get_parameters_for_tier(t) for t in ("base", "phases", "reference:task"))
    # every value, field by field: the kinds on the stream tiers, each field on its child tier
    aligned = {t: sorted(eaf.get_annotation_data_for_tier(t)) for t in ("base", "left", "right", "phases")}
    assert aligned == {
        "base": [(0, 1500, "navigate")],
        "left": [],
        "right": [(0, 667, "approach"), (667, 1667, "grasp"), (1667, 2033, "idle")],
        "phases": [(0, 667, "NAV (RIGHT)"), (667, 2033, "RIGHT")],
    }
    refs = {c: sorted(eaf.get_ref_annotation_data_for_tier(c)) for cs in CHILDREN.values() for c in cs}
    assert refs == {
        "base:verb": [(0, 1500, "drive", "navigate")],
        "base:object": [],
        "base:event": [(0, 1500, "OTHERS", "navigate")],
        "base:direction": [(0, 1500, "forward", "navigate")],
        "base:provenance": [(0, 1500, "kinematic", "navigate")],
        "base:confidence": [],
        "left:verb": [],
        "left:object": [],
        "left:event": [],
        "left:provenance": [],
        "left:confidence": [],
        "right:verb": [(0, 667, "reach", "approach"), (667, 1667, "pick up", "grasp")],
        "right:object": [(0, 667, "cup", "approach"), (667, 1667, "cup", "grasp")],
        "right:event": [
            (0, 667, "OTHERS", "approach"),
            (667, 1667, "ACQUIRE", "grasp"),
            (1667, 2033, "OTHERS", "idle"),
        ],
        "right:provenance": [(667, 1667, "llm, R2", "grasp")],
        "right:confidence": [(667, 1667, "0.800 (repair:R2)", "grasp")],
    }
    assert sorted(eaf.get_annotation_data_for_tier("reference:subtask")) == [
        (0, 1500, "go to the table"),
        (1500, 2000, "pick up the cup"),
    ]
    assert eaf.get_annotation_data_for_tier("reference:task") == [(0, 2000, "fetch the cup")]
    # annotation ids a1..a22 tier by tier; time slots numbered in time order, two per time-aligned annotation
    assert ("lastUsedAnnotationId", "22") in eaf.properties
    assert sorted(eaf.annotations, key=lambda a: int(a[1:])) == [f"a{k}" for k in range(1, 23)]
    times = [eaf.timeslots[f"ts{k}"] for k in range(1, len(eaf.timeslots) + 1)]
    assert times == sorted(times) and len(times) == 2 * 9


def test_values_outside_the_design_vocabulary_are_added_to_it(tmp_path: Path) -> None:
    rows = {"left": [_row("left", 0, 30, "wipe", ("wipe",), "table", event="WIPE")]}
    path = write_eaf(tmp_path / "x.eaf", rows, date=DATE)
    check_eaf_structure(path)
    eaf = pympi.Elan.Eaf(str(path))
    assert [v[0][0][0] for v in eaf.get_cv_entries("arm-kind").values()] == [*ARM_KINDS, "wipe"]
    assert [v[0][0][0] for v in eaf.get_cv_entries("event").values()] == [*EVENTS, "WIPE"]


def test_without_media_there_is_no_media_descriptor(tmp_path: Path) -> None:
    path = write_eaf(tmp_path / "x.eaf", {"right": _streams()["right"][:1]}, date=DATE)
    check_eaf_structure(path)
    eaf = pympi.Elan.Eaf(str(path))
    assert eaf.media_descriptors == []
    assert list(eaf.get_tier_names()) == [t for t in TIERS if not t.startswith("reference:")]
    assert eaf.get_annotation_data_for_tier("right") == [(0, 667, "approach")]
    text = path.read_text(encoding="utf-8")
    assert text.startswith("<?xml version='1.0' encoding='UTF-8'?>\n<ANNOTATION_DOCUMENT ")
    assert 'xsi:noNamespaceSchemaLocation="http://www.mpi.nl/tools/elan/EAFv3.0.xsd"' in text


def test_element_order_follows_the_eaf_schema() -> None:
    root = eaf_element(_streams(), phases=_phases(), date=DATE)
    tags = [child.tag for child in root]
    assert tags == (
        ["HEADER", "TIME_ORDER"]
        + ["TIER"] * 20
        + ["LINGUISTIC_TYPE"] * 10
        + ["LANGUAGE"]
        + ["CONSTRAINT"] * 4
        + ["CONTROLLED_VOCABULARY"] * 3
    )
    header = root.find("HEADER")
    assert header is not None and [c.tag for c in header] == ["PROPERTY"]


def test_review_marks_are_a_review_tier_under_every_stream(tmp_path: Path) -> None:
    """The ELAN file of corrected labels: under each stream tier, after its other child tiers, ``STREAM:review``
    (type and vocabulary ``review``) holds one annotation per marked row, referring to that row's annotation."""
    marks = {"right": {1: "wrong", 2: "unsure"}, "base": {}}
    path = write_eaf(tmp_path / "x.eaf", _streams(), phases=_phases(), marks=marks, date=DATE)
    check_eaf_structure(path)
    eaf = pympi.Elan.Eaf(str(path))
    tiers = ["base", *CHILDREN["base"], "base:review", "left", *CHILDREN["left"], "left:review"]
    tiers += ["right", *CHILDREN["right"], "right:review", "phases"]
    assert list(eaf.get_tier_names()) == tiers
    for stream in ("base", "left", "right"):
        assert eaf.get_child_tiers_for(stream) == [*CHILDREN[stream], f"{stream}:review"]
        assert eaf.get_parameters_for_tier(f"{stream}:review") == {
            "LINGUISTIC_TYPE_REF": "review",
            "TIER_ID": f"{stream}:review",
            "PARENT_REF": stream,
        }
    assert eaf.get_ref_annotation_data_for_tier("right:review") == [
        (667, 1667, "wrong", "grasp"),
        (1667, 2033, "unsure", "idle"),
    ]
    assert eaf.get_ref_annotation_data_for_tier("base:review") == []
    assert eaf.get_ref_annotation_data_for_tier("left:review") == []
    assert eaf.linguistic_types["review"] == {
        "GRAPHIC_REFERENCES": "false",
        "LINGUISTIC_TYPE_ID": "review",
        "TIME_ALIGNABLE": "false",
        "CONSTRAINTS": "Symbolic_Association",
        "CONTROLLED_VOCABULARY_REF": "review",
    }
    assert list(eaf.get_controlled_vocabulary_names()) == ["base-kind", "arm-kind", "event", "review"]
    assert eaf.get_cv_entries("review") == {
        "cve-review-wrong": ([("wrong", "und", None)], None),
        "cve-review-unsure": ([("unsure", "und", None)], None),
    }
    assert eaf.get_cv_descriptions("review") == [("und", "a reviewer's mark of a row: wrong or unsure")]
    # 19 annotations without marks (5 base, 12 right, 2 phases), then the two marks
    assert ("lastUsedAnnotationId", "21") in eaf.properties
    assert REVIEW_MARKS == ("wrong", "unsure")


def test_without_marks_there_is_no_review_tier_and_with_none_given_they_are_empty(tmp_path: Path) -> None:
    plain = eaf_element(_streams(), date=DATE)
    assert not [t for t in plain.iter("TIER") if str(t.get("TIER_ID")).endswith(":review")]
    assert "review" not in {lt.get("LINGUISTIC_TYPE_ID") for lt in plain.iter("LINGUISTIC_TYPE")}
    assert "review" not in {cv.get("CV_ID") for cv in plain.iter("CONTROLLED_VOCABULARY")}
    empty = eaf_element(_streams(), phases=_phases(), marks={}, date=DATE)
    tags = [child.tag for child in empty]
    assert tags == (
        ["HEADER", "TIME_ORDER"]
        + ["TIER"] * 23
        + ["LINGUISTIC_TYPE"] * 11
        + ["LANGUAGE"]
        + ["CONSTRAINT"] * 4
        + ["CONTROLLED_VOCABULARY"] * 4
    )
    review = [t for t in empty.iter("TIER") if str(t.get("TIER_ID")).endswith(":review")]
    assert [t.get("TIER_ID") for t in review] == ["base:review", "left:review", "right:review"]
    assert all(len(t) == 0 for t in review)


def test_a_mark_outside_the_vocabulary_joins_it_and_a_mark_of_no_row_is_an_error(tmp_path: Path) -> None:
    path = write_eaf(tmp_path / "x.eaf", _streams(), marks={"right": {0: "check"}}, date=DATE)
    check_eaf_structure(path)
    eaf = pympi.Elan.Eaf(str(path))
    assert [v[0][0][0] for v in eaf.get_cv_entries("review").values()] == ["wrong", "unsure", "check"]
    assert eaf.get_ref_annotation_data_for_tier("right:review") == [(0, 667, "check", "approach")]
    with pytest.raises(ValueError, match=r"a review mark for right row 3, which does not exist \(the stream has 3"):
        eaf_element(_streams(), marks={"right": {3: "wrong"}})
    with pytest.raises(ValueError, match="a review mark for left row 0, which does not exist"):
        eaf_element(_streams(), marks={"left": {0: "wrong"}})
    with pytest.raises(ValueError, match="the review mark of right row 0 is empty"):
        eaf_element(_streams(), marks={"right": {0: ""}})


def test_sub_millisecond_interval_keeps_one_millisecond(tmp_path: Path) -> None:
    row = _row("left", 0, 1, "contact", ("touch",), "button")
    row = StreamRow(**{**row.__dict__, "end_s": 0.0004})
    path = write_eaf(tmp_path / "tiny.eaf", {"left": [row]}, date=DATE)
    eaf = pympi.Elan.Eaf(str(path))
    assert eaf.get_annotation_data_for_tier("left") == [(0, 1, "contact")]
    assert eaf.get_ref_annotation_data_for_tier("left:object") == [(0, 1, "button", "contact")]


@pytest.mark.slow
def test_labelled_lerobot_episode_links_its_videos_with_the_packed_offset(tmp_path: Path) -> None:
    """Label a LeRobot v3.0 dataset whose two episodes share one mp4 per camera: the second episode's
    ``labels.eaf`` links the head video first, the other cameras after it, with the episode's offset as
    ``TIME_ORIGIN``."""
    from phaselabel.datasets import synthetic
    from phaselabel.datasets.source import open_source
    from phaselabel.reason.backends.kinematic import KinematicBackend
    from phaselabel.run import label_dataset
    from phaselabel.testing.lerobot_writer import write_lerobot

    items = [
        synthetic.generate("pick_place", seed=0, fps=15.0, episode_index=0),
        synthetic.generate("handover", seed=1, fps=15.0, episode_index=1),
    ]
    ds = write_lerobot(items, tmp_path / "ds", version="v3.0", episodes_per_file=2, video_size=(32, 32))
    source = open_source(str(ds), profile="galaxea")
    summary = label_dataset(source, tmp_path / "labels", indices=[1], backend=KinematicBackend(), figures=False)
    assert summary.to_dict()["episodes_done"] == 1
    episode = source.load(1)
    try:
        videos = episode_videos(episode)
    finally:
        episode.close()
    assert videos[0].camera == "head" and len(videos) >= 2
    assert videos[0].offset_s == pytest.approx(items[0].episode.n_frames / 15.0, abs=1e-3)
    eaf_path = tmp_path / "labels" / "episode_000001" / "labels.eaf"
    check_eaf_structure(eaf_path)
    eaf = pympi.Elan.Eaf(str(eaf_path))
    assert [m["MEDIA_URL"] for m in eaf.media_descriptors] == [v.path.as_uri() for v in videos]
    assert all(m["MIME_TYPE"] == "video/mp4" for m in eaf.media_descriptors)
    assert all(m["TIME_ORIGIN"] == str(round(videos[0].offset_s * 1000)) for m in eaf.media_descriptors)
    for m, v in zip(eaf.media_descriptors, videos, strict=True):
        rel = m["RELATIVE_MEDIA_URL"]
        assert rel.startswith("../../ds/videos/")
        assert (eaf_path.parent / rel).resolve() == v.path
    # the stream tiers hold the rows of streams.json, one kind per row
    from phaselabel.export.streams import read_streams

    doc = read_streams(tmp_path / "labels" / "episode_000001" / "streams.json")
    for stream in ("base", "left", "right"):
        assert [a[2] for a in sorted(eaf.get_annotation_data_for_tier(stream))] == [r.kind for r in doc.streams[stream]]
