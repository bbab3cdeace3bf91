"""Galaxea RLDS builds: write synthetic episodes in the TFDS layout, read them back without TensorFlow."""

from __future__ import annotations

import json
import shutil
import struct
import sys
from collections.abc import Callable
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from phaselabel.datasets.base import EpisodeSource
from phaselabel.datasets.rlds import (
    CAMERA_FEATURES,
    RldsDataset,
    open_rlds,
    parse_features,
    split_instruction,
)
from phaselabel.datasets.synthetic import SyntheticEpisode, generate
from phaselabel.episode import ARMS
from phaselabel.errors import ConfigError, DatasetError, MissingExtraError
from phaselabel.testing.rlds_writer import pattern_frames, synthetic_instructions, write_rlds

tfrecord = pytest.importorskip("tfrecord")
pytest.importorskip("PIL")

FPS = 15.0
SIZE = 32
NAME = "galaxea_synthetic"
SHARD0 = f"{NAME}-train.tfrecord-00000-of-00002"
SHARD1 = f"{NAME}-train.tfrecord-00001-of-00002"
GALAXEA_KEYS = {
    "episode_metadata/file_path",
    "steps/action",
    "steps/is_first",
    "steps/is_last",
    "steps/language_instruction",
    "steps/segment_idx",
    "steps/variant_idx",
    *(
        f"steps/observation/{k}"
        for k in (
            "base_velocity",
            "gripper_state_left",
            "gripper_state_right",
            "depth_camera_wrist_left",
            "depth_camera_wrist_right",
            "image_camera_head",
            "image_camera_wrist_left",
            "image_camera_wrist_right",
            "joint_position_arm_left",
            "joint_position_arm_right",
            "joint_position_torso",
            "joint_velocity_arm_left",
            "joint_velocity_arm_right",
            "last_action",
        )
    ),
}


@pytest.fixture(scope="module")
def items() -> list[SyntheticEpisode]:
    return [
        generate("pick_place", seed=1, episode_index=0),
        generate("handover", seed=2, episode_index=1),
        generate("navigate_then_pick", seed=0, episode_index=2),
    ]


@pytest.fixture(scope="module")
def build(tmp_path_factory: pytest.TempPathFactory, items: list[SyntheticEpisode]) -> Path:
    """Three episodes in two shards (2 + 1), test-pattern images."""
    return write_rlds(items, tmp_path_factory.mktemp("rlds"), shards=2, image_size=SIZE, renderer=pattern_frames)


@pytest.fixture
def damaged(build: Path, tmp_path: Path) -> Path:
    """A private copy of the build, for tests that break files."""
    return Path(shutil.copytree(build, tmp_path / NAME / "1.0.0"))


def _float32(a: NDArray[np.float64] | None) -> NDArray[np.float64]:
    assert a is not None
    return a.astype(np.float32).astype(np.float64)


def _mean_error(a: NDArray[np.uint8], b: NDArray[np.uint8]) -> float:
    return float(np.abs(a.astype(np.float64) - b.astype(np.float64)).mean())


def _rewrite(folder: Path, shard: str, record: int, mutate: Callable[[Any], None]) -> None:
    """Change one record's Example, re-framing the shard with the tfrecord package's own reader and CRC."""
    path = folder / shard
    payloads = [bytes(view) for view in tfrecord.tfrecord_iterator(str(path))]
    example = tfrecord.example_pb2.Example.FromString(payloads[record])
    mutate(example)
    payloads[record] = example.SerializeToString()
    crc = tfrecord.writer.TFRecordWriter.masked_crc
    with path.open("wb") as fh:
        for payload in payloads:
            length = struct.pack("<Q", len(payload))
            fh.write(length + crc(length) + payload + crc(payload))


