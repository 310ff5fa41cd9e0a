"""Tests of the active-set MPC back end (``TrackingMPC(backend="active-set")``, mpccert._active_set).

What is checked, and against what:

* the condensed rows are the fast back end's rows (the same numbers for any
  inputs), not a second derivation;
* the KKT residual the step reports is at most the tolerance, and the KKT
  conditions hold when re-checked by an independent computation (the
  gradient of J by the adjoint recursion over the prediction, the rows from
  the polytope directly);
* the first input agrees to 1e-6 with a tight-tolerance solve (KKT 1e-12)
  whose distance to the true optimum is bounded by strong convexity,
  ``||U - U*|| <= ||grad f + C'lam|| / mu``; and the optimal cost agrees
  with Clarabel's at tight tolerances;
* degenerate states (a_d, eta and the input on the same face of the
  polytope: more active rows than their rank) are solved to the tolerance;
* warm and cold solves give the same input; the screen is skipped after an
  active step;
* the fallback paths (interior point, then sat(Kx)) are taken and recorded;
* closed loops of the three controllers give the RMSE of the fast back end
  to 1e-6 and keep its closed-loop checks.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpccert.errors import InvalidParameterError
from mpccert.layout import ACCELERATION, FILTER, INPUT_DIM, POSITION, STATE_DIM, VELOCITY
from mpccert.mpc import CONTROLLERS, PATHS, SCREEN_MAX_ITER, SCREEN_TOL, TrackingMPC
from mpccert.outcomes import SolvePath, SolveStatus
from mpccert.scenario import controller_certificate
from mpccert.simulate import initial_error_at_rest, simulate_outer_loop

from test_mpc import TIGHT, gap_allowance, random_admissible

NAMES = list(CONTROLLERS)


@pytest.fixture(scope="module")
def certs(paper):
    return {name: controller_certificate(paper, name) for name in NAMES}


@pytest.fixture(scope="module")
def aset(certs):
    return {name: TrackingMPC(c, backend="active-set") for name, c in certs.items()}


@pytest.fixture(scope="module")
def tight_ipm(certs):
    return {name: TrackingMPC(c, solver_settings=TIGHT, screen=False) for name, c in certs.items()}


@pytest.fixture(scope="module")
def fast_runs(certs, paper):
    """Closed loops with the fast back end, 60 steps (the transient, where the constraints are active)."""
    ref = paper.reference()
    x0 = initial_error_at_rest(ref)
    return {name: simulate_outer_loop(TrackingMPC(c), ref, paper.margin(), x0, steps=60, controller=name)
            for name, c in certs.items()}


def constrained_states(cert, n, seed):
    """Random admissible states at which some constraint is active (the screen declines them)."""
    mpc = TrackingMPC(cert)  # only its screen is used
    out = []
    rng = np.random.default_rng(seed)
    while len(out) < n:
        for x, k in random_admissible(rng, cert, 4):
            attempt, sol = mpc._screen.solve(x, mpc.radii(k))
            if sol is None and attempt.raw_status == "constraint_active":
                out.append((x, k))
    return out[:n]


def degenerate_state(cert, k, direction, scale=5.0):
    """a_d = eta on the boundary of rho(k) P in ``direction``, the error pushing u the same way."""
    F = cert.polytope.rows
    d = np.asarray(direction, dtype=float)
    point = d / np.max(np.abs(F @ d)) * cert.rho_k[k]
    x = np.zeros(STATE_DIM)
    x[ACCELERATION] = point
    x[FILTER] = point
    x[POSITION] = -scale * d / np.linalg.norm(d)
    x[VELOCITY] = -0.6 * scale * d / np.linalg.norm(d)
    return x


def adjoint_kkt(cert, x0, k, U, lam):
    """Stationarity of J + lam' rows, written from the prediction (adjoint recursion), and feasibility.

    Independent of :class:`mpccert._active_set.Condensed`: the rows are
    ``F u_i``, ``F a_d,i+1``, ``F eta_i+1`` in that order per stage (two-sided,
    bound rho_i, rho_i+1), the gradient of J is accumulated backwards.
    Returns (relative stationarity, relative worst violation).
    """
    F = cert.polytope.rows
    p = F.shape[0]
    N = cert.horizon
    A, B = cert.A_d, cert.B_d
    rho = cert.rho_k[k : k + N + 1]
    Us = U.reshape(N, INPUT_DIM)
    X = [np.asarray(x0, dtype=float)]
    for u in Us:
        X.append(A @ X[-1] + B @ u)
    X = np.array(X)
    L = lam.reshape(N, 3, p)
    xN = X[N]
    s = float(np.sqrt(xN @ cert.M_c @ xN))
    dV = cert.theta * (2.0 * cert.M_q @ xN + cert.lam * 3.0 * s * (cert.M_c @ xN))
    row_x = np.zeros((N + 1, STATE_DIM))
    for i in range(N):
        row_x[i + 1, ACCELERATION] += F.T @ L[i, 1]
        row_x[i + 1, FILTER] += F.T @ L[i, 2]
    lam_x = dV + row_x[N]
    grad = np.zeros((N, INPUT_DIM))
    scale = max(float(np.max(np.abs(dV))), 1e-300)
    for i in range(N - 1, -1, -1):
        grad[i] = 2.0 * cert.R @ Us[i] + B.T @ lam_x + F.T @ L[i, 0]
        scale = max(scale, float(np.max(np.abs(2.0 * cert.R @ Us[i]))), float(np.max(np.abs(B.T @ lam_x))))
        if i > 0:
            lam_x = 2.0 * cert.Q @ X[i] + A.T @ lam_x + row_x[i]
    viol = 0.0
    for i in range(N):
        for v, r in ((F @ Us[i], rho[i]), (F @ X[i + 1, ACCELERATION], rho[i + 1]), (F @ X[i + 1, FILTER], rho[i + 1])):
            viol = max(viol, float(np.max(np.abs(v) - r)) / r)
    return float(np.max(np.abs(grad))) / scale, viol


# ================================================================= construction
def test_condensed_rows_are_the_fast_problems_rows(aset, certs):
    """C U + D x_k equals the fast problem's rows A_in z at the predicted states, for arbitrary U and x_k."""
    mpc = aset["c-mpc"]
    c, prob = mpc._condensed, mpc._problem
    rng = np.random.default_rng(3)
    for _ in range(3):
        x0, U = rng.normal(size=STATE_DIM), rng.normal(size=c.nu)
        X = c.Phi @ x0 + c.Gamma @ U
        z = np.concatenate([U, X[1:].ravel(), [0.0, 0.0]])
        rows = prob.A[prob._lin] @ z
        # the rows on a_d,1 and eta_1 hold u_0 only; b carries their F A_d x_k (note 81)
        rows[prob._lin_x0_rows - prob._lin.start] += prob._lin_x0_map @ x0
        np.testing.assert_allclose(c.C @ U + c.D @ x0, rows[c.plus], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(rows[c.minus], -rows[c.plus], rtol=0, atol=0)
    assert c.C.shape == (3 * certs["c-mpc"].polytope.rows.shape[0] * certs["c-mpc"].horizon, c.nu)


def test_constructor_rejects_bad_active_set_arguments(certs):
    cert = certs["d-mpc"]
    with pytest.raises(InvalidParameterError, match="kkt_tol"):
        TrackingMPC(cert, backend="active-set", kkt_tol=0.0)
    with pytest.raises(InvalidParameterError, match="kkt_tol"):
        TrackingMPC(cert, backend="active-set", kkt_tol=2.0)
    with pytest.raises(InvalidParameterError, match="max_sqp_iterations"):
        TrackingMPC(cert, backend="active-set", max_sqp_iterations=0)
    with pytest.raises(InvalidParameterError, match="active-set"):
        TrackingMPC(cert, backend="daqp")


# ================================================================= accuracy
@pytest.mark.parametrize("name", NAMES)
def test_kkt_residual_is_within_tolerance_and_rechecked_independently(name, certs, aset):
    cert, mpc = certs[name], aset[name]
    for x, k in constrained_states(cert, 8, 41):
        mpc.reset()
        s = mpc.step(x, k)
        assert s.path == "active-set" and s.optimal, s.raw_status
        assert s.kkt_residual <= 1e-9
        lam = mpc._sqp.last_lam
        assert np.any(lam != 0)  # the state really is constrained
        stat, viol = adjoint_kkt(cert, x, k, s.u_pred.ravel(), lam)
        assert stat <= 1e-8, stat  # another summation order: a little above round-off of the reported one
        assert viol <= 1e-9, viol


@pytest.mark.parametrize("name", NAMES)
def test_first_input_agrees_with_a_tight_solve_to_1e_6(name, certs, aset, tight_ipm):
    """The default-tolerance first input is within 1e-6 of a certified tight solve; J agrees with Clarabel.

    Reference: the same back end at kkt_tol = 1e-12, whose distance to the
    optimum is at most ||grad f(U) + C' lam||_2 / mu (mu = lambda_min(2H),
    f is mu-strongly convex; exact complementarity of DAQP's working set),
    so |u_0 - u_0*| <= |u_0 - u_0,ref| + that bound, asserted <= 1e-6.  Clarabel at tight
    tolerances is not accurate enough for a 1e-6 input comparison (its
    KKT residuals are 1e-8..1e-6 here), so it is compared on the cost only.
    """
    cert, mpc = certs[name], aset[name]
    ref = TrackingMPC(cert, backend="active-set", kkt_tol=1e-12)
    c = ref._condensed
    mu = float(np.linalg.eigvalsh(2.0 * c.H)[0])
    worst = 0.0
    for x, k in constrained_states(cert, 12, 20240601):
        mpc.reset()
        ref.reset()
        a, r = mpc.step(x, k), ref.step(x, k)
        assert a.path == "active-set" and r.path == "active-set", (a.raw_status, r.raw_status)
        U = r.u_pred.ravel()
        g, y0 = c.parts(x)
        residual = sum(c.gradient_terms(U, g, y0)) + c.C.T @ ref._sqp.last_lam
        bound = float(np.linalg.norm(residual)) / mu
        # |u_0 - u_0*| <= |u_0 - u_0,ref| + ||U_ref - U*||
        worst = max(worst, float(np.max(np.abs(a.u - r.u))) + bound)
        b = tight_ipm[name].step(x, k)
        if b.optimal:
            assert abs(a.cost - b.cost) <= gap_allowance(x, b.cost)
    assert worst <= 1e-6, worst


def test_degenerate_states_are_solved(certs, aset, tight_ipm):
    """a_d, eta and u on the same face: more rows active than their rank (LICQ fails); solved to the tolerance."""
    name = "baseline"  # constant radius: the three stage-0 rows on a face are then active together
    cert, mpc = certs[name], aset[name]
    c = mpc._condensed
    degenerate = 0
    for d in ([1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.3, -0.5, 0.8], [0.0, -1.0, 0.4]):
        k = 100
        x = degenerate_state(cert, k, d)
        mpc.reset()
        s = mpc.step(x, k)
        assert s.path == "active-set" and s.optimal, s.raw_status
        assert s.kkt_residual <= 1e-9
        r, lo, hi = c.bounds(x, mpc.radii(k))
        v = c.C @ s.u_pred.ravel()
        binding = np.minimum(hi - v, v - lo) <= 1e-9 * r
        rank = np.linalg.matrix_rank(c.C[binding])
        degenerate += int(binding.sum() > rank)
        b = tight_ipm[name].step(x, k)
        if b.optimal:
            assert abs(s.cost - b.cost) <= gap_allowance(x, b.cost)
            np.testing.assert_allclose(s.u, b.u, atol=1e-6)
    assert degenerate >= 2  # the construction does produce degenerate states


# ================================================================= warm start, screen, fallbacks
@pytest.mark.parametrize("name", ["c-mpc", "d-mpc"])
def test_warm_and_cold_solves_agree(name, certs, fast_runs):
    """Along the closed loop, the warm-started step equals a cold solve of the same (x, k)."""
    warm = TrackingMPC(certs[name], backend="active-set")
    cold = TrackingMPC(certs[name], backend="active-set")
    run = fast_runs[name]
    n_warm = 0
    for k in range(0, 45):
        w = warm.step(run.x[k], k)
        cold.reset()
        c = cold.step(run.x[k], k)
        assert w.optimal and c.optimal
        n_warm += any(a.warm_start for a in w.attempts)
        np.testing.assert_allclose(w.u, c.u, atol=1e-6)
        assert w.cost == pytest.approx(c.cost, rel=1e-9)
    assert n_warm >= 20  # the warm start was used


def test_screen_is_skipped_after_an_active_step_and_capped(certs, paper):
    cert = certs["c-mpc"]
    mpc = TrackingMPC(cert, backend="active-set")
    ref = paper.reference()
    run = simulate_outer_loop(mpc, ref, paper.margin(), initial_error_at_rest(ref), steps=60)
    mpc.reset()
    seen = []
    for k in range(60):
        s = mpc.step(run.x[k], k)
        seen.append((s.path, bool(np.any(mpc._sqp.last_lam)) if s.path == "active-set" else False))
    # the first step with no active row comes from the active-set path (the screen was skipped), the next from the screen
    first_free = next(i for i, (p, act) in enumerate(seen) if p == "active-set" and not act)
    assert all(p == "active-set" for p, _ in seen[:first_free])
    assert seen[first_free + 1][0] == "screen"
    # the screen's Newton iteration is capped and stops above round-off (an earlier rtol of 1e-16 ran 30 iterations)
    fast = TrackingMPC(cert)
    for k in range(35, 60):
        s = fast.step(run.x[k], k)
        if s.path == "screen":
            assert s.iterations <= SCREEN_MAX_ITER and s.kkt_residual <= SCREEN_TOL


def test_fallback_paths_are_taken_and_recorded(certs, paper):
    cert = certs["c-mpc"]
    x0 = initial_error_at_rest(paper.reference())
    # one SQP iteration cannot reach the KKT tolerance from a cold start: Clarabel solves the step
    one = TrackingMPC(cert, backend="active-set", max_sqp_iterations=1)
    s = one.step(x0, 0)
    assert s.path == "interior-point" and s.optimal and not s.fallback
    assert [(a.path, a.status, a.raw_status) for a in s.attempts] == [
        (SolvePath.SCREEN, SolveStatus.INFEASIBLE, "constraint_active"),
        (SolvePath.ACTIVE_SET, SolveStatus.MAX_ITERATIONS, "kkt_above_tol"),
        (SolvePath.INTERIOR_POINT, SolveStatus.OPTIMAL, "Solved")]
    assert 0 < s.kkt_residual < 1e-3  # Clarabel's own multipliers: accurate to its tolerances, not to 1e-9
    # and when Clarabel fails too, the certified law sat(Kx)
    none = TrackingMPC(cert, backend="active-set", max_sqp_iterations=1, solver_settings={"max_iter": 1}, retry=False)
    f = none.step(x0, 0)
    assert f.path == "fallback" and f.fallback and not f.optimal
    np.testing.assert_allclose(f.u, cert.saturated_gain(x0))
    assert math.isnan(f.kkt_residual) and math.isnan(f.cost)
    assert set(PATHS) == {"screen", "active-set", "interior-point", "retry", "fallback"} == {p.value for p in SolvePath}


def test_paths_and_kkt_of_the_other_back_ends(certs, paper):
    cert = certs["d-mpc"]
    x0 = initial_error_at_rest(paper.reference())
    f = TrackingMPC(cert).step(x0, 0)
    assert f.path == "interior-point" and 0 < f.kkt_residual < 1e-3
    small = np.zeros(STATE_DIM)
    small[:3] = 0.01
    s = TrackingMPC(cert).step(small, 3)
    assert s.path == "screen" and s.kkt_residual <= SCREEN_TOL
    c = TrackingMPC(cert, backend="cvxpy").step(x0, 0)
    assert c.path == "interior-point" and math.isnan(c.kkt_residual)


# ================================================================= closed loops
def _closed_loop_agrees(name, certs, paper, steps):
    ref = paper.reference()
    x0 = initial_error_at_rest(ref)
    runs = {b: simulate_outer_loop(TrackingMPC(certs[name], backend=b), ref, paper.margin(), x0, steps=steps,
                                   controller=name) for b in ("fast", "active-set")}
    f, a = runs["fast"], runs["active-set"]
    assert a.fallbacks == 0 and a.inaccurate == 0
    assert abs(a.rmse_combined - f.rmse_combined) <= 1e-6
    # per axis the two differ by up to 4.8e-6 (D-MPC x-axis, 60 steps): the fast back end's interior point
    # leaves the first input off by up to 2e-2 at k = 11 (its KKT residual there is 7e-7; the active set's 3e-11)
    np.testing.assert_allclose(a.rmse, f.rmse, atol=1e-5)
    for cf, ca in zip(f.checks(), a.checks()):
        assert ca.holds or not cf.holds, (ca.key, ca.value, cf.value)
    return a


@pytest.mark.parametrize("name", NAMES)
def test_closed_loop_matches_the_fast_back_end_short(name, certs, paper):
    _closed_loop_agrees(name, certs, paper, 60)


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_closed_loop_matches_the_fast_back_end_full_run(name, certs, paper):
    a = _closed_loop_agrees(name, certs, paper, None)
    assert all(c.holds for c in a.checks()), [c.key for c in a.checks() if not c.holds]
