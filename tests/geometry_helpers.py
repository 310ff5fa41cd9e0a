"""Geometry helpers shared by the polytope and constraint tests (independent of the library's own code)."""

from __future__ import annotations

import itertools
import math

import numpy as np
from hypothesis import strategies as st


def brute_force_vertices(rows: np.ndarray) -> np.ndarray:
    """Vertices of {u : |rows u| <= 1}: intersections of 3 facet planes that are feasible."""
    planes = np.vstack([rows, -rows])
    found: list[np.ndarray] = []
    for i, j, k in itertools.combinations(range(planes.shape[0]), 3):
        A = planes[[i, j, k]]
        if abs(np.linalg.det(A)) < 1e-9:
            continue
        v = np.linalg.solve(A, np.ones(3))
        if np.max(np.abs(rows @ v)) <= 1.0 + 1e-9 and not any(np.allclose(v, w, atol=1e-9) for w in found):
            found.append(v)
    return np.array(found)


def same_point_sets(a: np.ndarray, b: np.ndarray, atol: float = 1e-9) -> bool:
    """Whether two arrays of points hold the same points, in any order."""
    if a.shape != b.shape:
        return False
    used = np.zeros(len(b), dtype=bool)
    for v in a:
        d = np.max(np.abs(b - v), axis=1)
        d[used] = np.inf
        i = int(np.argmin(d))
        if d[i] > atol:
            return False
        used[i] = True
    return True


def unit(theta: float, phi: float) -> np.ndarray:
    """The unit vector of spherical angles (theta, phi)."""
    return np.array([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)])


directions = st.tuples(st.floats(0.0, math.pi), st.floats(0.0, 2.0 * math.pi)).map(lambda a: unit(*a))
"""Unit directions in R^3."""
