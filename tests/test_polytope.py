"""Tests of the polytope extensions: V-representation, volumes, rotations, sphere polytopes, the best cube.

Every check is made against a definition (vertices of {|Fu| <= 1}, closed-form
volumes of the Platonic solids, R P = {R u : u in P}, the paper's Lemma 2-3
formulas written out literally), never against stored outputs of the library.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from mpccert.constraints import lemma2_bounds, lemma3_bounds
from mpccert.errors import CertificateError, DimensionError, InvalidParameterError
from mpccert.polytope import (
    GENERATORS,
    PHI,
    InscribedCube,
    Polytope,
    cube,
    dodecahedron,
    icosahedron,
    maximize_inscribed_cube,
    octahedron,
    polytope_by_name,
    sphere_polytope,
)
from geometry_helpers import directions, same_point_sets, unit

SQRT3 = math.sqrt(3.0)
PHI_LIT = (1.0 + math.sqrt(5.0)) / 2.0
PAIRS = [(1, 2), (1, 2), (2, 3), (2, 3), (3, 1), (3, 1)]  # the paper's (m, n) for j = 1..6

GENERATED = {
    "cube": cube,
    "octahedron": octahedron,
    "dodecahedron": dodecahedron,
    "icosahedron": icosahedron,
    "sphere-fibonacci-6": lambda: sphere_polytope(6),
    "sphere-fibonacci-12": lambda: sphere_polytope(12),
    "sphere-fibonacci-42": lambda: sphere_polytope(42),
    "sphere-fibonacci-162": lambda: sphere_polytope(162),
    "geodesic-1": lambda: sphere_polytope(12, method="geodesic"),
    "geodesic-2": lambda: sphere_polytope(42, method="geodesic"),
    "geodesic-3": lambda: sphere_polytope(92, method="geodesic"),
    "geodesic-4": lambda: sphere_polytope(162, method="geodesic"),
}
PLATONIC_COUNTS = {"cube": (8, 6), "octahedron": (6, 8), "dodecahedron": (20, 12), "icosahedron": (12, 20)}
CORNERS = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))


def canonical(rows: np.ndarray) -> np.ndarray:
    """Rows up to sign (first entry of magnitude > 1e-9 made positive) and order."""
    out = []
    for f in np.asarray(rows, dtype=float):
        lead = f[np.abs(f) > 1e-9]
        out.append(-f if lead[0] < 0 else f)
    out = np.array(out)
    return out[np.lexsort(np.round(out, 8).T[::-1])]






rotations = st.tuples(*[st.floats(-4.0, 4.0)] * 3).map(lambda v: Rotation.from_rotvec(v).as_matrix())
sphere_polytopes = st.one_of(
    st.integers(3, 60).map(lambda m: sphere_polytope(2 * m, method="fibonacci")),
    st.integers(1, 4).map(lambda f: sphere_polytope(10 * f * f + 2, method="geodesic")),
)


# ----------------------------------------------------------- V-representation
@pytest.mark.parametrize("name", sorted(GENERATED))
def test_generator_vertices_on_unit_sphere_and_are_vertices_of_the_h_rep(name):
    P = GENERATED[name]()
    V = P.vertices
    assert V.ndim == 2 and V.shape[1] == 3
    np.testing.assert_allclose(np.linalg.norm(V, axis=1), 1.0, rtol=0, atol=1e-12)
    assert P.circumradius == pytest.approx(1.0, abs=1e-12)
    proj = np.abs(V @ P.rows.T)
    assert np.all(proj <= 1.0 + 1e-12)  # every vertex is in P ...
    tight = np.sum(proj >= 1.0 - 1e-9, axis=1)
    assert np.all(tight >= 3)  # ... on >= 3 facets (one facet per row, never both of a pair)
    # and the vertices are distinct
    D = np.linalg.norm(V[:, None] - V[None], axis=2) + np.eye(len(V))
    assert np.min(D) > 1e-6


@pytest.mark.parametrize("name", sorted(GENERATED))
@given(d=directions)
@settings(derandomize=True, deadline=None, max_examples=25)
def test_h_rep_lies_inside_the_unit_ball(name, d):
    """The boundary point d/gauge(d) of the H-representation has norm <= 1, in every direction."""
    P = GENERATED[name]()
    assert np.linalg.norm(d / P.gauge(d)) <= 1.0 + 1e-12


@pytest.mark.parametrize("name", sorted(PLATONIC_COUNTS))
def test_platonic_vertex_and_facet_counts(name):
    P = GENERATED[name]()
    n_v, n_f = PLATONIC_COUNTS[name]
    assert P.vertices.shape == (n_v, 3)
    assert P.facets == n_f and P.rows.shape == (n_f // 2, 3)
    assert GENERATORS[name]().name == name


@pytest.mark.parametrize("name", sorted(GENERATED))
def test_round_trip_from_vertices_gives_the_same_facets(name):
    P = GENERATED[name]()
    Q = Polytope.from_vertices("again", P.vertices)
    np.testing.assert_allclose(canonical(Q.rows), canonical(P.rows), rtol=0, atol=1e-9)
    # scaling the points does not matter: the result is at unit circumradius
    Q3 = Polytope.from_vertices("again", 3.0 * P.vertices)
    np.testing.assert_allclose(canonical(Q3.rows), canonical(P.rows), rtol=0, atol=1e-9)


def test_dodecahedron_rows_are_the_papers():
    assert PHI == pytest.approx(PHI_LIT, rel=1e-15)
    rows = dodecahedron().rows
    for j in range(1, 7):
        m, n = PAIRS[j - 1]
        f = np.zeros(3)
        f[m - 1], f[n - 1] = SQRT3 / PHI_LIT**2, (-1) ** (j + 1) * SQRT3 / PHI_LIT
        np.testing.assert_allclose(rows[j - 1], f, rtol=0, atol=1e-15)


def test_icosahedron_is_the_hull_of_its_classical_vertices_and_geodesic_1():
    pts = []
    for a, b in itertools.product((-1.0, 1.0), repeat=2):
        pts += [(0.0, a, b * PHI_LIT), (b * PHI_LIT, 0.0, a), (a, b * PHI_LIT, 0.0)]
    pts = np.array(pts) / math.sqrt(1.0 + PHI_LIT**2)
    assert same_point_sets(icosahedron().vertices, pts)
    np.testing.assert_allclose(canonical(icosahedron().rows), canonical(Polytope.from_vertices("i", pts).rows), atol=1e-12)
    np.testing.assert_allclose(
        canonical(icosahedron().rows), canonical(sphere_polytope(12, method="geodesic").rows), atol=1e-9
    )


def test_octahedron_is_the_l1_ball():
    P = octahedron()
    assert same_point_sets(P.vertices, np.vstack([np.eye(3), -np.eye(3)]))
    rng = np.random.default_rng(3)
    u = rng.normal(size=(200, 3))
    np.testing.assert_allclose(P.gauge(u), np.sum(np.abs(u), axis=1), rtol=1e-14)


# ---------------------------------------------------------------- measures
def test_volumes_equal_the_closed_forms_at_unit_circumradius():
    R = 1.0
    a_dod = 4.0 * R / (SQRT3 * (1.0 + math.sqrt(5.0)))
    a_ico = R / math.sin(2.0 * math.pi / 5.0)
    expected = {
        "cube": (2.0 / SQRT3) ** 3,
        "octahedron": 4.0 / 3.0,
        "dodecahedron": (15.0 + 7.0 * math.sqrt(5.0)) / 4.0 * a_dod**3,
        "icosahedron": 5.0 * (3.0 + math.sqrt(5.0)) / 12.0 * a_ico**3,
    }
    for name, vol in expected.items():
        P = GENERATED[name]()
        assert P.volume == pytest.approx(vol, rel=1e-12), name
        assert P.volume_fraction == pytest.approx(vol / (4.0 * math.pi / 3.0), rel=1e-12), name


def test_inradius_closed_forms_and_definition():
    expected = {
        "cube": 1.0 / SQRT3,
        "octahedron": 1.0 / SQRT3,
        "dodecahedron": PHI_LIT / math.sqrt(3.0 * (3.0 - PHI_LIT)),
        "icosahedron": PHI_LIT**2 / math.sqrt(3.0 * (1.0 + PHI_LIT**2)),
    }
    for name, r in expected.items():
        assert GENERATED[name]().inradius == pytest.approx(r, rel=1e-14), name
    for name in GENERATED:
        P = GENERATED[name]()
        # the ball of radius r touches the nearest facet plane and is inside every other one
        n = P.rows / np.linalg.norm(P.rows, axis=1, keepdims=True)
        g = P.gauge(P.inradius * n)  # the foot points of the facet planes, scaled to radius r
        assert np.all(g <= 1.0 + 1e-12) and np.max(g) == pytest.approx(1.0, rel=1e-12)


def test_volume_and_circumradius_of_a_scaled_polytope():
    P = Polytope("big cube", np.eye(3))  # [-1, 1]^3, any scale is allowed
    assert P.circumradius == pytest.approx(SQRT3, rel=1e-14)
    assert P.volume == pytest.approx(8.0, rel=1e-13)
    assert P.volume_fraction == pytest.approx(cube().volume_fraction, rel=1e-13)
    U = P.scaled_to_unit_circumradius()
    np.testing.assert_allclose(U.rows, cube().rows, atol=1e-14)


@pytest.mark.parametrize("name", sorted(GENERATED))
def test_inscribed_cube_is_inside_and_maximal(name):
    P = GENERATED[name]()
    c = P.cube_halfwidth
    assert c <= 1.0 / SQRT3 * (1.0 + 1e-12)  # a cube in the unit ball
    assert np.all(P.contains(c * CORNERS, tol=1e-12))
    assert np.max(P.gauge(c * CORNERS)) == pytest.approx(1.0, rel=1e-13)  # one facet is tight
    assert not np.all(P.contains((1.0 + 1e-6) * c * CORNERS, tol=1e-12))


def test_volume_fraction_grows_with_the_vertex_count():
    fib = [sphere_polytope(n).volume_fraction for n in (12, 20, 32, 42, 62, 92, 122, 162)]
    geo = [sphere_polytope(10 * f * f + 2, method="geodesic").volume_fraction for f in (1, 2, 3, 4)]
    assert all(np.diff(fib) > 0) and all(np.diff(geo) > 0)
    assert fib[-1] < 1.0 and geo[-1] < 1.0


# --------------------------------------------------------------- rotations
@given(R=rotations, P=st.sampled_from(sorted(GENERATED)).map(lambda k: GENERATED[k]()), d=directions,
       s=st.floats(0.0, 2.0))
@settings(derandomize=True, deadline=None, max_examples=40)
def test_rotation_is_R_times_P(R, P, d, s):
    """R P = {R u : u in P}: same gauge at R u, same measures, contains(R u) iff contains(u)."""
    Q = P.rotated(R)
    np.testing.assert_allclose(Q.rows, P.rows @ R.T, rtol=0, atol=1e-15 * np.max(np.abs(P.rows)) * 10)
    u = s * d / float(P.gauge(d))  # gauge(u) = s
    assert float(Q.gauge(R @ u)) == pytest.approx(float(P.gauge(u)), rel=1e-12, abs=1e-15)
    if abs(s - 1.0) > 1e-9:
        assert bool(Q.contains(R @ u)) == bool(P.contains(u)) == (s < 1.0)
    assert Q.volume == pytest.approx(P.volume, rel=1e-10)
    assert Q.inradius == pytest.approx(P.inradius, rel=1e-12)
    assert Q.circumradius == pytest.approx(P.circumradius, rel=1e-12)
    assert same_point_sets(Q.vertices, P.vertices @ R.T, atol=1e-9)
    assert Q.cube_halfwidth <= 1.0 / SQRT3 * (1.0 + 1e-12)


def test_rotation_direction_is_not_the_transpose():
    """The test above can fail: with rows F R (the wrong direction) the vertices of R P are missed."""
    R = Rotation.from_rotvec([0.3, -0.7, 0.5]).as_matrix()
    P = icosahedron()
    wrong = Polytope("wrong", P.rows @ R)
    right = P.rotated(R)
    RV = P.vertices @ R.T
    np.testing.assert_allclose(right.gauge(RV), 1.0, atol=1e-12)
    assert np.max(wrong.gauge(RV)) > 1.05


def test_rotated_rejects_non_rotations():
    P = cube()
    with pytest.raises(DimensionError, match="Rmat"):
        P.rotated(np.eye(2))
    with pytest.raises(InvalidParameterError, match="orthogonal"):
        P.rotated(np.diag([1.0, 1.0, 1.1]))
    with pytest.raises(InvalidParameterError, match=r"det.*-Rmat"):
        P.rotated(np.diag([1.0, 1.0, -1.0]))
    assert P.rotated(np.eye(3), name="same").name == "same"


# --------------------------------------------------------- sphere polytopes
@given(P=sphere_polytopes, d=directions, s=st.floats(0.0, 2.0), rho=st.floats(1e-3, 100.0))
@settings(derandomize=True, deadline=None, max_examples=40)
def test_sphere_polytopes_scale_with_rho_and_are_symmetric(P, d, s, rho):
    u = rho * s * d / float(P.gauge(d))  # gauge(u) = rho * s
    if abs(s - 1.0) > 1e-9:
        inside = bool(P.contains(u, rho))
        assert inside == (s < 1.0)
        assert bool(P.contains(u / rho)) == inside  # u in rho P  <=>  u / rho in P
        assert bool(P.contains(-u, rho)) == inside  # central symmetry
    n = int(P.name.rsplit("-", 1)[1])
    n_v = n if P.name.startswith("sphere-fibonacci") else 10 * n * n + 2
    assert P.vertices.shape == (n_v, 3)
    np.testing.assert_allclose(np.linalg.norm(P.vertices, axis=1), 1.0, atol=1e-12)
    assert same_point_sets(P.vertices, -P.vertices)


@given(seed=st.integers(0, 2**32 - 1), k=st.integers(3, 40))
@settings(derandomize=True, deadline=None, max_examples=30)
def test_from_vertices_of_random_symmetric_points(seed, k):
    """k random antipodal pairs on a sphere of radius 2: a simplicial polytope, 2(2k) - 4 facets."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(k, 3))
    x = 2.0 * x / np.linalg.norm(x, axis=1, keepdims=True)
    pts = np.vstack([x, -x])
    P = Polytope.from_vertices("random", pts)
    assert P.circumradius == pytest.approx(1.0, abs=1e-12)
    assert same_point_sets(P.vertices, pts / 2.0, atol=1e-9)
    assert P.facets == 2 * len(pts) - 4
    assert P.volume == pytest.approx(ConvexHull(pts / 2.0).volume, rel=1e-10)


