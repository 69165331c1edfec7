"""Joint limits of a trajectory: from the robot file, overridden, with a safety margin; and the checker.

Every limit is per joint and symmetric for rates: |q̇| ≤ v, |q̈| ≤ a, |τ| ≤ τ_max, and a
box lo ≤ q ≤ hi for positions. `resolve_limits` builds the *nominal* set (robot file, then
overrides) and the *effective* set the trajectory must respect: with margin m every rate
limit is multiplied by (1 − m) and the position box is shrunk about its middle by the
same factor.

Defaults for what a robot file may leave out (each documented in the summary JSON):

- no acceleration limit: ``a = v / accel_time_s`` (reach full speed in `accel_time_s`,
  0.2 s by default);
- no position limit (continuous joints): ±π rad (±1 m for prismatic joints) about the
  start pose, or about 0 when the start pose is the default;
- no effort limit: torque is not limited (reported as null);
- no velocity limit: refused, since nothing would bound the motion; give one.

Usage fractions (`LimitUsage`) are reported against the nominal set: position usage is
max |q − mid| / half-range (1 = touching a limit), the others max |x| / limit.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from dynid.pipeline.errors import DynidError, TrajectoryInfeasibleError
from dynid.pipeline.model.robot import RobotModel

LIMIT_KINDS: tuple[str, ...] = ("position", "velocity", "acceleration", "effort")
"""Kinds of limits an override can set."""

DEFAULT_ACCEL_TIME_S = 0.2
"""Seconds to reach the velocity limit, used for joints without an acceleration limit."""

CHECK_RTOL = 1e-9
"""Relative slack of the sample checker: round-off only, never a physical allowance."""


@dataclass(frozen=True)
class LimitOverride:
    """One user override: `kind` for `joint` (None: every joint).

    `value` is a float for rate limits and a (lower, upper) pair for positions.
    """

    kind: str
    joint: str | None
    value: float | tuple[float, float]


@dataclass(frozen=True)
class LimitSet:
    """Per-joint limits, arrays of shape (n,); `inf` where a limit does not apply (effort only).

    Units: rad or m, rad/s or m/s, rad/s² or m/s², N·m or N.
    """

    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    effort: np.ndarray

    @property
    def n_dof(self) -> int:
        """Number of joints."""
        return len(self.joint_names)

    @property
    def middle(self) -> np.ndarray:
        """Middle of each position range, shape (n,)."""
        return 0.5 * (self.lower + self.upper)

    @property
    def half_range(self) -> np.ndarray:
        """Half of each position range, shape (n,)."""
        return 0.5 * (self.upper - self.lower)

    def shrunk(self, margin: float) -> LimitSet:
        """The set with every limit scaled by (1 − margin), positions about their middle."""
        keep = 1.0 - margin
        mid, half = self.middle, self.half_range
        return replace(
            self,
            lower=mid - keep * half,
            upper=mid + keep * half,
            velocity=keep * self.velocity,
            acceleration=keep * self.acceleration,
            effort=keep * self.effort,
        )

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form: one dict per joint (null where unlimited)."""
        out: dict[str, object] = {}
        for k, name in enumerate(self.joint_names):
            out[name] = {
                "lower": float(self.lower[k]),
                "upper": float(self.upper[k]),
                "velocity": float(self.velocity[k]),
                "acceleration": float(self.acceleration[k]),
                "effort": float(self.effort[k]),
            }
        return out


@dataclass(frozen=True)
class ResolvedLimits:
    """The nominal limits (robot file + overrides), the effective ones (with margin), and notes.

    `notes` lists the defaults that were filled in, for the summary.
    """

    nominal: LimitSet
    effective: LimitSet
    margin: float
    notes: tuple[str, ...] = field(default_factory=tuple)


def _apply_override(arrays: dict[str, np.ndarray], names: tuple[str, ...], item: LimitOverride) -> None:
    if item.kind not in LIMIT_KINDS:
        raise DynidError(f"unknown limit kind '{item.kind}'", hint=f"Use one of {', '.join(LIMIT_KINDS)}")
    index: int | slice
    if item.joint is None:
        index = slice(None)
    elif item.joint in names:
        index = names.index(item.joint)
    else:
        raise DynidError(
            f"--{item.kind}-limit names joint '{item.joint}', which the robot does not have",
            hint=f"Joints are: {', '.join(names)}",
        )
    if item.kind == "position":
        assert not isinstance(item.value, int | float)  # a position override is a (lower, upper) pair
        lo, hi = item.value
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise DynidError(f"--position-limit {lo}:{hi} is not a range lower < upper")
        arrays["lower"][index] = lo
        arrays["upper"][index] = hi
    else:
        assert not isinstance(item.value, tuple)  # a rate override is one number
        value = float(item.value)
        if not value > 0:
            raise DynidError(f"--{item.kind}-limit must be positive, got {value}")
        arrays[item.kind][index] = value


