"""The linear parametrization Y(q, q̇, q̈) π = τ, with named columns.

Columns
-------
First 10 standard inertial parameters per body (joint order), named
``<joint>.m, <joint>.mx, <joint>.my, <joint>.mz, <joint>.Ixx, <joint>.Ixy, <joint>.Ixz,
<joint>.Iyy, <joint>.Iyz, <joint>.Izz`` — mass, first moments m·c and the inertia tensor
**about the body frame origin**, in the body frame (see `dynid.pipeline.model`). Pinocchio's
``computeJointTorqueRegressor`` uses the order m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz
(Iyy and Ixz swapped) in the same frames. Then, per joint (joint-major), the drive columns
the caller selects: ``<joint>.Ia`` (rotor inertia, q̈_i), ``<joint>.Fv`` (viscous, q̇_i),
``<joint>.Fc`` (Coulomb, sgn q̇_i or tanh(q̇_i/ε)), ``<joint>.Fo`` (constant offset).

Rows are sample-major: row k·n + i is joint i at sample k.

How it is computed
------------------
The torque of joint i is the projection on its axis of the wrenches of all bodies j it
carries. Body j's wrench about its origin is linear in its 10 parameters with a (6, 10)
coefficient matrix built from its velocity and acceleration; projecting it on axis i needs
only axis i and the lever arm o_j − o_i expressed in frame j. So each (ancestor i, body j)
pair gives 10 entries by a handful of vector products, vectorized over samples and pairs,
in chunks of samples so temporaries stay in cache and memory stays bounded.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dynid.pipeline.atomic import write_json
from dynid.pipeline.dynamics import coulomb_term
from dynid.pipeline.errors import ParameterFileError
from dynid.pipeline.kinematics import as_batch, cross, world_states
from dynid.pipeline.model import DRIVE_NAMES, INERTIAL_NAMES, Drive, RobotModel

FRICTION_KINDS: tuple[str, ...] = ("viscous", "coulomb", "offset")
_DRIVE_COLUMN = {"viscous": "Fv", "coulomb": "Fc", "offset": "Fo"}


@dataclass(frozen=True)
class RegressorOptions:
    """Which drive columns the regressor has.

    friction : subset of ("viscous", "coulomb", "offset")
    coulomb_eps : None for sgn(q̇); else the ε of the smooth tanh(q̇/ε) (rad/s)
    armature : add a rotor-inertia column per joint
    """

    friction: tuple[str, ...] = ("viscous", "coulomb")
    coulomb_eps: float | None = None
    armature: bool = True

    def __post_init__(self) -> None:
        unknown = [f for f in self.friction if f not in FRICTION_KINDS]
        if unknown:
            raise ValueError(f"unknown friction kind(s) {unknown}; choose from {FRICTION_KINDS}")
        # Canonical order and no duplicates, so equal options compare equal.
        object.__setattr__(self, "friction", tuple(f for f in FRICTION_KINDS if f in self.friction))
        if self.coulomb_eps is not None and not self.coulomb_eps > 0:
            raise ValueError(f"coulomb_eps must be positive, got {self.coulomb_eps}")

    @property
    def drive_columns(self) -> tuple[str, ...]:
        """Per-joint drive column suffixes in column order (subset of DRIVE_NAMES)."""
        selected = (["Ia"] if self.armature else []) + [_DRIVE_COLUMN[f] for f in self.friction]
        return tuple(name for name in DRIVE_NAMES if name in selected)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form (for model.json and .npz metadata)."""
        return {"friction": list(self.friction), "coulomb_eps": self.coulomb_eps, "armature": self.armature}

    @classmethod
    def from_dict(cls, data: dict[str, object]) -> RegressorOptions:
        """Inverse of `to_dict`."""
        eps = data.get("coulomb_eps")
        return cls(
            friction=tuple(str(f) for f in data.get("friction", ())),  # type: ignore[attr-defined]
            coulomb_eps=None if eps is None else float(eps),  # type: ignore[arg-type]
            armature=bool(data.get("armature", True)),
        )


