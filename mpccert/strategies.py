r"""Hypothesis strategies that build valid mpccert objects directly.

Every strategy here is *constructive*: it draws the few free numbers of an
object and builds a valid one from them, so nothing is filtered with
``assume`` and shrinking moves towards simple, still valid objects.

=================================  =============================================
:func:`outer_loop_models`          :class:`~mpccert.model.OuterLoopModel` with drag,
                                   ``h`` and ``gamma`` in physical ranges
:func:`rho_sequences`              :math:`\rho(k)` that satisfy (or break at least
                                   once) the h/γ condition, eq. (h/gam cons)
:func:`rotations`                  uniformly distributed rotation matrices
:func:`polytopes`                  generators, sphere polytopes, random rotations
:func:`points_in_polytope`         points of :math:`\mathscr U_{i|k} = \rho\mathcal P`
:func:`inputs_in_input_set`        points of :math:`\mathscr U'_{i|k}`,
                                   eq. (input set irregular dodecahedron)
:func:`states`                     12-vectors at every scale (log-uniform norm)
:func:`admissible_states`          ``(k, x)`` with :math:`a_d, \eta \in \rho(k)\mathcal P`
:func:`critical_indices`           the sample indices where Lemma 4's bounds are attained
:func:`certificates`               certificates of random designs
:func:`scenario_certificates`      the C-MPC, D-MPC and Baseline certificates of a scenario
=================================  =============================================

This module needs ``hypothesis`` (``pip install mpccert[test]``); the rest of
mpccert does not import it.

Examples
--------
A property of Lemma 1 checked on random designs: the exact inter-sample
:math:`a_d(t)` of Appendix A stays in :math:`\rho\mathcal P` when
:math:`a_d(t_k)`, :math:`\eta(t_k)` and the held input do.

>>> import numpy as np
>>> from hypothesis import given, settings, strategies as st
>>> from mpccert.strategies import outer_loop_models, points_in_polytope, polytopes
>>> @settings(max_examples=25, derandomize=True, database=None, deadline=None)
... @given(model=outer_loop_models(), P=polytopes(), data=st.data())
... def lemma1(model, P, data):
...     a_d, eta, u = (data.draw(points_in_polytope(P, 2.0)) for _ in range(3))
...     tau = np.linspace(0.0, model.h, 33)
...     a_t = model.acceleration_between_samples(a_d, eta, u, tau)
...     assert np.all(P.gauge(a_t) <= 2.0 * (1 + 1e-12))
>>> lemma1()
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any, Sequence

import numpy as np
import numpy.typing as npt
from hypothesis import strategies as st

from .certificate import Certificate, certify
from .constraints import input_set_bounds
from .errors import InvalidParameterError
from .margin import ThrustMargin
from .model import OuterLoopModel, hgamma_bound
from .polytope import Polytope, chebyshev_ball, cube, dodecahedron, icosahedron, octahedron, sphere_polytope

__all__ = [
    "outer_loop_models",
    "rho_sequences",
    "rotations",
    "polytopes",
    "points_in_polytope",
    "inputs_in_input_set",
    "states",
    "admissible_states",
    "critical_indices",
    "sample_index",
    "certificates",
    "scenario_certificates",
    "PiecewiseLinearThrust",
]

FloatArray = npt.NDArray[np.float64]

DRAG_RANGE = (0.05, 2.0)
"""Mass-normalised drag [1/s] drawn by :func:`outer_loop_models`."""
H_RANGE = (0.005, 0.2)
"""Sampling period [s] drawn by :func:`outer_loop_models`."""
GAMMA_RANGE = (0.01, 1.0)
"""Filter time constant [s] drawn by :func:`outer_loop_models`."""

_MIN_SLACK = 1e-6
"""Smallest relative position of a drawn ratio above the h/γ bound (see :func:`rho_sequences`)."""


def _log_uniform(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Floats with a uniform logarithm on ``[lo, hi]`` (both > 0), clipped to the range."""
    if not 0 < lo <= hi:
        raise InvalidParameterError(f"a log-uniform range needs 0 < lo <= hi; got [{lo}, {hi}].")
    if lo == hi:
        return st.just(float(lo))
    return st.floats(math.log(lo), math.log(hi)).map(lambda e: min(max(math.exp(e), lo), hi))


