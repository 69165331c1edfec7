"""The linear parametrization Y(q, q̇, q̈) π = τ, with named columns.

Columns
-------
First 10 standard inertial parameters per body (joint order), named
``<joint>.m, <joint>.mx, <joint>.my, <joint>.mz, <joint>.Ixx, <joint>.Ixy, <joint>.Ixz,
<joint>.Iyy, <joint>.Iyz, <joint>.Izz`` — mass, first moments m·c and the inertia tensor
**about the body frame origin**, in the body frame (see `dynid.pipeline.model.robot`). Pinocchio's
``computeJointTorqueRegressor`` uses the order m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz
(Iyy and Ixz swapped) in the same frames. Then, per joint (joint-major), the drive columns
the caller selects: ``<joint>.Ia`` (rotor inertia, q̈_i), ``<joint>.Fv`` (viscous, q̇_i),
``<joint>.Fc`` (Coulomb, sgn q̇_i or tanh(q̇_i/ε)), ``<joint>.Fo`` (constant offset).

Rows are sample-major: row k·n + i is joint i at sample k.

A closed chain (`RobotModel.closure`, e.g. the parallelogram arm) has one block of 10 columns
per body of its spanning tree, named by the body (``link3.mx``), and its drive columns per
independent joint; its rows are Tᵀ times the tree's rows at θ = T q (one implementation with
`dynid.pipeline.dynamics.equations`, which projects the tree's dynamics the same way).

How it is computed
------------------
The torque of joint i is the projection of the wrenches of the bodies j it carries on its
axis. In body j's frame, body j's wrench (moment about its origin; force) is linear in its 10
parameters, Wⱼ = Aⱼ πⱼ, with a (6, 10) matrix Aⱼ whose entries are linear in 12 features of the
body's motion (linear acceleration a − g, ω̇, and the products ωₖωₗ). Joint i's axis, as a unit
twist Zᵢⱼ expressed in frame j, then gives row i's block of body j: Yᵢⱼ = Zᵢⱼᵀ Aⱼ.

Samples are processed in blocks. One recursion over the joints, vectorized over the block's
samples and recorded once per model as a `Tape` of numpy calls, computes every body's features
and every ancestor twist Zᵢⱼ (each joint moves its parent's twists into its own frame). Batched
matrix products then do the rest per sample: Aⱼ from the features (one product with a constant
matrix) and Yᵢⱼ for all ancestors i at once, into a small staging block of rows that is copied
to the output in order (so the output, the only large array, is written once, sequentially).
Only the joints that can carry body j (first[j] ≤ i ≤ j) enter its products; the rest of the
staging block is zero from the start.

With numba installed (the ``dynid[fast]`` extra) a compiled kernel
(`dynid.pipeline.dynamics.compiled`) computes the same rows one sample at a time, about 2–3×
faster once loaded; `regressor(engine=...)` chooses (by default the kernel for calls of
`COMPILED_MIN_SAMPLES` states or more), ``DYNID_NO_JIT=1`` keeps the numpy path. The two agree
to round-off (tested to 1e-12).
"""

from __future__ import annotations

import functools
import json
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import SupportsFloat, cast

import numpy as np
from dynid.pipeline.common.atomic import write_json
from dynid.pipeline.common.blas import single_threaded_blas
from dynid.pipeline.dynamics import compiled
from dynid.pipeline.dynamics.kinematics import as_batch
from dynid.pipeline.dynamics.recursion import BodyRecursion, fingerprint, wrench_map
from dynid.pipeline.dynamics.tape import ProgramCache
from dynid.pipeline.errors import ParameterFileError
from dynid.pipeline.model.robot import DRIVE_NAMES, INERTIAL_NAMES, Drive, RobotModel

FRICTION_KINDS: tuple[str, ...] = ("viscous", "coulomb", "offset")
DEFAULT_FRICTION: tuple[str, ...] = ("viscous", "coulomb", "offset")
"""The friction columns when none are chosen, everywhere (library and commands): viscous, Coulomb
and a constant offset per joint. Sensor and current offsets are the rule on real arms, and an
offset column costs one parameter per joint (Gautier, Khalil & Dombre ch. 12)."""
_DRIVE_COLUMN = {"viscous": "Fv", "coulomb": "Fc", "offset": "Fo"}


