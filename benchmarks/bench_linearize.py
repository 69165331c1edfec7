"""Time dynid's linearization along a trajectory against Pinocchio's analytic ABA derivatives.

Both give, at N random states of the Panda with armature and viscous friction, ∂q̈/∂q, ∂q̈/∂q̇ and
M⁻¹ (dynid: A's lower blocks and B's from complex-step derivatives of its own Newton–Euler torque;
Pinocchio: `computeABADerivatives` per sample, the obvious loop). The script prints the largest
difference between them (relative to each block's largest entry) and the best of `--repeat` runs
of each side, alternating, so a load change on a shared machine hits both.

    python benchmarks/bench_linearize.py [--samples 2000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from dynid.pipeline.analysis.linearize import linearize_along
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import Drive

ROBOTS = Path(__file__).resolve().parent.parent / "sample_data" / "robots"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    import pinocchio as pin

    rng = np.random.default_rng(0)
    path = ROBOTS / "panda.urdf"
    model = load_robot(path)
    n = model.n_dof
    model = model.with_drives(tuple(Drive(armature=0.1 + 0.05 * i, viscous=1.0 + 0.2 * i) for i in range(n)))
    lower, upper = model.limit_array("lower"), model.limit_array("upper")
    q = rng.uniform(lower, upper, (args.samples, n))
    qd = rng.uniform(-2, 2, q.shape)
    qdd = rng.uniform(-5, 5, q.shape)
    pmodel = pin.buildModelFromUrdf(str(path))
    pmodel.armature = model.drive_array()[:, 0].copy()
    data = pmodel.createData()
    viscous = model.drive_array()[:, 1]

    def pinocchio() -> tuple[np.ndarray, ...]:
        d_q = np.empty((args.samples, n, n))
        d_v = np.empty_like(d_q)
        m_inv = np.empty_like(d_q)
        for k in range(args.samples):
            tau = pin.rnea(pmodel, data, q[k], qd[k], qdd[k])
            pin.computeABADerivatives(pmodel, data, q[k], qd[k], tau)
            d_q[k], d_v[k] = data.ddq_dq, data.ddq_dv
            m_inv[k] = np.triu(data.Minv) + np.triu(data.Minv, 1).T
        # viscous friction: u − F_v q̇ enters ABA, so ∂q̈/∂q̇ gains −M⁻¹ F_v
        return d_q, d_v - m_inv * viscous, m_inv

    best = {"dynid": np.inf, "pinocchio": np.inf}
    for _ in range(args.repeat):
        start = time.perf_counter()
        lin = linearize_along(model, np.arange(args.samples) * 1e-3, q, qd, qdd)
        best["dynid"] = min(best["dynid"], time.perf_counter() - start)
        start = time.perf_counter()
        ref = pinocchio()
        best["pinocchio"] = min(best["pinocchio"], time.perf_counter() - start)
    ours = (lin.A[:, n:, :n], lin.A[:, n:, n:], lin.B[:, n:])
    for label, a, b in zip(("dq̈/dq", "dq̈/dq̇", "M⁻¹"), ours, ref, strict=True):
        scale = np.abs(b).max(axis=(1, 2), keepdims=True)
        print(f"{label:8s} max |dynid − pinocchio| / max|block| = {np.max(np.abs(a - b) / scale):.2e}")
    print(
        f"{args.samples} states of the Panda: dynid {best['dynid']:.3f} s, "
        f"pinocchio computeABADerivatives loop {best['pinocchio']:.3f} s "
        f"(ratio {best['pinocchio'] / best['dynid']:.2f})"
    )


if __name__ == "__main__":
    main()
