r"""The inner loop of the cascade: the outer → inner conversion and the attitude law eq. (tau).

* :class:`AttitudeGains`: :math:`K_\omega`, :math:`K_R`, :math:`k_i`;
* :func:`filter_jet`: the filter states and the derivatives of :math:`a_d`
  between samples (Appendix A), from :func:`mpccert.model.filter_coefficients`;
* :func:`inner_loop_setpoint`: thrust :math:`T = \|a_d + \bar T\bar z_B\|`
  (eq. thrust), desired attitude :math:`R_{des}` from the heading
  construction of :mod:`mpccert.so3`, its rates, and the paper's error
  coordinates :math:`R_d = \bar R^\top R_{des}`, :math:`\omega_d`;
* :func:`attitude_feedback`, :func:`attitude_torque`: eq. (tau);
* the fused closed-loop vector field the simulation integrates (private).

See ``docs/cascade.md`` for the derivations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ._validation import as_float_array, as_scalar, as_square_psd
from .errors import DimensionError, InvalidParameterError
from .model import filter_coefficients
from .quadrotor import QuadrotorParameters, _passive_torques, _PlantCoefficients, _rigid_body_field
from .reference import ReferenceTrajectory
from .so3 import _c_cross, _c_mtv, _c_mv, _components, _cross, _heading_jet, _mtm, _mtv, _mv, _stack

__all__ = [
    "AttitudeGains",
    "FilterJet",
    "InnerLoopSetpoint",
    "attitude_feedback",
    "attitude_torque",
    "filter_jet",
    "inner_loop_setpoint",
]

FloatArray = npt.NDArray[np.float64]

#: The advice of the set-point's singularity error.
_SETPOINT_FIX = ("The desired thrust vector a_d + T_bar z_bar_B vanished or became horizontal along the "
                 "heading; keep a_d inside rho(t).")


# ----------------------------------------------------------------------------- gains
@dataclass(frozen=True, eq=False)
class AttitudeGains:
    r"""The gains of the inner-loop law eq. (tau).

    Parameters
    ----------
    K_omega : (3,) or (3, 3) array_like
        :math:`K_\omega \succ 0` (a length-3 vector is its diagonal).
    K_R : (3,) or (3, 3) array_like
        :math:`K_R \succ 0`.
    k : (3,) array_like
        :math:`k_1, k_2, k_3 > 0`.

    Notes
    -----
    The paper uses :math:`K_\omega = 30J`, :math:`K_R = 70J`,
    :math:`k = [4.5, 5, 5.5]` (:meth:`paper`).  Gains proportional to
    :math:`J` make the closed-loop error dynamics
    :math:`\dot\omega_e = J^{-1}(-K_\omega\omega_e + K_R\Sigma)` independent
    of the units of :math:`J`.
    """

    K_omega: FloatArray
    K_R: FloatArray
    k: FloatArray

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        Kw = as_square_psd("K_omega", self.K_omega, 3)
        KR = as_square_psd("K_R", self.K_R, 3)
        k = as_float_array("k", self.k, (3,))
        if not np.all(k > 0):
            raise InvalidParameterError(f"k must be three positive numbers (k_i > 0); got {k.tolist()}.")
        for name, arr in (("K_omega", Kw), ("K_R", KR), ("k", k)):
            arr = arr.copy()
            arr.setflags(write=False)
            set_(self, name, arr)

    @classmethod
    def proportional(
        cls,
        J: npt.ArrayLike,
        *,
        omega_factor: float = 30.0,
        attitude_factor: float = 70.0,
        k: npt.ArrayLike = (4.5, 5.0, 5.5),
    ) -> AttitudeGains:
        r""":math:`K_\omega = c_\omega J`, :math:`K_R = c_R J` (the paper: :math:`c_\omega = 30`, :math:`c_R = 70`)."""
        J = as_square_psd("J", J, 3)
        cw = as_scalar("omega_factor", omega_factor, positive=True)
        cr = as_scalar("attitude_factor", attitude_factor, positive=True)
        return cls(cw * J, cr * J, k)

    @classmethod
    def paper(cls, vehicle: QuadrotorParameters) -> AttitudeGains:
        r"""The case study's gains: :math:`K_\omega = 30J`, :math:`K_R = 70J`, :math:`k = [4.5, 5, 5.5]`."""
        return cls.proportional(vehicle.J)


