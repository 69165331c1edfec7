"""toppra time-parametrization of a geometric path p(s) under joint and torque limits.

Constraints handed to toppra (all with the effective limits):

- `toppra.constraint.JointVelocityConstraint` (|p'(s) ṡ| ≤ v),
- `toppra.constraint.JointAccelerationConstraint` (|p' s̈ + p'' ṡ²| ≤ a),
- `DynidTorqueConstraint`, a `toppra.constraint.JointTorqueConstraint` whose inverse
  dynamics is dynid's `inverse_dynamics` of the nominal model. It evaluates the three
  coefficient sets toppra needs (a(s) = τ(p, 0, p') − c, b(s) = τ(p, p', p'') − c,
  c(s) = τ(p, 0, 0)) with three batched calls instead of toppra's per-gridpoint loop.

Friction, decided so toppra's form a s̈ + b ṡ² + c stays exact or conservative:

- rotor inertia (armature) is linear in q̈: inside the inverse dynamics;
- the constant offset F_o is a path-only term: inside c(s);
- Coulomb friction F_c sgn(q̇) = F_c sgn(p'(s)) for ṡ > 0: toppra's `fs_coef` term;
- viscous friction F_v q̇ = F_v p' ṡ is linear in ṡ, which toppra cannot express. For the
  uniform law being certified, ṡ is known, so F_v p' ṡ is a path-only term in c(s) (exact);
  for the time-optimal law, since |q̇| ≤ v is itself enforced, each torque limit is lowered
  by |F_v|·v (conservative).

The final trajectory is still checked sample by sample with the full model (friction
included) by the caller; toppra certifies, the sample check confirms.

Two uses:

- `uniform_speed_range`: the feasible sets of the *uniform* time law (s̈ = 0), obtained by
  adding a constraint that pins the path acceleration u = s̈ to 0 and asking toppra for its
  feasible sets (`compute_feasible_sets`). With s = t, the requested law is ṡ = 1.
- `time_optimal`: toppra's time-optimal parametrization from rest to rest
  (`compute_parameterization(0, 0)`), as a piecewise-constant-acceleration law `TimeLaw`,
  which `TimeLaw.smoothed` turns into one with continuous s̈.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.errors import TrajectoryInfeasibleError
from dynid.pipeline.model.robot import Drive, RobotModel
from dynid.trajectories.limits import LimitSet

UNLIMITED_EFFORT = 1e9
"""Stand-in torque bound (N·m) for joints without an effort limit: toppra needs finite numbers."""


@contextlib.contextmanager
def _quiet_toppra() -> Iterator[None]:
    """toppra logs failures as warnings on the root handler; dynid reports them as errors instead."""
    logger = logging.getLogger("toppra")
    level = logger.level
    logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        logger.setLevel(level)


def toppra_path(
    func: Callable[[np.ndarray, int], np.ndarray], dof: int, interval: tuple[float, float]
) -> object:
    """Wrap p(s, order) as a `toppra.interpolator.AbstractGeometricPath`."""
    from toppra.interpolator import AbstractGeometricPath

    class _Path(AbstractGeometricPath):
        def __call__(self, path_positions: np.ndarray, order: int = 0) -> np.ndarray:
            return func(path_positions, order)

        @property
        def dof(self) -> int:
            return dof

        @property
        def path_interval(self) -> np.ndarray:
            return np.array(interval, dtype=float)

    return _Path()


def _toppra_model(model: RobotModel) -> RobotModel:
    """The nominal model without the velocity-dependent friction toppra's form cannot hold."""
    return model.with_drives(tuple(Drive(armature=d.armature, offset=d.offset) for d in model.drives))


def torque_bounds(model: RobotModel, limits: LimitSet) -> np.ndarray:
    """Torque limits handed to toppra, lowered by the worst viscous torque |F_v|·v; shape (n,).

    Raises
    ------
    TrajectoryInfeasibleError
        Viscous friction at the velocity limit alone exceeds a torque limit.
    """
    viscous = np.abs(model.drive_array()[:, 1]) * limits.velocity
    bound = np.where(np.isfinite(limits.effort), limits.effort - viscous, UNLIMITED_EFFORT)
    bad = np.flatnonzero(bound <= 0)
    if bad.size:
        j = int(bad[0])
        raise TrajectoryInfeasibleError(
            f"viscous friction of {limits.joint_names[j]} at its velocity limit ({viscous[j]:.4g} N·m) "
            f"exceeds its effort limit ({limits.effort[j]:.4g} N·m)",
            hint="Lower --velocity-limit for that joint or raise --effort-limit",
        )
    return bound


