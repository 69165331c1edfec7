"""The typed stage records convert to and from the JSON documents the stages write, exactly."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.errors import DynidError
from dynid.pipeline.estimation.model_file import read_model
from dynid.pipeline.logs.ingest import read_log
from dynid.pipeline.logs.records import IngestRecord
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.signal.differentiate import DifferentiationConfig, differentiate
from dynid.pipeline.signal.records import DifferentiationRecord


def _run(*args: object) -> None:
    result = CliRunner().invoke(cli, ["-q", *map(str, args)], catch_exceptions=False)
    assert result.exit_code == 0, result.stderr


@pytest.fixture(scope="module")
def chain(tmp_path_factory, robots_dir):
    """A simulated CSV and MCAP log of planar_2r, its states, and a model identified on it."""
    robot = robots_dir / "planar_2r.toml"
    out = tmp_path_factory.mktemp("records")
    _run("trajectory", robot, "-o", out / "traj.csv", "--duration", "3", "--rate", "200", "--max-evals", "20")
    for name in ("log.csv", "log.mcap"):
        _run("simulate", robot, out / "traj.csv", "-o", out / name, "--seed", "1")
    _run("differentiate", robot, out / "log.csv", "-o", out / "states.csv", "--cutoff", "8")
    _run("identify", robot, out / "log.csv", "-o", out / "id")
    return robot, out


def test_differentiation_record_round_trips_the_sidecar(chain):
    _, out = chain
    doc = json.loads((out / "states.csv.json").read_text())["differentiate"]
    record = DifferentiationRecord.from_dict(doc)
    assert record.to_dict() == doc
    assert record.cutoff_hz == 8.0
    assert record.config == DifferentiationConfig(cutoff_hz=8.0)
    assert record.trimmed_samples == (record.trim_samples, record.trim_samples)
    assert record.n_output_samples == len((out / "states.csv").read_text().splitlines()) - 1


def test_model_file_gives_the_resolved_differentiation(chain):
    _, out = chain
    mf = read_model(out / "id" / "model.json")
    record = mf.differentiation_record()
    assert record is not None
    # What predict replays: the configuration as given, with the per-joint cutoffs the spectrum
    # of the fitted log chose (a prediction sees the fit's filters, not cutoffs re-chosen).
    assert record.config.cutoff_hz is None
    assert record.joint_cutoffs_hz is not None
    assert mf.differentiation == dataclasses.replace(record.config, joint_cutoffs_hz=record.joint_cutoffs_hz)
    # The cutoffs actually used lie in the rule's clip [2 Hz, 0.1·rate]; the plan's single cutoff
    # (trim, margins) is the lowest of them.
    assert all(2.0 <= c <= 0.1 * record.rate_hz for c in record.joint_cutoffs_hz)
    assert record.cutoff_hz == min(record.joint_cutoffs_hz)
    assert record == mf.differentiation_record()


@pytest.mark.parametrize("name", ["log.csv", "log.mcap", "states.csv"])
def test_ingest_record_round_trips_what_the_reader_wrote(chain, name):
    robot, out = chain
    log = read_log(out / name, load_robot(robot).joint_names)
    record = log.record.read
    assert record is not None
    document = log.record.to_document()
    doc = document.get("read") or document["ingest"]
    assert record.to_dict() == doc
    assert IngestRecord.from_dict(record.to_dict()) == record
    assert record.format == ("mcap" if name.endswith(".mcap") else "csv")
    # The time origin the reader recorded is the zero of the file's own t.
    side = out / f"{name}.json"
    if side.is_file():
        assert record.t_origin_ns == json.loads(side.read_text())["t0_ns"]
    else:
        assert record.t_origin_ns == int(log.t_ns[0])


def test_differentiation_record_of_an_in_memory_log_and_bad_input(robots_dir):
    model = load_robot(robots_dir / "planar_2r.toml")
    t = np.arange(0, 4, 0.002)
    q = np.column_stack([np.sin(t), np.cos(t)])
    from dynid.pipeline.logs.log import Log

    states = differentiate(Log((t * 1e9).round().astype(np.int64), model.joint_names, q, effort=q))
    record = DifferentiationRecord.from_dict(states.record.sections["differentiate"])
    assert record.t_origin_ns == record.t0_ns == 0
    assert record.velocity == "differentiate"
    with pytest.raises(DynidError, match="lacks cutoff_hz"):
        DifferentiationRecord.from_dict({"rate_hz": 1.0, "method": "butterworth", "config": {}})


def test_states_written_through_the_record_are_the_commands_bytes(chain, tmp_path):
    """`differentiate_states` + `write_states_csv` give the bytes `dynid differentiate` gives."""
    from dynid.pipeline.logs.ingest import read_log
    from dynid.pipeline.signal.records import differentiate_states, write_states_csv

    robot, out = chain
    model = load_robot(robot)
    _run("differentiate", robot, out / "log.csv", "-o", tmp_path / "cli.csv", "--cutoff", "8")
    raw = read_log(out / "log.csv", model.joint_names, revolute=model.revolute_mask)
    states = differentiate_states(raw, DifferentiationConfig(cutoff_hz=8.0), continuous=model)
    write_states_csv(tmp_path / "record.csv", states)
    for suffix in ("", ".json"):
        assert (tmp_path / f"record.csv{suffix}").read_bytes() == (tmp_path / f"cli.csv{suffix}").read_bytes()
    assert states.differentiation is not None
    assert states.differentiation.cutoff_hz == 8.0
    # The states' t is the log's own time axis: the CSV's first t is the trim.
    first_t = float((tmp_path / "record.csv").read_text().splitlines()[1].split(",")[0])
    assert first_t == states.t[0] == pytest.approx(states.differentiation.trim_s, abs=1e-12)


def test_states_record_round_trips_a_state_file(chain):
    from dynid.pipeline.logs.ingest import read_log_csv
    from dynid.pipeline.signal.records import States

    robot, out = chain
    log = read_log_csv(out / "states.csv", load_robot(robot).joint_names)
    states = States.from_log(log)
    assert states.differentiation == DifferentiationRecord.from_dict(log.record.sections["differentiate"])
    assert states.to_log() == log
    assert states.t_origin_ns == json.loads((out / "states.csv.json").read_text())["t0_ns"]
    with pytest.raises(DynidError, match="not a state set"):
        States.from_log(log.replace(acceleration=None), path="x.csv")
