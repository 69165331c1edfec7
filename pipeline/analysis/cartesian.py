"""The dynamic model in operational space.

Siciliano et al., "Robotics: Modelling, Planning and Control", §7.8.

For a frame with geometric Jacobian J (linear rows first, base-aligned axes at the frame's origin, or
at a point fixed in the frame),
M = B(q) + B_m and the task rows chosen (all six by default)::

    Λ = (J M⁻¹ Jᵀ)⁻¹             (= J⁻ᵀ M J⁻¹ when J is square)
    μ = Λ (J M⁻¹ c − J̇ q̇)
    g_p = Λ J M⁻¹ g

so that Λ ẍ + μ + g_p = F for the task-space force F with τ = Jᵀ F (friction excluded). Near a
singularity J M⁻¹ Jᵀ loses rank; dynid refuses, unless a damping λ is given: then
Λ = (J M⁻¹ Jᵀ + λ² I)⁻¹ (the damped least-squares inverse; Nakamura & Hanafusa, 1986; Chiaverini, 1997).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dynid.pipeline.dynamics.derivatives import FrameRef, frame_kinematics, frame_names, resolve_frame
from dynid.pipeline.dynamics.equations import coriolis_vector, gravity_vector, mass_matrix
from dynid.pipeline.errors import ConfigurationError
from dynid.pipeline.model.robot import RobotModel

TASK_ROWS: tuple[str, ...] = ("x", "y", "z", "rx", "ry", "rz")
"""Names of the six rows of J: linear velocity along x, y, z, then angular velocity about them."""

SINGULAR_RTOL = 1e-4
"""Default: J is singular when its smallest singular value is below this fraction of its largest.

Λ's condition number grows as the square of J's: at 1e-4 it reaches ~1e8 (times the spread of M),
where Λ loses half of float64's digits and a task-space controller built on it is useless."""


@dataclass(frozen=True)
class OperationalSpace:
    """The operational-space model of one frame at one state.

    frame : str                        the body frame (link name)
    point : ndarray, shape (3,)        the task point in that frame (m; the origin by default)
    rows : tuple of str                task rows of Λ, μ, g_p (subset of TASK_ROWS)
    J : ndarray, shape (6, n)          geometric Jacobian, linear rows first, base-aligned axes
    Lambda : ndarray, shape (k, k)     task-space inertia (kg, kg·m, kg·m²)
    mu : ndarray, shape (k,)           centrifugal and Coriolis forces (N, N·m)
    g_p : ndarray, shape (k,)          gravity forces (N, N·m)
    singular_values : ndarray          of J's task rows, largest first
    damping : float                    λ used (0: exact inverse)
    position : ndarray, shape (3,)     the task point in the base frame (m)
    rotation : ndarray, shape (3, 3)   the frame's axes in the base frame
    """

    frame: str
    point: np.ndarray
    rows: tuple[str, ...]
    J: np.ndarray
    Lambda: np.ndarray
    mu: np.ndarray
    g_p: np.ndarray
    singular_values: np.ndarray
    damping: float
    position: np.ndarray
    rotation: np.ndarray

    def to_dict(self) -> dict[str, object]:
        """The contract: frame, J, Lambda, mu, g_p, plus rows, damping, J's singular values and the
        frame's placement (position of the task point, rotation of the frame's axes, base frame)."""
        return {
            "frame": self.frame,
            "point": self.point.tolist(),
            "rows": list(self.rows),
            "J": self.J.tolist(),
            "Lambda": self.Lambda.tolist(),
            "mu": self.mu.tolist(),
            "g_p": self.g_p.tolist(),
            "damping": self.damping,
            "singular_values": self.singular_values.tolist(),
            "position": self.position.tolist(),
            "rotation": self.rotation.tolist(),
        }


def named_frame(model: RobotModel, frame: str | None) -> FrameRef:
    """The frame a user named (a moving link, its joint, or a fixed frame of the robot file).

    Raises
    ------
    ConfigurationError
        No such frame (the message lists the choices).
    """
    try:
        return resolve_frame(model, frame)
    except KeyError:
        raise ConfigurationError(
            f"robot '{model.name}' has no frame {frame!r}",
            hint=f"Choose --frame from {', '.join(frame_names(model))}",
        ) from None


def _task_selection(rows: tuple[str, ...]) -> list[int]:
    """Indices in `TASK_ROWS` of the task rows (distinct, known names)."""
    unknown = [r for r in rows if r not in TASK_ROWS]
    if unknown or not rows or len(set(rows)) != len(rows):
        raise ConfigurationError(
            f"task rows {','.join(rows)} are not distinct names from {','.join(TASK_ROWS)}",
            hint="e.g. --task x,y,rz for a planar arm",
        )
    return [TASK_ROWS.index(r) for r in rows]


