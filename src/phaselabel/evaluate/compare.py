"""Agreement of written phases and stream rows with a reference (design §5, beyond the paper).

The reference of an episode is either the exact ground truth of a synthetic episode or the dataset's
own subtask annotations (:attr:`Episode.reference`). Reported per episode and over the run:

* phase boundaries (internal phase starts) against the reference boundaries: precision / recall / F1
  with one-to-one matching at each margin (default ±0.5 s and ±1.0 s) and the Hausdorff distance, s;
* per stream (``base``, ``left``, ``right``) the same for the row boundaries;
* with ground truth: per-stream activity IoU of the phases (frames whose phase has the arm, or the
  base, moving) against the exact activity, and of the rows (frames of a non-idle row) against the
  non-idle ground-truth label rows; and the time-weighted class accuracy of the rows per stream
  (:func:`class_accuracy`).

Ground-truth phase boundaries are those the benchmark uses (the shaped phases of the exact activity,
:func:`phaselabel.evaluate.truth.truth_phases`), and predicted phase times come from the episode's
timestamps at the phases' start frames, so that totals over ``synthetic:suite`` equal the phaselabel
numbers of ``bench/segmentation.py``. Totals add the matching counts of all episodes (micro average);
Hausdorff distances, IoU and accuracy are means over episodes (infinite distances are counted apart).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from phaselabel._shared.atomic import atomic_write_json, atomic_write_text
from phaselabel._shared.runs import mask_from_runs
from phaselabel.errors import ConfigError, PhaselabelError
from phaselabel.evaluate.boundaries import BoundaryScore, activity_iou, boundary_score, hausdorff_s
from phaselabel.export.phases import PhasesFile, read_phases
from phaselabel.export.streams import StreamsFile, read_streams
from phaselabel.export.tables import format_table

if TYPE_CHECKING:
    from phaselabel.datasets.base import EpisodeSource

__all__ = [
    "BASE_KIND_TO_TRUTH",
    "STREAMS",
    "CompareConfig",
    "CompareReport",
    "EpisodeComparison",
    "Reference",
    "class_accuracy",
    "compare_episode",
    "compare_labels",
    "frame_labels",
    "reference_from_annotations",
    "reference_from_truth",
    "reference_from_truth_json",
    "write_compare",
]

STREAMS: tuple[str, ...] = ("base", "left", "right")
#: Base row kinds as the synthetic ground truth names them (it has ``NAV`` and ``idle``).
BASE_KIND_TO_TRUTH: dict[str, str] = {"navigate": "NAV", "turn": "NAV", "idle": "idle"}


_ARM_STATES = {"left": ("LEFT", "BOTH"), "right": ("RIGHT", "BOTH")}


@dataclass(frozen=True, kw_only=True)
class CompareConfig:
    """Settings of :func:`compare_labels`.

    Attributes:
        margins_s: boundary matching margins, seconds (each > 0).
        reference_level: which annotation layer of a dataset is the reference (``subtask``); when an
            episode has none of that level, all its annotations are used.
    """

    margins_s: tuple[float, ...] = (0.5, 1.0)
    reference_level: str = "subtask"

    def __post_init__(self) -> None:
        if not self.margins_s or any(not (m > 0 and math.isfinite(m)) for m in self.margins_s):
            raise ConfigError(f"margins_s must be positive seconds, got {self.margins_s!r}")


# ---------------------------------------------------------------------------------------------- labels per frame
def _field(item: Any, name: str) -> Any:
    return item[name] if isinstance(item, Mapping) else getattr(item, name)


def _primitive_base(labels: Sequence[Any]) -> bool:
    """Whether base truth rows use the generator's ``NAV`` label (rather than navigate/turn)."""
    return any(_field(iv, "label") == "NAV" for iv in labels)


def _pairs(runs: Any, dtype: type[np.generic]) -> NDArray[Any]:
    """``[[start, end], ...]`` as a (k, 2) array."""
    a = np.asarray(runs, dtype=dtype)
    if a.size == 0:
        return a.reshape(0, 2)
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"expected [start, end] pairs, got {runs!r}")
    return a


