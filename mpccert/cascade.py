r"""The full cascade: outer-loop MPC, outer → inner conversion, inner-loop attitude control, rigid body.

The loop of the paper's case study, simulated on the nonlinear dynamics of
eq. (dynamics) (:mod:`mpccert.quadrotor`):

1. every :math:`h`, the MPC (:class:`~mpccert.mpc.TrackingMPC`) is given the
   measured error :math:`x_k = [\bar p - p,\ \bar v - v,\ a_d,\ \eta](t_k)`
   (true position and velocity, filter states) and returns :math:`u_k`,
   held over :math:`[t_k, t_{k+1})`;
2. the filter of eqs. (ad dynamic), (eta dynamic) gives :math:`a_d(t)`,
   :math:`\dot a_d`, :math:`\ddot a_d` in closed form (Appendix A,
   :func:`filter_jet`);
3. the thrust vector :math:`f = a_d + \bar T\bar z_B` gives the thrust
   :math:`T = \|f\|` (eq. thrust), the desired attitude :math:`R_{des}`
   (thrust axis :math:`f/\|f\|`, reference heading :math:`\bar\psi`) and its
   body rate and acceleration, exactly (:func:`inner_loop_setpoint`); in the
   paper's error coordinates :math:`R_d = \bar R^\top R_{des}`,
   :math:`\omega_d = \omega_{des} - R_d^\top\bar\omega`;
4. the torque is eq. (tau) (:func:`attitude_torque`), continuous in time;
5. the rigid body is integrated with fixed-step RK4, ``substeps`` steps per
   sample, and :math:`R` is projected back onto SO(3) after every step.

See ``docs/cascade.md`` for the derivations and the decisions.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import numpy.typing as npt

from ._validation import as_float_array, as_positive_int, as_scalar, as_square_psd
from .certificate import Check
from .errors import DimensionError, InvalidParameterError, MpcCertError
from .layout import ACCELERATION, FILTER, POSITION, STATE_DIM, VELOCITY
from .model import filter_coefficients
from .mpc import CONTROLLERS, MPCStep, TrackingMPC
from .quadrotor import QuadrotorParameters, RigidBodyState, rotation_angle, yaw_rotation
from .reference import ReferenceTrajectory, _attitude_jet_core
from .simulate import SimulationResult, run_length

__all__ = [
    "AttitudeGains",
    "CascadeError",
    "CascadeResult",
    "FilterJet",
    "InitialCondition",
    "InnerLoopSetpoint",
    "attitude_errors",
    "attitude_feedback",
    "attitude_torque",
    "cascade_summary",
    "filter_jet",
    "inner_loop_setpoint",
    "paper_table",
    "plot_cascade",
    "run_cascade",
    "simulate_cascade",
]

FloatArray = npt.NDArray[np.float64]

#: Default RK4 steps per MPC sample (dt = h/25 = 2 ms for the paper's h).
DEFAULT_SUBSTEPS = 25
#: Default largest turn of R_des per RK4 step [rad] before an interval is refined.
DEFAULT_MAX_TURN = 0.1
#: Default largest refinement level j (substeps · 2^j steps per interval).
DEFAULT_MAX_REFINEMENT = 10
#: ``T = ‖f‖`` below this is a thrust axis that cannot be defined.
_THRUST_TOL = 1e-9
#: Heading singularity threshold of the desired attitude, as in FlatReference.
_HEADING_TOL = 1e-9


class CascadeError(MpcCertError, RuntimeError):
    """The cascade cannot continue: the desired thrust vanished or the heading became singular."""


# ----------------------------------------------------------------------------- small linear algebra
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
    one_minus_alpha = -np.expm1(-tau / gamma)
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
    jet, heading = _attitude_jet_core(f, a1 + fbar1, a2 + fbar2, psi, psi1, psi2)
    bad = ~(jet.thrust > _THRUST_TOL) | ~(heading >= _HEADING_TOL)
    if np.any(bad):
        i = int(np.argmax(bad))
        where = f"t = {float(t[i])!r}" if t is not None else f"index {i}"
        raise CascadeError(
            f"the desired attitude is undefined at {where}: ||a_d + T_bar z_bar_B|| = "
            f"{float(jet.thrust[i]):.3g}, ||y_c x z_B|| = {float(heading[i]):.3g}. The thrust "
            f"vector vanished or became horizontal along the heading; keep a_d inside rho(t)."
        )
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
      (:func:`~mpccert.reference.heading_attitude_jet`);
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
    CascadeError
        :math:`\|f\| \le 10^{-9}` or the heading construction is singular.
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


# ----------------------------------------------------------------------------- inner loop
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
    veh = vehicle
    J, A, C, tg = veh.J, veh.A, veh.C, veh.tau_g
    Rt = _mtm(Rb, R)
    Re = _mtm(Rd, Rt)
    RtT_wb = _mtv(Rt, wb)
    ReT_wd = _mtv(Re, wd)
    we = w - RtT_wb - ReT_wd
    Jw = _mv(J, w)
    Jwb = _mv(J, wb)
    ref_rate = _mv(veh.J_inv, _cross(Jwb, wb) - tg - _mv(A, _mtv(Rb, vb)) - _mv(C, wb) + taub)
    bracket = (_cross(w, RtT_wb) - _mtv(Rt, _cross(wb, wb))) + _cross(we, ReT_wd) - _mtv(Re, wd1)
    return (
        attitude_feedback(gains, Re, we)
        - _cross(Jw, w) + tg + _mv(A, _mtv(R, v)) + _mv(C, w)
        + _mv(J, _mtv(Rt, ref_rate))
        - _mv(J, bracket)
    )


# ----------------------------------------------------------------------------- initial condition
@dataclass(frozen=True, eq=False)
class InitialCondition:
    r"""The initial state of the cascade: the rigid body and the filter.

    Parameters
    ----------
    body : RigidBodyState
        :math:`(p, v, R, \omega)(0)`.
    a_d, eta : (3,) array_like, default 0
        :math:`a_d(0)`, :math:`\eta(0)`.  Theorem 2 needs both in
        :math:`\mathscr U_{0|0}`; 0 always is.  (Checked along the run, see
        :meth:`CascadeResult.checks`.)
    """

    body: RigidBodyState
    a_d: FloatArray = field(default_factory=lambda: np.zeros(3))
    eta: FloatArray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        if not isinstance(self.body, RigidBodyState):
            raise InvalidParameterError(
                f"body must be a RigidBodyState; got {type(self.body).__name__}."
            )
        for name in ("a_d", "eta"):
            arr = as_float_array(name, getattr(self, name), (3,)).copy()
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @classmethod
    def at_rest(
        cls, reference: Any, position: npt.ArrayLike = (0.0, 0.0, 0.0), *, yaw: float | None = None
    ) -> InitialCondition:
        r"""At rest at ``position``, level, heading ``yaw`` (default :math:`\bar\psi(0)`), :math:`a_d = \eta = 0`.

        The default initial condition of :func:`simulate_cascade` (the paper
        does not state one): at the world origin.
        """
        psi = float(reference.yaw(0.0)[0]) if yaw is None else as_scalar("yaw", yaw)
        return cls(RigidBodyState.at_rest(position, psi))

    @classmethod
    def from_scenario(cls, scenario: Any) -> InitialCondition:
        """The ``[simulation]`` section of a scenario (keys ``initial_*``)."""
        sim = scenario.values["simulation"]
        yaw = sim["initial_yaw"]
        psi = float(scenario.reference().yaw(0.0)[0]) if yaw is None else float(yaw)
        body = RigidBodyState(
            p=sim["initial_position"], v=sim["initial_velocity"], R=yaw_rotation(psi),
            omega=sim["initial_angular_velocity"],
        )
        return cls(body)

    def error_state(self, reference: Any) -> FloatArray:
        r"""The MPC's measured :math:`x_0 = [\bar p(0) - p(0),\ \bar v(0) - v(0),\ a_d(0),\ \eta(0)]`."""
        x = np.zeros(STATE_DIM)
        x[POSITION] = reference.position(0.0)[0] - self.body.p
        x[VELOCITY] = reference.velocity(0.0)[0] - self.body.v
        x[ACCELERATION] = self.a_d
        x[FILTER] = self.eta
        return x


