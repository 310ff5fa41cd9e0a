r"""The conic back ends of :class:`~mpccert.mpc.TrackingMPC` and the unconstrained screen (private).

* :class:`_FastProblem` -- the MPC as sparse Clarabel data, assembled once;
  each step rewrites the right-hand side and re-solves (``backend="fast"``,
  and the interior-point hand-over of ``backend="active-set"``);
* :class:`_CvxpyProblem` -- the same problem as a DPP cvxpy problem
  (``backend="cvxpy"``);
* :class:`_UnconstrainedScreen` -- the exact Newton solve when no constraint
  is active at the optimum, tried first by the fast and active-set back ends;
* their tuning constants :data:`RETRY_MAX_STEP_FRACTION`,
  :data:`SCREEN_TOL`, :data:`SCREEN_MAX_ITER`, and the helpers
  :func:`_clarabel_settings`, :func:`_cholesky_factor`.

The active-set back end itself is :mod:`mpccert._active_set`; the
controller, its step result and the choice between the paths are
:mod:`mpccert.mpc`, which re-exports every name of this module.  Each
``solve`` returns :class:`~mpccert.outcomes.SolveAttempt` records (solver
statuses mapped by :mod:`mpccert.outcomes`), never free text.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from ._active_set import Condensed
from .ball import is_ball
from .certificate import Certificate
from .errors import InvalidParameterError
from .layout import ACCELERATION, FILTER, INPUT_DIM, STATE_DIM
from .outcomes import SolveAttempt, SolvePath, SolveStatus, clarabel_status, cvxpy_status

__all__ = ["RETRY_MAX_STEP_FRACTION", "SCREEN_TOL", "SCREEN_MAX_ITER"]

FloatArray = npt.NDArray[np.float64]

RETRY_MAX_STEP_FRACTION = 0.9
"""Step fraction of the fast path's retry solver (Clarabel's default is 0.99).

States whose a_d and eta lie on the boundary of the polytope (the closed
loop puts them there whenever a constraint is active) make the problem
degenerate; keeping the iterates further from the boundary solves them.
"""


SCREEN_TOL = 1e-11
"""Relative stationarity at which the unconstrained screen's Newton iteration stops.