@dataclass(frozen=True)
class RegressorOptions:
    """Which drive columns the regressor has.

    friction : subset of ("viscous", "coulomb", "offset"); default `DEFAULT_FRICTION`
    coulomb_eps : None for sgn(q̇); else the ε of the smooth tanh(q̇/ε) (rad/s)
    armature : add a rotor-inertia column per joint
    """

    friction: tuple[str, ...] = DEFAULT_FRICTION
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
            friction=tuple(str(f) for f in cast("Iterable[object]", data.get("friction", ()))),
            coulomb_eps=None if eps is None else float(cast("SupportsFloat", eps)),
            armature=bool(data.get("armature", True)),
        )


def column_names(model: RobotModel, options: RegressorOptions) -> tuple[str, ...]:
    """Names of the regressor's columns, in order (see the module docstring)."""
    inertial = [f"{j}.{p}" for j in model.body_names for p in INERTIAL_NAMES]
    drive = [f"{j}.{d}" for j in model.joint_names for d in options.drive_columns]
    return tuple(inertial + drive)


def parameter_vector(model: RobotModel, options: RegressorOptions) -> np.ndarray:
    """The model's own parameter values in column order, shape (p,)."""
    drives = model.drive_array()
    selected = [DRIVE_NAMES.index(d) for d in options.drive_columns]
    return np.concatenate([np.asarray(model.inertials, dtype=float).ravel(), drives[:, selected].ravel()])


_BLOCK = 1024
"""Samples per replay of the recorded recursion: large enough to amortize numpy's per-call cost."""

_SUB = 128
"""Samples per contraction step: its body matrices and staged rows stay in cache."""

_FEATURE_MAP = wrench_map().reshape(12, 60)


class _Program:
    """The regressor of one robot for blocks of exactly m samples.

    A recorded `BodyRecursion` gives the features and twists (sample index last); then, per
    sub-block of samples, BLAS makes the body matrices Aⱼ (sample index first), their products
    with the twists fill a staging block of output rows, and one sequential copy moves it out.
    """

    def __init__(self, model: RobotModel, m: int) -> None:
        n = model.n_dof
        self.n, self.m, self.sub = n, m, min(_SUB, m)
        self.recursion = BodyRecursion(model, m)
        self.a_sub = np.zeros((self.sub, n, 10, 6))  # [k, j, parameter, r]
        self._a_rows = self.a_sub.transpose(1, 0, 2, 3).reshape(n, self.sub, 60)
        self._stages: dict[int, np.ndarray] = {}
        self._drive_blocks: dict[int, np.ndarray] = {}

    def fill(
        self, options: RegressorOptions, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, out: np.ndarray
    ) -> None:
        """Write every column of the rows of samples q, qd, qdd (m, n) into out (m, n, p)."""
        n, m = self.n, self.m
        self.recursion.run(q, qd, qdd)
        # Zᵢⱼ as [sample, j, r, i], read in place: no unit stride, so numpy's own loop runs the
        # product below instead of BLAS, which for these (10, 6)·(6, n) items is faster than
        # copying the twists out first.
        twists = self.recursion.twists.reshape(n, 6, n, m).transpose(3, 0, 1, 2)
        features = self.recursion.features.transpose(0, 2, 1)
        stage = self._stage(out.shape[2])
        first = self.recursion.first
        columns = options.drive_columns
        for start in range(0, m, self.sub):
            stop = min(start + self.sub, m)
            size = stop - start
            a, rows = self.a_sub[:size], stage[:size]
            np.matmul(features[:, start:stop], _FEATURE_MAP, out=self._a_rows[:, :size])
            # rows[k, i, 10 j + c] = Σ_r A[k, j, c, r] Z[k, j, r, i], only for the joints i that
            # can carry body j (first[j] ≤ i ≤ j); the other entries of the stage stay zero.
            inertial = rows[:, :, : 10 * n].reshape(size, n, n, 10).transpose(0, 2, 3, 1)
            for j, lo in enumerate(first):
                np.matmul(a[:, j], twists[start:stop, j, :, lo : j + 1], out=inertial[:, j, :, lo : j + 1])
            if columns:
                drives = self._drives(len(columns))[:size]
                for c, name in enumerate(columns):
                    drive_signal(name, options.coulomb_eps, qd[start:stop], qdd[start:stop], drives[:, :, c])
                np.copyto(_drive_view(rows, n, len(columns)), drives)
            # One sequential copy per sub-block: the output is written once, in order.
            np.copyto(out[start:stop], rows)

    def _drives(self, k: int) -> np.ndarray:
        """A (sub, n, k) block for the drive signals of a sub-block."""
        if k not in self._drive_blocks:
            self._drive_blocks[k] = np.empty((self.sub, self.n, k))
        return self._drive_blocks[k]

    def _stage(self, p: int) -> np.ndarray:
        """A (sub, n, p) staging block whose entries off the written ones stay zero."""
        if p not in self._stages:
            self._stages[p] = np.zeros((self.sub, self.n, p))
        return self._stages[p]


