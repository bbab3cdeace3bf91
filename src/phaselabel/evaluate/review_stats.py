"""Statistics of a review database (design §5, paper §V-B): fair rates, consensus, reviewer profiles, tasks.

Definitions (one place, used by every table):

* An answer is *retained* when it is ``fair``, ``not_fair`` or ``cannot_judge`` (``not_applicable`` is the
  app's mark for a hidden question and is ignored) and its question is not *excluded* for its clip: a
  semantic question (``left``, ``right``, ``base``) is excluded where the clip's stream is wholly idle, the
  ``time`` question only where all three streams are.
* Counts ``F``/``N``/``C`` are retained Fair / Not fair / Cannot judge answers. The judgeable fair rate is
  ``F / (F + N)``; the cannot-judge rate is ``C / (F + N + C)``. Rates are fractions in [0, 1] (``None``
  where the denominator is 0).
* Question sets: the four questions, ``arms`` (left and right pooled) and ``semantics`` (left, right and
  base pooled: the paper's "active semantics").
* Episode groups are ``clips.episode_index``; ``all`` pools every clip.
* A consensus item is one retained (clip, question) with at least one retained answer; the arm items are
  (clip, left) and (clip, right) together. It is ``all_fair`` when every answer is Fair, ``all_not_fair``
  when every answer is Not fair, ``split`` otherwise (a Cannot judge answer breaks unanimity).
* Profile groups are equal-reviewer means: each reviewer's own pooled fair rate, averaged over the
  reviewers of the group (reviewers without a judgeable answer are left out of the mean).
* Task rates are equal-episode means: per task, each (dataset, episode_index) unit's pooled fair rate,
  averaged over the task's units.
* Confidence intervals: percentile bootstrap over clips (the items reviewers saw), resampled with
  replacement inside the group the rate is computed on, with a seeded numpy generator.

Corrections (where the database has a corrections log and the labels folder can be read):

* A *reviewed row* is one (reviewer, original row) pair: an original row of the labels overlapping a clip
  the reviewer saw (answered, or corrected something in). It is *corrected* when the reviewer's corrected
  rows (the log replayed, :mod:`phaselabel.review.corrections`) have no row with its frames, kind, verb and
  object, or that row is marked ``wrong``.
* The correction rate of a group is corrected / reviewed rows; groups are the row's class (its original
  ``kind``) and its confidence band (:attr:`CorrectionConfig.band_edges`; rows without a confidence are
  ``unknown``). Intervals: percentile bootstrap over the reviewed rows of the group.
* Whether confidence predicts corrections: the AUC of ``1 - confidence`` as a score for "corrected" over
  the reviewed rows with a confidence (0.5: no better than chance; 1: every corrected row is less
  confident than every uncorrected one), ties counted half.
* Boundary shifts: per reviewer, episode and stream, the original row boundaries (row starts but the
  first) inside the clips the reviewer saw against the corrected ones there: equal frames are unchanged;
  the rest are paired nearest first within :attr:`CorrectionConfig.max_shift_s` (a moved boundary, its
  signed shift ``corrected - original`` in seconds); unpaired original ones were removed (merges),
  unpaired corrected ones added (splits).
"""

from __future__ import annotations

import csv
import io
import itertools
import logging
import math
import os
import sqlite3
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from phaselabel._shared.atomic import atomic_write_json, atomic_write_text
from phaselabel.errors import ConfigError, PhaselabelError
from phaselabel.export.tables import format_table
from phaselabel.plots import blank_figure, save_figure
from phaselabel.review.corrections import CorrectionEntry, is_changed, replay
from phaselabel.review.schema import QUESTIONS, connect
from phaselabel.review.study import read_episode_rows, row_confidence

__all__ = [
    "CONSENSUS_COMPONENTS",
    "QUESTION_NAMES",
    "QUESTION_SETS",
    "BootstrapConfig",
    "ConsensusRow",
    "CorrectionConfig",
    "CorrectionData",
    "CorrectionRateRow",
    "CorrectionStats",
    "ProfileRow",
    "QuestionRow",
    "ReviewClip",
    "ReviewData",
    "ReviewStats",
    "ReviewedRow",
    "Reviewer",
    "TaskRow",
    "correction_stats",
    "is_excluded",
    "load_corrections",
    "load_review",
    "review_stats",
    "write_correction_figure",
    "write_review_figures",
    "write_review_stats",
]

log = logging.getLogger(__name__)

#: Question sets reported: each question alone, the two arms pooled, and every semantic question pooled.
QUESTION_SETS: dict[str, tuple[str, ...]] = {
    "base": ("base",),
    "left": ("left",),
    "right": ("right",),
    "time": ("time",),
    "arms": ("left", "right"),
    "semantics": ("left", "right", "base"),
}
#: Readable names of the question sets, as the paper's tables name them.
QUESTION_NAMES: dict[str, str] = {
    "base": "Robot body",
    "left": "Left arm",
    "right": "Right arm",
    "time": "Time divisions",
    "arms": "Arm labels",
    "semantics": "Active semantics",
}
#: Consensus components: the time question, the body question and both arm questions combined.
CONSENSUS_COMPONENTS: dict[str, tuple[str, ...]] = {"time": ("time",), "base": ("base",), "arms": ("left", "right")}
_RETAINED = ("fair", "not_fair", "cannot_judge")
#: Kinds counted per answer, in the order of the first axis of :attr:`_Counts.table`.
_KINDS = (*_RETAINED, "excluded")
_YES_LEVELS = ("some", "regular")
_ARM_ORDER = ("approach", "grasp", "hold", "release", "retract", "contact", "tool-use", "idle")
_BASE_ORDER = ("navigate", "turn")


@dataclass(frozen=True, kw_only=True)
class BootstrapConfig:
    """Settings of the percentile-bootstrap confidence intervals.

    Attributes:
        n_boot: bootstrap resamples (0 switches the intervals off).
        confidence: central coverage of each interval, a fraction in (0, 1) (0.95: the 2.5th to 97.5th
            percentile).
        seed: seed of the numpy generator; the same seed gives the same intervals.
    """

    n_boot: int = 2000
    confidence: float = 0.95
    seed: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.n_boot, bool) or not isinstance(self.n_boot, int) or self.n_boot < 0:
            raise ConfigError(f"n_boot must be an integer >= 0, got {self.n_boot!r}")
        if not 0.0 < float(self.confidence) < 1.0:
            raise ConfigError(f"confidence must lie in (0, 1), got {self.confidence!r}")


