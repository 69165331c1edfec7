"""The CLI contract a user scripts against, pinned so it cannot drift.

- every command loads, has --help with an example of itself, and is documented in the README's
  command reference, which is generated from the click objects (a stale reference fails here);
- exit codes 0/1/2/3 are documented in `dynid --help` and each one is produced where documented;
- data go to stdout (``--json``: exactly one JSON document; validate: its table), people's
  messages to stderr; a failed run prints nothing on stdout;
- progress bars appear on a terminal and ``-q`` silences them (checked through a real pty);
- every command that produces a result has ``--json``, every JSON object (stdout and files) has
  ``schema_version``, and each command's keys are the README's "JSON outputs" table.
"""

from __future__ import annotations

import fcntl
import json
import os
import pty
import re
import select
import shutil
import struct
import subprocess
import sys
import termios
from pathlib import Path

import click
import pytest
from click.testing import CliRunner
from dynid.cli import reference
from dynid.cli.main import COMMANDS, cli
from helpers.oracles import DYNID, dynid_script

REPO = Path(__file__).resolve().parent.parent
README = REPO / "README.md"
ROBOT = REPO / "sample_data" / "robots" / "planar_2r.toml"
CASES = REPO / "tests" / "corpus" / "cases"


def invoke(args: list) -> click.testing.Result:
    result = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=True)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result


def command(name: str) -> click.Command:
    cmd = cli.get_command(click.Context(cli), name)
    assert cmd is not None, f"dynid {name}: the command module is missing"
    return cmd


# ---------------------------------------------------------------------------------------------
# help and reference


@pytest.mark.parametrize("name", list(COMMANDS))
def test_help_has_an_example_of_the_command(name: str) -> None:
    result = invoke([name, "--help"])
    assert result.exit_code == 0, result.stderr
    text = result.stdout
    assert re.search(r"^\s*Examples?:\s*$", text, re.M), f"dynid {name} --help has no Example section"
    example = text[re.search(r"^\s*Examples?:\s*$", text, re.M).end() :]
    assert re.search(rf"^\s+dynid {name}\b", example, re.M), f"the example of dynid {name} does not run it"
    assert invoke([name, "-h"]).stdout == text


def test_group_help_documents_the_exit_codes() -> None:
    text = invoke(["--help"]).stdout
    for code, words in (("0", "success"), ("1", "bad input"), ("2", "usage"), ("3", "quality gate")):
        assert re.search(rf"^\s+{code}\s+.*{words}", text, re.M), f"exit code {code} ({words}) not documented"


def test_every_command_is_in_the_readme_reference() -> None:
    text = README.read_text(encoding="utf-8")
    _, block, _ = reference.split_readme(text)
    for name in COMMANDS:
        assert f"### `dynid {name}`" in block, f"dynid {name} is not in the README's command reference"
        assert f"Usage: dynid {name} " in block, f"dynid {name} has no generated help in the README"
        assert "Not available in this build" not in block


