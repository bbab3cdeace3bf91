"""The stream-aggregation figure (phaselabel.plots.build_streams / plot_streams): what every rail draws.

Pinned on the bundled synthetic ``mobile_manipulation`` episode (seed 0, 30 Hz) labelled offline with
:func:`phaselabel.label`: titles, row names, every bar's extent and class colour, repair marks,
legends and time ticks; the PNG writing itself is checked once.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, replace
from itertools import combinations
from pathlib import Path

import pytest

from phaselabel import label, plots
from phaselabel.aggregate.graph import Holder, HolderSpan, ObjectName, PossessionGraph
from phaselabel.aggregate.rows import Stream, StreamRow
from phaselabel.aggregate.streams import raw_class
from phaselabel.datasets.source import open_source
from phaselabel.datasets.synthetic import generate
from phaselabel.episode import Episode
from phaselabel.pipeline import Labels
from phaselabel.plots import CLASS_COLORS, LABEL_COLORS
from phaselabel.reason.schema import PhaseAnswer
from phaselabel.segment.pipeline import Phase
from support.figures import (
    Connector,
    Rail,
    connectors,
    delta_e,
    figure_legend,
    legend_colors,
    rails,
    time_ticks,
    title,
)

pytest.importorskip("matplotlib")

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
RAILS = [
    "phases",
    "left arm\nraw per phase",
    "left arm\naggregated",
    "right arm\nraw per phase",
    "right arm\naggregated",
    "base\nraw per phase",
    "base\naggregated",
]
REFERENCE_RAILS = ["reference\nleft", "reference\nright", "reference\nbase"]  # stream levels in stream order
CLASS_LEGEND = [*CLASS_COLORS, "aggregated row", "left close", "left open", "right close", "right open"]
STREAMS: tuple[Stream, ...] = ("left", "right", "base")


@dataclass(frozen=True)
class _Labelled:
    """One episode with its phases, kinematic answers and aggregated stream rows."""

    episode: Episode
    phases: list[Phase]
    answers: list[PhaseAnswer]
    streams: dict[str, list[StreamRow]]


def _labelled(scenario: str) -> _Labelled:
    ep = generate(scenario).episode
    labels = label(ep)
    answers = [p.answer for p in labels.reasoning.phases]
    return _Labelled(ep, list(labels.segmentation.phases), answers, {k: list(v) for k, v in labels.streams.items()})


def _png_size(path: Path) -> tuple[int, int]:
    """Width and height of a PNG from its IHDR chunk, after checking the signature."""
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    return int(width), int(height)


def _spans(rows: list[StreamRow] | list[Phase]) -> list[tuple[float, float]]:
    return [(round(r.start_s, 6), round(r.end_s, 6)) for r in rows]


def _event_markers(labelled: _Labelled, arm: str) -> list[tuple[str, list[float]]]:
    """The ▼ close and ▲ open marker series of ``arm``'s gripper events, as the streams figure draws them."""
    events = sorted({(e.t_s, e.kind) for p in labelled.phases for e in p.events if e.arm == arm})
    out = []
    for kind, marker in (("close", "v"), ("open", "^")):
        times = [t for t, k in events if k == kind]
        if times:
            out.append((marker, times))
    return out


def _by_name(fig: object) -> dict[str, Rail]:
    return {r.name: r for r in rails(fig)}


@pytest.fixture(scope="module")
def short() -> _Labelled:
    return _labelled("mobile_manipulation")


@pytest.fixture(scope="module")
def long() -> _Labelled:
    return _labelled("kitchen")


def test_the_episode_is_what_the_figure_draws(short: _Labelled) -> None:
    assert len(short.phases) == 15 and short.episode.duration_s == pytest.approx(38.4)
    kinds = {s: [r.kind for r in rows] for s, rows in short.streams.items()}
    assert kinds == {
        "left": ["idle", "grasp", "hold", "release", "idle"],
        "right": ["idle", "grasp", "hold", "release", "idle"],
        "base": ["idle", "navigate", "idle", "turn", "idle"],
    }


