"""The planar parallelogram arm (Siciliano et al. §7.3.3): closed forms, energy, analysis, identification.

Oracles are the textbook's closed forms in (q1, q2), written here from the link lengths and masses
of the TOML (never from dynid's output):

    b11 = I1 + m1 lc1² + I3 + m3 lc3² + m4 l1²,   b22 = I2 + m2 lc2² + I4 + m4 lc4² + m3 l2²,
    b12 = (m3 l2 lc3 − m4 l1 lc4) cos(q2 − q1),
    g = g0 ((m1 lc1 + m3 lc3 + m4 l1) c1, (m2 lc2 + m3 l2 − m4 lc4) c2),

and, from the Christoffel symbols of that B, c = k sin(q2 − q1) (−q̇2², q̇1²) with k the b12 amplitude.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner, Result
from dynid.cli.main import cli
from dynid.pipeline.analysis.coupling import analyze_coupling
from dynid.pipeline.dynamics.equations import (
    coriolis_vector,
    dynamics_terms,
    forward_dynamics,
    gravity_vector,
    inverse_dynamics,
    mass_matrix,
)
from dynid.pipeline.dynamics.regressor import RegressorOptions, parameter_vector, regressor
from dynid.pipeline.errors import RobotFileError
from dynid.pipeline.model.load import describe, load_robot
from dynid.pipeline.model.robot import Drive, RobotModel

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"
DECOUPLED = ROBOTS / "parallelogram.toml"
COUPLED = ROBOTS / "parallelogram_coupled.toml"


def _params(path: Path) -> dict[str, float]:
    with path.open("rb") as fh:
        data = tomllib.load(fh)
    return {k: v for k, v in data.items() if isinstance(v, float)}


def _closed_forms(p: dict[str, float], q: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    b11 = p["I1"] + p["m1"] * p["lc1"] ** 2 + p["I3"] + p["m3"] * p["lc3"] ** 2 + p["m4"] * p["l1"] ** 2
    b22 = p["I2"] + p["m2"] * p["lc2"] ** 2 + p["I4"] + p["m4"] * p["lc4"] ** 2 + p["m3"] * p["l2"] ** 2
    k = p["m3"] * p["l2"] * p["lc3"] - p["m4"] * p["l1"] * p["lc4"]
    b12 = k * np.cos(q[:, 1] - q[:, 0])
    b = np.empty((len(q), 2, 2))
    b[:, 0, 0], b[:, 1, 1], b[:, 0, 1], b[:, 1, 0] = b11, b22, b12, b12
    g0 = p["gravity"]
    g = g0 * np.column_stack(
        [
            (p["m1"] * p["lc1"] + p["m3"] * p["lc3"] + p["m4"] * p["l1"]) * np.cos(q[:, 0]),
            (p["m2"] * p["lc2"] + p["m3"] * p["l2"] - p["m4"] * p["lc4"]) * np.cos(q[:, 1]),
        ]
    )
    return b, g, k


@pytest.mark.parametrize("path", [DECOUPLED, COUPLED])
def test_b_c_g_are_the_textbook_closed_forms(path: Path) -> None:
    model = load_robot(path)
    p = _params(path)
    rng = np.random.default_rng(0)
    q = rng.uniform(-np.pi, np.pi, (200, 2))
    qd = rng.uniform(-3, 3, (200, 2))
    b, g, k = _closed_forms(p, q)
    np.testing.assert_allclose(mass_matrix(model, q, armature=False), b, rtol=0, atol=1e-13)
    np.testing.assert_allclose(gravity_vector(model, q), g, rtol=0, atol=1e-12)
    s = np.sin(q[:, 1] - q[:, 0])
    c = k * np.column_stack([-s * qd[:, 1] ** 2, s * qd[:, 0] ** 2])
    np.testing.assert_allclose(coriolis_vector(model, q, qd), c, rtol=0, atol=1e-12)


def test_regressor_and_simulator_terms_are_one_model() -> None:
    """Y π = τ (the regressor identify fits) and the simulator's (B + B_m, bias) equal RNEA's."""
    model = load_robot(COUPLED)
    rng = np.random.default_rng(1)
    q, qd, qdd = rng.uniform(-2, 2, (3, 100, 2))
    for options in (RegressorOptions(), RegressorOptions(friction=("viscous", "coulomb", "offset"))):
        y = regressor(model, q, qd, qdd, options)
        tau = inverse_dynamics(model, q, qd, qdd)
        np.testing.assert_allclose(y @ parameter_vector(model, options), tau.ravel(), rtol=0, atol=1e-12)
    inertia, bias = dynamics_terms(model, q, qd)
    np.testing.assert_allclose(inertia, mass_matrix(model, q, armature=True), rtol=0, atol=1e-14)
    np.testing.assert_allclose(bias, inverse_dynamics(model, q, qd, np.zeros_like(qd)), rtol=0, atol=1e-12)
    tau = inverse_dynamics(model, q, qd, qdd)
    np.testing.assert_allclose(forward_dynamics(model, q, qd, tau), qdd, rtol=0, atol=1e-11)


def test_decoupled_arm_has_b_diagonal_and_constant_and_the_coupled_one_not() -> None:
    rng = np.random.default_rng(2)
    decoupled = analyze_coupling(load_robot(DECOUPLED), 300, rng)
    b = mass_matrix(load_robot(DECOUPLED), decoupled.q)
    assert np.abs(b[:, 0, 1]).max() <= 1e-12
    assert np.ptp(b[:, 0, 0]) <= 1e-12
    assert np.ptp(b[:, 1, 1]) <= 1e-12
    assert decoupled.diagonal_inertia
    assert decoupled.constant_inertia
    assert decoupled.coriolis_max <= 1e-12
    assert decoupled.gravity_depends == (("joint1",), ("joint2",))
    assert decoupled.closure is not None
    assert decoupled.closure["holds"] is True
    assert any("holds" in s and "diagonal and constant" in s for s in decoupled.statements())

    coupled = analyze_coupling(load_robot(COUPLED), 300, rng)
    b = mass_matrix(load_robot(COUPLED), coupled.q)
    # |b12| = 0.1125·|cos(q2 − q1)| over q2 − q1 ∈ [0.4, 2.8]: up to 0.1125·cos(0.4) ≈ 0.104
    assert np.abs(b[:, 0, 1]).max() > 0.05
    assert not coupled.diagonal_inertia
    assert not coupled.constant_inertia
    assert coupled.entry_kind[0][1] == "varying"
    assert coupled.entry_kind[0][0] == "constant"
    assert coupled.closure is not None
    assert coupled.closure["holds"] is False
    np.testing.assert_allclose(coupled.closure["b12_cos"], 2.0 * 0.3 * 0.25 - 1.5 * 0.5 * 0.35)


def _energy(model: RobotModel, q: np.ndarray, qd: np.ndarray, p: dict[str, float]) -> np.ndarray:
    kinetic = 0.5 * np.einsum("ni,nij,nj->n", qd, mass_matrix(model, q, armature=True), qd)
    s1, s2 = np.sin(q[:, 0]), np.sin(q[:, 1])
    # U from the COM heights (Siciliano §7.3.3): y_c1 = lc1 s1, y_c2 = lc2 s2, y_c3 = l2 s2 + lc3 s1,
    # y_c4 = l1 s1 − lc4 s2
    height = (
        p["m1"] * p["lc1"] * s1
        + p["m2"] * p["lc2"] * s2
        + p["m3"] * (p["l2"] * s2 + p["lc3"] * s1)
        + p["m4"] * (p["l1"] * s1 - p["lc4"] * s2)
    )
    return kinetic + p["gravity"] * height


def _rk4_drift(model: RobotModel, p: dict[str, float], h: float, duration: float) -> float:
    q = np.array([[0.4, 2.2]])
    qd = np.array([[1.5, -2.0]])
    e0 = _energy(model, q, qd, p)[0]
    zero = np.zeros_like(q)

    def f(x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return v, forward_dynamics(model, x, v, zero)

    drift = 0.0
    for _ in range(round(duration / h)):
        k1 = f(q, qd)
        k2 = f(q + 0.5 * h * k1[0], qd + 0.5 * h * k1[1])
        k3 = f(q + 0.5 * h * k2[0], qd + 0.5 * h * k2[1])
        k4 = f(q + h * k3[0], qd + h * k3[1])
        q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        qd = qd + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        drift = max(drift, abs(_energy(model, q, qd, p)[0] - e0))
    return drift


def test_energy_is_conserved_unforced_and_frictionless_to_the_integrators_order() -> None:
    """RK4's energy error is O(h⁴): halving h must divide the drift by ≈ 16 (≥ 10 here), and the
    drift at h = 2 ms over 2 s stays below 1e-7 of the energy scale."""
    model = load_robot(COUPLED)
    model = model.with_drives(tuple(Drive(armature=d.armature) for d in model.drives))
    p = _params(COUPLED)
    coarse = _rk4_drift(model, p, 4e-3, 2.0)
    fine = _rk4_drift(model, p, 2e-3, 2.0)
    scale = 0.5 * 0.9 * 2.0**2 + p["gravity"] * 4.0  # ~ kinetic + potential magnitudes (J)
    assert fine <= 1e-7 * scale
    assert coarse / fine >= 10.0


def test_bad_parallelogram_files_are_one_clear_error(tmp_path: Path) -> None:
    text = DECOUPLED.read_text(encoding="utf-8")
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("l5 = 0.7", "l5 = 0.7\nl3 = 0.45"), encoding="utf-8")
    with pytest.raises(
        RobotFileError, match=r"l3 = 0.45 differs from l1 = 0.5: the links do not form a parallelogram"
    ):
        load_robot(bad)
    bad.write_text(text.replace("l5 = 0.7", "l5 = 0.7\nl4 = 0.31"), encoding="utf-8")
    with pytest.raises(RobotFileError, match=r"l4 = 0.31 differs from l2 = 0.3"):
        load_robot(bad)
    bad.write_text(text.replace("m3 = 2.0\n", ""), encoding="utf-8")
    with pytest.raises(RobotFileError, match=r"'m3' is missing"):
        load_robot(bad)
    bad.write_text(text.replace("I2 = 0.015", "I2 = -0.015"), encoding="utf-8")
    with pytest.raises(RobotFileError, match="link 2"):
        load_robot(bad)
    bad.write_text("foo = 1\n" + text, encoding="utf-8")
    with pytest.raises(RobotFileError, match="unknown key"):
        load_robot(bad)
    bad.write_text(text.replace("l5 = 0.7", "l5 = 0.7\nl3 = 0.45"), encoding="utf-8")
    result = CliRunner().invoke(cli, ["linearize", str(bad), "--at", "0.5,2.0", "--json"])
    assert result.exit_code == 1
    assert result.stderr.count("\n") == 1
    assert "bad.toml: l3 = 0.45 differs from l1 = 0.5" in result.stderr
    assert "A parallelogram arm needs l3 = l1 and l4 = l2" in result.stderr
    assert result.stdout == ""
    bad.write_text("foo = 1\n" + text, encoding="utf-8")
    result = CliRunner().invoke(cli, ["analyze", str(bad), "--json"])
    assert result.exit_code == 1
    assert result.stderr.count("\n") == 1
    assert "bad.toml: unknown key(s) 'foo'" in result.stderr


def test_describe_names_the_bodies_and_the_closure() -> None:
    info = describe(load_robot(DECOUPLED))
    assert info["n_dof"] == 2
    assert info["closure"]["bodies"] == ["link1", "link2", "link3", "link4"]
    assert info["closure"]["geometry"]["l3"] == 0.5
    assert info["total_mass"] == pytest.approx(8.5)


@pytest.fixture(scope="module")
def identified(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """trajectory → simulate (no noise, true velocities) → identify on the coupled arm, from the CLI."""
    out = tmp_path_factory.mktemp("para")
    runner = CliRunner()
    robot = str(COUPLED)
    steps = [
        ["-q", "trajectory", robot, "-o", str(out / "traj.csv"), "--rate", "200", "--max-evals", "200",
         "--base-frequency", "0.2", "--seed", "1"],
        ["-q", "simulate", robot, str(out / "traj.csv"), "-o", str(out / "log.csv"), "--torque-noise", "0",
         "--velocity-channel", "true", "--coulomb-eps", "0.1"],
        # the simulator's Coulomb friction is F_c·tanh(q̇/ε) (ε = 0.1 rad/s: a transition the 10 Hz
        # differentiation filter resolves on this 0.2 Hz motion), and it has no offset
        ["-q", "identify", robot, str(out / "log.csv"), "-o", str(out / "id"), "--coulomb", "tanh:0.1",
         "--friction", "viscous", "--friction", "coulomb"],
    ]  # fmt: skip
    for args in steps:
        result = runner.invoke(cli, args)
        assert result.exit_code == 0, (args[1], result.stderr)
    return out


def test_identification_on_a_simulated_log_recovers_the_base_parameters(identified: Path) -> None:
    truth = json.loads((identified / "log.truth.json").read_text())["base_parameters"]["values"]
    model = json.loads((identified / "id" / "model.json").read_text())
    got = {p["name"]: (p["value"], p["rel_std_pct"]) for p in model["parameters"]}
    compared = 0
    for name, value in truth.items():
        if name not in got:
            continue
        estimate, _ = got[name]
        # Noise-free log with the true velocities: what remains is the zero-phase filter's error on
        # q̈ and τ and the filtered Coulomb transitions (friction), measured ≤ 1.3e-4 and ≤ 1.1 %.
        if abs(value) > 0.05:
            friction = name.endswith((".Fv", ".Fc"))
            assert estimate == pytest.approx(value, rel=0.02 if friction else 1e-3), name
            compared += 1
        else:
            assert abs(estimate) < 1e-3, name
    assert compared >= 8


def _run(*args: str) -> Result:
    return CliRunner().invoke(cli, [*args])


def test_torques_with_the_base_model_equal_the_identified_prediction(
    identified: Path, tmp_path: Path
) -> None:
    """`torques --model` (base parameters folded into the nominal π) gives Y_b·β of model.json, which
    `predict` evaluates; here computed from model.json's own columns and values."""
    from dynid.pipeline.dynamics.regressor import regressor as stacked
    from dynid.pipeline.estimation.model_file import read_model
    from dynid.pipeline.logs.ingest import read_log_csv

    model_json = identified / "id" / "model.json"
    out = tmp_path / "tau.csv"
    result = _run(
        "-q",
        "torques",
        str(COUPLED),
        str(identified / "traj.csv"),
        "--model",
        str(model_json),
        "-o",
        str(out),
        "--json",
    )
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["parameters"] == "base"
    mf = read_model(model_json)
    traj = read_log_csv(identified / "traj.csv")
    y = stacked(load_robot(COUPLED), traj.position, traj.velocity, traj.acceleration, mf.options)
    n = load_robot(COUPLED).n_dof
    expected = (y.reshape(-1, n, y.shape[1])[:, :, mf.standard_columns] @ mf.values).reshape(-1, 2)
    np.testing.assert_allclose(read_log_csv(out).effort, expected, rtol=0, atol=1e-9 * np.abs(expected).max())
    for args in (["linearize", "--at", "0.5,2.0", "--json"], ["analyze", "--samples", "30", "--json"]):
        ran = _run("-q", args[0], str(COUPLED), *args[1:], "--model", str(model_json))
        assert ran.exit_code == 0, ran.output


