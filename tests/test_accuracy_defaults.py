"""The data-driven defaults of identify: cutoff per joint from the spectrum of q, slow rows left out
of each joint's equations, the torque-relative quality figure — each against an independent oracle."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.dynamics.regressor import RegressorOptions, regressor
from dynid.pipeline.errors import SignalError
from dynid.pipeline.estimation.base_params import find_base_parameters
from dynid.pipeline.estimation.estimate import Weighting, solve
from dynid.pipeline.estimation.quality import torque_flag, torque_relative_pct
from dynid.pipeline.estimation.rows import RowSelection
from dynid.pipeline.estimation.stack import StackBuilder
from dynid.pipeline.logs.log import Log, write_log_csv
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.signal.cutoff import SNR_FACTOR, choose_cutoffs
from dynid.pipeline.signal.differentiate import DifferentiationConfig, differentiate
from helpers.identify import state_log, with_friction
from scipy import signal

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"
FS = 1000.0


# --------------------------------------------------------------------------- cutoff: known spectrum


def _known_spectrum_signal(n: int, f0: float, order: int, amp: float, floor: float, seed: int):
    """White noise through a digital Butterworth (corner f0) plus white noise of one-sided PSD `floor`.

    The one-sided PSD of white noise of variance s² sampled at FS is 2s²/FS, so the signal's PSD is
    A·|H(f)|² with A = 2·amp²/FS, and the measured PSD is A·|H(f)|² + floor.
    """
    rng = np.random.default_rng(seed)
    sos = signal.butter(order, f0, fs=FS, output="sos")
    x = signal.sosfilt(sos, rng.standard_normal(n + 5000) * amp)[5000:]
    noise = rng.standard_normal(n) * math.sqrt(floor * FS / 2.0)
    return x + noise, sos, 2.0 * amp**2 / FS


@pytest.mark.parametrize(("f0", "order"), [(5.0, 4), (12.0, 3)])
def test_cutoff_is_where_the_known_spectrum_meets_the_snr_criterion(f0, order):
    floor = 1e-12
    q, sos, a = _known_spectrum_signal(200_000, f0, order, 1e-2, floor, seed=3)
    choice = choose_cutoffs(q[:, None], FS, max_hz=200.0)
    # Oracle: the exact PSD A·|H(f)|² + F reaches SNR_FACTOR·F at the root of A·|H|² = (k − 1)·F.
    f = np.linspace(0.5, 200.0, 400_001)
    _, h = signal.sosfreqz(sos, worN=f, fs=FS)
    exact = a * np.abs(h) ** 2
    f_true = f[np.flatnonzero(exact >= (SNR_FACTOR - 1.0) * floor)[-1]]
    # Tolerance: Welch with ~195 segments scatters the PSD by ≈ 1/√195 ≈ 7 %, smoothed over ~a dozen
    # bins at the crossing; on a slope of −2·order·10 dB/decade a relative PSD error ε moves the
    # crossing by ε/(2·order) in relative frequency; the 1/6-octave average of a power law f^(−2·order)
    # is biased up by < 10 %. Together < 3 %; 5 % is asserted.
    assert choice.cutoff_hz[0] == pytest.approx(f_true, rel=0.05)
    assert choice.floor[0] == pytest.approx(floor, rel=0.1)
    assert choice.reached[0]


def test_quantization_floor_and_clip():
    """An encoder step Δ gives a white floor Δ²/(6·FS); a joint whose motion fills the band is clipped."""
    delta = 2 * np.pi / 2**16
    t = np.arange(120_000) / FS
    rng = np.random.default_rng(0)
    slow = 0.5 * np.sin(2 * np.pi * 0.2 * t) + 0.2 * np.sin(2 * np.pi * 0.7 * t + 1.0)
    q = np.column_stack([np.round(slow / delta) * delta, rng.standard_normal(t.size)])
    choice = choose_cutoffs(q, FS)
    assert choice.floor[0] == pytest.approx(delta**2 / (6 * FS), rel=0.1)
    # White "motion": the measured PSD is flat, never SNR_FACTOR above its own top band.
    assert choice.cutoff_hz[1] == pytest.approx(2.0)
    assert choice.floor_found.all()


def test_a_spectrum_without_floor_gets_the_fallback():
    """Brown noise (a random walk: PSD ∝ 1/(4 sin²(πf/FS)) ≈ 1/f² well below Nyquist) has no floor.

    Its top-band flatness, median over [0.5, 0.7)·Nyq over median over [0.8, 1]·Nyq, is ≈
    sin²(π·0.9/2)/sin²(π·0.6/2) = 1.49 for the exact discrete PSD evaluated at the bands' centres
    (0.6 and 0.9 of Nyquist) — at the threshold; a doubly integrated walk (PSD ∝ 1/sin⁴) gives
    its square, 2.22, and is refused. So the walk is integrated twice here.
    """
    rng = np.random.default_rng(5)
    walk = np.cumsum(np.cumsum(rng.standard_normal(60_000)))
    choice = choose_cutoffs(walk[:, None], FS, fallback_hz=7.0)
    assert not choice.floor_found[0]
    assert choice.cutoff_hz[0] == 7.0


def test_cutoff_needs_enough_samples():
    with pytest.raises(SignalError, match="too few to choose a cutoff"):
        choose_cutoffs(np.zeros((100, 2)), FS)


def test_auto_cutoffs_are_per_joint_and_recorded():
    """Two joints of different bandwidth get different filters; each equals a fixed filter at its cutoff."""
    floor = 1e-12
    qa, _, _ = _known_spectrum_signal(40_000, 4.0, 4, 1e-2, floor, seed=1)
    qb, _, _ = _known_spectrum_signal(40_000, 15.0, 4, 1e-2, floor, seed=2)
    t_ns = np.arange(40_000, dtype=np.int64) * 1_000_000
    log = Log(t_ns=t_ns, joint_names=("a", "b"), position=np.column_stack([qa, qb]))
    auto = differentiate(log)
    d = auto.record.sections["differentiate"]
    cuts = d["joint_cutoffs_hz"]
    assert cuts == pytest.approx(list(choose_cutoffs(log.position, FS).cutoff_hz))
    assert cuts[1] > 2 * cuts[0]
    assert d["cutoff_source"] == "spectrum of q per joint"
    # Trim from the slowest (lowest-cutoff) filter: same as a fixed filter at that cutoff.
    fixed = [differentiate(log, DifferentiationConfig(cutoff_hz=c, trim_s=d["trim_s"])) for c in cuts]
    for j in range(2):
        np.testing.assert_allclose(auto.position[:, j], fixed[j].position[:, j], rtol=0, atol=1e-12)
        np.testing.assert_allclose(auto.acceleration[:, j], fixed[j].acceleration[:, j], rtol=1e-9, atol=1e-9)
    # Replaying the recorded cutoffs gives the very same states.
    again = differentiate(log, DifferentiationConfig(joint_cutoffs_hz=tuple(cuts)))
    np.testing.assert_array_equal(again.acceleration, auto.acceleration)


def test_per_joint_cutoffs_are_validated():
    with pytest.raises(ValueError, match="joint_cutoffs_hz must be positive"):
        DifferentiationConfig(joint_cutoffs_hz=(10.0, -1.0))
    log = Log(
        t_ns=np.arange(5000, dtype=np.int64) * 1_000_000, joint_names=("a",), position=np.zeros((5000, 1))
    )
    with pytest.raises(SignalError, match="2 per-joint cutoffs for a log of 1 joints"):
        differentiate(log, DifferentiationConfig(joint_cutoffs_hz=(10.0, 20.0)))
    with pytest.raises(SignalError, match="per-joint cutoffs need the Butterworth filter"):
        differentiate(log, DifferentiationConfig(method="savgol", joint_cutoffs_hz=(10.0,)))


# --------------------------------------------------------------------------- rows


@pytest.fixture(scope="module")
def ur5():
    return with_friction(load_robot(ROBOTS / "ur5.urdf"))


def test_row_selection_equals_least_squares_on_the_kept_rows(ur5):
    """The stack with slow rows left out gives the OLS solution of an explicit matrix of the kept rows."""
    log = state_log(ur5, 8.0, 100.0, seed=4, noise=0.05)
    options = RegressorOptions(friction=("viscous", "coulomb", "offset"), armature=True)
    base = find_base_parameters(ur5, options, rng=np.random.default_rng(0))
    selection = RowSelection(min_speed=0.3)
    builder = StackBuilder(ur5, options, base, rows=selection, chunk=97)
    builder.add(log)
    stack = builder.finish()
    est = solve(stack, weighting=Weighting.NONE)
    y = regressor(ur5, log.position, log.velocity, log.acceleration, options).reshape(log.n_samples, 6, -1)
    y = y[:, :, list(base.independent)]
    keep = np.abs(log.velocity) >= 0.3
    rows = np.concatenate([y[keep[:, j], j] for j in range(6)])
    tau = np.concatenate([log.effort[keep[:, j], j] for j in range(6)])
    beta, *_ = np.linalg.lstsq(rows, tau, rcond=None)
    np.testing.assert_allclose(est.values, beta, rtol=1e-8, atol=1e-10)
    np.testing.assert_array_equal(stack.rows, keep.sum(axis=0))
    assert 0.2 < keep.mean() < 0.95  # the threshold does cut
    rec = stack.summary.row_selection
    assert rec is not None
    assert rec.fraction_kept == pytest.approx(list(keep.mean(axis=0)))
    # Torque-relative figure against the explicit rows: max_j σ_k·rms(Y_jk)/rms(τ_j).
    rho = torque_relative_pct(stack, est)
    expected = np.zeros(len(est.values))
    for j in range(6):
        yj, tj = y[keep[:, j], j], log.effort[keep[:, j], j]
        col_rms = np.sqrt(np.mean(yj**2, axis=0))
        expected = np.maximum(expected, 100 * est.std * col_rms / np.sqrt(np.mean(tj**2)))
    np.testing.assert_allclose(rho, expected, rtol=1e-9)


def test_row_selection_settings():
    assert RowSelection(min_speed=(0.1, 0.2)).thresholds(2).tolist() == [0.1, 0.2]
    with pytest.raises(ValueError, match="min_speed must be finite"):
        RowSelection(min_speed=-1.0)
    with pytest.raises(ValueError, match="2 min_speed values for 3 joints"):
        RowSelection(min_speed=(0.1, 0.2)).thresholds(3)


def test_torque_flags():
    assert [torque_flag(v) for v in (0.5, 2.0, 6.0, math.inf)] == ["ok", "caution", "poor", "poor"]


# --------------------------------------------------------------------------- the command


@pytest.fixture(scope="module")
def raw_log(tmp_path_factory, ur5):
    """A raw 1 kHz log (quantized positions, noisy torques) of the UR5 with friction."""
    log = state_log(ur5, 12.0, 1000.0, seed=5)
    delta = 2 * np.pi / 2**20
    rng = np.random.default_rng(9)
    raw = Log(
        t_ns=log.t_ns,
        joint_names=log.joint_names,
        position=np.round(log.position / delta) * delta,
        effort=log.effort + 0.01 * log.effort.std(axis=0) * rng.standard_normal(log.effort.shape),
    )
    path = tmp_path_factory.mktemp("acc") / "log.csv"
    write_log_csv(path, raw)
    return path


def test_identify_defaults_print_record_and_replay(raw_log, tmp_path):
    out = tmp_path / "id"
    res = CliRunner().invoke(
        cli, ["identify", str(ROBOTS / "ur5.urdf"), str(raw_log), "-o", str(out), "--json"]
    )
    assert res.exit_code == 0, res.stderr
    settings = next(line for line in res.stderr.splitlines() if line.startswith("identify:"))
    assert "Hz per joint (default: by cross-validation on held-out torque)" in settings
    assert "rows with |q̇| ≥ 0.02 rad/s (kept" in settings
    model = json.loads((out / "model.json").read_text())
    resolved = model["data"]["logs"][0]["differentiate"]
    assert len(resolved["joint_cutoffs_hz"]) == 6
    # The cross-validation curve behind them is recorded, and they are its choice.
    selection = model["cutoff_selection"]
    assert resolved["joint_cutoffs_hz"] == selection["chosen_hz"]
    assert set(selection["chosen_hz"]) <= set(selection["candidates_hz"])
    # predict replays the cutoffs chosen on the training log, not new ones.
    assert model["differentiation"]["config"]["joint_cutoffs_hz"] == resolved["joint_cutoffs_hz"]
    assert len(model["data"]["row_selection"]["fraction_kept"]) == 6
    summary = json.loads(res.stdout)
    assert all("torque_rel_pct" in p for p in summary["parameters"])
    res = CliRunner().invoke(
        cli, ["validate", str(ROBOTS / "ur5.urdf"), str(out / "model.json"), str(raw_log), "--json"]
    )
    assert res.exit_code == 0, res.stderr
    table = json.loads(res.stdout)["per_joint"]
    # identify --validate LOG records the very table `validate` prints, and reports it.
    out2 = tmp_path / "idv"
    res = CliRunner().invoke(
        cli, ["identify", str(ROBOTS / "ur5.urdf"), str(raw_log), "-o", str(out2), "--validate", str(raw_log)]
    )
    assert res.exit_code == 0, res.stderr
    assert f"validation on {raw_log}: overall relative error" in res.stderr
    recorded = json.loads((out2 / "model.json").read_text())["validation"][0]
    assert [r["rel_rms"] for r in recorded["per_joint"]] == pytest.approx([r["rel_rms"] for r in table])
    assert f"## Validation on {raw_log}" in (out2 / "report.md").read_text()
    assert "<title>residual against velocity</title>" in (out2 / "report.html").read_text()


def test_explicit_cutoff_and_min_speed_win(raw_log, tmp_path):
    out = tmp_path / "id"
    res = CliRunner().invoke(
        cli,
        [
            "identify",
            str(ROBOTS / "ur5.urdf"),
            str(raw_log),
            "-o",
            str(out),
            "--cutoff",
            "12",
            "--min-speed",
            "0",
        ],
    )
    assert res.exit_code == 0, res.stderr
    settings = next(line for line in res.stderr.splitlines() if line.startswith("identify:"))
    assert "cutoff 12 Hz" in settings
    assert settings.endswith("all rows")
    model = json.loads((out / "model.json").read_text())
    assert model["data"]["logs"][0]["differentiate"]["cutoff_hz"] == 12.0
    assert "joint_cutoffs_hz" not in model["data"]["logs"][0]["differentiate"]
    assert "row_selection" not in model["data"]
    res = CliRunner().invoke(
        cli, ["identify", str(ROBOTS / "ur5.urdf"), str(raw_log), "-o", str(out), "--min-speed", "-1"]
    )
    assert res.exit_code == 2
    assert "-1" in res.stderr


def test_streamed_auto_cutoffs_equal_the_whole_log():
    """The stream reads the same head for the spectrum as the whole-log call: same cutoffs, same states."""
    from dynid.pipeline.signal.differentiate import differentiate_stream

    floor = 1e-12
    qa, _, _ = _known_spectrum_signal(30_000, 6.0, 4, 1e-2, floor, seed=7)
    qb, _, _ = _known_spectrum_signal(30_000, 11.0, 4, 1e-2, floor, seed=8)
    t_ns = np.arange(30_000, dtype=np.int64) * 1_000_000
    log = Log(t_ns=t_ns, joint_names=("a", "b"), position=np.column_stack([qa, qb]))
    whole = differentiate(log)
    cuts = [slice(k, min(k + 7000, 30_000)) for k in range(0, 30_000, 7000)]
    pieces = [log.replace(t_ns=log.t_ns[c], position=log.position[c]) for c in cuts]
    stream = differentiate_stream(pieces, DifferentiationConfig(), block_min=4096)
    streamed = list(stream)
    assert stream.document["joint_cutoffs_hz"] == whole.record.sections["differentiate"]["joint_cutoffs_hz"]
    acc = np.concatenate([p.acceleration for p in streamed])
    np.testing.assert_allclose(
        acc, whole.acceleration, rtol=1e-9, atol=1e-9 * np.abs(whole.acceleration).max()
    )
