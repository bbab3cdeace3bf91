"""Field mappings: TOML loading and validation, built-in profiles, conversions, and the generic guesser."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from phaselabel.datasets.galaxea import robot_variant, split_bilingual
from phaselabel.datasets.mapping import (
    PROFILES,
    STREAMS,
    FieldMapping,
    StreamShapeError,
    StreamSpec,
    builtin_profile,
    guess_mapping,
    load_mapping,
    parse_mapping,
)
from phaselabel.errors import ConfigError, DatasetError

SO_NAMES = [
    "shoulder_pan.pos",
    "shoulder_lift.pos",
    "elbow_flex.pos",
    "wrist_flex.pos",
    "wrist_roll.pos",
    "gripper.pos",
]


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "mapping.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _video(shape: tuple[int, int] = (480, 640)) -> dict[str, Any]:
    return {"dtype": "video", "shape": [*shape, 3], "names": ["height", "width", "channels"]}


# ---------------------------------------------------------------------- TOML files
def test_load_mapping_reads_every_table(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        """
name = "my-arm"

[right_arm_q]
column = ["observation.state.arm", "observation.state"]
slice = [0, 5]
unit = "deg"

[right_gripper]
column = "action"
slice = [5, 6]
closed = 10.0
open = 90.0

[right_ee]
column = "observation.ee"
unit = "mm"

[cameras]
head = "observation.images.top"
right_wrist = "observation.images.wrist"

[[reference]]
column = "subtask"
lookup = "value"
level = "subtask"

