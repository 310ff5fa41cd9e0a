"""The exact ball ||a_d|| <= rho: one property test per claim, and one falsification test per claim.

Property tests draw from the constructive strategies of
:mod:`mpccert.ball_claims` and :mod:`mpccert.strategies` and assert the
claim's margin (:mod:`mpccert.ball_claims`) is >= 0, with the definition
written out where it is short.  Falsification tests break ONE hypothesis and
show with ``hypothesis.find`` that the same margin then goes negative; each
counterexample is re-checked from the definitions (exactly where possible:
an empty U' is shown by two disjoint balls, ||c_i - c_j|| > r_i + r_j) and
printed with the prefix ``COUNTEREXAMPLE``.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import Phase, find, given, settings
from hypothesis import strategies as st

from mpccert.audit import intersample_margin
from mpccert.ball import (
    Ball,
    ball,
    ball_input_set,
    ball_rho_star,
    ball_saturation_level,
    emptiness_bound,
    is_ball,
    lemma2_ball,
    lemma3_ball,
    origin_bound,
)
from mpccert.ball_claims import (
    admissible_ball_states,
    ball_cube_margin,
    ball_fallback_margin,
    ball_input_set_margin,
    ball_intersample_margin,
    ball_lemma2_margin,
    ball_lemma3_margin,
    ball_lemma4_margin,
    ball_origin_margin,
    ball_state_pairs,
    points_in_ball,
)
from mpccert.constraints import coefficients, rho_star
from mpccert.errors import DimensionError, InvalidParameterError
from mpccert.margin import hgamma_condition
from mpccert.model import OuterLoopModel
from mpccert.polytope import cube, dodecahedron
from mpccert.strategies import outer_loop_models, polytopes, rho_sequences

SEARCH = settings(max_examples=5000, database=None, phases=[Phase.explicit, Phase.generate])
"""Search cap of ``find`` (it stops at the first counterexample; not shrunk, to keep the suite fast)."""

_BUDGET = settings.default.max_examples
CHEAP = settings(max_examples=max(15, _BUDGET // 5))
"""Budget of the property tests: 1/5 of the profile's (20 by default, 400 with ``thorough``)."""

TOL = 1e-9
ratios = st.floats(0.005, 20.0)
_MODELS = [OuterLoopModel(drag=[0.26, 0.28, 0.42], gamma=0.1, h=0.1 * r) for r in (0.05, 0.5, 1.0, 2.0, 5.0)]


def report(name, **values):
    def fmt(v):
        if isinstance(v, np.ndarray):
            return np.array2string(v, precision=6, separator=", ", max_line_width=10_000)
        return repr(v)

    print(f"COUNTEREXAMPLE {name}: " + "; ".join(f"{k} = {fmt(v)}" for k, v in values.items()))


# ------------------------------------------------------------ the set itself
def test_ball_is_the_limit_row_of_the_polytope_table():
    B = ball()
    assert is_ball(B) and not is_ball(dodecahedron())
    assert B.name == "ball" and B.rows_per_set == 0 and B.cones_per_set == 1 and B.facets == math.inf
    assert B.volume_fraction == 1.0 and B.inradius == 1.0 and B.circumradius == 1.0
    assert B.volume == pytest.approx(4 * math.pi / 3, rel=1e-15)
    # the axis-aligned cube: same half-width as the cube's and the dodecahedron's (1/sqrt 3)
    assert B.cube_halfwidth == pytest.approx(cube().cube_halfwidth, rel=1e-15)
    assert B.cube_halfwidth == pytest.approx(dodecahedron().cube_halfwidth, rel=1e-15)
    np.testing.assert_allclose(B.gauge([[3.0, 4.0, 0.0], [0.0, 0.0, -2.0]]), [5.0, 2.0])
    assert list(B.contains([[0.6, 0.0, 0.8], [0.6, 0.1, 0.8]])) == [True, False]
    assert bool(B.contains([0.0, 0.0, 2.0], rho=2.0))


def test_bad_input_is_rejected_with_the_argument_named():
    with pytest.raises(DimensionError, match="u: expected shape"):
        ball().gauge([1.0, 2.0])
    with pytest.raises(InvalidParameterError, match="rho_next must be positive"):
        lemma2_ball([0, 0, 0], [0, 0, 0], -1.0, 0.5)
    with pytest.raises(InvalidParameterError, match="rho_now must be > 0"):
        ball_input_set([0, 0, 0], [0, 0, 0], 0.0, 1.0, 0.5)
    with pytest.raises(DimensionError, match="a_d"):
        ball_input_set([0, 0], [0, 0, 0], 1.0, 1.0, 0.5)
    with pytest.raises(InvalidParameterError, match="rho must be a positive number"):
        points_in_ball(-1.0)