def _runs_mask(runs: NDArray[Any], n: int) -> NDArray[np.bool_]:
    """(n,) mask ``True`` on every ``[start, end)`` frame range of the (k, 2) ``runs``, clipped to the n frames."""
    starts = np.clip(runs[:, 0].astype(np.intp), 0, n)
    return mask_from_runs(starts, np.clip(runs[:, 1].astype(np.intp), starts, n), n)


def _covered(labels: NDArray[np.object_]) -> NDArray[np.bool_]:
    """Frames with a label (:func:`frame_labels` gives ``None`` where no interval holds the frame)."""
    return np.asarray(labels != None, dtype=bool)  # noqa: E711 (elementwise on the array)


def _active(labels: NDArray[np.object_]) -> NDArray[np.bool_]:
    """Frames whose label is neither ``None`` (no interval) nor ``idle``."""
    not_idle: NDArray[np.bool_] = np.asarray(labels != "idle", dtype=bool)
    return _covered(labels) & not_idle


def frame_labels(
    intervals: Sequence[Any], timestamps: NDArray[np.float64] | Sequence[float], *, key: str = "label"
) -> NDArray[np.object_]:
    """The label of every frame: the ``key`` field of the interval ``[start_s, end_s)`` holding the frame time.

    Args:
        intervals: objects or mappings with ``start_s``, ``end_s`` (seconds) and ``key``; later ones win
            where they overlap.
        timestamps: (T,) frame times, seconds.
        key: the label field (``label`` for ground truth, ``kind`` for stream rows).

    Returns:
        (T,) object array of labels, ``None`` where no interval holds the frame.
    """
    ts = np.asarray(timestamps, dtype=np.float64)
    out = np.full(ts.shape, None, dtype=object)
    for iv in intervals:
        inside = (ts >= float(_field(iv, "start_s"))) & (ts < float(_field(iv, "end_s")))
        out[inside] = _field(iv, key)
    return out


def class_accuracy(
    rows: Sequence[Any],
    truth: Sequence[Any],
    timestamps: NDArray[np.float64] | Sequence[float],
    *,
    row_key: str = "kind",
    truth_key: str = "label",
    mapping: Mapping[str, str] | None = None,
) -> float | None:
    """Time-weighted class accuracy: the share of frames whose row class equals the true class.

    Every frame weighs its frame period, so with a constant frame rate this is the fraction of frames.
    Frames no true interval covers are not scored; a scored frame no row covers counts as wrong.

    Args:
        rows: predicted intervals with ``start_s``, ``end_s`` (seconds) and ``row_key`` (e.g. stream rows).
        truth: true intervals with ``start_s``, ``end_s`` (seconds) and ``truth_key``.
        timestamps: (T,) frame times, seconds.
        row_key: the class field of ``rows``.
        truth_key: the class field of ``truth``.
        mapping: renames predicted classes before comparing (e.g. :data:`BASE_KIND_TO_TRUTH`); classes
            it does not name stay as they are.

    Returns:
        The accuracy in [0, 1], or None when no frame is scored.
    """
    ts = np.asarray(timestamps, dtype=np.float64)
    pred = frame_labels(rows, ts, key=row_key)
    if mapping:
        renamed = pred.copy()
        for old, new in mapping.items():
            renamed[pred == old] = new
        pred = renamed
    true = frame_labels(truth, ts, key=truth_key)
    scored = _covered(true)
    if not scored.any():
        return None
    if ts.size > 1:
        weight = np.diff(ts, append=ts[-1] + (ts[-1] - ts[-2]))
    else:
        weight = np.ones_like(ts)
    hit = np.asarray(pred == true, dtype=bool) & scored
    return float(weight[hit].sum() / weight[scored].sum())


# ---------------------------------------------------------------------------------------------- references
@dataclass(frozen=True, kw_only=True)
class Reference:
    """What one episode is compared with.

    Attributes:
        kind: ``truth`` (synthetic ground truth) or ``annotations`` (the dataset's own).
        boundaries_s: reference phase boundaries, seconds.
        stream_boundaries_s: per stream, the reference row boundaries, seconds (annotations: the same
            boundaries for every stream).
        timestamps: (T,) frame times, seconds, or None (then the phases' own times are used).
        activity: per stream, (T,) exact activity (truth only).
        labels: per stream, true label rows (``start_s``, ``end_s``, ``label``) (truth only).
    """

    kind: str
    boundaries_s: tuple[float, ...]
    stream_boundaries_s: Mapping[str, tuple[float, ...]]
    timestamps: NDArray[np.float64] | None = None
    activity: Mapping[str, NDArray[np.bool_]] | None = None
    labels: Mapping[str, Sequence[Any]] | None = None


