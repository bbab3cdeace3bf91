"""What makes a review quick, in a real headless Chromium against the real server: ``A`` for the rest of a clip,
answers that corrections give, the verb following a new kind, still stretches played faster and the next clip
opened without waiting on the server."""

from __future__ import annotations

import itertools
from typing import Any

import pytest

from support.review_page import open_clip_at, open_page, seek_frame, wait_saved
from support.review_study import correct

pytestmark = [pytest.mark.browser, pytest.mark.slow]

QUESTIONS = ("time", "left", "right", "base")


def _asked(clip: dict[str, Any]) -> list[str]:
    return [q for q in QUESTIONS if q not in clip["hidden"]]


def _stored(study: Any, reviewer: str, clip: dict[str, Any]) -> dict[str, str]:
    return dict(study.answers(reviewer, clip["clip_id"]))


def test_a_answers_the_open_questions_fair_and_opens_the_next_clip(serve_review, page: Any) -> None:  # type: ignore[no-untyped-def]
    served = serve_review(reviewers=())
    open_page(page, served.url, "af1")
    study = served.review.study
    clips = study.assignments("af1")
    pos = next(i for i, c in enumerate(clips[:-1]) if len(_asked(c)) >= 2)
    clip = clips[pos]
    open_clip_at(page, pos, clip["clip_id"])
    asked = _asked(clip)
    assert page.evaluate("window.review.activeQ") == asked[0]
    page.keyboard.press("n")  # the first question Not fair; A does not change it
    page.keyboard.press("a")
    page.wait_for_function(f"window.review.clip.clip_id === '{clips[pos + 1]['clip_id']}'")
    wait_saved(page)
    hidden = {q: "not_applicable" for q in clip["hidden"]}
    assert _stored(study, "af1", clip) == {asked[0]: "not_fair", **{q: "fair" for q in asked[1:]}, **hidden}
    assert _stored(study, "af1", clips[pos + 1]) == {q: "not_applicable" for q in clips[pos + 1]["hidden"]}

    # on the last clip A answers and stays
    last = clips[-1]
    open_clip_at(page, len(clips) - 1, last["clip_id"])
    page.keyboard.press("a")
    wait_saved(page)
    assert page.evaluate("window.review.clip.clip_id") == last["clip_id"]
    assert _stored(study, "af1", last) == {
        **{q: "fair" for q in _asked(last)},
        **{q: "not_applicable" for q in last["hidden"]},
    }
    page.keyboard.press("?")
    assert "all fair: every question not answered yet is Fair, then the next clip" in page.locator("#help").inner_text()


def _spanning_row(study: Any, clips: list[dict[str, Any]]) -> tuple[int, int, int]:
    """A clip position p and a left row k of its episode that starts inside clip p and ends inside clip p + 1 (of
    the same episode), neither the stream's first nor last row: (p, k, frame inside clip p to select it at)."""
    for p, (a, b) in enumerate(itertools.pairwise(clips)):
        if a["episode_index"] != b["episode_index"]:
            continue
        rows = study.original(a["episode_index"]).streams["left"]
        fps = study.original(a["episode_index"]).fps
        for k, r in enumerate(rows[1:-1], start=1):
            if a["start_s"] < r["start_s"] < a["end_s"] - 0.5 and b["start_s"] + 0.5 < r["end_s"] < b["end_s"]:
                return p, k, round((r["start_s"] + 0.2) * fps)
    raise AssertionError("no left row spans two clips of one episode")


