"""`dynid torques | linearize | cartesian | analyze` from the command line: contracts, files, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner, Result
from dynid.cli.main import cli
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.logs.ingest import read_log_csv
from dynid.pipeline.logs.log import write_log_csv
from dynid.pipeline.model.load import load_robot
from helpers.simulate import cosine_trajectory

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"
TWO_R = ROBOTS / "planar_2r.toml"
UR5 = ROBOTS / "ur5.urdf"


def _run(*args: str) -> Result:
    return CliRunner().invoke(cli, [*args])


def _one_error(result: Result, code: int, text: str) -> None:
    assert result.exit_code == code, result.output
    assert text in result.stderr, result.stderr
    assert "Traceback" not in result.output
    if code == 1:
        assert result.stderr.count("\n") == 1


@pytest.fixture(scope="module")
def traj(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("traj") / "traj.csv"
    write_log_csv(path, cosine_trajectory(load_robot(TWO_R), 2.0, rate=200.0, seed=3))
    return path


def test_torques_writes_the_inverse_dynamics_on_the_trajectorys_time_axis(traj: Path, tmp_path: Path) -> None:
    out = tmp_path / "tau.csv"
    result = _run("-q", "torques", str(TWO_R), str(traj), "-o", str(out), "--json")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert set(summary) == {
        "schema_version",
        "joints",
        "n_samples",
        "duration_s",
        "peak",
        "peak_t",
        "effort",
        "exceeded",
        "parameters",
    }
    assert summary["parameters"] == "nominal"
    assert summary["exceeded"] == []
    written, desired = read_log_csv(out), read_log_csv(traj)
    np.testing.assert_array_equal(written.t_ns, desired.t_ns)
    model = load_robot(TWO_R)
    expected = inverse_dynamics(model, desired.position, desired.velocity, desired.acceleration)
    np.testing.assert_allclose(written.effort, expected, rtol=1e-15, atol=1e-12)
    assert summary["peak"] == pytest.approx(np.abs(expected).max(axis=0).tolist())


def test_torques_over_the_effort_limit_warn_or_fail_the_gate(traj: Path, tmp_path: Path) -> None:
    weak = tmp_path / "weak.toml"
    weak.write_text(TWO_R.read_text().replace("effort = 20.0", "effort = 0.5"), encoding="utf-8")
    out = tmp_path / "tau.csv"
    warned = _run("torques", str(weak), str(traj), "-o", str(out))
    assert warned.exit_code == 0
    assert "warning: joint2 needs" in warned.stderr
    assert "beyond its effort limit 0.5" in warned.stderr
    gated = _run("torques", str(weak), str(traj), "-o", str(tmp_path / "gated.csv"), "--check-torques")
    _one_error(gated, 3, "joint2 needs")
    assert "at t = " in gated.stderr
    assert (tmp_path / "gated.csv").exists()  # the run finished: the file is complete, the gate failed


def test_torques_refuses_a_trajectory_without_accelerations(tmp_path: Path) -> None:
    log = cosine_trajectory(load_robot(TWO_R), 1.0, rate=100.0).replace(acceleration=None)
    path = tmp_path / "noacc.csv"
    write_log_csv(path, log)
    out = tmp_path / "tau.csv"
    _one_error(_run("torques", str(TWO_R), str(path), "-o", str(out)), 1, "needs qd_<joint> and qdd_<joint>")
    assert not out.exists()


def test_linearize_at_json_contract() -> None:
    result = _run("linearize", str(TWO_R), "--at", "0.3,-0.5", "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert set(data) == {"schema_version", "joints", "q", "u", "A", "B", "eigenvalues"}
    assert np.shape(data["A"]) == (4, 4)
    assert np.shape(data["B"]) == (4, 2)
    assert np.shape(data["eigenvalues"]) == (4, 2)
    model = load_robot(TWO_R)
    np.testing.assert_allclose(data["u"], inverse_dynamics(model, [0.3, -0.5], [0, 0], [0, 0])[0], rtol=1e-14)


def test_linearize_along_writes_the_npz(traj: Path, tmp_path: Path) -> None:
    out = tmp_path / "lin.npz"
    result = _run("-q", "linearize", str(TWO_R), "--along", str(traj), "-o", str(out), "--json")
    assert result.exit_code == 0, result.output
    with np.load(out) as data:
        assert set(data.files) == {"t", "q", "u", "A", "B", "joints"}
        n = len(read_log_csv(traj).t_ns)
        assert data["A"].shape == (n, 4, 4)
        assert data["B"].shape == (n, 4, 2)
        np.testing.assert_array_equal(data["joints"], ["joint1", "joint2"])


def test_linearize_along_with_a_frame_adds_c(traj: Path, tmp_path: Path) -> None:
    out = tmp_path / "lin.npz"
    result = _run("-q", "linearize", str(TWO_R), "--along", str(traj), "-o", str(out), "--frame", "link2")
    assert result.exit_code == 0, result.output
    model = load_robot(TWO_R)
    with np.load(out) as data:
        assert set(data.files) == {"t", "q", "u", "A", "B", "joints", "C", "frame"}
        assert str(data["frame"]) == "link2"
        n = len(read_log_csv(traj).t_ns)
        assert data["C"].shape == (n, 6, 4)
        np.testing.assert_array_equal(data["C"][:, :, 2:], 0.0)
        # The planar arm's link2 origin: (l1 cos q1, l1 sin q1); its x row is −l1 sin q1 for joint1.
        q = data["q"]
        l1 = model.joints[1].origin[0, 3]
        np.testing.assert_allclose(data["C"][:, 0, 0], -l1 * np.sin(q[:, 0]), atol=1e-12)
        np.testing.assert_allclose(data["C"][:, 0, 1], 0.0, atol=1e-12)


@pytest.mark.parametrize(
    ("args", "code", "text"),
    [
        (["--at", "0.3"], 1, "--at has 1 value(s) but robot 'planar_2r' has 2 joints (joint1, joint2)"),
        (["--at", "0.3,7"], 1, "--at: joint2 = 7 is outside its limits [-3, 3]"),
        (["--at", "0.3,abc"], 2, "expected comma-separated numbers"),
        ([], 2, "give exactly one of --at"),
        (["--at", "0,0", "--along", "x.csv"], 2, ""),
        (["--at", "0,0", "-o", "lin.npz"], 2, "-o/--output goes with --along"),
    ],
)
def test_linearize_bad_input(args: list[str], code: int, text: str, traj: Path) -> None:
    args = [str(traj) if a == "x.csv" else a for a in args]
    _one_error(_run("linearize", str(TWO_R), *args), code, text)


def test_linearize_along_needs_an_output(traj: Path) -> None:
    _one_error(_run("linearize", str(TWO_R), "--along", str(traj)), 2, "--along needs -o/--output")


def test_cartesian_json_contract() -> None:
    result = _run(
        "cartesian", str(UR5), "--at", "0.1,-1.2,1.5,-1.8,-1.6,0.3", "--qd", "0.2,0,0,0,0,0.1", "--json"
    )
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert {"frame", "J", "Lambda", "mu", "g_p"} <= set(data)
    assert data["frame"] == "wrist_3_link"
    assert data["damping"] == 0.0
    assert np.shape(data["J"]) == (6, 6)
    assert np.shape(data["Lambda"]) == (6, 6)


@pytest.mark.parametrize(
    ("args", "text"),
    [
        (["--at", "0.3,0.0", "--point", "0.4,0,0", "--task", "x,y"], "is at a singular configuration"),
        (["--at", "0.3,1.0", "--point", "0.4,0,0"], "the task has 6 rows"),
        (
            ["--at", "0.3,1.0", "--frame", "hand"],
            "robot 'planar_2r' has no frame 'hand'. Choose --frame from link1, link2",
        ),
        (["--at", "0.3,1.0", "--task", "x,w"], "task rows x,w are not distinct names"),
        (["--at", "0.3,1.0", "--point", "1,2"], "--point needs 3 finite numbers"),
        (["--at", "0.3,1.0", "--qd", "1"], "--qd has 1 value(s)"),
        (["--at", "3.5,1.0"], "joint1 = 3.5 is outside its limits"),
    ],
)
def test_cartesian_bad_input(args: list[str], text: str) -> None:
    _one_error(_run("cartesian", str(TWO_R), *args), 1, text)


def test_cartesian_damping_passes_a_singularity_and_is_reported() -> None:
    """At q2 = 0 (arm stretched) J of the tool point has rank 1; with λ the inverse exists and is reported."""
    result = _run(
        "cartesian",
        str(TWO_R),
        "--at",
        "0.3,0",
        "--point",
        "0.4,0,0",
        "--task",
        "x,y",
        "--dls-damping",
        "0.1",
        "--json",
    )
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["damping"] == 0.1
    assert data["singular_values"][-1] < 1e-12
    assert np.all(np.isfinite(data["Lambda"]))


def test_analyze_writes_markdown_html_and_json(tmp_path: Path) -> None:
    md, page = tmp_path / "a.md", tmp_path / "a.html"
    result = _run(
        "-q", "analyze", str(ROBOTS / "articulated_3r.toml"), "--samples", "60", "-o", str(md), "--json"
    )
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert {
        "joints",
        "coupling",
        "entries",
        "constant_inertia",
        "diagonal_inertia",
        "closure",
        "statements",
    } <= set(data)
    kinds = {(e["row"], e["col"]): (e["kind"], e["depends_on"]) for e in data["entries"]}
    # the textbook's structure of the articulated 3R arm: b11(q2, q3), b12 = b13 = 0, b22(q3), b23(q3),
    # b33 constant
    assert kinds[("joint1", "joint1")] == ("varying", ["joint2", "joint3"])
    assert kinds[("joint1", "joint2")][0] == "zero"
    assert kinds[("joint1", "joint3")][0] == "zero"
    assert kinds[("joint2", "joint2")] == ("varying", ["joint3"])
    assert kinds[("joint2", "joint3")] == ("varying", ["joint3"])
    assert kinds[("joint3", "joint3")] == ("constant", [])
    assert "# dynid coupling and gravity analysis: articulated_3r" in md.read_text()
    assert (
        _run(
            "-q", "analyze", str(ROBOTS / "articulated_3r.toml"), "--samples", "20", "-o", str(page)
        ).exit_code
        == 0
    )
    text = page.read_text()
    assert text.count("<svg ") == 3
    assert "<img" not in text


def test_analyze_2r_structure_and_parallelogram_statement() -> None:
    data = json.loads(_run("-q", "analyze", str(TWO_R), "--samples", "40", "--json").stdout)
    kinds = {(e["row"], e["col"]): (e["kind"], e["depends_on"]) for e in data["entries"]}
    assert kinds[("joint1", "joint1")] == ("varying", ["joint2"])  # a1 + 2 a2 c2
    assert kinds[("joint1", "joint2")] == ("varying", ["joint2"])  # a3 + a2 c2
    assert kinds[("joint2", "joint2")] == ("constant", [])  # a3
    result = _run("analyze", str(ROBOTS / "parallelogram.toml"), "--samples", "40", "--json")
    data = json.loads(result.stdout)
    assert data["closure"]["holds"] is True
    assert data["diagonal_inertia"]
    assert data["constant_inertia"]
    assert "m3·l2·lc3 = m4·l1·lc4 holds" in result.stderr


def test_analyze_bad_input(tmp_path: Path) -> None:
    out = tmp_path / "a.pdf"
    _one_error(_run("analyze", str(TWO_R), "-o", str(out)), 1, "cannot tell the report format from '.pdf'")
    assert not out.exists()
    _one_error(_run("analyze", str(TWO_R)), 2, "give -o/--output")
    _one_error(_run("analyze", str(TWO_R), "--json", "--samples", "1"), 2, "")


def test_linearize_refuses_non_finite_values() -> None:
    _one_error(
        _run("linearize", str(TWO_R), "--at", "nan,0"), 1, "--at has a value that is not a finite number"
    )


def test_unphysical_models_are_one_clear_error() -> None:
    """M = B + B_m not positive definite (Λ) or singular (linearization): the message says what is needed."""
    from dynid.pipeline.analysis.cartesian import operational_space
    from dynid.pipeline.errors import ConfigurationError
    from dynid.pipeline.model.robot import Drive

    model = load_robot(TWO_R).with_drives((Drive(), Drive()))
    negative = model.with_inertials(-np.asarray(model.inertials))
    with pytest.raises(ConfigurationError, match=r"not positive definite.*physically consistent parameters"):
        operational_space(negative, np.array([0.3, 1.0]), np.zeros(2), point=(0.4, 0, 0), rows=("x", "y"))
    empty = model.with_inertials(np.zeros_like(model.inertials))
    from dynid.pipeline.analysis.linearize import linearize_at

    with pytest.raises(ConfigurationError, match=r"mass matrix B\(q\) \+ B_m is singular"):
        linearize_at(empty, np.array([0.3, 1.0]))


def test_malformed_consistent_block_is_refused(tmp_path: Path) -> None:
    """The model.json hook: a `consistent` block that is not name → value pairs is one clear error."""
    from dynid.pipeline.estimation.sections import ConsistentSection

    assert dict(ConsistentSection.from_dict({"parameters": [{"name": "a", "value": 1}]}).parameters) == {
        "a": 1.0
    }
    with pytest.raises(KeyError):
        ConsistentSection.from_dict({"parameters": [{"name": "a"}]})


def test_config_file_sets_the_new_commands_options(tmp_path: Path) -> None:
    config = tmp_path / "lab.toml"
    config.write_text(
        "[analyze]\nsamples = 7\n[cartesian]\ntask = 'x,y'\npoint = '0.4,0,0'\n", encoding="utf-8"
    )
    data = json.loads(_run("-q", "analyze", str(TWO_R), "--config", str(config), "--json").stdout)
    assert data["samples"] == 7
    result = _run("cartesian", str(TWO_R), "--at", "0.3,1.0", "--config", str(config), "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["rows"] == ["x", "y"]
