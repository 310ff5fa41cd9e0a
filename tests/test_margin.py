"""Tests of mpccert.margin: rho(t) (eq. R(t)), rho(k) (eq. R(k)) and the h/gamma condition.

The references are tiny fakes with an explicit thrust T_bar(t) so that we know
where the minima of rho lie; FlatReference.paper() is used for the paper's
scenario.  Everything is compared with the definitions (dense brute force,
closed forms), never with stored outputs.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpccert.errors import InfeasibleReferenceError, InvalidParameterError, NonFiniteError
from mpccert.margin import ThrustMargin, hgamma_condition
from mpccert.reference import FlatReference

DENSE = 40001  # dense samples per closed interval (endpoints included)


# ------------------------------------------------------------------ fakes
class SinRef:
    """T_bar(t) = mean + amp * sin(omega t + phase); no ``g`` attribute."""

    def __init__(self, mean: float, amp: float, omega: float, phase: float = 0.0):
        self.mean, self.amp, self.omega, self.phase = mean, amp, omega, phase

    def thrust(self, t):
        t = np.asarray(t, dtype=np.float64)
        return self.mean + self.amp * np.sin(self.omega * t + self.phase)


class SinRefWithG(SinRef):
    def __init__(self, *args, g: float, **kwargs):
        super().__init__(*args, **kwargs)
        self.g = g


class BumpRef:
    """Two narrow bumps in one interval: a lower one on a coarse sample, a higher one between samples."""

    def __init__(self, t1, a1, t2, a2, width):
        self.t1, self.a1, self.t2, self.a2, self.w = t1, a1, t2, a2, width

    def thrust(self, t):
        t = np.asarray(t, dtype=np.float64)
        return (
            30.0
            + self.a1 * np.exp(-(((t - self.t1) / self.w) ** 2))
            + self.a2 * np.exp(-(((t - self.t2) / self.w) ** 2))
        )


class NoThrust:
    g = 9.81


class NotCallable:
    thrust = 3.0


def rho_def(ref, T_max, delta, t):
    """Eq. (R(t)) written out."""
    T = ref.thrust(np.asarray(t, dtype=np.float64))
    return np.minimum(T - delta, T_max - T)


def dense_interval_values(ref, T_max, delta, h, j, n=DENSE):
    t = h * (j + np.linspace(0.0, 1.0, n))
    return rho_def(ref, T_max, delta, t)


def peak_phase(omega: float, t_peak: float) -> float:
    """Phase that puts a maximum of sin(omega t + phase) at t_peak."""
    return math.pi / 2.0 - omega * t_peak


@pytest.fixture(scope="module")
def paper_margin():
    ref = FlatReference.paper()
    return ThrustMargin(ref, 45.21, 1.0, 0.05, duration=25.0, horizon=20)


# -------------------------------------------------------------- rho(t)
_SIN = SinRef(30.0, 5.0, 2.0 * math.pi, 0.3)
_SIN_MARGIN = ThrustMargin(_SIN, 40.0, 1.0, 0.1, duration=1.0, horizon=2)
# branches cross (T_bar - delta = T_max - T_bar at T_bar = 31)
_KINK_MARGIN = ThrustMargin(_SIN, 61.0, 1.0, 0.1, duration=1.0, horizon=2)


@given(t=st.lists(st.floats(-10.0, 50.0), min_size=1, max_size=20))
@settings(derandomize=True, deadline=None, max_examples=50)
def test_rho_is_min_of_the_two_thrust_margins(t):
    t = np.array(t)
    for margin, T_max in ((_SIN_MARGIN, 40.0), (_KINK_MARGIN, 61.0)):
        T = 30.0 + 5.0 * np.sin(2.0 * math.pi * t + 0.3)
        expected = np.minimum(T - 1.0, T_max - T)
        got = margin.rho(t)
        assert got.shape == t.shape
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


def test_rho_scalar_and_paper_reference(paper_margin):
    ref = paper_margin.reference
    assert paper_margin.rho(0.3).shape == (1,)
    t = np.linspace(0.0, 26.0, 137)
    T = ref.thrust(t)
    np.testing.assert_allclose(paper_margin.rho(t), np.minimum(T - 1.0, 45.21 - T), rtol=0, atol=1e-12)
    # in the paper's scenario T_bar stays in ~[32, 36.7], so the upper branch is the active one
    assert np.all(45.21 - T < T - 1.0)


# ----------------------------------------------------------- rho(k): minima
def _check_against_dense(margin, ref, T_max, delta):
    h = margin.h
    for j in range(margin.rho_k.size):
        vals = dense_interval_values(ref, T_max, delta, h, j)
        # a true minimum over the closed interval: below every sample ...
        assert margin.rho_k[j] <= np.min(vals) + 1e-12, j
        # ... and not below the (dense) minimum by more than the sampling error
        assert margin.rho_k[j] >= np.min(vals) - 1e-9, j


def test_rho_k_interior_minima_upper_branch():
    """Peaks of T_bar (minima of T_max - T_bar) at 45 % of every 10th interval."""
    h, omega = 0.1, 2.0 * math.pi  # period 1 s = 10 h
    ref = SinRef(30.0, 5.0, omega, peak_phase(omega, 0.045))
    T_max, delta = 40.0, 1.0
    m = ThrustMargin(ref, T_max, delta, h, duration=3.0, horizon=5)
    _check_against_dense(m, ref, T_max, delta)
    peak_intervals = [0, 10, 20, 30]
    for j in peak_intervals:
        # closed form: rho_k = T_max - (mean + amp)
        assert m.rho_k[j] == pytest.approx(T_max - 35.0, abs=1e-9)
        assert j * h < m.argmin_times[j] < (j + 1) * h
        assert m.argmin_times[j] == pytest.approx(j * h + 0.045, abs=1e-5)
        # an endpoint-only implementation would overstate rho_k by a clear amount
        ends = rho_def(ref, T_max, delta, np.array([j * h, (j + 1) * h]))
        assert np.min(ends) - m.rho_k[j] > 0.1


def test_rho_k_interior_minima_lower_branch():
    """Troughs of T_bar with a large T_max: rho = T_bar - delta is minimal inside intervals."""
    h, omega = 0.1, 2.0 * math.pi
    t_trough = 0.062
    ref = SinRef(30.0, 5.0, omega, -math.pi / 2.0 - omega * t_trough)
    T_max, delta = 100.0, 1.0
    m = ThrustMargin(ref, T_max, delta, h, duration=2.0, horizon=3)
    _check_against_dense(m, ref, T_max, delta)
    for j in (0, 10, 20):
        assert m.rho_k[j] == pytest.approx(25.0 - delta, abs=1e-9)
        ends = rho_def(ref, T_max, delta, np.array([j * h, (j + 1) * h]))
        assert np.min(ends) - m.rho_k[j] > 0.1


def test_rho_k_minimum_at_an_endpoint():
    """A peak of T_bar exactly at t = 0.3 = 3h: intervals 2 and 3 have their minimum at that endpoint."""
    h, omega = 0.1, 2.0 * math.pi
    ref = SinRef(30.0, 5.0, omega, peak_phase(omega, 0.3))
    T_max, delta = 40.0, 1.0
    m = ThrustMargin(ref, T_max, delta, h, duration=1.0, horizon=2)
    _check_against_dense(m, ref, T_max, delta)
    for j in (2, 3):
        assert m.rho_k[j] == pytest.approx(T_max - 35.0, abs=1e-12)
        assert m.argmin_times[j] == pytest.approx(0.3, abs=1e-5)
    # on an interval where rho is monotone the minimum is the smaller endpoint value
    for j in (4, 5, 6):
        ends = rho_def(ref, T_max, delta, np.array([j * h, (j + 1) * h]))
        vals = dense_interval_values(ref, T_max, delta, h, j)
        assert np.all(np.diff(vals) > 0) or np.all(np.diff(vals) < 0)
        assert m.rho_k[j] == pytest.approx(np.min(ends), abs=1e-12)


def test_rho_k_kink_where_the_branches_cross():
    """delta = 1, T_max = 61: T_bar - delta and T_max - T_bar cross at T_bar = 31 inside intervals."""
    h, omega = 0.1, 2.0 * math.pi
    ref = SinRef(30.0, 5.0, omega, 0.3)
    T_max, delta = 61.0, 1.0
    m = _KINK_MARGIN
    T_grid = ref.thrust(h * np.arange(m.rho_k.size + 1))
    crossing = np.flatnonzero((T_grid[:-1] - 31.0) * (T_grid[1:] - 31.0) < 0)
    assert crossing.size >= 2  # the kink is really inside some intervals
    _check_against_dense(m, ref, T_max, delta)
    # both branches decide some rho_k: the lower one at T_bar troughs, the upper one at peaks
    T_at = ref.thrust(m.argmin_times)
    assert np.any(T_at < 31.0 - 1e-6) and np.any(T_at > 31.0 + 1e-6)
    # and on crossing intervals the min is one of the branches' minima, consistent with rho()
    np.testing.assert_allclose(m.rho(m.argmin_times), m.rho_k, rtol=0, atol=1e-12)


def test_rho_k_paper_reference_against_dense(paper_margin):
    m = paper_margin
    ref = m.reference
    for j in range(0, m.rho_k.size, 13):
        vals = dense_interval_values(ref, 45.21, 1.0, m.h, j, n=20001)
        assert m.rho_k[j] <= np.min(vals) + 1e-12
        assert m.rho_k[j] >= np.min(vals) - 1e-9


def test_rho_k_is_the_true_minimum_with_two_minima_in_one_interval():
    # h = 1, 32 samples per interval: coarse spacing 1/31.  Bump 1 (height 1) sits on sample 10,
    # bump 2 (height 1.5) midway between samples 20 and 21, where the samples see only ~0.78.
    ref = BumpRef(10.0 / 31.0, 1.0, 20.5 / 31.0, 1.5, 0.02)
    T_max, delta = 40.0, 1.0
    m = ThrustMargin(ref, T_max, delta, 1.0, duration=1.0, horizon=1)
    vals = dense_interval_values(ref, T_max, delta, 1.0, 0, n=200001)
    assert np.min(vals) == pytest.approx(8.5, abs=1e-6)
    assert m.rho_k[0] <= np.min(vals) + 1e-12


# ------------------------------------------------------ bookkeeping of rho(k)
@pytest.mark.parametrize("h,duration,horizon", [(0.1, 0.3, 1), (0.05, 1.0, 7), (0.2, 2.0, 3)])
def test_lengths_steps_and_argmin_times(h, duration, horizon):
    ref = SinRef(30.0, 5.0, 3.0, 0.2)
    m = ThrustMargin(ref, 40.0, 1.0, h, duration=duration, horizon=horizon)
    steps = round(duration / h)
    assert m.steps == steps and isinstance(m.steps, int)
    assert m.horizon == horizon
    assert m.rho_k.shape == (steps + horizon,)
    assert m.argmin_times.shape == (steps + horizon,)
    j = np.arange(steps + horizon)
    assert np.all(m.argmin_times >= j * h - 1e-15)
    assert np.all(m.argmin_times <= (j + 1) * h + 1e-15)
    np.testing.assert_allclose(m.rho(m.argmin_times), m.rho_k, rtol=0, atol=1e-12)
    assert (m.T_max, m.delta, m.h) == (40.0, 1.0, h)
    with pytest.raises(ValueError):
        m.rho_k[0] = 0.0
    with pytest.raises(ValueError):
        m.argmin_times[0] = 0.0


def test_rho_interval_indexing_and_range():
    m = ThrustMargin(SinRef(30.0, 5.0, 3.0), 40.0, 1.0, 0.1, duration=1.0, horizon=4)
    n = m.rho_k.size
    assert n == 14
    for k in range(m.steps):
        for i in range(m.horizon + 1):
            assert m.rho_interval(k, i) == m.rho_k[k + i]
    assert m.rho_interval(3) == m.rho_k[3]
    for k, i in ((n, 0), (m.steps, m.horizon), (-1, 0), (0, n)):
        with pytest.raises(InvalidParameterError, match=rf"k \+ i must lie in \[0, {n - 1}\].*k={k}, i={i}"):
            m.rho_interval(k, i)


# ------------------------------------------------------------- feasibility
def _parse_infeasible(msg):
    mt = re.search(r"rho\(t\) = (\S+) <= 0 first at t = (\S+) s", msg)
    assert mt, msg
    return float(mt.group(1)), float(mt.group(2))


def _value_tol(t0, slope_bound):
    """t is printed with 6 significant digits: rho(t0) is known up to |rho'| * rounding of t."""
    half_unit = 0.5 * 10.0 ** (math.floor(math.log10(abs(t0))) - 5)
    return slope_bound * half_unit + 1e-9