@CHEAP
@given(P=polytopes(), data=st.data())
def test_every_polytope_lies_in_the_ball_so_the_ball_set_contains_the_polytope_set(P, data):
    """rho P subset rho B for every inscribed polytope: the ball loses nothing the polytopes keep."""
    V = P.vertices
    assert np.all(ball().gauge(V) <= 1.0 + TOL)
    assert P.cube_halfwidth <= ball().cube_halfwidth * (1 + TOL)


# ----------------------------------------------------------------- Lemma 1
@CHEAP
@given(model=outer_loop_models(), rho=st.floats(1e-2, 1e2), data=st.data())
def test_lemma1_intersample_acceleration_stays_in_the_ball(model, rho, data):
    """Lemma 1 for the ball: a_d, eta, u in rho B => the exact a_d(t) stays in rho B on [t_k, t_k+1]."""
    pts = points_in_ball(rho)
    a_d, eta, u = data.draw(pts, label="a_d"), data.draw(pts, label="eta"), data.draw(pts, label="u")
    assert ball_intersample_margin(model, rho, a_d, eta, u) >= 0.0
    # the ball plugs into the polytope code's margin (it only asks for a gauge): same number
    assert intersample_margin(model, Ball(), rho, a_d, eta, u) == pytest.approx(
        ball_intersample_margin(model, rho, a_d, eta, u), abs=1e-15)


def test_lemma1_fails_for_an_acceleration_outside_the_ball():
    """Falsification: a_d(t_k) outside rho B (eta, u inside): a_d(t) leaves rho B just after t_k."""
    model = OuterLoopModel(drag=[0.26, 0.28, 0.42], gamma=0.1, h=0.05)

    @st.composite
    def example(draw):
        rho = draw(st.floats(0.1, 10.0))
        a_d = draw(st.floats(1.0, 3.0)) * draw(points_in_ball(rho))
        return rho, a_d, draw(points_in_ball(rho)), draw(points_in_ball(rho))

    rho, a_d, eta, u = find(example(), lambda e: ball_intersample_margin(model, *e) < 0, settings=SEARCH)
    tau = np.linspace(0.0, model.h, 65)
    norms = np.linalg.norm(model.acceleration_between_samples(a_d, eta, u, tau), axis=1)
    assert np.linalg.norm(a_d) > rho and np.max(norms) > rho
    report("ball Lemma 1, a_d(t_k) outside rho B", rho=rho, a_d=a_d, eta=eta, u=u,
           worst_norm_over_rho=float(np.max(norms) / rho))


# ---------------------------------------------------------- Lemmas 2 and 3
@CHEAP
@given(model=outer_loop_models(), rho=st.floats(1e-2, 1e2), rho_next=st.floats(1e-2, 1e2),
       stretch=st.floats(0.0, 2.0), data=st.data())
def test_lemma2_ball_is_exactly_the_inputs_that_keep_the_acceleration_in_the_ball(model, rho, rho_next, stretch, data):
    """Lemma 2 for the ball: ||a_d(k+1)|| <= rho_next  <=>  u in B(c~, r~), both directions."""
    a_d, eta = data.draw(ball_state_pairs(rho), label="a_d, eta")
    target = stretch * data.draw(points_in_ball(rho_next), label="target")
    u = (target - model.alpha * a_d - model.beta * eta) / model.one_minus_alpha_beta
    img = lemma2_ball(a_d, eta, rho_next, model.h_over_gamma)
    x = np.zeros(12)
    x[6:9], x[9:12] = a_d, eta
    a_next = (model.A_d @ x + model.B_d @ u)[6:9]
    # the two slacks are one number: rho_next - ||a_next|| = (1 - alpha - beta) (r~ - ||u - c~||)
    scale = rho + rho_next + float(np.linalg.norm(u))
    assert rho_next - np.linalg.norm(a_next) == pytest.approx(
        model.one_minus_alpha_beta * float(img.slack(u)), abs=1e-9 * scale)
    if stretch <= 1.0:
        assert ball_lemma2_margin(model, a_d, eta, u, rho_next) >= -1e-9 * scale / rho_next


@CHEAP
@given(model=outer_loop_models(), rho=st.floats(1e-2, 1e2), rho_next=st.floats(1e-2, 1e2),
       stretch=st.floats(0.0, 2.0), data=st.data())
