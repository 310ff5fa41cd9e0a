r"""The 12-state outer-loop error model and its exact zero-order-hold discretisation.

Continuous time, eqs. (Main outerloop dynamics) of the paper, per axis:

.. math::

    \dot{\tilde p} = \tilde v,\quad
    \dot{\tilde v} = -D\tilde v + a_d,\quad
    \dot a_d = -\tfrac{1}{\gamma}(a_d - \eta),\quad
    \dot\eta = -\tfrac{1}{\gamma}(\eta - s).

With :math:`s` held constant over :math:`[t_k, t_{k+1})`, :math:`t_k = kh`,
the exact discretisation is :math:`x^+ = A_d x + B_d u` (eq. DT system
dynamics), obtained from the matrix exponential of the augmented matrix
:math:`\begin{bmatrix} A & B \\ 0 & 0 \end{bmatrix} h`.  The filter rows are
(eqs. ad dynamics, eta dynamics)

.. math::

    a_d(k+1) = \alpha a_d(k) + \beta\eta(k) + (1-\alpha-\beta)u(k),\qquad
    \eta(k+1) = \alpha\eta(k) + (1-\alpha)u(k),

with :math:`\alpha = e^{-h/\gamma}` and :math:`\beta = (h/\gamma)e^{-h/\gamma}`.

The state is stored in block order ``[p~ v~ a_d eta]``; see :mod:`mpccert.layout`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
import scipy.linalg
import scipy.special

from ._validation import as_drag, as_float_array, as_scalar
from .errors import DimensionError, InvalidParameterError
from .layout import INPUT_DIM, STATE_DIM

__all__ = ["OuterLoopModel", "FilterCoefficients", "filter_coefficients", "discrete_coefficients", "hgamma_bound"]

FloatArray = npt.NDArray[np.float64]


class FilterCoefficients(NamedTuple):
    r"""The filter coefficients at one ratio :math:`r = h/\gamma` (eqs. ad dynamics, eta dynamics).

    Attributes
    ----------
    alpha : float
        :math:`\alpha = e^{-r}`.
    beta : float
        :math:`\beta = r e^{-r}`.
    one_minus_alpha : float
        :math:`1-\alpha`, as ``-expm1(-r)`` (no cancellation).
    one_minus_alpha_beta : float
        :math:`1-\alpha-\beta = 1 - e^{-r}(1+r) = P(2, r)`, as
        ``scipy.special.gammainc(2, r)`` (no cancellation).
    """

    alpha: float
    beta: float
    one_minus_alpha: float
    one_minus_alpha_beta: float


def _coefficients(r: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The one home of alpha, beta, 1 - alpha and 1 - alpha - beta at ``r = tau / gamma`` (array)."""
    alpha = np.exp(-r)
    return alpha, r * alpha, -np.expm1(-r), scipy.special.gammainc(2.0, r)


def discrete_coefficients(h_over_gamma: float) -> FilterCoefficients:
    r""":math:`(\alpha, \beta, 1-\alpha, 1-\alpha-\beta)` of the discretised filter at :math:`r = h/\gamma`.

    The same numbers as :func:`filter_coefficients` at :math:`\tau = h`.

    Parameters
    ----------
    h_over_gamma : float
        :math:`r = h/\gamma > 0`.

    Examples
    --------
    >>> c = discrete_coefficients(0.5)
    >>> bool(abs(c.alpha + c.beta + c.one_minus_alpha_beta - 1.0) < 1e-15)
    True
    """
    r = as_scalar("h_over_gamma", h_over_gamma, positive=True)
    return FilterCoefficients(*(float(v) for v in _coefficients(np.float64(r))))


