"""The object inventory of an episode (design §3): the names every phase answer may use, and where they came from.

:func:`episode_inventory` decides, once per episode and before its phases, in this order:

* ``dataset``: the episode has its own object list (:attr:`~phaselabel.episode.Episode.objects`, from a
  mapping file's ``[objects]`` or the dataset's metadata); it is used as is.
* ``model``: no list, a visual backend and a head camera: **one** call (:func:`inventory_request`) with the
  task text and :attr:`~phaselabel.config.InventoryConfig.head_points` head-camera pictures spread over the
  episode, answered ``{"objects": [names]}`` and validated by :class:`InventoryAnswer` (names normalised by
  :func:`normalise_name`, at most :attr:`~phaselabel.config.InventoryConfig.max_objects`). The call goes
  through the same backend, request limiter, retries, re-asks with the validation error and response cache
  as a phase call; its system prompt and schema are its own, so its cache key never meets a phase's, and a
  rerun takes it from the cache. It is one answer whatever ``ReasonConfig.samples``: sent at the ordinary
  ``temperature`` and seed (never the sample temperature), so its cache key does not depend on the sample
  settings.
* ``task-text``: the offline (non-visual) backend, an episode without a head camera, or a model call that
  still failed after its retries and re-asks: the nouns of the task text (:func:`task_nouns`).
* ``none``: no list and no noun in the task text (or no task text).

A non-visual backend never makes the call. For dry runs that count calls, :func:`inventory_needs_call` says
whether an episode's inventory takes a model call, and :func:`known_inventory` gives the inventory when it is
known without one (a cached answer included).
"""

from __future__ import annotations

import logging
import re
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import partial
from importlib.resources import files
from string import Template
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator, model_validator

from phaselabel.aggregate.lexicon import LEXICON, lemma
from phaselabel.config import FramesConfig, InventoryConfig, ReasonConfig
from phaselabel.episode import Episode
from phaselabel.errors import VideoError
from phaselabel.reason.backends.base import INVENTORY_PHASE_INDEX, Backend, BackendError, BackendReply, PhaseRequest
from phaselabel.reason.cache import ResponseCache
from phaselabel.reason.evidence import PhaseEvidence
from phaselabel.reason.images import Camera, encode_jpeg, phase_time_points, triptych
from phaselabel.reason.limits import RequestLimiter
from phaselabel.reason.prompt import images_text
from phaselabel.reason.retry import call_with_retries
from phaselabel.reason.schema import UNNAMED_OBJECT, AnswerError, extract_json
from phaselabel.segment.pipeline import Phase

__all__ = [
    "INVENTORY_PHASE_INDEX",
    "INVENTORY_PROMPT_TEMPLATE",
    "INVENTORY_SOURCES",
    "INVENTORY_SYSTEM_TEMPLATE",
    "EpisodeInventory",
    "InventoryAnswer",
    "InventoryCall",
    "InventoryFallback",
    "InventorySource",
    "episode_inventory",
    "inventory_json_schema",
    "inventory_needs_call",
    "inventory_request",
    "known_inventory",
    "normalise_name",
    "parse_inventory",
    "singular",
    "task_nouns",
]

log = logging.getLogger(__name__)

InventorySource = Literal["dataset", "model", "task-text", "none"]
#: Where an inventory can come from, in the order :func:`episode_inventory` tries them.
INVENTORY_SOURCES: tuple[InventorySource, ...] = ("dataset", "model", "task-text", "none")
#: Why a model inventory fell back to the task text (the phase fallback reasons of :mod:`phaselabel.reason.run`).
InventoryFallback = Literal["invalid_answer", "retries_exhausted", "backend_error", "images"]
_HEAD: Camera = "head"


def _load(name: str) -> str:
    return files("phaselabel.reason").joinpath("prompts", name).read_text(encoding="utf-8").strip()


#: The inventory call's system prompt, a :class:`string.Template` text (``$max_objects``).
INVENTORY_SYSTEM_TEMPLATE = _load("inventory_system.txt")
#: The inventory call's user prompt, a :class:`string.Template` text (``$task``, ``$images``).
INVENTORY_PROMPT_TEMPLATE = _load("inventory.txt")

