"""`IngestRecord`: how a log was read; `LogRecord`: what a `Log` carries about where it came from.

A reader fills its record document as it goes (the mapping first, counts and warnings once the
log is exhausted); `LogStream.record` and every piece it yields carry it typed. It is written
into sidecars (``ingest``, or ``read`` for the re-read of a canonical file) and into model.json.
`IngestRecord.from_dict` reads it back from those documents; `to_dict` gives back the same
document (the fields below plus the reader-specific `details`). `LogRecord.from_document` and
`to_document` are the one translation between a log's records and its sidecar.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, cast

from dynid.pipeline.common.values import ArrayValue
from dynid.pipeline.logs.effort import EffortKind, resolve_effort_kind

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


@dataclass(frozen=True, eq=False)
class LogRecord(ArrayValue):
    """Where a log's samples came from, as it travels between stages.

    Attributes
    ----------
    read : how these samples were read (None: made in memory, e.g. by the simulator)
    origin : the first ingest of the data (a vendor file's mapping) when `read` re-read a dynid
        canonical file; None otherwise
    sections : the other sections of a canonical file's sidecar, kept as written so a file
        written from the log records everything its source did (a state file's
        ``differentiate``, identify's ``logs``, a simulation's ``simulation``, ...); each is
        parsed by the stage that owns it (`signal.records.States.from_log`, ...)
    """

    read: IngestRecord | None = None
    origin: IngestRecord | None = None
    sections: Mapping[str, Any] = field(default_factory=dict)

    @property
    def t_origin_ns(self) -> int | None:
        """The zero of the log's own time axis (see `log.log_time_origin_ns`), None if unrecorded."""
        return None if self.read is None else self.read.t_origin_ns

    @property
    def is_states(self) -> bool:
        """The log is a dynid state set (its sidecar records how it was differentiated)."""
        return isinstance(self.sections.get("differentiate"), Mapping)

    @classmethod
    def from_document(cls, document: Mapping[str, object]) -> LogRecord:
        """From a sidecar-shaped document: ``read`` (this read) and ``ingest`` (the first ingest),
        or ``ingest`` alone; every other key is a section."""
        read, ingest = document.get("read"), document.get("ingest")
        latest = read if isinstance(read, Mapping) else ingest
        first = ingest if isinstance(read, Mapping) and isinstance(ingest, Mapping) else None
        return cls(
            read=IngestRecord.from_dict(latest) if isinstance(latest, Mapping) else None,
            origin=IngestRecord.from_dict(first) if isinstance(first, Mapping) else None,
            sections={k: v for k, v in document.items() if k not in ("read", "ingest")},
        )

    def to_document(self) -> dict[str, Any]:
        """The sidecar-shaped document (`from_document`'s inverse)."""
        out: dict[str, Any] = dict(self.sections)
        if self.origin is not None:
            out["ingest"] = self.origin.to_dict()
            if self.read is not None:
                out["read"] = self.read.to_dict()
        elif self.read is not None:
            out["ingest"] = self.read.to_dict()
        return out

    def without(self, *names: str) -> LogRecord:
        """A copy without some sections."""
        return dataclasses.replace(self, sections={k: v for k, v in self.sections.items() if k not in names})

    def with_sections(self, **sections: object) -> LogRecord:
        """A copy with some sections added or replaced."""
        return dataclasses.replace(self, sections={**self.sections, **sections})
