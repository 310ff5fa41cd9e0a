r"""The exact ball :math:`\mathscr U_{i|k} = \rho_{i|k}\mathcal B`, the limit of the polytope family.

The paper approximates the admissible set of eq. (TV cons coupled),
:math:`\mathcal A_o = \{a_d : \|a_d\| \le \rho(t)\}`, by a dodecahedron
inscribed in it, and its Remark after Theorem 3 allows any inscribed convex
polyhedron (:mod:`mpccert.polytope`).  This module is the limit of that
family: the ball itself, :math:`\mathcal B = \{u : \|u\|_2 \le 1\}` and
:math:`\rho\mathcal B = \{u : \|u\| \le \rho\}`.  Every set of Lemmas 1-4 is
then a Euclidean ball or an intersection of three (derivation and the
differences from the paper's polytope proofs: ``docs/theory.md``, section
"The exact ball"; paper notes 75-81):

* Lemma 2 (image of eq. ad dynamics):
  :math:`\|a_d(k+1)\| \le \rho_{i+1|k}` iff
  :math:`u \in \tilde{\mathcal B} = \mathcal B(\tilde c, \tilde r)`,
  :math:`\tilde c = -(\alpha a_d + \beta\eta)/(1-\alpha-\beta)`,
  :math:`\tilde r = \rho_{i+1|k}/(1-\alpha-\beta)`;
* Lemma 3 (image of eq. eta dynamics):
  :math:`\|\eta(k+1)\| \le \rho_{i+1|k}` iff
  :math:`u \in \bar{\mathcal B} = \mathcal B(-\alpha\eta/(1-\alpha),\ \rho_{i+1|k}/(1-\alpha))`;
* :math:`\mathscr U'_{i|k} = \rho_{i|k}\mathcal B \cap \tilde{\mathcal B} \cap \bar{\mathcal B}`
  (:class:`BallInputSet`) — three second-order cones, no approximation;
* Theorem 2: under eq. (h/gam cons) the origin lies in all three balls
  (triangle inequality), so :math:`\mathscr U'_{i|k} \ne \emptyset`;
* Lemma 4: :math:`\mathscr U'' = \rho^*\mathcal B` with the **same**
  :math:`\rho^*` as the polytopes (eqs. R*, R star bound), and it is tight;
* Theorem 3: the largest axis-aligned cube in :math:`\rho^*\mathcal B` has
  half-width :math:`\rho^*/\sqrt3`, so :math:`u_{\max} = \rho^*/\sqrt3` as for
  the cube and the dodecahedron (:func:`ball_saturation_level`).

Coefficients come from :func:`mpccert.constraints.coefficients`
(cancellation-free :math:`1-\alpha`, :math:`1-\alpha-\beta`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np
import numpy.typing as npt

from ._validation import as_float_array, as_scalar
from .constraints import RhoStar, coefficients, rho_star
from .errors import DimensionError, InvalidParameterError, MpcCertError

__all__ = [
    "Ball",
    "ball",
    "BALL_NAME",
    "is_ball",
    "constraint_set_by_name",
    "BallImage",
    "BallInputSet",
    "lemma2_ball",
    "lemma3_ball",
    "ball_input_set",
    "ball_rho_star",
    "ball_saturation_level",
    "origin_bound",
    "emptiness_bound",
]

FloatArray = npt.NDArray[np.float64]

BALL_NAME = "ball"
"""The name of the ball in scenarios (``outer_loop.polytope = "ball"``) and tables."""

_SQRT3 = math.sqrt(3.0)


@dataclass(frozen=True, eq=False)
class Ball:
    r"""The Euclidean unit ball :math:`\mathcal B = \{u : \|u\|_2 \le 1\}`, a sibling of :class:`~mpccert.polytope.Polytope`.

    It answers the questions the constraint, certificate and study code ask
    of a set :math:`\mathscr U` at unit circumradius: membership and gauge,
    the radii, the volume, and the half-width of the largest axis-aligned
    cube.  It has **no facet rows**: where a polytope adds ``rows_per_set``
    two-sided linear rows per set, the ball adds one second-order cone of
    dimension 4 (``cones_per_set``).

    Attributes
    ----------
    name : str
        ``"ball"``.
    cube_halfwidth : float
        :math:`1/\sqrt3`: the cube :math:`[-c, c]^3` lies in the unit ball
        iff its corner does, :math:`\sqrt3 c \le 1`; the same in every
        orientation (unlike a polytope's).

    Examples
    --------
    >>> B = ball()
    >>> round(B.cube_halfwidth, 12), B.volume_fraction, B.rows_per_set, B.cones_per_set
    (0.57735026919, 1.0, 0, 1)
    >>> bool(B.contains([0.6, 0.0, 0.8])), bool(B.contains([0.6, 0.1, 0.8]))
    (True, False)
    """

    name: str = BALL_NAME
    cube_halfwidth: float = field(init=False, default=1.0 / _SQRT3)

    facets = math.inf
    """Number of facets: none, the boundary is smooth (reported as infinity)."""

    rows_per_set = 0
    """Two-sided linear rows per set: none."""

    cones_per_set = 1
    """Second-order cones :math:`\\{(t, v) : \\|v\\| \\le t\\} \\subset \\mathbb R^4` per set."""

    circumradius = 1.0
    """Radius of the smallest ball containing the set."""

    inradius = 1.0
    """Radius of the largest ball inside the set."""

    volume = 4.0 * math.pi / 3.0
    """Volume :math:`4\\pi/3`."""

    volume_fraction = 1.0
    """Volume over the unit ball's."""

    def gauge(self, u: Any) -> FloatArray:
        r"""The gauge :math:`\|u\|_2`, over the last axis (``(3,)`` gives a 0-d array)."""
        u = as_float_array("u", u)
        if u.shape[-1:] != (3,):
            raise DimensionError(f"u: expected shape (..., 3) but found {u.shape}.")
        return np.linalg.norm(u, axis=-1)

    def contains(self, u: Any, rho: float = 1.0, *, tol: float = 1e-12) -> npt.NDArray[np.bool_]:
        r"""Whether each ``u`` lies in :math:`\rho\mathcal B`, up to ``tol * rho``.

        Parameters
        ----------
        u : (3,) or (n, 3) array_like
        rho : float, optional
            Radius, > 0.
        tol : float, optional
            Relative slack, default 1e-12.
        """
        rho = as_scalar("rho", rho, positive=True)
        return self.gauge(u) <= rho * (1.0 + tol)

    def __repr__(self) -> str:
        return "Ball()"


def ball() -> Ball:
    """The unit ball :math:`\\mathcal B`, the set of eq. (TV cons coupled) at unit radius."""
    return Ball()


def is_ball(shape: Any) -> bool:
    """Whether ``shape`` is the ball (a :class:`Ball`), rather than a polytope."""
    return isinstance(shape, Ball)


def constraint_set_by_name(name: str) -> Any:
    r"""The set :math:`\mathscr U` named in a scenario: :func:`ball` for ``"ball"``, else :func:`~mpccert.polytope.polytope_by_name`.

    Raises
    ------
    InvalidParameterError
        For an unknown name; the message lists ``"ball"`` with the polytope names.
    """
    from .polytope import polytope_by_name

    if not isinstance(name, str):
        raise InvalidParameterError(f"polytope must be a name (str); got {type(name).__name__} {name!r}.")
    if name == BALL_NAME:
        return ball()
    try:
        return polytope_by_name(name)
    except InvalidParameterError as exc:
        raise InvalidParameterError(f"{exc} Or 'ball' for the exact constraint ||a_d|| <= rho.") from None


@dataclass(frozen=True, eq=False)
class BallImage:
    r"""A Euclidean ball :math:`\mathcal B(c, r) = \{u : \|u - c\| \le r\}` (possibly batched).

    Attributes
    ----------
    center : (..., 3) ndarray
    radius : (...,) ndarray
    """

    center: FloatArray
    radius: FloatArray

    def slack(self, u: Any) -> FloatArray:
        r""":math:`r - \|u - c\|`: non-negative iff ``u`` is in the ball."""
        u = as_float_array("u", u)
        return self.radius - np.linalg.norm(u - self.center, axis=-1)


def _vec(name: str, v: Any) -> FloatArray:
    v = as_float_array(name, v)
    if v.shape[-1:] != (3,):
        raise DimensionError(f"{name}: expected shape (..., 3) but found {v.shape}.")
    return v


def _radius(name: str, rho: Any) -> FloatArray:
    r = as_float_array(name, rho)
    if np.any(~(r > 0)):
        raise InvalidParameterError(f"{name} must be positive (a radius); got {rho!r}.")
    return r


def lemma2_ball(a_d: Any, eta: Any, rho_next: Any, h_over_gamma: float) -> BallImage:
    r"""Lemma 2 for the ball: the inputs that put :math:`a_d(k+1)` in :math:`\rho_{i+1|k}\mathcal B`.

    From eq. (ad dynamics), :math:`a_d(k+1) = \alpha a_d + \beta\eta + (1-\alpha-\beta)u`
    and :math:`1-\alpha-\beta > 0`, so
    :math:`\|a_d(k+1)\| \le \rho_{i+1|k} \iff \|u - \tilde c\| \le \tilde r` with
    :math:`\tilde c = -(\alpha a_d + \beta\eta)/(1-\alpha-\beta)` and
    :math:`\tilde r = \rho_{i+1|k}/(1-\alpha-\beta)` (an *iff*, as for the
    polytope rows of eq. R tilda +-).

    Parameters
    ----------
    a_d, eta : (..., 3) array_like
        :math:`a_{d,i|k}`, :math:`\eta_{i|k}`.
    rho_next : float or (...,) array_like
        :math:`\rho_{i+1|k} > 0`.
    h_over_gamma : float

    Returns
    -------
    BallImage
    """
    alpha, beta, _, c = coefficients(h_over_gamma)
    base = alpha * _vec("a_d", a_d) + beta * _vec("eta", eta)
    return BallImage(-base / c, _radius("rho_next", rho_next) / c)


def lemma3_ball(eta: Any, rho_next: Any, h_over_gamma: float) -> BallImage:
    r"""Lemma 3 for the ball: :math:`\|\eta(k+1)\| \le \rho_{i+1|k} \iff \|u + \alpha\eta/(1-\alpha)\| \le \rho_{i+1|k}/(1-\alpha)`."""
    alpha, _, c, _ = coefficients(h_over_gamma)
    return BallImage(-alpha * _vec("eta", eta) / c, _radius("rho_next", rho_next) / c)


_LABELS = ("input", "lemma2", "lemma3")


@dataclass(frozen=True, eq=False)
class BallInputSet:
    r""":math:`\mathscr U'_{i|k} = \rho_{i|k}\mathcal B \cap \tilde{\mathcal B} \cap \bar{\mathcal B}` for one state.

    Attributes
    ----------
    centers : (3, 3) ndarray
        Row ``j`` is the centre of ball ``labels[j]``: the input ball
        (centre 0), Lemma 2's :math:`\tilde c`, Lemma 3's :math:`\bar c`.
    radii : (3,) ndarray
        :math:`\rho_{i|k}`, :math:`\tilde r`, :math:`\bar r`.
    labels : tuple of str
        ``("input", "lemma2", "lemma3")``.
    """

    centers: FloatArray
    radii: FloatArray
    labels: tuple[str, ...] = _LABELS

    def slacks(self, u: Any) -> FloatArray:
        r""":math:`r_j - \|u - c_j\|` for the three balls; ``(..., 3)`` for ``(..., 3)`` inputs."""
        u = _vec("u", u)
        return self.radii - np.linalg.norm(u[..., None, :] - self.centers, axis=-1)

    def slack(self, u: Any) -> FloatArray:
        r""":math:`\min_j (r_j - \|u - c_j\|)`: :math:`\ge 0` iff :math:`u \in \mathscr U'_{i|k}`."""
        return np.min(self.slacks(u), axis=-1)

    def contains(self, u: Any, *, tol: float = 1e-12) -> npt.NDArray[np.bool_]:
        """Whether each ``u`` lies in all three balls, up to ``tol * rho_now``."""
        return self.slack(u) >= -tol * self.radii[0]

    @property
    def origin_slack(self) -> float:
        r"""Theorem 2's witness: :math:`\min_j (r_j - \|c_j\|)`, :math:`\ge 0` iff :math:`0 \in \mathscr U'_{i|k}`."""
        return float(np.min(self.radii - np.linalg.norm(self.centers, axis=1)))

    def inclusion_slack(self, radius: float) -> float:
        r"""Lemma 4: :math:`\min_j (r_j - \|c_j\| - R)`, :math:`\ge 0` iff :math:`R\mathcal B \subset \mathscr U'_{i|k}` (exact).

        A ball :math:`R\mathcal B` lies in :math:`\mathcal B(c, r)` iff its
        farthest point :math:`R c/\|c\|` (any point if :math:`c = 0`) does,
        i.e. :math:`\|c\| + R \le r`.
        """
        radius = as_scalar("radius", radius, nonnegative=True)
        return float(np.min(self.radii - np.linalg.norm(self.centers, axis=1) - radius))

    def gap(self, first: str, second: str) -> float:
        r""":math:`\|c_i - c_j\| - r_i - r_j` for two balls named in :attr:`labels` (> 0: disjoint)."""
        try:
            i, j = self.labels.index(first), self.labels.index(second)
        except ValueError:
            raise InvalidParameterError(f"ball names must be among {self.labels}; got {first!r}, {second!r}.") from None
        return float(np.linalg.norm(self.centers[i] - self.centers[j]) - self.radii[i] - self.radii[j])

    def disjoint_pair(self) -> tuple[str, str, float] | None:
        r"""An exact certificate that :math:`\mathscr U'_{i|k} = \emptyset`, if one pair of balls shows it.

        Two balls are disjoint iff :math:`\|c_i - c_j\| > r_i + r_j`.  Returns
        the pair with the largest gap :math:`\|c_i - c_j\| - r_i - r_j > 0`,
        or ``None`` (the three may still have no common point).
        """
        best: tuple[str, str, float] | None = None
        for i in range(3):
            for j in range(i + 1, 3):
                gap = float(np.linalg.norm(self.centers[i] - self.centers[j]) - self.radii[i] - self.radii[j])
                if gap > 0 and (best is None or gap > best[2]):
                    best = (self.labels[i], self.labels[j], gap)
        return best

    def chebyshev(self) -> tuple[float, FloatArray]:
        r"""The largest ball :math:`\mathcal B(u, t)` inside :math:`\mathscr U'_{i|k}`: ``(t, u)``.

        Solves :math:`\max t` s.t. :math:`\|u - c_j\| + t \le r_j` (three
        second-order cones, Clarabel).  :math:`t < 0` means the set is empty
        (then :math:`-t` is how far the best point is from the farthest
        ball).  The returned ``t`` is recomputed exactly from ``u``,
        :math:`t = \min_j (r_j - \|u - c_j\|)`, so it is a valid lower bound
        of the optimum whatever the solver's accuracy; it is the optimum up
        to the solver tolerance (about 1e-8 relative).
        """
        import clarabel
        import scipy.sparse as sp

        scale = float(np.max(self.radii))
        c = self.centers / scale
        r = self.radii / scale
        # z = [u, t]; s = b - A z = [r_j - t; u - c_j] in SOC(4), j = 0, 1, 2
        rows_A = []
        b = np.empty(12)
        for j in range(3):
            block = np.zeros((4, 4))
            block[0, 3] = 1.0
            block[1:, :3] = -np.eye(3)
            rows_A.append(block)
            b[4 * j] = r[j]
            b[4 * j + 1 : 4 * j + 4] = -c[j]
        A = sp.csc_matrix(np.vstack(rows_A))
        P = sp.csc_matrix((4, 4))
        q = np.array([0.0, 0.0, 0.0, -1.0])
        st = clarabel.DefaultSettings()
        st.verbose = False
        sol = clarabel.DefaultSolver(P, q, A, b, [clarabel.SecondOrderConeT(4)] * 3, st).solve()
        if str(sol.status) not in ("Solved", "AlmostSolved"):  # pragma: no cover - always feasible and bounded
            raise MpcCertError(f"the Chebyshev-ball problem of U' failed: Clarabel status {sol.status}.")
        u = np.asarray(sol.x[:3]) * scale
        return float(self.slack(u)), u


def ball_input_set(a_d: Any, eta: Any, rho_now: float, rho_next: float, h_over_gamma: float) -> BallInputSet:
    r""":math:`\mathscr U'_{i|k}` for the ball, eqs. (R-), (R+) with balls in place of rows.

    Parameters
    ----------
    a_d, eta : (3,) array_like
        :math:`a_{d,i|k}`, :math:`\eta_{i|k}`.
    rho_now, rho_next : float
        :math:`\rho_{i|k}`, :math:`\rho_{i+1|k}`, both > 0.
    h_over_gamma : float
    """
    a_d, eta = _vec("a_d", a_d), _vec("eta", eta)
    if a_d.shape != (3,) or eta.shape != (3,):
        raise DimensionError(f"a_d, eta: expected shape (3,) but found {a_d.shape} and {eta.shape}.")
    rho_now = as_scalar("rho_now", rho_now, positive=True)
    rho_next = as_scalar("rho_next", rho_next, positive=True)
    t = lemma2_ball(a_d, eta, rho_next, h_over_gamma)
    b = lemma3_ball(eta, rho_next, h_over_gamma)
    centers = np.vstack([np.zeros(3), t.center, b.center])
    radii = np.array([rho_now, float(t.radius), float(b.radius)])
    centers.setflags(write=False)
    radii.setflags(write=False)
    return BallInputSet(centers, radii)


def ball_rho_star(rho_k: Any, h_over_gamma: float) -> RhoStar:
    r"""Lemma 4 for the ball: :math:`\mathscr U'' = \rho^*\mathcal B` with :math:`\rho^*` of eqs. (R*), (R star bound).

    The formula is the polytopes' (:func:`mpccert.constraints.rho_star`):
    for :math:`\|a_d\|, \|\eta\| \le \rho(k)` and :math:`\|u\| \le \rho^*`,
    :math:`\|\alpha a_d + \beta\eta + (1-\alpha-\beta)u\| \le (\alpha+\beta)\rho(k) + (1-\alpha-\beta)\rho^* \le \rho(k+1)`
    and :math:`\|\alpha\eta + (1-\alpha)u\| \le \alpha\rho(k) + (1-\alpha)\rho^* \le \rho(k+1)`
    (triangle inequality).  It is tight: :math:`a_d = \eta = \rho(k)e`,
    :math:`u = Re` with :math:`R > \rho^*` breaks the binding term.
    """
    return rho_star(rho_k, h_over_gamma)


def ball_saturation_level(rho_star_value: float) -> float:
    r"""The largest float :math:`u_{\max}` with :math:`3u_{\max}^2 \le (\rho^*)^2`, checked in exact rationals.

    The cube :math:`[-u_{\max}, u_{\max}]^3` then lies in :math:`\rho^*\mathcal B`
    (its corners have norm :math:`\sqrt3 u_{\max}`), with no round-off
    allowance.  A non-positive or non-finite :math:`\rho^*` gives NaN (there
    is no valid level; the certificate's checks report it).
    """
    r = float(rho_star_value)
    if not (math.isfinite(r) and r > 0):
        return math.nan
    u = r / _SQRT3
    target = Fraction(r) ** 2
    while 3 * Fraction(u) ** 2 > target:
        u = math.nextafter(u, 0.0)
    return u


def origin_bound(h_over_gamma: float) -> float:
    r"""Theorem 2 for the ball, exactly: :math:`0 \in \mathscr U'_{i|k}` for **every** admissible :math:`a_d, \eta` iff :math:`\rho_{i+1|k} \ge (\alpha+\beta)\rho_{i|k}`.

    Returns :math:`\alpha + \beta = e^{-h/\gamma}(1 + h/\gamma)`.  Sufficiency
    is the triangle inequality; necessity: :math:`a_d = \eta = \rho_{i|k}e`
    gives :math:`\|\alpha a_d + \beta\eta\| = (\alpha+\beta)\rho_{i|k}`.
    """
    from .model import hgamma_bound

    return float(hgamma_bound(h_over_gamma))  # the one home of e^{-h/gamma}(1 + h/gamma)


def emptiness_bound(h_over_gamma: float) -> float:
    r"""The exact ratio :math:`\rho_{i+1|k}/\rho_{i|k}` below which the aligned boundary state empties :math:`\mathscr U'_{i|k}`.

    For :math:`a_d = \eta = \rho_{i|k}e` the three centres lie on the line
    :math:`\mathbb R e`; projecting onto that line moves no point farther
    from any centre, so the balls meet iff their diameters on the line do,
    and intervals on a line meet iff they meet pairwise (Helly in one
    dimension).  With :math:`q = \rho_{i+1|k}/\rho_{i|k}` the three pair
    conditions are :math:`q \ge 2(\alpha+\beta) - 1` (input ball and
    Lemma 2's), :math:`q \ge 2\alpha - 1` (input and Lemma 3's) and
    :math:`q \ge \beta/(2 - 2\alpha - \beta)` (Lemma 2's and Lemma 3's), so

    .. math::

        q_{\text{empty}} = \max\big(2(\alpha+\beta) - 1,\ 2\alpha - 1,\ \beta/(2-2\alpha-\beta)\big)
        < \alpha + \beta .

    Below it some admissible state has :math:`\mathscr U'_{i|k} = \emptyset`;
    between it and :func:`origin_bound` the h/γ condition fails while the
    aligned state still has inputs.  Eq. (h/gam cons) is therefore
    sufficient, not necessary, for the aligned states; whether some other
    state empties :math:`\mathscr U'` above :math:`q_{\text{empty}}` is not
    decided here (paper note 78).
    """
    alpha, beta, one_a, one_ab = coefficients(h_over_gamma)
    return max(2.0 * (alpha + beta) - 1.0, 2.0 * alpha - 1.0, beta / (one_a + one_ab))
