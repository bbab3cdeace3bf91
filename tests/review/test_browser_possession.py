"""The review page's possession rail and composition marks (possession.js) in a real headless Chromium.

The labels folder's ``streams.json`` of the handover episode is given, in the test, a possession graph and
composed rows: the right arm hands a cup to the left arm (right row 2 gives, left row 2 receives; both hold the
cup while the two rows overlap), and both arms then hold a box (the last rows, bimanual).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from support.review_page import open_page

pytestmark = [pytest.mark.browser, pytest.mark.slow]

EPISODE = 1  # the handover episode of the ``labelled`` fixture


def _compose(labels: Path) -> dict[str, Any]:
    """Write the handover and the bimanual box lift into the episode's ``streams.json``; returns the document."""
    path = labels / f"episode_{EPISODE:06d}" / "streams.json"
    doc = json.loads(path.read_text())
    left, right = doc["streams"]["left"], doc["streams"]["right"]
    for row in left + right:  # only the composition written here, whatever the labels found
        row.update(composition=None, role=None, partner=None)
    give, take = right[2], left[2]
    assert give["start_s"] < take["start_s"] < give["end_s"] < take["end_s"]  # the two rows overlap
    give.update(object="cup", composition="handover", role="give", partner={"stream": "left", "index": 2})
    take.update(object="cup", composition="handover", role="receive", partner={"stream": "right", "index": 2})
    for row, other, index in ((left[-1], "right", len(right) - 1), (right[-1], "left", len(left) - 1)):
        row.update(
            kind="hold", verb="lift", object="box", composition="bimanual", partner={"stream": other, "index": index}
        )
    lift_s = max(left[-1]["start_s"], right[-1]["start_s"])
    fps = doc["fps"]

    def span(obj: str, holder: str, a: float, b: float) -> dict[str, Any]:
        return {"object": obj, "holder": holder, "start_frame": round(a * fps), "end_frame": round(b * fps),
                "start_s": a, "end_s": b}  # fmt: skip

    doc["objects"] = [{"name": "cup", "synonyms": ["mug"]}, {"name": "box", "synonyms": []}]
    doc["holders"] = [
        span("cup", "right", right[1]["start_s"], take["start_s"]),
        span("cup", "both", take["start_s"], give["end_s"]),
        span("cup", "left", give["end_s"], left[3]["end_s"]),
        span("box", "both", lift_s, left[-1]["end_s"]),
    ]
    path.write_text(json.dumps(doc))
    return doc


def _rail(page: Any) -> dict[str, Any]:
    """Per possession lane (object name): its holder text, marker position and holder, current span's holder."""
    return page.evaluate(
        """() => {
            const out = {};
            for (const box of document.querySelectorAll('.track-possession')) {
                const marker = box.querySelector('.hold-marker');
                const cur = box.querySelector('.seg.current');
                out[box.dataset.object] = {
                    now: box.querySelector('.holder-now').textContent,
                    marker: parseFloat(marker.style.left),
                    markerClass: marker.className,
                    current: cur ? cur.dataset.holder : null,
                    spans: [...box.querySelectorAll('.seg')].map((s) => [s.dataset.holder, Number(s.dataset.rowStart)]),
                };
            }
            return out;
        }"""
    )


def _seek(page: Any, t: float) -> None:
    """Move the head video to ``t`` (s) and wait until the page has drawn that time."""
    page.evaluate(f"document.querySelector('#video-head').currentTime = {t}")
    page.wait_for_function(
        f"Math.abs(document.querySelector('#video-head').currentTime - {t}) < 0.05 && "
        f"document.querySelector('#overlay-time').textContent === '{t:.1f} s'"
    )
    page.wait_for_timeout(100)  # one more frame: the rail is updated right after the row panel


