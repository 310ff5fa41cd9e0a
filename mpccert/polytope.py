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
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Callable, Literal

import numpy as np
import numpy.typing as npt

from ._validation import as_float_array, as_positive_int, as_scalar
from .errors import DimensionError, InvalidParameterError

__all__ = [
    "Polytope",
    "InscribedCube",
    "cube",
    "octahedron",
    "dodecahedron",
    "icosahedron",
    "sphere_polytope",
    "maximize_inscribed_cube",
    "PHI",
    "polytope_by_name",
    "GENERATORS",
    "DEFAULT_MERGE_TOL",
    "chebyshev_ball",
]

FloatArray = npt.NDArray[np.float64]

PHI = (1.0 + math.sqrt(5.0)) / 2.0
"""The golden ratio Φ = (1 + √5)/2."""

DEFAULT_MERGE_TOL = 1e-9
"""Relative tolerance below which two hull planes (or two vertices) are one.

Qhull triangulates a polygonal facet into triangles whose plane equations
agree to round-off (about 1e-15); distinct facets of the polytopes built
here differ by far more than 1e-9.
"""


def _clusters(points: FloatArray, tol: float) -> npt.NDArray[np.intp]:
    """Label points that are within ``tol`` (max-norm, chained) of each other."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n = points.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.intp)
    pairs = cKDTree(points).query_pairs(tol, p=np.inf, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return labels


def _cluster_means(points: FloatArray, tol: float) -> FloatArray:
    """One representative (the mean) per cluster of ``points``, in order of first appearance."""
    labels = _clusters(points, tol)
    _, first = np.unique(labels, return_index=True)
    order = labels[np.sort(first)]
    return np.array([points[labels == lab].mean(axis=0) for lab in order])


def _canonical_sign(rows: FloatArray, tol: float) -> FloatArray:
    """Flip each row so that its first entry larger than ``tol`` in magnitude is positive."""
    out = rows.copy()
    for i, f in enumerate(out):
        lead = f[np.abs(f) > tol]
        if lead.size and lead[0] < 0:
            out[i] = -f
    return out + 0.0  # no negative zeros


def _sorted_rows(rows: FloatArray) -> FloatArray:
    """Rows in a reproducible order (lexicographic on rounded entries, descending)."""
    key = np.round(rows, 9)
    order = np.lexsort((-key[:, 2], -key[:, 1], -key[:, 0]))
    return rows[order]


@dataclass(frozen=True, eq=False)
class Polytope:
    r"""A centrally symmetric polytope :math:`\{u : |Fu| \le 1\}` at unit circumradius.

    Parameters
    ----------
    name : str
        A label ("dodecahedron", "cube", ...).
    rows : (p, 3) array_like
        Facet rows :math:`F`, one per pair of opposite facets.  Any scale is
        accepted (the generators of this module produce unit circumradius,
        :meth:`scaled_to_unit_circumradius` rescales); only the shape,
        finiteness and rank 3 (boundedness) are checked here.  A row that is
        redundant (its plane does not touch the polytope) is allowed; then
        :attr:`facets` over-counts.

    Attributes
    ----------
    rows : (p, 3) ndarray, read-only
    cube_halfwidth : float
        Half-width :math:`c` of the largest axis-aligned cube
        :math:`[-c, c]^3` inside the polytope:
        :math:`c = 1/\max_j \|f_j\|_1` (the cube's worst vertex for row
        :math:`f_j` gives :math:`|f_j^\top v| = c\|f_j\|_1`).  This is the
        factor that turns :math:`\rho^*` into :math:`u_{\max}` (Theorem 3:
        the saturation is componentwise, so the cube is axis-aligned).

    Notes
    -----
    :attr:`vertices`, :attr:`circumradius`, :attr:`volume` and
    :attr:`volume_fraction` need a convex hull (Qhull) and are computed on
    first use, then cached.

    Examples
    --------
    >>> P = octahedron()
    >>> P.vertices.shape, round(P.circumradius, 12), round(P.volume, 12)
    ((6, 3), 1.0, 1.333333333333)
    >>> bool(np.all(np.isclose(np.abs(P.vertices @ P.rows.T).max(axis=1), 1.0)))
    True
    """

    name: str
    rows: FloatArray
    cube_halfwidth: float = field(init=False)

    def __post_init__(self) -> None:
        rows = as_float_array("rows", self.rows)
        if rows.ndim != 2 or rows.shape[1] != 3 or rows.shape[0] < 3:
            raise DimensionError(f"rows: expected shape (p, 3) with p >= 3 but found {rows.shape}.")
        if np.linalg.matrix_rank(rows) < 3:
            raise InvalidParameterError(
                "rows must span R^3, otherwise the polytope is unbounded; "
                f"the {rows.shape[0]} rows given have rank {np.linalg.matrix_rank(rows)}."
            )
        rows = rows.copy()
        rows.setflags(write=False)
        object.__setattr__(self, "rows", rows)
        object.__setattr__(self, "cube_halfwidth", 1.0 / float(np.max(np.sum(np.abs(rows), axis=1))))

    # ------------------------------------------------------------ counting
    @property
    def facets(self) -> int:
        """Number of facets, twice the number of rows."""
        return 2 * self.rows.shape[0]

    @property
    def rows_per_set(self) -> int:
        """Number of two-sided linear constraints one set :math:`\\rho\\mathcal P` adds."""
        return self.rows.shape[0]

    # ---------------------------------------------------------- membership
    def contains(self, u: Any, rho: float = 1.0, *, tol: float = 1e-12) -> npt.NDArray[np.bool_]:
        r"""Whether each ``u`` lies in :math:`\rho\mathcal P`, up to ``tol * rho``.

        Parameters
        ----------
        u : (3,) or (n, 3) array_like
        rho : float, optional
            Circumradius, > 0.
        tol : float, optional
            Relative slack, default 1e-12.

        Returns
        -------
        bool or (n,) bool ndarray
        """
        u = as_float_array("u", u)
        if u.shape[-1:] != (3,):
            raise DimensionError(f"u: expected shape (3,) or (n, 3) but found {u.shape}.")
        rho = as_scalar("rho", rho, positive=True)
        return np.max(np.abs(u @ self.rows.T), axis=-1) <= rho * (1.0 + tol)

    def gauge(self, u: Any) -> FloatArray:
        r"""The gauge :math:`\max_j |f_j^\top u|`: ``u`` lies in :math:`\rho\mathcal P` iff it is ``<= rho``."""
        u = as_float_array("u", u)
        return np.max(np.abs(u @ self.rows.T), axis=-1)

    # ---------------------------------------------------- V-representation
    @cached_property
    def vertices(self) -> FloatArray:
        r"""The vertices (V-representation), computed from the facet rows.

        The vertices of :math:`\{u : Fu \le 1, -Fu \le 1\}` are the points
        where at least three facet planes meet; they are obtained with
        :class:`scipy.spatial.HalfspaceIntersection` (interior point 0) and
        the copies Qhull reports for a vertex shared by more than three
        facets (e.g. the octahedron's) are merged
        (:data:`DEFAULT_MERGE_TOL`, relative to the size of the polytope).

        Returns
        -------
        (n_v, 3) ndarray, read-only
            Sorted lexicographically (descending).
        """
        from scipy.spatial import HalfspaceIntersection

        F = self.rows
        halfspaces = np.vstack([np.hstack([F, -np.ones((len(F), 1))]), np.hstack([-F, -np.ones((len(F), 1))])])
        pts = HalfspaceIntersection(halfspaces, np.zeros(3)).intersections
        scale = float(np.max(np.linalg.norm(pts, axis=1)))
        V = _cluster_means(pts, DEFAULT_MERGE_TOL * scale)
        V = _sorted_rows(V)
        V.setflags(write=False)
        return V

    @cached_property
    def circumradius(self) -> float:
        r"""Radius of the smallest ball about 0 containing the polytope, :math:`\max_v \|v\|_2`.

        1 for every generator of this module (up to round-off).
        """
        return float(np.max(np.linalg.norm(self.vertices, axis=1)))

    @property
    def inradius(self) -> float:
        r"""Radius of the largest ball inside the polytope, :math:`1/\max_j \|f_j\|_2`.

        The ball about 0 of radius :math:`r` lies in the polytope iff
        :math:`r\|f_j\|_2 \le 1` for every row; by central symmetry and
        convexity no ball about another centre is larger.
        """
        return 1.0 / float(np.max(np.linalg.norm(self.rows, axis=1)))

    @cached_property
    def volume(self) -> float:
        """Volume of the polytope (convex hull of :attr:`vertices`; exact up to round-off)."""
        from scipy.spatial import ConvexHull

        return float(ConvexHull(self.vertices).volume)

    @property
    def volume_fraction(self) -> float:
        r"""Volume relative to the circumscribed ball, :math:`\mathrm{vol}(\mathcal P)/(\tfrac43\pi R^3)`.

        :math:`R` is :attr:`circumradius` (1 for the generators), so the
        fraction does not depend on the scale; it tends to 1 as the polytope
        approaches the ball :math:`\mathcal A_o` of eq. (TV cons coupled).
        """
        return self.volume / (4.0 * math.pi / 3.0 * self.circumradius**3)

    # ------------------------------------------------------ transformations
    def rotated(self, Rmat: Any, *, name: str | None = None, tol: float = 1e-9) -> "Polytope":
        r"""The rotated polytope :math:`R\mathcal P = \{Ru : u \in \mathcal P\}`.

        :math:`Ru \in R\mathcal P \iff |F u| \le 1 \iff |F R^\top (Ru)| \le 1`,
        so the rows become :math:`F R^\top` (row :math:`f_j \mapsto R f_j`).

        Parameters
        ----------
        Rmat : (3, 3) array_like
            A rotation: :math:`R^\top R = I` and :math:`\det R = +1`.
        name : str, optional
            Label of the result; default ``"<name>-rotated"``.
        tol : float, optional
            Largest admissible entry of :math:`|R^\top R - I|` and of
            :math:`|\det R - 1|`; default 1e-9.

        Returns
        -------
        Polytope

        Raises
        ------
        DimensionError
            If ``Rmat`` is not 3×3.
        InvalidParameterError
            If ``Rmat`` is not orthogonal or is a reflection.

        Examples
        --------
        >>> Rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        >>> P = octahedron()
        >>> u = np.array([0.2, 0.1, 0.3])
        >>> bool(np.isclose(P.rotated(Rz).gauge(Rz @ u), P.gauge(u)))
        True
        """
        R = as_float_array("Rmat", Rmat, (3, 3))
        tol = as_scalar("tol", tol, positive=True)
        dev = float(np.max(np.abs(R.T @ R - np.eye(3))))
        if dev > tol:
            raise InvalidParameterError(
                f"Rmat must be orthogonal; max |Rmat^T Rmat - I| = {dev:.3g} > tol = {tol:g}. "
                "Build it with scipy.spatial.transform.Rotation(...).as_matrix() or orthonormalise it "
                "(e.g. the Q factor of np.linalg.qr)."
            )
        det = float(np.linalg.det(R))
        if abs(det - 1.0) > tol:
            raise InvalidParameterError(
                f"Rmat must be a rotation (det = +1); got det(Rmat) = {det:.6g}. For a centrally "
                "symmetric polytope the reflection Rmat and the rotation -Rmat give the same set: pass -Rmat."
            )
        return Polytope(self.name + "-rotated" if name is None else name, self.rows @ R.T)

    def scaled_to_unit_circumradius(self, *, name: str | None = None) -> "Polytope":
        r"""The same shape scaled to circumradius 1: :math:`\mathcal P/R` has rows :math:`R\,F`."""
        return Polytope(self.name if name is None else name, self.rows * self.circumradius)

    @classmethod
    def from_vertices(cls, name: str, points: Any, *, tol: float = DEFAULT_MERGE_TOL) -> "Polytope":
        r"""The polytope :math:`\mathrm{conv}(\text{points})`, rescaled to unit circumradius.

        The convex hull's facets (coplanar hull triangles merged into one
        facet) must come in opposite pairs, normal :math:`\pm n` at the same
        offset :math:`d > 0`; each pair gives the row :math:`n/d`, so that
        :math:`|f^\top u| \le 1` is the pair of facets.  The rows are then
        multiplied by :math:`\max_i\|\text{points}_i\|` (the circumradius of
        the hull), so the result has circumradius 1.

        Parameters
        ----------
        name : str
        points : (n, 3) array_like
            At least 6 points whose hull is full-dimensional and centrally
            symmetric about the origin (e.g. a point set closed under
            :math:`x \mapsto -x`).  Interior points are ignored.
        tol : float, optional
            Relative tolerance (:data:`DEFAULT_MERGE_TOL`) to merge coplanar
            hull triangles and to match a facet with its opposite.

        Returns
        -------
        Polytope
            Rows sorted reproducibly, each with its first non-zero entry positive.

        Raises
        ------
        DimensionError
            If ``points`` is not (n, 3).
        InvalidParameterError
            If the hull is flat, does not contain the origin in its interior,
            or is not centrally symmetric (the message names a facet without
            an opposite).

        Examples
        --------
        >>> P = Polytope.from_vertices("box", [[s1, s2, s3] for s1 in (-1, 1) for s2 in (-2, 2) for s3 in (-3, 3)])
        >>> np.round(P.rows / np.sqrt(14.0), 12).tolist()  # half-widths (1, 2, 3)/sqrt(14)
        [[1.0, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.333333333333]]
        """
        from scipy.spatial import ConvexHull, QhullError, cKDTree

        pts = as_float_array("points", points)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 6:
            raise DimensionError(
                f"points: expected shape (n, 3) with n >= 6 (a centrally symmetric solid) but found {pts.shape}."
            )
        tol = as_scalar("tol", tol, positive=True)
        scale = float(np.max(np.linalg.norm(pts, axis=1)))
        if not scale > 0:
            raise InvalidParameterError("points are all zero; give the vertices of a solid about the origin.")
        try:
            hull = ConvexHull(pts / scale)
        except QhullError as exc:
            raise InvalidParameterError(
                f"points ({pts.shape[0]} of them) do not span a solid: their convex hull is flat "
                "(Qhull failed). Give points that are not coplanar."
            ) from exc
        normals, offsets = hull.equations[:, :3], -hull.equations[:, 3]
        if np.min(offsets) <= tol:
            k = int(np.argmin(offsets))
            raise InvalidParameterError(
                f"the origin is not inside the convex hull of points (facet with normal "
                f"{np.round(normals[k], 6).tolist()} passes at distance {offsets[k] * scale:.3g}); "
                "a centrally symmetric set about 0 is needed."
            )
        planes = _cluster_means(np.hstack([normals, offsets[:, None]]), tol)
        planes[:, :3] /= np.linalg.norm(planes[:, :3], axis=1, keepdims=True)
        mirror = np.hstack([-planes[:, :3], planes[:, 3:]])
        dist, partner = cKDTree(planes).query(mirror, p=np.inf)
        unmatched = np.flatnonzero(dist > 10.0 * tol)
        if unmatched.size:
            k = int(unmatched[0])
            raise InvalidParameterError(
                f"points do not form a centrally symmetric polytope: the facet with normal "
                f"{np.round(planes[k, :3], 6).tolist()} at offset {planes[k, 3] * scale:.6g} has no opposite "
                f"facet (normal {np.round(-planes[k, :3], 6).tolist()}, same offset); {unmatched.size} of "
                f"{len(planes)} facets are unmatched. Add the antipode -x of every point x."
            )
        keep = np.arange(len(planes)) < partner  # one of each pair
        F = planes[keep, :3] / planes[keep, 3:]
        # circumradius of the hull of pts/scale is 1 (its farthest point has norm 1)
        F = _sorted_rows(_canonical_sign(F, tol))
        return cls(name, F)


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


# ------------------------------------------------------- the largest ball
def chebyshev_ball(
    F: Any, lower: Any, upper: Any, *, cap: float
) -> tuple[FloatArray, float]:
    r"""Centre and radius of the largest Euclidean ball in :math:`\{u : l \le Fu \le h\}`.

    The linear program (HiGHS)

    .. math::

        \max_{c,\,r \le \text{cap}} r \quad\text{s.t.}\quad
        f_j^\top c + r\|f_j\| \le h_j,\qquad -f_j^\top c + r\|f_j\| \le -l_j,

    whose optimum is the Chebyshev radius: :math:`r \ge 0` is the radius of
    the largest ball inside the set, and :math:`r < 0` means the set is
    empty (:math:`-r` measures how far).  The LP is always feasible
    (:math:`r \to -\infty`) and bounded (:math:`r \le` ``cap``).  It is the
    one implementation behind Theorem 2's margin (:mod:`mpccert.claims`) and
    the input-set strategy (:mod:`mpccert.strategies`).

    Parameters
    ----------
    F : (m, 3) array_like
        Rows :math:`f_j`.
    lower, upper : (m,) array_like
        :math:`l`, :math:`h`.
    cap : float
        Upper bound of :math:`r` (positive), e.g. ten times the set's scale.

    Returns
    -------
    center : (3,) ndarray
    radius : float

    Raises
    ------
    SolverError
        If HiGHS does not return an optimum (not expected: see above).
    """
    from scipy.optimize import linprog

    from .errors import SolverError

    F = np.asarray(F, dtype=np.float64)
    cap = as_scalar("cap", cap, positive=True, fix="cap bounds the radius; pass e.g. 10 * max(rho).")
    norms = np.linalg.norm(F, axis=1)
    A_ub = np.vstack([np.hstack([F, norms[:, None]]), np.hstack([-F, norms[:, None]])])
    b_ub = np.concatenate([np.asarray(upper, dtype=np.float64), -np.asarray(lower, dtype=np.float64)])
    res = linprog(
        c=[0.0] * F.shape[1] + [-1.0], A_ub=A_ub, b_ub=b_ub,
        bounds=[(None, None)] * F.shape[1] + [(None, cap)], method="highs",
    )
    if res.status != 0:  # pragma: no cover - feasible (r -> -inf) and bounded (r <= cap)
        raise SolverError(f"the largest-ball LP failed: {res.message}")
    return np.asarray(res.x[:-1]), float(res.x[-1])


# ------------------------------------------------------- the inscribed cube
@dataclass(frozen=True, eq=False)
class InscribedCube:
    r"""The orientation of a polytope that maximises its inscribed axis-aligned cube.

    Built by :func:`maximize_inscribed_cube`.

    Attributes
    ----------
    polytope : Polytope
        The rotated polytope :math:`R\mathcal P` (rows :math:`F R^\top`).
    original : Polytope
        The polytope as given.
    rotation : (3, 3) ndarray, read-only
        :math:`R`.
    halfwidth : float
        :math:`c(R) = 1/\max_j \|R f_j\|_1`, the cube half-width of
        :attr:`polytope`.
    original_halfwidth : float
        :math:`c(I)`.
    bound : float
        :math:`\min(r_{\mathrm{in}}, R_{\mathrm{circ}}/\sqrt3)`: no rotation
        can do better (the cube's corners lie in the circumscribed ball; its
        inscribed ball lies in the polytope).
    method : str
    evaluations : int
        Number of rotations at which :math:`c` was evaluated.
    """

    polytope: Polytope
    original: Polytope
    rotation: FloatArray
    halfwidth: float
    original_halfwidth: float
    bound: float
    method: str
    evaluations: int

    def verify(self, *, tol: float = 1e-9, strict: bool = False) -> tuple[Any, ...]:
        r"""Recompute :math:`c` from the rotation and the original rows, and check the bound.

        The same contract as :meth:`mpccert.certificate.Certificate.verify`:
        the recomputed checks (:class:`~mpccert.certificate.Check`) are
        returned, and ``strict=True`` raises on the first that fails.  Select
        them by :attr:`~mpccert.certificate.Check.key`:

        ``rotation``
            :math:`R` is a rotation: :math:`\max(|R^\top R - I|, |\det R - 1|) \le` ``tol``.
        ``rows``
            The rows of :attr:`polytope` equal :math:`F R^\top`, relative to
            :math:`\max|F R^\top|`, to ``tol``.
        ``halfwidth``
            :attr:`halfwidth` equals :math:`1/\max_j\|Rf_j\|_1`, relative, to ``tol``.
        ``bound``
            :attr:`halfwidth` :math:`\le` :attr:`bound` (allowance ``tol`` relative).

        Parameters
        ----------
        tol : float, optional
            Relative allowance of every check, default 1e-9.
        strict : bool, optional
            Raise :class:`~mpccert.errors.CertificateError` naming the failing
            checks instead of returning them.

        Returns
        -------
        tuple of Check
            All hold for a result of :func:`maximize_inscribed_cube`
            (``all(c.holds for c in res.verify())``).
        """
        from .certificate import Check
        from .errors import CertificateError

        tol = as_scalar("tol", tol, nonnegative=True, fix="tol is a relative allowance such as 1e-9.")
        R = self.rotation
        rot_err = max(float(np.max(np.abs(R.T @ R - np.eye(3)))), abs(float(np.linalg.det(R)) - 1.0))
        rows = self.original.rows @ R.T
        rows_err = float(np.max(np.abs(self.polytope.rows - rows))) / float(np.max(np.abs(rows)))
        c = 1.0 / float(np.max(np.sum(np.abs(rows), axis=1)))
        where = "Theorem 3 (saturation cube), orientation"
        checks = (
            Check.compare("R is a rotation (max |R'R - I|, |det R - 1|)", where, rot_err, "<=", 0.0,
                          key="rotation", tolerance=tol),
            Check.compare("rows equal F R' (relative deviation)", where, rows_err, "<=", 0.0,
                          key="rows", tolerance=tol),
            Check.compare("half-width equals 1/max_j |R f_j|_1 (relative deviation)", where,
                          abs(c - self.halfwidth) / c, "<=", 0.0, key="halfwidth", tolerance=tol),
            Check.compare("half-width <= min(r_in, R_circ/sqrt 3)", where, self.halfwidth, "<=", self.bound,
                          key="bound", tolerance=tol * self.bound),
        )
        failed = [ch.key for ch in checks if not ch.holds]
        if strict and failed:
            raise CertificateError(f"InscribedCube.verify: check(s) {failed} do not hold (tol = {tol:g}).")
        return checks


def _rotation_matrices(quaternions: FloatArray) -> FloatArray:
    """(k, 3, 3) rotation matrices of (k, 4) quaternions (w, x, y, z), normalised first."""
    q = quaternions / np.linalg.norm(quaternions, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=1,
    )


def _rotvec_matrix(v: FloatArray) -> FloatArray:
    """Rodrigues' formula: the rotation by angle ‖v‖ about v/‖v‖."""
    theta = float(np.linalg.norm(v))
    if theta < 1e-300:
        return np.eye(3)
    k = v / theta
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(theta) * K + (1.0 - math.cos(theta)) * (K @ K)


