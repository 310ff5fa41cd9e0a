r"""The outer-loop tracking MPC of Theorem 3, eq. (stable MPC problem 1_final).

.. math::

    \min_{U_k}\ V(x_{N|k}) + \sum_{i=0}^{N-1} x_{i|k}^\top Q x_{i|k} + u_{i|k}^\top R u_{i|k}
    \quad\text{s.t.}\quad x_{0|k} = x_k,\ x_{i+1|k} = A_d x_{i|k} + B_d u_{i|k},\
    u_{i|k} \in \mathscr U'_{i|k},

with :math:`V(x) = \Theta[x^\top M_q x + \lambda(x^\top M_c x)^{3/2}]`.

The set :math:`\mathscr U'_{i|k}` of eq. (input set irregular dodecahedron)
is the intersection of :math:`|Fu| \le \rho_{i|k}` with the Lemma-2 and
Lemma-3 bounds.  Those bounds are affine images of
:math:`a_{d,i+1|k} \in \rho_{i+1|k}\mathcal P` and
:math:`\eta_{i+1|k} \in \rho_{i+1|k}\mathcal P` through the filter rows of the
dynamics (the map has the positive factors :math:`1-\alpha-\beta` and
:math:`1-\alpha`), so both back ends impose them in that equivalent, sparser
form on the predicted states; ``tests/test_mpc.py`` checks that a solution
satisfies the bounds of :func:`~mpccert.constraints.input_set_bounds` at
every prediction step.

The terminal cost is a second-order cone and a power cone:
:math:`\sigma \ge \|L x_N\|` (:math:`M_c = L^\top L`) and
:math:`\tau \ge \sigma^3` (:math:`(\tau, 1, \sigma)` in the 3-D power cone
with exponent 1/3), with cost :math:`\Theta\lambda\tau`.

Three back ends, which agree to solver accuracy:

* ``"cvxpy"`` -- a cvxpy problem with Parameters for :math:`x_k` and the
  radii, compiled once (DPP) and solved by Clarabel;
* ``"fast"`` -- the same conic problem assembled once as Clarabel data;
  each step rewrites only the right-hand side :math:`b` (the initial state
  and the radii) and re-solves;
* ``"active-set"`` -- the problem condensed to the :math:`3N` inputs
  (:mod:`mpccert._active_set`, the rows taken from the fast back end's
  data) and solved by SQP, each QP by DAQP's dual active-set method,
  warm-started from the previous step; an exact KKT check accepts the
  result, else the step goes to the fast back end's interior point.

Solver outcomes are data (:mod:`mpccert.outcomes`): each solver's status
word is mapped by one table onto a :class:`~mpccert.outcomes.SolveStatus`,
and a step that does not end ``OPTIMAL`` falls back to the certified law
:math:`\mathrm{sat}(Kx_k)` (Theorem 3; it lies in
:math:`\mathscr U'' \subset \mathscr U'_{0|k}`), recorded in the
:class:`MPCStep` (``path`` says which path produced ``u``, ``attempts``
every solver call in order, and ``kkt_residual`` how well ``u`` solves the
problem).  The certificates of the paper's three controllers are built by
:meth:`mpccert.scenario.Scenario.controller_certificate`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Literal, Mapping

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from ._active_set import ActiveSetSolver, Condensed, kkt_residual
from ._validation import as_float_array, as_positive_int, as_scalar
from .ball import is_ball
from .certificate import Certificate
from .errors import InvalidParameterError
from .layout import ACCELERATION, FILTER, INPUT_DIM, STATE_DIM
from .outcomes import SolveAttempt, SolvePath, SolveStatus, clarabel_status, cvxpy_status

__all__ = ["MPCStep", "TrackingMPC", "CONTROLLERS", "EXTRA_CONTROLLERS", "ALL_CONTROLLERS", "RETRY_MAX_STEP_FRACTION",
           "SCREEN_TOL", "PATHS", "Backend", "Controller"]

FloatArray = npt.NDArray[np.float64]
Backend = Literal["fast", "cvxpy", "active-set"]
BACKENDS = ("fast", "cvxpy", "active-set")
Controller = Literal["c-mpc", "d-mpc", "baseline"]

CONTROLLERS: dict[str, str] = {
    "c-mpc": "coupled: the scenario's outer_loop.polytope (the dodecahedron: the paper's C-MPC), time-varying radius",
    "d-mpc": "decoupled: cube, time-varying radius (the paper's D-MPC)",
    "baseline": "decoupled: cube, time-invariant radius min_t rho(t) (no auxiliary stabilising constraint)",
}
"""The three controllers of the case study."""

EXTRA_CONTROLLERS: dict[str, str] = {
    "ball-mpc": "exact: the ball ||a_d|| <= rho(t) itself, three second-order cones per step, time-varying radius",
}
"""Controllers beyond the paper's: the exact ball (:mod:`mpccert.ball`), the limit of the polytope family."""

