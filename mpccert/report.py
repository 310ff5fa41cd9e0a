"""Self-contained certificate reports (Markdown and HTML, figures as PNG beside them).

:func:`write_report` assembles, for a scenario: the scenario itself, every
certificate quantity with the paper equation it comes from, the check table
with margins, the h/γ condition over the run, ρ(t) with its interval minima,
the polytope with its inscribed cube, and the closed-loop figures of the
three controllers; optionally the cascade and the property audit.

The report is built as a list of blocks (heading, paragraph, table, figure)
rendered twice, to Markdown and to HTML, so the two always say the same
thing.  The HTML has its style inline and refers only to the PNG files next
to it: it opens from disk in a browser with no server and no network.
"""

from __future__ import annotations

import datetime as _dt
import html
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .certificate import rho_source
from .citations import cite
from .notation import describe_initial_error, display, unit_of
from .plots import figure, plot_thrust_margin

__all__ = ["Report", "write_report", "build_blocks"]

Progress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class _Heading:
    text: str
    level: int = 2


@dataclass(frozen=True)
class _Para:
    text: str
    css: str = ""


@dataclass(frozen=True)
class _Table:
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    failing: tuple[bool, ...] = ()


@dataclass(frozen=True)
class _Figure:
    file: str
    caption: str


Block = _Heading | _Para | _Table | _Figure


@dataclass(frozen=True)
class Report:
    """What :func:`write_report` wrote.

    Attributes
    ----------
    markdown, html : Path
        The two renderings.
    figures : tuple of Path
        The PNG files they refer to.
    holds : bool
        Whether the certificate (and every closed-loop check run) holds.
    """

    markdown: Path
    html: Path
    figures: tuple[Path, ...]
    holds: bool


def _fmt(x: float) -> str:
    return "undefined" if not math.isfinite(x) else f"{x:.6g}"


def _set_sentence(cert: Any) -> str:
    """The sentence of the polytope section: facets and rows (or the ball's cones), the cube and u_max."""
    from .ball import is_ball

    U = cert.polytope
    shape = ("the exact ball ‖a_d‖ ≤ ρ: no facets, three second-order cones per prediction step"
             if is_ball(U) else f"{U.facets} facets, {U.rows_per_set} two-sided rows per set")
    return (f"{U.name}: {shape}; largest inscribed axis-aligned cube of half-width {cert.cube_halfwidth:.4f} at "
            f"unit circumradius (dimensionless), so u_max = ρ* × {cert.cube_halfwidth:.4f} = {cert.u_max:.4g} m/s².")


def _limit_table(cert: Any) -> Any:
    """The scenario's set, the cube, the dodecahedron and the ball as the limit row (u_max from the certificate's ρ*)."""
    from .study import polytope_tradeoff

    names = list(dict.fromkeys([cert.polytope.name, "cube", "dodecahedron", "ball"]))
    sets = [cert.polytope if n == cert.polytope.name else n for n in names]
    rows = polytope_tradeoff(sets, rho_star=cert.rho_star) if cert.rho_star > 0 else polytope_tradeoff(sets)
    return _Table(
        ("set", "rows / step", "cones / step", "volume fraction", "inradius", "cube half-width", "u_max [m/s²]"),
        tuple((r.name, str(r.rows), str(r.cones), f"{r.volume_fraction:.4f}", f"{r.inradius:.4f}",
               f"{r.cube_halfwidth:.4f}", "n/a" if r.u_max is None else f"{r.u_max:.4f}") for r in rows),
    )


