r"""The :class:`Certificate` result type: every quantity of the stability proof, its checks, and its renderings.

:class:`Certificate` is built by :func:`~mpccert.certificate.certify` in one
constructor call and is frozen; :meth:`Certificate.verify` recomputes its
checks (:mod:`mpccert.float_checks` in float mode, :mod:`mpccert.rigorous`
in rigorous mode); :meth:`~Certificate.to_dict`, :meth:`~Certificate.to_text`
and :meth:`~Certificate.to_markdown` render it.  Re-exported by
:mod:`mpccert.certificate`, where it lived.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from .ball import Ball
from .check import _REL, Check, Tolerances, _jsonable
from .constraints import RhoStar
from .errors import CertificateError, InvalidParameterError
from .float_checks import _evaluate_checks, _sym_eig
from .margin import HGammaCondition
from .model import OuterLoopModel
from .notation import cite_text, display, pad, unit_of
from .notation import width as text_width
from .polytope import Polytope
from .repair import repair_hints
from .rigorous import rigorous_checks
from .stability import Controllability, MarginalStability, McResult

__all__ = ["Certificate"]

FloatArray = npt.NDArray[np.float64]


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


def rho_source(margin: Any = None) -> str:
    """How the float certificate's ρ(j) were obtained, in words, for the verdict line.

    ``"ρ(j) from exact per-segment minima"`` when ``margin`` is a
    :class:`~mpccert.margin.ThrustMargin` with exact interval minima (a piecewise
    polynomial reference; still floating point), otherwise ``"ρ(j) sampled"``
    (also when no margin is given: the verdict then claims the weaker of the two).
    """
    return "ρ(j) from exact per-segment minima" if bool(getattr(margin, "exact", False)) else "ρ(j) sampled"
