"""The episode's object inventory (reason/inventory.py): the task-text nouns, the one model call per episode
(real test server, real openai backend), its cache entry, re-asks and fallback, and the counts it leaves."""

from __future__ import annotations

import dataclasses
import io
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray
from PIL import Image

from phaselabel.config import FramesConfig, InventoryConfig, ReasonConfig, SegmentConfig
from phaselabel.datasets import synthetic
from phaselabel.datasets.source import SyntheticSource
from phaselabel.episode import Episode
from phaselabel.errors import ConfigError, VideoError
from phaselabel.export.reasoning import read_reasoning, reasoning_document
from phaselabel.reason.backends.base import BackendError
from phaselabel.reason.backends.kinematic import KinematicBackend
from phaselabel.reason.backends.openai_compat import OpenAICompatBackend
from phaselabel.reason.cache import ResponseCache
from phaselabel.reason.evidence import build_evidence
from phaselabel.reason.inventory import (
    INVENTORY_PHASE_INDEX,
    episode_inventory,
    inventory_json_schema,
    inventory_needs_call,
    inventory_request,
    known_inventory,
    normalise_name,
    parse_inventory,
    singular,
    task_nouns,
)
from phaselabel.reason.limits import RequestLimiter
from phaselabel.reason.prompt import build_request
from phaselabel.reason.run import EpisodeReasoning, reason_episode
from phaselabel.reason.schema import AnswerError, answer_json_schema
from phaselabel.run import reason_dataset
from phaselabel.segment.pipeline import Segmentation, segment_episode
from support.oai_server import DEFAULT_OBJECTS, OpenAITestServer, RecordedRequest, default_answer, schema_inventory

CONFIG = ReasonConfig(timeout_s=2.0, max_retries=2, backoff_base_s=0.001, backoff_max_s=0.01, reask_on_invalid=1)
FRAMES = FramesConfig(head_height_px=48, wrist_height_px=48, max_points=2)  # small pictures keep the tests fast
TASK = "put the red mug on the tray"  # task-text nouns: mug, tray (not the server's default cup, box, table)


# ---------------------------------------------------------------------------------------------- task-text nouns
#: Every task text of the synthetic generator and the nouns it names (the scenario's object list also holds
#: the table the objects stand on, which most texts do not mention).
SYNTHETIC_NOUNS = {
    "pick_place": ("cup", "box", "table"),
    "handover": ("cup",),
    "bimanual_lift": ("box",),
    "navigate_then_pick": ("table", "cup"),
    "torso_raise": ("cup", "shelf", "box"),
    "async_bimanual": ("cup", "box"),
    "mobile_manipulation": ("cup", "tray"),
    "long_hold": ("bottle",),
    "hesitation": ("cup", "box"),
    "tremor_still": ("cup",),
    "kitchen": ("cup", "counter", "shelf", "box", "table", "plate"),
    "missed_grasp": ("cup", "box"),
    "regrasp": ("bottle",),
    "continuous_pick_place": ("cup", "box"),
    "continuous_bimanual": ("cup", "box"),
    "hesitation_substeps": ("cup", "box"),
}


@pytest.mark.parametrize(("scenario", "nouns"), SYNTHETIC_NOUNS.items())
def test_task_nouns_of_every_synthetic_task_text(scenario: str, nouns: tuple[str, ...]) -> None:
    episode = synthetic.generate(scenario, seed=0).episode
    assert task_nouns(episode.task) == nouns
    assert set(nouns) <= set(episode.objects)  # never a name the scene does not have


