"""Every segmentation figure in one place (design §2; the paper's arm, platform/torso and cross-stream figures).

Figures are drawn with matplotlib's object API on an Agg canvas (no pyplot, no
global state), so they may be drawn from several threads at once. matplotlib is
the optional extra ``plots``; without it every function raises
:class:`~phaselabel.errors.MissingExtraError`.

All time axes are in seconds and shared within a figure. The figure width grows
with the episode duration (:func:`figure_width_in`) so that a 30 s and a
10-minute episode are both readable; text is written inside a bar only when it
fits there, measured in pixels on the final layout.
"""

from __future__ import annotations

import io
import math
import re
from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from phaselabel._shared.arrays import BoolArray, FloatArray
from phaselabel._shared.atomic import atomic_write_bytes
from phaselabel._shared.runs import true_runs, value_runs
from phaselabel.episode import ReferenceAnnotation
from phaselabel.errors import MissingExtraError
from phaselabel.segment.combine import LABELS
from phaselabel.segment.pipeline import Segmentation, nav_direction
from phaselabel.segment.signed import SignalSegmentation, signature_text

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.text import Text

    from phaselabel.aggregate.graph import HolderSpan, PossessionGraph
    from phaselabel.aggregate.rows import Stream, StreamRow
    from phaselabel.reason.schema import PhaseAnswer
    from phaselabel.segment.pipeline import Phase

__all__ = [
    "CLASS_COLORS",
    "DPI",
    "HOLDER_COLORS",
    "LABEL_COLORS",
    "blank_figure",
    "build_arm_segmentation",
    "build_base_torso",
    "build_phases",
    "build_streams",
    "figure_width_in",
    "plot_arm_segmentation",
    "plot_base_torso",
    "plot_phases",
    "plot_streams",
    "save_figure",
    "write_figures",
]


#: Resolution of every figure, dots per inch.
DPI = 110
# The palette. Every colour below has one meaning on every figure it appears in: the
# primary labels (and the arm/torso/base they name) keep matplotlib's saturated tab10
# hues; the row classes of the streams figure use hues and lightnesses clearly apart
# from those (no class is green, red, blue, orange or purple); signed labels, base
# axes and reference annotations have their own. The tests check, figure by figure,
# that no colour is drawn with two meanings and that different meanings are at least
# ΔE*ab 12 apart (CIE76), so that they also look different.

#: One colour per primary label, used for that label (and its arm, torso or base) in every figure.
LABEL_COLORS: dict[str, str] = {
    "STABLE": "#c8c8c8",
    "NAV": "#2ca02c",
    "TORSO": "#9467bd",
    "LEFT": "#1f77b4",
    "RIGHT": "#ff7f0e",
    "BOTH": "#d62728",
}
_UNKNOWN_COLOR = "#8c8c8c"
_ARM_COLORS = {"left": LABEL_COLORS["LEFT"], "right": LABEL_COLORS["RIGHT"]}
#: Signed per-axis labels (+, 0, −): brown/teal, apart from the label hues.
_SIGN_COLORS = {1: "#8c510a", 0: "#efefef", -1: "#01665e"}
_SIGN_NAMES = {1: "+  (v > θ)", 0: "0  (|v| ≤ θ)", -1: "−  (v < −θ)"}
_NAV_SHORT = {
    "forward": "fwd",
    "backward": "back",
    "left": "left",
    "right": "right",
    "turn_left": "↺ left",
    "turn_right": "↻ right",
    "none": "",
}
# line colours of the per-axis signals (positions, velocities): none is a label, sign or signature colour
_AXIS_COLORS = ("#222222", "#e6ab02", "#e7298a", "#66a61e", "#a6761d", "#17becf", "#7f7f7f", "#bcbd22", "#1b9e77")
# tab20's light half (no greys, none a label or axis colour): the per-arm constant-signature runs
_SIGNATURE_COLORS = (
    "#aec7e8",
    "#ffbb78",
    "#98df8a",
    "#ff9896",
    "#c5b0d5",
    "#c49c94",
    "#f7b6d2",
    "#dbdb8d",
    "#9edae5",
    "#6baed6",
    "#fdae6b",
    "#74c476",
    "#9e9ac8",
)
#: Alternating shades of the dataset's reference annotations (warm beige, apart from STABLE and idle greys).
_REFERENCE_SHADES = ("#eadfc8", "#d5c29c")
_FONT = 7.0
_LABEL_FONT = 8.0
_TITLE_FONT = 10.0
# a line-plot row and a rail row, inches
_PLOT_H = 1.35
_RAIL_H = 0.42
_NOTE_H = 0.3
# signature colours named in the legend (most frequent first)
_MAX_SIGNATURES_SHOWN = 5
# row names sit this far left of the axes, clear of the numeric y tick labels
_ROW_LABEL_GAP_IN = 0.45
# row names on the left plus legends on the right, roughly, inches
_MARGINS_IN = 2.7


def figure_width_in(duration_s: float) -> float:
    """Width of every figure for an episode of ``duration_s`` seconds, inches.

    8 in plus 0.12 in per 10 s, capped at 40 in: about 8.4 in for 30 s and 15 in for 10 minutes.
    """
    return float(min(40.0, 8.0 + 0.12 * max(0.0, duration_s) / 10.0))


# --------------------------------------------------------------------------- matplotlib plumbing


def _new_figure(
    seg: Segmentation, heights_in: Sequence[float], title: str, *, extra_in: float = 0.0
) -> tuple[Figure, list[Axes]]:
    """A constrained-layout figure on an Agg canvas with one full-width row per height, sharing x.

    Args:
        seg: the segmentation (its duration sets the width).
        heights_in: height of each row, inches.
        title: figure title.
        extra_in: height added for figure-level legends, inches.
    """
    edges = _edges(seg)
    return _stream_figure(float(edges[0]), float(edges[-1]), heights_in, title, extra_in=extra_in)


def _time_ticks(ax: Axes, width_in: float) -> None:
    """About 1.6 labelled time ticks per inch of axes (labels never collide), minor ticks between."""
    from matplotlib.ticker import AutoMinorLocator, MaxNLocator

    axes_in = max(1.0, width_in - _MARGINS_IN)
    ax.xaxis.set_major_locator(MaxNLocator(nbins=max(3, int(axes_in * 1.6)), steps=[1, 2, 2.5, 5, 10]))
    ax.xaxis.set_minor_locator(AutoMinorLocator())


def _px_per_s(ax: Axes, edges: FloatArray) -> float:
    """Rough horizontal scale of ``ax`` before layout, pixels per second."""
    width_px = float(ax.figure.bbox.width)
    return max(DPI, width_px - _MARGINS_IN * DPI) / max(float(edges[-1] - edges[0]), 1e-9)


def _duration(seg: Segmentation) -> float:
    edges = _edges(seg)
    return float(edges[-1] - edges[0])


def _edges(seg: Segmentation) -> FloatArray:
    """(T+1,) frame start times plus the episode end: frame range ``[s, e)`` spans ``edges[s]..edges[e]``."""
    ts = seg.timestamps
    return np.append(ts, ts[-1] + 1.0 / seg.fps).astype(np.float64)


def _row_label(ax: Axes, text: str) -> None:
    """A horizontal row name at a fixed distance left of the axes, so that all rows' names align."""
    from matplotlib.transforms import ScaledTranslation

    ax.set_ylabel(text, rotation=0, ha="right", va="center", fontsize=_LABEL_FONT)
    offset = ScaledTranslation(-_ROW_LABEL_GAP_IN, 0.0, ax.figure.dpi_scale_trans)
    ax.yaxis.set_label_coords(0.0, 0.5, transform=ax.transAxes + offset)


def _rail(ax: Axes, name: str) -> None:
    """Style ``ax`` as a timeline rail: [0, 1] in y, no y ticks, a horizontal name on the left."""
    ax.set_ylim(0.0, 1.0)
    ax.set_yticks([])
    _row_label(ax, name)


def _note(ax: Axes, name: str, text: str) -> None:
    """A rail that only says why its data are absent."""
    _rail(ax, name)
    _note_text(ax, text)


def _note_text(ax: Axes, text: str) -> None:
    ax.text(
        0.5,
        0.5,
        text,
        transform=ax.transAxes,
        ha="center",
        va="center",
        fontsize=_FONT,
        color="#666666",
        style="italic",
    )


def _legend(
    ax: Axes,
    handles: Sequence[Artist],
    *,
    ncol: int = 1,
    title: str | None = None,
    labels: Sequence[str] | None = None,
) -> None:
    """A small frameless legend to the right of ``ax`` (constrained layout makes room for it)."""
    if not handles:
        return
    extra: dict[str, Any] = {} if labels is None else {"labels": list(labels)}
    ax.legend(
        handles=list(handles),
        **extra,
        loc="center left",
        bbox_to_anchor=(1.005, 0.5),
        fontsize=_FONT - 0.5,
        frameon=False,
        ncol=ncol,
        handlelength=1.4,
        handletextpad=0.4,
        columnspacing=0.8,
        labelspacing=0.25,
        borderaxespad=0.2,
        title=title,
        title_fontsize=_FONT - 0.5,
    )


def _patch(color: str, label: str, **kwargs: Any) -> Artist:
    from matplotlib.patches import Patch

    return Patch(facecolor=color, label=label, **kwargs)


def _line(color: str, label: str, **kwargs: Any) -> Artist:
    from matplotlib.lines import Line2D

    return Line2D([], [], color=color, label=label, **kwargs)


def _marker(color: str, marker: str, label: str) -> Artist:
    from matplotlib.lines import Line2D

    return Line2D(
        [],
        [],
        color=color,
        marker=marker,
        linestyle="none",
        markersize=6,
        markeredgecolor="black",
        markeredgewidth=0.4,
        label=label,
    )


