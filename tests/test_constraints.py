"""Tests of mpccert.constraints: Lemmas 2-4 and Theorem 2 of the paper.

Every claim is checked for the paper's dodecahedron, the D-MPC cube and a
rotated dodecahedron (rows @ R), against the filter dynamics of eqs.
(ad dynamics), (eta dynamics) and the paper's explicit formulas, on states
constructed inside rho*P with the polytope's gauge.  The h/gamma condition is
also shown to be needed: with it broken, counterexamples are found.
"""

from __future__ import annotations

import itertools
import math

import mpmath
import numpy as np
import pytest
from hypothesis import Phase, find, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mpccert.constraints import (
    coefficients,
    input_set_bounds,
    lemma2_bounds,
    lemma3_bounds,
    rho_star,
)
from mpccert.errors import DimensionError, InvalidParameterError, NonFiniteError
from mpccert.margin import hgamma_condition
from mpccert.model import OuterLoopModel
from mpccert.polytope import Polytope, cube, dodecahedron
from geometry_helpers import brute_force_vertices

SQRT3 = math.sqrt(3.0)
PHI = (1.0 + math.sqrt(5.0)) / 2.0
PAIRS = [(1, 2), (1, 2), (2, 3), (2, 3), (3, 1), (3, 1)]  # (m, n) for j = 1..6

_ROT = Rotation.from_rotvec([0.3, -0.7, 0.5]).as_matrix()
POLYTOPES = {
    "dodecahedron": dodecahedron(),
    "cube": cube(),
    "rotated_dodecahedron": Polytope("rotated_dodecahedron", dodecahedron().rows @ _ROT),
}
NAMES = sorted(POLYTOPES)


# ------------------------------------------------------------------ helpers


VERTICES = {name: brute_force_vertices(P.rows) for name, P in POLYTOPES.items()}


def support_vertex(name: str, j: int) -> np.ndarray:
    """A vertex v of P with f_j . v = 1 (the maximum of row j over P)."""
    V = VERTICES[name]
    v = V[int(np.argmax(V @ POLYTOPES[name].rows[j]))]
    assert POLYTOPES[name].rows[j] @ v == pytest.approx(1.0, rel=1e-12)
    return v


def unit(theta: float, phi: float) -> np.ndarray:
    return np.array([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)])


def scaled_into(P: Polytope, radius: float, d: np.ndarray) -> np.ndarray:
    """The point in direction d with gauge exactly `radius`."""
    return radius * d / float(P.gauge(d))


def coeffs(r: float):
    """alpha, beta, 1-alpha, 1-alpha-beta written from their definitions."""
    a = math.exp(-r)
    b = r * math.exp(-r)
    return a, b, 1.0 - a, 1.0 - a - b


directions = st.tuples(st.floats(0.0, math.pi), st.floats(0.0, 2.0 * math.pi)).map(lambda x: unit(*x))
unit_scale = st.floats(0.0, 1.0)
ratios_r = st.floats(0.05, 3.0)  # h / gamma
radii = st.floats(0.1, 20.0)


def state_in(P, rho):
    """a strategy of points of rho*P (direction scaled by the gauge, then by s in [0, 1])."""
    return st.tuples(directions, unit_scale).map(lambda x: x[1] * scaled_into(P, rho, x[0]))


@st.composite
def lemma_case(draw):
    rho_i = draw(radii, label="rho_i")
    rho_next = draw(radii, label="rho_next")
    r = draw(ratios_r, label="r")
    return rho_i, rho_next, r


# -------------------------------------------------------------- coefficients
@given(r=st.floats(1e-3, 20.0))
@settings(derandomize=True, deadline=None, max_examples=60)
def test_coefficients_are_the_definitions(r):
    a, b, oa, oab = coefficients(r)
    ea, eb = math.exp(-r), r * math.exp(-r)
    assert a == pytest.approx(ea, rel=1e-15)
    assert b == pytest.approx(eb, rel=1e-15)
    assert oa == pytest.approx(1.0 - ea, rel=1e-12, abs=1e-16)
    assert oab == pytest.approx(1.0 - ea - eb, rel=1e-9, abs=1e-16)
    # the ranges stated below eq. (eta dynamics)
    assert 0 < a <= 1 and 0 < b <= math.exp(-1) + 1e-16 and 0 < a + b <= 1


