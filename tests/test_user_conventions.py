"""What a new user expects of a command-line tool (issue 24): flags anywhere, helpful one-line errors.

Each test is a first mistake or habit of a user, and the answer dynid gives to it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli

REPO = Path(__file__).resolve().parent.parent
ROBOT = REPO / "sample_data" / "robots" / "planar_2r.toml"
GOOD_LOG = REPO / "tests" / "corpus" / "cases" / "good_log.csv"


def run(*args: object) -> click.testing.Result:
    return CliRunner().invoke(cli, [str(a) for a in args])


# --------------------------------------------------------------------------- global options


@pytest.mark.parametrize("where", ["before", "after"])
def test_quiet_and_json_work_before_or_after_the_command(where: str, tmp_path: Path) -> None:
    args = ["ingest", ROBOT, GOOD_LOG, "-o", tmp_path / "log.csv"]
    result = run("-q", "--json", *args) if where == "before" else run(*args, "-q", "--json")
    assert result.exit_code == 0, result.stderr
    assert json.loads(result.stdout)["schema_version"] == 1
    assert result.stderr == ""


def test_verbose_after_the_command_and_an_option_value_left_alone(tmp_path: Path) -> None:
    # The value of a value-taking option is never read as a global flag.
    result = run("ingest", ROBOT, GOOD_LOG, "-o", tmp_path / "log.csv", "-vv", "--time", "t")
    assert result.exit_code == 0, result.stderr
    assert (tmp_path / "log.csv").is_file()


# --------------------------------------------------------------------------- one window rule


@pytest.mark.parametrize("name", ["ingest", "identify", "differentiate", "predict"])
def test_overlapping_windows_are_refused_by_every_command(name: str, tmp_path: Path) -> None:
    args = {
        "ingest": ["ingest", ROBOT, GOOD_LOG, "-o", tmp_path / "log.csv"],
        "identify": ["identify", ROBOT, GOOD_LOG, "-o", tmp_path / "out"],
        "differentiate": ["differentiate", ROBOT, GOOD_LOG, "-o", tmp_path / "s.csv"],
        "predict": ["predict", ROBOT, tmp_path / "none.json", GOOD_LOG, "-o", tmp_path / "p.csv"],
    }[name]
    if name == "predict":
        (tmp_path / "none.json").write_text("{}", encoding="utf-8")
    result = run(*args, "--window", "1:10", "--window", "5:15")
    assert result.exit_code == 2, result.stderr
    assert "--window 1:10 and --window 5:15 overlap" in result.stderr
    assert not any(p.suffix == ".csv" for p in tmp_path.rglob("*"))


# --------------------------------------------------------------------------- a long experiment


def test_duration_alone_repeats_periods_of_the_default_frequency(tmp_path: Path) -> None:
    from dynid.trajectories.api import periods_filling

    assert periods_filling(3600, 0.5) == 359  # 360 periods of 10 s with two half-period ramps
    assert periods_filling(4, 0.5) == 1  # a short experiment keeps one period (as before)
    out = tmp_path / "traj.csv"
    args = ["trajectory", ROBOT, "-o", out, "--duration", "60", "--rate", "50", "--max-evals", "20"]
    result = run(*args, "--random", "2", "--starts", "1", "--json")
    assert result.exit_code == 0, result.stderr
    assert "--duration 60 s alone: 5 periods of 10 s" in result.stderr
    settings = json.loads(result.stdout)["settings"]
    assert settings["periods"] == 5


# --------------------------------------------------------------------------- did you mean, hints


def _numbered_csv(
    path: Path, *, sep: str = ",", decimal: str = ".", joints: int = 2, prefix: str = "q"
) -> Path:
    import numpy as np

    t = np.arange(400) / 100.0
    cols = {"t": t}
    for j in range(joints):
        cols[f"{prefix}{j + 1}"] = 0.5 * np.sin((j + 1) * t)
        cols[f"tau{j + 1}"] = np.cos((j + 1) * t)
    lines = [sep.join(cols)]
    for k in range(t.size):
        lines.append(sep.join(f"{cols[c][k]:.6f}".replace(".", decimal) for c in cols))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_a_config_typo_gets_the_nearest_key(tmp_path: Path) -> None:
    toml = tmp_path / "lab.toml"
    toml.write_text("cutof = 8\n", encoding="utf-8")
    result = run("differentiate", ROBOT, GOOD_LOG, "-o", tmp_path / "s.csv", "--config", toml)
    assert result.exit_code == 1
    assert "unknown setting 'cutof' in top level; did you mean 'cutoff'?" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert "settings of this command" not in result.stderr


def test_an_option_value_typo_gets_the_nearest_choice(tmp_path: Path) -> None:
    result = run("identify", ROBOT, GOOD_LOG, "-o", tmp_path / "out", "--weighting", "jont")
    assert result.exit_code == 2
    assert "did you mean 'joint'?" in result.stderr


def test_a_column_pattern_typo_gets_the_nearest_column(tmp_path: Path) -> None:
    log = _numbered_csv(tmp_path / "log.csv")
    result = run("ingest", ROBOT, log, "-o", tmp_path / "o.csv", "--position", "p{i}", "--effort", "tau{i}")
    assert result.exit_code == 1
    assert "Did you mean --position 'q{i}'?" in result.stderr


def test_swapped_robot_and_log_say_so(tmp_path: Path) -> None:
    result = run("identify", GOOD_LOG, ROBOT, "-o", tmp_path / "out")
    assert result.exit_code == 1
    assert "Swapped arguments? The robot file comes first: dynid identify ROBOT LOG" in result.stderr
    result = run("info", ROBOT)
    assert result.exit_code == 1
    assert "is a robot file, not a log" in result.stderr


def test_decimal_commas_get_a_hint_and_decimal_reads_them(tmp_path: Path) -> None:
    log = _numbered_csv(tmp_path / "de.csv", sep=";", decimal=",")
    result = run("ingest", ROBOT, log, "-o", tmp_path / "o.csv")
    assert result.exit_code == 1
    assert "--decimal ," in result.stderr
    result = run("ingest", ROBOT, log, "-o", tmp_path / "o.csv", "--decimal", ",", "--json")
    assert result.exit_code == 0, result.stderr
    assert json.loads(result.stdout)["n_samples"] == 400
    plain = _numbered_csv(tmp_path / "en.csv")
    run("ingest", ROBOT, plain, "-o", tmp_path / "p.csv")
    assert (tmp_path / "o.csv").read_text() == (tmp_path / "p.csv").read_text()


def test_a_log_with_fewer_joints_than_the_robot_says_both_counts(tmp_path: Path) -> None:
    log = _numbered_csv(tmp_path / "log.csv", joints=2)
    three = REPO / "sample_data" / "robots" / "articulated_3r.toml"
    result = run("ingest", three, log, "-o", tmp_path / "o.csv")
    assert result.exit_code == 1
    assert "The log has 2 joints and the robot file 3" in result.stderr


# --------------------------------------------------------------------------- --joint-map


def test_joint_map_maps_csv_joint_patterns(tmp_path: Path) -> None:
    log = _numbered_csv(tmp_path / "log.csv", prefix="pos_axis")
    args = ["ingest", ROBOT, log, "-o", tmp_path / "o.csv", "--position", "pos_{joint}", "--effort", "tau{i}"]
    assert run(*args).exit_code == 1
    result = run(*args, "--joint-map", "axis{i}=joint{i}", "--json")
    assert result.exit_code == 0, result.stderr
    doc = json.loads(result.stdout)
    assert doc["joint_names"] == ["joint1", "joint2"]
    assert doc["ingest"]["config"]["joint_map"] == ["axis{i}=joint{i}"]


def test_joint_map_spellings() -> None:
    from dynid.pipeline.logs.config import IngestConfig

    mapping = IngestConfig(joint_map=("fer_joint{i}=panda_joint{i},tool=joint8",)).joint_mapping
    assert mapping.to_robot("fer_joint3") == "panda_joint3"
    assert mapping.to_log("panda_joint7") == "fer_joint7"
    assert mapping.to_robot("tool") == "joint8"
    assert mapping.to_robot("other") == "other"
    assert IngestConfig(joint_map=("a{i0}=j{i}",)).joint_mapping.to_robot("a0") == "j1"
    for bad in ("a", "a{i}=b", "=b"):
        with pytest.raises(ValueError, match="--joint-map"):
            IngestConfig(joint_map=(bad,))


def test_joint_map_reads_the_real_franka_bag_with_the_panda_urdf(tmp_path: Path) -> None:
    """The real FER bag (BSD-3-Clause, shared/data/franka_fer_bag/README.md) names its joints
    fer_joint1..7; the Panda URDF says panda_joint1..7."""
    from helpers.oracles import ROBOTS, SHARED

    bag = SHARED / "data" / "franka_fer_bag" / "panda_exciting_trajectory.db3"
    if not bag.is_file():
        pytest.skip(f"the real Franka bag is not at {bag} (set DYNID_SHARED)")
    panda = ROBOTS / "panda.urdf"
    mapping = "fer_joint{i}=panda_joint{i}"
    plain = run("ingest", panda, bag, "-o", tmp_path / "log.csv")
    assert plain.exit_code == 1
    assert f"add --joint-map '{mapping}'" in plain.stderr
    info = run("info", bag, "--joint-map", mapping, "--json")
    assert info.exit_code == 0, info.stderr
    assert info.stdout
    assert json.loads(info.stdout)["logs"][0]["joint_names"] == [f"panda_joint{i}" for i in range(1, 8)]
    result = run("ingest", panda, bag, "-o", tmp_path / "log.csv", "--joint-map", mapping, "--json")
    assert result.exit_code == 0, result.stderr
    doc = json.loads(result.stdout)
    assert doc["n_samples"] == 727
    assert doc["joint_names"] == [f"panda_joint{i}" for i in range(1, 8)]
    header = (tmp_path / "log.csv").read_text(encoding="utf-8").splitlines()[0]
    assert header.startswith("t,q_panda_joint1,")


# --------------------------------------------------------------------------- the Python API


def _readme_python_example() -> str:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text.split("## Python API", 1)[1].split("\n## ", 1)[0]
    return section.split("```python\n", 1)[1].split("```", 1)[0]


def test_the_readme_api_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    code = _readme_python_example()
    assert len(code.strip().splitlines()) <= 6  # `import dynid` and five lines
    for name in ("sample_data", "tests"):
        (tmp_path / name).symlink_to(REPO / name)
    monkeypatch.chdir(tmp_path)
    scope: dict[str, Any] = {}
    exec(compile(code, "README.md", "exec"), scope)
    torques = scope["torques"]
    assert list(torques.columns) == ["t", "tau_joint1", "tau_joint2"]
    assert (tmp_path / "model.json").is_file()
    result = scope["result"]
    assert 0 < result.relative_error < 0.1


def test_the_api_takes_cli_option_names_and_refuses_typos(tmp_path: Path) -> None:
    import dynid

    result = dynid.identify(ROBOT, [GOOD_LOG], output=tmp_path / "out", friction="viscous", cutoff=6)
    assert (tmp_path / "out" / "model.json").is_file()
    assert result.outputs["model"] == tmp_path / "out" / "model.json"
    assert all(not p.name.endswith(".Fc") for p in result.parameters)
    assert result.parameter(result.parameters[0].name).std > 0
    loaded = dynid.load_model(tmp_path / "out" / "model.json")
    assert loaded.names == result.model.names
    via_path = dynid.predict(ROBOT, tmp_path / "out" / "model.json", GOOD_LOG)
    via_result = dynid.predict(ROBOT, result, GOOD_LOG)
    assert via_path.equals(via_result)
    with pytest.raises(ValueError, match="did you mean 'cutoff'"):
        dynid.identify(ROBOT, GOOD_LOG, cutof=6)
    with pytest.raises(ValueError, match="did you mean 'joint'"):
        dynid.identify(ROBOT, GOOD_LOG, weighting="jont")


def test_import_dynid_is_light() -> None:
    import subprocess
    import sys

    code = "import sys, dynid; print(sorted(m for m in ('numpy', 'click', 'pandas') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


# --------------------------------------------------------------------------- install


def test_libraries_whose_internals_are_used_are_bounded_and_the_installed_ones_fit() -> None:
    import tomllib
    from importlib.metadata import version

    from packaging.requirements import Requirement

    project = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    requirements = [*project["dependencies"], *project["optional-dependencies"]["fast"]]
    for name in ("toppra", "numba"):
        req = next(Requirement(r) for r in requirements if Requirement(r).name == name)
        assert any(spec.operator == "<" for spec in req.specifier), f"{name} needs an upper bound"
        assert req.specifier.contains(version(name)), f"installed {name} {version(name)} is outside {req}"


# --------------------------------------------------------------------------- help and vocabulary


def test_identify_help_is_grouped_and_short_and_help_all_has_everything() -> None:
    short = run("identify", "--help")
    assert short.exit_code == 0
    lines = short.stdout.splitlines()
    assert len(lines) <= 120, len(lines)
    for section in ("Input mapping:", "Filtering:", "Model:", "Estimator:", "Outputs:"):
        assert section in lines
    assert "more: --help-all" in short.stdout
    full = run("identify", "--help-all")
    assert full.exit_code == 0
    for option in ("--savgol-window", "--iv-iterations", "--payload-mass", "--name-field", "--decimal"):
        assert option in full.stdout
        assert option not in short.stdout


@pytest.mark.parametrize(
    ("args", "old", "new"),
    [
        (["ingest", ROBOT, GOOD_LOG, "-o", "{tmp}/l.csv", "--no-limit-check"], "--no-limit-check", "--no-"),
        (
            ["cartesian", ROBOT, "--at", "0.3,1.0", "--point", "0.4,0,0", "--damping", "0.1"],
            "--damping",
            "--d",
        ),
    ],
)
def test_old_spellings_work_for_one_release_with_a_deprecation_line(
    args: list, old: str, new: str, tmp_path: Path
) -> None:
    result = run(*[str(a).replace("{tmp}", str(tmp_path)) for a in args])
    assert result.exit_code == 0, result.stderr
    assert f"warning: {old} is deprecated and goes in the next release; use {new}" in result.stderr
    assert {"--no-": "--no-check-positions", "--d": "--dls-damping"}[new] in result.stderr


def test_derivatives_says_logged_like_velocity_source(tmp_path: Path) -> None:
    from dynid.cli.options import LOGGED, SuggestingChoice

    choice = SuggestingChoice(["auto", "model", LOGGED], aliases={"log": LOGGED})
    assert choice.convert("log", None, None) == LOGGED
    param = next(
        p
        for p in run.__globals__["cli"].get_command(click.Context(cli), "predict").params
        if p.name == "derivatives"
    )
    assert LOGGED in param.type.choices


def test_a_mistyped_command_gets_the_nearest_one() -> None:
    result = run("idenitfy")
    assert result.exit_code == 2
    assert "No such command 'idenitfy'; did you mean 'identify'?" in result.stderr


def test_a_topic_typo_gets_the_nearest_topic(tmp_path: Path) -> None:
    from helpers.oracles import ROBOTS, SHARED

    bag = SHARED / "data" / "franka_fer_bag" / "panda_exciting_trajectory.db3"
    if not bag.is_file():
        pytest.skip(f"the real Franka bag is not at {bag} (set DYNID_SHARED)")
    for args in (["info", bag], ["ingest", ROBOTS / "panda.urdf", bag, "-o", tmp_path / "l.csv"]):
        result = run(*args, "--topic", "/joint_state")
        assert result.exit_code == 1
        assert "Did you mean '/joint_states'? Pick it with --topic" in result.stderr


def test_an_old_config_key_works_with_a_deprecation_line(tmp_path: Path) -> None:
    toml = tmp_path / "lab.toml"
    toml.write_text("limit-check = false\n", encoding="utf-8")
    result = run("ingest", ROBOT, GOOD_LOG, "-o", tmp_path / "l.csv", "--config", toml, "--json")
    assert result.exit_code == 0, result.stderr
    assert "the setting 'limit-check' is deprecated" in result.stderr
    assert json.loads(result.stdout)["ingest"]["config"]["check_limits"] is False


def test_a_canonical_log_is_read_with_the_labs_joint_map_config(tmp_path: Path) -> None:
    # identify/ingest with the lab's mapping, then predict on the canonical CSV with the same config.
    log = _numbered_csv(tmp_path / "lab.csv", prefix="pos_axis")
    toml = tmp_path / "lab.toml"
    toml.write_text("joint-map = 'axis{i}=joint{i}'\nposition = 'pos_{joint}'\neffort = 'tau{i}'\n", "utf-8")
    assert run("ingest", ROBOT, log, "-o", tmp_path / "log.csv", "--config", toml).exit_code == 0
    again = run(
        "ingest", ROBOT, tmp_path / "log.csv", "-o", tmp_path / "again.csv", "--joint-map", "axis{i}=joint{i}"
    )
    assert again.exit_code == 0, again.stderr
