"""A low-pass cutoff per joint, chosen from the spectrum of the measured positions.

Why the positions: q is what the derivatives are made of, and its spectrum is the sum of the motion's
(falling steeply with frequency) and a measurement floor that is flat for encoder quantization
(a step Δ gives white noise of variance Δ²/12, one-sided PSD Δ²/(6·f_s)) and for most sensor noise.
A zero-phase low-pass at f_c keeps the components below f_c and removes the rest. For the
derivatives q̇, q̈ each spectral component is weighted by (2πf)^k, the same for signal and noise,
so a component is worth keeping when its signal-to-noise ratio is above one: keeping it adds its
noise power, dropping it loses its signal power (a Wiener-type argument; Gautier's recommendation of a
filter "well above the motion bandwidth and below the noise" made quantitative). With the
measured PSD S = S_signal + F (F the floor), SNR = 1 is S = 2F: the cutoff is the highest
frequency at which the (band-smoothed) measured PSD still exceeds twice the floor.

On closed-loop logs this matters: the motion has content well above the excitation's harmonics
(the loop's response to friction reversals and to model error, at the control bandwidth and
beyond), and a fixed 10 Hz cutoff distorts q̈ exactly where the friction force changes sign.

Procedure (per joint, on up to `MAX_SAMPLES` samples of the uniformly sampled log):
1. Welch PSD (Hann window, `segment` samples, 50 % overlap, linear detrend per segment).
2. Floor F = median of the PSD over the top band [0.5, 1]·Nyquist (a median, so a few lines
   there do not move it). It is a floor only if the top band is flat: the median over
   [0.5, 0.7)·Nyquist over the median over [0.8, 1]·Nyquist is at most `FLATNESS_MAX` (white noise
   gives 1 to within a few %; a spectrum still falling as 1/f gives 1.5, as 1/f² 2.25).
3. Smooth the PSD over 1/6-octave bands (mean of the bins in [f/2^(1/12), f·2^(1/12)]), so the
   estimate's scatter (≈ 1/√segments) cannot fake a crossing.
4. f_c = the highest frequency below 0.5·Nyquist whose smoothed PSD is ≥ `snr_factor`·F
   (default 2: SNR 1), clipped to [`min_hz`, `max_hz`].

Without a floor (positions already smoothed by the robot's controller or interpolated by its
logger: the spectrum keeps falling to Nyquist, as on the KUKA LWR4+ logs) the data do not show
where the noise begins, and the joint gets `fallback_hz` (identify passes the fixed textbook default,
min(10 Hz, 0.8·Nyquist)). When the crossing lies above the upper clip, f_c is `max_hz`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dynid.pipeline.errors import SignalError
from dynid.pipeline.signal.spectrum import welch_psd

SNR_FACTOR = 100.0
"""Measured PSD over floor at the cutoff: 2 means signal power = noise power (SNR 1)."""
MIN_HZ = 2.0
"""Lowest automatic cutoff: above the fundamental and first harmonics of any excitation."""
MAX_FRACTION = 0.1
"""Highest automatic cutoff as a fraction of the sampling rate (100 Hz at 1 kHz)."""
FLATNESS_MAX = 1.5
"""Top-band flatness (lower over upper part) above which the spectrum has no noise floor."""
MAX_SAMPLES = 100_000
"""The spectrum uses at most this many samples, the first ones (100 s at 1 kHz): the same head of
the log the streamed differentiation reads before it starts, so a streamed and a whole-log run
choose the same cutoffs."""


@dataclass(frozen=True)
class CutoffChoice:
    """The cutoff chosen for each joint and the spectrum it was chosen on.

    Attributes
    ----------
    cutoff_hz : ndarray, shape (n,)
        Chosen cutoff per joint (Hz).
    floor : ndarray, shape (n,)
        Noise floor of the position PSD per joint (rad²/Hz or m²/Hz).
    freq_hz : ndarray, shape (m,)
        Frequencies of the smoothed spectrum.
    psd : ndarray, shape (m, n)
        Band-smoothed position PSD per joint.
    reached : ndarray of bool, shape (n,)
        Whether the spectrum fell to the floor criterion below the upper clip (False: clipped).
    floor_found : ndarray of bool, shape (n,)
        Whether the top band is a flat floor (False: the joint got the fallback cutoff).
    """

    cutoff_hz: np.ndarray
    floor: np.ndarray
    freq_hz: np.ndarray
    psd: np.ndarray
    reached: np.ndarray
    floor_found: np.ndarray

    def to_dict(self) -> dict[str, object]:
        """JSON-ready record (the spectrum thinned to at most 200 log-spaced points)."""
        keep = np.unique(np.geomspace(1, self.freq_hz.size - 1, 200).astype(int))
        return {
            "rule": f"highest frequency with position PSD ≥ {SNR_FACTOR:g}× the floor (SNR 1)",
            "cutoff_hz": [float(c) for c in self.cutoff_hz],
            "floor": [float(f) for f in self.floor],
            "reached": [bool(r) for r in self.reached],
            "floor_found": [bool(r) for r in self.floor_found],
            "spectrum": {
                "freq_hz": [float(f) for f in self.freq_hz[keep]],
                "psd": [[float(v) for v in row] for row in self.psd[keep]],
            },
        }


def _band_smooth(freq: np.ndarray, psd: np.ndarray, width_octaves: float) -> np.ndarray:
    """Mean of the PSD over [f·2^(−w/2), f·2^(w/2)] at each frequency (cumulative sums, no loops)."""
    half = 2.0 ** (width_octaves / 2.0)
    lo = np.searchsorted(freq, freq / half, side="left")
    hi = np.searchsorted(freq, freq * half, side="right")
    csum = np.vstack([np.zeros((1, psd.shape[1])), np.cumsum(psd, axis=0)])
    return (csum[hi] - csum[lo]) / np.maximum(hi - lo, 1)[:, None]


def choose_cutoffs(
    q: np.ndarray,
    rate_hz: float,
    *,
    snr_factor: float = SNR_FACTOR,
    min_hz: float = MIN_HZ,
    max_hz: float | None = None,
    fallback_hz: float | None = None,
    segment: int | None = None,
) -> CutoffChoice:
    """Cutoff per joint from the spectrum of uniformly sampled positions.

    Parameters
    ----------
    q : array-like, shape (N, n)
        Positions (rad or m) on a uniform grid.
    rate_hz : float
        Sampling rate.
    snr_factor : float
        Measured PSD over floor at the cutoff (see module docstring).
    min_hz, max_hz : float
        Clip of the result; `max_hz` defaults to `MAX_FRACTION`·rate.
    fallback_hz : float, optional
        Cutoff of a joint whose spectrum shows no flat floor; default `max_hz`.
    segment : int, optional
        Welch segment length; default the power of two nearest 2 s of samples (≥ 256).

    Raises
    ------
    SignalError
        Fewer than 4 segments of samples.
    """
    q = np.asarray(q, dtype=float)
    if q.ndim != 2:
        raise ValueError(f"q must have shape (N, n), not {q.shape}")
    q = q[:MAX_SAMPLES]
    if segment is None:
        segment = max(256, 2 ** round(np.log2(2.0 * rate_hz)))
    segment = min(segment, q.shape[0] // 4 * 2)
    if segment < 64:
        raise SignalError(
            f"{q.shape[0]} samples are too few to choose a cutoff from the spectrum",
            hint="Give --cutoff HZ",
        )
    max_hz = MAX_FRACTION * rate_hz if max_hz is None else max_hz
    freq, psd = welch_psd(q, rate_hz, segment)
    freq, psd = freq[1:], psd[1:]  # the DC bin says nothing about bandwidth
    nyq = rate_hz / 2.0
    top = freq >= 0.5 * nyq
    floor = np.median(psd[top], axis=0)
    lower = np.median(psd[(freq >= 0.5 * nyq) & (freq < 0.7 * nyq)], axis=0)
    upper = np.median(psd[freq >= 0.8 * nyq], axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        floor_found = ~(lower > FLATNESS_MAX * upper)
    smooth = _band_smooth(freq, psd, 1.0 / 6.0)
    below = freq < 0.5 * nyq
    above = (smooth >= snr_factor * floor[None, :]) & below[:, None]
    n = q.shape[1]
    cutoff = np.full(n, max_hz)
    reached = np.zeros(n, dtype=bool)
    fallback = max_hz if fallback_hz is None else fallback_hz
    for j in range(n):  # per joint, not per sample
        if not floor_found[j]:
            cutoff[j] = fallback
            continue
        idx = np.flatnonzero(above[:, j])
        if idx.size == 0:
            cutoff[j] = min_hz
            reached[j] = True
            continue
        f_last = float(freq[idx[-1]])
        reached[j] = f_last < max_hz
        cutoff[j] = float(np.clip(f_last, min_hz, max_hz))
    return CutoffChoice(cutoff, floor, freq, smooth, reached, floor_found)
