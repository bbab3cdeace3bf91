from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from phaselabel.cli import main
from phaselabel.errors import ConfigError, PhaselabelError
from phaselabel.evaluate.stability import (
    FIELDS,
    PAPER_FIELDS,
    StabilityConfig,
    classify,
    stability_counts,
    stability_from_dir,
)
from phaselabel.reason.schema import PhaseAnswer
from support.oai_server import OpenAITestServer, RecordedRequest

DATASET = "synthetic:pick_place:1"  # 7 phases; inventory cup, box, table
N_PHASES = 7


def _args(out: Path, url: str, *extra: str) -> list[str]:
    return [
        "stability",
        DATASET,
        "--out",
        str(out),
        "--backend",
        "openai",
        "--model",
        "test-vl",
        "--base-url",
        url,
        "--api-key-env",
        "PHASELABEL_NO_SUCH_KEY",
        "--max-in-flight",
        "1",
        "--timeout-s",
        "5",
        "-q",
        *extra,
    ]


def test_deterministic_server_agrees_fully(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    with OpenAITestServer() as srv:
        assert main(_args(out, srv.url, "--per-episode")) == 0
        assert len(srv.requests) == 3 * N_PHASES  # the repeat index bypasses the cache
        assert all(not r.problems for r in srv.requests)
        printed = capsys.readouterr().out
        assert "aggregate (full)" in printed and "100.0%" in printed and "per episode" in printed
        doc = json.loads((out / "stability.json").read_text())
        assert doc["repeats"] == [1, 2, 3] and doc["aggregate"]["full_rate"] == 1.0
        assert doc["aggregate"]["split_rate"] == 0.0
        for name in FIELDS:
            assert doc["fields"][name]["split"] == 0 and doc["fields"][name]["majority"] == 0
        assert doc["fields"]["left_verb"]["phases"] == N_PHASES
        assert doc["fields"]["base_target"]["phases"] == 0  # the base never moves in pick_place
        for k in (1, 2, 3):
            assert (out / "episode_000000" / f"reasoning_repeat{k}.json").is_file()
        assert not (out / "episode_000000" / "reasoning.json").exists()
        assert main(_args(out, srv.url)) == 0  # an identical rerun: every repeat from the cache
        assert len(srv.requests) == 3 * N_PHASES
        assert "backend calls 0, cached hits 21" in capsys.readouterr().out
    assert (out / "stability.csv").read_text().startswith("episode,field,phases,full,majority,split")


def _scripted() -> Any:
    """Answers by request order (one episode, one request in flight): repeat r = k // 7, phase p = k % 7."""
    lock = threading.Lock()
    seen = [0]

    def answer(request: RecordedRequest) -> dict[str, Any]:
        with lock:
            k = seen[0]
            seen[0] += 1
        r, p = divmod(k, N_PHASES)
        left_verb = "hold"
        if p == 0:
            left_verb = ("reach", "reach", "grasp")[r]  # raw majority; classes approach, approach, grasp
        if p == 1:
            left_verb = ("reach", "extend", "hover")[r]  # raw split; every class approach
        right_object = "box" if p == 2 and r == 2 else "cup"
        nav = ("table", "shelf", "door")[r] if p == 0 else None
        return {
            "summary": "scripted",
            "nav_target": nav,
            "left": {"verb": left_verb, "object": None, "contact": False, "event": "OTHERS"},
            "right": {"verb": "idle", "object": right_object, "contact": False, "event": "STABLE"},
            "holding": {"left": None, "right": None, "same_object": False},
        }

    return answer


def test_scripted_variation_gives_exact_counts(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with OpenAITestServer(answer=_scripted()) as srv:
        assert main(_args(out, srv.url, "--base-target", "always", "--no-cache")) == 0
        assert len(srv.requests) == 3 * N_PHASES
    doc = json.loads((out / "stability.json").read_text())
    f = doc["fields"]

    def counts(name: str) -> tuple[int, int, int]:
        return f[name]["full"], f[name]["majority"], f[name]["split"]

    assert counts("left_verb") == (5, 1, 1)
    assert counts("left_verb_class") == (6, 1, 0)
    assert counts("right_object") == (6, 1, 0)
    assert counts("base_target") == (6, 0, 1)
    for name in ("left_object", "left_event", "right_verb", "right_event", "left_possession", "right_possession"):
        assert counts(name) == (7, 0, 0)
    assert doc["aggregate"]["pairs"] == 9 * N_PHASES
    assert doc["aggregate"]["full_rate"] == pytest.approx((9 * N_PHASES - 4) / (9 * N_PHASES))
    assert doc["aggregate"]["split_rate"] == pytest.approx(2 / (9 * N_PHASES))
    assert doc["aggregate_normalised"]["full_rate"] == pytest.approx((9 * N_PHASES - 3) / (9 * N_PHASES))
    # the same counts straight from the files, and the default rule (base target in moving phases only)
    again = stability_from_dir(out, config=StabilityConfig(base_target="always"))
    assert again.totals["left_verb"].split == 1
    moving_only = stability_from_dir(out)
    assert moving_only.totals["base_target"].n == 0


def test_missing_repeat_and_config_errors(tmp_path: Path) -> None:
    with pytest.raises(PhaselabelError, match="no episode has every stability repeat"):
        stability_from_dir(tmp_path)
    (tmp_path / "episode_000000").mkdir()
    with pytest.raises(PhaselabelError, match=r"missing reasoning_repeat1\.json"):
        stability_from_dir(tmp_path)
    with pytest.raises(ConfigError, match="repeats"):
        StabilityConfig(repeats=1)
    with pytest.raises(SystemExit) as exit_info:  # stability numbers its own repeats: --repeat is not a flag of it
        main(["stability", DATASET, "--out", str(tmp_path), "--repeat", "2"])
    assert exit_info.value.code == 2


def test_kinematic_backend_runs_offline(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["stability", DATASET, "--out", str(tmp_path), "--repeats", "2", "-q"]) == 0
    assert "deterministic" in capsys.readouterr().err
    report = stability_from_dir(tmp_path, config=StabilityConfig(repeats=2))
    assert report.aggregate.rate("full") == 1.0


def test_classify() -> None:
    assert classify(["a", "a", "a"]) == "full"
    assert classify(["a", "b", "a"]) == "majority"
    assert classify(["a", "b", None]) == "split"
    assert classify([None, None]) == "full" and classify(["a", "b"]) == "split"
    with pytest.raises(ValueError, match="at least 2"):
        classify(["a"])


def _answer(verb: str, obj: str | None, event: str, held: str | None) -> PhaseAnswer:
    arm = {"verb": verb, "object": obj, "contact": held is not None, "event": event}
    return PhaseAnswer.model_validate(
        {
            "summary": "s",
            "nav_target": obj,
            "left": arm,
            "right": arm,
            "holding": {"left": held, "right": None, "same_object": False},
        }
    )


_answers = st.builds(
    _answer,
    st.sampled_from(("reach", "grasp", "hold", "lift", "move to")),
    st.sampled_from((None, "cup", "box")),
    st.sampled_from(("ACQUIRE", "RELEASE", "OTHERS", "STABLE")),
    st.sampled_from((None, "cup")),
)


@settings(max_examples=50, deadline=None)
@given(
    st.integers(2, 4).flatmap(lambda r: st.lists(st.lists(_answers, min_size=r, max_size=r), min_size=1, max_size=6))
)
def test_counts_sum_to_phases(phases: list[list[PhaseAnswer]]) -> None:
    repeats = [[p[r] for p in phases] for r in range(len(phases[0]))]
    counts = stability_counts(repeats)
    for name in FIELDS:
        assert counts[name].n == len(phases)
        rate = counts[name].rate("full")
        assert rate is not None and 0.0 <= rate <= 1.0
    # where verb, event and contact agree the class agrees too
    same = sum(1 for p in phases if len({(a.left.verb, a.left.event, a.left.contact) for a in p}) == 1)
    assert counts["left_verb_class"].full >= same
    assert set(PAPER_FIELDS) < set(FIELDS)
