"""The peer of `bench_e2e.py`: identification as a short script with pandas, scipy and Pinocchio.

What an engineer would write without dynid, on the same columns dynid fits (10 inertial
parameters per body, then per joint armature, viscous, Coulomb sign(q̇) and offset):

1. read the CSV log with pandas;
2. zero-phase 4th-order Butterworth at 10 Hz (`scipy.signal.filtfilt`) on positions and torques,
   q̇ and q̈ by `numpy.gradient` on the sample times, 0.5 s trimmed at each end;
3. the stacked regressor by a `pinocchio.computeJointTorqueRegressor` loop plus the drive columns;
4. base columns by pivoted QR (`scipy.linalg.qr(pivoting=True)`) on the column-scaled stack;
5. OLS by `numpy.linalg.lstsq`, per-joint σ from its residuals, WLS by `lstsq`, covariance, %σ;
6. predict: read the second CSV, the same filtering and regressor loop, Y β, write a CSV.

Usage: python benchmarks/peer_identify.py ROBOT.urdf LOG1.csv LOG2.csv OUTDIR
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pinocchio as pin
import scipy.linalg
import scipy.signal


def states(path: Path, joints: list[str]):
    frame = pd.read_csv(path)
    t = frame["t"].to_numpy()
    q = frame[[f"q_{j}" for j in joints]].to_numpy()
    tau = frame[[f"tau_{j}" for j in joints]].to_numpy()
    fs = 1.0 / np.median(np.diff(t))
    b, a = scipy.signal.butter(4, 10.0, fs=fs)
    q = scipy.signal.filtfilt(b, a, q, axis=0)
    tau = scipy.signal.filtfilt(b, a, tau, axis=0)
    qd = np.gradient(q, t, axis=0)
    qdd = np.gradient(qd, t, axis=0)
    keep = slice(int(0.5 * fs), t.size - int(0.5 * fs))
    return t[keep], q[keep], qd[keep], qdd[keep], tau[keep]


def stacked_regressor(model, data, q, qd, qdd):
    n_samples, n = q.shape
    p_in = 10 * n
    w = np.zeros((n_samples, n, p_in + 4 * n))
    drive = w[:, :, p_in:].reshape(n_samples, n, n, 4)
    diag = np.arange(n)
    for k in range(n_samples):
        w[k, :, :p_in] = pin.computeJointTorqueRegressor(model, data, q[k], qd[k], qdd[k])
    drive[:, diag, diag, 0] = qdd
    drive[:, diag, diag, 1] = qd
    drive[:, diag, diag, 2] = np.sign(qd)
    drive[:, diag, diag, 3] = 1.0
    return w.reshape(n_samples * n, -1)


def main() -> None:
    robot, log1, log2, outdir = (Path(a) for a in sys.argv[1:5])
    model = pin.buildModelFromUrdf(str(robot))
    data = model.createData()
    joints = [name for name in model.names[1:]]
    n = len(joints)
    _t, q, qd, qdd, tau = states(log1, joints)
    w = stacked_regressor(model, data, q, qd, qdd)
    u = tau.reshape(-1)
    norms = np.linalg.norm(w, axis=0)
    active = np.flatnonzero(norms > 1e-10 * norms.max())
    _, r, piv = scipy.linalg.qr(w[:, active] / norms[active], mode="economic", pivoting=True)
    d = np.abs(np.diag(r))
    rank = int(np.sum(d > max(w.shape) * np.finfo(float).eps * d[0]))
    cols = np.sort(active[piv[:rank]])
    wb = w[:, cols]
    beta = np.linalg.lstsq(wb, u, rcond=None)[0]
    res = (u - wb @ beta).reshape(-1, n)
    sigma = np.sqrt((res**2).sum(axis=0) / (res.shape[0] - rank))
    weights = np.tile(1.0 / sigma, res.shape[0])
    ww = wb * weights[:, None]
    beta = np.linalg.lstsq(ww, u * weights, rcond=None)[0]
    cov = np.linalg.inv(ww.T @ ww)
    rel_std = 100 * np.sqrt(np.diag(cov)) / np.abs(beta)
    outdir.mkdir(parents=True, exist_ok=True)
    pd.DataFrame({"column": cols, "value": beta, "rel_std_pct": rel_std}).to_csv(outdir / "peer_model.csv")
    # Predict the second log with the same model.
    t2, q2, qd2, qdd2, _tau2 = states(log2, joints)
    pred = (stacked_regressor(model, data, q2, qd2, qdd2)[:, cols] @ beta).reshape(-1, n)
    pd.DataFrame(np.column_stack([t2, pred]), columns=["t", *(f"tau_{j}" for j in joints)]).to_csv(
        outdir / "peer_pred.csv", index=False
    )
    print(f"rank {rank}, beta[:3] {beta[:3]}")


if __name__ == "__main__":
    main()
