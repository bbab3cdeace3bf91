"""A keyboard-only review session in Chromium: keystrokes, the page's response time, a person's time (issue 17).

Data: a scripted-noise study. Synthetic episodes (``--episodes``, ``scenario:seed`` at 15 Hz; by default six
of 21-32 s) are written as a LeRobot v3.0 dataset with H.264 videos and labelled by :func:`phaselabel.run.
label_dataset` through the OpenAI-compatible test server (``tests/support/oai_server.py``, a real HTTP server
on 127.0.0.1) answering as a weak model (``tests/support/noisy_model.py``): on ``--unsure`` of the phases one
arm has a wrong reading that each of the ``--samples`` answers gives with probability ``--p-wrong``, on
``--steady`` of them every sample gives it (a confident mistake); a wrong reading names a wrong object with
probability ``--object-share``, else it confuses the class. Episode k has model seed k; the episode's
inventory call is answered with the objects of its ground truth. Both helpers live in ``tests/support``,
which this script puts on ``sys.path`` itself. Arm rows are scored as the scripted-noise study does
(``tests/support/confidence_study.py``): a row is wrong when, over more than half of its frames, its kind
differs from the ground truth (:func:`phaselabel.evaluate.truth.truth_stream_labels`) or, where the truth is
not idle, its object does. The true label of a wrong row is the truth's majority label over its frames, its
true edges those of the truth's run of that label that overlaps it most.

Session: ``phaselabel review`` (a subprocess on loopback; ``--clip-s``) is started twice on the same labels, once
in its default order (episodes in the seeded shuffle, each episode's clips in time order: "time order") and
once with ``--order confidence`` (least confident clips first), each with a fresh database and one reviewer.
Headless Chromium drives the page by keys only, following a script, for every clip in the reviewer's order:
play it (``Space``) once at ``--speed`` (the video's time is moved to the clip's end instead of waiting; the
watch time is counted as clip length / speed), then correct each wrong row the clip is the first to show (at
least half of it, or 1 s): ``ArrowUp``/``ArrowDown`` to its stream, ``[``/``]`` to the row; the neighbours the
true run covers wholly (to 0.3 s, shown in the clip) are merged into it (``[`` to the first, ``M`` per row:
the truth's release takes in the withdrawal the rows split off, for one); then ``K`` and the true kind's start until
the editor's inline completion shows the whole word (the verb follows the kind by itself: the kind's own word,
typed the same way only if the page did not put it there), and ``Tab`` and the true object's start (``Backspace``:
none) when that is wrong too, ``Enter`` (``O`` alone when only the object is wrong); then each edge still off the
true edge by more than 0.3 s is moved by seeking with ``Shift+ArrowLeft/Right`` (1 s) and ``ArrowLeft/Right`` (a
frame) and ``B``/``E``, when the true edge lies inside the clip and between the neighbours' other edges. Then the
clip's questions: a stream with a wrong row in the clip is Not fair, and so is the time question when a row was
merged or an edge moved; a correction in the clip has answered its question so already (the page does that, and
the script checks it never does so elsewhere); any other such question gets ``N`` (with its number key when the
page is not on it); ``A`` then answers the rest Fair and opens the next clip (``Enter`` when nothing is left).
The reviewer's profile and the playback speed are set up once outside the count (a person sets
the speed once, with ``=``, for a whole session). The keys used are checked against the page's help overlay first.

Measured: every key sent (a chord such as ``Shift+ArrowRight`` counts its keys); per action the page's response
time, from the key event's timestamp to the first DOM change showing the action's effect (a MutationObserver and
a per-frame check in the page: the selected row, the moved edge, the new label, the answer, the editor,
``Pause`` on the play button, the next clip drawn); typed characters and ``Tab`` in the editor are native and
not timed. The person's time per episode comes from the keystroke-level model (Card, Moran & Newell, "The
keystroke-level model for user performance time with interactive systems", CACM 23(7), 1980), with its usual
values: K = 0.28 s per keystroke (an average non-secretary typist, 40 wpm) and M = 1.35 s per mental act; here
one M to start each clip, one per ``N`` typed, one for the ``A`` of the rest, one to find each wrong row, one
per merge (of one or more rows), one per label edit and one per edge moved; plus the watch time (the clip at
``--speed``, its still stretches, where every stream is idle, ``--still-speed`` times faster, as the page plays
them) and the page's measured response times. It is given relative to the episode's length (clips are credited
to their episode). Targets (issue 17): p95 response under 100 ms; at most 1x the episode's length (people
correcting from nothing in Label Studio: 4.5x, median of 498 episodes).

Last, ``phaselabel review-export DB --labels LABELS --corrected OUT`` runs on each database and the corrected
``streams.json`` are read back: rows changed by the reviewer and wrong rows left are counted.

    python bench/review_session.py [--episodes pick_place:1,handover:1,...] [--samples 3] [--unsure 0.4]
                                   [--p-wrong 0.6] [--steady 0.05] [--object-share 0.5] [--speed 2] [--clip-s 20]
                                   [--out results.json] [--keep DIR]

:func:`run_session` does the whole run in a folder and returns the numbers; :func:`format_report` prints them.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import httpx
import numpy as np
from playwright.sync_api import TimeoutError as PageTimeout
from playwright.sync_api import sync_playwright

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from phaselabel.datasets.synthetic import SyntheticEpisode, generate
from phaselabel.evaluate.compare import frame_labels
from phaselabel.evaluate.truth import truth_stream_labels
from phaselabel.export.streams import read_streams, rows_from_file
from phaselabel.export.tables import format_table
from phaselabel.layout import STREAMS_FILE, episode_dir
from support.confidence_study import STUDY_FRAMES, scored_rows
from support.review_process import free_port, wait_until_up

#: KLM keystroke time, s (Card, Moran & Newell 1980: average non-secretary typist, 40 words a minute).
K_S = 0.28
#: KLM mental-act time, s (the same paper's M operator).
M_S = 1.35
#: A wrong row's edge further than this from the true edge is moved, s.
EDGE_TOLERANCE_S = 0.3
#: Targets of issue 17 and the Label Studio reference (median person time / episode length).
RESPONSE_TARGET_MS = 100.0
PERSON_TARGET_X = 1.0
LABEL_STUDIO_X = 4.5
DEFAULT_EPISODES = (
    ("pick_place", 1),
    ("handover", 1),
    ("bimanual_lift", 0),
    ("navigate_then_pick", 0),
    ("async_bimanual", 1),
    ("hesitation", 1),
)
ORDERS = ("time", "confidence")
STREAMS = ("left", "right", "base")
ARMS = ("left", "right")
REVIEWER = "bench"
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking", "--disable-sync"]
#: In the page before the app: times the first DOM change (or per-frame state) after a key that meets a predicate.
PROBE_JS = """
(() => {
  const b = { t0: null, t1: null, pred: null };
  b.arm = (pred) => { b.t0 = null; b.t1 = null; b.pred = pred; };
  const check = () => {
    if (!b.pred || b.t0 === null || b.t1 !== null) return;
    let ok = false;
    try { ok = !!b.pred(); } catch (_) { ok = false; }
    if (ok) { b.t1 = performance.now(); b.pred = null; }
  };
  window.addEventListener("keydown", (e) => { if (b.pred && b.t0 === null) b.t0 = e.timeStamp; }, true);
  const all = { subtree: true, childList: true, attributes: true, characterData: true };
  new MutationObserver(check).observe(document, all);
  const loop = () => { check(); requestAnimationFrame(loop); };
  requestAnimationFrame(loop);
  window.__bench = b;
})();
"""


# ---------------------------------------------------------------------------------------------- the study
@dataclass(frozen=True, kw_only=True)
class WrongRow:
    """A wrong arm row and what the truth says it should be (frames of its episode, half-open)."""

    episode: int
    stream: str
    row: int
    start_frame: int
    end_frame: int
    kind: str
    object: str | None
    confidence: float
    true_kind: str
    true_object: str | None
    true_start_frame: int
    true_end_frame: int


@dataclass(frozen=True, kw_only=True)
class Study:
    """The labelled dataset of the session."""

    dataset: Path
    labels: Path
    items: list[SyntheticEpisode]
    names: list[str]
    arm_rows: int
    wrong: list[WrongRow]
    requests: int


def _norm(name: str | None) -> str | None:
    return name.lower() if isinstance(name, str) else name


def _objects(item: SyntheticEpisode) -> list[str]:
    return sorted({r.target for s in ARMS for r in item.truth.labels.get(s, ()) if r.target})


def _true_label(item: SyntheticEpisode, stream: str, start: int, end: int) -> tuple[str, str | None, int, int]:
    """The truth's majority (kind, object) over ``[start, end)`` and the frames of its run overlapping it most."""
    ts = np.asarray(item.episode.timestamps, dtype=np.float64)
    truth = truth_stream_labels(item.truth)[stream]
    kinds = frame_labels(truth, ts, key="label")
    targets = frame_labels(truth, ts, key="target")
    pairs = [(kinds[f], None if kinds[f] == "idle" else _norm(targets[f])) for f in range(len(ts))]
    votes: dict[tuple[str, str | None], int] = {}
    for f in range(start, end):
        votes[pairs[f]] = votes.get(pairs[f], 0) + 1
    best = max(votes, key=votes.__getitem__)  # ties: the label seen first
    runs: list[tuple[int, int]] = []
    f = 0
    while f < len(pairs):
        g = f
        while g < len(pairs) and pairs[g] == pairs[f]:
            g += 1
        if pairs[f] == best:
            runs.append((f, g))
        f = g
    lo, hi = max(runs, key=lambda r: min(r[1], end) - max(r[0], start))
    return best[0], best[1], lo, hi


