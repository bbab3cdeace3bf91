"""``label --samples K`` and ``label --dry-run`` end to end against the real test server (no mocks)."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import pytest

from phaselabel.cli import main
from phaselabel.datasets.synthetic import generate
from phaselabel.export.streams import read_streams
from support.oai_server import OpenAITestServer
from support.scripted_model import ScriptedModel

SPEC = "synthetic:pick_place:0"


def _spend(text: str) -> dict[str, int]:
    found = re.search(
        r"would spend: (\d+) model calls for (\d+) phases .*?\((\d+) sample\(s\) per phase, (\d+) answer\(s\) already "
        r"cached\), (\d+) pictures; tokens in ([\d,]+) \(text ([\d,]+), images ([\d,]+)\)",
        text,
    )
    assert found, text
    keys = ("calls", "phases", "k", "cached", "pictures", "tokens_in", "text", "images")
    return {k: int(v.replace(",", "")) for k, v in zip(keys, found.groups(), strict=True)}


def test_samples_dry_run_and_rerun(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("OPENAI_API_KEY", "test-key")
    out = tmp_path / "out"
    item = generate("pick_place", seed=0)
    with OpenAITestServer(answer=ScriptedModel(item.truth)) as server:
        base = ["label", SPEC, "--out", str(out), "--model", "test-vl", "--base-url", server.url, "--no-figures", "-q"]

        # a dry run asks nothing, writes nothing, and counts K calls per phase
        assert main([*base, "--samples", "3", "--dry-run"]) == 0
        planned = _spend(capsys.readouterr().out)
        assert server.requests == [] and not out.exists()
        assert planned["k"] == 3 and planned["calls"] == 3 * planned["phases"] and planned["cached"] == 0

        assert main([*base, "--samples", "3"]) == 0
        capsys.readouterr()
        n = planned["phases"]
        assert len(server.requests) == 3 * n and all(not r.problems for r in server.requests)
        assert {r.body["temperature"] for r in server.requests} == {0.7}
        assert [sorted(r.body["seed"] for r in server.requests[3 * i : 3 * i + 3]) for i in range(n)] == [[0, 1, 2]] * n
        # the estimate's text tokens against what was sent (the server's own characters / 4): the later prompts
        # carry the real previous answer, the estimate an offline one of about the same length
        sent_text = sum((r.body["messages"][0]["content"].__len__() + len(r.prompt_text)) // 4 for r in server.requests)
        assert abs(planned["text"] - sent_text) <= 0.1 * sent_text
        assert planned["pictures"] == sum(len(r.images) for r in server.requests)

        # every row has a confidence with reasons; the tables carry them; reasoning.json keeps the votes
        doc = read_streams(out / "episode_000000" / "streams.json")
        rows = [r for rows in doc.streams.values() for r in rows]
        assert all(r.confidence is not None and 0.0 <= r.confidence <= 1.0 for r in rows)
        assert not any("samples:single answer" in r.confidence_reasons for r in rows)
        with (out / "labels.csv").open(encoding="utf-8") as f:
            table = list(csv.DictReader(f))
        assert len(table) == len(rows) and all(line["confidence"] != "" for line in table)
        reasoning = json.loads((out / "episode_000000" / "reasoning.json").read_text())
        assert all(len(p["samples"]) == 3 and set(p["votes"]) >= {"left.verb"} for p in reasoning["phases"])

        # a rerun is free and the dry run says so; with more samples the first phase needs only the new ones, and
        # every later phase all K (its prompt carries a vote over 5 samples, not known before it is asked)
        assert main([*base, "--samples", "3", "--force"]) == 0
        assert len(server.requests) == 3 * n
        capsys.readouterr()
        assert main([*base, "--samples", "3", "--force", "--dry-run"]) == 0
        again = _spend(capsys.readouterr().out)
        assert again["calls"] == 0 and again["cached"] == 3 * n and again["tokens_in"] == 0
        assert main([*base, "--samples", "5", "--force", "--dry-run"]) == 0
        more = _spend(capsys.readouterr().out)
        assert more["calls"] == 2 + 5 * (n - 1) and more["cached"] == 3
    assert not server.errors and len(server.requests) == 3 * n


def test_dry_run_of_the_offline_reasoner_and_samples_it_ignores(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["label", SPEC, "--out", str(tmp_path / "o"), "--samples", "3", "--dry-run"]) == 0
    captured = capsys.readouterr()
    assert "no model calls: the offline kinematic reasoner answers from the signals" in captured.out
    assert "--samples 3 applies to a model backend" in captured.err


def test_bad_samples_are_refused_before_any_work(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["label", SPEC, "--out", str(tmp_path / "o"), "--samples", "0"]) == 2
    assert "ReasonConfig.samples must be an integer >= 1, got 0" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_reason_samples_each_phase_k_times(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("OPENAI_API_KEY", "test-key")
    out = tmp_path / "r"
    with OpenAITestServer() as server:
        args = ["reason", SPEC, "--out", str(out), "--model", "test-vl", "--base-url", server.url, "-q"]
        assert main([*args, "--samples", "2", "--sample-temperature", "0.4"]) == 0
    reasoning = json.loads((out / "episode_000000" / "reasoning.json").read_text())
    n = len(reasoning["phases"])
    assert len(server.requests) == 2 * n and {r.body["temperature"] for r in server.requests} == {0.4}
    assert all(len(p["samples"]) == 2 and p["attempts"] == 2 for p in reasoning["phases"])
    assert "2 samples per phase at temperature 0.4, majority-voted" in capsys.readouterr().out
