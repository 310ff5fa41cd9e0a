r"""Concrete repair hints for the checks of a certificate that fail.

:func:`repair_hints` says, for every failing check of a
:class:`~mpccert.certificate.Certificate`, which way to move which design
parameter and, where it can be computed, the value that repairs it:

* the h/γ condition (eq. (38), Theorem 2) for a fixed h is exact in γ: the
  sampled :math:`\rho(k)` depends on h only, the bound
  :math:`b(r) = e^{-r}(1+r)` falls strictly with :math:`r = h/\gamma`, so the
  condition holds exactly for :math:`\gamma < h / b^{-1}(\min_k \rho(k+1)/\rho(k))`
  (:func:`gamma_repair`, a bisection of b to machine precision);
* in h it is not monotone (:math:`\rho(k)` changes with h), so, when a
  :class:`~mpccert.margin.ThrustMargin` is given, :func:`h_repair` scans
  the sampling periods that divide the run (as :func:`~mpccert.margin.hgamma_grid`
  does) and names the nearest ones above and below h that repair it;
* the scalar factors (``kappa_fraction``, ``lu_factor``, ``theta_factor``)
  are named with the value their check needs.

Hints are hints: each says which check it repairs; a changed design must be
certified again (other checks can move).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["repair_hints", "gamma_repair", "h_repair", "hgamma_bound_inverse"]

EXAMPLE = "examples/repair_hgamma.py"


def hgamma_bound_inverse(ratio: float) -> float:
    r"""The :math:`r > 0` with :math:`e^{-r}(1+r) = \text{ratio}`, for ``0 < ratio < 1``.

    :math:`b(r) = e^{-r}(1+r)` falls strictly from 1 (r = 0) to 0 (r → ∞),
    so the root is unique; it is found by bisection to the last bit.

    Raises
    ------
    ValueError
        Unless ``0 < ratio < 1`` (at ratio ≥ 1 every r > 0 satisfies the
        h/γ condition; at ratio ≤ 0 none does).

    Examples
    --------
    >>> r = hgamma_bound_inverse(math.exp(-0.5) * 1.5)
    >>> abs(r - 0.5) < 1e-12
    True
    """
    if not 0.0 < ratio < 1.0:
        raise ValueError(f"ratio must lie in (0, 1); got {ratio!r}.")
    lo, hi = 0.0, 1.0
    while math.exp(-hi) * (1.0 + hi) >= ratio:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if math.exp(-mid) * (1.0 + mid) >= ratio:
            lo = mid
        else:
            hi = mid
    return hi


def gamma_repair(min_ratio: float, h: float) -> float | None:
    r"""The supremum of the γ [s] for which the h/γ condition holds at sampling period ``h``.

    The condition :math:`\min_k \rho(k+1)/\rho(k) > e^{-h/\gamma}(1+h/\gamma)`
    holds exactly for :math:`\gamma` below the returned value (every γ when
    it is ``math.inf``); ``None`` when no γ can (``min_ratio <= 0``: ρ(k) is
    not positive).
    """
    if not math.isfinite(min_ratio) or min_ratio <= 0.0:
        return None
    if min_ratio >= 1.0:
        return math.inf
    return h / hgamma_bound_inverse(min_ratio)


def h_repair(margin: Any, gamma: float, *, factors: tuple[float, ...] = (0.25, 4.0), count: int = 24
             ) -> tuple[float | None, float | None]:
    """The nearest sampling periods below and above ``margin.h`` at which the h/γ condition holds for ``gamma``.

    Scans ``count`` sampling periods ``duration / n`` (whole numbers of
    intervals, as :func:`~mpccert.margin.hgamma_grid` needs) between
    ``factors[0]·h`` and ``factors[1]·h``, recomputing ρ(k) for each.

    Returns
    -------
    (h_below, h_above) : float or None
        The largest repairing period below h and the smallest above it
        (None where the scan finds none).
    """
    from .margin import ThrustMargin

    h = margin.h
    duration = margin.steps * h
    n_lo = max(1, int(math.ceil(duration / (factors[1] * h))))
    n_hi = int(math.floor(duration / (factors[0] * h)))
    ns = np.unique(np.round(np.geomspace(n_lo, max(n_hi, n_lo), count)).astype(int))
    below: float | None = None
    above: float | None = None
    for n in ns:
        hh = duration / int(n)
        if math.isclose(hh, h) or margin.steps == n:
            continue
        try:
            m = ThrustMargin(margin.reference, margin.T_max, margin.delta, hh, duration=duration,
                             horizon=margin.horizon)
        except Exception:  # noqa: BLE001 - a period at which rho(t) <= 0 somewhere is simply not a repair
            continue
        rk = m.rho_k
        r = hh / gamma
        if np.all(rk[1:] / rk[:-1] > math.exp(-r) * (1.0 + r)):
            if hh < h and (below is None or hh > below):
                below = hh
            if hh > h and (above is None or hh < above):
                above = hh
    return below, above


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def repair_hints(cert: Any, margin: Any = None) -> dict[str, str]:
    """A repair hint for every failing check of ``cert``, by check key.

    Parameters
    ----------
    cert : Certificate
    margin : ThrustMargin, optional
        The certificate's margin; with it the h/γ hint also names the
        sampling periods that repair the condition (:func:`h_repair`, a
        few dozen ρ(k) computations, done only when the condition fails).

    Returns
    -------
    dict
        ``{check key: hint}``; empty when every check holds.
    """
    hints: dict[str, str] = {}
    h, gamma = cert.model.h, cert.model.gamma
    for c in cert.failed:
        key = c.key
        if not math.isfinite(c.value) and not cert.rho_star > 0:
            hints[key] = "undefined because ρ* ≤ 0 (u_max, L_u and λ need ρ* > 0): repair ρ* > 0 first."
        elif key == "hgamma":
            hg = cert.hgamma
            k = hg.worst_k
            g = gamma_repair(hg.min_ratio, h)
            if g is None:
                hints[key] = (f"h/γ condition fails at k = {k} (t = {k * h:g} s) because ρ(k) ≤ 0 there: "
                              "no γ repairs it; repair reference_feasible first.")
                continue
            parts = [f"h/γ condition fails at k = {k} (t = {k * h:g} s): decrease γ below {_fmt(g)} s "
                     f"(exact at h = {h:g} s)"]
            if margin is not None:
                lo, hi = h_repair(margin, gamma)
                if hi is not None:
                    parts.append(f"or increase h to {_fmt(hi)} s")
                if lo is not None:
                    parts.append(f"or decrease h to {_fmt(lo)} s")
                if lo is None and hi is None:
                    parts[-1] += f" (no sampling period between h/4 and 4h repairs it at γ = {gamma:g} s)"
            else:
                parts.append("or change h (ρ(k) changes with h: scan it with mpccert.hgamma_grid)")
            hints[key] = ", ".join(parts) + f"; see {EXAMPLE}."
        elif key == "reference_feasible":
            hints[key] = ("ρ(k) ≤ 0: the reference thrust leaves [δ, T_max]; fly the trajectory slower, "
                          "raise vehicle.T_max or lower outer_loop.delta.")
        elif key == "rho_star_positive":
            hints[key] = "ρ* ≤ 0 follows from the h/γ condition or the reference: repair those first."
        elif key == "kappa_gain":
            hints[key] = f"lower certificate.kappa_fraction below 1 (now {cert.kappa_fraction:g})."
        elif key == "lu_umax":
            hints[key] = f"raise certificate.lu_factor above 1 (now {cert.lu_factor:g})."
        elif key == "theta":
            hints[key] = f"raise certificate.theta_factor to at least 1 (now {cert.theta_factor:g})."
        elif key in ("q_positive_definite", "r_positive_definite"):
            hints[key] = f"make outer_loop.{key[0].upper()} positive definite (every weight > 0)."
        elif key in ("mc_positive_definite", "mc_lyapunov", "mq_positive_definite", "mq_residual"):
            hints[key] = "a numerical failure of the Lyapunov solve: try certificate.mc_method = \"sdp\" (or \"lyapunov\")."
        elif key in ("spectral_radius", "unit_semisimple", "controllable", "closed_loop_schur"):
            hints[key] = "the outer-loop model is not as Theorem 1 needs: check vehicle.drag ≥ 0 and outer_loop.gamma > 0."
        else:
            direction = "increase" if c.relation in (">", ">=") else "decrease"
            hints[key] = f"{direction} the value by at least {_fmt(-c.margin)} ({c.relation} {c.bound:.6g} needed)."
    return hints
