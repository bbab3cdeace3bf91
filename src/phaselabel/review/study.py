"""Review study set-up and storage: clips cut from labelled episodes, reviewers, assignments, answers and
corrections.

A *clip* is a time window of one labelled episode, cut at row boundaries where possible
(:func:`clip_windows`). A *study* lives in one SQLite file (:mod:`phaselabel.review.schema`): the clips,
the reviewers with their profile and shuffle seed, which clips each reviewer sees in which order, one
answer per (reviewer, clip, question) and the append-only log of row corrections
(:mod:`phaselabel.review.corrections`). :class:`Study` is the only writer; every method is safe to call
from several threads.

Disagreements: after every correction, the corrected rows of the corrected stream are compared, clip by
clip of the episode, with those of every other reviewer who changed that stream of the episode
(:func:`~phaselabel.review.corrections.disagreement`, tolerance :attr:`StudyConfig.conflict_tolerance_s`).
The first disagreement on a (clip, stream) is recorded in ``conflicts`` and the clip handed to a third
reviewer who has not seen it (no answer and no correction on it): one already assigned the clip if there
is one, else the reviewer with the fewest clips (ties: id); the clip moves to the front of that
reviewer's queue. With no such reviewer the next reviewer to register gets it first.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import random
import re
import secrets
import sqlite3
import threading
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import asdict, astuple, dataclass, fields
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Any

from phaselabel.errors import ConfigError, PhaselabelError
from phaselabel.export.streams import read_streams
from phaselabel.layout import STREAMS_FILE, episode_dir, episode_index_of
from phaselabel.review.corrections import CorrectionEntry, CorrectionError, Replay, apply_edit, disagreement, replay
from phaselabel.review.schema import (
    ANSWERS,
    CLIP_ORDERS,
    CORRECTION_ACTIONS,
    EXPERIENCE_LEVELS,
    FAMILIARITY,
    QUESTIONS,
    connect,
)

if TYPE_CHECKING:
    from phaselabel.export.streams import RowRecord

__all__ = [
    "QUESTION_STREAM",
    "ClipConfig",
    "ClipRecord",
    "EpisodeRows",
    "ReviewError",
    "Study",
    "StudyConfig",
    "build_clips",
    "clip_windows",
    "hidden_questions",
    "labelled_episodes",
    "meta_for",
    "row_confidence",
]

log = logging.getLogger(__name__)

#: The stream each semantic question asks about (``time`` asks about all three).
QUESTION_STREAM: Mapping[str, str] = {"left": "left", "right": "right", "base": "base"}

_STREAMS = ("left", "right", "base")
_REVIEWER_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")


class ReviewError(PhaselabelError):
    """A request the study cannot honour; ``status`` is the HTTP status the server answers with."""

    def __init__(self, message: str, *, status: int = 422) -> None:
        super().__init__(message)
        self.message = message
        self.status = status


@dataclass(frozen=True, kw_only=True)
class ClipConfig:
    """How labelled episodes are cut into review clips.

    Attributes:
        clip_s: target clip length, seconds.
        min_clip_s: shortest clip, seconds; a shorter tail joins the clip before it.
        max_clip_s: longest clip, seconds; with no row boundary between ``min_clip_s`` and this, the clip is
            cut at ``clip_s`` inside a row.
    """

    clip_s: float = 20.0
    min_clip_s: float = 8.0
    max_clip_s: float = 40.0

    def __post_init__(self) -> None:
        for name in ("clip_s", "min_clip_s", "max_clip_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ConfigError(f"ClipConfig.{name} must be a positive number of seconds, got {value!r}")
        if not self.min_clip_s <= self.clip_s <= self.max_clip_s:
            raise ConfigError(
                f"ClipConfig needs min_clip_s <= clip_s <= max_clip_s, got "
                f"{self.min_clip_s!r} <= {self.clip_s!r} <= {self.max_clip_s!r}"
            )


@dataclass(frozen=True, kw_only=True)
class PlaybackConfig:
    """How the review page plays a clip.

    A still stretch is a time in which every stream's row is idle (the kinematics saw nothing move): it holds
    nothing the questions ask about, so the page plays it faster, keeping the stretch's ends (where a motion
    starts or stops) at the reviewer's speed. It is marked on the time axis, and the reviewer can slow down or
    pause there as anywhere.

    Attributes:
        still_speed: how many times faster than the chosen playback speed still stretches play (a factor;
            1 = as the rest). Browsers play video at up to 16x in all.
        still_min_s: shortest still stretch played faster, seconds (after taking off the margins).
        still_margin_s: time kept at the chosen speed at each end of a still stretch (not at the episode's
            start or end), seconds.
    """

    still_speed: float = 4.0
    still_min_s: float = 1.0
    still_margin_s: float = 0.5

    def __post_init__(self) -> None:
        checks: tuple[tuple[str, str, Callable[[float], bool]], ...] = (
            ("still_speed", "a factor in [1, 8]", lambda v: 1.0 <= v <= 8.0),
            ("still_min_s", "a positive number of seconds", lambda v: v > 0),
            ("still_margin_s", "seconds >= 0", lambda v: v >= 0),
        )
        for name, what, ok in checks:
            value = getattr(self, name)
            number = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
            if not number or not ok(value):
                raise ConfigError(f"PlaybackConfig.{name} must be {what}, got {value!r}")

    def to_dict(self) -> dict[str, float]:
        """The page's copy (``/api/study`` ``playback``)."""
        return {"still_speed": self.still_speed, "still_min_s": self.still_min_s, "still_margin_s": self.still_margin_s}