@dataclass(frozen=True, kw_only=True)
class CorrectionConfig:
    """How corrections are grouped and boundary shifts paired (definitions: module docstring).

    Attributes:
        band_edges: inner edges of the confidence bands, increasing fractions in (0, 1): ``(0.25, 0.5,
            0.75)`` gives ``[0, 0.25)``, ``[0.25, 0.5)``, ``[0.5, 0.75)``, ``[0.75, 1]``.
        max_shift_s: a corrected boundary at most this far from an original one is that boundary moved,
            seconds (farther: one removed and one added).
        shift_bin_s: width of the boundary-shift histogram bins, seconds.
    """

    band_edges: tuple[float, ...] = (0.25, 0.5, 0.75)
    max_shift_s: float = 2.0
    shift_bin_s: float = 0.25

    def __post_init__(self) -> None:
        edges = tuple(self.band_edges)
        if any(not 0.0 < e < 1.0 for e in edges) or list(edges) != sorted(set(edges)):
            raise ConfigError(f"CorrectionConfig.band_edges must be increasing fractions in (0, 1), got {edges!r}")
        for name in ("max_shift_s", "shift_bin_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"CorrectionConfig.{name} must be a positive number of seconds, got {value!r}")

    def band(self, confidence: float | None) -> str:
        """The band label of a confidence (``unknown`` for None), e.g. ``[0.25, 0.50)``."""
        if confidence is None:
            return "unknown"
        bounds = (0.0, *self.band_edges, 1.0)
        for lo, hi in itertools.pairwise(bounds):
            if confidence < hi or hi == 1.0:
                return f"[{lo:.2f}, {hi:.2f}{']' if hi == 1.0 else ')'}"
        raise AssertionError("unreachable")

    def bands(self) -> list[str]:
        """Every band label, low to high, then ``unknown``."""
        bounds = (0.0, *self.band_edges, 1.0)
        return [self.band(lo) for lo in bounds[:-1]] + ["unknown"]


# ---------------------------------------------------------------------------------------------- data
@dataclass(frozen=True, kw_only=True)
class ReviewedRow:
    """One original row as one reviewer saw it (module docstring)."""

    reviewer_id: str
    episode_index: int
    stream: str
    kind: str
    confidence: float | None
    corrected: bool


@dataclass(frozen=True, kw_only=True)
class CorrectionData:
    """What the correction statistics read: the reviewed rows and the boundary comparison.

    Attributes:
        rows: every reviewed row.
        shifts_s: signed shifts of the moved boundaries, seconds.
        unchanged: boundaries left where they were.
        removed: original boundaries with no corrected one near (merged away).
        added: corrected boundaries with no original one near (splits).
        skipped: log entries that did not apply to the labels read (the labels changed under the log).
    """

    rows: tuple[ReviewedRow, ...]
    shifts_s: tuple[float, ...] = ()
    unchanged: int = 0
    removed: int = 0
    added: int = 0
    skipped: int = 0


@dataclass(frozen=True, kw_only=True)
class ReviewClip:
    """One review clip: its episode unit and which streams are wholly idle in it."""

    clip_id: str
    dataset: str
    task: str
    episode_index: int
    idle_left: bool
    idle_right: bool
    idle_base: bool


@dataclass(frozen=True, kw_only=True)
class Reviewer:
    """One reviewer and the self-reported profile (``None`` where unanswered)."""

    reviewer_id: str
    robotics_experience: str | None = None
    annotation_experience: str | None = None
    dataset_familiarity: str | None = None


@dataclass(frozen=True, kw_only=True)
class ReviewData:
    """Everything the statistics read from a review database.

    Attributes:
        clips: clips in ``clip_id`` order.
        reviewers: reviewers in ``reviewer_id`` order.
        answers: ``(reviewer_id, clip_id, question, answer)`` rows.
        source: where it was read from (for messages).
        corrections: the reviewed rows and boundary shifts (None: no corrections log, or no labels to read).
    """

    clips: tuple[ReviewClip, ...]
    reviewers: tuple[Reviewer, ...]
    answers: tuple[tuple[str, str, str, str], ...]
    source: str = ""
    corrections: CorrectionData | None = None


def is_excluded(clip: ReviewClip, question: str) -> bool:
    """Whether ``question`` is left out for ``clip``: its stream is wholly idle (``time``: all three are)."""
    if question == "time":
        return clip.idle_left and clip.idle_right and clip.idle_base
    if question in ("left", "right", "base"):
        return bool(getattr(clip, f"idle_{question}"))
    raise ValueError(f"unknown question {question!r}; expected one of {QUESTIONS}")


def _open_review_db(path: Path) -> sqlite3.Connection:
    """An existing review database, or a clear error."""
    try:
        return connect(path, create=False)
    except (FileNotFoundError, sqlite3.DatabaseError) as exc:
        raise PhaselabelError(f"{path}: cannot open the review database: {exc}") from exc


def load_review(
    path: str | os.PathLike[str],
    *,
    labels_dir: str | os.PathLike[str] | None = None,
    corrections: CorrectionConfig | None = None,
) -> ReviewData:
    """Read clips, reviewers and answers from a review database, and the corrections with the labels they apply to.

    Args:
        path: the SQLite file written by the review app.
        labels_dir: the labels folder the study reviewed (default: the one it records); the corrections are
            read only where it exists.
        corrections: how boundary shifts are paired (:class:`CorrectionConfig`).

    Raises:
        PhaselabelError: the file is missing or not a review database, or an answer names an unknown clip;
            ``labels_dir`` was given and holds no labels.
    """
    p = Path(path)
    con = _open_review_db(p)
    try:
        clips = tuple(
            ReviewClip(
                clip_id=str(r[0]),
                dataset=str(r[1]),
                task=str(r[2]),
                episode_index=int(r[3]),
                idle_left=bool(r[4]),
                idle_right=bool(r[5]),
                idle_base=bool(r[6]),
            )
            for r in con.execute(
                "SELECT clip_id, dataset, task, episode_index, idle_left, idle_right, idle_base "
                "FROM clips ORDER BY clip_id"
            )
        )
        reviewers = tuple(
            Reviewer(
                reviewer_id=str(r[0]), robotics_experience=r[1], annotation_experience=r[2], dataset_familiarity=r[3]
            )
            for r in con.execute(
                "SELECT reviewer_id, robotics_experience, annotation_experience, dataset_familiarity "
                "FROM reviewers ORDER BY reviewer_id"
            )
        )
        answers = tuple(
            (str(r[0]), str(r[1]), str(r[2]), str(r[3]))
            for r in con.execute("SELECT reviewer_id, clip_id, question, answer FROM answers ORDER BY rowid")
        )
    except sqlite3.DatabaseError as exc:
        raise PhaselabelError(f"{p}: cannot read the review database: {exc}") from exc
    finally:
        con.close()
    data = ReviewData(clips=clips, reviewers=reviewers, answers=answers, source=str(p))
    _check(data)
    fixes = load_corrections(p, labels_dir=labels_dir, config=corrections)
    return ReviewData(clips=clips, reviewers=reviewers, answers=answers, source=str(p), corrections=fixes)


def _boundaries(rows: Sequence[Mapping[str, Any]], windows: Sequence[tuple[float, float]]) -> list[tuple[int, float]]:
    """``(frame, seconds)`` of the row starts (but the first) inside any of the windows."""
    return [
        (int(r["start_frame"]), float(r["start_s"]))
        for r in rows[1:]
        if any(lo <= r["start_s"] < hi for lo, hi in windows)
    ]


def _pair_shifts(
    original: Sequence[tuple[int, float]], corrected: Sequence[tuple[int, float]], max_shift_s: float
) -> tuple[list[float], int, int, int]:
    """Moved boundaries' shifts (s), unchanged, removed and added counts (nearest pairs first)."""
    same = {f for f, _ in original} & {f for f, _ in corrected}
    left = [t for f, t in original if f not in same]
    right = [t for f, t in corrected if f not in same]
    pairs = sorted(
        (abs(c - o), i, j) for i, o in enumerate(left) for j, c in enumerate(right) if abs(c - o) <= max_shift_s
    )
    used_o: set[int] = set()
    used_c: set[int] = set()
    shifts = []
    for _, i, j in pairs:
        if i in used_o or j in used_c:
            continue
        used_o.add(i)
        used_c.add(j)
        shifts.append(round(right[j] - left[i], 6))
    return shifts, len(same), len(left) - len(used_o), len(right) - len(used_c)


def load_corrections(
    path: str | os.PathLike[str],
    *,
    labels_dir: str | os.PathLike[str] | None = None,
    config: CorrectionConfig | None = None,
) -> CorrectionData | None:
    """The reviewed rows and boundary shifts of a review database (definitions: module docstring).

    Returns:
        None when the database has no corrections log, or (``labels_dir`` not given) the labels folder it
        records is gone.

    Raises:
        PhaselabelError: the database cannot be read, or ``labels_dir`` was given and an episode's
            ``streams.json`` in it cannot be read.
    """
    cfg = config or CorrectionConfig()
    p = Path(path)
    con = _open_review_db(p)
    try:
        meta = dict(con.execute("SELECT key, value FROM meta").fetchall())
        cur = con.execute("SELECT * FROM corrections ORDER BY seq")
        names = [d[0] for d in cur.description]
        entries = [CorrectionEntry.from_row(dict(zip(names, r, strict=True))) for r in cur.fetchall()]
        clip_windows = {
            str(r[0]): (int(r[1]), float(r[2]), float(r[3]))
            for r in con.execute("SELECT clip_id, episode_index, start_s, end_s FROM clips")
        }
        seen: dict[tuple[str, int], list[tuple[float, float]]] = {}
        for rid, cid in con.execute(
            "SELECT reviewer_id, clip_id FROM answers UNION SELECT reviewer_id, clip_id FROM corrections "
            "WHERE clip_id IS NOT NULL"
        ):
            ep, lo, hi = clip_windows[str(cid)]
            seen.setdefault((str(rid), ep), []).append((lo, hi))
    except sqlite3.DatabaseError as exc:
        raise PhaselabelError(f"{p}: cannot read the review database: {exc}") from exc
    finally:
        con.close()
    if not entries:
        return None  # no corrections log: nothing to say about corrections
    if labels_dir is None:
        known = meta.get("labels_dir")
        if not known or not Path(known).is_dir():
            log.warning(
                "%s: %d corrections, but the labels folder %r is gone: no correction tables (give the labels)",
                p,
                len(entries),
                known,
            )
            return None
        labels = Path(known)
    else:
        labels = Path(labels_dir)
        if not labels.is_dir():
            raise PhaselabelError(f"labels folder {labels} does not exist")
    logs: dict[tuple[str, int], list[CorrectionEntry]] = {}
    for e in entries:
        logs.setdefault((e.reviewer_id, e.episode_index), []).append(e)
    rows: list[ReviewedRow] = []
    shifts: list[float] = []
    unchanged = removed = added = skipped = 0
    originals: dict[int, Any] = {}
    for (rid, ep), windows in sorted(seen.items()):
        if ep not in originals:
            originals[ep] = read_episode_rows(labels, ep)
        orig = originals[ep]
        state = replay(orig.streams, logs.get((rid, ep), []), fps=orig.fps, reviewer_id=rid)
        skipped += len(state.skipped)
        for stream, original_rows in orig.streams.items():
            fixed = state.streams[stream]
            wrong = {(r["start_frame"], r["end_frame"]) for r in fixed if r.get("review_flag") == "wrong"}
            for r in original_rows:
                if not any(r["start_s"] < hi and r["end_s"] > lo for lo, hi in windows):
                    continue
                gone = is_changed(r, fixed) or (r["start_frame"], r["end_frame"]) in wrong
                rows.append(
                    ReviewedRow(
                        reviewer_id=rid,
                        episode_index=ep,
                        stream=stream,
                        kind=str(r["kind"]),
                        confidence=row_confidence(r),
                        corrected=gone,
                    )
                )
            moved, same, lost, new = _pair_shifts(
                _boundaries(original_rows, windows), _boundaries(fixed, windows), cfg.max_shift_s
            )
            shifts += moved
            unchanged, removed, added = unchanged + same, removed + lost, added + new
    return CorrectionData(
        rows=tuple(rows), shifts_s=tuple(shifts), unchanged=unchanged, removed=removed, added=added, skipped=skipped
    )


def _check(data: ReviewData) -> None:
    clip_ids = {c.clip_id for c in data.clips}
    reviewer_ids = {r.reviewer_id for r in data.reviewers}
    for reviewer_id, clip_id, question, answer in data.answers:
        where = f"{data.source or 'review data'}: answer of reviewer {reviewer_id!r} on clip {clip_id!r}"
        if clip_id not in clip_ids:
            raise PhaselabelError(f"{where}: field 'clip_id' names no clip in the clips table")
        if reviewer_id not in reviewer_ids:
            raise PhaselabelError(f"{where}: field 'reviewer_id' names no reviewer in the reviewers table")
        if question not in QUESTIONS:
            raise PhaselabelError(f"{where}: field 'question' is {question!r}, expected one of {QUESTIONS}")
        if answer not in (*_RETAINED, "not_applicable"):
            raise PhaselabelError(f"{where}: field 'answer' is {answer!r}")


# ---------------------------------------------------------------------------------------------- results
@dataclass(frozen=True, kw_only=True)
class QuestionRow:
    """Counts and rates of one question set in one episode group.

    Attributes:
        group: the episode index as text, or ``all``.
        question: a key of :data:`QUESTION_SETS`.
        fair, not_fair, cannot_judge: retained answer counts F, N, C.
        excluded: answers dropped by the exclusion rules (``not_applicable`` answers not counted).
        fair_rate: F / (F + N), fraction (None without a judgeable answer).
        cannot_judge_rate: C / (F + N + C), fraction (None without a retained answer).
        ci_low, ci_high: bootstrap interval of ``fair_rate``, fractions (None without intervals).
    """

    group: str
    question: str
    fair: int
    not_fair: int
    cannot_judge: int
    excluded: int
    fair_rate: float | None
    cannot_judge_rate: float | None
    ci_low: float | None = None
    ci_high: float | None = None

    @property
    def ci(self) -> tuple[float, float] | None:
        """The bootstrap interval ``(ci_low, ci_high)``, or None without one."""
        return None if self.ci_low is None or self.ci_high is None else (self.ci_low, self.ci_high)


@dataclass(frozen=True, kw_only=True)
class ConsensusRow:
    """Reviewer agreement on the items of one component in one episode group.

    Attributes:
        group: the episode index as text, or ``all``.
        component: ``time``, ``base`` or ``arms``.
        items: consensus items.
        all_fair, split, all_not_fair: item counts per class (they sum to ``items``).
    """

    group: str
    component: str
    items: int
    all_fair: int
    split: int
    all_not_fair: int

    def rate(self, name: str) -> float | None:
        """Share of items in class ``name`` (``all_fair``, ``split``, ``all_not_fair``), fraction."""
        return int(getattr(self, name)) / self.items if self.items else None


@dataclass(frozen=True, kw_only=True)
class ProfileRow:
    """Equal-reviewer mean fair rates of one profile group.

    Attributes:
        profile: ``annotation``, ``familiarity`` or ``robotics``.
        group: ``yes``, ``no`` or ``unknown`` (profile not answered).
        n: reviewers in the group.
        semantics_rate, time_rate: mean over the group's reviewers of their own fair rate, fractions.
        semantics_ci, time_ci: bootstrap intervals ``(low, high)``, fractions, or None.
    """

    profile: str
    group: str
    n: int
    semantics_rate: float | None
    time_rate: float | None
    semantics_ci: tuple[float, float] | None = None
    time_ci: tuple[float, float] | None = None


@dataclass(frozen=True, kw_only=True)
class TaskRow:
    """Equal-episode mean fair rates of one task.

    Attributes:
        task: the task text.
        episodes: (dataset, episode_index) units of the task.
        temporal_rate: mean over units of their time-question fair rate, fraction.
        semantic_rate: mean over units of their pooled semantic fair rate, fraction.
        temporal_ci, semantic_ci: bootstrap intervals ``(low, high)``, fractions, or None.
    """

    task: str
    episodes: int
    temporal_rate: float | None
    semantic_rate: float | None
    temporal_ci: tuple[float, float] | None = None
    semantic_ci: tuple[float, float] | None = None


@dataclass(frozen=True, kw_only=True)
class CorrectionRateRow:
    """The correction rate of one group of reviewed rows.

    Attributes:
        by: ``class`` or ``confidence``.
        group: the class (a row kind) or the confidence band label.
        reviewed: reviewed rows in the group.
        corrected: those corrected.
        rate: corrected / reviewed, fraction (None without a reviewed row).
        ci: bootstrap interval of ``rate`` ``(low, high)``, fractions, or None.
    """

    by: str
    group: str
    reviewed: int
    corrected: int
    rate: float | None
    ci: tuple[float, float] | None = None


@dataclass(frozen=True, kw_only=True)
class CorrectionStats:
    """The correction tables (definitions: module docstring).

    Attributes:
        rates: per class (kinds in order of first appearance among the arm then base kinds), then per
            confidence band (low to high, then ``unknown``), then ``all``.
        auc: AUC of ``1 - confidence`` for "corrected" (None without both corrected and uncorrected rows
            with a confidence).
        shifts_s: the signed shifts of moved boundaries, seconds, ascending.
        unchanged, removed, added: boundary counts.
        histogram: ``(low_s, high_s, count)`` bins of the shifts, :attr:`CorrectionConfig.shift_bin_s` wide.
        skipped: log entries that did not apply to the labels read.
    """

    rates: tuple[CorrectionRateRow, ...]
    auc: float | None
    shifts_s: tuple[float, ...]
    unchanged: int
    removed: int
    added: int
    histogram: tuple[tuple[float, float, int], ...]
    skipped: int = 0

    def rate(self, by: str, group: str) -> CorrectionRateRow:
        """The row of one class / band (``by`` = ``class``, ``confidence`` or ``all``)."""
        for row in self.rates:
            if row.by == by and row.group == group:
                return row
        raise KeyError(f"no correction rate for {by} {group!r}")

    def shift_summary(self) -> dict[str, float | int | None]:
        """Count, mean and median signed shift, median and 90th percentile of the absolute shift, seconds."""
        x = np.asarray(self.shifts_s, dtype=np.float64)
        if x.size == 0:
            return {"moved": 0, "mean_s": None, "median_s": None, "median_abs_s": None, "p90_abs_s": None}
        return {
            "moved": int(x.size),
            "mean_s": round(float(x.mean()), 6),
            "median_s": round(float(np.median(x)), 6),
            "median_abs_s": round(float(np.median(np.abs(x))), 6),
            "p90_abs_s": round(float(np.quantile(np.abs(x), 0.9)), 6),
        }

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready document (rates are fractions, shifts seconds)."""
        return {
            "rates": [_listed(vars(r)) for r in self.rates],
            "auc": self.auc,
            "boundaries": {
                "unchanged": self.unchanged,
                "removed": self.removed,
                "added": self.added,
                **self.shift_summary(),
            },
            "shifts_s": list(self.shifts_s),
            "histogram": [{"low_s": lo, "high_s": hi, "count": n} for lo, hi, n in self.histogram],
            "skipped": self.skipped,
        }

    def format(self) -> str:
        """The printed tables: correction rates by class and by confidence band, boundary shifts."""
        rows = [[r.by, r.group, str(r.reviewed), str(r.corrected), _rate_ci(r.rate, r.ci)] for r in self.rates]
        auc = "-" if self.auc is None else f"{self.auc:.3f}"
        out = [
            "correction rate of the reviewed rows (by class, by confidence band; AUC of low confidence for "
            f"corrected rows: {auc})\n" + format_table(["by", "group", "reviewed", "corrected", "rate"], rows)
        ]
        summary = self.shift_summary()
        out.append(
            "boundary shifts (corrected - original)\n"
            + format_table(
                ["moved", "unchanged", "removed", "added", "mean", "median", "median |shift|", "p90 |shift|"],
                [
                    [
                        str(summary["moved"]),
                        str(self.unchanged),
                        str(self.removed),
                        str(self.added),
                        _sec(summary["mean_s"]),
                        _sec(summary["median_s"]),
                        _sec(summary["median_abs_s"]),
                        _sec(summary["p90_abs_s"]),
                    ]
                ],
            )
        )
        return "\n\n".join(out)


def _sec(v: float | int | None) -> str:
    return "-" if v is None else f"{v:+.2f} s"


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100.0 * x:.1f}%"


def _ci_text(ci: tuple[float, float] | None) -> str:
    return "" if ci is None else f"[{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"


def _rate_ci(rate: float | None, ci: tuple[float, float] | None) -> str:
    return f"{_pct(rate)} {_ci_text(ci)}".rstrip()


@dataclass(frozen=True, kw_only=True)
class ReviewStats:
    """Every table of :func:`review_stats`.

    Attributes:
        questions: per episode group (then ``all``) and question set, counts and rates.
        consensus: per episode group (then ``all``) and component, the consensus classes.
        profiles: per profile and group, equal-reviewer means.
        tasks: per task, equal-episode means.
        n_clips: clips in the database.
        n_reviewers: reviewers in the database.
        bootstrap: the interval settings used.
    """

    questions: tuple[QuestionRow, ...]
    consensus: tuple[ConsensusRow, ...]
    profiles: tuple[ProfileRow, ...]
    tasks: tuple[TaskRow, ...]
    n_clips: int
    n_reviewers: int
    bootstrap: BootstrapConfig = field(default_factory=BootstrapConfig)
    corrections: CorrectionStats | None = None

    def question(self, group: str | int, question: str) -> QuestionRow:
        """The row of one episode group (an index or ``"all"``) and question set."""
        for row in self.questions:
            if row.group == str(group) and row.question == question:
                return row
        raise KeyError(f"no row for group {group!r}, question {question!r}")

    def consensus_row(self, component: str, group: str | int = "all") -> ConsensusRow:
        """The consensus row of one component (``time``, ``base``, ``arms``) in one group."""
        for row in self.consensus:
            if row.group == str(group) and row.component == component:
                return row
        raise KeyError(f"no consensus row for group {group!r}, component {component!r}")

    def profile(self, profile: str, group: str) -> ProfileRow:
        """The row of one profile (``annotation``, ``familiarity``, ``robotics``) and group (``yes``/``no``)."""
        for row in self.profiles:
            if row.profile == profile and row.group == group:
                return row
        raise KeyError(f"no profile row {profile!r}/{group!r}")

    def task(self, task: str) -> TaskRow:
        """The row of one task."""
        for row in self.tasks:
            if row.task == task:
                return row
        raise KeyError(f"no task {task!r}")

    # ------------------------------------------------------------------ output
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready document (rates are fractions)."""
        return {
            "schema_version": 1,
            "n_clips": self.n_clips,
            "n_reviewers": self.n_reviewers,
            "bootstrap": {
                "n_boot": self.bootstrap.n_boot,
                "confidence": self.bootstrap.confidence,
                "seed": self.bootstrap.seed,
            },
            "questions": [vars(r) for r in self.questions],
            "consensus": [
                {
                    **vars(r),
                    "all_fair_rate": r.rate("all_fair"),
                    "split_rate": r.rate("split"),
                    "all_not_fair_rate": r.rate("all_not_fair"),
                }
                for r in self.consensus
            ],
            "profiles": [_listed(vars(r)) for r in self.profiles],
            "tasks": [_listed(vars(r)) for r in self.tasks],
            "corrections": None if self.corrections is None else self.corrections.to_dict(),
        }

    def csv_tables(self) -> dict[str, str]:
        """CSV text of each table: ``questions``, ``consensus``, ``profiles``, ``tasks``."""
        doc = self.to_dict()
        out: dict[str, str] = {}
        for name in ("questions", "consensus", "profiles", "tasks"):
            rows: list[dict[str, Any]] = doc[name]
            buf = io.StringIO()
            if rows:
                flat = [_flat(r) for r in rows]
                writer = csv.DictWriter(buf, fieldnames=list(flat[0]), lineterminator="\n")
                writer.writeheader()
                writer.writerows(flat)
            out[name] = buf.getvalue()
        if self.corrections is not None:
            for name, flat_rows in (
                ("correction_rates", [_flat(r) for r in doc["corrections"]["rates"]]),
                ("boundary_shifts", doc["corrections"]["histogram"]),
            ):
                buf = io.StringIO()
                if flat_rows:
                    writer = csv.DictWriter(buf, fieldnames=list(flat_rows[0]), lineterminator="\n")
                    writer.writeheader()
                    writer.writerows(flat_rows)
                out[name] = buf.getvalue()
        return out

    def format(self) -> str:
        """The printed tables: fair rates (paper Table II), consensus, profiles and tasks (Table III)."""
        blocks = []
        rows = [
            [
                r.group,
                QUESTION_NAMES[r.question],
                f"{_pct(r.fair_rate)} ({r.fair}/{r.not_fair}/{r.cannot_judge})",
                _ci_text(r.ci),
                _pct(r.cannot_judge_rate),
                str(r.excluded),
            ]
            for r in self.questions
        ]
        blocks.append(
            "judgeable fair rate F/(F+N) with counts (F/N/C)\n"
            + format_table(["episode", "question", "fair rate (F/N/C)", "CI", "cannot judge", "excluded"], rows)
        )
        rows = [
            [
                r.group,
                f"{QUESTION_NAMES[r.component]} ({r.items})",
                _pct(r.rate("all_fair")),
                _pct(r.rate("split")),
                _pct(r.rate("all_not_fair")),
            ]
            for r in self.consensus
        ]
        blocks.append(
            "reviewer consensus per item\n"
            + format_table(["episode", "component (items)", "all fair", "split", "all not fair"], rows)
        )
        rows = [
            [
                r.profile,
                r.group,
                str(r.n),
                _rate_ci(r.semantics_rate, r.semantics_ci),
                _rate_ci(r.time_rate, r.time_ci),
            ]
            for r in self.profiles
        ]
        blocks.append(
            "reviewer profiles (equal-reviewer means)\n"
            + format_table(["profile", "group", "n", "active semantics", "time divisions"], rows)
        )
        rows = [
            [
                r.task,
                str(r.episodes),
                _rate_ci(r.temporal_rate, r.temporal_ci),
                _rate_ci(r.semantic_rate, r.semantic_ci),
            ]
            for r in self.tasks
        ]
        blocks.append(
            "tasks (equal-episode means)\n" + format_table(["task", "episodes", "temporal", "semantic"], rows)
        )
        if self.corrections is not None:
            blocks.append(self.corrections.format())
        return "\n\n".join(blocks)


def _listed(d: Mapping[str, Any]) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


def _flat(d: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, list):
            out[f"{k}_low"], out[f"{k}_high"] = (v[0], v[1]) if v else (None, None)
        elif v is None and k.endswith("_ci"):
            out[f"{k}_low"] = out[f"{k}_high"] = None
        else:
            out[k] = v
    return out


# ---------------------------------------------------------------------------------------------- computing
@dataclass(frozen=True)
class _Counts:
    """Answer counts: ``table[kind, question, clip, reviewer]``, kinds :data:`_KINDS`, questions ``QUESTIONS``."""

    table: NDArray[np.int64]

    def of(self, which: str, questions: Sequence[str]) -> NDArray[np.int64]:
        """(n_clips, n_reviewers) counts of kind ``which`` (``fair``, ``not_fair``, ``cannot_judge``,
        ``excluded``) summed over ``questions``."""
        rows = [QUESTIONS.index(q) for q in questions]
        return np.asarray(self.table[_KINDS.index(which), rows].sum(axis=0), dtype=np.int64)


def _counts(data: ReviewData) -> _Counts:
    table = np.zeros((len(_KINDS), len(QUESTIONS), len(data.clips), len(data.reviewers)), dtype=np.int64)
    kept = [a for a in data.answers if a[3] != "not_applicable"]
    if kept:
        clip_pos = {c.clip_id: i for i, c in enumerate(data.clips)}
        rev_pos = {r.reviewer_id: j for j, r in enumerate(data.reviewers)}
        excluded = np.array([[is_excluded(c, q) for q in QUESTIONS] for c in data.clips], dtype=bool)
        clip = np.array([clip_pos[a[1]] for a in kept])
        rev = np.array([rev_pos[a[0]] for a in kept])
        question = np.array([QUESTIONS.index(a[2]) for a in kept])
        kind = np.array([_KINDS.index(a[3]) for a in kept])
        kind[excluded[clip, question]] = _KINDS.index("excluded")
        np.add.at(table, (kind, question, clip, rev), 1)
    return _Counts(table)


def _episode_groups(data: ReviewData) -> list[tuple[str, NDArray[np.bool_]]]:
    """Clip masks of each episode group, in episode order, then ``all``."""
    episode = np.array([c.episode_index for c in data.clips], dtype=np.int64)
    groups = [(str(e), episode == e) for e in np.unique(episode).tolist()]
    return [*groups, ("all", np.ones(len(data.clips), dtype=bool))]


def _mean_rate(fair: NDArray[np.int64], not_fair: NDArray[np.int64]) -> float | None:
    """Mean over units (columns) of sum(F) / sum(F + N) over clips (rows); units without a judgeable answer drop."""
    f = fair.sum(axis=0).astype(np.float64)
    d = f + not_fair.sum(axis=0)
    ok = d > 0
    return float(np.mean(f[ok] / d[ok])) if ok.any() else None


def _bootstrap(
    fair: NDArray[np.int64], not_fair: NDArray[np.int64], config: BootstrapConfig, rng: np.random.Generator
) -> tuple[float, float] | None:
    """Percentile interval of :func:`_mean_rate` with the clips (rows) resampled with replacement."""
    n = fair.shape[0]
    if config.n_boot == 0 or n == 0 or not (fair.sum() + not_fair.sum()):
        return None
    idx = rng.integers(0, n, size=(config.n_boot, n))
    f = fair[idx].sum(axis=1).astype(np.float64)  # (n_boot, units)
    d = f + not_fair[idx].sum(axis=1)
    valid = d > 0
    counts = valid.sum(axis=1)
    sums = np.where(valid, f / np.where(valid, d, 1.0), 0.0).sum(axis=1)
    means = sums[counts > 0] / counts[counts > 0]
    if means.size == 0:
        return None
    alpha = (1.0 - config.confidence) / 2.0
    low, high = np.quantile(means, [alpha, 1.0 - alpha])
    return float(low), float(high)


def _question_rows(
    data: ReviewData, counts: _Counts, config: BootstrapConfig, rng: np.random.Generator
) -> list[QuestionRow]:
    rows = []
    for name, mask in _episode_groups(data):
        for qset, questions in QUESTION_SETS.items():
            f = counts.of("fair", questions)[mask].sum(axis=1, keepdims=True)
            nf = counts.of("not_fair", questions)[mask].sum(axis=1, keepdims=True)
            c = int(counts.of("cannot_judge", questions)[mask].sum())
            F, N = int(f.sum()), int(nf.sum())
            ci = _bootstrap(f, nf, config, rng)
            rows.append(
                QuestionRow(
                    group=name,
                    question=qset,
                    fair=F,
                    not_fair=N,
                    cannot_judge=c,
                    excluded=int(counts.of("excluded", questions)[mask].sum()),
                    fair_rate=F / (F + N) if F + N else None,
                    cannot_judge_rate=c / (F + N + c) if F + N + c else None,
                    ci_low=None if ci is None else ci[0],
                    ci_high=None if ci is None else ci[1],
                )
            )
    return rows


def _consensus_rows(data: ReviewData, counts: _Counts) -> list[ConsensusRow]:
    groups = _episode_groups(data)
    tallies = {
        (group, component): np.zeros(3, dtype=np.int64) for group, _ in groups for component in CONSENSUS_COMPONENTS
    }
    for component, questions in CONSENSUS_COMPONENTS.items():
        for q in questions:
            f, nf, c = (counts.of(kind, (q,)).sum(axis=1) for kind in _RETAINED)
            total = f + nf + c
            cls = np.where(f == total, 0, np.where(nf == total, 2, 1))  # all fair, split, all not fair
            for group, mask in groups:
                tallies[group, component] += np.bincount(cls[mask & (total > 0)], minlength=3)
    return [
        ConsensusRow(
            group=group,
            component=component,
            items=int(t.sum()),
            all_fair=int(t[0]),
            split=int(t[1]),
            all_not_fair=int(t[2]),
        )
        for (group, component), t in tallies.items()
    ]


def _profile_group(reviewer: Reviewer, profile: str) -> str:
    if profile == "familiarity":
        value = reviewer.dataset_familiarity
        return "unknown" if value is None else value
    level = reviewer.annotation_experience if profile == "annotation" else reviewer.robotics_experience
    if level is None:
        return "unknown"
    return "yes" if level in _YES_LEVELS else "no"


def _profile_rows(
    data: ReviewData, counts: _Counts, config: BootstrapConfig, rng: np.random.Generator
) -> list[ProfileRow]:
    sem = QUESTION_SETS["semantics"]
    rows = []
    for profile in ("annotation", "familiarity", "robotics"):
        labels = np.array([_profile_group(r, profile) for r in data.reviewers], dtype=object)
        for group in ("yes", "no", "unknown"):
            cols = np.asarray(labels == group, dtype=bool)
            if not cols.any():
                continue
            sf, sn = counts.of("fair", sem)[:, cols], counts.of("not_fair", sem)[:, cols]
            tf, tn = counts.of("fair", ("time",))[:, cols], counts.of("not_fair", ("time",))[:, cols]
            rows.append(
                ProfileRow(
                    profile=profile,
                    group=group,
                    n=int(cols.sum()),
                    semantics_rate=_mean_rate(sf, sn),
                    time_rate=_mean_rate(tf, tn),
                    semantics_ci=_bootstrap(sf, sn, config, rng),
                    time_ci=_bootstrap(tf, tn, config, rng),
                )
            )
    return rows


def _task_rows(data: ReviewData, counts: _Counts, config: BootstrapConfig, rng: np.random.Generator) -> list[TaskRow]:
    sem = QUESTION_SETS["semantics"]
    per_clip = {
        "sf": counts.of("fair", sem).sum(axis=1),
        "sn": counts.of("not_fair", sem).sum(axis=1),
        "tf": counts.of("fair", ("time",)).sum(axis=1),
        "tn": counts.of("not_fair", ("time",)).sum(axis=1),
    }
    rows = []
    for task in sorted({c.task for c in data.clips}):
        members = [i for i, c in enumerate(data.clips) if c.task == task]
        unit_of = [(data.clips[i].dataset, data.clips[i].episode_index) for i in members]
        units = sorted(set(unit_of))
        col = np.array([units.index(u) for u in unit_of])
        one_hot = (col[:, None] == np.arange(len(units))).astype(np.int64)  # (members, units)
        m = {k: one_hot * v[members][:, None] for k, v in per_clip.items()}
        rows.append(
            TaskRow(
                task=task,
                episodes=len(units),
                temporal_rate=_mean_rate(m["tf"], m["tn"]),
                semantic_rate=_mean_rate(m["sf"], m["sn"]),
                temporal_ci=_bootstrap(m["tf"], m["tn"], config, rng),
                semantic_ci=_bootstrap(m["sf"], m["sn"], config, rng),
            )
        )
    return rows


def _rate_row(
    by: str, group: str, flags: NDArray[np.bool_], config: BootstrapConfig, rng: np.random.Generator
) -> CorrectionRateRow:
    n = int(flags.size)
    k = int(flags.sum())
    ci = None
    if config.n_boot and n:
        means = flags[rng.integers(0, n, size=(config.n_boot, n))].mean(axis=1)
        alpha = (1.0 - config.confidence) / 2.0
        low, high = np.quantile(means, [alpha, 1.0 - alpha])
        ci = (float(low), float(high))
    return CorrectionRateRow(by=by, group=group, reviewed=n, corrected=k, rate=k / n if n else None, ci=ci)


def _auc(confidence: NDArray[np.float64], corrected: NDArray[np.bool_]) -> float | None:
    """P(a corrected row is less confident than an uncorrected one), ties half (Mann-Whitney)."""
    pos, neg = confidence[corrected], confidence[~corrected]
    if pos.size == 0 or neg.size == 0:
        return None
    less = (pos[:, None] < neg[None, :]).sum() + 0.5 * (pos[:, None] == neg[None, :]).sum()
    return float(less / (pos.size * neg.size))


def correction_stats(
    data: CorrectionData,
    *,
    config: CorrectionConfig | None = None,
    bootstrap: BootstrapConfig | None = None,
    rng: np.random.Generator | None = None,
) -> CorrectionStats:
    """Correction rates per class and confidence band, the AUC and the boundary shifts (module docstring)."""
    cfg = config or CorrectionConfig()
    boot = bootstrap or BootstrapConfig()
    gen = rng if rng is not None else np.random.default_rng(boot.seed)
    corrected = np.array([r.corrected for r in data.rows], dtype=bool)
    kinds = [r.kind for r in data.rows]
    order = [k for k in (*_ARM_ORDER, *_BASE_ORDER) if k in kinds] + sorted(set(kinds) - {*_ARM_ORDER, *_BASE_ORDER})
    rates = [_rate_row("class", k, corrected[np.array([x == k for x in kinds], dtype=bool)], boot, gen) for k in order]
    bands = [cfg.band(r.confidence) for r in data.rows]
    for band in cfg.bands():
        mask = np.array([b == band for b in bands], dtype=bool)
        if mask.any():
            rates.append(_rate_row("confidence", band, corrected[mask], boot, gen))
    rates.append(_rate_row("all", "all", corrected, boot, gen))
    known = np.array([r.confidence is not None for r in data.rows], dtype=bool)
    conf = np.array([r.confidence if r.confidence is not None else np.nan for r in data.rows], dtype=np.float64)
    auc = _auc(conf[known], corrected[known]) if known.any() else None
    shifts = tuple(sorted(data.shifts_s))
    width = cfg.shift_bin_s
    n_bins = math.ceil(cfg.max_shift_s / width - 1e-9)
    edges = [round(k * width, 6) for k in range(-n_bins, n_bins + 1)]
    hist = []
    for lo, hi in itertools.pairwise(edges):
        last = hi == edges[-1]
        hist.append((lo, hi, sum(1 for x in shifts if lo <= x < hi or (last and x == hi))))
    return CorrectionStats(
        rates=tuple(rates),
        auc=auc,
        shifts_s=shifts,
        unchanged=data.unchanged,
        removed=data.removed,
        added=data.added,
        histogram=tuple(hist),
        skipped=data.skipped,
    )


def review_stats(
    data: ReviewData,
    *,
    bootstrap: BootstrapConfig | None = None,
    corrections: CorrectionConfig | None = None,
) -> ReviewStats:
    """Every table of the review: fair rates, consensus, profile groups and tasks (definitions: module docstring).

    Args:
        data: what :func:`load_review` read.
        bootstrap: interval settings (default :class:`BootstrapConfig`).
        corrections: bands and shift bins of the correction tables (default :class:`CorrectionConfig`).

    Returns:
        The tables; the same data and seed give the same numbers.
    """
    cfg = bootstrap or BootstrapConfig()
    rng = np.random.default_rng(cfg.seed)
    counts = _counts(data)
    return ReviewStats(
        questions=tuple(_question_rows(data, counts, cfg, rng)),
        consensus=tuple(_consensus_rows(data, counts)),
        profiles=tuple(_profile_rows(data, counts, cfg, rng)),
        tasks=tuple(_task_rows(data, counts, cfg, rng)),
        n_clips=len(data.clips),
        n_reviewers=len(data.reviewers),
        bootstrap=cfg,
        corrections=None
        if data.corrections is None
        else correction_stats(data.corrections, config=corrections, bootstrap=cfg, rng=rng),
    )


# ---------------------------------------------------------------------------------------------- writing
def write_review_stats(stats: ReviewStats, out_dir: str | os.PathLike[str], *, figures: bool = True) -> list[Path]:
    """Write ``review_stats.json``, one ``review_<table>.csv`` per table, the text tables and (optionally) figures.

    Args:
        stats: the tables.
        out_dir: the output folder (created).
        figures: also draw the bar charts (:func:`write_review_figures`; needs matplotlib).

    Returns:
        The files written.
    """
    out = Path(out_dir)
    written = [atomic_write_json(out / "review_stats.json", stats.to_dict())]
    for name, text in stats.csv_tables().items():
        written.append(atomic_write_text(out / f"review_{name}.csv", text))
    written.append(atomic_write_text(out / "review_stats.txt", stats.format() + "\n"))
    if figures:
        written += write_review_figures(stats, out)
    return written


def _err(rate: float | None, ci: tuple[float, float] | None) -> tuple[float, float]:
    if rate is None or ci is None:
        return 0.0, 0.0
    return max(0.0, rate - ci[0]) * 100, max(0.0, ci[1] - rate) * 100


def _bar_chart(
    path: Path,
    title: str,
    categories: Sequence[str],
    series: Sequence[tuple[str, Sequence[float | None], Sequence[tuple[float, float] | None]]],
) -> Path:
    """Grouped bars (percent) with bootstrap intervals as error bars, saved as PNG atomically."""
    fig = blank_figure(min(16.0, 3.0 + 0.55 * len(categories) * max(1, len(series))), 3.6)
    ax = fig.add_subplot(1, 1, 1)
    x = np.arange(len(categories), dtype=np.float64)
    w = 0.8 / max(1, len(series))
    colors = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")
    for k, (name, rates, cis) in enumerate(series):
        heights = [0.0 if r is None else 100.0 * r for r in rates]
        errs = np.array([_err(r, c) for r, c in zip(rates, cis, strict=True)]).T.reshape(2, len(rates))
        at = x + (k - (len(series) - 1) / 2) * w
        ax.bar(at, heights, w, label=name, color=colors[k % len(colors)])
        ax.errorbar(at, heights, yerr=errs, fmt="none", ecolor="#333333", capsize=2, lw=0.8)
    ax.set_xticks(x)
    ax.set_xticklabels(
        categories,
        fontsize=7,
        rotation=30 if len(categories) > 6 else 0,
        ha="right" if len(categories) > 6 else "center",
    )
    ax.set_ylim(0, 105)
    ax.set_ylabel("fair rate (%)", fontsize=8)
    ax.set_title(title, fontsize=10)
    ax.grid(axis="y", color="#e6e6e6", linewidth=0.6)
    ax.set_axisbelow(True)
    if len(series) > 1:
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=min(len(series), 6), frameon=False)
    return save_figure(fig, path)


