"""Differentiate: a `Log` → uniformly sampled states (q, q̇, q̈, τ) ready for the regressor.

Steps, in order
---------------
1. **Unwrap** continuous joints (`numpy.unwrap`), so a ±π wrap is not read as a jump.
2. **Refuse gaps** longer than `max_gap_s` (default max(20 ms, 3 periods)), listing them.
3. **Resample** onto the uniform grid t₀ + k/rate (`pipeline/signal/resample.py`: not-a-knot cubic spline,
   or linear; samples already on the grid are used as they are). Default rate: the median rate.
4. **Filter** zero-phase:

   - ``butterworth`` (default): a digital Butterworth low-pass of `order` (second-order
     sections, `pipeline/signal/iir.py`; the same filter as `scipy.signal.butter(order, cutoff,
     fs=rate, output="sos")`) applied forward and backward with `sosfiltfilt`'s edge handling.
     Zero phase, magnitude |H(f)|² = 1/(1 + (f/f_c)^(2·order)) (bilinear-warped).
     q̇ and q̈ are central differences of the filtered positions on the grid
     (`numpy.gradient` for q̇, the 3-point second difference for q̈).
   - ``savgol``: Savitzky–Golay fits of degree `savgol_polyorder` over `savgol_window` samples
     (`scipy.signal.savgol_filter(deriv=0, 1, 2, delta=1/rate)`); exact on polynomials of that
     degree. Default window: the shortest whose smoother attenuates the cutoff by 3 dB.

   τ gets the same filter (Gautier's *parallel filtering*: q̈ and τ see the same phase-free
   attenuation, so the regression is not biased by the filter). ``velocity="logged"`` filters the
   log's own velocities instead of differentiating positions, and q̈ is their central difference.
5. **Trim** the edge transients: `trim_s` at each end (default: Butterworth — the time for the
   slowest pole of the filter to decay to 1e-5, ln(1e-5)/ln|p|max samples, ≈ 0.48 s for order 4 at
   10 Hz; Savitzky–Golay — half a
   window).
6. **Decimate** by `decimate` (keep every K-th sample; the cutoff must lie below the new Nyquist
   frequency rate/(2K), and by default it is at most 0.8 of it, as Gautier recommends).

Defaults for real arms
----------------------
Excitation trajectories of industrial arms put their energy below ~2–3 Hz (Fourier fundamentals of
0.05–0.2 Hz, a few harmonics), while encoder quantization and torque-sensor noise are broadband.
Gautier's rule is a filter bandwidth well above the motion's (≥ 5× to keep q̈ undistorted in
amplitude and phase) and below the noise: the default cutoff is **10 Hz** (≥ 3× the highest harmonic
of a typical excitation), capped at 0.8 × rate / (2·decimate). Order 4: at 2 Hz the zero-phase
attenuation is (0.2)⁸ ≈ 3e-6.

Long logs: streaming
--------------------
`differentiate_stream` gives the same states as `differentiate` on the whole log (to ~1e-12
relative) with flat memory. Samples are buffered; each block of grid points is computed with a
margin of M grid points on both sides (M = samples for the filter's slowest pole to decay to 1e-16,
or half a Savitzky–Golay window, plus a few) and `resample.SPLINE_MARGIN` raw samples for the spline;
only the block's core is kept. Inside the core the zero-phase filter's dependence on the block's
artificial ends is below 1e-16, so the core equals the whole-log result up to rounding. The first
block starts at the log's first grid point, so the left edge is handled exactly as in the
whole-log call; the last block ends at the last one. The rate (when not given) is the median interval of the
first `RATE_SAMPLES` samples (the whole log when shorter, which is what `differentiate` uses); give
`rate_hz` to make it independent of the log's length.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.common.values import ArrayValue
from dynid.pipeline.errors import DynidError, SignalError
from dynid.pipeline.logs.log import Log, concat_logs, log_time_origin_ns
from dynid.pipeline.logs.records import LogRecord
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.signal.iir import butterworth_sos, sos_poles, sosfiltfilt
from dynid.pipeline.signal.resample import (
    RESAMPLE_METHODS,
    SPLINE_MARGIN,
    Gaps,
    check_gaps,
    default_max_gap_s,
    grid_count,
    grid_times_ns,
    median_period_ns,
    resample_block,
)

METHODS = ("butterworth", "savgol")
VELOCITY_SOURCES = ("differentiate", "logged")
DEFAULT_CUTOFF_HZ = 10.0
"""Default low-pass cutoff (see the module docstring)."""
TRIM_DECAY = 1e-5
"""Default trim: the slowest filter pole's envelope has decayed to this (edge errors then match
the interior's central-difference error on typical motion)."""
RATE_SAMPLES = 100_000
"""Streaming without a given rate: the median interval of the first this many samples."""
SPECTRUM_MIN_SAMPLES = 1024
"""Shortest log whose spectrum chooses the cutoffs; shorter ones get min(10 Hz, 0.8·Nyquist)."""
STREAM_DECAY = 1e-16
"""Streaming margin: the slowest filter pole's envelope has decayed to this."""


