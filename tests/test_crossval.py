"""The cutoff chosen by cross-validation (`estimation.crossval`, `stages.cutoffs`): the rule on
hand-made fold errors, and a log whose best cutoff is known in hindsight (a second motion's exact torques)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.dynamics.regressor import RegressorOptions
from dynid.pipeline.estimation import crossval
from dynid.pipeline.estimation.crossval import candidate_cutoffs, one_standard_error_choice
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.log import Log, write_log_csv
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.signal.differentiate import DifferentiationConfig
from dynid.pipeline.stages.identify import IdentifyConfig, identify
from dynid.pipeline.stages.predict import validate
from helpers.identify import sines, with_friction

RATE = 200.0


def test_candidates_span_the_rate():
    # Three per octave pair (ratio 2^(2/3) = 1.5874): from 2 Hz up to 64 Hz where 64 Hz is the bound
    # (0.8·Nyquist ≥ 64 Hz: logs at 160 Hz and faster), from 0.8·Nyquist down to 2 Hz below that.
    assert candidate_cutoffs(1000.0) == (2.0, 3.175, 5.04, 8.0, 12.7, 20.16, 32.0, 50.8)
    assert candidate_cutoffs(200.0) == candidate_cutoffs(1000.0)
    # 100 Hz: 40 Hz, 40/1.5874 = 25.20, 15.87, 10.00, 6.300, 3.969, 2.500 (the next, 1.575, < 2).
    assert candidate_cutoffs(100.0) == (2.5, 3.969, 6.3, 10.0, 15.87, 25.2, 40.0)
    # 30 Hz: 12 Hz, 7.560, 4.762, 3.000.
    assert candidate_cutoffs(30.0) == (3.0, 4.762, 7.56, 12.0)


def test_rule_takes_the_smoothest_candidate_within_one_paired_standard_error():
    # One joint, 4 folds; errors of 4 candidates. Best: 8 Hz (1.00 on every fold); 2 Hz exceeds
    # it by 0.2 on every fold (paired SE 0: outside); 4 Hz by 0, 0.02, 0, 0.02 (below).
    per_fold = np.array(
        [
            [[1.2], [1.3], [1.1], [1.2]],  # 2 Hz: excess 0.2 on every fold → SE 0, outside
            [[1.00], [1.02], [1.00], [1.02]],  # 4 Hz: excess 0, 0.02, 0, 0.02 → mean 0.01, SE 0.0058
            [[1.0], [1.0], [1.0], [1.0]],  # 8 Hz: the best
            [[1.1], [1.0], [1.1], [1.0]],  # 16 Hz
        ]
    )
    chosen, best, se = one_standard_error_choice((2.0, 4.0, 8.0, 16.0), per_fold)
    assert best == (8.0,)
    # 4 Hz: mean excess 0.01 > its paired SE std([0, .02, 0, .02], ddof=1)/2 = 0.0058: outside too.
    assert se[1, 0] == pytest.approx(np.std([0, 0.02, 0, 0.02], ddof=1) / 2)
    assert chosen == (8.0,)
    # Noisier folds make 4 Hz indistinguishable from 8 Hz: the smoother one is taken.
    per_fold[1, :, 0] = [0.97, 1.05, 0.97, 1.05]
    chosen, _best, _se = one_standard_error_choice((2.0, 4.0, 8.0, 16.0), per_fold)
    assert chosen == (4.0,)


def test_a_per_joint_mix_that_predicts_worse_than_one_cutoff_gives_way_to_it():
    # Two joints, 4 folds, 3 candidates; mean over the joints per fold (each joint counts alike).
    per_fold = np.array(
        [
            [[1.2, 1.0], [1.2, 1.0], [1.2, 1.0], [1.2, 1.0]],  # 2 Hz: mean 1.10 on every fold
            [[1.0, 1.1], [1.0, 1.1], [1.0, 1.1], [1.0, 1.1]],  # 4 Hz: mean 1.05, the best
            [[1.1, 1.2], [1.1, 1.2], [1.1, 1.2], [1.1, 1.2]],  # 8 Hz: mean 1.15
        ]
    )
    # The per-joint rule: joint 1 best at 4 Hz, joint 2 at 2 Hz (zero SE: no other within).
    mix, _best, _se = one_standard_error_choice((2.0, 4.0, 8.0), per_fold)
    assert mix == (4.0, 2.0)
    # The mix at 1.10, 1.02, 1.10, 1.02 over the folds: its excess over 1.05 has mean 0.01 and
    # paired SE std([.05, −.03, .05, −.03], ddof=1)/2 = 0.023 → within: it holds.
    wobbly = np.array([[1.10, 1.10], [1.02, 1.02], [1.10, 1.10], [1.02, 1.02]])
    assert crossval._mix_holds(wobbly, per_fold)
    # The mix at mean 1.08 on every fold: excess 0.03 with SE 0 → it does not.
    worse = np.full((4, 2), 1.08)
    assert not crossval._mix_holds(worse, per_fold)
    # Then one cutoff for every joint: 4 Hz (2 Hz exceeds it by 0.05 with SE 0).
    assert crossval._common_choice((2.0, 4.0, 8.0), per_fold) == 4.0


def _noisy_log(model, seed: int, noise_rad: float, torque_noise: float) -> Log:
    """A slow exciting motion (harmonics of 0.3 Hz up to 1.5 Hz) whose positions carry white
    noise: q̈'s noise grows as the cutoff to the power 2.5 while the motion needs a few Hz."""
    t, q, qd, qdd = sines(model, 40.0, RATE, seed=seed, f0_hz=0.3)
    tau = inverse_dynamics(model, q, qd, qdd)
    rng = np.random.default_rng(seed + 100)
    q_measured = q + noise_rad * rng.standard_normal(q.shape)
    tau_measured = tau + torque_noise * tau.std(axis=0) * rng.standard_normal(tau.shape)
    return Log(np.round(t * 1e9).astype(np.int64), model.joint_names, q_measured, effort=tau_measured)


