"""Tests of mpccert.simulate: closed-loop runs of the outer loop and the claims checked along them.

Two initial errors are used: the vehicle at rest at the origin
(:func:`initial_error_at_rest`; the error is large and the constraints become
active) and a small position error p~ = 0.05 [1, 1, 1] (the constraints never
come near).  The inter-sample values are recomputed independently by
integrating the continuous-time model (scipy ``solve_ivp``) with the input
held, and the claims of Lemma 1 (inter-sample constraint satisfaction) and of
Theorem 3's proof (J* decreases by at least the stage cost) are checked on
the runs.  A controller that ignores the constraints must make the checks fail.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from mpccert.errors import DimensionError, InvalidParameterError
from mpccert.layout import ACCELERATION, POSITION, STATE_DIM, VELOCITY
from mpccert.mpc import MPCStep, TrackingMPC
from mpccert.scenario import controller_certificate
from mpccert.simulate import SimulationResult, initial_error_at_rest, simulate_outer_loop

pytestmark = pytest.mark.filterwarnings("ignore:Solution may be inaccurate:UserWarning")

SUMMARY_KEYS = {
    "controller", "rmse", "rmse_combined", "min_polytope_margin", "min_ball_margin", "min_thrust",
    "max_thrust", "max_cost_increase", "fallbacks", "inaccurate", "wall_s",
}
SMALL_ERROR = np.concatenate([0.05 * np.ones(3), np.zeros(9)])

# Cost decrease of Theorem 3's proof, J*(x_{k+1}) - J*(x_k) <= -stage_k, holds
# for exact optima; each J* is Clarabel's optimum, accurate to its gap
# tolerances (1e-8 relative and absolute).  Allowed: 1e-6 J*(x_k) + 1e-8.
COST_RTOL, COST_ATOL = 1e-6, 1e-8
# Inter-sample constraints: Clarabel meets an active row to its feasibility
# tolerance (1e-8 relative to the data), i.e. ~1e-8 m/s^2; allowed 1e-6 m/s^2.
CONSTRAINT_TOL = 1e-6


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def cert(paper):
    return controller_certificate(paper, "c-mpc")


@pytest.fixture(scope="module")
def mpc(cert):
    return TrackingMPC(cert)


@pytest.fixture(scope="module")
def x_rest(paper):
    return initial_error_at_rest(paper.reference())


@pytest.fixture(scope="module")
def run_rest(paper, mpc, x_rest):
    """The full-length C-MPC run (fast path) from rest at the origin."""
    return simulate_outer_loop(mpc, paper.reference(), paper.margin(), x_rest, controller="c-mpc")


@pytest.fixture(scope="module")
def run_small(paper, mpc):
    return simulate_outer_loop(mpc, paper.reference(), paper.margin(), SMALL_ERROR, controller="c-mpc", steps=200)


@pytest.fixture(scope="module")
def runs(run_rest, run_small):
    return {"rest": run_rest, "small": run_small}


def _check(result: SimulationResult, key: str, **kwargs):
    """The check with this :attr:`~mpccert.certificate.Check.key` (never selected by its display name)."""
    found = [c for c in result.checks(**kwargs) if c.key == key]
    assert len(found) == 1, [c.key for c in result.checks(**kwargs)]
    return found[0]


def _samples_per_interval(result: SimulationResult) -> int:
    K = result.u.shape[0]
    assert result.t_fine.size % K == 0
    return result.t_fine.size // K


# ================================================================= initial error
def test_initial_error_at_rest_is_the_reference_at_time_zero(paper):
    # p_bar(0) = (2 cos 0, 2 sin 0, -10 + 2 sin 0), v_bar(0) = (0, 8, 4) for the paper's reference
    x = initial_error_at_rest(paper.reference())
    np.testing.assert_allclose(x[POSITION], [2.0, 0.0, -10.0], atol=1e-12)
    np.testing.assert_allclose(x[VELOCITY], [0.0, 8.0, 4.0], atol=1e-12)
    np.testing.assert_array_equal(x[6:], 0.0)
    y = initial_error_at_rest(paper.reference(), position=(1.0, -1.0, -10.0))
    np.testing.assert_allclose(y[POSITION], [1.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(y[VELOCITY], x[VELOCITY])
    with pytest.raises(DimensionError):
        initial_error_at_rest(paper.reference(), position=(0.0, 0.0))


# ================================================================= inter-sample constraints
@pytest.mark.parametrize("which", ["rest", "small"])
def test_inter_sample_constraints_hold(which, runs, cert, paper):
    r = runs[which]
    K = r.u.shape[0]
    S = _samples_per_interval(r)
    F = cert.polytope.rows
    # what the fine-grid arrays are
    h = cert.model.h
    np.testing.assert_allclose(r.t_fine, (h * np.arange(K)[:, None] + np.linspace(0.0, h, S)[None, :]).ravel(), atol=1e-12)
    np.testing.assert_allclose(r.rho_fine, paper.margin().rho(r.t_fine), rtol=1e-12)
    np.testing.assert_array_equal(r.constraint_radius_fine, np.repeat(cert.rho_k[:K], S))
    np.testing.assert_allclose(r.polytope_gauge_fine, np.max(np.abs(r.a_d_fine @ F.T), axis=1), rtol=1e-12)
    thrust = np.linalg.norm(r.a_d_fine + paper.reference().thrust_vector(r.t_fine), axis=1)
    np.testing.assert_allclose(r.thrust_fine, thrust, rtol=1e-12)
    # rho_{0|k} is the minimum of rho(t) over the interval, eq. (R(k))
    assert np.all(r.constraint_radius_fine <= r.rho_fine + 1e-9)
    # Lemma 1: a_d(t) in rho_{0|k} P, hence ||a_d(t)|| <= rho(t) and T(t) in [delta, T_max]
    assert np.all(r.polytope_gauge_fine <= r.constraint_radius_fine + CONSTRAINT_TOL)
    assert np.all(np.linalg.norm(r.a_d_fine, axis=1) <= r.rho_fine + CONSTRAINT_TOL)
    assert np.all(r.thrust_fine >= r.delta - CONSTRAINT_TOL)
    assert np.all(r.thrust_fine <= r.T_max + CONSTRAINT_TOL)
    assert r.min_polytope_margin == pytest.approx(float(np.min(r.constraint_radius_fine - r.polytope_gauge_fine)))
    assert r.min_ball_margin == pytest.approx(float(np.min(r.rho_fine - np.linalg.norm(r.a_d_fine, axis=1))))
    assert (r.min_thrust, r.max_thrust) == (float(np.min(r.thrust_fine)), float(np.max(r.thrust_fine)))


@settings(deadline=None, max_examples=12, suppress_health_check=[HealthCheck.too_slow])
@given(k_frac=st.floats(0.0, 1.0), tau_frac=st.floats(0.0, 1.0))
def test_inter_sample_a_d_agrees_with_the_continuous_model(run_rest, cert, paper, k_frac, tau_frac):
    """Integrate x' = A x + B u_k (input held) from x_k: the fine-grid a_d, x_{k+1}, and Lemma 1 off the grid."""
    r = run_rest
    model = cert.model
    K = r.u.shape[0]
    S = _samples_per_interval(r)
    k = min(int(k_frac * K), K - 1)
    h = model.h
    tau = tau_frac * h
    grid = np.linspace(0.0, h, S)
    t_eval = np.unique(np.concatenate([grid, [tau]]))
    u = r.u[k]
    sol = solve_ivp(lambda t, x: model.A @ x + model.B @ u, (0.0, h), r.x[k], t_eval=t_eval, rtol=1e-12, atol=1e-12, method="DOP853")
    assert sol.success
    on_grid = np.searchsorted(t_eval, grid)
    scale = max(1.0, float(np.max(np.abs(r.x[k]))), float(np.max(np.abs(u))))
    np.testing.assert_allclose(sol.y[ACCELERATION][:, on_grid].T, r.a_d_fine[k * S : (k + 1) * S], rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(sol.y[:, -1], r.x[k + 1], rtol=0, atol=1e-9 * scale)  # exact ZOH
    a_tau = sol.y[ACCELERATION][:, int(np.searchsorted(t_eval, tau))]
    t = k * h + tau
    assert float(np.max(np.abs(cert.polytope.rows @ a_tau))) <= cert.rho_k[k] + CONSTRAINT_TOL
    assert float(np.linalg.norm(a_tau)) <= float(paper.margin().rho(t)[0]) + CONSTRAINT_TOL
    T = float(np.linalg.norm(a_tau + paper.reference().thrust_vector(np.array([t]))[0]))
    assert paper.margin().delta - CONSTRAINT_TOL <= T <= paper.margin().T_max + CONSTRAINT_TOL


def test_closed_loop_follows_the_discrete_model_and_the_mpc(run_rest, cert, mpc):
    r = run_rest
    np.testing.assert_allclose(r.x[1:], r.x[:-1] @ cert.A_d.T + r.u @ cert.B_d.T, rtol=1e-13, atol=1e-13 * np.max(np.abs(r.x)))
    for k in (0, 7, 250, r.u.shape[0] - 1):
        np.testing.assert_allclose(mpc.step(r.x[k], k).u, r.u[k], rtol=1e-12, atol=1e-12)
    assert not r.x.flags.writeable and not r.a_d_fine.flags.writeable


# ================================================================= cost decrease, convergence
@pytest.mark.parametrize("which", ["rest", "small"])
def test_optimal_cost_decreases_by_the_stage_cost(which, runs, cert):
    """Theorem 3's proof: J*(x_{k+1}) - J*(x_k) <= -l(x_k, u_k), to the solvers' gap tolerance."""
    r = runs[which]
    assert np.all(np.isfinite(r.cost)) and r.fallbacks == 0
    stage = np.einsum("ij,jk,ik->i", r.x[:-1], cert.Q, r.x[:-1]) + np.einsum("ij,jk,ik->i", r.u, cert.R, r.u)
    np.testing.assert_allclose(r.stage, stage, rtol=1e-12)
    np.testing.assert_allclose(r.V, cert.terminal_cost(r.x), rtol=1e-12)
    increase = r.cost[1:] - r.cost[:-1]
    allowed = -r.stage[:-1] + COST_RTOL * r.cost[:-1] + COST_ATOL
    worst = int(np.argmax(increase - allowed))
    assert np.all(increase <= allowed), (worst, increase[worst], allowed[worst])
    # J*(x_k) contains the stage cost of step 0 plus non-negative terms
    assert np.all(r.cost >= r.stage * (1 - 1e-9))
    np.testing.assert_array_equal(r.cost_increase, increase)
    assert r.max_cost_increase == float(np.max(increase)) and r.max_cost_increase < 0


def test_checks_of_the_run_from_rest_all_hold(run_rest):
    failed = [(c.key, c.value, c.relation, c.bound) for c in run_rest.checks() if not c.holds]
    assert not failed
    assert [c.key for c in run_rest.checks()] == [
        "cost_decrease", "polytope_inter_sample", "ball_inter_sample", "thrust_min", "thrust_max", "converges",
        "solver_optimal",
    ]
    # the tolerances of checks() are the ones argued for above
    strict = run_rest.checks(cost_rtol=COST_RTOL, cost_atol=COST_ATOL, constraint_tol=CONSTRAINT_TOL)
    assert all(c.holds for c in strict)


def test_checks_can_fail_with_a_negative_tolerance(run_rest):
    """The checks are not vacuous: demanding a positive margin of 1e-3 on the active constraint fails."""
    assert _check(run_rest, "polytope_inter_sample").holds  # at the default tolerance
    c = _check(run_rest, "polytope_inter_sample", constraint_tol=-1e-3)
    assert not c.holds
    c = _check(run_rest, "converges", converge_ratio=0.0)
    assert c.holds == (np.linalg.norm(run_rest.x[-1]) == 0.0)


@pytest.mark.parametrize("which", ["rest", "small"])
def test_error_converges(which, runs):
    r = runs[which]
    n0, nK = float(np.linalg.norm(r.x[0])), float(np.linalg.norm(r.x[-1]))
    assert nK <= 1e-6 * n0
    # and the error does not grow back: the tail stays below a tenth of the start
    assert np.max(np.linalg.norm(r.x[len(r.x) // 2 :], axis=1)) <= 0.1 * n0


# ================================================================= figures
@pytest.mark.parametrize("which", ["rest", "small"])
def test_rmse_and_summary(which, runs):
    r = runs[which]
    rmse = np.array([math.sqrt(float(np.mean(r.x[:, a] ** 2))) for a in range(3)])
    np.testing.assert_allclose(r.rmse, rmse, rtol=1e-12)
    assert r.rmse_combined == pytest.approx(math.sqrt(float(np.sum(rmse**2))), rel=1e-12)
    s = r.summary()
    assert SUMMARY_KEYS <= set(s)
    json.dumps(s)
    assert s["controller"] == "c-mpc"
    np.testing.assert_allclose(s["rmse"], r.rmse, rtol=1e-15)
    for key in ("rmse_combined", "min_polytope_margin", "min_ball_margin", "min_thrust", "max_thrust", "max_cost_increase"):
        assert s[key] == pytest.approx(getattr(r, key), rel=1e-15), key
    assert s["fallbacks"] == r.fallbacks == int(np.sum(r.fallback)) == 0
    assert s["inaccurate"] == r.inaccurate == sum(st != "optimal" for st in r.status) == 0
    assert s["wall_s"] == r.wall_s > 0


def test_constraints_activate_from_rest_but_not_from_a_small_error(run_rest, run_small):
    assert run_rest.min_polytope_margin < 1e-3  # the a_d constraint is active
    assert run_small.min_polytope_margin > 1.0  # far from the bound
    assert run_small.rmse_combined < run_rest.rmse_combined


# ================================================================= falsification
class ConstantInput:
    """A fake controller that applies a fixed input whatever the state (ignores every constraint)."""

    backend = "constant"

    def __init__(self, mpc: TrackingMPC, u) -> None:
        self._mpc = mpc
        self._u = np.asarray(u, dtype=float)

    @property
    def certificate(self):
        return self._mpc.certificate

    @property
    def steps(self) -> int:
        return self._mpc.steps

    def step(self, x, k) -> MPCStep:
        N = self._mpc.horizon
        return MPCStep(self._u.copy(), "optimal", "fake", False, 0.0, 0,
                       np.full((N + 1, STATE_DIM), np.nan), np.full((N, 3), np.nan), math.nan)


def test_a_controller_ignoring_the_constraints_fails_the_inter_sample_checks(mpc, paper, x_rest):
    u = np.array([15.0, 15.0, -15.0])  # |u| = 26 m/s^2, above every rho(t) (<= 13.2)
    r = simulate_outer_loop(ConstantInput(mpc, u), paper.reference(), paper.margin(), x_rest, steps=40)
    assert not _check(r, "polytope_inter_sample").holds
    assert not _check(r, "ball_inter_sample").holds
    assert r.min_ball_margin < -1.0


def test_a_tripled_fallback_level_fails_the_inter_sample_checks(cert, paper, x_rest):
    """Every step falls back (iteration limit 1); with 3 u_max the fallback leaves rho P, with u_max it does not.

    The initial error is five times the one at rest (so that Kx saturates:
    the small-gain K is mild); the certified level keeps a_d inside rho P
    even from there.
    """
    steps = 100
    x0 = 5.0 * x_rest
    tripled = dataclasses.replace(cert, u_max=3.0 * cert.u_max)
    assert not all(c.holds for c in tripled.verify())  # the certificate itself says so
    results = {}
    for label, c in (("certified", cert), ("tripled", tripled)):
        m = TrackingMPC(c, solver_settings={"max_iter": 1})
        r = simulate_outer_loop(m, paper.reference(), paper.margin(), x0, steps=steps)
        assert r.fallbacks == steps and r.inaccurate == steps
        np.testing.assert_allclose(r.u, np.clip(r.x[:-1] @ c.K.T, -c.u_max, c.u_max), rtol=1e-12, atol=1e-12)
        assert np.max(np.abs(r.u)) <= c.u_max
        results[label] = r
    ok, bad = results["certified"], results["tripled"]
    assert _check(ok, "polytope_inter_sample").holds and _check(ok, "ball_inter_sample").holds
    assert not _check(bad, "polytope_inter_sample").holds
    assert not _check(bad, "ball_inter_sample").holds
    assert not _check(ok, "solver_optimal").holds  # every step fell back


# ================================================================= bad input
def test_bad_inputs(mpc, paper, x_rest):
    ref, margin = paper.reference(), paper.margin()
    for bad in (np.zeros(11), np.zeros((12, 1)), np.zeros(13)):
        with pytest.raises(DimensionError):
            simulate_outer_loop(mpc, ref, margin, bad, steps=2)
    with pytest.raises(InvalidParameterError, match="steps"):
        simulate_outer_loop(mpc, ref, margin, x_rest, steps=mpc.steps + 1)
    for bad_steps in (0, -3, 2.5):
        with pytest.raises(InvalidParameterError):
            simulate_outer_loop(mpc, ref, margin, x_rest, steps=bad_steps)
    for S in (1, 0, -2):
        with pytest.raises(InvalidParameterError, match="samples_per_interval"):
            simulate_outer_loop(mpc, ref, margin, x_rest, steps=2, samples_per_interval=S)
    r = simulate_outer_loop(mpc, ref, margin, x_rest, steps=3, samples_per_interval=2)
    assert r.t_fine.size == 6 and r.u.shape == (3, 3) and r.x.shape == (4, STATE_DIM)


def test_cube_from_the_far_start_keeps_lemma1_between_samples(paper):
    """Note 81: the cube (D-MPC) from 3x the rest error, first 20 steps (to t = 1 s).

    With the rows on a_d,1 and eta_1 written on the predicted x_1, step 16
    (t = 0.8 s) reached a_d,16 outside rho_16 U by 1.38e-6 m/s^2, beyond the 1e-6
    allowance; on the state the plant reaches, by at most the solver's row
    tolerance (4.4e-7 here).
    """
    from mpccert.study import study_initial_errors

    ref = paper.reference()
    x0 = study_initial_errors(ref)["rest x3"]
    m = TrackingMPC(controller_certificate(paper, "d-mpc"))
    r = simulate_outer_loop(m, ref, paper.margin(), x0, controller="d-mpc", steps=20)
    worst = int(np.argmin(r.constraint_radius_fine - r.polytope_gauge_fine))
    assert round(r.t_fine[worst] / m.certificate.model.h) == 16  # the binding step of the far start
    failed = [(c.key, c.value, c.bound) for c in r.constraint_checks(1e-6) if not c.holds]
    assert not failed


# ================================================================= slow: the paper's three controllers
@pytest.mark.slow
@pytest.mark.parametrize("name", ["c-mpc", "d-mpc", "baseline"])
def test_full_run_of_each_controller_meets_its_checks(name, paper, x_rest):
    m = TrackingMPC(controller_certificate(paper, name))
    r = simulate_outer_loop(m, paper.reference(), paper.margin(), x_rest, controller=name)
    failed = [(c.key, c.value, c.bound) for c in r.checks() if not c.holds]
    assert not failed


@pytest.mark.slow
def test_coupled_constraints_track_best(paper, x_rest):
    """The paper's Table: combined RMSE of C-MPC < D-MPC < Baseline (less conservative sets, better tracking)."""
    rmse = {}
    for name in ("c-mpc", "d-mpc", "baseline"):
        m = TrackingMPC(controller_certificate(paper, name))
        rmse[name] = simulate_outer_loop(m, paper.reference(), paper.margin(), x_rest).rmse_combined
    assert rmse["c-mpc"] < rmse["d-mpc"] < rmse["baseline"], rmse


@pytest.mark.slow
def test_full_run_with_the_cvxpy_back_end(paper, x_rest, run_rest):
    m = TrackingMPC(controller_certificate(paper, "c-mpc"), backend="cvxpy")
    r = simulate_outer_loop(m, paper.reference(), paper.margin(), x_rest, controller="c-mpc")
    failed = [(c.key, c.value, c.bound) for c in r.checks() if not c.holds]
    assert not failed
    assert r.rmse_combined == pytest.approx(run_rest.rmse_combined, rel=1e-4)


# ----------------------------------------------------------------------------- one thrust rule, one loop
def test_thrust_rule_is_delta_le_T_le_T_max_with_an_absolute_tolerance(run_rest):
    """Paper note 45: T(t) >= delta (not 0) and T(t) <= T_max; the tolerance is absolute [m/s^2]."""
    import dataclasses

    checks = {c.key: c for c in run_rest.constraint_checks(1e-6)}
    assert checks["thrust_min"].bound == run_rest.delta > 0
    assert checks["thrust_max"].bound == run_rest.T_max
    assert checks["thrust_min"].margin == pytest.approx(run_rest.min_thrust - run_rest.delta)
    # a thrust between 0 and delta satisfies eq. (constraint) but not the design's promise: it fails
    low = run_rest.thrust_fine.copy()
    low[3] = 0.5 * run_rest.delta
    bad = dataclasses.replace(run_rest, thrust_fine=low)
    c = {c.key: c for c in bad.checks()}["thrust_min"]
    assert not c.holds and c.margin == pytest.approx(-0.5 * run_rest.delta)
    # the tolerance is absolute: a shortfall of 1e-7 m/s^2 passes at 1e-6, fails at 1e-8
    low[3] = run_rest.delta - 1e-7
    near = dataclasses.replace(run_rest, thrust_fine=low)
    assert {c.key: c for c in near.constraint_checks(1e-6)}["thrust_min"].holds
    assert not {c.key: c for c in near.constraint_checks(1e-8)}["thrust_min"].holds


def test_run_mpc_is_the_loop_it_says(mpc, x_rest):
    """run_mpc: the controller sees measure(k, x_k), the plant is advance(k, x_k, u_k), K steps."""
    from mpccert.simulate import run_mpc

    seen, calls = [], []

    def measure(k, x):
        seen.append(k)
        return 0.5 * x

    def advance(k, x, u):
        calls.append(k)
        return x * 0.9

    log = run_mpc(mpc, x_rest, 4, advance, measure)
    assert seen == calls == [0, 1, 2, 3]
    assert np.allclose(log.x[1:], x_rest * 0.9 ** np.arange(1, 5)[:, None])
    assert np.allclose(log.u[0], mpc.step(0.5 * x_rest, 0).u)
    assert len(log.status) == 4 and log.cost.shape == (4,)