@dataclass(frozen=True, kw_only=True)
class DifferentiationConfig:
    """How states are made from a log.

    Attributes
    ----------
    rate_hz : float or None
        Grid rate; None: the median sampling rate of the log.
    cutoff_hz : float or None
        Low-pass cutoff, the same for every joint; None: Butterworth — one per joint from the
        spectrum of the positions (`dynid.pipeline.signal.cutoff`), Savitzky–Golay —
        min(10 Hz, 0.8·rate/(2·decimate)), which sets its default window.
    joint_cutoffs_hz : tuple of float or None
        Butterworth cutoff of each joint (what an automatic choice resolved to, recorded so a
        prediction replays the very same filters); overrides `cutoff_hz`.
    order : int
        Butterworth order (the forward-backward filter has twice this order).
    method : {"butterworth", "savgol"}
    savgol_window : int or None
        Odd window length (samples); None: derived from the cutoff.
    savgol_polyorder : int
        Degree of the local polynomial (≥ 2 for q̈).
    velocity : {"differentiate", "logged"}
        Where q̇ comes from.
    decimate : int
        Keep every K-th sample after filtering.
    trim_s : float or None
        Seconds dropped at each end; None: from the filter (see module docstring).
    max_gap_s : float or None
        Longest interval between samples bridged by interpolation; None: max(20 ms, 3 periods).
    resample : {"cubic", "linear"}
    unwrap : bool
        Unwrap continuous joints before filtering.
    periods : int
        K ≥ 2: average the K periods of a periodic excitation before filtering
        (`dynid.pipeline.signal.periods`); 1: no averaging.
    period_s : float or None
        The excitation's period T (s); required when `periods` > 1.
    period_start_s : float or None
        Start of the first averaged period after the log's first sample; None: the K periods
        centred in the log (the equal ramps of ``dynid trajectory``).
    """

    rate_hz: float | None = None
    cutoff_hz: float | None = None
    joint_cutoffs_hz: tuple[float, ...] | None = None
    order: int = 4
    method: str = "butterworth"
    savgol_window: int | None = None
    savgol_polyorder: int = 3
    velocity: str = "differentiate"
    decimate: int = 1
    trim_s: float | None = None
    max_gap_s: float | None = None
    resample: str = "cubic"
    unwrap: bool = True
    periods: int = 1
    period_s: float | None = None
    period_start_s: float | None = None

    def __post_init__(self) -> None:
        def positive(name: str) -> None:
            value = getattr(self, name)
            if value is not None and not (
                isinstance(value, int | float) and math.isfinite(value) and value > 0
            ):
                raise ValueError(f"{name} must be a positive number, not {value!r}")

        for name in ("rate_hz", "cutoff_hz", "max_gap_s", "period_s"):
            positive(name)
        # `from_dict` passes parsed values as they came: checked here as any object.
        periods: object = self.periods
        order: object = self.order
        decimate: object = self.decimate
        polyorder: object = self.savgol_polyorder
        window: object = self.savgol_window
        if not isinstance(periods, int) or isinstance(periods, bool) or periods < 1:
            raise ValueError(f"periods must be a positive integer, not {self.periods!r}")
        if self.periods > 1 and self.period_s is None:
            raise ValueError(
                f"averaging {self.periods} periods needs the period (period_s, --period SECONDS)"
            )
        if self.period_start_s is not None and not (
            math.isfinite(self.period_start_s) and self.period_start_s >= 0
        ):
            raise ValueError(f"period_start_s must be ≥ 0, not {self.period_start_s!r}")
        if self.joint_cutoffs_hz is not None:
            cuts: tuple[object, ...] = tuple(self.joint_cutoffs_hz)
            if not cuts or not all(isinstance(c, int | float) and math.isfinite(c) and c > 0 for c in cuts):
                raise ValueError(f"joint_cutoffs_hz must be positive numbers, not {self.joint_cutoffs_hz!r}")
            # Every one is a number now (the filter only tells the type checker so).
            object.__setattr__(
                self, "joint_cutoffs_hz", tuple(float(c) for c in cuts if isinstance(c, int | float))
            )
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, not {self.method!r}")
        if self.velocity not in VELOCITY_SOURCES:
            raise ValueError(f"velocity must be one of {', '.join(VELOCITY_SOURCES)}, not {self.velocity!r}")
        if self.resample not in RESAMPLE_METHODS:
            raise ValueError(f"resample must be one of {', '.join(RESAMPLE_METHODS)}, not {self.resample!r}")
        if not isinstance(order, int) or not 1 <= order <= 12:
            raise ValueError(f"order must be an integer from 1 to 12, not {self.order!r}")
        if not isinstance(decimate, int) or decimate < 1:
            raise ValueError(f"decimate must be a positive integer, not {self.decimate!r}")
        if not isinstance(polyorder, int) or polyorder < 2:
            raise ValueError(
                f"savgol_polyorder must be an integer ≥ 2 (q̈ needs it), not {self.savgol_polyorder!r}"
            )
        if window is not None and (
            not isinstance(window, int) or window % 2 == 0 or window <= self.savgol_polyorder
        ):
            raise ValueError(
                "savgol_window must be an odd integer larger than savgol_polyorder, "
                f"not {self.savgol_window!r}"
            )
        if self.trim_s is not None and not (math.isfinite(self.trim_s) and self.trim_s >= 0):
            raise ValueError(f"trim_s must be ≥ 0, not {self.trim_s!r}")
        if not isinstance(self.unwrap, bool):
            raise ValueError(f"unwrap must be true or false, not {self.unwrap!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of every field (for model.json and sidecars)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(
        cls, data: Mapping[str, object], *, source: str | Path | None = None
    ) -> DifferentiationConfig:
        """Build from a dict (`-` may replace `_` in keys); raises DynidError naming `source`."""
        fields = {f.name for f in dataclasses.fields(cls)}
        # Parsed values as they came: `__post_init__` checks each one.
        norm: dict[str, Any] = {str(k).replace("-", "_"): v for k, v in data.items()}
        unknown = sorted(set(norm) - fields)
        if unknown:
            raise DynidError(
                f"unknown differentiation setting(s) {', '.join(unknown)}",
                path=source,
                hint=f"Known settings: {', '.join(sorted(fields))}",
            )
        try:
            return cls(**norm)
        except (TypeError, ValueError) as exc:
            raise DynidError(f"invalid differentiation setting: {exc}", path=source) from None


# --------------------------------------------------------------------------- the resolved plan


def _settle_samples(sos: np.ndarray, decay: float) -> int:
    poles = sos_poles(sos)
    r = float(np.max(np.abs(poles))) if poles.size else 0.0
    if r <= 0.0:
        return 1
    return math.ceil(math.log(decay) / math.log(r))


