"""The mapping's ``[kinematics]`` table: joint-only arms get end-effector poses by forward kinematics (design §2.6).

The synthetic joint map of :mod:`phaselabel.testing.joint_layouts` is not the robot's kinematics, so FK is
compared with FK (:class:`~phaselabel.kinematics.ArmKinematics` on the loaded joints), not with the
generator's Cartesian truth.
"""

from __future__ import annotations

import json
import logging
import pickle
import shutil
import sys
from importlib.util import find_spec
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import phaselabel.datasets.lerobot as lerobot_module
from phaselabel.datasets.lerobot import LeRobotDataset, open_lerobot
from phaselabel.datasets.mapping import FieldMapping, load_mapping, mapping_to_toml, parse_mapping
from phaselabel.episode import Episode
from phaselabel.errors import ConfigError, DatasetError, EpisodeError, MissingExtraError
from phaselabel.export.phases import read_phases, write_phases
from phaselabel.kinematics import ArmKinematics, build_arms
from phaselabel.segment.pipeline import segment_episode
from phaselabel.testing.joint_layouts import layout_episode, write_joint_dataset

needs_pinocchio = pytest.mark.skipif(
    find_spec("pinocchio") is None,
    reason="forward kinematics needs the kinematics extra (pinocchio): pip install 'phaselabel[kinematics]'",
)

G1 = "g1_29dof_with_hand_rev_1_0"
UNITREE = ["ShoulderPitch", "ShoulderRoll", "ShoulderYaw", "Elbow", "WristRoll", "WristPitch", "WristYaw"]
G1_MODEL_JOINTS = ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_roll", "wrist_pitch", "wrist_yaw"]
SO101_JOINTS = ["shoulder_pan.pos", "shoulder_lift.pos", "elbow_flex.pos", "wrist_flex.pos", "wrist_roll.pos"]
SO101_FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "lerobot-v3-so101-record-test"

G1_MAPPING = """
name = "g1-fk"

[left_arm_q]
column = "observation.state"
slice = [0, 7]
unit = "rad"

[right_arm_q]
column = "observation.state"
slice = [7, 14]
unit = "rad"

[kinematics]
robot = "{robot}"
"""


def unitree(side: str) -> list[str]:
    return [f"k{side.capitalize()}{j}" for j in UNITREE]