def _edit_features(folder: Path, edit: Callable[[dict[str, Any]], None]) -> None:
    """Edit the ``observation`` FeaturesDict of features.json in place."""
    doc = json.loads((folder / "features.json").read_text(encoding="utf-8"))
    steps = doc["featuresDict"]["features"]["steps"]["sequence"]["feature"]["featuresDict"]["features"]
    edit(steps["observation"]["featuresDict"]["features"])
    (folder / "features.json").write_text(json.dumps(doc), encoding="utf-8")


# ---------------------------------------------------------------- layout
def test_layout_follows_tfds(build: Path, items: list[SyntheticEpisode]) -> None:
    assert build.parts[-2:] == (NAME, "1.0.0")
    assert sorted(p.name for p in build.iterdir()) == ["dataset_info.json", "features.json", SHARD0, SHARD1]
    info = json.loads((build / "dataset_info.json").read_text(encoding="utf-8"))
    assert (info["name"], info["version"], info["fileFormat"]) == (NAME, "1.0.0", "tfrecord")
    (split,) = info["splits"]
    assert split["name"] == "train"
    assert split["shardLengths"] == ["2", "1"]
    assert split["filepathTemplate"] == "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}"

    doc = json.loads((build / "features.json").read_text(encoding="utf-8"))
    steps = doc["featuresDict"]["features"]["steps"]
    assert steps["pythonClassName"] == "tensorflow_datasets.core.features.dataset_feature.Dataset"
    assert steps["sequence"]["length"] == "-1"
    specs = parse_features(doc)
    assert set(specs) == GALAXEA_KEYS
    head = specs["steps/observation/image_camera_head"]
    assert (head.kind, head.shape, head.dtype, head.encoding_format, head.per_step) == (
        "image",
        (SIZE, SIZE, 3),
        "uint8",
        "jpeg",
        True,
    )
    assert specs["steps/action"].shape == (26,)
    assert specs["steps/is_first"].shape == () and specs["steps/is_first"].dtype == "bool"
    assert not specs["episode_metadata/file_path"].per_step

    # The tfrecord package reads the shards independently: one Example per episode, step features flattened.
    records = list(tfrecord.tfrecord_loader(str(build / SHARD0), None))
    assert len(records) == 2
    for record, item in zip(records, items[:2], strict=True):
        steps_count = item.episode.n_frames
        assert set(record) == GALAXEA_KEYS
        assert record["steps/observation/joint_position_arm_left"].shape == (6 * steps_count,)
        assert record["steps/action"].shape == (26 * steps_count,)
        assert record["steps/observation/image_camera_head"].shape == (steps_count,)
        assert record["steps/observation/image_camera_head"][0][:2] == b"\xff\xd8"  # JPEG
        assert record["steps/is_first"].tolist() == [1] + [0] * (steps_count - 1)
        first = record["steps/language_instruction"][0].decode("utf-8")
        assert first == synthetic_instructions(item)[0] and first.count("@") == 2


# ---------------------------------------------------------------- signals
def test_round_trip_signals(build: Path, items: list[SyntheticEpisode]) -> None:
    dataset = open_rlds(build)
    assert isinstance(dataset, RldsDataset) and isinstance(dataset, EpisodeSource)
    for index, item in enumerate(items):
        original, episode = item.episode, dataset.load(index)
        assert episode.episode_index == index
        assert episode.n_frames == original.n_frames
        assert episode.fps == FPS
        np.testing.assert_array_equal(episode.timestamps, np.arange(original.n_frames) / FPS)
        assert episode.task == original.task
        for name in ("base_velocity", "torso"):
            np.testing.assert_array_equal(getattr(episode, name), _float32(getattr(original, name)), err_msg=name)
        for arm in ARMS:
            np.testing.assert_array_equal(episode.arm_q(arm), _float32(original.arm_q(arm)))
            np.testing.assert_array_equal(
                getattr(episode, f"{arm}_gripper_state"), _float32(getattr(original, f"{arm}_gripper_state"))
            )
            command, gripper = original.gripper(arm), episode.gripper(arm)
            assert command is not None and gripper is not None
            expected = (100.0 * command).astype(np.float32).astype(np.float64) / 100.0  # stored as float32, 0 … 100
            np.testing.assert_array_equal(gripper, expected)
            np.testing.assert_allclose(gripper, command, atol=1e-6)
            assert episode.arm_signal(arm) == "joints"
            assert episode.ee(arm) is None
        assert episode.base_measured == "velocity"
        assert original.episode_id in episode.source
        assert episode.repairs == ()


