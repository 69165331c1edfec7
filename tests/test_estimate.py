"""OLS/WLS estimates, uncertainty and metrics against known truth and explicit linear algebra."""

from __future__ import annotations

import numpy as np
import pytest
from dynid.pipeline.dynamics.regressor import RegressorOptions, parameter_vector, regressor
from dynid.pipeline.errors import RankDeficientError
from dynid.pipeline.estimation.base_params import find_base_parameters
from dynid.pipeline.estimation.estimate import Weighting, correlation_time, name_list, quality_flag, solve
from dynid.pipeline.estimation.stack import stack_log
from dynid.pipeline.model.load import load_robot
from helpers.identify import state_log, with_friction

OPTS = RegressorOptions(friction=("viscous", "coulomb", "offset"), armature=True)


def _setup(robots_dir, name):
    model = with_friction(load_robot(robots_dir / name))
    base = find_base_parameters(model, OPTS, rng=np.random.default_rng(0))
    truth = base.base_values(parameter_vector(model, OPTS))
    return model, base, truth


@pytest.mark.parametrize("robot", ["planar_2r.toml", "articulated_3r.toml", "ur5.urdf"])
@pytest.mark.parametrize("weighting", list(Weighting))
def test_noise_free_data_recover_the_base_parameters(robots_dir, robot, weighting):
    model, base, truth = _setup(robots_dir, robot)
    est = solve(stack_log(model, state_log(model, 20.0, 100.0), OPTS, base), weighting=weighting)
    assert np.abs(est.values - truth).max() <= 1e-8 * np.abs(truth).max()
    assert est.relative_error < 1e-10


@pytest.mark.parametrize("robot", ["planar_2r.toml", "articulated_3r.toml"])
def test_wls_estimates_cover_the_truth_within_3_sigma(robots_dir, robot):
    model, base, truth = _setup(robots_dir, robot)
    inside = []
    for seed in range(20):
        sigma = np.linspace(0.02, 0.2, model.n_dof)  # per-joint noise levels differ: WLS matters
        log = state_log(model, 10.0, 100.0, seed=seed % 4, noise=sigma, noise_seed=100 + seed)
        est = solve(stack_log(model, log, OPTS, base))
        inside.extend(np.abs(est.values - truth) <= 3 * est.std)
        np.testing.assert_allclose(est.joint_sigma, sigma, rtol=0.15)
    assert np.mean(inside) >= 0.95


def test_correlated_noise_is_reported_honestly(robots_dir):
    # AR(1) torque noise (φ = 0.9, integrated autocorrelation time (1+φ)/(1-φ) = 19 samples):
    # the white-residual σ is far too small; the reported σ accounts for the correlation.
    model, base, truth = _setup(robots_dir, "planar_2r.toml")
    phi = 0.9
    z_white, z_rep, taus = [], [], []
    for seed in range(12):
        log = state_log(model, 20.0, 100.0, seed=seed % 3)
        rng = np.random.default_rng(seed)
        white = rng.normal(size=log.effort.shape) * 0.1
        noise = np.zeros_like(white)
        for k in range(1, white.shape[0]):
            noise[k] = phi * noise[k - 1] + np.sqrt(1 - phi**2) * white[k]
        est = solve(stack_log(model, log.replace(effort=log.effort + noise), OPTS, base))
        z_white.extend((est.values - truth) / est.std_white)
        z_rep.extend((est.values - truth) / est.std)
        taus.extend(est.residual_tau)
    assert np.median(taus) == pytest.approx((1 + phi) / (1 - phi), rel=0.3)
    assert np.mean(np.abs(z_white) <= 3) < 0.8
    assert np.mean(np.abs(z_rep) <= 3) >= 0.9


def test_unit_weights_equal_ols(robots_dir):
    model, base, _ = _setup(robots_dir, "articulated_3r.toml")
    stack = stack_log(model, state_log(model, 10.0, 100.0, noise=0.05), OPTS, base)
    ols = solve(stack, weighting=Weighting.NONE)
    unit = solve(stack, weights=np.ones(model.n_dof))
    np.testing.assert_allclose(unit.values, ols.values, rtol=0, atol=1e-12 * np.abs(ols.values).max())
    np.testing.assert_allclose(unit.covariance, ols.covariance, rtol=1e-10)
    np.testing.assert_array_equal(ols.values, ols.ols_values)


