"""Period averaging of a periodic excitation, before the low-pass and the differentiation.

A periodic excitation (``dynid trajectory --periods K``: a ramp, K whole periods of T, a ramp) repeats
the same motion K times. Averaging the K periods of q and τ sample by sample keeps the periodic
signal exactly and divides the variance of white measurement noise by K (Swevers, Ganseman, Tükel,
De Schutter & Van Brussel, "Optimal robot excitation and identification", IEEE T-RA 1997; Gautier's
practice of filtering averaged periods). The spread between the periods also estimates the noise of a
single sample, per joint, which is recorded.

How
---
1. The grid is made a whole number of samples per period: n_p = round(T·rate), rate' = n_p / T.
2. The K periods are the window of length K·T centred in the log (the trajectory's ramps are equal at
   both ends), or start `period_start_s` after the log's first sample when that is given.
3. q and τ (and logged q̇) are resampled onto that grid (`resample.resample_block`, continuous joints
   unwrapped first) and averaged over the K periods.
4. The averaged period is repeated 2m + 1 times (m periods on each side, enough for the filter to
   settle) and handed to the ordinary differentiation with the trim set to m·T: the low-pass of a
   periodic signal has no edges, and exactly the middle period comes out.

The whole log is held in memory (periodic excitations last minutes, not hours).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.common.values import ArrayValue
from dynid.pipeline.errors import SignalError
from dynid.pipeline.logs.log import Log, concat_logs
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.signal.resample import median_period_ns, resample_block


@dataclass(frozen=True, eq=False)
class PeriodAverage(ArrayValue):
    """The averaged period and how it was made.

    Attributes
    ----------
    log : Log
        The averaged period repeated 2·`copies_each_side` + 1 times, on the grid of `rate_hz`.
    rate_hz : float
        Grid rate, a whole number `samples_per_period` of samples per period.
    record : dict
        periods K, period_s, start_s (from the log's first sample), samples_per_period, rate_hz,
        copies_each_side, and the single-sample noise σ estimated from the spread between periods
        (``noise_std_position`` rad or m, ``noise_std_effort`` N·m or N; per joint).
    """

    log: Log
    rate_hz: float
    samples_per_period: int
    copies_each_side: int
    record: dict[str, Any]


def _noise_std(x: np.ndarray) -> list[float]:
    """Per-joint σ of one sample from K periods x (K, n_p, n): the unbiased spread about their mean."""
    k = x.shape[0]
    dev = x - x.mean(axis=0)
    return [float(v) for v in np.sqrt(np.sum(dev * dev, axis=(0, 1)) / (x.shape[1] * (k - 1)))]


def average_periods(
    chunks: Iterable[Log],
    *,
    periods: int,
    period_s: float,
    rate_hz: float | None = None,
    start_s: float | None = None,
    settle_samples: int = 0,
    resample: str = "cubic",
    continuous: Sequence[bool] | RobotModel | np.ndarray | None = None,
    path: str | Path | None = None,
) -> PeriodAverage:
    """Average the K periods of a log (see the module docstring).

    Parameters
    ----------
    chunks : time-ordered pieces of one log
    periods : K ≥ 2
    period_s : T, seconds
    rate_hz : grid rate before rounding to whole samples per period; None: the log's median rate
    start_s : the first period's start after the log's first sample; None: the K periods centred
    settle_samples : samples the filter needs to settle; sets how many copies surround the average
    resample : "cubic" or "linear"
    continuous : mask (n,) or RobotModel of the joints to unwrap first

    Raises
    ------
    SignalError
        The log is shorter than K·T (after `start_s`), or a period has fewer than 8 samples.
    """
    log = _joined(chunks, path)
    t = log.t_ns
    rate = rate_hz if rate_hz is not None else 1e9 / median_period_ns(t)
    n_p = round(period_s * rate)
    if n_p < 8:
        raise SignalError(
            f"a period of {period_s:g} s has only {n_p} samples at {rate:g} Hz",
            path=path,
            hint="Check --period",
        )
    rate_p = n_p / period_s
    start = _first_period_start(t, rate, rate_p, periods, period_s, start_s, path)
    n = len(log.joint_names)
    q = log.position
    mask = _continuous_mask(continuous, n)
    if mask.any():
        q = np.array(q, dtype=np.float64, copy=True)
        q[:, mask] = np.unwrap(q[:, mask], axis=0)
    t0 = int(t[0]) + round(start * 1e9)
    period_ns = 1e9 / rate_p
    grids = resample_block(t, [q, log.velocity, log.effort], t0, period_ns, 0, periods * n_p, resample)
    m = max(1, math.ceil(settle_samples / n_p))
    record: dict[str, Any] = {
        "periods": periods,
        "period_s": period_s,
        "start_s": start,
        "samples_per_period": n_p,
        "rate_hz": rate_p,
        "copies_each_side": m,
    }
    qa, va, ta = _averaged(grids, periods, n_p, n, m, record)
    assert qa is not None
    k = np.arange(qa.shape[0])
    out = Log(
        t_ns=t0 + np.rint(k * period_ns).astype(np.int64),
        joint_names=log.joint_names,
        position=qa,
        velocity=va,
        effort=ta,
        effort_kind=log.effort_kind,
        source=log.source,
        record=log.record,
    )
    return PeriodAverage(log=out, rate_hz=rate_p, samples_per_period=n_p, copies_each_side=m, record=record)


def _joined(chunks: Iterable[Log], path: str | Path | None) -> Log:
    """The pieces of the log as one, its time checked strictly increasing."""
    pieces = [p for p in chunks if p.n_samples]
    if not pieces:
        raise SignalError("the log has no samples", path=path)
    log = pieces[0] if len(pieces) == 1 else concat_logs(pieces)
    t = log.t_ns
    if t.shape[0] < 2 or np.any(np.diff(t) <= 0):
        raise SignalError(
            "time is not strictly increasing", path=path, hint="Ingest the log with dynid ingest"
        )
    return log


def _first_period_start(
    t: np.ndarray,
    rate: float,
    rate_p: float,
    periods: int,
    period_s: float,
    start_s: float | None,
    path: str | Path | None,
) -> float:
    """The first period's start (s after the log's first sample), refused if the K periods do not fit."""
    duration = (int(t[-1]) - int(t[0])) * 1e-9
    span = periods * period_s
    start = (duration - span) / 2.0 if start_s is None else start_s
    # On a sample of a uniformly sampled log, so the grid is the log's own (no interpolation, which
    # would also smooth the noise whose spread is recorded).
    start = round(start * rate) / rate
    # The last averaged sample lies one grid step before start + K·T.
    if start < -1e-9 or start + span - 1.0 / rate_p > duration + 1e-6:
        raise SignalError(
            f"the log lasts {duration:.6g} s: it does not hold {periods} periods of {period_s:g} s"
            + ("" if start_s is None else f" from {start_s:g} s"),
            path=path,
            hint="Give the period of the excitation (--period) and how many whole periods it has (--periods)",
        )
    return start


def _continuous_mask(continuous: Sequence[bool] | RobotModel | np.ndarray | None, n: int) -> np.ndarray:
    """The (n,) mask of the joints to unwrap."""
    if continuous is None:
        return np.zeros(n, dtype=bool)
    if isinstance(continuous, RobotModel):
        return np.array([bool(j.continuous) for j in continuous.joints])
    return np.asarray(continuous, dtype=bool)


def _averaged(
    grids: Sequence[np.ndarray | None], periods: int, n_p: int, n: int, m: int, record: dict[str, Any]
) -> list[np.ndarray | None]:
    """The K periods of each signal averaged and repeated 2m + 1 times; each one's noise σ into `record`."""
    averaged: list[np.ndarray | None] = []
    for name, g in zip(("position", "velocity", "effort"), grids, strict=True):
        if g is None:
            averaged.append(None)
            continue
        x = g.reshape(periods, n_p, n)
        record[f"noise_std_{name}"] = _noise_std(x)
        averaged.append(np.tile(x.mean(axis=0), (2 * m + 1, 1)))
    return averaged


def averaging_config(config: Any, average: PeriodAverage) -> Any:
    """The differentiation config that runs on the repeated average: its grid, trim m·T, one period."""
    trim = average.copies_each_side * average.samples_per_period / average.rate_hz
    return dataclasses.replace(config, rate_hz=average.rate_hz, trim_s=trim, periods=1, period_s=None)
