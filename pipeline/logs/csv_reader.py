"""Read CSV logs of any layout, mapped onto the robot's joints with column patterns.

A pattern names one column per joint through ``{i}`` (1-based index), ``{i0}`` (0-based) or
``{joint}`` (joint name): ``q{i}`` → q1, q2, …; ``actual_q_{i0}`` → actual_q_0, …. Without a
pattern, the usual layouts are tried (canonical `q_{joint}` first); exactly one must match all
joints. The delimiter is sniffed from the header (UR's RTDE client writes spaces).

Strictness: a CSV is a controller's own record, so time going backwards or a repeated time stamp
is an error naming the row (unlike bags, whose receive order is legitimately jittered). Empty or
NaN cells mask their sample (see `pipeline/logs/ingest.py`).

A time window skips the rows before it where the file allows (`csv_seek.py`): after the first
rows, the read goes on from a line found by bisection on byte offsets, a second before the window.
"""

from __future__ import annotations

import logging
import re
import sys
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from dynid.pipeline.common.progress import track
from dynid.pipeline.common.suggest import did_you_mean
from dynid.pipeline.errors import LogFormatError, SignalError
from dynid.pipeline.logs import arrow_csv
from dynid.pipeline.logs.arrow_csv import ColumnBlock
from dynid.pipeline.logs.checks import (
    LimitChecker,
    MaskTracker,
    check_magnitudes,
    convert_angles,
    log_warning,
    revolute_mask,
)
from dynid.pipeline.logs.config import DISABLED, TIME_UNITS, IngestConfig
from dynid.pipeline.logs.csv_seek import _seek_offset, _seekable, _TimeProbe
from dynid.pipeline.logs.log import EffortKind, Log, LogStream, read_sidecar, resolve_effort_kind
from dynid.pipeline.logs.timeunits import infer_time_unit
from dynid.pipeline.logs.windows import WindowSpec, _seek_target_ns

if TYPE_CHECKING:
    import pandas as pd

TIME_CANDIDATES = (
    "t",
    "time",
    "timestamp",
    "t_s",
    "time_s",
    "t_ns",
    "stamp_ns",
    "time_ns",
    "timestamp_ns",
    "t_us",
    "t_ms",
    "stamp",
)
SIGNAL_CANDIDATES: dict[str, tuple[str, ...]] = {
    "position": (
        "q_{joint}",
        "q{i}",
        "q_{i}",
        "q_{i0}",
        "actual_q_{i0}",
        "pos_{joint}",
        "position_{joint}",
        "{joint}/position",
        "{joint}_position",
        "{joint}_pos",
    ),
    "velocity": (
        "qd_{joint}",
        "dq{i}",
        "dq_{i}",
        "qd_{i}",
        "qd_{i0}",
        "dq_{i0}",
        "actual_qd_{i0}",
        "vel_{joint}",
        "velocity_{joint}",
        "{joint}/velocity",
        "{joint}_velocity",
        "{joint}_vel",
    ),
    "acceleration": (
        "qdd_{joint}",
        "ddq{i}",
        "ddq_{i}",
        "qdd_{i}",
        "qdd_{i0}",
        "acc_{joint}",
        "{joint}/acceleration",
    ),
    "effort": (
        "tau_{joint}",
        "tau{i}",
        "tau_{i}",
        "tau_{i0}",
        "effort_{joint}",
        "eff_{joint}",
        "{joint}/effort",
        "{joint}_effort",
        "torque_{joint}",
    ),
}
"""Layouts tried, in order, for a signal without a pattern (UR current/torque columns are never
guessed: say `--effort actual_current_{i0} --effort-kind current` or `target_moment_{i0}`)."""

_PLACEHOLDER = re.compile(r"\{(i|i0|joint)\}")
_DELIMITER_WORDS = {"comma": ",", "semicolon": ";", "tab": "\t", "space": " ", "whitespace": " "}
_SIGNALS = ("position", "velocity", "acceleration", "effort")


def expand_pattern(pattern: str, joint_names: Sequence[str], path: str | Path | None = None) -> list[str]:
    """Column names of a pattern for each joint. Raises LogFormatError without a placeholder."""
    if not _PLACEHOLDER.search(pattern):
        raise LogFormatError(
            f"column pattern {pattern!r} has no {{i}}, {{i0}} or {{joint}} placeholder",
            path=path,
            hint="Write e.g. 'q{i}' for q1, q2, ... or 'pos_{joint}'",
        )
    return [
        pattern.replace("{i0}", str(k)).replace("{i}", str(k + 1)).replace("{joint}", name)
        for k, name in enumerate(joint_names)
    ]


def _short_list(items: Sequence[str], limit: int = 12) -> str:
    shown = ", ".join(items[:limit])
    return shown + (f", … ({len(items)} in all)" if len(items) > limit else "")


