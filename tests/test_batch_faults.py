"""`dynid batch` under faults: a failing log, a killed worker, a lost scheduler (loopback only).

A worker process killed with SIGKILL mid-batch is replaced and its task retried by Dask, so the
result is the serial one; a scheduler that goes away ends the batch with one line and OUTDIR as
it was; a log that fails is named in one line, and `--keep-going` solves the others.
"""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.estimation.model_file import read_model
from helpers.identify import fleet_logs

HAS_DASK = importlib.util.find_spec("distributed") is not None
needs_dask = pytest.mark.skipif(not HAS_DASK, reason="Dask distributed is not installed (extra dynid[dask])")


@pytest.fixture(scope="module")
def robot(robots_dir):
    return robots_dir / "articulated_3r.toml"


@pytest.fixture(scope="module")
def logs(tmp_path_factory, robot):
    """Six raw logs of the same arm, different motions."""
    return fleet_logs(robot, tmp_path_factory.mktemp("fleet"), range(6))


@pytest.fixture(scope="module")
def broken(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("broken") / "broken.csv"
    path.write_text("t,q_a\n0,1\n")
    return path


def _batch(*args: str, quiet: bool = False):
    return CliRunner().invoke(cli, [*(["-q"] if quiet else []), "batch", *args])


def _lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.strip()]


def test_a_failing_log_is_one_line_naming_it_and_outdir_is_untouched(tmp_path, robot, logs, broken):
    out = tmp_path / "o"
    res = _batch(str(robot), str(logs[0]), str(broken), str(logs[1]), "-o", str(out))
    assert res.exit_code == 1, res.output
    lines = _lines(res.stderr)
    assert len(lines) == 1, res.stderr
    assert str(broken) in lines[0]
    assert not out.exists()


def test_keep_going_solves_the_others_and_lists_the_failed_log(tmp_path, robot, logs, broken):
    good = [str(p) for p in logs[:3]]
    res = _batch(
        str(robot), good[0], str(broken), *good[1:], "-o", str(tmp_path / "k"), "--keep-going", "--json"
    )
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert [f["log"] for f in summary["failed"]] == [str(broken)]
    assert any(str(broken) in line for line in _lines(res.stderr))
    ref = _batch(str(robot), *good, "-o", str(tmp_path / "ref"), quiet=True)
    assert ref.exit_code == 0, ref.output
    np.testing.assert_allclose(
        read_model(tmp_path / "k" / "model.json").values,
        read_model(tmp_path / "ref" / "model.json").values,
        rtol=1e-10,
    )
    assert sorted(p.name for p in (tmp_path / "k").glob("*.npz")) == [
        "000_run0.npz",
        "002_run1.npz",
        "003_run2.npz",
        "merged.npz",
    ]


def _children(pid: int) -> list[int]:
    """Process ids whose parent is `pid` (from /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.append(int(entry.name))
    return found


def _is_worker(pid: int) -> bool:
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\\0", b" ")
    except OSError:
        return False
    return b"multiprocessing" in cmdline and b"resource_tracker" not in cmdline


@needs_dask
def _kill_a_worker_mid_batch(robot: Path, many: list[str], out: Path) -> tuple[bool, object]:
    """Run a local-cluster batch and SIGKILL one of its workers once they run tasks; whether the
    batch was still running when the worker died, and the command's result."""
    outcome: dict[str, object] = {}

    def run() -> None:
        args = [str(robot), *many, "-o", str(out), "--scheduler", "local"]
        outcome["result"] = _batch(*args, "--workers", "2", quiet=True)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 60
    workers: list[int] = []
    while time.monotonic() < deadline and len(workers) < 2:
        workers = [pid for pid in _children(os.getpid()) if _is_worker(pid)]
        time.sleep(0.05)
    assert len(workers) >= 2, "the local cluster's workers did not start"
    time.sleep(1.5)  # the workers are running their first tasks
    killed = False
    for pid in workers:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:  # that worker already left: kill the next
            continue
        killed = thread.is_alive()
        break
    thread.join(timeout=180)
    assert not thread.is_alive(), "the batch did not finish within 180 s"
    return killed, outcome["result"]


def test_a_worker_killed_mid_batch_still_gives_the_serial_result(tmp_path, robot, logs):
    # Each log several times: enough tasks that the batch is still running when a worker dies
    # (on a fast machine the logs are repeated more, until it is).
    for repeat in (3, 9, 27):
        many = [str(p) for p in logs] * repeat
        serial, dask = tmp_path / f"serial{repeat}", tmp_path / f"dask{repeat}"
        result = _batch(str(robot), *many, "-o", str(serial), quiet=True)
        assert result.exit_code == 0, result.output
        killed, result = _kill_a_worker_mid_batch(robot, many, dask)
        assert result.exit_code == 0, result.output
        if killed:
            break
    assert killed, "the batch finished before a worker was killed (the test proves nothing)"
    names = sorted(p.name for p in serial.iterdir())
    assert names == sorted(p.name for p in dask.iterdir())
    for name in names:
        assert (dask / name).read_bytes() == (serial / name).read_bytes(), name


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@needs_dask
def test_a_lost_scheduler_is_one_line_and_leaves_outdir_unchanged(tmp_path, robot, logs):
    dask = Path(sys.executable).with_name("dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    scheduler = subprocess.Popen(
        [str(dask), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], **quiet
    )
    worker = None
    try:
        worker = subprocess.Popen(
            [str(dask), "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard"], **quiet
        )
        out = tmp_path / "o"
        out.mkdir()
        (out / "model.json").write_text("previous")
        many = [str(p) for p in logs] * 20  # long enough to be mid-batch when the scheduler goes
        dynid = Path(sys.executable).with_name("dynid")
        batch = subprocess.Popen(
            # The spectrum rule: no cross-validation in the client before it reaches the scheduler.
            [
                str(dynid),
                "batch",
                str(robot),
                *many,
                "-o",
                str(out),
                "--scheduler",
                address,
                "--cutoff",
                "spectrum",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        time.sleep(4.0)
        assert batch.poll() is None, "the batch finished before the scheduler was killed"
        scheduler.kill()
        _, stderr = batch.communicate(timeout=90)
        assert batch.returncode == 1, stderr
        lines = _lines(stderr)
        assert len(lines) == 1, stderr
        assert f"lost the Dask scheduler at {address}" in lines[0]
        assert [p.name for p in out.iterdir()] == ["model.json"]
        assert (out / "model.json").read_text() == "previous"
    finally:
        for proc in (scheduler, worker):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)
