#!/usr/bin/env python3
r"""Per-step solve times of the outer-loop MPC of Theorem 3, back end against back end.

Usage::

    python benchmarks/mpc_speed.py [--json] [--steps K] [--repeat R]
        [--controllers c-mpc,d-mpc,baseline]
        [--backends cvxpy,fast,fast-ipm,active-set,casadi-ipopt,casadi-ipopt-cold]

(``pip install ".[bench]"`` for CasADi; without it the CasADi rows are
skipped with a note.)  See ``benchmarks/README.md`` for the columns.

For each controller of the bundled paper scenario the certificate is built
once, and the closed loop is run over the 25 s scenario (500 steps, from
``initial_error_at_rest(scenario.reference())``) with the ``"fast"`` back
end.  That run fixes the state trajectory :math:`x_k`; every back end is then
timed at those same :math:`x_k` (its own inputs are not applied), so the rows
are comparable step for step, and each back end's first input is compared
with the fast path's.

Back ends:

* ``fast`` -- :class:`mpccert.mpc.TrackingMPC` with ``backend="fast"``
  (the exact unconstrained screen first, Clarabel with the right-hand side
  rewritten when a constraint is active); time = wall time of
  ``mpc.step(x, k)``; ``screened`` counts the steps the screen solved and
  ``ipm_ms`` is the median over the others;
* ``fast-ipm`` -- the same without the screen (``screen=False``): every
  step by Clarabel;
* ``active-set`` -- ``TrackingMPC(backend="active-set")``: the screen
  (skipped after a step with an active constraint), then SQP on the
  condensed problem with DAQP, warm-started from the previous step (the
  pass runs in step order, so step ``k`` warm-starts from the timed step
  ``k - 1``);
* ``cvxpy`` -- ``TrackingMPC(backend="cvxpy")`` (DPP problem, Clarabel);
  time = wall time of ``mpc.step(x, k)``;
* ``casadi-ipopt`` -- the same problem in ``casadi.Opti`` with multiple
  shooting, solved by ipopt, warm-started with the shifted previous
  solution (the setup the paper describes); time = setting the parameters
  and the initial guess plus ``opti.solve()``;
* ``casadi-ipopt-cold`` -- the same, with a guess that uses no previous
  solution (the current state held over the horizon, zero inputs).

Every row also has statistics over the **active steps** alone: the steps
where the reference run's optimum has an active constraint (the fast path's
screen declined them), and ``max_kkt``, the largest relative KKT residual
(:func:`mpccert._active_set.kkt_residual`) over the run: with the back end's
own multipliers when it reports them (``MPCStep.kkt_residual``: the screen,
the active-set path, Clarabel's duals on the fast path), otherwise
(cvxpy, CasADi) with multipliers fitted a posteriori by non-negative least
squares on the rows within 1e-6 of their bound (:func:`posterior_kkt`).

Each back end is built and solved once at :math:`(x_0, 0)` before its timed
pass (cvxpy compiles its problem and CasADi builds the ipopt solver there);
that time is reported as ``setup_s`` and is not in the step statistics.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import sys
import textwrap
import time
from collections import Counter
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

CONTROLLERS = ("c-mpc", "d-mpc", "baseline")
BACKENDS = ("cvxpy", "fast", "fast-ipm", "active-set", "casadi-ipopt", "casadi-ipopt-cold")
DEFAULT_BACKENDS = BACKENDS
CASADI_BACKENDS = ("casadi-ipopt", "casadi-ipopt-cold")
AGREE_TOL = 1e-4
"""Max-norm tolerance on the first input for 'agrees with the fast path'."""
TRANSIENT_FRACTION = 1e-3
"""Steps with ||x_k|| >= this times ||x_0|| form the transient, reported beside the whole run: on
the paper scenario the error decays to ~1e-21 by the end, so most of the 500 steps solve an
almost-zero state, where the solvers' iteration counts differ from the transient's."""

PAPER_AVG_MS = {"c-mpc": 27.3, "d-mpc": 3.3, "baseline": 0.25}
"""Average MPC time of the paper's Table (CasADi, MATLAB R2022b, i7-10750H @ 2.60 GHz)."""

IPOPT_OPTIONS = {"print_level": 0, "sb": "yes", "tol": 1e-8}
CASADI_OPTIONS = {"print_time": False, "record_time": True, "expand": True}


# --------------------------------------------------------------------------- CasADi
def casadi_module() -> Any | None:
    """The casadi module, or None when it is not installed."""
    try:
        import casadi
    except ImportError:
        return None
    return casadi


@dataclass
class CasadiStep:
    """One ipopt solve of :class:`CasadiMPC`."""

    u: np.ndarray
    success: bool
    status: str
    iterations: int
    wall_s: float
    ipopt_s: float
    x_pred: np.ndarray | None
    u_pred: np.ndarray | None


