"""Every file dynid writes appears whole or not at all.

Make takes any existing target for done, so:

- a run killed with SIGKILL in the middle of writing leaves each target either absent or complete
  (byte-identical to what a full run writes: dynid's outputs are deterministic);
- a run that fails leaves the previous outputs exactly as they were (bytes and mtime), for every
  command that writes files, including failures that happen after writing began (identify on a
  log that turns out rank-deficient);
- no temporary file is left behind by a failed run.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from helpers.oracles import DYNID, dynid_script

REPO = Path(__file__).resolve().parent.parent
ROBOT = REPO / "sample_data" / "robots" / "planar_2r.toml"
CASES = REPO / "tests" / "corpus" / "cases"
IDENTIFY_TARGETS = ("states.csv", "states.csv.json", "model.json", "report.md", "report.html")


def run(args: list[str]):
    result = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=True)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result


def snapshot(folder: Path) -> dict[str, tuple[bytes, int]]:
    return {
        str(p.relative_to(folder)): (p.read_bytes(), p.stat().st_mtime_ns)
        for p in folder.rglob("*")
        if p.is_file()
    }


@pytest.fixture(scope="module")
def long_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """30 s of the 2R arm at 1 kHz (30,000 samples, ~2.6 MB): identify takes a couple of seconds on it."""
    from dynid.pipeline.dynamics.equations import inverse_dynamics
    from dynid.pipeline.logs.log import Log, write_log_csv
    from dynid.pipeline.model.load import load_robot

    model = load_robot(ROBOT)
    n = 30_000
    t = np.arange(n) / 1000.0
    w = 2 * np.pi * np.array([0.23, 0.61, 1.07])
    amp = np.array([[0.6, 0.35, 0.15], [0.7, 0.3, 0.2]])
    phase = np.array([[0.3, 1.1, 2.0], [2.5, 0.7, 4.0]])
    arg = w * t[:, None, None] + phase
    q = (amp * np.sin(arg)).sum(-1)
    qd = (amp * w * np.cos(arg)).sum(-1)
    qdd = -(amp * w**2 * np.sin(arg)).sum(-1)
    tau = inverse_dynamics(model, q, qd, qdd)
    tau += 0.01 * tau.std(axis=0) * np.random.default_rng(1).standard_normal(tau.shape)
    path = tmp_path_factory.mktemp("long") / "long.csv"
    write_log_csv(
        path,
        Log(
            t_ns=np.arange(n, dtype=np.int64) * 1_000_000,
            joint_names=model.joint_names,
            position=q,
            effort=tau,
        ),
    )
    return path


@pytest.fixture(scope="module")
def reference(long_log: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    """What a complete `identify` run on the long log writes."""
    dynid_script()
    out = tmp_path_factory.mktemp("ref") / "run"
    proc = subprocess.run(
        [DYNID, "-q", "identify", ROBOT, long_log, "-o", out], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    return {name: (out / name).read_bytes() for name in IDENTIFY_TARGETS}


def _kill_when(out: Path, long_log: Path, ready) -> tuple[bool, list[str]]:
    """Start identify, SIGKILL it as soon as `ready(names in out)` holds; return (was running, names seen)."""
    proc = subprocess.Popen(
        [DYNID, "-q", "identify", ROBOT, long_log, "-o", out],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    seen: list[str] = []
    try:
        while proc.poll() is None:
            seen = sorted(p.name for p in out.iterdir()) if out.is_dir() else []
            if ready(seen):
                break
            time.sleep(0.001)
        running = proc.poll() is None
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    return running, seen


@pytest.mark.parametrize(
    ("moment", "rerun"),
    [
        pytest.param(lambda names: any(n.endswith(".part") for n in names), True, id="while-writing-states"),
        pytest.param(lambda names: "states.csv" in names, False, id="after-states-before-model"),
    ],
)
def test_sigkill_mid_identify_leaves_no_partial_target(
    moment, rerun: bool, tmp_path: Path, long_log: Path, reference: dict[str, bytes]
) -> None:
    out = tmp_path / "run"
    running, seen = _kill_when(out, long_log, moment)
    assert running, f"identify finished before it could be killed (saw {seen}); make the log longer"
    present = [name for name in IDENTIFY_TARGETS if (out / name).exists()]
    assert set(present) != set(IDENTIFY_TARGETS), "killed after everything was written: not mid-way"
    for name in present:
        assert (out / name).read_bytes() == reference[name], f"{name} is partial or different after SIGKILL"

    if not rerun:
        return
    # Make re-runs the target: the second run completes and writes the same files.
    proc = subprocess.run(
        [DYNID, "-q", "identify", ROBOT, long_log, "-o", out], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    for name in IDENTIFY_TARGETS:
        assert (out / name).read_bytes() == reference[name], name


# ---------------------------------------------------------------------------------------------
# a failing run leaves the previous output untouched, for every command that writes files


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Valid inputs of every stage, made by the commands themselves."""
    d = tmp_path_factory.mktemp("good")
    log = CASES / "good_log.csv"
    steps = [
        [
            "trajectory",
            ROBOT,
            "-o",
            d / "traj.csv",
            "--duration",
            "4",
            "--rate",
            "200",
            "--max-evals",
            "40",
            "--random",
            "2",
            "--starts",
            "1",
        ],
        ["differentiate", ROBOT, log, "-o", d / "states.csv"],
        ["regressor", ROBOT, d / "states.csv", "-o", d / "reg.npz"],
        ["solve", d / "reg.npz", "-o", d / "model.json"],
        ["physical", ROBOT, d / "model.json", "-o", d / "phys.json"],
    ]
    for args in steps:
        result = run(args)
        assert result.exit_code == 0, result.stderr
    return {
        "log": log,
        "traj": d / "traj.csv",
        "states": d / "states.csv",
        "reg": d / "reg.npz",
        "model": d / "model.json",
        "phys": d / "phys.json",
    }


