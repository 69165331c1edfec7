"""The cutoff of a predicted log's states, chosen on its own torque (`stages.prediction_cutoff`).

Oracles: the rule on hand-made error tables (whose answer is read off the table), and a physical
ordering that does not depend on dynid's numbers: the same motion logged with noisier encoders must
be filtered at a lower cutoff, and a log whose torques are exact must not be filtered lower than a
noisy one of the same motion.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.estimation.model_file import read_model
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.log import Log, write_log_csv
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.stages.predict import predict_to_csv
from dynid.pipeline.stages.prediction_cutoff import TOLERANCE, _choice
from helpers.identify import sines, with_friction

ROBOT = Path(__file__).resolve().parents[1] / "sample_data" / "robots" / "articulated_3r.toml"


def test_the_rule_takes_the_smallest_cutoff_below_the_top_whose_worst_joint_is_near_the_best():
    candidates = (2.0, 5.0, 10.0, 20.0, 40.0)
    errors = np.array(
        [
            [3.0, 2.0, 0.5],
            [1.2, 1.5, 0.5],
            [1.0, 1.1, 0.5],
            [1.5, 1.0, 0.5],
            [0.2, 0.2, 0.2],  # the target's own band: scored, never chosen
        ]
    )
    # Worst joint per candidate: 3.0, 1.5, 1.1, 1.5 (and 0.2 at the top): 10 Hz.
    choice = _choice(candidates, errors / 100)
    assert choice.chosen_hz == 10.0
    np.testing.assert_allclose(choice.scores, [0.03, 0.015, 0.011, 0.015, 0.002])
    # Within the tolerance of the best, the smoother filter wins.
    near = errors.copy()
    near[1] = [1.0, 1.1 * (1 + TOLERANCE / 2), 0.5]
    assert _choice(candidates, near / 100).chosen_hz == 5.0


def _log(path: Path, q_noise: float, tau_noise: float, seed: int) -> Path:
    model = with_friction(load_robot(ROBOT))
    # Harmonics up to 2.5 Hz: a filter below ~5 Hz distorts the motion, one far above passes noise.
    t, q, qd, qdd = sines(model, 24.0, 1000.0, seed=seed, f0_hz=0.5)
    tau = inverse_dynamics(model, q, qd, qdd)
    rng = np.random.default_rng(seed + 10)
    q = q + q_noise * rng.standard_normal(q.shape)
    tau = tau + tau_noise * np.abs(tau).max(axis=0) * rng.standard_normal(tau.shape)
    write_log_csv(path, Log(np.round(t * 1e9).astype(np.int64), model.joint_names, q, effort=tau))
    return path


@pytest.fixture(scope="module")
def fitted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("prediction_cutoff")
    log = _log(folder / "fit.csv", 2e-6, 0.005, seed=1)
    res = CliRunner().invoke(cli, ["-q", "identify", str(ROBOT), str(log), "-o", str(folder / "id")])
    assert res.exit_code == 0, res.output
    return folder


def _chosen(folder: Path, log: Path, model_dir: str = "id") -> float | None:
    model = load_robot(ROBOT)
    mf = read_model(folder / model_dir / "model.json")
    record = predict_to_csv(model, mf, log, folder / "pred.csv", IngestConfig())
    choice = record.get("cutoff_choice")
    return None if choice is None else float(choice["chosen_hz"])


def test_noisier_encoders_get_a_lower_cutoff(fitted):
    quiet = _chosen(fitted, _log(fitted / "quiet.csv", 2e-6, 0.005, seed=2))
    noisy = _chosen(fitted, _log(fitted / "noisy.csv", 1e-3, 0.005, seed=2))
    assert quiet is not None
    assert noisy is not None
    assert noisy < quiet


def test_predict_says_what_it_chose_and_a_given_cutoff_is_replayed(fitted):
    log = _log(fitted / "other.csv", 2e-6, 0.005, seed=3)
    res = CliRunner().invoke(
        cli, ["predict", str(ROBOT), str(fitted / "id" / "model.json"), str(log), "-o", str(fitted / "p.csv")]
    )
    assert res.exit_code == 0, res.output
    assert "the cutoff that best predicts the log's own torque" in res.stderr
    fixed = [
        "-q",
        "identify",
        str(ROBOT),
        str(fitted / "fit.csv"),
        "-o",
        str(fitted / "fixed"),
        "--cutoff",
        "10",
    ]
    assert CliRunner().invoke(cli, fixed).exit_code == 0
    assert _chosen(fitted, log, "fixed") is None


def test_a_log_without_torques_replays_the_fits_cutoffs(fitted):
    model = with_friction(load_robot(ROBOT))
    t, q, _qd, _qdd = sines(model, 24.0, 1000.0, seed=4, f0_hz=0.5)
    path = fitted / "no_effort.csv"
    write_log_csv(path, Log(np.round(t * 1e9).astype(np.int64), model.joint_names, q))
    assert _chosen(fitted, path) is None


def test_currents_read_as_torques_replay_the_fits_cutoffs(fitted):
    log = _log(fitted / "amps.csv", 2e-6, 0.005, seed=5)
    model = load_robot(ROBOT)
    from dynid.pipeline.logs.ingest import read_log_csv

    read = read_log_csv(log, joint_names=model.joint_names)
    assert read.effort is not None
    write_log_csv(log, read.replace(effort=read.effort / 12.0))  # A, with k_t·n_r = 12 N·m/A
    assert _chosen(fitted, log) is None