@pytest.mark.parametrize(
    ("task", "nouns"),
    [
        ("pick up the red cup and place it on the shelf", ("cup", "shelf")),
        # the real SO-101 recording in tests/fixtures (meta/tasks.parquet)
        ("Pick the orange cube and place it in the box", ("cube", "box")),
        # Galaxea subtask texts (中文@English, the bundled sample's meta/tasks.jsonl)
        ("用左手抓取杯子@pick up the cup with the left hand", ("cup",)),
        ("把杯子从左手递到右手@hand the cup from the left hand to the right hand", ("cup",)),
        ("用右手放下箱子@put down the box with the right hand", ("box",)),
        ("向前移动底盘@move the base forward", ()),
        ("升高躯干@raise the torso", ()),
        ("向右转@turn right", ()),
        # Galaxea RLDS language_instruction (high@low_zh@low_en): both English parts
        ("Tidy the table@拿起杯子@pick up the cup", ("table", "cup")),
        # BEHAVIOR-1K task names and skill descriptions (DATASETS.md)
        ("picking_up_trash", ("trash",)),
        ("turning_on_radio", ("radio",)),
        ("putting_away_Halloween_decorations", ("decoration",)),
        ("cleaning_up_plates_and_food", ("plate", "food")),
        ("pick up from", ()),
        ("move to", ()),
        # LeRobot hub datasets' task texts (ALOHA sim, PushT, SO-100 lego)
        ("Insert the peg into the socket.", ("peg", "socket")),
        ("Pick up the cube with the right arm and transfer it to the left arm.", ("cube",)),
        ("Push the T-shaped block onto the T-shaped target.", ("block", "target")),
        ("Grasp a lego block and put it in the bin.", ("block", "bin")),
        # lexicon words as nouns, plurals, possessives, subjects, two verbs, amounts, adverbs
        ("put the brush and the cup in the box", ("brush", "cup", "box")),
        ("use the spray bottle to clean the table", ("bottle", "table")),
        ("Pour water from the kettle into the cup", ("water", "kettle", "cup")),
        ("The robot picks up the cup and puts it in the drawer", ("cup", "drawer")),
        ("stack the cups on a stack of plates", ("cup", "plate")),
        ("wipe the table's edge with the sponge", ("table", "sponge")),
        ("go pick up the knives and the batteries", ("knife", "battery")),
        ("Please carefully fold the towel in half", ("towel",)),
        ("", ()),
    ],
)
def test_task_nouns_of_real_task_sentences(task: str, nouns: tuple[str, ...]) -> None:
    assert task_nouns(task) == nouns


@pytest.mark.parametrize(
    ("task", "nouns"),
    [
        # irregular forms the arm lexicon's lemmatiser knows: verbs, not nouns ("goe", "doe", "going")
        ("The robot goes to the shelf and takes the cup", ("shelf", "cup")),
        ("the robot does the dishes", ("dish",)),
        ("going to the kitchen, pick the mug", ("mug",)),
    ],
)
def test_task_nouns_read_the_lexicon_verbs_irregular_forms(task: str, nouns: tuple[str, ...]) -> None:
    assert task_nouns(task) == nouns


#: Words task sentences are made of: verbs, function words, modifiers, robot parts, places and objects.
_TASK_WORDS = (
    "pick up put place move hand carry lift drive then and or the a both it to on in with from of at left "
    "right red small plastic arm hand gripper base table side time cup cups box boxes knives mug tray brush "
    "bottle shelf , . @ 合格"
).split()


@settings(max_examples=200, deadline=None)
@given(st.lists(st.sampled_from(_TASK_WORDS), max_size=14))
def test_task_nouns_names_only_its_own_nouns_once(words: list[str]) -> None:
    text = " ".join(words)
    nouns = task_nouns(text)
    said = {singular(w) for w in words}
    assert len(set(nouns)) == len(nouns) and set(nouns) <= said  # each once, and only what the text says
    assert not set(nouns) & {"arm", "hand", "gripper", "base", "side", "time", "left", "right", "red", "the"}
    assert task_nouns(text.upper()) == nouns  # case does not matter


def test_the_fixture_recording_task_gives_its_objects() -> None:
    path = Path(__file__).parents[1] / "fixtures/lerobot-v3-so101-record-test/meta/tasks.parquet"
    tasks = pq.read_table(path).to_pandas()
    assert [task_nouns(t) for t in tasks.index] == [("cube", "box")]


@pytest.mark.parametrize(
    ("word", "one"),
    [
        ("cups", "cup"),
        ("boxes", "box"),
        ("dishes", "dish"),
        ("batteries", "battery"),
        ("knives", "knife"),
        ("tomatoes", "tomato"),
        ("shoes", "shoe"),
        ("toys", "toy"),
        ("glass", "glass"),
        ("glasses", "glasses"),
        ("scissors", "scissors"),
        ("cactus", "cactus"),
        ("t-shirts", "t-shirt"),
        ("cup", "cup"),
    ],
)
def test_singular(word: str, one: str) -> None:
    assert singular(word) == one


