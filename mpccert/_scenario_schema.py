"""The scenario schema: its tables, the conversion of TOML values, and their validation.

The private half of :mod:`mpccert.scenario`, which re-exports every name
defined here (import them from there).  What lives where:

* here: :data:`SCHEMA` (every key with its kind, default and documentation),
  :data:`REFERENCE_KEYS` (the keys of each ``reference.kind``),
  :data:`BUNDLED`, the resource caps (:data:`MAX_INTERVALS`, ...), the
  conversion of a TOML value to its kind (``_convert``), the checks made on
  the values before any object is built (``_check_values``,
  ``_check_matrix``, ``_check_reference``), the check that the reference
  covers the run (``_check_reference_covers``), and
  :func:`validated_values`, which turns parsed TOML into the validated
  ``{section: {key: value}}`` table;
* ``mpccert._scenario_reference``: the reference object built from a
  validated ``[reference]`` section, and the note on it;
* :mod:`mpccert.scenario`: :class:`~mpccert.scenario.Scenario`, the typed
  facade that builds the library's objects from that table and runs the
  flows, and the loaders (``parse_scenario``, ``load_scenario``,
  ``paper_scenario``).

Nothing outside these three modules reads the table.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ScenarioError
from .stability import DEFAULT_CIRCLE_TOL

__all__ = ["SCHEMA", "BUNDLED", "REFERENCE_KEYS", "validated_values"]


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


MAX_DRAG = 1e6
"""Largest mass-normalised drag entry [1/s] a scenario accepts (``vehicle.drag``)."""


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
        if d > MAX_DRAG:
            # beyond it the reference's g is lost in rounding against D v, and the heading construction
            # reports a singular attitude instead of naming the drag (found by fuzzing, issue 10)
            raise fail(
                f"vehicle.drag[{i}]", d,
                f"must be at most {MAX_DRAG:g} 1/s (a terminal speed g/d below {g / MAX_DRAG:.0e} m/s describes no "
                "vehicle)", "The paper: 0.26 to 0.42 1/s.",
            )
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


def validated_values(data: dict[str, Any], source: str, base_dir: str | Path | None) -> dict[str, dict[str, Any]]:
    """The validated ``{section: {key: value}}`` table of parsed TOML, every default filled in.

    The work of :func:`~mpccert.scenario.parse_scenario` before any object is
    built: sections and keys against :data:`SCHEMA`, each value converted to
    its kind, then the range checks and caps (``_check_values``) and the
    ``[reference]`` keys (``_check_reference``, which stores a sample file's
    path resolved against ``base_dir``).

    Raises
    ------
    ScenarioError
        For an unknown section or key, a missing required key, or a value of
        the wrong type or out of range; the message names the key.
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
    return values
