r"""A disturbed outer-loop plant for robustness Monte Carlo (used by :mod:`mpccert.sweeps`).

The controller keeps the nominal model :math:`x^+ = A_d x + B_d u`; the plant
differs.  In the error coordinates of the outer loop,
:math:`\tilde p = \bar p - p`, :math:`\tilde v = \bar v - v`, with the thrust
vector :math:`f = a_d + \bar T\bar z_B` (NED, :math:`\dot v = g e_3 - f - Dv`;
see :mod:`mpccert.cascade`), a vehicle whose drag is :math:`D_t` (the model's
is :math:`D`), whose thrust is :math:`k_T f` (thrust-gain mismatch) and which
is pushed by an acceleration :math:`w(t)` (wind and gusts) obeys

.. math::

    \dot{\tilde v} = -D_t\tilde v + k_T a_d
    + (k_T - 1)\bar T\bar z_B(t) + (D_t - D)\bar v(t) - w(t),

the filter rows being unchanged (the filter is part of the controller).  The
plant is integrated exactly over ``substeps`` sub-intervals per sample with
the disturbance held at each sub-interval's midpoint.  The gusts are a
first-order Gauss–Markov process per axis (standard deviation
``gust_std``, correlation time ``gust_tau``), exactly discretised on the
sub-interval grid.  The MPC sees :math:`\tilde p, \tilde v` plus white
Gaussian measurement noise; :math:`a_d, \eta` are its own filter states and
are seen exactly.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.linalg

from .errors import InvalidParameterError

__all__ = ["PlantDisturbance", "DISTURBANCE_KEYS"]

FloatArray = npt.NDArray[np.float64]

DISTURBANCE_KEYS: dict[str, str] = {
    "wind": "constant wind acceleration on the vehicle [m/s^2], 3 numbers (NED)",
    "wind_x": "x component of the wind acceleration [m/s^2]",
    "wind_y": "y component of the wind acceleration [m/s^2]",
    "wind_z": "z component of the wind acceleration [m/s^2]",
    "gust_std": "standard deviation of the gust acceleration per axis [m/s^2], a number or 3",
    "gust_tau": "correlation time of the gusts [s], > 0",
    "drag_factor": "plant drag / model drag, a number or 3 (per axis), > 0",
    "thrust_gain": "plant thrust / commanded thrust, > 0",
    "position_noise": "standard deviation of the position measurement noise [m], a number or 3",
    "velocity_noise": "standard deviation of the velocity measurement noise [m/s], a number or 3",
    "substeps": "exact sub-intervals per sample for the disturbed plant (integer >= 1)",
    "inner_delay": "delay of the attitude loop's torque [s], >= 0 (the cascade only: compute.cascade = true)",
    "seed": "seed of the gusts and the noise (integer >= 0); default: derived from the point",
}
"""The keys of a sweep's ``[disturbance]`` table and of ``disturbance.*`` axes."""


def _vec3(name: str, value: Any, *, positive: bool = False, nonneg: bool = False) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(3, float(arr))
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InvalidParameterError(f"disturbance.{name} must be a finite number or 3 numbers; got {value!r}.")
    if positive and np.any(arr <= 0):
        raise InvalidParameterError(f"disturbance.{name} must be > 0; got {value!r}.")
    if nonneg and np.any(arr < 0):
        raise InvalidParameterError(f"disturbance.{name} must be >= 0 (a standard deviation); got {value!r}.")
    return arr