def test_every_rail_draws_its_rows(short: _Labelled) -> None:
    fig = plots.build_streams(short.phases, short.answers, short.streams, reference=short.episode.reference)
    assert title(fig) == (
        "Phase-localised descriptions and within-stream aggregation — 15 phases, 15 stream rows, 38.4 s"
    )
    r = _by_name(fig)
    assert list(r) == RAILS + REFERENCE_RAILS
    phases = r["phases"]
    assert phases.spans() == _spans(short.phases)
    assert phases.bar_colors() == [LABEL_COLORS[p.label] for p in short.phases]
    assert phases.legend == ["STABLE", "NAV", "LEFT", "RIGHT"]  # the labels this episode has, in label order
    for stream in STREAMS:
        name = f"{stream} arm" if stream != "base" else "base"
        raw = r[f"{name}\nraw per phase"]
        assert raw.spans() == _spans(short.phases)
        expected = [raw_class(stream, p, a)[0] for p, a in zip(short.phases, short.answers, strict=True)]
        assert raw.bar_colors() == [CLASS_COLORS[k] for k in expected]
        agg = r[f"{name}\naggregated"]
        assert agg.spans() == _spans(short.streams[stream])
        assert agg.bar_colors() == [CLASS_COLORS[row.kind] for row in short.streams[stream]]
        # the arm's gripper events (▼ close, ▲ open) atop its rail; no ◆: no repair rule shaped these rows
        assert agg.markers == (_event_markers(short, stream) if stream != "base" else [])
    assert r["left arm\naggregated"].texts == ["idle", "grasp", "hold: carry (unnamed object)", "release", "idle"]
    # the turn row ends where the base stops turning (base:motion-split), too short for "turn ↺ left"
    assert r["base\naggregated"].texts == ["idle", "navigate fwd", "turn", "idle"]
    assert r["base\nraw per phase"].bar_colors().count(CLASS_COLORS["navigate"]) == 3
    for level in ("left", "right", "base"):
        lane = r[f"reference\n{level}"]
        items = sorted((a for a in short.episode.reference if a.level == level), key=lambda a: a.start_s)
        assert lane.spans() == [(round(a.start_s, 6), round(a.end_s, 6)) for a in items]
        assert lane.bar_colors() == ["#eadfc8", "#d5c29c"] * (len(items) // 2) + ["#eadfc8"] * (len(items) % 2)
    assert [len(r[f"reference\n{lev}"].bars) for lev in ("left", "right", "base")] == [5, 5, 2]
    assert figure_legend(fig) == CLASS_LEGEND
    assert time_ticks(fig) == ["0", "5", "10", "15", "20", "25", "30", "35", "40"]


def test_plot_streams_writes_the_built_figure(short: _Labelled, tmp_path: Path) -> None:
    fig = plots.build_streams(short.phases, short.answers, short.streams, reference=short.episode.reference)
    out = plots.plot_streams(
        short.phases, short.answers, short.streams, tmp_path / "sub" / "streams.png", reference=short.episode.reference
    )
    assert out == tmp_path / "sub" / "streams.png"
    width_px, height_px = _png_size(out)
    width_in, height_in = fig.get_size_inches()
    assert abs(width_px - width_in * plots.DPI) <= 1 and abs(height_px - height_in * plots.DPI) <= 1
    assert not list(out.parent.glob(".*.tmp"))  # atomic write leaves no temporary behind


def test_wider_for_longer_episode(short: _Labelled, long: _Labelled) -> None:
    assert long.episode.duration_s > 2 * short.episode.duration_s
    w_short = plots.build_streams(short.phases, short.answers, short.streams).get_size_inches()[0]
    w_long = plots.build_streams(long.phases, long.answers, long.streams).get_size_inches()[0]
    assert w_short == pytest.approx(plots.figure_width_in(short.episode.duration_s))
    assert w_long == pytest.approx(plots.figure_width_in(long.episode.duration_s)) and w_long > w_short


def test_reference_adds_one_rail_per_level(short: _Labelled) -> None:
    bare = plots.build_streams(short.phases, short.answers, short.streams)
    assert [r.name for r in rails(bare)] == RAILS
    ref = plots.build_streams(short.phases, short.answers, short.streams, reference=short.episode.reference)
    assert ref.get_size_inches()[1] > bare.get_size_inches()[1]
    assert figure_legend(bare) == figure_legend(ref) == CLASS_LEGEND


def test_empty_reference_and_missing_arm(short: _Labelled) -> None:
    streams = {**short.streams, "right": []}
    fig = plots.build_streams(short.phases, short.answers, streams, reference=(), title="t")
    assert title(fig) == "t"
    right = _by_name(fig)["right arm\naggregated"]
    assert (right.bars, right.texts) == ([], ["no right arm rows"])
    del streams["right"]
    absent = _by_name(plots.build_streams(short.phases, short.answers, streams))
    assert absent["right arm\naggregated"].texts == ["no right arm rows"]
    assert len(absent["right arm\nraw per phase"].bars) == 15  # the raw answers are still drawn
    assert title(plots.build_streams(short.phases, short.answers, streams)).endswith(
        "— 15 phases, 10 stream rows, 38.4 s"
    )


def test_repaired_rows_are_marked(short: _Labelled) -> None:
    left = [replace(r, provenance=(*r.provenance, "R2")) if r.kind == "hold" else r for r in short.streams["left"]]
    hold = next(r for r in left if r.kind == "hold")
    fig = plots.build_streams(short.phases, short.answers, {**short.streams, "left": left})
    agg = _by_name(fig)["left arm\naggregated"]
    # one ◆ above the repaired row, after the arm's gripper events
    assert agg.markers == [*_event_markers(short, "left"), ("D", [(hold.start_s + hold.end_s) / 2.0])]
    assert agg.texts[2] == "hold: carry (unnamed object) [R2]"
    assert figure_legend(fig) == [*CLASS_LEGEND, "repaired (R1–R4)"]
    assert _by_name(fig)["right arm\naggregated"].markers == _event_markers(short, "right")


def test_answer_count_must_match(short: _Labelled, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="one answer per phase"):
        plots.plot_streams(short.phases, short.answers[:-1], short.streams, tmp_path / "bad.png")
    assert not (tmp_path / "bad.png").exists()


def test_row_texts_name_kind_verb_object_and_rules(short: _Labelled) -> None:
    hold = next(r for r in short.streams["right"] if r.kind == "hold")
    texts = plots._row_texts(replace(hold, provenance=("kinematic", "R4:retract")))
    assert texts[0] == "hold: carry (unnamed object) [R4:retract]"
    assert "hold" in texts
    idle = next(r for r in short.streams["left"] if r.kind == "idle")
    assert plots._row_texts(idle)[0] == "idle"


def test_long_episode_wraps_into_stacked_blocks(short: _Labelled) -> None:
    # the same rows drawn a third of the episode per line: three blocks of every rail, one after the other
    duration = short.episode.n_frames / short.episode.fps
    one = plots.build_streams(short.phases, short.answers, short.streams)
    three = plots.build_streams(short.phases, short.answers, short.streams, wrap_s=duration / 3.0 + 1e-6)
    assert three.get_size_inches()[0] == pytest.approx(18.0)  # wrapped figures have a fixed width
    assert 2.6 * one.get_size_inches()[1] < three.get_size_inches()[1] < 3.2 * one.get_size_inches()[1]
    blocks = [three.axes[i : i + len(RAILS)] for i in range(0, len(three.axes), len(RAILS))]
    assert len(blocks) == 3 and all([ax.get_ylabel() for ax in block] == RAILS for block in blocks)
    windows = [block[0].get_xlim() for block in blocks]
    assert [round(x, 6) for w in windows for x in w] == [round(i * duration / 3, 6) for i in (0, 1, 1, 2, 2, 3)]
    assert [ax.get_legend() is not None for ax in three.axes[:: len(RAILS)]] == [True, False, False]
    assert figure_legend(three) == CLASS_LEGEND


# --------------------------------------------------------------------------- palette, texts, events, NAV labels

NAVIGATING = ("mobile_manipulation", "navigate_then_pick")


def _meaning(text: str) -> str:
    """What a legend entry or bar means: the arm, torso or base it names, else the entry itself."""
    t = text.lower()
    if t.startswith(("±θ", "θ", "still θ")):
        return "threshold"  # the dashed ±θ lines, whatever the axis
    for name in ("left", "right", "torso", "both"):  # an arm's (or both arms') colour means that arm
        if t.startswith(name):
            return name
    return "base NAV" if t in ("nav", "unrefined extent") else t


def _on_white(color: str) -> str:
    from matplotlib.colors import to_hex, to_rgba

    r, g, b, a = to_rgba(color)
    return to_hex((r * a + 1 - a, g * a + 1 - a, b * a + 1 - a))


def _assert_one_meaning_per_colour(pairs: list[tuple[str, str]]) -> None:
    meanings: dict[str, set[str]] = {}
    for color, text in pairs:
        meanings.setdefault(color, set()).add(_meaning(text))
    assert {c: m for c, m in meanings.items() if len(m) > 1} == {}
    seen = {c: next(iter(m)) for c, m in meanings.items()}
    close = [
        (a, b, round(delta_e(_on_white(a), _on_white(b)), 1))
        for a, b in combinations(seen, 2)
        if seen[a] != seen[b] and delta_e(_on_white(a), _on_white(b)) < 12.0
    ]
    assert close == []  # different meanings also look different


@pytest.mark.parametrize("scenario", NAVIGATING)
def test_no_colour_has_two_meanings_on_a_figure(scenario: str) -> None:
    ep = generate(scenario).episode
    labels = label(ep)
    seg = labels.segmentation
    answers = [p.answer for p in labels.reasoning.phases]
    phases = list(seg.phases)
    streams = {k: list(v) for k, v in labels.streams.items()}
    fig = plots.build_streams(phases, answers, streams, reference=ep.reference)
    r = _by_name(fig)
    pairs = legend_colors(fig)
    pairs += [(c + "ff", p.label) for c, p in zip(r["phases"].bar_colors(), phases, strict=True)]
    for stream in STREAMS:
        name = f"{stream} arm" if stream != "base" else "base"
        kinds = [raw_class(stream, p, a)[0] for p, a in zip(phases, answers, strict=True)]
        pairs += [(c + "ff", k) for c, k in zip(r[f"{name}\nraw per phase"].bar_colors(), kinds, strict=True)]
        rows = streams[stream]
        pairs += [(c + "ff", row.kind) for c, row in zip(r[f"{name}\naggregated"].bar_colors(), rows, strict=True)]
    pairs += [
        (c + "ff", "reference") for name, rail in r.items() if name.startswith("reference") for c in rail.bar_colors()
    ]
    _assert_one_meaning_per_colour(pairs)

    fig = plots.build_phases(seg, reference=ep.reference)
    r = _by_name(fig)
    pairs = legend_colors(fig)
    pairs += [(c + "ff", p.label) for c, p in zip(r["final phases"].bar_colors(), phases, strict=True)]
    pairs += [(c + "ff", p.label) for c, p in zip(r["initial phases"].bar_colors(), seg.initial_phases, strict=True)]
    pairs += [(c + "ff", "NAV") for c in r["base NAV"].bar_colors()]
    _assert_one_meaning_per_colour(pairs)

    _assert_one_meaning_per_colour(legend_colors(plots.build_base_torso(seg)))


def _bar_texts(ax: object) -> list[tuple[float, str, bool]]:
    """``(x centre, text, visible)`` of every text drawn inside the axes' bars."""
    return [(float(t.get_position()[0]), t.get_text(), t.get_visible()) for t in ax.texts]  # type: ignore[attr-defined]


def test_bar_texts_are_whole_or_absent_and_absent_ones_in_the_legend(short: _Labelled) -> None:
    fig = plots.build_streams(short.phases, short.answers, short.streams, reference=short.episode.reference)
    legend = figure_legend(fig)
    axes = {ax.get_ylabel(): ax for ax in fig.axes}
    for stream in STREAMS:
        name = f"{stream} arm" if stream != "base" else "base"
        rows = sorted(short.streams[stream], key=lambda row: row.start_s)
        texts = _bar_texts(axes[f"{name}\naggregated"])
        assert len(texts) == len(rows)
        for (x, text, visible), row in zip(texts, rows, strict=True):
            assert row.start_s <= x <= row.end_s
            if visible:
                assert text in plots._row_texts(row) and not text.endswith("…")
            assert row.kind in legend  # the colour names the kind, shown or not
        raw = plots._raw_stream(short.phases, short.answers, stream)
        drawn = [(kind, cands) for kind, cands in raw if kind != "idle"]
        texts = _bar_texts(axes[f"{name}\nraw per phase"])
        assert len(texts) == len(drawn)
        for (_, text, visible), (kind, cands) in zip(texts, drawn, strict=True):
            assert not visible or text in cands
            assert kind in legend
    for _, text, visible in _bar_texts(axes["phases"]):
        assert not visible or text in {
            *plots.LABELS,
            *(_ for a in short.answers for _ in plots._summary_texts(a.summary, "")),
        }
    # no fragment anywhere: the g, h, rel and releas… are gone
    visible = [t for ax in fig.axes for _, t, v in _bar_texts(ax) if v]
    assert not [t for t in visible if len(t) <= 3 or (t.endswith("…") and t.split()[-1][:-1] not in _words(short))]


def _words(labelled: _Labelled) -> set[str]:
    return {w.strip(",;:") for a in labelled.episode.reference for w in a.text.split()}


def test_streams_figure_marks_every_gripper_event_on_its_arm_rail(short: _Labelled) -> None:
    events = [e for p in short.phases for e in p.events]
    assert {e.arm for e in events} == {"left", "right"} and len(events) == 4
    r = _by_name(plots.build_streams(short.phases, short.answers, short.streams))
    for arm in ("left", "right"):
        want = [
            (m, [e.t_s for e in events if e.arm == arm and e.kind == k]) for k, m in (("close", "v"), ("open", "^"))
        ]
        assert r[f"{arm} arm\naggregated"].markers == want  # one marker per event, at its time
    assert r["base\naggregated"].markers == []


@pytest.mark.parametrize("scenario", NAVIGATING)
def test_every_base_segment_is_labelled(scenario: str) -> None:
    seg = label(generate(scenario).episode).segmentation
    assert seg.base is not None and seg.base.segments
    fig = plots.build_base_torso(seg)
    ax = next(a for a in fig.axes if a.get_ylabel() == "NAV segments")
    legend = _by_name(fig)["NAV segments"].legend
    texts = [(x, t) for x, t, v in _bar_texts(ax) if v]
    edges = [*seg.timestamps.tolist(), float(seg.timestamps[-1]) + 1.0 / seg.fps]
    assert len(texts) == len(seg.base.segments)
    for (x, text), s in zip(texts, seg.base.segments, strict=True):
        assert edges[s.start] <= x <= edges[s.end]
        whole = plots._nav_texts(seg.base.velocity[s.start : s.end], seg.base.thresholds, seg.fps)
        assert text in whole or f"{text}: {whole[0]}" in legend


# --------------------------------------------------------------------------- possession rail, composition marks

FPS = 15.0
# the hand-made episode below: a cup handed over from the left arm to the right (both hold it 4–4.5 s), then a
# box lifted with both arms 8–11 s
HANDOVER_RAILS = [*RAILS[:5], "cup\nheld by", "box\nheld by", *RAILS[5:]]
HOLDER_LEGEND = ["left holds", "right holds", "both hold"]


def _row(stream: Stream, a: float, b: float, kind: str, obj: str | None = None, **kw: object) -> StreamRow:
    return StreamRow(
        stream=stream,
        start_frame=round(a * FPS),
        end_frame=round(b * FPS),
        start_s=a,
        end_s=b,
        kind=kind,
        verbs=(kind,),
        object=obj,
        event="OTHERS",
        description=f"The {stream} arm: {kind}.",
        phase_ids=(),
        **kw,  # type: ignore[arg-type]
    )


def _span(obj: str | None, holder: Holder, a: float, b: float) -> HolderSpan:
    return HolderSpan(
        object=obj, holder=holder, start_frame=round(a * FPS), end_frame=round(b * FPS), start_s=a, end_s=b
    )


def _handover_streams(*, giver: Stream = "left") -> dict[str, list[StreamRow]]:
    """Left and right rows of the hand-made episode: the ``giver`` hands the cup over (its row 3 / the other's
    row 1, or mirrored), the box is lifted by both (left row 5, right row 4)."""
    taker: Stream = "right" if giver == "left" else "left"
    give = [
        _row(giver, 0.0, 1.0, "idle"),
        _row(giver, 1.0, 2.0, "grasp", "cup"),
        _row(giver, 2.0, 4.0, "hold", "cup"),
        _row(giver, 4.0, 4.5, "release", "cup", composition="handover", role="give", partner=(taker, 1)),
        _row(giver, 4.5, 8.0, "idle"),
        _row(giver, 8.0, 11.0, "hold", "box", composition="bimanual", partner=(taker, 4)),
        _row(giver, 11.0, 12.0, "idle"),
    ]
    take = [
        _row(taker, 0.0, 4.0, "idle"),
        _row(taker, 4.0, 4.5, "grasp", "cup", composition="handover", role="receive", partner=(giver, 3)),
        _row(taker, 4.5, 7.0, "hold", "cup"),
        _row(taker, 7.0, 8.0, "idle"),
        _row(taker, 8.0, 11.0, "hold", "box", composition="bimanual", partner=(giver, 5)),
        _row(taker, 11.0, 12.0, "idle"),
    ]
    return {giver: give, taker: take, "base": [_row("base", 0.0, 12.0, "idle")]}


def _handover_graph(*, giver: Holder = "left") -> PossessionGraph:
    taker: Holder = "right" if giver == "left" else "left"
    return PossessionGraph(
        objects=(ObjectName("cup", ("mug",)), ObjectName("box")),
        spans=(
            _span("cup", giver, 1.0, 4.0),
            _span("cup", "both", 4.0, 4.5),
            _span("cup", taker, 4.5, 7.0),
            _span("box", "both", 8.0, 11.0),
        ),
    )


def test_possession_rail_has_one_lane_per_held_object_coloured_by_holder() -> None:
    fig = plots.build_streams([], [], _handover_streams(), graph=_handover_graph())
    r = _by_name(fig)
    assert list(r) == HANDOVER_RAILS  # under the arms' rails, before the base's
    left, right, both = LABEL_COLORS["LEFT"], LABEL_COLORS["RIGHT"], LABEL_COLORS["BOTH"]
    assert plots.HOLDER_COLORS == {"left": left, "right": right, "both": both}
    assert r["cup\nheld by"].bars == [(1.0, 4.0, left), (4.0, 4.5, both), (4.5, 7.0, right)]
    assert r["box\nheld by"].bars == [(8.0, 11.0, both)]
    assert figure_legend(fig) == [*CLASS_COLORS, "aggregated row", *HOLDER_LEGEND, "handover", "bimanual"]


def test_composed_rows_are_outlined_hatched_and_joined() -> None:
    fig = plots.build_streams([], [], _handover_streams(), graph=_handover_graph())
    r = _by_name(fig)
    # the handover rows outlined in bold, the bimanual rows hatched, on both arms
    assert r["left arm\naggregated"].outlines == [(4.0, 4.5, "", 1.8), (8.0, 11.0, "//", 0.0)]
    assert r["right arm\naggregated"].outlines == [(4.0, 4.5, "", 1.8), (8.0, 11.0, "//", 0.0)]
    assert all(not rail.outlines for name, rail in r.items() if "aggregated" not in name or name.startswith("base"))
    # an arrow from the giving row to the receiving one in the middle of the both-holding span; a bracket across
    # the lift
    assert connectors(fig) == [
        Connector(("left arm\naggregated", (4.25, 0.06)), ("right arm\naggregated", (4.25, 0.76)), "CurveFilledB"),
        Connector(("left arm\naggregated", (9.5, 0.06)), ("right arm\naggregated", (9.5, 0.76)), "BarAB"),
    ]
    assert "hold (box) · bimanual" in r["left arm\naggregated"].texts
    assert "hold (box) · bimanual" in r["right arm\naggregated"].texts


def test_a_handover_from_the_right_arm_points_up() -> None:
    fig = plots.build_streams([], [], _handover_streams(giver="right"), graph=_handover_graph(giver="right"))
    assert connectors(fig)[0] == Connector(
        ("right arm\naggregated", (4.25, 0.76)), ("left arm\naggregated", (4.25, 0.06)), "CurveFilledB"
    )
    assert _by_name(fig)["cup\nheld by"].bar_colors() == [
        LABEL_COLORS["RIGHT"],
        LABEL_COLORS["BOTH"],
        LABEL_COLORS["LEFT"],
    ]


def test_composed_row_texts_say_the_part() -> None:
    streams = _handover_streams()
    give, receive, lift = streams["left"][3], streams["right"][1], streams["left"][5]
    assert plots._row_texts(give) == ("release (cup) · gives", "release (cup)", "release")
    assert plots._row_texts(receive)[0] == "grasp (cup) · receives"
    assert plots._row_texts(replace(lift, provenance=("R2",))) == (
        "hold (box) [R2] · bimanual",
        "hold (box) · bimanual",
        "hold (box)",
        "hold",
    )
    assert plots._row_texts(replace(give, role=None))[0] == "release (cup) · handover"


def test_no_rail_when_nothing_is_held() -> None:
    streams = _handover_streams()
    bare = plots.build_streams([], [], streams)
    for graph in (None, PossessionGraph(), PossessionGraph(objects=(ObjectName("cup"),))):
        fig = plots.build_streams([], [], streams, graph=graph)
        assert [r.name for r in rails(fig)] == RAILS  # no lane, and no room kept for one
        assert tuple(fig.get_size_inches()) == tuple(bare.get_size_inches())
        assert not [h for h in figure_legend(fig) if h in HOLDER_LEGEND]
    # rows without composition: no outline, no connector, no composition legend entry
    plain = {
        s: [replace(row, composition=None, role=None, partner=None) for row in rows] for s, rows in streams.items()
    }
    fig = plots.build_streams([], [], plain, graph=_handover_graph())
    assert connectors(fig) == [] and all(rail.outlines == [] for rail in rails(fig))
    assert figure_legend(fig) == [*CLASS_COLORS, "aggregated row", *HOLDER_LEGEND]


def test_lanes_follow_the_graphs_objects_then_unknown_then_unnamed() -> None:
    graph = PossessionGraph(
        objects=(ObjectName("box"), ObjectName("cup"), ObjectName("never held")),
        spans=(
            _span(None, "left", 0.5, 1.0),
            _span("cup", "right", 1.0, 2.0),
            _span("lid", "left", 2.0, 3.0),
            _span("box", "left", 3.0, 4.0),
        ),
    )
    fig = plots.build_streams([], [], _handover_streams(), graph=graph)
    lanes = [r for r in rails(fig) if r.name.endswith("held by")]
    assert [r.name for r in lanes] == ["box\nheld by", "cup\nheld by", "lid\nheld by", "unnamed object\nheld by"]
    assert [r.spans() for r in lanes] == [[(3.0, 4.0)], [(1.0, 2.0)], [(2.0, 3.0)], [(0.5, 1.0)]]
    assert figure_legend(fig)[-4:] == ["left holds", "right holds", "handover", "bimanual"]  # no "both hold"


def test_wrapped_blocks_each_have_the_rail_and_their_own_connectors() -> None:
    fig = plots.build_streams([], [], _handover_streams(), graph=_handover_graph(), wrap_s=6.0)
    blocks = [fig.axes[i : i + len(HANDOVER_RAILS)] for i in range(0, len(fig.axes), len(HANDOVER_RAILS))]
    assert len(blocks) == 2 and all([ax.get_ylabel() for ax in block] == HANDOVER_RAILS for block in blocks)
    # the handover's arrow in the first block (0–6 s), the lift's bracket in the second (6–12 s)
    assert [len(sub.artists) for sub in fig.subfigs] == [1, 1]
    assert [c.start[1][0] for c in connectors(fig)] == [4.25, 9.5]
    # the composed rows are marked in the block they show in
    assert [[r.outlines for r in rails(sub) if r.name == "left arm\naggregated"] for sub in fig.subfigs] == [
        [[(4.0, 4.5, "", 1.8)]],
        [[(8.0, 11.0, "//", 0.0)]],
    ]


def test_possession_colours_have_one_meaning() -> None:
    fig = plots.build_streams([], [], _handover_streams(), graph=_handover_graph())
    r = _by_name(fig)
    pairs = legend_colors(fig)
    graph = _handover_graph()
    for name in ("cup", "box"):
        holders = [sp.holder for sp in graph.spans if sp.object == name]
        pairs += [(c + "ff", h) for c, h in zip(r[f"{name}\nheld by"].bar_colors(), holders, strict=True)]
    _assert_one_meaning_per_colour(pairs)


def test_write_labels_draws_the_graph(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from phaselabel.export.episode import write_labels

    ep = generate("pick_place", seed=0, fps=15.0).episode
    labels = replace(label(ep), graph=_handover_graph())
    seen: list[object] = []
    build = plots.build_streams

    def spy(*args: object, **kwargs: object) -> object:
        seen.append(kwargs.get("graph"))
        return build(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(plots, "build_streams", spy)
    files = write_labels(tmp_path, labels, ep, source_name="synthetic", figures=True)
    assert tmp_path / "streams.png" in files
    assert seen == [labels.graph]


def test_a_labelled_handover_episode_draws_its_graph() -> None:
    # the synthetic handover scenario: the left arm hands the object to the right, which later hands it back
    ep = generate("handover", seed=0, fps=15.0).episode
    labels = label(ep)
    answers = [p.answer for p in labels.reasoning.phases]
    fig = plots.build_streams(labels.segmentation.phases, answers, labels.streams, graph=labels.graph)
    r = _by_name(fig)
    assert [name for name in r if name.endswith("held by")] == ["unnamed object\nheld by"]  # offline: no names
    lane = r["unnamed object\nheld by"]
    assert lane.spans() == [(round(sp.start_s, 6), round(sp.end_s, 6)) for sp in labels.graph.spans]
    holders = ["left", "both", "right", "right", "both", "left"]
    assert lane.bar_colors() == [plots.HOLDER_COLORS[h] for h in holders]
    # each handover: both rows outlined, the arrow from the giver's rail to the receiver's
    for stream in ("left", "right"):
        composed = [row for row in labels.streams[stream] if row.composition == "handover"]
        assert [(o[0], o[1]) for o in r[f"{stream} arm\naggregated"].outlines] == _spans(composed)
        assert len(composed) == 2
    arrows = connectors(fig)
    assert [(c.start[0], c.end[0], c.style) for c in arrows] == [
        ("left arm\naggregated", "right arm\naggregated", "CurveFilledB"),
        ("right arm\naggregated", "left arm\naggregated", "CurveFilledB"),
    ]
    both = [sp for sp in labels.graph.spans if sp.holder == "both"]
    assert [c.start[1][0] for c in arrows] == [round((b.start_s + b.end_s) / 2.0, 6) for b in both]  # mid-overlap
    assert figure_legend(fig)[-4:] == ["left holds", "right holds", "both hold", "handover"]


def test_connectors_without_a_graph_stand_at_the_rows_overlap_or_gap() -> None:
    streams = _handover_streams()
    fig = plots.build_streams([], [], streams)  # composed rows, no graph: marks and connectors, no rail
    assert [r.name for r in rails(fig)] == RAILS
    assert [c.start[1][0] for c in connectors(fig)] == [4.25, 9.5]
    streams["right"][1] = replace(streams["right"][1], start_s=4.6, end_s=5.0)  # the receiver starts after a gap
    assert connectors(plots.build_streams([], [], streams))[0].start[1][0] == 4.55
    assert figure_legend(fig) == [*CLASS_COLORS, "aggregated row", "handover", "bimanual"]


# --------------------------------------------------------------------------- streams the robot does not have
SO101 = Path(__file__).parent / "fixtures" / "lerobot-v3-so101-record-test"
SO101_RAILS = ["phases", "right arm\nraw per phase", "right arm\naggregated", "unnamed object\nheld by"]


@pytest.fixture(scope="module")
def so101() -> Labels:
    """The real SO-101 recording labelled offline: one right arm, no left arm, no base."""
    source = open_source(str(SO101))
    return label(source.load(source.indices()[0]))


def test_a_one_armed_robot_without_a_base_draws_no_rails_for_what_it_lacks(so101: Labels) -> None:
    assert so101.absent == ("base", "left")
    phases, answers = so101.segmentation.phases, [p.answer for p in so101.reasoning.phases]
    fig = plots.build_streams(phases, answers, so101.streams, graph=so101.graph, absent=so101.absent)
    r = _by_name(fig)
    assert list(r) == SO101_RAILS  # no "left arm" rails, no "base" rails
    right = so101.streams["right"]
    assert [row.kind for row in right] == ["grasp", "hold", "release", "idle"]
    assert r["right arm\naggregated"].spans() == _spans(right)
    assert r["right arm\naggregated"].bar_colors() == [CLASS_COLORS[row.kind] for row in right]
    assert r["right arm\naggregated"].texts == [
        "grasp: reach (unnamed object)",
        "hold: carry (unnamed object)",
        "release",
        "idle",
    ]
    (hold,) = so101.graph.spans
    assert r["unnamed object\nheld by"].bars == [(hold.start_s, hold.end_s, plots.HOLDER_COLORS["right"])]
    assert title(fig) == "Phase-localised descriptions and within-stream aggregation — 5 phases, 4 stream rows, 12.4 s"
    assert figure_legend(fig) == [*CLASS_COLORS, "aggregated row", "right close", "right open", "right holds"]
    # without ``absent`` the same labels draw the missing streams' rails, which only repeat that they are missing
    every = _by_name(plots.build_streams(phases, answers, so101.streams, graph=so101.graph))
    assert list(every) == [*RAILS[:5], "unnamed object\nheld by", *RAILS[5:]]
    assert every["left arm\naggregated"].texts == ["idle"] and every["base\naggregated"].texts == ["idle"]
    # wrapped: every block has the same rails
    wrapped = plots.build_streams(phases, answers, so101.streams, graph=so101.graph, absent=so101.absent, wrap_s=5.0)
    assert len(wrapped.subfigs) == 3
    assert [[r.name for r in rails(sub)] for sub in wrapped.subfigs] == [SO101_RAILS] * 3


def test_an_absent_arm_takes_its_possession_spans_and_composition_marks_with_it() -> None:
    fig = plots.build_streams([], [], _handover_streams(), graph=_handover_graph(), absent=("left",))
    r = _by_name(fig)
    # the cup's left and both-arms spans and the box lane (held by both) go; the right arm's own hold stays
    assert list(r) == ["phases", "right arm\nraw per phase", "right arm\naggregated", "cup\nheld by", *RAILS[5:]]
    assert r["cup\nheld by"].bars == [(4.5, 7.0, plots.HOLDER_COLORS["right"])]
    assert connectors(fig) == [] and r["right arm\naggregated"].outlines == []  # their partner is the left arm
    assert figure_legend(fig) == [*CLASS_COLORS, "aggregated row", "right holds"]
    base_only = _by_name(plots.build_streams([], [], _handover_streams(), absent=("left", "right")))
    assert list(base_only) == ["phases", *RAILS[5:]]
    assert base_only["base\naggregated"].texts == ["idle"]
