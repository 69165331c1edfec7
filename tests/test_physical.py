"""Physically consistent parameters and their export: log-Cholesky map, the physical stage, URDF/YAML.

Oracles: finite differences and the triangle inequalities for the parametrization; the truth of
a known-truth rehearsal; Pinocchio (`buildModelFromUrdf`, its pseudo-inertia and `rnea`) for the
exported URDF; ruamel.yaml (test-only) for the hand-written YAML.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.dynamics.regressor import RegressorOptions, parameter_vector
from dynid.pipeline.errors import ConsistencyError
from dynid.pipeline.estimation.base_params import find_base_parameters
from dynid.pipeline.estimation.consistent import (
    consistent_parameters,
    is_consistent,
    pi_to_theta,
    pseudo_inertia,
    theta_jacobian,
    theta_to_pi,
)
from dynid.pipeline.estimation.model_file import read_model
from dynid.pipeline.logs.log import write_log_csv
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import INERTIAL_NAMES, inertial_vector
from dynid.pipeline.stages.physical import identified_robot
from helpers.physical import com_parameters, exact_states, perturbed_truth

OPTIONS = RegressorOptions(friction=("viscous", "coulomb"), armature=True)
FRICTION = ("--friction", "viscous", "--friction", "coulomb")


def _run(*args: object):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


# --------------------------------------------------------------------------- the parametrization


def test_log_cholesky_round_trip_and_jacobian():
    rng = np.random.default_rng(3)
    theta = rng.normal(size=(4, 10))
    pi = theta_to_pi(theta)
    np.testing.assert_allclose(pi_to_theta(pi), theta, atol=1e-12)
    jac = theta_jacobian(theta)
    h = 1e-6
    for k in range(10):
        e = np.zeros(10)
        e[k] = h
        numeric = (theta_to_pi(theta + e) - theta_to_pi(theta - e)) / (2 * h)
        np.testing.assert_allclose(jac[:, :, k], numeric, rtol=1e-6, atol=1e-7 * np.abs(jac).max())


def test_every_log_cholesky_point_is_a_physical_body():
    """Any θ gives m > 0 and an inertia about the COM obeying the strict triangle inequalities."""
    theta = np.random.default_rng(4).normal(scale=2.0, size=(200, 10))
    for pi in theta_to_pi(theta):
        m, _, ic = com_parameters(pi)
        principal = np.linalg.eigvalsh(ic)
        assert m > 0
        assert principal.min() > 0
        a, b, c = principal
        assert a + b > c
        assert a + c > b
        assert b + c > a


def test_pseudo_inertia_is_indefinite_exactly_when_the_triangle_inequality_fails():
    good = inertial_vector(2.0, np.array([0.1, 0.0, 0.05]), np.diag([1.0, 1.5, 2.0]))
    bad = inertial_vector(2.0, np.array([0.1, 0.0, 0.05]), np.diag([1.0, 1.0, 2.5]))  # 1 + 1 < 2.5
    assert np.linalg.eigvalsh(pseudo_inertia(good)).min() > 0
    assert np.linalg.eigvalsh(pseudo_inertia(bad)).min() < 0
    drives = np.zeros((1, 4))
    assert is_consistent(good[None], drives) == []
    assert "pseudo-inertia" in is_consistent(bad[None], drives)[0]
    assert "Fv negative" in is_consistent(good[None], np.array([[0.0, -1.0, 0.0, 0.0]]))[0]


# --------------------------------------------------------------------------- the solver


@pytest.fixture(scope="module")
def ur5(robots_dir):
    return load_robot(robots_dir / "ur5.urdf")


@pytest.fixture(scope="module")
def base(ur5):
    return find_base_parameters(ur5, OPTIONS, rng=np.random.default_rng(0))


def test_consistent_base_parameters_are_reproduced_and_the_rest_is_the_prior(ur5, base):
    truth = perturbed_truth(ur5, 10.0, seed=1)
    beta = base.base_values(parameter_vector(truth, OPTIONS))
    cov = np.diag((1e-4 * np.abs(beta) + 1e-6) ** 2)
    res = consistent_parameters(ur5, base, OPTIONS, tuple(range(base.n_base)), beta, cov)
    np.testing.assert_allclose(res.base_consistent, beta, rtol=1e-7, atol=1e-9)
    assert res.misfit_rms_sigma < 1e-3
    assert res.min_eigenvalue.min() > 0
    assert np.all(res.drives[:, :3] >= 0)
    # A column with no effect on any torque is decided by the prior alone: the robot file's value,
    # up to the small pull of the log-det barrier that keeps bodies off the boundary.
    pi0 = parameter_vector(ur5, OPTIONS)
    for k in base.unidentifiable:
        assert abs(res.standard[k] - pi0[k]) <= 1e-3 * max(abs(pi0[k]), 1e-3), base.column_names[k]
        joint, _, name = base.column_names[k].rpartition(".")
        if name in INERTIAL_NAMES:
            assert name in res.links[ur5.joint_names.index(joint)].from_prior
    # The base link of a UR5 only turns about its axis: its mass and first moments are prior.
    assert res.links[0].source == "prior"


def test_an_inconsistent_estimate_is_refused_or_projected(ur5, base):
    truth = perturbed_truth(ur5, 10.0, seed=1)
    beta = base.base_values(parameter_vector(truth, OPTIONS))
    k = base.names.index("elbow_joint.Fv")
    beta[k] = -1.0  # viscous friction cannot be negative
    cov = np.diag((1e-3 * np.abs(beta) + 1e-3) ** 2)
    with pytest.raises(ConsistencyError, match=r"elbow_joint\.Fv by .* σ.*--max-misfit"):
        consistent_parameters(ur5, base, OPTIONS, tuple(range(base.n_base)), beta, cov)
    res = consistent_parameters(
        ur5, base, OPTIONS, tuple(range(base.n_base)), beta, cov, max_misfit_sigma=np.inf
    )
    assert res.drives[2, 1] >= 0
    assert res.base_consistent[k] == pytest.approx(0.0, abs=1e-6)


# --------------------------------------------------------------------------- CLI on a rehearsal


@pytest.fixture(scope="module")
def rehearsal(tmp_path_factory, robots_dir, ur5):
    """Noise-free states of a perturbed UR5 → regressor → solve → physical; plus a noisy pair."""
    folder = tmp_path_factory.mktemp("physical")
    robot = robots_dir / "ur5.urdf"
    truth = perturbed_truth(ur5, 10.0, seed=2)
    write_log_csv(folder / "states.csv", exact_states(truth, 12.0, 100.0, seed=0))
    assert (
        _run("regressor", robot, folder / "states.csv", "-o", folder / "stack.npz", *FRICTION).exit_code == 0
    )
    assert _run("solve", folder / "stack.npz", "-o", folder / "model.json").exit_code == 0
    result = _run("physical", robot, folder / "model.json", "-o", folder / "phys.json", "--json")
    assert result.exit_code == 0, result.stderr
    return {"folder": folder, "robot": robot, "truth": truth, "summary": json.loads(result.stdout)}


def test_physical_reproduces_noise_free_base_parameters(rehearsal):
    mf = read_model(rehearsal["folder"] / "phys.json")
    assert mf.consistent is not None
    robot = identified_robot(rehearsal["folder"] / "phys.json", rehearsal["robot"])
    pi = parameter_vector(robot, mf.options)
    beta_true = mf.base.base_values(parameter_vector(rehearsal["truth"], mf.options))
    fitted = mf.base.combination[list(mf.columns)] @ pi
    scale = np.abs(beta_true).max()
    np.testing.assert_allclose(fitted, beta_true[list(mf.columns)], atol=1e-7 * scale)
    assert is_consistent(robot.inertials, robot.drive_array()) == []
    assert {link["source"] for link in rehearsal["summary"]["links"]} <= {"data", "prior", "data+prior"}


def test_exported_urdf_passes_pinocchio_and_reproduces_the_torques(rehearsal):
    pin = pytest.importorskip("pinocchio")
    folder = rehearsal["folder"]
    out = folder / "ur5_identified.urdf"
    result = _run("export", rehearsal["robot"], folder / "phys.json", "-o", out)
    assert result.exit_code == 0, result.stderr
    robot = identified_robot(folder / "phys.json", rehearsal["robot"])
    model = pin.buildModelFromUrdf(str(out))
    data = model.createData()
    assert model.check(data)
    names = [model.names[i] for i in range(1, model.njoints)]
    assert names == list(robot.joint_names)
    for i in range(1, model.njoints):
        inertia = model.inertias[i]
        assert np.linalg.eigvalsh(inertia.toPseudoInertia().toMatrix()).min() > 0
        # Pinocchio's order m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz (Iyy and Ixz swapped).
        ours = np.asarray(robot.inertials)[i - 1][[0, 1, 2, 3, 4, 5, 7, 6, 8, 9]]
        np.testing.assert_allclose(inertia.toDynamicParameters(), ours, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(model.damping, robot.drive_array()[:, 1], rtol=1e-15)
    np.testing.assert_allclose(model.friction, robot.drive_array()[:, 2], rtol=1e-15)
    rng = np.random.default_rng(5)
    q, qd, qdd = rng.uniform(-2, 2, size=(3, 8, robot.n_dof))
    ours = inverse_dynamics(robot, q, qd, qdd, drives=False)
    for k in range(q.shape[0]):
        theirs = pin.rnea(model, data, q[k], qd[k], qdd[k])
        np.testing.assert_allclose(theirs, ours[k], rtol=0, atol=1e-9)


def test_export_round_trip_gives_the_same_base_parameters(rehearsal):
    folder = rehearsal["folder"]
    out = folder / "round_trip.urdf"
    assert _run("export", rehearsal["robot"], folder / "phys.json", "-o", out).exit_code == 0
    # dynid reads back every exported value (rotor inertia through the transmission).
    expected = identified_robot(folder / "phys.json", rehearsal["robot"])
    back = load_robot(out)
    np.testing.assert_allclose(back.inertials, expected.inertials, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(back.drive_array()[:, :3], expected.drive_array()[:, :3], rtol=1e-12)
    assert (
        _run("regressor", out, folder / "states.csv", "-o", folder / "stack2.npz", *FRICTION).exit_code == 0
    )
    assert _run("solve", folder / "stack2.npz", "-o", folder / "model2.json").exit_code == 0
    first, second = read_model(folder / "model.json"), read_model(folder / "model2.json")
    assert first.names == second.names
    np.testing.assert_allclose(second.values, first.values, rtol=1e-9, atol=1e-12)
    # The exported parameters themselves reproduce the base parameters.
    pi = parameter_vector(back, first.options)
    np.testing.assert_allclose(
        first.base.combination[list(first.columns)] @ pi, first.values, atol=1e-7 * np.abs(first.values).max()
    )


def test_params_yaml_and_json_say_the_same(rehearsal):
    yaml = pytest.importorskip("ruamel.yaml")
    folder = rehearsal["folder"]
    assert (
        _run("export", rehearsal["robot"], folder / "phys.json", "-o", folder / "params.yaml").exit_code == 0
    )
    assert (
        _run("export", rehearsal["robot"], folder / "phys.json", "-o", folder / "params.json").exit_code == 0
    )
    from_yaml = yaml.YAML(typ="safe").load((folder / "params.yaml").read_text(encoding="utf-8"))
    from_json = json.loads((folder / "params.json").read_text(encoding="utf-8"))
    assert from_yaml == from_json
    robot = identified_robot(folder / "phys.json", rehearsal["robot"])
    joint = robot.joints[1]
    m, c, ic = com_parameters(np.asarray(robot.inertials)[1])
    assert from_json["links"][f"{joint.child_link}.mass"] == pytest.approx(m, rel=1e-15)
    assert from_json["links"][f"{joint.child_link}.com_z"] == pytest.approx(c[2], rel=1e-12, abs=1e-15)
    assert from_json["links"][f"{joint.child_link}.iyz"] == pytest.approx(ic[1, 2], rel=1e-9, abs=1e-15)
    assert from_json["joints"][joint.name]["Fv"] == pytest.approx(robot.drive_array()[1, 1], rel=1e-15)
    assert set(from_json["joints"][joint.name]) == {"Ia", "Fv", "Fc", "Fo"}


def test_consistency_costs_little_torque_accuracy_on_a_validation_log(rehearsal, tmp_path):
    """Noisy rehearsal: the consistent model's validation error within 10 % of the base model's."""
    truth, robot = rehearsal["truth"], rehearsal["robot"]
    write_log_csv(tmp_path / "fit.csv", exact_states(truth, 12.0, 100.0, seed=0, noise_pct=1.0, noise_seed=3))
    write_log_csv(tmp_path / "val.csv", exact_states(truth, 12.0, 100.0, seed=1, noise_pct=1.0, noise_seed=4))
    assert _run("regressor", robot, tmp_path / "fit.csv", "-o", tmp_path / "s.npz", *FRICTION).exit_code == 0
    assert _run("solve", tmp_path / "s.npz", "-o", tmp_path / "m.json").exit_code == 0
    result = _run(
        "physical",
        robot,
        tmp_path / "m.json",
        "-o",
        tmp_path / "m.json",
        "--validate",
        tmp_path / "val.csv",
        "--json",
    )
    assert result.exit_code == 0, result.stderr
    cost = json.loads(result.stdout)["cost"][0]
    assert cost["source"] == str(tmp_path / "val.csv")
    for row in cost["per_joint"]:
        assert row["consistent_rms"] <= 1.1 * row["base_rms"], row
    assert "torque RMS error base→consistent" in result.stderr


def test_export_refuses_a_model_without_consistent_parameters(rehearsal, tmp_path):
    folder = rehearsal["folder"]
    result = _run("export", rehearsal["robot"], folder / "model.json", "-o", tmp_path / "x.urdf")
    assert result.exit_code == 1
    assert "not physically consistent" in result.stderr
    assert "dynid physical" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.urdf").exists()
    result = _run("export", rehearsal["robot"], folder / "phys.json", "-o", tmp_path / "x.txt")
    assert result.exit_code == 1
    assert ".urdf, .xml/.mjcf (MJCF), .yaml or .json" in result.stderr


def test_a_model_without_a_consistent_solution_is_one_clear_error(rehearsal, tmp_path):
    doc = json.loads((rehearsal["folder"] / "model.json").read_text(encoding="utf-8"))
    k = next(i for i, p in enumerate(doc["parameters"]) if p["name"] == "wrist_1_joint.Fv")
    doc["parameters"][k]["value"] = -5.0  # far below zero in its σ
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc), encoding="utf-8")
    result = _run("physical", rehearsal["robot"], bad, "-o", tmp_path / "out.json")
    assert result.exit_code == 1
    assert "no physically consistent parameters" in result.stderr
    assert "wrist_1_joint.Fv" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out.json").exists()


def test_identified_robot_needs_a_physical_section(rehearsal):
    from dynid.pipeline.errors import ModelFileError

    with pytest.raises(ModelFileError, match="dynid physical"):
        identified_robot(rehearsal["folder"] / "model.json", rehearsal["robot"])


def test_identify_consistent_writes_the_physical_section_with_the_fit_cost(rehearsal, tmp_path):
    from dynid.pipeline.logs.log import Log

    states = exact_states(rehearsal["truth"], 10.0, 200.0, seed=3, noise_pct=1.0, noise_seed=9)
    raw = Log(states.t_ns, states.joint_names, states.position, effort=states.effort, source="truth")
    write_log_csv(tmp_path / "raw.csv", raw)
    result = _run(
        "identify",
        rehearsal["robot"],
        tmp_path / "raw.csv",
        "-o",
        tmp_path,
        *FRICTION,
        "--consistent",
        "--json",
    )
    assert result.exit_code == 0, result.stderr
    summary = json.loads(result.stdout)["consistent"]
    assert summary["cost"][0]["source"] == "fit data"
    assert len(summary["links"]) == 6
    robot = identified_robot(tmp_path / "model.json")
    assert is_consistent(robot.inertials, robot.drive_array()) == []
    for row in summary["cost"][0]["per_joint"]:
        assert row["consistent_rms"] <= 1.1 * row["base_rms"], row


def test_identify_on_the_exported_urdf_returns_the_same_base_parameters(rehearsal, tmp_path):
    """`dynid identify exported.urdf LOG` on noise-free data gives the base parameters of ROBOT."""
    from dynid.pipeline.logs.log import Log

    folder = rehearsal["folder"]
    exported = tmp_path / "exported.urdf"
    assert _run("export", rehearsal["robot"], folder / "phys.json", "-o", exported).exit_code == 0
    states = exact_states(rehearsal["truth"], 8.0, 200.0, seed=4)
    write_log_csv(
        tmp_path / "raw.csv", Log(states.t_ns, states.joint_names, states.position, effort=states.effort)
    )
    for robot, out in ((rehearsal["robot"], tmp_path / "a"), (exported, tmp_path / "b")):
        result = _run("identify", robot, tmp_path / "raw.csv", "-o", out, *FRICTION)
        assert result.exit_code == 0, result.stderr
    a, b = read_model(tmp_path / "a" / "model.json"), read_model(tmp_path / "b" / "model.json")
    assert a.names == b.names
    np.testing.assert_allclose(b.values, a.values, rtol=1e-9, atol=1e-12 * np.abs(a.values).max())


def test_the_model_users_read_the_consistent_parameters(rehearsal):
    """`stages.use.model_in_use` (torques, linearize, cartesian, analyze --model) uses them as written."""
    from dynid.pipeline.stages.use import model_in_use

    path = rehearsal["folder"] / "phys.json"
    use = model_in_use(rehearsal["robot"], path)
    assert use.parameters == "consistent"
    expected = identified_robot(path, rehearsal["robot"])
    np.testing.assert_allclose(use.model.inertials, expected.inertials, rtol=1e-15)
    np.testing.assert_allclose(use.model.drive_array(), expected.drive_array(), rtol=1e-15)
