"""The real KUKA LWR4+ logs (FloBaRoID, ~200 Hz, jittered): ingest with a pattern mapping, differentiate,
and compare the differentiated q̇ with the logged dq.

Measured here (default differentiation: cubic resampling to the 200.04 Hz median rate, 4th-order
zero-phase Butterworth at 10 Hz, 97 samples trimmed at each end), RMS(q̇ − dq_logged) per joint:

- measurements_1: [0.0018 0.0085 0.0029 0.0021 0.0073 0.0031 0.0020] rad/s (0.5–2.8 % of RMS dq)
- measurements_2: [0.0018 0.0081 0.0031 0.0021 0.0074 0.0030 0.0020] rad/s
- measurements_3: [0.0029 0.0037 0.0048 0.0028 0.0072 0.0051 0.0035] rad/s (0.4–1.2 %)

The logged dq came from the recording pipeline's own differentiation (README: RMS(dq − ∇q) ≈
0.02–0.04 rad/s against raw gradients), so agreement to a few mrad/s is what two sound
differentiators of the same positions can reach; the thresholds below are twice the worst figure.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from dynid.cli.main import cli
from dynid.pipeline.logs.ingest import read_log
from dynid.pipeline.model.load import load_robot
from scipy.interpolate import CubicSpline

MAPPING = ["--position", "q{i}", "--velocity", "dq{i}", "--effort", "tau{i}", "--acceleration", "none"]


@pytest.mark.parametrize("k", [1, 2, 3])
def test_kuka_ingest_differentiate_matches_logged_velocity(tmp_path, kuka_dir, k):
    src = kuka_dir / f"measurements_{k}.csv"
    urdf = kuka_dir / "kuka_lwr4.urdf"
    names = load_robot(urdf).joint_names
    log_csv, states_csv = tmp_path / "log.csv", tmp_path / "states.csv"
    runner = CliRunner()
    res = runner.invoke(cli, ["ingest", str(urdf), str(src), *MAPPING, "-o", str(log_csv)])
    assert res.exit_code == 0, res.output
    assert "ingest: 5027 samples × 7 joints (q, qd, tau)" in res.stderr
    res = runner.invoke(cli, ["differentiate", str(urdf), str(log_csv), "-o", str(states_csv)])
    assert res.exit_code == 0, res.output
    meta = json.loads(Path(str(states_csv) + ".json").read_text())
    d = meta["differentiate"]
    assert d["rate_hz"] == pytest.approx(200.0, rel=1e-3)
    assert d["max_interval_s"] < 0.0069  # README: dt from 3.2 to 6.8 ms
    assert meta["ingest"]["patterns"]["position"] == "q{i}"
    # Checked against the URDF's joint limits (ingest passes them): the real motion is well inside.
    assert meta["ingest"]["warnings"] == []

    log = read_log(log_csv, names)
    states = read_log(states_csv, names)
    assert states.acceleration is not None
    assert states.effort is not None
    dq = CubicSpline((log.t_ns - log.t_ns[0]) * 1e-9, log.velocity)((states.t_ns - log.t_ns[0]) * 1e-9)
    err = np.sqrt(np.mean((states.velocity - dq) ** 2, axis=0))
    scale = np.sqrt(np.mean(dq**2, axis=0))
    figures = (
        f"measurements_{k}: RMS(qd - dq_logged) = {np.array2string(err, precision=4)} rad/s, "
        f"relative {np.array2string(err / scale, precision=4)}"
    )
    assert np.all(err < 0.017), figures
    assert np.all(err / scale < 0.06), figures
    # Positions are only low-passed: they stay within encoder-level distance of the raw ones.
    q = CubicSpline((log.t_ns - log.t_ns[0]) * 1e-9, log.position)((states.t_ns - log.t_ns[0]) * 1e-9)
    assert np.abs(states.position - q).max() < 2e-3