def test_episodes_across_two_shards(build: Path, items: list[SyntheticEpisode]) -> None:
    dataset = open_rlds(build.parent)  # the parent holding exactly one version folder
    assert dataset.root == build
    assert (dataset.dataset_name, dataset.version, dataset.split) == (NAME, "1.0.0", "train")
    assert dataset.indices() == [0, 1, 2]
    assert len(dataset) == 3
    sources = [dataset.load(i).source for i in dataset.indices()]
    places = [f"{SHARD0} record 0", f"{SHARD0} record 1", f"{SHARD1} record 0"]
    for source, place, item in zip(sources, places, items, strict=True):
        assert f"/{place};" in source
        assert source.endswith(f"file_path=synthetic/{item.episode.episode_id}")


def test_without_shard_lengths_the_shards_are_scanned(damaged: Path, items: list[SyntheticEpisode]) -> None:
    info = json.loads((damaged / "dataset_info.json").read_text(encoding="utf-8"))
    del info["splits"][0]["shardLengths"]
    (damaged / "dataset_info.json").write_text(json.dumps(info), encoding="utf-8")
    dataset = open_rlds(damaged)
    assert dataset.indices() == [0, 1, 2]
    assert dataset.load(2).n_frames == items[2].episode.n_frames


# ---------------------------------------------------------------- language
def test_split_instruction() -> None:
    assert split_instruction("tidy up@拿起杯子@pick up the cup") == ("tidy up", "拿起杯子", "pick up the cup")
    assert split_instruction(" tidy up @ pick up ") == ("tidy up", "", "pick up")
    assert split_instruction("tidy up") == ("tidy up", "", "")
    assert split_instruction("a@b@c@d") == ("a", "b@c", "d")


def test_language_instruction_gives_task_and_subtask_references(tmp_path: Path, items: list[SyntheticEpisode]) -> None:
    item = items[0]
    steps = item.episode.n_frames
    a, b, c = steps // 4, steps // 2, 3 * steps // 4
    pick, place = "Tidy the table@拿起杯子@pick up the cup", "Tidy the table@放下杯子@put down the cup"
    wipe = "Wipe the table@擦桌子@wipe the table"
    text = [pick] * a + [place] * (b - a) + [pick] * (c - b) + [wipe] * (steps - c)
    folder = write_rlds([item], tmp_path, instructions=[text], image_size=16)  # the default renderer
    episode = open_rlds(folder).load(0)
    assert episode.cameras["right_wrist"].frames_at([1.0])[0].shape == (16, 16, 3)
    assert episode.task == "Tidy the table"
    subtasks = [
        (round(r.start_s * FPS), round(r.end_s * FPS), r.text) for r in episode.reference if r.level == "subtask"
    ]
    assert subtasks == [
        (0, a, "pick up the cup"),
        (a, b, "put down the cup"),
        (b, c, "pick up the cup"),
        (c, steps, "wipe the table"),
    ]
    tasks = [(r.start_s, r.end_s, r.text) for r in episode.reference if r.level == "task"]
    assert tasks == [(0.0, c / FPS, "Tidy the table"), (c / FPS, steps / FPS, "Wipe the table")]
    assert [r.start_s for r in episode.reference] == sorted(r.start_s for r in episode.reference)