def _text_color(color: str) -> str:
    """Black or white, whichever reads better on ``color``."""
    from matplotlib.colors import to_rgb

    r, g, b = to_rgb(color)
    return "black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.55 else "white"


@dataclass
class _BarText:
    ax: Axes
    x0: float
    x1: float
    artist: Text
    candidates: tuple[str, ...]
    keyed: bool = False


@dataclass
class _TextFitter:
    """Text written inside bars; after layout, each keeps the first candidate that fits its bar in pixels.

    Every candidate is a whole text (a kind, a verb, a direction), never a cut fragment; a bar
    none of whose candidates fits shows nothing, its meaning being in a legend (the colour's
    entry), or, for ``keyed`` texts, a number that a key added to the axes' legend explains.
    """

    items: list[_BarText] = field(default_factory=list)

    def add(
        self,
        ax: Axes,
        x0: float,
        x1: float,
        y: float,
        candidates: Sequence[str],
        *,
        color: str = "black",
        keyed: bool = False,
    ) -> None:
        cands = tuple(c for c in candidates if c)
        if not cands or x1 <= x0:
            return
        artist = ax.text(
            (x0 + x1) / 2.0, y, cands[0], ha="center", va="center", fontsize=_FONT - 0.5, color=color, clip_on=True
        )
        artist.set_in_layout(False)
        self.items.append(_BarText(ax, x0, x1, artist, cands, keyed))

    def key_unfitted(self) -> bool:
        """Number the keyed texts that fit nowhere and explain the numbers in their axes' legend.

        Returns:
            Whether a key was added (the figure then needs laying out again).
        """
        from matplotlib.patches import Patch

        keys: dict[Any, list[str]] = {}
        for item in self.items:
            if item.keyed and not item.artist.get_visible():
                entries = keys.setdefault(item.ax, [])
                entries.append(item.candidates[0])
                item.candidates = (*item.candidates, str(len(entries)))
                item.artist.set_visible(True)
        for ax, entries in keys.items():
            old = ax.get_legend()
            handles = [] if old is None else list(old.legend_handles)
            labels = [] if old is None else [t.get_text() for t in old.get_texts()]
            handles += [Patch(facecolor="none", edgecolor="none") for _ in entries]
            labels += [f"{i}: {text}" for i, text in enumerate(entries, start=1)]
            _legend(ax, [h for h in handles if h is not None], labels=labels, ncol=max(1, math.ceil(len(labels) / 6)))
        return bool(keys)

    def fit(self, fig: Figure) -> None:
        if not self.items:
            return
        renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
        for item in self.items:
            item.artist.set_visible(True)
            (px0, _), (px1, _) = item.ax.transData.transform([(item.x0, 0.0), (item.x1, 0.0)])
            bar_px = abs(float(px1) - float(px0))
            chosen = None
            for text in item.candidates:
                item.artist.set_text(text)
                # a little air on both sides; less for one-letter abbreviations
                if item.artist.get_window_extent(renderer).width <= bar_px - (4.0 if len(text) <= 2 else 6.0):
                    chosen = text
                    break
            if chosen is None:
                item.artist.set_visible(False)


def _truncations(text: str) -> tuple[str, ...]:
    """``text`` and ever fewer of its leading whole words, ``…``-ended, for free text in a bar that may be narrow.

    Words are never cut: the shortest candidate is the first word (and ``…``).
    """
    words = text.split()
    out = [" ".join(words)]
    n = len(words)
    while n > 1:
        n = max(1, int(n * 0.7)) if n > 2 else n - 1
        out.append(" ".join(words[:n]).rstrip(",;:") + "…")
    return tuple(out)


def _finish(fig: Figure, fitter: _TextFitter | None = None) -> Figure:
    """Lay the figure out and fit the bar texts to the final geometry (again: a no-op).

    Where keyed texts fit nowhere, their key enlarges a legend: the figure is laid out and fitted once more.
    """
    engine = fig.get_layout_engine()
    if engine is not None:
        engine.execute(fig)
    if fitter is not None:
        fitter.fit(fig)
        if fitter.key_unfitted() and engine is not None:
            engine.execute(fig)
            fitter.fit(fig)
    if engine is not None:
        fig.set_layout_engine("none")  # keep this layout: the text fitting above relies on it
    return fig


def save_figure(fig: Figure, path: str | Path, fitter: _TextFitter | None = None) -> Path:
    """:func:`_finish` the figure, then render it to ``path`` as a PNG atomically."""
    _finish(fig, fitter)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return atomic_write_bytes(Path(path), buf.getvalue())


def _bars(
    ax: Axes,
    x0: Sequence[float] | FloatArray,
    x1: Sequence[float] | FloatArray,
    y: tuple[float, float],
    color: str | Sequence[str],
    **kwargs: Any,
) -> None:
    """Horizontal bars ``[x0, x1)`` in the y band ``(bottom, height)``; one collection for speed."""
    starts = np.asarray(x0, dtype=np.float64)
    widths = np.asarray(x1, dtype=np.float64) - starts
    if starts.size == 0:
        return
    ranges = [(float(s), float(w)) for s, w in zip(starts, widths, strict=True)]
    colors = [color] * len(ranges) if isinstance(color, str) else list(color)
    kwargs.setdefault("linewidth", 0.0)
    ax.broken_barh(ranges, y, facecolors=colors, **kwargs)


def _mask_bars(ax: Axes, edges: FloatArray, mask: BoolArray, y: tuple[float, float], color: str, **kw: Any) -> None:
    starts, ends = true_runs(mask)
    _bars(ax, edges[starts], edges[ends], y, color, **kw)


def _shade_mask(ax: Axes, edges: FloatArray, mask: BoolArray, color: str, alpha: float) -> None:
    """Light vertical shading of the ``True`` runs of ``mask`` across the whole height of ``ax``."""
    _mask_bars(ax, edges, mask, (0.0, 1.0), color, alpha=alpha, transform=ax.get_xaxis_transform())


def _event_markers(ax: Axes, seg: Segmentation, y: float, *, arm: str | None = None, size: float = 6.0) -> None:
    """Gripper events as ▼ (close) / ▲ (open) at height ``y`` (axes data units), coloured by arm.

    Markers shrink (down to 3.5 pt) where consecutive events would otherwise overlap.
    """
    times_all = np.array(sorted(e.t_s for e in seg.events if arm is None or e.arm == arm))
    if times_all.size > 1:
        gap_pt = float(np.diff(times_all).min()) * _px_per_s(ax, _edges(seg)) * 72.0 / DPI
        size = float(np.clip(gap_pt, 3.5, size))
    for a in ("left", "right"):
        if arm is not None and a != arm:
            continue
        for kind, marker in (("close", "v"), ("open", "^")):
            times = [e.t_s for e in seg.events if e.arm == a and e.kind == kind]
            if times:
                ax.plot(
                    times,
                    [y] * len(times),
                    linestyle="none",
                    marker=marker,
                    markersize=size,
                    color=_ARM_COLORS[a],
                    markeredgecolor="black",
                    markeredgewidth=0.4,
                    clip_on=False,
                    zorder=5,
                )


def _event_handles(arms: Iterable[str]) -> list[Artist]:
    out: list[Artist] = []
    for a in arms:
        out.append(_marker(_ARM_COLORS[a], "v", f"{a} close"))
        out.append(_marker(_ARM_COLORS[a], "^", f"{a} open"))
    return out


def _fit_y(ax: Axes, values: Sequence[FloatArray], levels: Sequence[float] = ()) -> None:
    """Tight y limits around ``values`` and ``levels`` with a small margin, and at most 4 y ticks."""
    from matplotlib.ticker import MaxNLocator

    finite = [v[np.isfinite(v)] for v in values]
    parts = [v for v in finite if v.size] + [np.asarray(levels, dtype=np.float64)]
    allv = np.concatenate(parts) if parts else np.zeros(1)
    if allv.size == 0:
        allv = np.zeros(1)
    lo, hi = float(allv.min()), float(allv.max())
    span = hi - lo if hi > lo else max(abs(hi), 1.0)
    ax.set_ylim(lo - 0.08 * span, hi + 0.08 * span)
    ax.yaxis.set_major_locator(MaxNLocator(nbins=4))


def _threshold_lines(ax: Axes, thresholds: Iterable[float], *, both_signs: bool = True) -> None:
    for thr in sorted(set(float(t) for t in thresholds)):
        ax.axhline(thr, color="#444444", linestyle="--", linewidth=0.8)
        if both_signs:
            ax.axhline(-thr, color="#444444", linestyle="--", linewidth=0.8)


def _fmt_thresholds(thresholds: Sequence[float], unit: str) -> str:
    vals = sorted(set(round(float(t), 6) for t in thresholds))
    return "±θ = " + ", ".join(f"{v:g}" for v in vals) + f" {unit}"


# --------------------------------------------------------------------------- shared rows


def _sign_bands(ax: Axes, sig: SignalSegmentation, edges: FloatArray, name: str) -> None:
    """Per-axis signed labels as thin +/0/− colour bands, first axis on top."""
    k = len(sig.axes)
    for j in range(k):
        starts, ends = value_runs(sig.labels[:, j])
        vals = sig.labels[starts, j]
        y = (k - 1 - j + 0.12, 0.76)
        for v, color in _SIGN_COLORS.items():
            sel = vals == v
            _bars(ax, edges[starts[sel]], edges[ends[sel]], y, color)
    ax.set_ylim(0.0, float(k))
    ax.set_yticks([k - 1 - j + 0.5 for j in range(k)], list(sig.axes), fontsize=_FONT - 0.5)
    ax.tick_params(axis="y", length=0)
    _row_label(ax, name)
    _legend(ax, [_patch(_SIGN_COLORS[v], _SIGN_NAMES[v], edgecolor="#999999", linewidth=0.4) for v in (1, 0, -1)])


