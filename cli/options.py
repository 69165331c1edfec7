"""Every option shared by several commands, in one place, and the --config file that sets them.

Arguments and options, with the commands that take them:

- ROBOT (`robot_argument`, a URDF or DH/TOML file): every command that needs the robot —
  trajectory, simulate, ingest, differentiate, regressor, identify, predict, validate, torques,
  linearize, cartesian, analyze, physical, export, payload.
- ``-o/--output`` (`output_option`): every command that writes one file.
- ``--json`` (`json_option`): one JSON summary on stdout, with ``schema_version`` — every command
  (the keys are in the README's "JSON outputs"); ``-q``, ``-v`` and ``--json`` also go before the
  command (`dynid.cli.main.LazyGroup` moves them).
- ``--decimal``, ``--joint-map`` (log mapping, below): decimal-comma CSVs; log joint names that are
  not the robot's.
- `GroupedCommand`: --help in groups (`HELP_GROUPS`), the common options only (`SHORT_HELP`) for
  a command with many, ``--help-all`` for every one.
- ``--seed`` (`seed_option`): trajectory, simulate, regressor, identify, analyze.
- ``--config FILE`` (`config_option`): every command (see "Config files" below).
- Log mapping (`ingest_options` → `IngestConfig`): ``--time``, ``--time-unit``, ``--position``,
  ``--velocity``, ``--acceleration``, ``--effort`` (column patterns with ``{i}``, ``{i0}``,
  ``{joint}``; ``none`` skips), ``--angle-unit``, ``--delimiter``, ``--topic``, ``--effort-kind``,
  ``--torque-constants``, ``--check-positions/--no-check-positions``, ``--max-masked-gap``, ``--window`` /
  ``--window-abs`` (repeatable), ``--columns`` (headerless CSV), ``--position-field``,
  ``--velocity-field``, ``--effort-field``, ``--name-field`` (bag messages of any type) — info,
  ingest, identify, predict, validate, physical, payload (``--window`` also differentiate,
  through `window_options`).
- Differentiation (`differentiate_options` → `DifferentiationConfig`): ``--rate``, ``--cutoff``,
  ``--order``, ``--filter``, ``--savgol-window``, ``--savgol-polyorder``, ``--velocity-source``,
  ``--decimate``, ``--trim``, ``--max-gap``, ``--resample``, ``--unwrap/--no-unwrap`` —
  differentiate, identify.
- Regressor columns (`regressor_options` → `RegressorOptions`): ``--friction`` (comma list or
  repeated), ``--coulomb``, ``--armature/--no-armature`` — trajectory, regressor, identify.
- ``--min-speed`` (`min_speed_option` → `RowSelection`): regressor, identify.
- Estimation (`solve_options`): ``--weighting``, ``--allow-rank-deficient``, ``--max-cond``,
  ``--max-rel-std`` — solve, identify.
- ``--derivatives`` (`derivatives_option`): predict, validate.
- ``--model MODEL.json`` (`model_option`): torques, linearize, cartesian, analyze (the identified
  parameters to use instead of the robot file's nominal ones).
- Comma-separated numbers (`float_list`): ``--at``, ``--qd``, ``--point`` (linearize, cartesian).
- ``--max-misfit`` (`max_misfit_option`): physical, identify.
- ``--effort-check/--no-effort-check`` (`effort_check_option`): identify.
- Drive gains (`drive_gain_options` → `DriveGainConfig`): ``--drive-gains``, ``--payload-log``,
  ``--payload-mass``, ``--payload-com`` — identify.

One word, one meaning: ``--velocity`` is always a column pattern; where q̇ comes from is
``--velocity-source`` (``logged``: the log's own, also in ``--derivatives logged``);
``--check-positions`` refuses positions outside their limits, ``--check-torques`` gates torques over
theirs; ``--damping`` is a damping ratio (simulate, identify's IV), ``--dls-damping`` cartesian's
damped-inverse λ. MODEL.json is an argument where a command needs a model and ``--model`` where it
is optional (the robot file's nominal parameters otherwise). The spellings of earlier versions
(`renames.py`) still work for one release, with a line on stderr. Choices are the
pipeline's own registries, never copies.

Config files: ``--config FILE.toml`` sets any option of the command by its option name (``cutoff``,
``time-unit`` or ``time_unit``, ``friction = ["viscous", "coulomb"]``, ``check-positions = false``).
Keys may sit at the top level or in tables: ``[ingest]`` and ``[differentiate]`` (groups of
options, for a lab's mapping file shared by several commands) and ``[<command>]`` (e.g.
``[identify]``), which wins over the others. A key no dynid command knows is refused; a key the
running command does not have is ignored (one file serves a whole Makefile). Precedence: flag >
``[<command>]`` > top level and group tables > built-in default.
"""

from __future__ import annotations

import enum
import tomllib
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click
from dynid.cli.renames import DEPRECATED_KEYS, deprecation