ALL_CONTROLLERS: dict[str, str] = {**CONTROLLERS, **EXTRA_CONTROLLERS}
"""Every controller ``mpccert simulate`` runs (``--controller all``): the paper's three, then the ball."""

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

PATHS: dict[str, str] = {
    SolvePath.SCREEN.value: "the exact unconstrained Newton solve (no constraint active at the optimum)",
    SolvePath.ACTIVE_SET.value: "SQP on the condensed problem, QPs by DAQP, accepted by the KKT check",
    SolvePath.INTERIOR_POINT.value: "Clarabel (the fast or cvxpy back end, or the active-set back end's hand-over)",
    SolvePath.RETRY.value: "Clarabel's second attempt with shorter steps (RETRY_MAX_STEP_FRACTION)",
    SolvePath.FALLBACK.value: "sat(K x_k): no solver produced an optimal solution",
}
"""The values of :attr:`MPCStep.path` (:class:`~mpccert.outcomes.SolvePath`) with a description."""

_Prediction = tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]


@dataclass(frozen=True, eq=False)
class MPCStep:
    """The outcome of one MPC step.

    Attributes
    ----------
    u : (3,) ndarray
        The input applied: the first optimal input, or the fallback.
    status : SolveStatus
        The outcome of the last solver call (a ``str`` enum: ``"optimal"``,
        ``"optimal_inaccurate"``, ``"infeasible"``, ``"max_iterations"`` or
        ``"solver_error"``); a plain word is converted, an unknown one is
        rejected.
    raw_status : str
        That call's own status word (Clarabel's ``SolverStatus`` name,
        cvxpy's ``problem.status``, ...; see
        :attr:`mpccert.outcomes.SolveAttempt.raw_status`); never composed.
    fallback : bool
        Whether ``u`` is the fallback :math:`\\mathrm{sat}(Kx_k)`.
    solve_s : float
        Wall time of the solve [s] (building the right-hand side included).
    iterations : int
        Iterations of the path that produced ``u``: Newton iterations of the
        screen, SQP (outer) iterations of the active-set path, or
        interior-point iterations (-1 if unknown).
    x_pred : (N+1, 12) ndarray
        Predicted states (NaN when the solve failed).
    u_pred : (N, 3) ndarray
        Predicted inputs (NaN when the solve failed).
    cost : float
        The optimal cost :math:`J(x_k, U_k^*)` recomputed from the
        prediction (NaN when the solve failed).
    path : SolvePath or None
        Which path produced ``u`` (a ``str`` enum, a key of :data:`PATHS`:
        ``"screen"``, ``"active-set"``, ``"interior-point"``, ``"retry"``,
        ``"fallback"``); None for a step not made by :class:`TrackingMPC`.
    kkt_residual : float
        The relative KKT residual of the returned inputs with their
        multipliers (:func:`mpccert._active_set.kkt_residual`: stationarity
        of the full objective, primal feasibility, complementarity; the
        largest); NaN when unknown (the cvxpy back end, the fallback).
    attempts : tuple of SolveAttempt
        Every solver call of the step in order (screen, active set,
        interior point, retry); the last one decided ``status``.  Empty for
        a step not made by :class:`TrackingMPC`.
    """

    u: FloatArray
    status: str
    raw_status: str
    fallback: bool
    solve_s: float
    iterations: int
    x_pred: FloatArray
    u_pred: FloatArray
    cost: float
    path: SolvePath | None = None
    kkt_residual: float = float("nan")
    attempts: tuple[SolveAttempt, ...] = ()

    def __post_init__(self) -> None:
        try:
            status = SolveStatus(self.status)
            path = None if self.path is None else SolvePath(self.path)
        except ValueError as exc:
            raise InvalidParameterError(
                f"MPCStep: {exc}; status must be one of {[s.value for s in SolveStatus]} and path one of "
                f"{[p.value for p in SolvePath]} or None."
            ) from None
        object.__setattr__(self, "status", status)
        object.__setattr__(self, "path", path)

    @property
    def optimal(self) -> bool:
        """The solver returned an optimal solution (``status is SolveStatus.OPTIMAL``)."""
        return self.status is SolveStatus.OPTIMAL

    @property
    def retried(self) -> bool:
        """Whether Clarabel's retry (:data:`RETRY_MAX_STEP_FRACTION`) was called in this step."""
        return any(a.path is SolvePath.RETRY for a in self.attempts)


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
                for sign in (1.0, -1.0):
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


