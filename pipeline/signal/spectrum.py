"""Welch power spectral density of uniformly sampled columns, with numpy's FFT.

Written here rather than taken from `scipy.signal.welch` for the import cost only (see
`dynid.pipeline.signal.iir`): the estimator is Welch's (1967) averaged periodogram with the
conventions of `scipy.signal.welch(window="hann", detrend="linear")`, which the tests use as the
oracle: periodic Hann window, half-overlapping segments, each segment's least-squares line
removed, density scaling 1/(fs·Σw²), one-sided (the bins other than DC and Nyquist doubled).
"""

from __future__ import annotations

import numpy as np


def welch_psd(x: np.ndarray, rate_hz: float, segment: int) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD of each column of `x` (N, m) along axis 0.

    Returns (freq (segment//2 + 1,) in Hz, psd (segment//2 + 1, m) in unit²/Hz).
    Raises ValueError when `x` has fewer than `segment` rows.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 2:
        raise ValueError(f"x must have shape (N, m), not {x.shape}")
    if segment < 2 or x.shape[0] < segment:
        raise ValueError(f"segment {segment} needs 2 ≤ segment ≤ {x.shape[0]} rows")
    step = segment - segment // 2
    starts = np.arange(0, x.shape[0] - segment + 1, step)
    window = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(segment) / segment)
    t = np.arange(segment) - (segment - 1) / 2.0
    t_norm = t / np.dot(t, t)
    psd = np.zeros((segment // 2 + 1, x.shape[1]))
    # One segment at a time: memory stays at one segment of all columns, whatever N is.
    for s in starts:  # per segment (≈ N / segment iterations), not per sample
        seg = x[s : s + segment]
        seg = seg - seg.mean(axis=0) - np.outer(t, t_norm @ seg)
        spec = np.fft.rfft(seg * window[:, None], axis=0)
        psd += spec.real**2 + spec.imag**2
    psd /= starts.size * rate_hz * np.dot(window, window)
    psd[1 : segment // 2 + (segment % 2)] *= 2.0
    return np.fft.rfftfreq(segment, 1.0 / rate_hz), psd
