"""Butterworth design and zero-phase second-order-section filtering, without `scipy.signal`.

Why not `scipy.signal.butter`/`sosfiltfilt`: importing `scipy.signal` costs 0.75 s (SciPy 1.15)
to 1.15 s (SciPy 1.17, which parses every docstring at import) on this workplace's machines, more
than the whole filtering and regression of a 60 s 7-joint log. `identify` and `predict` pay it
once per process. The filter itself is short: a Butterworth low-pass has closed-form poles
(Oppenheim & Schafer, "Discrete-Time Signal Processing", §7.1–7.2: analog prototype, frequency
pre-warping, bilinear transform), and each second-order section is a linear recurrence, run
here by blocks in state-space form: a matrix product per block and the state carried from block
to block (no per-sample Python loop, and no SciPy at all: `predict` imports none).

The forward–backward filter follows Gustafsson's edge handling as SciPy's `sosfiltfilt`
defaults do: odd extension of `3·(2·sections + 1)` samples (minus one per trailing zero
coefficient), and each pass starts from the sections' steady state scaled by its first sample.
The tests check the design and the filter against `scipy.signal` as the oracle.
"""

from __future__ import annotations

import math

import numpy as np
from dynid.pipeline.common.blas import single_threaded_blas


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
    """Transposed-direct-form-II state of each section under a unit step at rest.

    sos (..., sections, 6) → (..., sections, 2). A section in steady state at input x has
    output G·x (G its DC gain), and its state follows from y = b0·x + z0 and z1 = b2·x − a2·y;
    a later section sees the product of the earlier gains.
    """
    c = sos / sos[..., 3:4]
    b0, b1, b2, a1, a2 = c[..., 0], c[..., 1], c[..., 2], c[..., 4], c[..., 5]
    gain = (b0 + b1 + b2) / (1.0 + a1 + a2)
    before = np.cumprod(gain, axis=-1) / gain  # the gain of the sections ahead of each one
    return np.stack([before * (gain - b0), before * (b2 - a2 * gain)], axis=-1)


# Samples per block of the block state-space recursion (`_section`): the in-block product costs
# about _BLOCK multiplications per sample, the block-to-block loop N/_BLOCK Python steps.
_BLOCK = 128


def _block_operators(coef: np.ndarray, block: int) -> tuple[np.ndarray, ...]:
    """(T, O, K, P) of one section per column over `block` samples; coef (m, 6).

    Transposed direct form II: z[k+1] = A z[k] + B x[k], y[k] = C z[k] + D x[k], with
    A = [[−a1, 1], [−a2, 0]], B = [b1 − a1·b0, b2 − a2·b0], C = [1, 0], D = b0. Over a block
    starting in state z: y = T x + O z and the next state is P z + K x, where T (m, L, L) is the
    lower-triangular Toeplitz matrix of the impulse response (h[0] = D, h[k] = C A^(k−1) B),
    O (m, L, 2) has rows C A^k, K (m, 2, L) columns A^(L−1−k) B, and P (m, 2, 2) = A^L.
    """
    c = coef / coef[:, 3:4]
    b0, b1, b2, a1, a2 = c[:, 0], c[:, 1], c[:, 2], c[:, 4], c[:, 5]
    m = coef.shape[0]
    a = np.zeros((m, 2, 2))
    a[:, 0, 0], a[:, 0, 1], a[:, 1, 0] = -a1, 1.0, -a2
    b = np.stack([b1 - a1 * b0, b2 - a2 * b0], axis=-1)  # (m, 2)
    powers = np.empty((block + 1, m, 2, 2))
    powers[0] = np.eye(2)
    for k in range(block):  # once per filter design: `block` batched 2×2 products
        powers[k + 1] = a @ powers[k]
    observe = np.ascontiguousarray(powers[:block, :, 0, :].transpose(1, 0, 2))  # (m, L, 2)
    impulse = np.empty((m, block))
    impulse[:, 0] = b0
    impulse[:, 1:] = np.einsum("mkj,mj->mk", observe[:, :-1], b)
    lag = np.arange(block)[:, None] - np.arange(block)[None, :]
    toeplitz = np.where(lag >= 0, impulse[:, np.clip(lag, 0, None)], 0.0)
    carry = np.ascontiguousarray(np.einsum("kmij,mj->mik", powers[block - 1 :: -1], b))  # (m, 2, L)
    return toeplitz, observe, carry, powers[block]