def label_study(
    root: Path,
    episodes: Sequence[tuple[str, int]],
    *,
    samples: int,
    unsure: float,
    p_wrong: float,
    steady: float,
    object_share: float,
) -> Study:
    """Write the episodes with videos, label them through the noisy test model, find the wrong arm rows."""
    from phaselabel.batch.executors import InlineExecutor
    from phaselabel.config import ReasonConfig
    from phaselabel.datasets.lerobot import open_lerobot
    from phaselabel.reason.backends.openai_compat import OpenAICompatBackend
    from phaselabel.run import label_dataset
    from phaselabel.testing.lerobot_writer import write_lerobot
    from support.noisy_model import NoisyModel
    from support.oai_server import OpenAITestServer

    items = [generate(sc, seed=seed, fps=15.0, episode_index=i) for i, (sc, seed) in enumerate(episodes)]
    ds = write_lerobot(items, root / "ds", version="v3.0", episodes_per_file=len(items), codec="h264")
    source = open_lerobot(ds, profile="galaxea")
    reason = ReasonConfig(max_retries=0, timeout_s=5.0, samples=samples)
    labels = root / "labels"
    requests = 0
    for i, item in enumerate(items):
        noisy = NoisyModel(
            item.truth,
            seed=i,
            unsure_fraction=unsure,
            p_wrong=p_wrong,
            steady_wrong_fraction=steady,
            object_share=object_share,
        )
        objects = _objects(item)

        def answer(request: Any, noisy: NoisyModel = noisy, objects: list[str] = objects) -> dict[str, Any]:
            return {"objects": objects} if request.kind == "inventory" else noisy(request)

        with OpenAITestServer(answer=answer) as server:
            with OpenAICompatBackend(model="test-vl", base_url=server.url, api_key="k", config=reason) as backend:
                summary = label_dataset(
                    source,
                    labels,
                    indices=[i],
                    backend=backend,
                    reason_config=reason,
                    frames=STUDY_FRAMES,
                    figures=False,
                    executor=InlineExecutor(),
                )
        if server.errors or summary.to_dict()["episodes_done"] != 1:
            raise RuntimeError(f"episode {i}: labelling failed: {server.errors or summary.to_dict()}")
        requests += len(server.requests)
    names = [f"{sc}:{seed}" for sc, seed in episodes]
    arm_rows = 0
    wrong: list[WrongRow] = []
    for i, item in enumerate(items):
        rows = rows_from_file(read_streams(episode_dir(labels, i) / STREAMS_FILE))
        scored = scored_rows(names[i], item, SimpleNamespace(streams=rows))
        arm_rows += len(scored)
        index = {id(r): k for s in ARMS for k, r in enumerate(rows[s])}
        for s in scored:
            if not s.wrong:
                continue
            stream = next(a for a in ARMS if any(r is s.row for r in rows[a]))
            kind, obj, lo, hi = _true_label(item, stream, s.row.start_frame, s.row.end_frame)
            wrong.append(
                WrongRow(
                    episode=i,
                    stream=stream,
                    row=index[id(s.row)],
                    start_frame=s.row.start_frame,
                    end_frame=s.row.end_frame,
                    kind=s.row.kind,
                    object=s.row.object,
                    confidence=s.confidence,
                    true_kind=kind,
                    true_object=obj,
                    true_start_frame=lo,
                    true_end_frame=hi,
                )
            )
    return Study(dataset=ds, labels=labels, items=items, names=names, arm_rows=arm_rows, wrong=wrong, requests=requests)