def _sniff_delimiter(path: Path, config_delim: str | None, decimal: str = ".") -> tuple[str, str]:
    """(pandas sep, description); with decimal commas, a comma is never the delimiter."""
    if config_delim is not None:
        word = _DELIMITER_WORDS.get(config_delim.lower(), config_delim)
        if word == " ":
            return r"\s+", "whitespace"
        if config_delim in ("\\t", "tab"):
            return "\t", "tab"
        return word, repr(word)
    try:
        with open(path, encoding="utf-8-sig", errors="replace") as fh:
            header = fh.readline()
            second = fh.readline()
    except OSError as exc:
        raise LogFormatError(f"cannot read the file ({exc.strerror})", path=path) from None
    if not header.strip():
        raise LogFormatError("the file is empty (no header line)", path=path)
    for sep, name in ((",", "','"), ("\t", "tab"), (";", "';'")):
        if sep == decimal:
            continue
        if sep in header and (not second.strip() or sep in second):
            return sep, name
    if len(header.split()) > 1:
        return r"\s+", "whitespace"
    return ",", "','"


class _Mapping:
    """The columns a CSV's header provides for the robot's joints."""

    def __init__(
        self,
        path: Path,
        columns: list[str],
        joint_names: tuple[str, ...],
        config: IngestConfig,
        header: list[str] | None = None,
    ) -> None:
        self.path = path
        self.raw = {c.strip(): c for c in columns}
        # pandas renames a repeated name ("q1", "q1.1"): duplicates are found in the header as written.
        stripped = [c.strip() for c in (columns if header is None else header)]
        self.duplicates = {c for c, count in Counter(stripped).items() if count > 1}
        self.joint_names = joint_names
        self.log_names = self._log_names(config, joint_names)
        self.time_col, self.time_unit_hint = self._time(config)
        self.signals: dict[str, list[str] | None] = {}
        self.patterns: dict[str, str | None] = {}
        for sig in _SIGNALS:
            pattern, cols = self._signal(sig, getattr(config, sig))
            self.signals[sig] = cols
            self.patterns[sig] = pattern
        used = [self.time_col] + [c for cols in self.signals.values() if cols for c in cols]
        clash = sorted(set(used) & self.duplicates)
        if clash:
            raise LogFormatError(
                f"column(s) {', '.join(clash)} appear more than once in the header",
                path=path,
                hint="Rename or delete the repeated column(s): dynid does not guess which one is meant",
            )

    def _time(self, config: IngestConfig) -> tuple[str, str | None]:
        if config.time is not None:
            if config.time not in self.raw:
                suggestion = did_you_mean(config.time, self.raw)
                raise LogFormatError(
                    f"missing time column {config.time!r}",
                    path=self.path,
                    hint=(suggestion[:1].upper() + suggestion[1:] + " " if suggestion else "")
                    + f"The header has: {_short_list(list(self.raw))}",
                )
            return config.time, None
        lower = {c.lower(): c for c in self.raw}
        for cand in TIME_CANDIDATES:
            if cand in self.raw:
                return cand, None
            if cand in lower:
                return lower[cand], None
        raise LogFormatError(
            "no time column (tried " + ", ".join(TIME_CANDIDATES[:6]) + ", …)",
            path=self.path,
            hint=f"Name it with --time COL; the header has: {_short_list(list(self.raw))}",
        )

    def _log_names(self, config: IngestConfig, joint_names: tuple[str, ...]) -> tuple[str, ...]:
        """{joint} in a pattern is the log's spelling of each robot joint (--joint-map), unless no
        column names a mapped joint: a canonical file written by dynid (q_<robot joint>) read with the
        lab's config keeps the robot's names."""
        mapped = config.joint_mapping.log_names(joint_names)
        renamed = [m for m, j in zip(mapped, joint_names, strict=True) if m != j]
        if renamed and not any(name in column for name in renamed for column in self.raw):
            return joint_names
        return mapped

    def _pattern_hint(self, sig: str, pattern: str, first_missing: str) -> str:
        """'Did you mean' for a pattern that matches no column: a usual layout the header has, else
        the column nearest to the first one missing."""
        for cand in SIGNAL_CANDIDATES[sig]:
            if all(c in self.raw for c in expand_pattern(cand, self.log_names)):
                return f"Did you mean --{sig} {cand!r}? "
        suggestion = did_you_mean(first_missing, self.raw)
        return f"For {first_missing!r}, {suggestion} " if suggestion else ""

    def _signal(self, sig: str, pattern: str | None) -> tuple[str | None, list[str] | None]:
        if pattern is not None:
            if pattern.strip().lower() in ("", DISABLED):
                return None, None
            cols = expand_pattern(pattern, self.log_names, self.path)
            missing = [c for c in cols if c not in self.raw]
            if missing:
                raise LogFormatError(
                    f"missing column(s) {_short_list(missing, 6)} for the {sig} pattern {pattern!r} "
                    f"(robot joints {_short_list(list(self.joint_names), 6)})",
                    path=self.path,
                    hint=self._pattern_hint(sig, pattern, missing[0])
                    + f"Check the pattern; the header has: {_short_list(list(self.raw))}",
                )
            return pattern, cols
        full, partial = [], []
        for cand in SIGNAL_CANDIDATES[sig]:
            cols = expand_pattern(cand, self.log_names)
            present = [c in self.raw for c in cols]
            if all(present):
                full.append((cand, cols))
            elif any(present):
                partial.append((cand, cols, present))
        distinct = {tuple(c) for _, c in full}
        if len(distinct) > 1:
            raise LogFormatError(
                f"ambiguous {sig} columns: patterns {', '.join(repr(p) for p, _ in full)} all match",
                path=self.path,
                hint=f"Choose one with --{sig} PATTERN",
            )
        if full:
            return full[0][0], full[0][1]
        if sig == "position":
            if partial:
                cand, cols, present = partial[0]
                missing = [j for j, ok in zip(self.joint_names, present, strict=True) if not ok]
                raise LogFormatError(
                    f"no position column for robot joint(s) {_short_list(missing, 6)} "
                    f"(pattern {cand!r} matches only {sum(present)} of {len(cols)} joints)",
                    path=self.path,
                    hint=f"The log has {sum(present)} joints and the robot file {len(cols)}: use the robot "
                    "file the log was recorded with, or map columns with --position PATTERN",
                )
            found = sorted(c[2:] for c in self.raw if c.startswith("q_"))
            extra = f"; the file's q_ columns name joints {_short_list(found, 6)}" if found else ""
            raise LogFormatError(
                f"no position columns for the robot's joints {_short_list(list(self.joint_names), 6)}{extra}",
                path=self.path,
                hint="Use the robot file this log was recorded with, or map columns with --position PATTERN",
            )
        return None, None


