"""The unit of a time column whose name does not say it, inferred from its values.

Vendor CSVs often write milliseconds (Franka's ``time``), microseconds or nanoseconds under a
plain ``time``/``timestamp`` name. Read as seconds, a 1 kHz millisecond log would be a 1 Hz log
a thousand times too long, and a sampling-period check would not notice. The rule:

1. a name suffix (``_ns``, ``_us``, ``_ms``, ``_s``) decides (see `csv_reader`);
2. integers above 1e17 are epoch nanoseconds;
3. otherwise the median step d between consecutive values decides. A step below 0.5 can only be
   seconds at a control rate (d = 0.5 s is 2 Hz), so seconds it is, as always. A step of 0.5 or
   more cannot be seconds: the candidates are ms, µs and ns, and a unit is *plausible* when it
   makes the sampling period d·unit a robot logging period, 0.1 ms to 100 ms (10 Hz – 10 kHz).
   One plausible unit is taken (and said in the ingest record). Two (the period sits on a
   boundary, e.g. d = 100: 10 Hz in ms or 10 kHz in µs) are told apart by the duration, which
   must be 1 s to 10 days; if both durations are plausible the file is refused, naming
   ``--time-unit``. No plausible unit: seconds, as before (the period check then warns).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from dynid.pipeline.errors import LogFormatError
from dynid.pipeline.logs.config import TIME_UNITS

PERIOD_RANGE_S = (1e-4, 0.1)
"""Sampling periods of robot logs: 10 kHz to 10 Hz."""
DURATION_RANGE_S = (1.0, 864_000.0)
"""Durations that tell two plausible units apart: 1 s to 10 days."""
_NAMES = {"ms": "milliseconds", "us": "microseconds", "ns": "nanoseconds", "s": "seconds"}


def infer_time_unit(
    values: np.ndarray, column: str, path: str | Path | None = None
) -> tuple[str, str | None]:
    """(unit, reason) of a time column without a unit suffix; reason is None for plain seconds.

    Parameters
    ----------
    values : the column's first values (at least the first chunk), finite
    column : its name, for messages

    Raises
    ------
    LogFormatError
        Two units are equally plausible; the message names --time-unit.
    """
    v = np.asarray(values)
    v = v[np.isfinite(v)] if v.dtype.kind == "f" else v
    if v.shape[0] and v.dtype.kind in "iu" and abs(int(v[0])) > 10**17:
        return "ns", "integers above 1e17 (epoch nanoseconds)"
    if v.shape[0] < 3:
        return "s", None
    step = np.diff(v.astype(np.float64))
    step = step[step > 0]
    if not step.shape[0]:
        return "s", None
    d = float(np.median(step))
    if d < 0.5:
        return "s", None
    span = float(v.max()) - float(v.min())
    lo, hi = PERIOD_RANGE_S
    plausible = [u for u in ("ms", "us", "ns") if lo <= d * TIME_UNITS[u] * 1e-9 <= hi]
    if len(plausible) > 1:
        dlo, dhi = DURATION_RANGE_S
        by_duration = [u for u in plausible if dlo <= span * TIME_UNITS[u] * 1e-9 <= dhi]
        if len(by_duration) != 1:
            options = " or ".join(
                f"{_NAMES[u]} ({1e9 / (d * TIME_UNITS[u]):.4g} Hz, {span * TIME_UNITS[u] * 1e-9:.4g} s)"
                for u in plausible
            )
            raise LogFormatError(
                f"cannot tell the unit of time column {column!r}: a median step of {d:.6g} is {options}",
                path=path,
                hint="Say it with --time-unit s|ms|us|ns",
            )
        plausible = by_duration
    if not plausible:
        return "s", None
    unit = plausible[0]
    rate = 1e9 / (d * TIME_UNITS[unit])
    return unit, f"median step {d:.6g} → {_NAMES[unit]} ({rate:.4g} Hz)"
