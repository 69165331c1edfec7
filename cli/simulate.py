"""`dynid simulate`: execute a trajectory under PD control and log what the sensors see."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
from dynid.cli.options import (
    choice,
    config_option,
    echo_json,
    info,
    json_option,
    load_robot,
    output_option,
    per_joint_floats,
    robot_argument,
    seed_option,
    warn,
)
from dynid.pipeline.sim.controller import Feedforward, GainStructure
from dynid.pipeline.sim.sensors import TorqueSampling, VelocityChannel
from dynid.pipeline.stages.simulate import LOG_FORMATS

EPILOG = """\b
Examples:
  dynid simulate ur5.urdf traj.csv -o log.mcap --perturb 10 --seed 1 --json
  dynid simulate panda.urdf traj.csv -o log.csv --torque-noise 2% --encoder-bits 18 --jitter 2e-5 --drop 0.01
  dynid simulate arm.toml traj.csv -o log.mcap --truth true_params.json --current-gain 0.5

\b
Outputs: LOG (canonical CSV, or a ROS 2 MCAP bag of sensor_msgs/msg/JointState on
/joint_states, by the extension or --format) and LOG.truth.json next to it (LOG minus its
extension): the true parameter vector in the format of a parameter file (usable as --truth),
the true base parameters for the default regressor columns, and the simulation summary.

