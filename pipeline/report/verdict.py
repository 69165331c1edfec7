"""The verdict at the top of an identification report: is the model good, and what to do next.

One `Verdict` per `ModelFile`, shared by the Markdown and HTML renderers: a one-line headline with
a status (`good`, `check`, `poor`), the figures it rests on (fit and validation error overall
and per joint, conditioning, flagged parameters and the flag rule), the settings dynid chose from
the data (cutoffs by cross-validation or from the spectrum, rows kept), warnings (effort
semantics, saturated and static stretches, parameters left out), and the next commands written
out with the model's real robot and model paths.

The status rule is a rule of thumb, stated in the report: *poor* when the fit's relative error
exceeds `POOR_ERROR` or a validation's exceeds `POOR_VALIDATION`; *check* when the fit's exceeds
`GOOD_ERROR`, a validation's exceeds `GOOD_VALIDATION`, the data rank is below the structural
rank, or a parameter is flagged poor; *good* otherwise.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dynid.pipeline.estimation.model_file import ModelFile
from dynid.pipeline.logs.config import IngestConfig

GOOD_ERROR = 0.05
"""Fit relative error ‖ū − Ȳβ‖/‖ū‖ up to which a fit is good (5 %)."""
POOR_ERROR = 0.20
"""Fit relative error above which a fit is poor (20 %)."""
GOOD_VALIDATION = 0.10
"""Validation relative error up to which a model predicts well (10 %)."""
POOR_VALIDATION = 0.30
"""Validation relative error above which a model does not predict (30 %)."""

STATUS_TEXT = {"good": "good", "check": "usable, check the points below", "poor": "poor"}


@dataclass(frozen=True)
class Verdict:
    """What a report says first.

    status : 'good', 'check' or 'poor' (module docstring); headline : one sentence;
    facts : (label, text) rows of the figures behind it; warnings : sentences;
    commands : (what it does, the command line) of the next steps; folder_note : where to run
    them from when the model path is relative ('' when it is not).
    """

    status: str
    headline: str
    facts: tuple[tuple[str, str], ...]
    warnings: tuple[str, ...]
    commands: tuple[tuple[str, str], ...]
    folder_note: str = ""


def _pct(x: float) -> str:
    return f"{100 * x:.3g} %" if np.isfinite(x) else "inf"


def _status(model: ModelFile) -> str:
    fit = model.relative_error
    worst_val = max((v.relative_error for v in model.validation), default=0.0)
    if not np.isfinite(fit) or fit > POOR_ERROR or worst_val > POOR_VALIDATION:
        return "poor"
    poor_flags = "poor" in model.flags()
    if fit > GOOD_ERROR or worst_val > GOOD_VALIDATION or model.data_rank < model.rank or poor_flags:
        return "check"
    return "good"


def _headline(model: ModelFile, status: str) -> str:
    flags = model.flags()
    ok = flags.count("ok")
    text = f"Model {STATUS_TEXT[status]}: fit error {_pct(model.relative_error)}"
    if model.validation:
        text += ", validation " + ", ".join(_pct(v.relative_error) for v in model.validation)
    else:
        text += " (not validated on another log)"
    return text + f"; {ok} of {len(flags)} parameters well determined."


def _joint_errors(model: ModelFile) -> list[tuple[str, str]]:
    rows = [("fit error per joint", ", ".join(f"{r.joint} {_pct(r.rel_rms)}" for r in model.per_joint))]
    for v in model.validation:
        worst = max(v.per_joint, key=lambda r: r.rel_rms, default=None)
        text = ", ".join(f"{r.joint} {_pct(r.rel_rms)}" for r in v.per_joint)
        if worst is not None:
            text += f" (worst {worst.joint})"
        rows.append(("validation", f"on {v.log}: overall {_pct(v.relative_error)}; {text}"))
    return rows


def _conditioning(model: ModelFile) -> tuple[str, str]:
    unexcited = model.dropped
    excited = model.data_rank
    text = (
        f"cond {model.cond_scaled:.4g} (unit-norm columns; {model.cond:.4g} raw); data rank {excited} of "
        f"{model.rank} base parameters"
    )
    text += f"; unexcited: {', '.join(unexcited)}" if unexcited else "; every base parameter excited"
    return ("conditioning", text)


def flag_rule(model: ModelFile) -> str:
    """The rule `ModelFile.flags` applies to this model, in words."""
    from dynid.pipeline.estimation.estimate import CAUTION_PCT, POOR_PCT
    from dynid.pipeline.estimation.quality import CAUTION_PCT as T_CAUTION
    from dynid.pipeline.estimation.quality import POOR_PCT as T_POOR

    if model.torque_rel_pct is not None:
        return (
            f"ρ = σ·rms(column)/rms(τ), the torque one σ moves, caution above {T_CAUTION:g} %, poor above "
            f"{T_POOR:g} % of the joint's torque RMS"
        )
    return f"%σ = σ/|value|, caution above {CAUTION_PCT:g} %, poor above {POOR_PCT:g} %"


def _flagged(model: ModelFile) -> tuple[str, str]:
    flags = model.flags()
    caution, poor = flags.count("caution"), flags.count("poor")
    if not caution and not poor:
        text = f"none of {len(flags)} ({flag_rule(model)})"
    else:
        worst = [n for n, f in zip(model.names, flags, strict=True) if f == "poor"][:6]
        text = f"{poor} poor, {caution} caution of {len(flags)} ({flag_rule(model)})"
        if worst:
            text += f"; poor: {', '.join(worst)}" + (", …" if poor > len(worst) else "")
    return ("parameters flagged", text)


def _cutoffs(model: ModelFile) -> tuple[str, str] | None:
    selection = model.cutoff_selection
    names = model.joint_names
    if selection is not None:
        cuts = ", ".join(f"{j} {c:.3g} Hz" for j, c in zip(names, selection.chosen_hz, strict=True))
        mix = selection.per_joint_hz
        if mix is not None and tuple(mix) != tuple(selection.chosen_hz):
            each = "/".join(f"{c:.3g}" for c in mix)
            cuts += f" (the per-joint choice {each} Hz predicted worse in the cross-validation)"
        return ("cutoff (chosen by cross-validation)", f"{cuts}; {selection.rule}")
    record = model.differentiation_record()
    if record is None:
        return None
    if record.joint_cutoffs_hz:
        cuts = ", ".join(f"{j} {c:.3g} Hz" for j, c in zip(names, record.joint_cutoffs_hz, strict=True))
        return (f"cutoff ({record.cutoff_source or 'per joint'})", cuts)
    return ("cutoff", f"{record.cutoff_hz:.3g} Hz ({record.cutoff_source or 'given'})")


def _rows_kept(model: ModelFile) -> tuple[str, str]:
    selection = model.data.row_selection
    if selection is None:
        return ("rows kept", f"all {model.n_samples} samples in every joint's equations")
    frac = ", ".join(
        f"{j} {100 * f:.3g} %" for j, f in zip(model.joint_names, selection.fraction_kept, strict=True)
    )
    speed = selection.min_speed
    shown = ", ".join(f"{s:g}" for s in speed) if isinstance(speed, tuple) else f"{speed:g}"
    return ("rows kept", f"{frac} (|q̇| ≥ {shown} rad/s)")


def _facts(model: ModelFile) -> tuple[tuple[str, str], ...]:
    rows: list[tuple[str, str] | None] = [
        ("fit error", f"{_pct(model.relative_error)} (‖ū − Ȳβ‖/‖ū‖ over {model.n_samples} samples)"),
        *_joint_errors(model),
        _conditioning(model),
        _flagged(model),
        _cutoffs(model),
        _rows_kept(model),
    ]
    return tuple(r for r in rows if r is not None)


def _warnings(model: ModelFile) -> tuple[str, ...]:
    out: list[str] = []
    if model.data.effort_kind != "torque":
        out.append(
            f"The efforts are {model.data.effort_kind}, not joint torques: the parameters are in the "
            "effort's units (scale them by the torque constants before using them as inertias)."
        )
    for entry in model.data.logs:
        name = entry.path + (f" [{entry.window}]" if entry.window else "")
        if entry.ingest is not None:
            out.extend(f"{name}: {w}" for w in entry.ingest.warnings)
        seg = entry.stretches
        if seg is None:
            continue
        if seg.saturated:
            out.append(f"{name}: {len(seg.saturated)} saturated stretch(es), the effort held at its extreme.")
        if seg.static:
            hint = (
                f"; --window {seg.suggested_window} drops it"
                if seg.suggested_window and not entry.window
                else ""
            )
            out.append(f"{name}: {len(seg.static)} static stretch(es), the robot at rest{hint}.")
    if model.dropped:
        out.append(f"Left out (unexcited by these logs): {', '.join(model.dropped)}.")
        out.extend(model.data_rank_reasons)
    return tuple(out)


def mapping_flags(ingest: IngestConfig | None) -> str:
    """The column-mapping options of the fit, as they are typed, so a next command reads a log the
    same way ('' when every one was the default)."""
    if ingest is None:
        return ""
    pairs = [
        ("--time", ingest.time),
        ("--time-unit", ingest.time_unit),
        ("--position", ingest.position),
        ("--velocity", ingest.velocity),
        ("--acceleration", ingest.acceleration),
        ("--effort", ingest.effort),
        ("--topic", ingest.topic),
        ("--effort-kind", ingest.effort_kind),
        ("--angle-unit", None if ingest.angle_unit == "rad" else ingest.angle_unit),
        ("--decimal", None if ingest.decimal == "." else ingest.decimal),
        *(("--joint-map", m) for m in ingest.joint_map),
    ]
    return " ".join(f"{flag} {shlex.quote(value)}" for flag, value in pairs if value)


def next_commands(model: ModelFile, model_path: str) -> tuple[tuple[str, str], ...]:
    """The commands a user runs next on this model, with its robot and model paths."""
    robot, path = shlex.quote(model.robot_path), shlex.quote(model_path)
    flags = mapping_flags(model.ingest)
    validate = f"dynid validate {robot} {path} OTHER_LOG" + (f" {flags}" if flags else "")
    stem = model.robot_name or "robot"
    return (
        ("check the model on a log it was not fitted on (OTHER_LOG: another recording)", validate),
        (
            "physically consistent parameters (masses > 0, inertias valid)",
            f"dynid physical {robot} {path} -o {path}",
        ),
        (
            "a URDF with the identified inertials (after physical)",
            f"dynid export {robot} {path} -o {shlex.quote(stem + '_identified.urdf')}",
        ),
    )


def verdict(model: ModelFile, model_path: str = "model.json") -> Verdict:
    """The report's verdict of `model` (see the module docstring); `model_path` is the model.json
    the next commands name."""
    status = _status(model)
    return Verdict(
        status=status,
        headline=_headline(model, status),
        facts=_facts(model),
        warnings=_warnings(model),
        commands=next_commands(model, model_path),
        folder_note="" if Path(model_path).is_absolute() else "the folder the model path is relative to",
    )
