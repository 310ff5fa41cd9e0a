r"""Marginal stability, controllability, and the matrices of Theorem 1.

Everything here is for a discrete-time pair :math:`(A, B)`; for the outer
loop these are :math:`(A_d, B_d)` of :class:`~mpccert.model.OuterLoopModel`.

* :func:`marginal_stability` -- every eigenvalue in the closed unit disk and
  every unit-circle eigenvalue semisimple (footnote 1 of the paper; the paper
  says "simple", but the outer loop has the *triple* eigenvalue 1 of the
  three position integrators, which is semisimple, not simple).
* :func:`controllability` -- the PBH test at every eigenvalue, with the
  Kalman rank (python-control) as a cross-check.
* :func:`lyapunov_mc`, :func:`sdp_mc` -- two constructions of
  :math:`M_c \succ 0` with :math:`A^\top M_c A - M_c \preceq 0` (eq. Mc).
* :func:`small_gain` -- :math:`\kappa` (eq. kappa), :math:`K` (eq. smallgain)
  and :math:`M_q` (eq. Mq).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
import scipy.linalg

from ._validation import as_float_array, as_scalar
from .errors import (
    DimensionError,
    InvalidParameterError,
    NotMarginallyStableError,
    SolverError,
    UncontrollableError,
)

__all__ = [
    "MarginalStability",
    "Controllability",
    "McResult",
    "SmallGain",
    "marginal_stability",
    "controllability",
    "unit_circle_split",
    "lyapunov_mc",
    "sdp_mc",
    "compute_mc",
    "small_gain",
    "DEFAULT_CIRCLE_TOL",
    "DEFAULT_NORMALITY_TOL",
]

FloatArray = npt.NDArray[np.float64]
ComplexArray = npt.NDArray[np.complex128]

DEFAULT_CIRCLE_TOL = 1e-6
"""Eigenvalues with ``| |z| - 1 | <= circle_tol`` count as on the unit circle.

