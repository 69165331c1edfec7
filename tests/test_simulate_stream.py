"""The streamed simulation (`dynid.pipeline.sim.stream`) gives the whole-run simulation's bits.

Small pieces (a few control periods) put many piece boundaries inside a short run: the logs, the
summaries, the log metadata and the files must be those of `simulate_runs` and the whole-log
writers, byte for byte, for jitter, drops, both velocity channels, relative and absolute
noise, currents, several runs and both engines.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from dynid.pipeline.logs.ingest import read_log_csv
from dynid.pipeline.logs.log import Log, write_log_csv
from dynid.pipeline.logs.mcap_writer import write_jointstate_mcap
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.sim import stream
from dynid.pipeline.sim.sensors import SensorConfig, TorqueSampling, VelocityChannel
from dynid.pipeline.sim.simulate import SimulationConfig, simulate_runs, truth_document
from dynid.pipeline.sim.sums import ColumnSums, SumOrder
from dynid.pipeline.stages import simulate as stage
from helpers.simulate import ENGINES, cosine_trajectory

UR5 = Path(__file__).resolve().parents[1] / "sample_data" / "robots" / "ur5.urdf"

SENSORS = {
    "jitter-drop-difference": SensorConfig(
        jitter_s=2e-5, drop_fraction=0.05, velocity_channel=VelocityChannel.DIFFERENCE
    ),
    "current-command-true": SensorConfig(
        current_gain=(2.0,),
        torque_sampling=TorqueSampling.COMMAND,
        velocity_channel=VelocityChannel.TRUE,
        torque_noise=(0.3,),
        torque_noise_relative=False,
    ),
    "defaults": SensorConfig(),
}


@pytest.fixture(scope="module")
def model():
    return load_robot(UR5)


@pytest.fixture(scope="module")
def trajectory(model) -> Log:
    return cosine_trajectory(model, 0.3, seed=3)


@pytest.mark.parametrize("order", list(SumOrder))
@pytest.mark.parametrize("total", [1, 7, 8, 9, 128, 129, 1000, 8193, 40001])
def test_column_sums_are_numpys_sums_bit_for_bit(order: SumOrder, total: int) -> None:
    rng = np.random.default_rng(total)
    values = rng.standard_normal((total, 3)) ** 2 * 1e3
    whole = np.asfortranarray(values) if order is SumOrder.PAIRWISE else np.ascontiguousarray(values)
    sums = ColumnSums(total, 3, order)
    start = 0
    while start < total:
        stop = start + int(rng.integers(1, 700))
        sums.add(whole[start:stop])
        start = stop
    assert sums.result().tobytes() == np.sum(whole, axis=0).tobytes()


def _joined(run: stream.StreamedRun) -> dict[str, np.ndarray | None]:
    pieces = list(run.pieces())
    return {
        attr: None if getattr(pieces[0], attr) is None else np.concatenate([getattr(p, attr) for p in pieces])
        for attr in ("t_ns", "position", "velocity", "effort")
    }


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("name", list(SENSORS))
@pytest.mark.parametrize("steps", [1, 7, 64])
def test_streamed_runs_are_the_whole_runs(model, trajectory, engine: str, name: str, steps: int) -> None:
    config = SimulationConfig(sensors=SENSORS[name], engine=engine, perturb_pct=5.0)
    rngs = np.random.default_rng(11).spawn(3)
    whole = simulate_runs(model, trajectory, config, rngs=rngs)
    streamed = stream.stream_runs(
        model, trajectory, config, rngs=np.random.default_rng(11).spawn(3), steps=steps
    )
    for result, run in zip(whole, streamed, strict=True):
        assert run.summary == result.summary
        assert run.record == result.log.record
        assert run.effort_kind is result.log.effort_kind
        assert run.source == result.log.source
        for attr, values in _joined(run).items():
            expected = getattr(result.log, attr)
            assert (values is None) == (expected is None), attr
            if values is not None:
                assert values.tobytes() == np.asarray(expected).tobytes(), attr


@pytest.mark.parametrize("kind", ["csv", "mcap"])
def test_streamed_files_are_the_whole_run_files(model, tmp_path: Path, kind: str, monkeypatch) -> None:
    """`simulate_to_files` (streamed, 5-period pieces) writes the bytes of the whole-run writers."""
    traj = tmp_path / "traj.csv"
    write_log_csv(traj, cosine_trajectory(model, 0.3, seed=3))
    config = SimulationConfig(sensors=SENSORS["jitter-drop-difference"])
    monkeypatch.setattr(stream, "STREAM_STEPS", 5)
    out = tmp_path / "streamed" / f"log.{kind}"
    out.parent.mkdir()
    stage.simulate_to_files(model, traj, out, config, seed=4)
    trajectory = read_log_csv(traj, joint_names=model.joint_names, refuse_missing=True)
    (result,) = simulate_runs(model, trajectory, config, rngs=[np.random.default_rng(4)])
    ref = tmp_path / "whole" / f"log.{kind}"
    ref.parent.mkdir()
    (write_log_csv if kind == "csv" else write_jointstate_mcap)(ref, result.log)
    document = truth_document(result)
    document["simulation"]["seed"] = 4
    stage.write_json(stage.truth_path(ref), document)
    for name in sorted(p.name for p in ref.parent.iterdir()):
        assert (out.parent / name).read_bytes() == (ref.parent / name).read_bytes(), name
    assert sorted(p.name for p in out.parent.iterdir()) == sorted(p.name for p in ref.parent.iterdir())


def test_a_cold_numba_cache_is_read_from_its_index_files(tmp_path: Path) -> None:
    """An empty NUMBA_CACHE_DIR has no index files: the kernels are still to compile."""
    import os
    import subprocess
    import sys

    from dynid.pipeline.sim import kernel

    if not kernel.available():
        pytest.skip("numba is not installed")
    code = (
        "from dynid.pipeline.sim.kernel import compile_pending; print(compile_pending(1), compile_pending(4))"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "True"]


def test_the_install_warm_up_compiles_what_simulate_needs(tmp_path: Path) -> None:
    """After `python -m dynid.pipeline.sim.warmup` (what `make` runs after installing), numba's
    cache has the kernels of a lone run and of a batch: the first `simulate` compiles nothing."""
    import os
    import subprocess
    import sys

    from dynid.pipeline.sim import kernel

    if not kernel.available():
        pytest.skip("numba is not installed")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    warm = subprocess.run(
        [sys.executable, "-m", "dynid.pipeline.sim.warmup"],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    assert "compiled" in warm.stderr
    code = (
        "from dynid.pipeline.sim.kernel import compile_pending; print(compile_pending(1), compile_pending(8))"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_simulate_says_so_on_stderr_when_it_compiles(model, tmp_path: Path, monkeypatch) -> None:
    from click.testing import CliRunner
    from dynid.cli.main import cli
    from dynid.pipeline.sim import kernel

    traj = tmp_path / "traj.csv"
    write_log_csv(traj, cosine_trajectory(model, 0.05, seed=3))
    monkeypatch.setattr(kernel, "compile_pending", lambda runs: True)
    res = CliRunner().invoke(cli, ["simulate", str(UR5), str(traj), "-o", str(tmp_path / "log.mcap")])
    assert res.exit_code == 0, res.output
    first = res.stderr.splitlines()[0]
    assert first.startswith("simulate: compiling the simulator kernel once for this installation (about ")
