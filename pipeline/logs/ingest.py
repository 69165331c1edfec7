"""Ingest: any robot log (CSV, MCAP, rosbag2 bag) → the canonical `Log`.

`read_log(path, joint_names, config)` reads a whole log; `iter_log_chunks(...)` reads it as a
sequence of time-ordered pieces with flat memory, for hour-long recordings. Both dispatch on the
path:

- a directory → a rosbag2 bag (MCAP or sqlite3 storage, `pipeline/logs/bag_reader.py`);
- `.mcap` (or a file starting with the MCAP magic) and `.db3` → `pipeline/logs/bag_reader.py`;
- anything else → a CSV of any layout, mapped with patterns (`pipeline/logs/csv_reader.py`).

What every reader guarantees: times are int64 nanoseconds, strictly increasing; joints are the
robot's, in the robot's order, matched by name or by the mapping; missing values (empty cells, NaN,
empty ROS arrays) are *masked* — the sample is dropped, never filled with zero — and a run of masked
samples longer than `max_masked_gap_s` is refused with its location, rather than leaving a hole the
differentiator would have to bridge. Values no joint signal can have (|x| > `MAX_ABS_VALUE` in SI
units) are refused naming the column and row, and so are positions far outside the robot's joint
limits when the caller passes them (`limits=position_limits(model)`, see `LimitChecker`): the usual
cause is degrees read as radians. `Log.meta["ingest"]` records the file, the mapping actually used
and every warning.
"""

from __future__ import annotations

import dataclasses
import logging
import tomllib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.errors import LogFormatError, SignalError
from dynid.pipeline.logs.log import EffortKind, Log

logger = logging.getLogger("dynid.ingest")

TIME_UNITS: dict[str, int] = {"s": 1_000_000_000, "ms": 1_000_000, "us": 1_000, "ns": 1}
"""Nanoseconds per unit of a time column."""

ANGLE_UNITS = ("rad", "deg")
EFFORT_KINDS = tuple(k.value for k in EffortKind)
DISABLED = "none"
"""A signal pattern of this value (or "") means: do not read that signal."""

