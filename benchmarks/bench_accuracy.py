"""Accuracy with dynid's defaults on real logs and realistic simulations, against the best fixed cutoff.

Run: `.venv/bin/python benchmarks/bench_accuracy.py [--duration 60] [--robots ur5,panda] [--mc 10]
[--cases kuka,franka,rehearsal,sign,controller,current,resonance,gravity] [--shared ../shared]`.

Every case is identified with dynid's defaults (no tuning flag: a cutoff per joint chosen by
cross-validation on held-out torque, rows with |q̇| ≥ 0.02 rad/s), plus the options that say what
the log is (column mapping, effort kind), and scored on a run or a part of a log the model was not
fitted on. Rows per case:

- `default`: `dynid identify ROBOT LOGS -o DIR`, its score, and the cutoffs of its `identify:`
  settings line (stderr; printed whole below the row);
- `--cutoff spectrum`: the q-spectrum rule (the default before cross-validation);
- `--cutoff HZ` on `FIXED_CUTOFFS_HZ` (up to 0.8·Nyquist, the cap of the cross-validation's
  candidates); `best fixed` is the grid's lowest score, the best fixed cutoff in hindsight, and
  `default/best` the ratio the issue's target puts at ≤ 1.05;
- `CV`: the cross-validation model.json records (`cutoff_selection`), within the fit's own logs:
  per joint its curve (held-out error per candidate, pooled over the folds), the cutoff chosen
  (the one-standard-error rule) and the minimum the rule starts from (of the folds' mean error,
  `best_hz`), and the chosen candidate's pooled error over the minimum's;
- `--cutoff W (CV's widest)`: the widest of the CV's per-joint choices on every joint (a
  diagnostic: what choosing per joint costs or gains against one cutoff);
- `--min-speed V` for V in `MIN_SPEEDS` (0.02 is the default) with the default cutoff: the score
  per value and default/best, on every case: does one value serve?

Score. Real logs: the overall relative RMS error (all joints, every predicted row) of
`dynid predict` against the measured torque low-passed at 10 Hz (zero-phase Butterworth, order 4),
the same target for every row, so that no row scores better by smoothing its own target
(`dynid validate` filters the measured torque like the fit: its figure, the README's reference, is
printed on the default row). Simulations: per joint the relative RMS error of the predicted
validation torques against the TRUE applied torques (noise-free, period-averaged: what the motor
produced) on the rows where the joint moves faster than 0.05 rad/s (true velocity); the maximum
over joints.

Cases:

- kuka: the KUKA LWR4+ logs (`../shared/data/kuka_lwr4/`, FloBaRoID's: link-side torque sensors,
  ≈ 200 Hz, jittered): identify on measurements 2 + 3, validate on measurement 1 (the README's
  commands); the CV row is the cross-validation within 2 + 3.
- franka: a real Franka FER ROS 2 bag (`../shared/data/franka_fer_bag/`, 30 Hz, `fer_joint{i}`
  mapped onto the Panda URDF): identify on the first 12 s, validate on the rest.
- Simulated, per robot (UR5, Panda), `--duration` s runs: `dynid trajectory` excitations (train:
  seed 1, validation: seed 2, `--max-evals 300`) executed by `dynid simulate`'s closed loop at
  1 kHz, 2^20-count encoders, no velocity channel, 1 % torque noise. The true robot is the URDF
  plus a payload on the last link (a 6 cm cube of 1.2 kg on the UR5, 0.8 kg on the Panda,
  off-centre), rotor inertia, viscous and Coulomb friction, all perturbed by ±25 % (`--perturb
  25`); the validation run has the same truth.

  - rehearsal: PD with gravity feedforward on the nominal (URDF) model, 10 Hz bandwidth, Coulomb
    friction F_c·tanh(q̇/ε) with ε = 0.01 rad/s (the simulator's defaults). Also the textbook row
    (`--cutoff 10 --min-speed 0 --weighting none`: fixed 10 Hz, all rows, OLS) and the Monte-Carlo
    coverage (`--mc K` training logs, same truth and motion, fresh noise draws: the fraction of
    (run, base parameter) pairs whose 95 % interval β̂ ± 1.96σ holds the true base parameter).
  - sign: sign-like Coulomb friction, ε = 0.001 rad/s (`--coulomb-eps 0.001`).
  - controller: another controller, full-model feedforward with diagonal gains at 5 Hz
    (`--feedforward full --gains diagonal --bandwidth 5`).
  - current: a 100 Hz motor-current log. Simulated at 1 kHz with `--current-gain 10` (N·m/A),
    then every 10th sample kept (a 100 Hz logger), commutation ripple added (2 % of the joint's
    RMS current, sin(6·100·q): 6 per motor turn, gear ratio 100; aliased at 100 Hz) and the
    current quantized to 10 mA steps; identified with `--effort-kind current --torque-constants
    10`. Scored against the true torque at the kept samples.
  - resonance: a 1 kHz link-side torque log with unmodelled high-frequency content: the true
    torque through a lightly damped sensor resonance ω²/(s² + 2ζωs + ω²), 35 Hz, ζ = 0.05 (unit
    DC gain, bilinear), then the rehearsal's noise.
  - gravity: the rehearsal's efforts minus the nominal model's g(q) at the logged positions (what
    UR's ROS 2 driver publishes by default); the expected row is dynid's refusal, printed with its
    exit code and the line naming gravity.

Simulations are cached in `--workdir` (seeds fixed); the whole run takes ≈ 10 min on 2 cores with
numba (the simulations ≈ 2 min of it). `--iv` adds the `--estimator iv` row on the
rehearsal (slow: every IV iteration simulates the training run again).
"""

