"""`dynid regressor`: stack the regressor and torques of a state file into an .npz.

Also home of the regressor options shared with `identify` (`regressor_options`,
`regressor_options_from`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import click
from dynid.cli.options import output_option, robot_argument, seed_option

FRICTION_CHOICES = ("viscous", "coulomb", "offset", "none")
DEFAULT_FRICTION = ("viscous", "coulomb", "offset")


def parse_coulomb(value: str) -> float | None:
    """'sign' → None; 'tanh:EPS' → EPS (rad/s, positive). Raises click.BadParameter otherwise."""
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
    raise click.BadParameter(f"{value!r}: use 'sign' or 'tanh:EPS' with EPS > 0 in rad/s (e.g. tanh:0.01)")


def regressor_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """Click options choosing the regressor's drive columns: --friction, --coulomb, --armature."""
    func = click.option(
        "--armature/--no-armature",
        default=True,
        show_default=True,
        help="Rotor-inertia column per joint. With link-side torque sensors (KUKA LWR/iiwa, Franka tau_J) "
        "rotor inertia is physically absent from the measured torque: it is then estimated near zero, "
        "or leave it out with --no-armature.",
    )(func)
    func = click.option(
        "--coulomb",
        default="sign",
        show_default=True,
        metavar="sign|tanh:EPS",
        help="Coulomb friction column: sign(q̇), or the smooth tanh(q̇/EPS) (EPS in rad/s).",
    )(func)
    func = click.option(
        "--friction",
        type=click.Choice(FRICTION_CHOICES),
        multiple=True,
        help="Friction columns per joint (repeatable; 'none' for none). [default: viscous, coulomb, offset]",
    )(func)
    return func


def regressor_options_from(friction: tuple[str, ...], coulomb: str, armature: bool) -> Any:
    """A `RegressorOptions` from the parsed click values."""
    from dynid.pipeline.dynamics.regressor import RegressorOptions

    kinds = DEFAULT_FRICTION if not friction else tuple(f for f in friction if f != "none")
    if "none" in friction and len(set(friction)) > 1:
        raise click.BadParameter("'none' cannot be combined with other kinds", param_hint="--friction")
    return RegressorOptions(friction=kinds, coulomb_eps=parse_coulomb(coulomb), armature=armature)


@click.command(
    epilog="""\b
Example:
  dynid regressor ur5.urdf states.csv -o reg.npz --friction viscous --friction coulomb
"""
)
@robot_argument
@click.argument("states", type=click.Path(exists=True, dir_okay=False, path_type=Path), metavar="STATES.csv")
@output_option("Output .npz (the per-joint R factors of [Ȳᵢ ūᵢ], base parameters, a trace for plots).")
@regressor_options
@seed_option
def regressor(
    robot: Path,
    states: Path,
    output: Path,
    friction: tuple[str, ...],
    coulomb: str,
    armature: bool,
    seed: int,
) -> None:
    """Stack the regressor Ȳ and torques ū of STATES.csv into a regressor .npz.

    STATES.csv is a canonical state file (`dynid differentiate` output: t, q_*, qd_*,
    qdd_*, tau_*). The structural base parameters are found first (pivoted QR at random
    states within the joint limits, seeded by --seed); the stack is then reduced chunk by
    chunk to one triangular factor per joint, so memory does not grow with the log.
    """
    from dynid.cli.options import info, load_robot
    from dynid.pipeline.estimation.stack import write_stack
    from dynid.pipeline.stages.identify import stack_states_file

    options = regressor_options_from(friction, coulomb, armature)
    model = load_robot(robot)
    stack = stack_states_file(model, robot, states, options, seed=seed)
    write_stack(output, stack)
    b = stack.base
    info(
        f"{output}: {stack.n_samples} samples × {stack.n_dof} joints, {b.n_columns} columns, "
        f"{b.rank} base parameters ({len(b.unidentifiable)} columns with no effect)"
    )