def write_review_figures(stats: ReviewStats, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Bar charts: fair rate per question and episode group, per profile group, and per task (PNG).

    Raises:
        MissingExtraError: matplotlib is not installed.
    """
    out = Path(out_dir)
    groups = list(dict.fromkeys(r.group for r in stats.questions))
    questions = ("base", "left", "right", "time")
    series = []
    for g in groups:
        rows = [stats.question(g, q) for q in questions]
        series.append(
            (
                f"episode {g}" if g != "all" else "all",
                [r.fair_rate for r in rows],
                [r.ci for r in rows],
            )
        )
    written = [
        _bar_chart(out / "review_questions.png", "judgeable fair rate", [QUESTION_NAMES[q] for q in questions], series)
    ]
    if stats.profiles:
        cats = [f"{r.profile}: {r.group} (n={r.n})" for r in stats.profiles]
        written.append(
            _bar_chart(
                out / "review_profiles.png",
                "fair rate by reviewer profile (equal-reviewer means)",
                cats,
                [
                    (
                        "active semantics",
                        [r.semantics_rate for r in stats.profiles],
                        [r.semantics_ci for r in stats.profiles],
                    ),
                    ("time divisions", [r.time_rate for r in stats.profiles], [r.time_ci for r in stats.profiles]),
                ],
            )
        )
    if stats.corrections is not None:
        written.append(write_correction_figure(stats.corrections, out / "review_corrections.png"))
    if stats.tasks:
        written.append(
            _bar_chart(
                out / "review_tasks.png",
                "fair rate by task (equal-episode means)",
                [r.task[:40] for r in stats.tasks],
                [
                    ("temporal", [r.temporal_rate for r in stats.tasks], [r.temporal_ci for r in stats.tasks]),
                    ("semantic", [r.semantic_rate for r in stats.tasks], [r.semantic_ci for r in stats.tasks]),
                ],
            )
        )
    return written


def write_correction_figure(stats: CorrectionStats, path: str | os.PathLike[str]) -> Path:
    """Three panels: correction rate per class, per confidence band (with intervals), boundary-shift histogram.

    Raises:
        MissingExtraError: matplotlib is not installed.
    """
    fig = blank_figure(13.0, 3.8)
    panels = [
        ("correction rate per class", [r for r in stats.rates if r.by == "class"]),
        (
            "per confidence band" + ("" if stats.auc is None else f" (AUC {stats.auc:.2f})"),
            [r for r in stats.rates if r.by == "confidence"],
        ),
    ]
    for k, (title, rows) in enumerate(panels):
        ax = fig.add_subplot(1, 3, k + 1)
        x = np.arange(len(rows), dtype=np.float64)
        heights = [0.0 if r.rate is None else 100.0 * r.rate for r in rows]
        errs = np.array([_err(r.rate, r.ci) for r in rows]).T.reshape(2, len(rows))
        ax.bar(x, heights, 0.7, color="#d62728" if k == 0 else "#9467bd")
        ax.errorbar(x, heights, yerr=errs, fmt="none", ecolor="#333333", capsize=2, lw=0.8)
        for xi, r in zip(x, rows, strict=True):
            ax.text(xi, 2, f"n={r.reviewed}", ha="center", va="bottom", fontsize=6, rotation=90, color="#ffffff")
        ax.set_xticks(x)
        ax.set_xticklabels([r.group for r in rows], fontsize=7, rotation=30, ha="right")
        ax.set_ylim(0, 105)
        ax.set_ylabel("corrected (%)", fontsize=8)
        ax.set_title(title, fontsize=10)
        ax.grid(axis="y", color="#e6e6e6", linewidth=0.6)
        ax.set_axisbelow(True)
    ax = fig.add_subplot(1, 3, 3)
    lows = [lo for lo, _, _ in stats.histogram]
    width = stats.histogram[0][1] - stats.histogram[0][0] if stats.histogram else 0.25
    ax.bar(lows, [n for _, _, n in stats.histogram], width, align="edge", color="#1f77b4", edgecolor="#ffffff")
    ax.axvline(0.0, color="#333333", lw=0.8)
    ax.set_xlabel("boundary shift, corrected - original (s)", fontsize=8)
    ax.set_ylabel("moved boundaries", fontsize=8)
    from matplotlib.ticker import MaxNLocator  # matplotlib is loaded by blank_figure above

    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_title(
        f"boundary shifts ({len(stats.shifts_s)} moved, {stats.unchanged} kept, {stats.removed} removed, "
        f"{stats.added} added)",
        fontsize=9,
    )
    ax.grid(axis="y", color="#e6e6e6", linewidth=0.6)
    ax.set_axisbelow(True)
    return save_figure(fig, Path(path))
