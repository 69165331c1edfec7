"""Vectorized, exact float64 → CSV text: C's ``%+.16e`` for a whole array at once.

Every value is written as ``±d.dddddddddddddddde±XX``: seventeen significant digits, correctly
rounded (ties to even), which identify every float64 (IEEE 754-2019 §5.12.2: H = 17 for
binary64), so a correctly rounding parser (pandas' C engine, `float()`) reads back the very same
bits. The text is exactly what C's ``printf("%+.16e")`` (and Python's ``"%+.16e" % x``) writes, so
it depends on the values alone: two runs write the same bytes on every machine, and a test can
compare against Python's formatter. Every value has the same width, so a block of rows is one
byte matrix, with no per-value Python call and no compaction.

How: for 1e-6 ≤ |x| < 1e17 (and zero) the decimal exponent e gives the scale 10^P, P = 16 − e ≤
22, which float64 holds exactly. The product x·10^P is computed exactly as hi + lo with Dekker's
error-free multiplication (T. J. Dekker, "A floating-point technique for extending the available
precision", Numer. Math. 18, 1971; Muller et al., "Handbook of Floating-Point Arithmetic", §4.4),
and M = round(hi + lo) is formed in int64: M is the 17-digit integer of x. Its digits come from a
table of 4-digit groups. Other values (smaller, larger, NaN, inf: rare in joint logs) are
formatted by Python, one by one.
"""

from __future__ import annotations

import numpy as np

_SPLIT = 134217729.0  # 2^27 + 1: Veltkamp's splitting constant for binary64
_POW10_F = np.array([10.0**k for k in range(23)], dtype=np.float64)  # exact up to 1e22
_FAST_MIN, _FAST_MAX = 1e-6, 1e17
_BLOCK = 16_384
"""Values per block: ~130 kB per float64 temporary."""
_WIDTH = 24
"""Bytes per value: sign, 17 digits, point, 'e', exponent sign, 2 exponent digits, separator."""
_LE64 = np.dtype("<u8")
"""A value's 24 bytes are built as three little-endian 64-bit words: byte k of a word is bits
8k..8k+7 on every machine, so shifts place the ASCII bytes (contiguous word arithmetic is cheaper
than writing the bytes as strided columns)."""
_GROUPS = np.frombuffer("".join(f"{k:04d}" for k in range(10_000)).encode("ascii"), dtype="<u4").astype(_LE64)
"""The four ASCII digits of 0..9999, packed in the low 32 bits (first digit in the low byte)."""
_TWO = np.frombuffer("".join(f"{k:02d}" for k in range(100)).encode("ascii"), dtype="<u2").astype(_LE64)
"""The two ASCII digits of 0..99, packed in the low 16 bits."""
_HEAD = np.uint64(ord("+") | ord("0") << 8 | ord(".") << 16)
"""Bytes 0–2 of a value for a + sign and a leading 0: '+', '0', '.'."""
_TAIL = np.uint64(ord("e") | ord("+") << 8 | ord(",") << 32)
"""Bytes 19–23 of a value for a + exponent sign, less its digits: 'e', '+', _, _, ','."""


