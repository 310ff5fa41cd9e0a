r"""SO(3) and the attitude: hat/vee, rotation angle, attitude errors, and the heading construction.

The heading construction builds the attitude :math:`R = [x_B\ y_B\ z_B]` from
a thrust vector :math:`f` and a heading :math:`\psi`:

.. math::

    z_B = f/\|f\|,\quad y_c = [-\sin\psi, \cos\psi, 0],\quad
    x_B = \frac{y_c\times z_B}{\|y_c\times z_B\|},\quad y_B = z_B\times x_B.

It is the reference's :math:`\bar R(t)` (from :math:`\bar f = \bar T\bar z_B`)
and the cascade's desired attitude :math:`R_{des}` (from
:math:`f = a_d + \bar T\bar z_B`), written once here with its singularity
check (:func:`check_heading`, one exception type
:class:`~mpccert.errors.SingularAttitudeError`).  It is undefined where
:math:`\|f\| = 0` or where :math:`z_B` is horizontal along :math:`\pm y_c`.

:class:`scipy.spatial.transform.Rotation` is used where round-off does not
matter (:func:`exp_map`); the level attitude
:func:`yaw_rotation` is built from cos/sin so that hover is an exact
equilibrium, and the batched, differentiated construction is numpy
(``Rotation`` has no derivative jets).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from ._validation import as_float_array, as_scalar
from .errors import DimensionError, SingularAttitudeError

__all__ = [
    "AttitudeJet",
    "attitude_errors",
    "check_heading",
    "exp_map",
    "heading_attitude",
    "heading_attitude_jet",
    "orthonormalize",
    "rotation_angle",
    "skew",
    "vee",
    "yaw_rotation",
]

FloatArray = npt.NDArray[np.float64]

#: ``‖f‖`` at or below this is a thrust axis that cannot be defined.
THRUST_TOL = 1e-9
#: The heading construction is singular when ``‖y_c × z_B‖ < HEADING_TOL``.
HEADING_TOL = 1e-9


# ----------------------------------------------------------------------------- hat, vee, angles
def skew(a: npt.ArrayLike) -> FloatArray:
    r"""The skew-symmetric matrix :math:`S(a)` with :math:`S(a)b = a\times b`.

    Parameters
    ----------
    a : (..., 3) array_like

    Returns
    -------
    (..., 3, 3) ndarray

    Examples
    --------
    >>> import numpy as np
    >>> a, b = np.array([1.0, 2.0, 3.0]), np.array([-1.0, 0.5, 2.0])
    >>> bool(np.allclose(skew(a) @ b, np.cross(a, b)))
    True
    """
    a = np.asarray(a, dtype=np.float64)
    if a.shape[-1:] != (3,):
        raise DimensionError(f"a: expected shape (..., 3) but found {a.shape}.")
    out = np.zeros(a.shape + (3,))
    out[..., 0, 1] = -a[..., 2]
    out[..., 0, 2] = a[..., 1]
    out[..., 1, 0] = a[..., 2]
    out[..., 1, 2] = -a[..., 0]
    out[..., 2, 0] = -a[..., 1]
    out[..., 2, 1] = a[..., 0]
    return out


def vee(M: npt.ArrayLike) -> FloatArray:
    r"""The inverse of :func:`skew`, applied to the skew-symmetric part of ``M``.

    .. math::

        \operatorname{vee}(M) = \tfrac12\,[M_{32}-M_{23},\ M_{13}-M_{31},\ M_{21}-M_{12}],

    so that ``vee(skew(a)) == a`` and, for a matrix that is skew only up to
    round-off, the symmetric error is discarded.

    Parameters
    ----------
    M : (..., 3, 3) array_like

    Returns
    -------
    (..., 3) ndarray
    """
    M = np.asarray(M, dtype=np.float64)
    if M.shape[-2:] != (3, 3):
        raise DimensionError(f"M: expected shape (..., 3, 3) but found {M.shape}.")
    return 0.5 * np.stack(
        [M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0], M[..., 1, 0] - M[..., 0, 1]],
        axis=-1,
    )


def orthonormalize(R: npt.ArrayLike) -> FloatArray:
    r"""The nearest rotation matrix (the orthogonal polar factor), by SVD.

    For :math:`R = U\Sigma V^\top`, returns :math:`U\,\mathrm{diag}(1, 1, \det UV^\top)V^\top`,
    the element of SO(3) closest to ``R`` in the Frobenius norm.

    Parameters
    ----------
    R : (..., 3, 3) array_like

    Returns
    -------
    (..., 3, 3) ndarray
    """
    R = np.asarray(R, dtype=np.float64)
    if R.shape[-2:] != (3, 3):
        raise DimensionError(f"R: expected shape (..., 3, 3) but found {R.shape}.")
    U, _, Vt = np.linalg.svd(R)
    d = np.sign(np.linalg.det(U @ Vt))
    U = U.copy()
    U[..., :, 2] *= d[..., None]
    return U @ Vt


def rotation_angle(R: npt.ArrayLike) -> FloatArray:
    r"""The rotation angle :math:`\theta \in [0, \pi]` of ``R`` in SO(3).

    Computed from :math:`\|R - I\|_F = 2\sqrt2\sin(\theta/2)` as
    :math:`\theta = 2\arcsin(\|R-I\|_F / (2\sqrt2))`, which is accurate for
    small angles (unlike :math:`\arccos((\operatorname{tr}R - 1)/2)`).

    Parameters
    ----------
    R : (..., 3, 3) array_like

    Returns
    -------
    (...) ndarray
    """
    R = np.asarray(R, dtype=np.float64)
    dist = np.linalg.norm(R - np.eye(3), axis=(-2, -1))
    return 2.0 * np.arcsin(np.clip(dist / (2.0 * np.sqrt(2.0)), 0.0, 1.0))


def exp_map(rotvec: npt.ArrayLike) -> FloatArray:
    r"""The rotation :math:`\exp(S(r))` about the axis :math:`r/\|r\|` by the angle :math:`\|r\|` [rad].

    :class:`scipy.spatial.transform.Rotation` (``from_rotvec``), batched.

    Parameters
    ----------
    rotvec : (3,) or (n, 3) array_like

    Returns
    -------
    (3, 3) or (n, 3, 3) ndarray

    Examples
    --------
    >>> import numpy as np
    >>> R = exp_map([0.0, 0.0, 0.5])
    >>> bool(np.isclose(rotation_angle(R), 0.5)) and bool(np.allclose(R, yaw_rotation(0.5)))
    True
    """
    r = as_float_array("rotvec", rotvec)
    if r.shape[-1:] != (3,) or r.ndim > 2:
        raise DimensionError(f"rotvec: expected shape (3,) or (n, 3) but found {r.shape}.")
    return Rotation.from_rotvec(r).as_matrix()


def yaw_rotation(yaw: float) -> FloatArray:
    r"""The level attitude with heading ``yaw``: a rotation about :math:`z_G`.

    It is the attitude of the heading construction (:func:`heading_attitude`)
    for the hover thrust axis :math:`z_B = z_G`: :math:`x_B = [\cos\psi, \sin\psi, 0]`.

    Examples
    --------
    >>> import numpy as np
    >>> bool(np.allclose(yaw_rotation(0.3), heading_attitude([0.0, 0.0, 9.81], 0.3)))
    True
    """
    psi = as_scalar("yaw", yaw)
    # cos/sin directly, not Rotation.from_euler("z", psi): its quaternion round trip
    # leaves R_zz = 1 - 2e-16, and hover would no longer be an exact equilibrium.
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# ----------------------------------------------------------------------------- batched linear algebra
def _mv(M: FloatArray, x: FloatArray) -> FloatArray:
    """``M x`` for one or a batch of matrices and vectors."""
    if M.ndim == 2 and x.ndim == 1:
        return M @ x
    return np.einsum("...ij,...j->...i", M, x)


def _mtv(M: FloatArray, x: FloatArray) -> FloatArray:
    """``Mᵀ x`` for one or a batch of matrices and vectors."""
    if M.ndim == 2 and x.ndim == 1:
        return x @ M
    return np.einsum("...ji,...j->...i", M, x)


def _mtm(A: FloatArray, B: FloatArray) -> FloatArray:
    """``Aᵀ B`` for one or a batch of matrices."""
    return np.swapaxes(A, -1, -2) @ B


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a × b``; a fast path for two single vectors (``np.cross`` is slow on (3,) arrays)."""
    if a.ndim == 1 and b.ndim == 1:
        a0, a1, a2 = a.tolist()
        b0, b1, b2 = b.tolist()
        return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
    return np.cross(a, b)



