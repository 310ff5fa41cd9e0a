r"""Minimum-snap courses through waypoints: the closed-form KKT system of the QP.

:func:`minimum_snap` computes the degree-7 piecewise polynomial of least snap through given
waypoints with given segment durations (open, from rest to rest, or closed and periodic), for
any number of axes (a position, a heading).  :meth:`mpccert.trajectories.PolynomialReference.from_waypoints`
builds the reference from it; the waypoint list itself is checked here (:func:`_as_waypoints`).
The segment durations are checked by :mod:`mpccert._segments`, the polynomial arithmetic lives in
:mod:`mpccert._polynomials`.  ``minimum_snap`` stays importable from :mod:`mpccert.trajectories`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.linalg

from ._polynomials import _falling
from ._segments import _as_durations, _preview
from .errors import InvalidParameterError

__all__ = ["minimum_snap"]

FloatArray = npt.NDArray[np.float64]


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
