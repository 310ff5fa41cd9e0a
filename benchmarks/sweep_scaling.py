#!/usr/bin/env python3
r"""Throughput of ``mpccert sweep``: points per second, serial against 1 and 2 Dask workers, in one run.

Usage::

    python benchmarks/sweep_scaling.py [--json] [--cert-points N] [--cl-points N]
        [--workers 1,2] [--duration S] [--batch-size B] [--repeat R]
        [--no-independent] [--native-blas] [--profile]

Two kinds of point on the bundled paper scenario (its duration may be cut
with ``--duration`` to make a quick run):

* ``certificate`` -- the certificate only, over a grid of ``outer_loop.gamma``
  (the reference and the thrust margin do not depend on γ, so each worker
  builds them once and a point is the certificate proper);
* ``closed-loop`` -- the same grid, certificate plus the C-MPC outer-loop
  closed loop over the whole run.

For each engine (``serial``: a fresh Python process, no Dask, as
``mpccert sweep --serial``; ``dask-N``: a ``LocalCluster`` of N worker
processes, one thread each; ``indep-N``: N fresh serial processes with 1/N
of the points each, started together -- the machine's ceiling, which no
engine can beat) every process is warmed up (it evaluates one point outside
the timed set, so the reference's lambdified functions and the margin are
built) before the timed sweep; start-up is reported separately.  The order
is serial, then (dask-N..., indep-N..., serial) for each of ``--repeat``
rounds; a round's speed-ups are over the geometric mean of the serial runs
before and after it, because the machine's speed drifts.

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
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

# Like for like: the serial baseline runs with one BLAS/OpenMP thread, as every worker of the sweep's
# LocalCluster does (mpccert.sweep_engine.WORKER_ENV, checked in main()); --native-blas keeps the
# library's default threads here (a serial run may then use the second core inside BLAS calls).
_ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
if __name__ == "__main__" and "--native-blas" not in sys.argv[1:]:
    for _k, _v in _ONE_THREAD.items():
        os.environ[_k] = _v

import numpy as np  # noqa: E402  (after the BLAS environment is set)


def _spec(kind: str, n: int, duration: float | None, part: tuple[int, int] = (0, 1)) -> Any:
    """The benchmark's sweep: ``n`` values of γ; ``part = (k, w)`` keeps every w-th from the k-th."""
    from mpccert import paper_scenario
    from mpccert.sweeps import parse_sweep

    base = paper_scenario()
    if duration is not None:
        base = base.updated({"duration": duration})
    gammas = [float(g) for g in np.linspace(0.06, 0.12, n)][part[0] :: part[1]]
    compute = {"certificate": True} if kind == "certificate" else {"certificate": True, "closed_loop": ["c-mpc"]}
    return parse_sweep({"base": "x", "axes": {"outer_loop.gamma": {"grid": gammas}}, "compute": compute},
                       base=base, source=f"bench-{kind}")


def _warm_point(spec: Any) -> Any:
    """A point of the same base outside the timed set (γ = 0.13)."""
    from mpccert.sweeps import parse_sweep

    warm = parse_sweep({"base": "x", "axes": {"outer_loop.gamma": {"grid": [0.13]}},
                        "compute": spec.compute.to_dict()}, base=spec.base, source="warm-up")
    return warm.points()[0]


def _payload(p: Any) -> tuple[Any, ...]:
    return (p.index, p.params, p.point_id, p.changes, p.disturbance)


def _pid_cpu() -> tuple[int, float]:
    return os.getpid(), time.process_time()


