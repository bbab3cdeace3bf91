"""End to end: ``phaselabel label`` against the test server scripted to answer like a real model.

The scripted model (``support/scripted_model.py``) sees the ground truth, but words it the way models
do: synonyms, a different phrasing in every adjacent phase, and (where asked) a hallucinated release.
The aggregated rows must still match the ground-truth label streams.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from phaselabel.cli import main
from phaselabel.datasets.synthetic import generate
from phaselabel.evaluate.compare import class_accuracy
from phaselabel.evaluate.truth import truth_stream_labels
from phaselabel.export.streams import read_streams
from support.oai_server import OpenAITestServer
from support.scripted_model import ScriptedModel


def _label(tmp_path: Path, spec: str, model: ScriptedModel) -> tuple[Path, OpenAITestServer]:
    out = tmp_path / "out"
    with OpenAITestServer(answer=model) as server:
        args = ["label", spec, "--out", str(out), "--model", "test-vl", "--base-url", server.url, "--no-figures", "-q"]
        assert main(args) == 0
    assert not server.errors
    assert all(not r.problems for r in server.requests)
    return out, server


@pytest.mark.slow
def test_synonyms_inconsistent_verbs_and_a_spurious_release_still_give_the_true_rows(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("OPENAI_API_KEY", "test-key")
    item = generate("long_hold", seed=0, fps=15)
    model = ScriptedModel(item.truth, spurious_release_s=15.0)  # mid-hold: the gripper never opens there
    out, server = _label(tmp_path, "synthetic:long_hold:0@15", model)
    doc = read_streams(out / "episode_000000" / "streams.json")
    left = doc.streams["left"]
    # the model used eight different phrasings for the left arm and a hallucinated release ...
    assert len({v for arm, v in model.verbs if arm == "left"}) >= 6
    assert ("left", "set down") in model.verbs  # the hallucination (first release phrasing)
    # ... and the rows are still: idle, grasp the bottle, hold it, release it, idle
    assert [(r.kind, r.object) for r in left] == [
        ("idle", None),
        ("grasp", "bottle"),
        ("hold", "bottle"),
        ("release", "bottle"),
        ("idle", None),
    ]
    hold = left[2]
    assert "R4:hold" in hold.provenance  # the unsupported release became part of the hold
    assert hold.start_s < 15.0 < hold.end_s
    truth_rows = truth_stream_labels(item.truth)
    ts = item.episode.timestamps
    assert class_accuracy(left, truth_rows["left"], ts) >= 0.95
    assert class_accuracy(doc.streams["right"], truth_rows["right"], ts) >= 0.95
    summary = json.loads((out / "run_summary.json").read_text())
    assert summary["repairs"]["R4:hold"] == 1
    assert summary["unknown_verbs"] == {}
    assert summary["reasoning"]["vl_calls"] == len(server.requests)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["pick_place", "handover", "async_bimanual", "kitchen"])
def test_scripted_model_rows_match_ground_truth(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, scenario: str) -> None:
    monkeypatch.setenv("OPENAI_API_KEY", "test-key")
    item = generate(scenario, seed=1, fps=15)
    out, _ = _label(tmp_path, f"synthetic:{scenario}:1@15", ScriptedModel(item.truth))
    doc = read_streams(out / "episode_000000" / "streams.json")
    truth_rows = truth_stream_labels(item.truth)
    ts = item.episode.timestamps
    for arm in ("left", "right"):
        # the same rows as the truth, in order, with the right objects ...
        expected = [(iv.label, iv.target if iv.label != "idle" else None) for iv in truth_rows[arm]]
        assert [(r.kind, r.object) for r in doc.streams[arm]] == expected, arm
        # ... and their boundaries close enough that most of the time is labelled right (phases are
        # shared by both arms, so one arm's row can end where the other arm stops moving)
        assert class_accuracy(doc.streams[arm], truth_rows[arm], ts) >= 0.85, arm
