"""The stream-aggregation figure (phaselabel.plots.plot_streams): valid PNGs, sized by duration, robust to gaps."""

from __future__ import annotations

import struct
from dataclasses import dataclass, replace
from pathlib import Path

import pytest

from phaselabel import plots
from phaselabel.aggregate import aggregate
from phaselabel.aggregate.rows import StreamRow
from phaselabel.datasets.synthetic import generate
from phaselabel.episode import Episode
from phaselabel.reason.backends.kinematic import kinematic_answer
from phaselabel.reason.evidence import build_evidence
from phaselabel.reason.schema import PhaseAnswer
from phaselabel.segment import segment_episode
from phaselabel.segment.pipeline import Phase
from support.answered import answered

pytest.importorskip("matplotlib")

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@dataclass(frozen=True)
class _Labelled:
    """One episode with its phases, kinematic answers and aggregated stream rows."""

    episode: Episode
    phases: list[Phase]
    answers: list[PhaseAnswer]
    streams: dict[str, list[StreamRow]]


def _labelled(scenario: str) -> _Labelled:
    ep = generate(scenario).episode
    seg = segment_episode(ep)
    answers: list[PhaseAnswer] = []
    prev: PhaseAnswer | None = None
    for ev in build_evidence(ep, seg):
        prev = kinematic_answer(replace(ev, previous=prev))
        answers.append(prev)
    streams = aggregate(
        answered(seg.phases, answers, [["kinematic"]] * len(answers)), seg.events, timestamps=ep.timestamps, fps=ep.fps
    )
    return _Labelled(ep, list(seg.phases), answers, streams)


def _png_size(path: Path) -> tuple[int, int]:
    """Width and height of a PNG from its IHDR chunk, after checking the signature."""
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    return int(width), int(height)


@pytest.fixture(scope="module")
def short() -> _Labelled:
    return _labelled("mobile_manipulation")


@pytest.fixture(scope="module")
def long() -> _Labelled:
    return _labelled("kitchen")


def test_writes_valid_png(short: _Labelled, tmp_path: Path) -> None:
    out = plots.plot_streams(
        short.phases, short.answers, short.streams, tmp_path / "sub" / "streams.png", reference=short.episode.reference
    )
    assert out == tmp_path / "sub" / "streams.png"
    assert out.is_file()
    width, height = _png_size(out)
    assert width > 0 and height > 0
    assert not list(out.parent.glob(".*.tmp"))  # atomic write leaves no temporary behind


def test_wider_for_longer_episode(short: _Labelled, long: _Labelled, tmp_path: Path) -> None:
    assert long.episode.duration_s > 2 * short.episode.duration_s
    w_short, _ = _png_size(plots.plot_streams(short.phases, short.answers, short.streams, tmp_path / "short.png"))
    w_long, _ = _png_size(plots.plot_streams(long.phases, long.answers, long.streams, tmp_path / "long.png"))
    assert w_long > w_short


def test_reference_adds_rails(short: _Labelled, tmp_path: Path) -> None:
    ref = short.episode.reference
    assert ref
    _, h_none = _png_size(plots.plot_streams(short.phases, short.answers, short.streams, tmp_path / "a.png"))
    _, h_ref = _png_size(
        plots.plot_streams(short.phases, short.answers, short.streams, tmp_path / "b.png", reference=ref)
    )
    assert h_ref > h_none


def test_empty_reference_and_missing_arm(short: _Labelled, tmp_path: Path) -> None:
    streams = {**short.streams, "right": []}
    out = plots.plot_streams(short.phases, short.answers, streams, tmp_path / "empty.png", reference=(), title="t")
    _png_size(out)
    del streams["right"]
    _png_size(plots.plot_streams(short.phases, short.answers, streams, tmp_path / "absent.png"))


def test_repaired_rows_are_drawn(short: _Labelled, tmp_path: Path) -> None:
    left = [replace(r, provenance=(*r.provenance, "R2")) if r.kind == "hold" else r for r in short.streams["left"]]
    assert any("R2" in r.provenance for r in left)
    _png_size(plots.plot_streams(short.phases, short.answers, {**short.streams, "left": left}, tmp_path / "r.png"))


def test_answer_count_must_match(short: _Labelled, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="one answer per phase"):
        plots.plot_streams(short.phases, short.answers[:-1], short.streams, tmp_path / "bad.png")
    assert not (tmp_path / "bad.png").exists()


def test_row_texts_name_kind_verb_object_and_rules(short: _Labelled) -> None:
    hold = next(r for r in short.streams["right"] if r.kind == "hold")
    texts = plots._row_texts(replace(hold, provenance=("kinematic", "R4:retract")))
    assert texts[0].startswith("hold: ") and "(unnamed object)" in texts[0] and texts[0].endswith("[R4:retract]")
    assert "hold" in texts
    idle = next(r for r in short.streams["left"] if r.kind == "idle")
    assert plots._row_texts(idle)[0] == "idle"


def test_long_episode_wraps_into_stacked_blocks(short: _Labelled, tmp_path: Path) -> None:
    # the same rows drawn with 60 s per line: as many blocks as needed, each as tall as one figure
    duration = short.episode.n_frames / short.episode.fps
    one = _png_size(plots.plot_streams(short.phases, short.answers, short.streams, tmp_path / "one.png"))
    wrap_s = duration / 3.0 + 1e-6
    three = _png_size(
        plots.plot_streams(short.phases, short.answers, short.streams, tmp_path / "three.png", wrap_s=wrap_s)
    )
    assert three[0] == round(18.0 * plots.DPI)  # wrapped figures have a fixed width
    assert 2.6 * one[1] < three[1] < 3.2 * one[1]
