"""The `dynid` command group: global options, lazy subcommands, the error-to-exit-code contract."""

from __future__ import annotations

import atexit
import gc
import importlib
import logging
import sys
from typing import Any

import click

# At exit, Python collects every reference cycle left: numba's type system and the loaded
# kernels are some 150k objects, and that collection took 0.15 s of a 1.5 s `simulate`. Frozen
# objects are left out of it (they are freed by the process's end), so the command exits at once.
atexit.register(gc.freeze)

# name -> "module:attribute"; modules are imported only when the command runs, so
# `dynid --help` stays fast and does not import numpy, scipy or toppra.
COMMANDS: dict[str, str] = {
    "trajectory": "dynid.cli.trajectory:trajectory",
    "simulate": "dynid.cli.simulate:simulate",
    "info": "dynid.cli.info:info",
    "ingest": "dynid.cli.ingest:ingest",
    "differentiate": "dynid.cli.differentiate:differentiate",
    "regressor": "dynid.cli.regressor:regressor",
    "solve": "dynid.cli.solve:solve",
    "report": "dynid.cli.report:report",
    "identify": "dynid.cli.identify:identify",
    "predict": "dynid.cli.predict:predict",
    "validate": "dynid.cli.validate:validate",
    "torques": "dynid.cli.torques:torques",
    "linearize": "dynid.cli.linearize:linearize",
    "cartesian": "dynid.cli.cartesian:cartesian",
    "analyze": "dynid.cli.analyze:analyze",
    "compare": "dynid.cli.compare:compare",
    "physical": "dynid.cli.physical:physical",
    "export": "dynid.cli.export:export",
    "payload": "dynid.cli.payload:payload",
    "batch": "dynid.cli.batch:batch",
}

COMMAND_SUMMARIES: dict[str, str] = {
    "trajectory": "Generate an exciting, limit-respecting periodic trajectory.",
    "simulate": "Execute a trajectory under PD control and log sensors (CSV or MCAP).",
    "info": "Describe logs: topics, joints, rate, gaps, static/saturated stretches.",
    "ingest": "Turn a CSV, MCAP or rosbag2 log into the canonical CSV.",
    "differentiate": "Resample, zero-phase filter and differentiate a log into states.",
    "regressor": "Stack the regressor and torques of a state file into an .npz.",
    "solve": "Weighted least squares on a stacked regressor; write model.json.",
    "report": "Write a Markdown or HTML report of an identified model.",
    "identify": "Run ingest → differentiate → regressor → solve → report in one go.",
    "predict": "Predict joint torques of a log with an identified model.",
    "validate": "Print per-joint torque errors of a model on a log it was not fitted on.",
    "torques": "Feedforward joint torques of a desired trajectory, checked against effort limits.",
    "linearize": "Linear model A, B at an equilibrium or along a trajectory.",
    "cartesian": "Operational-space model (J, Λ, μ, g_p) of a frame at a configuration.",
    "analyze": "Inertial coupling and gravity over the workspace (md/html report, JSON).",
    "compare": "Models of one robot side by side: parameter changes in σ, torque difference.",
    "physical": "Physically consistent standard parameters reproducing a model's base parameters.",
    "export": "Write a consistent model as URDF, MJCF, params.yaml/.json or a ROS 2 parameter file.",
    "payload": "Identify a payload's mass, COM and inertia with the arm's model fixed.",
    "batch": "Map many logs to regressor stacks (optionally on a Dask cluster), merge, solve.",
}

EXIT_CODES_HELP = """
\b
Exit codes:
  0  success
  1  bad input or failed stage (one line on stderr names the file and the fix)
  2  usage error (unknown option, missing argument)
  3  the run finished but a quality gate you asked for failed (--max-cond, --max-rel-std, --check-torques)
"""


