"""Tests of mpccert.stability, checked against definitions and the paper's claims.

References: the Preliminaries of the paper, eqs. (Mc), (smallgain), (kappa),
(Mq) and footnote 1 (marginal stability), and the remark below eq. (DT system
dynamics) that A_d has nine eigenvalues inside the unit circle and three on it.
"""

from __future__ import annotations

import math
import re
import warnings

import control
import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from mpccert.errors import (
    DimensionError,
    InvalidParameterError,
    MpcCertError,
    NonFiniteError,
    NotMarginallyStableError,
    UncontrollableError,
)
from mpccert.model import OuterLoopModel
from mpccert.stability import (
    controllability,
    lyapunov_mc,
    marginal_stability,
    sdp_mc,
    small_gain,
    unit_circle_split,
)

PAPER_DRAG = (0.26, 0.28, 0.42)
PAPER = OuterLoopModel(drag=PAPER_DRAG, gamma=0.1, h=0.05)
A_D, B_D = PAPER.A_d, PAPER.B_d
ALPHA = math.exp(-PAPER.h / PAPER.gamma)
LYAP = lyapunov_mc(A_D)

SETTINGS = settings(derandomize=True, deadline=None, max_examples=30)


@pytest.fixture(scope="module")
def sdp():
    """The SDP M_c of the paper's A_d, computed once (it is the slow call)."""
    return sdp_mc(A_D)


# --------------------------------------------------------------------------
# helpers and strategies
# --------------------------------------------------------------------------


