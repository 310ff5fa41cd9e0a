r"""The h/γ condition of Theorem 2, eq. (h/gam cons), on given radii :math:`\rho(k)`.

.. math::

    \rho(k+1) > e^{-h/\gamma}\,(1 + h/\gamma)\,\rho(k) = (\alpha+\beta)\rho(k).

:func:`hgamma_condition` checks it on one sequence :math:`\rho(k)` and returns
an :class:`HGammaCondition`; :class:`HGammaGrid` is the result over a grid of
sampling periods and filter time constants, computed by
:func:`mpccert.margin.hgamma_grid` (which needs :math:`\rho(k)` per ``h``
and therefore lives with :class:`~mpccert.margin.ThrustMargin`).  The bound
:math:`e^{-r}(1+r)` itself is :func:`mpccert.model.hgamma_bound`.
:mod:`mpccert.margin` re-exports every name of this module.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ._validation import as_scalar
from .errors import InvalidParameterError
from .model import hgamma_bound

__all__ = ["HGammaCondition", "HGammaGrid", "hgamma_condition"]

FloatArray = npt.NDArray[np.float64]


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