# ----------------------------------------------------------------------------- component form
# The closed-loop formulas (plant eq. (dynamics), law eq. (tau)) are written once, on 3-vectors
# given by their components: Python floats in the cascade's hot path, numpy arrays of any common
# shape for the batched public functions.  A matrix argument ``M`` is a nested list (or tuple) of
# rows; an attitude ``R9`` is its nine entries in row-major order.
def _c_mv(M: Any, x0: Any, x1: Any, x2: Any) -> tuple[Any, Any, Any]:
    """``M x``."""
    a, b, c = M
    return (a[0] * x0 + a[1] * x1 + a[2] * x2, b[0] * x0 + b[1] * x1 + b[2] * x2,
            c[0] * x0 + c[1] * x1 + c[2] * x2)


def _c_mtv(R9: Any, x0: Any, x1: Any, x2: Any) -> tuple[Any, Any, Any]:
    """``Rᵀ x``."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R9
    return (r00 * x0 + r10 * x1 + r20 * x2, r01 * x0 + r11 * x1 + r21 * x2,
            r02 * x0 + r12 * x1 + r22 * x2)


def _c_cross(a0: Any, a1: Any, a2: Any, b0: Any, b1: Any, b2: Any) -> tuple[Any, Any, Any]:
    """``a × b``."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