class CasadiMPC:
    r"""Theorem 3's MPC in ``casadi.Opti`` with multiple shooting, solved by ipopt.

    Variables :math:`X \in \mathbb R^{12\times(N+1)}`, :math:`U \in \mathbb
    R^{3\times N}`; parameters :math:`x_0` and the radii
    :math:`\rho_{0..N|k}`.  Constraints: :math:`X_0 = x_0`, the dynamics
    :math:`X_{i+1} = A_d X_i + B_d U_i`, and the polytope rows
    :math:`|F u_i| \le \rho_i`, :math:`|F a_{d,i+1}| \le \rho_{i+1}`,
    :math:`|F \eta_{i+1}| \le \rho_{i+1}` (the same rows as the library's
    back ends).  Cost :math:`\sum_{i<N} x_i^\top Q x_i + u_i^\top R u_i +
    \Theta x_N^\top M_q x_N + \Theta\lambda (x_N^\top M_c x_N)^{3/2}`, the
    power written as ``casadi.power(bilin(M_c, x_N, x_N), 1.5)`` (no
    smoothing: its gradient is 0 at :math:`x_N = 0` but its Hessian there is
    :math:`0\cdot\infty`, so an initial guess with :math:`x_N = 0` makes
    ipopt stop with ``Invalid_Number_Detected``).  The problem is not
    scaled (ipopt applies its own gradient-based scaling).

    Built once; :meth:`step` sets the parameters and the initial guess and
    calls ``opti.solve()``.
    """

    def __init__(self, cert: Any, *, ipopt_options: dict[str, Any] | None = None,
                 casadi_options: dict[str, Any] | None = None) -> None:
        ca = casadi_module()
        if ca is None:
            raise ImportError("casadi is not installed (pip install '.[bench]')")
        from mpccert.layout import ACCELERATION, FILTER, INPUT_DIM, STATE_DIM

        self._ca = ca
        self.cert = cert
        N = self.N = int(cert.horizon)
        self.n, self.m = STATE_DIM, INPUT_DIM
        F = ca.DM(np.asarray(cert.polytope.rows))
        A, B = ca.DM(np.asarray(cert.A_d)), ca.DM(np.asarray(cert.B_d))
        Q, R = ca.DM(np.asarray(cert.Q)), ca.DM(np.asarray(cert.R))
        M_q, M_c = ca.DM(np.asarray(cert.M_q)), ca.DM(np.asarray(cert.M_c))

        opti = ca.Opti()
        X = opti.variable(STATE_DIM, N + 1)
        U = opti.variable(INPUT_DIM, N)
        x0 = opti.parameter(STATE_DIM)
        rho = opti.parameter(N + 1)
        opti.subject_to(X[:, 0] == x0)
        cost = 0
        for i in range(N):
            opti.subject_to(X[:, i + 1] == A @ X[:, i] + B @ U[:, i])
            opti.subject_to(opti.bounded(-rho[i], F @ U[:, i], rho[i]))
            opti.subject_to(opti.bounded(-rho[i + 1], F @ X[ACCELERATION, i + 1], rho[i + 1]))
            opti.subject_to(opti.bounded(-rho[i + 1], F @ X[FILTER, i + 1], rho[i + 1]))
            cost = cost + ca.bilin(Q, X[:, i], X[:, i]) + ca.bilin(R, U[:, i], U[:, i])
        xN = X[:, N]
        theta, lam = float(cert.theta), float(cert.lam)
        cost = cost + theta * ca.bilin(M_q, xN, xN) + theta * lam * ca.power(ca.bilin(M_c, xN, xN), 1.5)
        opti.minimize(cost)
        opti.solver(
            "ipopt",
            {**CASADI_OPTIONS, **(casadi_options or {})},
            {**IPOPT_OPTIONS, **(ipopt_options or {})},
        )
        self.opti, self.X, self.U, self.x0, self.rho = opti, X, U, x0, rho
        self._prev: tuple[np.ndarray, np.ndarray] | None = None

    def reset(self) -> None:
        """Forget the previous solution (the next warm step starts cold)."""
        self._prev = None

    def guess(self, x: np.ndarray, mode: str) -> tuple[np.ndarray, np.ndarray]:
        """Initial guess ``(X, U)``: ``"shift"`` (previous solution shifted by one step;
        ``"hold"`` when there is none), ``"hold"`` (x held, U = 0) or ``"zeros"``."""
        N = self.N
        if mode == "shift" and self._prev is not None:
            Xp, Up = self._prev
            Xg = np.hstack([Xp[:, 1:], Xp[:, -1:]])
            Xg[:, 0] = x
            Ug = np.hstack([Up[:, 1:], Up[:, -1:]])
            return Xg, Ug
        if mode == "zeros":
            return np.zeros((self.n, N + 1)), np.zeros((self.m, N))
        if mode not in ("shift", "hold"):
            raise ValueError(f"unknown guess mode {mode!r}")
        return np.tile(np.asarray(x, dtype=float)[:, None], (1, N + 1)), np.zeros((self.m, N))

    def step(self, x: Any, k: int, *, guess: str = "shift") -> CasadiStep:
        """Solve at sample ``k`` from state ``x``; the timed part is parameters + guess + ``opti.solve()``."""
        opti = self.opti
        x = np.asarray(x, dtype=float)
        rho = np.asarray(self.cert.rho_k[k : k + self.N + 1], dtype=float)
        t0 = time.perf_counter()
        opti.set_value(self.x0, x)
        opti.set_value(self.rho, rho)
        Xg, Ug = self.guess(x, guess)
        opti.set_initial(self.X, Xg)
        opti.set_initial(self.U, Ug)
        try:
            sol = opti.solve()
            ok = True
        except RuntimeError:
            sol, ok = None, False
        wall = time.perf_counter() - t0
        stats = opti.stats()
        status = str(stats.get("return_status", "unknown"))
        iters = int(stats.get("iter_count", -1))
        ipopt_s = float(stats.get("t_wall_total", math.nan))
        if ok and sol is not None:
            Xv = np.asarray(sol.value(self.X), dtype=float).reshape(self.n, self.N + 1)
            Uv = np.asarray(sol.value(self.U), dtype=float).reshape(self.m, self.N)
            self._prev = (Xv, Uv)
            return CasadiStep(Uv[:, 0].copy(), True, status, iters, wall, ipopt_s, Xv.T, Uv.T)
        self._prev = None
        return CasadiStep(np.full(self.m, np.nan), False, status, iters, wall, ipopt_s, None, None)


