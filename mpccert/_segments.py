"""The input checks of piecewise polynomials: durations, coefficient lists, smoothness at the knots (private).

What :class:`~mpccert.trajectories.PolynomialReference` and :func:`~mpccert.waypoints.minimum_snap`
accept, checked with messages that name the entry: the segment durations (:func:`_as_durations`),
the per-segment coefficient lists, zero padded (:func:`_as_segments`), and the continuity of the
derivatives at every knot and across the wrap of a closed course (:func:`_check_continuity`, C³
for the position, C¹ for the yaw).  The caps :data:`MAX_SEGMENTS`, :data:`MAX_DEGREE` and the
tolerance :data:`CONTINUITY_RTOL` live here and are public as ``mpccert.trajectories.MAX_SEGMENTS``,
``mpccert.trajectories.MAX_DEGREE`` and ``mpccert.trajectories.CONTINUITY_RTOL``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from ._polynomials import _horner, _poly_derivative
from .errors import InvalidParameterError

FloatArray = npt.NDArray[np.float64]

MAX_SEGMENTS = 200_000
"""Cap on the number of polynomial segments (a spline through a log has one per sample)."""
MAX_DEGREE = 20
"""Cap on the polynomial degree of a segment (planners write 7 to 10)."""
CONTINUITY_RTOL = 1e-6
"""Relative tolerance of the continuity checks at the knots: the two sides of derivative ``k`` at a
knot may differ by ``CONTINUITY_RTOL * max(1, |left|, |right|)`` (coefficients printed with 7
significant digits pass)."""

_POSITION_NAMES = ("position", "velocity", "acceleration", "jerk", "snap")
_YAW_NAMES = ("yaw", "yaw rate", "yaw acceleration")
_AXES = ("x", "y", "z")


def _preview(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _as_durations(durations: Any) -> FloatArray:
    try:
        T = np.array(durations, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"durations must be a list of numbers [s]; got {_preview(durations)}.") from None
    if T.ndim != 1 or T.size == 0:
        raise InvalidParameterError(f"durations must be a non-empty list of numbers [s]; got {_preview(durations)}.")
    if T.size > MAX_SEGMENTS:
        raise InvalidParameterError(f"{T.size} segments is above the cap of {MAX_SEGMENTS}.")
    bad = ~(np.isfinite(T) & (T > 0))
    if np.any(bad):
        i = int(np.argmax(bad))
        raise InvalidParameterError(
            f"durations[{i}] = {float(T[i])!r}: every segment duration must be finite and > 0 [s]. "
            f"Give segment {i} a positive duration (or remove it)."
        )
    return T


def _as_segments(name: str, value: Any, m: int, axes: int) -> FloatArray:
    """``(m, axes, d+1)`` zero-padded coefficients from nested lists, with messages naming the entry."""
    if isinstance(value, np.ndarray) and value.dtype.kind == "f" and value.ndim == (3 if axes == 3 else 2):
        arr = value if axes == 3 else value[:, None, :]
        if arr.shape[0] == m and arr.shape[1] == axes and 1 <= arr.shape[2] <= MAX_DEGREE + 1:
            if not np.all(np.isfinite(arr)):
                i = int(np.argwhere(~np.isfinite(arr))[0][0])
                raise InvalidParameterError(f"{name}[{i}] must be finite; got {_preview(arr[i].tolist())}.")
            return np.array(arr, dtype=np.float64)
    if not isinstance(value, (list, tuple, np.ndarray)) or len(value) != m:
        got = len(value) if isinstance(value, (list, tuple, np.ndarray)) else type(value).__name__
        raise InvalidParameterError(
            f"{name} must have one entry per segment ({m}, as many as durations); got {got}."
        )
    segs: list[list[FloatArray]] = []
    for i, seg in enumerate(value):
        lists = [seg] if axes == 1 else seg
        if axes == 1 and isinstance(seg, (list, tuple, np.ndarray)) and len(seg) and isinstance(seg[0], (list, tuple, np.ndarray)):
            raise InvalidParameterError(f"{name}[{i}] must be one coefficient list (ascending powers); got {_preview(seg)}.")
        if not isinstance(lists, (list, tuple, np.ndarray)) or len(lists) != axes:
            raise InvalidParameterError(
                f"{name}[{i}] must be {axes} coefficient list{'s (x, y, z)' if axes == 3 else ''} in ascending "
                f"powers of tau = t - t_start; got {_preview(seg)}."
            )
        row: list[FloatArray] = []
        for a, coeffs in enumerate(lists):
            where = f"{name}[{i}]" + (f"[{a}] ({_AXES[a]})" if axes == 3 else "")
            try:
                arr = np.array(coeffs, dtype=np.float64)
            except (TypeError, ValueError):
                raise InvalidParameterError(f"{where} must be a list of numbers; got {_preview(coeffs)}.") from None
            if arr.ndim != 1 or arr.size == 0:
                raise InvalidParameterError(
                    f"{where} must be a non-empty list of numbers (ascending powers); got {_preview(coeffs)}."
                )
            if arr.size - 1 > MAX_DEGREE:
                raise InvalidParameterError(f"{where} has degree {arr.size - 1}, above the cap of {MAX_DEGREE}.")
            if not np.all(np.isfinite(arr)):
                raise InvalidParameterError(f"{where} must be finite; got {_preview(coeffs)}.")
            row.append(arr)
        segs.append(row)
    d = max(arr.size for row in segs for arr in row)
    out = np.zeros((m, axes, d))
    for i, row in enumerate(segs):
        for a, arr in enumerate(row):
            out[i, a, : arr.size] = arr
    return out


def _check_continuity(
    quantity: str, key: str, C: FloatArray, T: FloatArray, orders: int, periodic: bool, *, axes: Sequence[str]
) -> None:
    """Raise unless derivatives ``0 .. orders`` are continuous at every interior knot (and the wrap)."""
    m = C.shape[0]
    pairs = [(i, i + 1) for i in range(m - 1)] + ([(m - 1, 0)] if periodic else [])
    breaks = np.concatenate([[0.0], np.cumsum(T)])
    names = _POSITION_NAMES if quantity == "position" else _YAW_NAMES + ("yaw jerk",)
    if not pairs:
        return
    left_i = np.array([p[0] for p in pairs])
    right_i = np.array([p[1] for p in pairs])
    for k in range(orders + 1):
        Dk = _poly_derivative(C, k)
        lv = _horner(Dk[left_i], T[left_i][:, None])          # (pairs, axes)
        rv = Dk[right_i][:, :, 0]
        tol = CONTINUITY_RTOL * np.maximum(1.0, np.maximum(np.abs(lv), np.abs(rv)))
        bad = np.abs(lv - rv) > tol
        if np.any(bad):
            p, a = (int(x) for x in np.argwhere(bad)[0])
            left, right = pairs[p]
            axis = f" {axes[a]}" if axes[a] else ""
            knot = right if right else m
            need = "C3 (position, velocity, acceleration and jerk continuous)" if quantity == "position" \
                else "C1 (yaw and yaw rate continuous)"
            raise InvalidParameterError(
                f"{key}: the {quantity} is not {need} at knot {knot} (t = {breaks[knot]:g} s, between "
                f"segment {left} and segment {right}): the{axis} {names[k]} is {lv[p, a]:.9g} at the end of "
                f"segment {left} and {rv[p, a]:.9g} at the start of segment {right}. Make the "
                f"{names[k]} (derivative order {k}) of the{axis} axis match there."
            )

