r"""The polytope trade-off of the first Remark after Theorem 3, as a table and plots.

The Remark allows any convex polyhedron inscribed in the :math:`\rho(t)`-ball
as the set :math:`\mathscr U_{i|k}`, with the saturation cube of Theorem 3
taken as the largest (axis-aligned) cube inscribed in it: more facets
approximate the ball :math:`\mathcal A_o` of eq. (TV cons coupled) better,
but cost more constraint rows.  :func:`polytope_tradeoff` tabulates, for each
polytope,

* ``facets`` and ``rows`` — the computational cost (see :class:`TradeoffRow`);
* ``inradius`` and ``volume_fraction`` — how close the set is to the ball;
* ``cube_halfwidth`` and, for a scenario, ``u_max`` — what the stability
  certificate gets (Theorem 3: :math:`u_{\max} = \rho^* c`).

:math:`\rho^*` of Lemma 4 (eqs. R*, R star bound) depends only on
:math:`\rho(k)`, :math:`h` and :math:`\gamma`, not on the polytope, so it is
computed once per scenario.

:func:`plot_polytope` and :func:`plot_tradeoff` draw the polytopes and the
table with matplotlib's Agg canvas (no pyplot, no global backend change).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Sequence

import numpy as np
import numpy.typing as npt

from . import constraints
from ._validation import as_scalar
from .ball import Ball, constraint_set_by_name, is_ball
from .errors import InvalidParameterError
from .polytope import (
    Polytope,
    cube,
    dodecahedron,
    icosahedron,
    maximize_inscribed_cube,
    octahedron,
    sphere_polytope,
)

if TYPE_CHECKING:  # pragma: no cover
    from .scenario import Scenario

__all__ = [
    "TradeoffRow",
    "DEFAULT_FIBONACCI_SIZES",
    "DEFAULT_GEODESIC_FREQUENCIES",
    "default_polytopes",
    "scenario_rho_star",
    "polytope_tradeoff",
    "plot_polytope",
    "plot_tradeoff",
    "write_plots",
    "ClosedLoopRow",
    "DEFAULT_STUDY_SETS",
    "study_initial_errors",
    "closed_loop_tradeoff",
]

FloatArray = npt.NDArray[np.float64]

DEFAULT_FIBONACCI_SIZES = (12, 20, 32, 42, 62, 92, 122, 162, 252, 362)
"""Vertex counts of the Fibonacci sphere polytopes in the default table."""

DEFAULT_GEODESIC_FREQUENCIES = (1, 2, 3, 4)
"""Frequencies of the geodesic sphere polytopes in the default table (12, 42, 92, 162 vertices)."""


def default_polytopes() -> tuple[Polytope, ...]:
    """The cube, octahedron, dodecahedron, icosahedron, then the Fibonacci and geodesic sphere polytopes."""
    platonic = (cube(), octahedron(), dodecahedron(), icosahedron())
    fib = tuple(sphere_polytope(n, method="fibonacci") for n in DEFAULT_FIBONACCI_SIZES)
    geo = tuple(sphere_polytope(10 * f * f + 2, method="geodesic") for f in DEFAULT_GEODESIC_FREQUENCIES)
    return platonic + fib + geo


@dataclass(frozen=True)
class TradeoffRow:
    r"""One polytope of the trade-off table.

    Attributes
    ----------
    name : str
    facets : int
        Number of facets, :math:`2p`.
    rows : int
        :math:`p`, the number of two-sided linear rows
        :math:`\rho^-_j \le f_j^\top u \le \rho^+_j` that the unified input
        set :math:`\mathscr U'_{i|k}` (eq. input set irregular dodecahedron)
        adds per prediction step :math:`i`: Lemmas 2 and 3 fold the state
        constraints on :math:`a_d` and :math:`\eta` into the same :math:`p`
        rows of :math:`u`.  Over a horizon :math:`N` that is :math:`Np`
        two-sided rows, i.e. :math:`2Np` one-sided inequalities (the
        dodecahedron: 6 rows per step).
    inradius : float
        Radius of the largest ball inside the unit polytope,
        :math:`1/\max_j\|f_j\|_2`.
    volume_fraction : float
        :math:`\mathrm{vol}(\mathcal P)/\mathrm{vol}(\text{unit ball})`.
    cube_halfwidth : float
        :math:`c = 1/\max_j\|f_j\|_1`, the largest axis-aligned cube
        :math:`[-c, c]^3` in the unit polytope, in the polytope's orientation.
    u_max : float or None
        :math:`u_{\max} = \rho^* c` [m/s²] (Theorem 3), when a scenario or
        :math:`\rho^*` was given; ``None`` otherwise.  :math:`u_{\max} \le 0`
        means that Lemma 4 gives no time-invariant set :math:`\mathscr U''`
        (the h/γ condition fails), for every polytope.
    cones : int
        Second-order cones per prediction step: 0 for a polytope, 3 for the
        ball (:math:`\|u_i\| \le \rho_i`, :math:`\|a_{d,i+1}\|, \|\eta_{i+1}\| \le \rho_{i+1}`,
        each a cone of dimension 4), whose ``rows`` is 0 and ``facets``
        infinite: the limit row of the table.
    """

    name: str
    facets: int | float
    rows: int
    inradius: float
    volume_fraction: float
    cube_halfwidth: float
    u_max: float | None = None
    cones: int = 0

    def to_dict(self) -> dict[str, Any]:
        """Keys ``name, facets, rows, inradius, volume_fraction, cube_halfwidth``; ``cones`` for the ball; ``u_max`` when known.

        The ball's ``facets`` is ``float('inf')`` (JSON ``Infinity``).
        """
        d: dict[str, Any] = {
            "name": self.name,
            "facets": self.facets,
            "rows": self.rows,
            "inradius": self.inradius,
            "volume_fraction": self.volume_fraction,
            "cube_halfwidth": self.cube_halfwidth,
        }
        if self.cones:
            d["cones"] = self.cones
        if self.u_max is not None:
            d["u_max"] = self.u_max
        return d


def scenario_rho_star(scenario: "Scenario") -> constraints.RhoStar:
    r""":math:`\rho^*` of Lemma 4 for a scenario, over the same :math:`\rho(k)` as :func:`~mpccert.certificate.certify`.

    .. math::

        \rho^* = \min(\tilde\rho^+_{\min}, \bar\rho^+_{\min}, \rho_{\min})
        \quad\text{(eqs. R*, R star bound)},

    with :math:`\rho(k)`, :math:`k = 0, \dots, K+N-1`, from the scenario's
    thrust margin and :math:`h/\gamma` from its model.  It does not depend
    on the polytope.
    """
    model, margin = scenario.model(), scenario.margin()
    N = int(scenario["outer_loop.horizon"])
    rho_k = np.asarray(margin.rho_k[: margin.steps + N], dtype=np.float64)
    return constraints.rho_star(rho_k, model.h_over_gamma)


def polytope_tradeoff(
    polytopes: Iterable[Polytope | str] | None = None,
    *,
    scenario: "Scenario | None" = None,
    rho_star: float | constraints.RhoStar | None = None,
    orient: bool = False,
) -> tuple[TradeoffRow, ...]:
    r"""The trade-off table of the first Remark after Theorem 3.

    Parameters
    ----------
    polytopes : iterable of Polytope, Ball or str, optional
        Polytopes, the ball (:func:`~mpccert.ball.ball`), or names for
        :func:`~mpccert.ball.constraint_set_by_name` (``"ball"`` included);
        default :func:`default_polytopes`.
    scenario : Scenario, optional
        Gives :math:`\rho^*` (:func:`scenario_rho_star`) and hence
        ``u_max``.  Nothing else of the certificate is computed: ``u_max``
        is the only polytope-dependent quantity of Theorem 3 besides the
        constraint rows.
    rho_star : float or RhoStar, optional
        :math:`\rho^*` directly, instead of ``scenario``.
    orient : bool, optional
        Rotate each polytope first by
        :func:`~mpccert.polytope.maximize_inscribed_cube` (default
        ``False``: the polytopes as given).  Changes only
        ``cube_halfwidth`` and ``u_max``; the names get ``"-best-cube"``.

    Returns
    -------
    tuple of TradeoffRow
        In the order of ``polytopes``.

    Raises
    ------
    InvalidParameterError
        If both ``scenario`` and ``rho_star`` are given, or an entry of
        ``polytopes`` is neither a Polytope nor a known name.

    Examples
    --------
    >>> rows = polytope_tradeoff(["cube", "dodecahedron"], rho_star=6.0)
    >>> [(r.name, r.rows, round(r.u_max, 6)) for r in rows]
    [('cube', 3, 3.464102), ('dodecahedron', 6, 3.464102)]
    >>> bool(np.isclose(rows[1].u_max, 6.0 / np.sqrt(3.0)))
    True
    """
    if scenario is not None and rho_star is not None:
        raise InvalidParameterError("give scenario or rho_star, not both (the scenario determines rho*).")
    rs: float | None = None
    if scenario is not None:
        rs = scenario_rho_star(scenario).rho_star
    elif isinstance(rho_star, constraints.RhoStar):
        rs = rho_star.rho_star
    elif rho_star is not None:
        rs = as_scalar("rho_star", rho_star)
    items: Sequence[Polytope | str] = default_polytopes() if polytopes is None else tuple(polytopes)
    out = []
    for item in items:
        if isinstance(item, str):
            P = constraint_set_by_name(item)
        elif isinstance(item, (Polytope, Ball)):
            P = item
        else:
            raise InvalidParameterError(
                f"polytopes must hold Polytope objects, the Ball or names; got {type(item).__name__} {item!r}."
            )
        if orient and not is_ball(P):  # the ball's cube is the same in every orientation
            P = maximize_inscribed_cube(P).polytope
        out.append(
            TradeoffRow(
                name=P.name,
                facets=P.facets,
                rows=P.rows_per_set,
                inradius=P.inradius,
                volume_fraction=P.volume_fraction,
                cube_halfwidth=P.cube_halfwidth,
                u_max=None if rs is None else rs * P.cube_halfwidth,
                cones=3 * P.cones_per_set if is_ball(P) else 0,
            )
        )
    return tuple(out)


# ---------------------------------------------------------------- plotting
def _facet_polygons(P: Polytope, *, tol: float = 1e-9) -> list[FloatArray]:
    """The facets of ``P`` as vertex loops (each (k, 3), ordered around the facet)."""
    V = P.vertices
    proj = V @ P.rows.T
    polys = []
    for j, f in enumerate(P.rows):
        for sign in (1.0, -1.0):
            on = V[np.abs(sign * proj[:, j] - 1.0) <= tol]
            if len(on) < 3:
                continue  # a redundant row
            centre = on.mean(axis=0)
            n = sign * f / np.linalg.norm(f)
            e1 = on[0] - centre
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(n, e1)
            ang = np.arctan2((on - centre) @ e2, (on - centre) @ e1)
            polys.append(on[np.argsort(ang)])
    return polys


def _figure(figsize: tuple[float, float]) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def plot_polytope(
    polytope: Polytope | Ball,
    path: str | Path,
    *,
    title: str | None = None,
    dpi: int = 120,
) -> Path:
    r"""Write a 3-D PNG of the polytope in its (wireframe) circumscribed sphere, with its inscribed cube.

    The cube is the largest axis-aligned cube :math:`[-c, c]^3`,
    :math:`c` = :attr:`~mpccert.polytope.Polytope.cube_halfwidth`, i.e.
    the saturation region of Theorem 3 for :math:`\rho^* = 1`.

    Parameters
    ----------
    polytope : Polytope or Ball
        The ball is drawn as the shaded sphere.  Drawn at its own scale (the generators have circumradius 1, so the
        sphere is the unit sphere).
    path : str or Path
        The PNG file written (its directory must exist).
    title : str, optional
        Default: the name, facet count and cube half-width.
    dpi : int, optional

    Returns
    -------
    Path
        ``path``.
    """
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = _figure((5.0, 5.0))
    ax = fig.add_subplot(projection="3d")
    t, p = np.meshgrid(np.linspace(0.0, np.pi, 13), np.linspace(0.0, 2.0 * np.pi, 25))
    R = polytope.circumradius
    ax.plot_wireframe(R * np.sin(t) * np.cos(p), R * np.sin(t) * np.sin(p), R * np.cos(t), color="0.75", linewidth=0.4)
    if is_ball(polytope):  # the set is the sphere itself: shade it
        ax.plot_surface(R * np.sin(t) * np.cos(p), R * np.sin(t) * np.sin(p), R * np.cos(t), color="tab:blue", alpha=0.15)
    else:
        faces = Poly3DCollection(_facet_polygons(polytope), facecolor="tab:blue", edgecolor="navy", linewidth=0.6,
                                 alpha=0.25)
        ax.add_collection3d(faces)
    c = polytope.cube_halfwidth
    corners = c * np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    for a in range(8):
        for b in range(a + 1, 8):
            if np.count_nonzero(corners[a] != corners[b]) == 1:
                ax.plot(*zip(corners[a], corners[b]), color="tab:red", linewidth=1.2)
    ax.set_xlim(-R, R)
    ax.set_ylim(-R, R)
    ax.set_zlim(-R, R)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("$u_1$")
    ax.set_ylabel("$u_2$")
    ax.set_zlabel("$u_3$")
    facets = "no facets (3 cones per step)" if is_ball(polytope) else f"{polytope.facets} facets"
    ax.set_title(title or f"{polytope.name}: {facets}, cube half-width {c:.4f}", fontsize=9)
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    return path


def _family(name: str) -> str:
    if name == "ball":
        return "ball"  # drawn as the limit lines 1 and 1/sqrt(3), not as a point (infinitely many facets)
    if name.startswith("sphere-fibonacci"):
        return "Fibonacci"
    if name.startswith("geodesic"):
        return "geodesic"
    return "Platonic"


def plot_tradeoff(table: Sequence[TradeoffRow], path: str | Path, *, dpi: int = 120) -> Path:
    r"""Write ``volume_fraction`` and ``cube_halfwidth`` against the facet count (log axis) as a PNG.

    The dashed line is :math:`1/\sqrt3`, the largest axis-aligned cube in
    the unit ball, which no polytope can exceed.

    Parameters
    ----------
    table : sequence of TradeoffRow
        E.g. :func:`polytope_tradeoff`.
    path : str or Path
    dpi : int, optional

    Returns
    -------
    Path
    """
    if len(table) == 0:
        raise InvalidParameterError("table is empty; pass the rows of polytope_tradeoff().")
    fig = _figure((7.0, 4.5))
    ax = fig.add_subplot()
    markers = {"Platonic": "o", "Fibonacci": "s", "geodesic": "^"}
    for family, marker in markers.items():
        rows = sorted((r for r in table if _family(r.name) == family), key=lambda r: r.facets)
        if not rows:
            continue
        x = [r.facets for r in rows]
        ls = "none" if family == "Platonic" else "-"
        ax.plot(x, [r.volume_fraction for r in rows], marker=marker, linestyle=ls, color="tab:blue",
                label=f"volume fraction ({family})")
        ax.plot(x, [r.cube_halfwidth for r in rows], marker=marker, linestyle=ls, color="tab:red",
                label=f"cube half-width ({family})")
        if family == "Platonic":
            for r in rows:
                ax.annotate(r.name, (r.facets, r.volume_fraction), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.axhline(1.0 / math.sqrt(3.0), color="tab:red", linestyle="--", linewidth=0.8, label=r"$1/\sqrt{3}$")
    ax.axhline(1.0, color="tab:blue", linestyle=":", linewidth=0.8, label="the ball (volume fraction 1)")
    ax.set_xscale("log")
    ax.set_xlabel("facets (2 x rows per prediction step)")
    ax.set_ylabel("fraction of the unit ball / half-width")
    ax.set_ylim(0.0, 1.05)
    ax.grid(True, which="both", linewidth=0.3)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("Polytopes inscribed in the unit ball: approximation vs. inscribed cube", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    return path


def write_plots(
    directory: str | Path,
    table: Sequence[TradeoffRow],
    polytopes: Sequence[Polytope | Ball],
    *,
    dpi: int = 120,
) -> tuple[Path, ...]:
    """Write ``<name>.png`` for each polytope and ``tradeoff.png`` into ``directory`` (created if needed).

    The ball is drawn as the shaded sphere with its cube.

    Returns
    -------
    tuple of Path
        The files written, the trade-off chart last.
    """
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    files = [plot_polytope(P, d / f"{P.name}.png", dpi=dpi) for P in polytopes]
    files.append(plot_tradeoff(table, d / "tradeoff.png", dpi=dpi))
    return tuple(files)


# ---------------------------------------------------------------- closed loop
DEFAULT_STUDY_SETS = ("cube", "dodecahedron", "icosahedron", "geodesic-4", "ball")
"""The sets of the closed-loop study: the D-MPC cube, the paper's dodecahedron, the icosahedron, the finest
sphere polytope Clarabel solves reliably (geodesic-4, 160 rows per step; ``sphere-fibonacci-362`` ends
``InsufficientProgress`` at constrained steps, paper note 80) and the exact ball."""


def study_initial_errors(reference: Any, *, factor: float = 3.0) -> dict[str, FloatArray]:
    r"""The two initial errors of the closed-loop study.

    ``"rest"``: at rest at the world origin
    (:func:`~mpccert.simulate.initial_error_at_rest`); ``"rest x<factor>"``:
    the same position and velocity errors ``factor`` times larger
    (a :math:`\tilde p, \tilde v` of 3× the size keeps the constraints
    active about 2.5× longer on the paper scenario), with
    :math:`a_d = \eta = 0`.
    """
    from .simulate import initial_error_at_rest

    factor = as_scalar("factor", factor, positive=True)
    x0 = initial_error_at_rest(reference)
    far = x0.copy()
    far[:6] *= factor
    return {"rest": x0, f"rest x{factor:g}": far}


@dataclass(frozen=True)
class ClosedLoopRow:
    r"""One set and one initial error of :func:`closed_loop_tradeoff`.

    Attributes
    ----------
    name : str
        The set (a polytope name or ``"ball"``).
    initial : str
        The initial error's label (:func:`study_initial_errors`).
    loop : str
        ``"outer"`` (the outer loop alone) or ``"cascade"``.
    rows, cones : int
        Two-sided linear rows and second-order cones per prediction step.
    volume_fraction, u_max : float
        As in :class:`TradeoffRow` (:math:`u_{\max}` from the certificate).
    rmse : (3,) tuple of float
        Position RMSE per axis [m].
    rmse_combined : float
        :math:`\sqrt{\sum_i \mathrm{rmse}_i^2}` [m].
    median_ms, mean_ms, max_ms : float
        MPC solve time per step [ms] (wall clock; the screen solves most
        unconstrained steps).
    constrained_median_ms : float
        Median over the steps the interior-point solver took (the screen
        found a constraint active) [ms]; NaN if there were none.
    constrained_steps : int
        Steps that went to the interior-point solver.
    fallbacks : int
        Steps that ended in :math:`\mathrm{sat}(Kx)` (no optimal solve).
    checks_hold : bool
        Whether every closed-loop check of the run holds.
    """

    name: str
    initial: str
    loop: str
    rows: int
    cones: int
    volume_fraction: float
    u_max: float
    rmse: tuple[float, float, float]
    rmse_combined: float
    median_ms: float
    mean_ms: float
    max_ms: float
    constrained_median_ms: float
    constrained_steps: int
    fallbacks: int
    checks_hold: bool

    def to_dict(self) -> dict[str, Any]:
        """All fields, ``rmse`` as a list."""
        d = dict(self.__dict__)
        d["rmse"] = list(self.rmse)
        return d


def _path_name(step_path: Any) -> str:
    return str(getattr(step_path, "value", step_path))


def closed_loop_tradeoff(
    scenario: "Scenario",
    sets: Iterable[str] = DEFAULT_STUDY_SETS,
    *,
    initial_errors: dict[str, Any] | None = None,
    cascade: bool = False,
    backend: str = "fast",
    steps: int | None = None,
) -> tuple[ClosedLoopRow, ...]:
    r"""Tracking and solve time of the MPC with each set :math:`\mathscr U`, from each initial error.

    Every run uses the scenario's model, thrust margin, weights, horizon and
    certificate settings; only :math:`\mathscr U` changes (the certificate
    numbers are the same for the cube, the dodecahedron and the ball, whose
    :math:`u_{\max} = \rho^*/\sqrt3`).

    Parameters
    ----------
    scenario : Scenario
    sets : iterable of str, optional
        Names for :func:`~mpccert.ball.constraint_set_by_name`; default
        :data:`DEFAULT_STUDY_SETS`.
    initial_errors : dict of str to (12,) array_like, optional
        Outer-loop initial errors by label; default
        :func:`study_initial_errors`.  With ``cascade=True`` only their
        position and velocity parts are used (the vehicle starts at
        :math:`p = \bar p(0) - \tilde p`, :math:`v = \bar v(0) - \tilde v`, level).
    cascade : bool, optional
        Run the full cascade (:mod:`mpccert.cascade`) instead of the outer
        loop alone.
    backend : {"fast", "cvxpy", "active-set"}, optional
        MPC back end (the active-set one declines the ball).
    steps : int, optional
        Run only the first ``steps`` samples (default: the whole scenario);
        for smoke tests.

    Returns
    -------
    tuple of ClosedLoopRow
        Sets in order, each with every initial error.
    """
    from .mpc import TrackingMPC
    from .simulate import simulate_outer_loop

    reference, margin = scenario.reference(), scenario.margin()
    errors = study_initial_errors(reference) if initial_errors is None else dict(initial_errors)
    out = []
    for name in sets:
        U = constraint_set_by_name(name)
        cert = scenario.certify_on(U)  # the scenario's model, margin, weights, horizon and settings
        for label, x0 in errors.items():
            x0 = np.asarray(x0, dtype=np.float64)
            mpc = TrackingMPC(cert, backend=backend)  # type: ignore[arg-type]
            paths: list[str] = []
            step = mpc.step

            def recorded(x: Any, k: int, _step: Any = step, _paths: list[str] = paths) -> Any:
                result = _step(x, k)
                _paths.append(_path_name(result.path))
                return result

            mpc.step = recorded  # type: ignore[method-assign]  # records which path solved each step
            if cascade:
                run = _cascade_run(scenario, mpc, x0, name, steps)
                loop = "cascade"
            else:
                run = simulate_outer_loop(mpc, reference, margin, x0, controller=name, steps=steps)
                loop = "outer"
            outer = getattr(run, "outer", run)  # a CascadeResult keeps the outer-loop samples in .outer
            solve_ms = np.asarray(outer.solve_s, dtype=np.float64) * 1e3
            # the steps the screen did not solve (a constraint active, or the screen off): the solver's own work
            ipm = np.asarray([p != "screen" for p in paths[-solve_ms.size:]], dtype=bool)
            if ipm.size != solve_ms.size:  # pragma: no cover - one path per step
                raise AssertionError(f"recorded {ipm.size} paths for {solve_ms.size} steps")
            rmse = tuple(float(v) for v in run.rmse)
            out.append(ClosedLoopRow(
                name=U.name, initial=label, loop=loop,
                rows=U.rows_per_set, cones=3 * U.cones_per_set if is_ball(U) else 0,
                volume_fraction=float(U.volume_fraction), u_max=float(cert.u_max),
                rmse=rmse, rmse_combined=float(run.rmse_combined),
                median_ms=float(np.median(solve_ms)), mean_ms=float(np.mean(solve_ms)), max_ms=float(np.max(solve_ms)),
                constrained_median_ms=float(np.median(solve_ms[ipm])) if np.any(ipm) else math.nan,
                constrained_steps=int(np.sum(ipm)), fallbacks=int(np.sum(outer.fallback)),
                checks_hold=all(c.holds for c in run.checks()),
            ))
    return tuple(out)


def _cascade_run(scenario: Any, mpc: Any, x0: FloatArray, name: str, steps: int | None) -> Any:
    """The cascade of ``scenario`` under ``mpc`` from the outer-loop error ``x0`` (see :func:`closed_loop_tradeoff`).

    The vehicle starts at :math:`p = \\bar p(0) - \\tilde p`, :math:`v = \\bar v(0) - \\tilde v`, with the
    attitude, body rate and inner-loop gains of the scenario (``[simulation]``, ``[inner_loop]``).
    """
    from dataclasses import replace

    from .cascade import InitialCondition, run_cascade

    reference = scenario.reference()
    start = InitialCondition.from_scenario(scenario)
    body = replace(start.body, p=np.asarray(reference.position(0.0)[0]) - x0[:3],
                   v=np.asarray(reference.velocity(0.0)[0]) - x0[3:6])
    return run_cascade(mpc, reference, scenario.margin(), scenario.vehicle(), InitialCondition(body),
                       gains=scenario.attitude_gains(), steps=steps, substeps=scenario.rk4_substeps(), controller=name)
