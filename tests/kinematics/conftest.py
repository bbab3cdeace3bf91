"""Shared helpers for the forward-kinematics tests: pinocchio's own frame placements, set up independently."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

Placement = Callable[[Any, Mapping[str, float], str, str], tuple[NDArray[np.float64], NDArray[np.float64]]]


@pytest.fixture
def pinocchio_placement() -> Placement:
    """``(model, {joint: value}, reference, ee) -> (position (3,), rotation (3, 3))`` of ``ee`` in ``reference``.

    Every joint not named is at pinocchio's neutral configuration; frames are looked up as links
    (``BODY``) first, then any frame; ``forwardKinematics`` then ``updateFramePlacements``.
    """
    pin = pytest.importorskip("pinocchio", reason="the kinematics extra is not installed")

    def frame(model: Any, name: str) -> int:
        body = model.getFrameId(name, pin.FrameType.BODY)
        return int(body if body < len(model.frames) else model.getFrameId(name))

    def placement(
        model: Any, values: Mapping[str, float], reference: str, ee: str
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        q = pin.neutral(model)
        for name, value in values.items():
            joint = model.joints[model.getJointId(name)]
            if joint.nq == 2:
                q[joint.idx_q : joint.idx_q + 2] = (np.cos(value), np.sin(value))
            else:
                q[joint.idx_q] = value
        data = model.createData()
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        m = data.oMf[frame(model, reference)].actInv(data.oMf[frame(model, ee)])
        return np.array(m.translation), np.array(m.rotation)

    return placement
