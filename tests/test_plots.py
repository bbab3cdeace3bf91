"""Segmentation figures (phaselabel.plots): what each rail draws on a known episode, and the files written.

The content tests read the figures :func:`phaselabel.plots.build_arm_segmentation` and friends return
(the very figures the ``plot_*`` functions save): titles, row names, every bar's extent and colour,
legends, markers and tick labels, pinned for the 30 s episode below.
"""

from __future__ import annotations

import struct
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from phaselabel import Episode, ReferenceAnnotation, plots, segment_episode
from phaselabel.datasets.synthetic import generate
from phaselabel.plots import LABEL_COLORS
from phaselabel.segment import Segmentation
from support.figures import Rail, figure_legend, rails, time_ticks, title

pytest.importorskip("matplotlib")

FPS = 15.0
FloatArray = NDArray[np.float64]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


# --------------------------------------------------------------------------- synthetic episodes


def _min_jerk(t: FloatArray, t0: float, t1: float) -> FloatArray:
    """0 → 1 minimum-jerk profile 10s³ − 15s⁴ + 6s⁵ over [t0, t1]."""
    s = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return np.asarray(10 * s**3 - 15 * s**4 + 6 * s**5, dtype=np.float64)


def _bump(t: FloatArray, t0: float, t1: float) -> FloatArray:
    """Derivative-shaped 0 → peak 1 → 0 profile over [t0, t1] (a minimum-jerk velocity, normalised)."""
    s = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return np.asarray(16.0 * s**2 * (1 - s) ** 2, dtype=np.float64)


def _episode(
    duration_s: float,
    *,
    arms: tuple[str, ...] = ("left", "right"),
    base: bool = True,
    torso: bool = True,
    episode_id: str = "ep",
) -> Episode:
    """Cycles of 30 s: left reach-grasp-retract, right reach, torso bend, base forward + turn, both arms."""
    t = np.arange(round(duration_s * FPS), dtype=np.float64) / FPS
    n = t.shape[0]
    left_ee = np.tile([0.45, 0.25, 0.9], (n, 1))
    right_ee = np.tile([0.45, -0.25, 0.9], (n, 1))
    left_q = np.zeros((n, 6))
    right_q = np.zeros((n, 6))
    gripper = np.ones(n)
    torso_q = np.zeros((n, 4))
    base_v = np.zeros((n, 3))
    for c0 in np.arange(0.0, duration_s - 29.0, 30.0):
        reach = _min_jerk(t, c0 + 2, c0 + 4) - _min_jerk(t, c0 + 5, c0 + 7)
        left_ee += reach[:, None] * np.array([0.2, 0.08, -0.12])
        left_q += reach[:, None] * np.array([0.4, -0.3, 0.2, 0.1, 0.0, 0.1])
        gripper -= 0.9 * (_min_jerk(t, c0 + 4.2, c0 + 4.6) - _min_jerk(t, c0 + 6.8, c0 + 7.2))
        r = _min_jerk(t, c0 + 8, c0 + 10) - _min_jerk(t, c0 + 10.5, c0 + 12)
        right_ee += r[:, None] * np.array([0.15, -0.1, 0.1])
        right_q += r[:, None] * np.array([0.3, 0.2, -0.2, 0.0, 0.1, 0.0])
        bend = _min_jerk(t, c0 + 13, c0 + 15) - _min_jerk(t, c0 + 16, c0 + 18)
        torso_q[:, 1] += 0.3 * bend
        # the torso carries both hands
        left_ee[:, 2] -= 0.1 * bend
        right_ee[:, 2] -= 0.1 * bend
        base_v[:, 0] += 0.3 * _bump(t, c0 + 19, c0 + 23)
        base_v[:, 2] += 0.4 * _bump(t, c0 + 23.5, c0 + 25.5)
        both = _min_jerk(t, c0 + 26, c0 + 27.5) - _min_jerk(t, c0 + 28, c0 + 29.5)
        left_ee += both[:, None] * np.array([0.0, 0.0, 0.15])
        right_ee += both[:, None] * np.array([0.0, 0.0, 0.15])
        left_q[:, 1] += 0.3 * both
        right_q[:, 1] += 0.3 * both
        base_v[:, 1] += 0.12 * _bump(t, c0 + 26, c0 + 29)
    streams: dict[str, FloatArray] = {}
    if "left" in arms:
        streams |= {"left_ee": left_ee, "left_arm_q": left_q, "left_gripper": gripper}
    if "right" in arms:
        streams |= {"right_ee": right_ee, "right_arm_q": right_q}
    if base:
        streams["base_velocity"] = base_v
    if torso:
        streams["torso"] = torso_q
    return Episode.build(episode_id=episode_id, fps=FPS, **streams)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def short_seg() -> Segmentation:
    return segment_episode(_episode(30.0, episode_id="short"))