def _signature_colors(sig: SignalSegmentation) -> dict[tuple[int, ...], str]:
    """A colour per active signature, the most frequent (by duration) first."""
    total: dict[tuple[int, ...], int] = {}
    for r in sig.runs:
        if any(r.signature):
            total[r.signature] = total.get(r.signature, 0) + r.end - r.start
    order = sorted(total, key=lambda s: (-total[s], s))
    return {s: _SIGNATURE_COLORS[i % len(_SIGNATURE_COLORS)] for i, s in enumerate(order)}


def _compact_signature(signature: Sequence[int]) -> str:
    return "".join({-1: "-", 0: "0", 1: "+"}[int(v)] for v in signature)


def _signature_label(signature: tuple[int, ...], axes: Sequence[str]) -> str:
    text = signature_text(signature, axes)
    return text if len(axes) <= 3 else _compact_signature(signature)


def _signature_runs(
    ax: Axes, sig: SignalSegmentation, edges: FloatArray, colors: Mapping[tuple[int, ...], str], fitter: _TextFitter
) -> None:
    """Every constant-signature run before bridging; active ones coloured by signature, labelled when wide."""
    active = [r for r in sig.runs if any(r.signature)]
    _bars(
        ax,
        [edges[r.start] for r in active],
        [edges[r.end] for r in active],
        (0.15, 0.7),
        [colors[r.signature] for r in active],
        edgecolor="white",
        linewidth=0.5,
    )
    for r in active:
        c = colors[r.signature]
        fitter.add(
            ax,
            float(edges[r.start]),
            float(edges[r.end]),
            0.5,
            (signature_text(r.signature, sig.axes), _compact_signature(r.signature)),
            color=_text_color(c),
        )
    _rail(ax, "signature runs\n(before bridging)")
    order = list(colors)
    handles = [_patch(colors[s], _signature_label(s, sig.axes)) for s in order[:_MAX_SIGNATURES_SHOWN]]
    if len(order) > _MAX_SIGNATURES_SHOWN:
        handles.append(_patch("white", f"+{len(order) - _MAX_SIGNATURES_SHOWN} rarer", alpha=0.0))
    title = None if len(sig.axes) <= 3 else " ".join(sig.axes)
    _legend(ax, handles, title=title)


def _motion_segments(
    ax: Axes,
    sig: SignalSegmentation,
    edges: FloatArray,
    colors: Mapping[tuple[int, ...], str] | None,
    base_color: str,
    fitter: _TextFitter,
    texts: Sequence[Sequence[str]],
    extra: Sequence[Artist] = (),
    *,
    keyed: bool = False,
) -> None:
    """Final segments: refined extent (light, outlined), constant-signature pieces, bridged gaps hatched.

    ``extra`` legend entries follow the segments' own (the split marks of the arm figure). ``keyed``:
    a segment whose texts fit nowhere gets a number, explained in the legend (every segment is labelled).
    """
    segs = sig.segments
    _bars(
        ax,
        [edges[s.start] for s in segs],
        [edges[s.end] for s in segs],
        (0.08, 0.84),
        base_color,
        alpha=0.35,
        edgecolor="black",
        linewidth=0.6 if _px_per_s(ax, edges) >= 8.0 else 0.25,  # thin outlines where bars are only a few px wide
    )
    pieces = [p for s in segs for p in s.pieces if not p.bridged]
    gaps = [p for s in segs for p in s.pieces if p.bridged]
    piece_colors = [colors[p.signature] if colors else base_color for p in pieces]
    _bars(
        ax,
        [edges[p.start] for p in pieces],
        [edges[p.end] for p in pieces],
        (0.14, 0.36),
        piece_colors,
        edgecolor="white",
        linewidth=0.4,
    )
    _bars(
        ax,
        [edges[p.start] for p in gaps],
        [edges[p.end] for p in gaps],
        (0.14, 0.36),
        "white",
        edgecolor="#333333",
        hatch="/////",
        linewidth=0.4,
    )
    for s, cands in zip(segs, texts, strict=True):
        fitter.add(ax, float(edges[s.start]), float(edges[s.end]), 0.71, cands, color="black", keyed=keyed)
    handles = [
        _patch(base_color, "refined extent", alpha=0.35, edgecolor="black", linewidth=0.6),
        _patch(base_color if colors is None else "#7f7f7f", "pieces (by signature)" if colors else "unrefined extent"),
        _patch("white", "bridged gap", hatch="/////", edgecolor="#333333", linewidth=0.4),
        *extra,
    ]
    _legend(ax, handles)


def _split_marks(ax: Axes, sig: SignalSegmentation, edges: FloatArray) -> list[Artist]:
    """Design §2.7 candidates on the final-segments rail: a line and ▼ where the motion splits, ✕ where refused.

    Returns:
        The legend entries (none without candidates); the refused one counts the reasons.
    """
    used = [v for v in sig.valleys if v.used]
    refused = [v for v in sig.valleys if not v.used]
    handles: list[Artist] = []
    if used:
        xs = [float(edges[v.frame]) for v in used]
        for x in xs:
            ax.axvline(x, color="black", linewidth=1.0, label="_split")
        ax.plot(xs, [0.92] * len(xs), linestyle="none", marker="v", color="black", markersize=5.0, label="_split")
        handles.append(_marker("black", "v", "split (valley, turn)"))
    if refused:
        xs = [float(edges[v.frame]) for v in refused]
        ax.plot(xs, [0.92] * len(xs), linestyle="none", marker="x", color="#7f7f7f", markersize=4.0, label="_refused")
        counts: dict[str, int] = {}
        for v in refused:
            counts[v.verdict] = counts.get(v.verdict, 0) + 1
        why = ", ".join(f"{n} {reason.replace('_', ' ')}" for reason, n in sorted(counts.items(), key=lambda c: -c[1]))
        handles.append(_marker("#7f7f7f", "x", f"refused: {why}"))
    return handles


# --------------------------------------------------------------------------- arm figure


def build_arm_segmentation(seg: Segmentation, arm: str) -> Figure:
    """Direction-aware segmentation of one arm (the paper's arm-segmentation figure).

    Rows: smoothed positions per axis; filtered velocities with the ±θ thresholds;
    per-axis signed labels; the multi-axis constant-signature runs; the final
    segments after bridging and boundary refinement, with the splits of continuous
    motion (design §2.7: ▼ and a line where a valley or turn splits it, ✕ where a
    candidate was refused, the reasons counted in the legend); the arm's activity
    after the torso filter, with the torso-carried frames it lost.

    Args:
        seg: a segmentation from :func:`~phaselabel.segment.segment_episode`.
        arm: ``"left"`` or ``"right"``; must be in ``seg.arms``.

    Returns:
        The laid-out figure (Agg canvas, bar texts fitted) that :func:`plot_arm_segmentation` writes.

    Raises:
        ValueError: ``arm`` has no motion signal in ``seg``.
        MissingExtraError: matplotlib is not installed.
    """
    if arm not in seg.arms:
        raise ValueError(f"episode {seg.episode_id!r} has no {arm!r} arm signal; arms present: {sorted(seg.arms)}")
    sig = seg.arms[arm]
    joints = seg.arm_signal.get(arm) == "joints"
    k = len(sig.axes)
    unit, pos_name = ("rad", "joint\nposition (rad)") if joints else ("m", "smoothed\nposition (m)")
    signal_desc = (
        f"joint positions {sig.axes[0]}…{sig.axes[-1]} (no end-effector pose)"
        if joints
        else "end-effector position x, y, z"
    )
    title = f"Episode {seg.episode_id}: {arm} arm segmentation (signal: {signal_desc})"
    heights = [_PLOT_H, _PLOT_H, 0.13 * k + 0.25, 0.75, 0.6, 0.55]
    fig, axes = _new_figure(seg, heights, title)
    edges = _edges(seg)
    ts = seg.timestamps
    fitter = _TextFitter()
    color = _ARM_COLORS.get(arm, _UNKNOWN_COLOR)

    ax = axes[0]
    lines = [
        ax.plot(ts, sig.smoothed[:, j], color=_AXIS_COLORS[j % len(_AXIS_COLORS)], linewidth=1.0, label=sig.axes[j])[0]
        for j in range(k)
    ]
    _fit_y(ax, [sig.smoothed[:, j] for j in range(k)])
    _row_label(ax, pos_name)
    _legend(ax, lines, ncol=2 if k > 4 else 1)

    ax = axes[1]
    lines = [
        ax.plot(
            ts,
            sig.velocity[:, j],
            color=_AXIS_COLORS[j % len(_AXIS_COLORS)],
            linewidth=0.9,
            label=f"v{sig.axes[j]}" if not joints else f"d{sig.axes[j]}/dt",
        )[0]
        for j in range(k)
    ]
    _threshold_lines(ax, sig.thresholds)
    _fit_y(ax, [sig.velocity[:, j] for j in range(k)], [*sig.thresholds, *(-sig.thresholds)])
    _row_label(ax, f"filtered\nvelocity ({unit}/s)")
    thr_handle = _line("#444444", _fmt_thresholds(list(sig.thresholds), f"{unit}/s"), linestyle="--", linewidth=0.8)
    _legend(ax, [*lines, thr_handle], ncol=2 if k > 4 else 1)

    _sign_bands(axes[2], sig, edges, "signed labels")

    colors = _signature_colors(sig)
    _signature_runs(axes[3], sig, edges, colors, fitter)

    texts = []
    for s in sig.segments:
        signatures = [p.signature for p in s.pieces if not p.bridged]
        more = " …" if len(signatures) > 1 else ""
        full = [_signature_label(a, sig.axes) for a in signatures]
        compact = [_compact_signature(a) for a in signatures]
        texts.append((" → ".join(full), full[0] + more, " → ".join(compact), compact[0] + more, compact[0]))
    _motion_segments(axes[4], sig, edges, colors, color, fitter, texts, _split_marks(axes[4], sig, edges))
    _rail(axes[4], "final segments\n(bridged, refined)")

    ax = axes[5]
    active = seg.arm_active.get(arm, np.zeros(seg.n_frames, bool))
    removed = sig.mask & ~active
    _mask_bars(ax, edges, active, (0.15, 0.6), color)
    _mask_bars(ax, edges, removed, (0.15, 0.6), "white", edgecolor=LABEL_COLORS["TORSO"], hatch="xxxx", linewidth=0.5)
    _event_markers(ax, seg, 0.88, arm=arm, size=5.0)
    _rail(ax, "activity after\ntorso filter")
    _legend(
        ax,
        [
            _patch(color, f"{arm} arm active"),
            _patch("white", "torso-carried (removed)", hatch="xxxx", edgecolor=LABEL_COLORS["TORSO"], linewidth=0.5),
            *_event_handles([arm]),
        ],
    )
    return _finish(fig, fitter)


