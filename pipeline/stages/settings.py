"""The settings line `identify` prints: what was actually used, and which of it was a default."""

from __future__ import annotations

from collections.abc import Mapping
from typing import cast

from dynid.pipeline.dynamics.regressor import RegressorOptions
from dynid.pipeline.estimation.estimate import Weighting
from dynid.pipeline.estimation.sections import RowSelectionSummary
from dynid.pipeline.signal.differentiate import DifferentiationConfig
from dynid.pipeline.signal.records import DifferentiationRecord


def _coulomb(options: RegressorOptions) -> str:
    return "sign" if options.coulomb_eps is None else f"tanh:{options.coulomb_eps:g}"


def _joint_cutoffs(resolved: DifferentiationRecord) -> str:
    """Per-joint cutoffs, and where they came from."""
    cuts = resolved.joint_cutoffs_hz or ()
    how = ""
    if resolved.cutoff_source.startswith("cross-validation"):
        how = " (default: by cross-validation on held-out torque)"
    elif resolved.cutoff_source.startswith("spectrum"):
        found = list((resolved.cutoff_choice or {}).get("floor_found") or [])
        how = " (default: from the spectrum of q"
        if found and not all(found):
            # A joint without a noise floor gets the fixed default (see signal/cutoff.py).
            how += "; no noise floor on " + ("any joint" if not any(found) else "some joints")
            how += ": min(10 Hz, 0.8·Nyquist) there"
        how += ")"
    return "cutoff " + "/".join(f"{float(c):.3g}" for c in cuts) + f" Hz per joint{how}"


def _rows(rows: RowSelectionSummary | None) -> str:
    if rows is None:
        return "all rows"
    kept = "/".join(f"{100 * f:.0f}" for f in rows.fraction_kept)
    speed = rows.min_speed
    shown = "/".join(f"{v:g}" for v in speed) if isinstance(speed, tuple) else f"{speed:g}"
    return f"rows with |q̇| ≥ {shown} rad/s (kept {kept} % per joint)"


def _periods(record: Mapping[str, object] | None) -> str:
    if not record:
        return ""
    period_s = cast("float", record["period_s"])  # a number in the JSON record
    return f", {record['periods']} periods of {float(period_s):g} s averaged"


def _cutoff(value: object) -> str:
    if isinstance(value, list | tuple):
        return "cutoff " + "/".join(f"{float(c):.3g}" for c in value) + " Hz"
    return f"cutoff {float(value):.4g} Hz" if isinstance(value, int | float) else "no low-pass"


def identify_settings_line(
    options: RegressorOptions,
    weighting: Weighting,
    resolved: DifferentiationRecord | None,
    requested: DifferentiationConfig,
    *,
    friction_given: bool,
    velocity_chosen: bool,
    rows: RowSelectionSummary | None = None,
) -> str:
    """One line: regressor columns, weighting, and the differentiation actually applied.

    `resolved` is the differentiation record of the (first) log — the values in effect (None:
    fitted on ready-made states); `requested` the configuration as given, where None marks a
    setting the data decided; `rows` the stack's row-selection record (threshold and fraction
    kept per joint), None: every row.
    """
    head = (
        f"identify: friction {'+'.join(options.friction) or 'none'}{'' if friction_given else ' (default)'}, "
        f"Coulomb {_coulomb(options)}, armature {'on' if options.armature else 'off'}, "
        f"weighting {weighting.value}; "
    )
    if resolved is None:
        return head + "states as given (no differentiation)"
    velocity = "logged" if resolved.velocity == "logged" else "from positions"
    why = ""
    if not velocity_chosen:
        why = f" (default: the log {'has' if velocity == 'logged' else 'has no'} velocities)"
    if resolved.joint_cutoffs_hz:
        cutoff = _joint_cutoffs(resolved)
    else:
        cutoff = f"{_cutoff(resolved.cutoff_hz)}{' (default)' if requested.cutoff_hz is None else ''}"
    return head + (
        f"differentiation {resolved.method} order {resolved.order}, {cutoff}, "
        f"rate {resolved.rate_hz:.6g} Hz{' (default)' if requested.rate_hz is None else ''}, "
        f"q̇ {velocity}{why}, decimate {resolved.decimate}{_periods(resolved.periods)}; {_rows(rows)}"
    )