def wrong_left(study: Study, folder: Path) -> tuple[int, int]:
    """Rows changed by the reviewer and wrong arm rows left, reading ``folder`` (corrected) over the labels."""
    changed = left = 0
    for i, item in enumerate(study.items):
        path = episode_dir(folder, i) / STREAMS_FILE
        if not path.is_file():
            path = episode_dir(study.labels, i) / STREAMS_FILE
        doc = read_streams(path)
        changed += sum(
            1 for s in STREAMS for r in doc.streams[s] if r.provenance and r.provenance[-1] == f"human:{REVIEWER}"
        )
        rows = rows_from_file(doc)
        left += sum(r.wrong for r in scored_rows(study.names[i], item, SimpleNamespace(streams=rows)))
    return changed, left


# ---------------------------------------------------------------------------------------------- the server
@contextmanager
def serving(study: Study, db: Path, *, order: str, clip_s: float, still_speed: float, log: Path) -> Iterator[str]:
    """``phaselabel review`` on the study's labels (a subprocess on loopback); yields its URL."""
    port = free_port()
    cmd = [sys.executable, "-m", "phaselabel", "review", str(study.labels), "--dataset", str(study.dataset)]
    cmd += ["--profile", "galaxea", "--db", str(db), "--port", str(port), "--seed", "7", "--clip-s", str(clip_s)]
    cmd += ["--min-clip-s", str(0.4 * clip_s), "--max-clip-s", str(2 * clip_s), "--still-speed", str(still_speed)]
    if order == "confidence":
        cmd += ["--order", "confidence"]
    url = f"http://127.0.0.1:{port}"
    with open(log, "ab") as err:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err)
        try:
            if wait_until_up(proc, url, timeout_s=60) != "up":
                raise RuntimeError(f"the review server did not start; see {log}")
            yield url
        finally:
            proc.terminate()
            proc.wait(30)


# ---------------------------------------------------------------------------------------------- the driver
@dataclass
class ClipTally:
    """What one clip cost: keys, mental acts, watching and waiting, seconds."""

    clip_id: str
    episode: int
    position: int
    length_s: float
    keys: int = 0
    mental: int = 0
    watch_s: float = 0.0
    still_s: float = 0.0
    wait_s: float = 0.0
    correction_keys: int = 0
    wrong_found: int = 0

    @property
    def person_s(self) -> float:
        """The keystroke-level estimate of the clip, seconds."""
        return self.keys * K_S + self.mental * M_S + self.watch_s + self.wait_s


@dataclass
class OrderResult:
    """One session in one order."""

    order: str
    clips: list[ClipTally] = field(default_factory=list)
    handled: dict[tuple[int, str, int], int] = field(default_factory=dict)  # wrong row -> clip position fixing it
    kind_edits: int = 0
    object_edits: int = 0
    edges_moved: int = 0
    edges_skipped: int = 0
    merges: int = 0
    response_ms: list[tuple[str, float]] = field(default_factory=list)
    untimed: list[str] = field(default_factory=list)
    exported_changed: int = 0
    wrong_left: int = 0


class Driver:
    """Sends keys to the review page, counts them and times the page's response to each action."""

    def __init__(self, page: Any, result: OrderResult) -> None:
        self.page = page
        self.result = result
        self.tally: ClipTally | None = None
        self.correcting = False

    def count(self, key: str) -> None:
        """Count one key (a chord counts each of its keys); inside a correction also as a correction's."""
        n = len(key.split("+")) if len(key) > 1 else 1
        assert self.tally is not None
        self.tally.keys += n
        if self.correcting:
            self.tally.correction_keys += n

    def think(self) -> None:
        assert self.tally is not None
        self.tally.mental += 1

    def press(self, key: str, action: str, effect: str, *, before: str = "null") -> None:
        """Press ``key``; time it until the JS expression ``effect`` (``before``: evaluated first) holds."""
        self.page.evaluate(f"() => {{ const before = {before}; window.__bench.arm(() => ({effect})); }}")
        self.count(key)
        self.page.keyboard.press(key)
        try:
            self.page.wait_for_function("window.__bench.t1 !== null", timeout=5000, polling="raf")
        except PageTimeout:  # a key whose effect never showed: recorded with the page's state, not timed
            seen = self.page.evaluate(_STATE)
            self.result.untimed.append(f"{action} ({key}): {seen}")
            return
        ms = self.page.evaluate("window.__bench.t1 - window.__bench.t0")
        self.result.response_ms.append((action, float(ms)))
        assert self.tally is not None
        self.tally.wait_s += ms / 1000

    def type(self, text: str) -> None:
        """Type into the focused field (native input: counted, not timed)."""
        for ch in text:
            self.count(ch)
        self.page.keyboard.type(text)

    def complete(self, field: str, word: str) -> None:
        """Type ``word``'s start into the editor's ``field`` until its inline completion shows the whole word."""
        value = f"document.getElementById('edit-{field}').value"
        for i, ch in enumerate(word):
            if i and self.state(value).lower() == word.lower():
                return
            self.count(ch)
            self.page.keyboard.type(ch)
        if self.state(value).lower() != word.lower():
            raise RuntimeError(f"the editor's {field} reads {self.state(value)!r} after typing {word!r}")

    def native(self, key: str) -> None:
        """A key the browser handles itself in the editor (Tab, Backspace): counted, not timed."""
        self.count(key)
        self.page.keyboard.press(key)

    def state(self, expr: str) -> Any:
        return self.page.evaluate(expr)