def test_readme_reference_is_current() -> None:
    """The committed block equals the one generated from the click objects (`make docs`)."""
    proc = subprocess.run(
        [sys.executable, "-m", "dynid.cli.reference", "--check", str(README)], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr.strip()


def test_reference_check_fails_when_stale_and_write_fixes_it(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    text = README.read_text(encoding="utf-8")
    before, block, after = reference.split_readme(text)
    readme.write_text(
        before + block.replace("Usage: dynid solve", "Usage: dynid solv", 1) + after, encoding="utf-8"
    )
    runner = CliRunner()
    stale = runner.invoke(reference.main, ["--check", str(readme)])
    assert stale.exit_code == 1
    assert "stale" in stale.stderr
    assert runner.invoke(reference.main, ["--write", str(readme)]).exit_code == 0
    assert readme.read_text(encoding="utf-8") == reference.updated_readme(text)
    assert runner.invoke(reference.main, ["--check", str(readme)]).exit_code == 0
    # Only the block changes: the lead's prose around it is kept byte for byte.
    new_before, _, new_after = reference.split_readme(readme.read_text(encoding="utf-8"))
    assert (new_before, new_after) == (before, after)


def test_reference_without_markers_is_an_error(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("# no markers here\n", encoding="utf-8")
    result = CliRunner().invoke(reference.main, ["--check", str(readme)])
    assert result.exit_code == 1
    assert "BEGIN COMMAND REFERENCE" in result.stderr


def test_reference_does_not_depend_on_the_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "40")
    narrow = reference.render_reference()
    monkeypatch.setenv("COLUMNS", "250")
    assert reference.render_reference() == narrow


# ---------------------------------------------------------------------------------------------
# exit codes


@pytest.mark.parametrize("name", list(COMMANDS))
def test_usage_errors_exit_2(name: str) -> None:
    unknown = invoke([name, "--no-such-option"])
    assert unknown.exit_code == 2
    assert "No such option" in unknown.stderr
    missing = invoke([name])
    assert missing.exit_code == 2, f"dynid {name} without arguments: {missing.stderr}"
    assert "Error:" in missing.stderr
    assert missing.stdout == ""


def test_unknown_command_exits_2() -> None:
    result = invoke(["identfy"])
    assert result.exit_code == 2
    assert "No such command" in result.stderr


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One short run of every stage, through the CLI, for the contract tests to reuse."""
    d = tmp_path_factory.mktemp("pipeline")
    steps = [
        [
            "trajectory",
            ROBOT,
            "-o",
            d / "traj.csv",
            "--duration",
            "4",
            "--rate",
            "250",
            "--max-evals",
            "40",
            "--random",
            "2",
            "--starts",
            "1",
        ],
        ["simulate", ROBOT, d / "traj.csv", "-o", d / "log.mcap", "--control-rate", "250", "--seed", "1"],
        ["ingest", ROBOT, d / "log.mcap", "-o", d / "log.csv"],
        ["differentiate", ROBOT, d / "log.csv", "-o", d / "states.csv"],
        ["regressor", ROBOT, d / "states.csv", "-o", d / "reg.npz"],
        ["solve", d / "reg.npz", "-o", d / "model.json"],
        ["physical", ROBOT, d / "model.json", "-o", d / "phys.json"],
    ]
    for args in steps:
        result = invoke(args)
        assert result.exit_code == 0, f"{args[0]}: {result.stderr}"
    return {p.stem.replace(".", "_") if p.suffix else p.name: p for p in d.iterdir()} | {"dir": d}


def test_exit_0_and_1(pipeline: dict[str, Path], tmp_path: Path) -> None:
    ok = invoke(["report", pipeline["dir"] / "model.json", "-o", tmp_path / "r.md"])
    assert ok.exit_code == 0, ok.stderr
    bad = invoke(["report", CASES / "report_not_json.json", "-o", tmp_path / "r2.md"])
    assert bad.exit_code == 1
    assert bad.stderr.startswith("Error: ")


def test_quality_gate_exits_3_after_writing(pipeline: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "model.json"
    result = invoke(["solve", pipeline["dir"] / "reg.npz", "-o", out, "--max-cond", "1"])
    assert result.exit_code == 3, result.stderr
    assert "quality gate" in result.stderr
    assert "--max-cond" in result.stderr
    assert out.is_file(), "the model is written even when a gate fails"
    result = invoke(
        ["identify", ROBOT, pipeline["dir"] / "log.mcap", "-o", tmp_path / "run", "--max-rel-std", "1e-9"]
    )
    assert result.exit_code == 3, result.stderr
    assert (tmp_path / "run" / "model.json").is_file()


# ---------------------------------------------------------------------------------------------
# stdout is for data, stderr for people


def _runs(d: Path, out: Path) -> dict[str, list]:
    return {
        "trajectory": [
            "trajectory",
            ROBOT,
            "-o",
            out / "t.csv",
            "--duration",
            "4",
            "--rate",
            "250",
            "--max-evals",
            "20",
            "--random",
            "2",
            "--starts",
            "1",
        ],
        "simulate": ["simulate", ROBOT, d / "traj.csv", "-o", out / "l.csv", "--control-rate", "250"],
        "ingest": ["ingest", ROBOT, d / "log.mcap", "-o", out / "l.csv"],
        "differentiate": ["differentiate", ROBOT, d / "log.csv", "-o", out / "s.csv"],
        "info": ["info", d / "log.mcap"],
        "regressor": ["regressor", ROBOT, d / "states.csv", "-o", out / "r.npz"],
        "solve": ["solve", d / "reg.npz", "-o", out / "m.json"],
        "report": ["report", d / "model.json", "-o", out / "r.html"],
        "identify": ["identify", ROBOT, d / "log.mcap", "-o", out / "run"],
        "predict": ["predict", ROBOT, d / "model.json", d / "log.csv", "-o", out / "p.csv"],
        "validate": ["validate", ROBOT, d / "model.json", d / "log.csv"],
        "torques": ["torques", ROBOT, d / "traj.csv", "-o", out / "tau.csv"],
        "linearize": ["linearize", ROBOT, "--along", d / "traj.csv", "-o", out / "lin.npz"],
        "cartesian": ["cartesian", ROBOT, "--at", "0.3,1.0", "--point", "0.4,0,0", "--task", "x,y"],
        "analyze": ["analyze", ROBOT, "--samples", "20", "-o", out / "a.md"],
        "compare": ["compare", d / "model.json", d / "model.json", "-o", out / "c.html", "--states", "50"],
        "physical": ["physical", ROBOT, d / "model.json", "-o", out / "m.json"],
        "export": ["export", ROBOT, d / "phys.json", "-o", out / "params.json"],
        # A planar arm cannot carry an identifiable payload: test_payload.py checks its streams.
        "payload": None,
        "batch": ["batch", ROBOT, d / "log.mcap", "-o", out / "fleet"],
    }


def documented_json_keys() -> dict[str, tuple[set[str], set[str]]]:
    """The README's JSON outputs table: command -> (keys always present, every documented key)."""
    text = README.read_text(encoding="utf-8")
    table = text.split("<!-- BEGIN JSON KEYS -->")[1].split("<!-- END JSON KEYS -->")[0]
    out: dict[str, tuple[set[str], set[str]]] = {}
    for row in table.strip().splitlines()[2:]:
        name_cell, keys_cell = row.strip("|").split("|", 1)
        keys_cell = re.sub(r"\(with [^)]*\)", "", keys_cell)  # other modes, described in words
        optional = set(re.findall(r"\[`(\w+)`\]", keys_cell))
        every = set(re.findall(r"`(\w+)`", keys_cell))
        out[name_cell.strip().strip("`")] = (every - optional, every)
    return out


def test_every_command_with_a_result_has_json_and_a_documented_shape() -> None:
    table = documented_json_keys()
    assert set(table) == set(COMMANDS), "every command has a row in the README's JSON outputs table"
    assert all(_has_json_option(name) for name in COMMANDS)


def test_pipeline_files_carry_schema_version(pipeline: dict[str, Path]) -> None:
    files = list(pipeline["dir"].rglob("*.json"))
    assert len(files) >= 5
    for path in files:
        doc = json.loads(path.read_text(encoding="utf-8"))
        assert "schema_version" in doc, path
    model = json.loads((pipeline["dir"] / "model.json").read_text(encoding="utf-8"))
    assert model["schema"] == model["schema_version"] == 2


def _has_json_option(name: str) -> bool:
    return any("--json" in getattr(p, "opts", ()) for p in command(name).params)


@pytest.mark.parametrize("name", list(COMMANDS))
def test_data_on_stdout_messages_on_stderr(name: str, pipeline: dict[str, Path], tmp_path: Path) -> None:
    args = _runs(pipeline["dir"], tmp_path)[name]
    if args is None:
        pytest.skip(f"{name} is checked on a 6-joint arm in its own tests")
    plain = invoke(args)
    assert plain.exit_code == 0, plain.stderr
    if name in ("validate", "info"):
        # validate's table and info's summary are their data: on stdout, naming every joint.
        for joint in ("joint1", "joint2"):
            assert joint in plain.stdout
    elif name == "cartesian":
        # cartesian writes no file: Λ, μ, g_p are its data, on stdout.
        assert "Lambda =" in plain.stdout
    else:
        assert plain.stdout == "", f"dynid {name} printed on stdout without --json: {plain.stdout[:200]!r}"
    if _has_json_option(name):
        shutil.rmtree(tmp_path)
        tmp_path.mkdir()
        with_json = invoke([*args, "--json"])
        assert with_json.exit_code == 0, with_json.stderr
        doc = json.loads(with_json.stdout)  # exactly one JSON document, nothing else
        assert isinstance(doc, dict)
        assert doc
        assert doc["schema_version"] == 1
        required, documented = documented_json_keys()[name]
        assert required <= set(doc) <= documented, f"dynid {name} --json: README's JSON outputs table"
        for written in tmp_path.rglob("*.json"):
            assert "schema_version" in json.loads(written.read_text(encoding="utf-8")), written
        with pytest.raises(json.JSONDecodeError):
            json.loads(with_json.stderr or "-")


def test_identify_json_has_the_documented_keys(pipeline: dict[str, Path], tmp_path: Path) -> None:
    result = invoke(["identify", ROBOT, pipeline["dir"] / "log.mcap", "-o", tmp_path / "run", "--json"])
    doc = json.loads(result.stdout)
    for key in (
        "n_samples",
        "n_columns",
        "rank",
        "cond",
        "cond_scaled",
        "relative_error",
        "per_joint",
        "parameters",
    ):
        assert key in doc, key
    assert {"joint", "rms", "rel_rms"} <= set(doc["per_joint"][0])
    assert {"name", "value", "std", "rel_std_pct"} <= set(doc["parameters"][0])


# ---------------------------------------------------------------------------------------------
# progress bars: shown on a terminal, silenced by -q


def _stderr_on_a_pty(args: list, cwd: Path) -> str:
    """Run dynid with stderr on a pseudo-terminal (as a user at a shell) and return what it showed."""
    dynid_script()
    master, slave = pty.openpty()
    # A fresh pty is 0x0; a terminal a user types in has a size (tqdm draws nothing at width 0).
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
    proc = subprocess.Popen(
        [DYNID, *map(str, args)], stdout=subprocess.DEVNULL, stderr=slave, stdin=subprocess.DEVNULL, cwd=cwd
    )
    os.close(slave)
    chunks = []
    try:
        while True:
            ready, _, _ = select.select([master], [], [], 60)
            if not ready:
                break
            try:
                data = os.read(master, 65536)
            except OSError:  # EIO: the child closed the terminal
                break
            if not data:
                break
            chunks.append(data)
    finally:
        os.close(master)
        proc.wait(timeout=120)
    assert proc.returncode == 0, b"".join(chunks).decode(errors="replace")
    return b"".join(chunks).decode(errors="replace")


def test_progress_on_a_terminal_and_q_silences_it(pipeline: dict[str, Path], tmp_path: Path) -> None:
    args = [
        "simulate",
        ROBOT,
        pipeline["dir"] / "traj.csv",
        "-o",
        tmp_path / "log.mcap",
        "--control-rate",
        "250",
    ]
    shown = _stderr_on_a_pty(args, tmp_path)
    assert re.search(r"\d+%\|", shown), f"no progress bar on a terminal:\n{shown!r}"
    quiet = _stderr_on_a_pty(["-q", *args], tmp_path)
    assert not re.search(r"\d+%\|", quiet), f"-q did not silence the progress bar:\n{quiet!r}"
    assert not re.search(r"\r(?!\n)", quiet), (
        "carriage returns (a redrawn line) with -q"
    )  # the pty maps \n to \r\n
