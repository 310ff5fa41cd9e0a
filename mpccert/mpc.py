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

What lives where: this module holds the controller (:class:`TrackingMPC`:
validation, scaling, the choice between screen, active set, interior point,
retry and fallback), its step result :class:`MPCStep` and the vocabularies
(:data:`CONTROLLERS`, :data:`PATHS`, ``BACKENDS``); the conic problems
(Clarabel data, cvxpy), the unconstrained screen and their constants
(:data:`RETRY_MAX_STEP_FRACTION`, :data:`SCREEN_TOL`, ``SCREEN_MAX_ITER``)
live in the private :mod:`mpccert._mpc_backends`, the active-set back end in
:mod:`mpccert._active_set`.  Every name that lived here is still importable
from here.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Literal, Mapping

import numpy as np
import numpy.typing as npt

from ._active_set import ActiveSetSolver, Condensed, kkt_residual
from ._mpc_backends import (  # noqa: F401 - re-exported: these names lived here
    RETRY_MAX_STEP_FRACTION,
    SCREEN_MAX_ITER,
    SCREEN_TOL,
    _cholesky_factor,
    _clarabel_settings,
    _CvxpyProblem,
    _FastProblem,
    _Prediction,
    _UnconstrainedScreen,
)
from ._validation import as_float_array, as_positive_int, as_scalar
from .ball import is_ball
from .certificate import Certificate
from .errors import InvalidParameterError
from .layout import INPUT_DIM, STATE_DIM
from .outcomes import SolveAttempt, SolvePath, SolveStatus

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

PATHS: dict[str, str] = {
    SolvePath.SCREEN.value: "the exact unconstrained Newton solve (no constraint active at the optimum)",
    SolvePath.ACTIVE_SET.value: "SQP on the condensed problem, QPs by DAQP, accepted by the KKT check",
    SolvePath.INTERIOR_POINT.value: "Clarabel (the fast or cvxpy back end, or the active-set back end's hand-over)",
    SolvePath.RETRY.value: "Clarabel's second attempt with shorter steps (RETRY_MAX_STEP_FRACTION)",
    SolvePath.FALLBACK.value: "sat(K x_k): no solver produced an optimal solution",
}
"""The values of :attr:`MPCStep.path` (:class:`~mpccert.outcomes.SolvePath`) with a description."""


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