def savgol_window_for(cutoff_hz: float, rate_hz: float, polyorder: int) -> int:
    """Shortest odd Savitzky–Golay window whose smoother's gain at `cutoff_hz` is ≤ 1/√2 (−3 dB)."""
    from scipy.signal import savgol_coeffs

    w = 2 * math.pi * cutoff_hz / rate_hz

    def gain(half: int) -> float:
        c = savgol_coeffs(2 * half + 1, polyorder)
        k = np.arange(-half, half + 1)
        return float(abs(np.sum(c * np.exp(-1j * w * k))))

    lo = polyorder // 2 + 1
    if gain(lo) <= 2**-0.5:
        return 2 * lo + 1
    hi = lo
    while gain(hi) > 2**-0.5:
        hi *= 2
        if hi > 1_000_000:
            raise SignalError(f"no Savitzky–Golay window reaches a {cutoff_hz:g} Hz cutoff at {rate_hz:g} Hz")
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if gain(mid) > 2**-0.5:
            lo = mid
        else:
            hi = mid
    return 2 * hi + 1


STEP_SMEAR_ERROR = 0.01
"""Error of a filtered step, relative to its height, beyond `FilterPlan.step_smear_s`
(zero-phase Butterworth of order 4: about 1.2–1.6/f_c)."""


def step_smear_samples(sos: np.ndarray, span: int, error: float) -> int:
    """Samples from a unit step beyond which its zero-phase filtered version stays within `error`
    × its height (`span` samples each side: at least the filter's settling, e.g. its trim)."""
    span = max(int(span), 8)
    step = np.concatenate([-np.ones(span), np.ones(span)])
    far = np.abs(sosfiltfilt(sos, step) - step) > 2.0 * error  # the step is 2 high
    if not far.any():
        return 0
    return int(max(span - np.argmax(far), np.flatnonzero(far)[-1] - span + 1))


@dataclass(frozen=True, eq=False)
class FilterPlan(ArrayValue):
    """Everything `differentiate` resolved from the config and the log's rate.

    Attributes
    ----------
    rate_hz, period_ns : grid rate and spacing
    cutoff_hz : float
        The cutoff (the lowest joint's when they differ).
    sos : ndarray (sections, 6) or None (Savitzky–Golay)
    joint_cutoffs_hz : tuple of float or None
        Per-joint cutoffs when the joints have their own filters.
    joint_sos : tuple of ndarray or None
        One Butterworth (sections, 6) per joint, with `joint_cutoffs_hz`.
    cutoff_choice : CutoffChoice or None
        The spectrum and rule behind automatic cutoffs.
    window : int (Savitzky–Golay) or 0
    trim_n : int
        Grid samples dropped at each end.
    margin_n : int
        Streaming margin in grid samples (≥ trim_n).
    min_samples : int
        Shortest grid the filter accepts.
    """

    config: DifferentiationConfig
    rate_hz: float
    period_ns: float
    cutoff_hz: float
    sos: np.ndarray | None
    window: int
    trim_n: int
    margin_n: int
    min_samples: int
    max_gap_s: float
    joint_cutoffs_hz: tuple[float, ...] | None = None
    joint_sos: tuple[np.ndarray, ...] | None = None
    cutoff_choice: Any = None

    @property
    def dt(self) -> float:
        return self.period_ns * 1e-9

    def step_smear_s(self, n_joints: int, error: float = STEP_SMEAR_ERROR) -> np.ndarray:
        """Per joint, how long (s) the zero-phase filter smears a step: beyond this time from the
        step its filtered value is within `error` × its height (a Coulomb torque's sign change as
        the filtered τ shows it); half the window for Savitzky–Golay."""
        if self.joint_sos is not None:
            sections = self.joint_sos
        elif self.sos is not None:
            sections = (self.sos,) * n_joints
        else:
            return np.full(n_joints, 0.5 * self.window * self.dt)
        return np.array([step_smear_samples(s, self.trim_n, error) * self.dt for s in sections])

    def describe(self) -> dict[str, Any]:
        c = self.config
        d: dict[str, Any] = {
            "rate_hz": self.rate_hz,
            "method": c.method,
            "cutoff_hz": self.cutoff_hz,
            "resample": c.resample,
            "velocity": c.velocity,
            "decimate": c.decimate,
            "output_rate_hz": self.rate_hz / c.decimate,
            "trim_samples": self.trim_n,
            "trim_s": self.trim_n * self.dt,
            "max_gap_s": self.max_gap_s,
            "config": c.to_dict(),
        }
        if self.joint_cutoffs_hz is not None:
            d["joint_cutoffs_hz"] = list(self.joint_cutoffs_hz)
            d["cutoff_source"] = (
                "spectrum of q per joint" if self.cutoff_choice is not None else "given per joint"
            )
        else:
            d["cutoff_source"] = "given" if c.cutoff_hz is not None else "default"
        if self.cutoff_choice is not None:
            d["cutoff_choice"] = self.cutoff_choice.to_dict()
        if c.method == "butterworth":
            d["order"] = c.order
            cut = (
                f"{self.cutoff_hz:g} Hz"
                if self.joint_cutoffs_hz is None
                else "per joint " + "/".join(f"{f:.3g}" for f in self.joint_cutoffs_hz) + " Hz"
            )
            d["filter"] = f"Butterworth order {c.order}, {cut}, zero-phase (sosfiltfilt)"
            d["derivatives"] = "central differences of the filtered positions"
        else:
            d["order"] = c.savgol_polyorder
            d["savgol_window"] = self.window
            d["savgol_polyorder"] = c.savgol_polyorder
            d["filter"] = f"Savitzky–Golay degree {c.savgol_polyorder}, window {self.window}"
            d["derivatives"] = "Savitzky–Golay derivative fits"
        return d


def auto_cutoff(config: DifferentiationConfig) -> bool:
    """Whether the cutoffs are chosen per joint from the data (Butterworth without a given cutoff)."""
    return config.method == "butterworth" and config.cutoff_hz is None and config.joint_cutoffs_hz is None