def test_consistent_parameters_in_model_json_are_used(identified: Path, tmp_path: Path) -> None:
    truth = json.loads((identified / "log.truth.json").read_text())["parameters"]
    doc = json.loads((identified / "id" / "model.json").read_text())
    doc["consistent"] = {"parameters": truth}
    path = tmp_path / "model.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    from dynid.pipeline.dynamics.regressor import model_with_parameters
    from dynid.pipeline.stages.use import model_in_use

    use = model_in_use(COUPLED, path)
    assert use.parameters == "consistent"
    expected = model_with_parameters(load_robot(COUPLED), tuple(truth), np.array(list(truth.values())))
    np.testing.assert_array_equal(use.model.inertials, expected.inertials)
    doc["consistent"] = {"parameters": {"link9.m": 1.0}}
    path.write_text(json.dumps(doc), encoding="utf-8")
    result = _run("linearize", str(COUPLED), "--at", "0.5,2.0", "--model", str(path))
    assert result.exit_code == 1
    assert "its consistent parameters do not fit" in result.stderr


def test_a_model_json_of_another_robot_is_refused(identified: Path, tmp_path: Path) -> None:
    model_json = str(identified / "id" / "model.json")
    for args in (
        ["linearize", str(ROBOTS / "planar_2r.toml"), "--at", "0.1,0.2"],
        ["analyze", str(ROBOTS / "ur5.urdf"), "--json"],
        ["torques", str(ROBOTS / "pr.toml"), str(identified / "traj.csv"), "-o", str(tmp_path / "t.csv")],
    ):
        result = _run(*args, "--model", model_json)
        assert result.exit_code == 1, result.output
        assert result.stderr.count("\n") == 1
        assert "model.json:" in result.stderr
        assert "Use the robot file the model was identified with" in result.stderr
    assert not (tmp_path / "t.csv").exists()


