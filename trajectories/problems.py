"""The optimization problems: variables ↔ trajectories, objective and constraints on decimated samples.

Both problems share one convention: variables z are scaled so that |z| ≲ 1 spans what the
limits allow, the objective is the criterion of the base regressor on a decimated set of
samples, and the constraints g(z) ≥ 0 are 1 − (x / limit)² at every decimated sample for
every limit (limits tightened by `tighten`, so that peaks between decimated samples stay
inside; the final trajectory is checked on every output sample anyway).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.errors import TrajectoryInfeasibleError
from dynid.pipeline.model.robot import RobotModel
from dynid.trajectories.criterion import ExcitationCriterion
from dynid.trajectories.fourier import FourierBasis, FourierTiming, FourierTrajectory
from dynid.trajectories.limits import LimitSet, limit_usage
from dynid.trajectories.spline import ClosedSplinePath, SplineTrajectory, loop_law
from dynid.trajectories.timing import time_optimal, toppra_path

TIGHTEN = 0.01
"""Fraction by which the optimizer's sampled limits are tighter than the effective limits."""


def _ratios_squared(values: np.ndarray, limit: np.ndarray) -> np.ndarray:
    finite = np.isfinite(limit)
    return ((values[:, finite] / limit[finite]) ** 2).ravel()