# ---------------------------------------------------------------------------------------------- words
#: The robot's own parts: an answer naming one of them (``"left gripper"``) names no object of the scene.
_ROBOT_PARTS = frozenset(
    {
        "robot", "robot's", "arm", "hand", "gripper", "finger", "thumb", "wrist", "elbow", "shoulder", "torso",
        "chassis", "effector", "end-effector", "claw",
    }
)  # fmt: skip
#: Never an object of a task sentence: robot parts (also ``base``, ``head``: "move the base forward"), places
#: and directions, amounts ("a stack of plates" names plates) and actions named as nouns ("adjust the grip").
_NOT_OBJECTS = _ROBOT_PARTS | frozenset(
    {
        "base", "head", "body", "camera", "joint",
        "time", "place", "position", "location", "spot", "side", "area", "region", "space", "direction", "way",
        "end", "edge", "corner", "top", "bottom", "middle", "center", "centre", "front", "rear", "half",
        "distance", "height", "moment", "room", "kitchen", "bedroom", "bathroom", "hallway", "corridor", "office",
        "home", "house", "scene", "view", "workspace",
        "set", "pair", "group", "pile", "stack", "bunch", "piece", "lot", "number", "bit", "couple", "handful",
        "grip", "grasp", "hold", "motion", "movement", "move", "push", "pull", "turn", "twist", "lift", "release",
        "reach", "touch", "pass", "transfer", "handover", "approach", "contact", "return", "wait", "pause", "stop",
        "step", "task", "goal", "use", "action",
    }
)  # fmt: skip
#: Articles, quantifiers and possessives: each starts a noun phrase.
_DETERMINERS = frozenset(
    {
        "a", "an", "the", "this", "that", "these", "those", "some", "any", "all", "both", "each", "every",
        "another", "its", "their", "his", "her", "my", "your", "our", "one", "two", "three", "four", "five",
        "six", "several", "few", "many", "more", "most", "no", "either", "neither",
    }
)  # fmt: skip
_PRONOUNS = frozenset(
    {
        "it", "them", "they", "itself", "themselves", "something", "anything", "everything", "nothing",
        "someone", "one's", "ones", "he", "she", "him", "we", "you", "i", "me", "us", "what", "which", "who",
    }
)  # fmt: skip
_PREPOSITIONS = frozenset(
    {
        "on", "onto", "in", "into", "inside", "from", "toward", "towards", "with", "without", "at", "of",
        "under", "underneath", "over", "above", "below", "beneath", "behind", "beside", "besides", "between",
        "near", "next", "by", "off", "out", "up", "down", "through", "across", "around", "along", "against",
        "for", "via", "within", "upon", "using", "beyond", "past", "like", "about", "among", "atop",
    }
)  # fmt: skip
#: "and"/"or" join noun phrases as often as clauses: a verb after them must not end the clause.
_AND = frozenset({"and", "or", "nor", "&"})
#: Words after which a new clause starts, with a verb.
_CLAUSE = frozenset({"then", "while", "before", "after", "until", "till", "so", "but", "when", "once", "as", "if"})
#: Adverbs and particles: they end a noun phrase but not a clause's verb slot ("please pick up", "then carefully put").
_ADVERBS = frozenset(
    {
        "please", "carefully", "slowly", "quickly", "gently", "firmly", "neatly", "properly", "fully",
        "completely", "again", "also", "just", "only", "now", "finally", "there", "here", "away", "back",
        "forward", "forwards", "backward", "backwards", "together", "apart", "aside", "elsewhere", "upright",
        "straight", "ahead", "sideways", "not", "first", "second", "last", "simultaneously", "respectively",
    }
)  # fmt: skip
#: Colours, sizes, positions, materials and states: modifiers, never the head of a noun phrase.
_MODIFIERS = frozenset(
    {
        # colours
        "red", "green", "blue", "yellow", "orange", "purple", "pink", "black", "white", "grey", "gray", "brown",
        "beige", "silver", "gold", "golden", "cyan", "magenta", "violet", "transparent", "dark", "colored",
        "coloured", "colorful", "colourful",
        # sizes and shapes
        "small", "smaller", "smallest", "large", "larger", "largest", "big", "bigger", "biggest", "little",
        "tiny", "huge", "tall", "short", "long", "wide", "narrow", "thin", "thick", "heavy", "round", "square",
        "rectangular", "circular", "flat", "cylindrical",
        # positions and order
        "left", "right", "upper", "lower", "inner", "outer", "far", "nearest", "closest", "other", "same",
        "opposite", "final", "third", "remaining", "middle", "central", "leftmost", "rightmost", "topmost",
        # materials and states
        "plastic", "wooden", "metal", "metallic", "ceramic", "soft", "hard", "empty", "full", "new", "old",
        "clean", "dirty", "wet", "closed", "opened", "shiny", "used", "fresh", "ripe", "hot", "cold", "warm",
        "whole", "single", "double", "correct", "proper", "given", "designated", "nearby",
    }
)  # fmt: skip
#: Suffixes of hyphenated modifiers ("T-shaped", "light-blue" is caught by its colour).
_MODIFIER_SUFFIXES = ("-shaped", "-colored", "-coloured", "-sized", "-like", "-looking", "-sided")
#: Verbs of tasks the arm lexicon does not list (it lists what arms do; tasks also say what the robot does).
_TASK_VERBS = frozenset(
    {
        "stack", "unstack", "load", "unload", "store", "hang", "organize", "organise", "sort", "fill", "throw",
        "toss", "discard", "serve", "make", "find", "locate", "search", "look", "navigate", "walk", "drive",
        "give", "receive", "deliver", "rearrange", "tidy", "wash", "rinse", "dry", "peel", "pack", "unpack",
        "cook", "heat", "boil", "fry", "bake", "attach", "detach", "remove", "replace", "swap", "switch",
        "cover", "uncover", "wrap", "unwrap", "zip", "unzip", "tie", "untie", "roll", "unroll", "shut", "lock",
        "unlock", "check", "inspect", "climb", "follow", "gather", "assemble", "disassemble", "build",
        "separate", "extract", "knock", "drag", "get", "clear", "declutter", "mop", "vacuum", "dispose",
        "recycle", "feed", "hand", "bring", "empty", "flip", "put", "move", "go", "come", "let", "sit", "fold",
    }
)  # fmt: skip
#: Every verb: the first word of each arm-lexicon phrase, and the task verbs (descriptive lexicon entries dropped).
_VERBS = (frozenset(p.split()[0] for p in LEXICON) | _TASK_VERBS) - {
    "n/a", "near", "none", "nothing", "no", "still", "stationary", "inactive", "home", "free",
}  # fmt: skip
_IRREGULAR_VERBS = {
    "took": "take", "taken": "take", "held": "hold", "brought": "bring", "caught": "catch", "laid": "lay",
    "kept": "keep", "went": "go", "gone": "go", "came": "come", "drew": "draw", "drawn": "draw", "swept": "sweep",
    "threw": "throw", "thrown": "throw", "hung": "hang", "gave": "give", "given": "give", "made": "make",
    "found": "find", "got": "get", "left": "leave", "drove": "drive", "driven": "drive", "shook": "shake",
}  # fmt: skip
_IRREGULAR_PLURALS = {
    "knives": "knife", "leaves": "leaf", "shelves": "shelf", "halves": "half", "loaves": "loaf",
    "scarves": "scarf", "wolves": "wolf", "calves": "calf", "lives": "life", "wives": "wife", "people": "person",
    "men": "man", "women": "woman", "children": "child", "feet": "foot", "teeth": "tooth", "mice": "mouse",
    "geese": "goose", "tomatoes": "tomato", "potatoes": "potato", "cookies": "cookie", "movies": "movie",
    "pies": "pie", "ties": "tie", "brownies": "brownie", "calories": "calorie",
}  # fmt: skip
#: Words ending in ``s`` that are singular, or have no singular worth the name.
_NO_SINGULAR = frozenset(
    {
        "glasses", "scissors", "pliers", "tongs", "tweezers", "pants", "jeans", "shorts", "clothes", "dice",
        "lens", "bus", "gas", "canvas", "atlas", "chess", "tennis", "series", "species", "news", "chassis",
        "headphones", "earphones", "goggles", "binoculars", "trousers", "leggings", "pajamas", "pyjamas",
    }
)  # fmt: skip
#: Names an answer may give that mean no object.
_NO_NAME = frozenset({"", "null", "none", "nothing", "n/a", "na", "unknown", "no object", "object", UNNAMED_OBJECT})
_TOKEN = re.compile(r"[a-z]+(?:['’-][a-z]+)*|[.,;:!?()\[\]]")
_BOUNDARY = frozenset(".,;:!?()[]")
_LATIN = re.compile(r"[A-Za-z]")
_NAME_EDGES = " \t\r\n\"'`.,;:!?()[]{}*"
_MAX_NAME_CHARS = 40
_MAX_NAME_WORDS = 4


