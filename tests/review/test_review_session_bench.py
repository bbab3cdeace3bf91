"""``bench/review_session.py`` on one short episode: its tables, and every wrong row corrected and exported.

The bench labels the episode through the test server answering as the noisy model (3 samples per phase), then
drives the real ``phaselabel review`` in headless Chromium by keys in both orders and reads back what
``review-export --corrected`` wrote.
"""

from __future__ import annotations

import importlib.util
import itertools
import re
import sys
from pathlib import Path
from types import ModuleType

import pytest

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def _bench() -> ModuleType:
    path = Path(__file__).resolve().parents[2] / "bench" / "review_session.py"
    spec = importlib.util.spec_from_file_location("review_session", path)
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = bench  # its dataclasses look their module up
    spec.loader.exec_module(bench)
    return bench


def _headers(text: str) -> list[tuple[str, ...]]:
    """The column names of every table in ``text`` (a line above a rule of dashes)."""
    lines = text.splitlines()
    return [
        tuple(re.split(r"\s{2,}", line.strip()))
        for line, rule in itertools.pairwise(lines)
        if rule and set(rule) == {"-", " "}
    ]


def test_the_session_bench_corrects_every_wrong_row_and_prints_its_tables(chromium: Path, tmp_path: Path) -> None:
    bench = _bench()
    report = bench.run_session(tmp_path, episodes=[("handover", 1)], unsure=0.6, p_wrong=0.6, steady=0.05)
    text = bench.format_report(report)
    assert _headers(text) == [bench.ORDER_COLUMNS, bench.EPISODE_COLUMNS, bench.RESPONSE_COLUMNS, bench.EXPORT_COLUMNS]
    assert bench.ORDER_COLUMNS[-1] == "x episode length" and "p95 ms" in bench.RESPONSE_COLUMNS
    wrong = sorted((w["episode"], w["stream"], w["row"]) for w in report["study"]["wrong"])
    assert wrong, "the noisy model made no wrong row: the test checks nothing"
    for order in bench.ORDERS:
        o = report["orders"][order]
        assert sorted((h["episode"], h["stream"], h["row"]) for h in o["handled"]) == wrong
        assert o["corrected"] == len(wrong) and o["wrong_left"] == 0 and o["exported_changed"] >= 1
        assert o["keys"] > 0 and o["untimed"] == []
    assert report["response"]["all"]["n"] > 10
