"""Figures of closed-loop runs (outer loop), drawn with matplotlib's Agg canvas.

Functions take results and a directory and return the paths written; they
never touch matplotlib's global state (no ``pyplot``, no backend switch).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

__all__ = ["figure", "plot_outer_loop"]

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
