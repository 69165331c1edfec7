"""What a finished estimate says to a script and to a person, and the quality gates a user can ask for.

`model_summary` is the ``--json`` summary of `solve` and `identify`; `summary_line` the one
line they print on stderr; `model_gate_failures` and `validation_gate_failures` the gates
(``--max-cond``, ``--max-rel-std``, ``--max-rel-error``) as messages, empty when they pass.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from dynid.pipeline.estimation.estimate import JointErrors
from dynid.pipeline.estimation.model_file import ModelFile


def model_summary(model_file: ModelFile) -> dict[str, Any]:
    """The JSON summary of an identified model (the keys the README documents)."""
    m = model_file.metrics
    flags = model_file.flags()
    rho = model_file.torque_rel_pct
    return {
        "n_samples": m.n_samples,
        "n_columns": m.n_columns,
        "rank": m.rank,
        "data_rank": m.data_rank,
        "cond": m.cond,
        "cond_scaled": m.cond_scaled,
        "sv_min": m.sv_min,
        "relative_error": m.relative_error,
        "weighting": model_file.weighting,
        "per_joint": [{"joint": r.joint, "rms": r.rms, "rel_rms": r.rel_rms} for r in m.per_joint],
        "parameters": [
            {
                "name": name,
                "value": float(model_file.values[k]),
                "std": float(model_file.std[k]),
                "rel_std_pct": float(model_file.rel_std_pct[k]),
                **({} if rho is None else {"torque_rel_pct": float(rho[k])}),
                "flag": flags[k],
            }
            for k, name in enumerate(model_file.names)
        ],
        "dropped": list(model_file.dropped),
    }


def summary_line(model_file: ModelFile) -> str:
    """One line for people: size, conditioning, fit and how many parameters are flagged."""
    m = model_file.metrics
    flags = model_file.flags()
    return (
        f"{len(model_file.names)} base parameters ({m.n_columns} columns, "
        f"data rank {m.data_rank}), "
        f"cond {m.cond_scaled:.4g} (scaled), relative error {100 * m.relative_error:.3g} %; "
        + (
            f"{flags.count('caution')} with 1 % < σ·rms(column)/rms(τ) ≤ 5 % (caution), "
            f"{flags.count('poor')} above 5 % (poor)"
            if model_file.torque_rel_pct is not None
            else f"{flags.count('caution')} with 10 % < %σ ≤ 30 % (caution), "
            f"{flags.count('poor')} with %σ > 30 % (poor)"
        )
    )


def rank_warnings(model_file: ModelFile) -> list[str]:
    """One warning per reason the data left base parameters unestimated (--allow-rank-deficient)."""
    return [
        f"{reason}: estimated the other {len(model_file.names)} only"
        for reason in model_file.data_rank_reasons
    ]


def model_gate_failures(
    model_file: ModelFile, max_cond: float | None, max_rel_std: float | None
) -> list[str]:
    """The failed estimation gates, as messages (empty: every requested gate passed).

    A NaN condition number or %σ fails its gate: "not known to be good enough" is not good enough.
    """
    failures = []
    cond = model_file.metrics.cond_scaled
    if max_cond is not None and not cond <= max_cond:
        failures.append(f"condition number {cond:.4g} (column-scaled) > --max-cond {max_cond:g}")
    rel = np.asarray(model_file.rel_std_pct, dtype=float)
    if max_rel_std is not None and rel.size:
        bad = ~(rel <= max_rel_std)
        if bad.any():
            worst = int(np.argmax(np.where(np.isnan(rel), np.inf, rel)))
            failures.append(
                f"{int(bad.sum())} base parameter(s) with %σ > --max-rel-std {max_rel_std:g} "
                f"(worst {model_file.names[worst]}: {rel[worst]:.4g} %)"
            )
    return failures


def validation_gate_failures(errors: JointErrors, max_rel_error: float | None) -> list[str]:
    """The failed --max-rel-error gate (percent), as a message naming the worst joint."""
    if max_rel_error is None or not len(errors.rel_rms):
        return []
    rel = 100 * np.asarray(errors.rel_rms, dtype=float)
    worst = int(np.argmax(np.where(np.isnan(rel), np.inf, rel)))
    if rel[worst] <= max_rel_error:
        return []
    name = errors.joint_names[worst]
    return [f"{name} relative RMS error {rel[worst]:.4g} % > --max-rel-error {max_rel_error:g}"]
