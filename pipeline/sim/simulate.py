"""Simulate an identification experiment: a trajectory executed under PD control, measured by sensors.

The execution and measurement steps of an identification experiment (Siciliano et al.,
"Robotics: Modelling, Planning and Control", 2009, Sec. 7.4): the simulation runs the **true**
robot (the robot file's parameters, optionally overridden by a parameter file and/or randomly
perturbed), controlled by a PD loop tuned on the **nominal** robot (the robot file as given),
and records what the sensors would (see `dynid.pipeline.sim.sensors`).

Model and numerics
------------------
- Plant: (B + B_m) q̈ + c + g + F_v q̇ + F_c tanh(q̇/ε) + F_o = u, solved with the full
  (B + B_m) (`dynid.pipeline.sim.plant`). **Near zero velocity** the Coulomb term is the smooth
  tanh(q̇/ε), ε = `coulomb_eps` (default 0.01 rad/s ≈ 0.6°/s): within |q̇| ≲ 2ε it acts
  as a steep viscous term of slope F_c/ε, elsewhere it equals F_c sgn(q̇) to within
  2e^(−2|q̇|/ε) (below 0.1 % for |q̇| > 3.5ε). A stick–slip (Karnopp) model would need event
  detection and a variable structure that a fixed-step batched integrator cannot carry,
  while tanh keeps the right-hand side Lipschitz, so the fixed-step method converges at
  its order; the price is a slow creep instead of true sticking when |u| < F_c, which an
  exciting trajectory (always moving) rarely meets. ε is recorded in the log metadata and
  the truth file so `regressor --coulomb tanh:ε` can use the identical model.
- Integrator: classical 4th-order Runge–Kutta with a fixed step h, an integer fraction of
  each control period, the command held constant over the period (zero-order hold; with
  jitter, periods differ and so do their sub-steps). RK4 rather than a symplectic scheme
  because the system is not Hamiltonian (the PD and friction dissipate, the commands inject
  energy): what matters is a small local error on a dissipative, velocity-dependent field,
  and RK4's is O(h⁵) per step, with a stability interval of 2.78/h on the real axis that
  bounds the friction slope F_c/ε (checked before the run). By default h is the largest
  fraction of the control period with h·λ ≤ 0.25 for the plant's fastest open-loop mode λ
  (friction slope, gravity stiffness at the start pose): one step per period for the shipped
  arms at 1 kHz, where the PD modes are slow too (ωh = 0.063 at 10 Hz); on the Panda, 60 s at
  1 kHz with one RK4 step per period differ from four steps per period by 2e-11 rad. Without
  friction and control its energy error follows the bound derived in
  tests/test_simulate_physics.py.
- Batched closed loop (why it is fast): stepping a single state through numpy would cost
  tens of µs per call, too slow for 10⁵–10⁶ steps. Instead the loop is solved window by
  window (up to 2048 control periods) as a fixed-point problem in the states at the control
  instants: with a guess of every state in the window, the exact RK4 flow over each period
  is evaluated for all periods at once (batched dynamics), and a Newton correction sweeps
  through the window with each period's linearized flow, a 2n×2n matrix built from forward
  differences of the dynamics (every 8th period, held between; the fast-varying friction
  slope exactly per period) and the PD gains, a cheap recursion of small matrix–vector
  products. Starting from the desired trajectory, the guess converges to the sequential
  simulation's states within `tolerance` (1e-9 rad by default) in 2–5 passes (3 on
  average for the shipped arms); a window that converges slowly is halved, and a window of
  one period is exact after one pass, so the result never depends on the guess. Saturated
  commands are handled exactly in the sweep. Tests compare the result with a naive
  step-by-step simulation built on `dynamics` (to 1e-9 rad).
"""

from __future__ import annotations

from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from dynid.pipeline.common.parallel import map_threads, worker_count
from dynid.pipeline.common.progress import track
from dynid.pipeline.dynamics.regressor import (
    RegressorOptions,
    all_parameters,
    column_names,
    model_with_parameters,
    parameter_vector,
)
from dynid.pipeline.errors import ParameterFileError, SimulationError
from dynid.pipeline.estimation.base_params import BaseParameters, find_base_parameters
from dynid.pipeline.logs.log import EffortKind, Log
from dynid.pipeline.logs.records import LogRecord
from dynid.pipeline.model.robot import Drive, RobotModel
from dynid.pipeline.sim import kernel as sim_kernel
from dynid.pipeline.sim import sensors as sens
from dynid.pipeline.sim.controller import (
    Feedforward,
    GainSchedule,
    GainStructure,
    feedforward_torque,
    gain_schedule,
    pd_command,
    saturate,
)
from dynid.pipeline.sim.plant import Plant, cholesky, cholesky_solve

LOG_EPOCH_NS = 1_700_000_000 * 1_000_000_000
"""Time stamp of a simulated log's first sample (2023-11-14 22:13:20 UTC): fixed, so runs are
byte-identical, and non-zero, as a real recorder's wall clock is (ROS tools treat a zero
header.stamp as "not set")."""


_STIFFNESS_LIMIT = 2.5
_ACCURACY_TARGET = 0.25
_JACOBIAN_STRIDE = 8


@dataclass(frozen=True, kw_only=True)
class SimulationConfig:
    """Settings of a simulated experiment (all keyword-only).

    Attributes
    ----------
    control_rate_hz : float
        Rate of the PD loop (and of the log).
    sim_rate_hz : float, optional
        RK4 step rate, an integer multiple of the control rate. Default: the smallest multiple
        whose step h keeps h·λ ≤ 0.25 for the plant's fastest mode λ (friction slope F_c/ε and
        gravity stiffness, at the start pose), so RK4's local error is below λ⁵h⁵/120 ≈ 1e-5
        relative on that mode and far smaller on the rest.
    feedforward : Feedforward
    bandwidth_hz, damping_ratio : float
        Gains K_p = ω² B₀, K_D = 2ζω B₀ (see `dynid.pipeline.sim.controller`).
    gain_structure : GainStructure
        Nominal inertia along the desired trajectory, at the start pose, or its diagonal.
    kp, kd : tuple of float, optional
        Explicit diagonal gains (one value or one per joint), overriding the bandwidth rule.
    coulomb_eps : float
        ε of the Coulomb term F_c tanh(q̇/ε), rad/s.
    truth_parameters : tuple of (name, value)
        Named parameters (as in `regressor.column_names`) replacing the robot file's.
    perturb_pct : float
        Scale each body's mass, center-of-mass coordinates and principal central second moments,
        and each drive parameter, by independent uniform factors in [1 − p, 1 + p], p = pct/100
        (physically consistent; see `perturbed_model`).
    sensors : SensorConfig
    tolerance : float
        Convergence tolerance of the batched closed loop on positions (rad or m); velocities
        use tolerance × control rate.
    window : int
        Largest number of control periods solved together (numpy engine).
    engine : str
        "compiled": the step-by-step kernel of `dynid.pipeline.sim.kernel` (needs numba);
        "numpy": the batched fixed-point iteration below; "auto": compiled when numba is
        installed. Both integrate the same model with the same RK4 and agree to `tolerance`.
    """

    control_rate_hz: float = 1000.0
    sim_rate_hz: float | None = None
    feedforward: Feedforward = Feedforward.GRAVITY
    bandwidth_hz: float = 10.0
    damping_ratio: float = 1.0
    gain_structure: GainStructure = GainStructure.SCHEDULED
    kp: tuple[float, ...] | None = None
    kd: tuple[float, ...] | None = None
    coulomb_eps: float = 0.01
    truth_parameters: tuple[tuple[str, float], ...] = ()
    perturb_pct: float = 0.0
    sensors: sens.SensorConfig = field(default_factory=sens.SensorConfig)
    tolerance: float = 1e-9
    window: int = 2048
    engine: str = "auto"

    @property
    def substeps(self) -> int | None:
        """RK4 steps per control period (None: chosen from the plant's stiffness)."""
        if self.sim_rate_hz is None:
            return None
        ratio = self.sim_rate_hz / self.control_rate_hz
        k = round(ratio)
        if k < 1 or abs(ratio - k) > 1e-9 * max(1.0, ratio):
            raise SimulationError(
                f"--sim-rate {self.sim_rate_hz:g} Hz is not an integer multiple of --control-rate "
                f"{self.control_rate_hz:g} Hz",
                hint="Use e.g. --sim-rate equal to 1, 2 or 4 times the control rate",
            )
        return k

    def validate(self) -> None:
        """Raise SimulationError for settings that cannot be simulated."""
        if not (np.isfinite(self.control_rate_hz) and self.control_rate_hz > 0):
            raise SimulationError(f"the control rate must be positive, got {self.control_rate_hz} Hz")
        _ = self.substeps
        if not (np.isfinite(self.coulomb_eps) and self.coulomb_eps > 0):
            raise SimulationError(f"--coulomb-eps must be positive, got {self.coulomb_eps}")
        if not 0 <= self.perturb_pct < 100:
            raise SimulationError(f"--perturb must be in [0, 100) %, got {self.perturb_pct}")
        if not (self.tolerance > 0 and self.window >= 1):
            raise SimulationError("tolerance must be positive and window at least 1")
        for label, gains in (("--kp", self.kp), ("--kd", self.kd)):
            if gains is not None and any(not (np.isfinite(g) and g >= 0) for g in gains):
                raise SimulationError(f"{label} gains must be finite and non-negative, got {gains}")