def resolve_limits(
    model: RobotModel,
    overrides: tuple[LimitOverride, ...] = (),
    *,
    margin: float = 0.1,
    accel_time_s: float = DEFAULT_ACCEL_TIME_S,
    center: np.ndarray | None = None,
) -> ResolvedLimits:
    """Limits from the robot file, then `overrides` in order, then the defaults, then the margin.

    Parameters
    ----------
    model : RobotModel
    overrides : tuple of LimitOverride
        Applied in order (so a per-joint override after a global one wins).
    margin : float in [0, 1)
        Fraction of every limit kept free (0.1: use 90 %).
    accel_time_s : float
        Default acceleration limit = velocity limit / accel_time_s.
    center : ndarray, shape (n,), optional
        Where to center the ±π default range of joints without position limits.

    Raises
    ------
    TrajectoryInfeasibleError
        A joint has no velocity limit after the overrides.
    DynidError
        An override names an unknown joint or has a non-positive value.
    """
    if not 0.0 <= margin < 1.0:
        raise DynidError(f"--margin must be in [0, 1), got {margin}")
    if not accel_time_s > 0:
        raise DynidError(f"--accel-time must be positive, got {accel_time_s}")
    names = model.joint_names
    arrays = _robot_limits(model)
    for item in overrides:
        _apply_override(arrays, names, item)
    notes = _fill_defaults(model, arrays, accel_time_s, center)
    nominal = LimitSet(names, **{k: np.asarray(v, dtype=float) for k, v in arrays.items()})
    return ResolvedLimits(
        nominal=nominal, effective=nominal.shrunk(margin), margin=margin, notes=tuple(notes)
    )


def _robot_limits(model: RobotModel) -> dict[str, np.ndarray]:
    """The robot file's limits (copies), a rate limit that is not given as +inf."""
    arrays = {
        "lower": model.limit_array("lower").copy(),
        "upper": model.limit_array("upper").copy(),
        "velocity": model.limit_array("velocity").copy(),
        "acceleration": model.limit_array("acceleration").copy(),
        "effort": model.limit_array("effort").copy(),
    }
    # A zero or negative rate limit in a robot file means "not given" (URDF's default is 0).
    for kind in ("velocity", "acceleration", "effort"):
        arrays[kind] = np.where(arrays[kind] > 0, arrays[kind], np.inf)
    return arrays


def _fill_defaults(
    model: RobotModel, arrays: dict[str, np.ndarray], accel_time_s: float, center: np.ndarray | None
) -> list[str]:
    """Default accelerations and position ranges into `arrays`, in place; a note for each default used.

    Raises TrajectoryInfeasibleError for a joint without a velocity limit or with an empty range.
    """
    names = model.joint_names
    notes: list[str] = []
    missing_v = [names[k] for k in np.flatnonzero(~np.isfinite(arrays["velocity"]))]
    if missing_v:
        raise TrajectoryInfeasibleError(
            f"joint(s) {', '.join(missing_v)} have no velocity limit",
            path=model.source or None,
            hint=f"Give one, e.g. --velocity-limit {missing_v[0]}=2.0",
        )
    no_acc = ~np.isfinite(arrays["acceleration"])
    if no_acc.any():
        arrays["acceleration"] = np.where(no_acc, arrays["velocity"] / accel_time_s, arrays["acceleration"])
        notes.append(
            f"acceleration limit = velocity limit / {accel_time_s:g} s for "
            + ", ".join(names[k] for k in np.flatnonzero(no_acc))
        )
    span = np.where(model.revolute_mask, np.pi, 1.0)
    ref = np.zeros(model.n_dof) if center is None else np.asarray(center, dtype=float)
    no_lo, no_hi = ~np.isfinite(arrays["lower"]), ~np.isfinite(arrays["upper"])
    if (no_lo | no_hi).any():
        arrays["lower"] = np.where(no_lo, ref - span, arrays["lower"])
        arrays["upper"] = np.where(no_hi, ref + span, arrays["upper"])
        notes.append(
            "position range ±π rad (±1 m) about the start pose for "
            + ", ".join(names[k] for k in np.flatnonzero(no_lo | no_hi))
        )
    bad = np.flatnonzero(~(arrays["lower"] < arrays["upper"]))
    if bad.size:
        k = int(bad[0])
        raise TrajectoryInfeasibleError(
            f"joint {names[k]} has an empty position range [{arrays['lower'][k]}, {arrays['upper'][k]}]",
            path=model.source or None,
            hint="Fix the robot file or pass --position-limit JOINT=LO:HI",
        )
    return notes