def _plot_hgamma(cert: Any, path: Path) -> None:
    hg = cert.hgamma
    h = cert.model.h
    fig = figure((7.5, 3.2))
    ax = fig.subplots()
    t = h * np.arange(hg.ratios.size)
    ax.plot(t, hg.ratios, lw=1.0, label="ρ(k+1)/ρ(k)")
    ax.axhline(hg.bound, color="k", ls="--", lw=1.0, label=f"bound e^(-h/γ)(1+h/γ) = {hg.bound:.4f}")
    ax.plot([hg.worst_k * h], [hg.min_ratio], "o", color="tab:red", label=f"worst k = {hg.worst_k} (t = {hg.worst_k * h:g} s)")
    ax.set_xlabel("t_k [s]")
    ax.set_ylabel("ratio [dimensionless]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.suptitle(f"h/γ condition of Theorem 2, {cite('h/gam cons')}")
    fig.savefig(path, dpi=120)


def build_blocks(
    scenario: Any,
    out_dir: Path,
    *,
    simulate: bool = True,
    cascade: bool = False,
    audit: bool = False,
    audit_examples: int = 100,
    progress: Progress | None = None,
) -> tuple[list[Block], list[Path], bool]:
    """Compute everything the report shows, write its figures, and return its blocks."""
    from . import __version__
    from .study import plot_polytope

    steps = ["certificate", "figures"] + (["simulation"] if simulate else []) + (["cascade"] if cascade else []) + (["audit"] if audit else [])
    done = 0

    def tick(label: str) -> None:
        nonlocal done
        if progress is not None:
            progress(label, done, len(steps))
        done += 1

    figures: list[Path] = []
    blocks: list[Block] = []
    tick("certificate")
    cert = scenario.certify()
    holds = cert.holds
    margin = scenario.margin()
    from .repair import repair_hints

    hints = repair_hints(cert, margin)
    rel = {"<": "<", "<=": "≤", ">": ">", ">=": "≥"}
    tick("figures")
    for name, draw in (
        ("rho.png", lambda p: plot_thrust_margin(margin, cert, p)),
        ("hgamma.png", lambda p: _plot_hgamma(cert, p)),
        ("polytope.png", lambda p: plot_polytope(cert.polytope, p)),
    ):
        draw(out_dir / name)
        figures.append(out_dir / name)
    hg = cert.hgamma
    blocks += [
        _Heading(f"mpccert certificate report: {scenario.name}", 1),
        _Para(
            f"Generated {_dt.datetime.now().strftime('%Y-%m-%d %H:%M')} by mpccert {__version__} from {scenario.source}. "
            "Equations are cited by the numbers of the printed paper: Izadi et al., \"High-Performance Trajectory "
            "Tracking MPC for Quadcopters with Coupled Time-Varying Constraints and Stability Proofs\"."
        ),
        _Para(
            ("**Verdict: every hypothesis and inequality of Theorems 1–3 and Lemma 4 holds for this design**"
             + ("" if getattr(cert, "rigorous", False) else
                f" (floating-point checks with {rho_source(margin)} — estimated, not proved; "
                "`mpccert certify --rigorous` proves them)")
             if cert.holds else f"**Verdict: {len(cert.failed)} check(s) FAIL — the guarantees of Theorem 3 do not apply**"),
            "ok" if cert.holds else "fail",
        ),
        _Para(
            f"Key figures: ρ* = {_fmt(cert.rho_star)} m/s² (Lemma 4), u_max = {_fmt(cert.u_max)} m/s², "
            f"κ = {_fmt(cert.kappa)} (κ_sup = {_fmt(cert.kappa_sup)}), L_u = {_fmt(cert.L_u)} s²/m, "
            f"λ = {_fmt(cert.lam)}, Θ = {_fmt(cert.theta)} (κ, λ, Θ: mixed units of the state, see the quantities); "
            f"h/γ condition margin {_fmt(hg.margin)} (dimensionless) at k = {hg.worst_k} "
            f"(t = {hg.worst_k * cert.model.h:g} s)."
        ),
        _Figure("rho.png", f"ρ(t) [m/s²] ({cite('R(t)')}), its sampled minima ρ(k) over each closed sampling interval "
                           f"({cite('R(k)')}), ρ* of Lemma 4, and the worst k = {hg.worst_k} of the h/γ condition "
                           f"({cite('h/gam cons')}) marked."),
    ]
    if hints:
        blocks += [_Heading("How to repair the failing checks"),
                   _Table(("check", "repair"), tuple((k, v) for k, v in hints.items()), tuple(True for _ in hints))]
    blocks += [
        _Heading("Checks"),
        _Para("Each row is one hypothesis or inequality.  The margin is the signed distance to the bound "
              "(> 0: the inequality holds exactly with that much room); a check with a tolerance holds when "
              "margin ≥ −tolerance (round-off allowance, stated separately).  Status: holds/fails for float checks, "
              "proved/refuted/undecided for rigorous ones (then the margin is a proved enclosure).  Unit: of value, "
              "bound and margin (blank: dimensionless; mixed: built from matrices on the state x = [p̃ ṽ a_d η], "
              "whose entries are in m, m/s, m/s², m/s²)."),
        _Table(
            ("check", "key", "value", "relation", "bound", "unit", "margin", "tolerance", "status", "paper"),
            tuple((c.display_name, c.key, _fmt(c.value), rel[c.relation], _fmt(c.bound), unit_of(c.key),
                   f"[{_fmt(c.enclosure[0])}, {_fmt(c.enclosure[1])}]" if c.enclosure is not None else _fmt(c.margin),
                   _fmt(c.tolerance) if c.tolerance else "", c.status if c.holds else c.status.upper(), c.equation)
                  for c in cert.checks),
            tuple(not c.holds for c in cert.checks),
        ),
        _Heading("Certificate quantities"),
        _Para(f"Polytope {cert.polytope.name}; M_c by the {cert.mc.method} method; h = {cert.model.h:g} s, "
              f"γ = {cert.model.gamma:g} s, N = {cert.horizon}."),
        _Table(("quantity", "value", "unit", "paper"),
               tuple((s, _fmt(v), u, e) for _, s, v, u, e in cert.quantity_rows())),
        _Heading("Scenario"),
        _Table(
            ("key", "value"),
            tuple((k, str(v)) for k, v in scenario.rows()),
        ),
        _Heading("The h/γ condition (Theorem 2)"),
        _Para(f"min_k ρ(k+1)/ρ(k) = {hg.min_ratio:.6g} at k = {hg.worst_k} (t = {hg.worst_k * cert.model.h:g} s) "
              f"against the bound e^{{−h/γ}}(1+h/γ) = {hg.bound:.6g} ({cite('h/gam cons')}): margin {hg.margin:.4g} "
              f"(dimensionless), {len(hg.violations)} violation(s)."),
        _Figure("hgamma.png", "ρ(k+1)/ρ(k) over the run and the horizon, against the bound; the worst k is marked."),
        _Heading("The constraint polytope"),
        _Para(_set_sentence(cert)),
        _Figure("polytope.png", "The polytope in its circumscribed sphere with the saturation cube of Theorem 3."),
        _Para(f"The scenario's set against the paper's and its limit, the exact ball ‖a_d‖ ≤ ρ ({cite('TV cons coupled')} "
              "itself; its certificate is the dodecahedron's, docs/polytopes.md); u_max in m/s², the other columns "
              "dimensionless:"),
        _limit_table(cert),
    ]
    blocks += _reference_blocks(scenario, margin, out_dir, figures)
    if simulate and cert.rho_star > 0:
        tick("simulation")
        from .mpc import ALL_CONTROLLERS
        from .plots import plot_outer_loop
        from .simulate import initial_error_at_rest

        results = [scenario.simulate(name) for name in ALL_CONTROLLERS]  # the paper's three, then the exact ball
        x0 = results[0].x[0]
        start = ("From rest at the world origin" if np.array_equal(x0, initial_error_at_rest(scenario.reference()))
                 else "From the scenario's [simulation] initial condition, filter at rest")
        figures += plot_outer_loop(results, out_dir)
        rows = []
        fails = []
        for r in results:
            s = r.summary()
            ck = {c.key: c for c in r.checks()}
            ok = all(c.holds for c in r.checks())
            holds = holds and ok
            fails.append(not ok)
            rows.append((r.controller, ", ".join(f"{v:.3f}" for v in s["rmse"]), f"{s['rmse_combined']:.3f}",
                         f"{s['min_polytope_margin']:.3g} (allowance {ck['polytope_inter_sample'].tolerance:g})",
                         f"{s['min_ball_margin']:.3g} (allowance {ck['ball_inter_sample'].tolerance:g})",
                         f"[{s['min_thrust']:.2f}, {s['max_thrust']:.2f}]", str(s["fallbacks"]),
                         f"{s['median_solve_ms']:.2f}", "yes" if ok else "NO"))
        blocks += [
            _Heading("Closed loop (outer loop)"),
            _Para(f"{start}: {describe_initial_error(x0)}; "
                  f"{margin.steps * cert.model.h:g} s, exact inter-sample a_d(t) (Appendix A). Checks along each run: the optimal cost decreases by at "
                  "least the stage cost (Theorem 3), a_d(t) stays in the polytope and the ball between samples "
                  "(Lemma 1), the thrust stays in [δ, T_max], the error converges, every solve is optimal. "
                  "A margin is the signed distance to its constraint (negative: outside by that much); the checks "
                  "allow the solver's round-off, 1e-6 m/s² on the constraints and 1e-6·|J*| + 1e-8 on the cost "
                  "decrease, and hold only within that stated allowance."),
            _Table(("controller", "RMSE x, y, z [m]", "comb. [m]", "polytope margin [m/s²]", "ball margin [m/s²]",
                    "thrust [m/s²]", "fallbacks [steps]", "median solve [ms]", "checks hold (within allowance)"),
                   tuple(rows), tuple(fails)),
            _Figure("position_errors.png", "Position errors p̃ per axis."),
            _Figure("acceleration.png", "a_d per axis against ±ρ(t) and ±ρ(t)/√3."),
            _Figure("rho_imposed.png", "ρ(t) and the radius each controller imposes."),
        ]
    if cascade:
        tick("cascade")
        blocks += _cascade_blocks(scenario, out_dir, figures)
    if audit:
        tick("audit")
        audit_blocks, audit_ok = _audit_blocks(scenario, audit_examples)
        blocks += audit_blocks
        holds = holds and audit_ok
    if progress is not None:
        progress("done", len(steps), len(steps))
    return blocks, figures, holds


def _cascade_blocks(scenario: Any, out_dir: Path, figures: list[Path]) -> list[Block]:
    try:
        from . import cascade as _cascade
    except ImportError:  # pragma: no cover - the module ships with mpccert
        return [_Heading("Cascade"), _Para("The cascade simulation is not available in this installation.")]
    results = [scenario.cascade(name) for name in ("c-mpc", "d-mpc", "baseline")]
    figures += list(_cascade.plot_cascade(results, out_dir))
    paper = _cascade.paper_table()
    rows = []
    for r in results:
        s = _cascade.cascade_summary(r)
        ref = paper.get(s["controller"], {})
        rows.append((s["controller"], ", ".join(f"{v:.2f}" for v in s["rmse"]), f"{s['rmse_combined']:.2f}",
                     ", ".join(f"{v:.2f}" for v in ref.get("rmse", [])), str(ref.get("rmse_combined", "")),
                     f"[{s['min_thrust']:.2f}, {s['max_thrust']:.2f}]"))
    return [
        _Heading("Cascade (nonlinear quadcopter, inner attitude loop)"),
        _Table(("controller", "RMSE x, y, z [m]", "comb. [m]", "paper RMSE [m]", "paper comb. [m]", "thrust [m/s²]"), tuple(rows)),
    ] + [_Figure(p.name, p.stem.replace("_", " ")) for p in figures if p.parent == out_dir and p.name.startswith("cascade")]


def _audit_blocks(scenario: Any, examples: int) -> tuple[list[Block], bool]:
    from .audit import audit as run_audit  # the module, not mpccert.audit (the function exported at the top)

    results = run_audit(scenario, examples=examples)
    rows = tuple((display(r.claim), str(r.examples), str(r.counterexamples), _fmt(r.worst_margin)) for r in results)
    blocks: list[Block] = [
        _Heading("Property audit"),
        _Para(f"Each claim of the paper tested on this design with hypothesis ({examples} examples per claim)."),
        _Table(("claim", "examples", "counterexamples", "worst margin"), rows, tuple(r.counterexamples > 0 for r in results)),
    ]
    return blocks, all(r.counterexamples == 0 for r in results)


# ------------------------------------------------------------------ render
def _md(blocks: Sequence[Block]) -> str:
    out: list[str] = []
    for b in blocks:
        if isinstance(b, _Heading):
            out += ["#" * b.level + " " + b.text, ""]
        elif isinstance(b, _Para):
            # only **bold** is markup: escape every other asterisk (rho*, U'')
            out += [re.sub(r"(?<!\*)\*(?!\*)", r"\\*", b.text), ""]
        elif isinstance(b, _Table):
            out.append("| " + " | ".join(b.header) + " |")
            out.append("|" + "---|" * len(b.header))
            for row in b.rows:
                out.append("| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |")
            out.append("")
        elif isinstance(b, _Figure):
            out += [f"![{b.caption}]({b.file})", "", b.caption.replace("*", "\\*"), ""]
    return "\n".join(out)


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:0.9em}th,td{border:1px solid #ccc;padding:3px 8px;text-align:left}
th{background:#f2f2f2}tr.fail td{background:#fde2e2}p.ok{background:#e3f6e3;padding:0.6em;border-left:4px solid #2a2}
p.fail{background:#fde2e2;padding:0.6em;border-left:4px solid #c22}figure{margin:1.5em 0}img{max-width:100%}
figcaption{font-size:0.9em;color:#555}
"""


def _inline(text: str) -> str:
    escaped = html.escape(text)
    parts = escaped.split("**")
    for i in range(1, len(parts), 2):
        parts[i] = f"<strong>{parts[i]}</strong>"
    return "".join(parts)


def _html(blocks: Sequence[Block], title: str) -> str:
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"]
    for b in blocks:
        if isinstance(b, _Heading):
            out.append(f"<h{b.level}>{html.escape(b.text)}</h{b.level}>")
        elif isinstance(b, _Para):
            cls = f' class="{b.css}"' if b.css else ""
            out.append(f"<p{cls}>{_inline(b.text)}</p>")
        elif isinstance(b, _Table):
            out.append("<table><thead><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in b.header) + "</tr></thead><tbody>")
            for i, row in enumerate(b.rows):
                cls = ' class="fail"' if b.failing and b.failing[i] else ""
                out.append(f"<tr{cls}>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>")
            out.append("</tbody></table>")
        elif isinstance(b, _Figure):
            out.append(f'<figure><img src="{html.escape(b.file)}" alt="{html.escape(b.caption)}">'
                       f"<figcaption>{html.escape(b.caption)}</figcaption></figure>")
    # Records on <body data-images-loaded="k/n"> how many figures decoded, so a
    # headless browser check (tests/test_report.py) can see that they load.
    out.append(
        "<script>window.addEventListener('load',function(){var im=document.images,k=0;"
        "for(var i=0;i<im.length;i++){if(im[i].complete&&im[i].naturalWidth>0){k++;}}"
        "document.body.setAttribute('data-images-loaded',k+'/'+im.length);});</script>"
    )
    out.append("</body></html>")
    return "\n".join(out)


def write_report(
    scenario: Any,
    out_dir: str | Path,
    *,
    simulate: bool = True,
    cascade: bool = False,
    audit: bool = False,
    audit_examples: int = 100,
    progress: Progress | None = None,
    sweep: str | Path | None = None,
) -> Report:
    """Write ``report.md``, ``report.html`` and their PNG figures into ``out_dir``.

    Parameters
    ----------
    scenario : Scenario
    out_dir : path
        Created if missing; existing report files are overwritten.
    simulate : bool, optional
        Include the outer-loop closed loops of C-MPC, D-MPC and Baseline
        (default True).
    cascade : bool, optional
        Include the nonlinear cascade (slower).
    audit : bool, optional
        Include the property audit of :mod:`mpccert.audit`.
    audit_examples : int, optional
    progress : callable, optional
        Called as ``progress(label, done, total)`` before each long step.
    sweep : path, optional
        A sweep's output directory (``mpccert sweep --out DIR``): adds a
        section with its summary and map (:mod:`mpccert._sweep_report`).

    Returns
    -------
    Report
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    blocks, figures, holds = build_blocks(
        scenario, out, simulate=simulate, cascade=cascade, audit=audit,
        audit_examples=audit_examples, progress=progress,
    )
    if sweep is not None:
        from ._sweep_report import sweep_blocks

        sweep_section, sweep_figures = sweep_blocks(sweep, out)
        blocks += sweep_section
        figures += sweep_figures
    md_path, html_path = out / "report.md", out / "report.html"
    md_path.write_text(_md(blocks), encoding="utf-8")
    html_path.write_text(_html(blocks, f"mpccert report: {scenario.name}"), encoding="utf-8")
    return Report(md_path, html_path, tuple(figures), holds)


def _reference_blocks(scenario: Any, margin: Any, out_dir: Path, figures: list[Path]) -> list[Block]:
    """The reference section: the path in 3-D with its waypoints or knots, and where ρ is smallest.

    For a piecewise polynomial reference (kinds ``polynomial``, ``waypoints``, ``samples``) it also
    says what the reference is (segments, degree, span, what it does after its end, the spline fit).
    """
    from ._plot_reference import plot_reference_3d, rho_minimum
    from .scenario import reference_note

    ref = scenario.reference()
    plot_reference_3d(ref, margin, out_dir / "reference_3d.png")
    figures.append(out_dir / "reference_3d.png")
    j, t_min, rho_min = rho_minimum(margin)
    T = float(ref.thrust([t_min])[0])
    side = ("the thrust is close to T_max" if margin.T_max - T < T - margin.delta
            else "the thrust is close to the lower margin δ")
    speed = float(np.linalg.norm(ref.velocity([t_min])[0]))
    acc = float(np.linalg.norm(ref.acceleration([t_min])[0]))
    where = f"ρ is smallest, {rho_min:.4g} m/s², at t = {t_min:.4g} s (interval k = {j})"
    knots = getattr(ref, "knots", None)
    if knots is not None:
        seg = int(np.clip(np.searchsorted(knots, t_min % ref.end_time if ref.periodic else t_min, side="right") - 1,
                          0, ref.segments - 1))
        where += f", in segment {seg} ({knots[seg]:g} to {knots[seg + 1]:g} s)" if t_min <= ref.end_time or ref.periodic \
            else ", while holding the final point"
    where += (f": T̄ = {T:.4g} m/s², so {side} (T_max = {margin.T_max:g}, δ = {margin.delta:g}); "
              f"speed {speed:.3g} m/s, acceleration {acc:.3g} m/s².")
    note = reference_note(scenario)
    blocks: list[Block] = [_Heading("The reference")]
    if note:
        blocks.append(_Para(f"Reference: {note}."))
    blocks += [
        _Para(where + (" ρ(k) are exact interval minima (the roots of dT̄²/dt on each segment, intervals split at "
                       "the knots)." if getattr(margin, "exact", False) else "")),
        _Figure("reference_3d.png", "The reference path over the run, coloured by ρ(t), with its waypoints (triangles), "
                                    "knots (dots) and the point where ρ is smallest (star)."),
    ]
    return blocks
