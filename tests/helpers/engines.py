"""The regressor's two engines (compiled kernel, recorded numpy recursion), selectable in a test."""

from __future__ import annotations

import pytest
from dynid.pipeline.dynamics import compiled
from dynid.pipeline.dynamics import regressor as regressor_module

ENGINES = ("compiled", "numpy")


def use_engine(monkeypatch: pytest.MonkeyPatch, engine: str) -> None:
    """Make the regressor run on `engine` for the rest of the test (skip if it cannot run here)."""
    if engine == "numpy":
        monkeypatch.setenv("DYNID_NO_JIT", "1")
        return
    monkeypatch.delenv("DYNID_NO_JIT", raising=False)
    if not compiled.available():
        pytest.skip("numba is not installed (extra dynid[fast])")
    # `engine="auto"` gives the kernel to calls of any size, as the tests' calls are small.
    monkeypatch.setattr(regressor_module, "COMPILED_MIN_SAMPLES", 0)


def available_engines() -> list[str]:
    """The engines that can run here (numpy always; compiled with numba)."""
    return [e for e in ENGINES if e == "numpy" or compiled._importable()]
