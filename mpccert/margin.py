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
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt
import scipy.optimize

from ._validation import as_positive_int, as_scalar
from .errors import InfeasibleReferenceError, InvalidParameterError

__all__ = ["ThrustMargin", "HGammaCondition", "HGammaGrid", "SupportsThrust", "hgamma_condition", "hgamma_grid"]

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
    bound = math.exp(-r) * (1.0 + r)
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
        Absolute time tolerance of the bounded scalar refinement, as a
        fraction of ``h``; default 1e-10.

    Raises
    ------
    InfeasibleReferenceError
        If :math:`\rho(t) \le 0` somewhere on ``[0, (K+N)h]``: the message
        names the first such time, the value, and which thrust bound is lost.

    Notes
    -----
    Each :math:`\rho(j)` is the minimum over the closed interval: every
    local minimum of the dense samples (endpoints included) is refined by
    bounded scalar minimisation
    (``scipy.optimize.minimize_scalar(method="bounded")``) on the bracket
    around it, and the smallest value found is kept.  Endpoint values alone
    would overstate :math:`\rho_{i|k}` wherever :math:`\bar T` has an
    extremum inside the interval.  A dip of :math:`\rho` narrower than the
    sample spacing ``h / (samples_per_interval - 1)`` can still be missed:
    raise ``samples_per_interval`` for references with features that fast.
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
        frac = np.linspace(0.0, 1.0, S)
        grid = self._h * (np.arange(n)[:, None] + frac[None, :])          # (n, S)
        values = self.rho(grid.ravel()).reshape(grid.shape)
        self._check_feasible(grid.ravel(), values.ravel())
        idx = np.argmin(values, axis=1)
        rho_k = values[np.arange(n), idx].copy()
        argmin_t = grid[np.arange(n), idx].copy()
        # Refine around every local minimum of the samples (endpoints
        # included), not only the smallest one: a deeper minimum may lie
        # between two samples next to a shallower sampled one.
        padded = np.pad(values, ((0, 0), (1, 1)), constant_values=np.inf)
        local = (values <= padded[:, :-2]) & (values <= padded[:, 2:])
        objective = lambda s: float(self.rho(s)[0])  # noqa: E731
        for j, i in zip(*np.nonzero(local)):
            lo, hi = grid[j, max(i - 1, 0)], grid[j, min(i + 1, S - 1)]
            res = scipy.optimize.minimize_scalar(
                objective, bounds=(lo, hi), method="bounded", options={"xatol": xtol * self._h}
            )
            if res.fun < rho_k[j]:
                rho_k[j], argmin_t[j] = float(res.fun), float(res.x)
        self._check_feasible(argmin_t, rho_k)
        rho_k.setflags(write=False)
        argmin_t.setflags(write=False)
        self._rho_k = rho_k
        self._argmin_t = argmin_t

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
        return getattr(self, "_time_invariant", False)

    def to_time_invariant(self) -> "ThrustMargin":
        r"""A copy whose every :math:`\rho(j)` is :math:`\min_j \rho(j) = \min_t \rho(t)`.

        This is the time-invariant radius of the Baseline controller (the
        smallest ball over the whole run).  :meth:`rho` still returns the
        true :math:`\rho(t)`, so margins along a simulation are measured
        against the real thrust limits.
        """
        other = object.__new__(ThrustMargin)
        other.__dict__.update(self.__dict__)
        j = int(np.argmin(self._rho_k))
        const = np.full_like(self._rho_k, self._rho_k[j])
        at = np.full_like(self._argmin_t, self._argmin_t[j])
        const.setflags(write=False)
        at.setflags(write=False)
        other._rho_k = const
        other._argmin_t = at
        other._time_invariant = True
        return other

    def hgamma(self, gamma: float) -> HGammaCondition:
        """The h/γ condition (eq. h/gam cons) over every consecutive pair of :attr:`rho_k`."""
        gamma = as_scalar("gamma", gamma, positive=True)
        return hgamma_condition(self._rho_k, self._h / gamma)

    # ------------------------------------------------------------ internal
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
    bound = np.exp(-r) * (1.0 + r)
    return HGammaGrid(hs, gs, min_ratio, bound, min_ratio[:, None] - bound)