# --------------------------------------------------------------------------- runs
@dataclass
class BackendRun:
    """The timed pass of one back end along the reference trajectory."""

    controller: str
    backend: str
    times_s: np.ndarray
    failed: int
    agree: int
    compared: int
    max_abs_du: float
    iterations: np.ndarray
    inner_s: np.ndarray
    statuses: Counter
    setup_s: float
    max_rel_dJ: float = math.nan
    max_violation: float = math.nan
    transient: np.ndarray | None = None
    screened: np.ndarray | None = None
    active: np.ndarray | None = None
    kkt: np.ndarray | None = None
    paths: Counter | None = None

    def _subset_ms(self, mask: np.ndarray | None, q: float = 50) -> float | None:
        if mask is None or not np.any(mask):
            return None
        return float(np.percentile(self.times_s[mask], q) * 1e3)

    @property
    def steps(self) -> int:
        return int(self.times_s.size)

    def ms(self, q: float | None = None) -> float:
        t = self.times_s * 1e3
        return float(np.mean(t)) if q is None else float(np.percentile(t, q))

    def to_dict(self) -> dict[str, Any]:
        it = self.iterations[self.iterations >= 0]
        inner = self.inner_s[np.isfinite(self.inner_s)]
        return {
            "controller": self.controller,
            "backend": self.backend,
            "median_ms": self.ms(50),
            "p95_ms": self.ms(95),
            "mean_ms": self.ms(),
            "max_ms": float(np.max(self.times_s) * 1e3),
            "steps": self.steps,
            "failed": int(self.failed),
            "agree": int(self.agree),
            "compared": int(self.compared),
            "max_abs_du": None if not math.isfinite(self.max_abs_du) else float(self.max_abs_du),
            "iterations_median": float(np.median(it)) if it.size else None,
            "iterations_max": int(np.max(it)) if it.size else None,
            "inner_median_ms": float(np.median(inner) * 1e3) if inner.size else None,
            "transient_steps": int(np.sum(self.transient)) if self.transient is not None else None,
            "transient_median_ms": self._subset_ms(self.transient),
            "settled_median_ms": self._subset_ms(None if self.transient is None else ~self.transient),
            "screened_steps": int(np.sum(self.screened)) if self.screened is not None else None,
            "ipm_median_ms": self._subset_ms(None if self.screened is None else ~self.screened),
            "active_steps": int(np.sum(self.active)) if self.active is not None else None,
            "active_median_ms": self._subset_ms(self.active),
            "active_p95_ms": self._subset_ms(self.active, 95),
            "max_kkt": _max_finite(self.kkt),
            "kkt_unknown_steps": int(np.sum(~np.isfinite(self.kkt))) if self.kkt is not None else None,
            "paths": dict(self.paths) if self.paths is not None else None,
            "max_rel_dJ": None if not math.isfinite(self.max_rel_dJ) else float(self.max_rel_dJ),
            "max_violation": None if not math.isfinite(self.max_violation) else float(self.max_violation),
            "setup_s": float(self.setup_s),
            "statuses": dict(self.statuses),
            "paper_avg_ms": PAPER_AVG_MS.get(self.controller),
        }


def _max_finite(a: np.ndarray | None) -> float | None:
    if a is None:
        return None
    f = a[np.isfinite(a)]
    return float(np.max(f)) if f.size else None


@dataclass
class Reference:
    """The fast-path closed loop that fixes the states."""

    x: np.ndarray  # (K, 12) states x_0 .. x_{K-1}
    u: np.ndarray  # (K, 3) fast-path inputs
    optimal: np.ndarray  # (K,) bool
    cost: np.ndarray  # (K,) fast-path optimal cost J*(x_k)
    active: np.ndarray | None = None  # (K,) bool: a constraint is active at the optimum (the screen declined)
    condensed: Any = None  # the condensed problem (for posterior_kkt)
    rho: np.ndarray | None = None  # (K, N+1) radii

    @property
    def transient(self) -> np.ndarray:
        """Steps with ||x_k|| >= TRANSIENT_FRACTION ||x_0||."""
        n = np.linalg.norm(self.x, axis=1)
        return n >= TRANSIENT_FRACTION * n[0]


