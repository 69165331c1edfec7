"""Human reports of an identified model: Markdown (tables) and self-contained HTML (tables + plots).

Sections: data summary (duration, rate, how the states were made), rank and condition, the
base-parameter table with %σ and flags (> 10 % caution, > 30 % poorly identified), the
per-joint residual table, and — in HTML — the position spectra with their cutoffs, the residual
against velocity, measured vs predicted torques over time, residual histograms and %σ per
parameter, embedded as inline SVG (`dynid.pipeline.report.svg`) so the one file opens anywhere
and renders in milliseconds without a plotting library.
"""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.common.atomic import write_text
from dynid.pipeline.errors import DynidError
from dynid.pipeline.estimation.estimate import CAUTION_PCT, POOR_PCT, JointErrors
from dynid.pipeline.estimation.model_file import ModelFile
from dynid.pipeline.estimation.sections import LogEntry
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.info import Span

_FLAG_TEXT = {"ok": "", "caution": "caution", "poor": "poorly identified"}


def _g(value: Any, digits: int = 4) -> str:
    if value is None:
        return "—"
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    if not np.isfinite(v):
        return "inf" if v > 0 else "—"
    return f"{v:.{digits}g}"


def _pct(value: Any) -> str:
    if value is None or not np.isfinite(float(value)):
        return "inf"
    return f"{float(value):.3g} %"


def joint_error_rows(errors: JointErrors) -> list[list[str]]:
    """Rows of the per-joint error table: joint, RMS, relative RMS, max |error|, torque RMS."""
    return [
        [j, _g(a), _pct(100 * b), _g(c), _g(d)]
        for j, a, b, c, d in zip(
            errors.joint_names, errors.rms, errors.rel_rms, errors.max_abs, errors.torque_rms, strict=True
        )
    ]


JOINT_ERROR_HEADER = ["joint", "RMS error [N·m]", "relative RMS", "max |error| [N·m]", "torque RMS [N·m]"]


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    """A GitHub-flavoured Markdown table."""
    esc = [[c.replace("|", "\\|") for c in row] for row in rows]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in esc]
    return "\n".join(lines) + "\n"