def singular(word: str) -> str:
    """The singular of a lower-case English noun, where it is obvious.

    Irregular plurals from a short table (``knives`` → ``knife``, ``tomatoes`` → ``tomato``); ``-ies`` → ``-y``
    (``batteries``); ``-ches``/``-shes``/``-xes``/``-zzes`` lose ``es`` (``boxes``, ``dishes``); any other final
    ``s`` goes (``cups``, ``shoes``), except after ``s``, ``u`` or ``i`` (``glass``, ``cactus``, ``iris``) and for
    words without a proper singular (``scissors``, ``glasses``, ``lens``). A hyphenated word changes its last part.
    """
    if word in _IRREGULAR_PLURALS:
        return _IRREGULAR_PLURALS[word]
    if word in _NO_SINGULAR or len(word) <= 3 or word.endswith(("ss", "us", "is")) or not word.endswith("s"):
        return word
    if word.endswith("ies") and len(word) > 4:
        return word[:-3] + "y"
    if word.endswith(("ches", "shes", "xes", "zzes")):
        return word[:-2]
    return word[:-1]


def _verb(word: str) -> str | None:
    """The verb ``word`` is a form of (``picking`` → ``pick``, ``placed`` → ``place``), or None.

    The task verbs' irregular forms first, then the arm lexicon's lemmatiser
    (:func:`phaselabel.aggregate.lexicon.lemma`) over the verbs; a lemma that is no verb is None.
    """
    if word in _IRREGULAR_VERBS:
        return _IRREGULAR_VERBS[word]
    stem = lemma(word, _VERBS)
    return stem if stem in _VERBS else None


