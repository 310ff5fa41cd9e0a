"""The paper's numerical case study on the full nonlinear cascade.

Runs C-MPC, D-MPC and the Baseline MPC in the cascade (outer-loop MPC,
outer -> inner conversion, the attitude law of eq. (tau), the rigid body of
eq. (dynamics)) on the bundled paper scenario, prints our RMSE table next to
the paper's Table, and writes the figures (3-D path, position errors, a_d
against its bounds, attitude error, thrust) into a directory.

Usage::

    python examples/paper_case_study.py [OUT_DIR] [--duration S] [--start origin|reference]

``--start origin`` (default) starts at rest at the world origin, level, with
the reference heading; ``--start reference`` starts on the reference state
(p̄(0), v̄(0), R̄(0), ω̄(0)) with a position offset of (0.1, -0.1, 0.1) m.
The paper does not state its initial condition.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from mpccert.cascade import InitialCondition, cascade_summary, paper_table, plot_cascade, simulate_cascade
from mpccert.mpc import CONTROLLERS
from mpccert.quadrotor import RigidBodyState
from mpccert.scenario import paper_scenario

OFFSET = np.array([0.1, -0.1, 0.1])


def initial_condition(scenario, start: str) -> InitialCondition:
    """The initial condition named by ``--start``."""
    if start == "origin":
        return InitialCondition.from_scenario(scenario)
    ref, veh = scenario.reference(), scenario.vehicle()
    tr = ref.trajectory([0.0], veh)
    body = RigidBodyState(p=tr.position[0] + OFFSET, v=tr.velocity[0], R=tr.rotation[0], omega=tr.angular_velocity[0])
    return InitialCondition(body)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dir", nargs="?", default="out/case_study", help="directory for the figures")
    parser.add_argument("--duration", type=float, default=None, help="run length [s] (default: the scenario's 25 s)")
    parser.add_argument("--start", choices=["origin", "reference"], default="origin", help="initial condition")
    args = parser.parse_args(argv)

    scenario = paper_scenario()
    init = initial_condition(scenario, args.start)
    paper = paper_table()
    results = []
    for name in CONTROLLERS:
        r = simulate_cascade(scenario, controller=name, x_initial=init, duration=args.duration)
        results.append(r)

    print(f"scenario: {scenario.name}; full cascade; start: {args.start}; "
          f"duration {results[0].outer.t[-1]:g} s; RK4 dt = {results[0].dt * 1e3:g} ms (refined where R_des turns fast)")
    head = (f"{'controller':<10} | {'ours: rmse x':>12} {'y':>6} {'z':>6} {'comb.':>6} {'med. ms':>8} |"
            f" {'paper: rmse x':>13} {'y':>5} {'z':>5} {'comb.':>6} {'avg ms':>7}")
    print(head)
    print("-" * len(head))
    for r in results:
        s = cascade_summary(r)
        p = paper[r.controller]
        print(f"{r.controller:<10} | {s['rmse'][0]:>12.3f} {s['rmse'][1]:>6.3f} {s['rmse'][2]:>6.3f} "
              f"{s['rmse_combined']:>6.3f} {s['median_solve_ms']:>8.2f} |"
              f" {p['rmse'][0]:>13.2f} {p['rmse'][1]:>5.2f} {p['rmse'][2]:>5.2f} {p['rmse_combined']:>6.2f}"
              f" {p['avg_time_ms']:>7.2f}")
    print("ours: RMSE [m] of p_bar - p over the samples t_k; median MPC solve time (Python + Clarabel);")
    print("paper: Table (MATLAB + CasADi, i7-10750H).")
    print(f"{'controller':<10}   {'T min':>6} {'T max':>6} {'poly. m.':>9} {'ball m.':>8} {'fallb.':>6} "
          f"{'att. err. (last 1 s)':>20} {'RK4 steps':>9} {'wall s':>6}")
    for r in results:
        s = cascade_summary(r)
        print(f"{r.controller:<10}   {s['min_thrust']:>6.2f} {s['max_thrust']:>6.2f} {s['min_polytope_margin']:>9.2e} "
              f"{s['min_ball_margin']:>8.3f} {s['fallbacks']:>6d} {s['max_attitude_error_final']:>20.2e} "
              f"{s['rk4_steps']:>9d} {s['wall_s']:>6.2f}")
        failed = [c for c in r.checks() if not c.holds]
        for c in failed:
            print(f"  {r.controller}: FAIL {c.name}: {c.value:.6g} {c.relation} {c.bound:.6g} ({c.equation})")
    try:
        files = plot_cascade(results, Path(args.out_dir))
    except OSError as exc:
        print(f"cannot write figures to {args.out_dir!r}: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {len(files)} figures to {args.out_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
