"""End to end: ``phaselabel label`` composes handovers and bimanual lifts against a model that slips.

The OpenAI test server answers with the scripted model (``support/scripted_model.py``) making every slip of
:func:`~phaselabel.testing.scripted.slips_for` once: synonyms from an object list that names things twice
(:func:`~phaselabel.testing.scripted.with_synonyms`), a name change during a hold, a wrong ``same_object``, a
release of nothing held. The composed rows must still be the truth's, each true object must have one name,
and ``streams.json`` (schema version 2) must say so.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest

from phaselabel.cli import main
from phaselabel.datasets import synthetic
from phaselabel.evaluate.composition import composition_score, object_names
from phaselabel.export.streams import read_streams, rows_from_file
from phaselabel.testing.scripted import SYNONYMS, ScriptedAnswers, slips_for, with_synonyms
from support.oai_server import OpenAITestServer, schema_inventory
from support.scripted_model import ScriptedModel, phase_range

_GENERATE = synthetic.generate
SEED = 1
FPS = 15.0


def _with_synonyms(*args: Any, **kwargs: Any) -> synthetic.SyntheticEpisode:
    """A synthetic episode whose object list also names each object by its synonyms."""
    item = _GENERATE(*args, **kwargs)
    episode = dataclasses.replace(item.episode, objects=with_synonyms(item.episode.objects))
    return dataclasses.replace(item, episode=episode)


def _holds(holders: list[dict[str, Any]], arm: str) -> list[tuple[float, float]]:
    """The intervals in which ``arm`` holds something, from the ``holders`` records (left/right/both joined)."""
    out: list[tuple[float, float]] = []
    for h in sorted(holders, key=lambda h: h["start_frame"]):
        if h["holder"] not in (arm, "both"):
            continue
        if out and abs(out[-1][1] - h["start_s"]) < 1e-6:
            out[-1] = (out[-1][0], h["end_s"])
        else:
            out.append((h["start_s"], h["end_s"]))
    return out


# per scenario: the holders' sequence and the contradictions the scripted slips cause (seed 1, 15 Hz)
EXPECTED = {
    "handover": (
        ["right", "both", "left"],
        # the wrong same_object falls in the first hold, while only the right hand holds
        {
            "consistency:name-change": 5,
            "consistency:same-object": 1,
            "possession:grasp-of-nothing": 2,
            "possession:release-of-nothing": 1,
        },
    ),
    "bimanual_lift": (
        ["right", "both", "right", "right", "both", "left"],
        {"consistency:name-change": 8, "possession:grasp-of-nothing": 2, "possession:release-of-nothing": 1},
    ),
}


@pytest.mark.parametrize("scenario", ["handover", "bimanual_lift"])
def test_label_composes_the_truth_despite_the_slips(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, scenario: str
) -> None:
    monkeypatch.setenv("OPENAI_API_KEY", "test-key")
    monkeypatch.setattr(synthetic, "generate", _with_synonyms)  # the source generates through the module
    item = _with_synonyms(scenario, seed=SEED, fps=FPS)
    obj = item.truth.compositions[0].object
    assert item.episode.objects[-1] in SYNONYMS[obj]  # the inventory the model sees names the object twice
    slips = slips_for(item.truth)
    assert slips.name_change_s and slips.wrong_same_object_s and slips.spurious_release_s
    model = ScriptedModel(item.truth, slips=slips)
    out = tmp_path / "out"
    with OpenAITestServer(answer=model) as server:
        args = ["label", f"synthetic:{scenario}:{SEED}@15", "--out", str(out), "--model", "test-vl"]
        args += ["--base-url", server.url, "--no-figures", "-q", "--executor", "inline"]
        assert main(args) == 0
    assert not server.errors and all(not r.problems for r in server.requests)
    # the server served the in-process scripted answers: the same, phase by phase, for the prompts' time ranges
    fresh = ScriptedAnswers(item.truth, slips)
    expected = [fresh.answer(*phase_range(r), schema_inventory(r)) for r in server.requests]
    reasoning = json.loads((out / "episode_000000" / "reasoning.json").read_text(encoding="utf-8"))
    assert [p["answer"] for p in reasoning["phases"]] == expected
    assert set(schema_inventory(server.requests[0])) == set(item.episode.objects)
    path = out / "episode_000000" / "streams.json"
    rows = rows_from_file(read_streams(path))

    # the composed rows are the truth's (role, partner stream, object, ±0.5 s) and nothing else
    score = composition_score(rows, item.truth)
    assert score.hits == score.true == score.predicted > 0
    # one name per true object, the object's own (the synonym became its synonym), and nothing left for review
    assert object_names(rows, item.truth) == {obj: {obj}}
    assert all(not r.flags for stream in rows.values() for r in stream)

    doc = json.loads(path.read_text(encoding="utf-8"))
    assert doc["schema_version"] == 2
    assert doc["objects"] == [{"name": obj, "synonyms": list(SYNONYMS[obj])}]
    assert doc["inventory_source"] == "dataset"
    holders, consistency = EXPECTED[scenario]
    assert [h["holder"] for h in doc["holders"]] == holders
    assert {h["object"] for h in doc["holders"]} == {obj}
    # who holds what when is the truth's possession, to within one frame
    for arm in ("left", "right"):
        true = [(p.start_s, p.end_s) for p in item.truth.possession.get(arm, ())]
        found = _holds(doc["holders"], arm)
        assert len(found) == len(true), arm
        for (a, b), (c, d) in zip(found, true, strict=True):
            assert abs(a - c) <= 1.0 / FPS + 1e-6 and abs(b - d) <= 1.0 / FPS + 1e-6, (arm, (a, b), (c, d))
    # the contradictions, repaired and counted: the renamed hold, the hallucinated left release, grasps not yet held
    assert doc["consistency"] == consistency
    # and the run summary counts them, repaired apart from flagged
    summary = json.loads((out / "run_summary.json").read_text(encoding="utf-8"))
    assert summary["consistency"] == {"repaired": consistency, "flagged": {}}
    # composed rows name their partner, which names them back with the same composition
    composed = 0
    for stream in ("left", "right"):
        for i, row in enumerate(doc["streams"][stream]):
            if row["composition"] is None:
                assert row["partner"] is None and row["role"] is None
                continue
            composed += 1
            partner = row["partner"]
            back = doc["streams"][partner["stream"]][partner["index"]]
            assert partner["stream"] != stream and back["partner"] == {"stream": stream, "index": i}
            assert back["composition"] == row["composition"] and row["object"] == obj
            if row["composition"] == "handover":
                assert {row["role"], back["role"]} == {"give", "receive"}
            else:
                assert row["role"] is None and back["kind"] == row["kind"]
    assert composed == score.predicted