@pytest.fixture(scope="module")
def noisy_log(tmp_path_factory, robots_dir):
    """A fit log, and a second motion with exact torques to judge each fit's predictions on: the
    best cutoff in hindsight is the one whose model predicts the second log best."""
    model = with_friction(load_robot(robots_dir / "articulated_3r.toml"))
    folder = tmp_path_factory.mktemp("cv")
    write_log_csv(folder / "fit.csv", _noisy_log(model, 4, 5e-5, 0.01))
    write_log_csv(folder / "check.csv", _noisy_log(model, 9, 5e-5, 0.0))
    return folder / "fit.csv", folder / "check.csv"


def _held_out_error(robot_path, fit, check, differentiation, out):
    """The worst joint's relative RMS error predicting `check` with a model fitted on `fit`."""
    model = load_robot(robot_path)
    options = RegressorOptions(friction=("viscous", "coulomb", "offset"))
    result = identify(
        model,
        robot_path,
        [fit],
        out,
        ingest=IngestConfig(),
        differentiation=differentiation,
        config=IdentifyConfig(options=options, states="none"),
    )
    # The fit's cutoffs replayed: this judges the fit's choice, not the prediction's own.
    checked = validate(
        model, result.model_file, check, IngestConfig(), model_path=out / "model.json", choose_cutoff=False
    )
    return float(checked.errors.rel_rms.max()), result.model_file


@pytest.fixture(scope="module")
def cv_fit(noisy_log, robots_dir, tmp_path_factory):
    """The default (cross-validated) fit of `noisy_log`: its held-out error and model file."""
    fit, check = noisy_log
    robot = robots_dir / "articulated_3r.toml"
    return _held_out_error(robot, fit, check, DifferentiationConfig(), tmp_path_factory.mktemp("cv"))