_PROGRAMS: ProgramCache[_Program] = ProgramCache(max_keys=4)  # a block and a tail size, two robots


def _drive_view(rows: np.ndarray, n: int, k: int) -> np.ndarray:
    """(m, n, k) view of rows (m, n, p) at [s, i, 10 n + k i + c]: joint i's drive columns, on row i."""
    return np.lib.stride_tricks.as_strided(
        rows[:, 0, 10 * n :],
        shape=(rows.shape[0], n, k),
        strides=(rows.strides[0], rows.strides[1] + k * rows.strides[2], rows.strides[2]),
    )


def drive_signal(name: str, eps: float | None, qd: np.ndarray, qdd: np.ndarray, out: np.ndarray) -> None:
    """The signal of drive column `name` (q̈, q̇, sgn q̇ or tanh(q̇/ε), 1) into out."""
    if name == "Ia":
        np.copyto(out, qdd)
    elif name == "Fv":
        np.copyto(out, qd)
    elif name == "Fo":
        out.fill(1.0)
    elif eps is None:
        np.sign(qd, out=out)
    else:
        np.divide(qd, eps, out=out)  # as coulomb_term: tanh(q̇ / ε)
        np.tanh(out, out=out)


def _fill(
    model: RobotModel,
    options: RegressorOptions,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    out: np.ndarray,
    engine: str = "numpy",
) -> None:
    """Write the regressor rows of samples q, qd, qdd (m, n) into out (m, n, p), block by block.

    engine : "numpy" or "compiled" (as `_engine` resolved it).
    """
    if model.closure is not None:
        _fill_closed(model, options, q, qd, qdd, out, engine)
        return
    if engine == "compiled" and out.flags.c_contiguous:
        coulomb = qd
        if "Fc" in options.drive_columns:
            coulomb = np.empty_like(qd)
            drive_signal("Fc", options.coulomb_eps, qd, qdd, coulomb)
        compiled.fill(model, options.drive_columns, q, qd, qdd, coulomb, out)
        return
    m = q.shape[0]
    key = fingerprint(model)
    for start in range(0, m, _BLOCK):
        stop = min(start + _BLOCK, m)
        size = stop - start
        with _PROGRAMS.take((key, size), functools.partial(_Program, model, size)) as program:
            program.fill(options, q[start:stop], qd[start:stop], qdd[start:stop], out[start:stop])


def _fill_closed(
    model: RobotModel,
    options: RegressorOptions,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    out: np.ndarray,
    engine: str,
) -> None:
    """`_fill` for a closed chain: Tᵀ times the tree's inertial rows at θ = T q, drives on q."""
    assert model.closure is not None  # called for closed chains only
    coupling = np.asarray(model.closure.coupling, dtype=float)
    tree = model.tree()
    n, b, m = model.n_dof, tree.n_dof, q.shape[0]
    rows = np.empty((m, b, 10 * b))
    _fill(tree, _INERTIAL_ONLY, q @ coupling.T, qd @ coupling.T, qdd @ coupling.T, rows, engine)
    np.matmul(coupling.T, rows, out=out[:, :, : 10 * b])
    columns = options.drive_columns
    k = len(columns)
    out[:, :, 10 * b :] = 0.0
    for c, name in enumerate(columns):
        signal = np.empty((m, n))
        drive_signal(name, options.coulomb_eps, qd, qdd, signal)
        for i in range(n):
            out[:, i, 10 * b + k * i + c] = signal[:, i]


_INERTIAL_ONLY = RegressorOptions(friction=(), armature=False)

ENGINES = ("auto", "numpy", "compiled")
COMPILED_MIN_SAMPLES = 200_000
"""Smallest call `engine="auto"` gives the compiled kernel. Loading numba and the cached kernel
costs 0.5–0.65 s in a fresh process, which the kernel wins back (≈ 2.7 µs a Panda state over the
numpy path) from about 230k states; the commands stream blocks of a few thousand states, and
stay on the numpy path."""