def test_default_instructions_change_where_the_ground_truth_does(build: Path, items: list[SyntheticEpisode]) -> None:
    dataset = open_rlds(build)
    for index, item in enumerate(items):
        episode = dataset.load(index)
        subtasks = [r for r in episode.reference if r.level == "subtask"]
        assert subtasks[0].start_s == 0.0 and subtasks[-1].end_s == pytest.approx(episode.duration_s)
        assert all(p.end_s == n.start_s for p, n in pairwise(subtasks))
        truth_starts = {
            float(np.ceil(row.start_s * FPS - 1e-9)) for arm in ("left", "right") for row in item.truth.labels[arm]
        }
        for ref in subtasks:
            assert round(ref.start_s * FPS) in truth_starts
            for arm in ("left", "right"):
                row = next(r for r in item.truth.labels[arm] if r.start_s <= ref.start_s + 1e-9 < r.end_s)
                assert (f"{arm} arm {row.label} the {row.target}" in ref.text) == (row.label != "idle")
        (task,) = [r for r in episode.reference if r.level == "task"]
        assert (task.text, task.start_s) == (item.episode.task, 0.0)
        assert task.end_s == pytest.approx(episode.duration_s)


# ---------------------------------------------------------------- cameras
def test_camera_frames_decode_the_nearest_step(build: Path, items: list[SyntheticEpisode]) -> None:
    episode = open_rlds(build).load(1)
    assert set(episode.cameras) == set(CAMERA_FEATURES) == {"head", "left_wrist", "right_wrist"}
    last = episode.n_frames - 1
    steps = [0, 7, 100, last]
    for camera, source in episode.cameras.items():
        expected = list(pattern_frames(items[1], camera, width=SIZE, height=SIZE))
        frames = source.frames_at([k / FPS + 0.4 / FPS for k in steps[:2]] + [k / FPS - 0.4 / FPS for k in steps[2:]])
        for k, frame in zip(steps, frames, strict=True):
            assert frame.shape == (SIZE, SIZE, 3) and frame.dtype == np.uint8

            assert _mean_error(frame, expected[k]) < 6.0, (camera, k)
            assert _mean_error(frame, expected[k + 1 if k < last else k - 1]) > 15.0, (camera, k)
    head, left = episode.cameras["head"].frames_at([1.0])[0], episode.cameras["left_wrist"].frames_at([1.0])[0]
    assert _mean_error(head, left) > 15.0
    for bad in (-0.6 / FPS, last / FPS + 0.6 / FPS, float("nan")):
        with pytest.raises(DatasetError, match="half a frame") as info:
            episode.cameras["head"].frames_at([bad])
        assert info.value.field == CAMERA_FEATURES["head"] and info.value.episode == 1


def test_undecodable_image_bytes(damaged: Path) -> None:
    def spoil(example: Any) -> None:
        example.features.feature[CAMERA_FEATURES["head"]].bytes_list.value[3] = b"not a jpeg"

    _rewrite(damaged, SHARD0, 0, spoil)
    episode = open_rlds(damaged).load(0)
    assert episode.cameras["head"].frames_at([2 / FPS])[0].shape == (SIZE, SIZE, 3)
    with pytest.raises(DatasetError, match="step 3: 10 bytes are not a decodable image") as info:
        episode.cameras["head"].frames_at([3 / FPS])
    assert (info.value.episode, info.value.field) == (0, CAMERA_FEATURES["head"])


# ---------------------------------------------------------------- bad input
def test_folder_without_dataset_info(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match=r"no dataset_info\.json") as info:
        open_rlds(tmp_path)
    assert info.value.field == "dataset_info.json"
    with pytest.raises(DatasetError, match="no such folder"):
        open_rlds(tmp_path / "absent")


def test_missing_features_json(damaged: Path) -> None:
    (damaged / "features.json").unlink()
    with pytest.raises(DatasetError, match="missing") as info:
        open_rlds(damaged)
    assert info.value.field == "features.json"