@dataclass(frozen=True, kw_only=True)
class StudyConfig:
    """Who reviews what.

    Attributes:
        reviewers_per_episode: how many reviewers each episode should get (the paper: 3); a new reviewer is
            given the episodes with the fewest reviewers so far.
        episodes_per_reviewer: how many episodes one reviewer gets; ``None`` = every episode.
        shuffle_clips: also shuffle the clips inside an episode (default: episodes are shuffled, their clips
            stay in time order).
        seed: study seed; with it every reviewer's shuffle seed is derived from it and the reviewer id
            (reproducible), without it each reviewer gets a random seed. Either way the seed is recorded.
        order: the order a new reviewer's clips are given in: ``shuffled`` (episodes in the seeded
            shuffle) or ``confidence`` (every assigned clip, least confident first: a clip's confidence is
            the least ``confidence`` of the rows overlapping it; clips with none known come last; ties in
            the shuffled order). Fixed when the reviewer registers.
        low_confidence: rows whose confidence lies below this (a fraction in [0, 1]) are marked on the page
            with their reasons.
        conflict_tolerance_s: two reviewers' row boundaries more than this apart disagree, seconds (see
            :func:`~phaselabel.review.corrections.disagreement`); 0.5 s is about the ±0.5 s margin the
            boundary metrics use (design §5).
    """

    reviewers_per_episode: int = 3
    episodes_per_reviewer: int | None = None
    shuffle_clips: bool = False
    seed: int | None = None
    order: str = "shuffled"
    low_confidence: float = 0.5
    conflict_tolerance_s: float = 0.5

    def __post_init__(self) -> None:
        if isinstance(self.reviewers_per_episode, bool) or self.reviewers_per_episode < 1:
            raise ConfigError(f"StudyConfig.reviewers_per_episode must be >= 1, got {self.reviewers_per_episode!r}")
        if self.episodes_per_reviewer is not None and self.episodes_per_reviewer < 1:
            raise ConfigError(
                f"StudyConfig.episodes_per_reviewer must be >= 1 or None, got {self.episodes_per_reviewer!r}"
            )
        if self.order not in CLIP_ORDERS:
            raise ConfigError(f"StudyConfig.order must be one of {', '.join(CLIP_ORDERS)}, got {self.order!r}")
        if not (isinstance(self.low_confidence, (int, float)) and 0.0 <= self.low_confidence <= 1.0):
            raise ConfigError(f"StudyConfig.low_confidence must lie in [0, 1], got {self.low_confidence!r}")
        tol = self.conflict_tolerance_s
        if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not math.isfinite(tol) or tol < 0:
            raise ConfigError(f"StudyConfig.conflict_tolerance_s must be seconds >= 0, got {tol!r}")


@dataclass(frozen=True, kw_only=True)
class ClipRecord:
    """One review clip: ``[start_s, end_s)`` of an episode, seconds from the episode start."""

    clip_id: str
    dataset: str
    task: str
    episode_index: int
    start_s: float
    end_s: float
    idle_left: bool
    idle_right: bool
    idle_base: bool
    confidence: float | None = None

    def idle(self, stream: str) -> bool:
        """Whether ``stream`` (``left``, ``right`` or ``base``) is wholly idle in the clip."""
        return bool(getattr(self, f"idle_{stream}"))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict, with the questions hidden in this clip under ``hidden``."""
        return {
            "clip_id": self.clip_id,
            "dataset": self.dataset,
            "task": self.task,
            "episode_index": self.episode_index,
            "start_s": self.start_s,
            "end_s": self.end_s,
            "idle": {s: self.idle(s) for s in _STREAMS},
            "hidden": sorted(hidden_questions(self), key=QUESTIONS.index),
            "confidence": self.confidence,
        }


#: The ``clips`` columns, which are :class:`ClipRecord`'s fields in order.
_CLIP_COLUMNS: tuple[str, ...] = tuple(f.name for f in fields(ClipRecord))


def hidden_questions(clip: ClipRecord) -> set[str]:
    """Questions not asked for a clip: a semantic one when its stream is wholly idle, ``time`` when all are."""
    hidden = {q for q, s in QUESTION_STREAM.items() if clip.idle(s)}
    if len(hidden) == len(QUESTION_STREAM):
        hidden.add("time")
    return hidden


# ---------------------------------------------------------------------------------------------- clips
def clip_windows(boundaries_s: Iterable[float], duration_s: float, config: ClipConfig) -> list[tuple[float, float]]:
    """Cut ``[0, duration_s)`` into clips of about ``config.clip_s``, at the given boundaries where possible.

    Args:
        boundaries_s: candidate cut times, seconds (row and phase boundaries); any order, outside ones ignored.
        duration_s: episode length, seconds (> 0).
        config: target, shortest and longest clip lengths.

    Returns:
        Contiguous ``(start_s, end_s)`` windows covering ``[0, duration_s)``. Each cut is the candidate
        nearest to ``start + clip_s`` within ``[start + min_clip_s, start + max_clip_s]``, else
        ``start + clip_s``; a tail shorter than ``min_clip_s`` joins the previous clip (an episode shorter
        than ``min_clip_s`` is one clip).
    """
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s must be positive, got {duration_s!r}")
    cuts = sorted({round(float(b), 6) for b in boundaries_s if 0.0 < b < duration_s})
    windows: list[tuple[float, float]] = []
    start = 0.0
    while duration_s - start > config.max_clip_s or (
        duration_s - start > config.clip_s and duration_s - start >= 2 * config.min_clip_s
    ):
        lo, hi, target = start + config.min_clip_s, start + config.max_clip_s, start + config.clip_s
        near = [c for c in cuts if lo <= c <= hi and duration_s - c >= config.min_clip_s]
        cut = min(near, key=lambda c: (abs(c - target), c)) if near else target
        if duration_s - cut < config.min_clip_s:
            break
        windows.append((start, cut))
        start = cut
    windows.append((start, float(duration_s)))
    return windows


def labelled_episodes(labels_dir: str | Path) -> list[int]:
    """Episode indices with a ``streams.json`` under ``labels_dir`` (``episode_{index:06d}/``), ascending."""
    root = Path(labels_dir)
    found = []
    for child in root.iterdir() if root.is_dir() else ():
        index = episode_index_of(child.name)
        if index is not None and (child / STREAMS_FILE).is_file():
            found.append(index)
    return sorted(found)


def _idle_in(rows: Sequence[RowRecord], start_s: float, end_s: float) -> bool:
    return all(r.kind == "idle" for r in rows if r.start_s < end_s and r.end_s > start_s)


def row_confidence(row: RowRecord | Mapping[str, Any]) -> float | None:
    """A row's ``confidence`` (a fraction in [0, 1]), or None where it is absent, null or not such a number."""
    value = row.get("confidence") if isinstance(row, Mapping) else getattr(row, "confidence", None)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
        return None
    return float(value)


