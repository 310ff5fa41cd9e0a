r"""Centrally symmetric polytopes inscribed in the unit ball, the sets :math:`\mathscr U`.

A polytope is stored by its **facet rows** :math:`F \in \mathbb R^{p\times 3}`,
one row per pair of opposite facets, at unit circumradius:

.. math::

    \mathcal P = \{u \in \mathbb R^3 : |F u| \le 1\}\ \text{(componentwise)},
    \qquad \rho\,\mathcal P = \{u : |F u| \le \rho\}.

A row :math:`f` gives the pair of constraints :math:`|f^\top u| \le \rho`,
so the paper's dodecahedron (eq. TV dodecahydron) has the six rows
:math:`(\sqrt3/\Phi^2) e_m \pm (\sqrt3/\Phi) e_n`, :math:`(m, n) \in
\{(1,2),(2,3),(3,1)\}`, and the D-MPC cube has the three rows
:math:`\sqrt3\, e_i` (i.e. :math:`|u_i| \le \rho/\sqrt3`).

The first Remark after Theorem 3 allows any convex polyhedron inscribed in
the :math:`\rho(t)`-ball in place of the dodecahedron, with the saturation
cube taken as the largest cube inscribed in it.  This module therefore also
provides the octahedron, the icosahedron and polyhedral approximations of the
sphere (:func:`sphere_polytope`), their V-representation, volume and radii
(:class:`Polytope`), a constructor from points (:meth:`Polytope.from_vertices`),
rotations (:meth:`Polytope.rotated`) and the orientation that maximises the
inscribed axis-aligned cube (:func:`maximize_inscribed_cube`).

Every generator returns a polytope at unit circumradius; the
:class:`Polytope` constructor itself accepts rows of any scale (then
:attr:`Polytope.circumradius` tells the scale).

What lives where (every name below is importable from this module):

* here -- the named shapes: :func:`cube`, :func:`octahedron`,
  :func:`dodecahedron`, :func:`icosahedron`, :func:`sphere_polytope` (with
  its caps ``MAX_FACETS``, ``MAX_FIBONACCI_VERTICES``,
  ``MAX_GEODESIC_FREQUENCY``), :data:`GENERATORS`, :func:`polytope_by_name`
  and :data:`PHI`;
* :mod:`mpccert.polytope_core` -- the type :class:`Polytope` and its
  geometry, :data:`DEFAULT_MERGE_TOL`;
* :mod:`mpccert.inscribed` -- :func:`chebyshev_ball` (the largest ball) and
  :func:`maximize_inscribed_cube` / :class:`InscribedCube` (the largest
  cube over all orientations).
"""

from __future__ import annotations

import math
import re
from typing import Callable, Literal

import numpy as np
import numpy.typing as npt

from ._validation import as_positive_int
from .errors import InvalidParameterError
from .inscribed import (  # noqa: F401 - re-exported: these names lived here
    InscribedCube,
    _l1_gauge,
    _rotation_matrices,
    _rotvec_matrix,
    chebyshev_ball,
    maximize_inscribed_cube,
)
from .polytope_core import (  # noqa: F401 - re-exported: these names lived here
    DEFAULT_MERGE_TOL,
    Polytope,
    _canonical_sign,
    _cluster_means,
    _clusters,
    _sorted_rows,
)

__all__ = [
    "cube",
    "octahedron",
    "dodecahedron",
    "icosahedron",
    "sphere_polytope",
    "PHI",
    "polytope_by_name",
    "GENERATORS",
]

FloatArray = npt.NDArray[np.float64]

PHI = (1.0 + math.sqrt(5.0)) / 2.0
"""The golden ratio Φ = (1 + √5)/2."""


# ------------------------------------------------------------------ generators
def cube() -> Polytope:
    r"""The cube of the D-MPC: :math:`|u_i| \le \rho/\sqrt3` (rows :math:`\sqrt3 e_i`)."""
    return Polytope("cube", math.sqrt(3.0) * np.eye(3))


