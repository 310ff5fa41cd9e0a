r"""The checks of Theorem 3 in floating point, and the two formulas they share with :func:`~mpccert.certificate.certify`.

:func:`theta_bound` (eq. (theta)) and :func:`lambda_value` (eq. (lambda eq))
are the one home of these formulas; ``_evaluate_checks`` recomputes every
float-mode :class:`~mpccert.check.Check` of a certificate from its stored
contents (:meth:`Certificate.verify <mpccert.certificate.Certificate.verify>`
calls it; the rigorous counterpart is
:func:`mpccert.rigorous.rigorous_checks`).  Re-exported by
:mod:`mpccert.certificate`, where these names lived.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .ball import is_ball
from .check import Check
from .constraints import rho_star
from .margin import hgamma_condition
from .stability import controllability, marginal_stability

if TYPE_CHECKING:  # typing only: certificate_result imports this module
    from .certificate_result import Certificate

__all__ = ["theta_bound", "lambda_value"]

FloatArray = npt.NDArray[np.float64]


def _sym_eig(M: FloatArray) -> FloatArray:
    return np.linalg.eigvalsh(0.5 * (M + M.T))


def _is_diagonal(M: FloatArray) -> bool:
    return bool(np.all(M == np.diag(np.diag(M))))


def theta_bound(Q: Any, R: Any, K: Any) -> float:
    r"""The lower bound of :math:`\Theta` in eq. (theta).

    .. math::

        \lambda_{\max}(Q + \kappa^2 A_d^\top M_c B_d R B_d^\top M_c A_d)
        = \lambda_{\max}(Q + K^\top R K).

    The proof uses :math:`\mathrm{sat}(Kx)^\top R\,\mathrm{sat}(Kx) \le
    (Kx)^\top R (Kx)`, which holds for a diagonal :math:`R \succ 0`
    (saturation shrinks each component) but not in general.  For a
    non-diagonal :math:`R` the bound used is
    :math:`\lambda_{\max}(Q + \lambda_{\max}(R) K^\top K)`, which covers it.
    """
    Q = np.asarray(Q, dtype=np.float64)
    R = np.asarray(R, dtype=np.float64)
    K = np.asarray(K, dtype=np.float64)
    if _is_diagonal(R):
        return float(_sym_eig(Q + K.T @ R @ K)[-1])
    return float(_sym_eig(Q + float(_sym_eig(R)[-1]) * K.T @ K)[-1])


def lambda_value(kappa: float, L_u: float, A_d: Any, B_d: Any, M_q: Any, M_c: Any) -> float:
    r"""Eq. (lambda eq): :math:`\lambda = 2\kappa L_u\sigma_{\max}(A_d^\top M_q B_d)/\sqrt{\lambda_{\min}(M_c)}`."""
    A_d, B_d, M_q, M_c = (np.asarray(a, dtype=np.float64) for a in (A_d, B_d, M_q, M_c))
    sigma = float(np.linalg.svd(A_d.T @ M_q @ B_d, compute_uv=False)[0])
    lam_min = float(_sym_eig(M_c)[0])
    if not lam_min > 0:
        return math.nan  # M_c is not positive definite: eq. (lambda eq) is undefined
    return 2.0 * kappa * L_u * sigma / math.sqrt(lam_min)


def _evaluate_checks(c: Certificate) -> tuple[Check, ...]:
    """Every check of the certificate, recomputed from its stored contents."""
    tol = c.tolerances
    A, B = c.A_d, c.B_d
    ms = marginal_stability(A, circle_tol=tol.circle, normality_tol=tol.normality)
    ctr = controllability(A, B, tol=tol.controllability)
    Mc_eig = _sym_eig(c.M_c)
    lyap_c = float(_sym_eig(A.T @ c.M_c @ A - c.M_c)[-1]) / float(Mc_eig[-1])
    G = B.T @ c.M_c @ B
    K_def = -c.kappa * (B.T @ c.M_c @ A)
    k_dev = float(np.linalg.norm(c.K - K_def)) / max(float(np.linalg.norm(K_def)), np.finfo(float).tiny)
    Acl = A + B @ c.K
    cl_radius = float(np.max(np.abs(np.linalg.eigvals(Acl))))
    Mq_eig = _sym_eig(c.M_q)
    mq_res = float(np.linalg.norm(Acl.T @ c.M_q @ Acl - c.M_q + np.eye(A.shape[0]), 2)) / max(1.0, float(Mq_eig[-1]))
    hg = hgamma_condition(c.rho_k, c.model.h_over_gamma)
    rs = rho_star(c.rho_k, c.model.h_over_gamma)
    rel = lambda a, b: abs(a - b) / max(abs(b), np.finfo(float).tiny)  # noqa: E731
    # the gauge of the cube's corner (u_max, u_max, u_max): max_j ||f_j||_1 u_max, or sqrt(3) u_max in the ball
    corner = math.sqrt(3.0) if is_ball(c.polytope) else float(np.max(np.sum(np.abs(c.polytope.rows), axis=1)))
    cube_gauge = c.u_max * corner
    lam_def = lambda_value(c.kappa, c.L_u, A, B, c.M_q, c.M_c)
    th_min = theta_bound(c.Q, c.R, c.K)
    th_name = (
        "Theta >= lambda_max(Q + K' R K)" if _is_diagonal(c.R)
        else "Theta >= lambda_max(Q + lambda_max(R) K' K) (R not diagonal)"
    )
    cmp = Check.compare
    return (
        cmp("spectral radius of A_d <= 1", "footnote 1 (marginal stability)", ms.spectral_radius, "<=", 1.0,
            key="spectral_radius", tolerance=tol.circle),
        cmp("unit-circle eigenvalues of A_d semisimple (departure from semisimple)", "footnote 1 (marginal stability)",
            ms.departure, "<=", 0.0, key="unit_semisimple", tolerance=tol.normality),
        cmp("(A_d, B_d) controllable (PBH margin)", "Theorem 1, Theorem 3", ctr.pbh_margin, ">", 0.0,
            key="controllable", tolerance=-tol.controllability),
        cmp("M_c positive definite (lambda_min)", "eq. (Mc)", float(Mc_eig[0]), ">", 0.0, key="mc_positive_definite"),
        cmp("A_d' M_c A_d - M_c <= 0 (relative lambda_max)", "eq. (Mc)", lyap_c, "<=", 0.0,
            key="mc_lyapunov", tolerance=tol.lyapunov),
        cmp("kappa lambda_max(B_d' M_c B_d) < 1", "eq. (kappa)", c.kappa * float(_sym_eig(G)[-1]), "<", 1.0,
            key="kappa_gain"),
        cmp("K = -kappa B_d' M_c A_d (relative deviation)", "eq. (smallgain)", k_dev, "<=", 0.0,
            key="k_definition", tolerance=tol.definition),
        cmp("A_d + B_d K is Schur (spectral radius)", "eq. (Mq)", cl_radius, "<", 1.0, key="closed_loop_schur"),
        cmp("M_q positive definite (lambda_min)", "eq. (Mq)", float(Mq_eig[0]), ">", 0.0, key="mq_positive_definite"),
        cmp("(A_d+B_d K)' M_q (A_d+B_d K) - M_q = -I (relative residual)", "eq. (Mq)", mq_res, "<=", 0.0,
            key="mq_residual", tolerance=tol.lyapunov),
        cmp("Q positive definite (lambda_min)", "Theorem 3", float(_sym_eig(c.Q)[0]), ">", 0.0, key="q_positive_definite"),
        cmp("R positive definite (lambda_min)", "Theorem 3", float(_sym_eig(c.R)[0]), ">", 0.0, key="r_positive_definite"),
        cmp("reference feasible: min_k rho(k) > 0", "eqs. (R(t)), (R(k))", float(np.min(c.rho_k)), ">", 0.0,
            key="reference_feasible"),
        cmp("h/gamma condition: min_k rho(k+1)/rho(k) > e^{-h/gamma}(1+h/gamma)", "eq. (h/gam cons), Theorem 2",
            hg.min_ratio, ">", hg.bound, key="hgamma"),
        cmp("rho* > 0", "Lemma 4, eq. (R*)", rs.rho_star, ">", 0.0, key="rho_star_positive"),
        cmp("stored rho* equals eq. (R*) (relative deviation)", "Lemma 4, eq. (R star bound)",
            rel(c.bounds.rho_star, rs.rho_star), "<=", 0.0, key="rho_star_definition", tolerance=tol.definition),
        cmp("saturation cube inside U'' (gauge of its vertex / rho*)", "Theorem 3 proof, Lemma 4",
            cube_gauge / rs.rho_star if rs.rho_star > 0 else math.nan, "<=", 1.0,
            key="saturation_cube", tolerance=tol.definition),
        cmp("L_u u_max > 1", "Theorem 3", c.L_u * c.u_max, ">", 1.0, key="lu_umax"),
        cmp("lambda equals eq. (lambda eq) (relative deviation)", "eq. (lambda eq)", rel(c.lam, lam_def), "<=", 0.0,
            key="lambda_definition", tolerance=tol.definition),
        cmp(th_name, "eq. (theta)", c.theta, ">=", th_min, key="theta"),
    )
