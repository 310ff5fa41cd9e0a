"""Tests of mpccert.cascade: the outer -> inner conversion, eq. (tau), and cascade runs.

Definitions and claims of the paper checked numerically:

* the filter of eqs. (ad dynamic), (eta dynamic) between samples (Appendix A);
* eq. (thrust) and the desired attitude, with exact rates checked against
  finite differences; R_d = R̄ᵀR_des and ω_d = ω_des − R_dᵀω̄ against
  differences of R_d;
* the closed loop of Section "Inner-loop tracking",
  Ṙ_e = R_e S(ω_e), J ω̇_e = −K_ω ω_e + K_R Σ k_i (e_i × R_eᵀ e_i),
  against differences along the plant driven by eq. (tau);
* cascade runs: thrust within [0, T_max] and the a_d constraints between
  samples, R on SO(3), attitude convergence, RK4 step halving.

Full 25 s runs are marked ``slow`` (``pytest -m slow``).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mpccert.cascade import (
    AttitudeGains,
    CascadeError,
    CascadeResult,
    InitialCondition,
    _Rates,
    attitude_errors,
    attitude_feedback,
    attitude_torque,
    cascade_summary,
    filter_jet,
    inner_loop_setpoint,
    paper_table,
    plot_cascade,
    run_cascade,
    simulate_cascade,
)
from mpccert.errors import InvalidParameterError
from mpccert.mpc import MPCStep, TrackingMPC
from mpccert.scenario import controller_certificate
from mpccert.quadrotor import QuadrotorParameters, RigidBodyState, skew, vee
from mpccert.reference import FlatReference
from mpccert.scenario import paper_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[1]
VEH = QuadrotorParameters.paper()
GAINS = AttitudeGains.paper(VEH)
REF = FlatReference.paper()
PROP = settings(derandomize=True, deadline=None, max_examples=25)
CONTROLLER_NAMES = ("c-mpc", "d-mpc", "baseline")
SUMMARY_KEYS = {
    "controller", "rmse", "rmse_combined", "min_polytope_margin", "min_ball_margin", "min_thrust",
    "max_thrust", "max_cost_increase", "fallbacks", "inaccurate", "wall_s", "max_attitude_error_final",
}


def rot(rv) -> np.ndarray:
    return Rotation.from_rotvec(np.asarray(rv, dtype=float)).as_matrix()


def central(f, t: float, h: float):
    """Eighth-order central difference of f at t."""
    c = [4 / 5, -1 / 5, 4 / 105, -1 / 280]
    return sum(ck * (f(t + k * h) - f(t - k * h)) for k, ck in enumerate(c, start=1)) / h


# ----------------------------------------------------------------------------- shared runs
@pytest.fixture(scope="module")
def paper():
    return paper_scenario()


@pytest.fixture(scope="module")
def short_runs(paper):
    """2 s cascade runs of the three controllers from the default initial condition."""
    return {c: simulate_cascade(paper, controller=c, duration=2.0) for c in CONTROLLER_NAMES}


# ----------------------------------------------------------------------------- filter
def test_filter_jet_matches_the_discrete_model_and_its_ode(paper):
    model = paper.model()
    rng = np.random.default_rng(3)
    a0, e0, u = rng.normal(size=(3, 3))
    tau = np.linspace(0.0, model.h, 11)
    fj = filter_jet(a0, e0, u, tau, model.gamma)
    x = np.concatenate([np.zeros(6), a0, e0])
    x1 = model.A_d @ x + model.B_d @ u
    assert np.allclose(fj.a_d[-1], x1[6:9], atol=1e-14) and np.allclose(fj.eta[-1], x1[9:12], atol=1e-14)
    assert np.allclose(fj.a_d[0], a0) and np.allclose(fj.eta[0], e0)
    # the derivatives are those of the closed form (differences in tau)
    f = lambda s: filter_jet(a0, e0, u, [s], model.gamma)  # noqa: E731
    s, h = 0.021, 1e-4
    assert np.allclose(central(lambda q: f(q).a_d, s, h), f(s).a_d_dot, atol=1e-9)
    assert np.allclose(central(lambda q: f(q).a_d_dot, s, h), f(s).a_d_ddot, atol=1e-7)
    # eq. (ad dynamic): a_d_dot = (eta - a_d)/gamma
    assert np.allclose(fj.a_d_dot, (fj.eta - fj.a_d) / model.gamma)
    with pytest.raises(InvalidParameterError, match="tau must be >= 0"):
        filter_jet(a0, e0, u, [-0.1], model.gamma)


# ----------------------------------------------------------------------------- outer -> inner
def _a_d_poly(t0: float, c: np.ndarray):
    """a_d(t) = c0 + c1 (t - t0) + c2 (t - t0)^2 with its two derivatives, each (n, 3)."""
    def at(t):
        s = np.atleast_1d(t) - t0
        a = c[0] + np.outer(s, c[1]) + np.outer(s**2, c[2])
        a1 = c[1] + 2 * np.outer(s, c[2])
        a2 = np.tile(2 * c[2], (s.size, 1))
        return a, a1, a2
    return at


def _setpoint_at(t, a_fun):
    tr = REF.trajectory(np.atleast_1d(t), VEH)
    return inner_loop_setpoint(*a_fun(t), tr), tr


@PROP
@given(st.floats(0.0, 20.0), st.lists(st.floats(-3, 3, allow_nan=False), min_size=9, max_size=9))
def test_outer_to_inner_conversion_definitions(t0, c):
    a_fun = _a_d_poly(t0, np.array(c).reshape(3, 3))
    sp, tr = _setpoint_at(t0, a_fun)
    a = a_fun(t0)[0]
    f = a + tr.thrust_vector                       # eq. (ad virtual): T z_B = a_d + T_bar z_bar_B
    assert np.allclose(sp.thrust, np.linalg.norm(f, axis=1))   # eq. (thrust)
    assert np.allclose(sp.R_des[:, :, 2] * sp.thrust[:, None], f)
    assert np.allclose(np.swapaxes(sp.R_des, 1, 2) @ sp.R_des, np.eye(3), atol=1e-14)
    psi = tr.yaw[0]
    x = sp.R_des[0, :, 0]
    assert abs(np.sin(np.arctan2(x[1], x[0]) - psi)) < 1e-9       # heading psi_bar
    assert np.allclose(sp.R_d, np.swapaxes(tr.rotation, 1, 2) @ sp.R_des, atol=1e-15)
    # with a_d = 0 the desired attitude is the reference attitude
    sp0 = inner_loop_setpoint(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), tr)
    assert np.allclose(sp0.R_des, tr.rotation, atol=1e-14) and np.allclose(sp0.R_d, np.eye(3), atol=1e-14)
    assert np.allclose(sp0.omega_d, 0.0, atol=1e-10) and np.allclose(sp0.omega_des, tr.angular_velocity)


@PROP
@given(st.floats(0.0, 20.0), st.lists(st.floats(-2, 2, allow_nan=False), min_size=9, max_size=9))
def test_desired_rates_against_finite_differences(t0, c):
    a_fun = _a_d_poly(t0, np.array(c).reshape(3, 3))
    sp, _ = _setpoint_at(t0, a_fun)
    h = 1e-4
    get = lambda name: (lambda t: getattr(_setpoint_at(t, a_fun)[0], name)[0])  # noqa: E731
    scale = max(1.0, float(np.max(np.abs(sp.omega_des))))
    # R_des_dot = R_des S(omega_des)
    assert np.allclose(central(get("R_des"), t0, h), sp.R_des[0] @ skew(sp.omega_des[0]), atol=1e-7 * scale)
    # R_d = R_bar^T R_des moves with omega_d = omega_des - R_d^T omega_bar
    assert np.allclose(central(get("R_d"), t0, h), sp.R_d[0] @ skew(sp.omega_d[0]), atol=1e-7 * scale)
    scale2 = max(1.0, float(np.max(np.abs(sp.omega_d_dot))))
    assert np.allclose(central(get("omega_des"), t0, h), sp.omega_des_dot[0], atol=1e-6 * scale2)
    assert np.allclose(central(get("omega_d"), t0, h), sp.omega_d_dot[0], atol=1e-6 * scale2)


def test_omega_d_check_can_fail():
    """The world-frame omega_des would not move R_d: the finite-difference check catches it."""
    a_fun = _a_d_poly(1.0, np.array([[1.0, 0.5, -0.3], [0.2, -1.0, 0.4], [0.1, 0.1, 0.1]]))
    sp, tr = _setpoint_at(1.0, a_fun)
    fd = central(lambda t: _setpoint_at(t, a_fun)[0].R_d[0], 1.0, 1e-4)
    assert np.max(np.abs(fd - sp.R_d[0] @ skew(sp.omega_des[0]))) > 1e-2


def test_setpoint_errors():
    tr = REF.trajectory([0.0], VEH)
    with pytest.raises(CascadeError, match="undefined"):
        inner_loop_setpoint(-tr.thrust_vector, np.zeros((1, 3)), np.zeros((1, 3)), tr)
    yc = np.array([[-np.sin(tr.yaw[0]), np.cos(tr.yaw[0]), 0.0]])
    with pytest.raises(CascadeError, match="undefined"):   # f horizontal along y_c
        inner_loop_setpoint(5.0 * yc - tr.thrust_vector, np.zeros((1, 3)), np.zeros((1, 3)), tr)
    with pytest.raises(InvalidParameterError, match="ReferenceTrajectory"):
        inner_loop_setpoint(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), REF)  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- inner loop
states = st.tuples(
    st.lists(st.floats(-3, 3), min_size=3, max_size=3),   # R
    st.lists(st.floats(-3, 3), min_size=3, max_size=3),   # omega
    st.lists(st.floats(-5, 5), min_size=3, max_size=3),   # v
    st.floats(0.0, 20.0),                                 # t
)


@PROP
@given(states, st.lists(st.floats(-3, 3), min_size=3, max_size=3), st.lists(st.floats(-3, 3), min_size=3, max_size=3))
def test_error_coordinates_reduce_to_the_desired_world_frame(state, rd, wd):
    """R_e = R_d^T R~ = R_des^T R and w_e = w - R~^T w_bar - R_e^T w_d = w - R_e^T w_des."""
    R, w = rot(state[0]), np.array(state[1])
    tr = REF.trajectory([state[3]], VEH)
    R_d, w_d = rot(rd), np.array(wd)
    Rt, Re, we = attitude_errors(R, w, tr.rotation[0], tr.angular_velocity[0], R_d, w_d)
    R_des = tr.rotation[0] @ R_d
    w_des = w_d + R_d.T @ tr.angular_velocity[0]
    assert np.allclose(Rt, tr.rotation[0].T @ R)
    assert np.allclose(Re, R_des.T @ R, atol=1e-14)
    assert np.allclose(we, w - Re.T @ w_des, atol=1e-12)


def test_attitude_feedback_is_the_gradient_form():
    """sum_i k_i e_i x (R_e^T e_i) = vee(R_e^T K - K R_e), and it vanishes at R_e = I."""
    rng = np.random.default_rng(4)
    for _ in range(5):
        Re, we = rot(rng.normal(size=3)), rng.normal(size=3)
        K = np.diag(GAINS.k)
        sigma = vee(Re.T @ K - K @ Re)
        assert np.allclose(attitude_feedback(GAINS, Re, we), -GAINS.K_omega @ we + GAINS.K_R @ sigma)
    assert np.allclose(attitude_feedback(GAINS, np.eye(3), np.zeros(3)), 0.0)


def _closed_loop_fd(seed: int, torque_error: float = 0.0):
    """Drive the plant with eq. (tau) around t0 and difference R_e, w_e; return (fd, claimed) pairs."""
    rng = np.random.default_rng(seed)
    t0 = float(rng.uniform(0.5, 20.0))
    a_fun = _a_d_poly(t0, 0.5 * rng.normal(size=(3, 3)))
    y0 = np.concatenate([rng.normal(size=3), rng.normal(size=3), rot(rng.normal(size=3)).ravel(), rng.normal(size=3)])

    def setpoint(t):
        sp, tr = _setpoint_at(t, a_fun)
        return sp, tr

    def rhs(t, y):
        sp, tr = setpoint(t)
        R, w, v = y[6:15].reshape(3, 3), y[15:18], y[3:6]
        tau = attitude_torque(VEH, GAINS, R, w, v, tr.rotation[0], tr.angular_velocity[0], tr.velocity[0],
                              tr.torque[0], sp.R_d[0], sp.omega_d[0], sp.omega_d_dot[0])
        tau = tau + torque_error * np.array([1.0, -1.0, 0.5]) * 1e-3
        _, dv, dR, dw = VEH.derivative(y[0:3], v, R, w, sp.thrust[0], tau)
        return np.concatenate([v, dv, dR.ravel(), dw])

    def flow(t_end, n=8):
        y, t = y0.copy(), t0
        dt = (t_end - t0) / n
        for _ in range(n):
            k1 = rhs(t, y)
            k2 = rhs(t + dt / 2, y + dt / 2 * k1)
            k3 = rhs(t + dt / 2, y + dt / 2 * k2)
            k4 = rhs(t + dt, y + dt * k3)
            y, t = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + dt
        return y

    def errors(t, y):
        sp, tr = setpoint(t)
        _, Re, we = attitude_errors(y[6:15].reshape(3, 3), y[15:18], tr.rotation[0], tr.angular_velocity[0],
                                    sp.R_d[0], sp.omega_d[0])
        return Re, we

    h = 2e-5
    ys = {k: flow(t0 + k * h) for k in (-4, -3, -2, -1, 1, 2, 3, 4)}
    c = [4 / 5, -1 / 5, 4 / 105, -1 / 280]
    dRe = sum(ck * (errors(t0 + k * h, ys[k])[0] - errors(t0 - k * h, ys[-k])[0]) for k, ck in enumerate(c, 1)) / h
    dwe = sum(ck * (errors(t0 + k * h, ys[k])[1] - errors(t0 - k * h, ys[-k])[1]) for k, ck in enumerate(c, 1)) / h
    Re, we = errors(t0, y0)
    return (dRe, Re @ skew(we)), (dwe, VEH.J_inv @ attitude_feedback(GAINS, Re, we))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_closed_loop_satisfies_the_papers_error_dynamics(seed):
    (dRe, claimed_R), (dwe, claimed_w) = _closed_loop_fd(seed)
    assert np.max(np.abs(dRe - claimed_R)) <= 1e-6 * max(1.0, float(np.max(np.abs(claimed_R))))
    assert np.max(np.abs(dwe - claimed_w)) <= 1e-6 * max(1.0, float(np.max(np.abs(claimed_w))))


def test_closed_loop_check_can_fail():
    """A torque off by 1e-3 N m (J ~ 1e-3 kg m^2) breaks J w_e_dot = -K_w w_e + K_R sigma."""
    _, (dwe, claimed_w) = _closed_loop_fd(0, torque_error=1.0)
    # 100 times the tolerance of the test above
    assert np.max(np.abs(dwe - claimed_w)) > 1e-4 * max(1.0, float(np.max(np.abs(claimed_w))))


@PROP
@given(states, st.lists(st.floats(-3, 3), min_size=3, max_size=3), st.lists(st.floats(-3, 3), min_size=6, max_size=6),
       st.floats(1.0, 40.0))
def test_fast_vector_field_equals_the_reference_implementation(state, rd, wd, T):
    """The simulation's fused field (_Rates) = eq. (tau) + QuadrotorParameters.derivative."""
    R, w, v, t = rot(state[0]), np.array(state[1]), np.array(state[2]), state[3]
    tr = REF.trajectory([t], VEH)
    R_d, w_d, w_d1 = rot(rd), np.array(wd[:3]), np.array(wd[3:])
    tau = attitude_torque(VEH, GAINS, R, w, v, tr.rotation[0], tr.angular_velocity[0], tr.velocity[0],
                          tr.torque[0], R_d, w_d, w_d1)
    dp, dv, dR, dw = VEH.derivative(np.zeros(3), v, R, w, T, tau)
    Rb = tr.rotation[0]
    zeta = tr.angular_acceleration[0]
    R_des = Rb @ R_d
    W = np.concatenate([Rb @ tr.angular_velocity[0], R_des @ w_d, Rb @ zeta, R_des @ w_d1]).tolist()
    y = np.concatenate([np.ones(3), v, R.ravel(), w])
    out, tau_fast = _Rates(VEH, GAINS)(y, T, R_des.ravel().tolist(), W)
    scale = max(1.0, float(np.max(np.abs(dw))))
    assert np.allclose(tau_fast, tau, rtol=1e-9, atol=1e-9 * max(1.0, float(np.max(np.abs(tau)))))
    assert np.allclose(out[15:18], dw, rtol=1e-8, atol=1e-8 * scale)
    assert np.allclose(out[0:3], dp) and np.allclose(out[3:6], dv) and np.allclose(out[6:15], dR.ravel())