@dataclass(frozen=True)
class PlantDisturbance:
    r"""What differs between the plant and the model in a robustness run.

    Pass it to :func:`~mpccert.simulate.simulate_outer_loop` as
    ``disturbance=``; the module docstring gives the disturbed dynamics.
    The default object disturbs nothing (its run equals the nominal one to
    round-off).

    Parameters
    ----------
    wind : (3,) array_like, optional
        Constant acceleration on the vehicle [m/s²], NED; default 0.
    gust_std : float or (3,) array_like, optional
        Standard deviation of the gust acceleration [m/s²]; default 0.
    gust_tau : float, optional
        Gust correlation time [s]; default 1.
    drag_factor : float or (3,) array_like, optional
        Plant drag over model drag, per axis; default 1.
    thrust_gain : float, optional
        Plant thrust over commanded thrust; default 1.  The run's thrust
        :math:`T(t)` is the plant's, :math:`k_T\|a_d + \bar T\bar z_B\|`.
    position_noise, velocity_noise : float or (3,) array_like, optional
        Standard deviations of the measurement noise on :math:`\tilde p` [m]
        and :math:`\tilde v` [m/s]; default 0.
    substeps : int, optional
        Exact sub-intervals per sample; default 10.
    seed : int, optional
        Seed of the gusts and the noise; default 0.
    inner_delay : float, optional
        Delay [s] of the attitude loop's torque in the cascade: the body
        receives at time t the torque the law eq. (tau) commanded at
        t − inner_delay (interpolated linearly between RK4 nodes; before the
        run starts, the first commanded torque).  Default 0.  The outer-loop
        simulation has no inner loop; this acts only in
        :func:`~mpccert.cascade.run_cascade`.

    Notes
    -----
    In the cascade (:meth:`cascade_start`, :meth:`cascade_field`) the
    disturbance acts on the nonlinear body: its translational dynamics become
    :math:`\dot v = g e_3 - k_T T R e_3 - D_t v + w(t)` (NED; the model's is
    :math:`g e_3 - T R e_3 - D v`), the attitude dynamics receive the delayed
    torque, and the MPC sees :math:`\tilde p, \tilde v` with the same
    measurement noise as in the outer loop.  The gusts are drawn on a grid of
    ``h/50`` and interpolated linearly at the RK4 stage times.
    """

    wind: Any = (0.0, 0.0, 0.0)
    gust_std: Any = 0.0
    gust_tau: float = 1.0
    drag_factor: Any = 1.0
    thrust_gain: float = 1.0
    position_noise: Any = 0.0
    velocity_noise: Any = 0.0
    substeps: int = 10
    seed: int = 0
    inner_delay: float = 0.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "wind", tuple(_vec3("wind", self.wind)))
        set_(self, "gust_std", tuple(_vec3("gust_std", self.gust_std, nonneg=True)))
        set_(self, "drag_factor", tuple(_vec3("drag_factor", self.drag_factor, positive=True)))
        set_(self, "position_noise", tuple(_vec3("position_noise", self.position_noise, nonneg=True)))
        set_(self, "velocity_noise", tuple(_vec3("velocity_noise", self.velocity_noise, nonneg=True)))
        d = self.inner_delay
        if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d) or d < 0:
            raise InvalidParameterError(f"disturbance.inner_delay must be a number >= 0 [s]; got {d!r}.")
        set_(self, "inner_delay", float(d))
        for name in ("gust_tau", "thrust_gain"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise InvalidParameterError(f"disturbance.{name} must be a number > 0; got {v!r}.")
            set_(self, name, float(v))
        for name, low in (("substeps", 1), ("seed", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise InvalidParameterError(f"disturbance.{name} must be an integer >= {low}; got {v!r}.")
            set_(self, name, int(v))
        set_(self, "_state", {})

    @property
    def is_nominal(self) -> bool:
        """True when nothing is disturbed."""
        return (
            not any(self.wind) and not any(self.gust_std) and all(f == 1.0 for f in self.drag_factor)
            and self.thrust_gain == 1.0 and not any(self.position_noise) and not any(self.velocity_noise)
            and self.inner_delay == 0.0
        )

    def describe(self) -> dict[str, Any]:
        """The parameters as JSON-ready data."""
        return {
            "wind": list(self.wind), "gust_std": list(self.gust_std), "gust_tau": self.gust_tau,
            "drag_factor": list(self.drag_factor), "thrust_gain": self.thrust_gain,
            "position_noise": list(self.position_noise), "velocity_noise": list(self.velocity_noise),
            "substeps": self.substeps, "seed": self.seed, "inner_delay": self.inner_delay,
        }

    # ------------------------------------------------------------ the hook
    def start(self, model: Any, reference: Any, K: int) -> None:
        """Prepare a run of ``K`` samples of ``model`` along ``reference`` (draws the gusts)."""
        h, M = model.h, self.substeps
        dt = h / M
        D_n = np.asarray(model.drag, dtype=np.float64)
        D_t = D_n * np.asarray(self.drag_factor)
        kT = self.thrust_gain
        A = np.array(model.A, dtype=np.float64)
        A[3:6, 3:6] = -np.diag(D_t)
        A[3:6, 6:9] = kT * np.eye(3)
        n = A.shape[0]
        aug = np.zeros((n + 6, n + 6))
        aug[:n, :n] = A * dt
        aug[:n, n:n + 3] = np.asarray(model.B) * dt
        aug[3:6, n + 3:n + 6] = np.eye(3) * dt
        phi = scipy.linalg.expm(aug)
        t_mid = h * np.arange(K)[:, None] + dt * (np.arange(M)[None, :] + 0.5)
        t_mid = t_mid.ravel()
        ss = np.random.SeedSequence(self.seed)
        gust_rng, noise_rng = (np.random.default_rng(s) for s in ss.spawn(2))
        sigma = np.asarray(self.gust_std)
        gust = np.zeros((t_mid.size, 3))
        if np.any(sigma > 0):
            a = math.exp(-dt / self.gust_tau)
            xi = gust_rng.standard_normal((t_mid.size, 3))
            gust[0] = sigma * xi[0]
            c = sigma * math.sqrt(1.0 - a * a)
            for j in range(1, t_mid.size):
                gust[j] = a * gust[j - 1] + c * xi[j]
        w = np.asarray(self.wind)[None, :] + gust
        d = -w
        if kT != 1.0:
            d = d + (kT - 1.0) * reference.thrust_vector(t_mid)
        if np.any(D_t != D_n):
            d = d + (D_t - D_n)[None, :] * reference.velocity(t_mid)
        self._state.update(
            Phi=phi[:n, :n], Gu=phi[:n, n:n + 3], Gd=phi[:n, n + 3:], d=d.reshape(K, M, 3), M=M,
            noise_rng=noise_rng, wind=w,
        )

    def measure(self, k: int, x: FloatArray) -> FloatArray:
        """The state the controller sees at sample ``k``: ``x`` with noise on p~ and v~."""
        pn, vn = np.asarray(self.position_noise), np.asarray(self.velocity_noise)
        if not (np.any(pn) or np.any(vn)):
            return x
        rng = self._state["noise_rng"]
        seen = np.array(x, dtype=np.float64)
        seen[0:3] += pn * rng.standard_normal(3)
        seen[3:6] += vn * rng.standard_normal(3)
        return seen

    def step(self, k: int, x: FloatArray, u: FloatArray) -> FloatArray:
        """The plant's state at sample ``k + 1`` from ``x`` under the held input ``u``."""
        st = self._state
        Phi, Gu, Gd, d = st["Phi"], st["Gu"], st["Gd"], st["d"][k]
        gu = Gu @ u
        y = np.asarray(x, dtype=np.float64)
        for j in range(st["M"]):
            y = Phi @ y + gu + Gd @ d[j]
        return y

    def wind_samples(self) -> FloatArray:
        """The wind plus gust acceleration of the last run at the sub-interval midpoints, ``(K*M, 3)``."""
        if "wind" not in self._state:
            raise InvalidParameterError("wind_samples() needs a run: call start() first.")
        return np.array(self._state["wind"])

    # ------------------------------------------------------------ the cascade's hook
    def _gusts(self, t: FloatArray, rng: np.random.Generator) -> FloatArray:
        """The Gauss–Markov gusts on the increasing grid ``t`` (exactly discretised)."""
        sigma = np.asarray(self.gust_std)
        gust = np.zeros((t.size, 3))
        if np.any(sigma > 0):
            xi = rng.standard_normal((t.size, 3))
            gust[0] = sigma * xi[0]
            for j in range(1, t.size):
                a = math.exp(-(t[j] - t[j - 1]) / self.gust_tau)
                gust[j] = a * gust[j - 1] + sigma * math.sqrt(1.0 - a * a) * xi[j]
        return gust

    def cascade_start(self, vehicle: Any, K: int, h: float) -> None:
        """Prepare a cascade run of ``K`` samples of ``h`` for ``vehicle`` (draws the gusts and the noise)."""
        ss = np.random.SeedSequence(self.seed)
        gust_rng, noise_rng = (np.random.default_rng(s) for s in ss.spawn(2))
        t = np.linspace(0.0, K * h, 50 * K + 1)
        w = np.ascontiguousarray(np.asarray(self.wind)[None, :] + self._gusts(t, gust_rng))
        drag = np.asarray(vehicle.drag, dtype=np.float64)
        self._state.update(
            t_wind=t, wind_grid=w, wind=w, wind_dt=float(K * h) / (t.size - 1), noise_rng=noise_rng,
            dD=(drag * (np.asarray(self.drag_factor) - 1.0)).tolist(), kT1=self.thrust_gain - 1.0,
            Ji=np.asarray(vehicle.J_inv, dtype=np.float64), tau_t=[], tau_v=[],
        )

    def _wind_at(self, t: float) -> FloatArray:
        """Wind plus gust at ``t``: linear between the points of the uniform grid, held beyond its ends.

        O(1) per call (the grid is uniform): the field calls it four times per
        RK4 step, 50 000 times in a 25 s run.  (``np.interp`` on a column of the
        grid copied the column on every call: a disturbed cascade run took
        12x the nominal one; see note 92.)
        """
        st = self._state
        w = st["wind_grid"]
        u = t / st["wind_dt"]
        j = min(max(int(u), 0), w.shape[0] - 2)
        a = min(max(u - j, 0.0), 1.0)
        return (1.0 - a) * w[j] + a * w[j + 1]

    def _delayed_torque(self, t: float, tau_now: Any) -> FloatArray:
        """The torque commanded at ``t - inner_delay``, linear between the recorded RK4 nodes.

        The nodes are a Python list searched by bisection, O(log n) per call
        (``np.searchsorted`` on the list converted all of it on every call).
        """
        ts, vs = self._state["tau_t"], self._state["tau_v"]
        if not ts or self.inner_delay == 0.0:
            return np.asarray(tau_now, dtype=np.float64)
        s = t - self.inner_delay
        if s <= ts[0]:
            return np.asarray(vs[0])
        if s >= ts[-1]:
            return np.asarray(vs[-1])
        j = bisect.bisect_right(ts, s)
        a = (s - ts[j - 1]) / (ts[j] - ts[j - 1])
        return (1.0 - a) * np.asarray(vs[j - 1]) + a * np.asarray(vs[j])

    def cascade_field(self, rates: Any) -> Any:
        r"""Wrap the cascade's nominal vector field ``rates(y, T, R_des, W) -> (dy, tau)`` with the disturbance.

        Returns ``field(y, T, R_des, W, t, node) -> (dy, tau)``: ``dy`` with the
        velocity rows of the disturbed body and the angular acceleration of the
        delayed torque (:math:`\dot\omega` is affine in the torque, so the
        delayed torque enters as :math:`J^{-1}(\tau_{applied} - \tau)`); ``tau`` is
        the torque the law commands.  ``node=True`` records ``tau`` at ``t``
        (the RK4 node) for the delay.  Call :meth:`cascade_start` first.
        """
        st = self._state
        if "dD" not in st:
            raise InvalidParameterError("cascade_field() needs cascade_start() first.")
        dD, kT1, Ji = st["dD"], st["kT1"], st["Ji"]
        delay = self.inner_delay > 0.0
        windy = bool(np.any(st["wind_grid"]))

        def field(y: FloatArray, T: float, Rd: Any, W: Any, t: float, node: bool = False) -> tuple[FloatArray, Any]:
            dy, tau = rates(y, T, Rd, W)
            if node and delay:
                st["tau_t"].append(t)
                st["tau_v"].append(list(tau))
            dy = np.array(dy)
            # thrust gain and drag mismatch on the body: -(k_T - 1) T R e3 - (D_t - D) v
            dy[3] += -kT1 * T * y[8] - dD[0] * y[3]
            dy[4] += -kT1 * T * y[11] - dD[1] * y[4]
            dy[5] += -kT1 * T * y[14] - dD[2] * y[5]
            if windy:
                dy[3:6] += self._wind_at(t)
            if delay:
                dy[15:18] += Ji @ (self._delayed_torque(t, tau) - np.asarray(tau, dtype=np.float64))
            return dy, tau

        return field