@dataclass(frozen=True)
class SimulatedStates:
    """The true closed-loop motion at the control instants (before any sensor).

    t_ns : (K+1,) int64; q, qd : (K+1, n) true positions and velocities;
    command : (K+1, n) applied (saturated) torque held from each instant to the next;
    q_des, qd_des : (K+1, n) the desired trajectory at the same instants.
    """

    t_ns: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    command: np.ndarray
    q_des: np.ndarray
    qd_des: np.ndarray


@dataclass(frozen=True)
class SimulationSummary:
    """Figures of one simulation (all JSON-ready through `to_dict`).

    tracking_rms, tracking_max : per joint, |q_d − q| at the control instants (rad or m)
    kp, kd : gain matrices at the first control instant (they change when scheduled)
    saturated_fraction : per joint, fraction of control periods whose command was clipped
    torque_rms : per joint RMS of the applied torque; noise_std : per joint effort noise std (N·m)
    """

    joint_names: tuple[str, ...]
    duration_s: float
    n_control_steps: int
    n_samples: int
    n_dropped: int
    control_rate_hz: float
    sim_rate_hz: float
    substeps: int
    feedforward: str
    gain_structure: str
    kp: tuple[tuple[float, ...], ...]
    kd: tuple[tuple[float, ...], ...]
    coulomb_eps: float
    tracking_rms: tuple[float, ...]
    tracking_max: tuple[float, ...]
    saturated_fraction: tuple[float, ...]
    torque_rms: tuple[float, ...]
    noise_std: tuple[float, ...]
    encoder_resolution: tuple[float, ...]
    effort_kind: str
    flow_evaluations: int
    windows: int
    perturb_pct: float
    warnings: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """Plain dict for --json output and log metadata."""
        per_joint = [
            {
                "joint": name,
                "tracking_rms": self.tracking_rms[i],
                "tracking_max": self.tracking_max[i],
                "saturated_fraction": self.saturated_fraction[i],
                "torque_rms": self.torque_rms[i],
                "noise_std": self.noise_std[i],
                "encoder_resolution": self.encoder_resolution[i],
            }
            for i, name in enumerate(self.joint_names)
        ]
        return {
            "duration_s": self.duration_s,
            "n_control_steps": self.n_control_steps,
            "n_samples": self.n_samples,
            "n_dropped": self.n_dropped,
            "control_rate_hz": self.control_rate_hz,
            "sim_rate_hz": self.sim_rate_hz,
            "substeps": self.substeps,
            "feedforward": self.feedforward,
            "gain_structure": self.gain_structure,
            "coulomb_eps": self.coulomb_eps,
            "effort_kind": self.effort_kind,
            "tracking_rms_max": max(self.tracking_rms) if self.tracking_rms else 0.0,
            "tracking_max_max": max(self.tracking_max) if self.tracking_max else 0.0,
            "flow_evaluations": self.flow_evaluations,
            "windows": self.windows,
            "perturb_pct": self.perturb_pct,
            "kp": [list(row) for row in self.kp],
            "kd": [list(row) for row in self.kd],
            "per_joint": per_joint,
            "warnings": list(self.warnings),
        }


@dataclass(frozen=True)
class SimulationResult:
    """What `simulate` returns.

    log : the sensor log (what a recorder would have written)
    truth : the robot model that was simulated
    states : the true motion at the control instants
    summary : figures of the run
    """

    log: Log
    truth: RobotModel
    states: SimulatedStates
    summary: SimulationSummary


# --------------------------------------------------------------------------- truth
def perturbed_model(model: RobotModel, pct: float, rng: np.random.Generator) -> RobotModel:
    """A physically consistent random perturbation of every parameter by a factor in [1 − p, 1 + p].

    Per body: the mass, each center-of-mass coordinate and each principal central second
    moment Σ = ½ tr(I_c)·1 − I_c (the density's second moment, which must stay positive
    semi-definite for a physical body) are scaled independently; the inertia about the
    body origin is rebuilt from them. Drive parameters (armature, friction) are scaled
    too. Massless bodies keep their zero parameters.
    """
    p = pct / 100.0
    n = model.n_dof
    inertials = np.array(model.inertials, dtype=float)
    for j in range(inertials.shape[0]):
        pi = inertials[j]
        m = pi[0]
        factors = 1.0 + p * rng.uniform(-1.0, 1.0, size=7)
        if m <= 0:
            continue
        c = pi[1:4] / m
        i_o = np.array([[pi[4], pi[5], pi[6]], [pi[5], pi[7], pi[8]], [pi[6], pi[8], pi[9]]])
        i_c = i_o - m * (c @ c * np.eye(3) - np.outer(c, c))
        sigma = 0.5 * np.trace(i_c) * np.eye(3) - i_c
        values, vectors = np.linalg.eigh(0.5 * (sigma + sigma.T))
        sigma_new = (vectors * (np.clip(values, 0.0, None) * factors[4:7])) @ vectors.T
        m_new = m * factors[0]
        c_new = c * factors[1:4]
        i_c_new = np.trace(sigma_new) * np.eye(3) - sigma_new
        i_o_new = i_c_new + m_new * (c_new @ c_new * np.eye(3) - np.outer(c_new, c_new))
        inertials[j] = [
            m_new,
            *(m_new * c_new),
            i_o_new[0, 0],
            i_o_new[0, 1],
            i_o_new[0, 2],
            i_o_new[1, 1],
            i_o_new[1, 2],
            i_o_new[2, 2],
        ]
    drives = model.drive_array() * (1.0 + p * rng.uniform(-1.0, 1.0, size=(n, 4)))
    return model.with_inertials(inertials).with_drives(tuple(Drive(*row) for row in drives))