def _check_range(name: str, rng: tuple[float, float]) -> tuple[float, float]:
    lo, hi = (float(v) for v in rng)
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
        raise InvalidParameterError(f"{name} must be a range (lo, hi) with 0 < lo <= hi; got {rng!r}.")
    return lo, hi


# ---------------------------------------------------------------- models
def outer_loop_models(
    *,
    drag: tuple[float, float] = DRAG_RANGE,
    h: tuple[float, float] = H_RANGE,
    gamma: tuple[float, float] = GAMMA_RANGE,
) -> st.SearchStrategy[OuterLoopModel]:
    r"""Outer-loop models, eq. (Main outerloop dynamics), with parameters in physical ranges.

    Each drag coefficient, ``h`` and ``gamma`` is drawn log-uniformly from its
    range, so that :math:`h/\gamma` spans 0.005 … 20 with the defaults.

    Parameters
    ----------
    drag : (float, float), optional
        Range of each of :math:`d_x, d_y, d_z` [1/s]; default (0.05, 2).
    h : (float, float), optional
        Range of the sampling period [s]; default (0.005, 0.2).
    gamma : (float, float), optional
        Range of the filter time constant :math:`\gamma` [s]; default (0.01, 1).

    Returns
    -------
    SearchStrategy[OuterLoopModel]
    """
    d_lo, d_hi = _check_range("drag", drag)
    h_lo, h_hi = _check_range("h", h)
    g_lo, g_hi = _check_range("gamma", gamma)
    d = _log_uniform(d_lo, d_hi)
    return st.builds(
        lambda dx, dy, dz, hh, gg: OuterLoopModel(drag=[dx, dy, dz], gamma=gg, h=hh),
        d, d, d, _log_uniform(h_lo, h_hi), _log_uniform(g_lo, g_hi),
    )


# ------------------------------------------------------------ rho sequences
def _hgamma_bound(h_over_gamma: float) -> float:
    r = float(h_over_gamma)
    if not (math.isfinite(r) and r > 0):
        raise InvalidParameterError(f"h_over_gamma must be a positive number; got {h_over_gamma!r}.")
    return hgamma_bound(r)


@st.composite
def _rho_sequence(
    draw: Any,
    bound: float,
    length: int,
    satisfy: bool,
    rho0: tuple[float, float],
    floor: float,
    ceiling: float,
) -> FloatArray:
    lo_ok = max(bound, floor)
    rho = np.empty(length)
    rho[0] = draw(_log_uniform(*rho0), label="rho(0)")
    bad = -1 if satisfy else draw(st.integers(0, length - 2), label="violating k")
    for k in range(length - 1):
        if k == bad:
            # at or below the bound: ratio = bound (1 - s), s in [0, 0.9]
            s = draw(st.floats(0.0, 0.9), label=f"drop below the bound at k={k}")
            nxt = rho[k] * bound * (1.0 - s)
            while nxt / rho[k] > bound:  # round-off must not lift it above the bound
                nxt = float(np.nextafter(nxt, 0.0))
        elif satisfy or draw(st.booleans(), label=f"k={k} satisfies"):
            t = draw(st.floats(_MIN_SLACK, 1.0), label=f"ratio position at k={k}")
            nxt = rho[k] * (lo_ok + t * (ceiling - lo_ok))
            while not nxt / rho[k] > bound:
                nxt = float(np.nextafter(nxt, math.inf))
        else:
            t = draw(st.floats(0.0, 1.0), label=f"free ratio at k={k}")
            nxt = rho[k] * (0.1 * bound + t * (ceiling - 0.1 * bound))
        rho[k + 1] = nxt
    return rho