def _progress(quiet: bool, msg: str) -> None:
    if not quiet:
        print(msg, file=sys.stderr, flush=True)


def _new_acc() -> dict[str, Any]:
    return {"agree": 0, "compared": 0, "max_du": math.nan, "max_dJ": math.nan, "max_viol": math.nan}


def _nanmax(a: float, b: float) -> float:
    return b if math.isnan(a) else max(a, b)


def posterior_kkt(cond: Any, x0: np.ndarray, rho: np.ndarray, u_pred: np.ndarray, rel_slack: float = 1e-6) -> float:
    """The KKT residual of a solution that reports no multipliers, with multipliers fitted to it.

    The rows within ``rel_slack`` (relative to the radius) of a bound are
    taken as active on that side; their non-negative multipliers minimise the
    stationarity residual (``scipy.optimize.nnls``); the result is
    :func:`mpccert._active_set.kkt_residual` with those multipliers.  Other
    rows get zero multipliers.
    """
    from scipy.optimize import nnls

    from mpccert._active_set import kkt_residual

    U = np.asarray(u_pred, dtype=float).ravel()
    r, lo, hi = cond.bounds(x0, rho)
    v = cond.C @ U
    up = (hi - v) <= rel_slack * r
    lw = ((v - lo) <= rel_slack * r) & ~up
    g, y0 = cond.parts(x0)
    grad = sum(cond.gradient_terms(U, g, y0))
    lam = np.zeros(cond.C.shape[0])
    if np.any(up) or np.any(lw):
        A = np.hstack([cond.C[up].T, -cond.C[lw].T])
        mu, _ = nnls(A, -grad, maxiter=50 * A.shape[1])
        nu = int(np.sum(up))
        lam[up] = mu[:nu]
        lam[lw] = -mu[nu:]
    return kkt_residual(cond, U, lam, x0, rho)


def _kkt_of(ref: Reference, k: int, own: float, ok: bool, u_pred: np.ndarray | None) -> float:
    if not ok or u_pred is None:
        return math.nan
    if math.isfinite(own):
        return own
    if ref.condensed is None or ref.rho is None:
        return math.nan
    return posterior_kkt(ref.condensed, ref.x[k], ref.rho[k], u_pred)


def cost(cert: Any, x_pred: np.ndarray, u_pred: np.ndarray) -> float:
    """J of Theorem 3's problem for a prediction ((N+1, 12) states, (N, 3) inputs)."""
    stage = np.einsum("ij,jk,ik->", x_pred[:-1], cert.Q, x_pred[:-1]) + np.einsum("ij,jk,ik->", u_pred, cert.R, u_pred)
    return float(stage + cert.terminal_cost(x_pred[-1]))


def violation(cert: Any, k: int, x_pred: np.ndarray, u_pred: np.ndarray) -> float:
    """Largest violation of the polytope rows and the dynamics by a prediction (<= 0 when feasible)."""
    from mpccert.layout import ACCELERATION, FILTER

    F = np.asarray(cert.polytope.rows)
    rho = np.asarray(cert.rho_k[k : k + cert.horizon + 1])
    g = max(
        float(np.max(np.abs(u_pred @ F.T) - rho[:-1, None])),
        float(np.max(np.abs(x_pred[1:, ACCELERATION] @ F.T) - rho[1:, None])),
        float(np.max(np.abs(x_pred[1:, FILTER] @ F.T) - rho[1:, None])),
    )
    dyn = float(np.max(np.abs(x_pred[1:] - x_pred[:-1] @ cert.A_d.T - u_pred @ cert.B_d.T)))
    return max(g, dyn)


def _compare(cert: Any, u: np.ndarray, ok: bool, ref: Reference, k: int, acc: dict[str, Any],
             x_pred: np.ndarray | None, u_pred: np.ndarray | None) -> None:
    if ok and x_pred is not None and u_pred is not None:
        acc["max_viol"] = _nanmax(acc["max_viol"], violation(cert, k, x_pred, u_pred))
    if not ref.optimal[k]:
        return
    acc["compared"] += 1
    if ok:
        du = float(np.max(np.abs(u - ref.u[k])))
        acc["max_du"] = _nanmax(acc["max_du"], du)
        if du <= AGREE_TOL:
            acc["agree"] += 1
        if x_pred is not None and u_pred is not None and math.isfinite(ref.cost[k]):
            dJ = abs(cost(cert, x_pred, u_pred) - ref.cost[k]) / max(abs(ref.cost[k]), 1.0)
            acc["max_dJ"] = _nanmax(acc["max_dJ"], dJ)