def make_plan(
    config: DifferentiationConfig,
    period_ns: float,
    *,
    path: str | Path | None = None,
    positions: np.ndarray | None = None,
) -> FilterPlan:
    """Resolve defaults (rate, cutoff, window, trim) and check them against the rate.

    positions : (N, n) samples of the log, for the automatic per-joint cutoffs (`auto_cutoff`);
    without them an automatic cutoff falls back to min(10 Hz, 0.8·Nyquist).
    """
    rate = _grid_rate(config, period_ns)
    period_ns = 1e9 / rate
    joint_cuts, choice = _spectrum_cutoffs(config, rate, positions)
    cutoff = _resolve_cutoff(config, rate, joint_cuts, positions=positions, path=path)
    if config.method == "butterworth":
        shape = _butterworth_shape(config, rate, cutoff, joint_cuts)
    else:
        shape = _savgol_shape(config, rate, cutoff)
    trim = _trim_samples(config, rate, shape)
    margin = max(shape.margin_n, trim) + 2
    max_gap = config.max_gap_s if config.max_gap_s is not None else default_max_gap_s(period_ns * 1e-9)
    return FilterPlan(
        config=config,
        rate_hz=rate,
        period_ns=period_ns,
        cutoff_hz=cutoff,
        sos=shape.sos,
        window=shape.window,
        trim_n=trim,
        margin_n=margin,
        min_samples=2 * trim + max(shape.min_core, 5),
        max_gap_s=max_gap,
        joint_cutoffs_hz=joint_cuts,
        joint_sos=shape.joint_sos,
        cutoff_choice=choice,
    )


def _grid_rate(config: DifferentiationConfig, period_ns: float) -> float:
    """The grid rate: the configured one, else the one of the estimated sampling period."""
    return config.rate_hz if config.rate_hz is not None else 1e9 / period_ns


def _nyquist_after_decimation(config: DifferentiationConfig, rate: float) -> float:
    return rate / 2.0 / config.decimate


def _spectrum_cutoffs(
    config: DifferentiationConfig, rate: float, positions: np.ndarray | None
) -> tuple[tuple[float, ...] | None, Any]:
    """Per-joint cutoffs and the choice behind them: from the spectrum when automatic and the
    positions are long enough, else the configured ones (and no choice)."""
    if not (auto_cutoff(config) and positions is not None and positions.shape[0] >= SPECTRUM_MIN_SAMPLES):
        return config.joint_cutoffs_hz, None
    from dynid.pipeline.signal.cutoff import MAX_FRACTION, choose_cutoffs

    new_nyq = _nyquist_after_decimation(config, rate)
    choice = choose_cutoffs(
        positions,
        rate,
        max_hz=min(MAX_FRACTION * rate, 0.8 * new_nyq),
        fallback_hz=min(DEFAULT_CUTOFF_HZ, 0.8 * new_nyq),
    )
    return tuple(float(c) for c in choice.cutoff_hz), choice


def _resolve_cutoff(
    config: DifferentiationConfig,
    rate: float,
    joint_cuts: tuple[float, ...] | None,
    *,
    positions: np.ndarray | None,
    path: str | Path | None,
) -> float:
    """The cutoff that sets the filter's length (the lowest joint's when per joint), checked."""
    new_nyq = _nyquist_after_decimation(config, rate)
    if joint_cuts is not None and config.method != "butterworth":
        raise SignalError("per-joint cutoffs need the Butterworth filter", path=path, hint="Give --cutoff HZ")
    cutoff = config.cutoff_hz if config.cutoff_hz is not None else min(DEFAULT_CUTOFF_HZ, 0.8 * new_nyq)
    if joint_cuts is not None:
        _check_joint_cutoffs(joint_cuts, new_nyq, positions=positions, path=path)
        cutoff = min(joint_cuts)
    _check_cutoff(config, rate, cutoff, path=path)
    return cutoff


def _check_joint_cutoffs(
    joint_cuts: tuple[float, ...],
    new_nyq: float,
    *,
    positions: np.ndarray | None,
    path: str | Path | None,
) -> None:
    if positions is not None and len(joint_cuts) != positions.shape[1]:
        raise SignalError(f"{len(joint_cuts)} per-joint cutoffs for {positions.shape[1]} joints", path=path)
    worst = max(joint_cuts)
    if worst >= new_nyq:
        raise SignalError(
            f"per-joint cutoff {worst:g} Hz is not below the Nyquist frequency {new_nyq:g} Hz",
            path=path,
            hint="Lower the cutoffs or raise --rate",
        )


def _check_cutoff(
    config: DifferentiationConfig, rate: float, cutoff: float, *, path: str | Path | None
) -> None:
    """The cutoff lies below the grid's Nyquist frequency, and below the decimated one."""
    nyq = rate / 2.0
    new_nyq = _nyquist_after_decimation(config, rate)
    if cutoff >= nyq:
        raise SignalError(
            f"cutoff {cutoff:g} Hz is not below the Nyquist frequency {nyq:g} Hz of the {rate:g} Hz grid",
            path=path,
            hint="Lower --cutoff or raise --rate",
        )
    if cutoff >= new_nyq:
        raise SignalError(
            f"cutoff {cutoff:g} Hz is not below {new_nyq:g} Hz, the Nyquist frequency after --decimate "
            f"{config.decimate}: decimating would alias",
            path=path,
            hint=f"Lower --cutoff below {0.8 * new_nyq:g} Hz or decimate less",
        )


@dataclass(frozen=True)
class _FilterShape:
    """The filter's coefficients and the lengths they imply, before the configured trim."""

    sos: np.ndarray | None
    joint_sos: tuple[np.ndarray, ...] | None
    window: int
    auto_trim_n: int
    margin_n: int
    min_core: int


def _butterworth_shape(
    config: DifferentiationConfig, rate: float, cutoff: float, joint_cuts: tuple[float, ...] | None
) -> _FilterShape:
    # With per-joint filters the lowest cutoff has the slowest poles: it sets trim and margin.
    sos = butterworth_sos(config.order, cutoff, rate)
    joint_sos = None
    if joint_cuts is not None:
        joint_sos = tuple(butterworth_sos(config.order, c, rate) for c in joint_cuts)
    padlen = 3 * (2 * sos.shape[0] + 1)
    return _FilterShape(
        sos=sos,
        joint_sos=joint_sos,
        window=0,
        auto_trim_n=_settle_samples(sos, TRIM_DECAY),
        margin_n=_settle_samples(sos, STREAM_DECAY) + 8,
        min_core=padlen + 1,
    )