if TYPE_CHECKING:
    from dynid.pipeline.dynamics.regressor import RegressorOptions
    from dynid.pipeline.logs.config import IngestConfig
    from dynid.pipeline.model.robot import RobotModel
    from dynid.pipeline.signal.differentiate import DifferentiationConfig

F = Callable[..., Any]


class SuggestingChoice(click.Choice):
    """A click.Choice whose refusal names the nearest choice (``'jont' ... did you mean 'joint'?``);
    `aliases` are old spellings still accepted, with a deprecation line."""

    def __init__(self, choices: Iterable[str], aliases: dict[str, str] | None = None) -> None:
        super().__init__(list(choices))
        self.aliases = dict(aliases or {})

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if isinstance(value, str) and value in self.aliases:
            deprecation(f"the value {value!r}", repr(self.aliases[value]))
            value = self.aliases[value]
        try:
            return super().convert(value, param, ctx)
        except click.BadParameter as exc:
            from dynid.pipeline.common.suggest import did_you_mean

            suggestion = did_you_mean(str(value), [str(c) for c in self.choices])
            if not suggestion:
                raise
            self.fail(f"{exc.message.rstrip('.')}; {suggestion}", param, ctx)


def choice(values: Iterable[Any]) -> click.Choice:
    """A click.Choice over a pipeline registry: an Enum class (its values) or a collection of names."""
    if isinstance(values, type) and issubclass(values, enum.Enum):
        return SuggestingChoice([str(member.value) for member in values])
    return SuggestingChoice([str(v) for v in values])


def stack(*decorators: F) -> F:
    """Apply click decorators in the order listed (the first is outermost in --help)."""

    def apply(func: F) -> F:
        for decorator in reversed(decorators):
            func = decorator(func)
        return func

    return apply


# --------------------------------------------------------------------------- help in groups

HELP_GROUPS: tuple[tuple[str, frozenset[str]], ...] = (
    (
        "Input mapping",
        frozenset(
            {
                "time", "time_unit", "position", "velocity", "acceleration", "effort", "angle_unit",
                "delimiter", "decimal", "joint_map", "topic", "effort_kind", "max_masked_gap",
                "torque_constants", "check_positions", "window", "window_abs", "columns",
                "position_field", "velocity_field", "effort_field", "name_field",
            }
        ),
    ),
    (
        "Filtering",
        frozenset(
            {
                "rate", "cutoff", "order", "filter_method", "savgol_window", "savgol_polyorder",
                "velocity_source", "decimate", "trim", "max_gap", "resample", "unwrap", "periods",
                "period", "period_start", "derivatives",
            }
        ),
    ),
    (
        "Model",
        frozenset(
            {
                "friction", "coulomb", "armature", "min_speed", "consistent", "max_misfit",
                "drive_gains", "payload_log", "payload_mass", "payload_com", "model_path",
            }
        ),
    ),
    (
        "Estimator",
        frozenset(
            {
                "weighting", "allow_rank_deficient", "max_cond", "max_rel_std", "estimator", "reference",
                "control_rate", "sim_rate", "feedforward", "bandwidth", "damping", "gain_structure",
                "kp", "kd", "iv_iterations", "iv_tol", "seed",
            }
        ),
    ),
    ("Outputs", frozenset({"output", "outdir", "states", "validate_logs", "as_json", "config_path"})),
)  # fmt: skip
"""The sections of a command's --help, by option (dest) name; other options go under "Options"."""

SHORT_HELP = frozenset(
    {
        "output", "outdir", "states", "config_path", "as_json", "validate_logs", "time", "position",
        "velocity", "effort", "topic", "window", "joint_map", "torque_constants", "cutoff",
        "filter_method", "velocity_source", "friction", "armature", "weighting", "max_cond",
        "max_rel_std", "estimator", "consistent", "seed", "derivatives", "model_path",
    }
)  # fmt: skip
"""The options --help shows of a command with more than `SHORT_HELP_ABOVE` (the rest: --help-all)."""

SHORT_HELP_ABOVE = 40


def _help_group(name: str | None) -> str:
    return next((title for title, names in HELP_GROUPS if name in names), "Options")


def _show_full_help(ctx: click.Context, _param: click.Parameter, value: bool) -> None:
    if value and not ctx.resilient_parsing:
        ctx.meta["dynid.help_all"] = True
        click.echo(ctx.get_help(), color=ctx.color)
        ctx.exit()