def _starts_boundaries(starts_s: Sequence[float]) -> tuple[float, ...]:
    return tuple(float(s) for s in sorted(starts_s)[1:])


def reference_from_truth(truth: Any, episode: Any) -> Reference:
    """The reference of a synthetic episode from its :class:`~phaselabel.datasets.synthetic.GroundTruth`.

    Args:
        truth: the episode's ground truth.
        episode: the :class:`~phaselabel.episode.Episode` (its timestamps define frame times, s).
    """
    from phaselabel.evaluate.truth import truth_masks, truth_phases, truth_stream_labels

    phases = truth_phases(truth, episode)
    masks = truth_masks(truth, episode.timestamps)
    labels = truth_stream_labels(truth)
    return Reference(
        kind="truth",
        boundaries_s=_starts_boundaries([episode.frame_time(p.start) for p in phases]),
        stream_boundaries_s={s: _starts_boundaries([iv.start_s for iv in labels[s]]) for s in STREAMS},
        timestamps=np.asarray(episode.timestamps, dtype=np.float64),
        activity={s: masks[s] for s in STREAMS},
        labels={s: tuple(labels[s]) for s in STREAMS},
    )


def reference_from_truth_json(path: str | os.PathLike[str], *, n_frames: int, fps: float) -> Reference:
    """The reference stored in a ``truth.json`` that ``segment`` writes beside a synthetic episode's phases.

    Frame times are taken as ``frame / fps`` (synthetic episodes start at 0 s).

    Args:
        path: the ``truth.json``.
        n_frames: frames of the episode (from its ``phases.json``).
        fps: its frame rate, Hz.

    Raises:
        PhaselabelError: the file cannot be read or misses ``phases``, ``activity`` or ``labels``.
    """
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
        ts = np.arange(n_frames, dtype=np.float64) / fps
        activity = {}
        for s in STREAMS:
            # frames with start <= t < end, by the sorted frame times
            activity[s] = _runs_mask(np.searchsorted(ts, _pairs(doc["activity"][s], np.float64)), n_frames)
        from phaselabel.datasets.synthetic import LabelInterval
        from phaselabel.evaluate.truth import stream_label_rows

        primitive = {
            s: [
                LabelInterval(
                    start_s=float(iv["start_s"]),
                    end_s=float(iv["end_s"]),
                    label=str(iv["label"]),
                    target=iv.get("target"),
                )
                for iv in doc["labels"][s]
            ]
            for s in STREAMS
        }
        labels = {s: [dataclasses.asdict(iv) for iv in rows] for s, rows in stream_label_rows(primitive).items()}
        return Reference(
            kind="truth",
            boundaries_s=_starts_boundaries([float(ph["start_s"]) for ph in doc["phases"]]),
            stream_boundaries_s={s: _starts_boundaries([float(iv["start_s"]) for iv in labels[s]]) for s in STREAMS},
            timestamps=ts,
            activity=activity,
            labels=labels,
        )
    except (OSError, json.JSONDecodeError) as exc:
        raise PhaselabelError(f"{p}: cannot read truth.json: {exc}") from exc
    except (KeyError, TypeError, ValueError) as exc:
        raise PhaselabelError(f"{p}: truth.json misses or has a malformed field: {exc!r}") from exc


def reference_from_annotations(
    annotations: Sequence[Any], *, duration_s: float, level: str = "subtask", timestamps: Any = None
) -> Reference:
    """The reference of a dataset episode from its own annotations (:class:`ReferenceAnnotation` or mappings).

    Boundaries are every annotation start and end strictly inside the episode (more than half a frame
    from its start and its end, seconds), each once.

    Args:
        annotations: intervals with ``start_s``, ``end_s`` (seconds) and ``level``.
        duration_s: the episode's duration, seconds.
        level: the layer used; all annotations when the episode has none of that layer.
        timestamps: (T,) frame times, seconds, if known.
    """
    chosen = [a for a in annotations if _field(a, "level") == level] or list(annotations)
    ts = None if timestamps is None else np.asarray(timestamps, dtype=np.float64)
    eps = 0.5 * float(np.median(np.diff(ts))) if ts is not None and ts.size > 1 else 1e-6
    t0 = float(ts[0]) if ts is not None and ts.size else 0.0
    edges = sorted({round(float(_field(a, k)), 9) for a in chosen for k in ("start_s", "end_s")})
    inner = tuple(e for e in edges if t0 + eps < e < t0 + duration_s - eps)
    return Reference(
        kind="annotations", boundaries_s=inner, stream_boundaries_s={s: inner for s in STREAMS}, timestamps=ts
    )


