"""The Butterworth design, zero-phase filter and Welch PSD written for import speed, against
`scipy.signal` (the oracle) and against the closed-form Butterworth magnitude."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as ss
from dynid.pipeline.signal.iir import butterworth_sos, sos_poles, sosfiltfilt
from dynid.pipeline.signal.spectrum import welch_psd

RATES = ((15, 1000), (10, 200), (90, 200), (1, 1000))
CASES = [(order, fc, fs) for order in (1, 2, 3, 4, 5, 8) for fc, fs in RATES]


def _response(sos: np.ndarray, w: np.ndarray) -> np.ndarray:
    z = np.exp(1j * w)
    h = np.ones_like(z)
    for b0, b1, b2, a0, a1, a2 in sos:
        h *= (b0 + b1 / z + b2 / z**2) / (a0 + a1 / z + a2 / z**2)
    return h


@pytest.mark.parametrize(("order", "fc", "fs"), CASES)
def test_design_has_the_butterworth_magnitude(order: int, fc: float, fs: float) -> None:
    # Bilinear-warped Butterworth: |H|² = 1 / (1 + (tan(ω/2) / tan(ω_c/2))^(2·order)).
    sos = butterworth_sos(order, fc, fs)
    w = np.linspace(1e-3, np.pi - 1e-3, 400)
    wc = 2 * np.pi * fc / fs
    expected = 1.0 / np.sqrt(1.0 + (np.tan(w / 2) / np.tan(wc / 2)) ** (2 * order))
    np.testing.assert_allclose(np.abs(_response(sos, w)), expected, rtol=1e-9, atol=1e-12)
    assert sos.shape == ((order + 1) // 2, 6)
    assert np.all(np.abs(sos_poles(sos)) < 1.0)


@pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")
@pytest.mark.parametrize(("order", "fc", "fs"), CASES)
def test_poles_and_filter_equal_scipy(order: int, fc: float, fs: float) -> None:
    ours = butterworth_sos(order, fc, fs)
    theirs = ss.butter(order, fc, fs=fs, output="sos")
    _, p, _ = ss.sos2zpk(theirs)
    p = p[np.abs(p) > 0]  # SciPy pads a first-order section with a pole at 0
    np.testing.assert_allclose(np.sort_complex(sos_poles(ours)), np.sort_complex(p), atol=1e-12)
    rng = np.random.default_rng(order * 1000 + fc)
    x = np.cumsum(rng.normal(size=(3000, 3)), axis=0) + rng.normal(size=(3000, 3))
    got, want = sosfiltfilt(ours, x), ss.sosfiltfilt(theirs, x, axis=0)
    assert np.max(np.abs(got - want)) <= 1e-10 * np.max(np.abs(want))
    column = sosfiltfilt(ours, x[:, 1])
    np.testing.assert_allclose(column, want[:, 1], rtol=0, atol=1e-10 * np.max(np.abs(want)))


def test_filter_keeps_a_line_and_removes_a_tone_above_the_cutoff() -> None:
    # A unit-DC-gain zero-phase filter passes a ramp unchanged once the start transient (poles
    # |p| ≈ 0.96 at 10 Hz / 1 kHz: below 1e-12 after ~700 samples) has died out.
    t = np.arange(3000) / 1000.0
    line = 0.3 + 2.0 * t
    sos = butterworth_sos(4, 10.0, 1000.0)
    np.testing.assert_allclose(sosfiltfilt(sos, line)[800:-800], line[800:-800], rtol=0, atol=1e-9)
    tone = np.sin(2 * np.pi * 200.0 * t)
    # |H(200 Hz)|² for order 4 at 10 Hz is below 1e-10: the tone is gone away from the edges.
    assert np.max(np.abs(sosfiltfilt(sos, line + tone)[800:-800] - line[800:-800])) < 1e-6


def test_filter_refuses_too_short_input() -> None:
    sos = butterworth_sos(4, 10.0, 1000.0)
    with pytest.raises(ValueError, match="too few"):
        sosfiltfilt(sos, np.zeros(15))


def test_design_refuses_cutoff_at_nyquist() -> None:
    with pytest.raises(ValueError, match="cutoff"):
        butterworth_sos(4, 500.0, 1000.0)


@pytest.mark.parametrize(("n", "segment"), [(60000, 2048), (10000, 256), (5001, 257)])
def test_welch_equals_scipy(n: int, segment: int) -> None:
    rng = np.random.default_rng(n)
    x = np.cumsum(rng.normal(size=(n, 4)), axis=0) + 0.01 * np.arange(n)[:, None]
    f, p = welch_psd(x, 1000.0, segment)
    f2, p2 = ss.welch(x, fs=1000.0, window="hann", nperseg=segment, detrend="linear", axis=0)
    np.testing.assert_allclose(f, f2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p, p2, rtol=1e-10)


def test_welch_of_white_noise_is_flat_at_its_variance() -> None:
    # White noise of variance σ² has one-sided density 2σ²/fs.
    rng = np.random.default_rng(7)
    sigma, fs = 0.5, 1000.0
    _, p = welch_psd(rng.normal(0.0, sigma, (200_000, 1)), fs, 1024)
    assert np.median(p[5:-5]) == pytest.approx(2 * sigma**2 / fs, rel=0.03)
