"""Scenario files: a design described in TOML, validated, and turned into objects.

A scenario has a top level (``name``, ``description``, ``duration``) and the
sections ``[vehicle]``, ``[reference]``, ``[outer_loop]`` and
``[certificate]``; :data:`SCHEMA` lists every key with its type, unit and
default, and ``docs/scenario.md`` documents them.  Unknown keys are rejected
(a typo must not silently fall back to a default), and so are missing
required keys and values of the wrong type.

The paper's case study is bundled: :func:`paper_scenario`, or
``mpccert certify --scenario paper``; the same file is shipped as
``examples/paper.toml``.

:class:`Scenario` is the only reader of the schema: its methods build the
library's objects from the table (:meth:`Scenario.model`,
:meth:`Scenario.reference`, :meth:`Scenario.margin`,
:meth:`Scenario.initial_condition`, :meth:`Scenario.attitude_gains`, ...) and run
the flows a user runs (:meth:`Scenario.certify`,
:meth:`Scenario.controller_certificate`, :meth:`Scenario.simulate`,
:meth:`Scenario.cascade`); the modules below it take those objects, never
the table.  The CLI and the report call the same methods.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from os import PathLike
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from .cascade import DEFAULT_MAX_TURN, AttitudeGains, CascadeResult, InitialCondition, run_cascade
from .certificate import Certificate, certify
from .errors import ExpressionError, InvalidParameterError, MpcCertError, ScenarioError
from .expressions import expression_size
from .margin import ThrustMargin
from .model import OuterLoopModel
from .ball import Ball, ball, constraint_set_by_name
from .mpc import ALL_CONTROLLERS, Backend, TrackingMPC
from .polytope import Polytope, cube
from .quadrotor import QuadrotorParameters, RigidBodyState, yaw_rotation
from .reference import FlatReference
from .simulate import SimulationResult, simulate_outer_loop
from .stability import DEFAULT_CIRCLE_TOL
from .trajectories import PolynomialReference, read_samples

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["Scenario", "load_scenario", "paper_scenario", "parse_scenario", "controller_certificate", "SCHEMA",
           "BUNDLED", "build_reference", "reference_note", "REFERENCE_KEYS"]

_REQUIRED = object()


@dataclass(frozen=True)
class _Key:
    kind: str          # "number", "int", "string", "numbers3", "strings3", "weight12", "weight3"
    default: Any
    doc: str


SCHEMA: dict[str, dict[str, _Key]] = {
    "": {
        "name": _Key("string", _REQUIRED, "label of the scenario"),
        "description": _Key("string", "", "free text"),
        "duration": _Key("number", _REQUIRED, "length of the run [s], a whole number of samples h"),
    },
    "vehicle": {
        "g": _Key("number", 9.81, "gravitational acceleration [m/s^2]"),
        "drag": _Key("numbers3", _REQUIRED, "mass-normalised drag d_x, d_y, d_z [1/s]"),
        "T_max": _Key("number", _REQUIRED, "maximal mass-normalised thrust [m/s^2], > g"),
        "J": _Key("weight3", (2.5e-3, 2.1e-3, 4.3e-3), "inertia J [kg m^2]: 3 diagonal entries or a 3x3 matrix (the paper prints g m^2)"),
        "A": _Key("weight3", (0.1, 0.1, 0.1), "torque per body velocity, the term A R^T v [N s]: 3 diagonal entries or a 3x3 matrix"),
        "C": _Key("weight3", (0.5, 0.5, 0.5), "rotational damping, the term C omega [N m s]: 3 diagonal entries or a 3x3 matrix"),
        "tau_g": _Key("numbers3", (0.0, 0.0, 0.0), "gyroscopic torque tau_g [N m]"),
    },
    "reference": {
        "kind": _Key("string", "expressions", "'expressions', 'polynomial', 'waypoints' or 'samples' (see REFERENCE_KEYS)"),
        "position": _Key("strings3", None, "kind 'expressions' (required): p_bar(t), three expressions in t [m], NED"),
        "yaw": _Key("string", "0", "heading psi_bar(t) [rad], an expression in t (kinds 'expressions', 'polynomial', 'waypoints'; not with yaw_coefficients / yaw_waypoints)"),
        "durations": _Key("data", None, "kinds 'polynomial', 'waypoints' (required): segment durations [s], each > 0"),
        "coefficients": _Key("data", None, "kind 'polynomial' (required): per segment the x, y, z coefficient lists, ascending powers of tau = t - t_start"),
        "yaw_coefficients": _Key("data", None, "kind 'polynomial': per segment one yaw coefficient list [rad]"),
        "waypoints": _Key("data", None, "kind 'waypoints' (required): [x, y, z] points [m], NED, joined by minimum snap"),
        "yaw_waypoints": _Key("data", None, "kind 'waypoints': heading at each waypoint [rad]"),
        "closed": _Key("bool", False, "kinds 'polynomial', 'waypoints': a closed course flown lap after lap"),
        "file": _Key("string", None, "kind 'samples' (required): CSV t,x,y,z[,yaw], path relative to the scenario file"),
        "degree": _Key("int", 5, "kind 'samples': spline degree, 5 to 9"),
    },
    "outer_loop": {
        "h": _Key("number", _REQUIRED, "MPC sampling period [s]"),
        "gamma": _Key("number", _REQUIRED, "filter time constant [s]"),
        "delta": _Key("number", _REQUIRED, "lower thrust margin delta of rho(t) [m/s^2], >= 0"),
        "horizon": _Key("int", _REQUIRED, "prediction horizon N"),
        "Q": _Key("weight12", _REQUIRED, "stage state weight: 12 diagonal entries or a 12x12 matrix"),
        "Q_layout": _Key("string", _REQUIRED, "layout Q is written in: 'per-axis' or 'block'"),
        "R": _Key("weight3", _REQUIRED, "stage input weight: 3 diagonal entries or a 3x3 matrix"),
        "polytope": _Key("string", _REQUIRED, "the set U: 'dodecahedron' (C-MPC), 'cube' (D-MPC), 'octahedron', 'icosahedron', 'sphere-fibonacci-<n>', 'geodesic-<f>', or 'ball' (the exact ||a_d|| <= rho)"),
    },
    "inner_loop": {
        "K_omega_factor": _Key("number", 30.0, "K_omega = K_omega_factor * J (eq. tau)"),
        "K_R_factor": _Key("number", 70.0, "K_R = K_R_factor * J (eq. tau)"),
        "k": _Key("numbers3", (4.5, 5.0, 5.5), "attitude weights k_1, k_2, k_3 > 0 (eq. tau)"),
    },
    "simulation": {
        "initial_position": _Key("numbers3", (0.0, 0.0, 0.0), "p(0) of the cascade run [m], NED"),
        "initial_velocity": _Key("numbers3", (0.0, 0.0, 0.0), "v(0) [m/s]"),
        "initial_yaw": _Key("number", None, "heading of the level initial attitude [rad]; absent: psi_bar(0)"),
        "initial_angular_velocity": _Key("numbers3", (0.0, 0.0, 0.0), "omega(0) [rad/s]"),
        "substeps": _Key("int", 25, "RK4 steps per MPC sample h of the cascade run"),
    },
    "certificate": {
        "mc_method": _Key("string", "lyapunov", "'lyapunov' or 'sdp'"),
        "kappa_fraction": _Key("number", 0.5, "kappa / kappa_sup, in (0, 1)"),
        "lu_factor": _Key("number", 1.01, "L_u u_max, > 1"),
        "theta_factor": _Key("number", 1.0, "Theta / Theta_min, >= 1"),
    },
}
"""Every scenario key: section -> key -> (kind, default, documentation)."""

BUNDLED = {"paper": "paper.toml"}
"""Bundled scenarios by name."""

MAX_INTERVALS = 100_000
"""Cap on the number of sampling intervals ``(duration + horizon h) / h`` (the paper: 520; a
one-hour mission at h = 0.05 s: 72 020, whose float certificate takes about 2 s)."""
MAX_HORIZON = 50
"""Cap on the prediction horizon ``outer_loop.horizon`` (the paper: 20)."""
MAX_SUBSTEPS = 1000
"""Cap on ``simulation.substeps`` (RK4 steps per sample; the paper's run: 25)."""
MAX_RK4_STEPS = 2_000_000
"""Cap on the RK4 steps of a cascade run, ``(duration / h) * substeps`` (the paper: 12 500; a
one-hour mission: 1 800 000, a few minutes of simulation)."""
H_OVER_GAMMA = (1e-3, 50.0)
"""Accepted range of ``outer_loop.h / outer_loop.gamma`` (the paper: 0.5).  Outside it the
discretised filter is numerically degenerate: ``e^{-h/gamma}`` underflows above, the
input matrix vanishes below."""
KAPPA_FRACTION_MIN = 1e-6
"""Smallest accepted ``certificate.kappa_fraction``: below it ``K = -kappa B^T M_c A`` is
zero to round-off and ``A + B K`` is not Schur in floating point."""
MAX_MARGIN_WORK = 5_000_000
"""Cap on ``intervals * nodes``, where ``nodes`` is the size of the velocity and acceleration
expressions of the reference (6 components; the paper: 520 * 30): the thrust margin evaluates
them about 30 times per interval, at a cost that grows with their size (a one-hour run of the
paper's reference: 2.2 million)."""
MAX_GRID_POINTS = 4 * MAX_INTERVALS + 1
"""Points of the grid on which the reference is checked at load (``h/4`` apart, from ``t = 0``)."""


def _where(section: str, key: str) -> str:
    return f"{section}.{key}" if section else key


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _preview(value: Any, limit: int = 80) -> str:
    """``repr(value)`` cut to ``limit`` characters with an ellipsis (messages never echo a huge value)."""
    try:
        text = repr(value)
    except ValueError:  # an int too large for repr (sys.int_info.str_digits_check_threshold)
        text = f"<an integer of about {int(value.bit_length() * 0.30103)} digits>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _float(where: str, value: Any) -> float:
    """A TOML number as a finite float; a huge integer, NaN or infinity is rejected here, at parse time."""
    try:
        x = float(value)
    except OverflowError:
        raise ScenarioError(
            f"{where}: the integer {_preview(value)} does not fit a float (at most about 1.8e308); give a real value."
        ) from None
    if x != x or x in (float("inf"), float("-inf")):
        raise ScenarioError(f"{where} must be a finite number; got {x}. Replace NaN/inf by a real value.")
    return x


def _convert(where: str, kind: str, value: Any) -> Any:
    def bad(expected: str) -> ScenarioError:
        return ScenarioError(f"{where} must be {expected}; got {_preview(value)}.")

    if kind == "number":
        if not _is_number(value):
            raise bad("a number")
        return _float(where, value)
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad("an integer")
        return int(value)
    if kind == "string":
        if not isinstance(value, str):
            raise bad("a string")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise bad("true or false")
        return value
    if kind == "data":  # nested lists, checked by the section's own validation (_check_reference)
        if not isinstance(value, list):
            raise bad("a list")
        return value
    if kind == "numbers3":
        if not (isinstance(value, list) and len(value) == 3 and all(_is_number(v) for v in value)):
            raise bad("a list of 3 numbers")
        return tuple(_float(f"{where}[{i}]", v) for i, v in enumerate(value))
    if kind == "strings3":
        if not (isinstance(value, list) and len(value) == 3 and all(isinstance(v, str) for v in value)):
            raise bad("a list of 3 strings (expressions in t)")
        return tuple(value)
    if kind in ("weight12", "weight3"):
        n = 12 if kind == "weight12" else 3
        if isinstance(value, list) and len(value) == n and all(_is_number(v) for v in value):
            return tuple(_float(f"{where}[{i}]", v) for i, v in enumerate(value))
        if (
            isinstance(value, list) and len(value) == n
            and all(isinstance(r, list) and len(r) == n and all(_is_number(v) for v in r) for r in value)
        ):
            return tuple(tuple(_float(f"{where}[{i}][{j}]", v) for j, v in enumerate(r)) for i, r in enumerate(value))
        raise bad(f"a list of {n} numbers (the diagonal) or a {n}x{n} nested list")
    raise AssertionError(kind)  # pragma: no cover - schema is internal


@dataclass(frozen=True)
class Scenario:
    """A validated design: what :func:`load_scenario` returns.

    The values are plain Python data (see :data:`SCHEMA`); the methods build
    the library objects from them, once each.

    Attributes
    ----------
    values : dict
        ``{section: {key: value}}`` with every default filled in; the top
        level is section ``""``.
    source : str
        Where the scenario came from (a path, or ``"bundled:paper"``).
    """

    values: dict[str, dict[str, Any]]
    source: str = "<memory>"
    _cache: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def __getitem__(self, dotted: str) -> Any:
        """``scenario["outer_loop.h"]``; a top-level key is ``scenario["duration"]``."""
        section, _, key = dotted.rpartition(".")
        try:
            return self.values[section][key]
        except KeyError:
            raise KeyError(f"no scenario key {dotted!r}") from None

    @property
    def name(self) -> str:
        """The scenario's ``name``."""
        return str(self.values[""]["name"])

    def to_dict(self) -> dict[str, Any]:
        """The scenario as TOML-shaped data (tuples as lists, unset optional keys left out)."""

        def plain(v: Any) -> Any:
            return [plain(x) for x in v] if isinstance(v, (tuple, list)) else v

        out: dict[str, Any] = {k: plain(v) for k, v in self.values[""].items() if v is not None}
        for section, table in self.values.items():
            if section:
                out[section] = {k: plain(v) for k, v in table.items() if v is not None}
        return out

    def updated(self, changes: dict[str, Any], *, source: str | None = None,
                prebuilt: Callable[["Scenario"], None] | None = None) -> "Scenario":
        """A new, re-validated scenario with some values replaced.

        Parameters
        ----------
        changes : dict
            ``{"outer_loop.gamma": 0.5, "duration": 10.0, ...}``; each key must
            exist in :data:`SCHEMA`.
        source : str, optional
            Label of the new scenario; default ``"<source> (modified)"``.
        prebuilt : callable, optional
            Passed to :func:`parse_scenario`.

        Examples
        --------
        >>> s = paper_scenario().updated({"outer_loop.gamma": 0.5})
        >>> s["outer_loop.gamma"]
        0.5
        """
        data = self.to_dict()
        for dotted, value in changes.items():
            section, _, key = dotted.rpartition(".")
            if section not in SCHEMA or key not in SCHEMA[section]:
                raise ScenarioError(f"unknown scenario key {dotted!r}; see mpccert.scenario.SCHEMA.")
            table = data if section == "" else data.setdefault(section, {})
            table[key] = list(value) if isinstance(value, tuple) else value
        return parse_scenario(data, source=source or f"{self.source} (modified)", prebuilt=prebuilt)

    def _once(self, key: str, build: Callable[[], Any], label: str) -> Any:
        if key not in self._cache:
            try:
                self._cache[key] = build()
            except MpcCertError as exc:
                sep = "" if label.endswith(".") else ": "
                raise type(exc)(f"{self.source}: {label}{sep}{exc}") from exc
        return self._cache[key]

    def _validate(self) -> None:
        """Build what every subcommand needs and check the reference on the whole run, at load.

        The reference is evaluated on ``t = 0, h/4, ..., duration + horizon h``:
        position and its derivatives to order 4, yaw to order 2, and the full
        reference (attitude, body rate, torque) that the cascade tracks, so
        that a value that is complex, infinite or undefined anywhere on the
        run (``sqrt(t)`` as the yaw at ``t = 0``) is bad input for every
        subcommand, not a failure in the middle of a simulation.
        """
        self.polytope()
        self.model()
        ref = self.reference()
        vehicle = self.vehicle()
        o = self.values["outer_loop"]
        n = round(self.values[""]["duration"] / o["h"]) + o["horizon"]
        nodes = sum(expression_size(e) for order in (1, 2) for e in ref.derivative_expr(order)) \
            if hasattr(ref, "derivative_expr") else 0
        _check_reference_covers(self.values, ref, self.source)
        if n * nodes > MAX_MARGIN_WORK:
            raise ScenarioError(
                f"{self.source}: reference.position is too costly for this run: its velocity and acceleration "
                f"have {nodes} expression nodes, times {n} sampling intervals = {n * nodes} (the cap is "
                f"{MAX_MARGIN_WORK}). Simplify the expressions or shorten the run."
            )
        # "reference_checked": the grid check below passed for these values; a sweep's object pool
        # (mpccert._sweep_pool) sets it for a scenario whose reference, vehicle, duration, h and
        # horizon equal those of one it already validated, since the check depends on nothing else
        if not self._cache.get("reference_checked"):
            grid = np.linspace(0.0, n * o["h"], min(4 * n + 1, MAX_GRID_POINTS))
            try:
                for k in range(5):
                    ref.derivative(k, grid)
            except ExpressionError as exc:
                raise ScenarioError(f"{self.source}: reference.position: {exc}") from exc
            try:
                for quantity in (ref.yaw, ref.yaw_rate, ref.yaw_acceleration):
                    quantity(grid)
            except ExpressionError as exc:
                raise ScenarioError(f"{self.source}: reference.yaw: {exc}") from exc
            try:
                with np.errstate(all="ignore"):
                    traj = ref.trajectory(grid, vehicle)
            except MpcCertError as exc:
                raise ScenarioError(f"{self.source}: reference: {exc}") from exc
            bad = ~np.all(np.isfinite(traj.torque), axis=1) | ~np.all(np.isfinite(traj.angular_velocity), axis=1)
            if np.any(bad):
                t_bad = float(grid[int(np.argmax(bad))])
                raise ScenarioError(
                    f"{self.source}: reference: the body rate or the torque of the reference is not finite at "
                    f"t = {t_bad!r}. Change reference.position or reference.yaw."
                )
            self._cache["reference_checked"] = True
        self.attitude_gains()
        self.initial_condition()

    def model(self) -> OuterLoopModel:
        """The :class:`~mpccert.model.OuterLoopModel` of ``[vehicle]`` and ``[outer_loop]``."""
        v, o = self.values["vehicle"], self.values["outer_loop"]
        return self._once("model", lambda: OuterLoopModel(drag=v["drag"], gamma=o["gamma"], h=o["h"]), "outer_loop.h, outer_loop.gamma")

    def reference(self) -> FlatReference | PolynomialReference:
        """The reference of ``[reference]``: a :class:`~mpccert.reference.FlatReference` (``kind =
        "expressions"``) or a :class:`~mpccert.trajectories.PolynomialReference` (the other kinds)."""
        v, r = self.values["vehicle"], self.values["reference"]
        return self._once("reference", lambda: build_reference(r, g=v["g"], drag=v["drag"]), "reference.")

    def vehicle(self) -> QuadrotorParameters:
        """The :class:`~mpccert.quadrotor.QuadrotorParameters` of ``[vehicle]``."""
        v = self.values["vehicle"]
        return self._once(
            "vehicle",
            lambda: QuadrotorParameters(
                g=v["g"], J=v["J"], drag=v["drag"], tau_g=v["tau_g"], A=v["A"], C=v["C"], T_max=v["T_max"]
            ),
            "vehicle",
        )

    def margin(self) -> ThrustMargin:
        """The :class:`~mpccert.margin.ThrustMargin` over the run plus the horizon."""
        v, o = self.values["vehicle"], self.values["outer_loop"]
        ref = self.reference()
        return self._once(
            "margin",
            lambda: ThrustMargin(
                ref, v["T_max"], o["delta"], o["h"],
                duration=self.values[""]["duration"], horizon=o["horizon"],
            ),
            "thrust margin",
        )

    def polytope(self) -> Polytope | Ball:
        """The set named by ``outer_loop.polytope``: a polytope, or the ball for ``"ball"``."""
        return self._once("polytope", lambda: constraint_set_by_name(self.values["outer_loop"]["polytope"]), "outer_loop.polytope")

    @property
    def h(self) -> float:
        """The sampling period ``outer_loop.h`` [s]."""
        return float(self.values["outer_loop"]["h"])

    @property
    def duration(self) -> float:
        """The length of the run ``duration`` [s] (a whole number of samples)."""
        return float(self.values[""]["duration"])

    def rk4_substeps(self) -> int:
        """``simulation.substeps``: RK4 steps per MPC sample of the cascade."""
        return int(self.values["simulation"]["substeps"])

    def steps_of(self, duration: float) -> int:
        """The number of MPC samples in ``duration`` seconds, at most the scenario's.

        Raises
        ------
        InvalidParameterError
            If ``duration`` is not a positive whole number of samples ``h``
            or exceeds the scenario's ``duration``.
        """
        h = self.h
        if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not duration > 0:
            raise InvalidParameterError(f"duration must be a positive number of seconds; got {duration!r}.")
        k = round(duration / h)
        if k < 1 or abs(k * h - duration) > 1e-9 * max(1.0, duration):
            raise InvalidParameterError(
                f"duration must be a positive whole number of samples h = {h}; got {duration} "
                f"({duration / h:.6g} samples). Use e.g. {max(1, k) * h:g}."
            )
        if k > round(self.duration / h):
            raise InvalidParameterError(
                f"duration = {duration:g} s exceeds the scenario's duration = {self.duration:g} s "
                "(the certificate's radii cover only the scenario's run); raise the scenario's duration."
            )
        return int(k)

    def attitude_gains(self) -> AttitudeGains:
        """The inner-loop gains of ``[inner_loop]``: :math:`K_\\omega`, :math:`K_R` as factors of ``J``, and ``k``."""
        inner = self.values["inner_loop"]
        return self._once(
            "gains",
            lambda: AttitudeGains.proportional(
                self.vehicle().J, omega_factor=inner["K_omega_factor"], attitude_factor=inner["K_R_factor"],
                k=inner["k"],
            ),
            "inner_loop",
        )

    def initial_condition(self) -> InitialCondition:
        """The cascade's initial state of ``[simulation]`` (keys ``initial_*``).

        Level, heading ``simulation.initial_yaw`` (absent: the reference's
        :math:`\\bar\\psi(0)`), at ``initial_position`` with
        ``initial_velocity`` and ``initial_angular_velocity``, filter at
        rest (:math:`a_d = \\eta = 0`).
        """
        sim = self.values["simulation"]

        def build() -> InitialCondition:
            yaw = sim["initial_yaw"]
            psi = float(self.reference().yaw(0.0)[0]) if yaw is None else float(yaw)
            body = RigidBodyState(
                p=sim["initial_position"], v=sim["initial_velocity"], R=yaw_rotation(psi),
                omega=sim["initial_angular_velocity"],
            )
            return InitialCondition(body)

        return self._once("initial", build, "simulation")

    def _certificate_settings(self, overrides: Mapping[str, Any]) -> dict[str, Any]:
        unknown = set(overrides) - set(SCHEMA["certificate"])
        if unknown:
            raise ScenarioError(
                f"unknown certificate override(s) {sorted(unknown)}; allowed: {sorted(SCHEMA['certificate'])}."
            )
        return {**self.values["certificate"], **overrides}

    def _certify(self, margin: ThrustMargin, poly: Polytope, settings: Mapping[str, Any], rigorous: bool) -> Certificate:
        o = self.values["outer_loop"]
        return certify(
            self.model(), margin, poly, o["Q"], o["R"], o["horizon"], Q_layout=o["Q_layout"],
            mc_method=settings["mc_method"], kappa_fraction=settings["kappa_fraction"],
            lu_factor=settings["lu_factor"], theta_factor=settings["theta_factor"],
            rigorous=rigorous,
        )

    def certify(self, *, rigorous: bool = False, **overrides: Any) -> Certificate:
        """:func:`~mpccert.certificate.certify` with the scenario's settings.

        Keyword arguments override ``[certificate]`` settings
        (``mc_method``, ``kappa_fraction``, ``lu_factor``, ``theta_factor``);
        any other name is a :class:`~mpccert.errors.ScenarioError`.
        ``rigorous=True`` proves every check in ball arithmetic
        (:mod:`mpccert.rigorous`).
        """
        settings = self._certificate_settings(overrides)
        margin, poly = self.margin(), self.polytope()
        return self._once(
            "certificate:" + ("rigorous:" if rigorous else "") + repr(sorted(settings.items())),
            lambda: self._certify(margin, poly, settings, rigorous),
            "certificate",
        )

    def controller_certificate(self, controller: str, **overrides: Any) -> Certificate:
        """The certificate of one of the controllers (:data:`~mpccert.mpc.ALL_CONTROLLERS`).

        ``"c-mpc"`` uses the scenario's ``outer_loop.polytope`` (the
        dodecahedron in the paper scenario: the set :meth:`certify`
        certifies, so ``certify`` and ``simulate`` agree), ``"d-mpc"`` the
        cube, ``"ball-mpc"`` the exact ball (:func:`mpccert.ball.ball`), all
        with the time-varying :math:`\\rho(k)`; ``"baseline"`` uses the cube with
        the constant radius :math:`\\min_t\\rho(t)` (see
        :meth:`~mpccert.margin.ThrustMargin.to_time_invariant`).  The paper's
        Baseline (from its reference [Alexpaper]) also has an auxiliary
        stabilising constraint that the paper does not give; ours is the
        time-invariant decoupled variant without it.  ``overrides`` as in
        :meth:`certify`.
        """
        if controller not in ALL_CONTROLLERS:
            raise InvalidParameterError(f"controller must be one of {sorted(ALL_CONTROLLERS)}; got {controller!r}.")
        settings = self._certificate_settings(overrides)

        def build() -> Certificate:
            margin = self.margin()
            if controller == "baseline":
                margin = margin.to_time_invariant()
            poly = {"c-mpc": self.polytope, "ball-mpc": ball}.get(controller, cube)()
            return self._certify(margin, poly, settings, False)

        return self._once(f"controller:{controller}:{sorted(settings.items())!r}", build, f"certificate of {controller}")

    def simulate(
        self,
        controller: str,
        *,
        backend: Backend = "fast",
        x0: Any = None,
        steps: int | None = None,
        solver_settings: Mapping[str, Any] | None = None,
        disturbance: Any = None,
    ) -> SimulationResult:
        """Run one of the paper's controllers over the scenario's outer loop: the one closed-loop runner.

        Builds :class:`~mpccert.mpc.TrackingMPC` on
        :meth:`controller_certificate` and calls
        :func:`~mpccert.simulate.simulate_outer_loop` with the scenario's
        reference and its (time-varying) thrust margin.

        Parameters
        ----------
        controller : {"c-mpc", "d-mpc", "baseline"}
        backend : {"fast", "cvxpy", "active-set"}, optional
            Default ``"fast"``.
        x0 : (12,) array_like, optional
            Initial error (block order); default the error of
            :meth:`initial_condition` (``[simulation]``: position and
            velocity, filter at rest), the same start as the cascade's and
            the sweep's (docs/paper-notes.md, note 55).  For the defaults
            it is :func:`~mpccert.simulate.initial_error_at_rest`.
        steps : int, optional
            MPC steps; default the whole run.
        solver_settings : mapping, optional
            Clarabel settings (see :class:`~mpccert.mpc.TrackingMPC`).
        disturbance : object, optional
            A disturbed plant (see :func:`~mpccert.simulate.simulate_outer_loop`).

        Returns
        -------
        SimulationResult
        """
        mpc = TrackingMPC(self.controller_certificate(controller), backend=backend, solver_settings=solver_settings)
        reference = self.reference()
        start = self.initial_condition().error_state(reference) if x0 is None else x0
        return simulate_outer_loop(mpc, reference, self.margin(), start, steps=steps, controller=controller,
                                   disturbance=disturbance)

    def cascade(
        self,
        controller: str = "c-mpc",
        *,
        initial: InitialCondition | None = None,
        duration: float | None = None,
        substeps: int | None = None,
        max_turn: float = DEFAULT_MAX_TURN,
        gains: AttitudeGains | None = None,
        backend: Backend = "fast",
        solver_settings: Mapping[str, Any] | None = None,
        disturbance: Any = None,
    ) -> CascadeResult:
        """Simulate the full cascade (rigid body, inner loop, MPC) under one of the paper's controllers.

        Parameters
        ----------
        controller : {"c-mpc", "d-mpc", "baseline"}, optional
            Default ``"c-mpc"``.
        initial : InitialCondition, optional
            Default :meth:`initial_condition`.
        duration : float, optional
            Length of the run [s], a whole number of samples, at most the
            scenario's ``duration``; default the scenario's.
        substeps : int, optional
            RK4 steps per sample; default ``simulation.substeps``.
        max_turn : float, optional
            Refinement threshold of :func:`~mpccert.cascade.run_cascade` [rad].
        gains : AttitudeGains, optional
            Default :meth:`attitude_gains`.
        backend : {"fast", "cvxpy", "active-set"}, optional
            MPC back end.
        solver_settings : mapping, optional
            Passed to :class:`~mpccert.mpc.TrackingMPC`.
        disturbance : PlantDisturbance, optional
            A disturbed plant (:class:`mpccert.sweeps.PlantDisturbance`); see
            :func:`~mpccert.cascade.run_cascade`.

        Returns
        -------
        CascadeResult
        """
        if controller not in ALL_CONTROLLERS:
            raise InvalidParameterError(f"controller must be one of {sorted(ALL_CONTROLLERS)}; got {controller!r}.")
        steps = None if duration is None else self.steps_of(duration)
        mpc = TrackingMPC(self.controller_certificate(controller), backend=backend, solver_settings=solver_settings)
        return run_cascade(
            mpc, self.reference(), self.margin(), self.vehicle(),
            self.initial_condition() if initial is None else initial,
            gains=self.attitude_gains() if gains is None else gains, steps=steps,
            substeps=self.rk4_substeps() if substeps is None else substeps, max_turn=max_turn, controller=controller,
            disturbance=disturbance,
        )


def controller_certificate(scenario: Scenario, controller: str, **overrides: Any) -> Certificate:
    """:meth:`Scenario.controller_certificate`: the certificate of ``"c-mpc"``, ``"d-mpc"``, ``"baseline"`` or ``"ball-mpc"``."""
    if not isinstance(scenario, Scenario):
        raise InvalidParameterError(
            f"scenario must be a Scenario (from load_scenario or paper_scenario); got {type(scenario).__name__}."
        )
    return scenario.controller_certificate(controller, **overrides)


def parse_scenario(data: dict[str, Any], *, source: str = "<memory>", base_dir: str | Path | None = None,
                   prebuilt: Callable[[Scenario], None] | None = None) -> Scenario:
    """Validate a scenario given as a dict (the parsed TOML) and fill in defaults.

    ``base_dir`` is the directory a relative ``reference.file`` is read from (:func:`load_scenario`
    passes the scenario file's directory; default: the current directory).  The path is stored
    resolved (absolute), so :meth:`Scenario.updated` and :meth:`Scenario.to_dict` keep pointing at
    the same file.

    ``prebuilt(scenario)``, if given, is called after the values are checked and before the
    objects are built and validated; it may put into ``scenario._cache`` objects the caller built
    earlier *from the same inputs* (the sweep's per-worker pool, :mod:`mpccert._sweep_pool`), so
    that the reference's lambdified functions are not rebuilt for every sweep point.  The
    validation itself still runs on them.

    Raises
    ------
    ScenarioError
        For an unknown section or key, a missing required key, or a value of
        the wrong type; the message names the key and says what is expected.
    """
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario must be a table; got {type(data).__name__}.")
    sections = [s for s in SCHEMA if s]
    unknown_sections = sorted(k for k, v in data.items() if isinstance(v, dict) and k not in SCHEMA)
    if unknown_sections:
        raise ScenarioError(
            f"{source}: unknown section(s) {', '.join(f'[{s}]' for s in unknown_sections)}; "
            f"allowed: {', '.join(f'[{s}]' for s in sections)}."
        )
    values: dict[str, dict[str, Any]] = {}
    for section, keys in SCHEMA.items():
        table = data if section == "" else data.get(section, {})
        if not isinstance(table, dict):
            raise ScenarioError(f"{source}: [{section}] must be a table; got {table!r}.")
        given = {
            k: v for k, v in table.items()
            if not (section == "" and (k in sections or isinstance(v, dict)))
        }
        unknown = sorted(set(given) - set(keys))
        if unknown:
            where = f"[{section}]" if section else "the top level"
            raise ScenarioError(
                f"{source}: unknown key(s) {', '.join(_where(section, k) for k in unknown)} in {where}; "
                f"allowed: {', '.join(sorted(keys))}."
            )
        out: dict[str, Any] = {}
        for key, spec in keys.items():
            if key in given and given[key] is None and spec.default is None:
                out[key] = None    # an unset optional key, as Scenario.values holds it
            elif key in given:
                out[key] = _convert(f"{source}: {_where(section, key)}", spec.kind, given[key])
            elif spec.default is _REQUIRED:
                raise ScenarioError(f"{source}: missing required key {_where(section, key)} ({spec.doc}).")
            else:
                out[key] = spec.default
        values[section] = out
    _check_values(values, source)
    _check_reference(values["reference"], source, base_dir)
    scenario = Scenario(values, source)
    if prebuilt is not None:
        prebuilt(scenario)
    scenario._validate()
    return scenario


def _check_values(values: dict[str, dict[str, Any]], source: str) -> None:
    """Range checks and resource caps of every key, before any object is built.

    Each message names the scenario key, the value, the bound and what to do.
    """
    def fail(key: str, value: Any, problem: str, fix: str = "") -> ScenarioError:
        return ScenarioError(f"{source}: {key} {problem}; got {_preview(value)}." + (f" {fix}" if fix else ""))

    top, veh, ref, o = values[""], values["vehicle"], values["reference"], values["outer_loop"]
    inner, sim, cert = values["inner_loop"], values["simulation"], values["certificate"]

    # [outer_loop] and the run length
    h, gamma, duration, N = o["h"], o["gamma"], top["duration"], o["horizon"]
    if not h > 0:
        raise fail("outer_loop.h", h, "must be > 0 (the sampling period in s)")
    if not gamma > 0:
        raise fail("outer_loop.gamma", gamma, "must be > 0 (the filter time constant in s)")
    if not duration > 0:
        raise fail("duration", duration, "must be > 0 (the length of the run in s)")
    if not 1 <= N <= MAX_HORIZON:
        raise fail("outer_loop.horizon", N, f"must be an integer between 1 and {MAX_HORIZON} (the cap)",
                   "The paper uses 20; a longer horizon costs time in every MPC solve.")
    ratio = h / gamma
    lo, hi = H_OVER_GAMMA
    if not lo <= ratio <= hi:
        raise ScenarioError(
            f"{source}: outer_loop.h / outer_loop.gamma = {ratio:.3g} (h = {h:g}, gamma = {gamma:g}) is outside "
            f"[{lo:g}, {hi:g}], where the discretised filter is numerically sound (the paper: 0.05/0.1 = 0.5). "
            "Change h or gamma."
        )
    samples = duration / h
    intervals = samples + N
    if not intervals <= MAX_INTERVALS:
        raise ScenarioError(
            f"{source}: (duration + outer_loop.horizon * outer_loop.h) / outer_loop.h = {intervals:.4g} sampling "
            f"intervals (duration = {duration:g}, h = {h:g}, horizon = {N}) is above the cap of {MAX_INTERVALS} "
            "(the paper: 520). Shorten the run or lengthen h."
        )
    steps = round(samples)
    if steps < 1 or abs(steps * h - duration) > 1e-9 * max(1.0, duration):
        raise fail("duration", duration, f"must be a positive whole number of samples outer_loop.h = {h:g} "
                   f"({samples:.6g} samples)", f"Use e.g. {max(1, steps) * h:g}.")
    if not o["delta"] >= 0:
        raise fail("outer_loop.delta", o["delta"], "must be >= 0 (the lower thrust margin in m/s^2)")
    if o["Q_layout"] not in ("block", "per-axis"):
        raise fail("outer_loop.Q_layout", o["Q_layout"], "must be 'block' or 'per-axis'")
    _check_matrix(source, "outer_loop.Q", o["Q"], 12, "positive definite (the stage state weight)")
    _check_matrix(source, "outer_loop.R", o["R"], 3, "positive definite (the stage input weight)")

    # [vehicle]
    g, T_max = veh["g"], veh["T_max"]
    if not g > 0:
        raise fail("vehicle.g", g, "must be > 0 (the gravitational acceleration in m/s^2, e.g. 9.81)")
    if not T_max > g:
        raise fail("vehicle.T_max", T_max, f"must exceed vehicle.g = {g:g} (the vehicle must be able to hover)")
    for i, d in enumerate(veh["drag"]):
        if not d > 0:
            raise fail(f"vehicle.drag[{i}]", d, "must be > 0 (mass-normalised drag in 1/s; the paper assumes d > 0)")
        if not d * h > 10 * DEFAULT_CIRCLE_TOL:
            raise fail(
                f"vehicle.drag[{i}]", d,
                f"is too small for outer_loop.h = {h:g}: d h = {d * h:.3g} <= {10 * DEFAULT_CIRCLE_TOL:g}, so the "
                "velocity eigenvalue e^(-d h) of A_d cannot be told from the integrator's 1 and A_d is "
                "numerically not marginally stable", "Use a larger drag (the paper: 0.26 to 0.42 1/s).",
            )
    _check_matrix(source, "vehicle.J", veh["J"], 3, "positive definite (the inertia)")
    for key in ("A", "C"):
        _check_matrix(source, f"vehicle.{key}", veh[key], 3, None)

    # [inner_loop]
    for key in ("K_omega_factor", "K_R_factor"):
        if not inner[key] > 0:
            raise fail(f"inner_loop.{key}", inner[key], "must be > 0 (the gain is this factor times J)")
    for i, k in enumerate(inner["k"]):
        if not k > 0:
            raise fail(f"inner_loop.k[{i}]", k, "must be > 0 (eq. tau)")

    # [simulation]
    M = sim["substeps"]
    if not 1 <= M <= MAX_SUBSTEPS:
        raise fail("simulation.substeps", M, f"must be an integer between 1 and {MAX_SUBSTEPS} (the cap)",
                   "The paper's run uses 25 (a 2 ms RK4 step).")
    if steps * M > MAX_RK4_STEPS:
        raise ScenarioError(
            f"{source}: a cascade run of duration / outer_loop.h * simulation.substeps = {steps} * {M} = "
            f"{steps * M} RK4 steps is above the cap of {MAX_RK4_STEPS} (the paper: 12500). "
            "Lower simulation.substeps or shorten the run."
        )

    # [certificate]
    if cert["mc_method"] not in ("lyapunov", "sdp"):
        raise fail("certificate.mc_method", cert["mc_method"], "must be 'lyapunov' or 'sdp'")
    kf = cert["kappa_fraction"]
    if not KAPPA_FRACTION_MIN <= kf < 1:
        raise fail("certificate.kappa_fraction", kf, f"must lie in [{KAPPA_FRACTION_MIN:g}, 1): eq. (kappa) is "
                   f"strict, and below {KAPPA_FRACTION_MIN:g} the gain K vanishes in floating point",
                   "The default is 0.5.")
    if not cert["lu_factor"] > 1:
        raise fail("certificate.lu_factor", cert["lu_factor"], "must be > 1 (L_u u_max > 1)")
    if not cert["theta_factor"] >= 1:
        raise fail("certificate.theta_factor", cert["theta_factor"], "must be >= 1 (Theta >= Theta_min)")


def _check_matrix(source: str, key: str, value: Any, n: int, definite: str | None) -> None:
    """A weight or vehicle matrix (a diagonal or an n x n nested list): finite; symmetric PD if asked."""
    arr = np.array(value, dtype=np.float64)
    if arr.ndim == 1:
        arr = np.diag(arr)
    if not np.all(np.isfinite(arr)):
        raise ScenarioError(f"{source}: {key} must be finite; got {_preview(value)}.")
    if definite is None:
        return
    scale = max(1.0, float(np.max(np.abs(arr))))
    if float(np.max(np.abs(arr - arr.T))) > 1e-12 * scale:
        raise ScenarioError(f"{source}: {key} must be symmetric; got {_preview(value)}.")
    with np.errstate(all="ignore"):
        lam = np.linalg.eigvalsh(0.5 * (arr + arr.T))
    if not lam[0] > 0:
        raise ScenarioError(
            f"{source}: {key} must be {definite}; its smallest eigenvalue is {lam[0]:.6g}: {_preview(value)}."
        )
    if lam[-1] / lam[0] > 1e12:
        raise ScenarioError(
            f"{source}: {key} has condition number {lam[-1] / lam[0]:.3g} (the cap is 1e12): "
            f"{_preview(value)}. Rescale its entries to a narrower range."
        )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file.

    Raises
    ------
    ScenarioError
        If the file cannot be read, is not valid TOML, or fails validation.
    """
    if isinstance(path, bool) or not isinstance(path, (str, PathLike)):
        raise ScenarioError(
            f"load_scenario needs a path (str or os.PathLike) to a TOML file; got {type(path).__name__} "
            f"{_preview(path)}. For data already in memory use parse_scenario."
        )
    p = Path(path)
    try:
        text = p.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario file {_preview(str(p))}: {exc.strerror or exc}.") from exc
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{p}: not valid TOML: {exc}.") from exc
    return parse_scenario(data, source=str(p), base_dir=p.resolve().parent)


def bundled_text(name: str) -> str:
    """The TOML text of a bundled scenario."""
    if name not in BUNDLED:
        raise ScenarioError(f"no bundled scenario {name!r}; available: {', '.join(sorted(BUNDLED))}.")
    return resources.files("mpccert").joinpath("data", BUNDLED[name]).read_text(encoding="utf-8")


def paper_scenario(name: str = "paper") -> Scenario:
    """The bundled scenario ``name`` (default: the paper's case study)."""
    return parse_scenario(tomllib.loads(bundled_text(name)), source=f"bundled:{name}")


# ---------------------------------------------------------------------- [reference]
REFERENCE_KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "expressions": (("position",), ("yaw",)),
    "polynomial": (("durations", "coefficients"), ("yaw", "yaw_coefficients", "closed")),
    "waypoints": (("waypoints", "durations"), ("yaw", "yaw_waypoints", "closed")),
    "samples": (("file",), ("degree",)),
}
"""Per ``reference.kind``: its (required, optional) keys; ``kind`` itself is allowed with each."""


def _check_reference(ref: dict[str, Any], source: str, base_dir: str | Path | None) -> None:
    """The ``[reference]`` section: the kind, the keys it takes, and the sample file's path.

    Keys of another kind are rejected (a key that would be ignored is a mistake), required keys of
    the kind must be given.  A relative ``file`` is resolved against ``base_dir`` and stored
    absolute.  The values themselves are checked when the reference is built
    (:func:`build_reference`), with messages naming the key.
    """
    kind = ref["kind"]
    if kind not in REFERENCE_KEYS:
        raise ScenarioError(
            f"{source}: reference.kind must be one of {', '.join(repr(k) for k in REFERENCE_KEYS)}; got {_preview(kind)}."
        )
    required, optional = REFERENCE_KEYS[kind]
    defaults = {k: spec.default for k, spec in SCHEMA["reference"].items()}
    given = {k for k, v in ref.items() if k != "kind" and v != defaults[k]}
    extra = sorted(given - set(required) - set(optional))
    if extra:
        raise ScenarioError(
            f"{source}: {', '.join('reference.' + k for k in extra)} not used by reference.kind = {kind!r}; "
            f"its keys are {', '.join(required + optional)}. Remove {'them' if len(extra) > 1 else 'it'} or change the kind."
        )
    for key in required:
        if ref[key] is None:
            raise ScenarioError(
                f"{source}: missing required key reference.{key} for reference.kind = {kind!r} "
                f"({SCHEMA['reference'][key].doc})."
            )
    if kind == "samples":
        path = Path(ref["file"]).expanduser()
        if not path.is_absolute():
            path = Path(base_dir if base_dir is not None else Path.cwd()) / path
        ref["file"] = str(path.resolve())


def build_reference(ref: dict[str, Any], *, g: float, drag: Any) -> Any:
    """Build the reference of a validated ``[reference]`` section (see :data:`REFERENCE_KEYS`).

    Raises
    ------
    MpcCertError
        From the reference kind, with a message that names the argument (the key of the section).
    """
    kind = ref["kind"]
    yaw = ref["yaw"]
    if kind == "expressions":
        return FlatReference(ref["position"], yaw, g=g, drag=drag)
    # the default heading "0" of a piecewise kind is the zero polynomial (no expression to compile);
    # with yaw_coefficients / yaw_waypoints a yaw expression other than the default is a conflict
    yaw = None if yaw == SCHEMA["reference"]["yaw"].default else yaw
    try:
        if kind == "polynomial":
            return PolynomialReference.from_segments(
                ref["durations"], ref["coefficients"], ref["yaw_coefficients"], yaw=yaw, g=g, drag=drag,
                periodic=ref["closed"],
            )
        if kind == "waypoints":
            return PolynomialReference.from_waypoints(
                ref["waypoints"], ref["durations"], yaw=yaw, yaw_waypoints=ref["yaw_waypoints"],
                closed=ref["closed"], g=g, drag=drag,
            )
    except InvalidParameterError as exc:   # the messages start with the key: "reference." + message
        raise ScenarioError(str(exc)) from exc
    try:
        t, p, psi = read_samples(ref["file"])
        return PolynomialReference.from_samples(t, p, psi, degree=ref["degree"], g=g, drag=drag)
    except InvalidParameterError as exc:
        key = "degree" if str(exc).startswith("degree") else "file"
        raise ScenarioError(f"{key}: {exc}") from exc


def _check_reference_covers(values: dict[str, dict[str, Any]], ref: Any, source: str) -> None:
    """The run plus the horizon must lie where the reference is defined (or held, or repeated)."""
    covered = getattr(ref, "covered_until", None)
    if not callable(covered):
        return
    o = values["outer_loop"]
    needed = values[""]["duration"] + o["horizon"] * o["h"]
    until = covered()
    if needed > until * (1 + 1e-12):
        raise ScenarioError(
            f"{source}: the run needs the reference until duration + outer_loop.horizon * outer_loop.h = "
            f"{needed:g} s, but the {ref.kind} reference ends at {until:g} s and cannot be held there (it does "
            f"not end at rest). Shorten duration to at most {until - o['horizon'] * o['h']:g} s, or "
            f"{'log a longer flight' if ref.kind == 'samples' else 'end the trajectory at rest'}."
        )


def reference_note(scenario: "Scenario") -> str | None:
    """One line on a non-expression reference: its kind, span, what it does after its end, the fit.

    ``None`` for ``kind = "expressions"`` (their output is unchanged).  Says when the run is longer
    than the trajectory and the final point is held at rest (or the closed course repeated).
    """
    ref = scenario.reference()
    kind = getattr(ref, "kind", None)
    if kind is None:
        return None
    o = scenario.values["outer_loop"]
    needed = scenario.values[""]["duration"] + o["horizon"] * o["h"]
    parts = [f"{kind}, {ref.segments} segment{'s' if ref.segments != 1 else ''} of degree {ref.degree}, "
             f"t in [0, {ref.end_time:g}] s"]
    if ref.waypoints is not None:
        parts.append(f"minimum snap through {len(ref.waypoints)} waypoints")
    fit = ref.fit
    if fit is not None:
        parts.append(
            f"{fit.samples} samples, spline fit residual {fit.max_residual:.2g} m, every-other-sample check "
            f"{fit.half_position_difference:.2g} m / {fit.half_acceleration_difference:.2g} m/s^2"
        )
        if fit.sparse:
            parts.append(
                f"THE SAMPLES ARE TOO SPARSE for the requested smoothness (the acceleration is resolved only to "
                f"{fit.half_acceleration_difference:.2g} m/s^2 > {fit.sparse_tol:g} g): the thrust, the attitude and "
                f"the body rates of this reference are not those of the logged flight; log at a higher rate"
            )
    if needed > ref.end_time:
        if ref.periodic:
            parts.append(f"the run ({needed:g} s with the horizon) repeats the closed course")
        else:
            parts.append(f"the run ({needed:g} s with the horizon) holds the final point at rest after {ref.end_time:g} s")
    parts.append("thrust margin from exact segment minima")
    return "; ".join(parts)