def test_lemma3_ball_is_exactly_the_inputs_that_keep_the_filter_in_the_ball(model, rho, rho_next, stretch, data):
    """Lemma 3 for the ball: ||eta(k+1)|| <= rho_next  <=>  u in B(-alpha eta/(1-alpha), rho_next/(1-alpha))."""
    eta = data.draw(points_in_ball(rho), label="eta")
    target = stretch * data.draw(points_in_ball(rho_next), label="target")
    u = (target - model.alpha * eta) / model.one_minus_alpha
    img = lemma3_ball(eta, rho_next, model.h_over_gamma)
    x = np.zeros(12)
    x[9:12] = eta
    eta_next = (model.A_d @ x + model.B_d @ u)[9:12]
    scale = rho + rho_next + float(np.linalg.norm(u))
    assert rho_next - np.linalg.norm(eta_next) == pytest.approx(
        model.one_minus_alpha * float(img.slack(u)), abs=1e-9 * scale)
    if stretch <= 1.0:
        assert ball_lemma3_margin(model, eta, u, rho_next) >= -1e-9 * scale / rho_next


@st.composite
def _outside_target(draw, which):
    model = draw(st.sampled_from(_MODELS))
    rho, rho_next = draw(st.floats(0.1, 10.0)), draw(st.floats(0.1, 10.0))
    a_d, eta = draw(ball_state_pairs(rho))
    target = draw(st.floats(1.0, 2.0)) * draw(points_in_ball(rho_next))
    if which == "a_d":
        u = (target - model.alpha * a_d - model.beta * eta) / model.one_minus_alpha_beta
    else:
        u = (target - model.alpha * eta) / model.one_minus_alpha
    return model, a_d, eta, u, rho_next


def test_lemma2_fails_for_an_input_outside_the_lemma2_ball():
    """Falsification: u outside B(c~, r~) (a_d, eta in rho B): a_d(k+1) leaves rho_next B."""
    model, a_d, eta, u, rho_next = find(_outside_target("a_d"), lambda e: ball_lemma2_margin(*e) < 0, settings=SEARCH)
    x = np.zeros(12)
    x[6:9], x[9:12] = a_d, eta
    a_next = (model.A_d @ x + model.B_d @ u)[6:9]
    assert np.linalg.norm(a_next) > rho_next
    assert float(lemma2_ball(a_d, eta, rho_next, model.h_over_gamma).slack(u)) < 0
    report("ball Lemma 2, u outside the Lemma-2 ball", h_over_gamma=model.h_over_gamma, a_d=a_d, eta=eta, u=u,
           rho_next=rho_next, norm_a_d_next=float(np.linalg.norm(a_next)))


def test_lemma3_fails_for_an_input_outside_the_lemma3_ball():
    """Falsification: u outside Lemma 3's ball: eta(k+1) leaves rho_next B."""
    model, _, eta, u, rho_next = find(
        _outside_target("eta"), lambda e: ball_lemma3_margin(e[0], e[2], e[3], e[4]) < 0, settings=SEARCH)
    eta_next = model.alpha * eta + model.one_minus_alpha * u
    assert np.linalg.norm(eta_next) > rho_next
    report("ball Lemma 3, u outside the Lemma-3 ball", h_over_gamma=model.h_over_gamma, eta=eta, u=u,
           rho_next=rho_next, norm_eta_next=float(np.linalg.norm(eta_next)))


# --------------------------------------------------------------- Theorem 2
@CHEAP
@given(r=ratios, length=st.integers(2, 6), data=st.data())
def test_theorem2_ball_input_set_is_nonempty_under_the_hgamma_condition(r, length, data):
    """Theorem 2 for the ball: eq. (h/gam cons) => 0 in U'_i|k (triangle inequality), so U' is non-empty.

    Checked by the witness u = 0 and by the Chebyshev ball of the three-ball
    intersection (an SOCP), whose centre is verified to lie in all three balls.
    """
    rho = data.draw(rho_sequences(r, length=length), label="rho")
    i = data.draw(st.integers(0, length - 2), label="i")
    a_d, eta = data.draw(ball_state_pairs(rho[i]), label="a_d, eta")
    assert ball_origin_margin(a_d, eta, rho[i], rho[i + 1], r) >= 0.0
    S = ball_input_set(a_d, eta, rho[i], rho[i + 1], r)
    assert S.origin_slack >= -TOL * rho[i] / coefficients(r)[3]
    t, centre = S.chebyshev()
    assert t >= 0.0 and bool(S.contains(centre))
    assert S.disjoint_pair() is None


