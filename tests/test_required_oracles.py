"""`make test` refuses to run without its oracles unless the run opts out (see conftest.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from helpers.oracles import REPO

# A collection-only run of one small, oracle-free module: enough for conftest's checks to act.
PROBE = [sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider", "tests/test_dh.py"]


def _probe(env_changes: dict[str, str]) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("DYNID_SKIP_")}
    env.update(env_changes)
    return subprocess.run(PROBE, capture_output=True, text=True, cwd=REPO, env=env, timeout=300)


@pytest.fixture
def broken_pinocchio(tmp_path: Path) -> str:
    """A PYTHONPATH on which `import pinocchio` fails, as on a machine without the `pin` package."""
    fake = tmp_path / "pinocchio"
    fake.mkdir()
    (fake / "__init__.py").write_text('raise ImportError("no pinocchio here (test stand-in)")\n')
    return os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])


def test_missing_pinocchio_stops_the_run_with_one_clear_error(broken_pinocchio: str) -> None:
    proc = _probe({"PYTHONPATH": broken_pinocchio})
    assert proc.returncode == pytest.ExitCode.USAGE_ERROR, proc.stdout + proc.stderr
    assert "Pinocchio (the `pin` package)" in proc.stderr
    assert "no pinocchio here" in proc.stderr
    assert "DYNID_SKIP_PINOCCHIO=1" in proc.stderr


def test_missing_pinocchio_is_accepted_when_the_run_opts_out(broken_pinocchio: str) -> None:
    proc = _probe({"PYTHONPATH": broken_pinocchio, "DYNID_SKIP_PINOCCHIO": "1"})
    assert proc.returncode == pytest.ExitCode.OK, proc.stdout + proc.stderr


def test_missing_kuka_logs_stop_the_run_unless_the_run_opts_out(tmp_path: Path) -> None:
    proc = _probe({"DYNID_SHARED": str(tmp_path)})
    assert proc.returncode == pytest.ExitCode.USAGE_ERROR, proc.stdout + proc.stderr
    assert f"not under {tmp_path / 'data' / 'kuka_lwr4'}" in proc.stderr
    assert "DYNID_SKIP_KUKA=1" in proc.stderr
    proc = _probe({"DYNID_SHARED": str(tmp_path), "DYNID_SKIP_KUKA": "1"})
    assert proc.returncode == pytest.ExitCode.OK, proc.stdout + proc.stderr
