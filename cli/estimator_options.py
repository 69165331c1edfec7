"""`identify --estimator`: least squares, or IDIM-IV with the experiment's reference and controller.

The controller options carry the names, meaning and defaults of `dynid simulate`'s, so the
simulation behind the instruments is the experiment's when the same values are passed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

import click
from dynid.cli.options import choice, per_joint_floats, stack

F = TypeVar("F")

ESTIMATORS = ("ls", "iv")


def estimator_options(func: F) -> F:
    """Add --estimator, --reference and the controller options of `dynid simulate`."""
    from dynid.pipeline.sim.controller import Feedforward, GainStructure

    positive = click.FloatRange(min=0, min_open=True)
    return stack(
        click.option(
            "--estimator",
            type=choice(ESTIMATORS),
            default="ls",
            show_default=True,
            help="ls: (weighted) least squares; iv: IDIM-IV (Janot, Vandanjon & Gautier 2014), "
            "instruments from closed-loop simulations of the estimate — needs --reference and the "
            "experiment's controller (the options below, as given to `dynid simulate`).",
        ),
        click.option(
            "--reference",
            type=click.Path(exists=True, dir_okay=False, path_type=Path),
            default=None,
            metavar="TRAJ.csv",
            help="The trajectory the log executed (--estimator iv).",
        ),
        click.option("--control-rate", type=positive, default=None, help="IV: PD loop rate (Hz) [1000]."),
        click.option(
            "--sim-rate", type=positive, default=None, help="IV: RK4 step rate (Hz) [from the plant]."
        ),
        click.option(
            "--feedforward",
            type=choice(Feedforward),
            default=None,
            help="IV: controller feedforward [gravity].",
        ),
        click.option("--bandwidth", type=positive, default=None, help="IV: closed-loop bandwidth (Hz) [10]."),
        click.option(
            "--damping", type=positive, default=None, help="IV: damping ratio of the gain rule [1]."
        ),
        click.option(
            "--gains",
            "gain_structure",
            type=choice(GainStructure),
            default=None,
            help="IV: gain rule [scheduled].",
        ),
        click.option("--kp", default=None, metavar="K[,K...]", help="IV: proportional gains (N·m/rad)."),
        click.option("--kd", default=None, metavar="K[,K...]", help="IV: derivative gains (N·m·s/rad)."),
        click.option(
            "--iv-iterations", type=click.IntRange(min=1), default=None, help="IV: most simulations [5]."
        ),
    )(func)


_CONTROLLER_OPTIONS = (
    "control_rate",
    "sim_rate",
    "feedforward",
    "bandwidth",
    "damping",
    "gain_structure",
    "kp",
    "kd",
)


def iv_config_from_options(options: dict[str, Any], coulomb_eps: float | None) -> Any:
    """An `IVConfig` for --estimator iv, None for ls; usage errors when the settings do not fit."""
    from dynid.pipeline.sim.controller import Feedforward, GainStructure
    from dynid.pipeline.sim.simulate import SimulationConfig
    from dynid.pipeline.stages.iv import IVConfig

    given = [o for o in (*_CONTROLLER_OPTIONS, "reference", "iv_iterations") if options.get(o) is not None]
    if options.get("estimator", "ls") != "iv":
        if given:
            flags = ", ".join(
                "--" + ("gains" if o == "gain_structure" else o.replace("_", "-")) for o in given
            )
            raise click.UsageError(f"{flags} only apply to --estimator iv")
        return None
    if options.get("reference") is None:
        raise click.UsageError(
            "--estimator iv needs --reference TRAJ.csv, the trajectory the log executed, and the "
            "experiment's controller settings (--control-rate, --feedforward, --bandwidth, ... "
            "as for dynid simulate)"
        )
    kw: dict[str, Any] = {}
    for name, field in (
        ("control_rate", "control_rate_hz"),
        ("sim_rate", "sim_rate_hz"),
        ("bandwidth", "bandwidth_hz"),
        ("damping", "damping_ratio"),
    ):
        if options.get(name) is not None:
            kw[field] = options[name]
    if options.get("feedforward") is not None:
        kw["feedforward"] = Feedforward(options["feedforward"])
    if options.get("gain_structure") is not None:
        kw["gain_structure"] = GainStructure(options["gain_structure"])
    kw["kp"] = per_joint_floats(options.get("kp"), "--kp")
    kw["kd"] = per_joint_floats(options.get("kd"), "--kd")
    if coulomb_eps is not None:
        kw["coulomb_eps"] = coulomb_eps
    extra = {} if options.get("iv_iterations") is None else {"max_iterations": options["iv_iterations"]}
    return IVConfig(reference=options["reference"], simulation=SimulationConfig(**kw), **extra)
