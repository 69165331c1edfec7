"""The commands users wait for import only what they use: no plotting, signal-processing or
optimization package and no JIT compiler (each costs 0.3–1.2 s of import in a fresh process)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from dynid.pipeline.dynamics.equations import inverse_dynamics
from dynid.pipeline.logs.log import Log, write_log_csv
from dynid.pipeline.model.load import load_robot
from helpers.identify import sines, with_friction

_PROBE = """
import json, sys
from dynid.cli.main import cli
try:
    cli(sys.argv[1:], standalone_mode=False)
finally:
    print(json.dumps(sorted(sys.modules)))
"""


def _modules_of(args: list[str]) -> set[str]:
    # A fresh interpreter: this test process has imported everything for other tests.
    proc = subprocess.run([sys.executable, "-c", _PROBE, *args], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    return set(json.loads(proc.stdout.strip().splitlines()[-1]))


def _packages(modules: set[str], *prefixes: str) -> list[str]:
    return sorted(m for m in modules if any(m == p or m.startswith(p + ".") for p in prefixes))


def test_identify_and_predict_import_only_what_they_use(tmp_path: Path, robots_dir: Path) -> None:
    robot = robots_dir / "articulated_3r.toml"
    model = with_friction(load_robot(robot))
    t, q, qd, qdd = sines(model, 20.0, 200.0, seed=0)
    tau = inverse_dynamics(model, q, qd, qdd) + np.random.default_rng(1).normal(size=(t.size, 3)) * 0.02
    write_log_csv(
        tmp_path / "log.csv", Log(np.round(t * 1e9).astype(np.int64), model.joint_names, q, effort=tau)
    )
    out = tmp_path / "out"
    identify = _modules_of(["-q", "identify", str(robot), str(tmp_path / "log.csv"), "-o", str(out)])
    assert _packages(identify, "matplotlib", "scipy.signal", "scipy.optimize", "numba") == []
    assert "scipy.linalg" in identify  # the probe sees imports: least squares needs SciPy's LAPACK
    predict = _modules_of(
        [
            "-q",
            "predict",
            str(robot),
            str(out / "model.json"),
            str(tmp_path / "log.csv"),
            "-o",
            str(tmp_path / "p.csv"),
        ]
    )
    assert _packages(predict, "matplotlib", "scipy.signal", "scipy.optimize", "numba") == []
    assert (tmp_path / "p.csv").is_file()
