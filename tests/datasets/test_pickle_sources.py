"""Dataset objects travel to batch worker processes by pickling: every reader must survive it."""

from __future__ import annotations

import pickle

import numpy as np

from phaselabel.datasets.source import open_source


def test_a_lerobot_dataset_survives_pickling_and_still_loads_and_warns_once() -> None:
    source = open_source("sample")
    copy = pickle.loads(pickle.dumps(source))
    a, b = source.load(0), copy.load(0)
    assert type(copy).__name__ == "LeRobotDataset" and copy.indices() == source.indices() == [0]
    assert np.array_equal(a.timestamps, b.timestamps) and np.array_equal(a.left_gripper, b.left_gripper)
    copy._warn_once("test-key", "a note")  # the lock is rebuilt, so warnings still work
    copy._warn_once("test-key", "a note")
    assert copy.notes.count("a note") == 1
