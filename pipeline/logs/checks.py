"""Checks and conversions every log reader shares: masking, angle units, magnitudes, joint limits."""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from dynid.pipeline.errors import LogFormatError, SignalError
from dynid.pipeline.logs.log import Log
from dynid.pipeline.model.robot import RobotModel

logger = logging.getLogger("dynid.ingest")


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

    def _forget_last_kept(self) -> None:
        """The reader skips rows (before a time window): no masked hole spans the skip."""
        self._last_kept_t = None
        self._last_kept_row = None
        self._pending = 0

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


def revolute_mask(joint_names: Sequence[str], revolute: Sequence[bool] | np.ndarray | None) -> np.ndarray:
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


def position_limits(model: RobotModel) -> tuple[np.ndarray, np.ndarray]:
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
        limits: tuple[np.ndarray, np.ndarray],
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
            hint=hint + " (--no-check-positions skips this check)",
        )

    def finish(self, warnings: list[str]) -> None:
        """Warn about the joints with a few far-out samples (an error was raised for more)."""
        for j in np.flatnonzero(self.count):
            first = self.first[j]
            assert first is not None
            log_warning(
                warnings,
                f"{self.path}: {self.count[j]} sample(s) of {self.labels[j]} outside "
                f"{self._limits_text(int(j))} (e.g. {first[0]:.6g} at {first[1]}); kept",
            )


def check_positions_within_limits(
    log: Log, model: RobotModel, *, path: str | Path | None = None
) -> list[str]:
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
