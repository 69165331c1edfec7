"""Every figure of an identification report, named and captioned once for both renderers: the HTML
report embeds them inline, the Markdown report links them as SVG files beside it.

The per-joint fit figures show a window of the trace chosen to show the fit (`charts.fit_window`:
the stretch where the measured torques vary most) with the full length as a second view (an HTML
`<details>`, a second file for Markdown). model.json holds only per-joint validation errors, so
the validation figure is a bar chart of fit against validation error per joint, not an overlay.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dynid.pipeline.estimation.model_file import ModelFile
from dynid.pipeline.report import accuracy, charts, svg
from dynid.pipeline.report.verdict import flag_rule


@dataclass(frozen=True)
class Figure:
    """One figure: `name` (a file stem), the report `section` it belongs to ('fit', 'errors',
    'parameters', 'filtering', 'residuals'), its caption, its SVG, and an optional full-length view."""

    name: str
    section: str
    caption: str
    svg: str
    full: str | None = None


def fit_figures(model: ModelFile) -> list[Figure]:
    """Per joint, measured vs predicted torque with the residual strip and q̇ (when the trace has it)."""
    trace = model.trace
    if trace is None or trace.t.size < 2:
        return []
    t, meas, pred, vel = trace.t, trace.measured, trace.predicted, trace.velocity
    i0, i1 = charts.fit_window(t, meas)
    whole = i0 == 0 and i1 == t.size
    out = []
    for j, name in enumerate(model.joint_names):
        v = None if vel is None else vel[:, j]
        rel = model.per_joint[j].rel_rms if j < len(model.per_joint) else float("nan")
        title = f"{name}: measured and predicted torque (fit error {100 * rel:.3g} %)"
        window = slice(i0, i1)
        shown = charts.joint_fit_plot(
            t[window], meas[window, j], pred[window, j], None if v is None else v[window], title
        )
        full = None if whole else charts.joint_fit_plot(t, meas[:, j], pred[:, j], v, title + ", full length")
        where = (
            "the whole trace"
            if whole
            else f"{t[i0]:.3g}–{t[i1 - 1]:.3g} s, the stretch of the trace where the torques vary most"
        )
        caption = (
            f"{name}: measured (grey) and predicted (orange) torque, the residual τ − τ̂ on its own scale"
            + (", and q̇" if v is not None else "")
            + f"; {where} (the trace holds every k-th sample of the fit, {t.size} in all)."
        )
        out.append(Figure(f"fit_{j}", "fit", caption, shown, full))
    return out


def error_figure(model: ModelFile) -> Figure:
    """Fit and validation relative error per joint, as bars."""
    joints = model.joint_names
    series = [("fit", 100 * np.array([r.rel_rms for r in model.per_joint]), svg.BARS)]
    colors = (charts.VALIDATION, "#8c564b", "#e377c2")
    for k, v in enumerate(model.validation):
        by_joint = {r.joint: r.rel_rms for r in v.per_joint}
        values = 100 * np.array([by_joint.get(j, np.nan) for j in joints])
        series.append((f"validation {k + 1}", values, colors[k % len(colors)]))
    logs = "; ".join(f"validation {k + 1}: {v.log}" for k, v in enumerate(model.validation))
    caption = (
        "Relative RMS error per joint of the fit"
        + (f" and of each validation log ({logs})" if logs else " (no validation log was given)")
        + ". model.json keeps only per-joint validation errors, so this is a bar chart, not an overlay."
    )
    figure = charts.grouped_bars(joints, series, "relative RMS error [%]", "relative error per joint")
    return Figure("errors", "errors", caption, figure)


def flag_figure(model: ModelFile) -> Figure:
    """The figure each parameter's flag is decided on, coloured by that flag."""
    from dynid.pipeline.estimation.estimate import CAUTION_PCT, POOR_PCT
    from dynid.pipeline.estimation.quality import CAUTION_PCT as T_CAUTION
    from dynid.pipeline.estimation.quality import POOR_PCT as T_POOR

    rho = model.torque_rel_pct
    if rho is not None and rho.size == len(model.names):
        values, limits, label = rho, (T_CAUTION, T_POOR), "ρ = σ·rms(column)/rms(τ) [% of the joint's torque]"
    else:
        values, limits, label = model.rel_std_pct, (CAUTION_PCT, POOR_PCT), "%σ = σ/|value| [%]"
    figure = charts.flag_bars(model.names, values, model.flags(), limits, label, "parameter flags")
    caption = (
        f"Per base parameter, the figure its flag is decided on ({flag_rule(model)}), coloured by that flag."
    )
    return Figure("flags", "parameters", caption, figure)


def _optional(name: str, section: str, caption: str, figure: str | None) -> list[Figure]:
    return [] if figure is None else [Figure(name, section, caption, figure)]


def report_figures(model: ModelFile) -> list[Figure]:
    """Every figure of the report of `model`, in the report's order."""
    selection = model.cutoff_selection
    cv_caption = (
        ""
        if selection is None
        else (
            f"Per joint, the error predicting torque the fit did not see ({selection.folds} blocked folds, "
            f"{selection.n_samples} samples, against the torque low-passed at "
            f"{selection.reference_hz:g} Hz), "
            f"± its standard error (dotted), and the cutoff chosen (dashed): {selection.rule}."
        )
    )
    out = [*fit_figures(model), error_figure(model), flag_figure(model)]
    out += _optional("cv_curve", "filtering", cv_caption, accuracy.cv_curve_plot(model))
    out += _optional(
        "spectrum",
        "filtering",
        "Welch PSD of q per joint (band-smoothed), its noise floor (dotted) and the chosen cutoff (dashed).",
        accuracy.spectrum_plot(model),
    )
    out += _optional(
        "residual_velocity",
        "residuals",
        "τ − τ̂ against q̇ over the trace (grey, darker where more samples fall) and binned means (red): "
        "a step "
        "at q̇ = 0 means the Coulomb friction is misfit, a slope the viscous.",
        accuracy.residual_velocity_plot(model),
    )
    trace = model.trace
    if trace is not None and trace.t.size:
        histograms = svg.residual_histograms(trace.measured - trace.predicted, model.joint_names)
        out.append(
            Figure("histograms", "residuals", "Histogram of τ − τ̂ per joint over the trace.", histograms)
        )
    return out
