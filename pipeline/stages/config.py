"""Read a TOML settings file into the ingest and differentiation settings it holds."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path
from typing import Any

from dynid.pipeline.errors import LogFormatError
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.signal.differentiate import DifferentiationConfig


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
