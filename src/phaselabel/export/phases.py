"""``phases.json`` (design §7): the schema, its writer and a validating reader."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from phaselabel._shared.atomic import atomic_write_json
from phaselabel._shared.runs import true_runs
from phaselabel._version import __version__
from phaselabel.export.document import read_document
from phaselabel.segment.gripper import CloseEvidence, EventRole, HoldEvidence
from phaselabel.segment.pipeline import Segmentation
from phaselabel.segment.possession import PossessionTrack, Sources

__all__ = [
    "PHASES_SCHEMA_VERSION",
    "ArmKinematicsRecord",
    "EventRecord",
    "HoldRecord",
    "PhaseRecord",
    "PhaseSpan",
    "PhasesFile",
    "PossessionSourceRecord",
    "activity_runs",
    "arm_kinematics_records",
    "hold_records",
    "phases_document",
    "possession_sources",
    "read_phases",
    "write_phases",
]

#: Version of the ``phases.json`` layout; bump it (and keep a reader) when a field is renamed or removed.
PHASES_SCHEMA_VERSION = 1


class EventRecord(BaseModel):
    """A gripper event: arm, kind, frame and time (seconds); ``role`` and ``evidence`` once classified (design §2.3)."""

    model_config = ConfigDict(extra="allow")
    arm: Literal["left", "right"]
    kind: Literal["close", "open"]
    frame: int = Field(ge=0)
    t_s: float
    role: EventRole | None = None
    evidence: CloseEvidence | None = None


class HoldRecord(BaseModel):
    """One interval in which an arm holds something, ``[start_frame, end_frame)``, with its evidence.

    ``object`` is the held object's name as the arm's rows give it (``streams.json``; None in ``phases.json``).
    """

    model_config = ConfigDict(extra="allow")
    start_frame: int = Field(ge=0)
    end_frame: int = Field(ge=1)
    start_s: float
    end_s: float
    evidence: HoldEvidence
    object: str | None = None


class PossessionSourceRecord(BaseModel):
    """What one arm's possession track was inferred from: the effector, the signals used, notes in words."""

    model_config = ConfigDict(extra="allow")
    effector: Literal["gripper", "hand"]
    sources: Sources
    notes: list[str]


class ArmKinematicsRecord(BaseModel):
    """Where an ``arm_signal: "fk"`` arm's end-effector poses came from: forward kinematics of its joints (design §2.6).

    Attributes:
        robot: the robot description's name.
        source: ``example-robot-data`` for a built-in description, else the description file.
        reference_frame: the frame the poses are expressed in (the robot's torso or base link).
        ee_frame: the end-effector frame.
        joints: dataset joint name -> model joint name, for every driven joint.
        chain: the model joints from the reference frame to the end effector.
        held: chain joints the dataset does not drive and the value they were held at (rad or m).
    """

    model_config = ConfigDict(extra="allow")
    robot: str
    source: str
    reference_frame: str
    ee_frame: str
    joints: dict[str, str]
    chain: list[str] = Field(default_factory=list)
    held: dict[str, float] = Field(default_factory=dict)


class PhaseSpan(BaseModel):
    """Where a phase lies: its index, half-open frame range and time range in seconds."""

    model_config = ConfigDict(extra="allow")
    index: int = Field(ge=0)
    start_frame: int = Field(ge=0)
    end_frame: int = Field(ge=1)
    start_s: float
    end_s: float


class PhaseRecord(PhaseSpan):
    """One phase: its span, primary label, context and events."""

    label: Literal["LEFT", "RIGHT", "BOTH", "TORSO", "NAV", "STABLE"]
    context: list[str]
    events: list[EventRecord]


class PhasesFile(BaseModel):
    """The whole ``phases.json`` document."""

    model_config = ConfigDict(extra="allow")
    schema_version: Literal[1]
    episode_index: int
    fps: float
    n_frames: int
    phases: list[PhaseRecord]
    events: list[EventRecord]
    possession: dict[str, list[HoldRecord]] = Field(default_factory=dict)
    possession_sources: dict[str, PossessionSourceRecord] = Field(default_factory=dict)
    arm_signal: dict[str, Literal["ee", "fk", "joints"]] = Field(default_factory=dict)
    arm_kinematics: dict[str, ArmKinematicsRecord] = Field(default_factory=dict)