def column_names(model: RobotModel, options: RegressorOptions) -> tuple[str, ...]:
    """Names of the regressor's columns, in order (see the module docstring)."""
    inertial = [f"{j}.{p}" for j in model.joint_names for p in INERTIAL_NAMES]
    drive = [f"{j}.{d}" for j in model.joint_names for d in options.drive_columns]
    return tuple(inertial + drive)


def parameter_vector(model: RobotModel, options: RegressorOptions) -> np.ndarray:
    """The model's own parameter values in column order, shape (p,)."""
    drives = model.drive_array()
    selected = [DRIVE_NAMES.index(d) for d in options.drive_columns]
    return np.concatenate([np.asarray(model.inertials, dtype=float).ravel(), drives[:, selected].ravel()])


class _Structure:
    """Fixed per-model arrays: joint axes, revolute flags and the ancestry mask of the regressor."""

    def __init__(self, model: RobotModel) -> None:
        n = model.n_dof
        self.axes = np.array([jt.axis for jt in model.joints], dtype=float).reshape(n, 3)
        self.revolute = model.revolute_mask
        carries = np.zeros((n, n), dtype=bool)  # carries[i, j]: joint i moves body j
        for j in range(n):
            i = j
            while i >= 0:
                carries[i, j] = True
                i = model.joints[i].parent
        self.mask = np.repeat(carries, 10, axis=1).astype(float)  # (n, 10 n)
        stops = []
        for i in range(n):
            carried = np.flatnonzero(carries[i])
            stops.append(int(carried.max()) + 1)
        contiguous = all(
            carries[i, i : stops[i]].all() and carries[i].sum() == stops[i] - i for i in range(n)
        )
        self.subtree_stop: list[int] | None = stops if contiguous else None
        self._world: np.ndarray | None = None

    def world_buffer(self, n_samples: int) -> np.ndarray:
        """A reusable (N, 6, n, 10) work array whose never-written entries are zero."""
        n = len(self.revolute)
        if self._world is None or self._world.shape[0] < n_samples:
            self._world = np.zeros((n_samples, 6, n, 10))
        return self._world[:n_samples]