# ----------------------------------------------------------------------------- filter
@dataclass(frozen=True, eq=False)
class FilterJet:
    r""":math:`a_d`, :math:`\dot a_d`, :math:`\ddot a_d` and :math:`\eta` between two samples.

    Attributes
    ----------
    a_d, a_d_dot, a_d_ddot, eta : (n, 3) ndarray
    """

    a_d: FloatArray
    a_d_dot: FloatArray
    a_d_ddot: FloatArray
    eta: FloatArray


def filter_jet(
    a_d: npt.ArrayLike, eta: npt.ArrayLike, u: npt.ArrayLike, tau: npt.ArrayLike, gamma: float
) -> FilterJet:
    r"""The exact filter states and the derivatives of :math:`a_d` at :math:`t_k + \tau`, :math:`u` held.

    Appendix A, eq. (a(t) coupled), and its companion for :math:`\eta`:

    .. math::

        a_d(\tau) = \alpha(\tau)a_d + \beta(\tau)\eta + (1-\alpha(\tau)-\beta(\tau))u,\qquad
        \eta(\tau) = \alpha(\tau)\eta + (1-\alpha(\tau))u,

    and from eqs. (ad dynamic), (eta dynamic)

    .. math::

        \dot a_d = (\eta - a_d)/\gamma,\qquad \dot\eta = (u - \eta)/\gamma,\qquad
        \ddot a_d = (\dot\eta - \dot a_d)/\gamma.

    Parameters
    ----------
    a_d, eta, u : (3,) array_like
        :math:`a_d(t_k)`, :math:`\eta(t_k)` and the held input :math:`u_k = s(t_k)`.
    tau : (n,) array_like
        Times since :math:`t_k` [s], ``>= 0``.
    gamma : float
        Filter time constant [s].

    Returns
    -------
    FilterJet
    """
    a0 = as_float_array("a_d", a_d, (3,))
    e0 = as_float_array("eta", eta, (3,))
    u = as_float_array("u", u, (3,))
    tau = np.atleast_1d(as_float_array("tau", tau))
    if tau.ndim != 1:
        raise DimensionError(f"tau: expected shape (n,) but found {tau.shape}.")
    if np.any(tau < 0):
        raise InvalidParameterError(f"tau must be >= 0 (time since the sample); got min {tau.min()}.")
    gamma = as_scalar("gamma", gamma, positive=True)
    return _filter_jet(a0, e0, u, tau, gamma)


def _filter_jet(a0: FloatArray, e0: FloatArray, u: FloatArray, tau: FloatArray, gamma: float) -> FilterJet:
    al, be, rest = filter_coefficients(tau, gamma)
    one_minus_alpha = be + rest  # 1 - alpha = beta + (1 - alpha - beta): two positive terms, no cancellation
    a = al[:, None] * a0 + be[:, None] * e0 + rest[:, None] * u
    e = al[:, None] * e0 + one_minus_alpha[:, None] * u
    a1 = (e - a) / gamma
    e1 = (u - e) / gamma
    a2 = (e1 - a1) / gamma
    return FilterJet(a, a1, a2, e)


# ----------------------------------------------------------------------------- outer -> inner
@dataclass(frozen=True, eq=False)
class InnerLoopSetpoint:
    r"""What the outer loop hands the inner loop at each time.

    Attributes
    ----------
    thrust : (n,) ndarray
        :math:`T = \|a_d + \bar T\bar z_B\|`, eq. (thrust) [m/s²].
    thrust_vector : (n, 3) ndarray
        :math:`f = a_d + \bar T\bar z_B = T z_{B,des}`.
    R_des : (n, 3, 3) ndarray
        The desired world attitude: :math:`z`-axis :math:`f/\|f\|`, heading :math:`\bar\psi`.
    omega_des, omega_des_dot : (n, 3) ndarray
        Its body rate :math:`\operatorname{vee}(R_{des}^\top\dot R_{des})` and the rate's derivative.
    R_d : (n, 3, 3) ndarray
        :math:`R_d = \bar R^\top R_{des}`, the target of :math:`\tilde R = \bar R^\top R`.
    omega_d, omega_d_dot : (n, 3) ndarray
        :math:`\omega_d = \omega_{des} - R_d^\top\bar\omega` (so :math:`\dot R_d = R_d S(\omega_d)`)
        and :math:`\dot\omega_d = \dot\omega_{des} + S(\omega_d)R_d^\top\bar\omega - R_d^\top\dot{\bar\omega}`.
    """

    thrust: FloatArray
    thrust_vector: FloatArray
    R_des: FloatArray
    omega_des: FloatArray
    omega_des_dot: FloatArray
    R_d: FloatArray
    omega_d: FloatArray
    omega_d_dot: FloatArray


