"""The `dynid` package: its sub-packages live in the top-level folders cli/, pipeline/ and
trajectories/ (see setup.py); this folder holds what belongs to the root package itself:
`__main__` for ``python -m dynid`` and the Python API (`api.py`), re-exported here::

    import dynid

    result = dynid.identify("ur5.urdf", "log.mcap", cutoff=8)
    result.save("model.json")
    torques = dynid.predict("ur5.urdf", result, "other_log.mcap")

The names are imported on first use, so ``import dynid`` stays light (no numpy, no click).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from dynid.api import IdentifyResult, JointFit, Parameter, identify, load_model, predict

__all__ = ["IdentifyResult", "JointFit", "Parameter", "identify", "load_model", "predict"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from dynid import api

        return getattr(api, name)
    raise AttributeError(f"module 'dynid' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
