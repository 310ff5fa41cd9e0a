r"""The thrust-margin part of the rigorous certificate: Lemma 4 (eq. (R*)) and the h/γ condition on proved bounds of :math:`\rho(j)`.

:func:`rho_star_enclosure` encloses eq. (R*) on the imposed radii
:math:`\underline\rho(j)` and on every sequence between the bounds;
``_hgamma`` proves or refutes eq. (h/gam cons) at every ``k``;
``_check_rho`` validates the bounds.  The O(K+N) sequence arithmetic is in
floats rounded outward (``_down``, ``_up``, ``_iv_mul_pos``,
``_iv_div_pos``, ``_term``), the constants :math:`\alpha, \beta` in Arb
balls.  Re-exported by :mod:`mpccert.rigorous`, where these names lived.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from .arb_linalg import DEFAULT_PRECISION, _flint, _hi, _lo, _precision
from .errors import InvalidParameterError

__all__ = ["rho_star_enclosure"]

FloatArray = npt.NDArray[np.float64]


def _check_rho(lower: Any, upper: Any) -> tuple[FloatArray, FloatArray]:
    lo = np.asarray(lower, dtype=np.float64)
    hi = np.asarray(upper, dtype=np.float64)
    if lo.ndim != 1 or lo.shape != hi.shape or lo.size < 2:
        raise InvalidParameterError(
            f"rho_lower and rho_upper must be 1-D arrays of the same length >= 2; got shapes {lo.shape} and {hi.shape}."
        )
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise InvalidParameterError("rho_lower and rho_upper must be finite.")
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        j = int(bad[0])
        raise InvalidParameterError(
            f"rho_lower must not exceed rho_upper; at j = {j}: {lo[j]!r} > {hi[j]!r}."
        )
    return lo, hi


def _coefficient_balls(h_over_gamma_num: Any) -> tuple[Any, Any, Any, Any]:
    """(alpha, alpha + beta, 1 - alpha, 1 - alpha - beta) as balls for the exact r = h/gamma."""
    r = h_over_gamma_num
    alpha = (-r).exp()
    ab = alpha * (1 + r)
    return alpha, ab, -((-r).expm1()), 1 - ab


def _r_ball(model_h: float, model_gamma: float) -> Any:
    arb = _flint().arb
    return arb(float(model_h)) / arb(float(model_gamma))


# Vectorised interval arithmetic on float arrays.  Every IEEE operation in
# round-to-nearest is within half an ulp of the exact result on its float
# operands, so stepping each result one ulp outward (np.nextafter) encloses
# it.  Used for the O(K+N) sequence computations, where a Python loop over
# Arb balls would cost seconds for an hour-long run.
def _down(x: FloatArray) -> FloatArray:
    return np.nextafter(x, -np.inf)


def _up(x: FloatArray) -> FloatArray:
    return np.nextafter(x, np.inf)


def _iv_mul_pos(c_lo: float, c_hi: float, x_lo: FloatArray, x_hi: FloatArray) -> tuple[FloatArray, FloatArray]:
    """[c_lo, c_hi] * [x_lo, x_hi] for 0 < c_lo <= c_hi, outward."""
    cands = (c_lo * x_lo, c_lo * x_hi, c_hi * x_lo, c_hi * x_hi)
    return _down(np.minimum.reduce(cands)), _up(np.maximum.reduce(cands))


def _iv_div_pos(x_lo: FloatArray, x_hi: FloatArray, d_lo: Any, d_hi: Any) -> tuple[FloatArray, FloatArray]:
    """[x_lo, x_hi] / [d_lo, d_hi] for 0 < d_lo <= d_hi (scalars or arrays), outward."""
    cands = (x_lo / d_lo, x_lo / d_hi, x_hi / d_lo, x_hi / d_hi)
    return _down(np.minimum.reduce(cands)), _up(np.maximum.reduce(cands))


def _term(nxt_lo: FloatArray, nxt_hi: FloatArray, cur_lo: FloatArray, cur_hi: FloatArray,
          q: tuple[float, float], d: tuple[float, float]) -> tuple[FloatArray, FloatArray]:
    """Enclosure of (rho(k+1) - q rho(k)) / d for rho(k+1) in [nxt], rho(k) in [cur], q and d positive intervals."""
    p_lo, p_hi = _iv_mul_pos(q[0], q[1], cur_lo, cur_hi)
    n_lo, n_hi = _down(nxt_lo - p_hi), _up(nxt_hi - p_lo)
    return _iv_div_pos(n_lo, n_hi, d[0], d[1])


def _constants(h: float, gamma: float, prec: int) -> dict[str, tuple[float, float]]:
    """alpha, alpha + beta, 1 - alpha, 1 - alpha - beta (the last two positive) as float intervals."""
    with _precision(prec):
        alpha, ab, one_a, one_ab = _coefficient_balls(_r_ball(h, gamma))
        return {k: (_lo(v), _hi(v)) for k, v in
                (("alpha", alpha), ("ab", ab), ("one_a", one_a), ("one_ab", one_ab))}


def rho_star_enclosure(
    rho_lower: Any, rho_upper: Any, h: float, gamma: float, *, prec: int = DEFAULT_PRECISION
) -> dict[str, tuple[float, float]]:
    r"""Lemma 4, eq. (R*), rigorously: on the imposed radii and on the true :math:`\rho(j)`.

    Parameters
    ----------
    rho_lower, rho_upper : (n,) array_like
        Proved bounds :math:`\underline\rho(j) \le \rho(j) \le \bar\rho(j)`.
    h, gamma : float
        Sampling period and filter time constant (the exact reals of these floats).
    prec : int, optional
        Precision [bits] of the enclosures of :math:`\alpha, \beta`; the
        sequence arithmetic is in floats rounded outward.

    Returns
    -------
    dict
        ``"imposed"``: enclosure of eq. (R*) evaluated on
        :math:`\underline\rho`; ``"true"``: enclosure of eq. (R*) on every
        sequence between the bounds (in particular the true one); and the
        three terms of eq. (R star bound) on :math:`\underline\rho`
        (``"tilde"``, ``"bar"``, ``"min"``).
    """
    lo, hi = _check_rho(rho_lower, rho_upper)
    c = _constants(h, gamma, prec)
    L1, L0, U1, U0 = lo[1:], lo[:-1], hi[1:], hi[:-1]
    # imposed: the sequence rho_lower itself (point values)
    t_lo, t_hi = _term(L1, L1, L0, L0, c["ab"], c["one_ab"])
    b_lo, b_hi = _term(L1, L1, L0, L0, c["alpha"], c["one_a"])
    tilde = (float(t_lo.min()), float(t_hi.min()))
    bar = (float(b_lo.min()), float(b_hi.min()))
    mn = (float(lo.min()), float(lo.min()))
    imposed = (min(tilde[0], bar[0], mn[0]), min(tilde[1], bar[1], mn[1]))
    # true: any sequence between the bounds
    tt_lo, tt_hi = _term(L1, U1, L0, U0, c["ab"], c["one_ab"])
    bt_lo, bt_hi = _term(L1, U1, L0, U0, c["alpha"], c["one_a"])
    true = (min(float(tt_lo.min()), float(bt_lo.min()), float(lo.min())),
            min(float(tt_hi.min()), float(bt_hi.min()), float(hi.min())))
    return {"imposed": imposed, "true": true, "tilde": tilde, "bar": bar, "min": mn}


def _hgamma(lo: FloatArray, hi: FloatArray, h: float, gamma: float, prec: int = DEFAULT_PRECISION) -> dict[str, Any]:
    """Eq. (h/gam cons) at every k on the enclosure [lo, hi] of rho."""
    with _precision(prec):
        cb = (-_r_ball(h, gamma)).exp() * (1 + _r_ball(h, gamma))
        c = (_lo(cb), _hi(cb))
    L1, L0, U1, U0 = lo[1:], lo[:-1], hi[1:], hi[:-1]
    # proved at k: lower(k+1) > c upper(k); refuted: upper(k+1) < c lower(k)
    prove_lo = _down(L1 - _up(np.maximum(c[0] * U0, c[1] * U0)))
    refute_hi = _up(U1 - _down(np.minimum(c[0] * L0, c[1] * L0)))
    proved = prove_lo > 0
    refuted = ~proved & (refute_hi < 0)
    undecided = ~proved & ~refuted
    # the ratio rho(k+1)/rho(k) - c, where rho(k) > 0 is proved
    pos = L0 > 0
    r_lo = np.full(L0.shape, -np.inf)
    r_hi = np.full(L0.shape, np.inf)
    if np.any(pos):
        q_lo, q_hi = _iv_div_pos(L1[pos], U1[pos], L0[pos], U0[pos])
        r_lo[pos] = _down(q_lo - c[1])
        r_hi[pos] = _up(q_hi - c[0])
    return {
        "margin": (float(r_lo.min()), float(r_hi.min())),
        "bound": c,
        "undecided": tuple(int(k) for k in np.flatnonzero(undecided)),
        "refuted": tuple(int(k) for k in np.flatnonzero(refuted)),
    }
