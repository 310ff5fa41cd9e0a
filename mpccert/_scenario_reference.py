"""The ``[reference]`` section turned into a reference object, and the one-line note on it.

The private part of :mod:`mpccert.scenario` that builds a reference of any
kind (:data:`~mpccert.scenario.REFERENCE_KEYS`) from a validated section
(:func:`build_reference`) and describes a piecewise one for the reader
(:func:`reference_note`); both are re-exported by :mod:`mpccert.scenario`
(import them from there).  The section's keys and their checks live in
``mpccert._scenario_schema``, the facade that calls these in
:mod:`mpccert.scenario` (:meth:`~mpccert.scenario.Scenario.reference`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from ._scenario_schema import SCHEMA
from .errors import InvalidParameterError, ScenarioError
from .reference import FlatReference
from .trajectories import PolynomialReference, read_samples

if TYPE_CHECKING:  # pragma: no cover
    from .scenario import Scenario

__all__ = ["build_reference", "reference_note"]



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
