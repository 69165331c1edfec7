"""Benchmark the simulator: 60 s of the 7-DOF Panda at 1 kHz against a plain Pinocchio RK4 loop.

Run: `.venv/bin/python benchmarks/bench_simulate.py [--duration 60] [--repeat 2] [--runs 8] [--numpy]`.

In one process, alternating `--repeat` times (each side keeps its best):

- dynid `simulate` (closed loop + sensors, as the command runs it) with the compiled engine
  when numba is installed (and the numpy engine with `--numpy`, or when numba is absent);
- the reference `pinocchio_rk4`: a Python loop of RK4 steps over `pinocchio.aba` with the same
  PD + gravity compensation + friction, on the same unperturbed robot;

then the largest difference between their trajectories (same accuracy), and the Monte-Carlo
batch: K runs (own ±10 % truth and noise each) against one run, in memory (`simulate_runs`)
and as the command writes them (`simulate_runs_to_files`: LOG_000.mcap … and a truth file
each), plus what each means gives on its own: the compiled kernel's K runs as SIMD lanes on
one thread, and with its default threads. The trajectory is a smooth multi-sine inside the
joint, velocity and acceleration limits. Targets: reference / dynid ≥ 2; K = 8 in ≤ 2× the
wall time of one run.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from dynid.pipeline.logs.log import Log, write_log_csv
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import Drive
from dynid.pipeline.sim import kernel
from dynid.pipeline.sim.simulate import SimulationConfig, simulate, simulate_runs
from dynid.pipeline.stages.simulate import simulate_runs_to_files

ROBOTS = Path(__file__).resolve().parents[1] / "sample_data" / "robots"


def multisine(model, duration: float, rate: float, seed: int = 0) -> Log:
    """Three harmonics per joint, starting at rest at mid-range, within 90 % of every limit."""
    rng = np.random.default_rng(seed)
    n = model.n_dof
    lo, hi = model.limit_array("lower"), model.limit_array("upper")
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    vel, acc = model.limit_array("velocity"), model.limit_array("acceleration")
    t = np.arange(round(duration * rate) + 1) / rate
    base = 2 * np.pi * 0.1
    q = np.tile(mid, (t.size, 1))
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    for k in (1, 2, 3):
        amp = rng.uniform(-1, 1, n)
        scale = 0.9 * np.minimum.reduce([0.5 * half / 3, vel / (3 * k * base), acc / (3 * (k * base) ** 2)])
        a = amp * scale
        w = k * base
        q += a * (1 - np.cos(np.outer(t, np.full(n, w))))
        qd += a * w * np.sin(np.outer(t, np.full(n, w)))
        qdd += a * w**2 * np.cos(np.outer(t, np.full(n, w)))
    return Log(
        t_ns=np.round(t * 1e9).astype(np.int64),
        joint_names=model.joint_names,
        position=q,
        velocity=qd,
        acceleration=qdd,
    )


def pinocchio_rk4(
    path: Path, model, traj: Log, config: SimulationConfig, substeps: int
) -> tuple[np.ndarray, ...]:
    """The reference: a plain Python loop of RK4 steps over `pinocchio.aba`.

    The same controller as dynid's default (PD with K_p = ω² B(q_d), K_D = 2ζω B(q_d) from
    `pinocchio.crba` on the desired state, plus gravity compensation
    `pinocchio.computeGeneralizedGravity(q_d)`, clipped at the effort limits), held over each
    control period; friction F_v q̇ + F_c tanh(q̇/ε) + F_o subtracted before ABA; armature in
    `model.armature`. Returns the states (q, q̇) at the control instants.
    """
    import pinocchio as pin

    pmodel = pin.buildModelFromUrdf(str(path))
    drives = model.drive_array()
    pmodel.armature = drives[:, 0].copy()
    data = pmodel.createData()
    fv, fc, fo = drives[:, 1], drives[:, 2], drives[:, 3]
    eps = config.coulomb_eps
    limit = model.limit_array("effort")
    limit = np.where(limit > 0, limit, np.inf)
    omega = 2 * np.pi * config.bandwidth_hz
    zeta = config.damping_ratio
    q_des, qd_des = traj.position, traj.velocity
    steps = q_des.shape[0] - 1
    h = (traj.t[1] - traj.t[0]) / substeps
    q, v = q_des[0].copy(), qd_des[0].copy()
    out_q, out_v = np.empty_like(q_des), np.empty_like(q_des)

    def accel(q, v, u):
        return pin.aba(pmodel, data, q, v, u - fv * v - fc * np.tanh(v / eps) - fo)

    for k in range(steps + 1):
        out_q[k], out_v[k] = q, v
        if k == steps:
            break
        inertia = pin.crba(pmodel, data, q_des[k])
        inertia = np.triu(inertia) + np.triu(inertia, 1).T
        u = omega**2 * inertia @ (q_des[k] - q) + 2 * zeta * omega * inertia @ (qd_des[k] - v)
        u = np.clip(u + pin.computeGeneralizedGravity(pmodel, data, q_des[k]), -limit, limit)
        for _ in range(substeps):
            a1 = accel(q, v, u)
            a2 = accel(q + 0.5 * h * v, v + 0.5 * h * a1, u)
            a3 = accel(q + 0.5 * h * (v + 0.5 * h * a1), v + 0.5 * h * a2, u)
            a4 = accel(q + h * (v + 0.5 * h * a2), v + h * a3, u)
            v2, v3, v4 = v + 0.5 * h * a1, v + 0.5 * h * a2, v + h * a3
            q = q + h / 6 * (v + 2 * v2 + 2 * v3 + v4)
            v = v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    return out_q, out_v


def _timed(fn):
    wall = time.perf_counter()
    result = fn()
    return time.perf_counter() - wall, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--robot", default="panda.urdf")
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--runs", type=int, default=8, help="Monte-Carlo runs K")
    parser.add_argument("--numpy", action="store_true", help="also time the numpy engine")
    args = parser.parse_args()
    print(f"load average before the run: {os.getloadavg()[0]:.2f} (2-core machine)")
    # Friction and rotor inertia on every joint (the URDF has none): the reference and dynid
    # simulate the same robot, unperturbed, so their trajectories must agree.
    model = load_robot(ROBOTS / args.robot)
    model = model.with_drives(tuple(Drive(0.1, 0.5, 0.5, 0.05) for _ in range(model.n_dof)))
    traj = multisine(model, args.duration, 1000.0)
    engines = ["compiled"] if kernel.available() else []
    if args.numpy or not engines:
        engines.append("numpy")
    configs = {e: SimulationConfig(coulomb_eps=0.05, engine=e) for e in engines}
    # Warm-up: numba loads (or compiles, the first time) its cached kernel.
    short = traj.replace(
        t_ns=traj.t_ns[:50],
        position=traj.position[:50],
        velocity=traj.velocity[:50],
        acceleration=traj.acceleration[:50],
    )
    simulate(model, short, configs[engines[0]], rng=np.random.default_rng(1))
    best = {e: np.inf for e in [*engines, "reference"]}
    results: dict[str, object] = {}
    substeps = None
    for k in range(args.repeat):
        walls = {}
        for e in engines:
            walls[e], results[e] = _timed(
                lambda e=e: simulate(model, traj, configs[e], rng=np.random.default_rng(1))
            )
            substeps = results[e].summary.substeps
        walls["reference"], results["reference"] = _timed(
            lambda steps=substeps: pinocchio_rk4(ROBOTS / args.robot, model, traj, configs[engines[0]], steps)
        )
        for e, w in walls.items():
            best[e] = min(best[e], w)
        print(
            f"  run {k + 1}: pinocchio RK4 loop {walls['reference']:.2f} s; "
            + "; ".join(
                f"dynid {e} {walls[e]:.2f} s, ratio {walls['reference'] / walls[e]:.2f}x" for e in engines
            )
        )
    q_ref, v_ref = results["reference"]
    for e in engines:
        st = results[e].states
        print(
            f"{args.robot} {args.duration:g} s at 1 kHz, {substeps} RK4 step(s) per period: dynid {e} best "
            f"{best[e]:.2f} s vs pinocchio RK4 loop best {best['reference']:.2f} s: ratio "
            f"{best['reference'] / best[e]:.2f}x (target >= 2x); "
            f"max |q - q_ref| {np.abs(st.q - q_ref).max():.2e} rad, "
            f"max |qd - qd_ref| {np.abs(st.qd - v_ref).max():.2e} rad/s"
        )

    # Monte-Carlo: K runs (own truth ±10 %, own noise) against one, same engine, in one process.
    mc = SimulationConfig(coulomb_eps=0.05, perturb_pct=10.0, engine=engines[0])
    # Alternating, best of --repeat each (one batch and one run meet the same machine state).
    t_one = t_k = np.inf
    for _ in range(args.repeat):
        rngs = [np.random.default_rng(s) for s in range(args.runs)]
        t_one = min(t_one, _timed(lambda: simulate_runs(model, traj, mc, rngs=[np.random.default_rng(0)]))[0])
        t_k = min(t_k, _timed(lambda rngs=rngs: simulate_runs(model, traj, mc, rngs=rngs))[0])
    print(
        f"Monte-Carlo ({engines[0]}), in memory, best of {args.repeat}: K={args.runs} runs {t_k:.2f} s "
        f"vs one run {t_one:.2f} s: "
        f"{t_k / t_one:.2f}x the wall time of one run (target <= 2x)"
    )
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder)
        write_log_csv(path / "traj.csv", traj)
        write_log_csv(path / "short.csv", short)
        # Warm-up: the imports the file stages need (pandas, mcap, zstandard), paid once per command.
        simulate_runs_to_files(model, path / "short.csv", path / "warm.mcap", mc, seed=0, runs=2)
        files = {1: np.inf, args.runs: np.inf}
        for _ in range(args.repeat):
            for k in (1, args.runs):
                wall, _ = _timed(
                    lambda k=k: simulate_runs_to_files(
                        model, path / "traj.csv", path / f"K{k}.mcap", mc, seed=0, runs=k
                    )
                )
                files[k] = min(files[k], wall)
    print(
        f"Monte-Carlo ({engines[0]}), files (MCAP + truth each, as `dynid simulate --runs`), best of "
        f"{args.repeat}: K={args.runs} {files[args.runs]:.2f} s vs one run {files[1]:.2f} s: "
        f"{files[args.runs] / files[1]:.2f}x (target <= 2x)"
    )
    if engines[0] == "compiled":
        _kernel_options(model, traj, mc, args.runs, args.repeat)


def _kernel_options(model, traj: Log, config: SimulationConfig, runs: int, repeat: int) -> None:
    """The closed-loop kernel alone: K runs as SIMD lanes on one thread, then on numba's threads."""
    import numba
    from dynid.pipeline.sim.simulate import perturbed_model

    truths = [perturbed_model(model, config.perturb_pct, np.random.default_rng(s)) for s in range(runs)]
    xd = np.vstack([traj.position.T, traj.velocity.T])
    inertia, grav = kernel.mass_and_gravity(kernel.kernel_model([model]), traj.position)
    omega = 2 * np.pi * config.bandwidth_hz
    kp = (omega**2 * inertia).transpose(1, 2, 0)
    kd = (2 * config.damping_ratio * omega * inertia).transpose(1, 2, 0)
    limit = model.limit_array("effort")
    limit = np.where(limit > 0, limit, np.inf)
    h = np.diff(traj.t_ns).astype(float) * 1e-9

    def run(models, threads):
        km = kernel.kernel_model(models)
        x0 = np.repeat(xd[:, :1].T, len(models), axis=0)
        return _timed(
            lambda: kernel.closed_loop(
                km, config.coulomb_eps, h, 1, xd, grav.T.copy(), kp, kd, limit, x0, threads=threads
            )
        )[0]

    threads = numba.get_num_threads()
    one = lanes = both = np.inf
    for _ in range(repeat):
        one = min(one, run(truths[:1], 1))
        lanes = min(lanes, run(truths, 1))
        both = min(both, run(truths, threads))
    print(
        f"kernel alone, best of {repeat}: one run {one:.2f} s; "
        f"K={runs} as SIMD lanes on 1 thread {lanes:.2f} s "
        f"({lanes / one:.2f}x); on {threads} threads {both:.2f} s ({both / one:.2f}x); "
        f"per run and RK4 stage {1e6 * lanes / runs / (4 * h.size):.2f} us batched vs "
        f"{1e6 * one / (4 * h.size):.2f} us alone"
    )
    print(f"load average after the run: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
