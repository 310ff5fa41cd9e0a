r"""The condensed MPC and its active-set solver: SQP over the inputs, each QP solved by DAQP.

With the states eliminated, :math:`x_i = \Phi_i x_k + \Gamma_i U`, the MPC of
Theorem 3 is, over the :math:`3N` inputs :math:`U`,

.. math::

    \min_U\ f(U) = U^\top H U + 2 x_k^\top G^\top U + c\,\|y_0 + MU\|^3
    \quad\text{s.t.}\quad -\rho \le C U + D x_k \le \rho,

with :math:`c = \Theta\lambda`, :math:`y_0 = L\Phi_N x_k`, :math:`M = L\Gamma_N`
(:math:`M_c = L^\top L`; the constant :math:`x_k`-only terms of :math:`J` are
dropped).  The rows :math:`C, D` are **not** derived here: they are the
polytope rows of the fast back end's Clarabel data
(:class:`mpccert.mpc._FastProblem`, one-sided rows ``+F`` and ``-F``) with the
states substituted, merged pairwise into two-sided rows.

:class:`ActiveSetSolver` solves it by sequential quadratic programming: at
each outer iteration the cubic term is replaced by its exact second-order
model at the iterate (a fresh Hessian each time; the constraints are linear,
so this is Newton's method with linear constraints), the QP is solved by
DAQP (a dual active-set solver), and a line search on the true objective
(with a round-off allowance) damps the step.  It stops when the KKT residual
of :func:`kkt_residual` at the QP solution, with the QP's multipliers, is
below the tolerance.  Warm start across steps: the previous solution shifted
by one step (last input 0) as the first iterate, and the previous working
set as DAQP's start (not shifted: see ``shift_working_set``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from .layout import INPUT_DIM, STATE_DIM
from .outcomes import SolveAttempt, SolvePath, SolveStatus

FloatArray = npt.NDArray[np.float64]

# DAQP's constraint flags (sense): bit 1 = active, bit 2 = at the lower bound.
_ACTIVE_UPPER = 1
_ACTIVE_LOWER = 3

DAQP_STATUS: dict[int, SolveStatus] = {
    1: SolveStatus.OPTIMAL,
    2: SolveStatus.OPTIMAL,  # soft optimal: only with soft constraints, which the MPC has none of
    -1: SolveStatus.INFEASIBLE,
    -2: SolveStatus.SOLVER_ERROR,  # cycling
    -3: SolveStatus.INFEASIBLE,  # unbounded
    -4: SolveStatus.MAX_ITERATIONS,
    -5: SolveStatus.SOLVER_ERROR,  # non-convex
    -6: SolveStatus.SOLVER_ERROR,  # overdetermined initial working set
}
"""DAQP's exit flags -> :class:`~mpccert.outcomes.SolveStatus` (an unknown flag, or this
module's own -100/-101 for a failed factorisation, is ``SOLVER_ERROR``)."""


DAQP_SETTINGS: dict[str, float] = {"primal_tol": 1e-10}
"""DAQP settings of the QP subproblems (DAQP's defaults otherwise).

``primal_tol`` is DAQP's feasibility tolerance for the rows it leaves out of
its working set (default 1e-6, in the rows' units, m/s^2): at 1e-10 the QP
solution meets every row to 1e-11 of the radius, within the KKT tolerance.
"""


def prediction_matrices(A: FloatArray, B: FloatArray, N: int) -> tuple[FloatArray, FloatArray]:
    """``Phi[i] = A^i`` and ``Gamma[i]`` with ``x_i = Phi[i] x_0 + Gamma[i] U``, ``i = 0..N``."""
    n, m = B.shape
    Phi = np.empty((N + 1, n, n))
    Gamma = np.zeros((N + 1, n, m * N))
    Phi[0] = np.eye(n)
    for i in range(1, N + 1):
        Phi[i] = A @ Phi[i - 1]
        Gamma[i] = A @ Gamma[i - 1]
        Gamma[i][:, m * (i - 1) : m * i] = B
    return Phi, Gamma


