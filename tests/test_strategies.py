"""Tests of mpccert.strategies: every strategy builds valid objects, directly.

The strategies are constructive (no ``assume``), so these tests check the
constructions: ranges, set membership, the h/γ condition met or broken as
asked, and certificates whose every check holds.  Budgets come from the
hypothesis profile of ``tests/conftest.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpccert.certificate import Certificate
from mpccert.constraints import input_set_bounds
from mpccert.errors import InvalidParameterError
from mpccert.margin import ThrustMargin, hgamma_condition
from mpccert.model import OuterLoopModel
from mpccert.polytope import Polytope, dodecahedron
from mpccert.strategies import (
    DRAG_RANGE,
    GAMMA_RANGE,
    H_RANGE,
    PiecewiseLinearThrust,
    admissible_states,
    certificates,
    inputs_in_input_set,
    outer_loop_models,
    points_in_polytope,
    polytopes,
    rho_sequences,
    rotations,
    scenario_certificates,
    states,
)

EPS = 1e-12


@given(model=outer_loop_models())
def test_models_have_physical_parameters(model):
    assert isinstance(model, OuterLoopModel)
    assert np.all((DRAG_RANGE[0] <= model.drag) & (model.drag <= DRAG_RANGE[1]))
    assert H_RANGE[0] <= model.h <= H_RANGE[1]
    assert GAMMA_RANGE[0] <= model.gamma <= GAMMA_RANGE[1]


@given(r=st.floats(0.005, 20.0), length=st.integers(2, 12), data=st.data())
def test_rho_sequences_satisfy_the_hgamma_condition(r, length, data):
    seq = data.draw(rho_sequences(r, length=length))
    assert seq.shape == (length,) and np.all(seq > 0)
    cond = hgamma_condition(seq, r)
    assert cond.holds, f"ratios {cond.ratios} vs bound {cond.bound}"


@given(r=st.floats(0.005, 20.0), length=st.integers(2, 12), data=st.data())
def test_rho_sequences_can_violate_the_hgamma_condition(r, length, data):
    seq = data.draw(rho_sequences(r, length=length, satisfy=False))
    assert seq.shape == (length,) and np.all(seq > 0)
    assert not hgamma_condition(seq, r).holds


def test_rho_sequences_reject_bad_arguments():
    with pytest.raises(InvalidParameterError):
        rho_sequences(0.5, length=1)
    with pytest.raises(InvalidParameterError):
        rho_sequences(-1.0, length=3)
    with pytest.raises(InvalidParameterError):
        rho_sequences(0.5, length=3, floor=1.5)


@given(R=rotations())
def test_rotations_are_rotations(R):
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)


@given(P=polytopes())
def test_polytopes_are_unit_circumradius(P):
    assert isinstance(P, Polytope)
    assert P.circumradius == pytest.approx(1.0, abs=1e-9)
    assert P.rows.shape[1] == 3


@given(P=polytopes(), rho=st.floats(1e-3, 1e3), data=st.data())
def test_points_in_polytope_lie_in_rho_P(P, rho, data):
    u = data.draw(points_in_polytope(P, rho))
    assert u.shape == (3,)
    assert float(P.gauge(u)) <= rho * (1 + EPS)


@given(r=st.floats(0.01, 5.0), data=st.data())
def test_inputs_in_input_set_lie_in_U_prime(r, data):
    """Points of U'_{i|k} for states in rho_i P and a rho sequence meeting the h/γ condition."""
    P = data.draw(polytopes(max_vertices=20), label="P")
    rho_i, rho_n = data.draw(rho_sequences(r, length=2), label="rho")
    a_d = data.draw(points_in_polytope(P, rho_i), label="a_d")
    eta = data.draw(points_in_polytope(P, rho_i), label="eta")
    u = data.draw(inputs_in_input_set(P, a_d, eta, rho_i, rho_n, r), label="u")
    s = input_set_bounds(P.rows, a_d, eta, rho_i, rho_n, r)
    Fu = P.rows @ u
    tol = 1e-9 * max(rho_i, rho_n)
    assert np.all(Fu >= s.lower - tol) and np.all(Fu <= s.upper + tol)


def test_inputs_in_input_set_reports_an_empty_set():
    P = dodecahedron()
    v = P.vertices[0]
    with pytest.raises(InvalidParameterError, match="empty"):
        inputs_in_input_set(P, 10.0 * v, 10.0 * v, 1.0, 1.0, 0.5)  # a_d far outside rho P


@given(x=states())
def test_states_cover_every_scale(x):
    assert x.shape == (12,)
    assert 1e-3 * (1 - EPS) <= np.linalg.norm(x) <= 1e3 * (1 + EPS)


@given(x=states(1e-6, 1e-6, dim=3))
def test_states_with_a_fixed_norm(x):
    assert x.shape == (3,)
    assert np.linalg.norm(x) == pytest.approx(1e-6, rel=1e-12)


@given(data=st.data())
def test_admissible_states_are_admissible(paper_certificate, data):
    k, x = data.draw(admissible_states(paper_certificate))
    P, rho = paper_certificate.polytope, paper_certificate.rho_k
    assert 0 <= k <= rho.size - 2
    assert float(P.gauge(x[6:9])) <= rho[k] * (1 + EPS)
    assert float(P.gauge(x[9:12])) <= rho[k] * (1 + EPS)
    assert 1e-3 * (1 - EPS) <= np.linalg.norm(x[:6]) <= 1e3 * (1 + EPS)


def test_piecewise_linear_thrust_gives_the_knots_as_margin():
    knots = np.array([3.0, 2.5, 2.8, 4.0])
    ref = PiecewiseLinearThrust(knots, 0.1)
    m = ThrustMargin(ref, ref.T_max, 0.0, 0.1, duration=0.2, horizon=1, samples_per_interval=2)
    np.testing.assert_allclose(m.rho_k, np.minimum(knots[:-1], knots[1:]), rtol=1e-14)
    np.testing.assert_allclose(m.rho([0.05, 0.15]), [2.75, 2.65], rtol=1e-14)


@settings(max_examples=max(10, settings.default.max_examples // 4))  # ~50 ms per certificate
@given(cert=certificates())
def test_certificates_of_random_designs_hold(cert):
    assert isinstance(cert, Certificate)
    assert cert.holds, [c.key for c in cert.failed]
    assert cert.hgamma.holds and cert.rho_star > 0 and math.isfinite(cert.lam)


def test_scenario_certificates_pick_the_three_controllers(paper):
    from hypothesis import find, settings

    names = set()
    for label in ("dodecahedron", "cube"):
        cert = find(scenario_certificates(paper), lambda c, label=label: c.polytope.name == label,
                    settings=settings(database=None))
        names.add(cert.polytope.name)
        assert cert.holds
    assert names == {"dodecahedron", "cube"}