def _l1_gauge(Rs: FloatArray, F: FloatArray, chunk: int = 512) -> FloatArray:
    r""":math:`\max_j \|R f_j\|_1` for each rotation in ``Rs`` (k, 3, 3)."""
    out = np.empty(Rs.shape[0])
    for s in range(0, Rs.shape[0], chunk):
        RF = np.einsum("kab,pb->kpa", Rs[s : s + chunk], F)
        out[s : s + chunk] = np.max(np.sum(np.abs(RF), axis=2), axis=1)
    return out


def maximize_inscribed_cube(
    polytope: Polytope,
    *,
    method: Literal["multistart", "sample"] = "multistart",
    samples: int = 4000,
    refine: int = 12,
    seed: int = 0,
    xatol: float = 1e-10,
    maxiter: int = 2000,
) -> InscribedCube:
    r"""A rotation :math:`R` that maximises the inscribed axis-aligned cube of :math:`R\mathcal P`.

    The rotated polytope has rows :math:`F R^\top` (:meth:`Polytope.rotated`),
    so its cube half-width is

    .. math::

        c(R) = \frac{1}{\max_j \|R f_j\|_1},

    and :math:`u_{\max} = \rho^* c(R)` (Theorem 3 with the first Remark after
    it).  The search is global-ish: ``samples`` pseudo-random rotations
    (uniform unit quaternions, plus the identity), then, for
    ``method="multistart"``, a Nelder–Mead refinement over a rotation vector
    from each of the ``refine`` best.  :math:`c(R) \le \min(r_{\mathrm{in}},
    R_{\mathrm{circ}}/\sqrt3)` for every :math:`R` (:attr:`InscribedCube.bound`);
    the cube and the paper's dodecahedron attain :math:`1/\sqrt3` already
    in their own orientation.

    Parameters
    ----------
    polytope : Polytope
    method : {"multistart", "sample"}, optional
        ``"sample"`` skips the local refinement.
    samples : int, optional
        Number of random rotations, default 4000.
    refine : int, optional
        Number of best samples refined, default 12.
    seed : int, optional
        Seed of the random rotations (the result is reproducible), default 0.
    xatol : float, optional
        Nelder–Mead tolerance on the rotation vector [rad], default 1e-10.
    maxiter : int, optional
        Nelder–Mead iterations per start, default 2000.

    Returns
    -------
    InscribedCube
        Never worse than the given orientation.

    Examples
    --------
    >>> res = maximize_inscribed_cube(octahedron(), samples=500, refine=4)
    >>> res.original_halfwidth < res.halfwidth <= res.bound, all(c.holds for c in res.verify())
    (True, True)
    """
    from scipy.optimize import minimize

    if not isinstance(polytope, Polytope):
        raise InvalidParameterError(f"polytope must be a Polytope; got {type(polytope).__name__}.")
    if method not in ("multistart", "sample"):
        raise InvalidParameterError(f"method must be 'multistart' or 'sample'; got {method!r}.")
    samples = as_positive_int("samples", samples)
    refine = as_positive_int("refine", refine)
    maxiter = as_positive_int("maxiter", maxiter)
    xatol = as_scalar("xatol", xatol, positive=True)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise InvalidParameterError(f"seed must be an integer; got {seed!r}.")

    F = polytope.rows
    rng = np.random.default_rng(int(seed))
    quats = np.vstack([[1.0, 0.0, 0.0, 0.0], rng.normal(size=(samples, 4))])
    Rs = _rotation_matrices(quats)
    g = _l1_gauge(Rs, F)
    evaluations = len(g)
    best = int(np.argmin(g))
    R_best, g_best = Rs[best], float(g[best])

    if method == "multistart":
        for k in np.argsort(g)[:refine]:
            R0 = Rs[k]

            def objective(v: FloatArray, R0: FloatArray = R0) -> float:
                return float(np.max(np.sum(np.abs(F @ (_rotvec_matrix(v) @ R0).T), axis=1)))

            res = minimize(
                objective,
                np.zeros(3),
                method="Nelder-Mead",
                options={"xatol": xatol, "fatol": 1e-15, "maxiter": maxiter,
                         "initial_simplex": 0.05 * np.vstack([np.zeros(3), np.eye(3)])},
            )
            evaluations += int(res.nfev)
            if res.fun < g_best:
                g_best, R_best = float(res.fun), _rotvec_matrix(res.x) @ R0

    # re-orthonormalise against drift, keep det = +1
    U, _, Vt = np.linalg.svd(R_best)
    R_best = U @ Vt
    R_best.setflags(write=False)
    rotated = polytope.rotated(R_best, name=f"{polytope.name}-best-cube")
    return InscribedCube(
        polytope=rotated,
        original=polytope,
        rotation=R_best,
        halfwidth=rotated.cube_halfwidth,
        original_halfwidth=polytope.cube_halfwidth,
        bound=min(polytope.inradius, polytope.circumradius / math.sqrt(3.0)),
        method=method,
        evaluations=evaluations,
    )
