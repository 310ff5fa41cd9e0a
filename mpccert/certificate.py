r"""The stability certificate of Theorem 3, as data that checks itself.

:func:`certify` computes every quantity of the stability proof for a design
(model, thrust margin, polytope, weights, horizon) and records one
:class:`Check` per hypothesis or inequality of Theorems 1-3 and Lemma 4.  A
hypothesis that fails is a failing check, not an exception:
:meth:`Certificate.verify` recomputes every check from the stored matrices
and raises only when asked to (``strict=True``).

Quantities and their equations:

=====================  =================================================
``A_d, B_d``           eq. (DT system dynamics)
``M_c``                eq. (Mc)
``kappa``              eq. (kappa): :math:`\kappa B_d^\top M_c B_d \prec I`
``K``                  eq. (smallgain): :math:`K = -\kappa B_d^\top M_c A_d`
``M_q``                eq. (Mq)
``rho_k``              eq. (R(k))
``rho_star``           Lemma 4, eqs. (R*), (R star bound)
``u_max``              :math:`\rho^*\cdot c` (Theorem 3; :math:`c = 1/\sqrt3` for the dodecahedron and the cube)
``L_u``                Theorem 3: :math:`L_u u_{\max} > 1`
``lam``                eq. (lambda eq)
``theta``              eq. (theta)
=====================  =================================================

``certify(..., rigorous=True)`` proves every check in ball arithmetic
instead (:mod:`mpccert.rigorous`): each :class:`Check` then has a status
``"proved"``/``"refuted"``/``"undecided"`` and an enclosure of its margin.

Where it lives: this module holds the pipeline (:func:`certify`, which
computes the quantities and builds the certificate); the result type
:class:`Certificate` and its renderings are in :mod:`mpccert.certificate_result`,
:class:`Check` and :class:`Tolerances` in :mod:`mpccert.check`, the float
checks and the formulas :func:`theta_bound`, :func:`lambda_value` in
:mod:`mpccert.float_checks`.  Every name is re-exported here.
"""

from __future__ import annotations

import math
import time
from types import SimpleNamespace
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from . import rigorous as rig
from ._validation import as_positive_int, as_scalar, as_square_psd
from .ball import Ball, ball_saturation_level, is_ball
from .check import Check, Relation, Tolerances, _jsonable, _num, _REL, _slug  # noqa: F401 - re-exported: these lived here
from .certificate_result import Certificate, _ReadOnlyTimings, rho_source  # noqa: F401 - re-exported: these lived here
from .constraints import RhoStar, rho_star
from .errors import InvalidParameterError, NotMarginallyStableError, UncontrollableError
from .float_checks import _evaluate_checks, _is_diagonal, _sym_eig, lambda_value, theta_bound  # noqa: F401 - re-exported
from .layout import INPUT_DIM, STATE_DIM, to_block
from .margin import ThrustMargin, hgamma_condition
from .model import OuterLoopModel
from .polytope import Polytope
from .rigorous import DEFAULT_PRECISION, projected_mc, rigorous_checks
from .stability import compute_mc, controllability, marginal_stability, small_gain

__all__ = ["Check", "Tolerances", "Certificate", "certify", "theta_bound", "lambda_value"]

FloatArray = npt.NDArray[np.float64]


