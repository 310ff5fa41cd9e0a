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
from typing import Any

import numpy as np
import numpy.typing as npt

from ._validation import as_float_array, as_positive_int, as_scalar
from .certificate import Check
from .errors import CascadeError, InvalidParameterError
from .inner_loop import (
    AttitudeGains,
    FilterJet,
    InnerLoopSetpoint,
    _Interval,
    _project,
    _Rates,
    _filter_jet,
    _setpoint,
    attitude_feedback,
    attitude_torque,
    filter_jet,
    inner_loop_setpoint,
)
from .layout import ACCELERATION, FILTER, POSITION, STATE_DIM, VELOCITY
from .mpc import ALL_CONTROLLERS, TrackingMPC
from .plots import plot_cascade
from .quadrotor import QuadrotorParameters, RigidBodyState
from .reference import ReferenceTrajectory
from .simulate import SimulationResult, outer_loop_result, run_length, run_mpc
from .so3 import _mtm, attitude_errors, rotation_angle

__all__ = [
    "CascadeResult",
    "InitialCondition",
    "cascade_summary",
    "paper_table",
    "run_cascade",
    "simulate_cascade",
]

# AttitudeGains, CascadeError, FilterJet, InnerLoopSetpoint, attitude_errors, attitude_feedback,
# attitude_torque, filter_jet, inner_loop_setpoint and plot_cascade are imported above and stay
# importable from here for compatibility; their homes are mpccert.inner_loop, mpccert.so3,
# mpccert.errors and mpccert.plots.

FloatArray = npt.NDArray[np.float64]

#: Default RK4 steps per MPC sample (dt = h/25 = 2 ms for the paper's h).
DEFAULT_SUBSTEPS = 25
#: Default largest turn of R_des per RK4 step [rad] before an interval is refined.
DEFAULT_MAX_TURN = 0.1
#: Default largest refinement level j (substeps · 2^j steps per interval).
DEFAULT_MAX_REFINEMENT = 10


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
        """The ``[simulation]`` section of a scenario: :meth:`Scenario.initial_condition`, kept for compatibility."""
        initial = scenario.initial_condition()
        if not isinstance(initial, cls):
            raise InvalidParameterError(f"scenario.initial_condition() must give an {cls.__name__}; got {initial!r}.")
        return initial

    def error_state(self, reference: Any) -> FloatArray:
        r"""The MPC's measured :math:`x_0 = [\bar p(0) - p(0),\ \bar v(0) - v(0),\ a_d(0),\ \eta(0)]`."""
        x = np.zeros(STATE_DIM)
        x[POSITION] = reference.position(0.0)[0] - self.body.p
        x[VELOCITY] = reference.velocity(0.0)[0] - self.body.v
        x[ACCELERATION] = self.a_d
        x[FILTER] = self.eta
        return x


# ----------------------------------------------------------------------------- result
def _delegated(name: str, doc: str = "") -> Any:
    """A read-only property returning ``self.outer.<name>``, documented as :class:`SimulationResult` documents it."""
    source = getattr(SimulationResult, name, None)
    text = doc or (source.__doc__ if isinstance(source, property) else "") or name
    return property(lambda self: getattr(self.outer, name), doc=f"{text} (From :attr:`outer`.)")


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

    # ------------------------------------------------------------ outer-loop figures, from :attr:`outer`
    controller = _delegated("controller", 'The controller label (``"c-mpc"``, ``"d-mpc"``, ``"baseline"``).')
    rmse = _delegated("rmse")
    rmse_combined = _delegated("rmse_combined")
    min_polytope_margin = _delegated("min_polytope_margin")
    min_ball_margin = _delegated("min_ball_margin")
    min_thrust = _delegated("min_thrust", r":math:`\min_t T(t)` on the half-step grid [m/s²].")
    max_thrust = _delegated("max_thrust", r":math:`\max_t T(t)` on the half-step grid [m/s²].")
    max_cost_increase = _delegated("max_cost_increase")
    fallbacks = _delegated("fallbacks")
    inaccurate = _delegated("inaccurate")
    not_optimal = _delegated("not_optimal")
    status = _delegated("status", "Solver status per MPC step.")
    solve_s = _delegated("solve_s", "MPC solve time per step [s].")

    @property
    def thrust_margins(self) -> tuple[float, float]:
        r"""``(min_t T − δ, T_max − max_t T)``: the room left in the thrust band [m/s²] (paper note 45)."""
        return self.outer.min_thrust - self.outer.delta, self.outer.T_max - self.outer.max_thrust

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
            Absolute slack on the thrust band :math:`\delta \le T \le T_{\max}`
            and the :math:`a_d` constraints [m/s²] (the checks of
            :meth:`SimulationResult.constraint_checks`, paper note 45); default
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
        shared = {c.key: c for c in o.constraint_checks(constraint_tol)}
        return (
            *(shared[k] for k in ("thrust_min", "thrust_max", "polytope_inter_sample", "ball_inter_sample")),
            cmp("a_d(0), eta(0) in U_0|0 (1 = yes)", "Theorem 2", float(self.initial_admissible), ">=", 1.0,
                key="initial_admissible"),
            cmp("R(t) on SO(3): max ||R^T R - I||", "eq. (Rotation)", self.so3_error, "<=", so3_tol, key="so3_orthogonal"),
            cmp("R(t) on SO(3): max |det R - 1|", "eq. (Rotation)", self.det_error, "<=", so3_tol, key="so3_determinant"),
            cmp(f"attitude error angle over the last {window:g} s [rad]", "inner loop (UaGAS)",
                self.max_attitude_error_final(window), "<=", attitude_tol, key="attitude_converges"),
            cmp("intervals where R_des turns more than max_turn per RK4 step", "integrator",
                float(self.unresolved_intervals), "<=", 0.0, key="turns_resolved"),
            cmp("steps without an optimal solve", "solver outcome", float(o.not_optimal), "<=", 0.0, key="solver_optimal"),
        )


