"""Where the suite's inputs and oracles are, and how a missing one is reported.

Pinocchio and the real KUKA LWR4+ logs are required: conftest.py stops the run when either is
missing, unless the run opts out with ``DYNID_SKIP_PINOCCHIO=1`` or ``DYNID_SKIP_KUKA=1``; only
then do the tests that need them skip.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
ROBOTS = REPO / "sample_data" / "robots"
BAD_ROBOTS = REPO / "tests" / "data" / "robots"
# CI clones the project next to a copy of the workplace's shared/ folder.
SHARED = Path(os.environ.get("DYNID_SHARED", REPO.parent / "shared"))
KUKA = SHARED / "data" / "kuka_lwr4"
DYNID = Path(sys.executable).with_name("dynid")
"""The console script of the venv that runs the tests (for subprocess runs, as a user types)."""

SKIP_PINOCCHIO = os.environ.get("DYNID_SKIP_PINOCCHIO") == "1"
SKIP_KUKA = os.environ.get("DYNID_SKIP_KUKA") == "1"


def require_pinocchio():
    """The `pinocchio` module, or a skip when the run opted out with DYNID_SKIP_PINOCCHIO=1.

    Usable at module level (``pin = require_pinocchio()``) and inside tests or fixtures.
    """
    if SKIP_PINOCCHIO:
        pytest.skip("DYNID_SKIP_PINOCCHIO=1: the Pinocchio oracle is not used", allow_module_level=True)
    import pinocchio

    return pinocchio


def require_kuka() -> Path:
    """The folder of the real KUKA LWR4+ logs, or a skip when the run opted out with DYNID_SKIP_KUKA=1."""
    if SKIP_KUKA:
        pytest.skip("DYNID_SKIP_KUKA=1: the real KUKA LWR4+ logs are not used", allow_module_level=True)
    return KUKA


def dynid_script() -> Path:
    """The `dynid` console script next to the interpreter; a missing one is a broken install, not a skip."""
    if not DYNID.exists():
        pytest.fail(f"no dynid console script next to {sys.executable}: run `make .venv/.dynid-installed`")
    return DYNID