def _engine(engine: str, n_samples: int) -> str:
    """The engine a call of `n_samples` states runs on: "numpy" or "compiled"."""
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}, not {engine!r}")
    if engine == "compiled":
        if not compiled.available():
            raise ValueError(
                "the compiled regressor needs numba (pip install 'dynid[fast]') and DYNID_NO_JIT unset"
            )
        return "compiled"
    if engine == "auto" and n_samples >= COMPILED_MIN_SAMPLES and compiled.available():
        return "compiled"
    return "numpy"


def checked_states(
    model: RobotModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
) -> tuple[np.ndarray, ...]:
    """q, q̇, q̈ as (N, n) float arrays of one shape (ValueError otherwise)."""
    n = model.n_dof
    q, qd, qdd = as_batch(q, n, "q"), as_batch(qd, n, "qd"), as_batch(qdd, n, "qdd")
    if not (q.shape == qd.shape == qdd.shape):
        raise ValueError(f"q, qd, qdd shapes differ: {q.shape}, {qd.shape}, {qdd.shape}")
    return q, qd, qdd


def regressor_chunks(
    model: RobotModel,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    options: RegressorOptions,
    *,
    chunk: int = 2048,
    engine: str = "auto",
) -> Iterator[tuple[slice, np.ndarray]]:
    """Yield (sample slice, regressor rows (m·n, p)) chunk by chunk; memory is O(chunk), not O(N).

    The yielded array is reused between iterations: copy it if you keep it. `engine` as in
    `regressor`, decided once for all N states.
    """
    q, qd, qdd = checked_states(model, q, qd, qdd)
    n, n_samples = model.n_dof, q.shape[0]
    p = len(column_names(model, options))
    use = _engine(engine, n_samples)
    buffer = np.empty((min(chunk, n_samples), n, p))
    for start in range(0, n_samples, chunk):
        stop = min(start + chunk, n_samples)
        view = buffer[: stop - start]
        _fill(model, options, q[start:stop], qd[start:stop], qdd[start:stop], view, use)
        yield slice(start, stop), view.reshape((stop - start) * n, p)


def regressor(
    model: RobotModel,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    options: RegressorOptions | None = None,
    *,
    chunk: int = 2048,
    engine: str = "auto",
) -> np.ndarray:
    """The stacked regressor Ȳ, shape (N·n, p), rows sample-major.

    Parameters
    ----------
    q, qd, qdd : array-like, shape (N, n) or (n,)
    options : which drive columns (default `RegressorOptions()`: armature, viscous, Coulomb, offset)
    chunk : samples per step of the computation (its temporaries are O(min(chunk, 512)) samples)
    engine : "numpy" (the recorded recursion), "compiled" (the numba kernel, extra
        ``dynid[fast]``; ValueError without it) or "auto": compiled from `COMPILED_MIN_SAMPLES`
        states on, where it repays loading numba. The two agree to round-off.
    """
    options = options or RegressorOptions()
    q, qd, qdd = checked_states(model, q, qd, qdd)
    n, n_samples = model.n_dof, q.shape[0]
    use = _engine(engine, n_samples)
    p = len(column_names(model, options))
    out = np.empty((n_samples, n, p))  # every entry is written, block by block
    # The BLAS products here are (128·n, 12)·(12, 60): threads only add synchronization, which
    # on a busy machine costs more than the product (a descheduled worker stalls the caller).
    with single_threaded_blas():
        for start in range(0, n_samples, chunk):
            stop = min(start + chunk, n_samples)
            _fill(model, options, q[start:stop], qd[start:stop], qdd[start:stop], out[start:stop], use)
    return out.reshape(n_samples * n, p)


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
    body_index = {name: k for k, name in enumerate(model.body_names)}
    inertials = np.array(model.inertials, dtype=float)
    drives = model.drive_array()
    for name, value in zip(names, values, strict=True):
        joint, _, param = name.rpartition(".")
        known = (param in INERTIAL_NAMES and joint in body_index) or (param in DRIVE_NAMES and joint in index)
        if not known:
            raise ParameterFileError(
                f"'{name}' is not a parameter of robot '{model.name}'",
                hint=f"Names look like {model.body_names[0]}.m or {model.joint_names[0]}.Fv",
            )
        if param in INERTIAL_NAMES:
            inertials[body_index[joint], INERTIAL_NAMES.index(param)] = value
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
    except IsADirectoryError:
        raise ParameterFileError("is a folder, not a parameter file", path=path) from None
    except OSError as exc:
        raise ParameterFileError(f"cannot read it ({exc.strerror or exc})", path=path) from None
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