@pytest.mark.parametrize(
    ("name", "normal"),
    [
        (" The Plastic Bottles ", "plastic bottle"),
        ("Cup.", "cup"),
        ("a red_cups", "red cup"),
        ("hand towel", "hand towel"),
        ("left gripper", None),
        ("robot arm", None),
        ("none", None),
        ("unnamed object", None),
        ("", None),
    ],
)
def test_normalise_name(name: str, normal: str | None) -> None:
    assert normalise_name(name) == normal


def test_parse_inventory_normalises_deduplicates_and_bounds() -> None:
    reply = '```json\n{"objects": ["Cups", "the box", "cup", "Left Gripper", "table"]}\n```'
    assert parse_inventory(reply, max_objects=3) == ("cup", "box", "table")
    with pytest.raises(AnswerError, match="4 objects listed, at most 3 are allowed"):
        parse_inventory({"objects": ["cup", "box", "table", "tray"]}, max_objects=3)
    with pytest.raises(AnswerError, match="no object name is left"):
        parse_inventory({"objects": ["gripper", "none"]}, max_objects=3)
    with pytest.raises(AnswerError, match="is not an object name"):
        parse_inventory({"objects": ["the cup that the robot picks up first"]}, max_objects=3)
    with pytest.raises(AnswerError, match=r"objects: Field required; summary: Extra inputs are not permitted"):
        parse_inventory({"summary": "a phase answer"}, max_objects=3)
    with pytest.raises(AnswerError, match="List should have at least 1 item"):
        parse_inventory({"objects": []}, max_objects=3)


def test_inventory_schema_is_strict_and_bounded() -> None:
    assert inventory_json_schema(5) == {
        "type": "object",
        "additionalProperties": False,
        "required": ["objects"],
        "properties": {
            "objects": {
                "type": "array",
                "description": "the objects of the recording, each once, one plain singular name each",
                "items": {"type": "string", "description": "one or two plain words in the singular"},
                "minItems": 1,
                "maxItems": 5,
            }
        },
    }


@pytest.mark.parametrize("field_name", ["head_points", "max_objects"])
@pytest.mark.parametrize("value", [0, -1, 2.5, True])
def test_inventory_config_rejects_bad_values(field_name: str, value: object) -> None:
    with pytest.raises(ConfigError, match=f"InventoryConfig.{field_name} must be an integer >= 1, got {value!r}"):
        InventoryConfig(**{field_name: value})  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------- the model call
HEAD_GREEN = 200
WRIST_BLUE = 200


@dataclass
class Camera:
    """A fake camera that records the times asked: 64x48 head frames (green), 48x48 wrist frames (blue)."""

    head: bool
    calls: list[list[float]] = field(default_factory=list)

    def frames_at(self, times_s: Sequence[float]) -> list[NDArray[np.uint8]]:
        self.calls.append([float(t) for t in times_s])
        out = []
        for _ in times_s:
            img = np.zeros((48, 64 if self.head else 48, 3), np.uint8)
            img[:, :, 1 if self.head else 2] = HEAD_GREEN if self.head else WRIST_BLUE
            out.append(img)
        return out


class BrokenCamera:
    def frames_at(self, times_s: Sequence[float]) -> list[NDArray[np.uint8]]:
        raise VideoError("the head video is truncated", episode="test", field="head")


def _cameras(*, head: bool = True) -> dict[str, Camera]:
    cams = {"left_wrist": Camera(head=False), "right_wrist": Camera(head=False)}
    if head:
        cams["head"] = Camera(head=True)
    return cams


@pytest.fixture(scope="module")
def pick_place() -> tuple[Episode, Segmentation]:
    ep = synthetic.generate("pick_place", seed=0).episode  # 582 frames at 15 Hz, 9 phases
    return ep, segment_episode(ep, SegmentConfig())


def _unlisted(ep: Episode, **changes: Any) -> Episode:
    """The episode without its object list, with the given changes (cameras, task)."""
    return dataclasses.replace(ep, objects=(), **changes)


def _run(srv: OpenAITestServer, ep: Episode, seg: Segmentation, cache: ResponseCache | None = None) -> EpisodeReasoning:
    with OpenAICompatBackend(model="test-vl", base_url=srv.url, api_key="k", config=CONFIG) as backend:
        return reason_episode(ep, seg, backend, config=CONFIG, frames=FRAMES, cache=cache, limiter=RequestLimiter(2))


