"""Tests of mpccert.mpc: the tracking MPC of Theorem 3, eq. (stable MPC problem 1_final).

What is checked, and against what:

* the two back ends (the Clarabel data of ``_FastProblem`` and the DPP cvxpy
  problem) solve the same problem: equal optimal costs; the first inputs are
  compared as well (the 1e-6 agreement asked for does not hold between the
  two Clarabel back ends, see ``test_backends_agree_on_first_input_to_1e_6``;
  the active-set back end meets it, ``tests/test_active_set.py``);
* a solution satisfies the input set U'_{i|k} of Lemmas 2-3 (eqs. R-, R+,
  :func:`mpccert.constraints.input_set_bounds`) at every prediction step, and
  conversely any sequence built inside U'_{i|k} step by step is feasible for
  the fast problem's data (its rows, cones and objective), with a cost that
  is not below the optimum;
* the prediction obeys the dynamics and ``step.cost`` is J of the definition;
* the fallback sat(Kx) lies in U'_{0|k} for every admissible state, and a
  saturation level above the certified u_max does not;
* solver failures are recorded and handled; bad input is rejected.

States are constructed, not filtered: a_d and eta are points of rho(k) P
obtained by scaling a direction with the polytope's gauge, p~ and v~ are of
the size met in the paper's run (|components| <= 5).
"""

from __future__ import annotations

import dataclasses
import math
import types

import cvxpy as cp
import daqp
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from mpccert import OuterLoopModel, certify
from mpccert.certificate import Certificate
from mpccert.constraints import input_set_bounds
from mpccert.errors import DimensionError, InvalidParameterError, NonFiniteError
from mpccert.layout import ACCELERATION, FILTER, INPUT_DIM, STATE_DIM
from mpccert.mpc import CONTROLLERS, MPCStep, TrackingMPC
from mpccert.outcomes import CLARABEL_STATUS, CVXPY_STATUS, SolveAttempt, SolvePath, SolveStatus
from mpccert.scenario import controller_certificate
from mpccert.polytope import cube, dodecahedron
from mpccert.simulate import initial_error_at_rest

pytestmark = pytest.mark.filterwarnings("ignore:Solution may be inaccurate:UserWarning")

NAMES = list(CONTROLLERS)  # "c-mpc", "d-mpc", "baseline"
TIGHT = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}

