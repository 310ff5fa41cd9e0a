r"""Property-based audit of a certificate: the paper's claims, tried on many examples.

:func:`~mpccert.certificate.certify` checks the *hypotheses* of the paper for
a design.  :func:`audit` checks its *conclusions*: for the design's own
matrices and radii it draws states, inputs and sample indices with the
constructive strategies of :mod:`mpccert.strategies`, lets hypothesis search
for a counterexample to each claim (targeting the smallest margin where
that helps, then shrinking any counterexample it finds), and reports per
claim how many examples were tried, whether a counterexample exists, the
worst margin seen and the smallest counterexample.

Each claim is a *margin* function below, one per statement of the paper; a
margin is a relative slack, non-negative when the claim holds at that
example.  Margins include a round-off allowance of ``rtol`` times the size of
the terms compared (the convention of :class:`~mpccert.certificate.Check`),
so a margin below zero is a violation beyond round-off.

==================================  ======================================================================
:func:`lyapunov_decrease_margin`    Theorem 1: :math:`W(Ax+B\,\mathrm{sat}(Kx)) - W(x) \le -\|x\|^2`
:func:`intersample_margin`          Lemma 1: :math:`a_d(t) \in \rho_{0|k}\mathcal P` on :math:`[t_k, t_{k+1}]`
:func:`lemma2_margin`               Lemma 2: inputs within :math:`\tilde\rho^\pm` keep :math:`a_d(k+1) \in \mathscr U_{i+1|k}`
:func:`lemma3_margin`               Lemma 3: inputs within :math:`\bar\rho^\pm` keep :math:`\eta(k+1) \in \mathscr U_{i+1|k}`
:func:`input_set_margin`            Theorem 2: :math:`\mathscr U'_{i|k} \ne \emptyset`
:func:`lemma4_margin`               Lemma 4: :math:`\mathscr U'' = \rho^*\mathcal P \subset \mathscr U'_{i|k}`
:func:`ball_margin`                 :math:`\mathcal P` inscribed in the unit ball
:func:`cube_margin`                 saturation cube :math:`[-u_{\max}, u_{\max}]^3 \subset \mathscr U''`
:func:`fallback_margin`             :math:`\mathrm{sat}(Kx) \in \mathscr U'_{0|k}` (Appendix F)
:func:`terminal_decrease_margin`    Theorem 3: :math:`V(x^+) - V(x) \le -\ell(x, \mathrm{sat}(Kx))`
:func:`mpc_decrease_margin`         Theorem 3: :math:`J^*(x_{k+1}) - J^*(x_k) \le -\ell(x_k, u_k)` in closed loop
==================================  ======================================================================

Nothing here prints; :func:`run_cli` (the ``mpccert audit`` command) does.
The audit needs ``hypothesis`` (``pip install 'mpccert[audit]'``).

Examples
--------
>>> import mpccert
>>> from mpccert.audit import audit
>>> results = audit(mpccert.paper_scenario(), examples=20, claims=["theorem1", "lemma4"])
>>> [(r.key, r.counterexamples) for r in results]
[('theorem1', 0), ('lemma4', 0)]
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np
import numpy.typing as npt

from .ball import is_ball
from .certificate import Certificate
from .constraints import input_set_bounds, lemma2_bounds, lemma3_bounds
from .errors import InvalidParameterError, MpcCertError
from .layout import ACCELERATION, FILTER
from .model import OuterLoopModel, filter_coefficients
from .polytope import Polytope

__all__ = [
    "ClaimResult",
    "CLAIMS",
    "audit",
    "format_table",
    "configure_parser",
    "run_cli",
    "lyapunov_decrease_margin",
    "theorem1_margin",
    "terminal_decrease_margin",
    "intersample_margin",
    "lemma2_margin",
    "lemma3_margin",
    "input_set_margin",
    "lemma4_margin",
    "ball_margin",
    "cube_margin",
    "fallback_margin",
    "mpc_decrease_margin",
    "DEFAULT_RTOL",
]

FloatArray = npt.NDArray[np.float64]

DEFAULT_RTOL = 1e-9
"""Round-off allowance of every margin, relative to the size of the terms compared.