# ---------------------------------------------------------------------------------------------- comparing
@dataclass(frozen=True, kw_only=True)
class EpisodeComparison:
    """One episode's agreement with its reference.

    Attributes:
        episode_index: the episode.
        reference: ``truth`` or ``annotations``.
        phases: per margin (s), the phase-boundary score.
        phases_hausdorff_s: Hausdorff distance of the phase boundaries, seconds (inf: one side empty).
        rows: per stream, per margin (s), the row-boundary score (empty without ``streams.json``).
        rows_hausdorff_s: per stream, the Hausdorff distance of its row boundaries, seconds.
        phase_iou: per stream, IoU of phase activity and exact activity (truth only).
        row_iou: per stream, IoU of non-idle rows and non-idle true labels (truth only).
        accuracy: per stream, time-weighted class accuracy of the rows (truth only).
    """

    episode_index: int
    reference: str
    phases: Mapping[float, BoundaryScore]
    phases_hausdorff_s: float
    rows: Mapping[str, Mapping[float, BoundaryScore]] = field(default_factory=dict)
    rows_hausdorff_s: Mapping[str, float] = field(default_factory=dict)
    phase_iou: Mapping[str, float] = field(default_factory=dict)
    row_iou: Mapping[str, float] = field(default_factory=dict)
    accuracy: Mapping[str, float | None] = field(default_factory=dict)


def _phase_masks(phases: PhasesFile, n_frames: int) -> dict[str, NDArray[np.bool_]]:
    """Per stream, the segmenter's own activity (``activity`` runs of ``phases.json``) where written,
    else activity read off the phases (an arm is active in the phases whose arm state names it)."""
    out = {s: np.zeros(n_frames, dtype=bool) for s in STREAMS}
    runs = (phases.model_extra or {}).get("activity")
    if isinstance(runs, dict) and all(s in runs for s in ("left", "right")):
        for s in STREAMS:
            out[s] = _runs_mask(_pairs(runs.get(s, []), np.intp), n_frames)
        return out
    for p in phases.phases:
        extra = p.model_extra or {}
        arm_state = str(extra.get("arm_state", p.label if p.label in ("LEFT", "RIGHT", "BOTH") else "STABLE"))
        base_moves = extra.get("base_label") == "NAV" if "base_label" in extra else p.label == "NAV"
        sl = slice(p.start_frame, min(p.end_frame, n_frames))
        out["base"][sl] = base_moves
        for arm in ("left", "right"):
            out[arm][sl] = arm_state in _ARM_STATES[arm]
    return out