def time_tracking_mpc(controller: str, cert: Any, backend: str, ref: Reference, repeat: int = 1) -> BackendRun:
    """Time ``TrackingMPC(cert, backend=...).step(x_k, k)`` at the reference states.

    With ``repeat > 1`` the pass is repeated and each step's time is its minimum over the passes
    (a filter for load from other processes); everything else comes from the first pass.
    """
    from mpccert.mpc import TrackingMPC

    t0 = time.perf_counter()
    if backend == "fast-ipm":  # the fast path without its unconstrained screen: every step by Clarabel
        mpc = TrackingMPC(cert, backend="fast", screen=False)
    else:
        mpc = TrackingMPC(cert, backend=backend)
    mpc.step(ref.x[0], 0)  # cvxpy compiles here
    mpc.reset()  # the timed pass starts cold (the active-set back end warm-starts along it)
    setup = time.perf_counter() - t0
    K = ref.x.shape[0]
    times, inner = np.empty(K), np.empty(K)
    iters = np.empty(K, dtype=np.int64)
    statuses: Counter = Counter()
    screened = np.zeros(K, dtype=bool)
    kkt = np.full(K, math.nan)
    paths: Counter = Counter()
    failed = 0
    acc = _new_acc()
    for k in range(K):
        x = ref.x[k]
        t = time.perf_counter()
        st = mpc.step(x, k)
        times[k] = time.perf_counter() - t
        inner[k] = st.solve_s
        iters[k] = st.iterations
        statuses[f"{st.status} via {st.path}"] += 1
        screened[k] = st.path == "screen"
        paths[st.path] += 1
        ok = st.status == "optimal" and not st.fallback
        failed += not ok
        kkt[k] = _kkt_of(ref, k, st.kkt_residual, ok, st.u_pred)
        _compare(cert, st.u, ok, ref, k, acc, st.x_pred, st.u_pred)
    for _ in range(repeat - 1):
        mpc.reset()
        for k in range(K):
            t = time.perf_counter()
            st = mpc.step(ref.x[k], k)
            times[k] = min(times[k], time.perf_counter() - t)
            inner[k] = min(inner[k], st.solve_s)
    return BackendRun(controller, backend, times, failed, acc["agree"], acc["compared"],
                      acc["max_du"], iters, inner, statuses, setup, acc["max_dJ"], acc["max_viol"], ref.transient,
                      screened, ref.active, kkt, paths)


def time_casadi(controller: str, cas: CasadiMPC, backend: str, ref: Reference, setup_s: float,
                repeat: int = 1) -> BackendRun:
    """Time :meth:`CasadiMPC.step` at the reference states, warm (shifted) or cold (held state).

    ``repeat`` as in :func:`time_tracking_mpc` (each pass starts cold and warm-starts along the run).
    """
    mode = "shift" if backend == "casadi-ipopt" else "hold"
    cas.reset()
    K = ref.x.shape[0]
    times, inner = np.empty(K), np.empty(K)
    iters = np.empty(K, dtype=np.int64)
    statuses: Counter = Counter()
    kkt = np.full(K, math.nan)
    failed = 0
    acc = _new_acc()
    for k in range(K):
        st = cas.step(ref.x[k], k, guess=mode)
        times[k] = st.wall_s
        inner[k] = st.ipopt_s
        iters[k] = st.iterations
        statuses[st.status] += 1
        failed += not st.success
        kkt[k] = _kkt_of(ref, k, math.nan, st.success, st.u_pred)
        _compare(cas.cert, st.u, st.success, ref, k, acc, st.x_pred, st.u_pred)
    for _ in range(repeat - 1):
        cas.reset()
        for k in range(K):
            st = cas.step(ref.x[k], k, guess=mode)
            times[k] = min(times[k], st.wall_s)
            inner[k] = min(inner[k], st.ipopt_s)
    return BackendRun(controller, backend, times, failed, acc["agree"], acc["compared"],
                      acc["max_du"], iters, inner, statuses, setup_s, acc["max_dJ"], acc["max_viol"], ref.transient,
                      None, ref.active, kkt)


def reference_run(cert: Any, scenario: Any, steps: int | None, controller: str) -> tuple[Reference, int]:
    """The fast-path closed loop from rest; returns the states and the number of steps."""
    from mpccert.mpc import TrackingMPC
    from mpccert.simulate import initial_error_at_rest, simulate_outer_loop

    mpc = TrackingMPC(cert, backend="fast")
    K = mpc.steps if steps is None else int(steps)
    if not 1 <= K <= mpc.steps:
        raise SystemExit(f"--steps must lie in [1, {mpc.steps}]; got {K}")
    ref = scenario.reference()
    res = simulate_outer_loop(mpc, ref, scenario.margin(), initial_error_at_rest(ref), steps=K, controller=controller)
    optimal = np.array([s == "optimal" for s in res.status]) & ~np.asarray(res.fallback)
    active = np.array([p != "screen" for p in res.path])
    rho = np.array([mpc.radii(k) for k in range(K)])
    return Reference(np.array(res.x[:K]), np.array(res.u), optimal, np.array(res.cost), active,
                     mpc._condensed, rho), K