# command → (good args, bad args); "{o}" is the output folder. Each bad run fails (exit 1) on an
# input problem; the identify one fails late, after the states were computed.
COMMANDS = {
    "trajectory": (
        [
            "trajectory",
            ROBOT,
            "-o",
            "{o}/traj.csv",
            "--duration",
            "4",
            "--rate",
            "200",
            "--max-evals",
            "30",
            "--random",
            "2",
            "--starts",
            "1",
        ],
        ["trajectory", ROBOT, "-o", "{o}/traj.csv", "--duration", "4", "--start", "5,0"],
    ),
    "simulate-csv": (
        ["simulate", ROBOT, "{traj}", "-o", "{o}/log.csv"],
        ["simulate", ROBOT, CASES / "simulate_traj_nan.csv", "-o", "{o}/log.csv"],
    ),
    "simulate-mcap": (
        ["simulate", ROBOT, "{traj}", "-o", "{o}/log.mcap"],
        ["simulate", ROBOT, CASES / "simulate_traj_nan.csv", "-o", "{o}/log.mcap"],
    ),
    "simulate-runs": (
        ["simulate", ROBOT, "{traj}", "-o", "{o}/log.mcap", "--runs", "3"],
        ["simulate", ROBOT, CASES / "simulate_traj_nan.csv", "-o", "{o}/log.mcap", "--runs", "3"],
    ),
    "ingest": (
        ["ingest", ROBOT, "{log}", "-o", "{o}/log.csv"],
        ["ingest", ROBOT, CASES / "csv_non_numeric.csv", "-o", "{o}/log.csv"],
    ),
    "differentiate": (
        ["differentiate", ROBOT, "{log}", "-o", "{o}/states.csv"],
        ["differentiate", ROBOT, CASES / "data_huge_gap.csv", "-o", "{o}/states.csv"],
    ),
    "regressor": (
        ["regressor", ROBOT, "{states}", "-o", "{o}/reg.npz"],
        ["regressor", ROBOT, "{log}", "-o", "{o}/reg.npz"],
    ),
    "solve": (
        ["solve", "{reg}", "-o", "{o}/model.json"],
        ["solve", CASES / "solve_pickled_npz.npz", "-o", "{o}/model.json"],
    ),
    "report": (
        ["report", "{model}", "-o", "{o}/report.html"],
        ["report", CASES / "report_foreign_json.json", "-o", "{o}/report.html"],
    ),
    "identify": (
        ["identify", ROBOT, "{log}", "-o", "{o}/run"],
        ["identify", ROBOT, CASES / "data_joint_never_moves.csv", "-o", "{o}/run"],
    ),
    "predict": (
        ["predict", ROBOT, "{model}", "{log}", "-o", "{o}/pred.csv"],
        ["predict", ROBOT, "{model}", CASES / "csv_non_numeric.csv", "-o", "{o}/pred.csv"],
    ),
    "validate": (
        ["validate", ROBOT, "{model}", "{log}"],
        ["validate", ROBOT, "{model}", CASES / "csv_non_numeric.csv"],
    ),
    "torques": (
        ["torques", ROBOT, "{traj}", "-o", "{o}/tau.csv"],
        ["torques", ROBOT, CASES / "simulate_traj_nan.csv", "-o", "{o}/tau.csv"],
    ),
    "linearize": (
        ["linearize", ROBOT, "--along", "{traj}", "-o", "{o}/lin.npz"],
        ["linearize", ROBOT, "--along", CASES / "simulate_traj_nan.csv", "-o", "{o}/lin.npz"],
    ),
    "cartesian": (
        ["cartesian", ROBOT, "--at", "0.3,1.0", "--point", "0.4,0,0", "--task", "x,y"],
        ["cartesian", ROBOT, "--at", "0.3,0.0", "--point", "0.4,0,0", "--task", "x,y"],
    ),
    "analyze": (
        ["analyze", ROBOT, "--samples", "20", "-o", "{o}/analysis.html"],
        ["analyze", ROBOT, "--model", CASES / "report_foreign_json.json", "-o", "{o}/analysis.html"],
    ),
    "compare": (
        ["compare", "{model}", "{model}", "-o", "{o}/compare.html", "--states", "20"],
        ["compare", "{model}", CASES / "report_foreign_json.json", "-o", "{o}/compare.html"],
    ),
    "physical": (
        ["physical", ROBOT, "{model}", "-o", "{o}/model.json"],
        ["physical", ROBOT, CASES / "report_foreign_json.json", "-o", "{o}/model.json"],
    ),
    "export": (
        ["export", ROBOT, "{phys}", "-o", "{o}/params.json"],
        ["export", ROBOT, "{model}", "-o", "{o}/params.json"],
    ),
    "info": (
        ["info", "{log}"],
        ["info", CASES / "csv_non_numeric.csv"],
    ),
    "batch": (
        ["batch", ROBOT, "{log}", "-o", "{o}/fleet"],
        ["batch", ROBOT, CASES / "data_joint_never_moves.csv", "-o", "{o}/fleet"],
    ),
}