#: What the page was doing when a key's effect never showed.
_STATE = (
    "JSON.stringify({focus: document.activeElement && (document.activeElement.tagName + '#' + "
    "document.activeElement.id), question: window.review.activeQ, selected: window.review.selected, "
    "editor: !document.getElementById('editor').hidden, help: !document.getElementById('help').hidden, "
    "clip: window.review.clip && window.review.clip.clip_id, answers: window.review.answers})"
)
_SEL_DOM = "JSON.stringify([(document.querySelector('.lane .seg.selected') || {dataset: {}}).dataset.row, \
document.getElementById('playhead').style.left])"
_PLAYHEAD = "document.getElementById('playhead').style.left"


def _seg(stream: str, row: int) -> str:
    return f"document.querySelector('#lane-{stream} .seg[data-row=\"{row}\"]')"


def _focus(d: Driver, stream: str) -> None:
    order = list(STREAMS)
    for _ in range(len(order)):
        now = d.state("window.review.focusStream")
        if now == stream:
            return
        down = (order.index(stream) - order.index(now)) % len(order)
        step = 1 if down <= len(order) - down else -1
        nxt = order[(order.index(now) + step) % len(order)]
        effect = f"(document.querySelector('.track.focused') || {{dataset: {{}}}}).dataset.stream === '{nxt}'"
        d.press("ArrowDown" if step == 1 else "ArrowUp", "focus stream", effect)


def _select(d: Driver, stream: str, row: int) -> bool:
    shown = (
        "(() => { const s = window.review.selected, c = window.review.clip; if (!s) return false; "
        "const r = window.review.episode.streams[s.stream][s.row]; "
        "return !!r && s.stream === window.review.focusStream && r.end_s > c.start_s && r.start_s < c.end_s; })()"
    )
    for _ in range(40):
        sel = d.state("window.review.selected")
        if sel and sel["stream"] == stream and sel["row"] == row:
            return True
        if not d.state(shown):  # nothing selected in this clip's focused stream: the row under the playhead
            d.press("s", "select at playhead", f"{_SEL_DOM} !== before", before=_SEL_DOM)
            continue
        key = "[" if sel is None or sel["row"] > row else "]"
        d.press(key, "row jump", f"{_SEL_DOM} !== before", before=_SEL_DOM)
    return False


def _seek_frame(d: Driver, target: int, fps: float) -> bool:
    for _ in range(80):
        now = d.state(f"Math.round(window.review.player.time * {fps})")
        delta = target - now
        if delta == 0:
            return True
        key = ("Shift+" if abs(delta) >= fps / 2 else "") + ("ArrowRight" if delta > 0 else "ArrowLeft")
        d.press(key, "seek step", f"{_PLAYHEAD} !== before", before=_PLAYHEAD)
    return False


def _rows(d: Driver, stream: str) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = d.state(f"JSON.parse(JSON.stringify(window.review.episode.streams['{stream}']))")
    return rows


_EDITOR_OPEN = "!document.getElementById('editor').hidden && document.activeElement.id === 'edit-{field}'"


def _edit_label(d: Driver, w: WrongRow, row: int, r: dict[str, Any]) -> None:
    """Give the selected row the true kind (and its word as the verb) and object by the editor."""
    label = f"({_seg(w.stream, row)} || {{textContent: ''}}).textContent"
    done = f"document.getElementById('editor').hidden && {label} !== before"
    need_kind = r["kind"] != w.true_kind
    need_object = _norm(r["object"]) != w.true_object
    if not (need_kind or need_object):
        return
    d.think()
    d.press("k" if need_kind else "o", "open editor", _EDITOR_OPEN.format(field="kind" if need_kind else "object"))
    if need_kind:
        d.complete("kind", w.true_kind)
        tabs = 2  # kind -> verb -> object
        if d.state("document.getElementById('edit-verb').value") != w.true_kind:  # the page fills the kind's word
            d.native("Tab")
            d.complete("verb", w.true_kind)
            tabs = 1
        if need_object:
            for _ in range(tabs):
                d.native("Tab")
        d.result.kind_edits += 1
    if need_object and w.true_object:
        d.complete("object", w.true_object)
    elif need_object:
        d.native("Backspace")  # the text is selected: no object
    d.result.object_edits += need_object
    d.press("Enter", "apply label", done, before=label)


