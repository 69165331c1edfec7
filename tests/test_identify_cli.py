"""The identification commands through the CLI: outputs, JSON contract, exit codes 0/1/2/3."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.logs.log import Log, write_log_csv
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import Drive
from helpers.identify import sines, with_friction

SUMMARY_KEYS = {
    "n_samples",
    "n_columns",
    "rank",
    "cond",
    "cond_scaled",
    "relative_error",
    "per_joint",
    "parameters",
}


def _run(*args: str):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture(scope="module")
def robot(robots_dir):
    return robots_dir / "articulated_3r.toml"


@pytest.fixture(scope="module")
def raw_logs(tmp_path_factory, robot):
    """Two raw logs (positions and noisy torques, no velocities) of the same arm, different motions."""
    model = with_friction(load_robot(robot))
    folder = tmp_path_factory.mktemp("logs")
    out = []
    for seed in (0, 1):
        t, q, qd, qdd = sines(model, 20.0, 200.0, seed=seed)
        tau = inverse_dynamics(model, q, qd, qdd)
        tau += np.random.default_rng(seed + 10).normal(size=tau.shape) * 0.02
        log = Log(
            np.round(t * 1e9).astype(np.int64) + 1_700_000_000_000_000_000,
            model.joint_names,
            q,
            effort=tau,
            source="test",
        )
        path = folder / f"log{seed}.csv"
        write_log_csv(path, log)
        out.append((path, log))
    return out


@pytest.fixture(scope="module")
def identified(tmp_path_factory, robot, raw_logs):
    outdir = tmp_path_factory.mktemp("out")
    # The spectrum rule, whose upper clip (0.1·rate) the tests of the staged path rely on; the
    # default (cross-validation) is tested in test_accuracy_defaults.py.
    result = _run("identify", robot, raw_logs[0][0], "-o", outdir, "--json", "--cutoff", "spectrum")
    assert result.exit_code == 0, result.stderr
    return outdir, json.loads(result.stdout), result


def test_identify_writes_its_four_files_and_a_json_summary(identified):
    outdir, summary, result = identified
    for name in ("model.json", "report.md", "report.html", "states.csv", "states.csv.json"):
        assert (outdir / name).is_file(), name
    assert set(summary) >= SUMMARY_KEYS
    assert summary["n_columns"] == 42
    assert summary["rank"] == len(summary["parameters"])
    assert {"joint", "rms", "rel_rms"} <= set(summary["per_joint"][0])
    assert {"name", "value", "std", "rel_std_pct"} <= set(summary["parameters"][0])
    assert summary["relative_error"] < 0.05
    # The settings in effect are printed, defaults marked.
    assert "friction viscous+coulomb+offset (default)" in result.stderr
    assert "q̇ from positions (default: the log has no velocities)" in result.stderr


def test_model_json_is_readable_and_complete(identified, robot):
    outdir, _summary, _ = identified
    doc = json.loads((outdir / "model.json").read_text())
    import hashlib

    assert doc["robot"]["sha256"] == hashlib.sha256(Path(robot).read_bytes()).hexdigest()
    assert doc["joint_names"] == list(load_robot(robot).joint_names)
    assert len(doc["regressor"]["columns"]) == 42
    r = len(doc["parameters"])
    assert np.array(doc["base"]["combination"]).shape == (r, 42)
    assert np.array(doc["covariance"]).shape == (r, r)
    assert doc["differentiation"]["config"]["method"] == "butterworth"
    assert doc["dynid_version"]
    assert doc["parameters"][0]["definition"].startswith(doc["parameters"][0]["name"] + " = ")


def test_staged_commands_give_the_same_model(tmp_path, identified, robot):
    outdir, summary, _ = identified
    states = outdir / "states.csv"
    assert _run("regressor", robot, states, "-o", tmp_path / "reg.npz").exit_code == 0
    solved = _run("solve", tmp_path / "reg.npz", "-o", tmp_path / "model.json", "--json")
    assert solved.exit_code == 0, solved.stderr
    staged = json.loads(solved.stdout)
    a = np.array([p["value"] for p in staged["parameters"]])
    b = np.array([p["value"] for p in summary["parameters"]])
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9 * np.abs(b).max())
    for fmt in ("md", "html"):
        rep = _run("report", tmp_path / "model.json", "-o", tmp_path / f"r.{fmt}")
        assert rep.exit_code == 0, rep.stderr
    assert "<svg xmlns='http://www.w3.org/2000/svg'" in (tmp_path / "r.html").read_text()


def test_identify_on_mcap_equals_csv(tmp_path, identified, robot, raw_logs):
    from helpers.logs import messages_from_log, write_messages_mcap

    _, summary, _ = identified
    _path, log = raw_logs[0]
    mcap = write_messages_mcap(tmp_path / "log.mcap", messages_from_log(log))
    result = _run("identify", robot, mcap, "-o", tmp_path / "out", "--json", "--cutoff", "spectrum")
    assert result.exit_code == 0, result.stderr
    got = np.array([p["value"] for p in json.loads(result.stdout)["parameters"]])
    want = np.array([p["value"] for p in summary["parameters"]])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * np.abs(want).max())


def test_identify_on_two_logs(tmp_path, robot, raw_logs):
    result = _run("identify", robot, raw_logs[0][0], raw_logs[1][0], "-o", tmp_path, "--json")
    assert result.exit_code == 0, result.stderr
    one = json.loads(result.stdout)
    states = np.loadtxt(tmp_path / "states.csv", delimiter=",", skiprows=1)
    assert one["n_samples"] == states.shape[0]
    assert np.all(np.diff(states[:, 0]) > 0)


def test_predict_and_validate_on_another_log(tmp_path, identified, robot, raw_logs):
    outdir, _, _ = identified
    other = raw_logs[1][0]
    pred = _run("predict", robot, outdir / "model.json", other, "-o", tmp_path / "pred.csv")
    assert pred.exit_code == 0, pred.stderr
    header = (tmp_path / "pred.csv").read_text().splitlines()[0].split(",")
    names = load_robot(robot).joint_names
    assert header == ["t"] + [f"tau_{j}" for j in names]
    val = _run("validate", robot, outdir / "model.json", other, "--json")
    assert val.exit_code == 0, val.stderr
    table = json.loads(val.stdout)
    assert [r["joint"] for r in table["per_joint"]] == list(names)
    # Noise 0.02 N·m on torques of several N·m: a good model validates to a few percent.
    assert max(r["rel_rms"] for r in table["per_joint"]) < 0.05
    text = _run("validate", robot, outdir / "model.json", other)
    assert text.exit_code == 0
    assert "relative RMS" in text.stdout


def test_predict_on_states_uses_their_derivatives(tmp_path, identified, robot):
    outdir, _, _ = identified
    states = outdir / "states.csv"
    res = _run("predict", robot, outdir / "model.json", states, "-o", tmp_path / "p.csv")
    assert res.exit_code == 0
    assert "states log" in res.stderr
    pred = np.loadtxt(tmp_path / "p.csv", delimiter=",", skiprows=1)
    st = np.loadtxt(states, delimiter=",", skiprows=1)
    n = 3
    measured = st[:, 1 + 3 * n : 1 + 4 * n]
    # The model's relative error is over the rows it was fitted on: per joint, |q̇| ≥ --min-speed.
    doc = json.loads((outdir / "model.json").read_text())
    qd = st[:, 1 + n : 1 + 2 * n]
    kept = np.abs(qd) >= doc["data"]["row_selection"]["min_speed"]
    err = (measured - pred[:, 1:])[kept]
    rel = np.linalg.norm(err) / np.linalg.norm(measured[kept])
    assert rel == pytest.approx(doc["metrics"]["relative_error"], rel=1e-6)


def test_quality_gate_exits_3_after_writing(tmp_path, identified, robot, raw_logs):
    outdir, _, _ = identified
    assert _run("regressor", robot, outdir / "states.csv", "-o", tmp_path / "reg.npz").exit_code == 0
    result = _run("solve", tmp_path / "reg.npz", "-o", tmp_path / "m.json", "--max-cond", "1.0001")
    assert result.exit_code == 3
    assert "quality gate failed" in result.stderr
    assert "--max-cond" in result.stderr
    assert (tmp_path / "m.json").is_file()
    result = _run("solve", tmp_path / "reg.npz", "-o", tmp_path / "m2.json", "--max-rel-std", "1e-9")
    assert result.exit_code == 3
    assert "--max-rel-std" in result.stderr
    assert _run("solve", tmp_path / "reg.npz", "-o", tmp_path / "m3.json", "--max-cond", "1e6").exit_code == 0
    result = _run("identify", robot, raw_logs[0][0], "-o", tmp_path / "id", "--max-cond", "1.0001")
    assert result.exit_code == 3
    assert (tmp_path / "id" / "report.html").is_file()
    res = _run("validate", robot, outdir / "model.json", raw_logs[1][0], "--max-rel-error", "1e-6")
    assert res.exit_code == 3
    assert "--max-rel-error" in res.stderr


def test_usage_errors_exit_2(tmp_path, robot, raw_logs):
    assert _run("identify", robot, raw_logs[0][0], "-o", tmp_path, "--coulomb", "tanh:-1").exit_code == 2
    assert _run("identify", robot, raw_logs[0][0], "-o", tmp_path, "--weighting", "magic").exit_code == 2
    assert _run("identify", robot, "-o", tmp_path).exit_code == 2
    assert not (tmp_path / "model.json").exists()


def test_bad_input_exits_1_with_one_line_and_no_output(tmp_path, robot, raw_logs):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x\n0,1\n0.1,2\n")
    out = tmp_path / "out"
    result = _run("identify", robot, bad, "-o", out)
    assert result.exit_code == 1
    assert result.stderr.startswith("Error: ")
    assert len(result.stderr.strip().splitlines()) == 1
    assert "Traceback" not in result.stderr
    assert not (out / "model.json").exists()
    assert not (out / "states.csv").exists()
    bad_model = tmp_path / "m.json"
    bad_model.write_text("{}")
    res = _run("validate", robot, bad_model, raw_logs[1][0])
    assert res.exit_code == 1
    assert "not a dynid model.json" in res.stderr


def test_failed_run_leaves_previous_outputs_untouched(tmp_path, robot, raw_logs):
    assert _run("identify", robot, raw_logs[0][0], "-o", tmp_path).exit_code == 0
    before = (tmp_path / "model.json").read_bytes()
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x\n0,1\n")
    assert _run("identify", robot, bad, "-o", tmp_path).exit_code == 1
    assert (tmp_path / "model.json").read_bytes() == before
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".part")]


def test_a_joint_that_never_moves_is_named(tmp_path, robots_dir):
    robot = robots_dir / "articulated_3r.toml"
    model = with_friction(load_robot(robot))
    t, q, qd, qdd = sines(model, 20.0, 200.0)
    q[:, 1], qd[:, 1], qdd[:, 1] = 0.4, 0.0, 0.0
    tau = inverse_dynamics(model, q, qd, qdd) + np.random.default_rng(0).normal(size=q.shape) * 0.01
    t_ns = np.round(t * 1e9).astype(np.int64)
    path = tmp_path / "still.csv"
    write_log_csv(path, Log(t_ns, model.joint_names, q, effort=tau))
    result = _run("identify", robot, path, "-o", tmp_path / "out")
    assert result.exit_code == 1
    j = model.joint_names[1]
    assert f"{j} never move" in result.stderr
    assert f"{j}.Fv" in result.stderr
    assert "--allow-rank-deficient" in result.stderr
    assert not (tmp_path / "out" / "model.json").exists()
    states = tmp_path / "states.csv"
    write_log_csv(states, Log(t_ns, model.joint_names, q, qd, qdd, tau))
    assert _run("regressor", robot, states, "-o", tmp_path / "reg.npz").exit_code == 0
    assert _run("solve", tmp_path / "reg.npz", "-o", tmp_path / "m.json").exit_code == 1
    ok = _run("solve", tmp_path / "reg.npz", "-o", tmp_path / "m.json", "--allow-rank-deficient", "--json")
    assert ok.exit_code == 0
    assert f"{j}.Fv" in json.loads(ok.stdout)["dropped"]


def test_commands_have_help_with_an_example():
    for name in ("regressor", "solve", "report", "identify", "predict", "validate"):
        res = _run(name, "--help")
        assert res.exit_code == 0, name
        assert "Example" in res.stdout, name


def test_friction_and_coulomb_options_change_the_columns(tmp_path, identified, robot):
    outdir, _, _ = identified
    res = _run(
        "regressor",
        robot,
        outdir / "states.csv",
        "-o",
        tmp_path / "reg.npz",
        "--friction",
        "viscous",
        "--no-armature",
        "--coulomb",
        "tanh:0.05",
    )
    assert res.exit_code == 0, res.stderr
    solved = _run("solve", tmp_path / "reg.npz", "-o", tmp_path / "model.json", "--json")
    assert json.loads(solved.stdout)["n_columns"] == 33
    doc = json.loads((tmp_path / "model.json").read_text())
    assert doc["regressor"]["options"] == {"friction": ["viscous"], "coulomb_eps": 0.05, "armature": False}
    none = _run(
        "regressor",
        robot,
        outdir / "states.csv",
        "-o",
        tmp_path / "r0.npz",
        "--friction",
        "none",
        "--no-armature",
    )
    assert none.exit_code == 0
    solved = _run("solve", tmp_path / "r0.npz", "-o", tmp_path / "m0.json", "--json")
    assert json.loads(solved.stdout)["n_columns"] == 30


def test_drive_free_model_recovers_the_urdf_free_truth(tmp_path, robots_dir):
    # A model without friction: with no drive columns, the rigid-body base parameters are exact.
    robot = robots_dir / "planar_2r.toml"
    model = load_robot(robot).with_drives((Drive(), Drive()))
    t, q, qd, qdd = sines(model, 15.0, 200.0)
    tau = inverse_dynamics(model, q, qd, qdd)
    path = tmp_path / "states.csv"
    write_log_csv(path, Log(np.round(t * 1e9).astype(np.int64), model.joint_names, q, qd, qdd, tau))
    assert (
        _run(
            "regressor", robot, path, "-o", tmp_path / "reg.npz", "--friction", "none", "--no-armature"
        ).exit_code
        == 0
    )
    res = _run("solve", tmp_path / "reg.npz", "-o", tmp_path / "m.json", "--json")
    assert res.exit_code == 0, res.stderr
    assert json.loads(res.stdout)["relative_error"] < 1e-10


# --------------------------------------------------------------------------- staged path ≡ identify


def _numbers(doc: dict) -> dict:
    """The estimate's numbers in a model.json: everything but the data/provenance records."""
    return {
        "parameters": [(p["name"], p["value"], p["std"], p["rel_std_pct"]) for p in doc["parameters"]],
        "covariance": doc["covariance"],
        "estimation": {k: v for k, v in doc["estimation"].items()},
        "metrics": doc["metrics"],
        "base": doc["base"],
    }


