"""What the efforts mean (issue 21): gravity-compensated torques refused, currents taken for torques warned.

Thresholds under test (`estimation.effort_checks`): the share of the robot file's g(q) in the
efforts is ≈ 1 for joint torques whatever the file's mass error (±30 %) and friction, ≈ 0 with
gravity removed, refused below 0.4 (a driver's own model may leave a quarter of g); a consistent
per-joint gain beyond a factor 10^0.5 warns.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.dynamics.equations import gravity_vector, inverse_dynamics
from dynid.pipeline.errors import EffortError
from dynid.pipeline.estimation.effort_checks import (
    GRAVITY_SHARE_MIN,
    EffortSamples,
    check_efforts,
    refuse_compensated,
    units_warning,
)
from dynid.pipeline.estimation.rows import RowSelection
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.log import Log, write_log_csv
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.signal.differentiate import DifferentiationConfig
from dynid.pipeline.sim.simulate import perturbed_model
from dynid.pipeline.stages.states import fit_recipe, state_pieces
from helpers.identify import sines, with_friction
from helpers.oracles import SHARED

KUKA_MAPPING = {"time": "t", "position": "q{i}", "velocity": "dq{i}", "effort": "tau{i}"}
UR5_GAINS = np.array([13.0, 13.0, 13.0, 9.0, 9.0, 9.0])
"""k_t·n_r of a UR5's joints (N·m/A), roughly: the currents of a current log are τ / K."""


def _run(*args: object):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture(scope="module")
def ur5(robots_dir):
    return load_robot(robots_dir / "ur5.urdf")


def _states(model, truth, *, seed: int = 0, noise: float = 0.01):
    """t, q, q̇, q̈ of a sum of sines and the true (noisy) torques of `truth` along them."""
    t, q, qd, qdd = sines(model, 20.0, 200.0, seed=seed)
    tau = inverse_dynamics(truth, q, qd, qdd) + np.random.default_rng(seed + 7).normal(size=q.shape) * noise
    return t, q, qd, qdd, tau


def _check(model, q, qd, qdd, effort):
    samples = EffortSamples(model.n_dof)
    t_ns = np.arange(q.shape[0], dtype=np.int64) * 5_000_000
    log = Log(t_ns, model.joint_names, q, qd, qdd, effort)
    for start in range(0, q.shape[0], 1000):  # pieces, as the stack sees them
        sl = slice(start, start + 1000)
        samples.add(
            log.replace(
                t_ns=t_ns[sl], position=q[sl], velocity=qd[sl], acceleration=qdd[sl], effort=effort[sl]
            )
        )
    return check_efforts(model, samples, RowSelection())


@pytest.mark.parametrize("pct_seed", [(0, 0), (30, 1), (30, 2), (30, 3)])
def test_joint_torques_pass_whatever_the_files_mass_error_and_friction(ur5, pct_seed):
    pct, seed = pct_seed
    truth = with_friction(perturbed_model(ur5, pct, np.random.default_rng(seed)) if pct else ur5)
    _, q, qd, qdd, tau = _states(ur5, truth, seed=seed)
    check = _check(ur5, q, qd, qdd, tau)
    assert check.gravity_joints.tolist() == [False, True, True, False, False, False]
    shares = check.gravity_share[check.gravity_joints]
    assert np.all(shares > 0.6), shares
    assert np.all(shares < 1.6), shares
    assert not check.gravity_compensated
    assert not check.wrong_units
    refuse_compensated(check, "log.csv")  # does not raise
    assert units_warning(check, "log.csv") is None


