"""Payload identification with the arm's identified model fixed.

A payload rigidly attached to the last link changes only that body's 10 standard parameters
(Khalil & Dombre, "Modeling, identification and control of robots", §12.7; Siciliano et al.,
"Robotics: Modelling, Planning and Control", §7.2.2): with the arm's model τ_arm = Ȳ·β fixed,

    τ − τ_arm(q, q̇, q̈) = Y_L(q, q̇, q̈)·π_P,

Y_L being the regressor columns of the last body (in its own frame, the *flange frame* here:
the frame of the last moving joint's child link, as in the robot file). π_P (mass, first
moments m·c, inertia about the frame origin) is estimated by per-joint weighted least squares
(Gautier's weights from the OLS residuals), with the covariance scaled by the residuals'
integrated autocorrelation time (filtered torques are not white). With ``mass_com_only`` the
payload is a point mass, π_P = (m, m·c, m(|c|²1 − c cᵀ)), fitted by nonlinear least squares in
(m, c): fewer directions for the log to excite.

The log is streamed: per joint only the triangular factor of ``[Y_L,i  Δτ_i]`` is kept (as in
`dynid.pipeline.estimation.stack`), plus the first `BUFFER` samples for the autocorrelation.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg
from dynid.pipeline.dynamics.regressor import regressor_chunks
from dynid.pipeline.errors import PayloadError, RankDeficientError, SignalError
from dynid.pipeline.estimation.estimate import correlation_time
from dynid.pipeline.estimation.model_file import ModelFile
from dynid.pipeline.estimation.stack import MIN_MOTION
from dynid.pipeline.model.robot import INERTIAL_NAMES, RobotModel, inertia_matrix, transform_inertial

PAYLOAD_FORMAT = "dynid-payload"
PAYLOAD_VERSION = 1

BUFFER = 4096
"""Samples kept to measure the residuals' autocorrelation time."""

RANK_RTOL = 1e-5
"""A payload direction whose relative singular value (column-scaled) is below this is unexcited."""

_WRIST = 3
"""The joints nearest the payload whose motion decides its inertia (a spherical wrist has 3)."""


@dataclass(frozen=True)
class PayloadEstimate:
    """A payload's inertial parameters in the flange frame, with σ.

    joint, link : the last moving joint and its child link (the flange frame)
    mode : "full" (10 parameters) or "mass-com" (a point mass)
    mass, mass_std : kg
    com, com_std : (3,), m, in the flange frame
    inertia_com, inertia_com_std : (3, 3) kg·m² about the COM (None in mass-com mode)
    standard : (10,) m, m·c, inertia about the flange origin; covariance (10, 10) of it
    singular_values : relative singular values of the column-scaled weighted regressor
    per_joint_rms : (n,) N·m residual RMS; correlation_time : samples; n_samples
    """

    joint: str
    link: str
    mode: str
    mass: float
    mass_std: float
    com: np.ndarray
    com_std: np.ndarray
    inertia_com: np.ndarray | None
    inertia_com_std: np.ndarray | None
    standard: np.ndarray
    covariance: np.ndarray
    singular_values: np.ndarray
    per_joint_rms: np.ndarray
    correlation_time: float
    n_samples: int

    def _inertia_com_dict(self) -> dict[str, Any] | None:
        if self.inertia_com is None:
            return None
        assert self.inertia_com_std is not None  # set together with inertia_com
        return {"value": self.inertia_com.tolist(), "std": self.inertia_com_std.tolist()}

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": PAYLOAD_FORMAT,
            "version": PAYLOAD_VERSION,
            "frame": {"joint": self.joint, "link": self.link},
            "mode": self.mode,
            "mass": {"value": self.mass, "std": self.mass_std},
            "com": {"value": self.com.tolist(), "std": self.com_std.tolist()},
            "inertia_com": self._inertia_com_dict(),
            "standard": {
                "names": list(INERTIAL_NAMES),
                "values": self.standard.tolist(),
                "covariance": self.covariance.tolist(),
            },
            "metrics": {
                "relative_singular_values": self.singular_values.tolist(),
                "cond": float(1.0 / self.singular_values[-1]) if self.singular_values[-1] > 0 else None,
                "per_joint_rms": self.per_joint_rms.tolist(),
                "correlation_time": self.correlation_time,
                "n_samples": self.n_samples,
            },
        }


