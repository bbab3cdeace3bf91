"""What a laid-out matplotlib figure shows, rail by rail, for tests of ``phaselabel.plots`` (test helper)."""

from __future__ import annotations

from dataclasses import dataclass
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
    """

    name: str
    bars: list[tuple[float, float, str]]
    markers: list[tuple[str, list[float]]]
    lines: list[str]
    texts: list[str]
    legend: list[str]
    yticks: list[str]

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
            )
        )
    return out


def title(fig: Any) -> str:
    """The figure's title (``suptitle``)."""
    return str(fig.get_suptitle())


def figure_legend(fig: Any) -> list[str]:
    """The entries of the figure-level legends (under the time axis)."""
    return [t.get_text() for legend in fig.legends for t in legend.get_texts()]


def time_ticks(fig: Any) -> list[str]:
    """The time tick labels of the bottom axes."""
    return [t.get_text() for t in fig.axes[-1].get_xticklabels()]
