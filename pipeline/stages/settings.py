"""The settings line `identify` prints: what was actually used, and which of it was a default."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from dynid.pipeline.dynamics.regressor import RegressorOptions
from dynid.pipeline.estimation.estimate import Weighting


def _coulomb(options: RegressorOptions) -> str:
    return "sign" if options.coulomb_eps is None else f"tanh:{options.coulomb_eps:g}"


def _cutoff(resolved: Mapping[str, Any]) -> str:
    cutoff = resolved.get("cutoff_hz")
    if isinstance(cutoff, (list, tuple)):
        return "cutoff " + "/".join(f"{float(c):.3g}" for c in cutoff) + " Hz"
    return f"cutoff {float(cutoff):.4g} Hz" if cutoff is not None else "no low-pass"


def identify_settings_line(
    options: RegressorOptions,
    weighting: Weighting,
    resolved: Mapping[str, Any],
    requested: Mapping[str, Any],
    *,
    friction_given: bool,
    velocity_chosen: bool,
) -> str:
    """One line: regressor columns, weighting, and the differentiation actually applied.

    `resolved` is the differentiation record of the (first) log — the values in effect;
    `requested` the configuration as given, where None marks a default the data decided.
    """

    def default(key: str) -> str:
        return " (default)" if requested.get(key) is None else ""

    friction = "+".join(options.friction) or "none"
    velocity = "logged" if resolved.get("velocity") == "logged" else "from positions"
    why = ""
    if not velocity_chosen:
        has = "has" if velocity == "logged" else "has no"
        why = f" (default: the log {has} velocities)"
    return (
        f"identify: friction {friction}{'' if friction_given else ' (default)'}, "
        f"Coulomb {_coulomb(options)}, "
        f"armature {'on' if options.armature else 'off'}, weighting {weighting.value}; "
        f"differentiation {resolved.get('method')} order {resolved.get('order')}, "
        f"{_cutoff(resolved)}{default('cutoff_hz')}, "
        f"rate {float(resolved.get('rate_hz', float('nan'))):.6g} Hz{default('rate_hz')}, "
        f"q̇ {velocity}{why}, decimate {resolved.get('decimate')}"
    )