def _setpoint(
    a: FloatArray, a1: FloatArray, a2: FloatArray,
    fbar: FloatArray, fbar1: FloatArray, fbar2: FloatArray,
    psi: FloatArray, psi1: FloatArray, psi2: FloatArray,
    Rbar: FloatArray, wbar: FloatArray, wbar1: FloatArray,
    t: FloatArray | None = None,
) -> InnerLoopSetpoint:
    f = a + fbar
    jet = _heading_jet(f, a1 + fbar1, a2 + fbar2, psi, psi1, psi2, t=t, fix=_SETPOINT_FIX)
    R_d = _mtm(Rbar, jet.R)
    RdT_wbar = _mtv(R_d, wbar)
    w_d = jet.omega - RdT_wbar
    w_d1 = jet.omega_dot + np.cross(w_d, RdT_wbar) - _mtv(R_d, wbar1)
    return InnerLoopSetpoint(jet.thrust, f, jet.R, jet.omega, jet.omega_dot, R_d, w_d, w_d1)


def inner_loop_setpoint(
    a_d: npt.ArrayLike,
    a_d_dot: npt.ArrayLike,
    a_d_ddot: npt.ArrayLike,
    reference: ReferenceTrajectory,
) -> InnerLoopSetpoint:
    r"""Convert the desired acceleration error into thrust, attitude and rate set-points, exactly.

    With :math:`f = a_d + \bar T\bar z_B = a_d + g z_G - D\bar v - \bar a`
    (eq. ad virtual), :math:`\dot f = \dot a_d - D\bar a - \dddot{\bar p}`,
    :math:`\ddot f = \ddot a_d - D\dddot{\bar p} - \bar p^{(4)}`:

    * :math:`T = \|f\|` (eq. thrust);
    * :math:`R_{des}`, :math:`\omega_{des}`, :math:`\dot\omega_{des}` from
      the heading construction on the jet :math:`(f, \dot f, \ddot f)`,
      :math:`(\bar\psi, \dot{\bar\psi}, \ddot{\bar\psi})`
      (:func:`~mpccert.so3.heading_attitude_jet`);
    * :math:`R_d = \bar R^\top R_{des}`, :math:`\omega_d = \omega_{des} - R_d^\top\bar\omega`,
      :math:`\dot\omega_d = \dot\omega_{des} + S(\omega_d)R_d^\top\bar\omega - R_d^\top\dot{\bar\omega}`
      (derivation in ``docs/cascade.md``).

    Parameters
    ----------
    a_d, a_d_dot, a_d_ddot : (n, 3) array_like
        :math:`a_d` and its derivatives (e.g. from :func:`filter_jet`).
    reference : ReferenceTrajectory
        The reference at the same ``n`` times (:meth:`FlatReference.trajectory`).

    Returns
    -------
    InnerLoopSetpoint

    Raises
    ------
    SingularAttitudeError
        :math:`\|f\| \le 10^{-9}` or the heading construction is singular (a
        :class:`~mpccert.errors.CascadeError`).
    """
    if not isinstance(reference, ReferenceTrajectory):
        raise InvalidParameterError(
            f"reference must be a ReferenceTrajectory (FlatReference.trajectory(t, vehicle)); "
            f"got {type(reference).__name__}."
        )
    n = reference.t.shape[0]
    arrs = [as_float_array(name, x, (n, 3)) for name, x in
            (("a_d", a_d), ("a_d_dot", a_d_dot), ("a_d_ddot", a_d_ddot))]
    r = reference
    return _setpoint(
        *arrs, r.thrust_vector, r.thrust_vector_rate, r.thrust_vector_acceleration,
        r.yaw, r.yaw_rate, r.yaw_acceleration, r.rotation, r.angular_velocity,
        r.angular_acceleration, r.t,
    )