from __future__ import annotations

import argparse
import json
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from click.testing import CliRunner, Result
from dynid.cli.main import cli
from dynid.pipeline.dynamics.equations import gravity_vector
from dynid.pipeline.dynamics.regressor import all_parameters, parameter_vector, read_parameters
from dynid.pipeline.estimation.model_file import read_model
from dynid.pipeline.logs.ingest import read_log_csv
from dynid.pipeline.logs.log import Log, write_log_csv
from dynid.pipeline.model.load import load_robot
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.sim import sensors as sens
from dynid.pipeline.sim.controller import Feedforward, GainStructure
from dynid.pipeline.sim.simulate import SimulationConfig, parse_truth_overrides, simulate
from scipy import signal

HERE = Path(__file__).resolve().parent
ROBOTS = HERE.parent / "sample_data" / "robots"
MIN_SPEED = 0.05
"""Scoring of simulations: rows where the joint moves faster than this (true velocity, rad/s)."""
PAYLOAD_KG = {"ur5": 1.2, "panda": 0.8}
# (armature kg·m², viscous N·m·s/rad, Coulomb N·m) per joint, before the ±25 % perturbation.
DRIVES = {
    "ur5": [(0.4, 3.0, 5.0)] * 3 + [(0.08, 0.8, 1.5)] * 3,
    "panda": [(0.3, 0.6, 1.0)] * 4 + [(0.05, 0.15, 0.4)] * 3,
}
ESTIMATORS: tuple[str, ...] = ()
TEXTBOOK = ["--cutoff", "10", "--min-speed", "0", "--weighting", "none"]
FIXED_CUTOFFS_HZ = (2, 3, 5, 7, 10, 14, 20, 28, 40)
MIN_SPEEDS = (0.0, 0.01, 0.02, 0.05, 0.1)
DEFAULT_MIN_SPEED = 0.02
"""identify's default --min-speed (rad/s): its row is the default row."""
TARGET_RATIO = 1.05
REAL_REFERENCE_HZ = 10.0
"""Real logs are scored against the measured torque low-passed here."""
KUKA_COLUMNS = ["--time", "t", "--position", "q{i}", "--velocity", "dq{i}", "--effort", "tau{i}"]
FER_MAP = ["--joint-map", "fer_joint{i}=panda_joint{i}"]
CURRENT_GAIN = 10.0
"""Joint torque per ampere (N·m/A) of the simulated current log: k_t·n_r of a geared arm."""
LOGGER_DECIMATION = 10
RIPPLE_FRACTION, RIPPLE_PER_TURN, GEAR_RATIO = 0.02, 6, 100.0
CURRENT_STEP_A = 0.01
RESONANCE_HZ, RESONANCE_ZETA = 35.0, 0.05
SIMULATIONS: dict[str, dict[str, Any]] = {
    "rehearsal": {},
    "sign": {"coulomb_eps": 0.001},
    "controller": {
        "feedforward": Feedforward.FULL,
        "gain_structure": GainStructure.DIAGONAL,
        "bandwidth_hz": 5.0,
    },
    "current": {"sensors": sens.SensorConfig(current_gain=(CURRENT_GAIN,))},
}
"""`SimulationConfig` settings of each simulation the cases are made from (the truth is set apart)."""


