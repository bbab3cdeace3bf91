"""What a laid-out matplotlib figure shows, rail by rail, for tests of ``phaselabel.plots`` (test helper)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Rail:
    """One axes of a figure as a reader sees it.

    Attributes:
        name: the row name on the left (the y label).
        bars: every horizontal bar drawn, in drawing order: ``(start_s, end_s, face colour as #rrggbb)``.
        markers: per plotted marker series (no line), its ``(marker, x values)``.
        lines: labels of the line plots (matplotlib's ``_child…`` placeholders left out).
        texts: the visible texts inside the axes (bar texts after fitting, notes).
        legend: the legend's entries (empty without a legend).
        yticks: the y tick labels.
        outlines: every unfilled rectangle drawn over the bars (a mark on a row), in drawing order:
            ``(start_s, end_s, hatch or "", edge line width in points)``.
    """

    name: str
    bars: list[tuple[float, float, str]]
    markers: list[tuple[str, list[float]]]
    lines: list[str]
    texts: list[str]
    legend: list[str]
    yticks: list[str]
    outlines: list[tuple[float, float, str, float]] = field(default_factory=list)

    def bar_colors(self) -> list[str]:
        """The face colours of :attr:`bars`."""
        return [c for _, _, c in self.bars]

    def spans(self) -> list[tuple[float, float]]:
        """``(start_s, end_s)`` of :attr:`bars`, rounded to the microsecond."""
        return [(round(a, 6), round(b, 6)) for a, b, _ in self.bars]


def rails(fig: Any) -> list[Rail]:
    """Every axes of ``fig`` (subfigures included), top to bottom per block."""
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import to_hex
    from matplotlib.patches import Rectangle

    out = []
    for ax in fig.axes:
        bars: list[tuple[float, float, str]] = []
        for coll in ax.collections:
            if isinstance(coll, PolyCollection):
                paths = coll.get_paths()
                rgba = np.atleast_2d(np.asarray(coll.get_facecolor(), dtype=np.float64))
                if len(rgba) == 1:  # one colour for every bar
                    rgba = np.repeat(rgba, len(paths), axis=0)
                faces = [to_hex(tuple(c)) for c in rgba]
                for path, face in zip(paths, faces, strict=True):
                    xs = np.asarray(path.vertices, dtype=np.float64)[:, 0]
                    bars.append((float(xs.min()), float(xs.max()), face))
        markers = [
            (str(line.get_marker()), [float(x) for x in line.get_xdata()])
            for line in ax.lines
            if line.get_linestyle() in ("None", "none", "") and line.get_marker() not in (None, "None", "none", "")
        ]
        lines = [str(line.get_label()) for line in ax.lines if not str(line.get_label()).startswith("_")]
        outlines = [
            (
                round(float(p.get_x()), 6),
                round(float(p.get_x() + p.get_width()), 6),
                p.get_hatch() or "",
                p.get_linewidth(),
            )
            for p in ax.patches
            if isinstance(p, Rectangle) and not p.get_fill()
        ]
        legend = ax.get_legend()
        out.append(
            Rail(
                name=ax.get_ylabel(),
                bars=bars,
                markers=markers,
                lines=lines,
                texts=[t.get_text() for t in ax.texts if t.get_visible()],
                legend=[] if legend is None else [t.get_text() for t in legend.get_texts()],
                yticks=[t.get_text() for t in ax.get_yticklabels()],
                outlines=outlines,
            )
        )
    return out


@dataclass(frozen=True)
class Connector:
    """A line drawn from one rail to another (a :class:`matplotlib.patches.ConnectionPatch`).

    Attributes:
        start: the rail it starts on (its name) and where, ``(x s, y)`` in that rail's data units.
        end: the rail it ends on and where.
        style: the arrow style's class name (``CurveFilledB`` for an arrow ``-|>``, ``BarAB`` for a bracket).
    """

    start: tuple[str, tuple[float, float]]
    end: tuple[str, tuple[float, float]]
    style: str


def connectors(fig: Any) -> list[Connector]:
    """Every rail-to-rail connector of ``fig`` (and its subfigures), in drawing order, positions rounded to 1 µs."""
    from matplotlib.patches import ConnectionPatch

    def point(xy: Any) -> tuple[float, float]:
        return (round(float(xy[0]), 6), round(float(xy[1]), 6))

    figures = [fig, *fig.subfigs]
    return [
        Connector(
            start=(a.axesA.get_ylabel(), point(a.xy1)),
            end=(a.axesB.get_ylabel(), point(a.xy2)),
            style=type(a.get_arrowstyle()).__name__,
        )
        for f in figures
        for a in f.artists
        if isinstance(a, ConnectionPatch)
    ]


def title(fig: Any) -> str:
    """The figure's title (``suptitle``)."""
    return str(fig.get_suptitle())


def figure_legend(fig: Any) -> list[str]:
    """The entries of the figure-level legends (under the time axis)."""
    return [t.get_text() for legend in fig.legends for t in legend.get_texts()]


def time_ticks(fig: Any) -> list[str]:
    """The time tick labels of the bottom axes."""
    return [t.get_text() for t in fig.axes[-1].get_xticklabels()]


def legend_colors(fig: Any) -> list[tuple[str, str]]:
    """``(colour as #rrggbbaa, entry text)`` of every coloured legend entry of ``fig`` (axes and figure legends).

    A patch gives its face colour, a marker its face colour, a line its colour; entries with no
    visible face (text-only keys, outlines) give none, nor do hatched patches (the hatch carries their meaning).
    """
    from matplotlib.colors import to_hex
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None] + list(fig.legends)
    out = []
    for legend in legends:
        for handle, text in zip(legend.legend_handles, legend.get_texts(), strict=True):
            if isinstance(handle, Patch):
                if handle.get_hatch():
                    continue  # a hatched patch means what its hatch does, not its face
                rgba = handle.get_facecolor()
            elif isinstance(handle, Line2D):
                marker = handle.get_marker()
                rgba = handle.get_markerfacecolor() if marker not in (None, "None", "none", "") else handle.get_color()
            else:
                continue
            color = to_hex(rgba, keep_alpha=True)
            if color.endswith("00") or not text.get_text():  # transparent: no colour to mean anything
                continue
            out.append((color, text.get_text()))
    return out


def delta_e(a: str, b: str) -> float:
    """CIE76 colour difference ΔE*ab of two colours (sRGB, D65): about 2.3 is just noticeable."""
    from matplotlib.colors import to_rgb

    def lab(c: str) -> np.ndarray:
        rgb = np.asarray(to_rgb(c), dtype=np.float64)
        lin = np.where(rgb > 0.04045, ((rgb + 0.055) / 1.055) ** 2.4, rgb / 12.92)
        m = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])
        xyz = m @ lin / np.array([0.95047, 1.0, 1.08883])
        f = np.where(xyz > 0.008856, np.cbrt(xyz), 7.787 * xyz + 16.0 / 116.0)
        return np.array([116.0 * f[1] - 16.0, 500.0 * (f[0] - f[1]), 200.0 * (f[1] - f[2])])

    return float(np.linalg.norm(lab(a) - lab(b)))