def _savgol_shape(config: DifferentiationConfig, rate: float, cutoff: float) -> _FilterShape:
    window = config.savgol_window or savgol_window_for(cutoff, rate, config.savgol_polyorder)
    return _FilterShape(
        sos=None,
        joint_sos=None,
        window=window,
        auto_trim_n=window // 2,
        margin_n=window // 2 + 8,
        min_core=window,
    )


def _trim_samples(config: DifferentiationConfig, rate: float, shape: _FilterShape) -> int:
    """Grid samples dropped at each end: the configured seconds, else the filter's own settling."""
    return shape.auto_trim_n if config.trim_s is None else round(config.trim_s * rate)


# --------------------------------------------------------------------------- block computation


def _filter_block(plan: FilterPlan, q: np.ndarray, qd: np.ndarray | None, tau: np.ndarray | None) -> tuple:
    """Filter and differentiate one block of grid samples (rows = time)."""
    dt = plan.dt
    c = plan.config
    if c.method == "butterworth":
        joint_sos, sos = plan.joint_sos, plan.sos
        if joint_sos is not None:

            def filt(x: np.ndarray) -> np.ndarray:
                # Column j through joint j's filter (the torque of joint j too: its equation's own).
                return np.column_stack([sosfiltfilt(s, x[:, j]) for j, s in enumerate(joint_sos)])
        else:
            assert sos is not None  # a Butterworth plan always has its sections (`_butterworth_shape`)

            def filt(x: np.ndarray) -> np.ndarray:
                return sosfiltfilt(sos, x)

        qf = filt(q)
        if c.velocity == "logged":
            assert qd is not None
            v = filt(qd)
            a = np.gradient(v, dt, axis=0)
        else:
            v = np.gradient(qf, dt, axis=0)
            a = np.empty_like(qf)
            a[1:-1] = (qf[2:] - 2.0 * qf[1:-1] + qf[:-2]) / (dt * dt)
            # The two end rows (always inside the trimmed part for a default trim) use the
            # gradient of q̇, a second-order one-sided formula.
            edge = np.gradient(v, dt, axis=0)
            a[0], a[-1] = edge[0], edge[-1]
        tf = None if tau is None else filt(tau)
    else:
        from scipy.signal import savgol_filter

        w, p = plan.window, c.savgol_polyorder
        qf = savgol_filter(q, w, p, deriv=0, delta=dt, axis=0, mode="interp")
        if c.velocity == "logged":
            assert qd is not None
            v = savgol_filter(qd, w, p, deriv=0, delta=dt, axis=0, mode="interp")
            a = savgol_filter(qd, w, p, deriv=1, delta=dt, axis=0, mode="interp")
        else:
            v = savgol_filter(q, w, p, deriv=1, delta=dt, axis=0, mode="interp")
            a = savgol_filter(q, w, p, deriv=2, delta=dt, axis=0, mode="interp")
        tf = None if tau is None else savgol_filter(tau, w, p, deriv=0, delta=dt, axis=0, mode="interp")
    return qf, v, a, tf


def _continuous_mask(continuous: Sequence[bool] | RobotModel | None, n: int) -> np.ndarray:
    if continuous is None:
        return np.zeros(n, dtype=bool)
    if hasattr(continuous, "joints"):
        mask = np.array([bool(j.continuous) for j in continuous.joints])
    else:
        mask = np.asarray(continuous, dtype=bool)
    if mask.shape != (n,):
        raise ValueError(f"continuous mask has shape {mask.shape}, expected ({n},)")
    return mask


class _Unwrapper:
    """`numpy.unwrap` of continuous joints, carried across pieces.

    Same arithmetic as `numpy.unwrap` (period 2π): the corrections' running sum is continued from
    the previous piece, so the pieces give bit-identical results to unwrapping the whole log.
    """

    def __init__(self, mask: np.ndarray) -> None:
        self.mask = mask
        self.last_raw: np.ndarray | None = None
        self.correction: np.ndarray | None = None

    def __call__(self, q: np.ndarray) -> np.ndarray:
        if not self.mask.any() or q.shape[0] == 0:
            return q
        q = np.array(q, dtype=np.float64, copy=True)
        p = q[:, self.mask]
        if self.last_raw is None:
            self.last_raw = p[:1].copy()
            self.correction = np.zeros((1, p.shape[1]))
        assert self.correction is not None
        dd = np.diff(np.vstack([self.last_raw, p]), axis=0)
        ddmod = np.mod(dd + np.pi, 2 * np.pi) - np.pi
        np.copyto(ddmod, np.pi, where=(ddmod == -np.pi) & (dd > 0))
        ph = ddmod - dd
        np.copyto(ph, 0, where=np.abs(dd) < np.pi)
        cum = np.cumsum(np.vstack([self.correction, ph]), axis=0)[1:]
        self.last_raw = p[-1:].copy()
        self.correction = cum[-1:].copy()
        q[:, self.mask] = p + cum
        return q


# --------------------------------------------------------------------------- the stream engine


@dataclass(frozen=True, eq=False)
class _Block:
    """Grid samples k_lo… of one block, resampled; of them only the core (core_lo…core_hi) is kept."""

    k_lo: int
    core_lo: int
    core_hi: int
    total: int | None
    """The grid's length, given for the last block only (its right trim)."""
    q: np.ndarray
    qd: np.ndarray | None
    tau: np.ndarray | None