def true_model(
    nominal: RobotModel,
    overrides: tuple[tuple[str, float], ...],
    perturb_pct: float,
    rng: np.random.Generator,
) -> RobotModel:
    """The simulated robot: `nominal` with named `overrides`, then perturbed by ±`perturb_pct` %."""
    model = nominal
    if overrides:
        names = tuple(name for name, _ in overrides)
        model = model_with_parameters(model, names, np.array([v for _, v in overrides], dtype=float))
    if perturb_pct > 0:
        model = perturbed_model(model, perturb_pct, rng)
    masses = np.asarray(model.inertials)[:, 0]
    drives = model.drive_array()
    bad = [f"{model.body_names[j]}.m" for j in np.flatnonzero(masses < 0)]
    rows, cols = np.nonzero(drives[:, :3] < 0)
    bad += [f"{model.joint_names[r]}.{('Ia', 'Fv', 'Fc')[c]}" for r, c in zip(rows, cols, strict=True)]
    if bad:
        raise ParameterFileError(
            f"the true parameters {', '.join(bad)} are negative",
            hint="Masses, rotor inertias and friction coefficients must be ≥ 0",
        )
    return model


# --------------------------------------------------------------------------- trajectory
_QUINTIC = np.array(
    [
        [1, 0, 0, -10, 15, -6],
        [0, 1, 0, -6, 8, -3],
        [0, 0, 0.5, -1.5, 1.5, -0.5],
        [0, 0, 0, 10, -15, 6],
        [0, 0, 0, -4, 7, -3],
        [0, 0, 0, 0.5, -1, 0.5],
    ],
    dtype=float,
)
_CUBIC = np.array([[1, 0, -3, 2], [0, 1, -2, 1], [0, 0, 3, -2], [0, 0, -1, 1]], dtype=float)