def compare_episode(
    phases: PhasesFile,
    streams: StreamsFile | None,
    reference: Reference,
    *,
    config: CompareConfig | None = None,
) -> EpisodeComparison:
    """Compare one episode's phases (and rows) with its reference.

    Args:
        phases: the episode's ``phases.json``.
        streams: its ``streams.json``, or None (phases only).
        reference: the reference (:func:`reference_from_truth`, :func:`reference_from_annotations`, ...).
        config: margins (default :class:`CompareConfig`).

    Returns:
        The scores; see :class:`EpisodeComparison`.
    """
    cfg = config or CompareConfig()
    ts = reference.timestamps

    def time_of(frame: int, fallback: float) -> float:
        if ts is None or ts.size == 0:
            return fallback
        return float(ts[frame]) if frame < ts.size else float(ts[-1] + 1.0 / phases.fps)

    pred = _starts_boundaries([time_of(p.start_frame, p.start_s) for p in phases.phases])
    true = reference.boundaries_s
    result: dict[str, Any] = {
        "episode_index": phases.episode_index,
        "reference": reference.kind,
        "phases": {m: boundary_score(pred, true, m) for m in cfg.margins_s},
        "phases_hausdorff_s": hausdorff_s(pred, true),
    }
    if reference.activity is not None:
        masks = _phase_masks(phases, phases.n_frames)
        result["phase_iou"] = {s: activity_iou(masks[s], reference.activity[s][: phases.n_frames]) for s in STREAMS}
    if streams is not None:
        rows: dict[str, dict[float, BoundaryScore]] = {}
        dists: dict[str, float] = {}
        for s in STREAMS:
            got = _starts_boundaries([time_of(r.start_frame, r.start_s) for r in streams.streams[s]])
            ref = reference.stream_boundaries_s[s]
            rows[s] = {m: boundary_score(got, ref, m) for m in cfg.margins_s}
            dists[s] = hausdorff_s(got, ref)
        result["rows"], result["rows_hausdorff_s"] = rows, dists
        if reference.labels is not None and ts is not None:
            iou: dict[str, float] = {}
            acc: dict[str, float | None] = {}
            for s in STREAMS:
                mapping = BASE_KIND_TO_TRUTH if s == "base" and _primitive_base(reference.labels[s]) else None
                pred_on = _active(frame_labels(streams.streams[s], ts, key="kind"))
                true_on = _active(frame_labels(reference.labels[s], ts, key="label"))
                iou[s] = activity_iou(pred_on, true_on)
                acc[s] = class_accuracy(streams.streams[s], reference.labels[s], ts, mapping=mapping)
            result["row_iou"], result["accuracy"] = iou, acc
    return EpisodeComparison(**result)


def _mean(values: Sequence[float | None]) -> float | None:
    xs = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(xs)) if xs else None


