"""One CLI vocabulary: ROBOT first everywhere, one meaning per option, comma lists, --config by option name.

Each rule is checked on the click objects of every command (so a new command cannot break it
unnoticed) and, where it matters, by running a command end to end.
"""

from __future__ import annotations

import json
from pathlib import Path

import click
import pytest
from click.testing import CliRunner
from dynid.cli.main import COMMANDS, cli
from dynid.cli.options import comma_list, regressor_options_from

REPO = Path(__file__).resolve().parent.parent
ROBOT = REPO / "sample_data" / "robots" / "planar_2r.toml"
GOOD_LOG = REPO / "tests" / "corpus" / "cases" / "good_log.csv"


def command(name: str) -> click.Command:
    cmd = cli.get_command(click.Context(cli), name)
    assert cmd is not None
    return cmd


def run(args: list) -> click.testing.Result:
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.mark.parametrize("name", list(COMMANDS))
def test_robot_is_the_first_argument_wherever_a_command_takes_one(name: str) -> None:
    params = command(name).params
    arguments = [p for p in params if isinstance(p, click.Argument)]
    options = {opt for p in params if isinstance(p, click.Option) and not p.hidden for opt in p.opts}
    assert "--robot" not in options, f"{name}: the robot is an argument, not --robot"
    assert "-r" not in options, f"{name}: the robot is an argument, not -r"
    if any(p.name == "robot" for p in arguments):
        assert arguments[0].name == "robot", f"{name}: ROBOT must come first"


@pytest.mark.parametrize("name", list(COMMANDS))
def test_every_command_takes_a_config_file(name: str) -> None:
    assert any("--config" in p.opts for p in command(name).params if isinstance(p, click.Option))


@pytest.mark.parametrize("name", list(COMMANDS))
def test_velocity_is_always_a_column_pattern(name: str) -> None:
    for p in command(name).params:
        if isinstance(p, click.Option) and "--velocity" in p.opts:
            assert p.metavar == "PATTERN", f"{name}: --velocity must be the velocity column pattern"
            assert not isinstance(p.type, click.Choice)


def test_an_old_robot_flag_says_where_the_robot_went(tmp_path: Path) -> None:
    result = run(["ingest", GOOD_LOG, "-r", ROBOT, "-o", tmp_path / "log.csv"])
    assert result.exit_code == 2
    assert "the robot file comes first" in result.stderr
    assert not (tmp_path / "log.csv").exists()


def test_friction_takes_a_comma_list_or_repeats() -> None:
    base = {"coulomb": "sign", "armature": True}
    a = regressor_options_from({**base, "friction": ("viscous,coulomb",)})
    b = regressor_options_from({**base, "friction": ("viscous", "coulomb")})
    assert a == b
    assert a.friction == ("viscous", "coulomb")
    assert comma_list((" viscous , offset",)) == ("viscous", "offset")
    with pytest.raises(click.BadParameter, match="unknown friction kind"):
        regressor_options_from({**base, "friction": ("viscous,stribeck",)})
    with pytest.raises(click.BadParameter, match="cannot be combined"):
        regressor_options_from({**base, "friction": ("none,viscous",)})


def _differentiate(tmp_path: Path, config: str, *extra: str) -> click.testing.Result:
    toml = tmp_path / "settings.toml"
    toml.write_text(config, encoding="utf-8")
    out = tmp_path / "states.csv"
    return run(["differentiate", ROBOT, GOOD_LOG, "-o", out, "--config", toml, "--json", *extra])


def test_config_keys_are_option_names_and_flags_win(tmp_path: Path) -> None:
    result = _differentiate(tmp_path, "cutoff = 7.0\n[differentiate]\nfilter = 'savgol'\norder = 2\n")
    assert result.exit_code == 0, result.stderr
    record = json.loads(result.stdout)["differentiate"]
    assert (record["cutoff_hz"], record["method"]) == (7.0, "savgol")
    result = _differentiate(tmp_path, "cutoff = 7.0\n", "--cutoff", "5")
    assert json.loads(result.stdout)["differentiate"]["cutoff_hz"] == 5.0


def test_a_command_table_wins_over_the_top_level(tmp_path: Path) -> None:
    result = _differentiate(tmp_path, "cutoff = 7.0\n[differentiate]\ncutoff = 6.0\n[identify]\ncutoff = 2\n")
    assert result.exit_code == 0, result.stderr
    assert json.loads(result.stdout)["differentiate"]["cutoff_hz"] == 6.0


def test_a_key_for_another_command_is_ignored_but_a_typo_is_refused(tmp_path: Path) -> None:
    # `weighting` is an option of identify and solve, not of differentiate: one file serves both.
    (tmp_path / "a").mkdir()
    assert _differentiate(tmp_path / "a", "weighting = 'none'\ncutoff = 7.0\n").exit_code == 0
    result = _differentiate(tmp_path, "cutof = 7.0\n")
    assert result.exit_code == 1
    assert result.stderr.startswith(f"Error: {tmp_path / 'settings.toml'}: unknown setting 'cutof'")
    assert not (tmp_path / "states.csv").exists()


def test_an_old_field_name_is_refused_with_its_new_name(tmp_path: Path) -> None:
    result = _differentiate(tmp_path, "[differentiate]\ncutoff_hz = 7.0\n")
    assert result.exit_code == 1
    assert "it is now called 'cutoff'" in result.stderr


def test_velocity_in_the_differentiate_table_points_to_velocity_source(tmp_path: Path) -> None:
    result = _differentiate(tmp_path, "[differentiate]\nvelocity = 'logged'\n")
    assert result.exit_code == 1
    assert "'velocity-source'" in result.stderr


def test_a_config_file_that_is_not_toml_is_one_error(tmp_path: Path) -> None:
    result = _differentiate(tmp_path, "cutoff = = 7\n")
    assert result.exit_code == 1
    assert "not valid TOML" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_identify_reads_lists_and_its_own_table_from_the_config(tmp_path: Path) -> None:
    toml = tmp_path / "lab.toml"
    toml.write_text('cutoff = 9\nfriction = "viscous"\n[identify]\ncutoff = 6\n', encoding="utf-8")
    result = run(["identify", ROBOT, GOOD_LOG, "-o", tmp_path / "out", "--config", toml])
    assert result.exit_code == 0, result.stderr
    assert "friction viscous, " in result.stderr
    assert "cutoff 6 Hz," in result.stderr
    model = json.loads((tmp_path / "out" / "model.json").read_text())
    assert model["data"]["logs"][0]["differentiate"]["cutoff_hz"] == 6.0
    assert all(not name.endswith((".Fc", ".Fo")) for name in model["regressor"]["columns"])
