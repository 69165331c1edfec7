"""Generate an exciting trajectory: `TrajectoryConfig` in, `TrajectoryResult` (a Log and a summary) out.

Steps (both modes):

1. Limits: robot file → overrides → defaults → margin (`dynid.trajectories.limits`). The
   start pose must lie inside the effective limits and hold still within the torque limits.
2. Base parameters of the robot for the chosen regressor options (random states, seeded).
3. `random_trajectories` random members of the class, each scaled to feasibility: the
   baseline. The best `starts` of them are the optimizer's starting points.
4. SLSQP within the evaluation budget (`dynid.trajectories.optimize`).
5. The result is sampled on the output grid, every sample checked against every effective
   limit with the nominal model (friction included), and — Fourier mode — certified by
   toppra's feasible set of the uniform time law. A violation shrinks the excursion
   (Fourier, or spline with a fixed duration) or slows the loop (spline), and the check
   repeats; if it cannot be met, `TrajectoryInfeasibleError`.
6. The summary: criterion value and the random baseline (same decimated evaluation),
   exact κ and rank of the base regressor over every output sample, limit usage, settings.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from dynid.pipeline.common.progress import track
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.dynamics.regressor import RegressorOptions
from dynid.pipeline.errors import DynidError, TrajectoryInfeasibleError
from dynid.pipeline.estimation.base_params import find_base_parameters
from dynid.pipeline.logs.log import Log
from dynid.pipeline.logs.records import LogRecord
from dynid.pipeline.model.robot import RobotModel
from dynid.trajectories.criterion import (
    Conditioning,
    CriterionKind,
    ExcitationCriterion,
    regressor_conditioning,
)
from dynid.trajectories.fourier import FourierPath, FourierTiming, FourierTrajectory
from dynid.trajectories.limits import (
    DEFAULT_ACCEL_TIME_S,
    LimitOverride,
    LimitUsage,
    ResolvedLimits,
    limit_usage,
    resolve_limits,
    violations,
)
from dynid.trajectories.optimize import Budget, OptimizationResult, minimize_multistart
from dynid.trajectories.problems import FourierProblem, SplineProblem
from dynid.trajectories.spline import SplineTrajectory
from dynid.trajectories.timing import toppra_path, uniform_speed_range

DEFAULT_BASE_FREQUENCY_HZ = 0.1
"""Base frequency when neither --duration nor --base-frequency is given (period 10 s)."""


def periods_filling(duration_s: float, ramp_fraction: float) -> int:
    """How many periods of the default base frequency fill `duration_s` with its two ramps (≥ 1).

    ``--duration`` alone asks for a long experiment, not for one period as long as it (an
    hour-long period has minute-long ramps and an arm that barely moves): the default period
    is repeated, stretched by less than half a period in all so the duration is exact.
    """
    return max(1, round(duration_s * DEFAULT_BASE_FREQUENCY_HZ - 2.0 * ramp_fraction))


DEFAULT_EVALUATIONS = {"fourier": 3000, "spline": 1200}
"""Default evaluation budget per mode (a spline evaluation runs toppra, so it costs more)."""

FINAL_ATTEMPTS = 12
"""How often the final check may shrink or slow the trajectory before giving up."""

TORQUE_CHUNK = 20_000
"""Samples per inverse-dynamics call on the output grid (bounds temporary memory)."""


class TrajectoryMode(enum.Enum):
    """The class of trajectories."""

    FOURIER = "fourier"
    SPLINE = "spline"


@dataclass(frozen=True, kw_only=True)
class TrajectoryConfig:
    """Every setting of `generate_trajectory` (all recorded in the summary).

    Timing (Fourier): the motion is a ramp of ``ramp_fraction`` periods, ``periods`` whole
    periods, and a ramp again: D = (K + 2 ρ) / f. Give ``duration_s`` or
    ``base_frequency_hz`` (or both, if they agree); with neither, f = 0.1 Hz.
    Timing (spline): K loops; with ``duration_s`` each loop lasts D / K (an error if the
    limits need longer), without it each loop is toppra's time-optimal one (smoothed).

    Attributes
    ----------
    mode : TrajectoryMode
    rate_hz : float
        Output sample rate (uniform grid).
    duration_s, base_frequency_hz : float or None
    periods : int
        K, number of periods (Fourier) or loops (spline).
    harmonics : int
        H, harmonics per joint (Fourier).
    ramp_fraction : float
        Ramp length in periods (Fourier).
    waypoints : int
        M, optimized waypoints of the closed spline (spline).
    start : tuple of float or None
        Rest pose (rad or m); None: the middle of the position limits.
    criterion : CriterionKind
    seed : int
    max_evaluations : int or None
        Evaluation budget (the deterministic stopping criterion); None: per-mode default.
    max_time_s : float or None
        Safety cap on the optimization's wall-clock time.
    starts : int
        Optimizer starts (the best random trajectories).
    random_trajectories : int
        Size of the random baseline.
    margin : float
        Fraction of every limit kept free.
    accel_time_s : float
        Default acceleration limit = velocity limit / accel_time_s.
    limit_overrides : tuple of LimitOverride
    regressor : RegressorOptions
        The regressor whose base parameters the trajectory must excite (use the options you
        will identify with).
    samples_per_period : int
        Decimated samples per period (or loop) for the criterion during optimization.
    """

    mode: TrajectoryMode = TrajectoryMode.FOURIER
    rate_hz: float = 1000.0
    duration_s: float | None = None
    base_frequency_hz: float | None = None
    periods: int = 1
    harmonics: int = 5
    ramp_fraction: float = 0.5
    waypoints: int = 4
    start: tuple[float, ...] | None = None
    criterion: CriterionKind = CriterionKind.COND
    seed: int = 0
    max_evaluations: int | None = None
    max_time_s: float | None = 45.0
    starts: int = 2
    random_trajectories: int = 20
    margin: float = 0.1
    accel_time_s: float = DEFAULT_ACCEL_TIME_S
    limit_overrides: tuple[LimitOverride, ...] = ()
    regressor: RegressorOptions = field(default_factory=RegressorOptions)
    samples_per_period: int = 256

    def __post_init__(self) -> None:
        checks = [
            (self.rate_hz > 0 and math.isfinite(self.rate_hz), f"rate must be positive, got {self.rate_hz}"),
            (self.periods >= 1, f"periods must be at least 1, got {self.periods}"),
            (self.harmonics >= 1, f"harmonics must be at least 1, got {self.harmonics}"),
            (self.ramp_fraction > 0, f"ramp fraction must be positive, got {self.ramp_fraction}"),
            (self.waypoints >= 1, f"waypoints must be at least 1, got {self.waypoints}"),
            (self.starts >= 1, f"starts must be at least 1, got {self.starts}"),
            (
                self.random_trajectories >= self.starts,
                "random trajectories must be at least the number of starts",
            ),
            (self.samples_per_period >= 16, "samples per period must be at least 16"),
            (
                self.duration_s is None or self.duration_s > 0,
                f"duration must be positive, got {self.duration_s}",
            ),
            (
                self.base_frequency_hz is None or self.base_frequency_hz > 0,
                f"base frequency must be positive, got {self.base_frequency_hz}",
            ),
            (self.max_evaluations is None or self.max_evaluations >= 1, "max evaluations must be at least 1"),
        ]
        for ok, message in checks:
            if not ok:
                raise DynidError(message)

    @property
    def evaluation_budget(self) -> int:
        """The evaluation budget in effect."""
        return (
            self.max_evaluations if self.max_evaluations is not None else DEFAULT_EVALUATIONS[self.mode.value]
        )

    def fourier_timing(self) -> FourierTiming:
        """Period, number of periods and ramp length from duration / base frequency.

        Raises
        ------
        DynidError
            Duration and base frequency are both given and disagree.
        """
        k, rho = self.periods, self.ramp_fraction
        if self.duration_s is not None:
            period = self.duration_s / (k + 2.0 * rho)
            if self.base_frequency_hz is not None and not math.isclose(
                period, 1.0 / self.base_frequency_hz, rel_tol=1e-9
            ):
                raise DynidError(
                    f"--duration {self.duration_s:g} s and --base-frequency {self.base_frequency_hz:g} Hz "
                    "disagree: "
                    f"with --periods {k} and ramps of {rho:g} period the duration is (K + 2·{rho:g}) / f = "
                    f"{(k + 2.0 * rho) / self.base_frequency_hz:g} s",
                    hint="Give only one of them",
                )
        else:
            period = 1.0 / (self.base_frequency_hz or DEFAULT_BASE_FREQUENCY_HZ)
        return FourierTiming(period_s=period, periods=k, ramp_s=rho * period)

    def to_dict(self) -> dict[str, Any]:
        """Every setting, JSON-ready."""
        return {
            "mode": self.mode.value,
            "rate_hz": self.rate_hz,
            "duration_s": self.duration_s,
            "base_frequency_hz": self.base_frequency_hz,
            "periods": self.periods,
            "harmonics": self.harmonics,
            "ramp_fraction": self.ramp_fraction,
            "waypoints": self.waypoints,
            "start": None if self.start is None else list(self.start),
            "criterion": self.criterion.value,
            "seed": self.seed,
            "max_evaluations": self.evaluation_budget,
            "max_time_s": self.max_time_s,
            "starts": self.starts,
            "random_trajectories": self.random_trajectories,
            "margin": self.margin,
            "accel_time_s": self.accel_time_s,
            "limit_overrides": [
                {
                    "kind": o.kind,
                    "joint": o.joint,
                    "value": list(o.value) if isinstance(o.value, tuple) else o.value,
                }
                for o in self.limit_overrides
            ],
            "regressor": self.regressor.to_dict(),
            "samples_per_period": self.samples_per_period,
        }


@dataclass(frozen=True)
class TrajectoryResult:
    """The generated trajectory and what is known about it.

    Attributes
    ----------
    log : Log
        t, q, q̇, q̈ on the uniform output grid (effort None); its record's sections are `summary`.
    summary : dict
        JSON-ready summary (see the CLI help for its keys).
    limits : ResolvedLimits
    usage : LimitUsage
        Against the nominal limits.
    conditioning : Conditioning
        Of the base regressor over every output sample.
    criterion_value : float
    random_values : tuple of float
        Criterion of each random feasible trajectory of the baseline.
    optimization : OptimizationResult
    trajectory : FourierTrajectory or SplineTrajectory
        The analytic trajectory the samples come from (evaluate it at any time).
    elapsed_s : float
        Wall-clock time (not in the summary, which must not depend on the machine).
    """

    log: Log
    summary: dict[str, Any]
    limits: ResolvedLimits
    usage: LimitUsage
    conditioning: Conditioning
    criterion_value: float
    random_values: tuple[float, ...]
    optimization: OptimizationResult
    trajectory: FourierTrajectory | SplineTrajectory
    elapsed_s: float


def output_times_ns(duration_s: float, rate_hz: float) -> np.ndarray:
    """Uniform grid k / rate from 0 through the first sample at or after `duration_s`, int64 ns."""
    n = math.ceil(duration_s * rate_hz - 1e-9) + 1
    k = np.arange(n, dtype=np.int64)
    step = 1e9 / rate_hz
    if float(step).is_integer():
        return k * np.int64(step)
    return np.round(k * step).astype(np.int64)


def _start_pose(model: RobotModel, config: TrajectoryConfig, limits: ResolvedLimits) -> np.ndarray:
    n = model.n_dof
    if config.start is None:
        q_start = limits.nominal.middle
    else:
        if len(config.start) != n:
            raise DynidError(
                f"--start has {len(config.start)} values but the robot has {n} joints",
                hint=f"Give {n} comma-separated values in joint order: {', '.join(model.joint_names)}",
            )
        q_start = np.asarray(config.start, dtype=float)
    eff = limits.effective
    if not np.all(np.isfinite(q_start)):
        raise DynidError("--start values must be finite numbers")
    outside = np.flatnonzero((q_start < eff.lower) | (q_start > eff.upper))
    if outside.size:
        j = int(outside[0])
        raise TrajectoryInfeasibleError(
            f"start pose of {model.joint_names[j]} ({q_start[j]:.6g}) is outside its usable range "
            f"[{eff.lower[j]:.6g}, {eff.upper[j]:.6g}] (limits with --margin {limits.margin:g})",
            hint="Choose a --start inside the limits or lower --margin",
        )
    tau = inverse_dynamics(model, q_start, np.zeros(n), np.zeros(n))[0]
    over = np.flatnonzero(np.abs(tau) > eff.effort)
    if over.size:
        j = int(over[0])
        raise TrajectoryInfeasibleError(
            f"holding the start pose needs {tau[j]:.4g} N·m at {model.joint_names[j]}, beyond its usable "
            f"effort limit {eff.effort[j]:.4g}",
            hint="Choose another --start or raise --effort-limit",
        )
    return q_start


def _states_and_torques(
    model: RobotModel, states: Any, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    q, qd, qdd = states(t)
    tau = np.empty_like(q)
    for start in range(0, t.shape[0], TORQUE_CHUNK):
        sl = slice(start, start + TORQUE_CHUNK)
        tau[sl] = inverse_dynamics(model, q[sl], qd[sl], qdd[sl])
    return q, qd, qdd, tau


def _worst_ratio(limits: Any, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, tau: np.ndarray) -> float:
    return limit_usage(limits, q, qd, qdd, tau).worst()


def _toppra_grid(timing: FourierTiming, harmonics: int) -> np.ndarray:
    """Gridpoints over one ramp–period–ramp: ≥ 40 per cycle of the highest harmonic."""
    end = 2.0 * timing.ramp_s + timing.period_s
    n = int(np.clip(math.ceil(end * harmonics / timing.period_s * 40.0), 200, 4000))
    return np.linspace(0.0, end, n + 1)


def _finalize_fourier(
    model: RobotModel, limits: ResolvedLimits, traj: FourierTrajectory, t: np.ndarray
) -> tuple[FourierTrajectory, tuple[np.ndarray, ...], dict[str, Any]]:
    eff = limits.effective
    grid = _toppra_grid(traj.timing, traj.harmonics)
    shrink = 1.0
    for _ in range(FINAL_ATTEMPTS):
        q, qd, qdd, tau = _states_and_torques(model, traj.states, t)
        found = violations(eff, q, qd, qdd, tau)
        if found:
            ratio = _worst_ratio(eff, q, qd, qdd, tau)
            factor = min(0.999, 1.0 / ratio) if ratio > 1 else 0.999
            shrink *= factor
            traj = traj.scaled(factor)
            continue
        path = FourierPath(traj)
        speed = uniform_speed_range(toppra_path(path, path.dof, (0.0, float(grid[-1]))), model, eff, grid)
        if speed.certifies(1.0):
            return (
                traj,
                (q, qd, qdd, tau),
                {
                    "certified_by": "toppra feasible sets of the uniform time law (s = t, ds/dt = 1)",
                    "uniform_speed_range": [speed.lowest, speed.highest],
                    "gridpoints": speed.n_gridpoints,
                    "excursion_shrink": shrink,
                },
            )
        factor = min(0.999, speed.highest) if speed.highest > 0 else 0.5
        shrink *= factor
        traj = traj.scaled(factor)
    raise TrajectoryInfeasibleError(
        "could not bring the optimized trajectory inside every limit",
        hint="Relax the limits or lower --harmonics",
    )


def _finalize_spline(
    problem: SplineProblem, waypoints: np.ndarray, rate_hz: float, duration_s: float | None
) -> tuple[SplineTrajectory, np.ndarray, tuple[np.ndarray, ...], dict[str, Any]]:
    model, eff = problem.model, problem.limits
    slowdown, shrink = 1.0, 1.0
    for _ in range(FINAL_ATTEMPTS):
        traj = problem.trajectory(problem.q_start + shrink * (waypoints - problem.q_start), slowdown=slowdown)
        t_ns = output_times_ns(traj.duration_s if duration_s is None else duration_s, rate_hz)
        q, qd, qdd, tau = _states_and_torques(model, traj.states, t_ns.astype(np.float64) * 1e-9)
        if not violations(eff, q, qd, qdd, tau):
            return (
                traj,
                t_ns,
                (q, qd, qdd, tau),
                {
                    "certified_by": "toppra time-optimal law (TOPPRA), smoothed, checked on every sample",
                    "time_optimal_loop_s": traj.law.law.duration_s,
                    "excursion_shrink": shrink,
                    "slowdown": traj.law.stretch,
                },
            )
        if duration_s is not None:
            # The loop already fills the requested time: make the path smaller instead.
            shrink *= 0.97
            continue
        use = limit_usage(eff, q, qd, qdd, tau)
        need = max(float(np.nanmax(use.velocity)), float(np.sqrt(max(np.nanmax(use.acceleration), 0.0))))
        if np.isfinite(use.effort).any():
            need = max(need, float(np.sqrt(np.nanmax(use.effort))))
        slowdown *= max(need, 1.0 + 1e-4) * (1.0 + 1e-4)
    raise TrajectoryInfeasibleError(
        "could not bring the optimized spline trajectory inside every limit",
        hint="Relax the limits or use fewer --waypoints",
    )


def _best_candidate(
    problem: FourierProblem | SplineProblem, criterion: ExcitationCriterion, result: OptimizationResult
) -> tuple[np.ndarray, bool]:
    """The best feasible point, or a near-feasible iterate pulled inside the limits if that is better."""
    best = problem.coefficients(result.x)
    best_objective = criterion.objective(problem.criterion_value(best))
    projected = False
    for z in result.near_feasible:
        try:
            candidate = problem.scale_to_feasible(problem.coefficients(z))
        except TrajectoryInfeasibleError:
            continue
        objective = criterion.objective(problem.criterion_value(candidate))
        if objective < best_objective:
            best, best_objective, projected = candidate, objective, True
    return best, projected


def generate_trajectory(model: RobotModel, config: TrajectoryConfig) -> TrajectoryResult:
    """Optimize an exciting trajectory of `model` within its limits.

    Parameters
    ----------
    model : RobotModel
        Nominal model: its limits bound the motion, its parameters give the torques.
    config : TrajectoryConfig

    Returns
    -------
    TrajectoryResult

    Raises
    ------
    TrajectoryInfeasibleError
        Start pose outside the limits, limits too tight for the duration, or no feasible
        trajectory of the class.
    DynidError
        Inconsistent settings (e.g. duration and base frequency disagree).
    """
    from threadpoolctl import threadpool_limits

    # The optimizer multiplies small matrices thousands of times: one BLAS thread is as fast
    # on a quiet machine, far faster when other jobs share the cores (make -j), and makes
    # the floating-point reductions, hence the output bytes, independent of the core count.
    with threadpool_limits(limits=1, user_api="blas"):
        return _generate(model, config)


def _generate(model: RobotModel, config: TrajectoryConfig) -> TrajectoryResult:
    t0 = time.monotonic()
    limits, q_start = _limits_and_start(model, config)
    rng_base, rng_random = np.random.default_rng(config.seed).spawn(2)
    base = find_base_parameters(model, config.regressor, rng=rng_base)
    criterion = ExcitationCriterion(model, config.regressor, base, config.criterion)
    problem = _problem(model, config, limits.effective, criterion, q_start)
    random_values, result = _optimize(problem, config, rng_random)
    best, projected = _best_candidate(problem, criterion, result)
    final = _finalize(model, config, limits, problem, q_start, best)
    q, qd, qdd, tau = final.arrays
    conditioning = regressor_conditioning(model, config.regressor, base, q, qd, qdd)
    if conditioning.rank < base.n_base:
        raise TrajectoryInfeasibleError(
            f"the limits are too tight for this duration: the best trajectory within them excites only "
            f"{conditioning.rank} of the {base.n_base} base parameters",
            hint="Raise --duration (or lower --base-frequency), relax the limits or lower --margin",
        )
    usage = limit_usage(limits.nominal, q, qd, qdd, tau)
    summary = _summary(
        model,
        config,
        limits,
        base.names,
        q_start,
        final.t_ns,
        conditioning,
        usage,
        final.value,
        random_values,
        result,
        projected,
        final.details,
        final.description,
        final.motion_s,
    )
    log = Log(
        t_ns=final.t_ns,
        joint_names=model.joint_names,
        position=q,
        velocity=qd,
        acceleration=qdd,
        source=f"dynid trajectory ({config.mode.value}) of {model.source or model.name}",
        record=LogRecord.from_document(summary),
    )
    return TrajectoryResult(
        log=log,
        summary=summary,
        limits=limits,
        usage=usage,
        conditioning=conditioning,
        criterion_value=final.value,
        random_values=tuple(float(v) for v in random_values),
        optimization=result,
        trajectory=final.trajectory,
        elapsed_s=time.monotonic() - t0,
    )


def _limits_and_start(model: RobotModel, config: TrajectoryConfig) -> tuple[ResolvedLimits, np.ndarray]:
    """The limits in effect (centred on the requested start when it is valid) and the start pose."""
    center = None if config.start is None else np.asarray(config.start, dtype=float)
    if center is not None and center.shape != (model.n_dof,):
        center = None  # reported by _start_pose with a clear message
    limits = resolve_limits(
        model, config.limit_overrides, margin=config.margin, accel_time_s=config.accel_time_s, center=center
    )
    return limits, _start_pose(model, config, limits)


def _problem(
    model: RobotModel,
    config: TrajectoryConfig,
    eff: Any,
    criterion: ExcitationCriterion,
    q_start: np.ndarray,
) -> FourierProblem | SplineProblem:
    """The optimization problem of the configured mode."""
    if config.mode is TrajectoryMode.FOURIER:
        return FourierProblem(
            model,
            eff,
            criterion,
            config.fourier_timing(),
            config.harmonics,
            q_start,
            samples_per_period=config.samples_per_period,
        )
    loop_s = None if config.duration_s is None else config.duration_s / config.periods
    return SplineProblem(
        model,
        eff,
        criterion,
        q_start,
        config.waypoints,
        loop_s=loop_s,
        loops=config.periods,
        samples_per_loop=config.samples_per_period,
    )


def _optimize(
    problem: FourierProblem | SplineProblem, config: TrajectoryConfig, rng: np.random.Generator
) -> tuple[list[float], OptimizationResult]:
    """The random baseline's criterion values, and the multistart search from its best points."""
    n_random = config.random_trajectories
    randoms = [
        problem.random_coefficients(rng)
        for _ in track(range(n_random), total=n_random, desc="random baseline")
    ]
    random_values = [problem.criterion_value(x) for x in randoms]
    order = np.argsort(random_values, kind="stable")
    starts = [problem.variables(randoms[k]) for k in order[: config.starts]]
    budget = Budget(config.evaluation_budget, config.max_time_s)
    result = minimize_multistart(
        problem.evaluate,
        starts,
        problem.bounds,
        budget,
        desc=f"trajectory ({config.mode.value})",
        step=1e-6 if config.mode is TrajectoryMode.FOURIER else 1e-5,
    )
    return random_values, result