def _is_modifier(word: str) -> bool:
    return word in _MODIFIERS or word.endswith(_MODIFIER_SUFFIXES)


def _head(phrase: Sequence[str]) -> str | None:
    """The head noun of a noun phrase: its last word that is no modifier, in the singular; None for a non-object."""
    nouns = [w for w in phrase if not _is_modifier(w)]
    if not nouns:
        return None
    head = singular(nouns[-1])
    return None if head in _NOT_OBJECTS or len(head) < 2 else head


def _english(text: str) -> str:
    """The Latin-script parts of a bilingual text (Galaxea ``中文@English``), clause-separated; ``_`` as spaces."""
    parts = [p for p in text.split("@") if _LATIN.search(p)]
    return " . ".join(parts).replace("_", " ").lower()


def task_nouns(task: str) -> tuple[str, ...]:
    """The objects a task sentence names: the head nouns of its noun phrases, in order, each once.

    A small rule-based chunker, no tagger: the text (its Latin-script parts, ``_`` read as a space) is split
    into words; punctuation, conjunctions (``then``, ``while``, ``and`` …), prepositions, articles and
    quantifiers, pronouns and adverbs end a noun phrase. A verb — a form of a word of the arm lexicon
    (:data:`phaselabel.aggregate.lexicon.LEXICON`) or of a few task verbs (``stack``, ``drive``, ``hand`` …) —
    is dropped where a verb stands: at the start of a clause (the text's start, after punctuation, ``then``,
    ``to`` …, or right after another verb), and after ``and``/``or`` unless it ends the clause (``the cup
    and brush``); an inflected verb right after a noun ends the phrase (``the robot picks up``). Elsewhere a
    lexicon word is a noun (``the brush``). Of each phrase the last word that is not a listed colour, size,
    position, material or state (``red``, ``small``, ``left``, ``plastic``, ``empty``, ``T-shaped`` …) is the
    head, put in the singular (:func:`singular`); robot parts (``hand``, ``gripper``, ``base``), places and
    directions (``side``, ``top``, ``time``) and action nouns (``grip``) are dropped.

    Examples:
        ``"pick up the red cup and place it on the shelf"`` → ``("cup", "shelf")``;
        ``"用左手抓取杯子@pick up the cup with the left hand"`` → ``("cup",)``;
        ``"picking_up_trash"`` → ``("trash",)``.
    """
    tokens = [t.replace("’", "'") for t in _TOKEN.findall(_english(task))]
    names: list[str] = []
    phrase: list[str] = []

    def close() -> None:
        if phrase:
            head = _head(phrase)
            if head is not None:
                names.append(head)
            phrase.clear()

    verb_slot = True  # a verb may stand here (clause start, or right after a verb)
    after_and = False
    for i, token in enumerate(tokens):
        following = tokens[i + 1] if i + 1 < len(tokens) else None
        possessive = token.endswith("'s")
        word = token[:-2] if possessive else token
        if token in _BOUNDARY or word in _CLAUSE or word == "to":
            close()
            verb_slot, after_and = True, False
            continue
        if word in _AND:
            close()
            verb_slot, after_and = True, True
            continue
        if word in _ADVERBS:
            close()
            continue
        if word in _DETERMINERS or word in _PRONOUNS or word in _PREPOSITIONS:
            close()
            verb_slot = after_and = False
            continue
        lemma = _verb(word)
        if lemma is not None:
            clause_ends = following is None or following in _BOUNDARY or following in _AND | _CLAUSE
            if verb_slot and not (after_and and clause_ends):
                close()
                after_and = False
                continue  # the verb; the slot stays open for a second one ("go pick up")
            if phrase and lemma != word and not _is_modifier(phrase[-1]):
                close()  # "the robot picks up": an inflected verb after a noun
                verb_slot, after_and = True, False
                continue
        verb_slot = after_and = False
        phrase.append(word)
        if possessive:
            close()  # "the table's edge": the owner is a phrase of its own
    close()
    return tuple(dict.fromkeys(names))


