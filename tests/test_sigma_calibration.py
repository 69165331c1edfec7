"""Honest σ: the filter's smear of a Coulomb step, the bias it leaves near reversals, and the
calibration of the 95 % intervals on closed loops (Monte-Carlo).

Oracles: the smear of a step is measured on scipy's own Butterworth and `sosfiltfilt` (not
dynid's filter code); the synthetic bias is made by filtering the true Coulomb torque with that
same scipy filter, which is what a sign friction looks like in a filtered torque; the closed
loops are `dynid simulate` runs whose true base parameters come from their truth files.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.signal
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.dynamics.regressor import RegressorOptions, parameter_vector
from dynid.pipeline.estimation.base_params import find_base_parameters
from dynid.pipeline.estimation.estimate import solve
from dynid.pipeline.estimation.model_file import read_model
from dynid.pipeline.estimation.rows import RowSelection
from dynid.pipeline.estimation.stack import StackBuilder
from dynid.pipeline.logs.log import Log
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.signal.differentiate import DifferentiationConfig, make_plan
from helpers.identify import sines, with_friction

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"


def _scipy_smear_s(order: int, cutoff_hz: float, rate_hz: float, error: float) -> float:
    """Time from a step beyond which scipy's zero-phase Butterworth output stays within error·height."""
    sos = scipy.signal.butter(order, cutoff_hz, fs=rate_hz, output="sos")
    half = int(20 * rate_hz / cutoff_hz)
    step = np.r_[-np.ones(half), np.ones(half)]
    far = np.flatnonzero(np.abs(scipy.signal.sosfiltfilt(sos, step) - step) > 2 * error)
    return float(max(half - far[0], far[-1] - half + 1)) / rate_hz


@pytest.mark.parametrize(
    ("order", "cutoff_hz", "rate_hz"), [(4, 10.0, 1000.0), (4, 30.0, 500.0), (2, 5.0, 200.0)]
)
def test_step_smear_is_the_filtered_step_settling_time(order, cutoff_hz, rate_hz):
    config = DifferentiationConfig(cutoff_hz=cutoff_hz, order=order)
    plan = make_plan(config, 1e9 / rate_hz)
    smear = plan.step_smear_s(2)
    expected = _scipy_smear_s(order, cutoff_hz, rate_hz, 0.01)
    np.testing.assert_allclose(smear, expected, atol=1.0 / rate_hz)
    if order == 4:  # the rule of thumb the docs give
        assert 1.1 < smear[0] * cutoff_hz < 1.4


def _fit_with_smeared_coulomb(smear_coulomb: bool, seed: int):
    """A 3R arm's states at 1 kHz; τ = inverse dynamics with sign Coulomb friction whose step is
    seen through a 20 Hz zero-phase filter (as the filtered torque of a real sign friction)."""
    model = with_friction(load_robot(ROBOTS / "articulated_3r.toml"))
    rate, cutoff = 1000.0, 20.0
    t, q, qd, qdd = sines(model, 40.0, rate, seed=seed, f0_hz=0.2)
    tau = inverse_dynamics(model, q, qd, qdd)
    if smear_coulomb:
        sos = scipy.signal.butter(4, cutoff, fs=rate, output="sos")
        fc = model.drive_array()[:, 2]
        sign = np.sign(qd)
        tau = tau + fc * (scipy.signal.sosfiltfilt(sos, sign, axis=0) - sign)
    rng = np.random.default_rng(seed + 100)
    noise_std = 0.002 * np.abs(tau).max(axis=0)
    tau = tau + noise_std * rng.standard_normal(tau.shape)
    options = RegressorOptions()
    base = find_base_parameters(model, options, rng=np.random.default_rng(0))
    builder = StackBuilder(model, options, base, rows=RowSelection())
    builder.set_filter_smear(np.full(model.n_dof, _scipy_smear_s(4, cutoff, rate, 0.01)))
    builder.add(Log(np.round(t * 1e9).astype(np.int64), model.joint_names, q, qd, qdd, tau))
    stack = builder.finish()
    estimate = solve(stack)
    truth = (base.combination @ parameter_vector(model, options))[list(estimate.columns)]
    return estimate, truth, noise_std