def point_mass(x: np.ndarray) -> np.ndarray:
    """Standard parameters (10,) of a point mass x = (m, cx, cy, cz)."""
    m, c = float(x[0]), np.asarray(x[1:4], dtype=float)
    i = m * (c @ c * np.eye(3) - np.outer(c, c))
    return np.array([m, *(m * c), i[0, 0], i[0, 1], i[0, 2], i[1, 1], i[1, 2], i[2, 2]])


def _physical(pi: np.ndarray) -> np.ndarray:
    """(m, cx, cy, cz, Ixx_c, Ixy_c, Ixz_c, Iyy_c, Iyz_c, Izz_c) of standard parameters about the origin."""
    m = pi[0]
    c = pi[1:4] / m
    ic = inertia_matrix(pi) - m * (c @ c * np.eye(3) - np.outer(c, c))
    return np.array([m, *c, ic[0, 0], ic[0, 1], ic[0, 2], ic[1, 1], ic[1, 2], ic[2, 2]])


def _numeric_jacobian(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    cols = []
    for k in range(x.size):
        h = 1e-6 * max(abs(x[k]), 1e-3)
        e = np.zeros_like(x)
        e[k] = h
        cols.append((f(x + e) - f(x - e)) / (2 * h))
    return np.stack(cols, axis=-1)


class PayloadAccumulator:
    """Per-joint triangular factors of [Y_L Δτ] over a streamed log (see the module docstring)."""

    def __init__(self, model: RobotModel, arm: ModelFile) -> None:
        self.model = model
        self.arm = arm
        n = model.n_dof
        self.r = np.zeros((n, 11, 11))
        self.rows = 0
        self.buffer_a: list[np.ndarray] = []
        self.buffer_e: list[np.ndarray] = []
        self.buffered = 0
        self.q_min = np.full(n, np.inf)
        self.q_max = np.full(n, -np.inf)

    def add(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, tau: np.ndarray) -> None:
        """Add samples (m, n) of positions, velocities, accelerations and torques."""
        n = self.model.n_dof
        last = slice(10 * (n - 1), 10 * n)
        cols = self.arm.standard_columns
        self.q_min = np.minimum(self.q_min, q.min(axis=0))
        self.q_max = np.maximum(self.q_max, q.max(axis=0))
        for sl, y in regressor_chunks(self.model, q, qd, qdd, self.arm.options):
            m = sl.stop - sl.start
            y3 = y.reshape(m, n, -1)
            delta = tau[sl] - y3[:, :, cols] @ self.arm.values
            a = y3[:, :, last]
            for j in range(n):
                block = np.vstack([self.r[j], np.column_stack([a[:, j], delta[:, j]])])
                self.r[j] = np.triu(scipy.linalg.qr(block, mode="r", check_finite=False)[0][:11])
            if self.buffered < BUFFER:
                take = min(m, BUFFER - self.buffered)
                self.buffer_a.append(a[:take])
                self.buffer_e.append(delta[:take])
                self.buffered += take
            self.rows += m


def _weighted(r: np.ndarray, weights: np.ndarray) -> np.ndarray:
    stacked = (r * weights[:, None, None]).reshape(-1, 11)
    return np.triu(scipy.linalg.qr(stacked, mode="r", check_finite=False)[0][:11])


def _idle_wrist(model: RobotModel, acc: PayloadAccumulator) -> list[str]:
    """The joints nearest the payload (a wrist) that never move in the log."""
    return [
        model.joint_names[j]
        for j in range(max(0, model.n_dof - _WRIST), model.n_dof)
        if not acc.q_max[j] - acc.q_min[j] > MIN_MOTION
    ]


def _check_excitation(
    model: RobotModel, acc: PayloadAccumulator, rw: np.ndarray, cols: list[int], mass_com_only: bool
) -> None:
    """Raise naming what the log does not excite.

    The payload directions must be independent (column-scaled singular values above
    `RANK_RTOL`), and for its inertia the wrist must move: with the last joints still, the
    payload only turns with the arm's first joints, which leaves its inertia to a few
    combinations at best (Khalil & Dombre, §12.7).
    """
    a = rw[:, cols]
    norms = np.linalg.norm(a, axis=0)
    idle = _idle_wrist(model, acc)
    unexcited = [INERTIAL_NAMES[c] for c, v in zip(cols, norms, strict=True) if not v > 0]
    if not unexcited:
        _, s, vt = np.linalg.svd(a / norms, full_matrices=False)
        weak = s / s[0] < RANK_RTOL
        share = np.sum(vt[weak] ** 2, axis=0)
        unexcited = [INERTIAL_NAMES[c] for c, v in zip(cols, share, strict=True) if v > 0.1]
    if not unexcited and (mass_com_only or not idle):
        return
    if not unexcited:
        unexcited = [INERTIAL_NAMES[c] for c in cols if c >= 4]
    why = f" ({', '.join(idle)} never move{'s' if len(idle) == 1 else ''})" if idle else ""
    raise RankDeficientError(
        f"the log does not excite the payload's {', '.join(unexcited)}{why}",
        hint="Record a motion that moves the last joints (e.g. a `dynid trajectory`), or identify "
        "mass and COM only with --mass-com-only",
    )


def _solve(rw: np.ndarray, mass_com_only: bool) -> np.ndarray:
    """π (10,) of the payload from the weighted factor rw (a point mass with `mass_com_only`)."""
    # ‖R[π; −1]‖ = ‖R[:, :10]·π − R[:, 10]‖ over the weighted rows of all joints.
    a, target = rw[:, :10], rw[:, 10]
    if not mass_com_only:
        return np.linalg.lstsq(a, target, rcond=None)[0]
    lin = np.linalg.lstsq(a[:, :4], target, rcond=None)[0]
    x0 = np.array([lin[0], *(lin[1:4] / lin[0])]) if lin[0] > 0 else np.array([1.0, 0.0, 0.0, 0.0])
    from scipy.optimize import least_squares  # ~0.5 s import: only when solving

    def residual(x: np.ndarray) -> np.ndarray:
        return a @ point_mass(x) - target

    sol = least_squares(residual, x0, xtol=1e-14, ftol=1e-14)
    return point_mass(sol.x)


def _covariances(
    a: np.ndarray, pi: np.ndarray, scale: float, mass_com_only: bool
) -> tuple[np.ndarray, np.ndarray]:
    """(covariance of π, covariance of `_physical`'s parameters (of m, c for a point mass))."""
    if mass_com_only:
        xm = np.array([pi[0], *(pi[1:4] / pi[0])])
        jac = a @ _numeric_jacobian(point_mass, xm)
        cov_x = np.linalg.inv(jac.T @ jac) * scale
        jp = _numeric_jacobian(point_mass, xm)
        return jp @ cov_x @ jp.T, cov_x
    cov = np.linalg.inv(a.T @ a) * scale
    jp = _numeric_jacobian(_physical, pi)
    return cov, jp @ cov @ jp.T


def _symmetric(v: np.ndarray) -> np.ndarray:
    """The 3×3 symmetric matrix of (xx, xy, xz, yy, yz, zz)."""
    return np.array([[v[0], v[1], v[2]], [v[1], v[3], v[4]], [v[2], v[4], v[5]]])


def estimate_payload(
    model: RobotModel, acc: PayloadAccumulator, *, mass_com_only: bool = False
) -> PayloadEstimate:
    """Solve for the payload from an accumulator (see the module docstring)."""
    n = model.n_dof
    if acc.rows < 20:
        raise SignalError(f"the payload log has only {acc.rows} samples")
    cols = [0, 1, 2, 3] if mass_com_only else list(range(10))
    ones = np.ones(n)
    active = np.array([np.linalg.norm(acc.r[j, :10, :10]) > 0 for j in range(n)])
    rw = _weighted(acc.r, ones)
    _check_excitation(model, acc, rw[:10], cols, mass_com_only)
    pi = _solve(rw, mass_com_only)
    x = np.append(pi, -1.0)
    dof = max(acc.rows - len(cols) / max(active.sum(), 1), 1.0)
    sigma = np.array([np.linalg.norm(acc.r[j] @ x) for j in range(n)]) / np.sqrt(dof)
    # Joints that do not carry the last body have no payload rows: leave them out.
    weights = np.where(active & (sigma > 0), 1.0 / np.where(sigma > 0, sigma, 1.0), 0.0)
    rw = _weighted(acc.r, weights)
    pi = _solve(rw, mass_com_only)
    x = np.append(pi, -1.0)
    per_joint = np.array([np.linalg.norm(acc.r[j] @ x) for j in range(n)]) / np.sqrt(acc.rows)
    a_buf = np.concatenate(acc.buffer_a)
    e_buf = np.concatenate(acc.buffer_e) - a_buf @ pi
    taus = [correlation_time(e_buf[None, :, j], min(BUFFER // 2, 256)) for j in range(n) if active[j]]
    tau_c = float(max(taus)) if taus else 1.0
    residual = rw @ x
    chi2 = float(residual @ residual) / max(acc.rows * active.sum() - len(cols), 1)
    scale = tau_c * max(chi2, 1e-300)
    a = rw[:, :10]
    cov, phys_cov = _covariances(a, pi, scale, mass_com_only)
    s = np.linalg.svd(a[:, cols] / np.linalg.norm(a[:, cols], axis=0), compute_uv=False)
    phys = _physical(pi)
    std = np.sqrt(np.maximum(np.diag(phys_cov), 0.0))
    joint = model.joints[-1]
    inertia_com = None if mass_com_only else _symmetric(phys[4:])
    inertia_std = None if mass_com_only else _symmetric(std[4:])
    return PayloadEstimate(
        joint=joint.name,
        link=joint.child_link,
        mode="mass-com" if mass_com_only else "full",
        mass=float(phys[0]),
        mass_std=float(std[0]),
        com=phys[1:4],
        com_std=std[1:4],
        inertia_com=inertia_com,
        inertia_com_std=inertia_std,
        standard=pi,
        covariance=cov,
        singular_values=s / s[0],
        per_joint_rms=per_joint,
        correlation_time=tau_c,
        n_samples=acc.rows,
    )


def payload_in_frame(estimate: PayloadEstimate, name: str, transform: np.ndarray) -> dict[str, Any]:
    """The payload of `estimate` in a frame fixed to the flange (tool0, TCP, a sensor frame).

    `transform` (4, 4) is that frame's pose in the flange frame. Returns {name, transform, com,
    inertia_com (None for a point mass), standard {values, covariance}}: the same quantities as
    the estimate's, COM in the frame, inertia about the COM in its axes, the standard parameters
    about its origin with their covariance carried through the (linear) change of frame.
    """
    pose = np.asarray(transform, dtype=float).reshape(4, 4)
    inverse = np.eye(4)
    inverse[:3, :3] = pose[:3, :3].T
    inverse[:3, 3] = -pose[:3, :3].T @ pose[:3, 3]
    # π ↦ π in the frame is linear: its matrix, column by column.
    change = np.column_stack([transform_inertial(e, inverse) for e in np.eye(10)])
    pi = change @ estimate.standard
    cov = change @ estimate.covariance @ change.T
    phys = _physical(pi)
    jac = _numeric_jacobian(_physical, pi)
    std = np.sqrt(np.maximum(np.diag(jac @ cov @ jac.T), 0.0))
    inertia = None
    if estimate.inertia_com is not None:
        inertia = {"value": _symmetric(phys[4:]).tolist(), "std": _symmetric(std[4:]).tolist()}
    return {
        "name": name,
        "transform": pose.tolist(),
        "com": {"value": phys[1:4].tolist(), "std": std[1:4].tolist()},
        "inertia_com": inertia,
        "standard": {"names": list(INERTIAL_NAMES), "values": pi.tolist(), "covariance": cov.tolist()},
    }


def read_payload(path: str | Path, model: RobotModel) -> np.ndarray:
    """The standard parameters (10,) in the flange frame of a payload.json for `model`.

    Raises
    ------
    PayloadError
        Not a dynid payload file, or identified on another robot's last joint.
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(doc, dict) or doc.get("format") != PAYLOAD_FORMAT:
            raise ValueError("not a dynid payload file")
        values = np.array(doc["standard"]["values"], dtype=float).reshape(10)
        joint = str(doc["frame"]["joint"])
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError) as exc:
        raise PayloadError(
            f"cannot be read as a payload ({type(exc).__name__}: {exc})",
            path=path,
            hint="Create it with `dynid payload`",
        ) from None
    if joint != model.joint_names[-1]:
        raise PayloadError(
            f"is in the frame of joint {joint!r}, not the last joint {model.joint_names[-1]!r} of the robot",
            path=path,
        )
    if not np.all(np.isfinite(values)):
        raise PayloadError("has non-finite parameters", path=path)
    return values