# ----------------------------------------------------------------------------- cascade runs
def test_short_runs_keep_thrust_and_a_d_constraints_between_samples(short_runs):
    for name, r in short_runs.items():
        assert isinstance(r, CascadeResult) and r.controller == name
        o = r.outer
        assert o.t_fine.size >= 40 * 51                     # the half-step grid, inter-sample
        assert np.all(o.thrust_fine >= 0.0) and np.all(o.thrust_fine <= VEH.T_max), name
        assert np.all(r.thrust >= 0.0) and np.all(r.thrust <= VEH.T_max)
        # a_d in rho_0|k P (Lemma 1) and in the ball ||a_d|| <= rho(t): solver tolerance only
        assert r.min_polytope_margin >= -1e-7, name
        assert r.min_ball_margin >= -1e-7, name
        assert all(c.holds for c in r.checks()), [c for c in r.checks() if not c.holds]


def test_thrust_is_eq_thrust_of_the_exact_a_d(short_runs, paper):
    r = short_runs["c-mpc"]
    o = r.outer
    expected = np.linalg.norm(o.a_d_fine + paper.reference().thrust_vector(o.t_fine), axis=1)
    assert np.allclose(o.thrust_fine, expected, rtol=1e-13)
    # the applied thrust at the RK4 nodes is the same function
    idx = np.searchsorted(o.t_fine, r.t - 1e-12)[:-1]
    assert np.allclose(o.t_fine[idx], r.t[:-1], atol=1e-12)
    assert np.allclose(r.thrust[:-1], o.thrust_fine[idx], rtol=1e-13)