def _fix(d: Driver, w: WrongRow, clip: dict[str, Any], fps: float, alive: list[int]) -> tuple[int, list[int]]:
    """Correct one wrong row inside the open clip.

    ``alive`` holds, in order, the labelled row index of each row the stream has now (a merge drops one).
    First the neighbours the true run covers wholly (within the tolerance, shown in the clip) are merged into
    it, then its label is set, then each edge still off is moved to the true edge at the playhead.

    Returns:
        The structural edits (merges and edges moved) and the labelled indices merged into the row.
    """
    d.think()  # find the row
    _focus(d, w.stream)
    cur = alive.index(w.row)
    if not _select(d, w.stream, cur):
        seen = d.state(_STATE)
        spans = [(r["start_frame"], r["end_frame"], r["kind"]) for r in _rows(d, w.stream)]
        raise RuntimeError(
            f"could not select {w.stream} row {w.row} (now {cur}) of episode {w.episode}: {seen} {spans}"
        )
    rows = _rows(d, w.stream)
    tol = EDGE_TOLERANCE_S * fps
    lo_f, hi_f = clip["start_s"] * fps, clip["end_s"] * fps
    first, last = cur, cur
    while (
        first > 0 and rows[first - 1]["start_frame"] >= w.true_start_frame - tol and rows[first - 1]["end_frame"] > lo_f
    ):
        first -= 1
    while (
        last < len(rows) - 1
        and rows[last + 1]["end_frame"] <= w.true_end_frame + tol
        and rows[last + 1]["start_frame"] < hi_f
    ):
        last += 1
    edits = 0
    absorbed: list[int] = []
    if last > first:
        d.think()
        if first < cur and not _select(d, w.stream, first):
            raise RuntimeError(f"could not select {w.stream} row {first} of episode {w.episode}")
        lane = f"document.querySelectorAll('#lane-{w.stream} .seg').length"
        for _ in range(last - first):
            d.press("m", "merge", f"{lane} !== before", before=lane)
            absorbed.append(alive.pop(first + 1))
        d.result.merges += last - first
        edits += last - first
        cur = first
    rows = _rows(d, w.stream)
    _edit_label(d, w, cur, rows[cur])
    r = rows[cur]
    for edge, target in (("start", w.true_start_frame), ("end", w.true_end_frame)):
        current = r["start_frame"] if edge == "start" else r["end_frame"]
        if abs(target - current) <= tol:
            continue
        inside = lo_f <= target <= hi_f
        if edge == "start":
            valid = cur > 0 and rows[cur - 1]["start_frame"] < target < r["end_frame"]
        else:
            valid = cur < len(rows) - 1 and r["start_frame"] < target < rows[cur + 1]["end_frame"]
        if not (inside and valid):
            d.result.edges_skipped += 1
            continue
        d.think()
        if not _seek_frame(d, target, fps):
            d.result.edges_skipped += 1
            continue
        attr = "rowStart" if edge == "start" else "rowEnd"
        value = f"({_seg(w.stream, cur)} || {{dataset: {{}}}}).dataset.{attr}"
        d.press("b" if edge == "start" else "e", "edge at playhead", f"{value} !== before", before=value)
        d.result.edges_moved += 1
        edits += 1
    return edits, absorbed


def _assign(wrong: Sequence[WrongRow], clips: Sequence[dict[str, Any]], fps: float) -> dict[int, list[WrongRow]]:
    """Per clip position, the wrong rows it is the first (in the reviewer's order) to show well enough."""
    out: dict[int, list[WrongRow]] = {}
    for w in wrong:
        start, end = w.start_frame / fps, w.end_frame / fps
        need = min(0.5 * (end - start), 1.0)
        for pos, c in enumerate(clips):
            if c["episode_index"] == w.episode and min(end, c["end_s"]) - max(start, c["start_s"]) >= need - 1e-6:
                out.setdefault(pos, []).append(w)
                break
        else:
            raise RuntimeError(f"no clip shows {w}")
    return out


#: The keys the script sends, as the page's help overlay lists them: (key cap, words of its description).
KEYS_USED = (
    ("Space", "play"),
    ("←", "one frame"),
    ("Shift", "one second"),
    ("[", "next row"),
    ("S", "under the playhead"),
    ("↑", "focus the stream"),
    ("K", "kind"),
    ("O", "object"),
    ("M", "merge"),
    ("B", "playhead"),
    ("E", "playhead"),
    ("N", "not fair"),
    ("A", "all fair"),
    ("Enter", "next"),
)


def check_keys(page: Any) -> None:
    """Fail when the page's help overlay no longer lists a key the script sends for what the script uses it."""
    rows = page.evaluate(
        "[...document.querySelectorAll('#help tr')].map(tr => "
        "[[...tr.querySelectorAll('kbd')].map(k => k.textContent.trim()), tr.textContent.toLowerCase()])"
    )
    for key, words in KEYS_USED:
        if not any(key in caps and words in text for caps, text in rows):
            raise RuntimeError(f"the page's help no longer lists {key} for '{words}': update the bench's key script")


