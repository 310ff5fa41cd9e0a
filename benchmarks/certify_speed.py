#!/usr/bin/env python3
r"""Time the certificate of Theorem 3: the float thrust margin, its rigorous enclosure, and the old loop.

Usage::

    python benchmarks/certify_speed.py [--durations 25,400,3600] [--no-hover] [--no-old]
        [--no-rigorous] [--repeat R] [--output certify_speed.json] [--json] [--quiet]

See ``benchmarks/README.md`` for the columns.  For each case (the bundled paper
scenario, the same reference run for other durations with the horizon kept at
20, and hover at the paper's duration) three ways of building the certificate
are timed in one run, wall time (``time.perf_counter``) and compute
(``time.process_time``, this process only):

* ``old`` -- the previous implementation's algorithm for :math:`\rho(j)`,
  reproduced here as :func:`old_rho_k` (one ``scipy.optimize.minimize_scalar``
  per local minimum of the samples of :math:`\rho`), then ``certify``;
* ``float`` -- :class:`mpccert.margin.ThrustMargin` (vectorised extrema of
  :math:`\bar T`), then ``certify``;
* ``rigorous`` -- the same plus ``ThrustMargin.enclosure()`` (Arb ball
  arithmetic), then ``certify(..., rigorous=True)`` when ``certify`` has that
  argument, else the float ``certify``: the enclosure is timed on its own
  (``enclosure_s``) either way.

The reference (sympy differentiation and compilation) is built once per case
before timing and is not in the numbers; so is one warm-up certificate (the
first call imports the linear-algebra back ends).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import inspect
import json
import math
import os
import platform
import sys
import time
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

DEFAULT_DURATIONS = (25.0, 400.0, 3600.0)
TARGETS = {
    "float paper certificate compute <= 0.3 s": ("paper", "float", "total_cpu_s", 0.3),
    "float one-hour certificate compute <= 5 s": ("3600 s", "float", "total_cpu_s", 5.0),
    "rigorous paper enclosure compute <= 10 s": ("paper", "rigorous", "enclosure_cpu_s", 10.0),
}


# --------------------------------------------------------------------------- the old algorithm
def old_rho_k(margin: Any, samples_per_interval: int = 32, xtol: float = 1e-10) -> np.ndarray:
    """The previous algorithm for rho(j) (mpccert before issue 11), for comparison.

    Dense samples of rho per interval (endpoints included); every local minimum of the samples
    (non-strict, so a flat rho makes every sample one) refined by
    ``scipy.optimize.minimize_scalar(method="bounded")`` on the bracket of its two neighbours.
    """
    import scipy.optimize

    S, h = samples_per_interval, margin.h
    n = margin.steps + margin.horizon
    grid = h * (np.arange(n)[:, None] + np.linspace(0.0, 1.0, S)[None, :])
    values = margin.rho(grid.ravel()).reshape(grid.shape)
    idx = np.argmin(values, axis=1)
    rho_k = values[np.arange(n), idx].copy()
    padded = np.pad(values, ((0, 0), (1, 1)), constant_values=np.inf)
    local = (values <= padded[:, :-2]) & (values <= padded[:, 2:])

    def objective(s: float) -> float:
        return float(margin.rho(s)[0])

    for j, i in zip(*np.nonzero(local)):
        lo, hi = grid[j, max(i - 1, 0)], grid[j, min(i + 1, S - 1)]
        res = scipy.optimize.minimize_scalar(objective, bounds=(lo, hi), method="bounded", options={"xatol": xtol * h})
        if res.fun < rho_k[j]:
            rho_k[j] = float(res.fun)
    return rho_k


def _margin_with(margin: Any, rho_k: np.ndarray) -> Any:
    """A copy of ``margin`` whose rho_k is ``rho_k`` (to certify with the old algorithm's values)."""
    arr = np.array(rho_k, dtype=np.float64)
    arr.setflags(write=False)
    return margin._derived(arr, margin.argmin_times, time_invariant=False)  # ThrustMargin is immutable


# --------------------------------------------------------------------------- cases
@dataclass
class Case:
    name: str
    scenario: Any

    @property
    def duration(self) -> float:
        return float(self.scenario.values[""]["duration"])


def build_cases(durations: Sequence[float], hover: bool) -> list[Case]:
    from mpccert import paper_scenario

    paper = paper_scenario()
    cases = []
    for d in durations:
        if d == paper.values[""]["duration"]:
            cases.append(Case("paper", paper))
        else:
            cases.append(Case(f"{d:g} s", paper.updated({"duration": float(d)}, source=f"paper, {d:g} s")))
    if hover:
        cases.append(
            Case("hover", paper.updated({"reference.position": ["0", "0", "-10"], "reference.yaw": "0"}, source="hover"))
        )
    return cases


def _certify_args(s: Any) -> tuple[tuple[Any, ...], dict[str, Any]]:
    o, c = s.values["outer_loop"], s.values["certificate"]
    args = (s.model(), None, s.polytope(), o["Q"], o["R"], o["horizon"])
    kwargs = dict(
        Q_layout=o["Q_layout"], mc_method=c["mc_method"], kappa_fraction=c["kappa_fraction"],
        lu_factor=c["lu_factor"], theta_factor=c["theta_factor"],
    )
    return args, kwargs


def _timed(fn: Any) -> tuple[Any, float, float]:
    w, p = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - p


def run_case(case: Case, methods: Sequence[str], repeat: int, log: Any) -> list[dict[str, Any]]:
    from mpccert import ThrustMargin, certify

    s = case.scenario
    ref = s.reference()
    v, o = s.values["vehicle"], s.values["outer_loop"]
    (model, _, poly, Q, R, N), kw = _certify_args(s)
    has_rigorous = "rigorous" in inspect.signature(certify).parameters

    def new_margin() -> Any:
        return ThrustMargin(ref, v["T_max"], o["delta"], o["h"], duration=case.duration, horizon=o["horizon"])

    def cert(margin: Any, rigorous: bool = False) -> Any:
        extra = {"rigorous": True} if rigorous and has_rigorous else {}
        return certify(model, margin, poly, Q, R, N, **kw, **extra)

    rows = []
    float_rho = None
    old_rho = None
    for method in methods:
        best: dict[str, Any] | None = None
        for _ in range(repeat):
            row: dict[str, Any] = {"case": case.name, "duration_s": case.duration, "method": method}
            if method == "old":
                base = new_margin()  # only its rho(t) and bookkeeping are used
                rho, w, p = _timed(lambda: old_rho_k(base))
                margin = _margin_with(base, rho)
                old_rho = rho
            else:
                margin, w, p = _timed(new_margin)
                float_rho = np.asarray(margin.rho_k)
            row.update(margin_wall_s=w, margin_cpu_s=p)
            ew = ep = 0.0
            if method == "rigorous":
                enc, ew, ep = _timed(margin.enclosure)
                row.update(
                    evaluations=enc.evaluations, converged=int(np.sum(enc.converged)),
                    max_width=float(np.max(enc.upper - enc.lower)), rho_min_lower=float(np.min(enc.lower)),
                    rho_min_upper=float(np.min(enc.upper)),
                    float_inside=bool(np.all(enc.lower <= margin.rho_k + 1e-11) and np.all(margin.rho_k <= enc.upper + 1e-11)),
                )
            row.update(enclosure_wall_s=ew, enclosure_cpu_s=ep)
            c, cw, cp = _timed(lambda: cert(margin, rigorous=method == "rigorous"))
            row.update(
                certify_wall_s=cw, certify_cpu_s=cp,
                certify_rigorous=bool(method == "rigorous" and has_rigorous),
                total_wall_s=w + ew + cw, total_cpu_s=p + ep + cp,
                intervals=int(margin.rho_k.size), rho_min=float(np.min(margin.rho_k)),
                holds=bool(getattr(c, "holds", False)),
            )
            if best is None or row["total_wall_s"] < best["total_wall_s"]:
                best = row
        assert best is not None
        rows.append(best)
        if log:
            print(f"  {case.name:>8}  {method:<8}  {best['total_wall_s']:8.3f} s wall  {best['total_cpu_s']:8.3f} s cpu", file=log)
    if old_rho is not None and float_rho is not None:
        rel = float(np.max(np.abs(float_rho - old_rho) / np.abs(old_rho)))
        for r in rows:
            r["max_rel_vs_old"] = rel
            r["new_below_old"] = bool(np.all(float_rho <= old_rho + 1e-13 * np.abs(old_rho)))
    return rows


# --------------------------------------------------------------------------- output
COLUMNS = [
    ("case", "{:<8}"), ("method", "{:<8}"), ("intervals", "{:>9}"),
    ("margin_cpu_s", "{:>12.3f}"), ("enclosure_cpu_s", "{:>15.3f}"), ("certify_cpu_s", "{:>13.3f}"),
    ("total_cpu_s", "{:>11.3f}"), ("total_wall_s", "{:>12.3f}"), ("evaluations", "{:>11}"),
    ("converged", "{:>9}"), ("max_width", "{:>9.1e}"), ("max_rel_vs_old", "{:>14.1e}"),
]


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    widths = [max(len(name), 8) for name, _ in COLUMNS]
    lines = ["  ".join(name.rjust(w) for (name, _), w in zip(COLUMNS, widths))]
    lines.append("  ".join("-" * w for w in widths))
    for r in rows:
        cells = []
        for (name, fmt), w in zip(COLUMNS, widths):
            val = r.get(name)
            text = "-" if val is None or (isinstance(val, float) and math.isnan(val)) else fmt.format(val).strip()
            cells.append(text.rjust(w))
        lines.append("  ".join(cells))
    return "\n".join(lines)


def side_by_side(rows: Sequence[dict[str, Any]]) -> str:
    by = {(r["case"], r["method"]): r for r in rows}
    cases = list(dict.fromkeys(r["case"] for r in rows))
    lines = ["case      old_cpu_s  float_cpu_s  rigorous_cpu_s  old/float"]
    for c in cases:
        o, f, g = by.get((c, "old")), by.get((c, "float")), by.get((c, "rigorous"))
        cell = lambda r: f"{r['total_cpu_s']:.3f}" if r else "-"  # noqa: E731
        ratio = f"{o['total_cpu_s'] / f['total_cpu_s']:.1f}x" if o and f and f["total_cpu_s"] > 0 else "-"
        lines.append(f"{c:<8}  {cell(o):>9}  {cell(f):>11}  {cell(g):>14}  {ratio:>9}")
    return "\n".join(lines)


def targets(rows: Sequence[dict[str, Any]]) -> list[str]:
    by = {(r["case"], r["method"]): r for r in rows}
    out = []
    for text, (case, method, col, limit) in TARGETS.items():
        r = by.get((case, method))
        if r is None:
            continue
        out.append(f"  {'PASS' if r[col] <= limit else 'MISS'}  {text}: {r[col]:.3f} s")
    hover, paper = by.get(("hover", "float")), by.get(("paper", "float"))
    if hover and paper:
        ok = hover["margin_cpu_s"] <= paper["margin_cpu_s"]
        out.append(
            f"  {'PASS' if ok else 'MISS'}  hover margin no slower than the paper's: "
            f"{hover['margin_cpu_s']:.3f} s vs {paper['margin_cpu_s']:.3f} s"
        )
    return out


def environment() -> dict[str, Any]:
    import flint
    import scipy

    import mpccert

    return {
        "utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M"),
        "python": platform.python_version(), "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(), "numpy": np.__version__, "scipy": scipy.__version__,
        "python-flint": flint.__version__, "mpccert": mpccert.__version__,
        "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
    }


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--durations", default=",".join(f"{d:g}" for d in DEFAULT_DURATIONS),
                   help="comma-separated run lengths [s]; the paper's 25 is the bundled scenario (default 25,400,3600)")
    p.add_argument("--no-hover", action="store_true", help="skip the hover case")
    p.add_argument("--no-old", action="store_true", help="skip the old algorithm (about 9 s per 100 s of run)")
    p.add_argument("--no-rigorous", action="store_true", help="skip the enclosure")
    p.add_argument("--repeat", type=int, default=1, help="keep the fastest of R repetitions (default 1)")
    p.add_argument("--output", default="certify_speed.json", help="JSON file to write ('' for none)")
    p.add_argument("--json", action="store_true", help="print the JSON rows on stdout instead of the table")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    args = p.parse_args(argv)
    try:
        durations = [float(x) for x in args.durations.split(",") if x.strip()]
    except ValueError:
        p.error(f"--durations must be comma-separated numbers; got {args.durations!r}")
    if not durations or any(not (d > 0 and math.isfinite(d)) for d in durations):
        p.error(f"--durations must be positive; got {args.durations!r}")
    if args.repeat < 1:
        p.error(f"--repeat must be >= 1; got {args.repeat}")
    methods = [m for m, skip in (("old", args.no_old), ("float", False), ("rigorous", args.no_rigorous)) if not skip]
    log = None if args.quiet else sys.stderr

    cases = build_cases(durations, hover=not args.no_hover)
    for c in cases:
        c.scenario.reference()  # sympy work, not timed
    # warm-up: the first certificate imports the linear-algebra back ends
    cases[0].scenario.certify()
    rows: list[dict[str, Any]] = []
    for c in cases:
        rows += run_case(c, methods, args.repeat, log)
    env = environment()
    if args.output:
        with open(args.output, "w", encoding="utf-8") as fh:
            json.dump({"environment": env, "rows": rows}, fh, indent=1)
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    print(format_table(rows))
    print()
    print("Compute (process time) of the whole certificate, side by side:")
    print(side_by_side(rows))
    lines = targets(rows)
    if lines:
        print("\nTargets:")
        print("\n".join(lines))
    print(f"\n{env}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
