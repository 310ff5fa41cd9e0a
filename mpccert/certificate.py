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
"""

from __future__ import annotations

import json
import math
import re
import time
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from ._validation import as_positive_int, as_scalar, as_square_psd
from .constraints import RhoStar, rho_star
from .errors import CertificateError, InvalidParameterError, NotMarginallyStableError, UncontrollableError
from .layout import INPUT_DIM, STATE_DIM, to_block
from .margin import HGammaCondition, ThrustMargin, hgamma_condition
from .notation import citation_labels, cite_text, display, pad, unicode_math, unit_of
from .notation import width as text_width
from .model import OuterLoopModel
from .ball import Ball, ball_saturation_level, is_ball
from .polytope import Polytope
from .stability import (
    DEFAULT_CIRCLE_TOL,
    DEFAULT_NORMALITY_TOL,
    Controllability,
    MarginalStability,
    McResult,
    compute_mc,
    controllability,
    marginal_stability,
    small_gain,
)

__all__ = ["Check", "Tolerances", "Certificate", "certify", "theta_bound", "lambda_value"]

FloatArray = npt.NDArray[np.float64]
Relation = Literal["<", "<=", ">", ">="]


def _slug(name: str) -> str:
    """A snake_case key from a check's name (for checks built without an explicit key)."""
    return "_".join(re.findall(r"[a-z0-9]+", name.lower()))[:60] or "check"