def text_table(header: list[str], rows: list[list[str]]) -> str:
    """A plain aligned text table (for the terminal)."""
    widths = [max(len(h), *(len(r[k]) for r in rows)) if rows else len(h) for k, h in enumerate(header)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    lines = [fmt.format(*header), fmt.format(*("-" * w for w in widths))]
    lines += [fmt.format(*row) for row in rows]
    return "\n".join(lines) + "\n"


def _stretches_text(segs: tuple[Span, ...]) -> str:
    shown = [
        f"{_g(g.start_s)}–{_g(g.end_s)} s" + (f" ({g.joint} at {_g(g.value)})" if g.joint else "")
        for g in segs[:8]
    ]
    return ", ".join(shown) + (f", … ({len(segs)} in all)" if len(segs) > 8 else "")


def _window_rows(ingest: IngestConfig | None, logs: tuple[LogEntry, ...]) -> list[tuple[str, str]]:
    """Rows naming the time windows used and the static / saturated stretches of the data."""
    rows: list[tuple[str, str]] = []
    spec = []
    if ingest is not None:
        spec = [f"--window {w}" for w in ingest.window] + [f"--window-abs {w}" for w in ingest.window_abs]
    if spec:
        rows.append(("windows", ", ".join(spec) + " (each window is a segment of its own)"))
    for g in logs:
        seg = g.stretches
        if seg is None:
            continue
        name = g.path + (f" [{g.window}]" if g.window else "")
        if seg.static:
            rows.append(
                ("static", f"{name}: {_stretches_text(seg.static)} (robot at rest: little information)")
            )
        if seg.saturated:
            rows.append(
                ("saturated", f"{name}: {_stretches_text(seg.saturated)} (effort held at its extreme)")
            )
        if seg.suggested_window and not g.window:
            rows.append(("suggestion", f"{name}: --window {seg.suggested_window} drops the static start/end"))
    return rows


class _Sections:
    """Report content shared by the Markdown and HTML renderers."""

    def __init__(self, model: ModelFile) -> None:
        self.m = model
        self.metrics = model.metrics

    def summary(self) -> list[tuple[str, str]]:
        d, m = self.m.data, self.m
        rows = [
            ("robot", f"{m.robot_name} ({m.robot_path}, sha256 {m.robot_sha256[:12]}…)"),
            ("joints", ", ".join(m.joint_names)),
            ("source", d.source),
            ("samples", str(d.n_samples)),
            ("duration", f"{_g(d.duration_s)} s"),
            ("rate", f"{_g(d.rate_hz)} Hz"),
            ("effort", d.effort_kind),
        ]
        how = _describe_states(d.logs)
        if how:
            rows.append(("states", how))
        logs = d.logs
        if len(logs) > 1:
            rows.append(("logs", "; ".join(f"{g.path} ({g.n_samples} states)" for g in logs)))
        rows.extend(_window_rows(m.ingest, logs))
        opts = m.options
        friction = ", ".join(opts.friction) or "none"
        coulomb = "sign(q̇)" if opts.coulomb_eps is None else f"tanh(q̇/{opts.coulomb_eps:g})"
        rows.append(
            (
                "model",
                f"rigid body + friction: {friction} (Coulomb {coulomb}); armature "
                f"{'on' if opts.armature else 'off'}",
            )
        )
        rows.append(
            (
                "weighting",
                {"joint": "WLS, per-joint weights 1/σᵢ from OLS residuals (Gautier)", "none": "OLS"}.get(
                    m.weighting, m.weighting
                ),
            )
        )
        rows.append(("dynid", m.dynid_version))
        return rows

    def rank(self) -> list[tuple[str, str]]:
        mt, b = self.metrics, self.m.base
        unident = ", ".join(b.column_names[k] for k in b.unidentifiable) or "none"
        rows = [
            ("standard columns", str(b.n_columns)),
            (
                "structural base parameters (rank)",
                f"{b.rank} (pivoted QR at {b.n_states} random states, relative tolerance {b.rtol:.3g})",
            ),
            ("columns with no effect", unident),
            ("data rank", f"{mt.data_rank} of {b.rank} (relative tolerance {_g(mt.data_rtol, 3)})"),
            ("condition number", f"{_g(mt.cond)} raw, {_g(mt.cond_scaled)} with unit-norm columns"),
            ("smallest singular value", f"{_g(mt.sv_min)} raw, {_g(mt.sv_min_scaled)} scaled"),
            ("relative error ‖ū − Ȳβ‖/‖ū‖", _pct(100 * mt.relative_error)),
        ]
        dropped = self.m.dropped
        if dropped:
            rows.append(("not estimated (unexcited)", ", ".join(dropped)))
            rows.extend(("why not estimated", reason) for reason in self.m.data_rank_reasons)
        return rows

    def parameter_rows(self) -> list[list[str]]:
        m = self.m
        definitions = [m.base.describe(c) for c in m.columns]
        rows = []
        rho = m.torque_rel_pct
        flags = m.flags()
        for k, name in enumerate(m.names):
            flag = _FLAG_TEXT[flags[k]]
            rows.append(
                [
                    name,
                    _g(m.values[k], 6),
                    _g(m.std[k], 3),
                    _pct(m.rel_std_pct[k]),
                    *([] if rho is None else [_pct(rho[k])]),
                    flag,
                    definitions[k].split(" = ", 1)[1],
                ]
            )
        return rows

    @property
    def parameter_header(self) -> tuple[str, ...]:
        if self.m.torque_rel_pct is None:
            return ("parameter", "value", "σ", "%σ", "flag", "definition")
        return ("parameter", "value", "σ", "%σ", "σ·rms(col)/rms(τ)", "flag", "definition")

    def joint_rows(self) -> list[list[str]]:
        rows = []
        for r in self.metrics.per_joint:
            rows.append(
                [
                    r.joint,
                    _g(r.rms),
                    _pct(100 * r.rel_rms),
                    _g(r.torque_rms),
                    _g(r.sigma),
                    _g(r.weight),
                    _g(r.residual_tau, 3),
                    _g(r.q_range),
                    _g(r.qd_rms),
                ]
            )
        return rows

    joint_header: tuple[str, ...] = (
        "joint",
        "residual RMS [N·m]",
        "relative RMS",
        "torque RMS [N·m]",
        "σ (OLS) [N·m]",
        "weight",
        "τ [samples]",
        "q range [rad]",
        "q̇ RMS [rad/s]",
    )

    def verdict(self) -> list[str]:
        flags = self.m.flags()
        poor = [n for n, f in zip(self.m.names, flags, strict=True) if f == "poor"]
        caution = [n for n, f in zip(self.m.names, flags, strict=True) if f == "caution"]
        if self.m.torque_rel_pct is not None:
            return [*_torque_verdict(len(flags), caution, poor), *self._tau_note()]
        out = [
            f"{len(self.m.names) - len(poor) - len(caution)} of {len(self.m.names)} base parameters have "
            f"%σ ≤ {CAUTION_PCT:g} %."
        ]
        if caution:
            out.append(f"Caution (%σ > {CAUTION_PCT:g} %): {', '.join(caution)}.")
        if poor:
            out.append(
                f"Poorly identified (%σ > {POOR_PCT:g} %): {', '.join(poor)}. These logs do not "
                f"determine them; their values are not physically meaningful on their own."
            )
        return [*out, *self._tau_note()]

    def _tau_note(self) -> list[str]:
        out: list[str] = []
        taus = [r.residual_tau for r in self.metrics.per_joint]
        if taus and max(taus) > 1.5:
            out.append(
                f"σ accounts for the residuals' correlation in time (integrated autocorrelation time τ of "
                f"{min(taus):.3g}–{max(taus):.3g} samples per joint): the textbook σ, which assumes white "
                f"residuals, would be smaller by about √τ and overstate what these logs determine."
            )
        return out


def _torque_verdict(n: int, caution: list[str], poor: list[str]) -> list[str]:
    """The parameter verdict on the torque-relative figure ρ (`estimation.quality`)."""
    from dynid.pipeline.estimation.quality import CAUTION_PCT as T_CAUTION
    from dynid.pipeline.estimation.quality import POOR_PCT as T_POOR

    out = [
        f"{n - len(poor) - len(caution)} of {n} base parameters move the torque by at most {T_CAUTION:g} % "
        f"of their joint's RMS within one σ (σ·rms(column)/rms(τ); %σ is listed too, but it is large "
        f"for any parameter whose true value is near zero, however well it is determined)."
    ]
    if caution:
        out.append(f"Caution ({T_CAUTION:g}–{T_POOR:g} % of a joint's torque): {', '.join(caution)}.")
    if poor:
        out.append(
            f"Poorly identified (> {T_POOR:g} % of a joint's torque): {', '.join(poor)}. These logs do not "
            f"determine them; their values are not physically meaningful on their own."
        )
    return out


def _describe_states(logs: tuple[LogEntry, ...]) -> str:
    """One line on how the (first log's) states were made, from its differentiation record."""
    d = logs[0].differentiation if logs else None
    if d is None:
        return "given as states (no differentiation record)" if logs else ""
    parts = [d.filter or d.method]
    parts.append(f"grid {_g(d.rate_hz, 6)} Hz ({d.rate_source}, {d.resample} resampling)")
    parts.append("q̇ from the log's velocities, filtered" if d.velocity == "logged" else "q̇ from positions")
    parts.append(d.derivatives)
    parts.append("τ filtered the same way (parallel filtering)")
    parts.append(f"{_g(d.trim_s, 3)} s trimmed at each end")
    if d.decimate != 1:
        parts.append(f"decimated by {d.decimate} to {_g(d.output_rate_hz, 6)} Hz")
    return "; ".join(p for p in parts if p)


def render_markdown(model: ModelFile) -> str:
    """The report as Markdown (tables only; the HTML report has the plots)."""
    s = _Sections(model)
    out = [f"# dynid identification report: {model.robot_name}\n"]
    out.append("## Data\n")
    out.append(markdown_table(["", ""], [[k, v] for k, v in s.summary()]))
    out.append("\n## Rank and condition\n")
    out.append(markdown_table(["", ""], [[k, v] for k, v in s.rank()]))
    out.append("\n## Base parameters\n")
    out.append("\n".join(s.verdict()) + "\n\n")
    out.append(markdown_table(list(s.parameter_header), s.parameter_rows()))
    out.append("\n## Residuals per joint\n")
    out.append(markdown_table(list(s.joint_header), s.joint_rows()))
    out.append(_accuracy_markdown(model))
    out.append("\nPlots (torques over time, residual histograms, %σ) are in the HTML report.\n")
    return "".join(out)


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,sans-serif;margin:2em auto;max-width:1100px;color:#222}
table{border-collapse:collapse;margin:0.5em 0 1.5em 0;font-size:0.85em}
th,td{border:1px solid #ccc;padding:3px 7px;text-align:left;vertical-align:top}
th{background:#f3f3f3} tr.caution td{background:#fff4e0} tr.poor td{background:#fde5e5}
td.num{text-align:right;font-variant-numeric:tabular-nums} svg{max-width:100%;height:auto}
figure{margin:0.5em 0}
code{font-size:0.9em}
"""


def _html_table(header: list[str], rows: list[list[str]], row_classes: list[str] | None = None) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = []
    for k, row in enumerate(rows):
        cls = f' class="{row_classes[k]}"' if row_classes and row_classes[k] else ""
        body.append(f"<tr{cls}>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>\n"


def _figure(svg: str) -> str:
    return f"<figure>{svg}</figure>\n"


def render_html(model: ModelFile) -> str:
    """The report as one self-contained HTML page (plots embedded as inline SVG)."""
    from dynid.pipeline.report import svg as plots

    s = _Sections(model)
    title = f"dynid identification report: {model.robot_name}"
    parts = [
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
        f"<style>{_CSS}</style></head><body><h1>{html.escape(title)}</h1>\n"
    ]
    parts.append("<h2>Data</h2>" + _html_table(["", ""], [[k, v] for k, v in s.summary()]))
    parts.append("<h2>Rank and condition</h2>" + _html_table(["", ""], [[k, v] for k, v in s.rank()]))
    parts.append("<h2>Base parameters</h2>" + "".join(f"<p>{html.escape(v)}</p>" for v in s.verdict()))
    parts.append(_html_table(list(s.parameter_header), s.parameter_rows(), model.flags()))
    parts.append("<h2>Residuals per joint</h2>" + _html_table(list(s.joint_header), s.joint_rows()))
    parts.append(_accuracy_html(model))
    trace = model.trace
    if trace is not None and trace.t.size:
        t, meas, pred = trace.t, trace.measured, trace.predicted
        parts.append(
            f"<h2>Measured and predicted torques</h2><p>{t.size} samples spread over the log "
            "(every k-th sample).</p>"
        )
        parts.append(_figure(plots.torque_plot(t, meas, pred, model.joint_names)))
        parts.append("<h2>Residual histograms</h2>")
        parts.append(_figure(plots.residual_histograms(meas - pred, model.joint_names)))
    parts.append("<h2>Relative standard deviation per parameter</h2>")
    parts.append(_figure(plots.rel_std_plot(model.names, model.rel_std_pct)))
    parts.append("</body></html>\n")
    return "".join(parts)


REPORT_FORMATS: tuple[str, ...] = ("md", "html")
"""Report formats: Markdown tables, or HTML with embedded plots."""


def _accuracy_markdown(model: ModelFile) -> str:
    from dynid.pipeline.report import accuracy

    out = []
    rows = accuracy.filtering_rows(model)
    if rows:
        out.append("\n## Filtering and rows fitted\n")
        out.append(accuracy.filtering_note(model) + "\n\n")
        out.append(markdown_table(accuracy.FILTERING_HEADER, rows))
    for log, rel, vrows in accuracy.validation_rows(model):
        out.append(f"\n## Validation on {log}\n")
        out.append(f"Overall relative error {_pct(100 * rel)}.\n\n")
        out.append(markdown_table(accuracy.VALIDATION_HEADER, vrows))
    return "".join(out)


def _accuracy_html(model: ModelFile) -> str:
    from dynid.pipeline.report import accuracy

    parts = []
    rows = accuracy.filtering_rows(model)
    if rows:
        parts.append("<h2>Filtering and rows fitted</h2>")
        parts.append(f"<p>{html.escape(accuracy.filtering_note(model))}</p>")
        parts.append(_html_table(accuracy.FILTERING_HEADER, rows))
    curve = accuracy.cv_curve_plot(model)
    if curve is not None:
        selection = model.cutoff_selection
        assert selection is not None
        parts.append(
            "<h3>Cutoff by cross-validation</h3><p>Per joint, the error predicting torque the fit did not "
            f"see ({selection.folds} blocked folds in time, {selection.n_samples} samples, against the "
            f"torque low-passed at {selection.reference_hz:g} Hz), ± its standard error relative to the best "
            f"(dotted), and the cutoff chosen (dashed): {html.escape(selection.rule)}.</p>"
        )
        parts.append(_figure(curve))
    figure = accuracy.spectrum_plot(model)
    if figure is not None:
        parts.append(
            "<h3>Spectrum of q per joint</h3><p>Welch PSD (band-smoothed), its noise floor (dotted) and the "
            "chosen cutoff (dashed).</p>"
        )
        parts.append(_figure(figure))
    for log, rel, vrows in accuracy.validation_rows(model):
        parts.append(
            f"<h2>Validation on {html.escape(log)}</h2><p>Overall relative error {_pct(100 * rel)}.</p>"
        )
        parts.append(_html_table(accuracy.VALIDATION_HEADER, vrows))
    figure = accuracy.residual_velocity_plot(model)
    if figure is not None:
        parts.append(
            "<h2>Residual against velocity</h2><p>τ − τ̂ over the trace's samples (grey, darker where more "
            "samples fall) and binned means (red): a step at q̇ = 0 means the Coulomb friction is misfit, a "
            "slope the viscous.</p>"
        )
        parts.append(_figure(figure))
    return "".join(parts)


def write_report(path: str | Path, model: ModelFile, fmt: str | None = None) -> str:
    """Write the report; the format comes from `fmt` or the extension (.md, .html/.htm). Returns it."""
    path = Path(path)
    kind = fmt or {".md": "md", ".markdown": "md", ".html": "html", ".htm": "html"}.get(
        path.suffix.lower(), ""
    )
    if kind not in REPORT_FORMATS:
        raise DynidError(
            f"cannot tell the report format from '{path.suffix}'",
            path=path,
            hint="Use a .md or .html file name, or --format md|html",
        )
    write_text(path, render_markdown(model) if kind == "md" else render_html(model))
    return kind