@dataclass
class _Final:
    """The optimized trajectory brought inside every limit, sampled at the output rate."""

    trajectory: FourierTrajectory | SplineTrajectory
    t_ns: np.ndarray
    arrays: tuple[np.ndarray, ...]  # q, qd, qdd, tau
    details: dict[str, Any]
    value: float  # its criterion value
    description: dict[str, Any]
    motion_s: float


def _finalize(
    model: RobotModel,
    config: TrajectoryConfig,
    limits: ResolvedLimits,
    problem: FourierProblem | SplineProblem,
    q_start: np.ndarray,
    best: np.ndarray,
) -> _Final:
    """The best point as a trajectory inside every limit (`_finalize_fourier` or `_finalize_spline`)."""
    if isinstance(problem, FourierProblem):
        timing = problem.timing
        traj_f = FourierTrajectory(timing, q_start, best)
        t_ns = output_times_ns(timing.duration_s, config.rate_hz)
        traj_f, arrays, details = _finalize_fourier(model, limits, traj_f, t_ns.astype(np.float64) * 1e-9)
        value = problem.criterion_value(traj_f.coefficients)
        description = {"fourier": traj_f.to_dict(), "period_s": timing.period_s, "ramp_s": timing.ramp_s}
        return _Final(traj_f, t_ns, arrays, details, value, description, timing.duration_s)
    traj_s, t_ns, arrays, details = _finalize_spline(problem, best, config.rate_hz, config.duration_s)
    value = problem.criterion_of(traj_s)
    return _Final(traj_s, t_ns, arrays, details, value, {"spline": traj_s.to_dict()}, traj_s.duration_s)