def hgamma_bound(h_over_gamma: Any) -> Any:
    r"""The bound :math:`e^{-h/\gamma}(1+h/\gamma) = \alpha + \beta` of Theorem 2's h/γ condition.

    The condition is :math:`\rho(k+1)/\rho(k) > e^{-h/\gamma}(1 + h/\gamma)`
    for every :math:`k` (:func:`~mpccert.margin.hgamma_condition`).

    Parameters
    ----------
    h_over_gamma : float or array_like
        :math:`r = h/\gamma`, positive and finite.

    Returns
    -------
    float or ndarray
        A float for a scalar, else an array of the shape of ``h_over_gamma``.
    """
    r = np.asarray(h_over_gamma, dtype=np.float64)
    if not (np.all(np.isfinite(r)) and np.all(r > 0)):
        raise InvalidParameterError(f"h_over_gamma must be positive and finite; got {h_over_gamma!r}.")
    alpha, beta, _, _ = _coefficients(r)
    bound = alpha + beta
    return float(bound) if bound.ndim == 0 else bound


def filter_coefficients(tau: Any, gamma: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    r"""The coefficients of the inter-sample formula of Appendix A, eq. (a(t) coupled).

    .. math::

        \alpha(\tau) = e^{-\tau/\gamma},\quad
        \beta(\tau) = \tfrac{\tau}{\gamma} e^{-\tau/\gamma},\quad
        1-\alpha(\tau)-\beta(\tau),

    so that :math:`a_d(t_k+\tau) = \alpha(\tau)a_d(t_k) + \beta(\tau)\eta(t_k)
    + (1-\alpha(\tau)-\beta(\tau))u_k`.  The third coefficient,
    :math:`1 - e^{-r}(1+r)` with :math:`r = \tau/\gamma`, is the regularised
    lower incomplete gamma function :math:`P(2, r)`
    (``scipy.special.gammainc(2, r)``), which keeps full relative accuracy
    for small :math:`r` where the difference of the two terms would not.

    Parameters
    ----------
    tau : float or (n,) array_like
        Time since the last sample, ``0 <= tau``.
    gamma : float
        Filter time constant, ``gamma > 0``.

    Returns
    -------
    alpha, beta, one_minus : ndarray
        Arrays of the shape of ``tau``.
    """
    r = np.asarray(tau, dtype=np.float64) / gamma
    alpha, beta, _, one_minus = _coefficients(r)
    return alpha, beta, one_minus


@dataclass(frozen=True, eq=False)
class OuterLoopModel:
    r"""The outer-loop error model of the cascade, eq. (Main outerloop dynamics).

    Parameters
    ----------
    drag : (3,) array_like or (3, 3) diagonal array_like
        Mass-normalised rotor-drag coefficients :math:`d_x, d_y, d_z > 0`
        [1/s].  (The paper prints their unit as kg/s; being mass-normalised
        they are in 1/s.)
    gamma : float
        Time constant :math:`\gamma > 0` [s] of the two first-order filters
        that make :math:`a_d` twice differentiable.
    h : float
        Sampling period :math:`h > 0` [s] of the MPC.

    Attributes
    ----------
    A, B : ndarray, (12, 12) and (12, 3)
        The continuous-time matrices.
    A_d, B_d : ndarray, (12, 12) and (12, 3)
        The exact zero-order-hold discretisation (eq. DT system dynamics).
    alpha, beta : float
        :math:`e^{-h/\gamma}` and :math:`(h/\gamma)e^{-h/\gamma}`.
    coefficients : FilterCoefficients
        :math:`(\alpha, \beta, 1-\alpha, 1-\alpha-\beta)`
        (:func:`discrete_coefficients`).

    Examples
    --------
    >>> import numpy as np
    >>> m = OuterLoopModel(drag=[0.26, 0.28, 0.42], gamma=0.1, h=0.05)
    >>> bool(np.allclose(m.A_d[6:9, 6:9], m.alpha * np.eye(3)))
    True
    """

    drag: FloatArray
    gamma: float
    h: float
    A: FloatArray = field(init=False, repr=False)
    B: FloatArray = field(init=False, repr=False)
    A_d: FloatArray = field(init=False, repr=False)
    B_d: FloatArray = field(init=False, repr=False)
    alpha: float = field(init=False)
    beta: float = field(init=False)
    coefficients: FilterCoefficients = field(init=False, repr=False)

    def __post_init__(self) -> None:
        drag = as_drag(self.drag)
        gamma = as_scalar("gamma", self.gamma, positive=True, fix="gamma is the filter time constant in seconds.")
        h = as_scalar("h", self.h, positive=True, fix="h is the sampling period in seconds.")

        n, m = STATE_DIM, INPUT_DIM
        eye = np.eye(3)
        A = np.zeros((n, n))
        A[0:3, 3:6] = eye
        A[3:6, 3:6] = -np.diag(drag)
        A[3:6, 6:9] = eye
        A[6:9, 6:9] = -eye / gamma
        A[6:9, 9:12] = eye / gamma
        A[9:12, 9:12] = -eye / gamma
        B = np.zeros((n, m))
        B[9:12, :] = eye / gamma

        aug = np.zeros((n + m, n + m))
        aug[:n, :n] = A * h
        aug[:n, n:] = B * h
        phi = scipy.linalg.expm(aug)
        A_d = phi[:n, :n].copy()
        B_d = phi[:n, n:].copy()
        for arr in (A, B, A_d, B_d):
            arr.setflags(write=False)

        coeff = discrete_coefficients(h / gamma)
        set_ = object.__setattr__
        set_(self, "drag", drag)
        set_(self, "gamma", gamma)
        set_(self, "h", h)
        set_(self, "A", A)
        set_(self, "B", B)
        set_(self, "A_d", A_d)
        set_(self, "B_d", B_d)
        set_(self, "alpha", coeff.alpha)
        set_(self, "beta", coeff.beta)
        set_(self, "coefficients", coeff)

    @property
    def h_over_gamma(self) -> float:
        """The ratio :math:`h/\\gamma` that fixes :math:`\\alpha` and :math:`\\beta`."""
        return self.h / self.gamma

    @property
    def one_minus_alpha(self) -> float:
        r""":math:`1-\alpha`, computed without cancellation."""
        return self.coefficients.one_minus_alpha

    @property
    def one_minus_alpha_beta(self) -> float:
        r""":math:`1-\alpha-\beta`, computed without cancellation."""
        return self.coefficients.one_minus_alpha_beta

    def step(self, x: Any, u: Any) -> FloatArray:
        """One sample of eq. (DT system dynamics): ``A_d @ x + B_d @ u``.

        Parameters
        ----------
        x : (12,) array_like
            State in block order.
        u : (3,) array_like
            Input held over the sample.
        """
        x = as_float_array("x", x, (STATE_DIM,))
        u = as_float_array("u", u, (INPUT_DIM,))
        return self.A_d @ x + self.B_d @ u

    def acceleration_between_samples(
        self, a_d: Any, eta: Any, u: Any, tau: Any
    ) -> FloatArray:
        r"""The exact :math:`a_d(t_k+\tau)` between samples, eq. (a(t) coupled) of Appendix A.

        Parameters
        ----------
        a_d, eta, u : (3,) array_like
            :math:`a_d(t_k)`, :math:`\eta(t_k)` and the held input :math:`u_k`.
        tau : float or (n,) array_like
            Times since :math:`t_k`, each in ``[0, h]``.

        Returns
        -------
        (n, 3) ndarray
            One row per entry of ``tau``.
        """
        a_d = as_float_array("a_d", a_d, (3,))
        eta = as_float_array("eta", eta, (3,))
        u = as_float_array("u", u, (3,))
        tau = np.atleast_1d(as_float_array("tau", tau))
        if tau.ndim != 1:
            raise DimensionError(f"tau: expected shape (n,) but found {tau.shape}.")
        if np.any(tau < 0) or np.any(tau > self.h * (1 + 1e-12)):
            raise InvalidParameterError(
                f"tau must lie in [0, h] = [0, {self.h}]; got values in "
                f"[{tau.min()}, {tau.max()}]."
            )
        alpha, beta, rest = filter_coefficients(tau, self.gamma)
        return alpha[:, None] * a_d + beta[:, None] * eta + rest[:, None] * u