def run(controllers: Sequence[str], backends: Sequence[str], steps: int | None, *, repeat: int = 1,
        quiet: bool = False) -> tuple[list[BackendRun], list[str]]:
    """Run the benchmark; returns the runs and notes (skips, statuses)."""
    import mpccert
    from mpccert.scenario import controller_certificate

    notes: list[str] = []
    ca = casadi_module()
    want_casadi = [b for b in backends if b in CASADI_BACKENDS]
    if want_casadi and ca is None:
        notes.append("casadi is not installed (pip install '.[bench]'): skipping the "
                     + ", ".join(want_casadi) + " rows.")
        backends = [b for b in backends if b not in CASADI_BACKENDS]
    scenario = mpccert.paper_scenario()
    runs: list[BackendRun] = []
    for c in controllers:
        t0 = time.perf_counter()
        cert = controller_certificate(scenario, c)
        _progress(quiet, f"[{c}] certificate built in {time.perf_counter() - t0:.2f} s")
        t0 = time.perf_counter()
        ref, K = reference_run(cert, scenario, steps, c)
        n_bad = int(np.sum(~ref.optimal))
        _progress(quiet, f"[{c}] reference closed loop (fast): {K} steps in {time.perf_counter() - t0:.2f} s, "
                         f"{n_bad} without an optimal solve")
        if n_bad:
            notes.append(f"{c}: the fast reference run had {n_bad} step(s) without an optimal solve "
                         "(fallback sat(Kx) applied); those steps are left out of 'agree'.")
        cas: CasadiMPC | None = None
        cas_setup = math.nan
        for b in backends:
            t0 = time.perf_counter()
            if b in CASADI_BACKENDS:
                if cas is None:
                    t1 = time.perf_counter()
                    cas = CasadiMPC(cert)
                    cas.step(ref.x[0], 0, guess="hold")  # builds the ipopt solver
                    cas_setup = time.perf_counter() - t1
                    z = cas.step(ref.x[0], 0, guess="zeros")
                    notes.append(f"{c}: casadi-ipopt from the all-zero initial guess at k=0: {z.status} "
                                 f"after {z.iterations} iterations (the Hessian of (x'M_c x)^1.5 is NaN at x_N = 0); "
                                 "hence the cold row starts from the held state.")
                r = time_casadi(c, cas, b, ref, cas_setup, repeat)
            else:
                r = time_tracking_mpc(c, cert, b, ref, repeat)
            runs.append(r)
            _progress(quiet, f"[{c}] {b}: {r.steps} steps in {time.perf_counter() - t0:.2f} s, "
                             f"median {r.ms(50):.3f} ms, failed {r.failed}")
    for r in runs:
        plain = ("Solve_Succeeded", "optimal via screen", "optimal via active-set", "optimal via interior-point")
        bad = {s: n for s, n in r.statuses.items() if s not in plain}
        if bad:
            notes.append(f"{r.controller} {r.backend}: statuses other than a plain optimal: {bad}")
    return runs, notes


# --------------------------------------------------------------------------- report
def _version(mod: str) -> str:
    try:
        m = __import__(mod)
    except ImportError:
        return "not installed"
    return str(getattr(m, "__version__", "?"))


def machine_facts() -> dict[str, Any]:
    """CPU model, core counts and library versions."""
    cpu = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count() or 0
    return {
        "date": _dt.datetime.now().strftime("%Y-%m-%d %H:%M"),
        "cpu": cpu,
        "cores": os.cpu_count(),
        "usable_cores": usable,
        "loadavg": os.getloadavg() if hasattr(os, "getloadavg") else None,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "versions": {m: _version(m) for m in ("mpccert", "numpy", "scipy", "clarabel", "cvxpy", "casadi")},
    }


def _fmt(v: float | None, digits: int = 3) -> str:
    if v is None or not math.isfinite(v):
        return "-"
    return f"{v:.{digits}f}"


def _sci(v: float | None) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.1e}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    w = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]
    line = lambda cells: "  ".join(c.rjust(w[i]) if i > 1 else c.ljust(w[i]) for i, c in enumerate(cells))  # noqa: E731
    return "\n".join([line(header), line(["-" * x for x in w]), *(line(r) for r in rows)])