def _cluster_cpu(client: Any) -> dict[str, float]:
    """CPU time [s] so far of every process of a sweep, by role: this one, the workers, and any other.

    A LocalCluster runs its scheduler and its nannies inside this process, so
    the processes are told apart by pid: ``client`` is this process
    (client, and for a LocalCluster also scheduler and nannies), ``workers``
    the worker processes, ``other`` a scheduler or nannies elsewhere.
    """
    me, mine = _pid_cpu()
    out = {"client": mine, "workers": 0.0, "other": 0.0}
    if client is not None:
        # os.getpid and time.process_time travel by reference (importable everywhere), not this
        # script's own functions, which a worker cannot import when the script is loaded as a module
        def pairs(**kw: Any) -> list[tuple[int, float]]:
            pids, cpus = client.run(os.getpid, **kw), client.run(time.process_time, **kw)
            return [(pids[a], cpus[a]) for a in pids]

        seen = {me}
        for pid, cpu in pairs():
            if pid not in seen:
                seen.add(pid)
                out["workers"] += cpu
        sched = (client.run_on_scheduler(os.getpid), client.run_on_scheduler(time.process_time))
        for pid, cpu in [sched, *pairs(nanny=True)]:
            if pid not in seen:
                seen.add(pid)
                out["other"] += cpu
    return out


def _row(kind: str, engine: str, workers: int, res: Any, elapsed: float, startup: float,
         cpu0: dict[str, float], cpu1: dict[str, float]) -> dict[str, Any]:
    compute = float(sum(r["wall_s"] for r in res.records))
    compute_cpu = float(sum(r["cpu_s"] for r in res.records))
    n = len(res.records)
    w = max(workers, 1)
    cpu = {k: cpu1[k] - cpu0[k] for k in cpu0}
    total_cpu = sum(cpu.values())
    in_worker = cpu["workers"] if workers else cpu["client"]
    return {
        "kind": kind, "engine": engine, "workers": workers, "points": n, "elapsed_s": elapsed,
        "startup_s": startup, "points_per_s": n / elapsed, "compute_s": compute,
        "compute_per_point_ms": 1e3 * compute / n,
        "overhead": (elapsed * w - compute) / compute if compute > 0 else float("nan"),
        # CPU time: the points' own thread CPU, the CPU of the process that ran them, and of every process
        "point_cpu_ms": 1e3 * compute_cpu / n,
        "process_cpu_ms": 1e3 * in_worker / n,
        "total_cpu_ms": 1e3 * total_cpu / n,
        "cpu_overhead": (total_cpu - compute_cpu) / compute_cpu if compute_cpu > 0 else float("nan"),
        "cpu_by_process_s": cpu,
        "errors": len(res.errors),
    }


def _serial_in_fresh_process(kind: str, n: int, duration: float | None) -> dict[str, Any]:
    """``_time_serial`` in a new Python process, as ``mpccert sweep --serial`` runs.

    A serial run inside this long-lived process, which by then holds the
    Dask client's state and every earlier run's objects, cost 5-20 % more
    CPU per point than the same run in a fresh process (1.37-1.54 s against
    1.14-1.55 s in a one-worker cluster); the baseline is the fresh process.
    It inherits this process's environment (one BLAS thread unless
    ``--native-blas``).
    """
    import subprocess

    argv = [sys.executable, str(Path(__file__).resolve()), "--serial-row", kind, str(n),
            "" if duration is None else repr(duration)]
    proc = subprocess.run(argv, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"the serial run failed (exit {proc.returncode}): {proc.stderr.strip()[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _serial_row(kind: str, n: int, duration: float | None, part: tuple[int, int] = (0, 1),
                start_at: float | None = None) -> dict[str, Any]:
    spec = _spec(kind, n, duration, part)
    return _time_serial(kind, spec, _payload(_warm_point(spec)), start_at)