@CHEAP
@given(r=ratios, rho_i=st.floats(1e-2, 1e2), data=st.data())
def test_theorem2_ball_origin_bound_is_exact(r, rho_i, data):
    """0 in U' for every admissible state iff rho_next >= (alpha+beta) rho_i: equality keeps 0 (closed balls),
    and any smaller rho_next loses it at the aligned boundary state a_d = eta = rho_i e."""
    b = origin_bound(r)
    a_d, eta = data.draw(ball_state_pairs(rho_i), label="a_d, eta")
    assert ball_origin_margin(a_d, eta, rho_i, b * rho_i, r, rtol=1e-12) >= 0.0
    e = data.draw(points_in_ball(1.0).filter(lambda v: np.linalg.norm(v) > 0.5), label="e")
    e = e / np.linalg.norm(e)
    assert ball_origin_margin(rho_i * e, rho_i * e, rho_i, b * rho_i * (1 - 1e-6), r, rtol=0.0) < 0.0


def test_theorem2_fails_when_the_hgamma_condition_fails():
    """Falsification: with eq. (h/gam cons) violated, the proof's witness u = 0 leaves U' (found by search), and
    far enough below the bound U' is empty: two of the three balls are disjoint (exact certificate)."""

    @st.composite
    def example(draw):
        r = draw(st.floats(0.05, 1.0))
        rho = draw(rho_sequences(r, length=2, satisfy=False))
        a_d, eta = draw(ball_state_pairs(rho[0]))
        return r, rho, a_d, eta

    r, rho, a_d, eta = find(example(), lambda e: ball_origin_margin(e[2], e[3], e[1][0], e[1][1], e[0]) < 0,
                            settings=SEARCH)
    assert not hgamma_condition(rho, r).holds
    assert np.linalg.norm(coefficients(r)[0] * a_d + coefficients(r)[1] * eta) > rho[1]
    report("ball Theorem 2, h/gamma violated: u = 0 not in U'", h_over_gamma=r, rho=rho,
           ratio=float(rho[1] / rho[0]), bound=origin_bound(r), a_d=a_d, eta=eta)

    def empty(e):
        r, rho, a_d, eta = e
        return ball_input_set(a_d, eta, rho[0], rho[1], r).disjoint_pair() is not None

    r, rho, a_d, eta = find(example(), empty, settings=SEARCH)
    S = ball_input_set(a_d, eta, rho[0], rho[1], r)
    first, second, gap = S.disjoint_pair()
    i, j = S.labels.index(first), S.labels.index(second)
    # exact re-check in rationals of ||c_i - c_j||^2 > (r_i + r_j)^2
    d2 = sum((Fraction(float(a)) - Fraction(float(b))) ** 2 for a, b in zip(S.centers[i], S.centers[j]))
    assert d2 > (Fraction(float(S.radii[i])) + Fraction(float(S.radii[j]))) ** 2
    assert S.chebyshev()[0] < 0 and ball_input_set_margin(a_d, eta, rho[0], rho[1], r) < 0
    assert rho[1] / rho[0] < origin_bound(r)
    report("ball Theorem 2, h/gamma violated: U' empty", h_over_gamma=r, rho=rho, ratio=float(rho[1] / rho[0]),
           bound=origin_bound(r), emptiness_bound=emptiness_bound(r), a_d=a_d, eta=eta,
           disjoint=f"{first} and {second}, gap {gap:.3g}")


def test_theorem2_fails_for_an_acceleration_outside_the_ball(paper_certificate):
    """Falsification: 'feasible for all x' needs a_d in rho(k) B: with a_d outside, U'_0|k can be empty even
    though the h/gamma condition holds (exact: two disjoint balls)."""
    c = paper_certificate
    assert c.hgamma.holds

    @st.composite
    def example(draw):
        k, x = draw(admissible_ball_states(c))
        x = x.copy()
        x[6:9] *= draw(st.floats(1.0, 10.0))
        return k, x

    def empty(e):
        k, x = e
        return ball_input_set(x[6:9], x[9:12], c.rho_k[k], c.rho_k[k + 1], c.model.h_over_gamma).disjoint_pair() is not None

    k, x = find(example(), empty, settings=SEARCH)
    assert np.linalg.norm(x[6:9]) > c.rho_k[k]
    report("ball Theorem 2, a_d outside rho(k) B", k=k, a_d=x[6:9], eta=x[9:12], rho_k=float(c.rho_k[k]))


@pytest.mark.parametrize("r", [0.05, 0.5, 1.0, 1.6, 3.0])
def test_emptiness_bound_is_exact_for_the_aligned_state(r):
    """For a_d = eta = rho e: U' is empty just below q_empty (a pair of balls disjoint) and non-empty just
    above it (Chebyshev radius >= 0), and q_empty < alpha + beta: eq. (h/gam cons) is not necessary."""
    q = emptiness_bound(r)
    assert 0 < q < origin_bound(r)
    e = np.array([0.0, 0.6, 0.8])
    below = ball_input_set(e, e, 1.0, q * (1 - 1e-6), r)
    above = ball_input_set(e, e, 1.0, q * (1 + 1e-6), r)
    assert below.disjoint_pair() is not None
    assert above.disjoint_pair() is None and above.chebyshev()[0] >= -1e-9
    assert max(above.gap(a, b) for a, b in [("input", "lemma2"), ("input", "lemma3"), ("lemma2", "lemma3")]) < 0
    with pytest.raises(InvalidParameterError, match="ball names"):
        above.gap("input", "lemma4")


