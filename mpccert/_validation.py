"""Boundary validation helpers.

Each helper names the argument, what was expected, what was found and how to
fix it.  They are called once, where user input enters the library; internal
code trusts its own arrays.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from .errors import DimensionError, InvalidParameterError, NonFiniteError

FloatArray = npt.NDArray[np.float64]


def as_float_array(name: str, value: Any, shape: tuple[int | None, ...] | None = None) -> FloatArray:
    """Convert ``value`` to a finite float64 array, optionally of a given shape.

    ``None`` in ``shape`` means "any length along this axis".
    """
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(
            f"{name} must be an array of real numbers; got {value!r} ({exc})."
        ) from exc
    if shape is not None:
        ok = arr.ndim == len(shape) and all(
            want is None or want == got for want, got in zip(shape, arr.shape)
        )
        if not ok:
            expected = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
            raise DimensionError(
                f"{name}: expected shape {expected} but found {arr.shape}."
            )
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        where = tuple(int(i) for i in bad)
        raise NonFiniteError(
            f"{name} must be finite; entry {where if arr.ndim else ''} is "
            f"{arr[tuple(bad)] if arr.ndim else arr}. Replace NaN/inf by a real value."
        )
    return arr


def as_scalar(
    name: str,
    value: Any,
    *,
    positive: bool = False,
    nonnegative: bool = False,
    fix: str = "",
) -> float:
    """Convert ``value`` to a finite float, with an optional sign requirement."""
    if isinstance(value, bool):
        raise InvalidParameterError(f"{name} must be a real number; got the boolean {value!r}.")
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"{name} must be a real number; got {value!r}.") from exc
    if not math.isfinite(x):
        raise NonFiniteError(f"{name} must be finite; got {x}. {fix}".rstrip())
    if positive and not x > 0:
        raise InvalidParameterError(f"{name} must be > 0; got {x}. {fix}".rstrip())
    if nonnegative and not x >= 0:
        raise InvalidParameterError(f"{name} must be >= 0; got {x}. {fix}".rstrip())
    return x


def as_square_psd(name: str, value: Any, n: int, *, definite: bool = True) -> FloatArray:
    """A symmetric (positive definite) ``(n, n)`` matrix; a length-``n`` vector is read as its diagonal."""
    arr = as_float_array(name, value)
    if arr.ndim == 1:
        if arr.shape != (n,):
            raise DimensionError(
                f"{name}: expected a diagonal of length {n} or a ({n}, {n}) matrix "
                f"but found shape {arr.shape}."
            )
        arr = np.diag(arr)
    if arr.shape != (n, n):
        raise DimensionError(f"{name}: expected shape ({n}, {n}) but found {arr.shape}.")
    asym = float(np.max(np.abs(arr - arr.T)))
    scale = max(1.0, float(np.max(np.abs(arr))))
    if asym > 1e-12 * scale:
        raise InvalidParameterError(
            f"{name} must be symmetric; max |{name} - {name}^T| = {asym:.3g}. "
            f"Use ({name} + {name}.T)/2 if that is what you mean."
        )
    arr = 0.5 * (arr + arr.T)
    if definite:
        lam_min = float(np.linalg.eigvalsh(arr)[0])
        if not lam_min > 0:
            raise InvalidParameterError(
                f"{name} must be positive definite; its smallest eigenvalue is {lam_min:.6g}."
            )
    return arr


def as_positive_int(name: str, value: Any) -> int:
    """A strictly positive integer (booleans and floats with a fractional part rejected)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise InvalidParameterError(f"{name} must be a positive integer; got {value!r}.")
    if value < 1:
        raise InvalidParameterError(f"{name} must be a positive integer; got {value}.")
    return int(value)

def as_drag(value: Any) -> FloatArray:
    """The drag diagonal ``(d_x, d_y, d_z) > 0`` [1/s] from a length-3 vector or a 3x3 diagonal matrix; read-only."""
    if isinstance(value, str):
        raise InvalidParameterError(f"drag must be 3 real numbers; got the string {value!r}.")
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(
            f"drag must be a length-3 vector or a (3, 3) diagonal matrix of real numbers; got {value!r} ({exc})."
        ) from exc
    if arr.shape not in ((3,), (3, 3)):
        raise DimensionError(f"drag: expected shape (3,) or (3, 3) but found {arr.shape}.")
    if not np.all(np.isfinite(arr)):
        where = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        label = f"drag[{where[0]}]" if arr.ndim == 1 else f"drag[{where[0]}, {where[1]}]"
        raise NonFiniteError(f"drag must be finite; {label} = {arr[where]}. Replace NaN/inf by a real value.")
    if arr.ndim == 2:
        off = np.argwhere(arr - np.diag(np.diag(arr)) != 0.0)
        if off.size:
            i, j = (int(v) for v in off[0])
            raise InvalidParameterError(
                f"drag must be diagonal (D = diag(d_x, d_y, d_z)); drag[{i}, {j}] = {arr[i, j]!r}. "
                "Pass the diagonal only."
            )
        arr = np.diag(arr).copy()
    fix = "Drag coefficients are mass-normalised rates in 1/s (the paper assumes d_x, d_y, d_z > 0)."
    out = np.array([as_scalar(f"drag[{i}]", arr[i], positive=True, fix=fix) for i in range(3)])
    out.setflags(write=False)
    return out