def certify(
    model: OuterLoopModel,
    margin: ThrustMargin,
    polytope: Polytope,
    Q: Any,
    R: Any,
    N: int | None = None,
    *,
    Q_layout: str = "block",
    mc_method: Literal["lyapunov", "sdp"] = "lyapunov",
    kappa_fraction: float = 0.5,
    lu_factor: float = 1.01,
    theta_factor: float = 1.0,
    tolerances: Tolerances | None = None,
    rigorous: bool = False,
) -> Certificate:
    r"""Compute the stability certificate of Theorem 3 for a design.

    Parameters
    ----------
    model : OuterLoopModel
        Supplies :math:`A_d, B_d, h, \gamma`.
    margin : ThrustMargin
        Supplies :math:`\rho(j)`; its ``h`` must equal ``model.h``.
    polytope : Polytope
        The set :math:`\mathscr U` (e.g. :func:`~mpccert.polytope.dodecahedron`).
    Q : (12, 12) or (12,) array_like
        Stage state weight, positive definite; a vector is its diagonal.
    R : (3, 3) or (3,) array_like
        Stage input weight, positive definite.
    N : int, optional
        Prediction horizon; defaults to ``margin.horizon`` and may not exceed it.
    Q_layout : {"block", "per-axis"}, optional
        The layout ``Q`` is written in (see :mod:`mpccert.layout`); default
        ``"block"``, the library's own.
    mc_method : {"lyapunov", "sdp"}, optional
        How :math:`M_c` is built (:func:`~mpccert.stability.lyapunov_mc` or
        :func:`~mpccert.stability.sdp_mc`).
    kappa_fraction : float, optional
        :math:`\kappa/\kappa_{\sup}` in (0, 1); default 0.5.
    lu_factor : float, optional
        :math:`L_u u_{\max}`; must be > 1 for Theorem 3 (a smaller value is
        accepted and reported as a failing check).  Default 1.01: just above
        the infimum, since :math:`\lambda` grows with :math:`L_u`.
    theta_factor : float, optional
        :math:`\Theta/\Theta_{\min}`; default 1 (eq. theta is non-strict).
    tolerances : Tolerances, optional
    rigorous : bool, optional
        Prove every check in ball arithmetic (:mod:`mpccert.rigorous`):
        statuses ``"proved"``/``"refuted"``/``"undecided"`` with enclosures
        of the margins.  :math:`\rho(j)` is then taken from
        ``margin.enclosure()`` (proved bounds); the MPC radii
        :attr:`Certificate.rho_k` are the lower bounds, :math:`\rho^*` is the
        lower end of the enclosure of eq. (R*) on them, and :math:`\Theta_{\min}`
        a proved upper bound of eq. (theta).  Default False.

    Returns
    -------
    Certificate

    Raises
    ------
    NotMarginallyStableError, UncontrollableError
        When :math:`M_c` or :math:`M_q` cannot be computed at all.
    InvalidParameterError, DimensionError
        For bad input, or ``rigorous=True`` with a margin that cannot
        enclose :math:`\rho(j)`.
    """
    if not isinstance(rigorous, bool):
        raise InvalidParameterError(f"rigorous must be True or False; got {rigorous!r}.")
    bounds_arg: tuple[Any, Any] | None = None
    t_enc = 0.0
    if rigorous:
        if not isinstance(margin, ThrustMargin):
            raise InvalidParameterError(f"margin must be a ThrustMargin; got {type(margin).__name__}.")
        t0 = time.perf_counter()
        enc = margin.enclosure()
        t_enc = time.perf_counter() - t0
        bounds_arg = (enc.lower, enc.upper)
    return _certify(
        model, margin, polytope, Q, R, N, Q_layout=Q_layout, mc_method=mc_method,
        kappa_fraction=kappa_fraction, lu_factor=lu_factor, theta_factor=theta_factor,
        tolerances=tolerances, rho_bounds=bounds_arg, enclosure_seconds=t_enc,
    )