def targets(runs: Sequence[BackendRun]) -> list[tuple[str, str, str]]:
    """The targets of issue 13 for the active-set back end: (name, measured, PASS|MISS|n/a)."""
    by = {(r.controller, r.backend): r for r in runs}
    d = {key: r.to_dict() for key, r in by.items()}
    out: list[tuple[str, str, str]] = []

    def verdict(v: float | None, ok: bool) -> str:
        return "n/a" if v is None else ("PASS" if ok else "MISS")

    for ctrl, key, limit in (("c-mpc", "active_median_ms", 1.5), ("c-mpc", "active_p95_ms", 2.5),
                             ("d-mpc", "active_median_ms", 1.0)):
        row = d.get((ctrl, "active-set"))
        v = row[key] if row else None
        what = "median" if "median" in key else "p95"
        out.append((f"{ctrl.upper()} active-set {what} over the active steps <= {limit} ms",
                    f"{_fmt(v)} ms ({row['active_steps']} steps)" if row and v is not None else "not run",
                    verdict(v, v is not None and v <= limit)))
    for ctrl in CONTROLLERS:
        a, c = d.get((ctrl, "active-set")), d.get((ctrl, "casadi-ipopt"))
        ratio = (c["active_median_ms"] / a["active_median_ms"]
                 if a and c and a["active_median_ms"] and c["active_median_ms"] else None)
        out.append((f"{ctrl.upper()} active-set >= 10x faster than casadi-ipopt on the active steps (medians)",
                    f"{ratio:.1f}x" if ratio is not None else "not run", verdict(ratio, ratio is not None and ratio >= 10)))
    for ctrl in CONTROLLERS:
        a, f = d.get((ctrl, "active-set")), d.get((ctrl, "fast"))
        ok = a is not None and f is not None
        out.append((f"{ctrl.upper()} active-set whole-run median no worse than fast",
                    f"{_fmt(a['median_ms'])} vs {_fmt(f['median_ms'])} ms" if ok else "not run",
                    "n/a" if not ok else ("PASS" if a["median_ms"] <= f["median_ms"] else "MISS")))
    for ctrl in CONTROLLERS:
        a = d.get((ctrl, "active-set"))
        if a is None:
            out.append((f"{ctrl.upper()} active-set max KKT residual <= 1e-9, 0 fallbacks", "not run", "n/a"))
            continue
        fallbacks = (a["paths"] or {}).get("fallback", 0)
        ipm = sum((a["paths"] or {}).get(p, 0) for p in ("interior-point", "retry"))
        mk = a["max_kkt"]
        ok = mk is not None and mk <= 1e-9 and fallbacks == 0 and a["kkt_unknown_steps"] == 0
        out.append((f"{ctrl.upper()} active-set max KKT residual <= 1e-9 on every step, 0 fallbacks",
                    f"max_kkt {_sci(mk)}, {fallbacks} fallbacks, {ipm} steps handed to the interior point",
                    "PASS" if ok else "MISS"))
    return out


def report(runs: Sequence[BackendRun], notes: Sequence[str], facts: dict[str, Any]) -> str:
    """The human-readable report."""
    v = facts["versions"]
    lines = [
        "MPC solve time per step, paper scenario, all back ends at the fast path's closed-loop states",
        f"date {facts['date']}; CPU {facts['cpu']}; cores {facts['cores']} (usable {facts['usable_cores']}); "
        f"Python {facts['python']}"
        + (f"; load average (1 min) at the start {facts['loadavg_start'][0]:.2f}, at the end {facts['loadavg'][0]:.2f}"
           if facts.get("loadavg") and facts.get("loadavg_start") else "")
        + f"; repeat {facts.get('repeat', 1)}",
        "versions: " + ", ".join(f"{k} {v[k]}" for k in v),
        f"casadi-ipopt options: {IPOPT_OPTIONS}, Opti {CASADI_OPTIONS}",
        "",
    ]
    fast_med = {r.controller: r.ms(50) for r in runs if r.backend == "fast"}
    header = ["controller", "backend", "median_ms", "p95_ms", "mean_ms", "max_ms", "steps", "failed",
              "agree", "max_du", "max_dJ", "viol", "iters", "inner_ms", "x_fast", "trans_ms", "settled_ms",
              "screened", "ipm_ms", "active", "act_ms", "act_p95", "max_kkt", "setup_s"]
    rows = []
    for r in runs:
        d = r.to_dict()
        fm = fast_med.get(r.controller)
        rows.append([
            r.controller, r.backend, _fmt(d["median_ms"]), _fmt(d["p95_ms"]), _fmt(d["mean_ms"]), _fmt(d["max_ms"]),
            str(r.steps), str(r.failed), f"{r.agree}/{r.compared}",
            _sci(r.max_abs_du), _sci(r.max_rel_dJ), _sci(r.max_violation),
            _fmt(d["iterations_median"], 0), _fmt(d["inner_median_ms"]),
            _fmt(d["median_ms"] / fm, 2) if fm else "-",
            _fmt(d["transient_median_ms"]), _fmt(d["settled_median_ms"]),
            "-" if d["screened_steps"] is None else str(d["screened_steps"]), _fmt(d["ipm_median_ms"]),
            "-" if d["active_steps"] is None else str(d["active_steps"]), _fmt(d["active_median_ms"]),
            _fmt(d["active_p95_ms"]), _sci(d["max_kkt"]), _fmt(r.setup_s, 2),
        ])
    lines += [_table(header, rows), ""]

    by = {(r.controller, r.backend): r for r in runs}
    ctrls = list(dict.fromkeys(r.controller for r in runs))
    header2 = ["controller", "fast_ms", "cvxpy_ms", "casadi_ms", "cold_ms", "cvxpy/fast", "casadi/fast",
               "casadi/fast_trans", "fast_mean_ms", "casadi_mean_ms", "paper_avg_ms"]
    rows2 = []
    ratio = lambda a, b: _fmt(a / b, 1) + "x" if a and b else "-"  # noqa: E731
    for c in ctrls:
        g = lambda b, q=50: by[(c, b)].ms(q) if (c, b) in by else None  # noqa: E731
        tr = lambda b: by[(c, b)].to_dict()["transient_median_ms"] if (c, b) in by else None  # noqa: E731
        f, cv, cw, cc = g("fast"), g("cvxpy"), g("casadi-ipopt"), g("casadi-ipopt-cold")
        rows2.append([
            c, _fmt(f), _fmt(cv), _fmt(cw), _fmt(cc), ratio(cv, f), ratio(cw, f),
            ratio(tr("casadi-ipopt"), tr("fast")),
            _fmt(g("fast", None)), _fmt(g("casadi-ipopt", None)), _fmt(PAPER_AVG_MS[c], 2),
        ])
    lines += ["Side by side (medians unless 'mean'; casadi = the warm-started casadi-ipopt row; _trans = medians over "
              "the transient steps; paper_avg_ms = the paper's average, CasADi in MATLAB on an i7-10750H, "
              "not this machine):", _table(header2, rows2), ""]
    header3 = ["controller", "active", "as_ms", "as_p95", "fast_ms", "fast_p95", "cvxpy_ms", "casadi_ms",
               "fast/as", "casadi/as", "as_kkt", "fast_kkt", "cvxpy_kkt", "casadi_kkt"]
    rows3 = []
    for c in ctrls:
        a = lambda b, key: by[(c, b)].to_dict()[key] if (c, b) in by else None  # noqa: E731
        n_act = next((a(b, "active_steps") for b in BACKENDS if (c, b) in by), None)
        am, fm, cm = a("active-set", "active_median_ms"), a("fast", "active_median_ms"), a("casadi-ipopt", "active_median_ms")
        rows3.append([
            c, "-" if n_act is None else str(n_act), _fmt(am), _fmt(a("active-set", "active_p95_ms")), _fmt(fm),
            _fmt(a("fast", "active_p95_ms")), _fmt(a("cvxpy", "active_median_ms")), _fmt(cm),
            ratio(fm, am), ratio(cm, am), _sci(a("active-set", "max_kkt")), _sci(a("fast", "max_kkt")),
            _sci(a("cvxpy", "max_kkt")), _sci(a("casadi-ipopt", "max_kkt")),
        ])
    lines += ["Active steps (a constraint active at the reference optimum; as = active-set; medians and p95 over those "
              "steps; *_kkt = max relative KKT residual over the whole run):", _table(header3, rows3), ""]
    lines.append("Targets:")
    for name, measured, verdict in targets(runs):
        lines.append(f"  {verdict:4s}  {name}: {measured}")
    if notes:
        lines += ["", "Notes:"] + [f"  - {n}" for n in notes]
    lines += [""] + textwrap.wrap("Columns: median/p95/mean/max_ms = wall time per step; failed = steps without an optimal solve; "
              f"agree = steps whose first input is within {AGREE_TOL:g} (max norm) of the fast path's, of the steps "
              "where the fast path solved; max_du = largest such difference; max_dJ = largest |J - J_fast| / max(J_fast, 1); "
              "viol = largest violation of the polytope rows or the dynamics by the prediction; iters = median solver iterations; inner_ms = median of the back end's own "
              "timer (MPCStep.solve_s; ipopt's t_wall_total); x_fast = median / fast median; trans_ms / settled_ms = median over the "
              f"transient steps (||x_k|| >= {TRANSIENT_FRACTION:g} ||x_0||) / over the rest; setup_s = build + "
              "first solve (not in the statistics); active = steps with a constraint active at the reference optimum; act_ms / act_p95 = "
              "median / p95 over them; max_kkt = largest relative KKT residual of the run (own multipliers, or fitted by NNLS "
              "for cvxpy and CasADi).", width=110)
    return "\n".join(lines)


