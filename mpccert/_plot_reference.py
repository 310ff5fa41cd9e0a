"""The reference in 3-D with its waypoints or knots, and where the thrust margin rho is smallest.

Self-contained (its own imports, matplotlib's Agg canvas through :func:`mpccert.plots.figure`, no
``pyplot``): used by the report's reference section (:func:`mpccert.report.build_blocks`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["plot_reference_3d", "rho_minimum"]


def rho_minimum(margin: Any) -> tuple[int, float, float]:
    """``(j, t, rho)``: the interval ``j`` with the smallest :math:`\\rho(j)`, the time it is attained, its value."""
    j = int(np.argmin(margin.rho_k))
    return j, float(margin.argmin_times[j]), float(margin.rho_k[j])


def plot_reference_3d(reference: Any, margin: Any, path: str | Path, *, dpi: int = 120) -> Path:
    """Draw the reference path over the run, coloured by :math:`\\rho(t)`, and save it as a PNG.

    Waypoints (a ``"waypoints"`` course) are drawn as triangles, the knots of any piecewise
    polynomial as dots, and the point where :math:`\\rho` is smallest as a star.  The vertical axis is
    the altitude :math:`-z` (NED).

    Parameters
    ----------
    reference
        Any reference with ``position(t)`` (and, if piecewise, ``knots``/``waypoints``).
    margin : ThrustMargin
        Supplies the run length, :math:`\\rho(t)` and its minimum.
    path : str or Path
        The PNG to write.
    dpi : int, default 120

    Returns
    -------
    Path
    """
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    from .plots import figure

    t_end = (margin.steps + margin.horizon) * margin.h
    end = float(getattr(reference, "end_time", t_end))
    t = np.linspace(0.0, min(t_end, end) if np.isfinite(end) else t_end, 400)
    p = reference.position(t)
    rho = margin.rho(t)
    xyz = np.column_stack([p[:, 0], p[:, 1], -p[:, 2]])
    fig = figure((7.0, 5.5))
    ax = fig.add_subplot(projection="3d")
    segs = np.stack([xyz[:-1], xyz[1:]], axis=1)
    lc = Line3DCollection(segs, cmap="viridis", linewidths=2.0)
    lc.set_array(0.5 * (rho[:-1] + rho[1:]))
    ax.add_collection3d(lc)
    cb = fig.colorbar(lc, ax=ax, shrink=0.7, pad=0.1)
    cb.set_label("rho(t) [m/s^2]")
    knots = getattr(reference, "knots", None)
    if knots is not None:
        k = np.asarray(knots)
        k = k[k <= t[-1]]
        if 0 < k.size <= 400:
            pk = reference.position(k)
            ax.scatter(pk[:, 0], pk[:, 1], -pk[:, 2], color="k", s=10, label="knots")
    wp = getattr(reference, "waypoints", None)
    if wp is not None:
        w = np.asarray(wp)
        ax.scatter(w[:, 0], w[:, 1], -w[:, 2], marker="^", color="tab:orange", s=60, label="waypoints")
    j, tm, rm = rho_minimum(margin)
    pm = reference.position([min(tm, t[-1]) if tm > t[-1] else tm])[0]
    ax.scatter([pm[0]], [pm[1]], [-pm[2]], marker="*", color="tab:red", s=220,
               label=f"smallest rho = {rm:.3g} at t = {tm:.3g} s")
    lo, hi = xyz.min(axis=0), xyz.max(axis=0)
    pad = 0.05 * max(1e-9, float(np.max(hi - lo)))
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_zlim(lo[2] - pad, hi[2] + pad)
    ax.set_xlabel("x (north) [m]")
    ax.set_ylabel("y (east) [m]")
    ax.set_zlabel("altitude -z [m]")
    ax.legend(loc="upper left", fontsize=8)
    out = Path(path)
    fig.savefig(out, dpi=dpi)
    return out
