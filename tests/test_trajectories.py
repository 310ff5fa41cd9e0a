"""Tests of mpccert.trajectories: piecewise polynomial, minimum-snap and sampled references, from definitions."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.polynomial import polynomial as npoly

from mpccert.errors import InvalidParameterError
from mpccert.margin import ThrustMargin
from mpccert.quadrotor import QuadrotorParameters
from mpccert.reference import FlatReference
from mpccert.trajectories import PolynomialReference, minimum_snap, read_samples

DRAG = (0.26, 0.28, 0.42)
REST = [0, 0, 0, 0, 6.5625, -7.875, 3.28125, -0.46875]      # 0 -> 3 m in 2 s, rest to rest


def _rest_to_rest(L: float, T: float, t: np.ndarray, k: int) -> np.ndarray:
    """The k-th derivative of L (35 s^4 - 84 s^5 + 70 s^6 - 20 s^7), s = t / T."""
    c = L * np.array([0, 0, 0, 0, 35, -84, 70, -20], dtype=float)
    return npoly.polyval(t / T, npoly.polyder(c, k)) / T**k


# ------------------------------------------------------------------ minimum snap from definitions
@pytest.mark.parametrize("L, T", [(1.0, 1.0), (3.0, 2.0), (-2.5, 0.7)])
def test_single_segment_rest_to_rest_is_the_1d_minimum_snap_solution(L, T):
    ref = PolynomialReference.from_waypoints([[0, 0, -5], [L, 0, -5]], [T], drag=DRAG)
    t = np.linspace(0.0, T, 41)
    for k in range(5):
        got = ref.derivative(k, t)[:, 0]
        want = _rest_to_rest(L, T, t, k)
        assert np.allclose(got, want, rtol=1e-9, atol=1e-9 * abs(L) / T**k), k
        assert np.allclose(ref.derivative(k, t)[:, 1], 0.0, atol=1e-12)
    assert ref.holds_at_end


def test_minimum_snap_is_optimal_against_perturbations():
    """Any feasible perturbation (same waypoints, C3, rest at the ends) raises the snap cost."""
    W = np.array([[0.0], [1.0], [-0.5], [2.0]])
    T = [1.0, 0.6, 1.3]
    c = minimum_snap(W, T)[:, 0, :]

    def cost(cc):
        total = 0.0
        for i, Ti in enumerate(T):
            s4 = npoly.polyder(cc[i], 4)
            sq = npoly.polyint(npoly.polymul(s4, s4))
            total += npoly.polyval(Ti, sq)
        return total

    base = cost(c)
    rng = np.random.default_rng(0)
    # numeric null space of the constraints (positions at the knots, C3, rest)
    rows = []
    n = 8 * len(T)

    def row(i, s, k):
        r = np.zeros(n)
        for j in range(k, 8):
            r[8 * i + j] = math.perm(j, k) * s ** (j - k)
        return r

    for i, Ti in enumerate(T):
        rows += [row(i, 0.0, 0), row(i, Ti, 0)]
    for i in range(1, len(T)):
        for k in (1, 2, 3):
            rows.append(row(i - 1, T[i - 1], k) - row(i, 0.0, k))
    for k in (1, 2, 3):
        rows += [row(0, 0.0, k), row(len(T) - 1, T[-1], k)]
    A = np.array(rows)
    _, s, vt = np.linalg.svd(A)
    null = vt[np.sum(s > 1e-10 * s[0]):]
    assert null.shape[0] > 0
    for _ in range(20):
        d = null.T @ rng.normal(size=null.shape[0])
        assert cost(c + 1e-3 * d.reshape(len(T), 8)) > base


waypoint_sets = st.integers(min_value=3, max_value=6).flatmap(
    lambda n: st.tuples(
        st.lists(st.lists(st.floats(-5, 5, allow_nan=False), min_size=3, max_size=3), min_size=n, max_size=n),
        st.lists(st.floats(0.5, 3.0, allow_nan=False), min_size=n, max_size=n),
        st.booleans(),
    )
)


@settings(max_examples=15)
@given(waypoint_sets)
def test_minimum_snap_is_c6_at_interior_knots_and_c3_where_it_rests(data):
    W, T, closed = data
    W = np.array(W)
    W[:, 2] -= 10.0
    if closed and np.array_equal(W[0], W[-1]):
        return
    durations = T if closed else T[:-1]
    ref = PolynomialReference.from_waypoints(W, durations, closed=closed, drag=DRAG)
    C = ref.coefficients(0)
    m = C.shape[0]
    knots = range(m) if closed else range(1, m)
    for i in knots:
        prev = (i - 1) % m
        Tp = durations[prev]
        for k in range(7):
            left = np.array([npoly.polyval(Tp, npoly.polyder(C[prev, a], k)) for a in range(3)])
            right = np.array([npoly.polyder(C[i, a], k)[0] if k < 8 else 0.0 for a in range(3)])
            scale = max(1.0, float(np.max(np.abs(left))))
            assert np.allclose(left, right, rtol=0, atol=1e-6 * scale), (i, k, left, right)
    # waypoints are passed at the knots
    assert np.allclose(ref.position(ref.knots[:-1]), W[: m], atol=1e-9)
    if not closed:
        # at rest at both ends and afterwards: velocity, acceleration and jerk 0 on both sides
        for k in (1, 2, 3):
            ends = ref.derivative(k, [0.0, ref.end_time, ref.end_time + 1.0])
            assert np.allclose(ends, 0.0, atol=1e-8), k
        assert np.allclose(ref.position(ref.end_time + 5.0), W[-1], atol=1e-9)
    else:
        P = ref.end_time
        t = np.array([0.1, 0.7 * P])
        for k in range(5):
            assert np.allclose(ref.derivative(k, t), ref.derivative(k, t + 2 * P), atol=1e-7)


# ------------------------------------------------------------------ the polynomial kind
def test_polynomial_kind_equals_numpy_polynomial_evaluation():
    rng = np.random.default_rng(3)
    # build C3-continuous segments by integrating random jerk-continuous data: use minimum snap
    # coefficients, then add a degree-9 term that is zero with 3 derivatives at both segment ends
    base = minimum_snap(np.array([[0, 0, -5], [2, 1, -6], [1, 3, -5.5]], dtype=float), [1.5, 2.0])
    T = [1.5, 2.0]
    coeffs = []
    for i, Ti in enumerate(T):
        seg = []
        for a in range(3):
            bump = npoly.polymul(npoly.polypow([0, 1], 4), npoly.polypow([Ti, -1], 4)) * rng.normal() * 0.01
            seg.append(npoly.polyadd(base[i, a], bump).tolist())
        coeffs.append(seg)
    yaw = [[0.0, 0.1, 0.0, 0.02], [0.1 * 1.5 + 0.02 * 1.5**3, 0.1 + 3 * 0.02 * 1.5**2, 0.06 * 1.5, -0.01]]
    ref = PolynomialReference.from_segments(T, coeffs, yaw, drag=DRAG)
    assert ref.degree == 8
    t = np.linspace(0.0, 3.5, 71)
    seg = np.where(t < 1.5, 0, 1)
    tau = t - np.where(seg == 0, 0.0, 1.5)
    for k in range(5):
        got = ref.derivative(k, t)
        for a in range(3):
            want = [npoly.polyval(tau[j], npoly.polyder(coeffs[seg[j]][a], k)) for j in range(t.size)]
            assert np.allclose(got[:, a], want, rtol=1e-12, atol=1e-10)
    for k, f in enumerate((ref.yaw, ref.yaw_rate, ref.yaw_acceleration)):
        want = [npoly.polyval(tau[j], npoly.polyder(yaw[seg[j]], k)) for j in range(t.size)]
        assert np.allclose(f(t), want, rtol=1e-12, atol=1e-12)
    # the thrust from its definition, the full reference satisfies eq. (reference)
    v, a_ = ref.velocity(t), ref.acceleration(t)
    f = np.array([0, 0, 9.81]) - np.array(DRAG) * v - a_
    assert np.allclose(ref.thrust(t), np.linalg.norm(f, axis=1), rtol=1e-13)
    veh = QuadrotorParameters(g=9.81, J=(2.5e-3, 2.1e-3, 4.3e-3), drag=DRAG, T_max=45.0)
    res = ref.trajectory(t, veh).residuals()
    assert max(res.values()) < 1e-9, res


def test_issue_example_holds_after_the_end_and_says_so():
    ref = PolynomialReference.from_segments([2.0, 1.5], [[REST, [0], [-5]], [[3], [0], [-5]]], [[0], [0]], drag=DRAG)
    assert ref.holds_at_end and ref.after_end == "holds the final point at rest"
    assert np.allclose(ref.position([2.0, 3.5, 100.0]), [[3, 0, -5]] * 3)
    assert np.allclose(ref.thrust([50.0]), 9.81)
    assert ref.covered_until() == math.inf


def test_not_at_rest_is_not_held_and_evaluation_beyond_the_end_raises():
    ref = PolynomialReference.from_segments([1.0], [[[0, 1], [0], [-5]]], drag=DRAG)   # constant speed
    assert not ref.holds_at_end and ref.covered_until() == 1.0
    with pytest.raises(InvalidParameterError, match=r"ends at t = 1 s and does not end at rest"):
        ref.position([0.5, 1.5])
    with pytest.raises(InvalidParameterError, match=r"not defined at t = -0.5"):
        ref.position(-0.5)


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize(
    "durations, coefficients, match",
    [
        ([2.0, 0.0], [[REST, [0], [-5]], [[3], [0], [-5]]], r"durations\[1\] = 0.0: every segment duration must be finite and > 0"),
        ([2.0, -1.0], [[REST, [0], [-5]], [[3], [0], [-5]]], r"durations\[1\] = -1.0"),
        ([2.0], [[REST, [0], [-5]], [[3], [0], [-5]]], r"coefficients must have one entry per segment \(1, as many as durations\); got 2"),
        ([2.0, 1.5], [[REST, [0]], [[3], [0], [-5]]], r"coefficients\[0\] must be 3 coefficient lists"),
        ([2.0, 1.5], [[REST, [0], [-5]], [[3], [], [-5]]], r"coefficients\[1\]\[1\] \(y\) must be a non-empty list"),
        ([2.0, 1.5], [[REST, [0], [-5]], [[3.1], [0], [-5]]],
         r"not C3 .* at knot 1 \(t = 2 s, between segment 0 and segment 1\): the x position is 3 at the end of segment 0 and 3.1"),
        ([2.0, 1.5], [[[0, 0, 0, 0.5], [0], [-5]], [[4, 6, 3, 0], [0], [-5]]],
         r"at knot 1 \(t = 2 s.*the x jerk is 3 at the end of segment 0 and 0 at the start of segment 1\. Make the jerk \(derivative order 3\)"),
    ],
)
def test_polynomial_bad_input_names_the_key(durations, coefficients, match):
    with pytest.raises(InvalidParameterError, match=match):
        PolynomialReference.from_segments(durations, coefficients, drag=DRAG)


def test_yaw_must_be_c1():
    with pytest.raises(InvalidParameterError, match=r"yaw_coefficients: the yaw is not C1 .* at knot 1 .*yaw rate"):
        PolynomialReference.from_segments([1.0, 1.0], [[[0], [0], [-5]]] * 2, [[0, 1], [1, 0]], drag=DRAG)


@pytest.mark.parametrize(
    "waypoints, durations, closed, match",
    [
        ([[0, 0, -5], [1, 0]], [1.0], False, r"waypoints\[1\] must be a 3-vector"),
        ([[0, 0, -5], [1, 0, "a"]], [1.0], False, r"waypoints\[1\] must be a 3-vector"),
        ([[0, 0, -5], [1, 0, -5]], [1.0, 1.0], False, r"durations must have 1 entries"),
        ([[0, 0, -5], [1, 0, -5], [0, 0, -5]], [1.0, 1.0, 1.0], True, r"do not repeat it at the end"),
        ([[0, 0, -5]], [], False, r"waypoints must be a list of at least two"),
    ],
)
def test_waypoint_bad_input(waypoints, durations, closed, match):
    with pytest.raises(InvalidParameterError, match=match):
        PolynomialReference.from_waypoints(waypoints, durations, closed=closed, drag=DRAG)


def test_samples_bad_input():
    t = np.linspace(0, 2, 30)
    P = np.column_stack([t, 0 * t, -5 + 0 * t])
    with pytest.raises(InvalidParameterError, match=r"strictly increasing: sample 5 \(t = "):
        tt = t.copy(); tt[5] = tt[4]
        PolynomialReference.from_samples(tt, P, drag=DRAG)
    with pytest.raises(InvalidParameterError, match=r"sample 3 \(row 4 of the data\) has a non-finite position"):
        PP = P.copy(); PP[3, 1] = np.nan
        PolynomialReference.from_samples(t, PP, drag=DRAG)
    with pytest.raises(InvalidParameterError, match=r"11 samples are too few for a spline of degree 5: give at least 12"):
        PolynomialReference.from_samples(t[:11], P[:11], drag=DRAG)
    with pytest.raises(InvalidParameterError, match=r"degree must be an integer from 5 to 9"):
        PolynomialReference.from_samples(t, P, degree=3, drag=DRAG)


def test_read_samples_errors(tmp_path):
    with pytest.raises(InvalidParameterError, match=r"does not exist"):
        read_samples(tmp_path / "missing.csv")
    with pytest.raises(InvalidParameterError, match=r"is not a regular file"):
        read_samples(tmp_path)
    f = tmp_path / "nan.csv"
    f.write_text("t,x,y,z\n0,0,0,-5\n0.1,nan,0,-5\n")
    with pytest.raises(InvalidParameterError, match=r"nan.csv, line 3: NaN or infinite value"):
        read_samples(f)
    f.write_text("t,x,y\n0,0,0\n")
    with pytest.raises(InvalidParameterError, match=r"line 1: the header must be t,x,y,z or t,x,y,z,yaw"):
        read_samples(f)
    f.write_text("# log\n0,0,0,-5,0.1\n0.1,1,0,-5\n")
    with pytest.raises(InvalidParameterError, match=r"line 3: expected 5 columns"):
        read_samples(f)
    f.write_text("t,x,y,z,yaw\n0,1,2,-5,0.5\n\n0.5,1,2,-5,0.25\n")
    t, p, yaw = read_samples(f)
    assert t.tolist() == [0.0, 0.5] and p.shape == (2, 3) and yaw.tolist() == [0.5, 0.25]


def test_sparse_samples_are_recorded_not_warned():
    ref = FlatReference.paper()
    for dt, sparse in ((0.2, True), (0.02, False)):
        t = np.arange(0.0, 4.0 + 1e-9, dt)
        with warnings.catch_warnings():
            warnings.simplefilter("error")          # mpccert issues no warnings
            r = PolynomialReference.from_samples(t, ref.position(t), ref.yaw(t), drag=DRAG)
        assert r.fit.sparse is sparse
        assert (r.fit.half_acceleration_difference > 0.01 * 9.81) is sparse
        assert r.fit.max_residual < 1e-9 and r.covered_until() == pytest.approx(4.0)


def test_samples_shift_time_and_unwrap_yaw():
    t = np.linspace(10.0, 13.0, 40)
    yaw = np.angle(np.exp(1j * 2.0 * (t - 10.0)))          # wraps at pi
    P = np.column_stack([np.zeros_like(t), np.zeros_like(t), -5 + 0 * t])
    r = PolynomialReference.from_samples(t, P, yaw, drag=DRAG)
    assert r.fit.time_offset == 10.0 and r.end_time == pytest.approx(3.0)
    assert np.allclose(r.yaw_rate(np.linspace(0.1, 2.9, 9)), 2.0, atol=1e-6)


# ------------------------------------------------------------------ exact interval minima
@settings(max_examples=6)
@given(st.integers(0, 10_000))
def test_exact_interval_extrema_equal_brute_force(seed):
    rng = np.random.default_rng(seed)
    n = 4
    W = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(-7, -3, n)])
    T = rng.uniform(0.6, 1.5, n - 1)
    ref = PolynomialReference.from_waypoints(W, T, drag=DRAG)
    h = float(rng.uniform(0.05, 0.4))
    a = np.arange(0.0, ref.end_time + 0.5, h)
    lo, lo_t, hi, hi_t = ref.thrust_extrema(a, a + h)
    def brute(lo_, hi_, sign):
        """Dense samples, then a second dense pass around the best sample."""
        tt = np.linspace(lo_, hi_, 801)
        v = sign * ref.thrust(tt)
        i = int(np.argmin(v))
        fine = np.linspace(tt[max(i - 1, 0)], tt[min(i + 1, tt.size - 1)], 801)
        return sign * min(float(v[i]), float(np.min(sign * ref.thrust(fine))))

    for j in range(a.size):
        b_lo, b_hi = brute(a[j], a[j] + h, 1.0), brute(a[j], a[j] + h, -1.0)
        # exact <= brute force (which samples a subset) and equal to it up to the sampling error
        assert lo[j] <= b_lo + 1e-12 and lo[j] == pytest.approx(b_lo, rel=1e-9, abs=1e-9)
        assert hi[j] >= b_hi - 1e-12 and hi[j] == pytest.approx(b_hi, rel=1e-9, abs=1e-9)
        assert a[j] <= lo_t[j] <= a[j] + h and ref.thrust([lo_t[j]])[0] == pytest.approx(lo[j], abs=1e-12)


def test_thrust_margin_uses_exact_minima_for_polynomial_references():
    ref = PolynomialReference.from_waypoints([[0, 0, -5], [3, 0, -5], [3, 3, -6]], [1.2, 1.2], drag=DRAG)
    m = ThrustMargin(ref, 30.0, 1.0, 0.05, duration=3.0, horizon=10)
    assert m.exact
    j = np.arange(m.rho_k.size)
    lo, _, hi, _ = ref.thrust_extrema(j * 0.05, (j + 1) * 0.05)
    assert np.array_equal(m.rho_k, np.minimum(lo - 1.0, 30.0 - hi))
    assert not ThrustMargin(FlatReference.paper(), 45.21, 1.0, 0.05, duration=1.0, horizon=2).exact


# ------------------------------------------------------------------ a sampled paper circle
def test_sampled_paper_circle_reproduces_thrust_and_certificate(paper, paper_certificate):
    from mpccert.certificate import certify

    ref = paper.reference()
    t = np.arange(0.0, 26.0 + 1e-9, 0.01)
    sampled = PolynomialReference.from_samples(t, ref.position(t), ref.yaw(t), drag=ref.drag)
    grid = np.linspace(0.0, 26.0, 5201)
    assert np.max(np.abs(sampled.thrust(grid) - ref.thrust(grid))) < 1e-4
    o = paper.values["outer_loop"]
    margin = ThrustMargin(sampled, paper["vehicle.T_max"], o["delta"], o["h"], duration=paper["duration"], horizon=o["horizon"])
    cert = certify(paper.model(), margin, paper.polytope(), o["Q"], o["R"], o["horizon"], Q_layout=o["Q_layout"])
    base = paper_certificate
    assert cert.rho_star == pytest.approx(base.rho_star, rel=1e-3)
    assert cert.hgamma.margin == pytest.approx(base.hgamma.margin, rel=1e-3)
    assert cert.holds == base.holds


def test_free_fall_of_a_polynomial_reference_is_reported_where_it_happens():
    ref = PolynomialReference.from_segments([1.0], [[[0], [0], [0, 0, 9.81 / 2]]], drag=DRAG)   # a = g at rest
    assert ref.thrust([0.0])[0] == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(InvalidParameterError, match=r"free fall at t = 0\.0"):
        ref.attitude_jet([0.5, 0.0])
    ref.attitude_jet([0.5])              # moving down with drag: thrust D v > 0 there