def octahedron() -> Polytope:
    r"""The regular octahedron :math:`|u_1| + |u_2| + |u_3| \le 1`, vertices :math:`\pm e_i`.

    Rows :math:`(1, \pm1, \pm1)` (8 facets).  In this orientation the
    inscribed axis-aligned cube has half-width :math:`1/3`; see
    :func:`maximize_inscribed_cube` for a better orientation.
    """
    rows = [(1.0, s1, s2) for s1 in (1.0, -1.0) for s2 in (1.0, -1.0)]
    return Polytope("octahedron", np.array(rows))


def dodecahedron() -> Polytope:
    r"""The regular dodecahedron of the C-MPC, in the paper's orientation (eq. TV dodecahydron).

    Rows, in the paper's order :math:`j = 1, \dots, 6`:
    :math:`(\sqrt3/\Phi^2) e_m + (-1)^{j+1}(\sqrt3/\Phi) e_n` with
    :math:`(m, n) = (1, 2)` for :math:`j \in \{1, 2\}`, :math:`(2, 3)` for
    :math:`j \in \{3, 4\}` and :math:`(3, 1)` for :math:`j \in \{5, 6\}`.
    """
    a, b = math.sqrt(3.0) / PHI**2, math.sqrt(3.0) / PHI
    rows = []
    for m, n in ((0, 1), (1, 2), (2, 0)):
        for sign in (1.0, -1.0):
            f = np.zeros(3)
            f[m] = a
            f[n] = sign * b
            rows.append(f)
    return Polytope("dodecahedron", np.array(rows))


def icosahedron() -> Polytope:
    r"""The regular icosahedron with vertices the cyclic permutations of :math:`(0, \pm1, \pm\Phi)/\sqrt{1+\Phi^2}`.

    Its 20 facet normals are the dodecahedron's vertex directions
    :math:`(\pm1, \pm1, \pm1)/\sqrt3` and the cyclic permutations of
    :math:`(\pm\Phi, \pm1/\Phi, 0)/\sqrt3`; the inradius is
    :math:`\Phi^2/\sqrt{3(1+\Phi^2)}`, so the 10 rows are
    :math:`s(1, \pm1, \pm1)` and the cyclic permutations of
    :math:`s(\Phi, \pm1/\Phi, 0)` with :math:`s = \sqrt{1+\Phi^2}/\Phi^2`.
    """
    s = math.sqrt(1.0 + PHI**2) / PHI**2
    rows = [(1.0, s1, s2) for s1 in (1.0, -1.0) for s2 in (1.0, -1.0)]
    for sign in (1.0, -1.0):
        a, b = PHI, sign / PHI
        rows += [(a, b, 0.0), (0.0, a, b), (b, 0.0, a)]
    return Polytope("icosahedron", s * np.array(rows))


def _icosahedron_vertices() -> FloatArray:
    pts = []
    for s1 in (1.0, -1.0):
        for s2 in (1.0, -1.0):
            pts += [(0.0, s1, s2 * PHI), (s1, s2 * PHI, 0.0), (s2 * PHI, 0.0, s1)]
    return np.array(pts) / math.sqrt(1.0 + PHI**2)


def _symmetrised(points: FloatArray, tol: float) -> FloatArray:
    """The points with one of each antipodal pair kept, followed by their exact negatives."""
    half = _canonical_sign(points, tol)
    half = _cluster_means(half, tol)
    return np.vstack([half, -half])


def _fibonacci_points(n_vertices: int) -> FloatArray:
    m = n_vertices // 2
    i = np.arange(m, dtype=np.float64)
    z = (i + 0.5) / m
    phi = i * math.pi * (3.0 - math.sqrt(5.0))  # golden angle
    r = np.sqrt(1.0 - z**2)
    half = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    return np.vstack([half, -half])


def _geodesic_points(frequency: int) -> FloatArray:
    from scipy.spatial import ConvexHull

    V = _icosahedron_vertices()
    faces = ConvexHull(V).simplices
    f = frequency
    bary = np.array([(f - i - j, i, j) for i in range(f + 1) for j in range(f + 1 - i)], dtype=np.float64) / f
    pts = np.concatenate([bary @ V[face] for face in faces])
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)
    return _symmetrised(pts, DEFAULT_MERGE_TOL)