def normalise_name(name: str) -> str | None:
    """One object name of a model's inventory, normalised: lower-case, trimmed, single spaces, no leading
    article, the last word in the singular (``" The Plastic Bottles "`` → ``"plastic bottle"``).

    Returns:
        The name, or None for a name that means no object (``""``, ``null``, ``none``, ``object``, the
        offline placeholder) or a robot part (``"left gripper"``).

    Raises:
        ValueError: the name is longer than a few words (a sentence, not a name).

    A name made only of robot-part words (``"gripper"``, ``"left hand"``, ``"robot arm"``) is a robot part;
    ``"hand towel"`` is not.
    """
    words = name.replace("_", " ").lower().strip(_NAME_EDGES).split()
    while words and words[0] in ("a", "an", "the", "some"):
        words = words[1:]
    if not words:
        return None
    words[-1] = singular(words[-1].strip(_NAME_EDGES))
    text = " ".join(w for w in words if w)
    if text in _NO_NAME or all(w in _ROBOT_PARTS or w in ("left", "right") for w in words):
        return None
    if len(words) > _MAX_NAME_WORDS or len(text) > _MAX_NAME_CHARS:
        raise ValueError(
            f"{name!r} is not an object name: use one to {_MAX_NAME_WORDS} plain words "
            f"(at most {_MAX_NAME_CHARS} characters)"
        )
    return text


# ---------------------------------------------------------------------------------------------- the answer
class InventoryAnswer(BaseModel):
    """The inventory call's answer: ``{"objects": [names]}``.

    Validation normalises every name (:func:`normalise_name`), drops those that mean no object or a robot
    part, removes repeats (first kept) and, with ``context={"max_objects": n}``, refuses more than ``n`` names.
    """

    model_config = ConfigDict(extra="forbid")
    objects: list[str] = Field(
        min_length=1, description="the objects of the recording, each once, one plain singular name each"
    )

    @field_validator("objects")
    @classmethod
    def _normalised(cls, names: list[str]) -> list[str]:
        kept = [n for n in (normalise_name(name) for name in names) if n is not None]
        if not kept:
            raise ValueError("no object name is left once placeholders ('none', 'object') and robot parts are dropped")
        return list(dict.fromkeys(kept))

    @model_validator(mode="after")
    def _bounded(self, info: ValidationInfo) -> InventoryAnswer:
        most = (info.context or {}).get("max_objects")
        if most is not None and len(self.objects) > most:
            raise ValueError(
                f"{len(self.objects)} objects listed, at most {most} are allowed: keep the ones the task is about"
            )
        return self