def test_measured_state_uses_the_true_position_and_velocity(short_runs, paper):
    r = short_runs["d-mpc"]
    ref = paper.reference()
    idx = np.searchsorted(r.t, r.outer.t - 1e-12)
    assert np.allclose(r.outer.x[:, 0:3], ref.position(r.outer.t) - r.p[idx], atol=1e-12)
    assert np.allclose(r.outer.x[:, 3:6], ref.velocity(r.outer.t) - r.v[idx], atol=1e-12)
    assert np.allclose(r.outer.x[0, 6:], 0.0)  # a_d(0) = eta(0) = 0
    # the filter states follow the exact discrete model
    model = paper.model()
    xs, us = r.outer.x, r.outer.u
    pred = xs[:-1] @ model.A_d.T + us @ model.B_d.T
    assert np.allclose(pred[:, 6:], xs[1:, 6:], atol=1e-12)


def test_attitude_stays_on_so3_and_error_converges(short_runs):
    for r in short_runs.values():
        R = r.R
        assert np.max(np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3))) < 1e-12
        assert np.max(np.abs(np.linalg.det(R) - 1.0)) < 1e-12
        assert r.attitude_error[0] > 1.0                    # level start, tilted reference
        assert r.max_attitude_error_final(1.0) < 1e-5       # UaGAS of the inner loop
        assert r.attitude_error[-1] < 1e-6 * r.attitude_error[0]


