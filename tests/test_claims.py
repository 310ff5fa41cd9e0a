"""One property test per claim of the paper, on the paper's design and on random designs.

Each test names its claim in the docstring.  The properties are the margin
functions of :mod:`mpccert.claims` (one pure function per claim, each
cross-checked against its definition in ``tests/test_audit.py``) evaluated on
examples from the constructive strategies of :mod:`mpccert.strategies`; a
margin is a relative slack, >= 0 when the claim holds.  Where a definition is
short it is also written out here.

Budgets come from the hypothesis profile (``tests/conftest.py``): the
``default`` profile runs 50 examples per test, derandomised;
``--hypothesis-profile=thorough`` runs 2000.  Tests that build a certificate
per example (about 50 ms each) or run the MPC (about 0.1 s per 20-step run)
scale their budget with the profile instead: ``EXPENSIVE`` = 1/4 (at least
10) and ``CLOSED_LOOP`` = 1/25 (at least 3) of the profile's ``max_examples``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from mpccert.claims import (
    ball_margin,
    cube_margin,
    fallback_margin,
    input_set_margin,
    intersample_margin,
    lemma2_margin,
    lemma3_margin,
    lemma4_margin,
    mpc_decrease_margin,
    terminal_decrease_margin,
    theorem1_margin,
)
from mpccert.constraints import coefficients, input_set_bounds, lemma2_bounds, lemma3_bounds, rho_star
from mpccert.strategies import (
    admissible_states,
    certificates,
    outer_loop_models,
    points_in_polytope,
    polytopes,
    rho_sequences,
    scenario_certificates,
    states,
)

# Budgets of the expensive properties, scaled with the loaded profile (read at import,
# after pytest's --hypothesis-profile has been applied).
_BUDGET = settings.default.max_examples
EXPENSIVE = settings(max_examples=max(10, _BUDGET // 4))
CLOSED_LOOP = settings(max_examples=max(3, _BUDGET // 25))

TOL = 1e-9  # relative round-off allowance in the explicit checks below

state_lists = st.lists(states(1e-3, 1e3), min_size=1, max_size=12)
ratios = st.floats(0.005, 20.0)  # h/gamma over the physical ranges of outer_loop_models()


@pytest.fixture(scope="module")
def paper_certs(paper):
    """C-MPC, D-MPC and Baseline certificates of the paper scenario."""
    return scenario_certificates(paper)


# ----------------------------------------------------------------- Lemma 1
@given(model=outer_loop_models(), P=polytopes(), rho=st.floats(1e-2, 1e2), frac=st.floats(1e-6, 1.0), data=st.data())
def test_lemma1_intersample_acceleration_stays_in_the_set(model, P, rho, frac, data):
    """Lemma 1 (Appendix A): for a_d, eta, u in U_0|k = rho P the exact a_d(t) stays in rho P on [t_k, t_k+1].

    Dense t (65 points, both ends) plus one drawn time, at which a_d(t) is also
    computed independently from the matrix exponential of the filter dynamics.
    """
    pts = points_in_polytope(P, rho)
    a_d, eta, u = data.draw(pts, label="a_d"), data.draw(pts, label="eta"), data.draw(pts, label="u")
    tau = frac * model.h
    assert intersample_margin(model, P, rho, a_d, eta, u, tau=[tau]) >= 0.0
    # the Appendix-A formula is the exact solution (sign of the eta term included): the
    # matrix exponential of the filter cascade d/dt (a_d, eta, u) = ((eta - a_d), (u - eta), 0)/gamma
    M = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, 0.0]]) / model.gamma
    exact = (scipy.linalg.expm(tau * M) @ np.stack([a_d, eta, u]))[0]
    np.testing.assert_allclose(model.acceleration_between_samples(a_d, eta, u, tau)[0], exact,
                               rtol=1e-9, atol=1e-12 * rho)
    assert float(P.gauge(exact)) <= rho * (1 + TOL)
    assert float(np.linalg.norm(exact)) <= rho * (1 + TOL)  # hence ||a_d(t)|| <= rho(t): P is inscribed


# ---------------------------------------------------------- Lemmas 2 and 3
def _targets(P, rho_next, data):
    """A target in s * rho_next P with s in [0, 2]: inside for s <= 1, possibly outside above."""
    s = data.draw(st.floats(0.0, 2.0), label="stretch")
    return s * data.draw(points_in_polytope(P, rho_next), label="target")


@given(model=outer_loop_models(), P=polytopes(), rho=st.floats(1e-2, 1e2), rho_next=st.floats(1e-2, 1e2), data=st.data())
def test_lemma2_bounds_are_equivalent_to_the_next_acceleration_in_the_set(model, P, rho, rho_next, data):
    """Lemma 2, eq. (R tilda +-): rho~- <= F u <= rho~+  <=>  a_d(k+1) in rho_i+1|k P (both directions).

    a_d(k+1) comes from the exact x+ = A_d x + B_d u; the two slacks are the same
    number (the map is affine with the factor 1-alpha-beta > 0), so an input
    inside the bounds keeps a_d(k+1) in the set and one outside does not.
    """
    F = P.rows
    a_d = data.draw(points_in_polytope(P, rho), label="a_d")
    eta = data.draw(points_in_polytope(P, rho), label="eta")
    target = _targets(P, rho_next, data)
    c = model.one_minus_alpha_beta
    u = (target - model.alpha * a_d - model.beta * eta) / c
    x = np.zeros(12)
    x[6:9], x[9:12] = a_d, eta
    a_next = (model.A_d @ x + model.B_d @ u)[6:9]
    s_set = rho_next - float(P.gauge(a_next))
    lo, hi = lemma2_bounds(F, a_d, eta, rho_next, model.h_over_gamma)
    s_bounds = c * float(np.min(np.minimum(F @ u - lo, hi - F @ u)))
    scale = rho_next + float(P.gauge(target)) + rho
    assert s_set == pytest.approx(s_bounds, abs=1e-9 * scale)
    if s_bounds > 1e-9 * scale:
        assert s_set > 0  # inside the bounds => a_d(k+1) in U_i+1|k
    if s_set > 1e-9 * scale:
        assert s_bounds > 0  # converse
    if float(P.gauge(target)) <= rho_next:
        assert lemma2_margin(model, P, a_d, eta, u, rho_next) >= -1e-9 * scale / rho_next


@given(model=outer_loop_models(), P=polytopes(), rho=st.floats(1e-2, 1e2), rho_next=st.floats(1e-2, 1e2), data=st.data())
def test_lemma3_bounds_are_equivalent_to_the_next_filter_state_in_the_set(model, P, rho, rho_next, data):
    """Lemma 3, eq. (R bar +-): rho-- <= F u <= rho-+  <=>  eta(k+1) in rho_i+1|k P (both directions)."""
    F = P.rows
    eta = data.draw(points_in_polytope(P, rho), label="eta")
    target = _targets(P, rho_next, data)
    c = model.one_minus_alpha
    u = (target - model.alpha * eta) / c
    x = np.zeros(12)
    x[9:12] = eta
    eta_next = (model.A_d @ x + model.B_d @ u)[9:12]
    s_set = rho_next - float(P.gauge(eta_next))
    lo, hi = lemma3_bounds(F, eta, rho_next, model.h_over_gamma)
    s_bounds = c * float(np.min(np.minimum(F @ u - lo, hi - F @ u)))
    scale = rho_next + float(P.gauge(target)) + rho
    assert s_set == pytest.approx(s_bounds, abs=1e-9 * scale)
    if s_bounds > 1e-9 * scale:
        assert s_set > 0
    if s_set > 1e-9 * scale:
        assert s_bounds > 0
    if float(P.gauge(target)) <= rho_next:
        assert lemma3_margin(model, P, eta, u, rho_next) >= -1e-9 * scale / rho_next


# --------------------------------------------------------------- Theorem 2
@given(r=ratios, P=polytopes(), length=st.integers(2, 6), data=st.data())
def test_theorem2_input_set_is_nonempty_under_the_hgamma_condition(r, P, length, data):
    """Theorem 2: rho(k+1) > e^{-h/gamma}(1+h/gamma) rho(k) => U'_i|k non-empty for a_d, eta in U_i|k.

    Checked with a linear program (the Chebyshev radius of U'), and the proof's
    own witness u = 0 (Appendix D: rho~- < 0 < rho~+, rho-- < 0 < rho-+).
    """
    rho = data.draw(rho_sequences(r, length=length), label="rho")
    i = data.draw(st.integers(0, length - 2), label="i")
    a_d = data.draw(points_in_polytope(P, rho[i]), label="a_d")
    eta = data.draw(points_in_polytope(P, rho[i]), label="eta")
    assert input_set_margin(P, a_d, eta, rho[i], rho[i + 1], r) >= 0.0
    s = input_set_bounds(P.rows, a_d, eta, rho[i], rho[i + 1], r)
    assert np.all(s.lower <= 0.0) and np.all(s.upper >= 0.0)


@given(r=ratios, P=polytopes(), rho_i=st.floats(1e-2, 1e2), data=st.data())
def test_theorem2_holds_with_equality_in_the_hgamma_condition(r, P, rho_i, data):
    """Theorem 2 with rho(k+1) = (alpha+beta) rho(k): u = 0 is still in U'_i|k (the strict '>' is not needed)."""
    alpha, beta, _, _ = coefficients(r)
    rho_next = (alpha + beta) * rho_i
    a_d = data.draw(points_in_polytope(P, rho_i), label="a_d")
    eta = data.draw(points_in_polytope(P, rho_i), label="eta")
    s = input_set_bounds(P.rows, a_d, eta, rho_i, rho_next, r)
    slack = 1e-9 * rho_i / coefficients(r)[3]
    assert np.all(s.lower <= slack) and np.all(s.upper >= -slack)
    assert input_set_margin(P, a_d, eta, rho_i, rho_next, r, rtol=1e-9 / coefficients(r)[3]) >= 0.0


# ----------------------------------------------------------------- Lemma 4
@given(r=ratios, P=polytopes(), length=st.integers(2, 8), data=st.data())
def test_lemma4_time_invariant_set_lies_in_every_input_set(r, P, length, data):
    """Lemma 4, eqs. (R*), (R star bound): U'' = rho* P lies in U'_i|k for a_d, eta in U_i|k, at every k."""
    rho = data.draw(rho_sequences(r, length=length), label="rho")
    rs = rho_star(rho, r).rho_star
    assert rs > 0
    i = data.draw(st.integers(0, length - 2), label="i")
    a_d = data.draw(points_in_polytope(P, rho[i]), label="a_d")
    eta = data.draw(points_in_polytope(P, rho[i]), label="eta")
    assert lemma4_margin(P, a_d, eta, rho[i], rho[i + 1], r, rs) >= 0.0
    # explicitly: every vertex of rho* P satisfies the bounds (R-), (R+)
    s = input_set_bounds(P.rows, a_d, eta, rho[i], rho[i + 1], r)
    FV = (rs * P.vertices) @ P.rows.T
    tol = 1e-9 * rho[i] / coefficients(r)[3]
    assert np.all(FV >= s.lower - tol) and np.all(FV <= s.upper + tol)


@given(data=st.data())
def test_lemma4_on_the_paper_certificate(paper_certs, data):
    """Lemma 4 on the paper's C-MPC, D-MPC and Baseline certificates, at every sample time k."""
    cert = data.draw(paper_certs, label="certificate")
    k, x = data.draw(admissible_states(cert), label="(k, x)")
    assert lemma4_margin(cert.polytope, x[6:9], x[9:12], cert.rho_k[k], cert.rho_k[k + 1],
                         cert.model.h_over_gamma, cert.rho_star) >= 0.0


# --------------------------------------------------------------- Theorem 1
def _W(cert, x, lam=None):
    lam = cert.lam if lam is None else lam
    return float(x @ cert.M_q @ x + lam * (x @ cert.M_c @ x) ** 1.5)


@given(data=st.data(), xs=state_lists)
def test_theorem1_decrease_on_the_paper_certificates(paper_certs, data, xs):
    """Theorem 1: W(A x + B sat(K x)) - W(x) <= -||x||^2 with the computed lambda, ||x|| from 1e-3 to 1e3.

    W = x'M_q x + lambda (x'M_c x)^{3/2}, sat at level u_max; the paper's C-MPC,
    D-MPC and Baseline certificates.
    """
    cert = data.draw(paper_certs, label="certificate")
    for x in xs:
        assert theorem1_margin(cert, x) >= 0.0
        # the definition, written out (cancellation-prone, hence the looser tolerance)
        y = cert.A_d @ x + cert.B_d @ cert.saturated_gain(x)
        lhs = _W(cert, y) - _W(cert, x)
        assert lhs <= -float(x @ x) + 1e-9 * (_W(cert, x) + _W(cert, y))


@given(data=st.data(), factor=st.floats(1.0, 1e3), xs=state_lists)
def test_theorem1_decrease_for_any_saturation_level_above_u_max(paper_certs, data, factor, xs):
    """Theorem 1 at a level >= u_max with the same lambda: L_u * level > 1 still holds, so the theorem
    applies unchanged -- the level enters the decrease only from below (paper note on lambda)."""
    cert = data.draw(paper_certs, label="certificate")
    for x in xs:
        assert theorem1_margin(cert, x, level=factor * cert.u_max) >= 0.0


@EXPENSIVE
@given(cert=certificates(), xs=state_lists)
def test_theorem1_decrease_on_random_certificates(cert, xs):
    """Theorem 1 on certificates of random designs (drag, h, gamma, polytope, weights), every scale of x."""
    for x in xs:
        assert theorem1_margin(cert, x) >= 0.0


@EXPENSIVE
@given(cert=certificates(), frac=st.floats(1e-3, 2.0), level=st.floats(1e-3, 1e3), xs=state_lists)
def test_cubic_term_is_nonincreasing_for_kappa_up_to_twice_its_bound(cert, frac, level, xs):
    """Proof of Theorem 1: (x+)'M_c x+ <= x'M_c x for x+ = Ax + B sat(Kx), K = -kappa B'M_c A, any level,
    whenever kappa lambda_max(B'M_c B) <= 2 -- twice the range eq. (kappa) allows."""
    A, B, M_c = cert.A_d, cert.B_d, cert.M_c
    K = -(frac * cert.kappa_sup) * (B.T @ M_c @ A)
    tol = 1e-10 * float(np.linalg.eigvalsh(M_c)[-1])  # eq. (Mc) holds to round-off, relative to ||M_c||
    for x in xs:
        y = A @ x + B @ np.clip(K @ x, -level, level)
        assert (y - x) @ M_c @ (y + x) <= tol * float(x @ x)


# --------------------------------------------------------------- Theorem 3
@given(data=st.data(), xs=state_lists)
def test_theorem3_terminal_cost_decrease_on_the_paper_certificates(paper_certs, data, xs):
    """Theorem 3 (Appendix F, eq. theta): V(Ax + B sat(Kx)) - V(x) <= -(x'Qx + sat(Kx)'R sat(Kx)), V = Theta W."""
    cert = data.draw(paper_certs, label="certificate")
    for x in xs:
        assert terminal_decrease_margin(cert, x) >= 0.0
        s = cert.saturated_gain(x)
        y = cert.A_d @ x + cert.B_d @ s
        dV = float(cert.terminal_cost(y) - cert.terminal_cost(x))
        assert dV <= -float(x @ cert.Q @ x + s @ cert.R @ s) + 1e-9 * float(cert.terminal_cost(x) + cert.terminal_cost(y))


@EXPENSIVE
@given(cert=certificates(), xs=state_lists)
def test_theorem3_terminal_cost_decrease_on_random_certificates(cert, xs):
    """Theorem 3's terminal-cost decrease on certificates of random designs."""
    for x in xs:
        assert terminal_decrease_margin(cert, x) >= 0.0


@given(data=st.data())
def test_theorem3_saturated_law_is_admissible_on_the_paper_certificates(paper_certs, data):
    """Appendix F: k_f(x) = sat(Kx) lies in U'' and hence in U'_0|k for every state with a_d, eta in U_0|k."""
    cert = data.draw(paper_certs, label="certificate")
    k, x = data.draw(admissible_states(cert), label="(k, x)")
    assert fallback_margin(cert, k, x) >= 0.0
    assert cube_margin(cert.polytope, cert.saturated_gain(x), rho=cert.rho_star) >= 0.0


@EXPENSIVE
@given(cert=certificates(), data=st.data())
def test_theorem3_saturated_law_is_admissible_on_random_certificates(cert, data):
    """Appendix F on certificates of random designs: sat(Kx) in U'_0|k."""
    for _ in range(8):
        k, x = data.draw(admissible_states(cert), label="(k, x)")
        assert fallback_margin(cert, k, x) >= 0.0


@pytest.fixture(scope="module")
def paper_mpc(paper_certificate):
    from mpccert.mpc import TrackingMPC

    return TrackingMPC(paper_certificate, backend="fast")


@CLOSED_LOOP
@given(data=st.data())
def test_theorem3_closed_loop_cost_decreases(paper_mpc, data):
    """Theorem 3 (proof): along closed-loop MPC runs J*(x_k+1) - J*(x_k) <= -stage(x_k, u_k) + 1e-6 J* + 1e-8.

    Paper C-MPC, fast path, 20-step runs from random initial states (||(p~, v~)||
    from 1e-2 to 1e2, a_d and eta in U_0|k0) at random start times k0.  Pairs
    with a solve that did not end optimal are skipped (the value-function
    argument does not apply to the fallback); a run must keep most pairs.
    Budget: 1/25 of the profile, each example is 20 MPC solves.
    """
    cert = paper_mpc.certificate
    k0 = data.draw(st.integers(0, paper_mpc.steps - 20), label="k0")
    x0 = np.empty(12)
    x0[:6] = data.draw(states(1e-2, 1e2, dim=6), label="p~, v~")
    x0[6:9] = data.draw(points_in_polytope(cert.polytope, cert.rho_k[k0]), label="a_d")
    x0[9:12] = data.draw(points_in_polytope(cert.polytope, cert.rho_k[k0]), label="eta")
    margin, skipped = mpc_decrease_margin(paper_mpc, k0, x0, 20)
    assert skipped <= 4
    assert margin >= 0.0


# ---------------------------------------------------------------- polytopes
@given(P=polytopes(), data=st.data())
def test_polytopes_are_inscribed_in_the_unit_ball(P, data):
    """eq. (TV dodecahydron), Remark 1: P lies in the unit ball and touches it (circumradius 1), so rho P
    lies in the ball ||a_d|| <= rho(t) of eq. (TV cons coupled)."""
    norms = np.linalg.norm(P.vertices, axis=1)
    assert np.max(norms) <= 1.0 + TOL
    assert np.max(norms) == pytest.approx(1.0, abs=1e-9)
    u = data.draw(points_in_polytope(P, 1.0), label="u")
    assert ball_margin(P, u) >= 0.0


@given(P=polytopes(), v=st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3))
def test_inscribed_cube_lies_in_the_polytope(P, v):
    """Appendix F, Remark 1: the cube [-c, c]^3, c = 1/max_j ||f_j||_1, lies in P, and no larger cube does.

    Hence u_max = rho* c is the largest componentwise saturation inside U'' = rho* P;
    c <= 1/sqrt(3) (the cube is inside the unit ball) with equality for the dodecahedron.
    """
    c = P.cube_halfwidth
    assert cube_margin(P, c * np.array(v)) >= 0.0
    corners = c * np.array([[a, b, d] for a in (-1, 1) for b in (-1, 1) for d in (-1, 1)], dtype=float)
    assert float(np.max(P.gauge(corners))) == pytest.approx(1.0, abs=1e-12)  # the largest such cube
    assert c <= min(P.inradius, 1.0 / math.sqrt(3.0)) * (1 + TOL)
