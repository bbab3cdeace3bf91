"""NumPy array aliases used in type hints across the package."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["BoolArray", "FloatArray", "IntArray"]

FloatArray = NDArray[np.float64]
"""Float64 array (seconds, metres, radians, normalised values)."""

IntArray = NDArray[np.intp]
"""Index array (frames, positions)."""

BoolArray = NDArray[np.bool_]
"""Boolean mask."""