def hold_records(track: PossessionTrack, objects: Sequence[str | None] | None = None) -> list[dict[str, object]]:
    """The JSON records of a track's holds (:class:`HoldRecord`), each with its object (None unless given)."""
    names = list(objects) if objects is not None else [None] * len(track.holds)
    return [
        HoldRecord(
            start_frame=h.start_frame,
            end_frame=h.end_frame,
            start_s=round(h.start_s, 6),
            end_s=round(h.end_s, 6),
            evidence=h.evidence,
            object=name,
        ).model_dump()
        for h, name in zip(track.holds, names, strict=True)
    ]


def possession_sources(tracks: Mapping[str, PossessionTrack]) -> dict[str, dict[str, object]]:
    """Per arm, the JSON record of what its track was inferred from (:class:`PossessionSourceRecord`)."""
    return {
        arm: PossessionSourceRecord(effector=t.effector, sources=t.sources, notes=list(t.notes)).model_dump()
        for arm, t in tracks.items()
    }


def arm_kinematics_records(seg: Segmentation) -> dict[str, dict[str, object]]:
    """Per ``arm_signal: "fk"`` arm, the JSON record of the model and frames its poses came from."""
    return {arm: ArmKinematicsRecord.model_validate(p).model_dump() for arm, p in sorted(seg.arm_kinematics.items())}


def activity_runs(seg: Segmentation) -> dict[str, list[list[int]]]:
    """Per stream, the half-open frame runs ``[start, end)`` in which it moves by itself.

    ``left``/``right``: arm activity after removing torso-carried motion; ``base``: NAV activity
    (absent without a base); ``torso_only``: torso motion while both arms are still.
    """
    masks = {arm: seg.arm_active[arm] for arm in sorted(seg.arm_active)}
    if seg.base is not None:
        masks["base"] = seg.base.mask
    masks["torso_only"] = seg.torso.torso_only
    out: dict[str, list[list[int]]] = {}
    for name, mask in masks.items():
        starts, ends = true_runs(mask)
        out[name] = [[int(a), int(b)] for a, b in zip(starts, ends, strict=True)]
    return out


def phases_document(seg: Segmentation, *, extra: dict[str, object] | None = None) -> dict[str, object]:
    """The JSON document for one segmentation (design §7 keys plus provenance)."""
    doc: dict[str, object] = {
        "schema_version": PHASES_SCHEMA_VERSION,
        "episode_index": seg.episode_index,
        "episode_id": seg.episode_id,
        "fps": seg.fps,
        "n_frames": seg.n_frames,
        "duration_s": round(float(seg.timestamps[-1] - seg.timestamps[0] + 1.0 / seg.fps), 6),
        "arm_signal": seg.arm_signal,
        "arm_kinematics": arm_kinematics_records(seg),
        "phases": [p.to_dict() for p in seg.phases],
        "events": [e.to_dict() for e in seg.events],
        "possession": {arm: hold_records(track) for arm, track in seg.possession.items()},
        "possession_sources": possession_sources(seg.possession),
        "activity": activity_runs(seg),
        "segment_config": seg.config.to_dict(),
        "generator": f"phaselabel {__version__}",
    }
    if extra:
        doc.update(extra)
    return doc


def write_phases(path: str | os.PathLike[str], seg: Segmentation, *, extra: dict[str, object] | None = None) -> Path:
    """Write ``phases.json`` atomically and return its path."""
    return atomic_write_json(path, phases_document(seg, extra=extra))


def read_phases(path: str | os.PathLike[str]) -> PhasesFile:
    """Read and validate a ``phases.json``.

    Raises:
        PhaselabelError: the file is not valid JSON, has an unknown schema version or misses fields.
    """
    return read_document(path, PhasesFile, what="phases.json", versions={"schema_version": PHASES_SCHEMA_VERSION})