def test_possession_rail_and_composition_marks_follow_the_playhead(  # type: ignore[no-untyped-def]
    labels_copy: Path, serve_review, page: Any, artifacts: Path
) -> None:
    doc = _compose(labels_copy)
    served = serve_review(reviewers=("p1",))
    study = served.review.study
    cup = doc["holders"][:3]
    # the reviewer's clip of the handover episode that shows the most of the cup's three spans
    clips = [study.clip(a["clip_id"]) for a in study.assignments("p1")]
    clip = max(
        (c for c in clips if c.episode_index == EPISODE),
        key=lambda c: sum(max(0.0, min(c.end_s, h["end_s"]) - max(c.start_s, h["start_s"])) > 0.5 for h in cup),
    )
    shown = [h for h in cup if min(clip.end_s, h["end_s"]) - max(clip.start_s, h["start_s"]) > 0.5]
    assert len(shown) >= 2, (clip, cup)
    open_page(page, served.url, "p1", clip=clip.clip_id, profile=(1, 1, 1))

    # the rail: one lane per object held in the clip, its spans coloured (classed) by holder
    rail = _rail(page)
    in_clip = [h for h in doc["holders"] if h["start_s"] < clip.end_s and h["end_s"] > clip.start_s]
    assert list(rail) == [o for o in ("cup", "box") if any(h["object"] == o for h in in_clip)]
    assert rail["cup"]["spans"] == [[h["holder"], pytest.approx(h["start_s"])] for h in in_clip if h["object"] == "cup"]
    colours = page.evaluate(
        "[...document.querySelectorAll('.track-possession[data-object=cup] .seg')]"
        ".map((s) => getComputedStyle(s).backgroundColor)"
    )
    expected = {"left": "rgb(91, 143, 214)", "right": "rgb(214, 130, 91)", "both": "rgb(181, 126, 220)"}
    assert colours == [expected[h] for h, _ in rail["cup"]["spans"]]
    # the rail sits under the arm timelines, before the robot body's
    order = page.evaluate(
        "[...document.querySelectorAll('#tracks > .track')].map((t) => t.dataset.stream || t.dataset.object || '')"
    )
    assert order[:3] == ["left", "right", "cup"] and order.index("base") == 2 + len(rail)

    # composition marks: the handover rows of both arms, each naming its partner in its tooltip
    marks = page.evaluate(
        """() => [...document.querySelectorAll('.lane .seg[data-composition]')].map((s) => ({
            stream: s.dataset.stream, row: Number(s.dataset.row), composition: s.dataset.composition,
            partner: s.dataset.partner, mark: s.querySelector('.compose-mark').textContent,
            title: s.title.split('\\n').pop(), cls: s.className}))"""
    )
    rows = {(m["stream"], m["row"]): m for m in marks}
    give, take = doc["streams"]["right"][2], doc["streams"]["left"][2]
    if take["start_s"] < clip.end_s and take["end_s"] > clip.start_s:
        m = rows[("left", 2)]
        assert (m["composition"], m["partner"], m["mark"]) == ("handover", "right:2", "⇄ receives")
        assert "compose-handover" in m["cls"].split() and "role-receive" in m["cls"].split()
        assert m["title"] == (
            f"handover: receives the cup from the right arm (its row 2: {give['kind']}, "
            f"{give['start_s']:.1f}–{give['end_s']:.1f} s)"
        )
    if give["start_s"] < clip.end_s and give["end_s"] > clip.start_s:
        m = rows[("right", 2)]
        assert (m["composition"], m["partner"], m["mark"]) == ("handover", "left:2", "⇄ gives")
        assert m["title"].startswith("handover: gives the cup to the left arm (its row 2: hold, ")
    assert set(rows) <= {("left", 2), ("right", 2), ("left", len(doc["streams"]["left"]) - 1),
                         ("right", len(doc["streams"]["right"]) - 1)}  # fmt: skip
    assert page.locator(".legend-possession").count() == 5

    # the playhead: at a time inside each shown span, the lane's marker stands there and names the holder
    names = {"left": "left arm", "right": "right arm", "both": "both arms"}
    for h in shown:
        t = round(max(h["start_s"], clip.start_s) + 0.3, 1)
        _seek(page, t)
        cur = _rail(page)["cup"]
        assert (cur["now"], cur["current"]) == (names[h["holder"]], h["holder"])
        assert cur["markerClass"] == f"hold-marker holder-{h['holder']}"
        assert cur["marker"] == pytest.approx(100 * (t - clip.start_s) / (clip.end_s - clip.start_s), abs=0.5)
        held = page.locator("#now .now-holding").text_content()
        assert held == f"Held now: cup — {names[h['holder']]}"
        # the current row of a handover arm says whom it hands to or takes from, and its partner lights up
        for stream, row, partner in (("left", take, ("right", 2)), ("right", give, ("left", 2))):
            line = page.locator(f"#now .now-row[data-stream={stream}] .now-compose").text_content()
            if row["start_s"] <= t < row["end_s"]:
                assert line.startswith("handover: ")
                lit = page.locator(f"#lane-{partner[0]} .seg.partner-current")
                assert lit.count() == 1 and lit.get_attribute("data-row") == str(partner[1])
            else:
                assert not line.startswith("handover: ")
    page.screenshot(path=str(artifacts / "review_possession.png"))

    # outside every span: nothing held, the marker hollow
    free = [t for t in (clip.start_s + 0.05, clip.end_s - 0.2) if not any(h["start_s"] <= t < h["end_s"] for h in cup)]
    for t in free:
        _seek(page, round(t, 1))
        cur = _rail(page)["cup"]
        assert (cur["now"], cur["current"], cur["markerClass"]) == ("—", None, "hold-marker")


