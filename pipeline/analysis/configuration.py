"""Checks of a joint configuration given by a user (length, finite values, joint limits)."""

from __future__ import annotations

import numpy as np
from dynid.pipeline.errors import ConfigurationError
from dynid.pipeline.model.robot import RobotModel

LIMIT_SLACK = 1e-9
"""A position this far (rad or m) beyond a limit still counts as within it (round-off of typed values)."""


def check_configuration(
    model: RobotModel, values: object, *, what: str = "configuration", limits: bool = True
) -> np.ndarray:
    """`values` as a float array (n,), refused when of the wrong length, not finite or outside the limits.

    Parameters
    ----------
    model : RobotModel
    values : array-like, shape (n,)
        Joint positions (rad or m), or rates when `limits` is False.
    what : str
        How the message names the values (e.g. ``"--at"``).
    limits : bool
        Check the joint position limits.

    Raises
    ------
    ConfigurationError
    """
    arr = np.asarray(values, dtype=float).ravel()
    n = model.n_dof
    names = ", ".join(model.joint_names)
    if arr.size != n:
        raise ConfigurationError(
            f"{what} has {arr.size} value(s) but robot '{model.name}' has {n} joints ({names})",
            hint=f"Give {n} comma-separated numbers, one per joint in that order",
        )
    if not np.all(np.isfinite(arr)):
        raise ConfigurationError(
            f"{what} has a value that is not a finite number", hint="Give finite numbers"
        )
    if limits:
        lower, upper = model.limit_array("lower"), model.limit_array("upper")
        outside = np.flatnonzero((arr < lower - LIMIT_SLACK) | (arr > upper + LIMIT_SLACK))
        if outside.size:
            j = int(outside[0])
            raise ConfigurationError(
                f"{what}: {model.joint_names[j]} = {arr[j]:g} is outside its limits "
                f"[{lower[j]:g}, {upper[j]:g}]",
                hint="Give a configuration within the robot file's joint limits",
            )
    return arr