def test_metrics_match_explicit_linear_algebra(robots_dir):
    model, base, _ = _setup(robots_dir, "articulated_3r.toml")
    sigma = np.array([0.02, 0.1, 0.3])
    log = state_log(model, 10.0, 100.0, noise=sigma)
    est = solve(stack_log(model, log, OPTS, base))
    n, r = model.n_dof, base.n_base
    yb = regressor(model, log.position, log.velocity, log.acceleration, OPTS)[:, list(base.independent)]
    u = log.effort.reshape(-1)
    # Gautier's weights from explicit OLS residuals.
    beta_ols = np.linalg.lstsq(yb, u, rcond=None)[0]
    res = (u - yb @ beta_ols).reshape(-1, n)
    sig = np.sqrt((res**2).sum(axis=0) / (log.n_samples - r))
    np.testing.assert_allclose(est.joint_sigma, sig, rtol=1e-9)
    w = np.tile(1.0 / sig, log.n_samples)
    yw, uw = yb * w[:, None], u * w
    beta = np.linalg.lstsq(yw, uw, rcond=None)[0]
    np.testing.assert_allclose(est.values, beta, rtol=0, atol=1e-10 * np.abs(beta).max())
    np.testing.assert_allclose(est.std_white, np.sqrt(np.diag(np.linalg.inv(yw.T @ yw))), rtol=1e-8)
    sv = np.linalg.svd(yw, compute_uv=False)
    assert est.cond == pytest.approx(sv[0] / sv[-1], rel=1e-8)
    assert est.sv_min == pytest.approx(sv[-1], rel=1e-8)
    assert est.cond_scaled == pytest.approx(np.linalg.cond(yw / np.linalg.norm(yw, axis=0)), rel=1e-8)
    e = (u - yb @ beta).reshape(-1, n)
    np.testing.assert_allclose(est.residual_rms, np.sqrt((e**2).mean(axis=0)), rtol=1e-9)
    np.testing.assert_allclose(
        est.relative_rms, np.linalg.norm(e, axis=0) / np.linalg.norm(log.effort, axis=0), rtol=1e-9
    )
    assert est.relative_error == pytest.approx(np.linalg.norm(e) / np.linalg.norm(u), rel=1e-9)
    cov = est.covariance
    np.testing.assert_array_equal(cov, cov.T)
    assert np.linalg.eigvalsh(cov).min() > 0


def test_a_joint_that_never_moves_is_named(robots_dir):
    model, base, _ = _setup(robots_dir, "articulated_3r.toml")
    log = state_log(model, 10.0, 100.0, noise=0.01)
    q = log.position.copy()
    q[:, 2] = 0.3
    qd, qdd = log.velocity.copy(), log.acceleration.copy()
    qd[:, 2] = 0.0
    qdd[:, 2] = 0.0
    still = log.replace(position=q, velocity=qd, acceleration=qdd)
    stack = stack_log(model, still, OPTS, base)
    j = model.joint_names[2]
    with pytest.raises(RankDeficientError, match=rf"{j} never move") as info:
        solve(stack)
    assert f"{j}.Fv" in str(info.value)
    assert f"{j}.Fc" in str(info.value)
    est = solve(stack, allow_rank_deficient=True)
    assert f"{j}.Fv" in est.dropped
    assert f"{j}.Fv" not in est.names
    assert len(est.names) + len(est.dropped) == base.n_base


def _one_way_stack(robots_dir, *, still_joint: int | None = None):
    """planar_2r with joint2 turning one way only (q̇₂ > 0 throughout), optionally a joint locked."""
    model, base, _ = _setup(robots_dir, "planar_2r.toml")
    t = np.arange(0, 10, 0.01)
    log = state_log(model, 10.0, 100.0)
    q = log.position.copy()
    qd, qdd = log.velocity.copy(), log.acceleration.copy()
    q[:, 1] = -2.0 + 0.3 * t + 0.05 * np.sin(t)
    qd[:, 1] = 0.3 + 0.05 * np.cos(t)
    qdd[:, 1] = -0.05 * np.sin(t)
    if still_joint is not None:
        q[:, still_joint], qd[:, still_joint], qdd[:, still_joint] = 0.3, 0.0, 0.0
    from dynid.pipeline.dynamics.equations import inverse_dynamics

    tau = inverse_dynamics(model, q, qd, qdd)
    return stack_log(model, log.replace(position=q, velocity=qd, acceleration=qdd, effort=tau), OPTS, base)


