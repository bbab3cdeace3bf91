"""A review study set up in the tests without a server: 8 s clips of a labels folder, reviewers ann, bob, cat."""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

from phaselabel.review.study import ClipConfig, Study, StudyConfig, build_clips, meta_for

#: The clip lengths of the test studies: 8 s clips (4 s to 16 s), so that an episode has several.
TEST_CLIPS = ClipConfig(clip_s=8.0, min_clip_s=4.0, max_clip_s=16.0)


def make_study(labels: Path, db: Path, reviewers: tuple[str, ...] = ("ann", "bob", "cat")) -> Study:
    """A new study of ``labels`` in ``db`` (seed 1) with ``reviewers`` registered in this order."""
    study = Study(db, config=StudyConfig(seed=1), labels_dir=labels)
    clips = build_clips(labels, dataset="ds", tasks={}, config=TEST_CLIPS)
    study.set_up(clips, meta_for(labels_dir=labels, dataset="ds", clip_config=ClipConfig()))
    for rid in reviewers:
        study.register(rid)
    return study


def inner_row(study: Study, episode: int, stream: str, *, min_frames: int = 0) -> tuple[str, int, dict[str, Any]]:
    """The first clip of ``episode`` holding a whole row of ``stream`` that is neither its first nor last row
    and is longer than ``min_frames`` frames: (clip id, row index, the original row)."""
    rows = study.original(episode).streams[stream]
    for c in study.clips.values():
        if c.episode_index != episode:
            continue
        for k, r in enumerate(rows[1:-1], start=1):
            if c.start_s <= r["start_s"] and r["end_s"] <= c.end_s and r["end_frame"] - r["start_frame"] > min_frames:
                return c.clip_id, k, r
    raise AssertionError(f"episode {episode} has no clip holding a whole inner {stream} row")


_CLIENT_IDS = itertools.count()


def correct(
    study: Study, who: str, clip: str, stream: str, row: int | None, action: str, **payload: Any
) -> dict[str, Any]:
    """Append one correction of ``who`` on ``clip`` (a fresh client id each time); the study's answer."""
    out: dict[str, Any] = study.append_correction(
        who, clip, stream=stream, row_index=row, action=action, payload=payload, client_id=f"{who}-{next(_CLIENT_IDS)}"
    )
    return out
