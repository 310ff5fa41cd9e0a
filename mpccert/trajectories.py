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
"""

from __future__ import annotations

import csv
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ._reference_core import _MAX_POSITION_ORDER, _MAX_YAW_ORDER, FlatOutputReference
from ._validation import as_drag, as_scalar
from .errors import InvalidParameterError

__all__ = [
    "PolynomialReference",
    "SampleFit",
    "minimum_snap",
    "read_samples",
    "MAX_SEGMENTS",
    "MAX_DEGREE",
    "MAX_SAMPLES",
    "MAX_SAMPLE_FILE_BYTES",
]

FloatArray = npt.NDArray[np.float64]

MAX_SEGMENTS = 200_000
"""Cap on the number of polynomial segments (a spline through a log has one per sample)."""
MAX_DEGREE = 20
"""Cap on the polynomial degree of a segment (planners write 7 to 10)."""
MAX_SAMPLES = 200_000
"""Cap on the rows of a sample file (an hour logged at 50 Hz: 180 000)."""
MAX_SAMPLE_FILE_BYTES = 20_000_000
"""Cap on the size of a sample file [bytes]."""
CONTINUITY_RTOL = 1e-6
"""Relative tolerance of the continuity checks at the knots: the two sides of derivative ``k`` at a
knot may differ by ``CONTINUITY_RTOL * max(1, |left|, |right|)`` (coefficients printed with 7
significant digits pass)."""
REST_ATOL = 1e-9
"""A segment end is *at rest* when the speed, acceleration and jerk are below this (SI units)."""

_POSITION_NAMES = ("position", "velocity", "acceleration", "jerk", "snap")
_YAW_NAMES = ("yaw", "yaw rate", "yaw acceleration")
_AXES = ("x", "y", "z")


def _poly_derivative(c: FloatArray, order: int) -> FloatArray:
    """Coefficients (ascending, last axis) of the ``order``-th derivative, same length (zero padded)."""
    out = np.array(c, dtype=np.float64, copy=True)
    d = out.shape[-1]
    for _ in range(order):
        out[..., :-1] = out[..., 1:] * np.arange(1, d)
        out[..., -1] = 0.0
    return out


def _horner(c: FloatArray, tau: FloatArray) -> FloatArray:
    """Evaluate ascending coefficients ``c[..., j]`` at ``tau`` (broadcast over the leading axes)."""
    out = np.zeros(np.broadcast_shapes(c.shape[:-1], tau.shape))
    for j in range(c.shape[-1] - 1, -1, -1):
        out = out * tau + c[..., j]
    return out


def _falling(j: int, k: int) -> int:
    return math.perm(j, k) if j >= k else 0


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
        from scipy.interpolate import make_interp_spline

        if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or not 5 <= int(degree) <= 9:
            raise InvalidParameterError(
                f"degree must be an integer from 5 to 9 (the snap needs a C4 spline, degree >= 5); got {degree!r}."
            )
        k = int(degree)
        ts = np.array(t, dtype=np.float64)
        P = np.array(position, dtype=np.float64)
        if ts.ndim != 1 or P.shape != (ts.size, 3):
            raise InvalidParameterError(
                f"the samples must be n times and an (n, 3) position array; got shapes {ts.shape} and {P.shape}."
            )
        n = ts.size
        if n > MAX_SAMPLES:
            raise InvalidParameterError(f"{n} samples is above the cap of {MAX_SAMPLES}; decimate the log.")
        if n < 2 * k + 2:
            raise InvalidParameterError(
                f"{n} samples are too few for a spline of degree {k}: give at least {2 * k + 2} "
                f"(2 * degree + 2, so that the spline through every other sample, the resolution check, "
                f"exists too)."
            )
        Y = np.zeros(n) if yaw is None else np.array(yaw, dtype=np.float64)
        if Y.shape != (n,):
            raise InvalidParameterError(f"yaw must have one value per sample ({n}); got shape {Y.shape}.")
        for name, arr in (("t", ts), ("position", P), ("yaw", Y)):
            bad = ~np.isfinite(arr)
            if np.any(bad):
                row = int(np.argwhere(bad)[0][0])
                raise InvalidParameterError(
                    f"sample {row} (row {row + 1} of the data) has a non-finite {name}: "
                    f"{arr[row].tolist()}. Remove or repair that row."
                )
        steps = np.diff(ts)
        if np.any(steps <= 0):
            row = int(np.argmax(steps <= 0)) + 1
            raise InvalidParameterError(
                f"the sample times must be strictly increasing: sample {row} (t = {ts[row]!r}) follows "
                f"t = {ts[row - 1]!r}. Sort the log and remove duplicate times."
            )
        ts0 = ts - ts[0]
        Y = np.unwrap(Y)
        data = np.column_stack([P, Y])
        spline = make_interp_spline(ts0, data, k=k)
        # the spline's pieces, in ascending powers of tau = t - t_i: the Taylor coefficients at each
        # breakpoint (a B-spline evaluates the piece to the right of a knot there)
        breaks = np.unique(spline.t[(spline.t >= ts0[0]) & (spline.t <= ts0[-1])])
        durations = np.diff(breaks)
        left = breaks[:-1]
        asc = np.stack([spline(left, nu=j) / math.factorial(j) for j in range(k + 1)], axis=-1)  # (m, 4, k+1)
        coeffs = asc[:, :3, :]
        ycoeffs = asc[:, 3, :]
        # the fit: residual at the samples, and the resolution check (every other sample)
        resid = float(np.max(np.abs(spline(ts0)[:, :3] - P)))
        half = make_interp_spline(ts0[::2], data[::2], k=k)
        grid = ts0[(ts0 >= ts0[::2][0]) & (ts0 <= ts0[::2][-1])]
        pos_diff = float(np.max(np.linalg.norm(half(grid)[:, :3] - spline(grid)[:, :3], axis=1)))
        acc_diff = float(np.max(np.linalg.norm(half(grid, 2)[:, :3] - spline(grid, 2)[:, :3], axis=1)))
        g_value = as_scalar("g", g, positive=True)
        sparse = acc_diff > sparse_tol * g_value
        fit = SampleFit(
            samples=n, degree=k, span=float(ts0[-1]), time_offset=float(ts[0]), max_residual=resid,
            half_position_difference=pos_diff, half_acceleration_difference=acc_diff, sparse=bool(sparse),
            sparse_tol=float(sparse_tol),
        )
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


def _real_roots_batch(C: FloatArray, lengths: FloatArray) -> tuple[npt.NDArray[np.intp], FloatArray]:
    """Real (and near-real) roots of every ascending polynomial ``C[i]`` in ``[0, lengths[i]]``.

    Companion-matrix eigenvalues in the scaled variable ``s = tau / length``, batched by effective
    degree (leading coefficients below ``1e-14`` of the largest are dropped), then three Newton
    steps.  Returns ``(segment index, tau)`` of every root.
    """
    m, d = C.shape
    S = C * lengths[:, None] ** np.arange(d)[None, :]
    scale = np.max(np.abs(S), axis=1)
    big = np.abs(S) > 1e-14 * scale[:, None]
    eff = np.where(big.any(axis=1), d - 1 - np.argmax(big[:, ::-1], axis=1), 0)
    segs: list[npt.NDArray[np.intp]] = []
    vals: list[FloatArray] = []
    for deg in range(1, d):
        rows = np.flatnonzero((eff == deg) & (scale > 0))
        if rows.size == 0:
            continue
        P = S[rows, : deg + 1] / S[rows, deg:deg + 1]          # monic
        comp = np.zeros((rows.size, deg, deg))
        comp[:, 1:, :-1] = np.eye(deg - 1)
        comp[:, :, -1] = -P[:, :deg]
        r = np.linalg.eigvals(comp)                             # (rows, deg)
        ok = np.abs(r.imag) <= 1e-3 * (1.0 + np.abs(r.real))
        x = r.real
        ok &= (x >= -1e-9) & (x <= 1.0 + 1e-9)
        ii, jj = np.nonzero(ok)
        if ii.size == 0:
            continue
        xs = x[ii, jj]
        coef = P[ii]
        dcoef = coef[:, 1:] * np.arange(1, deg + 1)
        for _ in range(3):
            fv = _horner(coef, xs)
            dv = _horner(dcoef, xs)
            step = np.where(dv != 0, fv / np.where(dv == 0, 1.0, dv), 0.0)
            xs = np.where(np.abs(step) < 1e-3, xs - step, xs)
        segs.append(rows[ii])
        vals.append(np.clip(xs, 0.0, 1.0) * lengths[rows[ii]])
    if not segs:
        return np.empty(0, dtype=np.intp), np.empty(0)
    return np.concatenate(segs), np.concatenate(vals)


@dataclass(frozen=True)
class SampleFit:
    """How a spline fits a sampled log (:meth:`PolynomialReference.from_samples`).

    Attributes
    ----------
    samples : int
        Rows used.
    degree : int
        Spline degree.
    span : float
        Logged time span [s] (the reference starts at 0).
    time_offset : float
        The log time of the first sample [s], subtracted from every time.
    max_residual : float
        Largest ``|spline - sample|`` in position at the samples [m].
    half_position_difference, half_acceleration_difference : float
        Largest difference, in position [m] and acceleration [m/s²], between the spline through every
        other sample and the full one: an estimate of what the log does not resolve.
    sparse : bool
        ``half_acceleration_difference > sparse_tol * g``: the samples are too sparse for the requested
        smoothness (shown by :func:`mpccert.scenario.reference_note`).
    sparse_tol : float
        The threshold used, as a fraction of ``g``.
    """

    samples: int
    degree: int
    span: float
    time_offset: float
    max_residual: float
    half_position_difference: float
    half_acceleration_difference: float
    sparse: bool
    sparse_tol: float


# ---------------------------------------------------------------------- minimum snap
def minimum_snap(waypoints: npt.ArrayLike, durations: Sequence[float], *, closed: bool = False) -> FloatArray:
    r"""The minimum-snap piecewise polynomial through waypoints, by its closed-form KKT system.

    Minimises :math:`\sum_i \int_{t_i}^{t_{i+1}} \|p^{(4)}\|^2\,dt` over degree-7 segments subject to
    :math:`p(t_i) = w_i`, continuity of the velocity, acceleration and jerk at the interior knots,
    and, for an open course, rest (:math:`v = a = \dddot p = 0`) at both ends; for a closed one the
    continuity conditions also hold across the wrap (no rest).  Higher derivatives at the knots are
    free; optimality makes the optimum C⁶ there (its Euler–Lagrange equation :math:`p^{(8)} = 0`
    with natural conditions), which is tested, not imposed.  Each axis is an equality-constrained
    QP solved from its KKT system ``[[2Q, Aᵀ], [A, 0]]`` (scaled time :math:`s = \tau/T_i` per
    segment); it is nonsingular because a C³ piecewise cubic with these conditions vanishes.

    Parameters
    ----------
    waypoints : array_like, shape (n, k)
        Points (k axes, e.g. 3 for a position, 1 for a heading).
    durations : sequence of float
        ``n - 1`` segment durations [s] (``n`` when ``closed``).
    closed : bool, default False

    Returns
    -------
    numpy.ndarray, shape (segments, k, 8)
        Ascending coefficients in :math:`\tau = t - t_i` of each segment and axis.

    Examples
    --------
    >>> c = minimum_snap([[0.0], [1.0]], [1.0])       # rest to rest: 35 s^4 - 84 s^5 + 70 s^6 - 20 s^7
    >>> np.round(c[0, 0], 9).tolist()
    [0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0]
    """
    W = np.array(waypoints, dtype=np.float64)
    if W.ndim == 1:
        W = W[:, None]
    T = _as_durations(durations)
    n = W.shape[0]
    m = n if closed else n - 1
    if T.size != m:
        raise InvalidParameterError(
            f"durations must have {m} entries (one per segment: {n} waypoints"
            + (", closed course" if closed else "") + f"); got {T.size}."
        )
    if m < 1:
        raise InvalidParameterError("at least two waypoints are needed (one segment).")
    D = 8
    T_real = T
    # time in units of the geometric mean duration: the optimum in s = tau / T_i does not change
    # (minimum snap is invariant under a time scaling), the KKT matrix is far better conditioned
    T = T / math.exp(float(np.mean(np.log(T))))
    # cost of one segment in s: int_0^1 (d^4/ds^4)^2 ds, times T^-7
    Qs = np.zeros((D, D))
    for j in range(4, D):
        for k in range(4, D):
            Qs[j, k] = _falling(j, 4) * _falling(k, 4) / (j + k - 7)
    nv = D * m
    Q = np.zeros((nv, nv))
    for i in range(m):
        Q[D * i:D * i + D, D * i:D * i + D] = Qs / T[i] ** 7

    def row(i: int, s: float, k: int) -> FloatArray:
        """Row selecting d^k p_i / dtau^k at s (0 or 1)."""
        r = np.zeros(nv)
        for j in range(k, D):
            r[D * i + j] = _falling(j, k) * (s ** (j - k) if j > k else 1.0) / T[i] ** k
        return r

    rows: list[FloatArray] = []
    rhs: list[FloatArray] = []
    zero = np.zeros(W.shape[1])
    for i in range(m):
        rows.append(row(i, 0.0, 0))
        rhs.append(W[i])
        rows.append(row(i, 1.0, 0))
        rhs.append(W[(i + 1) % n])
    knots = range(1, m) if not closed else range(m)
    for i in knots:
        prev = (i - 1) % m
        for k in (1, 2, 3):
            rows.append(row(prev, 1.0, k) - row(i, 0.0, k))
            rhs.append(zero)
    if not closed:
        for k in (1, 2, 3):
            rows.append(row(0, 0.0, k))
            rhs.append(zero)
            rows.append(row(m - 1, 1.0, k))
            rhs.append(zero)
    A = np.array(rows)
    B = np.array(rhs)
    nc = A.shape[0]
    K = np.zeros((nv + nc, nv + nc))
    K[:nv, :nv] = 2.0 * Q
    K[:nv, nv:] = A.T
    K[nv:, :nv] = A
    R = np.zeros((nv + nc, W.shape[1]))
    R[nv:] = B
    import scipy.linalg

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)   # judged by the residual below
        # symmetric Ruiz equilibration: segment costs scale as T^-7, so durations that differ by
        # a factor 10 give entries 10^7 apart
        d = np.ones(K.shape[0])
        for _ in range(8):
            Ks = K * d[:, None] * d[None, :]
            norms = np.sqrt(np.max(np.abs(Ks), axis=1))
            d = d / np.where(norms > 0, norms, 1.0)
        try:
            sol = d[:, None] * scipy.linalg.solve(K * d[:, None] * d[None, :], R * d[:, None])
        except (scipy.linalg.LinAlgError, ValueError) as exc:  # pragma: no cover - nonsingular by construction
            raise InvalidParameterError(f"the minimum-snap KKT system is singular: {exc}") from exc
    # judged in the equilibrated system (stationarity) and on the constraints themselves (waypoints
    # passed, C3 continuity, rest)
    Ks, Rs = K * d[:, None] * d[None, :], R * d[:, None]
    y = sol / d[:, None]
    resid = max(
        float(np.max(np.abs(Ks @ y - Rs))) / max(1.0, float(np.max(np.abs(Rs)))),
        float(np.max(np.abs(A @ sol[:nv] - B))) / max(1.0, float(np.max(np.abs(B)))),
    )
    if not resid < 1e-8:
        raise InvalidParameterError(
            f"durations: the minimum-snap system cannot be solved accurately (relative residual {resid:.2g}); "
            f"the segment durations are too disparate ({float(np.min(T_real)):g} to {float(np.max(T_real)):g} s). "
            f"Split long segments or merge short ones."
        )
    c = sol[:nv].reshape(m, D, W.shape[1])            # scaled coefficients (in s)
    scale = T_real[:, None] ** -np.arange(D)[None, :]  # c_tau_j = c_s_j / T^j
    return np.transpose(c * scale[:, :, None], (0, 2, 1))


# ---------------------------------------------------------------------- input checks
def _preview(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _as_durations(durations: Any) -> FloatArray:
    try:
        T = np.array(durations, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"durations must be a list of numbers [s]; got {_preview(durations)}.") from None
    if T.ndim != 1 or T.size == 0:
        raise InvalidParameterError(f"durations must be a non-empty list of numbers [s]; got {_preview(durations)}.")
    if T.size > MAX_SEGMENTS:
        raise InvalidParameterError(f"{T.size} segments is above the cap of {MAX_SEGMENTS}.")
    bad = ~(np.isfinite(T) & (T > 0))
    if np.any(bad):
        i = int(np.argmax(bad))
        raise InvalidParameterError(
            f"durations[{i}] = {float(T[i])!r}: every segment duration must be finite and > 0 [s]. "
            f"Give segment {i} a positive duration (or remove it)."
        )
    return T


def _as_segments(name: str, value: Any, m: int, axes: int) -> FloatArray:
    """``(m, axes, d+1)`` zero-padded coefficients from nested lists, with messages naming the entry."""
    if isinstance(value, np.ndarray) and value.dtype.kind == "f" and value.ndim == (3 if axes == 3 else 2):
        arr = value if axes == 3 else value[:, None, :]
        if arr.shape[0] == m and arr.shape[1] == axes and 1 <= arr.shape[2] <= MAX_DEGREE + 1:
            if not np.all(np.isfinite(arr)):
                i = int(np.argwhere(~np.isfinite(arr))[0][0])
                raise InvalidParameterError(f"{name}[{i}] must be finite; got {_preview(arr[i].tolist())}.")
            return np.array(arr, dtype=np.float64)
    if not isinstance(value, (list, tuple, np.ndarray)) or len(value) != m:
        got = len(value) if isinstance(value, (list, tuple, np.ndarray)) else type(value).__name__
        raise InvalidParameterError(
            f"{name} must have one entry per segment ({m}, as many as durations); got {got}."
        )
    segs: list[list[FloatArray]] = []
    for i, seg in enumerate(value):
        lists = [seg] if axes == 1 else seg
        if axes == 1 and isinstance(seg, (list, tuple, np.ndarray)) and len(seg) and isinstance(seg[0], (list, tuple, np.ndarray)):
            raise InvalidParameterError(f"{name}[{i}] must be one coefficient list (ascending powers); got {_preview(seg)}.")
        if not isinstance(lists, (list, tuple, np.ndarray)) or len(lists) != axes:
            raise InvalidParameterError(
                f"{name}[{i}] must be {axes} coefficient list{'s (x, y, z)' if axes == 3 else ''} in ascending "
                f"powers of tau = t - t_start; got {_preview(seg)}."
            )
        row: list[FloatArray] = []
        for a, coeffs in enumerate(lists):
            where = f"{name}[{i}]" + (f"[{a}] ({_AXES[a]})" if axes == 3 else "")
            try:
                arr = np.array(coeffs, dtype=np.float64)
            except (TypeError, ValueError):
                raise InvalidParameterError(f"{where} must be a list of numbers; got {_preview(coeffs)}.") from None
            if arr.ndim != 1 or arr.size == 0:
                raise InvalidParameterError(
                    f"{where} must be a non-empty list of numbers (ascending powers); got {_preview(coeffs)}."
                )
            if arr.size - 1 > MAX_DEGREE:
                raise InvalidParameterError(f"{where} has degree {arr.size - 1}, above the cap of {MAX_DEGREE}.")
            if not np.all(np.isfinite(arr)):
                raise InvalidParameterError(f"{where} must be finite; got {_preview(coeffs)}.")
            row.append(arr)
        segs.append(row)
    d = max(arr.size for row in segs for arr in row)
    out = np.zeros((m, axes, d))
    for i, row in enumerate(segs):
        for a, arr in enumerate(row):
            out[i, a, : arr.size] = arr
    return out


def _check_continuity(
    quantity: str, key: str, C: FloatArray, T: FloatArray, orders: int, periodic: bool, *, axes: Sequence[str]
) -> None:
    """Raise unless derivatives ``0 .. orders`` are continuous at every interior knot (and the wrap)."""
    m = C.shape[0]
    pairs = [(i, i + 1) for i in range(m - 1)] + ([(m - 1, 0)] if periodic else [])
    breaks = np.concatenate([[0.0], np.cumsum(T)])
    names = _POSITION_NAMES if quantity == "position" else _YAW_NAMES + ("yaw jerk",)
    if not pairs:
        return
    left_i = np.array([p[0] for p in pairs])
    right_i = np.array([p[1] for p in pairs])
    for k in range(orders + 1):
        Dk = _poly_derivative(C, k)
        lv = _horner(Dk[left_i], T[left_i][:, None])          # (pairs, axes)
        rv = Dk[right_i][:, :, 0]
        tol = CONTINUITY_RTOL * np.maximum(1.0, np.maximum(np.abs(lv), np.abs(rv)))
        bad = np.abs(lv - rv) > tol
        if np.any(bad):
            p, a = (int(x) for x in np.argwhere(bad)[0])
            left, right = pairs[p]
            axis = f" {axes[a]}" if axes[a] else ""
            knot = right if right else m
            need = "C3 (position, velocity, acceleration and jerk continuous)" if quantity == "position" \
                else "C1 (yaw and yaw rate continuous)"
            raise InvalidParameterError(
                f"{key}: the {quantity} is not {need} at knot {knot} (t = {breaks[knot]:g} s, between "
                f"segment {left} and segment {right}): the{axis} {names[k]} is {lv[p, a]:.9g} at the end of "
                f"segment {left} and {rv[p, a]:.9g} at the start of segment {right}. Make the "
                f"{names[k]} (derivative order {k}) of the{axis} axis match there."
            )


def _as_waypoints(waypoints: Any, closed: bool) -> FloatArray:
    if not isinstance(waypoints, (list, tuple, np.ndarray)) or len(waypoints) < 2:
        raise InvalidParameterError(
            f"waypoints must be a list of at least two 3-vectors [x, y, z] in m (NED); got {_preview(waypoints)}."
        )
    for i, w in enumerate(waypoints):
        ok = isinstance(w, (list, tuple, np.ndarray)) and len(w) == 3
        if ok:
            try:
                arr = np.array(w, dtype=np.float64)
                ok = arr.shape == (3,) and bool(np.all(np.isfinite(arr)))
            except (TypeError, ValueError):
                ok = False
        if not ok:
            raise InvalidParameterError(
                f"waypoints[{i}] must be a 3-vector [x, y, z] of finite numbers in m (NED); got {_preview(w)}."
            )
    W = np.array(waypoints, dtype=np.float64)
    if closed and np.array_equal(W[0], W[-1]):
        raise InvalidParameterError(
            "waypoints: with closed = true the course returns to the first waypoint by itself; do not repeat "
            f"it at the end (waypoints[{len(W) - 1}] = waypoints[0] = {W[0].tolist()}). Remove the last one."
        )
    return W


def read_samples(path: str | Path) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """Read a sample log: a CSV file with columns ``t,x,y,z[,yaw]`` (a header line is optional).

    Parameters
    ----------
    path : str or Path
        A regular file of at most :data:`MAX_SAMPLE_FILE_BYTES` bytes and :data:`MAX_SAMPLES` rows.
        Blank lines and lines starting with ``#`` are skipped.

    Returns
    -------
    t : (n,) ndarray
    position : (n, 3) ndarray
    yaw : (n,) ndarray or None

    Raises
    ------
    InvalidParameterError
        The file does not exist, is not a regular file, is too large, or a row has the wrong number
        of columns, a non-number or a NaN (the message names the line).
    """
    p = Path(path)
    if not p.exists():
        raise InvalidParameterError(f"the sample file {str(p)!r} does not exist. Check the path (relative to the scenario file).")
    if not p.is_file():
        raise InvalidParameterError(f"the sample file {str(p)!r} is not a regular file.")
    size = p.stat().st_size
    if size > MAX_SAMPLE_FILE_BYTES:
        raise InvalidParameterError(
            f"the sample file {str(p)!r} has {size} bytes, above the cap of {MAX_SAMPLE_FILE_BYTES}; decimate the log."
        )
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidParameterError(f"cannot read the sample file {str(p)!r}: {exc}.") from exc
    rows: list[list[float]] = []
    ncols = None
    header_seen = False
    for lineno, parts in enumerate(csv.reader(text.splitlines()), start=1):
        if not parts or not "".join(parts).strip() or parts[0].lstrip().startswith("#"):
            continue
        cells = [c.strip() for c in parts]
        if not rows and not header_seen and cells[0].lower() == "t":
            expected = (["t", "x", "y", "z"], ["t", "x", "y", "z", "yaw"])
            if [c.lower() for c in cells] not in expected:
                raise InvalidParameterError(
                    f"{p.name}, line {lineno}: the header must be t,x,y,z or t,x,y,z,yaw; got {','.join(cells)}."
                )
            header_seen = True
            continue
        if len(cells) not in (4, 5) or (ncols is not None and len(cells) != ncols):
            raise InvalidParameterError(
                f"{p.name}, line {lineno}: expected {ncols or '4 or 5'} columns (t,x,y,z[,yaw]); got {len(cells)}."
            )
        ncols = len(cells)
        try:
            vals = [float(c) for c in cells]
        except ValueError:
            raise InvalidParameterError(f"{p.name}, line {lineno}: not a number in {','.join(cells)}.") from None
        if not all(math.isfinite(v) for v in vals):
            raise InvalidParameterError(
                f"{p.name}, line {lineno}: NaN or infinite value in {','.join(cells)}. Remove or repair the row."
            )
        rows.append(vals)
        if len(rows) > MAX_SAMPLES:
            raise InvalidParameterError(f"{p.name}: more than {MAX_SAMPLES} rows (the cap); decimate the log.")
    if not rows:
        raise InvalidParameterError(f"the sample file {str(p)!r} has no data rows.")
    arr = np.array(rows)
    return arr[:, 0], arr[:, 1:4], (arr[:, 4] if arr.shape[1] == 5 else None)
