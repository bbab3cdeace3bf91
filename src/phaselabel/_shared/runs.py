"""Run-length helpers shared by the segmentation steps (half-open frame ranges)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from phaselabel._shared.arrays import IntArray

__all__ = ["mask_from_runs", "true_runs", "value_runs"]


def true_runs(mask: NDArray[np.bool_]) -> tuple[IntArray, IntArray]:
    """Start and end (exclusive) frames of the ``True`` runs of a 1-D boolean mask."""
    d = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def value_runs(values: NDArray[np.generic]) -> tuple[IntArray, IntArray]:
    """Start and end (exclusive) frames of maximal constant runs of ``values``.

    Args:
        values: (T,) or (T, k); a row-wise change in any column starts a new run.
    """
    n = values.shape[0]
    if n == 0:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    change = values[1:] != values[:-1]
    if change.ndim > 1:
        change = change.any(axis=1)
    starts = np.concatenate(([0], np.flatnonzero(change) + 1)).astype(np.intp)
    ends = np.concatenate((starts[1:], [n])).astype(np.intp)
    return starts, ends


def mask_from_runs(starts: IntArray | list[int], ends: IntArray | list[int], n: int) -> NDArray[np.bool_]:
    """Boolean (n,) mask that is ``True`` on every ``[start, end)`` range."""
    d = np.zeros(n + 1, np.int32)
    np.add.at(d, np.asarray(starts, np.intp), 1)
    np.add.at(d, np.asarray(ends, np.intp), -1)
    return np.cumsum(d[:-1]) > 0