@dataclass(frozen=True)
class Check:
    """One hypothesis or inequality of the paper, evaluated for a design.

    Attributes
    ----------
    name : str
        What is checked, in words.
    equation : str
        Where it comes from in the paper, as the printed paper numbers it
        (e.g. ``"eq. (5)"``).  A citation given by LaTeX label
        (``"eq. (kappa)"``) is rewritten to the printed number on
        construction (:func:`mpccert.notation.cite_text`); the labels stay
        available as :attr:`equation_labels`.
    value, bound : float
        The two sides: the check is ``value <relation> bound``.
    relation : {"<", "<=", ">", ">="}
    holds : bool
        ``status`` is ``"holds"`` (float mode) or ``"proved"`` (rigorous mode).
    margin : float
        Signed distance to the bound, positive when the inequality holds
        exactly: ``bound - value`` for ``<``/``<=``, ``value - bound`` for
        ``>``/``>=``.  A numerical allowance is never folded into it (see
        ``tolerance``).
    key : str
        A stable snake_case identifier (e.g. ``"kappa_gain"``), the same in
        float and rigorous mode (rigorous mode adds ``"mc_hat_distance"``);
        select checks by it (:meth:`Certificate.check`), not by their name.
    tolerance : float
        Numerical allowance: the check holds when ``margin >= -tolerance``
        (``> -tolerance`` for a strict relation).  0 for an exact
        inequality.  A negative value demands clearance (the PBH margin must
        exceed round-off).
    status : {"holds", "fails", "proved", "refuted", "undecided"}
        Float mode: ``"holds"``/``"fails"``.  Rigorous mode (see
        :mod:`mpccert.rigorous`): ``"proved"`` when the whole enclosure of the
        margin satisfies the relation, ``"refuted"`` when none of it does,
        ``"undecided"`` otherwise.
    enclosure : (float, float) or None
        Rigorous mode: an interval ``[lo, hi]`` proved to contain the exact
        margin.  ``None`` in float mode.
    reason : str
        Rigorous mode: why the status is what it is (empty when proved
        without remark).
    """

    name: str
    equation: str
    value: float
    bound: float
    relation: Relation
    holds: bool
    margin: float
    key: str = ""
    tolerance: float = 0.0
    status: str = ""
    enclosure: tuple[float, float] | None = None
    reason: str = ""

    def __post_init__(self) -> None:
        # Citations by LaTeX label become the printed numbers (paper note 44).
        object.__setattr__(self, "equation", cite_text(self.equation))
        object.__setattr__(self, "name", cite_text(self.name))
        object.__setattr__(self, "reason", cite_text(self.reason))
        if not self.key:
            object.__setattr__(self, "key", _slug(self.name))
        if not self.status:
            object.__setattr__(self, "status", "holds" if self.holds else "fails")

    @property
    def equation_labels(self) -> tuple[str, ...]:
        """The LaTeX labels of the equations :attr:`equation` cites (e.g. ``("h/gam cons",)``)."""
        return citation_labels(self.equation)

    @property
    def display_name(self) -> str:
        """:attr:`name` in the paper's Unicode notation, as text output prints it."""
        return unicode_math(self.name)

    @staticmethod
    def compare(
        name: str,
        equation: str,
        value: float,
        relation: Relation,
        bound: float,
        *,
        key: str = "",
        tolerance: float = 0.0,
    ) -> "Check":
        """Build a float-mode check from its two sides, relation and allowance.

        The margin is the signed distance ``bound - value`` (``value - bound``
        for ``>``/``>=``); the check holds when ``margin >= -tolerance``
        (strict relations: ``margin > -tolerance``).  A NaN side fails.
        """
        value, bound, tolerance = float(value), float(bound), float(tolerance)
        margin = value - bound if relation in (">", ">=") else bound - value
        strict = relation in ("<", ">")
        # NaN compares False: an undefined quantity is a check that fails.
        holds = margin > -tolerance if strict else margin >= -tolerance
        return Check(name, equation, value, bound, relation, bool(holds), float(margin), key=key, tolerance=tolerance)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict: key, name, equation (printed number), equation_labels (LaTeX labels), value, bound, relation, holds, margin, tolerance, status (and enclosure, reason in rigorous mode)."""
        d: dict[str, Any] = {
            "key": self.key,
            "name": self.name,
            "equation": self.equation,
            "equation_labels": list(self.equation_labels),
            "value": _num(self.value),
            "bound": _num(self.bound),
            "relation": self.relation,
            "holds": self.holds,
            "margin": _num(self.margin),
            "tolerance": _num(self.tolerance),
            "status": self.status,
        }
        if self.enclosure is not None:
            d["enclosure"] = [_num(self.enclosure[0]), _num(self.enclosure[1])]
            d["reason"] = self.reason
        return d


@dataclass(frozen=True)
class Tolerances:
    """Numerical tolerances of the checks, each with its reason.

    Attributes
    ----------
    circle : float
        Unit-circle band for marginal stability
        (:data:`~mpccert.stability.DEFAULT_CIRCLE_TOL`).
    normality : float
        Relative departure from semisimplicity
        (:data:`~mpccert.stability.DEFAULT_NORMALITY_TOL`).
    controllability : float
        Smallest admissible relative PBH margin (1e-10).
    lyapunov : float
        Relative residual allowed in eqs. (Mc) and (Mq) (1e-8: round-off
        for the Lyapunov construction is about 1e-15, an SDP solution is
        accurate to about 1e-9).
    definition : float
        Relative discrepancy allowed when a stored quantity is recomputed
        from its definition (1e-9).
    """

    circle: float = DEFAULT_CIRCLE_TOL
    normality: float = DEFAULT_NORMALITY_TOL
    controllability: float = 1e-10
    lyapunov: float = 1e-8
    definition: float = 1e-9


def _num(x: float) -> float | None:
    """JSON has no NaN or infinity: an undefined number is written as null."""
    x = float(x)
    return x if math.isfinite(x) else None


def _jsonable(obj: Any) -> Any:
    """Replace every non-finite float in a nest of dicts and lists by None."""
    if isinstance(obj, float):
        return _num(obj)
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj


def _sym_eig(M: FloatArray) -> FloatArray:
    return np.linalg.eigvalsh(0.5 * (M + M.T))


def _is_diagonal(M: FloatArray) -> bool:
    return bool(np.all(M == np.diag(np.diag(M))))


def theta_bound(Q: Any, R: Any, K: Any) -> float:
    r"""The lower bound of :math:`\Theta` in eq. (theta).

    .. math::

        \lambda_{\max}(Q + \kappa^2 A_d^\top M_c B_d R B_d^\top M_c A_d)
        = \lambda_{\max}(Q + K^\top R K).

    The proof uses :math:`\mathrm{sat}(Kx)^\top R\,\mathrm{sat}(Kx) \le
    (Kx)^\top R (Kx)`, which holds for a diagonal :math:`R \succ 0`
    (saturation shrinks each component) but not in general.  For a
    non-diagonal :math:`R` the bound used is
    :math:`\lambda_{\max}(Q + \lambda_{\max}(R) K^\top K)`, which covers it.
    """
    Q = np.asarray(Q, dtype=np.float64)
    R = np.asarray(R, dtype=np.float64)
    K = np.asarray(K, dtype=np.float64)
    if _is_diagonal(R):
        return float(_sym_eig(Q + K.T @ R @ K)[-1])
    return float(_sym_eig(Q + float(_sym_eig(R)[-1]) * K.T @ K)[-1])


def lambda_value(kappa: float, L_u: float, A_d: Any, B_d: Any, M_q: Any, M_c: Any) -> float:
    r"""Eq. (lambda eq): :math:`\lambda = 2\kappa L_u\sigma_{\max}(A_d^\top M_q B_d)/\sqrt{\lambda_{\min}(M_c)}`."""
    A_d, B_d, M_q, M_c = (np.asarray(a, dtype=np.float64) for a in (A_d, B_d, M_q, M_c))
    sigma = float(np.linalg.svd(A_d.T @ M_q @ B_d, compute_uv=False)[0])
    lam_min = float(_sym_eig(M_c)[0])
    if not lam_min > 0:
        return math.nan  # M_c is not positive definite: eq. (lambda eq) is undefined
    return 2.0 * kappa * L_u * sigma / math.sqrt(lam_min)


class _ReadOnlyTimings(dict):  # type: ignore[type-arg]
    """A dict that cannot be changed after construction (picklable, JSON-serialisable)."""

    def _immutable(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError("Certificate.timings is read-only.")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = _immutable  # type: ignore[assignment]
    __ior__ = _immutable  # type: ignore[assignment]

    def __reduce__(self) -> tuple[Any, ...]:
        return (_ReadOnlyTimings, (dict(self),))


@dataclass(frozen=True, eq=False)
class Certificate:
    r"""Every quantity of the stability proof for one design, and its checks.

    Build it with :func:`certify`, in one constructor call: the instance is
    frozen, its arrays are read-only, :attr:`checks` is a tuple and
    :attr:`timings` a read-only dict (``dataclasses.replace`` builds a new
    certificate; :meth:`verify` recomputes the checks from the contents).

    Attributes
    ----------
    model : OuterLoopModel
    polytope : Polytope or Ball
        The set U at unit radius (a polytope, or the exact ball of :mod:`mpccert.ball`).
    Q, R : ndarray, (12, 12) and (3, 3)
        Stage weights, block order.
    horizon : int
        Prediction horizon ``N``.
    A_d, B_d : ndarray
        Eq. (DT system dynamics).
    M_c : (12, 12) ndarray
        Eq. (Mc), normalised to :math:`\lambda_{\min}(M_c) = 1`.
    mc : McResult
        How ``M_c`` was obtained (method, residual, condition number, status).
    kappa, kappa_sup, kappa_fraction : float
        Eq. (kappa): :math:`\kappa = \text{kappa\_fraction}\cdot\kappa_{\sup}`,
        :math:`\kappa_{\sup} = 1/\lambda_{\max}(B_d^\top M_c B_d)`.
    K : (3, 12) ndarray
        Eq. (smallgain).
    M_q : (12, 12) ndarray
        Eq. (Mq).
    rho_k : (K+N,) ndarray
        :math:`\rho(j)`, eq. (R(k)).
    bounds : RhoStar
        :math:`\tilde\rho^+_{\min}, \bar\rho^+_{\min}, \rho_{\min}, \rho^*` (Lemma 4).
    hgamma : HGammaCondition
        Eq. (h/gam cons).
    cube_halfwidth : float
        Half-width of the largest axis-aligned cube in the unit polytope.
    u_max : float
        Saturation level :math:`\rho^*\cdot\text{cube\_halfwidth}` (Theorem 3).
    L_u, lu_factor : float
        :math:`L_u = \text{lu\_factor}/u_{\max}`; Theorem 3 needs
        :math:`L_u u_{\max} > 1`, so ``lu_factor > 1``.
    lam : float
        :math:`\lambda`, eq. (lambda eq).
    theta, theta_min, theta_factor : float
        :math:`\Theta = \text{theta\_factor}\cdot\Theta_{\min}`, with
        :math:`\Theta_{\min}` the bound of eq. (theta).
    marginal : MarginalStability
    controllable : Controllability
    checks : tuple of Check
    tolerances : Tolerances
    timings : dict
        Wall time [s] of each stage.
    rigorous : bool
        Built with ``certify(..., rigorous=True)``: every check carries a
        status ``"proved"``/``"refuted"``/``"undecided"`` and an enclosure
        of its margin (:mod:`mpccert.rigorous`); :attr:`rho_k` holds the
        proved lower bounds :math:`\underline\rho(j)` the MPC imposes.
    rho_k_upper : (K+N,) ndarray or None
        Rigorous mode: the proved upper bounds :math:`\bar\rho(j)`.
    proof : RigorousProof or None
        Rigorous mode: the enclosures behind the checks
        (:class:`~mpccert.rigorous.RigorousProof`).
    """

    model: OuterLoopModel
    polytope: Polytope | Ball
    Q: FloatArray
    R: FloatArray
    horizon: int
    M_c: FloatArray
    mc: McResult
    kappa: float
    kappa_sup: float
    kappa_fraction: float
    K: FloatArray
    M_q: FloatArray
    rho_k: FloatArray
    bounds: RhoStar
    hgamma: HGammaCondition
    cube_halfwidth: float
    u_max: float
    L_u: float
    lu_factor: float
    lam: float
    theta: float
    theta_min: float
    theta_factor: float
    marginal: MarginalStability
    controllable: Controllability
    tolerances: Tolerances
    checks: tuple[Check, ...] = field(default=())
    timings: dict[str, float] = field(default_factory=dict)
    rigorous: bool = False
    rho_k_upper: FloatArray | None = None
    proof: Any = None

    def __post_init__(self) -> None:
        checks = tuple(self.checks)
        if not all(isinstance(c, Check) for c in checks):
            raise InvalidParameterError("checks must be a sequence of Check; build certificates with certify().")
        object.__setattr__(self, "checks", checks)
        object.__setattr__(self, "timings", _ReadOnlyTimings(self.timings))
        for name in ("Q", "R", "M_c", "K", "M_q", "rho_k", "rho_k_upper"):
            arr = getattr(self, name)
            if isinstance(arr, np.ndarray) and arr.flags.writeable:
                arr = arr.copy()
                arr.setflags(write=False)
                object.__setattr__(self, name, arr)

    # ------------------------------------------------------------ shortcuts
    @property
    def A_d(self) -> FloatArray:
        """:math:`A_d` of the model."""
        return self.model.A_d

    @property
    def B_d(self) -> FloatArray:
        """:math:`B_d` of the model."""
        return self.model.B_d

    @property
    def rho_star(self) -> float:
        r""":math:`\rho^*`, Lemma 4."""
        return self.bounds.rho_star

    @property
    def holds(self) -> bool:
        """Every check holds (rigorous mode: is proved): the design carries the guarantees of Theorem 3."""
        return all(c.holds for c in self.checks)

    @property
    def failed(self) -> tuple[Check, ...]:
        """The checks that do not hold."""
        return tuple(c for c in self.checks if not c.holds)

    def terminal_cost(self, x: Any) -> FloatArray:
        r""":math:`V(x) = \Theta[x^\top M_q x + \lambda(x^\top M_c x)^{3/2}]` for ``x`` of shape (12,) or (n, 12)."""
        x = np.asarray(x, dtype=np.float64)
        quad = np.einsum("...i,ij,...j->...", x, self.M_q, x)
        cub = np.einsum("...i,ij,...j->...", x, self.M_c, x)
        return self.theta * (quad + self.lam * np.maximum(cub, 0.0) ** 1.5)

    def saturated_gain(self, x: Any) -> FloatArray:
        r"""The certified fallback law :math:`\mathrm{sat}(Kx)` with level :math:`u_{\max}` (Theorem 3)."""
        x = np.asarray(x, dtype=np.float64)
        return np.clip(x @ self.K.T, -self.u_max, self.u_max)

    # ---------------------------------------------------------------- verify
    def verify(self, *, strict: bool = False) -> tuple[Check, ...]:
        """Recompute every check from the stored matrices and values.

        Nothing is taken from :attr:`checks`: eigenvalues, residuals and
        bounds are computed anew from ``A_d, B_d, M_c, M_q, K, kappa, L_u,
        lam, theta, rho_k``.  A certificate edited by hand (e.g. with
        ``dataclasses.replace``) is therefore judged on its contents.

        Parameters
        ----------
        strict : bool, optional
            Raise :class:`~mpccert.errors.CertificateError` naming the
            failing checks, instead of returning them.

        Returns
        -------
        tuple of Check
        """
        if self.rigorous:
            from .rigorous import rigorous_checks

            prec = getattr(self.proof, "precision", None)
            checks = rigorous_checks(self, **({"prec": prec} if prec else {}))[0]
        else:
            checks = _evaluate_checks(self)
        failed = [c for c in checks if not c.holds]
        if strict and failed:
            lines = "; ".join(
                f"{c.name} [{c.equation}]: {c.status}: {c.reason}" if c.enclosure is not None else
                f"{c.name} [{c.equation}]: {c.value:.6g} {c.relation} {c.bound:.6g} fails by {-c.margin:.3g}"
                + (f" (tolerance {c.tolerance:g})" if c.tolerance else "")
                for c in failed
            )
            raise CertificateError(f"{len(failed)} check(s) fail: {lines}")
        return checks

    # ------------------------------------------------------------- renderings
    def check(self, key: str) -> Check:
        """The check with the given :attr:`Check.key` (e.g. ``"kappa_gain"``)."""
        for c in self.checks:
            if c.key == key:
                return c
        raise InvalidParameterError(
            f"no check with key {key!r}; the keys are {[c.key for c in self.checks]}."
        )

    @property
    def not_proved(self) -> tuple[Check, ...]:
        """Rigorous mode: the checks refuted or undecided (same as :attr:`failed`)."""
        return self.failed

    def to_dict(self) -> dict[str, Any]:
        r"""Every quantity and check as JSON-ready Python objects.

        Arrays become nested lists; an undefined number (NaN, e.g. ``L_u``
        when :math:`\rho^* \le 0`) becomes ``None`` (JSON ``null``).  A
        rigorous certificate adds ``"rigorous": true``, per check
        ``"status"``, ``"enclosure"`` and ``"reason"``, ``"rho_k_lower"`` and
        ``"rho_k_upper"``, and ``"proof"`` (the enclosures of
        :class:`~mpccert.rigorous.RigorousProof`).
        """
        b = self.bounds
        hg_check = next((c for c in self.checks if c.key == "hgamma"), None)
        hgamma = {
            "holds": self.hgamma.holds if hg_check is None else hg_check.holds,
            "status": ("holds" if self.hgamma.holds else "fails") if hg_check is None else hg_check.status,
            "worst_k": self.hgamma.worst_k,
            "min_ratio": self.hgamma.min_ratio,
            "bound": self.hgamma.bound,
            "margin": self.hgamma.margin,
            "violations": len(self.hgamma.violations),
        }
        out: dict[str, Any] = {
            "holds": self.holds,
            "rigorous": self.rigorous,
            "polytope": self.polytope.name,
            "mc_method": self.mc.method,
            "h": self.model.h,
            "gamma": self.model.gamma,
            "horizon": self.horizon,
            "alpha": self.model.alpha,
            "beta": self.model.beta,
            "A_d": self.A_d.tolist(),
            "B_d": self.B_d.tolist(),
            "M_c": self.M_c.tolist(),
            "M_c_condition_number": self.mc.condition_number,
            "M_q": self.M_q.tolist(),
            "K": self.K.tolist(),
            "kappa": self.kappa,
            "kappa_sup": self.kappa_sup,
            "kappa_fraction": self.kappa_fraction,
            "rho_tilde_plus_min": b.rho_tilde_plus_min,
            "rho_bar_plus_min": b.rho_bar_plus_min,
            "rho_min": b.rho_min,
            "rho_star": b.rho_star,
            "rho_star_binding": b.binding,
            "cube_halfwidth": self.cube_halfwidth,
            "u_max": self.u_max,
            "L_u": self.L_u,
            "lu_factor": self.lu_factor,
            "lambda": self.lam,
            "theta": self.theta,
            "theta_min": self.theta_min,
            "hgamma": hgamma,
            "checks": [c.to_dict() for c in self.checks],
            "timings": dict(self.timings),
        }
        if self.rigorous:
            hgamma["undecided_k"] = list(self.proof.hgamma_undecided)
            hgamma["refuted_k"] = list(self.proof.hgamma_refuted)
            hgamma["margin_enclosure"] = list(self.proof.hgamma_margin)
            out["rho_k_lower"] = self.rho_k.tolist()
            out["rho_k_upper"] = self.rho_k_upper.tolist() if self.rho_k_upper is not None else None
            out["proof"] = self.proof.to_dict()
        return _jsonable(out)

    def to_json(self, *, indent: int | None = 2) -> str:
        """:meth:`to_dict` as a JSON string."""
        return json.dumps(self.to_dict(), indent=indent)

    def quantity_rows(self) -> list[tuple[str, str, float, str, str]]:
        """(key, symbol, value, unit, citation) of every scalar quantity, in proof order.

        ``symbol`` is in the paper's Unicode notation, ``unit`` is ``""``
        for a dimensionless number, ``"mixed"`` for a number built from
        matrices on the mixed-unit state (paper note 61), and ``citation``
        cites the printed paper (``"eq. (5)"``).
        """
        b = self.bounds
        rows = [
            ("alpha", "α = e^{−h/γ}", "eq. (ad dynamics)", self.model.alpha),
            ("beta", "β = (h/γ) e^{−h/γ}", "eq. (ad dynamics)", self.model.beta),
            ("mc_condition", "cond(M_c)", "eq. (Mc)", self.mc.condition_number),
            ("kappa_sup", "κ_sup = 1/λ_max(B_dᵀ M_c B_d)", "eq. (kappa)", self.kappa_sup),
            ("kappa", "κ", "eq. (kappa)", self.kappa),
            ("closed_loop_radius", "ρ(A_d + B_d K) (spectral radius)", "eq. (Mq)",
             float(np.max(np.abs(np.linalg.eigvals(self.A_d + self.B_d @ self.K))))),
            ("mq_lambda_max", "λ_max(M_q)", "eq. (Mq)", float(_sym_eig(self.M_q)[-1])),
            ("rho_min", "ρ_min", "eq. (R star bound)", b.rho_min),
            ("rho_tilde_plus_min", "ρ̃⁺_min", "eq. (R star bound)", b.rho_tilde_plus_min),
            ("rho_bar_plus_min", "ρ̄⁺_min", "eq. (R star bound)", b.rho_bar_plus_min),
            ("rho_star", "ρ*", "eq. (R*)", b.rho_star),
            ("u_max", "u_max = ρ* × cube half-width", "Theorem 3", self.u_max),
            ("L_u", "L_u", "Theorem 3", self.L_u),
            ("lambda", "λ", "eq. (lambda eq)", self.lam),
            ("theta", "Θ", "eq. (theta)", self.theta),
            ("hgamma_bound", "h/γ bound e^{−h/γ}(1+h/γ)", "eq. (h/gam cons)", self.hgamma.bound),
            ("hgamma_min_ratio", "min_k ρ(k+1)/ρ(k)", "eq. (h/gam cons)", self.hgamma.min_ratio),
        ]
        return [(k, sym, val, unit_of(k), cite_text(eq)) for k, sym, eq, val in rows]

    def quantities(self) -> list[tuple[str, str, float]]:
        """(symbol, paper citation, value) of every scalar quantity, in proof order (see :meth:`quantity_rows`)."""
        return [(sym + (f" [{unit}]" if unit else ""), eq, val) for _, sym, val, unit, eq in self.quantity_rows()]

    def enclosures(self) -> list[tuple[str, str, tuple[float, float]]]:
        """Rigorous mode: (quantity, paper citation, (lo, hi)) of the proved enclosures; empty in float mode."""
        if not self.rigorous:
            return []
        p = self.proof
        return [
            ("ρ* on the imposed radii ρ_lower(j) [m/s²]", cite_text("eq. (R*)"), p.rho_star_imposed),
            ("ρ* of the true ρ(j) [m/s²]", cite_text("eq. (R*)"), p.rho_star_true),
            ("κ λ_max(B_dᵀ M̂_c B_d)", cite_text("eq. (kappa)"), p.kappa_lambda),
            ("λ (exact M̂_c, M̂_q) [mixed]", cite_text("eq. (lambda eq)"), p.lam),
            ("Θ_min [mixed]", cite_text("eq. (theta)"), p.theta_min),
            ("h/γ margin min_k ρ(k+1)/ρ(k) − bound", cite_text("eq. (h/gam cons)"), p.hgamma_margin),
            ("‖M_c − M̂_c‖₂ [mixed]", cite_text("eq. (Mc)"), p.M_c_distance),
            ("λ_min(Vᵀ(M_c − A_dᵀ M_c A_d)V) [mixed]", cite_text("eq. (Mc)"), p.stable_part),
            ("spectral radius of A_d + B_d K", cite_text("eq. (Mq)"), p.closed_loop_radius),
        ]

    def to_text(self, *, margin: Any = None) -> str:
        """A readable plain-text table of the quantities and the checks.

        Symbols are in the paper's Unicode notation, every quantity has its
        unit, citations use the printed paper's numbers, and every failing
        check is followed by a repair hint (:func:`mpccert.repair.repair_hints`).

        Parameters
        ----------
        margin : ThrustMargin, optional
            The design's thrust margin; with it the hint of a failing h/γ
            condition also names the sampling periods that repair it.
        """
        from .repair import repair_hints

        mode = ", rigorous (ball arithmetic)" if self.rigorous else ""
        lines = [
            f"mpccert certificate: polytope {self.polytope.name}, M_c by {self.mc.method}"
            + ("" if self.mc.status == "optimal" else f" (solver status {self.mc.status})") + ", "
            f"h = {self.model.h:g} s, γ = {self.model.gamma:g} s, N = {self.horizon}{mode}",
            "Units: ρ, u_max in m/s² (mass-normalised thrust); mixed: built from matrices on the state "
            "x = [p̃ ṽ a_d η] (m, m/s, m/s², m/s²), no single unit; no unit: dimensionless.",
            "",
            "Quantities",
        ]
        rows = self.quantity_rows()
        w = max(text_width(r[1]) for r in rows)
        for _, sym, val, unit, eq in rows:
            lines.append(f"  {pad(sym, w)}  {val:>14.6g} {unit:<6}  {eq}")
        lines.append(
            f"  {pad('h/γ worst k', w)}  {self.hgamma.worst_k:>14d} {'':<6}  "
            f"t = {self.hgamma.worst_k * self.model.h:g} s"
        )
        if self.rigorous:
            lines += ["", "Proved enclosures"]
            ew = max(text_width(e[0]) for e in self.enclosures())
            for sym, eq, (lo, hi) in self.enclosures():
                lines.append(f"  {pad(sym, ew)}  [{lo:.12g}, {hi:.12g}]   {eq}")
        lines += ["", "Checks (value relation bound [unit]; margin = signed distance to the bound, > 0 holds)"]
        names = [c.display_name for c in self.checks]
        nw = max(text_width(n) for n in names)
        hints = repair_hints(self, margin)
        for c, name in zip(self.checks, names):
            mark = {"holds": "ok  ", "fails": "FAIL", "proved": "proved   ", "refuted": "REFUTED  ",
                    "undecided": "UNDECIDED"}[c.status]
            value = f"{c.value:>12.6g}" if math.isfinite(c.value) else f"{'undefined':>12}"
            if c.enclosure is not None:
                lo, hi = c.enclosure
                margin_s = f"in [{lo:.4g}, {hi:.4g}]"
            else:
                margin_s = f"{c.margin:>11.4g}" if math.isfinite(c.margin) else f"{'n/a':>11}"
            tol_s = f" (tolerance {c.tolerance:g})" if c.tolerance else ""
            unit = unit_of(c.key)
            lines.append(
                f"  {mark} {pad(name, nw)}  {value} {_REL[c.relation]:>1} {c.bound:<12.6g} {unit:<6}"
                f" margin {margin_s}{tol_s}   {c.equation}"
            )
            if c.enclosure is not None and c.status != "proved":
                lines.append(f"      {c.status}: {display(c.reason)}")
            if c.key in hints:
                lines.append(f"      repair: {hints[c.key]}")
        if not math.isfinite(self.lam):
            lines.append("  (L_u and λ are undefined because ρ* ≤ 0: repair the h/γ condition first.)")
        bad = self.failed
        if self.rigorous:
            if not bad:
                lines += ["", "All checks proved."]
            else:
                n_ref = sum(c.status == "refuted" for c in bad)
                lines += ["", f"{len(bad)} check(s) NOT PROVED ({n_ref} refuted, {len(bad) - n_ref} undecided):"]
                lines += [f"  {c.key}: {c.status}: {display(c.reason)}" for c in bad]
        else:
            lines += ["", "All checks hold." if not bad else f"{len(bad)} check(s) FAIL."]
            lines.append(f"(Floating-point checks within the stated tolerances, {rho_source(margin)}: estimated, "
                         "not proved; --rigorous proves them in ball arithmetic.)")
        return "\n".join(lines)

    def to_markdown(self) -> str:
        """The quantities and checks as Markdown tables (Unicode notation, units, printed citations)."""
        mode = ", rigorous" if self.rigorous else ""
        out = [
            f"# Certificate ({self.polytope.name}, M_c by {self.mc.method}{mode})",
            "",
            "| quantity | value | unit | paper |",
            "|---|---:|---|---|",
        ]
        out += [f"| {s} | {v:.6g} | {u} | {e} |" for _, s, v, u, e in self.quantity_rows()]
        if self.rigorous:
            out += ["", "| proved enclosure | lo | hi | paper |", "|---|---:|---:|---|"]
            out += [f"| {s} | {lo:.12g} | {hi:.12g} | {e} |" for s, e, (lo, hi) in self.enclosures()]
        out += ["", "| check | value | relation | bound | unit | margin | tolerance | status | paper |",
                "|---|---:|:---:|---:|---|---:|---:|:---:|---|"]
        for c in self.checks:
            margin = f"[{c.enclosure[0]:.4g}, {c.enclosure[1]:.4g}]" if c.enclosure is not None else f"{c.margin:.4g}"
            status = c.status if c.holds else f"**{c.status}**"
            if c.enclosure is not None and not c.holds:
                status += f" ({display(c.reason)})"
            out.append(
                f"| {c.display_name} | {c.value:.6g} | {_REL[c.relation]} | {c.bound:.6g} | {unit_of(c.key)} | {margin} | "
                f"{c.tolerance:g} | {status} | {c.equation} |"
            )
        return "\n".join(out) + "\n"


#: Relations as text output prints them.
_REL = {"<": "<", "<=": "≤", ">": ">", ">=": "≥"}


def _evaluate_checks(c: Certificate) -> tuple[Check, ...]:
    """Every check of the certificate, recomputed from its stored contents."""
    tol = c.tolerances
    A, B = c.A_d, c.B_d
    ms = marginal_stability(A, circle_tol=tol.circle, normality_tol=tol.normality)
    ctr = controllability(A, B, tol=tol.controllability)
    Mc_eig = _sym_eig(c.M_c)
    lyap_c = float(_sym_eig(A.T @ c.M_c @ A - c.M_c)[-1]) / float(Mc_eig[-1])
    G = B.T @ c.M_c @ B
    K_def = -c.kappa * (B.T @ c.M_c @ A)
    k_dev = float(np.linalg.norm(c.K - K_def)) / max(float(np.linalg.norm(K_def)), np.finfo(float).tiny)
    Acl = A + B @ c.K
    cl_radius = float(np.max(np.abs(np.linalg.eigvals(Acl))))
    Mq_eig = _sym_eig(c.M_q)
    mq_res = float(np.linalg.norm(Acl.T @ c.M_q @ Acl - c.M_q + np.eye(A.shape[0]), 2)) / max(1.0, float(Mq_eig[-1]))
    hg = hgamma_condition(c.rho_k, c.model.h_over_gamma)
    rs = rho_star(c.rho_k, c.model.h_over_gamma)
    rel = lambda a, b: abs(a - b) / max(abs(b), np.finfo(float).tiny)  # noqa: E731
    # the gauge of the cube's corner (u_max, u_max, u_max): max_j ||f_j||_1 u_max, or sqrt(3) u_max in the ball
    corner = math.sqrt(3.0) if is_ball(c.polytope) else float(np.max(np.sum(np.abs(c.polytope.rows), axis=1)))
    cube_gauge = c.u_max * corner
    lam_def = lambda_value(c.kappa, c.L_u, A, B, c.M_q, c.M_c)
    th_min = theta_bound(c.Q, c.R, c.K)
    th_name = (
        "Theta >= lambda_max(Q + K' R K)" if _is_diagonal(c.R)
        else "Theta >= lambda_max(Q + lambda_max(R) K' K) (R not diagonal)"
    )
    cmp = Check.compare
    return (
        cmp("spectral radius of A_d <= 1", "footnote 1 (marginal stability)", ms.spectral_radius, "<=", 1.0,
            key="spectral_radius", tolerance=tol.circle),
        cmp("unit-circle eigenvalues of A_d semisimple (departure from semisimple)", "footnote 1 (marginal stability)",
            ms.departure, "<=", 0.0, key="unit_semisimple", tolerance=tol.normality),
        cmp("(A_d, B_d) controllable (PBH margin)", "Theorem 1, Theorem 3", ctr.pbh_margin, ">", 0.0,
            key="controllable", tolerance=-tol.controllability),
        cmp("M_c positive definite (lambda_min)", "eq. (Mc)", float(Mc_eig[0]), ">", 0.0, key="mc_positive_definite"),
        cmp("A_d' M_c A_d - M_c <= 0 (relative lambda_max)", "eq. (Mc)", lyap_c, "<=", 0.0,
            key="mc_lyapunov", tolerance=tol.lyapunov),
        cmp("kappa lambda_max(B_d' M_c B_d) < 1", "eq. (kappa)", c.kappa * float(_sym_eig(G)[-1]), "<", 1.0,
            key="kappa_gain"),
        cmp("K = -kappa B_d' M_c A_d (relative deviation)", "eq. (smallgain)", k_dev, "<=", 0.0,
            key="k_definition", tolerance=tol.definition),
        cmp("A_d + B_d K is Schur (spectral radius)", "eq. (Mq)", cl_radius, "<", 1.0, key="closed_loop_schur"),
        cmp("M_q positive definite (lambda_min)", "eq. (Mq)", float(Mq_eig[0]), ">", 0.0, key="mq_positive_definite"),
        cmp("(A_d+B_d K)' M_q (A_d+B_d K) - M_q = -I (relative residual)", "eq. (Mq)", mq_res, "<=", 0.0,
            key="mq_residual", tolerance=tol.lyapunov),
        cmp("Q positive definite (lambda_min)", "Theorem 3", float(_sym_eig(c.Q)[0]), ">", 0.0, key="q_positive_definite"),
        cmp("R positive definite (lambda_min)", "Theorem 3", float(_sym_eig(c.R)[0]), ">", 0.0, key="r_positive_definite"),
        cmp("reference feasible: min_k rho(k) > 0", "eqs. (R(t)), (R(k))", float(np.min(c.rho_k)), ">", 0.0,
            key="reference_feasible"),
        cmp("h/gamma condition: min_k rho(k+1)/rho(k) > e^{-h/gamma}(1+h/gamma)", "eq. (h/gam cons), Theorem 2",
            hg.min_ratio, ">", hg.bound, key="hgamma"),
        cmp("rho* > 0", "Lemma 4, eq. (R*)", rs.rho_star, ">", 0.0, key="rho_star_positive"),
        cmp("stored rho* equals eq. (R*) (relative deviation)", "Lemma 4, eq. (R star bound)",
            rel(c.bounds.rho_star, rs.rho_star), "<=", 0.0, key="rho_star_definition", tolerance=tol.definition),
        cmp("saturation cube inside U'' (gauge of its vertex / rho*)", "Theorem 3 proof, Lemma 4",
            cube_gauge / rs.rho_star if rs.rho_star > 0 else math.nan, "<=", 1.0,
            key="saturation_cube", tolerance=tol.definition),
        cmp("L_u u_max > 1", "Theorem 3", c.L_u * c.u_max, ">", 1.0, key="lu_umax"),
        cmp("lambda equals eq. (lambda eq) (relative deviation)", "eq. (lambda eq)", rel(c.lam, lam_def), "<=", 0.0,
            key="lambda_definition", tolerance=tol.definition),
        cmp(th_name, "eq. (theta)", c.theta, ">=", th_min, key="theta"),
    )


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
        from .rigorous import DEFAULT_PRECISION

        prec = DEFAULT_PRECISION
    if rho_bounds is not None:
        # Rigorous mode: the MPC uses the float rounding of the proved matrix M_c_hat, the projection of
        # M_c onto the matrices exactly invariant on the unit directions (idempotent; see mpccert.rigorous).
        from .rigorous import projected_mc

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
        from . import rigorous as rig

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
        from .rigorous import rigorous_checks

        checks, proof = rigorous_checks(view, prec=prec)  # type: ignore[arg-type]
        timings["rho enclosure"] = enclosure_seconds
    timings["checks"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_all + enclosure_seconds
    return Certificate(
        **contents, checks=checks, timings=timings, rigorous=rho_bounds is not None,
        rho_k_upper=rho_up, proof=proof,
    )


def rho_source(margin: Any = None) -> str:
    """How the float certificate's ρ(j) were obtained, in words, for the verdict line.

    ``"ρ(j) from exact per-segment minima"`` when ``margin`` is a
    :class:`~mpccert.margin.ThrustMargin` with exact interval minima (a piecewise
    polynomial reference; still floating point), otherwise ``"ρ(j) sampled"``
    (also when no margin is given: the verdict then claims the weaker of the two).
    """
    return "ρ(j) from exact per-segment minima" if bool(getattr(margin, "exact", False)) else "ρ(j) sampled"
