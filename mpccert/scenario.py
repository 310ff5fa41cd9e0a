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
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any, Callable

from .errors import MpcCertError, ScenarioError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["Scenario", "load_scenario", "paper_scenario", "parse_scenario", "SCHEMA", "BUNDLED"]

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
        "position": _Key("strings3", _REQUIRED, "p_bar(t): three expressions in t [m], NED"),
        "yaw": _Key("string", "0", "heading psi_bar(t) [rad]"),
    },
    "outer_loop": {
        "h": _Key("number", _REQUIRED, "MPC sampling period [s]"),
        "gamma": _Key("number", _REQUIRED, "filter time constant [s]"),
        "delta": _Key("number", _REQUIRED, "lower thrust margin delta of rho(t) [m/s^2], >= 0"),
        "horizon": _Key("int", _REQUIRED, "prediction horizon N"),
        "Q": _Key("weight12", _REQUIRED, "stage state weight: 12 diagonal entries or a 12x12 matrix"),
        "Q_layout": _Key("string", _REQUIRED, "layout Q is written in: 'per-axis' or 'block'"),
        "R": _Key("weight3", _REQUIRED, "stage input weight: 3 diagonal entries or a 3x3 matrix"),
        "polytope": _Key("string", _REQUIRED, "the set U: 'dodecahedron' (C-MPC), 'cube' (D-MPC), 'octahedron', 'icosahedron', 'sphere-fibonacci-<n>', 'geodesic-<f>'"),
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


def _where(section: str, key: str) -> str:
    return f"{section}.{key}" if section else key


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _convert(where: str, kind: str, value: Any) -> Any:
    def bad(expected: str) -> ScenarioError:
        return ScenarioError(f"{where} must be {expected}; got {value!r}.")

    if kind == "number":
        if not _is_number(value):
            raise bad("a number")
        return float(value)
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad("an integer")
        return int(value)
    if kind == "string":
        if not isinstance(value, str):
            raise bad("a string")
        return value
    if kind == "numbers3":
        if not (isinstance(value, list) and len(value) == 3 and all(_is_number(v) for v in value)):
            raise bad("a list of 3 numbers")
        return tuple(float(v) for v in value)
    if kind == "strings3":
        if not (isinstance(value, list) and len(value) == 3 and all(isinstance(v, str) for v in value)):
            raise bad("a list of 3 strings (expressions in t)")
        return tuple(value)
    if kind in ("weight12", "weight3"):
        n = 12 if kind == "weight12" else 3
        if isinstance(value, list) and len(value) == n and all(_is_number(v) for v in value):
            return tuple(float(v) for v in value)
        if (
            isinstance(value, list) and len(value) == n
            and all(isinstance(r, list) and len(r) == n and all(_is_number(v) for v in r) for r in value)
        ):
            return tuple(tuple(float(v) for v in r) for r in value)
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

    def updated(self, changes: dict[str, Any], *, source: str | None = None) -> "Scenario":
        """A new, re-validated scenario with some values replaced.

        Parameters
        ----------
        changes : dict
            ``{"outer_loop.gamma": 0.5, "duration": 10.0, ...}``; each key must
            exist in :data:`SCHEMA`.
        source : str, optional
            Label of the new scenario; default ``"<source> (modified)"``.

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
        return parse_scenario(data, source=source or f"{self.source} (modified)")

    def _once(self, key: str, build: Callable[[], Any], label: str) -> Any:
        if key not in self._cache:
            try:
                self._cache[key] = build()
            except MpcCertError as exc:
                raise type(exc)(f"scenario {self.source}, {label}: {exc}") from exc
        return self._cache[key]

    def model(self) -> Any:
        """The :class:`~mpccert.model.OuterLoopModel` of ``[vehicle]`` and ``[outer_loop]``."""
        from .model import OuterLoopModel

        v, o = self.values["vehicle"], self.values["outer_loop"]
        return self._once("model", lambda: OuterLoopModel(drag=v["drag"], gamma=o["gamma"], h=o["h"]), "[outer_loop]")

    def reference(self) -> Any:
        """The :class:`~mpccert.reference.FlatReference` of ``[reference]``."""
        from .reference import FlatReference

        v, r = self.values["vehicle"], self.values["reference"]
        return self._once(
            "reference",
            lambda: FlatReference(r["position"], r["yaw"], g=v["g"], drag=v["drag"]),
            "[reference]",
        )

    def vehicle(self) -> Any:
        """The :class:`~mpccert.quadrotor.QuadrotorParameters` of ``[vehicle]``."""
        from .quadrotor import QuadrotorParameters

        v = self.values["vehicle"]
        return self._once(
            "vehicle",
            lambda: QuadrotorParameters(
                g=v["g"], J=v["J"], drag=v["drag"], tau_g=v["tau_g"], A=v["A"], C=v["C"], T_max=v["T_max"]
            ),
            "[vehicle]",
        )

    def margin(self) -> Any:
        """The :class:`~mpccert.margin.ThrustMargin` over the run plus the horizon."""
        from .margin import ThrustMargin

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

    def polytope(self) -> Any:
        """The polytope named by ``outer_loop.polytope``."""
        from .polytope import polytope_by_name

        return self._once("polytope", lambda: polytope_by_name(self.values["outer_loop"]["polytope"]), "outer_loop.polytope")

    def certify(self, *, rigorous: bool = False, **overrides: Any) -> Any:
        """:func:`~mpccert.certificate.certify` with the scenario's settings.

        Keyword arguments override ``[certificate]`` settings
        (``mc_method``, ``kappa_fraction``, ``lu_factor``, ``theta_factor``).
        ``rigorous=True`` proves every check in ball arithmetic
        (:mod:`mpccert.rigorous`).
        """
        from .certificate import certify

        unknown = set(overrides) - set(SCHEMA["certificate"])
        if unknown:
            raise ScenarioError(
                f"unknown certificate override(s) {sorted(unknown)}; allowed: {sorted(SCHEMA['certificate'])}."
            )
        settings = {**self.values["certificate"], **overrides}
        o = self.values["outer_loop"]
        model, margin, poly = self.model(), self.margin(), self.polytope()
        return self._once(
            "certificate:" + ("rigorous:" if rigorous else "") + repr(sorted(settings.items())),
            lambda: certify(
                model, margin, poly, o["Q"], o["R"], o["horizon"], Q_layout=o["Q_layout"],
                mc_method=settings["mc_method"], kappa_fraction=settings["kappa_fraction"],
                lu_factor=settings["lu_factor"], theta_factor=settings["theta_factor"],
                rigorous=rigorous,
            ),
            "certificate",
        )


def parse_scenario(data: dict[str, Any], *, source: str = "<memory>") -> Scenario:
    """Validate a scenario given as a dict (the parsed TOML) and fill in defaults.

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
            if key in given:
                out[key] = _convert(f"{source}: {_where(section, key)}", spec.kind, given[key])
            elif spec.default is _REQUIRED:
                raise ScenarioError(f"{source}: missing required key {_where(section, key)} ({spec.doc}).")
            else:
                out[key] = spec.default
        values[section] = out
    layout = values["outer_loop"]["Q_layout"]
    if layout not in ("block", "per-axis"):
        raise ScenarioError(f"{source}: outer_loop.Q_layout must be 'block' or 'per-axis'; got {layout!r}.")
    return Scenario(values, source)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file.

    Raises
    ------
    ScenarioError
        If the file cannot be read, is not valid TOML, or fails validation.
    """
    p = Path(path)
    try:
        text = p.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario file {str(p)!r}: {exc.strerror}.") from exc
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{p}: not valid TOML: {exc}.") from exc
    return parse_scenario(data, source=str(p))


def bundled_text(name: str) -> str:
    """The TOML text of a bundled scenario."""
    if name not in BUNDLED:
        raise ScenarioError(f"no bundled scenario {name!r}; available: {', '.join(sorted(BUNDLED))}.")
    return resources.files("mpccert").joinpath("data", BUNDLED[name]).read_text(encoding="utf-8")


def paper_scenario(name: str = "paper") -> Scenario:
    """The bundled scenario ``name`` (default: the paper's case study)."""
    return parse_scenario(tomllib.loads(bundled_text(name)), source=f"bundled:{name}")