def test_default_initial_condition(short_runs, paper):
    r = short_runs["c-mpc"]
    assert np.allclose(r.p[0], 0.0) and np.allclose(r.v[0], 0.0) and np.allclose(r.omega[0], 0.0)
    assert np.allclose(r.R[0], np.eye(3))                   # psi_bar(0) = 0, level
    assert r.initial_admissible


class _Replay:
    """A controller that replays recorded inputs (same interface as TrackingMPC)."""

    backend = "replay"

    def __init__(self, certificate, u):
        self.certificate = certificate
        self.steps = certificate.rho_k.size - certificate.horizon  # as TrackingMPC.steps
        self._u = u

    def step(self, x, k):
        return MPCStep(self._u[k], "optimal", "replay", False, 0.0, 0, np.zeros((1, 12)), np.zeros((1, 3)), 0.0)


def test_rk4_step_halving(paper, short_runs):
    """Same inputs, substeps 25 / 50 / 100: differences shrink like dt^4 and are small."""
    cert = controller_certificate(paper, "c-mpc")
    base = short_runs["c-mpc"]
    rep = _Replay(cert, np.array(base.outer.u))
    args = (paper.reference(), paper.margin(), paper.vehicle(), InitialCondition.from_scenario(paper))
    runs = {M: run_cascade(rep, *args, steps=40, substeps=M, max_turn=0.1 * 25 / M) for M in (25, 50, 100)}
    assert np.allclose(runs[25].p, base.p, atol=1e-12)  # replaying the inputs reproduces the run

    def samples(r):
        idx = np.searchsorted(r.t, r.outer.t - 1e-12)
        return np.concatenate([r.p[idx].ravel(), r.v[idx].ravel(), r.R[idx].ravel(), r.omega[idx].ravel()])

    d1 = np.max(np.abs(samples(runs[25]) - samples(runs[50])))
    d2 = np.max(np.abs(samples(runs[50]) - samples(runs[100])))
    assert d1 < 1e-5
    assert 8.0 < d1 / d2 < 32.0          # fourth order: ratio 16
    assert np.max(np.abs(runs[25].p[-1] - runs[50].p[-1])) < 1e-6   # metres, after 2 s


