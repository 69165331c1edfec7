"""Report sections a person checks before trusting a model: how the data were filtered and which rows
were fitted, the validation error on other logs, and where the residual depends on velocity.

- Filtering and rows: per joint, the low-pass cutoff (chosen from the spectrum of q, or given) and
  the fraction of samples that entered the joint's equations (`estimation.rows`); in HTML, the
  position spectrum of each joint with its floor and cutoff.
- Validation: per-joint errors of the model on each `identify --validate LOG`.
- Residual against velocity: friction misfit shows as structure in τ − τ̂ against q̇ (a step at
  q̇ = 0 when Coulomb friction is wrong, a slope when viscous is), binned means over the trace.
"""

from __future__ import annotations

import numpy as np
from dynid.pipeline.estimation.model_file import ModelFile


def filtering_rows(model: ModelFile) -> list[list[str]]:
    """Rows [joint, cutoff, fraction of rows kept] (empty when nothing is recorded)."""
    r = model.differentiation_record()
    selection = model.data.row_selection
    kept = selection.fraction_kept if selection is not None else ()
    if r is None and not kept:
        return []
    out = []
    for j, name in enumerate(model.joint_names):
        cut = "—"
        if r is not None and r.joint_cutoffs_hz:
            source = "spectrum of q" if r.cutoff_source.startswith("spectrum") else r.cutoff_source
            cut = f"{r.joint_cutoffs_hz[j]:.3g} Hz ({source})"
        elif r is not None:
            cut = f"{r.cutoff_hz:.3g} Hz ({r.cutoff_source or 'given'})"
        frac = f"{100 * kept[j]:.1f} %" if kept else "100 % (all rows)"
        out.append([name, cut, frac])
    return out


FILTERING_HEADER = ["joint", "low-pass cutoff", "rows kept in its equations"]


def filtering_note(model: ModelFile) -> str:
    """One sentence on the row selection."""
    selection = model.data.row_selection
    if selection is None:
        return "Every sample entered every joint's equations."
    speed = selection.min_speed
    shown = list(speed) if isinstance(speed, tuple) else speed
    return (
        f"Per joint equation, samples with |q̇| < {shown} rad/s (or m/s) were left out: "
        "near velocity reversals sign(q̇) of an estimated velocity is unreliable. The filter's edge "
        "transients were trimmed before."
    )


def validation_rows(model: ModelFile) -> list[tuple[str, float, list[list[str]]]]:
    """(log, overall relative error, rows [joint, RMS, relative RMS, torque RMS]) per validation log."""
    out = []
    for v in model.validation:
        rows = [
            [r.joint, f"{r.rms:.4g}", f"{100 * r.rel_rms:.3g} %", f"{r.torque_rms:.4g}"] for r in v.per_joint
        ]
        out.append((v.log, v.relative_error, rows))
    return out


VALIDATION_HEADER = ["joint", "RMS error [N·m]", "relative RMS", "torque RMS [N·m]"]


def cv_curve_plot(model: ModelFile) -> str | None:
    """The cross-validation curve of the cutoff per joint, inline SVG (None when the cutoffs were
    not chosen by cross-validation)."""
    from dynid.pipeline.report import svg

    selection = model.cutoff_selection
    if selection is None:
        return None
    return svg.cv_curve_plot(
        np.asarray(selection.candidates_hz),
        100 * selection.error,
        100 * selection.std_error,
        np.asarray(selection.chosen_hz),
        model.joint_names,
    )


def spectrum_plot(model: ModelFile) -> str | None:
    """Position PSD per joint with its floor and chosen cutoff, inline SVG (None without a recorded
    spectrum)."""
    from dynid.pipeline.report import svg

    record = model.differentiation_record()
    choice = None if record is None else record.cutoff_choice
    if not isinstance(choice, dict) or "spectrum" not in choice:
        return None
    f = np.asarray(choice["spectrum"]["freq_hz"], dtype=float)
    psd = np.asarray(choice["spectrum"]["psd"], dtype=float).reshape(f.size, -1)
    floor = np.asarray(choice["floor"], dtype=float)
    cuts = np.asarray(choice["cutoff_hz"], dtype=float)
    return svg.spectrum_plot(f, psd, floor, cuts, model.joint_names)


def residual_velocity_plot(model: ModelFile) -> str | None:
    """τ − τ̂ against q̇ per joint over the trace's samples, binned, and the binned means, inline SVG
    (None without velocities)."""
    from dynid.pipeline.report import svg

    trace = model.trace
    if trace is None or trace.velocity is None or trace.t.size == 0:
        return None
    return svg.residual_velocity_plot(trace.velocity, trace.measured - trace.predicted, model.joint_names)
