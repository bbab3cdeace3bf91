"""Row corrections made on the review page (design §5.1): the actions, and the replay of an append-only log.

A reviewer's corrected rows of an episode are a pure function of the episode's original rows and the
reviewer's log entries for it, in ``seq`` order (:func:`replay`). Nothing in the log is ever changed:
undo and redo are entries themselves.

Actions (``row`` is the row acted on: its index in the reviewer's corrected rows of the stream at that
moment; frames are the episode's frame numbers, ranges half-open ``[start_frame, end_frame)``):

``move_start`` ``{"frame": F}``
    The row starts at ``F``; the row before it ends at ``F`` (the stream keeps tiling the episode). The
    first row of a stream cannot move its start (the episode starts there), and both rows keep at least
    one frame: ``previous.start_frame < F < row.end_frame``.
``move_end`` ``{"frame": F}``
    The row ends at ``F`` and the next row starts there; the last row's end stays the episode's end:
    ``row.start_frame < F < next.end_frame``.
``set`` ``{"kind"?, "verb"?, "object"?}``
    New values: ``kind`` one of the stream's kinds (arms :data:`~phaselabel.aggregate.rows.ARM_KINDS`,
    base :data:`~phaselabel.aggregate.lexicon.BASE_KINDS`), ``verb`` a text (``verbs`` becomes
    ``[verb]``), ``object`` a text or ``null`` (an empty text is ``null``).
``split`` ``{"frame": F}``
    Two rows ``[start, F)`` and ``[F, end)`` with the same labels; gripper events go to the half holding
    their frame.
``merge`` ``{}``
    The row and the next one become one row ``[row.start, next.end)`` with the row's labels, the union
    of both rows' verbs, phases, gripper events and provenance.
``mark`` ``{"flag": "wrong" | "unsure" | null}``
    The row's ``review_flag`` (``null`` clears it). A mark changes no label: a row only marked is not a
    changed row.
``undo`` ``{"target": CLIENT_ID}`` / ``redo`` ``{"target": CLIENT_ID}``
    Take back the latest change still in effect / put back the latest change undone; ``target`` is the
    client id of that change (checked). A new change after an undo drops what could be redone.

A move or a split puts the moved edge at the time of its frame (``frame / fps``, rounded to 1 µs); an edge
nobody moved keeps its measured time. A corrected row is *changed* when no original row of the stream has
the same frames, kind, verb and object; changed rows end their provenance with ``human:REVIEWER``.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from phaselabel.aggregate.lexicon import BASE_KINDS, normalise_verb
from phaselabel.aggregate.rows import ARM_KINDS
from phaselabel.errors import PhaselabelError
from phaselabel.export.corrected import human_provenance

__all__ = [
    "EDIT_ACTIONS",
    "FLAGS",
    "LABEL_FIELDS",
    "CorrectionEntry",
    "CorrectionError",
    "Replay",
    "apply_edit",
    "disagreement",
    "is_changed",
    "kinds_of",
    "replay",
]

#: Actions that change rows (``undo`` and ``redo`` act on these).
EDIT_ACTIONS: tuple[str, ...] = ("move_start", "move_end", "set", "split", "merge", "mark")
#: Values of ``mark``'s flag (``None`` clears it).
FLAGS: tuple[str, ...] = ("wrong", "unsure")
#: The row fields ``set`` may change.
LABEL_FIELDS: tuple[str, ...] = ("kind", "verb", "object")
#: Longest verb or object text, characters.
MAX_TEXT = 200

Row = dict[str, Any]


class CorrectionError(PhaselabelError):
    """An action that cannot apply to the rows it names; the message says why (and ``status`` the HTTP code)."""

    def __init__(self, message: str, *, status: int = 422) -> None:
        super().__init__(message)
        self.message = message
        self.status = status


@dataclass(frozen=True, kw_only=True)
class CorrectionEntry:
    """One entry of the corrections log (the ``corrections`` table of :mod:`phaselabel.review.schema`)."""

    seq: int
    reviewer_id: str
    episode_index: int
    stream: str
    row_index: int | None
    action: str
    payload: Mapping[str, Any]
    client_id: str
    created_at: str = ""
    clip_id: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {
            "seq": self.seq,
            "reviewer_id": self.reviewer_id,
            "episode_index": self.episode_index,
            "stream": self.stream,
            "row_index": self.row_index,
            "action": self.action,
            "payload": dict(self.payload),
            "client_id": self.client_id,
            "created_at": self.created_at,
            "clip_id": self.clip_id,
        }

    @classmethod
    def from_row(cls, row: Mapping[str, Any]) -> CorrectionEntry:
        """An entry from a ``corrections`` table row (``payload`` as stored JSON text)."""
        payload = row["payload"]
        return cls(
            seq=int(row["seq"]),
            reviewer_id=str(row["reviewer_id"]),
            episode_index=int(row["episode_index"]),
            stream=str(row["stream"]),
            row_index=None if row["row_index"] is None else int(row["row_index"]),
            action=str(row["action"]),
            payload=json.loads(payload) if isinstance(payload, str) else dict(payload),
            client_id=str(row["client_id"]),
            created_at=str(row.get("created_at") or ""),
            clip_id=row.get("clip_id"),
        )


@dataclass(frozen=True, kw_only=True)
class Replay:
    """A reviewer's corrected rows of one episode.

    Attributes:
        streams: per stream, the corrected rows (``streams.json`` row dicts; changed rows end their
            provenance with ``human:REVIEWER``, marked rows carry ``review_flag``).
        changed: per stream, indices of the changed rows (see the module docstring).
        flagged: per stream, indices of the rows marked ``wrong`` or ``unsure``.
        done: client ids of the changes in effect, oldest first (what ``undo`` takes back, last first).
        undone: client ids of the changes undone and not yet redone, the next ``redo`` last.
        skipped: ``(seq, reason)`` of entries that did not apply (rows changed under the log).
        edited_streams: streams with at least one change in effect (marks included).
    """

    streams: dict[str, list[Row]]
    changed: dict[str, list[int]]
    flagged: dict[str, list[int]]
    done: tuple[str, ...]
    undone: tuple[str, ...]
    skipped: tuple[tuple[int, str], ...] = ()
    edited_streams: frozenset[str] = field(default_factory=frozenset)


def kinds_of(stream: str) -> tuple[str, ...]:
    """The kinds a row of ``stream`` may have: the base's navigation kinds, else the arm classes."""
    return tuple(BASE_KINDS) if stream == "base" else tuple(ARM_KINDS)