# ----------------------------------------------------------------- Lemma 4
@CHEAP
@given(r=ratios, length=st.integers(2, 8), data=st.data())
def test_lemma4_ball_rho_star_ball_lies_in_every_input_set(r, length, data):
    """Lemma 4 for the ball: U'' = rho* B lies in U'_i|k for a_d, eta in rho(i) B, with the polytopes' rho*."""
    rho = data.draw(rho_sequences(r, length=length), label="rho")
    R = ball_rho_star(rho, r)
    assert R.rho_star == rho_star(rho, r).rho_star > 0
    i = data.draw(st.integers(0, length - 2), label="i")
    a_d, eta = data.draw(ball_state_pairs(rho[i]), label="a_d, eta")
    assert ball_lemma4_margin(a_d, eta, rho[i], rho[i + 1], r, R.rho_star) >= 0.0
    # explicitly: points of rho* B (on its sphere) lie in the three balls, in state units
    _, _, one_a, one_ab = coefficients(r)
    u = data.draw(points_in_ball(R.rho_star), label="u")
    slack = ball_input_set(a_d, eta, rho[i], rho[i + 1], r).slacks(u) * np.array([1.0, one_ab, one_a])
    assert np.all(slack >= -TOL * rho[i])


@CHEAP
@given(r=ratios, length=st.integers(2, 8), data=st.data())
def test_lemma4_ball_rho_star_is_tight(r, length, data):
    """No larger ball works: at the binding k, the aligned boundary state and u = (1 + 1e-6) rho* e leave U'."""
    rho = data.draw(rho_sequences(r, length=length), label="rho")
    R = ball_rho_star(rho, r)
    k = {"rho_tilde_plus_min": R.k_tilde, "rho_bar_plus_min": R.k_bar, "rho_min": R.k_min}[R.binding]
    k = min(k, length - 2)
    e = np.array([0.0, 0.0, 1.0])
    assert ball_lemma4_margin(rho[k] * e, rho[k] * e, rho[k], rho[k + 1], r, R.rho_star * (1 + 1e-6), rtol=0.0) < 0 or \
        R.binding == "rho_min" and R.k_min == length - 1


def test_lemma4_fails_with_a_larger_rho_star(paper_certificate):
    """Falsification: 1.3 rho* (eq. R* broken): the larger ball leaves some U'_i|k of the paper run."""
    c = paper_certificate
    big = 1.3 * c.rho_star

    def fails(e):
        k, x = e
        return ball_lemma4_margin(x[6:9], x[9:12], c.rho_k[k], c.rho_k[k + 1], c.model.h_over_gamma, big) < 0

    k, x = find(admissible_ball_states(c), fails, settings=SEARCH)
    report("ball Lemma 4, 1.3 rho*", k=k, a_d=x[6:9], eta=x[9:12], rho_k=float(c.rho_k[k]),
           rho_k_next=float(c.rho_k[k + 1]))


@CHEAP
@given(data=st.data())
def test_lemma4_on_the_paper_run(paper_certificate, data):
    """Lemma 4 for the ball on the paper's rho(k): rho* B lies in U'_k for every admissible state."""
    c = paper_certificate
    k, x = data.draw(admissible_ball_states(c), label="k, x")
    assert ball_rho_star(c.rho_k, c.model.h_over_gamma).rho_star == c.rho_star
    assert ball_lemma4_margin(x[6:9], x[9:12], c.rho_k[k], c.rho_k[k + 1], c.model.h_over_gamma, c.rho_star) >= 0


# ---------------------------------------------------- Theorem 3: the cube and the fallback
@CHEAP
@given(rs=st.floats(1e-3, 1e3), v=st.lists(st.floats(-1e4, 1e4), min_size=3, max_size=3))
def test_saturation_cube_lies_in_the_rho_star_ball(rs, v):
    """u_max = rho*/sqrt 3 (rounded down, checked in rationals): every sat(v) lies in rho* B."""
    u_max = ball_saturation_level(rs)
    assert 3 * Fraction(u_max) ** 2 <= Fraction(rs) ** 2
    assert u_max == pytest.approx(rs / math.sqrt(3), rel=1e-15)
    assert ball_cube_margin(np.clip(v, -u_max, u_max), rs, rtol=0.0) >= -1e-15
    assert math.isnan(ball_saturation_level(0.0)) and math.isnan(ball_saturation_level(math.inf))


