r"""The exact plant and the matrices of the rigorous certificate: :math:`A_d, B_d` in balls, the structure behind marginal stability, :math:`\hat M_c`, and the proved set-up values of :func:`~mpccert.certificate.certify`.

:func:`plant_enclosure` encloses :math:`A_d, B_d` from the exact
continuous-time generator (``_exact_generator``, rational); ``_structure``
proves the structural facts (:math:`AE_p = 0`, :math:`LA = 0`,
:math:`LE_p = I`, triangular per axis) in exact rational arithmetic;
``_mc_hat`` and :func:`projected_mc` build :math:`\hat M_c`; the values
``certify(..., rigorous=True)`` needs before the checks run are
:func:`theta_min_upper`, :func:`saturation_level` and
:func:`product_upper`.  Re-exported by :mod:`mpccert.rigorous`, where these
names lived.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from .arb_linalg import DEFAULT_PRECISION, _am, _eye, _flint, _fmpq, _hi, _lmax, _lo, _mid, _precision

__all__ = ["plant_enclosure", "projected_mc", "theta_min_upper", "saturation_level", "product_upper"]

FloatArray = npt.NDArray[np.float64]


def _exact_generator(model: Any) -> tuple[Any, Any]:
    """The continuous-time A (12x12) and B (12x3) in exact rationals (``fmpq_mat``)."""
    flint = _flint()
    n, m = 12, 3
    A = flint.fmpq_mat(n, n)
    B = flint.fmpq_mat(n, m)
    inv_g = 1 / _fmpq(model.gamma)
    for i in range(3):
        A[i, 3 + i] = 1
        A[3 + i, 3 + i] = -_fmpq(model.drag[i])
        A[3 + i, 6 + i] = 1
        A[6 + i, 6 + i] = -inv_g
        A[6 + i, 9 + i] = inv_g
        A[9 + i, 9 + i] = -inv_g
        B[9 + i, i] = inv_g
    return A, B


def _exact_left_rows(model: Any) -> Any:
    """L (3x12): per axis w = [1, 1/d, gamma/d, gamma/d] on [p v a_d eta], exact."""
    flint = _flint()
    L = flint.fmpq_mat(3, 12)
    g = _fmpq(model.gamma)
    for i in range(3):
        d = _fmpq(model.drag[i])
        L[i, i] = 1
        L[i, 3 + i] = 1 / d
        L[i, 6 + i] = g / d
        L[i, 9 + i] = g / d
    return L


def _q_to_arb(M: Any) -> Any:
    flint = _flint()
    return flint.arb_mat([[flint.arb(M[i, j]) for j in range(M.ncols())] for i in range(M.nrows())])


def plant_enclosure(model: Any, *, prec: int = DEFAULT_PRECISION) -> tuple[Any, Any]:
    r"""Ball enclosures of :math:`A_d` and :math:`B_d` of an :class:`~mpccert.model.OuterLoopModel`.

    ``arb_mat.exp`` of :math:`\begin{bmatrix}A & B\\0 & 0\end{bmatrix}h`,
    built in ball arithmetic from ``model.h``, ``model.gamma`` and
    ``model.drag`` (the exact reals these floats denote).

    Returns
    -------
    A_d, B_d : flint.arb_mat
        (12, 12) and (12, 3), valid at the precision ``prec``.
    """
    flint = _flint()
    with _precision(prec):
        Aq, Bq = _exact_generator(model)
        aug = flint.arb_mat(15, 15)
        h = flint.arb(float(model.h))
        for i in range(12):
            for j in range(12):
                if Aq[i, j] != 0:
                    aug[i, j] = flint.arb(Aq[i, j]) * h
            for j in range(3):
                if Bq[i, j] != 0:
                    aug[i, 12 + j] = flint.arb(Bq[i, j]) * h
        phi = aug.exp()
        A = flint.arb_mat([[phi[i, j] for j in range(12)] for i in range(12)])
        B = flint.arb_mat([[phi[i, 12 + j] for j in range(3)] for i in range(12)])
    return A, B


def _structure(model: Any) -> tuple[bool, str]:
    """The exact structural facts behind marginal stability (in rational arithmetic)."""
    flint = _flint()
    Aq, _ = _exact_generator(model)
    Lq = _exact_left_rows(model)
    n = 12
    facts = []
    ok = True
    if all(Aq[i, j] == 0 for i in range(n) for j in range(3)):
        facts.append("A E_p = 0")
    else:
        ok = False
    LA = Lq * Aq
    if all(LA[i, j] == 0 for i in range(3) for j in range(n)):
        facts.append("L A = 0")
    else:
        ok = False
    LE = flint.fmpq_mat([[Lq[i, j] for j in range(3)] for i in range(3)])
    if LE == flint.fmpq_mat([[1, 0, 0], [0, 1, 0], [0, 0, 1]]):
        facts.append("L E_p = I")
    else:
        ok = False
    perm = [i + 3 * s for i in range(3) for s in range(4)]  # axis-major [p v a eta]
    tri = all(Aq[perm[i], perm[j]] == 0 for i in range(n) for j in range(i))
    if tri:
        facts.append("A upper triangular per axis")
    else:
        ok = False
    return ok, ", ".join(facts) + " (exact rational arithmetic)"


def theta_min_upper(model: Any, M_c: Any, kappa: float, Q: Any, R: Any, *, prec: int = DEFAULT_PRECISION) -> float:
    r"""A float proved to be :math:`\ge` the bound of eq. (theta) for the exact :math:`\hat K = -\kappa B_d^\top\hat M_cA_d`."""
    flint = _flint()
    arb = flint.arb
    with _precision(prec):
        A, B = plant_enclosure(model, prec=prec)
        Mhat = _mc_hat(model, _am(M_c))[0]
        Khat = -(B.transpose() * Mhat * A) * arb(float(kappa))
        R = np.asarray(R, dtype=np.float64)
        if bool(np.all(R == np.diag(np.diag(R)))):
            T = _am(Q) + Khat.transpose() * _am(R) * Khat
        else:
            T = _am(Q) + Khat.transpose() * Khat * arb(_lmax(_am(R))[1])
        return _lmax(T)[1]


def _mc_hat(model: Any, Mc: Any) -> tuple[Any, Any, Any, Any]:
    """(M_c_hat, E_p, L, P) in balls, for M_c given as a ball matrix."""
    flint = _flint()
    Ep = flint.arb_mat(12, 3)
    for i in range(3):
        Ep[i, i] = 1
    L = _q_to_arb(_exact_left_rows(model))
    P = _eye(12) - Ep * L
    Mhat = L.transpose() * (Ep.transpose() * Mc * Ep) * L + P.transpose() * Mc * P
    return Mhat, Ep, L, P


def projected_mc(model: Any, M_c: Any, *, prec: int = DEFAULT_PRECISION) -> FloatArray:
    r"""The float rounding of :math:`\hat M_c = L^\top(E_p^\top M_cE_p)L + P^\top M_cP`, symmetric and read-only.

    The map :math:`M_c \mapsto \hat M_c` is a projection (:math:`LE_p = I`,
    :math:`PE_p = 0`, :math:`LP = 0`, :math:`P^2 = P`), so the proved matrix of
    the result is the result itself up to round-off: the rigorous certificate
    uses it as the :math:`M_c` of the MPC.  For the Lyapunov construction it
    moves :math:`M_c` by round-off (about 1e-14); for the SDP one by the solver
    accuracy on the unit directions (about 1e-5 on the paper's design).
    """
    with _precision(prec):
        Mhat = _mc_hat(model, _am(M_c))[0]
        m = _mid(Mhat)
    m = 0.5 * (m + m.T)
    m.setflags(write=False)
    return m


def saturation_level(rho_star: float, rows: Any, *, prec: int = DEFAULT_PRECISION) -> float:
    r"""A float :math:`u_{\max} \le \rho^*/\max_j\|f_j\|_1`, proved: the cube :math:`[-u_{\max}, u_{\max}]^3` lies in :math:`\rho^*\mathcal P`."""
    arb = _flint().arb
    with _precision(prec):
        l1 = None
        for row in np.asarray(rows, dtype=np.float64):
            s = arb(0)
            for v in row:
                s += abs(arb(float(v)))
            l1 = s if l1 is None else l1.max(s)
        if not rho_star > 0:  # no valid level; reported by the failing checks
            return float(rho_star) / float(l1.mid()) if math.isfinite(rho_star) else math.nan
        return _lo(arb(float(rho_star)) / l1)


def product_upper(a: float, b: float, *, prec: int = DEFAULT_PRECISION) -> float:
    """The smallest float certainly >= a*b."""
    arb = _flint().arb
    with _precision(prec):
        return _hi(arb(float(a)) * arb(float(b)))