def _certify(
    model: OuterLoopModel,
    margin: ThrustMargin,
    polytope: Polytope,
    Q: Any,
    R: Any,
    N: int | None = None,
    *,
    Q_layout: str = "block",
    mc_method: Literal["lyapunov", "sdp"] = "lyapunov",
    kappa_fraction: float = 0.5,
    lu_factor: float = 1.01,
    theta_factor: float = 1.0,
    tolerances: Tolerances | None = None,
    rho_bounds: tuple[Any, Any] | None = None,
    enclosure_seconds: float = 0.0,
    prec: int | None = None,
) -> Certificate:
    """:func:`certify`; with ``rho_bounds = (lower, upper)`` the rigorous certificate on those bounds of rho(j)."""
    timings: dict[str, float] = {}
    t_all = time.perf_counter()
    if not isinstance(model, OuterLoopModel):
        raise InvalidParameterError(f"model must be an OuterLoopModel; got {type(model).__name__}.")
    if not isinstance(margin, ThrustMargin):
        raise InvalidParameterError(f"margin must be a ThrustMargin; got {type(margin).__name__}.")
    if not isinstance(polytope, (Polytope, Ball)):
        raise InvalidParameterError(
            f"polytope must be a Polytope (mpccert.polytope) or the Ball (mpccert.ball.ball()); "
            f"got {type(polytope).__name__}."
        )
    if abs(margin.h - model.h) > 1e-12 * model.h:
        raise InvalidParameterError(
            f"margin.h = {margin.h} differs from model.h = {model.h}: build the ThrustMargin "
            "with the model's sampling period."
        )
    if N is None:
        N = margin.horizon
    N = as_positive_int("N", N)
    if N > margin.horizon:
        raise InvalidParameterError(
            f"N = {N} exceeds the horizon the margin was computed for ({margin.horizon}); "
            f"build the ThrustMargin with horizon >= {N}."
        )
    tol = tolerances if tolerances is not None else Tolerances()
    Qb = as_square_psd("Q", Q, STATE_DIM)
    Qb = to_block(Qb, Q_layout)
    Rm = as_square_psd("R", R, INPUT_DIM)
    kappa_fraction = as_scalar("kappa_fraction", kappa_fraction, positive=True)
    lu_factor = as_scalar("lu_factor", lu_factor, positive=True)
    theta_factor = as_scalar("theta_factor", theta_factor, positive=True)

    A, B = model.A_d, model.B_d
    t0 = time.perf_counter()
    ms = marginal_stability(A, circle_tol=tol.circle, normality_tol=tol.normality)
    if not ms.holds:
        raise NotMarginallyStableError(f"A_d is not marginally stable: {ms.reason}.")
    ctr = controllability(A, B, tol=tol.controllability)
    if not ctr.holds:
        raise UncontrollableError(
            f"(A_d, B_d) is not controllable: PBH margin {ctr.pbh_margin:.3g} at eigenvalue "
            f"{ctr.worst_eigenvalue:.6g} (tolerance {tol.controllability:g})."
        )
    timings["hypotheses"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    options: dict[str, Any] = (
        {"circle_tol": tol.circle, "normality_tol": tol.normality} if mc_method == "lyapunov" else {}
    )
    mc = compute_mc(A, mc_method, **options)
    timings["M_c"] = time.perf_counter() - t0

    M_c = mc.M_c
    if rho_bounds is not None and prec is None:
        prec = DEFAULT_PRECISION
    if rho_bounds is not None:
        # Rigorous mode: the MPC uses the float rounding of the proved matrix M_c_hat, the projection of
        # M_c onto the matrices exactly invariant on the unit directions (idempotent; see mpccert.rigorous).
        M_c = projected_mc(model, mc.M_c, prec=prec)
    t0 = time.perf_counter()
    sg = small_gain(A, B, M_c, kappa_fraction=kappa_fraction)
    timings["K, M_q"] = time.perf_counter() - t0

    n_rho = margin.steps + N
    c_half = polytope.cube_halfwidth
    rho_up: FloatArray | None = None
    if rho_bounds is None:
        rho_k = np.asarray(margin.rho_k[:n_rho], dtype=np.float64).copy()
        bounds = rho_star(rho_k, model.h_over_gamma)
        # the ball: the largest double with 3 u_max^2 <= rho*^2, exact (paper note 79)
        u_max = ball_saturation_level(bounds.rho_star) if is_ball(polytope) else bounds.rho_star * c_half
        th_min = theta_bound(Qb, Rm, sg.K)
        theta = theta_factor * th_min
    else:
        prec = rig.DEFAULT_PRECISION if prec is None else int(prec)
        lower, upper = rig._check_rho(*rho_bounds)
        if lower.size < n_rho:
            raise InvalidParameterError(
                f"the rho enclosure has {lower.size} intervals; the run of {margin.steps} steps with horizon {N} "
                f"needs {n_rho}."
            )
        t0 = time.perf_counter()
        rho_k = lower[:n_rho].copy()
        rho_up = upper[:n_rho].copy()
        rho_up.setflags(write=False)
        enc = rig.rho_star_enclosure(rho_k, rho_up, model.h, model.gamma, prec=prec)
        fb = rho_star(rho_k, model.h_over_gamma)
        # The MPC imposes rho_lower; rho* is the lower end of eq. (R*) on it (Lemma 4 holds for any smaller radius).
        bounds = RhoStar(
            rho_tilde_plus_min=enc["tilde"][0], rho_bar_plus_min=enc["bar"][0], rho_min=enc["min"][0],
            rho_star=enc["imposed"][0], k_tilde=fb.k_tilde, k_bar=fb.k_bar, k_min=fb.k_min, binding=fb.binding,
        )
        u_max = (ball_saturation_level(bounds.rho_star) if is_ball(polytope)
                 else rig.saturation_level(bounds.rho_star, polytope.rows, prec=prec))
        th_min = rig.theta_min_upper(model, M_c, sg.kappa, Qb, Rm, prec=prec)
        theta = rig.product_upper(theta_factor, th_min, prec=prec)
        timings["rigorous setup"] = time.perf_counter() - t0
    rho_k.setflags(write=False)
    hg = hgamma_condition(rho_k, model.h_over_gamma)
    # With rho* <= 0 (the h/gamma condition fails) there is no saturation
    # level, so L_u and lambda are undefined: NaN, and their checks fail.
    L_u = lu_factor / u_max if u_max > 0 else math.nan
    lam = lambda_value(sg.kappa, L_u, A, B, sg.M_q, M_c) if u_max > 0 else math.nan
    for arr in (Qb, Rm):
        arr.setflags(write=False)

    contents = dict(
        model=model, polytope=polytope, Q=Qb, R=Rm, horizon=N, M_c=M_c, mc=mc,
        kappa=sg.kappa, kappa_sup=sg.kappa_sup, kappa_fraction=kappa_fraction, K=sg.K,
        M_q=sg.M_q, rho_k=rho_k, bounds=bounds, hgamma=hg, cube_halfwidth=c_half,
        u_max=u_max, L_u=L_u, lu_factor=lu_factor, lam=lam, theta=theta,
        theta_min=th_min, theta_factor=theta_factor, marginal=ms, controllable=ctr,
        tolerances=tol,
    )
    view = SimpleNamespace(**contents, A_d=A, B_d=B, rho_k_upper=rho_up)
    t0 = time.perf_counter()
    proof = None
    if rho_bounds is None:
        checks = _evaluate_checks(view)  # type: ignore[arg-type]
    else:
        checks, proof = rigorous_checks(view, prec=prec)  # type: ignore[arg-type]
        timings["rho enclosure"] = enclosure_seconds
    timings["checks"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_all + enclosure_seconds
    return Certificate(
        **contents, checks=checks, timings=timings, rigorous=rho_bounds is not None,
        rho_k_upper=rho_up, proof=proof,
    )
