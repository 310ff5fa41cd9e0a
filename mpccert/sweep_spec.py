r"""Sweep files: axes, what to compute, points and their keys (part of :mod:`mpccert.sweeps`).

:func:`load_sweep` reads and validates a sweep TOML file, :func:`parse_sweep`
a parsed one; the result, a :class:`SweepSpec`, lists its points
(:meth:`SweepSpec.points`), each keyed by a hash of its resolved parameters.
``docs/sweep.md`` documents every form.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ._sweep_disturbance import DISTURBANCE_KEYS, PlantDisturbance
from ._sweep_pool import POOL
from .errors import MpcCertError, ScenarioError, SweepEngineError, SweepError
from .scenario import BUNDLED, SCHEMA, Scenario, load_scenario, paper_scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "Axis",
    "Compute",
    "SweepPoint",
    "SweepSpec",
    "load_sweep",
    "parse_sweep",
    "make_axis",
    "CONTROLLER_NAMES",
]

CONTROLLER_NAMES = ("c-mpc", "d-mpc", "baseline")
_TOP_KEYS = {"base", "combine", "description", "axes", "compute", "disturbance", "latin"}
_COMPUTE_KEYS = {"certificate", "closed_loop", "cascade", "backend"}


# SweepError and SweepEngineError live in mpccert.errors with every other exception.
# ---------------------------------------------------------------- axes
@dataclass(frozen=True)
class Axis:
    """One axis of a sweep: a key and its values.

    Attributes
    ----------
    key : str
        A scenario key (``"outer_loop.gamma"``, see
        :data:`~mpccert.scenario.SCHEMA`) or a disturbance key
        (``"disturbance.wind_x"``, see :data:`DISTURBANCE_KEYS`).
    values : tuple
        The values, in order.
    kind : str
        ``"grid"``, ``"random"`` or ``"latin"`` (Latin hypercube).
    """

    key: str
    values: tuple[Any, ...]
    kind: str = "grid"


def _key_kind(key: str) -> str:
    """The value kind of an axis key ("number", "int", "string", ...; "disturbance" for those)."""
    if key.startswith("label."):
        name = key[6:]
        if not name or not all(ch.isalnum() or ch in "_-" for ch in name):
            raise SweepError(
                f"axis {key!r}: a label axis needs a name of letters, digits, '_' or '-', e.g. 'label.speed'."
            )
        return "label"
    if key.startswith("disturbance."):
        name = key.split(".", 1)[1]
        if name not in DISTURBANCE_KEYS:
            raise SweepError(
                f"axis {key!r}: unknown disturbance key {name!r}; allowed: {', '.join(sorted(DISTURBANCE_KEYS))}."
            )
        return "int" if name in ("seed", "substeps") else "disturbance"
    section, _, name = key.rpartition(".")
    if section not in SCHEMA or name not in SCHEMA[section]:
        raise SweepError(
            f"axis {key!r} is not a scenario key (see mpccert.scenario.SCHEMA, e.g. 'outer_loop.gamma') "
            f"nor a disturbance key ('disturbance.<name>', <name> one of {', '.join(sorted(DISTURBANCE_KEYS))})."
        )
    return SCHEMA[section][name].kind


def _num(where: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise SweepError(f"{where} must be a finite number; got {v!r}.")
    return float(v)


def _count(where: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise SweepError(f"{where} must be an integer >= 1; got {v!r}.")
    return int(v)


def _as_kind(key: str, kind: str, values: Sequence[Any], how: str) -> tuple[Any, ...]:
    """Make generated numbers fit the key's kind (integers for 'int' keys)."""
    if kind == "int":
        out = []
        for v in values:
            r = round(float(v))
            if abs(float(v) - r) > 1e-9 * max(1.0, abs(r)):
                raise SweepError(
                    f"axis {key!r} takes integers, but {how} gives {float(v)!r}; "
                    f"use a grid of integers or bounds and a count that land on integers."
                )
            out.append(int(r))
        return tuple(out)
    if kind not in ("number", "disturbance", "label"):
        raise SweepError(f"axis {key!r} takes {kind} values, which {how} cannot generate; use grid = [...].")
    return tuple(float(v) for v in values)


