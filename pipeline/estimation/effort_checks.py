"""Do a log's efforts mean what the fit takes them for: joint torques, gravity included?

Two mistakes identify silently otherwise. UR's ROS 2 driver publishes by default joint torques
with gravity removed ("a torque of 0.0 corresponds to a joint that is not moving and does not
experience an external load"); a fit on τ − g(q) converges, and the model then predicts true
torques far off. And motor currents declared as torques scale each joint's equations by its
own 1/(k_t·n_r), which one parameter vector cannot absorb.

Both are told from the robot file's nominal model at the fit's own states, sampled evenly over
the log (`EffortSamples`, at most `SAMPLES_MAX`, fed the pieces the stack is fed: no second
pass over the log). For each joint j, least squares on those samples splits the effort as

    e_j ≈ a_j·g_j(q) + b_j·d_j(q, q̇, q̈) + F_v·q̇_j + F_c·sign(q̇_j) + F_o,

with g the nominal gravity vector and d = τ_rigid − g the nominal inertial and Coriolis
torque. The friction columns take friction (whose nominal values a robot file rarely knows)
out of the comparison; a wrong mass (±30 %) scales a and b alike, so their ratio stays near 1.
The gravity share s_j = a_j/b_j is then about 1 for joint torques and about 0 with gravity
removed (the driver's g, not the file's, was subtracted: a residual of the order of the file's
mass error, below `GRAVITY_SHARE_MIN`). Measured only on the joints where gravity matters (RMS of
g_j at least `GRAVITY_JOINT_FRACTION` of the largest joint's) and where the fit decides it
(σ(b)/b and σ(a)/b small); the efforts look gravity-compensated when every such joint has
s_j < `GRAVITY_SHARE_MIN`.

The gain k_j of e_j ≈ k_j·τ_rigid,j + friction is 1 for torques (within the mass error) and
1/(k_t·n_r) for currents: when every joint whose k is decided has |log₁₀ k| >
`GAIN_LOG10_MAX` (a factor 3.2 either way, three times the file's worst plausible mass
error), the efforts look like currents declared as torques; `identify` warns.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from dynid.pipeline.common.values import ArrayValue
from dynid.pipeline.dynamics.equations import gravity_vector, rigid_body_torque
from dynid.pipeline.errors import EffortError
from dynid.pipeline.estimation.rows import RowSelection
from dynid.pipeline.logs.log import Log
from dynid.pipeline.model.robot import RobotModel

logger = logging.getLogger("dynid.effort_checks")

SAMPLES_MAX = 4096
"""The checks use between SAMPLES_MAX/2 and SAMPLES_MAX samples, evenly strided over the logs."""

GRAVITY_SHARE_MIN = 0.4
"""Below this share of the nominal g(q) (relative to the rest of the model) on every gravity
joint, the efforts look gravity-compensated. Joint torques give 1 within the file's mass error
(0.7–1.4 for ±30 %; measured 0.71–1.11 on the KUKA and Franka logs and 0.82–0.95 on simulated
UR5/Panda runs); gravity removed gives 0 within the driver's model error (a simulated UR5 whose
driver model lacked a 1.2 kg payload and a ±25 % mass error: 0.12 and 0.22)."""

GRAVITY_JOINT_FRACTION = 0.2
"""A joint counts as a gravity joint when the RMS of its g is at least this fraction of the
largest joint's (wrist joints, whose g is of the order of their friction, do not decide)."""

DECIDED_STD = 0.1
"""A share or gain counts as decided when its standard error is below this (relative to b, or k)."""

GAIN_LOG10_MAX = 0.5
"""|log₁₀ k| above this on every decided joint: the efforts are not in the model's torque units."""