def inventory_json_schema(max_objects: int) -> dict[str, Any]:
    """The JSON schema sent with the inventory call: ``{"objects": [1 … max_objects strings]}``, strict."""
    return {
        "type": "object",
        "additionalProperties": False,
        "required": ["objects"],
        "properties": {
            "objects": {
                "type": "array",
                "description": InventoryAnswer.model_fields["objects"].description,
                "items": {"type": "string", "description": "one or two plain words in the singular"},
                "minItems": 1,
                "maxItems": max_objects,
            }
        },
    }


def parse_inventory(data: str | dict[str, Any], *, max_objects: int) -> tuple[str, ...]:
    """Validate an inventory reply (text or parsed JSON): the normalised names, in the answer's order.

    Raises:
        AnswerError: not JSON, not the schema, no name left, or more than ``max_objects`` names; the message
            is fit to send back to the model.
    """
    raw = extract_json(data) if isinstance(data, str) else data
    if not isinstance(raw, dict):
        raise AnswerError(f"the reply must be a JSON object, got {type(raw).__name__}")
    try:
        answer = InventoryAnswer.model_validate(raw, context={"max_objects": max_objects})
    except ValidationError as exc:
        problems = "; ".join(f"{'.'.join(map(str, e['loc'])) or '(root)'}: {e['msg']}" for e in exc.errors()[:6])
        raise AnswerError(f"the reply breaks the inventory schema: {problems}") from None
    return tuple(answer.objects)


# ---------------------------------------------------------------------------------------------- the call
class InventoryCall(BaseModel):
    """How a model inventory was asked for; written and read as ``reasoning.json`` ``inventory_call``.

    Attributes:
        cached: the answer came from the response cache (no call made).
        reasked: the valid answer came after a re-ask with the validation error.
        attempts: backend calls made (retries and re-asks included; 0 for a cache hit or a picture failure).
        tokens_in: input tokens of every call.
        tokens_out: output tokens of every call.
        latency_s: wall time of every call together, seconds.
        request_hash: the request's cache key (None when the pictures could not be made).
        image_times_s: times of the head-camera pictures sent, seconds from the episode start.
        image_bytes: JPEG bytes of the pictures sent (per call).
        fallback: why the task-text nouns replaced the model's list (None when the model's list stands).
        error: the last error of a failed call.
    """

    model_config = ConfigDict(frozen=True, extra="ignore")
    cached: bool = False
    reasked: bool = False
    attempts: int = Field(default=0, ge=0)
    tokens_in: int = Field(default=0, ge=0)
    tokens_out: int = Field(default=0, ge=0)
    latency_s: float = Field(default=0.0, ge=0)
    request_hash: str | None = None
    image_times_s: tuple[float, ...] = ()
    image_bytes: int = Field(default=0, ge=0)
    fallback: InventoryFallback | None = None
    error: str | None = None


@dataclass(frozen=True, kw_only=True)
class EpisodeInventory:
    """An episode's inventory and where it came from.

    Attributes:
        names: the object names every phase answer may use (empty: names are free).
        source: ``dataset``, ``model``, ``task-text`` or ``none`` (see the module docstring).
        call: the model call, when one was due (its answer may have come from the cache, or have failed so
            that ``source`` is ``task-text`` or ``none``); None without one.
    """

    names: tuple[str, ...]
    source: InventorySource
    call: InventoryCall | None = None


def inventory_needs_call(episode: Episode, backend: Backend) -> bool:
    """Whether the episode's inventory takes a model call: no object list, a visual backend, a head camera.

    The call may still be answered by the response cache; a dry run that counts calls counts it as one.
    """
    return not episode.objects and bool(backend.visual) and _HEAD in episode.cameras


def _from_task(episode: Episode, config: InventoryConfig, call: InventoryCall | None = None) -> EpisodeInventory:
    nouns = task_nouns(episode.task)[: config.max_objects]
    return EpisodeInventory(names=nouns, source="task-text" if nouns else "none", call=call)


