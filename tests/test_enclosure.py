"""Tests of the rigorous enclosures of rho_{i|k} (ThrustMargin.enclosure, mpccert._enclosure).

Every bound is checked against the definition of eq. R(k), the minimum of
rho(t) = min(T_bar - delta, T_max - T_bar) over the closed interval, computed
by brute force on 1e5 float samples of the interval.  The brute force has two
errors of its own, allowed for explicitly:

* float error of each sample, FLOAT_ERR (the thrust of these references is a
  short sum of products of sin/cos/exp values of size <= 50, evaluated by
  numpy: a few hundred ulps of 50 is far below 1e-11);
* sampling error: the true minimum lies within half a sample spacing of a
  sample, so the sampled minimum exceeds it by at most max|rho'| * spacing / 2
  (|rho'| = |T_bar'|, bounded on the same samples by the analytic rate).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import sympy
from flint import arb

from mpccert import FlatReference, RhoEnclosure, ThrustMargin
from mpccert._enclosure import _powi, compile_arb, down, up
from mpccert.errors import ExpressionError, InvalidParameterError, NonFiniteError

DRAG = (0.26, 0.28, 0.42)
# Each example builds a FlatReference (about 1 s of sympy): 4 examples under the default
# profile, 80 under ``--hypothesis-profile=thorough``.
_BUDGET = settings.default.max_examples
EXAMPLES = settings(max_examples=max(4, _BUDGET // 25))
BRUTE = 100_001  # samples of one closed interval (endpoints included)
FLOAT_ERR = 1e-11


def brute_min(ref, T_max, delta, h, j, n=BRUTE):
    """(sampled minimum of rho over [jh, (j+1)h], allowance for its sampling error)."""
    t = h * j + h * np.linspace(0.0, 1.0, n)
    T = ref.thrust(t)
    rho = np.minimum(T - delta, T_max - T)
    dT = np.einsum("ij,ij->i", ref.thrust_vector(t), ref.thrust_vector_rate(t)) / T
    # |rho'| <= |T'|; the max over the samples times 2 covers the maximum between them here
    slope = 2.0 * float(np.max(np.abs(dT)))
    return float(np.min(rho)), slope * (h / (n - 1)) / 2.0


def check_interval(enc, ref, T_max, delta, h, j, float_rho=None, smooth=False):
    lo, hi = float(enc.lower[j]), float(enc.upper[j])
    m, sampling = brute_min(ref, T_max, delta, h, j)
    # lower <= true min <= every sample (+ its float error)
    assert lo <= m + FLOAT_ERR, (j, lo, m)
    # upper >= true min >= sampled min - sampling error - float error
    assert hi >= m - sampling - FLOAT_ERR, (j, hi, m, sampling)
    if enc.converged[j]:
        assert hi - lo <= enc.rtol * max(1.0, abs(hi))
    if float_rho is not None:
        # the float estimate is a float value of rho at a point of the interval
        assert lo <= float_rho + FLOAT_ERR
        if smooth:  # nothing narrower than the samples: the estimate is the minimum, to its xtol
            assert float_rho <= hi + 1e-9


# ------------------------------------------------------------------ ball helpers
def test_outward_rounding_to_floats():
    third = arb(1) / 3
    lo, hi = down(third), up(third)
    assert lo < 1 / 3 < hi
    assert arb(lo) <= third.lower() and arb(hi) >= third.upper()
    # and no looser than one ulp beyond the ball's ends
    assert arb(math.nextafter(lo, math.inf)) > third.lower() and arb(math.nextafter(hi, -math.inf)) < third.upper()
    exact = arb(0.25)
    assert down(exact) == up(exact) == 0.25
    assert down(arb("nan")) == -math.inf and up(arb("nan")) == math.inf
    # the returned float really is below every point of the ball, also for a wide ball
    wide = arb(2.0, 0.5)
    assert arb(down(wide)) <= wide.lower() and arb(up(wide)) >= wide.upper()


@pytest.mark.parametrize("n", [2, 3, 4, 5, -1, -2])
@pytest.mark.parametrize("lo,hi", [(-0.5, 0.7), (0.2, 0.9), (-0.9, -0.3), (-1.0, 1.0)])
def test_integer_powers_are_tight_and_valid(n, lo, hi):
    x = arb(lo).union(arb(hi))
    if n < 0 and lo < 0 < hi:
        assert not _powi(x, n).is_finite()  # 1/x over a ball with 0 is unbounded
        return
    y = _powi(x, n)
    pts = [lo, hi] + ([0.0] if lo < 0 < hi else [])
    vals = np.array(pts) ** n  # the exact range of t**n on [lo, hi] has its ends among these
    # valid: the ball contains the whole range ...
    assert float(y.lower()) <= vals.min() and float(y.upper()) >= vals.max()
    # ... and tight up to the ball's 30-bit radius (python-flint's own x**n is not, over balls with 0)
    slack = 1e-7 * max(1.0, float(np.abs(vals).max()))
    assert float(y.lower()) >= vals.min() - slack and float(y.upper()) <= vals.max() + slack


_T = sympy.Symbol("t", real=True)
_FUNCS = [
    ("sin(3*t) + cos(t/3)", lambda t: math.sin(3 * t) + math.cos(t / 3)),
    ("tan(t/4)", lambda t: math.tan(t / 4)),
    ("exp(-t**2) * log(2 + t)", lambda t: math.exp(-t * t) * math.log(2 + t)),
    ("sqrt(1 + t**2) + t**(3/2)", lambda t: math.sqrt(1 + t * t) + t**1.5),
    ("sinh(t) - cosh(t/2) + tanh(t)", lambda t: math.sinh(t) - math.cosh(t / 2) + math.tanh(t)),
    ("atan(t) + asin(t/3) + acos(t/4)", lambda t: math.atan(t) + math.asin(t / 3) + math.acos(t / 4)),
    ("1/(1 + t) + pi*E + Rational(1, 3)*t", lambda t: 1 / (1 + t) + math.pi * math.e + t / 3),
]


@pytest.mark.parametrize("text,fn", _FUNCS)
def test_compiled_whitelisted_functions_contain_the_values(text, fn):
    expr = sympy.sympify(text, locals={"t": _T})
    F = compile_arb([expr], _T)
    for t in (0.1, 0.37, 1.2, 2.0):
        ball = F(arb(t))[0]
        assert ball.is_finite() and ball.rad() < 1e-12
        assert abs(float(ball.mid()) - fn(t)) <= 1e-13 * max(1.0, abs(fn(t)))
    # over an interval the ball contains every sampled value
    X = arb(0.3).union(arb(0.9))
    ball = F(X)[0]
    for t in np.linspace(0.3, 0.9, 301):
        assert down(ball) <= fn(float(t)) <= up(ball)


def test_rational_constants_are_exact_balls():
    F = compile_arb([sympy.Rational(1, 3) * _T], _T)
    ball = F(arb(3))[0]
    # a ball around 1/3 (not the rounded double 1/3), so 3 * (1/3) contains 1 exactly
    assert ball.contains(arb(1)) and 0 < ball.rad() < 1e-15
    G = compile_arb([sympy.Float(0.1) * _T], _T)  # a 53-bit Float is that double exactly
    assert G(arb(1))[0].is_exact() and float(G(arb(1))[0]) == 0.1


@pytest.mark.parametrize("text,name", [("erf(t)", "erf"), ("Abs(t)", "Abs"), ("gamma(t)", "gamma"), ("floor(t)", "floor")])
def test_unsupported_functions_raise_naming_them(text, name):
    expr = sympy.sympify(text, locals={"t": _T})
    with pytest.raises(ExpressionError, match=rf"cannot evaluate {name}.*supports .*sin"):
        compile_arb([expr], _T)


def test_every_function_of_the_expression_language_has_a_ball_form():
    # The scenario language (mpccert.expressions) and the enclosure compiler accept the same
    # functions: any reference a user can write can be enclosed.
    from mpccert.expressions import FUNCTIONS

    for name in FUNCTIONS:
        ref = FlatReference(["0", "0", f"-10 + 0.1*{name}(0.3 + 0.1*t)"], drag=DRAG)
        enc = ThrustMargin(ref, 30.0, 1.0, 0.1, duration=0.5, horizon=1).enclosure()
        assert np.all(enc.lower <= enc.upper), name


def test_reference_with_unsupported_function_raises_on_enclosure_only():
    # Only a duck-typed reference can carry a function outside the whitelist (FlatReference
    # rejects it at construction); the float estimate works, the enclosure names the function.
    import sympy

    t = sympy.Symbol("t", real=True)

    class AsinhThrust:
        time_symbol = t
        thrust_expr = 20 + sympy.asinh(t)

        def thrust(self, times):
            return 20.0 + np.arcsinh(np.asarray(times, dtype=float))

    m = ThrustMargin(AsinhThrust(), 30.0, 1.0, 0.1, duration=0.5, horizon=1)
    with pytest.raises(ExpressionError, match="cannot evaluate asinh"):
        m.enclosure()


def test_reference_without_symbolic_thrust_raises():
    class SinOnly:
        def thrust(self, t):
            return 30.0 + np.sin(np.asarray(t, dtype=float))

    m = ThrustMargin(SinOnly(), 40.0, 1.0, 0.1, duration=0.5, horizon=1)
    with pytest.raises(ExpressionError, match="symbolic thrust.*FlatReference"):
        m.enclosure()


# ------------------------------------------------------------------ the paper run
@pytest.fixture(scope="module")
def paper_margin():
    return ThrustMargin(FlatReference.paper(), 45.21, 1.0, 0.05, duration=25.0, horizon=20)


@pytest.fixture(scope="module")
def paper_enclosure(paper_margin):
    return paper_margin.enclosure()


def test_paper_enclosure_shape_flags_and_cache(paper_margin, paper_enclosure):
    e = paper_enclosure
    n = paper_margin.steps + paper_margin.horizon
    assert isinstance(e, RhoEnclosure)
    assert e.lower.shape == e.upper.shape == e.converged.shape == (n,)
    assert e.rtol == 1e-9 and e.evaluations > n and e.seconds > 0
    for arr in (e.lower, e.upper, e.converged):
        with pytest.raises(ValueError):
            arr[0] = 0
    assert paper_margin.enclosure() is e  # cached per rtol
    assert paper_margin.enclosure(rtol=1e-9) is e
    assert e.all_converged and e.min_lower == float(np.min(e.lower))
    assert np.all(e.lower <= e.upper)
    assert np.all(e.upper - e.lower <= 1e-9 * np.maximum(1.0, np.abs(e.upper)))


def test_paper_enclosure_contains_float_estimate_and_brute_force(paper_margin, paper_enclosure):
    e, m = paper_enclosure, paper_margin
    # the float estimate lies in the enclosure up to its float error
    assert np.all(e.lower <= m.rho_k + FLOAT_ERR)
    assert np.all(m.rho_k <= e.upper + FLOAT_ERR)
    for j in (0, 7, 133, 260, m.rho_k.size - 1):
        check_interval(e, m.reference, 45.21, 1.0, 0.05, j, float(m.rho_k[j]), smooth=True)


def test_looser_tolerance_costs_fewer_evaluations(paper_margin, paper_enclosure):
    loose = paper_margin.enclosure(rtol=1e-4)
    assert loose is not paper_enclosure and loose.rtol == 1e-4
    assert loose.evaluations < paper_enclosure.evaluations
    assert np.all(loose.lower <= paper_enclosure.upper) and np.all(paper_enclosure.lower <= loose.upper)
    assert np.all(loose.upper - loose.lower <= 1e-4 * np.maximum(1.0, np.abs(loose.upper)))


def test_time_invariant_copy_takes_the_minimum(paper_margin, paper_enclosure):
    ti = paper_margin.to_time_invariant()
    e = ti.enclosure()
    assert np.all(e.lower == np.min(paper_enclosure.lower))
    assert np.all(e.upper == np.min(paper_enclosure.upper))
    assert e.lower.shape == paper_enclosure.lower.shape and e.all_converged
    assert e.lower[0] <= ti.rho_k[0] + FLOAT_ERR <= e.upper[0] + 2 * FLOAT_ERR
    # the original's cache is not polluted by the copy
    assert paper_margin.enclosure() is paper_enclosure


@pytest.mark.parametrize("rtol", [0.0, -1e-9, 1.0, 2.0, float("nan"), "x", True])
def test_bad_rtol_is_named(paper_margin, rtol):
    with pytest.raises((InvalidParameterError, NonFiniteError), match="rtol"):
        paper_margin.enclosure(rtol=rtol)


def test_enclosure_is_positional_free(paper_margin):
    with pytest.raises(TypeError):
        paper_margin.enclosure(1e-9)  # keyword-only


# ------------------------------------------------------------------ references from definitions
def _bump_reference(t0, w, depth):
    """Hover with a narrow dip of the thrust: z = -10 - c w^2 exp(-((t-t0)/w)^2), T_bar(t0) ~ g - 2c."""
    c = depth / 2.0
    return FlatReference(["0", "0", f"-10 - {c * w * w!r}*exp(-((t - {t0!r})/{w!r})**2)"], drag=DRAG)


def test_narrow_bump_missed_by_the_samples_is_caught_by_the_enclosure():
    h, S = 0.1, 32
    spacing = h / (S - 1)
    t0 = 0.3 + 10.5 * spacing          # interval 3, midway between samples 10 and 11
    w = 1e-4                            # samples are 16 widths away: exp(-256) = 0 in float
    ref = _bump_reference(t0, w, depth=4.0)
    T_max, delta = 30.0, 1.0
    m = ThrustMargin(ref, T_max, delta, h, duration=0.5, horizon=1, samples_per_interval=S)
    e = m.enclosure()
    j = 3
    hover_rho = ref.g - delta           # what the samples see
    assert m.rho_k[j] == pytest.approx(hover_rho, abs=1e-9)
    # the bump takes T_bar down by ~4 m/s^2; the float estimate misses it, the enclosure does not
    assert e.upper[j] < m.rho_k[j] - 3.5
    assert e.converged[j]
    check_interval(e, ref, T_max, delta, h, j)
    sampled, _ = brute_min(ref, T_max, delta, h, j)
    # converged: upper is within rtol of the true minimum, which is below every sample
    assert e.upper[j] <= sampled + FLOAT_ERR + 1e-9 * sampled
    # the other intervals see hover only
    others = np.delete(np.arange(m.rho_k.size), j)
    assert np.all(np.abs(e.lower[others] - hover_rho) < 1e-8)


def test_enclosure_reports_rho_below_zero_without_raising():
    h = 0.1
    t0 = 0.2 + 0.5 * h / 31
    ref = _bump_reference(t0, 1e-4, depth=6.0)  # T_bar(t0) ~ 9.81 - 12 < 0 in z: |f| ~ 2.2
    m = ThrustMargin(ref, 30.0, 4.0, h, duration=0.3, horizon=1)  # the samples see rho ~ 5.8 > 0
    assert np.all(m.rho_k > 5.0)
    e = m.enclosure()
    assert e.upper[2] < 0.0              # proved: rho < 0 somewhere in [0.2, 0.3]
    assert e.lower[2] <= e.upper[2]
    assert np.all(e.upper[[0, 1, 3]] > 5.0)


@st.composite
def trig_references(draw):
    """Sums of trigonometric terms (and a polynomial) in each axis, with moderate accelerations."""
    parts = []
    for axis in range(3):
        terms = []
        for _ in range(draw(st.integers(1, 2))):
            amp = draw(st.floats(0.05, 0.6))
            om = draw(st.floats(0.5, 5.0))
            ph = draw(st.floats(0.0, 6.28))
            fn = draw(st.sampled_from(["sin", "cos"]))
            terms.append(f"{amp!r}*{fn}({om!r}*t + {ph!r})")
        poly = draw(st.floats(-0.3, 0.3))
        terms.append(f"{poly!r}*t**2")
        base = "-10 + " if axis == 2 else ""
        parts.append(base + " + ".join(terms))
    return FlatReference(parts, drag=DRAG)


@given(ref=trig_references(), h=st.sampled_from([0.05, 0.1]), upper_branch=st.booleans(), data=st.data())
@EXAMPLES
def test_enclosure_against_brute_force_trig_and_polynomials(ref, h, upper_branch, data):
    T = ref.thrust(np.linspace(0.0, 1.0, 2001))
    # choose T_max and delta so that the chosen branch (or both, near the crossing) decides rho
    if upper_branch:
        T_max, delta = float(T.max()) + 2.0, 0.5
    else:
        T_max, delta = float(T.max()) + 30.0, max(0.0, float(T.min()) - 2.0)
    m = ThrustMargin(ref, T_max, delta, h, duration=0.6, horizon=4)
    e = m.enclosure()
    assert e.all_converged
    for j in data.draw(st.lists(st.integers(0, m.rho_k.size - 1), min_size=1, max_size=2, unique=True)):
        check_interval(e, ref, T_max, delta, h, j, float(m.rho_k[j]), smooth=True)


@given(
    slot=st.integers(0, 30), offset=st.floats(0.2, 0.8), w=st.floats(2e-5, 2e-4), depth=st.floats(0.5, 5.0),
)
@EXAMPLES
def test_enclosure_catches_narrow_bumps_anywhere_between_samples(slot, offset, w, depth):
    h, S = 0.1, 32
    t0 = 0.1 + (slot + offset) * h / (S - 1)  # interval 1
    ref = _bump_reference(t0, w, depth)
    T_max, delta = 30.0, 1.0
    m = ThrustMargin(ref, T_max, delta, h, duration=0.2, horizon=1, samples_per_interval=S)
    e = m.enclosure()
    check_interval(e, ref, T_max, delta, h, 1, float(m.rho_k[1]))
    assert e.converged[1]
    # the bump is deep: the enclosure knows rho(1) is clearly below hover
    assert e.upper[1] < ref.g - delta - 0.4 * depth


def test_kink_where_the_branches_cross_is_enclosed():
    # T_max chosen so that T_bar - delta = T_max - T_bar inside the run: rho has a concave corner
    ref = FlatReference(["0", "0", "-10 + 0.5*sin(3*t)"], drag=DRAG)
    T = ref.thrust(np.linspace(0.0, 1.5, 3001))
    delta = 1.0
    T_max = 2.0 * float(np.median(T)) - delta    # crossing at the median thrust
    m = ThrustMargin(ref, T_max, delta, 0.1, duration=1.4, horizon=1)
    e = m.enclosure()
    assert e.all_converged
    for j in range(m.rho_k.size):
        check_interval(e, ref, T_max, delta, 0.1, j, float(m.rho_k[j]), smooth=True)


def test_a_string_thrust_is_refused_not_evaluated(tmp_path):
    # A duck-typed reference whose thrust_expr is text: sympify would eval it; the enclosure refuses it.
    canary = tmp_path / "canary"

    class TextThrust:
        thrust_expr = f"__import__('pathlib').Path({str(canary)!r}).touch() or 20"

        def thrust(self, times):
            return np.full(np.shape(np.atleast_1d(times)), 20.0)

    m = ThrustMargin(TextThrust(), 30.0, 1.0, 0.1, duration=0.5, horizon=1)
    with pytest.raises(ExpressionError, match="takes sympy expressions"):
        m.enclosure()
    assert not canary.exists()
