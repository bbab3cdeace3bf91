"""``phaselabel inspect``: features, value ranges, the guessed mapping as TOML and what is missing; the TOML saved
with ``--out`` and passed back with ``--mapping`` loads exactly the episodes the guess loads."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from phaselabel.cli import main
from phaselabel.datasets.inspection import inspect_lerobot
from phaselabel.datasets.lerobot import open_lerobot
from phaselabel.datasets.mapping import load_mapping
from phaselabel.datasets.source import sample_path
from phaselabel.episode import Episode
from phaselabel.errors import ConfigError
from support.named_datasets import (
    ALOHA_NAMES,
    dotted_names,
    ramp,
    unitree_names,
    vector,
    video,
    write_dataset,
)

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "lerobot-v3-so101-record-test"
ARRAYS = (
    "timestamps",
    "left_ee",
    "right_ee",
    "left_ee_quat",
    "right_ee_quat",
    "left_arm_q",
    "right_arm_q",
    "left_gripper",
    "right_gripper",
    "left_gripper_state",
    "right_gripper_state",
    "base_velocity",
    "base_pose",
    "torso",
)


def _same_episode(a: Episode, b: Episode) -> None:
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=name)
    assert (a.left_effector, a.right_effector, a.task, a.n_frames) == (
        b.left_effector,
        b.right_effector,
        b.task,
        b.n_frames,
    )
    assert set(a.cameras) == set(b.cameras) and a.repairs == b.repairs


def _g1(tmp_path: Path, *, stats: bool = True) -> Path:
    names = unitree_names("inspire")
    t = 60
    values = np.zeros((t, 26))
    values[:, 0] = ramp(t, 5, 40, 0.0, 0.7)
    values[:, 14:19] = ramp(t, 30, 40, 1.0, 0.2)[:, None]
    values[:, 19] = 0.4
    values[:, 20:26] = 1.0
    features = {
        "observation.state": vector("float32", 26, [names]),
        "action": vector("float32", 26, [names]),
        "observation.images.cam_high": video(),
    }
    return write_dataset(
        tmp_path / "g1",
        features=features,
        episodes=[{"observation.state": values, "action": values}] * 2,
        robot_type="Unitree_G1_Inspire",
        stats=stats,
    )


def _dex3(tmp_path: Path) -> Path:
    names = unitree_names("dex3")
    t = 50
    values = np.zeros((t, 28))
    values[:, 3] = ramp(t, 5, 30, 0.0, 1.2)
    values[:, 17:21] = ramp(t, 20, 30, 0.0, -1.5)[:, None]
    values[:, 24:28] = ramp(t, 20, 30, 0.0, 1.5)[:, None]
    features = {"observation.state": vector("float64", 28, names), "action": vector("float64", 28, names)}
    return write_dataset(
        tmp_path / "dex3", features=features, episodes=[{"observation.state": values, "action": values}]
    )


def _dotted(tmp_path: Path) -> Path:
    names = dotted_names()
    t = 50
    values = np.zeros((t, 34))
    values[:, :14] = ramp(t, 5, 30, -20.0, 45.0)[:, None]
    values[:, 14:24] = np.column_stack([ramp(t, 20, 30, 240.0, 30.0 + j) for j in range(10)])
    values[:, 24:34] = 200.0
    features = {"observation.state": vector("float32", 34, names), "action": vector("float32", 34, names)}
    return write_dataset(
        tmp_path / "dotted",
        features=features,
        episodes=[{"observation.state": values, "action": values + 1.0}] * 2,
        version="v3.0",
        stats=False,
    )


def _aloha(tmp_path: Path) -> Path:
    t = 40
    values = np.zeros((t, 14))
    values[:, 1] = ramp(t, 5, 25, 0.0, 0.8)
    values[:, 6] = ramp(t, 15, 20, 0.9, 0.1)
    values[:, 13] = 0.9
    features = {
        "observation.state": vector("float32", 14, ALOHA_NAMES),
        "action": vector("float32", 14, ALOHA_NAMES),
        "observation.images.cam_high": video(),
        "observation.images.cam_left_wrist": video(),
    }
    return write_dataset(
        tmp_path / "aloha", features=features, episodes=[{"observation.state": values, "action": values}]
    )


LAYOUTS: dict[str, Callable[[Path], Path]] = {
    "sample-galaxea-profile": lambda _: sample_path(),
    "so101-fixture": lambda _: FIXTURE,
    "g1-inspire": _g1,
    "g1-dex3": _dex3,
    "dotted-v3-no-stats": _dotted,
    "aloha": _aloha,
}


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_saved_toml_loads_the_same_episodes_as_the_guess(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], layout: str
) -> None:
    root = LAYOUTS[layout](tmp_path)
    out = tmp_path / "mapping.toml"
    assert main(["inspect", str(root), "--out", str(out)]) == 0
    capsys.readouterr()
    guessed = open_lerobot(root)
    saved = load_mapping(out)
    assert saved.model_dump(exclude={"origin"}) == guessed.mapping.model_dump(exclude={"origin"})
    from_file = open_lerobot(root, mapping=saved)
    for index in guessed.indices():
        _same_episode(guessed.load(index), from_file.load(index))


def test_inspect_prints_features_ranges_mapping_and_what_is_missing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["inspect", str(FIXTURE)]) == 0
    text = capsys.readouterr().out
    lines = text.splitlines()
    assert lines[0] == f"LeRobot dataset 'lerobot-v3-so101-record-test' (v3.0) at {FIXTURE}"
    assert lines[1] == "  robot: so101_follower; fps 30; 4 episodes"
    assert "  action  float32 [6]  (ranges from meta/stats.json)" in lines
    assert "        5  gripper.pos                      0.1609 … 39.58" in lines
    assert "  observation.images.top  video 480×640×3 (av1, 30 fps)" in lines
    assert "mapping: guessed by the generic profile" in lines
    start = lines.index("missing:")
    assert lines[start + 1 : start + 8] == [
        "  - no left arm",
        "  - no right end-effector position (the right arm is segmented on its joints)",
        "  - no base (a fixed base: no NAV phases)",
        "  - no torso",
        "  - no left wrist camera",
        "  - no right wrist camera",
        "  - no reference annotations",
    ]
    toml_at = lines.index("mapping TOML (save it with --out FILE, pass it back with --mapping FILE):")
    body = [line.strip() for line in lines[toml_at + 1 :] if line and not line.strip().startswith("#")]
    assert body == [
        'name = "generic"',
        "[right_arm_q]",
        'column = "observation.state"',
        "slice = [0, 5]",
        'unit = "deg"',
        "[right_gripper]",
        'column = "action"',
        "slice = [5, 6]",
        "closed = 0.1609010398387909",
        "open = 39.58165740966797",
        "[right_gripper_state]",
        'column = "observation.state"',
        "slice = [5, 6]",
        "closed = 0.1609010398387909",
        "open = 39.58165740966797",
        "[cameras]",
        'head = "observation.images.top"',
    ]


def test_ranges_come_from_one_episode_without_statistics(tmp_path: Path) -> None:
    report = inspect_lerobot(_g1(tmp_path, stats=False))
    action = next(f for f in report.features if f.key == "action")
    assert action.range_from == "episode 0" and action.names is not None and action.names[14] == "kLeftHandPinky"
    assert action.minimum is not None and action.maximum is not None
    assert action.minimum[0] == 0.0 and action.maximum[0] == pytest.approx(0.7, rel=1e-6)
    assert action.minimum[14] == pytest.approx(0.2, rel=1e-6) and action.maximum[14] == 1.0
    assert report.mapping is not None and report.mapping.left_gripper is not None
    assert report.missing == (
        "no left end-effector position (the left arm is segmented on its joints)",
        "no right end-effector position (the right arm is segmented on its joints)",
        "no base (a fixed base: no NAV phases)",
        "no torso",
        "no left wrist camera",
        "no right wrist camera",
        "no reference annotations",
    )


def test_an_unguessable_dataset_gets_a_skeleton_and_exit_code_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    t = 10
    root = write_dataset(
        tmp_path / "unnamed",
        features={"observation.state": vector("float32", 14), "action": vector("float32", 14)},
        episodes=[{"observation.state": np.zeros((t, 14)), "action": np.ones((t, 14))}],
    )
    out = tmp_path / "skeleton.toml"
    assert main(["inspect", str(root), "--out", str(out)]) == 1
    text = capsys.readouterr().out
    assert "  observation.state  float32 [14]  (ranges from meta/stats.json)" in text
    assert "cannot guess a mapping: cannot guess a field mapping: no feature's names say it holds arm joint" in text
    assert f"run `phaselabel inspect {root}`" in text
    skeleton = out.read_text(encoding="utf-8")
    assert skeleton.startswith(f"# no field mapping could be guessed for {root}:")
    assert '# column = "observation.state"' in skeleton
    with pytest.raises(ConfigError, match="no arm signal"):
        load_mapping(out)


def test_inspect_checks_a_given_mapping(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = _aloha(tmp_path)
    path = tmp_path / "left.toml"
    path.write_text('[left_arm_q]\ncolumn = "observation.state"\nslice = [0, 6]\n', encoding="utf-8")
    assert main(["inspect", str(root), "--mapping", str(path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert f"mapping: given ({path})" in lines
    assert "  - no left gripper or hand command (no grasp/release events on the left arm)" in lines
    assert "  - no right arm" in lines and "  - no cameras (the reasoner sees no pictures)" in lines


def test_inspect_refuses_what_is_not_a_lerobot_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "empty").mkdir()
    assert main(["inspect", str(tmp_path / "empty")]) == 2
    assert "inspect reads LeRobot dataset folders" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["inspect", str(FIXTURE), "--out", str(tmp_path)])  # a folder is not a mapping file
    assert "--out takes the mapping file to write" in capsys.readouterr().err
