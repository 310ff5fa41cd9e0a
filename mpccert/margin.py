r"""The thrust margin :math:`\rho(t)` and its sampled minima :math:`\rho_{i|k}`.

.. math::

    \rho(t) = \min\big(\bar T(t) - \delta,\ T_{\max} - \bar T(t)\big)
    \qquad\text{(eq. R(t))}

is the radius of the ball :math:`\|a_d\| \le \rho(t)` that keeps the thrust
:math:`T = \|a_d + \bar T\bar z_B\|` in :math:`[\delta, T_{\max}]`, and

.. math::

    \rho_{i|k} = \min_{t\in[t_{k+i},\,t_{k+i+1}]} \rho(t)
    \qquad\text{(eq. R(k))}

is its minimum over a *closed* sampling interval.  The paper writes
:math:`\rho(k) = \rho_{0|k}`; since :math:`\rho_{i|k} = \rho(k+i)`, one
sequence :math:`\rho(j)`, :math:`j = 0, \dots, K+N-1`, serves every MPC
step :math:`k < K` and every prediction step :math:`i \le N`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from ._validation import as_positive_int, as_scalar
from .errors import InfeasibleReferenceError, InvalidParameterError
from .model import hgamma_bound

__all__ = ["ThrustMargin", "RhoEnclosure", "HGammaCondition", "HGammaGrid", "SupportsThrust", "hgamma_condition", "hgamma_grid"]

FloatArray = npt.NDArray[np.float64]


class SupportsThrust(Protocol):
    """Anything with a vectorised reference thrust ``thrust(t) -> (n,)``."""

    def thrust(self, t: Any) -> FloatArray:
        """Reference thrust :math:`\bar T(t)` [m/s²] at the times ``t``, shape ``(n,)``."""
        ...


@dataclass(frozen=True, eq=False)
class HGammaCondition:
    r"""The h/γ condition of Theorem 2, eq. (h/gam cons), checked for every k.

    .. math::

        \rho(k+1) > e^{-h/\gamma}\,(1 + h/\gamma)\,\rho(k) = (\alpha+\beta)\rho(k).

    Attributes
    ----------
    holds : bool
        The strict inequality holds for every ``k`` in ``0 .. len(ratios)-1``.
    ratios : (n-1,) ndarray
        :math:`\rho(k+1)/\rho(k)`.
    bound : float
        :math:`e^{-h/\gamma}(1 + h/\gamma)`.
    worst_k : int
        :math:`\arg\min_k \rho(k+1)/\rho(k)`.
    min_ratio : float
        The ratio at ``worst_k``.
    margin : float
        ``min_ratio - bound``; positive when the condition holds.
    violations : (p,) int ndarray
        Every ``k`` at which the condition fails.
    """

    holds: bool
    ratios: FloatArray
    bound: float
    worst_k: int
    min_ratio: float
    margin: float
    violations: npt.NDArray[np.intp]


def hgamma_condition(rho_k: Any, h_over_gamma: float) -> HGammaCondition:
    """Check eq. (h/gam cons) on a sequence :math:`\\rho(k)`; see :class:`HGammaCondition`."""
    rho_k = np.asarray(rho_k, dtype=np.float64)
    r = as_scalar("h_over_gamma", h_over_gamma, positive=True)
    if rho_k.ndim != 1 or rho_k.size < 2:
        raise InvalidParameterError(
            f"rho_k must be a sequence of at least two values; got shape {rho_k.shape}."
        )
    bound = hgamma_bound(r)
    ratios = rho_k[1:] / rho_k[:-1]
    worst = int(np.argmin(ratios))
    violations = np.flatnonzero(~(ratios > bound))
    ratios.setflags(write=False)
    violations.setflags(write=False)
    return HGammaCondition(
        holds=violations.size == 0,
        ratios=ratios,
        bound=bound,
        worst_k=worst,
        min_ratio=float(ratios[worst]),
        margin=float(ratios[worst] - bound),
        violations=violations,
    )


@dataclass(frozen=True, eq=False)
class RhoEnclosure:
    r"""Proved bounds on every interval minimum :math:`\rho(j) = \min_{[t_j, t_{j+1}]}\rho` (eq. R(k)).

    Computed by :meth:`ThrustMargin.enclosure` in ball arithmetic (python-flint ``arb``, outward
    rounding) from the reference's symbolic thrust, over the exact closed intervals
    :math:`[jh, (j+1)h]`.  Unlike :attr:`ThrustMargin.rho_k` (a float estimate that a dip narrower
    than the sample spacing can escape), ``lower`` cannot miss a dip.

    Attributes
    ----------
    lower : (K+N,) ndarray
        Read-only; proved ``lower[j] <= min over [t_j, t_{j+1}] of rho`` (a float rounded down;
        ``-inf`` where nothing better could be proved).
    upper : (K+N,) ndarray
        Read-only; proved ``min over [t_j, t_{j+1}] of rho <= upper[j]`` (a float rounded up: the
        upper end of the ball :math:`\rho(p)` at the best point ``p`` found in the interval).
    rtol : float
        The requested tolerance: ``upper - lower <= rtol * max(1, |upper|)`` where ``converged``.
    converged : (K+N,) bool ndarray
        Read-only; where the tolerance was met.  Where it was not (the evaluation budget was
        spent), ``lower`` is still a valid, looser bound.
    evaluations : int
        Ball evaluations of the thrust (or of the thrust and its rate) used.
    seconds : float
        Wall time of the computation [s].

    Notes
    -----
    A negative ``upper[j]`` proves that :math:`\rho` dips below 0 in interval ``j``: the
    reference is infeasible there although the sampled estimate may not show it.  The
    enclosure reports it and does not raise.
    """

    lower: FloatArray
    upper: FloatArray
    rtol: float
    converged: npt.NDArray[np.bool_]
    evaluations: int
    seconds: float

    @property
    def min_lower(self) -> float:
        r"""``min(lower)``: a proved lower bound of :math:`\min_t\rho(t)` over the whole run plus horizon."""
        return float(np.min(self.lower))

    @property
    def all_converged(self) -> bool:
        """Whether every interval met the tolerance."""
        return bool(np.all(self.converged))


class ThrustMargin:
    r"""The thrust margin :math:`\rho(t)` of a reference and its interval minima :math:`\rho(k)`.

    Parameters
    ----------
    reference : SupportsThrust
        The feasible reference; only its thrust :math:`\bar T(t)` is used
        (e.g. :class:`~mpccert.reference.FlatReference`).
    T_max : float
        Maximal mass-normalised thrust [m/s²].
    delta : float
        Lower thrust margin :math:`\delta \ge 0` [m/s²] of eq. (R(t)): the
        thrust is kept in :math:`[\delta, T_{\max}]`.  The paper does not
        state its value.
    h : float
        Sampling period [s].
    duration : float
        Length of the run [s]; the run has ``K = round(duration/h)`` MPC steps.
    horizon : int
        Prediction horizon ``N``; :math:`\rho(j)` is computed for
        ``j = 0 .. K+N-1``, every interval the MPC will look at.
    samples_per_interval : int, optional
        Dense samples of :math:`\rho` per interval (endpoints included)
        before the minimum is refined; default 32.
    xtol : float, optional
        Time tolerance of the golden-section refinement, as a fraction of
        ``h``; default 1e-10.

    Raises
    ------
    InfeasibleReferenceError
        If :math:`\rho(t) \le 0` somewhere on ``[0, (K+N)h]``: the message
        names the first such time, the value, and which thrust bound is lost.

    Notes
    -----
    Each :math:`\rho(j)` is the minimum over the closed interval.  Since
    :math:`\min_I \rho = \min(\min_I \bar T - \delta,\ T_{\max} - \max_I \bar T)`,
    the smallest and the largest :math:`\bar T` of every interval are found
    (so the kink of the ``min`` needs no special case), from dense samples
    (``samples_per_interval`` per interval, endpoints included) refined, all
    intervals at once, by a vectorised golden-section search to ``xtol * h``
    on every sub-interval between samples that brackets an interior
    extremum.  For a :class:`~mpccert.reference.FlatReference` the brackets
    come from the analytic :math:`\dot{\bar T} = \bar f\cdot\dot{\bar f}/\bar T`
    at the samples: a sub-interval where :math:`\dot{\bar T}` changes sign,
    or where it points into the sub-interval against the sample values;
    for a reference that only gives ``thrust(t)``, every sample that is a
    local extremum of the samples and strictly beyond one neighbour
    brackets its two sub-intervals.  A flat :math:`\rho` (hover) brackets
    nothing and costs no refinement.

    For a piecewise polynomial reference (one with ``thrust_extrema(a, b)``,
    :class:`~mpccert.trajectories.PolynomialReference`) nothing is sampled: the extrema of
    :math:`\bar T` on every interval come from the interval ends, the knots inside it and the real
    roots of :math:`d\bar T^2/dt` on each segment (:attr:`exact` is True), and :meth:`enclosure`
    proves them segment by segment.

    Otherwise :attr:`rho_k` is a floating-point *estimate*: a dip of :math:`\rho`
    narrower than the sample spacing ``h / (samples_per_interval - 1)`` can
    still be missed (raise ``samples_per_interval`` for such references).
    :meth:`enclosure` cannot miss it: it proves, in ball arithmetic, a lower
    and an upper bound of every :math:`\rho(j)` (see :class:`RhoEnclosure`).
    """

    def __init__(
        self,
        reference: SupportsThrust,
        T_max: float,
        delta: float,
        h: float,
        *,
        duration: float,
        horizon: int,
        samples_per_interval: int = 32,
        xtol: float = 1e-10,
    ) -> None:
        if not callable(getattr(reference, "thrust", None)):
            raise InvalidParameterError(
                f"reference must provide thrust(t) (e.g. a FlatReference); got {type(reference).__name__}."
            )
        self._reference = reference
        self._T_max = as_scalar("T_max", T_max, positive=True)
        g = getattr(reference, "g", None)
        if g is not None and not self._T_max > g:
            raise InvalidParameterError(
                f"T_max must exceed g = {g} (the vehicle must be able to hover); got T_max = {self._T_max}."
            )
        self._delta = as_scalar("delta", delta, nonnegative=True, fix="delta is the lower thrust margin in m/s^2.")
        self._h = as_scalar("h", h, positive=True)
        duration = as_scalar("duration", duration, positive=True)
        steps = round(duration / self._h)
        if steps < 1 or abs(steps * self._h - duration) > 1e-9 * max(1.0, duration):
            raise InvalidParameterError(
                f"duration must be a positive whole number of samples h = {self._h}; "
                f"got duration = {duration} ({duration / self._h:.6g} samples)."
            )
        self._steps = int(steps)
        self._horizon = as_positive_int("horizon", horizon)
        S = as_positive_int("samples_per_interval", samples_per_interval)
        if S < 2:
            raise InvalidParameterError(f"samples_per_interval must be >= 2; got {S}.")
        xtol = as_scalar("xtol", xtol, positive=True)

        n = self._steps + self._horizon
        exact = getattr(reference, "thrust_extrema", None)
        if callable(exact):
            # a piecewise polynomial reference: exact extrema per interval, split at its knots
            lo_T, lo_t, hi_T, hi_t = _exact_thrust_extrema(exact, n, self._h)
        else:
            lo_T, lo_t, hi_T, hi_t = self._thrust_extrema(n, S, xtol * self._h)
        lower = lo_T - self._delta          # branch T_bar - delta, at the smallest T_bar
        upper = self._T_max - hi_T          # branch T_max - T_bar, at the largest T_bar
        use_upper = upper < lower
        rho_k = np.where(use_upper, upper, lower)
        argmin_t = np.where(use_upper, hi_t, lo_t)
        self._check_feasible(argmin_t, rho_k)
        for arr in (rho_k, argmin_t, lo_T, lo_t, hi_T, hi_t):
            arr.setflags(write=False)
        # the float extrema of T_bar per interval: starting points of the enclosure
        self._set_state(rho_k=rho_k, argmin_t=argmin_t, extrema=(lo_T, lo_t, hi_T, hi_t),
                        enclosures={}, time_invariant=False)

    _STATE = ("_reference", "_T_max", "_delta", "_h", "_steps", "_horizon")

    def _set_state(
        self, *, rho_k: FloatArray, argmin_t: FloatArray, extrema: tuple[FloatArray, ...],
        enclosures: dict[float, Any], time_invariant: bool,
    ) -> None:
        """Set the computed state, once (the only writes besides the validated inputs of ``__init__``).

        ``enclosures`` caches the proved enclosures of the *time-varying*
        :math:`\rho(j)` per ``rtol``; a copy from :meth:`to_time_invariant`
        shares it with its source (the same reference and intervals), and
        keeps its own cache of the derived constant enclosures.
        """
        set_ = object.__setattr__
        set_(self, "_rho_k", rho_k)
        set_(self, "_argmin_t", argmin_t)
        set_(self, "_extrema", extrema)
        set_(self, "_enclosures", enclosures)
        set_(self, "_time_invariant", bool(time_invariant))
        set_(self, "_ti_enclosures", {})
        set_(self, "_frozen", True)

    def __setattr__(self, name: str, value: Any) -> None:
        if getattr(self, "_frozen", False):
            raise AttributeError(f"ThrustMargin is immutable: cannot set {name!r} (build a new margin instead).")
        object.__setattr__(self, name, value)

    # ------------------------------------------------------------------ API
    @property
    def reference(self) -> SupportsThrust:
        """The reference whose thrust defines :math:`\\rho`."""
        return self._reference

    @property
    def T_max(self) -> float:
        """Maximal thrust [m/s²]."""
        return self._T_max

    @property
    def delta(self) -> float:
        """Lower thrust margin δ [m/s²]."""
        return self._delta

    @property
    def h(self) -> float:
        """Sampling period [s]."""
        return self._h

    @property
    def steps(self) -> int:
        """Number ``K`` of MPC steps in the run."""
        return self._steps

    @property
    def horizon(self) -> int:
        """Prediction horizon ``N`` the intervals were computed for."""
        return self._horizon

    @property
    def rho_k(self) -> FloatArray:
        r""":math:`\rho(j) = \min_{[t_j, t_{j+1}]}\rho`, ``j = 0 .. K+N-1`` (eq. R(k)), read-only."""
        return self._rho_k

    @property
    def exact(self) -> bool:
        r"""Whether :attr:`rho_k` holds exact interval minima (a piecewise polynomial reference).

        For a reference with ``thrust_extrema(a, b)`` (:class:`~mpccert.trajectories.PolynomialReference`)
        the extrema of :math:`\bar T` on every interval come from the roots of
        :math:`d\bar T^2/dt` on each segment, the intervals split at the knots: no sampling, so no dip
        is missed (up to floating-point round-off; it is still not a proof, see :meth:`enclosure`).
        """
        return callable(getattr(self._reference, "thrust_extrema", None))

    @property
    def argmin_times(self) -> FloatArray:
        """The times at which each :attr:`rho_k` is attained."""
        return self._argmin_t

    def rho(self, t: Any) -> FloatArray:
        r""":math:`\rho(t) = \min(\bar T(t)-\delta,\ T_{\max}-\bar T(t))`, eq. (R(t)); vectorised, shape of ``np.atleast_1d(t)``."""
        thrust = np.asarray(self._reference.thrust(np.atleast_1d(np.asarray(t, dtype=np.float64))), dtype=np.float64)
        return np.minimum(thrust - self._delta, self._T_max - thrust)

    def rho_interval(self, k: int, i: int = 0) -> float:
        r""":math:`\rho_{i|k} = \rho(k+i)`."""
        j = k + i
        if not 0 <= j < self._rho_k.size:
            raise InvalidParameterError(
                f"k + i must lie in [0, {self._rho_k.size - 1}] (run of {self._steps} steps, "
                f"horizon {self._horizon}); got k={k}, i={i}."
            )
        return float(self._rho_k[j])

    @property
    def time_invariant(self) -> bool:
        """Whether :attr:`rho_k` was replaced by its minimum (see :meth:`to_time_invariant`)."""
        return self._time_invariant

    def to_time_invariant(self) -> "ThrustMargin":
        r"""A copy whose every :math:`\rho(j)` is :math:`\min_j \rho(j) = \min_t \rho(t)`.

        This is the time-invariant radius of the Baseline controller (the
        smallest ball over the whole run).  :meth:`rho` still returns the
        true :math:`\rho(t)`, so margins along a simulation are measured
        against the real thrust limits.
        """
        j = int(np.argmin(self._rho_k))
        const = np.full_like(self._rho_k, self._rho_k[j])
        at = np.full_like(self._argmin_t, self._argmin_t[j])
        const.setflags(write=False)
        at.setflags(write=False)
        return self._derived(const, at, time_invariant=True)

    def _derived(self, rho_k: FloatArray, argmin_t: FloatArray, *, time_invariant: bool) -> "ThrustMargin":
        """A margin with the validated inputs of ``self`` and other (read-only) radii, built without ``__init__``.

        For :meth:`to_time_invariant`, and for benchmarks that certify with the
        radii of another algorithm.  The enclosure cache is shared only for a
        time-invariant copy (its enclosures derive from the source's); other
        radii start with an empty one.
        """
        for arr in (rho_k, argmin_t):
            if arr.flags.writeable:
                raise InvalidParameterError("rho_k and argmin_t of a derived margin must be read-only arrays.")
        other = ThrustMargin.__new__(ThrustMargin)
        for name in self._STATE:
            object.__setattr__(other, name, getattr(self, name))
        other._set_state(rho_k=rho_k, argmin_t=argmin_t, extrema=self._extrema,
                         enclosures=self._enclosures if time_invariant else {}, time_invariant=time_invariant)
        return other

    def enclosure(self, *, rtol: float = 1e-9) -> RhoEnclosure:
        r"""Proved lower and upper bounds of every :math:`\rho(j)`, computed once per ``rtol``.

        Each :math:`\rho(j) = \min_{[jh, (j+1)h]}\rho` is enclosed in ball arithmetic from the
        reference's symbolic thrust (``thrust_vector_expr`` or ``thrust_expr``, as
        :class:`~mpccert.reference.FlatReference` provides) by adaptive bisection with the
        mean-value and monotonicity forms of :math:`\bar T`, starting from the float minimisers
        of :attr:`rho_k`; see :class:`RhoEnclosure` and ``docs/theory.md``.

        For a copy from :meth:`to_time_invariant` every entry is the enclosure of
        :math:`\min_j \rho(j)`: ``lower = min_j lower_j`` and ``upper = min_j upper_j`` of the
        time-varying enclosure.

        Parameters
        ----------
        rtol : float, optional
            Target ``upper - lower <= rtol * max(1, |upper|)`` per interval; in (0, 1), default
            1e-9.  Intervals that cannot meet it within the evaluation budget (4000 ball
            evaluations each) keep a valid looser ``lower`` and ``converged = False``.

        Returns
        -------
        RhoEnclosure

        Raises
        ------
        InvalidParameterError
            If ``rtol`` is not in (0, 1).
        ExpressionError
            If the reference has no symbolic thrust, or it uses a function the ball arithmetic
            does not support (supported: sin cos tan exp log sqrt sinh cosh tanh atan asin acos,
            powers, + - * /).  A :math:`\rho` that dips to or below 0 is *not* an error: it shows
            as ``upper <= 0``.
        """
        rtol = as_scalar("rtol", rtol, positive=True, fix="rtol is a relative tolerance such as 1e-9.")
        if not rtol < 1.0:
            raise InvalidParameterError(f"rtol must be below 1 (a relative tolerance such as 1e-9); got {rtol}.")
        key = float(rtol)
        cache = self._enclosures
        if key not in cache:
            from ._enclosure import enclose_interval_minima
            from ._enclosure_pieces import enclose_piecewise_minima

            _, lo_t, _, hi_t = self._extrema
            # a piecewise polynomial reference: its segments in Arb, intervals split at the knots
            enclose = enclose_piecewise_minima if self.exact else enclose_interval_minima
            lower, upper, conv, evals, secs = enclose(
                self._reference, T_max=self._T_max, delta=self._delta, h=self._h,
                n=self._steps + self._horizon, starts=(lo_t, hi_t), rtol=key,
            )
            cache[key] = _readonly_enclosure(lower, upper, key, conv, evals, secs)
        base = cache[key]
        if not self.time_invariant:
            return base
        ti = self._ti_enclosures
        if key not in ti:
            t0 = time.perf_counter()
            lo, hi = float(np.min(base.lower)), float(np.min(base.upper))
            n = base.lower.size
            ti[key] = _readonly_enclosure(
                np.full(n, lo), np.full(n, hi), key,
                np.full(n, hi - lo <= key * max(1.0, abs(hi))),
                base.evaluations, base.seconds + time.perf_counter() - t0,
            )
        return ti[key]

    def hgamma(self, gamma: float) -> HGammaCondition:
        """The h/γ condition (eq. h/gam cons) over every consecutive pair of :attr:`rho_k`."""
        gamma = as_scalar("gamma", gamma, positive=True)
        return hgamma_condition(self._rho_k, self._h / gamma)

    # ------------------------------------------------------------ internal
    def _thrust_extrema(self, n: int, S: int, xatol: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Smallest and largest :math:`\\bar T` on every interval ``j < n``, with the times they are attained.

        The intervals are processed in chunks of about ``_CHUNK_POINTS`` samples so that memory stays
        bounded on long runs; the sampled :math:`\\rho` is checked for feasibility chunk by chunk, in time
        order, so the first infeasible sample is the one reported.
        """
        lo_T, lo_t = np.empty(n), np.empty(n)
        hi_T, hi_t = np.empty(n), np.empty(n)
        frac = np.linspace(0.0, 1.0, S)
        sample = _thrust_and_rate_function(self._reference)
        per_chunk = max(1, _CHUNK_POINTS // S)
        for start in range(0, n, per_chunk):
            stop = min(n, start + per_chunk)
            grid = self._h * (np.arange(start, stop)[:, None] + frac[None, :])
            flat = grid.ravel()
            T_flat, dT_flat = sample(flat)
            T = T_flat.reshape(grid.shape)
            self._check_feasible(flat, np.minimum(T - self._delta, self._T_max - T).ravel())
            dT = None if dT_flat is None else dT_flat.reshape(grid.shape)
            # one refinement pass for both extrema: minimise +T and -T over the candidate brackets
            brackets_lo = _candidate_brackets(grid, T, dT)
            brackets_hi = _candidate_brackets(grid, -T, None if dT is None else -dT)
            rows = np.concatenate([brackets_lo[0], brackets_hi[0]])
            a = np.concatenate([brackets_lo[1], brackets_hi[1]])
            b = np.concatenate([brackets_lo[2], brackets_hi[2]])
            sign = np.concatenate([np.ones(brackets_lo[0].size), -np.ones(brackets_hi[0].size)])
            x, fx = _golden_section(lambda s: sign * self._thrust(s), a, b, xatol)
            for which, s, vals in ((0, 1.0, T), (1, -1.0, -T)):
                i = np.argmin(vals, axis=1)
                best = vals[np.arange(vals.shape[0]), i].copy()
                at = grid[np.arange(vals.shape[0]), i].copy()
                mask = sign == s
                r, fr, xr = rows[mask], fx[mask], x[mask]
                # the smallest refined value per row (several brackets may share a row)
                order = np.lexsort((fr, r))
                r, fr, xr = r[order], fr[order], xr[order]
                first = np.ones(r.size, dtype=bool)
                first[1:] = r[1:] != r[:-1]
                r, fr, xr = r[first], fr[first], xr[first]
                better = fr < best[r]
                best[r[better]] = fr[better]
                at[r[better]] = xr[better]
                if which == 0:
                    lo_T[start:stop], lo_t[start:stop] = best, at
                else:
                    hi_T[start:stop], hi_t[start:stop] = -best, at
        return lo_T, lo_t, hi_T, hi_t

    def _thrust(self, t: FloatArray) -> FloatArray:
        return np.asarray(self._reference.thrust(t), dtype=np.float64).reshape(t.shape)

    def _check_feasible(self, t: FloatArray, rho: FloatArray) -> None:
        bad = np.flatnonzero(~(rho > 0))
        if bad.size == 0:
            return
        order = bad[np.argsort(t[bad])]
        first = int(order[0])
        t0 = float(t[first])
        thrust = float(np.asarray(self._reference.thrust(np.array([t0])))[0])
        if thrust - self._delta <= self._T_max - thrust:
            which = f"the reference thrust T_bar = {thrust:.6g} is not above delta = {self._delta:g}"
            fix = "lower delta or use a reference that accelerates downward less"
        else:
            which = f"the reference thrust T_bar = {thrust:.6g} is not below T_max = {self._T_max:g}"
            fix = "raise T_max or use a slower reference"
        raise InfeasibleReferenceError(
            f"the reference is infeasible: rho(t) = {float(rho[first]):.6g} <= 0 first at "
            f"t = {t0:.6g} s ({which}); {fix}."
        )


def _exact_thrust_extrema(extrema: Any, n: int, h: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``reference.thrust_extrema`` on the intervals ``[j h, (j+1) h]``, ``j < n`` (fresh writable arrays)."""
    j = np.arange(n, dtype=np.float64)
    lo_T, lo_t, hi_T, hi_t = extrema(j * h, (j + 1.0) * h)
    return tuple(np.array(x, dtype=np.float64) for x in (lo_T, lo_t, hi_T, hi_t))  # type: ignore[return-value]


def _readonly_enclosure(lower: FloatArray, upper: FloatArray, rtol: float, converged: Any, evaluations: int, seconds: float) -> RhoEnclosure:
    arrays = [np.array(lower, dtype=np.float64), np.array(upper, dtype=np.float64), np.array(converged, dtype=bool)]
    for arr in arrays:
        arr.setflags(write=False)
    return RhoEnclosure(arrays[0], arrays[1], float(rtol), arrays[2], int(evaluations), float(seconds))


#: Samples evaluated at once by :class:`ThrustMargin` (bounds the memory of long runs).
_CHUNK_POINTS = 1 << 17
#: The golden ratio's reciprocal, the step of the golden-section search.
_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0


def _thrust_and_rate_function(reference: Any) -> Any:
    r"""``sample(t) -> (T_bar(t), dT_bar/dt or None)`` for the dense samples of :class:`ThrustMargin`.

    :math:`\dot{\bar T} = \bar f\cdot\dot{\bar f}/\bar T` with :math:`\bar f = g z_G - D\bar v - \bar a`
    and :math:`\dot{\bar f} = -D\bar a - \dddot{\bar p}`.  A
    :class:`~mpccert.reference.FlatReference` gives :math:`\bar v, \bar a, \dddot{\bar p}` once each
    (the thrust is then computed exactly as :meth:`~mpccert.reference.FlatReference.thrust` does); another
    reference with ``thrust_vector`` and ``thrust_vector_rate`` uses those; a reference that gives only
    ``thrust(t)`` gets no derivative: its brackets are then chosen from the sample values alone.
    """
    from .reference import FlatReference

    if isinstance(reference, FlatReference):
        drag, g = reference.drag, reference.g

        def flat(t: FloatArray) -> tuple[FloatArray, FloatArray | None]:
            v, a, jerk = (reference.derivative(k, t) for k in (1, 2, 3))
            f = -drag * v - a
            f[:, 2] += g
            T = np.linalg.norm(f, axis=1)
            with np.errstate(divide="ignore", invalid="ignore"):
                return T, np.einsum("ij,ij->i", f, -drag * a - jerk) / T

        return flat
    thrust = reference.thrust
    vec = getattr(reference, "thrust_vector", None)
    vec_rate = getattr(reference, "thrust_vector_rate", None)

    def generic(t: FloatArray) -> tuple[FloatArray, FloatArray | None]:
        T = np.asarray(thrust(t), dtype=np.float64).reshape(t.shape)
        if not (callable(vec) and callable(vec_rate)):
            return T, None
        f = np.asarray(vec(t), dtype=np.float64)
        fd = np.asarray(vec_rate(t), dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            return T, np.einsum("ij,ij->i", f, fd) / T

    return generic


def _candidate_brackets(
    grid: FloatArray, F: FloatArray, dF: FloatArray | None
) -> tuple[npt.NDArray[np.intp], FloatArray, FloatArray]:
    r"""Brackets ``(row, a, b)`` that hold a local minimum of ``F`` strictly between samples.

    With the derivative, a sub-interval :math:`[a, b]` between neighbouring samples is a bracket when
    the samples prove an interior minimum: :math:`F'(a) < 0` and (:math:`F'(b) > 0` or
    :math:`F(b) \ge F(a)`), or :math:`F'(b) > 0` and :math:`F(a) \ge F(b)`.  Without it, every sample
    that is a local minimum of the samples (endpoints included) and strictly below at least one
    neighbour brackets the two sub-intervals around it.  A flat stretch (equal samples, zero
    derivative) brackets nothing: its samples are its minimum.  This is the fix for the hover cliff:
    a constant :math:`\rho` used to count every sample as a local minimum.
    """
    m, S = F.shape
    if dF is not None:
        Fa, Fb, da, db = F[:, :-1], F[:, 1:], dF[:, :-1], dF[:, 1:]
        cand = ((da < 0) & ((db > 0) | (Fb >= Fa))) | ((db > 0) & (Fa >= Fb))
        rows, cols = np.nonzero(cand)
        return rows, grid[rows, cols], grid[rows, cols + 1]
    left = np.full((m, S), np.inf)
    right = np.full((m, S), np.inf)
    left[:, 1:], right[:, :-1] = F[:, :-1], F[:, 1:]
    has_left = np.zeros((m, S), dtype=bool)
    has_left[:, 1:] = True
    has_right = np.zeros((m, S), dtype=bool)
    has_right[:, :-1] = True
    local = (F <= left) & (F <= right) & ((has_left & (F < left)) | (has_right & (F < right)))
    rows, cols = np.nonzero(local)
    lo = np.maximum(cols - 1, 0)
    hi = np.minimum(cols + 1, S - 1)
    return rows, grid[rows, lo], grid[rows, hi]


def _golden_section(func: Any, a: FloatArray, b: FloatArray, xatol: float) -> tuple[FloatArray, FloatArray]:
    """Vectorised golden-section search for a local minimum of ``func`` on every ``[a_i, b_i]``.

    ``func`` maps an ``(m,)`` array of times to ``(m,)`` values; one call per iteration evaluates all
    brackets at once.  Stops when every bracket is narrower than ``xatol``; returns the best point
    found in each bracket and its value (interior points only: the caller holds the endpoint values).
    """
    if a.size == 0:
        return a.copy(), a.copy()
    a, b = a.astype(np.float64, copy=True), b.astype(np.float64, copy=True)
    c = b - _INV_PHI * (b - a)
    d = a + _INV_PHI * (b - a)
    fc, fd = func(c), func(d)
    width = float(np.max(b - a))
    iterations = max(0, math.ceil(math.log(max(width, xatol) / xatol) / math.log(1.0 / _INV_PHI)))
    for _ in range(iterations):
        left = fc < fd                          # the minimum is in [a, d]: drop (d, b]
        b = np.where(left, d, b)
        a = np.where(left, a, c)
        x = np.where(left, b - _INV_PHI * (b - a), a + _INV_PHI * (b - a))
        fx = func(x)
        d, fd, c, fc = (
            np.where(left, c, x), np.where(left, fc, fx),
            np.where(left, x, d), np.where(left, fx, fd),
        )
    use_c = fc <= fd
    return np.where(use_c, c, d), np.where(use_c, fc, fd)


@dataclass(frozen=True, eq=False)
class HGammaGrid:
    r"""The h/γ condition over a grid of sampling periods and filter time constants.

    Attributes
    ----------
    h, gamma : (n_h,), (n_g,) ndarray
        The grid.
    min_ratio : (n_h,) ndarray
        :math:`\min_k \rho(k+1)/\rho(k)` for each ``h`` (it depends on ``h``
        only, through the intervals of eq. R(k)).
    bound : (n_h, n_g) ndarray
        :math:`e^{-h/\gamma}(1 + h/\gamma)`.
    margin : (n_h, n_g) ndarray
        ``min_ratio[:, None] - bound``; the condition holds where it is > 0.
    """

    h: FloatArray
    gamma: FloatArray
    min_ratio: FloatArray
    bound: FloatArray
    margin: FloatArray

    @property
    def holds(self) -> npt.NDArray[np.bool_]:
        """Where eq. (h/gam cons) holds, ``(n_h, n_g)``."""
        return self.margin > 0

    def largest_gamma(self, h: float) -> float | None:
        """The largest grid γ for which the condition holds at the grid value ``h`` (None if none)."""
        i = int(np.argmin(np.abs(self.h - h)))
        if not np.isclose(self.h[i], h):
            raise InvalidParameterError(f"h = {h} is not on the grid {self.h.tolist()}.")
        ok = self.holds[i]
        return float(self.gamma[ok].max()) if ok.any() else None


def hgamma_grid(
    reference: SupportsThrust,
    *,
    T_max: float,
    delta: float,
    duration: float,
    horizon: int,
    h_values: Any,
    gamma_values: Any,
) -> HGammaGrid:
    r"""Evaluate the h/γ condition (eq. h/gam cons) for every pair of a grid.

    For a design that fails the condition this says which sampling periods
    and filter time constants repair it.  :math:`\rho(k)` is computed once
    per ``h``; the bound :math:`e^{-r}(1+r)` falls as :math:`r = h/\gamma`
    grows, so for a fixed ``h`` a *smaller* γ always helps, and for a fixed γ
    a longer ``h`` can help too (the bound falls faster than the ratio).

    Parameters
    ----------
    reference : SupportsThrust
    T_max, delta, duration, horizon
        As for :class:`ThrustMargin`; ``duration`` must be a whole number of
        every ``h``.
    h_values, gamma_values : (n_h,), (n_g,) array_like
        Positive values.

    Returns
    -------
    HGammaGrid
    """
    from ._validation import as_float_array

    hs = np.atleast_1d(as_float_array("h_values", h_values))
    gs = np.atleast_1d(as_float_array("gamma_values", gamma_values))
    for name, arr in (("h_values", hs), ("gamma_values", gs)):
        if arr.ndim != 1 or arr.size == 0 or np.any(arr <= 0):
            raise InvalidParameterError(f"{name} must be a non-empty 1-D array of positive values; got {arr.tolist()}.")
    min_ratio = np.empty(hs.size)
    for i, h in enumerate(hs):
        m = ThrustMargin(reference, T_max, delta, float(h), duration=duration, horizon=horizon)
        min_ratio[i] = float(np.min(m.rho_k[1:] / m.rho_k[:-1]))
    r = hs[:, None] / gs[None, :]
    bound = hgamma_bound(r)
    return HGammaGrid(hs, gs, min_ratio, bound, min_ratio[:, None] - bound)