def _numeric(frame: pd.DataFrame | ColumnBlock, col: str, row0: int, path: Path) -> np.ndarray:
    """A column as a numpy array; a non-numeric cell raises LogFormatError naming it."""
    if isinstance(frame, ColumnBlock):
        return frame.columns[col]  # pyarrow converted every cell (else pandas reads the chunk)
    import pandas as pd

    series = frame[col]
    if pd.api.types.is_numeric_dtype(series.dtype) and not pd.api.types.is_bool_dtype(series.dtype):
        return series.to_numpy()
    coerced = pd.to_numeric(series, errors="coerce")
    text = series.astype("string").str.strip()
    bad = coerced.isna().to_numpy() & series.notna().to_numpy() & (text.fillna("") != "").to_numpy()
    if bad.any():
        k = int(np.argmax(bad))
        raise LogFormatError(
            f"non-numeric value {str(series.iloc[k])[:40]!r} in column {col.strip()!r} "
            f"at data row {row0 + k + 1}",
            path=path,
            hint=_DECIMAL_COMMA_HINT
            if _DECIMAL_COMMA.match(str(series.iloc[k]).strip())
            else "Fix or delete that cell (empty cells are allowed and mask the sample)",
        )
    return coerced.to_numpy(dtype=np.float64, na_value=np.nan)


_DECIMAL_COMMA = re.compile(r"^[-+]?\d*,\d+([eE][-+]?\d+)?$")
_DECIMAL_COMMA_HINT = (
    "Numbers with decimal commas? Read them with --decimal , (cells separated by ';' or tabs)"
)


class _TimeConverter:
    """Time column → int64 ns, exact for integers; floats relative to the first value."""

    def __init__(self, unit: str | None, hint_col: str, path: Path | None = None) -> None:
        self.unit = unit
        self.hint_col = hint_col
        self.path = path
        self.base_ns: int | None = None
        self.first: float | None = None
        self.inferred: str | None = None

    def resolve(self, values: np.ndarray) -> str:
        if self.unit is None:
            name = self.hint_col.lower()
            for suffix, unit in (("_ns", "ns"), ("_us", "us"), ("_ms", "ms"), ("_s", "s")):
                if name.endswith(suffix):
                    self.unit = unit
                    break
            else:
                self.unit, self.inferred = infer_time_unit(values, self.hint_col, self.path)
        return self.unit

    def __call__(self, values: np.ndarray) -> np.ndarray:
        unit = self.resolve(values)
        scale = TIME_UNITS[unit]
        if values.dtype.kind in "iu":
            if self.first is None:
                return values.astype(np.int64) * np.int64(scale)
            # A float time axis (or a canonical file's relative t) whose chunk happens to hold only
            # integral values (pandas types each chunk on its own): stay on the relative axis.
            values = values.astype(np.float64)
        if self.first is None:
            self.first = float(values[0])
            self.base_ns = round(self.first * scale)
        assert self.base_ns is not None
        # Relative to the first value: keeps ns resolution for epoch-second floats.
        return self.base_ns + np.rint((values - self.first) * scale).astype(np.int64)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def check_headerless(path: Path, first_row: list[str] | None, columns: list[str]) -> None:
    """Refuse --columns for a file that has a header, or whose rows have another field count."""
    if first_row is None:
        raise LogFormatError("the file is empty", path=path)
    if not all(_is_number(c) or not c.strip() for c in first_row):
        raise LogFormatError(
            f"--columns is for files without a header, but the first line holds names "
            f"({', '.join(c.strip() for c in first_row[:3])}, …)",
            path=path,
            hint="Drop --columns: the header names the columns",
        )
    if len(first_row) != len(columns):
        raise LogFormatError(
            f"--columns names {len(columns)} columns but the rows have {len(first_row)} fields",
            path=path,
            hint="Give one name per column, in file order",
        )


