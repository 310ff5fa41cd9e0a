"""Figures of closed-loop runs, drawn with matplotlib's Agg canvas: the package's one figure helper.

:func:`figure` is the one way the package makes a figure and
:data:`CONTROLLER_COLORS` (:func:`controller_color`) the one colour table.
Functions take results and a directory and return the paths written; they
never touch matplotlib's global state (no ``pyplot``, no backend switch).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .errors import InvalidParameterError

__all__ = ["CONTROLLER_COLORS", "controller_color", "figure", "plot_cascade", "plot_outer_loop", "plot_thrust_margin"]

#: The colour of each controller in every figure of the package.
CONTROLLER_COLORS: dict[str, str] = {"c-mpc": "tab:blue", "d-mpc": "tab:red", "baseline": "tab:green"}

#: What :func:`plot_cascade` reads from each result (a CascadeResult has them).
_CASCADE_FIELDS = ("controller", "outer", "t", "p", "p_ref", "attitude_error", "vehicle")


def figure(figsize: tuple[float, float] = (7.0, 4.0)) -> Any:
    """A new ``matplotlib.figure.Figure`` attached to an Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def controller_color(name: str, i: int = 0) -> str:
    """The colour of controller ``name`` (:data:`CONTROLLER_COLORS`), else matplotlib's cycle colour ``C{i}``."""
    return CONTROLLER_COLORS.get(name, f"C{i}")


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
            ax.plot(r.t, r.x[:, a], color=controller_color(r.controller, i), label=r.controller, lw=1.2)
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
            ax.plot(r.t_fine, r.a_d_fine[:, a], color=controller_color(r.controller, i), lw=1.0, label=r.controller)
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
                color=controller_color(r.controller, i), lw=1.0, label=f"{r.controller}: radius imposed")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("[m/s²]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.suptitle("Thrust margin rho(t) and the radius each controller imposes")
    paths.append(out / "rho_imposed.png")
    fig.savefig(paths[-1], dpi=dpi)
    return paths


def plot_cascade(results: Sequence[Any], out_dir: str | Path, *, dpi: int = 120) -> list[Path]:
    r"""Write the case-study figures of cascade runs as PNGs.

    Files: ``cascade_path.png`` (3-D reference and actual paths, start marked,
    altitude :math:`-z` up), ``cascade_position_errors.png``
    (:math:`\tilde p` per axis), ``cascade_acceleration.png`` (:math:`a_d`
    per axis and controller against :math:`\pm\rho(t)/\sqrt3`,
    :math:`\pm\rho(t)` and the controller's own radius
    :math:`\pm\rho_{0|k}/\sqrt3`, constant for the Baseline), ``cascade_attitude.png`` (attitude-error angle,
    log scale) and ``cascade_thrust.png`` (:math:`T(t)` with the checked band
    :math:`\delta` and :math:`T_{\max}`).

    Parameters
    ----------
    results : sequence of CascadeResult
        From :func:`~mpccert.cascade.simulate_cascade`.
    out_dir : path
        Created if missing.
    dpi : int, optional

    Returns
    -------
    list of Path
    """
    results = list(results)
    if not results or not all(all(hasattr(r, a) for a in _CASCADE_FIELDS) for r in results):
        raise InvalidParameterError("results must be a non-empty sequence of CascadeResult.")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []

    def color(r: Any, i: int) -> str:
        return controller_color(r.controller, i)

    fig = figure((6.5, 5.5))
    ax = fig.add_subplot(projection="3d")
    ref = results[0]
    for i, r in enumerate(results):
        ax.plot(r.p[:, 0], r.p[:, 1], -r.p[:, 2], color=color(r, i), lw=1.0, label=r.controller)
    ax.plot(ref.p_ref[:, 0], ref.p_ref[:, 1], -ref.p_ref[:, 2], color="k", lw=1.2, ls="--", label="reference")
    p0 = results[0].p[0]
    ax.scatter([p0[0]], [p0[1]], [-p0[2]], color="k", s=30, marker="o", label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("-z (up) [m]")
    ax.legend(loc="upper left", fontsize=8)
    paths.append(out / "cascade_path.png")
    fig.savefig(paths[-1], dpi=dpi)

    fig = figure((7.5, 6.0))
    axes = fig.subplots(3, 1, sharex=True)
    for i, r in enumerate(results):
        err = r.p_ref - r.p
        for a, axa in enumerate(axes):
            axa.plot(r.t, err[:, a], color=color(r, i), lw=1.0, label=r.controller)
    for a, axa in enumerate(axes):
        axa.set_ylabel(f"p~_{'xyz'[a]} [m]")
        axa.grid(True, lw=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t [s]")
    paths.append(out / "cascade_position_errors.png")
    fig.savefig(paths[-1], dpi=dpi)

    fig = figure((3.2 * len(results) + 1.0, 6.5))
    axes = fig.subplots(3, len(results), sharex=True, squeeze=False)
    for c, r in enumerate(results):
        o = r.outer
        rho = o.rho_fine
        for a in range(3):
            axa = axes[a, c]
            axa.plot(o.t_fine, o.a_d_fine[:, a], color=color(r, c), lw=0.9, label=f"a_d,{'xyz'[a]}")
            axa.plot(o.t_fine, rho / np.sqrt(3.0), color="0.4", lw=0.7, ls="--", label="±rho/√3")
            axa.plot(o.t_fine, -rho / np.sqrt(3.0), color="0.4", lw=0.7, ls="--")
            axa.plot(o.t_fine, rho, color="k", lw=0.7, label="±rho")
            axa.plot(o.t_fine, -rho, color="k", lw=0.7)
            imposed = o.constraint_radius_fine / np.sqrt(3.0)
            axa.plot(o.t_fine, imposed, color=color(r, c), lw=0.6, ls=":", label="±rho_0|k/√3 (imposed)")
            axa.plot(o.t_fine, -imposed, color=color(r, c), lw=0.6, ls=":")
            axa.grid(True, lw=0.3)
            if c == 0:
                axa.set_ylabel(f"a_d,{'xyz'[a]} [m/s²]")
        axes[0, c].set_title(r.controller)
        axes[-1, c].set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7)
    paths.append(out / "cascade_acceleration.png")
    fig.savefig(paths[-1], dpi=dpi)

    def one_axis(name: str, ylabel: str, draw: Any) -> None:
        fig = figure((7.0, 3.5))
        axa = fig.add_subplot()
        draw(axa)
        axa.set_xlabel("t [s]")
        axa.set_ylabel(ylabel)
        axa.grid(True, lw=0.3)
        axa.legend(fontsize=8)
        paths.append(out / name)
        fig.savefig(paths[-1], dpi=dpi)

    def attitude(axa: Any) -> None:
        for i, r in enumerate(results):
            axa.semilogy(r.t, np.maximum(r.attitude_error, 1e-16), color=color(r, i), lw=1.0, label=r.controller)

    def thrust(axa: Any) -> None:
        for i, r in enumerate(results):
            axa.plot(r.outer.t_fine, r.outer.thrust_fine, color=color(r, i), lw=0.9, label=r.controller)
        axa.axhline(results[0].vehicle.T_max, color="k", lw=0.8, ls="--", label="T_max")
        axa.axhline(results[0].outer.delta, color="k", lw=0.8, label="δ (paper note 45)")

    one_axis("cascade_attitude.png", "angle of R_e [rad]", attitude)
    one_axis("cascade_thrust.png", "T [m/s²]", thrust)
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
