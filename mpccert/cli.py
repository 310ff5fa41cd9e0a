"""The ``mpccert`` command line.

* ``mpccert certify (SCENARIO.toml | --scenario NAME) [--json] [--mc-method M] [--rigorous]``
  prints the certificate of a design.  Exit status: 0 when every check
  holds, 1 when a check fails (the report is still printed).  With
  ``--rigorous`` every check is proved in ball arithmetic: 0 only when every
  check is proved, 1 when one is refuted or undecided.
* ``mpccert polytopes [SCENARIO.toml | --scenario NAME] [--json] [--plot DIR] [--orient]``
  tabulates the polytope trade-off (and u_max for a scenario).
* ``mpccert simulate``, ``mpccert report``, ``mpccert audit``: see ``docs/cli.md``.

Exit statuses (one meaning each): 0 every check holds; 1 a check fails (the
report is still printed); 2 bad input (exactly one line ``mpccert: error: ...``
on standard error and nothing on standard output); 3 an internal or solver
failure (one line, ending "rerun with --debug for the traceback").
``--debug`` prints the traceback too; ``--version`` prints the version.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import sys
import traceback
import warnings
from typing import Any, Callable, Sequence

from .check import _REL, Check
from .notation import describe_initial_error, display
from .errors import MpcCertError, SolverError
from .scenario import BUNDLED, Scenario, load_scenario, paper_scenario, reference_note

__all__ = ["main", "build_parser", "EXIT_OK", "EXIT_CHECK_FAILED", "EXIT_BAD_INPUT", "EXIT_INTERNAL_ERROR"]

EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT, EXIT_INTERNAL_ERROR = 0, 1, 2, 3
_MAX_MESSAGE = 600
#: Cap of ``report --examples`` (hypothesis cases per claim of the audit section).
MAX_REPORT_EXAMPLES = 5000


class _Parser(argparse.ArgumentParser):
    """argparse that exits with status 2 and one line, as for any bad input."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"mpccert: error: {message}\n")