# ----------------------------------------------------------------------------- simulation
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
    dt = h / M
    t_start = time.perf_counter()

    # the reference on the whole base half-step grid, once
    t_half = np.arange(2 * M * K + 1) * (0.5 * dt)
    traj = reference.trajectory(t_half, vehicle)
    rates = _Rates(vehicle, gains)
    if disturbance is not None:  # the sweep's robustness hook (mpccert._sweep_disturbance)
        disturbance.cascade_start(vehicle, K, h)
        rk4_field = disturbance.cascade_field(rates)
    else:
        def rk4_field(y: FloatArray, T: float, Rd: Any, W: Any, t: float, node: bool = False) -> Any:
            return rates(y, T, Rd, W)

    b = initial.body
    y = np.concatenate([b.p, b.v, b.R.ravel(), b.omega])
    a_d, eta = initial.a_d.copy(), initial.eta.copy()
    rho0 = float(cert.rho_k[0])
    initial_ok = bool(float(cert.polytope.gauge(a_d)) <= rho0 and float(cert.polytope.gauge(eta)) <= rho0)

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

    def advance(k: int, x: FloatArray, u: FloatArray) -> FloatArray:
        """Integrate sampling interval ``k`` under the held ``u``; the next measured error."""
        nonlocal y, a_d, eta, unresolved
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
            k1, tau = rk4_field(y, T_i[i], Rdes_i[i], W_i[i], tj, True)
            taus_k[j] = tau
            k2, _ = rk4_field(y + half_dt * k1, T_i[i + 1], Rdes_i[i + 1], W_i[i + 1], tj + half_dt)
            k3, _ = rk4_field(y + half_dt * k2, T_i[i + 1], Rdes_i[i + 1], W_i[i + 1], tj + half_dt)
            k4, _ = rk4_field(y + dtk * k3, T_i[i + 2], Rdes_i[i + 2], W_i[i + 2], tj + dtk)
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
        return measured(k + 1, y)

    log = run_mpc(mpc, measured(0, y), K, advance)
    xs, us = log.x, log.u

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
    thrust_fine = np.concatenate(Tf_parts)
    wall = time.perf_counter() - t_start
    for arr in (t_nodes, p, v, R, w, T_nodes, taus, att, att_norm, rate_err, p_ref, n_sub):
        arr.setflags(write=False)
    outer = outer_loop_result(
        log, mpc, controller=controller, t_fine=t_fine, a_d_fine=ad, rho_fine=rho_fine,
        constraint_radius_fine=radius, thrust_fine=thrust_fine, T_max=vehicle.T_max, delta=margin.delta,
        wall_s=wall, extra={"cascade": True, "substeps": M},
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
    controller : {"c-mpc", "d-mpc", "baseline", "ball-mpc"}, optional
        Default ``"c-mpc"`` (see :data:`~mpccert.mpc.ALL_CONTROLLERS`).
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
    if controller not in ALL_CONTROLLERS:
        raise InvalidParameterError(f"controller must be one of {sorted(ALL_CONTROLLERS)}; got {controller!r}.")
    vehicle = scenario.vehicle()
    reference = scenario.reference()
    margin = scenario.margin()
    gains = scenario.attitude_gains() if gains is None else gains
    M = scenario.rk4_substeps() if substeps is None else substeps
    initial = scenario.initial_condition() if x_initial is None else x_initial
    h = scenario.model().h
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
