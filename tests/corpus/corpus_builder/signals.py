"""The numbers behind the cases: a seeded 2R motion, its torques, and CSV text of them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .registry import JOINTS, REPO


def motion(n: int, rate: float, *, seed: int = 7) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """t (s), q, qd, qdd of a 2-joint sum of sines: persistently exciting, within ±3 rad, 3 rad/s."""
    t = np.arange(n) / rate
    freqs = np.array([0.23, 0.61, 1.07])
    rng = np.random.default_rng(seed)
    amp = np.array([[0.6, 0.35, 0.15], [0.7, 0.3, 0.2]])
    phase = rng.uniform(0, 2 * np.pi, size=amp.shape)
    w = 2 * np.pi * freqs
    arg = w[None, None, :] * t[:, None, None] + phase[None]
    q = (amp[None] * np.sin(arg)).sum(-1) + np.array([0.2, -0.3])
    qd = (amp[None] * w * np.cos(arg)).sum(-1)
    qdd = -(amp[None] * w**2 * np.sin(arg)).sum(-1)
    return t, q, qd, qdd


def torques(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, *, seed: int = 11) -> np.ndarray:
    """Nominal torques of the shipped planar 2R plus 1 % seeded Gaussian noise."""
    from dynid.pipeline.dynamics.equations import inverse_dynamics
    from dynid.pipeline.model.load import load_robot

    model = load_robot(REPO / "sample_data" / "robots" / "planar_2r.toml")
    tau = inverse_dynamics(model, q, qd, qdd)
    rng = np.random.default_rng(seed)
    return tau + 0.01 * np.std(tau, axis=0) * rng.standard_normal(tau.shape)


def csv_text(header: list[str], rows: np.ndarray, fmt: str = "%.9g", delimiter: str = ",") -> str:
    lines = [delimiter.join(header)]
    lines += [delimiter.join(fmt % v for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def canonical(t: np.ndarray, q: np.ndarray, tau: np.ndarray | None = None) -> tuple[list[str], np.ndarray]:
    header = ["t", *(f"q_{j}" for j in JOINTS)]
    cols = [t[:, None], q]
    if tau is not None:
        header += [f"tau_{j}" for j in JOINTS]
        cols.append(tau)
    return header, np.hstack(cols)


@dataclass(frozen=True)
class GoodLog:
    """The good log (``good_log.csv``) the data cases are made from, and its first 200 samples."""

    t: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    header: list[str]
    rows: np.ndarray
    text: str
    short_header: list[str]
    short_rows: np.ndarray


def good_log(n: int = 800, rate: float = 100.0) -> GoodLog:
    """8 s of the 2R motion at 100 Hz with its torques, as canonical CSV columns."""
    t, q, qd, qdd = motion(n, rate)
    tau = torques(q, qd, qdd)
    header, rows = canonical(t, q, tau)
    short_header, short_rows = canonical(t[:200], q[:200], tau[:200])
    return GoodLog(t, q, tau, header, rows, csv_text(header, rows), short_header, short_rows)