COVERED_ELSEWHERE = {"payload": "test_payload.py: a planar arm cannot carry an identifiable payload"}


def _fill(args: list, out: Path, good: dict[str, Path]) -> list[str]:
    subs = {"{o}": str(out), **{"{" + k + "}": str(v) for k, v in good.items()}}
    filled = []
    for arg in args:
        arg = str(arg)
        for key, value in subs.items():
            arg = arg.replace(key, value)
        filled.append(arg)
    return filled


def test_every_writing_command_is_covered() -> None:
    from dynid.cli.main import COMMANDS as GROUP

    assert {name.split("-")[0] for name in COMMANDS} | set(COVERED_ELSEWHERE) == set(GROUP)


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_failing_run_leaves_previous_output_untouched(
    command: str, tmp_path: Path, good: dict[str, Path]
) -> None:
    good_args, bad_args = COMMANDS[command]
    out = tmp_path / "out"
    out.mkdir()
    first = run(_fill(good_args, out, good))
    assert first.exit_code == 0, first.stderr
    before = snapshot(out)
    if command in ("validate", "cartesian", "info"):
        assert before == {}, f"{command} wrote files"
    else:
        assert before, f"{command} wrote nothing"
    time.sleep(0.01)  # so a rewrite would show in the mtime even on coarse clocks
    second = run(_fill(bad_args, out, good))
    assert second.exit_code == 1, second.stderr
    assert snapshot(out) == before, f"a failing {command} changed or added files in the output folder"