def _episode_span(episode: Episode) -> PhaseEvidence:
    """The ``evidence`` of the inventory request: the whole episode, no facts (no reasoner reads it)."""
    phase = Phase(
        index=INVENTORY_PHASE_INDEX,
        start_frame=0,
        end_frame=episode.n_frames,
        start_s=0.0,
        end_s=episode.duration_s,
        label="STABLE",
        arm_state="STABLE",
        base_label="STABLE",
        torso_label="STABLE",
        context=(),
        events=(),
    )
    return PhaseEvidence(phase=phase, task=episode.task, inventory=(), arms={}, base_moving=False)


def inventory_request(
    episode: Episode, *, config: InventoryConfig, frames: FramesConfig, repeat: int = 0
) -> PhaseRequest:
    """The inventory call of one episode: its own system prompt, the task text, the head pictures, the schema.

    The pictures are ``config.head_points`` head-camera frames evenly spaced from the episode's first to its
    last frame and snapped to frames (:func:`~phaselabel.reason.images.phase_time_points` over the whole
    episode; a shorter episode gives fewer), each the head view alone at ``frames.head_height_px`` with its
    time written on it, JPEG at ``frames.jpeg_quality``. ``phase_index`` is :data:`INVENTORY_PHASE_INDEX`.

    Raises:
        KeyError: the episode has no head camera (see :func:`inventory_needs_call`).
        VideoError: the head camera cannot deliver the frames.
    """
    camera = episode.cameras[_HEAD]
    points = replace(frames, min_points=config.head_points, max_points=config.head_points)
    times = tuple(phase_time_points(0.0, episode.duration_s, fps=episode.fps, config=points))
    shots = camera.frames_at(times)
    if len(shots) != len(times):
        raise VideoError(
            f"camera 'head' returned {len(shots)} frames for {len(times)} times",
            episode=episode.episode_id,
            field=_HEAD,
        )
    images = tuple(
        encode_jpeg(triptych({_HEAD: shot}, time_s=t, config=frames), quality=frames.jpeg_quality)
        for t, shot in zip(times, shots, strict=True)
    )
    prompt = Template(INVENTORY_PROMPT_TEMPLATE).substitute(
        task=episode.task.strip() or "(not given)", images=images_text(times, views=(_HEAD,))
    )
    return PhaseRequest(
        episode_id=episode.episode_id,
        episode_index=episode.episode_index,
        phase_index=INVENTORY_PHASE_INDEX,
        system=Template(INVENTORY_SYSTEM_TEMPLATE).substitute(max_objects=config.max_objects),
        prompt=prompt.strip() + "\n",
        images=images,
        image_times_s=times,
        inventory=(),
        schema=inventory_json_schema(config.max_objects),
        evidence=_episode_span(episode),
        repeat=repeat,
    )


class _Calls:
    """Runs the inventory's backend calls under the limiter and adds up their cost."""

    def __init__(self, backend: Backend, request: PhaseRequest, limiter: RequestLimiter) -> None:
        self.backend, self.request, self.limiter = backend, request, limiter
        self.attempts = self.tokens_in = self.tokens_out = 0
        self.latency_s = 0.0

    def call(self, feedback: str | None) -> BackendReply:
        with self.limiter.slot():
            started = time.perf_counter()
            self.attempts += 1
            try:
                reply = self.backend.complete(self.request, feedback=feedback)
            finally:
                self.latency_s += time.perf_counter() - started
        self.tokens_in += reply.usage.tokens_in
        self.tokens_out += reply.usage.tokens_out
        return reply

    def record(self, shown: dict[str, Any], **more: Any) -> InventoryCall:
        return InventoryCall(
            **shown,
            attempts=self.attempts,
            tokens_in=self.tokens_in,
            tokens_out=self.tokens_out,
            latency_s=self.latency_s,
            **more,
        )


@dataclass(frozen=True)
class _Pending:
    """An inventory call to make: the request, its cache key and what it shows."""

    request: PhaseRequest
    key: str
    shown: dict[str, Any]


