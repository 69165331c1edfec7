"""Fixtures shared by the whole suite: where the shipped robots and the real KUKA logs are."""

from __future__ import annotations

import os
from pathlib import Path

# One BLAS thread per test process: results do not depend on the core count, and a test
# run does not oversubscribe a small shared machine. Must happen before numpy loads.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import pytest  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
ROBOTS = REPO / "sample_data" / "robots"
# CI clones the project next to a copy of the workplace's shared/ folder.
SHARED = Path(os.environ.get("DYNID_SHARED", REPO.parent / "shared"))
KUKA = SHARED / "data" / "kuka_lwr4"


@pytest.fixture(scope="session")
def robots_dir() -> Path:
    return ROBOTS


@pytest.fixture(scope="session")
def kuka_dir() -> Path:
    if not (KUKA / "measurements_1.csv").is_file():
        pytest.skip(f"real KUKA LWR4+ logs not found under {KUKA} (set DYNID_SHARED)")
    return KUKA