def _invoke(args: list[str]) -> Result:
    return CliRunner().invoke(cli, args)


def run(args: list[str]) -> str:
    res = _invoke(args)
    if res.exit_code not in (0, 3):
        detail = res.stderr or res.output or repr(res.exception)
        raise SystemExit(f"dynid {' '.join(args)} failed ({res.exit_code}): {detail}")
    return res.stderr


# --------------------------------------------------------------------------- simulated logs
def prior_parameters(robot: str, model: RobotModel) -> dict[str, float]:
    """The robot file's parameters with the payload on the last link and the drive parameters."""
    names, values = all_parameters(model)
    p = {k: float(v) for k, v in zip(names, values, strict=True)}
    last, m = model.joint_names[-1], PAYLOAD_KG[robot]
    c = np.array([0.02, -0.015, 0.04])
    inertia = m * 0.06**2 / 6 * np.eye(3) + m * (c @ c * np.eye(3) - np.outer(c, c))
    p[f"{last}.m"] += m
    for k, ci in zip(("mx", "my", "mz"), c, strict=True):
        p[f"{last}.{k}"] += m * ci
    for k, (a, b) in zip(
        ("Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz"),
        ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)),
        strict=True,
    ):
        p[f"{last}.{k}"] += inertia[a, b]
    for j, (ia, fv, fc) in zip(model.joint_names, DRIVES[robot], strict=True):
        p[f"{j}.Ia"], p[f"{j}.Fv"], p[f"{j}.Fc"] = ia, fv, fc
    return p


def _trajectories(robot: str, work: Path, duration: float) -> dict[str, Path]:
    files = {}
    for role, seed in (("train", 1), ("val", 2)):
        traj = work / f"{robot}_traj_{role}.csv"
        if not traj.exists():
            options = ["--duration", f"{duration:g}", "--seed", str(seed), "--max-evals", "300"]
            run(["trajectory", str(ROBOTS / f"{robot}.urdf"), "-o", str(traj), *options])
        files[f"traj_{role}"] = traj
    return files


def _write_run(result: Any, model: RobotModel, log_path: Path, clean_path: Path) -> None:
    """The sensor log, and the true motion with the true applied torque (period-averaged)."""
    write_log_csv(log_path, result.log)
    st = result.states
    clean = sens.sampled_torque(st.t_ns - st.t_ns[0], st.command, sens.TorqueSampling.AVERAGE)
    truth = Log(
        t_ns=result.log.t_ns, joint_names=model.joint_names, position=st.q, velocity=st.qd, effort=clean
    )
    write_log_csv(clean_path, truth)


def rehearsal(robot: str, work: Path, duration: float) -> dict[str, Path]:
    """Trajectories, the perturbed truth, the training and validation logs (cached)."""
    urdf = ROBOTS / f"{robot}.urdf"
    model = load_robot(urdf)
    files = _trajectories(robot, work, duration)
    prior = work / f"{robot}_prior.json"
    prior.write_text(json.dumps(prior_parameters(robot, model)))
    truth_json = work / f"{robot}_truth.json"
    for role, seed in (("train", 1), ("val", 2)):
        log_path, clean_path = work / f"{robot}_{role}.csv", work / f"{robot}_{role}_clean.csv"
        files[role], files[f"{role}_clean"] = log_path, clean_path
        if log_path.exists() and clean_path.exists():
            continue
        traj = read_log_csv(files[f"traj_{role}"], joint_names=model.joint_names)
        if role == "train":
            overrides, perturb = parse_truth_overrides(read_parameters(prior)), 25.0
        else:  # the same true robot as the training run
            overrides, perturb = parse_truth_overrides(read_parameters(truth_json)), 0.0
        config = SimulationConfig(truth_parameters=overrides, perturb_pct=perturb)
        result = simulate(model, traj, config, rng=np.random.default_rng(seed))
        if role == "train":
            names, values = all_parameters(result.truth)
            truth_json.write_text(json.dumps({k: float(v) for k, v in zip(names, values, strict=True)}))
        _write_run(result, model, log_path, clean_path)
    files["truth"] = truth_json
    files["urdf"] = urdf
    return files


