"""Reusable click options for reading logs (ingest) and making states (differentiate).

`ingest`, `identify` and `predict` share `ingest_options`; `differentiate`, `identify` and `predict`
share `differentiate_options`. Both sets can be combined on one command: no option name clashes.

Ingest options (→ `IngestConfig`): ``--config FILE.toml`` (see
`dynid.pipeline.logs.ingest.read_config_file`: ``[ingest]``/``[differentiate]`` tables or flat keys),
``--time COL``, ``--time-unit s|ms|us|ns``, ``--position/--velocity/--acceleration/--effort PATTERN``
(``{i}``, ``{i0}``, ``{joint}``; ``none`` skips), ``--angle-unit rad|deg``, ``--delimiter``,
``--topic``, ``--effort-kind torque|current``, ``--torque-constants``, ``--limit-check/--no-limit-check``,
``--max-masked-gap SECONDS``.

Differentiation options (→ `DifferentiationConfig`, from the same ``--config`` file, then the
flags): ``--rate``, ``--cutoff``, ``--order``, ``--filter butterworth|savgol``, ``--savgol-window``,
``--savgol-polyorder``, ``--velocity-source differentiate|logged`` (``dynid differentiate`` also
spells it ``--velocity``), ``--decimate``, ``--trim``, ``--max-gap``, ``--resample cubic|linear``,
``--unwrap/--no-unwrap``.

Precedence: flag > config file > built-in default.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

if TYPE_CHECKING:
    from dynid.pipeline.logs.config import IngestConfig
    from dynid.pipeline.signal.differentiate import DifferentiationConfig

F = Callable[..., Any]

_INGEST_KEYS = {
    "time": "time",
    "time_unit": "time_unit",
    "position": "position",
    "velocity": "velocity",
    "acceleration": "acceleration",
    "effort": "effort",
    "angle_unit": "angle_unit",
    "delimiter": "delimiter",
    "topic": "topic",
    "effort_kind": "effort_kind",
    "max_masked_gap": "max_masked_gap_s",
    "torque_constants": "torque_constants",
    "limit_check": "check_limits",
}
_DIFF_KEYS = {
    "rate": "rate_hz",
    "cutoff": "cutoff_hz",
    "order": "order",
    "filter_method": "method",
    "savgol_window": "savgol_window",
    "savgol_polyorder": "savgol_polyorder",
    "velocity_source": "velocity",
    "decimate": "decimate",
    "trim": "trim_s",
    "max_gap": "max_gap_s",
    "resample": "resample",
    "unwrap": "unwrap",
}

config_option = click.option(
    "--config",
    "config_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="TOML file with the settings (top level, or [ingest] / [differentiate] tables).",
)


def _stack(*decorators: F) -> F:
    def apply(f: F) -> F:
        for d in reversed(decorators):
            f = d(f)
        return f

    return apply


_INGEST_DECORATORS = (
    config_option,
    click.option(
        "--time", "time", metavar="COL", default=None, help="CSV time column (default: t, time, …)."
    ),
    click.option(
        "--time-unit",
        type=click.Choice(["s", "ms", "us", "ns"]),
        default=None,
        help="Unit of the time column (default: from a _ns/_us/_ms suffix, else s).",
    ),
    click.option(
        "--position",
        metavar="PATTERN",
        default=None,
        help="Position columns, e.g. 'q{i}', 'actual_q_{i0}', 'pos_{joint}' (default: detected).",
    ),
    click.option(
        "--velocity", metavar="PATTERN", default=None, help="Velocity columns, e.g. 'dq{i}'; 'none' skips."
    ),
    click.option(
        "--acceleration", metavar="PATTERN", default=None, help="Acceleration columns; 'none' skips."
    ),
    click.option(
        "--effort", metavar="PATTERN", default=None, help="Effort columns, e.g. 'tau{i}'; 'none' skips."
    ),
    click.option(
        "--angle-unit",
        type=click.Choice(["rad", "deg"]),
        default=None,
        help="Unit of revolute positions [rad].",
    ),
    click.option("--delimiter", default=None, help="CSV delimiter: , ; tab space (default: sniffed)."),
    click.option("--topic", default=None, help="JointState topic of a bag (default: the only one)."),
    click.option(
        "--effort-kind",
        type=click.Choice(["torque", "current"]),
        default=None,
        help="What effort holds (UR's ROS driver: current) [file's own record, else torque].",
    ),
    click.option(
        "--torque-constants",
        metavar="K1,K2,...",
        default=None,
        help="Joint-side torque per unit of current, k_t·n_r in N·m/A per joint (or one value for all): "
        "converts current efforts to joint torques, which identification needs.",
    ),
    click.option(
        "--limit-check/--no-limit-check",
        default=None,
        help="Refuse positions far outside the robot's joint limits (degrees read as rad, wrong "
        "mapping) [check].",
    ),
    click.option(
        "--max-masked-gap",
        type=float,
        default=None,
        metavar="SECONDS",
        help="Longest hole masked (NaN/empty) samples may leave [max(0.02, 3 periods)].",
    ),
)

ingest_options: F = _stack(*_INGEST_DECORATORS)
"""Add the log-mapping options (and --config) to a command."""


def make_differentiate_options(*, velocity_alias: bool = False, with_config: bool = False) -> F:
    """The differentiation options; `velocity_alias` also accepts ``--velocity`` (for ``dynid differentiate``,
    which has no ingest options), `with_config` adds ``--config``."""
    vel_names = ["--velocity-source"] + (["--velocity"] if velocity_alias else [])
    decorators: list[F] = [config_option] if with_config else []
    decorators += [
        click.option(
            "--rate", type=float, default=None, metavar="HZ", help="Grid rate [median rate of the log]."
        ),
        click.option(
            "--cutoff",
            type=float,
            default=None,
            metavar="HZ",
            help="Low-pass cutoff [min(10, 0.8·rate/(2·decimate))].",
        ),
        click.option("--order", type=int, default=None, help="Butterworth order [4]."),
        click.option(
            "--filter",
            "filter_method",
            type=click.Choice(["butterworth", "savgol"]),
            default=None,
            help="Zero-phase Butterworth + central differences, or Savitzky–Golay [butterworth].",
        ),
        click.option(
            "--savgol-window", type=int, default=None, help="Savitzky–Golay window (odd) [from --cutoff]."
        ),
        click.option("--savgol-polyorder", type=int, default=None, help="Savitzky–Golay degree [3]."),
        click.option(
            *vel_names,
            "velocity_source",
            type=click.Choice(["differentiate", "logged"]),
            default=None,
            help="q̇ from differentiated positions or the log's velocities [differentiate].",
        ),
        click.option("--decimate", type=int, default=None, metavar="K", help="Keep every K-th sample [1]."),
        click.option(
            "--trim", type=float, default=None, metavar="SECONDS", help="Cut at each end [from the filter]."
        ),
        click.option(
            "--max-gap",
            type=float,
            default=None,
            metavar="SECONDS",
            help="Longest gap bridged [max(0.02, 3 periods)].",
        ),
        click.option(
            "--resample",
            type=click.Choice(["cubic", "linear"]),
            default=None,
            help="Interpolation [cubic spline].",
        ),
        click.option(
            "--unwrap/--no-unwrap", default=None, help="Unwrap continuous joints before filtering [unwrap]."
        ),
    ]
    return _stack(*decorators)


differentiate_options: F = make_differentiate_options()
"""Add the differentiation options (no --config: pair with `ingest_options`, which has it)."""


def ingest_config_from_options(**kw: Any) -> IngestConfig:
    """An `IngestConfig` from the parsed options (other keyword arguments are ignored).

    Values from ``--config`` (top level or ``[ingest]``) are overridden by the flags given.
    """
    from dynid.pipeline.logs.config import IngestConfig
    from dynid.pipeline.stages.config import read_config_file

    path = kw.get("config_path")
    data: dict[str, Any] = read_config_file(path)["ingest"] if path else {}
    for opt, field in _INGEST_KEYS.items():
        if kw.get(opt) is not None:
            data[field] = kw[opt]
    return IngestConfig.from_dict(data, source=path)


def differentiate_config_from_options(**kw: Any) -> DifferentiationConfig:
    """A `DifferentiationConfig` from the parsed options (``[differentiate]`` of ``--config``, then flags)."""
    from dynid.pipeline.signal.differentiate import DifferentiationConfig
    from dynid.pipeline.stages.config import read_config_file

    path = kw.get("config_path")
    data: dict[str, Any] = read_config_file(path)["differentiate"] if path else {}
    for opt, field in _DIFF_KEYS.items():
        if kw.get(opt) is not None:
            data[field] = kw[opt]
    return DifferentiationConfig.from_dict(data, source=path)