def make_axis(key: str, spec: Mapping[str, Any], *, latin_unit: Sequence[float] | None = None) -> Axis:
    """Build an :class:`Axis` from its TOML table (``{grid = [...]}``, ``{linspace = [a, b, n]}``, ...).

    Parameters
    ----------
    key : str
        The axis key.
    spec : mapping
        One of ``{grid = [v, ...]}``, ``{linspace = [low, high, count]}``,
        ``{logspace = [low, high, count]}`` (geometric from ``low`` to ``high``;
        the bounds are values, not exponents), ``{random = "uniform" |
        "log-uniform", low, high, count, seed}``, ``{random = "normal", mean,
        std, count, seed}``, or ``{latin = "uniform" | "log-uniform", low,
        high}`` (one dimension of the sweep's Latin hypercube, whose count and
        seed are in the ``[latin]`` table).
    latin_unit : sequence of float, optional
        The hypercube's coordinates in (0, 1) for this axis (set by
        :func:`parse_sweep`).

    Raises
    ------
    SweepError
        Naming the key, the offending value and what is expected.
    """
    kind = _key_kind(key)
    if not isinstance(spec, Mapping):
        raise SweepError(f"axis {key!r} must be a table such as {{ grid = [...] }}; got {spec!r}.")
    forms = [f for f in ("grid", "linspace", "logspace", "random", "latin") if f in spec]
    if len(forms) != 1:
        raise SweepError(
            f"axis {key!r} must have exactly one of grid, linspace, logspace, random, latin; got {sorted(spec)}."
        )
    form = forms[0]
    allowed = {
        "grid": {"grid"}, "linspace": {"linspace"}, "logspace": {"logspace"},
        "random": {"random", "low", "high", "mean", "std", "count", "seed"},
        "latin": {"latin", "low", "high"},
    }[form]
    extra = sorted(set(spec) - allowed)
    if extra:
        raise SweepError(f"axis {key!r}: unknown field(s) {extra} for {form}; allowed: {sorted(allowed)}.")
    where = f"axis {key!r}"
    if form == "grid":
        vals = spec["grid"]
        if not isinstance(vals, list) or not vals:
            raise SweepError(f"{where}: grid must be a non-empty list of values; got {vals!r}.")
        return Axis(key, tuple(vals), "grid")
    if form in ("linspace", "logspace"):
        b = spec[form]
        if not (isinstance(b, list) and len(b) == 3):
            raise SweepError(f"{where}: {form} must be [low, high, count]; got {b!r}.")
        lo, hi, n = _num(f"{where}: {form} low", b[0]), _num(f"{where}: {form} high", b[1]), _count(f"{where}: {form} count", b[2])
        if form == "logspace":
            if lo <= 0 or hi <= 0:
                raise SweepError(f"{where}: logspace bounds must be > 0 (they are values, not exponents); got {b!r}.")
            vals = np.geomspace(lo, hi, n)
        else:
            vals = np.linspace(lo, hi, n)
        return Axis(key, _as_kind(key, kind, vals, form), "grid")
    if form == "random":
        dist = spec["random"]
        count = _count(f"{where}: count", spec.get("count"))
        seed = spec.get("seed")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise SweepError(f"{where}: random needs seed = <integer >= 0> so the sweep is reproducible; got {seed!r}.")
        rng = np.random.default_rng(seed)
        if dist in ("uniform", "log-uniform"):
            if "mean" in spec or "std" in spec:
                raise SweepError(f"{where}: random = {dist!r} takes low and high, not mean/std.")
            lo, hi = _num(f"{where}: low", spec.get("low")), _num(f"{where}: high", spec.get("high"))
            if not lo < hi:
                raise SweepError(f"{where}: low must be < high; got low = {lo}, high = {hi}.")
            if dist == "log-uniform":
                if lo <= 0:
                    raise SweepError(f"{where}: log-uniform needs low > 0; got {lo}.")
                vals = np.exp(rng.uniform(math.log(lo), math.log(hi), count))
            else:
                vals = rng.uniform(lo, hi, count)
        elif dist == "normal":
            if "low" in spec or "high" in spec:
                raise SweepError(f"{where}: random = 'normal' takes mean and std, not low/high.")
            mean, std = _num(f"{where}: mean", spec.get("mean")), _num(f"{where}: std", spec.get("std"))
            if std < 0:
                raise SweepError(f"{where}: std must be >= 0; got {std}.")
            vals = rng.normal(mean, std, count)
        else:
            raise SweepError(f"{where}: random must be 'uniform', 'log-uniform' or 'normal'; got {dist!r}.")
        if kind == "int":
            raise SweepError(f"{where}: random values for an integer key are not supported; use a grid.")
        return Axis(key, _as_kind(key, kind, vals, "random"), "random")
    # latin
    dist = spec["latin"]
    if dist not in ("uniform", "log-uniform"):
        raise SweepError(f"{where}: latin must be 'uniform' or 'log-uniform'; got {dist!r}.")
    if latin_unit is None:
        raise SweepError(f"{where}: a latin axis needs the sweep's [latin] table with count and seed.")
    lo, hi = _num(f"{where}: low", spec.get("low")), _num(f"{where}: high", spec.get("high"))
    if not lo < hi:
        raise SweepError(f"{where}: low must be < high; got low = {lo}, high = {hi}.")
    unit = np.asarray(latin_unit)
    if dist == "log-uniform":
        if lo <= 0:
            raise SweepError(f"{where}: log-uniform needs low > 0; got {lo}.")
        vals = np.exp(math.log(lo) + unit * (math.log(hi) - math.log(lo)))
    else:
        vals = lo + unit * (hi - lo)
    if kind == "int":
        raise SweepError(f"{where}: latin values for an integer key are not supported; use a grid.")
    return Axis(key, _as_kind(key, kind, vals, "latin"), "latin")