def test_reference_reaching_T_max_is_infeasible_with_first_time_and_value():
    ref = SinRef(30.0, 5.0, 1.0)  # T_bar = T_max = 34 first at t = asin(0.8)
    with pytest.raises(InfeasibleReferenceError) as exc:
        ThrustMargin(ref, 34.0, 1.0, 0.02, duration=2.0, horizon=5)
    msg = str(exc.value)
    value, t0 = _parse_infeasible(msg)
    t_first = math.asin(0.8)
    assert t0 == pytest.approx(t_first, abs=1e-3)
    assert t0 >= t_first - _value_tol(t0, 1.0)  # reported: a time where rho <= 0 already
    assert value <= 0.0
    assert value == pytest.approx(float(rho_def(ref, 34.0, 1.0, [t0])[0]), abs=_value_tol(t0, 5.0))
    mT = re.search(r"T_bar = (\S+) is not below T_max = 34", msg)
    assert mT, msg
    assert float(mT.group(1)) == pytest.approx(float(ref.thrust(np.array([t0]))[0]), rel=1e-5)


def test_reference_below_delta_is_infeasible():
    ref = SinRef(30.0, 5.0, 1.0)  # T_bar = delta = 26 first at t = pi + asin(0.8)
    with pytest.raises(InfeasibleReferenceError) as exc:
        ThrustMargin(ref, 100.0, 26.0, 0.02, duration=5.0, horizon=5)
    msg = str(exc.value)
    value, t0 = _parse_infeasible(msg)
    t_first = math.pi + math.asin(0.8)
    assert t0 == pytest.approx(t_first, abs=1e-3)
    assert value <= 0.0
    assert value == pytest.approx(float(rho_def(ref, 100.0, 26.0, [t0])[0]), abs=_value_tol(t0, 5.0))
    assert re.search(r"is not above delta = 26", msg), msg


