"""The plain Pinocchio RK4 script `dynid simulate` is compared with (benchmarks/bench_simulate_cli.py).

Run: `python benchmarks/pinocchio_simulate.py ROBOT.urdf TRAJ.csv -o LOG.csv [--substeps 1]`.

What a user would write without dynid, as one process: load the URDF with Pinocchio, read the
trajectory CSV (`dynid trajectory`'s columns t, q_*, qd_*, qdd_*), run the same controller as
`dynid simulate`'s default (PD with K_p = ω² B(q_d), K_D = 2ζω B(q_d) from `pinocchio.crba` at
the desired state, plus gravity compensation g(q_d), clipped at the effort limits, held over
each control period), the URDF's friction F_v q̇ + F_c tanh(q̇/ε) subtracted before
`pinocchio.aba`, RK4 with `--substeps` steps per control period, and write a CSV log of the
time, positions and commanded torques. `bench_simulate.pinocchio_rk4` is the same loop in memory.
"""

from __future__ import annotations

import argparse

import numpy as np
import pinocchio as pin


def read_trajectory(path: str, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times (s), desired positions and velocities (K, n) of a `dynid trajectory` CSV."""
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return data[:, 0], data[:, 1 : 1 + n], data[:, 1 + n : 1 + 2 * n]


def simulate(
    model: pin.Model, t: np.ndarray, q_des: np.ndarray, qd_des: np.ndarray, args: argparse.Namespace
) -> tuple[np.ndarray, np.ndarray]:
    """Positions and commands (K, n) at the control instants."""
    data = model.createData()
    fv, fc, eps = model.damping.copy(), model.friction.copy(), args.coulomb_eps
    limit = np.where(model.effortLimit > 0, model.effortLimit, np.inf)
    omega, zeta = 2 * np.pi * args.bandwidth, args.damping
    q, v = q_des[0].copy(), qd_des[0].copy()
    out_q, out_u = np.empty_like(q_des), np.empty_like(q_des)

    def accel(q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        return pin.aba(model, data, q, v, u - fv * v - fc * np.tanh(v / eps))

    steps = t.size - 1
    for k in range(steps + 1):
        inertia = pin.crba(model, data, q_des[k])
        inertia = np.triu(inertia) + np.triu(inertia, 1).T
        u = omega**2 * inertia @ (q_des[k] - q) + 2 * zeta * omega * inertia @ (qd_des[k] - v)
        u = np.clip(u + pin.computeGeneralizedGravity(model, data, q_des[k]), -limit, limit)
        out_q[k], out_u[k] = q, u
        if k == steps:
            break
        h = (t[k + 1] - t[k]) / args.substeps
        for _ in range(args.substeps):
            a1 = accel(q, v, u)
            v2 = v + 0.5 * h * a1
            a2 = accel(q + 0.5 * h * v, v2, u)
            v3 = v + 0.5 * h * a2
            a3 = accel(q + 0.5 * h * v2, v3, u)
            v4 = v + h * a3
            a4 = accel(q + h * v3, v4, u)
            q = q + h / 6 * (v + 2 * v2 + 2 * v3 + v4)
            v = v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    return out_q, out_u


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("robot")
    parser.add_argument("trajectory")
    parser.add_argument("-o", "--output", required=True)
    parser.add_argument("--substeps", type=int, default=1, help="RK4 steps per control period")
    parser.add_argument("--bandwidth", type=float, default=10.0, help="closed-loop bandwidth (Hz)")
    parser.add_argument("--damping", type=float, default=1.0, help="damping ratio")
    parser.add_argument("--coulomb-eps", type=float, default=0.01, help="eps of tanh(qd/eps) (rad/s)")
    args = parser.parse_args()
    model = pin.buildModelFromUrdf(args.robot)
    t, q_des, qd_des = read_trajectory(args.trajectory, model.nq)
    q, u = simulate(model, t, q_des, qd_des, args)
    names = [name for name in model.names[1:]]
    header = ",".join(["t", *(f"q_{j}" for j in names), *(f"tau_{j}" for j in names)])
    np.savetxt(args.output, np.column_stack([t, q, u]), delimiter=",", header=header, comments="")


if __name__ == "__main__":
    main()