def inventory_says(objects: list[str]) -> Callable[[RecordedRequest], dict[str, Any]]:
    """A server answer: ``{"objects": objects}`` to the inventory call, the default answer to phases."""

    def answer(request: RecordedRequest) -> dict[str, Any]:
        return {"objects": objects} if request.kind == "inventory" else default_answer(request)

    return answer


def _server_tokens_in(request: RecordedRequest) -> int:
    """The test server's count of input tokens (characters / 4 of every text part, 85 per picture)."""
    chars, pictures = 0, 0
    for message in request.body["messages"]:
        content = message["content"]
        parts = [{"type": "text", "text": content}] if isinstance(content, str) else content
        chars += sum(len(p["text"]) for p in parts if p["type"] == "text")
        pictures += sum(p["type"] == "image_url" for p in parts)
    return chars // 4 + 85 * pictures


def test_one_inventory_call_with_head_pictures_limits_every_phase_and_a_rerun_is_free(
    tmp_path: Path, pick_place: tuple[Episode, Segmentation]
) -> None:
    ep, seg = pick_place
    cams = _cameras()
    episode = _unlisted(ep, cameras=cams)
    n = len(seg.phases)
    answer = inventory_says(["Cups", "the box", "table", "cup", "left gripper"])
    with OpenAITestServer(answer=answer) as srv, ResponseCache(tmp_path / "cache.sqlite") as cache:
        result = _run(srv, episode, seg, cache=cache)
        first = list(srv.requests)
        asked = {name: len(cam.calls) for name, cam in cams.items()}
        again = _run(srv, episode, seg, cache=cache)
        assert len(srv.requests) == len(first)  # the rerun asked nothing, the inventory call included
    assert srv.errors == [] and [p for r in first for p in r.problems] == []

    # one inventory call, before the phases: the task, four head pictures spread over the episode, the schema
    assert [r.kind for r in first] == ["inventory"] + ["phase"] * n
    call = first[0]
    assert call.schema == inventory_json_schema(12)
    assert call.body["response_format"]["json_schema"]["strict"] is True
    assert "Task of the demonstration: move the cup and the box on the table" in call.prompt_text
    assert "4 pictures follow, in time order. Each is the head view" in call.prompt_text
    assert "List at most 12 objects" in call.body["messages"][0]["content"]
    times = [0.0, 194 / 15, 387 / 15, 581 / 15]  # frames 0, 194, 387, 581 of 582
    assert cams["head"].calls[0] == pytest.approx(times)
    assert asked == {"head": n + 1, "left_wrist": n, "right_wrist": n}  # the wrists are not asked for it
    assert len(call.images) == 4
    for jpeg in call.images:
        with Image.open(io.BytesIO(jpeg)) as img:
            pixels = np.asarray(img.convert("RGB"), dtype=float)
        assert pixels.shape == (48, 64, 3)  # the head view alone, not a triptych
        assert pixels[..., 1].mean() > 150 and pixels[..., 2].mean() < 30  # head frames, no wrist frame

    # every phase request lists the inventory and its schema limits object names to it
    for request in first[1:]:
        assert schema_inventory(request) == ["cup", "box", "table"]
        assert "Object list: cup, box, table\n" in request.prompt_text
    assert result.inventory == ("cup", "box", "table") and result.inventory_source == "model"
    inv = result.inventory_call
    assert inv is not None and (inv.attempts, inv.cached, inv.reasked, inv.fallback) == (1, False, False, None)
    assert inv.image_times_s == pytest.approx(times) and inv.request_hash is not None and len(inv.request_hash) == 64
    assert inv.tokens_in == _server_tokens_in(call)
    phase_tokens = sum(p.tokens_in for p in result.phases)
    assert result.totals.requests == n + 1 and result.totals.tokens_in == phase_tokens + inv.tokens_in
    assert result.totals.inventory_sources == {"model": 1}

    # the rerun: the inventory and every phase from the cache
    assert again.inventory == result.inventory and again.inventory_source == "model"
    assert again.inventory_call is not None and again.inventory_call.cached and again.inventory_call.attempts == 0
    assert again.inventory_call.request_hash == inv.request_hash
    assert again.answers == result.answers
    assert (again.totals.requests, again.totals.cached_hits, again.totals.tokens_in) == (0, n + 1, 0)