def _exact(r):
    R = mpmath.mpf(r)
    E = mpmath.exp(-R)
    return [E, R * E, 1 - E, 1 - E * (1 + R)]


def test_coefficients_high_relative_accuracy_for_moderate_and_small_r():
    with mpmath.workdps(50):
        for r in (1e-3, 1e-2, 0.1, 0.5, 1.0, 5.0):
            got = coefficients(r)
            for g, e in zip(got, _exact(r)):
                assert abs((mpmath.mpf(g) - e) / e) < 1e-13, (r, g)
        # alpha, beta, 1 - alpha stay accurate for tiny r (1 - alpha via expm1)
        for r in (1e-12, 1e-10, 1e-8, 1e-6):
            got = coefficients(r)
            for g, e in list(zip(got, _exact(r)))[:3]:
                assert abs((mpmath.mpf(g) - e) / e) < 1e-14, (r, g)


def test_one_minus_alpha_beta_full_relative_accuracy_for_tiny_r():
    with mpmath.workdps(50):
        for r in (1e-10, 1e-8, 1e-6, 1e-5):
            g = coefficients(r)[3]
            e = _exact(r)[3]
            assert abs((mpmath.mpf(g) - e) / e) < 1e-12, (r, g, float(e))


def test_coefficients_match_the_zoh_discretisation_of_the_model():
    """Lemmas 2/3 use the a_d, eta rows of A_d, B_d (eqs. ad dynamics, eta dynamics)."""
    for gamma, h in ((0.1, 0.05), (0.5, 0.05), (0.2, 0.3)):
        m = OuterLoopModel(drag=[0.26, 0.28, 0.42], gamma=gamma, h=h)
        a, b, oa, oab = coefficients(h / gamma)
        I = np.eye(3)
        np.testing.assert_allclose(m.A_d[6:9, 6:9], a * I, atol=1e-12)
        np.testing.assert_allclose(m.A_d[6:9, 9:12], b * I, atol=1e-12)
        np.testing.assert_allclose(m.B_d[6:9], oab * I, atol=1e-12)
        np.testing.assert_allclose(m.A_d[9:12, 9:12], a * I, atol=1e-12)
        np.testing.assert_allclose(m.B_d[9:12], oa * I, atol=1e-12)


# -------------------------------------------------------------------- Lemma 2
def _tol(*arrays):
    return 1e-9 * max(1.0, *(float(np.max(np.abs(x))) for x in arrays))


@pytest.mark.parametrize("name", NAMES)
@given(data=st.data(), case=lemma_case(), d_t=directions, s_t=st.floats(0.0, 2.0))
@settings(derandomize=True, deadline=None, max_examples=40)
def test_lemma2_bounds_iff_next_acceleration_in_rho_next_P(name, data, case, d_t, s_t):
    P = POLYTOPES[name]
    F = P.rows
    rho_i, rho_next, r = case
    a_d = data.draw(state_in(P, rho_i), label="a_d")
    eta = data.draw(state_in(P, rho_i), label="eta")
    alpha, beta, _, c = coeffs(r)
    # an input aimed at a_d(k+1) = target with gauge(target) = s_t * rho_next
    target = s_t * scaled_into(P, rho_next, d_t)
    u = (target - alpha * a_d - beta * eta) / c
    a_next = alpha * a_d + beta * eta + c * u  # eq. (ad dynamics)
    lower, upper = lemma2_bounds(F, a_d, eta, rho_next, r)
    assert lower.shape == upper.shape == (F.shape[0],)
    Fu = F @ u
    # the lemma is an exact affine equivalence: c (Fu - lower) = rho_next + F a_next, etc.
    tol = _tol(Fu, lower, upper) * c
    np.testing.assert_allclose(c * (Fu - lower), rho_next + F @ a_next, rtol=0, atol=tol)
    np.testing.assert_allclose(c * (upper - Fu), rho_next - F @ a_next, rtol=0, atol=tol)
    inside = bool(np.all((lower <= Fu) & (Fu <= upper)))
    if s_t <= 1.0 - 1e-6:
        assert inside
        assert bool(P.contains(a_next, rho_next, tol=1e-9))
    elif s_t >= 1.0 + 1e-6:
        assert not inside
        assert not bool(P.contains(a_next, rho_next, tol=1e-9))