def _independent(kind: str, n: int, duration: float | None, w: int) -> dict[str, Any]:
    """The machine's ceiling: ``w`` independent serial processes, each with 1/w of the points, at once.

    No engine can beat this on the machine: it has no scheduler, no client,
    no communication, only the cores.  Each process warms up, then waits for
    a common start time (``time.time()``, 15 s ahead), so the runs overlap;
    the elapsed time is the slowest process's.  On the project's VM the two
    vCPUs are not equally fast (a pure-Python loop pinned with ``taskset``
    took 3.0-3.4 s on CPU 0 and 3.7-4.2 s on CPU 1), which this row shows
    and a serial baseline does not.
    """
    import subprocess

    start_at = time.time() + 15.0
    procs = [subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--serial-row", kind, str(n),
                               "" if duration is None else repr(duration), f"{k}/{w}", repr(start_at)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for k in range(w)]
    rows = []
    for pr in procs:
        out, err = pr.communicate()
        if pr.returncode != 0:
            raise RuntimeError(f"an independent serial run failed (exit {pr.returncode}): {err.strip()[-2000:]}")
        rows.append(json.loads(out.strip().splitlines()[-1]))
    late = max(r["late_s"] for r in rows)
    elapsed = max(r["elapsed_s"] + r["late_s"] for r in rows)
    pts = sum(r["points"] for r in rows)
    compute = sum(r["compute_s"] for r in rows)
    cpu = sum(r["total_cpu_ms"] * r["points"] for r in rows) / pts
    point_cpu = sum(r["point_cpu_ms"] * r["points"] for r in rows) / pts
    return {
        "kind": kind, "engine": f"indep-{w}", "workers": w, "points": pts, "elapsed_s": elapsed,
        "startup_s": max(r["startup_s"] for r in rows), "points_per_s": pts / elapsed, "compute_s": compute,
        "compute_per_point_ms": 1e3 * compute / pts, "overhead": (elapsed * w - compute) / compute,
        "point_cpu_ms": point_cpu, "process_cpu_ms": cpu, "total_cpu_ms": cpu,
        "cpu_overhead": (cpu - point_cpu) / point_cpu, "cpu_by_process_s": {}, "errors": sum(r["errors"] for r in rows),
        "late_s": late,
    }


def _time_serial(kind: str, spec: Any, warm: tuple[Any, ...], start_at: float | None = None) -> dict[str, Any]:
    from mpccert.sweep_engine import _run_batch, run_sweep

    base_dict = spec.base.to_dict()
    t0 = time.perf_counter()
    _run_batch(base_dict, spec.base.source, spec.compute.to_dict(), [warm])
    startup = time.perf_counter() - t0
    late = 0.0
    if start_at is not None:  # an independent run: start with the others
        wait = start_at - time.time()
        if wait > 0:
            time.sleep(wait)
        else:
            late = -wait
    cpu0 = _cluster_cpu(None)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        res = run_sweep(spec, Path(tmp), engine="serial")
    el = time.perf_counter() - t0
    return {**_row(kind, "serial", 0, res, el, startup, cpu0, _cluster_cpu(None)), "late_s": late}


def _time_dask(kind: str, spec: Any, warm: tuple[Any, ...], nw: int, batch_size: int | None,
               profile: bool) -> dict[str, Any]:
    from distributed import Client

    from mpccert.sweep_engine import _run_batch, local_cluster, run_sweep

    base_dict = spec.base.to_dict()
    t0 = time.perf_counter()
    cluster = local_cluster(nw, profile=profile)
    client = Client(cluster)
    try:
        client.wait_for_workers(nw)
        addrs = list(client.scheduler_info()["workers"])
        futs = [client.submit(_run_batch, base_dict, spec.base.source, spec.compute.to_dict(), [warm],
                              workers=[a], pure=False, allow_other_workers=False) for a in addrs]
        client.gather(futs)
        startup = time.perf_counter() - t0
        cpu0 = _cluster_cpu(client)
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            res = run_sweep(spec, Path(tmp), client=client, batch_size=batch_size)
        el = time.perf_counter() - t0
        return _row(kind, f"dask-{nw}", nw, res, el, startup, cpu0, _cluster_cpu(client))
    finally:
        client.close()
        cluster.close()