@pytest.mark.parametrize(
    ("faults", "asks", "source", "names", "reasked", "fallback"),
    [
        (["schema_break"], 2, "model", DEFAULT_OBJECTS, True, None),
        (["schema_break", "schema_break"], 2, "task-text", ("mug", "tray"), False, "invalid_answer"),
        (["500", "500", "500"], 3, "task-text", ("mug", "tray"), False, "retries_exhausted"),
        ([("400", "no such thing")], 1, "task-text", ("mug", "tray"), False, "backend_error"),
    ],
)
def test_an_invalid_inventory_is_asked_again_then_falls_back_to_the_task_text(
    tmp_path: Path,
    pick_place: tuple[Episode, Segmentation],
    faults: list[Any],
    asks: int,
    source: str,
    names: tuple[str, ...],
    reasked: bool,
    fallback: str | None,
) -> None:
    ep, seg = pick_place
    episode = _unlisted(ep, cameras=_cameras(), task=TASK)
    with OpenAITestServer(faults=faults) as srv, ResponseCache(tmp_path / "cache.sqlite") as cache:
        result = _run(srv, episode, seg, cache=cache)
        requests = list(srv.requests)
        call = result.inventory_call
        assert call is not None
        assert (call.request_hash in cache) == (fallback is None)  # only a valid inventory is stored
    assert [r.kind for r in requests] == ["inventory"] * asks + ["phase"] * len(seg.phases)
    if faults[0] == "schema_break":
        assert "Your previous answer was invalid: the reply breaks the inventory schema" in requests[1].prompt_text
    assert result.inventory == names and result.inventory_source == source
    assert (call.attempts, call.reasked, call.fallback) == (asks, reasked, fallback)
    assert (call.error is None) == (fallback is None)
    assert all(schema_inventory(r) == list(names) for r in requests[asks:])
    assert all(p.provenance == ("vl",) for p in result.phases)  # the phases answered within the fallback list
    assert result.totals.requests == asks + len(seg.phases)
    assert result.totals.inventory_sources == {source: 1}


def test_dataset_lists_win_and_no_call_is_made(pick_place: tuple[Episode, Segmentation]) -> None:
    ep, seg = pick_place
    cams = _cameras()
    episode = dataclasses.replace(ep, cameras=cams)
    with OpenAITestServer() as srv:
        result = _run(srv, episode, seg)
        kinds = [r.kind for r in srv.requests]
    assert kinds == ["phase"] * len(seg.phases) and len(cams["head"].calls) == len(seg.phases)
    assert (result.inventory, result.inventory_source, result.inventory_call) == (ep.objects, "dataset", None)
    assert result.totals.inventory_sources == {"dataset": 1}


def test_without_a_head_camera_or_with_a_broken_one_the_task_text_stands_in(
    pick_place: tuple[Episode, Segmentation],
) -> None:
    ep, seg = pick_place
    with OpenAITestServer() as srv:
        wrists_only = _run(srv, _unlisted(ep, cameras=_cameras(head=False), task=TASK), seg)
        broken = _run(srv, _unlisted(ep, cameras={**_cameras(head=False), "head": BrokenCamera()}, task=TASK), seg)
        assert all(r.kind == "phase" for r in srv.requests)
    assert (wrists_only.inventory, wrists_only.inventory_source, wrists_only.inventory_call) == (
        ("mug", "tray"),
        "task-text",
        None,
    )
    assert (broken.inventory, broken.inventory_source) == (("mug", "tray"), "task-text")
    assert broken.inventory_call is not None and broken.inventory_call.fallback == "images"
    assert broken.inventory_call.error == "episode test, field 'head': the head video is truncated"


def test_the_offline_reasoner_never_calls_and_uses_the_task_text(pick_place: tuple[Episode, Segmentation]) -> None:
    ep, seg = pick_place
    cams = _cameras()
    offline = KinematicBackend()
    listed = reason_episode(_unlisted(ep, cameras=cams, task=TASK), seg, offline, config=CONFIG, frames=FRAMES)
    nothing = reason_episode(_unlisted(ep, task=""), seg, offline, config=CONFIG, frames=FRAMES)
    assert cams["head"].calls == []  # no pictures for a backend that cannot see
    assert (listed.inventory, listed.inventory_source, listed.inventory_call) == (("mug", "tray"), "task-text", None)
    assert (nothing.inventory, nothing.inventory_source) == ((), "none")
    assert listed.totals.requests == 0 and listed.totals.inventory_sources == {"task-text": 1}


