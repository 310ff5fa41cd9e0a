"""A custom trajectory whose certificate fails the h/γ condition, and how to repair it.

The circle of the paper flown faster (4.4 rad/s instead of 4) brings the
reference thrust close to T_max, so ρ(t) is small and changes quickly. With a
smoother filter (γ = 0.2 s) the h/γ condition of Theorem 2 fails; a grid over
(h, γ) shows which pairs repair it, and the repaired design is certified.

Run: python examples/repair_hgamma.py
"""

from __future__ import annotations

import numpy as np

import mpccert
from mpccert.layout import per_axis_to_block
from mpccert.polytope import dodecahedron

DRAG = (0.26, 0.28, 0.42)
Q = per_axis_to_block(np.diag([100, 1, 1, 1, 100, 1, 1, 1, 80, 1, 1, 1]))
R = np.diag([0.01, 0.01, 0.1])
T_MAX, DELTA, DURATION, N = 45.21, 1.0, 10.0, 20


def certify(reference: mpccert.FlatReference, h: float, gamma: float) -> mpccert.Certificate:
    model = mpccert.OuterLoopModel(drag=DRAG, gamma=gamma, h=h)
    margin = mpccert.ThrustMargin(reference, T_MAX, DELTA, h, duration=DURATION, horizon=N)
    return mpccert.certify(model, margin, dodecahedron(), Q, R, N)


def main() -> tuple[mpccert.Certificate, mpccert.Certificate]:
    reference = mpccert.FlatReference(["2*cos(4.4*t)", "2*sin(4.4*t)", "-10 + 2*sin(2*t)"], "0.2*t", drag=DRAG)

    failing = certify(reference, h=0.05, gamma=0.2)
    hg = failing.hgamma
    print("h = 0.05 s, gamma = 0.2 s:", "holds" if failing.holds else "FAILS")
    print(f"  min_k rho(k+1)/rho(k) = {hg.min_ratio:.4f} at k = {hg.worst_k} (t = {hg.worst_k * 0.05:.2f} s)"
          f" < bound e^(-h/gamma)(1 + h/gamma) = {hg.bound:.4f}; rho* = {failing.rho_star:.3f}")

    grid = mpccert.hgamma_grid(
        reference, T_max=T_MAX, delta=DELTA, duration=DURATION, horizon=N,
        h_values=[0.02, 0.025, 0.05, 0.1], gamma_values=[0.02, 0.05, 0.1, 0.15, 0.2, 0.3],
    )
    print("\nmargin of the h/gamma condition (> 0 holds):")
    print("   h \\ gamma " + "".join(f"{g:>8.3f}" for g in grid.gamma))
    for i, h in enumerate(grid.h):
        print(f"  {h:>9.3f} " + "".join(f"{m:>8.4f}" for m in grid.margin[i]))
    gamma_fix = grid.largest_gamma(0.05)
    print(f"\nlargest gamma on the grid that holds at h = 0.05 s: {gamma_fix}")

    repaired = certify(reference, h=0.05, gamma=gamma_fix)
    print(f"h = 0.05 s, gamma = {gamma_fix} s:", "holds" if repaired.holds else "FAILS",
          f"(h/gamma margin {repaired.hgamma.margin:.4f}, rho* = {repaired.rho_star:.3f}, u_max = {repaired.u_max:.3f})")
    return failing, repaired


if __name__ == "__main__":
    main()