def plot_arm_segmentation(seg: Segmentation, arm: str, path: str | Path) -> Path:
    """Write :func:`build_arm_segmentation` of ``seg`` and ``arm`` to the PNG file ``path`` (folders are created).

    Returns:
        The written path.

    Raises:
        ValueError: ``arm`` has no motion signal in ``seg``.
        MissingExtraError: matplotlib is not installed.
    """
    return save_figure(build_arm_segmentation(seg, arm), path)


# --------------------------------------------------------------------------- base / torso figure


def _nav_texts(velocity: FloatArray, thresholds: FloatArray, fps: float) -> tuple[str, str, str]:
    """Whole labels of one NAV segment, longest first: ``NAV turn left 45°``, ``turn left 45°``, ``↺ 45°``.

    Args:
        velocity: (n, 3) robot-frame base velocities of the segment: forward, lateral (m/s), yaw rate (rad/s).
        thresholds: (3,) the base's ±θ per axis.
        fps: frames per second (the amount is the velocity summed over the segment's frames).
    """
    direction = nav_direction(velocity, thresholds)
    forward_m, lateral_m, yaw_rad = (velocity.sum(axis=0) / fps).tolist() if velocity.size else (0.0, 0.0, 0.0)
    if direction.startswith("turn_"):
        amount = f"{abs(math.degrees(yaw_rad)):.0f}°"
        text = f"turn {direction.removeprefix('turn_')} {amount}"
    else:
        metres = abs(lateral_m) if direction in ("left", "right") else abs(forward_m)
        amount = f"{metres:.1f} m"
        text = f"{direction} {amount}"
    return (f"NAV {text}", text, f"{_NAV_SHORT.get(direction, direction)} {amount}".strip())


def _has_torso(seg: Segmentation) -> bool:
    t = seg.torso
    return t.left_speed is not None or t.right_speed is not None or bool(t.active.any()) or bool(t.speed.any())


def build_base_torso(seg: Segmentation) -> Figure:
    """Base and torso segmentation (the paper's platform/torso figure).

    Base rows: forward and lateral velocity with ±θ, yaw rate with ±θ, signed labels,
    ``NAV`` segments with their direction. Torso rows: torso speed with its threshold,
    left/right arm joint speeds with the arm-still threshold, and the torso-active and
    torso-only (``TORSO``) runs. Rows whose data are absent are replaced by a note.

    Args:
        seg: a segmentation from :func:`~phaselabel.segment.segment_episode`.

    Returns:
        The laid-out figure (Agg canvas, bar texts fitted) that :func:`plot_base_torso` writes.

    Raises:
        MissingExtraError: matplotlib is not installed.
    """
    base = seg.base
    torso = _has_torso(seg)
    heights: list[float] = []
    if base is not None:
        heights += [_PLOT_H, _PLOT_H * 0.8, 0.13 * len(base.axes) + 0.25, 0.6]
    else:
        heights += [_NOTE_H]
    heights += [_PLOT_H * 0.8, _PLOT_H * 0.8, _RAIL_H] if torso else [_NOTE_H]
    title = f"Episode {seg.episode_id}: base and torso segmentation"
    fig, axes = _new_figure(seg, heights, title)
    edges = _edges(seg)
    ts = seg.timestamps
    cfg = seg.config
    fitter = _TextFitter()
    rows = iter(axes)

    if base is not None:
        ax = next(rows)
        names = ("forward", "lateral")
        lines = [
            ax.plot(ts, base.velocity[:, j], color=_AXIS_COLORS[j], linewidth=0.9, label=names[j])[0] for j in range(2)
        ]
        _threshold_lines(ax, base.thresholds[:2])
        _fit_y(ax, [base.velocity[:, 0], base.velocity[:, 1]], [float(base.thresholds[0]), -float(base.thresholds[0])])
        _row_label(ax, "base velocity\n(m/s)")
        thr = _line("#444444", _fmt_thresholds(list(base.thresholds[:2]), "m/s"), linestyle="--", linewidth=0.8)
        _legend(ax, [*lines, thr])

        ax = next(rows)
        yaw = ax.plot(ts, base.velocity[:, 2], color=_AXIS_COLORS[2], linewidth=0.9, label="yaw rate")[0]
        _threshold_lines(ax, base.thresholds[2:])
        _fit_y(ax, [base.velocity[:, 2]], [float(base.thresholds[2]), -float(base.thresholds[2])])
        _row_label(ax, "yaw rate\n(rad/s)")
        thr = _line("#444444", _fmt_thresholds(list(base.thresholds[2:]), "rad/s"), linestyle="--", linewidth=0.8)
        _legend(ax, [yaw, thr])

        _sign_bands(next(rows), base, edges, "signed labels")

        ax = next(rows)
        texts = [_nav_texts(base.velocity[s.start : s.end], base.thresholds, seg.fps) for s in base.segments]
        _motion_segments(ax, base, edges, None, LABEL_COLORS["NAV"], fitter, texts, keyed=True)
        _rail(ax, "NAV segments")
    else:
        _note(next(rows), "base", "no base recorded: no NAV segments")

    if torso:
        tq = seg.torso
        ax = next(rows)
        _shade_mask(ax, edges, tq.torso_only, LABEL_COLORS["TORSO"], 0.3)
        line = ax.plot(ts, tq.speed, color=LABEL_COLORS["TORSO"], linewidth=0.9, label="torso speed")[0]
        _threshold_lines(ax, [cfg.torso_theta_radps], both_signs=False)
        _fit_y(ax, [tq.speed], [0.0, cfg.torso_theta_radps])
        _row_label(ax, "torso speed\n(rad/s)")
        thr = _line("#444444", f"θ = {cfg.torso_theta_radps:g} rad/s", linestyle="--", linewidth=0.8)
        _legend(ax, [line, thr, _patch(LABEL_COLORS["TORSO"], "TORSO frames", alpha=0.3)])

        ax = next(rows)
        _shade_mask(ax, edges, tq.torso_only, LABEL_COLORS["TORSO"], 0.3)
        handles: list[Artist] = []
        speeds = []
        for a, speed in (("left", tq.left_speed), ("right", tq.right_speed)):
            if speed is not None:
                speeds.append(speed)
                handles.append(ax.plot(ts, speed, color=_ARM_COLORS[a], linewidth=0.9, label=f"{a} arm")[0])
        if speeds:
            _threshold_lines(ax, [cfg.arm_still_theta_radps], both_signs=False)
            _fit_y(ax, speeds, [0.0, cfg.arm_still_theta_radps])
            handles.append(
                _line("#444444", f"still θ = {cfg.arm_still_theta_radps:g} rad/s", linestyle="--", linewidth=0.8)
            )
        else:
            ax.set_yticks([])
            _note_text(
                ax,
                "no arm joint positions: both arms count as still"
                if tq.active.any()
                else "the torso never moves: the arm-still test is not needed",
            )
        _row_label(ax, "arm joint speed\n(rad/s)")
        _legend(ax, handles)

        ax = next(rows)
        _mask_bars(ax, edges, tq.active, (0.15, 0.7), LABEL_COLORS["TORSO"], alpha=0.3)
        _mask_bars(ax, edges, tq.torso_only, (0.3, 0.4), LABEL_COLORS["TORSO"])
        starts, ends = true_runs(tq.torso_only)
        for s, e in zip(starts.tolist(), ends.tolist(), strict=True):
            fitter.add(ax, float(edges[s]), float(edges[e]), 0.5, ("TORSO",), color="white")
        _rail(ax, "torso runs")
        _legend(
            ax,
            [
                _patch(LABEL_COLORS["TORSO"], "torso active", alpha=0.3),
                _patch(LABEL_COLORS["TORSO"], "TORSO (arms still)"),
            ],
        )
    else:
        _note(next(rows), "torso", "no torso recorded: no TORSO segments")
    return _finish(fig, fitter)


def plot_base_torso(seg: Segmentation, path: str | Path) -> Path:
    """Write :func:`build_base_torso` of ``seg`` to the PNG file ``path`` (folders are created).

    Returns:
        The written path.

    Raises:
        MissingExtraError: matplotlib is not installed.
    """
    return save_figure(build_base_torso(seg), path)


# --------------------------------------------------------------------------- phases figure


