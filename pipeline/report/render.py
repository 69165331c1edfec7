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
import os
import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from dynid.pipeline.common.atomic import write_text
from dynid.pipeline.errors import DynidError
from dynid.pipeline.estimation.estimate import CAUTION_PCT, POOR_PCT, JointErrors
from dynid.pipeline.estimation.model_file import ModelFile
from dynid.pipeline.estimation.sections import LogEntry
from dynid.pipeline.logs.config import IngestConfig
from dynid.pipeline.logs.info import Span

if TYPE_CHECKING:
    from dynid.pipeline.report.figures import Figure
    from dynid.pipeline.report.verdict import Verdict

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


def _next_note(v: Verdict) -> str:
    return f" (from {v.folder_note})" if v.folder_note else ""


def _verdict_markdown(v: Verdict) -> str:
    out = [f"> **{v.headline}**\n>\n"]
    out += [f"> - **{label}**: {text}\n" for label, text in v.facts]
    if v.warnings:
        out.append(">\n> **Warnings**\n>\n")
        out += [f"> - {w}\n" for w in v.warnings]
    out.append(f">\n> **Next**{_next_note(v)}\n>\n")
    for why, command in v.commands:
        out.append(f"> - {why}: `{command}`\n")
    return "".join(out) + "\n"


def _parameters_markdown(model: ModelFile) -> str:
    from dynid.pipeline.report.parameters import PARAMETER_HEADER, parameter_groups

    out = []
    for joint, rows in parameter_groups(model):
        out.append(f"\n### {joint}\n\n")
        out.append(markdown_table(list(PARAMETER_HEADER), rows))
    return "".join(out)


def _figure_markdown(figure: Figure, folder: str) -> str:
    out = f"![{figure.caption}]({folder}/{figure.name}.svg)\n\n*{figure.caption}*"
    if figure.full is not None:
        out += f" [Full length]({folder}/{figure.name}_full.svg)."
    return out + "\n\n"


def figures_folder(path: str | Path) -> str:
    """The folder beside a Markdown report that holds its figures: `report.md` → `report_figures`."""
    return f"{Path(path).stem}_figures"


