from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from phaselabel.cli import main
from phaselabel.export import read_phases
from phaselabel.export.reasoning import read_reasoning
from support.oai_server import OpenAITestServer


def test_reason_the_sample_offline(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reason", "sample", "--out", str(tmp_path), "-q"]) == 0  # no --model: kinematic
    folder = tmp_path / "episode_000000"
    phases = read_phases(folder / "phases.json")
    doc = read_reasoning(folder / "reasoning.json")
    assert doc.backend == "kinematic" and not doc.visual and doc.episode_index == 0
    assert [p.index for p in doc.phases] == [p.index for p in phases.phases]
    assert all(p.provenance == ["kinematic"] and not p.visual and p.attempts == 0 for p in doc.phases)
    assert all(p.answer.summary.endswith("(kinematic evidence only, not visual)") for p in doc.phases)
    assert not (tmp_path / "vl_cache.sqlite").exists()
    out = capsys.readouterr().out
    assert f"reasoned 1 episode(s), {len(doc.phases)} phases with kinematic" in out and "not visual" in out
    lines = out.splitlines()
    assert lines[0] == (
        f"reasoned 1 episode(s), {len(doc.phases)} phases with kinematic (kinematic-v1), "
        "kinematic evidence only, not visual; 0 failed"
    )
    assert re.fullmatch(
        r"  VL calls 0, cached hits 0, fallbacks none; tokens in 0, out 0; estimated cost 0\.0000 "
        r"\(at 0 in / 0 out per million tokens\); wall \d+\.\d s",
        lines[1],
    )
    assert lines[2:] == [
        f"outputs: {tmp_path}/episode_XXXXXX/ (first: {folder / 'reasoning.json'})",
        f"summary: {tmp_path / 'reason_summary.json'}",
    ]
    summary = json.loads((tmp_path / "reason_summary.json").read_text())
    reasoning = summary["reasoning"]
    assert reasoning["vl_calls"] == 0 and summary["episodes_done"] == 1 and reasoning["backend"] == "kinematic"
    assert summary["stage"] == "reason" and summary["phases"] == reasoning["phases"] == len(doc.phases)
    assert main(["reason", "sample", "--out", str(tmp_path), "--backend", "kinematic", "-q"]) == 0


def test_reason_with_an_openai_endpoint_caches_and_prices(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("PHASELABEL_TEST_KEY", "sk-from-env")
    out = tmp_path / "out"
    with OpenAITestServer() as srv:
        args = [
            "reason",
            "synthetic:pick_place:1",
            "--out",
            str(out),
            "--backend",
            "openai",
            "--model",
            "test-vl",
            "--base-url",
            srv.url,
            "--api-key-env",
            "PHASELABEL_TEST_KEY",
            "--max-in-flight",
            "2",
            "--timeout-s",
            "5",
            "--seed",
            "7",
            "--price-in",
            "2.5",
            "--price-out",
            "10",
            "-q",
        ]
        assert main(args) == 0
        n = len(srv.requests)
        assert n > 0 and all(not r.problems for r in srv.requests)
        assert all(r.headers.get("authorization") == "Bearer sk-from-env" for r in srv.requests)
        assert {r.body.get("seed") for r in srv.requests} == {7}
        printed = capsys.readouterr().out
        doc = read_reasoning(out / "episode_000000" / "reasoning.json")
        assert doc.backend == "openai" and doc.model == "test-vl" and doc.visual and len(doc.phases) == n
        summary = json.loads((out / "reason_summary.json").read_text())["reasoning"]
        assert summary["vl_calls"] == n and summary["cached_hits"] == 0
        cost = (summary["tokens_in"] * 2.5 + summary["tokens_out"] * 10) / 1e6
        assert summary["estimated_cost"] == pytest.approx(cost, abs=1e-6) and cost > 0
        assert f"VL calls {n}, cached hits 0" in printed and f"estimated cost {cost:.4f}" in printed
        assert (out / "vl_cache.sqlite").exists()

        assert main(args) == 0  # rerun: every phase from the cache
        assert len(srv.requests) == n
        assert f"VL calls 0, cached hits {n}" in capsys.readouterr().out

        assert main([*args, "--repeat", "1"]) == 0  # a repeat index asks again, into its own file
        assert len(srv.requests) == 2 * n
        assert read_reasoning(out / "episode_000000" / "reasoning_repeat1.json").repeat == 1
        assert json.loads((out / "reason_summary_repeat1.json").read_text())["reasoning"]["repeat"] == 1
        assert json.loads((out / "reason_summary.json").read_text())["reasoning"]["repeat"] == 0  # not overwritten

        assert main([*args, "--no-cache"]) == 0
        assert len(srv.requests) == 3 * n


def test_reason_flag_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reason", "sample", "--out", str(tmp_path), "--backend", "openai"]) == 2
    assert "--backend openai needs --model" in capsys.readouterr().err
    assert main(["reason", "sample", "--out", str(tmp_path), "--backend", "kinematic", "--model", "x"]) == 2
    assert "apply to --backend openai" in capsys.readouterr().err
    assert main(["reason", "sample", "--out", str(tmp_path), "--max-in-flight", "0"]) == 2
    assert "max_in_flight" in capsys.readouterr().err