MCAP_MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True, kw_only=True)
class IngestConfig:
    """How to map a log onto the robot's joints.

    Attributes
    ----------
    time : str or None
        Time column of a CSV. None: the first of t, time, timestamp, t_ns, stamp_ns, time_ns, ...
    time_unit : {"s", "ms", "us", "ns"} or None
        Unit of the time column. None: from the column name's suffix (`_ns`, `_us`, `_ms`), else
        ns for integers above 1e17 (epoch nanoseconds), else seconds.
    position, velocity, acceleration, effort : str or None
        Column patterns with ``{i}`` (1-based joint index), ``{i0}`` (0-based) or ``{joint}`` (joint
        name), e.g. ``q{i}``, ``actual_q_{i0}``, ``pos_{joint}``. None: detected among the usual
        layouts (the canonical ``q_{joint}``/``qd_{joint}``/``qdd_{joint}``/``tau_{joint}``, ``q{i}``,
        ``dq{i}``, ``tau{i}``, UR RTDE ``actual_q_{i0}``, ...). ``"none"`` skips the signal (also
        for MCAP/rosbag2 logs, e.g. velocities a driver fills with NaN).
    angle_unit : {"rad", "deg"}
        Unit of revolute positions (and their derivatives) in the file; converted to rad.
    delimiter : str or None
        CSV delimiter; None sniffs it from the header (",", ";", tab, or whitespace as UR RTDE writes).
        The words comma, semicolon, tab, space and whitespace are accepted too.
    topic : str or None
        JointState topic of an MCAP/rosbag2 log; None: the only JointState topic.
    effort_kind : {"torque", "current"} or None
        What the effort channel holds (UR's ROS driver publishes motor current). None: what the
        file says (canonical sidecar / dynid MCAP metadata), else torque.
    max_masked_gap_s : float or None
        Longest hole (s) that masked samples may leave; None: max(20 ms, 3 sampling periods).
    torque_constants : str, tuple of float, or None
        Joint-side torque per unit of current (k_t·n_r, N·m/A), one per joint or one for all,
        as a tuple or a comma-separated string. When given, the effort channel is read as motor
        current and converted to joint torque (τ = k·i), so the log can be identified.
    check_limits : bool
        Refuse positions far outside the robot's joint limits when the reader is given them
        (see `LimitChecker`); False skips the check (a robot file with wrong limits).
    """

    time: str | None = None
    time_unit: str | None = None
    position: str | None = None
    velocity: str | None = None
    acceleration: str | None = None
    effort: str | None = None
    angle_unit: str = "rad"
    delimiter: str | None = None
    topic: str | None = None
    effort_kind: str | None = None
    max_masked_gap_s: float | None = None
    torque_constants: tuple[float, ...] | None = None
    check_limits: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.check_limits, bool):
            raise ValueError(f"check_limits must be true or false, not {self.check_limits!r}")
        if self.torque_constants is not None:
            object.__setattr__(self, "torque_constants", _parse_constants(self.torque_constants))
        if self.time_unit is not None and self.time_unit not in TIME_UNITS:
            raise ValueError(f"time_unit must be one of {', '.join(TIME_UNITS)}, not {self.time_unit!r}")
        if self.angle_unit not in ANGLE_UNITS:
            raise ValueError(f"angle_unit must be rad or deg, not {self.angle_unit!r}")
        if self.effort_kind is not None and self.effort_kind not in EFFORT_KINDS:
            raise ValueError(f"effort_kind must be torque or current, not {self.effort_kind!r}")
        if self.max_masked_gap_s is not None and not self.max_masked_gap_s > 0:
            raise ValueError(f"max_masked_gap_s must be positive, not {self.max_masked_gap_s!r}")
        for name in (
            "time",
            "time_unit",
            "position",
            "velocity",
            "acceleration",
            "effort",
            "delimiter",
            "topic",
        ):
            value = getattr(self, name)
            if value is not None and not isinstance(value, str):
                raise ValueError(f"{name} must be a string, not {value!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON/TOML-able) of every field, for model.json and sidecars."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str | Path | None = None) -> IngestConfig:
        """Build from a dict (keys as the fields; `-` may replace `_`).

        Raises
        ------
        LogFormatError
            Unknown keys or invalid values; the message names `source` when given.
        """
        fields = {f.name for f in dataclasses.fields(cls)}
        norm = {str(k).replace("-", "_"): v for k, v in data.items()}
        unknown = sorted(set(norm) - fields)
        if unknown:
            raise LogFormatError(
                f"unknown ingest setting(s) {', '.join(unknown)}",
                path=source,
                hint=f"Known settings: {', '.join(sorted(fields))}",
            )
        try:
            return cls(**norm)
        except (TypeError, ValueError) as exc:
            raise LogFormatError(f"invalid ingest setting: {exc}", path=source) from None

    def to_torque(self, log: Log) -> Log:
        """Convert a piece's current efforts to joint torques with `torque_constants` (if set)."""
        if self.torque_constants is None or log.effort is None:
            return log
        gains = np.asarray(self.torque_constants, dtype=float)
        if gains.size == 1:
            gains = np.full(len(log.joint_names), gains[0])
        if gains.size != len(log.joint_names):
            raise LogFormatError(
                f"{gains.size} torque constants for {len(log.joint_names)} joints",
                path=log.source or None,
                hint="Give one value per joint, in the robot's joint order, or a single value",
            )
        return log.replace(effort=log.effort * gains, effort_kind=EffortKind.TORQUE)

    @property
    def effort_kind_or_default(self) -> EffortKind:
        return EffortKind(self.effort_kind) if self.effort_kind else EffortKind.TORQUE