# ----------------------------------------------------------------------------- result
@dataclass(frozen=True, eq=False)
class CascadeResult:
    r"""A closed-loop run of the full cascade.

    The outer-loop figures are those of a :class:`~mpccert.simulate.SimulationResult`
    (:attr:`outer`), built from the cascade's own samples: the *measured*
    errors :math:`x_k` (true :math:`p, v`), the applied inputs, the solver
    outcomes and the exact inter-sample :math:`a_d(t)` and thrust
    :math:`T(t)` on the half-step grid.  The rigid-body and inner-loop
    signals are on the RK4 grid :math:`t_j = j\,h/\text{substeps}`.

    Attributes
    ----------
    outer : SimulationResult
        ``rmse``, ``rmse_combined``, ``min_polytope_margin``,
        ``min_ball_margin``, ``min_thrust``, ``max_thrust``,
        ``max_cost_increase``, ``fallbacks``, ``inaccurate``, statuses and
        solve times, delegated below.
    t : (n,) ndarray
        The RK4 nodes (uniform ``h/substeps`` except in refined intervals).
    p, v, omega : (n, 3) ndarray
        Position, velocity, body rate.
    R : (n, 3, 3) ndarray
        Attitude (projected onto SO(3) after each step).
    p_ref : (n, 3) ndarray
        :math:`\bar p(t)`.
    thrust : (n,) ndarray
        Applied :math:`T(t) = \|a_d + \bar T\bar z_B\|`.
    torque : (n, 3) ndarray
        Applied :math:`\tau(t)`, eq. (tau) (right-continuous at the samples).
    attitude_error : (n,) ndarray
        Angle of :math:`R_e = R_d^\top\tilde R = R_{des}^\top R` [rad].
    attitude_error_norm : (n,) ndarray
        :math:`\|R_e - I\|_F`.
    rate_error : (n,) ndarray
        :math:`\|\omega_e\|` [rad/s].
    so3_error : float
        :math:`\max_t \|R^\top R - I\|_F`.
    det_error : float
        :math:`\max_t |\det R - 1|`.
    initial_admissible : bool
        :math:`a_d(0), \eta(0) \in \mathscr U_{0|0}` (Theorem 2's assumption).
    substeps : int
        Base RK4 steps per sample.
    dt : float
        Base RK4 step ``h/substeps`` [s].
    max_turn : float
        Largest turn of :math:`R_{des}` per RK4 step before refinement [rad].
    substeps_per_interval : (K,) int ndarray
        RK4 steps actually taken in each sampling interval (``substeps·2^j``).
    unresolved_intervals : int
        Intervals where even the finest grid left a turn above ``max_turn``.
    vehicle : QuadrotorParameters
    gains : AttitudeGains
    initial : InitialCondition
    wall_s : float
        Wall time of the run [s] (MPC, set-points, integration).
    """

    outer: SimulationResult
    t: FloatArray
    p: FloatArray
    v: FloatArray
    R: FloatArray
    omega: FloatArray
    p_ref: FloatArray
    thrust: FloatArray
    torque: FloatArray
    attitude_error: FloatArray
    attitude_error_norm: FloatArray
    rate_error: FloatArray
    so3_error: float
    det_error: float
    initial_admissible: bool
    substeps: int
    dt: float
    max_turn: float
    substeps_per_interval: npt.NDArray[np.int64]
    unresolved_intervals: int
    vehicle: QuadrotorParameters
    gains: AttitudeGains
    initial: InitialCondition
    wall_s: float

    # ------------------------------------------------------------ delegated outer-loop figures
    @property
    def controller(self) -> str:
        """The controller label (``"c-mpc"``, ``"d-mpc"``, ``"baseline"``)."""
        return self.outer.controller

    @property
    def rmse(self) -> FloatArray:
        r"""RMSE of :math:`\tilde p = \bar p - p` per axis over the samples :math:`t_k` [m]."""
        return self.outer.rmse

    @property
    def rmse_combined(self) -> float:
        r""":math:`\|\text{rmse}\|_2` [m], the paper's "Comb. RMSE"."""
        return self.outer.rmse_combined

    @property
    def min_polytope_margin(self) -> float:
        r""":math:`\min_t[\rho_{0|k} - \max_j|f_j^\top a_d(t)|]`, inter-sample (Lemma 1)."""
        return self.outer.min_polytope_margin

    @property
    def min_ball_margin(self) -> float:
        r""":math:`\min_t[\rho(t) - \|a_d(t)\|]`, inter-sample (eq. TV cons coupled)."""
        return self.outer.min_ball_margin

    @property
    def min_thrust(self) -> float:
        r""":math:`\min_t T(t)` on the half-step grid [m/s²]."""
        return self.outer.min_thrust

    @property
    def max_thrust(self) -> float:
        r""":math:`\max_t T(t)` on the half-step grid [m/s²]."""
        return self.outer.max_thrust

    @property
    def thrust_margins(self) -> tuple[float, float]:
        r"""``(min_t T − 0, T_max − max_t T)``: the room left in eq. (constraint) [m/s²]."""
        return self.outer.min_thrust, self.outer.T_max - self.outer.max_thrust

    @property
    def max_cost_increase(self) -> float:
        r"""The largest :math:`J^*(x_{k+1}) - J^*(x_k)` along the run."""
        return self.outer.max_cost_increase

    @property
    def fallbacks(self) -> int:
        """Number of MPC steps that used the fallback :math:`\\mathrm{sat}(Kx_k)`."""
        return self.outer.fallbacks

    @property
    def inaccurate(self) -> int:
        """Number of MPC steps whose solver status was not optimal."""
        return self.outer.inaccurate

    @property
    def status(self) -> tuple[str, ...]:
        """Solver status per MPC step."""
        return self.outer.status

    @property
    def solve_s(self) -> FloatArray:
        """MPC solve time per step [s]."""
        return self.outer.solve_s

    @property
    def median_solve_ms(self) -> float:
        """Median MPC solve time [ms]."""
        return float(np.median(self.outer.solve_s) * 1e3)

    @property
    def rk4_steps(self) -> int:
        """Number of RK4 steps taken."""
        return int(np.sum(self.substeps_per_interval))

    @property
    def refined_intervals(self) -> int:
        """Number of sampling intervals integrated with more than ``substeps`` RK4 steps."""
        return int(np.sum(self.substeps_per_interval > self.substeps))

    def max_attitude_error_final(self, window: float = 1.0) -> float:
        """The largest attitude-error angle over the last ``window`` seconds [rad]."""
        w = as_scalar("window", window, positive=True)
        sel = self.t >= self.t[-1] - w - 1e-12
        return float(np.max(self.attitude_error[sel]))

    def checks(
        self,
        *,
        constraint_tol: float = 1e-7,
        so3_tol: float = 1e-10,
        attitude_tol: float = 1e-4,
        window: float = 1.0,
    ) -> tuple[Check, ...]:
        r"""The cascade's claims along this run.

        Parameters
        ----------
        constraint_tol : float, optional
            Slack on the thrust and :math:`a_d` constraints [m/s²]; default
            1e-7, above the interior-point solver's feasibility tolerance
            (D-MPC's polytope rows hold to about -1.4e-9 on the paper run).
        so3_tol : float, optional
            Allowed :math:`\max_t\|R^\top R - I\|_F` and :math:`|\det R - 1|`; default 1e-10.
        attitude_tol : float, optional
            The attitude error "has converged" when its angle stays below this
            over the last ``window`` seconds [rad]; default 1e-4.
        window : float, optional
            [s]; default 1.

        Returns
        -------
        tuple of Check
        """
        cmp = Check.compare
        o = self.outer
        return (
            cmp("thrust T(t) >= 0 (minimum, inter-sample)", "eq. (constraint)", o.min_thrust, ">=", -constraint_tol, key="thrust_min"),
            cmp("thrust T(t) <= T_max (maximum, inter-sample)", "eq. (constraint)", o.max_thrust, "<=", o.T_max + constraint_tol, key="thrust_max"),
            cmp("a_d(t) inside rho_0|k P between samples (worst margin)", "Lemma 1", o.min_polytope_margin, ">=", -constraint_tol, key="polytope_inter_sample"),
            cmp("||a_d(t)|| <= rho(t) between samples (worst margin)", "eq. (TV cons coupled)", o.min_ball_margin, ">=", -constraint_tol, key="ball_inter_sample"),
            cmp("a_d(0), eta(0) in U_0|0 (1 = yes)", "Theorem 2", float(self.initial_admissible), ">=", 1.0, key="initial_admissible"),
            cmp("R(t) on SO(3): max ||R^T R - I||", "eq. (Rotation)", self.so3_error, "<=", so3_tol, key="so3_orthogonal"),
            cmp("R(t) on SO(3): max |det R - 1|", "eq. (Rotation)", self.det_error, "<=", so3_tol, key="so3_determinant"),
            cmp(f"attitude error angle over the last {window:g} s [rad]", "inner loop (UaGAS)",
                self.max_attitude_error_final(window), "<=", attitude_tol, key="attitude_converges"),
            cmp("intervals where R_des turns more than max_turn per RK4 step", "integrator",
                float(self.unresolved_intervals), "<=", 0.0, key="turns_resolved"),
            cmp("steps without an optimal solve", "solver outcome", float(o.not_optimal), "<=", 0.0, key="solver_optimal"),
        )