class _SampleBuffer:
    """The raw samples still needed: read pieces go in, blocks of grid samples come out.

    A block's core ends where its right margin (M grid points) and the spline's SPLINE_MARGIN
    samples still lie inside what was read; after a block only the samples the next one can need
    (its left margin) are kept.
    """

    def __init__(
        self, plan: FilterPlan, t0: int, unwrap: _Unwrapper, *, n: int, has_effort: bool, block_min: int
    ) -> None:
        self.plan = plan
        self.t0 = t0
        self.unwrap = unwrap
        self.has_effort = has_effort
        self.block_min = block_min
        self.t = np.zeros(0, dtype=np.int64)
        self.q = np.zeros((0, n))
        self.qd = np.zeros((0, n)) if plan.config.velocity == "logged" else None
        self.tau = np.zeros((0, n)) if has_effort else None
        # Grid points before this one were handed out in a block's core.
        self.k_done = 0
        self.last_t: int | None = None

    def push(self, piece: Log) -> None:
        """Append a checked piece (its continuous joints unwrapped)."""
        self.last_t = int(piece.t_ns[-1])
        self.t = np.concatenate([self.t, piece.t_ns])
        self.q = np.concatenate([self.q, self.unwrap(piece.position)])
        if self.qd is not None:
            assert piece.velocity is not None
            self.qd = np.concatenate([self.qd, piece.velocity])
        if self.tau is not None:
            assert piece.effort is not None
            self.tau = np.concatenate([self.tau, piece.effort])

    def grid_total(self) -> int:
        """Grid points up to the last sample read."""
        assert self.last_t is not None
        return grid_count(self.t0, self.last_t, self.plan.period_ns)

    def take_block(self) -> _Block | None:
        """The next block when enough samples are read for one of at least `block_min` core points."""
        M = self.plan.margin_n
        # Grid points whose block, margins included, lies inside the samples read so far,
        # with SPLINE_MARGIN samples beyond for the spline.
        k_end = self.grid_total() - M - SPLINE_MARGIN - 1
        if k_end - self.k_done < max(self.block_min, 2 * M):
            return None
        block = self._resample(max(0, self.k_done - M), k_end + M, k_end, None)
        self.k_done = k_end
        self._drop_used()
        return block

    def flush(self, total: int) -> _Block:
        """The last block: the rest of the grid, up to its `total` points."""
        return self._resample(max(0, self.k_done - self.plan.margin_n), total, total, total)

    def _resample(self, k_lo: int, k_hi: int, core_hi: int, total: int | None) -> _Block:
        plan, S = self.plan, SPLINE_MARGIN
        t_lo = grid_times_ns(self.t0, plan.period_ns, np.array([k_lo]))[0]
        t_hi = grid_times_ns(self.t0, plan.period_ns, np.array([k_hi - 1]))[0]
        i_lo = max(int(np.searchsorted(self.t, t_lo, side="right")) - 1 - S, 0)
        i_hi = min(int(np.searchsorted(self.t, t_hi, side="left")) + 1 + S, self.t.shape[0])
        sl = slice(i_lo, i_hi)
        qg, vg, taug = resample_block(
            self.t[sl],
            [
                self.q[sl],
                None if self.qd is None else self.qd[sl],
                None if self.tau is None else self.tau[sl],
            ],
            self.t0,
            plan.period_ns,
            k_lo,
            k_hi,
            plan.config.resample,
        )
        assert qg is not None
        return _Block(k_lo=k_lo, core_lo=self.k_done, core_hi=core_hi, total=total, q=qg, qd=vg, tau=taug)

    def _drop_used(self) -> None:
        """Keep only the samples the next block can need."""
        t_keep = grid_times_ns(
            self.t0, self.plan.period_ns, np.array([max(0, self.k_done - self.plan.margin_n)])
        )[0]
        i_keep = max(int(np.searchsorted(self.t, t_keep, side="right")) - 1 - SPLINE_MARGIN, 0)
        self.t = self.t[i_keep:]
        self.q = self.q[i_keep:]
        if self.qd is not None:
            self.qd = self.qd[i_keep:]
        if self.tau is not None:
            self.tau = self.tau[i_keep:]


def _block_states(plan: FilterPlan, block: _Block, t0: int, first: Log, record: LogRecord) -> Log | None:
    """The states of a block's core, trimmed at the grid's ends and decimated (None when none is left)."""
    qf, v, a, tf = _filter_block(plan, block.q, block.qd, block.tau)
    k = np.arange(block.core_lo, block.core_hi)
    sel = k >= plan.trim_n
    if block.total is not None:
        sel &= k < block.total - plan.trim_n
    sel &= (k - plan.trim_n) % plan.config.decimate == 0
    rows = (k - block.k_lo)[sel]
    if rows.shape[0] == 0:
        return None
    return Log(
        t_ns=grid_times_ns(t0, plan.period_ns, k[sel]),
        joint_names=first.joint_names,
        position=np.ascontiguousarray(qf[rows]),
        velocity=np.ascontiguousarray(v[rows]),
        acceleration=np.ascontiguousarray(a[rows]),
        effort=None if tf is None else np.ascontiguousarray(tf[rows]),
        effort_kind=first.effort_kind,
        source=first.source,
        record=record,
    )


@dataclass
class _Counts:
    """What the stream saw and gave, for the record."""

    n_input: int = 0
    n_output: int = 0
    gaps: Gaps = dataclasses.field(default_factory=lambda: Gaps(0.0, 0))


