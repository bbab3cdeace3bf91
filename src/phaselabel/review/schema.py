"""The review database layout (design §5): one SQLite file shared by the review app and ``review-stats``.

Tables:

``meta``
    ``key``/``value`` text pairs: ``schema_version``, ``labels_dir``, ``dataset``, ``created_at``, ...
``clips``
    One review clip: a time window of one labelled episode. ``dataset`` names the (task) dataset the
    episode comes from, ``task`` its task text, ``episode_index`` the episode inside that dataset.
    ``idle_left``/``idle_right``/``idle_base`` are 1 when that stream is wholly idle inside the clip;
    they drive the exclusion rules (a semantic question is not asked for an idle stream; the time
    question only when all three are idle).
``reviewers``
    One reviewer with the profile answered before the first clip (``NULL`` until answered):
    ``robotics_experience`` and ``annotation_experience`` are one of :data:`EXPERIENCE_LEVELS`,
    ``dataset_familiarity`` one of :data:`FAMILIARITY`. ``seed`` is the shuffle seed of the
    reviewer's task order.
``assignments``
    Which clips a reviewer sees and in which order (``position`` from 0).
``answers``
    One answer per (reviewer, clip, question); re-answering updates the row. ``question`` is one of
    :data:`QUESTIONS`, ``answer`` one of :data:`ANSWERS` (``not_applicable`` is recorded by the app
    for a hidden question). ``answered_at`` is ISO 8601 UTC; ``client_id`` is the browser's
    idempotency key of the last write.
"""

from __future__ import annotations

import os
import sqlite3
from pathlib import Path

__all__ = [
    "ANSWERS",
    "EXPERIENCE_LEVELS",
    "FAMILIARITY",
    "QUESTIONS",
    "REVIEW_SCHEMA_VERSION",
    "connect",
]

#: Layout version, stored in ``PRAGMA user_version`` and in ``meta.schema_version``.
REVIEW_SCHEMA_VERSION = 1

#: The four review questions, in the order the page shows them.
QUESTIONS: tuple[str, ...] = ("time", "left", "right", "base")

#: Possible answers; ``not_applicable`` marks a question hidden because its stream is wholly idle.
ANSWERS: tuple[str, ...] = ("fair", "not_fair", "cannot_judge", "not_applicable")

#: Self-reported robotics / annotation experience.
EXPERIENCE_LEVELS: tuple[str, ...] = ("none", "some", "regular")

#: Self-reported familiarity with the dataset under review.
FAMILIARITY: tuple[str, ...] = ("no", "yes")

_DDL = f"""
CREATE TABLE IF NOT EXISTS meta (
    key TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS clips (
    clip_id TEXT PRIMARY KEY,
    dataset TEXT NOT NULL DEFAULT '',
    task TEXT NOT NULL DEFAULT '',
    episode_index INTEGER NOT NULL,
    start_s REAL NOT NULL,
    end_s REAL NOT NULL CHECK (end_s > start_s),
    idle_left INTEGER NOT NULL CHECK (idle_left IN (0, 1)),
    idle_right INTEGER NOT NULL CHECK (idle_right IN (0, 1)),
    idle_base INTEGER NOT NULL CHECK (idle_base IN (0, 1))
);
CREATE TABLE IF NOT EXISTS reviewers (
    reviewer_id TEXT PRIMARY KEY,
    name TEXT NOT NULL DEFAULT '',
    robotics_experience TEXT CHECK (robotics_experience IN {EXPERIENCE_LEVELS}),
    annotation_experience TEXT CHECK (annotation_experience IN {EXPERIENCE_LEVELS}),
    dataset_familiarity TEXT CHECK (dataset_familiarity IN {FAMILIARITY}),
    seed INTEGER NOT NULL,
    created_at TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS assignments (
    reviewer_id TEXT NOT NULL REFERENCES reviewers (reviewer_id),
    clip_id TEXT NOT NULL REFERENCES clips (clip_id),
    position INTEGER NOT NULL,
    PRIMARY KEY (reviewer_id, clip_id)
);
CREATE TABLE IF NOT EXISTS answers (
    reviewer_id TEXT NOT NULL,
    clip_id TEXT NOT NULL,
    question TEXT NOT NULL CHECK (question IN {QUESTIONS}),
    answer TEXT NOT NULL CHECK (answer IN {ANSWERS}),
    answered_at TEXT NOT NULL,
    client_id TEXT,
    PRIMARY KEY (reviewer_id, clip_id, question),
    FOREIGN KEY (reviewer_id, clip_id) REFERENCES assignments (reviewer_id, clip_id)
);
CREATE INDEX IF NOT EXISTS answers_by_clip ON answers (clip_id);
"""


def connect(path: str | os.PathLike[str], *, create: bool = True, timeout_s: float = 30.0) -> sqlite3.Connection:
    """Open (and with ``create`` lay out) a review database in WAL mode with foreign keys on.

    Args:
        path: the SQLite file.
        create: create the file and tables when missing; otherwise a missing file is an error.
        timeout_s: how long a writer waits for another one's lock, seconds.

    Raises:
        FileNotFoundError: ``create`` is false and the file does not exist.
        sqlite3.DatabaseError: the file is not a review database of this layout version.
    """
    p = Path(path)
    if not create and not p.is_file():
        raise FileNotFoundError(f"review database {p} does not exist")
    if create:
        p.parent.mkdir(parents=True, exist_ok=True)
    con = sqlite3.connect(p, timeout=timeout_s, isolation_level=None, check_same_thread=False)
    con.execute("PRAGMA journal_mode=WAL")
    con.execute("PRAGMA synchronous=FULL")
    con.execute("PRAGMA foreign_keys=ON")
    version = int(con.execute("PRAGMA user_version").fetchone()[0])
    has_tables = con.execute("SELECT count(*) FROM sqlite_master WHERE name='answers'").fetchone()[0] > 0
    if has_tables and version != REVIEW_SCHEMA_VERSION:
        con.close()
        raise sqlite3.DatabaseError(
            f"{p}: review database layout {version}, this phaselabel reads {REVIEW_SCHEMA_VERSION}"
        )
    if not has_tables:
        if not create:
            con.close()
            raise sqlite3.DatabaseError(f"{p} is not a phaselabel review database (no answers table)")
        con.executescript("BEGIN;" + _DDL + "COMMIT;")
        con.execute(f"PRAGMA user_version={REVIEW_SCHEMA_VERSION}")
        con.execute(
            "INSERT OR IGNORE INTO meta (key, value) VALUES ('schema_version', ?)", (str(REVIEW_SCHEMA_VERSION),)
        )
    return con