# ----------------------------------------------------------------------------- simulation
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
        Jwb = wb @ veh.J.T
        zeta = (np.cross(Jwb, wb) - veh.tau_g - np.einsum("nji,nj->ni", Rb, vb) @ veh.A.T
                - wb @ veh.C.T + taub) @ veh.J_inv.T
        Rdes = sp.R_des
        W = np.concatenate(
            [_mv(Rb, wb), _mv(Rdes, sp.omega_d), _mv(Rb, zeta), _mv(Rdes, sp.omega_d_dot)], axis=1
        )
        self.T = sp.thrust.tolist()
        self.Rdes = Rdes.reshape(-1, 9).tolist()
        self.W = W.tolist()


class _Rates:
    r"""The closed-loop vector field of plant eq. (dynamics) + law eq. (tau), on Python floats.

    The hot path of :func:`run_cascade`: 50 000 evaluations for a 25 s run,
    where small-array numpy calls would dominate.  It evaluates eq. (tau) and
    eq. (angularvalocity) term by term (no cancellation between them), using
    :math:`\tilde R^\top = R^\top\bar R` and :math:`R_e^\top = R^\top R_{des}`
    to apply :math:`\tilde R^\top`, :math:`R_e^\top` to world-frame vectors, and
    :math:`(S(\omega)\tilde R^\top - \tilde R^\top S(\bar\omega))\bar\omega = \omega\times\tilde R^\top\bar\omega`
    (:math:`S(\bar\omega)\bar\omega = 0`).  ``tests/test_cascade.py`` checks
    it against :func:`attitude_torque` and :meth:`QuadrotorParameters.derivative`.
    """

    def __init__(self, veh: QuadrotorParameters, gains: AttitudeGains) -> None:
        self.J = veh.J.tolist()
        self.Ji = veh.J_inv.tolist()
        self.A = veh.A.tolist()
        self.C = veh.C.tolist()
        self.Kw = gains.K_omega.tolist()
        self.KR = gains.K_R.tolist()
        self.k = gains.k.tolist()
        self.tg = veh.tau_g.tolist()
        self.g = float(veh.g)
        self.d = veh.drag.tolist()

    def __call__(self, y: FloatArray, T: float, Rd: list[float], W: list[float]) -> tuple[FloatArray, list[float]]:
        p0, p1, p2, v0, v1, v2, r00, r01, r02, r10, r11, r12, r20, r21, r22, w0, w1, w2 = y.tolist()

        def mv(M: list[list[float]], x0: float, x1: float, x2: float) -> tuple[float, float, float]:
            a, b, c = M
            return (a[0] * x0 + a[1] * x1 + a[2] * x2, b[0] * x0 + b[1] * x1 + b[2] * x2,
                    c[0] * x0 + c[1] * x1 + c[2] * x2)

        def rt(x0: float, x1: float, x2: float) -> tuple[float, float, float]:  # R^T x
            return (r00 * x0 + r10 * x1 + r20 * x2, r01 * x0 + r11 * x1 + r21 * x2,
                    r02 * x0 + r12 * x1 + r22 * x2)

        def cross(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, float, float]:
            return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0

        # R~^T w_bar, R_e^T w_d, R~^T zeta_bar, R_e^T w_d_dot, R^T v
        b0, b1, b2 = rt(W[0], W[1], W[2])
        c0, c1, c2 = rt(W[3], W[4], W[5])
        z0, z1, z2 = rt(W[6], W[7], W[8])
        q0, q1, q2 = rt(W[9], W[10], W[11])
        u0, u1, u2 = rt(v0, v1, v2)
        # R_e = R_des^T R
        d00, d01, d02, d10, d11, d12, d20, d21, d22 = Rd
        e00 = d00 * r00 + d10 * r10 + d20 * r20
        e01 = d00 * r01 + d10 * r11 + d20 * r21
        e02 = d00 * r02 + d10 * r12 + d20 * r22
        e10 = d01 * r00 + d11 * r10 + d21 * r20
        e12 = d01 * r02 + d11 * r12 + d21 * r22
        e20 = d02 * r00 + d12 * r10 + d22 * r20
        e21 = d02 * r01 + d12 * r11 + d22 * r21
        # omega_e and sum_i k_i e_i x (R_e^T e_i)
        we0, we1, we2 = w0 - b0 - c0, w1 - b1 - c1, w2 - b2 - c2
        k1, k2, k3 = self.k
        s0 = k2 * e12 - k3 * e21
        s1 = k3 * e20 - k1 * e02
        s2 = k1 * e01 - k2 * e10
        f0, f1, f2 = mv(self.Kw, we0, we1, we2)
        g0, g1, g2 = mv(self.KR, s0, s1, s2)
        Jw0, Jw1, Jw2 = mv(self.J, w0, w1, w2)
        gy0, gy1, gy2 = cross(Jw0, Jw1, Jw2, w0, w1, w2)          # S(J w) w
        a0, a1, a2 = mv(self.A, u0, u1, u2)                        # A R^T v
        cw0, cw1, cw2 = mv(self.C, w0, w1, w2)                     # C w
        x0, x1, x2 = cross(w0, w1, w2, b0, b1, b2)                 # (S(w)R~^T - R~^T S(w_bar)) w_bar
        h0, h1, h2 = cross(we0, we1, we2, c0, c1, c2)              # S(w_e) R_e^T w_d
        j0, j1, j2 = mv(self.J, z0 - x0 - h0 + q0, z1 - x1 - h1 + q1, z2 - x2 - h2 + q2)
        t0, t1, t2 = self.tg
        tau0 = -f0 + g0 - gy0 + t0 + a0 + cw0 + j0
        tau1 = -f1 + g1 - gy1 + t1 + a1 + cw1 + j1
        tau2 = -f2 + g2 - gy2 + t2 + a2 + cw2 + j2
        # plant, eq. (angularvalocity)
        wd0, wd1, wd2 = mv(self.Ji, gy0 - t0 - a0 - cw0 + tau0, gy1 - t1 - a1 - cw1 + tau1, gy2 - t2 - a2 - cw2 + tau2)
        dx, dy, dz = self.d
        out = np.array([
            v0, v1, v2,
            -T * r02 - dx * v0, -T * r12 - dy * v1, self.g - T * r22 - dz * v2,
            # row a of R S(w) is (row a of R) x w
            r01 * w2 - r02 * w1, r02 * w0 - r00 * w2, r00 * w1 - r01 * w0,
            r11 * w2 - r12 * w1, r12 * w0 - r10 * w2, r10 * w1 - r11 * w0,
            r21 * w2 - r22 * w1, r22 * w0 - r20 * w2, r20 * w1 - r21 * w0,
            wd0, wd1, wd2,
        ])
        return out, [tau0, tau1, tau2]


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