def _split(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c = _SPLIT * a
    hi = c - (c - a)
    return hi, a - hi


_POW10_HI, _POW10_LO = _split(_POW10_F)


def _exact_product(a: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """p, e with p + e = a·10^P exactly (no FMA: numpy evaluates each operation on its own)."""
    p = a * _POW10_F[P]
    ah, al = _split(a)
    bh, bl = _POW10_HI[P], _POW10_LO[P]
    e = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    return p, e


def _mantissa(ax: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(round(ax·10^P) to the nearest integer, ties to even, exactly; ax·10^P < 10^16 exactly)."""
    p, e = _exact_product(ax, P)
    below = (p < 1e16) | ((p == 1e16) & (e < 0))
    r = np.rint(p)
    frac = (p - r) + e  # exact: both terms are far below 1 ulp of r
    M = r.astype(np.int64) + np.rint(frac).astype(np.int64)
    tie = np.abs(frac) == 0.5
    if tie.any():
        lo = r[tie].astype(np.int64) + np.floor(frac[tie]).astype(np.int64)
        M[tie] = lo + (lo & 1)
    return M, below


def _format_block(flat: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Write ``%+.16e`` of each value into the first 23 bytes of its row of `out`.

    Returns the mask of values done here (the others — tiny, huge, NaN, inf — are left to
    Python's formatter; zeros are done here).
    """
    ax = np.abs(flat)
    fast = (ax >= _FAST_MIN) & (ax < _FAST_MAX)
    ax_f = np.where(fast, ax, 1.0)
    E = np.floor(np.log10(ax_f)).astype(np.int64)
    edge = (E < -6) | (E > 16)  # log10 rounded across the fast range's ends: Python formats these
    fast &= ~edge
    E[edge] = 0
    ax_f[edge] = 1.0
    M, below = _mantissa(ax_f, 16 - E)
    # log10 may round across a power of ten, and rounding may carry to 10^17: renormalize.
    for _ in range(2):
        high = M >= 10**17
        if not (below.any() or high.any()):
            break
        adj = below.astype(np.int64) * -1 + high
        fix = (adj != 0) & fast
        if not fix.any():
            break
        E[fix] += adj[fix]
        ok = fix & (E >= -6) & (E <= 16)
        fast &= ~fix | ok
        M[ok], below[ok] = _mantissa(ax_f[ok], 16 - E[ok])
        below &= ok
    M[~fast] = 0
    E[~fast] = 0
    # M = d·10^16 + 16 more digits: one int64 division, then exact float64 arithmetic (< 2^53).
    q = M // 100_000_000
    r = (M - q * 100_000_000).astype(np.float64)
    q = q.astype(np.float64)
    d0 = np.floor(q / 1e8)
    q = q - d0 * 1e8
    digits = []  # the 16 digits after the point as two words of 8 ASCII bytes
    for part in (q, r):
        high = np.floor(part / 1e4)
        digits.append(_GROUPS[high.astype(np.intp)] | _GROUPS[(part - high * 1e4).astype(np.intp)] << 32)
    first, last = digits
    # '-' = '+' + 2, in the sign's byte (0) and the exponent sign's (byte 20, bit 8 of the tail).
    head = _HEAD + (np.signbit(flat).astype(_LE64) << 1) + (d0.astype(_LE64) << 8)
    tail = _TAIL + ((E < 0).astype(_LE64) << 9) + (_TWO[np.abs(E)] << 16)
    words = out.view(_LE64)  # (m, 3): bytes 0–7, 8–15, 16–23 of each value
    words[:, 0] = head | first << 24  # sign, d, '.', digits 1–5
    words[:, 1] = first >> 40 | last << 24  # digits 6–13
    words[:, 2] = last >> 40 | tail << 24  # digits 14–16, 'e', sign, exponent, ','
    return fast | (ax == 0)


def format_rows(values: np.ndarray) -> bytes | memoryview:
    """CSV text of a 2-D float array: values separated by ``,``, rows ended by ``\\n``.

    Parameters
    ----------
    values : ndarray, shape (N, C)

    Returns
    -------
    bytes-like (bytes or a memoryview of the text, for ``file.write``)
        ASCII, each value as ``"%+.16e"``; parsing it back gives bit-identical values.
    """
    x = np.ascontiguousarray(values, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    n_cols = x.shape[1]
    flat = x.ravel()
    n = flat.shape[0]
    if n == 0:
        return b""
    out = np.empty((n, _WIDTH), dtype=np.uint8)
    fast = np.empty(n, dtype=bool)
    # Blocks small enough for the temporaries to stay in cache (and be reused by the allocator).
    for start in range(0, n, _BLOCK):
        stop = min(n, start + _BLOCK)
        fast[start:stop] = _format_block(flat[start:stop], out[start:stop])
    out[n_cols - 1 :: n_cols, 23] = ord("\n")  # the other separators are the blocks' ','s
    slow = ~fast & (flat != 0)
    if not slow.any():
        return out.reshape(-1).data
    # Python's formatter for the rest; a 3-digit exponent or nan/inf changes the width.
    texts = [(f"{v:+.16e}").encode("ascii") for v in flat[slow]]
    if all(len(t) == _WIDTH - 1 for t in texts):
        out[slow, :23] = np.frombuffer(b"".join(texts), dtype=np.uint8).reshape(-1, _WIDTH - 1)
        return out.reshape(-1).data
    rows = out.reshape(-1, n_cols * _WIDTH)
    pieces = []
    slow_rows = slow.reshape(-1, n_cols).any(axis=1)
    for r in range(rows.shape[0]):
        if slow_rows[r]:
            cells = [f"{v:+.16e}" for v in x[r]]
            pieces.append((",".join(cells) + "\n").encode("ascii"))
        else:
            pieces.append(rows[r].tobytes())
    return b"".join(pieces)