def test_unreadable_json_and_unknown_split(damaged: Path) -> None:
    with pytest.raises(DatasetError, match="no split 'validation'"):
        open_rlds(damaged, split="validation")
    (damaged / "dataset_info.json").write_text("{", encoding="utf-8")
    with pytest.raises(DatasetError, match="cannot be read as JSON") as info:
        open_rlds(damaged)
    assert info.value.field == "dataset_info.json"


def test_parent_with_several_versions(damaged: Path) -> None:
    shutil.copytree(damaged, damaged.parent / "1.1.0")
    with pytest.raises(DatasetError, match=r"2 versions \(1.0.0, 1.1.0\)"):
        open_rlds(damaged.parent)


def test_features_json_without_required_feature(damaged: Path) -> None:
    _edit_features(damaged, lambda obs: obs.pop("joint_position_arm_left"))
    with pytest.raises(DatasetError, match="does not declare") as info:
        open_rlds(damaged)
    assert info.value.field == "steps/observation/joint_position_arm_left"


def test_feature_missing_from_example(damaged: Path) -> None:
    key = "steps/observation/joint_position_torso"
    _rewrite(damaged, SHARD0, 1, lambda example: example.features.feature.pop(key))
    dataset = open_rlds(damaged)
    assert dataset.load(0).torso is not None
    with pytest.raises(DatasetError, match=r"missing from the episode's tf\.train\.Example") as info:
        dataset.load(1)
    assert (info.value.dataset, info.value.episode, info.value.field) == (str(damaged), 1, key)


def test_width_disagreeing_with_features_json(damaged: Path, items: list[SyntheticEpisode]) -> None:
    _edit_features(damaged, lambda obs: obs["joint_position_arm_left"]["tensor"]["shape"].update(dimensions=["7"]))
    steps = items[0].episode.n_frames
    with pytest.raises(DatasetError, match=rf"has {6 * steps} values for {steps} steps.*\(7,\)") as info:
        open_rlds(damaged).load(0)
    assert (info.value.episode, info.value.field) == (0, "steps/observation/joint_position_arm_left")


def test_width_the_episode_cannot_use(damaged: Path) -> None:
    key = "steps/observation/base_velocity"

    def two_columns(example: Any) -> None:
        values = example.features.feature[key].float_list.value
        planar = np.asarray(values).reshape(-1, 3)[:, :2].ravel().tolist()
        del values[:]
        values.extend(planar)

    _rewrite(damaged, SHARD1, 0, two_columns)
    _edit_features(damaged, lambda obs: obs["base_velocity"]["tensor"]["shape"].update(dimensions=["2"]))
    with pytest.raises(DatasetError, match="has 2 values per step, expected 3") as info:
        open_rlds(damaged).load(2)
    assert (info.value.episode, info.value.field) == (2, key)


def test_corrupt_payload_fails_its_crc(damaged: Path) -> None:
    data = bytearray((damaged / SHARD0).read_bytes())
    data[5000] ^= 0xFF
    (damaged / SHARD0).write_bytes(bytes(data))
    dataset = open_rlds(damaged)
    with pytest.raises(DatasetError, match="fails its CRC check: the data is corrupt") as info:
        dataset.load(0)
    assert (info.value.episode, info.value.field) == (0, SHARD0)
    assert dataset.load(2).episode_index == 2  # the other shard is intact


def test_corrupt_length_field(damaged: Path) -> None:
    data = bytearray((damaged / SHARD1).read_bytes())
    data[2] ^= 0x01
    (damaged / SHARD1).write_bytes(bytes(data))
    with pytest.raises(DatasetError, match="length field fails its CRC check") as info:
        open_rlds(damaged).load(2)
    assert (info.value.episode, info.value.field) == (2, SHARD1)