def _settled(
    episode: Episode,
    backend: Backend,
    *,
    config: InventoryConfig,
    frames: FramesConfig,
    cache: ResponseCache | None,
    repeat: int,
) -> EpisodeInventory | _Pending:
    """The inventory where no call is made (a list, no call due, no pictures, a cached answer), else the call."""
    if episode.objects:
        return EpisodeInventory(names=tuple(episode.objects), source="dataset")
    if not inventory_needs_call(episode, backend):
        return _from_task(episode, config)
    try:
        request = inventory_request(episode, config=config, frames=frames, repeat=repeat)
    except VideoError as exc:
        log.warning("episode %s inventory: no head pictures (%s); task-text nouns instead", episode.episode_id, exc)
        return _from_task(episode, config, InventoryCall(fallback="images", error=str(exc)))
    key = request.cache_key(backend.name, backend.model, dict(backend.generation_params()))
    shown: dict[str, Any] = {
        "request_hash": key,
        "image_times_s": request.image_times_s,
        "image_bytes": sum(len(b) for b in request.images),
    }
    hit = cache.get(key) if cache is not None else None
    if hit is not None:
        try:
            names = parse_inventory(hit.text, max_objects=config.max_objects)
        except AnswerError as exc:
            log.warning("episode %s inventory: cached reply is invalid now (%s)", episode.episode_id, exc)
        else:
            return EpisodeInventory(names=names, source="model", call=InventoryCall(**shown, cached=True))
    return _Pending(request, key, shown)


def known_inventory(
    episode: Episode,
    backend: Backend,
    *,
    config: ReasonConfig,
    frames: FramesConfig,
    cache: ResponseCache | None,
    repeat: int = 0,
) -> EpisodeInventory | None:
    """The episode's inventory if it is known without a model call, else None (a dry run counts one call).

    Known: the dataset's list, the task text's nouns (no call due, or no head pictures), or a model answer
    the response cache holds (the head pictures are made to find its key). This is what
    :func:`episode_inventory` returns without calling; with None it would call.
    """
    settled = _settled(episode, backend, config=config.inventory, frames=frames, cache=cache, repeat=repeat)
    return None if isinstance(settled, _Pending) else settled


def episode_inventory(
    episode: Episode,
    backend: Backend,
    *,
    config: ReasonConfig,
    frames: FramesConfig,
    cache: ResponseCache | None = None,
    limiter: RequestLimiter | None = None,
    repeat: int = 0,
) -> EpisodeInventory:
    """The inventory of one episode, asked of the model at most once (see the module docstring).

    Args:
        episode: the episode (object list, task text, head camera).
        backend: who answers the phases; only a visual one is asked for an inventory.
        config: ``inventory`` (pictures, most names) and the retries and re-asks of every call.
        frames: the head view's height and JPEG quality.
        cache: the response cache, or None to ask every time (only a valid answer is stored).
        limiter: the in-flight and rate limits the phase calls share; None: one of this call's own.
        repeat: the repeat index the episode's phase requests carry (a new index asks again).

    Returns:
        The names, their source and, when a call was due, how it went. A call that fails is logged and
        falls back to the task text; it never raises.
    """
    cfg = config.inventory
    settled = _settled(episode, backend, config=cfg, frames=frames, cache=cache, repeat=repeat)
    if not isinstance(settled, _Pending):
        return settled
    request, key, shown = settled.request, settled.key, settled.shown
    calls = _Calls(backend, request, limiter or RequestLimiter(config.max_in_flight, config.requests_per_minute))
    feedback: str | None = None
    fallback: InventoryFallback = "invalid_answer"
    error = ""
    for ask in range(config.reask_on_invalid + 1):
        try:
            reply = call_with_retries(partial(calls.call, feedback), config=config)
        except BackendError as exc:
            fallback, error = ("retries_exhausted" if exc.retryable else "backend_error"), str(exc)
            break
        try:
            names = parse_inventory(reply.text, max_objects=cfg.max_objects)
        except AnswerError as exc:
            feedback = error = str(exc)
            log.info("episode %s inventory: invalid answer (%s)", episode.episode_id, exc)
            continue
        if cache is not None:
            cache.put(key, reply)
        return EpisodeInventory(names=names, source="model", call=calls.record(shown, reasked=ask > 0))
    log.warning("episode %s inventory: %s (%s); task-text nouns instead", episode.episode_id, fallback, error)
    return _from_task(episode, cfg, calls.record(shown, fallback=fallback, error=error))