def rotation(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def well_conditioned(n: int, rng: np.random.Generator) -> np.ndarray:
    """Q1 diag(s) Q2 with s in [0.5, 2]: condition number at most 4."""
    Q1, _ = np.linalg.qr(rng.standard_normal((n, n)))
    Q2, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return Q1 @ np.diag(rng.uniform(0.5, 2.0, n)) @ Q2


def similar(D: np.ndarray, S: np.ndarray) -> np.ndarray:
    return S @ D @ np.linalg.inv(S)


def stable_part(n: int, radius: float, rng: np.random.Generator) -> np.ndarray:
    """A random n x n matrix of spectral radius ``radius`` < 1."""
    G = rng.standard_normal((n, n))
    return G * (radius / np.max(np.abs(np.linalg.eigvals(G))))


seeds = st.integers(0, 2**32 - 1)


@st.composite
def unit_circle_parts(draw) -> tuple[np.ndarray, int]:
    """An orthogonal block-diagonal matrix (rotations, +1's, -1's) and its size.

    Distinct rotation angles are at least 0.3 apart (or exactly equal, a
    semisimple double pair), and away from 0 and pi, so that distinct
    unit-circle eigenvalues are far apart compared with the tolerances.
    """
    n_rot = draw(st.integers(0, 2))
    base = draw(st.floats(0.2, 1.2))
    blocks: list[np.ndarray] = []
    theta = base
    for _ in range(n_rot):
        blocks.append(rotation(theta))
        theta += draw(st.sampled_from([0.0, 0.3, 0.45, 0.6]))
    blocks += [np.eye(1)] * draw(st.integers(0, 3))
    blocks += [-np.eye(1)] * draw(st.integers(0, 2))
    if not blocks:
        return np.zeros((0, 0)), 0
    C = scipy.linalg.block_diag(*blocks)
    return C, C.shape[0]


@st.composite
def marginally_stable(draw) -> tuple[np.ndarray, int]:
    """S blockdiag(orthogonal part, strictly stable part) S^{-1}, and the unit-circle count."""
    C, r = draw(unit_circle_parts())
    ns = draw(st.integers(1, 4))
    radius = draw(st.floats(0.05, 0.9))
    rng = np.random.default_rng(draw(seeds))
    D = scipy.linalg.block_diag(C, stable_part(ns, radius, rng)) if r else stable_part(ns, radius, rng)
    S = well_conditioned(D.shape[0], rng)
    return similar(D, S), r


def jordan_on_circle(kind: str, theta: float = 0.9, coupling: float = 1.0) -> np.ndarray:
    if kind == "+1":
        return np.array([[1.0, coupling], [0.0, 1.0]])
    if kind == "-1":
        return np.array([[-1.0, coupling], [0.0, -1.0]])
    R = rotation(theta)
    return np.block([[R, coupling * np.eye(2)], [np.zeros((2, 2)), R]])


# --------------------------------------------------------------------------
# marginal stability (footnote 1; semisimple, not "simple")
# --------------------------------------------------------------------------


def test_paper_A_d_is_marginally_stable():
    ms = marginal_stability(A_D)
    assert ms.holds
    assert ms.reason == ""
    # the paper: three eigenvalues on the unit circle, nine inside
    assert ms.n_on_circle == 3
    assert ms.spectral_radius == pytest.approx(1.0, abs=1e-12)
    moduli = np.sort(np.abs(ms.eigenvalues))
    assert np.all(moduli[:9] < 0.99)
    np.testing.assert_allclose(moduli[9:], 1.0, atol=1e-12)


def test_paper_A_d_has_a_defective_eigenvalue_inside_the_disk():
    # The per-axis filter block [[alpha, beta], [0, alpha]] is a 2x2 Jordan
    # block: alpha has algebraic multiplicity 6 and geometric multiplicity 3.
    eig = np.linalg.eigvals(A_D)
    assert np.sum(np.abs(eig - ALPHA) < 1e-6) == 6
    s = np.linalg.svd(A_D - ALPHA * np.eye(12), compute_uv=False)
    assert s[8] > 0.1 and s[9] < 1e-12  # rank 9: nullity 3 < 6
    for a in range(3):
        block = A_D[np.ix_([6 + a, 9 + a], [6 + a, 9 + a])]
        np.testing.assert_allclose(np.diag(block), [ALPHA, ALPHA], rtol=1e-13)
        assert block[1, 0] == 0.0 and block[0, 1] > 0.1  # beta = 0.30
    # ... and marginal stability is not disturbed by it
    assert marginal_stability(A_D).holds


def test_rotation_and_plus_minus_one_under_similarity():
    rng = np.random.default_rng(7)
    D = scipy.linalg.block_diag(rotation(0.8), 1.0, -1.0, stable_part(3, 0.7, rng))
    A = similar(D, well_conditioned(7, rng))
    ms = marginal_stability(A)
    assert ms.holds, ms.reason
    assert ms.n_on_circle == 4
    assert ms.reason == ""


def test_defective_eigenvalue_inside_the_disk_is_accepted():
    D = scipy.linalg.block_diag(np.array([[0.5, 1.0], [0.0, 0.5]]), 1.0)
    assert marginal_stability(D).holds
    rng = np.random.default_rng(3)
    assert marginal_stability(similar(D, well_conditioned(3, rng))).holds


def test_semisimple_repeated_unit_eigenvalue_is_accepted():
    # like the paper's triple eigenvalue 1, but under a non-orthogonal similarity
    rng = np.random.default_rng(11)
    D = scipy.linalg.block_diag(np.eye(3), rotation(1.0), rotation(1.0), 0.3)
    ms = marginal_stability(similar(D, well_conditioned(8, rng)))
    assert ms.holds, ms.reason
    assert ms.n_on_circle == 7


@SETTINGS
@given(marginally_stable())
def test_random_marginally_stable_accepted(case):
    A, r = case
    ms = marginal_stability(A)
    assert ms.holds, ms.reason
    assert ms.n_on_circle == r
    assert ms.reason == ""
    assert ms.spectral_radius <= 1 + 1e-9


def test_unstable_eigenvalue_is_rejected():
    ms = marginal_stability(np.diag([1.01, 0.5, 1.0]))
    assert not ms.holds
    assert ms.spectral_radius == pytest.approx(1.01, rel=1e-15, abs=0)
    assert "unstable" in ms.reason and "1.01" in ms.reason


@pytest.mark.parametrize("kind", ["+1", "-1", "complex"])
def test_jordan_block_on_circle_is_rejected(kind):
    J = jordan_on_circle(kind)
    A = scipy.linalg.block_diag(J, 0.5)
    for M in (J, A):
        ms = marginal_stability(M)
        assert not ms.holds
        assert "not semisimple" in ms.reason and "Jordan" in ms.reason
        assert ms.departure > ms.normality_tol


@pytest.mark.parametrize("kind", ["+1", "-1", "complex"])
def test_jordan_block_on_circle_under_similarity_is_rejected(kind):
    rng = np.random.default_rng(5)
    D = scipy.linalg.block_diag(jordan_on_circle(kind), stable_part(2, 0.6, rng))
    A = similar(D, well_conditioned(D.shape[0], rng))
    ms = marginal_stability(A)
    assert not ms.holds
    assert "not semisimple" in ms.reason


@SETTINGS
@given(
    st.sampled_from(["+1", "-1", "complex"]),
    st.floats(0.3, 2.8),
    st.floats(0.01, 1.0),
    st.integers(1, 3),
    seeds,
)
def test_random_jordan_block_on_circle_is_rejected(kind, theta, coupling, ns, seed):
    rng = np.random.default_rng(seed)
    D = scipy.linalg.block_diag(
        jordan_on_circle(kind, theta, coupling), 1.0, stable_part(ns, 0.8, rng)
    )
    A = similar(D, well_conditioned(D.shape[0], rng))
    ms = marginal_stability(A)
    assert not ms.holds
    assert ms.reason
    with pytest.raises(NotMarginallyStableError):
        lyapunov_mc(A)


def test_three_by_three_jordan_block_at_one_is_rejected():
    rng = np.random.default_rng(2)
    J = np.eye(3) + np.diag([1.0, 1.0], 1)
    for M in (J, similar(J, well_conditioned(3, rng))):
        ms = marginal_stability(M)
        assert not ms.holds and ms.reason


# --------------------------------------------------------------------------
# controllability (PBH)
# --------------------------------------------------------------------------


def pbh_margin(A, B, eigenvalues):
    n = A.shape[0]
    scale = np.linalg.norm(np.hstack([A, B]), 2)
    return min(
        np.linalg.svd(np.hstack([A - lam * np.eye(n), B]), compute_uv=False)[-1] for lam in eigenvalues
    ) / scale


def test_paper_pair_is_controllable():
    c = controllability(A_D, B_D)
    assert c.holds
    assert c.n == 12
    assert c.pbh_margin > 1e-3
    # the margin is the definition, evaluated at the exact eigenvalues 1, e^{-d h}, alpha
    exact = [1.0, *(math.exp(-d * PAPER.h) for d in PAPER_DRAG), ALPHA]
    assert c.pbh_margin == pytest.approx(pbh_margin(A_D, B_D, exact), rel=1e-6, abs=0)
    assert c.kalman_rank == 12
    assert np.linalg.matrix_rank(control.ctrb(A_D, B_D)) == 12


def test_pair_without_z_input_is_not_controllable():
    B = B_D[:, :2]  # thrust only along x and y: the z axis cannot be steered
    c = controllability(A_D, B)
    assert not c.holds
    assert c.pbh_margin <= 1e-10
    z_spectrum = [1.0, math.exp(-PAPER_DRAG[2] * PAPER.h), ALPHA]
    assert min(abs(c.worst_eigenvalue - z) for z in z_spectrum) < 1e-6
    # PBH fails at the reported eigenvalue
    M = np.hstack([A_D - c.worst_eigenvalue * np.eye(12), B])
    assert np.linalg.svd(M, compute_uv=False)[-1] < 1e-10
    # the four z states are unreachable
    assert c.kalman_rank == 8
    assert np.linalg.matrix_rank(control.ctrb(A_D, B)) == 8


def test_textbook_double_integrator():
    h = 0.1
    A = np.array([[1.0, h], [0.0, 1.0]])
    assert controllability(A, [[h * h / 2], [h]]).holds  # force input
    assert controllability(A, [[0.0], [1.0]]).holds
    c = controllability(A, [[1.0], [0.0]])  # input on position only
    assert not c.holds
    assert c.worst_eigenvalue == pytest.approx(1.0)
    assert c.kalman_rank == 1


def test_repeated_eigenvalue_needs_as_many_inputs():
    # geometric multiplicity 2 of eigenvalue 1 and one input: never controllable
    c = controllability(np.eye(2), [[1.0], [2.0]])
    assert not c.holds and c.worst_eigenvalue == pytest.approx(1.0)
    assert controllability(np.eye(2), np.eye(2)).holds
    assert controllability([[1.0, 0.0], [0.0, 0.5]], [1.0, 1.0]).holds  # 1-D B is a column


# --------------------------------------------------------------------------
# M_c, eq. (Mc)
# --------------------------------------------------------------------------


def check_mc(A, res, *, rel_tol, n_zero=None, zero_tol=1e-9):
    M = res.M_c
    np.testing.assert_array_equal(M, M.T)
    w = np.linalg.eigvalsh(M)
    assert w[0] == pytest.approx(1.0, rel=1e-12, abs=0)  # normalisation
    assert w[0] > 0
    assert res.condition_number == pytest.approx(w[-1] / w[0], rel=1e-12, abs=0)
    N = A.T @ M @ A - M
    lam = np.linalg.eigvalsh(0.5 * (N + N.T))
    assert lam[-1] <= rel_tol * w[-1]
    assert res.residual == pytest.approx(lam[-1] / w[-1], rel=1e-6, abs=1e-15)
    if n_zero is not None:
        near_zero = np.abs(lam) <= zero_tol * w[-1]
        assert near_zero.sum() == n_zero
        assert np.all(lam[~near_zero] < -1e-6 * w[-1])
    return lam


def test_lyapunov_mc_paper():
    res = LYAP
    assert res.method == "lyapunov" and res.status == "optimal"
    check_mc(A_D, res, rel_tol=1e-12, n_zero=3)
    # the three null directions are the position errors (A_d e_p = e_p)
    N = A_D.T @ res.M_c @ A_D - res.M_c
    np.testing.assert_allclose(N[:, 0:3], 0.0, atol=1e-12 * np.linalg.norm(res.M_c, 2))


def test_sdp_mc_paper(sdp):
    assert sdp.method == "sdp"
    assert sdp.status in ("optimal", "optimal_inaccurate")
    check_mc(A_D, sdp, rel_tol=1e-9, n_zero=3, zero_tol=1e-7)
    N = A_D.T @ sdp.M_c @ A_D - sdp.M_c
    np.testing.assert_allclose(N[:, 0:3], 0.0, atol=1e-7 * np.linalg.norm(sdp.M_c, 2))


def test_sdp_minimises_condition_number(sdp):
    assert sdp.condition_number <= LYAP.condition_number * (1 + 1e-6)


@pytest.mark.filterwarnings("ignore:Solution may be inaccurate")
def test_sdp_mc_small_known_optima():
    # normal A with spectral radius 1: M = I is feasible, so the optimum is 1
    res = sdp_mc(np.diag([1.0, -1.0, 0.5]))
    check_mc(np.diag([1.0, -1.0, 0.5]), res, rel_tol=1e-9)
    assert res.condition_number == pytest.approx(1.0, abs=1e-6)
    # A = S D S^{-1} with D orthogonal + stable: S^{-T} S^{-1} is feasible with cond(S)^2
    rng = np.random.default_rng(4)
    S = well_conditioned(4, rng)
    A = similar(scipy.linalg.block_diag(rotation(0.5), 1.0, 0.4), S)
    res = sdp_mc(A)
    # Clarabel reports "optimal_inaccurate" here; the docstring promises ~1e-8
    assert res.status in ("optimal", "optimal_inaccurate")
    check_mc(A, res, rel_tol=1e-8)
    assert res.condition_number <= np.linalg.cond(S) ** 2 * (1 + 1e-6)


@SETTINGS
@given(marginally_stable())
def test_lyapunov_mc_random(case):
    A, r = case
    res = lyapunov_mc(A)
    check_mc(A, res, rel_tol=1e-12, n_zero=r, zero_tol=1e-11)


@pytest.mark.parametrize("kind", ["+1", "-1", "complex"])
def test_lyapunov_mc_rejects_jordan_block_on_circle(kind):
    A = scipy.linalg.block_diag(jordan_on_circle(kind), 0.5)
    with pytest.raises(NotMarginallyStableError, match="not semisimple"):
        lyapunov_mc(A)
    with pytest.raises(ValueError):
        lyapunov_mc(A)


def test_lyapunov_mc_rejects_unstable():
    with pytest.raises(NotMarginallyStableError, match="unstable"):
        lyapunov_mc(np.diag([1.01, 0.5]))


def test_naive_discrete_lyapunov_cannot_give_mc():
    # A_d has the eigenvalue 1, so A^T M A - M = -I has no solution: whatever
    # solve_discrete_lyapunov returns is not an M_c.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            P = scipy.linalg.solve_discrete_lyapunov(A_D.T, np.eye(12))
        except (np.linalg.LinAlgError, ValueError):
            return
    P = 0.5 * (P + P.T)
    residual = np.max(np.abs(A_D.T @ P @ A_D - P + np.eye(12)))
    positive_definite = bool(np.all(np.linalg.eigvalsh(P) > 0))
    assert residual > 0.1 or not positive_definite


# --------------------------------------------------------------------------
# unit_circle_split
# --------------------------------------------------------------------------


def check_split(A, r_expected):
    S, r = unit_circle_split(A)
    n = A.shape[0]
    assert r == r_expected
    D = np.linalg.solve(S, A @ S)
    tol = 1e-12 * np.linalg.cond(S) * max(1.0, np.linalg.norm(A, 2))
    assert np.max(np.abs(D[:r, r:]), initial=0.0) <= tol
    assert np.max(np.abs(D[r:, :r]), initial=0.0) <= tol
    np.testing.assert_allclose(np.abs(np.linalg.eigvals(D[:r, :r])), 1.0, atol=1e-9)
    if r < n:
        assert np.max(np.abs(np.linalg.eigvals(D[r:, r:]))) < 1 - 1e-6


def test_unit_circle_split_paper():
    check_split(A_D, 3)


@SETTINGS
@given(marginally_stable())
def test_unit_circle_split_random(case):
    A, r = case
    check_split(A, r)


# --------------------------------------------------------------------------
# small gain, eqs. (kappa), (smallgain), (Mq)
# --------------------------------------------------------------------------


def check_small_gain(A, B, M_c, frac):
    sg = small_gain(A, B, M_c, kappa_fraction=frac)
    G = B.T @ M_c @ B
    lam_max = np.linalg.eigvalsh(0.5 * (G + G.T))[-1]
    assert sg.kappa_sup == pytest.approx(1.0 / lam_max, rel=1e-12, abs=0)
    assert 0 < sg.kappa < sg.kappa_sup
    assert sg.kappa * lam_max == pytest.approx(frac, rel=1e-12, abs=0)
    # eq. (kappa): kappa B^T M_c B < I
    assert np.linalg.eigvalsh(np.eye(B.shape[1]) - sg.kappa * G)[0] > 0
    np.testing.assert_allclose(sg.K, -sg.kappa * B.T @ M_c @ A, rtol=1e-13, atol=1e-15)
    Acl = A + B @ sg.K
    rho = np.max(np.abs(np.linalg.eigvals(Acl)))
    assert rho < 1
    assert sg.closed_loop_radius == pytest.approx(rho, rel=1e-12, abs=0)
    np.testing.assert_array_equal(sg.M_q, sg.M_q.T)
    assert np.linalg.eigvalsh(sg.M_q)[0] > 0
    residual = Acl.T @ sg.M_q @ Acl - sg.M_q + np.eye(A.shape[0])
    assert np.max(np.abs(residual)) <= 1e-9 * np.linalg.norm(sg.M_q, 2)
    return sg


def test_small_gain_paper_lyapunov():
    sg = check_small_gain(A_D, B_D, LYAP.M_c, 0.5)
    assert sg.kappa == pytest.approx(0.5 * sg.kappa_sup, rel=1e-15, abs=0)


def test_small_gain_paper_sdp(sdp):
    check_small_gain(A_D, B_D, sdp.M_c, 0.5)


@SETTINGS
@given(st.floats(0.02, 0.98))
def test_small_gain_fractions(frac):
    check_small_gain(A_D, B_D, LYAP.M_c, frac)


def test_small_gain_default_fraction_is_half():
    sg = small_gain(A_D, B_D, LYAP.M_c)
    assert sg.kappa == pytest.approx(0.5 * sg.kappa_sup, rel=1e-15, abs=0)


@pytest.mark.parametrize("base", [InvalidParameterError, MpcCertError, ValueError])
@pytest.mark.parametrize("frac", [1.0, 1.0 + 1e-15, 1.5, 0.0, -0.5])
def test_small_gain_rejects_fraction_outside_open_interval(frac, base):
    # kappa = 1.0 * kappa_sup would make eq. (kappa) an equality: rejected
    with pytest.raises(base, match=r"^kappa_fraction must"):
        small_gain(A_D, B_D, LYAP.M_c, kappa_fraction=frac)


@pytest.mark.parametrize("frac", [float("nan"), float("inf")])
def test_small_gain_rejects_non_finite_fraction(frac):
    with pytest.raises(NonFiniteError, match=r"^kappa_fraction must be finite"):
        small_gain(A_D, B_D, LYAP.M_c, kappa_fraction=frac)


def test_small_gain_uncontrollable_pair():
    # the z axis keeps its eigenvalue 1 whatever K is
    with pytest.raises(UncontrollableError, match="not Schur"):
        small_gain(A_D, B_D[:, :2], LYAP.M_c)


def test_small_gain_rejects_M_c_of_wrong_size():
    with pytest.raises(DimensionError, match="M_c"):
        small_gain(A_D, B_D, np.eye(11))


def test_small_gain_rejects_indefinite_M_c():
    with pytest.raises(MpcCertError, match="M_c"):
        small_gain(A_D, B_D, -LYAP.M_c)


# --------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------

A_FUNCTIONS = {
    "marginal_stability": marginal_stability,
    "lyapunov_mc": lyapunov_mc,
    "sdp_mc": sdp_mc,
    "unit_circle_split": unit_circle_split,
    "controllability": lambda A: controllability(A, np.ones((np.shape(A)[0], 1))),
    "small_gain": lambda A: small_gain(A, np.ones((np.shape(A)[0], 1)), np.eye(np.shape(A)[0])),
}


@pytest.mark.parametrize("base", [DimensionError, MpcCertError, ValueError])
@pytest.mark.parametrize("name", sorted(A_FUNCTIONS))
@pytest.mark.parametrize("shape", [(3, 4), (4,), (2, 2, 2)])
def test_non_square_A(name, shape, base):
    found = re.escape(str(shape))
    with pytest.raises(base, match=rf"^A: expected a square matrix \(n, n\) but found {found}"):
        A_FUNCTIONS[name](np.zeros(shape))


@pytest.mark.parametrize("base", [NonFiniteError, MpcCertError, ValueError])
@pytest.mark.parametrize("name", sorted(A_FUNCTIONS))
@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_A(name, bad, base):
    A = np.eye(3) * 0.5
    A[1, 2] = bad
    with pytest.raises(base, match=r"^A must be finite; entry \(1, 2\)"):
        A_FUNCTIONS[name](A)


B_FUNCTIONS = {
    "controllability": lambda B: controllability(A_D, B),
    "small_gain": lambda B: small_gain(A_D, B, LYAP.M_c),
}


@pytest.mark.parametrize("base", [DimensionError, MpcCertError, ValueError])
@pytest.mark.parametrize("name", sorted(B_FUNCTIONS))
@pytest.mark.parametrize(
    "shape, reported",
    [((11, 3), (11, 3)), ((13, 3), (13, 3)), ((11,), (11, 1)), ((12, 3, 1), (12, 3, 1))],
)
def test_B_with_wrong_rows(name, shape, reported, base):
    # a 1-D B is read as one input column, and reported as such
    found = re.escape(str(reported))
    with pytest.raises(base, match=rf"^B: expected shape \(12, m\) but found {found}"):
        B_FUNCTIONS[name](np.zeros(shape))


@pytest.mark.parametrize("base", [NonFiniteError, MpcCertError, ValueError])
@pytest.mark.parametrize("name", sorted(B_FUNCTIONS))
def test_non_finite_B(name, base):
    B = np.array(B_D)
    B[10, 1] = float("nan")
    with pytest.raises(base, match=r"^B must be finite; entry \(10, 1\)"):
        B_FUNCTIONS[name](B)


@pytest.mark.parametrize("base", [NonFiniteError, ValueError])
def test_non_finite_M_c(base):
    M = np.array(LYAP.M_c)
    M[0, 0] = float("nan")
    with pytest.raises(base, match=r"^M_c must be finite"):
        small_gain(A_D, B_D, M)


@pytest.mark.parametrize("base", [DimensionError, ValueError])
def test_non_square_M_c(base):
    with pytest.raises(base, match=r"^M_c: expected a square matrix"):
        small_gain(A_D, B_D, np.zeros((12, 11)))


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"circle_tol": 0.0}, "circle_tol"),
        ({"circle_tol": float("nan")}, "circle_tol"),
        ({"normality_tol": -1.0}, "normality_tol"),
    ],
)
def test_bad_tolerances(kwargs, name):
    with pytest.raises(ValueError, match=rf"^{name} must"):
        marginal_stability(A_D, **kwargs)


def test_kalman_rank_matches_python_control():
    import control

    rng = np.random.default_rng(7)
    for n, m in ((4, 1), (6, 2), (12, 3)):
        A = rng.standard_normal((n, n))
        B = rng.standard_normal((n, m))
        B_deficient = np.zeros((n, m))
        B_deficient[0] = 1.0
        A_diag = np.diag(np.arange(1.0, n + 1))
        for A_, B_ in ((A, B), (A_diag, B_deficient)):
            expected = int(np.linalg.matrix_rank(np.asarray(control.ctrb(A_, B_))))
            assert controllability(A_, B_).kalman_rank == expected
