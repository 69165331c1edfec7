"""IDIM-IV (`dynid.pipeline.estimation.iv`, `identify --estimator iv`) against known truth.

Oracles: (1) an errors-in-variables regression whose regressor noise is correlated with the
torque noise — least squares is biased by a closed form, the IV estimate with noise-free
instruments is consistent and its true value lies within the IV σ; (2) a simulated closed-loop
experiment (`dynid simulate`, known true base parameters): the IV estimate recovers them within
their σ, and on noise-free data it equals least squares.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.estimation.iv import IVSums, iterate_iv, iv_solve

ROBOT = "sample_data/robots/planar_2r.toml"
Z_MAX = 4.0
"""|β̂ − β| ≤ 4σ for every parameter: a correct estimator fails with probability < 1e-3 on ~12."""


def _sums(z: np.ndarray, y: np.ndarray, tau: np.ndarray) -> IVSums:
    return IVSums(
        zy=(z.T @ y)[None],
        zz=(z.T @ z)[None],
        yy=(y.T @ y)[None],
        zt=(z.T @ tau)[None],
        yt=(y.T @ tau)[None],
        tt=np.array([tau @ tau]),
        rows=np.array([tau.size]),
    )


def test_iv_is_consistent_where_least_squares_is_biased():
    rng = np.random.default_rng(7)
    m, beta = 20_000, np.array([1.5, -0.7])
    x = np.column_stack([np.sin(np.linspace(0, 40, m)), np.cos(np.linspace(0, 23, m))])
    e = rng.standard_normal(m)
    # Regressor noise correlated with the torque noise (feedback): E[yᵀe] ≠ 0.
    y = x + 0.3 * np.column_stack([e, e])
    tau = x @ beta + 0.2 * e
    est = iv_solve(_sums(x, y, tau), np.ones(1))
    z = np.abs(est.values - beta) / est.std
    assert np.all(z <= Z_MAX), z
    # The IV residual τ − Yβ = 0.2e − 0.3e(β₁ + β₂) has σ = |0.2 − 0.3·0.8| = 0.04.
    assert est.residual_rms[0] == pytest.approx(0.04, rel=0.05)
    ls, *_ = np.linalg.lstsq(y, tau, rcond=None)
    assert np.max(np.abs(ls - beta) / est.std) > 10 * Z_MAX


def test_iteration_stops_at_the_fixed_point():
    rng = np.random.default_rng(1)
    x = rng.standard_normal((500, 3))
    tau = x @ np.array([1.0, 2.0, 3.0])
    calls = []

    def sums_of(b):
        calls.append(b)
        return _sums(x, x, tau)

    res = iterate_iv(np.array([0.9, 2.1, 3.0]), np.ones(1), sums_of, max_iterations=5, rtol=1e-6)
    assert res.converged
    assert res.iterations == 2
    assert len(calls) == 2
    np.testing.assert_allclose(res.estimate.values, [1.0, 2.0, 3.0], rtol=1e-12)


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    root = tmp_path_factory.mktemp("iv")
    run = CliRunner()
    traj = root / "traj.csv"
    res = run.invoke(
        cli,
        [
            "trajectory",
            ROBOT,
            "-o",
            str(traj),
            "--duration",
            "4",
            "--rate",
            "250",
            "--max-evals",
            "60",
            "--random",
            "3",
            "--starts",
            "1",
        ],
    )
    assert res.exit_code == 0, res.output
    logs = {}
    for name, extra in (
        ("noisy", ["--torque-noise", "2%"]),
        ("clean", ["--torque-noise", "0", "--encoder-bits", "0"]),
    ):
        log = root / f"{name}.csv"
        res = run.invoke(
            cli,
            [
                "simulate",
                ROBOT,
                str(traj),
                "-o",
                str(log),
                "--perturb",
                "10",
                "--control-rate",
                "250",
                *extra,
            ],
        )
        assert res.exit_code == 0, res.output
        logs[name] = log
    return root, traj, logs


def _identify(root, log, name, *extra):
    out = root / name
    res = CliRunner().invoke(
        cli, ["identify", ROBOT, str(log), "-o", str(out), "--coulomb", "tanh:0.01", *extra]
    )
    assert res.exit_code == 0, res.output
    return res, json.loads((out / "model.json").read_text())


def _values(doc):
    return {p["name"]: (p["value"], p["std"]) for p in doc["parameters"]}


def test_iv_recovers_the_true_base_parameters(experiment):
    root, traj, logs = experiment
    iv_args = ("--estimator", "iv", "--reference", str(traj), "--control-rate", "250")
    res, doc = _identify(root, logs["noisy"], "iv", *iv_args)
    assert "estimator iv:" in res.stderr
    assert doc["estimation"]["iv"]["estimator"] == "iv"
    assert doc["estimation"]["iv"]["iterations"] >= 1
    # The same truth (same perturbation seed) without noise: what is left there is the
    # deterministic floor of the 250 Hz discretization and filters, not noise.
    _, clean = _identify(root, logs["clean"], "iv_floor", *iv_args)
    truth = json.loads(logs["noisy"].with_name("noisy.truth.json").read_text())["base_parameters"]["values"]
    assert (
        truth
        == json.loads(logs["clean"].with_name("clean.truth.json").read_text())["base_parameters"]["values"]
    )
    est, floor = _values(doc), _values(clean)
    shared = [k for k in truth if k in est]
    assert len(shared) >= 10
    for k in shared:
        bound = Z_MAX * est[k][1] + abs(floor[k][0] - truth[k])
        assert abs(est[k][0] - truth[k]) <= bound, (k, est[k], truth[k], bound)


def test_iv_equals_least_squares_without_noise(experiment):
    root, traj, logs = experiment
    _, ls = _identify(root, logs["clean"], "ls_clean")
    _, iv = _identify(
        root,
        logs["clean"],
        "iv_clean",
        "--estimator",
        "iv",
        "--reference",
        str(traj),
        "--control-rate",
        "250",
    )
    a, b = _values(ls), _values(iv)
    for k in a:
        assert abs(a[k][0] - b[k][0]) <= 0.05 * a[k][1] + 1e-9 * abs(a[k][0]), k


def test_iv_usage_errors(experiment, tmp_path):
    _root, traj, logs = experiment
    base = ["identify", ROBOT, str(logs["noisy"]), "-o", str(tmp_path / "o")]
    res = CliRunner().invoke(cli, [*base, "--estimator", "iv"])
    assert res.exit_code == 2
    assert "needs --reference" in res.stderr
    res = CliRunner().invoke(cli, [*base, "--reference", str(traj)])
    assert res.exit_code == 2
    assert "--reference only apply to --estimator iv" in res.stderr
    res = CliRunner().invoke(
        cli,
        [
            *base,
            "--estimator",
            "iv",
            "--reference",
            str(traj),
            "--control-rate",
            "250",
            "--periods",
            "2",
            "--period",
            "1",
        ],
    )
    assert res.exit_code == 1
    assert "does not combine with --periods" in res.stderr
    assert not (tmp_path / "o" / "model.json").exists()
