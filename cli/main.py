"""The `dynid` command group: global options, lazy subcommands, the error-to-exit-code contract."""

from __future__ import annotations

import importlib
import logging
import sys
from typing import Any

import click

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
  3  the run finished but a quality gate you asked for failed (--max-cond, --max-rel-std, --check-limits)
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

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        # Use static summaries so help does not import every command module.
        with formatter.section("Commands"):
            formatter.write_dl([(name, COMMAND_SUMMARIES[name]) for name in COMMANDS])

    def invoke(self, ctx: click.Context) -> Any:
        from dynid.pipeline.errors import DynidError

        try:
            return super().invoke(ctx)
        except DynidError as exc:
            raise click.ClickException(str(exc)) from None
        except MemoryError:
            raise click.ClickException("out of memory; process the log in shorter pieces") from None
        except OSError as exc:
            # A file system refusal the stages did not anticipate (disk full, permissions):
            # still one line naming the file, never a traceback.
            where = f"{exc.filename}: " if exc.filename else ""
            raise click.ClickException(f"{where}{exc.strerror or exc}") from None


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
@click.pass_context
def cli(ctx: click.Context, verbose: int, quiet: int) -> None:
    """dynid: identify the dynamic parameters of robot manipulators from logs.

    Files in, files out: every stage reads and writes plain files (CSV, MCAP,
    JSON, NPZ) so stages chain in a Makefile. Data go to stdout or -o files;
    messages and progress go to stderr.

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
