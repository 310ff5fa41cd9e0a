"""Tests of mpccert.reference.FlatReference, checked against definitions."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy
from hypothesis import given, settings
from hypothesis import strategies as st

from mpccert.errors import (
    DimensionError,
    ExpressionError,
    InvalidParameterError,
    MpcCertError,
    NonFiniteError,
)
from mpccert.reference import FlatReference

DRAG = (0.26, 0.28, 0.42)
Z_G = np.array([0.0, 0.0, 1.0])

# A few references, built once (sympy work is the slow part), all with T > 0
# and z_B away from the horizontal on the sampled time range.
REFS = {
    "paper": FlatReference.paper(),
    "poly": FlatReference(
        ["0.3*t**3 - t", "0.1*t**4 - 0.5*t**2", "-5 + 0.2*t**3"],
        "0.5*t**2 - t",
        g=9.81,
        drag=DRAG,
    ),
    "mixed": FlatReference(
        ["exp(0.3*t)*cos(t)", "log(2 + t**2)", "-3 + sqrt(1 + t**2)"],
        "sin(t) + 2",
        g=9.0,
        drag=[[0.5, 0, 0], [0, 0.6, 0], [0, 0, 0.7]],
    ),
    "sympy": FlatReference(
        [sympy.Symbol("t") ** 2 / 4, sympy.cos(sympy.Symbol("t")), 1.5],
        -2 * sympy.Symbol("t"),
        g=9.81,
        drag=DRAG,
    ),
}

times = st.floats(min_value=-2.0, max_value=2.0, allow_nan=False, allow_infinity=False)
names = st.sampled_from(sorted(REFS))
prop = settings(derandomize=True, deadline=None, max_examples=50)


def _central(f, t: float, h: float) -> np.ndarray:
    """Fourth-order central difference of f at t."""
    return (-f(t + 2 * h) + 8 * f(t + h) - 8 * f(t - h) + f(t - 2 * h)) / (12 * h)


# --------------------------------------------------------------------------- derivatives
@prop
@given(name=names, t=times, order=st.integers(min_value=1, max_value=4))
def test_derivatives_are_finite_differences_of_the_lower_one(name: str, t: float, order: int):
    ref = REFS[name]
    exact = ref.derivative(order, t)[0]
    fd = _central(lambda s: ref.derivative(order - 1, s)[0], t, 1e-3)
    scale = 1.0 + np.max(np.abs(exact))
    assert np.allclose(fd, exact, rtol=1e-6, atol=1e-6 * scale)


@prop
@given(name=names, t=times, order=st.integers(min_value=1, max_value=2))
def test_yaw_derivatives_are_finite_differences(name: str, t: float, order: int):
    ref = REFS[name]
    lower = [ref.yaw, ref.yaw_rate][order - 1]
    exact = [ref.yaw_rate, ref.yaw_acceleration][order - 1](t)[0]
    fd = _central(lambda s: lower(s)[0], t, 1e-3)
    assert math.isclose(fd, exact, rel_tol=1e-6, abs_tol=1e-6 * (1 + abs(exact)))


def test_named_methods_match_derivative():
    ref = REFS["mixed"]
    t = np.linspace(-1, 1, 7)
    methods = [ref.position, ref.velocity, ref.acceleration, ref.jerk, ref.snap]
    for k, m in enumerate(methods):
        np.testing.assert_array_equal(m(t), ref.derivative(k, t))


def test_symbolic_derivatives_are_sympy_diff():
    ref = REFS["paper"]
    t = ref.time_symbol
    for k in range(1, 5):
        for lo, hi in zip(ref.derivative_expr(k - 1), ref.derivative_expr(k)):
            assert sympy.simplify(sympy.diff(lo, t) - hi) == 0
    assert sympy.simplify(ref.yaw_derivative_expr(1) - sympy.Rational(1, 5)) == 0


# --------------------------------------------------------------------------- dynamics
@prop
@given(name=names, t=times)
def test_reference_satisfies_translational_dynamics(name: str, t: float):
    ref = REFS[name]
    a = ref.acceleration(t)[0]
    v = ref.velocity(t)[0]
    rhs = ref.g * Z_G - ref.thrust(t)[0] * ref.z_body(t)[0] - ref.drag * v
    assert np.allclose(a, rhs, rtol=1e-12, atol=1e-12 * (ref.g + np.abs(a).max()))
    np.testing.assert_allclose(
        ref.thrust_vector(t)[0], ref.thrust(t)[0] * ref.z_body(t)[0], rtol=1e-13, atol=1e-13
    )


@prop
@given(name=names, t=times)
def test_thrust_matches_symbolic_expression(name: str, t: float):
    ref = REFS[name]
    symbolic = float(ref.thrust_expr.subs(ref.time_symbol, t).evalf())
    assert math.isclose(ref.thrust(t)[0], symbolic, rel_tol=1e-10)


# --------------------------------------------------------------------------- attitude
@prop
@given(name=names, t=times)
def test_z_body_unit_and_rotation_in_so3(name: str, t: float):
    ref = REFS[name]
    z = ref.z_body(t)[0]
    R = ref.rotation(t)[0]
    assert math.isclose(np.linalg.norm(z), 1.0, rel_tol=1e-13)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert math.isclose(np.linalg.det(R), 1.0, rel_tol=1e-12)
    np.testing.assert_allclose(R[:, 2], z, atol=1e-15)


@prop
@given(name=names, t=times)
def test_horizontal_projection_of_x_body_is_the_heading(name: str, t: float):
    ref = REFS[name]
    x = ref.rotation(t)[0][:, 0]
    psi = ref.yaw(t)[0]
    heading = np.array([math.cos(psi), math.sin(psi)])
    horizontal = x[:2]
    # parallel: zero 2-D cross product; positive multiple: positive dot product
    assert abs(horizontal[0] * heading[1] - horizontal[1] * heading[0]) < 1e-12
    assert horizontal @ heading > 0


def test_hover():
    ref = FlatReference(["1", "-2", "-10"], "0.3", g=9.81, drag=DRAG)
    t = np.array([0.0, 1.0, 5.0])
    np.testing.assert_allclose(ref.thrust(t), 9.81, rtol=1e-15)
    np.testing.assert_allclose(ref.z_body(t), np.tile(Z_G, (3, 1)), atol=1e-15)
    R = ref.rotation(t)
    expected_x = np.array([math.cos(0.3), math.sin(0.3), 0.0])
    np.testing.assert_allclose(R[:, :, 0], np.tile(expected_x, (3, 1)), atol=1e-15)
    np.testing.assert_allclose(R[:, :, 2], np.tile(Z_G, (3, 1)), atol=1e-15)


def test_paper_trajectory_by_hand():
    ref = FlatReference.paper()
    assert ref.g == 9.81
    np.testing.assert_array_equal(ref.drag, DRAG)
    # p = [2cos4t, 2sin4t, -10 + 2 sin2t]: v(0) = [0, 8, 4], a(0) = [-32, 0, 0]
    np.testing.assert_allclose(ref.position(0.0)[0], [2.0, 0.0, -10.0], atol=1e-15)
    np.testing.assert_allclose(ref.velocity(0.0)[0], [0.0, 8.0, 4.0], atol=1e-14)
    np.testing.assert_allclose(ref.acceleration(0.0)[0], [-32.0, 0.0, 0.0], atol=1e-13)
    f = np.array([0.0 + 32.0, 0.0 - 0.28 * 8.0, 9.81 - 0.42 * 4.0])  # g z_G - D v - a
    np.testing.assert_allclose(ref.thrust_vector(0.0)[0], [32.0, -2.24, 8.13], rtol=1e-14)
    assert math.isclose(ref.thrust(0.0)[0], math.sqrt(32.0**2 + 2.24**2 + 8.13**2), rel_tol=1e-14)
    assert math.isclose(ref.thrust(0.0)[0], float(np.linalg.norm(f)), rel_tol=1e-14)
    assert math.isclose(ref.yaw(10.0)[0], 2.0, rel_tol=1e-15)
    assert ref.yaw_rate(3.0)[0] == pytest.approx(0.2)
    assert ref.yaw_acceleration(3.0)[0] == 0.0


# --------------------------------------------------------------------------- shapes
def test_scalar_and_array_shapes_are_consistent():
    ref = REFS["paper"]
    t = np.linspace(0.0, 2.0, 5)
    for method, tail in [
        (ref.position, (3,)),
        (ref.velocity, (3,)),
        (ref.acceleration, (3,)),
        (ref.jerk, (3,)),
        (ref.snap, (3,)),
        (ref.yaw, ()),
        (ref.yaw_rate, ()),
        (ref.yaw_acceleration, ()),
        (ref.thrust, ()),
        (ref.thrust_vector, (3,)),
        (ref.z_body, (3,)),
        (ref.rotation, (3, 3)),
    ]:
        many = method(t)
        assert many.shape == (5, *tail)
        assert many.dtype == np.float64
        one = method(float(t[2]))
        assert one.shape == (1, *tail)
        np.testing.assert_allclose(one[0], many[2], rtol=1e-14, atol=1e-14)
        assert method([0.5]).shape == (1, *tail)
    assert ref.position(np.array([])).shape == (0, 3)


def test_constant_expressions_broadcast():
    ref = FlatReference(["1", "2", "3"], "0.7", g=9.81, drag=DRAG)
    t = np.arange(4.0)
    np.testing.assert_array_equal(ref.position(t), np.tile([1.0, 2.0, 3.0], (4, 1)))
    for k in range(1, 5):
        np.testing.assert_array_equal(ref.derivative(k, t), np.zeros((4, 3)))
    np.testing.assert_array_equal(ref.yaw(t), np.full(4, 0.7))
    np.testing.assert_array_equal(ref.yaw_rate(t), np.zeros(4))
    assert ref.rotation(t).shape == (4, 3, 3)
    # numbers are accepted as constant components
    ref2 = FlatReference([0, 0.5, -10], 0, g=9.81, drag=DRAG)
    np.testing.assert_array_equal(ref2.position([1.0, 2.0]), [[0, 0.5, -10], [0, 0.5, -10]])


def test_properties_and_immutability():
    ref = REFS["paper"]
    assert isinstance(ref.position_expr, tuple) and len(ref.position_expr) == 3
    assert all(isinstance(e, sympy.Expr) for e in ref.position_expr)
    assert ref.position_expr[2].free_symbols == {ref.time_symbol}
    assert isinstance(ref.yaw_expr, sympy.Expr)
    assert isinstance(ref.thrust_expr, sympy.Expr)
    assert ref.drag.shape == (3,)
    with pytest.raises(ValueError):
        ref.drag[0] = 1.0
    with pytest.raises(AttributeError):
        ref.g = 1.0  # type: ignore[misc]
    with pytest.raises(AttributeError):
        ref._g = 1.0
    with pytest.raises(AttributeError):
        ref.new_attribute = 1
    assert "FlatReference" in repr(ref)


def test_user_symbol_t_without_assumptions_is_the_time():
    t = sympy.Symbol("t")
    ref = FlatReference([t, 2 * t, sympy.Integer(0)], drag=DRAG)
    np.testing.assert_allclose(ref.velocity(3.0)[0], [1.0, 2.0, 0.0])


# --------------------------------------------------------------------------- errors
def test_unknown_symbol():
    with pytest.raises(ExpressionError, match=r"position\[2\].*unknown symbol.*\bx\b"):
        FlatReference(["0", "0", "x*t"], drag=DRAG)
    with pytest.raises(ExpressionError, match=r"yaw.*omega"):
        FlatReference(["0", "0", "0"], "omega*t", drag=DRAG)
    with pytest.raises(ExpressionError, match=r"position\[0\].*\bk\b"):
        FlatReference([sympy.Symbol("k"), 0, 0], drag=DRAG)


def test_unparseable_string():
    with pytest.raises(ExpressionError, match=r"position\[1\].*'2t'"):
        FlatReference(["0", "2t", "0"], drag=DRAG)  # implicit multiplication is off
    with pytest.raises(ExpressionError, match=r"position\[0\].*'sin\(t'"):
        FlatReference(["sin(t", "0", "0"], drag=DRAG)
    with pytest.raises(ExpressionError, match=r"yaw.*\*\*"):
        FlatReference(["0", "0", "0"], "t^2", drag=DRAG)
    with pytest.raises(ExpressionError, match=r"position\[2\].*comparison is not allowed.*column 1.*'t > 0'"):
        FlatReference(["0", "0", "t > 0"], drag=DRAG)
    with pytest.raises(ExpressionError, match=r"position\[0\].*undefined function"):
        FlatReference(["f(t)", "0", "0"], drag=DRAG)
    with pytest.raises(ExpressionError, match=r"position\[1\].*not finite"):
        FlatReference(["0", "1/0", "0"], drag=DRAG)
    with pytest.raises(ExpressionError, match=r"position\[2\].*string or a sympy"):
        FlatReference(["0", "0", None], drag=DRAG)


def test_parse_error_is_chained():
    with pytest.raises(ExpressionError) as info:
        FlatReference(["(", "0", "0"], drag=DRAG)
    assert info.value.__cause__ is not None


def test_wrong_number_of_components():
    with pytest.raises(DimensionError, match=r"position.*three.*got 2"):
        FlatReference(["0", "0"], drag=DRAG)
    with pytest.raises(DimensionError, match=r"position.*got 4"):
        FlatReference(["0", "0", "0", "0"], drag=DRAG)
    with pytest.raises(DimensionError, match=r"position.*single expression"):
        FlatReference("t", drag=DRAG)  # type: ignore[arg-type]
    with pytest.raises(DimensionError, match=r"yaw"):
        FlatReference(["0", "0", "0"], ["0", "0"], drag=DRAG)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("g", "error"),
    [(0.0, InvalidParameterError), (-9.81, InvalidParameterError), (math.nan, NonFiniteError),
     (math.inf, NonFiniteError), ("heavy", InvalidParameterError)],
)
def test_bad_gravity(g, error):
    with pytest.raises(error, match=r"\bg\b"):
        FlatReference(["0", "0", "0"], g=g, drag=DRAG)


@pytest.mark.parametrize(
    ("drag", "error", "pattern"),
    [
        ((0.26, 0.0, 0.42), InvalidParameterError, r"drag\[1\].*0\.0"),
        ((0.26, 0.28, -0.42), InvalidParameterError, r"drag\[2\].*-0\.42"),
        ((math.nan, 0.28, 0.42), NonFiniteError, r"drag\[0\].*nan"),
        ((0.26, 0.28), DimensionError, r"drag.*\(2,\)"),
        ([[0.26, 0.1, 0], [0, 0.28, 0], [0, 0, 0.42]], InvalidParameterError, r"drag\[0, 1\]"),
        ("abc", InvalidParameterError, r"drag"),
    ],
)
def test_bad_drag(drag, error, pattern):
    with pytest.raises(error, match=pattern):
        FlatReference(["0", "0", "0"], drag=drag)


def test_drag_is_required():
    with pytest.raises(TypeError):
        FlatReference(["0", "0", "0"])  # type: ignore[call-arg]


def test_non_finite_evaluation():
    ref = FlatReference(["log(t)", "0", "0"], drag=DRAG)
    np.testing.assert_allclose(ref.position(1.0)[0], [0.0, 0.0, 0.0])
    with pytest.raises(ExpressionError, match=r"position.*t = -1\.0.*position\[0\]"):
        ref.position([1.0, -1.0, -2.0])
    with pytest.raises(ExpressionError, match=r"velocity.*t = 0\.0"):
        ref.velocity([1.0, 0.0])
    ref2 = FlatReference(["0", "0", "0"], "sqrt(t)", drag=DRAG)
    with pytest.raises(ExpressionError, match=r"yaw.*t = -0\.5"):
        ref2.yaw([0.5, -0.5])
    with pytest.raises(ExpressionError, match=r"yaw rate.*t = 0\.0"):
        ref2.yaw_rate(0.0)
    # a complex constant is rejected when the reference is built, at its position
    with pytest.raises(ExpressionError, match=r"position\[1\]: the value is complex at column 1: 'sqrt\(-1\)'"):
        FlatReference(["0", "sqrt(-1)*t", "0"], drag=DRAG)


def test_free_fall():
    # v = [0, 0, g t], a = [0, 0, g]: g z_G - D v - a = [0, 0, -d_z g t], zero at t = 0
    ref = FlatReference(["0", "0", "9.81*t**2/2"], g=9.81, drag=DRAG)
    assert ref.thrust(0.0)[0] == 0.0
    with pytest.raises(ExpressionError, match=r"free fall at t = 0\.0"):
        ref.z_body([-1.0, 0.0, 1.0])
    with pytest.raises(ExpressionError, match=r"free fall at t = 0\.0"):
        ref.rotation(0.0)


def test_heading_singularity():
    # thrust vector at t = 0 is [0, 2, 0]: z_B horizontal along y_c = [0, 1, 0] (yaw 0)
    ref = FlatReference(["0", "-t**2", "9.81*t**2/2"], "0", g=9.81, drag=DRAG)
    np.testing.assert_allclose(ref.z_body(0.0)[0], [0.0, 1.0, 0.0])
    with pytest.raises(ExpressionError, match=r"singular at t = 0\.0"):
        ref.rotation([0.0])


def test_bad_times_and_orders():
    ref = REFS["paper"]
    with pytest.raises(DimensionError, match=r"\bt\b"):
        ref.position(np.zeros((2, 2)))
    with pytest.raises(NonFiniteError, match=r"\bt\b"):
        ref.position([0.0, math.nan])
    for order in (-1, 5, 1.5, True):
        with pytest.raises(InvalidParameterError, match=r"order"):
            ref.derivative(order, 0.0)


def test_errors_are_mpccert_and_value_errors():
    with pytest.raises(MpcCertError):
        FlatReference(["0", "0", "y"], drag=DRAG)
    with pytest.raises(ValueError):
        FlatReference(["0", "0", "y"], drag=DRAG)