\b
Model: the true robot (ROBOT, then --truth, then --perturb) with viscous and Coulomb
friction F_c·tanh(qd/eps), integrated by RK4 at --sim-rate; a PD loop at --control-rate
with zero-order hold, gains from --bandwidth on the nominal inertia (ROBOT), optional
feedforward, torque saturation at the effort limits. The log holds quantized encoder
positions, the applied torque plus noise (or current with --current-gain), and optionally
velocities.
"""


def _noise(text: str) -> tuple[tuple[float, ...], bool]:
    relative = text.strip().endswith("%")
    values = per_joint_floats(text.strip().rstrip("%"), "--torque-noise")
    assert values is not None
    return (tuple(v / 100.0 for v in values) if relative else values), relative


@click.command(epilog=EPILOG, context_settings={"help_option_names": ["-h", "--help"]})
@robot_argument
@click.argument(
    "trajectory", type=click.Path(exists=True, dir_okay=False, path_type=Path), metavar="TRAJ.csv"
)
@output_option("Output log, .csv or .mcap (written atomically); LOG.truth.json goes next to it.")
@config_option
@click.option(
    "--format",
    "fmt",
    type=choice(LOG_FORMATS),
    default=None,
    help="Log format.  [default: from the output extension]",
)
@click.option(
    "--truth",
    "truth_file",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="Parameter file (JSON name: value) overriding the robot file's true values.",
)
@click.option(
    "--perturb",
    type=click.FloatRange(min=0, max=100, max_open=True),
    default=0.0,
    show_default=True,
    metavar="PCT",
    help="Scale each true mass, center-of-mass coordinate, central second moment and "
    "drive parameter by a random factor within ±PCT %.",
)
@seed_option
@click.option(
    "--control-rate",
    type=click.FloatRange(min=0, min_open=True),
    default=1000.0,
    show_default=True,
    help="PD loop and log rate (Hz).",
)
@click.option(
    "--sim-rate",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    help="RK4 step rate (Hz), a multiple of --control-rate.  [default: chosen from the plant's stiffness]",
)
@click.option(
    "--feedforward",
    type=choice(Feedforward),
    default="gravity",
    show_default=True,
    help="Nominal-model torque added to the PD on the desired trajectory.",
)
@click.option(
    "--bandwidth",
    type=click.FloatRange(min=0, min_open=True),
    default=10.0,
    show_default=True,
    help="Closed-loop bandwidth (Hz) of the gain rule.",
)
@click.option(
    "--damping",
    type=click.FloatRange(min=0, min_open=True),
    default=1.0,
    show_default=True,
    help="Damping ratio of the gain rule.",
)
@click.option(
    "--gains",
    "gain_structure",
    type=choice(GainStructure),
    default="scheduled",
    show_default=True,
    help="Gain rule: nominal inertia along the desired path, at the start pose, or its diagonal.",
)
@click.option(
    "--kp", default=None, metavar="K[,K...]", help="Proportional gains (N·m/rad), replacing the rule."
)
@click.option(
    "--kd", default=None, metavar="K[,K...]", help="Derivative gains (N·m·s/rad), replacing the rule."
)
@click.option(
    "--coulomb-eps",
    type=click.FloatRange(min=0, min_open=True),
    default=0.01,
    show_default=True,
    help="eps of the Coulomb friction tanh(qd/eps) (rad/s).",
)
@click.option(
    "--encoder-bits",
    type=click.IntRange(min=0, max=52),
    default=20,
    show_default=True,
    help="Encoder counts per revolution (per metre for prismatic joints) = 2^bits; 0: exact.",
)
@click.option(
    "--velocity-channel",
    type=choice(VelocityChannel),
    default="none",
    show_default=True,
    help="Log velocities: none, the true ones, or encoder backward differences.",
)
@click.option(
    "--torque-sampling",
    type=choice(TorqueSampling),
    default="average",
    show_default=True,
    help="Effort sample: the applied torque averaged over the period centred on it, or the held command.",
)
@click.option(
    "--torque-noise",
    default="1%",
    show_default=True,
    metavar="X%|NM[,NM...]",
    help="Effort noise std: a percentage of each joint's RMS torque, or N·m (one or per joint).",
)
@click.option(
    "--current-gain",
    default=None,
    metavar="G[,G...]",
    help="Log motor current = torque / G (N·m/A, one or per joint) instead of torque.",
)
@click.option(
    "--jitter",
    type=click.FloatRange(min=0),
    default=0.0,
    show_default=True,
    help="Std of the control instants' timing jitter (s).",
)
@click.option(
    "--drop",
    type=click.FloatRange(min=0, max=1, max_open=True),
    default=0.0,
    show_default=True,
    help="Probability that a sample is missing from the log.",
)
@click.option(
    "--runs",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    metavar="K",
    help="Monte-Carlo runs, each with its own truth perturbation, noise and drops (seeds spawned from "
    "--seed): writes LOG_000.mcap … LOG_<K-1>.mcap and a truth file each.",
)
@click.option(
    "--engine",
    type=click.Choice(["auto", "compiled", "numpy"]),
    default="auto",
    show_default=True,
    help="Closed-loop integrator: compiled (numba, extra dynid[fast]), numpy, or compiled when installed.",
)
@json_option
def simulate(
    robot: Path,
    trajectory: Path,
    output: Path,
    fmt: str | None,
    truth_file: Path | None,
    as_json: bool,
    seed: int,
    runs: int,
    engine: str,
    **kw: Any,
) -> None:
    """Execute TRAJ.csv on a simulated ROBOT under PD control and write the sensor log.

    Rehearse an identification (is the trajectory exciting enough for this noise?) or
    test the pipeline end to end against known truth: the truth is written next to the log.
    """
    from dynid.pipeline.dynamics.regressor import read_parameters
    from dynid.pipeline.errors import LogFormatError
    from dynid.pipeline.sim.sensors import SensorConfig
    from dynid.pipeline.sim.simulate import SimulationConfig, parse_truth_overrides
    from dynid.pipeline.stages.simulate import log_format, simulate_runs_to_files

    try:
        fmt = log_format(output, fmt)
    except LogFormatError:
        raise click.UsageError(
            f"cannot tell the log format from {output.name!r}; use --format csv|mcap"
        ) from None
    model = load_robot(robot)
    noise, relative = _noise(kw["torque_noise"])
    config = SimulationConfig(
        control_rate_hz=kw["control_rate"],
        sim_rate_hz=kw["sim_rate"],
        feedforward=Feedforward(kw["feedforward"]),
        bandwidth_hz=kw["bandwidth"],
        damping_ratio=kw["damping"],
        gain_structure=GainStructure(kw["gain_structure"]),
        kp=per_joint_floats(kw["kp"], "--kp"),
        kd=per_joint_floats(kw["kd"], "--kd"),
        coulomb_eps=kw["coulomb_eps"],
        truth_parameters=parse_truth_overrides(read_parameters(truth_file)) if truth_file else (),
        perturb_pct=kw["perturb"],
        engine=engine,
        sensors=SensorConfig(
            encoder_bits=kw["encoder_bits"],
            velocity_channel=VelocityChannel(kw["velocity_channel"]),
            torque_sampling=TorqueSampling(kw["torque_sampling"]),
            torque_noise=noise,
            torque_noise_relative=relative,
            current_gain=per_joint_floats(kw["current_gain"], "--current-gain"),
            jitter_s=kw["jitter"],
            drop_fraction=kw["drop"],
        ),
    )
    _compile_note(model, engine, runs)
    _fixed_mmap_threshold()
    written = simulate_runs_to_files(model, trajectory, output, config, seed=seed, runs=runs, fmt=fmt)
    payloads = []
    for k, files in enumerate(written):
        summary = files.summary
        worst = max(range(len(summary.joint_names)), key=lambda i: summary.tracking_max[i])
        info(
            f"simulated {summary.duration_s:g} s at {summary.control_rate_hz:g} Hz "
            f"(RK4 at {summary.sim_rate_hz:g} Hz): "
            f"{summary.n_samples} samples to {files.log}; max tracking error "
            f"{summary.tracking_max[worst]:.3g} ({summary.joint_names[worst]})",
        )
        for warning in summary.warnings:
            warn(warning)
        payload = summary.to_dict()
        payload.update({"log": str(files.log), "truth": str(files.truth), "seed": seed, "format": fmt})
        if runs > 1:
            payload["run"] = k
        payloads.append(payload)
    if as_json:
        echo_json(payloads[0] if runs == 1 else {"runs": payloads})


def _compile_note(model: Any, engine: str, runs: int) -> None:
    """Say so on stderr when the compiled kernel is about to be compiled (its cache is cold)."""
    from dynid.pipeline.sim.kernel import COMPILE_SECONDS, compile_pending

    if engine != "numpy" and model.closure is None and compile_pending(runs):
        info(
            "simulate: compiling the simulator kernel once for this installation "
            f"(about {COMPILE_SECONDS} s; later runs load it from numba's cache)"
        )


MMAP_THRESHOLD = 1 << 20
"""Bytes from which glibc's malloc maps a block (and unmaps it when freed) during `simulate`."""


