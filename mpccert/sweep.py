r"""Design-space and robustness sweeps on Dask, resumable: ``mpccert sweep``.

A sweep is a base scenario, axes over scenario keys (and over the keys of a
plant disturbance), and what to compute per point: the certificate, and
optionally closed loops under the paper's controllers.  Points run on a
``dask.distributed`` cluster (by default a :class:`~distributed.LocalCluster`
started for the sweep) in batches; every result is written, as it arrives,
to an SQLite database (table ``points``, one row per point keyed by a hash of
its resolved parameters), so an interrupted sweep resumes where it stopped.

The sweep file (TOML)::

    base = "paper"                       # a bundled name, or a scenario file relative to this one
    combine = "product"                  # or "zip"
    [axes]
    "outer_loop.gamma" = { grid = [0.15, 0.18, 0.19, 0.25] }
    "outer_loop.h" = { linspace = [0.02, 0.1, 9] }
    "vehicle.T_max" = { random = "uniform", low = 40.0, high = 50.0, count = 100, seed = 1 }
    [compute]
    certificate = true
    closed_loop = ["c-mpc", "d-mpc"]     # optional; cascade = true for the full cascade

``docs/sweep.md`` documents every form; :func:`load_sweep` validates a file,
:func:`run_sweep` runs it, :func:`sweep` is the Python entry point.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import socket
import sqlite3
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from ._sweep_disturbance import DISTURBANCE_KEYS, PlantDisturbance
from ._sweep_plot import write_sweep_plots
from .errors import MpcCertError, ScenarioError, SweepEngineError, SweepError
from .scenario import BUNDLED, SCHEMA, Scenario, bundled_text, load_scenario, paper_scenario, parse_scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "Axis",
    "Compute",
    "SweepSpec",
    "SweepPoint",
    "SweepResult",
    "ResultStore",
    "PlantDisturbance",
    "load_sweep",
    "parse_sweep",
    "make_axis",
    "evaluate_point",
    "run_sweep",
    "sweep",
    "DISTURBANCE_KEYS",
    "write_sweep_plots",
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
    for k in ("gust_std", "gust_tau", "drag_factor", "thrust_gain", "position_noise", "velocity_noise", "substeps", "seed"):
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
                resolved = self.base.updated(changes).to_dict() if changes else base_dict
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
    if spec.disturbed and compute.cascade:
        raise SweepError(
            f"{where}disturbances are applied to the outer-loop simulation only; set compute.cascade = false."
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


# ---------------------------------------------------------------- evaluation (runs on the workers)
_CACHE: dict[str, Any] = {}
_CACHE_LIMIT = 64

# which scenario values each built object depends on (see Scenario.model/reference/margin/polytope)
_DEPENDS = {
    "reference": (("reference", None), ("vehicle", "g"), ("vehicle", "drag")),
    "model": (("vehicle", "drag"), ("outer_loop", "gamma"), ("outer_loop", "h")),
    "polytope": (("outer_loop", "polytope"),),
    "margin": (("reference", None), ("vehicle", "g"), ("vehicle", "drag"), ("vehicle", "T_max"),
               ("outer_loop", "delta"), ("outer_loop", "h"), ("", "duration"), ("outer_loop", "horizon")),
}


def _dep_key(scenario: Scenario, what: str) -> str:
    vals = []
    for section, key in _DEPENDS[what]:
        vals.append(scenario.values[section] if key is None else scenario.values[section][key])
    return what + ":" + _canonical(vals)


def _prime(scenario: Scenario) -> None:
    """Reuse this worker's reference, model, margin and polytope when the point leaves their inputs unchanged.

    The objects are those :class:`Scenario` would build (same constructors,
    same inputs), so a point's numbers do not depend on the cache; the
    reference's lambdified functions and the thrust margin are the costly
    part of a point, and most sweeps change neither.
    """
    for what in ("reference", "model", "polytope", "margin"):
        k = _dep_key(scenario, what)
        if k in _CACHE:
            scenario._cache[what] = _CACHE[k]
            continue
        obj = getattr(scenario, what)()
        if len(_CACHE) >= _CACHE_LIMIT:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[k] = obj


def _slug(text: str) -> str:
    out = []
    for ch in text.lower():
        out.append(ch if ch.isalnum() else "_")
    s = "_".join(filter(None, "".join(out).split("_")))
    return s[:48]


def _err(exc: BaseException) -> str:
    msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}: {msg}"[:500]


def _finite(v: Any) -> Any:
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def _certificate_metrics(cert: Any, prefix: str = "") -> dict[str, Any]:
    hg = cert.hgamma
    rec: dict[str, Any] = {
        f"{prefix}holds": bool(cert.holds),
        f"{prefix}rho_star": cert.rho_star,
        f"{prefix}kappa": cert.kappa,
        f"{prefix}lambda": cert.lam,
        f"{prefix}theta": cert.theta,
        f"{prefix}u_max": cert.u_max,
    }
    if not prefix:
        rec.update({
            "hgamma_holds": bool(hg.holds), "hgamma_margin": hg.margin, "hgamma_worst_k": int(hg.worst_k),
            "hgamma_min_ratio": hg.min_ratio, "hgamma_bound": hg.bound,
            "n_failed": len(cert.failed),
            "failed_checks": "; ".join(c.name for c in cert.failed),
        })
        for c in cert.checks:
            key = getattr(c, "key", None) or _slug(c.name)
            rec[f"check.{key}"] = c.value
            rec[f"check.{key}.holds"] = bool(c.holds)
            status = getattr(c, "status", None)
            if status is not None:
                rec[f"check.{key}.status"] = str(status)
    return {k: _finite(v) for k, v in rec.items()}


CONSTRAINT_TOL = 1e-6
"""Slack [m/s^2] on the constraints of ``constraints_kept`` (as :meth:`SimulationResult.checks`)."""


def _closed_loop_metrics(result: Any, prefix: str, T_max: float, delta: float) -> dict[str, Any]:
    r"""Figures of an outer-loop or cascade run.

    ``constraints_kept``: the physical constraints, the thrust band
    :math:`\delta \le T(t) \le T_{\max}` (eq. constraint) and the ball
    :math:`\|a_d(t)\| \le \rho(t)` (eq. TV cons coupled), inter-sample, with
    :data:`CONSTRAINT_TOL` slack; ``polytope_kept``: Lemma 1's
    :math:`a_d(t) \in \rho_{0|k}\mathcal P`, reported apart because the QP
    solver meets it only to a few 1e-6 m/s^2 (docs/paper-notes.md, note 42).
    """
    tol = CONSTRAINT_TOL
    kept = (result.min_thrust >= delta - tol and result.max_thrust <= T_max + tol
            and result.min_ball_margin >= -tol)
    rec = {
        f"{prefix}rmse_x": float(result.rmse[0]), f"{prefix}rmse_y": float(result.rmse[1]),
        f"{prefix}rmse_z": float(result.rmse[2]), f"{prefix}rmse_combined": result.rmse_combined,
        f"{prefix}min_ball_margin": result.min_ball_margin, f"{prefix}min_polytope_margin": result.min_polytope_margin,
        f"{prefix}min_thrust": result.min_thrust, f"{prefix}max_thrust": result.max_thrust,
        f"{prefix}fallbacks": int(result.fallbacks), f"{prefix}inaccurate": int(result.inaccurate),
        f"{prefix}constraints_kept": bool(kept), f"{prefix}polytope_kept": bool(result.min_polytope_margin >= -tol),
        f"{prefix}checks_hold": bool(all(c.holds for c in result.checks())),
        f"{prefix}wall_s": float(result.wall_s),
    }
    return {k: _finite(v) for k, v in rec.items()}


def evaluate_point(base: Scenario, point: SweepPoint, compute: Compute) -> dict[str, Any]:
    """Compute one point's record (never raises for the point's own failures).

    Parameters
    ----------
    base : Scenario
    point : SweepPoint
    compute : Compute

    Returns
    -------
    dict
        The axis values, ``point_id``, ``index``, the metrics (see
        ``docs/sweep.md``), ``error`` (``None``, or ``"<stage>: <class>:
        <message>"`` of the first failure), ``error_class`` and ``wall_s``.
    """
    t0 = time.perf_counter()
    rec: dict[str, Any] = {"point_id": point.point_id, "index": point.index}
    for k, v in point.params.items():
        rec[k] = json.dumps(v) if isinstance(v, (list, tuple, dict)) else v
    errors: list[tuple[str, BaseException]] = []
    scenario = None
    try:
        scenario = base.updated(point.changes, source=f"{base.source} point {point.index}") if point.changes else \
            parse_scenario(base.to_dict(), source=base.source)
        _prime(scenario)
    except Exception as exc:  # the point's failure is data, not a crash
        errors.append(("building the scenario", exc))
    if scenario is not None and compute.certificate:
        try:
            rec.update(_certificate_metrics(scenario.certify()))
        except Exception as exc:
            errors.append(("certificate", exc))
    if scenario is not None and compute.closed_loop:
        dist = PlantDisturbance(**point.disturbance) if point.disturbance is not None else None
        for name in compute.closed_loop:
            pre = f"{name}."
            try:
                ccert = scenario.controller_certificate(name)
                rec[f"{pre}certified"] = bool(ccert.holds)
                rec[f"{pre}rho_star"] = _finite(ccert.rho_star)
                # from [simulation]'s initial condition (docs/paper-notes.md, note 55)
                res = scenario.simulate(name, backend=compute.backend, disturbance=dist)
                T_max, delta = scenario["vehicle.T_max"], scenario["outer_loop.delta"]
                rec.update(_closed_loop_metrics(res, pre, T_max, delta))
                rec[f"{pre}violated_certified"] = bool(ccert.holds and not rec[f"{pre}constraints_kept"])
            except Exception as exc:
                rec[f"{pre}error"] = _err(exc)
                errors.append((f"{name} closed loop", exc))
                continue
            if compute.cascade:
                try:
                    cres = scenario.cascade(name, backend=compute.backend)
                    rec.update(_closed_loop_metrics(cres, f"{pre}cascade.", T_max, delta))
                except Exception as exc:
                    rec[f"{pre}cascade.error"] = _err(exc)
                    errors.append((f"{name} cascade", exc))
    if errors:
        stage, exc = errors[0]
        rec["error"] = f"{stage}: {_err(exc)}"
        rec["error_class"] = type(exc).__name__
    else:
        rec["error"] = None
        rec["error_class"] = None
    rec["wall_s"] = time.perf_counter() - t0
    rec["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return rec


def _base_from_dict(base_dict: dict[str, Any], source: str) -> Scenario:
    """This worker's copy of the base scenario, parsed once per distinct base."""
    key = "base:" + hashlib.sha256(_canonical(base_dict).encode()).hexdigest()
    if key not in _CACHE:
        _CACHE[key] = parse_scenario(base_dict, source=source)
    return _CACHE[key]


def _run_batch(base_dict: dict[str, Any], source: str, compute: dict[str, Any],
               points: list[tuple[int, dict[str, Any], str, dict[str, Any], Any]]) -> list[dict[str, Any]]:
    """A task: evaluate a batch of points on one worker (the base is parsed and primed once per worker)."""
    import warnings

    base = _base_from_dict(base_dict, source)
    comp = _parse_compute(compute)
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for index, params, pid, changes, dist in points:
            out.append(evaluate_point(base, SweepPoint(index, params, pid, changes, dist), comp))
    return out


# ---------------------------------------------------------------- storage
class ResultStore:
    """The results database: SQLite (WAL) with a table ``points``, one row per point.

    Columns: ``point_id`` (primary key), ``run_id`` (the sweep invocation
    that computed the row), ``finished_at`` (Unix time), ``record`` (the
    whole record as JSON), and one column per record key, added as keys
    appear.  Rows are inserted with ``INSERT OR IGNORE``, so a point is never
    stored twice.

    Parameters
    ----------
    path : path
        The database file (created with its directory).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(str(self.path), timeout=30.0)
        except (OSError, sqlite3.Error) as exc:
            raise SweepError(f"cannot open the results database {str(self.path)!r}: {exc}.") from None
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")
        self._db.execute(
            "CREATE TABLE IF NOT EXISTS points (point_id TEXT PRIMARY KEY, run_id TEXT, finished_at REAL, record TEXT)"
        )
        self._db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
        self._db.commit()
        self._columns = {r[1] for r in self._db.execute("PRAGMA table_info(points)")}

    def close(self) -> None:
        """Close the connection."""
        self._db.close()

    def __enter__(self) -> "ResultStore":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def set_meta(self, key: str, value: Any) -> None:
        """Store a JSON value in table ``meta``."""
        self._db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, json.dumps(value, default=str)))
        self._db.commit()

    def meta(self, key: str) -> Any:
        """A value of table ``meta`` (None if absent)."""
        row = self._db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else json.loads(row[0])

    def done(self) -> set[str]:
        """The point ids already stored."""
        return {r[0] for r in self._db.execute("SELECT point_id FROM points")}

    def write(self, records: Sequence[Mapping[str, Any]], run_id: str) -> int:
        """Insert records (skipping ids already stored); returns how many rows were added."""
        added = 0
        now = time.time()
        with self._db:
            for rec in records:
                for k in rec:
                    if k not in self._columns and k not in ("point_id",):
                        self._db.execute(f'ALTER TABLE points ADD COLUMN "{k.replace(chr(34), "")}"')
                        self._columns.add(k)
                keys = [k for k in rec if k != "point_id"]
                cols = ", ".join(f'"{k}"' for k in keys)
                vals = [_sql_value(rec[k]) for k in keys]
                cur = self._db.execute(
                    f"INSERT OR IGNORE INTO points (point_id, run_id, finished_at, record{', ' + cols if cols else ''}) "
                    f"VALUES (?, ?, ?, ?{', ?' * len(keys)})",
                    [rec["point_id"], run_id, now, json.dumps(rec, default=_json_default), *vals],
                )
                added += cur.rowcount
        return added

    def records(self, ids: Sequence[str] | None = None) -> list[dict[str, Any]]:
        """Stored records (with ``run_id``), all or those of ``ids`` in that order."""
        rows = {r[0]: (r[1], r[2]) for r in self._db.execute("SELECT point_id, run_id, record FROM points")}
        order = list(rows) if ids is None else [i for i in ids if i in rows]
        out = []
        for pid in order:
            run_id, text = rows[pid]
            rec = json.loads(text)
            rec["run_id"] = run_id
            out.append(rec)
        return out

    def count(self) -> int:
        """Number of stored rows."""
        return int(self._db.execute("SELECT COUNT(*) FROM points").fetchone()[0])


def _json_default(v: Any) -> Any:
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return str(v)


def _sql_value(v: Any) -> Any:
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v, default=_json_default)
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    return v


def write_csv(records: Sequence[Mapping[str, Any]], path: str | Path, first: Sequence[str] = ()) -> Path:
    """Write records as CSV; the columns ``first`` lead, then the others in order of appearance."""
    cols: list[str] = list(first)
    for rec in records:
        for k in rec:
            if k not in cols:
                cols.append(k)
    p = Path(path)
    with p.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for rec in records:
            w.writerow(["" if rec.get(c) is None else _sql_value(rec.get(c)) for c in cols])
    return p


# ---------------------------------------------------------------- engine
@dataclass
class SweepResult:
    """The table of a sweep.

    Attributes
    ----------
    records : list of dict
        One record per point, in sweep order (see ``docs/sweep.md`` for the
        columns).
    spec : SweepSpec
    out : Path or None
        The output directory (``results.sqlite``, ``results.csv``), if any.
    computed : int
        Points computed by this call.
    skipped : int
        Points found already finished in the database and not recomputed.
    wall_s : float
        Wall time of the call [s].
    workers : int
        Dask workers used (0 for the serial engine).
    """

    records: list[dict[str, Any]]
    spec: SweepSpec
    out: Path | None = None
    computed: int = 0
    skipped: int = 0
    wall_s: float = 0.0
    workers: int = 0

    def __len__(self) -> int:
        return len(self.records)

    def __iter__(self) -> Any:
        return iter(self.records)

    def __getitem__(self, i: int) -> dict[str, Any]:
        return self.records[i]

    @property
    def errors(self) -> list[dict[str, Any]]:
        """The records of points that raised."""
        return [r for r in self.records if r.get("error")]

    def column(self, key: str) -> list[Any]:
        """One column, in sweep order (None where a record lacks it)."""
        return [r.get(key) for r in self.records]

    def dataframe(self) -> Any:
        """The records as a :class:`pandas.DataFrame` (needs pandas)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("SweepResult.dataframe() needs pandas: python -m pip install pandas") from None
        return pd.DataFrame.from_records(self.records)


def _batches(items: list[Any], size: int) -> list[list[Any]]:
    return [items[i:i + size] for i in range(0, len(items), size)]


def _default_batch_size(n: int, workers: int, heavy: bool = False) -> int:
    # about four tasks per worker for load balance; at most 8 certificate points (tens of ms each) or
    # 2 closed-loop points (seconds each) per task, so little is redone after a crash and progress is fine-grained
    return max(1, min(2 if heavy else 8, math.ceil(n / max(1, 4 * workers))))


def run_sweep(
    spec: SweepSpec,
    out: str | Path | None = None,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    engine: str = "dask",
    batch_size: int | None = None,
    resume: bool = True,
    progress: Callable[[int, int, float], None] | None = None,
) -> SweepResult:
    """Run a sweep; results go to ``out/results.sqlite`` and ``out/results.csv`` as they arrive.

    Parameters
    ----------
    spec : SweepSpec
    out : path, optional
        Output directory; without it results are kept in memory only.
    workers : int, optional
        Workers of the LocalCluster started for the sweep; default the number
        of cores.  Not allowed with ``scheduler`` or ``client``.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://HOST:PORT``).
    client : distributed.Client, optional
        An existing client (its cluster is used and left running).
    engine : {"dask", "serial"}, optional
        ``"serial"`` evaluates in this process (no Dask), same records.
    batch_size : int, optional
        Points per task; default about four tasks per worker, at most 8
        (certificate-only) or 2 (with closed loops).
    resume : bool, optional
        Skip points already in the database (default).  ``False`` refuses to
        reuse a directory that already has results.
    progress : callable, optional
        ``progress(done, total, elapsed_s)`` after every finished task.

    Returns
    -------
    SweepResult
    """
    t0 = time.perf_counter()
    if engine not in ("dask", "serial"):
        raise SweepError(f"engine must be 'dask' or 'serial'; got {engine!r}.")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise SweepError(f"workers must be an integer >= 1; got {workers!r}.")
    if workers is not None and (scheduler or client is not None):
        raise SweepError("workers applies to the LocalCluster the sweep starts; not with scheduler or client.")
    if scheduler is not None and client is not None:
        raise SweepError("give scheduler or client, not both.")
    if batch_size is not None and (isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1):
        raise SweepError(f"batch_size must be an integer >= 1; got {batch_size!r}.")
    points = spec.points()
    store = None
    if out is not None:
        out = Path(out)
        store = ResultStore(out / "results.sqlite")
        if not resume and store.count():
            n = store.count()
            store.close()
            raise SweepError(
                f"{out} already holds {n} results; resume (the default) or choose a new output directory."
            )
        store.set_meta("spec", spec.to_dict())
    done = store.done() if store is not None else set()
    todo = [p for p in points if p.point_id not in done]
    run_id = uuid.uuid4().hex[:12]
    mem: dict[str, dict[str, Any]] = {}
    total = len(todo)
    finished = 0
    n_workers = 0
    base_dict = spec.base.to_dict()
    compute = spec.compute.to_dict()

    def arrived(records: list[dict[str, Any]]) -> None:
        nonlocal finished
        if store is not None:
            store.write(records, run_id)
        for r in records:
            mem[r["point_id"]] = {**r, "run_id": run_id}
        finished += len(records)
        if progress is not None:
            progress(finished, total, time.perf_counter() - t0)

    payload = [(p.index, p.params, p.point_id, p.changes, p.disturbance) for p in todo]
    try:
        if todo and engine == "serial":
            size = batch_size or _default_batch_size(len(todo), 1, bool(spec.compute.closed_loop))
            for chunk in _batches(payload, size):
                arrived(_run_batch(base_dict, spec.base.source, compute, chunk))
        elif todo:
            n_workers = _run_dask(payload, base_dict, spec.base.source, compute, arrived,
                                  workers=workers, scheduler=scheduler, client=client, batch_size=batch_size)
    finally:
        if store is not None:
            recs = store.records([p.point_id for p in points])
            first = ["point_id", *spec.keys, "holds", "rho_star", "hgamma_holds", "hgamma_margin", "hgamma_worst_k",
                     "error", "wall_s"]
            try:
                write_csv(recs, out / "results.csv", first=first)  # type: ignore[operator]
            finally:
                store.close()
    if store is not None:
        with ResultStore(out / "results.sqlite") as st:  # type: ignore[operator]
            records = st.records([p.point_id for p in points])
    else:
        records = [mem[p.point_id] for p in points if p.point_id in mem]
    return SweepResult(records, spec, Path(out) if out is not None else None, finished, len(points) - total,
                       time.perf_counter() - t0, n_workers)


def _run_dask(payload: list[Any], base_dict: dict[str, Any], source: str, compute: dict[str, Any],
              arrived: Callable[[list[dict[str, Any]]], None], *, workers: int | None, scheduler: str | None,
              client: Any, batch_size: int | None) -> int:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise SweepError(
            "the sweep engine needs dask.distributed: python -m pip install \"mpccert[sweep]\" "
            "(or use engine='serial')."
        ) from None
    own_cluster = None
    own_client = None
    try:
        if client is None:
            if scheduler is not None:
                if not isinstance(scheduler, str) or "://" not in scheduler:
                    raise SweepError(f"scheduler must be an address such as tcp://127.0.0.1:8786; got {scheduler!r}.")
                try:
                    own_client = client = Client(scheduler, timeout="20s")
                except (OSError, TimeoutError) as exc:
                    raise SweepError(f"cannot connect to the Dask scheduler {scheduler!r}: {exc}.") from None
            else:
                import warnings

                n = workers or (os.cpu_count() or 1)
                with warnings.catch_warnings():
                    # no dashboard; the scheduler's HTTP endpoint binds to the loopback address of the
                    # scheduler, on 8787 or, when that is taken, any free port (the warning says so)
                    warnings.filterwarnings("ignore", message="Port .* is already in use")
                    own_cluster = LocalCluster(
                        n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                        dashboard_address=None, silence_logs=50, worker_dashboard_address=None,
                    )
                own_client = client = Client(own_cluster)
        n_workers = max(1, len(client.scheduler_info().get("workers", {})) or (workers or 1))
        size = batch_size or _default_batch_size(len(payload), n_workers, bool(compute.get("closed_loop")))
        # the base travels as its (small) TOML data; each worker parses and primes it once (_CACHE)
        futures = [
            client.submit(_run_batch, base_dict, source, compute, chunk, pure=False, retries=2)
            for chunk in _batches(payload, size)
        ]
        try:
            for fut in as_completed(futures):
                try:
                    recs = fut.result()
                except Exception as exc:  # the task itself failed (e.g. its workers kept dying)
                    raise SweepEngineError(
                        f"a sweep task failed on the cluster after its retries: {_err(exc)}; "
                        f"finished points are stored, re-run to resume"
                    ) from exc
                arrived(recs)
                fut.release()
        except BaseException:
            for f in futures:
                f.cancel()
            raise
        return n_workers
    finally:
        if own_client is not None:
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()


# ---------------------------------------------------------------- Python API
def sweep(
    base: Any,
    axes: Mapping[str, Any],
    *,
    combine: str = "product",
    compute: Mapping[str, Any] | Compute | None = None,
    disturbance: Mapping[str, Any] | None = None,
    latin: Mapping[str, int] | None = None,
    out: str | Path | None = None,
    **run: Any,
) -> SweepResult:
    """Sweep a scenario over axes; the same engine as ``mpccert sweep``.

    Parameters
    ----------
    base : Scenario or str
        A scenario, a bundled name (``"paper"``) or a scenario file.
    axes : mapping
        ``{key: spec}`` as in a sweep file's ``[axes]`` table, e.g.
        ``{"outer_loop.gamma": {"grid": [0.1, 0.2]}}``; a plain list is a
        grid.
    combine : {"product", "zip"}, optional
    compute : mapping or Compute, optional
        As the ``[compute]`` table; default the certificate only.
    disturbance : mapping, optional
        Fixed ``[disturbance]`` values.
    latin : mapping, optional
        ``{"count": n, "seed": s}`` for ``latin`` axes.
    out : path, optional
        Output directory (database and CSV); without it, nothing is written.
    **run
        ``workers``, ``scheduler``, ``client``, ``engine`` (``"dask"`` or
        ``"serial"``), ``batch_size``, ``resume``, ``progress``: see
        :func:`run_sweep`.

    Returns
    -------
    SweepResult
        ``result.records`` (a list of dicts), ``result.dataframe()`` with
        pandas.

    Examples
    --------
    >>> res = sweep("paper", {"outer_loop.gamma": [0.1, 0.2]}, engine="serial")  # doctest: +SKIP
    >>> [r["hgamma_holds"] for r in res]  # doctest: +SKIP
    [True, False]
    """
    if not isinstance(axes, Mapping):
        raise SweepError(f"axes must be a mapping of scenario key -> spec; got {type(axes).__name__}.")
    ax = {k: ({"grid": list(v)} if isinstance(v, (list, tuple)) else v) for k, v in axes.items()}
    data: dict[str, Any] = {"base": "<api>", "combine": combine, "axes": ax}
    if compute is not None:
        data["compute"] = compute.to_dict() if isinstance(compute, Compute) else dict(compute)
    if disturbance is not None:
        data["disturbance"] = dict(disturbance)
    if latin is not None:
        data["latin"] = dict(latin)
    spec = parse_sweep(data, base=base, source="sweep()")
    return run_sweep(spec, out, **run)
