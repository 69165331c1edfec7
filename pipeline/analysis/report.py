"""The coupling and gravity analysis as Markdown or one self-contained HTML page (plots embedded)."""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any, cast

from dynid.pipeline.analysis.coupling import CouplingAnalysis
from dynid.pipeline.common.atomic import write_text
from dynid.pipeline.errors import OutputError
from dynid.pipeline.report.render import markdown_table

FORMATS = {".md": "md", ".markdown": "md", ".html": "html", ".htm": "html"}
"""Output extensions and the format each is written in."""


def _g(value: object, digits: int = 4) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def _tables(result: CouplingAnalysis) -> list[tuple[str, list[str], list[list[str]]]]:
    data = result.to_dict()
    # The JSON form, just built by `to_dict`: lists of records with str keys.
    records = cast("dict[str, list[dict[str, Any]]]", data)
    coupling = cast("dict[str, list[dict[str, Any]]]", data["coupling"])
    joint_rows = [
        [
            j["name"],
            f"{_g(j['inertia_min'])} – {_g(j['inertia_max'])}",
            _g(j["armature"]),
            f"{100 * j['rotor_share_min']:.3g} – {100 * j['rotor_share_max']:.3g} %",
            _g(j["gravity_max"]),
            _g(j["effort"]),
            "—" if j["gravity_effort_ratio"] is None else f"{100 * j['gravity_effort_ratio']:.3g} %",
            ", ".join(j["gravity_depends_on"]) or "none",
        ]
        for j in records["joints"]
    ]
    pair_rows = [
        [" – ".join(p["joints"]), f"{p['max']:.4g}", ", ".join(f"{v:.3g}" for v in p["at"])]
        for p in coupling["pairs"]
    ]
    entry_rows = [
        [
            f"B[{e['row']}, {e['col']}]",
            e["kind"],
            f"{_g(e['min'])} – {_g(e['max'])}",
            ", ".join(e["depends_on"]) or "none",
        ]
        for e in records["entries"]
    ]
    return [
        (
            "Per joint",
            [
                "joint",
                "M_ii range",
                "B_m,ii",
                "rotor share",
                "max abs(g_i)",
                "effort limit",
                "abs(g_i)/limit",
                "g_i depends on",
            ],
            joint_rows,
        ),
        ("Largest normalized coupling abs(M_ij)/√(M_ii M_jj)", ["pair", "max", "at q"], pair_rows),
        ("Entries of B (without rotors)", ["entry", "kind", "range", "depends on"], entry_rows),
    ]


def _intro(result: CouplingAnalysis) -> list[str]:
    return [
        f"{result.samples} configurations drawn uniformly within the joint limits; M = B(q) + B_m; "
        f"tolerance of zero/constant {result.tol:.3g}; "
        f"max |c(q, q̇)| at random rates {result.coriolis_max:.3g}.",
        *result.statements(),
    ]


def render_markdown(result: CouplingAnalysis) -> str:
    """The analysis as Markdown (tables; the plots are in the HTML)."""
    out = [f"# dynid coupling and gravity analysis: {result.robot}\n\n"]
    out += [f"{line}\n\n" for line in _intro(result)]
    for title, header, rows in _tables(result):
        out.append(f"## {title}\n\n")
        out.append(markdown_table(header, rows))
        out.append("\n")
    out.append("Plots of the inertia ranges, couplings and gravity loads are in the HTML report.\n")
    return "".join(out)


def _table_html(header: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>\n"


def _figure(svg: str, caption: str) -> str:
    return f"<figure>{svg}<figcaption>{html.escape(caption)}</figcaption></figure>\n"


_CSS = (
    "body{font-family:system-ui,sans-serif;margin:2em auto;max-width:1100px;color:#222}"
    "table{border-collapse:collapse;margin:0.5em 0 1.5em 0;font-size:0.85em}"
    "th,td{border:1px solid #ccc;padding:3px 7px;text-align:left}th{background:#f3f3f3}"
    "svg{max-width:100%;height:auto}figcaption{font-size:0.85em;color:#444}"
    "@media print{body{max-width:none;margin:0}figure{break-inside:avoid}}"
)


def render_html(result: CouplingAnalysis) -> str:
    """The analysis as one HTML page with the figures embedded as inline SVG."""
    from dynid.pipeline.report import analysis_plots as plots

    title = f"dynid coupling and gravity analysis: {result.robot}"
    parts = [
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
        f"<style>{_CSS}</style></head><body><h1>{html.escape(title)}</h1>\n"
    ]
    parts += [f"<p>{html.escape(line)}</p>\n" for line in _intro(result)]
    for title_k, header, rows in _tables(result):
        parts.append(f"<h2>{html.escape(title_k)}</h2>" + _table_html(header, rows))
    parts.append("<h2>Joint inertia over the workspace</h2>")
    parts.append(
        _figure(
            plots.inertia_ranges(result.inertia, result.armature, result.joints),
            "Per joint, M_ii over the sampled configurations (box: quartiles and median, whiskers: 5–95 %), "
            "the rotor's B_m,ii in red.",
        )
    )
    parts.append("<h2>Coupling</h2>")
    parts.append(
        _figure(
            plots.coupling_matrix(result.coupling, result.joints),
            "The largest |M_ij|/√(M_ii M_jj) of each pair of joints over the sampled configurations.",
        )
    )
    parts.append("<h2>Gravity load</h2>")
    parts.append(
        _figure(
            plots.gravity_loads(result.gravity, result.effort, result.joints),
            "Per joint, |g_i| over the sampled configurations as a share of its effort limit "
            "(dashed: the limit).",
        )
    )
    parts.append("</body></html>\n")
    return "".join(parts)


def analysis_format(path: str | Path) -> str:
    """'md' or 'html' from the output's extension.

    Raises
    ------
    OutputError
        Another extension.
    """
    kind = FORMATS.get(Path(path).suffix.lower())
    if kind is None:
        raise OutputError(
            f"cannot tell the report format from '{Path(path).suffix}'",
            path=path,
            hint="Use a .md or .html file name",
        )
    return kind


def write_analysis(path: str | Path, result: CouplingAnalysis) -> str:
    """Write the analysis as Markdown or HTML by the extension; returns the format."""
    kind = analysis_format(path)
    write_text(path, render_markdown(result) if kind == "md" else render_html(result))
    return kind