def review_session(page: Any, url: str, study: Study, order: str, *, speed: float) -> OrderResult:
    """One keyboard-only pass over every clip of the reviewer, in the server's order."""
    with httpx.Client(base_url=url, timeout=30) as client:
        client.post("/api/reviewers", json={"reviewer_id": REVIEWER, "name": "bench"}).raise_for_status()
        profile = {"robotics_experience": "some", "annotation_experience": "some", "dataset_familiarity": "no"}
        client.put(f"/api/reviewers/{REVIEWER}/profile", json=profile).raise_for_status()
        clips = client.get(f"/api/reviewers/{REVIEWER}").json()["clips"]
    fps = study.items[0].episode.fps
    plan = _assign(study.wrong, clips, fps)
    result = OrderResult(order=order)
    d = Driver(page, result)
    alive: dict[tuple[int, str], list[int]] = {}
    wrong_keys = {(w.episode, w.stream, w.row) for w in study.wrong}
    page.goto(f"{url}/?reviewer={REVIEWER}")
    page.wait_for_selector("body[data-ready='1']")
    check_keys(page)
    page.select_option("#speed", f"{speed:g}")
    page.wait_for_function(f"Number(document.querySelector('#speed').value) === {speed}")
    for pos, clip in enumerate(clips):
        tally = ClipTally(
            clip_id=clip["clip_id"],
            episode=clip["episode_index"],
            position=pos,
            length_s=clip["end_s"] - clip["start_s"],
        )
        d.tally = tally
        result.clips.append(tally)
        page.wait_for_function(f"window.review.clip.clip_id === '{clip['clip_id']}'")
        page.wait_for_function("document.querySelector('#video-head').readyState >= 1")
        # watch the clip once: play, then the time jumps to the end (the page pauses there by itself)
        d.think()
        d.press("Space", "play", "document.getElementById('play-label').textContent === 'Pause'")
        page.evaluate("window.review.player.seek(window.review.clip.end_s + 0.5)")
        page.wait_for_function("window.review.player.paused")
        page.evaluate(
            "window.review.player.seek(Math.min(window.review.player.time, "
            "window.review.clip.end_s - window.review.player.frame / 2))"
        )
        # the page plays its still stretches (every stream idle) faster: watching takes what the page plays
        still = sum(b - a for a, b in d.state("window.review.still"))
        fast = d.state("window.review.study.playback.still_speed")
        tally.still_s = still
        tally.watch_s = (tally.length_s - still) / speed + still / (speed * fast)
        edits = 0
        d.correcting = True
        for w in sorted(plan.get(pos, []), key=lambda w: (STREAMS.index(w.stream), w.row)):
            key = (w.episode, w.stream, w.row)
            if key in result.handled:  # merged into a row corrected before
                continue
            if (w.episode, w.stream) not in alive:
                alive[w.episode, w.stream] = list(range(len(_rows(d, w.stream))))
            n, absorbed = _fix(d, w, clip, fps, alive[w.episode, w.stream])
            edits += n
            for k in (w.row, *absorbed):
                if (w.episode, w.stream, k) in wrong_keys and (w.episode, w.stream, k) not in result.handled:
                    result.handled[w.episode, w.stream, k] = pos
                    tally.wrong_found += 1
        d.correcting = False
        # judge every question of the clip
        bad_here = {
            w.stream
            for w in study.wrong
            if w.episode == clip["episode_index"]
            and w.start_frame / fps < clip["end_s"]
            and w.end_frame / fps > clip["start_s"]
        }
        # (a correction answered its question Not fair already: the page did it, checked here)
        given = d.state("JSON.parse(JSON.stringify(window.review.answers))")
        fair: list[str] = []
        for q in ("time", "left", "right", "base"):
            if q in clip["hidden"]:
                continue
            bad = edits > 0 if q == "time" else q in bad_here
            if not bad:
                fair.append(q)
                continue
            if given.get(q) == "not_fair":
                continue
            d.think()
            if d.state("window.review.activeQ") != q:  # the page moves on by itself; else choose the question
                number = str(("time", "left", "right", "base").index(q) + 1)
                d.press(number, "choose question", f"window.review.activeQ === '{q}'")
            d.press(
                "n",
                "answer",
                f"document.querySelector('.question[data-question={q}] .choice-not_fair.selected') !== null",
            )
        wrongly = [q for q in fair if given.get(q)]
        if wrongly:
            raise RuntimeError(f"clip {clip['clip_id']}: the page answered {wrongly} although no row there was wrong")
        last = pos + 1 == len(clips)
        if fair:  # the rest is fair: one decision, one key (A also opens the next clip)
            d.think()
            effect = (
                f"document.querySelectorAll('.question .choice-fair.selected').length === {len(fair)}"
                if last
                else f"document.body.dataset.clip === '{clips[pos + 1]['clip_id']}'"
            )
            d.press("a", "all fair, next clip" if not last else "all fair", effect)
        elif not last:
            d.press("Enter", "next clip", f"document.body.dataset.clip === '{clips[pos + 1]['clip_id']}'")
    page.wait_for_selector("#save-status[data-state='saved']", timeout=30_000)
    return result


# ---------------------------------------------------------------------------------------------- the run
def _export(db: Path, study: Study, out: Path, log: Path) -> None:
    cmd = [sys.executable, "-m", "phaselabel", "review-export", str(db), "--labels", str(study.labels)]
    cmd += ["--corrected", str(out)]
    with open(log, "ab") as err:
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=err)


def _percentile(values: Sequence[float], q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=np.float64), q)) if values else float("nan")


def run_session(
    root: Path,
    *,
    episodes: Sequence[tuple[str, int]] = DEFAULT_EPISODES,
    samples: int = 3,
    unsure: float = 0.4,
    p_wrong: float = 0.6,
    steady: float = 0.05,
    object_share: float = 0.5,
    speed: float = 2.0,
    clip_s: float = 20.0,
    still_speed: float = 4.0,
) -> dict[str, Any]:
    """Label the study in ``root``, review it in both orders by keys, export the corrections; the numbers."""
    started = time.perf_counter()
    study = label_study(
        root, episodes, samples=samples, unsure=unsure, p_wrong=p_wrong, steady=steady, object_share=object_share
    )
    labelled_s = time.perf_counter() - started
    log = root / "server.log"
    results: dict[str, OrderResult] = {}
    errors: list[str] = []  # uncaught errors in the page
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            for order in ORDERS:
                db = root / f"review-{order}.sqlite"
                with serving(study, db, order=order, clip_s=clip_s, still_speed=still_speed, log=log) as url:
                    context = browser.new_context(viewport={"width": 1440, "height": 900})
                    context.add_init_script(PROBE_JS)
                    page = context.new_page()
                    page.on("pageerror", lambda e: errors.append(str(e)))
                    page.set_default_timeout(20_000)
                    results[order] = review_session(page, url, study, order, speed=speed)
                    context.close()
                    if errors:
                        raise RuntimeError(f"page errors: {errors}")
                out = root / f"corrected-{order}"
                _export(db, study, out, log)
                results[order].exported_changed, results[order].wrong_left = wrong_left(study, out)
        finally:
            browser.close()
    return _report(
        study,
        results,
        samples=samples,
        unsure=unsure,
        p_wrong=p_wrong,
        steady=steady,
        object_share=object_share,
        speed=speed,
        clip_s=clip_s,
        still_speed=still_speed,
        labelled_s=labelled_s,
        wall_s=time.perf_counter() - started,
    )


