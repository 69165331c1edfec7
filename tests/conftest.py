"""Fixtures shared by the whole suite: where the shipped robots and the real KUKA logs are.

Two oracles are required, not optional: Pinocchio (the `pin` package, a test dependency) checks
the dynamics, and the real KUKA LWR4+ logs check the readers and the identification on real data.
Without either, the run stops with one clear error instead of skipping those tests. On a machine
where one cannot be had, opt out explicitly: ``DYNID_SKIP_PINOCCHIO=1`` or ``DYNID_SKIP_KUKA=1``
(the affected tests are then reported as skipped, with the reason).
"""

from __future__ import annotations

import os
from pathlib import Path

# One BLAS thread per test process: results do not depend on the core count, and a test
# run does not oversubscribe a small shared machine. Must happen before numpy loads.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import pytest  # noqa: E402
from helpers.oracles import KUKA, ROBOTS, SKIP_KUKA, SKIP_PINOCCHIO, require_kuka, require_pinocchio  # noqa: E402


def pytest_configure(config: pytest.Config) -> None:
    """Stop before collection when a required oracle is missing and no opt-out was given."""
    if not SKIP_PINOCCHIO:
        try:
            import pinocchio  # noqa: F401
        except ImportError as error:
            raise pytest.UsageError(
                f"Pinocchio (the `pin` package), the oracle of the dynamics tests, cannot be imported "
                f"({error}): install the test dependencies (`make .venv/.dynid-installed`), or set "
                "DYNID_SKIP_PINOCCHIO=1 to run without it"
            ) from error
    if not SKIP_KUKA and not (KUKA / "measurements_1.csv").is_file():
        raise pytest.UsageError(
            f"the real KUKA LWR4+ logs are not under {KUKA}: set DYNID_SHARED to the folder holding "
            "data/kuka_lwr4/, or set DYNID_SKIP_KUKA=1 to run without them"
        )


@pytest.fixture(scope="session")
def robots_dir() -> Path:
    return ROBOTS


@pytest.fixture(scope="session")
def kuka_dir() -> Path:
    return require_kuka()


@pytest.fixture(scope="session")
def pin():
    """Pinocchio, the oracle of the comparison tests (a test-only dependency)."""
    return require_pinocchio()
