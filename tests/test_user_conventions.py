"""What a new user expects of a command-line tool (issue 24): flags anywhere, helpful one-line errors.

Each test is a first mistake or habit of a user, and the answer dynid gives to it.
"""

from __future__ import annotations

import json
from pathlib import Path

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
