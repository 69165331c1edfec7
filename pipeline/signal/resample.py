"""Resampling a jittered log onto a uniform time grid, and finding the gaps it must not bridge.

Method
------
The grid is ``t_k = t_0 + k·T`` (k = 0, 1, …) from the first sample, with T = 1/rate. Each signal
is interpolated at the grid times with a **not-a-knot cubic spline** through the samples
(`scipy.interpolate.CubicSpline`; "linear" is the alternative). A cubic spline is exact on cubic
polynomials and its error on smooth motion is O(h⁴)·max|q⁗| (≈ 5/384·h⁴·max|q⁗|), far below
encoder resolution at robot rates; its dependence on a sample decays by ≈ 0.27 per knot, so a block
of a long log interpolated with a few dozen extra samples on each side gives the same values as
the whole log (what `pipeline/signal/differentiate.py` relies on for streaming). When the samples already
sit on the grid (a simulated or hardware-timed log), they are used as they are.

Holes longer than a threshold (default: max(20 ms, 3 periods)) are not interpolated across: they
raise `SignalError` listing where they are.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dynid.pipeline.errors import SignalError

RESAMPLE_METHODS = ("cubic", "linear")
SPLINE_MARGIN = 40
"""Extra raw samples taken on each side of a block so block-wise splines equal the whole-log one."""


def median_period_ns(t_ns: np.ndarray) -> float:
    """Median sampling interval (ns) of strictly increasing times."""
    if t_ns.shape[0] < 2:
        raise SignalError("fewer than 2 samples: no sampling rate")
    return float(np.median(np.diff(t_ns)))


def default_max_gap_s(period_s: float) -> float:
    """Longest interval bridged by interpolation by default: max(20 ms, 3 sampling periods)."""
    return max(0.02, 3.0 * period_s)


@dataclass(frozen=True)
class Gaps:
    """Intervals between consecutive samples, summarized.

    Attributes
    ----------
    max_interval_s : float
        Longest interval between two samples.
    n_long : int
        Intervals longer than 1.5 periods (bridged by interpolation when below the threshold).
    """

    max_interval_s: float
    n_long: int

    def merge(self, other: Gaps) -> Gaps:
        return Gaps(max(self.max_interval_s, other.max_interval_s), self.n_long + other.n_long)


def check_gaps(
    t_ns: np.ndarray,
    period_ns: float,
    max_gap_s: float,
    *,
    t_origin_ns: int,
    path: str | Path | None = None,
) -> Gaps:
    """Refuse intervals longer than `max_gap_s`; summarize the others.

    Raises
    ------
    SignalError
        Listing up to five gaps (start time relative to `t_origin_ns`, and length).
    """
    if t_ns.shape[0] < 2:
        return Gaps(0.0, 0)
    d = np.diff(t_ns)
    bad = np.flatnonzero(d > max_gap_s * 1e9)
    if bad.shape[0]:
        parts = [f"{(t_ns[i] - t_origin_ns) * 1e-9:.6g} s (+{d[i] * 1e-9:.3g} s)" for i in bad[:5]]
        more = f" and {bad.shape[0] - 5} more" if bad.shape[0] > 5 else ""
        raise SignalError(
            f"{bad.shape[0]} gap(s) longer than {max_gap_s:.3g} s in the samples, "
            f"at t = {', '.join(parts)}{more}",
            path=path,
            hint="Split the log at the gaps, or allow longer gaps with --max-gap SECONDS",
        )
    return Gaps(float(d.max()) * 1e-9, int((d > 1.5 * period_ns).sum()))


def grid_count(t_first_ns: int, t_last_ns: int, period_ns: float) -> int:
    """Number of grid points t_first + k·T that are ≤ t_last."""
    return int(np.floor((t_last_ns - t_first_ns) / period_ns * (1 + 1e-12))) + 1


def grid_times_ns(t0_ns: int, period_ns: float, k: np.ndarray) -> np.ndarray:
    """Integer-ns labels of grid points k (rounded; the values are computed at exact k·T)."""
    return t0_ns + np.rint(k * period_ns).astype(np.int64)


def resample_block(
    t_ns: np.ndarray,
    values: list[np.ndarray | None],
    t0_ns: int,
    period_ns: float,
    k_lo: int,
    k_hi: int,
    method: str = "cubic",
) -> list[np.ndarray | None]:
    """Values of signals at grid points k_lo ≤ k < k_hi.

    Parameters
    ----------
    t_ns : ndarray of int64, shape (N,)
        Sample times, strictly increasing, covering the grid range.
    values : list of ndarray (N, n) or None
    t0_ns, period_ns : grid origin and spacing
    k_lo, k_hi : grid index range
    method : "cubic" (not-a-knot spline) or "linear"

    Returns
    -------
    list of ndarray (k_hi - k_lo, n) or None, in the order of `values`.
    """
    k = np.arange(k_lo, k_hi)
    labels = grid_times_ns(t0_ns, period_ns, k)
    # Already on the grid (to the ns): no interpolation at all.
    i0 = int(np.searchsorted(t_ns, labels[0]))
    if i0 + k.shape[0] <= t_ns.shape[0] and np.array_equal(t_ns[i0 : i0 + k.shape[0]], labels):
        return [None if v is None else v[i0 : i0 + k.shape[0]] for v in values]
    x = (t_ns - t0_ns).astype(np.float64) * 1e-9
    xg = k * (period_ns * 1e-9)
    out: list[np.ndarray | None] = []
    if method == "cubic":
        from scipy.interpolate import CubicSpline

        for v in values:
            out.append(None if v is None else CubicSpline(x, v, axis=0, bc_type="not-a-knot")(xg))
        return out
    if method == "linear":
        for v in values:
            out.append(
                None if v is None else np.column_stack([np.interp(xg, x, v[:, j]) for j in range(v.shape[1])])
            )
        return out
    raise ValueError(f"unknown resampling method {method!r}")
