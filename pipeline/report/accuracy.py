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

from typing import Any

import numpy as np
from dynid.pipeline.estimation.model_file import ModelFile


def _resolved(model: ModelFile) -> dict[str, Any]:
    d = model.differentiation or {}
    r = d.get("resolved") if isinstance(d, dict) else None
    if isinstance(r, dict):
        return r
    states = (model.data or {}).get("states") or {}
    r = states.get("differentiate") if isinstance(states, dict) else None
    return r if isinstance(r, dict) else {}


def filtering_rows(model: ModelFile) -> list[list[str]]:
    """Rows [joint, cutoff, fraction of rows kept] (empty when nothing is recorded)."""
    r = _resolved(model)
    cuts = r.get("joint_cutoffs_hz")
    source = r.get("cutoff_source", "")
    sel = (model.data or {}).get("row_selection") or {}
    kept = sel.get("fraction_kept")
    if not r and not kept:
        return []
    out = []
    for j, name in enumerate(model.joint_names):
        if cuts:
            cut = f"{float(cuts[j]):.3g} Hz ({'spectrum of q' if source.startswith('spectrum') else source})"
        elif r.get("cutoff_hz") is not None:
            cut = f"{float(r['cutoff_hz']):.3g} Hz ({source or 'given'})"
        else:
            cut = "—"
        frac = f"{100 * float(kept[j]):.1f} %" if kept else "100 % (all rows)"
        out.append([name, cut, frac])
    return out


FILTERING_HEADER = ["joint", "low-pass cutoff", "rows kept in its equations"]


def filtering_note(model: ModelFile) -> str:
    """One sentence on the row selection."""
    sel = (model.data or {}).get("row_selection") or {}
    if not sel:
        return "Every sample entered every joint's equations."
    return (
        f"Per joint equation, samples with |q̇| < {sel.get('min_speed')} rad/s (or m/s) were left out: "
        "near velocity reversals sign(q̇) of an estimated velocity is unreliable. The filter's edge "
        "transients were trimmed before."
    )


def validation_rows(model: ModelFile) -> list[tuple[str, float, list[list[str]]]]:
    """(log, overall relative error, rows [joint, RMS, relative RMS, torque RMS]) per validation log."""
    out = []
    for v in (model.metrics or {}).get("validation", []) or []:
        rows = [
            [
                str(r["joint"]),
                f"{float(r['rms']):.4g}",
                f"{100 * float(r['rel_rms']):.3g} %",
                f"{float(r['torque_rms']):.4g}",
            ]
            for r in v.get("per_joint", [])
        ]
        out.append((str(v.get("log", "")), float(v.get("relative_error", np.nan)), rows))
    return out


VALIDATION_HEADER = ["joint", "RMS error [N·m]", "relative RMS", "torque RMS [N·m]"]


def spectrum_plot(model: ModelFile) -> str | None:
    """Position PSD per joint with its floor and chosen cutoff, inline SVG (None without a recorded
    spectrum)."""
    from dynid.pipeline.report import svg

    choice = _resolved(model).get("cutoff_choice")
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

    trace = model.trace or {}
    if "velocity" not in trace:
        return None
    t = np.asarray(trace.get("t", []), dtype=float)
    if t.size == 0:
        return None
    v = np.asarray(trace["velocity"], dtype=float).reshape(t.size, -1)
    res = np.asarray(trace["measured"], dtype=float).reshape(t.size, -1) - np.asarray(
        trace["predicted"], dtype=float
    ).reshape(t.size, -1)
    return svg.residual_velocity_plot(v, res, model.joint_names)