Above round-off (the gradient's terms cancel to about 1e-15 of their size)
and below the active-set back end's KKT tolerance (1e-9); see
:class:`_UnconstrainedScreen`.
"""

SCREEN_MAX_ITER = 12
"""Newton iterations of the screen before it hands the step on (it needs 3-6)."""

_Prediction = tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]


def _clarabel_settings(settings: Mapping[str, Any] | None) -> Any:
    """``clarabel.DefaultSettings`` for the MPC, with the user's settings applied and checked."""
    import clarabel

    st = clarabel.DefaultSettings()
    st.verbose = False
    st.presolve_enable = False
    st.input_sparse_dropzeros = False
    for key, value in dict(settings or {}).items():
        if key.startswith("_") or not hasattr(st, key) or callable(getattr(st, key)):
            raise InvalidParameterError(
                f"solver_settings: Clarabel has no setting {key!r} (see clarabel.DefaultSettings)."
            )
        try:
            setattr(st, key, value)
        except (TypeError, ValueError) as exc:
            raise InvalidParameterError(f"solver_settings[{key!r}] = {value!r} is not accepted by Clarabel: {exc}.") from exc
    return st


def _cholesky_factor(M: FloatArray) -> FloatArray:
    """L with M = L^T L (upper Cholesky factor)."""
    return np.linalg.cholesky(0.5 * (M + M.T)).T


class _FastProblem:
    """The MPC as sparse Clarabel data ``min 1/2 z'Pz + q'z, Az + s = b, s in K``, assembled once.

    Decision vector ``z = [u_0 .. u_{N-1}, x_1 .. x_N, sigma, tau]``.  Rows:
    the dynamics (zero cone, 12N), the input, acceleration and filter
    polytope rows (non-negative cone, 6pN), the SOC ``(sigma, L x_N)`` and
    the power cone ``(tau, 1, sigma)``.  ``P``, ``q`` and ``A`` are fixed;
    each step writes ``x_k`` and the radii into ``b`` and re-solves.  (A
    condensed form, with the states eliminated, has a dense Hessian and
    dense constraint rows and factorises about twice as slowly here.)
    """

    def __init__(self, cert: Certificate, settings: Mapping[str, Any] | None, *, retry: bool = True) -> None:
        import clarabel

        N, n, m = cert.horizon, STATE_DIM, INPUT_DIM
        A, B = cert.A_d, cert.B_d
        ball = is_ball(cert.polytope)
        F = None if ball else cert.polytope.rows
        p = 0 if F is None else F.shape[0]
        nu, nx = m * N, n * N
        iu = lambda i: slice(m * i, m * (i + 1))  # noqa: E731
        ix = lambda i: slice(nu + n * (i - 1), nu + n * i)  # noqa: E731  (x_i, i >= 1)
        i_sig, i_tau = nu + nx, nu + nx + 1
        nz = nu + nx + 2
        self.N, self.nu, self.nx, self.nz = N, nu, nx, nz

        P = sp.lil_matrix((nz, nz))
        for i in range(N):
            P[iu(i), iu(i)] = 2.0 * cert.R
        for i in range(1, N):
            P[ix(i), ix(i)] = 2.0 * cert.Q
        P[ix(N), ix(N)] = 2.0 * cert.theta * cert.M_q
        self.P = sp.triu(P.tocsc(), format="csc")
        self.q = np.zeros(nz)
        self.q[i_tau] = cert.theta * cert.lam

        # dynamics: x_{i+1} - A x_i - B u_i = (A x_k if i == 0 else 0)
        Aeq = sp.lil_matrix((nx, nz))
        for i in range(N):
            r = slice(n * i, n * (i + 1))
            Aeq[r, ix(i + 1)] = np.eye(n)
            Aeq[r, iu(i)] = -B
            if i > 0:
                Aeq[r, ix(i)] = -A
        # polytope rows: +-F u_i <= rho_i, +-F a_d,i+1 <= rho_{i+1}, +-F eta_{i+1} <= rho_{i+1};
        # for the ball, one SOC (rho_j, v) per vector v: ||u_i|| <= rho_i, ||a_d,i+1||, ||eta_i+1|| <= rho_{i+1}
        n_lin = 12 * N if ball else 6 * p * N
        Ain = sp.lil_matrix((n_lin, nz))
        rho_index = np.empty(3 * N if ball else n_lin, dtype=np.intp)
        heads = np.empty(3 * N, dtype=np.intp)
        x0_rows: list[int] = []
        x0_map: list[FloatArray] = []
        lin_x0_rows: list[int] = []
        lin_x0_map: list[FloatArray] = []
        r0 = 0
        for i in range(N):
            xs = ix(i + 1)
            for cols, j in (
                (iu(i), i),
                (slice(xs.start + ACCELERATION.start, xs.start + ACCELERATION.stop), i + 1),
                (slice(xs.start + FILTER.start, xs.start + FILTER.stop), i + 1),
            ):
                if ball:  # s = b - A z = [rho_j; v] in SOC(4)
                    heads[r0 // 4] = nx + r0
                    rho_index[r0 // 4] = j
                    if i == 0 and cols.start >= nu:
                        # a_d,1 and eta_1 written out as (A_d x_k + B_d u_0)[block]: the cone then bounds
                        # the state the plant reaches exactly, not the prediction x_1 (which meets the
                        # dynamics only to the solver's feasibility tolerance, ~1e-6 m/s^2 here)
                        block = slice(cols.start - xs.start, cols.stop - xs.start)
                        Ain[r0 + 1 : r0 + 4, iu(0)] = -B[block]
                        x0_rows.extend(range(nx + r0 + 1, nx + r0 + 4))
                        x0_map.append(A[block])
                    else:
                        Ain[r0 + 1 : r0 + 4, cols] = -np.eye(3)
                    r0 += 4
                    continue
                first_state = i == 0 and cols.start >= nu
                if first_state:  # as for the ball: rows on (A_d x_k + B_d u_0)[block], the state the plant reaches
                    block = slice(cols.start - xs.start, cols.stop - xs.start)
                for sign in (1.0, -1.0):
                    if first_state:
                        # +-F (A_d x_k + B_d u_0)[block] <= rho_1: the rows hold u_0, b holds rho_1 -+ F A_d[block] x_k
                        Ain[r0 : r0 + p, iu(0)] = sign * F @ B[block]
                        lin_x0_rows.extend(range(nx + r0, nx + r0 + p))
                        lin_x0_map.append(sign * F @ A[block])
                    else:
                        Ain[r0 : r0 + p, cols] = sign * F
                    rho_index[r0 : r0 + p] = j
                    r0 += p
        # SOC (sigma, L x_N), M_c = L'L: s = b - A z = [sigma; L x_N]
        L = _cholesky_factor(cert.M_c)
        Asoc = sp.lil_matrix((1 + n, nz))
        Asoc[0, i_sig] = -1.0
        Asoc[1:, ix(N)] = -L
        # power cone (tau, 1, sigma), exponent 1/3: tau^(1/3) 1^(2/3) >= |sigma|
        Apow = sp.lil_matrix((3, nz))
        Apow[0, i_tau] = -1.0
        Apow[2, i_sig] = -1.0
        self.A = sp.vstack([Aeq.tocsc(), Ain.tocsc(), Asoc.tocsc(), Apow.tocsc()], format="csc")
        self.b = np.zeros(self.A.shape[0])
        self.b[-2] = 1.0
        self.ball = ball
        # rows of b that carry A_d x_k (the ball's cones on a_d,1 and eta_1), and their rows of A_d
        self._x0_rows = np.asarray(x0_rows, dtype=np.intp)
        self._x0_map = np.vstack(x0_map) if x0_map else np.zeros((0, n))
        # polytope rows on a_d,1 and eta_1 (note 81, extended to polytopes): b = rho_1 - (+-F A_d[block]) x_k
        self._lin_x0_rows = np.asarray(lin_x0_rows, dtype=np.intp)
        self._lin_x0_map = np.vstack(lin_x0_map) if lin_x0_map else np.zeros((0, n))
        # the rows of b that carry a radius: all polytope rows, or the head of each ball's cone
        self._lin: slice | npt.NDArray[np.intp] = heads if ball else slice(nx, nx + n_lin)
        self._rho_index = rho_index
        self._A_d = A
        constraint_cones = [clarabel.SecondOrderConeT(4)] * (3 * N) if ball else [clarabel.NonnegativeConeT(n_lin)]
        self.cones = [
            clarabel.ZeroConeT(nx),
            *constraint_cones,
            clarabel.SecondOrderConeT(1 + n),
            clarabel.PowerConeT(1.0 / 3.0),
        ]
        self._user_settings = dict(settings or {})
        self.settings = _clarabel_settings(self._user_settings)
        self.solver = clarabel.DefaultSolver(self.P, self.q, self.A, self.b, self.cones, self.settings)
        self._retry_solver: Any = None
        self.retry = retry
        self.last_dual: FloatArray | None = None

    def _retry(self) -> Any:
        """A second solver with shorter interior-point steps, built on first use."""
        if self._retry_solver is None:
            import clarabel

            fraction = min(self.settings.max_step_fraction, RETRY_MAX_STEP_FRACTION)
            st = _clarabel_settings({**self._user_settings, "max_step_fraction": fraction})
            self._retry_solver = clarabel.DefaultSolver(self.P, self.q, self.A, self.b, self.cones, st)
        return self._retry_solver

    def solve(self, x0: FloatArray, rho: FloatArray, scale: float
              ) -> tuple[tuple[SolveAttempt, ...], SolveAttempt, _Prediction | None]:
        """Solve for ``z / scale`` (see :class:`TrackingMPC`, Notes).

        Returns the attempts in order (the first, and the retry if there was
        one), the one that decides the outcome (the retry if it ended
        ``OPTIMAL``, else the first) and the unscaled prediction when that
        one ended ``OPTIMAL`` or ``OPTIMAL_INACCURATE`` (else None).
        """
        b = self.b
        b[:STATE_DIM] = self._A_d @ (x0 / scale)
        b[self._lin] = rho[self._rho_index] / scale
        b[self._x0_rows] = self._x0_map @ (x0 / scale)
        b[self._lin_x0_rows] -= self._lin_x0_map @ (x0 / scale)  # after the radii: rho_1 -+ F A_d[block] x_k
        # (tau', y, sigma') in the power cone with y = scale^(-1/2):
        # tau' y^2 >= sigma'^3  <=>  scale^2 tau' >= (scale sigma')^3, so the
        # unscaled tau = scale^2 tau' and the cost q stays fixed.
        b[-2] = scale ** -0.5
        self.last_dual = None
        first, sol = self._attempt(self.solver, b, SolvePath.INTERIOR_POINT)
        attempts, decisive = (first,), first
        if first.status is not SolveStatus.OPTIMAL and self.retry:
            try:
                second_solver = self._retry()
            except Exception as exc:  # noqa: BLE001 - a settings error: keep the first outcome, record the call
                second = SolveAttempt(SolvePath.RETRY, SolveStatus.SOLVER_ERROR, "exception", -1,
                                      f"{type(exc).__name__}: {exc}")
                sol2 = None
            else:
                second, sol2 = self._attempt(second_solver, b, SolvePath.RETRY)
            attempts = (first, second)
            if second.status is SolveStatus.OPTIMAL:  # else the first outcome stands
                decisive, sol = second, sol2
        if sol is None or decisive.status not in (SolveStatus.OPTIMAL, SolveStatus.OPTIMAL_INACCURATE):
            return attempts, decisive, None
        # multipliers of the polytope rows of the unscaled problem: J(U) = s^2 J'(U/s), rows unchanged
        self.last_dual = scale * np.asarray(sol.z)[self._lin]
        z = scale * np.asarray(sol.x)
        u = z[: self.nu].reshape(self.N, INPUT_DIM)
        x = np.vstack([x0, z[self.nu : self.nu + self.nx].reshape(self.N, STATE_DIM)])
        return attempts, decisive, (x, u)

    @staticmethod
    def _attempt(solver: Any, b: FloatArray, path: SolvePath) -> tuple[SolveAttempt, Any]:
        """One Clarabel call; an exception (a Rust panic, a data error) is a ``SOLVER_ERROR``, not a crash."""
        try:
            solver.update(b=b)
            sol = solver.solve()
        except Exception as exc:  # noqa: BLE001 - any failure of the back end is an outcome
            return SolveAttempt(path, SolveStatus.SOLVER_ERROR, "exception", -1, f"{type(exc).__name__}: {exc}"), None
        raw = str(sol.status)
        return SolveAttempt(path, clarabel_status(raw), raw, int(sol.iterations)), sol


class _UnconstrainedScreen:
    r"""Exact solve of the MPC when no constraint is active at its optimum.

    The MPC problem is convex.  If the minimiser of its objective *without*
    the polytope constraints satisfies all of them strictly, it is the
    constrained optimum too (the KKT conditions hold with zero multipliers).
    That minimiser is found by Newton's method on the condensed objective
    (:class:`mpccert._active_set.Condensed`)

    .. math::

        f(U) = U^\top H U + 2x_k^\top G^\top U + \Theta\lambda\|y_0 + MU\|^3,
        \qquad y_0 = L\Phi_N x_k,\ M = L\Gamma_N,

    which is smooth and strongly convex (:math:`H \succ 0`), started from the
    minimiser of its quadratic part, with a backtracking line search.  It
    stops when the relative stationarity residual (the gradient over the size
    of its terms) is at most ``tol`` (:data:`SCREEN_TOL`, above round-off:
    a tolerance at round-off, as in an earlier version, made Newton stall for
    30 iterations at some states), or gives up after ``max_iter``
    (:data:`SCREEN_MAX_ITER`) iterations; it converges in 3-6 on the paper
    scenario.  The screen then checks every constraint row (the fast back
    end's rows, condensed), strictly.  If one is violated or Newton does not
    converge, the step goes to the constrained solver.
    """

    def __init__(self, cond: Condensed, *, max_iter: int = SCREEN_MAX_ITER, tol: float = SCREEN_TOL) -> None:
        import scipy.linalg

        self._linalg = scipy.linalg
        self.cond = cond
        self.N, self.nu = cond.N, cond.nu
        self._H_chol = scipy.linalg.cho_factor(cond.H)
        self.max_iter, self.tol = max_iter, tol
        self.last_kkt = float("nan")
        self.last_U: FloatArray | None = None

    def solve(self, x0: FloatArray, rho: FloatArray) -> tuple[SolveAttempt, _Prediction | None]:
        """The attempt (``raw_status`` ``"solved"``, ``"constraint_active"`` or ``"not_converged"``) and the prediction."""
        la = self._linalg
        c = self.cond
        g, y0 = c.parts(x0)
        U = -la.cho_solve(self._H_chol, g)
        converged = False
        it = 0
        res = float("nan")
        self.last_U = None
        for it in range(1, self.max_iter + 1):
            terms = c.gradient_terms(U, g, y0)
            res = c.stationarity(None, terms)
            if res <= self.tol:
                converged = True
                break
            grad = terms[0] + terms[1] + terms[2]
            try:
                step = la.cho_solve(la.cho_factor(c.hessian(U, y0)), grad)
            except la.LinAlgError:  # pragma: no cover - hess >= 2H > 0
                return SolveAttempt(SolvePath.SCREEN, SolveStatus.SOLVER_ERROR, "newton_failed", it), None
            decrement = float(grad @ step)
            f0, allowance = c.f_allowance(U, g, y0)
            t = 1.0
            while c.f(U - t * step, g, y0) > f0 - 0.25 * t * decrement + allowance and t > 1e-12:
                t *= 0.5
            U = U - t * step
        if not converged:
            return SolveAttempt(SolvePath.SCREEN, SolveStatus.MAX_ITERATIONS, "not_converged", it,
                                f"Newton stopped at stationarity {res:.1e} after {self.max_iter} iterations"), None
        self.last_U = U
        if not c.strictly_feasible(x0, rho, U):
            # not a failure: the unconstrained minimiser is not the answer, a constrained solver takes over
            return SolveAttempt(SolvePath.SCREEN, SolveStatus.INFEASIBLE, "constraint_active", it,
                                "the unconstrained minimiser violates a constraint (row or cone)"), None
        self.last_kkt = res
        x = c.Phi @ x0 + c.Gamma @ U
        return (SolveAttempt(SolvePath.SCREEN, SolveStatus.OPTIMAL, "solved", it,
                             "no constraint active: exact unconstrained Newton solve"),
                (x, U.reshape(self.N, INPUT_DIM)))


class _CvxpyProblem:
    """The MPC as a DPP cvxpy problem with Parameters ``x0`` and ``rho``."""

    def __init__(self, cert: Certificate, settings: Mapping[str, Any] | None, *, retry: bool = True) -> None:
        import cvxpy as cp

        self._cp = cp
        N, n, m = cert.horizon, STATE_DIM, INPUT_DIM
        ball = is_ball(cert.polytope)
        F = None if ball else cert.polytope.rows
        p = 1 if F is None else F.shape[0]
        self.x0 = cp.Parameter(n, name="x0_scaled")
        self.rho = cp.Parameter(N + 1, nonneg=True, name="rho_scaled")
        self.y = cp.Parameter(nonneg=True, name="power_cone_y")
        x = cp.Variable((n, N + 1), name="x")
        u = cp.Variable((m, N), name="u")
        ones = np.ones((p, 1))
        rho_now = ones @ cp.reshape(self.rho[:N], (1, N), order="C")
        rho_next = ones @ cp.reshape(self.rho[1:], (1, N), order="C")
        cons = [
            x[:, 0] == self.x0,
            x[:, 1:] == cert.A_d @ x[:, :N] + cert.B_d @ u,
        ]
        if ball:  # ||u_i|| <= rho_i, ||a_d,i+1|| <= rho_i+1, ||eta_i+1|| <= rho_i+1 (column-wise SOCs)
            cons += [
                cp.norm(u, 2, axis=0) <= self.rho[:N],
                cp.norm(x[ACCELERATION, 1:], 2, axis=0) <= self.rho[1:],
                cp.norm(x[FILTER, 1:], 2, axis=0) <= self.rho[1:],
            ]
        else:
            cons += [
                cp.abs(F @ u) <= rho_now,
                cp.abs(F @ x[ACCELERATION, 1:]) <= rho_next,
                cp.abs(F @ x[FILTER, 1:]) <= rho_next,
            ]
        # the same cones as the fast path: sigma >= ||L x_N||, (tau, y, sigma) in the 1/3 power cone
        L = _cholesky_factor(cert.M_c)
        sigma, tau = cp.Variable(name="sigma"), cp.Variable(name="tau")
        cons += [cp.SOC(sigma, L @ x[:, N]), cp.PowCone3D(tau, self.y, sigma, 1.0 / 3.0)]
        stage = sum(cp.quad_form(x[:, i], cert.Q) + cp.quad_form(u[:, i], cert.R) for i in range(N))
        terminal = cert.theta * cp.quad_form(x[:, N], cert.M_q) + cert.theta * cert.lam * tau
        self.problem = cp.Problem(cp.Minimize(stage + terminal), cons)
        self.x, self.u = x, u
        _clarabel_settings(settings)  # reject unknown names now, not at the first step
        # warm_start=False: cvxpy would otherwise reuse its cached Clarabel
        # solver, and a solve would depend on the ones before it.
        self.settings = {"warm_start": False, **dict(settings or {})}
        self.retry = retry
        if not self.problem.is_dpp():  # pragma: no cover - a construction error, not user input
            raise AssertionError("the MPC problem must be DPP")

    def solve(self, x0: FloatArray, rho: FloatArray, scale: float
              ) -> tuple[tuple[SolveAttempt, ...], SolveAttempt, _Prediction | None]:
        """As :meth:`_FastProblem.solve`, through cvxpy (statuses mapped by :data:`~mpccert.outcomes.CVXPY_STATUS`)."""
        self.x0.value = x0 / scale
        self.rho.value = rho / scale
        self.y.value = scale ** -0.5
        first = self._solve_once(self.settings, SolvePath.INTERIOR_POINT)
        attempts, decisive = (first,), first
        if first.status is not SolveStatus.OPTIMAL and self.retry:
            retry_settings = {**self.settings, "max_step_fraction": RETRY_MAX_STEP_FRACTION}
            second = self._solve_once(retry_settings, SolvePath.RETRY)
            attempts = (first, second)
            if second.status is not SolveStatus.OPTIMAL:
                # the first outcome stands; its solution is gone (cvxpy keeps the last solve's values)
                return attempts, first, None
            decisive = second
        if decisive.status in (SolveStatus.OPTIMAL, SolveStatus.OPTIMAL_INACCURATE) and self.u.value is not None:
            x = scale * np.asarray(self.x.value).T
            x[0] = x0
            return attempts, decisive, (x, scale * np.asarray(self.u.value).T)
        return attempts, decisive, None

    def _solve_once(self, settings: Mapping[str, Any], path: SolvePath) -> SolveAttempt:
        cp = self._cp
        try:
            self.problem.solve(solver=cp.CLARABEL, **settings)
        except cp.error.SolverError as exc:
            return SolveAttempt(path, SolveStatus.SOLVER_ERROR, cp.SOLVER_ERROR, -1, str(exc))
        stats = self.problem.solver_stats
        iters = stats.num_iters if stats is not None and stats.num_iters is not None else -1
        raw = str(self.problem.status)
        return SolveAttempt(path, cvxpy_status(raw), raw, int(iters))
