"""The shipped experiment Makefile (sample_data/experiment) on a short trajectory of the planar 2R.

One module-scoped run of `make -j2` builds every stage; the tests then check the files, that
a second `make` has nothing to do, that touching a middle file re-runs exactly the stages
downstream of it, and that a failing stage leaves no target behind (.DELETE_ON_ERROR).
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from helpers.oracles import dynid_script

REPO = Path(__file__).resolve().parents[1]
MAKEFILE = REPO / "sample_data" / "experiment" / "Makefile"
DYNID = dynid_script()

SETTINGS = [
    f"DYNID={DYNID} -q",
    f"ROBOT={REPO / 'sample_data' / 'robots' / 'planar_2r.toml'}",
    "DURATION=3",
    "TRAJECTORY_FLAGS=--max-evals 20 --random 2 --starts 1",
]
STAGES = [
    "trajectory",
    "simulate",
    "ingest",
    "differentiate",
    "regressor",
    "solve",
    "report",
    "predict",
    "validate",
]


def _make(cwd: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    result = subprocess.run(
        ["make", "-f", str(MAKEFILE), *SETTINGS, *args], cwd=cwd, capture_output=True, text=True, timeout=300
    )
    if check:
        assert result.returncode == 0, result.stdout + result.stderr
    return result


def _stages_run(dry_run: str) -> set[str]:
    return {stage for stage in STAGES if f" {stage} " in dry_run}


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Path:
    cwd = tmp_path_factory.mktemp("experiment")
    result = _make(cwd, "-j2")
    assert "report: " in result.stdout
    assert str(cwd / "out" / "report.html") in result.stdout
    return cwd


def test_every_stage_produced_its_file(built: Path) -> None:
    out = built / "out"
    for name in (
        "trajectory.csv",
        "identification.mcap",
        "identification.truth.json",
        "log.csv",
        "states.csv",
        "regressor.npz",
        "model.json",
        "report.html",
        "report.md",
        "validation.mcap",
        "prediction.csv",
        "validation.json",
    ):
        assert (out / name).is_file(), name
        assert (out / name).stat().st_size > 0, name
    validation = json.loads((out / "validation.json").read_text())
    assert validation  # validate's JSON summary parsed
    assert not list(out.glob("*.tmp"))
    assert not list(out.glob(".*.part"))


def test_nothing_rebuilt_when_nothing_changed(built: Path) -> None:
    assert _stages_run(_make(built, "-n").stdout) == set()
    assert _make(built, "-q", "out/report.html", "out/validation.json", check=False).returncode == 0


def test_changes_rerun_only_what_depends_on_them(built: Path) -> None:
    out = built / "out"
    (out / "states.csv").touch()
    assert _stages_run(_make(built, "-n").stdout) == {"regressor", "solve", "report", "predict", "validate"}
    # Bring the downstream files forward in dependency order: up to date again, nothing to do.
    for name in (
        "regressor.npz",
        "model.json",
        "report.html",
        "report.md",
        "prediction.csv",
        "validation.json",
    ):
        (out / name).touch()
    assert _stages_run(_make(built, "-n").stdout) == set()
    (out / "model.json").touch()
    assert _stages_run(_make(built, "-n").stdout) == {"report", "predict", "validate"}
    _make(built, "-j2")
    assert _stages_run(_make(built, "-n").stdout) == set()


def test_a_failing_stage_leaves_no_target(built: Path) -> None:
    """validate's quality gate fails (exit 3): its half-written stdout target is deleted."""
    out = built / "out"
    (out / "validation.json").unlink()
    result = _make(built, "VALIDATE_FLAGS=--max-rel-error 1e-6", check=False)
    assert result.returncode != 0
    assert " validate " in result.stdout
    assert not (out / "validation.json").exists()
    _make(built)  # and the experiment recovers
    assert (out / "validation.json").is_file()