def test_saturation_cube_leaves_the_ball_with_a_level_above_rho_star_over_sqrt3():
    """Falsification: level (1 + 1e-9) rho*/sqrt 3: a corner of the cube leaves rho* B (found by search)."""

    def fails(e):
        rs, signs = e
        lvl = (1 + 1e-9) * rs / math.sqrt(3)
        return ball_cube_margin(lvl * np.asarray(signs, float), rs, rtol=0.0) < 0

    rs, signs = find(st.tuples(st.floats(1e-3, 1e3), st.lists(st.sampled_from([-1.0, 1.0]), min_size=3, max_size=3)),
                     fails, settings=SEARCH)
    report("ball saturation cube above rho*/sqrt3", rho_star=rs, corner=np.asarray(signs))


@CHEAP
@given(data=st.data())
def test_theorem3_saturated_law_is_admissible_for_the_ball(paper_certificate, data):
    """sat(Kx) at u_max = rho*/sqrt 3 lies in the ball's U'_0|k for admissible x (K and rho* are the polytope's)."""
    c = paper_certificate
    assert ball_saturation_level(c.rho_star) == pytest.approx(c.u_max, rel=1e-12)
    k, x = data.draw(admissible_ball_states(c), label="k, x")
    assert ball_fallback_margin(c, k, x, level=ball_saturation_level(c.rho_star)) >= 0.0


def test_saturated_law_leaves_the_ball_input_set_with_twice_u_max(paper_certificate):
    """Falsification: the level 2 u_max: sat(Kx) leaves U'_0|k (ball) for some admissible x."""
    c = paper_certificate
    k, x = find(admissible_ball_states(c), lambda e: ball_fallback_margin(c, e[0], e[1], level=2 * c.u_max) < 0,
                settings=SEARCH)
    u = np.clip(c.K @ x, -2 * c.u_max, 2 * c.u_max)
    assert not bool(ball_input_set(x[6:9], x[9:12], c.rho_k[k], c.rho_k[k + 1], c.model.h_over_gamma).contains(u))
    report("ball fallback at 2 u_max", k=k, u=u, norm_u=float(np.linalg.norm(u)), rho_k=float(c.rho_k[k]))


# ------------------------------------------------------- certificate and MPC on the ball
@pytest.fixture(scope="module")
def ball_certificate(paper):
    from mpccert.certificate import certify

    o = paper.values["outer_loop"]
    return certify(paper.model(), paper.margin(), ball(), o["Q"], o["R"], o["horizon"], Q_layout=o["Q_layout"])


def test_the_ball_certificate_is_the_dodecahedron_certificate(ball_certificate, paper_certificate):
    """Theorem 3 for the ball: every check holds and every number equals the dodecahedron's (u_max to 1 ulp)."""
    b, d = ball_certificate, paper_certificate
    assert d.polytope.name == "dodecahedron" and b.polytope.name == "ball"
    assert all(ch.holds for ch in b.checks)
    assert b.rho_star == d.rho_star
    assert b.u_max <= b.rho_star / math.sqrt(3) and 3 * Fraction(b.u_max) ** 2 <= Fraction(b.rho_star) ** 2
    assert b.u_max == pytest.approx(d.u_max, rel=4e-16)
    for name in ("lam", "theta", "L_u", "kappa"):
        assert getattr(b, name) == pytest.approx(getattr(d, name), rel=1e-15), name
    np.testing.assert_array_equal(b.K, d.K)


def test_certify_rejects_a_set_that_is_neither_polytope_nor_ball(paper):
    from mpccert.certificate import certify

    o = paper.values["outer_loop"]
    with pytest.raises(InvalidParameterError, match="Polytope .* or the Ball"):
        certify(paper.model(), paper.margin(), "ball", o["Q"], o["R"], o["horizon"])


def test_rigorous_ball_certificate_proves_every_check(paper):
    from mpccert.certificate import certify

    o = paper.values["outer_loop"]
    c = certify(paper.model(), paper.margin(), ball(), o["Q"], o["R"], o["horizon"], Q_layout=o["Q_layout"],
                rigorous=True)
    assert all(ch.status == "proved" for ch in c.checks), [(ch.key, ch.status) for ch in c.checks]
    assert 3 * Fraction(c.u_max) ** 2 <= Fraction(c.rho_star) ** 2


def _constrained_state():
    x = np.zeros(12)
    x[:3] = [5.0, -3.0, 1.0]  # 6 m off: the unconstrained optimum would leave the ball
    return x


