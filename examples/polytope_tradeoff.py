"""A polytope trade-off study for the paper scenario, with the exact ball as its limit row.

Which set should replace the dodecahedron? For each candidate the first table
gives the computational cost (two-sided rows or second-order cones per
prediction step), how well it approximates the ball ‖a_d‖ ≤ ρ (inradius,
volume fraction), and what the stability certificate gets (u_max = ρ* ×
inscribed-cube half-width). The ball itself (``"ball"``: three second-order
cones per step, no approximation) closes the table. The closed loop of each
candidate then shows what the approximation buys in tracking and what it
costs in solve time, from rest at the origin and from a start three times
farther and faster, where the constraints are active longer.

Run: python examples/polytope_tradeoff.py [OUT_DIR] [--cascade]
"""

from __future__ import annotations

import sys

import mpccert
from mpccert.ball import constraint_set_by_name
from mpccert.study import DEFAULT_STUDY_SETS, closed_loop_tradeoff, polytope_tradeoff, write_plots

CANDIDATES = ("cube", "octahedron", "dodecahedron", "icosahedron", "sphere-fibonacci-32", "geodesic-2",
              "geodesic-4", "ball")


def main(out_dir: str | None = None, *, cascade: bool = False) -> list[tuple[str, float, float]]:
    """Print both tables; return ``(name, combined RMSE from rest [m], median solve ms)`` per candidate."""
    scenario = mpccert.paper_scenario()
    sets = [constraint_set_by_name(name) for name in CANDIDATES]
    table = polytope_tradeoff(sets, scenario=scenario)
    print(f"{'set':<22}{'rows':>5}{'cones':>6}{'inradius':>9}{'vol. frac.':>11}{'cube c':>8}{'u_max':>8}")
    for row in table:
        print(f"{row.name:<22}{row.rows:>5}{row.cones:>6}{row.inradius:>9.4f}{row.volume_fraction:>11.4f}"
              f"{row.cube_halfwidth:>8.4f}{row.u_max:>8.4f}")
    print()
    loops = [False, True] if cascade else [False]
    results: list[tuple[str, float, float]] = []
    for in_cascade in loops:
        # the cascade (about 30 s of compute per run) with the study's five sets, the outer loop with all
        rows = closed_loop_tradeoff(scenario, DEFAULT_STUDY_SETS if in_cascade else CANDIDATES, cascade=in_cascade)
        print(f"{'set':<22}{'start':<10}{'loop':<8}{'comb. RMSE':>11}{'vs dodec.':>10}{'median ms':>10}"
              f"{'constr. ms':>11}{'constr.':>8}{'fallb.':>7}{'checks':>7}")
        dodec = {r.initial: r.rmse_combined for r in rows if r.name == "dodecahedron"}
        for r in rows:
            rel = (r.rmse_combined / dodec[r.initial] - 1.0) * 100.0 if r.initial in dodec else float("nan")
            print(f"{r.name:<22}{r.initial:<10}{r.loop:<8}{r.rmse_combined:>11.4f}{rel:>+9.2f}%{r.median_ms:>10.2f}"
                  f"{r.constrained_median_ms:>11.1f}{r.constrained_steps:>8}{r.fallbacks:>7}"
                  f"{'ok' if r.checks_hold else 'FAIL':>7}")
            if not in_cascade and r.initial == "rest":
                results.append((r.name, r.rmse_combined, r.median_ms))
        print()
    if out_dir:
        write_plots(out_dir, table, sets)
        print(f"figures written to {out_dir}")
    return results


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(args[0] if args else None, cascade="--cascade" in sys.argv[1:])