def _outer_result(**values: Any) -> SimulationResult:
    """A :class:`SimulationResult` from the cascade's samples (only the fields it declares)."""
    names = {f.name for f in dataclasses.fields(SimulationResult)}
    missing = [f.name for f in dataclasses.fields(SimulationResult)
               if f.name not in values and f.default is dataclasses.MISSING
               and f.default_factory is dataclasses.MISSING]
    if missing:  # pragma: no cover - a change of SimulationResult this module does not know
        raise MpcCertError(f"SimulationResult needs fields the cascade does not provide: {missing}.")
    return SimulationResult(**{k: v for k, v in values.items() if k in names})


def _slice_reference(traj: ReferenceTrajectory, sl: slice) -> ReferenceTrajectory:
    values = {f.name: getattr(traj, f.name) for f in dataclasses.fields(ReferenceTrajectory)}
    return ReferenceTrajectory(**{k: (v[sl] if isinstance(v, np.ndarray) else v) for k, v in values.items()})


def _interval_setpoint(
    traj: ReferenceTrajectory, a_d: FloatArray, eta: FloatArray, u: FloatArray, tau: FloatArray, gamma: float
) -> tuple[FilterJet, InnerLoopSetpoint]:
    fj = _filter_jet(a_d, eta, u, tau, gamma)
    sp = _setpoint(
        fj.a_d, fj.a_d_dot, fj.a_d_ddot,
        traj.thrust_vector, traj.thrust_vector_rate, traj.thrust_vector_acceleration,
        traj.yaw, traj.yaw_rate, traj.yaw_acceleration,
        traj.rotation, traj.angular_velocity, traj.angular_acceleration, traj.t,
    )
    return fj, sp


def _max_turn(R: FloatArray) -> float:
    """The largest rotation angle between consecutive attitudes of ``R`` (n, 3, 3) [rad]."""
    return float(np.max(rotation_angle(_mtm(R[:-1], R[1:]))))