# ----------------------------------------------------------------------------- attitude law
def attitude_feedback(gains: AttitudeGains, R_e: npt.ArrayLike, omega_e: npt.ArrayLike) -> FloatArray:
    r"""The stabilising part of eq. (tau): :math:`-K_\omega\omega_e + K_R\sum_i k_i(e_i\times R_e^\top e_i)`.

    :math:`R_e^\top e_i` is the :math:`i`-th row of :math:`R_e`.  The closed
    loop is :math:`J\dot\omega_e` equal to this (Section "Inner-loop tracking").

    Parameters
    ----------
    gains : AttitudeGains
    R_e : (..., 3, 3) array_like
    omega_e : (..., 3) array_like

    Returns
    -------
    (..., 3) ndarray
    """
    Re = np.asarray(R_e, dtype=np.float64)
    we = np.asarray(omega_e, dtype=np.float64)
    k = gains.k
    e = np.eye(3)
    sigma = k[0] * _cross(e[0], Re[..., 0, :]) + k[1] * _cross(e[1], Re[..., 1, :]) + k[2] * _cross(e[2], Re[..., 2, :])
    return -_mv(gains.K_omega, we) + _mv(gains.K_R, sigma)


def attitude_torque(
    vehicle: QuadrotorParameters,
    gains: AttitudeGains,
    R: npt.ArrayLike,
    omega: npt.ArrayLike,
    v: npt.ArrayLike,
    R_bar: npt.ArrayLike,
    omega_bar: npt.ArrayLike,
    v_bar: npt.ArrayLike,
    tau_bar: npt.ArrayLike,
    R_d: npt.ArrayLike,
    omega_d: npt.ArrayLike,
    omega_d_dot: npt.ArrayLike,
) -> FloatArray:
    r"""The inner-loop torque, eq. (tau), term by term.

    .. math::

        \tau = -K_\omega\omega_e + K_R\textstyle\sum_i k_i(e_i\times R_e^\top e_i)
               - S(J\omega)\omega + \tau_g + AR^\top v + C\omega
               + J\tilde R^\top J^{-1}\big(S(J\bar\omega)\bar\omega - \tau_g - A\bar R^\top\bar v
                 - C\bar\omega + \bar\tau\big)
               - J\big[(S(\omega)\tilde R^\top - \tilde R^\top S(\bar\omega))\bar\omega
                 + S(\omega_e)R_e^\top\omega_d - R_e^\top\dot\omega_d\big].

    With the plant eq. (angularvalocity) it gives the closed loop
    :math:`\dot R_e = R_e S(\omega_e)`,
    :math:`J\dot\omega_e = -K_\omega\omega_e + K_R\sum_i k_i(e_i\times R_e^\top e_i)`.

    Parameters
    ----------
    vehicle : QuadrotorParameters
    gains : AttitudeGains
    R, R_bar, R_d : (..., 3, 3) array_like
        Attitude, reference attitude, :math:`R_d = \bar R^\top R_{des}`.
    omega, v, omega_bar, v_bar, tau_bar, omega_d, omega_d_dot : (..., 3) array_like

    Returns
    -------
    (..., 3) ndarray
        :math:`\tau` [N·m].
    """
    R, Rb, Rd = (np.asarray(x, dtype=np.float64) for x in (R, R_bar, R_d))
    w, v, wb, vb, taub, wd, wd1 = (
        np.asarray(x, dtype=np.float64) for x in (omega, v, omega_bar, v_bar, tau_bar, omega_d, omega_d_dot)
    )
    for name, arr in (("R", R), ("R_bar", Rb), ("R_d", Rd)):
        if arr.shape[-2:] != (3, 3):
            raise DimensionError(f"{name}: expected shape (..., 3, 3) but found {arr.shape}.")
    for name, arr in (("omega", w), ("v", v), ("omega_bar", wb), ("v_bar", vb), ("tau_bar", taub),
                      ("omega_d", wd), ("omega_d_dot", wd1)):
        if arr.shape[-1:] != (3,):
            raise DimensionError(f"{name}: expected shape (..., 3) but found {arr.shape}.")
    Rdes = Rb @ Rd
    W = _world_vectors(vehicle, Rb, wb, vb, taub, Rdes, wd, wd1)
    co = vehicle._coefficients
    Rc, wc = _components(R, matrix=True), _components(w)
    passive = _passive_torques(co, _components(v), Rc, wc)
    return _stack(_torque_law(co, _GainLists(gains), Rc, wc, _components(Rdes, matrix=True), _components(W), passive))