def _latin_unit(count: int, dims: int, seed: int) -> np.ndarray:
    """A Latin hypercube sample in (0, 1)^dims: one point in each of ``count`` strata per dimension."""
    rng = np.random.default_rng(seed)
    out = np.empty((count, dims))
    for d in range(dims):
        out[:, d] = (rng.permutation(count) + rng.uniform(0.0, 1.0, count)) / count
    return out


# ---------------------------------------------------------------- compute
@dataclass(frozen=True)
class Compute:
    """What each point computes.

    Attributes
    ----------
    certificate : bool
        The scenario's certificate (:meth:`Scenario.certify`).
    closed_loop : tuple of str
        Controllers (``"c-mpc"``, ``"d-mpc"``, ``"baseline"``) whose outer
        loop is simulated over the scenario's duration.
    cascade : bool
        Also simulate the full nonlinear cascade of each controller.
    backend : str
        MPC back end, ``"fast"`` or ``"cvxpy"``.
    """

    certificate: bool = True
    closed_loop: tuple[str, ...] = ()
    cascade: bool = False
    backend: str = "fast"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (part of every point's hash)."""
        return {"certificate": self.certificate, "closed_loop": list(self.closed_loop),
                "cascade": self.cascade, "backend": self.backend}


def _parse_compute(data: Any) -> Compute:
    if data is None:
        data = {}
    if isinstance(data, Compute):
        return data
    if not isinstance(data, Mapping):
        raise SweepError(f"[compute] must be a table; got {data!r}.")
    unknown = sorted(set(data) - _COMPUTE_KEYS)
    if unknown:
        raise SweepError(f"[compute]: unknown key(s) {unknown}; allowed: {sorted(_COMPUTE_KEYS)}.")
    cert = data.get("certificate", True)
    if not isinstance(cert, bool):
        raise SweepError(f"compute.certificate must be true or false; got {cert!r}.")
    cl = data.get("closed_loop", [])
    if isinstance(cl, str):
        cl = [cl]
    if not isinstance(cl, (list, tuple)) or not all(isinstance(c, str) for c in cl):
        raise SweepError(f"compute.closed_loop must be a list of controller names; got {cl!r}.")
    bad = [c for c in cl if c not in CONTROLLER_NAMES]
    if bad:
        raise SweepError(f"compute.closed_loop: unknown controller(s) {bad}; allowed: {list(CONTROLLER_NAMES)}.")
    if len(set(cl)) != len(cl):
        raise SweepError(f"compute.closed_loop lists a controller twice: {list(cl)}.")
    cascade = data.get("cascade", False)
    if not isinstance(cascade, bool):
        raise SweepError(f"compute.cascade must be true or false; got {cascade!r}.")
    if cascade and not cl:
        raise SweepError("compute.cascade = true needs compute.closed_loop (the controllers to fly).")
    backend = data.get("backend", "fast")
    if backend not in ("fast", "cvxpy"):
        raise SweepError(f"compute.backend must be 'fast' or 'cvxpy'; got {backend!r}.")
    if not cert and not cl:
        raise SweepError("[compute] computes nothing: set certificate = true or give closed_loop.")
    return Compute(cert, tuple(cl), cascade, backend)


def _disturbance_kwargs(table: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Validate disturbance values (the merged [disturbance] table and axis values) into PlantDisturbance kwargs."""
    out: dict[str, Any] = {}
    wind = list(table.get("wind", (0.0, 0.0, 0.0)))
    if "wind" in table:
        w = table["wind"]
        if not (isinstance(w, (list, tuple)) and len(w) == 3):
            raise SweepError(f"{where}disturbance.wind must be 3 numbers [m/s^2]; got {w!r}.")
    for i, ax in enumerate("xyz"):
        if f"wind_{ax}" in table:
            wind[i] = table[f"wind_{ax}"]
    if any(f"wind{s}" in table for s in ("", "_x", "_y", "_z")):
        out["wind"] = [_num(f"{where}disturbance.wind", v) for v in wind]
    for k in ("gust_std", "gust_tau", "drag_factor", "thrust_gain", "position_noise", "velocity_noise", "substeps", "seed",
              "inner_delay"):
        if k in table:
            out[k] = table[k]
    try:
        PlantDisturbance(**out)
    except MpcCertError as exc:
        raise SweepError(f"{where}{exc}") from None
    except (TypeError, ValueError) as exc:
        raise SweepError(f"{where}invalid disturbance value: {exc}.") from None
    return out


# ---------------------------------------------------------------- points and spec
@dataclass(frozen=True)
class SweepPoint:
    """One point: its index, the axis values and the hash of its resolved parameters."""

    index: int
    params: dict[str, Any]
    point_id: str
    changes: dict[str, Any] = field(repr=False, default_factory=dict)
    disturbance: dict[str, Any] | None = field(repr=False, default=None)


def _wrong_type(base: Scenario, key: str, value: Any) -> bool:
    """Whether ``value`` has another kind than the base scenario's value at ``key`` (number, string, list)."""
    try:
        old = base[key]
    except (KeyError, ScenarioError):
        return False

    def kind(v: Any) -> str:
        if isinstance(v, bool):
            return "bool"
        if isinstance(v, (int, float, np.integer, np.floating)):
            return "number"
        if isinstance(v, (list, tuple, np.ndarray)):
            return "list"
        return type(v).__name__

    return old is not None and kind(old) != kind(value)


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=float)


@dataclass(frozen=True, eq=False)
class SweepSpec:
    """A validated sweep: what :func:`load_sweep` and :func:`parse_sweep` return.

    Attributes
    ----------
    base : Scenario
    axes : tuple of Axis
    combine : str
        ``"product"`` (every combination) or ``"zip"`` (the i-th value of
        every axis; all axes of the same length).
    compute : Compute
    disturbance : dict
        The fixed ``[disturbance]`` values (axes override them); empty for no
        disturbance.
    source : str
    """

    base: Scenario
    axes: tuple[Axis, ...]
    combine: str
    compute: Compute
    disturbance: dict[str, Any]
    source: str = "<memory>"

    @property
    def keys(self) -> tuple[str, ...]:
        """The axis keys, in order."""
        return tuple(a.key for a in self.axes)

    @property
    def disturbed(self) -> bool:
        """Whether the points' plants are disturbed (a [disturbance] table or a disturbance axis)."""
        return bool(self.disturbance) or any(k.startswith("disturbance.") for k in self.keys)

    def __len__(self) -> int:
        if not self.axes:
            return 1
        if self.combine == "zip":
            return len(self.axes[0].values)
        return int(np.prod([len(a.values) for a in self.axes]))

    def _combinations(self) -> Iterable[tuple[Any, ...]]:
        if not self.axes:
            yield ()
            return
        if self.combine == "zip":
            yield from zip(*(a.values for a in self.axes))
            return
        import itertools

        yield from itertools.product(*(a.values for a in self.axes))

    def points(self) -> list[SweepPoint]:
        """Every point with its key; a point whose values the scenario rejects is kept (its row records the error)."""
        base_dict = self.base.to_dict()
        compute = self.compute.to_dict()
        out = []
        for i, combo in enumerate(self._combinations()):
            params = dict(zip(self.keys, combo))
            changes = {k: v for k, v in params.items() if not k.startswith(("disturbance.", "label."))}
            dist_table = {**self.disturbance, **{k.split(".", 1)[1]: v for k, v in params.items() if k.startswith("disturbance.")}}
            try:
                resolved = POOL.updated(self.base, changes).to_dict() if changes else base_dict
            except ScenarioError as exc:
                # A value of the wrong type is a bad sweep file; a value of the right type that the
                # scenario rejects (out of range, an h that does not divide the duration, ...) is a
                # point that raises: evaluate_point records the error and the sweep goes on.  Its key
                # is the base plus the requested changes.
                if any(_wrong_type(self.base, k, v) for k, v in changes.items()):
                    raise SweepError(f"{self.source}: point {i} ({_canonical(params)}): {exc}") from None
                resolved = {"base": base_dict, "invalid_changes": changes}
            dist = _disturbance_kwargs(dist_table, f"{self.source}: point {i}: ") if self.disturbed else None
            labels = {k: v for k, v in params.items() if k.startswith("label.")}
            pid = hashlib.sha256(
                _canonical({"scenario": resolved, "disturbance": dist, "compute": compute, **(
                    {"labels": labels} if labels else {})}).encode()
            ).hexdigest()[:16]
            if dist is not None and "seed" not in dist:
                dist["seed"] = int(pid[:8], 16)
            out.append(SweepPoint(i, params, pid, changes, dist))
        ids = [p.point_id for p in out]
        if len(set(ids)) != len(ids):
            dup = len(ids) - len(set(ids))
            raise SweepError(
                f"{self.source}: {dup} point(s) repeat another point's parameters (e.g. a grid value given twice, "
                f"or a random axis whose values collide); every point must be distinct."
            )
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (stored in the results database)."""
        return {
            "source": self.source, "base": self.base.source, "combine": self.combine,
            "axes": [{"key": a.key, "kind": a.kind, "values": list(a.values)} for a in self.axes],
            "compute": self.compute.to_dict(), "disturbance": self.disturbance, "disturbed": self.disturbed,
            "points": len(self), "T_max": self.base["vehicle.T_max"], "delta": self.base["outer_loop.delta"],
        }


def _resolve_base(base: Any, base_dir: Path | None, where: str) -> Scenario:
    if isinstance(base, Scenario):
        return base
    if not isinstance(base, (str, os.PathLike)):
        raise SweepError(f"{where}base must be a bundled scenario name ({', '.join(sorted(BUNDLED))}) or a scenario file; got {base!r}.")
    text = str(base)
    if text in BUNDLED:
        return paper_scenario(text)
    p = Path(text)
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    if not p.exists():
        raise SweepError(
            f"{where}base = {text!r} is neither a bundled scenario ({', '.join(sorted(BUNDLED))}) nor an existing file "
            f"(looked for {str(p)!r}; a relative path is relative to the sweep file)."
        )
    return load_scenario(p)


def parse_sweep(data: Mapping[str, Any], *, base_dir: str | Path | None = None, source: str = "<memory>",
                base: Any = None) -> SweepSpec:
    """Validate a sweep given as a dict (the parsed TOML).

    Parameters
    ----------
    data : mapping
        Top-level keys ``base``, ``combine``, ``description``, tables
        ``[axes]``, ``[compute]``, ``[disturbance]``, ``[latin]``.
    base_dir : path, optional
        Directory a relative ``base`` file is resolved against.
    source : str, optional
        Label used in messages.
    base : Scenario or str, optional
        Overrides ``data["base"]``.

    Raises
    ------
    SweepError
        For anything invalid; the message names the key.
    """
    where = f"{source}: "
    if not isinstance(data, Mapping):
        raise SweepError(f"{where}a sweep must be a table; got {type(data).__name__}.")
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise SweepError(f"{where}unknown key(s) {unknown}; allowed: {sorted(_TOP_KEYS)}.")
    base_value = base if base is not None else data.get("base")
    if base_value is None:
        raise SweepError(f"{where}missing base = \"paper\" (a bundled scenario) or base = \"my_design.toml\".")
    try:
        scenario = _resolve_base(base_value, Path(base_dir) if base_dir is not None else None, where)
    except SweepError:
        raise
    except ScenarioError as exc:
        raise SweepError(f"{where}base: {exc}") from None
    combine = data.get("combine", "product")
    if combine not in ("product", "zip"):
        raise SweepError(f"{where}combine must be 'product' or 'zip'; got {combine!r}.")
    axes_data = data.get("axes", {})
    if not isinstance(axes_data, Mapping):
        raise SweepError(f"{where}[axes] must be a table of key = {{ grid = [...] }}; got {axes_data!r}.")
    latin_keys = [k for k, v in axes_data.items() if isinstance(v, Mapping) and "latin" in v]
    unit = None
    if latin_keys:
        lt = data.get("latin")
        if not isinstance(lt, Mapping) or set(lt) - {"count", "seed"}:
            raise SweepError(f"{where}latin axes {latin_keys} need a [latin] table with count and seed (and nothing else).")
        lc = _count(f"{where}latin.count", lt.get("count"))
        ls = lt.get("seed")
        if isinstance(ls, bool) or not isinstance(ls, int) or ls < 0:
            raise SweepError(f"{where}latin.seed must be an integer >= 0; got {ls!r}.")
        unit = _latin_unit(lc, len(latin_keys), ls)
    elif "latin" in data:
        raise SweepError(f"{where}[latin] is given but no axis uses latin = \"uniform\"/\"log-uniform\".")
    axes = []
    for key, spec in axes_data.items():
        lu = unit[:, latin_keys.index(key)] if key in latin_keys and unit is not None else None
        try:
            axes.append(make_axis(key, spec, latin_unit=lu))
        except SweepError as exc:
            raise SweepError(f"{where}{exc}") from None
    if combine == "zip" and axes:
        lengths = {a.key: len(a.values) for a in axes}
        if len(set(lengths.values())) != 1:
            raise SweepError(f"{where}combine = 'zip' needs axes of one length; got {lengths}.")
    elif combine == "product" and len(latin_keys) > 1:
        # the hypercube's dimensions belong together: zip them, then take the product with the rest
        first = latin_keys[0]
        merged = [a for a in axes if a.key not in latin_keys]
        lat = [a for a in axes if a.key in latin_keys]
        axes = merged + [Axis("\x00latin", tuple(zip(*(a.values for a in lat))), "latin")]
        return _with_latin_group(scenario, axes, lat, data, where, source, first)
    try:
        compute = _parse_compute(data.get("compute"))
    except SweepError as exc:
        raise SweepError(f"{where}{exc}") from None
    dist = data.get("disturbance", {})
    if not isinstance(dist, Mapping):
        raise SweepError(f"{where}[disturbance] must be a table; got {dist!r}.")
    bad = sorted(set(dist) - set(DISTURBANCE_KEYS))
    if bad:
        raise SweepError(f"{where}[disturbance]: unknown key(s) {bad}; allowed: {sorted(DISTURBANCE_KEYS)}.")
    _disturbance_kwargs(dist, where)
    spec = SweepSpec(scenario, tuple(axes), combine, compute, dict(dist), source)
    if spec.disturbed and not compute.closed_loop:
        raise SweepError(f"{where}a disturbance acts on closed loops: give compute.closed_loop (e.g. [\"c-mpc\"]).")
    delayed = "inner_delay" in dist or "disturbance.inner_delay" in spec.keys
    if delayed and not compute.cascade:
        raise SweepError(
            f"{where}disturbance.inner_delay delays the attitude loop, which only the cascade has: "
            f"set compute.cascade = true (or drop inner_delay)."
        )
    return spec


def _with_latin_group(scenario: Scenario, axes: list[Axis], lat: list[Axis], data: Mapping[str, Any],
                      where: str, source: str, first: str) -> SweepSpec:
    """A product sweep with a Latin-hypercube group: expand to zipped axes over the full product."""
    import itertools

    others = [a for a in axes if a.key != "\x00latin"]
    group = next(a for a in axes if a.key == "\x00latin")
    rows = list(itertools.product(*(a.values for a in others), group.values)) if others else [(g,) for g in group.values]
    flat_axes = []
    for j, a in enumerate(others):
        flat_axes.append(Axis(a.key, tuple(r[j] for r in rows), a.kind))
    for j, a in enumerate(lat):
        flat_axes.append(Axis(a.key, tuple(r[-1][j] for r in rows), "latin"))
    sub = dict(data)
    sub.pop("axes", None)
    sub.pop("latin", None)
    sub["combine"] = "zip"
    spec = parse_sweep(sub, source=source, base=scenario)
    return SweepSpec(scenario, tuple(flat_axes), "zip", spec.compute, spec.disturbance, source)


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and validate a sweep TOML file (a relative ``base`` file is relative to it).

    Raises
    ------
    SweepError
        If the file cannot be read, is not TOML, or fails validation.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise SweepError(f"cannot read sweep file {str(p)!r}: {exc.strerror}.") from None
    except UnicodeDecodeError as exc:
        raise SweepError(f"{p}: not UTF-8 text: {exc}.") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{p}: not valid TOML: {exc}.") from None
    return parse_sweep(data, base_dir=p.parent, source=str(p))