_SIDECAR_RESERVED = ("joint_names", "effort_kind", "source", "t0_ns")


def _first_line_cells(path: Path, read_kw: dict[str, Any]) -> list[str] | None:
    """The cells of the file's first line as written (None when it does not parse)."""
    import pandas as pd

    try:
        written = pd.read_csv(path, header=None, nrows=1, dtype=str, keep_default_na=False, **read_kw)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, ValueError):
        return None
    return [str(c) for c in written.iloc[0].tolist()] if written.shape[0] else None


def _header_mapping(
    path: Path, joint_names: tuple[str, ...], config: IngestConfig, read_kw: dict[str, Any]
) -> tuple[_Mapping, dict[str, Any], list[str] | None]:
    """The mapping of the header (or of ``--columns`` for a headerless file) onto the joints, the
    pandas options that read the data rows, and the header when pyarrow reads them (`arrow_csv`)."""
    sep, decimal = read_kw["sep"], read_kw["decimal"]
    plain = None if config.columns is not None else arrow_csv.plain_header(path, sep, decimal)
    if plain is not None and not all(_is_number(c) for c in plain):
        return _Mapping(path, plain, joint_names, config, header=plain), read_kw, plain
    import pandas as pd

    names = _first_line_cells(path, read_kw)
    if config.columns is not None:
        columns = list(config.columns)
        check_headerless(path, names, columns)
        headerless = {**read_kw, "header": None, "names": columns}
        return _Mapping(path, columns, joint_names, config), headerless, None
    try:
        header = pd.read_csv(path, nrows=0, **read_kw)
    except pd.errors.EmptyDataError:
        raise LogFormatError("the file is empty (no header line)", path=path) from None
    except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as exc:
        raise LogFormatError(f"cannot parse the CSV header ({str(exc).splitlines()[0]})", path=path) from None
    if names and all(_is_number(c) for c in names):
        raise LogFormatError(
            f"the first line holds numbers ({', '.join(n.strip() for n in names[:3])}, …), not column "
            "names: the file has no header row",
            path=path,
            hint="Name the columns with --columns NAME,NAME,... (or --columns @FILE), e.g. "
            "--columns t,q1,q2,...,tau1,tau2,...",
        )
    return _Mapping(path, list(header.columns), joint_names, config, header=names), read_kw, None


def _time_converter(
    path: Path, mapping: _Mapping, config: IngestConfig, sidecar: dict[str, Any]
) -> tuple[_TimeConverter, int]:
    """The time converter of the file and the zero of its own time axis (see
    `log.log_time_origin_ns`)."""
    t0_side = sidecar.get("t0_ns") if isinstance(sidecar.get("t0_ns"), int) else None
    time_conv = _TimeConverter(config.time_unit, mapping.time_col, path)
    if t0_side is not None and mapping.time_col == "t" and config.time_unit in (None, "s"):
        # Canonical file: `t` is relative to the sidecar's t0 (see logdata.write_log_csv).
        time_conv.unit = "s"
        time_conv.first = 0.0
        time_conv.base_ns = t0_side
        return time_conv, t0_side
    return time_conv, 0