@pytest.mark.parametrize("name", NAMES)
@given(data=st.data(), case=lemma_case())
@settings(derandomize=True, deadline=None, max_examples=40)
def test_lemma2_converse_every_reachable_point_of_rho_next_P_satisfies_the_bounds(name, data, case):
    P = POLYTOPES[name]
    F = P.rows
    rho_i, rho_next, r = case
    a_d = data.draw(state_in(P, rho_i), label="a_d")
    eta = data.draw(state_in(P, rho_i), label="eta")
    a_next = data.draw(state_in(P, rho_next), label="a_next")
    alpha, beta, _, c = coeffs(r)
    u = (a_next - alpha * a_d - beta * eta) / c
    lower, upper = lemma2_bounds(F, a_d, eta, rho_next, r)
    Fu = F @ u
    tol = _tol(Fu, lower, upper)
    assert np.all(lower <= Fu + tol) and np.all(Fu <= upper + tol)


# -------------------------------------------------------------------- Lemma 3
@pytest.mark.parametrize("name", NAMES)
@given(data=st.data(), case=lemma_case(), d_t=directions, s_t=st.floats(0.0, 2.0))
@settings(derandomize=True, deadline=None, max_examples=40)
def test_lemma3_bounds_iff_next_filter_state_in_rho_next_P(name, data, case, d_t, s_t):
    P = POLYTOPES[name]
    F = P.rows
    rho_i, rho_next, r = case
    eta = data.draw(state_in(P, rho_i), label="eta")
    alpha, _, oa, _ = coeffs(r)
    target = s_t * scaled_into(P, rho_next, d_t)
    u = (target - alpha * eta) / oa
    eta_next = alpha * eta + oa * u  # eq. (eta dynamics)
    lower, upper = lemma3_bounds(F, eta, rho_next, r)
    Fu = F @ u
    tol = _tol(Fu, lower, upper) * oa
    np.testing.assert_allclose(oa * (Fu - lower), rho_next + F @ eta_next, rtol=0, atol=tol)
    np.testing.assert_allclose(oa * (upper - Fu), rho_next - F @ eta_next, rtol=0, atol=tol)
    inside = bool(np.all((lower <= Fu) & (Fu <= upper)))
    if s_t <= 1.0 - 1e-6:
        assert inside and bool(P.contains(eta_next, rho_next, tol=1e-9))
    elif s_t >= 1.0 + 1e-6:
        assert not inside and not bool(P.contains(eta_next, rho_next, tol=1e-9))


@pytest.mark.parametrize("name", NAMES)
@given(data=st.data(), case=lemma_case())
@settings(derandomize=True, deadline=None, max_examples=40)
def test_lemma3_converse(name, data, case):
    P = POLYTOPES[name]
    rho_i, rho_next, r = case
    eta = data.draw(state_in(P, rho_i), label="eta")
    eta_next = data.draw(state_in(P, rho_next), label="eta_next")
    alpha, _, oa, _ = coeffs(r)
    u = (eta_next - alpha * eta) / oa
    lower, upper = lemma3_bounds(P.rows, eta, rho_next, r)
    Fu = P.rows @ u
    tol = _tol(Fu, lower, upper)
    assert np.all(lower <= Fu + tol) and np.all(Fu <= upper + tol)


# ---------------------------------------------- the paper's explicit formulas
def _paper_proj(x, j):
    """sqrt3/Phi^2 x_m + (-1)^(j+1) sqrt3/Phi x_n, j = 1..6, as printed."""
    m, n = PAIRS[j - 1]
    return SQRT3 / PHI**2 * x[m - 1] + (-1) ** (j + 1) * SQRT3 / PHI * x[n - 1]


