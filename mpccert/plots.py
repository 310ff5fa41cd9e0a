"""Figures of closed-loop runs (outer loop), drawn with matplotlib's Agg canvas.

Functions take results and a directory and return the paths written; they
never touch matplotlib's global state (no ``pyplot``, no backend switch).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

__all__ = ["figure", "plot_outer_loop", "plot_thrust_margin"]

_COLORS = {"c-mpc": "tab:blue", "d-mpc": "tab:red", "baseline": "tab:green"}


def figure(figsize: tuple[float, float] = (7.0, 4.0)) -> Any:
    """A new ``matplotlib.figure.Figure`` attached to an Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _color(name: str, i: int) -> str:
    return _COLORS.get(name, f"C{i}")


def plot_outer_loop(results: Sequence[Any], out_dir: str | Path, *, dpi: int = 120) -> list[Path]:
    """Write the paper-style figures of outer-loop runs.

    Files: ``position_errors.png`` (p~ per axis), ``acceleration.png``
    (a_d per axis against ±ρ(t)/√3 and ±ρ(t)), ``rho_imposed.png`` (ρ(t)
    and the radius each controller imposes).

    Parameters
    ----------
    results : sequence of SimulationResult
    out_dir : path
        Created if missing.

    Returns
    -------
    list of Path
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []

    fig = figure((7.5, 6.0))
    axes = fig.subplots(3, 1, sharex=True)
    for i, r in enumerate(results):
        for a, ax in enumerate(axes):
            ax.plot(r.t, r.x[:, a], color=_color(r.controller, i), label=r.controller, lw=1.2)
    for a, ax in enumerate(axes):
        ax.set_ylabel(f"p~_{'xyz'[a]} [m]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("Position errors")
    paths.append(out / "position_errors.png")
    fig.savefig(paths[-1], dpi=dpi)

    fig = figure((7.5, 6.5))
    axes = fig.subplots(3, 1, sharex=True)
    r0 = results[0]
    for a, ax in enumerate(axes):
        ax.plot(r0.t_fine, r0.rho_fine, "k-", lw=0.8, label="±rho(t)")
        ax.plot(r0.t_fine, -r0.rho_fine, "k-", lw=0.8)
        ax.plot(r0.t_fine, r0.rho_fine / np.sqrt(3), "k--", lw=0.8, label="±rho(t)/√3")
        ax.plot(r0.t_fine, -r0.rho_fine / np.sqrt(3), "k--", lw=0.8)
        for i, r in enumerate(results):
            ax.plot(r.t_fine, r.a_d_fine[:, a], color=_color(r.controller, i), lw=1.0, label=r.controller)
        ax.set_ylabel(f"a_d,{'xyz'[a]} [m/s²]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=7, ncol=2)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("Desired acceleration a_d against its bounds (inter-sample included)")
    paths.append(out / "acceleration.png")
    fig.savefig(paths[-1], dpi=dpi)

    fig = figure((7.5, 3.5))
    ax = fig.subplots()
    ax.plot(r0.t_fine, r0.rho_fine, "k-", lw=1.0, label="rho(t)")
    for i, r in enumerate(results):
        ax.step(r.t[:-1], r.constraint_radius_fine[:: len(r.t_fine) // (len(r.t) - 1)], where="post",
                color=_color(r.controller, i), lw=1.0, label=f"{r.controller}: radius imposed")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("[m/s²]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.suptitle("Thrust margin rho(t) and the radius each controller imposes")
    paths.append(out / "rho_imposed.png")
    fig.savefig(paths[-1], dpi=dpi)
    return paths


def plot_thrust_margin(margin: Any, cert: Any, path: str | Path, *, dpi: int = 120) -> Path:
    r"""Write ρ(t) with its sampled interval minima ρ(k) and the worst k of the h/γ condition.

    The figure of the report's first screen: ρ(t) (eq. (24)) on a fine
    grid, the sampled ρ(k) = min over [t_k, t_{k+1}] (eq. (28)) as steps
    and dots, ρ* (Lemma 4) as a dashed line, and the pair ρ(k*), ρ(k*+1)
    at the worst k* of the h/γ condition (eq. (38)) marked in red.

    Parameters
    ----------
    margin : ThrustMargin
    cert : Certificate
        Certificate of the same design (its ``rho_k``, ``rho_star``, ``hgamma``).
    path : path
        The PNG file to write (its directory must exist).

    Returns
    -------
    Path
    """
    path = Path(path)
    h = cert.model.h
    rho_k = np.asarray(cert.rho_k)
    n = rho_k.size
    t = np.linspace(0.0, n * h, 20 * n + 1)
    tk = h * np.arange(n)
    k = int(cert.hgamma.worst_k)
    fig = figure((7.5, 4.0))
    ax = fig.subplots()
    ax.plot(t, margin.rho(t), "k-", lw=1.0, label="ρ(t), eq. (24)")
    ax.step(h * np.arange(n + 1), np.r_[rho_k, rho_k[-1]], where="post", color="tab:blue", lw=0.8,
            label="ρ(k) = min over [t_k, t_k+1], eq. (28)")
    ax.plot(tk, rho_k, ".", color="tab:blue", ms=2.5)
    ax.axhline(cert.rho_star, color="tab:red", ls="--", lw=1.0, label=f"ρ* = {cert.rho_star:.4g} m/s² (Lemma 4)")
    ax.plot(tk[k:k + 2], rho_k[k:k + 2], "o", color="tab:red", ms=5,
            label=f"worst k = {k} (t = {k * h:g} s): ρ(k+1)/ρ(k) = {cert.hgamma.min_ratio:.4g}, eq. (38)")
    ax.axvline(margin.steps * h, color="0.5", ls=":", lw=1.0, label="end of run (horizon beyond)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("ρ [m/s²]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=2, frameon=False)
    fig.suptitle("Thrust margin ρ(t), its sampled minima ρ(k) and the worst k of the h/γ condition", fontsize=10)
    fig.savefig(path, dpi=dpi)
    return path