def run_cascade(
    mpc: TrackingMPC,
    reference: Any,
    margin: Any,
    vehicle: QuadrotorParameters,
    initial: InitialCondition,
    *,
    gains: AttitudeGains | None = None,
    steps: int | None = None,
    substeps: int = DEFAULT_SUBSTEPS,
    max_turn: float = DEFAULT_MAX_TURN,
    max_refinement: int = DEFAULT_MAX_REFINEMENT,
    controller: str = "",
    disturbance: Any = None,
) -> CascadeResult:
    r"""Simulate the cascade with a compiled MPC (the low-level tier of :func:`simulate_cascade`).

    Parameters
    ----------
    mpc : TrackingMPC
        The outer-loop controller; its certificate supplies :math:`h`,
        :math:`\gamma`, the polytope and the radii :math:`\rho(k)`.  Any object
        with the same ``certificate``, ``steps``, ``backend`` and
        ``step(x, k) -> MPCStep`` works (e.g. a replay of recorded inputs).
    reference : FlatReference
        The reference; must be feasible for ``vehicle`` (same ``g``, drag).
    margin : ThrustMargin
        The *time-varying* :math:`\rho(t)` (also for the Baseline), for the
        inter-sample ball margin.
    vehicle : QuadrotorParameters
    initial : InitialCondition
    gains : AttitudeGains, optional
        Default :meth:`AttitudeGains.paper`.
    steps : int, optional
        MPC steps ``K``; default every step the radii cover.
    substeps : int, optional
        RK4 steps per sample, default 25 (``dt = h/25``).
    max_turn : float, optional
        Largest rotation of the desired attitude :math:`R_{des}` over one RK4
        step [rad], default 0.1.  An interval on which :math:`R_{des}` turns
        faster (near the heading singularity of the construction, where
        :math:`\omega_{des}` spikes) is integrated with ``substeps·2^j`` steps,
        the smallest ``j`` that meets the bound (see Notes).
    max_refinement : int, optional
        Largest ``j``; default 10.  Intervals that reach it are counted in
        :attr:`CascadeResult.unresolved_intervals`.
    controller : str, optional
        A label.
    disturbance : PlantDisturbance, optional
        A disturbed plant (:class:`mpccert.sweeps.PlantDisturbance`: wind,
        gusts, drag and thrust-gain mismatch on the body, a delayed attitude
        torque, measurement noise); the controllers keep the nominal model.
        Default: the nominal plant.

    Returns
    -------
    CascadeResult

    Raises
    ------
    CascadeError
        The desired thrust vector vanished (cannot happen while
        :math:`\|a_d\| \le \rho(t) \le \bar T - \delta` with :math:`\delta > 0`).

    Notes
    -----
    Within an interval the step is fixed, and every time-varying input of the
    vector field (:math:`T`, :math:`R_{des}`, :math:`\omega_d`, :math:`\dot\omega_d`,
    the reference) is evaluated exactly at the RK4 stage times (the half-step
    grid), so the interval's :math:`u_k` enters without any interpolation.
    The set-points of an interval are known before it is integrated (they
    depend on :math:`u_k` and the reference only), which is what makes the
    refinement test possible: the turn of :math:`R_{des}` between consecutive
    half-step points must not exceed ``max_turn / 2``, and a flip hidden
    between two points shows up as a large turn, triggering a finer grid.
    """
    if not isinstance(vehicle, QuadrotorParameters):
        raise InvalidParameterError(f"vehicle must be a QuadrotorParameters; got {type(vehicle).__name__}.")
    if not isinstance(initial, InitialCondition):
        raise InvalidParameterError(f"initial must be an InitialCondition; got {type(initial).__name__}.")
    gains = AttitudeGains.paper(vehicle) if gains is None else gains
    if not isinstance(gains, AttitudeGains):
        raise InvalidParameterError(f"gains must be an AttitudeGains; got {type(gains).__name__}.")
    M = as_positive_int("substeps", substeps)
    turn = as_scalar("max_turn", max_turn, positive=True)
    if isinstance(max_refinement, bool) or not isinstance(max_refinement, (int, np.integer)) or max_refinement < 0:
        raise InvalidParameterError(f"max_refinement must be an integer >= 0; got {max_refinement!r}.")
    K = run_length(mpc, steps)
    cert = mpc.certificate
    model = cert.model
    h, gamma = model.h, model.gamma
    F = cert.polytope.rows
    dt = h / M
    t_start = time.perf_counter()

    # the reference on the whole base half-step grid, once
    t_half = np.arange(2 * M * K + 1) * (0.5 * dt)
    traj = reference.trajectory(t_half, vehicle)
    rates = _Rates(vehicle, gains)
    if disturbance is not None:  # the sweep's robustness hook (mpccert._sweep_disturbance)
        disturbance.cascade_start(vehicle, K, h)
        field = disturbance.cascade_field(rates)
    else:
        def field(y: FloatArray, T: float, Rd: Any, W: Any, t: float, node: bool = False) -> Any:
            return rates(y, T, Rd, W)

    b = initial.body
    y = np.concatenate([b.p, b.v, b.R.ravel(), b.omega])
    a_d, eta = initial.a_d.copy(), initial.eta.copy()
    rho0 = float(cert.rho_k[0])
    initial_ok = bool(np.max(np.abs(F @ a_d)) <= rho0 and np.max(np.abs(F @ eta)) <= rho0)

    xs = np.empty((K + 1, STATE_DIM))
    us = np.empty((K, 3))
    status: list[str] = []
    raw: list[str] = []
    paths: list[Any] = []
    fallback = np.zeros(K, dtype=bool)
    solve_s = np.empty(K)
    iters = np.empty(K, dtype=np.int64)
    cost = np.empty(K)
    n_sub = np.empty(K, dtype=np.int64)
    unresolved = 0
    # per-interval pieces, concatenated at the end
    t_parts: list[FloatArray] = []
    y_parts: list[FloatArray] = []
    tau_parts: list[FloatArray] = []
    T_parts: list[FloatArray] = []
    Rb_parts: list[FloatArray] = []
    wb_parts: list[FloatArray] = []
    pr_parts: list[FloatArray] = []
    Rd_parts: list[FloatArray] = []
    wd_parts: list[FloatArray] = []
    tf_parts: list[FloatArray] = []
    ad_parts: list[FloatArray] = []
    Tf_parts: list[FloatArray] = []
    rad_parts: list[FloatArray] = []

    def measured(k: int, y: FloatArray) -> FloatArray:
        i = 2 * M * k
        x = np.empty(STATE_DIM)
        x[POSITION] = traj.position[i] - y[0:3]
        x[VELOCITY] = traj.velocity[i] - y[3:6]
        x[ACCELERATION] = a_d
        x[FILTER] = eta
        return x if disturbance is None else disturbance.measure(k, x)

    for k in range(K):
        xs[k] = measured(k, y)
        st: MPCStep = mpc.step(xs[k], k)
        u = np.asarray(st.u, dtype=np.float64)
        us[k] = u
        status.append(st.status)
        raw.append(st.raw_status)
        paths.append(st.path)
        fallback[k] = st.fallback
        solve_s[k] = st.solve_s
        iters[k] = st.iterations
        cost[k] = st.cost

        # set-points on the interval's half-step grid, refined where R_des turns fast
        Mk, level = M, 0
        tr = _slice_reference(traj, slice(2 * M * k, 2 * M * (k + 1) + 1))
        tau_local = np.arange(2 * Mk + 1) * (0.5 * h / Mk)
        fj, sp = _interval_setpoint(tr, a_d, eta, u, tau_local, gamma)
        while _max_turn(sp.R_des) > 0.5 * turn and level < max_refinement:
            level += 1
            Mk = M * 2**level
            tau_local = np.arange(2 * Mk + 1) * (0.5 * h / Mk)
            tr = reference.trajectory(k * h + tau_local, vehicle)
            fj, sp = _interval_setpoint(tr, a_d, eta, u, tau_local, gamma)
        if _max_turn(sp.R_des) > 0.5 * turn:
            unresolved += 1
        n_sub[k] = Mk
        dtk = h / Mk
        half_dt, sixth_dt = 0.5 * dtk, dtk / 6.0

        d = _Interval(sp, tr, slice(None), vehicle)
        T_i, Rdes_i, W_i = d.T, d.Rdes, d.W
        ys_k = np.empty((Mk, 18))
        taus_k = np.empty((Mk, 3))
        for j in range(Mk):
            i = 2 * j
            ys_k[j] = y
            tj = k * h + j * dtk
            k1, tau = field(y, T_i[i], Rdes_i[i], W_i[i], tj, True)
            taus_k[j] = tau
            k2, _ = field(y + half_dt * k1, T_i[i + 1], Rdes_i[i + 1], W_i[i + 1], tj + half_dt)
            k3, _ = field(y + half_dt * k2, T_i[i + 1], Rdes_i[i + 1], W_i[i + 1], tj + half_dt)
            k4, _ = field(y + dtk * k3, T_i[i + 2], Rdes_i[i + 2], W_i[i + 2], tj + dtk)
            y = y + sixth_dt * (k1 + 2.0 * (k2 + k3) + k4)
            _project(y)
        nodes = slice(0, 2 * Mk, 2)
        t_parts.append(k * h + tau_local[nodes])
        y_parts.append(ys_k)
        tau_parts.append(taus_k)
        T_parts.append(sp.thrust[nodes])
        Rb_parts.append(tr.rotation[nodes])
        wb_parts.append(tr.angular_velocity[nodes])
        pr_parts.append(tr.position[nodes])
        Rd_parts.append(sp.R_d[nodes])
        wd_parts.append(sp.omega_d[nodes])
        tf_parts.append(k * h + tau_local)
        ad_parts.append(fj.a_d)
        Tf_parts.append(sp.thrust)
        rad_parts.append(np.full(tau_local.size, float(cert.rho_k[k])))
        a_d, eta = fj.a_d[-1].copy(), fj.eta[-1].copy()
        if k == K - 1:  # the final node, with the last interval's set-points
            _, tau = rates(y, T_i[-1], Rdes_i[-1], W_i[-1])
            t_parts.append(np.array([K * h]))
            y_parts.append(y[None, :].copy())
            tau_parts.append(np.array([tau]))
            T_parts.append(sp.thrust[-1:])
            Rb_parts.append(tr.rotation[-1:])
            wb_parts.append(tr.angular_velocity[-1:])
            pr_parts.append(tr.position[-1:])
            Rd_parts.append(sp.R_d[-1:])
            wd_parts.append(sp.omega_d[-1:])
    xs[K] = measured(K, y)

    # figures on the RK4 grid
    t_nodes = np.concatenate(t_parts)
    ys = np.concatenate(y_parts)
    n = t_nodes.size
    p, v = ys[:, 0:3], ys[:, 3:6]
    R = ys[:, 6:15].reshape(n, 3, 3)
    w = ys[:, 15:18]
    taus = np.concatenate(tau_parts)
    T_nodes = np.concatenate(T_parts)
    p_ref = np.concatenate(pr_parts)
    _, Re, we = attitude_errors(R, w, np.concatenate(Rb_parts), np.concatenate(wb_parts),
                                np.concatenate(Rd_parts), np.concatenate(wd_parts))
    att = rotation_angle(Re)
    att_norm = np.linalg.norm(Re - np.eye(3), axis=(1, 2))
    rate_err = np.linalg.norm(we, axis=1)
    so3 = float(np.max(np.linalg.norm(np.swapaxes(R, 1, 2) @ R - np.eye(3), axis=(1, 2))))
    det = float(np.max(np.abs(np.linalg.det(R) - 1.0)))

    # the outer-loop figures, as a SimulationResult of the measured samples
    t_fine = np.concatenate(tf_parts)
    ad = np.concatenate(ad_parts)
    rho_fine = margin.rho(t_fine)
    radius = np.concatenate(rad_parts)
    gauge = np.max(np.abs(ad @ F.T), axis=1)
    thrust_fine = np.concatenate(Tf_parts)
    stage = np.einsum("ij,jk,ik->i", xs[:K], cert.Q, xs[:K]) + np.einsum("ij,jk,ik->i", us, cert.R, us)
    V = cert.terminal_cost(xs)
    wall = time.perf_counter() - t_start
    arrays = (xs, us, fallback, solve_s, iters, cost, ad, t_fine, rho_fine, radius, gauge, thrust_fine,
              stage, V, t_nodes, p, v, R, w, T_nodes, taus, att, att_norm, rate_err, p_ref, n_sub)
    for arr in arrays:
        arr.setflags(write=False)
    outer = _outer_result(
        controller=controller, backend=mpc.backend, t=h * np.arange(K + 1), x=xs, u=us,
        status=tuple(status), raw_status=tuple(raw), fallback=fallback, solve_s=solve_s,
        iterations=iters, cost=cost, stage=stage, V=V, t_fine=t_fine, a_d_fine=ad, rho_fine=rho_fine,
        constraint_radius_fine=radius, polytope_gauge_fine=gauge, thrust_fine=thrust_fine,
        T_max=vehicle.T_max, delta=margin.delta, wall_s=wall, extra={"cascade": True, "substeps": M},
        path=tuple(paths),
    )
    return CascadeResult(
        outer=outer, t=t_nodes, p=p, v=v, R=R, omega=w, p_ref=p_ref, thrust=T_nodes, torque=taus,
        attitude_error=att, attitude_error_norm=att_norm, rate_error=rate_err, so3_error=so3,
        det_error=det, initial_admissible=initial_ok, substeps=M, dt=dt, max_turn=turn,
        substeps_per_interval=n_sub, unresolved_intervals=unresolved, vehicle=vehicle, gains=gains,
        initial=initial, wall_s=wall,
    )


