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

What lives where: this module holds :class:`Scenario` (the typed facade),
the loaders (:func:`parse_scenario`, :func:`load_scenario`,
:func:`paper_scenario`, :func:`bundled_text`) and
:func:`controller_certificate`.  Re-exported here from two private
modules: the schema tables (:data:`SCHEMA`, :data:`REFERENCE_KEYS`,
:data:`BUNDLED`, the caps ``MAX_*``), the conversion of TOML values and their
validation from ``mpccert._scenario_schema``; the building of the reference
from its section (:func:`build_reference`) and :func:`reference_note` from
``mpccert._scenario_reference``.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from os import PathLike
from pathlib import Path
from types import MappingProxyType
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
from ._scenario_reference import build_reference, reference_note  # re-exported (see the docstring)
from ._scenario_schema import (  # the schema, its conversion and validation; re-exported (see the docstring)
    _REQUIRED, BUNDLED, H_OVER_GAMMA, KAPPA_FRACTION_MIN, MAX_GRID_POINTS, MAX_HORIZON, MAX_INTERVALS,
    MAX_MARGIN_WORK, MAX_RK4_STEPS, MAX_SUBSTEPS, REFERENCE_KEYS, SCHEMA, _check_matrix, _check_reference,
    _check_reference_covers, _check_values, _convert, _float, _is_number, _Key, _preview, _where, validated_values,
)
from .simulate import SimulationResult, simulate_outer_loop
from .stability import DEFAULT_CIRCLE_TOL
from .trajectories import PolynomialReference, read_samples

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["Scenario", "load_scenario", "paper_scenario", "parse_scenario", "controller_certificate", "SCHEMA",
           "BUNDLED", "build_reference", "reference_note", "REFERENCE_KEYS"]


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

    def section(self, name: str) -> Mapping[str, Any]:
        """A read-only view of one section's resolved values (``""``: the top-level keys).

        For code that must key on a whole section's values (the sweep's object pool);
        everything else asks the typed accessors.
        """
        try:
            return MappingProxyType(self.values[name])
        except KeyError:
            raise KeyError(f"no scenario section {name!r}") from None

    def rows(self) -> tuple[tuple[str, Any], ...]:
        """Every resolved key as ``(dotted key, value)``, in schema order (for listings such as the report's)."""
        return tuple((f"{sec + '.' if sec else ''}{k}", v) for sec, table in self.values.items() for k, v in table.items())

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

    def certify_on(self, polytope: Polytope | Ball, *, rigorous: bool = False, **overrides: Any) -> Certificate:
        """:meth:`certify` with another set :math:`\\mathscr U`: everything else is the scenario's.

        The scenario's model, thrust margin (time-varying :math:`\\rho(k)`),
        weights, horizon and ``[certificate]`` settings, on ``polytope``; for
        studies that change only the set (:func:`mpccert.study.closed_loop_tradeoff`).
        Not cached (a set is not a cache key); :meth:`certify` is.

        Parameters
        ----------
        polytope : Polytope or Ball
            The set :math:`\\mathscr U`, e.g. from
            :func:`~mpccert.ball.constraint_set_by_name`.
        rigorous : bool, optional
            As in :meth:`certify`.
        **overrides
            ``[certificate]`` settings, as in :meth:`certify`.

        Returns
        -------
        Certificate

        Examples
        --------
        >>> from mpccert.polytope import cube
        >>> paper_scenario().certify_on(cube()).polytope.name
        'cube'
        """
        settings = self._certificate_settings(overrides)
        return self._certify(self.margin(), polytope, settings, rigorous)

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
    values = validated_values(data, source, base_dir)
    scenario = Scenario(values, source)
    if prebuilt is not None:
        prebuilt(scenario)
    scenario._validate()
    return scenario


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