def _summary(
    model: RobotModel,
    config: TrajectoryConfig,
    limits: ResolvedLimits,
    base_names: tuple[str, ...],
    q_start: np.ndarray,
    t_ns: np.ndarray,
    conditioning: Conditioning,
    usage: LimitUsage,
    final_value: float,
    random_values: list[float],
    result: OptimizationResult,
    projected: bool,
    details: dict[str, Any],
    description: dict[str, Any],
    motion_s: float,
) -> dict[str, Any]:
    """The JSON-ready summary (sidecar and --json); nothing in it depends on the machine's speed."""
    best_random = float(np.min(random_values))
    summary: dict[str, Any] = {
        "robot": model.name,
        "robot_file": model.source,
        "joint_names": list(model.joint_names),
        "mode": config.mode.value,
        "criterion": {
            "kind": config.criterion.value,
            "value": final_value,
            "random_best": best_random,
            "random_median": float(np.median(random_values)),
            "random_values": [float(v) for v in random_values],
            "improvement": _improvement(config.criterion, final_value, best_random),
            "evaluated_on": f"{config.samples_per_period} decimated samples per "
            + ("period (and its ramps), time-weighted" if config.mode is TrajectoryMode.FOURIER else "loop"),
            "random_baseline": f"{config.random_trajectories} random members of the class, each scaled "
            "toward the start pose until its decimated samples are within the limits",
        },
        "cond": conditioning.cond,
        "rank": conditioning.rank,
        "n_base_parameters": len(base_names),
        "base_parameters": list(base_names),
        "limit_usage": usage.to_dict(),
        "limits": {
            "nominal": limits.nominal.to_dict(),
            "effective": limits.effective.to_dict(),
            "margin": limits.margin,
            "defaults": list(limits.notes),
        },
        "start": q_start.tolist(),
        "duration_s": float(t_ns[-1]) * 1e-9,
        "motion_s": motion_s,
        "samples": int(t_ns.shape[0]),
        "seed": config.seed,
        "settings": config.to_dict(),
        "optimization": {
            "evaluations": result.n_evaluations,
            "stopped_by": result.stopped_by,
            "start_objectives": list(result.start_objectives),
            "result_from": "a near-feasible iterate scaled inside the limits"
            if projected
            else "the best feasible point evaluated",
        },
        "timing": details,
        "trajectory": description,
    }
    return summary


def _improvement(kind: CriterionKind, value: float, random_best: float) -> float:
    """How much better than the best random trajectory: κ ratio (cond) or value difference (logdet)."""
    if kind is CriterionKind.COND:
        return random_best / value if value > 0 else float("nan")
    return random_best - value