@dataclass(frozen=True, eq=False)
class EffortCheck(ArrayValue):
    """What the efforts are, compared with the robot file's nominal model (arrays of shape (n,)).

    joint_names : the joints, in model order
    n_samples : samples the check used
    gravity_joints : joints where gravity matters (`GRAVITY_JOINT_FRACTION`)
    gravity_share, gravity_share_std : s_j = a_j/b_j and its standard error (NaN: undecided,
        b not determined)
    gain, gain_std : k_j of e ≈ k·τ_rigid + friction and its standard error (NaN: no motion)
    """

    joint_names: tuple[str, ...]
    n_samples: int
    gravity_joints: np.ndarray
    gravity_share: np.ndarray
    gravity_share_std: np.ndarray
    gain: np.ndarray
    gain_std: np.ndarray

    @property
    def share_decided(self) -> np.ndarray:
        """(n,) bool: gravity joints whose share the data decide."""
        with np.errstate(invalid="ignore"):
            return (
                self.gravity_joints
                & np.isfinite(self.gravity_share)
                & (self.gravity_share_std <= DECIDED_STD)
            )

    @property
    def gravity_compensated(self) -> bool:
        """Every decided gravity joint holds less than `GRAVITY_SHARE_MIN` of g(q) (and one does)."""
        decided = self.share_decided
        return bool(decided.any() and np.all(self.gravity_share[decided] < GRAVITY_SHARE_MIN))

    @property
    def gain_decided(self) -> np.ndarray:
        """(n,) bool: joints with a positive gain known to `DECIDED_STD` relative."""
        with np.errstate(invalid="ignore"):
            return np.isfinite(self.gain) & (self.gain > 0) & (self.gain_std <= DECIDED_STD * self.gain)

    @property
    def wrong_units(self) -> bool:
        """Every decided gain is more than a factor 10^`GAIN_LOG10_MAX` from 1 (and half the
        joints decide one)."""
        decided = self.gain_decided
        if 2 * int(decided.sum()) < len(self.joint_names) or not decided.any():
            return False
        return bool(np.all(np.abs(np.log10(self.gain[decided])) > GAIN_LOG10_MAX))

    def to_dict(self) -> dict[str, object]:
        """JSON-ready figures (NaN as None)."""

        def listed(values: np.ndarray) -> list[float | None]:
            return [float(v) if np.isfinite(v) else None for v in values]

        return {
            "n_samples": self.n_samples,
            "gravity_joints": [j for j, g in zip(self.joint_names, self.gravity_joints, strict=True) if g],
            "gravity_share": listed(self.gravity_share),
            "gain": listed(self.gain),
        }


class EffortSamples:
    """Every `stride`-th sample of the states fed in (q, q̇, q̈, effort); when full, every other
    kept one is dropped and the stride doubles, so the samples stay spread over all the logs.

    A capacity of 0 keeps nothing (the checks are off).
    """

    def __init__(self, n_dof: int, capacity: int = SAMPLES_MAX) -> None:
        self.capacity = capacity
        self.stride = 1
        self.count = 0
        self.seen = 0
        self.data = np.empty((capacity, 4, n_dof))

    def add(self, piece: Log) -> None:
        """Offer a piece of states (pieces without q̇, q̈ or effort are skipped: the stack refuses them)."""
        if self.capacity == 0 or piece.velocity is None or piece.acceleration is None or piece.effort is None:
            return
        m = piece.n_samples
        while True:
            idx = np.arange((-self.seen) % self.stride, m, self.stride)
            if self.count + idx.size <= self.capacity:
                break
            kept = self.data[: self.count : 2].copy()
            self.data[: kept.shape[0]] = kept
            self.count = kept.shape[0]
            self.stride *= 2
        block = np.stack(
            [piece.position[idx], piece.velocity[idx], piece.acceleration[idx], piece.effort[idx]], 1
        )
        self.data[self.count : self.count + idx.size] = block
        self.count += idx.size
        self.seen += m

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """q, q̇, q̈, effort of the kept samples, each (k, n)."""
        kept = self.data[: self.count]
        return kept[:, 0], kept[:, 1], kept[:, 2], kept[:, 3]