def _label_bars(
    ax: Axes,
    starts_s: Sequence[float],
    ends_s: Sequence[float],
    labels: Sequence[str],
    texts: Sequence[Sequence[str]],
    fitter: _TextFitter,
    y: tuple[float, float] = (0.1, 0.8),
) -> None:
    """Bars coloured by primary label with thin white separators and fitted text."""
    colors = [LABEL_COLORS.get(lab, _UNKNOWN_COLOR) for lab in labels]
    _bars(ax, starts_s, ends_s, y, colors, edgecolor="white", linewidth=0.8)
    for s, e, c, cands in zip(starts_s, ends_s, colors, texts, strict=True):
        fitter.add(ax, s, e, y[0] + y[1] / 2.0, cands, color=_text_color(c))


def _phase_texts(label: str, context: Iterable[str]) -> tuple[str, ...]:
    ctx = sorted(context)
    full = f"{label} +{' +'.join(ctx)}" if ctx else label
    return (full, label) if ctx else (label,)


def _activity_rail(ax: Axes, seg: Segmentation, arm: str, edges: FloatArray) -> None:
    name = f"{arm} arm"
    if arm not in seg.arms:
        _note(ax, name, f"no {arm} arm signal")
        return
    active = seg.arm_active[arm]
    removed = seg.arms[arm].mask & ~active
    _mask_bars(ax, edges, active, (0.15, 0.7), _ARM_COLORS[arm])
    _mask_bars(ax, edges, removed, (0.15, 0.7), "white", edgecolor=LABEL_COLORS["TORSO"], hatch="xxxx", linewidth=0.5)
    _rail(ax, name)


def build_phases(
    seg: Segmentation,
    *,
    reference: Sequence[ReferenceAnnotation] = (),
    truth_phases: Sequence[tuple[float, float, str]] | None = None,
    title: str | None = None,
) -> Figure:
    """Cross-stream construction of the phases (the paper's cross-stream figure).

    Rails: left and right arm activity after the torso filter, the torso filter
    (torso-only frames), base ``NAV``, the initial phases, the final phases (label,
    context, gripper events), the gripper events per arm, then the optional
    ground-truth phases and the dataset's reference annotations.

    Args:
        seg: a segmentation from :func:`~phaselabel.segment.segment_episode`.
        reference: the dataset's own annotations, one lane per annotation level.
        truth_phases: ``(start_s, end_s, label)`` ground-truth phases, drawn in the label colours.
        title: figure title; default names the episode and counts phases and events.

    Returns:
        The laid-out figure (Agg canvas, bar texts fitted) that :func:`plot_phases` writes.

    Raises:
        MissingExtraError: matplotlib is not installed.
    """
    levels: list[str] = []
    for r in reference:
        if r.level not in levels:
            levels.append(r.level)
    heights = [_RAIL_H] * 4 + [_RAIL_H, _RAIL_H * 1.3, _RAIL_H]
    if truth_phases is not None:
        heights.append(_RAIL_H)
    if reference:
        heights.append(_RAIL_H * max(1.0, 0.8 * len(levels)))
    if title is None:
        title = (
            f"Episode {seg.episode_id}: cross-stream phase construction — {len(seg.phases)} phases, "
            f"{len(seg.events)} gripper events, {_duration(seg):.1f} s"
        )
    fig, axes = _new_figure(seg, heights, title, extra_in=0.35)
    edges = _edges(seg)
    fitter = _TextFitter()
    rows = iter(axes)

    _activity_rail(next(rows), seg, "left", edges)
    _activity_rail(next(rows), seg, "right", edges)

    ax = next(rows)
    if _has_torso(seg):
        _mask_bars(ax, edges, seg.torso.active, (0.15, 0.7), LABEL_COLORS["TORSO"], alpha=0.3)
        _mask_bars(ax, edges, seg.torso.torso_only, (0.15, 0.7), LABEL_COLORS["TORSO"])
        _rail(ax, "torso filter\n(TORSO only)")
    else:
        _note(ax, "torso filter\n(TORSO only)", "no torso recorded")

    ax = next(rows)
    if seg.base is not None:
        _mask_bars(ax, edges, seg.base.mask, (0.15, 0.7), LABEL_COLORS["NAV"])
        for s in seg.base.segments:
            d = nav_direction(seg.base.velocity[s.start : s.end], seg.base.thresholds)
            fitter.add(ax, float(edges[s.start]), float(edges[s.end]), 0.5, (d, _NAV_SHORT.get(d, "")), color="white")
        _rail(ax, "base NAV")
    else:
        _note(ax, "base NAV", "no base recorded")

    ax = next(rows)
    ip = seg.initial_phases
    _label_bars(
        ax,
        [float(edges[p.start]) for p in ip],
        [float(edges[p.end]) for p in ip],
        [p.label for p in ip],
        [(p.label,) for p in ip],
        fitter,
    )
    _rail(ax, "initial phases")

    ax = next(rows)
    ph = seg.phases
    _label_bars(
        ax,
        [p.start_s for p in ph],
        [p.end_s for p in ph],
        [p.label for p in ph],
        [_phase_texts(p.label, p.context) for p in ph],
        fitter,
        y=(0.04, 0.7),
    )
    _event_markers(ax, seg, 0.87, size=5.5)
    _rail(ax, "final phases")

    ax = next(rows)
    for lane, arm in ((0.7, "left"), (0.3, "right")):
        ax.axhline(lane, color="#e0e0e0", linewidth=0.6, zorder=0)
        _event_markers(ax, seg, lane, arm=arm)
    _rail(ax, "gripper events")
    ax.set_yticks([0.7, 0.3], ["left", "right"], fontsize=_FONT - 0.5)
    ax.tick_params(axis="y", length=0)
    if not seg.events:
        _note(ax, "gripper events", "no gripper events")

    if truth_phases is not None:
        ax = next(rows)
        tp = sorted(truth_phases, key=lambda p: p[0])
        _label_bars(
            ax,
            [float(p[0]) for p in tp],
            [float(p[1]) for p in tp],
            [p[2] for p in tp],
            [(p[2],) for p in tp],
            fitter,
        )
        _rail(ax, "ground truth")
        if not tp:
            _note_text(ax, "no ground-truth phases")

    if reference:
        ax = next(rows)
        n = len(levels)
        for li, level in enumerate(levels):
            items = sorted((r for r in reference if r.level == level), key=lambda r: r.start_s)
            y0, h = (n - 1 - li) / n + 0.06 / n, 0.88 / n
            shades = [_REFERENCE_SHADES[i % 2] for i in range(len(items))]
            _bars(
                ax,
                [r.start_s for r in items],
                [r.end_s for r in items],
                (y0, h),
                shades,
                edgecolor="white",
                linewidth=0.8,
            )
            for r in items:
                fitter.add(ax, r.start_s, r.end_s, y0 + h / 2.0, _truncations(r.text))
        _rail(ax, "reference")
        if n > 1:
            ax.set_yticks([(n - 1 - li + 0.5) / n for li in range(n)], levels, fontsize=_FONT - 0.5)
            ax.tick_params(axis="y", length=0)

    # two legend rows under the time axis: the label colours, then the other symbols
    first: list[Artist] = [_patch(LABEL_COLORS[lab], lab) for lab in LABELS]
    second: list[Artist] = [
        _patch("white", "torso-carried (removed)", hatch="xxxx", edgecolor=LABEL_COLORS["TORSO"], linewidth=0.5),
        *_event_handles(("left", "right")),
    ]
    second += [_patch("white", "", alpha=0.0) for _ in range(len(first) - len(second))]
    handles = [h for pair in zip(first, second, strict=True) for h in pair]  # legends fill column by column
    _bottom_legend(fig, handles, ncol=len(first))
    return _finish(fig, fitter)


def plot_phases(
    seg: Segmentation,
    path: str | Path,
    *,
    reference: Sequence[ReferenceAnnotation] = (),
    truth_phases: Sequence[tuple[float, float, str]] | None = None,
    title: str | None = None,
) -> Path:
    """Write :func:`build_phases` (same arguments) to the PNG file ``path`` (folders are created).

    Returns:
        The written path.

    Raises:
        MissingExtraError: matplotlib is not installed.
    """
    return save_figure(build_phases(seg, reference=reference, truth_phases=truth_phases, title=title), path)


#: Width one bottom-legend entry takes at most (swatch and a label like "aggregated row"), inches: a row of
#: the streams legend holds no more entries than fit, so a short episode's narrow figure does not clip it.
_LEGEND_ENTRY_IN = 0.72


def _bottom_legend(fig: Figure, handles: Sequence[Artist], *, ncol: int) -> None:
    """A compact legend under the time axis, filled column by column."""
    fig.legend(
        handles=list(handles),
        loc="outside lower center",
        ncol=ncol,
        fontsize=_FONT - 0.5,
        frameon=False,
        handlelength=1.4,
        handletextpad=0.4,
        columnspacing=1.0,
    )


# --------------------------------------------------------------------------- all figures