ORDER_COLUMNS = (
    "order",
    "clips",
    "keys/episode",
    "keys/correction",
    "rows corrected",
    "merges",
    "edges moved",
    "wrong in first 20 % of clips",
    "in first 50 %",
    "time to half the wrong rows",
    "person s/episode",
    "x episode length",
)
EPISODE_COLUMNS = ("episode", "length s", "clips", "wrong rows", "keys", "time order x", "confidence order x")
RESPONSE_COLUMNS = ("action", "n", "p50 ms", "p95 ms", "max ms")
EXPORT_COLUMNS = ("order", "rows changed in the export", "wrong rows before", "wrong rows after")


def _order_numbers(study: Study, r: OrderResult) -> dict[str, Any]:
    n = len(r.clips)
    wrong = len(study.wrong)
    durations = [item.episode.duration_s for item in study.items]
    person = [sum(c.person_s for c in r.clips if c.episode == i) for i in range(len(study.items))]
    cumulative, half_at = 0.0, float("nan")
    total = sum(c.person_s for c in r.clips)
    found = 0
    for c in r.clips:
        cumulative += c.person_s
        found += c.wrong_found
        if wrong and math.isnan(half_at) and found * 2 >= wrong:
            half_at = cumulative / total
    corrected_keys = sum(c.correction_keys for c in r.clips)
    corrected = len(r.handled)
    found_at = list(r.handled.values())
    return {
        "clips": n,
        "keys": sum(c.keys for c in r.clips),
        "keys_per_episode": sum(c.keys for c in r.clips) / len(study.items),
        "keys_per_correction": corrected_keys / corrected if corrected else float("nan"),
        "mental_acts": sum(c.mental for c in r.clips),
        "corrected": corrected,
        "merges": r.merges,
        "handled": [{"episode": e, "stream": st, "row": k, "clip_position": p} for (e, st, k), p in r.handled.items()],
        "kind_edits": r.kind_edits,
        "object_edits": r.object_edits,
        "edges_moved": r.edges_moved,
        "edges_skipped": r.edges_skipped,
        "found_first_20": sum(p < math.ceil(0.2 * n) for p in found_at),
        "found_first_50": sum(p < math.ceil(0.5 * n) for p in found_at),
        "time_share_to_half_wrong": half_at,
        "person_s_per_episode": sum(person) / len(person),
        "person_x": sum(person) / sum(durations),
        "person_x_per_episode": [p / dur for p, dur in zip(person, durations, strict=True)],
        "parts_s": {
            "keys": sum(c.keys for c in r.clips) * K_S,
            "mental": sum(c.mental for c in r.clips) * M_S,
            "watch": sum(c.watch_s for c in r.clips),
            "page": sum(c.wait_s for c in r.clips),
        },
        "still_s": sum(c.still_s for c in r.clips),
        "keys_per_episode_each": [sum(c.keys for c in r.clips if c.episode == i) for i in range(len(study.items))],
        "clips_per_episode": [sum(c.episode == i for c in r.clips) for i in range(len(study.items))],
        "untimed": r.untimed,
        "exported_changed": r.exported_changed,
        "wrong_left": r.wrong_left,
    }


def _stats(values: Sequence[float]) -> dict[str, float]:
    return {
        "n": len(values),
        "p50_ms": _percentile(values, 50),
        "p95_ms": _percentile(values, 95),
        "max_ms": max(values, default=float("nan")),
    }


def _report(study: Study, results: dict[str, OrderResult], **settings: Any) -> dict[str, Any]:
    timed = [(a, ms) for r in results.values() for a, ms in r.response_ms]
    actions = sorted({a for a, _ in timed})
    wall_s = settings.pop("wall_s")
    labelled_s = settings.pop("labelled_s")
    return {
        "settings": {**settings, "K_s": K_S, "M_s": M_S, "edge_tolerance_s": EDGE_TOLERANCE_S},
        "study": {
            "episodes": study.names,
            "durations_s": [item.episode.duration_s for item in study.items],
            "arm_rows": study.arm_rows,
            "wrong_rows": len(study.wrong),
            "wrong": [asdict(w) for w in study.wrong],
            "model_requests": study.requests,
            "labelled_s": labelled_s,
        },
        "orders": {order: _order_numbers(study, r) for order, r in results.items()},
        "response": {
            "all": _stats([ms for _, ms in timed]),
            **{a: _stats([m for b, m in timed if b == a]) for a in actions},
        },
        "wall_s": wall_s,
    }


