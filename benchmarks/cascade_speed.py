"""Wall time of full-cascade runs on the paper scenario.

Prints, per controller: the set-up time (certificate and MPC compilation),
the wall time of the run (MPC solves, set-points, RK4 integration), the
median and mean MPC solve time, the number of RK4 steps and of refined
sampling intervals, and the time per RK4 step outside the MPC.

Usage::

    python benchmarks/cascade_speed.py [--duration S] [--controller NAME|all] [--substeps M] [--repeat R]

Target (issue 5): a 25 s C-MPC cascade run in at most 10 s on 2 cores.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np

from mpccert.cascade import InitialCondition, run_cascade
from mpccert.mpc import CONTROLLERS, TrackingMPC
from mpccert.scenario import controller_certificate
from mpccert.scenario import paper_scenario


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=25.0)
    parser.add_argument("--controller", choices=[*CONTROLLERS, "all"], default="all")
    parser.add_argument("--substeps", type=int, default=25)
    parser.add_argument("--repeat", type=int, default=1, help="runs per controller (the best is reported)")
    args = parser.parse_args(argv)

    scenario = paper_scenario()
    t0 = time.perf_counter()
    reference, margin, vehicle = scenario.reference(), scenario.margin(), scenario.vehicle()
    init = InitialCondition.from_scenario(scenario)
    common = time.perf_counter() - t0
    steps = round(args.duration / scenario["outer_loop.h"])
    names = list(CONTROLLERS) if args.controller == "all" else [args.controller]
    print(f"python {platform.python_version()}, {platform.machine()}, cpu_count={os.cpu_count()}, "
          f"affinity={len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else '?'}")
    print(f"paper scenario, {args.duration:g} s = {steps} MPC steps, base RK4 step h/{args.substeps}; "
          f"reference + margin set-up {common:.2f} s (once)")
    head = (f"{'controller':<10} {'setup s':>8} {'run s':>7} {'MPC s':>6} {'med. ms':>8} {'mean ms':>8} "
            f"{'RK4 steps':>9} {'refined':>7} {'us/step':>8} {'target':>7}")
    print(head)
    print("-" * len(head))
    for name in names:
        t1 = time.perf_counter()
        mpc = TrackingMPC(controller_certificate(scenario, name))
        setup = time.perf_counter() - t1
        best = None
        for _ in range(max(1, args.repeat)):
            r = run_cascade(mpc, reference, margin, vehicle, init, steps=steps, substeps=args.substeps,
                            controller=name)
            if best is None or r.wall_s < best.wall_s:
                best = r
        assert best is not None
        mpc_s = float(np.sum(best.solve_s))
        per_step = (best.wall_s - mpc_s) / best.rk4_steps * 1e6
        ok = "ok" if best.wall_s <= 10.0 * args.duration / 25.0 else "MISSED"
        print(f"{name:<10} {setup:>8.2f} {best.wall_s:>7.2f} {mpc_s:>6.2f} {best.median_solve_ms:>8.2f} "
              f"{np.mean(best.solve_s) * 1e3:>8.2f} {best.rk4_steps:>9d} {best.refined_intervals:>7d} "
              f"{per_step:>8.1f} {ok:>7}")
    print("run s: wall time of run_cascade (MPC solves + set-points + integration); MPC s: sum of solve times;")
    print("us/step: (run - MPC) per RK4 step (4 vector-field evaluations + projection onto SO(3)).")
    return 0


if __name__ == "__main__":
    sys.exit(main())
