r"""The references people fly: piecewise polynomials, minimum-snap waypoint courses, sampled logs.

Three reference kinds besides the expression reference :class:`~mpccert.reference.FlatReference`,
all of one class, :class:`PolynomialReference` (a piecewise polynomial position and heading),
built from what a planner or a logger writes:

* :meth:`PolynomialReference.from_segments` — segments with durations and coefficients in ascending
  powers of :math:`\tau = t - t_i` (the layout minimum-snap planners write);
* :meth:`PolynomialReference.from_waypoints` — the minimum-snap course through waypoints with given
  segment durations (:func:`minimum_snap`, the closed-form KKT system of the QP);
* :meth:`PolynomialReference.from_samples` — an interpolating spline of degree >= 5 through a sampled
  log (scipy), with the fit checked and a warning when the samples are too sparse.

Every kind implements the reference protocol of
:class:`~mpccert._reference_core.FlatOutputReference` (position derivatives up to order 4, yaw up to
order 2, thrust, attitude jet, torque, the full reference).  Because :math:`\bar T^2 =
\|g z_G - D\bar v - \bar a\|^2` is a polynomial on each segment, the thrust extrema over any interval
are exact (:meth:`PolynomialReference.thrust_extrema`: the roots of its derivative, intervals split at
the knots), which :class:`~mpccert.margin.ThrustMargin` uses instead of sampling.

Smoothness the physics needs, checked at construction: the position is C³ (the jerk is continuous, so
:math:`\bar\omega` is), the snap bounded and piecewise continuous (:math:`\bar\tau` may jump at a
knot); the yaw C¹ with a bounded, piecewise continuous yaw acceleration.

After the last segment the reference holds the final point at rest if it ends at rest (speed,
acceleration and jerk zero), or repeats from the start if it is ``periodic``; otherwise it is not
defined there and evaluation raises.  Before ``t = 0`` it holds the first point if it starts at rest
and is not defined otherwise.

Where things live: this module holds :class:`PolynomialReference` (construction, evaluation, the
exact thrust extrema).  The minimum-snap solver is :mod:`mpccert.waypoints`
(:func:`~mpccert.waypoints.minimum_snap`); the sample log reader, the spline fit and
:class:`~mpccert.samples.SampleFit` are :mod:`mpccert.samples`; the input checks of durations,
coefficient lists and knot continuity (with the caps :data:`MAX_SEGMENTS`, :data:`MAX_DEGREE` and
:data:`CONTINUITY_RTOL`) are ``mpccert._segments``; the batched polynomial arithmetic (derivatives,
Horner, real roots on a segment) is ``mpccert._polynomials``.  Every name that lived here stays
importable from here.
"""


from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from ._polynomials import _falling, _horner, _poly_derivative, _real_roots_batch  # noqa: F401 - _falling re-exported
from ._reference_core import _MAX_POSITION_ORDER, _MAX_YAW_ORDER, FlatOutputReference
from ._segments import (  # noqa: F401 - re-exported: these names lived here
    _AXES,
    _POSITION_NAMES,
    _YAW_NAMES,
    CONTINUITY_RTOL,
    MAX_DEGREE,
    MAX_SEGMENTS,
    _as_durations,
    _as_segments,
    _check_continuity,
    _preview,
)
from ._validation import as_drag, as_scalar
from .errors import InvalidParameterError
from .samples import MAX_SAMPLE_FILE_BYTES, MAX_SAMPLES, SampleFit, _spline_segments, read_samples  # noqa: F401
from .waypoints import _as_waypoints, minimum_snap

__all__ = [
    "PolynomialReference",
    "MAX_SEGMENTS",
    "MAX_DEGREE",
]
# SampleFit, read_samples, MAX_SAMPLES, MAX_SAMPLE_FILE_BYTES (home: mpccert.samples) and minimum_snap
# (home: mpccert.waypoints) are imported above and stay importable from here; the caps MAX_SEGMENTS,
# MAX_DEGREE and CONTINUITY_RTOL are defined in mpccert._segments and public here.

FloatArray = npt.NDArray[np.float64]

REST_ATOL = 1e-9
"""A segment end is *at rest* when the speed, acceleration and jerk are below this (SI units)."""


