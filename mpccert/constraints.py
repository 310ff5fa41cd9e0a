r"""The input-constraint sets of Lemmas 2-4, for any centrally symmetric polytope.

For a facet row :math:`f` of the polytope (see :mod:`mpccert.polytope`) and
the filter dynamics of eqs. (ad dynamics), (eta dynamics):

* Lemma 2, eq. (R tilda +-):
  :math:`\tilde\rho^\pm = (1-\alpha-\beta)^{-1}[\pm\rho_{i+1|k} - \alpha f^\top a_d - \beta f^\top\eta]`;
* Lemma 3, eq. (R bar +-):
  :math:`\bar\rho^\pm = (1-\alpha)^{-1}[\pm\rho_{i+1|k} - \alpha f^\top\eta]`;
* eqs. (R-), (R+):
  :math:`\rho^- = \max(\tilde\rho^-, \bar\rho^-, -\rho_{i|k})`,
  :math:`\rho^+ = \min(\tilde\rho^+, \bar\rho^+, \rho_{i|k})`, and
  :math:`\mathscr U'_{i|k} = \{u : \rho^- \le Fu \le \rho^+\}`;
* Lemma 4, eqs. (R*), (R star bound): the time-invariant radius
  :math:`\rho^*` of :math:`\mathscr U'' \subset \mathscr U'_{i|k}`.

With the paper's dodecahedron rows these are exactly the paper's formulas,
row :math:`j` carrying the sign :math:`(-1)^{j+1}`; with the cube rows they
are the decoupled D-MPC bounds.  Coefficients are computed from
:math:`r = h/\gamma` as :math:`1-\alpha` = ``-expm1(-r)`` and
:math:`1-\alpha-\beta = P(2, r)` = ``gammainc(2, r)``, so that both keep
full relative accuracy for small :math:`r`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ._validation import as_float_array
from .errors import DimensionError, InvalidParameterError
from .model import FilterCoefficients, discrete_coefficients

__all__ = [
    "InputSetBounds",
    "RhoStar",
    "coefficients",
    "lemma2_bounds",
    "lemma3_bounds",
    "input_set_bounds",
    "rho_star",
]

FloatArray = npt.NDArray[np.float64]


def coefficients(h_over_gamma: float) -> FilterCoefficients:
    r""":math:`(\alpha, \beta, 1-\alpha, 1-\alpha-\beta)` for :math:`r = h/\gamma`: :func:`mpccert.model.discrete_coefficients`."""
    return discrete_coefficients(h_over_gamma)


def _rows(F: Any) -> FloatArray:
    F = as_float_array("F", F)
    if F.ndim != 2 or F.shape[1] != 3:
        raise DimensionError(f"F: expected facet rows of shape (p, 3) but found {F.shape}.")
    return F


def _project(F: FloatArray, name: str, v: Any) -> FloatArray:
    v = as_float_array(name, v)
    if v.shape[-1:] != (3,):
        raise DimensionError(f"{name}: expected shape (..., 3) but found {v.shape}.")
    return v @ F.T


def lemma2_bounds(
    F: Any, a_d: Any, eta: Any, rho_next: Any, h_over_gamma: float
) -> tuple[FloatArray, FloatArray]:
    r"""Lemma 2, eq. (R tilda +-): the bounds :math:`(\tilde\rho^-, \tilde\rho^+)` per facet row.

    An input with :math:`\tilde\rho^- \le Fu \le \tilde\rho^+` puts
    :math:`a_d(k+1) = \alpha a_d + \beta\eta + (1-\alpha-\beta)u` in
    :math:`\rho_{i+1|k}\mathcal P`, and conversely (the map is affine with a
    positive factor).

    Parameters
    ----------
    F : (p, 3) array_like
        Facet rows.
    a_d, eta : (..., 3) array_like
        :math:`a_{d,i|k}` and :math:`\eta_{i|k}`.
    rho_next : float or (...,) array_like
        :math:`\rho_{i+1|k}`.
    h_over_gamma : float

    Returns
    -------
    lower, upper : (..., p) ndarray
    """
    F = _rows(F)
    alpha, beta, _, c = coefficients(h_over_gamma)
    base = alpha * _project(F, "a_d", a_d) + beta * _project(F, "eta", eta)
    r = np.asarray(rho_next, dtype=np.float64)[..., None]
    return (-r - base) / c, (r - base) / c


def lemma3_bounds(
    F: Any, eta: Any, rho_next: Any, h_over_gamma: float
) -> tuple[FloatArray, FloatArray]:
    r"""Lemma 3, eq. (R bar +-): the bounds :math:`(\bar\rho^-, \bar\rho^+)` per facet row.

    An input with :math:`\bar\rho^- \le Fu \le \bar\rho^+` puts
    :math:`\eta(k+1) = \alpha\eta + (1-\alpha)u` in
    :math:`\rho_{i+1|k}\mathcal P`, and conversely.
    """
    F = _rows(F)
    alpha, _, c, _ = coefficients(h_over_gamma)
    base = alpha * _project(F, "eta", eta)
    r = np.asarray(rho_next, dtype=np.float64)[..., None]
    return (-r - base) / c, (r - base) / c


@dataclass(frozen=True, eq=False)
class InputSetBounds:
    r"""The unified input set :math:`\mathscr U'_{i|k}` of eq. (input set irregular dodecahedron).

    :math:`\mathscr U'_{i|k} = \{u : \text{lower} \le F u \le \text{upper}\}`.

    Attributes
    ----------
    tilde_lower, tilde_upper : (..., p) ndarray
        :math:`\tilde\rho^\mp` (Lemma 2).
    bar_lower, bar_upper : (..., p) ndarray
        :math:`\bar\rho^\mp` (Lemma 3).
    lower, upper : (..., p) ndarray
        :math:`\rho^-` and :math:`\rho^+` of eqs. (R-), (R+).
    """

    tilde_lower: FloatArray
    tilde_upper: FloatArray
    bar_lower: FloatArray
    bar_upper: FloatArray
    lower: FloatArray
    upper: FloatArray

    @property
    def nonempty_rows(self) -> npt.NDArray[np.bool_]:
        """``lower <= upper`` row by row (necessary for a non-empty set)."""
        return self.lower <= self.upper


def input_set_bounds(
    F: Any, a_d: Any, eta: Any, rho_now: Any, rho_next: Any, h_over_gamma: float
) -> InputSetBounds:
    r"""Eqs. (R-), (R+): the bounds of :math:`\mathscr U'_{i|k}`.

    Parameters
    ----------
    F : (p, 3) array_like
    a_d, eta : (..., 3) array_like
        :math:`a_{d,i|k}`, :math:`\eta_{i|k}`.
    rho_now, rho_next : float or (...,) array_like
        :math:`\rho_{i|k}` and :math:`\rho_{i+1|k}`.
    h_over_gamma : float
    """
    tl, tu = lemma2_bounds(F, a_d, eta, rho_next, h_over_gamma)
    bl, bu = lemma3_bounds(F, eta, rho_next, h_over_gamma)
    r = np.asarray(rho_now, dtype=np.float64)[..., None]
    lower = np.maximum(np.maximum(tl, bl), -r)
    upper = np.minimum(np.minimum(tu, bu), r)
    return InputSetBounds(tl, tu, bl, bu, lower, upper)


@dataclass(frozen=True, eq=False)
class RhoStar:
    r"""Lemma 4: the radius :math:`\rho^*` of the time-invariant set :math:`\mathscr U''`.

    .. math::

        \tilde\rho^+_{\min} = \frac{\min_k[\rho(k+1) - (\alpha+\beta)\rho(k)]}{1-\alpha-\beta},\quad
        \bar\rho^+_{\min} = \frac{\min_k[\rho(k+1) - \alpha\rho(k)]}{1-\alpha},\quad
        \rho_{\min} = \min_k \rho(k),

    and :math:`\rho^* = \min(\tilde\rho^+_{\min}, \bar\rho^+_{\min}, \rho_{\min})`
    (eqs. R*, R star bound).

    Attributes
    ----------
    rho_tilde_plus_min, rho_bar_plus_min, rho_min, rho_star : float
    k_tilde, k_bar, k_min : int
        Where each minimum is attained.
    binding : str
        Which of the three terms equals :math:`\rho^*`.
    """

    rho_tilde_plus_min: float
    rho_bar_plus_min: float
    rho_min: float
    rho_star: float
    k_tilde: int
    k_bar: int
    k_min: int
    binding: str


def rho_star(rho_k: Any, h_over_gamma: float) -> RhoStar:
    """Lemma 4, eqs. (R*), (R star bound), over a sequence :math:`\\rho(k)`; see :class:`RhoStar`."""
    rho_k = as_float_array("rho_k", rho_k)
    if rho_k.ndim != 1 or rho_k.size < 2:
        raise InvalidParameterError(f"rho_k must hold at least two values; got shape {rho_k.shape}.")
    alpha, beta, one_a, one_ab = coefficients(h_over_gamma)
    tilde = rho_k[1:] - (alpha + beta) * rho_k[:-1]
    bar = rho_k[1:] - alpha * rho_k[:-1]
    kt, kb, km = int(np.argmin(tilde)), int(np.argmin(bar)), int(np.argmin(rho_k))
    values = {
        "rho_tilde_plus_min": float(tilde[kt] / one_ab),
        "rho_bar_plus_min": float(bar[kb] / one_a),
        "rho_min": float(rho_k[km]),
    }
    binding = min(values, key=values.__getitem__)
    return RhoStar(
        rho_tilde_plus_min=values["rho_tilde_plus_min"],
        rho_bar_plus_min=values["rho_bar_plus_min"],
        rho_min=values["rho_min"],
        rho_star=values[binding],
        k_tilde=kt,
        k_bar=kb,
        k_min=km,
        binding=binding,
    )
