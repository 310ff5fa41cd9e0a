r"""The search for the extrema of the reference thrust on every sampling interval (private).

Behind :class:`mpccert.margin.ThrustMargin`: the smallest and the largest
:math:`\bar T` on each interval :math:`[jh, (j+1)h]` give
:math:`\rho(j) = \min(\min\bar T - \delta,\ T_{\max} - \max\bar T)`.  Here
live the sampler of :math:`\bar T` and :math:`\dot{\bar T}`
(:func:`_thrust_and_rate_function`), the brackets of interior extrema
between samples (:func:`_candidate_brackets`), the vectorised golden-section
search that refines them (:func:`_golden_section`) and the exact extrema of
a piecewise polynomial reference (:func:`_exact_thrust_extrema`).  The loop
over chunks of intervals is :meth:`ThrustMargin._thrust_extrema`.
:mod:`mpccert.margin` re-exports every name of this module.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def _exact_thrust_extrema(extrema: Any, n: int, h: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``reference.thrust_extrema`` on the intervals ``[j h, (j+1) h]``, ``j < n`` (fresh writable arrays)."""
    j = np.arange(n, dtype=np.float64)
    lo_T, lo_t, hi_T, hi_t = extrema(j * h, (j + 1.0) * h)
    return tuple(np.array(x, dtype=np.float64) for x in (lo_T, lo_t, hi_T, hi_t))  # type: ignore[return-value]


#: Samples evaluated at once by :class:`ThrustMargin` (bounds the memory of long runs).
_CHUNK_POINTS = 1 << 17
#: The golden ratio's reciprocal, the step of the golden-section search.
_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0


def _thrust_and_rate_function(reference: Any) -> Any:
    r"""``sample(t) -> (T_bar(t), dT_bar/dt or None)`` for the dense samples of :class:`ThrustMargin`.

    :math:`\dot{\bar T} = \bar f\cdot\dot{\bar f}/\bar T` with :math:`\bar f = g z_G - D\bar v - \bar a`
    and :math:`\dot{\bar f} = -D\bar a - \dddot{\bar p}`.  A
    :class:`~mpccert.reference.FlatReference` gives :math:`\bar v, \bar a, \dddot{\bar p}` once each
    (the thrust is then computed exactly as :meth:`~mpccert.reference.FlatReference.thrust` does); another
    reference with ``thrust_vector`` and ``thrust_vector_rate`` uses those; a reference that gives only
    ``thrust(t)`` gets no derivative: its brackets are then chosen from the sample values alone.
    """
    from .reference import FlatReference

    if isinstance(reference, FlatReference):
        drag, g = reference.drag, reference.g

        def flat(t: FloatArray) -> tuple[FloatArray, FloatArray | None]:
            v, a, jerk = (reference.derivative(k, t) for k in (1, 2, 3))
            f = -drag * v - a
            f[:, 2] += g
            T = np.linalg.norm(f, axis=1)
            with np.errstate(divide="ignore", invalid="ignore"):
                return T, np.einsum("ij,ij->i", f, -drag * a - jerk) / T

        return flat
    thrust = reference.thrust
    vec = getattr(reference, "thrust_vector", None)
    vec_rate = getattr(reference, "thrust_vector_rate", None)

    def generic(t: FloatArray) -> tuple[FloatArray, FloatArray | None]:
        T = np.asarray(thrust(t), dtype=np.float64).reshape(t.shape)
        if not (callable(vec) and callable(vec_rate)):
            return T, None
        f = np.asarray(vec(t), dtype=np.float64)
        fd = np.asarray(vec_rate(t), dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            return T, np.einsum("ij,ij->i", f, fd) / T

    return generic


def _candidate_brackets(
    grid: FloatArray, F: FloatArray, dF: FloatArray | None
) -> tuple[npt.NDArray[np.intp], FloatArray, FloatArray]:
    r"""Brackets ``(row, a, b)`` that hold a local minimum of ``F`` strictly between samples.

    With the derivative, a sub-interval :math:`[a, b]` between neighbouring samples is a bracket when
    the samples prove an interior minimum: :math:`F'(a) < 0` and (:math:`F'(b) > 0` or
    :math:`F(b) \ge F(a)`), or :math:`F'(b) > 0` and :math:`F(a) \ge F(b)`.  Without it, every sample
    that is a local minimum of the samples (endpoints included) and strictly below at least one
    neighbour brackets the two sub-intervals around it.  A flat stretch (equal samples, zero
    derivative) brackets nothing: its samples are its minimum.  This is the fix for the hover cliff:
    a constant :math:`\rho` used to count every sample as a local minimum.
    """
    m, S = F.shape
    if dF is not None:
        Fa, Fb, da, db = F[:, :-1], F[:, 1:], dF[:, :-1], dF[:, 1:]
        cand = ((da < 0) & ((db > 0) | (Fb >= Fa))) | ((db > 0) & (Fa >= Fb))
        rows, cols = np.nonzero(cand)
        return rows, grid[rows, cols], grid[rows, cols + 1]
    left = np.full((m, S), np.inf)
    right = np.full((m, S), np.inf)
    left[:, 1:], right[:, :-1] = F[:, :-1], F[:, 1:]
    has_left = np.zeros((m, S), dtype=bool)
    has_left[:, 1:] = True
    has_right = np.zeros((m, S), dtype=bool)
    has_right[:, :-1] = True
    local = (F <= left) & (F <= right) & ((has_left & (F < left)) | (has_right & (F < right)))
    rows, cols = np.nonzero(local)
    lo = np.maximum(cols - 1, 0)
    hi = np.minimum(cols + 1, S - 1)
    return rows, grid[rows, lo], grid[rows, hi]


def _golden_section(func: Any, a: FloatArray, b: FloatArray, xatol: float) -> tuple[FloatArray, FloatArray]:
    """Vectorised golden-section search for a local minimum of ``func`` on every ``[a_i, b_i]``.

    ``func`` maps an ``(m,)`` array of times to ``(m,)`` values; one call per iteration evaluates all
    brackets at once.  Stops when every bracket is narrower than ``xatol``; returns the best point
    found in each bracket and its value (interior points only: the caller holds the endpoint values).
    """
    if a.size == 0:
        return a.copy(), a.copy()
    a, b = a.astype(np.float64, copy=True), b.astype(np.float64, copy=True)
    c = b - _INV_PHI * (b - a)
    d = a + _INV_PHI * (b - a)
    fc, fd = func(c), func(d)
    width = float(np.max(b - a))
    iterations = max(0, math.ceil(math.log(max(width, xatol) / xatol) / math.log(1.0 / _INV_PHI)))
    for _ in range(iterations):
        left = fc < fd                          # the minimum is in [a, d]: drop (d, b]
        b = np.where(left, d, b)
        a = np.where(left, a, c)
        x = np.where(left, b - _INV_PHI * (b - a), a + _INV_PHI * (b - a))
        fx = func(x)
        d, fd, c, fc = (
            np.where(left, c, x), np.where(left, fc, fx),
            np.where(left, x, d), np.where(left, fx, fd),
        )
    use_c = fc <= fd
    return np.where(use_c, c, d), np.where(use_c, fc, fd)
