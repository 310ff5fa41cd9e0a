"""Every claim's property can fail: break ONE hypothesis and hypothesis finds a counterexample.

Each test breaks one hypothesis of a lemma or theorem (lambda far too small,
M_c violating eq. (Mc), kappa above its bound, the h/gamma condition,
an input outside the Lemma-2/3 bounds, an inadmissible initial state, a
saturation level above u_max, Theta below eq. (theta), a polytope that is not
inscribed) and shows with ``hypothesis.find`` that the *same margin function*
the claim tests and the audit use (``mpccert.claims``) then goes negative.
Each counterexample is re-checked from the definitions and printed with the
prefix ``COUNTEREXAMPLE`` (``pytest -s`` or ``-rP`` shows them).

``find`` stops at the first counterexample and shrinks it; its
``max_examples`` is only a cap on the search, not a test budget.  Searches
that draw a polytope use :data:`FIRST` (no shrinking: shrinking a polytope
rebuilds hulls for seconds and changes nothing that is asserted; the
counterexample is re-checked from the definitions all the same).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
from hypothesis import Phase, find, settings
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
    lyapunov_decrease_margin,
    mpc_decrease_margin,
    terminal_decrease_margin,
    theorem1_margin,
)
from mpccert.certificate import lambda_value
from mpccert.constraints import coefficients
from mpccert.margin import hgamma_condition
from mpccert.model import OuterLoopModel
from mpccert.polytope import Polytope
from mpccert.strategies import (
    admissible_states,
    points_in_polytope,
    polytopes,
    rho_sequences,
    states,
)

SEARCH = settings(max_examples=5000, database=None)
"""Search cap of ``find``; derandomised through the loaded profile."""

FIRST = settings(SEARCH, phases=[Phase.explicit, Phase.reuse, Phase.generate])
"""As :data:`SEARCH`, returning the first counterexample found (not shrunk)."""


def report(name: str, **values) -> None:
    """Print the counterexample found (tests may print; the library does not)."""
    def fmt(v):
        if isinstance(v, np.ndarray):
            return np.array2string(v, precision=6, separator=", ", max_line_width=10_000)
        return repr(v)

    print(f"COUNTEREXAMPLE {name}: " + "; ".join(f"{k} = {fmt(v)}" for k, v in values.items()))


def _W(M_q, M_c, lam, x):
    return float(x @ M_q @ x + lam * (x @ M_c @ x) ** 1.5)


# ------------------------------------------------------------ Theorem 1
def test_theorem1_fails_with_lambda_far_too_small(paper_certificate):
    """Theorem 1 with lambda/100 (eq. lambda eq broken): W no longer decreases by ||x||^2."""
    c = paper_certificate
    lam = c.lam / 100.0
    x = find(states(1e-3, 1e3), lambda x: theorem1_margin(c, x, lam=lam) < 0, settings=SEARCH)
    y = c.A_d @ x + c.B_d @ c.saturated_gain(x)
    excess = _W(c.M_q, c.M_c, lam, y) - _W(c.M_q, c.M_c, lam, x) + float(x @ x)
    assert excess > 0, f"not a counterexample: {x}"
    report("Theorem 1, lambda/100", x=x, norm=float(np.linalg.norm(x)), excess_over_decrease=excess)


def test_theorem1_fails_with_a_tenth_of_lambda(paper_certificate):
    """Theorem 1 with lambda/10 (or the level u_max/10): a directed search (x nearly in ker K,
    ||x|| = 1e7) finds a violation.

    Pins paper note "Theorem 1's lambda is sufficient, about 8x more than needed
    here": random states do not find this one (the violating set is thin), so
    Powell's method minimises the margin over x = n + pinv(K) v, n in ker K.
    The same search with the paper's lambda finds none.
    """
    c = paper_certificate
    null = scipy.linalg.null_space(c.K)
    pinv = np.linalg.pinv(c.K)

    def point(p, scale=1e7):
        n = null @ p[:9]
        return scale * n / np.linalg.norm(n) + pinv @ (p[9:] * c.u_max)

    def search(lam=None, level=None, starts=10):
        rng = np.random.default_rng(0)
        best = (np.inf, None)
        for _ in range(starts):
            p0 = np.r_[rng.normal(size=9), rng.uniform(-3.0, 3.0, 3)]
            res = scipy.optimize.minimize(lambda p: theorem1_margin(c, point(p), lam=lam, level=level), p0,
                                          method="Powell", options={"maxiter": 20000})
            if res.fun < best[0]:
                best = (float(res.fun), point(res.x))
        return best

    m_tenth, x = search(lam=c.lam / 10.0)
    assert m_tenth < 0
    m_level, x_level = search(level=c.u_max / 10.0)  # lambda kept, level lowered: the same failure
    assert m_level < 0
    m_paper, _ = search()
    assert m_paper > 0
    report("Theorem 1, lambda/10 (directed search)", x=x, norm=float(np.linalg.norm(x)),
           margin=m_tenth, margin_with_paper_lambda=m_paper)
    report("Theorem 1, level u_max/10 (directed search)", x=x_level, margin=m_level)


def test_theorem1_fails_when_Mc_violates_eq_Mc(paper_certificate):
    """Theorem 1 with M_c = I, which fails eq. (Mc) (A_d'A_d - I has a positive eigenvalue).

    kappa, K, M_q and lambda are recomputed from M_c = I exactly as the paper
    prescribes; A + BK happens to stay Schur, but the decrease fails.
    """
    c = paper_certificate
    A, B = c.A_d, c.B_d
    M_c = np.eye(12)
    assert np.linalg.eigvalsh(A.T @ A - M_c)[-1] > 0  # eq. (Mc) broken
    kappa = 0.5 / np.linalg.eigvalsh(B.T @ B)[-1]
    K = -kappa * (B.T @ A)
    Acl = A + B @ K
    assert np.max(np.abs(np.linalg.eigvals(Acl))) < 1
    M_q = scipy.linalg.solve_discrete_lyapunov(Acl.T, np.eye(12))
    lam = lambda_value(kappa, c.L_u, A, B, M_q, M_c)
    x = find(states(1e-3, 1e3),
             lambda x: lyapunov_decrease_margin(A, B, K, M_q, M_c, lam, c.u_max, x) < 0, settings=SEARCH)
    y = A @ x + B @ np.clip(K @ x, -c.u_max, c.u_max)
    excess = _W(M_q, M_c, lam, y) - _W(M_q, M_c, lam, x) + float(x @ x)
    assert excess > 0
    report("Theorem 1, M_c = I", x=x, excess_over_decrease=excess)


@pytest.mark.parametrize("factor", [2.05, 2.2])
def test_theorem1_fails_with_kappa_above_twice_its_bound(paper_certificate, factor):
    """Theorem 1 with kappa = factor * kappa_sup, eq. (kappa) broken, M_q and lambda recomputed.

    A_d + B_d K is still Schur here, yet the decrease fails.  (At exactly
    2 kappa_sup no counterexample exists for the cubic term -- see
    test_claims::test_cubic_term_is_nonincreasing_for_kappa_up_to_twice_its_bound.)
    """
    c = paper_certificate
    A, B = c.A_d, c.B_d
    kappa = factor * c.kappa_sup
    assert kappa * np.linalg.eigvalsh(B.T @ c.M_c @ B)[-1] > 1  # eq. (kappa) broken
    K = -kappa * (B.T @ c.M_c @ A)
    radius = float(np.max(np.abs(np.linalg.eigvals(A + B @ K))))
    assert radius < 1
    M_q = scipy.linalg.solve_discrete_lyapunov((A + B @ K).T, np.eye(12))
    lam = lambda_value(kappa, c.L_u, A, B, M_q, c.M_c)
    x = find(states(1e-3, 1e3),
             lambda x: lyapunov_decrease_margin(A, B, K, M_q, c.M_c, lam, c.u_max, x) < 0, settings=SEARCH)
    report(f"Theorem 1, kappa = {factor} kappa_sup", x=x, spectral_radius=radius,
           margin=lyapunov_decrease_margin(A, B, K, M_q, c.M_c, lam, c.u_max, x))


def test_closed_loop_is_not_schur_with_kappa_three_times_its_bound(paper_certificate):
    """kappa = 3 kappa_sup: A_d + B_d K is not Schur (eq. Mq has no solution M_q > 0) and the cubic
    Lyapunov term grows: hypothesis finds x with (x+)'M_c x+ > x'M_c x."""
    c = paper_certificate
    A, B = c.A_d, c.B_d
    K = -3.0 * c.kappa_sup * (B.T @ c.M_c @ A)
    radius = float(np.max(np.abs(np.linalg.eigvals(A + B @ K))))
    assert radius > 1

    def grows(x):
        y = (A + B @ K) @ x
        return float((y - x) @ c.M_c @ (y + x)) > 1e-9 * float(x @ c.M_c @ x)

    x = find(states(1e-3, 1e3), grows, settings=SEARCH)
    report("A + BK with kappa = 3 kappa_sup", x=x, spectral_radius=radius)


# -------------------------------------------------------------- Lemma 1
def test_lemma1_fails_for_an_inadmissible_initial_acceleration():
    """Lemma 1 with a_d(t_k) outside U_0|k (eta and u inside): a_d(t) leaves rho P."""
    model = OuterLoopModel(drag=[0.26, 0.28, 0.42], gamma=0.1, h=0.05)

    @st.composite
    def example(draw):
        P = draw(polytopes(max_vertices=20))
        rho = draw(st.floats(0.1, 10.0))
        stretch = draw(st.floats(1.0, 3.0))
        a_d = stretch * draw(points_in_polytope(P, rho))
        return P, rho, a_d, draw(points_in_polytope(P, rho)), draw(points_in_polytope(P, rho))

    P, rho, a_d, eta, u = find(example(), lambda e: intersample_margin(model, *e) < 0, settings=FIRST)
    assert float(P.gauge(a_d)) > rho
    tau = np.linspace(0.0, model.h, 65)
    gauge = P.gauge(model.acceleration_between_samples(a_d, eta, u, tau))
    assert np.max(gauge) > rho
    report("Lemma 1, a_d(t_k) outside U_0|k", polytope=P.name, rho=rho, a_d=a_d, eta=eta, u=u,
           worst_gauge_over_rho=float(np.max(gauge) / rho), leaves_for_t_in=[float(tau[gauge > rho].min()),
                                                                            float(tau[gauge > rho].max())])


# ---------------------------------------------------------- Lemmas 2, 3
_MODELS = [OuterLoopModel(drag=[0.26, 0.28, 0.42], gamma=0.1, h=0.1 * r) for r in (0.05, 0.5, 1.0, 2.0, 5.0)]
"""Models with h/gamma from 0.05 to 5, built once (the matrix exponential is the slow part)."""


@st.composite
def _outside_target(draw, which):
    P = draw(polytopes(max_vertices=20))
    model = draw(st.sampled_from(_MODELS))
    rho, rho_next = draw(st.floats(0.1, 10.0)), draw(st.floats(0.1, 10.0))
    a_d, eta = draw(points_in_polytope(P, rho)), draw(points_in_polytope(P, rho))
    target = draw(st.floats(1.0, 2.0)) * draw(points_in_polytope(P, rho_next))
    if which == "a_d":
        u = (target - model.alpha * a_d - model.beta * eta) / model.one_minus_alpha_beta
    else:
        u = (target - model.alpha * eta) / model.one_minus_alpha
    return model, P, a_d, eta, u, rho_next


def test_lemma2_fails_for_an_input_outside_the_bounds():
    """Lemma 2 with an input outside [rho~-, rho~+] (a_d, eta in U_i|k): a_d(k+1) leaves U_i+1|k."""
    model, P, a_d, eta, u, rho_next = find(
        _outside_target("a_d"), lambda e: lemma2_margin(*e) < 0, settings=FIRST)
    x = np.zeros(12)
    x[6:9], x[9:12] = a_d, eta
    a_next = (model.A_d @ x + model.B_d @ u)[6:9]
    assert float(P.gauge(a_next)) > rho_next
    report("Lemma 2, input outside the rho~ bounds", polytope=P.name, h_over_gamma=model.h_over_gamma,
           a_d=a_d, eta=eta, u=u, rho_next=rho_next, gauge_of_a_d_next=float(P.gauge(a_next)))


def test_lemma3_fails_for_an_input_outside_the_bounds():
    """Lemma 3 with an input outside [rho--, rho-+]: eta(k+1) leaves U_i+1|k."""
    model, P, a_d, eta, u, rho_next = find(
        _outside_target("eta"), lambda e: lemma3_margin(e[0], e[1], e[3], e[4], e[5]) < 0, settings=FIRST)
    eta_next = model.alpha * eta + model.one_minus_alpha * u
    assert float(P.gauge(eta_next)) > rho_next
    report("Lemma 3, input outside the rho-bar bounds", polytope=P.name, h_over_gamma=model.h_over_gamma,
           eta=eta, u=u, rho_next=rho_next, gauge_of_eta_next=float(P.gauge(eta_next)))


# ------------------------------------------------------------ Theorem 2
def test_theorem2_fails_when_the_hgamma_condition_fails():
    """Theorem 2 with eq. (h/gam cons) violated: some admissible a_d, eta leave U'_i|k empty."""

    @st.composite
    def example(draw):
        r = draw(st.floats(0.05, 1.0))
        P = draw(polytopes(max_vertices=20))
        rho = draw(rho_sequences(r, length=2, satisfy=False))
        return r, P, rho, draw(points_in_polytope(P, rho[0])), draw(points_in_polytope(P, rho[0]))

    r, P, rho, a_d, eta = find(example(), lambda e: input_set_margin(e[1], e[3], e[4], e[2][0], e[2][1], e[0]) < 0,
                               settings=FIRST)
    assert not hgamma_condition(rho, r).holds
    alpha, beta, _, _ = coefficients(r)
    report("Theorem 2, h/gamma condition violated", h_over_gamma=r, polytope=P.name, rho=rho,
           ratio=float(rho[1] / rho[0]), bound=alpha + beta, a_d=a_d, eta=eta,
           chebyshev_radius_over_rho=input_set_margin(P, a_d, eta, rho[0], rho[1], r))


def test_theorem2_fails_for_an_inadmissible_state(paper_certificate):
    """Theorem 2's 'feasible for all x in R^12' needs a_d, eta in U_0|k: with a_d outside, U'_0|k can be empty
    even though the paper's h/gamma condition holds."""
    c = paper_certificate
    assert c.hgamma.holds

    @st.composite
    def example(draw):
        k, x = draw(admissible_states(c))
        x = x.copy()
        x[6:9] *= draw(st.floats(1.0, 10.0))
        return k, x

    def empty(e):
        k, x = e
        return input_set_margin(c.polytope, x[6:9], x[9:12], c.rho_k[k], c.rho_k[k + 1], c.model.h_over_gamma) < 0

    k, x = find(example(), empty, settings=SEARCH)
    assert float(c.polytope.gauge(x[6:9])) > c.rho_k[k]
    report("Theorem 2, a_d outside U_0|k", k=k, a_d=x[6:9], eta=x[9:12], rho_k=float(c.rho_k[k]),
           gauge_of_a_d=float(c.polytope.gauge(x[6:9])))


# ----------------------------------------------------- Lemma 4, Theorem 3
def test_lemma4_fails_with_a_larger_rho_star(paper_certificate):
    """Lemma 4 with rho* replaced by 1.3 rho* (eq. R* broken): the larger U'' leaves some U'_i|k."""
    c = paper_certificate
    big = 1.3 * c.rho_star

    def fails(e):
        k, x = e
        return lemma4_margin(c.polytope, x[6:9], x[9:12], c.rho_k[k], c.rho_k[k + 1], c.model.h_over_gamma, big) < 0

    k, x = find(admissible_states(c), fails, settings=SEARCH)
    report("Lemma 4, 1.3 rho*", k=k, a_d=x[6:9], eta=x[9:12], rho_k=float(c.rho_k[k]), rho_k_next=float(c.rho_k[k + 1]))


def test_saturated_law_leaves_the_input_set_with_a_level_above_u_max(paper_certificate):
    """Theorem 3 / Lemma 4 with the saturation level 2 u_max: sat(Kx) leaves U'_0|k for some admissible x."""
    c = paper_certificate
    level = 2.0 * c.u_max
    k, x = find(admissible_states(c), lambda e: fallback_margin(c, e[0], e[1], level=level) < 0, settings=SEARCH)
    u = np.clip(c.K @ x, -level, level)
    report("Theorem 3 fallback, level 2 u_max", k=k, x=x, sat_Kx=u, gauge_over_rho_k=float(c.polytope.gauge(u) / c.rho_k[k]))


def test_saturation_cube_leaves_U_double_prime_with_a_level_above_u_max(paper_certificate):
    """Appendix F with the cube [-1.05 u_max, 1.05 u_max]^3: it is not inside U'' = rho* P."""
    c = paper_certificate
    cubes = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).map(lambda v: 1.05 * c.u_max * np.array(v))
    u = find(cubes, lambda u: cube_margin(c.polytope, u, rho=c.rho_star) < 0, settings=SEARCH)
    report("saturation cube, level 1.05 u_max", u=u, gauge_over_rho_star=float(c.polytope.gauge(u) / c.rho_star))


