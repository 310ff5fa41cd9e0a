r"""The claims of Lemmas 1-4 and Theorems 2-3 for the ball, as margin functions and strategies.

One pure function per claim, each a **relative slack** (:math:`\ge 0` when the
claim holds, plus a round-off allowance ``rtol``), in the style of
:mod:`mpccert.audit`; ``tests/test_ball.py`` checks each one as a property and
breaks one hypothesis at a time to show it can fail.  Derivations:
``docs/theory.md``, section "The exact ball".

=====================  ==================================================  =============================
claim                  margin                                              argument for the ball
=====================  ==================================================  =============================
Lemma 1                :func:`ball_intersample_margin`                      unchanged (convexity)
Lemma 2                :func:`ball_lemma2_margin`                           unchanged (affine image)
Lemma 3                :func:`ball_lemma3_margin`                           unchanged (affine image)
Theorem 2              :func:`ball_input_set_margin`, origin witness        triangle inequality (new)
Lemma 4                :func:`ball_lemma4_margin`                           triangle inequality (new)
Theorem 3 (cube)       :func:`ball_cube_margin`                             corner norm :math:`\sqrt3 u_{\max}`
Theorem 3 (fallback)   :func:`ball_fallback_margin`                         Lemma 4 + cube
=====================  ==================================================  =============================
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from .ball import ball, ball_input_set
from .constraints import coefficients
from .errors import InvalidParameterError
from .layout import ACCELERATION, FILTER
from .model import OuterLoopModel, filter_coefficients

__all__ = [
    "DEFAULT_RTOL",
    "ball_intersample_margin",
    "ball_lemma2_margin",
    "ball_lemma3_margin",
    "ball_input_set_margin",
    "ball_origin_margin",
    "ball_lemma4_margin",
    "ball_cube_margin",
    "ball_fallback_margin",
    "points_in_ball",
    "ball_state_pairs",
    "admissible_ball_states",
    "BALL_CLAIMS",
]

FloatArray = npt.NDArray[np.float64]

DEFAULT_RTOL = 1e-9
"""Relative round-off allowance added to every margin (as in :mod:`mpccert.audit`)."""


def _v(name: str, v: Any) -> FloatArray:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,):
        raise InvalidParameterError(f"{name}: expected a 3-vector; got shape {a.shape}.")
    return a


def ball_intersample_margin(
    model: OuterLoopModel, rho: float, a_d: Any, eta: Any, u: Any, *, samples: int = 65, tau: Any = (),
    rtol: float = DEFAULT_RTOL,
) -> float:
    r"""Lemma 1 for the ball: :math:`(\rho - \max_\tau\|a_d(t_k+\tau)\|)/\rho` on ``samples`` points of :math:`[0, h]`.

    :math:`a_d(t_k+\tau) = \alpha(\tau)a_d + \beta(\tau)\eta + (1-\alpha(\tau)-\beta(\tau))u`
    (eq. a(t) coupled; plus any extra times ``tau`` in :math:`[0, h]`) is a convex combination, so it stays in any convex set
    holding :math:`a_d, \eta, u`; :math:`\rho_{0|k} \le \rho(t)` on the
    interval (eq. R(k)) then gives eq. (TV cons coupled) itself.
    """
    grid = np.concatenate([np.linspace(0.0, model.h, int(samples)), np.asarray(tau, dtype=np.float64).ravel()])
    al, be, rest = filter_coefficients(grid, model.gamma)
    a_t = al[:, None] * _v("a_d", a_d) + be[:, None] * _v("eta", eta) + rest[:, None] * _v("u", u)
    return (rho - float(np.max(np.linalg.norm(a_t, axis=1)))) / rho + rtol


def _next(model: OuterLoopModel, a_d: FloatArray, eta: FloatArray, u: FloatArray) -> FloatArray:
    x = np.zeros(12)
    x[ACCELERATION] = a_d
    x[FILTER] = eta
    return model.A_d @ x + model.B_d @ u


def ball_lemma2_margin(
    model: OuterLoopModel, a_d: Any, eta: Any, u: Any, rho_next: float, *, rtol: float = DEFAULT_RTOL,
) -> float:
    r"""Lemma 2 for the ball: :math:`\min(\rho_{i+1|k} - \|a_d(k+1)\|,\ (1-\alpha-\beta)(\tilde r - \|u - \tilde c\|))/\rho_{i+1|k}`.

    :math:`a_d(k+1)` comes from the exact discretisation :math:`x^+ = A_dx + B_du`;
    the second term is membership in Lemma 2's ball
    (:func:`~mpccert.ball.lemma2_ball`).  Both are the same number (the
    lemma is an *iff*), so an input outside the ball makes both negative.
    """
    from .ball import lemma2_ball

    a_d, eta, u = _v("a_d", a_d), _v("eta", eta), _v("u", u)
    s_set = rho_next - float(np.linalg.norm(_next(model, a_d, eta, u)[ACCELERATION]))
    s_ball = model.one_minus_alpha_beta * float(lemma2_ball(a_d, eta, rho_next, model.h_over_gamma).slack(u))
    return min(s_set, s_ball) / rho_next + rtol


def ball_lemma3_margin(
    model: OuterLoopModel, eta: Any, u: Any, rho_next: float, *, rtol: float = DEFAULT_RTOL,
) -> float:
    r"""Lemma 3 for the ball: as :func:`ball_lemma2_margin` for :math:`\eta(k+1)` and :func:`~mpccert.ball.lemma3_ball`."""
    from .ball import lemma3_ball

    eta, u = _v("eta", eta), _v("u", u)
    s_set = rho_next - float(np.linalg.norm(_next(model, np.zeros(3), eta, u)[FILTER]))
    s_ball = model.one_minus_alpha * float(lemma3_ball(eta, rho_next, model.h_over_gamma).slack(u))
    return min(s_set, s_ball) / rho_next + rtol


def ball_input_set_margin(
    a_d: Any, eta: Any, rho_now: float, rho_next: float, h_over_gamma: float, *, rtol: float = DEFAULT_RTOL,
) -> float:
    r"""Theorem 2 for the ball: the Chebyshev radius of :math:`\mathscr U'_{i|k}` over :math:`\rho_{i|k}`.

    Negative when the intersection of the three balls is empty
    (:meth:`~mpccert.ball.BallInputSet.chebyshev`).
    """
    t, _ = ball_input_set(a_d, eta, rho_now, rho_next, h_over_gamma).chebyshev()
    return t / rho_now + rtol


def ball_origin_margin(
    a_d: Any, eta: Any, rho_now: float, rho_next: float, h_over_gamma: float, *, rtol: float = DEFAULT_RTOL,
) -> float:
    r"""Theorem 2's proof witness for the ball: :math:`u = 0 \in \mathscr U'_{i|k}`, in state units.

    .. math::

        m = \min(\rho_{i+1|k} - \|\alpha a_d + \beta\eta\|,\ \rho_{i+1|k} - \alpha\|\eta\|)/\rho_{i|k},

    i.e. :math:`(1-\alpha-\beta)(\tilde r - \|\tilde c\|)` and
    :math:`(1-\alpha)(\bar r - \|\bar c\|)` without the division by the
    small factors (the input ball always holds 0).
    """
    alpha, beta, _, _ = coefficients(h_over_gamma)
    a_d, eta = _v("a_d", a_d), _v("eta", eta)
    s = min(rho_next - float(np.linalg.norm(alpha * a_d + beta * eta)), rho_next - alpha * float(np.linalg.norm(eta)))
    return s / rho_now + rtol


def ball_lemma4_margin(
    a_d: Any, eta: Any, rho_now: float, rho_next: float, h_over_gamma: float, rho_star: float,
    *, rtol: float = DEFAULT_RTOL,
) -> float:
    r"""Lemma 4 for the ball: the exact slack of :math:`\rho^*\mathcal B \subset \mathscr U'_{i|k}`, in state units.

    :math:`R\mathcal B \subset \mathcal B(c, r)` iff :math:`\|c\| + R \le r`, so

    .. math::

        m = \min\big(\rho_{i|k} - \rho^*,\ \rho_{i+1|k} - \|\alpha a_d + \beta\eta\| - (1-\alpha-\beta)\rho^*,\
        \rho_{i+1|k} - \alpha\|\eta\| - (1-\alpha)\rho^*\big)/\rho_{i|k}.
    """
    alpha, beta, one_a, one_ab = coefficients(h_over_gamma)
    a_d, eta = _v("a_d", a_d), _v("eta", eta)
    s = min(
        rho_now - rho_star,
        rho_next - float(np.linalg.norm(alpha * a_d + beta * eta)) - one_ab * rho_star,
        rho_next - alpha * float(np.linalg.norm(eta)) - one_a * rho_star,
    )
    return s / rho_now + rtol


def ball_cube_margin(u: Any, rho: float, *, rtol: float = DEFAULT_RTOL) -> float:
    r"""A point of the saturation cube lies in :math:`\rho\mathcal B`: :math:`(\rho - \|u\|)/\rho`."""
    return (rho - float(ball().gauge(_v("u", u)))) / rho + rtol


def ball_fallback_margin(
    certificate: Any, k: int, x: Any, *, level: float | None = None, rtol: float = DEFAULT_RTOL,
) -> float:
    r"""Theorem 3's fallback for the ball: the slack of :math:`\mathrm{sat}(Kx) \in \mathscr U'_{0|k}`, in state units.

    The slacks of the three balls are each multiplied by their factor
    (1, :math:`1-\alpha-\beta`, :math:`1-\alpha`) so they are distances in
    m/s² of :math:`u`, :math:`a_d(k+1)`, :math:`\eta(k+1)` to their bounds;
    the margin is the smallest over :math:`\rho(k)`.
    """
    c = certificate
    x = np.asarray(x, dtype=np.float64)
    lvl = c.u_max if level is None else float(level)
    u = np.clip(c.K @ x, -lvl, lvl)
    rho_now, rho_next = float(c.rho_k[k]), float(c.rho_k[k + 1])
    S = ball_input_set(x[ACCELERATION], x[FILTER], rho_now, rho_next, c.model.h_over_gamma)
    _, _, one_a, one_ab = coefficients(c.model.h_over_gamma)
    slack = S.slacks(u) * np.array([1.0, one_ab, one_a])
    return float(np.min(slack)) / rho_now + rtol


# ------------------------------------------------------------ strategies
def points_in_ball(rho: float = 1.0) -> Any:
    r"""Hypothesis strategy: points of :math:`\rho\mathcal B`, half of them on the sphere.

    A unit direction (uniform in :math:`z` and azimuth, so uniform on the
    sphere) times :math:`\rho f`, :math:`f = 1` or :math:`f \in [0, 1]`.
    """
    from hypothesis import strategies as st

    rho = float(rho)
    if not (math.isfinite(rho) and rho > 0):
        raise InvalidParameterError(f"rho must be a positive number; got {rho!r}.")

    @st.composite
    def point(draw: Any) -> FloatArray:
        return rho * draw(_fraction()) * draw(_direction())

    return point()


def _direction() -> Any:
    from hypothesis import strategies as st

    @st.composite
    def direction(draw: Any) -> FloatArray:
        z = draw(st.floats(-1.0, 1.0), label="direction z")
        phi = draw(st.floats(0.0, 2.0 * math.pi), label="direction angle")
        s = math.sqrt(max(0.0, 1.0 - z * z))
        return np.array([s * math.cos(phi), s * math.sin(phi), z])

    return direction()


def _fraction() -> Any:
    from hypothesis import strategies as st

    return st.one_of(st.just(1.0), st.floats(0.0, 1.0))


def ball_state_pairs(rho: float) -> Any:
    r"""Hypothesis strategy: :math:`(a_d, \eta)` in :math:`\rho\mathcal B`, a third of them aligned.

    The worst cases of Theorem 2 and Lemma 4 have :math:`a_d` and :math:`\eta`
    on the sphere in one direction (:math:`\|\alpha a_d + \beta\eta\| =
    (\alpha+\beta)\rho`); independent draws almost never hit them, so a third
    of the pairs are :math:`(\rho f_1 e, \rho f_2 e)`.
    """
    from hypothesis import strategies as st

    rho = float(rho)

    @st.composite
    def pair(draw: Any) -> tuple[FloatArray, FloatArray]:
        if draw(st.integers(0, 2), label="aligned") == 0:
            e = draw(_direction())
            return rho * draw(_fraction()) * e, rho * draw(_fraction()) * e
        return draw(points_in_ball(rho)), draw(points_in_ball(rho))

    return pair()


def admissible_ball_states(certificate: Any, *, scale_min: float = 1e-3, scale_max: float = 1e3) -> Any:
    r"""Hypothesis strategy: ``(k, x)`` with :math:`a_d, \eta \in \rho(k)\mathcal B`, half at critical ``k``.

    As :func:`mpccert.strategies.admissible_states`, for the ball: the
    states Theorem 2 and Lemma 4 speak of (:math:`\tilde p, \tilde v` free,
    norm log-uniform in ``[scale_min, scale_max]``); ``k`` is half the time
    one of :func:`~mpccert.strategies.critical_indices` (where the terms of
    Lemma 4 are attained), and :math:`(a_d, \eta)` come from
    :func:`ball_state_pairs`.
    """
    from hypothesis import strategies as st

    from .strategies import sample_index

    rho_k = np.asarray(certificate.rho_k, dtype=np.float64)
    last = int(rho_k.size) - 2
    if not (0 < scale_min <= scale_max and math.isfinite(scale_max)):
        raise InvalidParameterError(f"scale_min, scale_max must satisfy 0 < min <= max < inf; got {scale_min!r}, {scale_max!r}.")
    index = sample_index(certificate, last)

    @st.composite
    def state(draw: Any) -> tuple[int, FloatArray]:
        k = draw(index, label="k")
        x = np.empty(12)
        d = draw(st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6), label="p~, v~ direction")
        d = np.asarray(d, dtype=np.float64)
        nrm = float(np.linalg.norm(d))
        scale = math.exp(draw(st.floats(math.log(scale_min), math.log(scale_max)), label="log scale"))
        x[:6] = scale * d / nrm if nrm > 0 else 0.0
        a_d, eta = draw(ball_state_pairs(float(rho_k[k])), label="a_d, eta")
        x[ACCELERATION], x[FILTER] = a_d, eta
        return k, x

    return state()


# ------------------------------------------------------ the audit's claim table for the ball
def _s_lemma1(c: Any) -> Any:
    from hypothesis import strategies as st

    from .strategies import sample_index

    @st.composite
    def draw(d: Any) -> tuple[int, FloatArray, FloatArray, FloatArray, float]:
        k = d(sample_index(c.cert, c.rho.size - 1), label="k")
        pts = points_in_ball(float(c.rho[k]))
        return k, d(pts, label="a_d"), d(pts, label="eta"), d(pts, label="u"), d(st.floats(0.0, c.model.h), label="tau")

    return draw()


def _s_next(c: Any) -> Any:
    from hypothesis import strategies as st

    from .strategies import sample_index

    @st.composite
    def draw(d: Any) -> tuple[int, FloatArray, FloatArray, FloatArray]:
        k = d(sample_index(c.cert, c.rho.size - 2), label="k")
        a_d, eta = d(ball_state_pairs(float(c.rho[k])), label="a_d, eta")
        return k, a_d, eta, d(points_in_ball(float(c.rho[k + 1])), label="target")

    return draw()


def _s_pair(c: Any) -> Any:
    return admissible_ball_states(c.cert, scale_min=c.scale[0], scale_max=c.scale[1])


def _s_cube(c: Any) -> Any:
    from hypothesis import strategies as st

    coordinate = st.one_of(st.sampled_from([-1.0, 1.0]), st.floats(-1.0, 1.0))  # corners half the time
    return st.lists(coordinate, min_size=3, max_size=3).map(lambda v: c.cert.u_max * np.array(v))


def _input_to(c: Any, a_d: FloatArray, eta: FloatArray, target: FloatArray, which: str) -> FloatArray:
    """The input that steers a_d (or eta) exactly to ``target``, from the exact B_d."""
    rows = ACCELERATION if which == "a_d" else FILTER
    free = _next(c.model, a_d, eta, np.zeros(3))[rows]
    return (target - free) / float(c.model.B_d[rows.start, 0])


def _m_lemma1(c: Any, ex: Any) -> float:
    k, a_d, eta, u, tau = ex
    return ball_intersample_margin(c.model, float(c.rho[k]), a_d, eta, u, tau=[tau], rtol=c.rtol)


def _m_lemma2(c: Any, ex: Any) -> float:
    k, a_d, eta, target = ex
    return ball_lemma2_margin(c.model, a_d, eta, _input_to(c, a_d, eta, target, "a_d"), float(c.rho[k + 1]), rtol=c.rtol)


def _m_lemma3(c: Any, ex: Any) -> float:
    k, _, eta, target = ex
    u = _input_to(c, np.zeros(3), eta, target, "eta")
    return ball_lemma3_margin(c.model, eta, u, float(c.rho[k + 1]), rtol=c.rtol)


def _m_theorem2(c: Any, ex: Any) -> float:
    k, x = ex
    return ball_input_set_margin(x[ACCELERATION], x[FILTER], float(c.rho[k]), float(c.rho[k + 1]), c.r, rtol=c.rtol)


def _m_lemma4(c: Any, ex: Any) -> float:
    k, x = ex
    return ball_lemma4_margin(x[ACCELERATION], x[FILTER], float(c.rho[k]), float(c.rho[k + 1]), c.r,
                              c.cert.rho_star, rtol=c.rtol)


def _m_cube(c: Any, u: FloatArray) -> float:
    return ball_cube_margin(u, c.cert.rho_star, rtol=c.rtol)


def _m_fallback(c: Any, ex: Any) -> float:
    k, x = ex
    return ball_fallback_margin(c.cert, k, x, rtol=c.rtol)


BALL_CLAIMS: tuple[tuple[str, str, Any, Any, str, bool, int], ...] = (
    ("lemma1", "a_d(t) stays in rho_0|k B on [t_k, t_k+1] for a_d, eta, u in rho_0|k B [Lemma 1 for the ball]",
     _s_lemma1, _m_lemma1, "lemma1", False, 4),
    ("lemma2", "u in B(c~, r~) puts a_d(k+1) in rho_i+1|k B [Lemma 2 for the ball]",
     _s_next, _m_lemma2, "next", False, 8),
    ("lemma3", "u in B(c-, r-) puts eta(k+1) in rho_i+1|k B [Lemma 3 for the ball]",
     _s_next, _m_lemma3, "next", False, 8),
    ("theorem2", "U'_i|k (three balls) is non-empty for a_d, eta in rho(k) B [Theorem 2 for the ball]",
     _s_pair, _m_theorem2, "kx", False, 1),
    ("lemma4", "U'' = rho* B lies in U'_i|k for a_d, eta in rho(k) B [Lemma 4 for the ball]",
     _s_pair, _m_lemma4, "kx", True, 8),
    ("cube", "the saturation cube [-u_max, u_max]^3 lies in rho* B [Theorem 3 for the ball]",
     _s_cube, _m_cube, "u", True, 16),
    ("fallback", "sat(K x) lies in U'_0|k (three balls) for a_d, eta in rho(k) B [Theorem 3 for the ball]",
     _s_pair, _m_fallback, "kx", True, 8),
)
"""The ball's versions of the audit's set-dependent claims: ``(key, claim, strategy, margin, json kind, needs
the saturation level, batch)``; the audit swaps them in for a certificate on the ball (the claims that do
not involve the set -- Theorem 1, the terminal decrease, the closed loop -- are the polytopes').  There is
no ``inscribed`` claim: the ball *is* eq. (TV cons coupled)."""