@dataclass(frozen=True)
class SampleSet:
    """Decimated samples: q, q̇, q̈ (N, n), the time (s) each stands for, which need a position check."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    weights: np.ndarray
    check_position: np.ndarray


def tightened(limits: LimitSet, q_start: np.ndarray, tighten: float = TIGHTEN) -> LimitSet:
    """`limits` with every rate limit and the position box shrunk by `tighten` (box kept around q_s)."""
    shrunk = limits.shrunk(tighten)
    return replace(
        shrunk,
        lower=np.minimum(shrunk.lower, q_start),
        upper=np.maximum(shrunk.upper, q_start),
    )


def constraint_values(
    model: RobotModel, limits: LimitSet, samples: SampleSet, tau: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """g = 1 − (x / limit)² for every limited quantity at every sample, and the torques (N, n).

    `tau` (nominal torques at the samples) is computed by inverse dynamics when not given.
    """
    if tau is None:
        tau = inverse_dynamics(model, samples.q, samples.qd, samples.qdd)
    pos = samples.q[samples.check_position] - limits.middle
    parts = [
        _ratios_squared(pos, limits.half_range),
        _ratios_squared(samples.qd, limits.velocity),
        _ratios_squared(samples.qdd, limits.acceleration),
        _ratios_squared(tau, limits.effort),
    ]
    return 1.0 - np.concatenate(parts), tau


class FourierProblem:
    """Choose the coefficients of a `FourierTrajectory` with a given timing and rest pose.

    Variables z, shape (n (2H + 1),), joint-major: per joint the offset then the H sine and
    H cosine amplitudes, in units that make |z| ≈ 1 the largest amplitude one limit allows
    on its own: the offset in half-ranges about the middle, harmonic l in
    min(half-range, v / ω_l, a / ω_l²) with ω_l = 2π l / T_p.

    Decimated samples: `samples_per_period` over one period and `ramp_samples` in each ramp,
    weighted by the time they stand for in the criterion. All are checked against the rate
    and torque limits; positions only on the period (in the ramps they are convex
    combinations of q_s and the periodic motion, so they hold when the period's do).
    """

    def __init__(
        self,
        model: RobotModel,
        limits: LimitSet,
        criterion: ExcitationCriterion,
        timing: FourierTiming,
        harmonics: int,
        q_start: np.ndarray,
        *,
        samples_per_period: int = 256,
        ramp_samples: int = 64,
        tighten: float = TIGHTEN,
    ) -> None:
        self.model, self.limits, self.criterion = model, limits, criterion
        self.timing, self.harmonics = timing, harmonics
        self.q_start = np.asarray(q_start, dtype=float)
        self.tight = tightened(limits, self.q_start, tighten)
        n, h = model.n_dof, harmonics
        # One period, then the ramp-in and the ramp-out of the one-period trajectory (whose
        # states are those of any number of periods).
        single = FourierTiming(timing.period_s, 1, timing.ramp_s)
        tr, tp = timing.ramp_s, timing.period_s
        t_period = tr + tp * np.arange(samples_per_period) / samples_per_period
        t_ramp = tr * (np.arange(ramp_samples) + 0.5) / ramp_samples
        t = np.concatenate([t_period, t_ramp, single.duration_s - t_ramp])
        self.basis = FourierBasis.at(single, h, t)
        in_period = np.zeros(t.shape[0], dtype=bool)
        in_period[:samples_per_period] = True
        self._in_period = in_period
        # Time each sample stands for in the whole trajectory (K periods, two ramps), so the
        # criterion of the decimated set approximates that of every output sample.
        self._weights = np.where(in_period, timing.periods * tp / samples_per_period, tr / ramp_samples)
        omega = 2.0 * np.pi * np.arange(1, h + 1) / tp
        half, vel, acc = limits.half_range, limits.velocity, limits.acceleration
        unit = np.minimum(
            np.minimum(half[None, :], vel[None, :] / omega[:, None]), acc[None, :] / omega[:, None] ** 2
        )  # (H, n)
        self.scale = np.vstack([half[None, :], unit, unit])  # (2H + 1, n)
        self.shift = np.zeros((2 * h + 1, n))
        self.shift[0] = limits.middle
        self.n_vars = n * (2 * h + 1)

    @property
    def bounds(self) -> list[tuple[float, float]]:
        """Offsets within the position range; amplitudes within ±2 units."""
        h = self.harmonics
        per_joint = [(-1.0, 1.0)] + [(-2.0, 2.0)] * (2 * h)
        return per_joint * self.model.n_dof

    def coefficients(self, z: np.ndarray) -> np.ndarray:
        """X (2H + 1, n) from variables z."""
        zz = np.asarray(z, dtype=float).reshape(self.model.n_dof, 2 * self.harmonics + 1).T
        return self.shift + self.scale * zz

    def variables(self, coefficients: np.ndarray) -> np.ndarray:
        """Inverse of `coefficients`."""
        return ((np.asarray(coefficients) - self.shift) / self.scale).T.ravel()

    def trajectory(self, z: np.ndarray) -> FourierTrajectory:
        """The trajectory of variables z."""
        return FourierTrajectory(self.timing, self.q_start, self.coefficients(z))

    def samples(self, coefficients: np.ndarray) -> SampleSet:
        """The decimated samples of coefficients X."""
        q, qd, qdd = self.basis.states(coefficients, self.q_start)
        return SampleSet(q, qd, qdd, self._weights, self._in_period)

    def evaluate(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        """(objective, constraints g ≥ 0) of variables z."""
        s = self.samples(self.coefficients(z))
        value, tau = self.criterion.evaluate_with_torque(s.q, s.qd, s.qdd, s.weights)
        g, _ = constraint_values(self.model, self.tight, s, tau)
        return self.criterion.objective(value), g

    def criterion_value(self, coefficients: np.ndarray) -> float:
        """The criterion (not its log) of coefficients X on the decimated samples."""
        s = self.samples(coefficients)
        return self.criterion.evaluate(s.q, s.qd, s.qdd, s.weights)

    def feasible(self, coefficients: np.ndarray) -> bool:
        """True when every decimated sample is within the tightened limits."""
        g, _ = constraint_values(self.model, self.tight, self.samples(coefficients))
        return bool(g.min() >= 0.0)

    def scale_to_feasible(self, coefficients: np.ndarray, *, iterations: int = 30) -> np.ndarray:
        """The largest α ≤ 1 (bisection) such that q_s + α (q − q_s) is feasible; returns its X.

        Position, velocity and acceleration excursions scale exactly with α, so the bound
        they give is computed directly; torque is not linear in α, hence the bisection.
        α → 0 is the rest pose, which the caller has checked.
        """
        traj = FourierTrajectory(self.timing, self.q_start, np.asarray(coefficients, dtype=float))
        s = self.samples(traj.coefficients)
        lim = self.tight
        exc = s.q[s.check_position] - self.q_start
        with np.errstate(divide="ignore", invalid="ignore"):
            a_pos = np.where(
                exc > 0,
                (lim.upper - self.q_start) / exc,
                np.where(exc < 0, (lim.lower - self.q_start) / exc, np.inf),
            )
            a_vel = lim.velocity / np.abs(s.qd)
            a_acc = lim.acceleration / np.abs(s.qdd)
        alpha = float(min(1.0, np.min(a_pos), np.min(a_vel), np.min(a_acc)))
        if self.feasible(traj.scaled(alpha).coefficients):
            return traj.scaled(alpha).coefficients
        lo, hi = 0.0, alpha
        for _ in range(iterations):
            mid = 0.5 * (lo + hi)
            if self.feasible(traj.scaled(mid).coefficients):
                lo = mid
            else:
                hi = mid
        return traj.scaled(lo).coefficients

    def random_coefficients(self, rng: np.random.Generator) -> np.ndarray:
        """A random member of the class, scaled to feasibility.

        Offsets uniform over the middle half of the position range; amplitudes standard
        normal in the scaled units (about a flat velocity spectrum when velocity limits
        bind), before scaling.
        """
        n, h = self.model.n_dof, self.harmonics
        z = np.empty((2 * h + 1, n))
        z[0] = rng.uniform(-0.5, 0.5, size=n)
        z[1:] = rng.standard_normal((2 * h, n))
        x = self.shift + self.scale * z
        return self.scale_to_feasible(x)


FAILED_OBJECTIVE = 1e3
"""Objective of a candidate toppra cannot time (far above any criterion value)."""


class SplineProblem:
    """Choose M waypoints of a closed spline through the rest pose; toppra times each candidate.

    Variables z, shape (M·n,), waypoint-major, in half-ranges about the middle of the
    tightened position box (|z| ≤ 1 keeps the waypoints, not the spline between them,
    inside). Decimated samples: `samples_per_loop` over one loop, for the criterion and
    every limit (positions included: the spline can overshoot between waypoints).
    """

    def __init__(
        self,
        model: RobotModel,
        limits: LimitSet,
        criterion: ExcitationCriterion,
        q_start: np.ndarray,
        n_waypoints: int,
        *,
        loop_s: float | None,
        loops: int,
        smoothing: float = 0.1,
        gridpoints_per_segment: int = 30,
        samples_per_loop: int = 256,
        tighten: float = TIGHTEN,
    ) -> None:
        self.model, self.limits, self.criterion = model, limits, criterion
        self.q_start = np.asarray(q_start, dtype=float)
        self.tight = tightened(limits, self.q_start, tighten)
        self.n_waypoints, self.loop_s, self.loops = n_waypoints, loop_s, loops
        self.smoothing = smoothing
        self.gridpoints_per_segment = gridpoints_per_segment
        self.samples_per_loop = samples_per_loop
        self.n_vars = n_waypoints * model.n_dof
        n_limited = 3 * model.n_dof + int(np.count_nonzero(np.isfinite(limits.effort)))
        self._n_constraints = samples_per_loop * n_limited

    @property
    def bounds(self) -> list[tuple[float, float]]:
        """Waypoints within the tightened position box."""
        return [(-1.0, 1.0)] * self.n_vars

    def waypoints(self, z: np.ndarray) -> np.ndarray:
        """Waypoints (M, n) from variables z."""
        zz = np.asarray(z, dtype=float).reshape(self.n_waypoints, self.model.n_dof)
        return self.tight.middle + self.tight.half_range * zz

    def variables(self, waypoints: np.ndarray) -> np.ndarray:
        """Inverse of `waypoints`."""
        return ((np.asarray(waypoints) - self.tight.middle) / self.tight.half_range).ravel()

    def trajectory(self, waypoints: np.ndarray, *, slowdown: float = 1.0) -> SplineTrajectory:
        """Time the closed spline through `waypoints` with toppra, smooth it, slow it to fit the limits.

        The smoothed law can exceed the limits slightly where the time-optimal one touched
        them; it is slowed (λ) until the decimated samples hold, times `slowdown` (for the
        caller's check on every sample), then to the requested loop duration.

        Raises
        ------
        TrajectoryInfeasibleError
            toppra cannot time the path, or the loop does not fit the requested duration.
        """
        path = ClosedSplinePath(self.q_start, waypoints)
        n_grid = self.gridpoints_per_segment * (self.n_waypoints + 1) + 1
        grid = np.linspace(0.0, path.length, n_grid)
        wrapped = toppra_path(path, path.dof, path.path_interval)
        law = time_optimal(wrapped, self.model, self.tight, grid).smoothed(self.smoothing)
        stretch = 1.0
        for _ in range(8):
            traj = SplineTrajectory(path, law.slowed(stretch), self.loops)
            s = self.samples(traj)
            tau = inverse_dynamics(self.model, s.q, s.qd, s.qdd)
            use = limit_usage(self.tight, s.q, s.qd, s.qdd, tau)
            need = max(
                float(np.nanmax(use.velocity)),
                float(np.sqrt(np.nanmax(use.acceleration))),
                float(np.sqrt(np.nanmax(use.effort))) if np.isfinite(use.effort).any() else 0.0,
            )
            if need <= 1.0:
                break
            stretch *= need * (1.0 + 1e-4)
        return SplineTrajectory(path, loop_law(law.slowed(stretch * slowdown), self.loop_s), self.loops)

    def samples(self, traj: SplineTrajectory) -> SampleSet:
        """The decimated samples of one loop."""
        t = traj.loop_s * (np.arange(self.samples_per_loop) + 0.5) / self.samples_per_loop
        q, qd, qdd = traj.states(t)
        every = np.ones(t.shape[0], dtype=bool)
        return SampleSet(q, qd, qdd, np.full(t.shape[0], traj.loop_s / t.shape[0]), every)

    def _assess(self, waypoints: np.ndarray) -> tuple[float, np.ndarray, float]:
        try:
            traj = self.trajectory(waypoints)
        except TrajectoryInfeasibleError:
            return FAILED_OBJECTIVE, -np.ones(self._n_constraints), np.inf
        s = self.samples(traj)
        value, tau = self.criterion.evaluate_with_torque(s.q, s.qd, s.qdd)
        g, _ = constraint_values(self.model, self.tight, s, tau)
        return self.criterion.objective(value), g, value

    def evaluate(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        """(objective, constraints g ≥ 0) of variables z."""
        f, g, _ = self._assess(self.waypoints(z))
        return f, g

    def criterion_value(self, waypoints: np.ndarray) -> float:
        """The criterion of the timed spline through `waypoints` on its decimated samples."""
        return self._assess(waypoints)[2]

    def criterion_of(self, traj: SplineTrajectory) -> float:
        """The criterion of a timed trajectory on its decimated samples."""
        s = self.samples(traj)
        return self.criterion.evaluate(s.q, s.qd, s.qdd)

    def feasible(self, waypoints: np.ndarray) -> bool:
        """True when toppra times the path and every decimated sample is within the tightened limits."""
        _, g, _ = self._assess(waypoints)
        return bool(g.min() >= 0.0)

    def scale_to_feasible(self, waypoints: np.ndarray, *, iterations: int = 12) -> np.ndarray:
        """Waypoints pulled toward q_s by the largest α ≤ 1 (bisection) that makes the loop feasible."""
        excursion = np.asarray(waypoints, dtype=float) - self.q_start
        if self.feasible(self.q_start + excursion):
            return self.q_start + excursion
        lo, hi = 0.0, 1.0
        for _ in range(iterations):
            mid = 0.5 * (lo + hi)
            if self.feasible(self.q_start + mid * excursion):
                lo = mid
            else:
                hi = mid
        if lo == 0.0:
            raise TrajectoryInfeasibleError(
                "no random waypoint set could be timed within the limits and the duration",
                hint="Raise --duration or relax the limits",
            )
        return self.q_start + lo * excursion

    def random_waypoints(self, rng: np.random.Generator) -> np.ndarray:
        """Random waypoints uniform in the tightened box, scaled toward q_s to feasibility."""
        z = rng.uniform(-1.0, 1.0, size=(self.n_waypoints, self.model.n_dof))
        return self.scale_to_feasible(self.waypoints(z.ravel()))

    # Uniform names shared with FourierProblem, used by the driver.
    random_coefficients = random_waypoints

    def coefficients(self, z: np.ndarray) -> np.ndarray:
        """Alias of `waypoints` (the driver's name for a candidate's parameters)."""
        return self.waypoints(z)