def simulate_cascade(
    scenario: Any,
    *,
    controller: str = "c-mpc",
    x_initial: InitialCondition | None = None,
    duration: float | None = None,
    substeps: int | None = None,
    max_turn: float = DEFAULT_MAX_TURN,
    gains: AttitudeGains | None = None,
    backend: str = "fast",
    solver_settings: Any = None,
    disturbance: Any = None,
) -> CascadeResult:
    r"""Simulate the full cascade of a scenario under one of the paper's controllers.

    Parameters
    ----------
    scenario : Scenario
        E.g. :func:`~mpccert.scenario.paper_scenario`; supplies the reference,
        the vehicle (:meth:`Scenario.vehicle`), the thrust margin, the
        certificate and the ``[inner_loop]`` and ``[simulation]`` settings.
    controller : {"c-mpc", "d-mpc", "baseline"}, optional
        Default ``"c-mpc"`` (see :data:`~mpccert.mpc.CONTROLLERS`).
    x_initial : InitialCondition, optional
        Default :meth:`InitialCondition.from_scenario` (at rest at the world
        origin, level, heading :math:`\bar\psi(0)`, :math:`a_d = \eta = 0`
        unless the scenario's ``[simulation]`` says otherwise).
    duration : float, optional
        Length of the run [s], a whole number of samples, at most the
        scenario's ``duration``; default the scenario's.
    substeps : int, optional
        RK4 steps per sample; default ``simulation.substeps`` (25).
    max_turn : float, optional
        Refinement threshold of :func:`run_cascade` [rad], default 0.1.
    gains : AttitudeGains, optional
        Default from ``[inner_loop]`` (:math:`30J`, :math:`70J`, ``[4.5, 5, 5.5]``).
    backend : {"fast", "cvxpy"}, optional
        MPC back end.
    solver_settings : mapping, optional
        Passed to :class:`~mpccert.mpc.TrackingMPC`.
    disturbance : PlantDisturbance, optional
        A disturbed plant for robustness runs (see :func:`run_cascade`).

    Returns
    -------
    CascadeResult

    Examples
    --------
    >>> import mpccert
    >>> from mpccert.cascade import simulate_cascade
    >>> r = simulate_cascade(mpccert.paper_scenario(), duration=0.5)   # doctest: +SKIP
    >>> r.min_thrust >= 0 and r.max_thrust <= r.vehicle.T_max           # doctest: +SKIP
    True
    """
    if controller not in CONTROLLERS:
        raise InvalidParameterError(f"controller must be one of {sorted(CONTROLLERS)}; got {controller!r}.")
    vehicle = scenario.vehicle()
    reference = scenario.reference()
    margin = scenario.margin()
    sim = scenario.values["simulation"]
    inner = scenario.values["inner_loop"]
    if gains is None:
        gains = AttitudeGains.proportional(
            vehicle.J, omega_factor=inner["K_omega_factor"], attitude_factor=inner["K_R_factor"], k=inner["k"]
        )
    M = sim["substeps"] if substeps is None else substeps
    initial = InitialCondition.from_scenario(scenario) if x_initial is None else x_initial
    h = scenario.values["outer_loop"]["h"]
    steps = None
    if duration is not None:
        dur = as_scalar("duration", duration, positive=True)
        k = round(dur / h)
        if k < 1 or abs(k * h - dur) > 1e-9 * max(1.0, dur):
            raise InvalidParameterError(
                f"duration must be a positive whole number of samples h = {h}; got {dur} ({dur / h:.6g} samples)."
            )
        steps = int(k)
    mpc = TrackingMPC(scenario.controller_certificate(controller), backend=backend, solver_settings=solver_settings)  # type: ignore[arg-type]
    return run_cascade(
        mpc, reference, margin, vehicle, initial, gains=gains, steps=steps, substeps=M, max_turn=max_turn,
        controller=controller, disturbance=disturbance,
    )


