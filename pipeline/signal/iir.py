"""Butterworth design and zero-phase second-order-section filtering, without `scipy.signal`.

Why not `scipy.signal.butter`/`sosfiltfilt`: importing `scipy.signal` costs 0.75 s (SciPy 1.15)
to 1.15 s (SciPy 1.17, which parses every docstring at import) on this workplace's machines, more
than the whole filtering and regression of a 60 s 7-joint log. `identify` and `predict` pay it
once per process. The filter itself is short: a Butterworth low-pass has closed-form poles
(Oppenheim & Schafer, "Discrete-Time Signal Processing", §7.1–7.2: analog prototype, frequency
pre-warping, bilinear transform), and each second-order section is a linear recurrence, i.e. a
lower-triangular banded system solved by LAPACK's `dtbtrs` (no per-sample Python loop).

The forward–backward filter follows Gustafsson's edge handling as SciPy's `sosfiltfilt`
defaults do: odd extension of `3·(2·sections + 1)` samples (minus one per trailing zero
coefficient), and each pass starts from the sections' steady state scaled by its first sample.
The tests check the design and the filter against `scipy.signal` as the oracle.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack


def butterworth_sos(order: int, cutoff_hz: float, rate_hz: float) -> np.ndarray:
    """Digital Butterworth low-pass of `order` as second-order sections, shape (ceil(order/2), 6).

    Rows are [b0, b1, b2, 1, a1, a2]; every section has unit gain at DC, and the sections
    are ordered from the pole farthest from the unit circle to the nearest (the least
    resonant first, which keeps intermediate signals small).
    """
    if order < 1:
        raise ValueError(f"order must be ≥ 1, not {order}")
    if not 0.0 < cutoff_hz < rate_hz / 2.0:
        raise ValueError(f"cutoff {cutoff_hz} Hz must lie in (0, {rate_hz / 2.0}) Hz")
    # Pre-warped analog cutoff for the bilinear transform s = 2·fs·(z − 1)/(z + 1).
    fs2 = 2.0 * rate_hz
    warped = fs2 * math.tan(math.pi * cutoff_hz / rate_hz)
    k = np.arange(order)
    analog = warped * np.exp(1j * math.pi * (2 * k + order + 1) / (2 * order))
    digital = (fs2 + analog) / (fs2 - analog)
    upper = digital[digital.imag > 1e-12 * np.abs(digital)]
    sections = []
    for p in upper:
        a1, a2 = -2.0 * p.real, abs(p) ** 2
        g = (1.0 + a1 + a2) / 4.0  # zeros at z = −1 (double): b = g·[1, 2, 1]
        sections.append((abs(p), [g, 2.0 * g, g, 1.0, a1, a2]))
    if order % 2:
        p = float(digital[np.argmin(np.abs(digital.imag))].real)
        g = (1.0 - p) / 2.0  # one zero at z = −1
        sections.append((abs(p), [g, g, 0.0, 1.0, -p, 0.0]))
    sections.sort(key=lambda s: s[0])
    return np.array([row for _, row in sections], dtype=float)


def sos_poles(sos: np.ndarray) -> np.ndarray:
    """Poles of the cascade (complex), two per section (a first-order section gives one)."""
    poles = []
    for _, _, _, a0, a1, a2 in np.asarray(sos, dtype=float):
        if a2 == 0.0:
            poles.append(complex(-a1 / a0))
        else:
            poles.extend(np.roots([a0, a1, a2]).astype(complex))
    return np.array(poles, dtype=complex)


def _steady_state(sos: np.ndarray) -> np.ndarray:
    """Transposed-direct-form-II state of each section under a unit step at rest, shape (sections, 2).

    A section in steady state at input x has output G·x (G its DC gain), and its state follows
    from y = b0·x + z0 and z1 = b2·x − a2·y; a later section sees the product of the earlier gains.
    """
    zi = np.empty((sos.shape[0], 2))
    scale = 1.0
    for s, (b0, b1, b2, _, a1, a2) in enumerate(sos / sos[:, 3:4]):
        gain = (b0 + b1 + b2) / (1.0 + a1 + a2)
        zi[s] = scale * (gain - b0), scale * (b2 - a2 * gain)
        scale *= gain
    return zi


def _section(coef: np.ndarray, x: np.ndarray, state: np.ndarray) -> np.ndarray:
    """One section over x (N, m) from `state` (2, m), as the banded solve of its recurrence."""
    b0, b1, b2, _, a1, a2 = coef / coef[3]
    rhs = np.asfortranarray(b0 * x)
    rhs[1:] += b1 * x[:-1]
    rhs[2:] += b2 * x[:-2]
    rhs[0] += state[0]
    if rhs.shape[0] > 1:
        rhs[1] += state[1]
    n = x.shape[0]
    # Lower-triangular band in LAPACK's layout: row d holds the d-th sub-diagonal.
    band = np.empty((3, n))
    band[0], band[1], band[2] = 1.0, a1, a2
    y, info = lapack.dtbtrs(band, rhs, uplo="L", trans="N", diag="U", overwrite_b=1)
    if info != 0:  # pragma: no cover - a unit diagonal is never singular
        raise FloatingPointError(f"dtbtrs failed ({info})")
    return y


def _cascade(sos: np.ndarray, x: np.ndarray, zi: np.ndarray) -> np.ndarray:
    """The sections in turn, each starting from its steady state for the cascade's first input."""
    first = x[0]
    y = np.asfortranarray(x)
    for s in range(sos.shape[0]):
        y = _section(sos[s], y, zi[s][:, None] * first[None, :])
    return y


def sosfiltfilt(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Zero-phase forward–backward filtering of `x` along axis 0 (shape (N,) or (N, m)).

    Equal (to rounding) to `scipy.signal.sosfiltfilt(sos, x, axis=0)` with its defaults.
    """
    sos = np.asarray(sos, dtype=float)
    x = np.asarray(x, dtype=float)
    flat = x.ndim == 1
    x2 = x[:, None] if flat else x
    trailing_zeros = min(int(np.sum(sos[:, 2] == 0)), int(np.sum(sos[:, 5] == 0)))
    pad = 3 * (2 * sos.shape[0] + 1 - trailing_zeros)
    n = x2.shape[0]
    if n <= pad:
        raise ValueError(f"{n} samples are too few for this filter: it needs more than {pad}")
    if pad:
        head = 2.0 * x2[0] - x2[pad:0:-1]
        tail = 2.0 * x2[-1] - x2[-2 : -pad - 2 : -1]
        ext = np.concatenate([head, x2, tail])
    else:
        ext = x2
    zi = _steady_state(sos)
    forward = _cascade(sos, ext, zi)
    backward = _cascade(sos, forward[::-1], zi)[::-1]
    out = backward[pad : pad + n] if pad else backward
    out = np.ascontiguousarray(out)
    return out[:, 0] if flat else out
