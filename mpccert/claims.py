r"""The paper's claims as margin functions: one pure function per statement.

:func:`~mpccert.certificate.certify` checks the *hypotheses* of the paper for
a design; the functions here evaluate its *conclusions* at one example (a
state, an input, a sample index) and :func:`mpccert.audit.audit` searches
for an example that breaks one.  Each returns a *margin*, a relative slack,
non-negative when the claim holds at that example.  Margins include a
round-off allowance of ``rtol`` times the size of the terms compared (the
convention of :class:`~mpccert.certificate.Check`), so a margin below zero
is a violation beyond round-off.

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

Nothing here draws examples or needs ``hypothesis``; the matrices are
arguments (or come from a certificate), so that a hypothesis of a theorem
can be broken on purpose.

Examples
--------
>>> import numpy as np
>>> import mpccert
>>> from mpccert.claims import theorem1_margin
>>> cert = mpccert.paper_scenario().certify()
>>> theorem1_margin(cert, np.full(12, 0.1)) >= 0
True
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np
import numpy.typing as npt

from .certificate import Certificate
from .constraints import input_set_bounds, lemma2_bounds, lemma3_bounds
from .errors import InvalidParameterError
from .layout import ACCELERATION, FILTER
from .model import OuterLoopModel, filter_coefficients
from .polytope import Polytope, chebyshev_ball

__all__ = [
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
    "MPC_COST_RTOL",
    "MPC_COST_ATOL",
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


def input_set_margin(
    polytope: Polytope, a_d: Any, eta: Any, rho_now: float, rho_next: float, h_over_gamma: float,
    *, rtol: float = DEFAULT_RTOL,
) -> float:
    r"""Theorem 2: how non-empty :math:`\mathscr U'_{i|k}` is — its Chebyshev radius over :math:`\rho_{i|k}`.

    The largest Euclidean ball :math:`\{u : \|u - c\| \le r\}` inside
    :math:`\{u : \rho^- \le Fu \le \rho^+\}` (eqs. R-, R+) is found by a
    linear program (:func:`~mpccert.polytope.chebyshev_ball`); :math:`r < 0` means the set is empty.  The
    margin is :math:`r/\rho_{i|k} + \text{rtol}`.
    """
    F = polytope.rows
    s = input_set_bounds(F, a_d, eta, rho_now, rho_next, h_over_gamma)
    _, r = chebyshev_ball(F, s.lower, s.upper, cap=10.0 * max(rho_now, rho_next))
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
