"""How a log is read: `IngestConfig` (the column mapping, units, checks) and its vocabularies."""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
from dynid.pipeline.common.suggest import did_you_mean
from dynid.pipeline.errors import LogFormatError
from dynid.pipeline.logs.joint_map import JointMap, parse_pairs
from dynid.pipeline.logs.log import EffortKind, Log
from dynid.pipeline.logs.windows import WindowSpec, parse_windows

TIME_UNITS: dict[str, int] = {"s": 1_000_000_000, "ms": 1_000_000, "us": 1_000, "ns": 1}
"""Nanoseconds per unit of a time column."""

ANGLE_UNITS = ("rad", "deg")
DECIMAL_MARKS = (".", ",")
"""Decimal marks of CSV numbers (a German Excel export writes 1,5 and separates cells with ';')."""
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
        What the effort channel holds (UR's ROS 2 driver: motor current with
        use_currents_as_efforts, else torque with gravity removed). None: what the file says
        (canonical sidecar / dynid MCAP metadata), else torque.
    max_masked_gap_s : float or None
        Longest hole (s) that masked samples may leave; None: max(20 ms, 3 sampling periods).
    torque_constants : str, tuple of float, or None
        Joint-side torque per unit of current (k_t·n_r, N·m/A), one per joint or one for all,
        as a tuple or a comma-separated string. When given, the effort channel is read as motor
        current and converted to joint torque (τ = k·i), so the log can be identified.
    check_limits : bool
        Refuse positions far outside the robot's joint limits when the reader is given them
        (see `LimitChecker`); False skips the check (a robot file with wrong limits).
    window, window_abs : tuple of str
        Time windows ``T0:T1`` to keep, in seconds from the log's first sample (`window`) or of
        the log's own clock (`window_abs`); see `pipeline/logs/windows.py`. Empty: the whole log.
    columns : tuple of str or None
        Column names of a CSV without a header row, in file order (a comma-separated string, or
        ``@FILE`` naming a text file with the names separated by commas or newlines).
    position_field, velocity_field, effort_field, name_field : str or None
        Dotted paths into the messages of a bag topic of any type (``feedback.positions``,
        ``measured_joint_state.effort``); for ``control_msgs/msg/DynamicJointState`` the name
        of an interface (``position``, ``current``). See `pipeline/logs/fields.py`.
    joint_map : tuple of str
        ``FROM=TO`` pairs from the log's joint names to the robot's (``fer_joint{i}=panda_joint{i}``),
        for bags and CSV ``{joint}`` patterns; see `pipeline/logs/joint_map.py`. Empty: the
        log uses the robot's names.
    decimal : {".", ","}
        Decimal mark of a CSV's numbers; with ``","`` the delimiter is sniffed among ``;``, tab
        and whitespace.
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
    window: tuple[str, ...] = ()
    window_abs: tuple[str, ...] = ()
    columns: tuple[str, ...] | None = None
    position_field: str | None = None
    velocity_field: str | None = None
    effort_field: str | None = None
    name_field: str | None = None
    joint_map: tuple[str, ...] = ()
    decimal: str = "."

    def __post_init__(self) -> None:
        object.__setattr__(self, "joint_map", parse_pairs(self.joint_map))
        if self.decimal not in DECIMAL_MARKS:
            raise ValueError(f"decimal must be '.' or ',', not {self.decimal!r}")
        for name in ("window", "window_abs"):
            value = getattr(self, name)
            items = (value,) if isinstance(value, str) else tuple(value or ())
            if not all(isinstance(v, str) for v in items):
                raise ValueError(f"{name} must be START:END strings, not {value!r}")
            object.__setattr__(self, name, items)
        parse_windows(self.window, self.window_abs)  # raises ValueError on a bad spelling
        if self.columns is not None:
            object.__setattr__(self, "columns", parse_columns(self.columns))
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
            "position_field",
            "velocity_field",
            "effort_field",
            "name_field",
        ):
            value = getattr(self, name)
            if value is not None and not isinstance(value, str):
                raise ValueError(f"{name} must be a string, not {value!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON/TOML-able) of every field, for model.json and sidecars."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, object], *, source: str | Path | None = None) -> IngestConfig:
        """Build from a dict (keys as the fields; `-` may replace `_`).

        Raises
        ------
        LogFormatError
            Unknown keys or invalid values; the message names `source` when given.
        """
        fields = {f.name for f in dataclasses.fields(cls)}
        # Parsed values as they came: `__post_init__` checks each one.
        norm: dict[str, Any] = {str(k).replace("-", "_"): v for k, v in data.items()}
        unknown = sorted(set(norm) - fields)
        if unknown:
            suggestions = "; ".join(filter(None, (did_you_mean(key, fields) for key in unknown)))
            raise LogFormatError(
                f"unknown ingest setting(s) {', '.join(unknown)}",
                path=source,
                hint=(suggestions[:1].upper() + suggestions[1:])
                or f"Known settings: {', '.join(sorted(fields))}",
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
    def windows(self) -> tuple[WindowSpec, ...]:
        """The parsed time windows (relative first); empty: the whole log."""
        return parse_windows(self.window, self.window_abs)

    def per_window(self) -> list[IngestConfig]:
        """One config per window (itself when there is at most one): each window is a segment."""
        if len(self.window) + len(self.window_abs) <= 1:
            return [self]
        return [dataclasses.replace(self, window=(w,), window_abs=()) for w in self.window] + [
            dataclasses.replace(self, window=(), window_abs=(w,)) for w in self.window_abs
        ]

    @property
    def joint_mapping(self) -> JointMap:
        """The log's joint names ↔ the robot's (`joint_map`)."""
        return JointMap(self.joint_map)

    @property
    def field_paths(self) -> dict[str, str]:
        """The message field paths given ({"position": ..., ...}), empty for JointState topics."""
        out = {}
        for sig in ("position", "velocity", "effort", "name"):
            value = getattr(self, f"{sig}_field")
            if value is not None and value.strip():
                out[sig] = value.strip()
        return out


def parse_columns(value: object) -> tuple[str, ...]:
    """Column names from ``a,b,c``, ``@FILE`` (names separated by commas or newlines) or a list.

    Raises
    ------
    ValueError
        No names, an empty or repeated name, or an unreadable ``@FILE``.
    """
    if isinstance(value, str):
        text = value.strip()
        if text.startswith("@"):
            where = Path(text[1:]).expanduser()
            try:
                text = where.read_text(encoding="utf-8-sig")
            except OSError as exc:
                raise ValueError(f"columns file {where}: cannot read it ({exc.strerror})") from None
            except UnicodeDecodeError:
                raise ValueError(f"columns file {where}: not UTF-8 text") from None
        items = [v.strip() for v in text.replace("\r", "\n").replace("\n", ",").split(",")]
        while items and items[-1] == "":
            items.pop()
    elif isinstance(value, list | tuple):
        items = [str(v).strip() for v in value]
    else:
        raise ValueError(f"columns must be names separated by commas, not {value!r}")
    if not items:
        raise ValueError("columns: no column names given")
    if any(not v for v in items):
        raise ValueError("columns: an empty column name (two commas in a row?)")
    dup = sorted(name for name, count in Counter(items).items() if count > 1)
    if dup:
        raise ValueError(f"columns: repeated name(s) {', '.join(dup)}")
    return tuple(items)


def _parse_constants(value: object) -> tuple[float, ...]:
    items = value.split(",") if isinstance(value, str) else value
    try:
        # A TOML/JSON value just parsed: a non-iterable raises TypeError, reported below.
        gains = tuple(float(v) for v in cast("Iterable[str | float]", items))
    except (TypeError, ValueError):
        raise ValueError(f"torque_constants must be numbers separated by commas, not {value!r}") from None
    if not gains or not all(np.isfinite(g) and g > 0 for g in gains):
        raise ValueError(f"torque_constants must be positive numbers, not {value!r}")
    return gains
