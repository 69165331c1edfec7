"""Options shared by several commands.

- `robot_argument` (ROBOT: a URDF or DH/TOML file): trajectory, simulate, ingest, differentiate,
  regressor, identify, predict, validate.
- `output_option` (-o/--output, required): every command that writes a file.
- `json_option` (--json: one JSON summary on stdout): trajectory, simulate, solve, identify, validate.
- `seed_option` (--seed, int): trajectory, simulate.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import click

if TYPE_CHECKING:
    from dynid.pipeline.model.robot import RobotModel

robot_argument = click.argument(
    "robot", type=click.Path(exists=True, dir_okay=False, path_type=Path), metavar="ROBOT"
)


def output_option(help_text: str = "Output file (written atomically; overwritten).") -> click.decorators.FC:
    return click.option(
        "-o",
        "--output",
        "output",
        required=True,
        type=click.Path(dir_okay=False, path_type=Path),
        help=help_text,
    )


json_option = click.option("--json", "as_json", is_flag=True, help="Print one JSON summary on stdout.")
seed_option = click.option(
    "--seed", type=int, default=0, show_default=True, help="Seed of the random generator."
)


def load_robot(path: Path) -> RobotModel:
    """Load a robot by extension (.urdf/.xml → URDF, .toml → DH/MDH TOML)."""
    from dynid.pipeline.model.load import load_robot as _load

    return _load(path)


def info(message: str) -> None:
    """A message for people on stderr, unless -q was given (warnings and errors never go through here)."""
    ctx = click.get_current_context(silent=True)
    if ctx is not None and (ctx.find_root().obj or {}).get("quiet"):
        return
    click.echo(message, err=True)


def echo_json(data: object) -> None:
    """Print deterministic JSON on stdout."""
    from dynid.pipeline.common.atomic import dumps_json

    click.echo(dumps_json(data), nl=False)