def simulation(robot: str, work: Path, duration: float, name: str) -> dict[str, Path]:
    """The rehearsal's truth and motions simulated with `SIMULATIONS[name]` (cached)."""
    files = rehearsal(robot, work, duration)
    if name == "rehearsal":
        return files
    model = load_robot(files["urdf"])
    overrides = parse_truth_overrides(read_parameters(files["truth"]))
    config = SimulationConfig(truth_parameters=overrides, **SIMULATIONS[name])
    out = dict(files)
    for role, seed in (("train", 1), ("val", 2)):
        log_path, clean_path = (
            work / f"{robot}_{name}_sim_{role}.csv",
            work / f"{robot}_{name}_sim_{role}_clean.csv",
        )
        out[role], out[f"{role}_clean"] = log_path, clean_path
        if not (log_path.exists() and clean_path.exists()):
            traj = read_log_csv(files[f"traj_{role}"], joint_names=model.joint_names)
            _write_run(
                simulate(model, traj, config, rng=np.random.default_rng(seed)), model, log_path, clean_path
            )
    return out


def _decimated(log: Log, k: int) -> Log:
    def every(a: np.ndarray | None) -> np.ndarray | None:
        return None if a is None else a[::k]

    return log.replace(
        t_ns=log.t_ns[::k], position=log.position[::k], velocity=every(log.velocity), effort=every(log.effort)
    )


def current_logger(log: Log, truth: Log, model: RobotModel) -> tuple[Log, Log]:
    """A 100 Hz current logger: every 10th sample, commutation ripple in motor angle, 10 mA steps."""
    log, truth = _decimated(log, LOGGER_DECIMATION), _decimated(truth, LOGGER_DECIMATION)
    amplitude = RIPPLE_FRACTION * np.sqrt(np.mean(log.effort**2, axis=0))
    phase = np.arange(log.effort.shape[1], dtype=float)  # a fixed phase per joint
    ripple = amplitude * np.sin(RIPPLE_PER_TURN * GEAR_RATIO * truth.position + phase)
    current = np.round((log.effort + ripple) / CURRENT_STEP_A) * CURRENT_STEP_A
    return log.replace(effort=current), truth


def sensor_resonance(log: Log, truth: Log, model: RobotModel) -> tuple[Log, Log]:
    """The true torque through a lightly damped 2nd-order sensor, then the log's own noise."""
    rate = 1e9 / float(np.median(np.diff(log.t_ns)))
    w = 2 * rate * np.tan(np.pi * RESONANCE_HZ / rate)  # pre-warped: the resonance stays at 35 Hz
    b, a = signal.bilinear([w**2], [1.0, 2 * RESONANCE_ZETA * w, w**2], fs=rate)
    # Started at rest at the first torque (no start-up ringing).
    zi = signal.lfilter_zi(b, a)[:, None] * truth.effort[0]
    resonant, _ = signal.lfilter(b, a, truth.effort, axis=0, zi=zi)
    noise = log.effort - truth.effort
    return log.replace(effort=resonant + noise), truth


def gravity_removed(log: Log, truth: Log, model: RobotModel) -> tuple[Log, Log]:
    """The efforts minus the nominal model's g(q) at the logged positions (a driver's compensation)."""
    return log.replace(effort=log.effort - gravity_vector(model, log.position)), truth


POST: dict[str, tuple[str, Callable[[Log, Log, RobotModel], tuple[Log, Log]]]] = {
    "current": ("current", current_logger),
    "resonance": ("rehearsal", sensor_resonance),
    "gravity": ("rehearsal", gravity_removed),
}
"""Cases made by post-processing a simulation: (the simulation, the processing)."""