@dataclass(frozen=True)
class LimitUsage:
    """Largest use of each limit per joint over a trajectory, as fractions (1 = at the limit).

    Attributes
    ----------
    position, velocity, acceleration, effort : ndarray, shape (n,)
        Position: max |q − mid| / half-range; others: max |x| / limit. NaN where the limit
        is infinite (effort of a joint without an effort limit).
    """

    joint_names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    effort: np.ndarray

    def worst(self) -> float:
        """The largest fraction over every joint and kind."""
        stacked = np.concatenate([self.position, self.velocity, self.acceleration, self.effort])
        finite = stacked[np.isfinite(stacked)]
        return float(finite.max()) if finite.size else 0.0

    def to_dict(self) -> dict[str, dict[str, float]]:
        """{joint: {position, velocity, acceleration, effort}} (NaN becomes null in JSON)."""
        return {
            name: {kind: float(getattr(self, kind)[k]) for kind in LIMIT_KINDS}
            for k, name in enumerate(self.joint_names)
        }


def _ratio(values: np.ndarray, limit: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        peak = np.max(np.abs(values), axis=0) if values.shape[0] else np.zeros(values.shape[1])
        return np.where(np.isfinite(limit), peak / limit, np.nan)


def limit_usage(
    limits: LimitSet, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, tau: np.ndarray
) -> LimitUsage:
    """Usage of `limits` by samples q, q̇, q̈, τ, each (N, n): the maximum over all samples."""
    position = _ratio(np.asarray(q) - limits.middle, limits.half_range)
    return LimitUsage(
        joint_names=limits.joint_names,
        position=position,
        velocity=_ratio(np.asarray(qd), limits.velocity),
        acceleration=_ratio(np.asarray(qdd), limits.acceleration),
        effort=_ratio(np.asarray(tau), limits.effort),
    )


@dataclass(frozen=True)
class Violation:
    """The worst sample outside a limit: joint, kind, sample index, value and the limit."""

    joint: str
    kind: str
    sample: int
    value: float
    limit: float

    def describe(self, t: np.ndarray | None = None) -> str:
        """One line for an error message."""
        when = f"t = {t[self.sample]:.6g} s" if t is not None else f"sample {self.sample}"
        return f"{self.kind} of {self.joint} is {self.value:.6g} at {when}, beyond its limit {self.limit:.6g}"


def violations(
    limits: LimitSet,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    tau: np.ndarray,
    *,
    rtol: float = CHECK_RTOL,
) -> list[Violation]:
    """Every (joint, kind) whose worst sample breaks `limits`, worst first; empty when all hold.

    Each of the N samples of q, q̇, q̈, τ (N, n) is compared with each limit; `rtol` only
    absorbs floating-point round-off.
    """
    found: list[tuple[float, Violation]] = []
    names = limits.joint_names
    mid, half = limits.middle, limits.half_range
    checks = (
        ("position", np.abs(np.asarray(q) - mid), half, np.asarray(q)),
        ("velocity", np.abs(np.asarray(qd)), limits.velocity, np.asarray(qd)),
        ("acceleration", np.abs(np.asarray(qdd)), limits.acceleration, np.asarray(qdd)),
        ("effort", np.abs(np.asarray(tau)), limits.effort, np.asarray(tau)),
    )
    for kind, magnitude, bound, raw in checks:
        if magnitude.shape[0] == 0:
            continue
        with np.errstate(invalid="ignore"):
            excess = magnitude - bound * (1.0 + rtol)
        for j in np.flatnonzero(np.isfinite(bound) & (np.nanmax(excess, axis=0) > 0)):
            k = int(np.argmax(excess[:, j]))
            limit = (
                (limits.upper[j] if raw[k, j] > mid[j] else limits.lower[j])
                if kind == "position"
                else bound[j]
            )
            ratio = magnitude[k, j] / bound[j]
            found.append((-ratio, Violation(names[j], kind, k, float(raw[k, j]), float(limit))))
    found.sort(key=lambda item: item[0])
    return [v for _, v in found]