def _parse_constants(value: object) -> tuple[float, ...]:
    items = value.split(",") if isinstance(value, str) else value
    try:
        gains = tuple(float(v) for v in items)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ValueError(f"torque_constants must be numbers separated by commas, not {value!r}") from None
    if not gains or not all(np.isfinite(g) and g > 0 for g in gains):
        raise ValueError(f"torque_constants must be positive numbers, not {value!r}")
    return gains


def read_config_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Split a TOML config file into ``{"ingest": {...}, "differentiate": {...}}``.

    ``[ingest]`` and ``[differentiate]`` tables are used when present. Keys at the top level go to
    whichever stage has a setting of that name (``velocity`` at top level is the ingest column
    pattern; the differentiation's velocity source needs the ``[differentiate]`` table), so a lab's
    mapping file can be flat. Other tables (e.g. ``[identify]``) are left to their commands.

    Raises
    ------
    LogFormatError
        The file is missing, not valid TOML, or has a top-level key no stage knows.
    """
    from dynid.pipeline.signal.differentiate import DifferentiationConfig

    path = Path(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise LogFormatError("no such config file", path=path) from None
    except tomllib.TOMLDecodeError as exc:
        raise LogFormatError(f"not valid TOML ({exc})", path=path) from None
    out: dict[str, dict[str, Any]] = {"ingest": {}, "differentiate": {}}
    fields = {
        "ingest": {f.name for f in dataclasses.fields(IngestConfig)},
        "differentiate": {f.name for f in dataclasses.fields(DifferentiationConfig)},
    }
    unknown = []
    for key, value in data.items():
        if isinstance(value, dict):
            if key in out:
                out[key].update(value)
            continue
        name = key.replace("-", "_")
        if name in fields["ingest"]:
            out["ingest"][name] = value
        elif name in fields["differentiate"]:
            out["differentiate"][name] = value
        else:
            unknown.append(key)
    if unknown:
        known = sorted(fields["ingest"] | fields["differentiate"])
        raise LogFormatError(
            f"unknown setting(s) {', '.join(sorted(unknown))}",
            path=path,
            hint=f"Known settings: {', '.join(known)}",
        )
    return out


def load_ingest_config(path: str | Path, **overrides: Any) -> IngestConfig:
    """An `IngestConfig` from a TOML file (top level or ``[ingest]``), with non-None overrides."""
    data = read_config_file(path)["ingest"]
    data.update({k: v for k, v in overrides.items() if v is not None})
    return IngestConfig.from_dict(data, source=path)


# --------------------------------------------------------------------------- shared by the readers


def default_masked_gap_s(period_s: float) -> float:
    """The default longest masked hole: max(20 ms, 3 sampling periods)."""
    return max(0.02, 3.0 * period_s)


def log_warning(warnings: list[str], text: str) -> None:
    """Record a warning in the log's metadata and on the `dynid.ingest` logger (stderr in the CLI)."""
    warnings.append(text)
    logger.warning(text)


class MaskTracker:
    """Drops masked samples piece by piece and refuses holes they leave that are too long.

    Feed it time-ordered pieces (`t_ns`, `keep` mask, optional row numbers for messages); it
    carries the last kept sample across pieces so a masked run spanning a piece boundary is seen
    whole.
    """

    def __init__(self, path: str | Path, max_gap_s: float | None, what: str = "samples") -> None:
        self.path = path
        self.max_gap_s = max_gap_s
        self.what = what
        self.n_seen = 0
        self.n_masked = 0
        self.n_leading = 0
        self._last_kept_t: int | None = None
        self._last_kept_row: int | None = None
        self._pending = 0  # masked rows since the last kept one
        self.t_first: int | None = None

    def resolve_limit(self, t_ns: np.ndarray) -> None:
        if self.max_gap_s is None and t_ns.shape[0] > 1:
            self.max_gap_s = default_masked_gap_s(float(np.median(np.diff(t_ns))) * 1e-9)

    def select(self, t_ns: np.ndarray, keep: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """Indices of the kept samples of this piece; raises SignalError on a too-long masked hole."""
        m = t_ns.shape[0]
        if self.t_first is None and m:
            self.t_first = int(t_ns[0])
        if self.max_gap_s is None:
            self.resolve_limit(t_ns[keep] if keep.sum() > 1 else t_ns)
        kept = np.flatnonzero(keep)
        self.n_seen += m
        self.n_masked += m - kept.shape[0]
        if kept.shape[0] == 0:
            if self._last_kept_t is None:
                self.n_leading += m
            self._pending += m
            return kept
        masked_before = np.diff(np.concatenate(([-1], kept))) - 1
        masked_before[0] += self._pending
        prev_t = np.empty(kept.shape[0], dtype=np.int64)
        prev_t[1:] = t_ns[kept[:-1]]
        has_prev = np.ones(kept.shape[0], dtype=bool)
        if self._last_kept_t is None:
            has_prev[0] = False
            self.n_leading += int(masked_before[0])
            prev_t[0] = t_ns[kept[0]]
        else:
            prev_t[0] = self._last_kept_t
        gap = t_ns[kept] - prev_t
        limit_ns = None if self.max_gap_s is None else self.max_gap_s * 1e9
        bad = np.flatnonzero(
            has_prev & (masked_before > 0) & (gap > (limit_ns if limit_ns is not None else np.inf))
        )
        if bad.shape[0]:
            t0 = self.t_first or 0
            parts = []
            for b in bad[:3]:
                a_t = (prev_t[b] - t0) * 1e-9
                b_t = (t_ns[kept[b]] - t0) * 1e-9
                where = f"{int(masked_before[b])} {self.what} between t = {a_t:.6g} s and {b_t:.6g} s"
                if rows is not None:
                    where += f" (before row {int(rows[kept[b]])})"
                parts.append(where)
            more = f" and {bad.shape[0] - 3} more" if bad.shape[0] > 3 else ""
            raise SignalError(
                f"missing or NaN values in {'; '.join(parts)}{more} leave a hole longer than "
                f"{self.max_gap_s:.6g} s",
                path=self.path,
                hint="Cut the log around the hole, fix the recording, or raise max_masked_gap_s",
            )
        self._last_kept_t = int(t_ns[kept[-1]])
        self._pending = int(m - 1 - kept[-1])
        return kept

    def summary(self) -> dict[str, int]:
        return {
            "n_read": self.n_seen,
            "n_masked": self.n_masked,
            "n_kept": self.n_seen - self.n_masked,
            "n_masked_leading": self.n_leading,
            "n_masked_trailing": self._pending,
        }


def convert_angles(arrays: Sequence[np.ndarray | None], revolute: np.ndarray, unit: str) -> None:
    """Convert revolute columns from degrees to radians in place."""
    if unit != "deg":
        return
    for arr in arrays:
        if arr is not None:
            arr[:, revolute] *= np.pi / 180.0


def revolute_mask(joint_names: Sequence[str], revolute: Sequence[bool] | None) -> np.ndarray:
    if revolute is None:
        return np.ones(len(joint_names), dtype=bool)
    mask = np.asarray(revolute, dtype=bool)
    if mask.shape != (len(joint_names),):
        raise ValueError(f"revolute mask has shape {mask.shape}, expected ({len(joint_names)},)")
    return mask


MAX_ABS_VALUE = 1e6
"""Largest believable |value| of any joint signal in SI units (rad, m, rad/s, N·m, A, ...): the
biggest industrial joints reach ~1e4 N·m, so anything past 1e6 is a corrupt cell or a unit slip."""


def check_magnitudes(
    path: str | Path,
    values: np.ndarray,
    labels: Sequence[str],
    where: Callable[[int], str],
) -> None:
    """Refuse a physically absurd finite value (|x| > `MAX_ABS_VALUE`); NaN and ±inf are left to masking.

    Parameters
    ----------
    path : the log, for the message
    values : ndarray, shape (m, n)
        One signal of a piece, in SI units.
    labels : n names of the columns ("column 'tau1'", "effort of joint1 on /joint_states")
    where : row index in the piece → its location ("data row 12", "t = 0.5 s")

    Raises
    ------
    SignalError
        Naming the column, the value and the row.
    """
    with np.errstate(invalid="ignore"):
        bad = np.isfinite(values) & (np.abs(values) > MAX_ABS_VALUE)
    if not bad.any():
        return
    k, j = (int(x) for x in np.argwhere(bad)[0])
    raise SignalError(
        f"{labels[j]} holds {values[k, j]:.6g} at {where(k)}: no joint signal is that large "
        f"(|value| > {MAX_ABS_VALUE:g} in SI units)",
        path=path,
        hint="Fix or delete that row, and check the column mapping and units",
    )


LIMIT_TOLERANCE_REL = 0.1
"""Positions may pass a joint limit by this fraction of the joint's range ..."""
LIMIT_TOLERANCE_ABS = (0.1, 0.01)
"""... or by this much (rad for revolute, m for prismatic joints), whichever is larger."""
LIMIT_OUTLIERS_ALLOWED = 5
"""Samples per joint beyond the tolerance that are only warned about (an encoder glitch); more fail."""


def position_limits(model: Any) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) position limits of a `RobotModel` for `read_log(limits=...)`, each shape (n,).

    Continuous joints get ±inf (they may turn any number of times).
    """
    lower = np.asarray(model.limit_array("lower"), dtype=float).copy()
    upper = np.asarray(model.limit_array("upper"), dtype=float).copy()
    cont = np.array([bool(j.continuous) for j in model.joints], dtype=bool)
    lower[cont], upper[cont] = -np.inf, np.inf
    return lower, upper


class LimitChecker:
    """Refuses positions far outside the robot's joint limits: degrees read as radians, a wrong
    column mapping or a log of another robot.

    Real logs sit inside their limits, save encoders reading slightly past them; so a sample only
    counts when it is beyond a limit by more than max(`LIMIT_TOLERANCE_ABS`, `LIMIT_TOLERANCE_REL`
    × range), and up to `LIMIT_OUTLIERS_ALLOWED` such samples per joint are a warning, not an
    error. Joints without limits (continuous joints, absent limits, or a zero-width range, which
    some URDFs write to mean "none") are not checked. Counts carry across the pieces of a stream.

    Parameters
    ----------
    path : the log, for messages
    limits : (lower, upper), each shape (n,), in rad or m (±inf where there is none)
    joint_names, labels : n joint names, and the n names of the position columns for messages
    revolute : shape (n,) bool; sets the tolerance unit and the degrees hint
    angle_unit : the unit the log was read with ("rad" or "deg")
    """

    def __init__(
        self,
        path: str | Path,
        limits: tuple[Any, Any],
        joint_names: Sequence[str],
        labels: Sequence[str],
        revolute: np.ndarray,
        angle_unit: str = "rad",
    ) -> None:
        n = len(joint_names)
        lower = np.asarray(limits[0], dtype=float).reshape(-1)
        upper = np.asarray(limits[1], dtype=float).reshape(-1)
        if lower.shape != (n,) or upper.shape != (n,):
            raise ValueError(f"limits have shapes {lower.shape}, {upper.shape}, expected ({n},)")
        self.path, self.joint_names, self.labels = path, tuple(joint_names), tuple(labels)
        self.revolute = np.asarray(revolute, dtype=bool)
        self.angle_unit = angle_unit
        self.lower, self.upper = lower, upper
        span = upper - lower
        bounded = np.isfinite(span)
        abs_tol = np.where(self.revolute, LIMIT_TOLERANCE_ABS[0], LIMIT_TOLERANCE_ABS[1])
        self.tol = np.where(
            bounded, np.maximum(abs_tol, LIMIT_TOLERANCE_REL * np.where(bounded, span, 0)), abs_tol
        )
        degenerate = ~(span > 0)
        self.lo = np.where(degenerate, -np.inf, lower - self.tol)
        self.hi = np.where(degenerate, np.inf, upper + self.tol)
        self.active = bool((np.isfinite(self.lo) | np.isfinite(self.hi)).any())
        self.count = np.zeros(n, dtype=np.int64)
        self.first: list[tuple[float, str] | None] = [None] * n

    def _limits_text(self, j: int) -> str:
        unit = "rad" if self.revolute[j] else "m"
        return (
            f"{self.joint_names[j]}'s limits [{self.lower[j]:.4g}, {self.upper[j]:.4g}] {unit} "
            f"by more than {self.tol[j]:.3g} {unit}"
        )

    def check(self, position: np.ndarray, where: Callable[[int], str]) -> None:
        """Count this piece's far-out samples (shape (m, n) positions, in rad/m); raise past the allowance.

        Raises
        ------
        SignalError
            Naming the column, the value seen and the limit, with a degrees hint when the values
            would fit as degrees.
        """
        if not self.active or position.shape[0] == 0:
            return
        with np.errstate(invalid="ignore"):
            out = (position < self.lo) | (position > self.hi)
        if not out.any():
            return
        for j in np.flatnonzero(out.any(axis=0)):
            idx = np.flatnonzero(out[:, j])
            self.count[j] += idx.shape[0]
            if self.first[j] is None:
                beyond = np.maximum(self.lo[j] - position[idx, j], position[idx, j] - self.hi[j])
                k = int(idx[np.argmax(beyond)])
                self.first[j] = (float(position[k, j]), where(k))
            if self.count[j] > LIMIT_OUTLIERS_ALLOWED:
                raise self._error(int(j), position[:, j])

    def _error(self, j: int, column: np.ndarray) -> SignalError:
        first = self.first[j]
        assert first is not None
        value, at = first
        as_deg = column[np.isfinite(column)] * (np.pi / 180.0)
        looks_deg = (
            self.revolute[j]
            and self.angle_unit == "rad"
            and bool(np.all((as_deg >= self.lo[j]) & (as_deg <= self.hi[j])))
        )
        hint = (
            "The values look like degrees: add --angle-unit deg"
            if looks_deg
            else "Check the column mapping, the units and that the robot file is the log's"
        )
        return SignalError(
            f"{self.labels[j]} holds {value:.6g} at {at}, outside {self._limits_text(j)} "
            f"(at least {self.count[j]} samples that far out)",
            path=self.path,
            hint=hint + " (--no-limit-check skips this check)",
        )

    def finish(self, warnings: list[str]) -> None:
        """Warn about the joints with a few far-out samples (an error was raised for more)."""
        for j in np.flatnonzero(self.count):
            first = self.first[j]
            assert first is not None
            log_warning(
                warnings,
                f"{self.path}: {self.count[j]} sample(s) of {self.labels[j]} outside "
                f"{self._limits_text(j)} (e.g. {first[0]:.6g} at {first[1]}); kept",
            )


def check_positions_within_limits(log: Log, model: Any, *, path: str | Path | None = None) -> list[str]:
    """Check a whole `Log`'s positions against a `RobotModel`'s joint limits (see `LimitChecker`).

    For logs read without `limits=`; joints are matched by name. Returns the warnings (a few
    far-out samples), also sent to the `dynid.ingest` logger.

    Raises
    ------
    SignalError
        More than `LIMIT_OUTLIERS_ALLOWED` samples of a joint far outside its limits.
    """
    lower, upper = position_limits(model)
    index = {name: k for k, name in enumerate(model.joint_names)}
    missing = [j for j in log.joint_names if j not in index]
    if missing:
        raise LogFormatError(
            f"log joint(s) {', '.join(missing)} are not joints of the robot", path=path or log.source or None
        )
    cols = [index[j] for j in log.joint_names]
    checker = LimitChecker(
        path or log.source or "log",
        (lower[cols], upper[cols]),
        log.joint_names,
        [f"q_{j}" for j in log.joint_names],
        np.asarray(model.revolute_mask)[cols],
    )
    t0 = int(log.t_ns[0]) if log.n_samples else 0
    checker.check(log.position, lambda k: f"t = {(int(log.t_ns[k]) - t0) * 1e-9:.6g} s")
    warnings: list[str] = []
    checker.finish(warnings)
    return warnings


def concat_logs(pieces: Sequence[Log], meta: dict[str, Any]) -> Log:
    """Join time-ordered pieces of one log."""
    if not pieces:
        raise ValueError("no pieces")
    first = pieces[0]

    def cat(attr: str) -> np.ndarray | None:
        arrs = [getattr(p, attr) for p in pieces]
        if any(a is None for a in arrs):
            return None
        return np.concatenate(arrs, axis=0) if len(arrs) > 1 else arrs[0]

    t_ns = cat("t_ns")
    position = cat("position")
    assert t_ns is not None
    assert position is not None
    return Log(
        t_ns=t_ns,
        joint_names=first.joint_names,
        position=position,
        velocity=cat("velocity"),
        acceleration=cat("acceleration"),
        effort=cat("effort"),
        effort_kind=first.effort_kind,
        source=first.source,
        meta=meta,
    )


# --------------------------------------------------------------------------- dispatch


class LogStream:
    """An iterable of time-ordered `Log` pieces; `meta` is complete once it is exhausted."""

    def __init__(self, pieces: Iterator[Log], meta: dict[str, Any]) -> None:
        self._pieces = pieces
        self.meta = meta

    def __iter__(self) -> Iterator[Log]:
        return self._pieces


def log_format(path: str | Path) -> str:
    """ "csv", "mcap", "rosbag2" (bag directory) or "db3", from the path and the file's magic."""
    path = Path(path)
    if path.is_dir():
        return "rosbag2"
    if not path.exists():
        raise LogFormatError("no such file or directory", path=path, hint="Check the path")
    name = path.name.lower()
    if name.endswith((".mcap.zstd", ".mcap.zst", ".db3.zstd")):
        raise LogFormatError(
            "this bag file is compressed as a whole (rosbag2 --compression-mode file)",
            path=path,
            hint="Decompress it first (zstd -d FILE) or pass the bag directory",
        )
    if path.suffix.lower() == ".db3":
        return "db3"
    if path.suffix.lower() == ".mcap":
        return "mcap"
    try:
        with open(path, "rb") as fh:
            head = fh.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise LogFormatError(f"cannot read the file ({exc.strerror})", path=path) from None
    return "mcap" if head == MCAP_MAGIC else "csv"


def _open_stream(
    path: str | Path,
    joint_names: tuple[str, ...],
    config: IngestConfig,
    chunk_rows: int | None,
    revolute: Sequence[bool] | None,
    limits: tuple[Any, Any] | None,
    require_effort: bool,
    decoder: str,
) -> LogStream:
    """The reader for `path`'s format (CSV, or MCAP / rosbag2 / .db3), before any unit conversion."""
    fmt = log_format(path)
    if fmt == "csv":
        from dynid.pipeline.logs.csv_reader import iter_csv

        return iter_csv(
            path,
            joint_names,
            config,
            chunk_rows=chunk_rows,
            revolute=revolute,
            limits=limits,
            require_effort=require_effort,
        )
    from dynid.pipeline.logs.bag_reader import iter_bag

    return iter_bag(
        path,
        joint_names,
        config,
        chunk_rows=chunk_rows,
        revolute=revolute,
        fmt=fmt,
        decoder=decoder,
        limits=limits,
        require_effort=require_effort,
    )


def iter_log_chunks(
    path: str | Path,
    joint_names: Sequence[str],
    config: IngestConfig | None = None,
    *,
    chunk_rows: int = 200_000,
    revolute: Sequence[bool] | None = None,
    limits: tuple[Any, Any] | None = None,
    require_effort: bool = False,
) -> LogStream:
    """Read a log as time-ordered pieces of about `chunk_rows` samples, with flat memory.

    CSV files are read with pandas' `chunksize`; MCAP files chunk by chunk, with a reorder window
    of `mcaplog.REORDER_WINDOW_NS` of stamps (messages arriving later than that behind newer ones
    are dropped with a warning; `read_log` sorts everything instead). `.db3` bags go through
    rosbags message by message.

    Parameters
    ----------
    path : CSV file, `.mcap` file, `.db3` file or rosbag2 bag directory
    joint_names : the robot's joint names, in model order
    config : IngestConfig, optional
    chunk_rows : int
        Samples per piece (approximate for MCAP).
    revolute : sequence of bool, optional
        Which joints are revolute (for `angle_unit="deg"`); default all.
    limits : (lower, upper) arrays, each shape (n,), optional
        Joint position limits in rad/m (`position_limits(model)`): positions far outside them
        (degrees read as radians, a wrong mapping) are refused, see `LimitChecker`. None: no check.
    require_effort : bool
        Fail, naming the file, when the log has no efforts (identification needs them) instead
        of returning pieces without `effort`.

    Returns
    -------
    LogStream
        Iterate it for `Log` pieces; `stream.meta` holds the ingest record once exhausted.
    """
    config = config or IngestConfig()
    stream = _open_stream(
        path, tuple(joint_names), config, chunk_rows, revolute, limits, require_effort, "fast"
    )
    if config.torque_constants is None:
        return stream
    return LogStream((config.to_torque(piece) for piece in stream), stream.meta)


def read_log(
    path: str | Path,
    joint_names: Sequence[str],
    config: IngestConfig | None = None,
    *,
    revolute: Sequence[bool] | None = None,
    decoder: str = "fast",
    limits: tuple[Any, Any] | None = None,
    require_effort: bool = False,
) -> Log:
    """Read a whole log (CSV, MCAP, rosbag2 bag) into a canonical `Log`.

    Parameters
    ----------
    path : CSV file, `.mcap` file, `.db3` file or rosbag2 bag directory
    joint_names : the robot's joint names, in model order; the log's joints are matched to them
    config : IngestConfig, optional
        The mapping; the default reads canonical CSVs (`write_log_csv`) and JointState bags.
    revolute : sequence of bool, optional
        Which joints are revolute (for `angle_unit="deg"`); default all.
    decoder : {"fast", "generic"}
        JointState decoding path for bags; "generic" uses the schema-driven decoder for every
        message (the reference for tests and the benchmark).
    limits : (lower, upper) arrays, each shape (n,), optional
        Joint position limits (`position_limits(model)`); see `iter_log_chunks`.
    require_effort : bool
        Fail when the log has no efforts; see `iter_log_chunks`.

    Returns
    -------
    Log
        Times int64 ns strictly increasing; `meta["ingest"]` says how it was read.

    Raises
    ------
    LogFormatError
        The file cannot be read or mapped (missing column, non-numeric cell, unknown joints,
        truncated/corrupted bag, wrong topic, ...).
    SignalError
        Time going backwards or repeated (CSV), masked holes longer than allowed, absurd values
        (|x| > `MAX_ABS_VALUE`), positions far outside `limits`.
    """
    config = config or IngestConfig()
    stream = _open_stream(path, tuple(joint_names), config, None, revolute, limits, require_effort, decoder)
    pieces = [config.to_torque(piece) for piece in stream]
    if not pieces:
        raise LogFormatError("no usable samples", path=path)
    return concat_logs(pieces, stream.meta)