def _section(coef: np.ndarray, x: np.ndarray, state: np.ndarray) -> np.ndarray:
    """Column j of x (N, m) through section coef[j] (m, 6) from state[j] (m, 2), by blocks.

    Inside a block the response is a matrix product; only the two state values per column are
    carried from block to block, so the Python loop runs N/_BLOCK times, never once per sample.
    """
    n, m = x.shape
    block = min(_BLOCK, n)
    toeplitz, observe, carry, step = _block_operators(coef, block)
    n_blocks = -(-n // block)
    padded = np.zeros((n_blocks * block, m))
    padded[:n] = x  # zeros after the end cannot change earlier outputs (the filter is causal)
    # Contiguous (m, L, blocks), so that each column's products go to BLAS as whole matrices.
    blocks = np.ascontiguousarray(padded.reshape(n_blocks, block, m).transpose(2, 1, 0))
    forced = carry @ blocks  # (m, 2, blocks)
    starts = np.empty((m, 2, n_blocks))
    z0, z1 = np.array(state[:, 0], dtype=float), np.array(state[:, 1], dtype=float)
    p00, p01, p10, p11 = step[:, 0, 0], step[:, 0, 1], step[:, 1, 0], step[:, 1, 1]
    for k in range(n_blocks):  # per block of samples
        starts[:, 0, k], starts[:, 1, k] = z0, z1
        z0, z1 = p00 * z0 + p01 * z1 + forced[:, 0, k], p10 * z0 + p11 * z1 + forced[:, 1, k]
    y = toeplitz @ blocks + observe @ starts  # (m, L, blocks)
    return y.transpose(2, 1, 0).reshape(n_blocks * block, m)[:n]


def _cascade(sos: np.ndarray, x: np.ndarray, zi: np.ndarray) -> np.ndarray:
    """The sections in turn (sos, zi per column: (m, sections, ·)), each starting from its
    steady state for the cascade's first input."""
    first = x[0]
    y = x
    for s in range(sos.shape[1]):
        y = _section(sos[:, s], y, zi[:, s] * first[:, None])
    return y


def sosfiltfilt(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Zero-phase forward–backward filtering of `x` along axis 0.

    sos : (sections, 6), one filter for every column, or (m, sections, 6), column j through
        filter j (all of one order: the same number of sections).
    x : (N,) or (N, m).

    Equal (to rounding) to `scipy.signal.sosfiltfilt(sos, x, axis=0)` with its defaults, column
    by column.
    """
    sos = np.asarray(sos, dtype=float)
    x = np.asarray(x, dtype=float)
    flat = x.ndim == 1
    x2 = x[:, None] if flat else x
    m = x2.shape[1]
    per_column = sos if sos.ndim == 3 else np.broadcast_to(sos, (m, *sos.shape))
    if per_column.shape[0] != m:
        raise ValueError(f"{per_column.shape[0]} filters for {m} columns")
    first = per_column[0]
    trailing_zeros = min(int(np.sum(first[:, 2] == 0)), int(np.sum(first[:, 5] == 0)))
    pad = 3 * (2 * first.shape[0] + 1 - trailing_zeros)
    n = x2.shape[0]
    if n <= pad:
        raise ValueError(f"{n} samples are too few for this filter: it needs more than {pad}")
    if pad:
        head = 2.0 * x2[0] - x2[pad:0:-1]
        tail = 2.0 * x2[-1] - x2[-2 : -pad - 2 : -1]
        ext = np.concatenate([head, x2, tail])
    else:
        ext = x2
    zi = _steady_state(per_column)
    # The products are (L × L)·(L × N/L) per column: BLAS threads only add synchronization,
    # which on a busy machine made the filter 4× slower.
    with single_threaded_blas():
        forward = _cascade(per_column, ext, zi)
        backward = _cascade(per_column, forward[::-1], zi)[::-1]
    out = np.ascontiguousarray(backward[pad : pad + n] if pad else backward)
    return out[:, 0] if flat else out
