"""IDIM-IV inside `identify --estimator iv`: instruments from closed-loop simulations of the estimate.

Each iteration (`dynid.pipeline.estimation.iv`) folds the current base parameters into standard
ones the way `stages.use.model_in_use` does, π = π₀ + C⁺(β − Cπ₀) (π₀ the robot file's), runs the
reference trajectory on that plant under the experiment's controller (`sim.simulate` with the
robot file as the controller's model, noise-free sensors), differentiates the simulated log with
the fit's own filters, and evaluates the base regressor on those states at the experiment's
instants (linear interpolation on the log's time from its first sample). The simulation must be
the experiment's: same reference, controller and control rate, the log starting when the
reference does.

A standard parameter that the fold makes negative (a mass, rotor inertia or friction coefficient,
which the base parameters do not pin down) is simulated as 0: the plant must be physical, and an
instrument only needs to be correlated with the regressor, not exact.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from dynid.pipeline.dynamics.regressor import column_names, parameter_vector
from dynid.pipeline.errors import DynidError
from dynid.pipeline.estimation.estimate import Estimate
from dynid.pipeline.estimation.iv import MAX_ITERATIONS, RTOL, IVResult, IVSums, iterate_iv, iv_sums
from dynid.pipeline.estimation.rows import RowSelection
from dynid.pipeline.estimation.stack import Stack
from dynid.pipeline.logs.ingest import read_log_csv
from dynid.pipeline.logs.log import Log, concat_logs
from dynid.pipeline.model.robot import RobotModel
from dynid.pipeline.signal.differentiate import DifferentiationConfig, differentiate
from dynid.pipeline.sim import sensors as sens
from dynid.pipeline.sim.simulate import SimulationConfig, simulate

_NON_NEGATIVE = (".m", ".Ia", ".Fv", ".Fc")


@dataclass(frozen=True, kw_only=True)
class IVConfig:
    """Settings of `identify --estimator iv`.

    reference : the trajectory the experiment executed (``dynid trajectory`` CSV)
    simulation : the experiment's controller (feedforward, gains, control rate); its sensor and
        truth settings are ignored (the instruments' simulation is noise-free, of the estimate)
    max_iterations, rtol : stop after this many simulations, or when ‖Δβ‖ ≤ rtol·‖β‖
    """

    reference: Path
    simulation: SimulationConfig
    max_iterations: int = MAX_ITERATIONS
    rtol: float = RTOL


def folded_parameters(
    model: RobotModel, stack: Stack, columns: tuple[int, ...], beta: np.ndarray
) -> np.ndarray:
    """Standard parameters π = π₀ + C⁺(β − Cπ₀) with the estimated base columns set to β."""
    base = stack.base
    nominal = parameter_vector(model, stack.options)
    target = base.base_values(nominal)
    target[list(columns)] = beta
    correction, *_ = np.linalg.lstsq(base.combination, target - base.combination @ nominal, rcond=None)
    return nominal + correction


def _relative_s(states: Log) -> np.ndarray:
    record = states.record.sections.get("differentiate")
    t0 = int(record.get("t0_ns", states.t_ns[0])) if isinstance(record, Mapping) else int(states.t_ns[0])
    return (states.t_ns - t0).astype(np.float64) * 1e-9


def _at(t_from: np.ndarray, x: np.ndarray, t_to: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(t_to, t_from, x[:, j]) for j in range(x.shape[1])])


def _experiment_states(states_of: Callable[[], Iterator[Log]]) -> Log:
    """The experiment's states in one log (q, q̇, q̈ and torques all present)."""
    pieces = [p for p in states_of() if p.n_samples]
    if not pieces:
        raise DynidError("the log has no states for the IV estimate")
    states = pieces[0] if len(pieces) == 1 else concat_logs(pieces)
    assert states.velocity is not None
    assert states.acceleration is not None
    assert states.effort is not None
    return states


def _plant_parameters(
    model: RobotModel, stack: Stack, columns: tuple[int, ...], beta: np.ndarray, names: tuple[str, ...]
) -> tuple[tuple[str, float], ...]:
    """The simulated plant's standard parameters: β folded in, the non-negative ones floored at 0."""
    pi = folded_parameters(model, stack, columns, beta)
    pi = np.array([max(v, 0.0) if n.endswith(_NON_NEGATIVE) else v for n, v in zip(names, pi, strict=True)])
    return tuple(zip(names, (float(v) for v in pi), strict=True))


def _check_coverage(t_sim: np.ndarray, t_exp: np.ndarray, reference: Path) -> None:
    """Raise when the simulated reference does not cover the log's instants (one step of slack)."""
    step = float(np.median(np.diff(t_sim))) if t_sim.size > 1 else 0.0
    if t_exp[0] < t_sim[0] - step or t_exp[-1] > t_sim[-1] + step:
        raise DynidError(
            f"the simulated reference covers {t_sim[0]:.3f}–{t_sim[-1]:.3f} s of the log's "
            f"{t_exp[0]:.3f}–{t_exp[-1]:.3f} s",
            path=reference,
            hint="Give the trajectory the log executed (--reference) and its control rate",
        )


def _instrument_sums(
    model: RobotModel,
    stack: Stack,
    estimate: Estimate,
    reference: Log,
    states: Log,
    differentiation: DifferentiationConfig,
    config: IVConfig,
    rows: RowSelection | None,
) -> Callable[[np.ndarray], IVSums]:
    """β ↦ the IV sums with instruments from the closed-loop simulation of β's plant."""
    t_exp = _relative_s(states)
    names = column_names(model, stack.options)
    columns = tuple(int(c) for c in estimate.columns)
    regressor_columns = np.asarray(stack.base.independent)[list(columns)]
    sim_config = replace(
        config.simulation,
        truth_parameters=(),
        perturb_pct=0.0,
        sensors=sens.SensorConfig(encoder_bits=0, torque_noise=(0.0,), torque_noise_relative=False),
    )
    # `_experiment_states` asserted all four present.
    assert states.velocity is not None
    assert states.acceleration is not None
    assert states.effort is not None
    measured = (states.position, states.velocity, states.acceleration, states.effort)

    def sums_of(beta: np.ndarray) -> IVSums:
        truth = _plant_parameters(model, stack, columns, beta, names)
        run = simulate(
            model, reference, replace(sim_config, truth_parameters=truth), rng=np.random.default_rng(0)
        )
        sim = differentiate(run.log, differentiation, continuous=model, path=config.reference)
        assert sim.velocity is not None
        assert sim.acceleration is not None
        t_sim = _relative_s(sim)
        _check_coverage(t_sim, t_exp, config.reference)
        inst = (
            _at(t_sim, sim.position, t_exp),
            _at(t_sim, sim.velocity, t_exp),
            _at(t_sim, sim.acceleration, t_exp),
        )
        return iv_sums(model, stack.options, regressor_columns, measured, inst, rows=rows)

    return sums_of


def _refined(estimate: Estimate, stack: Stack, result: IVResult) -> Estimate:
    """The LS estimate with the IV values, σ (scaled for correlated residuals) and metrics."""
    iv = result.estimate
    values = iv.values
    # The IV formula assumes white residuals; the filtered residuals are not. Scale each σ by the
    # factor the LS fit measured from its residuals' autocorrelation (`estimation.estimate`).
    white = np.asarray(estimate.std_white, dtype=float)
    factor = np.where(white > 0, np.asarray(estimate.std) / np.where(white > 0, white, 1.0), 1.0)
    iv = replace(iv, std=iv.std * factor, covariance=iv.covariance * np.outer(factor, factor))
    with np.errstate(divide="ignore"):
        rel = np.where(values != 0, 100.0 * iv.std / np.abs(values), np.inf)
    return replace(
        estimate,
        values=values,
        std=iv.std,
        rel_std_pct=rel,
        covariance=iv.covariance,
        std_white=result.estimate.std,
        residual_rms=iv.residual_rms,
        relative_rms=iv.residual_rms / np.maximum(iv.torque_rms, 1e-300),
        relative_error=float(
            np.sqrt(
                np.sum(iv.residual_rms**2 * stack.rows) / max(np.sum(iv.torque_rms**2 * stack.rows), 1e-300)
            )
        ),
    )


def refine_iv(
    model: RobotModel,
    stack: Stack,
    estimate: Estimate,
    states_of: Callable[[], Iterator[Log]],
    differentiation: DifferentiationConfig,
    config: IVConfig,
    *,
    rows: RowSelection | None,
) -> tuple[Estimate, IVResult]:
    """The IDIM-IV estimate, started from the (W)LS `estimate` of `stack`.

    states_of : the experiment's states, piece by piece, exactly as the fit saw them
    differentiation : the filters to apply to the simulated logs (the fit's, cutoffs resolved)

    Returns the estimate with the IV values, σ and covariance (metrics recomputed on the same
    rows), and the iteration record.

    Raises
    ------
    DynidError
        The reference is unreadable or does not cover the log, or the instruments are singular.
    """
    reference = read_log_csv(config.reference, joint_names=model.joint_names, refuse_missing=True)
    states = _experiment_states(states_of)
    sums_of = _instrument_sums(model, stack, estimate, reference, states, differentiation, config, rows)
    # Gautier's per-joint weights of the LS fit: rows scaled by wᵢ, normal equations by wᵢ².
    weights = np.asarray(estimate.weights, dtype=float) ** 2
    result = iterate_iv(
        np.asarray(estimate.values, dtype=float),
        weights,
        sums_of,
        max_iterations=config.max_iterations,
        rtol=config.rtol,
    )
    return _refined(estimate, stack, result), result