def write_figures(
    seg: Segmentation,
    out_dir: str | Path,
    *,
    reference: Sequence[ReferenceAnnotation] = (),
    truth_phases: Sequence[tuple[float, float, str]] | None = None,
) -> list[Path]:
    """Write every segmentation figure of one episode into ``out_dir``.

    Files: ``segmentation_left.png`` and ``segmentation_right.png`` for the arms in
    ``seg.arms``; ``base_torso.png`` when the episode has a base or a torso;
    ``phases.png`` always.

    Args:
        seg: a segmentation from :func:`~phaselabel.segment.segment_episode`.
        out_dir: folder to write into (created when missing).
        reference: the dataset's own annotations, drawn on the phases figure.
        truth_phases: ``(start_s, end_s, label)`` ground-truth phases for the phases figure.

    Returns:
        The written paths, in the order above.

    Raises:
        MissingExtraError: matplotlib is not installed.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [
        plot_arm_segmentation(seg, arm, out / f"segmentation_{arm}.png") for arm in ("left", "right") if arm in seg.arms
    ]
    if seg.base is not None or _has_torso(seg):
        paths.append(plot_base_torso(seg, out / "base_torso.png"))
    paths.append(plot_phases(seg, out / "phases.png", reference=reference, truth_phases=truth_phases))
    return paths


# --------------------------------------------------------------------------- streams figure

#: One colour per canonical class of a stream row or a raw per-phase answer (arm classes, then base kinds).
CLASS_COLORS: dict[str, str] = {
    "approach": "#17becf",
    "grasp": "#e7298a",
    "hold": "#f0b400",
    "release": "#fbb4d9",
    "retract": "#b3e6ee",
    "contact": "#8c564b",
    "tool-use": "#bcbd22",
    "idle": "#f9f9f9",
    "navigate": "#525252",
    "turn": "#8f8f8f",
}
_REPAIR_RE = re.compile(r"^R[1-4]\b")
#: Who holds an object on the possession rail: the arm's colour, or the BOTH label's red for both arms at once.
HOLDER_COLORS: dict[str, str] = {
    "left": LABEL_COLORS["LEFT"],
    "right": LABEL_COLORS["RIGHT"],
    "both": LABEL_COLORS["BOTH"],
}
_HOLDER_NAMES = {"left": "left holds", "right": "right holds", "both": "both hold"}
# the possession rail's lane for what is held but never named
_UNNAMED_LANE = "unnamed object"
# composition marks on the arm rails: a handover row is outlined (and an arrow points from the giving row to the
# receiving one); a bimanual row is hatched (and a bracket joins the two arms' rows)
_HANDOVER_EDGE = "#000000"
_HANDOVER_LW = 1.8
_BIMANUAL_EDGE = "#6e6e6e"
_BIMANUAL_HATCH = "//"
_STREAM_ORDER: tuple[Stream, Stream, Stream] = ("left", "right", "base")
_NOT_VISUAL_RE = re.compile(r"\s*\(kinematic evidence only, not visual\)\s*$")


def _stream_figure(
    x0: float, x1: float, heights_in: Sequence[float], title: str, *, extra_in: float = 0.0
) -> tuple[Figure, list[Axes]]:
    """A constrained-layout Agg figure of full-width rails sharing a time axis ``[x0, x1]`` seconds.

    Args:
        x0: start of the time axis, seconds.
        x1: end of the time axis, seconds (sets the width with :func:`figure_width_in`).
        heights_in: height of each rail, inches.
        title: figure title.
        extra_in: height added for figure-level legends, inches.

    Returns:
        The figure and its axes, top to bottom.

    Raises:
        MissingExtraError: matplotlib is not installed.
    """
    width = figure_width_in(x1 - x0)
    fig = blank_figure(width, float(sum(heights_in)) + 0.75 + extra_in)
    axes = _rails(fig, x0, x1, heights_in, width)
    fig.suptitle(title, fontsize=_TITLE_FONT)
    return fig, axes


def blank_figure(width_in: float, height_in: float) -> Figure:
    """An empty constrained-layout figure on an Agg canvas, inches."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise MissingExtraError("matplotlib", "plots") from exc
    fig = Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _rails(container: Any, x0: float, x1: float, heights_in: Sequence[float], width_in: float) -> list[Axes]:
    """Full-width rails in ``container`` (a figure or subfigure) sharing the time axis ``[x0, x1]``, s."""
    grid = container.add_gridspec(len(heights_in), 1, height_ratios=list(heights_in))
    axes: list[Axes] = []
    for i in range(len(heights_in)):
        ax = container.add_subplot(grid[i, 0], sharex=axes[0] if axes else None)
        ax.tick_params(labelsize=_FONT)
        ax.grid(axis="x", color="#e6e6e6", linewidth=0.6)
        ax.set_axisbelow(True)
        if i < len(heights_in) - 1:
            ax.tick_params(axis="x", labelbottom=False)
        axes.append(ax)
    axes[0].set_xlim(x0, x1)
    axes[-1].set_xlabel("time (s)", fontsize=_LABEL_FONT)
    _time_ticks(axes[-1], width_in)
    return axes


def _class_color(kind: str) -> str:
    return CLASS_COLORS.get(kind, _UNKNOWN_COLOR)


def _short_summary(summary: str) -> str:
    """The summary without the kinematic reasoner's trailing not-visual note and its ``… stays idle`` clauses."""
    text = _NOT_VISUAL_RE.sub("", " ".join(summary.split()))
    clauses = [c.strip() for c in text.split(";")]
    kept = [c for c in clauses if c and not c.endswith("stays idle")]
    out = "; ".join(kept) if kept else text
    return out[:1].upper() + out[1:]


def _summary_texts(summary: str, label: str) -> tuple[str, ...]:
    """The short summary, then its first clause (whole), then the label: never a cut fragment."""
    text = _short_summary(summary)
    first = text.split(";")[0].strip()
    return (text, first[:1].upper() + first[1:], label)


def _verb_object(verb: str, obj: str | None) -> str:
    verb = " ".join(verb.split())
    return f"{verb} ({obj})" if obj else verb


def _raw_stream(
    phases: Sequence[Phase], answers: Sequence[PhaseAnswer], stream: Stream
) -> list[tuple[str, tuple[str, ...]]]:
    """Per phase, the canonical class of the raw answer for ``stream`` and its whole texts, longest first.

    Arms: ``verb (object)``, ``verb``, the class; base: the nav target or direction, the class.
    """
    from phaselabel.aggregate.streams import raw_class

    out: list[tuple[str, tuple[str, ...]]] = []
    for phase, answer in zip(phases, answers, strict=True):
        kind, direction = raw_class(stream, phase, answer)
        if stream == "base":
            target = answer.nav_target or (_NAV_SHORT.get(direction, direction) if direction else "")
            cands: tuple[str, ...] = (target, kind) if target else (kind,)
        else:
            arm = answer.left if stream == "left" else answer.right
            verb = " ".join(arm.verb.split())
            cands = (_verb_object(verb, arm.object), verb, kind)
        out.append((kind, tuple(dict.fromkeys(c for c in cands if c))))
    return out


def _repairs(row: StreamRow) -> tuple[str, ...]:
    """The repair rules (R1–R4, with their variant) recorded in the row's provenance."""
    return tuple(p for p in row.provenance if _REPAIR_RE.match(p))


def _row_texts(row: StreamRow) -> tuple[str, ...]:
    """Ever shorter texts for an aggregated row: ``kind: verb (object) [rules]`` down to the short kind."""
    kind = row.kind
    if row.stream == "base":
        direction = _NAV_SHORT.get(row.direction or "", row.direction or "")
        head = f"{kind} {direction}".strip()
        targets = ", ".join(row.verbs) if kind != "idle" else ""
        full = f"{head}: {targets}" if targets else head
    else:
        verbs = [v for v in row.verbs if v != kind]
        full = f"{kind}: {_verb_object('/'.join(verbs), row.object)}" if verbs else _verb_object(kind, row.object)
        head = f"{kind}: {_verb_object(verbs[0], row.object)}" if verbs else _verb_object(kind, row.object)
    rules = _repairs(row)
    tag = _composition_tag(row)
    cands: list[str] = []
    if rules:
        cands.append(f"{full} [{', '.join(rules)}]" + (f" · {tag}" if tag else ""))
    if tag:
        cands.append(f"{full} · {tag}")
    cands += [full, head, kind]  # no abbreviation: a bar too narrow for its kind is named by the colour legend
    seen: list[str] = []
    for c in cands:
        if c and c not in seen:
            seen.append(c)
    return tuple(seen)


def _composition_tag(row: StreamRow) -> str:
    """How the row acts with the other arm, in a word: ``gives``, ``receives``, ``handover``, ``bimanual`` or ``""``."""
    if row.composition == "handover":
        return {"give": "gives", "receive": "receives"}.get(row.role or "", "handover")
    return "bimanual" if row.composition == "bimanual" else ""


def _possession_lanes(
    graph: PossessionGraph | None, arms: Collection[str] = ("left", "right")
) -> list[tuple[str, list[HolderSpan]]]:
    """One lane per held object of ``graph``: its canonical name (objects in the graph's order, then names the
    spans use that are not among its objects, then what was held unnamed) and its holder spans by start time.

    Only spans of the robot's ``arms`` count (``both`` needs the two): objects that are never held get no lane;
    nothing held, no lane at all.
    """
    if graph is None:
        return []
    by_object: dict[str | None, list[HolderSpan]] = {}
    for span in graph.spans:
        if not set(("left", "right") if span.holder == "both" else (span.holder,)) <= set(arms):
            continue
        by_object.setdefault(span.object, []).append(span)
    names = [o.name for o in graph.objects if o.name in by_object]
    names += [n for n in by_object if n is not None and n not in names]
    order: list[str | None] = [*names, *([None] if None in by_object else [])]
    return [(name or _UNNAMED_LANE, sorted(by_object[name], key=lambda sp: sp.start_s)) for name in order]


def _partner_row(row: StreamRow, streams: Mapping[str, Sequence[StreamRow]]) -> StreamRow | None:
    """The other arm's row a composed row names as its partner, or None (no partner, or an index out of range)."""
    if row.partner is None:
        return None
    stream, index = row.partner
    rows = streams.get(stream, ())
    return rows[index] if 0 <= index < len(rows) else None


