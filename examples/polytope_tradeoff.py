"""A polytope trade-off study for the paper scenario.

Which polytope should replace the dodecahedron? For each candidate the table
gives the computational cost (two-sided rows per prediction step), how well it
approximates the ball ‖a_d‖ ≤ ρ (inradius, volume fraction), and what the
stability certificate gets (u_max = ρ* × inscribed-cube half-width). The
closed loop of each candidate then shows what the approximation buys in
tracking.

Run: python examples/polytope_tradeoff.py [OUT_DIR]
"""

from __future__ import annotations

import sys

import mpccert
from mpccert.mpc import TrackingMPC
from mpccert.simulate import initial_error_at_rest, simulate_outer_loop
from mpccert.study import polytope_tradeoff, write_plots

CANDIDATES = ("cube", "octahedron", "dodecahedron", "icosahedron", "sphere-fibonacci-32", "geodesic-2")


def main(out_dir: str | None = None) -> list[tuple[str, float, float]]:
    scenario = mpccert.paper_scenario()
    polytopes = [mpccert.polytope_by_name(name) for name in CANDIDATES]
    table = polytope_tradeoff(polytopes, scenario=scenario)
    print(f"{'polytope':<22}{'rows':>5}{'vol. frac.':>11}{'cube c':>8}{'u_max':>8}{'comb. RMSE':>12}{'median ms':>10}")
    x0 = initial_error_at_rest(scenario.reference())
    results = []
    for poly, row in zip(polytopes, table):
        o = scenario.values["outer_loop"]
        cert = mpccert.certify(scenario.model(), scenario.margin(), poly, o["Q"], o["R"], o["horizon"],
                               Q_layout=o["Q_layout"])
        run = simulate_outer_loop(TrackingMPC(cert), scenario.reference(), scenario.margin(), x0, controller=poly.name)
        results.append((poly.name, run.rmse_combined, float(run.solve_s.mean() * 1e3)))
        print(f"{row.name:<22}{row.rows:>5}{row.volume_fraction:>11.3f}{row.cube_halfwidth:>8.3f}{row.u_max:>8.3f}"
              f"{run.rmse_combined:>12.3f}{results[-1][2]:>10.2f}")
    if out_dir:
        write_plots(out_dir, table, polytopes)
        print(f"figures written to {out_dir}")
    return results


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
