"""Simulate in pieces: the closed loop, the sensors and the log streamed, memory flat in duration.

`stream_runs` gives the same runs as `dynid.pipeline.sim.simulate.simulate_runs`, bit for bit
(the same logs, summaries and truths), holding a piece of `STREAM_STEPS` control periods at a
time instead of the whole run. Two passes:

1. the closed loop piece by piece (the compiled kernel restarted from the previous piece's last
   state: it is step by step, so the states are the same bits), the desired states and gains of
   each piece computed for it (row by row the same), and the sensors without the noise: the
   encoders, the velocity channel, the sampled torque and the dropped samples, each drawing its
   own generator in order (a Generator's draws in pieces are its draws at once). The whole-run
   figures (RMS torque and tracking error, the relative noise level) are reduced as they come,
   in numpy's order of the whole-array reductions (`dynid.pipeline.sim.sums`). What the log
   needs goes to a temporary spill file (the kept samples, about 3·n float64 a sample);
2. `StreamedRun.pieces` reads it back, adds the effort noise (its level known only after pass
   1 when relative) and gives the log as `Log` pieces for a streamed writer.

The numpy engine (closed chains, no numba) solves the loop whole, then streams its sensors.
"""

from __future__ import annotations

import copy
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from dynid.pipeline.common.progress import track
from dynid.pipeline.errors import SimulationError
from dynid.pipeline.logs.log import EffortKind, Log
from dynid.pipeline.logs.records import LogRecord
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.sim import kernel as sim_kernel
from dynid.pipeline.sim import sensors as sens
from dynid.pipeline.sim import simulate as sim
from dynid.pipeline.sim.plant import Plant
from dynid.pipeline.sim.sums import ColumnSums, SumOrder

STREAM_STEPS = 32768
"""Control periods integrated and measured per piece (about 10 MB of states a run)."""