def test_non_symmetric_input_is_rejected():
    tetra = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float)
    with pytest.raises(DimensionError, match="points"):
        Polytope.from_vertices("tetrahedron", tetra)
    with pytest.raises(InvalidParameterError, match="centrally symmetric.*no opposite"):
        Polytope.from_vertices("tetrahedron", np.vstack([tetra, tetra.mean(axis=0) + 0.1 * tetra]))
    with pytest.raises(InvalidParameterError, match="no opposite"):
        Polytope.from_vertices("shifted cube", CORNERS + np.array([0.1, 0.0, 0.0]))
    with pytest.raises(InvalidParameterError, match="origin is not inside"):
        Polytope.from_vertices("far cube", CORNERS + np.array([3.0, 0.0, 0.0]))
    with pytest.raises(InvalidParameterError, match="flat"):
        Polytope.from_vertices("square", np.array([[x, y, 0.0] for x in (-1, 0, 1) for y in (-1, 1)]))


def test_sphere_polytope_argument_errors():
    with pytest.raises(InvalidParameterError, match="even"):
        sphere_polytope(13)
    with pytest.raises(InvalidParameterError, match="even and >= 6"):
        sphere_polytope(4)
    with pytest.raises(InvalidParameterError, match=r"10 f\^2 \+ 2.*50.*42 \(f = 2\).*92 \(f = 3\)"):
        sphere_polytope(50, method="geodesic")
    with pytest.raises(InvalidParameterError, match="method"):
        sphere_polytope(42, method="random")  # type: ignore[arg-type]


