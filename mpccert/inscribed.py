r"""The largest bodies inside a set: the Chebyshev ball and the best-oriented inscribed cube.

* :func:`chebyshev_ball` -- the largest Euclidean ball in
  :math:`\{u : l \le Fu \le h\}` by one linear program (Theorem 2's margin
  in :mod:`mpccert.claims`, the input-set strategy in
  :mod:`mpccert.strategies`);
* :func:`maximize_inscribed_cube` and its result :class:`InscribedCube` --
  the rotation :math:`R` of a :class:`~mpccert.polytope_core.Polytope` that
  maximises its inscribed axis-aligned cube, i.e. the saturation cube of
  Theorem 3 (first Remark after it).

:mod:`mpccert.polytope` re-exports every name of this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from ._validation import as_positive_int, as_scalar
from .errors import InvalidParameterError
from .polytope_core import Polytope

__all__ = ["InscribedCube", "maximize_inscribed_cube", "chebyshev_ball"]

FloatArray = npt.NDArray[np.float64]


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
    >>> from mpccert.polytope import octahedron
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
