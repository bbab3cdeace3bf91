"""The corrections log replayed: every action, undo and redo, with exact rows."""

from __future__ import annotations

import itertools
import re
from typing import Any

import pytest

from phaselabel.review.corrections import (
    CorrectionEntry,
    CorrectionError,
    apply_edit,
    disagreement,
    replay,
)

FPS = 10.0


def _row(start: int, end: int, kind: str, verb: str, obj: str | None, **extra: Any) -> dict[str, Any]:
    return {
        "stream": "left",
        "start_frame": start,
        "end_frame": end,
        "start_s": start / FPS,
        "end_s": end / FPS,
        "kind": kind,
        "verb": verb,
        "verbs": [verb],
        "object": obj,
        "event": "OTHERS",
        "description": f"{kind} row",
        "phase_ids": [start // 10],
        "gripper_events": [],
        "provenance": ["kinematic"],
        **extra,
    }


def _original() -> dict[str, list[dict[str, Any]]]:
    close = {"arm": "left", "kind": "close", "frame": 25, "t_s": 2.5}
    return {
        "left": [
            _row(0, 10, "idle", "idle", None),
            _row(10, 30, "grasp", "grasp", "cup", gripper_events=[close]),
            _row(30, 50, "hold", "hold", "cup"),
            _row(50, 60, "idle", "idle", None),
        ],
        "right": [_row(0, 60, "idle", "idle", None, stream="right")],
        "base": [_row(0, 60, "idle", "idle", None, stream="base")],
    }


_SEQ = itertools.count(1)


def _e(action: str, row: int | None, payload: dict[str, Any], cid: str, stream: str = "left") -> CorrectionEntry:
    return CorrectionEntry(
        seq=next(_SEQ),
        reviewer_id="ann",
        episode_index=0,
        stream=stream,
        row_index=row,
        action=action,
        payload=payload,
        client_id=cid,
    )


def _spans(rows: list[dict[str, Any]]) -> list[tuple[int, int, str, str, str | None]]:
    return [(r["start_frame"], r["end_frame"], r["kind"], r["verb"], r["object"]) for r in rows]


def test_moving_a_start_moves_the_previous_rows_end_and_the_gripper_event_follows_its_frame() -> None:
    out = replay(_original(), [_e("move_start", 2, {"frame": 22}, "a")], fps=FPS, reviewer_id="ann")
    left = out.streams["left"]
    assert _spans(left) == [
        (0, 10, "idle", "idle", None),
        (10, 22, "grasp", "grasp", "cup"),
        (22, 50, "hold", "hold", "cup"),
        (50, 60, "idle", "idle", None),
    ]
    assert (left[1]["end_s"], left[2]["start_s"]) == (2.2, 2.2)
    assert left[1]["gripper_events"] == [] and left[2]["gripper_events"][0]["frame"] == 25
    assert out.changed == {"left": [1, 2], "right": [], "base": []}
    assert left[1]["provenance"] == ["kinematic", "human:ann"] and left[0]["provenance"] == ["kinematic"]
    assert out.done == ("a",) and out.undone == () and out.edited_streams == {"left"}


def test_moving_an_end_moves_the_next_rows_start() -> None:
    out = replay(_original(), [_e("move_end", 0, {"frame": 14}, "a")], fps=FPS, reviewer_id="ann")
    assert _spans(out.streams["left"])[:2] == [(0, 14, "idle", "idle", None), (14, 30, "grasp", "grasp", "cup")]
    assert out.streams["left"][1]["start_s"] == 1.4 and out.streams["left"][0]["end_s"] == 1.4


def test_set_split_merge_and_mark_give_exact_rows() -> None:
    entries = [
        _e("set", 2, {"kind": "release", "verb": "put down", "object": "mug"}, "a"),
        _e("split", 1, {"frame": 20}, "b"),
        _e("merge", 3, {}, "c"),  # the relabelled hold (now row 3) with the idle after it
        _e("mark", 0, {"flag": "unsure"}, "d"),
    ]
    out = replay(_original(), entries, fps=FPS, reviewer_id="ann")
    left = out.streams["left"]
    assert _spans(left) == [
        (0, 10, "idle", "idle", None),
        (10, 20, "grasp", "grasp", "cup"),
        (20, 30, "grasp", "grasp", "cup"),
        (30, 60, "release", "put down", "mug"),
    ]
    assert left[3]["verbs"] == ["put down", "idle"] and left[3]["phase_ids"] == [3, 5]
    assert left[3]["end_s"] == 6.0 and left[2]["gripper_events"][0]["frame"] == 25 and left[1]["gripper_events"] == []
    assert left[0]["review_flag"] == "unsure" and "review_flag" not in left[1]
    assert out.changed["left"] == [1, 2, 3] and out.flagged["left"] == [0]
    assert left[0]["provenance"] == ["kinematic"]  # a mark changes no label


def test_undo_and_redo_are_entries_and_a_new_change_drops_the_redo() -> None:
    a = _e("set", 1, {"object": "bowl"}, "a")
    b = _e("move_end", 1, {"frame": 28}, "b")
    log = [a, b, _e("undo", None, {"target": "b"}, "u1"), _e("undo", None, {"target": "a"}, "u2")]
    out = replay(_original(), log, fps=FPS, reviewer_id="ann")
    assert out.streams == replay(_original(), [], fps=FPS, reviewer_id="ann").streams
    assert out.done == () and out.undone == ("b", "a") and out.changed["left"] == []
    log.append(_e("redo", None, {"target": "a"}, "r1"))
    out = replay(_original(), log, fps=FPS, reviewer_id="ann")
    assert _spans(out.streams["left"])[1] == (10, 30, "grasp", "grasp", "bowl") and out.undone == ("b",)
    log.append(_e("split", 2, {"frame": 40}, "c"))  # a new change: b can no longer be redone
    log.append(_e("redo", None, {"target": "b"}, "r2"))
    out = replay(_original(), log, fps=FPS, reviewer_id="ann")
    assert out.done == ("a", "c") and out.undone == ()
    assert out.skipped == ((log[-1].seq, "nothing to redo"),)
    assert _spans(out.streams["left"]) == [
        (0, 10, "idle", "idle", None),
        (10, 30, "grasp", "grasp", "bowl"),
        (30, 40, "hold", "hold", "cup"),
        (40, 50, "hold", "hold", "cup"),
        (50, 60, "idle", "idle", None),
    ]


def test_a_change_set_back_is_no_longer_a_changed_row() -> None:
    log = [_e("set", 1, {"kind": "hold"}, "a"), _e("set", 1, {"kind": "grasp"}, "b")]
    out = replay(_original(), log, fps=FPS, reviewer_id="ann")
    assert out.changed["left"] == [] and out.streams["left"][1]["provenance"] == ["kinematic"]


@pytest.mark.parametrize(
    ("action", "row", "payload", "message"),
    [
        ("move_start", 0, {"frame": 3}, "is the first row: the episode starts there"),
        ("move_end", 3, {"frame": 55}, "is the last row: the episode ends there"),
        ("move_start", 2, {"frame": 10}, "must lie after the previous row's start (10)"),
        ("move_end", 1, {"frame": 50}, "before the next row's end (50)"),
        ("move_end", 1, {"frame": 30}, "already ends at frame 30"),
        ("move_end", 1, {"frame": 2.5}, "payload.frame must be a frame number"),
        ("split", 1, {"frame": 10}, "strictly inside the row"),
        ("merge", 3, {}, "no next row to merge it with"),
        ("set", 1, {"kind": "navigate"}, "kind 'navigate' is not one of approach"),
        ("set", 1, {"colour": "red"}, "set changes kind, verb, object"),
        ("set", 1, {"object": "cup"}, "already has"),
        ("mark", 1, {"flag": "bad"}, "flag must be one of wrong, unsure or null"),
        ("mark", 1, {"flag": None}, "already marked None"),
        ("move_end", 9, {"frame": 5}, "left has no row 9 (it has 4)"),
        ("delete", 1, {}, "unknown action 'delete'"),
    ],
)
def test_an_action_that_cannot_apply_says_why_and_changes_nothing(
    action: str, row: int, payload: dict[str, Any], message: str
) -> None:
    rows = _original()["left"]
    before = [dict(r) for r in rows]
    with pytest.raises(CorrectionError, match=re.escape(message)):
        apply_edit(rows, action, row, payload, stream="left", fps=FPS)
    assert rows == before
    out = replay(_original(), [_e(action, row, payload, "x")], fps=FPS, reviewer_id="ann")
    assert len(out.skipped) == 1 and out.done == () and out.changed["left"] == []


def test_base_rows_take_the_navigation_kinds() -> None:
    out = replay(
        _original(),
        [_e("set", 0, {"kind": "navigate", "verb": "forward 1 m"}, "a", "base")],
        fps=FPS,
        reviewer_id="ann",
    )
    assert _spans(out.streams["base"]) == [(0, 60, "navigate", "forward 1 m", None)]
    with pytest.raises(CorrectionError, match="kind 'grasp' is not one of navigate, turn, idle"):
        apply_edit(_original()["base"], "set", 0, {"kind": "grasp"}, stream="base", fps=FPS)


def test_replay_refuses_another_reviewers_entries() -> None:
    other = CorrectionEntry(
        seq=1, reviewer_id="bob", episode_index=0, stream="left", row_index=1, action="merge", payload={}, client_id="z"
    )
    with pytest.raises(ValueError, match="one reviewer's entries for one episode"):
        replay(_original(), [other], fps=FPS, reviewer_id="ann")


def test_disagreement_compares_boundaries_within_the_tolerance_and_kinds_and_objects() -> None:
    base = _original()["left"]
    moved = replay(_original(), [_e("move_start", 2, {"frame": 33}, "a")], fps=FPS, reviewer_id="ann").streams["left"]
    far = replay(_original(), [_e("move_start", 2, {"frame": 40}, "a")], fps=FPS, reviewer_id="ann").streams["left"]
    other = replay(_original(), [_e("set", 2, {"object": "bowl"}, "a")], fps=FPS, reviewer_id="ann").streams["left"]
    split = replay(_original(), [_e("split", 2, {"frame": 40}, "a")], fps=FPS, reviewer_id="ann").streams["left"]
    window = {"start_s": 0.0, "end_s": 6.0, "tolerance_s": 0.5}
    assert disagreement(base, moved, **window) is None  # 0.3 s apart
    assert disagreement(base, far, **window) == "a boundary at 3.00 s against 4.00 s (more than 0.5 s apart)"
    assert disagreement(base, other, **window) == "hold (cup) against hold (bowl)"
    assert disagreement(base, split, **window) == "3 against 4 row boundaries"
    assert disagreement(base, far, start_s=0.0, end_s=2.5, tolerance_s=0.5) is None  # outside the window


def _edited(*changes: tuple[str, int, dict[str, Any]]) -> list[dict[str, Any]]:
    entries = [_e(action, row, payload, f"c{k}") for k, (action, row, payload) in enumerate(changes)]
    return replay(_original(), entries, fps=FPS, reviewer_id="ann").streams["left"]


def test_disagreement_compares_verbs_after_normalisation() -> None:
    window = {"start_s": 0.0, "end_s": 6.0, "tolerance_s": 0.5}
    base = _original()["left"]
    picks = _edited(("set", 1, {"verb": "picks up"}))
    pick = _edited(("set", 1, {"verb": "pick up"}))
    lift = _edited(("set", 1, {"verb": "lift"}))
    holding = _edited(("set", 2, {"verb": "holding"}))
    no_verb = _edited(("set", 2, {"verb": ""}))
    assert disagreement(picks, pick, **window) is None  # "picks up" and "pick up" are one verb
    assert disagreement(base, holding, **window) is None  # "hold" and "holding" too
    assert disagreement(pick, lift, **window) == "grasp (cup): verb 'pick up' against 'lift'"
    assert disagreement(base, picks, **window) == "grasp (cup): verb 'grasp' against 'picks up'"
    assert disagreement(no_verb, base, **window) == "hold (cup): verb no verb against 'hold'"
    assert disagreement(base, lift, start_s=3.0, end_s=6.0, tolerance_s=0.5) is None  # the row is outside
    # kinds and objects are compared before verbs, the rows in time order
    both = _edited(("set", 1, {"verb": "lift"}), ("set", 2, {"object": "bowl"}))
    assert disagreement(base, both, **window) == "grasp (cup): verb 'grasp' against 'lift'"
    assert disagreement(base, both, start_s=3.0, end_s=6.0, tolerance_s=0.5) == "hold (cup) against hold (bowl)"


def test_disagreement_reports_a_wrong_mark_the_other_reviewer_did_not_make() -> None:
    window = {"start_s": 0.0, "end_s": 6.0, "tolerance_s": 0.5}
    base = _original()["left"]
    wrong = _edited(("mark", 2, {"flag": "wrong"}))
    unsure = _edited(("mark", 2, {"flag": "unsure"}))
    also_wrong = _edited(("set", 1, {"verb": "picks up"}), ("mark", 2, {"flag": "wrong"}))
    assert disagreement(wrong, base, **window) == "hold (cup): marked wrong against not marked"
    assert disagreement(base, wrong, **window) == "hold (cup): not marked against marked wrong"
    assert disagreement(wrong, unsure, **window) == "hold (cup): marked wrong against marked unsure"
    assert disagreement(unsure, wrong, **window) == "hold (cup): marked unsure against marked wrong"
    assert disagreement(unsure, base, **window) is None  # unsure against no mark agrees
    assert disagreement(base, unsure, **window) is None
    assert disagreement(unsure, unsure, **window) is None
    assert disagreement(wrong, wrong, **window) is None
    # both marked the row wrong; the verbs differ only in form
    assert (
        disagreement(_edited(("set", 1, {"verb": "pick up"}), ("mark", 2, {"flag": "wrong"})), also_wrong, **window)
        is None
    )
    # a verb difference on an earlier row is found first
    assert disagreement(also_wrong, _edited(("set", 1, {"verb": "lift"})), **window) == (
        "grasp (cup): verb 'picks up' against 'lift'"
    )
    assert disagreement(wrong, base, start_s=0.0, end_s=2.5, tolerance_s=0.5) is None  # the marked row is outside