def simulated_logs(robot: str, work: Path, duration: float, case: str) -> dict[str, Path]:
    """The training and validation logs of a simulated case and their truths (cached)."""
    if case not in POST:
        return simulation(robot, work, duration, case)
    sim, process = POST[case]
    files = simulation(robot, work, duration, sim)
    model = load_robot(files["urdf"])
    out = dict(files)
    for role in ("train", "val"):
        log_path, clean_path = work / f"{robot}_{case}_{role}.csv", work / f"{robot}_{case}_{role}_clean.csv"
        out[role], out[f"{role}_clean"] = log_path, clean_path
        if not (log_path.exists() and clean_path.exists()):
            log = read_log_csv(files[role], joint_names=model.joint_names)
            truth = read_log_csv(files[f"{role}_clean"], joint_names=model.joint_names)
            log, truth = process(log, truth, model)
            write_log_csv(log_path, log)
            write_log_csv(clean_path, truth)
    return out


# --------------------------------------------------------------------------- cases and scores
@dataclass(frozen=True)
class Case:
    """One log set: identify on `fit`, predict `val` (both: logs then options)."""

    label: str
    robot: Path
    fit: list[str]
    val: list[str]
    rate_hz: float
    truth: Path | None = None
    """Simulated: the validation run's true torques."""
    measured: list[str] = field(default_factory=list)
    """Real: `dynid ingest` arguments reading the whole validation log (the scoring target)."""
    extra_rows: list[tuple[str, list[str]]] = field(default_factory=list)


@dataclass(frozen=True)
class Score:
    headline: float
    per_joint: np.ndarray

    def text(self) -> str:
        joints = " ".join(f"{100 * e:.3g}" for e in self.per_joint)
        return f"{100 * self.headline:7.3f} %  per joint {joints}"


def kuka_case(shared: Path) -> Case:
    folder = shared / "data" / "kuka_lwr4"
    logs = [str(folder / f"measurements_{k}.csv") for k in (2, 3)]
    val = [str(folder / "measurements_1.csv"), *KUKA_COLUMNS]
    return Case(
        "KUKA LWR4+ (real, ≈200 Hz, link-side torque): identify on measurements 2+3, validate on 1",
        folder / "kuka_lwr4.urdf",
        [*logs, *KUKA_COLUMNS],
        val,
        rate_hz=200.0,
        measured=val,
    )


def franka_case(shared: Path) -> Case:
    bag = str(shared / "data" / "franka_fer_bag" / "panda_exciting_trajectory.db3")
    return Case(
        "Franka FER bag (real, 30 Hz): identify on 0–12 s, validate on 12 s–end",
        ROBOTS / "panda.urdf",
        [bag, "--window", ":12", *FER_MAP],
        [bag, "--window", "12:", *FER_MAP],
        rate_hz=30.0,
        measured=[bag, *FER_MAP],
    )


SIM_LABELS = {
    "rehearsal": "rehearsal (PD + gravity feedforward, 10 Hz; tanh Coulomb, ε 0.01)",
    "sign": "sign Coulomb friction (--coulomb-eps 0.001)",
    "controller": "controller: --feedforward full --gains diagonal --bandwidth 5",
    "current": "100 Hz motor currents: ripple 2 %, 10 mA steps",
    "resonance": "1 kHz torque through a 35 Hz, ζ 0.05 sensor resonance",
    "gravity": "gravity-compensated efforts (τ − g_nominal(q))",
}


def simulated_case(robot: str, case: str, files: dict[str, Path], iv: bool) -> Case:
    fit_options = (
        ["--effort-kind", "current", "--torque-constants", f"{CURRENT_GAIN:g}"] if case == "current" else []
    )
    extra: list[tuple[str, list[str]]] = []
    if case == "rehearsal":
        extra += [(f"--estimator {e}", ["--estimator", e]) for e in ESTIMATORS]
        if iv:
            extra.append(("--estimator iv", ["--estimator", "iv", "--reference", str(files["traj_train"])]))
        extra.append(("textbook: " + " ".join(TEXTBOOK), TEXTBOOK))
    return Case(
        f"{robot}: {SIM_LABELS[case]}",
        files["urdf"],
        [str(files["train"]), *fit_options],
        [str(files["val"]), *fit_options],
        rate_hz=1000.0 / LOGGER_DECIMATION if case == "current" else 1000.0,
        truth=files["val_clean"],
        extra_rows=extra,
    )


def _predicted(case: Case, model_json: Path, out: Path) -> np.ndarray:
    pred_path = out / "pred.csv"
    run(["predict", str(case.robot), str(model_json), *case.val, "-o", str(pred_path)])
    return np.loadtxt(pred_path, delimiter=",", skiprows=1, ndmin=2)