def _world_vectors(
    veh: QuadrotorParameters, Rb: FloatArray, wb: FloatArray, vb: FloatArray, taub: FloatArray,
    Rdes: FloatArray, wd: FloatArray, wd1: FloatArray,
) -> FloatArray:
    r"""``(..., 12)``: :math:`\bar R\bar\omega`, :math:`R_{des}\omega_d`, :math:`\bar R\bar\zeta`, :math:`R_{des}\dot\omega_d`.

    :math:`\bar\zeta = J^{-1}(S(J\bar\omega)\bar\omega - \tau_g - A\bar R^\top\bar v - C\bar\omega + \bar\tau)`
    is the plant's angular acceleration on the reference
    (:meth:`QuadrotorParameters.angular_acceleration`), the bracket of eq. (tau).
    """
    zeta = veh.angular_acceleration(vb, Rb, wb, taub)
    return np.concatenate([_mv(Rb, wb), _mv(Rdes, wd), _mv(Rb, zeta), _mv(Rdes, wd1)], axis=-1)


class _GainLists:
    """:class:`AttitudeGains` as nested lists (for the component form)."""

    __slots__ = ("K_omega", "K_R", "k")

    def __init__(self, gains: AttitudeGains) -> None:
        self.K_omega = gains.K_omega.tolist()
        self.K_R = gains.K_R.tolist()
        self.k = gains.k.tolist()


def _torque_law(
    co: _PlantCoefficients, gk: _GainLists, R9: Any, w: Any, Rdes9: Any, W: Any, passive: Any
) -> tuple[Any, Any, Any]:
    r"""Eq. (tau) in component form: the one implementation (:func:`attitude_torque` and the RK4 field).

    With :math:`\tilde R^\top = R^\top\bar R` and :math:`R_e^\top = R^\top R_{des}`
    the law applies :math:`\tilde R^\top`, :math:`R_e^\top` to the world-frame
    vectors ``W`` (:func:`_world_vectors`), and
    :math:`(S(\omega)\tilde R^\top - \tilde R^\top S(\bar\omega))\bar\omega = \omega\times\tilde R^\top\bar\omega`
    (:math:`S(\bar\omega)\bar\omega = 0`).  Term by term, no cancellation
    against the plant: the plant's own terms ``passive``
    (:func:`~mpccert.quadrotor._passive_torques`) are cancelled explicitly.
    """
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R9
    w0, w1, w2 = w
    # R~^T w_bar, R_e^T w_d, R~^T zeta_bar, R_e^T w_d_dot
    b0, b1, b2 = _c_mtv(R9, W[0], W[1], W[2])
    c0, c1, c2 = _c_mtv(R9, W[3], W[4], W[5])
    z0, z1, z2 = _c_mtv(R9, W[6], W[7], W[8])
    q0, q1, q2 = _c_mtv(R9, W[9], W[10], W[11])
    # the entries of R_e = R_des^T R that sum_i k_i e_i x (R_e^T e_i) needs
    d00, d01, d02, d10, d11, d12, d20, d21, d22 = Rdes9
    e01 = d00 * r01 + d10 * r11 + d20 * r21
    e02 = d00 * r02 + d10 * r12 + d20 * r22
    e10 = d01 * r00 + d11 * r10 + d21 * r20
    e12 = d01 * r02 + d11 * r12 + d21 * r22
    e20 = d02 * r00 + d12 * r10 + d22 * r20
    e21 = d02 * r01 + d12 * r11 + d22 * r21
    we0, we1, we2 = w0 - b0 - c0, w1 - b1 - c1, w2 - b2 - c2     # omega_e
    k1, k2, k3 = gk.k
    f0, f1, f2 = _c_mv(gk.K_omega, we0, we1, we2)
    g0, g1, g2 = _c_mv(gk.K_R, k2 * e12 - k3 * e21, k3 * e20 - k1 * e02, k1 * e01 - k2 * e10)
    (gy0, gy1, gy2), (a0, a1, a2), (cw0, cw1, cw2) = passive    # S(J w) w, A R^T v, C w
    x0, x1, x2 = _c_cross(w0, w1, w2, b0, b1, b2)                # (S(w)R~^T - R~^T S(w_bar)) w_bar
    h0, h1, h2 = _c_cross(we0, we1, we2, c0, c1, c2)             # S(w_e) R_e^T w_d
    j0, j1, j2 = _c_mv(co.J, z0 - x0 - h0 + q0, z1 - x1 - h1 + q1, z2 - x2 - h2 + q2)
    t0, t1, t2 = co.tau_g
    return (-f0 + g0 - gy0 + t0 + a0 + cw0 + j0,
            -f1 + g1 - gy1 + t1 + a1 + cw1 + j1,
            -f2 + g2 - gy2 + t2 + a2 + cw2 + j2)


