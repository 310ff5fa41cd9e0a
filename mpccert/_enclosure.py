r"""Rigorous enclosures of :math:`\rho_{i|k} = \min_{[t_j, t_{j+1}]}\rho` in Arb ball arithmetic.

Private module behind :meth:`mpccert.margin.ThrustMargin.enclosure`.

The reference's symbolic thrust is compiled, node by node, into a Python
function over python-flint ``arb`` balls (midpoint-radius intervals with
outward rounding): only ``+ - * /``, powers and the elementary functions of
:data:`ALLOWED_FUNCTIONS` are accepted, anything else raises
:class:`~mpccert.errors.ExpressionError`.  Every ball operation returns a
ball that contains the exact result for every point of its inputs, so the
bounds below hold for the real-number :math:`\rho`, not for its
floating-point evaluation.

For an interval :math:`X = [a, b]` with midpoint :math:`c`, :math:`\bar T(X)` is
enclosed (see :func:`leaf_bounds`) by

* the monotone form :math:`[\bar T(a), \bar T(b)]` (or reversed) when the
  centred form :math:`\bar T'(c) + \bar T''(X)(X - c)` excludes 0;
* else the intersection of the natural extension
  :math:`\sqrt{\sum_i f_i(X)^2}` (each square tight, also over balls
  containing 0), the mean-value form :math:`\bar T(c) + \bar T'(X)(X - c)` and
  the second-order form :math:`\bar T(c) + \bar T'(c)(X-c) +
  \tfrac12\bar T''(X)(X-c)^2`, sharpened by the vertex of that Taylor
  quadratic when :math:`\bar T''(X)` has one sign.

Since :math:`\rho = \min(\bar T - \delta,\ T_{\max} - \bar T)`, bounds
:math:`T_{lo} \le \bar T \le T_{hi}` on :math:`X` give
:math:`\min_X \rho \ge \min(T_{lo} - \delta,\ T_{\max} - T_{hi})`: there is
no kink to handle.  Upper bounds are point values:
:math:`\min_{[t_j, t_{j+1}]}\rho \le \rho(p)` for every point :math:`p` of the
interval, and the upper end of the ball :math:`\rho(p)` is used, at the
endpoints, at every midpoint the bisection evaluates and at the float
minimisers of :class:`~mpccert.margin.ThrustMargin` (the best points found).
A breadth-first branch-and-bound bisection refines the sub-intervals whose
lower bound is more than the tolerance below the best upper bound, until
none is left or the budget is spent.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import sympy

from .errors import ExpressionError

FloatArray = npt.NDArray[np.float64]

#: Elementary functions the compiler accepts (sympy class name -> arb method).
ALLOWED_FUNCTIONS = {
    "sin": "sin", "cos": "cos", "tan": "tan", "exp": "exp", "log": "log",
    "sinh": "sinh", "cosh": "cosh", "tanh": "tanh",
    "atan": "atan", "asin": "asin", "acos": "acos",
}
#: Working precision of the ball arithmetic [bits].
PRECISION = 64
#: Ball evaluations allowed per interval before it is reported as not converged.
BUDGET_PER_INTERVAL = 4000


def _flint() -> Any:
    import flint

    return flint


# ------------------------------------------------------------------ ball helpers
def _powi(x: Any, n: int) -> Any:
    """``x**n`` for an integer ``n``, tight also when the ball ``x`` contains 0.

    (python-flint's ``arb ** int`` goes through ``exp(n log x)`` for inexact balls and
    returns nan or a very wide ball there.)
    """
    arb = type(x)
    if n == 0:
        return arb(1)
    if n < 0:
        return 1 / _powi(x, -n)
    if n == 1:
        return x
    lo, hi = x.lower(), x.upper()
    if not (lo.is_finite() and hi.is_finite()):
        return arb("nan")

    def point(p: Any) -> Any:  # |p|**n of an exact point by repeated squaring
        p = abs(p)
        result, base, k = arb(1), p, n
        while k:
            if k & 1:
                result = result * base
            k >>= 1
            if k:
                base = base * base
        return result

    if n % 2 == 0:
        if lo >= 0:
            return point(lo).union(point(hi))
        if hi <= 0:
            return point(hi).union(point(lo))
        return arb(0).union(point(lo).union(point(hi)))

    def signed(p: Any) -> Any:
        return point(p) if p >= 0 else -point(p)

    return signed(lo).union(signed(hi))  # odd powers are increasing


def _powr(x: Any, y: Any) -> Any:
    """``x**y`` for a non-integer exponent, ``exp(y log x)``: nan unless ``x > 0``."""
    return (y * x.log()).exp()


def _sqrt_nonneg(x: Any) -> Any:
    """``sqrt`` of a quantity known to be >= 0 (a sum of squares): the ball's negative part is dropped."""
    return x.sqrt() if x > 0 else x.nonnegative_part().sqrt()