def test_initial_condition_outside_u00_fails_its_check(paper):
    cert = controller_certificate(paper, "d-mpc")
    mpc = TrackingMPC(cert)
    init = InitialCondition(RigidBodyState.at_rest(), a_d=[50.0, 0.0, 0.0])
    r = run_cascade(mpc, paper.reference(), paper.margin(), paper.vehicle(), init, steps=1)
    assert not r.initial_admissible
    assert [c.key for c in r.checks()] == [
        "thrust_min", "thrust_max", "polytope_inter_sample", "ball_inter_sample", "initial_admissible",
        "so3_orthogonal", "so3_determinant", "attitude_converges", "turns_resolved", "solver_optimal",
    ]
    (check,) = [c for c in r.checks() if c.key == "initial_admissible"]
    assert not check.holds


def test_scenario_initial_condition_keys(paper):
    d = json.loads(json.dumps(paper.values))  # plain copy
    data = {**d.pop(""), **d}
    data["simulation"].update(initial_position=[2.0, 0.1, -9.9], initial_yaw=0.3, initial_velocity=[0.0, 8.0, 4.0])
    data["simulation"] = {k: v for k, v in data["simulation"].items() if v is not None}
    s = parse_scenario(data)
    init = InitialCondition.from_scenario(s)
    assert np.allclose(init.body.p, [2.0, 0.1, -9.9]) and np.allclose(init.body.v, [0.0, 8.0, 4.0])
    x = init.error_state(s.reference())
    assert np.allclose(x[:3], [0.0, -0.1, -0.1]) and np.allclose(x[3:6], 0.0, atol=1e-12)
    c = np.cos(0.3)
    assert init.body.R[0, 0] == pytest.approx(c)