def test_infeasibility_in_the_horizon_tail_counts():
    """rho <= 0 only after the run but before (K+N)h is still infeasible: [0, (K+N)h] is checked."""
    ref = SinRef(30.0, 5.0, 1.0)  # rho <= 0 on [0.9273, 2.214] for T_max = 34
    ok = ThrustMargin(ref, 34.0, 1.0, 0.02, duration=0.9, horizon=1)  # covers [0, 0.92]
    assert np.all(ok.rho_k > 0)
    with pytest.raises(InfeasibleReferenceError):
        ThrustMargin(ref, 34.0, 1.0, 0.02, duration=0.9, horizon=5)  # covers [0, 1.0]


def test_T_max_must_exceed_g_when_reference_has_g():
    ref = SinRefWithG(9.0, 0.1, 1.0, g=9.81)
    with pytest.raises(InvalidParameterError, match=r"T_max must exceed g = 9\.81"):
        ThrustMargin(ref, 9.81, 1.0, 0.1, duration=1.0, horizon=2)
    with pytest.raises(InvalidParameterError, match="T_max"):
        ThrustMargin(ref, 5.0, 1.0, 0.1, duration=1.0, horizon=2)
    m = ThrustMargin(ref, 9.82, 1.0, 0.1, duration=1.0, horizon=2)
    assert np.all(m.rho_k > 0)
    # without a g attribute any positive T_max above the thrust is fine
    m2 = ThrustMargin(SinRef(3.0, 0.1, 1.0), 5.0, 1.0, 0.1, duration=1.0, horizon=2)
    assert np.all(m2.rho_k > 0)