@pytest.mark.parametrize("pct_seed", [(0, 0), (30, 1), (30, 2)])
def test_gravity_removed_is_refused(ur5, pct_seed):
    # The driver removes its own (true) gravity; the robot file is up to 30 % off.
    pct, seed = pct_seed
    truth = with_friction(perturbed_model(ur5, pct, np.random.default_rng(seed)) if pct else ur5)
    _, q, qd, qdd, tau = _states(ur5, truth, seed=seed)
    check = _check(ur5, q, qd, qdd, tau - gravity_vector(truth, q))
    assert check.gravity_compensated
    assert np.all(np.abs(check.gravity_share[check.share_decided]) < 0.05)
    with pytest.raises(EffortError) as info:
        refuse_compensated(check, "log.csv")
    message = str(info.value)
    assert message.startswith("log.csv: efforts look gravity-compensated (they hold at most ")
    assert (
        "of the robot file's g(q), joint torques hold all of it, on shoulder_lift_joint, elbow_joint)"
        in message
    )
    assert "use_currents_as_efforts:=true, then --effort-kind current" in message
    assert "--no-effort-check" in message


def test_currents_taken_for_torques_warn_with_the_constants(ur5):
    truth = with_friction(ur5)
    _, q, qd, qdd, tau = _states(ur5, truth, noise=0.001)
    check = _check(ur5, q, qd, qdd, tau / UR5_GAINS)
    # Currents scale g and the rest alike: not gravity-compensated, but in other units.
    assert not check.gravity_compensated
    assert check.wrong_units
    decided = check.gain_decided
    np.testing.assert_allclose(check.gain[decided], 1 / UR5_GAINS[decided], rtol=0.1)
    warning = units_warning(check, "log.csv")
    assert warning is not None
    assert warning.startswith("log.csv: the efforts are 0.07")
    assert "they look like motor currents; if so, pass --effort-kind current --torque-constants " in warning
    constants = warning.rsplit(" ", 1)[1].split(",")
    assert len(constants) == ur5.n_dof
    for k, text in zip(UR5_GAINS, constants, strict=True):
        assert text == "K" or abs(float(text) / k - 1) < 0.1, warning


def test_samples_stay_spread_over_the_log_and_bounded(ur5):
    samples = EffortSamples(ur5.n_dof, capacity=64)
    n = 1000
    x = np.arange(n, dtype=float)[:, None] * np.ones(ur5.n_dof)
    for start in range(0, n, 37):
        sl = slice(start, min(start + 37, n))
        samples.add(Log(np.arange(n, dtype=np.int64)[sl], ur5.joint_names, x[sl], x[sl], x[sl], x[sl]))
    q, *_ = samples.arrays()
    assert 32 <= q.shape[0] <= 64
    steps = np.diff(q[:, 0])
    assert np.all(steps == steps[0])
    assert q[0, 0] == 0
    assert q[-1, 0] >= n - steps[0]


# --------------------------------------------------------------------------- through identify


def _raw_log(tmp_path, model, effort, name="log.csv"):
    t, q, *_ = sines(model, 20.0, 200.0)
    path = tmp_path / name
    write_log_csv(path, Log(np.round(t * 1e9).astype(np.int64), model.joint_names, q, effort=effort))
    return path


def test_identify_refuses_gravity_compensated_efforts(tmp_path, robots_dir, ur5):
    truth = with_friction(ur5)
    _, q, _qd, _qdd, tau = _states(ur5, truth)
    path = _raw_log(tmp_path, ur5, tau - gravity_vector(truth, q))
    result = _run("identify", robots_dir / "ur5.urdf", path, "-o", tmp_path / "out")
    assert result.exit_code == 1
    (line,) = [ln for ln in result.stderr.splitlines() if ln.startswith("Error:")]
    assert re.fullmatch(
        rf"Error: {re.escape(str(path))}: efforts look gravity-compensated \(they hold at most [0-9.]+ % of "
        r"the robot file's g\(q\), joint torques hold all of it, on shoulder_lift_joint, elbow_joint\)\. "
        r"UR's ROS 2 driver removes gravity by default: record motor currents "
        r"\(use_currents_as_efforts:=true, then --effort-kind current --torque-constants \.\.\.\) or raw "
        r"joint torques, or pass --no-effort-check if the efforts are right",
        line,
    ), line
    assert not (tmp_path / "out" / "model.json").exists()
    # The escape hatch fits them anyway.
    forced = _run(
        "-q", "identify", robots_dir / "ur5.urdf", path, "-o", tmp_path / "out", "--no-effort-check"
    )
    assert forced.exit_code == 0, forced.stderr
    assert (tmp_path / "out" / "model.json").is_file()