@given(
    a_d=st.lists(st.floats(-5, 5), min_size=3, max_size=3),
    eta=st.lists(st.floats(-5, 5), min_size=3, max_size=3),
    rho_next=radii,
    rho_now=radii,
    r=ratios_r,
)
@settings(derandomize=True, deadline=None, max_examples=60)
def test_dodecahedron_bounds_equal_the_papers_formulas(a_d, eta, rho_next, rho_now, r):
    F = dodecahedron().rows
    alpha = math.exp(-r)
    beta = r * math.exp(-r)
    tl, tu = lemma2_bounds(F, a_d, eta, rho_next, r)
    bl, bu = lemma3_bounds(F, eta, rho_next, r)
    s = input_set_bounds(F, a_d, eta, rho_now, rho_next, r)
    for j in range(1, 7):
        # eq. (R tilda +-)
        t_pm = [
            (1 - alpha - beta) ** -1 * (sgn * rho_next - alpha * _paper_proj(a_d, j) - beta * _paper_proj(eta, j))
            for sgn in (-1.0, 1.0)
        ]
        # eq. (R bar +-)
        b_pm = [(1 - alpha) ** -1 * (sgn * rho_next - alpha * _paper_proj(eta, j)) for sgn in (-1.0, 1.0)]
        scale = max(1.0, abs(t_pm[0]), abs(t_pm[1]))
        assert tl[j - 1] == pytest.approx(t_pm[0], rel=1e-9, abs=1e-12 * scale)
        assert tu[j - 1] == pytest.approx(t_pm[1], rel=1e-9, abs=1e-12 * scale)
        assert bl[j - 1] == pytest.approx(b_pm[0], rel=1e-12, abs=1e-12 * scale)
        assert bu[j - 1] == pytest.approx(b_pm[1], rel=1e-12, abs=1e-12 * scale)
        # eqs. (R-), (R+)
        assert s.lower[j - 1] == pytest.approx(max(t_pm[0], b_pm[0], -rho_now), rel=1e-9, abs=1e-12 * scale)
        assert s.upper[j - 1] == pytest.approx(min(t_pm[1], b_pm[1], rho_now), rel=1e-9, abs=1e-12 * scale)


