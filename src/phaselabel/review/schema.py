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
``corrections`` (layout 2)
    The append-only log of row corrections made on the page: one entry per action, never updated or
    deleted (triggers refuse both). ``seq`` orders the log; ``reviewer_id``, ``episode_index``, ``stream``,
    ``row_index`` (the row acted on, its index in the reviewer's corrected rows of the stream at that
    moment; ``NULL`` for ``undo``/``redo``), ``action`` (one of :data:`CORRECTION_ACTIONS`), ``payload``
    (JSON, see :mod:`phaselabel.review.corrections`), ``clip_id`` (the clip it was made in),
    ``created_at`` (ISO 8601 UTC) and ``client_id``, the page's idempotency key: a resent entry with a
    known ``(reviewer_id, client_id)`` is not stored twice.
``conflicts`` (layout 2)
    A clip on which two reviewers' corrected rows of a stream disagree, with the reviewer it was handed to
    (``assigned_to``; ``NULL`` until some reviewer who has not seen it exists). One per (clip, stream).

``clips.confidence`` (layout 2) is the least row confidence over the clip's rows (``NULL``: unknown) and
``reviewers.clip_order`` the order the reviewer's clips were given in (``shuffled`` or ``confidence``).
A layout-1 database is migrated in place on first open: its tables and answers are kept, the new
columns and tables are added.
"""

from __future__ import annotations

import os
import sqlite3
from pathlib import Path

__all__ = [
    "ANSWERS",
    "CLIP_ORDERS",
    "CORRECTION_ACTIONS",
    "EXPERIENCE_LEVELS",
    "FAMILIARITY",
    "QUESTIONS",
    "REVIEW_SCHEMA_VERSION",
    "connect",
]

#: Layout version, stored in ``PRAGMA user_version`` and in ``meta.schema_version``.
REVIEW_SCHEMA_VERSION = 2

#: The four review questions, in the order the page shows them.
QUESTIONS: tuple[str, ...] = ("time", "left", "right", "base")

#: Possible answers; ``not_applicable`` marks a question hidden because its stream is wholly idle.
ANSWERS: tuple[str, ...] = ("fair", "not_fair", "cannot_judge", "not_applicable")

#: Self-reported robotics / annotation experience.
EXPERIENCE_LEVELS: tuple[str, ...] = ("none", "some", "regular")

#: Self-reported familiarity with the dataset under review.
FAMILIARITY: tuple[str, ...] = ("no", "yes")

#: Actions of the corrections log (their payloads: :mod:`phaselabel.review.corrections`).
CORRECTION_ACTIONS: tuple[str, ...] = ("move_start", "move_end", "set", "split", "merge", "mark", "undo", "redo")

#: Orders a reviewer's clips can be given in.
CLIP_ORDERS: tuple[str, ...] = ("shuffled", "confidence")

_STREAM_NAMES = ("base", "left", "right")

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
    idle_base INTEGER NOT NULL CHECK (idle_base IN (0, 1)),
    confidence REAL CHECK (confidence IS NULL OR (confidence >= 0 AND confidence <= 1))
);
CREATE TABLE IF NOT EXISTS reviewers (
    reviewer_id TEXT PRIMARY KEY,
    name TEXT NOT NULL DEFAULT '',
    robotics_experience TEXT CHECK (robotics_experience IN {EXPERIENCE_LEVELS}),
    annotation_experience TEXT CHECK (annotation_experience IN {EXPERIENCE_LEVELS}),
    dataset_familiarity TEXT CHECK (dataset_familiarity IN {FAMILIARITY}),
    seed INTEGER NOT NULL,
    created_at TEXT NOT NULL,
    clip_order TEXT NOT NULL DEFAULT 'shuffled' CHECK (clip_order IN {CLIP_ORDERS})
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

# what layout 2 adds to a layout-1 database (after the two ALTER TABLEs of _migrate_1_to_2)
_V2_TABLES = f"""
CREATE TABLE IF NOT EXISTS corrections (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    reviewer_id TEXT NOT NULL REFERENCES reviewers (reviewer_id),
    episode_index INTEGER NOT NULL,
    stream TEXT NOT NULL CHECK (stream IN {_STREAM_NAMES}),
    row_index INTEGER CHECK (row_index IS NULL OR row_index >= 0),
    action TEXT NOT NULL CHECK (action IN {CORRECTION_ACTIONS}),
    payload TEXT NOT NULL,
    clip_id TEXT REFERENCES clips (clip_id),
    created_at TEXT NOT NULL,
    client_id TEXT NOT NULL,
    UNIQUE (reviewer_id, client_id)
);
CREATE INDEX IF NOT EXISTS corrections_by_episode ON corrections (episode_index, reviewer_id);
CREATE TRIGGER IF NOT EXISTS corrections_append_only_update BEFORE UPDATE ON corrections
BEGIN SELECT RAISE(ABORT, 'the corrections log is append-only'); END;
CREATE TRIGGER IF NOT EXISTS corrections_append_only_delete BEFORE DELETE ON corrections
BEGIN SELECT RAISE(ABORT, 'the corrections log is append-only'); END;
CREATE TABLE IF NOT EXISTS conflicts (
    clip_id TEXT NOT NULL REFERENCES clips (clip_id),
    stream TEXT NOT NULL CHECK (stream IN {_STREAM_NAMES}),
    episode_index INTEGER NOT NULL,
    reviewers TEXT NOT NULL,
    assigned_to TEXT REFERENCES reviewers (reviewer_id),
    created_at TEXT NOT NULL,
    PRIMARY KEY (clip_id, stream)
);
"""
_DDL += _V2_TABLES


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
    if has_tables and version == 1:
        _migrate_1_to_2(con)
        version = REVIEW_SCHEMA_VERSION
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


def _migrate_1_to_2(con: sqlite3.Connection) -> None:
    """Layout 1 -> 2 in one transaction: the clip confidence and clip order columns, the corrections log and
    the conflicts table; every existing row (answers included) is kept as it is."""
    con.execute("BEGIN IMMEDIATE")
    try:
        if int(con.execute("PRAGMA user_version").fetchone()[0]) == 1:  # another process may have migrated it
            con.execute(
                "ALTER TABLE clips ADD COLUMN confidence REAL "
                "CHECK (confidence IS NULL OR (confidence >= 0 AND confidence <= 1))"
            )
            con.execute(
                "ALTER TABLE reviewers ADD COLUMN clip_order TEXT NOT NULL DEFAULT 'shuffled' "
                f"CHECK (clip_order IN {CLIP_ORDERS})"
            )
            for statement in _split_statements(_V2_TABLES):
                con.execute(statement)
            con.execute("INSERT OR REPLACE INTO meta (key, value) VALUES ('schema_version', ?)", ("2",))
            con.execute("INSERT OR REPLACE INTO meta (key, value) VALUES ('migrated_from', ?)", ("1",))
            con.execute(f"PRAGMA user_version={REVIEW_SCHEMA_VERSION}")
    except BaseException:
        con.execute("ROLLBACK")
        raise
    con.execute("COMMIT")


def _split_statements(script: str) -> list[str]:
    """The statements of a DDL script (``sqlite3.complete_statement`` decides where each one ends)."""
    out: list[str] = []
    buf = ""
    for line in script.splitlines(keepends=True):
        buf += line
        if sqlite3.complete_statement(buf):
            if buf.strip():
                out.append(buf.strip())
            buf = ""
    return out