@pytest.mark.parametrize(
    "kwargs,pattern",
    [
        (dict(delta=-0.1), r"^delta must be >= 0"),
        (dict(h=0.0), r"^h must be > 0"),
        (dict(h=-0.05), r"^h must be > 0"),
        (dict(duration=1.05), r"^duration must be a positive whole number of samples"),
        (dict(duration=0.0), r"^duration must be > 0"),
        (dict(horizon=0), r"^horizon must be a positive integer"),
        (dict(horizon=1.5), r"^horizon must be a positive integer"),
        (dict(horizon=True), r"^horizon must be a positive integer"),
        (dict(T_max=0.0), r"^T_max must be > 0"),
        (dict(samples_per_interval=1), r"samples_per_interval"),
    ],
)
def test_bad_parameters_are_named(kwargs, pattern):
    args = dict(T_max=40.0, delta=1.0, h=0.1, duration=1.0, horizon=2)
    args.update(kwargs)
    T_max, delta, h = args.pop("T_max"), args.pop("delta"), args.pop("h")
    with pytest.raises(InvalidParameterError, match=pattern):
        ThrustMargin(SinRef(30.0, 5.0, 1.0), T_max, delta, h, **args)


def test_non_finite_parameters_and_references_without_thrust():
    with pytest.raises(NonFiniteError, match="h"):
        ThrustMargin(SinRef(30.0, 5.0, 1.0), 40.0, 1.0, float("nan"), duration=1.0, horizon=2)
    for bad in (NoThrust(), NotCallable(), object()):
        with pytest.raises(InvalidParameterError, match=r"thrust\(t\)"):
            ThrustMargin(bad, 40.0, 1.0, 0.1, duration=1.0, horizon=2)