def test_polytope_by_name_knows_the_new_generators():
    for name in ("octahedron", "icosahedron", "sphere-fibonacci-42", "geodesic-2"):
        assert polytope_by_name(name).name == name
    assert polytope_by_name("geodesic-3").vertices.shape == (92, 3)
    for bad in ("tetrahedron", "geodesic-0", "sphere-fibonacci-", "sphere-fibonacci-42x"):
        with pytest.raises(InvalidParameterError, match="icosahedron.*sphere-fibonacci-<n>.*geodesic-<f>"):
            polytope_by_name(bad)
    with pytest.raises(InvalidParameterError, match="even"):
        polytope_by_name("sphere-fibonacci-41")


# ------------------------------------------------------ the best inscribed cube
@pytest.mark.parametrize("make", [cube, dodecahedron])
def test_cube_and_dodecahedron_already_attain_one_over_sqrt3(make):
    res = maximize_inscribed_cube(make(), samples=300, refine=3)
    assert isinstance(res, InscribedCube) and all(c.holds for c in res.verify(strict=True))
    assert res.original_halfwidth == pytest.approx(1.0 / SQRT3, rel=1e-14)
    assert res.halfwidth == pytest.approx(1.0 / SQRT3, rel=1e-12)
    assert res.bound == pytest.approx(1.0 / SQRT3, rel=1e-12)