def _partner_pairs(streams: Mapping[str, Sequence[StreamRow]]) -> list[tuple[StreamRow, StreamRow]]:
    """The composed ``(left row, right row)`` pairs, each once, whichever of the two names the other."""
    pairs: dict[tuple[int, int], tuple[StreamRow, StreamRow]] = {}
    for stream, other in (("left", "right"), ("right", "left")):
        for i, row in enumerate(streams.get(stream, ())):
            partner = _partner_row(row, streams)
            if row.composition is None or partner is None or row.partner is None or partner.stream != other:
                continue
            j = row.partner[1]
            key, pair = ((i, j), (row, partner)) if stream == "left" else ((j, i), (partner, row))
            pairs.setdefault(key, pair)
    return [pairs[k] for k in sorted(pairs)]


def _connector_x(left: StreamRow, right: StreamRow, both: Sequence[HolderSpan]) -> float:
    """Where the connector of two partner rows stands, s: the middle of the both-arms span that overlaps the
    pair most, else of the rows' overlap, else of the gap between them."""
    lo, hi = min(left.start_s, right.start_s), max(left.end_s, right.end_s)
    shared = max(both, key=lambda sp: min(hi, sp.end_s) - max(lo, sp.start_s), default=None)
    if shared is not None and min(hi, shared.end_s) > max(lo, shared.start_s):
        return (shared.start_s + shared.end_s) / 2.0
    return (max(left.start_s, right.start_s) + min(left.end_s, right.end_s)) / 2.0


def _composed(row: StreamRow, arms: Collection[str]) -> bool:
    """Whether ``row`` is composed with a row of one of the drawn ``arms`` (a partner the robot has, or none named)."""
    return row.composition is not None and (row.partner is None or row.partner[0] in arms)


def _composition_marks(
    agg_axes: Mapping[str, Axes],
    streams: Mapping[str, Sequence[StreamRow]],
    window: tuple[float, float],
    both: Sequence[HolderSpan] = (),
) -> None:
    """Mark the composed rows on the arms' aggregated rails within ``window`` (s).

    A handover row is outlined and an arrow runs from the giving row to the receiving one; a bimanual row is
    hatched and a bracket joins it to the other arm's row. Arrow and bracket stand in the middle of the span
    in which both arms hold (``both``, the possession graph's ``both`` spans; :func:`_connector_x`).
    """
    from matplotlib.patches import ConnectionPatch, Rectangle

    lo, hi = window
    for stream in ("left", "right"):
        ax = agg_axes.get(stream)
        for row in streams.get(stream, ()):
            if ax is None or not _composed(row, agg_axes) or row.end_s <= lo or row.start_s >= hi:
                continue
            if row.composition == "handover":
                style: dict[str, Any] = {"edgecolor": _HANDOVER_EDGE, "linewidth": _HANDOVER_LW}
            else:
                # under the row's text (zorder 3), over its bar
                style = {"edgecolor": _BIMANUAL_EDGE, "linewidth": 0.0, "hatch": _BIMANUAL_HATCH, "zorder": 2}
            style.setdefault("zorder", 4)
            ax.add_patch(Rectangle((row.start_s, 0.06), row.end_s - row.start_s, 0.64, fill=False, **style))
    upper, lower = agg_axes.get("left"), agg_axes.get("right")
    if upper is None or lower is None:
        return
    for left, right in _partner_pairs(streams):
        x = _connector_x(left, right, both)
        if not lo <= x <= hi:
            continue
        composition = left.composition or right.composition
        # from the left rail's bar bottom to the right rail's bar top; a handover's arrow points at the receiver
        points = [(upper, (x, 0.06)), (lower, (x, 0.76))]
        if composition == "handover" and (left.role == "receive" or right.role == "give"):
            points.reverse()
        (ax_a, xy_a), (ax_b, xy_b) = points
        con = ConnectionPatch(
            xyA=xy_a,
            coordsA="data",
            axesA=ax_a,
            xyB=xy_b,
            coordsB="data",
            axesB=ax_b,
            arrowstyle="-|>" if composition == "handover" else "|-|,widthA=0.6,widthB=0.6",
            mutation_scale=8.0,
            color=_HANDOVER_EDGE if composition == "handover" else _BIMANUAL_EDGE,
            linewidth=1.0,
            zorder=7,
        )
        con.set_in_layout(False)
        upper.figure.add_artist(con)


def _time_range(
    phases: Sequence[Phase], streams: Mapping[str, Sequence[StreamRow]], reference: Sequence[ReferenceAnnotation]
) -> tuple[float, float]:
    """The episode's time range: the phases' when there are phases, else every row and annotation's."""
    if phases:
        return float(phases[0].start_s), float(max(p.end_s for p in phases))
    starts = [r.start_s for rows in streams.values() for r in rows] + [r.start_s for r in reference]
    ends = [r.end_s for rows in streams.values() for r in rows] + [r.end_s for r in reference]
    if not starts:
        return 0.0, 1.0
    lo, hi = float(min(starts)), float(max(ends))
    return lo, hi if hi > lo else lo + 1.0


#: Longest stretch of an episode on one line of the stream figure, seconds; longer episodes wrap.
STREAM_WRAP_S = 150.0
# width of a wrapped stream figure, inches (its lines are at most STREAM_WRAP_S long)
_WRAPPED_WIDTH_IN = 18.0


def _stream_events(ax: Axes, phases: Sequence[Phase], arm: str, window: tuple[float, float]) -> None:
    """The gripper events of ``arm`` (from the phases) in ``window`` (s): ▼ close / ▲ open atop its rail."""
    events = sorted({(e.t_s, e.kind) for p in phases for e in p.events if e.arm == arm})
    for kind, marker in (("close", "v"), ("open", "^")):
        times = [t for t, k in events if k == kind and window[0] <= t <= window[1]]
        if times:
            ax.plot(
                times,
                [0.88] * len(times),
                linestyle="none",
                marker=marker,
                markersize=5.0,
                color=_ARM_COLORS[arm],
                markeredgecolor="black",
                markeredgewidth=0.4,
                clip_on=False,
                zorder=6,
            )


def _stream_plan(drawn: Sequence[Stream]) -> list[Stream | None]:
    """The order of the streams' rails: the drawn arms, the possession rail (None), then the base if drawn."""
    plan: list[Stream | None] = [s for s in drawn if s != "base"]
    plan.append(None)
    plan += [s for s in drawn if s == "base"]
    return plan


def _stream_block(
    axes: Sequence[Axes],
    window: tuple[float, float],
    phases: Sequence[Phase],
    answers: Sequence[PhaseAnswer],
    raw: Mapping[Stream, Sequence[tuple[str, tuple[str, ...]]]],
    streams: Mapping[str, Sequence[StreamRow]],
    reference: Sequence[ReferenceAnnotation],
    levels: Sequence[str],
    fitter: _TextFitter,
    sep: float,
    *,
    lanes: Sequence[tuple[str, Sequence[HolderSpan]]] = (),
    legend: bool = True,
    drawn: Sequence[Stream] = _STREAM_ORDER,
) -> bool:
    """Draw the rails of :func:`plot_streams` for the time ``window`` (s); returns whether a repair mark shows.

    ``raw`` holds, per drawn stream, each phase's raw class and text (:func:`_raw_stream`, computed once);
    ``lanes`` the possession rail's lanes (:func:`_possession_lanes`), drawn under the arms' rails;
    ``drawn`` the streams the robot has, in :data:`_STREAM_ORDER` (:func:`_stream_plan`).
    """
    lo, hi = window

    def rail(
        ax: Axes,
        spans: Sequence[tuple[float, float]],
        y: tuple[float, float],
        colors: Sequence[str],
        texts: Sequence[Sequence[str]],
        text_y: float,
        *,
        text_color: bool = True,
        **bar_kw: Any,
    ) -> None:
        """Bars over ``spans`` (s) and the texts that fit them, clipped to the window (empty texts skipped)."""
        _bars(ax, [a for a, _ in spans], [b for _, b in spans], y, colors, **bar_kw)
        for (x0, x1), c, cands in zip(spans, colors, texts, strict=True):
            if cands and x1 > lo and x0 < hi:
                color = _text_color(c) if text_color else "black"
                fitter.add(ax, max(x0, lo), min(x1, hi), text_y, cands, color=color)

    rows = iter(axes)
    phase_spans = [(p.start_s, p.end_s) for p in phases]
    ax = next(rows)
    rail(
        ax,
        phase_spans,
        (0.1, 0.8),
        [LABEL_COLORS.get(p.label, _UNKNOWN_COLOR) for p in phases],
        [_summary_texts(a.summary, p.label) for p, a in zip(phases, answers, strict=True)],
        0.5,
        edgecolor="white",
    )
    _rail(ax, "phases")
    if not phases:
        _note_text(ax, "no phases")
    seen_labels = [lab for lab in LABELS if any(p.label == lab for p in phases)]
    if legend:
        _legend(ax, [_patch(LABEL_COLORS[lab], lab) for lab in seen_labels], ncol=2)

    repaired = False
    agg_axes: dict[str, Axes] = {}
    for stream in _stream_plan(drawn):
        if stream is None:
            for obj, spans in lanes:
                ax = next(rows)
                _bars(
                    ax,
                    [sp.start_s for sp in spans],
                    [sp.end_s for sp in spans],
                    (0.14, 0.72),
                    [HOLDER_COLORS[sp.holder] for sp in spans],
                    edgecolor="white",
                    linewidth=0.5,
                )
                _rail(ax, f"{obj}\nheld by")
            continue
        name = f"{stream} arm" if stream != "base" else "base"
        ax = next(rows)
        texts = [cands if kind != "idle" else () for kind, cands in raw[stream]]
        colors = [_class_color(kind) for kind, _ in raw[stream]]
        rail(ax, phase_spans, (0.12, 0.76), colors, texts, 0.5, edgecolor="white", linewidth=sep)
        _rail(ax, f"{name}\nraw per phase")

        ax = next(rows)
        if stream != "base":
            _stream_events(ax, phases, stream, window)
            agg_axes[stream] = ax
        srows = sorted(streams.get(stream, ()), key=lambda row: row.start_s)
        if not srows:
            _note(ax, f"{name}\naggregated", f"no {name} rows")
            continue
        rail(
            ax,
            [(r.start_s, r.end_s) for r in srows],
            (0.06, 0.7),
            [_class_color(r.kind) for r in srows],
            [_row_texts(r) for r in srows],
            0.41,
            edgecolor="black",
            linewidth=0.5,
        )
        marks = [m for m in ((r.start_s + r.end_s) / 2.0 for r in srows if _repairs(r)) if lo <= m <= hi]
        if marks:
            repaired = True
            ax.plot(
                marks,
                [0.88] * len(marks),
                linestyle="none",
                marker="D",
                markersize=3.5,
                color="black",
                clip_on=False,
                zorder=5,
            )
        _rail(ax, f"{name}\naggregated")
    _composition_marks(agg_axes, streams, window, [sp for _, spans in lanes for sp in spans if sp.holder == "both"])

    for level in levels:
        ax = next(rows)
        items = sorted((r for r in reference if r.level == level), key=lambda r: r.start_s)
        rail(
            ax,
            [(r.start_s, r.end_s) for r in items],
            (0.12, 0.76),
            [_REFERENCE_SHADES[i % 2] for i in range(len(items))],
            [_truncations(r.text) for r in items],
            0.5,
            text_color=False,
            edgecolor="white",
            linewidth=0.8,
        )
        _rail(ax, f"reference\n{level}")
    return repaired