def desired_at(trajectory: Log, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Desired q, q̇ (and q̈) at times `t_s` (seconds from the trajectory's start), shape (M, n).

    Piecewise Hermite interpolation of the trajectory's samples: quintic through (q, q̇, q̈)
    when the file has accelerations (C², exact for the trajectory's own knots), cubic
    through (q, q̇) otherwise.
    """
    assert trajectory.velocity is not None
    return desired_from_knots(
        trajectory.t, trajectory.position, trajectory.velocity, trajectory.acceleration, t_s
    )


def desired_from_knots(
    knots: np.ndarray, q: np.ndarray, v: np.ndarray, a: np.ndarray | None, t_s: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """`desired_at` from the trajectory's knot times (s, from its first sample) and samples.

    Each result row uses only the two knots around its time, so consecutive knots covering
    `t_s` (with the first and last knot of the trajectory when `t_s` reaches them) give the
    bits of the whole trajectory.
    """
    k = np.clip(np.searchsorted(knots, t_s, side="right") - 1, 0, knots.size - 2)
    dt = (knots[k + 1] - knots[k])[:, None]
    s = np.clip((t_s - knots[k])[:, None] / dt, 0.0, 1.0)
    nodes: tuple[np.ndarray, ...]
    if a is not None:
        basis, deg = _QUINTIC, 5
        nodes = (q[k], v[k] * dt, a[k] * dt**2, q[k + 1], v[k + 1] * dt, a[k + 1] * dt**2)
    else:
        basis, deg = _CUBIC, 3
        nodes = (q[k], v[k] * dt, q[k + 1], v[k + 1] * dt)
    powers = np.arange(deg + 1)
    sp = s ** powers[None, :]  # (M, deg+1) via broadcasting of s (M, 1)
    dsp = np.zeros_like(sp)
    dsp[:, 1:] = powers[1:] * s ** (powers[1:] - 1)
    ddsp = np.zeros_like(sp)
    ddsp[:, 2:] = powers[2:] * (powers[2:] - 1) * s ** (powers[2:] - 2)
    out = []
    for pw, scale in ((sp, 1.0), (dsp, 1.0 / dt), (ddsp, 1.0 / dt**2)):
        weights = pw @ basis.T  # (M, number of nodes)
        # `sum` starts from the int 0, so its type says int too; with nodes it is an array.
        out.append(np.asarray(sum(weights[:, i, None] * node for i, node in enumerate(nodes))) * scale)
    return out[0], out[1], (out[2] if a is not None else None)


# --------------------------------------------------------------------------- closed loop
@dataclass(frozen=True)
class _Loop:
    """Everything the batched closed loop needs, component-first."""

    plant: Plant
    schedule: GainSchedule
    limit: np.ndarray  # (n,)
    substeps: int
    tol_q: float
    tol_v: float

    @property
    def coulomb(self) -> bool:
        """True when some joint has Coulomb friction (its slope changes fast near q̇ = 0)."""
        return bool(np.any(self.plant.coulomb > 0))


def _columns(gain: np.ndarray, sl: slice) -> np.ndarray:
    """Gain matrices (n, n, W) for the instants `sl` of a window; a constant (n, n, 1) stays as is."""
    return gain if gain.shape[2] == 1 else gain[:, :, sl]


def _feedback_rows(kp: np.ndarray, kd: np.ndarray, width: int) -> np.ndarray:
    """[K_p, K_D] per instant, sample-major (width, n, 2n)."""
    k = np.concatenate([kp, kd], axis=1).transpose(2, 0, 1)
    return np.broadcast_to(k, (width, *k.shape[1:]))


def _flow(
    loop: _Loop, q: np.ndarray, v: np.ndarray, u: np.ndarray, h: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """RK4 flow over one control period for every column: the end states (q, q̇), each (n, W).

    q, v, u : (n, W) start states and held commands; h : (W,) RK4 step of each period.
    """
    plant = loop.plant
    for _ in range(loop.substeps):
        a1 = plant.acceleration(q, v, u)
        half = 0.5 * h
        q2, v2 = q + half * v, v + half * a1
        a2 = plant.acceleration(q2, v2, u)
        q3, v3 = q + half * v2, v + half * a2
        a3 = plant.acceleration(q3, v3, u)
        q4, v4 = q + h * v3, v + h * a3
        a4 = plant.acceleration(q4, v4, u)
        sixth = h / 6.0
        q = q + sixth * (v + 2.0 * v2 + 2.0 * v3 + v4)
        v = v + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return q, v


@dataclass(frozen=True)
class _Linearization:
    """The slowly varying part of the plant's linearization over a window (sample-major, held).

    grad : (W, n, 2n) ∂q̈/∂(q, q̇) without the friction slope; winv : (W, n, n) (B + B_m)⁻¹.
    """

    grad: np.ndarray
    winv: np.ndarray


def _linearize(loop: _Loop, q: np.ndarray, v: np.ndarray, u: np.ndarray, stride: int) -> _Linearization:
    """∂q̈/∂(q, q̇) by forward differences of the true dynamics every `stride`-th period, held between.

    The friction slope (F_c/ε) sech²(q̇/ε) changes within a few periods where a joint reverses,
    so it is removed here and added back exactly per period by `_jacobian`.
    """
    plant = loop.plant
    n, width = q.shape
    pick = np.minimum(np.arange(0, width, stride) + stride // 2, width - 1)
    qs, vs, us = (np.ascontiguousarray(a[:, pick]) for a in (q, v, u))
    size = pick.size
    inertia, bias = plant.terms(qs, vs)
    low = cholesky(inertia)
    a0 = cholesky_solve(low, us - bias)
    delta = 1e-7 * (1.0 + np.abs(np.concatenate([qs, vs])))  # (2n, S)
    # All 2n perturbed states in one batched call: column block i perturbs coordinate i.
    qp = np.tile(qs, (1, 2 * n))
    vp = np.tile(vs, (1, 2 * n))
    for i in range(2 * n):
        (qp if i < n else vp)[i % n, i * size : (i + 1) * size] += delta[i]
    ap = plant.acceleration(qp, vp, np.tile(us, (1, 2 * n))).reshape(n, 2 * n, size)
    grad = (ap - a0[:, None, :]) / delta[None, :, :]  # (n, 2n, S)
    winv = cholesky_solve(low, np.ascontiguousarray(np.broadcast_to(np.eye(n)[:, :, None], (n, n, size))))
    grad[:, n:] += winv * plant.friction_slope(vs)[None, :, :]
    hold = np.arange(width) // stride
    return _Linearization(grad.transpose(2, 0, 1)[hold], winv.transpose(2, 0, 1)[hold])


def _jacobian(
    loop: _Loop, lin: _Linearization, v: np.ndarray, h: np.ndarray, k: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Approximate Jacobians of each control period's RK4 flow, sample-major.

    The plant is linearized at the periods' start states, ẋ ≈ A_c x + G u with
    A_c = [[0, 1], [∂q̈/∂q, ∂q̈/∂q̇]] and G = [0; (B + B_m)⁻¹] (`_linearize`, plus the exact
    friction slope at the current velocities v (n, W)). It only steers the iteration, never
    its fixed point. RK4 applied to the linear system gives exactly x⁺ = L δx + M δu per
    period, with L = R(hA_c)^m and M = Σ R^i · h S(hA_c) G, R and S the RK4 polynomials.
    Returns L (W, 2n, 2n), M (W, 2n, n) and the closed loop A = L − M K for the feedback rows
    k (W, n, 2n).
    """
    n, width = v.shape
    ac = np.zeros((width, 2 * n, 2 * n))
    ac[:, np.arange(n), n + np.arange(n)] = 1.0
    ac[:, n:] = lin.grad
    ac[:, n:, n:] -= lin.winv * loop.plant.friction_slope(v).T[:, None, :]
    gu = np.zeros((width, 2 * n, n))
    gu[:, n:] = lin.winv
    eye = np.eye(2 * n)
    z = h[:, None, None] * ac
    # Horner: S = 1 + z/2 (1 + z/3 (1 + z/4)), R = 1 + z S.
    s_poly = eye + (z / 2.0) @ (eye + (z / 3.0) @ (eye + z / 4.0))
    r_poly = eye + z @ s_poly
    m_step = h[:, None, None] * (s_poly @ gu)
    big_l, big_m = r_poly, m_step
    for _ in range(loop.substeps - 1):
        big_l, big_m = r_poly @ big_l, r_poly @ big_m + m_step
    return big_l, big_m, big_l - big_m @ k


def _sweep(
    a: np.ndarray,
    l_mat: np.ndarray,
    m_mat: np.ndarray,
    resid: np.ndarray,
    ubar: np.ndarray,
    u: np.ndarray,
    k: np.ndarray,
    limit: np.ndarray,
    flags: np.ndarray,
) -> np.ndarray:
    """Newton correction e (W+1, 2n) through a window; exact clipping on flagged periods.

    a, l_mat, m_mat : (W, 2n, 2n), (W, 2n, 2n), (W, 2n, n); resid : (W, 2n); ubar, u : (W, n)
    unsaturated and applied commands at the current guess; k : (W, n, 2n) feedback rows.
    """
    width, dim = resid.shape
    out = np.zeros((width + 1, dim))
    start = 0
    while True:
        e = out[start]
        for i in range(start, width):
            if flags[i]:
                du = np.clip(ubar[i] - k[i] @ e, -limit, limit) - u[i]
                e = resid[i] + l_mat[i] @ e + m_mat[i] @ du
            else:
                e = resid[i] + a[i] @ e
            out[i + 1] = e
        if not np.any(np.isfinite(limit)) or flags.all():
            return out
        # A period assumed unsaturated whose corrected command is clipped: redo from there.
        new_cmd = ubar - np.einsum("wij,wj->wi", k, out[:-1])
        wrong = ~flags & np.any(np.abs(new_cmd) > limit, axis=1)
        if not wrong.any():
            return out
        flags |= wrong
        start = int(np.argmax(wrong))


def _solve_window(
    loop: _Loop,
    x0: np.ndarray,
    xd: np.ndarray,
    ff: np.ndarray,
    kp: np.ndarray,
    kd: np.ndarray,
    h: np.ndarray,
    guess: np.ndarray,
) -> tuple[np.ndarray, int] | None:
    """Closed-loop states over one window by the batched fixed-point iteration.

    x0 : (2n,) exact start state; xd, ff : desired states (2n, W+1) and feedforward (n, W+1);
    kp, kd : gains (n, n, W+1) or (n, n, 1); h : (W,) RK4 step of each period;
    guess : (2n, W+1) initial states.
    Returns (states (2n, W+1), flow evaluations) or None when the window must be split.
    """
    n = loop.plant.n
    width = h.size
    x = guess.copy()
    x[:, 0] = x0
    body = slice(0, width)
    kp_w, kd_w = _columns(kp, body), _columns(kd, body)
    k = _feedback_rows(kp_w, kd_w, width)
    limit = loop.limit
    finite_limit = bool(np.any(np.isfinite(limit)))
    prev = None
    lin = None
    jac = None
    for it in range(12):
        q, v = x[:n, :-1], x[n:, :-1]
        ubar = pd_command(kp_w, kd_w, xd[:n, :-1], xd[n:, :-1], ff[:, :-1], q, v)
        u = saturate(ubar, limit)
        try:
            with np.errstate(all="ignore"):
                q_end, v_end = _flow(loop, q, v, u, h)
                if lin is None:
                    lin = _linearize(loop, q, v, u, _JACOBIAN_STRIDE)
                if jac is None or loop.coulomb:
                    jac = _jacobian(loop, lin, v, h, k)
        except SimulationError:
            # A far-off guess can leave the physical domain; one exact period cannot.
            if width == 1:
                raise
            return None
        resid = np.vstack([q_end, v_end]) - x[:, 1:]
        if not np.all(np.isfinite(resid)):
            return None
        flags = np.any(np.abs(ubar) >= limit[:, None], axis=0) if finite_limit else np.zeros(width, bool)
        with np.errstate(all="ignore"):
            corr = _sweep(jac[2], jac[0], jac[1], np.ascontiguousarray(resid.T), ubar.T, u.T, k, limit, flags)
        x = x + corr.T
        size = max(np.max(np.abs(corr[:, :n])) / loop.tol_q, np.max(np.abs(corr[:, n:])) / loop.tol_v)
        if not np.isfinite(size):
            return None
        if width == 1 or size <= 1.0:
            return x, it + 1
        if prev is not None:
            rate = size / prev
            if rate < 0.5 and rate / (1.0 - rate) * size <= 1.0:
                return x, it + 1
            if it >= 2 and rate > 0.7:
                return None
        prev = size
    return None


@dataclass(frozen=True)
class _LoopResult:
    states: np.ndarray  # (2n, K+1)
    ubar: np.ndarray  # (n, K+1) unsaturated commands at the solved states
    kp0: np.ndarray  # (n, n) gains at the first instant
    kd0: np.ndarray
    evaluations: int
    windows: int


def closed_loop(loop: _Loop, t_ns: np.ndarray, xd: np.ndarray, ff: np.ndarray, *, window: int) -> _LoopResult:
    """Solve the closed loop at the control instants t_ns (K+1,) for desired states xd (2n, K+1)."""
    n = loop.plant.n
    steps = t_ns.size - 1
    h_all = np.diff(t_ns).astype(float) * 1e-9 / loop.substeps
    x = np.empty_like(xd)
    x[:, 0] = xd[:, 0]
    ubar = np.empty((n, steps + 1))
    evaluations = 0
    windows = 0
    width = window
    chunks = range(0, steps, window)
    a = 0
    kp0 = kd0 = None
    for chunk_start in track(chunks, total=len(chunks), desc="simulate", unit="chunk"):
        chunk_end = min(chunk_start + window, steps)
        kp, kd = loop.schedule.at(xd[:n, chunk_start : chunk_end + 1])
        if kp0 is None:
            kp0, kd0 = kp[:, :, 0].copy(), kd[:, :, 0].copy()
        while a < chunk_end:
            b = min(a + width, chunk_end)
            local = slice(a - chunk_start, b - chunk_start + 1)
            kp_w, kd_w = _columns(kp, local), _columns(kd, local)
            if loop.schedule.is_zero:
                # Open loop: the desired path says nothing; extrapolate at constant velocity.
                dt = (t_ns[a : b + 1] - t_ns[a]) * 1e-9
                guess = np.vstack(
                    [x[:n, a, None] + x[n:, a, None] * dt, np.repeat(x[n:, a, None], dt.size, 1)]
                )
            else:
                guess = xd[:, a : b + 1] + (x[:, a] - xd[:, a])[:, None]
            solved = _solve_window(
                loop, x[:, a], xd[:, a : b + 1], ff[:, a : b + 1], kp_w, kd_w, h_all[a:b], guess
            )
            if solved is None:
                if b - a == 1:
                    raise SimulationError(
                        f"the simulation diverged at t = {t_ns[a] * 1e-9:.6g} s",
                        hint="Check the gains (--bandwidth, --kp, --kd), --sim-rate and the truth parameters",
                    )
                width = max(1, (b - a) // 2)
                continue
            states, its = solved
            evaluations += its
            windows += 1
            x[:, a : b + 1] = states
            ubar[:, a : b + 1] = pd_command(
                kp_w, kd_w, xd[:n, a : b + 1], xd[n:, a : b + 1], ff[:, a : b + 1], states[:n], states[n:]
            )
            a = b
            if its <= 4:
                width = min(window, 2 * width)
    assert kp0 is not None
    assert kd0 is not None
    return _LoopResult(x, ubar, kp0, kd0, evaluations, windows)


def _fastest_mode(plant: Plant, q0: np.ndarray) -> tuple[float, float]:
    """Fastest rates (1/s) of the open-loop plant at rest at q0: friction slope and gravity stiffness.

    Friction: eigenvalues of (B + B_m)⁻¹ D with D = diag(F_v + F_c/ε), the slope at q̇ = 0
    (computed from the symmetric D^½ (B + B_m)⁻¹ D^½). Gravity: √|eig((B + B_m)⁻¹ ∂g/∂q)|.
    """
    n = plant.n
    inertia = plant.mass_matrix(q0[:, None])[:, :, 0]
    winv = np.linalg.inv(inertia)
    root = np.sqrt(np.maximum(plant.viscous + plant.coulomb / plant.coulomb_eps, 0.0))
    friction = float(np.max(np.linalg.eigvalsh(root[:, None] * winv * root[None, :]), initial=0.0))
    step = 1e-6
    probe = q0[:, None] + step * np.hstack([np.zeros((n, 1)), np.eye(n)])
    g = plant.gravity_torque(probe)
    stiffness = (g[:, 1:] - g[:, :1]) / step
    gravity = float(np.sqrt(np.max(np.abs(np.linalg.eigvals(winv @ stiffness)), initial=0.0)))
    return friction, gravity


def _choose_substeps(
    plant: Plant, q0: np.ndarray, period: float, requested: int | None, names: tuple[str, ...]
) -> int:
    """RK4 steps per control period: `requested`, or the smallest with h·λ ≤ 0.25; refuse unstable steps."""
    friction, gravity = _fastest_mode(plant, q0)
    lam = max(friction, gravity)
    substeps = requested if requested is not None else max(1, int(np.ceil(period * lam / _ACCURACY_TARGET)))
    h = period / substeps
    if friction * h > _STIFFNESS_LIMIT:
        slope = plant.viscous + plant.coulomb / plant.coulomb_eps
        joint = names[int(np.argmax(slope))]
        need = friction / _STIFFNESS_LIMIT
        raise SimulationError(
            f"the friction slope F_c/ε (joint {joint}) is too steep for the RK4 step "
            f"h = {h:.3g} s (h·λ = {friction * h:.3g} > {_STIFFNESS_LIMIT})",
            hint=f"Raise --sim-rate to at least {need:.0f} Hz or raise --coulomb-eps",
        )
    return substeps


@dataclass(frozen=True)
class _StabilityPoses:
    """The desired states the stability check linearizes at, and the nominal gains there.

    idx : (P,) control instants; q, v : (n, P) desired states; k : (P, n, 2n) feedback rows.
    They depend only on the time grid and the nominal controller, so the runs of one grid share them.
    """

    idx: np.ndarray
    q: np.ndarray
    v: np.ndarray
    k: np.ndarray


def _stability_poses(schedule: GainSchedule, xd: np.ndarray, poses: int = 64) -> _StabilityPoses:
    """`poses` instants spread evenly over the desired states xd (2n, K+1), with their gains."""
    n = xd.shape[0] // 2
    idx = np.unique(np.linspace(0, xd.shape[1] - 1, poses).round().astype(int))
    q_s, v_s = np.ascontiguousarray(xd[:n, idx]), np.ascontiguousarray(xd[n:, idx])
    kp, kd = schedule.at(q_s)
    return _StabilityPoses(idx, q_s, v_s, _feedback_rows(kp, kd, idx.size))


def _check_loop_stability(loop: _Loop, t_ns: np.ndarray, poses: _StabilityPoses, h: float) -> None:
    """Refuse gains whose sampled PD loop, linearized on the desired trajectory, is unstable."""
    if loop.schedule.is_zero:
        return
    idx, q_s, v_s, k = poses.idx, poses.q, poses.v, poses.k
    u = loop.plant.bias(q_s, v_s)  # a command holding the desired state
    lin = _linearize(loop, q_s, v_s, u, 1)
    _, _, a = _jacobian(loop, lin, v_s, np.full(idx.size, h), k)
    radius = np.max(np.abs(np.linalg.eigvals(a)), axis=1)
    worst = int(np.argmax(radius))
    if radius[worst] > 1.0 + 1e-9:
        raise SimulationError(
            f"the PD loop is unstable at this control rate (spectral radius {radius[worst]:.4g} > 1 "
            f"on the desired trajectory at t = {t_ns[idx[worst]] * 1e-9:.4g} s)",
            hint="Lower --bandwidth (or --kp/--kd), use --gains scheduled, or raise --control-rate",
        )


# --------------------------------------------------------------------------- public entry
def simulate(
    model: RobotModel, trajectory: Log, config: SimulationConfig, *, rng: np.random.Generator
) -> SimulationResult:
    """Execute `trajectory` on the true robot under PD control and measure it.

    Parameters
    ----------
    model : RobotModel
        The nominal robot (robot file): the controller's model and the truth's starting point.
    trajectory : Log
        Desired motion with positions and velocities (accelerations optional), e.g. from
        `dynid trajectory`; joint names must be the robot's.
    config : SimulationConfig
    rng : numpy.random.Generator
        The only source of randomness (truth perturbation, jitter, noise, drops each get a
        spawned child stream).

    Returns
    -------
    SimulationResult
    """
    return simulate_runs(model, trajectory, config, rngs=[rng])[0]


def simulate_runs(
    model: RobotModel,
    trajectory: Log,
    config: SimulationConfig,
    *,
    rngs: list[np.random.Generator],
    workers: int | None = None,
) -> list[SimulationResult]:
    """Monte-Carlo runs of `simulate`: one run per generator, each its own truth, noise and drops.

    Run k with generator g gives exactly `simulate(..., rng=g)`. What the runs share (the
    desired trajectory at the control instants, the nominal controller's gains and feedforward)
    is computed once per time grid; with the compiled kernel (`dynid.pipeline.sim.kernel`) the
    runs of one grid and step are integrated in one call, spread over threads. `workers`
    threads (default: the available cores, at most one per run) run the per-run sensors after
    it; the results do not depend on their number.
    """
    compiled = _check_request(model, trajectory, config)
    eps = config.coulomb_eps
    period = 1.0 / config.control_rate_hz
    runs = _new_runs(model, config, rngs, float(trajectory.t[-1]))
    _prepare_runs(runs, model, trajectory, config, compiled)
    if compiled:
        _solve_compiled(runs, period, eps)
    else:
        _check_runs(runs, period)
        for run in runs:
            run.solved = closed_loop(run.loop, run.t_ns, run.grid.xd, run.grid.ff, window=config.window)
    # Each run's sensors use only its own states and generators: threads give the loop's results.
    # (The checks above are many small numpy calls that hold the GIL: threads did not pay there.)
    workers = worker_count(len(runs)) if workers is None else workers
    return map_threads(lambda run: _measure(model, config, run), runs, workers=workers)


def _check_request(model: RobotModel, trajectory: Log, config: SimulationConfig) -> bool:
    """Refuse a trajectory or engine that cannot be simulated; whether the compiled kernel runs."""
    config.validate()
    if tuple(trajectory.joint_names) != tuple(model.joint_names):
        raise SimulationError(
            f"the trajectory's joints {list(trajectory.joint_names)} are not the robot's "
            f"{list(model.joint_names)}"
        )
    if trajectory.velocity is None:
        raise SimulationError(
            "the trajectory has no velocities (qd_<joint> columns)",
            hint="Use a trajectory written by `dynid trajectory`",
        )
    if trajectory.n_samples < 2:
        raise SimulationError("the trajectory needs at least two samples")
    if config.engine not in ENGINES:
        raise SimulationError(f"unknown engine {config.engine!r}", hint=f"Use one of {', '.join(ENGINES)}")
    # The kernel integrates trees; a closed chain (θ = T q) runs on the numpy engine.
    tree = model.closure is None
    compiled = config.engine == "compiled" or (config.engine == "auto" and tree and sim_kernel.available())
    if compiled and not tree:
        raise SimulationError(
            "the compiled engine does not simulate closed chains (this robot has loop closures)",
            hint="Use --engine numpy (or auto)",
        )
    if compiled and not sim_kernel.available():
        raise SimulationError(
            "the compiled engine needs numba", hint="pip install 'dynid[fast]', or use --engine numpy"
        )
    return compiled


def _new_runs(
    model: RobotModel, config: SimulationConfig, rngs: list[np.random.Generator], duration: float
) -> list[_Run]:
    """One run per generator: its truth and control instants, and its noise and drop streams."""
    runs = []
    for rng in rngs:
        rng_truth, rng_jitter, rng_noise, rng_drop = rng.spawn(4)
        truth = true_model(model, config.truth_parameters, config.perturb_pct, rng_truth)
        t_ns = sens.control_instants(duration, config.control_rate_hz, config.sensors.jitter_s, rng_jitter)
        runs.append(_Run(truth, t_ns, rng_noise, rng_drop))
    return runs


def _prepare_runs(
    runs: list[_Run], model: RobotModel, trajectory: Log, config: SimulationConfig, compiled: bool
) -> None:
    """Each run's grid (shared by the runs on one time grid), plant, RK4 sub-steps and loop."""
    eps = config.coulomb_eps
    nominal = Plant(model, coulomb_eps=eps)
    period = 1.0 / config.control_rate_hz
    limit = model.limit_array("effort")
    limit = np.where(limit > 0, limit, np.inf)
    shared: dict[bytes, _Grid] = {}
    for run in runs:
        key = run.t_ns.tobytes()
        if key not in shared:
            shared[key] = _grid(model, nominal, trajectory, config, run.t_ns, compiled)
        grid = shared[key]
        run.grid = grid
        run.plant = Plant(run.truth, coulomb_eps=eps)
        run.substeps = _choose_substeps(run.plant, grid.q_des[0], period, config.substeps, model.joint_names)
        run.loop = _Loop(
            run.plant,
            grid.schedule,
            limit,
            run.substeps,
            config.tolerance,
            config.tolerance * config.control_rate_hz,
        )


def _solve_compiled(runs: list[_Run], period: float, eps: float) -> None:
    """Every run's closed loop by the compiled kernel, one call per grid and RK4 step."""
    groups: dict[tuple[bytes, int], list[_Run]] = {}
    for run in runs:
        groups.setdefault((run.t_ns.tobytes(), run.substeps), []).append(run)
    # The stability checks hold the GIL and the kernel releases it: they run beside the
    # kernel, and their verdict (the clearer message) comes before its divergence checks.
    with ThreadPoolExecutor(max_workers=1) as pool:
        verdict = pool.submit(_check_runs, runs, period)
        integrated = [(group, _integrate(group, eps)) for group in groups.values()]
        verdict.result()
    for group, result in integrated:
        _accept(group, *result)


ENGINES = ("auto", "numpy", "compiled")
"""Closed-loop engines: the compiled kernel when numba is installed (auto), or either one."""


@dataclass
class _Grid:
    """What the runs on one time grid share: desired states, gains, feedforward."""

    q_des: np.ndarray
    qd_des: np.ndarray
    xd: np.ndarray
    ff: np.ndarray
    schedule: GainSchedule
    poses: _StabilityPoses
    nominal_inertia: np.ndarray | None = None  # (n, n, K+1) B_nom(q_d), when computed by the kernel


@dataclass
class _Run:
    truth: RobotModel
    t_ns: np.ndarray
    rng_noise: np.random.Generator
    rng_drop: np.random.Generator
    grid: Any = None
    plant: Any = None
    substeps: int = 1
    loop: Any = None
    solved: Any = None


def _grid(
    model: RobotModel,
    nominal: Plant,
    trajectory: Log,
    config: SimulationConfig,
    t_ns: np.ndarray,
    compiled: bool,
) -> _Grid:
    piece = grid_piece(model, nominal, config, desired_at(trajectory, t_ns.astype(float) * 1e-9), compiled)
    schedule = nominal_schedule(model, nominal, config, piece.q_des[0])
    xd = piece.xd
    return _Grid(
        piece.q_des, piece.qd_des, xd, piece.ff, schedule, _stability_poses(schedule, xd), piece.inertia
    )


def nominal_schedule(
    model: RobotModel, nominal: Plant, config: SimulationConfig, q_start: np.ndarray
) -> GainSchedule:
    """The nominal controller's gains (`gain_schedule`) for a trajectory starting at `q_start`."""
    n = model.n_dof
    return gain_schedule(
        nominal,
        q_start,
        config.bandwidth_hz,
        config.damping_ratio,
        config.gain_structure,
        kp=None if config.kp is None else sens.per_joint(config.kp, n, "--kp"),
        kd=None if config.kd is None else sens.per_joint(config.kd, n, "--kd"),
    )


@dataclass(frozen=True)
class GridPiece:
    """The desired states and feedforward at some control instants (M of them).

    q_des, qd_des : (M, n); xd : (2n, M); ff : (n, M); inertia : (n, n, M) the nominal
    B(q_d) when the compiled kernel computed it (for the scheduled gains), else None.
    """

    q_des: np.ndarray
    qd_des: np.ndarray
    xd: np.ndarray
    ff: np.ndarray
    inertia: np.ndarray | None


def grid_piece(
    model: RobotModel,
    nominal: Plant,
    config: SimulationConfig,
    desired: tuple[np.ndarray, np.ndarray, np.ndarray | None],
    compiled: bool,
) -> GridPiece:
    """The feedforward (and nominal inertia) at desired states (q, q̇, q̈), each (M, n), M ≥ 2
    (row by row the same bits for any set of instants)."""
    q_des, qd_des, qdd_des = desired
    xd = np.vstack([q_des.T, qd_des.T])
    inertia = None
    if compiled and config.feedforward is Feedforward.GRAVITY:
        # The same nominal B(q_d) and g(q_d) from the compiled kernel (tested equal to dynamics).
        b_nom, g_nom = sim_kernel.mass_and_gravity(sim_kernel.kernel_model([model]), q_des)
        ff = np.ascontiguousarray(g_nom.T)
        # A view in the (n, n, K+1) convention: the gains computed from it keep the kernel's
        # sample-major memory order, so the kernel takes them without a transposing copy.
        inertia = b_nom.transpose(1, 2, 0)
    else:
        ff = feedforward_torque(
            nominal,
            config.feedforward,
            q_des.T.copy(),
            qd_des.T.copy(),
            None if qdd_des is None else qdd_des.T.copy(),
        )
    return GridPiece(q_des, qd_des, xd, ff, inertia)


def kernel_gains(
    sched: GainSchedule, inertia: np.ndarray | None, xd: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """K_p, K_D (n, n, M) or (n, n, 1) at the desired states xd (2n, M), from the kernel's nominal
    B(q_d) `inertia` (n, n, M) when there is one."""
    n = xd.shape[0] // 2
    if inertia is not None and sched.structure is GainStructure.SCHEDULED and sched.kp_fixed is None:
        # GainSchedule.at's rule on the kernel's B_nom(q_d).
        kp = sched.omega**2 * inertia
        kd = 2.0 * sched.zeta * sched.omega * inertia if sched.kd_fixed is None else sched.at(xd[:n, :1])[1]
        return kp, kd
    return sched.at(xd[:n])


def _check_runs(runs: list[_Run], period: float) -> None:
    """`_check_loop_stability` of every run, in order (the first unstable one raises)."""
    for run in runs:
        _check_loop_stability(run.loop, run.t_ns, run.grid.poses, period / run.substeps)


def _integrate(group: list[_Run], eps: float) -> tuple[sim_kernel.KernelResult, np.ndarray, np.ndarray]:
    """Integrate the runs of one grid and RK4 step in one kernel call; (result, K_p, K_D)."""
    first = group[0]
    t_ns, grid, substeps = first.t_ns, first.grid, first.substeps
    h = np.diff(t_ns).astype(float) * 1e-9 / substeps
    kp, kd = kernel_gains(grid.schedule, grid.nominal_inertia, grid.xd)
    x0 = np.repeat(grid.xd[:, :1].T, len(group), axis=0)
    km = sim_kernel.kernel_model([run.truth for run in group])
    out = sim_kernel.closed_loop(km, eps, h, substeps, grid.xd, grid.ff, kp, kd, first.loop.limit, x0)
    return out, kp, kd


def _accept(group: list[_Run], out: sim_kernel.KernelResult, kp: np.ndarray, kd: np.ndarray) -> None:
    """Refuse a diverged run of the kernel's `out`; set each run's `solved`."""
    t_ns = group[0].t_ns
    # The gains at the first instant, shared by the runs (read-only in their results).
    kp0, kd0 = kp[:, :, 0].copy(), kd[:, :, 0].copy()
    for r, run in enumerate(group):
        x = out.x[r].T
        if not out.ok[r] or not np.all(np.isfinite(x)):
            bad = np.flatnonzero(~np.all(np.isfinite(x), axis=1))
            at = t_ns[bad[0]] * 1e-9 if bad.size else t_ns[0] * 1e-9
            raise SimulationError(
                f"the simulation diverged at t = {at:.6g} s (or a mass matrix was not positive definite)",
                hint="Check the gains (--bandwidth, --kp, --kd), --sim-rate and the truth parameters",
            )
        run.solved = _LoopResult(out.x[r], out.ubar[r], kp0, kd0, 1, 1)


@dataclass
class _Readings:
    """What the sensors of one run recorded (every control instant; `keep` marks the kept ones)."""

    keep: np.ndarray
    resolution: np.ndarray
    q: np.ndarray
    qd: np.ndarray | None
    effort: np.ndarray
    noise_std: np.ndarray
    kind: EffortKind


def _measure(model: RobotModel, config: SimulationConfig, run: _Run) -> SimulationResult:
    """Sensors, summary and log of one solved run."""
    n = model.n_dof
    t_ns, solved, limit = run.t_ns, run.solved, run.loop.limit
    x, ubar = solved.states, solved.ubar
    q, qd = x[:n].T, x[n:].T
    command = saturate(ubar, limit).T
    saturated = np.mean(np.abs(ubar) > limit[:, None], axis=1)
    readings = _read_sensors(model, config.sensors, run, q, qd, command)
    summary = _summary(model, config, run, readings, q, command, saturated)
    t0 = LOG_EPOCH_NS
    keep = readings.keep
    log = Log(
        t_ns=t0 + t_ns[keep],
        joint_names=model.joint_names,
        position=readings.q[keep],
        velocity=None if readings.qd is None else readings.qd[keep],
        effort=readings.effort[keep],
        effort_kind=readings.kind,
        source=f"dynid simulate ({model.name})",
        record=LogRecord.from_document(simulation_meta(model, config, run.substeps, readings.noise_std)),
    )
    q_des, qd_des = run.grid.q_des, run.grid.qd_des
    states = SimulatedStates(t_ns=t0 + t_ns, q=q, qd=qd, command=command, q_des=q_des, qd_des=qd_des)
    return SimulationResult(log=log, truth=run.truth, states=states, summary=summary)


def _read_sensors(
    model: RobotModel,
    sconf: sens.SensorConfig,
    run: _Run,
    q: np.ndarray,
    qd: np.ndarray,
    command: np.ndarray,
) -> _Readings:
    """The encoders, velocity channel, effort sensor and dropped samples of one run."""
    t_ns = run.t_ns
    keep = sens.kept_samples(t_ns.size, sconf.drop_fraction, run.rng_drop)
    resolution = sens.encoder_resolution(model.revolute_mask, sconf.encoder_bits)
    q_meas = sens.quantize(q, resolution)
    qd_meas = sens.velocity_measurement(sconf.velocity_channel, t_ns, q_meas, qd)
    effort, std = sens.effort_measurement(
        sens.sampled_torque(t_ns, command, sconf.torque_sampling), sconf, run.rng_noise
    )
    kind = EffortKind.CURRENT if sconf.current_gain is not None else EffortKind.TORQUE
    return _Readings(keep, resolution, q_meas, qd_meas, effort, std, kind)


@dataclass(frozen=True)
class RunFigures:
    """What a run's summary reduces its motion to (whole-run or streamed, the same bits).

    duration_s; steps : control periods K; n_samples, n_dropped : samples kept and lost;
    tracking_rms, tracking_max : (n,) of q_d − q; saturated : (n,) fraction of clipped commands;
    torque_rms : (n,) of the applied torque.
    """

    duration_s: float
    steps: int
    n_samples: int
    n_dropped: int
    tracking_rms: np.ndarray
    tracking_max: np.ndarray
    saturated: np.ndarray
    torque_rms: np.ndarray


def _whole_figures(
    run: _Run, readings: _Readings, q: np.ndarray, command: np.ndarray, saturated: np.ndarray
) -> RunFigures:
    """The figures of a run held whole."""
    t_ns, keep = run.t_ns, readings.keep
    error = run.grid.q_des - q
    return RunFigures(
        duration_s=float((t_ns[-1] - t_ns[0]) * 1e-9),
        steps=int(t_ns.size - 1),
        n_samples=int(keep.sum()),
        n_dropped=int((~keep).sum()),
        tracking_rms=np.sqrt(np.mean(error**2, axis=0)),
        tracking_max=np.max(np.abs(error), axis=0),
        saturated=saturated,
        torque_rms=np.sqrt(np.mean(command**2, axis=0)),
    )


def _summary(
    model: RobotModel,
    config: SimulationConfig,
    run: _Run,
    readings: _Readings,
    q: np.ndarray,
    command: np.ndarray,
    saturated: np.ndarray,
) -> SimulationSummary:
    """The summary of one run: its loop, tracking, saturation and sensors."""
    figures = _whole_figures(run, readings, q, command, saturated)
    return run_summary(model, config, run.solved, run.substeps, readings, figures)


def run_summary(
    model: RobotModel,
    config: SimulationConfig,
    solved: Any,
    substeps: int,
    readings: Any,
    figures: RunFigures,
) -> SimulationSummary:
    """The summary of one run from its loop (`kp0`, `kd0`, `evaluations`, `windows`), its sensors
    (`noise_std`, `resolution`, `kind`) and its figures."""
    saturated = figures.saturated
    warnings: list[str] = []
    if np.any(saturated > 0):
        worst = int(np.argmax(saturated))
        warnings.append(
            f"joint {model.joint_names[worst]}: the command hit its effort limit in "
            f"{100 * saturated[worst]:.2g} % of the control periods"
        )
    return SimulationSummary(
        joint_names=model.joint_names,
        duration_s=figures.duration_s,
        n_control_steps=figures.steps,
        n_samples=figures.n_samples,
        n_dropped=figures.n_dropped,
        control_rate_hz=float(config.control_rate_hz),
        sim_rate_hz=float(config.control_rate_hz * substeps),
        substeps=substeps,
        feedforward=config.feedforward.value,
        gain_structure=config.gain_structure.value if config.kp is None or config.kd is None else "explicit",
        kp=tuple(tuple(float(k) for k in row) for row in solved.kp0),
        kd=tuple(tuple(float(k) for k in row) for row in solved.kd0),
        coulomb_eps=config.coulomb_eps,
        tracking_rms=tuple(float(e) for e in figures.tracking_rms),
        tracking_max=tuple(float(e) for e in figures.tracking_max),
        saturated_fraction=tuple(float(s) for s in saturated),
        torque_rms=tuple(float(s) for s in figures.torque_rms),
        noise_std=tuple(float(s) for s in readings.noise_std),
        encoder_resolution=tuple(float(r) for r in readings.resolution),
        effort_kind=readings.kind.value,
        flow_evaluations=solved.evaluations,
        windows=solved.windows,
        perturb_pct=config.perturb_pct,
        warnings=tuple(warnings),
    )


def simulation_meta(
    model: RobotModel, config: SimulationConfig, substeps: int, noise_std: np.ndarray
) -> dict[str, Any]:
    """The log metadata that records how it was simulated."""
    sconf = config.sensors
    return {
        "simulation": {
            "robot": model.name,
            "control_rate_hz": config.control_rate_hz,
            "sim_rate_hz": config.control_rate_hz * substeps,
            "feedforward": config.feedforward.value,
            "coulomb_eps": config.coulomb_eps,
            "encoder_bits": sconf.encoder_bits,
            "velocity_channel": sconf.velocity_channel.value,
            "torque_sampling": sconf.torque_sampling.value,
            "torque_noise_std": [float(s) for s in noise_std],
            "jitter_s": sconf.jitter_s,
            "drop_fraction": sconf.drop_fraction,
            "perturb_pct": config.perturb_pct,
        }
    }


# --------------------------------------------------------------------------- truth file
def _truth_options(coulomb_eps: float) -> RegressorOptions:
    # The truth file's base parameters keep their columns (armature, viscous, Coulomb) whatever
    # the identification default (`DEFAULT_FRICTION`) is, so truth files stay comparable.
    return RegressorOptions(friction=("viscous", "coulomb"), coulomb_eps=coulomb_eps)


def truth_base_parameters(
    truth: RobotModel, coulomb_eps: float, *, rng: np.random.Generator | None = None
) -> BaseParameters:
    """The base parameters of the truth file's regressor columns (`truth_document`).

    They depend on the kinematics only (the regressor is linear in the parameters and does
    not contain them; Gautier & Khalil, 1990), so every truth drawn from one robot file, which
    differ only in their inertial and drive parameters, has the same ones.
    """
    opts = _truth_options(coulomb_eps)
    return find_base_parameters(truth, opts, rng=rng if rng is not None else np.random.default_rng(0))


def truth_document(
    result: SimulationResult,
    *,
    rng: np.random.Generator | None = None,
    base: BaseParameters | None = None,
) -> dict[str, Any]:
    """The truth file's content: the named true parameter vector (the `write_parameters` format)
    plus the true base parameters for the default regressor columns and the simulation settings.

    `base`: `truth_base_parameters` of a truth with the same kinematics (Monte-Carlo runs
    share it); computed here when None.
    """
    return run_truth_document(result.truth, result.summary, rng=rng, base=base)


def run_truth_document(
    truth: RobotModel,
    summary: SimulationSummary,
    *,
    rng: np.random.Generator | None = None,
    base: BaseParameters | None = None,
) -> dict[str, Any]:
    """`truth_document` of a run given by its truth and summary (a streamed run holds no result)."""
    names, values = all_parameters(truth)
    opts = _truth_options(summary.coulomb_eps)
    if base is None:
        base = truth_base_parameters(truth, summary.coulomb_eps, rng=rng)
    pi = parameter_vector(truth, opts)
    assert tuple(base.column_names) == column_names(truth, opts)
    beta = base.combination @ pi
    return {
        "format": "dynid-parameters",
        "version": 1,
        "robot": truth.name,
        "parameters": {name: float(v) for name, v in zip(names, values, strict=True)},
        "base_parameters": {
            "regressor_options": opts.to_dict(),
            "values": {name: float(b) for name, b in zip(base.names, beta, strict=True)},
            "definitions": {base.names[i]: base.describe(i) for i in range(base.n_base)},
        },
        "simulation": summary.to_dict(),
    }


def parse_truth_overrides(params: Mapping[str, float]) -> tuple[tuple[str, float], ...]:
    """Named parameters from a parameter file as the frozen config form."""
    return tuple((str(k), float(v)) for k, v in params.items())