@pytest.fixture(scope="module")
def g1_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A two-episode joint-only Unitree G1 (Inspire hands) dataset, robot_type ``Unitree_G1_Inspire``."""
    items = [layout_episode("g1_inspire", "pick_place", seed=s, episode_index=s) for s in (0, 1)]
    return write_joint_dataset(items, tmp_path_factory.mktemp("g1") / "ds", layout="g1_inspire", videos=False)


def g1_mapping(tmp_path: Path, robot: str = G1) -> FieldMapping:
    path = tmp_path / "g1.toml"
    path.write_text(G1_MAPPING.format(robot=robot), encoding="utf-8")
    return load_mapping(path)


def with_robot_type(root: Path, tmp_path: Path, robot_type: str) -> Path:
    """A copy of the dataset at ``root`` whose meta/info.json says ``robot_type``."""
    copy = Path(shutil.copytree(root, tmp_path / "copy"))
    info_path = copy / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    info["robot_type"] = robot_type
    info_path.write_text(json.dumps(info))
    return copy


# ------------------------------------------------------------------------------------ the mapping table
def test_the_kinematics_table_is_parsed_and_written_back(tmp_path: Path) -> None:
    data: dict[str, Any] = {
        "name": "fk",
        "left_arm_q": {"column": "observation.state", "slice": [0, 7]},
        "kinematics": {
            "robot": G1,
            "reference_frame": "pelvis",
            "limit_tolerance_rad": 0.05,
            "check_limits": False,
            "left": {
                "ee_frame": "left_wrist_yaw_link",
                "joints": {"kLeftShoulderPitch": "left_shoulder_pitch_joint"},
                "match_names": False,
            },
        },
    }
    mapping = parse_mapping(data, origin="test")
    section = mapping.kinematics
    assert section is not None and not section.auto
    spec = section.spec()
    assert (spec.robot, spec.reference_frame) == (G1, "pelvis")
    assert (spec.config.check_limits, spec.config.limit_tolerance_rad) == (False, 0.05)
    assert dict(spec.left.joints) == {"kLeftShoulderPitch": "left_shoulder_pitch_joint"}
    assert (spec.left.ee_frame, spec.left.match_names, spec.right.ee_frame) == ("left_wrist_yaw_link", False, None)
    text = mapping_to_toml(mapping)
    assert "[kinematics]\n" in text and "[kinematics.left]\n" in text and "[kinematics.right]" not in text
    assert 'joints = { kLeftShoulderPitch = "left_shoulder_pitch_joint" }' in text
    (tmp_path / "back.toml").write_text(text, encoding="utf-8")
    assert load_mapping(tmp_path / "back.toml").model_copy(update={"origin": "test"}) == mapping


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"robot": " "}, r"key 'kinematics.robot': must name a robot description"),
        ({}, r"key 'kinematics.robot': Field required"),
        ({"robot": "so101", "limit_tolerance_rad": -0.1}, r"key 'kinematics.limit_tolerance_rad': must be finite"),
        ({"robot": "so101", "right": {"ee_frame": ""}}, r"key 'kinematics.right.ee_frame': must be a frame name"),
        (
            {"robot": "so101", "right": {"joints": {"a": "wrist_roll", "b": "wrist_roll"}}},
            r"key 'kinematics.right.joints': model joint 'wrist_roll' is given for both 'a' and 'b'",
        ),
        ({"robot": "so101", "arm": "left"}, r"key 'kinematics.arm': unknown key"),
    ],
)
def test_a_bad_kinematics_table_names_the_key(table: dict[str, Any], message: str) -> None:
    data = {"right_arm_q": {"column": "observation.state"}, "kinematics": table}
    with pytest.raises(ConfigError, match=r"field mapping m.toml: .*" + message):
        parse_mapping(data, origin="m.toml")


def test_kinematics_without_joint_streams_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"key 'kinematics': forward kinematics needs joint positions"):
        parse_mapping({"right_ee": {"column": "ee"}, "kinematics": {"robot": "so101"}}, origin="m.toml")


def test_an_fk_marker_needs_an_end_effector_position() -> None:
    q = np.zeros((10, 7))
    provenance = {"robot": G1, "ee_frame": "left_hand_palm_link"}
    with pytest.raises(EpisodeError, match=r"forward-kinematics provenance for 'left'"):
        Episode.build(episode_id="e", fps=10.0, left_arm_q=q, arm_kinematics={"left": provenance})
    ep = Episode.build(episode_id="e", fps=10.0, left_ee=np.zeros((10, 3)), arm_kinematics={"left": provenance})
    assert ep.arm_signal("left") == "fk"
    assert Episode.build(episode_id="e", fps=10.0, left_ee=np.zeros((10, 3))).arm_signal("left") == "ee"


# ------------------------------------------------------------------------------------ the reader
@needs_pinocchio
def test_g1_joints_become_fk_poses_in_the_torso_frame(g1_root: Path, tmp_path: Path) -> None:
    dataset = open_lerobot(g1_root, mapping=g1_mapping(tmp_path))
    episode = dataset.load(0)
    assert episode.arm_signal("left") == episode.arm_signal("right") == "fk"
    assert episode.left_arm_q is not None and episode.right_arm_q is not None
    for arm, q, ee, quat in (
        ("left", episode.left_arm_q, episode.left_ee, episode.left_ee_quat),
        ("right", episode.right_arm_q, episode.right_ee, episode.right_ee_quat),
    ):
        model = ArmKinematics(G1, dataset_joints=unitree(arm), side=arm)  # type: ignore[arg-type]
        positions, quaternions = model.poses(q)
        assert ee is not None and quat is not None
        np.testing.assert_allclose(ee, positions, rtol=0, atol=1e-9)
        np.testing.assert_allclose(quat, quaternions, rtol=0, atol=1e-9)
    assert episode.left_ee is not None and episode.right_ee is not None
    assert episode.left_ee[:, 1].mean() > 0 > episode.right_ee[:, 1].mean()  # y points to the robot's left
    provenance = episode.arm_kinematics["left"]
    assert (provenance["robot"], provenance["reference_frame"], provenance["ee_frame"]) == (
        G1,
        "torso_link",
        "left_hand_palm_link",
    )
    assert (
        "left_ee: forward kinematics of left_arm_q (g1_29dof_with_hand_rev_1_0: left_hand_palm_link in torso_link)"
        in (episode.repairs)
    )


@needs_pinocchio
def test_segmenting_an_fk_episode_records_the_model_and_frames_in_phases_json(g1_root: Path, tmp_path: Path) -> None:
    episode = open_lerobot(g1_root, mapping=g1_mapping(tmp_path)).load(0)
    seg = segment_episode(episode)
    assert seg.arm_signal == {"left": "fk", "right": "fk"}
    assert seg.arms["left"].axes == ("x", "y", "z")  # segmented in metres, like a recorded pose
    assert all("dx_m" in p.motion["left"] for p in seg.phases if "left" in p.motion)
    path = write_phases(tmp_path / "phases.json", seg)
    doc = json.loads(path.read_text())
    assert doc["arm_signal"] == {"left": "fk", "right": "fk"}
    left = doc["arm_kinematics"]["left"]
    assert left == {
        "robot": G1,
        "source": "example-robot-data",
        "reference_frame": "torso_link",
        "ee_frame": "left_hand_palm_link",
        "joints": {f"kLeft{j}": f"left_{n}_joint" for j, n in zip(UNITREE, G1_MODEL_JOINTS, strict=True)},
        "chain": [f"left_{n}_joint" for n in G1_MODEL_JOINTS],
        "held": {},
    }
    assert doc["arm_kinematics"]["right"]["ee_frame"] == "right_hand_palm_link"
    read = read_phases(path)
    assert read.arm_signal == {"left": "fk", "right": "fk"}
    assert read.arm_kinematics["right"].joints["kRightElbow"] == "right_elbow_joint"


@needs_pinocchio
def test_auto_takes_the_robot_from_an_unambiguous_robot_type_and_says_so(
    g1_root: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.INFO, logger="phaselabel.datasets.lerobot"):
        dataset = open_lerobot(g1_root, mapping=g1_mapping(tmp_path, robot="auto"))
        episode = dataset.load(1)
    said = (
        "kinematics: robot = 'auto': robot_type 'Unitree_G1_Inspire' is Unitree G1 with hands; FK uses the arms: "
        f"built-in description {G1!r}"
    )
    assert [r.levelname for r in caplog.records if r.getMessage() == f"ds: {said}"] == ["WARNING"]  # once
    assert said in dataset.notes and f"kinematics: {G1} (robot = 'auto')" in dataset.describe()
    assert episode.arm_signal("left") == "fk" and episode.arm_kinematics["right"]["robot"] == G1


@needs_pinocchio
def test_auto_with_an_ambiguous_robot_type_leaves_the_arms_on_their_joints(
    g1_root: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    root = with_robot_type(g1_root, tmp_path, "Unitree_G1")
    with caplog.at_level(logging.WARNING, logger="phaselabel.datasets.lerobot"):
        dataset = open_lerobot(root, mapping=g1_mapping(tmp_path, robot="auto"))
        episode = dataset.load(0)
    warned = [r.getMessage() for r in caplog.records if "kinematics" in r.getMessage()]
    assert len(warned) == 1 and "robot_type 'Unitree_G1' could be any of g1_29dof_rev_1_0" in warned[0]
    assert "segmented on their joints" in warned[0]
    assert episode.arm_signal("left") == episode.arm_signal("right") == "joints" and episode.left_ee is None
    assert episode.arm_kinematics == {}
    assert "kinematics: no robot description for this dataset; left and right arm(s) segmented on their joints" in (
        episode.repairs
    )


@needs_pinocchio
def test_the_arm_models_are_built_once_and_rebuilt_after_pickling(
    g1_root: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    built: list[object] = []
    real = build_arms

    def counting(*args: Any, **kwargs: Any) -> Any:
        built.append(args)
        return real(*args, **kwargs)

    monkeypatch.setattr(lerobot_module, "build_arms", counting)
    dataset = open_lerobot(g1_root, mapping=g1_mapping(tmp_path))
    first = dataset.load(0)
    dataset.load(1)
    assert len(built) == 1
    copy: LeRobotDataset = pickle.loads(pickle.dumps(dataset))  # what a batch worker receives
    again = copy.load(0)
    assert len(built) == 2  # rebuilt once in the copy
    assert first.left_ee is not None and again.left_ee is not None
    np.testing.assert_array_equal(again.left_ee, first.left_ee)
    copy.load(1)
    assert len(built) == 2


@needs_pinocchio
def test_the_so101_fixture_joints_fit_the_so101_model() -> None:
    mapping = open_lerobot(SO101_FIXTURE).mapping.model_dump(exclude_none=True)
    mapping["kinematics"] = {"robot": "auto"}  # robot_type so101_follower -> so101
    dataset = open_lerobot(SO101_FIXTURE, mapping=parse_mapping(mapping, origin="test"))
    for index in dataset.indices():
        episode = dataset.load(index)
        assert episode.arm_signal("right") == "fk" and episode.right_arm_q is not None
        model = ArmKinematics("so101", dataset_joints=SO101_JOINTS, side="right")
        assert episode.right_ee is not None
        np.testing.assert_allclose(episode.right_ee, model.positions(episode.right_arm_q), rtol=0, atol=1e-9)
    provenance = episode.arm_kinematics["right"]
    assert (provenance["robot"], provenance["reference_frame"], provenance["ee_frame"]) == (
        "so101",
        "base_link",
        "gripper_frame_link",
    )
    assert provenance["joints"] == {j: j.removesuffix(".pos") for j in SO101_JOINTS}


@needs_pinocchio
def test_degrees_declared_as_radians_name_the_episode_joint_and_fix() -> None:
    data = open_lerobot(SO101_FIXTURE).mapping.model_dump(exclude_none=True)
    data["right_arm_q"]["unit"] = "rad"  # the fixture records degrees
    data["kinematics"] = {"robot": "so101"}
    dataset = open_lerobot(SO101_FIXTURE, mapping=parse_mapping(data, origin="test"))
    with pytest.raises(DatasetError) as caught:
        dataset.load(0)
    message = str(caught.value)
    assert message.startswith(
        "dataset 'lerobot-v3-so101-record-test', episode 0, field 'observation.state': right_arm_q <- "
        "observation.state[0:5] (rad): forward kinematics with robot 'so101': joint values look like degrees"
    )
    assert "'elbow_flex.pos (elbow_flex)' values" in message
    assert 'set unit = "deg" on the stream that holds these joints' in message


def test_a_missing_kinematics_extra_says_what_to_install(
    g1_root: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "pinocchio", None)  # import pinocchio now fails
    with pytest.raises(MissingExtraError, match=r"pip install 'phaselabel\[kinematics\]'"):
        open_lerobot(g1_root, mapping=g1_mapping(tmp_path))