class PolynomialReference(FlatOutputReference):
    r"""A piecewise polynomial reference :math:`(\bar p(t), \bar\psi(t))`.

    Build it with :meth:`from_segments`, :meth:`from_waypoints` or :meth:`from_samples`; the
    constructor takes the segments directly and has the same parameters as :meth:`from_segments`
    plus ``kind`` (a label: ``"polynomial"``, ``"waypoints"`` or ``"samples"``).

    Parameters
    ----------
    durations : sequence of float
        Segment durations [s], each finite and > 0; segment ``i`` covers
        :math:`[t_i, t_{i+1}]` with :math:`t_0 = 0`, :math:`t_{i+1} = t_i + T_i`.
    coefficients : sequence
        Per segment, the ``x, y, z`` coefficient lists in ascending powers of
        :math:`\tau = t - t_i` [m, m/s, m/s², ...]; lists of different lengths are zero padded.
    yaw_coefficients : sequence, optional
        Per segment, one coefficient list of the heading [rad]; default: heading 0.  Mutually
        exclusive with ``yaw``.
    yaw : str, optional
        The heading as an expression in ``t`` (as for :class:`~mpccert.reference.FlatReference`).
    g : float, default 9.81
    drag : array_like, shape (3,)
        As for :class:`~mpccert.reference.FlatReference`.
    periodic : bool, default False
        The reference repeats with period :math:`\sum_i T_i` (a closed course); the position must
        be C³ and the yaw C¹ across the wrap too.
    kind : str, default "polynomial"
        Label shown in reports.
    waypoints : array_like, shape (m, 3), optional
        Points the course passes at the knots (for plots and reports only).

    Raises
    ------
    InvalidParameterError
        Zero, negative or non-finite durations; a segment without 3 coefficient lists; non-finite
        coefficients; too many segments or too high a degree (:data:`MAX_SEGMENTS`,
        :data:`MAX_DEGREE`); a position that is not C³ or a yaw that is not C¹ at a knot (the
        message names the knot, its time, the axis and the derivative order).
    """

    __slots__ = (
        "_g", "_drag", "_breaks", "_p", "_psi", "_yaw_ref", "_periodic", "_kind",
        "_hold_start", "_hold_end", "_waypoints", "_fit",
    )

    _error = InvalidParameterError

    def __init__(
        self,
        durations: Sequence[float],
        coefficients: Sequence[Sequence[Sequence[float]]],
        yaw_coefficients: Sequence[Sequence[float]] | None = None,
        *,
        yaw: str | None = None,
        g: float = 9.81,
        drag: npt.ArrayLike,
        periodic: bool = False,
        kind: str = "polynomial",
        waypoints: npt.ArrayLike | None = None,
        _fit: "SampleFit | None" = None,
    ) -> None:
        set_ = object.__setattr__
        g_value = as_scalar("g", g, positive=True, fix="g is the gravitational acceleration in m/s^2, e.g. 9.81.")
        drag_value = as_drag(drag)
        T = _as_durations(durations)
        m = T.size
        P = _as_segments("coefficients", coefficients, m, 3)
        if yaw_coefficients is not None and yaw is not None:
            raise InvalidParameterError(
                "yaw_coefficients and yaw: give the heading either as yaw_coefficients (per segment) or as a yaw expression, not both."
            )
        psi = None if yaw_coefficients is None else _as_segments("yaw_coefficients", yaw_coefficients, m, 1)[:, 0, :]
        yaw_ref = None
        if yaw is not None:
            from .reference import FlatReference

            yaw_ref = FlatReference(["0", "0", "0"], yaw, g=g_value, drag=drag_value)
        if psi is None:
            psi = np.zeros((m, 1))
        breaks = np.concatenate([[0.0], np.cumsum(T)])
        _check_continuity("position", "coefficients", P, T, 3, periodic, axes=_AXES)
        _check_continuity("yaw", "yaw_coefficients", psi[:, None, :], T, 1, periodic, axes=("",))
        # derivative tables: (order, m, axis, degree+1)
        Pd = np.stack([_poly_derivative(P, k) for k in range(_MAX_POSITION_ORDER + 1)])
        Yd = np.stack([_poly_derivative(psi, k) for k in range(_MAX_YAW_ORDER + 1)])
        Pd.setflags(write=False)
        Yd.setflags(write=False)
        breaks.setflags(write=False)
        start = [_horner(Pd[k, 0], np.zeros(3)) for k in (1, 2, 3)]
        end = [_horner(Pd[k, -1], np.full(3, T[-1])) for k in (1, 2, 3)]
        yaw_start = [float(_horner(Yd[k, 0], np.zeros(()))) for k in (1, 2)]
        yaw_end = [float(_horner(Yd[k, -1], np.full((), T[-1]))) for k in (1, 2)]
        def at_rest(v: list[FloatArray], y: list[float]) -> bool:
            # a yaw expression goes on being evaluated after the end: only the position must rest
            yaw_ok = yaw_ref is not None or all(abs(x) <= REST_ATOL for x in y)
            return yaw_ok and all(float(np.max(np.abs(x))) <= REST_ATOL for x in v)

        wp = None
        if waypoints is not None:
            wp = np.array(waypoints, dtype=np.float64)
            wp.setflags(write=False)
        set_(self, "_g", g_value)
        set_(self, "_drag", drag_value)
        set_(self, "_breaks", breaks)
        set_(self, "_p", Pd)
        set_(self, "_psi", Yd)
        set_(self, "_yaw_ref", yaw_ref)
        set_(self, "_periodic", bool(periodic))
        set_(self, "_kind", str(kind))
        set_(self, "_hold_start", (not periodic) and at_rest(start, yaw_start))
        set_(self, "_hold_end", (not periodic) and at_rest(end, yaw_end))
        set_(self, "_waypoints", wp)
        set_(self, "_fit", _fit)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_segments(
        cls,
        durations: Sequence[float],
        coefficients: Sequence[Sequence[Sequence[float]]],
        yaw_coefficients: Sequence[Sequence[float]] | None = None,
        *,
        yaw: str | None = None,
        g: float = 9.81,
        drag: npt.ArrayLike,
        periodic: bool = False,
    ) -> "PolynomialReference":
        """A piecewise polynomial as planners write it (see the class for the parameters).

        Examples
        --------
        >>> ref = PolynomialReference.from_segments(
        ...     [2.0, 1.5], [[[0, 0, 0, 0, 6.5625, -7.875, 3.28125, -0.46875], [0], [-5]], [[3], [0], [-5]]],
        ...     drag=(0.26, 0.28, 0.42))
        >>> ref.position([1.0, 2.0, 10.0]).round(6).tolist()
        [[1.5, 0.0, -5.0], [3.0, 0.0, -5.0], [3.0, 0.0, -5.0]]
        """
        return cls(durations, coefficients, yaw_coefficients, yaw=yaw, g=g, drag=drag, periodic=periodic)

    @classmethod
    def from_waypoints(
        cls,
        waypoints: npt.ArrayLike,
        durations: Sequence[float],
        *,
        yaw: str | None = None,
        yaw_waypoints: Sequence[float] | None = None,
        closed: bool = False,
        g: float = 9.81,
        drag: npt.ArrayLike,
    ) -> "PolynomialReference":
        r"""The minimum-snap course through ``waypoints`` (see :func:`minimum_snap`).

        Parameters
        ----------
        waypoints : array_like, shape (n, 3)
            Points [m], NED.  With ``closed`` the course returns to the first one: do not repeat it.
        durations : sequence of float
            Segment durations [s]: ``n - 1`` of them, or ``n`` when ``closed``.
        yaw : str, optional
            The heading as an expression in ``t``; default: heading 0 (unless ``yaw_waypoints``).
        yaw_waypoints : sequence of float, optional
            Headings [rad] at the waypoints, joined by a minimum-snap heading (same durations).
        closed : bool, default False
            A closed course, flown periodically (lap after lap); otherwise the course starts and ends
            at rest and holds its last point afterwards.
        g, drag
            As for :class:`~mpccert.reference.FlatReference`.
        """
        W = _as_waypoints(waypoints, closed)
        coeffs = minimum_snap(W, durations, closed=closed)
        yaw_coeffs = None
        if yaw_waypoints is not None:
            if yaw is not None:
                raise InvalidParameterError(
                    "yaw_waypoints and yaw: give the heading either as yaw_waypoints or as a yaw expression, not both."
                )
            yw = np.array(yaw_waypoints, dtype=np.float64)
            if yw.shape != (W.shape[0],) or not np.all(np.isfinite(yw)):
                raise InvalidParameterError(
                    f"yaw_waypoints must be {W.shape[0]} finite headings in rad, one per waypoint; got "
                    f"{_preview(yaw_waypoints)}."
                )
            yaw_coeffs = minimum_snap(yw[:, None], durations, closed=closed)[:, 0, :]
        return cls(
            durations, coeffs, yaw_coeffs, yaw=yaw if yaw_coeffs is None else None, g=g, drag=drag,
            periodic=closed, kind="waypoints", waypoints=W,
        )

    @classmethod
    def from_samples(
        cls,
        t: npt.ArrayLike,
        position: npt.ArrayLike,
        yaw: npt.ArrayLike | None = None,
        *,
        degree: int = 5,
        g: float = 9.81,
        drag: npt.ArrayLike,
        sparse_tol: float = 0.01,
    ) -> "PolynomialReference":
        r"""An interpolating spline of degree ``degree`` through a sampled log.

        The times are shifted so that the first sample is at ``t = 0``; a yaw column is unwrapped
        (jumps of :math:`2\pi` removed).  The spline (``scipy.interpolate.make_interp_spline``,
        not-a-knot ends) is :math:`C^{degree-1}`, so ``degree >= 5`` gives the C⁴ position the snap
        needs.  The reference is defined on the logged time span only (a log does not end at rest).

        The fit is checked by :class:`SampleFit`: the largest residual at the samples (round-off for
        an interpolating spline) and a resolution check, the spline through every other sample
        compared with the full one in position and acceleration; ``fit.sparse`` records that the samples
        are too sparse for the requested smoothness when the acceleration differs by more than
        ``sparse_tol * g`` (the thrust, the margin and the attitude depend on the acceleration).  mpccert
        issues no warnings: ``mpccert certify`` and the report show it on the reference line
        (:func:`mpccert.scenario.reference_note`).

        Parameters
        ----------
        t : (n,) array_like
            Strictly increasing, finite sample times [s].
        position : (n, 3) array_like
            Positions [m], NED.
        yaw : (n,) array_like, optional
            Headings [rad]; default 0.
        degree : int, default 5
            Spline degree, 5 to 9.
        g, drag
            As for :class:`~mpccert.reference.FlatReference`.
        sparse_tol : float, default 0.01
            See above.

        Raises
        ------
        InvalidParameterError
            Times not strictly increasing (names the first bad row), non-finite values, too few samples
            for the degree (at least ``2 * degree + 2``, so that the resolution check has as many),
            a degree outside 5..9, too many samples (:data:`MAX_SAMPLES`).
        """
        durations, coeffs, ycoeffs, g_value, fit = _spline_segments(t, position, yaw, degree, g, sparse_tol)
        return cls(
            durations, coeffs, ycoeffs, g=g_value, drag=drag, kind="samples", _fit=fit,
        )

    # ------------------------------------------------------------------ immutability
    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"PolynomialReference is immutable; cannot set {name!r}.")

    def __delattr__(self, name: str) -> None:
        raise AttributeError(f"PolynomialReference is immutable; cannot delete {name!r}.")

    def __repr__(self) -> str:
        return (
            f"<PolynomialReference kind={self._kind!r}: {self.segments} segments of degree {self.degree}, "
            f"t in [0, {self.end_time:g}] s, {self.after_end}>"
        )

    # ------------------------------------------------------------------ description
    @property
    def kind(self) -> str:
        """str: ``"polynomial"``, ``"waypoints"`` or ``"samples"``."""
        return self._kind

    @property
    def knots(self) -> FloatArray:
        """numpy.ndarray, shape (m+1,): the segment boundaries :math:`t_0 = 0, \\dots, t_m` [s], read-only."""
        return self._breaks

    @property
    def segments(self) -> int:
        """int: the number of segments."""
        return int(self._breaks.size - 1)

    @property
    def degree(self) -> int:
        """int: the polynomial degree of the position (the longest coefficient list, minus 1)."""
        return int(self._p.shape[-1] - 1)

    @property
    def end_time(self) -> float:
        """float: the end :math:`t_m` of the last segment [s]."""
        return float(self._breaks[-1])

    @property
    def periodic(self) -> bool:
        """bool: whether the reference repeats with period :attr:`end_time`."""
        return self._periodic

    @property
    def holds_at_end(self) -> bool:
        """bool: whether the reference ends at rest and holds its last point after :attr:`end_time`."""
        return self._hold_end

    @property
    def after_end(self) -> str:
        """str: what the reference does after :attr:`end_time`, in words."""
        if self._periodic:
            return "repeats (closed course)"
        if self._hold_end:
            return "holds the final point at rest"
        return "not defined (does not end at rest)"

    @property
    def waypoints(self) -> FloatArray | None:
        """numpy.ndarray or None: the waypoints of a ``"waypoints"`` course, shape (n, 3)."""
        return self._waypoints

    @property
    def fit(self) -> "SampleFit | None":
        """SampleFit or None: how well a ``"samples"`` spline fits its log."""
        return self._fit

    def coefficients(self, order: int = 0) -> FloatArray:
        """The ascending coefficients of the ``order``-th position derivative, shape (m, 3, degree+1).

        Parameters
        ----------
        order : int, default 0
            ``0 <= order <= 4``.
        """
        return self._p[self._check_order(order, _MAX_POSITION_ORDER, "order")]

    def covered_until(self) -> float:
        """float: the last time at which the reference is defined (``inf`` if held or periodic) [s]."""
        return math.inf if (self._periodic or self._hold_end) else self.end_time

    # ------------------------------------------------------------------ evaluation
    def _locate(self, times: FloatArray, quantity: str) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(segment index, tau, hold mask)`` for each time; raises outside the defined span."""
        b = self._breaks
        end = float(b[-1])
        t = times
        if self._periodic:
            t = np.mod(times, end)
        else:
            tol = 1e-12 * max(1.0, end)
            late = times > end + tol
            early = times < -tol
            if np.any(late) and not self._hold_end:
                i = int(np.argmax(late))
                raise InvalidParameterError(
                    f"the {quantity} is not defined at t = {float(times[i])!r}: the {self._kind} reference ends "
                    f"at t = {end:g} s and does not end at rest (so it cannot hold its last point). Shorten "
                    f"the run (duration + horizon * h <= {end:g}) or end the trajectory at rest."
                )
            if np.any(early) and not self._hold_start:
                i = int(np.argmax(early))
                raise InvalidParameterError(
                    f"the {quantity} is not defined at t = {float(times[i])!r} < 0: the {self._kind} reference "
                    f"starts at t = 0 and not at rest."
                )
            hold = (times > end) | (times < 0)
            t = np.clip(times, 0.0, end)
        idx = np.clip(np.searchsorted(b, t, side="right") - 1, 0, b.size - 2)
        tau = t - b[idx]
        if self._periodic:
            hold = np.zeros(times.shape, dtype=bool)
        return idx, tau, hold

    def _derivative(self, order: int, times: FloatArray) -> FloatArray:
        idx, tau, hold = self._locate(times, _POSITION_NAMES[order])
        out = _horner(self._p[order][idx], tau[:, None])
        if order > 0 and np.any(hold):
            out[hold] = 0.0
        return out

    def _yaw_derivative(self, order: int, times: FloatArray) -> FloatArray:
        if self._yaw_ref is not None:
            self._locate(times, _YAW_NAMES[order])
            return self._yaw_ref._yaw_derivative(order, times)
        idx, tau, hold = self._locate(times, _YAW_NAMES[order])
        out = _horner(self._psi[order][idx], tau)
        if order > 0 and np.any(hold):
            out[hold] = 0.0
        return out

    # ------------------------------------------------------------------ exact thrust extrema
    def thrust_squared_coefficients(self) -> FloatArray:
        r"""Per segment, the ascending coefficients of :math:`\bar T^2(\tau) = \|g z_G - D\bar v - \bar a\|^2`.

        Returns
        -------
        numpy.ndarray, shape (m, 2 * degree - 1)
        """
        f = -self._drag[None, :, None] * self._p[1] - self._p[2]     # (m, 3, d+1)
        f[:, 2, 0] += self._g
        d = f.shape[-1]
        out = np.zeros((f.shape[0], max(1, 2 * d - 1)))
        for i in range(3):
            for j in range(d):
                out[:, j:j + d] += f[:, i, j:j + 1] * f[:, i, :]
        return out

    def _critical_times(self, t_end: float) -> FloatArray:
        """Knots and the real roots of :math:`d\\bar T^2/dt` in ``[0, t_end]`` (all laps if periodic)."""
        c = self.thrust_squared_coefficients()
        dc = _poly_derivative(c, 1)
        T = np.diff(self._breaks)
        seg, roots = _real_roots_batch(dc, T)
        pts = [self._breaks, self._breaks[seg] + roots]
        lap = np.unique(np.concatenate(pts))
        if not self._periodic:
            return lap[lap <= t_end]
        laps = int(math.floor(t_end / self.end_time)) + 1
        allp = (lap[None, :] + self.end_time * np.arange(laps)[:, None]).ravel()
        return np.unique(allp[allp <= t_end])

    def thrust_extrema(self, a: npt.ArrayLike, b: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        r"""Exact smallest and largest :math:`\bar T` on each interval :math:`[a_j, b_j]`, with their times.

        :math:`\bar T \ge 0` and :math:`\bar T^2` is a polynomial on each segment, so its extrema over
        an interval lie at the interval's ends, at the knots inside it, or at real roots of
        :math:`d\bar T^2/dt` inside a segment (companion-matrix roots, polished by Newton steps; a
        root with a small imaginary part is kept as a candidate: an extra candidate can only make the
        result closer).  Nothing is sampled, and no interval is evaluated across a knot.

        Parameters
        ----------
        a, b : (n,) array_like
            Interval ends, ``0 <= a_j <= b_j`` (within the defined span).

        Returns
        -------
        lo_T, lo_t, hi_T, hi_t : (n,) ndarray
            :math:`\min \bar T`, where, :math:`\max \bar T`, where.
        """
        a = np.atleast_1d(np.asarray(a, dtype=np.float64))
        b = np.atleast_1d(np.asarray(b, dtype=np.float64))
        if a.shape != b.shape or a.ndim != 1 or np.any(b < a) or np.any(a < 0):
            raise InvalidParameterError("thrust_extrema needs intervals 0 <= a_j <= b_j of equal-length 1-D arrays.")
        crit = self._critical_times(float(np.max(b)) if b.size else 0.0)
        # interior candidates, each in every interval that contains it (an interval end in two)
        order = np.argsort(a, kind="stable")
        a_s, b_s = a[order], b[order]
        j0 = np.searchsorted(a_s, crit, side="right") - 1
        ok = (j0 >= 0)
        j0c = np.clip(j0, 0, None)
        inside = ok & (crit <= b_s[j0c])
        pts = np.concatenate([a_s, b_s, crit[inside]])
        ids = np.concatenate([np.arange(a.size), np.arange(a.size), j0c[inside]])
        vals = self.thrust(pts)
        lo_T, lo_t = _first_per_id(vals, pts, ids, a.size)
        hi_T, hi_t = _first_per_id(-vals, pts, ids, a.size)
        inv = np.empty_like(order)
        inv[order] = np.arange(a.size)
        return lo_T[inv], lo_t[inv], -hi_T[inv], hi_t[inv]



def _first_per_id(vals: FloatArray, pts: FloatArray, ids: npt.NDArray[np.intp], n: int) -> tuple[FloatArray, FloatArray]:
    """The smallest value per id and its point (ties: the earliest point)."""
    order = np.lexsort((pts, vals, ids))
    ids_s = ids[order]
    first = np.ones(order.size, dtype=bool)
    first[1:] = ids_s[1:] != ids_s[:-1]
    sel = order[first]
    out_v, out_t = np.empty(n), np.empty(n)
    out_v[ids[sel]] = vals[sel]
    out_t[ids[sel]] = pts[sel]
    return out_v, out_t