def _least_confidence(rows: Iterable[RowRecord | Mapping[str, Any]], start_s: float, end_s: float) -> float | None:
    """The least confidence of the rows overlapping ``[start_s, end_s)`` (None: none known)."""
    known = [
        c
        for r in rows
        if (r["start_s"] if isinstance(r, Mapping) else r.start_s) < end_s
        and (r["end_s"] if isinstance(r, Mapping) else r.end_s) > start_s
        and (c := row_confidence(r)) is not None
    ]
    return min(known) if known else None


def build_clips(
    labels_dir: str | Path,
    *,
    dataset: str,
    tasks: Mapping[int, str],
    config: ClipConfig,
    episodes: Sequence[int] | None = None,
) -> list[ClipRecord]:
    """Cut every labelled episode into clips and flag the streams wholly idle in each.

    Args:
        labels_dir: the ``phaselabel label`` output folder.
        dataset: dataset name stored with each clip.
        tasks: task text per episode index (missing: empty).
        config: clip lengths.
        episodes: which episodes; ``None`` = every labelled one.

    Returns:
        Clips in episode then time order; ids are ``e{index:06d}c{k:03d}``.
    """
    from phaselabel.export.phases import read_phases
    from phaselabel.export.streams import read_streams

    root = Path(labels_dir)
    out: list[ClipRecord] = []
    for index in episodes if episodes is not None else labelled_episodes(root):
        folder = episode_dir(root, index)
        doc = read_streams(folder / "streams.json")
        rows = {name: doc.streams[name] for name in ("base", "left", "right")}
        cuts = [r.start_s for rs in rows.values() for r in rs]
        if (folder / "phases.json").is_file():
            cuts += [p.start_s for p in read_phases(folder / "phases.json").phases]
        duration = max((r.end_s for rs in rows.values() for r in rs), default=0.0)
        if duration <= 0:
            log.warning("episode %d: streams.json has no rows; no clips", index)
            continue
        for k, (start, end) in enumerate(clip_windows(cuts, duration, config)):
            out.append(
                ClipRecord(
                    clip_id=f"e{index:06d}c{k:03d}",
                    dataset=dataset,
                    task=tasks.get(index, ""),
                    episode_index=index,
                    start_s=round(start, 6),
                    end_s=round(end, 6),
                    idle_left=_idle_in(rows["left"], start, end),
                    idle_right=_idle_in(rows["right"], start, end),
                    idle_base=_idle_in(rows["base"], start, end),
                    confidence=_least_confidence([r for rs in rows.values() for r in rs], start, end),
                )
            )
    return out


@dataclass(frozen=True, kw_only=True)
class EpisodeRows:
    """The original rows of one labelled episode, as the corrections replay them.

    Attributes:
        episode_index: the episode.
        fps: its frame rate, Hz.
        n_frames: its number of frames.
        streams: per stream (``base``, ``left``, ``right``), the rows as in ``streams.json`` (dicts).
        objects: the object inventory: every object name the rows use, then the names of the file's
            top-level ``objects`` list (``{"name", "synonyms"}``) when it has one, each once, with its synonyms.
    """

    episode_index: int
    fps: float
    n_frames: int
    streams: dict[str, list[dict[str, Any]]]
    objects: tuple[tuple[str, tuple[str, ...]], ...] = ()


def read_episode_rows(labels_dir: str | Path, index: int) -> EpisodeRows:
    """The :class:`EpisodeRows` of ``labels_dir/episode_XXXXXX/streams.json``.

    Raises:
        PhaselabelError: the file is missing or not a valid ``streams.json``.
    """
    doc = read_streams(episode_dir(Path(labels_dir), index) / STREAMS_FILE)
    dump = doc.model_dump(mode="json", exclude_unset=True)
    streams = {name: list(dump["streams"][name]) for name in _STREAMS}
    names: dict[str, tuple[str, ...]] = {}
    for rows in streams.values():
        for r in rows:
            if isinstance(r.get("object"), str) and r["object"]:
                names.setdefault(r["object"], ())
    listed = dump.get("objects")  # version 2: a typed field; earlier files may carry it as an extra
    for item in listed if isinstance(listed, list) else ():
        name = item.get("name") if isinstance(item, Mapping) else item if isinstance(item, str) else None
        if not isinstance(name, str) or not name:
            continue
        syn = item.get("synonyms") if isinstance(item, Mapping) else None
        synonyms = tuple(x for x in syn if isinstance(x, str)) if isinstance(syn, list) else ()
        names[name] = tuple(dict.fromkeys((*names.get(name, ()), *synonyms)))
    fps = float(dump.get("fps") or 0.0)
    if fps <= 0:
        raise PhaselabelError(f"episode {index}: streams.json has no fps; corrections need the frame rate")
    return EpisodeRows(
        episode_index=index,
        fps=fps,
        n_frames=int(dump.get("n_frames") or max((r["end_frame"] for rs in streams.values() for r in rs), default=0)),
        streams=streams,
        objects=tuple(names.items()),
    )


# ---------------------------------------------------------------------------------------------- storage
def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def _no_reviewer(reviewer_id: str) -> ReviewError:
    return ReviewError(f"no reviewer {reviewer_id!r} in this study", status=404)


def _check_reviewer_id(reviewer_id: str) -> None:
    if not isinstance(reviewer_id, str) or not _REVIEWER_ID.match(reviewer_id):
        raise ReviewError(
            f"reviewer id {reviewer_id!r} is not valid: use 1-64 letters, digits, '_', '-' or '.', "
            "starting with a letter or digit"
        )