def test_truncated_shard(damaged: Path) -> None:
    data = (damaged / SHARD1).read_bytes()
    (damaged / SHARD1).write_bytes(data[: len(data) // 2])
    dataset = open_rlds(damaged)
    assert dataset.indices() == [0, 1, 2]  # declared in dataset_info.json; shard 1 is not read yet
    assert dataset.load(0).episode_index == 0
    with pytest.raises(DatasetError, match="truncated shard") as info:
        dataset.load(2)
    assert (info.value.episode, info.value.field) == (2, SHARD1)


def test_shard_with_fewer_records_than_declared(damaged: Path) -> None:
    data = (damaged / SHARD0).read_bytes()
    (length,) = struct.unpack("<Q", data[:8])
    (damaged / SHARD0).write_bytes(data[: 12 + length + 4])  # record 0 only
    with pytest.raises(DatasetError, match=r"holds 1 record\(s\) but dataset_info.json declares 2"):
        open_rlds(damaged).load(0)


def test_episode_index_out_of_range(build: Path) -> None:
    dataset = open_rlds(build)
    for bad in (3, -1):
        with pytest.raises(DatasetError, match="no such episode") as info:
            dataset.load(bad)
        assert info.value.episode == bad


def test_gripper_outside_the_assumed_range(build: Path) -> None:
    with pytest.raises(DatasetError, match=r"outside the assumed range 0 \(closed\) … 1 \(open\)") as info:
        open_rlds(build, gripper_open_value=1.0).load(0)
    assert info.value.field == "steps/action[6]"
    inverted = open_rlds(build, gripper_closed_value=100.0, gripper_open_value=0.0).load(0)
    normal = open_rlds(build).load(0)
    assert inverted.left_gripper is not None and normal.left_gripper is not None
    np.testing.assert_allclose(inverted.left_gripper, 1.0 - normal.left_gripper, atol=1e-12)


def test_gripper_commands_on_a_0_to_1_scale_are_reported(damaged: Path, caplog: pytest.LogCaptureFixture) -> None:
    def rescale(example: Any) -> None:
        values = example.features.feature["steps/action"].float_list.value
        action = np.asarray(values).reshape(-1, 26)
        action[:, 13] /= 100.0
        del values[:]
        values.extend(action.ravel().tolist())

    _rewrite(damaged, SHARD1, 0, rescale)
    with caplog.at_level("WARNING", logger="phaselabel.datasets.rlds"):
        episode = open_rlds(damaged).load(2)
    assert "gripper commands stay within 0 … 1" in caplog.text and "steps/action[13]" in caplog.text
    assert episode.right_gripper is not None and episode.right_gripper.max() <= 0.01


def test_bad_arguments(build: Path, items: list[SyntheticEpisode], tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="fps"):
        open_rlds(build, fps=0.0)
    with pytest.raises(ConfigError, match="distinct"):
        open_rlds(build, gripper_closed_value=1.0, gripper_open_value=1.0)
    bad: list[dict[str, Any]] = [{"shards": 4}, {"name": "bad-name"}, {"image_size": 8}, {"version": "1.0"}]
    for kwargs in bad:
        with pytest.raises(ConfigError):
            write_rlds(items, tmp_path, **kwargs)
    with pytest.raises(ConfigError, match="instructions"):
        write_rlds(items[:1], tmp_path, instructions=[["a@b@c"]])
    with pytest.raises(ConfigError, match="at least one"):
        write_rlds([], tmp_path)


@pytest.mark.parametrize("module", ["tfrecord", "crc32c"])
def test_missing_extra(build: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, module: str) -> None:
    monkeypatch.setitem(sys.modules, module, None)
    if module == "tfrecord":
        monkeypatch.setitem(sys.modules, "tfrecord.example_pb2", None)
    with pytest.raises(MissingExtraError, match=r"phaselabel\[rlds\]") as info:
        open_rlds(build)
    assert (info.value.package, info.value.extra) == (module, "rlds")
    with pytest.raises(MissingExtraError):
        write_rlds([generate("pick_place", seed=0)], tmp_path)