class DifferentiationStream:
    """Iterator of state pieces from an iterable of time-ordered `Log` pieces.

    `document` (the record written to the sidecar) is complete once the iterator is exhausted.
    See the module docstring for the block design.
    """

    def __init__(
        self,
        chunks: Iterable[Log],
        config: DifferentiationConfig,
        *,
        continuous: Sequence[bool] | RobotModel | None = None,
        path: str | Path | None = None,
        block_min: int = 8192,
    ) -> None:
        self._chunks = iter(chunks)
        self.config = config
        self._continuous = continuous
        self.path = path
        self.block_min = block_min
        self.document: dict[str, Any] = {}
        """The record of how the states were made, in its sidecar form (``differentiate``),
        complete once the stream is exhausted; `signal.records.DifferentiationRecord` types it."""
        self.plan: FilterPlan | None = None
        self._iter = self._run()

    def __iter__(self) -> Iterator[Log]:
        return self._iter

    def __next__(self) -> Log:
        return next(self._iter)

    def _check_piece(self, log: Log) -> None:
        if self.config.velocity == "logged" and log.velocity is None:
            raise SignalError(
                "the log has no velocities",
                path=self.path,
                hint="Differentiate positions instead (--velocity differentiate)",
            )
        if log.n_samples and not np.all(np.diff(log.t_ns) > 0):
            raise SignalError(
                "time is not strictly increasing", path=self.path, hint="Ingest the log with dynid ingest"
            )
        for name, arr in (("position", log.position), ("velocity", log.velocity), ("effort", log.effort)):
            if arr is not None and not np.all(np.isfinite(arr)):
                raise SignalError(
                    f"non-finite {name} values", path=self.path, hint="Ingest the log with dynid ingest"
                )

    def _average_periods(self) -> tuple[DifferentiationConfig, dict[str, Any]]:
        """Replace the log by its averaged period (`signal.periods`); the config that runs on it."""
        from dynid.pipeline.signal.cutoff import MIN_HZ
        from dynid.pipeline.signal.periods import average_periods, averaging_config

        cfg = self.config
        rate = cfg.rate_hz
        pieces = list(self._chunks)
        if rate is None:
            t = np.concatenate([p.t_ns for p in pieces if p.n_samples])[:RATE_SAMPLES]
            rate = 1e9 / median_period_ns(t) if t.shape[0] > 1 else None
        if rate is None:
            raise SignalError("the log has fewer than two samples", path=self.path)
        # The filter with the lowest cutoff the run may use sets how long it takes to settle.
        lowest = cfg.cutoff_hz or (min(cfg.joint_cutoffs_hz) if cfg.joint_cutoffs_hz else MIN_HZ)
        probe = dataclasses.replace(
            cfg, rate_hz=rate, cutoff_hz=lowest, joint_cutoffs_hz=None, periods=1, period_s=None, trim_s=None
        )
        settle = make_plan(probe, 1e9 / rate, path=self.path).margin_n
        assert cfg.period_s is not None
        average = average_periods(
            pieces,
            periods=cfg.periods,
            period_s=cfg.period_s,
            rate_hz=rate,
            start_s=cfg.period_start_s,
            settle_samples=settle,
            resample=cfg.resample,
            continuous=self._continuous if cfg.unwrap else None,
            path=self.path,
        )
        self._chunks = iter([average.log])
        return averaging_config(cfg, average), average.record

    def _run(self) -> Iterator[Log]:
        averaged: dict[str, Any] | None = None
        cfg = self.config
        if cfg.periods > 1:
            cfg, averaged = self._average_periods()
        head, n_head = self._read_head(cfg)
        first = head[0]
        n = len(first.joint_names)
        unwrap = _Unwrapper(_continuous_mask(self._continuous, n) if cfg.unwrap else np.zeros(n, dtype=bool))
        plan = self._head_plan(cfg, head, unwrap.mask)
        self.plan = plan
        t0 = int(first.t_ns[0])
        states_record = self._start_record(
            first, plan, n_head=n_head, unwrapped=unwrap.mask, averaged=averaged
        )
        buffer = _SampleBuffer(
            plan, t0, unwrap, n=n, has_effort=first.effort is not None, block_min=self.block_min
        )
        counts = _Counts()
        for piece in itertools.chain(head, self._chunks):
            if piece.n_samples == 0:
                continue
            self._accept_piece(piece, buffer, counts)
            block = buffer.take_block()
            out = None if block is None else _block_states(plan, block, t0, first, states_record)
            if out is not None:
                counts.n_output += out.n_samples
                yield out
        total = buffer.grid_total()
        self._check_length(plan, total)
        out = _block_states(plan, buffer.flush(total), t0, first, states_record)
        if out is not None:
            counts.n_output += out.n_samples
            yield out
        self._finish_record(counts, n_grid=total, t0=t0)

    def _read_head(self, cfg: DifferentiationConfig) -> tuple[list[Log], int]:
        """The first non-empty pieces, enough to plan: the median interval of the first RATE_SAMPLES
        samples (or the whole log) when no rate is given, a spectrum when the cutoff is automatic."""
        head: list[Log] = []
        n_head = 0
        for piece in self._chunks:
            if piece.n_samples:
                head.append(piece)
                n_head += piece.n_samples
                # An automatic cutoff needs a spectrum: read a head of the log even at a given rate.
                if (cfg.rate_hz is not None and not auto_cutoff(cfg)) or n_head >= RATE_SAMPLES:
                    break
        if not head:
            raise SignalError("the log has no samples", path=self.path)
        return head, n_head

    def _head_plan(self, cfg: DifferentiationConfig, head: list[Log], unwrapped: np.ndarray) -> FilterPlan:
        """The plan from the head of the log (its sampling period, its positions' spectrum)."""
        head_t = np.concatenate([p.t_ns for p in head])
        if cfg.rate_hz is None and head_t.shape[0] < 2:
            raise SignalError("the log has a single sample", path=self.path)
        if cfg.rate_hz is None and np.any(np.diff(head_t) <= 0):
            raise SignalError(
                "time is not strictly increasing", path=self.path, hint="Ingest the log with dynid ingest"
            )
        period_est = median_period_ns(head_t) if head_t.shape[0] > 1 else 1e9 / float(cfg.rate_hz or 1.0)
        head_q = None
        if auto_cutoff(cfg):
            head_q = np.concatenate([p.position for p in head])[:RATE_SAMPLES]
            if unwrapped.any():
                head_q[:, unwrapped] = np.unwrap(head_q[:, unwrapped], axis=0)
        plan = make_plan(cfg, period_est, path=self.path, positions=head_q)
        n = len(head[0].joint_names)
        if plan.joint_cutoffs_hz is not None and len(plan.joint_cutoffs_hz) != n:
            raise SignalError(
                f"{len(plan.joint_cutoffs_hz)} per-joint cutoffs for a log of {n} joints",
                path=self.path,
                hint="Give one cutoff per joint, or --cutoff HZ for all",
            )
        return plan

    def _accept_piece(self, piece: Log, buffer: _SampleBuffer, counts: _Counts) -> None:
        """Check a non-empty piece against the pieces before it, count its gaps, buffer it."""
        self._check_piece(piece)
        if (piece.effort is not None) != buffer.has_effort:
            raise SignalError("effort is present in some pieces of the log only", path=self.path)
        t = piece.t_ns
        last_t = buffer.last_t
        if last_t is not None and t[0] <= last_t:
            raise SignalError("time goes backwards between pieces of the log", path=self.path)
        with_prev = t if last_t is None else np.concatenate(([last_t], t))
        plan = buffer.plan
        counts.gaps = counts.gaps.merge(
            check_gaps(with_prev, plan.period_ns, plan.max_gap_s, t_origin_ns=buffer.t0, path=self.path)
        )
        counts.n_input += piece.n_samples
        buffer.push(piece)

    def _check_length(self, plan: FilterPlan, total: int) -> None:
        if total < plan.min_samples:
            raise SignalError(
                f"the log is too short for the filter: {total} samples at {plan.rate_hz:.6g} Hz "
                f"({total / plan.rate_hz:.3g} s), but {plan.config.method} at {plan.cutoff_hz:g} Hz needs "
                f"at least {plan.min_samples} ({plan.min_samples / plan.rate_hz:.3g} s, "
                f"{plan.trim_n} trimmed at each end)",
                path=self.path,
                hint="Record a longer log, or lower --trim / raise --cutoff",
            )

    # The record (`document`) is written by these two methods only.

    def _start_record(
        self,
        first: Log,
        plan: FilterPlan,
        *,
        n_head: int,
        unwrapped: np.ndarray,
        averaged: dict[str, Any] | None,
    ) -> LogRecord:
        """Start `document` and return the states' record: the first piece's, with this
        differentiation as its ``differentiate`` section (the form a state file's sidecar has).

        What is known before the first block; `_finish_record` adds the counts to the same dict.
        """
        record = plan.describe()
        record["rate_source"] = (
            "given"
            if plan.config.rate_hz is not None
            else f"median sampling interval of the first {n_head} samples"
        )
        record["unwrapped_joints"] = [j for j, m in zip(first.joint_names, unwrapped, strict=True) if m]
        # States keep the time axis of the log they came from (their `t` is the log's `t`).
        record["t_origin_ns"] = log_time_origin_ns(first.record, int(first.t_ns[0]))
        if averaged is not None:
            # The config as given (what a replay needs), not the one that ran on the average.
            record["config"] = self.config.to_dict()
            record["periods"] = averaged
            record["rate_source"] = "whole samples per period, near the log's rate"
        self.document = record
        return first.record.with_sections(differentiate=record)

    def _finish_record(self, counts: _Counts, *, n_grid: int, t0: int) -> None:
        """Add the counts, once every piece is read, to the record `_start_record` made."""
        assert self.plan is not None
        trim = self.plan.trim_n
        self.document.update(
            {
                "n_input_samples": counts.n_input,
                "n_grid_samples": n_grid,
                "n_output_samples": counts.n_output,
                "trimmed_samples": [min(trim, n_grid), min(trim, max(n_grid - trim, 0))],
                "max_interval_s": counts.gaps.max_interval_s,
                "n_long_intervals": counts.gaps.n_long,
                "t0_ns": t0,
            }
        )