def test_inventory_needs_call_and_known_inventory(tmp_path: Path, pick_place: tuple[Episode, Segmentation]) -> None:
    ep, _ = pick_place
    unlisted = _unlisted(ep, cameras=_cameras())
    with OpenAITestServer() as srv, ResponseCache(tmp_path / "cache.sqlite") as cache:
        backend = OpenAICompatBackend(model="test-vl", base_url=srv.url, api_key="k", config=CONFIG)
        assert inventory_needs_call(unlisted, backend)
        assert not inventory_needs_call(dataclasses.replace(ep, cameras=_cameras()), backend)  # a list
        assert not inventory_needs_call(_unlisted(ep, cameras=_cameras(head=False)), backend)  # no head camera
        assert not inventory_needs_call(unlisted, KinematicBackend())  # cannot see
        assert known_inventory(unlisted, backend, config=CONFIG, frames=FRAMES, cache=cache) is None
        asked = episode_inventory(unlisted, backend, config=CONFIG, frames=FRAMES, cache=cache)
        known = known_inventory(unlisted, backend, config=CONFIG, frames=FRAMES, cache=cache)
        assert [r.kind for r in srv.requests] == ["inventory"] and srv.requests[0].body["messages"]
        backend.close()
    assert asked.names == DEFAULT_OBJECTS and asked.source == "model"
    assert known is not None and (known.names, known.source) == (DEFAULT_OBJECTS, "model") and known.call
    assert known.call.cached and known.call.request_hash == (asked.call.request_hash if asked.call else "")
    listed = known_inventory(ep, KinematicBackend(), config=CONFIG, frames=FRAMES, cache=None)
    assert listed is not None and (listed.names, listed.source) == (ep.objects, "dataset")


# ---------------------------------------------------------------------------------------------- records and counts
@dataclass
class MixedSource(SyntheticSource):
    """Synthetic episodes, some stripped of their object list, head camera or task text."""

    changes: dict[int, dict[str, Any]] = field(default_factory=dict)

    def load(self, index: int) -> Episode:
        episode = super().load(index)
        return dataclasses.replace(episode, **self.changes.get(index, {}))


def test_reasoning_json_and_the_run_summary_count_inventory_sources(tmp_path: Path) -> None:
    source = MixedSource(
        "mixed",
        [("pick_place", 0, 15.0), ("handover", 0, 15.0), ("long_hold", 0, 15.0), ("tremor_still", 0, 15.0)],
        changes={
            1: {"objects": (), "cameras": _cameras()},  # model
            2: {"objects": (), "cameras": _cameras(head=False)},  # task-text: bottle
            3: {"objects": (), "task": ""},  # none
        },
    )
    with (
        OpenAITestServer() as srv,
        OpenAICompatBackend(model="test-vl", base_url=srv.url, api_key="k", config=CONFIG) as backend,
    ):
        summary = reason_dataset(
            source, tmp_path / "out", indices=[0, 1, 2, 3], backend=backend, config=CONFIG, frames=FRAMES
        )
        n_requests = len(srv.requests)
        assert [r.kind for r in srv.requests].count("inventory") == 1
    assert summary.failed == [] and summary.inventory_sources == {"dataset": 1, "model": 1, "task-text": 1, "none": 1}
    assert summary.reasoning is not None and summary.reasoning["requests"] == n_requests == summary.phases + 1
    written = json.loads((tmp_path / "out" / "reason_summary.json").read_text())
    assert written["inventory_sources"] == {"dataset": 1, "model": 1, "task-text": 1, "none": 1}
    assert "inventory_sources" not in written["reasoning"]  # one place for the counts
    docs = [read_reasoning(tmp_path / "out" / f"episode_{i:06d}" / "reasoning.json") for i in range(4)]
    assert [(d.inventory, d.inventory_source) for d in docs] == [
        (["cup", "box", "table"], "dataset"),
        (list(DEFAULT_OBJECTS), "model"),
        (["bottle"], "task-text"),
        ([], "none"),
    ]
    call = docs[1].inventory_call
    assert call is not None and call.attempts == 1 and not call.cached and len(call.image_times_s) == 4
    assert [d.inventory_call is None for d in docs] == [True, False, True, True]