class TrackingMPC:
    r"""The MPC of Theorem 3 for a certified design, compiled once.

    Parameters
    ----------
    certificate : Certificate
        Supplies :math:`A_d, B_d, Q, R, N`, the polytope, :math:`\rho(j)`,
        :math:`M_c, M_q, \lambda, \Theta` and the fallback
        :math:`\mathrm{sat}(Kx)`.  The MPC is built even when a check
        fails, so that an uncertified design can be simulated; see
        ``certificate.holds``.
    backend : {"fast", "cvxpy", "active-set"}, optional
        Default ``"fast"``.  ``"active-set"``: SQP on the condensed problem
        with DAQP (see Notes), the fast back end's interior point as its
        fallback.
    solver_settings : mapping, optional
        Clarabel settings (fast and active-set paths: attribute names of
        ``clarabel.DefaultSettings``; cvxpy: keyword arguments of
        ``Problem.solve``).  Defaults are Clarabel's own tolerances.

    scale_floor : float, optional
        Lower limit of the problem scale :math:`s` (see Notes); default 1.
    screen : bool, optional
        Fast and active-set back ends: first try the exact unconstrained solve of
        :class:`_UnconstrainedScreen` (Newton on the condensed objective,
        accepted only when every constraint row holds strictly, in which
        case it is the constrained optimum); default True.  Most steps of a
        closed loop after its transient have no active constraint, and this
        solves them in a fraction of an interior-point solve.
        ``MPCStep.path`` says which path solved the step.  The
        active-set back end skips it when the previous step (``k - 1``) had
        an active constraint.
    kkt_tol : float, optional
        Active-set back end: the KKT residual (``MPCStep.kkt_residual``) at
        which a solution is accepted; default 1e-9.  A step that does not
        reach it goes to the interior point, then to the fallback.
    max_sqp_iterations : int, optional
        Active-set back end: SQP iterations before that hand-over; default
        20 (3-5 are used on the paper scenario).
    retry : bool, optional
        When Clarabel does not end ``Solved`` (``optimal`` through cvxpy), solve the
        same data once more with shorter interior-point steps
        (:data:`RETRY_MAX_STEP_FRACTION`) before falling back (default
        True).  ``MPCStep.path`` is then ``"retry"`` when the retry
        solved the step, and ``MPCStep.attempts`` lists both calls.  On the paper scenario from
        rest this turns the one ``AlmostSolved`` step of the Baseline (k = 42,
        a_d and eta on the boundary of the cube) into an optimal one.

    Notes
    -----
    **Scaling.**  Each step solves for :math:`z/s`, with
    :math:`s = \max(\|x_k\|_2, \text{scale\_floor})`: the dynamics are
    homogeneous, the radii enter as :math:`\rho/s`, the quadratic cost
    scales by :math:`s^2` and the cubic one by :math:`s^3`.  The fast path
    keeps the objective fixed and moves the extra factor into the power cone,
    :math:`(\tau', s^{-1/2}, \sigma')`, so only the right-hand side changes
    between steps and Clarabel's equilibration stays valid; the cvxpy path
    passes the same :math:`y = s^{-1/2}` as a Parameter.  On the
    paper scenario (C-MPC, from rest at the origin) the unscaled problem has
    1 failed solve in 500 (InsufficientProgress at an error of about 15),
    the scaled one none.  The floor matters: scaling *small* states up
    inflates :math:`\rho/s` without bound and makes the interior-point
    iterates ill-conditioned (196 failures in 500 without a floor).

    **The active-set back end.**  Over the inputs the problem is
    :math:`\min f(U)` subject to two-sided rows :math:`-\rho \le CU + Dx_k
    \le \rho` (:class:`mpccert._active_set.Condensed`).  Each SQP
    iteration replaces the cubic term by its exact second-order model at the
    iterate and solves that QP with DAQP; a line search on :math:`f` damps
    the step.  The result is accepted when its KKT residual is at most
    ``kkt_tol``.  The first iterate and DAQP's working set are the previous
    step's solution and working set shifted by one stage (last input 0) when
    the previous call was step ``k - 1``; :meth:`reset` forgets them.  A
    step's answer therefore depends on the history only through the start of
    the iteration: warm and cold solves agree to the KKT tolerance.

    Examples
    --------
    >>> import numpy as np, mpccert
    >>> from mpccert.mpc import TrackingMPC
    >>> mpc = TrackingMPC(mpccert.paper_scenario().certify())
    >>> step = mpc.step(np.zeros(12), 0)
    >>> step.status.value, step.path.value, bool(np.allclose(step.u, 0, atol=1e-6))
    ('optimal', 'screen', True)
    """

    def __init__(
        self,
        certificate: Certificate,
        *,
        backend: Backend = "fast",
        solver_settings: Mapping[str, Any] | None = None,
        scale_floor: float = 1.0,
        retry: bool = True,
        screen: bool = True,
        kkt_tol: float = 1e-9,
        max_sqp_iterations: int = 20,
    ) -> None:
        if not isinstance(certificate, Certificate):
            raise InvalidParameterError(
                f"certificate must be a Certificate (from mpccert.certify); got {type(certificate).__name__}."
            )
        if backend not in BACKENDS:
            raise InvalidParameterError(f"backend must be one of {', '.join(map(repr, BACKENDS))}; got {backend!r}.")
        if backend == "active-set" and is_ball(certificate.polytope):
            raise InvalidParameterError(
                "backend='active-set' solves linear constraint rows only, and the ball's constraints "
                "||u|| <= rho, ||a_d|| <= rho, ||eta|| <= rho are second-order cones: use backend='fast' "
                "(Clarabel) or 'cvxpy' for the ball, or a polytope (e.g. 'dodecahedron') for the active set."
            )
        if not (np.all(np.isfinite([certificate.lam, certificate.theta])) and certificate.rho_star > 0):
            raise InvalidParameterError(
                "the certificate has no terminal cost (rho* <= 0, so lambda is undefined): "
                "repair the h/gamma condition before building the MPC."
            )
        self._cert = certificate
        self._backend = backend
        self._scale_floor = as_scalar("scale_floor", scale_floor, positive=True)
        self._kkt_tol = as_scalar("kkt_tol", kkt_tol, positive=True)
        if not self._kkt_tol < 1.0:
            raise InvalidParameterError(f"kkt_tol must be a relative residual below 1; got {kkt_tol!r}.")
        self._max_sqp = as_positive_int("max_sqp_iterations", max_sqp_iterations)
        self._problem: _FastProblem | _CvxpyProblem = (
            _CvxpyProblem(certificate, solver_settings, retry=retry) if backend == "cvxpy"
            else _FastProblem(certificate, solver_settings, retry=retry)
        )
        self._last_k_max = certificate.rho_k.size - certificate.horizon - 1
        self._condensed: Condensed | None = None
        self._sqp: ActiveSetSolver | None = None
        if backend != "cvxpy":
            assert isinstance(self._problem, _FastProblem)
            self._condensed = Condensed(certificate, self._problem, _cholesky_factor(certificate.M_c))
        if backend == "active-set":
            assert self._condensed is not None
            self._sqp = ActiveSetSolver(self._condensed, self._kkt_tol, self._max_sqp)
        self._screen = _UnconstrainedScreen(self._condensed) if (screen and self._condensed is not None) else None
        self._prev_active: int | None = None  # k of the last step that had an active constraint

    def reset(self) -> None:
        """Forget the previous steps: the next active-set step starts cold and runs the screen.

        The fast and cvxpy back ends keep no history that changes their
        answers; for them this does nothing.
        """
        self._prev_active = None
        if self._sqp is not None:
            self._sqp.reset()

    @property
    def certificate(self) -> Certificate:
        """The certificate the MPC was built from."""
        return self._cert

    @property
    def backend(self) -> str:
        """``"fast"``, ``"cvxpy"`` or ``"active-set"``."""
        return self._backend

    @property
    def horizon(self) -> int:
        """Prediction horizon ``N``."""
        return self._cert.horizon

    @property
    def steps(self) -> int:
        """Number of steps ``k = 0 .. steps-1`` the radii cover."""
        return self._last_k_max + 1

    def radii(self, k: int) -> FloatArray:
        r""":math:`(\rho_{0|k}, \dots, \rho_{N|k}) = (\rho(k), \dots, \rho(k+N))`."""
        if not 0 <= k <= self._last_k_max:
            raise InvalidParameterError(
                f"k must lie in [0, {self._last_k_max}] (the radii cover the run plus the horizon); got {k}."
            )
        return np.asarray(self._cert.rho_k[k : k + self.horizon + 1])

    def cost(self, x_pred: FloatArray, u_pred: FloatArray) -> float:
        """:math:`J` of eq. (stable MPC problem 1_final) for a prediction."""
        c = self._cert
        stage = np.einsum("ij,jk,ik->", x_pred[:-1], c.Q, x_pred[:-1]) + np.einsum("ij,jk,ik->", u_pred, c.R, u_pred)
        return float(stage + c.terminal_cost(x_pred[-1]))

    def step(self, x: Any, k: int) -> MPCStep:
        """Solve the MPC at sample ``k`` from state ``x`` (block order).

        Returns
        -------
        MPCStep
            Never raises for a solver failure: the status says what happened
            and ``u`` is the fallback.
        """
        x = as_float_array("x", x, (STATE_DIM,))
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
            raise InvalidParameterError(f"k must be an integer sample index; got {k!r}.")
        k = int(k)
        rho = self.radii(k)
        N = self.horizon
        t0 = time.perf_counter()
        attempts: list[SolveAttempt] = []
        sol: _Prediction | None = None
        decisive: SolveAttempt | None = None
        path = SolvePath.INTERIOR_POINT
        kkt = float("nan")
        iters = 0
        skip_screen = self._sqp is not None and self._prev_active == k - 1
        if self._screen is not None and not skip_screen:
            decisive, sol = self._screen.solve(x, rho)
            attempts.append(decisive)
            if sol is not None:
                path, kkt = SolvePath.SCREEN, self._screen.last_kkt
                if self._sqp is not None:  # the next step warm-starts from this solution
                    self._sqp.remember(k, sol[1].ravel())
        if sol is None and self._sqp is not None:
            decisive, U = self._sqp.solve(x, rho, k)
            attempts.append(decisive)
            if U is not None:
                assert self._condensed is not None
                c = self._condensed
                sol = (c.Phi @ x + c.Gamma @ U, U.reshape(N, INPUT_DIM))
                path, kkt = SolvePath.ACTIVE_SET, self._sqp.last_kkt
                if np.any(self._sqp.last_lam):
                    self._prev_active = k
        if sol is None:
            scale = max(float(np.linalg.norm(x)), self._scale_floor)
            ipm, decisive, sol = self._problem.solve(x, rho, scale)
            attempts += ipm
            path = decisive.path
            if self._sqp is not None:
                self._prev_active = k  # the active-set path failed: most likely a hard, constrained step
            if sol is not None and decisive.status is SolveStatus.OPTIMAL:
                kkt = self._ipm_kkt(x, rho, sol[1])
            # iterations of the interior point: the first attempt and the retry together
            iters = sum(max(a.iterations, 0) for a in ipm) if any(a.iterations >= 0 for a in ipm) else -1
        else:
            assert decisive is not None
            iters = decisive.iterations
        assert decisive is not None
        solve_s = time.perf_counter() - t0
        if decisive.status is SolveStatus.OPTIMAL and sol is not None:
            x_pred, u_pred = sol
            return MPCStep(u_pred[0].copy(), decisive.status, decisive.raw_status, False, solve_s, iters, x_pred,
                           u_pred, self.cost(x_pred, u_pred), path, kkt, tuple(attempts))
        nan_x = np.full((N + 1, STATE_DIM), np.nan)
        nan_u = np.full((N, INPUT_DIM), np.nan)
        u = self._cert.saturated_gain(x)
        return MPCStep(u, decisive.status, decisive.raw_status, True, solve_s, iters, nan_x, nan_u, float("nan"),
                       SolvePath.FALLBACK, float("nan"), tuple(attempts))

    def _ipm_kkt(self, x: FloatArray, rho: FloatArray, u_pred: FloatArray) -> float:
        """The KKT residual of Clarabel's solution with its own multipliers (NaN for cvxpy)."""
        c = self._condensed
        dual = getattr(self._problem, "last_dual", None)
        if c is None or dual is None:
            return float("nan")
        lam = dual[c.plus] - dual[c.minus]
        return kkt_residual(c, u_pred.ravel(), lam, x, rho)