def run(kind: str, n: int, workers_list: Sequence[int], duration: float | None, batch_size: int | None,
        profile: bool = False, repeat: int = 1, independent: bool = True) -> list[dict[str, Any]]:
    """Rows of one kind of point: ``repeat`` rounds, each bracketed by serial runs.

    The order is serial, (dask-N ..., indep-N ..., serial) x repeat: every round's runs
    lie between two serial runs, and their speed-up is taken over the geometric
    mean of those two.  The project's VM drifts by 10-25 % within minutes (a
    serial point took 1.01 s in one round and 1.57 s two rounds later); a ratio
    against a baseline measured on one side only carries that drift.
    """
    spec = _spec(kind, n, duration)
    warm = _payload(_warm_point(spec))
    rows = []
    before = _serial_in_fresh_process(kind, n, duration)
    before["round"] = 0
    rows.append(before)
    for rnd in range(1, repeat + 1):
        dask = [_time_dask(kind, spec, warm, nw, batch_size, profile) for nw in workers_list]
        if independent:
            dask += [_independent(kind, n, duration, nw) for nw in workers_list if nw > 1]
        after = _serial_in_fresh_process(kind, n, duration)
        ref_pps = math.sqrt(before["points_per_s"] * after["points_per_s"])
        ref_cpu = math.sqrt(before["total_cpu_ms"] * after["total_cpu_ms"])
        for r in dask:
            r["round"] = rnd
            r["speedup"] = r["points_per_s"] / ref_pps
            # what the CPU figures project for an otherwise idle machine with at least `workers` cores:
            # the serial point's CPU against this engine's CPU per point (every process) spread over its workers
            r["projected_speedup"] = r["workers"] * ref_cpu / r["total_cpu_ms"]
        after["round"] = rnd
        for r in dask:  # the Dask engine against the machine's ceiling, same round
            ceiling = [c for c in dask if c["engine"] == f"indep-{r['workers']}"]
            r["of_ceiling"] = r["points_per_s"] / ceiling[0]["points_per_s"] if ceiling else None
        rows += dask + [after]
        before = after
    for r in rows:
        if r["engine"] == "serial":
            r["speedup"] = r["projected_speedup"] = 1.0
    return rows


