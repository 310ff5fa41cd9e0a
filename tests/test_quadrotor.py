"""Tests of mpccert.quadrotor and of the full feasible reference (FlatReference extensions).

Checked against definitions: S(a)b = a x b, the rigid-body equations of eq.
(dynamics) (conservation laws that a sign error would break), and eq.
(reference): the reference (p̄, v̄, R̄, ω̄, T̄, τ̄) must satisfy the vehicle's own
equations to round-off, with ω̄ and dω̄/dt checked against high-order finite
differences of R̄ and ω̄.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mpccert.cascade import AttitudeGains, attitude_torque
from mpccert.errors import DimensionError, ExpressionError, InvalidParameterError, MpcCertError, NonFiniteError
from mpccert.quadrotor import (
    QuadrotorParameters,
    RigidBodyState,
    orthonormalize,
    rotation_angle,
    skew,
    vee,
    yaw_rotation,
)
from mpccert.reference import FlatReference, heading_attitude_jet
from mpccert.scenario import paper_scenario

PAPER = QuadrotorParameters.paper()
REF = FlatReference.paper()
POLY = FlatReference(["0.3*t**3 - t", "0.1*t**4 - 0.5*t**2", "-5 + 0.2*t**3"], "0.5*t**2 - t",
                     g=9.81, drag=(0.26, 0.28, 0.42))
PROP = settings(derandomize=True, deadline=None, max_examples=40)

vec3 = st.lists(st.floats(-5.0, 5.0, allow_nan=False), min_size=3, max_size=3).map(np.array)
rotvecs = st.lists(st.floats(-3.0, 3.0, allow_nan=False), min_size=3, max_size=3).map(np.array)


def rot(rv: np.ndarray) -> np.ndarray:
    return Rotation.from_rotvec(rv).as_matrix()


def central(f, t: np.ndarray, h: float) -> np.ndarray:
    """Eighth-order central difference of f at t (f vectorised over t)."""
    c = [4 / 5, -1 / 5, 4 / 105, -1 / 280]
    out = 0.0
    for k, ck in enumerate(c, start=1):
        out = out + ck * (f(t + k * h) - f(t - k * h))
    return out / h


# ----------------------------------------------------------------------------- SO(3) helpers
@PROP
@given(vec3, vec3)
def test_skew_is_the_cross_product(a, b):
    assert np.allclose(skew(a) @ b, np.cross(a, b), atol=1e-12)
    assert np.allclose(skew(a), -skew(a).T)
    assert np.allclose(vee(skew(a)), a)


def test_vee_discards_the_symmetric_part():
    a = np.array([0.3, -1.2, 2.0])
    sym = np.array([[1.0, 2.0, 3.0], [2.0, 5.0, -1.0], [3.0, -1.0, 4.0]])
    assert np.allclose(vee(skew(a) + sym), a)
    with pytest.raises(DimensionError):
        vee(np.eye(2))
    with pytest.raises(DimensionError):
        skew([1.0, 2.0])


@PROP
@given(rotvecs, st.floats(1e-6, 0.3))
def test_orthonormalize_returns_the_nearest_rotation(rv, eps):
    R = rot(rv)
    rng = np.random.default_rng(0)
    Rp = R + eps * rng.standard_normal((3, 3))
    Q = orthonormalize(Rp)
    assert np.allclose(Q.T @ Q, np.eye(3), atol=1e-12)
    assert np.linalg.det(Q) == pytest.approx(1.0, abs=1e-12)
    # the orthogonal polar factor: Rp = Q P with P symmetric positive definite
    U, _ = scipy.linalg.polar(Rp)
    assert np.allclose(Q, U, atol=1e-10)
    assert np.allclose(orthonormalize(R), R, atol=1e-12)


@PROP
@given(rotvecs)
def test_rotation_angle_matches_axis_angle(rv):
    theta = float(np.linalg.norm(rv))
    if theta > np.pi:  # the angle of a rotation lies in [0, pi]
        theta = 2 * np.pi - theta
    assert rotation_angle(rot(rv)) == pytest.approx(theta, abs=1e-7)


def test_rotation_angle_is_accurate_for_small_angles():
    for theta in (1e-4, 1e-8, 1e-12):
        R = rot(np.array([theta, 0.0, 0.0]))
        assert rotation_angle(R) == pytest.approx(theta, rel=1e-6)
    # arccos((tr R - 1)/2) would return 0 for 1e-8: not our formula
    assert rotation_angle(rot(np.array([0.0, 1e-8, 0.0]))) > 0


def test_yaw_rotation_is_the_hover_attitude_of_the_construction():
    ref = FlatReference(["0", "0", "-10"], "0.7", drag=(0.26, 0.28, 0.42))
    assert np.allclose(ref.rotation(0.0)[0], yaw_rotation(0.7), atol=1e-15)


# ----------------------------------------------------------------------------- parameters
def test_paper_parameters_as_printed():
    p = QuadrotorParameters.paper()
    assert p.g == 9.81 and p.T_max == 45.21
    assert np.allclose(p.J, np.diag([2.5e-3, 2.1e-3, 4.3e-3]))  # 2.5 g m^2 = 2.5e-3 kg m^2
    assert np.allclose(p.drag, [0.26, 0.28, 0.42])
    assert np.allclose(p.A, 0.1 * np.eye(3)) and np.allclose(p.C, 0.5 * np.eye(3))
    assert np.allclose(p.tau_g, 0.0)
    assert np.allclose(p.J_inv @ p.J, np.eye(3))
    with pytest.raises(ValueError):
        p.J[0, 0] = 1.0  # read-only
    with pytest.raises(AttributeError):
        p.g = 1.0  # type: ignore[misc]


def test_scenario_vehicle_is_the_paper_vehicle():
    v = paper_scenario().vehicle()
    for name in ("J", "drag", "A", "C", "tau_g"):
        assert np.array_equal(getattr(v, name), getattr(PAPER, name))
    assert v.g == PAPER.g and v.T_max == PAPER.T_max


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"J": np.diag([1.0, -1.0, 1.0])}, InvalidParameterError, "positive definite"),
        ({"J": [[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}, InvalidParameterError, "symmetric"),
        ({"J": [1.0, 2.0]}, DimensionError, "J"),
        ({"drag": [0.1, 0.0, 0.2]}, InvalidParameterError, r"drag\[1\]"),
        ({"drag": [[0.1, 0.1, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]]}, InvalidParameterError, "diagonal"),
        ({"T_max": 9.0}, InvalidParameterError, "T_max must exceed g"),
        ({"g": 0.0}, InvalidParameterError, "g must be > 0"),
        ({"A": np.ones((2, 2))}, DimensionError, "A"),
        ({"tau_g": [0.0, np.nan, 0.0]}, NonFiniteError, "tau_g"),
    ],
)
def test_parameter_validation(kwargs, error, match):
    with pytest.raises(error, match=match):
        QuadrotorParameters(**kwargs)
    assert issubclass(error, MpcCertError)


def test_rigid_body_state_validation():
    s = RigidBodyState.at_rest((1.0, 2.0, -3.0), yaw=0.4)
    assert np.allclose(s.R, yaw_rotation(0.4)) and np.allclose(s.v, 0) and np.allclose(s.omega, 0)
    with pytest.raises(InvalidParameterError, match="rotation matrix"):
        RigidBodyState(p=np.zeros(3), v=np.zeros(3), R=np.diag([1.0, 1.0, -1.0]), omega=np.zeros(3))
    with pytest.raises(InvalidParameterError, match="rotation matrix"):
        RigidBodyState(p=np.zeros(3), v=np.zeros(3), R=1.01 * np.eye(3), omega=np.zeros(3))


# ----------------------------------------------------------------------------- eq. (dynamics)
def test_hover_is_an_equilibrium():
    dp, dv, dR, dw = PAPER.derivative(np.zeros(3), np.zeros(3), yaw_rotation(0.3), np.zeros(3), PAPER.g, np.zeros(3))
    assert np.allclose(dp, 0) and np.allclose(dv, 0, atol=1e-15) and np.allclose(dR, 0) and np.allclose(dw, 0)


@PROP
@given(vec3, rotvecs, vec3, st.floats(0.0, 40.0), vec3)
def test_translational_and_attitude_equations(v, rv, w, T, tau):
    R = rot(rv)
    dp, dv, dR, dw = PAPER.derivative(np.ones(3), v, R, w, T, tau)
    assert np.allclose(dp, v)
    # v_dot = g z_G - T z_B - D v with z_B = R e_3 (thrust along -z_B)
    expected = np.array([0.0, 0.0, PAPER.g]) - T * (R @ np.array([0.0, 0.0, 1.0])) - PAPER.D @ v
    assert np.allclose(dv, expected, atol=1e-12)
    assert np.allclose(dR, R @ skew(w))
    # R^T R stays constant: d(R^T R)/dt = R_dot^T R + R^T R_dot = 0
    assert np.allclose(dR.T @ R + R.T @ dR, 0.0, atol=1e-12)
    # J w_dot = S(J w) w - tau_g - A R^T v - C w + tau
    lhs = PAPER.J @ dw
    rhs = np.cross(PAPER.J @ w, w) - PAPER.tau_g - PAPER.A @ R.T @ v - PAPER.C @ w + tau
    assert np.allclose(lhs, rhs, atol=1e-12)


@PROP
@given(rotvecs, vec3)
def test_torque_free_rigid_body_conserves_world_angular_momentum(rv, w):
    # With A = C = tau_g = 0 and tau = 0, L = R J w is constant: L_dot = R(w x Jw + S(Jw)w) = 0.
    # A sign error in the gyroscopic term S(J w) w makes L_dot = 2 R (w x J w) != 0.
    par = QuadrotorParameters(J=[[3.0, 0.2, 0.0], [0.2, 2.0, 0.1], [0.0, 0.1, 4.0]], A=np.zeros(3), C=np.zeros(3))
    R = rot(rv)
    _, _, dR, dw = par.derivative(np.zeros(3), np.zeros(3), R, w, 0.0, np.zeros(3))
    L_dot = dR @ par.J @ w + R @ par.J @ dw
    assert np.allclose(L_dot, 0.0, atol=1e-10 * max(1.0, float(np.linalg.norm(w)) ** 2))
    # and the kinetic energy w^T J w / 2
    assert abs(w @ par.J @ dw) <= 1e-10 * max(1.0, float(w @ w) ** 1.5)


def test_conservation_test_can_fail():
    """The momentum check detects a wrong sign of the gyroscopic term."""
    par = QuadrotorParameters(J=np.diag([3.0, 2.0, 4.0]), A=np.zeros(3), C=np.zeros(3))
    R, w = rot(np.array([0.3, -0.2, 1.0])), np.array([1.0, 2.0, -0.5])
    wrong_dw = par.J_inv @ (-np.cross(par.J @ w, w))
    L_dot = R @ skew(w) @ par.J @ w + R @ par.J @ wrong_dw
    assert np.linalg.norm(L_dot) > 1.0


def test_derivative_is_vectorised():
    rng = np.random.default_rng(1)
    R = np.stack([rot(rng.normal(size=3)) for _ in range(4)])
    v, w, tau = rng.normal(size=(4, 3)), rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
    T = rng.uniform(5, 30, size=4)
    batch = PAPER.derivative(np.zeros((4, 3)), v, R, w, T, tau)
    for i in range(4):
        single = PAPER.derivative(np.zeros(3), v[i], R[i], w[i], T[i], tau[i])
        for b, s in zip(batch, single):
            assert np.allclose(b[i], s)


def test_closed_loop_rates_do_not_depend_on_units_of_J():
    """The decision of docs/cascade.md: J in kg m^2 or in g m^2 gives the same motion.

    With K_w = 30 J, K_R = 70 J and eq. (tau) cancelling S(Jw)w, tau_g, A R^T v
    and C w exactly, w_dot does not change when J is scaled by 1000 (and A, C,
    tau_g change freely); only the torque scales.
    """
    rng = np.random.default_rng(2)
    t = np.array([1.3])
    tr = REF.trajectory(t, PAPER)
    base = dict(R=rot(rng.normal(size=3)), omega=rng.normal(size=3), v=rng.normal(size=3),
                R_d=rot(rng.normal(size=3)), omega_d=rng.normal(size=3), omega_d_dot=rng.normal(size=3))
    rates, torques = [], []
    for par in (PAPER, QuadrotorParameters(J=PAPER.J * 1e3, A=np.diag([1.0, 2.0, 3.0]), C=0.01 * np.eye(3),
                                           tau_g=[0.1, 0.0, -0.2])):
        gains = AttitudeGains.paper(par)
        trp = REF.trajectory(t, par)
        tau = attitude_torque(par, gains, base["R"], base["omega"], base["v"], trp.rotation[0],
                              trp.angular_velocity[0], trp.velocity[0], trp.torque[0], base["R_d"],
                              base["omega_d"], base["omega_d_dot"])
        _, _, _, dw = par.derivative(np.zeros(3), base["v"], base["R"], base["omega"], 10.0, tau)
        rates.append(dw)
        torques.append(tau)
    assert np.allclose(rates[0], rates[1], rtol=1e-9, atol=1e-9)
    assert not np.allclose(torques[0], torques[1])
    assert tr.torque.shape == (1, 3)


# ----------------------------------------------------------------------------- feasible reference
times_25 = st.floats(0.0, 25.0, allow_nan=False)


@PROP
@given(times_25)
def test_paper_reference_satisfies_eq_reference_to_round_off(t):
    tr = REF.trajectory(np.array([t, t + 0.37]), PAPER)
    res = tr.residuals()
    assert res["pv ref"] <= 1e-12 * 40.0
    assert res["Rotation"] <= 1e-12 * max(1.0, float(np.max(np.abs(tr.angular_velocity))))
    assert res["RW ref"] <= 1e-14 * max(1.0, float(np.max(np.abs(tr.torque))))
    assert res["SO(3)"] <= 1e-14 and res["det"] <= 1e-14
    assert np.array_equal(tr.rotation, REF.rotation(tr.t))


@PROP
@given(times_25)
def test_reference_rate_against_high_order_finite_differences(t):
    # R_bar_dot = R_bar S(w_bar): compare with an 8th-order difference of R_bar
    h = 1e-3
    tt = np.array([t + 0.1])
    jet = REF.attitude_jet(tt)
    fd = central(REF.rotation, tt, h)
    scale = max(1.0, float(np.max(np.abs(jet.R_dot))))
    assert np.max(np.abs(fd - jet.R_dot)) <= 1e-7 * scale
    assert np.max(np.abs(fd - jet.R @ skew(jet.omega))) <= 1e-7 * scale
    # and w_bar_dot against the difference of w_bar
    fdw = central(REF.angular_velocity, tt, h)
    scale = max(1.0, float(np.max(np.abs(jet.omega_dot))))
    assert np.max(np.abs(fdw - jet.omega_dot)) <= 1e-6 * scale


@PROP
@given(st.floats(-2.0, 2.0, allow_nan=False))
def test_polynomial_reference_with_varying_heading(t):
    tt = np.array([t])
    jet = POLY.attitude_jet(tt)
    h = 1e-3
    assert np.allclose(central(POLY.rotation, tt, h), jet.R_dot, atol=1e-8)
    assert np.allclose(central(POLY.angular_velocity, tt, h), jet.omega_dot, atol=1e-7)
    res = POLY.trajectory(tt, PAPER).residuals()
    assert res["pv ref"] < 1e-12 and res["Rotation"] < 1e-12


def test_reference_finite_difference_check_can_fail():
    """A rate off by a factor (e.g. vee of R_dot R^T, the world rate) is caught."""
    tt = np.array([1.1])
    jet = REF.attitude_jet(tt)
    world = vee(jet.R_dot @ np.swapaxes(jet.R, 1, 2))
    assert np.max(np.abs(jet.R[0] @ skew(world[0]) - jet.R_dot[0])) > 1e-3


def test_torque_definition_eq_rw_ref():
    t = np.linspace(0, 3, 7)
    tau = REF.torque(t, PAPER)
    jet = REF.attitude_jet(t)
    v = REF.velocity(t)
    for i in range(t.size):
        w = jet.omega[i]
        expected = (PAPER.J @ jet.omega_dot[i] - np.cross(PAPER.J @ w, w) + PAPER.tau_g
                    + PAPER.A @ jet.R[i].T @ v[i] + PAPER.C @ w)
        assert np.allclose(tau[i], expected, atol=1e-13)
    assert np.allclose(REF.angular_velocity(t), jet.omega)
    assert np.allclose(REF.angular_acceleration(t), jet.omega_dot)


def test_thrust_vector_derivatives():
    t = np.array([0.4, 2.2])
    h = 1e-3
    assert np.allclose(central(REF.thrust_vector, t, h), REF.thrust_vector_rate(t), atol=1e-7)
    assert np.allclose(central(REF.thrust_vector_rate, t, h), REF.thrust_vector_acceleration(t), atol=1e-6)


def test_trajectory_needs_the_vehicles_g_and_drag():
    with pytest.raises(InvalidParameterError, match="feasible"):
        REF.trajectory([0.0], QuadrotorParameters(drag=(0.3, 0.28, 0.42)))
    with pytest.raises(InvalidParameterError, match="QuadrotorParameters"):
        REF.torque([0.0], object())  # type: ignore[arg-type]


def test_attitude_jet_errors():
    falling = FlatReference(["0", "0", "4.905*t**2"], "0", g=9.81, drag=(0.26, 0.28, 0.42))
    with pytest.raises(ExpressionError, match="free fall"):
        falling.attitude_jet([0.0])
    with pytest.raises(InvalidParameterError, match="vanishes"):
        heading_attitude_jet(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), [0.0], [0.0], [0.0])
    with pytest.raises(InvalidParameterError, match="singular"):
        heading_attitude_jet([[0.0, 1.0, 0.0]], np.zeros((1, 3)), np.zeros((1, 3)), [0.0], [0.0], [0.0])
    with pytest.raises(DimensionError):
        heading_attitude_jet(np.ones((2, 3)), np.ones((1, 3)), np.ones((2, 3)), [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])


@PROP
@given(st.lists(st.floats(-3, 3, allow_nan=False), min_size=9, max_size=9), st.floats(-3, 3), st.floats(-2, 2),
       st.floats(-2, 2))
def test_heading_attitude_jet_on_polynomial_thrust(c, psi0, psi1, psi2):
    """f(t) = f0 + f1 t + f2 t^2, psi(t) = psi0 + psi1 t + psi2 t^2/2: exact rates vs differences."""
    f0 = np.array([c[0], c[1], 9.81 + c[2]])
    f1, f2 = np.array(c[3:6]), np.array(c[6:9])

    def R_of(t):
        t = np.atleast_1d(t)
        f = f0 + np.outer(t, f1) + np.outer(t**2, f2)
        return heading_attitude_jet(f, f1 + 2 * np.outer(t, f2), np.tile(2 * f2, (t.size, 1)),
                                    psi0 + psi1 * t + 0.5 * psi2 * t**2, psi1 + psi2 * t, np.full(t.size, psi2))

    jet = R_of(0.0)
    assert np.allclose(jet.R[0, :, 2], f0 / np.linalg.norm(f0))
    h = 1e-3
    fd = central(lambda t: R_of(t).R, np.array([0.0]), h)
    assert np.allclose(fd, jet.R_dot, atol=1e-8 * max(1.0, float(np.max(np.abs(jet.R_dot)))))
    fdw = central(lambda t: R_of(t).omega, np.array([0.0]), h)
    assert np.allclose(fdw, jet.omega_dot, atol=1e-6 * max(1.0, float(np.max(np.abs(jet.omega_dot)))))
    # the heading: x_B's horizontal projection points along psi
    x = jet.R[0, :, 0]
    assert np.isclose(np.arctan2(x[1], x[0]), np.arctan2(np.sin(psi0), np.cos(psi0)), atol=1e-9)