def test_cross_validation_is_near_the_cutoff_best_in_hindsight(noisy_log, cv_fit, robots_dir, tmp_path):
    fit, check = noisy_log
    robot = robots_dir / "articulated_3r.toml"
    chosen_error, mf = cv_fit
    selection = mf.cutoff_selection
    assert selection is not None
    fixed = {
        c: _held_out_error(robot, fit, check, DifferentiationConfig(cutoff_hz=c), tmp_path / f"c{c}")[0]
        for c in selection.candidates_hz
    }
    best = min(fixed.values())
    # The noise makes the highest cutoffs, and the motion the lowest, clearly worse: the choice is
    # not vacuous.
    assert fixed[max(fixed)] > 3 * best
    assert fixed[min(fixed)] > 3 * best
    assert chosen_error <= 1.10 * best, (selection.chosen_hz, chosen_error, fixed)
    # The same log and settings give the same choice (no randomness in the rule).
    again = _held_out_error(robot, fit, check, DifferentiationConfig(), tmp_path / "again")[1]
    assert again.cutoff_selection is not None
    assert again.cutoff_selection.chosen_hz == selection.chosen_hz


def test_cutoff_spectrum_keeps_the_spectrum_rule_and_cv_is_for_fits(noisy_log, robots_dir, tmp_path):
    path, _check = noisy_log
    robot = str(robots_dir / "articulated_3r.toml")
    result = CliRunner().invoke(
        cli, ["identify", robot, str(path), "-o", str(tmp_path / "s"), "--cutoff", "spectrum"]
    )
    assert result.exit_code == 0, result.stderr
    doc = json.loads((tmp_path / "s" / "model.json").read_text())
    assert "cutoff_selection" not in doc
    assert doc["data"]["logs"][0]["differentiate"]["cutoff_source"].startswith("spectrum")
    refused = CliRunner().invoke(
        cli, ["differentiate", robot, str(path), "-o", str(tmp_path / "st.csv"), "--cutoff", "cv"]
    )
    assert refused.exit_code == 2
    assert "use it with identify or batch" in refused.stderr


def test_decimated_fits_choose_below_their_own_nyquist(noisy_log, robots_dir, tmp_path):
    path, _check = noisy_log
    out = tmp_path / "d"
    result = CliRunner().invoke(
        cli,
        ["identify", str(robots_dir / "articulated_3r.toml"), str(path), "-o", str(out), "--decimate", "4"],
    )
    assert result.exit_code == 0, result.stderr
    assert "cross-validation not possible" not in result.stderr
    selection = json.loads((out / "model.json").read_text())["cutoff_selection"]
    # 200 Hz decimated by 4: Nyquist 25 Hz, candidates up to 0.8 of it.
    assert max(selection["candidates_hz"]) <= 0.8 * 25.0


def test_a_mix_that_gave_way_is_recorded_and_said_in_the_report(cv_fit):
    from dataclasses import replace

    from dynid.pipeline.estimation.crossval import CutoffSelection
    from dynid.pipeline.report.verdict import _cutoffs

    _error, mf = cv_fit
    selection = mf.cutoff_selection
    assert selection is not None
    assert selection.per_joint_hz is not None
    gave_way = replace(
        selection, chosen_hz=(8.0, 8.0, 8.0), per_joint_hz=(5.04, 8.0, 12.7), mix_error=(1.0,) * 3
    )
    back = CutoffSelection.from_dict(json.loads(json.dumps(gave_way.to_dict())))
    assert back.per_joint_hz == (5.04, 8.0, 12.7)
    assert back.mix_error == (1.0, 1.0, 1.0)
    assert back.chosen_hz == (8.0, 8.0, 8.0)
    _label, text = _cutoffs(replace(mf, cutoff_selection=back))
    assert "the per-joint choice 5.04/8/12.7 Hz predicted worse" in text
    _label, kept = _cutoffs(replace(mf, cutoff_selection=replace(back, per_joint_hz=back.chosen_hz)))
    assert "predicted worse" not in kept