@pytest.mark.parametrize("backends", [("fast",), pytest.param(("fast", "cvxpy"), marks=pytest.mark.slow)])
def test_mpc_imposes_the_ball_as_second_order_cones(ball_certificate, backends):
    """The cone back ends: the predicted u_i, a_d,i+1, eta_i+1 lie in their balls, one is active, and they agree
    (cvxpy's compile takes ~5 s: that comparison is in the slow suite)."""
    from mpccert.mpc import TrackingMPC

    c = ball_certificate
    x = _constrained_state()
    steps = {be: TrackingMPC(c, backend=be).step(x, 0) for be in backends}
    rho = c.rho_k[: c.horizon + 1]
    for be, st_ in steps.items():
        assert st_.optimal and not st_.fallback, be
        nu = np.linalg.norm(st_.u_pred, axis=1)
        na = np.linalg.norm(st_.x_pred[1:, 6:9], axis=1)
        ne = np.linalg.norm(st_.x_pred[1:, 9:12], axis=1)
        assert np.all(nu <= rho[:-1] * (1 + 1e-7)) and np.all(na <= rho[1:] * (1 + 1e-7))
        assert np.all(ne <= rho[1:] * (1 + 1e-7))
        assert np.max(nu / rho[:-1]) > 1 - 1e-6  # the input ball is active: this is a constrained step
    if "cvxpy" in steps:
        np.testing.assert_allclose(steps["fast"].u_pred, steps["cvxpy"].u_pred, atol=1e-4 * rho[0])


def test_mpc_screen_hands_a_ball_constrained_step_to_the_solver(ball_certificate):
    """The unconstrained screen checks the cones strictly: a constrained step goes to Clarabel, a small one not."""
    from mpccert.mpc import TrackingMPC

    mpc = TrackingMPC(ball_certificate)
    big = mpc.step(_constrained_state(), 0)
    assert str(getattr(big.path, "value", big.path)) == "interior-point"
    small = np.zeros(12)
    small[0] = 1e-3
    step = mpc.step(small, 0)
    assert str(getattr(step.path, "value", step.path)) == "screen" and step.optimal
    ref = TrackingMPC(ball_certificate, screen=False).step(small, 0)
    np.testing.assert_allclose(step.u, ref.u, atol=1e-7)
    assert math.isnan(step.kkt_residual) or step.kkt_residual <= 1e-6


def test_active_set_back_end_declines_the_ball(ball_certificate):
    from mpccert.mpc import TrackingMPC

    with pytest.raises(InvalidParameterError, match="second-order cones: use backend='fast'"):
        TrackingMPC(ball_certificate, backend="active-set")


# ------------------------------------------------------------------ the study (smoke)
def test_tradeoff_table_ends_with_the_ball_as_limit_row(paper):
    from mpccert.study import polytope_tradeoff

    rows = polytope_tradeoff(["cube", "dodecahedron", "ball"], scenario=paper)
    by = {r.name: r for r in rows}
    b = by["ball"]
    assert (b.rows, b.cones, b.facets, b.volume_fraction, b.inradius) == (0, 3, math.inf, 1.0, 1.0)
    assert b.u_max == pytest.approx(by["dodecahedron"].u_max, rel=1e-15) == pytest.approx(by["cube"].u_max, rel=1e-15)
    assert b.to_dict()["cones"] == 3 and "cones" not in by["cube"].to_dict()
    assert polytope_tradeoff(["ball"], rho_star=6.0, orient=True)[0].cube_halfwidth == pytest.approx(1 / math.sqrt(3))


def test_closed_loop_study_smoke(paper):
    """A 6-step smoke run of the study: every row has its set's cost figures (the convergence check of a
    6-step run cannot hold, so checks_hold is not asserted here; the slow example runs the whole scenario)."""
    from mpccert.study import closed_loop_tradeoff, study_initial_errors

    errors = study_initial_errors(paper.reference())
    assert set(errors) == {"rest", "rest x3"}
    np.testing.assert_allclose(errors["rest x3"][:6], 3 * errors["rest"][:6])
    rows = closed_loop_tradeoff(paper, ("dodecahedron", "ball"), steps=6)
    assert [(r.name, r.initial) for r in rows] == [
        ("dodecahedron", "rest"), ("dodecahedron", "rest x3"), ("ball", "rest"), ("ball", "rest x3")]
    for r in rows:
        assert r.fallbacks == 0 and r.constrained_steps > 0 and r.loop == "outer"
        assert (r.rows, r.cones) == ((0, 3) if r.name == "ball" else (6, 0))
        assert r.rmse_combined > 0 and r.median_ms > 0
    assert rows[2].to_dict()["rmse"] == list(rows[2].rmse)
    with pytest.raises(InvalidParameterError, match="Or 'ball'"):
        closed_loop_tradeoff(paper, ("balls",), steps=2)