def down(x: Any) -> float:
    """The largest float ``<=`` every point of the ball ``x`` (``-inf`` if ``x`` is not finite)."""
    if not x.is_finite():
        return -math.inf
    lo = x.lower()
    f = float(lo)
    if type(x)(f) > lo:
        f = math.nextafter(f, -math.inf)
    return f


def up(x: Any) -> float:
    """The smallest float ``>=`` every point of the ball ``x`` (``inf`` if ``x`` is not finite)."""
    if not x.is_finite():
        return math.inf
    hi = x.upper()
    f = float(hi)
    if type(x)(f) < hi:
        f = math.nextafter(f, math.inf)
    return f


# ------------------------------------------------------------------ compiler
class _Emitter:
    """Turn whitelisted sympy trees into Python source over ``arb`` (constants become named balls)."""

    def __init__(self, t: sympy.Symbol, names: dict[sympy.Symbol, str], where: str) -> None:
        self.t = t
        self.names = names
        self.where = where
        self.constants: dict[str, Any] = {}
        self._cache: dict[Any, str] = {}

    def const(self, key: Any, make: Callable[[], Any]) -> str:
        if key not in self._cache:
            name = f"c{len(self.constants)}"
            self.constants[name] = make()
            self._cache[key] = name
        return self._cache[key]

    def __call__(self, e: sympy.Basic) -> str:
        arb = _flint().arb
        if e == self.t:
            return "t"
        if isinstance(e, sympy.Symbol):
            if e in self.names:
                return self.names[e]
            raise ExpressionError(
                f"{self.where}: the enclosure cannot evaluate the symbol {e} (the only free symbol "
                f"allowed is the time t)."
            )
        if e.is_Integer:
            v = int(e)
            return self.const(("int", v), lambda: arb(v))
        if e.is_Rational:
            p, q = int(e.p), int(e.q)
            return self.const(("rat", p, q), lambda: arb(p) / arb(q))
        if e.is_Float:
            v = float(e)
            if not math.isfinite(v):
                raise ExpressionError(f"{self.where}: the constant {e} is not finite.")
            exact = e._prec <= 53  # a 53-bit sympy Float is this double exactly
            return self.const(("float", v, exact), lambda: arb(v) if exact else arb(v, abs(v) * 2.0**-52))
        if e is sympy.pi:
            return self.const("pi", arb.pi)
        if e is sympy.E:
            return self.const("e", lambda: arb(1).exp())
        if e.is_Add:
            return "(" + " + ".join(self(a) for a in e.args) + ")"
        if e.is_Mul:
            return "(" + "*".join(self(a) for a in e.args) + ")"
        if e.is_Pow:
            base, ex = e.args
            b = self(base)
            if ex.is_Integer:
                return f"_powi({b}, {int(ex)})"
            if ex == sympy.Rational(1, 2):
                return f"({b}).sqrt()"
            if ex == sympy.Rational(-1, 2):
                return f"({b}).rsqrt()"
            return f"_powr({b}, {self(ex)})"
        if isinstance(e, sympy.Function) and type(e).__name__ in ALLOWED_FUNCTIONS and len(e.args) == 1:
            return f"({self(e.args[0])}).{ALLOWED_FUNCTIONS[type(e).__name__]}()"
        allowed = ", ".join(sorted(ALLOWED_FUNCTIONS)) + ", sqrt, powers, + - * /"
        raise ExpressionError(
            f"{self.where}: the rigorous enclosure cannot evaluate {type(e).__name__} (in {e}); "
            f"it supports {allowed}. Rewrite the reference with these functions or use the float "
            f"estimate (ThrustMargin.rho_k) only."
        )