def test_octahedron_turned_45_degrees_gets_sqrt2_minus_1():
    """About e_1 by 45 deg the rows (1, +-1, +-1) become (1, 0, +-sqrt2), (1, +-sqrt2, 0): c = 1/(1 + sqrt2)."""
    R45 = Rotation.from_rotvec([math.pi / 4.0, 0.0, 0.0]).as_matrix()
    assert octahedron().rotated(R45).cube_halfwidth == pytest.approx(math.sqrt(2.0) - 1.0, rel=1e-14)
    res = maximize_inscribed_cube(octahedron(), samples=1000, refine=6)
    assert all(c.holds for c in res.verify(strict=True))
    assert res.original_halfwidth == pytest.approx(1.0 / 3.0, rel=1e-14)
    assert res.halfwidth >= (math.sqrt(2.0) - 1.0) * (1.0 - 1e-9)
    assert res.halfwidth <= res.bound
    # the direction: the result is R P, and its cube is inside R P
    R = res.rotation
    np.testing.assert_allclose(res.polytope.rows, octahedron().rows @ R.T, atol=1e-14)
    assert same_point_sets(res.polytope.vertices, octahedron().vertices @ R.T)
    c = res.halfwidth
    assert np.all(res.polytope.contains(c * CORNERS, tol=1e-12))
    assert not np.all(res.polytope.contains((1.0 + 1e-6) * c * CORNERS, tol=1e-12))