def _examples(text: str) -> int:
    """``--examples``: an integer in [1, MAX_REPORT_EXAMPLES], checked before any work."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer; got {text[:80]!r}") from None
    if not 1 <= n <= MAX_REPORT_EXAMPLES:
        raise argparse.ArgumentTypeError(f"must be between 1 and {MAX_REPORT_EXAMPLES}; got {n}")
    return n


def _add_scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", nargs="?", help="scenario TOML file")
    p.add_argument(
        "--scenario", choices=sorted(BUNDLED), help="use a bundled scenario instead of a file"
    )


def _scenario(args: argparse.Namespace) -> Scenario:
    if (args.file is None) == (args.scenario is None):
        raise _UsageError("give either a scenario file or --scenario NAME (not both)")
    return paper_scenario(args.scenario) if args.scenario else load_scenario(args.file)


class _UsageError(Exception):
    pass


def _cmd_certify(args: argparse.Namespace) -> int:
    scenario = _scenario(args)
    overrides = {"mc_method": args.mc_method} if args.mc_method else {}
    cert = scenario.certify(rigorous=bool(getattr(args, "rigorous", False)), **overrides)
    if args.json:
        data = {"scenario": scenario.name, **cert.to_dict()}
        print(json.dumps(data, indent=2))
    else:
        print(f"scenario: {scenario.name} ({scenario.source})")
        note = reference_note(scenario)
        if note:
            print(f"reference: {note}")
        print(cert.to_text(margin=scenario.margin()))
    return EXIT_OK if cert.holds else EXIT_CHECK_FAILED


def _cmd_polytopes(args: argparse.Namespace) -> int:
    from .polytope import maximize_inscribed_cube
    from .study import default_polytopes, polytope_tradeoff, scenario_rho_star, write_plots

    if args.file is not None and args.scenario is not None:
        raise _UsageError("give a scenario file or --scenario NAME, not both")
    scenario = None
    if args.file is not None or args.scenario is not None:
        scenario = paper_scenario(args.scenario) if args.scenario else load_scenario(args.file)
    polytopes = list(default_polytopes())
    if args.orient:
        polytopes = [maximize_inscribed_cube(P).polytope for P in polytopes]
    table = polytope_tradeoff(polytopes, scenario=scenario)
    if args.json:
        print(json.dumps([row.to_dict() for row in table], indent=2))
    else:
        if scenario is not None:
            rs = scenario_rho_star(scenario)
            print(f"scenario: {scenario.name} ({scenario.source})")
            print(f"ρ* = {rs.rho_star:.6g} m/s² (Lemma 4, binding: {rs.binding}); u_max = ρ* × cube half-width [m/s²]")
        w = max(len("name"), *(len(r.name) for r in table))
        header = f"{'name':<{w}} {'facets':>6} {'rows':>5} {'inradius':>9} {'vol. frac.':>10} {'cube half-w.':>12}"
        if scenario is not None:
            header += f" {'u_max [m/s²]':>13}"
        print(header)
        print("-" * len(header))
        for r in table:
            line = (
                f"{r.name:<{w}} {r.facets:>6d} {r.rows:>5d} {r.inradius:>9.4f} "
                f"{r.volume_fraction:>10.4f} {r.cube_halfwidth:>12.4f}"
            )
            if r.u_max is not None:
                line += f" {r.u_max:>13.4f}"
            print(line)
        print("rows: two-sided linear rows of U'_{i|k} per prediction step (N × rows over the horizon);")
        print("inradius, cube half-width: of the unit-circumradius polytope (dimensionless; times ρ they are in m/s²);")
        print("cube half-width: largest axis-aligned cube in the unit polytope (at most 1/√3 = 0.5774).")
    if args.plot is not None:
        shown = {"cube", "octahedron", "dodecahedron", "icosahedron", "sphere-fibonacci-42", "geodesic-2"}
        chosen = [P for P in polytopes if P.name.replace("-best-cube", "") in shown]
        _write_figures(args, lambda: write_plots(args.plot, table, chosen))
    return EXIT_OK


def _write_figures(args: argparse.Namespace, write: Callable[[], Sequence[object]]) -> None:
    """Run a figure writer for ``--plot DIR``; an OSError is bad input (status 2)."""
    try:
        files = write()
    except OSError as exc:
        raise _UsageError(f"cannot write plots to {args.plot!r}: {exc.strerror or exc}") from exc
    if not args.json:
        print(f"wrote {len(files)} figures to {args.plot}")


def _print_failed_checks(label: str, checks: Sequence[Check]) -> None:
    for c in checks:
        if not c.holds:
            print(f"  {label}: FAIL {c.display_name}: {c.value:.6g} {_REL[c.relation]} {c.bound:.6g} ({c.equation})")


def _parse_initial_error(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.replace(" ", "").split(",") if v != ""]
    except ValueError:
        raise _UsageError(f"--initial-error must be comma-separated numbers; got {text!r}") from None
    if len(values) not in (6, 12):
        raise _UsageError(
            f"--initial-error takes 6 numbers (p~, v~) or 12 (p~, v~, a_d, eta) in block order; got {len(values)}"
        )
    return values + [0.0] * (12 - len(values))


def _cmd_simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from .mpc import ALL_CONTROLLERS

    scenario = _scenario(args)
    names = list(ALL_CONTROLLERS) if args.controller == "all" else [args.controller]
    if args.cascade:
        return _cmd_simulate_cascade(args, scenario, names)
    x0 = np.array(_parse_initial_error(args.initial_error)) if args.initial_error else None
    results = [scenario.simulate(name, backend=args.backend, x0=x0) for name in names]
    x0 = results[0].x[0]
    if args.json:
        print(json.dumps([r.summary() for r in results], indent=2))
    else:
        print(f"scenario: {scenario.name} ({scenario.source}); outer loop, back end {args.backend}")
        print(f"initial error: {describe_initial_error(x0)}")
        print(_simulation_table(results))
        for r in results:
            _print_failed_checks(r.controller, r.checks())
        if all(c.holds for r in results for c in r.checks()):
            print("All closed-loop checks hold (cost decrease, inter-sample constraints, thrust, convergence, solver).")
    if args.plot:
        from .plots import plot_outer_loop

        _write_figures(args, lambda: plot_outer_loop(results, args.plot))
    ok = all(c.holds for r in results for c in r.checks())
    return EXIT_OK if ok else EXIT_CHECK_FAILED


def _simulation_table(results: Sequence[object]) -> str:
    """The outer-loop table: margins with the allowance their checks grant, and the verdict of each."""
    head = (f"{'controller':<10} {'rmse x':>7} {'rmse y':>7} {'rmse z':>7} {'comb.':>7} "
            f"{'polytope margin':>20} {'ball margin':>20} {'T min':>6} {'T max':>6} {'fallb.':>6} {'n.opt.':>6} "
            f"{'med. ms':>7} {'wall s':>6}")
    lines = [head, "-" * len(head)]
    for r in results:
        s = r.summary()  # type: ignore[attr-defined]
        checks = {c.key: c for c in r.checks()}  # type: ignore[attr-defined]

        def cell(key: str, value: float) -> str:
            c = checks[key]
            return f"{value:.3g} ≥ -{c.tolerance:g} {'ok' if c.holds else 'FAIL'}"

        lines.append(
            f"{s['controller']:<10} {s['rmse'][0]:>7.3f} {s['rmse'][1]:>7.3f} {s['rmse'][2]:>7.3f} "
            f"{s['rmse_combined']:>7.3f} {cell('polytope_inter_sample', s['min_polytope_margin']):>20} "
            f"{cell('ball_inter_sample', s['min_ball_margin']):>20} "
            f"{s['min_thrust']:>6.2f} {s['max_thrust']:>6.2f} {s['fallbacks']:>6d} {s['not_optimal']:>6d} "
            f"{s['median_solve_ms']:>7.2f} {s['wall_s']:>6.2f}"
        )
    lines.append("rmse [m] over the samples; margins [m/s²] = min over t (inter-sample) of radius − gauge(a_d) "
                 "(polytope, Lemma 1) and ρ(t) − ‖a_d‖ (ball, eq. (23)); a margin holds when it is ≥ minus the "
                 "allowance shown (the solver's round-off), and only within it; T = thrust [m/s²]; "
                 "fallb. (fallbacks), n.opt. (solves not optimal): steps [count]; med. ms: median solve time [ms]; wall s: run time [s].")
    return "\n".join(lines)


def _cmd_simulate_cascade(args: argparse.Namespace, scenario: Scenario, names: list[str]) -> int:
    import numpy as np

    from .cascade import InitialCondition, cascade_summary, paper_table, plot_cascade
    from .quadrotor import RigidBodyState

    initial = None
    if args.initial_error:
        e = np.array(_parse_initial_error(args.initial_error))
        ref = scenario.reference()
        body = scenario.initial_condition().body
        # p~ = p_bar - p, v~ = v_bar - v: the body starts at p_bar(0) - p~, v_bar(0) - v~
        body = RigidBodyState(ref.position(0.0)[0] - e[0:3], ref.velocity(0.0)[0] - e[3:6], body.R, body.omega)
        initial = InitialCondition(body, a_d=e[6:9], eta=e[9:12])
    results = [scenario.cascade(name, initial=initial, backend=args.backend) for name in names]
    summaries = [cascade_summary(r) for r in results]
    if args.json:
        print(json.dumps(summaries, indent=2))
    else:
        paper = paper_table()
        print(f"scenario: {scenario.name} ({scenario.source}); full cascade, back end {args.backend}")
        head = (f"{'controller':<10} {'RMSE x, y, z [m]':>22} {'comb.':>6} {'paper RMSE':>20} {'comb.':>6} "
                f"{'T min':>6} {'T max':>6} {'att. err.':>9} {'fallb.':>6} {'med. ms':>7} {'paper ms':>8} {'wall s':>6}")
        print(head)
        print("-" * len(head))
        for sm in summaries:
            ref = paper.get(sm["controller"], {})
            pr = ref.get("rmse")
            print(
                f"{sm['controller']:<10} {', '.join(f'{v:.3f}' for v in sm['rmse']):>22} {sm['rmse_combined']:>6.3f} "
                f"{', '.join(f'{v:.2f}' for v in pr) if pr else '—':>20} "
                f"{format(ref['rmse_combined'], '.2f') if 'rmse_combined' in ref else '—':>6} "
                f"{sm['min_thrust']:>6.2f} {sm['max_thrust']:>6.2f} {sm['max_attitude_error_final']:>9.2e} "
                f"{sm['fallbacks']:>6d} {sm['median_solve_ms']:>7.2f} "
                f"{format(ref['avg_time_ms'], '.2f') if 'avg_time_ms' in ref else '—':>8} "
                f"{sm['wall_s']:>6.2f}"
            )
        print("RMSE [m]; T = thrust [m/s²]; att. err.: largest attitude-error angle over the last second [rad]; "
              "med. ms, paper ms: solve time [ms]; wall s: run time [s]; paper columns: its table "
              "(its initial condition is not stated; ours is in docs/cascade.md).")
        for r, sm in zip(results, summaries):
            _print_failed_checks(sm["controller"], r.checks())
    if args.plot:
        _write_figures(args, lambda: plot_cascade(results, args.plot))
    ok = all(c.holds for r in results for c in r.checks())
    return EXIT_OK if ok else EXIT_CHECK_FAILED


def _terminal_progress(label: str, done: int, total: int) -> None:
    """A one-line progress bar on standard error (only used when it is a terminal)."""
    width = 30
    filled = int(width * done / max(total, 1))
    end = "\n" if done >= total else ""
    sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {label:<12}{end}")
    sys.stderr.flush()


def _sweep_dir(args: argparse.Namespace) -> Any:
    """``report --sweep DIR``: the sweep's output directory (a Path), checked before any work."""
    from pathlib import Path

    if getattr(args, "sweep", None) is None:
        return None
    d = Path(args.sweep)
    if not (d / "results.sqlite").is_file():
        raise _UsageError(f"--sweep {args.sweep!r}: no results.sqlite there; give the --out DIR of `mpccert sweep`")
    return d


