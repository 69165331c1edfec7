"""Period averaging (`dynid.pipeline.signal.periods`) against a known periodic signal plus white noise.

Oracles: the mean of K periods of signal + N(0, σ²) noise is the signal plus N(0, σ²/K) noise, so
Σ (average − signal)² / (σ²/K) over N values is χ²(N) (mean N, standard deviation √(2N)); the spread
between the periods, Σ (x_k − mean)² over N(K − 1) degrees of freedom, estimates σ² the same way.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.errors import SignalError
from dynid.pipeline.logs.log import Log, write_log_csv
from dynid.pipeline.signal.differentiate import DifferentiationConfig, differentiate
from dynid.pipeline.signal.periods import average_periods
from helpers.logs import joint_names, write_urdf

NAMES = joint_names(2)
RATE = 250.0
T = 2.0
K = 6
RAMP = 0.5
SIGMA_Q = 1e-3
SIGMA_TAU = 0.05
CHI_Z = 5.0
"""χ² bounds at ±5 standard deviations: a correct implementation fails with probability < 1e-6."""


def _truth(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    w = 2 * np.pi / T
    q = np.column_stack([0.4 * np.sin(w * t) + 0.1 * np.sin(3 * w * t), 0.3 * np.cos(w * t)])
    tau = np.column_stack([2.0 * np.cos(w * t), -1.5 * np.sin(2 * w * t) + 0.5])
    return q, tau


def _log(seed: int, noise: bool = True) -> tuple[Log, np.ndarray]:
    t = np.arange(round((K * T + 2 * RAMP) * RATE) + 1) / RATE
    q, tau = _truth(t)
    rng = np.random.default_rng(seed)
    if noise:
        q = q + SIGMA_Q * rng.standard_normal(q.shape)
        tau = tau + SIGMA_TAU * rng.standard_normal(tau.shape)
    log = Log(t_ns=np.rint(t * 1e9).astype(np.int64), joint_names=NAMES, position=q, effort=tau)
    return log, t


def _chi2_ok(stat: float, dof: int) -> bool:
    return abs(stat - dof) <= CHI_Z * math.sqrt(2 * dof)


def test_average_divides_the_noise_variance_by_k_and_keeps_the_signal():
    log, _ = _log(seed=3)
    avg = average_periods([log], periods=K, period_s=T)
    n_p = avg.samples_per_period
    assert n_p == round(T * RATE)
    assert avg.record["start_s"] == pytest.approx(RAMP)  # centred: the ramps are equal
    m = avg.copies_each_side
    assert avg.log.n_samples == (2 * m + 1) * n_p
    # Every copy is the same averaged period.
    q = avg.log.position.reshape(2 * m + 1, n_p, 2)
    assert np.array_equal(q[0], q[-1])
    t_period = RAMP + np.arange(n_p) / avg.rate_hz
    q_true, tau_true = _truth(t_period)
    for got, true, sigma in ((q[0], q_true, SIGMA_Q), (avg.log.effort[:n_p], tau_true, SIGMA_TAU)):
        resid = got - true
        stat = float(np.sum(resid**2)) / (sigma**2 / K)
        assert _chi2_ok(stat, resid.size), (stat, resid.size)
        # Each averaged value within 5.5 σ/√K of the noise-free period (P(any beyond) < 1e-4 here).
        assert np.max(np.abs(resid)) <= 5.5 * sigma / math.sqrt(K)
    # The spread between periods estimates the single-sample σ (χ² with n_p(K−1) dof per joint).
    dof = n_p * (K - 1)
    for key, sigma in (("noise_std_position", SIGMA_Q), ("noise_std_effort", SIGMA_TAU)):
        for s in avg.record[key]:
            assert _chi2_ok(dof * s**2 / sigma**2, dof), (key, s)


def test_averaging_without_noise_is_exact():
    log, _ = _log(seed=0, noise=False)
    avg = average_periods([log], periods=K, period_s=T)
    n_p = avg.samples_per_period
    q_true, _ = _truth(RAMP + np.arange(n_p) / avg.rate_hz)
    np.testing.assert_allclose(avg.log.position[:n_p], q_true, atol=1e-13)


def test_differentiate_averages_then_gives_one_period_of_states():
    log, _ = _log(seed=0, noise=False)
    cfg = DifferentiationConfig(periods=K, period_s=T, cutoff_hz=10.0)
    states = differentiate(log, cfg)
    rec = states.record.sections["differentiate"]
    n_p = round(T * RATE)
    assert states.n_samples == n_p
    assert rec["periods"]["periods"] == K
    assert rec["periods"]["period_s"] == T
    assert rec["config"]["periods"] == K  # the config as given, for a replay
    # The periodic signal is filtered without edges: q̇ of the middle copy is the analytic one up to
    # the central difference, relative error (ω dt)²/6 at the 3rd harmonic, and the filter's gain
    # 1/(1 + (f/fc)^8) − 1 at 1.5 Hz (6e-8).
    t = (states.t_ns - states.t_ns[0]) * 1e-9 + RAMP
    w = 2 * np.pi / T
    qd0 = 0.4 * w * np.cos(w * t) + 0.3 * w * np.cos(3 * w * t)
    bound = 0.3 * 3 * w * (3 * w / RATE) ** 2 / 6 * 2 + 1e-6
    np.testing.assert_allclose(states.velocity[:, 0], qd0, atol=bound)


def test_log_shorter_than_k_periods_is_refused():
    log, _ = _log(seed=0)
    with pytest.raises(SignalError, match="does not hold 8 periods of 2 s"):
        differentiate(log, DifferentiationConfig(periods=8, period_s=T, cutoff_hz=10.0))
    with pytest.raises(SignalError, match="from 2 s"):
        average_periods([log], periods=K, period_s=T, start_s=2.0)


def test_cli_periods(tmp_path):
    log, _ = _log(seed=1)
    path = tmp_path / "log.csv"
    write_log_csv(path, log)
    robot = write_urdf(tmp_path / "r.urdf", NAMES)
    out = tmp_path / "s.csv"
    base = ["differentiate", str(robot), str(path), "-o", str(out), "--cutoff", "10"]
    res = CliRunner().invoke(cli, [*base, "--periods", str(K), "--period", str(T)])
    assert res.exit_code == 0, res.output
    side = json.loads((tmp_path / "s.csv.json").read_text())["differentiate"]
    assert side["periods"]["samples_per_period"] == round(T * RATE)
    assert side["n_output_samples"] == round(T * RATE)
    out.unlink()
    res = CliRunner().invoke(cli, [*base, "--periods", str(K)])
    assert res.exit_code == 2
    assert "needs the period" in res.stderr
    res = CliRunner().invoke(cli, [*base, "--periods", "9", "--period", str(T)])
    assert res.exit_code == 1
    assert "does not hold 9 periods" in res.stderr
    assert "Traceback" not in res.output
    assert not out.exists()