class GroupedCommand(click.Command):
    """A command whose --help lists its options in groups (input mapping, filtering, model,
    estimator, outputs); a command with many options shows the common ones, --help-all every one."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("context_settings", {"help_option_names": ["-h", "--help"]})
        super().__init__(*args, **kwargs)
        self.params.append(
            click.Option(
                ["--help-all"],
                is_flag=True,
                expose_value=False,
                is_eager=True,
                callback=_show_full_help,
                help="Show every option, in groups, and exit.",
            )
        )

    def format_options(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        # Arguments are in the usage line (click ≥ 8.2 would list them bare among the options).
        params = [
            p
            for p in self.get_params(ctx)
            if isinstance(p, click.Option) and p.get_help_record(ctx) is not None
        ]
        full = ctx.meta.get("dynid.help_all") or len(params) <= SHORT_HELP_ABOVE
        rows: dict[str, list[tuple[str, str]]] = {title: [] for title, _ in HELP_GROUPS}
        rows["Options"] = []
        hidden: dict[str, int] = dict.fromkeys(rows, 0)
        for param in params:
            group = _help_group(param.name)
            if not full and group != "Options" and param.name not in SHORT_HELP:
                hidden[group] += 1
                continue
            record = param.get_help_record(ctx)
            assert record is not None
            rows[group].append(record)
        for title, records in rows.items():
            if records or hidden[title]:
                with formatter.section(title):
                    formatter.write_dl(records)
                    if hidden[title]:
                        formatter.write_text(f"(+{hidden[title]} more: --help-all)")


# --------------------------------------------------------------------------- the basics

robot_argument = click.argument(
    "robot", type=click.Path(exists=True, dir_okay=False, path_type=Path), metavar="ROBOT"
)


def _robot_moved(ctx: click.Context, _param: click.Parameter, value: str | None) -> None:
    if value is not None:
        raise click.UsageError(
            f"-r/--robot is gone: the robot file comes first, as in every command "
            f"(dynid {ctx.info_name} ROBOT LOG -o OUT)"
        )


moved_robot_option = click.option(
    "-r", "--robot", "moved_robot", hidden=True, expose_value=False, callback=_robot_moved, is_eager=True
)
"""Earlier versions of ingest and differentiate took the robot as -r: say where it went."""


def output_option(help_text: str = "Output file (written atomically; overwritten).") -> F:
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


def warn(message: str) -> None:
    """A warning on stderr (kept under -q)."""
    click.echo(f"warning: {message}", err=True)


def echo_json(data: object) -> None:
    """Print deterministic JSON on stdout (an object gets its ``schema_version``)."""
    from dynid.pipeline.common.atomic import dumps_json, with_schema_version

    click.echo(dumps_json(with_schema_version(data)), nl=False)


def comma_list(values: tuple[str, ...] | list[str] | str | None) -> tuple[str, ...]:
    """Items of a repeatable option that also takes comma lists (``--friction viscous,coulomb``)."""
    if values is None:
        return ()
    if isinstance(values, str):
        values = (values,)
    return tuple(item.strip() for value in values for item in str(value).split(",") if item.strip())


# --------------------------------------------------------------------------- --config

GROUP_TABLES = ("ingest", "differentiate")
"""Tables of a config file that hold a group of options rather than one command's."""

RENAMED_KEYS = {
    "time_unit_s": "time-unit",
    "max_masked_gap_s": "max-masked-gap",
    "rate_hz": "rate",
    "cutoff_hz": "cutoff",
    "method": "filter",
    "trim_s": "trim",
    "max_gap_s": "max-gap",
}
"""Setting names of earlier versions (dataclass field names) → the option names used now."""


def _param_key(key: str) -> str:
    return key.strip().replace("-", "_")


def _option_params(command: click.Command) -> dict[str, click.Parameter]:
    """The command's options by every name a config key may use (``cutoff``, ``filter``,
    ``check_positions``)."""
    out: dict[str, click.Parameter] = {}
    for param in command.params:
        if not isinstance(param, click.Option) or param.hidden or param.name in (None, "config_path", "help"):
            continue
        for opt in (*param.opts, *param.secondary_opts):
            name = opt.lstrip("-")
            if name.startswith("no-") and opt in param.secondary_opts:
                continue
            out[_param_key(name)] = param
        out[param.name] = param
    return out


def _known_everywhere(ctx: click.Context) -> set[str]:
    """Option names of every dynid command (to tell a typo from a key meant for another command)."""
    root = ctx.find_root().command
    known: set[str] = set()
    if isinstance(root, click.Group):
        for name in root.list_commands(ctx):
            command = root.get_command(ctx, name)
            if command is not None:
                known.update(_option_params(command))
    return known


