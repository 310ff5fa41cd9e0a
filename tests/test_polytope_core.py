"""Tests of mpccert.polytope: the facet rows, the inscribed cube, vertices and the gauge.

Checked against the definitions of the paper (eq. TV dodecahydron, the D-MPC
cube |u_i| <= rho/sqrt3) and elementary geometry of the regular dodecahedron,
never against stored outputs of the library.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpccert.errors import DimensionError, InvalidParameterError, NonFiniteError
from mpccert.polytope import PHI, Polytope, cube, dodecahedron, polytope_by_name
from geometry_helpers import brute_force_vertices, directions, same_point_sets, unit

SQRT3 = math.sqrt(3.0)
PHI_LIT = (1.0 + math.sqrt(5.0)) / 2.0
# (m, n) of the paper for j = 1..6 (1-based axes).
PAIRS = [(1, 2), (1, 2), (2, 3), (2, 3), (3, 1), (3, 1)]

POLYTOPES = {"dodecahedron": dodecahedron, "cube": cube}


# --------------------------------------------------------------------- helpers


def cyclic(v: tuple[float, float, float]) -> list[tuple[float, float, float]]:
    a, b, c = v
    return [(a, b, c), (c, a, b), (b, c, a)]


def dodecahedron_vertices(orientation: str) -> np.ndarray:
    """The 20 vertices (±1,±1,±1)/√3 and the cyclic permutations of (0, ±p, ±q)/√3.

    orientation "phi_first": (p, q) = (Φ, 1/Φ); "inv_first": (p, q) = (1/Φ, Φ).
    """
    p, q = (PHI_LIT, 1.0 / PHI_LIT) if orientation == "phi_first" else (1.0 / PHI_LIT, PHI_LIT)
    pts = [s for s in itertools.product((-1.0, 1.0), repeat=3)]
    for s1, s2 in itertools.product((-1.0, 1.0), repeat=2):
        pts.extend(cyclic((0.0, s1 * p, s2 * q)))
    return np.array(pts) / SQRT3








# ------------------------------------------------------------------- the rows
def test_phi_is_golden_ratio():
    assert PHI == pytest.approx(PHI_LIT, rel=1e-15)
    assert PHI**2 == pytest.approx(PHI + 1.0, rel=1e-15)


def test_dodecahedron_rows_are_the_papers_in_j_order():
    rows = dodecahedron().rows
    assert rows.shape == (6, 3)
    for j in range(1, 7):
        m, n = PAIRS[j - 1]
        expected = np.zeros(3)
        expected[m - 1] = SQRT3 / PHI_LIT**2
        expected[n - 1] = (-1) ** (j + 1) * SQRT3 / PHI_LIT
        np.testing.assert_allclose(rows[j - 1], expected, rtol=0, atol=1e-15)


def test_cube_rows_are_sqrt3_identity():
    rows = cube().rows
    np.testing.assert_allclose(rows, SQRT3 * np.eye(3), rtol=0, atol=1e-15)


@given(u=st.lists(st.floats(-3, 3), min_size=3, max_size=3), rho=st.floats(0.01, 50.0))
@settings(derandomize=True, deadline=None, max_examples=60)
def test_cube_is_the_dmpc_box(u, rho):
    """u in rho*cube  <=>  |u_i| <= rho/sqrt3 for every i (paper, Fig. 1 caption)."""
    u = np.array(u)
    P = cube()
    # off the boundary by a clear relative amount, membership is unambiguous
    scale = np.max(np.abs(u)) * SQRT3
    if scale == 0 or abs(scale / rho - 1.0) > 1e-9:
        assert bool(P.contains(u, rho)) == bool(np.all(np.abs(u) <= rho / SQRT3))
    assert float(P.gauge(u)) == pytest.approx(SQRT3 * np.max(np.abs(u)), rel=1e-14, abs=1e-300)


def test_rows_read_only_and_facet_counts():
    for name, make in POLYTOPES.items():
        P = make()
        with pytest.raises(ValueError):
            P.rows[0, 0] = 1.0
        assert P.facets == 2 * P.rows.shape[0]
        assert P.rows_per_set == P.rows.shape[0]
        assert polytope_by_name(name).name == name
        np.testing.assert_array_equal(polytope_by_name(name).rows, P.rows)
    with pytest.raises(InvalidParameterError, match="tetrahedron"):
        polytope_by_name("tetrahedron")


def test_polytope_copies_rows():
    rows = dodecahedron().rows.copy()
    P = Polytope("x", rows)
    rows[0, 0] = 100.0
    assert P.rows[0, 0] != 100.0


# --------------------------------------------------------- the inscribed cube
@pytest.mark.parametrize("name", sorted(POLYTOPES))
def test_cube_halfwidth_is_one_over_sqrt3_and_maximal(name):
    P = POLYTOPES[name]()
    c = P.cube_halfwidth
    assert c == pytest.approx(1.0 / SQRT3, rel=1e-14)
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))
    inside = c * corners
    assert np.all(P.contains(inside, tol=1e-12))
    # maximality: some row is tight at some corner ...
    assert np.max(np.abs(inside @ P.rows.T)) == pytest.approx(1.0, rel=1e-13)
    # ... so a cube larger by a relative 1e-6 sticks out.
    assert not np.all(P.contains((1.0 + 1e-6) * inside, tol=1e-12))


def test_cube_halfwidth_of_a_general_polytope_is_the_largest_cube():
    """c = 1/max_j ||f_j||_1, checked by bisection on the corners of [-c, c]^3."""
    rng = np.random.default_rng(7)
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))
    for _ in range(5):
        rows = rng.normal(size=(5, 3))
        P = Polytope("random", rows)
        lo, hi = 0.0, 10.0
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            if np.all(np.max(np.abs(mid * corners @ rows.T), axis=1) <= 1.0):
                lo = mid
            else:
                hi = mid
        assert P.cube_halfwidth == pytest.approx(lo, rel=1e-12)


# ------------------------------------------------------------------ vertices
def test_dodecahedron_vertex_orientation_matches_the_papers_rows():
    P = dodecahedron()
    on_boundary = {}
    for orientation in ("phi_first", "inv_first"):
        V = dodecahedron_vertices(orientation)
        assert V.shape == (20, 3)
        # both candidate sets lie on the unit sphere (circumradius 1)
        np.testing.assert_allclose(np.linalg.norm(V, axis=1), 1.0, rtol=1e-14)
        on_boundary[orientation] = bool(np.allclose(P.gauge(V), 1.0, rtol=0, atol=1e-12))
    # exactly one cyclic orientation is the paper's: (0, ±Φ, ±1/Φ)/√3 and its cyclic shifts
    assert on_boundary == {"phi_first": True, "inv_first": False}
    # and the other one is not even inside
    assert np.max(P.gauge(dodecahedron_vertices("inv_first"))) > 1.1


def test_dodecahedron_vertices_are_exactly_the_twenty_and_each_facet_has_five():
    P = dodecahedron()
    V = dodecahedron_vertices("phi_first")
    assert same_point_sets(brute_force_vertices(P.rows), V)
    proj = V @ P.rows.T  # (20, 6)
    for j in range(6):
        for sign in (1.0, -1.0):
            assert int(np.sum(np.isclose(sign * proj[:, j], 1.0, rtol=0, atol=1e-12))) == 5
    # every vertex lies on exactly three facets (a simple polytope)
    tight = np.isclose(np.abs(proj), 1.0, rtol=0, atol=1e-12)
    assert np.all(tight.sum(axis=1) == 3)


def test_dodecahedron_is_regular():
    """All rows have the same norm, inradius/circumradius = Φ/√(3(3−Φ)), edges all equal."""
    P = dodecahedron()
    norms = np.linalg.norm(P.rows, axis=1)
    np.testing.assert_allclose(norms, norms[0], rtol=1e-15)
    assert 1.0 / norms[0] == pytest.approx(PHI_LIT / math.sqrt(3.0 * (3.0 - PHI_LIT)), rel=1e-14)
    V = dodecahedron_vertices("phi_first")
    D = np.linalg.norm(V[:, None, :] - V[None, :, :], axis=2)
    edge = np.min(D[D > 1e-9])
    # a regular dodecahedron of circumradius 1 has edge 2/(√3 Φ) and 30 edges
    assert edge == pytest.approx(2.0 / (SQRT3 * PHI_LIT), rel=1e-13)
    assert int(np.sum(np.isclose(D, edge, rtol=1e-12))) == 2 * 30


def test_cube_vertices_on_unit_sphere():
    V = brute_force_vertices(cube().rows)
    expected = np.array(list(itertools.product((-1.0, 1.0), repeat=3))) / SQRT3
    assert same_point_sets(V, expected)
    np.testing.assert_allclose(np.linalg.norm(V, axis=1), 1.0, rtol=1e-14)


# ------------------------------------------------------ contains() and gauge()
@pytest.mark.parametrize("name", sorted(POLYTOPES))
@given(d=directions, s=st.floats(0.0, 2.0), rho=st.floats(1e-3, 100.0), lam=st.floats(-5.0, 5.0))
@settings(derandomize=True, deadline=None, max_examples=60)
def test_gauge_and_contains_with_rho_scaling(name, d, s, rho, lam):
    P = POLYTOPES[name]()
    g = float(P.gauge(d))
    assert g == pytest.approx(float(np.max(np.abs(P.rows @ d))), rel=1e-15)
    u = s * rho * d / g  # gauge(u) == s * rho by construction
    assert float(P.gauge(u)) == pytest.approx(s * rho, rel=1e-13, abs=1e-300)
    # positive homogeneity and symmetry of the gauge
    assert float(P.gauge(lam * u)) == pytest.approx(abs(lam) * float(P.gauge(u)), rel=1e-13, abs=1e-300)
    if s <= 1.0 - 1e-9:
        assert bool(P.contains(u, rho))
        assert bool(P.contains(-u, rho))
        assert bool(P.contains(u / rho))  # rho * P  ==  rho times the unit polytope
    elif s >= 1.0 + 1e-9:
        assert not bool(P.contains(u, rho))
        assert not bool(P.contains(-u, rho))
        assert not bool(P.contains(u / rho))


@pytest.mark.parametrize("name", sorted(POLYTOPES))
def test_contains_boundary_tolerance_and_batches(name):
    P = POLYTOPES[name]()
    V = brute_force_vertices(P.rows)
    rho = 3.7
    assert np.all(P.contains(rho * V, rho))  # the boundary itself belongs to rho P
    assert not np.any(P.contains(rho * (1.0 + 1e-9) * V, rho))  # beyond tol = 1e-12
    assert np.all(P.contains(rho * (1.0 + 1e-9) * V, rho, tol=1e-8))  # tol is relative
    out = P.contains(np.zeros((4, 3)), 1.0)
    assert out.shape == (4,) and out.dtype == bool and np.all(out)
    assert P.gauge(np.ones((2, 5, 3))).shape == (2, 5)


# ------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    "rows",
    [np.ones((3, 2)), np.ones((2, 3)), np.ones(6), np.ones((3, 3, 3)), np.eye(4)],
    ids=["3x2", "2x3", "flat", "3d", "4x4"],
)
def test_bad_row_shapes(rows):
    with pytest.raises(DimensionError, match="rows"):
        Polytope("bad", rows)


@pytest.mark.parametrize(
    "rows",
    [
        [[1.0, 0, 0], [0, 1.0, 0], [1.0, 1.0, 0]],
        [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [-1.0, -2.0, -3.0], [0.5, 1.0, 1.5]],
        np.zeros((3, 3)),
    ],
    ids=["planar", "collinear", "zero"],
)
def test_rank_deficient_rows_rejected(rows):
    with pytest.raises(InvalidParameterError, match="rank"):
        Polytope("flat", rows)


def test_non_finite_rows_and_bad_arguments():
    rows = dodecahedron().rows.copy()
    rows[2, 1] = np.nan
    with pytest.raises(NonFiniteError):
        Polytope("nan", rows)
    P = dodecahedron()
    with pytest.raises(DimensionError, match="u"):
        P.contains([1.0, 2.0])
    with pytest.raises(InvalidParameterError, match="rho"):
        P.contains([0.0, 0.0, 0.0], rho=0.0)
    with pytest.raises(InvalidParameterError, match="rho"):
        P.contains([0.0, 0.0, 0.0], rho=-1.0)