@pytest.fixture(scope="module")
def long_seg() -> Segmentation:
    return segment_episode(_episode(300.0, episode_id="long"))


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, f"{path} is not a PNG"
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    assert data[-8:-4] == b"IEND"
    return int(width), int(height)


# --------------------------------------------------------------------------- tests


def test_width_grows_with_duration_and_is_capped() -> None:
    assert plots.figure_width_in(30.0) < plots.figure_width_in(600.0) < plots.figure_width_in(1e5) == 40.0


def test_arm_figure_is_a_png_wider_for_a_longer_episode(
    short_seg: Segmentation, long_seg: Segmentation, tmp_path: Path
) -> None:
    short = plots.plot_arm_segmentation(short_seg, "left", tmp_path / "a" / "short.png")
    long = plots.plot_arm_segmentation(long_seg, "left", tmp_path / "long.png")
    assert short == tmp_path / "a" / "short.png"
    (ws, hs), (wl, hl) = _png_size(short), _png_size(long)
    assert abs(ws - plots.figure_width_in(30.0) * plots.DPI) <= 1
    assert abs(wl - plots.figure_width_in(300.0) * plots.DPI) <= 1
    assert wl > ws and hs == hl


def test_arm_figure_rejects_a_missing_arm(tmp_path: Path) -> None:
    seg = segment_episode(_episode(30.0, arms=("right",)))
    with pytest.raises(ValueError, match="no 'left' arm"):
        plots.plot_arm_segmentation(seg, "left", tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()


# what the short episode's segmentation is: every figure below draws it
SHORT_PHASES = ["STABLE", "LEFT", "STABLE", "LEFT", "STABLE", "RIGHT", "STABLE", "TORSO", "STABLE", "TORSO",
                "STABLE", "NAV", "BOTH"]  # fmt: skip
LEFT_ACTIVE = [(2.133333, 4.0), (5.133333, 7.0), (26.066667, 27.533333), (28.066667, 29.533333)]
TORSO_CARRIED = [(13.2, 14.933333), (16.2, 17.933333)]  # both hands, while the torso bends
TORSO_ONLY = [(13.133333, 15.0), (16.133333, 18.0)]
NAV = [(19.266667, 22.8), (23.666667, 25.4), (26.333333, 28.733333)]
TICKS = ["0", "5", "10", "15", "20", "25", "30"]
BLUE, ORANGE, PURPLE, GREEN, WHITE = "#1f77b4", "#ff7f0e", "#9467bd", "#2ca02c", "#ffffff"


def _by_name(fig: object) -> dict[str, Rail]:
    return {r.name: r for r in rails(fig)}


def _close_events(seg: Segmentation, arm: str) -> list[tuple[str, list[float]]]:
    """The ▼ close and ▲ open marker series of ``arm``, as drawn."""
    out = []
    for kind, marker in (("close", "v"), ("open", "^")):
        times = [e.t_s for e in seg.events if e.arm == arm and e.kind == kind]
        if times:
            out.append((marker, times))
    return out


def test_the_short_episode_is_what_the_figures_draw(short_seg: Segmentation) -> None:
    assert [p.label for p in short_seg.phases] == SHORT_PHASES
    assert [(e.arm, e.kind, round(e.t_s, 6)) for e in short_seg.events] == [
        ("left", "close", 4.266667),
        ("left", "open", 6.866667),
    ]


def test_arm_figure_content(short_seg: Segmentation) -> None:
    fig = plots.build_arm_segmentation(short_seg, "left")
    assert title(fig) == "Episode short: left arm segmentation (signal: end-effector position x, y, z)"
    assert list(fig.get_size_inches()) == pytest.approx([plots.figure_width_in(30.0), 5.99])
    pos, vel, signs, runs, segments, activity = rails(fig)
    assert [r.name for r in (pos, vel, signs, runs, segments, activity)] == [
        "smoothed\nposition (m)",
        "filtered\nvelocity (m/s)",
        "signed labels",
        "signature runs\n(before bridging)",
        "final segments\n(bridged, refined)",
        "activity after\ntorso filter",
    ]
    assert pos.lines == pos.legend == ["x", "y", "z"]
    assert vel.lines == ["vx", "vy", "vz"] and vel.legend == ["vx", "vy", "vz", "±θ = 0.03 m/s"]
    # one lane per axis: +, 0 and − runs that tile the episode
    assert signs.yticks == ["x", "y", "z"] and signs.legend == ["+  (v > θ)", "0  (|v| ≤ θ)", "−  (v < −θ)"]
    assert len(signs.bars) == 23 and {c for c in signs.bar_colors()} == {"#8c510a", "#efefef", "#01665e"}
    assert sum(b - a for a, b, _ in signs.bars) == pytest.approx(3 * 30.0)
    assert len(runs.bars) == 14 and runs.legend[:2] == ["x0 y0 z-", "x0 y0 z+"] and runs.legend[-1] == "+3 rarer"
    assert segments.legend == ["refined extent", "pieces (by signature)", "bridged gap"]
    assert activity.spans() == LEFT_ACTIVE + TORSO_CARRIED
    assert activity.bar_colors() == [BLUE] * 4 + [WHITE] * 2
    assert activity.markers == _close_events(short_seg, "left")
    assert activity.legend == ["left arm active", "torso-carried (removed)", "left close", "left open"]
    assert time_ticks(fig) == TICKS and fig.axes[-1].get_xlabel() == "time (s)"


def test_arm_figure_marks_the_splits_of_continuous_motion_used_and_refused() -> None:
    seg = segment_episode(generate("continuous_pick_place", seed=0, fps=15.0).episode)
    segments = rails(plots.build_arm_segmentation(seg, "left"))[4]
    used = [5.0, 6.733333, 8.066667, 10.266667, 12.0, 19.266667, 20.8, 22.466667, 24.6, 26.266667]
    assert [(m, [round(x, 6) for x in xs]) for m, xs in segments.markers] == [("v", used)]  # the sub-step changes
    assert [round(seg.timestamps[f], 6) for f in seg.arms["left"].splits] == used
    assert segments.legend == ["refined extent", "pieces (by signature)", "bridged gap", "split (valley, turn)"]
    # pauses inside one reach are refused (and why), nothing splits
    seg = segment_episode(generate("hesitation", seed=0, fps=15.0).episode)
    segments = rails(plots.build_arm_segmentation(seg, "left"))[4]
    assert [(m, [round(x, 6) for x in xs]) for m, xs in segments.markers] == [
        ("x", [4.6, 4.733333, 6.133333, 7.333333, 10.133333, 14.2])
    ]
    assert segments.legend[-1] == "refused: 2 same direction, 2 short, 1 low peak, 1 shallow"


def test_arm_figure_on_joint_signals(tmp_path: Path) -> None:
    q = _episode(30.0, base=False, torso=False)
    ep = Episode.build(episode_id="joints", fps=FPS, left_arm_q=q.left_arm_q, right_ee=q.right_ee)
    seg = segment_episode(ep)
    assert seg.arm_signal["left"] == "joints"
    fig = plots.build_arm_segmentation(seg, "left")
    assert title(fig) == "Episode joints: left arm segmentation (signal: joint positions q0…q5 (no end-effector pose))"
    pos, vel, signs, *_ = rails(fig)
    joints = [f"q{j}" for j in range(6)]
    assert (pos.name, pos.lines, signs.yticks) == ("joint\nposition (rad)", joints, joints)
    assert vel.name == "filtered\nvelocity (rad/s)" and vel.legend[-1] == "±θ = 0.05 rad/s"
    assert vel.lines == [f"d{j}/dt" for j in joints]
    _png_size(plots.plot_arm_segmentation(seg, "left", tmp_path / "joints.png"))


def test_base_torso_figure_content(short_seg: Segmentation) -> None:
    fig = plots.build_base_torso(short_seg)
    assert title(fig) == "Episode short: base and torso segmentation"
    r = _by_name(fig)
    assert list(r) == [
        "base velocity\n(m/s)",
        "yaw rate\n(rad/s)",
        "signed labels",
        "NAV segments",
        "torso speed\n(rad/s)",
        "arm joint speed\n(rad/s)",
        "torso runs",
    ]
    assert r["base velocity\n(m/s)"].legend == ["forward", "lateral", "±θ = 0.05 m/s"]
    assert r["yaw rate\n(rad/s)"].legend == ["yaw rate", "±θ = 0.1 rad/s"]
    assert r["signed labels"].yticks == ["fwd", "lat", "yaw"] and len(r["signed labels"].bars) == 9
    nav = r["NAV segments"]
    assert nav.spans()[:3] == NAV and nav.bar_colors() == [GREEN] * 6  # refined extents, then unrefined
    # every NAV segment is labelled with its direction and amount; those too narrow by a number the legend keys
    assert nav.texts == ["forward 0.6 m", "1", "2"]
    assert nav.legend == [
        "refined extent",
        "unrefined extent",
        "bridged gap",
        "1: NAV turn left 24°",
        "2: NAV left 0.2 m",
    ]
    assert r["torso speed\n(rad/s)"].legend == ["torso speed", "θ = 0.05 rad/s", "TORSO frames"]
    assert r["arm joint speed\n(rad/s)"].lines == ["left arm", "right arm"]
    torso = r["torso runs"]
    assert (
        torso.spans() == TORSO_ONLY * 2 and torso.bar_colors() == [PURPLE] * 4 and torso.texts == []
    )  # no "T": named in the legend
    assert torso.legend == ["torso active", "TORSO (arms still)"]
    assert time_ticks(fig) == TICKS


def test_base_torso_figure_notes_what_is_missing(short_seg: Segmentation, long_seg: Segmentation) -> None:
    no_base = segment_episode(_episode(30.0, base=False))
    no_torso = segment_episode(_episode(30.0, torso=False))
    assert no_base.base is None and no_torso.torso.left_speed is None
    nb, nt = plots.build_base_torso(no_base), plots.build_base_torso(no_torso)
    first = rails(nb)[0]
    assert (first.name, first.texts, first.bars) == ("base", ["no base recorded: no NAV segments"], [])
    assert [r.name for r in rails(nb)[1:]] == ["torso speed\n(rad/s)", "arm joint speed\n(rad/s)", "torso runs"]
    last = rails(nt)[-1]
    assert (last.name, last.texts, last.bars) == ("torso", ["no torso recorded: no TORSO segments"], [])
    assert len(rails(nt)) == 5
    full_h = plots.build_base_torso(short_seg).get_size_inches()[1]
    assert nb.get_size_inches()[1] < full_h and nt.get_size_inches()[1] < full_h  # a note is one short row
    assert plots.build_base_torso(long_seg).get_size_inches()[0] == pytest.approx(plots.figure_width_in(300.0))


def test_phases_figure_content(short_seg: Segmentation) -> None:
    fig = plots.build_phases(short_seg)
    assert title(fig) == "Episode short: cross-stream phase construction — 13 phases, 2 gripper events, 30.0 s"
    left, right, torso, nav, initial, final, events = rails(fig)
    assert [r.name for r in rails(fig)] == [
        "left arm",
        "right arm",
        "torso filter\n(TORSO only)",
        "base NAV",
        "initial phases",
        "final phases",
        "gripper events",
    ]
    assert left.spans() == LEFT_ACTIVE + TORSO_CARRIED and left.bar_colors() == [BLUE] * 4 + [WHITE] * 2
    assert right.spans()[4:] == TORSO_CARRIED and right.bar_colors() == [ORANGE] * 4 + [WHITE] * 2
    assert torso.spans() == TORSO_ONLY * 2 and torso.bar_colors() == [PURPLE] * 4  # active (pale), torso-only
    assert nav.spans() == NAV and nav.texts == ["forward", "↺ left", "left"]
    assert len(initial.bars) == len(short_seg.initial_phases) == 21
    assert final.spans() == [(round(p.start_s, 6), round(p.end_s, 6)) for p in short_seg.phases]
    assert final.bar_colors() == [LABEL_COLORS[lab] for lab in SHORT_PHASES]
    assert final.texts[-2:] == ["NAV", "BOTH +NAV"]  # the last phase carries its NAV context
    assert final.markers == events.markers == _close_events(short_seg, "left")
    assert events.yticks == ["left", "right"]
    assert figure_legend(fig) == [
        "STABLE", "torso-carried (removed)", "NAV", "left close", "TORSO", "left open",
        "LEFT", "right close", "RIGHT", "right open", "BOTH", "",
    ]  # fmt: skip
    assert time_ticks(fig) == TICKS


def test_phases_figure_with_reference_and_truth(short_seg: Segmentation) -> None:
    reference = [
        ReferenceAnnotation(start_s=0.0, end_s=8.0, text="pick up the doll from the table with the left hand"),
        ReferenceAnnotation(start_s=8.0, end_s=19.0, text="adjust"),
        ReferenceAnnotation(start_s=19.0, end_s=30.0, text="drive to the shelf and put the doll in the box"),
        ReferenceAnnotation(start_s=0.0, end_s=30.0, text="store the doll", level="task"),
    ]
    truth = [(0.0, 2.0, "STABLE"), (2.0, 7.0, "LEFT"), (7.0, 13.0, "RIGHT"), (13.0, 19.0, "TORSO"),
             (19.0, 26.0, "NAV"), (26.0, 30.0, "BOTH")]  # fmt: skip
    fig = plots.build_phases(short_seg, reference=reference, truth_phases=truth, title="custom")
    assert title(fig) == "custom"
    *_, gt, ref = rails(fig)
    assert gt.name == "ground truth" and gt.bars == [(a, b, LABEL_COLORS[lab]) for a, b, lab in truth]
    assert gt.texts == ["STABLE", "LEFT", "RIGHT", "TORSO", "NAV", "BOTH"]
    assert ref.name == "reference" and ref.yticks == ["subtask", "task"]  # one lane per annotation level
    assert ref.spans() == [(0.0, 8.0), (8.0, 19.0), (19.0, 30.0), (0.0, 30.0)]
    assert ref.texts[0].endswith("…") and ref.texts[1:] == [
        "adjust",
        "drive to the shelf and put the doll in the box",
        "store the doll",
    ]  # a text too long for its bar is cut short
    empty = rails(plots.build_phases(short_seg, truth_phases=[]))
    assert (empty[-1].name, empty[-1].bars, empty[-1].texts) == ("ground truth", [], ["no ground-truth phases"])
    assert len(empty) == 8


def test_plot_functions_write_the_built_figure(short_seg: Segmentation, tmp_path: Path) -> None:
    fig = plots.build_phases(short_seg)
    width_px, height_px = _png_size(plots.plot_phases(short_seg, tmp_path / "phases.png"))
    width_in, height_in = fig.get_size_inches()
    assert abs(width_px - width_in * plots.DPI) <= 1 and abs(height_px - height_in * plots.DPI) <= 1
    with pytest.raises(ValueError, match="no 'left' arm"):
        plots.build_arm_segmentation(segment_episode(_episode(30.0, arms=("right",))), "left")


def test_write_figures_draws_every_figure(short_seg: Segmentation, tmp_path: Path) -> None:
    out = tmp_path / "figs" / "episode_000000"
    paths = plots.write_figures(short_seg, out)
    expected = ["segmentation_left.png", "segmentation_right.png", "base_torso.png", "phases.png"]
    assert [p.name for p in paths] == expected
    assert all(p.parent == out for p in paths)
    assert sorted(p.name for p in out.iterdir()) == sorted(expected)  # no temp files left behind
    for p in paths:
        _png_size(p)


@pytest.mark.parametrize(
    ("kwargs", "expected"),
    [
        ({"torso": False}, ["segmentation_left.png", "segmentation_right.png", "base_torso.png", "phases.png"]),
        ({"base": False}, ["segmentation_left.png", "segmentation_right.png", "base_torso.png", "phases.png"]),
        ({"base": False, "torso": False}, ["segmentation_left.png", "segmentation_right.png", "phases.png"]),
        ({"arms": ("right",)}, ["segmentation_right.png", "base_torso.png", "phases.png"]),
        ({"arms": ("right",), "base": False}, ["segmentation_right.png", "base_torso.png", "phases.png"]),
        ({"arms": ("right",), "base": False, "torso": False}, ["segmentation_right.png", "phases.png"]),
        ({"arms": ("left",), "base": False, "torso": False}, ["segmentation_left.png", "phases.png"]),
    ],
)
def test_write_figures_names(
    kwargs: dict[str, object], expected: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Which figures exist depends on the streams (drawing is stubbed: the figures are tested above)."""
    calls: list[tuple[str, dict[str, object]]] = []

    def stub(name: str) -> Callable[..., Path]:
        def draw(seg: Segmentation, *args: object, **kw: object) -> Path:
            path = Path(str(args[-1]))
            calls.append((name, {"args": args[:-1], **kw}))
            path.write_bytes(PNG_MAGIC)
            return path

        return draw

    for name in ("plot_arm_segmentation", "plot_base_torso", "plot_phases"):
        monkeypatch.setattr(plots, name, stub(name))
    seg = segment_episode(_episode(30.0, **kwargs))  # type: ignore[arg-type]
    paths = plots.write_figures(seg, tmp_path / "new" / "dir")
    assert [p.name for p in paths] == expected
    assert all(p.exists() and p.parent == tmp_path / "new" / "dir" for p in paths)
    arms = [c[1]["args"][0] for c in calls if c[0] == "plot_arm_segmentation"]  # type: ignore[index]
    assert arms == [n.removeprefix("segmentation_").removesuffix(".png") for n in expected if "segmentation" in n]


def test_write_figures_passes_reference_and_truth(
    short_seg: Segmentation, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen: dict[str, object] = {}

    def fake_phases(seg: Segmentation, path: str | Path, **kw: object) -> Path:
        seen.update(kw)
        return Path(path)

    monkeypatch.setattr(plots, "plot_phases", fake_phases)
    monkeypatch.setattr(plots, "plot_arm_segmentation", lambda seg, arm, path: Path(path))
    monkeypatch.setattr(plots, "plot_base_torso", lambda seg, path: Path(path))
    reference = [ReferenceAnnotation(start_s=0.0, end_s=15.0, text="first half")]
    truth = [(0.0, 30.0, "STABLE")]
    paths = plots.write_figures(short_seg, tmp_path, reference=reference, truth_phases=truth)
    assert paths[-1] == tmp_path / "phases.png"
    assert seen == {"reference": reference, "truth_phases": truth}


def test_figures_can_be_drawn_from_threads(short_seg: Segmentation, tmp_path: Path) -> None:
    errors: list[BaseException] = []

    def work(i: int) -> None:
        try:
            plots.plot_phases(short_seg, tmp_path / f"t{i}" / "phases.png")
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors
    assert (tmp_path / "t0" / "phases.png").read_bytes() == (tmp_path / "t1" / "phases.png").read_bytes()


def test_missing_matplotlib_raises_missing_extra(
    short_seg: Segmentation, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import builtins

    from phaselabel.errors import MissingExtraError

    real_import = builtins.__import__

    def fake_import(name: str, *args: object, **kwargs: object) -> object:
        if name == "matplotlib" or name.startswith("matplotlib."):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(MissingExtraError, match=r"phaselabel\[plots\]"):
        plots.plot_phases(short_seg, tmp_path / "x.png")
