r"""Ball-arithmetic primitives of the rigorous certificate (python-flint's Arb): precision, rounding, matrices, eigenvalue bounds.

The working precision (:data:`DEFAULT_PRECISION`, the ``_precision``
context), floats rounded outward from balls (``_lo``, ``_hi``, ``_iv``),
float <-> ball matrices (``_am``, ``_mid``), norms, and the two eigenvalue
bounds every proof of :mod:`mpccert.rigorous` rests on: ``_is_pd`` (a ball
Cholesky factorisation proves positive definiteness) and ``_lmin``/``_lmax``
(rigorous enclosures of an extreme eigenvalue); ``_trace_lower_radius``
bounds a spectral radius from below.  Nothing here knows the paper.
Re-exported by :mod:`mpccert.rigorous`, where these names lived.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from fractions import Fraction
from typing import Any, Iterator

import numpy as np
import numpy.typing as npt

__all__ = ["DEFAULT_PRECISION"]

FloatArray = npt.NDArray[np.float64]

DEFAULT_PRECISION = 128
"""Working precision [bits] of the ball arithmetic (Arb's ``ctx.prec``).

128 bits make the enclosures of the paper's quantities about 1e-30 wide, so
that a check is undecided only when its margin is that close to zero (or
when the enclosure of :math:`\\rho(j)` is wide).  At 53 bits the enclosures
are as wide as the round-off of a careful float computation.
"""


def _flint() -> Any:
    try:
        import flint
    except ImportError as exc:  # pragma: no cover - python-flint is a dependency
        raise ImportError(
            "the rigorous certificate needs python-flint (pip install python-flint)."
        ) from exc
    return flint


@contextmanager
def _precision(bits: int) -> Iterator[None]:
    flint = _flint()
    old = flint.ctx.prec
    flint.ctx.prec = int(bits)
    try:
        yield
    finally:
        flint.ctx.prec = old




def _lo(x: Any) -> float:
    """The largest float certainly <= every point of the ball ``x`` (-inf if unbounded)."""
    arb = _flint().arb
    if not x.is_finite():
        return -math.inf
    f = float(x.lower())
    while not arb(f) <= x:
        f = math.nextafter(f, -math.inf)
    return f


def _hi(x: Any) -> float:
    """The smallest float certainly >= every point of the ball ``x`` (+inf if unbounded)."""
    arb = _flint().arb
    if not x.is_finite():
        return math.inf
    f = float(x.upper())
    while not arb(f) >= x:
        f = math.nextafter(f, math.inf)
    return f


def _iv(lo: float, hi: float) -> Any:
    """A ball containing the interval [lo, hi] (an unbounded one if either end is not finite)."""
    arb = _flint().arb
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return arb("nan")
    return arb(lo).union(arb(hi))


def _am(X: Any) -> Any:
    """An ``arb_mat`` with the exact values of a float matrix."""
    flint = _flint()
    X = np.atleast_2d(np.asarray(X, dtype=np.float64))
    return flint.arb_mat([[flint.arb(float(v)) for v in row] for row in X])


def _mid(M: Any) -> FloatArray:
    return np.array([[float(M[i, j].mid()) for j in range(M.ncols())] for i in range(M.nrows())])


def _max_rad(M: Any) -> float:
    return max(float(M[i, j].rad()) for i in range(M.nrows()) for j in range(M.ncols()))


def _eye(n: int) -> Any:
    flint = _flint()
    M = flint.arb_mat(n, n)
    for i in range(n):
        M[i, i] = 1
    return M


def _fro(M: Any) -> Any:
    """Frobenius norm of a ball matrix (a ball)."""
    arb = _flint().arb
    s = arb(0)
    for i in range(M.nrows()):
        for j in range(M.ncols()):
            s += M[i, j] ** 2
    return s.sqrt()


def _max_abs_lower(M: Any) -> float:
    """A lower bound of the largest absolute entry, hence of the 2-norm."""
    return max(max(_lo(abs(M[i, j])), 0.0) for i in range(M.nrows()) for j in range(M.ncols()))


def _is_pd(S: Any) -> bool:
    """True only if every symmetric matrix in the balls of ``S`` is positive definite.

    A Cholesky factorisation in ball arithmetic on the lower triangle (the
    exact matrix is symmetric, so the ``(i, j)`` and ``(j, i)`` balls both
    contain its entry and are intersected); every pivot must be certainly
    positive.  Exact arithmetic on any matrix in the balls runs inside the
    balls, so its pivots are positive too.
    """
    n = S.nrows()
    a = [[None] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            x, y = S[i, j], S[j, i]
            a[i][j] = x.intersection(y) if x.overlaps(y) else x
            if not x.overlaps(y):
                return False  # not the enclosure of a symmetric matrix
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        s = a[j][j]
        for k in range(j):
            s = s - L[j][k] * L[j][k]
        if not s > 0:
            return False
        d = s.sqrt()
        L[j][j] = d
        for i in range(j + 1, n):
            t = a[i][j]
            for k in range(j):
                t = t - L[i][k] * L[j][k]
            L[i][j] = t / d
    return True


def _sym_mid(S: Any) -> FloatArray:
    m = _mid(S)
    return 0.5 * (m + m.T)


def _lmin(S: Any) -> tuple[float, float]:
    r"""A rigorous enclosure ``(lo, hi)`` of :math:`\lambda_{\min}` of the symmetric matrix in the balls ``S``.

    ``hi`` is the Rayleigh quotient of the float eigenvector (in balls);
    ``lo`` is the largest trial shift :math:`\mu` below the float eigenvalue
    for which :math:`S - \mu I` is proved positive definite (-inf if none is).
    """
    arb = _flint().arb
    n = S.nrows()
    m = _sym_mid(S)
    if not np.all(np.isfinite(m)):
        return -math.inf, math.inf
    w, U = np.linalg.eigh(m)
    lam, v = float(w[0]), U[:, 0]
    va = _am(v.reshape(-1, 1))
    rq = (va.transpose() * S * va)[0, 0] / (va.transpose() * va)[0, 0]
    hi = _hi(rq)
    # The Rayleigh quotient is within O(eps^2) of the eigenvalue: shifts just below it are tried first.
    center = float(rq.mid()) if rq.is_finite() else lam
    scale = max(float(np.max(np.abs(w))), np.finfo(float).tiny)
    trials = [center - r * scale for r in (1e-17, 1e-15, 1e-13, 1e-11, 1e-9, 1e-7, 1e-5, 1e-3, 1e-1)]
    if lam > 0:
        trials += [lam * (1 - 1e-6), lam * 0.5, 0.0]
    trials = sorted({t for t in trials if t <= hi}, reverse=True)
    eye = _eye(n)
    for mu in trials:
        if _is_pd(S - eye * arb(mu)):
            return float(mu), hi
    return -math.inf, hi


def _lmax(S: Any) -> tuple[float, float]:
    lo, hi = _lmin(-S)
    return -hi, -lo


def _fmpq(x: float) -> Any:
    return _flint().fmpq(*Fraction(float(x)).as_integer_ratio())


def _trace_lower_radius(M: Any, powers: int) -> float:
    """A lower bound of the spectral radius: |tr(M^m)| <= n rho^m for every m."""
    n = M.nrows()
    best = 0.0
    P = M
    for m in range(1, powers + 1):
        if m > 1:
            P = P * M
        t = _lo(abs(P.trace()) / n)
        if t > 0:
            best = max(best, t ** (1.0 / m) * (1 - 1e-15))  # float root: keep it below
    return best
