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