# ------------------------------------------------------------ h/gamma condition
@given(
    rho=st.lists(st.floats(0.01, 100.0), min_size=2, max_size=40),
    r=st.floats(1e-3, 5.0),
)
@settings(derandomize=True, deadline=None, max_examples=80)
def test_hgamma_condition_agrees_with_numpy(rho, r):
    c = hgamma_condition(rho, r)
    rho = np.array(rho)
    bound = math.exp(-r) * (1.0 + r)
    ratios = rho[1:] / rho[:-1]
    assert c.bound == pytest.approx(bound, rel=1e-15)
    np.testing.assert_allclose(c.ratios, ratios, rtol=1e-15)
    viol = np.flatnonzero(~(ratios > bound))
    np.testing.assert_array_equal(c.violations, viol)
    assert c.holds == (viol.size == 0)
    assert c.worst_k == int(np.argmin(ratios))
    assert c.min_ratio == pytest.approx(float(np.min(ratios)), rel=1e-15)
    assert c.margin == pytest.approx(float(np.min(ratios)) - bound, abs=1e-15)
    assert c.holds == (c.margin > 0)


@given(
    n=st.integers(3, 30),
    data=st.data(),
    r=st.floats(0.01, 3.0),
    shrink=st.floats(0.01, 0.999),
)
@settings(derandomize=True, deadline=None, max_examples=50)
def test_hgamma_violation_at_a_chosen_k(n, data, r, shrink):
    k = data.draw(st.integers(0, n - 2), label="k")
    bound = math.exp(-r) * (1.0 + r)
    rho = np.full(n, 2.0)
    # a drop to shrink * bound at step k; afterwards flat again (ratio 1 > bound)
    rho[k + 1 :] = 2.0 * bound * shrink
    c = hgamma_condition(rho, r)
    assert not c.holds
    np.testing.assert_array_equal(c.violations, [k])
    assert c.worst_k == k
    assert c.margin < 0


