"""`dynid trajectory` end to end: every sample of the output file within every limit, and the contract.

The limits are re-derived here from the robot file (robot limit × (1 − margin)) and the
torques recomputed from the file's q, q̇, q̈ with the nominal model, so the checks rest on
the output file, not on the generator's own bookkeeping.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.dynamics.regressor import RegressorOptions, regressor
from dynid.pipeline.estimation.base_params import find_base_parameters
from dynid.pipeline.logs.ingest import read_log_csv
from dynid.pipeline.model.load import load_robot

FAST = ["--max-evals", "60", "--random", "4", "--starts", "1", "--harmonics", "3"]
"""Small budgets: these tests check limits and the contract, the benchmark checks quality."""

CLI_REGRESSOR = RegressorOptions(friction=("viscous", "coulomb", "offset"))
"""The regressor options of the CLI's defaults (--friction viscous coulomb offset, --armature)."""


def run(args: list[str]):
    return CliRunner().invoke(cli, ["-q", "trajectory", *args])


def derivative_tolerances(t: np.ndarray, q: np.ndarray, qdd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on |central difference − derivative| per joint, derived from the data's own jerk.

    For f whose f'' is Lipschitz with constant L = sup|f'''|, the central difference
    (f(t+h) − f(t−h)) / 2h differs from f'(t) by at most L h²/6 (Taylor with integral
    remainder). For q that bounds the q̇ error with L = sup|q'''|. For q̇ the second
    derivative q''' may jump (spline knots, ramp junctions), and the general bound is
    sup|q'''|·h/2. sup|q'''| is estimated from the samples' q̈ differences, ×1.5 for the
    peak between samples; round-off adds 4·eps·|x|/h.
    """
    h = float(np.median(np.diff(t)))
    jerk = 1.5 * np.max(np.abs(np.diff(qdd, axis=0)), axis=0) / h + 1e-12
    eps = np.finfo(float).eps
    tol_qd = jerk * h**2 / 6.0 + 4.0 * eps * (np.max(np.abs(q), axis=0) + 1.0) / h
    tol_qdd = jerk * h / 2.0 + 1e-9
    return tol_qd, tol_qdd


def check_file(robot_path: Path, csv: Path, margin: float) -> dict:
    """Every sample within every limit, rest at both ends, derivatives consistent, full rank."""
    model = load_robot(robot_path)
    log = read_log_csv(csv, model.joint_names)
    q, qd, qdd, t = log.position, log.velocity, log.acceleration, log.t
    assert qd is not None
    assert qdd is not None
    assert log.effort is None
    keep = 1.0 - margin
    lower, upper = model.limit_array("lower"), model.limit_array("upper")
    mid, half = 0.5 * (lower + upper), 0.5 * (upper - lower)
    slack = 1.0 + 1e-9  # floating-point round-off only
    assert np.all(np.abs(q - mid) <= keep * half * slack)
    assert np.all(np.abs(qd) <= keep * model.limit_array("velocity") * slack)
    assert np.all(np.abs(qdd) <= keep * model.limit_array("acceleration") * slack)
    tau = inverse_dynamics(model, q, qd, qdd)
    assert np.all(np.abs(tau) <= keep * model.limit_array("effort") * slack)
    # At rest at the start pose at both ends.
    np.testing.assert_array_equal(q[0], q[-1])
    np.testing.assert_allclose(qd[[0, -1]], 0.0, atol=1e-12)
    np.testing.assert_allclose(qdd[[0, -1]], 0.0, atol=1e-9)
    # Uniform grid.
    np.testing.assert_allclose(np.diff(t), np.median(np.diff(t)), rtol=1e-9)
    # q̇ and q̈ are the derivatives of q.
    tol_qd, tol_qdd = derivative_tolerances(t, q, qdd)
    h = t[1] - t[0]
    assert np.all(np.abs((q[2:] - q[:-2]) / (2 * h) - qd[1:-1]) <= tol_qd)
    assert np.all(np.abs((qd[2:] - qd[:-2]) / (2 * h) - qdd[1:-1]) <= tol_qdd)
    summary = json.loads(Path(str(csv) + ".json").read_text())
    # Full rank of the base regressor over the file's samples (numpy's rank rule, column-scaled).
    base = find_base_parameters(model, CLI_REGRESSOR, rng=np.random.default_rng(0))
    w = regressor(model, q[::4], qd[::4], qdd[::4], CLI_REGRESSOR)[:, list(base.independent)]
    assert np.linalg.matrix_rank(w / np.linalg.norm(w, axis=0)) == base.n_base == summary["n_base_parameters"]
    return summary


@pytest.mark.parametrize("robot", ["planar_2r.toml", "articulated_3r.toml", "ur5.urdf", "panda.urdf"])
def test_fourier_trajectory_respects_every_limit(robots_dir, tmp_path, robot):
    out = tmp_path / "traj.csv"
    result = run([str(robots_dir / robot), "-o", str(out), "--duration", "4", *FAST])
    assert result.exit_code == 0, result.output
    summary = check_file(robots_dir / robot, out, margin=0.1)
    assert summary["rank"] == summary["n_base_parameters"]
    usage = [v for joint in summary["limit_usage"].values() for v in joint.values() if v is not None]
    assert max(usage) <= 0.9 + 1e-9


@pytest.mark.parametrize("robot", ["planar_2r.toml", "articulated_3r.toml", "ur5.urdf"])
def test_spline_trajectory_respects_every_limit(robots_dir, tmp_path, robot):
    out = tmp_path / "traj.csv"
    args = [
        str(robots_dir / robot),
        "-o",
        str(out),
        "--mode",
        "spline",
        "--waypoints",
        "3",
        "--margin",
        "0.2",
    ]
    result = run([*args, *FAST, "--max-evals", "30", "--rate", "500"])
    assert result.exit_code == 0, result.output
    summary = check_file(robots_dir / robot, out, margin=0.2)
    assert summary["mode"] == "spline"


def test_fourier_periods_repeat_exactly_and_join_continuously(robots_dir, tmp_path):
    out = tmp_path / "traj.csv"
    # f = 0.5 Hz, ramps of 0.5 period: D = (3 + 1) · 2 s; the period is 400 samples at 200 Hz.
    args = ["--base-frequency", "0.5", "--periods", "3", "--rate", "200"]
    result = run([str(robots_dir / "articulated_3r.toml"), "-o", str(out), *args, *FAST])
    assert result.exit_code == 0, result.output
    log = read_log_csv(out)
    assert log.n_samples == 8 * 200 + 1
    first = slice(200, 600)  # the first period starts after the 1 s ramp
    for signal in (log.position, log.velocity, log.acceleration):
        scale = np.abs(signal).max()
        for k in (1, 2):
            shifted = slice(first.start + 400 * k, first.stop + 400 * k)
            np.testing.assert_allclose(signal[shifted], signal[first], atol=1e-12 * scale)
    # Continuous across the period boundaries: no step larger than the rate bound allows.
    h = 1 / 200
    for boundary in (600, 1000):
        seg = slice(boundary - 2, boundary + 3)
        assert np.all(
            np.abs(np.diff(log.position[seg], axis=0)) <= np.abs(log.velocity).max(axis=0) * h * 1.001
        )
        assert np.all(
            np.abs(np.diff(log.velocity[seg], axis=0)) <= np.abs(log.acceleration).max(axis=0) * h * 1.001
        )


def test_spline_loops_repeat_and_rest_between_them(robots_dir, tmp_path):
    from dynid.trajectories.api import TrajectoryConfig, TrajectoryMode, generate_trajectory

    model = load_robot(robots_dir / "planar_2r.toml")
    config = TrajectoryConfig(
        mode=TrajectoryMode.SPLINE,
        periods=2,
        waypoints=3,
        max_evaluations=20,
        random_trajectories=3,
        starts=1,
        rate_hz=200.0,
        regressor=CLI_REGRESSOR,
    )
    res = generate_trajectory(model, config)
    traj = res.trajectory
    loop = traj.loop_s
    t = np.linspace(0.0, loop, 301)
    for a, b in zip(traj.states(t), traj.states(t + loop), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-12)
    q, qd, qdd = traj.states(np.array([loop]))
    np.testing.assert_allclose(q[0], traj.path.q_start, atol=1e-12)
    np.testing.assert_allclose(qd, 0.0, atol=1e-12)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-9)


def test_optimized_beats_the_random_baseline_clearly(robots_dir, tmp_path):
    out = tmp_path / "traj.csv"
    args = ["--duration", "10", "--harmonics", "3", "--max-evals", "300", "--random", "8", "--rate", "200"]
    result = run([str(robots_dir / "articulated_3r.toml"), "-o", str(out), *args, "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    crit = summary["criterion"]
    assert len(crit["random_values"]) == 8
    assert crit["random_best"] == min(crit["random_values"])
    assert crit["value"] < 0.75 * crit["random_best"]
    assert summary["cond"] < 0.75 * crit["random_best"]
    assert summary["rank"] == summary["n_base_parameters"]
    # The summary on stdout is the sidecar's (which adds the file's own bookkeeping).
    sidecar = json.loads(Path(str(out) + ".json").read_text())
    assert {k: sidecar[k] for k in summary} == summary
    for key in ("cond", "limit_usage", "duration_s", "seed", "settings", "criterion"):
        assert key in summary
    assert summary["settings"]["max_evaluations"] == 300


def test_logdet_criterion_runs_and_reports(robots_dir, tmp_path):
    out = tmp_path / "traj.csv"
    result = run(
        [str(robots_dir / "planar_2r.toml"), "-o", str(out), "--criterion", "logdet", "--json", *FAST]
    )
    assert result.exit_code == 0, result.output
    crit = json.loads(result.stdout)["criterion"]
    assert crit["kind"] == "logdet"
    # ln det per parameter: 0.2 lower is a det(Φ) e^(0.2·13) ≈ 13 times larger.
    assert crit["value"] < crit["random_best"] - 0.2


def test_two_runs_are_byte_identical(robots_dir, tmp_path):
    outputs = []
    for name in ("a.csv", "b.csv"):
        out = tmp_path / name
        result = run([str(robots_dir / "planar_2r.toml"), "-o", str(out), "--seed", "7", *FAST])
        assert result.exit_code == 0, result.output
        outputs.append((out.read_bytes(), Path(str(out) + ".json").read_bytes()))
    assert outputs[0] == outputs[1]
    other = tmp_path / "c.csv"
    assert run([str(robots_dir / "planar_2r.toml"), "-o", str(other), "--seed", "8", *FAST]).exit_code == 0
    assert other.read_bytes() != outputs[0][0]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--start", "0,3.5"], "start pose of joint2 (3.5) is outside its usable range"),
        (["--start", "0,1,2"], "--start has 3 values but the robot has 2 joints"),
        (["--velocity-limit", "wrist=1"], "names joint 'wrist', which the robot does not have"),
        (["--duration", "10", "--base-frequency", "1"], "disagree"),
        (["--mode", "spline", "--duration", "0.01"], "no random waypoint set could be timed"),
        (["--velocity-limit", "1e-13"], "the limits are too tight for this duration"),
        (["--effort-limit", "joint1=1"], "holding the start pose needs"),
    ],
)
def test_infeasible_requests_exit_1_with_a_clear_message(robots_dir, tmp_path, extra, message):
    out = tmp_path / "traj.csv"
    result = run([str(robots_dir / "planar_2r.toml"), "-o", str(out), *FAST, *extra])
    assert result.exit_code == 1, result.output
    assert message in result.stderr
    assert result.stderr.startswith("Error: ")
    assert len(result.stderr.strip().splitlines()) == 1
    assert not out.exists()
    assert not Path(str(out) + ".json").exists()


@pytest.mark.parametrize(
    "extra",
    [["--velocity-limit", "fast"], ["--position-limit", "joint1=1"], ["--mode", "bogus"], ["--random", "0"]],
)
def test_malformed_options_are_usage_errors(robots_dir, tmp_path, extra):
    result = run([str(robots_dir / "planar_2r.toml"), "-o", str(tmp_path / "t.csv"), *extra])
    assert result.exit_code == 2, result.output


def test_limit_overrides_and_margin_bind_the_output(robots_dir, tmp_path):
    out = tmp_path / "traj.csv"
    args = ["--velocity-limit", "1.0", "--velocity-limit", "joint2=0.5", "--position-limit", "joint1=-1:0.5"]
    result = run(
        [str(robots_dir / "planar_2r.toml"), "-o", str(out), *args, "--margin", "0", "--json", *FAST]
    )
    assert result.exit_code == 0, result.output
    log = read_log_csv(out)
    assert np.abs(log.velocity[:, 0]).max() <= 1.0 * (1 + 1e-9)
    assert np.abs(log.velocity[:, 1]).max() <= 0.5 * (1 + 1e-9)
    assert log.position[:, 0].min() >= -1.0 - 1e-9
    assert log.position[:, 0].max() <= 0.5 + 1e-9
    np.testing.assert_allclose(log.position[0], [-0.25, 0.0])  # default start: middle of the limits
    summary = json.loads(result.stdout)
    assert summary["limits"]["nominal"]["joint2"]["velocity"] == 0.5


def test_help_has_an_example():
    result = CliRunner().invoke(cli, ["trajectory", "--help"])
    assert result.exit_code == 0
    assert "dynid trajectory ur5.urdf -o traj.csv" in result.output