def test_failing_identify_leaves_no_temporary_files(tmp_path: Path) -> None:
    out = tmp_path / "run"
    result = run(["identify", ROBOT, CASES / "data_joint_never_moves.csv", "-o", out])
    assert result.exit_code == 1
    assert not [p for p in tmp_path.rglob("*") if p.is_file()], "temporary files left after a failed identify"


def test_ingest_refuses_to_overwrite_its_input(tmp_path: Path) -> None:
    log = tmp_path / "log.csv"
    shutil.copy(CASES / "good_log.csv", log)
    data = log.read_bytes()
    result = run(["ingest", ROBOT, log, "-o", log])
    assert result.exit_code in (1, 2), result.stderr
    assert "Error:" in result.stderr
    assert log.read_bytes() == data


def test_outputs_get_the_usual_permissions(tmp_path: Path) -> None:
    """Outputs get 0666 & ~umask like any tool's (a mkstemp temporary alone would make them 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    result = run(["ingest", ROBOT, CASES / "good_log.csv", "-o", tmp_path / "log.csv"])
    assert result.exit_code == 0, result.stderr
    for p in (tmp_path / "log.csv", tmp_path / "log.csv.json"):
        assert p.stat().st_mode & 0o777 == 0o666 & ~umask, f"{p.name}: {oct(p.stat().st_mode & 0o777)}"


def test_states_never_appear_without_their_sidecar(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A crash at the last step of writing the states (the sidecar) must not leave states.csv alone."""
    import dynid.pipeline.logs.log as logdata_module

    def crash(*args, **kwargs):
        raise RuntimeError("simulated crash while writing the sidecar")

    # The states' sidecar is written by the canonical CSV writer.
    monkeypatch.setattr(logdata_module, "write_json", crash)
    out = tmp_path / "run"
    result = CliRunner().invoke(cli, ["identify", str(ROBOT), str(CASES / "good_log.csv"), "-o", str(out)])
    assert isinstance(result.exception, RuntimeError)
    assert not ((out / "states.csv").exists() and not (out / "states.csv.json").exists())


def test_json_puts_number_lists_on_one_line_and_round_trips() -> None:
    import json

    import numpy as np
    from dynid.pipeline.common.atomic import dumps_json

    data = {
        "b": np.linspace(0.0, 1.0, 5),
        "a": {
            "bad": np.array([1.0, np.nan, np.inf]),
            "ints": [np.int64(3), 4],
            "rows": [[0.1, 2e-300], [3, -4]],
        },
        "names": ["x", "y"],
        "mixed": [1.0, "one"],
    }
    text = dumps_json(data)
    assert json.loads(text) == {
        "a": {"bad": [1.0, None, None], "ints": [3, 4], "rows": [[0.1, 2e-300], [3, -4]]},
        "b": [0.0, 0.25, 0.5, 0.75, 1.0],
        "mixed": [1.0, "one"],
        "names": ["x", "y"],
    }
    lines = text.splitlines()
    assert '  "b": [0.0, 0.25, 0.5, 0.75, 1.0],' in lines
    assert "      [0.1, 2e-300]," in lines  # a matrix row per line
    assert '    "x",' in lines  # strings keep one per line
    assert text == dumps_json(data)  # deterministic
    assert text.index('"a"') < text.index('"b"')  # sorted keys
