"""Tests of mpccert.model, checked against definitions and the paper's claims.

References: eqs. (Main outerloop dynamics), (DT system dynamics), (ad dynamics),
(eta dynamics) and eq. (a(t) coupled) of Appendix A of the paper.  The state is
in block order x = [p~(0:3) v~(3:6) a_d(6:9) eta(9:12)]; axis a of the paper's
per-axis 4-state model [p, v, a_d, eta] sits at indices a, 3+a, 6+a, 9+a.
"""

from __future__ import annotations

import functools
import math
import re

import control
import mpmath
import numpy as np
import pytest
import scipy.integrate
import sympy
from hypothesis import given, settings
from hypothesis import strategies as st

from mpccert.errors import (
    DimensionError,
    InvalidParameterError,
    MpcCertError,
    NonFiniteError,
)
from mpccert.model import OuterLoopModel, discrete_coefficients, filter_coefficients, hgamma_bound

PAPER_DRAG = (0.26, 0.28, 0.42)
PAPER = OuterLoopModel(drag=PAPER_DRAG, gamma=0.1, h=0.05)

SETTINGS = settings(derandomize=True, deadline=None, max_examples=30)


def axis_indices(a: int) -> list[int]:
    """Block-order indices of the per-axis states [p, v, a_d, eta] of axis a."""
    return [a, 3 + a, 6 + a, 9 + a]


# --------------------------------------------------------------------------
# strategies (constructive: every drawn value is a valid physical model)
# --------------------------------------------------------------------------

drag_values = st.floats(0.05, 2.0, allow_nan=False, allow_infinity=False)
gammas = st.floats(0.01, 1.0, allow_nan=False, allow_infinity=False)
periods = st.floats(0.001, 0.2, allow_nan=False, allow_infinity=False)


@st.composite
def physical_models(draw) -> OuterLoopModel:
    drag = tuple(draw(drag_values) for _ in range(3))
    return OuterLoopModel(drag=drag, gamma=draw(gammas), h=draw(periods))


@st.composite
def non_resonant_parameters(draw) -> tuple[tuple[float, float, float], float, float]:
    """(drag, gamma, h) with every |d_i*gamma - 1| >= 0.1.

    The generic symbolic exponential divides by (d*gamma - 1); the resonant
    case d*gamma = 1 has its own test below.  d is drawn from the part of
    [0.05, 2] below 0.9/gamma or, when non-empty, above 1.1/gamma.
    """
    gamma = draw(gammas)
    drag = []
    for _ in range(3):
        low = st.floats(0.05, min(2.0, 0.9 / gamma))
        if 1.1 / gamma < 2.0:
            choice = st.one_of(low, st.floats(max(0.05, 1.1 / gamma), 2.0))
        else:
            choice = low
        drag.append(draw(choice))
    return tuple(drag), gamma, draw(periods)


vectors3 = st.lists(
    st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False), min_size=3, max_size=3
).map(np.array)
vectors12 = st.lists(
    st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False), min_size=12, max_size=12
).map(np.array)


# --------------------------------------------------------------------------
# the continuous model, eq. (Main outerloop dynamics)
# --------------------------------------------------------------------------


def paper_continuous(drag, gamma):
    """A, B written directly from eq. (Main outerloop dynamics), block order."""
    A = np.zeros((12, 12))
    B = np.zeros((12, 3))
    for a in range(3):
        p, v, ad, eta = axis_indices(a)
        A[p, v] = 1.0  # p~' = v~
        A[v, v] = -drag[a]  # v~' = -D v~ + a_d
        A[v, ad] = 1.0
        A[ad, ad] = -1.0 / gamma  # a_d' = -(a_d - eta)/gamma
        A[ad, eta] = 1.0 / gamma
        A[eta, eta] = -1.0 / gamma  # eta' = -(eta - s)/gamma
        B[eta, a] = 1.0 / gamma
    return A, B


