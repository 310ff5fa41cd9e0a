r"""The quadcopter as a rigid body: parameters and the vector field of eq. (dynamics).

NED world frame ``{x_G, y_G, z_G}``, ``z_G = [0, 0, 1]`` pointing down, the
thrust along the negative body axis ``-z_B``, ``R = [x_B y_B z_B]`` in SO(3):

.. math::

    \dot p = v,\qquad
    \dot v = g z_G - T z_B - D v,\qquad
    \dot R = R S(\omega),\qquad
    J\dot\omega = S(J\omega)\omega - \tau_g - A R^\top v - C\omega + \tau,

eqs. (position), (velocity), (Rotation), (angularvalocity) of the paper, with
:math:`S(a)b = a\times b`.

**Units.** The translational equation is mass-normalised: the thrust ``T``
[m/s²] and the drag ``D`` [1/s] are divided by the mass.  The rotational
equation is *not* normalised: ``J`` is the inertia in kg·m² (the paper prints
``diag(2.5, 2.1, 4.3) g m²``, i.e. 2.5·10⁻³ kg·m² etc.), the torques
``τ``, ``τ_g`` are in N·m, ``A`` in N·s (torque per body velocity) and ``C`` in
N·m·s (torque per body rate).  The paper gives ``A = 0.1 I`` and
``C = 0.5 I`` without units; we read them in these SI units.

This choice changes the *magnitude* of the torques and nothing else: the
inner-loop law of eq. (tau) cancels ``S(Jω)ω``, ``τ_g``, ``A Rᵀv`` and
``Cω`` exactly and its gains are ``K_ω = 30 J``, ``K_R = 70 J``, so the
closed-loop attitude motion ``ω̇ = J⁻¹(…)`` is independent of the scale of
``J`` and of ``A``, ``C``, ``τ_g`` (``docs/cascade.md``; pinned by
``tests/test_quadrotor.py::test_closed_loop_rates_do_not_depend_on_units_of_J``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ._validation import as_drag, as_float_array, as_scalar, as_square_psd
from .errors import DimensionError, InvalidParameterError
from .so3 import _c_cross, _c_mtv, _c_mv, _components, _stack, orthonormalize, rotation_angle, skew, vee, yaw_rotation

__all__ = [
    "QuadrotorParameters",
    "RigidBodyState",
    # re-exported from mpccert.so3, their home
    "skew",
    "vee",
    "orthonormalize",
    "rotation_angle",
    "yaw_rotation",
]

FloatArray = npt.NDArray[np.float64]

#: ``z_G``: the world down axis of the NED frame.
Z_G = np.array([0.0, 0.0, 1.0])
Z_G.setflags(write=False)


def _matrix3(name: str, value: Any) -> FloatArray:
    """A (3, 3) matrix; a length-3 vector is read as its diagonal."""
    arr = as_float_array(name, value)
    if arr.shape == (3,):
        arr = np.diag(arr)
    if arr.shape != (3, 3):
        raise DimensionError(
            f"{name}: expected a diagonal of length 3 or a (3, 3) matrix but found shape {arr.shape}."
        )
    return arr


def _readonly(arr: FloatArray) -> FloatArray:
    arr.setflags(write=False)
    return arr


# ----------------------------------------------------------------------------- the vector field, once
class _PlantCoefficients:
    """The parameters of eq. (dynamics) as Python floats and nested lists (for the component form)."""

    __slots__ = ("J", "J_inv", "A", "C", "tau_g", "g", "drag")

    def __init__(self, par: "QuadrotorParameters") -> None:
        self.J = par.J.tolist()
        self.J_inv = par.J_inv.tolist()
        self.A = par.A.tolist()
        self.C = par.C.tolist()
        self.tau_g = par.tau_g.tolist()
        self.g = float(par.g)
        self.drag = par.drag.tolist()


def _passive_torques(co: _PlantCoefficients, v: Any, R9: Any, w: Any) -> tuple[Any, Any, Any]:
    r"""The torques of eq. (angularvalocity) other than :math:`\tau`, in component form.

    Returns ``(S(Jω)ω, A Rᵀv, Cω)``, each a 3-tuple: the plant adds
    :math:`S(J\omega)\omega - \tau_g - AR^\top v - C\omega`, the law eq. (tau)
    cancels them.
    """
    w0, w1, w2 = w
    Jw = _c_mv(co.J, w0, w1, w2)
    gyro = _c_cross(*Jw, w0, w1, w2)
    body_v = _c_mtv(R9, *v)
    return gyro, _c_mv(co.A, *body_v), _c_mv(co.C, w0, w1, w2)


def _angular_acceleration(co: _PlantCoefficients, passive: Any, tau: Any) -> tuple[Any, Any, Any]:
    r""":math:`\dot\omega = J^{-1}(S(J\omega)\omega - \tau_g - AR^\top v - C\omega + \tau)`, component form."""
    (gy0, gy1, gy2), (a0, a1, a2), (c0, c1, c2) = passive
    t0, t1, t2 = co.tau_g
    tau0, tau1, tau2 = tau
    return _c_mv(co.J_inv, gy0 - t0 - a0 - c0 + tau0, gy1 - t1 - a1 - c1 + tau1, gy2 - t2 - a2 - c2 + tau2)


def _rigid_body_field(
    co: _PlantCoefficients, v: Any, R9: Any, w: Any, T: Any, tau: Any, passive: Any
) -> tuple[Any, ...]:
    r"""The 18 components of :math:`(\dot p, \dot v, \dot R, \dot\omega)`, eq. (dynamics): the one implementation.

    :meth:`QuadrotorParameters.derivative` (numpy arrays) and the cascade's
    RK4 field (Python floats) both evaluate it.
    """
    v0, v1, v2 = v
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R9
    w0, w1, w2 = w
    dx, dy, dz = co.drag
    wd0, wd1, wd2 = _angular_acceleration(co, passive, tau)
    return (
        v0, v1, v2,
        -T * r02 - dx * v0, -T * r12 - dy * v1, co.g - T * r22 - dz * v2,
        # row a of R S(w) is (row a of R) x w
        r01 * w2 - r02 * w1, r02 * w0 - r00 * w2, r00 * w1 - r01 * w0,
        r11 * w2 - r12 * w1, r12 * w0 - r10 * w2, r10 * w1 - r11 * w0,
        r21 * w2 - r22 * w1, r22 * w0 - r20 * w2, r20 * w1 - r21 * w0,
        wd0, wd1, wd2,
    )


# ----------------------------------------------------------------------------- parameters
@dataclass(frozen=True, eq=False)
class QuadrotorParameters:
    r"""The physical parameters of eq. (dynamics).

    Parameters
    ----------
    g : float, default 9.81
        Gravitational acceleration [m/s²], > 0.
    J : (3,) or (3, 3) array_like, default diag(2.5, 2.1, 4.3)·10⁻³
        Inertia matrix [kg·m²], symmetric positive definite; a length-3
        vector is its diagonal.  (The paper prints ``diag(2.5, 2.1, 4.3) g m²``.)
    drag : (3,) or (3, 3) diagonal array_like, default (0.26, 0.28, 0.42)
        Mass-normalised drag :math:`D = \mathrm{diag}(d_x, d_y, d_z)`, each > 0 [1/s].
    tau_g : (3,) array_like, default 0
        Gyroscopic torque :math:`\tau_g` [N·m].
    A : (3,) or (3, 3) array_like, default 0.1 I
        Torque per body-frame velocity, the term :math:`A R^\top v` [N·s].
    C : (3,) or (3, 3) array_like, default 0.5 I
        Rotational damping, the term :math:`C\omega` [N·m·s].
    T_max : float, default 45.21
        Maximal mass-normalised thrust [m/s²], > g (eq. constraint).

    Notes
    -----
    See the module docstring for the units and why they do not change the
    closed loop.  All arrays are stored read-only; ``drag`` as the diagonal
    ``(3,)``, ``D`` is the matrix.

    Examples
    --------
    >>> import numpy as np
    >>> par = QuadrotorParameters()
    >>> pdot, vdot, Rdot, wdot = par.derivative(
    ...     np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3), par.g, np.zeros(3))
    >>> bool(np.allclose(vdot, 0.0))       # hover: thrust g along -z_B balances gravity
    True
    """

    g: float = 9.81
    J: FloatArray = field(default_factory=lambda: np.diag([2.5e-3, 2.1e-3, 4.3e-3]))
    drag: FloatArray = field(default_factory=lambda: np.array([0.26, 0.28, 0.42]))
    tau_g: FloatArray = field(default_factory=lambda: np.zeros(3))
    A: FloatArray = field(default_factory=lambda: 0.1 * np.eye(3))
    C: FloatArray = field(default_factory=lambda: 0.5 * np.eye(3))
    T_max: float = 45.21
    J_inv: FloatArray = field(init=False, repr=False)
    D: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        g = as_scalar("g", self.g, positive=True, fix="g is the gravitational acceleration in m/s^2.")
        J = as_square_psd("J", self.J, 3)
        drag = as_drag(self.drag)
        tau_g = as_float_array("tau_g", self.tau_g, (3,))
        A = _matrix3("A", self.A)
        C = _matrix3("C", self.C)
        T_max = as_scalar("T_max", self.T_max, positive=True)
        if not T_max > g:
            raise InvalidParameterError(
                f"T_max must exceed g = {g} (the vehicle must be able to hover); got T_max = {T_max}."
            )
        set_(self, "g", g)
        set_(self, "J", _readonly(J))
        set_(self, "drag", _readonly(drag))
        set_(self, "tau_g", _readonly(tau_g.copy()))
        set_(self, "A", _readonly(A.copy()))
        set_(self, "C", _readonly(C.copy()))
        set_(self, "T_max", T_max)
        set_(self, "J_inv", _readonly(np.linalg.inv(J)))
        set_(self, "D", _readonly(np.diag(drag)))
        set_(self, "_coefficients", _PlantCoefficients(self))

    @classmethod
    def paper(cls) -> QuadrotorParameters:
        """The parameters of the case study (from the paper's reference [Romero2022]).

        ``g = 9.81``, ``J = diag(2.5, 2.1, 4.3)·10⁻³ kg·m²``,
        ``D = diag(0.26, 0.28, 0.42) 1/s``, ``τ_g = 0``, ``A = 0.1 I``,
        ``C = 0.5 I``, ``T_max = 45.21 m/s²``.
        """
        return cls()

    def derivative(
        self,
        p: npt.ArrayLike,
        v: npt.ArrayLike,
        R: npt.ArrayLike,
        omega: npt.ArrayLike,
        T: npt.ArrayLike,
        tau: npt.ArrayLike,
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        r"""The rigid-body vector field of eq. (dynamics).

        .. math::

            \dot p = v,\quad \dot v = g z_G - T z_B - D v,\quad
            \dot R = R S(\omega),\quad
            \dot\omega = J^{-1}\big(S(J\omega)\omega - \tau_g - A R^\top v - C\omega + \tau\big).

        Parameters
        ----------
        p, v, omega : (..., 3) array_like
            Position [m], velocity [m/s], body rate [rad/s].
        R : (..., 3, 3) array_like
            Attitude; ``z_B = R[..., :, 2]``.
        T : (...) array_like
            Mass-normalised thrust [m/s²].
        tau : (..., 3) array_like
            Torque [N·m].

        Returns
        -------
        p_dot, v_dot, R_dot, omega_dot : ndarray
            Shapes ``(..., 3)``, ``(..., 3)``, ``(..., 3, 3)``, ``(..., 3)``.
        """
        p = np.asarray(p, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        R = np.asarray(R, dtype=np.float64)
        w = np.asarray(omega, dtype=np.float64)
        T = np.asarray(T, dtype=np.float64)
        tau = np.asarray(tau, dtype=np.float64)
        for name, arr in (("p", p), ("v", v), ("omega", w), ("tau", tau)):
            if arr.shape[-1:] != (3,):
                raise DimensionError(f"{name}: expected shape (..., 3) but found {arr.shape}.")
        if R.shape[-2:] != (3, 3):
            raise DimensionError(f"R: expected shape (..., 3, 3) but found {R.shape}.")
        vc, Rc, wc = _components(v), _components(R, matrix=True), _components(w)
        passive = _passive_torques(self._coefficients, vc, Rc, wc)
        out = _rigid_body_field(self._coefficients, vc, Rc, wc, T, _components(tau), passive)
        return v.copy(), _stack(out[3:6]), _stack(out[6:15], (3, 3)), _stack(out[15:18])

    def angular_acceleration(
        self, v: npt.ArrayLike, R: npt.ArrayLike, omega: npt.ArrayLike, tau: npt.ArrayLike
    ) -> FloatArray:
        r""":math:`\dot\omega = J^{-1}(S(J\omega)\omega - \tau_g - AR^\top v - C\omega + \tau)`, eq. (angularvalocity).

        The last output of :meth:`derivative`, alone.

        Parameters
        ----------
        v, omega, tau : (..., 3) array_like
        R : (..., 3, 3) array_like

        Returns
        -------
        (..., 3) ndarray
        """
        v, R, w, tau = (np.asarray(x, dtype=np.float64) for x in (v, R, omega, tau))
        for name, arr in (("v", v), ("omega", w), ("tau", tau)):
            if arr.shape[-1:] != (3,):
                raise DimensionError(f"{name}: expected shape (..., 3) but found {arr.shape}.")
        if R.shape[-2:] != (3, 3):
            raise DimensionError(f"R: expected shape (..., 3, 3) but found {R.shape}.")
        vc, Rc, wc, tc = _components(v), _components(R, matrix=True), _components(w), _components(tau)
        return _stack(_angular_acceleration(self._coefficients, _passive_torques(self._coefficients, vc, Rc, wc), tc))


# ----------------------------------------------------------------------------- state
@dataclass(frozen=True, eq=False)
class RigidBodyState:
    r"""A state :math:`(p, v, R, \omega)` of eq. (dynamics).

    Parameters
    ----------
    p, v : (3,) array_like
        Position [m] and velocity [m/s] in the NED world frame.
    R : (3, 3) array_like
        Attitude in SO(3) (checked: :math:`\|R^\top R - I\| \le` ``so3_tol``
        and :math:`\det R > 0`).
    omega : (3,) array_like
        Body rate [rad/s].
    so3_tol : float, default 1e-9
        Tolerance of the SO(3) check.
    """

    p: FloatArray
    v: FloatArray
    R: FloatArray
    omega: FloatArray
    so3_tol: float = 1e-9

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        tol = as_scalar("so3_tol", self.so3_tol, positive=True)
        R = as_float_array("R", self.R, (3, 3))
        err = float(np.linalg.norm(R.T @ R - np.eye(3)))
        if not (err <= tol and np.linalg.det(R) > 0):
            raise InvalidParameterError(
                f"R must be a rotation matrix (R^T R = I, det R = +1); ||R^T R - I|| = {err:.3g}, "
                f"det R = {np.linalg.det(R):.6g}. Use mpccert.quadrotor.orthonormalize(R)."
            )
        set_(self, "p", _readonly(as_float_array("p", self.p, (3,)).copy()))
        set_(self, "v", _readonly(as_float_array("v", self.v, (3,)).copy()))
        set_(self, "R", _readonly(R.copy()))
        set_(self, "omega", _readonly(as_float_array("omega", self.omega, (3,)).copy()))
        set_(self, "so3_tol", tol)

    @classmethod
    def at_rest(cls, position: npt.ArrayLike = (0.0, 0.0, 0.0), yaw: float = 0.0) -> RigidBodyState:
        """At rest (``v = 0``, ``ω = 0``) at ``position``, level, with heading ``yaw`` [rad]."""
        return cls(p=position, v=np.zeros(3), R=yaw_rotation(yaw), omega=np.zeros(3))
