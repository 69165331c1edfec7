"""dynid from Python: `identify`, `predict`, `load_model`, with the command line's option names.

::

    import dynid

    result = dynid.identify("ur5.urdf", "log.mcap", cutoff=8, friction="viscous,coulomb")
    print(result.relative_error, result.parameters[0].value, result.parameters[0].std)
    result.save("model.json")
    torques = dynid.predict("ur5.urdf", result, "other_log.mcap")  # a DataFrame: t, tau_<joint>

Options are the command's (``dynid identify --help-all``), spelt with underscores (``cutoff``,
``velocity_source``, ``window=["5:35"]``, ``joint_map="fer_joint{i}=panda_joint{i}"``); values are
checked as on the command line, an unknown or invalid one raises `ValueError` saying which. A
failed stage raises the library's `dynid.pipeline.errors.DynidError` (its message is the CLI's
one line). The options are parsed by the commands' own declarations, so the API and the CLI cannot
drift apart.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import click
    import pandas as pd

    from dynid.pipeline.estimation.model_file import ModelFile

PathLike = str | Path


@dataclass(frozen=True)
class Parameter:
    """One identified base parameter: its name, value and standard deviation (σ, and %σ)."""

    name: str
    value: float
    std: float
    rel_std_pct: float
    flag: str = ""


@dataclass(frozen=True)
class JointFit:
    """The torque residual of one joint: RMS (N·m or N) and RMS relative to the joint's torque."""

    joint: str
    rms: float
    rel_rms: float


@dataclass(frozen=True)
class IdentifyResult:
    """What `identify` found.

    Attributes
    ----------
    relative_error : ‖τ - Ŷβ‖ / ‖τ‖ over every joint
    per_joint : the residual of each joint
    parameters : the base parameters, with value and σ
    model : the identified model (`save` writes it as model.json; `predict` takes it)
    outputs : the files written when `identify` was given ``output`` (empty otherwise)
    summary : the same figures as ``dynid identify --json``
    """

    relative_error: float
    per_joint: tuple[JointFit, ...]
    parameters: tuple[Parameter, ...]
    model: ModelFile
    outputs: Mapping[str, Path] = field(default_factory=dict)
    summary: Mapping[str, Any] = field(default_factory=dict)

    def save(self, path: PathLike) -> Path:
        """Write the model as model.json (atomically) and return its path."""
        from dynid.pipeline.estimation.model_file import write_model

        write_model(path, self.model)
        return Path(path)

    def parameter(self, name: str) -> Parameter:
        """The parameter called `name` (KeyError naming the nearest one otherwise)."""
        for p in self.parameters:
            if p.name == name:
                return p
        from dynid.pipeline.common.suggest import did_you_mean

        raise KeyError(f"no parameter {name!r}; {did_you_mean(name, [p.name for p in self.parameters])}")


def _command(name: str) -> click.Command:
    import click

    from dynid.cli.main import cli

    command = cli.get_command(click.Context(cli), name)
    assert command is not None, name
    return command


def parse_options(
    command_name: str, given: Mapping[str, Any], *, exclude: Iterable[str] = ()
) -> dict[str, Any]:
    """The parsed options of a command as its click declarations parse them (defaults filled in).

    Raises
    ------
    ValueError
        An option the command does not have (with the nearest name), or an invalid value.
    """
    import click

    from dynid.cli.options import _option_params, _param_key
    from dynid.pipeline.common.suggest import did_you_mean

    command = _command(command_name)
    by_name = _option_params(command)
    skipped = set(exclude)
    chosen: dict[str, Any] = {}
    for key, value in given.items():
        param = by_name.get(_param_key(key))
        if param is None or param.name in skipped:
            names = sorted({_param_key(max(p.opts, key=len).lstrip("-")) for p in by_name.values()} - skipped)
            hint = did_you_mean(key, names) or "its options: " + ", ".join(names)
            raise ValueError(f"{command_name}() has no option {key!r}; {hint}")
        if param.multiple and isinstance(value, str | Path):
            value = (value,)
        chosen[str(param.name)] = value
    ctx = click.Context(command)
    parsed: dict[str, Any] = {}
    for param in command.params:
        if not isinstance(param, click.Option) or not param.expose_value or param.name in skipped:
            continue
        name = str(param.name)
        raw = chosen[name] if name in chosen else param.get_default(ctx)
        try:
            parsed[name] = param.process_value(ctx, raw)
        except click.BadParameter as exc:
            raise ValueError(f"{name}={raw!r}: {exc.message}") from None
    return parsed