@SETTINGS
@given(physical_models())
def test_continuous_matrices_are_the_paper_equations(m):
    A, B = paper_continuous(m.drag, m.gamma)
    np.testing.assert_allclose(m.A, A, rtol=1e-15, atol=0)
    np.testing.assert_allclose(m.B, B, rtol=1e-15, atol=0)


# --------------------------------------------------------------------------
# A_d, B_d against python-control's ZOH discretisation
# --------------------------------------------------------------------------


def c2d_matrices(m: OuterLoopModel):
    sys = control.ss(m.A, m.B, np.eye(12), np.zeros((12, 3)))
    sysd = control.c2d(sys, m.h, method="zoh")
    return np.asarray(sysd.A), np.asarray(sysd.B)


def test_paper_model_matches_python_control_c2d():
    A, B = paper_continuous(PAPER_DRAG, 0.1)
    sysd = control.c2d(control.ss(A, B, np.eye(12), np.zeros((12, 3))), 0.05, method="zoh")
    np.testing.assert_allclose(PAPER.A_d, sysd.A, rtol=0, atol=1e-12)
    np.testing.assert_allclose(PAPER.B_d, sysd.B, rtol=0, atol=1e-12)


@SETTINGS
@given(physical_models())
def test_random_model_matches_python_control_c2d(m):
    # c2d is fed the matrices of the paper's equations, not the model's own A, B.
    A, B = paper_continuous(m.drag, m.gamma)
    sysd = control.c2d(control.ss(A, B, np.eye(12), np.zeros((12, 3))), m.h, method="zoh")
    np.testing.assert_allclose(m.A_d, sysd.A, rtol=0, atol=1e-12)
    np.testing.assert_allclose(m.B_d, sysd.B, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------
# A_d, B_d against a closed form derived with sympy
# --------------------------------------------------------------------------

_d, _g, _h = sympy.symbols("d gamma h", positive=True)


def _augmented(d, g):
    """The 5x5 augmented per-axis matrix [[A, B], [0, 0]] in [p, v, a_d, eta, s]."""
    return sympy.Matrix(
        [
            [0, 1, 0, 0, 0],
            [0, -d, 1, 0, 0],
            [0, 0, -1 / g, 1 / g, 0],
            [0, 0, 0, -1 / g, 1 / g],
            [0, 0, 0, 0, 0],
        ]
    )


@functools.lru_cache(maxsize=None)
def generic_closed_form():
    """exp([[A, B], [0, 0]] h) per axis, symbolic in d, gamma, h (d*gamma != 1)."""
    E = (_augmented(_d, _g) * _h).exp()
    return sympy.lambdify((_d, _g, _h), E, modules="mpmath")


@functools.lru_cache(maxsize=None)
def resonant_closed_form():
    """The same exponential with d = 1/gamma substituted before exponentiating."""
    E = (_augmented(1 / _g, _g) * _h).exp()
    return sympy.lambdify((_g, _h), E, modules="mpmath")


def _to_float(E) -> np.ndarray:
    return np.array(E.tolist(), dtype=np.float64)


def assert_matches_per_axis(m: OuterLoopModel, per_axis: list[np.ndarray]) -> None:
    for a in range(3):
        idx = axis_indices(a)
        E = per_axis[a]
        assert E.shape == (5, 5)
        np.testing.assert_allclose(m.A_d[np.ix_(idx, idx)], E[:4, :4], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(m.B_d[idx, a], E[:4, 4], rtol=1e-12, atol=1e-14)
        # The last row of the augmented exponential is [0 0 0 0 1]: sanity of the form.
        np.testing.assert_allclose(E[4], [0, 0, 0, 0, 1], atol=1e-30)
        for b in range(3):
            if b != a:
                # the axes are decoupled: no cross-axis entries at all
                assert np.all(m.A_d[np.ix_(idx, axis_indices(b))] == 0.0)
                assert np.all(m.B_d[idx, b] == 0.0)


@settings(derandomize=True, deadline=None, max_examples=25)
@given(non_resonant_parameters())
def test_discretisation_matches_sympy_closed_form(params):
    drag, gamma, h = params
    m = OuterLoopModel(drag=drag, gamma=gamma, h=h)
    f = generic_closed_form()
    with mpmath.workdps(40):  # the closed form cancels; evaluate it exactly enough
        per_axis = [
            _to_float(f(mpmath.mpf(drag[a]), mpmath.mpf(gamma), mpmath.mpf(h))) for a in range(3)
        ]
    assert_matches_per_axis(m, per_axis)


def test_paper_discretisation_matches_sympy_closed_form():
    f = generic_closed_form()
    with mpmath.workdps(40):
        per_axis = [
            _to_float(f(mpmath.mpf(PAPER_DRAG[a]), mpmath.mpf(0.1), mpmath.mpf(0.05)))
            for a in range(3)
        ]
    assert_matches_per_axis(PAPER, per_axis)


@pytest.mark.parametrize("gamma, h", [(0.5, 0.05), (1.0, 0.2), (0.1, 0.001)])
def test_discretisation_at_resonance_matches_sympy(gamma, h):
    # d_i * gamma = 1 for every axis: the generic formula is 0/0 here.
    drag = (1.0 / gamma,) * 3
    m = OuterLoopModel(drag=drag, gamma=gamma, h=h)
    f = resonant_closed_form()
    with mpmath.workdps(40):
        E = _to_float(f(mpmath.mpf(gamma), mpmath.mpf(h)))
    assert_matches_per_axis(m, [E, E, E])


# --------------------------------------------------------------------------
# the filter rows, eqs. (ad dynamics), (eta dynamics), and the claims on alpha, beta
# --------------------------------------------------------------------------


def check_filter_rows(m: OuterLoopModel) -> None:
    r = m.h / m.gamma
    alpha = math.exp(-r)
    beta = r * math.exp(-r)
    eye = np.eye(3)
    assert m.alpha == pytest.approx(alpha, rel=1e-14, abs=0)
    assert m.beta == pytest.approx(beta, rel=1e-14, abs=0)
    np.testing.assert_allclose(m.A_d[6:9, 6:9], alpha * eye, rtol=0, atol=1e-13)
    np.testing.assert_allclose(m.A_d[6:9, 9:12], beta * eye, rtol=0, atol=1e-13)
    np.testing.assert_allclose(m.B_d[6:9], (1 - alpha - beta) * eye, rtol=0, atol=1e-13)
    np.testing.assert_allclose(m.A_d[9:12, 9:12], alpha * eye, rtol=0, atol=1e-13)
    np.testing.assert_allclose(m.A_d[9:12, 6:9], 0 * eye, rtol=0, atol=0)
    np.testing.assert_allclose(m.B_d[9:12], (1 - alpha) * eye, rtol=0, atol=1e-13)
    # the filter is not driven by position or velocity
    assert np.all(m.A_d[6:12, 0:6] == 0.0)
    # stable forms of the coefficients agree with the definitions
    assert m.one_minus_alpha == pytest.approx(-math.expm1(-r), rel=1e-14, abs=0)
    assert m.one_minus_alpha_beta == pytest.approx(_exact_one_minus(r), rel=1e-10, abs=0)
    assert m.h_over_gamma == pytest.approx(r, rel=1e-15, abs=0)


def test_paper_filter_rows():
    check_filter_rows(PAPER)
    # the paper's numbers: h/gamma = 1/2
    assert PAPER.alpha == pytest.approx(math.exp(-0.5), rel=1e-15, abs=0)
    assert PAPER.beta == pytest.approx(0.5 * math.exp(-0.5), rel=1e-15, abs=0)


@SETTINGS
@given(physical_models())
def test_random_filter_rows(m):
    check_filter_rows(m)


@SETTINGS
@given(st.floats(1e-6, 50.0))
def test_alpha_beta_claims(r):
    # the paper: 0 < alpha <= 1, 0 < beta <= e^{-1}, 0 < alpha + beta <= 1
    m = OuterLoopModel(drag=PAPER_DRAG, gamma=1.0, h=r)
    eps = np.finfo(float).eps
    assert 0 < m.alpha <= 1
    assert 0 < m.beta <= math.exp(-1) * (1 + eps)
    assert 0 < m.alpha + m.beta <= 1 + 2 * eps
    assert m.one_minus_alpha > 0
    assert m.one_minus_alpha_beta > 0
    alpha, beta, rest = filter_coefficients(r, 1.0)
    assert 0 < alpha <= 1 and 0 < beta <= math.exp(-1) * (1 + eps) and rest > 0


def test_beta_bound_is_attained_at_h_equal_gamma():
    # beta(r) = r e^{-r} has its maximum e^{-1} at r = 1: the bound is sharp.
    m = OuterLoopModel(drag=PAPER_DRAG, gamma=0.1, h=0.1)
    assert m.beta == pytest.approx(math.exp(-1), rel=1e-15, abs=0)
    for r in (0.9, 1.1):
        assert OuterLoopModel(drag=PAPER_DRAG, gamma=1.0, h=r).beta < m.beta


# --------------------------------------------------------------------------
# the inter-sample formula, eq. (a(t) coupled)
# --------------------------------------------------------------------------


def filter_ode(gamma, u):
    def rhs(_t, y):
        a, eta = y[:3], y[3:]
        return np.concatenate([-(a - eta) / gamma, -(eta - u) / gamma])

    return rhs


@SETTINGS
@given(physical_models(), vectors3, vectors3, vectors3)
def test_acceleration_between_samples_matches_ode(m, a_d, eta, u):
    taus = np.linspace(0.0, m.h, 7)
    sol = scipy.integrate.solve_ivp(
        filter_ode(m.gamma, u),
        (0.0, m.h),
        np.concatenate([a_d, eta]),
        method="DOP853",
        t_eval=taus,
        rtol=1e-12,
        atol=1e-12,
    )
    assert sol.success
    got = m.acceleration_between_samples(a_d, eta, u, taus)
    assert got.shape == (7, 3)
    np.testing.assert_allclose(got, sol.y[:3].T, rtol=1e-9, atol=1e-9)
    # tau = 0 is the sample itself
    np.testing.assert_allclose(got[0], a_d, rtol=0, atol=1e-15)


@SETTINGS
@given(physical_models(), vectors12, vectors3)
def test_acceleration_at_full_period_equals_next_sample(m, x, u):
    got = m.acceleration_between_samples(x[6:9], x[9:12], u, m.h)
    assert got.shape == (1, 3)
    expected = m.A_d[6:9] @ x + m.B_d[6:9] @ u
    np.testing.assert_allclose(got[0], expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(got[0], m.step(x, u)[6:9], rtol=1e-12, atol=1e-12)


def test_acceleration_between_samples_scalar_tau():
    got = PAPER.acceleration_between_samples([1, 2, 3], [0, 0, 0], [0, 0, 0], 0.02)
    assert got.shape == (1, 3)
    np.testing.assert_allclose(got[0], math.exp(-0.2) * np.array([1, 2, 3]), rtol=1e-15)


def _exact_one_minus(r: float) -> float:
    with mpmath.workdps(50):
        R = mpmath.mpf(r)
        return float(1 - mpmath.exp(-R) - R * mpmath.exp(-R))


def test_filter_coefficients_tiny_ratio():
    r = 1e-6
    alpha, beta, rest = filter_coefficients(r, 1.0)
    series = r**2 / 2 - r**3 / 3  # next term r^4/8: relative 2.5e-13
    assert alpha == pytest.approx(math.exp(-r), rel=1e-15, abs=0)
    assert beta == pytest.approx(r * math.exp(-r), rel=1e-15, abs=0)
    # far better than the naive 1 - alpha - beta (relative error ~4e-4 here) ...
    naive = 1 - alpha - beta
    assert abs(naive - series) / series > 1e-6
    assert rest == pytest.approx(series, rel=1e-8, abs=0)
    # ... and the gamma scaling is the ratio tau/gamma
    np.testing.assert_allclose(filter_coefficients(2e-6, 2.0), (alpha, beta, rest), rtol=1e-15)


@pytest.mark.parametrize("r", [1e-6, 1e-8])
def test_filter_coefficients_tiny_ratio_full_precision(r):
    _, _, rest = filter_coefficients(r, 1.0)
    assert rest == pytest.approx(_exact_one_minus(r), rel=1e-12, abs=0)


@pytest.mark.parametrize("r", [1e-3, 0.1, 0.5, 1.0, 5.0])
def test_filter_coefficients_against_exact(r):
    alpha, beta, rest = filter_coefficients(r, 1.0)
    assert rest == pytest.approx(_exact_one_minus(r), rel=1e-11, abs=0)
    assert alpha + beta + rest == pytest.approx(1.0, rel=1e-15, abs=0)


# --------------------------------------------------------------------------
# step, eq. (DT system dynamics)
# --------------------------------------------------------------------------


@SETTINGS
@given(physical_models(), vectors12, vectors3)
def test_step_is_linear_map(m, x, u):
    np.testing.assert_allclose(m.step(x, u), m.A_d @ x + m.B_d @ u, rtol=1e-15, atol=1e-15)


@settings(derandomize=True, deadline=None, max_examples=10)
@given(physical_models(), vectors12, vectors3)
def test_step_is_sampled_continuous_flow(m, x, u):
    # x(t_{k+1}) of x' = A x + B s with s held at u over [t_k, t_k + h)
    A, B = paper_continuous(m.drag, m.gamma)
    sol = scipy.integrate.solve_ivp(
        lambda _t, y: A @ y + B @ u, (0.0, m.h), x, method="DOP853", rtol=1e-12, atol=1e-12
    )
    assert sol.success
    np.testing.assert_allclose(m.step(x, u), sol.y[:, -1], rtol=1e-9, atol=1e-9)


def test_model_is_immutable():
    with pytest.raises(ValueError):
        PAPER.A_d[0, 0] = 2.0
    with pytest.raises(AttributeError):
        PAPER.h = 0.1  # type: ignore[misc]


def test_drag_as_diagonal_matrix_equals_vector():
    m = OuterLoopModel(drag=np.diag(PAPER_DRAG), gamma=0.1, h=0.05)
    np.testing.assert_array_equal(m.drag, PAPER_DRAG)
    np.testing.assert_array_equal(m.A_d, PAPER.A_d)
    np.testing.assert_array_equal(m.B_d, PAPER.B_d)


# --------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------

BAD_H = [
    (0.0, InvalidParameterError, r"^h must be > 0"),
    (-0.05, InvalidParameterError, r"^h must be > 0"),
    (float("nan"), NonFiniteError, r"^h must be finite"),
    (float("inf"), NonFiniteError, r"^h must be finite"),
    (-float("inf"), NonFiniteError, r"^h must be finite"),
]


@pytest.mark.parametrize("base", [None, MpcCertError, ValueError])
@pytest.mark.parametrize("h, cls, msg", BAD_H)
def test_bad_h(h, cls, msg, base):
    with pytest.raises(base or cls, match=msg):
        OuterLoopModel(drag=PAPER_DRAG, gamma=0.1, h=h)


@pytest.mark.parametrize("base", [None, MpcCertError, ValueError])
@pytest.mark.parametrize(
    "gamma, cls, msg",
    [
        (0.0, InvalidParameterError, r"^gamma must be > 0"),
        (-1.0, InvalidParameterError, r"^gamma must be > 0"),
        (float("nan"), NonFiniteError, r"^gamma must be finite"),
        (float("inf"), NonFiniteError, r"^gamma must be finite"),
    ],
)
def test_bad_gamma(gamma, cls, msg, base):
    with pytest.raises(base or cls, match=msg):
        OuterLoopModel(drag=PAPER_DRAG, gamma=gamma, h=0.05)


@pytest.mark.parametrize("base", [InvalidParameterError, MpcCertError, ValueError])
@pytest.mark.parametrize("i", [0, 1, 2])
@pytest.mark.parametrize("value", [0.0, -0.26, -0.0])
def test_non_positive_drag_entry(i, value, base):
    drag = list(PAPER_DRAG)
    drag[i] = value
    with pytest.raises(base, match=rf"drag\[{i}\] must be > 0"):
        OuterLoopModel(drag=drag, gamma=0.1, h=0.05)
    # the same entry on the diagonal of a matrix
    with pytest.raises(base, match=rf"drag\[{i}\] must be > 0"):
        OuterLoopModel(drag=np.diag(drag), gamma=0.1, h=0.05)


@pytest.mark.parametrize("base", [NonFiniteError, ValueError])
def test_non_finite_drag(base):
    with pytest.raises(base, match=r"^drag must be finite"):
        OuterLoopModel(drag=[0.26, float("nan"), 0.42], gamma=0.1, h=0.05)


@pytest.mark.parametrize("base", [DimensionError, MpcCertError, ValueError])
@pytest.mark.parametrize(
    "drag, shape",
    [
        ([0.26, 0.28], "(2,)"),
        ([0.26, 0.28, 0.42, 0.5], "(4,)"),
        ([[0.26], [0.28], [0.42]], "(3, 1)"),
        (np.eye(2), "(2, 2)"),
        (0.26, "()"),
    ],
)
def test_drag_of_wrong_shape(drag, shape, base):
    with pytest.raises(base, match=rf"^drag: expected shape .*found {re.escape(shape)}"):
        OuterLoopModel(drag=drag, gamma=0.1, h=0.05)


@pytest.mark.parametrize("base", [InvalidParameterError, MpcCertError, ValueError])
def test_non_diagonal_drag_matrix(base):
    D = np.diag(PAPER_DRAG)
    D[0, 2] = 0.01
    with pytest.raises(base, match=r"^drag must be diagonal"):
        OuterLoopModel(drag=D, gamma=0.1, h=0.05)


@pytest.mark.parametrize("base", [InvalidParameterError, MpcCertError, ValueError])
@pytest.mark.parametrize("tau", [-1e-9, -0.01, 0.05 * (1 + 1e-9), 0.06, [0.0, 0.01, 0.07]])
def test_tau_outside_sample_interval(tau, base):
    with pytest.raises(base, match=r"^tau must lie in \[0, h\]"):
        PAPER.acceleration_between_samples([1, 0, 0], [0, 1, 0], [0, 0, 1], tau)


def test_tau_at_the_ends_is_accepted():
    got = PAPER.acceleration_between_samples([1, 0, 0], [0, 1, 0], [0, 0, 1], [0.0, 0.05])
    assert got.shape == (2, 3)


@pytest.mark.parametrize("base", [DimensionError, ValueError])
def test_tau_of_wrong_shape(base):
    with pytest.raises(base, match=r"^tau: expected shape"):
        PAPER.acceleration_between_samples([1, 0, 0], [0, 1, 0], [0, 0, 1], [[0.0, 0.01]])


@pytest.mark.parametrize("base", [NonFiniteError, ValueError])
def test_tau_nan(base):
    with pytest.raises(base, match=r"^tau must be finite"):
        PAPER.acceleration_between_samples([1, 0, 0], [0, 1, 0], [0, 0, 1], [0.0, float("nan")])


@pytest.mark.parametrize("base", [DimensionError, MpcCertError, ValueError])
@pytest.mark.parametrize("which", ["a_d", "eta", "u"])
def test_acceleration_arguments_of_wrong_shape(which, base):
    args = {"a_d": [1, 0, 0], "eta": [0, 1, 0], "u": [0, 0, 1]}
    args[which] = [1.0, 2.0]
    with pytest.raises(base, match=rf"^{which}: expected shape \(3\) but found \(2,\)"):
        PAPER.acceleration_between_samples(args["a_d"], args["eta"], args["u"], 0.01)


@pytest.mark.parametrize("base", [DimensionError, MpcCertError, ValueError])
@pytest.mark.parametrize(
    "x, u, name, found",
    [
        (np.zeros(11), np.zeros(3), "x", r"\(11,\)"),
        (np.zeros((12, 1)), np.zeros(3), "x", r"\(12, 1\)"),
        (np.zeros(12), np.zeros(4), "u", r"\(4,\)"),
        (np.zeros(12), np.zeros((1, 3)), "u", r"\(1, 3\)"),
    ],
)
def test_step_arguments_of_wrong_shape(x, u, name, found, base):
    with pytest.raises(base, match=rf"^{name}: expected shape .* but found {found}"):
        PAPER.step(x, u)


@pytest.mark.parametrize("base", [NonFiniteError, ValueError])
def test_step_non_finite(base):
    x = np.zeros(12)
    x[4] = float("inf")
    with pytest.raises(base, match=r"^x must be finite"):
        PAPER.step(x, np.zeros(3))
    with pytest.raises(base, match=r"^u must be finite"):
        PAPER.step(np.zeros(12), [0.0, float("nan"), 0.0])


# ------------------------------------------------- one home of alpha, beta and the h/gamma bound
@settings(deadline=None, max_examples=50)
@given(r=st.floats(1e-6, 40.0))
def test_discrete_coefficients_are_the_filter_rows_of_A_d(r):
    """alpha, beta, 1-alpha, 1-alpha-beta against mpmath and against the exact discretisation's filter rows."""
    c = discrete_coefficients(r)
    with mpmath.workdps(40):
        rm = mpmath.mpf(r)
        e = mpmath.exp(-rm)
        exact = (e, rm * e, 1 - e, 1 - e * (1 + rm))
    for got, want in zip(c, exact):
        assert got == pytest.approx(float(want), rel=1e-13, abs=1e-300)
    m = OuterLoopModel(drag=[0.3, 0.3, 0.3], gamma=1.0, h=r)
    assert m.coefficients == c and (m.alpha, m.beta) == (c.alpha, c.beta)
    assert (m.one_minus_alpha, m.one_minus_alpha_beta) == (c.one_minus_alpha, c.one_minus_alpha_beta)
    # eta(k+1) = alpha eta + (1 - alpha) u: the filter block of A_d and B_d
    np.testing.assert_allclose(np.diag(m.A_d[9:12, 9:12]), c.alpha, rtol=1e-12)
    np.testing.assert_allclose(np.diag(m.B_d[9:12]), c.one_minus_alpha, rtol=1e-10)
    np.testing.assert_allclose(np.diag(m.B_d[6:9]), c.one_minus_alpha_beta, rtol=1e-9, atol=1e-300)
    a, b, rest = filter_coefficients(r, 1.0)
    assert (float(a), float(b), float(rest)) == (c.alpha, c.beta, c.one_minus_alpha_beta)


def test_hgamma_bound_is_alpha_plus_beta():
    r = np.array([1e-3, 0.5, 2.0, 30.0])
    np.testing.assert_allclose(hgamma_bound(r), np.exp(-r) * (1 + r), rtol=1e-15)
    assert hgamma_bound(0.5) == pytest.approx(sum(discrete_coefficients(0.5)[:2]), rel=1e-15)
    assert isinstance(hgamma_bound(0.5), float) and hgamma_bound(r).shape == r.shape
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(InvalidParameterError, match="h_over_gamma"):
            hgamma_bound(bad)
    with pytest.raises(InvalidParameterError, match="h_over_gamma"):
        discrete_coefficients(0.0)
