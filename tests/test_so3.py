"""Tests of mpccert.so3 (the one heading construction and its check) and of the one closed-loop field.

* the heading construction: z_B = f/||f||, x_B orthogonal to y_c, R in SO(3);
  heading_attitude is heading_attitude_jet's R; the reference and the cascade
  use it, and its singularity is one exception type;
* the component-form vector field: QuadrotorParameters.derivative on a batch
  equals the per-sample evaluation, angular_acceleration is its last part.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpccert.errors import CascadeError, ExpressionError, InvalidParameterError, SingularAttitudeError
from mpccert.quadrotor import QuadrotorParameters
from mpccert.reference import FlatReference
from mpccert.so3 import (
    check_heading,
    exp_map,
    heading_attitude,
    heading_attitude_jet,
    rotation_angle,
    skew,
    vee,
    yaw_rotation,
)

PROP = settings(derandomize=True, deadline=None, max_examples=40)
VEH = QuadrotorParameters.paper()
vec = st.lists(st.floats(-5, 5, allow_nan=False), min_size=3, max_size=3)


@PROP
@given(vec, st.floats(-4, 4))
def test_heading_attitude_is_the_construction(f, psi):
    f = np.asarray(f)
    yc = np.array([-np.sin(psi), np.cos(psi), 0.0])
    if np.linalg.norm(f) < 1e-3 or np.linalg.norm(np.cross(yc, f / np.linalg.norm(f))) < 1e-3:
        return
    R = heading_attitude(f, psi)
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-14) and np.linalg.det(R) > 0
    assert np.allclose(R[:, 2], f / np.linalg.norm(f), atol=1e-15)       # z_B = f/||f||
    assert abs(R[:, 0] @ yc) < 1e-14                                       # x_B = y_c x z_B / ||.||
    assert R[:, 0] @ np.cross(yc, R[:, 2]) > 0
    jet = heading_attitude_jet(f[None], np.zeros((1, 3)), np.zeros((1, 3)), [psi], [0.0], [0.0])
    assert np.array_equal(jet.R[0], R)                                     # one construction


def test_level_thrust_gives_yaw_rotation_exactly():
    R = heading_attitude([0.0, 0.0, 9.81], 0.7)
    assert np.allclose(R, yaw_rotation(0.7), atol=1e-16)
    assert yaw_rotation(0.7)[2, 2] == 1.0           # exact: hover is an exact equilibrium


def test_singularity_is_one_type_caught_by_every_old_except():
    assert issubclass(SingularAttitudeError, CascadeError)
    assert issubclass(SingularAttitudeError, ExpressionError)
    assert issubclass(SingularAttitudeError, InvalidParameterError)
    with pytest.raises(SingularAttitudeError, match=r"vanishes at index 0.*z_B is undefined"):
        heading_attitude([0.0, 0.0, 0.0], 0.0)
    with pytest.raises(SingularAttitudeError, match=r"singular at t = 2\.5.*yaw = 0\b.*x_B is undefined\. Do X"):
        heading_attitude([0.0, 3.0, 0.0], 0.0, t=[2.5], fix="Do X")
    with pytest.raises(SingularAttitudeError, match="vanishes"):   # NaN fails, not passes
        check_heading(np.array([np.nan]), np.array([1.0]), np.array([0.0]))
    with pytest.raises(SingularAttitudeError, match="singular"):
        check_heading(np.array([1.0]), np.array([np.nan]), np.array([0.0]))
    check_heading(np.array([1.0]), np.array([1e-9]), np.array([0.0]))   # at the tolerance: defined


def test_reference_and_cascade_raise_the_same_type():
    from mpccert.inner_loop import inner_loop_setpoint

    ref = FlatReference(["0", "0", "0"], "0", g=9.81, drag=(0.26, 0.28, 0.42))
    tr = ref.trajectory([0.0], VEH)
    with pytest.raises(SingularAttitudeError, match="keep a_d inside rho"):
        inner_loop_setpoint(-tr.thrust_vector, np.zeros((1, 3)), np.zeros((1, 3)), tr)
    # at t = 0: f = g z_G - D v - a = [0, -2, 0], horizontal along y_c = [0, 1, 0] (yaw 0)
    flat = FlatReference(["0", "t**2", "4.905*t**2"], "0", g=9.81, drag=(0.26, 0.28, 0.42))
    for build in (flat.rotation, flat.attitude_jet):
        with pytest.raises(SingularAttitudeError, match=r"singular at t = 0\.0.*Change the yaw"):
            build([0.0])


@PROP
@given(vec)
def test_hat_vee_exp(r):
    r = np.asarray(r)
    assert np.allclose(vee(skew(r)), r)
    R = exp_map(r)
    theta = np.linalg.norm(r)
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert rotation_angle(R) == pytest.approx(min(theta % (2 * np.pi), 2 * np.pi - theta % (2 * np.pi)), abs=1e-7)
    if theta > 0:
        assert np.allclose(R @ r, r, atol=1e-12)                # the axis is fixed


def test_exp_map_shape_error():
    with pytest.raises(ValueError, match="rotvec"):
        exp_map(np.zeros((2, 2)))


def test_derivative_batch_is_per_sample_and_angular_acceleration_is_its_part():
    rng = np.random.default_rng(4)
    n = 5
    v, w, tau = rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    R = exp_map(rng.normal(size=(n, 3)))
    T = rng.uniform(1, 20, n)
    par = QuadrotorParameters(tau_g=[0.1, -0.2, 0.05], A=np.diag([0.1, 0.2, 0.3]))
    batch = par.derivative(np.zeros((n, 3)), v, R, w, T, tau)
    for i in range(n):
        one = par.derivative(np.zeros(3), v[i], R[i], w[i], T[i], tau[i])
        for b, o in zip(batch, one):
            assert np.allclose(b[i], o, rtol=1e-14, atol=1e-14)
        # the definitions, written independently here
        assert np.allclose(one[1], par.g * np.array([0, 0, 1.0]) - T[i] * R[i][:, 2] - par.drag * v[i])
        assert np.allclose(one[2], R[i] @ skew(w[i]))
        rhs = np.cross(par.J @ w[i], w[i]) - par.tau_g - par.A @ R[i].T @ v[i] - par.C @ w[i] + tau[i]
        assert np.allclose(one[3], np.linalg.solve(par.J, rhs))
    assert np.allclose(par.angular_acceleration(v, R, w, tau), batch[3], rtol=1e-15, atol=0)
    with pytest.raises(ValueError, match="R"):
        par.angular_acceleration(v, np.zeros((n, 3)), w, tau)