def _t(frame: int, fps: float) -> float:
    return round(frame / fps, 6)


def _frame(payload: Mapping[str, Any]) -> int:
    f = payload.get("frame")
    if isinstance(f, bool) or not isinstance(f, int):
        raise CorrectionError(f"payload.frame must be a frame number (an integer), got {f!r}")
    return f


def _events(rows: Sequence[Row], start: int, end: int) -> list[dict[str, Any]]:
    pool = sorted((e for r in rows for e in r.get("gripper_events", [])), key=lambda e: int(e["frame"]))
    return [copy.deepcopy(e) for e in pool if start <= int(e["frame"]) < end]


def _union(*lists: Sequence[Any]) -> list[Any]:
    out: list[Any] = []
    for items in lists:
        for x in items:
            if x not in out:
                out.append(x)
    return out


def _row(rows: Sequence[Row], index: int | None, stream: str) -> Row:
    if index is None or not 0 <= index < len(rows):
        raise CorrectionError(f"{stream} has no row {index!r} (it has {len(rows)})")
    return rows[index]


def apply_edit(
    rows: Sequence[Row], action: str, index: int | None, payload: Mapping[str, Any], *, stream: str, fps: float
) -> list[Row]:
    """One change applied to one stream's rows (pure: ``rows`` is not modified).

    Args:
        rows: the stream's current rows, in time order.
        action: one of :data:`EDIT_ACTIONS`.
        index: the row acted on.
        payload: the action's payload (module docstring).
        stream: the stream's name (for the kinds and the messages).
        fps: the episode's frame rate, Hz (times of moved edges).

    Returns:
        The new rows.

    Raises:
        CorrectionError: the action does not apply (unknown action, no such row, a frame out of range, a
            kind the stream does not have, or nothing would change).
    """
    out = [copy.deepcopy(r) for r in rows]
    row = _row(out, index, stream)
    assert index is not None
    where = f"{stream} row {index} [{row['start_frame']}, {row['end_frame']})"
    if action == "move_start":
        f = _frame(payload)
        if index == 0:
            raise CorrectionError(f"{where} is the first row: the episode starts there, its start cannot move")
        prev = out[index - 1]
        if not prev["start_frame"] < f < row["end_frame"]:
            raise CorrectionError(
                f"{where}: a start at frame {f} must lie after the previous row's start ({prev['start_frame']}) "
                f"and before the row's end ({row['end_frame']})"
            )
        if f == row["start_frame"]:
            raise CorrectionError(f"{where} already starts at frame {f}")
        before, after = _events([prev, row], prev["start_frame"], f), _events([prev, row], f, row["end_frame"])
        prev.update(end_frame=f, end_s=_t(f, fps), gripper_events=before)
        row.update(start_frame=f, start_s=_t(f, fps), gripper_events=after)
    elif action == "move_end":
        f = _frame(payload)
        if index == len(out) - 1:
            raise CorrectionError(f"{where} is the last row: the episode ends there, its end cannot move")
        nxt = out[index + 1]
        if not row["start_frame"] < f < nxt["end_frame"]:
            raise CorrectionError(
                f"{where}: an end at frame {f} must lie after the row's start ({row['start_frame']}) "
                f"and before the next row's end ({nxt['end_frame']})"
            )
        if f == row["end_frame"]:
            raise CorrectionError(f"{where} already ends at frame {f}")
        before, after = _events([row, nxt], row["start_frame"], f), _events([row, nxt], f, nxt["end_frame"])
        row.update(end_frame=f, end_s=_t(f, fps), gripper_events=before)
        nxt.update(start_frame=f, start_s=_t(f, fps), gripper_events=after)
    elif action == "set":
        unknown = sorted(set(payload) - set(LABEL_FIELDS))
        if unknown or not payload:
            raise CorrectionError(f"set changes {', '.join(LABEL_FIELDS)}; got {sorted(payload)!r}")
        new: dict[str, Any] = {}
        if "kind" in payload:
            kind = payload["kind"]
            if kind not in kinds_of(stream):
                raise CorrectionError(f"{where}: kind {kind!r} is not one of {', '.join(kinds_of(stream))}")
            new["kind"] = kind
        if "verb" in payload:
            verb = payload["verb"]
            if not isinstance(verb, str) or len(verb.strip()) > MAX_TEXT:
                raise CorrectionError(f"{where}: verb must be a text of at most {MAX_TEXT} characters, got {verb!r}")
            new["verb"] = verb.strip()
        if "object" in payload:
            obj = payload["object"]
            if obj is not None and (not isinstance(obj, str) or len(obj.strip()) > MAX_TEXT):
                raise CorrectionError(
                    f"{where}: object must be a text of at most {MAX_TEXT} characters or null, got {obj!r}"
                )
            new["object"] = (obj.strip() or None) if isinstance(obj, str) else None
        if all(row.get(k) == v for k, v in new.items()):
            raise CorrectionError(f"{where} already has {new}")
        row.update(new)
        if "verb" in new:
            row["verbs"] = [new["verb"]] if new["verb"] else []
    elif action == "split":
        f = _frame(payload)
        if not row["start_frame"] < f < row["end_frame"]:
            raise CorrectionError(f"{where}: a split at frame {f} must lie strictly inside the row")
        second = copy.deepcopy(row)
        before, after = _events([row], row["start_frame"], f), _events([row], f, row["end_frame"])
        row.update(end_frame=f, end_s=_t(f, fps), gripper_events=before)
        second.update(start_frame=f, start_s=_t(f, fps), gripper_events=after)
        out.insert(index + 1, second)
    elif action == "merge":
        if index == len(out) - 1:
            raise CorrectionError(f"{where} is the last row: there is no next row to merge it with")
        if payload:
            raise CorrectionError(f"merge takes no payload, got {dict(payload)!r}")
        nxt = out.pop(index + 1)
        row.update(
            end_frame=nxt["end_frame"],
            end_s=nxt["end_s"],
            verbs=_union(row.get("verbs", []), nxt.get("verbs", [])),
            phase_ids=sorted(set(row.get("phase_ids", [])) | set(nxt.get("phase_ids", []))),
            gripper_events=_events([row, nxt], row["start_frame"], nxt["end_frame"]),
            provenance=_union(row.get("provenance", []), nxt.get("provenance", [])),
        )
    elif action == "mark":
        if set(payload) != {"flag"}:
            raise CorrectionError(f"mark takes {{'flag': 'wrong' | 'unsure' | null}}, got {dict(payload)!r}")
        flag = payload["flag"]
        if flag is not None and flag not in FLAGS:
            raise CorrectionError(f"{where}: flag must be one of {', '.join(FLAGS)} or null, got {flag!r}")
        if row.get("review_flag") == flag:
            raise CorrectionError(f"{where} is already marked {flag!r}")
        if flag is None:
            row.pop("review_flag", None)
        else:
            row["review_flag"] = flag
    else:
        raise CorrectionError(f"unknown action {action!r}; changes are {', '.join(EDIT_ACTIONS)}")
    return out