A Jordan block of size m on the unit circle is computed as m eigenvalues
spread by about ``eps**(1/m) * ||A||`` (1.5e-8 for m = 2): the default groups a
size-2 block on the circle, so that its defect is *seen* rather than mistaken
for two eigenvalues of modulus slightly above and below one.  It is far below
any strictly stable eigenvalue of a physical design (``1 - e^{-h/gamma}``
is 0.39 for the paper's model).
"""

DEFAULT_NORMALITY_TOL = 1e-8
"""Largest relative departure from a scalar block of a unit-circle cluster.

For an exactly semisimple cluster the departure is round-off (about 1e-15);
for a Jordan block it is of the order of the coupling divided by ``||A||``.
"""


def _as_square(name: str, value: Any) -> FloatArray:
    arr = as_float_array(name, value)
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
        raise DimensionError(f"{name}: expected a square matrix (n, n) but found {arr.shape}.")
    return arr


def _as_pair(A: Any, B: Any) -> tuple[FloatArray, FloatArray]:
    A = _as_square("A", A)
    n = A.shape[0]
    B = as_float_array("B", B)
    if B.ndim == 1:
        B = B[:, None]
    if B.ndim != 2 or B.shape[0] != n:
        raise DimensionError(f"B: expected shape ({n}, m) but found {B.shape}.")
    return A, B


# --------------------------------------------------------------------------
# marginal stability
# --------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class MarginalStability:
    """The outcome of :func:`marginal_stability`.

    Attributes
    ----------
    holds : bool
        Every eigenvalue has modulus at most ``1 + circle_tol`` and every
        unit-circle cluster is semisimple.
    spectral_radius : float
        :math:`\\max_i |\\lambda_i(A)|`.
    eigenvalues : (n,) complex ndarray
    n_on_circle : int
        Number of eigenvalues within ``circle_tol`` of the unit circle.
    departure : float
        The largest relative departure from a scalar block over the
        unit-circle clusters (0 when there are none): ``||N||_F / ||A||_2``
        where ``N`` is the strictly upper part of the cluster's Schur block.
    circle_tol, normality_tol : float
        The tolerances used.
    reason : str
        Why it does not hold ("" when it holds).
    """

    holds: bool
    spectral_radius: float
    eigenvalues: ComplexArray
    n_on_circle: int
    departure: float
    circle_tol: float
    normality_tol: float
    reason: str


def _clusters(values: ComplexArray, tol: float) -> list[ComplexArray]:
    """Single-linkage clusters of complex numbers at distance ``<= tol``."""
    remaining = list(values)
    out: list[ComplexArray] = []
    while remaining:
        group = [remaining.pop(0)]
        grew = True
        while grew:
            grew = False
            for z in list(remaining):
                if min(abs(z - w) for w in group) <= tol:
                    group.append(z)
                    remaining.remove(z)
                    grew = True
        out.append(np.array(group))
    return out


def marginal_stability(
    A: Any,
    *,
    circle_tol: float = DEFAULT_CIRCLE_TOL,
    normality_tol: float = DEFAULT_NORMALITY_TOL,
) -> MarginalStability:
    r"""Decide whether :math:`x^+ = Ax` is marginally stable.

    Marginally stable: every eigenvalue in the closed unit disk, and every
    eigenvalue on the unit circle semisimple (its Jordan blocks of size one).

    The decision for a unit-circle eigenvalue does not rest on a numerical
    rank.  The unit-circle eigenvalues are grouped into clusters; for a
    cluster around :math:`\mu` a complex Schur form of :math:`A` is ordered so
    that the cluster comes first, giving an upper-triangular block
    :math:`\mu I + N` that is unitarily similar to the restriction of
    :math:`A` to the cluster's invariant subspace.  The restriction is
    semisimple with the single eigenvalue :math:`\mu` exactly when it *is*
    :math:`\mu I`, i.e. when :math:`N = 0`; the test is
    :math:`\|N\|_F \le \text{normality\_tol}\,\|A\|_2`.  A defective
    eigenvalue strictly inside the disk (for the outer loop,
    :math:`e^{-h/\gamma}`, a 2x2 Jordan block per axis) is never tested and
    so never rejected.

    Parameters
    ----------
    A : (n, n) array_like
    circle_tol : float, optional
        See :data:`DEFAULT_CIRCLE_TOL`.
    normality_tol : float, optional
        See :data:`DEFAULT_NORMALITY_TOL`.

    Returns
    -------
    MarginalStability

    Examples
    --------
    >>> marginal_stability([[1.0, 0.0], [0.0, 0.5]]).holds
    True
    >>> marginal_stability([[1.0, 1.0], [0.0, 1.0]]).holds   # Jordan block at 1
    False
    """
    A = _as_square("A", A)
    circle_tol = as_scalar("circle_tol", circle_tol, positive=True)
    normality_tol = as_scalar("normality_tol", normality_tol, positive=True)
    eig = np.linalg.eigvals(A).astype(np.complex128)
    moduli = np.abs(eig)
    rho = float(moduli.max()) if eig.size else 0.0
    on = np.abs(moduli - 1.0) <= circle_tol
    n_on = int(on.sum())
    if rho > 1.0 + circle_tol:
        worst = eig[int(np.argmax(moduli))]
        return MarginalStability(
            False, rho, eig, n_on, 0.0, circle_tol, normality_tol,
            f"eigenvalue {worst:.6g} has modulus {rho:.9g} > 1: the system is unstable",
        )
    norm_a = max(float(np.linalg.norm(A, 2)), 1.0)
    departure = 0.0
    worst_mu: complex | None = None
    if n_on:
        T, Z = scipy.linalg.schur(A.astype(np.complex128), output="complex")
        for cluster in _clusters(eig[on], 2.0 * circle_tol):
            mu = complex(cluster.mean())
            radius = float(np.max(np.abs(cluster - mu))) + circle_tol
            Tc, _, sdim = scipy.linalg.schur(
                T, output="complex", sort=lambda z, mu=mu, r=radius: abs(z - mu) <= r
            )
            block = Tc[:sdim, :sdim]
            dep = float(np.linalg.norm(np.triu(block, 1))) / norm_a
            if dep > departure:
                departure, worst_mu = dep, mu
    holds = departure <= normality_tol
    reason = "" if holds else (
        f"the unit-circle eigenvalue {worst_mu:.6g} is not semisimple (a Jordan block): "
        f"relative departure {departure:.3g} > normality_tol = {normality_tol:g}"
    )
    return MarginalStability(holds, rho, eig, n_on, departure, circle_tol, normality_tol, reason)


# --------------------------------------------------------------------------
# controllability
# --------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Controllability:
    r"""The outcome of :func:`controllability`.

    Attributes
    ----------
    holds : bool
        The PBH margin exceeds ``tol``.
    pbh_margin : float
        :math:`\min_{\lambda\in\sigma(A)} \sigma_{\min}([A-\lambda I,\ B]) / \|[A\ B]\|_2`.
    worst_eigenvalue : complex
        The eigenvalue at which the minimum is attained.
    kalman_rank : int
        ``numpy.linalg.matrix_rank`` of the Kalman matrix :math:`[B, AB, \dots, A^{n-1}B]`
        (default tolerance); a cross-check only, since the controllability
        matrix of a finely sampled system is badly conditioned.
    n : int
        The state dimension.
    tol : float
    """

    holds: bool
    pbh_margin: float
    worst_eigenvalue: complex
    kalman_rank: int
    n: int
    tol: float


def controllability(A: Any, B: Any, *, tol: float = 1e-10) -> Controllability:
    r"""The Popov-Belevitch-Hautus test of controllability of :math:`(A, B)`.

    :math:`(A, B)` is controllable iff :math:`[A-\lambda I,\ B]` has full row
    rank at every eigenvalue :math:`\lambda` of :math:`A`.  The margin is the
    smallest singular value of that matrix over the eigenvalues, relative to
    :math:`\|[A\ B]\|_2`: the size of the smallest relative perturbation
    that would make the pair uncontrollable at that eigenvalue.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    tol : float, optional
        The pair counts as controllable when ``pbh_margin > tol``.

    Returns
    -------
    Controllability

    Examples
    --------
    >>> controllability([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]]).holds
    True
    >>> controllability([[1.0, 0.0], [0.0, 0.5]], [[0.0], [1.0]]).holds
    False
    """
    A, B = _as_pair(A, B)
    tol = as_scalar("tol", tol, positive=True)
    n = A.shape[0]
    scale = max(float(np.linalg.norm(np.hstack([A, B]), 2)), np.finfo(float).tiny)
    margin = np.inf
    worst = 0j
    for lam in np.linalg.eigvals(A):
        M = np.hstack([A - lam * np.eye(n), B.astype(np.complex128)])
        s = float(np.linalg.svd(M, compute_uv=False)[-1]) / scale
        if s < margin:
            margin, worst = s, complex(lam)
    # Kalman cross-check, [B, AB, ..., A^{n-1}B] built here: importing python-control for it
    # cost about 5 s per process (scipy.signal), more than the whole certificate.
    blocks = [B]
    for _ in range(n - 1):
        blocks.append(A @ blocks[-1])
    rank = int(np.linalg.matrix_rank(np.hstack(blocks)))
    return Controllability(bool(margin > tol), float(margin), worst, rank, n, tol)


# --------------------------------------------------------------------------
# M_c, eq. (Mc)
# --------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class McResult:
    r"""A matrix :math:`M_c \succ 0` with :math:`A^\top M_c A - M_c \preceq 0` (eq. Mc).

    Attributes
    ----------
    M_c : (n, n) ndarray
        Scaled so that :math:`\lambda_{\min}(M_c) = 1` (the certificate is
        invariant to the scale of :math:`M_c`).
    method : {"lyapunov", "sdp"}
    residual : float
        :math:`\lambda_{\max}(A^\top M_c A - M_c) / \lambda_{\max}(M_c)`,
        which should be :math:`\le 0` up to round-off.
    condition_number : float
        :math:`\lambda_{\max}(M_c) / \lambda_{\min}(M_c)`.
    status : str
        The SDP solver status, or ``"optimal"`` for the Lyapunov construction.
    solve_s : float
        Wall time [s].
    """

    M_c: FloatArray
    method: str
    residual: float
    condition_number: float
    status: str
    solve_s: float


def _finish_mc(A: FloatArray, M: FloatArray, method: str, status: str, t0: float) -> McResult:
    M = 0.5 * (M + M.T)
    w = np.linalg.eigvalsh(M)
    if not w[0] > 0:
        raise SolverError(
            f"the {method} construction of M_c gave a matrix that is not positive "
            f"definite (smallest eigenvalue {w[0]:.3g})."
        )
    M = M / w[0]
    M.setflags(write=False)
    lyap = A.T @ M @ A - M
    res = float(np.linalg.eigvalsh(0.5 * (lyap + lyap.T))[-1]) / float(w[-1] / w[0])
    return McResult(M, method, res, float(w[-1] / w[0]), status, time.perf_counter() - t0)


def unit_circle_split(
    A: Any, *, circle_tol: float = DEFAULT_CIRCLE_TOL
) -> tuple[FloatArray, int]:
    r"""A real similarity that block-diagonalises :math:`A` into its unit-circle and stable parts.

    An ordered real Schur form :math:`A = U\begin{bmatrix}T_{11} & T_{12}\\ 0 &
    T_{22}\end{bmatrix}U^\top` puts the eigenvalues of modulus
    :math:`\ge 1-\text{circle\_tol}` in :math:`T_{11}`; the Sylvester equation
    :math:`T_{11}X - XT_{22} = -T_{12}` removes the coupling, so that with
    :math:`S = U\begin{bmatrix}I & X\\0 & I\end{bmatrix}`,
    :math:`S^{-1}AS = \mathrm{diag}(T_{11}, T_{22})`.

    Returns
    -------
    S : (n, n) ndarray
    r : int
        The size of the unit-circle block :math:`T_{11}`.
    """
    A = _as_square("A", A)
    limit = 1.0 - circle_tol
    T, U, r = scipy.linalg.schur(
        A, output="real", sort=lambda re, im: np.hypot(re, im) >= limit
    )
    n = A.shape[0]
    X = np.zeros((r, n - r))
    if 0 < r < n:
        X = scipy.linalg.solve_sylvester(T[:r, :r], -T[r:, r:], -T[:r, r:])
    Y = np.eye(n)
    Y[:r, r:] = X
    return U @ Y, int(r)


def _cluster_basis(C: ComplexArray, circle_tol: float) -> ComplexArray:
    """W with W^{-1} C W block diagonal, one block per eigenvalue cluster of upper-triangular C."""
    k_total = C.shape[0]
    clusters = _clusters(np.diag(C), 2.0 * circle_tol)
    if len(clusters) <= 1:
        return np.eye(k_total, dtype=np.complex128)
    mu = complex(clusters[0].mean())
    radius = float(np.max(np.abs(clusters[0] - mu))) + circle_tol
    Cs, Q, k = scipy.linalg.schur(
        C, output="complex", sort=lambda z: abs(z - mu) <= radius
    )
    X = scipy.linalg.solve_sylvester(Cs[:k, :k], -Cs[k:, k:], -Cs[:k, k:])
    Y = np.eye(k_total, dtype=np.complex128)
    Y[:k, k:] = X
    rest = np.eye(k_total, dtype=np.complex128)
    rest[k:, k:] = _cluster_basis(Cs[k:, k:], circle_tol)
    return Q @ Y @ rest


def _unit_circle_gramian(T11: FloatArray, circle_tol: float) -> FloatArray:
    r""":math:`P \succ 0` with :math:`T_{11}^\top P T_{11} = P`, for a semisimple unit-circle block.

    In a basis :math:`W` that block-diagonalises :math:`T_{11}` by eigenvalue
    cluster, each block is :math:`\mu I` (semisimple, :math:`|\mu| = 1`), so
    :math:`P = I` there; back in the original basis
    :math:`P = \mathrm{Re}(W^{-H}W^{-1})` (the real part of a Hermitian
    solution is a solution, because :math:`T_{11}` is real).
    """
    if T11.shape[0] == 0:
        return np.zeros((0, 0))
    C, Z = scipy.linalg.schur(T11.astype(np.complex128), output="complex")
    W = Z @ _cluster_basis(C, circle_tol)
    Winv = np.linalg.inv(W)
    P = (Winv.conj().T @ Winv).real
    return 0.5 * (P + P.T)


def lyapunov_mc(
    A: Any, *, circle_tol: float = DEFAULT_CIRCLE_TOL, normality_tol: float = DEFAULT_NORMALITY_TOL
) -> McResult:
    r""":math:`M_c` from Lyapunov equations on the split spectrum (method (a)).

    ``scipy.linalg.solve_discrete_lyapunov`` alone cannot produce
    :math:`M_c`: :math:`A_d` has the eigenvalue 1, so
    :math:`A^\top M A - M = -I` has no solution.  Instead, with the real
    similarity :math:`S` of :func:`unit_circle_split`,
    :math:`S^{-1}AS = \mathrm{diag}(T_{11}, T_{22})`:

    * on the unit-circle block, :math:`P_1 \succ 0` with
      :math:`T_{11}^\top P_1 T_{11} = P_1` (exists because the block is
      semisimple; :math:`P_1 = I` when :math:`T_{11} = I`);
    * on the strictly stable block, the discrete Lyapunov equation
      :math:`T_{22}^\top P_2 T_{22} - P_2 = -I`;

    and :math:`M_c = S^{-\top}\mathrm{diag}(P_1, P_2)S^{-1}`, so that
    :math:`A^\top M_c A - M_c = -S^{-\top}\mathrm{diag}(0, I)S^{-1} \preceq 0`.

    Raises
    ------
    NotMarginallyStableError
        If ``A`` is not marginally stable (then no such :math:`M_c` exists).
    """
    t0 = time.perf_counter()
    A = _as_square("A", A)
    ms = marginal_stability(A, circle_tol=circle_tol, normality_tol=normality_tol)
    if not ms.holds:
        raise NotMarginallyStableError(
            f"M_c with A^T M_c A - M_c <= 0 exists only for a marginally stable A; {ms.reason}."
        )
    S, r = unit_circle_split(A, circle_tol=circle_tol)
    Sinv = np.linalg.inv(S)
    D = Sinv @ A @ S
    n = A.shape[0]
    P = np.zeros((n, n))
    P[:r, :r] = _unit_circle_gramian(D[:r, :r], circle_tol)
    if r < n:
        T22 = D[r:, r:]
        P[r:, r:] = scipy.linalg.solve_discrete_lyapunov(T22.T, np.eye(n - r))
    M = Sinv.T @ P @ Sinv
    return _finish_mc(A, M, "lyapunov", "optimal", t0)


def sdp_mc(A: Any, *, solver: str = "CLARABEL") -> McResult:
    r""":math:`M_c` of least condition number, by semidefinite programming (method (b)).

    .. math::

        \min_{M, t}\ t \quad\text{s.t.}\quad I \preceq M \preceq tI,\quad
        A^\top M A - M \preceq 0,

    solved with cvxpy and Clarabel.  The constraint :math:`A^\top MA - M
    \preceq 0` is tight on the unit-circle eigenvectors, so the solution
    satisfies it to the solver's accuracy (about 1e-8), not to round-off.

    Raises
    ------
    SolverError
        If the solver does not return an optimal solution.
    """
    import cvxpy as cp

    t0 = time.perf_counter()
    A = _as_square("A", A)
    n = A.shape[0]
    M = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    eye = np.eye(n)
    lyap = A.T @ M @ A - M
    constraints = [M >> eye, t * eye - M >> 0, 0.5 * (lyap + lyap.T) << 0]
    prob = cp.Problem(cp.Minimize(t), constraints)
    try:
        prob.solve(solver=solver)
    except cp.error.SolverError as exc:
        raise SolverError(f"the M_c SDP failed in {solver}: {exc}") from exc
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or M.value is None:
        raise SolverError(
            f"the M_c SDP ended with status {prob.status!r}; is A marginally stable? "
            "Use mc_method='lyapunov' to get a diagnosis."
        )
    return _finish_mc(A, np.asarray(M.value), "sdp", str(prob.status), t0)


def compute_mc(A: Any, method: Literal["lyapunov", "sdp"] = "lyapunov", **options: Any) -> McResult:
    """Dispatch to :func:`lyapunov_mc` or :func:`sdp_mc` by name."""
    if method == "lyapunov":
        return lyapunov_mc(A, **options)
    if method == "sdp":
        return sdp_mc(A, **options)
    raise InvalidParameterError(f"mc_method must be 'lyapunov' or 'sdp'; got {method!r}.")


# --------------------------------------------------------------------------
# small-gain law and M_q, eqs. (kappa), (smallgain), (Mq)
# --------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SmallGain:
    r"""The small-gain law of eq. (smallgain) and the matrix :math:`M_q` of eq. (Mq).

    Attributes
    ----------
    kappa : float
        :math:`\kappa = \text{kappa\_fraction}\cdot\kappa_{\sup}`.
    kappa_sup : float
        :math:`1/\lambda_{\max}(B^\top M_c B)`: eq. (kappa) holds iff
        :math:`0 < \kappa < \kappa_{\sup}`.
    K : (m, n) ndarray
        :math:`-\kappa B^\top M_c A`.
    closed_loop_radius : float
        Spectral radius of :math:`A + BK` (must be < 1 for eq. Mq).
    M_q : (n, n) ndarray
        Solution of :math:`(A+BK)^\top M_q (A+BK) - M_q = -I`.
    """

    kappa: float
    kappa_sup: float
    K: FloatArray
    closed_loop_radius: float
    M_q: FloatArray


def small_gain(A: Any, B: Any, M_c: Any, *, kappa_fraction: float = 0.5) -> SmallGain:
    r"""The small-gain controller :math:`K` and :math:`M_q` (eqs. kappa, smallgain, Mq).

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    M_c : (n, n) array_like
        A matrix satisfying eq. (Mc).
    kappa_fraction : float, optional
        :math:`\kappa/\kappa_{\sup}`, in (0, 1).  Eq. (kappa) is strict, so 1
        is excluded.  The default 0.5 sits in the middle of the admissible
        range.

    Raises
    ------
    UncontrollableError
        If :math:`A + BK` is not Schur (then eq. Mq has no positive definite
        solution); for a controllable, marginally stable pair and a valid
        :math:`M_c` this does not happen.
    DimensionError, InvalidParameterError
        If ``M_c`` is not ``(n, n)`` or not positive definite.
    """
    A, B = _as_pair(A, B)
    M_c = _as_square("M_c", M_c)
    n = A.shape[0]
    if M_c.shape != (n, n):
        raise DimensionError(f"M_c: expected shape ({n}, {n}) but found {M_c.shape}.")
    lam_min = float(np.linalg.eigvalsh(0.5 * (M_c + M_c.T))[0])
    if not lam_min > 0:
        raise InvalidParameterError(
            f"M_c must be positive definite (eq. Mc); its smallest eigenvalue is {lam_min:.6g}."
        )
    frac = as_scalar("kappa_fraction", kappa_fraction, positive=True)
    if not frac < 1:
        raise InvalidParameterError(
            f"kappa_fraction must lie in (0, 1) since eq. (kappa) is strict; got {frac}."
        )
    G = B.T @ M_c @ B
    kappa_sup = 1.0 / float(np.linalg.eigvalsh(0.5 * (G + G.T))[-1])
    kappa = frac * kappa_sup
    K = -kappa * (B.T @ M_c @ A)
    Acl = A + B @ K
    radius = float(np.max(np.abs(np.linalg.eigvals(Acl))))
    if not radius < 1.0:
        raise UncontrollableError(
            f"A + B K is not Schur (spectral radius {radius:.9g}); the pair (A, B) is "
            "probably not controllable, or M_c does not satisfy eq. (Mc)."
        )
    M_q = scipy.linalg.solve_discrete_lyapunov(Acl.T, np.eye(A.shape[0]))
    M_q = 0.5 * (M_q + M_q.T)
    K.setflags(write=False)
    M_q.setflags(write=False)
    return SmallGain(kappa, kappa_sup, K, radius, M_q)