class Study:
    """One review study in a SQLite database (WAL, synchronous commits): the only writer of that file.

    Args:
        db_path: the database file (created with its tables when missing; a layout-1 one is migrated).
        config: assignment rules for reviewers registered through this object.
        labels_dir: the labels folder the corrections apply to (default: the one the study was set up from,
            ``meta.labels_dir``).
    """

    def __init__(
        self, db_path: str | Path, *, config: StudyConfig | None = None, labels_dir: str | Path | None = None
    ) -> None:
        self.path = Path(db_path)
        self.config = config or StudyConfig()
        self._con = connect(self.path)
        self._lock = threading.Lock()
        self._clips: dict[str, ClipRecord] = {}
        self._labels_dir = Path(labels_dir) if labels_dir is not None else None
        self._originals: dict[int, EpisodeRows] = {}
        self._load_clips()

    # ------------------------------------------------------------------ plumbing
    def close(self) -> None:
        """Close the database connection."""
        with self._lock:
            self._con.close()

    def __enter__(self) -> Study:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
        with self._lock:
            self._con.execute("BEGIN IMMEDIATE")
            try:
                yield self._con
            except BaseException:
                self._con.execute("ROLLBACK")
                raise
            self._con.execute("COMMIT")

    def _read(self, sql: str, params: Sequence[object] = ()) -> list[dict[str, Any]]:
        with self._lock:
            cur = self._con.execute(sql, params)
            names = [d[0] for d in cur.description]
            return [dict(zip(names, row, strict=True)) for row in cur.fetchall()]

    def _load_clips(self) -> None:
        rows = self._read(f"SELECT {', '.join(_CLIP_COLUMNS)} FROM clips ORDER BY episode_index, start_s")
        self._clips = {
            str(r["clip_id"]): ClipRecord(**{**r, **{f"idle_{s}": bool(r[f"idle_{s}"]) for s in _STREAMS}})
            for r in rows
        }

    # ------------------------------------------------------------------ the labels corrected
    @property
    def labels_dir(self) -> Path:
        """The labels folder the corrections apply to.

        Raises:
            ReviewError: 409, neither given nor recorded in the study.
        """
        if self._labels_dir is not None:
            return self._labels_dir
        known = self.meta().get("labels_dir")
        if not known:
            raise ReviewError("the study records no labels folder; open it with labels_dir=", status=409)
        return Path(known)

    def set_labels_dir(self, labels_dir: str | Path) -> None:
        """Use ``labels_dir`` for the original rows from now on."""
        with self._lock:
            self._labels_dir = Path(labels_dir)
            self._originals.clear()

    def original(self, episode_index: int) -> EpisodeRows:
        """The episode's original rows (read once from the labels folder).

        Raises:
            ReviewError: 404, the episode has no clip in this study; 409, its ``streams.json`` cannot be read.
        """
        if episode_index not in {c.episode_index for c in self._clips.values()}:
            raise ReviewError(f"episode {episode_index} is not part of this study", status=404)
        with self._lock:
            cached = self._originals.get(episode_index)
        if cached is not None:
            return cached
        try:
            rows = read_episode_rows(self.labels_dir, episode_index)
        except PhaselabelError as exc:
            raise ReviewError(str(exc), status=409) from None
        with self._lock:
            self._originals[episode_index] = rows
        return rows

    def refresh_confidence(self) -> int:
        """Set every clip's confidence from the labels (a layout-1 study, or labels made again since).

        Returns:
            The number of clips whose confidence changed.
        """
        values: dict[str, float | None] = {}
        for c in self._clips.values():
            rows = self.original(c.episode_index)
            values[c.clip_id] = _least_confidence([r for rs in rows.streams.values() for r in rs], c.start_s, c.end_s)
        new = {k: v for k, v in values.items() if v != self._clips[k].confidence}
        if new:
            with self._write() as con:
                con.executemany("UPDATE clips SET confidence = ? WHERE clip_id = ?", [(v, k) for k, v in new.items()])
            self._load_clips()
        return len(new)

    # ------------------------------------------------------------------ set-up
    def meta(self) -> dict[str, str]:
        """The ``meta`` table as a dict."""
        return {str(r["key"]): str(r["value"]) for r in self._read("SELECT key, value FROM meta")}

    def set_up(self, clips: Sequence[ClipRecord], meta: Mapping[str, str]) -> bool:
        """Store the clips of a new study; a study that has clips already is kept as it is.

        Returns:
            True when the clips were stored, False when the database already held a study.
        """
        with self._write() as con:
            if con.execute("SELECT count(*) FROM clips").fetchone()[0]:
                return False
            con.executemany(
                f"INSERT INTO clips ({', '.join(_CLIP_COLUMNS)}) VALUES ({', '.join('?' * len(_CLIP_COLUMNS))})",
                [astuple(c) for c in clips],  # sqlite3 stores the idle bools as 0/1
            )
            con.executemany(
                "INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)",
                [*meta.items(), ("created_at", _now())],
            )
        self._load_clips()
        return True

    @property
    def clips(self) -> Mapping[str, ClipRecord]:
        """Every clip by id."""
        return self._clips

    def clip(self, clip_id: str) -> ClipRecord:
        """One clip.

        Raises:
            ReviewError: 404, no such clip.
        """
        try:
            return self._clips[clip_id]
        except KeyError:
            raise ReviewError(f"no clip {clip_id!r} in this study", status=404) from None

    # ------------------------------------------------------------------ reviewers
    def _seed_for(self, reviewer_id: str) -> int:
        if self.config.seed is None:
            return secrets.randbits(31)
        digest = hashlib.sha256(f"{self.config.seed}:{reviewer_id}".encode()).digest()
        return int.from_bytes(digest[:4], "big") >> 1

    def register(self, reviewer_id: str, *, name: str = "") -> dict[str, Any]:
        """Add a reviewer and assign clips, or return the existing one unchanged.

        The reviewer gets the ``episodes_per_reviewer`` episodes with the fewest reviewers so far (ties: lower
        index), in an order shuffled with the recorded seed.

        Raises:
            ReviewError: 422, the id is not valid; 409, the study has no clips yet.
        """
        _check_reviewer_id(reviewer_id)
        if len(name) > 200:
            raise ReviewError("reviewer name is longer than 200 characters")
        with self._write() as con:
            if con.execute("SELECT 1 FROM reviewers WHERE reviewer_id = ?", (reviewer_id,)).fetchone() is None:
                self._assign(con, reviewer_id, name)
        return self.reviewer(reviewer_id)

    def _assign(self, con: sqlite3.Connection, reviewer_id: str, name: str) -> None:
        """Insert a new reviewer with its seed and clip order (inside :meth:`register`'s transaction)."""
        if not self._clips:
            raise ReviewError("the study has no clips to review", status=409)
        seed = self._seed_for(reviewer_id)
        by_episode: dict[int, list[str]] = {}
        for c in self._clips.values():  # episode then time order
            by_episode.setdefault(c.episode_index, []).append(c.clip_id)
        coverage = dict.fromkeys(sorted(by_episode), 0)
        for ep, n in con.execute(
            "SELECT c.episode_index, count(DISTINCT a.reviewer_id) FROM assignments a "
            "JOIN clips c USING (clip_id) GROUP BY c.episode_index"
        ):
            coverage[int(ep)] = int(n)
        take = self.config.episodes_per_reviewer or len(coverage)
        chosen = sorted(coverage, key=lambda ep: (coverage[ep], ep))[:take]
        full = [ep for ep in chosen if coverage[ep] >= self.config.reviewers_per_episode]
        if full:
            log.warning(
                "reviewer %s gets episode(s) %s that already have %d reviewers: every episode is covered",
                reviewer_id,
                full,
                self.config.reviewers_per_episode,
            )
        rng = random.Random(seed)
        rng.shuffle(chosen)
        order: list[str] = []
        for ep in chosen:
            ids = list(by_episode[ep])
            if self.config.shuffle_clips:
                rng.shuffle(ids)
            order.extend(ids)
        if self.config.order == "confidence":  # least confident first, unknown last, ties as shuffled
            rank = {cid: k for k, cid in enumerate(order)}

            def doubt(cid: str) -> tuple[bool, float, int]:
                conf = self._clips[cid].confidence
                return (conf is None, 0.0 if conf is None else conf, rank[cid])

            order.sort(key=doubt)
        # clips two reviewers disagree on and nobody else could take yet: this reviewer's first
        waiting = [
            str(r[0])
            for r in con.execute(
                "SELECT clip_id, min(created_at) FROM conflicts WHERE assigned_to IS NULL "
                "GROUP BY clip_id ORDER BY min(created_at), clip_id"
            )
        ]
        order = [*waiting, *(cid for cid in order if cid not in waiting)]
        con.execute(
            "INSERT INTO reviewers (reviewer_id, name, seed, created_at, clip_order) VALUES (?, ?, ?, ?, ?)",
            (reviewer_id, name, seed, _now(), self.config.order),
        )
        con.executemany(
            "INSERT INTO assignments (reviewer_id, clip_id, position) VALUES (?, ?, ?)",
            [(reviewer_id, cid, pos) for pos, cid in enumerate(order)],
        )
        if waiting:
            con.execute(
                f"UPDATE conflicts SET assigned_to = ? WHERE assigned_to IS NULL AND clip_id IN "
                f"({', '.join('?' * len(waiting))})",
                (reviewer_id, *waiting),
            )
            log.info("reviewer %s takes the disputed clips %s first", reviewer_id, waiting)
        log.info(
            "reviewer %s: %d clips of episodes %s (seed %d, %s order)",
            reviewer_id,
            len(order),
            chosen,
            seed,
            self.config.order,
        )

    def reviewer(self, reviewer_id: str) -> dict[str, Any]:
        """A reviewer's record: id, name, profile (``None`` until answered), seed and ``n_clips``.

        Raises:
            ReviewError: 404, unknown reviewer.
        """
        rows = self._read("SELECT * FROM reviewers WHERE reviewer_id = ?", (reviewer_id,))
        if not rows:
            raise _no_reviewer(reviewer_id)
        r = rows[0]
        profile_keys = ("robotics_experience", "annotation_experience", "dataset_familiarity")
        n = self._read("SELECT count(*) AS n FROM assignments WHERE reviewer_id = ?", (reviewer_id,))[0]["n"]
        return {
            "reviewer_id": r["reviewer_id"],
            "name": r["name"],
            "profile": {k: r[k] for k in profile_keys} if all(r[k] is not None for k in profile_keys) else None,
            "seed": r["seed"],
            "created_at": r["created_at"],
            "clip_order": r["clip_order"],
            "n_clips": n,
        }

    def set_profile(
        self, reviewer_id: str, *, robotics_experience: str, annotation_experience: str, dataset_familiarity: str
    ) -> dict[str, Any]:
        """Store a reviewer's profile answers (one of the schema's levels each).

        Raises:
            ReviewError: 404, unknown reviewer; 422, a value outside its levels.
        """
        for field, value, allowed in (
            ("robotics_experience", robotics_experience, EXPERIENCE_LEVELS),
            ("annotation_experience", annotation_experience, EXPERIENCE_LEVELS),
            ("dataset_familiarity", dataset_familiarity, FAMILIARITY),
        ):
            if value not in allowed:
                raise ReviewError(f"{field} must be one of {', '.join(allowed)}, got {value!r}")
        with self._write() as con:
            cur = con.execute(
                "UPDATE reviewers SET robotics_experience = ?, annotation_experience = ?, dataset_familiarity = ? "
                "WHERE reviewer_id = ?",
                (robotics_experience, annotation_experience, dataset_familiarity, reviewer_id),
            )
            if cur.rowcount == 0:
                raise _no_reviewer(reviewer_id)
        return self.reviewer(reviewer_id)

    def assignments(self, reviewer_id: str) -> list[dict[str, Any]]:
        """The reviewer's clips in order: each clip's dict with ``position``, ``answered`` (asked questions
        answered) and ``n_questions`` (questions asked).

        Raises:
            ReviewError: 404, unknown reviewer.
        """
        self.reviewer(reviewer_id)
        rows = self._read(
            "SELECT a.clip_id, a.position, count(ans.question) AS answered FROM assignments a "
            "LEFT JOIN answers ans ON ans.reviewer_id = a.reviewer_id AND ans.clip_id = a.clip_id "
            "AND ans.answer != 'not_applicable' WHERE a.reviewer_id = ? GROUP BY a.clip_id, a.position "
            "ORDER BY a.position",
            (reviewer_id,),
        )
        disputed: dict[str, list[str]] = {}
        for c in self._read("SELECT clip_id, stream FROM conflicts WHERE assigned_to = ?", (reviewer_id,)):
            disputed.setdefault(str(c["clip_id"]), []).append(str(c["stream"]))
        out = []
        for r in rows:
            clip = self._clips[str(r["clip_id"])]
            out.append(
                {
                    **clip.to_dict(),
                    "position": r["position"],
                    "answered": int(r["answered"]),
                    "n_questions": len(QUESTIONS) - len(hidden_questions(clip)),
                    "disputed": sorted(disputed.get(clip.clip_id, []), key=_STREAMS.index),
                }
            )
        return out

    def handed(self, reviewer_id: str) -> list[dict[str, Any]]:
        """The disputed clips handed to the reviewer, in their order: ``clip_id``, ``position``, ``disputed``
        (the streams, in stream order) and ``answered`` (asked questions answered); what an open page polls
        for, small whatever the study's size.

        Raises:
            ReviewError: 404, unknown reviewer.
        """
        self.reviewer(reviewer_id)
        rows = self._read(
            "SELECT c.clip_id, c.stream, a.position, (SELECT count(*) FROM answers ans WHERE ans.reviewer_id = "
            "c.assigned_to AND ans.clip_id = c.clip_id AND ans.answer != 'not_applicable') AS answered "
            "FROM conflicts c JOIN assignments a ON a.reviewer_id = c.assigned_to AND a.clip_id = c.clip_id "
            "WHERE c.assigned_to = ? ORDER BY a.position",
            (reviewer_id,),
        )
        out: dict[str, dict[str, Any]] = {}
        for r in rows:
            item = out.setdefault(
                str(r["clip_id"]),
                {"clip_id": str(r["clip_id"]), "position": r["position"], "disputed": [], "answered": r["answered"]},
            )
            item["disputed"].append(str(r["stream"]))
        for item in out.values():
            item["disputed"] = sorted(set(item["disputed"]), key=_STREAMS.index)
        return list(out.values())

    # ------------------------------------------------------------------ answers
    def _assigned(self, con: sqlite3.Connection, reviewer_id: str, clip_id: str) -> None:
        if con.execute("SELECT 1 FROM reviewers WHERE reviewer_id = ?", (reviewer_id,)).fetchone() is None:
            raise _no_reviewer(reviewer_id)
        if (
            con.execute(
                "SELECT 1 FROM assignments WHERE reviewer_id = ? AND clip_id = ?", (reviewer_id, clip_id)
            ).fetchone()
            is None
        ):
            raise ReviewError(f"clip {clip_id!r} is not assigned to reviewer {reviewer_id!r}", status=404)

    def save_answers(
        self, reviewer_id: str, clip_id: str, answers: Mapping[str, str], *, client_id: str | None = None
    ) -> dict[str, str]:
        """Store (insert or update) a reviewer's answers to a clip, in one transaction.

        Hidden questions are recorded as ``not_applicable`` (and may only be answered so). Answering nothing
        just records the hidden ones.

        Args:
            reviewer_id: the reviewer.
            clip_id: a clip assigned to the reviewer.
            answers: question -> answer.
            client_id: the browser's idempotency key of this write.

        Returns:
            Every answer of the reviewer to the clip after the write.

        Raises:
            ReviewError: 404, unknown reviewer or clip, or a clip not assigned to the reviewer; 422, an unknown
                question or answer, or a hidden question answered / a visible one answered ``not_applicable``.
        """
        clip = self.clip(clip_id)
        hidden = hidden_questions(clip)
        for q, a in answers.items():
            if q not in QUESTIONS:
                raise ReviewError(f"unknown question {q!r}; questions are {', '.join(QUESTIONS)}")
            if a not in ANSWERS:
                raise ReviewError(f"unknown answer {a!r} to {q!r}; answers are {', '.join(ANSWERS)}")
            if (q in hidden) != (a == "not_applicable"):
                why = "is not asked in this clip" if q in hidden else "is asked in this clip"
                raise ReviewError(f"question {q!r} {why}; answer {a!r} is not allowed for it")
        now = _now()
        with self._write() as con:
            self._assigned(con, reviewer_id, clip_id)
            con.executemany(
                "INSERT INTO answers (reviewer_id, clip_id, question, answer, answered_at, client_id) "
                "VALUES (?, ?, ?, 'not_applicable', ?, ?) ON CONFLICT DO NOTHING",
                [(reviewer_id, clip_id, q, now, client_id) for q in sorted(hidden)],
            )
            con.executemany(
                "INSERT INTO answers (reviewer_id, clip_id, question, answer, answered_at, client_id) "
                "VALUES (?, ?, ?, ?, ?, ?) ON CONFLICT (reviewer_id, clip_id, question) DO UPDATE SET "
                "answer = excluded.answer, answered_at = excluded.answered_at, client_id = excluded.client_id",
                [(reviewer_id, clip_id, q, a, now, client_id) for q, a in answers.items() if q not in hidden],
            )
        return self.answers(reviewer_id, clip_id)

    def answers(self, reviewer_id: str, clip_id: str) -> dict[str, str]:
        """A reviewer's stored answers to one clip, question -> answer."""
        rows = self._read(
            "SELECT question, answer FROM answers WHERE reviewer_id = ? AND clip_id = ?", (reviewer_id, clip_id)
        )
        return {str(r["question"]): str(r["answer"]) for r in rows}

    def all_answers(self) -> list[dict[str, Any]]:
        """Every answer joined with its clip and the reviewer's profile, ordered by reviewer, position, question."""
        rows = self._read(
            "SELECT ans.reviewer_id, r.name, r.robotics_experience, r.annotation_experience, r.dataset_familiarity, "
            "r.seed, a.position, ans.clip_id, c.dataset, c.task, c.episode_index, c.start_s, c.end_s, "
            "ans.question, ans.answer, ans.answered_at, ans.client_id FROM answers ans "
            "JOIN assignments a USING (reviewer_id, clip_id) JOIN clips c USING (clip_id) "
            "JOIN reviewers r USING (reviewer_id)"
        )
        order = {q: i for i, q in enumerate(QUESTIONS)}
        rows.sort(key=lambda r: (r["reviewer_id"], r["position"], order[r["question"]]))
        return rows

    # ------------------------------------------------------------------ corrections
    def _entries(
        self, con: sqlite3.Connection, *, episode_index: int, reviewer_id: str | None = None
    ) -> list[CorrectionEntry]:
        sql = "SELECT * FROM corrections WHERE episode_index = ?"
        params: list[object] = [episode_index]
        if reviewer_id is not None:
            sql += " AND reviewer_id = ?"
            params.append(reviewer_id)
        cur = con.execute(sql + " ORDER BY seq", params)
        names = [d[0] for d in cur.description]
        return [CorrectionEntry.from_row(dict(zip(names, row, strict=True))) for row in cur.fetchall()]

    def corrections(self, reviewer_id: str | None = None, episode_index: int | None = None) -> list[CorrectionEntry]:
        """Log entries in ``seq`` order, of one reviewer and/or one episode (``None``: every one)."""
        sql, params = "SELECT * FROM corrections WHERE 1 = 1", list[object]()
        if reviewer_id is not None:
            sql, params = sql + " AND reviewer_id = ?", [*params, reviewer_id]
        if episode_index is not None:
            sql, params = sql + " AND episode_index = ?", [*params, episode_index]
        return [CorrectionEntry.from_row(r) for r in self._read(sql + " ORDER BY seq", params)]

    def corrected(self, reviewer_id: str, episode_index: int) -> Replay:
        """A reviewer's corrected rows of an episode: :func:`~phaselabel.review.corrections.replay` of the log.

        Raises:
            ReviewError: 404, unknown reviewer or an episode outside the study.
        """
        self.reviewer(reviewer_id)
        rows = self.original(episode_index)
        entries = self.corrections(reviewer_id, episode_index)
        return replay(rows.streams, entries, fps=rows.fps, reviewer_id=reviewer_id)

    def append_correction(
        self,
        reviewer_id: str,
        clip_id: str,
        *,
        stream: str,
        row_index: int | None,
        action: str,
        payload: Mapping[str, Any],
        client_id: str,
        expect: tuple[int, int] | None = None,
    ) -> dict[str, Any]:
        """Append one correction to the log, once: a ``client_id`` the reviewer already sent is not stored again.

        The action is checked against the reviewer's corrected rows as the log leaves them (so the log
        only ever holds actions that applied); then the corrected stream is compared with the other
        reviewers' (module docstring) in the same transaction.

        Args:
            reviewer_id: the reviewer.
            clip_id: the clip the action was made in (assigned to the reviewer); it names the episode.
            stream: ``base``, ``left`` or ``right``.
            row_index: the row acted on (index in the reviewer's corrected rows); ``None`` for undo/redo.
            action: one of :data:`~phaselabel.review.schema.CORRECTION_ACTIONS`.
            payload: the action's payload (:mod:`phaselabel.review.corrections`).
            client_id: the page's idempotency key of this action.
            expect: the ``(start_frame, end_frame)`` the page showed for the row; another range is a 409.

        Returns:
            ``{"entry": …, "duplicate": bool, "conflicts": [new conflicts]}``.

        Raises:
            ReviewError: 404, unknown reviewer or clip, or a clip not assigned to the reviewer; 409, the row
                is not the one the page showed, or undo/redo names another change than the latest; 422, an
                unknown action or stream, or an action that does not apply.
        """
        clip = self.clip(clip_id)
        if action not in CORRECTION_ACTIONS:
            raise ReviewError(f"unknown action {action!r}; actions are {', '.join(CORRECTION_ACTIONS)}")
        if stream not in _STREAMS:
            raise ReviewError(f"unknown stream {stream!r}; streams are {', '.join(_STREAMS)}")
        if not client_id or len(client_id) > 128:
            raise ReviewError("client_id must be 1-128 characters")
        rows = self.original(clip.episode_index)
        with self._write() as con:
            cur = con.execute(
                "SELECT * FROM corrections WHERE reviewer_id = ? AND client_id = ?", (reviewer_id, client_id)
            )
            known = cur.fetchone()
            if known is not None:
                names = [d[0] for d in cur.description]
                entry = CorrectionEntry.from_row(dict(zip(names, known, strict=True)))
                return {"entry": entry.to_dict(), "duplicate": True, "conflicts": []}
            self._assigned(con, reviewer_id, clip_id)
            mine = self._entries(con, episode_index=clip.episode_index, reviewer_id=reviewer_id)
            state = replay(rows.streams, mine, fps=rows.fps, reviewer_id=reviewer_id)
            if action in ("undo", "redo"):
                stack = state.done if action == "undo" else state.undone
                if not stack:
                    raise ReviewError(f"nothing to {action}", status=409)
                if payload.get("target") != stack[-1] or set(payload) != {"target"}:
                    raise ReviewError(
                        f"{action} must name the latest change ({stack[-1]!r}), got {dict(payload)!r}", status=409
                    )
                row_index = None
            else:
                current = state.streams[stream]
                if expect is not None:
                    shown = current[row_index] if row_index is not None and 0 <= row_index < len(current) else None
                    if shown is None or (shown["start_frame"], shown["end_frame"]) != tuple(expect):
                        raise ReviewError(
                            f"{stream} row {row_index} is not the row the page showed ({expect[0]}, {expect[1]}): "
                            "the corrections changed elsewhere; reload the page",
                            status=409,
                        )
                try:
                    apply_edit(current, action, row_index, payload, stream=stream, fps=rows.fps)
                except CorrectionError as exc:
                    raise ReviewError(exc.message, status=exc.status) from None
            now = _now()
            cur = con.execute(
                "INSERT INTO corrections (reviewer_id, episode_index, stream, row_index, action, payload, clip_id, "
                "created_at, client_id) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    reviewer_id,
                    clip.episode_index,
                    stream,
                    row_index,
                    action,
                    json.dumps(dict(payload), sort_keys=True),
                    clip_id,
                    now,
                    client_id,
                ),
            )
            entry = CorrectionEntry(
                seq=int(cur.lastrowid or 0),
                reviewer_id=reviewer_id,
                episode_index=clip.episode_index,
                stream=stream,
                row_index=row_index,
                action=action,
                payload=dict(payload),
                client_id=client_id,
                created_at=now,
                clip_id=clip_id,
            )
            conflicts = self._find_conflicts(con, rows, reviewer_id, stream, [*mine, entry], now)
        return {"entry": entry.to_dict(), "duplicate": False, "conflicts": conflicts}

    def _find_conflicts(
        self,
        con: sqlite3.Connection,
        rows: EpisodeRows,
        reviewer_id: str,
        stream: str,
        mine: Sequence[CorrectionEntry],
        now: str,
    ) -> list[dict[str, Any]]:
        """Record (and hand to a third reviewer) the clips where the reviewer's ``stream`` now disagrees."""
        state = replay(rows.streams, mine, fps=rows.fps, reviewer_id=reviewer_id)
        if stream not in state.edited_streams:
            return []
        others: dict[str, list[CorrectionEntry]] = {}
        for e in self._entries(con, episode_index=rows.episode_index):
            if e.reviewer_id != reviewer_id:
                others.setdefault(e.reviewer_id, []).append(e)
        clips = [c for c in self._clips.values() if c.episode_index == rows.episode_index]
        known = {
            str(r[0])
            for r in con.execute(
                "SELECT clip_id FROM conflicts WHERE episode_index = ? AND stream = ?", (rows.episode_index, stream)
            )
        }
        found: list[dict[str, Any]] = []
        for other, entries in sorted(others.items()):
            theirs = replay(rows.streams, entries, fps=rows.fps, reviewer_id=other)
            if stream not in theirs.edited_streams:
                continue
            for c in clips:
                if c.clip_id in known:
                    continue
                why = disagreement(
                    state.streams[stream],
                    theirs.streams[stream],
                    start_s=c.start_s,
                    end_s=c.end_s,
                    tolerance_s=self.config.conflict_tolerance_s,
                )
                if why is None:
                    continue
                pair = sorted((reviewer_id, other))
                third = self._hand_over(con, c.clip_id, pair)
                con.execute(
                    "INSERT INTO conflicts (clip_id, stream, episode_index, reviewers, assigned_to, created_at) "
                    "VALUES (?, ?, ?, ?, ?, ?)",
                    (c.clip_id, stream, rows.episode_index, json.dumps(pair), third, now),
                )
                known.add(c.clip_id)
                log.info("clip %s, %s: %s and %s disagree (%s); handed to %s", c.clip_id, stream, *pair, why, third)
                found.append(
                    {"clip_id": c.clip_id, "stream": stream, "reviewers": pair, "assigned_to": third, "why": why}
                )
        return found

    def _hand_over(self, con: sqlite3.Connection, clip_id: str, pair: Sequence[str]) -> str | None:
        """Give a disputed clip to a reviewer who has not seen it (module docstring); None when nobody can take it."""
        seen = {
            str(r[0])
            for r in con.execute(
                "SELECT reviewer_id FROM answers WHERE clip_id = ? UNION SELECT reviewer_id FROM corrections "
                "WHERE clip_id = ?",
                (clip_id, clip_id),
            )
        }
        assigned = {str(r[0]) for r in con.execute("SELECT reviewer_id FROM assignments WHERE clip_id = ?", (clip_id,))}
        load = {
            str(r[0]): int(r[1])
            for r in con.execute(
                "SELECT r.reviewer_id, count(a.clip_id) FROM reviewers r LEFT JOIN assignments a USING (reviewer_id) "
                "GROUP BY r.reviewer_id"
            )
        }
        free = [rid for rid in load if rid not in pair and rid not in seen]
        if not free:
            return None
        third = min(free, key=lambda rid: (rid not in assigned, load[rid], rid))
        first = con.execute("SELECT min(position) FROM assignments WHERE reviewer_id = ?", (third,)).fetchone()[0]
        front = (int(first) if first is not None else 0) - 1
        if third in assigned:
            con.execute(
                "UPDATE assignments SET position = ? WHERE reviewer_id = ? AND clip_id = ?", (front, third, clip_id)
            )
        else:
            con.execute(
                "INSERT INTO assignments (reviewer_id, clip_id, position) VALUES (?, ?, ?)", (third, clip_id, front)
            )
        return third

    def conflicts(self) -> list[dict[str, Any]]:
        """Every disputed (clip, stream): ``clip_id``, ``stream``, ``episode_index``, ``reviewers`` (the two who
        disagree), ``assigned_to`` (None while nobody could take it) and ``created_at``, oldest first."""
        rows = self._read("SELECT * FROM conflicts ORDER BY created_at, clip_id, stream")
        return [{**r, "reviewers": json.loads(r["reviewers"])} for r in rows]

    def seen(self, reviewer_id: str, clip_id: str) -> bool:
        """Whether the reviewer has answered or corrected anything on the clip."""
        rows = self._read(
            "SELECT 1 FROM answers WHERE reviewer_id = ? AND clip_id = ? UNION "
            "SELECT 1 FROM corrections WHERE reviewer_id = ? AND clip_id = ?",
            (reviewer_id, clip_id, reviewer_id, clip_id),
        )
        return bool(rows)

    def check(self) -> list[str]:
        """Consistency problems of the database (empty when it is sound): SQLite's integrity and foreign keys."""
        problems: list[str] = []
        with self._lock:
            ok = self._con.execute("PRAGMA integrity_check").fetchone()[0]
            if ok != "ok":
                problems.append(f"integrity_check: {ok}")
            problems += [f"foreign key: {tuple(r)}" for r in self._con.execute("PRAGMA foreign_key_check")]
        return problems


def meta_for(*, labels_dir: Path, dataset: str, clip_config: ClipConfig) -> dict[str, str]:
    """The ``meta`` entries of a new study: where its labels came from and how clips were cut."""
    return {
        "labels_dir": str(labels_dir.resolve()),
        "dataset": dataset,
        "clip_config": json.dumps(asdict(clip_config)),
    }
