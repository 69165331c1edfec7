"""`DifferentiationRecord`: how a state set was made from a log.

Written by `DifferentiationStream` (the resolved `FilterPlan` first, the counts once the log is
exhausted) into states sidecars (``differentiate``) and model.json (``differentiation.resolved``);
`predict` replays its `config` on new logs. `from_dict`/`to_dict` convert to and from those
documents exactly (keys written only for the filter they apply to stay absent otherwise).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from dynid.pipeline.common.values import ArrayValue
from dynid.pipeline.signal.differentiate import DifferentiationConfig

_REQUIRED = ("rate_hz", "method", "cutoff_hz", "config")


@dataclass(frozen=True, eq=False)
class DifferentiationRecord(ArrayValue):
    """The settings a differentiation resolved and what it did (times in s, rates in Hz).

    Attributes
    ----------
    config : the `DifferentiationConfig` as given (what `predict` replays)
    rate_hz, output_rate_hz : grid rate, and the rate after decimation
    rate_source : how the rate was chosen ("given", "median sampling interval", ...)
    method, filter, derivatives : the filter and how q̇, q̈ were obtained, in words for reports
    cutoff_hz : the cutoff actually used (the default resolved)
    order : Butterworth order, or the Savitzky–Golay degree
    savgol_window, savgol_polyorder : Savitzky–Golay window and degree (None for Butterworth)
    resample : "cubic" or "linear"
    velocity : "differentiate" or "logged", the q̇ source used
    decimate : K, every K-th sample kept
    trim_samples, trim_s : samples (and seconds) trimmed at each end
    trimmed_samples : (first, last) samples actually trimmed (None until the log is exhausted)
    max_gap_s : longest interval bridged by interpolation
    unwrapped_joints : continuous joints unwrapped before filtering
    t0_ns : the grid origin (the log's first sample, int ns)
    t_origin_ns : the zero of the source log's own time axis (states keep it as theirs)
    n_input_samples, n_grid_samples, n_output_samples, max_interval_s, n_long_intervals :
        counts (None until the log is exhausted)
    """

    config: DifferentiationConfig
    rate_hz: float
    method: str
    cutoff_hz: float
    order: int
    resample: str
    velocity: str
    decimate: int
    output_rate_hz: float
    trim_samples: int
    trim_s: float
    max_gap_s: float
    filter: str = ""
    derivatives: str = ""
    savgol_window: int | None = None
    savgol_polyorder: int | None = None
    rate_source: str = ""
    unwrapped_joints: tuple[str, ...] = ()
    t0_ns: int | None = None
    t_origin_ns: int | None = None
    trimmed_samples: tuple[int, int] | None = None
    n_input_samples: int | None = None
    n_grid_samples: int | None = None
    n_output_samples: int | None = None
    max_interval_s: float | None = None
    n_long_intervals: int | None = None

    @classmethod
    def from_dict(cls, data: Mapping[str, object], *, source: str | None = None) -> DifferentiationRecord:
        """From a sidecar's ``differentiate`` or model.json's ``differentiation.resolved``.

        Raises DynidError (naming `source`) when a required key is missing or the config is invalid.
        """
        from dynid.pipeline.errors import DynidError

        missing = [k for k in _REQUIRED if k not in data]
        if missing:
            raise DynidError(f"differentiation record lacks {', '.join(missing)}", path=source)
        names = {f.name for f in dataclasses.fields(cls)}
        values: dict[str, Any] = {k: v for k, v in data.items() if k in names}
        values["config"] = DifferentiationConfig.from_dict(dict(data["config"]), source=source)
        values["unwrapped_joints"] = tuple(values.get("unwrapped_joints", ()))
        if values.get("trimmed_samples") is not None:
            values["trimmed_samples"] = tuple(int(v) for v in values["trimmed_samples"])
        return cls(**values)

    def to_dict(self) -> dict[str, Any]:
        """The JSON document (optional keys absent when None)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            if f.name == "config":
                value = value.to_dict()
            elif isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        return out
