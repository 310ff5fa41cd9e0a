r"""The shared part of every flat reference: evaluation from the flat outputs, attitude geometry.

A reference *kind* (the expression reference :class:`~mpccert.reference.FlatReference`, the
piecewise polynomials of :mod:`mpccert.trajectories`) only says how to evaluate the flat outputs:
the position :math:`\bar p` and its derivatives up to order 4 and the heading :math:`\bar\psi` up
to order 2 (the two methods ``_derivative`` and ``_yaw_derivative``).  :class:`FlatOutputReference`
builds everything downstream uses from them, once for every kind: the thrust vector
:math:`\bar f = g z_G - D\bar v - \bar a`, the thrust :math:`\bar T`, the attitude jet
(:math:`\bar R`, :math:`\bar\omega`, :math:`\dot{\bar\omega}`), the torque and the full feasible
reference (:class:`ReferenceTrajectory`).  The heading construction and its singularity check are
written once, in :mod:`mpccert.so3` (:func:`~mpccert.so3.heading_attitude`,
:func:`~mpccert.so3.heading_attitude_jet`); every kind calls them through this class.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from ._validation import as_float_array
from .errors import DimensionError, ExpressionError, InvalidParameterError
from .so3 import AttitudeJet, _heading_jet, heading_attitude, heading_attitude_jet, skew  # noqa: F401 - AttitudeJet, heading_attitude_jet re-exported


if TYPE_CHECKING:  # pragma: no cover
    from .quadrotor import QuadrotorParameters

__all__ = ["AttitudeJet", "ReferenceTrajectory", "heading_attitude_jet", "FlatOutputReference"]

FloatArray = npt.NDArray[np.float64]

#: Highest derivative order of the position that is computed.
_MAX_POSITION_ORDER = 4
#: Highest derivative order of the heading that is computed.
_MAX_YAW_ORDER = 2

#: ``z_B`` is undefined when ``T̄ <= _THRUST_TOL * g`` (free fall).
_THRUST_TOL = 1e-9
#: The advice of the heading singularity (the construction and its check live in mpccert.so3).
_HEADING_FIX = "Change the yaw or the position reference near this time."


def _as_times(t: Any) -> FloatArray:
    """A finite 1-D float array of times from a scalar or a 1-D array."""
    arr = np.atleast_1d(as_float_array("t", t))
    if arr.ndim != 1:
        raise DimensionError(
            f"t: expected a scalar or a 1-D array of times but found shape {arr.shape}."
        )
    return arr


@dataclass(frozen=True, eq=False)
class ReferenceTrajectory:
    r"""The full feasible reference :math:`(\bar p, \bar v, \bar R, \bar\omega, \bar T, \bar\tau)` on a time grid.

    Returned by :meth:`FlatReference.trajectory`; every array has a leading
    axis of length ``n = t.size`` and is read-only.

    Attributes
    ----------
    t : (n,) ndarray
    position, velocity, acceleration, jerk, snap : (n, 3) ndarray
        :math:`\bar p` and its first four derivatives.
    yaw, yaw_rate, yaw_acceleration : (n,) ndarray
    thrust : (n,) ndarray
        :math:`\bar T`.
    thrust_vector, thrust_vector_rate, thrust_vector_acceleration : (n, 3) ndarray
        :math:`\bar f = \bar T\bar z_B = g z_G - D\bar v - \bar a` and its first two derivatives.
    rotation, rotation_rate : (n, 3, 3) ndarray
        :math:`\bar R` and :math:`\dot{\bar R}` (exact, from the jet).
    angular_velocity, angular_acceleration : (n, 3) ndarray
        :math:`\bar\omega = \operatorname{vee}(\bar R^\top\dot{\bar R})` and :math:`\dot{\bar\omega}`.
    torque : (n, 3) ndarray
        :math:`\bar\tau = J\dot{\bar\omega} - S(J\bar\omega)\bar\omega + \tau_g + A\bar R^\top\bar v + C\bar\omega`
        (eq. RW ref solved for the input).
    vehicle : QuadrotorParameters
        The parameters ``J, A, C, τ_g`` used for the torque.
    """

    t: FloatArray
    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    jerk: FloatArray
    snap: FloatArray
    yaw: FloatArray
    yaw_rate: FloatArray
    yaw_acceleration: FloatArray
    thrust: FloatArray
    thrust_vector: FloatArray
    thrust_vector_rate: FloatArray
    thrust_vector_acceleration: FloatArray
    rotation: FloatArray
    rotation_rate: FloatArray
    angular_velocity: FloatArray
    angular_acceleration: FloatArray
    torque: FloatArray
    vehicle: Any

    def residuals(self) -> dict[str, float]:
        r"""How well the trajectory satisfies eq. (reference), recomputed from the definitions.

        Returns
        -------
        dict of str to float
            Maximum over the grid of

            * ``"pv ref"``: :math:`\|\dot{\bar v} - (g z_G - \bar T\bar z_B - D\bar v)\|`
              with :math:`\dot{\bar v} = \bar a` and :math:`\bar z_B = \bar R e_3` [m/s²];
            * ``"Rotation"``: :math:`\|\dot{\bar R} - \bar R S(\bar\omega)\|_F` [1/s];
            * ``"RW ref"``: :math:`\|J\dot{\bar\omega} - (S(J\bar\omega)\bar\omega - \tau_g
              - A\bar R^\top\bar v - C\bar\omega + \bar\tau)\|` [N·m];
            * ``"SO(3)"``: :math:`\|\bar R^\top\bar R - I\|_F` and ``"det"``:
              :math:`|\det\bar R - 1|`.
        """
        veh = self.vehicle
        R, w = self.rotation, self.angular_velocity
        z_b = R[:, :, 2]
        g_z = np.array([0.0, 0.0, veh.g])
        pv = self.acceleration - (g_z - self.thrust[:, None] * z_b - self.velocity * veh.drag)
        rot = self.rotation_rate - R @ skew(w)
        Jw = w @ veh.J.T
        body_v = np.einsum("nji,nj->ni", R, self.velocity)
        rw = self.angular_acceleration @ veh.J.T - (
            np.cross(Jw, w) - veh.tau_g - body_v @ veh.A.T - w @ veh.C.T + self.torque
        )
        so3 = np.swapaxes(R, 1, 2) @ R - np.eye(3)
        return {
            "pv ref": float(np.max(np.linalg.norm(pv, axis=1))),
            "Rotation": float(np.max(np.linalg.norm(rot, axis=(1, 2)))),
            "RW ref": float(np.max(np.linalg.norm(rw, axis=1))),
            "SO(3)": float(np.max(np.linalg.norm(so3, axis=(1, 2)))),
            "det": float(np.max(np.abs(np.linalg.det(R) - 1.0))),
        }


class FlatOutputReference:
    """Base of every reference kind: the full reference from the flat outputs ``(p̄, ψ̄)``.

    A subclass sets ``_g`` (float) and ``_drag`` (read-only ``(3,)`` array) and implements
    ``_derivative(order, times) -> (n, 3)`` (``order`` 0..4, finite values) and
    ``_yaw_derivative(order, times) -> (n,)`` (``order`` 0..2); every public method
    (:meth:`position` ... :meth:`trajectory`) is defined here once.  ``_error`` is the
    exception type raised for free fall and the heading singularity
    (:class:`~mpccert.errors.ExpressionError` for the expression reference).

    Every evaluation method takes a scalar or a 1-D array ``t`` and returns an array whose
    leading axis has length ``n = np.atleast_1d(t).size``.
    """

    __slots__ = ()

    _error: type[Exception] = ExpressionError
    _g: float
    _drag: FloatArray

    def _derivative(self, order: int, times: FloatArray) -> FloatArray:  # pragma: no cover - abstract
        raise NotImplementedError

    def _yaw_derivative(self, order: int, times: FloatArray) -> FloatArray:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def g(self) -> float:
        """float: the gravitational acceleration (m/s²)."""
        return self._g

    @property
    def drag(self) -> FloatArray:
        """numpy.ndarray, shape (3,): the drag diagonal ``(d_x, d_y, d_z)`` (1/s), read-only."""
        return self._drag

    @staticmethod
    def _check_order(order: Any, maximum: int, name: str) -> int:
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)):
            raise InvalidParameterError(
                f"{name} must be an integer between 0 and {maximum}; got {order!r}."
            )
        if not 0 <= int(order) <= maximum:
            raise InvalidParameterError(
                f"{name} must be between 0 and {maximum}; got {int(order)}."
            )
        return int(order)


    def _thrust_vector(self, times: FloatArray) -> FloatArray:
        v = self._derivative(1, times)
        a = self._derivative(2, times)
        f = -self._drag * v - a
        f[:, 2] += self._g
        return f

    def _z_body(self, times: FloatArray) -> FloatArray:
        f = self._thrust_vector(times)
        thrust = np.linalg.norm(f, axis=1)
        low = thrust <= _THRUST_TOL * self._g
        if np.any(low):
            i = int(np.argmax(low))
            raise self._error(
                f"the reference is in free fall at t = {float(times[i])!r}: thrust "
                f"T = ||g z_G - D v - a|| = {float(thrust[i])!r} <= {_THRUST_TOL * self._g:.3g}, "
                f"so the thrust axis z_B (and the attitude) is undefined there. Change the "
                f"reference so that g z_G - D v - a never vanishes."
            )
        return f / thrust[:, None]

    # ------------------------------------------------------------------ public numeric API
    def derivative(self, order: int, t: npt.ArrayLike) -> FloatArray:
        """The ``order``-th time derivative of the reference position.

        Parameters
        ----------
        order : int
            ``0`` position, ``1`` velocity, ``2`` acceleration, ``3`` jerk,
            ``4`` snap.
        t : float or array_like, shape (n,)
            Times (s).

        Returns
        -------
        numpy.ndarray, shape (n, 3)
            ``d^order p̄ / dt^order`` at each time.

        Raises
        ------
        InvalidParameterError
            ``order`` is not an integer in ``0..4``.
        ExpressionError
            The derivative is not finite (or not real) at some time (expression reference).
        InvalidParameterError
            A time outside the span of a piecewise reference that cannot be held (see
            :class:`~mpccert.trajectories.PolynomialReference`).
        """
        k = self._check_order(order, _MAX_POSITION_ORDER, "order")
        return self._derivative(k, _as_times(t))

    def position(self, t: npt.ArrayLike) -> FloatArray:
        """The reference position ``p̄(t)`` (m).

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Times (s).

        Returns
        -------
        numpy.ndarray, shape (n, 3)
        """
        return self._derivative(0, _as_times(t))

    def velocity(self, t: npt.ArrayLike) -> FloatArray:
        """The reference velocity ``v̄(t) = dp̄/dt`` (m/s).

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Times (s).

        Returns
        -------
        numpy.ndarray, shape (n, 3)
        """
        return self._derivative(1, _as_times(t))

    def acceleration(self, t: npt.ArrayLike) -> FloatArray:
        """The reference acceleration ``ā(t) = d²p̄/dt²`` (m/s²).

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Times (s).

        Returns
        -------
        numpy.ndarray, shape (n, 3)
        """
        return self._derivative(2, _as_times(t))

    def jerk(self, t: npt.ArrayLike) -> FloatArray:
        """The reference jerk ``d³p̄/dt³`` (m/s³).

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Times (s).

        Returns
        -------
        numpy.ndarray, shape (n, 3)
        """
        return self._derivative(3, _as_times(t))

    def snap(self, t: npt.ArrayLike) -> FloatArray:
        """The reference snap ``d⁴p̄/dt⁴`` (m/s⁴).

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Times (s).

        Returns
        -------
        numpy.ndarray, shape (n, 3)
        """
        return self._derivative(4, _as_times(t))

    def yaw(self, t: npt.ArrayLike) -> FloatArray:
        """The reference heading ``ψ̄(t)`` (rad).

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Times (s).

        Returns
        -------
        numpy.ndarray, shape (n,)
        """
        return self._yaw_derivative(0, _as_times(t))

    def yaw_rate(self, t: npt.ArrayLike) -> FloatArray:
        """The heading rate ``dψ̄/dt`` (rad/s).

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Times (s).

        Returns
        -------
        numpy.ndarray, shape (n,)
        """
        return self._yaw_derivative(1, _as_times(t))

    def yaw_acceleration(self, t: npt.ArrayLike) -> FloatArray:
        """The heading acceleration ``d²ψ̄/dt²`` (rad/s²).

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Times (s).

        Returns
        -------
        numpy.ndarray, shape (n,)
        """
        return self._yaw_derivative(2, _as_times(t))

    def thrust_vector(self, t: npt.ArrayLike) -> FloatArray:
        """The thrust vector ``g z_G − D v̄ − ā = T̄ z̄_B`` (m/s²).

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Times (s).

        Returns
        -------
        numpy.ndarray, shape (n, 3)
        """
        return self._thrust_vector(_as_times(t))

    def thrust(self, t: npt.ArrayLike) -> FloatArray:
        """The mass-normalised reference thrust ``T̄ = ‖g z_G − D v̄ − ā‖`` (m/s²).

        ``T̄ >= 0`` is defined everywhere; ``T̄ = 0`` (free fall) is not an
        error here, only in :meth:`z_body` and :meth:`rotation`.

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Times (s).

        Returns
        -------
        numpy.ndarray, shape (n,)
        """
        return np.linalg.norm(self._thrust_vector(_as_times(t)), axis=1)

    def z_body(self, t: npt.ArrayLike) -> FloatArray:
        """The reference thrust axis ``z̄_B = (g z_G − D v̄ − ā) / T̄`` (unit vector).

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Times (s).

        Returns
        -------
        numpy.ndarray, shape (n, 3)

        Raises
        ------
        ExpressionError
            ``T̄ <= 1e-9 g`` at some time (free fall: ``z_B`` undefined), or
            an expression is not finite; a piecewise reference raises
            :class:`~mpccert.errors.InvalidParameterError` (its ``_error``) instead.
        """
        return self._z_body(_as_times(t))

    def rotation(self, t: npt.ArrayLike) -> FloatArray:
        """The reference attitude ``R̄ = [x̄_B ȳ_B z̄_B]`` in SO(3).

        ``y_c = [−sin ψ̄, cos ψ̄, 0]``, ``x̄_B = (y_c × z̄_B)/‖y_c × z̄_B‖``,
        ``ȳ_B = z̄_B × x̄_B``; the body axes are the columns.

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Times (s).

        Returns
        -------
        numpy.ndarray, shape (n, 3, 3)
            ``R̄[k, :, j]`` is body axis ``j`` at time ``t[k]``, in world
            coordinates.

        Raises
        ------
        ExpressionError
            Free fall (``T̄ <= 1e-9 g``), the heading singularity
            ``‖y_c × z̄_B‖ < 1e-9`` (``z̄_B`` horizontal along ``±y_c``), or
            an expression is not finite; a piecewise reference raises
            :class:`~mpccert.errors.InvalidParameterError` (its ``_error``) instead.
        """
        times = _as_times(t)
        self._z_body(times)  # raises the free-fall error
        f = self._thrust_vector(times)  # f, not z_B: the same arithmetic as attitude_jet(t).R
        return heading_attitude(f, self._yaw_derivative(0, times), t=times, fix=_HEADING_FIX)

    # ------------------------------------------------------------------ full feasible reference
    def thrust_vector_rate(self, t: npt.ArrayLike) -> FloatArray:
        r"""The derivative of the thrust vector, :math:`\dot{\bar f} = -D\bar a - \dddot{\bar p}` (m/s³).

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Times (s).

        Returns
        -------
        numpy.ndarray, shape (n, 3)
        """
        times = _as_times(t)
        return -self._drag * self._derivative(2, times) - self._derivative(3, times)

    def thrust_vector_acceleration(self, t: npt.ArrayLike) -> FloatArray:
        r"""The second derivative of the thrust vector, :math:`\ddot{\bar f} = -D\dddot{\bar p} - \bar p^{(4)}` (m/s⁴).

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Times (s).

        Returns
        -------
        numpy.ndarray, shape (n, 3)
        """
        times = _as_times(t)
        return -self._drag * self._derivative(3, times) - self._derivative(4, times)

    def attitude_jet(self, t: npt.ArrayLike) -> AttitudeJet:
        r"""The reference attitude :math:`\bar R` with :math:`\dot{\bar R}`, :math:`\ddot{\bar R}`, :math:`\bar\omega`, :math:`\dot{\bar\omega}`.

        The construction of :meth:`rotation` evaluated on truncated Taylor
        jets of :math:`\bar f = g z_G - D\bar v - \bar a` (which needs
        :math:`\bar p` up to its 4th derivative) and of :math:`\bar\psi` (up to
        its 2nd), see :func:`heading_attitude_jet`: exact up to round-off.

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Times (s).

        Returns
        -------
        AttitudeJet

        Raises
        ------
        ExpressionError
            Free fall, the heading singularity, or a non-finite expression
            (as :meth:`rotation`).
        """
        times = _as_times(t)
        self._z_body(times)  # raises the free-fall error of rotation()
        f = self._thrust_vector(times)
        f1 = -self._drag * self._derivative(2, times) - self._derivative(3, times)
        f2 = -self._drag * self._derivative(3, times) - self._derivative(4, times)
        psi = [self._yaw_derivative(k, times) for k in range(3)]
        jet = _heading_jet(f, f1, f2, *psi, t=times, fix=_HEADING_FIX)
        return jet

    def angular_velocity(self, t: npt.ArrayLike) -> FloatArray:
        r"""The reference body rate :math:`\bar\omega = \operatorname{vee}(\bar R^\top\dot{\bar R})` (rad/s).

        So that :math:`\dot{\bar R} = \bar R S(\bar\omega)`, eq. (RW ref) left.

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Times (s).

        Returns
        -------
        numpy.ndarray, shape (n, 3)
        """
        return self.attitude_jet(t).omega

    def angular_acceleration(self, t: npt.ArrayLike) -> FloatArray:
        r"""The derivative :math:`\dot{\bar\omega}` of the reference body rate (rad/s²).

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Times (s).

        Returns
        -------
        numpy.ndarray, shape (n, 3)
        """
        return self.attitude_jet(t).omega_dot

    def _check_vehicle(self, vehicle: QuadrotorParameters) -> None:
        from .quadrotor import QuadrotorParameters

        if not isinstance(vehicle, QuadrotorParameters):
            raise InvalidParameterError(
                f"vehicle must be a mpccert.quadrotor.QuadrotorParameters; got {type(vehicle).__name__}."
            )

    def torque(self, t: npt.ArrayLike, vehicle: QuadrotorParameters) -> FloatArray:
        r"""The reference torque :math:`\bar\tau` that makes the reference feasible, eq. (RW ref).

        .. math::

            \bar\tau = J\dot{\bar\omega} - S(J\bar\omega)\bar\omega + \tau_g
                       + A\bar R^\top\bar v + C\bar\omega.

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Times (s).
        vehicle : QuadrotorParameters
            Supplies ``J``, ``A``, ``C``, ``τ_g``.

        Returns
        -------
        numpy.ndarray, shape (n, 3)
            Torque [N·m] (the units of ``J``, see :mod:`mpccert.quadrotor`).
        """
        self._check_vehicle(vehicle)
        times = _as_times(t)
        jet = self.attitude_jet(times)
        return self._torque(jet, self._derivative(1, times), vehicle)

    @staticmethod
    def _torque(jet: AttitudeJet, v: FloatArray, vehicle: QuadrotorParameters) -> FloatArray:
        w = jet.omega
        Jw = w @ vehicle.J.T
        body_v = np.einsum("nji,nj->ni", jet.R, v)
        return (
            jet.omega_dot @ vehicle.J.T - np.cross(Jw, w) + vehicle.tau_g + body_v @ vehicle.A.T + w @ vehicle.C.T
        )

    def trajectory(self, t: npt.ArrayLike, vehicle: QuadrotorParameters) -> ReferenceTrajectory:
        r"""The full feasible reference :math:`(\bar p, \bar v, \bar R, \bar\omega, \bar T, \bar\tau)` on a grid.

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Times (s).
        vehicle : QuadrotorParameters
            Must have the reference's ``g`` and drag (eq. pv ref is the
            vehicle's own translational equation); supplies ``J, A, C, τ_g``.

        Returns
        -------
        ReferenceTrajectory
            With :meth:`ReferenceTrajectory.residuals` to check eq. (reference).

        Raises
        ------
        InvalidParameterError
            ``vehicle`` has another ``g`` or drag than the reference.
        """
        self._check_vehicle(vehicle)
        if vehicle.g != self._g or not np.array_equal(vehicle.drag, self._drag):
            raise InvalidParameterError(
                f"the reference (g = {self._g}, drag = {self._drag.tolist()}) is not a feasible "
                f"trajectory of this vehicle (g = {vehicle.g}, drag = {vehicle.drag.tolist()}): "
                f"eq. (pv ref) needs the same g and D. Build both from the same values."
            )
        times = _as_times(t)
        d = [self._derivative(k, times) for k in range(5)]
        psi = [self._yaw_derivative(k, times) for k in range(3)]
        jet = self.attitude_jet(times)
        f = -self._drag * d[1] - d[2]
        f[:, 2] += self._g
        f1 = -self._drag * d[2] - d[3]
        f2 = -self._drag * d[3] - d[4]
        out = ReferenceTrajectory(
            t=times, position=d[0], velocity=d[1], acceleration=d[2], jerk=d[3], snap=d[4],
            yaw=psi[0], yaw_rate=psi[1], yaw_acceleration=psi[2],
            thrust=np.linalg.norm(f, axis=1), thrust_vector=f, thrust_vector_rate=f1,
            thrust_vector_acceleration=f2, rotation=jet.R, rotation_rate=jet.R_dot,
            angular_velocity=jet.omega, angular_acceleration=jet.omega_dot,
            torque=self._torque(jet, d[1], vehicle), vehicle=vehicle,
        )
        for name in ReferenceTrajectory.__dataclass_fields__:
            value = getattr(out, name)
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
        return out
