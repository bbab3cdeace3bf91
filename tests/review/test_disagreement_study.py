"""The study's third-reviewer hand-off on the disagreements disagreement() now sees: another verb, a wrong mark."""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

from phaselabel.review.export import stream_winners
from phaselabel.review.study import ClipConfig, Study, StudyConfig, build_clips, meta_for

_N = itertools.count()


def _study(labels: Path, db: Path) -> Study:
    study = Study(db, config=StudyConfig(seed=1), labels_dir=labels)
    clips = build_clips(labels, dataset="ds", tasks={}, config=ClipConfig(clip_s=8.0, min_clip_s=4.0, max_clip_s=16.0))
    study.set_up(clips, meta_for(labels_dir=labels, dataset="ds", clip_config=ClipConfig()))
    for rid in ("ann", "bob", "cat"):
        study.register(rid)
    return study


def _inner(study: Study, episode: int, stream: str) -> tuple[str, int, dict[str, Any]]:
    """A clip of the episode holding a whole inner row of the stream, and that row."""
    rows = study.original(episode).streams[stream]
    for c in study.clips.values():
        if c.episode_index != episode:
            continue
        for k, r in enumerate(rows[1:-1], start=1):
            if c.start_s <= r["start_s"] and r["end_s"] <= c.end_s:
                return c.clip_id, k, r
    raise AssertionError("no inner row")


def _do(study: Study, who: str, clip: str, stream: str, row: int, action: str, **payload: Any) -> dict[str, Any]:
    return study.append_correction(
        who, clip, stream=stream, row_index=row, action=action, payload=payload, client_id=f"{who}-{next(_N)}"
    )


def _conflicts(out: dict[str, Any]) -> list[tuple[str, str, list[str], str | None, str]]:
    return [(c["clip_id"], c["stream"], c["reviewers"], c["assigned_to"], c["why"]) for c in out["conflicts"]]


def test_disagreement_another_verb_goes_to_the_third_reviewer_one_in_form_only_does_not(
    labels_copy: Path, tmp_path: Path
) -> None:
    study = _study(labels_copy, tmp_path / "review.sqlite")
    clip, k, r = _inner(study, 0, "left")
    what = f"{r['kind']} ({r['object']})"
    assert _do(study, "ann", clip, "left", k, "set", verb="pushes")["conflicts"] == []
    assert _do(study, "bob", clip, "left", k, "set", verb="push")["conflicts"] == []  # one verb after normalising
    assert study.conflicts() == []
    out = _do(study, "bob", clip, "left", k, "set", verb="stir")
    assert _conflicts(out) == [(clip, "left", ["ann", "bob"], "cat", f"{what}: verb 'stir' against 'pushes'")]
    assert [(c["clip_id"], c["stream"], c["assigned_to"]) for c in study.conflicts()] == [(clip, "left", "cat")]
    # cat opens the clip: cat's rows of that stream win the export
    study.save_answers("cat", clip, {}, client_id="seen")
    winners = stream_winners(study, 0)
    assert (winners["left"].reviewer_id, winners["left"].rule) == ("cat", "third")
    study.close()


def test_disagreement_a_wrong_mark_goes_to_the_third_reviewer_unsure_does_not(
    labels_copy: Path, tmp_path: Path
) -> None:
    study = _study(labels_copy, tmp_path / "review.sqlite")
    clip, k, r = _inner(study, 1, "right")
    what = f"{r['kind']} ({r['object']})"
    assert _do(study, "ann", clip, "right", k, "mark", flag="unsure")["conflicts"] == []
    assert _do(study, "bob", clip, "right", k - 1, "mark", flag="unsure")["conflicts"] == []  # unsure vs none
    assert study.conflicts() == []
    out = _do(study, "bob", clip, "right", k, "mark", flag="wrong")
    assert _conflicts(out) == [(clip, "right", ["ann", "bob"], "cat", f"{what}: marked wrong against marked unsure")]
    study.close()