def test_one_way_motion_leaves_the_offset_column_out(robots_dir):
    # sign(q̇₂) = 1 on every row: the Coulomb and offset columns coincide, the offset one goes.
    stack = _one_way_stack(robots_dir)
    est = solve(stack, source="run.csv")
    assert est.dropped == ("joint2.Fo",)
    assert "joint2.Fc" in est.names
    assert est.data_rank.refused == ()
    assert est.data_rank.problem == ""
    (reason,) = est.data_rank.reasons
    assert reason.startswith("joint2 moves in one direction only")
    assert "left out joint2.Fo" in reason
    # Noise-free torques: the merged Coulomb term reproduces them exactly.
    assert est.relative_error < 1e-8


def test_one_way_motion_still_refuses_unexcited_inertial_parameters(robots_dir):
    # joint1 locked as well: its inertial parameters are lost, which stays a refusal.
    stack = _one_way_stack(robots_dir, still_joint=0)
    with pytest.raises(RankDeficientError) as info:
        solve(stack, source="run.csv")
    message = str(info.value)
    assert message.startswith("run.csv: the log does not excite")
    assert "joint1 never moves" in message
    assert "joint2.Fo" not in message
    est = solve(stack, allow_rank_deficient=True)
    assert "joint2.Fo" in est.dropped
    assert len(est.data_rank.reasons) == 2
    assert est.data_rank.reasons[1].startswith("joint2 moves in one direction only")


def test_too_few_samples(robots_dir):
    model, base, _ = _setup(robots_dir, "ur5.urdf")
    log = state_log(model, 0.05, 100.0)
    with pytest.raises(RankDeficientError, match="equations"):
        solve(stack_log(model, log, OPTS, base))


def test_correlation_time_of_known_processes():
    rng = np.random.default_rng(0)
    white = rng.normal(size=(400, 256))
    assert correlation_time(white, 128) == pytest.approx(1.0, abs=0.1)
    phi = 0.8
    x = np.zeros_like(white)
    for k in range(1, 256):
        x[:, k] = phi * x[:, k - 1] + white[:, k]
    assert correlation_time(x[:, 20:], 118) == pytest.approx((1 + phi) / (1 - phi), rel=0.15)


@pytest.mark.parametrize(
    ("pct", "flag"),
    [(5.0, "ok"), (10.0, "ok"), (10.1, "caution"), (30.0, "caution"), (30.1, "poor"), (float("inf"), "poor")],
)
def test_flags(pct, flag):
    assert quality_flag(pct) == flag


def test_long_name_lists_are_abbreviated():
    names = [f"joint{k}.Fv" for k in range(1, 31)]
    short = name_list(names[:3])
    assert short == "joint1.Fv, joint2.Fv, joint3.Fv"
    text = name_list(names)
    shown = text.split(" and ")[0].split(", ")
    assert shown == names[: len(shown)]
    assert text.endswith(f" and {30 - len(shown)} more")
    assert len(text) <= 110


def test_one_conditioning_routine_for_solve_and_trajectory():
    """κ of W and of W D from a factor R (RᵀR = WᵀW); the rank follows numpy.linalg.matrix_rank."""
    from dynid.pipeline.estimation.estimate import conditioning

    rng = np.random.default_rng(0)
    w = rng.normal(size=(40, 3)) * np.array([1.0, 100.0, 0.01])
    r_factor = np.linalg.qr(w, mode="r")
    c = conditioning(r_factor, 40)
    d = w / np.linalg.norm(w, axis=0)
    assert c.cond == pytest.approx(np.linalg.cond(d), rel=1e-10)
    assert c.cond_unscaled == pytest.approx(np.linalg.cond(w), rel=1e-10)
    assert c.rank == np.linalg.matrix_rank(d) == 3
    # A dependent column: rank 2 and κ = inf, by the same rule.
    w2 = np.column_stack([w[:, 0], w[:, 1], 2.0 * w[:, 0]])
    c2 = conditioning(np.linalg.qr(w2, mode="r"), 40)
    assert c2.rank == np.linalg.matrix_rank(w2 / np.linalg.norm(w2, axis=0)) == 2
    assert c2.cond == np.inf
    assert c2.cond_unscaled == np.inf