def test_cartesian_end_effector_of_the_parallelogram(identified: Path) -> None:
    """The end effector l5 beyond link 4's hinge: p = l1 (c1, s1) − l5 (c2, s2), so
    J = [[−l1 s1, l5 s2], [l1 c1, −l5 c2]]."""
    q = np.array([0.5, 2.0])
    result = _run("cartesian", str(DECOUPLED), "--at", "0.5,2.0", "--frame", "link4", "--point", "0.7,0,0",
                  "--task", "x,y", "--json")  # fmt: skip
    assert result.exit_code == 0, result.output
    jac = np.array(json.loads(result.stdout)["J"])[:2]
    l1, l5 = 0.5, 0.7
    expected = np.array([[-l1 * np.sin(q[0]), l5 * np.sin(q[1])], [l1 * np.cos(q[0]), -l5 * np.cos(q[1])]])
    np.testing.assert_allclose(jac, expected, atol=1e-15)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("l1 = 0.5", "l1 = -0.5", "'l1' must be positive"),
        ("l2 = 0.3", 'l2 = "a"', "'l2' must be a finite number"),
        ("gravity = 9.81", "gravity = [0.0, -9.81]", "'gravity' must be g0 or a list of 3 numbers"),
        ('name = "parallelogram"', 'name = ""', "'name' must be a non-empty string"),
        ('name = "joint2"', 'name = "joint1"', "joint name 'joint1' used twice"),
        ("lower = 1.6", "lower = 3.0", "[[joint]] 2: 'lower' (3.0) must be below 'upper' (2.8)"),
        ("velocity = 2.0\nacceleration = 8.0\neffort = 60", "velocity = 0.0\nacceleration = 8.0\neffort = 60",
         "[[joint]] 1: 'velocity' must be positive"),
        ("viscous = 0.8", "viscous = -0.8", "[[joint]] 1: 'viscous' must be ≥ 0"),
        ("viscous = 0.8", "viscous = 0.8\narmature = 0.1", "give 'armature' or 'rotor_inertia' with"),
        ("gear_ratio = 100.0\nviscous = 0.8", "viscous = 0.8", "'rotor_inertia' and 'gear_ratio' go"),
        ("viscous = 0.8", "viscous = 0.8\nstiffness = 3.0", "[[joint]] 1: unknown key(s) 'stiffness'"),
    ],
)  # fmt: skip
def test_parallelogram_file_errors(old: str, new: str, message: str, tmp_path: Path) -> None:
    text = DECOUPLED.read_text(encoding="utf-8")
    assert old in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(old, new, 1), encoding="utf-8")
    with pytest.raises(RobotFileError) as info:
        load_robot(bad)
    assert message in str(info.value)
    assert str(info.value).startswith(str(bad))