def _key(row: Mapping[str, Any]) -> tuple[Any, ...]:
    return (row["start_frame"], row["end_frame"], row["kind"], row.get("verb"), row.get("object"))


def is_changed(row: Mapping[str, Any], original: Sequence[Mapping[str, Any]]) -> bool:
    """Whether no original row has ``row``'s frames, kind, verb and object."""
    return _key(row) not in {_key(r) for r in original}


def replay(
    original: Mapping[str, Sequence[Mapping[str, Any]]],
    entries: Sequence[CorrectionEntry],
    *,
    fps: float,
    reviewer_id: str,
) -> Replay:
    """A reviewer's corrected rows of one episode: the original rows with the log's changes in effect.

    Args:
        original: per stream, the episode's rows as in its ``streams.json`` (row dicts, time order).
        entries: the reviewer's log entries for the episode (any order: they are sorted by ``seq``); entries
            of another reviewer or episode are an error.
        fps: the episode's frame rate, Hz.
        reviewer_id: whose corrections these are (the ``human:`` provenance of changed rows).

    Returns:
        The corrected rows and what changed (rules in the module docstring). An entry that does not apply
        to the rows (the labels changed under the log) is skipped and listed in ``skipped``.

    Raises:
        ValueError: an entry of another reviewer or episode, or of a stream the episode does not have.
    """
    ordered = sorted(entries, key=lambda e: e.seq)
    episodes = {e.episode_index for e in ordered}
    if len(episodes) > 1 or any(e.reviewer_id != reviewer_id for e in ordered):
        raise ValueError(f"replay takes one reviewer's entries for one episode; got episodes {sorted(episodes)}")
    done: list[CorrectionEntry] = []
    undone: list[CorrectionEntry] = []
    skipped: list[tuple[int, str]] = []
    streams = {name: [copy.deepcopy(dict(r)) for r in rows] for name, rows in original.items()}
    # the state after each change in `done`, so that undo needs no replay from the start
    states: list[dict[str, list[Row]]] = [streams]
    for e in ordered:
        if e.stream not in original:
            raise ValueError(f"entry {e.seq} names stream {e.stream!r}, which the episode does not have")
        if e.action in ("undo", "redo"):
            stack, other = (done, undone) if e.action == "undo" else (undone, done)
            target = e.payload.get("target")
            if not stack:
                skipped.append((e.seq, f"nothing to {e.action}"))
                continue
            if target is not None and target != stack[-1].client_id:
                skipped.append((e.seq, f"{e.action} names {target!r}, the latest change is {stack[-1].client_id!r}"))
                continue
            moved = stack.pop()
            other.append(moved)
            if e.action == "undo":
                states.pop()
            else:
                states.append(_applied(states[-1], moved, fps))
            continue
        try:
            states.append(_applied(states[-1], e, fps))
        except CorrectionError as exc:
            skipped.append((e.seq, exc.message))
            continue
        done.append(e)
        undone.clear()
    final = states[-1]
    changed: dict[str, list[int]] = {}
    flagged: dict[str, list[int]] = {}
    for name, rows in final.items():
        changed[name] = [k for k, r in enumerate(rows) if is_changed(r, original[name])]
        flagged[name] = [k for k, r in enumerate(rows) if r.get("review_flag") in FLAGS]
        human = human_provenance(reviewer_id)
        for k in changed[name]:
            prov = list(rows[k].get("provenance", []))
            rows[k]["provenance"] = [*(p for p in prov if p != human), human]
    return Replay(
        streams={name: [copy.deepcopy(r) for r in rows] for name, rows in final.items()},
        changed=changed,
        flagged=flagged,
        done=tuple(e.client_id for e in done),
        undone=tuple(e.client_id for e in undone),
        skipped=tuple(skipped),
        edited_streams=frozenset(e.stream for e in done),
    )


