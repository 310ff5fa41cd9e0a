"""Polynomials in ascending coefficients, batched over segments and axes (private).

The arithmetic every piecewise-polynomial reference needs, written once: the ``k``-th derivative of
coefficient arrays (:func:`_poly_derivative`), Horner evaluation broadcast over the leading axes
(:func:`_horner`), falling factorials (:func:`_falling`, for the minimum-snap cost and constraint
rows) and the real roots of many polynomials, each on its own segment (:func:`_real_roots_batch`,
companion matrices and Newton steps; used for the exact thrust extrema).

Used by :mod:`mpccert.trajectories` (evaluation, continuity checks, thrust extrema) and
:mod:`mpccert.waypoints` (the minimum-snap KKT system).  Coefficients are in ascending powers of
:math:`\tau = t - t_i` along the last axis.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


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

