"""`IngestRecord`: how a log was read, the record that travels with it between stages.

A reader fills it as it goes (the mapping first, counts and warnings once the log is
exhausted); it is written into sidecars (``ingest``, or ``read`` for the re-read of a canonical
file) and into model.json. `IngestRecord.from_dict` reads it back from those documents;
`to_dict` gives back the same document (the fields below plus the reader-specific `details`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, cast

from dynid.pipeline.common.values import ArrayValue
from dynid.pipeline.logs.log import EffortKind, ingest_record, resolve_effort_kind

_FIELDS = (
    "format",
    "path",
    "effort_kind",
    "angle_unit",
    "time",
    "time_unit",
    "t_origin_ns",
    "config",
    "warnings",
)


_OPTIONAL = ("time", "time_unit", "t_origin_ns")


@dataclass(frozen=True, eq=False)
class IngestRecord(ArrayValue):
    """How one log was read.

    Attributes
    ----------
    format : "csv", "mcap" or "rosbag2"
    path : the file read
    effort_kind : what the effort channel holds (after `resolve_effort_kind`)
    angle_unit : "rad" or "deg", the unit the angles were read in
    time : the time column (CSV) or None (bags: header stamps)
    time_unit : the unit the time column was read in ("s", "ms", "us", "ns") or None
    t_origin_ns : the zero of the log's own time axis (int ns on the clock of `Log.t_ns`;
        see `log.log_time_origin_ns`), None when not recorded
    config : the `IngestConfig` used, as a dict
    warnings : the warnings the reader gave
    details : everything else the reader recorded (CSV column patterns and delimiter, a bag's
        topic and decoder, masked/kept counts, ...)
    """

    format: str
    path: str
    effort_kind: EffortKind = EffortKind.TORQUE
    angle_unit: str = "rad"
    time: str | None = None
    time_unit: str | None = None
    t_origin_ns: int | None = None
    config: dict[str, Any] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    details: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, data: Mapping[str, object]) -> IngestRecord:
        """From a sidecar's or model.json's ``ingest`` document."""
        origin = data.get("t_origin_ns")
        return cls(
            format=str(data.get("format", "")),
            path=str(data.get("path", "")),
            effort_kind=resolve_effort_kind(None, data.get("effort_kind")),
            angle_unit=str(data.get("angle_unit", "rad")),
            time=None if data.get("time") is None else str(data["time"]),
            time_unit=None if data.get("time_unit") is None else str(data["time_unit"]),
            t_origin_ns=origin if isinstance(origin, int) and not isinstance(origin, bool) else None,
            config=dict(cast("Mapping[str, Any]", data.get("config") or {})),
            warnings=tuple(str(w) for w in cast("Iterable[object]", data.get("warnings") or ())),
            # Optional fields present as null stay in the document as they were.
            details={k: v for k, v in data.items() if k not in _FIELDS or (k in _OPTIONAL and v is None)},
        )

    @classmethod
    def of(cls, meta: Mapping[str, object]) -> IngestRecord | None:
        """The record of the latest read of a log from its `Log.meta` (`ingest_record`), or None."""
        record = ingest_record(dict(meta))
        return cls.from_dict(record) if record else None

    def to_dict(self) -> dict[str, Any]:
        """The JSON document (the keys a reader wrote, none added)."""
        out: dict[str, Any] = dict(self.details)
        out.update({"format": self.format, "path": self.path, "effort_kind": self.effort_kind.value})
        out.update(
            {"angle_unit": self.angle_unit, "config": dict(self.config), "warnings": list(self.warnings)}
        )
        for name in _OPTIONAL:
            value = getattr(self, name)
            if value is not None:
                out[name] = value
        return out

    def replace(self, **changes: Any) -> IngestRecord:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)
