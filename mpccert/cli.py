"""The ``mpccert`` command line.

``mpccert certify (SCENARIO.toml | --scenario NAME) [--json] [--mc-method M]``
prints the certificate of a design.  Exit status: 0 when every check holds,
1 when a check fails (the report is still printed), 2 for bad input (one
line on standard error, no traceback).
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


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``mpccert`` (exposed for the documentation)."""
    parser = _Parser(prog="mpccert", description="Stability certificates for the cascade MPC of quadcopters.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("certify", help="compute and check the stability certificate of a scenario")
    _add_scenario_args(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    p.add_argument("--mc-method", choices=["lyapunov", "sdp"], help="override certificate.mc_method")
    p.set_defaults(func=_cmd_certify)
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