def _fit(columns: list[np.ndarray], effort: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least squares of effort on the columns: (coefficients, their standard errors); NaN where
    a column is zero or the system has no spare equation."""
    x = np.column_stack(columns)
    scale = np.sqrt(np.einsum("ij,ij->j", x, x))
    nan = np.full(x.shape[1], np.nan)
    if x.shape[0] <= x.shape[1] or not np.all(scale > 0):
        return nan, nan
    xs = x / scale
    coef, _, rank, sv = np.linalg.lstsq(xs, effort, rcond=None)
    if rank < x.shape[1]:
        return nan, nan
    residual = effort - xs @ coef
    variance = float(residual @ residual) / (x.shape[0] - x.shape[1])
    _, _, vt = np.linalg.svd(xs, full_matrices=False)
    cov = (vt.T / sv**2) @ vt * variance
    return coef / scale, np.sqrt(np.clip(np.diag(cov), 0.0, None)) / scale


def _gravity_share(
    g: np.ndarray, d: np.ndarray, friction: list[np.ndarray], effort: np.ndarray
) -> tuple[float, float]:
    """(a/b, its σ) of one joint; NaN when b is not decided (see the module docstring)."""
    (a, b, *_), (sa, sb, *_) = _fit([g, d, *friction], effort)
    if np.isfinite(b) and b > 0 and sb <= DECIDED_STD * b:
        return float(a / b), float(sa / b)
    return np.nan, np.nan


def _gain(
    rigid: np.ndarray, qdd: np.ndarray, friction: list[np.ndarray], effort: np.ndarray
) -> tuple[float, float]:
    """(k, its σ) of one joint. The q̈ column takes the rotor inertia, which robot files rarely
    hold, out of k: a joint whose own inertia is all of its torque (a last wrist joint) leaves k
    undecided instead of showing the armature as a gain."""
    (k, *_), (sk, *_) = _fit([rigid, qdd, *friction], effort)
    return float(k), float(sk)


def check_efforts(model: RobotModel, samples: EffortSamples, rows: RowSelection | None) -> EffortCheck:
    """Compare the sampled efforts with the nominal model (module docstring).

    rows : the fit's row selection; its speed threshold decides where sign(q̇) counts (below it
        the Coulomb column is 0, as an estimated velocity's sign is noise there).
    """
    q, qd, qdd, effort = samples.arrays()
    n = model.n_dof
    g = gravity_vector(model, q)
    d = rigid_body_torque(model, q, qd, qdd) - g
    moving = rows.keep(qd) if rows is not None else np.ones(qd.shape, dtype=bool)
    g_rms = np.sqrt(np.mean(g**2, axis=0)) if q.shape[0] else np.zeros(n)
    gravity_joints = g_rms >= GRAVITY_JOINT_FRACTION * g_rms.max() if g_rms.max() > 0 else np.zeros(n, bool)
    figures = np.full((n, 4), np.nan)
    for j in range(n):
        friction = [qd[:, j], np.sign(qd[:, j]) * moving[:, j], np.ones(q.shape[0])]
        if gravity_joints[j]:
            figures[j, :2] = _gravity_share(g[:, j], d[:, j], friction, effort[:, j])
        figures[j, 2:] = _gain(g[:, j] + d[:, j], qdd[:, j], friction, effort[:, j])
    return EffortCheck(model.joint_names, int(q.shape[0]), gravity_joints, *figures.T.copy())


def _joint_numbers(check: EffortCheck, mask: np.ndarray) -> str:
    return ", ".join(check.joint_names[j] for j in np.flatnonzero(mask))


def refuse_compensated(check: EffortCheck, source: str) -> None:
    """Raise `EffortError` when the efforts look gravity-compensated (`EffortCheck.gravity_compensated`)."""
    if not check.gravity_compensated:
        return
    decided = check.share_decided
    share = 100 * float(np.max(np.abs(check.gravity_share[decided])))
    raise EffortError(
        f"efforts look gravity-compensated (they hold at most {share:.2g} % of the robot file's g(q), "
        f"joint torques hold all of it, on {_joint_numbers(check, decided)})",
        path=source or None,
        hint="UR's ROS 2 driver removes gravity by default: record motor currents "
        "(use_currents_as_efforts:=true, then --effort-kind current --torque-constants ...) or raw joint "
        "torques, or pass --no-effort-check if the efforts are right",
    )


def units_warning(check: EffortCheck, source: str) -> str | None:
    """The warning for efforts that look like currents declared as torques (None: they do not)."""
    if not check.wrong_units:
        return None
    decided = check.gain_decided
    gains = ", ".join(f"{check.gain[j]:.3g}" for j in np.flatnonzero(decided))
    constants = ",".join(f"{1 / check.gain[j]:.3g}" if decided[j] else "K" for j in range(len(decided)))
    prefix = f"{source}: " if source else ""
    return (
        f"{prefix}the efforts are {gains} times the robot file's torques on "
        f"{_joint_numbers(check, decided)}: "
        f"they look like motor currents; if so, pass --effort-kind current --torque-constants {constants}"
    )


def verify_efforts(
    model: RobotModel, samples: EffortSamples, rows: RowSelection | None, source: str
) -> EffortCheck:
    """`check_efforts`, then refuse gravity-compensated efforts (`EffortError`) and warn (on the
    `dynid.effort_checks` logger) about efforts in other units than the model's torques."""
    check = check_efforts(model, samples, rows)
    logger.debug("effort check of %s: %s", source, check.to_dict())
    refuse_compensated(check, source)
    warning = units_warning(check, source)
    if warning is not None:
        logger.warning(warning)
    return check
