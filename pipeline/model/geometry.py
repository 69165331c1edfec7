"""Elementary transforms and the rigid-body checks both robot loaders share.

A URDF and a DH/TOML file are held to the same rules: positive mass, a symmetric inertia
tensor about the centre of mass with non-negative principal moments that satisfy the
triangle inequality.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from dynid.pipeline.errors import RobotFileError
from dynid.pipeline.model.robot import inertia_matrix
from numpy.typing import ArrayLike

INERTIA_RTOL: float = 1e-6
"""Relative slack (of the largest principal moment) allowed by the inertia checks.

Robot files print inertias with a few significant digits, so an exactly thin rod or disk
can miss the triangle inequality by a rounding error; anything beyond this slack is a
wrong file, not rounding.
"""


def homogeneous(rotation: ArrayLike | None = None, translation: ArrayLike | None = None) -> np.ndarray:
    """A (4, 4) homogeneous transform from a (3, 3) rotation and a (3,) translation."""
    t = np.eye(4)
    if rotation is not None:
        t[:3, :3] = rotation
    if translation is not None:
        t[:3, 3] = translation
    return t


def rot_x(angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about x by `angle` rad."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about y by `angle` rad."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about z by `angle` rad."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_angles(rotation: ArrayLike) -> np.ndarray:
    """URDF's (roll, pitch, yaw) of a rotation R = Rz(yaw) Ry(pitch) Rx(roll), rad, shape (3,).

    The inverse of the readers' rpy on pitch ∈ (−π/2, π/2); at pitch = ±π/2 (gimbal lock) roll is
    set to 0 and yaw takes the whole rotation about z, which gives the same R.
    """
    r = np.asarray(rotation, dtype=float).reshape(3, 3)
    pitch = float(np.arctan2(-r[2, 0], np.hypot(r[0, 0], r[1, 0])))
    if np.hypot(r[0, 0], r[1, 0]) < 1e-12:
        return np.array([0.0, pitch, float(np.arctan2(-r[0, 1], r[1, 1]))])
    return np.array([float(np.arctan2(r[2, 1], r[2, 2])), pitch, float(np.arctan2(r[1, 0], r[0, 0]))])


def check_rigid_body(
    mass: float,
    inertia_com: np.ndarray,
    *,
    what: str,
    path: str | Path,
    moving: bool,
) -> None:
    """Raise if a body's mass and inertia cannot belong to a physical rigid body.

    A physical body has m ≥ 0 and principal moments about its COM that are ≥ 0 and obey
    the triangle inequality (each ≤ the sum of the other two). A body a joint moves must
    moreover have m > 0 and a positive-definite inertia (a point mass or an ideal rod
    would leave the joint with no rotational inertia to act on).

    Parameters
    ----------
    mass : float
        kg.
    inertia_com : ndarray, shape (3, 3)
        Inertia about the center of mass (kg·m²).
    what : str
        How the message names the body, e.g. ``"link 'forearm'"``.
    path : str or Path
        The robot file, for the message.
    moving : bool
        Apply the stricter rules for a body moved by a joint.
    """
    inertia = np.asarray(inertia_com, dtype=float)
    if not (np.isfinite(mass) and np.all(np.isfinite(inertia))):
        raise RobotFileError(f"{what} has a non-finite mass or inertia", path=path)
    if mass < 0.0:
        raise RobotFileError(f"{what} has negative mass {mass:g} kg", path=path, hint="A mass must be ≥ 0")
    # A massless fixed body with some inertia is a common Gazebo placeholder and harmless once merged,
    # so massless bodies are only an error when a joint moves them.
    if moving and mass == 0.0:
        raise RobotFileError(
            f"{what} has zero mass",
            path=path,
            hint="A body a joint moves needs its real (positive) mass and inertia; or make the joint fixed",
        )
    moments = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    scale = float(np.max(np.abs(moments)))
    slack = INERTIA_RTOL * scale
    principal = ", ".join(f"{m:.6g}" for m in moments)
    if moments[0] < -slack or (moving and moments[0] <= slack):
        raise RobotFileError(
            f"{what} has an inertia that is not positive definite (principal moments {principal} kg·m²)",
            path=path,
            hint="Check the signs and units of ixx..izz; they are about the center of mass",
        )
    if moments[2] > moments[0] + moments[1] + slack:
        raise RobotFileError(
            f"{what} has an inertia that violates the triangle inequality (principal moments {principal} "
            "kg·m²: the largest exceeds the sum of the other two)",
            path=path,
            hint="No rigid body has such an inertia; check the values and that they are about the COM",
        )


def com_inertia(pi: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Split 10 standard parameters into mass, COM (3,) and inertia about the COM (3, 3).

    A massless body has its COM at the frame origin by convention.
    """
    m = float(pi[0])
    if m == 0.0:
        return 0.0, np.zeros(3), inertia_matrix(pi)
    c = np.asarray(pi[1:4], dtype=float) / m
    i_com = inertia_matrix(pi) - m * (c @ c * np.eye(3) - np.outer(c, c))
    return m, c, i_com