@pytest.mark.parametrize(
    ("key", "change"),
    [
        ("rotation", lambda r: {"rotation": 1.01 * r.rotation}),
        ("halfwidth", lambda r: {"halfwidth": r.halfwidth * (1 - 1e-6)}),
        ("bound", lambda r: {"bound": r.halfwidth * (1 - 1e-6)}),
        ("rows", lambda r: {"polytope": r.original}),
    ],
)
def test_inscribed_cube_verify_names_the_broken_check(key, change):
    """verify() has Certificate.verify's contract: recomputed checks by key, strict raises."""
    res = maximize_inscribed_cube(octahedron(), samples=200, refine=2)
    good = {c.key: c for c in res.verify()}
    assert set(good) == {"rotation", "rows", "halfwidth", "bound"} and all(c.holds for c in good.values())
    bad = dataclasses.replace(res, **change(res))
    checks = {c.key: c for c in bad.verify()}
    assert not checks[key].holds
    with pytest.raises(CertificateError, match=key):
        bad.verify(strict=True)
    with pytest.raises(InvalidParameterError, match="tol"):
        res.verify(tol=-1.0)


@pytest.mark.parametrize("name", ["icosahedron", "sphere-fibonacci-42"])
def test_maximize_never_worse_and_sample_only_mode(name):
    P = GENERATED[name]()
    full = maximize_inscribed_cube(P, samples=500, refine=4)
    quick = maximize_inscribed_cube(P, method="sample", samples=500)
    assert all(c.holds for r in (full, quick) for c in r.verify())
    assert P.cube_halfwidth <= quick.halfwidth <= full.halfwidth <= 1.0 / SQRT3
    assert full.halfwidth > P.cube_halfwidth  # neither is in its best orientation
    assert full.evaluations > quick.evaluations == 501