def format_report(report: dict[str, Any]) -> str:
    """The report's tables as text."""
    st, cfg = report["study"], report["settings"]
    lines = [
        f"scripted-noise study: {len(st['episodes'])} episode(s) ({', '.join(st['episodes'])}; "
        f"{sum(st['durations_s']):.1f} s), K = {cfg['samples']} samples per phase, unsure phases {cfg['unsure']:.0%} "
        f"(each sample wrong with p {cfg['p_wrong']:g}), steadily wrong {cfg['steady']:.0%}, "
        f"wrong objects {cfg['object_share']:.0%} of wrong readings: "
        f"{st['wrong_rows']} of {st['arm_rows']} arm rows wrong",
        f"keyboard-only session at {cfg['speed']:g}x playback (still stretches {cfg['still_speed']:g}x faster), clips "
        f"of about {cfg['clip_s']:g} s; KLM K = {K_S} s, M = {M_S} s; person time = keys x K + mental acts x M + "
        "watching + the page's response",
        "",
    ]
    rows: list[tuple[str, ...]] = []
    for order, o in report["orders"].items():
        n_wrong = st["wrong_rows"]
        rows.append(
            (
                order,
                str(o["clips"]),
                f"{o['keys_per_episode']:.1f}",
                f"{o['keys_per_correction']:.1f}",
                f"{o['corrected']}/{n_wrong}",
                str(o["merges"]),
                f"{o['edges_moved']} ({o['edges_skipped']} not)",
                f"{o['found_first_20']}/{n_wrong}",
                f"{o['found_first_50']}/{n_wrong}",
                f"{o['time_share_to_half_wrong']:.0%} of it",
                f"{o['person_s_per_episode']:.1f}",
                f"{o['person_x']:.2f}x",
            )
        )
    lines += [format_table(ORDER_COLUMNS, rows), ""]
    time_o, conf_o = report["orders"]["time"], report["orders"]["confidence"]
    rows = []
    for i, name in enumerate(st["episodes"]):
        rows.append(
            (
                name,
                f"{st['durations_s'][i]:.1f}",
                str(time_o["clips_per_episode"][i]),
                str(sum(w["episode"] == i for w in st["wrong"])),
                str(time_o["keys_per_episode_each"][i]),
                f"{time_o['person_x_per_episode'][i]:.2f}x",
                f"{conf_o['person_x_per_episode'][i]:.2f}x",
            )
        )
    lines += [format_table(EPISODE_COLUMNS, rows), ""]
    parts = {order: o["parts_s"] for order, o in report["orders"].items()}
    lines += [
        "person time, s, by part: "
        + "; ".join(
            f"{order}: keys {p['keys']:.0f}, mental {p['mental']:.0f}, watching {p['watch']:.0f} (of it "
            f"{report['orders'][order]['still_s']:.0f} s of clips still), page {p['page']:.1f}"
            for order, p in parts.items()
        ),
        "",
    ]
    resp = report["response"]
    rows = [
        (a, str(s["n"]), f"{s['p50_ms']:.1f}", f"{s['p95_ms']:.1f}", f"{s['max_ms']:.1f}")
        for a, s in resp.items()
        if a != "all"
    ]
    a = resp["all"]
    rows.append(("all actions", str(a["n"]), f"{a['p50_ms']:.1f}", f"{a['p95_ms']:.1f}", f"{a['max_ms']:.1f}"))
    lines += ["the page's response, key event to the DOM showing the effect:", format_table(RESPONSE_COLUMNS, rows), ""]
    rows = [
        (order, str(o["exported_changed"]), str(st["wrong_rows"]), str(o["wrong_left"]))
        for order, o in report["orders"].items()
    ]
    lines += ["review-export --corrected, read back:", format_table(EXPORT_COLUMNS, rows), ""]
    worst = max(o["person_x"] for o in report["orders"].values())
    lines += [
        f"targets: p95 response {a['p95_ms']:.1f} ms (< {RESPONSE_TARGET_MS:g} ms: "
        f"{'met' if a['p95_ms'] < RESPONSE_TARGET_MS else 'missed'}); person time up to {worst:.2f}x the episode "
        f"(<= {PERSON_TARGET_X:g}x: {'met' if worst <= PERSON_TARGET_X else 'missed'}; "
        f"Label Studio {LABEL_STUDIO_X:g}x)",
        f"wall {report['wall_s']:.0f} s (labelling {st['labelled_s']:.0f} s)",
    ]
    untimed = [x for o in report["orders"].values() for x in o["untimed"]]
    if untimed:
        lines.append(f"keys whose effect never showed (not timed): {untimed}")
    return "\n".join(lines)


def _json_safe(value: Any) -> Any:
    """``value`` with NaN (a share of no wrong rows, a percentile of no times) as None, for strict JSON."""
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def _episodes(text: str) -> tuple[tuple[str, int], ...]:
    out = []
    for part in text.split(","):
        scenario, _, seed = part.strip().partition(":")
        out.append((scenario, int(seed or 0)))
    return tuple(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    default = ",".join(f"{s}:{k}" for s, k in DEFAULT_EPISODES)
    parser.add_argument("--episodes", type=_episodes, default=DEFAULT_EPISODES, help=f"scenario:seed,… ({default})")
    parser.add_argument("--samples", type=int, default=3, help="answers per phase (default 3)")
    parser.add_argument("--unsure", type=float, default=0.4, help="share of phases the samples disagree on")
    parser.add_argument("--p-wrong", type=float, default=0.6, help="chance a sample of an unsure phase is wrong")
    parser.add_argument("--steady", type=float, default=0.05, help="share of phases every sample gets wrong")
    parser.add_argument("--object-share", type=float, default=0.5, help="chance a wrong reading is a wrong object")
    parser.add_argument("--speed", type=float, default=2.0, choices=(0.5, 1.0, 1.5, 2.0), help="playback speed")
    parser.add_argument("--clip-s", type=float, default=20.0, help="target clip length, s (the review default 20)")
    parser.add_argument(
        "--still-speed", type=float, default=4.0, help="still stretches play this much faster (the review default 4)"
    )
    parser.add_argument("--out", help="also write the numbers as JSON to this file")
    parser.add_argument("--keep", help="work in this folder and keep it (default: a temporary one)")
    args = parser.parse_args(argv)
    if not CHROMIUM.exists():
        print(f"{CHROMIUM} is missing", file=sys.stderr)
        return 1
    kwargs = {
        "episodes": args.episodes,
        "samples": args.samples,
        "unsure": args.unsure,
        "p_wrong": args.p_wrong,
        "steady": args.steady,
        "object_share": args.object_share,
        "speed": args.speed,
        "clip_s": args.clip_s,
        "still_speed": args.still_speed,
    }
    if args.keep:
        Path(args.keep).mkdir(parents=True, exist_ok=True)
        report = run_session(Path(args.keep), **kwargs)
    else:
        with tempfile.TemporaryDirectory(prefix="review-session-") as tmp:
            report = run_session(Path(tmp), **kwargs)
    print(format_report(report))
    if args.out:
        Path(args.out).write_text(json.dumps(_json_safe(report), indent=2, allow_nan=False) + "\n")
    return 0 if all(o["wrong_left"] == 0 for o in report["orders"].values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
