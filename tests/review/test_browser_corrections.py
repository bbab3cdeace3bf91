"""Corrections on the review page, in a real headless Chromium against the real server: every action by key,
a boundary dragged with the mouse, undo/redo, reload, offline resend, confidence marks and a conflict."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import httpx
import pytest

from support.review_page import clip_with_inner_row, open_page, seek_frame, wait_saved

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def _rows(page: Any, stream: str) -> list[dict[str, Any]]:
    return page.evaluate(f"JSON.parse(JSON.stringify(window.review.episode.streams['{stream}']))")


def _spans(rows: list[dict[str, Any]]) -> list[tuple[Any, ...]]:
    return [(r["start_frame"], r["end_frame"], r["kind"], r["verb"], r["object"]) for r in rows]


_FIELDS = ("start_frame", "end_frame", "start_s", "end_s", "kind", "verb", "verbs", "object", "phase_ids", "provenance")


def _view(streams: dict[str, list[dict[str, Any]]]) -> dict[str, list[dict[str, Any]]]:
    """The fields the page and the server both hold, per row (with the mark and the gripper event frames)."""
    return {
        name: [
            {
                **{k: r.get(k) for k in _FIELDS},
                "review_flag": r.get("review_flag"),
                "events": [e["frame"] for e in r["gripper_events"]],
            }
            for r in rows
        ]
        for name, rows in streams.items()
    }


def _server_rows(url: str, reviewer: str, episode: int) -> dict[str, Any]:
    return httpx.get(f"{url}/api/corrections/{reviewer}/{episode}").json()


def test_every_correction_by_key_is_stored_once_and_the_page_equals_the_servers_replay(
    serve_review, page: Any, artifacts: Path
) -> None:  # type: ignore[no-untyped-def]
    served = serve_review(reviewers=())
    open_page(page, served.url, "ed1")
    study = served.review.study
    clip_id, k = clip_with_inner_row(page, study, "ed1")
    ep = study.clip(clip_id).episode_index
    orig = study.original(ep).streams["left"]
    r = orig[k]
    page.keyboard.press("Escape")
    seek_frame(page, r["start_frame"] + 5)
    page.keyboard.press("s")
    assert page.evaluate("window.review.selected") == {"stream": "left", "row": k}
    assert page.locator(f"#lane-left .seg.selected[data-row='{k}']").count() == 1

    page.keyboard.press(".")  # start one frame later
    page.keyboard.press("<")  # end one frame earlier
    wait_saved(page)
    got = study.corrected("ed1", ep).streams["left"]
    assert (got[k - 1]["end_frame"], got[k]["start_frame"], got[k]["end_frame"], got[k + 1]["start_frame"]) == (
        r["start_frame"] + 1,
        r["start_frame"] + 1,
        r["end_frame"] - 1,
        r["end_frame"] - 1,
    )
    page.keyboard.press(",")  # and back
    page.keyboard.press(">")
    seek_frame(page, r["start_frame"] + 3)
    page.keyboard.press("b")  # begins at the playhead
    seek_frame(page, r["end_frame"] - 2)
    page.keyboard.press("e")  # ends at the playhead
    wait_saved(page)
    got = study.corrected("ed1", ep).streams["left"]
    assert (got[k]["start_frame"], got[k]["end_frame"]) == (r["start_frame"] + 3, r["end_frame"] - 2)
    assert got[k]["start_s"] == round((r["start_frame"] + 3) / study.original(ep).fps, 6)

    # split at the playhead: the part after it is selected; change its kind, verb and object by keys
    cut = (r["start_frame"] + r["end_frame"]) // 2
    seek_frame(page, cut)
    page.keyboard.press("x")
    assert page.evaluate("window.review.selected") == {"stream": "left", "row": k + 1}
    page.keyboard.press("k")
    page.wait_for_selector("#editor:not([hidden])")
    assert page.evaluate("document.activeElement.id") == "edit-kind"
    page.keyboard.type("retract")
    page.keyboard.press("Tab")
    page.keyboard.press("Control+a")
    page.keyboard.type("pull back")
    page.keyboard.press("Tab")
    page.keyboard.press("Control+a")
    page.keyboard.type("red cup")
    page.keyboard.press("Enter")
    page.wait_for_selector("#editor", state="hidden")
    page.keyboard.press("w")  # marked wrong
    page.keyboard.press("u")  # now unsure instead
    wait_saved(page)
    got = study.corrected("ed1", ep)
    left = got.streams["left"]
    assert _spans(left[k : k + 2]) == [
        (r["start_frame"] + 3, cut, r["kind"], r["verb"], r["object"]),
        (cut, r["end_frame"] - 2, "retract", "pull back", "red cup"),
    ]
    assert left[k + 1]["review_flag"] == "unsure" and got.flagged["left"] == [k + 1]
    assert left[k + 1]["provenance"][-1] == "human:ed1"

    # merge the first half with the relabelled second half; undo it, redo it, undo again (Ctrl+Z)
    page.keyboard.press("[")  # back to the first half (selects it)
    assert page.evaluate("window.review.selected") == {"stream": "left", "row": k}
    page.keyboard.press("m")
    merged = _spans(_rows(page, "left"))[k]
    assert merged == (r["start_frame"] + 3, r["end_frame"] - 2, r["kind"], r["verb"], r["object"])
    page.keyboard.press("z")
    assert _spans(_rows(page, "left"))[k + 1] == (cut, r["end_frame"] - 2, "retract", "pull back", "red cup")
    page.keyboard.press("Shift+Z")
    assert _spans(_rows(page, "left"))[k] == merged
    page.keyboard.press("Control+z")
    wait_saved(page)

    server = _server_rows(served.url, "ed1", ep)
    assert _view(server["streams"]) == _view(page.evaluate("JSON.parse(JSON.stringify(window.review.episode.streams))"))
    actions = [e["action"] for e in server["entries"]]
    assert actions == [
        "move_start",
        "move_end",
        "move_start",
        "move_end",
        "move_start",
        "move_end",
        "split",
        "set",
        "mark",
        "mark",
        "merge",
        "undo",
        "redo",
        "undo",
    ]
    assert len({e["client_id"] for e in server["entries"]}) == len(actions)
    assert server["entries"][7]["payload"] == {"kind": "retract", "object": "red cup", "verb": "pull back"}
    assert page.locator("#lane-left .seg.corrected").count() >= 2
    assert page.locator("#lane-left .seg.flag-unsure").count() == 1
    page.evaluate("document.getElementById('toast').hidden = true")
    page.screenshot(path=str(artifacts / "review_corrections.png"))

    # reload: the corrections come back from the server, marked as corrected
    before = page.evaluate("JSON.parse(JSON.stringify(window.review.episode.streams))")
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    assert page.evaluate("window.review.clip.clip_id") == clip_id
    assert page.evaluate("JSON.parse(JSON.stringify(window.review.episode.streams))") == before
    assert page.locator("#lane-left .seg.corrected").count() >= 2
    page.keyboard.press("Shift+Z")  # the undone merge can still be redone after the reload
    wait_saved(page)
    assert _spans(study.corrected("ed1", ep).streams["left"])[k] == merged
    assert study.check() == []


def test_help_lists_a_key_for_every_correction_and_the_page_answers_a_key_within_100_ms(
    serve_review, page: Any
) -> None:  # type: ignore[no-untyped-def]
    served = serve_review(reviewers=())
    open_page(page, served.url, "h1")
    study = served.review.study
    _, k = clip_with_inner_row(page, study, "h1")
    r = study.original(study.clip(page.evaluate("window.review.clip.clip_id")).episode_index).streams["left"][k]
    seek_frame(page, r["start_frame"] + 5)
    page.keyboard.press("s")
    # the time from a key to the timeline redrawn with the change (the page's own work, in the page)
    times = page.evaluate(
        """() => {
            const out = [];
            for (let i = 0; i < 40; i++) {
                const t0 = performance.now();
                document.dispatchEvent(new KeyboardEvent('keydown', {key: i % 2 ? ',' : '.', bubbles: true}));
                out.push(performance.now() - t0);
            }
            return out;
        }"""
    )
    times.sort()
    assert times[int(0.95 * len(times))] < 100.0, times
    wait_saved(page)
    assert len(study.corrections("h1")) == 40
    page.keyboard.press("?")
    text = page.locator("#help").inner_text()
    for words in (
        "select the focused stream's row",
        "begins / ends at the playhead",
        "start one frame earlier",
        "end one frame earlier",
        "kind / verb / object",
        "split the selected row",
        "merge the selected row",
        "wrong / unsure",
        "undo / redo",
    ):
        assert words in text, words


def test_a_boundary_dragged_with_the_mouse_moves_both_rows(serve_review, page: Any) -> None:  # type: ignore[no-untyped-def]
    served = serve_review(reviewers=())
    open_page(page, served.url, "dr1")
    study = served.review.study
    clip_id, k = clip_with_inner_row(page, study, "dr1")
    clip = study.clip(clip_id)
    ep = study.original(clip.episode_index)
    r = ep.streams["left"][k]
    handle = page.locator(f"#lane-left .seg[data-row='{k}'] .edge-end")
    box = handle.bounding_box()
    lane = page.locator("#lane-left").bounding_box()
    target_s = r["end_s"] - 0.4 * (r["end_s"] - r["start_s"])
    x = lane["x"] + lane["width"] * (target_s - clip.start_s) / (clip.end_s - clip.start_s)
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()
    page.mouse.move((box["x"] + x) / 2, box["y"] + 5, steps=4)
    page.mouse.move(x, box["y"] + 5, steps=4)
    page.mouse.up()
    wait_saved(page)
    got = study.corrected("dr1", clip.episode_index).streams["left"]
    expected = round((clip.start_s + (x - lane["x"]) / lane["width"] * (clip.end_s - clip.start_s)) * ep.fps)
    assert abs(got[k]["end_frame"] - expected) <= 1
    assert got[k]["end_frame"] == got[k + 1]["start_frame"] < r["end_frame"]
    assert [e.action for e in study.corrections("dr1")] == ["move_end"]


def test_a_correction_made_offline_is_resent_and_stored_once(serve_review, page: Any) -> None:  # type: ignore[no-untyped-def]
    served = serve_review(reviewers=())
    open_page(page, served.url, "off1")
    study = served.review.study
    clip_id, k = clip_with_inner_row(page, study, "off1")
    r = study.original(study.clip(clip_id).episode_index).streams["left"][k]
    seek_frame(page, r["start_frame"] + 4)
    page.keyboard.press("s")
    reached: list[str] = []

    def lost_reply(route: Any) -> None:  # the server gets the request, the page never hears back
        route.fetch()
        reached.append(route.request.post_data_json["client_id"])
        route.abort("connectionreset")

    page.route("**/api/corrections", lost_reply)
    page.keyboard.press("w")
    page.wait_for_selector("#save-status[data-state='error']")
    queue = page.evaluate("JSON.parse(localStorage.getItem('phaselabel.review.corrections.off1'))")
    assert [q["body"]["action"] for q in queue] == ["mark"] and reached == [queue[0]["body"]["client_id"]]
    assert len(study.corrections("off1")) == 1  # stored, but unacknowledged
    # the page still shows the mark after a reload while offline
    page.unroute("**/api/corrections")
    page.route("**/api/corrections", lambda route: route.abort("connectionrefused"))
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    assert page.locator(f"#lane-left .seg.flag-wrong[data-row='{k}']").count() == 1
    page.unroute("**/api/corrections")
    page.evaluate("window.dispatchEvent(new Event('online'))")
    wait_saved(page)
    stored = study.corrections("off1")
    assert [(e.action, e.client_id) for e in stored] == [("mark", queue[0]["body"]["client_id"])]
    assert page.evaluate("localStorage.getItem('phaselabel.review.corrections.off1')") == "[]"


def test_low_confidence_rows_are_marked_with_their_reasons_and_served_first(
    labelled, labels_copy: Path, serve_review, page: Any
) -> None:  # type: ignore[no-untyped-def]
    from phaselabel.review.study import StudyConfig

    path = labels_copy / "episode_000001" / "streams.json"
    doc = json.loads(path.read_text())
    rows = doc["streams"]["right"]
    k = next(i for i, r in enumerate(rows) if r["kind"] != "idle")
    for i, row in enumerate(rows):
        row["confidence"] = 0.2 if i == k else 0.9
        row["confidence_reasons"] = ["samples disagree on the verb", "short row"] if i == k else []
    path.write_text(json.dumps(doc))
    served = serve_review(reviewers=(), study_config=StudyConfig(seed=5, order="confidence", low_confidence=0.5))
    open_page(page, served.url, "lc1")
    study = served.review.study
    first = study.assignments("lc1")[0]
    target = rows[k]
    assert first["episode_index"] == 1 and first["confidence"] == 0.2
    assert first["start_s"] < target["end_s"] and target["start_s"] < first["end_s"]
    assert study.reviewer("lc1")["clip_order"] == "confidence"
    assert page.evaluate("window.review.clip.clip_id") == first["clip_id"]
    seg = page.locator(f"#lane-right .seg.low-conf[data-row='{k}']")
    assert seg.count() == 1 and page.locator(".seg.low-conf").count() == 1
    assert "confidence 0.20: samples disagree on the verb; short row" in seg.get_attribute("title")
    seek_frame(page, (target["start_frame"] + target["end_frame"]) // 2)
    page.wait_for_function(
        "document.querySelector('.now-row[data-stream=right] .now-conf').textContent.includes('short row')"
    )
    assert page.locator(".now-row[data-stream=right] .now-conf.low").count() == 1


def test_two_reviewers_in_conflict_hand_the_clip_to_a_third(serve_review, browser_pages) -> None:  # type: ignore[no-untyped-def]
    served = serve_review(reviewers=())
    study = served.review.study
    study.register("third")
    a, b, c = browser_pages(3)
    open_page(a, served.url, "ann")
    clip_id, k = clip_with_inner_row(a, study, "ann")
    r = study.original(study.clip(clip_id).episode_index).streams["left"][k]
    seek_frame(a, r["start_frame"] + 4)
    a.keyboard.press("s")
    a.keyboard.press("o")
    a.keyboard.press("Control+a")
    a.keyboard.type("mug")
    a.keyboard.press("Enter")
    wait_saved(a)
    assert study.conflicts() == []  # one reviewer alone disagrees with nobody
    open_page(b, served.url, "bob")
    assert clip_with_inner_row(b, study, "bob", want=clip_id) == (clip_id, k)
    seek_frame(b, r["start_frame"] + 4)
    b.keyboard.press("s")
    b.keyboard.press("o")
    b.keyboard.press("Control+a")
    b.keyboard.type("bowl")
    b.keyboard.press("Enter")
    wait_saved(b)
    conflicts = [x for x in study.conflicts() if x["clip_id"] == clip_id]
    assert [(x["stream"], x["reviewers"], x["assigned_to"]) for x in conflicts] == [("left", ["ann", "bob"], "third")]
    assert study.assignments("third")[0]["clip_id"] == clip_id
    assert study.assignments("third")[0]["disputed"] == ["left"]
    open_page(c, served.url, "third")
    assert c.evaluate("window.review.clip.clip_id") == clip_id
    assert "corrected Left arm differently here" in c.locator("#clip-info .disputed").inner_text()


def test_a_words_start_completes_it_in_the_editor_and_speed_has_keys(serve_review, page: Any) -> None:  # type: ignore[no-untyped-def]
    served = serve_review(reviewers=())
    open_page(page, served.url, "ac1")
    study = served.review.study
    clip_id, k = clip_with_inner_row(page, study, "ac1")
    ep = study.clip(clip_id).episode_index
    r = study.original(ep).streams["left"][k]
    seek_frame(page, r["start_frame"] + 4)
    page.keyboard.press("s")
    page.keyboard.press("k")
    page.wait_for_selector("#editor:not([hidden])")
    page.keyboard.type("ret")  # approach, grasp, hold, release, retract: "re" is release, "ret" retract
    value = page.evaluate(
        "(() => { const i = document.getElementById('edit-kind');"
        " return [i.value, i.selectionStart, i.selectionEnd]; })()"
    )
    assert value == ["retract", 3, 7]
    page.keyboard.press("Tab")
    page.keyboard.press("Control+a")
    page.keyboard.type("pull ba")
    assert page.evaluate("document.getElementById('edit-verb').value") == "pull back"
    page.keyboard.press("Control+a")
    page.keyboard.type("reach")  # a whole verb stays as typed although "reach for" is one too
    assert page.evaluate("document.getElementById('edit-verb').value") == "reach"
    page.keyboard.press("Control+a")
    page.keyboard.type("pull ba")
    page.keyboard.press("Tab")
    page.keyboard.press("Control+a")
    page.keyboard.type("cu")  # no object starts with "cu": nothing is filled in
    page.keyboard.press("Backspace")
    page.keyboard.press("Backspace")
    obj = page.evaluate("window.review.episode.objects[0].name")
    page.keyboard.type(obj[:2])
    assert page.evaluate("document.getElementById('edit-object').value") == obj
    page.keyboard.press("Enter")
    page.wait_for_selector("#editor", state="hidden")
    wait_saved(page)
    row = study.corrected("ac1", ep).streams["left"][k]
    assert (row["kind"], row["verb"], row["object"]) == ("retract", "pull back", obj)
    # a typed word that is a prefix of a longer one: Delete drops the filled-in rest
    page.keyboard.press("o")
    page.keyboard.press("Control+a")
    page.keyboard.type(obj[:2])
    page.keyboard.press("Delete")
    assert page.evaluate("document.getElementById('edit-object').value") == obj[:2]
    page.keyboard.press("Escape")
    page.wait_for_selector("#editor", state="hidden")
    assert page.evaluate("document.getElementById('speed').value") == "1"
    page.keyboard.press("=")
    page.keyboard.press("=")
    assert page.evaluate(
        "[document.getElementById('speed').value, document.getElementById('video-head').playbackRate]"
    ) == [
        "2",
        2,
    ]
    page.keyboard.press("-")
    assert page.evaluate("document.getElementById('video-head').playbackRate") == 1.5