def test_maximize_argument_errors():
    with pytest.raises(InvalidParameterError, match="method"):
        maximize_inscribed_cube(cube(), method="grid")  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="samples"):
        maximize_inscribed_cube(cube(), samples=0)
    with pytest.raises(InvalidParameterError, match="polytope"):
        maximize_inscribed_cube(np.eye(3))  # type: ignore[arg-type]


# ------------------------------------------- Lemmas 2-3 with the paper's rows
states = st.tuples(
    st.lists(st.floats(-20.0, 20.0), min_size=3, max_size=3),
    st.lists(st.floats(-20.0, 20.0), min_size=3, max_size=3),
    st.floats(0.1, 20.0),
    st.floats(0.05, 3.0),
)


@given(state=states)
@settings(derandomize=True, deadline=None, max_examples=60)
def test_lemma2_3_bounds_for_the_dodecahedron_are_the_papers_formulas(state):
    """Eqs. (R tilda +-), (R bar +-) written out for j = 1..6 with (m, n) and (-1)^(j+1)."""
    a_d, eta, rho, r = np.array(state[0]), np.array(state[1]), state[2], state[3]
    alpha, beta = math.exp(-r), r * math.exp(-r)
    a, b = SQRT3 / PHI_LIT**2, SQRT3 / PHI_LIT
    tl, tu = lemma2_bounds(dodecahedron().rows, a_d, eta, rho, r)
    bl, bu = lemma3_bounds(dodecahedron().rows, eta, rho, r)
    for j in range(1, 7):
        m, n = PAIRS[j - 1]
        s = (-1) ** (j + 1)
        fa = a * a_d[m - 1] + s * b * a_d[n - 1]
        fe = a * eta[m - 1] + s * b * eta[n - 1]
        c2, c3 = 1.0 - alpha - beta, 1.0 - alpha
        scale = (rho + abs(fa) + abs(fe)) / c2
        for got, want in ((tu[j - 1], (rho - alpha * fa - beta * fe) / c2), (tl[j - 1], (-rho - alpha * fa - beta * fe) / c2)):
            assert got == pytest.approx(want, rel=1e-9, abs=1e-12 * scale)
        for got, want in ((bu[j - 1], (rho - alpha * fe) / c3), (bl[j - 1], (-rho - alpha * fe) / c3)):
            assert got == pytest.approx(want, rel=1e-9, abs=1e-12 * scale)