def true_torque_error(case: Case, pred: np.ndarray) -> Score:
    """Simulations: per joint relative RMS error against the true torque on moving rows; the max."""
    clean = read_log_csv(case.truth, joint_names=load_robot(case.robot).joint_names)
    rate = 1e9 / float(np.median(np.diff(clean.t_ns)))
    idx = np.round((pred[:, 0] - clean.t[0]) * rate).astype(int)
    true_tau, qd = clean.effort[idx], clean.velocity[idx]
    err = np.empty(true_tau.shape[1])
    for j in range(err.size):
        m = np.abs(qd[:, j]) > MIN_SPEED
        err[j] = np.sqrt(np.mean((pred[m, 1 + j] - true_tau[m, j]) ** 2) / np.mean(true_tau[m, j] ** 2))
    return Score(float(err.max()), err)


def _measured_torque(case: Case, work: Path) -> Log:
    path = work / (re.sub(r"\W+", "_", case.label)[:60] + "_measured.csv")
    if not path.exists():
        run(["ingest", str(case.robot), *case.measured, "-o", str(path)])
    return read_log_csv(path, joint_names=load_robot(case.robot).joint_names)


def measured_torque_error(case: Case, pred: np.ndarray, work: Path) -> Score:
    """Real logs: relative RMS error against the measured torque low-passed at `REAL_REFERENCE_HZ`,
    per joint and overall (all joints, every predicted row)."""
    log = _measured_torque(case, work)
    t = pred[:, 0]
    tau = np.column_stack([np.interp(t, log.t, log.effort[:, j]) for j in range(log.effort.shape[1])])
    sos = signal.butter(4, REAL_REFERENCE_HZ, output="sos", fs=1.0 / float(np.median(np.diff(t))))
    target = signal.sosfiltfilt(sos, tau, axis=0)
    e = pred[:, 1:] - target
    per_joint = np.sqrt(np.mean(e**2, axis=0) / np.mean(target**2, axis=0))
    return Score(float(np.sqrt(np.sum(e**2) / np.sum(target**2))), per_joint)


# --------------------------------------------------------------------------- the study of one case
@dataclass(frozen=True)
class Fit:
    score: Score
    settings: str
    model_json: Path

    @property
    def cutoffs(self) -> str:
        m = re.search(r"cutoff ([\d.e+/-]+) Hz", self.settings)
        return m.group(1) if m else "?"


def fit_and_score(case: Case, options: list[str], out: Path, work: Path) -> Fit:
    stderr = run(["identify", str(case.robot), *case.fit, "-o", str(out), "--states", "none", *options])
    settings = next((line for line in stderr.splitlines() if line.startswith("identify:")), "")
    pred = _predicted(case, out / "model.json", out)
    score = (
        true_torque_error(case, pred) if case.truth is not None else measured_torque_error(case, pred, work)
    )
    return Fit(score, settings, out / "model.json")


def _row(label: str, fit: Fit, took: float) -> None:
    print(f"  {label:<34} {fit.score.text()}  [cutoff {fit.cutoffs} Hz; {took:.0f} s]")


def _timed(case: Case, options: list[str], out: Path, work: Path, label: str) -> Fit:
    t0 = time.perf_counter()
    fit = fit_and_score(case, options, out, work)
    _row(label, fit, time.perf_counter() - t0)
    return fit


def _validate_line(case: Case, model_json: Path) -> None:
    """The README's reference figure: `dynid validate` (τ filtered like the fit)."""
    res = _invoke(["-q", "validate", str(case.robot), str(model_json), *case.val, "--json"])
    if res.exit_code != 0:
        print(f"    dynid validate failed ({res.exit_code}): {(res.stderr or '').strip()}")
        return
    doc = json.loads(res.stdout)
    joints = " ".join(f"{100 * r['rel_rms']:.3g}" for r in doc["per_joint"])
    print(
        f"    dynid validate (τ filtered like the fit): overall {100 * doc['relative_error']:.3f} %, "
        f"per joint {joints}"
    )