def summary(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per kind and engine over the rounds: median speed-up, its range, median CPU overhead."""
    out = []
    for key in dict.fromkeys((r["kind"], r["engine"]) for r in rows):
        rs = [r for r in rows if (r["kind"], r["engine"]) == key]
        sp = [r["speedup"] for r in rs]
        out.append({"kind": key[0], "engine": key[1], "rounds": len(rs), "speedup_median": statistics.median(sp),
                    "speedup_min": min(sp), "speedup_max": max(sp),
                    "overhead_median": statistics.median(r["overhead"] for r in rs),
                    "cpu_overhead_median": statistics.median(r["cpu_overhead"] for r in rs),
                    "points_per_s_median": statistics.median(r["points_per_s"] for r in rs),
                    "of_ceiling_median": (statistics.median(r["of_ceiling"] for r in rs)
                                          if all(r.get("of_ceiling") is not None for r in rs) else None)})
    return out


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--serial-row"]:  # a child of _serial_in_fresh_process or _independent: one row as JSON
        kind, n, duration = argv[1], int(argv[2]), (float(argv[3]) if argv[3] else None)
        k, w = (int(v) for v in argv[4].split("/")) if len(argv) > 4 else (0, 1)
        start_at = float(argv[5]) if len(argv) > 5 else None
        print(json.dumps(_serial_row(kind, n, duration, (k, w), start_at)))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print a JSON list of rows")
    ap.add_argument("--cert-points", type=int, default=64, help="certificate-only points (default 64)")
    ap.add_argument("--cl-points", type=int, default=16, help="closed-loop points (default 16)")
    ap.add_argument("--workers", default="1,2", help="worker counts, comma-separated (default 1,2; 0: serial only)")
    ap.add_argument("--duration", type=float, help="cut the paper run to this many seconds (default: 25 s)")
    ap.add_argument("--batch-size", type=int, help="points per task (default: the sweep's own choice)")
    ap.add_argument("--profile", action="store_true",
                    help="keep Dask's statistical profiler on in the workers (the sweep turns it off)")
    ap.add_argument("--repeat", type=int, default=3,
                    help="rounds of the worker counts, each between two serial runs (default 3)")
    ap.add_argument("--no-independent", action="store_true",
                    help="skip the indep-N rows (N independent serial processes at once: the machine's ceiling)")
    ap.add_argument("--native-blas", action="store_true",
                    help="serial baseline with the BLAS library's default threads (default: one, as the workers)")
    args = ap.parse_args(argv)
    from mpccert.sweep_engine import WORKER_ENV

    if WORKER_ENV != _ONE_THREAD:  # keep the baseline's environment the workers' own
        raise SystemExit(f"sweep_scaling: WORKER_ENV changed to {WORKER_ENV}; update _ONE_THREAD to match")
    if args.repeat < 1:
        ap.error(f"--repeat must be >= 1; got {args.repeat}")
    try:
        workers = [int(w) for w in args.workers.split(",") if w.strip() and int(w) != 0]
    except ValueError:
        ap.error(f"--workers must be comma-separated integers; got {args.workers!r}")
    if (workers and min(workers) < 1) or args.cert_points < 0 or args.cl_points < 0:
        ap.error("--workers must be >= 1 (0: serial only) and the point counts >= 0")
    rows: list[dict[str, Any]] = []
    if args.cert_points:
        rows += run("certificate", args.cert_points, workers, args.duration, args.batch_size, args.profile,
                    args.repeat, not args.no_independent)
    if args.cl_points:
        rows += run("closed-loop", args.cl_points, workers, args.duration, args.batch_size, args.profile,
                    args.repeat, not args.no_independent)
    summ = summary(rows)
    if args.json:
        print(json.dumps({"rounds": rows, "summary": summ}, indent=2))
        return 0
    print(f"mpccert sweep scaling on {os.cpu_count()} cores (load average {os.getloadavg()[0]:.1f} at the end; "
          f"worker profiler {'on' if args.profile else 'off'}; serial BLAS threads: "
          f"{'library default' if args.native_blas else 'one, as the workers'}; {args.repeat} round(s))")
    head = (f"{'kind':<12} {'engine':<8} {'rnd':>3} {'points':>6} {'elapsed s':>9} {'points/s':>9} {'speedup':>7} "
            f"{'ms/point':>9} {'overhead':>8} | {'cpu ms/pt':>9} {'proc cpu':>9} {'all cpu':>9} {'cpu ovh':>7} "
            f"{'proj.':>5} | {'startup s':>9}")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['kind']:<12} {r['engine']:<8} {r['round']:>3d} {r['points']:>6d} {r['elapsed_s']:>9.2f} {r['points_per_s']:>9.2f} "
              f"{r['speedup']:>7.2f} {r['compute_per_point_ms']:>9.1f} {r['overhead']:>8.1%} | "
              f"{r['point_cpu_ms']:>9.1f} {r['process_cpu_ms']:>9.1f} {r['total_cpu_ms']:>9.1f} "
              f"{r['cpu_overhead']:>7.1%} {r['projected_speedup']:>5.2f} | {r['startup_s']:>9.1f}")
    print("wall: ms/point = a point's own wall time (inside the worker); overhead = (elapsed x workers - compute) / compute.")
    print("CPU (load-insensitive): cpu ms/pt = the point's thread CPU; proc cpu = CPU per point of the process(es) "
          "that ran the points;")
    print("  all cpu = CPU per point of every process (client, scheduler, workers, nannies); cpu ovh = (all - points) / "
          "points (issue 14: <= 5 %);")
    print("  proj. = workers x serial all-cpu / this all-cpu: the speed-up these CPU costs allow on an idle machine.")
    print()
    print("Over the rounds (speed-up over the geometric mean of the serial runs just before and after; issue 14:"
          " dask-2 closed loop >= 1.7x, cpu ovh <= 5 %):")
    print(f"{'kind':<12} {'engine':<8} {'rounds':>6} {'speedup med':>11} {'[min, max]':>14} {'points/s med':>12} "
          f"{'overhead med':>12} {'cpu ovh med':>11} {'of indep med':>12}")
    for r in summ:
        ceil = "" if r["of_ceiling_median"] is None else format(r["of_ceiling_median"], ".1%")
        print(f"{r['kind']:<12} {r['engine']:<8} {r['rounds']:>6d} {r['speedup_median']:>11.2f} "
              f"{'[' + format(r['speedup_min'], '.2f') + ', ' + format(r['speedup_max'], '.2f') + ']':>14} "
              f"{r['points_per_s_median']:>12.2f} {r['overhead_median']:>12.1%} {r['cpu_overhead_median']:>11.1%} "
              f"{ceil:>12}")
    print("indep-N: N independent serial processes, 1/N of the points each, started together: no engine can do better"
          " on this machine;")
    print("  of indep = this engine's points/s over indep-N's in the same round.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