def _fixed_mmap_threshold() -> None:
    """Have glibc's malloc map every block of `MMAP_THRESHOLD` or more (and unmap it when freed).

    The streamed simulation allocates and frees arrays of a piece (about 2 MB each) again and
    again; glibc raises its mmap threshold to the size of each mapped block freed, so they come
    from the heap instead, whose fragments made the peak memory creep up with the duration
    (measured: 420 MB for 600 s against 382 MB for 60 s; with the threshold fixed, 379 MB).
    Setting it (M_MMAP_THRESHOLD, −3 in malloc.h) also turns that dynamic rule off. Why 1 MiB and
    not glibc's initial 128 KiB: a mapped block is new pages, faulted in at every use, and numpy's
    temporaries of 128 KiB to 1 MiB (e.g. the CSV formatter's) then cost 10–20× their arithmetic
    (a product of 500k floats: 0.11 ms from the heap, 2.5 ms mapped); below 1 MiB they come from
    the heap, and the pieces' arrays, above it, are still mapped (measured on a 60 s Panda run:
    the log's CSV formatted in 0.11 s instead of 0.5 s; an hour's peak 437 MB against 488 MB at
    128 KiB). Not glibc: nothing to do.
    """
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("c")
    if name is None:
        return
    try:
        ctypes.CDLL(name).mallopt(-3, MMAP_THRESHOLD)
    except (OSError, AttributeError):
        return