def config_file_defaults(ctx: click.Context, path: Path) -> dict[str, Any]:
    """The default_map a config file gives the running command.

    Raises
    ------
    click.ClickException
        The file is not valid TOML, or holds a key no dynid command has (exit 1, naming the file).
    """
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except OSError as exc:
        raise click.ClickException(f"{path}: cannot read the config file ({exc.strerror or exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise click.ClickException(f"{path}: not valid TOML ({exc}); fix the file or drop --config") from None
    command = ctx.command
    params = _option_params(command)
    command_name = ctx.info_name or command.name or ""
    layers: list[tuple[str, dict[str, Any]]] = [("top level", {})]
    for key, value in data.items():
        if isinstance(value, dict):
            if key in GROUP_TABLES:
                layers.append((f"[{key}]", value))
            elif key == command_name:
                continue  # applied last, below
            # tables for other commands are theirs
        else:
            layers[0][1][key] = value
    if isinstance(data.get(command_name), dict):
        layers.append((f"[{command_name}]", data[command_name]))
    known: set[str] | None = None
    defaults: dict[str, Any] = {}
    for where, table in layers:
        for key, value in table.items():
            name = _param_key(key)
            if name in DEPRECATED_KEYS and name not in params and DEPRECATED_KEYS[name] in params:
                deprecation(f"the setting {key!r}", repr(DEPRECATED_KEYS[name].replace("_", "-")))
                name = DEPRECATED_KEYS[name]
            if where == "[differentiate]" and name == "velocity":
                raise click.ClickException(
                    f"{path}: 'velocity' in [differentiate] is now 'velocity-source' (where q̇ comes from); "
                    "'velocity' is the velocity column pattern"
                )
            param = params.get(name)
            if param is None:
                if where == f"[{command_name}]":
                    raise click.ClickException(f"{path}: {where} has no setting {key!r}" + _hint(key, params))
                if name in RENAMED_KEYS or _param_key(RENAMED_KEYS.get(name, name)) not in (
                    known := known if known is not None else _known_everywhere(ctx)
                ):
                    raise click.ClickException(
                        f"{path}: unknown setting {key!r} in {where}" + _hint(key, params)
                    )
                continue
            if param.multiple and not isinstance(value, list):
                value = [value]
            defaults[param.name] = value
    return defaults


def _hint(key: str, params: dict[str, click.Parameter]) -> str:
    from dynid.pipeline.common.suggest import did_you_mean

    renamed = RENAMED_KEYS.get(_param_key(key))
    if renamed:
        return f"; it is now called {renamed!r}"
    names = sorted(
        {
            max(p.opts, key=len).lstrip("-")
            for p in params.values()
            if isinstance(p, click.Option) and not p.hidden and p.name not in ("as_json", "output")
        }
    )
    suggestion = did_you_mean(key.strip().replace("_", "-"), names)
    if suggestion:
        return f"; {suggestion}"
    ctx = click.get_current_context(silent=True)
    command = f"dynid {ctx.info_name} --help-all" if ctx is not None else "the command's --help"
    return f"; the settings are the option names ({command} lists them)"


def _apply_config(ctx: click.Context, _param: click.Parameter, value: Path | None) -> Path | None:
    if value is not None:
        ctx.default_map = {**(ctx.default_map or {}), **config_file_defaults(ctx, value)}
    return value


config_option = click.option(
    "--config",
    "config_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    is_eager=True,
    expose_value=False,
    callback=_apply_config,
    help="TOML file setting any of this command's options by name (top level, [ingest], "
    "[differentiate] or a table named after the command); flags win.",
)


# --------------------------------------------------------------------------- log mapping (ingest)


def _ingest_decorators() -> tuple[F, ...]:
    from dynid.pipeline.logs.config import ANGLE_UNITS, DECIMAL_MARKS, TIME_UNITS
    from dynid.pipeline.logs.log import EffortKind

    return (
        click.option(
            "--time", "time", metavar="COL", default=None, help="CSV time column (default: t, time, …)."
        ),
        click.option(
            "--time-unit",
            type=choice(TIME_UNITS),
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
            "--velocity",
            metavar="PATTERN",
            default=None,
            help="Velocity columns, e.g. 'dq{i}'; 'none' skips.",
        ),
        click.option(
            "--acceleration", metavar="PATTERN", default=None, help="Acceleration columns; 'none' skips."
        ),
        click.option(
            "--effort", metavar="PATTERN", default=None, help="Effort columns, e.g. 'tau{i}'; 'none' skips."
        ),
        click.option(
            "--angle-unit", type=choice(ANGLE_UNITS), default=None, help="Unit of revolute positions [rad]."
        ),
        click.option("--delimiter", default=None, help="CSV delimiter: , ; tab space (default: sniffed)."),
        click.option(
            "--decimal",
            type=choice(DECIMAL_MARKS),
            default=None,
            help="Decimal mark of the CSV's numbers: ',' for 1,5 (then cells are split at ; or tabs) [.].",
        ),
        click.option(
            "--joint-map",
            "joint_map",
            multiple=True,
            metavar="FROM=TO[,...]",
            help="Log joint names → the robot's, literal or with {i}/{i0} as in column patterns, e.g. "
            "'fer_joint{i}=panda_joint{i}' (bags and CSV {joint} patterns; recorded in model.json).",
        ),
        click.option("--topic", default=None, help="JointState topic of a bag (default: the only one)."),
        click.option(
            "--effort-kind",
            type=choice(EffortKind),
            default=None,
            help="What effort holds (UR's ROS 2 driver with use_currents_as_efforts: current) [file's own "
            "record, else torque].",
        ),
        click.option(
            "--torque-constants",
            metavar="K1,K2,...",
            default=None,
            help="Joint-side torque per unit of current, k_t·n_r in N·m/A per joint (or one value for "
            "all): converts current efforts to joint torques, which identification needs.",
        ),
        click.option(
            "--check-positions/--no-check-positions",
            "check_positions",
            default=None,
            help="Refuse positions far outside the robot's joint limits (degrees read as rad, wrong "
            "mapping) [check]. (Was --limit-check.)",
        ),
        click.option(
            "--max-masked-gap",
            type=float,
            default=None,
            metavar="SECONDS",
            help="Longest hole masked (NaN/empty) samples may leave [max(0.02, 3 periods)].",
        ),
        *_window_decorators(),
        click.option(
            "--columns",
            metavar="NAMES|@FILE",
            default=None,
            help="Column names of a CSV without a header row, in file order, comma-separated "
            "(or @FILE: a text file with the names).",
        ),
        *_field_path_decorators(),
    )


def _field_path_decorators() -> tuple[F, ...]:
    """--position-field, --velocity-field, --effort-field, --name-field: bag messages of any type."""
    return (
        click.option(
            "--position-field",
            metavar="PATH",
            default=None,
            help="Bag topic of any type: dotted path of the positions, e.g. 'feedback.positions', "
            "'measured_joint_state.position' (DynamicJointState: an interface name).",
        ),
        click.option(
            "--velocity-field", metavar="PATH", default=None, help="Like --position-field, velocities."
        ),
        click.option(
            "--effort-field",
            metavar="PATH",
            default=None,
            help="Like --position-field, efforts (DynamicJointState: e.g. 'current', read as current).",
        ),
        click.option(
            "--name-field",
            metavar="PATH",
            default=None,
            help="Joint names' field [the name/joint_names next to the positions, else robot order].",
        ),
    )


def _window_decorators() -> tuple[F, ...]:
    return (
        click.option(
            "--window",
            "window",
            metavar="T0:T1",
            multiple=True,
            help="Keep only T0 ≤ t ≤ T1, in seconds from the log's first sample (either side may be "
            "empty: '5:', ':30'); repeat for several windows, each differentiated on its own "
            "[whole log].",
        ),
        click.option(
            "--window-abs",
            "window_abs",
            metavar="T0:T1",
            multiple=True,
            help="Like --window, in seconds of the log's own clock (CSV time column, bag header.stamp).",
        ),
    )


def window_options(func: F) -> F:
    """Only --window/--window-abs (differentiate: reads canonical logs, no mapping options)."""
    return stack(*_window_decorators())(func)


_INGEST_FIELDS = {
    "time": "time",
    "time_unit": "time_unit",
    "position": "position",
    "velocity": "velocity",
    "acceleration": "acceleration",
    "effort": "effort",
    "angle_unit": "angle_unit",
    "delimiter": "delimiter",
    "decimal": "decimal",
    "joint_map": "joint_map",
    "topic": "topic",
    "effort_kind": "effort_kind",
    "max_masked_gap": "max_masked_gap_s",
    "torque_constants": "torque_constants",
    "check_positions": "check_limits",
    "window": "window",
    "window_abs": "window_abs",
    "columns": "columns",
    "position_field": "position_field",
    "velocity_field": "velocity_field",
    "effort_field": "effort_field",
    "name_field": "name_field",
}


def ingest_options(func: F) -> F:
    """Add the log-mapping options to a command."""
    return stack(*_ingest_decorators())(func)


def ingest_config_from_options(options: dict[str, Any]) -> IngestConfig:
    """An `IngestConfig` from the parsed log-mapping options (other keys are ignored)."""
    from dynid.pipeline.errors import LogFormatError
    from dynid.pipeline.logs.config import IngestConfig

    # An unused repeatable option (--window) gives ().
    data = {
        field: options[opt]
        for opt, field in _INGEST_FIELDS.items()
        if options.get(opt) is not None and options.get(opt) != ()
    }
    try:
        return IngestConfig.from_dict(data)
    except ValueError as exc:
        raise click.UsageError(str(exc)) from None
    except LogFormatError as exc:  # a bad option value is a usage error, not a bad file
        raise click.UsageError(exc.problem.removeprefix("invalid ingest setting: ")) from None


# --------------------------------------------------------------------------- differentiation


def _differentiate_decorators() -> tuple[F, ...]:
    from dynid.pipeline.signal.differentiate import METHODS, VELOCITY_SOURCES
    from dynid.pipeline.signal.resample import RESAMPLE_METHODS

    return (
        click.option(
            "--rate", type=float, default=None, metavar="HZ", help="Grid rate [median rate of the log]."
        ),
        click.option(
            "--cutoff",
            type=CutoffType(),
            default=None,
            metavar="HZ|cv|spectrum",
            help="Low-pass cutoff (Hz), all joints; or per joint: `cv` (held-out torque, identify and "
            "batch: their default) or `spectrum` (where q meets its noise floor: the others' default).",
        ),
        click.option("--order", type=int, default=None, help="Butterworth order [4]."),
        click.option(
            "--filter",
            "filter_method",
            type=choice(METHODS),
            default=None,
            help="Zero-phase Butterworth + central differences, or Savitzky–Golay [butterworth].",
        ),
        click.option(
            "--savgol-window", type=int, default=None, help="Savitzky–Golay window (odd) [from --cutoff]."
        ),
        click.option("--savgol-polyorder", type=int, default=None, help="Savitzky–Golay degree [3]."),
        click.option(
            "--velocity-source",
            "velocity_source",
            type=choice(VELOCITY_SOURCES),
            default=None,
            help="q̇ from differentiated positions or the log's velocities [logged when the log has them, "
            "else differentiate].",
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
            "--resample", type=choice(RESAMPLE_METHODS), default=None, help="Interpolation [cubic spline]."
        ),
        click.option(
            "--unwrap/--no-unwrap", default=None, help="Unwrap continuous joints before filtering [unwrap]."
        ),
        click.option(
            "--periods",
            type=int,
            default=None,
            metavar="K",
            help="Average the K periods of a periodic excitation (trajectory --periods K) before filtering; "
            "needs --period [1: no averaging].",
        ),
        click.option(
            "--period",
            type=float,
            default=None,
            metavar="SECONDS",
            help="Period of the excitation, for --periods (1 / trajectory --base-frequency).",
        ),
        click.option(
            "--period-start",
            type=float,
            default=None,
            metavar="SECONDS",
            help="Start of the first averaged period after the log's first sample [the K periods centred].",
        ),
    )


_DIFFERENTIATE_FIELDS = {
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
    "periods": "periods",
    "period": "period_s",
    "period_start": "period_start_s",
}


def differentiate_options(func: F) -> F:
    """Add the differentiation options to a command."""
    return stack(*_differentiate_decorators())(func)


class CutoffType(click.ParamType):
    """`--cutoff`: a frequency in Hz, or the name of an automatic rule (`CUTOFF_RULES`)."""

    name = "cutoff"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> float | str:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        text = str(value).strip().lower()
        if text in CUTOFF_RULES:
            return text
        try:
            return float(text)
        except ValueError:
            self.fail(
                f"expected a cutoff in Hz or one of {', '.join(CUTOFF_RULES)}, got {value!r}", param, ctx
            )


CUTOFF_RULES = ("cv", "spectrum")
"""`--cutoff` rules: cross-validation on held-out torque, or the spectrum of q (`signal/cutoff.py`)."""


def cutoff_rule_from_options(options: dict[str, Any], default: str = "cv") -> str:
    """The automatic cutoff rule `--cutoff` names ("cv" or "spectrum"), `default` when it gives
    none or a frequency (which then wins over any rule)."""
    value = options.get("cutoff")
    return value if isinstance(value, str) else default


def differentiate_config_from_options(
    options: dict[str, Any], *, allow_cv: bool = False
) -> DifferentiationConfig:
    """A `DifferentiationConfig` from the parsed differentiation options (other keys are ignored;
    a rule name given as `--cutoff` leaves the cutoff to the data, see `cutoff_rule_from_options`;
    `cv` needs a fit, so only the commands that fit take it: `allow_cv`)."""
    from dynid.pipeline.errors import DynidError
    from dynid.pipeline.signal.differentiate import DifferentiationConfig

    if options.get("cutoff") == "cv" and not allow_cv:
        raise click.BadParameter(
            "cv chooses the cutoff by a fit's held-out torque: use it with identify or batch, "
            "or give a frequency or 'spectrum' here",
            param_hint="'--cutoff'",
        )
    data = {
        field: options[opt]
        for opt, field in _DIFFERENTIATE_FIELDS.items()
        if options.get(opt) is not None and not (opt == "cutoff" and isinstance(options[opt], str))
    }
    try:
        return DifferentiationConfig.from_dict(data)
    except ValueError as exc:
        raise click.UsageError(str(exc)) from None
    except DynidError as exc:
        raise click.UsageError(exc.problem.removeprefix("invalid differentiation setting: ")) from None


# --------------------------------------------------------------------------- regressor columns


def _parse_coulomb(value: str) -> float | None:
    """'sign' → None; 'tanh:EPS' → EPS (rad/s, positive)."""
    text = value.strip().lower()
    if text == "sign":
        return None
    if text.startswith("tanh:"):
        try:
            eps = float(text[5:])
        except ValueError:
            eps = float("nan")
        if eps > 0:
            return eps
    raise click.BadParameter(
        f"{value!r}: use 'sign' or 'tanh:EPS' with EPS > 0 in rad/s (e.g. tanh:0.01)", param_hint="--coulomb"
    )


def _regressor_decorators() -> tuple[F, ...]:
    from dynid.pipeline.dynamics.regressor import DEFAULT_FRICTION, FRICTION_KINDS

    return (
        click.option(
            "--friction",
            multiple=True,
            metavar="KIND[,KIND...]",
            help=f"Friction columns per joint, of {', '.join(FRICTION_KINDS)} (comma list or repeated; "
            f"'none' for none). [default: {','.join(DEFAULT_FRICTION)}]",
        ),
        click.option(
            "--coulomb",
            default="sign",
            show_default=True,
            metavar="sign|tanh:EPS",
            help="Coulomb friction column: sign(q̇), or the smooth tanh(q̇/EPS) (EPS in rad/s).",
        ),
        click.option(
            "--armature/--no-armature",
            default=True,
            show_default=True,
            help="Rotor-inertia column per joint. With link-side torque sensors (KUKA LWR/iiwa, Franka "
            "tau_J) rotor inertia is physically absent from the measured torque: it is then estimated "
            "near zero, or leave it out with --no-armature.",
        ),
    )


def regressor_options(func: F) -> F:
    """Add --friction, --coulomb, --armature to a command."""
    return stack(*_regressor_decorators())(func)


def regressor_options_from(options: dict[str, Any]) -> RegressorOptions:
    """A `RegressorOptions` from the parsed --friction, --coulomb, --armature values."""
    from dynid.pipeline.dynamics.regressor import DEFAULT_FRICTION, FRICTION_KINDS, RegressorOptions

    kinds = comma_list(options.get("friction"))
    unknown = sorted(set(kinds) - {*FRICTION_KINDS, "none"})
    if unknown:
        raise click.BadParameter(
            f"unknown friction kind(s) {', '.join(unknown)}; choose from {', '.join(FRICTION_KINDS)} or none",
            param_hint="--friction",
        )
    if "none" in kinds and len(set(kinds)) > 1:
        raise click.BadParameter("'none' cannot be combined with other kinds", param_hint="--friction")
    friction = DEFAULT_FRICTION if not kinds else tuple(k for k in kinds if k != "none")
    return RegressorOptions(
        friction=friction,
        coulomb_eps=_parse_coulomb(options.get("coulomb", "sign")),
        armature=options["armature"],
    )


def min_speed_option(func: F) -> F:
    """Add --min-speed (regressor, identify): rows of joint j slower than it leave joint j's equations."""
    from dynid.pipeline.estimation.rows import DEFAULT_MIN_SPEED

    return click.option(
        "--min-speed",
        type=click.FloatRange(min=0),
        default=DEFAULT_MIN_SPEED,
        show_default=True,
        metavar="RAD/S",
        help="Per joint equation, leave out the samples slower than this (rad/s or m/s): near velocity "
        "reversals sign(q̇) of an estimated velocity is unreliable. 0 keeps every row.",
    )(func)


def row_selection_from(options: dict[str, Any]) -> Any:
    """A `RowSelection` from --min-speed (None for 0: every row)."""
    from dynid.pipeline.estimation.rows import DEFAULT_MIN_SPEED, RowSelection

    value = float(options.get("min_speed", DEFAULT_MIN_SPEED))
    return RowSelection(min_speed=value) if value > 0 else None


def friction_given(options: dict[str, Any]) -> bool:
    """True when --friction (or the config file) chose the friction columns."""
    return bool(comma_list(options.get("friction")))


# --------------------------------------------------------------------------- estimation


def _solve_decorators() -> tuple[F, ...]:
    from dynid.pipeline.estimation.estimate import Weighting

    return (
        click.option(
            "--weighting",
            type=choice(Weighting),
            default=Weighting.JOINT.value,
            show_default=True,
            help="joint: WLS with per-joint weights 1/σᵢ from the OLS residuals (Gautier); none: OLS.",
        ),
        click.option(
            "--allow-rank-deficient",
            is_flag=True,
            help="Estimate only the base parameters the log excites (the others are reported, not "
            "estimated) instead of failing.",
        ),
        click.option(
            "--max-cond",
            type=click.FloatRange(min=1),
            default=None,
            help="Quality gate: exit 3 if the condition number of the column-scaled (weighted) base "
            "regressor exceeds this.",
        ),
        click.option(
            "--max-rel-std",
            type=click.FloatRange(min=0, min_open=True),
            default=None,
            metavar="PCT",
            help="Quality gate: exit 3 if any base parameter's %σ exceeds PCT.",
        ),
    )


def solve_options(func: F) -> F:
    """Add --weighting, --allow-rank-deficient, --max-cond, --max-rel-std to a command."""
    return stack(*_solve_decorators())(func)


def derivatives_option(func: F) -> F:
    """Add --derivatives (predict, validate): where the states of a log come from."""
    from dynid.pipeline.stages.predict import Derivatives

    names = [LOGGED if d is Derivatives.LOG else str(d.value) for d in Derivatives]
    return click.option(
        "--derivatives",
        type=SuggestingChoice(names, aliases={Derivatives.LOG.value: LOGGED}),
        default=Derivatives.AUTO.value,
        show_default=True,
        callback=lambda _ctx, _param, value: Derivatives.LOG.value if value == LOGGED else value,
        help="auto: a dynid states file as it is, any other log differentiated like identify did "
        "(settings in MODEL.json; τ filtered the same way); model: always differentiate like identify; "
        "logged: the log's own q̇, q̈ (as --velocity-source logged).",
    )(func)


LOGGED = "logged"
"""The word for "the log's own values" in every choice (--velocity-source, --derivatives)."""


def fail_gates(failures: list[str]) -> None:
    """Exit with status 3 naming every failed quality gate (the outputs are already written)."""
    if failures:
        from dynid.cli.main import QualityGateFailed

        raise QualityGateFailed("quality gate failed: " + "; ".join(failures))


# Options of the commands that use a model (torques, linearize, cartesian, analyze).
model_option = click.option(
    "--model",
    "model_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    metavar="MODEL.json",
    help="Identified model: its consistent standard parameters when it has them, else its base "
    "parameters (exact for torques, B, c, g). Default: the robot file's nominal parameters.",
)


def float_list(
    text: str | None, option: str, *, expected: str = "comma-separated numbers"
) -> tuple[float, ...] | None:
    """Parse 'a,b,c' into floats; a usage error (exit 2) naming the option otherwise."""
    if text is None:
        return None
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise click.BadParameter(f"expected {expected}, got {text!r}", param_hint=option) from None


def per_joint_floats(text: str | None, option: str) -> tuple[float, ...] | None:
    """`float_list` of an option that takes one value for every joint or one per joint."""
    return float_list(text, option, expected="one number or one per joint, comma-separated")


# --------------------------------------------------------------------------- physical consistency


def max_misfit_option(func: F) -> F:
    """Add --max-misfit (physical, identify): the gate on the consistent parameters' misfit."""
    from dynid.pipeline.estimation.consistent import MAX_MISFIT_SIGMA

    return click.option(
        "--max-misfit",
        "max_misfit",
        type=click.FloatRange(min=0, min_open=True),
        default=MAX_MISFIT_SIGMA,
        show_default=True,
        metavar="SIGMA",
        help="Refuse (exit 1) when the closest physically consistent parameters miss the estimate by "
        "more than SIGMA (RMS over the base parameters, in σ of the estimate); 'inf' accepts any misfit.",
    )(func)


def _drive_gain_decorators() -> tuple[F, ...]:
    return (
        click.option(
            "--drive-gains",
            type=choice(["given", "identify"]),
            default="given",
            show_default=True,
            help="given: efforts are torques, or currents times --torque-constants; identify: efforts "
            "are motor currents and the current-to-torque gains are identified from LOG and "
            "--payload-log (Gautier's known added mass).",
        ),
        click.option(
            "--payload-log",
            type=click.Path(exists=True, path_type=Path),
            default=None,
            metavar="LOADED_LOG",
            help="The same motion as LOG, recorded with the known payload on the last link.",
        ),
        click.option(
            "--payload-mass",
            type=click.FloatRange(min=0, min_open=True),
            default=None,
            metavar="KG",
            help="Mass of the known payload of --payload-log (kg).",
        ),
        click.option(
            "--payload-com",
            default=None,
            metavar="X,Y,Z",
            help="Known payload's center of mass in the last link's frame (m).  [default: 0,0,0]",
        ),
    )


def drive_gain_options(func: F) -> F:
    """Add --drive-gains, --payload-log, --payload-mass, --payload-com (identify)."""
    return stack(*_drive_gain_decorators())(func)


def drive_gain_config_from_options(options: dict[str, Any]) -> Any:
    """A `DriveGainConfig`, or None for --drive-gains given (usage errors exit 2)."""
    payload_log, payload_mass = options.get("payload_log"), options.get("payload_mass")
    if options.get("drive_gains", "given") == "given":
        for name, value in (("--payload-log", payload_log), ("--payload-mass", payload_mass)):
            if value is not None:
                raise click.UsageError(f"{name} needs --drive-gains identify")
        return None
    if payload_log is None or payload_mass is None:
        raise click.UsageError("--drive-gains identify needs --payload-log LOADED_LOG and --payload-mass KG")
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    if options.get("payload_com") is not None:
        try:
            values = tuple(float(v) for v in comma_list(options["payload_com"]))
        except ValueError:
            values = ()
        if len(values) != 3:
            raise click.BadParameter(
                f"{options['payload_com']!r}: give X,Y,Z in metres", param_hint="--payload-com"
            )
        com = (values[0], values[1], values[2])
    from dynid.pipeline.estimation.drive_gains import DriveGainConfig

    return DriveGainConfig(payload_log=Path(payload_log), payload_mass_kg=payload_mass, payload_com_m=com)


def effort_check_option(func: F) -> F:
    """Add --effort-check/--no-effort-check (identify): what the efforts mean, checked against the robot."""
    return click.option(
        "--effort-check/--no-effort-check",
        "effort_check",
        default=True,
        help="Refuse gravity-compensated efforts (UR's ROS 2 driver's default), warn about currents "
        "taken for torques [check].",
    )(func)