The quantities are computed in double precision from matrices whose entries
are at most a few thousand; their round-off is about 1e-13 relative.  1e-9
leaves room for that and is far below any violation that matters (a broken
hypothesis gives margins of order -1e-3 … -1).
"""

MPC_COST_RTOL = 1e-6
"""Solver tolerance of the closed-loop cost decrease, relative to :math:`J^*(x_k)`."""
MPC_COST_ATOL = 1e-8
"""Solver tolerance of the closed-loop cost decrease, absolute."""


# ======================================================================
# margins: one pure function per claim
# ======================================================================
def _quadratic_change(M: FloatArray, x: FloatArray, y: FloatArray) -> float:
    """:math:`y^\\top My - x^\\top Mx`, computed as :math:`(y-x)^\\top M(y+x)` (no cancellation)."""
    return float((y - x) @ M @ (y + x))


def _cubic_change(M: FloatArray, x: FloatArray, y: FloatArray) -> float:
    r""":math:`(y^\top My)^{3/2} - (x^\top Mx)^{3/2}` without cancellation.

    With :math:`a = y^\top My`, :math:`b = x^\top Mx`:
    :math:`a^{3/2} - b^{3/2} = (a-b)(a + \sqrt{ab} + b)/(\sqrt a + \sqrt b)`,
    and :math:`a - b` from :func:`_quadratic_change`.
    """
    a = max(float(y @ M @ y), 0.0)
    b = max(float(x @ M @ x), 0.0)
    sa, sb = math.sqrt(a), math.sqrt(b)
    if sa + sb == 0.0:
        return 0.0
    return _quadratic_change(M, x, y) * (a + sa * sb + b) / (sa + sb)


def _lyapunov_terms(
    A: FloatArray, B: FloatArray, K: FloatArray, M_q: FloatArray, M_c: FloatArray,
    lam: float, level: float, x: FloatArray,
) -> tuple[FloatArray, float, float, float]:
    """(sat(Kx), W(x), W(x+), W(x+) - W(x)) for W = x'M_q x + lam (x'M_c x)^{3/2}."""
    s = np.clip(K @ x, -level, level)
    y = A @ x + B @ s
    W_x = float(x @ M_q @ x) + lam * max(float(x @ M_c @ x), 0.0) ** 1.5
    W_y = float(y @ M_q @ y) + lam * max(float(y @ M_c @ y), 0.0) ** 1.5
    dW = _quadratic_change(M_q, x, y) + lam * _cubic_change(M_c, x, y)
    return s, W_x, W_y, dW


def lyapunov_decrease_margin(
    A: Any, B: Any, K: Any, M_q: Any, M_c: Any, lam: float, u_max: float, x: Any,
    *, rtol: float = DEFAULT_RTOL,
) -> float:
    r"""Theorem 1: the relative slack of :math:`W(Ax + B\,\mathrm{sat}(Kx)) - W(x) \le -\|x\|^2`.

    .. math::

        W(x) = x^\top M_q x + \lambda (x^\top M_c x)^{3/2}\quad\text{(eq. LyapFunc)},\qquad
        m(x) = \frac{-\|x\|^2 - \Delta W + \text{rtol}\,(W(x) + W(x^+))}{\|x\|^2},

    with :math:`\mathrm{sat}` at level :math:`u_{\max}` (eq. sat function).
    The matrices are arguments, so that a hypothesis of the theorem can be
    broken on purpose (another :math:`M_c`, :math:`\kappa` or :math:`\lambda`).

    Parameters
    ----------
    A, B, K, M_q, M_c : array_like
        (n, n), (n, m), (m, n), (n, n), (n, n).
    lam : float
        :math:`\lambda`.
    u_max : float
        Saturation level.
    x : (n,) array_like
        A non-zero state.
    rtol : float, optional
        Round-off allowance, :data:`DEFAULT_RTOL`.

    Returns
    -------
    float
        >= 0 when the inequality holds at ``x``.
    """
    x = np.asarray(x, dtype=np.float64)
    n2 = float(x @ x)
    if not n2 > 0:
        raise InvalidParameterError("x must be non-zero: at x = 0 both sides of Theorem 1 vanish.")
    _, W_x, W_y, dW = _lyapunov_terms(
        *(np.asarray(a, dtype=np.float64) for a in (A, B, K, M_q, M_c)), float(lam), float(u_max), x
    )
    return (-n2 - dW + rtol * (abs(W_x) + abs(W_y))) / n2


def theorem1_margin(
    certificate: Certificate, x: Any, *, lam: float | None = None, level: float | None = None,
    rtol: float = DEFAULT_RTOL,
) -> float:
    r""":func:`lyapunov_decrease_margin` with the certificate's :math:`A_d, B_d, K, M_q, M_c, \lambda, u_{\max}`.

    ``lam`` and ``level`` replace :math:`\lambda` and the saturation level
    (to break a hypothesis on purpose).
    """
    c = certificate
    return lyapunov_decrease_margin(
        c.A_d, c.B_d, c.K, c.M_q, c.M_c, c.lam if lam is None else lam,
        c.u_max if level is None else level, x, rtol=rtol,
    )


def terminal_decrease_margin(
    certificate: Certificate, x: Any, *, level: float | None = None, theta: float | None = None,
    rtol: float = DEFAULT_RTOL,
) -> float:
    r"""Theorem 3 (Appendix F): the relative slack of the terminal-cost decrease along :math:`\mathrm{sat}(Kx)`.

    .. math::

        V(Ax + B\,\mathrm{sat}(Kx)) - V(x) \le -\big(x^\top Qx + \mathrm{sat}(Kx)^\top R\,\mathrm{sat}(Kx)\big),
        \qquad V = \Theta W,

    which is what the proof needs from Theorem 1 and eq. (theta); the
    margin is the slack divided by the stage cost :math:`\ell`.

    Parameters
    ----------
    certificate : Certificate
    x : (12,) array_like
        A non-zero state.
    level, theta : float, optional
        Replace :math:`u_{\max}` and :math:`\Theta`.
    rtol : float, optional
    """
    c = certificate
    x = np.asarray(x, dtype=np.float64)
    th = c.theta if theta is None else float(theta)
    s, W_x, W_y, dW = _lyapunov_terms(
        c.A_d, c.B_d, c.K, c.M_q, c.M_c, c.lam, c.u_max if level is None else float(level), x
    )
    stage = float(x @ c.Q @ x + s @ c.R @ s)
    if not stage > 0:
        raise InvalidParameterError("x must be non-zero (the stage cost vanishes at x = 0).")
    return (-stage - th * dW + rtol * th * (abs(W_x) + abs(W_y))) / stage


def intersample_margin(
    model: OuterLoopModel, polytope: Polytope, rho: float, a_d: Any, eta: Any, u: Any,
    *, samples: int = 65, tau: Sequence[float] = (), rtol: float = DEFAULT_RTOL,
) -> float:
    r"""Lemma 1 (Appendix A): how far the exact :math:`a_d(t)` stays inside :math:`\rho_{0|k}\mathcal P`.

    .. math::

        a_d(t_k + \tau) = \alpha(\tau)a_d(t_k) + \beta(\tau)\eta(t_k) + (1-\alpha(\tau)-\beta(\tau))u_k
        \quad\text{(eq. a(t) coupled)},

    on ``samples`` equally spaced :math:`\tau \in [0, h]` (both ends: the
    lemma's interval is half open, but the formula is continuous) plus any
    extra ``tau``; the margin is :math:`(\rho - \max_\tau g(a_d(t_k+\tau)))/\rho`
    with :math:`g` the gauge of :math:`\mathcal P`.

    Parameters
    ----------
    model : OuterLoopModel
    polytope : Polytope
    rho : float
        :math:`\rho_{0|k} > 0`.
    a_d, eta, u : (3,) array_like
    samples : int, optional
        Grid points over :math:`[0, h]`, default 65.
    tau : sequence of float, optional
        Extra times in :math:`[0, h]`.
    rtol : float, optional
    """
    grid = np.concatenate([np.linspace(0.0, model.h, int(samples)), np.asarray(tau, dtype=np.float64)])
    al, be, rest = filter_coefficients(grid, model.gamma)
    a_t = al[:, None] * np.asarray(a_d, float) + be[:, None] * np.asarray(eta, float) + rest[:, None] * np.asarray(u, float)
    worst = float(np.max(polytope.gauge(a_t)))
    return (rho - worst) / rho + rtol


def _next_state(model: OuterLoopModel, a_d: Any, eta: Any, u: Any) -> FloatArray:
    """The exact x(k+1) from x = [0 0 a_d eta] (only its a_d and eta rows are used)."""
    x = np.zeros(12)
    x[ACCELERATION] = a_d
    x[FILTER] = eta
    return model.A_d @ x + model.B_d @ np.asarray(u, dtype=np.float64)


def lemma2_margin(
    model: OuterLoopModel, polytope: Polytope, a_d: Any, eta: Any, u: Any, rho_next: float,
    *, rtol: float = DEFAULT_RTOL,
) -> float:
    r"""Lemma 2: the relative slack of :math:`a_d(k+1) \in \rho_{i+1|k}\mathcal P` *and* of the bounds (R tilda +-).

    :math:`a_d(k+1)` is taken from the exact discretisation
    :math:`x^+ = A_dx + B_du` (not from eq. ad dynamics), and

    .. math::

        m = \min\Big(\rho_{i+1|k} - g(a_d(k+1)),\ (1-\alpha-\beta)\min_j\min(f_j^\top u - \tilde\rho^-_j,\ \tilde\rho^+_j - f_j^\top u)\Big)/\rho_{i+1|k}.

    Lemma 2 says the second term non-negative implies the first; both are in
    fact the same number (the map is affine with the positive factor
    :math:`1-\alpha-\beta`), so an input outside the bounds makes both
    negative.
    """
    F = polytope.rows
    u = np.asarray(u, dtype=np.float64)
    a_next = _next_state(model, a_d, eta, u)[ACCELERATION]
    s_set = rho_next - float(polytope.gauge(a_next))
    lo, hi = lemma2_bounds(F, a_d, eta, rho_next, model.h_over_gamma)
    Fu = F @ u
    s_bounds = model.one_minus_alpha_beta * float(np.min(np.minimum(Fu - lo, hi - Fu)))
    return min(s_set, s_bounds) / rho_next + rtol


def lemma3_margin(
    model: OuterLoopModel, polytope: Polytope, eta: Any, u: Any, rho_next: float,
    *, rtol: float = DEFAULT_RTOL,
) -> float:
    r"""Lemma 3: as :func:`lemma2_margin` for :math:`\eta(k+1) \in \rho_{i+1|k}\mathcal P` and eq. (R bar +-)."""
    F = polytope.rows
    u = np.asarray(u, dtype=np.float64)
    eta_next = _next_state(model, np.zeros(3), eta, u)[FILTER]
    s_set = rho_next - float(polytope.gauge(eta_next))
    lo, hi = lemma3_bounds(F, eta, rho_next, model.h_over_gamma)
    Fu = F @ u
    s_bounds = model.one_minus_alpha * float(np.min(np.minimum(Fu - lo, hi - Fu)))
    return min(s_set, s_bounds) / rho_next + rtol


def _chebyshev_radius(F: FloatArray, lower: FloatArray, upper: FloatArray, cap: float) -> tuple[float, FloatArray]:
    from scipy.optimize import linprog

    norms = np.linalg.norm(F, axis=1)
    A_ub = np.vstack([np.hstack([F, norms[:, None]]), np.hstack([-F, norms[:, None]])])
    b_ub = np.concatenate([upper, -lower])
    res = linprog(
        c=[0.0, 0.0, 0.0, -1.0], A_ub=A_ub, b_ub=b_ub,
        bounds=[(None, None)] * 3 + [(None, cap)], method="highs",
    )
    if res.status != 0:  # pragma: no cover - feasible (t -> -inf) and bounded (t <= cap)
        raise MpcCertError(f"the LP of Theorem 2's margin failed: {res.message}")
    return float(res.x[3]), np.asarray(res.x[:3])


def input_set_margin(
    polytope: Polytope, a_d: Any, eta: Any, rho_now: float, rho_next: float, h_over_gamma: float,
    *, rtol: float = DEFAULT_RTOL,
) -> float:
    r"""Theorem 2: how non-empty :math:`\mathscr U'_{i|k}` is — its Chebyshev radius over :math:`\rho_{i|k}`.

    The largest Euclidean ball :math:`\{u : \|u - c\| \le r\}` inside
    :math:`\{u : \rho^- \le Fu \le \rho^+\}` (eqs. R-, R+) is found by a
    linear program (HiGHS); :math:`r < 0` means the set is empty.  The
    margin is :math:`r/\rho_{i|k} + \text{rtol}`.
    """
    F = polytope.rows
    s = input_set_bounds(F, a_d, eta, rho_now, rho_next, h_over_gamma)
    r, _ = _chebyshev_radius(F, np.asarray(s.lower), np.asarray(s.upper), 10.0 * max(rho_now, rho_next))
    return r / rho_now + rtol


def _support(polytope: Polytope) -> FloatArray:
    r""":math:`\sigma_j = \max_{u\in\mathcal P} f_j^\top u` over the vertices (1 for a facet-defining row)."""
    return np.max(np.abs(polytope.vertices @ polytope.rows.T), axis=0)


def lemma4_margin(
    polytope: Polytope, a_d: Any, eta: Any, rho_now: float, rho_next: float, h_over_gamma: float,
    rho_star: float, *, rtol: float = DEFAULT_RTOL,
) -> float:
    r"""Lemma 4: the relative slack of :math:`\rho^*\mathcal P \subset \mathscr U'_{i|k}`.

    :math:`\rho^*\mathcal P` and :math:`\mathscr U'_{i|k}` share the rows
    :math:`F`, so the inclusion holds iff
    :math:`\rho^-_j \le -\rho^*\sigma_j` and :math:`\rho^*\sigma_j \le \rho^+_j`
    for every row, with :math:`\sigma_j = \max_{u\in\mathcal P} f_j^\top u`;
    the margin is :math:`\min_j\min(\rho^+_j - \rho^*\sigma_j,\ -\rho^*\sigma_j - \rho^-_j)/\rho_{i|k}`.
    """
    F = polytope.rows
    s = input_set_bounds(F, a_d, eta, rho_now, rho_next, h_over_gamma)
    reach = rho_star * _support(polytope)
    slack = np.minimum(np.asarray(s.upper) - reach, -reach - np.asarray(s.lower))
    return float(np.min(slack)) / rho_now + rtol


def ball_margin(polytope: Polytope, u: Any, *, radius: float = 1.0, rtol: float = DEFAULT_RTOL) -> float:
    r"""A point :math:`u \in \mathcal P` lies in the ball of ``radius``: :math:`(R - \|u\|)/R`.

    With ``radius = 1`` this is the claim that the polytope is inscribed in
    the unit ball, i.e. :math:`\rho\mathcal P \subset \{\|a_d\| \le \rho\} =
    \mathcal A_o` (eq. TV cons coupled; first Remark after Theorem 3).
    """
    return (radius - float(np.linalg.norm(np.asarray(u, dtype=np.float64)))) / radius + rtol


def cube_margin(polytope: Polytope, u: Any, *, rho: float = 1.0, rtol: float = DEFAULT_RTOL) -> float:
    r"""A point of the saturation cube lies in :math:`\rho\mathcal P`: :math:`(\rho - g(u))/\rho`."""
    return (rho - float(polytope.gauge(np.asarray(u, dtype=np.float64)))) / rho + rtol


def fallback_margin(
    certificate: Certificate, k: int, x: Any, *, level: float | None = None, rtol: float = DEFAULT_RTOL,
) -> float:
    r"""Appendix F: the relative slack of :math:`\mathrm{sat}(Kx) \in \mathscr U'_{0|k}`.

    The proof of Theorem 3 needs the saturated law to be admissible,
    :math:`k_f(x) = \mathrm{sat}(Kx) \in \mathscr U'' \subset \mathscr U'_{0|k}`
    (Lemma 4), for the states the MPC visits (:math:`a_d, \eta \in
    \rho(k)\mathcal P`).  The margin is
    :math:`\min_j\min(f_j^\top u - \rho^-_j,\ \rho^+_j - f_j^\top u)/\rho(k)`
    with :math:`u = \mathrm{sat}(Kx)` at level ``level`` (default
    :math:`u_{\max}`).
    """
    c = certificate
    x = np.asarray(x, dtype=np.float64)
    lvl = c.u_max if level is None else float(level)
    u = np.clip(c.K @ x, -lvl, lvl)
    rho_now, rho_next = float(c.rho_k[k]), float(c.rho_k[k + 1])
    F = c.polytope.rows
    s = input_set_bounds(F, x[ACCELERATION], x[FILTER], rho_now, rho_next, c.model.h_over_gamma)
    Fu = F @ u
    return float(np.min(np.minimum(Fu - np.asarray(s.lower), np.asarray(s.upper) - Fu))) / rho_now + rtol


def mpc_decrease_margin(
    mpc: Any, k0: int, x0: Any, steps: int, *,
    cost_rtol: float = MPC_COST_RTOL, cost_atol: float = MPC_COST_ATOL,
) -> tuple[float, int]:
    r"""Theorem 3 along a closed-loop run: the worst relative slack of the optimal-cost decrease.

    From :math:`x_{k_0}` the loop :math:`x_{k+1} = A_dx_k + B_du_k` runs
    ``steps`` MPC steps (:meth:`~mpccert.mpc.TrackingMPC.step`), and for each
    pair of consecutive optimal solves

    .. math::

        m_k = \frac{J^*(x_k) - J^*(x_{k+1}) - \ell(x_k, u_k) + \text{cost\_rtol}\,J^*(x_k) + \text{cost\_atol}}
                   {J^*(x_k) + \text{cost\_atol}},

    :math:`\ell(x, u) = x^\top Qx + u^\top Ru`: the decrease the proof of
    Theorem 3 gives, up to the solver's tolerance.

    Returns
    -------
    margin : float
        :math:`\min_k m_k`, NaN if no pair of consecutive solves was optimal.
    skipped : int
        Pairs left out because a solve was not optimal (the MPC then
        applied its fallback; the value function argument does not apply).
    """
    c = mpc.certificate
    x = np.asarray(x0, dtype=np.float64).copy()
    J = np.empty(steps)
    stage = np.empty(steps)
    for i in range(steps):
        st = mpc.step(x, k0 + i)
        J[i] = st.cost if st.optimal else math.nan
        stage[i] = float(x @ c.Q @ x + st.u @ c.R @ st.u)
        x = c.A_d @ x + c.B_d @ st.u
    ok = np.isfinite(J[:-1]) & np.isfinite(J[1:])
    skipped = int(np.sum(~ok))
    if not np.any(ok):
        return math.nan, skipped
    Jk, Jn, lk = J[:-1][ok], J[1:][ok], stage[:-1][ok]
    m = (Jk - Jn - lk + cost_rtol * Jk + cost_atol) / (Jk + cost_atol)
    return float(np.min(m)), skipped


# ======================================================================
# the audit
# ======================================================================
@dataclass(frozen=True)
class ClaimResult:
    """The outcome of auditing one claim.

    Attributes
    ----------
    key : str
        Short identifier (see :data:`CLAIMS`).
    claim : str
        The statement and its place in the paper.
    examples : int
        Individual examples evaluated (states, inputs, runs), in generation
        and, after a counterexample, in shrinking.  A hypothesis case checks
        a batch of up to 16 examples for the cheap claims, so this can
        exceed the budget.
    counterexamples : int
        Examples that violated the claim: 0, or at least 1 (after the first
        one hypothesis only shrinks, so this is not a rate).
    worst_margin : float
        The smallest margin seen (negative when violated; NaN when nothing
        could be evaluated).
    example : dict or None
        The smallest counterexample hypothesis shrank to, JSON-ready.
    skipped : int
        Examples that could not be evaluated (only the closed-loop claim:
        a run without two consecutive optimal solves), and pairs skipped.
    note : str
        Why the claim was not evaluated, or other remarks ("" if none).
    """

    key: str
    claim: str
    examples: int
    counterexamples: int
    worst_margin: float
    example: dict[str, Any] | None
    skipped: int = 0
    note: str = ""

    @property
    def holds(self) -> bool:
        """No counterexample was found."""
        return self.counterexamples == 0

    def to_dict(self) -> dict[str, Any]:
        """``{"claim", "examples", "counterexamples", "worst_margin", "example"}``, JSON-ready."""
        wm = self.worst_margin
        return {
            "claim": self.claim,
            "examples": self.examples,
            "counterexamples": self.counterexamples,
            "worst_margin": wm if math.isfinite(wm) else None,
            "example": self.example,
        }


def _vec(v: Any) -> list[float]:
    return [float(t) for t in np.asarray(v, dtype=np.float64).ravel()]


class _Context:
    """What the margin functions need from one certificate, computed once."""

    def __init__(self, cert: Certificate, *, rtol: float, scale: tuple[float, float], mpc_steps: int) -> None:
        self.cert = cert
        self.rtol = rtol
        self.scale = scale
        self.mpc_steps = mpc_steps
        self.model = cert.model
        self.P = cert.polytope
        self.r = cert.model.h_over_gamma
        self.rho = np.asarray(cert.rho_k, dtype=np.float64)
        self.has_gain = bool(cert.u_max > 0 and math.isfinite(cert.lam) and math.isfinite(cert.theta))
        self._mpc: Any = None
        self.mpc_error = ""

    def mpc(self) -> Any:
        if self._mpc is None and not self.mpc_error:
            from .mpc import TrackingMPC

            try:
                self._mpc = TrackingMPC(self.cert)
            except MpcCertError as exc:
                self.mpc_error = str(exc)
        return self._mpc


@dataclass(frozen=True)
class _Claim:
    key: str
    claim: str
    strategy: Callable[[_Context], Any]
    margin: Callable[[_Context, Any], Any]
    to_json: Callable[[Any], dict[str, Any]]
    needs_gain: bool = False
    closed_loop: bool = False
    batch: int = 1  # >1: lists of up to batch examples; 0: the strategy draws lists itself
    targeted: bool = True


def _random_states(seed: int, n: int, scale: tuple[float, float]) -> list[FloatArray]:
    """``n`` states with uniform directions and log-uniform norms, from a numpy generator."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 12))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = np.exp(rng.uniform(math.log(scale[0]), math.log(scale[1]), size=n))
    return list(d * r[:, None])


def _s_theorem1(c: _Context) -> Any:
    """Batches: up to 8 shrinkable hypothesis states plus 16 i.i.d. states from a drawn seed.

    hypothesis favours simple floats (0, +-1, bounds), which is what makes its
    counterexamples readable but leaves thin violating sets (e.g. lambda/100,
    a few per cent of directions at ||x|| ~ 10) rarely hit; the seeded batch
    adds unbiased coverage, and shrinking still simplifies the seed and list.
    """
    from hypothesis import strategies as st

    from .strategies import states

    return st.builds(
        lambda xs, seed: xs + _random_states(seed, 16, c.scale),
        st.lists(states(*c.scale), min_size=1, max_size=8),
        st.integers(0, 2**32 - 1),
    )


def _s_lemma1(c: _Context) -> Any:
    from hypothesis import strategies as st

    from .strategies import critical_indices, points_in_polytope

    @st.composite
    def draw(d: Any) -> tuple[int, FloatArray, FloatArray, FloatArray, float]:
        k = d(st.one_of(st.sampled_from(critical_indices(c.cert)), st.integers(0, c.rho.size - 1)), label="k")
        pts = points_in_polytope(c.P, float(c.rho[k]))
        return k, d(pts, label="a_d"), d(pts, label="eta"), d(pts, label="u"), d(st.floats(0.0, c.model.h), label="tau")

    return draw()


def _s_next(c: _Context) -> Any:
    """(k, a_d, eta, target) with a_d, eta in rho(k) P and target in rho(k+1) P."""
    from hypothesis import strategies as st

    from .strategies import critical_indices, points_in_polytope

    @st.composite
    def draw(d: Any) -> tuple[int, FloatArray, FloatArray, FloatArray]:
        k = d(st.one_of(st.sampled_from(critical_indices(c.cert)), st.integers(0, c.rho.size - 2)), label="k")
        now = points_in_polytope(c.P, float(c.rho[k]))
        return k, d(now, label="a_d"), d(now, label="eta"), d(points_in_polytope(c.P, float(c.rho[k + 1])), label="target")

    return draw()


def _s_pair(c: _Context) -> Any:
    from .strategies import admissible_states

    return admissible_states(c.cert, scale_min=c.scale[0], scale_max=c.scale[1])


def _s_unit(c: _Context) -> Any:
    from .strategies import points_in_polytope

    return points_in_polytope(c.P, 1.0)


def _s_cube(c: _Context) -> Any:
    from hypothesis import strategies as st

    coordinate = st.one_of(st.sampled_from([-1.0, 1.0]), st.floats(-1.0, 1.0))  # corners half the time
    return st.lists(coordinate, min_size=3, max_size=3).map(lambda v: c.cert.u_max * np.array(v))


def _s_mpc(c: _Context) -> Any:
    from hypothesis import strategies as st

    from .strategies import points_in_polytope, states

    mpc = c.mpc()
    last = max(0, mpc.steps - 2)

    @st.composite
    def draw(d: Any) -> tuple[int, FloatArray]:
        k = d(st.integers(0, last), label="k0")
        x = np.empty(12)
        x[:6] = d(states(1e-2, 1e2, dim=6), label="p~, v~")
        pts = points_in_polytope(c.P, float(c.rho[k]))
        x[ACCELERATION] = d(pts, label="a_d")
        x[FILTER] = d(pts, label="eta")
        return k, x

    return draw()


def _m_theorem1(c: _Context, x: FloatArray) -> float:
    return theorem1_margin(c.cert, x, rtol=c.rtol)


def _m_terminal(c: _Context, x: FloatArray) -> float:
    return terminal_decrease_margin(c.cert, x, rtol=c.rtol)


def _m_lemma1(c: _Context, ex: Any) -> float:
    k, a_d, eta, u, tau = ex
    return intersample_margin(c.model, c.P, float(c.rho[k]), a_d, eta, u, tau=[tau], rtol=c.rtol)


def _input_for(c: _Context, a_d: FloatArray, eta: FloatArray, target: FloatArray, which: str) -> FloatArray:
    """The input that steers a_d (or eta) exactly to ``target``, from the exact B_d."""
    x = np.zeros(12)
    x[ACCELERATION], x[FILTER] = a_d, eta
    rows = ACCELERATION if which == "a_d" else FILTER
    free = (c.model.A_d @ x)[rows]
    gain = float(c.model.B_d[rows.start, 0])  # B_d's a_d (eta) block is (1-alpha-beta) I ((1-alpha) I)
    return (target - free) / gain


def _m_lemma2(c: _Context, ex: Any) -> float:
    k, a_d, eta, target = ex
    u = _input_for(c, a_d, eta, target, "a_d")
    return lemma2_margin(c.model, c.P, a_d, eta, u, float(c.rho[k + 1]), rtol=c.rtol)


def _m_lemma3(c: _Context, ex: Any) -> float:
    k, _, eta, target = ex
    u = _input_for(c, np.zeros(3), eta, target, "eta")
    return lemma3_margin(c.model, c.P, eta, u, float(c.rho[k + 1]), rtol=c.rtol)


def _m_theorem2(c: _Context, ex: Any) -> float:
    k, x = ex
    return input_set_margin(c.P, x[ACCELERATION], x[FILTER], float(c.rho[k]), float(c.rho[k + 1]), c.r, rtol=c.rtol)


def _m_lemma4(c: _Context, ex: Any) -> float:
    k, x = ex
    return lemma4_margin(
        c.P, x[ACCELERATION], x[FILTER], float(c.rho[k]), float(c.rho[k + 1]), c.r, c.cert.rho_star, rtol=c.rtol
    )


def _m_ball(c: _Context, u: FloatArray) -> float:
    return ball_margin(c.P, u, rtol=c.rtol)


def _m_cube(c: _Context, u: FloatArray) -> float:
    return cube_margin(c.P, u, rho=c.cert.rho_star, rtol=c.rtol)


def _m_fallback(c: _Context, ex: Any) -> float:
    k, x = ex
    return fallback_margin(c.cert, k, x, rtol=c.rtol)


def _m_mpc(c: _Context, ex: Any) -> tuple[float, int]:
    k, x = ex
    mpc = c.mpc()
    steps = min(c.mpc_steps, mpc.steps - k)
    return mpc_decrease_margin(mpc, k, x, steps)


def _j_x(x: Any) -> dict[str, Any]:
    return {"x": _vec(x)}


def _j_kx(ex: Any) -> dict[str, Any]:
    return {"k": int(ex[0]), "x": _vec(ex[1])}


def _j_lemma1(ex: Any) -> dict[str, Any]:
    k, a_d, eta, u, tau = ex
    return {"k": int(k), "a_d": _vec(a_d), "eta": _vec(eta), "u": _vec(u), "tau": float(tau)}


def _j_next(ex: Any) -> dict[str, Any]:
    k, a_d, eta, target = ex
    return {"k": int(k), "a_d": _vec(a_d), "eta": _vec(eta), "target": _vec(target)}


def _j_u(u: Any) -> dict[str, Any]:
    return {"u": _vec(u)}


def _j_mpc(ex: Any) -> dict[str, Any]:
    return {"k0": int(ex[0]), "x0": _vec(ex[1])}


CLAIMS: tuple[_Claim, ...] = (
    _Claim("theorem1", "W(A x + B sat(K x)) - W(x) <= -|x|^2 for every x [Theorem 1, eqs. (LyapFunc), (lambda eq)]",
           _s_theorem1, _m_theorem1, _j_x, needs_gain=True, batch=0, targeted=False),
    _Claim("lemma1", "a_d(t) stays in rho_0|k P on [t_k, t_k+1] for a_d, eta, u in U_0|k [Lemma 1, Appendix A]",
           _s_lemma1, _m_lemma1, _j_lemma1, batch=4),
    _Claim("lemma2", "rho~- <= F u <= rho~+ puts a_d(k+1) in U_i+1|k [Lemma 2, eq. (R tilda +-)]",
           _s_next, _m_lemma2, _j_next, batch=8),
    _Claim("lemma3", "rho-- <= F u <= rho-+ puts eta(k+1) in U_i+1|k [Lemma 3, eq. (R bar +-)]",
           _s_next, _m_lemma3, _j_next, batch=8),
    _Claim("theorem2", "U'_i|k is non-empty for a_d, eta in U_i|k [Theorem 2, eq. (input set irregular dodecahedron)]",
           _s_pair, _m_theorem2, _j_kx),
    _Claim("lemma4", "U'' = rho* P lies in U'_i|k for a_d, eta in U_i|k [Lemma 4, eqs. (R*), (R star bound)]",
           _s_pair, _m_lemma4, _j_kx, needs_gain=True, batch=8),
    _Claim("inscribed", "P lies in the unit ball, so U_i|k lies in ||a_d|| <= rho [eq. (TV cons coupled), Remark 1]",
           _s_unit, _m_ball, _j_u, batch=16),
    _Claim("cube", "the saturation cube [-u_max, u_max]^3 lies in U'' = rho* P [Theorem 3, Appendix F]",
           _s_cube, _m_cube, _j_u, needs_gain=True, batch=16),
    _Claim("fallback", "sat(K x) lies in U'_0|k for a_d, eta in U_0|k [Theorem 3, Appendix F, Lemma 4]",
           _s_pair, _m_fallback, _j_kx, needs_gain=True, batch=8),
    _Claim("terminal", "V(A x + B sat(K x)) - V(x) <= -(x'Qx + sat(Kx)'R sat(Kx)) [Theorem 3, eq. (theta), Appendix F]",
           _s_theorem1, _m_terminal, _j_x, needs_gain=True, batch=0, targeted=False),
    _Claim("closed_loop", "J*(x_k+1) - J*(x_k) <= -stage(x_k, u_k) + 1e-6 J* + 1e-8 along MPC runs [Theorem 3]",
           _s_mpc, _m_mpc, _j_mpc, needs_gain=True, closed_loop=True),
)
"""The audited claims, in the order of the paper."""


def _ball_claims() -> dict[str, _Claim]:
    """The claims for a certificate on the ball (:data:`mpccert.ball_claims.BALL_CLAIMS`), by key.

    The set-dependent claims get the ball's strategies and margins; the
    closed-loop claim keeps its margin and draws its starting states in the
    ball; Theorem 1 and the terminal decrease do not involve the set.
    """
    from dataclasses import replace

    from .ball_claims import BALL_CLAIMS, mpc_states

    as_json = {"lemma1": _j_lemma1, "next": _j_next, "kx": _j_kx, "u": _j_u}
    out = {key: _Claim(key, claim, strategy, margin, as_json[kind], needs_gain=needs, batch=batch)
           for key, claim, strategy, margin, kind, needs, batch in BALL_CLAIMS}
    closed = next(c for c in CLAIMS if c.key == "closed_loop")
    out["closed_loop"] = replace(closed, strategy=mpc_states)
    return out


def _batched(strategy: Any, size: int) -> Any:
    """``size`` > 1: lists of 1 .. size examples (one hypothesis case checks them all).

    ``size`` 1: single examples; 0: the strategy draws its own batches (lists).
    """
    if size <= 1:
        return strategy
    from hypothesis import strategies as st

    return st.lists(strategy, min_size=1, max_size=size)


class _Violation(Exception):
    """Raised inside the hypothesis test when a margin is negative."""


def _run_claim(spec: _Claim, ctx: _Context, budget: int, seed: int) -> ClaimResult:
    from hypothesis import HealthCheck, Phase, Verbosity, given, settings, target
    from hypothesis import seed as hseed
    from hypothesis.errors import FlakyFailure

    stats: dict[str, Any] = {"n": 0, "bad": 0, "worst": math.inf, "last": None, "skipped": 0}

    def evaluate(example: Any) -> float:
        out = spec.margin(ctx, example)
        if isinstance(out, tuple):
            m, skipped = out
            stats["skipped"] += skipped
        else:
            m = out
        stats["n"] += 1
        if not math.isfinite(m):
            stats["skipped"] += 1
        return float(m)

    def test(examples: Any) -> None:
        batch = examples if spec.batch != 1 else [examples]
        margins = [evaluate(e) for e in batch]
        finite = [(m, i) for i, m in enumerate(margins) if math.isfinite(m)]
        if not finite:
            return
        m, i = min(finite)
        stats["worst"] = min(stats["worst"], m)
        if spec.targeted:
            target(-m, label="minus margin")
        if m < 0:
            stats["bad"] += 1
            stats["last"] = batch[i]
            raise _Violation()

    phases = [Phase.explicit, Phase.generate, Phase.target]
    if not spec.closed_loop:  # shrinking a closed-loop counterexample costs hundreds of MPC runs
        phases.append(Phase.shrink)
    run = settings(
        max_examples=budget, derandomize=False, database=None, deadline=None, print_blob=False,
        report_multiple_bugs=False, suppress_health_check=list(HealthCheck), verbosity=Verbosity.quiet,
        phases=phases,
    )(given(_batched(spec.strategy(ctx), spec.batch))(test))
    run = hseed(seed)(run)
    try:
        run()
    except (_Violation, FlakyFailure):
        pass
    worst = stats["worst"] if math.isfinite(stats["worst"]) else math.nan
    example = spec.to_json(stats["last"]) if stats["last"] is not None else None
    return ClaimResult(spec.key, spec.claim, stats["n"], stats["bad"], worst, example, stats["skipped"])


def audit(
    subject: Any,
    *,
    examples: int = 200,
    seed: int = 0,
    mpc_examples: int | None = None,
    mpc_steps: int = 20,
    scale: tuple[float, float] = (1e-3, 1e3),
    rtol: float = DEFAULT_RTOL,
    claims: Sequence[str] | None = None,
) -> tuple[ClaimResult, ...]:
    r"""Search for counterexamples to the paper's claims on a certificate.

    Parameters
    ----------
    subject : Certificate or Scenario
        A certificate, or a scenario whose ``certify()`` (its own polytope,
        e.g. the C-MPC dodecahedron) is audited.
    examples : int, optional
        Budget per claim: hypothesis cases (``max_examples``), default 200.
        Each case of a cheap claim checks a batch of up to 16 examples (up
        to 4 for Lemma 1, 8 for the claims with an input set, 1 for Theorem
        2, whose margin is a linear program); the closed-loop claim has its
        own budget.
    seed : int, optional
        Seed of the search; the audit is reproducible for a given seed.
    mpc_examples : int, optional
        Budget of the closed-loop claim, each example an ``mpc_steps``-step
        MPC run; default ``max(2, examples // 20)``.
    mpc_steps : int, optional
        Length of each closed-loop run, default 20.
    scale : (float, float), optional
        Range of :math:`\|x\|` (and of :math:`\|(\tilde p, \tilde v)\|`) for
        the global claims; default 1e-3 … 1e3.
    rtol : float, optional
        Round-off allowance of the margins, :data:`DEFAULT_RTOL`.
    claims : sequence of str, optional
        Keys of :data:`CLAIMS` to audit; default all.

    Returns
    -------
    tuple of ClaimResult
        One per claim, in the order of :data:`CLAIMS`.  A claim that needs
        the saturation level (:math:`\rho^* > 0`) on a certificate that has
        none, or an MPC that cannot be built, is returned with
        ``examples = 0`` and a ``note``.

    Raises
    ------
    InvalidParameterError
        For a bad budget, an unknown claim key or a subject that is neither.
    """
    from .scenario import Scenario

    if isinstance(subject, Scenario):
        cert = subject.certify()
    elif isinstance(subject, Certificate):
        cert = subject
    else:
        raise InvalidParameterError(
            f"subject must be a Certificate or a Scenario; got {type(subject).__name__}."
        )
    try:
        import hypothesis  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise InvalidParameterError(
            "the audit needs hypothesis: pip install 'mpccert[audit]' (or pip install hypothesis)."
        ) from exc
    for name, value in (("examples", examples), ("mpc_steps", mpc_steps)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise InvalidParameterError(f"{name} must be a positive integer; got {value!r}.")
    if mpc_steps < 2:
        raise InvalidParameterError(f"mpc_steps must be >= 2 (a decrease compares two steps); got {mpc_steps}.")
    n_mpc = max(2, int(examples) // 20) if mpc_examples is None else mpc_examples
    if isinstance(n_mpc, bool) or not isinstance(n_mpc, (int, np.integer)) or n_mpc < 1:
        raise InvalidParameterError(f"mpc_examples must be a positive integer; got {mpc_examples!r}.")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise InvalidParameterError(f"seed must be an integer; got {seed!r}.")
    lo, hi = (float(v) for v in scale)
    if not (0 < lo <= hi and math.isfinite(hi)):
        raise InvalidParameterError(f"scale must be (lo, hi) with 0 < lo <= hi; got {scale!r}.")
    if not (math.isfinite(rtol) and rtol >= 0):
        raise InvalidParameterError(f"rtol must be a non-negative number; got {rtol!r}.")
    known = [c.key for c in CLAIMS]
    wanted = known if claims is None else list(claims)
    unknown = sorted(set(wanted) - set(known))
    if unknown:
        raise InvalidParameterError(f"unknown claim(s) {unknown}; known: {known}.")
    if cert.rho_k.size < 2:
        raise InvalidParameterError("the certificate has fewer than two radii rho(k): nothing to audit.")

    ctx = _Context(cert, rtol=float(rtol), scale=(lo, hi), mpc_steps=int(mpc_steps))
    on_ball = is_ball(cert.polytope)
    table = _ball_claims() if on_ball else {}
    out = []
    for spec in CLAIMS:
        if spec.key not in wanted:
            continue
        spec = table.get(spec.key, spec)
        note = ""
        if on_ball and spec.key == "inscribed":
            note = "not applicable: the set is the ball ||a_d|| <= rho itself (eq. (TV cons coupled))"
        if spec.needs_gain and not ctx.has_gain:
            note = "not applicable: rho* <= 0, so there is no saturation level (repair the h/gamma condition)"
        elif spec.closed_loop and (ctx.mpc() is None or ctx.mpc().steps < 2):
            note = f"not applicable: the MPC cannot be run ({ctx.mpc_error or 'fewer than two steps'})"
        if note:
            out.append(ClaimResult(spec.key, spec.claim, 0, 0, math.nan, None, 0, note))
            continue
        budget = int(n_mpc) if spec.closed_loop else int(examples)
        out.append(_run_claim(spec, ctx, budget, int(seed)))
    return tuple(out)


# ======================================================================
# command line
# ======================================================================
def format_table(results: Sequence[ClaimResult]) -> str:
    """The audit as a plain-text table, one row per claim, then the counterexamples."""
    rows = [(r.claim, str(r.examples), str(r.counterexamples),
             "n/a" if not math.isfinite(r.worst_margin) else f"{r.worst_margin:.3e}") for r in results]
    head = ("claim", "examples", "counterexamples", "worst margin")
    w = [max(len(head[i]), *(len(row[i]) for row in rows)) for i in range(4)]
    lines = [f"{head[0]:<{w[0]}}  {head[1]:>{w[1]}}  {head[2]:>{w[2]}}  {head[3]:>{w[3]}}",
             "-" * (sum(w) + 6)]
    for row in rows:
        lines.append(f"{row[0]:<{w[0]}}  {row[1]:>{w[1]}}  {row[2]:>{w[2]}}  {row[3]:>{w[3]}}")
    for r in results:
        if r.note:
            lines.append(f"note [{r.key}]: {r.note}")
        elif r.skipped:
            lines.append(f"note [{r.key}]: {r.skipped} step pair(s) skipped (solve not optimal)")
    bad = [r for r in results if r.counterexamples]
    lines.append("")
    lines.append("Margins are relative slacks including a round-off allowance; negative means violated.")
    if bad:
        lines.append(f"{len(bad)} claim(s) with a counterexample (smallest found):")
        for r in bad:
            lines.append(f"  {r.key}: {json.dumps(r.example)}")
    else:
        lines.append("No counterexample found.")
    return "\n".join(lines)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def configure_parser(p: argparse.ArgumentParser) -> None:
    """Add the audit's options to the ``mpccert audit`` sub-parser: ``--examples N``, ``--seed S``, ``--json``.

    The scenario arguments (``file`` / ``--scenario``) are added by the CLI.
    """
    p.add_argument(
        "--examples", type=_positive_int, default=200, metavar="N",
        help="hypothesis cases per claim (default 200; the closed-loop claim runs N/20 MPC runs of 20 steps)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the search (default 0)")
    p.add_argument("--json", action="store_true", help="print a JSON list of per-claim results")


def run_cli(args: argparse.Namespace, scenario: Any) -> int:
    """Audit the scenario's certificate and print the table (or JSON).

    Returns
    -------
    int
        1 if any claim has a counterexample, else 0.
    """
    cert = scenario.certify()
    results = audit(cert, examples=int(args.examples), seed=int(getattr(args, "seed", 0)))
    if getattr(args, "json", False):
        print(json.dumps([r.to_dict() for r in results], indent=2))
    else:
        print(f"scenario: {scenario.name} ({scenario.source})")
        print(
            f"audit of the certificate (polytope {cert.polytope.name}, h = {cert.model.h:g} s, "
            f"gamma = {cert.model.gamma:g} s, N = {cert.horizon}); "
            f"budget {args.examples} hypothesis cases per claim, seed {getattr(args, 'seed', 0)}"
        )
        print(format_table(results))
    return 1 if any(r.counterexamples for r in results) else 0
