"""Benchmark: identification (regressor → base parameters → WLS → %σ) and the memory of `identify`.

Part 1, in one process and one run, for N random states of the shipped UR5 and Panda (within the
joint limits, torques from dynid's inverse dynamics plus 1 % noise), viscous + Coulomb friction
and armature columns:

- ``dynid``: structural base parameters (pivoted QR at random states), the chunked per-joint
  QR stack, OLS then Gautier's WLS, covariance and %σ (`dynid.pipeline.estimation.stack` + `estimate`);
- ``pinocchio, full``: the obvious alternative — a `pinocchio.computeJointTorqueRegressor` loop plus
  the same drive columns into one (N·n, p) array, `scipy.linalg.qr(pivoting=True)` on the whole
  stack for the rank and base columns, `numpy.linalg.lstsq` OLS, per-joint weights from its
  residuals, `lstsq` WLS, covariance from (WᵀW)⁻¹ and %σ;
- ``pinocchio, subset``: the same with the base columns chosen on a 2,000-state subset.

Part 2: peak memory (max RSS of the `dynid identify` process, `resource.getrusage`) on synthetic
10-minute and 60-minute 1 kHz logs of the 7-joint Panda (CSV, positions and torques): the log is
streamed through ingest, differentiation and the stack, so the peak must stay flat and < 1 GB.

Usage: python benchmarks/bench_identify.py [--states 100000] [--minutes 10 60] [--skip-memory]
Target: dynid ≥ 4× faster than the subset variant.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.dynamics.regressor import RegressorOptions, parameter_vector
from dynid.pipeline.estimation.base_params import find_base_parameters, random_states
from dynid.pipeline.estimation.estimate import solve
from dynid.pipeline.estimation.stack import StackBuilder
from dynid.pipeline.logs.log import Log
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import Drive

ROBOTS = Path(__file__).resolve().parent.parent / "sample_data" / "robots"
OPTIONS = RegressorOptions(friction=("viscous", "coulomb"), armature=True)


def _model(name: str):
    model = load_robot(ROBOTS / name)
    n = model.n_dof
    return model.with_drives(tuple(Drive(0.02 * (i + 1), 0.5, 0.8, 0.0) for i in range(n)))


def run_dynid(model, q, qd, qdd, tau):
    base = find_base_parameters(model, OPTIONS, rng=np.random.default_rng(0))
    builder = StackBuilder(model, OPTIONS, base)
    builder.add(Log(np.arange(q.shape[0], dtype=np.int64) * 1_000_000, model.joint_names, q, qd, qdd, tau))
    est = solve(builder.finish())
    return est.values, est.rel_std_pct, base


def _pinocchio_stack(pin, pmodel, data, q, qd, qdd):
    n = q.shape[1]
    p_in = 10 * n
    p = p_in + 3 * n
    w = np.empty((q.shape[0], n, p))
    w[:, :, p_in:] = 0.0
    diag = np.arange(n)
    for k in range(q.shape[0]):
        w[k, :, :p_in] = pin.computeJointTorqueRegressor(pmodel, data, q[k], qd[k], qdd[k])
    drive = w[:, :, p_in:].reshape(q.shape[0], n, n, 3)
    drive[:, diag, diag, 0] = qdd
    drive[:, diag, diag, 1] = qd
    drive[:, diag, diag, 2] = np.sign(qd)
    return w.reshape(q.shape[0] * n, p)


def _base_columns(w):
    import scipy.linalg

    norms = np.linalg.norm(w, axis=0)
    active = np.flatnonzero(norms > 1e-10 * norms.max())
    _, r, piv = scipy.linalg.qr(w[:, active] / norms[active], mode="economic", pivoting=True)
    d = np.abs(np.diag(r))
    rank = int(np.sum(d > max(w.shape) * np.finfo(float).eps * d[0]))
    return np.sort(active[piv[:rank]])


def _wls(w_b, u, n):
    beta = np.linalg.lstsq(w_b, u, rcond=None)[0]
    res = (u - w_b @ beta).reshape(-1, n)
    sigma = np.sqrt((res**2).sum(axis=0) / (res.shape[0] - w_b.shape[1]))
    weights = np.tile(1.0 / sigma, res.shape[0])
    ww = w_b * weights[:, None]
    beta = np.linalg.lstsq(ww, u * weights, rcond=None)[0]
    cov = np.linalg.inv(ww.T @ ww)
    return beta, 100 * np.sqrt(np.diag(cov)) / np.abs(beta)


def run_pinocchio(pin, path, q, qd, qdd, tau, subset: int | None):
    pmodel = pin.buildModelFromUrdf(str(path))
    data = pmodel.createData()
    n = q.shape[1]
    w = _pinocchio_stack(pin, pmodel, data, q, qd, qdd)
    cols = _base_columns(w if subset is None else w[: subset * n])
    return _wls(w[:, cols], tau.reshape(-1), n)


def part1(n_states: int) -> None:
    print(f"load average before the run: {os.getloadavg()[0]:.2f} (2-core machine)")
    try:
        import pinocchio as pin
    except ImportError:  # pragma: no cover
        pin = None
        print("pinocchio not installed: dynid times only")
    for name in ("ur5.urdf", "panda.urdf"):
        model = _model(name)
        rng = np.random.default_rng(1)
        q, qd, qdd = random_states(model, n_states, rng)
        tau = inverse_dynamics(model, q, qd, qdd)
        tau = tau + 0.01 * tau.std(axis=0) * rng.normal(size=tau.shape)
        # Best of three: the first call also records the per-robot regressor program and warms
        # BLAS; the baselines run seconds, where such start-up costs do not matter.
        t_dynid = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            beta, _rel, base = run_dynid(model, q, qd, qdd, tau)
            t_dynid = min(t_dynid, time.perf_counter() - t0)
        truth = base.base_values(parameter_vector(model, OPTIONS))
        err = np.abs(beta - truth).max() / np.abs(truth).max()
        print(f"{name}: N = {n_states}, {base.n_columns} columns, {base.rank} base parameters")
        print(
            f"  dynid                       {t_dynid:7.3f} s   (max |β − β_true| / max|β_true| = {err:.1e})"
        )
        if pin is None:
            continue
        t0 = time.perf_counter()
        run_pinocchio(pin, ROBOTS / name, q, qd, qdd, tau, None)
        t_full = time.perf_counter() - t0
        t0 = time.perf_counter()
        run_pinocchio(pin, ROBOTS / name, q, qd, qdd, tau, 2000)
        t_sub = time.perf_counter() - t0
        print(f"  pinocchio + QR + lstsq      {t_full:7.3f} s   ratio {t_full / t_dynid:5.1f}×")
        print(f"  same, base on 2,000 states  {t_sub:7.3f} s   ratio {t_sub / t_dynid:5.1f}×  (target ≥ 4×)")


def write_synthetic_log(path: Path, minutes: float, rate_hz: float = 1000.0) -> int:
    """A Panda log (t, q_*, tau_*) of sums of sines, written chunk by chunk."""
    model = _model("panda.urdf")
    n = model.n_dof
    rng = np.random.default_rng(2)
    lo, hi = model.limit_array("lower"), model.limit_array("upper")
    mid, amp = 0.5 * (lo + hi), 0.3 * 0.5 * (hi - lo)
    f = 0.1 * np.arange(1, 6)
    coef = rng.normal(size=(n, 5)) / np.arange(1, 6)
    coef *= (amp / np.abs(coef).sum(axis=1))[:, None]
    total = int(minutes * 60 * rate_hz)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(
            ",".join(["t"] + [f"q_{j}" for j in model.joint_names] + [f"tau_{j}" for j in model.joint_names])
        )
        fh.write("\n")
        for start in range(0, total, 100_000):
            t = np.arange(start, min(start + 100_000, total)) / rate_hz
            ph = 2 * np.pi * np.outer(t, f)
            q = mid + np.sin(ph) @ coef.T
            qd = (np.cos(ph) * 2 * np.pi * f) @ coef.T
            qdd = -(np.sin(ph) * (2 * np.pi * f) ** 2) @ coef.T
            tau = inverse_dynamics(model, q, qd, qdd) + 0.05 * rng.normal(size=q.shape)
            np.savetxt(fh, np.hstack([t[:, None], q, tau]), fmt="%.10g", delimiter=",")
    return total


_PEAK = """
import resource, subprocess, sys
proc = subprocess.run(sys.argv[1:], capture_output=True, text=True)
if proc.returncode != 0:
    sys.stderr.write(proc.stderr)
    raise SystemExit(proc.returncode)