# ----------------------------------------------------------------------------- reporting
def cascade_summary(result: CascadeResult) -> dict[str, Any]:
    """The figures of a cascade run as JSON-ready data (``mpccert simulate --cascade --json``).

    Keys: ``controller``, ``rmse`` ([x, y, z], m), ``rmse_combined``,
    ``min_polytope_margin``, ``min_ball_margin``, ``min_thrust``,
    ``max_thrust``, ``max_cost_increase`` (``None`` if undefined),
    ``fallbacks``, ``inaccurate``, ``wall_s``, ``max_attitude_error_final``
    (rad, over the last second), and also ``backend``, ``median_solve_ms``,
    ``rk4_steps``, ``dt``, ``checks``.
    """
    if not isinstance(result, CascadeResult):
        raise InvalidParameterError(f"result must be a CascadeResult; got {type(result).__name__}.")

    def num(v: float) -> float | None:
        return float(v) if math.isfinite(v) else None

    return {
        "controller": result.controller,
        "backend": result.outer.backend,
        "rmse": [float(v) for v in result.rmse],
        "rmse_combined": result.rmse_combined,
        "min_polytope_margin": result.min_polytope_margin,
        "min_ball_margin": result.min_ball_margin,
        "min_thrust": result.min_thrust,
        "max_thrust": result.max_thrust,
        "max_cost_increase": num(result.max_cost_increase),
        "fallbacks": result.fallbacks,
        "inaccurate": result.inaccurate,
        "wall_s": result.wall_s,
        "max_attitude_error_final": result.max_attitude_error_final(1.0),
        "median_solve_ms": result.median_solve_ms,
        "rk4_steps": result.rk4_steps,
        "dt": result.dt,
        "refined_intervals": result.refined_intervals,
        "checks": [c.to_dict() for c in result.checks()],
    }


