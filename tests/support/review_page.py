"""Driving the review page in the browser tests: open it as a reviewer, wait for saves, seek, pick a clip."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

#: The profile answers a test reviewer gives (the n-th choice of each question, from 1).
DEFAULT_PROFILE = (2, 2, 1)
PROFILE_FIELDS = ("robotics_experience", "annotation_experience", "dataset_familiarity")


def open_page(
    page: Any, url: str, reviewer: str, *, clip: str | None = None, profile: Sequence[int] | None = DEFAULT_PROFILE
) -> None:
    """Open the page as ``reviewer`` (at ``clip``); fill the profile form with the ``profile`` choices (None: the
    reviewer has one already, no form comes) and wait until the page is ready."""
    page.goto(f"{url}/?reviewer={reviewer}" + (f"&clip={clip}" if clip else ""))
    if profile is not None:
        page.wait_for_selector("#profile:not([hidden])")
        for name, choice in zip(PROFILE_FIELDS, profile, strict=True):
            page.click(f"fieldset[data-field={name}] label:nth-of-type({choice})")
        page.click("#profile button[type=submit]")
    page.wait_for_selector("body[data-ready='1']")
    if clip:
        assert page.evaluate("window.review.clip.clip_id") == clip


def wait_saved(page: Any) -> None:
    """Wait until every answer and correction of the page is stored."""
    page.wait_for_selector("#save-status[data-state='saved']")


def seek_frame(page: Any, frame: int) -> None:
    """Put the playhead on ``frame`` (the video's time of that frame, plus a third of a frame), once the head
    video knows its length (a seek before that may be overridden by the browser's own start position)."""
    page.wait_for_function("(v => !v || v.hidden || v.readyState >= 1)(document.querySelector('#video-head'))")
    page.evaluate(f"window.review.player.seek(({frame} + 0.3) / window.review.episode.fps)")
    page.wait_for_function(
        f"Math.round(window.review.player.time * window.review.episode.fps) === {frame}", timeout=5000
    )


def open_clip_at(page: Any, position: int, clip_id: str) -> None:
    """Open the reviewer's clip at ``position`` of their list (by its pip in the clip strip)."""
    page.evaluate(f"document.querySelector('#clip-strip').children[{position}].click()")
    page.wait_for_function(f"window.review.clip.clip_id === '{clip_id}'")


def clip_with_inner_row(
    page: Any, study: Any, reviewer: str, stream: str = "left", want: str | None = None
) -> tuple[str, int]:
    """Open the reviewer's first clip (or clip ``want``) holding a whole row of ``stream`` longer than 12 frames
    that is not the stream's first or last row; returns the clip id and the row's index."""
    for pos, c in enumerate(study.assignments(reviewer)):
        if want is not None and c["clip_id"] != want:
            continue
        rows = study.original(c["episode_index"]).streams[stream]
        for k, r in enumerate(rows[1:-1], start=1):
            if c["start_s"] <= r["start_s"] and r["end_s"] <= c["end_s"] and r["end_frame"] - r["start_frame"] > 12:
                open_clip_at(page, pos, c["clip_id"])
                return c["clip_id"], k
    raise AssertionError("no clip with a whole inner row")