def test_hgamma_is_strict_and_bound_is_alpha_plus_beta():
    r = 0.5
    alpha, beta = math.exp(-r), r * math.exp(-r)
    rho = np.array([1.0, alpha + beta, 1.0])  # ratio exactly the bound at k = 0
    c = hgamma_condition(rho, r)
    assert c.bound == pytest.approx(alpha + beta, rel=1e-15)
    assert c.ratios[0] == c.bound
    assert not c.holds
    np.testing.assert_array_equal(c.violations, [0])
    assert c.margin == 0.0


def test_hgamma_condition_rejects_bad_input():
    with pytest.raises(InvalidParameterError, match="h_over_gamma"):
        hgamma_condition([1.0, 2.0], 0.0)
    with pytest.raises(InvalidParameterError, match="h_over_gamma"):
        hgamma_condition([1.0, 2.0], -1.0)
    with pytest.raises(InvalidParameterError, match="rho_k"):
        hgamma_condition([1.0], 0.5)
    with pytest.raises(InvalidParameterError, match="rho_k"):
        hgamma_condition([[1.0, 2.0]], 0.5)


def test_margin_hgamma_uses_h_over_gamma(paper_margin):
    m = paper_margin
    for gamma in (0.1, 0.5, 0.07):
        a = m.hgamma(gamma)
        b = hgamma_condition(m.rho_k, m.h / gamma)
        assert a.holds == b.holds and a.worst_k == b.worst_k
        assert a.bound == pytest.approx(math.exp(-m.h / gamma) * (1 + m.h / gamma), rel=1e-15)
        np.testing.assert_array_equal(a.violations, b.violations)
    with pytest.raises(InvalidParameterError, match="gamma"):
        m.hgamma(0.0)


def test_paper_scenario_hgamma(paper_margin):
    """Paper: h = 50 ms, T_max = 45.21, run 25 s, N = 20; gamma = 0.1 satisfies eq. (h/gam cons)."""
    m = paper_margin
    assert m.steps == 500 and m.rho_k.size == 520
    assert np.all(m.rho_k > 0)
    ok = m.hgamma(0.1)
    assert ok.holds and ok.violations.size == 0 and ok.margin > 0
    ratios = m.rho_k[1:] / m.rho_k[:-1]
    assert np.all(ratios > math.exp(-0.5) * 1.5)
    bad = m.hgamma(0.5)
    assert not bad.holds and bad.violations.size > 0 and bad.margin < 0
    np.testing.assert_array_equal(bad.violations, np.flatnonzero(~(ratios > math.exp(-0.1) * 1.1)))


def test_hgamma_grid_matches_pointwise_condition():
    from mpccert import FlatReference, ThrustMargin, hgamma_grid
    from mpccert.margin import hgamma_condition

    ref = FlatReference.paper()
    grid = hgamma_grid(ref, T_max=45.21, delta=1.0, duration=5.0, horizon=5,
                       h_values=[0.025, 0.05], gamma_values=[0.05, 0.1, 0.5])
    for i, h in enumerate(grid.h):
        m = ThrustMargin(ref, 45.21, 1.0, float(h), duration=5.0, horizon=5)
        for j, g in enumerate(grid.gamma):
            hg = hgamma_condition(m.rho_k, h / g)
            assert grid.margin[i, j] == pytest.approx(hg.margin, abs=1e-14)
            assert bool(grid.holds[i, j]) == hg.holds
    # gamma = 0.5 fails, 0.1 holds at h = 0.05 (the paper's design)
    assert grid.largest_gamma(0.05) == 0.1
    with pytest.raises(InvalidParameterError, match="not on the grid"):
        grid.largest_gamma(0.07)
    with pytest.raises(InvalidParameterError, match="gamma_values"):
        hgamma_grid(ref, T_max=45.21, delta=1.0, duration=5.0, horizon=5, h_values=[0.05], gamma_values=[-1.0])