class Trajectory:
    """The desired motion a streamed run follows, in memory (a `Log`): `desired(t_ns)` gives the
    desired states at control instants (int ns from the trajectory's start), as `desired_at`."""

    def __init__(self, log: Log) -> None:
        self._log = log
        self.n_samples = log.n_samples
        self.duration_s = float(log.t[-1]) if log.n_samples else 0.0

    def head(self) -> Log:
        """The trajectory, or its first samples (for the checks of `simulate_runs`)."""
        return self._log

    def whole(self) -> Log:
        """The whole trajectory as a `Log` (the numpy engine solves the loop whole)."""
        return self._log

    def desired(self, t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """q, q̇, q̈ (M, n) desired at the instants t_ns (M,) (q̈ None without accelerations)."""
        return sim.desired_at(self._log, t_ns.astype(float) * 1e-9)


class TrajectoryFile(Trajectory):
    """A trajectory CSV read once in pieces into a temporary binary copy, read back by windows.

    Memory holds the window of knots around each piece's instants, never the whole file;
    the desired states are `desired_at`'s on the whole trajectory, bit for bit (each uses the
    two knots around its time, `desired_from_knots`).
    """

    def __init__(
        self, path: str | Path, joint_names: tuple[str, ...], *, spill_dir: str | Path | None = None
    ) -> None:
        from dynid.pipeline.logs.config import IngestConfig
        from dynid.pipeline.logs.csv_reader import iter_csv

        self._times = tempfile.TemporaryFile(dir=spill_dir)  # noqa: SIM115 - closed with the object
        self._values = tempfile.TemporaryFile(dir=spill_dir)  # noqa: SIM115
        pieces = iter_csv(
            path, joint_names, IngestConfig(time_unit="s"), chunk_rows=16384, refuse_missing=True
        )
        first: Log | None = None
        count, last = 0, np.int64(0)
        for piece in pieces:
            if not piece.n_samples:
                continue
            first = piece if first is None else first
            piece.t_ns.astype(np.int64).tofile(self._times)
            signals = [piece.position, piece.velocity, piece.acceleration]
            np.hstack([a for a in signals if a is not None]).astype(np.float64).tofile(self._values)
            count += piece.n_samples
            last = piece.t_ns[-1]
        if first is None:
            from dynid.pipeline.errors import LogFormatError

            raise LogFormatError("no usable samples", path=path)
        self._first = first.replace(
            t_ns=first.t_ns[:2],
            position=first.position[:2],
            velocity=None if first.velocity is None else first.velocity[:2],
            acceleration=None if first.acceleration is None else first.acceleration[:2],
            effort=None if first.effort is None else first.effort[:2],
        )
        self._t0 = np.int64(first.t_ns[0])
        self._n = len(first.joint_names)
        self._signals = sum(a is not None for a in (first.position, first.velocity, first.acceleration))
        self.n_samples = count
        self.duration_s = float((last - self._t0).astype(np.float64) * 1e-9)
        self._times.flush()
        self._values.flush()

    def head(self) -> Log:
        return self._first

    def whole(self) -> Log:
        lo, hi = 0, self.n_samples
        t_ns, values = self._rows(lo, hi)
        return self._log_of(t_ns, values)

    def _rows(self, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
        """Knots lo..hi−1: their int ns stamps and their (m, signals·n) values, copied."""
        width = self._signals * self._n
        times = np.memmap(self._times, dtype=np.int64, mode="r", shape=(self.n_samples,))
        values = np.memmap(self._values, dtype=np.float64, mode="r", shape=(self.n_samples, width))
        t_ns, rows = np.array(times[lo:hi]), np.array(values[lo:hi])
        del times, values  # unmapped: the pages read leave the process's memory
        return t_ns, rows

    def _log_of(self, t_ns: np.ndarray, values: np.ndarray) -> Log:
        n = self._n
        parts = [values[:, i * n : (i + 1) * n] for i in range(self._signals)]
        return self._first.replace(
            t_ns=t_ns,
            position=np.ascontiguousarray(parts[0]),
            velocity=np.ascontiguousarray(parts[1]) if self._signals > 1 else None,
            acceleration=np.ascontiguousarray(parts[2]) if self._signals > 2 else None,
            effort=None,
        )

    def desired(self, t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        times = np.memmap(self._times, dtype=np.int64, mode="r", shape=(self.n_samples,))
        # Whole nanoseconds bracket the float times: two knots of margin on each side.
        lo = max(0, int(np.searchsorted(times, self._t0 + int(t_ns.min()), side="right")) - 3)
        hi = min(self.n_samples, int(np.searchsorted(times, self._t0 + int(t_ns.max()), side="right")) + 2)
        del times
        stamps, values = self._rows(lo, hi)
        knots = (stamps - self._t0).astype(np.float64) * 1e-9
        n = self._n
        parts = [values[:, i * n : (i + 1) * n] for i in range(self._signals)]
        acc = parts[2] if self._signals > 2 else None
        return sim.desired_from_knots(knots, parts[0], parts[1], acc, t_ns.astype(float) * 1e-9)

    def close(self) -> None:
        """Delete the temporary copy."""
        self._times.close()
        self._values.close()


@dataclass
class _LoopFacts:
    """What a run's summary takes from its loop (the fields of the whole-run loop result)."""

    kp0: np.ndarray
    kd0: np.ndarray
    evaluations: int = 1
    windows: int = 1


@dataclass
class _Previous:
    """The last sample measured before the current rows (the velocity and torque look back)."""

    t: np.ndarray  # (1,) int64
    q_meas: np.ndarray  # (1, n)
    command: np.ndarray  # (1, n)


class _SensorStream:
    """Pass 1 of one run's sensors: rows in, figures reduced, the kept samples spilled.

    Rows arrive in order; each is measured once the next has arrived (the sampled torque and
    the velocity difference look one instant ahead and back), the last on `finish`.
    """

    def __init__(
        self,
        model: RobotModel,
        sconf: sens.SensorConfig,
        total: int,
        limit: np.ndarray,
        spill: BinaryIO,
        rng_drop: np.random.Generator,
    ) -> None:
        n = model.n_dof
        self.sconf, self.total, self.limit, self.spill = sconf, total, limit, spill
        self.resolution = sens.encoder_resolution(model.revolute_mask, sconf.encoder_bits)
        self.kind = EffortKind.CURRENT if sconf.current_gain is not None else EffortKind.TORQUE
        self.error_sq = ColumnSums(total, n, SumOrder.SEQUENTIAL)  # q_d − q is C-ordered
        self.command_sq = ColumnSums(total, n, SumOrder.PAIRWISE)  # the commands are column-major
        self.torque_sq = ColumnSums(total, n, SumOrder.PAIRWISE)
        self.error_max = np.zeros(n)
        self.clipped = np.zeros(n, dtype=np.int64)
        self.kept = 0
        self.blocks = 0  # sets of arrays spilled
        self.row = 0  # global index of the first row not yet measured
        self.last_t = np.zeros(1, dtype=np.int64)
        self._held: tuple[np.ndarray, ...] | None = None
        self._previous: _Previous | None = None
        self.rng_drop = rng_drop

    def add(self, t: np.ndarray, q_des: np.ndarray, q: np.ndarray, qd: np.ndarray, ubar: np.ndarray) -> None:
        """Rows (m,) instants, (m, n) desired and true positions, true velocities, unsaturated commands."""
        error = q_des - q
        self.error_sq.add(error**2)
        self.error_max = np.maximum(self.error_max, np.max(np.abs(error), axis=0))
        self.clipped += np.count_nonzero(np.abs(ubar) > self.limit[None, :], axis=0)
        command = np.clip(ubar, -self.limit, self.limit)
        self.command_sq.add(command**2)
        rows: tuple[np.ndarray, ...] = (t, q, qd, command)
        if self._held is not None:
            rows = tuple(np.concatenate([h, r]) for h, r in zip(self._held, rows, strict=True))
        self._measure(*(r[:-1] for r in rows), next_t=rows[0][-1:], next_q=rows[1][-1:])
        self._held = tuple(r[-1:] for r in rows)

    def finish(self) -> None:
        """Measure the last row."""
        assert self._held is not None
        self._measure(*self._held, next_t=None, next_q=None)
        self._held = None

    def _measure(
        self,
        t: np.ndarray,
        q: np.ndarray,
        qd: np.ndarray,
        command: np.ndarray,
        *,
        next_t: np.ndarray | None,
        next_q: np.ndarray | None,
    ) -> None:
        """Encoders, velocity, sampled torque and drops of rows self.row.., spilled (kept ones)."""
        m = t.shape[0]
        if m == 0:
            return
        q_meas = sens.quantize(q, self.resolution)
        velocity = self._velocity(t, q_meas, qd, next_t, next_q)
        torque = self._torque(t, command, next_t)
        self.torque_sq.add(np.square(torque))
        keep = self._keep(m)
        self.kept += int(keep.sum())
        arrays = [keep, t[keep], q_meas[keep], torque[keep]]
        if velocity is not None:
            arrays.append(velocity[keep])
        for arr in arrays:
            np.save(self.spill, arr, allow_pickle=False)
        self.blocks += 1
        self._previous = _Previous(t[-1:], q_meas[-1:], command[-1:])
        self.last_t = t[-1:]
        self.row += m

    def _keep(self, m: int) -> np.ndarray:
        """`sens.kept_samples` of rows self.row..+m: the first and last of the run always kept."""
        keep = np.ones(m, dtype=bool)
        drop, total = self.sconf.drop_fraction, self.total
        if drop > 0 and total > 2:
            lo, hi = max(self.row, 1), min(self.row + m, total - 1)
            if hi > lo:
                keep[lo - self.row : hi - self.row] = self.rng_drop.random(hi - lo) >= drop
        return keep

    def _velocity(
        self,
        t: np.ndarray,
        q_meas: np.ndarray,
        qd: np.ndarray,
        next_t: np.ndarray | None,
        next_q: np.ndarray | None,
    ) -> np.ndarray | None:
        """`sens.velocity_measurement` of these rows (the backward difference over the actual spacing)."""
        channel = self.sconf.velocity_channel
        if channel is sens.VelocityChannel.NONE:
            return None
        if channel is sens.VelocityChannel.TRUE:
            return np.array(qd, dtype=float)
        prev = self._previous
        tt = t if prev is None else np.concatenate([prev.t, t])
        qq = q_meas if prev is None else np.concatenate([prev.q_meas, q_meas])
        diff = np.diff(qq, axis=0) / (np.diff(tt).astype(float) * 1e-9)[:, None]
        if prev is not None:
            return diff
        # Row 0 repeats row 1's difference (from the next row when it is not among these).
        if t.shape[0] > 1:
            first = diff[:1]
        else:
            assert next_t is not None
            assert next_q is not None
            step = np.diff(np.concatenate([t, next_t])).astype(float) * 1e-9
            first = (sens.quantize(next_q, self.resolution) - q_meas) / step[:, None]
        return np.concatenate([first, diff])

    def _torque(self, t: np.ndarray, command: np.ndarray, next_t: np.ndarray | None) -> np.ndarray:
        """`sens.sampled_torque` of these rows: the held commands averaged over the centred period."""
        if self.sconf.torque_sampling is sens.TorqueSampling.COMMAND:
            return np.array(command, dtype=float)
        prev = self._previous
        out = np.array(command, dtype=float)
        tt = t if prev is None else np.concatenate([prev.t, t])
        cc = command if prev is None else np.concatenate([prev.command, command])
        ahead = tt if next_t is None else np.concatenate([tt, next_t])
        periods = np.diff(ahead).astype(float)
        after = periods[: tt.size - 1]  # H_{k-1} of each row k ≥ 1 here
        before = periods[1 : tt.size] if next_t is not None else np.concatenate([periods, periods[-1:]])[1:]
        weight_prev = after / (after + before)
        mixed = weight_prev[:, None] * cc[:-1] + (1.0 - weight_prev)[:, None] * cc[1:]
        if prev is None:
            out[1:] = mixed
        else:
            out[:] = mixed
        return out


@dataclass
class StreamedRun:
    """One simulated run after pass 1: its truth and summary, and its log to read piece by piece.

    `pieces()` gives the log (what `SimulationResult.log` holds) as consecutive `Log` pieces;
    `record` is the log's records (`SimulationResult.log.record`), `signals` the per-joint
    signals it has. `close()` deletes the spill file (also done once `pieces()` is exhausted).
    """

    truth: RobotModel
    summary: sim.SimulationSummary
    record: LogRecord
    joint_names: tuple[str, ...]
    signals: tuple[str, ...]
    effort_kind: EffortKind
    source: str
    _spill: BinaryIO
    _rng_noise: np.random.Generator
    _noise_std: np.ndarray
    _gain: np.ndarray | None
    _blocks: int
    _has_velocity: bool

    def pieces(self) -> Iterator[Log]:
        """The log, piece by piece (pass 2: the effort noise added in the whole run's draw order)."""
        spill = self._spill
        spill.seek(0)
        n = len(self.joint_names)
        try:
            for _ in range(self._blocks):
                keep, t, q_meas, torque = (np.load(spill, allow_pickle=False) for _ in range(4))
                velocity = np.load(spill, allow_pickle=False) if self._has_velocity else None
                noise = self._rng_noise.standard_normal((keep.size, n))[keep]
                effort = torque + noise * self._noise_std
                if self._gain is not None:
                    effort = effort / self._gain
                if not t.size:
                    continue
                yield Log(
                    t_ns=sim.LOG_EPOCH_NS + t,
                    joint_names=self.joint_names,
                    position=q_meas,
                    velocity=velocity,
                    effort=effort,
                    effort_kind=self.effort_kind,
                    source=self.source,
                    record=self.record,
                )
        finally:
            self.close()

    def close(self) -> None:
        """Delete the spill file."""
        self._spill.close()


@dataclass
class _Stream:
    """One run while pass 1 runs."""

    truth: RobotModel
    rng_noise: np.random.Generator
    instants: sens.ControlInstants
    replay: sens.ControlInstants
    sensors: _SensorStream
    plant: Plant
    substeps: int = 1
    loop: Any = None
    facts: _LoopFacts | None = None
    state: np.ndarray | None = None  # (2n,) at the last instant integrated
    rows: int = field(default=0)


def stream_runs(
    model: RobotModel,
    trajectory: Log | Trajectory,
    config: sim.SimulationConfig,
    *,
    rngs: list[np.random.Generator],
    steps: int | None = None,
    spill_dir: str | Path | None = None,
) -> list[StreamedRun]:
    """`simulate_runs` in pieces of `steps` control periods: the same runs, bit for bit.

    Parameters
    ----------
    model, trajectory, config, rngs
        As `dynid.pipeline.sim.simulate.simulate_runs`.
    steps : int, optional
        Control periods per piece (memory grows with it, the result does not); default
        `STREAM_STEPS`.
    spill_dir : path, optional
        Folder of the temporary spill files (default: the system's temporary folder).

    Returns
    -------
    list of StreamedRun, one per generator.
    """
    steps = STREAM_STEPS if steps is None else steps
    if steps < 1:
        raise ValueError(f"steps must be at least 1, got {steps}")
    source = trajectory if isinstance(trajectory, Trajectory) else Trajectory(trajectory)
    compiled = sim._check_request(model, source.head(), config)
    duration = source.duration_s
    limit = model.limit_array("effort")
    limit = np.where(limit > 0, limit, np.inf)
    streams = [_new_stream(model, config, rng, duration, limit, spill_dir) for rng in rngs]
    if compiled:
        _integrate_streamed(streams, model, source, config, limit, steps)
    else:
        _integrate_whole(streams, model, source.whole(), config, steps)
    return [_finished(model, config, s) for s in streams]


def _new_stream(
    model: RobotModel,
    config: sim.SimulationConfig,
    rng: np.random.Generator,
    duration: float,
    limit: np.ndarray,
    spill_dir: str | Path | None,
) -> _Stream:
    """A run's truth, generators and sensor pass (`simulate_runs`' `_new_runs`, streamed)."""
    rng_truth, rng_jitter, rng_noise, rng_drop = rng.spawn(4)
    truth = sim.true_model(model, config.truth_parameters, config.perturb_pct, rng_truth)
    rate, jitter = config.control_rate_hz, config.sensors.jitter_s
    replay = sens.ControlInstants(duration, rate, jitter, copy.deepcopy(rng_jitter))
    instants = sens.ControlInstants(duration, rate, jitter, rng_jitter)
    spill = tempfile.TemporaryFile(dir=spill_dir)  # noqa: SIM115 - closed by StreamedRun.close
    sensors = _SensorStream(model, config.sensors, instants.count, limit, spill, rng_drop)
    return _Stream(truth, rng_noise, instants, replay, sensors, Plant(truth, coulomb_eps=config.coulomb_eps))


def _replay_poses(stream: _Stream) -> tuple[np.ndarray, np.ndarray]:
    """The stability check's instants (64 spread over the run) and the first two instants."""
    total = stream.replay.count
    idx = np.unique(np.linspace(0, total - 1, 64).round().astype(int))
    picked = np.empty(idx.size, dtype=np.int64)
    first = np.empty(0, dtype=np.int64)
    start = 0
    while start < total:
        piece = stream.replay.take(1 << 20)
        if start == 0:
            first = piece[:2]
        inside = (idx >= start) & (idx < start + piece.size)
        picked[inside] = piece[idx[inside] - start]
        start += piece.size
    return picked, first


def _prepare(
    streams: list[_Stream],
    model: RobotModel,
    source: Trajectory,
    config: sim.SimulationConfig,
    compiled: bool,
) -> dict[int, tuple[list[_Stream], sim.GainSchedule]]:
    """Each run's RK4 sub-steps and loop, its stability checked; the runs grouped by time grid."""
    nominal = Plant(model, coulomb_eps=config.coulomb_eps)
    period = 1.0 / config.control_rate_hz
    grids: dict[int, tuple[list[_Stream], sim.GainSchedule]] = {}
    shared = config.sensors.jitter_s == 0  # every run has the same instants
    for k, stream in enumerate(streams):
        picked, first = _replay_poses(stream)
        start = sim.grid_piece(model, nominal, config, source.desired(first), compiled)
        key = 0 if shared else k
        if key not in grids:
            grids[key] = ([], sim.nominal_schedule(model, nominal, config, start.q_des[0]))
        group, schedule = grids[key]
        group.append(stream)
        stream.substeps = sim._choose_substeps(
            stream.plant, start.q_des[0], period, config.substeps, model.joint_names
        )
        stream.loop = sim._Loop(
            stream.plant,
            schedule,
            stream.sensors.limit,
            stream.substeps,
            config.tolerance,
            config.tolerance * config.control_rate_hz,
        )
        # One small window per pose (a window over all of them would span the whole trajectory).
        at = [source.desired(np.array([t, t])) for t in picked]
        xd = np.vstack([np.concatenate([d[0][:1] for d in at]).T, np.concatenate([d[1][:1] for d in at]).T])
        stab = sim._stability_poses(schedule, xd, xd.shape[1])
        sim._check_loop_stability(stream.loop, picked, stab, period / stream.substeps)
        stream.state = start.xd[:, 0].copy()
    return grids


def _integrate_streamed(
    streams: list[_Stream],
    model: RobotModel,
    source: Trajectory,
    config: sim.SimulationConfig,
    limit: np.ndarray,
    steps: int,
) -> None:
    """Pass 1 with the compiled kernel: each time grid piece by piece, its runs as kernel lanes."""
    nominal = Plant(model, coulomb_eps=config.coulomb_eps)
    for group, schedule in _prepare(streams, model, source, config, True).values():
        instants = group[0].instants
        previous: np.ndarray | None = None
        pieces = -(-(instants.count - 1) // steps)  # each piece adds `steps` periods (the last fewer)
        for _ in track(range(pieces), total=pieces, desc="simulate", unit="piece"):
            # The first piece has one instant more: every piece has at least two.
            fresh = instants.take(steps if previous is not None else steps + 1)
            t = fresh if previous is None else np.concatenate([previous, fresh])
            piece = sim.grid_piece(model, nominal, config, source.desired(t), True)
            kp, kd = sim.kernel_gains(schedule, piece.inertia, piece.xd)
            for stream in group:
                if stream.facts is None:
                    stream.facts = _LoopFacts(kp[:, :, 0].copy(), kd[:, :, 0].copy())
            for substeps in sorted({s.substeps for s in group}):
                lanes = [s for s in group if s.substeps == substeps]
                _piece_of_loop(lanes, config, t, piece, kp, kd, limit, first=previous is None)
            previous = t[-1:]
    for stream in streams:
        stream.sensors.finish()


def _piece_of_loop(
    lanes: list[_Stream],
    config: sim.SimulationConfig,
    t: np.ndarray,
    piece: sim.GridPiece,
    kp: np.ndarray,
    kd: np.ndarray,
    limit: np.ndarray,
    *,
    first: bool,
) -> None:
    """One kernel call over the instants t for the runs `lanes`; their rows to their sensors."""
    substeps = lanes[0].substeps
    n = lanes[0].plant.n
    h = np.diff(t).astype(float) * 1e-9 / substeps
    x0 = np.array([s.state for s in lanes])
    km = sim_kernel.kernel_model([s.truth for s in lanes])
    out = sim_kernel.closed_loop(km, config.coulomb_eps, h, substeps, piece.xd, piece.ff, kp, kd, limit, x0)
    rows = slice(0 if first else 1, None)  # a later piece repeats the previous one's last instant
    for r, stream in enumerate(lanes):
        x = out.x[r]
        if not out.ok[r] or not np.all(np.isfinite(x)):
            bad = np.flatnonzero(~np.all(np.isfinite(x), axis=0))
            at = t[bad[0]] * 1e-9 if bad.size else 0.0
            raise SimulationError(
                f"the simulation diverged at t = {at:.6g} s (or a mass matrix was not positive definite)",
                hint="Check the gains (--bandwidth, --kp, --kd), --sim-rate and the truth parameters",
            )
        stream.state = x[:, -1].copy()
        stream.sensors.add(t[rows], piece.q_des[rows], x[:n, rows].T, x[n:, rows].T, out.ubar[r][:, rows].T)


def _integrate_whole(
    streams: list[_Stream], model: RobotModel, trajectory: Log, config: sim.SimulationConfig, steps: int
) -> None:
    """Pass 1 with the numpy engine: each run's loop solved whole, then measured piece by piece."""
    period = 1.0 / config.control_rate_hz
    runs = [
        sim._Run(s.truth, s.instants.take(s.instants.count), s.rng_noise, s.sensors.rng_drop) for s in streams
    ]
    sim._prepare_runs(runs, model, trajectory, config, False)
    sim._check_runs(runs, period)
    for run, stream in zip(runs, streams, strict=True):
        solved = sim.closed_loop(run.loop, run.t_ns, run.grid.xd, run.grid.ff, window=config.window)
        stream.substeps = run.substeps
        stream.facts = _LoopFacts(solved.kp0, solved.kd0, solved.evaluations, solved.windows)
        n = model.n_dof
        x, ubar = solved.states, solved.ubar
        for a in range(0, run.t_ns.size, steps):
            b = min(a + steps, run.t_ns.size)
            q_des = run.grid.q_des[a:b]
            stream.sensors.add(run.t_ns[a:b], q_des, x[:n, a:b].T, x[n:, a:b].T, ubar[:, a:b].T)
        stream.sensors.finish()


def _finished(model: RobotModel, config: sim.SimulationConfig, stream: _Stream) -> StreamedRun:
    """The run's summary, metadata and log reader once pass 1 is done."""
    sensors, sconf = stream.sensors, config.sensors
    total = sensors.total
    level = sens.per_joint(sconf.torque_noise, model.n_dof, "--torque-noise")
    noise_std = level * np.sqrt(sensors.torque_sq.result() / total) if sconf.torque_noise_relative else level
    figures = sim.RunFigures(
        duration_s=float((sensors.last_t[0] - np.int64(0)) * 1e-9),
        steps=total - 1,
        n_samples=sensors.kept,
        n_dropped=total - sensors.kept,
        tracking_rms=np.sqrt(sensors.error_sq.result() / total),
        tracking_max=sensors.error_max,
        saturated=sensors.clipped / total,
        torque_rms=np.sqrt(sensors.command_sq.result() / total),
    )
    readings = _SensorFacts(noise_std, sensors.resolution, sensors.kind)
    assert stream.facts is not None
    summary = sim.run_summary(model, config, stream.facts, stream.substeps, readings, figures)
    has_velocity = sconf.velocity_channel is not sens.VelocityChannel.NONE
    gain = (
        None
        if sconf.current_gain is None
        else sens.per_joint(sconf.current_gain, model.n_dof, "--current-gain")
    )
    return StreamedRun(
        truth=stream.truth,
        summary=summary,
        record=LogRecord.from_document(sim.simulation_meta(model, config, stream.substeps, noise_std)),
        joint_names=model.joint_names,
        signals=("position", "velocity", "effort") if has_velocity else ("position", "effort"),
        effort_kind=sensors.kind,
        source=f"dynid simulate ({model.name})",
        _spill=sensors.spill,
        _rng_noise=stream.rng_noise,
        _noise_std=noise_std,
        _gain=gain,
        _blocks=sensors.blocks,
        _has_velocity=has_velocity,
    )


@dataclass(frozen=True)
class _SensorFacts:
    """What a run's summary takes from its sensors."""

    noise_std: np.ndarray
    resolution: np.ndarray
    kind: EffortKind
