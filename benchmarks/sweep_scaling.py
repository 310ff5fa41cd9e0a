#!/usr/bin/env python3
r"""Throughput of ``mpccert sweep``: points per second, serial against 1 and 2 Dask workers, in one run.

Usage::

    python benchmarks/sweep_scaling.py [--json] [--cert-points N] [--cl-points N]
        [--workers 1,2] [--duration S] [--batch-size B]

Two kinds of point on the bundled paper scenario (its duration may be cut
with ``--duration`` to make a quick run):

* ``certificate`` -- the certificate only, over a grid of ``outer_loop.gamma``
  (the reference and the thrust margin do not depend on γ, so each worker
  builds them once and a point is the certificate proper);
* ``closed-loop`` -- the same grid, certificate plus the C-MPC outer-loop
  closed loop over the whole run.

For each engine (``serial``: in this process, no Dask; ``dask-N``: a
``LocalCluster`` of N worker processes, one thread each) the cluster is
started and every worker is warmed up (it evaluates one point outside the
timed set, so the reference's lambdified functions and the margin are built)
before the timed sweep; start-up is reported separately.

Columns: ``points_per_s``; ``speedup`` over serial; ``compute_s`` (sum of the
points' own wall times, as measured inside the workers); ``overhead`` =
(elapsed × workers − compute) / compute, the engine's cost per unit of
compute (scheduling, transfer, the results database), which the issue wants
≤ 5 % for closed-loop points.  On a loaded machine the points' own times
grow with contention and the speed-up falls below the core count; the
overhead column separates the engine's cost from that.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np


def _spec(kind: str, n: int, duration: float | None) -> Any:
    from mpccert import paper_scenario
    from mpccert.sweep import parse_sweep

    base = paper_scenario()
    if duration is not None:
        base = base.updated({"duration": duration})
    gammas = [float(g) for g in np.linspace(0.06, 0.12, n)]
    compute = {"certificate": True} if kind == "certificate" else {"certificate": True, "closed_loop": ["c-mpc"]}
    return parse_sweep({"base": "x", "axes": {"outer_loop.gamma": {"grid": gammas}}, "compute": compute},
                       base=base, source=f"bench-{kind}")


def _warm_point(spec: Any) -> Any:
    """A point of the same base outside the timed set (γ = 0.13)."""
    from mpccert.sweep import parse_sweep

    warm = parse_sweep({"base": "x", "axes": {"outer_loop.gamma": {"grid": [0.13]}},
                        "compute": spec.compute.to_dict()}, base=spec.base, source="warm-up")
    return warm.points()[0]


def _payload(p: Any) -> tuple[Any, ...]:
    return (p.index, p.params, p.point_id, p.changes, p.disturbance)


def _row(kind: str, engine: str, workers: int, res: Any, elapsed: float, startup: float) -> dict[str, Any]:
    compute = float(sum(r["wall_s"] for r in res.records))
    n = len(res.records)
    w = max(workers, 1)
    return {
        "kind": kind, "engine": engine, "workers": workers, "points": n, "elapsed_s": elapsed,
        "startup_s": startup, "points_per_s": n / elapsed, "compute_s": compute,
        "compute_per_point_ms": 1e3 * compute / n,
        "overhead": (elapsed * w - compute) / compute if compute > 0 else float("nan"),
        "errors": len(res.errors),
    }


def run(kind: str, n: int, workers_list: Sequence[int], duration: float | None, batch_size: int | None) -> list[dict[str, Any]]:
    from mpccert.sweep import _run_batch, run_sweep

    spec = _spec(kind, n, duration)
    base_dict = spec.base.to_dict()
    warm = _payload(_warm_point(spec))
    rows = []
    # serial: warm up this process, then time
    t0 = time.perf_counter()
    _run_batch(base_dict, spec.base.source, spec.compute.to_dict(), [warm])
    startup = time.perf_counter() - t0
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        res = run_sweep(spec, Path(tmp), engine="serial")
    rows.append(_row(kind, "serial", 0, res, time.perf_counter() - t0, startup))
    if workers_list:
        from distributed import Client, LocalCluster
    for nw in workers_list:
        t0 = time.perf_counter()
        import warnings

        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Port .* is already in use")
            cluster = LocalCluster(n_workers=nw, threads_per_worker=1, processes=True, host="127.0.0.1",
                                   dashboard_address=None, silence_logs=50)
        client = Client(cluster)
        try:
            client.wait_for_workers(nw)
            addrs = list(client.scheduler_info()["workers"])
            futs = [client.submit(_run_batch, base_dict, spec.base.source, spec.compute.to_dict(), [warm],
                                  workers=[a], pure=False, allow_other_workers=False) for a in addrs]
            client.gather(futs)
            startup = time.perf_counter() - t0
            t0 = time.perf_counter()
            with tempfile.TemporaryDirectory() as tmp:
                res = run_sweep(spec, Path(tmp), client=client, batch_size=batch_size)
            rows.append(_row(kind, f"dask-{nw}", nw, res, time.perf_counter() - t0, startup))
        finally:
            client.close()
            cluster.close()
    serial = rows[0]["points_per_s"]
    for r in rows:
        r["speedup"] = r["points_per_s"] / serial
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print a JSON list of rows")
    ap.add_argument("--cert-points", type=int, default=64, help="certificate-only points (default 64)")
    ap.add_argument("--cl-points", type=int, default=16, help="closed-loop points (default 16)")
    ap.add_argument("--workers", default="1,2", help="worker counts, comma-separated (default 1,2; 0: serial only)")
    ap.add_argument("--duration", type=float, help="cut the paper run to this many seconds (default: 25 s)")
    ap.add_argument("--batch-size", type=int, help="points per task (default: the sweep's own choice)")
    args = ap.parse_args(argv)
    try:
        workers = [int(w) for w in args.workers.split(",") if w.strip() and int(w) != 0]
    except ValueError:
        ap.error(f"--workers must be comma-separated integers; got {args.workers!r}")
    if (workers and min(workers) < 1) or args.cert_points < 0 or args.cl_points < 0:
        ap.error("--workers must be >= 1 (0: serial only) and the point counts >= 0")
    rows: list[dict[str, Any]] = []
    if args.cert_points:
        rows += run("certificate", args.cert_points, workers, args.duration, args.batch_size)
    if args.cl_points:
        rows += run("closed-loop", args.cl_points, workers, args.duration, args.batch_size)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"mpccert sweep scaling on {os.cpu_count()} cores (load average {os.getloadavg()[0]:.1f} at the end)")
    head = (f"{'kind':<12} {'engine':<8} {'points':>6} {'elapsed s':>9} {'points/s':>9} {'speedup':>7} "
            f"{'ms/point':>9} {'overhead':>8} {'startup s':>9}")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['kind']:<12} {r['engine']:<8} {r['points']:>6d} {r['elapsed_s']:>9.2f} {r['points_per_s']:>9.2f} "
              f"{r['speedup']:>7.2f} {r['compute_per_point_ms']:>9.1f} {r['overhead']:>8.1%} {r['startup_s']:>9.1f}")
    print("ms/point: a point's own compute (inside the worker); overhead: (elapsed x workers - compute) / compute.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