# ------------------------------------------- the vectorised float mode against the old loop
def _old_rho_k(margin):
    """The previous algorithm, as the benchmark keeps it (benchmarks/certify_speed.py: old_rho_k)."""
    import importlib.util
    import sys
    from pathlib import Path

    name = "_certify_speed_reference"
    module = sys.modules.get(name)
    if module is None:
        path = Path(__file__).resolve().parents[1] / "benchmarks" / "certify_speed.py"
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # dataclasses in the script look themselves up here
        spec.loader.exec_module(module)
    return module.old_rho_k(margin)


def _agree_with_old(margin):
    old = _old_rho_k(margin)
    new = margin.rho_k
    np.testing.assert_allclose(new, old, rtol=1e-12, atol=0)
    # both are values of rho at points of the interval: the smaller one is the better minimum,
    # and the new one is never worse than the old by more than float noise
    assert np.all(new <= old + 1e-13 * np.abs(old))


def test_vectorised_minima_agree_with_the_old_loop_on_the_paper_trajectory():
    """The first 3 s of the paper run (the whole run, 2.5 s of the old loop alone, is the slow test below)."""
    _agree_with_old(ThrustMargin(FlatReference.paper(), 45.21, 1.0, 0.05, duration=3.0, horizon=20))


@pytest.mark.slow
def test_vectorised_minima_agree_with_the_old_loop_on_the_paper_run(paper_margin):
    _agree_with_old(paper_margin)


def test_derivative_brackets_and_value_brackets_agree():
    """A FlatReference (brackets from dT/dt) and the same thrust behind a thrust-only wrapper."""
    ref = FlatReference(["cos(3*t)", "0.5*sin(5*t)", "-10 + sin(2*t)"], drag=(0.26, 0.28, 0.42))

    class ThrustOnly:
        def thrust(self, t):
            return ref.thrust(t)

    for T_max, delta in ((40.0, 1.0), (2.0 * 12.0, 1.0)):  # the second puts the kink inside the run
        a = ThrustMargin(ref, T_max, delta, 0.05, duration=3.0, horizon=5)
        b = ThrustMargin(ThrustOnly(), T_max, delta, 0.05, duration=3.0, horizon=5)
        np.testing.assert_allclose(a.rho_k, b.rho_k, rtol=1e-12, atol=0)


class _CountingFlat(FlatReference):
    """A FlatReference that counts the times at which its derivatives are evaluated."""

    __slots__ = ()
    counts: dict[int, int] = {}

    def derivative(self, order, t):
        out = super().derivative(order, t)
        _CountingFlat.counts[id(self)] = _CountingFlat.counts.get(id(self), 0) + out.shape[0]
        return out

    def thrust(self, t):
        out = super().thrust(t)
        _CountingFlat.counts[id(self)] = _CountingFlat.counts.get(id(self), 0) + out.shape[0]
        return out


def test_hover_costs_no_more_than_the_paper_trajectory():
    """Issue 10 item 4: a constant rho used to count every sample as a local minimum."""
    drag = (0.26, 0.28, 0.42)
    hover = _CountingFlat(["0", "0", "-10"], drag=drag)
    paper = _CountingFlat(["2*cos(4*t)", "2*sin(4*t)", "-10 + 2*sin(2*t)"], "0.2*t", drag=drag)
    mh = ThrustMargin(hover, 45.21, 1.0, 0.05, duration=25.0, horizon=20)
    mp = ThrustMargin(paper, 45.21, 1.0, 0.05, duration=25.0, horizon=20)
    n_hover, n_paper = _CountingFlat.counts[id(hover)], _CountingFlat.counts[id(paper)]
    # the dense samples (3 derivatives at 520 * 32 points) and nothing else for hover
    assert n_hover == 3 * 520 * 32
    assert n_hover <= n_paper
    np.testing.assert_array_equal(mh.rho_k, np.full(520, min(9.81 - 1.0, 45.21 - 9.81)))
    assert mp.rho_k.min() > 0


