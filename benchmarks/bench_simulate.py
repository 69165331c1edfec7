"""Benchmark `dynid simulate`: 60 s of the 7-DOF Panda at 1 kHz control (target ≤ 12 s, ≥ 5× real time).

Run: `.venv/bin/python benchmarks/bench_simulate.py [--duration 60] [--robot panda.urdf]`.
Prints the wall and CPU time of the simulation (closed loop + sensors, as the command runs it),
the real-time factor, the flow evaluations per window, the tracking error, and the throughput of
the simulator's forward dynamics against the reference `dynamics.forward_dynamics` on the same
batch. The trajectory is a smooth multi-sine inside the joint, velocity and acceleration limits
(like `dynid trajectory` with its default 10 % margin; its optimization would dominate the timing).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from dynid.pipeline.dynamics.equations import forward_dynamics
from dynid.pipeline.logs.log import Log
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.sim.plant import Plant
from dynid.pipeline.sim.simulate import SimulationConfig, simulate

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--robot", default="panda.urdf")
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()
    model = load_robot(ROBOTS / args.robot)
    traj = multisine(model, args.duration, 1000.0)
    config = SimulationConfig(perturb_pct=10.0)

    best_wall = np.inf
    for _ in range(args.repeat):
        wall, cpu = time.perf_counter(), time.process_time()
        result = simulate(model, traj, config, rng=np.random.default_rng(1))
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        best_wall = min(best_wall, wall)
        s = result.summary
        print(
            f"{args.robot}: {s.duration_s:g} s at {s.control_rate_hz:g} Hz control, "
            f"RK4 at {s.sim_rate_hz:g} Hz: wall {wall:.2f} s, cpu {cpu:.2f} s, "
            f"real-time factor {s.duration_s / wall:.2f} (cpu-based {s.duration_s / cpu:.2f}); "
            f"{s.flow_evaluations} flow evaluations in {s.windows} windows "
            f"({s.flow_evaluations / s.windows:.2f} per window); max tracking error "
            f"{1e3 * max(s.tracking_max):.3g} mrad"
        )
    target = args.duration / 5.0
    print(
        f"best wall {best_wall:.2f} s vs target {target:.1f} s: {'OK' if best_wall <= target else 'TOO SLOW'}"
    )

    # Forward dynamics throughput on one window-sized batch: the simulator's plant vs the reference.
    rng = np.random.default_rng(2)
    batch = 2048
    q, qd, tau = (rng.uniform(-1, 1, (batch, model.n_dof)) for _ in range(3))
    plant = Plant(model, coulomb_eps=0.01)
    qc, qdc, tauc = (np.ascontiguousarray(a.T) for a in (q, qd, tau))
    timings = {}
    for name, fn in (
        ("plant", lambda: plant.acceleration(qc, qdc, tauc)),
        ("reference", lambda: forward_dynamics(model, q, qd, tau, coulomb_eps=0.01)),
    ):
        fn()
        runs = []
        for _ in range(5):
            start = time.perf_counter()
            fn()
            runs.append(time.perf_counter() - start)
        timings[name] = min(runs) / batch * 1e6
    print(
        f"forward dynamics, batch of {batch}: plant {timings['plant']:.2f} µs/state, reference "
        f"{timings['reference']:.2f} µs/state (ratio {timings['reference'] / timings['plant']:.1f})"
    )


if __name__ == "__main__":
    main()