def _as_expr(e: Any, where: str) -> sympy.Expr:
    """A sympy expression or a real number as a sympy expression; a string is refused, never parsed.

    ``sympy.sympify`` would evaluate a string (it calls ``eval``): text must come through
    :func:`mpccert.expressions.parse_expression`.
    """
    if isinstance(e, sympy.Expr):
        return e
    if isinstance(e, (int, np.integer)) and not isinstance(e, bool):
        return sympy.Integer(int(e))
    if isinstance(e, (float, np.floating)):
        return sympy.Float(float(e))
    raise ExpressionError(
        f"{where}: the enclosure takes sympy expressions (or real numbers); got {type(e).__name__} "
        f"{str(e)[:80]!r}. Parse text with mpccert.expressions.parse_expression first."
    )


def compile_arb(exprs: Sequence[sympy.Expr], t: sympy.Symbol, *, where: str = "reference") -> Callable[[Any], tuple[Any, ...]]:
    """Compile sympy expressions in ``t`` into ``F(x) -> tuple of arb`` (common subexpressions shared).

    Parameters
    ----------
    exprs : sequence of sympy.Expr
        Expressions in the single symbol ``t``.
    t : sympy.Symbol
        The time symbol.
    where : str, optional
        Named in error messages.

    Raises
    ------
    ExpressionError
        For a node outside the whitelist (see :data:`ALLOWED_FUNCTIONS`) or another free symbol.
    """
    exprs = [_as_expr(e, where) for e in exprs]
    replacements, reduced = sympy.cse(exprs, symbols=sympy.numbered_symbols("_x"), optimizations=None)
    names: dict[sympy.Symbol, str] = {}
    emit = _Emitter(t, names, where)
    lines = ["def _F(t):"]
    for i, (sym, sub) in enumerate(replacements):
        code = emit(sub)
        names[sym] = f"x{i}"
        lines.append(f"    x{i} = {code}")
    outs = [emit(e) for e in reduced]
    lines.append("    return (" + ", ".join(outs) + ("," if len(outs) == 1 else "") + ")")
    namespace: dict[str, Any] = {"_powi": _powi, "_powr": _powr, **emit.constants}
    exec(compile("\n".join(lines), f"<mpccert arb {where}>", "exec"), namespace)  # noqa: S102 - our own generated source
    return namespace["_F"]


# ------------------------------------------------------------------ the thrust in balls
def _sqr(x: Any) -> Any:
    """``x**2``, tight also for a ball containing 0."""
    if x > 0 or x < 0:
        return x * x
    if not x.is_finite():
        return x
    m = x.abs_upper()
    return type(x)(0).union(m * m)


def _dot(a: Sequence[Any], b: Sequence[Any]) -> Any:
    out = a[0] * b[0]
    for x, y in zip(a[1:], b[1:]):
        out = out + x * y
    return out


