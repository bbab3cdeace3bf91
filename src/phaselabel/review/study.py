"""Review study set-up and storage: clips cut from labelled episodes, reviewers, assignments and answers.

A *clip* is a time window of one labelled episode, cut at row boundaries where possible
(:func:`clip_windows`). A *study* lives in one SQLite file (:mod:`phaselabel.review.schema`): the clips,
the reviewers with their profile and shuffle seed, which clips each reviewer sees in which order, and
one answer per (reviewer, clip, question). :class:`Study` is the only writer; every method is safe to
call from several threads.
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
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import asdict, astuple, dataclass, fields
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Any

from phaselabel.errors import ConfigError, PhaselabelError
from phaselabel.layout import STREAMS_FILE, episode_dir, episode_index_of
from phaselabel.review.schema import ANSWERS, EXPERIENCE_LEVELS, FAMILIARITY, QUESTIONS, connect

if TYPE_CHECKING:
    from phaselabel.export.streams import RowRecord

__all__ = [
    "QUESTION_STREAM",
    "ClipConfig",
    "ClipRecord",
    "ReviewError",
    "Study",
    "StudyConfig",
    "build_clips",
    "clip_windows",
    "hidden_questions",
    "labelled_episodes",
    "meta_for",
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
    """

    reviewers_per_episode: int = 3
    episodes_per_reviewer: int | None = None
    shuffle_clips: bool = False
    seed: int | None = None

    def __post_init__(self) -> None:
        if isinstance(self.reviewers_per_episode, bool) or self.reviewers_per_episode < 1:
            raise ConfigError(f"StudyConfig.reviewers_per_episode must be >= 1, got {self.reviewers_per_episode!r}")
        if self.episodes_per_reviewer is not None and self.episodes_per_reviewer < 1:
            raise ConfigError(
                f"StudyConfig.episodes_per_reviewer must be >= 1 or None, got {self.episodes_per_reviewer!r}"
            )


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
                )
            )
    return out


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
        db_path: the database file (created with its tables when missing).
        config: assignment rules for reviewers registered through this object.
    """

    def __init__(self, db_path: str | Path, *, config: StudyConfig | None = None) -> None:
        self.path = Path(db_path)
        self.config = config or StudyConfig()
        self._con = connect(self.path)
        self._lock = threading.Lock()
        self._clips: dict[str, ClipRecord] = {}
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
        con.execute(
            "INSERT INTO reviewers (reviewer_id, name, seed, created_at) VALUES (?, ?, ?, ?)",
            (reviewer_id, name, seed, _now()),
        )
        con.executemany(
            "INSERT INTO assignments (reviewer_id, clip_id, position) VALUES (?, ?, ?)",
            [(reviewer_id, cid, pos) for pos, cid in enumerate(order)],
        )
        log.info("reviewer %s: %d clips of episodes %s (seed %d)", reviewer_id, len(order), chosen, seed)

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
        out = []
        for r in rows:
            clip = self._clips[str(r["clip_id"])]
            out.append(
                {
                    **clip.to_dict(),
                    "position": r["position"],
                    "answered": int(r["answered"]),
                    "n_questions": len(QUESTIONS) - len(hidden_questions(clip)),
                }
            )
        return out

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