def test_older_reasoning_files_read_with_inventory_defaults(
    tmp_path: Path, pick_place: tuple[Episode, Segmentation]
) -> None:
    ep, seg = pick_place
    result = reason_episode(ep, seg, KinematicBackend(), config=CONFIG, frames=FRAMES)
    doc = reasoning_document(result)
    assert (doc["inventory"], doc["inventory_source"], doc["inventory_call"]) == (
        ["cup", "box", "table"],
        "dataset",
        None,
    )
    old = {k: v for k, v in doc.items() if not k.startswith("inventory")}
    path = tmp_path / "reasoning.json"
    path.write_text(json.dumps(old))
    assert (read_reasoning(path).inventory, read_reasoning(path).inventory_source) == ([], "none")
    path.write_text(json.dumps({**old, "inventory": ["cup"]}))  # names without a source: the dataset's
    assert (read_reasoning(path).inventory, read_reasoning(path).inventory_source) == (["cup"], "dataset")


def test_the_inventory_request_is_no_phase(pick_place: tuple[Episode, Segmentation]) -> None:
    ep, _ = pick_place
    request = inventory_request(_unlisted(ep, cameras=_cameras()), config=InventoryConfig(head_points=2), frames=FRAMES)
    assert request.phase_index == INVENTORY_PHASE_INDEX and request.inventory == ()
    assert request.image_times_s == pytest.approx((0.0, 581 / 15)) and len(request.images) == 2
    assert request.prompt == (
        "Task of the demonstration: move the cup and the box on the table\n\n"
        "2 pictures follow, in time order. Each is the head view with its time written on it: picture 1 at "
        "0.00 s, picture 2 at 38.73 s.\n\n"
        "List the objects of this recording.\n"
        'Reply with the JSON object only: {"objects": [names]}.\n'
    )


def test_build_request_takes_the_inventory_over_the_dataset_list(pick_place: tuple[Episode, Segmentation]) -> None:
    ep, seg = pick_place
    evidence = build_evidence(ep, seg)[0]
    given = build_request(ep, evidence, images=(), image_times_s=(), inventory=("mug", "tray"))
    default = build_request(ep, evidence, images=(), image_times_s=())
    assert given.inventory == ("mug", "tray") and given.schema == answer_json_schema(("mug", "tray"))
    assert "Object list: mug, tray\n" in given.prompt
    assert default.inventory == ep.objects and "Object list: cup, box, table\n" in default.prompt


def test_the_inventory_call_finds_the_structured_mode_a_server_takes(pick_place: tuple[Episode, Segmentation]) -> None:
    ep, seg = pick_place
    with OpenAITestServer(reject_structured=["json_schema"]) as srv:
        result = _run(srv, _unlisted(ep, cameras=_cameras()), seg)
        requests = list(srv.requests)
    assert [(r.kind, r.structured, r.fault) for r in requests[:2]] == [
        ("inventory", "json_schema", "rejected"),
        ("inventory", "json_object", "ok"),
    ]
    assert requests[1].schema == inventory_json_schema(12) and requests[1].problems == []  # schema in the prompt
    assert all(r.structured == "json_object" for r in requests[2:])  # the phases keep what worked
    assert result.inventory == DEFAULT_OBJECTS and result.inventory_source == "model"
    assert result.inventory_call is not None and result.inventory_call.attempts == 1  # a rejected mode is no call


# ---------------------------------------------------------------------------------------------- samples and errors
def _run_config(
    srv: OpenAITestServer, ep: Episode, seg: Segmentation, config: ReasonConfig, cache: ResponseCache
) -> EpisodeReasoning:
    with OpenAICompatBackend(model="test-vl", base_url=srv.url, api_key="k", config=config) as backend:
        return reason_episode(ep, seg, backend, config=config, frames=FRAMES, cache=cache, limiter=RequestLimiter(2))


