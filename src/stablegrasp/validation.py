"""Plain data (parsed YAML or JSON) into typed frozen dataclasses, strictly, with one clear error.

Settings files (:mod:`stablegrasp.config`, the real cell's ``cell.yaml``) and a recording's index
(:mod:`stablegrasp.recording`) are all read through :func:`from_plain`. It checks types only:
ranges and relations between fields are the reading module's own ``validate``.

What a field's type hint accepts:

- ``float``: an int or a float, finite (NaN and inf are refused); ``int``: an int; ``str``, ``bool``:
  themselves (a bool is never taken for a number);
- ``X | None``: None or what X accepts;
- ``tuple[X, ...]``: a list of any length; ``tuple[X, Y]``: a list of exactly that many items;
- ``dict[str, Any]``: any mapping, kept as it is;
- a dataclass: a mapping with no unknown keys, each field checked; a field without a default must be
  given.

:func:`rigid_transform` checks a 4x4 pose read from a file (a recording's, a taught cell's) beyond
its type: a rotation, a translation, last row 0 0 0 1.

A refusal is a :class:`~stablegrasp.errors.UserError` naming the key from ``where`` down:
``suspension.yaml: heightmap: size_m must be a finite number, not nan``.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any, TypeVar

import numpy as np

from stablegrasp.errors import UserError

T = TypeVar("T")


def from_plain(cls: type[T], raw: Any, where: str) -> T:
    """``cls`` (a dataclass) built from the mapping ``raw``; UserError on the first key that does not fit."""
    if not isinstance(raw, dict):
        raise UserError(f"{where}: expected a mapping, not {_kind(raw)}")
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(raw) - set(fields), key=str)
    if unknown:
        raise UserError(f"{where}: unknown setting {unknown[0]!r} (known: {', '.join(fields)})")
    missing = [name for name, f in fields.items() if name not in raw and _required(f)]
    if missing:
        raise UserError(f"{where}: missing setting {missing[0]!r}")
    hints = typing.get_type_hints(cls)
    return cls(**{name: _value(hints[name], value, f"{where}: {name}") for name, value in raw.items()})


RIGID_TOLERANCE = 1e-3  # a pose's rotation may be this far from orthonormal (rounding of a calibration)


def rigid_transform(rows: Any, where: str) -> np.ndarray:
    """A 4x4 rigid transform (a rotation, a translation, last row 0 0 0 1) from ``rows`` (4 rows of 4
    finite numbers, as :func:`from_plain` checks them), or a UserError naming ``where``."""
    pose = np.array(rows, dtype=float)
    rotation = pose[:3, :3]
    if (not np.allclose(pose[3], [0, 0, 0, 1]) or not np.allclose(rotation.T @ rotation, np.eye(3), atol=RIGID_TOLERANCE)
            or np.linalg.det(rotation) < 0):
        raise UserError(f"{where} must be a rigid transform (a rotation, a translation, last row 0 0 0 1)")
    return pose


def _required(f: dataclasses.Field) -> bool:
    return f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING


def _value(kind: Any, value: Any, key: str) -> Any:
    if isinstance(kind, types.UnionType):  # X | None
        if value is None:
            return None
        kind = next(k for k in typing.get_args(kind) if k is not type(None))
    if isinstance(kind, type) and dataclasses.is_dataclass(kind):
        return from_plain(kind, value, key)
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if origin is tuple:
        return _tuple(args, value, key)
    if origin is dict:
        if not isinstance(value, dict):
            raise UserError(f"{key} must be a mapping, not {_kind(value)}")
        return value
    if kind is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        if not math.isfinite(value):
            raise UserError(f"{key} must be a finite number, not {value!r}")
        return float(value)
    if kind in (int, str, bool) and isinstance(value, kind) and not (kind is int and isinstance(value, bool)):
        return value
    raise UserError(f"{key} must be {getattr(kind, '__name__', kind)}, not {value!r:.40}")


def _tuple(args: tuple[Any, ...], value: Any, key: str) -> tuple[Any, ...]:
    variable = len(args) == 2 and args[1] is Ellipsis
    if not isinstance(value, list) or (not variable and len(value) != len(args)):
        size = "" if variable else f" of {len(args)}"
        raise UserError(f"{key} must be a list{size}, not {value!r:.40}")
    items = (args[0],) * len(value) if variable else args
    return tuple(_value(item, v, f"{key}[{i}]") for i, (item, v) in enumerate(zip(items, value)))


def _kind(value: Any) -> str:
    return "nothing" if value is None else type(value).__name__