@dataclass(frozen=True, kw_only=True)
class CompareReport:
    """Per-episode comparisons and their totals.

    Attributes:
        labels_dir: the compared folder.
        reference: what it was compared with (a dataset spec or a file).
        episodes: one comparison per episode, by index.
        margins_s: the margins, seconds.
    """

    labels_dir: str
    reference: str
    episodes: tuple[EpisodeComparison, ...]
    margins_s: tuple[float, ...]

    def phase_total(self, margin_s: float) -> BoundaryScore:
        """Phase-boundary counts of every episode added together at ``margin_s`` seconds."""
        return sum((e.phases[margin_s] for e in self.episodes), BoundaryScore(margin_s, 0, 0, 0))

    def row_total(self, stream: str, margin_s: float) -> BoundaryScore | None:
        """Row-boundary counts of ``stream`` added over the episodes that have rows (None if none has)."""
        scores = [e.rows[stream][margin_s] for e in self.episodes if stream in e.rows]
        return sum(scores, BoundaryScore(margin_s, 0, 0, 0)) if scores else None

    def summary(self) -> dict[str, Any]:
        """Totals: micro-averaged boundary scores, mean Hausdorff distances, IoU and accuracy."""

        def score(b: BoundaryScore | None) -> dict[str, Any] | None:
            if b is None:
                return None
            return {
                "precision": b.precision,
                "recall": b.recall,
                "f1": b.f1,
                "matched": b.matched,
                "n_pred": b.n_pred,
                "n_true": b.n_true,
            }

        eps = self.episodes
        return {
            "episodes": len(eps),
            "phases": {str(m): score(self.phase_total(m)) for m in self.margins_s},
            "phases_hausdorff_s": _mean([e.phases_hausdorff_s for e in eps]),
            "phases_hausdorff_infinite": sum(1 for e in eps if math.isinf(e.phases_hausdorff_s)),
            "rows": {s: {str(m): score(self.row_total(s, m)) for m in self.margins_s} for s in STREAMS},
            "rows_hausdorff_s": {s: _mean([e.rows_hausdorff_s.get(s) for e in eps]) for s in STREAMS},
            "phase_iou": {s: _mean([e.phase_iou.get(s) for e in eps]) for s in STREAMS},
            "row_iou": {s: _mean([e.row_iou.get(s) for e in eps]) for s in STREAMS},
            "accuracy": {s: _mean([e.accuracy.get(s) for e in eps]) for s in STREAMS},
        }

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready document: the summary and every episode."""

        def finite(x: float | None) -> float | None:
            return None if x is None or not math.isfinite(x) else x

        return {
            "schema_version": 1,
            "labels_dir": self.labels_dir,
            "reference": self.reference,
            "margins_s": list(self.margins_s),
            "summary": self.summary(),
            "episodes": [
                {
                    "episode_index": e.episode_index,
                    "reference": e.reference,
                    "phases": {str(m): vars_score(b) for m, b in e.phases.items()},
                    "phases_hausdorff_s": finite(e.phases_hausdorff_s),
                    "rows": {s: {str(m): vars_score(b) for m, b in r.items()} for s, r in e.rows.items()},
                    "rows_hausdorff_s": {s: finite(v) for s, v in e.rows_hausdorff_s.items()},
                    "phase_iou": dict(e.phase_iou),
                    "row_iou": dict(e.row_iou),
                    "accuracy": dict(e.accuracy),
                }
                for e in self.episodes
            ],
        }

    def csv_text(self) -> str:
        """One CSV line per episode and item (``phases`` or a stream): P/R/F1 per margin, Hausdorff, IoU, accuracy."""
        buf = io.StringIO()
        cols = ["episode_index", "item"]
        for m in self.margins_s:
            cols += [f"precision_{m:g}s", f"recall_{m:g}s", f"f1_{m:g}s"]
        cols += ["hausdorff_s", "phase_iou", "row_iou", "accuracy"]
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(cols)
        for e in self.episodes:
            items: list[tuple[str, Mapping[float, BoundaryScore], float]] = [("phases", e.phases, e.phases_hausdorff_s)]
            items += [(s, e.rows[s], e.rows_hausdorff_s[s]) for s in STREAMS if s in e.rows]
            for name, scores, dist in items:
                line: list[Any] = [e.episode_index, name]
                for m in self.margins_s:
                    b = scores[m]
                    line += [round(b.precision, 6), round(b.recall, 6), round(b.f1, 6)]
                line.append(round(dist, 6) if math.isfinite(dist) else "inf")
                for table in (e.phase_iou, e.row_iou, e.accuracy):
                    v = table.get(name)
                    line.append("" if v is None else round(v, 6))
                writer.writerow(line)
        return buf.getvalue()

    def format(self) -> str:
        """The printed table of the totals."""
        s = self.summary()
        header = ["item", *(f"P/R/F1 ±{m:g} s" for m in self.margins_s), "Hausdorff (s)", "IoU", "accuracy"]

        def prf(d: Mapping[str, Any] | None) -> str:
            return "-" if d is None else f"{d['precision']:.3f}/{d['recall']:.3f}/{d['f1']:.3f}"

        def num(x: float | None, fmt: str = ".3f") -> str:
            return "-" if x is None else format(x, fmt)

        rows = [
            [
                "phases",
                *(prf(s["phases"][str(m)]) for m in self.margins_s),
                num(s["phases_hausdorff_s"], ".2f"),
                " ".join(f"{k}={v:.3f}" for k, v in s["phase_iou"].items() if v is not None) or "-",
                "-",
            ]
        ]
        for stream in STREAMS:
            rows.append(
                [
                    f"rows: {stream}",
                    *(prf(s["rows"][stream][str(m)]) for m in self.margins_s),
                    num(s["rows_hausdorff_s"][stream], ".2f"),
                    num(s["row_iou"][stream]),
                    num(s["accuracy"][stream]),
                ]
            )
        title = f"{len(self.episodes)} episode(s) of {self.labels_dir} against {self.reference}"
        return title + "\n" + format_table(header, rows)


def vars_score(b: BoundaryScore) -> dict[str, Any]:
    """JSON-ready counts and rates of one boundary score."""
    return {
        "matched": b.matched,
        "n_pred": b.n_pred,
        "n_true": b.n_true,
        "precision": b.precision,
        "recall": b.recall,
        "f1": b.f1,
    }


def _episode_folders(labels_dir: Path) -> dict[int, Path]:
    folders = {}
    for d in sorted(labels_dir.glob("episode_*")):
        if (d / "phases.json").is_file():
            try:
                folders[int(d.name.removeprefix("episode_"))] = d
            except ValueError:
                continue
    return folders


def _source_reference(
    source: EpisodeSource, index: int, phases: PhasesFile, *, folder: Path, reference: str, level: str
) -> Reference:
    """The reference of episode ``index`` of an opened source: its ground truth, else its annotations.

    Raises:
        PhaselabelError: the episode's frame count differs from ``phases.json``'s.
    """
    episode = source.load(index)
    try:
        if episode.n_frames != phases.n_frames:
            raise PhaselabelError(
                f"{folder / 'phases.json'}: n_frames {phases.n_frames} but episode {index} of "
                f"{reference!r} has {episode.n_frames} frames (a different dataset?)"
            )
        truth = source.truth(index)
        if truth is not None:
            return reference_from_truth(truth, episode)
        return reference_from_annotations(
            episode.reference, duration_s=episode.duration_s, level=level, timestamps=episode.timestamps
        )
    finally:
        episode.close()


def compare_labels(
    labels_dir: str | os.PathLike[str],
    reference: str,
    *,
    profile: str | None = None,
    mapping: str | os.PathLike[str] | None = None,
    indices: Sequence[int] | None = None,
    config: CompareConfig | None = None,
) -> CompareReport:
    """Compare every episode folder of ``labels_dir`` with a reference.

    Args:
        labels_dir: output of ``segment`` or ``label`` (``episode_XXXXXX/phases.json`` and, when present,
            ``streams.json``).
        reference: a dataset spec :func:`~phaselabel.datasets.source.open_source` opens (synthetic
            sources give ground truth, dataset folders their own annotations), or a ``truth.json`` file
            (one episode; its ``episode_index`` picks the folder), or ``truth`` to use every folder's own
            ``truth.json``.
        profile: field mapping profile for dataset folders.
        mapping: field mapping file for dataset folders.
        indices: only these episodes (default: every folder).
        config: margins and reference layer.

    Raises:
        PhaselabelError: no episode folder, an episode the reference lacks, or an unreadable file.
    """
    cfg = config or CompareConfig()
    root = Path(labels_dir)
    folders = _episode_folders(root)
    if indices is not None:
        wanted = set(indices)
        folders = {i: d for i, d in folders.items() if i in wanted}
    ref_path = Path(reference)
    truth_doc_index: int | None = None
    if ref_path.is_file():
        try:
            truth_doc_index = int(json.loads(ref_path.read_text(encoding="utf-8"))["episode_index"])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise PhaselabelError(f"{ref_path}: not a truth.json with an episode_index: {exc!r}") from exc
        folders = {i: d for i, d in folders.items() if i == truth_doc_index}
    if not folders:
        raise PhaselabelError(f"{root}: no episode_XXXXXX/phases.json to compare (run `phaselabel segment` first)")
    source = None
    if truth_doc_index is None and reference != "truth":
        from phaselabel.datasets.source import open_source

        source = open_source(reference, profile=profile, mapping=None if mapping is None else Path(mapping))
    available = None if source is None else set(source.indices())
    episodes = []
    for index, folder in sorted(folders.items()):
        phases = read_phases(folder / "phases.json")
        streams = read_streams(folder / "streams.json") if (folder / "streams.json").is_file() else None
        if source is None:
            path = ref_path if truth_doc_index is not None else folder / "truth.json"
            if not path.is_file():
                raise PhaselabelError(f"{path}: no truth.json for episode {index} (only synthetic runs write one)")
            ref = reference_from_truth_json(path, n_frames=phases.n_frames, fps=phases.fps)
        else:
            if available is not None and index not in available:
                raise PhaselabelError(f"{folder}: the reference {reference!r} has no episode {index}")
            ref = _source_reference(
                source, index, phases, folder=folder, reference=reference, level=cfg.reference_level
            )
        episodes.append(compare_episode(phases, streams, ref, config=cfg))
    return CompareReport(
        labels_dir=str(root), reference=reference, episodes=tuple(episodes), margins_s=tuple(cfg.margins_s)
    )


def write_compare(report: CompareReport, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write ``compare.json``, ``compare.csv`` and ``compare.txt`` into ``out_dir``; returns the paths."""
    out = Path(out_dir)
    return [
        atomic_write_json(out / "compare.json", report.to_dict()),
        atomic_write_text(out / "compare.csv", report.csv_text()),
        atomic_write_text(out / "compare.txt", report.format() + "\n"),
    ]
