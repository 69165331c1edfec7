"""What a log's effort channel holds (`EffortKind`), and the one rule every reader uses to decide it."""

from __future__ import annotations

import enum


class EffortKind(enum.Enum):
    """What the effort channel holds: joint torque (N·m / N) or motor current (A)."""

    TORQUE = "torque"
    CURRENT = "current"


def resolve_effort_kind(configured: str | None, recorded: object) -> EffortKind:
    """What a log's effort channel holds: the kind the user configured (``--effort-kind``),
    else the kind the file records (a sidecar's or an MCAP metadata's ``effort_kind``), else
    joint torque. The one rule of every reader."""
    if configured is not None:
        return EffortKind(configured)
    if recorded in ("torque", "current"):
        return EffortKind(recorded)
    return EffortKind.TORQUE