class ThrustBalls:
    r"""Ball evaluations of :math:`\bar T`, :math:`\bar T'` and :math:`\bar T''` for a symbolic thrust.

    Uses ``thrust_vector_expr`` (:math:`\bar f`) when the reference has it:
    :math:`\bar T = \|\bar f\|`, :math:`\bar T' = \bar f\cdot\dot{\bar f}/\bar T`,
    :math:`\bar T'' = (\|\dot{\bar f}\|^2 + \bar f\cdot\ddot{\bar f} - \bar T'^2)/\bar T`;
    else ``thrust_expr`` and its derivatives.  The time symbol is ``reference.time_symbol``
    (else the single free symbol of the expressions).  ``evaluations`` counts the calls of the
    compiled functions.
    """

    def __init__(self, reference: Any) -> None:
        vec = getattr(reference, "thrust_vector_expr", None)
        scalar = getattr(reference, "thrust_expr", None)
        if vec is None and scalar is None:
            raise ExpressionError(
                f"the rigorous enclosure needs the reference's symbolic thrust (thrust_vector_expr or "
                f"thrust_expr, as on FlatReference); {type(reference).__name__} has neither. Use a "
                f"FlatReference, or only the float estimate ThrustMargin.rho_k."
            )
        comps = [_as_expr(e, "reference thrust") for e in (vec if vec is not None else [scalar])]
        t = getattr(reference, "time_symbol", None)
        if t is None:
            free = set().union(*(c.free_symbols for c in comps))
            t = next(iter(free)) if len(free) == 1 else sympy.Symbol("t", real=True)
        self.vector = vec is not None
        d1 = [sympy.diff(c, t) for c in comps]
        d2 = [sympy.diff(c, t) for c in d1]
        self._f0 = compile_arb(comps, t, where="thrust")
        self._f1 = compile_arb(comps + d1, t, where="thrust and its rate")
        self._f2 = compile_arb(comps + d1 + d2, t, where="thrust and its first two derivatives")
        self.m = len(comps)
        self.evaluations = 0

    def _norm(self, f: Sequence[Any]) -> Any:
        if not self.vector:
            return f[0]
        sq = _sqr(f[0])
        for x in f[1:]:
            sq = sq + _sqr(x)
        return _sqrt_nonneg(sq)

    def value(self, x: Any) -> Any:
        """:math:`\\bar T` on the ball ``x``."""
        self.evaluations += 1
        return self._norm(self._f0(x))

    def first(self, x: Any) -> tuple[Any, Any]:
        """:math:`(\\bar T, \\bar T')` on the ball ``x``."""
        self.evaluations += 1
        out = self._f1(x)
        m = self.m
        T = self._norm(out[:m])
        if not self.vector:
            return T, out[1]
        return T, _dot(out[:m], out[m:]) / T

    def second(self, x: Any) -> tuple[Any, Any, Any]:
        """:math:`(\\bar T, \\bar T', \\bar T'')` on the ball ``x``."""
        self.evaluations += 1
        out = self._f2(x)
        m = self.m
        if not self.vector:
            return out[0], out[1], out[2]
        f, fd, fdd = out[:m], out[m : 2 * m], out[2 * m :]
        T = self._norm(f)
        dT = _dot(f, fd) / T
        d2T = (_dot(fd, fd) + _dot(f, fdd) - _sqr(dT)) / T
        return T, dT, d2T


def _meet(x: Any, y: Any) -> Any:
    """The intersection of two enclosures of the same quantity (either one when the other is not finite)."""
    if not y.is_finite():
        return x
    if not x.is_finite():
        return y
    return x.intersection(y) if x.overlaps(y) else x  # disjoint only through a bug: keep the first


def leaf_bounds(balls: ThrustBalls, a: Any, b: Any, Ta: Any, Tb: Any) -> tuple[float, float, Any, Any, Any]:
    r"""Float bounds ``(T_lo, T_hi)`` with :math:`T_{lo} \le \bar T \le T_{hi}` on ``X = [a, b]``.

    ``a, b`` are balls (their hull is ``X``), ``Ta, Tb`` enclosures of :math:`\bar T` there.  With
    ``c`` the midpoint, :math:`\bar T'(X) \subset \bar T'(c) + \bar T''(X)(X - c)`; if that excludes
    0, :math:`\bar T` is monotone and its range lies between ``Ta`` and ``Tb``.  Otherwise the range
    is the intersection of the natural extension, the mean-value form and the second-order form
    :math:`\bar T(c) + \bar T'(c)(X-c) + \tfrac12\bar T''(X)(X-c)^2`, sharpened by the vertex of the
    Taylor quadratic when :math:`\bar T''(X)` has one sign (:math:`\bar T \ge \bar T(c) -
    \bar T'(c)^2/(2\min \bar T''(X))` if :math:`\min\bar T''(X) > 0`, and the mirror image).
    Also returns ``c``, :math:`\bar T(c)` and whether the monotone form applied.
    """
    arb = type(Ta)
    X = a.union(b)
    c = arb(0.5 * (float(a.mid()) + float(b.mid())))
    T_X, dT_X, d2T_X = balls.second(X)
    Tc, dTc = balls.first(c)
    Xc = X - c
    D = _meet(dTc + d2T_X * Xc, dT_X)
    if D > 0 or D < 0:
        lo_end, hi_end = (Ta, Tb) if D > 0 else (Tb, Ta)
        return down(lo_end), up(hi_end), c, Tc, True
    R = _meet(_meet(Tc + dTc * Xc + d2T_X * _sqr(Xc) / 2, Tc + D * Xc), T_X)
    T_lo, T_hi = down(R), up(R)
    if d2T_X.is_finite() and dTc.is_finite():
        lo2, hi2 = d2T_X.lower(), d2T_X.upper()
        if lo2 > 0:
            T_lo = max(T_lo, down(Tc - _sqr(dTc) / (2 * lo2)))
        if hi2 < 0:
            T_hi = min(T_hi, up(Tc - _sqr(dTc) / (2 * hi2)))
    return T_lo, T_hi, c, Tc, False


