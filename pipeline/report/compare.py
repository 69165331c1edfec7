"""Models of one robot side by side (`dynid compare`): per base parameter the values, σ and the z
of each difference from the first model, per joint the difference of the predicted torques on a
common set of states, and a plain verdict on what changed beyond noise.

z_k = (v_k − v_0) / √(σ_k² + σ_0²), the difference in units of its standard deviation when the
two estimates are independent (fits on different logs); |z| > `Z_CHANGED` counts as a change.
A change is put under *payload* (an inertial parameter of the last link), *friction* (Fv, Fc,
Fo) or *other* (the rest, the armature Ia included).

The common states: `n_states` states drawn uniformly with `np.random.default_rng(seed)`:
q within the joint limits (±π where a limit is missing), q̇ within ±the velocity limit (±1 rad/s
where missing), q̈ within ±2 rad/s²; the torques are the robot file's regressor (at the first
model's robot path and options) times each model's base parameters. The states are synthetic, so
the difference does not depend on the logs either model was fitted on.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.common.atomic import write_text
from dynid.pipeline.errors import ModelFileError
from dynid.pipeline.estimation.model_file import ModelFile

Z_CHANGED = 3.0
"""|z| above which a parameter changed beyond noise."""
FRICTION_SUFFIXES = ("Fv", "Fc", "Fo")
"""Base-parameter name endings of the friction parameters."""
CATEGORIES = ("payload", "friction", "other")


@dataclass(frozen=True)
class ParameterChange:
    """One base parameter across the models: values and σ per model (None where a model did not
    estimate it), z of each model against the first (0 for the first), and its category."""

    name: str
    values: tuple[float | None, ...]
    sigmas: tuple[float | None, ...]
    z: tuple[float | None, ...]
    category: str

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "values": list(self.values),
            "sigmas": list(self.sigmas),
            "z": list(self.z),
        }


@dataclass(frozen=True)
class Comparison:
    """`dynid compare`'s result: models (paths), robot, parameters, torque_rms (per model after the
    first, per joint, the RMS of τ̂_k − τ̂_0 on the common states, N·m), torque_scale (per joint the
    RMS of τ̂_0), n_states, seed and changed (per category, per model after the first, the names with
    |z| > `Z_CHANGED`)."""

    models: tuple[str, ...]
    robot: str
    joint_names: tuple[str, ...]
    parameters: tuple[ParameterChange, ...]
    torque_rms: tuple[tuple[float, ...], ...]
    torque_scale: tuple[float, ...]
    n_states: int
    seed: int

    def changed(self, k: int) -> dict[str, list[str]]:
        """Names of the parameters of model k (≥ 1) beyond noise, per category."""
        out: dict[str, list[str]] = {c: [] for c in CATEGORIES}
        for p in self.parameters:
            z = p.z[k]
            if z is not None and abs(z) > Z_CHANGED:
                out[p.category].append(p.name)
        return out

    def verdict(self) -> list[str]:
        """One sentence per model after the first."""
        lines = []
        for k in range(1, len(self.models)):
            changed = self.changed(k)
            parts = [f"{c}: {', '.join(names)}" for c, names in changed.items() if names]
            rel = [
                r / s if s > 0 else math.nan
                for r, s in zip(self.torque_rms[k - 1], self.torque_scale, strict=True)
            ]
            worst = int(np.nanargmax(rel)) if rel and np.isfinite(rel).any() else 0
            torque = (
                f"predicted torques differ by up to {100 * rel[worst]:.3g} % of the first model's RMS "
                f"({self.joint_names[worst]})"
            )
            if parts:
                lines.append(
                    f"{self.models[k]}: changed beyond noise (|z| > {Z_CHANGED:g}) — {'; '.join(parts)}; "
                    f"{torque}."
                )
            else:
                lines.append(
                    f"{self.models[k]}: no parameter changed beyond noise (|z| ≤ {Z_CHANGED:g}); {torque}."
                )
        return lines

    def to_dict(self) -> dict[str, Any]:
        return {
            "schema_version": 1,
            "models": list(self.models),
            "robot": self.robot,
            "joint_names": list(self.joint_names),
            "parameters": [p.to_dict() for p in self.parameters],
            "torque_difference": {
                "n_states": self.n_states,
                "seed": self.seed,
                "rms": [list(r) for r in self.torque_rms],
                "reference_rms": list(self.torque_scale),
            },
            "changed": [self.changed(k) for k in range(1, len(self.models))],
            "verdict": self.verdict(),
        }


def check_comparable(models: list[ModelFile], paths: list[str]) -> None:
    """Refuse models of different robots (robot SHA-256 or joint names) or base parameters
    (standard columns or combinations).

    Raises
    ------
    ModelFileError
        The first model that does not match the first one.
    """
    first = models[0]
    for model, path in zip(models[1:], paths[1:], strict=True):
        if model.robot_sha256 != first.robot_sha256 or model.joint_names != first.joint_names:
            raise ModelFileError(
                f"is a model of another robot than {paths[0]} (robot file sha256 or joint names differ)",
                path=path,
                hint="Compare models identified from the same robot file",
            )
        same_base = model.base.column_names == first.base.column_names and (
            model.base.combination.shape == first.base.combination.shape
            and np.allclose(model.base.combination, first.base.combination, rtol=1e-9, atol=1e-12)
        )
        if not same_base:
            raise ModelFileError(
                f"has other base parameters than {paths[0]} (columns or combinations differ)",
                path=path,
                hint="Compare models identified with the same regressor options (--friction, --armature)",
            )


def _category(name: str, last_joint: str) -> str:
    joint, _, param = name.rpartition(".")
    if param in FRICTION_SUFFIXES:
        return "friction"
    # The rotor's armature Ia is the drive's, not the link's.
    return "payload" if joint == last_joint and param != "Ia" else "other"


def _parameter_changes(models: list[ModelFile]) -> tuple[ParameterChange, ...]:
    tables = [
        {n: (float(v), float(s)) for n, v, s in zip(m.names, m.values, m.std, strict=True)} for m in models
    ]
    names = list(models[0].names) + [n for m in models[1:] for n in m.names if n not in tables[0]]
    last = models[0].joint_names[-1]
    out = []
    for name in dict.fromkeys(names):
        pairs = [t.get(name) for t in tables]
        ref = pairs[0]
        zs: list[float | None] = []
        for p in pairs:
            if p is None or ref is None:
                zs.append(None)
                continue
            scale = math.hypot(p[1], ref[1])
            zs.append((p[0] - ref[0]) / scale if scale > 0 else 0.0)
        out.append(
            ParameterChange(
                name,
                tuple(None if p is None else p[0] for p in pairs),
                tuple(None if p is None else p[1] for p in pairs),
                tuple(zs),
                _category(name, last),
            )
        )
    return tuple(out)


def common_states(robot: Any, n_states: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q, q̇, q̈ (n_states, n) drawn as the module docstring says."""
    rng = np.random.default_rng(seed)
    lower, upper = robot.limit_array("lower"), robot.limit_array("upper")
    lower = np.where(np.isfinite(lower), lower, -math.pi)
    upper = np.where(np.isfinite(upper), upper, math.pi)
    vel = robot.limit_array("velocity")
    vel = np.where(np.isfinite(vel) & (vel > 0), vel, 1.0)
    n = lower.size
    q = rng.uniform(lower, upper, size=(n_states, n))
    qd = rng.uniform(-vel, vel, size=(n_states, n))
    qdd = rng.uniform(-2.0, 2.0, size=(n_states, n))
    return q, qd, qdd