def _csv(value: str, allowed: Sequence[str], what: str) -> list[str]:
    items = [s.strip() for s in value.split(",") if s.strip()]
    bad = [s for s in items if s not in allowed]
    if bad or not items:
        raise argparse.ArgumentTypeError(f"{what}: choose from {','.join(allowed)}; got {value!r}")
    return list(dict.fromkeys(items))


def main(argv: Sequence[str] | None = None) -> int:
    """Command line entry point; returns the exit status."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", action="store_true", help="print the rows as a JSON list and nothing else on stdout")
    p.add_argument("--steps", type=int, default=None, help="MPC steps per run (default: all 500 of the scenario)")
    p.add_argument("--controllers", type=lambda s: _csv(s, CONTROLLERS, "--controllers"),
                   default=list(CONTROLLERS), help="comma-separated, from " + ",".join(CONTROLLERS))
    p.add_argument("--backends", type=lambda s: _csv(s, BACKENDS, "--backends"),
                   default=list(DEFAULT_BACKENDS), help="comma-separated, from " + ",".join(BACKENDS))
    p.add_argument("--repeat", type=int, default=1,
                   help="time each back end's pass R times and keep each step's minimum (default 1)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    args = p.parse_args(argv)
    if args.steps is not None and args.steps < 1:
        p.error("--steps must be a positive integer")
    if args.repeat < 1:
        p.error("--repeat must be a positive integer")
    load0 = os.getloadavg() if hasattr(os, "getloadavg") else None
    runs, notes = run(args.controllers, args.backends, args.steps, repeat=args.repeat, quiet=args.quiet or args.json)
    if args.json:
        for n in notes:
            print(n, file=sys.stderr)
        print(json.dumps([r.to_dict() for r in runs], indent=2))
    else:
        facts = machine_facts()
        facts["loadavg_start"] = load0
        facts["repeat"] = args.repeat
        print(report(runs, notes, facts))
    return 0


if __name__ == "__main__":
    sys.exit(main())