def test_a_correction_answers_its_question_here_and_in_the_next_clip_that_shows_the_row(
    serve_review, page: Any
) -> None:  # type: ignore[no-untyped-def]
    served = serve_review(reviewers=())
    open_page(page, served.url, "ca1")
    study = served.review.study
    clips = study.assignments("ca1")
    pos, k, frame = _spanning_row(study, clips)
    first, second = clips[pos], clips[pos + 1]
    row = study.original(first["episode_index"]).streams["left"][k]
    open_clip_at(page, pos, first["clip_id"])
    page.keyboard.press("1")
    page.keyboard.press("f")  # the time question answered Fair first: a later correction leaves it
    seek_frame(page, frame)
    page.keyboard.press("s")
    assert page.evaluate("window.review.selected") == {"stream": "left", "row": k}
    new_kind = "contact" if row["kind"] != "contact" else "retract"
    page.keyboard.press("k")
    page.wait_for_selector("#editor:not([hidden])")
    page.keyboard.type(new_kind)
    assert page.evaluate("document.getElementById('edit-verb').value") == new_kind  # the verb followed the kind
    page.keyboard.press("Enter")
    page.wait_for_selector("#editor", state="hidden")
    wait_saved(page)
    got = _stored(study, "ca1", first)
    assert (got.get("time"), got.get("left")) == ("fair", "not_fair")
    assert page.locator(".question[data-question=left] .choice-not_fair.selected").count() == 1
    assert study.corrected("ca1", first["episode_index"]).streams["left"][k]["verb"] == new_kind

    # the next clip shows the rest of the relabelled row: its left question comes answered
    page.keyboard.press("Enter")
    page.wait_for_function(f"window.review.clip.clip_id === '{second['clip_id']}'")
    wait_saved(page)
    got = _stored(study, "ca1", second)
    assert got.get("left") == "not_fair" and "time" not in got
    # moving the row's end (inside this clip) answers the time question
    seek_frame(page, round((second["start_s"] + 0.1) * study.original(second["episode_index"]).fps))
    page.keyboard.press("s")
    assert page.evaluate("window.review.selected") == {"stream": "left", "row": k}
    page.keyboard.press("<")
    wait_saved(page)
    assert _stored(study, "ca1", second).get("time") == "not_fair"
    assert _stored(study, "ca1", second).get("right") is None  # nothing else answered


def test_the_verb_follows_the_kind_until_the_reviewer_types_one(serve_review, page: Any) -> None:  # type: ignore[no-untyped-def]
    served = serve_review(reviewers=())
    open_page(page, served.url, "vk1")
    study = served.review.study
    clip = study.assignments("vk1")[0]
    rows = study.original(clip["episode_index"]).streams["left"]
    k = next(i for i, r in enumerate(rows) if r["kind"] != "release" and r["start_s"] < clip["end_s"] - 1)
    fps = study.original(clip["episode_index"]).fps
    seek_frame(page, max(rows[k]["start_frame"], int(clip["start_s"] * fps)) + 2)
    page.keyboard.press("s")
    page.keyboard.press("k")
    page.wait_for_selector("#editor:not([hidden])")
    verb = lambda: page.evaluate("document.getElementById('edit-verb').value")  # noqa: E731
    page.keyboard.type("rel")  # completed to "release"
    assert page.evaluate("document.getElementById('edit-kind').value") == "release" and verb() == "release"
    page.keyboard.press("Control+a")
    page.keyboard.type(rows[k]["kind"])  # back to the row's kind: its own verb again
    assert verb() == (rows[k]["verb"] or "")
    page.keyboard.press("Tab")
    page.keyboard.press("Control+a")
    page.keyboard.type("let go of")
    page.keyboard.press("Shift+Tab")
    page.keyboard.press("Control+a")
    page.keyboard.type("release")
    assert verb() == "let go of"  # typed by the reviewer: kept
    page.keyboard.press("Escape")


def _rate(page: Any) -> float:
    return float(page.evaluate("document.querySelector('#video-head').playbackRate"))


@pytest.mark.parametrize("still_speed", [4.0, 1.0])
def test_still_stretches_play_faster_and_are_marked(serve_review, page: Any, still_speed: float) -> None:  # type: ignore[no-untyped-def]
    from phaselabel.review.study import PlaybackConfig

    served = serve_review(reviewers=(), playback=PlaybackConfig(still_speed=still_speed))
    open_page(page, served.url, "st1")
    study = served.review.study
    clips = study.assignments("st1")
    # the first clip of an episode starts with every stream idle (the robot has not moved yet)
    pos = next(i for i, c in enumerate(clips) if c["start_s"] == 0.0)
    clip = clips[pos]
    open_clip_at(page, pos, clip["clip_id"])
    ep = study.original(clip["episode_index"])
    busy = min(r["start_s"] for s in ("left", "right", "base") for r in ep.streams[s] if r["kind"] != "idle")
    still = page.evaluate("window.review.still")
    if still_speed == 1.0:
        assert still == [] and page.locator("#axis .still-band").count() == 0
    else:
        # from the episode's start (no margin there) to half a second before the first motion
        assert still[0] == [0.0, pytest.approx(busy - 0.5, abs=1e-9)]
        assert page.locator("#axis .still-band").count() == len(still)
    page.select_option("#speed", "1")
    # paused, so that nothing runs on the clock: the rate follows the playhead all the same
    seek_frame(page, 2)
    page.wait_for_function(f"document.querySelector('#video-head').playbackRate === {still_speed}")
    wrists = page.evaluate("[...document.querySelectorAll('#wrists video')].map(v => v.playbackRate)")
    assert wrists and set(wrists) == {still_speed}  # the wrist cameras keep pace
    assert ("still: 4×" in page.locator("#clock").inner_text()) == (still_speed > 1)
    seek_frame(page, round(busy * ep.fps) + 2)  # the motion: back at the chosen speed
    page.wait_for_function("document.querySelector('#video-head').playbackRate === 1")
    assert "still" not in page.locator("#clock").inner_text()
    seek_frame(page, 2)
    page.wait_for_function(f"document.querySelector('#video-head').playbackRate === {still_speed}")
    page.keyboard.press("l")  # looping a row (it plays) goes at the chosen speed, still or not
    page.wait_for_function("window.review.loop !== null && !window.review.player.paused")
    page.wait_for_function("document.querySelector('#video-head').playbackRate === 1")
    page.keyboard.press("Space")