def _predicted(models: list[ModelFile], n_states: int, seed: int) -> list[np.ndarray]:
    from dynid.pipeline.dynamics.regressor import regressor
    from dynid.pipeline.model.load import load_robot

    robot = load_robot(models[0].robot_path)
    q, qd, qdd = common_states(robot, n_states, seed)
    y = regressor(robot, q, qd, qdd, models[0].options)
    return [(y[:, m.standard_columns] @ m.values).reshape(n_states, -1) for m in models]


def compare_models(
    models: list[ModelFile], paths: list[str], *, n_states: int = 2000, seed: int = 0
) -> Comparison:
    """Compare models of one robot (see the module docstring); the first is the reference.

    Raises
    ------
    ModelFileError
        Fewer than two models, or models of different robots or bases (`check_comparable`).
    RobotFileError
        The first model's robot file does not load (the common states need it).
    """
    if len(models) < 2:
        raise ModelFileError("needs at least two models to compare", path=paths[0] if paths else None)
    check_comparable(models, paths)
    tau = _predicted(models, n_states, seed)
    rms = tuple(tuple(float(v) for v in np.sqrt(np.mean((t - tau[0]) ** 2, axis=0))) for t in tau[1:])
    scale = tuple(float(v) for v in np.sqrt(np.mean(tau[0] ** 2, axis=0)))
    return Comparison(
        models=tuple(paths),
        robot=models[0].robot_path,
        joint_names=models[0].joint_names,
        parameters=_parameter_changes(models),
        torque_rms=rms,
        torque_scale=scale,
        n_states=n_states,
        seed=seed,
    )


