"""The review page in a real headless Chromium against the real server."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from support.review_page import open_page, wait_saved

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def _state(page: Any) -> dict[str, Any]:
    """The video time and, per stream, the highlighted row's span, read in one go."""
    return page.evaluate(
        """() => {
            const t = document.querySelector('#video-head').currentTime;
            const cur = {};
            for (const s of ['left', 'right', 'base']) {
                const seg = document.querySelector(`#lane-${s} .seg.current`);
                cur[s] = seg ? [Number(seg.dataset.rowStart), Number(seg.dataset.rowEnd)] : null;
            }
            return {t, cur, paused: document.querySelector('#video-head').paused};
        }"""
    )


def test_the_page_plays_seeks_answers_and_keeps_answers(serve_review, page: Any, artifacts: Path) -> None:  # type: ignore[no-untyped-def]
    served = serve_review(reviewers=())
    open_page(page, served.url, "br1", profile=(3, 2, 1))
    study = served.review.study
    assert study.reviewer("br1")["profile"] == {
        "robotics_experience": "regular",
        "annotation_experience": "some",
        "dataset_familiarity": "no",
    }
    clip_id = page.evaluate("window.review.clip.clip_id")
    clip = study.clip(clip_id)
    assert clip_id == study.assignments("br1")[0]["clip_id"]

    # play: the video runs and the highlighted row of every stream is the one under the playhead
    page.keyboard.press("Space")
    page.wait_for_function("document.querySelector('#video-head').currentTime > window.review.clip.start_s + 1.0")
    for _ in range(3):
        page.wait_for_timeout(300)
        page.keyboard.press("Space")  # pause, so that time and highlight are read at rest
        page.wait_for_function("document.querySelector('#video-head').paused")
        page.wait_for_timeout(150)
        s = _state(page)
        assert clip.start_s < s["t"] < clip.end_s
        for stream, span in s["cur"].items():
            assert span is not None and span[0] <= s["t"] < span[1], (stream, s)
        page.keyboard.press("Space")
    page.keyboard.press("Space")
    page.wait_for_function("document.querySelector('#video-head').paused")

    # click a row: the video seeks to its start and the row lights up
    segs = page.locator("#lane-right .seg")
    starts = [float(segs.nth(i).get_attribute("data-row-start")) for i in range(segs.count())]
    k = max(i for i, s in enumerate(starts) if s > clip.start_s)
    segs.nth(k).click()
    page.wait_for_function(f"Math.abs(document.querySelector('#video-head').currentTime - {starts[k]}) < 0.05")
    page.wait_for_timeout(150)
    s = _state(page)
    assert s["cur"]["right"][0] == pytest.approx(starts[k])
    # keyboard: previous and next row of the focused (clicked) stream
    page.keyboard.press("[")
    prev = max(starts[k - 1], clip.start_s) if k > 0 else clip.start_s
    page.wait_for_function(f"Math.abs(document.querySelector('#video-head').currentTime - {prev}) < 0.05")
    page.keyboard.press("]")
    page.wait_for_function(f"Math.abs(document.querySelector('#video-head').currentTime - {starts[k]}) < 0.05")
    # a frame step forward and back
    t0 = s["t"]
    page.keyboard.press("ArrowRight")
    page.wait_for_function(f"document.querySelector('#video-head').currentTime > {t0} + 0.03")
    page.keyboard.press("ArrowLeft")
    page.wait_for_function(f"Math.abs(document.querySelector('#video-head').currentTime - {t0}) < 0.02")
    page.keyboard.press("l")
    assert page.evaluate("window.review.loop !== null") and page.locator("#loopband").is_visible()
    page.keyboard.press("Space")
    page.wait_for_timeout(600)
    page.keyboard.press("Escape")
    assert page.evaluate("window.review.loop") is None

    # answer: time with the mouse, the next question with the keyboard
    visible = [q for q in ("time", "left", "right", "base") if q not in clip.to_dict()["hidden"]]
    assert page.locator(".question").count() == len(visible)
    for q in clip.to_dict()["hidden"]:
        assert page.locator(f".question[data-question={q}]").count() == 0
    page.click(".question[data-question=time] .choice-fair")
    page.keyboard.press(str(("time", "left", "right", "base").index(visible[1]) + 1))
    page.keyboard.press("n")
    wait_saved(page)
    expected = {"time": "fair", visible[1]: "not_fair", **dict.fromkeys(clip.to_dict()["hidden"], "not_applicable")}
    assert study.answers("br1", clip_id) == expected
    page.screenshot(path=str(artifacts / "review_page.png"))

    # reload: the answers come back from the server
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    assert page.evaluate("window.review.clip.clip_id") == clip_id
    assert page.locator(".question[data-question=time] .choice-fair.selected").count() == 1
    assert page.locator(f".question[data-question={visible[1]}] .choice-not_fair.selected").count() == 1

    # next clip with Enter, answer while the server is unreachable: kept and resent
    page.keyboard.press("Enter")
    page.wait_for_function(f"window.review.clip.clip_id !== '{clip_id}'")
    second = page.evaluate("window.review.clip.clip_id")
    page.route("**/api/answers", lambda route: route.abort("connectionrefused"))
    page.keyboard.press("1")
    page.keyboard.press("c")
    page.wait_for_selector("#save-status[data-state='error']")
    assert "time" not in study.answers("br1", second)
    pending = page.evaluate("JSON.parse(localStorage.getItem('phaselabel.review.pending.br1'))")
    assert pending[second]["answers"]["time"] == "cannot_judge"
    page.unroute("**/api/answers")
    wait_saved(page)
    assert study.answers("br1", second)["time"] == "cannot_judge"
    pips = page.locator("#clip-strip .pip")
    assert set(pips.nth(0).get_attribute("class").split()) == {"pip", "done" if len(visible) == 2 else "partial"}
    assert set(pips.nth(1).get_attribute("class").split()) == {"pip", "partial", "here"}
    page.screenshot(path=str(artifacts / "review_page_second_clip.png"))
    assert study.check() == []


def test_without_camera_video_the_timeline_plays_on_its_own_clock(serve_synthetic, page: Any) -> None:  # type: ignore[no-untyped-def]
    served = serve_synthetic
    open_page(page, served.url, "s1", profile=(3, 2, 1))
    assert page.locator("#novideo").is_visible() and page.locator("#wrists video").count() == 0
    page.keyboard.press("Space")
    page.wait_for_function("window.review.player.time > 0.8")
    page.keyboard.press("Space")
    t = page.evaluate("window.review.player.time")
    page.wait_for_timeout(200)
    assert page.evaluate("window.review.player.time") == t  # paused
    for stream in ("left", "right", "base"):
        seg = page.locator(f"#lane-{stream} .seg.current")
        assert float(seg.get_attribute("data-row-start")) <= t < float(seg.get_attribute("data-row-end"))
    page.locator("#axis").click(position={"x": 5, "y": 5})
    assert page.evaluate("window.review.player.time") < 0.5