@given(
    a_d=st.lists(st.floats(-5, 5), min_size=3, max_size=3),
    eta=st.lists(st.floats(-5, 5), min_size=3, max_size=3),
    rho_next=radii,
    r=ratios_r,
)
@settings(derandomize=True, deadline=None, max_examples=40)
def test_cube_bounds_are_the_decoupled_dmpc_bounds(a_d, eta, rho_next, r):
    """Cube rows sqrt3 e_i: each axis separately, |a_d,i(k+1)| <= rho/sqrt3."""
    a_d, eta = np.array(a_d), np.array(eta)
    alpha, beta, oa, oab = coeffs(r)
    tl, tu = lemma2_bounds(cube().rows, a_d, eta, rho_next, r)
    bl, bu = lemma3_bounds(cube().rows, eta, rho_next, r)
    # in u_i coordinates
    np.testing.assert_allclose(tl / SQRT3, (-rho_next / SQRT3 - alpha * a_d - beta * eta) / oab, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(tu / SQRT3, (rho_next / SQRT3 - alpha * a_d - beta * eta) / oab, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(bl / SQRT3, (-rho_next / SQRT3 - alpha * eta) / oa, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(bu / SQRT3, (rho_next / SQRT3 - alpha * eta) / oa, rtol=1e-12, atol=1e-12)


# -------------------------------------------------------- the unified set U'
def _max_step(lower, upper, Fd):
    """Largest t >= 0 with lower <= t F d <= upper (0 must lie in U')."""
    t = np.inf
    for lo, up, f in zip(lower, upper, Fd):
        if f > 1e-12:
            t = min(t, up / f)
        elif f < -1e-12:
            t = min(t, lo / f)
    return t


@pytest.mark.parametrize("name", NAMES)
@given(data=st.data(), case=lemma_case(), factor=st.floats(1.01, 3.0), d_u=directions, s_u=unit_scale)
@settings(derandomize=True, deadline=None, max_examples=40)
def test_unified_set_composition_and_its_points(name, data, case, factor, d_u, s_u):
    P = POLYTOPES[name]
    F = P.rows
    rho_i, _, r = case
    alpha, beta, oa, c = coeffs(r)
    rho_next = factor * (alpha + beta) * rho_i  # h/gamma condition holds for this pair
    a_d = data.draw(state_in(P, rho_i), label="a_d")
    eta = data.draw(state_in(P, rho_i), label="eta")
    s = input_set_bounds(F, a_d, eta, rho_i, rho_next, r)
    tl, tu = lemma2_bounds(F, a_d, eta, rho_next, r)
    bl, bu = lemma3_bounds(F, eta, rho_next, r)
    np.testing.assert_array_equal(s.tilde_lower, tl)
    np.testing.assert_array_equal(s.tilde_upper, tu)
    np.testing.assert_array_equal(s.bar_lower, bl)
    np.testing.assert_array_equal(s.bar_upper, bu)
    np.testing.assert_array_equal(s.lower, np.maximum.reduce([tl, bl, np.full_like(tl, -rho_i)]))
    np.testing.assert_array_equal(s.upper, np.minimum.reduce([tu, bu, np.full_like(tu, rho_i)]))
    assert np.all(s.nonempty_rows)
    # a point of U' along direction d_u (U' is convex and contains 0)
    t_max = _max_step(s.lower, s.upper, F @ d_u)
    u = s_u * t_max * d_u
    a_next = alpha * a_d + beta * eta + c * u
    eta_next = alpha * eta + oa * u
    assert bool(P.contains(a_next, rho_next, tol=1e-9))
    assert bool(P.contains(eta_next, rho_next, tol=1e-9))
    assert bool(P.contains(u, rho_i, tol=1e-9))
    # just beyond the boundary of U' one of the three memberships is lost
    u_out = 1.01 * t_max * d_u
    a_out = alpha * a_d + beta * eta + c * u_out
    e_out = alpha * eta + oa * u_out
    worst = max(
        float(P.gauge(a_out)) / rho_next,
        float(P.gauge(e_out)) / rho_next,
        float(P.gauge(u_out)) / rho_i,
    )
    assert worst > 1.0 + 1e-12


def test_input_set_bounds_broadcast_over_batches():
    P = dodecahedron()
    rng = np.random.default_rng(3)
    a_d = rng.normal(size=(4, 3))
    eta = rng.normal(size=(4, 3))
    rho_now = np.array([1.0, 2.0, 3.0, 4.0])
    rho_next = np.array([1.5, 2.5, 2.0, 4.5])
    s = input_set_bounds(P.rows, a_d, eta, rho_now, rho_next, 0.5)
    assert s.lower.shape == (4, 6)
    for i in range(4):
        si = input_set_bounds(P.rows, a_d[i], eta[i], rho_now[i], rho_next[i], 0.5)
        np.testing.assert_allclose(s.lower[i], si.lower, rtol=1e-15)
        np.testing.assert_allclose(s.upper[i], si.upper, rtol=1e-15)


# -------------------------------------------------------------------- Theorem 2
@pytest.mark.parametrize("name", NAMES)
@given(data=st.data(), rho_i=radii, r=ratios_r, factor=st.floats(1.0 + 1e-6, 3.0))
@settings(derandomize=True, deadline=None, max_examples=50)
def test_theorem2_zero_is_admissible_under_the_hgamma_condition(name, data, rho_i, r, factor):
    P = POLYTOPES[name]
    F = P.rows
    alpha, beta, oa, c = coeffs(r)
    rho_next = factor * (alpha + beta) * rho_i  # rho(k+1) > (alpha+beta) rho(k)
    assert hgamma_condition([rho_i, rho_next], r).holds
    a_d = data.draw(state_in(P, rho_i), label="a_d")
    eta = data.draw(state_in(P, rho_i), label="eta")
    s = input_set_bounds(F, a_d, eta, rho_i, rho_next, r)
    assert np.all(s.lower < 0.0) and np.all(s.upper > 0.0)
    assert np.all(s.tilde_lower < 0) and np.all(s.tilde_upper > 0)
    assert np.all(s.bar_lower < 0) and np.all(s.bar_upper > 0)
    # and u = 0 really keeps everything inside (eqs. ad/eta dynamics)
    assert bool(P.contains(alpha * a_d + beta * eta, rho_next, tol=1e-12))
    assert bool(P.contains(alpha * eta, rho_next, tol=1e-12))


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("r,shrink", [(0.5, 0.8), (0.1, 0.99), (2.0, 0.5)])
def test_theorem2_falsified_when_the_hgamma_condition_fails(name, r, shrink):
    """With rho_next < (alpha+beta) rho_i hypothesis finds a_d, eta in rho_i P with 0 not in U'."""
    P = POLYTOPES[name]
    F = P.rows
    rho_i = 2.0
    alpha, beta, oa, c = coeffs(r)
    rho_next = shrink * (alpha + beta) * rho_i
    assert not hgamma_condition([rho_i, rho_next], r).holds

    def zero_not_admissible(states):
        a_d, eta = states
        s = input_set_bounds(F, a_d, eta, rho_i, rho_next, r)
        return bool(np.any(s.lower > 0.0) or np.any(s.upper < 0.0))

    a_d, eta = find(
        st.tuples(state_in(P, rho_i), state_in(P, rho_i)),
        zero_not_admissible,
        settings=settings(
            derandomize=True, deadline=None, max_examples=2000, database=None, phases=[Phase.generate]
        ),
    )
    # a genuine counterexample: admissible states, and u = 0 breaks Lemma 2's target set
    assert bool(P.contains(a_d, rho_i, tol=1e-12)) and bool(P.contains(eta, rho_i, tol=1e-12))
    assert not bool(P.contains(alpha * a_d + beta * eta, rho_next, tol=1e-12)) or not bool(
        P.contains(alpha * eta, rho_next, tol=1e-12)
    )


@pytest.mark.parametrize("name", NAMES)
def test_theorem2_worst_case_state_makes_U_prime_empty(name):
    """a_d = eta = rho_i v_j (v_j maximising row j) and a deep drop of rho: no u at all."""
    P = POLYTOPES[name]
    F = P.rows
    r, rho_i = 0.1, 1.0
    alpha, beta, _, _ = coeffs(r)
    rho_next = 0.5 * rho_i  # < (2(alpha+beta) - 1) rho_i, so tilde_upper_j < -rho_i
    assert rho_next < (2 * (alpha + beta) - 1) * rho_i
    for j in range(F.shape[0]):
        v = support_vertex(name, j)
        s = input_set_bounds(F, rho_i * v, rho_i * v, rho_i, rho_next, r)
        assert s.tilde_upper[j] < -rho_i
        assert not s.nonempty_rows[j]  # lower_j > upper_j: no u satisfies row j


# -------------------------------------------------------------------- Lemma 4
@given(rho=st.lists(st.floats(0.01, 50.0), min_size=2, max_size=30), r=st.floats(0.01, 4.0))
@settings(derandomize=True, deadline=None, max_examples=80)
def test_rho_star_equals_the_papers_formulas(rho, r):
    res = rho_star(rho, r)
    rho = np.array(rho)
    alpha, beta, oa, oab = coeffs(r)
    tilde = (rho[1:] - (alpha + beta) * rho[:-1]) / oab
    bar = (rho[1:] - alpha * rho[:-1]) / oa
    scale = float(np.max(np.abs(tilde)))
    assert res.rho_tilde_plus_min == pytest.approx(float(np.min(tilde)), rel=1e-9, abs=1e-12 * scale)
    assert res.rho_bar_plus_min == pytest.approx(float(np.min(bar)), rel=1e-12, abs=1e-12)
    assert res.rho_min == float(np.min(rho))
    assert res.rho_star == min(res.rho_tilde_plus_min, res.rho_bar_plus_min, res.rho_min)
    assert getattr(res, res.binding) == res.rho_star
    assert res.k_tilde == int(np.argmin(rho[1:] - (alpha + beta) * rho[:-1]))
    assert res.k_bar == int(np.argmin(rho[1:] - alpha * rho[:-1]))
    assert res.k_min == int(np.argmin(rho))


@st.composite
def rho_sequences(draw, satisfy=True):
    """rho(k+1) = q_k rho(k), q_k = bound (1 +- eps_k): the h/gamma condition by construction."""
    r = draw(st.floats(0.05, 2.0), label="r")
    bound = math.exp(-r) * (1.0 + r)
    n = draw(st.integers(2, 25), label="n")
    rho0 = draw(st.floats(0.5, 10.0), label="rho0")
    eps = draw(st.lists(st.floats(1e-6, 0.5), min_size=n - 1, max_size=n - 1), label="eps")
    if satisfy:
        signs = [1.0] * (n - 1)
    else:
        signs = draw(st.lists(st.sampled_from([-1.0, 1.0]), min_size=n - 1, max_size=n - 1), label="signs")
    rho = [rho0]
    for e, sg in zip(eps, signs):
        rho.append(rho[-1] * bound * (1.0 + sg * e))
    return np.array(rho), r


@given(seq=rho_sequences(satisfy=False))
@settings(derandomize=True, deadline=None, max_examples=80)
def test_rho_star_positive_iff_hgamma_condition(seq):
    rho, r = seq
    res = rho_star(rho, r)
    assert (res.rho_star > 0) == hgamma_condition(rho, r).holds
    # the bar term never binds alone: rho_bar_plus_min >= min(tilde, rho_min)
    lowest = min(res.rho_tilde_plus_min, res.rho_min)
    assert res.rho_bar_plus_min >= lowest - 1e-12 * abs(lowest)


@pytest.mark.parametrize("name", NAMES)
@given(seq=rho_sequences(), data=st.data(), d_u=directions, s_u=unit_scale)
@settings(derandomize=True, deadline=None, max_examples=40)
def test_lemma4_time_invariant_set_inside_every_U_prime(name, seq, data, d_u, s_u):
    P = POLYTOPES[name]
    F = P.rows
    rho, r = seq
    res = rho_star(rho, r)
    assert res.rho_star > 0
    k = data.draw(st.integers(0, rho.size - 2), label="k")
    a_d = data.draw(state_in(P, rho[k]), label="a_d")
    eta = data.draw(state_in(P, rho[k]), label="eta")
    s = input_set_bounds(F, a_d, eta, rho[k], rho[k + 1], r)
    tol = 1e-9 * max(1.0, float(np.max(np.abs(s.tilde_upper))))
    # rho* P inside U': its support in every row direction is rho* (each row is a facet of P)
    assert np.all(s.upper >= res.rho_star - tol)
    assert np.all(s.lower <= -res.rho_star + tol)
    u = s_u * scaled_into(P, res.rho_star, d_u)
    Fu = F @ u
    assert np.all(s.lower <= Fu + tol) and np.all(Fu <= s.upper + tol)


def _worst_upper(name, rho, r, k, j):
    """upper_j of U'_k for the worst admissible state a_d = eta = rho_k v_j."""
    v = support_vertex(name, j)
    s = input_set_bounds(POLYTOPES[name].rows, rho[k] * v, rho[k] * v, rho[k], rho[k + 1], r)
    return s.upper[j]


@pytest.mark.parametrize("name", NAMES)
@given(seq=rho_sequences())
@settings(derandomize=True, deadline=None, max_examples=30)
def test_lemma4_rho_star_is_tight(name, seq):
    """min over k of the worst-case upper bound is rho*: no larger constant radius works."""
    rho, r = seq
    res = rho_star(rho, r)
    F = POLYTOPES[name].rows
    worst = min(_worst_upper(name, rho, r, k, j) for k in range(rho.size - 1) for j in range(F.shape[0]))
    assert worst == pytest.approx(res.rho_star, rel=1e-9)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("kind", ["decreasing", "increasing"])
def test_lemma4_falsified_for_a_larger_radius_at_the_binding_k(name, kind):
    r = 0.5
    bound = math.exp(-r) * (1.0 + r)
    if kind == "decreasing":
        q = [1.0, 0.97, bound * 1.02, 0.99, 1.0]  # steepest admissible drop at k = 2
        expected_binding, expected_k = "rho_tilde_plus_min", 2
    else:
        q = [1.05, 1.1, 1.01, 1.2]  # rho grows, so rho_min = rho(0) binds
        expected_binding, expected_k = "rho_min", 0
    rho = [3.0]
    for x in q:
        rho.append(rho[-1] * x)
    rho = np.array(rho)
    assert hgamma_condition(rho, r).holds
    res = rho_star(rho, r)
    assert res.binding == expected_binding
    k = res.k_tilde if kind == "decreasing" else res.k_min
    assert k == expected_k
    P = POLYTOPES[name]
    F = P.rows
    for j in range(F.shape[0]):
        v = support_vertex(name, j)
        a_d = eta = rho[k] * v  # admissible: on the boundary of rho_k P
        assert bool(P.contains(a_d, rho[k], tol=1e-12))
        s = input_set_bounds(F, a_d, eta, rho[k], rho[k + 1], r)
        assert s.upper[j] == pytest.approx(res.rho_star, rel=1e-9)  # rho* is attained here
        u = 1.5 * res.rho_star * v  # a point of (1.5 rho*) P ...
        assert bool(P.contains(u, 1.5 * res.rho_star, tol=1e-12))
        assert F[j] @ u > s.upper[j] + 0.4 * res.rho_star  # ... outside U'_k


# -------------------------------------------------------------------- errors
@pytest.mark.parametrize("F", [np.ones((6, 2)), np.ones(3), np.ones((2, 3, 3)), np.ones((6, 4))])
def test_bad_F_shapes(F):
    with pytest.raises(DimensionError, match="F"):
        lemma2_bounds(F, np.zeros(3), np.zeros(3), 1.0, 0.5)
    with pytest.raises(DimensionError, match="F"):
        lemma3_bounds(F, np.zeros(3), 1.0, 0.5)
    with pytest.raises(DimensionError, match="F"):
        input_set_bounds(F, np.zeros(3), np.zeros(3), 1.0, 1.0, 0.5)


def test_bad_state_shapes():
    F = dodecahedron().rows
    with pytest.raises(DimensionError, match="a_d"):
        lemma2_bounds(F, np.zeros(2), np.zeros(3), 1.0, 0.5)
    with pytest.raises(DimensionError, match="eta"):
        lemma2_bounds(F, np.zeros(3), np.zeros(4), 1.0, 0.5)
    with pytest.raises(DimensionError, match="eta"):
        lemma3_bounds(F, np.zeros((5, 2)), 1.0, 0.5)
    with pytest.raises(DimensionError, match="a_d"):
        input_set_bounds(F, np.zeros((2, 4)), np.zeros(3), 1.0, 1.0, 0.5)
    with pytest.raises(NonFiniteError, match="a_d"):
        lemma2_bounds(F, [np.nan, 0.0, 0.0], np.zeros(3), 1.0, 0.5)


@pytest.mark.parametrize("r", [0.0, -0.5])
def test_non_positive_h_over_gamma(r):
    F = dodecahedron().rows
    with pytest.raises(InvalidParameterError, match="h_over_gamma"):
        coefficients(r)
    with pytest.raises(InvalidParameterError, match="h_over_gamma"):
        lemma2_bounds(F, np.zeros(3), np.zeros(3), 1.0, r)
    with pytest.raises(InvalidParameterError, match="h_over_gamma"):
        lemma3_bounds(F, np.zeros(3), 1.0, r)
    with pytest.raises(InvalidParameterError, match="h_over_gamma"):
        input_set_bounds(F, np.zeros(3), np.zeros(3), 1.0, 1.0, r)
    with pytest.raises(InvalidParameterError, match="h_over_gamma"):
        rho_star([1.0, 1.0], r)


@pytest.mark.parametrize("rho_k", [[1.0], 1.0, [], [[1.0, 2.0]]])
def test_rho_star_needs_a_sequence_of_two(rho_k):
    with pytest.raises(InvalidParameterError, match="rho_k"):
        rho_star(rho_k, 0.5)
