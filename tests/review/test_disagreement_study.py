"""The study's third-reviewer hand-off on the disagreements disagreement() now sees: another verb, a wrong mark."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from phaselabel.review.export import stream_winners
from support.review_study import correct, inner_row, make_study


def _conflicts(out: dict[str, Any]) -> list[tuple[str, str, list[str], str | None, str]]:
    return [(c["clip_id"], c["stream"], c["reviewers"], c["assigned_to"], c["why"]) for c in out["conflicts"]]


def test_disagreement_another_verb_goes_to_the_third_reviewer_one_in_form_only_does_not(
    labels_copy: Path, tmp_path: Path
) -> None:
    study = make_study(labels_copy, tmp_path / "review.sqlite")
    clip, k, r = inner_row(study, 0, "left")
    what = f"{r['kind']} ({r['object']})"
    assert correct(study, "ann", clip, "left", k, "set", verb="pushes")["conflicts"] == []
    assert correct(study, "bob", clip, "left", k, "set", verb="push")["conflicts"] == []  # one verb after normalising
    assert study.conflicts() == []
    out = correct(study, "bob", clip, "left", k, "set", verb="stir")
    assert _conflicts(out) == [(clip, "left", ["ann", "bob"], "cat", f"{what}: verb 'stir' against 'pushes'")]
    assert [(c["clip_id"], c["stream"], c["assigned_to"]) for c in study.conflicts()] == [(clip, "left", "cat")]
    # what cat's open page polls for: the clip, first in cat's queue, not answered yet; nothing for the others
    first = study.assignments("cat")[0]
    assert first["clip_id"] == clip
    assert study.handed("cat") == [
        {"clip_id": clip, "position": first["position"], "disputed": ["left"], "answered": 0}
    ]
    assert study.handed("ann") == study.handed("bob") == []
    # cat opens the clip: cat's rows of that stream win the export
    study.save_answers("cat", clip, {}, client_id="seen")
    winners = stream_winners(study, 0)
    assert (winners["left"].reviewer_id, winners["left"].rule) == ("cat", "third")
    study.close()


def test_disagreement_a_wrong_mark_goes_to_the_third_reviewer_unsure_does_not(
    labels_copy: Path, tmp_path: Path
) -> None:
    study = make_study(labels_copy, tmp_path / "review.sqlite")
    clip, k, r = inner_row(study, 1, "right")
    what = f"{r['kind']} ({r['object']})"
    assert correct(study, "ann", clip, "right", k, "mark", flag="unsure")["conflicts"] == []
    assert correct(study, "bob", clip, "right", k - 1, "mark", flag="unsure")["conflicts"] == []  # unsure vs none
    assert study.conflicts() == []
    out = correct(study, "bob", clip, "right", k, "mark", flag="wrong")
    assert _conflicts(out) == [(clip, "right", ["ann", "bob"], "cat", f"{what}: marked wrong against marked unsure")]
    study.close()