def _num(v: float | None, digits: int = 4) -> str:
    return "—" if v is None or not math.isfinite(v) else f"{v:.{digits}g}"


def _cell(text: str, cls: str = "") -> str:
    return f"<td class='{cls}'>{html.escape(text)}</td>" if cls else f"<td>{html.escape(text)}</td>"


def _parameter_table(c: Comparison) -> str:
    k = len(c.models)
    head = "<th>parameter</th>" + "".join(f"<th>value {i + 1}</th><th>σ {i + 1}</th>" for i in range(k))
    head += "".join(f"<th>z {i + 1}−1</th>" for i in range(1, k)) + "<th>kind</th>"
    rows = []
    for p in c.parameters:
        cells = [_cell(p.name)]
        cells += [_cell(_num(v, 6)) + _cell(_num(s, 3)) for v, s in zip(p.values, p.sigmas, strict=True)]
        for z in p.z[1:]:
            beyond = z is not None and abs(z) > Z_CHANGED
            cells.append(_cell("—" if z is None else f"{z:+.3g}", "changed" if beyond else ""))
        cells.append(_cell(p.category))
        changed = any(z is not None and abs(z) > Z_CHANGED for z in p.z[1:])
        rows.append(f"<tr{' class=changed' if changed else ''}>{''.join(cells)}</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>\n"


def render_comparison_html(c: Comparison) -> str:
    """The comparison as one self-contained HTML page: the verdict, a figure of the torque
    difference per joint, and the parameter table."""
    from dynid.pipeline.report import charts

    title = f"dynid model comparison: {len(c.models)} models of {Path(c.robot).name}"
    models = "".join(f"<li>{i + 1}: <code>{html.escape(m)}</code></li>" for i, m in enumerate(c.models))
    verdict = "".join(f"<li>{html.escape(v)}</li>" for v in c.verdict())
    series = [
        (
            f"model {k + 2} − model 1",
            100 * np.array(r) / np.where(np.array(c.torque_scale) > 0, c.torque_scale, 1.0),
            col,
        )
        for k, (r, col) in enumerate(
            zip(c.torque_rms, ("#1f77b4", "#9467bd", "#8c564b", "#e377c2"), strict=False)
        )
    ]
    figure = charts.grouped_bars(
        c.joint_names, series, "RMS difference [% of model 1's RMS]", "predicted torque difference per joint"
    )
    caption = (
        f"Per joint, the RMS difference of the predicted torques over {c.n_states} common states (uniform "
        f"within the joint limits, seed {c.seed}), relative to the first model's torque RMS."
    )
    css = (
        "body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:1100px;color:#222;padding:0 1em}"
        "table{border-collapse:collapse;font-size:0.85em}th,td{border:1px solid #ccc;padding:3px 7px}"
        "th{background:#f3f3f3}td.changed{background:#fde5e5;font-weight:600}svg{max-width:100%;height:auto}"
        ".verdict{border:2px solid #888;border-radius:6px;padding:0.5em 1em;background:#fafafa}"
        "figcaption{font-size:0.85em;color:#444}@media print{body{max-width:none;margin:0}}"
    )
    return (
        f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
        f"<style>{css}</style></head><body><h1>{html.escape(title)}</h1><ol class='models'>{models}</ol>"
        f"<section class='verdict'><h2>Verdict</h2><ul>{verdict}</ul><p>z = (v_k − v_1)/√(σ_k² + σ_1²); "
        f"|z| > {Z_CHANGED:g} is a change beyond noise.</p></section>"
        f"<figure>{figure}<figcaption>{html.escape(caption)}</figcaption></figure>"
        f"<h2>Base parameters</h2>{_parameter_table(c)}</body></html>\n"
    )


def write_comparison(path: str | Path, c: Comparison) -> None:
    """Write the comparison's HTML page atomically."""
    write_text(path, render_comparison_html(c))