def _assert_same_numbers(a, b, path="") -> None:
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            _assert_same_numbers(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), path
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_same_numbers(x, y, f"{path}[{k}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert a == b, path  # bit for bit: the two paths reduce the same samples the same way
    else:
        assert a == b, path


def test_regressor_then_solve_gives_identify_s_model_std_included(tmp_path, identified, robot):
    outdir, _summary, _ = identified
    assert _run("regressor", robot, outdir / "states.csv", "-o", tmp_path / "reg.npz").exit_code == 0
    assert _run("solve", tmp_path / "reg.npz", "-o", tmp_path / "model.json").exit_code == 0
    staged = json.loads((tmp_path / "model.json").read_text())
    one_shot = json.loads((outdir / "model.json").read_text())
    # The states are low-pass filtered (the positions are exact, so the spectrum puts the cutoffs
    # at their upper clip, 0.1·rate = 20 Hz, a fifth of Nyquist), so the residuals are correlated
    # (τ > 1) and the σ that accounts for it is larger than the white-noise σ: a real difference
    # for the paths to agree on.
    assert min(j["residual_tau"] for j in one_shot["metrics"]["per_joint"]) > 1.2
    std = np.array([p["std"] for p in one_shot["parameters"]])
    assert np.median(std / np.array(one_shot["estimation"]["std_white"])) > 1.1
    _assert_same_numbers(_numbers(staged), _numbers(one_shot))


# --------------------------------------------------------------------------- predict's time axis


def _true_torque(robot, log_seed: int, t: np.ndarray) -> np.ndarray:
    """The noise-free torques of raw log `log_seed` of the `raw_logs` fixture, at times t (s)."""
    model = with_friction(load_robot(robot))
    t_all, q, qd, qdd = sines(model, 20.0, 200.0, seed=log_seed)
    tau = inverse_dynamics(model, q, qd, qdd)
    return np.column_stack([np.interp(t, t_all, tau[:, j]) for j in range(model.n_dof)])


def test_predict_times_are_the_input_log_s_own_times(tmp_path, identified, robot, raw_logs):
    outdir, _, _ = identified
    path, _log = raw_logs[1]
    assert _run("predict", robot, outdir / "model.json", path, "-o", tmp_path / "p.csv").exit_code == 0
    pred = np.loadtxt(tmp_path / "p.csv", delimiter=",", skiprows=1)
    t_in = np.loadtxt(path, delimiter=",", skiprows=1, usecols=0)
    # The filter's edge trim drops samples at both ends: the first prediction is not at t = 0 but
    # at the input's own time of that sample.
    assert pred[0, 0] > 0.1
    k = np.searchsorted(t_in, pred[:, 0])
    np.testing.assert_array_equal(t_in[k], pred[:, 0])
    assert np.all(np.diff(k) == 1)
    # Aligned: the prediction matches the true torque at those times (off by 0.1 s it would not).
    truth = _true_torque(robot, 1, pred[:, 0])
    aligned = np.linalg.norm(pred[:, 1:] - truth)
    assert aligned <= 0.02 * np.linalg.norm(truth)
    # Counted from the first kept sample instead, the same predictions miss by far more.
    early = _true_torque(robot, 1, pred[:, 0] - pred[0, 0])
    assert np.linalg.norm(pred[:, 1:] - early) > 3 * aligned


def test_predict_times_follow_a_csv_s_own_clock(tmp_path, identified, robot, raw_logs):
    # A vendor CSV (no sidecar) whose time column starts at 100 s: t keeps that clock.
    outdir, _, _ = identified
    _path, log = raw_logs[1]
    names = log.joint_names
    t = 100.0 + np.arange(log.n_samples) / 200.0
    vendor = tmp_path / "vendor.csv"
    header = ["time"] + [f"pos_{j}" for j in names] + [f"eff_{j}" for j in names]
    rows = np.column_stack([t, log.position, log.effort])
    vendor.write_text(",".join(header) + "\n" + "\n".join(",".join(map(repr, r)) for r in rows.tolist()))
    res = _run(
        "predict", robot, outdir / "model.json", vendor, "-o", tmp_path / "p.csv",
        "--position", "pos_{joint}", "--effort", "eff_{joint}",
    )  # fmt: skip
    assert res.exit_code == 0, res.stderr
    pred = np.loadtxt(tmp_path / "p.csv", delimiter=",", skiprows=1)
    k = np.searchsorted(t, pred[:, 0] - 1e-9)
    np.testing.assert_allclose(pred[:, 0], t[k], rtol=0, atol=1e-9)
    truth = _true_torque(robot, 1, pred[:, 0] - 100.0)
    assert np.linalg.norm(pred[:, 1:] - truth) <= 0.02 * np.linalg.norm(truth)


def test_predict_times_of_an_mcap_count_from_its_first_message(tmp_path, identified, robot, raw_logs):
    # An MCAP has no time column: t counts from its first message, as `dynid ingest` writes it.
    from helpers.logs import messages_from_log, write_messages_mcap

    outdir, _, _ = identified
    path, log = raw_logs[1]
    mcap = write_messages_mcap(tmp_path / "log.mcap", messages_from_log(log))
    assert _run("predict", robot, outdir / "model.json", mcap, "-o", tmp_path / "m.csv").exit_code == 0
    assert _run("predict", robot, outdir / "model.json", path, "-o", tmp_path / "c.csv").exit_code == 0
    from_mcap = np.loadtxt(tmp_path / "m.csv", delimiter=",", skiprows=1)
    from_csv = np.loadtxt(tmp_path / "c.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(from_mcap[:, 0], from_csv[:, 0])
    assert _run("ingest", robot, mcap, "-o", tmp_path / "ingested.csv").exit_code == 0
    t_ingested = np.loadtxt(tmp_path / "ingested.csv", delimiter=",", skiprows=1, usecols=0)
    assert np.all(np.isin(from_mcap[:, 0], t_ingested))


# --------------------------------------------------------------------------- rank-deficiency message


def _error_line(result) -> str:
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("Error: ")
    return lines[0]


def test_rank_deficiency_is_one_line_naming_the_log_and_each_parameter_once(tmp_path, robots_dir):
    robot = robots_dir / "articulated_3r.toml"
    model = with_friction(load_robot(robot))
    t, q, qd, qdd = sines(model, 20.0, 200.0)
    q[:, 1], qd[:, 1], qdd[:, 1] = 0.4, 0.0, 0.0
    tau = inverse_dynamics(model, q, qd, qdd) + np.random.default_rng(0).normal(size=q.shape) * 0.01
    path = tmp_path / "still_joint.csv"
    write_log_csv(path, Log(np.round(t * 1e9).astype(np.int64), model.joint_names, q, effort=tau))
    j = model.joint_names[1]
    # By default the still joint's rows (all slower than --min-speed) leave its equations: also its
    # static gravity terms are unexcited then, so the list is longer; the joint is named all the same.
    result = _run("identify", robot, path, "-o", tmp_path / "out")
    assert result.exit_code == 1
    assert f"{j} never moves" in _error_line(result)
    # With every row kept, the static rows determine the gravity terms: the short list names each once.
    result = _run("identify", robot, path, "-o", tmp_path / "out", "--min-speed", "0")
    assert result.exit_code == 1
    line = _error_line(result)
    assert str(path) in line
    for name in (f"{j}.Fv", f"{j}.Fc", f"{j}.Fo"):
        assert line.count(name) == 1, line
    assert f"moves {j}" in line
    assert "--allow-rank-deficient" in line
    assert len(line) - len(str(path)) <= 330, line


def test_a_long_list_of_unexcited_parameters_is_abbreviated(tmp_path, robots_dir):
    # Nothing moves: almost every base parameter is unexcited; the line lists a few and counts the rest.
    robot = robots_dir / "articulated_3r.toml"
    model = with_friction(load_robot(robot))
    t = np.arange(0, 10, 0.005)
    q = np.tile([0.1, 0.4, -0.3], (t.size, 1))
    tau = inverse_dynamics(model, q, 0 * q, 0 * q) + np.random.default_rng(0).normal(size=q.shape) * 0.01
    logs = [tmp_path / "a.csv", tmp_path / "b.csv"]
    for k, path in enumerate(logs):
        t_ns = np.round((t + 20 * k) * 1e9).astype(np.int64)
        write_log_csv(path, Log(t_ns, model.joint_names, q, effort=tau))
    result = _run("identify", robot, *logs, "-o", tmp_path / "out")
    assert result.exit_code == 1
    line = _error_line(result)
    assert all(str(p) in line for p in logs)
    assert re.search(r"and \d+ more", line), line
    assert "no joint moves" in line
    assert "moves every joint" in line
    assert len(line) - sum(len(str(p)) for p in logs) <= 330, line


def _one_way_states(tmp_path, robots_dir):
    # q̇₂ > 0 throughout: Coulomb and offset friction of joint 2 coincide.
    robot = robots_dir / "planar_2r.toml"
    model = with_friction(load_robot(robot))
    t, q, qd, qdd = sines(model, 10.0, 200.0)
    q[:, 1] = -1.5 + 0.25 * t + 0.05 * np.sin(t)
    qd[:, 1] = 0.25 + 0.05 * np.cos(t)
    qdd[:, 1] = -0.05 * np.sin(t)
    tau = inverse_dynamics(model, q, qd, qdd)
    path = tmp_path / "states.csv"
    write_log_csv(path, Log(np.round(t * 1e9).astype(np.int64), model.joint_names, q, qd, qdd, tau))
    return robot, path


def test_one_way_motion_leaves_the_offset_column_out_of_solve(tmp_path, robots_dir):
    robot, path = _one_way_states(tmp_path, robots_dir)
    assert _run("regressor", robot, path, "-o", tmp_path / "reg.npz").exit_code == 0
    result = _run("-q", "solve", tmp_path / "reg.npz", "-o", tmp_path / "m.json")
    assert result.exit_code == 0, result.stderr
    (line,) = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert line.startswith("warning: joint2 moves in one direction only")
    assert "left out joint2.Fo" in line
    assert json.loads((tmp_path / "m.json").read_text())["estimation"]["dropped"] == ["joint2.Fo"]


def test_identify_with_a_one_way_joint_warns_and_predicts(tmp_path, robot):
    # A raw log (positions, noisy torques) whose last joint turns one way only, as a real 7-DOF
    # log whose last joint turns 0 → 2.8 rad: identified without its offset, with a warning.
    model = with_friction(load_robot(robot))
    t, q, qd, qdd = sines(model, 20.0, 200.0)
    q[:, 2] = 2.8 * t / t[-1] + 0.05 * np.sin(t)
    qd[:, 2] = 2.8 / t[-1] + 0.05 * np.cos(t)
    qdd[:, 2] = -0.05 * np.sin(t)
    tau = inverse_dynamics(model, q, qd, qdd) + np.random.default_rng(0).normal(size=q.shape) * 0.01
    path = tmp_path / "log.csv"
    write_log_csv(path, Log(np.round(t * 1e9).astype(np.int64), model.joint_names, q, effort=tau))
    result = _run("-q", "identify", robot, path, "-o", tmp_path / "out")
    assert result.exit_code == 0, result.stderr
    (line,) = [ln for ln in result.stderr.splitlines() if ln.strip()]
    last = model.joint_names[2]
    assert line.startswith(f"warning: {last} moves in one direction only"), line
    assert f"left out {last}.Fo" in line
    document = json.loads((tmp_path / "out" / "model.json").read_text())
    assert document["estimation"]["dropped"] == [f"{last}.Fo"]
    assert any(f"{last}.Fo" in r for r in document["estimation"]["data_rank_reasons"])
    assert f"{last}.Fo" in (tmp_path / "out" / "report.md").read_text()
    predicted = _run("predict", robot, tmp_path / "out" / "model.json", path, "-o", tmp_path / "pred.csv")
    assert predicted.exit_code == 0, predicted.stderr
    assert (tmp_path / "pred.csv").is_file()


def test_allow_rank_deficient_warns_once_even_when_quiet(tmp_path, robots_dir):
    robot = robots_dir / "articulated_3r.toml"
    model = with_friction(load_robot(robot))
    t, q, qd, qdd = sines(model, 20.0, 200.0)
    q[:, 2], qd[:, 2], qdd[:, 2] = 0.3, 0.0, 0.0
    tau = inverse_dynamics(model, q, qd, qdd) + np.random.default_rng(0).normal(size=q.shape) * 0.01
    path = tmp_path / "log.csv"
    write_log_csv(path, Log(np.round(t * 1e9).astype(np.int64), model.joint_names, q, effort=tau))
    result = _run("-q", "identify", robot, path, "-o", tmp_path / "out", "--allow-rank-deficient")
    assert result.exit_code == 0, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("warning: ")
    assert f"{model.joint_names[2]}.Fv" in lines[0]


# --------------------------------------------------------------------------- -q


def test_quiet_silences_the_summary_lines(tmp_path, robot, raw_logs, identified):
    outdir, _, _ = identified
    runs = {
        "identify": ["identify", robot, raw_logs[0][0], "-o", tmp_path / "id"],
        "regressor": ["regressor", robot, outdir / "states.csv", "-o", tmp_path / "reg.npz"],
        "solve": ["solve", tmp_path / "reg.npz", "-o", tmp_path / "m.json"],
        "report": ["report", tmp_path / "m.json", "-o", tmp_path / "r.md"],
        "predict": ["predict", robot, outdir / "model.json", raw_logs[1][0], "-o", tmp_path / "p.csv"],
    }
    for name, args in runs.items():
        loud = _run(*args)
        assert loud.exit_code == 0, (name, loud.stderr)
        assert loud.stderr.strip(), name  # without -q the command says what it did
        quiet = _run("-q", *args)
        assert quiet.exit_code == 0, (name, quiet.stderr)
        assert quiet.stderr == "", (name, quiet.stderr)
    res = _run("-q", "identify", robot, raw_logs[0][0], "-o", tmp_path / "id2", "--json")
    assert res.stderr == ""
    assert set(json.loads(res.stdout)) >= SUMMARY_KEYS
