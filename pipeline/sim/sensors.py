"""What the simulated robot's sensors report: encoders, an optional velocity channel, torque or current.

Each function is a pure transformation of the simulated truth, drawing its randomness from
a `numpy.random.Generator` it is handed (the simulator gives each effect its own spawned
stream, so enabling one effect never changes the draws of another).

- **Control instants.** A real control loop does not tick exactly every 1/rate: with
  `jitter_s` > 0 the k-th instant is k/rate + δ_k, δ_k ~ N(0, jitter_s²) truncated to
  ±0.4/rate so the order never changes. The controller samples *and* applies its command
  at these instants and the log is stamped with them, so the stamps are true sample times
  and `ingest`/`differentiate` must resample a non-uniform grid.
- **Encoders** count 2^bits per revolution (revolute) or per metre (prismatic); the
  position is rounded to the nearest count.
- **Velocity channel** (optional): the true joint velocity (an ideal tachometer) or, as
  most drives do, the backward difference of consecutive encoder readings over the actual
  sample spacing.
- **Effort**: the applied (saturated) joint torque, as a sensor reports it, plus white
  Gaussian noise. The applied torque is a staircase (held from one control instant to the
  next), so "the torque at t_k" needs a definition. `average` (default) is a box-car sensor
  averaging over the period centered on t_k: (H_{k−1} u_{k−1} + H_k u_k)/(H_{k−1} + H_k)
  with H the adjacent periods; this is the value the smooth, differentiated states of
  `differentiate` correspond to. `command` reports the command u_k held from t_k on, as a
  drive logging its set-point does; it leads the motion it causes by half a period, a
  bias of about (h/2)·τ̇ that an identification then absorbs (measured on the shipped UR5:
  0.04 % relative torque error and 84 % instead of 100 % of the base parameters within 3σ).
  The noise has a
  standard deviation given either as a fraction of each joint's RMS torque over the log or
  in N·m (N); or the motor current (torque / torque constant·gear ratio, one gain per joint).
- **Dropped samples**: each sample but the first and last is lost with probability
  `drop_fraction`, independently (a recorder missing messages).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
from dynid.pipeline.errors import SimulationError


class TorqueSampling(enum.Enum):
    """Which value of the held torque staircase a sample reports (see the module docstring)."""

    AVERAGE = "average"
    COMMAND = "command"


class VelocityChannel(enum.Enum):
    """Whether and how the log carries joint velocities."""

    NONE = "none"
    TRUE = "true"
    DIFFERENCE = "difference"


@dataclass(frozen=True, kw_only=True)
class SensorConfig:
    """Sensor settings of a simulated experiment.

    Attributes
    ----------
    encoder_bits : int
        Encoder resolution, 2^bits counts per revolution (per metre for prismatic joints);
        0 logs the exact position.
    velocity_channel : VelocityChannel
    torque_sampling : TorqueSampling
    torque_noise : tuple of float
        Standard deviation of the effort noise: one value for every joint or one per joint.
    torque_noise_relative : bool
        True: `torque_noise` is a fraction of each joint's RMS applied torque;
        False: it is in N·m (N for prismatic joints).
    current_gain : tuple of float, optional
        Torque per ampere at the joint (N·m/A), one value or one per joint; when given the
        log holds currents (effort kind "current") instead of torques.
    jitter_s : float
        Standard deviation of the control instants' timing jitter, in seconds.
    drop_fraction : float
        Probability that a sample is missing from the log, in [0, 1).
    """

    encoder_bits: int = 20
    velocity_channel: VelocityChannel = VelocityChannel.NONE
    torque_sampling: TorqueSampling = TorqueSampling.AVERAGE
    torque_noise: tuple[float, ...] = (0.01,)
    torque_noise_relative: bool = True
    current_gain: tuple[float, ...] | None = None
    jitter_s: float = 0.0
    drop_fraction: float = 0.0

    def __post_init__(self) -> None:
        if not 0 <= self.encoder_bits <= 52:
            raise SimulationError(f"encoder bits must be between 0 and 52, got {self.encoder_bits}")
        if any(not (np.isfinite(s) and s >= 0) for s in self.torque_noise) or not self.torque_noise:
            raise SimulationError(f"torque noise must be finite and non-negative, got {self.torque_noise}")
        if self.current_gain is not None and any(not (np.isfinite(g) and g > 0) for g in self.current_gain):
            raise SimulationError(f"current gains must be positive, got {self.current_gain}")
        if not (np.isfinite(self.jitter_s) and self.jitter_s >= 0):
            raise SimulationError(f"jitter must be a non-negative number of seconds, got {self.jitter_s}")
        if not 0 <= self.drop_fraction < 1:
            raise SimulationError(f"drop fraction must be in [0, 1), got {self.drop_fraction}")


def per_joint(values: tuple[float, ...], n: int, label: str) -> np.ndarray:
    """Broadcast one value, or check n values, for a per-joint setting; shape (n,)."""
    arr = np.asarray(values, dtype=float).ravel()
    if arr.size == 1:
        return np.full(n, arr[0])
    if arr.size != n:
        raise SimulationError(f"{label} needs 1 or {n} values (one per joint), got {arr.size}")
    return arr


def control_instants(
    duration_s: float, rate_hz: float, jitter_s: float, rng: np.random.Generator
) -> np.ndarray:
    """Integer-nanosecond control instants from 0 to at most `duration_s`, strictly increasing.

    Returns
    -------
    ndarray of int64, shape (K + 1,), K = ⌊duration·rate⌋ intervals; the first instant is 0.
    """
    instants = ControlInstants(duration_s, rate_hz, jitter_s, rng)
    return instants.take(instants.count)


class ControlInstants:
    """The control instants of `control_instants`, drawn piece by piece (memory of one piece).

    `take(m)` gives the next m instants; the pieces put together are exactly the array
    `control_instants` returns for the same generator (its normal draws come in order).
    """

    def __init__(self, duration_s: float, rate_hz: float, jitter_s: float, rng: np.random.Generator) -> None:
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise SimulationError(f"the control rate must be positive, got {rate_hz} Hz")
        k = int(np.floor(duration_s * rate_hz + 1e-9))
        if k < 1:
            raise SimulationError(
                f"the trajectory lasts {duration_s:g} s, shorter than one control period ({1 / rate_hz:g} s)",
                hint="Use a longer trajectory or a higher --control-rate",
            )
        self.count = k + 1
        self._period_ns = 1e9 / rate_hz
        self._jitter_ns = jitter_s * 1e9
        self._end_ns = int(np.floor(duration_s * 1e9))
        self._rng = rng
        self._next = 0
        self._last: int | None = None

    def take(self, m: int) -> np.ndarray:
        """The next `m` instants (fewer at the end), int64."""
        start, stop = self._next, min(self._next + m, self.count)
        if stop <= start:
            return np.empty(0, dtype=np.int64)
        nominal = np.round(np.arange(start, stop) * self._period_ns).astype(np.int64)
        if self._jitter_ns > 0:
            bound = 0.4 * self._period_ns
            delta = np.clip(self._rng.normal(0.0, self._jitter_ns, size=stop - start), -bound, bound)
            if start == 0:
                delta[0] = 0.0
            nominal = nominal + np.round(delta).astype(np.int64)
            if stop == self.count:
                # The last instant must stay inside the trajectory.
                nominal[-1] = min(nominal[-1], self._end_ns)
        steps = np.diff(nominal if self._last is None else np.concatenate([[self._last], nominal]))
        if np.any(steps <= 0):
            raise SimulationError("the control instants are not increasing", hint="Lower --jitter")
        self._next = stop
        if nominal.size:
            self._last = int(nominal[-1])
        return nominal


def encoder_resolution(revolute: np.ndarray, bits: int) -> np.ndarray:
    """One count in rad (revolute) or m (prismatic), shape (n,); zeros when bits = 0."""
    if bits == 0:
        return np.zeros(revolute.shape, dtype=float)
    counts = float(2**bits)
    return np.where(revolute, 2.0 * np.pi / counts, 1.0 / counts)


def quantize(position: np.ndarray, resolution: np.ndarray) -> np.ndarray:
    """Round positions (N, n) to whole encoder counts (a zero resolution leaves a joint exact)."""
    res = np.asarray(resolution, dtype=float)
    safe = np.where(res > 0, res, 1.0)
    return np.where(res > 0, np.round(position / safe) * safe, position)


def velocity_measurement(
    channel: VelocityChannel, t_ns: np.ndarray, measured_position: np.ndarray, true_velocity: np.ndarray
) -> np.ndarray | None:
    """The logged velocity (N, n) for `channel`, or None."""
    if channel is VelocityChannel.NONE:
        return None
    if channel is VelocityChannel.TRUE:
        return np.array(true_velocity, dtype=float)
    dt = np.diff(t_ns).astype(float) * 1e-9
    out = np.empty_like(measured_position)
    out[1:] = np.diff(measured_position, axis=0) / dt[:, None]
    out[0] = out[1] if out.shape[0] > 1 else 0.0
    return out


def sampled_torque(t_ns: np.ndarray, command: np.ndarray, sampling: TorqueSampling) -> np.ndarray:
    """The torque a sample at each control instant reports, (K+1, n), from the held commands (K+1, n).

    command[k] is applied on [t_k, t_{k+1}); the last one is the command computed at the last
    instant (never applied within the log).
    """
    if sampling is TorqueSampling.COMMAND or command.shape[0] < 2:
        return np.array(command, dtype=float)
    periods = np.diff(t_ns).astype(float)
    out = np.array(command, dtype=float)
    before = np.concatenate([periods, periods[-1:]])[1:]  # H_k for k = 1..K (H_K := H_{K-1})
    after = periods  # H_{k-1} for k = 1..K
    weight_prev = after / (after + before)
    out[1:] = weight_prev[:, None] * command[:-1] + (1.0 - weight_prev)[:, None] * command[1:]
    return out


def noise_std(torque: np.ndarray, config: SensorConfig) -> np.ndarray:
    """Per-joint standard deviation (N·m or N) of the effort noise, shape (n,)."""
    n = torque.shape[1]
    level = per_joint(config.torque_noise, n, "--torque-noise")
    if config.torque_noise_relative:
        return level * np.sqrt(np.mean(np.square(torque), axis=0))
    return level


def effort_measurement(
    torque: np.ndarray, config: SensorConfig, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """The logged effort (torque or current, (N, n)) and the torque noise std per joint (n,)."""
    std = noise_std(torque, config)
    noisy = torque + rng.standard_normal(torque.shape) * std
    if config.current_gain is not None:
        noisy = noisy / per_joint(config.current_gain, torque.shape[1], "--current-gain")
    return noisy, std


def kept_samples(n_samples: int, drop_fraction: float, rng: np.random.Generator) -> np.ndarray:
    """Boolean mask (N,) of the samples that reach the log; the first and last always do."""
    keep = np.ones(n_samples, dtype=bool)
    if drop_fraction > 0 and n_samples > 2:
        keep[1:-1] = rng.random(n_samples - 2) >= drop_fraction
    return keep