MAX_FACETS = 720
"""Cap on the facets of a generated sphere polytope (:func:`sphere_polytope`): a larger one
costs minutes (its hull, and ``facets/2`` rows per prediction step in every MPC solve)
for a gain in volume of well under 1 %.  ``sphere-fibonacci-<n>`` has ``2n - 4`` facets
(so ``n <= 362``, the largest of the default trade-off table), ``geodesic-<f>`` has
``20 f^2`` (so ``f <= 6``)."""
MAX_FIBONACCI_VERTICES = (MAX_FACETS + 4) // 2
"""Largest ``n`` of ``sphere-fibonacci-<n>`` (``2n - 4 <= MAX_FACETS``)."""
MAX_GEODESIC_FREQUENCY = math.isqrt(MAX_FACETS // 20)
"""Largest ``f`` of ``geodesic-<f>`` (``20 f^2 <= MAX_FACETS``)."""


def sphere_polytope(n_vertices: int, *, method: Literal["fibonacci", "geodesic"] = "fibonacci") -> Polytope:
    r"""A centrally symmetric polytope with ``n_vertices`` vertices on the unit sphere.

    The convex hull of the points is taken with :meth:`Polytope.from_vertices`
    (coplanar hull triangles merged into one facet).

    Parameters
    ----------
    n_vertices : int
        Number of vertices.  ``"fibonacci"``: any even number >= 6.
        ``"geodesic"``: :math:`10f^2 + 2` for a frequency :math:`f \ge 1`
        (12, 42, 92, 162, 252, 362, ...).
    method : {"fibonacci", "geodesic"}, optional
        ``"fibonacci"`` (default): :math:`n/2` points of a Fibonacci lattice
        on the upper hemisphere, :math:`z_i = (i + 1/2)/(n/2)`,
        :math:`\varphi_i = i\,\pi(3-\sqrt5)` (the golden angle), and their
        antipodes.  The facets are irregular triangles.
        ``"geodesic"``: every face of the icosahedron (:func:`icosahedron`
        orientation) cut into :math:`f^2` triangles and the points projected
        onto the sphere; :math:`f = 1` is the icosahedron.

    Returns
    -------
    Polytope
        Named ``"sphere-fibonacci-<n>"`` or ``"geodesic-<f>"`` (the names
        :func:`polytope_by_name` understands).

    Raises
    ------
    InvalidParameterError
        For an odd or too small ``n_vertices``, a geodesic count that is not
        :math:`10f^2+2`, more than :data:`MAX_FACETS` facets
        (``n_vertices`` above :data:`MAX_FIBONACCI_VERTICES`, or a frequency
        above :data:`MAX_GEODESIC_FREQUENCY`), or an unknown ``method``.

    Examples
    --------
    >>> P = sphere_polytope(42, method="geodesic")
    >>> P.name, P.vertices.shape[0], P.facets
    ('geodesic-2', 42, 80)
    >>> bool(np.allclose(np.linalg.norm(P.vertices, axis=1), 1.0))
    True
    """
    n = as_positive_int("n_vertices", n_vertices)
    if method == "fibonacci":
        if n > MAX_FIBONACCI_VERTICES:
            raise InvalidParameterError(
                f"n_vertices = {_short_int(n)} is too large for method='fibonacci': it would have {_short_int(2 * n - 4)} "
                f"facets, the cap is {MAX_FACETS} (n_vertices <= {MAX_FIBONACCI_VERTICES}). "
                f"Use at most {MAX_FIBONACCI_VERTICES} (e.g. 42 or 92)."
            )
        if n < 6 or n % 2:
            raise InvalidParameterError(
                f"n_vertices must be even and >= 6 for method='fibonacci' (the points come in antipodal "
                f"pairs); got {n}. Use {max(6, n + n % 2)}."
            )
        return Polytope.from_vertices(f"sphere-fibonacci-{n}", _fibonacci_points(n))
    if method == "geodesic":
        if n > 10 * MAX_GEODESIC_FREQUENCY**2 + 2:
            raise InvalidParameterError(
                f"n_vertices = {_short_int(n)} is too large for method='geodesic': the cap is {MAX_FACETS} facets, "
                f"i.e. frequency f <= {MAX_GEODESIC_FREQUENCY} ({10 * MAX_GEODESIC_FREQUENCY**2 + 2} vertices). "
                f"Use at most {10 * MAX_GEODESIC_FREQUENCY**2 + 2} vertices."
            )
        f = round(math.sqrt(max(n - 2, 0) / 10.0))
        if f < 1 or 10 * f * f + 2 != n:
            lo = max(1, math.floor(math.sqrt(max(n - 2, 0) / 10.0)))
            nearest = f"{10 * lo * lo + 2} (f = {lo})"
            if lo + 1 <= MAX_GEODESIC_FREQUENCY:
                nearest += f" or {10 * (lo + 1) ** 2 + 2} (f = {lo + 1})"
            raise InvalidParameterError(
                f"n_vertices must be 10 f^2 + 2 (f = 1, 2, ...) for method='geodesic'; got {n}. "
                f"Nearest: {nearest}."
            )
        return Polytope.from_vertices(f"geodesic-{f}", _geodesic_points(f))
    raise InvalidParameterError(f"method must be 'fibonacci' or 'geodesic'; got {method!r}.")


GENERATORS: dict[str, Callable[[], Polytope]] = {
    "cube": cube,
    "octahedron": octahedron,
    "dodecahedron": dodecahedron,
    "icosahedron": icosahedron,
}
"""Polytope generators by scenario name (the fixed shapes).

:func:`polytope_by_name` also understands the families
``"sphere-fibonacci-<n>"`` and ``"geodesic-<f>"`` (:func:`sphere_polytope`).
"""

_FAMILIES = {
    re.compile(r"sphere-fibonacci-([0-9]+)"): (lambda k: sphere_polytope(k, method="fibonacci"), MAX_FIBONACCI_VERTICES),
    re.compile(r"geodesic-([0-9]+)"): (lambda k: sphere_polytope(10 * k * k + 2, method="geodesic"), MAX_GEODESIC_FREQUENCY),
}


def _short_int(k: int) -> str:
    """An integer for a message: in full up to 20 digits, else its digit count."""
    text = str(k) if k.bit_length() < 64 else ""
    return text if text and len(text) <= 20 else f"<a {len(str(k)) if k.bit_length() < 10000 else 'huge'}-digit number>"


def polytope_by_name(name: str) -> Polytope:
    """The polytope a scenario names; raises with the list of known names.

    Parameters
    ----------
    name : str
        A key of :data:`GENERATORS`, ``"sphere-fibonacci-<n>"`` (even
        ``6 <= n <= MAX_FIBONACCI_VERTICES`` vertices) or ``"geodesic-<f>"``
        (frequency ``1 <= f <= MAX_GEODESIC_FREQUENCY``, :math:`10f^2+2`
        vertices); at most :data:`MAX_FACETS` facets.

    Raises
    ------
    InvalidParameterError
        For an unknown name or a family member above the cap (the message
        gives the largest accepted one).
    """
    if not isinstance(name, str):
        raise InvalidParameterError(f"polytope must be a name (a string); got {type(name).__name__}.")
    if name in GENERATORS:
        return GENERATORS[name]()
    for pattern, (build, largest) in _FAMILIES.items():
        match = pattern.fullmatch(name)
        if match:
            digits = match.group(1)
            if len(digits) > 9 or int(digits) > largest:
                shown = digits if len(digits) <= 20 else f"<a {len(digits)}-digit number>"
                family = name[: len(name) - len(digits)]
                raise InvalidParameterError(
                    f"polytope {family}{shown} is above the cap of {MAX_FACETS} facets; the largest accepted is "
                    f"'{family}{largest}'. Use that or a smaller one."
                )
            k = int(digits)
            if k < 1:
                break
            return build(k)
    shown = name if len(name) <= 80 else name[:77] + "..."
    raise InvalidParameterError(
        f"polytope must be one of {sorted(GENERATORS)}, 'sphere-fibonacci-<n>' (n even, 6 <= n <= "
        f"{MAX_FIBONACCI_VERTICES}) or 'geodesic-<f>' (1 <= f <= {MAX_GEODESIC_FREQUENCY}); got {shown!r}."
    )
