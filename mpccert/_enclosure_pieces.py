r"""Proved interval minima of :math:`\rho` for piecewise polynomial references, in ball arithmetic.

The counterpart of :func:`mpccert._enclosure.enclose_interval_minima` for a
:class:`~mpccert.trajectories.PolynomialReference`: there is no symbolic thrust, but on each segment
the thrust vector :math:`\bar f = g z_G - D\bar v - \bar a` is a polynomial in :math:`\tau = t - t_i`
whose coefficients follow *exactly* (in Arb) from the stored float coefficients of the position, the
float drag and the float :math:`g` (:math:`v_j = (j+1) c_{j+1}`, :math:`a_j = (j+1)(j+2) c_{j+2}`).
So the reference that is proved about is the one the float code evaluates: the piecewise polynomial
with exactly those knots and coefficients.

Each sampling interval :math:`[jh, (j+1)h]` is split at the knots inside it and every piece is handled
with its own segment polynomial, by the same branch and bound as the symbolic path
(:func:`~mpccert._enclosure.leaf_bounds`: monotone, mean-value and second-order forms, bisection).
No leaf ever straddles a knot, where the snap (so :math:`\ddot{\bar T}`) may jump.  A piece whose end
cannot be told from a knot in ball arithmetic uses the segment's polynomial on the whole piece for the
lower bound (sound: the true minimiser lies in some segment's piece), and upper bounds only come from
points that are certainly inside both the interval and the segment.

Proved: ``lower[j] <= inf over [jh, (j+1)h] of rho <= upper[j]``, where each segment is taken on its
closed domain (at a knot both one-sided values count; they agree to the continuity tolerance of the
reference).  After the end of a held reference the thrust is exactly :math:`g` (rest); a periodic
reference repeats its segments with the period :math:`t_m` (exact in Arb).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from ._enclosure import BUDGET_PER_INTERVAL, PRECISION, _dot, _flint, _sqr, _sqrt_nonneg, down, leaf_bounds, up

FloatArray = npt.NDArray[np.float64]


def _horner(coeffs: Sequence[Any], x: Any) -> Any:
    acc = coeffs[-1]
    for c in reversed(coeffs[:-1]):
        acc = acc * x + c
    return acc


def _deriv(coeffs: Sequence[Any]) -> list[Any]:
    out = [c * j for j, c in enumerate(coeffs)][1:]
    return out if out else [coeffs[0] * 0]


class _SegmentBalls:
    r"""Ball evaluations of :math:`\bar T, \bar T', \bar T''` on one segment (the interface of ``ThrustBalls``)."""

    def __init__(self, f: list[list[Any]], start: Any, counter: list[int]) -> None:
        self.f0 = f
        self.f1 = [_deriv(c) for c in f]
        self.f2 = [_deriv(c) for c in self.f1]
        self.start = start
        self.counter = counter

    @property
    def evaluations(self) -> int:
        return self.counter[0]

    def _eval(self, polys: list[list[Any]], x: Any) -> list[Any]:
        tau = x - self.start
        return [_horner(c, tau) for c in polys]

    @staticmethod
    def _norm(f: Sequence[Any]) -> Any:
        sq = _sqr(f[0])
        for x in f[1:]:
            sq = sq + _sqr(x)
        return _sqrt_nonneg(sq)

    def value(self, x: Any) -> Any:
        self.counter[0] += 1
        return self._norm(self._eval(self.f0, x))

    def first(self, x: Any) -> tuple[Any, Any]:
        self.counter[0] += 1
        f = self._eval(self.f0, x)
        fd = self._eval(self.f1, x)
        T = self._norm(f)
        return T, _dot(f, fd) / T

    def second(self, x: Any) -> tuple[Any, Any, Any]:
        self.counter[0] += 1
        f, fd, fdd = self._eval(self.f0, x), self._eval(self.f1, x), self._eval(self.f2, x)
        T = self._norm(f)
        dT = _dot(f, fd) / T
        d2T = (_dot(fd, fd) + _dot(f, fdd) - _sqr(dT)) / T
        return T, dT, d2T


def enclose_piecewise_minima(
    reference: Any,
    *,
    T_max: float,
    delta: float,
    h: float,
    n: int,
    starts: Sequence[FloatArray],
    rtol: float,
    budget: int = BUDGET_PER_INTERVAL,
) -> tuple[FloatArray, FloatArray, npt.NDArray[np.bool_], int, float]:
    r"""Lower and upper bounds of :math:`\min_{[jh, (j+1)h]}\rho` for ``j < n``, a piecewise polynomial reference.

    Same parameters and returns as :func:`mpccert._enclosure.enclose_interval_minima`; ``budget`` is
    per interval (shared by its pieces).
    """
    flint = _flint()
    arb = flint.arb
    t_start = time.perf_counter()
    lower = np.empty(n)
    upper = np.empty(n)
    converged = np.zeros(n, dtype=bool)
    counter = [0]
    knots_f = np.asarray(reference.knots, dtype=np.float64)
    m = knots_f.size - 1
    end_f = float(knots_f[-1])
    P = np.asarray(reference.coefficients(0), dtype=np.float64)        # (m, 3, d+1), exact data
    drag = [float(d) for d in reference.drag]
    g = float(reference.g)
    periodic = bool(reference.periodic)
    with flint.ctx.workprec(PRECISION):
        Tm, dl = arb(T_max), arb(delta)
        H = arb(h)
        G = arb(g)
        D = [arb(d) for d in drag]
        knots = [arb(float(k)) for k in knots_f]
        END = knots[-1]
        cache: dict[int, _SegmentBalls] = {}

        def segment(s: int, lap: int) -> _SegmentBalls:
            """Segment ``s`` (``s == m``: the hold at rest) of lap ``lap``."""
            key = s + (m + 1) * lap
            if key not in cache:
                if s == m:        # holding the final point at rest: f = g z_G exactly
                    f = [[arb(0)], [arb(0)], [G]]
                    start = END
                else:
                    f = []
                    for i in range(3):
                        c = [arb(float(x)) for x in P[s, i]]
                        v = _deriv(c)
                        a = _deriv(v)
                        L = max(len(v), len(a))
                        v = v + [arb(0)] * (L - len(v))
                        a = a + [arb(0)] * (L - len(a))
                        fi = [-D[i] * v[j] - a[j] for j in range(L)]
                        if i == 2:
                            fi[0] = fi[0] + G
                        f.append(fi)
                    start = knots[s] + END * lap
                cache[key] = _SegmentBalls(f, start, counter)
            return cache[key]

        def rho_up(T: Any) -> float:
            return min(up(T - dl), up(Tm - T))

        def rho_low(T_lo: float, T_hi: float) -> float:
            return min(down(arb(T_lo) - dl), down(Tm - arb(T_hi)))

        for j in range(n):
            used0 = counter[0]
            A, B = H * j, H * (j + 1)
            a_f, b_f = j * h, (j + 1) * h
            # the segments (lap, s) whose closed domain can meet [A, B]
            pieces = []
            cand = []
            laps = range(max(0, int(math.floor(a_f / end_f)) - 1), int(math.floor(b_f / end_f)) + 2) if periodic else (0,)
            for lap in laps:
                la, lb = a_f - lap * end_f, b_f - lap * end_f
                if periodic and (lb < -1e-9 * end_f or la > end_f * (1 + 1e-9)):
                    continue
                i0 = max(0, int(np.searchsorted(knots_f, la, side="right")) - 2)
                i1 = min(m - 1, int(np.searchsorted(knots_f, lb, side="left")) + 1)
                cand += [(lap, s) for s in range(i0, i1 + 1)]
            if not periodic and b_f >= end_f * (1 - 1e-9):
                cand.append((0, m))
            for lap, s in cand:
                if s == m:
                    lo_k, hi_k = END, None
                else:
                    lo_k = knots[s] + END * lap
                    hi_k = knots[s + 1] + END * lap
                lo_f = float(lo_k.mid())
                hi_f = math.inf if hi_k is None else float(hi_k.mid())
                if hi_f < a_f - 1e-9 * max(1.0, a_f) or lo_f > b_f + 1e-9 * max(1.0, b_f):
                    continue                                      # far away in floats
                if hi_k is not None and hi_k < A or lo_k > B:     # certainly disjoint
                    continue
                p_lo = lo_k if lo_k > A else A
                p_hi = hi_k if (hi_k is not None and hi_k < B) else B
                pieces.append((segment(s, lap), p_lo, p_hi, lo_k, hi_k))
            L_all = math.inf
            U = math.inf

            def certainly_inside(x: Any, lo_k: Any, hi_k: Any) -> bool:
                return bool(A < x < B) and bool(lo_k < x) and (hi_k is None or bool(x < hi_k))

            for balls, p_lo, p_hi, lo_k, hi_k in pieces:
                Ta, Tb = balls.value(p_lo), balls.value(p_hi)
                # interval ends that certainly lie in this segment's domain are true values
                for x, Tx in ((p_lo, Ta), (p_hi, Tb)):
                    if bool(lo_k <= x) and (hi_k is None or bool(x <= hi_k)) and bool(A <= x) and bool(x <= B):
                        U = min(U, rho_up(Tx))
                leaves = [(p_lo, p_hi, Ta, Tb)]
                settled = math.inf
                rounds = 0
                while leaves:
                    if rounds == 1:
                        for st in starts:
                            p = float(st[j])
                            if math.isfinite(p) and certainly_inside(arb(p), lo_k, hi_k) and bool(p_lo < p < p_hi):
                                U = min(U, rho_up(balls.value(arb(p))))
                    rounds += 1
                    evaluated = []
                    for a, b, Ta_, Tb_ in leaves:
                        T_lo, T_hi, c, Tc, _ = leaf_bounds(balls, a, b, Ta_, Tb_)
                        inside = bool(a < c < b)
                        if inside and certainly_inside(c, lo_k, hi_k):
                            U = min(U, rho_up(Tc))
                        evaluated.append((rho_low(T_lo, T_hi), a, b, Ta_, Tb_, c, Tc, inside))
                    tol = rtol * max(1.0, abs(U))
                    leaves = []
                    for Lb, a, b, Ta_, Tb_, c, Tc, inside in evaluated:
                        if Lb >= U - tol or not inside or counter[0] - used0 + 2 * (len(leaves) + 2) > budget:
                            settled = min(settled, Lb)
                        else:
                            leaves += [(a, c, Ta_, Tc), (c, b, Tc, Tb_)]
                L_all = min(L_all, settled)
            lower[j] = L_all
            upper[j] = U
            converged[j] = U - L_all <= rtol * max(1.0, abs(U))
    return lower, upper, converged, counter[0], time.perf_counter() - t_start