def rho_sequences(
    h_over_gamma: float,
    *,
    length: int,
    satisfy: bool = True,
    rho0: tuple[float, float] = (1.0, 20.0),
    floor: float = 0.25,
    ceiling: float = 2.0,
) -> st.SearchStrategy[FloatArray]:
    r"""Sequences :math:`\rho(0), \dots, \rho(\text{length}-1)` built ratio by ratio.

    The h/γ condition of Theorem 2, eq. (h/gam cons), is

    .. math::

        \rho(k+1) > b\,\rho(k),\qquad b = e^{-r}(1+r),\ r = h/\gamma .

    With ``satisfy=True`` every ratio :math:`\rho(k+1)/\rho(k)` is drawn in
    :math:`(\max(b, \text{floor}), \text{ceiling}]`, at relative position at
    least 1e-6 above the lower end, so the strict inequality holds after
    round-off too.  With ``satisfy=False`` one drawn index ``k`` gets a ratio
    :math:`b(1-s)`, :math:`s \in [0, 0.9]` (equality included: the condition
    is strict), and every other ratio is drawn in :math:`[0.1b, \text{ceiling}]`.

    Parameters
    ----------
    h_over_gamma : float
        :math:`r = h/\gamma > 0`.
    length : int
        Number of values, >= 2.
    satisfy : bool, optional
        Whether the sequence satisfies the condition (default) or violates it
        at least once.
    rho0 : (float, float), optional
        Log-uniform range of :math:`\rho(0)` [m/s²]; default (1, 20).
    floor, ceiling : float, optional
        Range of the ratios drawn when satisfying the condition, default
        0.25 and 2.  ``floor`` keeps sequences with a tiny bound :math:`b`
        (large :math:`h/\gamma`) from collapsing to denormal numbers; it only
        matters when :math:`b < \text{floor}`.

    Returns
    -------
    SearchStrategy[ndarray]
        ``(length,)`` arrays, every entry > 0.

    Examples
    --------
    >>> from hypothesis import find, settings
    >>> from mpccert.margin import hgamma_condition
    >>> seq = find(rho_sequences(0.5, length=5), lambda s: True, settings=settings(database=None))
    >>> hgamma_condition(seq, 0.5).holds
    True
    """
    bound = _hgamma_bound(h_over_gamma)
    length = int(length)
    if length < 2:
        raise InvalidParameterError(f"length must be >= 2 (the condition compares consecutive values); got {length}.")
    lo, hi = _check_range("rho0", rho0)
    floor, ceiling = float(floor), float(ceiling)
    if not (0 < floor < 1 < ceiling and math.isfinite(ceiling)):
        raise InvalidParameterError(f"need 0 < floor < 1 < ceiling; got floor={floor}, ceiling={ceiling}.")
    return _rho_sequence(bound, length, bool(satisfy), (lo, hi), floor, ceiling)


# ------------------------------------------------------------ polytopes
@st.composite
def rotations(draw: Any) -> FloatArray:
    r"""Rotation matrices, uniformly distributed on SO(3) (Shoemake's unit-quaternion construction).

    Three uniform numbers :math:`u_1, u_2, u_3 \in [0, 1]` give the unit
    quaternion :math:`(\sqrt{1-u_1}\sin 2\pi u_2, \sqrt{1-u_1}\cos 2\pi u_2,
    \sqrt{u_1}\sin 2\pi u_3, \sqrt{u_1}\cos 2\pi u_3)`; every draw is a
    rotation, so nothing is rejected.  Shrinks towards the identity's
    neighbourhood of simple angles.
    """
    u1 = draw(_FRACTION, label="u1")
    u2 = draw(_FRACTION, label="u2")
    u3 = draw(_FRACTION, label="u3")
    a, b = math.sqrt(1.0 - u1), math.sqrt(u1)
    x, y = a * math.sin(2 * math.pi * u2), a * math.cos(2 * math.pi * u2)
    z, w = b * math.sin(2 * math.pi * u3), b * math.cos(2 * math.pi * u3)
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    # re-orthonormalise against round-off (det stays +1)
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt


_FIXED = {"cube": cube, "octahedron": octahedron, "dodecahedron": dodecahedron, "icosahedron": icosahedron}


@lru_cache(maxsize=None)
def _fixed(name: str) -> Polytope:
    return _FIXED[name]()


@lru_cache(maxsize=None)
def _sphere(n: int, method: str) -> Polytope:
    return sphere_polytope(n, method=method)  # type: ignore[arg-type]


@st.composite
def _polytope(draw: Any, max_vertices: int, rotate: bool) -> Polytope:
    kind = draw(st.sampled_from(["fixed", "fibonacci", "geodesic"]), label="kind")
    if kind == "fixed":
        P = _fixed(draw(st.sampled_from(sorted(_FIXED)), label="generator"))
    elif kind == "fibonacci":
        P = _sphere(2 * draw(st.integers(3, max(3, max_vertices // 2)), label="vertex pairs"), "fibonacci")
    else:
        f = draw(st.integers(1, 2 if max_vertices >= 42 else 1), label="frequency")
        P = _sphere(10 * f * f + 2, "geodesic")
    if rotate and draw(st.booleans(), label="rotate"):
        P = P.rotated(draw(rotations(), label="rotation"))
    return P


def polytopes(*, max_vertices: int = 42, rotate: bool = True) -> st.SearchStrategy[Polytope]:
    r"""Centrally symmetric polytopes inscribed in the unit ball (first Remark after Theorem 3).

    One of: the fixed generators (cube, octahedron, dodecahedron,
    icosahedron), a Fibonacci sphere polytope with 6 … ``max_vertices``
    vertices, or a geodesic polytope (12, or 42 vertices when
    ``max_vertices >= 42``); optionally rotated by a uniform random rotation
    (:meth:`~mpccert.polytope.Polytope.rotated`).  Every one has unit
    circumradius.  The unrotated ones are built once and cached.

    Parameters
    ----------
    max_vertices : int, optional
        Largest vertex count of a sphere polytope; default 42.
    rotate : bool, optional
        Whether random rotations are drawn (default True).
    """
    max_vertices = int(max_vertices)
    if max_vertices < 6:
        raise InvalidParameterError(f"max_vertices must be >= 6; got {max_vertices}.")
    return _polytope(max_vertices, bool(rotate))


# Strategies drawn from in the composites below, built once: building a new
# st.floats per draw cost most of the time of a drawn state.
_COMPONENT = st.floats(-1.0, 1.0)
_FRACTION = st.floats(0.0, 1.0)
_ANGLE = st.floats(0.0, 2.0 * math.pi)
_SIGN = st.booleans()


@lru_cache(maxsize=None)
def _index(n: int) -> st.SearchStrategy[int]:
    """Integers 0 .. n-1 (one strategy per n)."""
    return st.integers(0, n - 1)


@st.composite
def _unit_direction(draw: Any) -> FloatArray:
    z = draw(_COMPONENT, label="direction z")
    phi = draw(_ANGLE, label="direction angle")
    s = math.sqrt(max(0.0, 1.0 - z * z))
    return np.array([s * math.cos(phi), s * math.sin(phi), z])


@st.composite
def _point_in(draw: Any, P: Polytope, rho: float) -> FloatArray:
    on_boundary = draw(_SIGN, label="on the boundary")
    fraction = 1.0 if on_boundary else draw(_FRACTION, label="fraction of the boundary")
    if draw(_SIGN, label="at a vertex"):
        V = P.vertices
        v = V[draw(_index(V.shape[0]), label="vertex")]
        return rho * fraction * v
    d = draw(_unit_direction(), label="direction")
    return rho * fraction * d / float(P.gauge(d))


def points_in_polytope(polytope: Polytope, rho: float = 1.0) -> st.SearchStrategy[FloatArray]:
    r"""Points of :math:`\mathscr U = \rho\mathcal P = \{u : |Fu| \le \rho\}`.

    A unit direction :math:`d` (or a vertex :math:`v` of :math:`\mathcal P`)
    and a fraction :math:`f \in [0, 1]` give :math:`\rho f d/g(d)`, with
    :math:`g(d) = \max_j |f_j^\top d|` the gauge.  Half of the points lie on
    the boundary (:math:`f = 1`) and vertices are drawn as often as
    directions, so the extreme points that decide the paper's worst cases
    are hit.

    Parameters
    ----------
    polytope : Polytope
    rho : float, optional
        Circumradius :math:`\rho > 0`; default 1.

    Returns
    -------
    SearchStrategy[ndarray]
        ``(3,)`` arrays with ``polytope.gauge(u) <= rho`` up to round-off.
    """
    if not isinstance(polytope, Polytope):
        raise InvalidParameterError(f"polytope must be a Polytope; got {type(polytope).__name__}.")
    rho = float(rho)
    if not (math.isfinite(rho) and rho > 0):
        raise InvalidParameterError(f"rho must be a positive number; got {rho!r}.")
    return _point_in(polytope, rho)


@st.composite
def _convex_combination(draw: Any, V: FloatArray) -> FloatArray:
    n = V.shape[0]
    idx = [draw(_index(n), label=f"vertex {i}") for i in range(4)]
    w = np.array([1.0] + [draw(_FRACTION, label=f"weight {i}") for i in range(1, 4)])
    return (w / w.sum()) @ V[idx]


def inputs_in_input_set(
    polytope: Polytope,
    a_d: Any,
    eta: Any,
    rho_now: float,
    rho_next: float,
    h_over_gamma: float,
) -> st.SearchStrategy[FloatArray]:
    r"""Points of the unified input set :math:`\mathscr U'_{i|k}` (eq. input set irregular dodecahedron).

    :math:`\mathscr U'_{i|k} = \{u : \rho^- \le Fu \le \rho^+\}` with the
    bounds of eqs. (R-), (R+) (:func:`~mpccert.constraints.input_set_bounds`).
    Its vertices are computed once (Chebyshev centre by a small LP, then
    :class:`scipy.spatial.HalfspaceIntersection`), and each example is a
    convex combination of four drawn vertices (Carathéodory: every point of
    a 3-D polytope is one), the first with weight at least 1/4 of the sum, so
    vertices themselves are drawn too.

    Parameters
    ----------
    polytope : Polytope
    a_d, eta : (3,) array_like
        :math:`a_{d,i|k}`, :math:`\eta_{i|k}`.
    rho_now, rho_next : float
        :math:`\rho_{i|k}`, :math:`\rho_{i+1|k}`.
    h_over_gamma : float

    Returns
    -------
    SearchStrategy[ndarray]
        ``(3,)`` arrays.

    Raises
    ------
    InvalidParameterError
        If :math:`\mathscr U'_{i|k}` is empty (e.g. the h/γ condition fails
        and the state is unlucky, or :math:`a_d, \eta \notin \rho_{i|k}\mathcal P`).
    """
    from scipy.spatial import HalfspaceIntersection

    F = polytope.rows
    s = input_set_bounds(F, a_d, eta, rho_now, rho_next, h_over_gamma)
    lower, upper = np.asarray(s.lower, dtype=float), np.asarray(s.upper, dtype=float)
    scale = max(float(rho_now), float(rho_next))
    center, r = chebyshev_ball(F, lower, upper, cap=10.0 * scale)
    if r < -1e-12 * scale:
        raise InvalidParameterError(
            f"U'_(i|k) is empty for this state (largest inscribed ball radius {r:.3g} < 0); "
            "check that a_d and eta lie in rho_now P and the h/gamma condition (eq. h/gam cons)."
        )
    if r <= 1e-9 * scale:  # a lower-dimensional set: its centre is the one safe point
        return st.just(center)
    halfspaces = np.vstack([np.hstack([F, -upper[:, None]]), np.hstack([-F, lower[:, None]])])
    V = HalfspaceIntersection(halfspaces, center).intersections
    return _convex_combination(np.asarray(V))


# ---------------------------------------------------------------- states
@lru_cache(maxsize=256)
def _norms(scale_min: float, scale_max: float) -> st.SearchStrategy[float]:
    return _log_uniform(scale_min, scale_max)


@st.composite
def _vector(draw: Any, dim: int, scale_min: float, scale_max: float) -> FloatArray:
    # a point of the unit max-norm sphere: one drawn component is +-1, the others in [-1, 1]
    v = np.array([draw(_COMPONENT, label=f"component {i}") for i in range(dim)])
    j = draw(_index(dim), label="unit component")
    v[j] = 1.0 if draw(_SIGN, label="sign") else -1.0
    norm = draw(_norms(scale_min, scale_max), label="norm")
    return norm * v / np.linalg.norm(v)


def states(scale_min: float = 1e-3, scale_max: float = 1e3, *, dim: int = 12) -> st.SearchStrategy[FloatArray]:
    r"""Vectors at every scale: :math:`\|x\|_2` log-uniform in ``[scale_min, scale_max]``.

    The direction is a point of the max-norm unit sphere (one drawn component
    set to :math:`\pm1`, the others in :math:`[-1, 1]`), normalised, so the
    zero vector is never produced and every direction can be.

    Parameters
    ----------
    scale_min, scale_max : float, optional
        Range of the Euclidean norm; default 1e-3 … 1e3.
    dim : int, optional
        Dimension, default 12 (the outer-loop state, block order).
    """
    lo, hi = _check_range("scale", (scale_min, scale_max))
    dim = int(dim)
    if dim < 1:
        raise InvalidParameterError(f"dim must be >= 1; got {dim}.")
    return _vector(dim, lo, hi)


def critical_indices(certificate: Certificate) -> list[int]:
    r"""The sample indices where the certificate's bounds are attained, and their neighbours.

    :math:`\tilde\rho^+_{\min}`, :math:`\bar\rho^+_{\min}` and :math:`\rho_{\min}`
    of eq. (R star bound) (``bounds.k_tilde``, ``k_bar``, ``k_min``) and the
    worst k of the h/γ condition: where Lemma 4 and Theorem 2 are tightest.
    Clipped to ``0 .. len(rho_k) - 2``, sorted, without duplicates.
    """
    last = int(certificate.rho_k.size) - 2
    b = certificate.bounds
    ks = {b.k_tilde, b.k_bar, b.k_min, certificate.hgamma.worst_k}
    ks |= {k + d for k in ks for d in (-1, 1)}
    return sorted({min(max(int(k), 0), last) for k in ks})


def sample_index(certificate: Certificate, last: int | None = None) -> st.SearchStrategy[int]:
    """Half the time a critical index (:func:`critical_indices`), otherwise any k in ``0 .. last``.

    ``last`` defaults to ``len(rho_k) - 2`` (a claim that reads ρ(k+1)); a
    claim on ρ(k) alone passes ``len(rho_k) - 1``.
    """
    last = int(certificate.rho_k.size) - 2 if last is None else int(last)
    return st.one_of(st.sampled_from(critical_indices(certificate)), st.integers(0, last))


@st.composite
def _admissible(
    draw: Any, cert: Certificate, index: st.SearchStrategy[int], scale_min: float, scale_max: float,
) -> tuple[int, FloatArray]:
    k = draw(index, label="k")
    rho = float(cert.rho_k[k])
    x = np.empty(12)
    x[:6] = draw(_vector(6, scale_min, scale_max), label="p~, v~")
    x[6:9] = draw(_point_in(cert.polytope, rho), label="a_d")
    # eta = a_d (e.g. both at one vertex) is the worst case of Theorem 2 and Lemma 4
    same = draw(_SIGN, label="eta equals a_d")
    x[9:12] = x[6:9] if same else draw(_point_in(cert.polytope, rho), label="eta")
    return k, x


def admissible_states(
    certificate: Certificate, *, scale_min: float = 1e-3, scale_max: float = 1e3
) -> st.SearchStrategy[tuple[int, FloatArray]]:
    r"""Pairs ``(k, x)`` of a sample index and a state with :math:`a_d, \eta \in \rho(k)\mathcal P`.

    These are the states Theorem 2 and Lemma 4 speak of: the MPC keeps
    :math:`a_{d,i|k}, \eta_{i|k} \in \mathscr U_{i|k}` (Lemmas 2, 3), while
    :math:`\tilde p, \tilde v` are unconstrained, here at every scale
    (norm of the 6-vector log-uniform in ``[scale_min, scale_max]``).
    ``k`` ranges over ``0 .. len(rho_k) - 2`` so that :math:`\rho(k+1)` exists;
    half of the draws take one of the :func:`critical_indices`, where the
    bounds of Lemma 4 are attained, and half set :math:`\eta = a_d`, the
    worst case of Theorem 2 and Lemma 4 when :math:`a_d` is a vertex.

    Parameters
    ----------
    certificate : Certificate
        Supplies :math:`\rho(k)` and the polytope.
    scale_min, scale_max : float, optional
        Range of :math:`\|(\tilde p, \tilde v)\|_2`; default 1e-3 … 1e3.
    """
    if not isinstance(certificate, Certificate):
        raise InvalidParameterError(f"certificate must be a Certificate; got {type(certificate).__name__}.")
    lo, hi = _check_range("scale", (scale_min, scale_max))
    return _admissible(certificate, sample_index(certificate), lo, hi)  # the index strategy built once


# ------------------------------------------------------------ certificates
class PiecewiseLinearThrust:
    r"""A reference thrust whose margin :math:`\rho(t)` is piecewise linear through given knots.

    With ``delta = 0`` and :math:`T_{\max} = 2\max_j q_j + 1`,
    :math:`\bar T(t) = T_{\max} - q(t)`, :math:`q` the linear interpolant
    of the knots :math:`q_j` at :math:`t_j = jh`, so that
    :math:`\rho(t) = \min(\bar T - 0, T_{\max} - \bar T) = q(t)` and the
    interval minima of eq. (R(k)) are :math:`\rho(j) = \min(q_j, q_{j+1})`.
    If the knots satisfy the h/γ condition so do these minima:
    :math:`\min(q_{j+1}, q_{j+2}) > b\min(q_j, q_{j+1})` whenever
    :math:`q_{j+1} > bq_j` and :math:`q_{j+2} > bq_{j+1}` (:math:`b < 1`).

    Parameters
    ----------
    knots : (n,) array_like
        :math:`q_j > 0`.
    h : float
        Knot spacing [s].
    """

    def __init__(self, knots: Any, h: float) -> None:
        q = np.asarray(knots, dtype=np.float64)
        if q.ndim != 1 or q.size < 2 or not np.all(q > 0):
            raise InvalidParameterError(f"knots must be >= 2 positive values; got {q!r}.")
        self.knots = q
        self.h = float(h)
        self.T_max = 2.0 * float(np.max(q)) + 1.0
        self._t = self.h * np.arange(q.size)

    def thrust(self, t: Any) -> FloatArray:
        """:math:`\\bar T(t) = T_{\\max} - q(t)` (constant beyond the last knot)."""
        return self.T_max - np.interp(np.asarray(t, dtype=np.float64), self._t, self.knots)


@st.composite
def _certificate(
    draw: Any,
    models: st.SearchStrategy[OuterLoopModel],
    polys: st.SearchStrategy[Polytope],
    steps: tuple[int, int],
    horizon: tuple[int, int],
    weights: tuple[float, float],
    kappa_fraction: float,
    lu_factor: float,
) -> Certificate:
    model = draw(models, label="model")
    P = draw(polys, label="polytope")
    K = draw(st.integers(*steps), label="steps")
    N = draw(st.integers(*horizon), label="horizon")
    knots = draw(rho_sequences(model.h_over_gamma, length=K + N + 1), label="rho knots")
    ref = PiecewiseLinearThrust(knots, model.h)
    margin = ThrustMargin(ref, ref.T_max, 0.0, model.h, duration=K * model.h, horizon=N, samples_per_interval=2)
    w = _log_uniform(*weights)
    Q = [draw(w, label=f"Q[{i}]") for i in range(12)]
    R = [draw(w, label=f"R[{i}]") for i in range(3)]
    return certify(model, margin, P, Q, R, N, kappa_fraction=kappa_fraction, lu_factor=lu_factor)


def certificates(
    *,
    models: st.SearchStrategy[OuterLoopModel] | None = None,
    polytopes: st.SearchStrategy[Polytope] | None = None,
    steps: tuple[int, int] = (2, 8),
    horizon: tuple[int, int] = (1, 4),
    weights: tuple[float, float] = (0.01, 100.0),
    kappa_fraction: float = 0.5,
    lu_factor: float = 1.01,
) -> st.SearchStrategy[Certificate]:
    r"""Certificates (:func:`~mpccert.certificate.certify`) of random designs that satisfy the h/γ condition.

    A model (:func:`outer_loop_models`), a polytope (:func:`polytopes`), a
    run of ``K`` steps and a horizon ``N`` are drawn; the thrust margin is
    the piecewise-linear :class:`PiecewiseLinearThrust` through
    :func:`rho_sequences` knots, so :math:`\rho(k)` satisfies eq. (h/gam
    cons) by construction; :math:`Q` and :math:`R` are diagonal with entries
    log-uniform in ``weights``.  Every check of the result holds.

    Parameters
    ----------
    models : SearchStrategy[OuterLoopModel], optional
        Default :func:`outer_loop_models`.
    polytopes : SearchStrategy[Polytope], optional
        Default the module's :func:`polytopes`.
    steps, horizon : (int, int), optional
        Inclusive ranges of ``K`` and ``N``.
    weights : (float, float), optional
        Range of the diagonal entries of :math:`Q` and :math:`R`.
    kappa_fraction, lu_factor : float, optional
        Passed to :func:`~mpccert.certificate.certify`.
    """
    models = outer_loop_models() if models is None else models
    polys = _polytope(42, True) if polytopes is None else polytopes
    ranges = []
    for name, (lo, hi) in (("steps", steps), ("horizon", horizon)):
        if not (1 <= int(lo) <= int(hi)):
            raise InvalidParameterError(f"{name} must be a range (lo, hi) with 1 <= lo <= hi; got {(lo, hi)!r}.")
        ranges.append((int(lo), int(hi)))
    return _certificate(
        models, polys, ranges[0], ranges[1], _check_range("weights", weights),
        float(kappa_fraction), float(lu_factor),
    )


def scenario_certificates(
    scenario: Any, controllers: Sequence[str] = ("c-mpc", "d-mpc", "baseline")
) -> st.SearchStrategy[Certificate]:
    """The certificates of a scenario's controllers (:meth:`~mpccert.scenario.Scenario.controller_certificate`).

    They are computed once, when the strategy is built; the strategy picks
    one.  ``"c-mpc"`` (the dodecahedron) shrinks first.
    """
    certs = [scenario.controller_certificate(name) for name in controllers]
    if not certs:
        raise InvalidParameterError("controllers must name at least one controller.")
    return st.sampled_from(certs)
