"""Joint values against the model's joint limits: degrees given as radians, wrong joints (design §2.6).

A robot description declares each joint's range in radians (metres for prismatic joints). Values recorded in
degrees but declared as radians lie far outside it (past twice the largest limit, or spread wider than the
whole range), and inside it once multiplied by π/180: that is an error naming the joint, the values and the
fix (``unit = "deg"`` on the stream). Values outside the range that
degrees do not explain point at a wrong correspondence or another zero; small excursions (sensor noise,
a limit a little tighter than the hardware) are allowed up to a tolerance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from phaselabel.kinematics.errors import JointLimitError, JointUnitsError

__all__ = ["check_joint_limits"]

_UNBOUNDED = 1e30  # pinocchio stores "no limit" as ±DBL_MAX


def check_joint_limits(
    q: ArrayLike,
    names: Sequence[str],
    lower: ArrayLike,
    upper: ArrayLike,
    *,
    tolerance: float,
    prismatic: Sequence[bool] | None = None,
) -> None:
    """Raise when any joint's recorded values leave its limits by more than ``tolerance``.

    Args:
        q: (T, k) joint values, one column per name (rad; m for prismatic joints). NaN values are ignored.
        names: the k joint names used in messages (the dataset's names, with the model's in brackets if wanted).
        lower, upper: (k,) the model's limits; beyond ±1e30 a side counts as unbounded.
        tolerance: allowed excursion past a limit (rad, or m for prismatic joints), >= 0.
        prismatic: (k,) which joints are prismatic (never judged for degrees); default none.

    Raises:
        JointUnitsError: some joints leave their limits but fit them once read as degrees.
        JointLimitError: some joints leave their limits and degrees do not explain it.
    """
    values = np.asarray(q, dtype=np.float64)
    if values.ndim == 1:
        values = values[:, None]
    lo, hi = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
    if not (values.shape[1] == len(names) == lo.shape[0] == hi.shape[0]):
        raise ValueError(f"{values.shape[1]} columns, {len(names)} names, {lo.shape[0]}/{hi.shape[0]} limits")
    if not math.isfinite(tolerance) or tolerance < 0:
        raise ValueError(f"tolerance must be finite and >= 0, got {tolerance!r}")
    linear = list(prismatic) if prismatic is not None else [False] * len(names)
    if values.shape[0] == 0:
        return
    finite = np.isfinite(values)
    degrees: list[str] = []
    others: list[str] = []
    for j, name in enumerate(names):
        column = values[finite[:, j], j]
        if column.size == 0:
            continue
        vmin, vmax = float(column.min()), float(column.max())
        low = lo[j] if lo[j] > -_UNBOUNDED else -math.inf
        high = hi[j] if hi[j] < _UNBOUNDED else math.inf
        if vmin >= low - tolerance and vmax <= high + tolerance:
            continue
        unit = "m" if linear[j] else "rad"
        text = f"{name!r} values {vmin:.4g} … {vmax:.4g} {unit}, limits {low:.4g} … {high:.4g} {unit}"
        as_rad = (math.radians(vmin), math.radians(vmax))
        fits_as_degrees = as_rad[0] >= low - tolerance and as_rad[1] <= high + tolerance
        # radians that overshoot a little are not degrees: degrees also overshoot grossly (past twice the
        # largest limit) or spread wider than the joint's whole range
        gross = max(abs(vmin), abs(vmax)) > 2.0 * max(abs(low), abs(high)) or vmax - vmin > high - low
        if not linear[j] and fits_as_degrees and gross:
            degrees.append(f"{text} (as degrees {as_rad[0]:.4g} … {as_rad[1]:.4g} rad)")
        else:
            others.append(text)
    if degrees:
        raise JointUnitsError(
            "joint values look like degrees declared as radians: " + "; ".join(degrees + others),
            fix='set unit = "deg" on the stream that holds these joints, e.g. [left_arm_q] unit = "deg"',
        )
    if others:
        raise JointLimitError(
            f"joint values leave the model's limits by more than {tolerance:g}: " + "; ".join(others),
            fix="check the joint correspondence, the joints' zero and sign, and the stream's unit; "
            "or raise the limit tolerance",
        )