def test_identify_warns_about_currents_taken_for_torques(tmp_path, robots_dir, ur5):
    _, _q, _qd, _qdd, tau = _states(ur5, with_friction(ur5), noise=0.001)
    path = _raw_log(tmp_path, ur5, tau / UR5_GAINS)
    result = _run("-q", "identify", robots_dir / "ur5.urdf", path, "-o", tmp_path / "out")
    assert result.exit_code == 0, result.stderr
    (line,) = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert line.startswith(f"WARNING: {path}: the efforts are 0.07"), line
    assert "--effort-kind current --torque-constants 13" in line


# --------------------------------------------------------------------------- real logs


def _real_check(model, path, ingest):
    recipe = fit_recipe(DifferentiationConfig(), velocity_auto=True)
    samples = EffortSamples(model.n_dof)
    for piece in state_pieces(model, path, ingest, recipe):
        samples.add(piece)
    return samples, check_efforts(model, samples, RowSelection())


@pytest.mark.parametrize("number", [1, 2, 3])
def test_real_kuka_torques_pass_and_fire_without_gravity(kuka_dir, number):
    model = load_robot(kuka_dir / "kuka_lwr4.urdf")
    samples, check = _real_check(model, kuka_dir / f"measurements_{number}.csv", IngestConfig(**KUKA_MAPPING))
    assert check.gravity_joints.tolist() == [False, True, False, True, False, False, False]
    shares = check.gravity_share[check.share_decided]
    assert shares.size == 2
    assert np.all(shares > 2 * GRAVITY_SHARE_MIN), shares  # 1.3–1.5 seen
    assert not check.gravity_compensated
    assert not check.wrong_units
    # The same states with g(q) of the robot file removed (as a driver would remove its own).
    assert check_efforts(model, _less_gravity(model, samples, 1.0), RowSelection()).gravity_compensated
    # A driver whose own model is 25 % light (payload, mass error) leaves a quarter of g in.
    assert check_efforts(model, _less_gravity(model, samples, 0.75), RowSelection()).gravity_compensated


def _less_gravity(model, samples: EffortSamples, share: float) -> EffortSamples:
    """`samples` with `share` of the robot file's g(q) taken off the efforts."""
    q, qd, qdd, effort = (a.copy() for a in samples.arrays())
    out = EffortSamples(model.n_dof)
    t_ns = np.arange(q.shape[0], dtype=np.int64)
    out.add(Log(t_ns, model.joint_names, q, qd, qdd, effort - share * gravity_vector(model, q)))
    return out


def test_real_franka_torques_pass(tmp_path, robots_dir):
    bag = SHARED / "data" / "franka_fer_bag" / "panda_exciting_trajectory.db3"
    if not bag.is_file():
        pytest.skip("the real Franka bag is not on this machine")
    # The bag names its joints fer_joint1..7, panda.urdf panda_joint1..7 (same kinematics).
    urdf = tmp_path / "fer.urdf"
    urdf.write_text((robots_dir / "panda.urdf").read_text().replace("panda_joint", "fer_joint"))
    model = load_robot(urdf)
    _, check = _real_check(model, bag, IngestConfig())
    assert check.gravity_joints.tolist() == [False, True, True, True, False, False, False]
    shares = check.gravity_share[check.share_decided]
    assert shares.size == 3
    assert np.all(shares > 0.8), shares  # 0.91–0.98 seen
    assert not check.gravity_compensated
    assert not check.wrong_units


def test_checks_off_keep_nothing(ur5):
    samples = EffortSamples(ur5.n_dof, capacity=0)
    x = np.zeros((10, ur5.n_dof))
    samples.add(Log(np.arange(10, dtype=np.int64), ur5.joint_names, x, x, x, x))
    assert samples.arrays()[0].shape == (0, ur5.n_dof)