def _cross(a: tuple[np.ndarray, ...], b: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _inertial_block(
    model: RobotModel,
    structure: _Structure,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    out: np.ndarray,
    world: np.ndarray,
) -> None:
    """Write the inertial part of the regressor, shape (N, n, 10 n), into `out`.

    For each body, the wrench (moment about the base origin; force) produced by each of its
    10 parameters is built directly in the base frame, giving W (N, 6, 10 n). Joint i's
    rows are then its Plücker axis (z_i, o_i × z_i) (or (0, z_i) when prismatic) times the
    blocks of the bodies it carries.
    """
    n_samples, n = q.shape
    ws = world_states(model, q, qd, qdd)
    w = tuple(ws.omega)
    wd = tuple(ws.omega_dot)
    a = tuple(ws.acc)
    origin = tuple(ws.pos)
    axes = [tuple(ws.rot[:, c]) for c in range(3)]  # body axis c in the base frame
    # Body-frame components of ω and ω̇ (the inertia tensor is constant in the body frame).
    w_b = [axes[c][0] * w[0] + axes[c][1] * w[1] + axes[c][2] * w[2] for c in range(3)]
    wd_b = [axes[c][0] * wd[0] + axes[c][1] * wd[1] + axes[c][2] * wd[2] for c in range(3)]
    # `world` is reused between chunks; the force rows of the inertia columns stay zero.

    def put(col: int, moment: tuple[np.ndarray, ...], force: tuple[np.ndarray, ...] | None) -> None:
        # Shift the moment from the body origin to the base origin: + o × f.
        if force is None:
            for k in range(3):
                world[:, k, :, col] = moment[k]
            return
        shift = _cross(origin, force)
        for k in range(3):
            world[:, k, :, col] = moment[k] + shift[k]
            world[:, 3 + k, :, col] = force[k]

    shift = _cross(origin, a)
    for k in range(3):
        world[:, k, :, 0] = shift[k]
        world[:, 3 + k, :, 0] = a[k]
    w_sq = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    for c in range(3):
        r_c = axes[c]
        w_dot_r = w[0] * r_c[0] + w[1] * r_c[1] + w[2] * r_c[2]
        wd_x_r = _cross(wd, r_c)
        # ω × (ω × r) = ω (ω·r) − r |ω|²
        force = tuple(wd_x_r[k] + w[k] * w_dot_r - r_c[k] * w_sq for k in range(3))
        put(1 + c, _cross(r_c, a), force)
    for c, (r1, r2) in enumerate(((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
        col1, col2 = axes[r1], axes[r2]
        if r1 == r2:
            lin_wd = tuple(col1[k] * wd_b[r1] for k in range(3))
            lin_w = tuple(col1[k] * w_b[r1] for k in range(3))
        else:
            lin_wd = tuple(col1[k] * wd_b[r2] + col2[k] * wd_b[r1] for k in range(3))
            lin_w = tuple(col1[k] * w_b[r2] + col2[k] * w_b[r1] for k in range(3))
        turn = _cross(w, lin_w)
        put(4 + c, tuple(lin_wd[k] + turn[k] for k in range(3)), None)
    plucker = np.empty((n_samples, n, 6))
    rev = structure.revolute
    z = ws.axis
    lin = _cross(origin, tuple(z))
    for k in range(3):
        plucker[:, :, k] = np.where(rev, z[k], 0.0)
        plucker[:, :, 3 + k] = np.where(rev, lin[k], z[k])
    flat = world.reshape(n_samples, 6, n * 10)
    if structure.subtree_stop is not None:
        # Depth-first joint order: the bodies joint i carries are the contiguous block i..stop.
        for i in range(n):
            stop = structure.subtree_stop[i]
            out[:, i, : 10 * i] = 0.0
            out[:, i, 10 * stop :] = 0.0
            out[:, i, 10 * i : 10 * stop] = np.matmul(plucker[:, i, None, :], flat[:, :, 10 * i : 10 * stop])[
                :, 0
            ]
    else:
        np.multiply(np.matmul(plucker, flat), structure.mask, out=out)


def _fill_chunk(
    model: RobotModel,
    structure: _Structure,
    options: RegressorOptions,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    out: np.ndarray,
) -> None:
    """Write the regressor rows of samples q (m, n) into out (m, n, p)."""
    n = model.n_dof
    world = structure.world_buffer(q.shape[0])
    _inertial_block(model, structure, q, qd, qdd, out[:, :, : 10 * n], world)
    columns = options.drive_columns
    if not columns:
        return
    k = len(columns)
    out[:, :, 10 * n :] = 0.0
    diag = np.arange(n)
    signals = {"Ia": qdd, "Fv": qd, "Fo": np.ones_like(qd)}
    if "Fc" in columns:
        signals["Fc"] = coulomb_term(qd, options.coulomb_eps)
    for c, name in enumerate(columns):
        out[:, diag, 10 * n + diag * k + c] = signals[name]


def regressor_chunks(
    model: RobotModel,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    options: RegressorOptions,
    *,
    chunk: int = 2048,
) -> Iterator[tuple[slice, np.ndarray]]:
    """Yield (sample slice, regressor rows (m·n, p)) chunk by chunk; memory is O(chunk), not O(N).

    The yielded array is reused between iterations: copy it if you keep it.
    """
    n = model.n_dof
    q, qd, qdd = as_batch(q, n, "q"), as_batch(qd, n, "qd"), as_batch(qdd, n, "qdd")
    if not (q.shape == qd.shape == qdd.shape):
        raise ValueError(f"q, qd, qdd shapes differ: {q.shape}, {qd.shape}, {qdd.shape}")
    structure = _Structure(model)
    p = len(column_names(model, options))
    buffer = np.empty((min(chunk, q.shape[0]), n, p))
    for start in range(0, q.shape[0], chunk):
        stop = min(start + chunk, q.shape[0])
        view = buffer[: stop - start]
        _fill_chunk(model, structure, options, q[start:stop], qd[start:stop], qdd[start:stop], view)
        yield slice(start, stop), view.reshape((stop - start) * n, p)


def regressor(
    model: RobotModel,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    options: RegressorOptions | None = None,
    *,
    chunk: int = 2048,
) -> np.ndarray:
    """The stacked regressor Ȳ, shape (N·n, p), rows sample-major.

    Parameters
    ----------
    q, qd, qdd : array-like, shape (N, n) or (n,)
    options : which drive columns (default: armature, viscous, Coulomb)
    """
    options = options or RegressorOptions()
    n = model.n_dof
    q, qd, qdd = as_batch(q, n, "q"), as_batch(qd, n, "qd"), as_batch(qdd, n, "qdd")
    p = len(column_names(model, options))
    out = np.empty((q.shape[0], n, p))
    structure = _Structure(model)
    for start in range(0, q.shape[0], chunk):
        stop = min(start + chunk, q.shape[0])
        _fill_chunk(
            model, structure, options, q[start:stop], qd[start:stop], qdd[start:stop], out[start:stop]
        )
    return out.reshape(q.shape[0] * n, p)


def model_with_parameters(
    model: RobotModel, names: tuple[str, ...] | list[str], values: np.ndarray
) -> RobotModel:
    """A copy of `model` with the named parameters set (names as in `column_names`).

    Unnamed parameters keep the model's values. Raises ParameterFileError for a name that
    is not a parameter of this robot.
    """
    values = np.asarray(values, dtype=float).ravel()
    if len(names) != values.size:
        raise ParameterFileError(f"{len(names)} names but {values.size} values")
    index = {name: k for k, name in enumerate(model.joint_names)}
    inertials = np.array(model.inertials, dtype=float)
    drives = model.drive_array()
    for name, value in zip(names, values, strict=True):
        joint, _, param = name.rpartition(".")
        if joint not in index or (param not in INERTIAL_NAMES and param not in DRIVE_NAMES):
            raise ParameterFileError(
                f"'{name}' is not a parameter of robot '{model.name}'",
                hint=f"Names look like {model.joint_names[0]}.m or {model.joint_names[0]}.Fv",
            )
        if param in INERTIAL_NAMES:
            inertials[index[joint], INERTIAL_NAMES.index(param)] = value
        else:
            drives[index[joint], DRIVE_NAMES.index(param)] = value
    return model.with_inertials(inertials).with_drives(tuple(Drive(*row) for row in drives))


def all_parameters(model: RobotModel) -> tuple[tuple[str, ...], np.ndarray]:
    """Every parameter of the model (10 per body, then all 4 drive parameters per joint)."""
    full = RegressorOptions(friction=FRICTION_KINDS, armature=True)
    return column_names(model, full), parameter_vector(model, full)


def write_parameters(
    path: str | Path,
    model: RobotModel,
    names: tuple[str, ...] | None = None,
    values: np.ndarray | None = None,
) -> None:
    """Write a named parameter vector as JSON (default: all of the model's own parameters)."""
    if names is None or values is None:
        names, values = all_parameters(model)
    payload = {
        "format": "dynid-parameters",
        "version": 1,
        "robot": model.name,
        "parameters": {
            name: float(v) for name, v in zip(names, np.asarray(values, dtype=float), strict=True)
        },
    }
    write_json(path, payload)


def read_parameters(path: str | Path) -> dict[str, float]:
    """Read a named parameter vector written by `write_parameters` (or a plain {name: value} object)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ParameterFileError("no such file", path=path) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ParameterFileError(f"not valid JSON ({exc})", path=path) from None
    params = data.get("parameters", data) if isinstance(data, dict) else None
    if not isinstance(params, dict):
        raise ParameterFileError("expected an object of name: value pairs", path=path)
    out: dict[str, float] = {}
    for name, value in params.items():
        if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
            raise ParameterFileError(f"parameter '{name}' is not a finite number", path=path)
        out[str(name)] = float(value)
    return out
