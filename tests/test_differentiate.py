"""Differentiation: analytic signals with derived error bounds, Savitzky–Golay exactness, noise gain,
streaming equal to the whole-log result, unwrapping, decimation, bad inputs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.errors import DynidError, SignalError
from dynid.pipeline.logs.log import Log, write_log_csv
from dynid.pipeline.logs.records import LogRecord
from dynid.pipeline.signal.differentiate import (
    DifferentiationConfig,
    differentiate,
    differentiate_stream,
    savgol_window_for,
)
from helpers.logs import (
    NS,
    SineMotion,
    jittered_times,
    joint_names,
    make_robot,
    sine_log,
    write_urdf,
)
from scipy import signal

NAMES = joint_names(3)


def _pieces(log: Log, sizes: list[int]) -> list[Log]:
    out, i, k = [], 0, 0
    while i < log.n_samples:
        step = sizes[k % len(sizes)]
        sl = slice(i, i + step)
        out.append(
            log.replace(
                t_ns=log.t_ns[sl],
                position=log.position[sl],
                velocity=None if log.velocity is None else log.velocity[sl],
                effort=None if log.effort is None else log.effort[sl],
            )
        )
        i += step
        k += 1
    return out


def _impulse_norms(sos: np.ndarray, dt: float, n: int = 8001) -> tuple[float, float]:
    """‖g_v‖₁, ‖g_a‖₁ of (filtfilt then central difference / 3-point second difference)."""
    x = np.zeros(n)
    x[n // 2] = 1.0
    y = signal.sosfiltfilt(sos, x, padlen=0)
    gv = np.gradient(y, dt)
    ga = (y[2:] - 2 * y[1:-1] + y[:-2]) / dt**2
    return float(np.abs(gv).sum()), float(np.abs(ga).sum())


# --------------------------------------------------------------------------- accuracy


def test_butterworth_sines_jittered_within_derived_bound():
    """Sums of sines (f ≤ 2 Hz) sampled at 1 kHz with ±25 % jitter, 4th-order Butterworth at a
    given 10 Hz, cubic resampling, default trim.

    Derivation of the bound, per sample, for q̇ (q̈ likewise):

    - Signal: the pipeline is linear. On the uniform grid each component a·sin(ωt+φ) comes out of the
      zero-phase filter multiplied by |H(ω)|² (exact away from the edges), and the central difference
      multiplies its derivative by sin(ωh)/(ωh) (q̈: (2 − 2cos ωh)/(ωh)²). So the error is at most
      Σ a·ω·|1 − |H|²·sin(ωh)/(ωh)| (q̈: Σ a·ω²·|1 − |H|²·(2−2cos ωh)/(ωh)²|), with |H| from
      `sosfreqz` of the same design.
    - Resampling: the cubic spline's error is ≤ (5/384)·h⁴·max|q⁗| (h the largest sample interval;
      a factor 2 allows for the not-a-knot ends); filtering and differencing it gives at most that
      times ‖g‖₁, the ℓ¹ norm of the (filter + difference) impulse response.
    - Edges: after the default trim the start-up transient of each of the two passes has decayed to
      1e-5 of at most the signal amplitude Σa times ‖g‖₁: 2·1e-5·Σa·‖g‖₁.
    """
    rng = np.random.default_rng(21)
    motion = SineMotion.random(3, rng, f_max=2.0)
    t_ns = jittered_times(20_000, 1000.0, rng, jitter=0.25)
    log = sine_log(motion, t_ns, NAMES)
    states = differentiate(log, DifferentiationConfig(cutoff_hz=10.0))
    d = states.record.sections["differentiate"]
    fs, fc = d["rate_hz"], d["cutoff_hz"]
    assert fc == 10.0
    assert d["order"] == 4
    h = 1.0 / fs
    sos = signal.butter(4, fc, fs=fs, output="sos")
    f = motion.omega / (2 * np.pi)
    _, resp = signal.sosfreqz(sos, worN=f.ravel(), fs=fs)
    h2 = (np.abs(resp) ** 2).reshape(f.shape)
    wh = motion.omega * h
    sig_v = (motion.amp * motion.omega * np.abs(1 - h2 * np.sin(wh) / wh)).sum(axis=1)
    sig_a = (motion.amp * motion.omega**2 * np.abs(1 - h2 * (2 - 2 * np.cos(wh)) / wh**2)).sum(axis=1)
    h_max = np.diff(t_ns).max() * 1e-9
    q4 = (motion.amp * motion.omega**4).sum(axis=1)
    eps_r = 2 * 5 / 384 * h_max**4 * q4
    gv, ga = _impulse_norms(sos, h)
    amp = motion.amp.sum(axis=1)
    bound_v = sig_v + gv * eps_r + 2e-5 * amp * gv
    bound_a = sig_a + ga * eps_r + 2e-5 * amp * ga
    t = (states.t_ns - t_ns[0]) * 1e-9
    err_v = np.abs(states.velocity - motion.qd(t)).max(axis=0)
    err_a = np.abs(states.acceleration - motion.qdd(t)).max(axis=0)
    assert np.all(err_v <= bound_v), (err_v, bound_v)
    assert np.all(err_a <= bound_a), (err_a, bound_a)
    # The bound is tight enough to mean something: below 0.1 % of the signals' scale.
    assert np.all(bound_v < 1e-3 * np.abs(motion.qd(t)).max(axis=0))
    assert np.all(bound_a < 1e-2 * np.abs(motion.qdd(t)).max(axis=0))
    # Away from the edges only the signal and resampling terms remain.
    inner = slice(3 * d["trim_samples"], -3 * d["trim_samples"])
    err_vi = np.abs(states.velocity[inner] - motion.qd(t[inner])).max(axis=0)
    assert np.all(err_vi <= sig_v + gv * eps_r)
    # Effort gets the same zero-phase filter (parallel filtering): τ = 2q̈ + q.
    tau_ref = 2 * motion.qdd(t) + motion.q(t)
    bound_tau = 2 * sig_a + (motion.amp * np.abs(1 - h2)).sum(axis=1) + 4e-5 * amp * ga
    assert np.all(
        np.abs(states.effort - tau_ref).max(axis=0)
        <= bound_tau + 2 * (motion.amp * motion.omega**2).sum(1) * 1e-5
    )


def test_noise_gain_matches_frequency_response():
    """White noise σ on q (uniform grid): the std of q̇ is σ·√((1/π)∫₀^π |H(θ)|⁴ sin²θ dθ)/h and of q̈
    σ·√((1/π)∫₀^π |H(θ)|⁴ (2−2cos θ)² dθ)/h² — computed from `sosfreqz`, not from the time-domain code."""
    rng = np.random.default_rng(4)
    n, fs, sigma = 200_000, 1000.0, 1e-3
    t_ns = jittered_times(n, fs)
    log = Log(t_ns=t_ns, joint_names=("a",), position=sigma * rng.standard_normal((n, 1)))
    states = differentiate(log, DifferentiationConfig(cutoff_hz=10.0))
    sos = signal.butter(4, 10.0, fs=fs, output="sos")
    theta = np.linspace(0, np.pi, 200_001)
    _, resp = signal.sosfreqz(sos, worN=theta)
    h4 = np.abs(resp) ** 4
    pred_v = sigma * fs * math.sqrt(np.trapezoid(h4 * np.sin(theta) ** 2, theta) / np.pi)
    pred_a = sigma * fs**2 * math.sqrt(np.trapezoid(h4 * (2 - 2 * np.cos(theta)) ** 2, theta) / np.pi)
    assert states.velocity.std() == pytest.approx(pred_v, rel=0.05)
    assert states.acceleration.std() == pytest.approx(pred_a, rel=0.05)


def test_savgol_is_exact_on_cubics_even_jittered():
    """A not-a-knot cubic spline reproduces a cubic, and a degree-3 Savitzky–Golay fit differentiates it
    exactly, so q̇ and q̈ are exact up to rounding, edges included (mode="interp")."""
    rng = np.random.default_rng(9)
    t_ns = jittered_times(3000, 500.0, rng, jitter=0.3)
    t = (t_ns - t_ns[0]) * 1e-9
    c = rng.normal(size=(4, 2))
    q = c[0] + c[1] * t[:, None] + c[2] * t[:, None] ** 2 + c[3] * t[:, None] ** 3
    log = Log(t_ns=t_ns, joint_names=("a", "b"), position=q, effort=q.copy())
    cfg = DifferentiationConfig(
        method="savgol", savgol_window=41, savgol_polyorder=3, rate_hz=500.0, trim_s=0.0
    )
    s = differentiate(log, cfg)
    assert s.n_samples == grid_len(t_ns, 500.0)
    tg = (s.t_ns - t_ns[0]) * 1e-9
    qd = c[1] + 2 * c[2] * tg[:, None] + 3 * c[3] * tg[:, None] ** 2
    qdd = 2 * c[2] + 6 * c[3] * tg[:, None]
    np.testing.assert_allclose(s.velocity, qd, rtol=1e-9, atol=1e-9 * np.abs(qd).max())
    np.testing.assert_allclose(s.acceleration, qdd, rtol=1e-9, atol=1e-9 * np.abs(qdd).max())
    np.testing.assert_allclose(s.effort, s.position, rtol=0, atol=1e-12)


def grid_len(t_ns: np.ndarray, rate: float) -> int:
    return int((t_ns[-1] - t_ns[0]) * rate // NS) + 1


def test_savgol_default_window_is_the_minus_3_db_window():
    w = savgol_window_for(10.0, 1000.0, 3)
    omega = 2 * np.pi * 10.0 / 1000.0

    def gain(win: int) -> float:
        cf = signal.savgol_coeffs(win, 3)
        k = np.arange(-(win // 2), win // 2 + 1)
        return abs(np.sum(cf * np.exp(-1j * omega * k)))

    assert w % 2 == 1
    assert gain(w) <= 2**-0.5 < gain(w - 2)


def test_logged_velocity_is_filtered_not_differentiated():
    rng = np.random.default_rng(2)
    motion = SineMotion.random(3, rng)
    t_ns = jittered_times(6000, 1000.0)
    log = sine_log(motion, t_ns, NAMES)
    bad = log.replace(position=log.position + 0.3 * np.sign(np.sin(np.arange(6000) / 50.0))[:, None])
    s = differentiate(bad, DifferentiationConfig(velocity="logged"))
    t = (s.t_ns - t_ns[0]) * 1e-9
    # Positions were corrupted by steps; logged velocities are untouched by them.
    assert np.abs(s.velocity - motion.qd(t)).max() < 1e-3 * np.abs(motion.qd(t)).max()
    assert np.abs(s.acceleration - motion.qdd(t)).max() < 1e-2 * np.abs(motion.qdd(t)).max()
    with pytest.raises(SignalError, match="the log has no velocities"):
        differentiate(log.replace(velocity=None), DifferentiationConfig(velocity="logged"))


def test_default_trim_is_the_settling_of_the_slowest_pole():
    t_ns = jittered_times(5000, 200.0)
    log = Log(t_ns=t_ns, joint_names=("a",), position=np.sin(np.arange(5000) / 100.0)[:, None])
    s = differentiate(log, DifferentiationConfig(cutoff_hz=10.0))
    d = s.record.sections["differentiate"]
    _, p, _ = signal.sos2zpk(signal.butter(4, 10.0, fs=200.0, output="sos"))
    expected = math.ceil(math.log(1e-5) / math.log(np.abs(p).max()))
    assert d["trim_samples"] == expected
    assert d["trimmed_samples"] == [expected, expected]
    assert s.n_samples == 5000 - 2 * expected
    assert s.t_ns[0] == t_ns[expected]


# --------------------------------------------------------------------------- decimation, unwrap, meta


def test_decimation_keeps_every_kth_filtered_sample():
    rng = np.random.default_rng(6)
    log = sine_log(SineMotion.random(3, rng), jittered_times(8000, 1000.0, rng, jitter=0.2), NAMES)
    full = differentiate(log, DifferentiationConfig(cutoff_hz=8.0))
    dec = differentiate(log, DifferentiationConfig(cutoff_hz=8.0, decimate=4))
    np.testing.assert_array_equal(dec.t_ns, full.t_ns[::4])
    np.testing.assert_array_equal(dec.acceleration, full.acceleration[::4])
    np.testing.assert_array_equal(dec.effort, full.effort[::4])
    assert dec.record.sections["differentiate"]["output_rate_hz"] == pytest.approx(
        full.record.sections["differentiate"]["rate_hz"] / 4
    )
    with pytest.raises(SignalError, match="decimating would alias"):
        differentiate(log, DifferentiationConfig(cutoff_hz=80.0, decimate=10))


def test_continuous_joints_are_unwrapped():
    t_ns = jittered_times(6000, 1000.0)
    t = (t_ns - t_ns[0]) * 1e-9
    theta = 3.0 * t + 0.5 * np.sin(2 * t)
    wrapped = np.angle(np.exp(1j * theta))
    log = Log(t_ns=t_ns, joint_names=("wheel", "arm"), position=np.column_stack([wrapped, wrapped]))
    model = make_robot(("wheel", "arm"), continuous=(True, False))
    s = differentiate(log, continuous=model)
    tg = (s.t_ns - t_ns[0]) * 1e-9
    assert np.abs(s.velocity[:, 0] - (3.0 + np.cos(2 * tg))).max() < 1e-4
    assert np.all(np.diff(s.position[:, 0]) > 0)
    assert np.abs(s.velocity[:, 1]).max() > 10  # the non-continuous column keeps its jumps
    assert s.record.sections["differentiate"]["unwrapped_joints"] == ["wheel"]
    off = differentiate(log, DifferentiationConfig(unwrap=False), continuous=(True, False))
    assert np.abs(off.velocity[:, 0]).max() > 10


def test_meta_records_how_states_were_made():
    rng = np.random.default_rng(1)
    t_ns = jittered_times(4000, 1000.0, rng, jitter=0.1)
    t_ns = np.concatenate([t_ns[:2000], t_ns[2003:]])  # a 4 ms hole: bridged, counted
    log = sine_log(SineMotion.random(3, rng), t_ns, NAMES)
    log = log.replace(record=LogRecord.from_document({"ingest": {"format": "csv"}}))
    s = differentiate(log, DifferentiationConfig(cutoff_hz=12.0, order=3))
    d = s.record.sections["differentiate"]
    for key in ("rate_hz", "cutoff_hz", "order", "method", "trimmed_samples", "max_interval_s", "decimate"):
        assert key in d
    assert (d["cutoff_hz"], d["order"], d["method"]) == (12.0, 3, "butterworth")
    assert d["n_long_intervals"] == 1
    assert d["max_interval_s"] == pytest.approx((t_ns[2000] - t_ns[1999]) * 1e-9)
    # The states keep the record of the log they came from.
    assert s.record.read == log.record.read
    assert DifferentiationConfig.from_dict(d["config"]) == DifferentiationConfig(cutoff_hz=12.0, order=3)


# --------------------------------------------------------------------------- streaming


@pytest.mark.parametrize(
    "cfg",
    [
        DifferentiationConfig(rate_hz=1000.0),
        DifferentiationConfig(rate_hz=1000.0, cutoff_hz=4.0, decimate=3),
        DifferentiationConfig(rate_hz=1000.0, method="savgol", savgol_window=61),
        DifferentiationConfig(rate_hz=1000.0, velocity="logged", resample="linear"),
    ],
    ids=["butterworth", "low-cutoff-decimated", "savgol", "logged-linear"],
)
def test_stream_equals_whole(cfg):
    """Block-wise processing with margins gives the whole-log states to 1e-9 relative."""
    rng = np.random.default_rng(17)
    t_ns = jittered_times(40_000, 1000.0, rng, jitter=0.25)
    t = (t_ns - t_ns[0]) * 1e-9
    log = sine_log(SineMotion.random(3, rng), t_ns, NAMES)
    wrapped = log.position.copy()
    wrapped[:, 0] = np.angle(np.exp(1j * (4.0 * t + wrapped[:, 0])))
    log = log.replace(position=wrapped)
    cont = (True, False, False)
    whole = differentiate(log, cfg, continuous=cont)
    stream = differentiate_stream(_pieces(log, [3001, 777, 5000, 1234]), cfg, continuous=cont, block_min=2000)
    parts = list(stream)
    assert len(parts) >= 3  # a first block, interior blocks, a last block
    np.testing.assert_array_equal(np.concatenate([p.t_ns for p in parts]), whole.t_ns)
    # Tolerance: 1e-9 of the signal, or the rounding floor of the differences themselves when it is
    # larger (16 ulps of the unwrapped angle, ~130 rad here, divided by h or h²).
    h = 1e-3
    floor = 16 * np.finfo(float).eps * np.abs(whole.position).max()
    for attr, k in (("position", 0), ("velocity", 1), ("acceleration", 2), ("effort", 0)):
        got = np.concatenate([getattr(p, attr) for p in parts])
        ref = getattr(whole, attr)
        assert np.abs(got - ref).max() <= max(1e-9 * np.abs(ref).max(), floor / h**k), attr
    assert stream.document["n_output_samples"] == whole.n_samples
    assert stream.document["trimmed_samples"] == whole.record.sections["differentiate"]["trimmed_samples"]


def test_stream_estimates_the_rate_like_the_whole_call():
    """Without --rate both use the median interval (the stream over its first RATE_SAMPLES samples,
    here the whole jittered log), so they agree."""
    rng = np.random.default_rng(3)
    log = sine_log(SineMotion.random(3, rng), jittered_times(20_000, 500.0, rng, jitter=0.2), NAMES)
    whole = differentiate(log)
    parts = list(differentiate_stream(_pieces(log, [4000]), DifferentiationConfig(), block_min=1000))
    np.testing.assert_array_equal(np.concatenate([p.t_ns for p in parts]), whole.t_ns)
    got = np.concatenate([p.velocity for p in parts])
    assert np.abs(got - whole.velocity).max() <= 1e-9 * np.abs(whole.velocity).max()


def test_stream_memory_is_bounded():
    """The buffer never holds much more than a block plus its margins (flat memory)."""
    rng = np.random.default_rng(0)
    log = sine_log(SineMotion.random(2, rng), jittered_times(120_000, 1000.0, rng, jitter=0.2), ("a", "b"))
    pieces = _pieces(log, [5000])
    stream = differentiate_stream(iter(pieces), DifferentiationConfig(rate_hz=1000.0), block_min=8192)
    sizes = [p.n_samples for p in stream]
    assert max(sizes) < 20_000
    assert sum(sizes) == stream.document["n_output_samples"]


# --------------------------------------------------------------------------- bad inputs


def test_gap_is_refused_with_its_location():
    t_ns = jittered_times(10_000, 1000.0)
    t_ns = np.concatenate([t_ns[:5000], t_ns[5050:]])
    log = Log(t_ns=t_ns, joint_names=("a",), position=np.zeros((t_ns.shape[0], 1)))
    with pytest.raises(
        SignalError, match=r"1 gap\(s\) longer than 0.02 s in the samples, at t = 4.999 s \(\+0.051 s\)"
    ):
        differentiate(log)
    assert differentiate(log, DifferentiationConfig(max_gap_s=0.1)).n_samples > 0


def test_too_short_for_the_filter():
    t_ns = jittered_times(500, 1000.0)
    log = Log(t_ns=t_ns, joint_names=("a",), position=np.zeros((500, 1)))
    with pytest.raises(SignalError, match="the log is too short for the filter: 500 samples at 1000 Hz"):
        differentiate(log, DifferentiationConfig(cutoff_hz=10.0))


def test_config_validation():
    with pytest.raises(ValueError, match="savgol_window must be an odd integer"):
        DifferentiationConfig(method="savgol", savgol_window=20)
    with pytest.raises(ValueError, match="method must be one of butterworth, savgol"):
        DifferentiationConfig(method="kalman")
    with pytest.raises(DynidError, match="unknown differentiation setting"):
        DifferentiationConfig.from_dict({"cut_off": 3})
    with pytest.raises(SignalError, match="is not below the Nyquist frequency"):
        differentiate(
            Log(t_ns=jittered_times(5000, 100.0), joint_names=("a",), position=np.zeros((5000, 1))),
            DifferentiationConfig(cutoff_hz=60.0),
        )


# --------------------------------------------------------------------------- CLI


@pytest.fixture
def canonical(tmp_path):
    rng = np.random.default_rng(8)
    log = sine_log(SineMotion.random(3, rng), jittered_times(5000, 500.0, rng, jitter=0.2), NAMES)
    path = tmp_path / "log.csv"
    record = LogRecord.from_document({"ingest": {"format": "mcap", "topic": "/joint_states"}})
    write_log_csv(path, log.replace(record=record))
    return path, log


def test_cli_differentiate_writes_states_and_summary(tmp_path, canonical):
    path, log = canonical
    out = tmp_path / "states.csv"
    robot = write_urdf(tmp_path / "r.urdf", NAMES)
    res = CliRunner().invoke(
        cli, ["differentiate", str(robot), str(path), "-o", str(out), "--cutoff", "8", "--decimate", "2"]
    )
    assert res.exit_code == 0, res.output
    assert "differentiate: 5000 samples →" in res.stderr
    assert "Butterworth order 4, 8 Hz" in res.stderr
    side = json.loads((tmp_path / "states.csv.json").read_text())
    assert side["differentiate"]["decimate"] == 2
    assert side["ingest"]["topic"] == "/joint_states"
    header = out.read_text().splitlines()[0].split(",")
    assert header[:2] == ["t", "q_joint_1"]
    assert "qdd_joint_3" in header
    assert header[-1] == "tau_joint_3"
    ref = differentiate(log, DifferentiationConfig(cutoff_hz=8.0, decimate=2))
    from dynid.pipeline.logs.ingest import read_log

    back = read_log(out, NAMES)
    np.testing.assert_allclose(
        back.acceleration, ref.acceleration, rtol=0, atol=1e-12 * np.abs(ref.acceleration).max()
    )


def test_cli_velocity_logged_and_robot_and_config(tmp_path, canonical):
    path, _ = canonical
    robot = write_urdf(tmp_path / "r.urdf", NAMES, continuous=(True, False, False))
    toml = tmp_path / "d.toml"
    toml.write_text("[differentiate]\ncutoff = 6.0\nfilter = 'savgol'\n")
    out = tmp_path / "s.csv"
    args = [
        "differentiate",
        str(robot),
        str(path),
        "-o",
        str(out),
        "--velocity-source",
        "logged",
        "--config",
        str(toml),
    ]
    res = CliRunner().invoke(cli, [*args, "--json"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)["differentiate"]
    assert (d["velocity"], d["method"], d["cutoff_hz"]) == ("logged", "savgol", 6.0)
    assert d["unwrapped_joints"] == ["joint_1"]


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("short", "the log is too short for the filter"),
        ("gap", "gap(s) longer than"),
        ("nyquist", "cutoff 400 Hz is not below the Nyquist frequency"),
        ("not canonical", "no position columns for the robot's joints"),
    ],
)
def test_cli_bad_inputs(tmp_path, canonical, case, message):
    path, log = canonical
    extra: list[str] = []
    if case == "short":
        write_log_csv(
            path,
            log.replace(
                t_ns=log.t_ns[:200],
                position=log.position[:200],
                velocity=log.velocity[:200],
                effort=log.effort[:200],
            ),
        )
    elif case == "gap":
        keep = np.r_[0:2000, 2100:5000]
        write_log_csv(
            path,
            log.replace(
                t_ns=log.t_ns[keep],
                position=log.position[keep],
                velocity=log.velocity[keep],
                effort=log.effort[keep],
            ),
        )
    elif case == "nyquist":
        extra = ["--cutoff", "400"]
    else:
        path.write_text("time,a,b\n0,1,2\n")
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    robot = write_urdf(tmp_path / "r.urdf", NAMES)
    res = CliRunner().invoke(
        cli, ["differentiate", str(robot), str(path), "-o", str(out_dir / "s.csv"), *extra]
    )
    assert res.exit_code == 1, res.output
    assert res.stderr.startswith(f"Error: {path}: ")
    assert message in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert list(out_dir.iterdir()) == []