def test_with_samples_the_inventory_is_one_call_at_the_ordinary_temperature_and_keeps_its_cache_key(
    tmp_path: Path, pick_place: tuple[Episode, Segmentation]
) -> None:
    ep, seg = pick_place
    episode = _unlisted(ep, cameras=_cameras())
    n = len(seg.phases)
    one = dataclasses.replace(CONFIG, temperature=0.1, seed=7)
    three = dataclasses.replace(one, samples=3, sample_temperature=0.9)
    with ResponseCache(tmp_path / "cache.sqlite") as cache:
        with OpenAITestServer() as srv:
            sampled = _run_config(srv, episode, seg, three, cache)
            first = list(srv.requests)
        with OpenAITestServer() as srv:  # one answer per phase: new phase keys, the inventory's is the same
            single = _run_config(srv, episode, seg, one, cache)
            second = list(srv.requests)
        with OpenAITestServer() as srv:  # other sample settings: the inventory is still cached
            other = _run_config(srv, episode, seg, dataclasses.replace(three, samples=2, sample_temperature=0.5), cache)
            third = list(srv.requests)
    assert [r.kind for r in first] == ["inventory"] + ["phase"] * (3 * n)
    inventory, phases = first[0], first[1:]
    assert (inventory.body["temperature"], inventory.body["seed"]) == (0.1, 7)  # one call, as with one answer
    assert [r.body["temperature"] for r in phases] == [0.9] * (3 * n)
    assert [sorted(r.body["seed"] for r in phases[3 * i : 3 * i + 3]) for i in range(n)] == [[7, 8, 9]] * n
    assert sampled.params == {
        "temperature": 0.1,
        "seed": 7,
        "max_tokens": 700,
        "structured": "auto",
        "sample_temperature": 0.9,
    }
    inv = sampled.inventory_call
    assert inv is not None and (inv.attempts, inv.cached) == (1, False) and inv.request_hash is not None

    assert [r.kind for r in second] == ["phase"] * n  # the inventory came from the cache
    assert [(r.body["temperature"], r.body["seed"]) for r in second] == [(0.1, 7)] * n
    assert single.params == {"temperature": 0.1, "seed": 7, "max_tokens": 700, "structured": "auto"}
    assert single.inventory_call is not None and single.inventory_call.cached
    assert single.inventory_call.request_hash == inv.request_hash
    assert [r.kind for r in third] == ["phase"] * (2 * n) and {r.body["temperature"] for r in third} == {0.5}
    assert other.inventory_call is not None and other.inventory_call.cached
    assert other.inventory_call.request_hash == inv.request_hash
    assert sampled.inventory == single.inventory == other.inventory == DEFAULT_OBJECTS


def test_backend_errors_name_the_inventory_request_and_phases_as_before(
    pick_place: tuple[Episode, Segmentation],
) -> None:
    ep, seg = pick_place
    episode = _unlisted(ep, cameras=_cameras(), task=TASK)
    request = inventory_request(episode, config=CONFIG.inventory, frames=FRAMES)
    phase = build_request(episode, build_evidence(episode, seg)[3], images=request.images[:1], image_times_s=(0.0,))
    with OpenAITestServer(faults=[("400", "no such thing")] * 2) as srv:
        with OpenAICompatBackend(model="test-vl", base_url=srv.url, api_key="k", config=CONFIG) as backend:
            with pytest.raises(BackendError) as inventory_error:
                backend.complete(request)
            with pytest.raises(BackendError) as phase_error:
                backend.complete(phase)
        where = f"model 'test-vl' at {srv.url}"
    assert str(inventory_error.value) == (
        f"{where}: the object-inventory request of episode 'synthetic:pick_place:0@15Hz': "
        "Error code: 400 - no such thing"
    )
    assert (
        str(phase_error.value)
        == f"{where}: episode 'synthetic:pick_place:0@15Hz' phase 3: Error code: 400 - no such thing"
    )
    with OpenAITestServer(faults=[("400", "no such thing")]) as srv:  # what a failed inventory call records
        result = _run(srv, episode, seg)
        where = f"model 'test-vl' at {srv.url}"
    assert result.inventory_call is not None and result.inventory_call.fallback == "backend_error"
    assert result.inventory_call.error == (
        f"{where}: the object-inventory request of episode 'synthetic:pick_place:0@15Hz': "
        "Error code: 400 - no such thing"
    )
