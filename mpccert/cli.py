"""The ``mpccert`` command line.

* ``mpccert certify (SCENARIO.toml | --scenario NAME) [--json] [--mc-method M]``
  prints the certificate of a design.  Exit status: 0 when every check
  holds, 1 when a check fails (the report is still printed).
* ``mpccert polytopes [SCENARIO.toml | --scenario NAME] [--json] [--plot DIR] [--orient]``
  tabulates the polytope trade-off (and u_max for a scenario).

Bad input exits with status 2 and one line on standard error, no traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Sequence

from .errors import MpcCertError
from .scenario import BUNDLED, Scenario, load_scenario, paper_scenario

__all__ = ["main", "build_parser"]

EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    """argparse that exits with status 2 and one line, as for any bad input."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"mpccert: error: {message}\n")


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
    cert = scenario.certify(**overrides)
    if args.json:
        data = {"scenario": scenario.name, **cert.to_dict()}
        print(json.dumps(data, indent=2))
    else:
        print(f"scenario: {scenario.name} ({scenario.source})")
        print(cert.to_text())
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
            print(f"rho* = {rs.rho_star:.6g} m/s^2 (Lemma 4, binding: {rs.binding}); u_max = rho* x cube half-width")
        w = max(len("name"), *(len(r.name) for r in table))
        header = f"{'name':<{w}} {'facets':>6} {'rows':>5} {'inradius':>9} {'vol. frac.':>10} {'cube half-w.':>12}"
        if scenario is not None:
            header += f" {'u_max [m/s^2]':>13}"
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
        print("rows: two-sided linear rows of U'_{i|k} per prediction step (N x rows over the horizon);")
        print("cube half-width: largest axis-aligned cube in the unit polytope (at most 1/sqrt(3) = 0.5774).")
    if args.plot is not None:
        shown = {"cube", "octahedron", "dodecahedron", "icosahedron", "sphere-fibonacci-42", "geodesic-2"}
        chosen = [P for P in polytopes if P.name.replace("-best-cube", "") in shown]
        try:
            files = write_plots(args.plot, table, chosen)
        except OSError as exc:
            raise _UsageError(f"cannot write plots to {args.plot!r}: {exc.strerror or exc}") from exc
        if not args.json:
            print(f"wrote {len(files)} plots to {args.plot}")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``mpccert`` (exposed for the documentation)."""
    parser = _Parser(prog="mpccert", description="Stability certificates for the cascade MPC of quadcopters.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("certify", help="compute and check the stability certificate of a scenario")
    _add_scenario_args(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    p.add_argument("--mc-method", choices=["lyapunov", "sdp"], help="override certificate.mc_method")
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
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except _UsageError as exc:
        print(f"mpccert: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except MpcCertError as exc:
        print(f"mpccert: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