def make_constraints(
    model: RobotModel, limits: LimitSet, *, viscous_at_speed: float | None = None
) -> list[object]:
    """toppra constraints for the effective limits (velocity, acceleration, torque).

    `viscous_at_speed`: None lowers each torque limit by |F_v|·v (valid at every speed, for
    the time-optimal law); a path speed ṡ* instead adds the viscous torque F_v p'(s) ṡ* to
    c(s), exact for the uniform law at ṡ* (the one being certified) and approximate away
    from it.
    """
    import toppra.constraint as tc

    class DynidTorqueConstraint(tc.JointTorqueConstraint):
        """toppra's joint torque constraint with dynid's batched inverse dynamics."""

        def __init__(
            self, id_model: RobotModel, tau_max: np.ndarray, coulomb: np.ndarray, viscous: np.ndarray
        ) -> None:
            def inv_dyn(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
                return inverse_dynamics(id_model, q, qd, qdd)[0]

            super().__init__(
                inv_dyn,
                np.column_stack([-tau_max, tau_max]),
                coulomb,
                discretization_scheme=tc.DiscretizationType.Interpolation,
            )
            self._id_model = id_model
            self._viscous = viscous

        def compute_constraint_params(
            self, path: Callable[[np.ndarray, int], np.ndarray], gridpoints: np.ndarray
        ) -> tuple[object, ...]:
            from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate

            p, ps, pss = path(gridpoints, 0), path(gridpoints, 1), path(gridpoints, 2)
            zero = np.zeros_like(p)
            c = inverse_dynamics(self._id_model, p, zero, zero)
            a = inverse_dynamics(self._id_model, p, zero, ps) - c
            b = inverse_dynamics(self._id_model, p, ps, pss) - c
            c = c + self.fs_coef[None, :] * np.sign(ps) + self._viscous[None, :] * ps
            dof = self.dof
            f = np.vstack([np.eye(dof), -np.eye(dof)])
            g = np.concatenate([self.tau_lim[:, 1], -self.tau_lim[:, 0]])
            return canlinear_colloc_to_interpolate(a, b, c, f, g, None, None, gridpoints, identical=True)

    constraints: list[object] = [
        tc.JointVelocityConstraint(limits.velocity),
        tc.JointAccelerationConstraint(
            limits.acceleration, discretization_scheme=tc.DiscretizationType.Interpolation
        ),
    ]
    if np.isfinite(limits.effort).any():
        viscous = model.drive_array()[:, 1]
        if viscous_at_speed is None:
            bounds, term = torque_bounds(model, limits), np.zeros(model.n_dof)
        else:
            bounds = np.where(np.isfinite(limits.effort), limits.effort, UNLIMITED_EFFORT)
            term = viscous * viscous_at_speed
        constraints.append(
            DynidTorqueConstraint(_toppra_model(model), bounds, model.drive_array()[:, 2], term)
        )
    return constraints


def _uniform_constraint(dof: int) -> object:
    """A toppra linear constraint that pins the path acceleration u = s̈ to 0 (uniform speed)."""
    from toppra.constraint.linear_constraint import LinearConstraint

    class UniformSpeed(LinearConstraint):
        def __init__(self) -> None:
            super().__init__()
            self.dof = dof
            self._format_string = "    u = 0 (uniform path speed)\n"

        def compute_constraint_params(
            self, path: Callable[[np.ndarray, int], np.ndarray], gridpoints: np.ndarray
        ) -> tuple[object, ...]:
            return None, None, None, None, None, np.zeros((len(gridpoints), 2)), None

    return UniformSpeed()


@dataclass(frozen=True)
class UniformSpeedRange:
    """Feasible uniform path speeds ṡ ∈ [lowest, highest] from toppra's feasible sets.

    With s = t, the requested time law is ṡ = 1: it is certified when lowest ≤ 1 ≤ highest.
    `highest` is also how much faster the same path could run.
    """

    lowest: float
    highest: float
    n_gridpoints: int

    def certifies(self, speed: float = 1.0) -> bool:
        """True when the uniform speed `speed` lies in the feasible range."""
        return bool(self.lowest <= speed <= self.highest)


def uniform_speed_range(
    path: object, model: RobotModel, limits: LimitSet, gridpoints: np.ndarray, *, speed: float = 1.0
) -> UniformSpeedRange:
    """The uniform speeds ṡ at which `path` satisfies every toppra constraint at every gridpoint.

    Parameters
    ----------
    path : toppra geometric path (see `toppra_path`)
    model : RobotModel, for the torque constraint
    limits : the effective limits
    gridpoints : ndarray, shape (N + 1,), from path_interval[0] to path_interval[1]
    speed : the speed to certify; viscous friction is evaluated at it, so the range is
        exact at `speed` and approximate elsewhere when the model has viscous friction
    """
    import toppra.algorithm as ta

    constraints = [*make_constraints(model, limits, viscous_at_speed=speed), _uniform_constraint(model.n_dof)]
    with _quiet_toppra():
        instance = ta.TOPPRA(constraints, path, gridpoints=np.asarray(gridpoints), solver_wrapper="seidel")
        feasible = instance.compute_feasible_sets()
    if not np.all(np.isfinite(feasible)):
        return UniformSpeedRange(np.inf, 0.0, len(gridpoints))
    low = float(np.sqrt(max(np.max(feasible[:, 0]), 0.0)))
    high = float(np.sqrt(max(np.min(feasible[:, 1]), 0.0)))
    return UniformSpeedRange(low, high, len(gridpoints))


@dataclass(frozen=True)
class TimeLaw:
    """A rest-to-rest time law s(t) with constant path acceleration between gridpoints.

    Attributes
    ----------
    s : ndarray, shape (N + 1,)
        Gridpoints (path units).
    sd : ndarray, shape (N + 1,)
        Path speed ṡ at the gridpoints (0 at both ends).
    sdd : ndarray, shape (N,)
        Constant path acceleration on each interval, consistent with sd: sd²_{i+1} = sd²_i + 2 sdd_i Δs_i.
    t : ndarray, shape (N + 1,)
        Time at each gridpoint (s), t[0] = 0.
    """

    s: np.ndarray
    sd: np.ndarray
    sdd: np.ndarray
    t: np.ndarray

    @classmethod
    def from_speeds(cls, s: np.ndarray, sd: np.ndarray) -> TimeLaw:
        """Build the law from gridpoints and speeds (the accelerations follow from them)."""
        s, sd = np.asarray(s, dtype=float), np.maximum(np.asarray(sd, dtype=float), 0.0)
        ds = np.diff(s)
        total = sd[:-1] + sd[1:]
        if np.any(total <= 0):
            k = int(np.argmax(total <= 0))
            raise TrajectoryInfeasibleError(
                f"the time-optimal law stops in the middle of the path (at s = {s[k]:.4g})",
                hint="The limits leave no speed there; relax them or change the path",
            )
        dt = 2.0 * ds / total
        sdd = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * ds)
        return cls(s, sd, sdd, np.concatenate([[0.0], np.cumsum(dt)]))

    @property
    def duration_s(self) -> float:
        """Time from rest to rest."""
        return float(self.t[-1])

    def _locate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.sdd) - 1)
        return k, t - self.t[k]

    def states(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """s, ṡ, s̈ at times t; at rest at the ends outside [0, T]."""
        t = np.asarray(t, dtype=float)
        tc = np.clip(t, 0.0, self.duration_s)
        k, tau = self._locate(tc)
        u = self.sdd[k]
        s = self.s[k] + self.sd[k] * tau + 0.5 * u * tau**2
        sd = self.sd[k] + u * tau
        outside = (t < 0.0) | (t > self.duration_s)
        s = np.where(t < 0.0, self.s[0], np.where(t > self.duration_s, self.s[-1], s))
        return s, np.where(outside, 0.0, np.maximum(sd, 0.0)), np.where(outside, 0.0, u)

    def integral(self, t: np.ndarray) -> np.ndarray:
        """∫₀ᵗ s(τ) dτ, with s held at its end values outside [0, T]."""
        t = np.asarray(t, dtype=float)
        dt = np.diff(self.t)
        seg = self.s[:-1] * dt + 0.5 * self.sd[:-1] * dt**2 + self.sdd * dt**3 / 6.0
        cumulative = np.concatenate([[0.0], np.cumsum(seg)])
        tc = np.clip(t, 0.0, self.duration_s)
        k, tau = self._locate(tc)
        inside = cumulative[k] + self.s[k] * tau + 0.5 * self.sd[k] * tau**2 + self.sdd[k] * tau**3 / 6.0
        before = self.s[0] * np.minimum(t, 0.0)
        after = self.s[-1] * np.maximum(t - self.duration_s, 0.0)
        return inside + before + after

    def smoothed(self, fraction: float) -> SmoothTimeLaw:
        """The moving average of s(t) over `fraction` of its duration: s̈ becomes continuous.

        See `SmoothTimeLaw`.
        """
        return SmoothTimeLaw(self, float(fraction) * self.duration_s)


@dataclass(frozen=True)
class SmoothTimeLaw:
    """s̃(t) = (1/w) ∫ s(τ) dτ over [t − w, t]: a box moving average of a `TimeLaw`.

    Exactly, s̃' = (s(t) − s(t − w)) / w and s̃'' = (ṡ(t) − ṡ(t − w)) / w, so s̃'' is continuous
    (ṡ is), s̃' ≥ 0, |s̃''| ≤ max |s̈| and s̃' ≤ max ṡ: averaging never raises the path speed
    or acceleration bounds. It starts at rest at s₀ (t = 0) and ends at rest at s_end
    (t = T + w), with s̃'' = 0 at both ends. The duration grows by w.
    `stretch` λ ≥ 1 plays it λ times slower: s̃_λ(t) = s̃(t / λ).
    """

    law: TimeLaw
    window_s: float
    stretch: float = 1.0

    @property
    def duration_s(self) -> float:
        """λ (T + w)."""
        return self.stretch * (self.law.duration_s + self.window_s)

    def slowed(self, factor: float) -> SmoothTimeLaw:
        """The same law played `factor` times slower."""
        return SmoothTimeLaw(self.law, self.window_s, self.stretch * factor)

    def states(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """s̃, ds̃/dt, d²s̃/dt² at times t (s), shape like t."""
        lam, w = self.stretch, self.window_s
        t_law = np.asarray(t, dtype=float) / lam
        hi, lo = t_law, t_law - w
        if w > 0:
            s = (self.law.integral(hi) - self.law.integral(lo)) / w
            s_hi, sd_hi, _ = self.law.states(hi)
            s_lo, sd_lo, _ = self.law.states(lo)
            sd = (s_hi - s_lo) / w
            sdd = (sd_hi - sd_lo) / w
        else:
            s, sd, sdd = self.law.states(hi)
        # Outside the motion the average is exactly the end value (not a rounded difference).
        s = np.where(hi <= 0.0, self.law.s[0], np.where(lo >= self.law.duration_s, self.law.s[-1], s))
        return s, sd / lam, sdd / lam**2


def time_optimal(path: object, model: RobotModel, limits: LimitSet, gridpoints: np.ndarray) -> TimeLaw:
    """toppra's time-optimal rest-to-rest parametrization of `path` under the effective limits.

    Raises
    ------
    TrajectoryInfeasibleError
        toppra returns anything but `ParameterizationReturnCode.Ok` (e.g. the path passes a
        pose where gravity alone exceeds a torque limit).
    """
    import toppra.algorithm as ta
    from toppra.algorithm import ParameterizationReturnCode

    with _quiet_toppra():
        instance = ta.TOPPRA(
            make_constraints(model, limits), path, gridpoints=np.asarray(gridpoints), solver_wrapper="seidel"
        )
        instance.compute_parameterization(0.0, 0.0)
    data = instance.problem_data
    if data.return_code != ParameterizationReturnCode.Ok or data.sd_vec is None:
        raise TrajectoryInfeasibleError(
            f"toppra found no time law within the limits ({data.return_code.value})",
            hint="Relax the limits (--margin, --effort-limit, ...) or move the waypoints/start pose",
        )
    return TimeLaw.from_speeds(np.asarray(gridpoints, dtype=float), np.asarray(data.sd_vec, dtype=float))