def test_parallelogram_needs_two_joint_tables_or_none(tmp_path: Path) -> None:
    text = DECOUPLED.read_text(encoding="utf-8")
    head = text.split("[[joint]]")[0]
    bad = tmp_path / "one.toml"
    bad.write_text(head + "[[joint]]\nname = 'a'\n", encoding="utf-8")
    with pytest.raises(RobotFileError, match=r"needs exactly two \[\[joint\]\] tables"):
        load_robot(bad)
    bare = tmp_path / "bare.toml"
    bare.write_text(head, encoding="utf-8")
    model = load_robot(bare)
    assert model.joint_names == ("joint1", "joint2")
    assert np.all(model.drive_array() == 0)
    np.testing.assert_array_equal(model.limit_array("lower"), -np.inf)
    np.testing.assert_array_equal(model.gravity, [0.0, -9.81, 0.0])


def test_forward_kinematics_places_the_four_links() -> None:
    """Hinges of the closed chain: link 3 at l2 (c2, s2) along (c1, s1); link 4 at l1 (c1, s1) along
    −(c2, s2); link 3's far end (l3 = l1 along it) meets link 4's (l4 = l2 back along it): the chain
    closes."""
    from dynid.pipeline.dynamics.equations import forward_kinematics

    q = np.array([[0.3, 2.1]])
    frames = forward_kinematics(load_robot(COUPLED), q)[0]
    e1, e2 = np.array([np.cos(0.3), np.sin(0.3), 0]), np.array([np.cos(2.1), np.sin(2.1), 0])
    np.testing.assert_allclose(frames[2, :3, 3], 0.3 * e2, atol=1e-15)
    np.testing.assert_allclose(frames[2, :3, 0], e1, atol=1e-15)
    np.testing.assert_allclose(frames[3, :3, 3], 0.5 * e1, atol=1e-15)
    np.testing.assert_allclose(frames[3, :3, 0], -e2, atol=1e-15)
    np.testing.assert_allclose(
        frames[2, :3, 3] + 0.5 * frames[2, :3, 0], frames[3, :3, 3] - 0.3 * frames[3, :3, 0], atol=1e-15
    )