def _usage_errors_as_value_errors(call: Any) -> Any:
    import click

    try:
        return call()
    except click.UsageError as exc:  # BadParameter too: a value the option parsers refuse
        raise ValueError(exc.format_message()) from None


def identify(
    robot: PathLike, logs: PathLike | Iterable[PathLike], *, output: PathLike | None = None, **options: Any
) -> IdentifyResult:
    """Identify the base parameters of `robot` from one or more logs, like ``dynid identify``.

    Parameters
    ----------
    robot : a URDF or DH/MDH TOML file
    logs : a log (CSV, Parquet, MCAP, rosbag2, ROS 1 bag) or several
    output : a folder for model.json, report.md, report.html and states.csv, as the command
        writes; None: nothing is written (`IdentifyResult.save` writes the model)
    **options : the command's options by name (``cutoff=8``, ``friction="viscous"``,
        ``window=["5:35"]``, ``weighting="none"``, ``seed=1``)

    Returns
    -------
    IdentifyResult

    Raises
    ------
    ValueError
        An unknown option or an invalid value.
    dynid.pipeline.errors.DynidError
        A stage failed (the message names the file and the fix).
    """
    from dynid.cli.identify import run_identify
    from dynid.pipeline.estimation.summary import model_summary

    paths = (Path(logs),) if isinstance(logs, str | Path) else tuple(Path(p) for p in logs)
    parsed = parse_options("identify", options, exclude=("outdir", "as_json"))
    seed = int(parsed.pop("seed"))
    with tempfile.TemporaryDirectory(prefix="dynid-") as scratch:
        if output is None and "states" not in options:
            parsed["states"] = "none"
        outdir = Path(output) if output is not None else Path(scratch)
        result, _, _ = _usage_errors_as_value_errors(
            lambda: run_identify(Path(robot), paths, outdir, seed, parsed)
        )
    summary = model_summary(result.model_file)
    return IdentifyResult(
        relative_error=float(summary["relative_error"]),
        per_joint=tuple(JointFit(r["joint"], r["rms"], r["rel_rms"]) for r in summary["per_joint"]),
        parameters=tuple(
            Parameter(p["name"], p["value"], p["std"], p["rel_std_pct"], p["flag"])
            for p in summary["parameters"]
        ),
        model=result.model_file,
        outputs=dict(result.outputs) if output is not None else {},
        summary=summary,
    )


def load_model(path: PathLike) -> ModelFile:
    """Read a model.json written by ``dynid identify``/``solve`` (or `IdentifyResult.save`)."""
    from dynid.pipeline.estimation.model_file import read_model

    return read_model(Path(path))


def predict(
    robot: PathLike, model: IdentifyResult | ModelFile | PathLike, log: PathLike, **options: Any
) -> pd.DataFrame:
    """The joint torques `model` predicts for `log`, like ``dynid predict``.

    Parameters
    ----------
    robot : the robot file the model was identified with
    model : an `IdentifyResult`, a loaded model (`load_model`) or a model.json path
    log : a log of the robot
    **options : ``dynid predict``'s options by name (``derivatives="log"``, ``window=[...]``,
        the column mapping)

    Returns
    -------
    pandas.DataFrame
        Columns ``t`` (s, on the log's own time axis) and ``tau_<joint>`` per joint (N·m or N).
    """
    import pandas as pd

    from dynid.cli.options import ingest_config_from_options, load_robot
    from dynid.pipeline.stages.predict import Derivatives, check_model_matches, predict_to_csv

    parsed = parse_options("predict", options, exclude=("output", "as_json"))
    model_file, model_path = _model_file(model)
    robot_model = load_robot(Path(robot))
    check_model_matches(robot_model, model_file, Path(robot), model_path)
    ingest = _usage_errors_as_value_errors(lambda: ingest_config_from_options(parsed))
    with tempfile.TemporaryDirectory(prefix="dynid-") as scratch:
        out = Path(scratch) / "predicted.csv"
        predict_to_csv(
            robot_model,
            model_file,
            Path(log),
            out,
            ingest,
            derivatives=Derivatives(parsed["derivatives"]),
            model_path=model_path,
        )
        return pd.read_csv(out)


def _model_file(model: IdentifyResult | ModelFile | PathLike) -> tuple[ModelFile, Path]:
    """(the model, the path messages name it by)."""
    if isinstance(model, IdentifyResult):
        return model.model, Path("model.json")
    if isinstance(model, str | Path):
        return load_model(model), Path(model)
    return model, Path("model.json")
