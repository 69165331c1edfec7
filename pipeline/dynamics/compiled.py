"""The compiled regressor kernel: used by `dynid.pipeline.dynamics.regressor` when numba is installed.

With numba (the ``dynid[fast]`` extra) the regressor rows are computed one sample at a time by
`dynid.pipeline.dynamics._regressor_jit.regressor_rows`, which skips the zero blocks of joints
that do not carry a body and writes the output once; without it (or with ``DYNID_NO_JIT`` set)
the recorded numpy recursion runs. Both agree to round-off, structural zeros included: the
kernel takes the same snapped joint geometry as the recorded recursion (`JointStep`), so an
entry that is an exact zero there is one here.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cache

import numpy as np
from dynid.pipeline.dynamics.recursion import JointStep, _snap, fingerprint
from dynid.pipeline.model.robot import RobotModel

DRIVE_CODES = {"Ia": 0, "Fv": 1, "Fc": 2, "Fo": 3}
"""Kernel code of each drive column."""


@cache
def _importable() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def available() -> bool:
    """True when the compiled kernel runs: numba importable and DYNID_NO_JIT not set."""
    return not os.environ.get("DYNID_NO_JIT") and _importable()


@dataclass(frozen=True)
class KernelRobot:
    """A robot's kinematics as the kernel's arrays (see `regressor_rows` for their meaning).

    parents (n,) int64; revolute (n,) bool; rot_t (n, 3, 3, 3) the factors of Rⱼᵀ for
    (1, cos qⱼ, sin qⱼ); offset, slide, axis (n, 3); base_acc (3,) = −g; carries (n, n) bool.
    """

    parents: np.ndarray
    revolute: np.ndarray
    rot_t: np.ndarray
    offset: np.ndarray
    slide: np.ndarray
    axis: np.ndarray
    base_acc: np.ndarray
    carries: np.ndarray


def kernel_robot(model: RobotModel) -> KernelRobot:
    """The kernel's arrays for an open-chain `model` (a tree in topological order)."""
    steps = [JointStep(joint) for joint in model.joints]
    n = model.n_dof
    rot_t = np.zeros((n, 3, 3, 3))
    for j, step in enumerate(steps):
        r0t = np.array(step.r0t)
        for f, factor in enumerate(step.rot_t):
            product = np.array(factor) @ r0t
            rot_t[j, f] = [[_snap(float(v)) for v in row] for row in product]
    carries = np.eye(n, dtype=bool)
    for j, parent in enumerate(model.parents):
        if parent >= 0:
            carries[:, j] |= carries[:, parent]
    return KernelRobot(
        parents=np.asarray(model.parents, dtype=np.int64),
        revolute=np.array([step.revolute for step in steps]),
        rot_t=rot_t,
        offset=np.array([step.offset for step in steps], dtype=float).reshape(n, 3),
        slide=np.array([step.slide for step in steps], dtype=float).reshape(n, 3),
        axis=np.array([step.axis for step in steps], dtype=float).reshape(n, 3),
        base_acc=np.array([float(-g) for g in model.gravity]),
        carries=carries,
    )


_ROBOTS: dict[bytes, KernelRobot] = {}


def fill(
    model: RobotModel,
    drive_columns: tuple[str, ...],
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    coulomb: np.ndarray,
    out: np.ndarray,
) -> None:
    """Write the regressor rows of samples q, qd, qdd (m, n) into a C-contiguous out (m, n, p).

    coulomb (m, n) is the Coulomb column's signal (sgn q̇ or tanh(q̇/ε)), computed by the caller
    with numpy so that it is the numpy engine's to the bit.
    """
    from dynid.pipeline.dynamics._regressor_jit import regressor_rows

    key = fingerprint(model)
    robot = _ROBOTS.get(key)
    if robot is None:
        if len(_ROBOTS) >= 8:
            _ROBOTS.clear()
        robot = _ROBOTS[key] = kernel_robot(model)
    codes = np.array([DRIVE_CODES[name] for name in drive_columns], dtype=np.int64)
    regressor_rows(
        np.ascontiguousarray(q, dtype=float),
        np.ascontiguousarray(qd, dtype=float),
        np.ascontiguousarray(qdd, dtype=float),
        robot.parents,
        robot.revolute,
        robot.rot_t,
        robot.offset,
        robot.slide,
        robot.axis,
        robot.base_acc,
        robot.carries,
        codes,
        np.ascontiguousarray(coulomb, dtype=float),
        out,
    )