[paths]
data = "data/{episode_index}.parquet"
chunks_size = 50
""",
    )
    m = load_mapping(path)
    assert m.name == "my-arm" and m.origin == str(path)
    assert list(m.streams()) == ["right_ee", "right_arm_q", "right_gripper"]
    assert m.right_arm_q is not None and m.right_arm_q.candidates == ("observation.state.arm", "observation.state")
    assert m.right_arm_q.slice == (0, 5) and m.right_arm_q.unit == "deg"
    assert m.right_gripper is not None and (m.right_gripper.closed, m.right_gripper.open) == (10.0, 90.0)
    assert m.cameras.items() == [("head", "observation.images.top"), ("right_wrist", "observation.images.wrist")]
    assert m.reference[0].lookup == "value" and m.paths.chunks_size == 50


@pytest.mark.parametrize(
    ("body", "key", "words"),
    [
        ('[left_ee]\ncolumn = "a"\nunit = "deg"\n', "left_ee.unit", "not a unit of a position stream"),
        ('[left_arm_q]\ncolumn = "a"\nunit = "mm"\n', "left_arm_q.unit", "use one of deg, rad"),
        ('[left_arm_q]\ncolumn = "a"\nunit = "km"\n', "left_arm_q.unit", "got 'km'"),
        ('[left_arm_q]\ncolum = "a"\n', "left_arm_q.colum", "unknown key"),
        ('[left_elbow]\ncolumn = "a"\n', "left_elbow", "unknown key"),
        ('[left_arm_q]\ncolumn = "a"\n[left_gripper]\ncolumn = "g"\nclosed = 0.0\n', "left_gripper", "together"),
        (
            '[left_arm_q]\ncolumn = "a"\n[left_gripper]\ncolumn = "g"\nclosed = 1.0\nopen = 1.0\n',
            "left_gripper",
            "differ",
        ),
        ('[left_arm_q]\ncolumn = "a"\nslice = [5, 2]\n', "left_arm_q.slice", "start < end"),
        ("[left_arm_q]\ncolumn = []\n", "left_arm_q.column", "at least one"),
        ('[left_arm_q]\ncolumn = "a"\nwidth = 0\n', "left_arm_q.width", "positive"),
        ('[torso]\ncolumn = "t"\n', "left_ee/right_ee/left_arm_q/right_arm_q", "no arm signal"),
        ('[left_arm_q]\ncolumn = "a"\nquat_order = "wxyz"\n', "left_arm_q.quat_order", "quaternion"),
        (
            '[left_arm_q]\ncolumn = "a"\n[torso]\ncolumn = "t"\nclosed = 0.0\nopen = 1.0\n',
            "torso.closed",
            "only gripper streams take 'closed'",
        ),
        ('[left_arm_q]\ncolumn = "a"\nangle_unit = "deg"\n', "left_arm_q.angle_unit", "base"),
        ('[left_arm_q]\ncolumn = "a"\n[task]\nfrom_level = "task"\n', "task.from_level", "no [[reference]]"),
        ('[left_arm_q]\ncolumn = "a"\n[[reference]]\nlevel = "x"\n', "reference.0", "needs 'column'"),
    ],
)
def test_validation_errors_name_the_file_and_key(tmp_path: Path, body: str, key: str, words: str) -> None:
    path = _write(tmp_path, body)
    with pytest.raises(ConfigError) as info:
        load_mapping(path)
    msg = str(info.value)
    assert str(path) in msg
    assert f"key '{key}'" in msg
    assert words in msg


def test_invalid_toml_and_missing_file_name_the_file(tmp_path: Path) -> None:
    path = _write(tmp_path, "[left_arm_q\ncolumn = 1\n")
    with pytest.raises(ConfigError, match=r"mapping\.toml: not valid TOML.*line 1"):
        load_mapping(path)
    with pytest.raises(ConfigError, match=r"nothing\.toml: cannot read"):
        load_mapping(tmp_path / "nothing.toml")


# ---------------------------------------------------------------------- built-in profiles
def test_profiles_listed_and_loadable() -> None:
    assert PROFILES == ("galaxea", "behavior1k", "generic")
    with pytest.raises(ConfigError, match="guess_mapping"):
        builtin_profile("generic")
    with pytest.raises(ConfigError, match="unknown profile 'droid'"):
        builtin_profile("droid")


def test_galaxea_profile() -> None:
    m = builtin_profile("galaxea")
    assert m.origin == "profile galaxea"
    assert (
        m.left_arm_q is not None
        and m.left_arm_q.width == [6, 7]
        and m.left_arm_q.column == "observation.state.left_arm"
    )
    assert m.left_ee is not None and m.left_ee.slice == (0, 3) and m.left_ee.column == "observation.state.left_ee_pose"
    assert m.right_ee_quat is not None and m.right_ee_quat.slice == (3, 7) and m.right_ee_quat.quat_order == "xyzw"
    assert m.left_gripper is not None and m.left_gripper.column == "action.left_gripper"
    assert (m.left_gripper.closed, m.left_gripper.open) == (0.0, 100.0)
    assert m.right_gripper_state is not None and m.right_gripper_state.column == "observation.state.right_gripper"
    assert m.base_velocity is not None and m.base_velocity.candidates == (
        "observation.state.chassis.velocities",
        "action.chassis.velocities",
    )
    assert m.base_velocity.slice == (0, 3) and m.base_pose is None
    assert m.torso is not None and m.torso.column == "observation.state.torso"
    assert m.cameras.head == "observation.images.head_rgb"
    assert m.cameras.right_wrist == "observation.images.right_wrist_rgb"
    assert [(r.column, r.level, r.split) for r in m.reference] == [
        ("task_index", "subtask", "@"),
        ("coarse_task_index", "task", "@"),
    ]
    assert m.task.from_level == "task"


def test_behavior1k_profile() -> None:
    m = builtin_profile("behavior1k")
    slices = {s: spec.slice for s, spec in m.streams().items()}
    assert slices == {
        "left_ee": (186, 189),
        "right_ee": (225, 228),
        "left_ee_quat": (189, 193),
        "right_ee_quat": (228, 232),
        "left_arm_q": (158, 165),
        "right_arm_q": (197, 204),
        "left_gripper": (14, 15),
        "right_gripper": (22, 23),
        "left_gripper_state": (193, 195),
        "right_gripper_state": (232, 234),
        "base_pose": (244, 247),
        "torso": (236, 240),
    }
    assert m.left_gripper is not None and m.left_gripper.column == "action"
    assert (m.left_gripper.closed, m.left_gripper.open) == (-1.0, 1.0)
    assert m.paths.data == "data/task-{episode_chunk:04d}/episode_{episode_index:08d}.parquet"
    assert m.paths.video == "videos/task-{episode_chunk:04d}/{video_key}/episode_{episode_index:08d}.mp4"
    assert m.paths.annotation == "annotations/task-{episode_chunk:04d}/episode_{episode_index:08d}.json"
    assert m.cameras.head == "observation.images.rgb.head"
    assert m.cameras.left_wrist == "observation.images.rgb.left_wrist"
    assert m.reference[0].source == "behavior_json" and m.reference_levels() == {"skill", "primitive"}
    assert m.objects.from_annotation


def test_every_stream_is_documented() -> None:
    for stream in STREAMS:
        description = FieldMapping.model_fields[stream].description
        assert description and description.startswith("(T")
    for name, info in StreamSpec.model_fields.items():
        assert info.description, name


# ---------------------------------------------------------------------- conversions
def test_units_are_converted_to_si() -> None:
    values = np.array([[1000.0, 2000.0, -500.0], [0.0, 10.0, 20.0]])
    ee = StreamSpec(column="c", unit="mm").extract("left_ee", values)
    np.testing.assert_allclose(ee, values / 1000.0)
    cm = StreamSpec(column="c", unit="cm").extract("left_ee", values)
    np.testing.assert_allclose(cm, values / 100.0)
    q = StreamSpec(column="c", unit="deg").extract("left_arm_q", np.array([[180.0, 90.0], [-45.0, 0.0]]))
    np.testing.assert_allclose(q, [[math.pi, math.pi / 2], [-math.pi / 4, 0.0]])
    base = StreamSpec(column="c", unit="mm", angle_unit="deg").extract(
        "base_velocity", np.array([[100.0, -50.0, 90.0]])
    )
    np.testing.assert_allclose(base, [[0.1, -0.05, math.pi / 2]])
    pose = StreamSpec(column="c").extract("base_pose", np.array([[1.0, 2.0, 3.0]]))
    np.testing.assert_allclose(pose, [[1.0, 2.0, 3.0]])


def test_quaternion_reordered_to_xyzw() -> None:
    wxyz = np.array([[1.0, 0.0, 0.0, 0.0], [0.5, 0.1, 0.2, 0.3]])
    out = StreamSpec(column="c", quat_order="wxyz").extract("right_ee_quat", wxyz)
    np.testing.assert_allclose(out, [[0.0, 0.0, 0.0, 1.0], [0.1, 0.2, 0.3, 0.5]])
    same = StreamSpec(column="c", quat_order="xyzw").extract("right_ee_quat", wxyz)
    np.testing.assert_allclose(same, wxyz)


def test_gripper_normalisation_and_reduce() -> None:
    raw = np.array([[0.0], [25.0], [100.0]])
    g = StreamSpec(column="c", closed=0.0, open=100.0).extract("left_gripper", raw)
    assert g.shape == (3,)
    np.testing.assert_allclose(g, [0.0, 0.25, 1.0])
    inverted = StreamSpec(column="c", closed=1.0, open=-1.0).extract("left_gripper", np.array([[1.0], [0.0], [-1.0]]))
    np.testing.assert_allclose(inverted, [0.0, 0.5, 1.0])
    fingers = np.array([[0.01, 0.02, 9.0], [0.03, 0.04, 9.0]])
    state = StreamSpec(column="c", slice=(0, 2), reduce="sum").extract("left_gripper_state", fingers)
    np.testing.assert_allclose(state, [0.03, 0.07])
    with pytest.raises(StreamShapeError, match="reduce"):
        StreamSpec(column="c", slice=(0, 2)).extract("left_gripper_state", fingers)


def test_width_and_slice_checks() -> None:
    spec = StreamSpec(column="c", width=[6, 7])
    assert spec.extract("left_arm_q", np.zeros((4, 6))).shape == (4, 6)
    assert spec.extract("left_arm_q", np.zeros((4, 7))).shape == (4, 7)
    with pytest.raises(StreamShapeError, match="5 values per frame, left_arm_q needs 6 or 7"):
        spec.extract("left_arm_q", np.zeros((4, 5)))
    with pytest.raises(StreamShapeError, match=r"slices \[186:189\] \(needs 189\)"):
        StreamSpec(column="c", slice=(186, 189)).extract("left_ee", np.zeros((2, 100)))
    with pytest.raises(StreamShapeError, match="expects 256"):
        StreamSpec(column="c", slice=(0, 3), column_width=256).extract("left_ee", np.zeros((2, 100)))
    with pytest.raises(StreamShapeError, match="needs 3"):
        StreamSpec(column="c").extract("left_ee", np.zeros((2, 7)))


def test_restricted_to_drops_absent_columns() -> None:
    m, notes = builtin_profile("galaxea").restricted_to(
        ["observation.state.left_arm", "observation.state.right_arm", "action.left_gripper", "task_index"]
    )
    assert set(m.streams()) == {"left_arm_q", "right_arm_q", "left_gripper"}
    assert [r.column for r in m.reference] == ["task_index"] and m.task.from_level is None
    assert any("right_ee" in n and "not mapped" in n for n in notes)
    assert any("camera head" in n for n in notes)


# ---------------------------------------------------------------------- the generic guesser
def _so101_info() -> dict[str, Any]:
    feat = {"dtype": "float32", "shape": [6], "names": SO_NAMES}
    return {
        "codebase_version": "v3.0",
        "robot_type": "so101_follower",
        "fps": 30,
        "features": {
            "action": feat,
            "observation.state": feat,
            "observation.images.front": _video(),
            "observation.images.top": _video(),
            "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        },
    }


def test_guess_single_arm_joint_dataset_with_stats() -> None:
    stats = {
        "action": {"min": [-35.0, -99.0, 3.3, 30.8, -76.0, 0.5], "max": [0.5, 9.7, 100.0, 83.4, -43.3, 39.5]},
        "observation.state": {
            "min": [-35.0, -99.0, 9.2, 32.3, -75.5, 2.0],
            "max": [0.0, 10.6, 99.5, 82.2, -44.0, 39.2],
        },
    }
    m, notes = guess_mapping(_so101_info(), stats=stats)
    assert m.name == "generic" and m.origin == "guessed: generic"
    assert m.left_arm_q is None and m.left_gripper is None
    assert m.right_arm_q is not None and m.right_arm_q.column == "observation.state"
    assert m.right_arm_q.slice == (0, 5) and m.right_arm_q.unit == "deg"
    assert m.right_gripper is not None and m.right_gripper.column == "action" and m.right_gripper.slice == (5, 6)
    assert (m.right_gripper.closed, m.right_gripper.open) == (0.5, 39.5)
    assert m.right_gripper_state is not None and m.right_gripper_state.column == "observation.state"
    assert m.cameras.head == "observation.images.top"
    text = "\n".join(notes)
    assert "observation.state[0:5] (shoulder_pan.pos…wrist_roll.pos) -> right_arm_q in deg" in text
    assert "action[5:6] (gripper.pos) -> right_gripper" in text and "meta/stats.json min/max" in text
    assert "camera head <- observation.images.top" in text


def test_guess_without_stats_uses_lerobot_conventions() -> None:
    m, notes = guess_mapping(_so101_info())
    assert m.right_arm_q is not None and m.right_arm_q.unit == "deg"
    assert m.right_gripper is not None and (m.right_gripper.closed, m.right_gripper.open) == (0.0, 100.0)
    assert any("no statistics" in n for n in notes)


def test_guess_small_joint_values_are_radians() -> None:
    info = _so101_info()
    for feat in ("action", "observation.state"):
        info["features"][feat] = {"dtype": "float32", "shape": [3], "names": ["joint1", "joint2", "gripper"]}
    stats = {"observation.state": {"min": [-1.5, -2.0, 0.0], "max": [1.5, 2.0, 0.08]}}
    m, notes = guess_mapping(info, stats=stats)
    assert m.right_arm_q is not None and m.right_arm_q.unit == "rad" and m.right_arm_q.slice == (0, 2)
    assert m.right_gripper is not None and (m.right_gripper.closed, m.right_gripper.open) == (0.0, 1.0)
    assert any("rad (|value| at most 2.00" in n for n in notes)


def test_guess_bimanual_motor_names() -> None:
    names = [f"{side}_{j}" for side in ("left", "right") for j in ("waist", "shoulder", "elbow", "wrist", "gripper")]
    names += ["head_pan", "base_yaw"]  # not arm joints
    feat = {"dtype": "float32", "shape": [12], "names": {"motors": names}}
    info = {
        "fps": 50,
        "features": {
            "observation.state": feat,
            "action": feat,
            "observation.images.cam_high": _video(),
            "observation.images.cam_left_wrist": _video(),
            "observation.images.cam_right_wrist": _video(),
            "observation.images.cam_low": _video(),
        },
    }
    m, notes = guess_mapping(info)
    assert m.left_arm_q is not None and m.left_arm_q.slice == (0, 4)
    assert m.right_arm_q is not None and m.right_arm_q.slice == (5, 9)
    assert m.left_gripper is not None and m.left_gripper.slice == (4, 5) and m.left_gripper.column == "action"
    assert m.right_gripper is not None and m.right_gripper.slice == (9, 10)
    assert m.cameras.head == "observation.images.cam_high"
    assert m.cameras.left_wrist == "observation.images.cam_left_wrist"
    assert m.cameras.right_wrist == "observation.images.cam_right_wrist"
    assert any("cam_low" in n for n in notes)


def test_guess_ee_and_quaternion_features() -> None:
    info = {
        "fps": 10,
        "features": {
            "observation.state": {
                "dtype": "float64",
                "shape": [8],
                "names": ["ee_x", "ee_y", "ee_z", "qw", "qx", "qy", "qz", "gripper"],
            },
        },
    }
    m, _ = guess_mapping(info, stats={"observation.state": {"min": [0.0] * 8, "max": [0.8] * 7 + [0.04]}})
    assert m.right_ee is not None and m.right_ee.slice == (0, 3) and m.right_ee.unit == "m"
    assert m.right_ee_quat is not None and m.right_ee_quat.slice == (3, 7) and m.right_ee_quat.quat_order == "wxyz"
    assert m.right_gripper is not None and m.right_gripper.column == "observation.state"
    assert (m.right_gripper.closed, m.right_gripper.open) == (0.0, 0.04)


def test_guess_recognises_galaxea_and_behavior_layouts() -> None:
    f64 = "float64"
    galaxea = {
        "fps": 15,
        "features": {
            "observation.state.left_arm": {"dtype": f64, "shape": [6]},
            "observation.state.right_arm": {"dtype": f64, "shape": [6]},
            "observation.state.left_ee_pose": {"dtype": f64, "shape": [7]},
            "action.left_gripper": {"dtype": f64, "shape": [1]},
            "task_index": {"dtype": "int64", "shape": [1]},
            "observation.images.head_rgb": _video(),
        },
    }
    m, notes = guess_mapping(galaxea)
    assert m.origin == "guessed: profile galaxea"
    assert set(m.streams()) == {"left_ee", "left_ee_quat", "left_arm_q", "right_arm_q", "left_gripper"}
    assert notes[0].startswith("features look like the galaxea layout")
    behavior = {
        "fps": 30,
        "features": {
            "observation.state": {"dtype": "float32", "shape": [256], "names": None},
            "action": {"dtype": "float32", "shape": [23], "names": None},
            "observation.images.rgb.head": _video((720, 720)),
        },
    }
    m, notes = guess_mapping(behavior)
    assert m.origin == "guessed: profile behavior1k" and m.left_ee is not None and m.left_ee.slice == (186, 189)
    assert m.cameras.head == "observation.images.rgb.head" and m.cameras.left_wrist is None


def test_guess_fails_clearly_without_arm_signal() -> None:
    info = {"fps": 10, "features": {"observation.state": {"dtype": "float32", "shape": [4], "names": None}}}
    with pytest.raises(DatasetError, match="cannot guess a field mapping") as info_err:
        guess_mapping(info)
    assert "--mapping" in str(info_err.value)


def test_parse_mapping_from_dict() -> None:
    m = parse_mapping({"left_ee": {"column": "ee", "unit": "cm"}}, origin="inline")
    assert m.origin == "inline" and m.left_ee is not None and m.left_ee.describe() == "ee (cm)"


# ---------------------------------------------------------------------- Galaxea conventions
def test_split_bilingual_and_robot_variant() -> None:
    assert split_bilingual("拿起杯子@Pick up the cup") == ("拿起杯子", "Pick up the cup")
    assert split_bilingual("a@b@Pick up") == ("a@b", "Pick up")
    assert split_bilingual("Pick up") == ("", "Pick up")
    lite = {"features": {"observation.state.left_arm": {"dtype": "float64", "shape": [6]}}}
    pro = {"features": {"observation.state.left_arm": {"dtype": "float64", "shape": [7]}}}
    assert robot_variant(lite) == "R1 Lite" and robot_variant(pro) == "R1 Pro" and robot_variant({}) is None