def _cv_lines(model_json: Path) -> None:
    """The cross-validation model.json records: per joint its curve, choice and minimum."""
    sel = json.loads(model_json.read_text()).get("cutoff_selection")
    if not sel:
        print("    CV: no cutoff_selection in model.json")
        return
    cands, err = np.array(sel["candidates_hz"]), np.array(sel["error"])
    print(
        f"    CV within the fit logs ({sel['folds']} folds, {sel['n_samples']} samples, reference "
        f"{sel['reference_hz']:g} Hz): held-out error % at {'/'.join(f'{c:g}' for c in cands)} Hz "
        "(* chosen, < the minimum)"
    )
    for j, (chosen, best) in enumerate(zip(sel["chosen_hz"], sel["best_hz"], strict=True)):
        marks = ["*" if c == chosen else "<" if c == best else " " for c in cands]
        marks = ["*<" if c == chosen == best else m for c, m in zip(cands, marks, strict=True)]
        curve = " ".join(f"{100 * e:7.3f}{m:2s}" for e, m in zip(err[:, j], marks, strict=True))
        excess = err[list(cands).index(chosen), j] / err[list(cands).index(best), j] - 1
        print(
            f"      joint {j + 1}: {curve}  chosen {chosen:g} Hz, minimum {best:g} Hz, {100 * excess:+.1f} %"
        )


def _widest_choice(model_json: Path) -> float | None:
    sel = json.loads(model_json.read_text()).get("cutoff_selection")
    return max(sel["chosen_hz"]) if sel else None


def _fixed_grid(case: Case, work: Path, out: Path) -> dict[float, Fit]:
    top = 0.8 * case.rate_hz / 2
    fits = {}
    for c in (c for c in FIXED_CUTOFFS_HZ if c <= top):
        fits[float(c)] = _timed(case, ["--cutoff", str(c)], out / f"cutoff_{c}", work, f"--cutoff {c}")
    return fits


def _ratio_line(what: str, default: Fit, best_label: str, best: Fit) -> None:
    ratio = default.score.headline / best.score.headline
    verdict = "within" if ratio <= TARGET_RATIO else "NOT within"
    print(
        f"  => {what}: best {best_label} at {100 * best.score.headline:.3f} %; "
        f"default/best = {ratio:.3f} ({verdict} {100 * (TARGET_RATIO - 1):.0f} %)"
    )


def _min_speed_sweep(case: Case, default: Fit, work: Path, out: Path) -> None:
    fits = {}
    for v in MIN_SPEEDS:
        if v == DEFAULT_MIN_SPEED:
            fits[v] = default
            _row(f"--min-speed {v:g} (the default)", default, 0.0)
        else:
            fits[v] = _timed(
                case, ["--min-speed", f"{v:g}"], out / f"min_speed_{v:g}", work, f"--min-speed {v:g}"
            )
    v_best = min(fits, key=lambda v: fits[v].score.headline)
    _ratio_line("--min-speed", default, f"--min-speed {v_best:g}", fits[v_best])


def study(case: Case, work: Path) -> None:
    """Every row of one case (see the module docstring)."""
    out = work / "fits" / re.sub(r"\W+", "_", case.label)[:60]
    print(f"== {case.label}")
    default = _timed(case, [], out / "default", work, "default (cross-validation)")
    print(f"    {default.settings}")
    if case.truth is None:
        _validate_line(case, default.model_json)
    _cv_lines(default.model_json)
    widest = _widest_choice(default.model_json)
    if widest is not None:  # the same cutoff on every joint: what mixing per-joint cutoffs costs
        _timed(case, ["--cutoff", f"{widest:g}"], out / "widest", work, f"--cutoff {widest:g} (CV's widest)")
    _timed(case, ["--cutoff", "spectrum"], out / "spectrum", work, "--cutoff spectrum")
    for label, options in case.extra_rows:
        _timed(case, options, out / re.sub(r"\W+", "_", label), work, label)
    fits = _fixed_grid(case, work, out)
    c_best = min(fits, key=lambda c: fits[c].score.headline)
    _ratio_line("fixed cutoff", default, f"--cutoff {c_best:g}", fits[c_best])
    _min_speed_sweep(case, default, work, out)


