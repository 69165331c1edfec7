"""`dynid simulate` from the command line: outputs, formats, the truth file, determinism, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.dynamics.regressor import all_parameters, read_parameters
from dynid.pipeline.logs.ingest import read_log_csv
from dynid.pipeline.logs.log import write_log_csv
from dynid.pipeline.model.load import load_robot
from helpers.simulate import cosine_trajectory

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"
UR5 = ROBOTS / "ur5.urdf"


@pytest.fixture(scope="module")
def traj(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("traj") / "traj.csv"
    write_log_csv(path, cosine_trajectory(load_robot(UR5), 1.0, seed=3))
    return path


def _run(*args: str):
    return CliRunner().invoke(cli, ["-q", "simulate", *args])


def test_csv_log_truth_file_and_json(traj: Path, tmp_path: Path) -> None:
    out = tmp_path / "log.csv"
    result = _run(
        str(UR5),
        str(traj),
        "-o",
        str(out),
        "--perturb",
        "10",
        "--seed",
        "4",
        "--velocity-channel",
        "true",
        "--json",
    )
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["n_samples"] == 1001
    assert summary["truth"] == str(tmp_path / "log.truth.json")
    assert summary["tracking_max_max"] < 5e-3
    log = read_log_csv(out)
    assert log.position.shape == (1001, 6)
    assert log.velocity is not None
    assert log.effort is not None
    truth = read_parameters(tmp_path / "log.truth.json")
    model = load_robot(UR5)
    names, _ = all_parameters(model)
    assert set(truth) == set(names)
    # --perturb scales each mass and each center-of-mass coordinate by a factor in [0.9, 1.1].
    mass = np.array([truth[f"{j}.m"] for j in model.joint_names])
    com = np.array([[truth[f"{j}.m{a}"] for a in "xyz"] for j in model.joint_names]) / mass[:, None]
    nominal_com = np.asarray(model.inertials)[:, 1:4] / np.asarray(model.inertials)[:, :1]
    moved = np.abs(nominal_com) > 1e-9
    for ratio in (mass / np.asarray(model.inertials)[:, 0], com[moved] / nominal_com[moved]):
        assert np.all(np.abs(ratio - 1) <= 0.1 + 1e-9)
        assert np.any(np.abs(ratio - 1) > 0.03)
    document = json.loads((tmp_path / "log.truth.json").read_text())
    assert document["format"] == "dynid-parameters"
    assert document["base_parameters"]["values"]


def test_truth_file_round_trip(traj: Path, tmp_path: Path) -> None:
    """The truth written by one run, given as --truth to another, is the same robot (same torques)."""
    first, second = tmp_path / "a.csv", tmp_path / "b.csv"
    assert (
        _run(
            str(UR5), str(traj), "-o", str(first), "--perturb", "20", "--seed", "1", "--torque-noise", "0"
        ).exit_code
        == 0
    )
    assert (
        _run(
            str(UR5),
            str(traj),
            "-o",
            str(second),
            "--truth",
            str(tmp_path / "a.truth.json"),
            "--seed",
            "9",
            "--torque-noise",
            "0",
        ).exit_code
        == 0
    )
    np.testing.assert_array_equal(read_log_csv(first).effort, read_log_csv(second).effort)


def test_mcap_is_a_ros2_bag_readable_by_mcap_rosbags_and_ingest(traj: Path, tmp_path: Path) -> None:
    from dynid.pipeline.logs.ingest import read_log
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    out = tmp_path / "log.mcap"
    csv = tmp_path / "log.csv"
    assert _run(str(UR5), str(traj), "-o", str(out), "--seed", "2").exit_code == 0
    assert _run(str(UR5), str(traj), "-o", str(csv), "--seed", "2").exit_code == 0
    reference = read_log_csv(csv)
    with open(out, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        messages = list(reader.iter_decoded_messages(topics=["/joint_states"]))
    assert len(messages) == reference.n_samples
    schema, channel, _message, decoded = messages[5]
    assert schema.name == "sensor_msgs/msg/JointState"
    assert channel.message_encoding == "cdr"
    stamp = decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec
    assert stamp == reference.t_ns[5]
    assert list(decoded.name) == list(reference.joint_names)
    np.testing.assert_array_equal(decoded.position, reference.position[5])
    with AnyReader([out]) as bag:
        connections = [c for c in bag.connections if c.topic == "/joint_states"]
        count = sum(1 for _ in bag.messages(connections=connections))
    assert count == reference.n_samples
    ingested = read_log(out, reference.joint_names)
    np.testing.assert_array_equal(ingested.t_ns, reference.t_ns)
    np.testing.assert_array_equal(ingested.position, reference.position)
    np.testing.assert_array_equal(ingested.effort, reference.effort)


def test_same_seed_byte_identical_outputs(traj: Path, tmp_path: Path) -> None:
    outputs = []
    for k in range(2):
        folder = tmp_path / str(k)
        args = ["--perturb", "5", "--seed", "3", "--jitter", "1e-4", "--drop", "0.01"]
        assert _run(str(UR5), str(traj), "-o", str(folder / "log.mcap"), *args).exit_code == 0
        assert _run(str(UR5), str(traj), "-o", str(folder / "log.csv"), *args).exit_code == 0
        outputs.append([(folder / name).read_bytes() for name in ("log.mcap", "log.csv", "log.truth.json")])
    assert outputs[0] == outputs[1]


@pytest.mark.parametrize(
    ("args", "code", "message"),
    [
        (["-o", "{tmp}/log.txt"], 2, "cannot tell the log format"),
        (["-o", "{tmp}/log.csv", "--kp", "1,2"], 1, "--kp needs 1 or 6 values"),
        (["-o", "{tmp}/log.csv", "--kp", "abc"], 2, "one number or one per joint"),
        (["-o", "{tmp}/log.csv", "--bandwidth", "400"], 1, "unstable at this control rate"),
        (["-o", "{tmp}/log.csv", "--truth", "{tmp}/bad.json"], 1, "not a parameter of robot"),
        (["-o", "{tmp}/log.csv", "--sim-rate", "1500"], 1, "not an integer multiple"),
    ],
)
def test_bad_input_one_line_no_output(
    traj: Path, tmp_path: Path, args: list[str], code: int, message: str
) -> None:
    (tmp_path / "bad.json").write_text(json.dumps({"parameters": {"elbow.m": 1.0}}))
    result = _run(str(UR5), str(traj), *[a.format(tmp=tmp_path) for a in args])
    assert result.exit_code == code, result.output
    assert message in result.stderr
    assert "Traceback" not in result.stderr
    assert not list(tmp_path.glob("log*"))


def test_trajectory_of_another_robot_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "traj.csv"
    write_log_csv(path, cosine_trajectory(load_robot(ROBOTS / "planar_2r.toml"), 0.5))
    result = _run(str(UR5), str(path), "-o", str(tmp_path / "log.csv"))
    assert result.exit_code == 1
    # The message names the robot's joints it looked for and the joints the file has.
    assert "shoulder_pan_joint" in result.stderr
    assert "joint1, joint2" in result.stderr
    assert not (tmp_path / "log.csv").exists()