def _check_not_singular(
    model: RobotModel, name: str, rows: tuple[str, ...], sv: np.ndarray, damping: float, singular_rtol: float
) -> None:
    """Without damping, refuse a task J M⁻¹ Jᵀ that is singular (too many rows, or J at a singularity)."""
    n = model.n_dof
    if len(rows) > n and damping == 0:
        raise ConfigurationError(
            f"the task has {len(rows)} rows ({','.join(rows)}) but robot '{model.name}' has {n} joints: "
            "J M⁻¹ Jᵀ is singular everywhere",
            hint=f"Choose at most {n} rows with --task (e.g. --task {','.join(TASK_ROWS[:n])}) "
            "or pass --damping",
        )
    if damping == 0 and not sv[-1] > singular_rtol * sv[0]:
        raise ConfigurationError(
            f"frame {name!r} is at a singular configuration: J's smallest singular value is "
            f"{sv[-1]:.3g} (≤ {singular_rtol:g} × the largest, {sv[0]:.3g})",
            hint="Move away from the singularity, or pass --damping λ for a damped inverse",
        )


def _mass_factor(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """The Cholesky factor of B(q) + B_m (refused when it is not positive definite)."""
    inertia = mass_matrix(model, q, armature=True)[0]
    try:
        return np.linalg.cholesky(inertia)
    except np.linalg.LinAlgError:
        raise ConfigurationError(
            "the mass matrix B(q) + B_m is not positive definite at this configuration",
            hint="The model needs physically consistent parameters "
            "(a model.json with consistent standard parameters)",
        ) from None


def operational_space(
    model: RobotModel,
    q: np.ndarray,
    qd: np.ndarray,
    *,
    frame: str | None = None,
    point: tuple[float, ...] | None = None,
    rows: tuple[str, ...] = TASK_ROWS,
    damping: float = 0.0,
    singular_rtol: float = SINGULAR_RTOL,
) -> OperationalSpace:
    """Λ, μ and g_p of `frame` at (q, q̇) (module docstring); q and q̇ already checked.

    Raises
    ------
    ConfigurationError
        Unknown frame or task row; more task rows than joints; J singular (without damping);
        M not positive definite (an identified model without physically consistent parameters).
    """
    ref = named_frame(model, frame)
    select = _task_selection(rows)
    n = model.n_dof
    q = np.asarray(q, dtype=float).reshape(1, n)
    qd = np.asarray(qd, dtype=float).reshape(1, n)
    if point is not None and (len(point) != 3 or not np.all(np.isfinite(point))):
        raise ConfigurationError(f"--point needs 3 finite numbers (x, y, z in the frame, m), got {point}")
    kin = frame_kinematics(
        model,
        q,
        qd,
        ref.body,
        None if point is None else np.asarray(point, dtype=float),
        transform=ref.transform,
    )
    jac = kin.jacobian[0]
    j_task = jac[select]
    sv = np.linalg.svd(j_task, compute_uv=False)
    name = ref.name
    _check_not_singular(model, name, rows, sv, damping, singular_rtol)
    chol = _mass_factor(model, q)
    c = coriolis_vector(model, q, qd)[0]
    g = gravity_vector(model, q)[0]
    # M⁻¹ [Jᵀ, c, g] from the Cholesky factor
    rhs = np.column_stack([j_task.T, c, g])
    sol = np.linalg.solve(chol.T, np.linalg.solve(chol, rhs))
    m_inv_jt, m_inv_c, m_inv_g = sol[:, : len(rows)], sol[:, -2], sol[:, -1]
    operational_inv = j_task @ m_inv_jt
    operational_inv = 0.5 * (operational_inv + operational_inv.T) + damping**2 * np.eye(len(rows))
    lam = np.linalg.inv(operational_inv)
    lam = 0.5 * (lam + lam.T)
    mu = lam @ (j_task @ m_inv_c - kin.jdot_qd[0][select])
    g_p = lam @ (j_task @ m_inv_g)
    return OperationalSpace(
        frame=name,
        point=np.zeros(3) if point is None else np.asarray(point, dtype=float),
        rows=tuple(rows),
        J=jac,
        Lambda=lam,
        mu=mu,
        g_p=g_p,
        singular_values=sv,
        damping=float(damping),
        position=kin.position[0],
        rotation=kin.rotation[0],
    )