def build_streams(
    phases: Sequence[Phase],
    answers: Sequence[PhaseAnswer],
    streams: Mapping[str, Sequence[StreamRow]],
    *,
    reference: Sequence[ReferenceAnnotation] = (),
    title: str | None = None,
    wrap_s: float = STREAM_WRAP_S,
    graph: PossessionGraph | None = None,
    absent: Collection[str] = (),
) -> Figure:
    """Phase-localised descriptions and within-stream aggregation (the paper's aggregation figure).

    Rails, on one time axis in seconds: the phases (label colour, short summary); then for the
    left arm, the right arm and the base, the raw per-phase answer (verb and object, or the nav
    target for the base), coloured by its canonical class, followed by the stream's aggregated
    rows (``kind: verb (object)``, outlined, a ◆ above rows a repair rule R1–R4 shaped); then
    the dataset's reference annotations, one rail per level. Classes have one colour throughout
    (:data:`CLASS_COLORS`). Text is written only where it fits its bar.

    With a possession graph, a possession rail sits under the arms' rails (before the base's): one
    lane per held object, named by its canonical name, its bars coloured by who holds it
    (:data:`HOLDER_COLORS`: the arm's colour, red for both). Composed arm rows are marked on the
    aggregated rails: a handover row outlined in bold, with an arrow from the giving arm's row to the
    receiving arm's; a bimanual row hatched, with a bracket joining the two arms' rows; the row text
    ends with ``gives``, ``receives`` or ``bimanual`` where it fits. Nothing held, no rail.

    A stream the robot does not have (``absent``: a one-armed SO-101 has no left arm and no base) gets no
    rails at all, nor possession spans, event markers, legend entries or rows in the title's count; its rows
    (which only say it is missing) are not drawn. A stream that is not absent but has no rows gets a note.

    Args:
        phases: the phases (:attr:`Segmentation.phases`).
        answers: one answer per phase, in phase order.
        streams: stream name (``left``, ``right``, ``base``) to its aggregated rows
            (:func:`~phaselabel.aggregate.aggregate_streams`); a missing or empty stream gets a note.
        reference: the dataset's own annotations, one rail per annotation level.
        title: figure title; default counts phases and rows.
        wrap_s: longest stretch of time on one line, seconds; a longer episode is drawn as several
            stacked blocks of equal length (all rails each), so a 10-minute episode stays legible.
        graph: the episode's possession graph (:attr:`phaselabel.pipeline.Labels.graph`): draws the
            possession rail; None or a graph with no holder spans draws none.
        absent: the streams the robot does not have (:attr:`phaselabel.pipeline.Labels.absent`).

    Returns:
        The laid-out figure (Agg canvas, bar texts fitted) that :func:`plot_streams` writes.

    Raises:
        ValueError: ``answers`` does not have one answer per phase.
        MissingExtraError: matplotlib is not installed.
    """
    if len(answers) != len(phases):
        raise ValueError(f"the streams figure needs one answer per phase: {len(phases)} phases, {len(answers)} answers")
    levels: list[str] = []
    for r in reference:
        if r.level not in levels:
            levels.append(r.level)
    # levels named after a stream in the streams' order, then the others as they come
    levels.sort(key=lambda lev: _STREAM_ORDER.index(lev) if lev in _STREAM_ORDER else len(_STREAM_ORDER))
    x0, x1 = _time_range(phases, streams, reference)
    duration = max(x1 - x0, 1e-9)
    n_blocks = max(1, math.ceil(duration / wrap_s - 1e-9))
    block_s = duration / n_blocks
    width = figure_width_in(duration) if n_blocks == 1 else _WRAPPED_WIDTH_IN
    # thin separators where phases are only a few pixels wide
    sep = 0.6 if width * DPI / block_s >= 8.0 else 0.25
    drawn = tuple(s for s in _STREAM_ORDER if s not in absent)
    lanes = _possession_lanes(graph, arms=[s for s in drawn if s != "base"])
    heights = [_RAIL_H]
    for stream in _stream_plan(drawn):  # the possession lanes after the arms' rails, before the base's
        heights += [_RAIL_H * 0.65] * len(lanes) if stream is None else [_RAIL_H * 0.8, _RAIL_H]
    heights += [_RAIL_H * 0.8] * len(levels)
    if title is None:
        n_rows = sum(len(streams.get(s, ())) for s in drawn)
        title = (
            f"Phase-localised descriptions and within-stream aggregation — {len(phases)} phases, "
            f"{n_rows} stream rows, {x1 - x0:.1f} s"
        )
    block_h = float(sum(heights)) + 0.55
    fig = blank_figure(width, block_h * n_blocks + 0.55)
    fig.suptitle(title, fontsize=_TITLE_FONT)
    subfigures: Any = fig.subfigures(n_blocks, 1) if n_blocks > 1 else None
    containers: list[Any] = [fig] if subfigures is None else list(subfigures)
    fitter = _TextFitter()
    raw = {stream: _raw_stream(phases, answers, stream) for stream in drawn}
    used = {kind for per_phase in raw.values() for kind, _ in per_phase}
    used |= {r.kind for stream in drawn for r in streams.get(stream, ())}
    repaired = False
    for i, container in enumerate(containers):
        window = (x0 + i * block_s, x0 + (i + 1) * block_s)
        axes = _rails(container, window[0], window[1], heights, width)
        repaired |= _stream_block(
            axes,
            window,
            phases,
            answers,
            raw,
            streams,
            reference,
            levels,
            fitter,
            sep,
            lanes=lanes,
            legend=i == 0,
            drawn=drawn,
        )

    handles: list[Artist] = [_patch(CLASS_COLORS[k], k, edgecolor="#999999", linewidth=0.4) for k in CLASS_COLORS]
    handles += [_patch(_UNKNOWN_COLOR, "other")] if used - set(CLASS_COLORS) else []
    handles.append(_patch("none", "aggregated row", edgecolor="black", linewidth=0.5))
    event_arms = [a for a in drawn if a != "base" and any(e.arm == a for p in phases for e in p.events)]
    handles += _event_handles(event_arms)
    if repaired:
        handles.append(_marker("black", "D", "repaired (R1–R4)"))
    holders = {sp.holder for _, spans in lanes for sp in spans}
    handles += [_patch(HOLDER_COLORS[h], _HOLDER_NAMES[h]) for h in ("left", "right", "both") if h in holders]
    arms = [s for s in drawn if s != "base"]
    compositions = {r.composition for stream in arms for r in streams.get(stream, ()) if _composed(r, arms)}
    if "handover" in compositions:
        handles.append(_patch("none", "handover", edgecolor=_HANDOVER_EDGE, linewidth=_HANDOVER_LW))
    if "bimanual" in compositions:
        handles.append(_patch("none", "bimanual", edgecolor=_BIMANUAL_EDGE, linewidth=0.0, hatch=_BIMANUAL_HATCH))
    _bottom_legend(fig, handles, ncol=min(len(handles), max(4, int(fig.get_figwidth() / _LEGEND_ENTRY_IN))))
    return _finish(fig, fitter)


def plot_streams(
    phases: Sequence[Phase],
    answers: Sequence[PhaseAnswer],
    streams: Mapping[str, Sequence[StreamRow]],
    path: str | Path,
    *,
    reference: Sequence[ReferenceAnnotation] = (),
    title: str | None = None,
    wrap_s: float = STREAM_WRAP_S,
    graph: PossessionGraph | None = None,
    absent: Collection[str] = (),
) -> Path:
    """Write :func:`build_streams` (same arguments) to the PNG file ``path`` (folders are created).

    Returns:
        The written path.

    Raises:
        ValueError: ``answers`` does not have one answer per phase.
        MissingExtraError: matplotlib is not installed.
    """
    fig = build_streams(
        phases, answers, streams, reference=reference, title=title, wrap_s=wrap_s, graph=graph, absent=absent
    )
    return save_figure(fig, path)
