"""Dexterous hands (and grippers recorded as several columns) as one closure signal, 0 = closed … 1 = open:
selection by slice or names, exclusion, reduce mean/min/max/sum, weights, each joint's ends and direction
(mapping, meta/stats.json, the episode), the measured state on the command's ends, and the effector."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from phaselabel.config import SegmentConfig
from phaselabel.datasets.lerobot import open_lerobot
from phaselabel.datasets.mapping import JointEnds, StreamShapeError, StreamSpec, load_mapping, parse_mapping
from phaselabel.errors import ConfigError, DatasetError
from phaselabel.segment.gripper import gripper_events
from support.named_datasets import INSPIRE, dotted_names, ramp, unitree_names, vector, video, write_dataset

T = 90
HAND6 = [f"kLeftHand{f}" for f in INSPIRE]


# ---------------------------------------------------------------------- StreamSpec on arrays
def test_mean_of_normalised_fingers_without_the_thumb_rotation() -> None:
    values = np.array([[1.0, 1.0, 1.0, 1.0, 1.0, 0.3], [0.0, 0.2, 0.4, 0.6, 0.8, 0.9]])
    spec = StreamSpec(column="c", slice=(0, 6), exclude=["kLeftHandThumbRotation"], reduce="mean", closed=0.0, open=1.0)
    out = spec.extract("left_gripper", values, names=HAND6)
    np.testing.assert_allclose(out, [1.0, 0.4])  # the rotation (0.3, 0.9) is not part of the closure


def test_selection_by_names_in_their_order() -> None:
    values = np.arange(12.0).reshape(2, 6)
    spec = StreamSpec(column="c", names=["kLeftHandIndex", "kLeftHandPinky"], reduce="max", closed=0.0, open=10.0)
    np.testing.assert_allclose(spec.extract("left_gripper", values, names=HAND6), [0.3, 0.9])


@pytest.mark.parametrize(
    ("reduce", "weights", "expected"),
    [
        ("mean", None, [0.5, 0.25]),
        ("min", None, [0.0, 0.0]),
        ("max", None, [1.0, 0.5]),
        ("mean", [3.0, 1.0], [0.25, 0.125]),
    ],
)
def test_reduce_and_weights(reduce: str, weights: list[float] | None, expected: list[float]) -> None:
    values = np.array([[0.0, 100.0], [0.0, 50.0]])
    spec = StreamSpec.model_validate(
        {"column": "c", "reduce": reduce, "weights": weights, "closed": 0.0, "open": 100.0}
    )
    np.testing.assert_allclose(spec.extract("left_gripper", values), expected)


def test_per_joint_ends_give_each_finger_its_own_direction() -> None:
    # joint 0 closes from 0 to 200 (device units), joint 1 from 1.5 rad to 0: both half closed in frame 1
    values = np.array([[0.0, 1.5], [100.0, 0.75], [200.0, 0.0]])
    spec = StreamSpec(column="c", reduce="mean", closed=[200.0, 0.0], open=[0.0, 1.5])
    np.testing.assert_allclose(spec.extract("right_gripper", values), [1.0, 0.5, 0.0])


@pytest.mark.parametrize(("open_at", "expected"), [("max", [0.0, 0.5, 1.0]), ("min", [1.0, 0.5, 0.0])])
def test_ends_from_statistics_oriented_by_open_at(open_at: str, expected: list[float]) -> None:
    values = np.array([[0.0, 0.0], [125.0, 125.0], [250.0, 250.0]])
    spec = StreamSpec.model_validate({"column": "c", "reduce": "mean", "open_at": open_at})
    stats = ([0.0, 0.0], [250.0, 250.0])
    np.testing.assert_allclose(spec.extract("left_gripper", values, stats=stats), expected)


def test_open_at_zero_takes_the_end_nearer_zero() -> None:
    spec = StreamSpec(column="c", reduce="mean", open_at="zero")
    ends = spec.ends("left_gripper", np.zeros((2, 3)), stats=([-1.57, 0.0, -0.6], [0.0, 1.75, 1.05]))
    assert ends == JointEnds(closed=(-1.57, 1.75, 1.05), open=(0.0, 0.0, -0.6), source="statistics")


def test_open_at_start_takes_the_end_the_episode_starts_nearer() -> None:
    # device units, direction per joint undocumented: joint 0 closes upwards, joint 1 downwards; the hand starts open
    values = np.array([[10.0, 240.0], [130.0, 120.0], [250.0, 0.0], [10.0, 240.0]])
    spec = StreamSpec(column="c", reduce="mean", open_at="start")
    ends = spec.ends("left_gripper", values, stats=([0.0, 0.0], [250.0, 250.0]))
    assert ends == JointEnds(closed=(250.0, 0.0), open=(0.0, 250.0), source="statistics")
    np.testing.assert_allclose(spec.extract("left_gripper", values), [1.0, 0.5, 0.0, 1.0])  # the episode's own range


def test_ends_from_the_episode_when_nothing_is_given() -> None:
    values = np.array([[10.0, 5.0, 7.0], [30.0, 15.0, 7.0], [20.0, 10.0, 7.0]])
    spec = StreamSpec(column="c", reduce="mean")
    ends = spec.ends("left_gripper", values)
    assert ends == JointEnds(closed=(10.0, 5.0, 7.0), open=(30.0, 15.0, 7.0), source="episode")
    assert ends.flat == (2,)  # the third joint never moved: it is left out of the closure
    np.testing.assert_allclose(spec.extract("left_gripper", values), [0.0, 1.0, 0.5])


def test_a_hand_that_never_moves_reads_open() -> None:
    spec = StreamSpec(column="c", reduce="mean")
    np.testing.assert_allclose(spec.extract("left_gripper", np.full((3, 4), 0.2)), [1.0, 1.0, 1.0])


def test_sum_adds_raw_finger_positions_then_normalises() -> None:
    fingers = np.array([[0.0, 0.0], [0.02, 0.02], [0.04, 0.04]])
    spec = StreamSpec(column="c", reduce="sum", closed=0.0, open=0.08)
    np.testing.assert_allclose(spec.extract("left_gripper", fingers), [0.0, 0.5, 1.0])


def test_a_gripper_recorded_as_two_columns_is_still_a_gripper() -> None:
    spec = StreamSpec(column="c", slice=(3, 5), reduce="mean")
    signal = spec.gripper_signal("left_gripper", np.array([[0, 0, 0, 0.0, 0.04], [0, 0, 0, 0.04, 0.0]]))
    assert signal.effector == "gripper" and signal.ends is not None and signal.ends.source == "episode"
    assert StreamSpec(column="c", slice=(0, 3), reduce="mean").effector_of(3) == "hand"
    assert StreamSpec(column="c", reduce="mean", effector="gripper").effector_of(6) == "gripper"


def test_selection_errors_say_what_is_wrong() -> None:
    values = np.zeros((2, 6))
    with pytest.raises(StreamShapeError, match=r"no names in meta/info\.json"):
        StreamSpec(column="c", reduce="mean", exclude=["kLeftHandThumbRotation"]).extract("left_gripper", values)
    with pytest.raises(StreamShapeError, match=r"\['kLeftHandPalm'\] are not among the column's names"):
        StreamSpec(column="c", names=["kLeftHandPalm"], reduce="mean").extract("left_gripper", values, names=HAND6)
    with pytest.raises(StreamShapeError, match="'closed' has 2 entries for 6 selected values"):
        StreamSpec(column="c", reduce="mean", closed=[0.0, 0.0], open=[1.0, 1.0]).extract("left_gripper", values)
    with pytest.raises(StreamShapeError, match="'weights' has 2 entries for 6 selected values"):
        StreamSpec(column="c", reduce="mean", weights=[1.0, 2.0]).extract("left_gripper", values)
    with pytest.raises(StreamShapeError, match="set 'reduce'"):
        StreamSpec(column="c").extract("left_gripper", values)


@pytest.mark.parametrize(
    ("body", "key", "words"),
    [
        ('slice = [0, 2]\nnames = ["a"]\n', "left_gripper", "not both"),
        ('reduce = "min"\nweights = [1.0, 2.0]\n', "left_gripper", "reduce = 'mean' only"),
        ('weights = [1.0, -2.0]\nreduce = "mean"\n', "left_gripper.weights", "positive"),
        ("closed = [0.0, 1.0]\nopen = 1.0\n", "left_gripper", "lists of one length"),
        ('closed = [0.0, 1.0]\nopen = [1.0, 1.0]\nreduce = "mean"\n', "left_gripper", "differ at position(s) [1]"),
        ('closed = 0.0\nopen = 1.0\nopen_at = "min"\n', "left_gripper", "only without 'closed'/'open'"),
        ('closed = [0.0, 0.0]\nopen = [1.0, 1.0]\nreduce = "sum"\n', "left_gripper", "one 'closed' and one 'open'"),
        ('open_at = "middle"\n', "left_gripper.open_at", "'max', 'min', 'zero' or 'start'"),
    ],
)
def test_hand_mapping_validation(tmp_path: Path, body: str, key: str, words: str) -> None:
    path = tmp_path / "m.toml"
    path.write_text(f'[left_arm_q]\ncolumn = "a"\n[left_gripper]\ncolumn = "g"\n{body}', encoding="utf-8")
    with pytest.raises(ConfigError) as err:
        load_mapping(path)
    assert f"key '{key}'" in str(err.value) and words in str(err.value)


def test_only_grippers_take_hand_keys() -> None:
    for key, value in (("effector", "hand"), ("open_at", "max"), ("reduce", "mean")):
        with pytest.raises(ConfigError, match=f"key 'torso.{key}': only gripper streams take '{key}'"):
            parse_mapping({"left_arm_q": {"column": "a"}, "torso": {"column": "t", key: value}}, origin="m")


# ---------------------------------------------------------------------- hands read from datasets
def _inspire_episode(t: int = T) -> dict[str, np.ndarray]:
    """Left hand: pre-shape (opens 0.7 -> 1.0), closes on an object (command 0.1, the fingers stop at 0.45), relaxes."""
    arms = np.zeros((t, 14))
    arms[:, 0] = ramp(t, 10, 40, 0.0, 0.6)
    fingers_cmd = ramp(t, 5, 15, 0.7, 1.0) - ramp(t, 40, 50, 0.0, 0.9)
    fingers_state = np.maximum(fingers_cmd, 0.45)
    rotation = np.full(t, 0.3)
    cmd = np.column_stack([arms, *[fingers_cmd] * 5, rotation, np.ones((t, 6))])
    state = np.column_stack([arms, *[fingers_state] * 5, rotation, np.ones((t, 6))])
    return {"observation.state": state, "action": cmd}


def _inspire(tmp_path: Path, **kwargs: Any) -> Path:
    names = unitree_names("inspire")
    features = {
        "observation.state": vector("float32", 26, [names]),
        "action": vector("float32", 26, [names]),
        "observation.images.cam_high": video(),
    }
    return write_dataset(
        tmp_path / "g1", features=features, episodes=[_inspire_episode()], robot_type="Unitree_G1_Inspire", **kwargs
    )


def test_inspire_hand_reads_as_a_gripper_with_events(tmp_path: Path) -> None:
    ds = open_lerobot(_inspire(tmp_path))
    ep = ds.load(0)
    assert ep.left_effector == "hand" and ep.right_effector == "hand"
    assert ep.left_gripper is not None and ep.left_gripper_state is not None and ep.right_gripper is not None
    expected = _inspire_episode()["action"][:, 14:19].astype(np.float32).mean(axis=1)  # 0 … 1 already; no rotation
    np.testing.assert_allclose(ep.left_gripper, expected, rtol=1e-6)
    assert ep.left_gripper_state[60] == pytest.approx(0.45, abs=1e-6)  # stopped short of the command (0.1)
    assert ep.left_gripper[60] == pytest.approx(0.1, abs=1e-6)
    np.testing.assert_allclose(ep.right_gripper, 1.0)
    cfg = SegmentConfig()
    found = gripper_events(
        ep.left_gripper,
        ep.timestamps,
        arm="left",
        min_change=cfg.gripper_min_change,
        deadband=cfg.gripper_deadband,
        onset_tolerance=cfg.gripper_onset_tolerance,
    )
    events = [(e.kind, e.frame) for e in found]
    assert events == [("open", 6), ("close", 41)]  # the pre-shape opening, then the grasp (ramps from 5 and 40)
    assert ep.repairs == ()  # Inspire ends are known: nothing assumed per episode


def test_hand_without_statistics_uses_the_episode_and_says_so(tmp_path: Path) -> None:
    names = dotted_names()
    features = {"observation.state": vector("float32", 34, names), "action": vector("float32", 34, names)}
    t = 60
    hand = np.column_stack([ramp(t, 20, 30, 200.0 - 10 * j, 40.0 + 5 * j) for j in range(10)])  # larger = open
    arms = np.column_stack([ramp(t, 10, 30, 0.0, 30.0)] * 14)
    values = np.column_stack([arms, hand, np.full((t, 10), 250.0)])
    root = write_dataset(
        tmp_path / "dotted",
        features=features,
        episodes=[{"observation.state": values, "action": values}],
        version="v3.0",
        stats=False,
    )
    ds = open_lerobot(root)
    assert ds.mapping.left_gripper is not None and ds.mapping.left_gripper.closed is None
    ep = ds.load(0)
    assert ep.left_effector == "hand" and ep.left_gripper is not None and ep.left_gripper_state is not None
    np.testing.assert_allclose(ep.left_gripper[[0, -1]], [1.0, 0.0], atol=1e-6)  # each joint on its own range
    np.testing.assert_allclose(ep.left_gripper_state, ep.left_gripper, atol=1e-6)  # the command's ends
    np.testing.assert_allclose(ep.right_gripper, 1.0)  # a hand that never moved reads open
    assert ep.left_arm_q is not None and ep.left_arm_q[-1, 0] == pytest.approx(np.deg2rad(30.0), rel=1e-6)
    assert "left_gripper: ends of its 10 values from this episode's range (open at start, assumed)" in ep.repairs
    assert any(
        n.startswith(
            "left_gripper <- action[14:24] (open at start, mean, hand): the 10 values' closed/open ends from each"
        )
        for n in ds.notes
    )


def test_state_shares_the_commands_ends_in_a_hand_written_mapping(tmp_path: Path) -> None:
    root = _inspire(tmp_path)
    mapping = parse_mapping(
        {
            "left_arm_q": {"column": "observation.state", "slice": [0, 7]},
            "left_gripper": {
                "column": "action",
                "names": HAND6[:5],
                "reduce": "mean",
                "closed": [0.0] * 5,
                "open": [2.0] * 5,
            },
            "left_gripper_state": {"column": "observation.state", "names": HAND6[:5], "reduce": "mean"},
        },
        origin="m",
    )
    ep = open_lerobot(root, mapping=mapping).load(0)
    assert ep.left_gripper is not None and ep.left_gripper_state is not None
    assert ep.left_gripper_state[60] == pytest.approx(0.45 / 2.0, abs=1e-6)  # normalised by the command's ends
    assert ep.left_effector == "hand" and ep.right_effector == "gripper"


def test_hand_with_statistics_gets_per_joint_ends_from_them(tmp_path: Path) -> None:
    names = unitree_names("dex3")
    features = {"observation.state": vector("float64", 28, names), "action": vector("float64", 28, names)}
    t = 50
    closed_l = np.array([0.0, 1.0, 1.75, -1.57, -1.75, -1.57, -1.75])  # thumb0 is left out anyway
    values = np.zeros((t, 28))
    u = ramp(t, 20, 30, 0.0, 1.0)
    values[:, 14:21] = u[:, None] * closed_l
    values[:, 14] = np.where(np.arange(t) % 2, 0.5, -0.5)  # the thumb rotation wiggles
    values[:, 15] = -0.6 + u * 1.6  # thumb1 from -0.6 (open, nearer 0) to 1.0
    root = write_dataset(
        tmp_path / "dex3", features=features, episodes=[{"observation.state": values, "action": values}]
    )
    ds = open_lerobot(root)
    assert ds.mapping.left_gripper is not None and ds.mapping.left_gripper.exclude == ["kLeftHandThumb0"]
    ep = ds.load(0)
    assert ep.left_gripper is not None
    np.testing.assert_allclose(ep.left_gripper[[0, -1]], [1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(ep.right_gripper, 1.0)  # right hand at rest (all zeros: its statistics are flat)


def test_a_mapping_naming_values_of_a_column_without_names_fails_the_episode(tmp_path: Path) -> None:
    root = _inspire(tmp_path)
    mapping = parse_mapping(
        {
            "left_arm_q": {"column": "observation.state", "slice": [0, 7]},
            "left_gripper": {"column": "timestamp", "names": ["kLeftHandPinky"], "reduce": "mean"},
        },
        origin="names.toml",
    )
    with pytest.raises(DatasetError, match=r"'names' selects values by name, but the column has no names") as err:
        open_lerobot(root, mapping=mapping).load(0)
    assert "names.toml" in str(err.value)