def differentiate_stream(
    chunks: Iterable[Log],
    config: DifferentiationConfig,
    *,
    continuous: Sequence[bool] | RobotModel | None = None,
    path: str | Path | None = None,
    block_min: int = 8192,
) -> DifferentiationStream:
    """Differentiate a log given as time-ordered pieces, with flat memory.

    Parameters
    ----------
    chunks : iterable of Log
        Time-ordered pieces of one log (e.g. `ingest.iter_log_chunks`).
    config : DifferentiationConfig
    continuous : sequence of bool (n,) or RobotModel, optional
        Continuous joints to unwrap.
    path : file name for error messages
    block_min : int
        Smallest block core (grid samples) computed at once.

    Returns
    -------
    DifferentiationStream
        Iterate for state pieces (position, velocity, acceleration, effort on the uniform grid);
        `.document` records how they were made once exhausted.
    """
    return DifferentiationStream(chunks, config, continuous=continuous, path=path, block_min=block_min)


def differentiate(
    log: Log,
    config: DifferentiationConfig | None = None,
    *,
    continuous: Sequence[bool] | RobotModel | None = None,
    path: str | Path | None = None,
) -> Log:
    """Resample, filter and differentiate a whole log into states.

    Parameters
    ----------
    log : Log
        Strictly increasing times, finite values (what `ingest.read_log` returns).
    config : DifferentiationConfig, optional
    continuous : sequence of bool (n,) or RobotModel, optional
        Continuous joints (unwrapped before filtering when `config.unwrap`).
    path : file name for error messages

    Returns
    -------
    Log
        States on the uniform grid: position (filtered), velocity, acceleration, effort (filtered;
        None when the log has none). Its record's ``differentiate`` section records rate, cutoff,
        order, method, trimmed samples, gaps and decimation (`signal.records.States` types it).

    Raises
    ------
    SignalError
        Gaps longer than allowed, a log shorter than the filter needs, a cutoff above Nyquist,
        missing logged velocities.
    """
    config = config or DifferentiationConfig()
    if log.n_samples < 2:
        raise SignalError(f"the log has {log.n_samples} sample(s); differentiation needs many", path=path)
    if config.rate_hz is None:
        config_rate = 1e9 / median_period_ns(log.t_ns)
        # One block: the median over the whole log, as documented.
        stream = DifferentiationStream(
            [log],
            dataclasses.replace(config, rate_hz=config_rate),
            continuous=continuous,
            path=path,
            block_min=2**62,
        )
    else:
        stream = DifferentiationStream([log], config, continuous=continuous, path=path, block_min=2**62)
    pieces = list(stream)
    if config.rate_hz is None:
        stream.document["rate_source"] = "median sampling interval"
        stream.document["config"] = config.to_dict()
    if not pieces:
        raise SignalError("no samples left after trimming", path=path)
    record = pieces[0].record.with_sections(differentiate=stream.document)
    if len(pieces) == 1:
        return pieces[0].replace(record=record)
    return concat_logs(pieces, record)