def render_markdown(
    model: ModelFile,
    model_path: str = "model.json",
    figures: str | None = None,
    prepared: list[Figure] | None = None,
) -> str:
    """The report as Markdown: the verdict first, then the figures as links into the folder
    `figures` (None: no figures, say so) and the tables. `model_path` is the model.json the next
    commands name; `prepared`: the model's `report_figures`, if the caller has them."""
    from dynid.pipeline.report.figures import report_figures
    from dynid.pipeline.report.verdict import verdict

    s = _Sections(model)
    if figures is None:
        shown = []
    else:
        shown = report_figures(model) if prepared is None else prepared

    def section(name: str) -> str:
        return "".join(_figure_markdown(f, figures or "") for f in shown if f.section == name)

    out = [
        f"# dynid identification report: {model.robot_name}\n\n",
        _verdict_markdown(verdict(model, model_path)),
    ]
    out.append("## Fit\n\n" + section("errors") + section("fit"))
    out.append("## Base parameters\n\n" + "\n".join(s.verdict()) + "\n\n" + section("parameters"))
    out.append(_parameters_markdown(model))
    out.append(_accuracy_markdown(model, section("filtering")))
    out.append("\n## Residuals per joint\n\n")
    out.append(markdown_table(list(s.joint_header), s.joint_rows()) + "\n" + section("residuals"))
    out.append("## Data\n\n" + markdown_table(["", ""], [[k, v] for k, v in s.summary()]))
    out.append("\n## Rank and condition\n\n" + markdown_table(["", ""], [[k, v] for k, v in s.rank()]))
    if figures is None:
        out.append(
            "\nThe figures are in the HTML report (or beside a report written with `dynid report -o X.md`).\n"
        )
    return "".join(out)


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,sans-serif;margin:1.5em auto;max-width:1100px;color:#222;
padding:0 1em}
table{border-collapse:collapse;margin:0.5em 0 1.5em 0;font-size:0.85em}
th,td{border:1px solid #ccc;padding:3px 7px;text-align:left;vertical-align:top}
th{background:#f3f3f3} tr.caution td{background:#fff4e0} tr.poor td{background:#fde5e5}
tr.group th{background:#e8eef6;font-size:1.05em}
td.num{text-align:right;font-variant-numeric:tabular-nums} svg{max-width:100%;height:auto}
figure{margin:0.8em 0 1.4em 0} figcaption{font-size:0.85em;color:#444;max-width:860px}
details summary{cursor:pointer;color:#1f5fa8} details{margin:0.2em 0}
code,pre{font-size:0.9em} pre{background:#f6f6f6;padding:0.4em 0.6em;overflow-x:auto;white-space:pre-wrap}
.verdict{border:2px solid #888;border-radius:6px;padding:0.6em 1.1em;margin:1em 0 1.5em 0;background:#fafafa}
.verdict.good{border-color:#2ca02c;background:#f1faf1} .verdict.check{border-color:#ff7f0e;background:#fff8ee}
.verdict.poor{border-color:#d62728;background:#fdf0f0} .verdict h2{margin:0.2em 0 0.5em 0;font-size:1.25em}
.verdict dl{display:grid;grid-template-columns:max-content 1fr;gap:0.25em 1em;margin:0.4em 0}
.verdict dt{font-weight:600} .verdict dd{margin:0}
@media print{body{max-width:none;margin:0;font-size:10pt} details{display:block} details>summary{display:none}
details:not([open])>*{display:block} figure,table tr,.verdict{break-inside:avoid} a{color:inherit}
.verdict{background:none}}
"""


def _html_table(header: list[str], rows: list[list[str]], row_classes: list[str] | None = None) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = []
    for k, row in enumerate(rows):
        cls = f' class="{row_classes[k]}"' if row_classes and row_classes[k] else ""
        body.append(f"<tr{cls}>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>\n"


def _figure(svg: str, caption: str = "") -> str:
    cap = f"<figcaption>{html.escape(caption)}</figcaption>" if caption else ""
    return f"<figure>{svg}{cap}</figure>\n"


def _figure_html(figure: Figure) -> str:
    out = _figure(figure.svg, figure.caption)
    if figure.full is not None:
        out += f"<details><summary>full length</summary>{_figure(figure.full)}</details>\n"
    return out


def _verdict_html(v: Verdict) -> str:
    facts = "".join(f"<dt>{html.escape(k)}</dt><dd>{html.escape(t)}</dd>" for k, t in v.facts)
    out = [
        f"<section class='verdict {v.status}' id='verdict'><h2>{html.escape(v.headline)}</h2><dl>{facts}</dl>"
    ]
    if v.warnings:
        out.append("<p><b>Warnings</b></p><ul>" + "".join(f"<li>{html.escape(w)}</li>" for w in v.warnings))
        out.append("</ul>")
    out.append(f"<p><b>Next</b>{html.escape(_next_note(v))}</p><ul>")
    out += [
        f"<li>{html.escape(why)}:<pre><code>{html.escape(cmd)}</code></pre></li>" for why, cmd in v.commands
    ]
    return "".join(out) + "</ul></section>\n"


_FOLD_CHARS = 60
"""Definitions longer than this are folded into a `<details>`."""


def _definition_cell(text: str) -> str:
    if len(text) <= _FOLD_CHARS:
        return html.escape(text)
    head = html.escape(text[: _FOLD_CHARS - 20].rsplit(" ", 1)[0])
    return f"<details><summary>{head} …</summary>{html.escape(text)}</details>"


def _parameters_html(model: ModelFile) -> str:
    from dynid.pipeline.report.parameters import PARAMETER_HEADER, parameter_groups

    head = "".join(f"<th>{html.escape(h)}</th>" for h in PARAMETER_HEADER)
    flags = iter(model.flags())
    body = []
    for joint, rows in parameter_groups(model):
        body.append(f"<tr class='group'><th colspan='{len(PARAMETER_HEADER)}'>{html.escape(joint)}</th></tr>")
        for row in rows:
            flag = next(flags)
            cls = f" class='{flag}'" if flag != "ok" else ""
            cells = (
                "".join(f"<td>{html.escape(c)}</td>" for c in row[:-1])
                + f"<td>{_definition_cell(row[-1])}</td>"
            )
            body.append(f"<tr{cls} data-flag='{flag}'>{cells}</tr>")
    return f"<table class='parameters'><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>\n"


def render_html(
    model: ModelFile, model_path: str = "model.json", prepared: list[Figure] | None = None
) -> str:
    """The report as one self-contained HTML page: the verdict first, figures as inline SVG.
    `model_path` is the model.json the next commands name; `prepared`: the model's `report_figures`,
    if the caller has them."""
    from dynid.pipeline.report.figures import report_figures
    from dynid.pipeline.report.verdict import verdict

    s = _Sections(model)
    figures = report_figures(model) if prepared is None else prepared

    def section(name: str) -> str:
        return "".join(_figure_html(f) for f in figures if f.section == name)

    title = f"dynid identification report: {model.robot_name}"
    parts = [
        f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        "<meta name='viewport' content='width=device-width, initial-scale=1'>"
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body><h1>{html.escape(title)}</h1>\n",
        _verdict_html(verdict(model, model_path)),
        "<h2>Fit</h2>" + section("errors") + section("fit"),
        "<h2>Base parameters</h2>" + "".join(f"<p>{html.escape(v)}</p>" for v in s.verdict()),
        section("parameters"),
        _parameters_html(model),
        _accuracy_html(model, section("filtering")),
        "<h2>Residuals per joint</h2>" + _html_table(list(s.joint_header), s.joint_rows()),
        section("residuals"),
        "<h2>Data</h2>" + _html_table(["", ""], [[k, v] for k, v in s.summary()]),
        "<h2>Rank and condition</h2>" + _html_table(["", ""], [[k, v] for k, v in s.rank()]),
        "</body></html>\n",
    ]
    return "".join(parts)


REPORT_FORMATS: tuple[str, ...] = ("md", "html")
"""Report formats: Markdown tables, or HTML with embedded plots."""


def _accuracy_markdown(model: ModelFile, figures: str) -> str:
    from dynid.pipeline.report import accuracy

    out = []
    rows = accuracy.filtering_rows(model)
    if rows or figures:
        out.append("\n## Filtering and rows fitted\n\n")
        out.append(accuracy.filtering_note(model) + "\n\n")
        out.append(markdown_table(accuracy.FILTERING_HEADER, rows) + "\n" if rows else "")
        out.append(figures)
    for log, rel, vrows in accuracy.validation_rows(model):
        out.append(f"\n## Validation on {log}\n\n")
        out.append(f"Overall relative error {_pct(100 * rel)}.\n\n")
        out.append(markdown_table(accuracy.VALIDATION_HEADER, vrows))
    return "".join(out)


def _accuracy_html(model: ModelFile, figures: str) -> str:
    from dynid.pipeline.report import accuracy

    parts = []
    for log, rel, vrows in accuracy.validation_rows(model):
        parts.append(
            f"<h2>Validation on {html.escape(log)}</h2><p>Overall relative error {_pct(100 * rel)}.</p>"
        )
        parts.append(_html_table(accuracy.VALIDATION_HEADER, vrows))
    rows = accuracy.filtering_rows(model)
    if rows or figures:
        parts.append("<h2>Filtering and rows fitted</h2>")
        parts.append(f"<p>{html.escape(accuracy.filtering_note(model))}</p>")
        parts.append(_html_table(accuracy.FILTERING_HEADER, rows) if rows else "")
        parts.append(figures)
    return "".join(parts)


def _write_figures(folder: Path, figures: list[Figure]) -> None:
    """The SVG files of a Markdown report, replacing the folder's old figures as a whole: they are
    written into a temporary folder beside it, which then takes the folder's place."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.", suffix=".part"))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(staging, 0o777 & ~umask)  # mkdtemp makes 0700 folders; give it a plain mkdir's mode
    try:
        for f in figures:
            (staging / f"{f.name}.svg").write_text(f.svg, encoding="utf-8")
            if f.full is not None:
                (staging / f"{f.name}_full.svg").write_text(f.full, encoding="utf-8")
        old = None
        if folder.is_dir():
            old = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.", suffix=".old"))
            os.replace(folder, old / folder.name)
        os.replace(staging, folder)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def write_report(
    path: str | Path,
    model: ModelFile,
    fmt: str | None = None,
    model_path: str | None = None,
    figures: list[Figure] | None = None,
) -> str:
    """Write the report; the format comes from `fmt` or the extension (.md, .html/.htm). Returns it.

    A Markdown report gets its figures as SVG files in the folder `figures_folder(path)` beside it,
    written before the report (the report last, as the file that stands for both). `model_path`:
    the model.json the next commands name (default: model.json beside the report). `figures`: the
    model's `report_figures`, when the caller writes more than one report of it (they are made once).
    """
    from dynid.pipeline.report.figures import report_figures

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
    shown = str(model_path) if model_path is not None else str(path.with_name("model.json"))
    prepared = report_figures(model) if figures is None else figures
    if kind == "html":
        write_text(path, render_html(model, shown, prepared))
        return kind
    folder = figures_folder(path)
    text = render_markdown(model, shown, folder, prepared)
    _write_figures(path.parent / folder, prepared)
    write_text(path, text)
    return kind
