"""Errors of the forward-kinematics stage (design §2.6).

Each is a :class:`~phaselabel.errors.ConfigError`: a wrong robot name, frame, joint correspondence or unit is a
mistake in the mapping, and the message says which name or value and how to fix it.
"""

from __future__ import annotations

from phaselabel.errors import ConfigError

__all__ = ["JointLimitError", "JointMatchError", "JointUnitsError", "KinematicsError"]


class KinematicsError(ConfigError):
    """A robot description, frame or joint correspondence cannot be used.

    Args:
        problem: what is wrong, including the offending name or value.
        fix: optional hint on how to fix it.
    """

    def __init__(self, problem: str, *, fix: str | None = None) -> None:
        super().__init__(problem + (f" ({fix})" if fix else ""))
        self.problem = problem
        self.fix = fix


class JointMatchError(KinematicsError):
    """Dataset joint names cannot be matched to model joint names: ambiguous, unknown or duplicated."""


class JointLimitError(KinematicsError):
    """Joint values lie outside the model's joint limits by more than the tolerance."""


class JointUnitsError(JointLimitError):
    """Joint values look like degrees given as radians: far outside the limits, inside them once converted."""
