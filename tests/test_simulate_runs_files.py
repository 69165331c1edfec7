"""`simulate --runs K` on threads: the files of the serial loop, whatever the worker count; all or nothing."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.common.atomic import write_json
from dynid.pipeline.common.parallel import map_threads, worker_count
from dynid.pipeline.logs.log import write_log_csv
from dynid.pipeline.logs.mcap_writer import write_jointstate_mcap
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.sim.sensors import SensorConfig, VelocityChannel
from dynid.pipeline.sim.simulate import SimulationConfig, simulate_runs, truth_document
from dynid.pipeline.stages import simulate as stage
from helpers.simulate import ENGINES, cosine_trajectory

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"
UR5 = ROBOTS / "ur5.urdf"


@pytest.fixture(scope="module")
def model():
    return load_robot(UR5)


@pytest.fixture(scope="module")
def traj(tmp_path_factory: pytest.TempPathFactory, model) -> Path:
    path = tmp_path_factory.mktemp("traj") / "traj.csv"
    write_log_csv(path, cosine_trajectory(model, 0.3, seed=3))
    return path


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _serial_reference(
    model, traj: Path, out: Path, config: SimulationConfig, seed: int, runs: int, kind: str
) -> None:
    """The K-run files as the one-thread loop defines them: run k simulated from the k-th stream
    spawned from `seed`, its truth document computed on its own (own base-parameter search),
    each file written in turn straight to its name."""
    from dynid.pipeline.logs.ingest import read_log_csv

    trajectory = read_log_csv(traj, joint_names=model.joint_names, refuse_missing=True)
    results = simulate_runs(model, trajectory, config, rngs=np.random.default_rng(seed).spawn(runs))
    for k, result in enumerate(results):
        log = stage.run_path(out, k, runs)
        document = truth_document(result)
        document["simulation"]["seed"] = seed
        document["simulation"]["run"] = k
        write_json(stage.truth_path(log), document)
        (write_log_csv if kind == "csv" else write_jointstate_mcap)(log, result.log)


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize(
    ("kind", "sensors"),
    [
        ("mcap", SensorConfig()),
        # Jitter gives each run its own time grid; drops and a velocity channel change every log.
        ("csv", SensorConfig(jitter_s=1e-4, drop_fraction=0.05, velocity_channel=VelocityChannel.DIFFERENCE)),
    ],
)
def test_threaded_runs_write_the_serial_bytes_for_any_worker_count(
    model, traj: Path, tmp_path: Path, engine: str, kind: str, sensors: SensorConfig
) -> None:
    config = SimulationConfig(perturb_pct=10.0, engine=engine, sensors=sensors)
    runs = 3
    reference = tmp_path / "serial"
    _serial_reference(model, traj, reference / f"LOG.{kind}", config, 11, runs, kind)
    expected = _files(reference)
    assert len(expected) == (3 if kind == "csv" else 2) * runs  # a CSV has its sidecar
    for workers in (1, 2, 3):
        folder = tmp_path / f"w{workers}"
        written = stage.simulate_runs_to_files(
            model, traj, folder / f"LOG.{kind}", config, seed=11, runs=runs, workers=workers
        )
        assert [f.log.name for f in written] == [f"LOG_{k:03d}.{kind}" for k in range(runs)]
        assert _files(folder) == expected, f"{workers} workers wrote other bytes than the serial loop"


def test_one_run_is_still_the_plain_simulate_to_files(model, traj: Path, tmp_path: Path) -> None:
    config = SimulationConfig(perturb_pct=5.0, engine="numpy")
    stage.simulate_runs_to_files(model, traj, tmp_path / "a" / "log.mcap", config, seed=4, runs=1)
    stage.simulate_to_files(model, traj, tmp_path / "b" / "log.mcap", config, seed=4)
    assert _files(tmp_path / "a") == _files(tmp_path / "b")
    assert sorted(_files(tmp_path / "a")) == ["log.mcap", "log.truth.json"]


def _run_cli(traj: Path, out: Path, *extra: str):
    args = ["-q", "simulate", str(UR5), str(traj), "-o", str(out), "--runs", "3", "--engine", "numpy"]
    return CliRunner().invoke(cli, [*args, *extra])


def test_a_write_failure_in_one_run_leaves_no_new_file(traj: Path, tmp_path: Path, monkeypatch) -> None:
    """Run 1's log fails to write after the others were written: nothing is renamed into place,
    the previous batch stays byte for byte, no temporary is left, and the error is one line."""
    out = tmp_path / "out"
    first = _run_cli(traj, out / "LOG.mcap", "--seed", "1")
    assert first.exit_code == 0, first.stderr
    before = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in out.iterdir()}
    assert len(before) == 6
    real = stage._write_log  # the streamed log writer of each run
    calls = []

    def failing(path, run, kind):
        calls.append(path)
        if "LOG_001" in Path(path).name:
            raise OSError(28, "No space left on device", str(path))
        return real(path, run, kind)

    monkeypatch.setattr(stage, "_write_log", failing)
    second = _run_cli(traj, out / "LOG.mcap", "--seed", "2")
    assert second.exit_code == 1, second.output
    assert len(calls) >= 2
    lines = second.stderr.strip().splitlines()
    assert len(lines) == 1, second.stderr
    assert "cannot write this file (No space left on device)" in lines[0]
    assert "LOG_001.mcap: cannot write" in lines[0]
    assert ".part" not in lines[0]
    assert {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in out.iterdir()} == before


def test_an_unwritable_output_folder_is_an_output_error(traj: Path, tmp_path: Path) -> None:
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("a file where the output folder should be\n")
    result = _run_cli(traj, blocker / "LOG.mcap")
    assert result.exit_code == 1
    assert result.stderr.count("\n") == 1, result.stderr
    assert "not_a_folder/LOG_000.mcap: cannot write this file (its folder" in result.stderr
    assert "is not a folder)" in result.stderr
    assert "Traceback" not in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["not_a_folder"]


def test_an_unexpected_error_while_writing_removes_every_temporary(
    model, traj: Path, tmp_path: Path, monkeypatch
) -> None:
    def crash(path, document):
        raise RuntimeError("a bug while writing a truth file")

    monkeypatch.setattr(stage, "write_json", crash)
    with pytest.raises(RuntimeError, match="a bug while writing"):
        stage.simulate_runs_to_files(
            model, traj, tmp_path / "LOG.csv", SimulationConfig(engine="numpy"), seed=0, runs=3, workers=2
        )
    assert list(tmp_path.iterdir()) == []


def test_an_unstable_batch_writes_nothing(traj: Path, tmp_path: Path) -> None:
    result = _run_cli(traj, tmp_path / "LOG.mcap", "--bandwidth", "400")
    assert result.exit_code == 1
    assert "unstable at this control rate" in result.stderr
    assert list(tmp_path.iterdir()) == []


def test_atomic_batch_commits_side_files_first_and_refuses_a_folder_in_the_way(
    tmp_path: Path, monkeypatch
) -> None:
    import os

    from dynid.pipeline.common import atomic
    from dynid.pipeline.errors import OutputError

    moved = []
    real_replace = os.replace

    def replace(src, dst):
        moved.append(Path(dst).name)
        real_replace(src, dst)

    monkeypatch.setattr(atomic.os, "replace", replace)
    with atomic.atomic_batch(tmp_path, last=["b.log", "a.log"]) as staging:
        for name in ("a.log", "b.log", "a.truth.json", "b.truth.json"):
            (staging / name).write_text(name)
    assert moved == ["a.truth.json", "b.truth.json", "b.log", "a.log"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.log", "a.truth.json", "b.log", "b.truth.json"]

    (tmp_path / "c.log").mkdir()  # a folder where an output must go: nothing may be renamed
    moved.clear()

    def commit() -> None:
        with atomic.atomic_batch(tmp_path) as staging:
            (staging / "a.log").write_text("new")
            (staging / "c.log").write_text("new")

    with pytest.raises(OutputError, match=r"c\.log: is a folder"):
        commit()
    assert moved == []
    assert (tmp_path / "a.log").read_text() == "a.log"
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "a.log",
        "a.truth.json",
        "b.log",
        "b.truth.json",
        "c.log",
    ]


# --------------------------------------------------------------------------- map_threads
def test_map_threads_keeps_order_and_uses_threads() -> None:
    names = set()

    def square(x: int) -> int:
        names.add(threading.current_thread().name)
        time.sleep(0.01 * (5 - x))  # later items finish first
        return x * x

    assert map_threads(square, range(5), workers=3) == [0, 1, 4, 9, 16]
    assert len(names) > 1
    names.clear()
    assert map_threads(square, range(3), workers=1) == [0, 1, 4]
    assert names == {threading.current_thread().name}
    assert map_threads(square, [], workers=4) == []


def test_map_threads_raises_the_first_failing_item_in_order_after_the_started_ones_finish() -> None:
    finished = []

    def task(x: int) -> int:
        if x == 1:
            time.sleep(0.05)
            raise ValueError("item 1")
        if x == 2:
            raise KeyError("item 2")  # fails first in time, second in order
        time.sleep(0.02)
        finished.append(x)
        return x

    with pytest.raises(ValueError, match="item 1"):
        map_threads(task, range(40), workers=2)
    count = len(finished)
    time.sleep(0.1)
    assert len(finished) == count, "a task still ran after map_threads returned"
    assert count < 37, "the items after the failure were not cancelled"


def test_map_threads_tasks_see_the_callers_context_variables() -> None:
    from dynid.pipeline.common import progress

    progress.set_enabled(False)
    try:
        seen = map_threads(lambda _: progress._enabled.get(), range(4), workers=2)
    finally:
        progress.set_enabled(True)
    assert seen == [False] * 4


def test_worker_count_is_the_available_cores_at_most_the_tasks() -> None:
    import os

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert worker_count(1) == 1
    assert worker_count(0) == 1
    assert worker_count(1000) == cores
    assert worker_count(2) == min(2, cores)