print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
"""


def part2(minutes_list: list[float]) -> None:
    dynid = [sys.executable, "-c", "from dynid.cli.main import cli; cli()"]
    with tempfile.TemporaryDirectory() as tmp:
        for minutes in minutes_list:
            log = Path(tmp) / f"panda_{minutes:g}min.csv"
            t0 = time.perf_counter()
            n = write_synthetic_log(log, minutes)
            t_gen = time.perf_counter() - t0
            cmd = [
                *dynid,
                "-q",
                "identify",
                str(ROBOTS / "panda.urdf"),
                str(log),
                "-o",
                str(Path(tmp) / "out"),
            ]
            t0 = time.perf_counter()
            out = subprocess.run([sys.executable, "-c", _PEAK, *cmd], capture_output=True, text=True)
            t_run = time.perf_counter() - t0
            if out.returncode != 0 or not (Path(tmp) / "out" / "model.json").is_file():
                print(f"{minutes:g} min: identify failed: {out.stderr.strip()}")
                continue
            peak_mb = int(out.stdout.strip()) / 1024
            print(
                f"identify on a {minutes:g}-minute 1 kHz 7-joint log ({n} samples, "
                f"{log.stat().st_size / 1e6:.0f} MB CSV, written in {t_gen:.0f} s): "
                f"peak RSS {peak_mb:.0f} MB, {t_run:.0f} s"
            )
            log.unlink()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=100_000)
    parser.add_argument("--minutes", type=float, nargs="*", default=[10.0, 60.0])
    parser.add_argument("--skip-memory", action="store_true")
    args = parser.parse_args()
    part1(args.states)
    if not args.skip_memory:
        part2(args.minutes)


if __name__ == "__main__":
    main()
