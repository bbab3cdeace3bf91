"""A model server that cannot serve the run stops the command before any episode: exit 2, nothing written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from phaselabel.cli import main
from support.oai_server import OpenAITestServer

LABEL = ["label", "synthetic:pick_place:0@15", "--executor", "inline", "--no-figures", "-q"]


def _run(args: list[str], out: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = main([*args, "--out", str(out)])
    return code, capsys.readouterr().err


def test_an_unreachable_server_is_exit_2_before_any_episode(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, err = _run([*LABEL, "--model", "gpt-4o", "--base-url", "http://127.0.0.1:9/v1"], tmp_path / "out", capsys)
    assert code == 2
    assert "phaselabel: error: cannot reach the model server at http://127.0.0.1:9/v1" in err
    assert "(is it running, and is --base-url right?)" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_an_unknown_model_is_exit_2_naming_what_the_server_serves(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with OpenAITestServer() as srv:
        code, err = _run([*LABEL, "--model", "gpt-4o", "--base-url", srv.url], tmp_path / "out", capsys)
        assert srv.requests == []  # no chat request was made
    assert code == 2
    assert f"model 'gpt-4o' at {srv.url}: the server does not serve this model (it serves: test-vl)" in err
    assert not (tmp_path / "out").exists()


def test_a_refused_key_is_exit_2_before_any_episode(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("OPENAI_API_KEY", "sk-wrong")
    with OpenAITestServer(api_key="sk-right") as srv:
        code, err = _run([*LABEL, "--model", "test-vl", "--base-url", srv.url], tmp_path / "out", capsys)
        assert srv.requests == []
    assert code == 2 and "the server refused the API key" in err and "check --api-key-env" in err
    assert not (tmp_path / "out").exists()
    monkeypatch.setenv("OPENAI_API_KEY", "sk-right")
    with OpenAITestServer(api_key="sk-right") as srv:
        code, _ = _run([*LABEL, "--model", "test-vl", "--base-url", srv.url], tmp_path / "ok", capsys)
        assert len(srv.requests) > 0
    assert code == 0 and (tmp_path / "ok" / "episode_000000" / "streams.json").is_file()


def test_phases_that_fell_back_are_named_fail_the_run_and_are_redone(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    with OpenAITestServer(faults=[("400", "the model is overloaded")]) as srv:
        args = [*LABEL, "--model", "test-vl", "--base-url", srv.url, "--max-retries", "0", "--no-cache"]
        code, err = _run(args, out, capsys)
        assert code == 1
        assert "1 phase(s) of 1 episode(s) fell back to the offline answer because the model failed" in err
        assert "  episode 0: phases 0\n" in err
        summary = json.loads((out / "run_summary.json").read_text())
        assert summary["fallback_phases"] == 1 and summary["fallbacks"] == [{"episode_index": 0, "phases": [0]}]
        assert summary["reasoning"]["fallbacks"] == {"backend_error": 1}
        assert json.loads((out / "episode_000000" / "streams.json").read_text())["fallback_phases"] == [0]
        # the rerun asks the model again for that episode (the server answers now), and the run is clean
        code, err = _run(args, out, capsys)
        assert code == 0 and "fell back" not in err
        summary = json.loads((out / "run_summary.json").read_text())
        assert (summary["episodes_done"], summary["episodes_skipped"], summary["fallback_phases"]) == (1, 0, 0)


def test_allow_fallback_exits_0_and_counts_the_episode_done(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    with OpenAITestServer(faults=[("400", "broken")]) as srv:
        args = [*LABEL, "--model", "test-vl", "--base-url", srv.url, "--max-retries", "0", "--allow-fallback"]
        code, err = _run(args, out, capsys)
        assert code == 0 and "--allow-fallback: counted as done" in err
        n = len(srv.requests)
        code, _ = _run(args, out, capsys)
        assert code == 0 and len(srv.requests) == n  # nothing asked again
    assert json.loads((out / "run_summary.json").read_text())["episodes_skipped"] == 1