def test_the_reversal_bias_covers_a_smeared_coulomb_step():
    estimate, truth, _noise = _fit_with_smeared_coulomb(True, seed=1)
    assert estimate.reversal_bias is not None
    z = (estimate.values - truth) / estimate.std
    noise_only = np.sqrt(np.clip(estimate.std**2 - estimate.reversal_bias**2, 0.0, None))
    z_noise = (estimate.values - truth) / noise_only
    friction = [k for k, name in enumerate(estimate.names) if name.endswith((".Fc", ".Fv"))]
    # The smear biases friction by many noise σ; the reported σ holds it.
    assert np.max(np.abs(z_noise[friction])) > 4.0
    assert np.max(np.abs(z[friction])) < 2.5
    assert np.mean(np.abs(z) < 1.96) >= 0.9


def test_the_joint_noise_is_measured_away_from_reversals():
    estimate, _truth, noise_std = _fit_with_smeared_coulomb(True, seed=1)
    # The smeared step is a misfit on the rows near reversals, not noise: the joints' σ (the WLS
    # weights and the noise term) is the injected noise, while the RMS over every row is not.
    np.testing.assert_allclose(estimate.joint_sigma, noise_std, rtol=0.1)
    assert np.max(estimate.residual_rms / noise_std) > 1.5


def test_without_a_smear_the_reversal_bias_stays_small():
    estimate, _truth, _noise = _fit_with_smeared_coulomb(False, seed=2)
    assert estimate.reversal_bias is not None
    noise_only = np.sqrt(np.clip(estimate.std**2 - estimate.reversal_bias**2, 0.0, None))
    # No bias: each parameter's Hausman statistic is χ²₁, so its 5 % test counts a bias for about
    # one parameter in twenty (more than one in five: 5 or more of 25, probability < 1 %).
    counted = estimate.reversal_bias != 0
    assert np.mean(counted) <= 0.2, f"{counted.sum()} of {counted.size}"
    assert np.median(estimate.std / noise_only) < 1.1


@pytest.fixture(scope="module")
def closed_loops(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Eight closed-loop runs of the 3R arm (own ±10 % truth and noise each, near-sign Coulomb)."""
    out = tmp_path_factory.mktemp("calibration")
    robot = str(ROBOTS / "articulated_3r.toml")
    runner = CliRunner()
    traj = out / "traj.csv"
    res = runner.invoke(cli, ["-q", "trajectory", robot, "-o", str(traj), "--duration", "30", "--seed", "1"])
    assert res.exit_code == 0, res.output
    args = ["-q", "simulate", robot, str(traj), "-o", str(out / "run.mcap"), "--runs", "8", "--seed", "3"]
    res = runner.invoke(cli, [*args, "--perturb", "10", "--coulomb-eps", "0.001"])
    assert res.exit_code == 0, res.output
    models = []
    for k in range(8):
        log = out / f"run_{k:03d}.mcap"
        fit = ["-q", "identify", robot, str(log), "-o", str(out / f"id{k}"), "--states", "none"]
        res = runner.invoke(cli, fit)
        assert res.exit_code == 0, res.output
        models.append(out / f"id{k}")
    return models


def _z_scores(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    """(z with the reported σ, z with the white-residual σ) of a fit against its run's truth."""
    model = read_model(folder / "model.json")
    run = folder.parent / f"run_{int(folder.name[2:]):03d}.truth.json"
    truth = json.loads(run.read_text())["parameters"]
    pi = np.array([truth.get(c, 0.0) for c in model.base.column_names])
    error = model.values - (model.base.combination @ pi)[list(model.columns)]
    assert model.estimation.reversal_bias is not None
    return error / model.std, error / model.estimation.std_white


def _pooled(closed_loops: list[Path]) -> tuple[np.ndarray, np.ndarray]:
    reported, white = zip(*map(_z_scores, closed_loops), strict=True)
    return np.concatenate(reported), np.concatenate(white)


def test_intervals_are_calibrated_on_closed_loops(closed_loops):
    z, _ = _pooled(closed_loops)
    coverage, median = float(np.mean(np.abs(z) < 1.96)), float(np.median(np.abs(z)))
    # Calibrated: 95 % intervals hold 85–99 % of the truths and |z| is typically 0.67 (not 0.2:
    # merely wide intervals would pass a coverage test alone).
    assert 0.85 <= coverage <= 0.99, f"coverage {coverage:.3f}"
    assert 0.4 <= median <= 1.0, f"median |z| {median:.2f}"


def test_the_white_residual_sigma_would_not_be_calibrated(closed_loops):
    """The check above can fail: the textbook σ (white residuals) misses most truths."""
    _, white = _pooled(closed_loops)
    assert float(np.mean(np.abs(white) < 1.96)) < 0.8