class LazyGroup(click.Group):
    """A group whose subcommands are imported on first use."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        target = COMMANDS.get(cmd_name)
        if target is None:
            return None
        module_name, attr = target.split(":")
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name == module_name:
                return None
            raise
        command: click.Command = getattr(module, attr)
        return command

    def resolve_command(
        self, ctx: click.Context, args: list[str]
    ) -> tuple[str | None, click.Command | None, list[str]]:
        name = click.utils.make_str(args[0]) if args else ""
        if args and name not in COMMANDS and not name.startswith("-"):
            from dynid.pipeline.common.suggest import did_you_mean

            suggestion = did_you_mean(name, COMMANDS)
            if suggestion:
                ctx.fail(f"No such command {name!r}; {suggestion}")
        return super().resolve_command(ctx, args)

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        # -q/-v (and --json before the command) are accepted on either side of the subcommand.
        return super().parse_args(ctx, self._place_global_options(ctx, args))

    def _place_global_options(self, ctx: click.Context, args: list[str]) -> list[str]:
        """`args` with -q/-v moved before the subcommand and a leading --json moved after it."""
        position = _command_position(args)
        if position is None:
            return args
        command = self.get_command(ctx, args[position])
        if command is None:
            return args
        before, name, after = args[:position], args[position], args[position + 1 :]
        from dynid.cli.renames import replace_deprecated

        globals_after, rest = _split_global_flags(after, _options_with_values(command))
        rest = replace_deprecated(name, command, rest)
        leading_json = [a for a in before if a == "--json"]
        before = [a for a in before if a != "--json"]
        return [*before, *globals_after, name, *leading_json, *rest]

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        # Use static summaries so help does not import every command module.
        with formatter.section("Commands"):
            formatter.write_dl([(name, COMMAND_SUMMARIES[name]) for name in COMMANDS])

    def invoke(self, ctx: click.Context) -> Any:
        from dynid.pipeline.errors import DynidError

        try:
            return super().invoke(ctx)
        except DynidError as exc:
            # The library says "dynid COMMAND ROBOT LOG" where it cannot know the command.
            message = str(exc).replace("dynid COMMAND ", f"dynid {ctx.invoked_subcommand or 'COMMAND'} ")
            raise click.ClickException(message) from None
        except MemoryError:
            raise click.ClickException("out of memory; process the log in shorter pieces") from None
        except OSError as exc:
            # A file system refusal the stages did not anticipate (disk full, permissions):
            # still one line naming the file, never a traceback.
            where = f"{exc.filename}: " if exc.filename else ""
            raise click.ClickException(f"{where}{exc.strerror or exc}") from None


GLOBAL_FLAGS = ("-q", "--quiet", "-v", "--verbose")
"""The group's counted options, also accepted after the subcommand (`dynid identify ... -q`)."""


def _is_global_flag(arg: str) -> bool:
    # -qq, -vv and -qv are repeated short flags.
    return arg in GLOBAL_FLAGS or (len(arg) > 1 and arg[0] == "-" and set(arg[1:]) <= {"q", "v"})


def _command_position(args: list[str]) -> int | None:
    """Index of the subcommand name: the first argument that is not one of the group's options."""
    for index, arg in enumerate(args):
        if arg == "--":
            return None
        if not arg.startswith("-"):
            return index
    return None


def _options_with_values(command: click.Command) -> set[str]:
    """The command's option spellings that take a value (their next argument is not a flag)."""
    return {
        opt
        for param in command.params
        if isinstance(param, click.Option) and not param.is_flag and not param.count
        for opt in param.opts
    }


def _split_global_flags(args: list[str], takes_value: set[str]) -> tuple[list[str], list[str]]:
    """(-q/-v flags among a subcommand's arguments, the other arguments in order)."""
    flags: list[str] = []
    rest: list[str] = []
    index = 0
    while index < len(args):
        arg = args[index]
        if arg == "--":
            rest.extend(args[index:])
            break
        if _is_global_flag(arg):
            flags.append(arg)
        else:
            rest.append(arg)
            if arg in takes_value and index + 1 < len(args):
                rest.append(args[index + 1])
                index += 1
        index += 1
    return flags, rest


class QualityGateFailed(click.ClickException):
    """The run finished but a user-requested quality gate failed: exit status 3."""

    exit_code = 3


def _configure_logging(verbose: int, quiet: int) -> None:
    # -q silences progress and summaries but keeps warnings; -qq keeps errors only.
    level = logging.WARNING - 10 * verbose + 10 * max(0, quiet - 1)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(levelname)s: %(message)s"))
    root = logging.getLogger("dynid")
    root.handlers[:] = [handler]
    root.setLevel(max(logging.DEBUG, min(level, logging.CRITICAL)))
    root.propagate = False


@click.group(cls=LazyGroup, epilog=EXIT_CODES_HELP, context_settings={"help_option_names": ["-h", "--help"]})
# package_name: click looks the version up only when --version is given (importlib.metadata
# costs more than the rest of `dynid --help`).
@click.version_option(None, "--version", package_name="dynid", prog_name="dynid")
@click.option("-v", "--verbose", count=True, help="More messages on stderr (repeatable).")
@click.option("-q", "--quiet", count=True, help="Fewer messages; no progress bars.")
@click.option(
    "--json",
    "json_first",
    is_flag=True,
    expose_value=False,
    help="Print the command's JSON summary on stdout (same as the command's own --json).",
)
@click.pass_context
def cli(ctx: click.Context, verbose: int, quiet: int) -> None:
    """dynid: identify the dynamic parameters of robot manipulators from logs.

    Files in, files out: every stage reads and writes plain files (CSV, MCAP,
    JSON, NPZ) so stages chain in a Makefile. Data go to stdout or -o files;
    messages and progress go to stderr. -q, -v and --json may come before or
    after the command (dynid identify ROBOT LOG -o out -q).

    \b
    Example:
      dynid identify robot.urdf log.mcap -o out/ --json
    """
    from dynid.pipeline.common import progress

    _configure_logging(verbose, quiet)
    progress.set_enabled(quiet == 0)
    ctx.ensure_object(dict)
    ctx.obj["quiet"] = quiet
    ctx.obj["verbose"] = verbose


def main() -> None:  # pragma: no cover - console entry point
    cli()


if __name__ == "__main__":  # pragma: no cover - `python -m dynid.cli.main`
    main()
