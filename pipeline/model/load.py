"""Load a robot file by its extension.

`load_robot` dispatches on the file name: ``.urdf`` and ``.xml`` go to
`dynid.pipeline.model.urdf.robot_from_urdf`, ``.toml`` to `dynid.pipeline.model.dh.robot_from_toml`.
`describe` summarizes a loaded model as plain data (for ``--json`` output and reports).

The checks and transforms both loaders share live in `dynid.pipeline.model.geometry`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from dynid.pipeline.errors import RobotFileError
from dynid.pipeline.model.dh import robot_from_toml
from dynid.pipeline.model.parallelogram import is_parallelogram_file, parallelogram_from_toml
from dynid.pipeline.model.robot import JointKind, RobotModel
from dynid.pipeline.model.urdf import robot_from_urdf

URDF_SUFFIXES: tuple[str, ...] = (".urdf", ".xml")
"""File name endings read as URDF."""

TOML_SUFFIXES: tuple[str, ...] = (".toml",)
"""File name endings read as a DH/MDH TOML description."""


def load_robot(path: str | Path) -> RobotModel:
    """Load a robot description, choosing the reader by the file's extension.

    Parameters
    ----------
    path : str or Path
        A URDF (``.urdf``, ``.xml``) or DH/MDH TOML (``.toml``) file.

    Returns
    -------
    RobotModel

    Raises
    ------
    RobotFileError
        If the file does not exist, has an unknown extension, or is not a valid robot.
    """
    path = Path(path)
    if not path.exists():
        raise RobotFileError("no such robot file", path=path, hint="Check the path and the working directory")
    if not path.is_file():
        raise RobotFileError("not a file", path=path, hint="Give a .urdf or .toml robot file, not a folder")
    suffix = path.suffix.lower()
    if suffix in URDF_SUFFIXES:
        return robot_from_urdf(path)
    if suffix in TOML_SUFFIXES:
        if is_parallelogram_file(path):
            return parallelogram_from_toml(path)
        return robot_from_toml(path)
    if suffix == ".xacro":
        raise RobotFileError(
            "is a xacro macro file, not a URDF",
            path=path,
            hint="Expand it first, e.g. `xacro robot.urdf.xacro > robot.urdf`",
        )
    if suffix in LOG_SUFFIXES:
        raise RobotFileError(
            f"is a log ({suffix}), not a robot file",
            path=path,
            hint="Swapped arguments? The robot file comes first: dynid COMMAND ROBOT LOG ... "
            "(a URDF or a DH/MDH TOML file)",
        )
    raise RobotFileError(
        f"unknown robot file type {suffix or '(no extension)'!r}",
        path=path,
        hint="Use a URDF (.urdf or .xml) or a DH/MDH TOML file (.toml)",
    )


LOG_SUFFIXES = (".csv", ".tsv", ".txt", ".mcap", ".db3", ".bag", ".parquet", ".zst", ".zstd")
"""Extensions of logs: a log given as the robot is a swapped pair of arguments."""


def describe(model: RobotModel) -> dict[str, object]:
    """A JSON-ready summary of a robot: joints, kinds, limits, masses.

    Parameters
    ----------
    model : RobotModel

    Returns
    -------
    dict
        ``name``, ``source``, ``n_dof``, ``n_revolute``, ``total_mass`` (kg, the moving bodies only),
        ``gravity`` (m/s², base frame) and ``joints``: one dict per joint with ``name``,
        ``kind``, ``parent`` (joint name or None), ``child_link``, ``continuous``, ``mass``
        and the limits ``lower``, ``upper``, ``velocity``, ``acceleration``, ``effort``
        (None where the file gives none).
    """

    def finite_or_none(value: float) -> float | None:
        return float(value) if np.isfinite(value) else None

    joints = []
    body_mass = dict(zip(model.body_names, np.asarray(model.inertials)[:, 0], strict=True))
    for joint in model.joints:
        lim = joint.limits
        joints.append(
            {
                "name": joint.name,
                "kind": joint.kind.value,
                "parent": None if joint.parent < 0 else model.joints[joint.parent].name,
                "child_link": joint.child_link,
                "continuous": bool(joint.continuous),
                "mass": float(body_mass.get(joint.child_link if model.closure else joint.name, 0.0)),
                "lower": finite_or_none(lim.lower),
                "upper": finite_or_none(lim.upper),
                "velocity": finite_or_none(lim.velocity),
                "acceleration": finite_or_none(lim.acceleration),
                "effort": finite_or_none(lim.effort),
            }
        )
    closure = model.closure
    extra: dict[str, object] = {}
    if closure is not None:
        extra["closure"] = {
            "kind": closure.kind,
            "bodies": list(model.body_names),
            "coupling": np.asarray(closure.coupling).tolist(),
            "geometry": dict(closure.geometry),
        }
    return {
        **extra,
        "name": model.name,
        "source": model.source,
        "n_dof": model.n_dof,
        "n_revolute": int(np.count_nonzero([j.kind is JointKind.REVOLUTE for j in model.joints])),
        "total_mass": float(np.sum(model.inertials[:, 0])) if model.n_dof else 0.0,
        "gravity": [float(g) for g in model.gravity],
        "joints": joints,
    }