def test_no_rail_without_holders(labels_copy: Path, serve_review, page: Any) -> None:  # type: ignore[no-untyped-def]
    for path in labels_copy.glob("episode_*/streams.json"):  # labels with nothing held and no composed row
        doc = json.loads(path.read_text())
        doc["holders"] = []
        for rows in doc["streams"].values():
            for row in rows:
                row.update(composition=None, role=None, partner=None)
        path.write_text(json.dumps(doc))
    served = serve_review(reviewers=("p2",))
    first = served.review.study.assignments("p2")[0]["clip_id"]
    open_page(page, served.url, "p2", clip=first, profile=(1, 1, 1))
    assert page.evaluate("window.review.episode.holders") == []
    assert page.locator(".track-possession").count() == 0
    assert page.locator(".lane .seg[data-composition]").count() == 0
    assert page.locator("#now .now-holding").count() == 0
    assert page.locator(".legend-possession").count() == 0


def test_a_labelled_handover_episode_shows_its_possession_graph(serve_synthetic, page: Any) -> None:  # type: ignore[no-untyped-def]
    # labels made by the pipeline (synthetic handover, offline reasoner; no camera video): what the page draws is
    # what streams.json says, end to end
    served = serve_synthetic
    clip = served.review.study.clip(served.review.study.assignments("s1")[0]["clip_id"])
    open_page(page, served.url, "s1", clip=clip.clip_id, profile=(1, 1, 1))
    ep = page.evaluate("window.review.episode")
    held = [h for h in ep["holders"] if h["start_s"] < clip.end_s and h["end_s"] > clip.start_s]
    assert {h["holder"] for h in held} == {"left", "right", "both"}  # a handover: each arm, and both between
    rail = _rail(page)
    assert list(rail) == ["unnamed object"]  # the offline reasoner names no object
    assert rail["unnamed object"]["spans"] == [[h["holder"], pytest.approx(h["start_s"])] for h in held]
    composed = [
        (s, i) for s in ("left", "right") for i, r in enumerate(ep["streams"][s])
        if r["composition"] and r["start_s"] < clip.end_s and r["end_s"] > clip.start_s
    ]  # fmt: skip
    marks = page.evaluate(
        "[...document.querySelectorAll('.lane .seg[data-composition]')]"
        ".map((s) => [s.dataset.stream, Number(s.dataset.row)])"
    )
    assert composed and sorted(map(tuple, marks)) == sorted(composed)
    names = {"left": "left arm", "right": "right arm", "both": "both arms"}
    for h in held:
        t = (max(h["start_s"], clip.start_s) + min(h["end_s"], clip.end_s)) / 2.0
        page.evaluate(f"window.review.player.seek({t})")
        page.wait_for_function(
            f"document.querySelector('.track-possession .holder-now').textContent === '{names[h['holder']]}'"
        )
        assert _rail(page)["unnamed object"]["current"] == h["holder"]
