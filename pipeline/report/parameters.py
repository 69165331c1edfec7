"""The report's parameter table: each base parameter's value, σ, 95 % interval, the robot file's own
value and the change in σ units, the flag with its reason, and the definition, grouped by joint.

The robot file's value is the nominal base parameter, `base.base_values(parameter_vector(robot,
options))` of the robot file at `ModelFile.robot_path`; "—" when that file does not load (moved,
or the report is read on another machine).
"""

from __future__ import annotations

import contextlib

import numpy as np
from dynid.pipeline.errors import DynidError
from dynid.pipeline.estimation.model_file import ModelFile

Z95 = 1.959963984540054
"""The two-sided 95 % quantile of the standard normal distribution."""

PARAMETER_HEADER = (
    "parameter",
    "value",
    "σ",
    "95 % interval",
    "robot file",
    "change [σ]",
    "flag",
    "definition",
)


def nominal_values(model: ModelFile) -> np.ndarray | None:
    """The robot file's base parameters for the model's estimated columns, shape (r',), or None when
    the robot file at `model.robot_path` does not load."""
    from dynid.pipeline.dynamics.regressor import parameter_vector
    from dynid.pipeline.model.load import load_robot

    with contextlib.suppress(DynidError, OSError, ValueError):
        robot = load_robot(model.robot_path)
        pi = parameter_vector(robot, model.options)
        if pi.size == model.base.n_columns:
            return model.base.base_values(pi)[list(model.columns)]
    return None


def _g(value: float, digits: int = 4) -> str:
    return f"{value:.{digits}g}" if np.isfinite(value) else "—"


def flag_reasons(model: ModelFile) -> list[str]:
    """Each parameter's flag with the figure that decided it ('ok', or e.g. 'poor: ρ 7.1 % > 5 %')."""
    from dynid.pipeline.estimation.estimate import CAUTION_PCT, POOR_PCT
    from dynid.pipeline.estimation.quality import CAUTION_PCT as T_CAUTION
    from dynid.pipeline.estimation.quality import POOR_PCT as T_POOR

    rho = model.torque_rel_pct
    use_rho = rho is not None and rho.size == len(model.names)
    figure = rho if use_rho and rho is not None else model.rel_std_pct
    name, limits = ("ρ", (T_CAUTION, T_POOR)) if use_rho else ("%σ", (CAUTION_PCT, POOR_PCT))
    out = []
    for flag, value in zip(model.flags(), figure, strict=True):
        shown = f"{value:.3g} %" if np.isfinite(value) else "inf"
        if flag == "ok":
            out.append(f"ok ({name} {shown})")
        else:
            limit = limits[0] if flag == "caution" else limits[1]
            out.append(f"{flag}: {name} {shown} > {limit:g} %")
    return out


def group_of(name: str) -> str:
    """The joint (or body) a base parameter is named after: the part before its last dot."""
    return name.rpartition(".")[0] or "other"


def parameter_groups(model: ModelFile) -> list[tuple[str, list[list[str]]]]:
    """(joint, rows) in the order the joints first appear; a row holds `PARAMETER_HEADER`'s cells."""
    nominal = nominal_values(model)
    reasons = flag_reasons(model)
    groups: dict[str, list[list[str]]] = {}
    for k, name in enumerate(model.names):
        value, sigma = float(model.values[k]), float(model.std[k])
        lo, hi = value - Z95 * sigma, value + Z95 * sigma
        if nominal is None:
            robot, change = "—", "—"
        else:
            robot = _g(float(nominal[k]), 6)
            change = f"{(value - nominal[k]) / sigma:+.3g}" if sigma > 0 else "—"
        definition = model.base.describe(model.columns[k]).split(" = ", 1)[1]
        row = [
            name,
            _g(value, 6),
            _g(sigma, 3),
            f"{_g(lo)} … {_g(hi)}",
            robot,
            change,
            reasons[k],
            definition,
        ]
        groups.setdefault(group_of(name), []).append(row)
    return list(groups.items())