def _components(x: FloatArray, matrix: bool = False) -> tuple[FloatArray, ...]:
    """The components of ``(..., n)``, or of ``(..., 3, 3)`` in row-major order if ``matrix``, as a tuple."""
    if matrix:
        return tuple(x[..., i, j] for i in range(3) for j in range(3))
    return tuple(x[..., i] for i in range(x.shape[-1]))


def _stack(comps: Any, shape: tuple[int, ...] = (3,)) -> FloatArray:
    """Inverse of :func:`_components`: broadcast the components and stack them into ``(..., *shape)``."""
    arrs = np.broadcast_arrays(*(np.asarray(c, dtype=np.float64) for c in comps))
    out = np.stack(arrs, axis=-1)
    return out.reshape(out.shape[:-1] + shape)


# ----------------------------------------------------------------------------- attitude errors
def attitude_errors(
    R: npt.ArrayLike, omega: npt.ArrayLike, R_bar: npt.ArrayLike, omega_bar: npt.ArrayLike,
    R_d: npt.ArrayLike, omega_d: npt.ArrayLike,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    r"""The error coordinates of eqs. (error dynamics) and (Re-we).

    .. math::

        \tilde R = \bar R^\top R,\qquad R_e = R_d^\top\tilde R,\qquad
        \omega_e = \omega - \tilde R^\top\bar\omega - R_e^\top\omega_d.

    Parameters
    ----------
    R, R_bar, R_d : (..., 3, 3) array_like
    omega, omega_bar, omega_d : (..., 3) array_like

    Returns
    -------
    R_tilde, R_e, omega_e : ndarray
    """
    R, Rb, Rd = (np.asarray(x, dtype=np.float64) for x in (R, R_bar, R_d))
    w, wb, wd = (np.asarray(x, dtype=np.float64) for x in (omega, omega_bar, omega_d))
    Rt = _mtm(Rb, R)
    Re = _mtm(Rd, Rt)
    we = w - _mtv(Rt, wb) - _mtv(Re, wd)
    return Rt, Re, we



# ----------------------------------------------------------------------------- heading construction
@dataclass(frozen=True, eq=False)
class AttitudeJet:
    r"""An attitude with its first two time derivatives and its body rate.

    Attributes
    ----------
    R, R_dot, R_ddot : (n, 3, 3) ndarray
        :math:`R(t)`, :math:`\dot R(t)`, :math:`\ddot R(t)`.
    omega : (n, 3) ndarray
        The body rate :math:`\omega = \operatorname{vee}(R^\top\dot R)`,
        so that :math:`\dot R = R S(\omega)` (eq. Rotation).
    omega_dot : (n, 3) ndarray
        :math:`\dot\omega = \operatorname{vee}(\dot R^\top\dot R + R^\top\ddot R)`,
        the derivative of :math:`S(\omega) = R^\top\dot R`.
    thrust : (n,) ndarray
        :math:`\|f\|`, the norm of the thrust vector the attitude was built from.
    """

    R: FloatArray
    R_dot: FloatArray
    R_ddot: FloatArray
    omega: FloatArray
    omega_dot: FloatArray
    thrust: FloatArray


def _dot(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.einsum("...i,...i->...", a, b)


def _normalize_jet(
    a: FloatArray, a1: FloatArray, a2: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``(n, u, u̇, ü)`` for ``n = ‖a‖``, ``u = a/n``, from ``a, ȧ, ä`` (product rule, exact)."""
    n = np.linalg.norm(a, axis=-1)
    with np.errstate(all="ignore"):
        u = a / n[..., None]
        n1 = _dot(u, a1)                                      # d‖a‖/dt = a·ȧ/‖a‖
        n2 = (_dot(a1, a1) + _dot(a, a2) - n1**2) / n          # from (n ṅ)' = ȧ·ȧ + a·ä
        u1 = (a1 - u * n1[..., None]) / n[..., None]           # a = n u
        u2 = (a2 - 2.0 * u1 * n1[..., None] - u * n2[..., None]) / n[..., None]
    return n, u, u1, u2


def _cross_jet(
    a: tuple[FloatArray, FloatArray, FloatArray], b: tuple[FloatArray, FloatArray, FloatArray]
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(c, ċ, c̈)`` of ``c = a × b`` (Leibniz rule)."""
    return (
        np.cross(a[0], b[0]),
        np.cross(a[1], b[0]) + np.cross(a[0], b[1]),
        np.cross(a[2], b[0]) + 2.0 * np.cross(a[1], b[1]) + np.cross(a[0], b[2]),
    )


def _attitude_jet_core(
    f: FloatArray, f1: FloatArray, f2: FloatArray,
    psi: FloatArray, psi1: FloatArray, psi2: FloatArray,
) -> tuple[AttitudeJet, FloatArray]:
    """The heading construction on a 2-jet, unchecked; returns the jet and ``‖y_c × z_B‖``."""
    thrust, z, z1, z2 = _normalize_jet(f, f1, f2)
    c, s = np.cos(psi), np.sin(psi)
    zero = np.zeros_like(psi)
    yc = np.stack([-s, c, zero], axis=-1)
    yc1 = psi1[..., None] * np.stack([-c, -s, zero], axis=-1)
    yc2 = psi2[..., None] * np.stack([-c, -s, zero], axis=-1) + (psi1**2)[..., None] * np.stack(
        [s, -c, zero], axis=-1
    )
    w = _cross_jet((yc, yc1, yc2), (z, z1, z2))
    heading, x, x1, x2 = _normalize_jet(*w)
    y, y1, y2 = _cross_jet((z, z1, z2), (x, x1, x2))
    R = np.stack([x, y, z], axis=-1)
    R1 = np.stack([x1, y1, z1], axis=-1)
    R2 = np.stack([x2, y2, z2], axis=-1)
    Rt = np.swapaxes(R, -1, -2)
    omega = vee(Rt @ R1)
    omega_dot = vee(np.swapaxes(R1, -1, -2) @ R1 + Rt @ R2)
    return AttitudeJet(R, R1, R2, omega, omega_dot, thrust), heading


def check_heading(
    thrust: FloatArray,
    heading: FloatArray,
    yaw: FloatArray,
    *,
    t: FloatArray | None = None,
    thrust_tol: float = THRUST_TOL,
    heading_tol: float = HEADING_TOL,
    fix: str = "",
) -> None:
    r"""The singularity check of the heading construction, the one place it is written.

    Parameters
    ----------
    thrust : (n,) ndarray
        :math:`\|f\|`.
    heading : (n,) ndarray
        :math:`\|y_c \times z_B\|`.
    yaw : (n,) ndarray
        :math:`\psi` (for the message).
    t : (n,) ndarray, optional
        Times, to name the first bad point by its time (else by its index).
    thrust_tol, heading_tol : float
        :math:`\|f\|` must exceed ``thrust_tol`` and :math:`\|y_c\times z_B\|`
        must be at least ``heading_tol`` (NaN fails both).
    fix : str, optional
        The caller's advice, appended to the message.

    Raises
    ------
    SingularAttitudeError
        At the first point where either test fails (the thrust test first).
    """
    def where(i: int) -> str:
        return f"t = {float(t[i])!r}" if t is not None else f"index {i}"

    tail = f" {fix}" if fix else ""
    low = ~(thrust > thrust_tol)
    if np.any(low):
        i = int(np.argmax(low))
        raise SingularAttitudeError(
            f"the thrust vector vanishes at {where(i)}: ||f|| = {float(thrust[i]):.3g} <= {thrust_tol:g}, "
            f"so the thrust axis z_B is undefined.{tail}"
        )
    low = ~(heading >= heading_tol)
    if np.any(low):
        i = int(np.argmax(low))
        raise SingularAttitudeError(
            f"the heading construction is singular at {where(i)}: ||y_c x z_B|| = {float(heading[i]):.3g} "
            f"< {heading_tol:g} (z_B horizontal along y_c = [-sin(yaw), cos(yaw), 0], yaw = "
            f"{float(yaw[i]):.6g}), so x_B is undefined.{tail}"
        )


def _heading_jet(
    f: FloatArray, f1: FloatArray, f2: FloatArray,
    psi: FloatArray, psi1: FloatArray, psi2: FloatArray,
    *, t: FloatArray | None = None, thrust_tol: float = THRUST_TOL, heading_tol: float = HEADING_TOL,
    fix: str = "",
) -> AttitudeJet:
    """:func:`heading_attitude_jet` on validated ``(n, 3)``/``(n,)`` arrays, checked (the fast path)."""
    jet, heading = _attitude_jet_core(f, f1, f2, psi, psi1, psi2)
    check_heading(jet.thrust, heading, psi, t=t, thrust_tol=thrust_tol, heading_tol=heading_tol, fix=fix)
    return jet


def heading_attitude_jet(
    f: npt.ArrayLike,
    f_dot: npt.ArrayLike,
    f_ddot: npt.ArrayLike,
    yaw: npt.ArrayLike,
    yaw_rate: npt.ArrayLike,
    yaw_acceleration: npt.ArrayLike,
    *,
    thrust_tol: float = THRUST_TOL,
    heading_tol: float = HEADING_TOL,
) -> AttitudeJet:
    r"""The attitude with thrust axis :math:`f/\|f\|` and heading :math:`\psi`, with its rates, exactly.

    The heading construction (``z_B = f/‖f‖``, ``y_c = [−sin ψ, cos ψ, 0]``,
    ``x_B = y_c × z_B/‖y_c × z_B‖``, ``y_B = z_B × x_B``, ``R = [x_B y_B z_B]``)
    carried out on truncated Taylor jets: every intermediate quantity is
    propagated with its first two time derivatives by the product, quotient
    and chain rules, so :math:`\dot R`, :math:`\ddot R`,
    :math:`\omega = \operatorname{vee}(R^\top\dot R)` and :math:`\dot\omega`
    are exact up to round-off (no finite differences).  It is the one
    construction of the package: the reference's :math:`\bar R`
    (:meth:`FlatReference.rotation`, :meth:`FlatReference.attitude_jet`) and
    the cascade's :math:`R_{des}` are built with it.

    Parameters
    ----------
    f, f_dot, f_ddot : (n, 3) array_like
        The thrust vector :math:`f = T z_B` and its first two derivatives.
    yaw, yaw_rate, yaw_acceleration : (n,) array_like
        :math:`\psi, \dot\psi, \ddot\psi`.
    thrust_tol : float, default 1e-9
        :math:`\|f\|` must exceed this (else ``z_B`` is undefined).
    heading_tol : float, default 1e-9
        :math:`\|y_c \times z_B\|` must be at least this (else ``x_B`` is undefined).

    Returns
    -------
    AttitudeJet

    Raises
    ------
    SingularAttitudeError
        :math:`\|f\| \le` ``thrust_tol`` or :math:`\|y_c\times z_B\| <` ``heading_tol`` somewhere
        (also an :class:`~mpccert.errors.InvalidParameterError`).

    Examples
    --------
    >>> import numpy as np
    >>> f = np.array([[1.0, 2.0, 9.0]]); f1 = np.array([[0.5, -1.0, 0.2]]); f2 = np.zeros((1, 3))
    >>> jet = heading_attitude_jet(f, f1, f2, [0.3], [0.1], [0.0])
    >>> bool(np.allclose(jet.R_dot, jet.R @ skew(jet.omega)))   # eq. (Rotation)
    True
    """
    fs = [as_float_array(n, a) for n, a in (("f", f), ("f_dot", f_dot), ("f_ddot", f_ddot))]
    for name, a in zip(("f", "f_dot", "f_ddot"), fs):
        if a.ndim != 2 or a.shape[1] != 3 or a.shape != fs[0].shape:
            raise DimensionError(f"{name}: expected shape (n, 3) = {fs[0].shape} but found {a.shape}.")
    n = fs[0].shape[0]
    psis = [np.atleast_1d(as_float_array(name, a)) for name, a in
            (("yaw", yaw), ("yaw_rate", yaw_rate), ("yaw_acceleration", yaw_acceleration))]
    for name, a in zip(("yaw", "yaw_rate", "yaw_acceleration"), psis):
        if a.shape != (n,):
            raise DimensionError(f"{name}: expected shape ({n},) but found {a.shape}.")
    t_tol = as_scalar("thrust_tol", thrust_tol, positive=True)
    h_tol = as_scalar("heading_tol", heading_tol, positive=True)
    return _heading_jet(*fs, *psis, thrust_tol=t_tol, heading_tol=h_tol, fix="Keep the thrust vector away "
                        "from zero and from the horizontal line along y_c.")


def heading_attitude(
    f: npt.ArrayLike,
    yaw: npt.ArrayLike,
    *,
    t: npt.ArrayLike | None = None,
    thrust_tol: float = THRUST_TOL,
    heading_tol: float = HEADING_TOL,
    fix: str = "",
) -> FloatArray:
    r"""The attitude with thrust axis :math:`f/\|f\|` and heading :math:`\psi` (no rates).

    The construction of :func:`heading_attitude_jet` with zero derivatives
    (the same arithmetic for :math:`R`), checked the same way.

    Parameters
    ----------
    f : (3,) or (n, 3) array_like
        Thrust vector (any positive length).
    yaw : float or (n,) array_like
        :math:`\psi` [rad].
    t : (n,) array_like, optional
        Times, only to name the first singular point in the error message.
    thrust_tol, heading_tol : float, optional
        As in :func:`heading_attitude_jet`.
    fix : str, optional
        Advice appended to the error message.

    Returns
    -------
    (3, 3) or (n, 3, 3) ndarray
        :math:`R = [x_B\ y_B\ z_B]`.

    Raises
    ------
    SingularAttitudeError
    """
    f_arr = as_float_array("f", f)
    single = f_arr.ndim == 1
    f2 = np.atleast_2d(f_arr)
    if f2.ndim != 2 or f2.shape[1] != 3:
        raise DimensionError(f"f: expected shape (3,) or (n, 3) but found {f_arr.shape}.")
    psi = np.atleast_1d(as_float_array("yaw", yaw))
    if psi.shape != (f2.shape[0],):
        raise DimensionError(f"yaw: expected shape ({f2.shape[0]},) but found {psi.shape}.")
    times = None if t is None else np.atleast_1d(as_float_array("t", t))
    zero3, zero = np.zeros_like(f2), np.zeros_like(psi)
    R = _heading_jet(f2, zero3, zero3, psi, zero, zero, t=times, thrust_tol=thrust_tol,
                     heading_tol=heading_tol, fix=fix).R
    return R[0] if single else R