class Condensed:
    r"""The MPC condensed to the inputs (objective and rows); see the module docstring.

    Parameters
    ----------
    cert : Certificate
    fast : _FastProblem
        The fast back end's data, whose polytope rows are condensed.
    L : (12, 12) ndarray
        The factor with :math:`M_c = L^\top L` used by ``fast``.
    """

    def __init__(self, cert: Any, fast: Any, L: FloatArray) -> None:
        N, n, m = cert.horizon, STATE_DIM, INPUT_DIM
        nu = m * N
        Phi, Gamma = prediction_matrices(cert.A_d, cert.B_d, N)
        self.N, self.nu = N, nu
        self.Phi, self.Gamma = Phi, Gamma
        H = np.kron(np.eye(N), cert.R)
        G = np.zeros((nu, n))
        for i in range(1, N + 1):
            W = cert.theta * cert.M_q if i == N else cert.Q
            H += Gamma[i].T @ W @ Gamma[i]
            G += Gamma[i].T @ W @ Phi[i]
        self.H = 0.5 * (H + H.T)
        self.G = G
        self.LPhiN = L @ Phi[N]
        self.M = L @ Gamma[N]
        self.MtM = self.M.T @ self.M
        self.c = float(cert.theta * cert.lam)
        Gst = Gamma[1:].reshape(N * n, nu)
        Pst = Phi[1:].reshape(N * n, n)
        self.ball = bool(getattr(fast, "ball", False))
        if self.ball:
            # the fast problem's cones (rho_j, v_j), s = b - A z: v_j = -A[rows] z, condensed to V U + W x0
            heads = np.asarray(fast._lin)
            rows = (heads[:, None] + np.arange(1, 4)).ravel()
            Av = -fast.A[rows].toarray()
            Ax = Av[:, nu : nu + N * n]
            self.ball_V = Av[:, :nu] + Ax @ Gst
            self.ball_W = Ax @ Pst
            # the cones on a_d,1 and eta_1 carry A_d x_k in b (see _FastProblem)
            where = {int(r): q for q, r in enumerate(rows)}
            for r, a_row in zip(np.asarray(fast._x0_rows), np.asarray(fast._x0_map)):
                self.ball_W[where[int(r)]] += a_row
            self.ball_rho_index = np.asarray(fast._rho_index)
            self.C = np.zeros((0, nu))
            self.D = np.zeros((0, n))
            self.plus = self.minus = self.rho_index = np.zeros(0, dtype=np.intp)
            self.rows_per_stage = 0
            return
        # the fast problem's polytope rows, Ain z <= rho[index], z = [U, x_1..x_N, sigma, tau]
        Ain = fast.A[fast._lin].toarray()
        index = np.asarray(fast._rho_index)
        Ax = Ain[:, nu : nu + N * n]
        rowsU = Ain[:, :nu] + Ax @ Gst
        rowsX = Ax @ Pst
        # the rows on a_d,1 and eta_1 carry F A_d x_k in b, not through x_1 (see _FastProblem)
        first = np.asarray(fast._lin_x0_rows) - fast._lin.start
        rowsX[first] += np.asarray(fast._lin_x0_map)
        if np.any(Ain[:, nu + N * n :]):  # pragma: no cover - a construction error
            raise AssertionError("the polytope rows of the fast problem must not involve sigma or tau")
        # rows come in blocks of p: +F then -F; keep the + rows as two-sided rows
        p = cert.polytope.rows.shape[0]
        blocks = np.arange(Ain.shape[0]).reshape(-1, 2, p)
        plus, minus = blocks[:, 0, :].ravel(), blocks[:, 1, :].ravel()
        if not (np.array_equal(rowsU[minus], -rowsU[plus]) and np.array_equal(rowsX[minus], -rowsX[plus])
                and np.array_equal(index[minus], index[plus])):  # pragma: no cover - a construction error
            raise AssertionError("the fast problem's polytope rows must come in (+F, -F) pairs")
        self.plus, self.minus = plus, minus
        self.C = np.ascontiguousarray(rowsU[plus])
        self.D = rowsX[plus]
        self.rho_index = index[plus]
        self.rows_per_stage = Ain.shape[0] // (2 * N)

    # ----------------------------------------------------------------- objective
    def parts(self, x0: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``g = G x0`` and ``y0 = L Phi_N x0``."""
        return self.G @ x0, self.LPhiN @ x0

    def f(self, U: FloatArray, g: FloatArray, y0: FloatArray) -> float:
        """The objective f(U) (J without its x_k-only terms)."""
        y = y0 + self.M @ U
        return float(U @ (self.H @ U) + 2.0 * (g @ U) + self.c * float(np.linalg.norm(y)) ** 3)

    def f_allowance(self, U: FloatArray, g: FloatArray, y0: FloatArray) -> tuple[float, float]:
        """``f(U)`` and the round-off allowance of a line search at U (64 eps times the size of f's terms)."""
        y = y0 + self.M @ U
        q, lin, cub = float(U @ (self.H @ U)), 2.0 * float(g @ U), self.c * float(np.linalg.norm(y)) ** 3
        return q + lin + cub, 64.0 * np.finfo(float).eps * (abs(q) + abs(lin) + cub)

    def gradient_terms(self, U: FloatArray, g: FloatArray, y0: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The three terms of grad f: ``2HU``, ``2g`` and ``3c||y|| M'y``."""
        y = y0 + self.M @ U
        return 2.0 * (self.H @ U), 2.0 * g, 3.0 * self.c * float(np.linalg.norm(y)) * (self.M.T @ y)

    def hessian(self, U: FloatArray, y0: FloatArray) -> FloatArray:
        """The exact Hessian of f at U (the cubic term's second-order model)."""
        y = y0 + self.M @ U
        ny = float(np.linalg.norm(y))
        hess = 2.0 * self.H
        if ny > 0.0:
            My = self.M.T @ y
            hess = hess + 3.0 * self.c * (ny * self.MtM + np.outer(My, My) / ny)
        return hess

    # ----------------------------------------------------------------- constraints
    def strictly_feasible(self, x0: FloatArray, rho: FloatArray, U: FloatArray) -> bool:
        """Whether inputs ``U`` satisfy every constraint strictly (rows, or the ball's cones)."""
        if self.ball:
            v = (self.ball_V @ U + self.ball_W @ x0).reshape(-1, 3)
            return bool(np.all(np.linalg.norm(v, axis=1) < rho[self.ball_rho_index]))
        _, lo, hi = self.bounds(x0, rho)
        v = self.C @ U
        return bool(np.all(v < hi) and np.all(v > lo))

    def bounds(self, x0: FloatArray, rho: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(radius, lower, upper)`` of the two-sided rows: ``lower <= C U <= upper``."""
        r = rho[self.rho_index]
        d = self.D @ x0
        return r, -r - d, r - d

    def stationarity(self, lam: FloatArray | None, terms: tuple[FloatArray, FloatArray, FloatArray]) -> float:
        """The relative stationarity residual of :func:`kkt_residual` from :meth:`gradient_terms`.

        ``lam=None`` means zero multipliers.
        """
        a, b, cub = terms
        total = a + b + cub
        scale = max(float(np.max(np.abs(a))), float(np.max(np.abs(b))), float(np.max(np.abs(cub))))
        if lam is not None:
            Clam = self.C.T @ lam
            total = total + Clam
            scale = max(scale, float(np.max(np.abs(Clam))))
        return float(np.max(np.abs(total))) / max(scale, np.finfo(float).tiny)

    def kkt(self, U: FloatArray, lam: FloatArray, x0: FloatArray, rho: FloatArray,
            terms: tuple[FloatArray, FloatArray, FloatArray] | None = None) -> dict[str, float]:
        """The relative KKT residuals of ``(U, lam)`` (``terms``: :meth:`gradient_terms` at U, if known).

        See :func:`kkt_residual`.
        """
        if terms is None:
            g, y0 = self.parts(x0)
            terms = self.gradient_terms(U, g, y0)
        stationarity = self.stationarity(lam, terms)
        r, lo, hi = self.bounds(x0, rho)
        v = self.C @ U
        feasibility = float(max(0.0, np.max(np.maximum(v - hi, lo - v) / r)))
        lmax = float(np.max(np.abs(lam))) if lam.size else 0.0
        if lmax > 0.0:
            # lam > 0: the upper side is active (slack hi - v); lam < 0: the lower side (slack v - lo)
            slack = np.where(lam > 0, hi - v, v - lo)
            complementarity = float(np.max(np.abs(lam) * np.abs(slack) / r) / lmax)
        else:
            complementarity = 0.0
        return {"stationarity": stationarity, "feasibility": feasibility, "complementarity": complementarity}


def kkt_residual(cond: Condensed, U: FloatArray, lam: FloatArray, x0: FloatArray, rho: FloatArray) -> float:
    r"""The relative KKT residual of inputs ``U`` with multipliers ``lam`` (two-sided rows).

    The largest of

    * stationarity of the **full** objective: :math:`\|\nabla f(U) + C^\top\lambda\|_\infty`
      divided by the largest of the max norms of the terms
      :math:`2HU`, :math:`2Gx_k`, :math:`3c\|y\|M^\top y` and :math:`C^\top\lambda`;
    * primal feasibility: :math:`\max_i (|C_iU + D_ix_k| - \rho_i)_+ / \rho_i`;
    * complementarity: :math:`\max_i |\lambda_i|\, s_i / (\rho_i \|\lambda\|_\infty)`,
      :math:`s_i` the slack of the side the sign of :math:`\lambda_i` makes
      active (:math:`\lambda_i > 0`: upper; :math:`< 0`: lower), so the
      one-sided multipliers :math:`\max(\pm\lambda_i, 0)` are non-negative by
      construction.

    For the ball (second-order cones, no rows) it is NaN: this residual is
    defined for rows only, and the ball's solutions are Clarabel's (or the
    screen's, whose stationarity is checked in the screen).
    """
    if cond.ball:
        return float("nan")
    return max(cond.kkt(U, lam, x0, rho).values())


class ActiveSetSolver:
    """SQP with DAQP QPs on :class:`Condensed`, warm-started across steps.

    Each QP ``min 1/2 V'H_j V + f_j'V, lower <= C V <= upper`` (``H_j`` the
    exact Hessian at the iterate) is handed to DAQP as the least-distance
    problem it solves internally: with ``H_j = R'R`` (Cholesky) and
    ``w = R V + R^{-T} f_j`` it is ``min 1/2 ||w||^2`` subject to
    ``lower + C R^{-1} R^{-T} f_j <= C R^{-1} w <= upper + ...``.  The
    transformation is done here with BLAS and DAQP's workspace is reused
    (``daqp.Model``, identity Hessian, only the rows and bounds updated),
    which is 2-3 times faster than letting DAQP factor each new Hessian.
    The multipliers are the same for both forms (``R'w = H_j V + f_j``).

    Parameters
    ----------
    cond : Condensed
    kkt_tol : float
        Accept a QP solution whose :func:`kkt_residual` is at most this.
    max_iterations : int
        Outer (SQP) iterations before the path gives up.
    daqp_settings : dict, optional
        DAQP settings (default :data:`DAQP_SETTINGS`).
    shift_working_set : bool, optional
        Warm start DAQP from the previous step's working set shifted by one
        stage (True) or as it was (False, the default).  The first iterate
        is the shifted solution either way.  Measured on the paper run (40
        steps, DAQP iterations per constrained step): C-MPC 45.4 shifted
        against 15.5 unshifted, D-MPC 23.4 against 8.0; the answers are the
        same (the working set is only a start).
    """

    def __init__(self, cond: Condensed, kkt_tol: float, max_iterations: int,
                 daqp_settings: dict[str, Any] | None = None, *, shift_working_set: bool = False) -> None:
        import daqp
        from scipy.linalg.blas import dtrmm
        from scipy.linalg.lapack import dpotrf, dtrtri

        self._daqp = daqp
        self._potrf, self._trtri, self._trmm = dpotrf, dtrtri, dtrmm
        self._C_f = np.asfortranarray(cond.C)
        self.cond = cond
        self.kkt_tol = kkt_tol
        self.max_iterations = max_iterations
        self.shift_working_set = shift_working_set
        m, n = cond.C.shape
        self._m, self._n = m, n
        self._eye = np.eye(n)
        self._model = daqp.Model()
        flag = self._model.setup(self._eye, np.zeros(n), np.array(cond.C), np.ones(m), -np.ones(m),
                                 np.zeros(m, dtype=np.int32))
        flag = flag[0] if isinstance(flag, tuple) else flag
        if flag < 0:  # pragma: no cover - DAQP could not set up a 60-variable problem
            raise RuntimeError(f"DAQP setup failed (exit flag {flag})")
        st = self._model.settings
        st.update(DAQP_SETTINGS if daqp_settings is None else daqp_settings)
        self._model.settings = st
        self._primal_tol = float(st["primal_tol"])
        from scipy.linalg import cho_solve

        self._cho_solve = cho_solve
        self._warm: tuple[int, FloatArray, np.ndarray] | None = None
        self.last_lam: FloatArray = np.zeros(m)
        self.last_kkt = math.nan
        self.last_qp_iterations = 0

    def reset(self) -> None:
        """Forget the previous step (the next solve starts cold)."""
        self._warm = None

    def remember(self, k: int, U: FloatArray) -> None:
        """Make ``U`` (solved elsewhere, no row active) the warm start of step ``k + 1``."""
        self._warm = (k, np.array(U, dtype=float), np.zeros(self._m, dtype=np.int32))

    def _start(self, k: int, x0: FloatArray, U_cold: FloatArray | None) -> tuple[FloatArray, np.ndarray, bool]:
        """Initial iterate and working set: the previous step's shifted, else cold."""
        c = self.cond
        if self._warm is not None and self._warm[0] == k - 1:
            _, U, sense = self._warm
            U0 = np.concatenate([U[INPUT_DIM:], np.zeros(INPUT_DIM)])
            if self.shift_working_set:
                s = c.rows_per_stage
                sense0 = np.zeros_like(sense)
                sense0[:-s] = sense[s:]
            else:
                sense0 = sense.copy()
            return U0, sense0, True
        if U_cold is None:
            g, _ = c.parts(x0)
            U_cold = -np.linalg.solve(c.H, g)
        return np.array(U_cold, dtype=float), np.zeros(self._m, dtype=np.int32), False

    def _qp(self, hess: FloatArray, fq: FloatArray, lo: FloatArray, hi: FloatArray,
            sense: np.ndarray) -> tuple[FloatArray | None, FloatArray, int, int]:
        """The QP through its least-distance form; ``(V or None, lam, exit flag, DAQP iterations)``."""
        R, info = self._potrf(hess, lower=0, clean=1)  # hess = R'R, R upper triangular
        if info != 0:  # pragma: no cover - hess >= 2H > 0
            return None, np.zeros(self._m), -100, 0
        Rinv, info = self._trtri(R, lower=0)
        if info != 0:  # pragma: no cover
            return None, np.zeros(self._m), -101, 0
        A = self._trmm(1.0, Rinv, self._C_f, side=1, lower=0)  # C R^{-1}
        v = Rinv.T @ fq
        shift = A @ v
        self._model.update(A=A, bupper=hi + shift, blower=lo + shift, sense=sense)
        w, _, flag, info = self._model.solve()
        lam = np.array(info["lam"], dtype=float)
        if flag != 1:
            return None, lam, int(flag), int(info["iterations"])
        return Rinv @ (np.asarray(w) - v), lam, 1, int(info["iterations"])

    def _qp_fixed(self, hess: FloatArray, fq: FloatArray, lo: FloatArray, hi: FloatArray,
                  sense: np.ndarray) -> tuple[FloatArray, FloatArray] | None:
        """The QP solved on a given working set, or None when that set is not optimal for it.

        The equality-constrained QP of the working set (its rows at the bound
        their flag names) is solved through its Schur complement
        ``S = C_A H^{-1} C_A'``; the result is the QP's solution exactly when
        every multiplier has the sign of its side and every other row holds
        (to DAQP's ``primal_tol``), which is checked.  Otherwise (a changed
        working set, dependent rows) the caller hands the QP to DAQP.
        """
        act = np.flatnonzero(sense)
        if act.size == 0 or act.size >= self._n:
            return None
        R, info = self._potrf(hess, lower=0, clean=1)
        if info != 0:  # pragma: no cover - hess >= 2H > 0
            return None
        Rinv, info = self._trtri(R, lower=0)
        if info != 0:  # pragma: no cover
            return None
        upper = sense[act] == _ACTIVE_UPPER
        b = np.where(upper, hi[act], lo[act])
        A = self.cond.C[act] @ Rinv
        v = Rinv.T @ fq
        S = A @ A.T
        L, info = self._potrf(S, lower=1, clean=1)
        if info != 0:
            return None
        rhs = b + A @ v
        mu = -self._cho_solve((L, True), rhs, check_finite=False)
        if not (np.all(mu[upper] > 0.0) and np.all(mu[~upper] < 0.0)):
            return None
        V = -(Rinv @ (v + A.T @ mu))
        CV = self.cond.C @ V
        tol = self._primal_tol
        if np.any(CV > hi + tol) or np.any(CV < lo - tol):
            return None
        lam = np.zeros(self._m)
        lam[act] = mu
        return V, lam

    def solve(self, x0: FloatArray, rho: FloatArray, k: int, U_cold: FloatArray | None = None
              ) -> tuple[SolveAttempt, FloatArray | None]:
        """Solve step ``(x0, k)``; returns ``(the attempt, U or None)``.

        The attempt's ``raw_status`` is ``"solved"``, ``"daqp_exit_<flag>"``
        (its status from :data:`DAQP_STATUS`) or ``"kkt_above_tol"`` (the
        SQP iteration limit: ``MAX_ITERATIONS``); ``iterations`` counts the
        SQP (outer) iterations and ``warm_start`` says whether the previous
        step's solution was the start.

        On success ``last_lam`` holds the multipliers and ``last_kkt`` the
        residual; the solution and its working set become the next step's
        warm start.  ``U_cold`` is the start when there is no warm start
        (default: the minimiser of the quadratic part).
        """
        c = self.cond
        g, y0 = c.parts(x0)
        r, lo, hi = c.bounds(x0, rho)
        U, sense, warm = self._start(k, x0, U_cold)
        CU = c.C @ U
        feasible = bool(np.all(CU >= lo) and np.all(CU <= hi))
        qp_iters = 0
        self.last_kkt = math.nan
        terms = c.gradient_terms(U, g, y0)
        try_fixed, prev_res = True, math.inf
        for it in range(1, self.max_iterations + 1):
            hess = c.hessian(U, y0)
            grad = terms[0] + terms[1] + terms[2]
            fq = grad - hess @ U
            fixed = self._qp_fixed(hess, fq, lo, hi, sense) if (it > 1 and try_fixed) else None
            used_fixed = fixed is not None
            if fixed is not None:  # the working set of the last QP is still optimal: no DAQP call needed
                V, lam = fixed
                n_qp = 0
            else:
                V, lam, flag, n_qp = self._qp(hess, fq, lo, hi, sense)
            qp_iters += n_qp
            if V is None and np.any(sense):  # a warm working set DAQP could not use: start it cold
                V, lam, flag, n_qp = self._qp(hess, fq, lo, hi, np.zeros_like(sense))
                qp_iters += n_qp
            if V is None:
                self._warm = None
                self.last_qp_iterations = qp_iters
                return SolveAttempt(SolvePath.ACTIVE_SET, DAQP_STATUS.get(flag, SolveStatus.SOLVER_ERROR),
                                    f"daqp_exit_{flag}", it, f"DAQP exit flag {flag} at SQP iteration {it}",
                                    warm_start=warm), None
            sense = np.where(lam > 0, _ACTIVE_UPPER, np.where(lam < 0, _ACTIVE_LOWER, 0)).astype(np.int32)
            terms_V = c.gradient_terms(V, g, y0)
            res = c.stationarity(lam, terms_V)  # cheap; the full residual only when this passes
            if res <= self.kkt_tol:
                res = max(c.kkt(V, lam, x0, rho, terms=terms_V).values())
            if res <= self.kkt_tol:
                self._warm = (k, V, sense)
                self.last_lam, self.last_kkt, self.last_qp_iterations = lam, res, qp_iters
                return SolveAttempt(SolvePath.ACTIVE_SET, SolveStatus.OPTIMAL, "solved", it,
                                    f"{it} SQP iteration{'s' if it > 1 else ''}, {qp_iters} DAQP iterations, "
                                    f"{int(np.count_nonzero(lam))} active rows", warm_start=warm), V
            if used_fixed and res > 1e-3 * prev_res:
                # no quadratic progress on the fixed working set: its Schur complement (conditioned like
                # C_A H^-1 C_A') has reached its accuracy; DAQP's factorisation goes further
                try_fixed = False
            prev_res = res
            d = V - U
            t = 1.0
            if feasible:
                # backtracking on the true objective; the allowance covers f's round-off
                f0, allowance = c.f_allowance(U, g, y0)
                slope = float(grad @ d)
                while c.f(U + t * d, g, y0) > f0 + 1e-4 * t * min(slope, 0.0) + allowance and t > 1e-10:
                    t *= 0.5
            # U stays feasible: a convex combination of feasible points once a full QP step is taken
            if t == 1.0:
                U, terms = V, terms_V
            else:
                U = U + t * d
                terms = c.gradient_terms(U, g, y0)
            feasible = feasible or t == 1.0
            self.last_kkt = res
        self._warm = None
        self.last_qp_iterations = qp_iters
        return SolveAttempt(SolvePath.ACTIVE_SET, SolveStatus.MAX_ITERATIONS, "kkt_above_tol", self.max_iterations,
                            f"KKT residual {self.last_kkt:.1e} above {self.kkt_tol:g} after "
                            f"{self.max_iterations} SQP iterations", warm_start=warm), None