def test_terminal_cost_decrease_fails_with_theta_below_eq_theta(paper_certificate):
    """Theorem 3 with Theta/100 (eq. theta broken): V(x+) - V(x) <= -stage fails."""
    c = paper_certificate
    x = find(states(1e-3, 1e3), lambda x: terminal_decrease_margin(c, x, theta=c.theta / 100) < 0, settings=SEARCH)
    report("Theorem 3 terminal decrease, Theta/100", x=x, margin=terminal_decrease_margin(c, x, theta=c.theta / 100))


def test_terminal_cost_decrease_fails_with_a_level_far_below_u_max(paper_certificate):
    """Theorem 3 with sat at 0.01 u_max while lambda keeps L_u = 1.01/u_max (so L_u * level < 1)."""
    c = paper_certificate
    x = find(states(1e-3, 1e3), lambda x: terminal_decrease_margin(c, x, level=0.01 * c.u_max) < 0, settings=SEARCH)
    report("Theorem 3 terminal decrease, level 0.01 u_max", x=x, margin=terminal_decrease_margin(c, x, level=0.01 * c.u_max))


def test_closed_loop_cost_increases_with_theta_below_eq_theta(paper_certificate):
    """Theorem 3 along MPC runs with the terminal weight Theta/100: J* no longer decreases by the stage cost."""
    from mpccert.mpc import TrackingMPC

    bad = dataclasses.replace(paper_certificate, theta=paper_certificate.theta / 100)
    mpc = TrackingMPC(bad, backend="fast")

    @st.composite
    def run(draw):
        k0 = draw(st.integers(0, mpc.steps - 20))
        x0 = np.zeros(12)
        x0[:6] = draw(states(1e-1, 1e2, dim=6))
        return k0, x0

    k0, x0 = find(run(), lambda e: mpc_decrease_margin(mpc, e[0], e[1], 20)[0] < 0,
                  settings=settings(max_examples=30, database=None, phases=["generate"]))
    report("closed loop, Theta/100", k0=k0, x0=x0, margin=mpc_decrease_margin(mpc, k0, x0, 20)[0])


# ------------------------------------------------------------ polytopes
def test_polytope_not_inscribed_is_found():
    """A polytope scaled by 1.1 (rows / 1.1) is not inscribed in the unit ball: points of it leave the ball."""

    @st.composite
    def example(draw):
        P = draw(polytopes(max_vertices=20))
        big = Polytope(P.name + "-x1.1", P.rows / 1.1)
        return big, draw(points_in_polytope(big, 1.0))

    P, u = find(example(), lambda e: ball_margin(e[0], e[1]) < 0, settings=FIRST)
    report("polytope x1.1 not inscribed", polytope=P.name, u=u, norm=float(np.linalg.norm(u)))


def test_cube_larger_than_the_inscribed_cube_is_found():
    """The cube of half-width 1.05 c is not inside P: hypothesis finds a corner outside."""

    @st.composite
    def example(draw):
        P = draw(polytopes(max_vertices=20))
        v = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3)))
        return P, 1.05 * P.cube_halfwidth * v

    P, u = find(example(), lambda e: cube_margin(e[0], e[1]) < 0, settings=FIRST)
    report("cube 1.05 c", polytope=P.name, u=u, gauge=float(P.gauge(u)))
