"""Inverse-kinematics joints on the SO-101 model: FK residual, and FK phases equal the EE-recorded phases."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from phaselabel.datasets.synthetic import generate
from phaselabel.segment import segment_episode
from phaselabel.testing.ik import IKJointMap, signal_copy

IK = IKJointMap()
# exact seeds: stop-and-go and continuous scenarios, both frame rates
CASES = [
    ("pick_place", 0, 15.0),
    ("handover", 2, 30.0),
    ("bimanual_lift", 1, 15.0),
    ("continuous_pick_place", 0, 30.0),
    ("hesitation_substeps", 1, 15.0),
    ("async_bimanual", 2, 30.0),  # an onset at the activity threshold: needs the 1 nm solve tolerance
]


@pytest.mark.parametrize(("scenario", "seed", "fps"), CASES)
def test_ik_residual_below_1mm(scenario: str, seed: int, fps: float) -> None:
    item = generate(scenario, seed=seed, fps=fps)
    for arm in ("left", "right"):
        solution = IK.solve("so101", arm, item.ee_in_shoulder_m[arm])
        assert solution.max_residual_m < 1e-3
        fk = IK.kinematics("so101", arm).positions(solution.joints)
        assert float(np.max(np.linalg.norm(fk - solution.target, axis=1))) < 1e-3
        assert solution.joints.shape == (item.episode.n_frames, 5)


@pytest.mark.parametrize(("scenario", "seed", "fps"), CASES)
def test_fk_phases_equal_ee_phases_within_one_frame(scenario: str, seed: int, fps: float) -> None:
    item = generate(scenario, seed=seed, fps=fps)
    ee = segment_episode(signal_copy(item, IK, "ee").episode)
    fk_copy = signal_copy(item, IK, "fk")
    assert fk_copy.episode.arm_signal("left") == "fk" and fk_copy.episode.arm_signal("right") == "fk"
    fk = segment_episode(fk_copy.episode)
    assert len(fk.phases) == len(ee.phases)
    for a, b in zip(ee.phases, fk.phases, strict=True):
        assert a.label == b.label
        assert abs(a.start_s - b.start_s) <= 1.0 / fps + 1e-9
        assert abs(a.end_s - b.end_s) <= 1.0 / fps + 1e-9


def test_deterministic_and_cached() -> None:
    item = generate("pick_place", seed=3, fps=15.0)
    path = item.ee_in_shoulder_m["right"]
    first = IKJointMap()("so101", "right", path)
    again = IKJointMap()("so101", "right", path.copy())
    np.testing.assert_array_equal(first, again)
    assert IK.solve("so101", "right", path) is IK.solve("so101", "right", path)