# ------------------------------------------------------------------ branch and bound
def enclose_interval_minima(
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
    r"""Lower and upper bounds of :math:`\min_{[jh, (j+1)h]}\rho` for ``j < n``.

    Parameters
    ----------
    reference
        With a symbolic thrust (see :class:`ThrustBalls`).
    T_max, delta, h : float
        As in :class:`~mpccert.margin.ThrustMargin`; the intervals are the exact
        :math:`[jh, (j+1)h]` of the float ``h``.
    n : int
        Number of intervals.
    starts : sequence of (n,) arrays
        Float times per interval at which :math:`\rho` is evaluated first (the float
        minimisers); times not certainly inside the exact interval are skipped.
    rtol : float
        Stop an interval when ``upper - lower <= rtol * max(1, |upper|)``.
    budget : int, optional
        Ball evaluations per interval before it is given up (``converged`` False).

    Returns
    -------
    lower, upper, converged, evaluations, seconds
    """
    flint = _flint()
    arb = flint.arb
    t_start = time.perf_counter()
    lower = np.empty(n)
    upper = np.empty(n)
    converged = np.zeros(n, dtype=bool)
    with flint.ctx.workprec(PRECISION):
        balls = ThrustBalls(reference)
        Tm, dl = arb(T_max), arb(delta)
        H = arb(h)

        def rho_up(T: Any) -> float:
            return min(up(T - dl), up(Tm - T))

        def rho_low(T_lo: float, T_hi: float) -> float:
            return min(down(arb(T_lo) - dl), down(Tm - arb(T_hi)))

        ends = [H * j for j in range(n + 1)]          # balls around the exact j*h
        T_ends = [balls.value(e) for e in ends]
        for j in range(n):
            used0 = balls.evaluations
            A, B = ends[j], ends[j + 1]
            TA, TB = T_ends[j], T_ends[j + 1]
            U = min(rho_up(TA), rho_up(TB))
            # breadth-first bisection of the leaves (a, b, T(a), T(b)), a and b balls
            leaves = [(A, B, TA, TB)]
            settled = math.inf
            rounds = 0
            while leaves:
                if rounds == 1:
                    # the float minimisers, once the whole interval did not settle at once
                    for s in starts:
                        p = float(s[j])
                        if math.isfinite(p) and A < p < B:   # certainly inside the exact interval
                            U = min(U, rho_up(balls.value(arb(p))))
                rounds += 1
                evaluated = []
                for a, b, Ta, Tb in leaves:
                    T_lo, T_hi, c, Tc, _ = leaf_bounds(balls, a, b, Ta, Tb)
                    inside = bool(a < c < b)
                    if inside:
                        U = min(U, rho_up(Tc))
                    evaluated.append((rho_low(T_lo, T_hi), a, b, Ta, Tb, c, Tc, inside))
                tol = rtol * max(1.0, abs(U))
                leaves = []
                for L, a, b, Ta, Tb, c, Tc, inside in evaluated:
                    if L >= U - tol or not inside or balls.evaluations - used0 + 2 * (len(leaves) + 2) > budget:
                        settled = min(settled, L)      # done, or cannot split in floats, or budget spent
                    else:
                        leaves += [(a, c, Ta, Tc), (c, b, Tc, Tb)]
            lower[j] = settled
            upper[j] = U
            converged[j] = U - settled <= rtol * max(1.0, abs(U))
    return lower, upper, converged, balls.evaluations, time.perf_counter() - t_start