def _cmd_report(args: argparse.Namespace) -> int:
    from .report import write_report

    if not args.out.strip():
        raise _UsageError("--out must name a directory; got ''. Give e.g. --out report.")
    scenario = _scenario(args)
    progress = _terminal_progress if sys.stderr.isatty() else None
    try:
        rep = write_report(scenario, args.out, cascade=args.cascade, audit=args.audit,
                           audit_examples=args.examples, progress=progress, sweep=_sweep_dir(args))
    except OSError as exc:
        raise _UsageError(f"cannot write the report to {args.out!r}: {exc.strerror or exc}") from exc
    print(f"wrote {rep.html} and {rep.markdown} with {len(rep.figures)} figures")
    print("certificate and closed-loop checks: " + ("all hold" if rep.holds else "SOME FAIL (see the report)"))
    return EXIT_OK if rep.holds else EXIT_CHECK_FAILED


def _sweep_progress(done: int, total: int, elapsed: float) -> None:
    """Progress with ETA for ``mpccert sweep`` on a terminal."""
    eta = elapsed / done * (total - done) if done else float("nan")
    _terminal_progress(f"ETA {eta:.0f} s" if done < total else f"{elapsed:.0f} s", done, total)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .errors import SweepEngineError
    from .sweeps import load_sweep, run_sweep

    out = Path(args.out)
    if args.resume and not (out / "results.sqlite").exists():
        raise _UsageError(f"--resume: {out / 'results.sqlite'} does not exist (nothing to resume); drop --resume to start")
    if args.workers is not None and args.scheduler is not None:
        raise _UsageError("--workers sizes the local cluster; it cannot be combined with --scheduler")
    if args.workers is not None and args.workers < 1:
        raise _UsageError(f"--workers must be >= 1; got {args.workers}")
    if args.batch_size is not None and args.batch_size < 1:
        raise _UsageError(f"--batch-size must be >= 1; got {args.batch_size}")
    spec = load_sweep(args.file)
    progress = _sweep_progress if sys.stderr.isatty() and not args.json else None
    try:
        res = run_sweep(spec, out, workers=args.workers, scheduler=args.scheduler, batch_size=args.batch_size,
                        engine="serial" if args.serial else "dask", progress=progress)
    except SweepEngineError as exc:
        print(f"mpccert: error: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print(f"mpccert: interrupted; finished points are stored in {out / 'results.sqlite'}: re-run to resume",
              file=sys.stderr)
        return 130
    figures: list[object] = []
    if args.plot:
        from ._sweep_plot import write_sweep_plots

        figures = list(write_sweep_plots(out))
    recs = res.records
    summary = {
        "out": str(out), "points": len(recs), "computed": res.computed, "skipped": res.skipped,
        "errors": len(res.errors), "holds": sum(1 for r in recs if r.get("holds") is True),
        "workers": res.workers, "wall_s": res.wall_s,
        "files": [str(out / "results.sqlite"), str(out / "results.csv")] + [str(f) for f in figures],
    }
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"sweep {spec.source}: {len(recs)} points ({res.computed} computed, {res.skipped} already done), "
              f"{summary['errors']} raised, {res.wall_s:.1f} s on {res.workers or 'no'} Dask worker(s)")
        if spec.compute.certificate:
            print(f"certificate holds at {summary['holds']} of {len(recs)} points")
        for name in spec.compute.closed_loop:
            kept = sum(1 for r in recs if r.get(f"{name}.constraints_kept") is True)
            viol = sum(1 for r in recs if r.get(f"{name}.violated_certified") is True)
            print(f"{name}: constraints kept in {kept} of {len(recs)} runs; certified yet violated: {viol}")
        print(f"wrote {out / 'results.sqlite'} (table points) and {out / 'results.csv'}"
              + (f" and {len(figures)} figures + summary.md" if figures else ""))
    return EXIT_OK


