"""End to end on the shipped UR5: trajectory → simulate → identify recovers the truth; predict on a 2nd log.

The truth is the UR5 file perturbed by ±10 % (seeded), the log an MCAP bag with 20-bit
encoders and torque noise of 1 % of each joint's RMS; identification uses the simulator's
friction model (tanh, ε = 0.01 rad/s). The base parameters' true values are the truth's
standard parameters mapped by model.json's own base-parameter combination.

- Recovery: |β̂ − β| ≤ 3σ̂ for at least 95 % of the base parameters (with Gaussian errors and
  honest σ̂, 99.7 % of them; a bias larger than σ̂ anywhere shows up as a failure).
- Prediction: on a second log (another trajectory, another noise draw, the same true robot),
  the predicted torque's relative RMS error on moving samples is within twice the injected
  noise (the noise alone gives 1×, since the prediction is noise-free and the measured
  torque is the raw, unfiltered one).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.dynamics.regressor import read_parameters
from dynid.pipeline.estimation.model_file import read_model
from dynid.pipeline.logs.ingest import read_log_csv

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"
UR5 = str(ROBOTS / "ur5.urdf")
NOISE = 0.01
TRAJECTORY = ["--duration", "10", "--max-evals", "60", "--random", "4", "--starts", "1"]


def _invoke(*args: str) -> str:
    result = CliRunner().invoke(cli, ["-q", *args])
    assert result.exit_code == 0, result.output
    return result.stdout


@pytest.fixture(scope="module")
def experiment(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("e2e")
    for name, seed in (("fit", "1"), ("check", "2")):
        _invoke("trajectory", UR5, "-o", str(out / f"{name}_traj.csv"), "--seed", seed, *TRAJECTORY)
    _invoke(
        "simulate",
        UR5,
        str(out / "fit_traj.csv"),
        "-o",
        str(out / "fit.mcap"),
        "--perturb",
        "10",
        "--seed",
        "1",
        "--torque-noise",
        f"{100 * NOISE:g}%",
    )
    _invoke(
        "simulate",
        UR5,
        str(out / "check_traj.csv"),
        "-o",
        str(out / "check.csv"),
        "--truth",
        str(out / "fit.truth.json"),
        "--seed",
        "2",
        "--torque-noise",
        f"{100 * NOISE:g}%",
    )
    _invoke("identify", UR5, str(out / "fit.mcap"), "-o", str(out / "id"), "--coulomb", "tanh:0.01", "--json")
    return out


def test_identify_recovers_the_simulated_base_parameters(experiment: Path) -> None:
    model = read_model(experiment / "id" / "model.json")
    truth = read_parameters(experiment / "fit.truth.json")
    pi = np.array([truth[name] for name in model.base.column_names])
    beta = (model.base.combination @ pi)[list(model.columns)]
    z = (model.values - beta) / model.std
    inside = float(np.mean(np.abs(z) <= 3.0))
    assert inside >= 0.95, f"{100 * inside:.1f} % within 3σ; worst {model.names[int(np.argmax(np.abs(z)))]}"


def test_predict_on_a_second_log_is_within_twice_the_noise(experiment: Path) -> None:
    pred_path = experiment / "pred.csv"
    _invoke(
        "predict",
        UR5,
        str(experiment / "id" / "model.json"),
        str(experiment / "check.csv"),
        "-o",
        str(pred_path),
    )
    log = read_log_csv(experiment / "check.csv")
    traj = read_log_csv(experiment / "check_traj.csv")
    names = log.joint_names
    pred = np.genfromtxt(pred_path, delimiter=",", names=True)
    t = log.t
    # pred.csv's t is the input log's own time axis (trimmed edge samples are absent).
    t_pred = pred["t"]
    for j, name in enumerate(names):
        measured = np.interp(t_pred, t, log.effort[:, j])
        speed = np.abs(np.interp(t_pred, traj.t, traj.velocity[:, j]))
        moving = speed > 0.1 * speed.max()
        err = measured[moving] - pred[f"tau_{name}"][moving]
        rel = np.sqrt(np.mean(err**2)) / np.sqrt(np.mean(measured[moving] ** 2))
        assert rel <= 2 * NOISE, f"{name}: relative error {rel:.4f}"


def test_truth_file_lists_base_parameters_with_the_simulation_settings(experiment: Path) -> None:
    document = json.loads((experiment / "fit.truth.json").read_text())
    assert document["simulation"]["perturb_pct"] == 10.0
    assert document["simulation"]["seed"] == 1
    assert len(document["base_parameters"]["values"]) == len(document["base_parameters"]["definitions"])