# ----------------------------------------------------------------------------- the fused closed-loop field
class _Interval:
    """The time-varying data of one sampling interval on its half-step grid (2·substeps + 1 points).

    Stored as Python floats for :func:`_rates`: per half-step ``i`` the thrust
    ``T``, ``R_des = R̄ R_d`` (row-major) and the world-frame vectors
    ``R̄ω̄``, ``R_des ω_d``, ``R̄ ζ̄`` (``ζ̄ = J⁻¹(S(Jω̄)ω̄ − τ_g − AR̄ᵀv̄ − Cω̄ + τ̄)``,
    the bracket of eq. (tau)) and ``R_des ω̇_d``.
    """

    __slots__ = ("T", "Rdes", "W")

    def __init__(
        self, sp: InnerLoopSetpoint, traj: ReferenceTrajectory, sl: slice, veh: QuadrotorParameters
    ) -> None:
        Rb, wb, vb, taub = traj.rotation[sl], traj.angular_velocity[sl], traj.velocity[sl], traj.torque[sl]
        Rdes = sp.R_des
        W = _world_vectors(veh, Rb, wb, vb, taub, Rdes, sp.omega_d, sp.omega_d_dot)
        self.T = sp.thrust.tolist()
        self.Rdes = Rdes.reshape(-1, 9).tolist()
        self.W = W.tolist()


class _Rates:
    r"""The closed-loop vector field of plant eq. (dynamics) + law eq. (tau), on Python floats.

    The hot path of :func:`run_cascade`: 50 000 evaluations for a 25 s run,
    where small-array numpy calls would dominate.  It runs the same component-form
    functions as :func:`attitude_torque` (:func:`_torque_law`) and
    :meth:`QuadrotorParameters.derivative` (``_rigid_body_field``) on Python
    floats, so the formulas exist once.
    """

    __slots__ = ("co", "gk")

    def __init__(self, veh: QuadrotorParameters, gains: AttitudeGains) -> None:
        self.co = veh._coefficients
        self.gk = _GainLists(gains)

    def __call__(self, y: FloatArray, T: float, Rd: list[float], W: list[float]) -> tuple[FloatArray, list[float]]:
        c = y.tolist()
        v, R9, w = c[3:6], c[6:15], c[15:18]
        passive = _passive_torques(self.co, v, R9, w)
        tau = _torque_law(self.co, self.gk, R9, w, Rd, W, passive)
        return np.array(_rigid_body_field(self.co, v, R9, w, T, tau, passive)), list(tau)


_EYE_3_HALVES = 1.5 * np.eye(3)


def _project(y: FloatArray) -> None:
    """Two Newton–Schulz (Björck) steps towards the polar factor, ``R ← R(3I − RᵀR)/2``, in place.

    For ``R = Q(I + E)`` with ``Q`` in SO(3) and ``E`` symmetric and small,
    one step leaves an error ``O(‖E‖²)``, two ``O(‖E‖⁴)``: the drift of an
    RK4 step (``‖E‖ ≲ 1e-4`` even in the fastest refined intervals) is removed
    to round-off.  The determinant stays +1 (the iteration is continuous and
    never crosses a singular matrix for ``‖E‖ < 1``).
    """
    R = y[6:15].reshape(3, 3)
    R = R @ (_EYE_3_HALVES - 0.5 * (R.T @ R))
    y[6:15] = (R @ (_EYE_3_HALVES - 0.5 * (R.T @ R))).ravel()
