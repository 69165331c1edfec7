"""Read a robot's TOML file (DH/MDH table or parallelogram arm) with one clear error when it cannot be."""

from __future__ import annotations

import tomllib
from pathlib import Path

from dynid.pipeline.errors import RobotFileError


def read_robot_toml(path: str | Path) -> dict[str, object]:
    """The parsed TOML document of a robot file.

    Raises
    ------
    RobotFileError
        The file cannot be read or is not valid TOML (the message names the file).
    """
    path = Path(path)
    try:
        with path.open("rb") as handle:
            return tomllib.load(handle)
    except tomllib.TOMLDecodeError as exc:
        raise RobotFileError(f"is not valid TOML ({exc})", path=path) from None
    except (OSError, UnicodeError) as exc:
        raise RobotFileError(f"cannot be read ({exc})", path=path) from None


def robot_name(data: dict[str, object], path: Path) -> str:
    """The robot file's `name` (default: the file's stem); RobotFileError when it is not a
    non-empty string."""
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise RobotFileError("'name' must be a non-empty string", path=path)
    return name