# Few examples: every example costs one or two conic solves (3-15 ms each).
FEW = settings(deadline=None, max_examples=10, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def certs(paper):
    return {name: controller_certificate(paper, name) for name in NAMES}


@pytest.fixture(scope="module")
def fast(certs):
    # The interior-point path itself: its screen (tested in its own section
    # below) would otherwise solve the inactive-constraint states first.
    return {name: TrackingMPC(c, screen=False) for name, c in certs.items()}


@pytest.fixture(scope="module")
def screened(certs):
    return {name: TrackingMPC(c) for name, c in certs.items()}


@pytest.fixture(scope="module")
def cvx(certs):
    return {name: TrackingMPC(c, backend="cvxpy") for name, c in certs.items()}


@pytest.fixture(scope="module")
def scaled(certs):
    return {name: TrackingMPC(c, scale_floor=50.0, screen=False) for name, c in certs.items()}


@pytest.fixture(scope="module")
def fast_tight(certs):
    return {name: TrackingMPC(c, solver_settings=TIGHT, screen=False) for name, c in certs.items()}


@pytest.fixture(scope="module")
def cvx_tight(certs):
    return {name: TrackingMPC(c, backend="cvxpy", solver_settings=TIGHT) for name, c in certs.items()}


# ------------------------------------------------------------------ states
def _into_polytope(direction: np.ndarray, F: np.ndarray, radius: float) -> np.ndarray:
    """The point of gauge ``radius`` (w.r.t. the rows F) in the given direction."""
    if not np.linalg.norm(direction) > 1e-3:
        direction = np.array([1.0, 0.0, 0.0])
    return direction / np.max(np.abs(F @ direction)) * radius


def _steps(cert: Certificate) -> int:
    return cert.rho_k.size - cert.horizon


@st.composite
def admissible_states(draw, cert: Certificate, pv_bound: float = 5.0, k_range: tuple[int, int] | None = None):
    """(x, k) with a_d, eta in rho(k) P and |p~|, |v~| components <= pv_bound."""
    lo, hi = k_range if k_range is not None else (0, _steps(cert) - 1)
    k = draw(st.integers(lo, hi))
    comp = st.floats(-pv_bound, pv_bound, allow_nan=False, allow_infinity=False)
    unit = st.floats(-1.0, 1.0, allow_nan=False)
    x = np.zeros(STATE_DIM)
    x[:6] = draw(st.lists(comp, min_size=6, max_size=6))
    F = cert.polytope.rows
    for block in (ACCELERATION, FILTER):
        d = np.array(draw(st.lists(unit, min_size=3, max_size=3)))
        x[block] = _into_polytope(d, F, float(cert.rho_k[k]) * draw(st.floats(0.0, 1.0)))
    return x, k


def random_admissible(rng: np.random.Generator, cert: Certificate, n: int, pv_bound: float = 5.0):
    """n seeded admissible states (x, k), same construction as :func:`admissible_states`."""
    F = cert.polytope.rows
    out = []
    for _ in range(n):
        k = int(rng.integers(0, _steps(cert)))
        x = np.zeros(STATE_DIM)
        x[:6] = rng.uniform(-pv_bound, pv_bound, 6)
        for block in (ACCELERATION, FILTER):
            x[block] = _into_polytope(rng.normal(size=3), F, float(cert.rho_k[k]) * rng.uniform(0.0, 1.0))
        out.append((x, k))
    return out


# ------------------------------------------------------------------ helpers
def gap_allowance(x: np.ndarray, J: float, *, scale_floor: float = 1.0) -> float:
    """What Clarabel's stopping rule lets an optimal cost be off by (default tolerances, with headroom).

    Clarabel stops when the duality gap is below ``tol_gap_abs`` (1e-8) or
    ``tol_gap_rel`` (1e-8) times the objective, on the scaled problem whose
    cost is ``J / s^2``: unscaled, ``1e-8 J`` or ``1e-8 s^2``.  Allowed here:
    ``1e-6 J + 1e-7 s^2``.
    """
    s = max(float(np.linalg.norm(x)), scale_floor)
    return 1e-6 * abs(J) + 1e-7 * s**2


def rollout(cert: Certificate, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
    xs = [np.asarray(x0, dtype=float)]
    for u in U:
        xs.append(cert.A_d @ xs[-1] + cert.B_d @ u)
    return np.array(xs)


def J_definition(cert: Certificate, X: np.ndarray, U: np.ndarray) -> float:
    """J of eq. (stable MPC problem 1_final), written out from the paper."""
    stage = sum(float(X[i] @ cert.Q @ X[i] + U[i] @ cert.R @ U[i]) for i in range(len(U)))
    xN = X[-1]
    W = float(xN @ cert.M_q @ xN) + cert.lam * float(xN @ cert.M_c @ xN) ** 1.5
    return stage + cert.theta * W


def u_prime_bounds(cert: Certificate, X: np.ndarray, k: int, i: int):
    """U'_{i|k} (eqs. R-, R+) at the predicted a_d,i and eta_i."""
    rho = cert.rho_k
    return input_set_bounds(
        cert.polytope.rows, X[i, ACCELERATION], X[i, FILTER], rho[k + i], rho[k + i + 1], cert.model.h_over_gamma
    )


def point_of_u_prime(rng: np.random.Generator, F: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """A random convex combination of 4 boundary points of {lower <= F u <= upper}.

    Each boundary point is the projection (DAQP, a QP solved exactly by its
    active set) of a far point in a random direction: a vertex, an edge or a
    face point of U'.  (HiGHS LP vertices served before; 80 LPs per sequence
    made the test 10 times slower.)
    """
    scale = float(np.max(np.abs(np.concatenate([lower, upper]))))
    points = []
    for _ in range(4):
        d = rng.normal(size=3)
        far = 1e3 * scale * d / np.linalg.norm(d)
        u, _, flag, _ = daqp.solve(np.eye(3), -far, np.array(F, dtype=float), np.array(upper, dtype=float),
                                   np.array(lower, dtype=float), np.zeros(F.shape[0], dtype=np.int32))
        assert flag == 1, f"U' is empty or DAQP failed (exit flag {flag})"
        points.append(np.asarray(u))
    w = rng.dirichlet(np.ones(len(points)))
    return w @ np.array(points)


def greedy_sequence(cert: Certificate, x0: np.ndarray, k: int, rng: np.random.Generator | None):
    """u_i in U'_{i|k} chosen step by step: the fallback sat(K x_i) (rng None) or a random LP point."""
    F = cert.polytope.rows
    X = [np.asarray(x0, dtype=float)]
    U = []
    for i in range(cert.horizon):
        Xa = np.array(X)
        b = u_prime_bounds(cert, Xa, k, i)
        u = cert.saturated_gain(X[-1]) if rng is None else point_of_u_prime(rng, F, b.lower, b.upper)
        Fu = F @ u
        scale = float(cert.rho_k[k + i])
        assert np.all(Fu >= b.lower - 1e-9 * scale) and np.all(Fu <= b.upper + 1e-9 * scale)
        U.append(u)
        X.append(cert.A_d @ X[-1] + cert.B_d @ u)
    return np.array(X), np.array(U)


def assert_rows_hold(cert: Certificate, X: np.ndarray, U: np.ndarray, k: int, rtol: float) -> None:
    """The rows of the fast problem: |F u_i| <= rho_i, |F a_d,i+1| <= rho_i+1, |F eta_i+1| <= rho_i+1."""
    F = cert.polytope.rows
    rho = cert.rho_k[k : k + cert.horizon + 1]
    for i in range(cert.horizon):
        assert np.max(np.abs(F @ U[i])) <= rho[i] * (1 + rtol), f"input row, i={i}"
        assert np.max(np.abs(F @ X[i + 1, ACCELERATION])) <= rho[i + 1] * (1 + rtol), f"a_d row, i={i + 1}"
        assert np.max(np.abs(F @ X[i + 1, FILTER])) <= rho[i + 1] * (1 + rtol), f"eta row, i={i + 1}"


def fast_data_check(mpc: TrackingMPC, x0: np.ndarray, k: int, X: np.ndarray, U: np.ndarray, rtol: float) -> float:
    """Put (X, U) into the fast problem's Clarabel data of step (x0, k) and check the cones.

    ``mpc.step(x0, k)`` leaves the right-hand side ``b`` of that step in
    ``mpc._problem.b`` (scaled by ``s = max(|x0|, scale_floor)``).  The
    scaled point is ``z' = [U/s, X_1..N/s, sigma/s, tau/s^2]`` with
    ``sigma = |L x_N|``, ``tau = sigma^3``.  Returns the unscaled objective
    ``s^2 (z'Pz/2 + q'z) + x0'Q x0``, which must equal J.
    """
    prob = mpc._problem
    cert = mpc.certificate
    s = max(float(np.linalg.norm(x0)), mpc._scale_floor)
    sigma = math.sqrt(float(X[-1] @ cert.M_c @ X[-1]))
    z = np.concatenate([U.ravel() / s, X[1:].ravel() / s, [sigma / s, sigma**3 / s**2]])
    slack = prob.b - prob.A @ z
    nx = prob.nx
    lin = prob._lin
    n_lin = lin.stop - lin.start
    scale_b = float(np.max(np.abs(prob.b)))
    assert np.max(np.abs(slack[:nx])) <= 1e-9 * max(1.0, scale_b), "dynamics rows"
    assert np.min(slack[lin]) >= -rtol * scale_b, "polytope rows"
    soc = slack[nx + n_lin : nx + n_lin + 1 + STATE_DIM]
    assert soc[0] >= np.linalg.norm(soc[1:]) * (1 - 1e-12) - 1e-12, "second-order cone"
    pw = slack[-3:]
    assert pw[0] >= 0 and pw[1] > 0
    assert pw[0] * pw[1] ** 2 >= abs(pw[2]) ** 3 * (1 - 1e-9) - 1e-15, "power cone (1/3)"
    P = prob.P.toarray()
    P = P + P.T - np.diag(np.diag(P))
    return float(s**2 * (0.5 * z @ P @ z + prob.q @ z) + x0 @ cert.Q @ x0)


# ================================================================= back ends
@pytest.mark.parametrize("name", NAMES)
def test_cvxpy_problem_is_dpp(name, cvx):
    assert cvx[name]._problem.problem.is_dpp()


def test_controller_certificates_use_the_papers_sets(certs, paper):
    assert certs["c-mpc"].polytope.name == "dodecahedron"
    assert certs["d-mpc"].polytope.name == "cube" and certs["baseline"].polytope.name == "cube"
    np.testing.assert_array_equal(certs["c-mpc"].polytope.rows, dodecahedron().rows)
    np.testing.assert_array_equal(certs["d-mpc"].polytope.rows, cube().rows)
    with pytest.raises(InvalidParameterError, match="controller"):
        controller_certificate(paper, "e-mpc")


@pytest.mark.parametrize("tolerances", ["default", "tight"])
@pytest.mark.parametrize("name", NAMES)
@FEW
@given(data=st.data())
def test_backends_agree_on_optimal_cost(name, tolerances, certs, fast, cvx, fast_tight, cvx_tight, data):
    """Both back ends minimise the same J: optimal costs agree to 1e-6 (relative; see gap_allowance).

    A formulation difference (a constraint row, the scaling of the power
    cone, a weight) changes the optimal cost by far more.  Measured: 7.5e-9
    at Clarabel's default tolerances, 2.2e-10 at 1e-10.  The first inputs
    do not agree to 1e-6 (``test_backends_agree_on_first_input_to_1e_6``);
    no looser input tolerance is asserted here, since none follows from the
    solvers' stopping rules.
    """
    f, c = (fast, cvx) if tolerances == "default" else (fast_tight, cvx_tight)
    x, k = data.draw(admissible_states(certs[name]))
    a, b = f[name].step(x, k), c[name].step(x, k)
    assume(a.optimal and b.optimal)
    assert abs(a.cost - b.cost) <= gap_allowance(x, b.cost)


@pytest.mark.xfail(
    strict=True,
    reason=(
        "the first inputs of the two back ends differ by up to ~2e-5 (5e-5 in larger samples) at 1e-10 "
        "tolerances and ~1e-3 (1.6e-2) at Clarabel's defaults; 8-21% of admissible states exceed 1e-6, "
        "while the optimal costs agree to <1e-8: J is flat along the difference (curvature ~ 2R = 0.02 "
        "against J ~ 1e5), so a relative gap tolerance cannot pin u_0 to 1e-6. The active-set back end does "
        "(tests/test_active_set.py::test_first_input_agrees_with_a_tight_solve_to_1e_6)"
    ),
)
@pytest.mark.parametrize("tolerances", ["default", "tight"])
def test_backends_agree_on_first_input_to_1e_6(tolerances, certs):
    """The claim, over 30 seeded states per controller; the first state that breaks it ends the test.

    (Stopping there gives the same verdict as the whole sample, in a
    fraction of the time: the assertion holds only if no state breaks it.)
    """
    opts = None if tolerances == "default" else TIGHT
    for name in NAMES:
        # fresh instances: the cvxpy back end depends on its history (test_step_does_not_depend_on_history)
        f = TrackingMPC(certs[name], solver_settings=opts)
        c = TrackingMPC(certs[name], backend="cvxpy", solver_settings=opts)
        rng = np.random.default_rng(20240601)
        for x, k in random_admissible(rng, certs[name], 30):
            a, b = f.step(x, k), c.step(x, k)
            if a.optimal and b.optimal:
                gap = float(np.max(np.abs(a.u - b.u)))
                assert gap <= 1e-6, f"{name}, k = {k}: |u_fast - u_cvxpy| = {gap:.2e}"


def test_solver_settings_reach_clarabel_in_both_back_ends(certs, paper, fast, fast_tight, monkeypatch):
    """The tightened tolerances are passed to Clarabel by both back ends, and take effect."""
    cert = certs["c-mpc"]
    st_ = fast_tight["c-mpc"]._problem.settings
    assert (st_.tol_gap_abs, st_.tol_gap_rel, st_.tol_feas) == (1e-10, 1e-10, 1e-10)
    assert fast["c-mpc"]._problem.settings.tol_gap_abs == pytest.approx(1e-8)  # Clarabel's default
    x = initial_error_at_rest(paper.reference())
    # cvxpy: the keyword arguments of Problem.solve (fresh instances: see test_step_does_not_depend_on_history)
    loose, tight = TrackingMPC(cert, backend="cvxpy"), TrackingMPC(cert, backend="cvxpy", solver_settings=TIGHT)
    seen = []
    original = tight._problem.problem.solve

    def spy(*args, **kwargs):
        seen.append(kwargs)
        return original(*args, **kwargs)

    monkeypatch.setattr(tight._problem.problem, "solve", spy)
    tight_step = tight.step(x, 0)
    assert seen and seen[0].get("solver") == cp.CLARABEL
    assert all(seen[0].get(key) == value for key, value in TIGHT.items())
    # effect: more interior-point iterations than at the default tolerances, both back ends
    assert tight_step.iterations > loose.step(x, 0).iterations
    assert fast_tight["c-mpc"].step(x, 0).iterations > fast["c-mpc"].step(x, 0).iterations


@pytest.mark.parametrize("name", NAMES)
def test_first_step_rows_bound_the_state_the_plant_reaches(name, fast, certs):
    """Note 81: the rows on a_d,1 and eta_1 are written on u_0, with F A_d x_k in b, not on the predicted x_1.

    The plant reaches (A_d x_k + B_d u_0) exactly; x_1 meets it only to the
    solver's tolerance on the dynamics rows.  So those rows have no entry in
    x_1's columns, and at any x_k their slack is rho_1 -+ F (A_d x_k + B_d u_0).
    """
    mpc, cert = fast[name], certs[name]
    prob = mpc._problem
    F, p, N = cert.polytope.rows, cert.polytope.rows.shape[0], cert.horizon
    rows = prob._lin_x0_rows
    assert rows.size == 4 * p  # +-F on a_d,1 and on eta_1
    A_rows = prob.A[rows].toarray()
    assert not np.any(A_rows[:, prob.nu :]), "first-step state rows must not involve x_1..x_N, sigma, tau"
    rng = np.random.default_rng(5)
    x0, U = rng.normal(size=STATE_DIM), rng.normal(size=(N, INPUT_DIM))
    mpc.step(x0, 0)  # leaves b of step (x0, 0), scaled
    s = max(float(np.linalg.norm(x0)), mpc._scale_floor)
    x1 = cert.A_d @ x0 + cert.B_d @ U[0]
    z = np.concatenate([U.ravel() / s, np.zeros(prob.nx + 2)])
    slack = (prob.b - prob.A @ z)[rows] * s
    want = np.concatenate([cert.rho_k[1] - F @ x1[ACCELERATION], cert.rho_k[1] + F @ x1[ACCELERATION],
                           cert.rho_k[1] - F @ x1[FILTER], cert.rho_k[1] + F @ x1[FILTER]])
    np.testing.assert_allclose(slack, want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("backend", ["fast", "cvxpy", "active-set"])
def test_step_does_not_depend_on_history(backend, certs, paper, request):
    """step(x, k) is a function of (x, k): the same call gives the same result whatever was solved before."""
    cert = certs["c-mpc"]
    x0 = initial_error_at_rest(paper.reference())
    mpc = TrackingMPC(cert, backend=backend)
    first = mpc.step(x0, 0)
    for x, k in random_admissible(np.random.default_rng(8), cert, 3):
        mpc.step(x, k)
    again = mpc.step(x0, 0)
    assert (again.status, again.fallback) == (first.status, first.fallback)
    np.testing.assert_allclose(again.u, first.u, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("backend", ["fast", "cvxpy", "active-set"])
def test_backend_solves_every_admissible_state(backend, certs, request):
    """Theorem 2: the problem is feasible for every admissible state; strictly convex, so it has a solution.

    A non-optimal status is a numerical failure of the back end (the step
    then falls back to sat(Kx)).  Seeded sample, default tolerances: 40 states
    per controller, 15 for cvxpy (the modelling layer costs ~50 ms a solve;
    its solver is the fast back end's Clarabel, which sees all 40).
    """
    failures = []
    for name in NAMES:
        mpc = TrackingMPC(certs[name], backend=backend)  # fresh: no history
        rng = np.random.default_rng(777)
        for x, k in random_admissible(rng, certs[name], 15 if backend == "cvxpy" else 40):
            s = mpc.step(x, k)
            if not s.optimal:
                failures.append((name, k, s.raw_status[:40]))
    assert not failures, f"{len(failures)} non-optimal solves: {failures[:5]}"


# ================================================================= U'_{i|k}
@pytest.mark.parametrize("name", NAMES)
@FEW
@given(data=st.data())
def test_solution_lies_in_u_prime_at_every_step(name, certs, fast, data):
    """Lemmas 2-3, eqs. (R-), (R+): rho^-_{i|k} <= F u_i <= rho^+_{i|k} at the predicted a_d,i, eta_i."""
    cert = certs[name]
    x, k = data.draw(admissible_states(cert))
    s = fast[name].step(x, k)
    assert s.optimal, s.raw_status
    F = cert.polytope.rows
    for i in range(cert.horizon):
        b = u_prime_bounds(cert, s.x_pred, k, i)
        Fu = F @ s.u_pred[i]
        tol = 1e-7 * cert.rho_k[k + i]
        assert np.all(Fu >= b.lower - tol), (i, np.max(b.lower - Fu))
        assert np.all(Fu <= b.upper + tol), (i, np.max(Fu - b.upper))
    # and, equivalently, the rows the problem imposes
    assert_rows_hold(cert, s.x_pred, s.u_pred, k, rtol=1e-7)


@pytest.mark.parametrize("name", NAMES)
@settings(deadline=None, max_examples=8, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), seed=st.integers(0, 2**32 - 1), use_fallback=st.booleans())
def test_sequence_built_in_u_prime_is_feasible_for_the_fast_problem(name, certs, fast, data, seed, use_fallback):
    """Conversely: u_i in U'_{i|k} at every i (greedy) gives a feasible point of the fast problem's data.

    The constructed point satisfies the dynamics rows, the polytope rows and
    the two cones of the Clarabel data of that very step, its objective there
    equals J of the definition, and J* (the solver's optimum) is not above it.
    """
    cert = certs[name]
    mpc = fast[name]
    x, k = data.draw(admissible_states(cert))
    rng = None if use_fallback else np.random.default_rng(seed)
    X, U = greedy_sequence(cert, x, k, rng)
    assert_rows_hold(cert, X, U, k, rtol=1e-9)
    s = mpc.step(x, k)  # leaves this step's b in the problem data
    assert s.optimal, s.raw_status
    J_seq = J_definition(cert, X, U)
    objective = fast_data_check(mpc, x, k, X, U, rtol=1e-9)
    assert objective == pytest.approx(J_seq, rel=1e-9)
    assert s.cost <= J_seq + gap_allowance(x, J_seq)


# ================================================================= prediction, cost
@pytest.mark.parametrize("backend", ["fast", "cvxpy"])
@pytest.mark.parametrize("name", NAMES)
@FEW
@given(data=st.data())
def test_prediction_obeys_dynamics_and_cost_is_J(name, backend, certs, fast, cvx, data):
    cert = certs[name]
    mpc = (fast if backend == "fast" else cvx)[name]
    x, k = data.draw(admissible_states(cert))
    s = mpc.step(x, k)
    assume(s.optimal)  # the cvxpy back end fails on some states (test_backend_solves_every_admissible_state)
    N = cert.horizon
    assert s.x_pred.shape == (N + 1, STATE_DIM) and s.u_pred.shape == (N, INPUT_DIM)
    np.testing.assert_array_equal(s.x_pred[0], x)
    np.testing.assert_array_equal(s.u, s.u_pred[0])
    resid = s.x_pred[1:] - (s.x_pred[:-1] @ cert.A_d.T + s.u_pred @ cert.B_d.T)
    # equality rows are met to Clarabel's feasibility tolerance (1e-8, scaled problem) times the scale
    assert np.max(np.abs(resid)) <= 1e-7 * max(1.0, float(np.linalg.norm(x)))
    assert s.cost == pytest.approx(J_definition(cert, s.x_pred, s.u_pred), rel=1e-12)
    stage = np.einsum("ij,jk,ik->", s.x_pred[:-1], cert.Q, s.x_pred[:-1]) + np.einsum("ij,jk,ik->", s.u_pred, cert.R, s.u_pred)
    assert s.cost == pytest.approx(stage + float(cert.terminal_cost(s.x_pred[-1])), rel=1e-12)
    # J* is no worse than the cost of the certified fallback sequence (the comparison of Theorem 3's proof)
    Xf, Uf = greedy_sequence(cert, x, k, None)
    J_fallback = J_definition(cert, Xf, Uf)
    assert s.cost <= J_fallback + gap_allowance(x, J_fallback)


@pytest.mark.parametrize("name", NAMES)
@FEW
@given(data=st.data())
def test_scaling_does_not_change_the_solution(name, certs, fast, scaled, data):
    """The problem is solved for z/s; another scale (floor 50) gives the same optimal cost."""
    cert = certs[name]
    other = scaled[name]
    x, k = data.draw(admissible_states(cert))
    a, b = fast[name].step(x, k), other.step(x, k)
    assume(a.optimal and b.optimal)
    assert abs(b.cost - a.cost) <= gap_allowance(x, a.cost, scale_floor=50.0)


@pytest.mark.parametrize("backend", ["fast", "cvxpy"])
def test_zero_state_gives_zero_input(backend, fast, cvx):
    for name in NAMES:
        s = (fast if backend == "fast" else cvx)[name].step(np.zeros(STATE_DIM), 0)
        assert s.optimal and not s.fallback
        np.testing.assert_allclose(s.u, 0.0, atol=1e-6)
        np.testing.assert_allclose(s.u_pred, 0.0, atol=1e-6)
        assert 0.0 <= s.cost <= 1e-9


# ================================================================= fallback
@pytest.mark.parametrize("name", NAMES)
@settings(deadline=None, max_examples=100)
@given(data=st.data())
def test_fallback_lies_in_u_prime(name, certs, data):
    """Lemma 4 / Theorem 3: sat(Kx) in U'' subset U'_{i|k} for a_d, eta in rho_{i|k} P, any p~, v~."""
    cert = certs[name]
    j_max = cert.rho_k.size - 2  # U'_{i|k} at j = k + i needs rho(j) and rho(j + 1)
    pv_bound = data.draw(st.sampled_from([5.0, 500.0]))  # 500: Kx saturates
    x, j = data.draw(admissible_states(cert, pv_bound=pv_bound, k_range=(0, j_max)))
    u = cert.saturated_gain(x)
    assert np.max(np.abs(u)) <= cert.u_max
    b = input_set_bounds(cert.polytope.rows, x[ACCELERATION], x[FILTER], cert.rho_k[j], cert.rho_k[j + 1], cert.model.h_over_gamma)
    Fu = cert.polytope.rows @ u
    tol = 1e-12 * cert.rho_k[j]
    assert np.all(b.lower - tol <= Fu) and np.all(Fu <= b.upper + tol)


def _saturating_state(cert: Certificate, j: int, row: int, level_sign: np.ndarray) -> np.ndarray:
    """a_d = eta = a point of rho(j) P with f_row . a = rho(j), and p~, v~ making Kx = 1e3 * level_sign."""
    F = cert.polytope.rows
    res = linprog(-F[row], A_ub=np.vstack([F, -F]), b_ub=np.full(2 * len(F), cert.rho_k[j]), bounds=[(None, None)] * 3, method="highs")
    a = res.x
    x = np.zeros(STATE_DIM)
    x[ACCELERATION] = a
    x[FILTER] = a
    target = 1e3 * level_sign - cert.K[:, 6:] @ x[6:]
    x[:6] = np.linalg.lstsq(cert.K[:, :6], target, rcond=None)[0]
    np.testing.assert_allclose(cert.K @ x, 1e3 * level_sign, rtol=1e-9)
    return x


@pytest.mark.parametrize("name", NAMES)
def test_saturation_above_u_max_leaves_u_prime(name, certs):
    """Falsification: clip(Kx, +-1.05 u_max) is outside U'_{0|k} at an admissible state.

    Constructed at the k where rho* is attained (Lemma 4): a_d = eta on the
    facet of rho(k) P whose row f has the largest 1-norm, and Kx a large
    multiple of sign(f), so that f . clip(Kx) = 1.05 u_max |f|_1 = 1.05 rho*.
    The same state with the certified level u_max stays inside.
    """
    cert = certs[name]
    F = cert.polytope.rows
    b_ = cert.bounds
    j = {"rho_tilde_plus_min": b_.k_tilde, "rho_bar_plus_min": b_.k_bar, "rho_min": b_.k_min}[b_.binding]
    j = min(j, cert.rho_k.size - 2)
    row = int(np.argmax(np.sum(np.abs(F), axis=1)))
    sign = np.sign(F[row])
    x = _saturating_state(cert, j, row, np.where(sign == 0, 1.0, sign))
    bounds = input_set_bounds(F, x[ACCELERATION], x[FILTER], cert.rho_k[j], cert.rho_k[j + 1], cert.model.h_over_gamma)

    def inside(u):
        Fu = F @ u
        return bool(np.all(bounds.lower - 1e-12 <= Fu) and np.all(Fu <= bounds.upper + 1e-12))

    assert inside(cert.saturated_gain(x))
    assert not inside(np.clip(cert.K @ x, -1.05 * cert.u_max, 1.05 * cert.u_max))


@pytest.mark.parametrize("name", NAMES)
def test_random_search_finds_states_where_twice_u_max_leaves_u_prime(name, certs):
    """Falsification by search: at level 2 u_max a seeded search finds violating states; at u_max none."""
    cert = certs[name]
    F = cert.polytope.rows
    rng = np.random.default_rng(11)
    bad_certified = bad_doubled = 0
    for _ in range(300):
        j = int(rng.integers(0, cert.rho_k.size - 1))
        x = np.zeros(STATE_DIM)
        x[:6] = rng.uniform(-200.0, 200.0, 6)
        for block in (ACCELERATION, FILTER):
            x[block] = _into_polytope(rng.normal(size=3), F, cert.rho_k[j] * rng.uniform(0.8, 1.0))
        b = input_set_bounds(F, x[ACCELERATION], x[FILTER], cert.rho_k[j], cert.rho_k[j + 1], cert.model.h_over_gamma)
        for level, counter in ((cert.u_max, "c"), (2.0 * cert.u_max, "d")):
            Fu = F @ np.clip(cert.K @ x, -level, level)
            out = bool(np.any(Fu < b.lower - 1e-12) or np.any(Fu > b.upper + 1e-12))
            if counter == "c":
                bad_certified += out
            else:
                bad_doubled += out
    assert bad_certified == 0
    assert bad_doubled > 0


# ================================================================= solver failures
@pytest.mark.parametrize("backend", ["fast", "cvxpy"])
def test_injected_iteration_limit_is_recorded_and_falls_back(backend, certs, paper):
    cert = certs["c-mpc"]
    mpc = TrackingMPC(cert, backend=backend, solver_settings={"max_iter": 1})
    x = initial_error_at_rest(paper.reference())
    s = mpc.step(x, 0)
    assert not s.optimal
    assert s.status == "max_iterations"
    assert s.fallback
    np.testing.assert_array_equal(s.u, cert.saturated_gain(x))
    assert s.x_pred.shape == (cert.horizon + 1, STATE_DIM) and np.all(np.isnan(s.x_pred))
    assert s.u_pred.shape == (cert.horizon, INPUT_DIM) and np.all(np.isnan(s.u_pred))
    assert math.isnan(s.cost)
    assert s.path is SolvePath.FALLBACK
    # the retry (on by default) ran and hit the limit too; the first attempt decides the status
    ipm = [a for a in s.attempts if a.path is not SolvePath.SCREEN]  # the fast back end screens first
    assert [a.path for a in ipm] == [SolvePath.INTERIOR_POINT, SolvePath.RETRY] and s.retried
    assert all(a.status is SolveStatus.MAX_ITERATIONS for a in ipm)
    assert s.raw_status == ("MaxIterations" if backend == "fast" else "user_limit")


class _FakeClarabelSolver:
    """Stands in for ``clarabel.DefaultSolver``: returns one fixed status (a Clarabel name)."""

    def __init__(self, raw: str, iterations: int, like):
        self.sol = types.SimpleNamespace(status=raw, iterations=iterations, x=like.x, z=like.z)

    def update(self, **kwargs):
        pass

    def solve(self):
        return self.sol


@pytest.mark.parametrize("raw", sorted(CLARABEL_STATUS) + ["SomeFutureStatus"])
def test_every_clarabel_status_is_mapped_and_recorded(raw, certs):
    """Each Clarabel status name reaches MPCStep through the table; only Solved applies the solution."""
    cert = certs["c-mpc"]
    mpc = TrackingMPC(cert, screen=False, retry=False)
    x = random_admissible(np.random.default_rng(1), cert, 1)[0][0]
    good = mpc.step(x, 3)
    real = mpc._problem.solver.solve()  # the last solution object, for its arrays
    mpc._problem.solver = _FakeClarabelSolver(raw, 7, real)
    s = mpc.step(x, 3)
    expected = CLARABEL_STATUS.get(raw, SolveStatus.SOLVER_ERROR)
    assert (s.status, s.raw_status, s.iterations) == (expected, raw, 7)
    assert s.attempts == (SolveAttempt(SolvePath.INTERIOR_POINT, expected, raw, 7),)
    if expected is SolveStatus.OPTIMAL:
        assert s.optimal and not s.fallback and s.path is SolvePath.INTERIOR_POINT
        np.testing.assert_allclose(s.u, good.u)
    else:
        assert s.fallback and s.path is SolvePath.FALLBACK and not s.optimal
        np.testing.assert_array_equal(s.u, cert.saturated_gain(x))
        assert math.isnan(s.cost) and np.all(np.isnan(s.x_pred)) and np.all(np.isnan(s.u_pred))


@pytest.mark.parametrize("raw", sorted(CVXPY_STATUS) + ["some_future_status"])
def test_every_cvxpy_status_is_mapped_and_recorded(raw, cvx, certs, monkeypatch):
    mpc = cvx["c-mpc"]
    cert = certs["c-mpc"]

    def fake_solve(self, settings, path):
        return SolveAttempt(path, CVXPY_STATUS.get(raw, SolveStatus.SOLVER_ERROR), raw, 7)

    monkeypatch.setattr(type(mpc._problem), "_solve_once", fake_solve)
    monkeypatch.setattr(mpc._problem, "retry", False)
    x = random_admissible(np.random.default_rng(1), cert, 1)[0][0]
    s = mpc.step(x, 3)
    expected = CVXPY_STATUS.get(raw, SolveStatus.SOLVER_ERROR)
    assert (s.status, s.raw_status, s.iterations) == (expected, raw, 7)
    if expected is not SolveStatus.OPTIMAL:
        assert s.fallback and s.path is SolvePath.FALLBACK
        np.testing.assert_array_equal(s.u, cert.saturated_gain(x))


def test_status_tables_cover_the_solvers_vocabularies():
    """Every status Clarabel and cvxpy can report has an explicit row (none falls to the default)."""
    import clarabel

    names = {n for n in dir(clarabel.SolverStatus) if not n.startswith("_")}
    assert set(CLARABEL_STATUS) == names
    import cvxpy.settings as cps

    assert {cps.OPTIMAL, cps.OPTIMAL_INACCURATE, cps.INFEASIBLE, cps.INFEASIBLE_INACCURATE, cps.UNBOUNDED,
            cps.UNBOUNDED_INACCURATE, cps.INFEASIBLE_OR_UNBOUNDED, cps.USER_LIMIT, cps.SOLVER_ERROR} == set(CVXPY_STATUS)
    assert [k for k, v in CLARABEL_STATUS.items() if v is SolveStatus.OPTIMAL] == ["Solved"]
    assert [k for k, v in CVXPY_STATUS.items() if v is SolveStatus.OPTIMAL] == [cps.OPTIMAL]


def test_retry_that_solves_is_recorded_as_the_retry_path(certs):
    """The first attempt fails, the retry solves: path "retry", both attempts listed, the solution applied."""
    cert = certs["c-mpc"]
    mpc = TrackingMPC(cert, screen=False)
    x = random_admissible(np.random.default_rng(5), cert, 1)[0][0]
    good = mpc.step(x, 2)
    mpc._problem.solver = _FakeClarabelSolver("InsufficientProgress", 30, mpc._problem.solver.solve())
    s = mpc.step(x, 2)
    assert s.optimal and not s.fallback and s.path is SolvePath.RETRY and s.retried
    assert [(a.path, a.status) for a in s.attempts] == [
        (SolvePath.INTERIOR_POINT, SolveStatus.SOLVER_ERROR), (SolvePath.RETRY, SolveStatus.OPTIMAL)]
    assert s.raw_status == "Solved" and s.iterations == 30 + s.attempts[1].iterations
    np.testing.assert_allclose(s.u, good.u, atol=1e-6)


@pytest.mark.parametrize("raw", ["AlmostSolved", "optimal_inaccurate"])
def test_inaccurate_solution_is_not_applied(raw, fast, cvx, certs, monkeypatch):
    """An inaccurate solution (with a prediction) is recorded as such and the fallback is applied."""
    mpc = (fast if raw == "AlmostSolved" else cvx)["c-mpc"]
    cert = certs["c-mpc"]
    x = random_admissible(np.random.default_rng(2), cert, 1)[0][0]
    good = mpc.step(x, 0)
    assert good.optimal
    attempt = SolveAttempt(SolvePath.INTERIOR_POINT, SolveStatus.OPTIMAL_INACCURATE, raw, 5)
    monkeypatch.setattr(mpc._problem, "solve",
                        lambda x0, rho, scale: ((attempt,), attempt, (good.x_pred, good.u_pred)))
    s = mpc.step(x, 0)
    assert s.status == "optimal_inaccurate" and s.fallback and not s.optimal and s.path is SolvePath.FALLBACK
    np.testing.assert_array_equal(s.u, cert.saturated_gain(x))


def test_cvxpy_solver_exception_is_recorded(cvx, certs, monkeypatch):
    mpc = cvx["c-mpc"]
    cert = certs["c-mpc"]

    def boom(*args, **kwargs):
        raise cp.error.SolverError("injected failure")

    monkeypatch.setattr(mpc._problem.problem, "solve", boom)
    x = random_admissible(np.random.default_rng(4), cert, 1)[0][0]
    s = mpc.step(x, 10)
    assert s.status == "solver_error" and s.fallback and s.raw_status == "solver_error"
    assert all("injected failure" in a.detail for a in s.attempts) and len(s.attempts) == 2
    np.testing.assert_array_equal(s.u, cert.saturated_gain(x))


def test_fast_solver_exception_is_recorded(certs):
    cert = certs["c-mpc"]
    mpc = TrackingMPC(cert, screen=False)

    class RaisingSolver:
        def update(self, **kwargs):
            pass

        def solve(self):
            raise RuntimeError("injected Clarabel failure")

    mpc._problem.solver = RaisingSolver()
    mpc._problem._retry_solver = RaisingSolver()
    x = random_admissible(np.random.default_rng(4), cert, 1)[0][0]
    s = mpc.step(x, 10)
    assert s.status == "solver_error" and s.fallback and s.raw_status == "exception" and s.iterations == -1
    assert [a.detail for a in s.attempts] == ["RuntimeError: injected Clarabel failure"] * 2
    np.testing.assert_array_equal(s.u, cert.saturated_gain(x))


def test_mpcstep_optimal_property():
    nan_x, nan_u = np.full((2, 12), np.nan), np.full((1, 3), np.nan)
    ok = MPCStep(np.zeros(3), "optimal", "Solved", False, 0.0, 1, nan_x, nan_u, 0.0)
    assert ok.optimal and ok.status is SolveStatus.OPTIMAL and ok.path is None and not ok.retried
    assert not MPCStep(np.zeros(3), "optimal_inaccurate", "AlmostSolved", True, 0.0, 1, nan_x, nan_u, math.nan).optimal
    with pytest.raises(InvalidParameterError, match="status must be one of"):
        MPCStep(np.zeros(3), "inaccurate", "AlmostSolved", True, 0.0, 1, nan_x, nan_u, math.nan)
    with pytest.raises(InvalidParameterError, match="path one of"):
        MPCStep(np.zeros(3), "optimal", "Solved", False, 0.0, 1, nan_x, nan_u, 0.0, "unknown")


# ================================================================= bad input
def test_step_rejects_k_out_of_range(fast):
    mpc = fast["c-mpc"]
    last = mpc.steps - 1
    x = np.zeros(STATE_DIM)
    mpc.step(x, last)  # the last covered step is accepted
    for k in (-1, mpc.steps, 10**6):
        with pytest.raises(InvalidParameterError) as info:
            mpc.step(x, k)
        msg = str(info.value)
        assert "k" in msg and f"[0, {last}]" in msg and str(k) in msg


def test_step_rejects_bad_state(fast, cvx):
    for mpc in (fast["c-mpc"], cvx["c-mpc"]):
        for bad in (np.zeros(11), np.zeros(13), np.zeros((12, 1)), np.zeros((1, 12))):
            with pytest.raises(DimensionError):
                mpc.step(bad, 0)
        x = np.zeros(STATE_DIM)
        x[4] = np.nan
        with pytest.raises(NonFiniteError):
            mpc.step(x, 0)
        x[4] = np.inf
        with pytest.raises(NonFiniteError):
            mpc.step(x, 0)


def test_constructor_rejects_bad_arguments(certs):
    cert = certs["c-mpc"]
    with pytest.raises(InvalidParameterError, match="Certificate"):
        TrackingMPC({"A_d": cert.A_d})
    with pytest.raises(InvalidParameterError, match="backend"):
        TrackingMPC(cert, backend="osqp")
    with pytest.raises(InvalidParameterError, match="no_such_setting"):
        TrackingMPC(cert, solver_settings={"no_such_setting": 3})
    with pytest.raises(InvalidParameterError, match="scale_floor"):
        TrackingMPC(cert, scale_floor=0.0)


def test_cvxpy_backend_rejects_unknown_setting_at_construction(certs):
    cert = certs["c-mpc"]
    try:
        mpc = TrackingMPC(cert, backend="cvxpy", solver_settings={"no_such_setting": 3})
    except InvalidParameterError as exc:
        assert "no_such_setting" in str(exc)
        return
    mpc.step(np.zeros(STATE_DIM), 0)  # must not raise either
    pytest.fail("the unknown setting was accepted")


def test_constructor_rejects_certificate_without_terminal_cost(paper):
    o = paper.values["outer_loop"]
    cert = certify(
        OuterLoopModel(drag=(0.26, 0.28, 0.42), gamma=0.5, h=0.05), paper.margin(), dodecahedron(),
        o["Q"], o["R"], Q_layout=o["Q_layout"],
    )
    assert cert.rho_star <= 0 and not cert.holds
    for backend in ("fast", "cvxpy"):
        with pytest.raises(InvalidParameterError, match=r"rho\* <= 0"):
            TrackingMPC(cert, backend=backend)


# ================================================================= radii
def test_radii_are_the_certificates_rho_k(certs, fast):
    cert, mpc = certs["c-mpc"], fast["c-mpc"]
    N = cert.horizon
    assert mpc.steps == cert.rho_k.size - N
    for k in range(mpc.steps):
        np.testing.assert_array_equal(mpc.radii(k), cert.rho_k[k : k + N + 1])
    np.testing.assert_array_equal(fast["d-mpc"].radii(123), mpc.radii(123))
    with pytest.raises(InvalidParameterError, match="k must lie"):
        mpc.radii(mpc.steps)


def test_baseline_radii_are_the_constant_minimum(certs, fast, paper):
    varying = certs["c-mpc"].rho_k
    assert fast["baseline"].steps == fast["c-mpc"].steps
    for k in range(fast["baseline"].steps):
        r = fast["baseline"].radii(k)
        assert r.shape == (certs["baseline"].horizon + 1,)
        np.testing.assert_array_equal(r, np.full_like(r, varying.min()))
    assert varying.min() < varying.max()  # the radius really varies for the other two
    assert float(np.min(paper.margin().rho_k)) == varying.min()


def test_fallback_certificate_replacement_changes_the_saturation(certs):
    """dataclasses.replace gives a certificate whose fallback uses the new level (used in test_simulate)."""
    cert = certs["c-mpc"]
    big = dataclasses.replace(cert, u_max=3.0 * cert.u_max)
    x = np.full(STATE_DIM, 50.0)
    assert np.max(np.abs(big.saturated_gain(x))) == pytest.approx(3.0 * cert.u_max)
    assert not all(c.holds for c in big.verify())


# ================================================================= the unconstrained screen
def _states_without_active_constraint(cert, n, seed):
    """Small admissible states: the constraints are far, so none is active at the optimum."""
    rng = np.random.default_rng(seed)
    steps = cert.rho_k.size - cert.horizon
    out = []
    for _ in range(n):
        x = np.zeros(STATE_DIM)
        x[:6] = 0.02 * rng.normal(size=6)
        out.append((x, int(rng.integers(0, steps))))
    return out


@pytest.mark.parametrize("name", NAMES)
def test_screen_solution_is_the_interior_point_optimum(name, certs, fast, screened):
    """Where no constraint is active, the screen's Newton solution is the optimum Clarabel finds."""
    cert = certs[name]
    for x, k in _states_without_active_constraint(cert, 6, 11):
        a, b = screened[name].step(x, k), fast[name].step(x, k)
        assert a.path is SolvePath.SCREEN and a.raw_status == "solved", a.attempts
        assert a.optimal and b.optimal
        assert a.cost <= b.cost * (1 + 1e-9) + 1e-12  # at least as good as the interior-point solution
        assert a.cost == pytest.approx(b.cost, rel=1e-7)
        np.testing.assert_allclose(a.u, b.u, atol=1e-4 * max(1.0, np.linalg.norm(x)))


def test_screen_solution_is_stationary(certs, screened):
    """KKT with zero multipliers: the gradient of J at the screen's U vanishes (central differences)."""
    cert = certs["c-mpc"]
    mpc = screened["c-mpc"]
    x, k = _states_without_active_constraint(cert, 1, 5)[0]
    s = mpc.step(x, k)
    U = s.u_pred.ravel()

    def J(Uflat):
        Us = Uflat.reshape(-1, 3)
        X = [x]
        for u in Us:
            X.append(cert.A_d @ X[-1] + cert.B_d @ u)
        return J_definition(cert, np.array(X), Us)

    eps = 1e-6 * max(1.0, float(np.max(np.abs(U))))
    grad = np.array([(J(U + eps * e) - J(U - eps * e)) / (2 * eps) for e in np.eye(U.size)])
    scale = max(abs(J(U)), 1e-12) / max(float(np.linalg.norm(U)), 1e-12)
    assert np.max(np.abs(grad)) <= 1e-6 * scale


def test_screen_declines_when_a_constraint_is_active(certs, screened, fast, paper):
    """From rest at the origin the constraints are active: the screen must hand the step to Clarabel.

    Falsification of the screen's acceptance test: its unconstrained minimiser
    there violates a row, so accepting it would break U'_{i|k}.
    """
    cert = certs["c-mpc"]
    x0 = initial_error_at_rest(paper.reference())
    attempt, sol = screened["c-mpc"]._screen.solve(x0, screened["c-mpc"].radii(0))
    assert sol is None and attempt.raw_status == "constraint_active" and attempt.path is SolvePath.SCREEN
    s = screened["c-mpc"].step(x0, 0)
    assert s.optimal and s.path is SolvePath.INTERIOR_POINT
    assert [a.path for a in s.attempts] == [SolvePath.SCREEN, SolvePath.INTERIOR_POINT]
    b = fast["c-mpc"].step(x0, 0)
    np.testing.assert_allclose(s.u, b.u, atol=1e-9)


def test_screen_can_be_switched_off(certs):
    mpc = TrackingMPC(certs["d-mpc"], screen=False)
    x, k = _states_without_active_constraint(certs["d-mpc"], 1, 3)[0]
    s = mpc.step(x, k)
    assert s.path is SolvePath.INTERIOR_POINT and [a.path for a in s.attempts] == [SolvePath.INTERIOR_POINT]