def _csv_ingest_record(
    path: Path,
    sep_name: str,
    mapping: _Mapping,
    config: IngestConfig,
    kind: EffortKind,
    t_origin_ns: int,
    sidecar: dict[str, Any],
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The ingest record of a CSV read and the log's meta that holds it.

    The record is filled in further as the rows are read (`_CsvChunks`): the time unit, the
    counts and the warnings (its ``warnings`` list is the one the reader appends to).
    """
    record: dict[str, Any] = {
        "format": "csv",
        "path": str(path),
        "delimiter": sep_name,
        "columns": list(config.columns) if config.columns is not None else None,
        "time": mapping.time_col,
        "patterns": dict(mapping.patterns),
        "effort_kind": kind.value,
        "angle_unit": config.angle_unit,
        "config": config.to_dict(),
        "warnings": [],
        # The zero of the file's own time axis (see `log.log_time_origin_ns`).
        "t_origin_ns": t_origin_ns,
    }
    meta: dict[str, Any] = {k: v for k, v in sidecar.items() if k not in _SIDECAR_RESERVED}
    if "ingest" in meta:
        meta["read"] = record  # keep the first ingest's record (the vendor mapping); this is a re-read
    else:
        meta["ingest"] = record
    return record, meta


@dataclass(frozen=True)
class _CsvPlan:
    """What to read from a CSV: its columns mapped onto the joints, how, and what the pieces carry."""

    path: Path
    joint_names: tuple[str, ...]
    config: IngestConfig
    mapping: _Mapping
    read_kw: dict[str, Any]
    revolute: np.ndarray
    kind: EffortKind
    source: str
    meta: dict[str, Any]
    refuse_missing: bool
    arrow_header: list[str] | None = None
    """The header as written when pyarrow reads the rows (`arrow_csv`), else None."""

    @property
    def usecols(self) -> list[str]:
        raw = self.mapping.raw
        return [raw[self.mapping.time_col]] + [
            raw[c] for cols in self.mapping.signals.values() if cols for c in cols
        ]


class _CsvChunks:
    """The chunks of a CSV, in file order → checked, masked `Log` pieces; then the closing checks.

    Holds what runs across chunks: the last time stamp, the row count, the mask tracker and the
    limit checker, and the ingest record it fills in.
    """

    def __init__(
        self,
        plan: _CsvPlan,
        time_conv: _TimeConverter,
        record: dict[str, Any],
        limits: tuple[np.ndarray, np.ndarray] | None,
    ) -> None:
        self.plan = plan
        self.time_conv = time_conv
        self.record = record
        self.warnings: list[str] = record["warnings"]
        config = plan.config
        self.tracker = MaskTracker(plan.path, config.max_masked_gap_s, what="samples")
        position_cols = plan.mapping.signals["position"]
        assert position_cols is not None
        self.limit_checker = (
            LimitChecker(
                plan.path,
                limits,
                plan.joint_names,
                [f"column {c!r}" for c in position_cols],
                plan.revolute,
                config.angle_unit,
            )
            if limits is not None and config.check_limits
            else None
        )
        self.last_t: int | None = None
        self.row0 = 0
        self.skipped_at: int | None = None  # rows read when the reader skipped ahead
        self.resume_ns: int | None = None  # the first time read after the skip

    def skip(self) -> None:
        """The reader skips rows before a window: a masked run is not bridged across the skip,
        and the counts of the record are those of the rows read (see `finish`)."""
        self.tracker._forget_last_kept()
        self.skipped_at = self.tracker.n_seen

    def piece(self, frame: pd.DataFrame | ColumnBlock) -> Log | None:
        """One chunk's piece (None when no row of it is kept)."""
        plan = self.plan
        if isinstance(frame, ColumnBlock):
            m = frame.n_rows
        else:
            frame = frame.rename(columns=lambda c: str(c).strip())
            m = frame.shape[0]
        if m == 0:
            return None
        row0 = self.row0
        t_ns = self._times(frame)
        arrays = self._arrays(frame)

        def data_row(k: int, first: int = row0 + 1) -> str:
            return f"data row {first + k}"

        for sig, cols in plan.mapping.signals.items():
            values = arrays[sig]
            if cols is not None and values is not None:
                check_magnitudes(plan.path, values, [f"column {c!r}" for c in cols], data_row)
        keep = self._complete_rows(arrays, m, data_row)
        idx = self.tracker.select(t_ns, keep, rows=np.arange(row0 + 1, row0 + m + 1))
        self.row0 += m
        if idx.shape[0] == 0:
            return None
        sel = {k: (None if v is None else np.ascontiguousarray(v[idx])) for k, v in arrays.items()}
        position = sel["position"]
        assert position is not None
        if self.limit_checker is not None:

            def where(k: int, idx: np.ndarray = idx) -> str:
                return data_row(int(idx[k]))

            self.limit_checker.check(position, where)
        return Log(
            t_ns=t_ns[idx],
            joint_names=plan.joint_names,
            position=position,
            velocity=sel["velocity"],
            acceleration=sel["acceleration"],
            effort=sel["effort"],
            effort_kind=plan.kind,
            source=plan.source,
        )

    def _times(self, frame: pd.DataFrame | ColumnBlock) -> np.ndarray:
        """The chunk's time column in int64 ns, checked finite and strictly increasing."""
        path, time_col, time_conv = self.plan.path, self.plan.mapping.time_col, self.time_conv
        t_raw = _numeric(frame, time_col, self.row0, path)
        if t_raw.dtype.kind == "f" and not np.all(np.isfinite(t_raw)):
            k = int(np.argmax(~np.isfinite(t_raw)))
            raise LogFormatError(
                f"empty or non-finite time in column {time_col!r} at data row {self.row0 + k + 1}", path=path
            )
        if time_conv.unit is None:
            self.record["time_unit"] = time_conv.resolve(t_raw)
            if time_conv.inferred:
                self.record["time_unit_inferred"] = time_conv.inferred
                log_warning(
                    self.warnings,
                    f"{path}: time column {time_col!r} read as {time_conv.unit} "
                    f"({time_conv.inferred}); say --time-unit if that is wrong",
                )
        t_ns = time_conv(t_raw)
        self.record["time_unit"] = time_conv.unit
        if self.skipped_at is not None and self.resume_ns is None:
            self.resume_ns = int(t_ns[0])
        self._check_order(t_ns)
        self.last_t = int(t_ns[-1])
        return t_ns

    def _check_order(self, t_ns: np.ndarray) -> None:
        """Raise naming the rows where time repeats or goes backwards (across chunks too)."""
        last_t, row0, path = self.last_t, self.row0, self.plan.path
        full = t_ns if last_t is None else np.concatenate(([last_t], t_ns))
        d = np.diff(full)
        if not (d.shape[0] and d.min() <= 0):
            return
        k = int(np.argmax(d <= 0))
        row = row0 + k + (1 if last_t is None else 0)
        t_prev, t_next = full[k], full[k + 1]
        rel = self.tracker.t_first or int(t_ns[0])
        if t_next == t_prev:
            raise SignalError(
                f"duplicated time stamp t = {(t_next - rel) * 1e-9:.9g} s at data rows {row} and {row + 1}",
                path=path,
                hint="Remove the repeated rows (each sample needs its own time)",
            )
        raise SignalError(
            f"time goes backwards at data row {row + 1} "
            f"({(t_prev - rel) * 1e-9:.9g} s → {(t_next - rel) * 1e-9:.9g} s)",
            path=path,
            hint="Sort the rows by time or check the time column and --time-unit",
        )

    def _arrays(self, frame: pd.DataFrame | ColumnBlock) -> dict[str, np.ndarray | None]:
        """The chunk's signals as float64 (n_rows, n_joints) arrays in radians (None when absent)."""
        plan = self.plan
        arrays: dict[str, np.ndarray | None] = {}
        for sig, cols in plan.mapping.signals.items():
            if cols is None:
                arrays[sig] = None
                continue
            arrays[sig] = np.column_stack([_numeric(frame, c, self.row0, plan.path) for c in cols]).astype(
                np.float64, copy=True
            )
        convert_angles(
            [arrays["position"], arrays["velocity"], arrays["acceleration"]],
            plan.revolute,
            plan.config.angle_unit,
        )
        return arrays

    def _complete_rows(
        self, arrays: dict[str, np.ndarray | None], m: int, data_row: Callable[[int], str]
    ) -> np.ndarray:
        """Rows whose used cells are all finite (with `refuse_missing`, any other is an error)."""
        keep = np.ones(m, dtype=bool)
        for sig, arr in arrays.items():
            if arr is None:
                continue
            finite = np.isfinite(arr)
            if self.plan.refuse_missing and not finite.all():
                row, col = np.argwhere(~finite)[0]
                cols = self.plan.mapping.signals[sig]
                assert cols is not None
                raise LogFormatError(
                    f"empty or non-finite value in column {cols[col]} at {data_row(int(row))}",
                    path=self.plan.path,
                    hint="A trajectory must be complete: regenerate it",
                )
            keep &= finite.all(axis=1)
        return keep

    def finish(self) -> None:
        """After the last chunk: counts into the record, the closing warnings and refusals."""
        path, warnings = self.plan.path, self.warnings
        summary = self.tracker.summary()
        self.record.update(summary)
        if self.skipped_at is not None:
            # The rows before the window were not read: the counts above are of the rows read,
            # from this time on.
            self.record["skipped_to_ns"] = self.resume_ns
        if self.limit_checker is not None:
            self.limit_checker.finish(warnings)
        if summary["n_read"] == 0:
            raise LogFormatError("the file has a header but no data rows", path=path)
        if summary["n_kept"] == 0:
            raise LogFormatError(
                "every row has an empty or NaN cell in a used column",
                path=path,
                hint="Skip a signal that is never filled with e.g. --velocity none",
            )
        if summary["n_masked"]:
            log_warning(
                warnings,
                f"{path}: dropped {summary['n_masked']} of {summary['n_read']} rows with empty or NaN cells",
            )
        t_first, last_t, n_rows = self.tracker.t_first, self.last_t, summary["n_read"]
        if self.skipped_at is not None:
            t_first, n_rows = self.resume_ns, n_rows - self.skipped_at
        if self.time_conv.unit == "s" and t_first is not None and last_t is not None and n_rows > 1:
            period = (last_t - t_first) / max(n_rows - 1, 1) * 1e-9
            if not 1e-5 <= period <= 1.0:
                log_warning(
                    warnings,
                    f"{path}: mean sampling period {period:.3g} s looks implausible; check --time-unit",
                )


def _csv_frames(plan: _CsvPlan, chunk_rows: int | None) -> Iterable[pd.DataFrame | ColumnBlock]:
    """The file's rows as data frames from its start: one, or of `chunk_rows` rows each."""
    if plan.arrow_header is not None:
        return _arrow_frames(plan, plan.arrow_header, chunk_rows)
    return _pandas_frames(plan, chunk_rows)


def _pandas_frames(plan: _CsvPlan, chunk_rows: int | None, skip: int = 0) -> Iterable[pd.DataFrame]:
    """pandas' frames of the rows after the first `skip` data rows."""
    import pandas as pd

    kw: dict[str, Any] = {**plan.read_kw, "usecols": plan.usecols}
    if skip:
        kw["skiprows"] = range(1, skip + 1)
    if chunk_rows is None:
        return [pd.read_csv(plan.path, **kw)]
    return pd.read_csv(plan.path, chunksize=chunk_rows, **kw)


def _arrow_frames(
    plan: _CsvPlan, header: list[str], chunk_rows: int | None
) -> Iterator[pd.DataFrame | ColumnBlock]:
    """pyarrow's blocks while it converts every cell, then pandas' frames of the rows left."""
    done = 0
    try:
        for block in arrow_csv.blocks(plan.path, header, plan.usecols, chunk_rows):
            done += block.n_rows
            yield block
        return
    except arrow_csv.ArrowUnavailable:
        pass
    yield from _pandas_frames(plan, chunk_rows, skip=done)


def _read_frames(frames: Iterable[pd.DataFrame | ColumnBlock], chunks: _CsvChunks) -> Iterator[Log]:
    for frame in track(frames, desc="read csv", unit="chunk"):
        piece = chunks.piece(frame)
        if piece is not None:
            yield piece


def _csv_pieces(
    plan: _CsvPlan,
    chunks: _CsvChunks,
    chunk_rows: int | None,
    windows: tuple[WindowSpec, ...] = (),
    fresh: Callable[[], _CsvChunks] | None = None,
) -> Iterator[Log]:
    """Read the file chunk by chunk through `chunks`, then run its closing checks.

    With `windows` and a file that allows it, the rows before the earliest window are skipped
    (`_seeking_pieces`); `fresh` makes the state of a read from the start, for its messages.
    """
    try:
        if windows and fresh is not None and _may_seek(plan, chunks, chunk_rows):
            yield from _seeking_pieces(plan, chunks, chunk_rows, windows, fresh)
        else:
            yield from _read_frames(_csv_frames(plan, chunk_rows), chunks)
    except UnicodeDecodeError:
        raise LogFormatError("the file is not UTF-8 text", path=plan.path) from None
    except Exception as exc:
        # Only pandas raises its ParserError, and then it is imported (a pyarrow read may not need it).
        pd = sys.modules.get("pandas")
        if pd is not None and isinstance(exc, pd.errors.ParserError):
            first = str(exc).splitlines()[0]
            raise LogFormatError(f"cannot parse the CSV ({first})", path=plan.path) from None
        raise
    chunks.finish()


_SEEK_CHUNK_ROWS = 20_000
"""Rows per chunk of a read that seeks for `read_log` (which reads a file as one chunk; the last
chunk may run this far past the window's end)."""


def _may_seek(plan: _CsvPlan, chunks: _CsvChunks, chunk_rows: int | None) -> bool:
    """Whether the file's rows can be sought by bisection (see `csv_seek`).

    `read_log` reads a file as one chunk, whose time unit, when inferred, comes from all of its
    rows: that read does not seek, so the unit stays the one the whole file gives.
    """
    if chunk_rows is None and chunks.time_conv.unit is None:
        return False
    return _seekable(plan.path, str(plan.read_kw["sep"]))


def _seeking_pieces(
    plan: _CsvPlan,
    chunks: _CsvChunks,
    chunk_rows: int | None,
    windows: tuple[WindowSpec, ...],
    fresh: Callable[[], _CsvChunks],
) -> Iterator[Log]:
    """The first rows (the log's first sample is the origin of relative windows), then the rows
    from a little before the earliest window.

    Rows after a skip have no known row number: an error there is found again by a read from
    the start (`_replay`), so it names the row as a full read does.
    """
    import pandas as pd

    rows = chunk_rows or _SEEK_CHUNK_ROWS
    with pd.read_csv(plan.path, usecols=plan.usecols, chunksize=rows, **plan.read_kw) as frames:
        head = _head_piece(frames, chunks, rows)
        if head is None:
            return
        yield head
        target = _seek_target_ns(windows, int(head.t_ns[0]))
        offset = None if target is None else _csv_offset(plan, chunks, target)
        if offset is None:
            yield from _read_frames(frames, chunks)
            return
    chunks.skip()
    try:
        yield from _read_frames(_frames_from(plan, offset, rows), chunks)
    except (LogFormatError, SignalError, pd.errors.ParserError):
        _replay(plan, fresh(), chunk_rows)
        raise


_HEAD_ROWS = 4_096
"""Rows read before a seek when the time unit is known (an inferred unit needs the first chunk)."""


def _head_piece(frames: Any, chunks: _CsvChunks, rows: int) -> Log | None:
    """The first piece with a kept row, from short chunks when the time unit is known (an
    inferred one comes from the first chunk, as in a read from the start); None at the end."""
    size = rows if chunks.time_conv.unit is None else min(rows, _HEAD_ROWS)
    while True:
        try:
            frame = frames.get_chunk(size)
        except StopIteration:
            return None
        piece = chunks.piece(frame)
        if piece is not None:
            return piece


def _csv_offset(plan: _CsvPlan, chunks: _CsvChunks, target: int) -> int | None:
    """The byte offset to read on from, a line before `target` (ns) and after what was read."""
    conv = chunks.time_conv
    assert conv.unit is not None
    assert chunks.last_t is not None
    scale = float(TIME_UNITS[conv.unit])
    first, base = conv.first, conv.base_ns or 0

    def to_ns(value: float) -> float:
        return value * scale if first is None else base + (value - first) * scale

    header, columns = _data_start(plan)
    time_raw = plan.mapping.raw[plan.mapping.time_col]
    if time_raw not in columns:
        return None
    sep = str(plan.read_kw["sep"])
    probe = _TimeProbe(None if sep == r"\s+" else sep, plan.config.decimal, columns.index(time_raw), to_ns)
    return _seek_offset(plan.path, probe, header, target, chunks.last_t)


def _data_start(plan: _CsvPlan) -> tuple[int, list[str]]:
    """The byte offset of the first data line and the file's column names as pandas gives them."""
    import pandas as pd

    if plan.read_kw.get("names") is not None:
        return 0, [str(c) for c in plan.read_kw["names"]]
    with open(plan.path, "rb") as fh:
        start = len(fh.readline())
    return start, [str(c) for c in pd.read_csv(plan.path, nrows=0, **plan.read_kw).columns]


def _frames_from(plan: _CsvPlan, offset: int, rows: int) -> Iterator[pd.DataFrame]:
    """The file's rows from byte `offset` (a line's start) as data frames of `rows` rows."""
    import pandas as pd

    _, columns = _data_start(plan)
    kw: dict[str, Any] = {**plan.read_kw, "header": None, "names": columns}
    with open(plan.path, "rb") as fh:
        fh.seek(offset)
        yield from pd.read_csv(fh, usecols=plan.usecols, chunksize=rows, **kw)


def _replay(plan: _CsvPlan, chunks: _CsvChunks, chunk_rows: int | None) -> None:
    """Read the file from its start with fresh state, its warnings silenced (they were given):
    raises the first error a full read meets, the one to report."""
    quiet = logging.getLogger("dynid.ingest")
    was = quiet.disabled
    quiet.disabled = True
    try:
        for _ in _read_frames(_csv_frames(plan, chunk_rows), chunks):
            pass
    finally:
        quiet.disabled = was


def iter_csv(
    path: str | Path,
    joint_names: tuple[str, ...],
    config: IngestConfig,
    *,
    chunk_rows: int | None = 200_000,
    revolute: Sequence[bool] | np.ndarray | None = None,
    limits: tuple[np.ndarray, np.ndarray] | None = None,
    require_effort: bool = False,
    refuse_missing: bool = False,
) -> LogStream:
    """Read a CSV log as time-ordered pieces (one piece when `chunk_rows` is None).

    See `dynid.pipeline.logs.ingest.iter_log_chunks` for the contract. `refuse_missing`: an
    empty or NaN cell in a used column is an error naming it instead of a masked row (for files
    that must be complete, e.g. a trajectory to execute).
    """
    path = Path(path)
    rev = revolute_mask(joint_names, revolute)
    sep, sep_name = _sniff_delimiter(path, config.delimiter, config.decimal)
    read_kw: dict[str, Any] = {"sep": sep, "encoding": "utf-8-sig", "engine": "c", "decimal": config.decimal}
    mapping, read_kw, arrow_header = _header_mapping(path, joint_names, config, read_kw)
    if require_effort and mapping.signals["effort"] is None:
        raise LogFormatError(
            "the log has no effort columns (joint torques), which identification needs",
            path=path,
            hint="Map them with --effort PATTERN, e.g. 'tau{i}' (motor currents: add --torque-constants)",
        )
    sidecar = read_sidecar(path)
    kind = resolve_effort_kind(config.effort_kind, sidecar.get("effort_kind"))
    time_conv, t_origin_ns = _time_converter(path, mapping, config, sidecar)
    record, meta = _csv_ingest_record(path, sep_name, mapping, config, kind, t_origin_ns, sidecar)
    source = str(sidecar.get("source") or path) if sidecar else str(path)
    plan = _CsvPlan(
        path, joint_names, config, mapping, read_kw, rev, kind, source, meta, refuse_missing, arrow_header
    )
    chunks = _CsvChunks(plan, time_conv, record, limits)

    def fresh() -> _CsvChunks:
        conv, _ = _time_converter(path, mapping, config, sidecar)
        return _CsvChunks(plan, conv, {**record, "warnings": []}, limits)

    return LogStream(_csv_pieces(plan, chunks, chunk_rows, config.windows, fresh), meta)
