"""Value semantics for frozen dataclasses that hold numpy arrays.

A dataclass's generated ``__eq__`` compares field tuples, and ``ndarray == ndarray`` is an array,
so comparing two models raises ("truth value of an array is ambiguous"), and its ``__hash__``
fails on the unhashable arrays. `ArrayValue` gives such records the semantics of values instead:

- ``a == b`` when both are of the same class and every compared field is equal, arrays by
  dtype, shape and elements (NaN equal to NaN, −0.0 equal to 0.0), other values by type and
  ``==`` (so 1 ≠ 1.0 here), recursively through tuples, lists, dicts and nested records;
- ``hash(a)`` is a SHA-256 digest of the same canonical content (so ``a == b`` implies
  ``hash(a) == hash(b)``), stable across processes. Hashing reads every array: O(size).

The arrays must not be changed after construction (the records are frozen; their arrays are
treated as immutable), or the hash of a record kept in a set or dict goes stale.

Use with ``@dataclass(frozen=True, eq=False)``: ``eq=False`` keeps the dataclass from writing
its own ``__eq__``/``__hash__`` over the inherited ones.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib

import numpy as np


def _scalar(value: object) -> object:
    """numpy scalars as the Python scalars they stand for (np.int64(3) is the value 3)."""
    return value.item() if isinstance(value, np.generic) else value


def values_equal(a: object, b: object) -> bool:
    """Equality by value of fields, arrays, containers (see the module docstring)."""
    if a is b:
        return True
    a, b = _scalar(a), _scalar(b)
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        if not (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)):
            return False
        if a.dtype != b.dtype or a.shape != b.shape:
            return False
        return bool(np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"))
    if isinstance(a, tuple | list):
        return (
            type(a) is type(b)
            and len(a) == len(b)
            and all(values_equal(x, y) for x, y in zip(a, b, strict=True))
        )
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(values_equal(a[k], b[k]) for k in a)
    if type(a) is not type(b):
        return False  # 1 and 1.0, True and 1: equal to Python, different values of a record
    if isinstance(a, float) and a != a and b != b:
        return True  # NaN fields compare equal, as NaN array elements do
    return bool(a == b)


def value_digest(value: object) -> bytes:
    """SHA-256 of the canonical content of `value` (equal values give equal digests)."""
    digest = hashlib.sha256()
    _feed(digest, value)
    return digest.digest()


def _feed(digest: hashlib._Hash, value: object) -> None:
    value = _scalar(value)
    if isinstance(value, np.ndarray):
        arr = np.ascontiguousarray(value)
        if arr.dtype.kind in "fc":
            # One bit pattern per value: −0.0 → 0.0 and every NaN → the same NaN.
            arr = np.where(np.isnan(arr), np.nan, arr + 0.0)
        digest.update(b"A" + arr.dtype.str.encode() + repr(arr.shape).encode())
        digest.update(arr.tobytes())
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        digest.update(b"D" + type(value).__qualname__.encode())
        for f in dataclasses.fields(value):
            if f.compare:
                digest.update(f.name.encode() + b"=")
                _feed(digest, getattr(value, f.name))
    elif isinstance(value, tuple | list):
        digest.update(b"T" if isinstance(value, tuple) else b"L")
        digest.update(str(len(value)).encode())
        for item in value:
            _feed(digest, item)
    elif isinstance(value, dict):
        digest.update(b"M" + str(len(value)).encode())
        for key in sorted(value, key=repr):
            _feed(digest, key)
            _feed(digest, value[key])
    elif isinstance(value, float):
        digest.update(b"F" + (b"nan" if value != value else repr(value + 0.0).encode()))
    elif isinstance(value, enum.Enum):
        digest.update(b"E" + type(value).__qualname__.encode())
        _feed(digest, value.value)
    elif isinstance(value, bool | int | str | bytes | type(None)):
        digest.update(b"S" + type(value).__name__.encode() + repr(value).encode())
    else:
        # Any other field type must be hashable on its own.
        digest.update(b"H" + repr(hash(value)).encode())


class ArrayValue:
    """Mixin: ``==`` and ``hash`` by value for a frozen dataclass holding arrays."""

    __slots__ = ()

    def __eq__(self, other: object) -> bool:
        if other.__class__ is not self.__class__:
            return NotImplemented
        return all(
            values_equal(getattr(self, f.name), getattr(other, f.name))
            for f in dataclasses.fields(self)  # type: ignore[arg-type]  # the mixin's users are dataclasses
            if f.compare
        )

    def __ne__(self, other: object) -> bool:
        result = self.__eq__(other)
        return result if result is NotImplemented else not result

    def __hash__(self) -> int:
        return int.from_bytes(value_digest(self)[:8], "little", signed=True)
