r"""The type :class:`Polytope`: a centrally symmetric polytope by its facet rows.

A polytope is stored by its **facet rows** :math:`F \in \mathbb R^{p\times 3}`,
one row per pair of opposite facets:

.. math::

    \mathcal P = \{u \in \mathbb R^3 : |F u| \le 1\}\ \text{(componentwise)},
    \qquad \rho\,\mathcal P = \{u : |F u| \le \rho\}.

This module holds the type and its geometry: membership and gauge, the
V-representation (:attr:`Polytope.vertices`), volume and radii, rotations
(:meth:`Polytope.rotated`) and the constructor from points
(:meth:`Polytope.from_vertices`), with the hull-merging tolerance
:data:`DEFAULT_MERGE_TOL`.  The named shapes (cube, dodecahedron, sphere
polytopes, :func:`~mpccert.polytope.polytope_by_name`) live in
:mod:`mpccert.polytope`, the largest ball and cube inside a polytope in
:mod:`mpccert.inscribed`; :mod:`mpccert.polytope` re-exports every name of
this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import numpy.typing as npt

from ._validation import as_float_array, as_scalar
from .errors import DimensionError, InvalidParameterError

__all__ = ["Polytope", "DEFAULT_MERGE_TOL"]

FloatArray = npt.NDArray[np.float64]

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
    >>> from mpccert.polytope import octahedron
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
        >>> from mpccert.polytope import octahedron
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