def test_flat_stretches_bracket_nothing():
    from mpccert.margin import _candidate_brackets

    grid = np.linspace(0.0, 1.0, 8)[None, :].repeat(3, axis=0)
    flat = np.full_like(grid, 5.0)
    for dF in (np.zeros_like(grid), None):
        rows, a, b = _candidate_brackets(grid, flat, dF)
        assert rows.size == a.size == b.size == 0
    # a minimum at 0.55, between samples 3 (3/7) and 4 (4/7); with the derivative: exactly [3, 4]
    F = (grid - 0.55) ** 2
    rows, a, b = _candidate_brackets(grid, F, 2.0 * (grid - 0.55))
    np.testing.assert_array_equal(rows, [0, 1, 2])
    np.testing.assert_array_equal(a, grid[:, 3])
    np.testing.assert_array_equal(b, grid[:, 4])
    # without it: the two sub-intervals around the smallest sample (4), i.e. [3, 5]
    rows, a, b = _candidate_brackets(grid, F, None)
    np.testing.assert_array_equal(rows, [0, 1, 2])
    np.testing.assert_array_equal(a, grid[:, 3])
    np.testing.assert_array_equal(b, grid[:, 5])
    # a monotone F: with the derivative nothing (its minimum is the endpoint sample); without it
    # the samples cannot exclude a dip next to the smallest one, so [0, 1] is refined
    assert _candidate_brackets(grid, grid.copy(), np.ones_like(grid))[0].size == 0
    rows, a, b = _candidate_brackets(grid, grid.copy(), None)
    np.testing.assert_array_equal(a, grid[:, 0])
    np.testing.assert_array_equal(b, grid[:, 1])


def test_long_run_float_mode_is_vectorised():
    """One hour of the paper trajectory: bounded memory (chunks) and the same minima as short runs."""
    ref = FlatReference.paper()
    long = ThrustMargin(ref, 45.21, 1.0, 0.05, duration=400.0, horizon=20)
    short = ThrustMargin(ref, 45.21, 1.0, 0.05, duration=25.0, horizon=20)
    np.testing.assert_array_equal(long.rho_k[: short.rho_k.size], short.rho_k)
    assert long.rho_k.size == 8020


def test_margin_is_immutable_and_its_time_invariant_copy_is_built_not_patched(paper_margin):
    """No attribute can be set; to_time_invariant leaves its source untouched and shares only inputs."""
    before = paper_margin.rho_k.copy()
    ti = paper_margin.to_time_invariant()
    for m in (paper_margin, ti):
        with pytest.raises(AttributeError, match="immutable"):
            m._rho_k = before
        with pytest.raises(AttributeError, match="immutable"):
            m.anything = 1
        assert not m.rho_k.flags.writeable and not m.argmin_times.flags.writeable
    assert not paper_margin.time_invariant and ti.time_invariant
    np.testing.assert_array_equal(paper_margin.rho_k, before)
    np.testing.assert_array_equal(ti.rho_k, np.full_like(before, before.min()))
    assert (ti.T_max, ti.delta, ti.h, ti.steps, ti.horizon, ti.reference) == (
        paper_margin.T_max, paper_margin.delta, paper_margin.h, paper_margin.steps, paper_margin.horizon,
        paper_margin.reference)
    np.testing.assert_array_equal(ti.rho([0.0, 1.0]), paper_margin.rho([0.0, 1.0]))  # the true rho(t)
