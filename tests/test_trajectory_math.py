"""Unit tests of the trajectory building blocks against closed forms and independent computations."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.dynamics.regressor import RegressorOptions, regressor
from dynid.pipeline.errors import DynidError, TrajectoryInfeasibleError
from dynid.pipeline.estimation.base_params import find_base_parameters
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import Drive, Joint, JointKind, JointLimits, RobotModel
from dynid.trajectories.criterion import (
    CriterionKind,
    ExcitationCriterion,
    regressor_conditioning,
)
from dynid.trajectories.fourier import (
    FourierBasis,
    FourierPath,
    FourierTiming,
    FourierTrajectory,
    smootherstep,
)
from dynid.trajectories.limits import LimitOverride, resolve_limits, violations
from dynid.trajectories.optimize import Budget, minimize_multistart
from dynid.trajectories.spline import ClosedSplinePath
from dynid.trajectories.timing import (
    TimeLaw,
    make_constraints,
    time_optimal,
    toppra_path,
    uniform_speed_range,
)


def single_joint(
    *,
    inertia: float = 0.5,
    armature: float = 0.0,
    viscous: float = 0.0,
    velocity: float = 2.0,
    acceleration: float = 4.0,
    effort: float = np.inf,
) -> RobotModel:
    """One revolute joint about z, zero gravity: τ = (I_zz + I_a) q̈ + F_v q̇ exactly."""
    pi = np.array([1.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.1, 0.0, inertia])
    joint = Joint(
        "j",
        JointKind.REVOLUTE,
        -1,
        np.eye(4),
        np.array([0.0, 0.0, 1.0]),
        JointLimits(-3.0, 3.0, velocity, acceleration, effort),
    )
    return RobotModel(
        "one", (joint,), pi[None, :], (Drive(armature, viscous, 0.0, 0.0),), gravity=np.zeros(3)
    )


def sine_path(amplitude: float, period: float):
    """p(s) = A sin(2π s / P) on [0, P] as a toppra path, and its analytic derivative bounds."""

    def func(s, order=0):
        s = np.asarray(s, dtype=float)
        w = 2.0 * np.pi / period
        value = [np.sin(w * s), w * np.cos(w * s), -(w**2) * np.sin(w * s)][order]
        return (amplitude * value)[..., None]

    return toppra_path(func, 1, (0.0, period))


@pytest.fixture(scope="module")
def ur5(robots_dir):
    return load_robot(robots_dir / "ur5.urdf")


# --- smoothstep and the Fourier class ---------------------------------------------------------


def test_smootherstep_ends_and_derivatives():
    x = np.linspace(0.0, 1.0, 20001)
    s, ds, dds = smootherstep(x)
    assert (s[0], s[-1]) == (0.0, 1.0)
    assert ds[0] == ds[-1] == dds[0] == dds[-1] == 0.0
    h = x[1] - x[0]
    # Central differences of S: error ≤ h² max|S'''| / 6 with |S'''| ≤ 840 · 0.25 · 1.
    np.testing.assert_allclose(np.gradient(s, h)[1:-1], ds[1:-1], atol=h**2 * 210 / 6 * 1.01)
    np.testing.assert_allclose(np.gradient(ds, h)[1:-1], dds[1:-1], atol=h**2 * 5000 / 6)
    assert np.all(np.diff(s) >= -4e-16)
    assert s.min() >= 0.0
    assert s.max() <= 1.0


def _random_fourier(rng, n=3, h=4, periods=2):
    timing = FourierTiming(period_s=2.0, periods=periods, ramp_s=0.75)
    coefficients = rng.normal(size=(2 * h + 1, n)) * 0.3
    return FourierTrajectory(timing, rng.normal(size=n) * 0.2, coefficients)


def test_fourier_derivatives_match_finite_differences():
    rng = np.random.default_rng(1)
    traj = _random_fourier(rng)
    dt = 1e-5
    t = np.linspace(dt, traj.timing.duration_s - dt, 1777)
    q_plus, qd_plus, _ = traj.states(t + dt)
    q_minus, qd_minus, _ = traj.states(t - dt)
    _, qd, qdd = traj.states(t)
    # |q| ≲ 5 with harmonics up to 4·π rad/s: the third and fourth derivatives stay below ~1e4.
    np.testing.assert_allclose((q_plus - q_minus) / (2 * dt), qd, atol=1e4 * dt**2)
    np.testing.assert_allclose((qd_plus - qd_minus) / (2 * dt), qdd, atol=1e5 * dt**2)


def test_fourier_rest_ends_periodic_middle_and_continuous_junctions():
    rng = np.random.default_rng(2)
    traj = _random_fourier(rng)
    timing = traj.timing
    q, qd, qdd = traj.states(np.array([0.0, timing.duration_s, -1.0, timing.duration_s + 5.0]))
    np.testing.assert_array_equal(q, np.tile(traj.q_start, (4, 1)))
    np.testing.assert_array_equal(qd, 0.0)
    np.testing.assert_array_equal(qdd, 0.0)
    t = timing.ramp_s + np.linspace(0.0, timing.period_s, 101)
    for a, b in zip(traj.states(t), traj.states(t + timing.period_s), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    eps = 1e-9
    for junction in (timing.ramp_s, timing.duration_s - timing.ramp_s):
        before, after = traj.states(np.array([junction - eps])), traj.states(np.array([junction + eps]))
        for a, b in zip(before, after, strict=True):
            np.testing.assert_allclose(a, b, atol=1e-6)


def test_fourier_scaled_scales_the_excursion_exactly():
    rng = np.random.default_rng(3)
    traj = _random_fourier(rng)
    t = np.linspace(0, traj.timing.duration_s, 333)
    q, qd, qdd = traj.states(t)
    q2, qd2, qdd2 = traj.scaled(0.37).states(t)
    np.testing.assert_allclose(q2 - traj.q_start, 0.37 * (q - traj.q_start), atol=1e-14)
    np.testing.assert_allclose(qd2, 0.37 * qd, atol=1e-14)
    np.testing.assert_allclose(qdd2, 0.37 * qdd, atol=1e-13)


def test_fourier_basis_is_affine_in_the_coefficients():
    rng = np.random.default_rng(4)
    traj = _random_fourier(rng)
    t = np.linspace(0, traj.timing.duration_s, 50)
    basis = FourierBasis.at(traj.timing, traj.harmonics, t)
    other = rng.normal(size=traj.coefficients.shape)
    a = basis.states(traj.coefficients + other, traj.q_start)[1]
    b = basis.states(traj.coefficients, traj.q_start)[1] + basis.e1 @ other
    np.testing.assert_allclose(a, b, atol=1e-12)


def test_fourier_path_covers_one_period_with_both_ramps():
    rng = np.random.default_rng(5)
    traj = _random_fourier(rng, periods=3)
    path = FourierPath(traj)
    end = path.path_interval[1]
    assert end == pytest.approx(2 * traj.timing.ramp_s + traj.timing.period_s)
    # Ramp-out of the K-period trajectory equals the one-period path's ramp-out.
    shift = (traj.timing.periods - 1) * traj.timing.period_s
    s = np.linspace(end - traj.timing.ramp_s, end, 40)
    np.testing.assert_allclose(path(s, 1), traj.states(s + shift)[1], atol=1e-12)


# --- limits ------------------------------------------------------------------------------------


def test_resolve_limits_overrides_margin_and_defaults(ur5):
    overrides = (
        LimitOverride("velocity", None, 2.0),
        LimitOverride("velocity", "elbow_joint", 1.0),
        LimitOverride("position", "wrist_3_joint", (-1.0, 0.5)),
    )
    res = resolve_limits(ur5, overrides, margin=0.25)
    names = ur5.joint_names
    k = names.index("elbow_joint")
    assert res.nominal.velocity[k] == 1.0
    assert res.nominal.velocity[0] == 2.0
    np.testing.assert_allclose(res.effective.velocity, 0.75 * res.nominal.velocity)
    np.testing.assert_allclose(res.effective.effort, 0.75 * ur5.limit_array("effort"))
    w3 = names.index("wrist_3_joint")
    assert (res.effective.lower[w3], res.effective.upper[w3]) == pytest.approx((-0.8125, 0.3125))


def test_resolve_limits_default_acceleration_and_missing_velocity():
    model = single_joint(acceleration=np.inf, velocity=3.0)
    res = resolve_limits(model, margin=0.0, accel_time_s=0.5)
    assert res.nominal.acceleration[0] == pytest.approx(6.0)
    assert any("acceleration" in note for note in res.notes)
    with pytest.raises(TrajectoryInfeasibleError, match="no velocity limit"):
        resolve_limits(single_joint(velocity=np.inf))
    with pytest.raises(DynidError, match="does not have"):
        resolve_limits(model, (LimitOverride("effort", "nope", 1.0),))


def test_violations_finds_the_worst_sample_and_only_real_ones(ur5):
    lim = resolve_limits(ur5, margin=0.0).effective
    n = ur5.n_dof
    q = np.zeros((5, n))
    qd = np.zeros((5, n))
    qdd = np.zeros((5, n))
    tau = np.zeros((5, n))
    qd[3, 2] = -lim.velocity[2] * 1.01
    qd[1, 2] = lim.velocity[2] * 1.005
    q[4, 0] = lim.upper[0]  # exactly at the limit: allowed
    found = violations(lim, q, qd, qdd, tau)
    assert [(v.joint, v.kind, v.sample) for v in found] == [("elbow_joint", "velocity", 3)]
    assert violations(lim, q, np.zeros_like(qd), qdd, tau) == []


# --- toppra wrapper ----------------------------------------------------------------------------


def test_uniform_speed_range_matches_the_closed_form():
    amplitude, period = 0.8, 2.0
    path = sine_path(amplitude, period)
    grid = np.linspace(0.0, period, 401)  # contains the peaks of p' and p''
    w = 2 * np.pi / period
    model = single_joint(velocity=2.0, acceleration=4.0)
    lim = resolve_limits(model, margin=0.0).effective
    expected = min(2.0 / (amplitude * w), np.sqrt(4.0 / (amplitude * w**2)))
    speed = uniform_speed_range(path, model, lim, grid)
    assert speed.highest == pytest.approx(expected, rel=1e-6)
    assert speed.certifies(0.99 * expected)
    assert not speed.certifies(1.01 * expected)

    # Torque without friction: (I + I_a) |p''| ṡ² ≤ τ_max.
    model = single_joint(inertia=0.5, armature=0.1, velocity=50.0, acceleration=1e3, effort=3.0)
    lim = resolve_limits(model, margin=0.0).effective
    expected = np.sqrt(3.0 / (0.6 * amplitude * w**2))
    assert uniform_speed_range(path, model, lim, grid).highest == pytest.approx(expected, rel=1e-6)


def test_uniform_speed_range_is_exact_with_viscous_friction_at_the_certified_speed():
    amplitude, period, speed = 0.8, 2.0, 1.3
    path = sine_path(amplitude, period)
    grid = np.linspace(0.0, period, 401)
    model = single_joint(inertia=0.5, armature=0.1, viscous=0.4, velocity=50.0, acceleration=1e3, effort=3.0)
    lim = resolve_limits(model, margin=0.0).effective
    # At uniform speed ṡ*: τ(s) = 0.6 p''(s) x + 0.4 p'(s) ṡ*, |τ| ≤ 3 at every gridpoint, x = ṡ².
    p1, p2 = path(grid, 1)[:, 0], path(grid, 2)[:, 0]
    visc = 0.4 * p1 * speed
    with np.errstate(divide="ignore"):
        room = np.where(
            p2 > 0, (3.0 - visc) / (0.6 * p2), np.where(p2 < 0, (-3.0 - visc) / (0.6 * p2), np.inf)
        )
    expected = np.sqrt(room.min())
    got = uniform_speed_range(path, model, lim, grid, speed=speed).highest
    assert got == pytest.approx(expected, rel=1e-6)
    # The time-optimal constraints instead lower the limit by F_v·v, refused when that exceeds it.
    with pytest.raises(TrajectoryInfeasibleError, match="viscous friction"):
        time_optimal(path, model, lim, grid)


def test_time_optimal_straight_line_is_bang_coast_bang():
    v, a, length = 1.0, 2.0, 3.0

    def line(s, order=0):
        s = np.asarray(s, dtype=float)
        return [s, np.ones_like(s), np.zeros_like(s)][order][..., None]

    path = toppra_path(line, 1, (0.0, length))
    model = single_joint(velocity=v, acceleration=a)
    lim = resolve_limits(model, margin=0.0).effective
    law = time_optimal(path, model, lim, np.linspace(0.0, length, 2001))
    expected = length / v + v / a  # accelerate, cruise at v, decelerate
    assert law.duration_s == pytest.approx(expected, rel=2e-3)
    assert law.sd.max() <= v * (1 + 1e-9)
    assert np.abs(law.sdd).max() <= a * (1 + 1e-6)


def test_batched_torque_constraint_equals_toppras_own_loop(ur5):
    import toppra.constraint as tc

    lim = resolve_limits(ur5, margin=0.1).effective
    rng = np.random.default_rng(6)
    traj = FourierTrajectory(FourierTiming(4.0, 1, 1.0), np.zeros(6), rng.normal(size=(7, 6)) * 0.2)
    path = FourierPath(traj)
    wrapped = toppra_path(path, 6, (0.0, float(path.path_interval[1])))
    grid = np.linspace(0.0, float(path.path_interval[1]), 60)
    ours = make_constraints(ur5, lim)[-1]
    tau_max = ours.tau_lim[:, 1]
    # toppra's reference implementation: one inverse-dynamics call per gridpoint, same model.
    id_model = ours._id_model
    reference = tc.JointTorqueConstraint(
        lambda q, qd, qdd: inverse_dynamics(id_model, q, qd, qdd)[0],
        np.column_stack([-tau_max, tau_max]),
        ours.fs_coef,
        discretization_scheme=tc.DiscretizationType.Interpolation,
    )
    for a, b in zip(
        ours.compute_constraint_params(wrapped, grid),
        reference.compute_constraint_params(wrapped, grid),
        strict=True,
    ):
        if a is None:
            assert b is None
        else:
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-9)


def test_smoothed_time_law_is_consistent_and_bounded():
    s = np.linspace(0.0, 2.0, 101)
    sd = np.sqrt(np.clip(np.minimum(2 * 1.5 * s, 2 * 1.5 * (2.0 - s)), 0, 1.0))  # a trapezoid in ṡ
    law = TimeLaw.from_speeds(s, sd)
    smooth = law.smoothed(0.2)
    t = np.linspace(0.0, smooth.duration_s, 20001)
    st, sdt, sddt = smooth.states(t)
    h = t[1] - t[0]
    assert st[0] == pytest.approx(0.0, abs=1e-12)
    assert st[-1] == pytest.approx(2.0, abs=1e-12)
    assert sdt[0] == pytest.approx(0.0, abs=1e-12)
    assert sdt[-1] == pytest.approx(0.0, abs=1e-12)
    assert sddt[0] == pytest.approx(0.0, abs=1e-12)
    assert sddt[-1] == pytest.approx(0.0, abs=1e-12)
    # ds̃/dt is the derivative of s̃ (s̃'' bounded by max|s̈| = 1.5 gives the tolerance).
    np.testing.assert_allclose(np.gradient(st, h)[1:-1], sdt[1:-1], atol=1.5 * h)
    assert np.all(sdt >= 0)
    assert sdt.max() <= sd.max() + 1e-12
    assert np.abs(sddt).max() <= np.abs(law.sdd).max() + 1e-9
    # s̃'' is continuous: consecutive samples differ by at most (jump of s̈)·h / w.
    jump = 2 * np.abs(law.sdd).max()
    assert np.abs(np.diff(sddt)).max() <= jump * h / smooth.window_s * 1.01 + 1e-12
    # The law's integral is the integral of s.
    tt = np.linspace(-0.5, law.duration_s + 0.5, 40001)
    s_of_t = law.states(tt)[0]
    trapezoid = np.concatenate([[0.0], np.cumsum(0.5 * (s_of_t[1:] + s_of_t[:-1]) * np.diff(tt))])
    np.testing.assert_allclose(law.integral(tt) - law.integral(tt[:1]), trapezoid, atol=1e-6)


def test_closed_spline_path_closes_smoothly_through_its_waypoints():
    rng = np.random.default_rng(7)
    q_start = rng.normal(size=3)
    waypoints = rng.normal(size=(4, 3))
    path = ClosedSplinePath(q_start, waypoints)
    for order in (0, 1, 2):
        np.testing.assert_allclose(path(0.0, order), path(path.length, order), atol=1e-10)
    np.testing.assert_allclose(path(path.knots[1:-1]), waypoints, atol=1e-12)
    np.testing.assert_allclose(path(0.0), q_start, atol=1e-12)


# --- criterion ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ur5_criterion(ur5):
    opts = RegressorOptions()
    base = find_base_parameters(ur5, opts, rng=np.random.default_rng(0))
    return ExcitationCriterion(ur5, opts, base, CriterionKind.COND)


def _states(rng, n_samples, n):
    return (
        rng.uniform(-2, 2, (n_samples, n)),
        rng.uniform(-2, 2, (n_samples, n)),
        rng.uniform(-4, 4, (n_samples, n)),
    )


def test_cond_criterion_equals_svd_of_column_scaled_base_regressor(ur5_criterion, ur5):
    q, qd, qdd = _states(np.random.default_rng(8), 120, 6)
    w = regressor(ur5, q, qd, qdd, ur5_criterion.options)[:, list(ur5_criterion.base.independent)]
    expected = np.linalg.cond(w / np.linalg.norm(w, axis=0))
    assert ur5_criterion.evaluate(q, qd, qdd) == pytest.approx(expected, rel=1e-8)
    conditioning = regressor_conditioning(ur5, ur5_criterion.options, ur5_criterion.base, q, qd, qdd, chunk=7)
    assert conditioning.cond == pytest.approx(expected, rel=1e-9)
    assert conditioning.rank == ur5_criterion.base.n_base == np.linalg.matrix_rank(w)
    # Equal weights change nothing; the Gram form agrees with stacking duplicated samples.
    assert ur5_criterion.evaluate(q, qd, qdd, np.full(120, 3.0)) == pytest.approx(expected, rel=1e-8)
    weights = np.where(np.arange(120) < 60, 2.0, 1.0)
    doubled = [np.vstack([x, x[:60]]) for x in (q, qd, qdd)]
    assert ur5_criterion.evaluate(q, qd, qdd, weights) == pytest.approx(
        ur5_criterion.evaluate(*doubled), rel=1e-8
    )


def test_logdet_criterion_and_rank_deficiency(ur5_criterion, ur5):
    q, qd, qdd = _states(np.random.default_rng(9), 100, 6)
    crit = replace(ur5_criterion, kind=CriterionKind.LOGDET)
    w = regressor(ur5, q, qd, qdd, crit.options)[:, list(crit.base.independent)]
    ref = crit.base.column_rms[list(crit.base.independent)]
    phi = (w / ref).T @ (w / ref) / w.shape[0]
    _, logdet = np.linalg.slogdet(phi + 1e-6 * np.eye(phi.shape[0]))
    assert crit.evaluate(q, qd, qdd) == pytest.approx(-logdet / phi.shape[0], rel=1e-9)
    # A joint that never moves: its viscous column is zero, so the rank drops.
    qd[:, 5] = 0.0
    qdd[:, 5] = 0.0
    cond = regressor_conditioning(ur5, crit.options, crit.base, q, qd, qdd)
    assert cond.rank < cond.n_base
    assert cond.cond == np.inf
    assert ur5_criterion.evaluate(q, qd, qdd) == np.inf


@pytest.mark.parametrize(
    "options",
    [RegressorOptions(), RegressorOptions(friction=(), armature=False), RegressorOptions(coulomb_eps=0.05)],
)
def test_torque_from_the_regressor_equals_inverse_dynamics(ur5, options):
    model = ur5.with_drives(tuple(Drive(0.1 * k, 0.3, 0.5, -0.2) for k in range(6)))
    base = find_base_parameters(model, options, rng=np.random.default_rng(0))
    crit = ExcitationCriterion(model, options, base, CriterionKind.COND)
    q, qd, qdd = _states(np.random.default_rng(10), 50, 6)
    _, tau = crit.evaluate_with_torque(q, qd, qdd)
    np.testing.assert_allclose(tau, inverse_dynamics(model, q, qd, qdd), rtol=1e-12, atol=1e-10)


# --- optimizer ---------------------------------------------------------------------------------


def test_multistart_respects_constraints_budget_and_is_deterministic():
    calls = []

    def evaluate(x):
        calls.append(1)
        return float((x[0] - 2.0) ** 2 + (x[1] + 1.0) ** 2), np.array([1.0 - x[0], x[1] + 3.0])

    starts = [np.array([0.0, 0.0]), np.array([-1.0, 1.0])]
    bounds = [(-5.0, 5.0)] * 2
    res = minimize_multistart(evaluate, starts, bounds, Budget(200))
    np.testing.assert_allclose(res.x, [1.0, -1.0], atol=1e-5)
    assert res.n_evaluations == len(calls) <= 200
    again = minimize_multistart(evaluate, starts, bounds, Budget(200))
    np.testing.assert_array_equal(res.x, again.x)
    short = minimize_multistart(evaluate, starts, bounds, Budget(5))
    assert short.n_evaluations == 5
    assert short.stopped_by == "budget"
    assert 1.0 - short.x[0] >= 0  # the best *feasible* point, never an infeasible one