def test_old_scenarios_stay_valid():
    """Every new key has a default: a scenario without [vehicle].J, [inner_loop], [simulation] parses."""
    d = json.loads(json.dumps(paper_scenario().values))
    data = {**d.pop(""), **d}
    for key in ("J", "A", "C", "tau_g"):
        data["vehicle"].pop(key)
    data.pop("inner_loop")
    data.pop("simulation")
    s = parse_scenario(data)
    v = s.vehicle()
    assert np.allclose(v.J, np.diag([2.5e-3, 2.1e-3, 4.3e-3]))
    assert s["simulation.substeps"] == 25 and s["simulation.initial_yaw"] is None
    assert s["inner_loop.K_omega_factor"] == 30.0


def test_simulate_cascade_argument_errors(paper):
    with pytest.raises(InvalidParameterError, match="controller"):
        simulate_cascade(paper, controller="mpc")
    with pytest.raises(InvalidParameterError, match="whole number"):
        simulate_cascade(paper, duration=0.07)
    with pytest.raises(InvalidParameterError, match="exceeds"):
        simulate_cascade(paper, duration=30.0)
    with pytest.raises(InvalidParameterError, match="CascadeResult"):
        cascade_summary(object())  # type: ignore[arg-type]


def test_summary_and_paper_table(short_runs):
    s = cascade_summary(short_runs["c-mpc"])
    assert SUMMARY_KEYS <= set(s)
    json.dumps(s)
    assert len(s["rmse"]) == 3 and s["rmse_combined"] == pytest.approx(np.linalg.norm(s["rmse"]))
    t = paper_table()
    assert t["c-mpc"]["rmse"] == [0.30, 0.36, 1.12] and t["c-mpc"]["rmse_combined"] == 1.22
    assert t["d-mpc"]["rmse"] == [0.26, 0.07, 1.75] and t["d-mpc"]["avg_time_ms"] == 3.3
    assert t["baseline"]["rmse_combined"] == 2.48 and t["baseline"]["avg_time_ms"] == 0.25
    t["c-mpc"]["rmse"][0] = 99.0
    assert paper_table()["c-mpc"]["rmse"][0] == 0.30  # a fresh copy each call


