#!/usr/bin/env python3
r"""The price of the exact ball: MPC solve time per step, ball against polytopes, side by side.

Usage::

    python benchmarks/ball_speed.py [--json] [--sets cube,dodecahedron,icosahedron,geodesic-4,ball]
        [--states S] [--repeat R] [--factor F]  (about 2 minutes)

For the bundled paper scenario each set gets its certificate and a
``TrackingMPC(cert, backend="fast", screen=False)`` (every step by Clarabel,
so the constraint handling is what is timed).  Each set is timed at the first
``S`` states (default 30) of its *own* closed loop from the far initial error
(:func:`mpccert.study.study_initial_errors`, ``factor`` 3), where the
constraints are active (a state of one set's run can be inadmissible for
another: the cube's set is smaller than the dodecahedron's).  Each state is
solved ``R`` times (default 2) in interleaved order (set by set within a
state, so machine load hits every set alike), and a step's time is its
minimum over the repeats.  Columns:

* ``rows`` / ``cones`` -- two-sided linear rows / second-order cones per
  prediction step; ``conic rows`` -- rows of Clarabel's constraint matrix
  for the whole problem (dynamics, constraints, terminal cones);
* ``median ms``, ``p90 ms`` -- over the states; ``iters`` -- median
  interior-point iterations; ``not optimal`` -- states whose solve did not
  end optimal (the sat(Kx) fallback in a closed loop).

``sphere-fibonacci-362`` (360 rows per step) can be added with ``--sets``; on
the paper scenario Clarabel ends ``InsufficientProgress`` on it at
constrained states, several seconds each.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

DEFAULT_SETS = ("cube", "dodecahedron", "icosahedron", "geodesic-4", "ball")


def measure(sets=DEFAULT_SETS, *, states: int = 30, repeat: int = 2, factor: float = 3.0, quiet: bool = True):
    """Rows of the benchmark (dicts), one per set; see the module docstring."""
    import mpccert
    from mpccert.ball import constraint_set_by_name, is_ball
    from mpccert.certificate import certify
    from mpccert.mpc import TrackingMPC
    from mpccert.simulate import simulate_outer_loop
    from mpccert.study import study_initial_errors

    scenario = mpccert.paper_scenario()
    o = scenario.values["outer_loop"]
    model, margin, reference = scenario.model(), scenario.margin(), scenario.reference()

    def cert_for(name):
        return certify(model, margin, constraint_set_by_name(name), o["Q"], o["R"], o["horizon"], Q_layout=o["Q_layout"])

    x_far = list(study_initial_errors(reference, factor=factor).values())[1]
    mpcs, xs_of = {}, {}
    for name in sets:
        cert = cert_for(name)
        mpcs[name] = (cert, TrackingMPC(cert, screen=False))
        # the set's own closed loop: its states are admissible for it (a_d, eta in its rho(k) U)
        run = simulate_outer_loop(TrackingMPC(cert), reference, margin, x_far, controller=name, steps=states)
        xs_of[name] = run.x[:states]
        if not quiet:
            print(f"built {name}", file=sys.stderr)
    times = {name: np.full((states, repeat), np.inf) for name in sets}
    iters = {name: np.zeros(states, dtype=int) for name in sets}
    bad = {name: 0 for name in sets}
    for k in range(states):
        for r in range(repeat):
            for name in sets:
                t0 = time.perf_counter()
                step = mpcs[name][1].step(xs_of[name][k], k)
                times[name][k, r] = time.perf_counter() - t0
                if r == 0:
                    iters[name][k] = step.iterations
                    bad[name] += int(not step.optimal)
    rows = []
    for name in sets:
        cert, mpc = mpcs[name]
        U = cert.polytope
        t = times[name].min(axis=1) * 1e3
        rows.append({
            "set": name,
            "rows": int(U.rows_per_set),
            "cones": 3 if is_ball(U) else 0,
            "conic_rows": int(mpc._problem.A.shape[0]),
            "median_ms": float(np.median(t)),
            "p90_ms": float(np.percentile(t, 90)),
            "iterations": float(np.median(iters[name])),
            "not_optimal": int(bad[name]),
            "states": states,
        })
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sets", default=",".join(DEFAULT_SETS))
    p.add_argument("--states", type=int, default=30)
    p.add_argument("--repeat", type=int, default=2)
    p.add_argument("--factor", type=float, default=3.0)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    if args.states < 1 or args.repeat < 1:
        p.error("--states and --repeat must be >= 1")
    sets = tuple(s for s in args.sets.split(",") if s)
    rows = measure(sets, states=args.states, repeat=args.repeat, factor=args.factor, quiet=args.json)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"{'set':<22}{'rows':>6}{'cones':>6}{'conic rows':>11}{'median ms':>10}{'p90 ms':>8}{'iters':>6}{'not opt.':>9}")
    for r in rows:
        print(f"{r['set']:<22}{r['rows']:>6}{r['cones']:>6}{r['conic_rows']:>11}{r['median_ms']:>10.2f}"
              f"{r['p90_ms']:>8.2f}{r['iterations']:>6.0f}{r['not_optimal']:>9}")
    print(f"{rows[0]['states']} constrained states of the paper run (far start), every step by Clarabel "
          "(screen off), minimum of the repeats.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