def _cmd_sweep_plot(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ._sweep_plot import write_sweep_plots

    out = Path(args.dir)
    if not (out / "results.sqlite").exists():
        raise _UsageError(f"{out / 'results.sqlite'} does not exist; run `mpccert sweep FILE --out {out}` first")
    files = write_sweep_plots(out, metric=args.metric)
    print(f"wrote {len(files)} files to {out}: " + ", ".join(Path(f).name for f in files))
    return EXIT_OK


def _add_sweep_parsers(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("sweep", help="run a design-space or robustness sweep on Dask (resumable)")
    p.add_argument("file", help="sweep TOML file (docs/sweep.md)")
    p.add_argument("--out", metavar="DIR", required=True, help="output directory: results.sqlite, results.csv")
    p.add_argument("--workers", type=int, help="workers of the local cluster (default: the number of cores)")
    p.add_argument("--scheduler", metavar="ADDR", help="use an existing Dask scheduler, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--resume", action="store_true",
                   help="continue a sweep in DIR (re-running does this too; --resume insists DIR has results)")
    p.add_argument("--batch-size", type=int, help="points per Dask task (default: ~4 tasks per worker, at most 8, or 2 with closed loops)")
    p.add_argument("--serial", action="store_true", help="compute in this process, without Dask")
    p.add_argument("--plot", action="store_true", help="also write the maps and summary.md (as sweep-plot)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_sweep)
    p = sub.add_parser("sweep-plot", help="maps, histograms and a Markdown summary of a sweep's results")
    p.add_argument("dir", help="the sweep's output directory")
    p.add_argument("--metric", help="metric shown in the maps (default rho_star, or the closed-loop RMSE)")
    p.set_defaults(func=_cmd_sweep_plot)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``mpccert`` (exposed for the documentation)."""
    from . import __version__

    parser = _Parser(prog="mpccert", description="Stability certificates for the cascade MPC of quadcopters.")
    parser.add_argument("--version", action="version", version=f"mpccert {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help="on an error, print the Python traceback as well as the one-line message")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("certify", help="compute and check the stability certificate of a scenario")
    _add_scenario_args(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    p.add_argument("--mc-method", choices=["lyapunov", "sdp"], help="override certificate.mc_method")
    p.add_argument(
        "--rigorous", action="store_true",
        help="prove every check in ball arithmetic (exit 0 only when every check is proved)",
    )
    p.set_defaults(func=_cmd_certify)
    p = sub.add_parser(
        "polytopes", help="tabulate polytopes for the set U: facets, rows, volume, inscribed cube, u_max"
    )
    _add_scenario_args(p)
    p.add_argument("--json", action="store_true", help="print a JSON list of objects instead of the table")
    p.add_argument("--plot", metavar="DIR", help="write 3-D PNGs of the polytopes and tradeoff.png into DIR")
    p.add_argument(
        "--orient", action="store_true", help="rotate each polytope to maximise its inscribed axis-aligned cube"
    )
    p.set_defaults(func=_cmd_polytopes)
    p = sub.add_parser("simulate", help="run the closed loop under C-MPC, D-MPC or Baseline and check its claims")
    _add_scenario_args(p)
    p.add_argument("--controller", choices=["c-mpc", "d-mpc", "baseline", "ball-mpc", "all"], default="all",
                   help="c-mpc: the scenario's outer_loop.polytope; ball-mpc: the exact ball ||a_d|| <= rho (default all)")
    p.add_argument("--backend", choices=["fast", "active-set", "cvxpy"], default="fast", help="MPC back end (default fast; mpccert.mpc.BACKENDS)")
    p.add_argument("--initial-error", metavar="P,V[,A,ETA]",
                   help="initial error in block order: 6 numbers (p~, v~) or 12; default: at rest at the origin")
    p.add_argument("--cascade", action="store_true", help="simulate the full nonlinear cascade")
    p.add_argument("--json", action="store_true", help="print a JSON list with one object per controller")
    p.add_argument("--plot", metavar="DIR", help="write the paper-style figures into DIR")
    p.set_defaults(func=_cmd_simulate)
    p = sub.add_parser("report", help="write a self-contained Markdown + HTML certificate report with figures")
    _add_scenario_args(p)
    p.add_argument("--out", metavar="DIR", default="report", help="output directory (default ./report)")
    p.add_argument("--cascade", action="store_true", help="include the nonlinear cascade simulation")
    p.add_argument("--audit", action="store_true", help="include the property audit")
    p.add_argument("--sweep", metavar="DIR", help="include the summary and map of the sweep in DIR (mpccert sweep --out DIR)")
    p.add_argument("--examples", type=_examples, default=100,
                   help=f"examples per claim for --audit (default 100, at most {MAX_REPORT_EXAMPLES})")
    p.set_defaults(func=_cmd_report)
    p = sub.add_parser("audit", help="search for counterexamples to the paper's claims on this design")
    _add_scenario_args(p)
    _add_audit_options(p)
    p.set_defaults(func=_cmd_audit)
    _add_sweep_parsers(sub)
    return parser


# ------------------------------------------------------------------ audit
def _positive_int(text: str) -> int:
    """``audit --examples``: a positive integer (no cap: the audit's budget is the user's)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def _add_audit_options(p: argparse.ArgumentParser) -> None:
    """The audit's options: ``--examples N``, ``--seed S``, ``--json`` (the scenario arguments are added apart)."""
    p.add_argument(
        "--examples", type=_positive_int, default=200, metavar="N",
        help="hypothesis cases per claim (default 200; the closed-loop claim runs N/20 MPC runs of 20 steps)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the search (default 0)")
    p.add_argument("--json", action="store_true", help="print a JSON list of per-claim results")


def _cmd_audit(args: argparse.Namespace) -> int:
    """Audit the scenario's certificate and print the table (or JSON); 1 if a claim has a counterexample."""
    from .audit import audit, format_table  # light: hypothesis is imported only when an audit runs

    scenario = _scenario(args)
    cert = scenario.certify()
    results = audit(cert, examples=int(args.examples), seed=int(args.seed))
    if args.json:
        print(json.dumps([r.to_dict() for r in results], indent=2))
    else:
        print(f"scenario: {scenario.name} ({scenario.source})")
        print(
            f"audit of the certificate (polytope {cert.polytope.name}, h = {cert.model.h:g} s, "
            f"γ = {cert.model.gamma:g} s, N = {cert.horizon}); "
            f"budget {args.examples} hypothesis cases per claim, seed {args.seed}"
        )
        # the claims are data with the paper's LaTeX labels; the table shows them as the printed paper does
        print(format_table(tuple(dataclasses.replace(r, claim=display(r.claim)) for r in results)))
    return EXIT_CHECK_FAILED if any(r.counterexamples for r in results) else EXIT_OK


def _one_line(text: str) -> str:
    """A message on one line, at most about ``_MAX_MESSAGE`` characters."""
    line = " ".join(str(text).split())
    return line if len(line) <= _MAX_MESSAGE else line[: _MAX_MESSAGE - 3] + "..."


def _report_warnings(caught: Sequence[warnings.WarningMessage]) -> None:
    """Print the warnings of a run that completed, once each, one line each."""
    seen: set[str] = set()
    quiet = (DeprecationWarning, PendingDeprecationWarning, FutureWarning, ImportWarning, ResourceWarning)
    for w in caught:
        if issubclass(w.category, quiet):
            continue
        text = _one_line(f"{w.category.__name__}: {w.message}")
        if text not in seen:
            seen.add(text)
            print(f"mpccert: warning: {text}", file=sys.stderr)


def _run_command(args: argparse.Namespace) -> int:
    """Run a subcommand: the one place where exceptions become exit statuses.

    Standard output is held back until the command returns, so that bad input
    (status 2) or a failure (status 3) prints nothing but the one error line;
    warnings are recorded and printed only for a run that completed.
    """
    debug = bool(getattr(args, "debug", False))
    buffer = io.StringIO()
    code: int
    message: str | None = None
    failure: BaseException | None = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            with contextlib.redirect_stdout(buffer):
                code = int(args.func(args))
        except _UsageError as exc:
            code, message, failure = EXIT_BAD_INPUT, f"mpccert: error: {_one_line(str(exc))}", exc
        except SolverError as exc:
            code, failure = EXIT_INTERNAL_ERROR, exc
            message = f"mpccert: error: solver failure: {_one_line(str(exc))} (rerun with --debug for the traceback)"
        except MpcCertError as exc:
            code, message, failure = EXIT_BAD_INPUT, f"mpccert: error: {_one_line(str(exc))}", exc
        except (KeyboardInterrupt, SystemExit):
            raise
        except BaseException as exc:  # noqa: BLE001 - every other failure is an internal error, status 3
            code, failure = EXIT_INTERNAL_ERROR, exc
            message = (f"mpccert: error: internal error: {_one_line(f'{type(exc).__name__}: {exc}')} "
                       "(rerun with --debug for the traceback)")
        if failure is not None and debug:
            traceback.print_exception(failure, file=sys.stderr)
    if message is not None:
        print(message, file=sys.stderr)
        return code
    _flush(buffer.getvalue())
    _report_warnings(caught)
    return code


def _flush(text: str) -> None:
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
    except BrokenPipeError:  # e.g. `mpccert polytopes | head`
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    0: every check holds; 1: a check fails; 2: bad input (one line on standard
    error); 3: an internal or solver failure (one line; ``--debug`` adds the
    traceback).  ``--help``, ``--version`` and argument errors exit through
    :class:`SystemExit` as with any argparse program (status 0, 0 and 2).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    return _run_command(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