def _applied(state: Mapping[str, list[Row]], e: CorrectionEntry, fps: float) -> dict[str, list[Row]]:
    new = dict(state)  # streams other than the entry's are shared, never modified
    new[e.stream] = apply_edit(state[e.stream], e.action, e.row_index, e.payload, stream=e.stream, fps=fps)
    return new


def _window(
    rows: Sequence[Mapping[str, Any]], start_s: float, end_s: float
) -> tuple[list[float], list[Mapping[str, Any]]]:
    inside = [r for r in rows if r["start_s"] < end_s and r["end_s"] > start_s]
    cuts = [float(r["start_s"]) for r in inside if start_s < r["start_s"] < end_s]
    return cuts, inside


def _verb(row: Mapping[str, Any]) -> str:
    verb = row.get("verb")
    return verb if isinstance(verb, str) else ""


def _shown_verb(verb: str) -> str:
    return repr(verb) if verb.strip() else "no verb"


def _shown_mark(flag: Any) -> str:
    return f"marked {flag}" if flag else "not marked"


def disagreement(
    rows_a: Sequence[Mapping[str, Any]],
    rows_b: Sequence[Mapping[str, Any]],
    *,
    start_s: float,
    end_s: float,
    tolerance_s: float,
) -> str | None:
    """Why two reviewers' corrected rows of one stream disagree inside ``[start_s, end_s)``, or None.

    They disagree when the row boundaries inside the window differ in number or one pair (in time order)
    lies more than ``tolerance_s`` apart, or when the rows in the window, paired in order, differ in kind or
    object, in verb after :func:`~phaselabel.aggregate.lexicon.normalise_verb` (``picks up`` and ``pick up``
    agree), or in a ``wrong`` mark (one reviewer marked the row ``wrong``, the other did not: marked it
    ``unsure`` or left it unmarked). ``unsure`` against no mark is agreement; descriptions are not compared.
    The first difference found is reported: boundaries first, then row by row its kind and object, its verb,
    its mark.

    Args:
        rows_a: one reviewer's rows of the stream (time order).
        rows_b: the other's.
        start_s: window start, seconds.
        end_s: window end, seconds.
        tolerance_s: largest boundary difference still counted as agreement, seconds.

    Returns:
        None when they agree, else the reason, ``a``'s value first: ``3 against 4 row boundaries``,
        ``a boundary at 3.00 s against 4.00 s (more than 0.5 s apart)``, ``hold (cup) against hold (bowl)``,
        ``hold (cup): verb 'lift' against 'put down'`` (``no verb`` for an empty one), ``hold (cup): marked
        wrong against not marked`` (or ``marked unsure``).
    """
    cuts_a, inside_a = _window(rows_a, start_s, end_s)
    cuts_b, inside_b = _window(rows_b, start_s, end_s)
    if len(cuts_a) != len(cuts_b):
        return f"{len(cuts_a)} against {len(cuts_b)} row boundaries"
    for a, b in zip(cuts_a, cuts_b, strict=True):
        if abs(a - b) > tolerance_s + 1e-9:
            return f"a boundary at {a:.2f} s against {b:.2f} s (more than {tolerance_s:g} s apart)"
    for ra, rb in zip(inside_a, inside_b, strict=True):
        (ka, oa), (kb, ob) = (ra["kind"], ra.get("object")), (rb["kind"], rb.get("object"))
        if (ka, oa) != (kb, ob):
            return f"{ka} ({oa}) against {kb} ({ob})"
        va, vb = _verb(ra), _verb(rb)
        if normalise_verb(va) != normalise_verb(vb):
            return f"{ka} ({oa}): verb {_shown_verb(va)} against {_shown_verb(vb)}"
        fa, fb = ra.get("review_flag"), rb.get("review_flag")
        if (fa == "wrong") != (fb == "wrong"):
            return f"{ka} ({oa}): {_shown_mark(fa)} against {_shown_mark(fb)}"
    return None