# -------------------------------------------------------- the subcommands on a scenario with the ball
ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def _scenario_file(tmp_path, polytope):
    text = (ROOT / "examples" / "paper.toml").read_text()
    assert 'polytope = "dodecahedron"' in text
    f = tmp_path / f"{polytope}.toml"
    f.write_text(text.replace('polytope = "dodecahedron"', f'polytope = "{polytope}"'))
    return f


def _run(capsys, *argv):
    from mpccert.cli import main

    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_scenario_with_the_ball_is_certified_and_simulated(capsys, tmp_path):
    """polytope = "ball" is honoured by certify (the ball's certificate) and by simulate (c-mpc runs the ball)."""
    import json

    f = _scenario_file(tmp_path, "ball")
    code, out, _ = _run(capsys, "certify", str(f), "--json")
    assert code == 0 and json.loads(out)["polytope"] == "ball"
    from mpccert.scenario import load_scenario
    from mpccert.scenario import controller_certificate

    s = load_scenario(f)
    assert is_ball(s.polytope()) and is_ball(controller_certificate(s, "c-mpc").polytope)
    assert is_ball(controller_certificate(s, "ball-mpc").polytope)
    assert controller_certificate(s, "d-mpc").polytope.name == "cube"


@pytest.mark.parametrize("command", [("certify",), ("simulate", "--controller", "c-mpc"), ("audit",), ("report",)])
def test_an_unknown_set_is_rejected_by_every_subcommand_alike(capsys, tmp_path, command):
    f = _scenario_file(tmp_path, "balls")
    code, out, err = _run(capsys, command[0], str(f), *command[1:])
    assert code != 0
    assert "outer_loop.polytope" in err + out and "'ball'" in err + out


@pytest.mark.slow
def test_simulate_runs_the_ball_mpc(capsys):
    """`mpccert simulate --controller ball-mpc`: the fourth controller, every closed-loop check holds, and it
    tracks better than the dodecahedron's 2.034 m on the paper run."""
    import json

    code, out, _ = _run(capsys, "simulate", "--scenario", "paper", "--controller", "ball-mpc", "--json")
    assert code == 0
    (row,) = json.loads(out)
    assert row["controller"] == "ball-mpc" and row["fallbacks"] == 0
    assert all(c["holds"] for c in row["checks"])
    assert row["rmse_combined"] < 2.03


def test_ball_mpc_is_the_fourth_controller(paper):
    """ALL_CONTROLLERS = the paper's three, then ball-mpc; a 40-step run keeps a_d(t) in the ball."""
    from mpccert.mpc import ALL_CONTROLLERS, CONTROLLERS, TrackingMPC
    from mpccert.scenario import controller_certificate
    from mpccert.simulate import initial_error_at_rest, simulate_outer_loop

    assert list(ALL_CONTROLLERS) == [*CONTROLLERS, "ball-mpc"]
    cert = controller_certificate(paper, "ball-mpc")
    run = simulate_outer_loop(TrackingMPC(cert), paper.reference(), paper.margin(),
                              initial_error_at_rest(paper.reference()), controller="ball-mpc", steps=40)
    assert run.fallbacks == 0 and run.min_polytope_margin >= -1e-6 and run.min_ball_margin >= -1e-6
    # the set is the ball: rho(t) - ||a_d(t)|| >= rho_0|k - ||a_d(t)|| because rho(t) >= rho_0|k (eq. R(k))
    assert run.min_ball_margin >= run.min_polytope_margin - 1e-12
    with pytest.raises(InvalidParameterError, match="ball-mpc"):
        controller_certificate(paper, "ball")


def test_audit_covers_the_ball(ball_certificate):
    """`audit` on a ball certificate runs the ball's claims (no counterexample) and marks 'inscribed' n/a."""
    from mpccert.audit import audit

    keys = ["lemma2", "theorem2", "lemma4", "inscribed", "fallback"]  # the slow audit test runs them all
    res = {r.key: r for r in audit(ball_certificate, examples=3, claims=keys)}
    assert set(res) == set(keys)
    for key in keys:
        r = res[key]
        if key == "inscribed":
            assert r.examples == 0 and "the ball" in r.note
        else:
            assert r.examples > 0 and r.counterexamples == 0 and "ball" in r.claim, key


@pytest.mark.slow
def test_full_audit_of_the_ball_finds_no_counterexample(ball_certificate):
    """Every claim of the audit on the ball certificate, 50 examples each (about a minute)."""
    from mpccert.audit import audit

    res = audit(ball_certificate, examples=50)
    assert all(r.counterexamples == 0 for r in res), [(r.key, r.counterexamples) for r in res]
    assert {r.key for r in res if r.examples == 0} == {"inscribed"}
