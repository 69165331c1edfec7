"""Payload identification (`dynid payload`), folding it into an export, and drive gains from currents.

Known truth: a perturbed UR5 (the arm) and the same arm with a payload rigidly added to its last
body; torques (or currents τ/k) from the lead's inverse dynamics with 1 % Gaussian noise.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.estimation.model_file import read_model
from dynid.pipeline.logs.log import Log, write_log_csv
from dynid.pipeline.model.load import load_robot
from helpers.physical import exact_states, perturbed_truth, raw_current_log, with_payload

FRICTION = ("--friction", "viscous", "--friction", "coulomb")


def _run(*args: object):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def _box(mass: float, a: float, b: float, c: float) -> np.ndarray:
    """Inertia about the COM of a solid box a×b×c (m)."""
    return mass / 12 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


@pytest.fixture(scope="module")
def arm(tmp_path_factory, robots_dir):
    folder = tmp_path_factory.mktemp("payload")
    robot = robots_dir / "ur5.urdf"
    truth = perturbed_truth(load_robot(robot), 10.0, seed=3)
    write_log_csv(folder / "arm.csv", exact_states(truth, 12.0, 100.0, seed=0, noise_pct=1.0, noise_seed=5))
    assert _run("regressor", robot, folder / "arm.csv", "-o", folder / "arm.npz", *FRICTION).exit_code == 0
    assert _run("solve", folder / "arm.npz", "-o", folder / "model.json").exit_code == 0
    return {"folder": folder, "robot": robot, "truth": truth}


@pytest.mark.parametrize(
    ("mass", "com"),
    [(0.5, (0.02, 0.0, 0.01)), (3.0, (-0.04, 0.05, 0.06))],
)
def test_payload_mass_and_com_within_the_issue_s_bounds_and_covered_by_sigma(arm, tmp_path, mass, com):
    com = np.array(com)
    assert 0.02 <= np.linalg.norm(com) <= 0.10
    loaded = with_payload(arm["truth"], mass, com, _box(mass, 0.08, 0.06, 0.05))
    log = tmp_path / "loaded.csv"
    write_log_csv(log, exact_states(loaded, 12.0, 100.0, seed=1, noise_pct=1.0, noise_seed=6))
    out = tmp_path / "payload.json"
    result = _run("payload", arm["robot"], arm["folder"] / "model.json", log, "-o", out, "--json")
    assert result.exit_code == 0, result.stderr
    doc = json.loads(result.stdout)
    assert doc == json.loads(out.read_text(encoding="utf-8"))
    assert doc["frame"] == {"joint": "wrist_3_joint", "link": "wrist_3_link"}
    m, sm = doc["mass"]["value"], doc["mass"]["std"]
    c, sc = np.array(doc["com"]["value"]), np.array(doc["com"]["std"])
    assert abs(m - mass) <= 0.02 * mass
    assert np.linalg.norm(c - com) <= 0.005
    assert abs(m - mass) <= 3 * sm
    assert np.all(np.abs(c - com) <= 3 * sc + 1e-12)


def test_mass_and_com_only_for_a_point_mass(arm, tmp_path):
    mass, com = 1.5, np.array([0.03, -0.02, 0.06])
    loaded = with_payload(arm["truth"], mass, com, np.zeros((3, 3)))
    log = tmp_path / "loaded.csv"
    write_log_csv(log, exact_states(loaded, 12.0, 100.0, seed=2, noise_pct=1.0, noise_seed=7))
    out = tmp_path / "payload.json"
    result = _run("payload", arm["robot"], arm["folder"] / "model.json", log, "-o", out, "--mass-com-only")
    assert result.exit_code == 0, result.stderr
    doc = json.loads(out.read_text(encoding="utf-8"))
    assert doc["mode"] == "mass-com"
    assert doc["inertia_com"] is None
    assert abs(doc["mass"]["value"] - mass) <= 3 * doc["mass"]["std"]
    assert np.all(np.abs(np.array(doc["com"]["value"]) - com) <= 3 * np.array(doc["com"]["std"]))
    assert "mass 1.5" in result.stderr
    assert result.stdout == ""  # data in the file (or on stdout with --json), messages on stderr


def test_export_folds_the_payload_into_the_last_link(arm, tmp_path):
    mass, com = 2.0, np.array([0.0, 0.04, 0.05])
    loaded = with_payload(arm["truth"], mass, com, _box(mass, 0.1, 0.1, 0.1))
    log = tmp_path / "loaded.csv"
    write_log_csv(log, exact_states(loaded, 12.0, 100.0, seed=1, noise_pct=1.0, noise_seed=8))
    folder = arm["folder"]
    assert _run("payload", arm["robot"], folder / "model.json", log, "-o", tmp_path / "p.json").exit_code == 0
    assert _run("physical", arm["robot"], folder / "model.json", "-o", tmp_path / "phys.json").exit_code == 0
    plain, with_tool = tmp_path / "arm.urdf", tmp_path / "tool.urdf"
    assert _run("export", arm["robot"], tmp_path / "phys.json", "-o", plain).exit_code == 0
    result = _run(
        "export", arm["robot"], tmp_path / "phys.json", "-o", with_tool, "--payload", tmp_path / "p.json"
    )
    assert result.exit_code == 0, result.stderr
    payload = np.array(json.loads((tmp_path / "p.json").read_text(encoding="utf-8"))["standard"]["values"])
    a, b = load_robot(plain), load_robot(with_tool)
    np.testing.assert_allclose(np.asarray(b.inertials)[-1], np.asarray(a.inertials)[-1] + payload, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(b.inertials)[:-1], np.asarray(a.inertials)[:-1], rtol=1e-15)


def test_a_log_that_does_not_move_the_wrist_is_refused_naming_it(arm, tmp_path):
    loaded = with_payload(arm["truth"], 1.0, np.array([0.0, 0.0, 0.05]), np.zeros((3, 3)))
    states = exact_states(loaded, 8.0, 100.0, seed=1)
    q = states.position.copy()
    q[:, 3:] = q[0, 3:]
    qd, qdd = states.velocity.copy(), states.acceleration.copy()
    qd[:, 3:] = 0.0
    qdd[:, 3:] = 0.0
    from dynid.pipeline.dynamics.equations import inverse_dynamics

    tau = inverse_dynamics(loaded, q, qd, qdd)
    log = tmp_path / "still_wrist.csv"
    write_log_csv(log, Log(states.t_ns, loaded.joint_names, q, qd, qdd, tau, source="truth"))
    out = tmp_path / "p.json"
    result = _run("payload", arm["robot"], arm["folder"] / "model.json", log, "-o", out)
    assert result.exit_code == 1
    assert "does not excite the payload" in result.stderr
    assert "wrist_1_joint, wrist_2_joint, wrist_3_joint never move" in result.stderr
    assert "--mass-com-only" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_a_failing_payload_run_leaves_the_previous_output_untouched(arm, tmp_path):
    loaded = with_payload(arm["truth"], 1.0, np.array([0.0, 0.02, 0.05]), np.zeros((3, 3)))
    write_log_csv(tmp_path / "good.csv", exact_states(loaded, 8.0, 100.0, seed=1, noise_pct=1.0))
    out = tmp_path / "out"
    out.mkdir()
    target = out / "payload.json"
    model = arm["folder"] / "model.json"
    assert _run("payload", arm["robot"], model, tmp_path / "good.csv", "-o", target).exit_code == 0
    before = (target.read_bytes(), target.stat().st_mtime_ns)
    bad = tmp_path / "bad.csv"
    bad.write_text("t,q_a\n0,1\n", encoding="utf-8")
    assert _run("payload", arm["robot"], model, bad, "-o", target).exit_code == 1
    assert (target.read_bytes(), target.stat().st_mtime_ns) == before
    assert [p.name for p in out.iterdir()] == ["payload.json"]


def test_a_payload_log_of_another_robot_is_refused(arm, tmp_path, robots_dir):
    panda = load_robot(robots_dir / "panda.urdf")
    log = tmp_path / "panda.csv"
    write_log_csv(log, exact_states(panda, 4.0, 100.0, seed=0))
    result = _run("payload", arm["robot"], arm["folder"] / "model.json", log, "-o", tmp_path / "p.json")
    assert result.exit_code == 1
    assert str(log) in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "p.json").exists()


def test_export_refuses_a_payload_file_that_is_not_one(arm, tmp_path):
    assert (
        _run("physical", arm["robot"], arm["folder"] / "model.json", "-o", tmp_path / "phys.json").exit_code
        == 0
    )
    bogus = tmp_path / "bogus.json"
    bogus.write_text('{"format": "something-else"}', encoding="utf-8")
    result = _run(
        "export", arm["robot"], tmp_path / "phys.json", "-o", tmp_path / "x.urdf", "--payload", bogus
    )
    assert result.exit_code == 1
    assert "cannot be read as a payload" in result.stderr
    assert not (tmp_path / "x.urdf").exists()


# --------------------------------------------------------------------------- drive gains


GAINS = np.array([12.0, 15.0, 9.0, 3.5, 3.0, 2.5])


@pytest.fixture(scope="module")
def current_logs(tmp_path_factory, robots_dir):
    folder = tmp_path_factory.mktemp("currents")
    robot = robots_dir / "ur5.urdf"
    truth = perturbed_truth(load_robot(robot), 10.0, seed=4)
    loaded = with_payload(truth, 3.0, np.array([0.05, 0.05, 0.10]), np.zeros((3, 3)))
    common = {"duration_s": 10.0, "rate_hz": 200.0, "noise_pct": 1.0}
    raw_current_log(truth, folder / "free.csv", GAINS, seed=0, noise_seed=1, **common)
    raw_current_log(loaded, folder / "loaded.csv", GAINS, seed=0, noise_seed=2, **common)
    raw_current_log(loaded, folder / "other.csv", GAINS, seed=5, noise_seed=3, **common)
    return {"folder": folder, "robot": robot}


def _identify_gains(logs, out, *extra):
    return _run(
        "identify",
        logs["robot"],
        logs["folder"] / "free.csv",
        "-o",
        out,
        *FRICTION,
        "--effort-kind",
        "current",
        "--drive-gains",
        "identify",
        *extra,
    )


def test_drive_gains_recovered_within_one_percent(current_logs, tmp_path):
    result = _identify_gains(
        current_logs,
        tmp_path,
        "--payload-log",
        current_logs["folder"] / "loaded.csv",
        "--payload-mass",
        "3.0",
        "--payload-com",
        "0.05,0.05,0.10",
        "--json",
    )
    assert result.exit_code == 0, result.stderr
    mf = read_model(tmp_path / "model.json")
    assert mf.drive_gains is not None
    gains, std = mf.drive_gains.gains, mf.drive_gains.std
    np.testing.assert_allclose(gains, GAINS, rtol=0.01)
    assert np.all(std > 0)
    assert json.loads(result.stdout)["drive_gains"] == json.loads(json.dumps(mf.drive_gains.to_dict()))
    assert "drive gains (N·m/A)" in result.stderr
    # The model is then identified on torques k·i: its efforts are torques.
    assert mf.data.effort_kind == "torque"


def test_drive_gains_refuse_a_different_motion(current_logs, tmp_path):
    result = _identify_gains(
        current_logs, tmp_path, "--payload-log", current_logs["folder"] / "other.csv", "--payload-mass", "3.0"
    )
    assert result.exit_code == 1
    assert "moves differently from the unloaded log" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "model.json").exists()


def test_drive_gains_refuse_a_payload_too_light(current_logs, tmp_path):
    # The unloaded log again with a claimed 1 g payload: far too little known torque to fix the gains' scale.
    result = _identify_gains(
        current_logs,
        tmp_path,
        "--payload-log",
        current_logs["folder"] / "free.csv",
        "--payload-mass",
        "0.001",
    )
    assert result.exit_code == 1
    assert "too light to determine the drive gains" in result.stderr
    assert not (tmp_path / "model.json").exists()


def test_drive_gain_usage_errors_exit_2(current_logs, tmp_path):
    result = _identify_gains(current_logs, tmp_path, "--payload-log", current_logs["folder"] / "loaded.csv")
    assert result.exit_code == 2
    assert "--payload-mass" in result.stderr
    result = _run(
        "identify",
        current_logs["robot"],
        current_logs["folder"] / "free.csv",
        "-o",
        tmp_path,
        "--payload-mass",
        "1",
    )
    assert result.exit_code == 2
    assert "--drive-gains identify" in result.stderr


def test_drive_gains_exclude_given_torque_constants(current_logs, tmp_path):
    result = _identify_gains(
        current_logs,
        tmp_path,
        "--payload-log",
        current_logs["folder"] / "loaded.csv",
        "--payload-mass",
        "3.0",
        "--torque-constants",
        "1",
    )
    assert result.exit_code == 1
    assert "exclude each other" in result.stderr


def test_payload_in_a_named_frame_is_the_flange_estimate_moved_there(arm, tmp_path, pin):
    """--frame tool0: COM in tool0 = the flange COM through Pinocchio's tool0 placement in the flange;
    the truth is within 3 σ there too (σ carried through the change of frame)."""
    mass, com = 2.0, np.array([0.01, 0.03, 0.07])
    loaded = with_payload(arm["truth"], mass, com, _box(mass, 0.08, 0.06, 0.05))
    log = tmp_path / "loaded.csv"
    write_log_csv(log, exact_states(loaded, 12.0, 100.0, seed=1, noise_pct=1.0, noise_seed=6))
    out = tmp_path / "payload.json"
    model = arm["folder"] / "model.json"
    result = _run("payload", arm["robot"], model, log, "-o", out, "--frame", "tool0", "--json")
    assert result.exit_code == 0, result.stderr
    doc = json.loads(result.stdout)
    assert doc["frame"] == {"joint": "wrist_3_joint", "link": "wrist_3_link"}
    in_frame = doc["in_frame"]
    assert in_frame["name"] == "tool0"
    pmodel = pin.buildModelFromUrdf(str(arm["robot"]))
    tool0 = pmodel.frames[pmodel.getFrameId("tool0")].placement  # in wrist_3_joint's frame
    np.testing.assert_allclose(
        in_frame["com"]["value"], tool0.actInv(np.array(doc["com"]["value"])), atol=1e-12
    )
    truth_in_tool0 = tool0.actInv(com)
    assert np.all(
        np.abs(np.array(in_frame["com"]["value"]) - truth_in_tool0) <= 3 * np.array(in_frame["com"]["std"])
    )
    rot = tool0.rotation
    np.testing.assert_allclose(
        in_frame["inertia_com"]["value"], rot.T @ np.array(doc["inertia_com"]["value"]) @ rot, atol=1e-12
    )
    assert "COM in the tool0 frame" in result.stderr


def test_payload_frame_must_move_with_the_flange(arm, tmp_path):
    log = tmp_path / "loaded.csv"
    write_log_csv(log, exact_states(arm["truth"], 3.0, 100.0, seed=1))
    result = _run(
        "payload",
        arm["robot"],
        arm["folder"] / "model.json",
        log,
        "-o",
        tmp_path / "p.json",
        "--frame",
        "forearm_link",
    )
    assert result.exit_code == 1
    assert "moves with link 'forearm_link', not with the flange 'wrist_3_link'" in result.stderr