def test_the_next_clip_opens_without_a_request_to_the_server(serve_review, page: Any) -> None:  # type: ignore[no-untyped-def]
    served = serve_review(reviewers=())
    open_page(page, served.url, "pf1")
    study = served.review.study
    clips = study.assignments("pf1")
    # the last clip of one episode, then the first of the next: the episode and its corrections are prefetched
    pos = next(i for i in range(len(clips) - 1) if clips[i]["episode_index"] != clips[i + 1]["episode_index"])
    nxt = clips[pos + 1]
    q = _asked(nxt)[0]
    study.save_answers("pf1", nxt["clip_id"], {q: "cannot_judge"})  # answered before (another tab, say)
    open_clip_at(page, pos, clips[pos]["clip_id"])
    page.wait_for_load_state("networkidle")
    asked: list[str] = []
    page.on("request", lambda r: asked.append(r.url) if "/api/" in r.url and r.method == "GET" else None)
    page.keyboard.press("Enter")
    page.wait_for_function(f"document.body.dataset.clip === '{nxt['clip_id']}'")
    ep = nxt["episode_index"]
    mine = (f"/answers/{nxt['clip_id']}", f"/corrections/pf1/{ep}", f"/episodes/{ep}")
    assert [u for u in asked if u.endswith(mine)] == []  # (the clip after it is prefetched now: not counted)
    assert page.evaluate("window.review.episode.episode_index") == nxt["episode_index"]
    assert page.evaluate("window.review.answers") == {q: "cannot_judge"}
    assert page.locator(f".question[data-question={q}] .choice-cannot_judge.selected").count() == 1


def test_a_clip_handed_over_while_the_page_is_open_comes_next(serve_review, page: Any) -> None:  # type: ignore[no-untyped-def]
    served = serve_review(reviewers=("third", "ann", "bob"))
    study = served.review.study
    open_page(page, served.url, "third")
    mine = study.assignments("third")
    start = page.evaluate("window.review.pos")
    # a clip well after the one on screen, with a whole inner left row, that ann and bob then label differently
    for pos in range(start + 3, len(mine)):
        clip = mine[pos]
        rows = study.original(clip["episode_index"]).streams["left"]
        inner = [
            k for k, r in enumerate(rows[1:-1], 1) if clip["start_s"] <= r["start_s"] and r["end_s"] <= clip["end_s"]
        ]
        if inner:
            break
    else:
        raise AssertionError("no later clip with a whole inner left row")
    correct(study, "ann", clip["clip_id"], "left", inner[0], "set", object="mug")
    correct(study, "bob", clip["clip_id"], "left", inner[0], "set", object="bowl")
    assert [x["assigned_to"] for x in study.conflicts() if x["clip_id"] == clip["clip_id"]] == ["third"]
    page.keyboard.press("Enter")  # the next clip opens, and the page learns of the handed clip
    page.wait_for_function(
        f"window.review.clips[window.review.pos + 1].clip_id === '{clip['clip_id']}'", timeout=10_000
    )
    assert "disagreed on come next" in page.locator("#toast").inner_text()
    assert page.locator("#clip-strip .pip").count() == len(mine)
    page.keyboard.press("Enter")
    page.wait_for_function(f"window.review.clip.clip_id === '{clip['clip_id']}'")
    assert "corrected Left arm differently here" in page.locator("#clip-info .disputed").inner_text()
