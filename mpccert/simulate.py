r"""Closed-loop simulation of the outer loop under the MPC, with the certificate's claims checked.

The 12-state loop :math:`x_{k+1} = A_d x_k + B_d u_k` is exact (the model is
linear and the input is held), so no integrator is involved; between samples
:math:`a_d(t)` is evaluated with the exact formula of Appendix A,
eq. (a(t) coupled), on a fine grid, and compared with the polytope (Lemma 1),
with the ball :math:`\|a_d\| \le \rho(t)` and with the thrust limits through
:math:`T(t) = \|a_d(t) + \bar T(t)\bar z_B(t)\|` (eq. thrust).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import numpy.typing as npt

from ._validation import as_float_array, as_positive_int, as_scalar
from .certificate import Check
from .errors import InvalidParameterError
from .layout import ACCELERATION, FILTER, POSITION, STATE_DIM, VELOCITY
from .model import filter_coefficients
from .mpc import TrackingMPC
from .outcomes import SolvePath, SolveStatus

__all__ = [
    "MPCLog",
    "SimulationResult",
    "initial_error_at_rest",
    "outer_loop_result",
    "run_length",
    "run_mpc",
    "simulate_outer_loop",
]

FloatArray = npt.NDArray[np.float64]


def run_length(mpc: TrackingMPC, steps: int | None) -> int:
    """The number of MPC steps of a run: ``steps``, or all the radii cover; validated."""
    K = mpc.steps if steps is None else as_positive_int("steps", steps)
    if K > mpc.steps:
        raise InvalidParameterError(f"steps = {K} exceeds the {mpc.steps} steps the radii cover.")
    return K


@dataclass(frozen=True, eq=False)
class MPCLog:
    r"""What :func:`run_mpc` records, step by step.

    Attributes
    ----------
    x : (K+1, 12) ndarray
        The recorded states :math:`x_0, \dots, x_K` (block order).
    u : (K, 3) ndarray
        The applied inputs.
    status, raw_status : tuple of str
        Solver status per step, normalised and as the back end said it.
    fallback : (K,) bool ndarray
    solve_s : (K,) ndarray
        Solve time per step [s].
    iterations : (K,) int ndarray
    cost : (K,) ndarray
        :math:`J^*(x_k)`.
    path : tuple of SolvePath or None
        The path that produced each step's input (:attr:`MPCStep.path`).
    """

    x: FloatArray
    u: FloatArray
    status: tuple[str, ...]
    raw_status: tuple[str, ...]
    fallback: npt.NDArray[np.bool_]
    solve_s: FloatArray
    iterations: npt.NDArray[np.int64]
    cost: FloatArray
    path: tuple[SolvePath | None, ...]


def run_mpc(
    mpc: TrackingMPC,
    x0: FloatArray,
    steps: int,
    advance: Callable[[int, FloatArray, FloatArray], FloatArray],
    measure: Callable[[int, FloatArray], FloatArray] | None = None,
) -> MPCLog:
    """The step-by-step MPC loop, the one both the outer-loop and the cascade simulations run.

    For ``k = 0, …, steps-1``: the controller is given ``measure(k, x_k)``
    (default ``x_k``), its input :math:`u_k` is recorded with the solver's
    outcome, and ``x_{k+1} = advance(k, x_k, u_k)``.

    Parameters
    ----------
    mpc : TrackingMPC
        Or any object with ``step(x, k) -> MPCStep``.
    x0 : (12,) ndarray
        The first recorded state.
    steps : int
        ``K``, already validated (:func:`run_length`).
    advance : callable
        The plant over one sample: the exact :math:`A_d x + B_d u`, a
        disturbed plant, or the cascade's RK4 integration.
    measure : callable, optional
        What the controller sees of :math:`x_k`.

    Returns
    -------
    MPCLog
    """
    K = steps
    xs = np.empty((K + 1, STATE_DIM))
    us = np.empty((K, 3))
    xs[0] = x0
    status: list[str] = []
    raw: list[str] = []
    paths: list[SolvePath | None] = []
    fallback = np.zeros(K, dtype=bool)
    solve_s = np.empty(K)
    iters = np.empty(K, dtype=np.int64)
    cost = np.empty(K)
    for k in range(K):
        st = mpc.step(xs[k] if measure is None else measure(k, xs[k]), k)
        u = np.asarray(st.u, dtype=np.float64)
        us[k] = u
        status.append(st.status)
        raw.append(str(getattr(st, "raw_status", st.status)))
        fallback[k] = st.fallback
        solve_s[k] = st.solve_s
        iters[k] = st.iterations
        cost[k] = st.cost
        paths.append(getattr(st, "path", None))
        xs[k + 1] = advance(k, xs[k], u)
    return MPCLog(xs, us, tuple(status), tuple(raw), fallback, solve_s, iters, cost, tuple(paths))


def outer_loop_result(
    log: MPCLog,
    mpc: TrackingMPC,
    *,
    controller: str,
    t_fine: FloatArray,
    a_d_fine: FloatArray,
    rho_fine: FloatArray,
    constraint_radius_fine: FloatArray,
    thrust_fine: FloatArray,
    T_max: float,
    delta: float,
    wall_s: float,
    extra: dict[str, Any],
) -> SimulationResult:
    r"""A :class:`SimulationResult` from a :class:`MPCLog` and the inter-sample signals (arrays made read-only).

    The set's gauge (:math:`\max_j|f_j^\top a_d(t)|`, or :math:`\|a_d(t)\|` for the ball), the stage cost and
    the terminal cost :math:`V(x_k)` are computed here, once for both simulations.
    """
    cert = mpc.certificate
    K = log.u.shape[0]
    xs, us = log.x, log.u
    gauge = np.asarray(cert.polytope.gauge(a_d_fine), dtype=np.float64)  # max_j |f_j a_d|, or ||a_d|| for the ball
    stage = np.einsum("ij,jk,ik->i", xs[:K], cert.Q, xs[:K]) + np.einsum("ij,jk,ik->i", us, cert.R, us)
    V = cert.terminal_cost(xs)
    for arr in (xs, us, log.fallback, log.solve_s, log.iterations, log.cost, a_d_fine, t_fine, rho_fine,
                constraint_radius_fine, gauge, thrust_fine, stage, V):
        arr.setflags(write=False)
    return SimulationResult(
        **{f.name: getattr(log, f.name) for f in dataclasses.fields(MPCLog)},
        controller=controller, backend=mpc.backend, t=cert.model.h * np.arange(K + 1), stage=stage, V=V, t_fine=t_fine, a_d_fine=a_d_fine,
        rho_fine=rho_fine, constraint_radius_fine=constraint_radius_fine, polytope_gauge_fine=gauge,
        thrust_fine=thrust_fine, T_max=T_max, delta=delta, wall_s=wall_s, extra=extra,
    )


def initial_error_at_rest(reference: Any, position: Any = (0.0, 0.0, 0.0)) -> FloatArray:
    r"""The initial error of a vehicle at rest at ``position`` (default: the world origin).

    :math:`\tilde p(0) = \bar p(0) - p(0)`, :math:`\tilde v(0) = \bar v(0)`,
    :math:`a_d(0) = \eta(0) = 0` (the origin lies in every
    :math:`\mathscr U_{0|0}`, so the filter start is admissible as Theorem 2
    requires).
    """
    p0 = as_float_array("position", position, (3,))
    x = np.zeros(STATE_DIM)
    x[POSITION] = reference.position(0.0)[0] - p0
    x[VELOCITY] = reference.velocity(0.0)[0]
    return x


@dataclass(frozen=True, eq=False)
class SimulationResult(MPCLog):
    """A closed-loop run of the outer loop: its :class:`MPCLog` and the figures computed from it.

    Attributes
    ----------
    controller : str
        Label (e.g. ``"c-mpc"``).
    backend : str
    t : (K+1,) ndarray
        Sample times.
    x : (K+1, 12) ndarray
        States (block order).
    u : (K, 3) ndarray
        Applied inputs.
    status : tuple of SolveStatus
        Solver status per step (see :class:`~mpccert.mpc.MPCStep`).
    raw_status : tuple of str
        The back end's own status word per step.
    fallback : (K,) bool ndarray
        Steps that used :math:`\\mathrm{sat}(Kx_k)`.
    solve_s : (K,) ndarray
        Solve time per step [s].
    cost : (K,) ndarray
        Optimal MPC cost :math:`J^*(x_k)` (NaN where the solve failed).
    stage : (K,) ndarray
        Stage cost :math:`x_k^\\top Q x_k + u_k^\\top R u_k`.
    V : (K+1,) ndarray
        Terminal cost :math:`V(x_k)`.
    t_fine : (M,) ndarray
        Fine time grid (samples and inter-sample points).
    a_d_fine : (M, 3) ndarray
        Exact :math:`a_d(t)` on the fine grid.
    rho_fine : (M,) ndarray
        :math:`\\rho(t)` on the fine grid.
    constraint_radius_fine : (M,) ndarray
        The radius the controller imposes over each interval, :math:`\\rho_{0|k}`.
    polytope_gauge_fine : (M,) ndarray
        :math:`\\max_j |f_j^\\top a_d(t)|`.
    thrust_fine : (M,) ndarray
        :math:`T(t)`.
    T_max, delta : float
    wall_s : float
        Wall time of the whole run [s].
    extra : dict
        Run-specific data (the disturbance, the cascade's settings).
    path : tuple of SolvePath or None
        The path that produced each step's input (:attr:`MPCStep.path`);
        empty when not recorded.
    """

    controller: str
    backend: str
    t: FloatArray
    stage: FloatArray
    V: FloatArray
    t_fine: FloatArray
    a_d_fine: FloatArray
    rho_fine: FloatArray
    constraint_radius_fine: FloatArray
    polytope_gauge_fine: FloatArray
    thrust_fine: FloatArray
    T_max: float
    delta: float
    wall_s: float
    extra: dict[str, Any] = field(default_factory=dict)

    # ------------------------------------------------------------ figures
    @property
    def rmse(self) -> FloatArray:
        """Root-mean-square position error per axis [m] over the samples."""
        return np.sqrt(np.mean(self.x[:, POSITION] ** 2, axis=0))

    @property
    def rmse_combined(self) -> float:
        """:math:`\\|\\text{rmse}\\|_2`, the paper's combined RMSE."""
        return float(np.linalg.norm(self.rmse))

    @property
    def min_polytope_margin(self) -> float:
        """:math:`\\min_t [\\rho_{0|k} - \\max_j|f_j^\\top a_d(t)|]` (Lemma 1), inter-sample included."""
        return float(np.min(self.constraint_radius_fine - self.polytope_gauge_fine))

    @property
    def min_ball_margin(self) -> float:
        """:math:`\\min_t [\\rho(t) - \\|a_d(t)\\|]`, inter-sample included."""
        return float(np.min(self.rho_fine - np.linalg.norm(self.a_d_fine, axis=1)))

    @property
    def min_thrust(self) -> float:
        """:math:`\\min_t T(t)` [m/s²]."""
        return float(np.min(self.thrust_fine))

    @property
    def max_thrust(self) -> float:
        """:math:`\\max_t T(t)` [m/s²]."""
        return float(np.max(self.thrust_fine))

    @property
    def cost_increase(self) -> FloatArray:
        """:math:`J^*(x_{k+1}) - J^*(x_k)`, ``(K-1,)``; Theorem 3's argument makes it :math:`\\le -\\ell(x_k, u_k)`."""
        return np.diff(self.cost)

    @property
    def max_cost_increase(self) -> float:
        """The largest :math:`J^*(x_{k+1}) - J^*(x_k)` (negative when the cost always decreases)."""
        inc = self.cost_increase
        inc = inc[np.isfinite(inc)]
        return float(np.max(inc)) if inc.size else math.nan

    @property
    def fallbacks(self) -> int:
        """Number of steps that used the fallback law."""
        return int(np.sum(self.fallback))

    @property
    def retries(self) -> int:
        """Number of steps solved by Clarabel's retry (path ``"retry"``; see ``TrackingMPC(retry=...)``)."""
        return int(sum(p is SolvePath.RETRY for p in self.path))

    @property
    def not_optimal(self) -> int:
        """Number of steps whose solver status was not ``OPTIMAL`` (each of them applied the fallback)."""
        return int(sum(s != SolveStatus.OPTIMAL for s in self.status))

    @property
    def inaccurate(self) -> int:
        """Deprecated alias of :attr:`not_optimal` (the JSON key ``"inaccurate"`` of ``summary()``)."""
        return self.not_optimal

    def checks(
        self,
        *,
        cost_rtol: float = 1e-6,
        cost_atol: float = 1e-8,
        constraint_tol: float = 1e-6,
        converge_ratio: float = 1e-2,
    ) -> tuple[Check, ...]:
        r"""The certificate's claims along this run.

        Parameters
        ----------
        cost_rtol, cost_atol : float, optional
            Solver allowance for the decrease of Theorem 3's proof (each
            check's margin is the signed distance to the exact bound, the
            allowance its separate ``tolerance``),
            :math:`J^*(x_{k+1}) - J^*(x_k) + \ell(x_k, u_k) \le
            \text{cost\_rtol}\,J^*(x_k) + \text{cost\_atol}`.  Defaults 1e-6
            and 1e-8 (Clarabel's gap tolerances are 1e-8 relative and
            absolute; once the error has converged to round-off the costs
            are far below the absolute one).
        constraint_tol : float, optional
            Slack allowed on the inter-sample constraints [m/s²]; default
            1e-6.  Clarabel's feasibility tolerance (1e-8 relative to the
            problem data) lets an active constraint be exceeded by about
            1e-8 m/s²; a thousandth of a micro-g is not a physical violation.
        converge_ratio : float, optional
            The error "converges" when :math:`\|x_K\| \le` this times
            :math:`\|x_0\|`.
        """
        ok = np.isfinite(self.cost)
        both = ok[:-1] & ok[1:]
        # decrease residual, in units of its solver allowance: the exact claim is <= 0, the allowance is 1
        excess = (self.cost[1:] - self.cost[:-1] + self.stage[:-1])[both]
        allowed = cost_rtol * np.abs(self.cost[:-1][both]) + cost_atol
        worst_dec = float(np.max(excess / allowed)) if excess.size else math.nan
        x0, xK = float(np.linalg.norm(self.x[0])), float(np.linalg.norm(self.x[-1]))
        cmp = Check.compare
        # Each margin is the signed distance to the exact bound; the solver's
        # round-off allowance is the separate tolerance (holds iff margin >= -tolerance).
        return (
            cmp("J*(x_k+1) - J*(x_k) + stage(x_k, u_k) <= 0 (worst k, in units of the solver allowance)",
                "Theorem 3 proof", worst_dec, "<=", 0.0, key="cost_decrease", tolerance=1.0),
            *self.constraint_checks(constraint_tol),
            cmp("error converges: ||x_K|| / ||x_0||", "Theorem 3 (UGAS)", xK / x0 if x0 > 0 else 0.0, "<=", converge_ratio,
                key="converges"),
            cmp("steps without an optimal solve", "solver outcome", float(self.not_optimal), "<=", 0.0, key="solver_optimal"),
        )

    def constraint_checks(self, constraint_tol: float) -> tuple[Check, ...]:
        r"""The inter-sample constraints: polytope (Lemma 1), ball (eq. TV cons coupled), thrust band.

        The thrust rule (paper note 45): :math:`\delta \le T(t) \le T_{\max}`.
        eq. (constraint) asks :math:`0 \le T`; the design promises the
        stronger :math:`T \ge \delta`, because :math:`\|a_d\| \le \rho(t)
        \le \bar T - \delta` gives :math:`T = \|a_d + \bar T\bar z_B\| \ge
        \bar T - \|a_d\| \ge \delta` (eq. R(t)), and the stronger claim is
        the one a run can confirm or refute.  Each margin is the signed
        distance to the exact bound; ``constraint_tol`` [m/s²] is an absolute
        allowance, the separate ``tolerance`` of the check.  The cascade uses
        the same checks (:meth:`~mpccert.cascade.CascadeResult.checks`).

        Parameters
        ----------
        constraint_tol : float
            Absolute slack [m/s²]; a negative value demands that much margin.

        Returns
        -------
        tuple of Check
            Keys ``polytope_inter_sample``, ``ball_inter_sample``, ``thrust_min``, ``thrust_max``.
        """
        tol = as_scalar("constraint_tol", constraint_tol)
        cmp = Check.compare
        return (
            cmp("a_d(t) inside rho_0|k P between samples (worst margin)", "Lemma 1", self.min_polytope_margin, ">=", 0.0,
                key="polytope_inter_sample", tolerance=tol),
            cmp("||a_d(t)|| <= rho(t) between samples (worst margin)", "eq. (TV cons coupled)", self.min_ball_margin,
                ">=", 0.0, key="ball_inter_sample", tolerance=tol),
            cmp("thrust T(t) >= delta (minimum, inter-sample)", "eq. (constraint), eq. (R(t))", self.min_thrust, ">=",
                self.delta, key="thrust_min", tolerance=tol),
            cmp("thrust T(t) <= T_max (maximum, inter-sample)", "eq. (constraint)", self.max_thrust, "<=", self.T_max,
                key="thrust_max", tolerance=tol),
        )

    def summary(self) -> dict[str, Any]:
        """The figures of the run as JSON-ready data (keys of ``mpccert simulate --json``)."""
        def num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {
            "controller": self.controller,
            "backend": self.backend,
            "rmse": [float(v) for v in self.rmse],
            "rmse_combined": self.rmse_combined,
            "min_polytope_margin": self.min_polytope_margin,
            "min_ball_margin": self.min_ball_margin,
            "min_thrust": self.min_thrust,
            "max_thrust": self.max_thrust,
            "max_cost_increase": num(self.max_cost_increase),
            "fallbacks": self.fallbacks,
            "not_optimal": self.not_optimal,
            "inaccurate": self.not_optimal,
            "retries": self.retries,
            "median_solve_ms": float(np.median(self.solve_s) * 1e3),
            "wall_s": self.wall_s,
            "checks": [c.to_dict() for c in self.checks()],
        }


def simulate_outer_loop(
    mpc: TrackingMPC,
    reference: Any,
    margin: Any,
    x0: Any,
    *,
    steps: int | None = None,
    controller: str = "",
    samples_per_interval: int = 20,
    disturbance: Any = None,
) -> SimulationResult:
    r"""Run the outer loop :math:`x_{k+1} = A_d x_k + B_d u_k` under the MPC.

    Parameters
    ----------
    mpc : TrackingMPC
        The controller (its certificate supplies the model and the radii).
    reference : FlatReference
        For :math:`\bar T(t)\bar z_B(t)` (thrust) along the run.
    margin : ThrustMargin
        For the true :math:`\rho(t)` between samples (for the Baseline, the
        *time-varying* margin, not the constant one the controller uses).
    x0 : (12,) array_like
        Initial error (block order), e.g. :func:`initial_error_at_rest`.
    steps : int, optional
        Number of MPC steps; default all the radii cover (the run).
    controller : str, optional
        A label for the result.
    samples_per_interval : int, optional
        Fine-grid points per sampling interval for the inter-sample checks
        (endpoints included); default 20.
    disturbance : object, optional
        A disturbed plant for robustness studies, e.g.
        :class:`~mpccert.sweeps.PlantDisturbance`.  The controller keeps the
        nominal model; the object supplies ``start(model, reference, K)``
        (called once), ``measure(k, x)`` (the state the MPC sees),
        ``step(k, x, u)`` (the next true state, instead of
        :math:`A_d x + B_d u`), ``thrust_gain`` (the plant's thrust per
        commanded thrust, applied to :math:`T(t)`) and ``describe()`` (stored
        in ``result.extra["disturbance"]``).  Default: none, the exact loop.

    Returns
    -------
    SimulationResult
    """
    x0 = as_float_array("x0", x0, (STATE_DIM,))
    S = as_positive_int("samples_per_interval", samples_per_interval)
    if S < 2:
        raise InvalidParameterError(f"samples_per_interval must be >= 2; got {S}.")
    K = run_length(mpc, steps)
    cert = mpc.certificate
    model = cert.model
    h, gamma = model.h, model.gamma
    t_start = time.perf_counter()

    if disturbance is not None:
        disturbance.start(model, reference, K)

    def advance(k: int, x: FloatArray, u: FloatArray) -> FloatArray:
        return model.A_d @ x + model.B_d @ u if disturbance is None else disturbance.step(k, x, u)

    log = run_mpc(mpc, x0, K, advance, None if disturbance is None else disturbance.measure)
    xs, us = log.x, log.u

    # exact inter-sample a_d(t), eq. (a(t) coupled)
    tau = np.linspace(0.0, h, S)
    a_c, b_c, r_c = filter_coefficients(tau, gamma)
    ad = (
        a_c[None, :, None] * xs[:K, None, ACCELERATION]
        + b_c[None, :, None] * xs[:K, None, FILTER]
        + r_c[None, :, None] * us[:, None, :]
    ).reshape(-1, 3)
    t_fine = (h * np.arange(K)[:, None] + tau[None, :]).ravel()
    rho_fine = margin.rho(t_fine)
    radius = np.repeat(np.asarray(cert.rho_k[:K]), S)
    thrust = np.linalg.norm(ad + reference.thrust_vector(t_fine), axis=1)
    if disturbance is not None:
        thrust = float(disturbance.thrust_gain) * thrust
    return outer_loop_result(
        log, mpc, controller=controller, t_fine=t_fine, a_d_fine=ad, rho_fine=rho_fine,
        constraint_radius_fine=radius, thrust_fine=thrust, T_max=margin.T_max, delta=margin.delta,
        wall_s=time.perf_counter() - t_start,
        extra={} if disturbance is None else {"disturbance": disturbance.describe()},
    )