def refusal_row(case: Case, work: Path) -> None:
    """A case dynid should refuse: its exit code and the line naming gravity (or, if it does not
    refuse, the score of the model it made)."""
    out = work / "fits" / re.sub(r"\W+", "_", case.label)[:60]
    print(f"== {case.label}")
    res = _invoke(["identify", str(case.robot), *case.fit, "-o", str(out), "--states", "none"])
    lines = [line for line in (res.stderr or "").splitlines() if "gravity" in line.lower()]
    if res.exit_code != 0:
        print(
            f"  default: refused, exit {res.exit_code}: {lines[0] if lines else (res.stderr or '').strip()}"
        )
        return
    pred = _predicted(case, out / "model.json", out)
    print(f"  default: NOT refused (exit 0); {true_torque_error(case, pred).text()}")


# --------------------------------------------------------------------------- Monte-Carlo coverage
def identify(files: dict[str, Path], log: Path, out: Path, extra: list[str]) -> tuple[Path, str]:
    stderr = run(["identify", str(files["urdf"]), str(log), "-o", str(out), "--states", "none", *extra])
    settings = next((line for line in stderr.splitlines() if line.startswith("identify:")), "")
    return out / "model.json", settings


def coverage(files: dict[str, Path], work: Path, robot: str, k: int, extra: list[str]) -> tuple[int, int]:
    """(covered, total) over K noise redraws of the training log, same truth and motion."""
    from dynid.pipeline.dynamics.regressor import model_with_parameters

    names = load_robot(files["urdf"]).joint_names
    noisy = read_log_csv(files["train"], joint_names=names)
    clean = read_log_csv(files["train_clean"], joint_names=names)
    std = np.std(noisy.effort - clean.effort, axis=0)
    p = read_parameters(files["truth"])
    truth_model = model_with_parameters(load_robot(files["urdf"]), tuple(p), np.array(list(p.values())))
    covered = total = 0
    for i in range(k):
        rng = np.random.default_rng(1000 + i)
        path = work / f"{robot}_mc.csv"
        write_log_csv(
            path, noisy.replace(effort=clean.effort + rng.standard_normal(clean.effort.shape) * std)
        )
        model_json, _ = identify(files, path, work / f"{robot}_mc", extra)
        mf = read_model(model_json)
        beta_true = (mf.base.combination @ parameter_vector(truth_model, mf.options))[list(mf.columns)]
        inside = np.abs(mf.values - beta_true) <= 1.96 * mf.std
        covered += int(inside.sum())
        total += inside.size
    return covered, total


# --------------------------------------------------------------------------- main
REAL_CASES = ("kuka", "franka")
SIM_CASES = ("rehearsal", "sign", "controller", "current", "resonance", "gravity")


def _arguments() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--robots", default="ur5,panda")
    ap.add_argument("--cases", default=",".join(REAL_CASES + SIM_CASES))
    ap.add_argument("--mc", type=int, default=10, help="Monte-Carlo noise redraws on the rehearsal (0: skip)")
    ap.add_argument("--workdir", type=Path, default=Path("/tmp/dynid_bench_accuracy"))
    ap.add_argument("--shared", type=Path, default=HERE.parent.parent / "shared")
    ap.add_argument("--iv", action="store_true", help="Also the --estimator iv row (slow: see above)")
    return ap.parse_args()


def real_cases(cases: list[str], shared: Path, work: Path) -> None:
    makers = {"kuka": kuka_case, "franka": franka_case}
    for name in (c for c in REAL_CASES if c in cases):
        study(makers[name](shared), work)


def simulated_cases(args: argparse.Namespace, cases: list[str], work: Path) -> None:
    for robot in args.robots.split(","):
        for name in (c for c in SIM_CASES if c in cases):
            t0 = time.perf_counter()
            files = simulated_logs(robot, work, args.duration, name)
            case = simulated_case(robot, name, files, args.iv)
            print(f"(simulated or cached in {time.perf_counter() - t0:.0f} s)")
            if name == "gravity":
                refusal_row(case, work)
                continue
            study(case, work)
            if name == "rehearsal" and args.mc:
                c, tot = coverage(files, work, robot, args.mc, [])
                print(
                    f"  Monte-Carlo coverage of the 95 % intervals (defaults, {args.mc} noise draws): "
                    f"{c}/{tot} = {100 * c / tot:.1f} %"
                )


def main() -> None:
    args = _arguments()
    cases = args.cases.split(",")
    work = args.workdir / f"{args.duration:g}s"
    work.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    real_cases(cases, args.shared, work)
    simulated_cases(args, cases, work)
    print(f"(whole run: {time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
