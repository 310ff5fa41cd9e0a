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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ._validation import as_float_array, as_scalar
from .errors import DimensionError, InvalidParameterError

__all__ = ["Polytope", "cube", "dodecahedron", "PHI", "polytope_by_name", "GENERATORS"]

FloatArray = npt.NDArray[np.float64]

PHI = (1.0 + math.sqrt(5.0)) / 2.0
"""The golden ratio Φ = (1 + √5)/2."""


@dataclass(frozen=True, eq=False)
class Polytope:
    r"""A centrally symmetric polytope :math:`\{u : |Fu| \le 1\}` at unit circumradius.

    Parameters
    ----------
    name : str
        A label ("dodecahedron", "cube", ...).
    rows : (p, 3) array_like
        Facet rows :math:`F`, one per pair of opposite facets.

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

    @property
    def facets(self) -> int:
        """Number of facets, twice the number of rows."""
        return 2 * self.rows.shape[0]

    @property
    def rows_per_set(self) -> int:
        """Number of two-sided linear constraints one set :math:`\\rho\\mathcal P` adds."""
        return self.rows.shape[0]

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


def cube() -> Polytope:
    r"""The cube of the D-MPC: :math:`|u_i| \le \rho/\sqrt3` (rows :math:`\sqrt3 e_i`)."""
    return Polytope("cube", math.sqrt(3.0) * np.eye(3))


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


GENERATORS = {"cube": cube, "dodecahedron": dodecahedron}
"""Polytope generators by scenario name."""


def polytope_by_name(name: str) -> Polytope:
    """The polytope a scenario names; raises with the list of known names."""
    try:
        return GENERATORS[name]()
    except KeyError:
        raise InvalidParameterError(
            f"polytope must be one of {sorted(GENERATORS)}; got {name!r}."
        ) from None