_PAPER_TABLE: dict[str, dict[str, Any]] = {
    "d-mpc": {"rmse": [0.26, 0.07, 1.75], "rmse_combined": 1.76, "avg_time_ms": 3.3},
    "c-mpc": {"rmse": [0.30, 0.36, 1.12], "rmse_combined": 1.22, "avg_time_ms": 27.3},
    "baseline": {"rmse": [0.48, 0.14, 2.43], "rmse_combined": 2.48, "avg_time_ms": 0.25},
}


def paper_table() -> dict[str, dict[str, Any]]:
    """The paper's Table (RMSE [m] and average MPC execution time), by controller.

    Returns
    -------
    dict
        ``{"d-mpc" | "c-mpc" | "baseline": {"rmse": [x, y, z], "rmse_combined": float,
        "avg_time_ms": float}}`` (MATLAB + CasADi on an i7-10750H, as printed).
    """
    return {k: {"rmse": list(v["rmse"]), "rmse_combined": v["rmse_combined"], "avg_time_ms": v["avg_time_ms"]}
            for k, v in _PAPER_TABLE.items()}


_COLORS = {"c-mpc": "tab:blue", "d-mpc": "tab:red", "baseline": "tab:green"}


def _figure(size: tuple[float, float]) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plot_cascade(results: Sequence[CascadeResult], out_dir: str | Path, *, dpi: int = 120) -> list[Path]:
    r"""Write the case-study figures of cascade runs as PNGs.

    Files: ``cascade_path.png`` (3-D reference and actual paths, start marked,
    altitude :math:`-z` up), ``cascade_position_errors.png``
    (:math:`\tilde p` per axis), ``cascade_acceleration.png`` (:math:`a_d`
    per axis and controller against :math:`\pm\rho(t)/\sqrt3`,
    :math:`\pm\rho(t)` and the controller's own radius
    :math:`\pm\rho_{0|k}/\sqrt3`, constant for the Baseline), ``cascade_attitude.png`` (attitude-error angle,
    log scale) and ``cascade_thrust.png`` (:math:`T(t)` with 0 and
    :math:`T_{\max}`).

    Parameters
    ----------
    results : sequence of CascadeResult
    out_dir : path
        Created if missing.
    dpi : int, optional

    Returns
    -------
    list of Path
    """
    results = list(results)
    if not results or not all(isinstance(r, CascadeResult) for r in results):
        raise InvalidParameterError("results must be a non-empty sequence of CascadeResult.")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []

    def color(r: CascadeResult, i: int) -> str:
        return _COLORS.get(r.controller, f"C{i}")

    fig = _figure((6.5, 5.5))
    ax = fig.add_subplot(projection="3d")
    ref = results[0]
    for i, r in enumerate(results):
        ax.plot(r.p[:, 0], r.p[:, 1], -r.p[:, 2], color=color(r, i), lw=1.0, label=r.controller)
    ax.plot(ref.p_ref[:, 0], ref.p_ref[:, 1], -ref.p_ref[:, 2], color="k", lw=1.2, ls="--", label="reference")
    p0 = results[0].p[0]
    ax.scatter([p0[0]], [p0[1]], [-p0[2]], color="k", s=30, marker="o", label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("-z (up) [m]")
    ax.legend(loc="upper left", fontsize=8)
    paths.append(out / "cascade_path.png")
    fig.savefig(paths[-1], dpi=dpi)

    fig = _figure((7.5, 6.0))
    axes = fig.subplots(3, 1, sharex=True)
    for i, r in enumerate(results):
        err = r.p_ref - r.p
        for a, axa in enumerate(axes):
            axa.plot(r.t, err[:, a], color=color(r, i), lw=1.0, label=r.controller)
    for a, axa in enumerate(axes):
        axa.set_ylabel(f"p~_{'xyz'[a]} [m]")
        axa.grid(True, lw=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t [s]")
    paths.append(out / "cascade_position_errors.png")
    fig.savefig(paths[-1], dpi=dpi)

    fig = _figure((3.2 * len(results) + 1.0, 6.5))
    axes = fig.subplots(3, len(results), sharex=True, squeeze=False)
    for c, r in enumerate(results):
        o = r.outer
        rho = o.rho_fine
        for a in range(3):
            axa = axes[a, c]
            axa.plot(o.t_fine, o.a_d_fine[:, a], color=color(r, c), lw=0.9, label=f"a_d,{'xyz'[a]}")
            axa.plot(o.t_fine, rho / np.sqrt(3.0), color="0.4", lw=0.7, ls="--", label="±rho/√3")
            axa.plot(o.t_fine, -rho / np.sqrt(3.0), color="0.4", lw=0.7, ls="--")
            axa.plot(o.t_fine, rho, color="k", lw=0.7, label="±rho")
            axa.plot(o.t_fine, -rho, color="k", lw=0.7)
            imposed = o.constraint_radius_fine / np.sqrt(3.0)
            axa.plot(o.t_fine, imposed, color=color(r, c), lw=0.6, ls=":", label="±rho_0|k/√3 (imposed)")
            axa.plot(o.t_fine, -imposed, color=color(r, c), lw=0.6, ls=":")
            axa.grid(True, lw=0.3)
            if c == 0:
                axa.set_ylabel(f"a_d,{'xyz'[a]} [m/s²]")
        axes[0, c].set_title(r.controller)
        axes[-1, c].set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7)
    paths.append(out / "cascade_acceleration.png")
    fig.savefig(paths[-1], dpi=dpi)

    fig = _figure((7.0, 3.5))
    axa = fig.add_subplot()
    for i, r in enumerate(results):
        axa.semilogy(r.t, np.maximum(r.attitude_error, 1e-16), color=color(r, i), lw=1.0, label=r.controller)
    axa.set_xlabel("t [s]")
    axa.set_ylabel("angle of R_e [rad]")
    axa.grid(True, lw=0.3)
    axa.legend(fontsize=8)
    paths.append(out / "cascade_attitude.png")
    fig.savefig(paths[-1], dpi=dpi)

    fig = _figure((7.0, 3.5))
    axa = fig.add_subplot()
    for i, r in enumerate(results):
        axa.plot(r.outer.t_fine, r.outer.thrust_fine, color=color(r, i), lw=0.9, label=r.controller)
    axa.axhline(results[0].vehicle.T_max, color="k", lw=0.8, ls="--", label="T_max")
    axa.axhline(0.0, color="k", lw=0.8)
    axa.set_xlabel("t [s]")
    axa.set_ylabel("T [m/s²]")
    axa.grid(True, lw=0.3)
    axa.legend(fontsize=8)
    paths.append(out / "cascade_thrust.png")
    fig.savefig(paths[-1], dpi=dpi)
    return paths