@given(state=states)
@settings(derandomize=True, deadline=None, max_examples=60)
def test_lemma2_3_bounds_for_the_cube_are_the_decoupled_dmpc_bounds(state):
    """With rows sqrt3 e_i: (+-rho/sqrt3 - alpha a_i - beta eta_i)/(1-alpha-beta) on u_i, and Lemma 3 likewise."""
    a_d, eta, rho, r = np.array(state[0]), np.array(state[1]), state[2], state[3]
    alpha, beta = math.exp(-r), r * math.exp(-r)
    tl, tu = lemma2_bounds(cube().rows, a_d, eta, rho, r)
    bl, bu = lemma3_bounds(cube().rows, eta, rho, r)
    c2, c3 = 1.0 - alpha - beta, 1.0 - alpha
    scale = (rho + np.abs(a_d) + np.abs(eta)) / c2
    np.testing.assert_allclose(tu / SQRT3, (rho / SQRT3 - alpha * a_d - beta * eta) / c2, rtol=1e-9, atol=1e-12 * scale.max())
    np.testing.assert_allclose(tl / SQRT3, (-rho / SQRT3 - alpha * a_d - beta * eta) / c2, rtol=1e-9, atol=1e-12 * scale.max())
    np.testing.assert_allclose(bu / SQRT3, (rho / SQRT3 - alpha * eta) / c3, rtol=1e-9, atol=1e-12 * scale.max())
    np.testing.assert_allclose(bl / SQRT3, (-rho / SQRT3 - alpha * eta) / c3, rtol=1e-9, atol=1e-12 * scale.max())


def test_lemma2_literal_check_can_fail():
    """With the sign (-1)^j instead of the paper's (-1)^(j+1) the literal formula no longer matches."""
    a_d, eta, rho, r = np.array([1.0, 2.0, -0.5]), np.array([0.3, -1.0, 2.0]), 5.0, 0.5
    alpha, beta = math.exp(-r), r * math.exp(-r)
    a, b = SQRT3 / PHI_LIT**2, SQRT3 / PHI_LIT
    _, tu = lemma2_bounds(dodecahedron().rows, a_d, eta, rho, r)
    m, n = PAIRS[0]
    fa = a * a_d[m - 1] - b * a_d[n - 1]
    fe = a * eta[m - 1] - b * eta[n - 1]
    assert abs(tu[0] - (rho - alpha * fa - beta * fe) / (1.0 - alpha - beta)) > 1.0


# ------------------------------------------------------------------ size caps (issue 10)
def test_sphere_polytope_caps_are_enforced_before_any_work():
    import time

    from mpccert.errors import InvalidParameterError
    from mpccert.polytope import (
        MAX_FACETS, MAX_FIBONACCI_VERTICES, MAX_GEODESIC_FREQUENCY, polytope_by_name, sphere_polytope,
    )

    t0 = time.perf_counter()
    largest = sphere_polytope(MAX_FIBONACCI_VERTICES)
    assert largest.facets <= MAX_FACETS
    g = polytope_by_name(f"geodesic-{MAX_GEODESIC_FREQUENCY}")
    assert g.facets <= MAX_FACETS
    with pytest.raises(InvalidParameterError, match=rf"cap is {MAX_FACETS}.*Use at most {MAX_FIBONACCI_VERTICES}"):
        sphere_polytope(MAX_FIBONACCI_VERTICES + 2)
    with pytest.raises(InvalidParameterError, match=rf"frequency f <= {MAX_GEODESIC_FREQUENCY}"):
        sphere_polytope(10 * (MAX_GEODESIC_FREQUENCY + 1) ** 2 + 2, method="geodesic")
    for name in ["sphere-fibonacci-1000000", "geodesic-100", "geodesic-1000", "sphere-fibonacci-" + "9" * 30,
                 "sphere-fibonacci-" + "9" * 5000]:
        with pytest.raises(InvalidParameterError, match=r"above the cap") as info:
            polytope_by_name(name)
        msg = str(info.value)
        assert len(msg) < 300
        # the suggestion is the largest accepted member, never a larger one
        suggested = int(msg.split("largest accepted is '")[1].split("'")[0].rsplit("-", 1)[1])
        assert suggested in (MAX_FIBONACCI_VERTICES, MAX_GEODESIC_FREQUENCY)
    assert time.perf_counter() - t0 < 30.0


def test_geodesic_nearest_suggestion_stays_below_the_cap():
    from mpccert.errors import InvalidParameterError
    from mpccert.polytope import MAX_GEODESIC_FREQUENCY, sphere_polytope

    f = MAX_GEODESIC_FREQUENCY
    with pytest.raises(InvalidParameterError) as info:
        sphere_polytope(10 * f * f + 1, method="geodesic")
    assert f"(f = {f + 1})" not in str(info.value)