def test_plot_cascade_writes_pngs(short_runs, tmp_path):
    import matplotlib

    backend = matplotlib.get_backend()
    files = plot_cascade(list(short_runs.values()), tmp_path / "fig")
    assert {f.name for f in files} >= {"cascade_path.png", "cascade_position_errors.png", "cascade_acceleration.png"}
    for f in files:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert matplotlib.get_backend() == backend


# ----------------------------------------------------------------------------- slow: full runs
@pytest.fixture(scope="module")
def full_runs(paper):
    return {c: simulate_cascade(paper, controller=c) for c in CONTROLLER_NAMES}


@pytest.mark.slow
def test_full_runs_keep_every_claim(full_runs):
    for name, r in full_runs.items():
        o = r.outer
        assert np.all(o.thrust_fine >= 0.0) and np.all(o.thrust_fine <= VEH.T_max), name
        assert r.min_polytope_margin >= -1e-7 and r.min_ball_margin >= -1e-7, name
        assert r.so3_error < 1e-10 and r.det_error < 1e-10
        assert r.max_attitude_error_final(1.0) < 1e-4, name
        assert r.unresolved_intervals == 0
        assert np.linalg.norm(o.x[-1, :3]) < 1e-3, name      # the position error has converged
        assert all(c.holds for c in r.checks()), (name, [c for c in r.checks() if not c.holds])


@pytest.mark.slow
def test_coupled_mpc_has_the_lowest_combined_rmse(full_runs):
    """The paper's claim (Table): C-MPC < D-MPC < Baseline in combined RMSE (default initial condition)."""
    c, d, b = (full_runs[k].rmse_combined for k in CONTROLLER_NAMES)
    assert c < d < b


@pytest.mark.slow
def test_full_run_step_halving(paper, full_runs):
    base = full_runs["c-mpc"]
    cert = controller_certificate(paper, "c-mpc")
    rep = _Replay(cert, np.array(base.outer.u))
    args = (paper.reference(), paper.margin(), paper.vehicle(), InitialCondition.from_scenario(paper))
    half = run_cascade(rep, *args, substeps=50, max_turn=0.05)
    idx_a = np.searchsorted(base.t, base.outer.t - 1e-12)
    idx_b = np.searchsorted(half.t, half.outer.t - 1e-12)
    assert np.max(np.abs(base.p[idx_a] - half.p[idx_b])) < 1e-4
    assert abs(base.rmse_combined - half.rmse_combined) < 1e-5


@pytest.mark.slow
def test_example_script_runs(tmp_path):
    out = tmp_path / "case"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "paper_case_study.py"), str(out), "--duration", "2"],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "paper" in proc.stdout and "c-mpc" in proc.stdout
    assert (out / "cascade_path.png").exists() and (out / "cascade_acceleration.png").exists()
