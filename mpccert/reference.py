"""Flat reference trajectories for a quadcopter with linear drag.

The vehicle is modelled in a North-East-Down (NED) world frame
``{x_G, y_G, z_G}`` with ``z_G = [0, 0, 1]`` pointing down.  The thrust acts
along the negative body axis ``-z_B``, so that the translational dynamics read

.. math::

    \\dot p = v, \\qquad
    \\dot v = g z_G - T z_B - D v, \\qquad
    \\dot R = R S(\\omega),

with ``D = diag(d_x, d_y, d_z) > 0`` the mass-normalised drag (units 1/s)
and ``R = [x_B y_B z_B]`` in SO(3).

By differential flatness, a reference position ``p̄(t)`` and a heading
``ψ̄(t)`` determine the whole reference: ``v̄ = dp̄/dt``, ``ā = dv̄/dt``, the
jerk and the snap, the thrust ``T̄ = ‖g z_G − D v̄ − ā‖``, the thrust axis
``z̄_B = (g z_G − D v̄ − ā) / T̄`` and the attitude ``R̄`` (see
:class:`FlatReference` for the heading construction).

The full feasible reference of eq. (reference) adds the body rate
``ω̄ = vee(R̄ᵀ dR̄/dt)``, its derivative and the torque
``τ̄ = J dω̄/dt − S(Jω̄)ω̄ + τ_g + A R̄ᵀv̄ + C ω̄`` (eq. RW ref solved for the
input) for a vehicle's ``J, A, C, τ_g``: :meth:`FlatReference.attitude_jet`,
:meth:`FlatReference.angular_velocity`, :meth:`FlatReference.torque` and
:meth:`FlatReference.trajectory`.  They are exact: the attitude construction
is evaluated on truncated Taylor jets of the thrust vector
``f̄ = g z_G − D v̄ − ā`` (which needs p̄ up to the 4th derivative) and of ψ̄
(up to the 2nd), see :func:`heading_attitude_jet`; no finite differences.

Expression strings are parsed by :mod:`mpccert.expressions`, a whitelist
over Python's syntax tree: they are data and are never executed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import sympy

from ._reference_core import (  # noqa: F401 - re-exported: these names lived here
    _MAX_POSITION_ORDER,
    _MAX_YAW_ORDER,
    _THRUST_TOL,
    AttitudeJet,
    FlatOutputReference,
    ReferenceTrajectory,
    _as_times,
    heading_attitude_jet,
)
from ._validation import as_drag, as_scalar
from .errors import DimensionError, ExpressionError
from .expressions import TIME, check_expression, derivatives, parse_expression

__all__ = ["FlatReference", "FlatOutputReference", "AttitudeJet", "ReferenceTrajectory", "heading_attitude_jet"]

FloatArray = npt.NDArray[np.float64]

#: The time symbol used in every reference expression.
_T = TIME

#: Relative size of an imaginary part that is accepted as round-off.
_IMAG_TOL = 1e-12

_POSITION_NAMES = ("position", "velocity", "acceleration", "jerk", "snap")
_YAW_NAMES = ("yaw", "yaw rate", "yaw acceleration")

_Compiled = Callable[[FloatArray], Any]


def _parse(name: str, value: Any) -> sympy.Expr:
    """Turn a string, a sympy expression or a real number into a sympy expression in ``t``.

    Strings go through the safe parser :func:`mpccert.expressions.parse_expression`
    (never evaluated); sympy expressions through the same whitelist,
    :func:`mpccert.expressions.check_expression`.
    """
    if isinstance(value, str):
        expr = parse_expression(value, name=name)
    elif isinstance(value, (bool, np.bool_)):
        raise ExpressionError(
            f"{name} must be a string or a sympy expression in t; got the boolean {value!r}."
        )
    elif isinstance(value, (int, float, np.integer, np.floating)):
        number = float(value) if isinstance(value, (float, np.floating)) else int(value)
        if isinstance(number, float) and not np.isfinite(number):
            raise ExpressionError(f"{name}: {number} is not finite. Give a finite number.")
        expr = check_expression(
            sympy.Float(number) if isinstance(number, float) else sympy.Integer(number), name=name, source=value
        )
    elif isinstance(value, sympy.Basic):
        expr = check_expression(value, name=name)
    else:
        text = repr(value)
        text = text if len(text) <= 80 else text[:77] + "..."
        raise ExpressionError(
            f"{name} must be a string or a sympy expression in t; got {text} "
            f"of type {type(value).__name__}."
        )

    # Any symbol spelled "t" is the time, whatever its assumptions.
    renames = {s: _T for s in expr.free_symbols if isinstance(s, sympy.Symbol) and s.name == "t"}
    if renames:
        expr = check_expression(expr.xreplace(renames), name=name, source=value)
    unknown = sorted((s for s in expr.free_symbols if s != _T), key=str)
    if unknown:
        names = ", ".join(str(s) for s in unknown)
        shown = str(expr) if len(str(expr)) <= 80 else str(expr)[:77] + "..."
        raise ExpressionError(
            f"{name}: {shown} contains the unknown symbol(s) {names}; the only free "
            f"symbol allowed is t. Replace {names} by numerical values."
        )
    return expr


def _short(expr: Any, limit: int = 80) -> str:
    """``str(expr)`` cut to ``limit`` characters with an ellipsis (messages never echo a huge expression)."""
    text = str(expr)
    return text if len(text) <= limit else text[: limit - 3] + "..."



class FlatReference(FlatOutputReference):
    """A quadcopter reference generated by differential flatness.

    Parameters
    ----------
    position : sequence of 3 str or sympy.Expr
        The reference position ``p̄(t) = [p_x, p_y, p_z]`` in the NED world
        frame (m), as strings or sympy expressions in the single symbol
        ``t`` (s).  Strings are parsed strictly: only sympy's standard
        transformations, so multiplication must be explicit (``2*t``) and
        powers are written ``**``.  Real numbers are accepted as constants.
    yaw : str or sympy.Expr, default "0"
        The reference heading ``ψ̄(t)`` (rad): the angle between the
        projection of ``x_B`` onto the ``x_G``–``y_G`` plane and ``x_G``.
    g : float, default 9.81
        Gravitational acceleration (m/s²), finite and ``> 0``.
    drag : array_like, shape (3,) or (3, 3)
        Mass-normalised drag ``(d_x, d_y, d_z)`` (1/s), each finite and
        ``> 0``; a ``(3, 3)`` diagonal matrix is also accepted.  Required:
        there is no default drag.

    Raises
    ------
    ExpressionError
        A string cannot be parsed, an expression contains a symbol other
        than ``t`` or an undefined function, or is not finite.
    DimensionError
        ``position`` does not have three components, ``yaw`` is not a single
        expression, or ``drag`` has the wrong shape.
    InvalidParameterError
        ``g`` or a drag coefficient is not positive, or ``drag`` is a
        matrix with a non-zero off-diagonal entry.
    NonFiniteError
        ``g`` or a drag coefficient is NaN or infinite.

    Notes
    -----
    The flat outputs ``(p̄, ψ̄)`` determine

    * ``v̄ = dp̄/dt``, ``ā = d²p̄/dt²``, jerk ``d³p̄/dt³``, snap ``d⁴p̄/dt⁴``;
    * the thrust vector ``f̄ = g z_G − D v̄ − ā = T̄ z̄_B`` (from
      ``dv̄/dt = g z_G − T̄ z̄_B − D v̄``), the thrust ``T̄ = ‖f̄‖`` and the
      thrust axis ``z̄_B = f̄ / T̄`` (undefined in free fall, ``T̄ = 0``);
    * the attitude, by the following construction: with the heading vector
      ``y_c = [−sin ψ̄, cos ψ̄, 0]``,

      ``x̄_B = (y_c × z̄_B) / ‖y_c × z̄_B‖``,  ``ȳ_B = z̄_B × x̄_B``,
      ``R̄ = [x̄_B ȳ_B z̄_B]`` (columns).

      ``x̄_B`` is orthogonal to ``y_c``, so its horizontal projection is a
      positive multiple of ``[cos ψ̄, sin ψ̄, 0]`` and ``ψ̄`` is exactly the
      heading defined above; at hover (``z̄_B = z_G``)
      ``x̄_B = [cos ψ̄, sin ψ̄, 0]``.  The construction is singular when
      ``z̄_B`` is horizontal and along ``±y_c``; evaluation raises
      :class:`~mpccert.errors.ExpressionError` when ``‖y_c × z̄_B‖ < 1e-9``.

    All derivatives are computed symbolically once (``sympy.diff``) and
    compiled once with ``sympy.lambdify(modules="numpy")``; evaluation is
    vectorised.  Every evaluation method takes a scalar or a 1-D array ``t``
    and returns an array whose leading axis has length
    ``n = np.atleast_1d(t).size``.  A NaN, an infinity or a complex value
    produced by an expression raises
    :class:`~mpccert.errors.ExpressionError` naming the first offending
    time and the quantity.

    The object is immutable: attributes cannot be set and the returned
    ``drag`` array is read-only.

    Examples
    --------
    >>> ref = FlatReference(["0", "0", "-10"], "0.3", drag=(0.26, 0.28, 0.42))
    >>> float(ref.thrust(0.0)[0])
    9.81
    >>> ref.rotation([0.0, 1.0]).shape
    (2, 3, 3)
    """

    __slots__ = (
        "_g",
        "_drag",
        "_p_exprs",
        "_yaw_exprs",
        "_thrust_vector_expr",
        "_thrust_expr",
        "_p_funcs",
        "_yaw_funcs",
    )

    def __init__(
        self,
        position: Sequence[str | sympy.Expr],
        yaw: str | sympy.Expr = "0",
        *,
        g: float = 9.81,
        drag: npt.ArrayLike,
    ) -> None:
        set_ = object.__setattr__
        g_value = as_scalar(
            "g", g, positive=True, fix="g is the gravitational acceleration in m/s^2, e.g. 9.81."
        )
        drag_value = as_drag(drag)

        if isinstance(position, (str, sympy.Expr)):
            raise DimensionError(
                f"position must be a sequence of three expressions [p_x, p_y, p_z]; "
                f"got the single expression {position!r}."
            )
        try:
            components = list(position)
        except TypeError as exc:
            raise DimensionError(
                f"position must be a sequence of three expressions [p_x, p_y, p_z]; "
                f"got {position!r}."
            ) from exc
        if len(components) != 3:
            raise DimensionError(
                f"position must have three components [p_x, p_y, p_z]; got {len(components)}: "
                f"{position!r}."
            )
        if isinstance(yaw, (list, tuple, np.ndarray, sympy.MatrixBase)):
            raise DimensionError(
                f"yaw must be a single expression in t (the heading in rad); got {yaw!r}."
            )

        p0 = tuple(_parse(f"position[{i}]", c) for i, c in enumerate(components))
        psi0 = _parse("yaw", yaw)

        p_columns = [derivatives(e, _MAX_POSITION_ORDER, name=f"position[{i}]") for i, e in enumerate(p0)]
        p_exprs: list[tuple[sympy.Expr, ...]] = [tuple(col[k] for col in p_columns)
                                                 for k in range(_MAX_POSITION_ORDER + 1)]
        yaw_exprs: list[sympy.Expr] = derivatives(psi0, _MAX_YAW_ORDER, name="yaw")

        g_sym = sympy.Float(g_value)
        d_sym = [sympy.Float(float(d)) for d in drag_value]
        v_e, a_e = p_exprs[1], p_exprs[2]
        thrust_vector = tuple(
            (g_sym if i == 2 else sympy.Integer(0)) - d_sym[i] * v_e[i] - a_e[i] for i in range(3)
        )
        thrust = sympy.sqrt(sum((c**2 for c in thrust_vector), sympy.Integer(0)))

        set_(self, "_g", g_value)
        set_(self, "_drag", drag_value)
        set_(self, "_p_exprs", tuple(p_exprs))
        set_(self, "_yaw_exprs", tuple(yaw_exprs))
        set_(self, "_thrust_vector_expr", thrust_vector)
        set_(self, "_thrust_expr", thrust)
        set_(
            self,
            "_p_funcs",
            tuple(sympy.lambdify(_T, list(e), modules="numpy") for e in p_exprs),
        )
        set_(
            self,
            "_yaw_funcs",
            tuple(sympy.lambdify(_T, [e], modules="numpy") for e in yaw_exprs),
        )

    # ------------------------------------------------------------------ immutability
    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"FlatReference is immutable; cannot set {name!r}.")

    def __delattr__(self, name: str) -> None:
        raise AttributeError(f"FlatReference is immutable; cannot delete {name!r}.")

    def __repr__(self) -> str:
        p = ", ".join(repr(str(e)) for e in self._p_exprs[0])
        return (
            f"FlatReference([{p}], {str(self._yaw_exprs[0])!r}, g={self._g!r}, "
            f"drag={tuple(float(d) for d in self._drag)!r})"
        )

    # ------------------------------------------------------------------ constructors
    @classmethod
    def paper(cls) -> FlatReference:
        """The reference trajectory of the paper.

        ``p̄(t) = [2 cos 4t, 2 sin 4t, −10 + 2 sin 2t]`` (m), ``ψ̄(t) = 0.2 t``
        (rad), ``g = 9.81`` m/s², ``drag = (0.26, 0.28, 0.42)`` 1/s.

        Returns
        -------
        FlatReference
            The paper's reference.
        """
        return cls(
            ["2*cos(4*t)", "2*sin(4*t)", "-10 + 2*sin(2*t)"],
            "0.2*t",
            g=9.81,
            drag=(0.26, 0.28, 0.42),
        )

    # ------------------------------------------------------------------ symbolic
    @property
    def position_expr(self) -> tuple[sympy.Expr, sympy.Expr, sympy.Expr]:
        """tuple of 3 sympy.Expr: the reference position ``p̄(t)`` (m)."""
        p = self._p_exprs[0]
        return (p[0], p[1], p[2])

    @property
    def yaw_expr(self) -> sympy.Expr:
        """sympy.Expr: the reference heading ``ψ̄(t)`` (rad)."""
        return self._yaw_exprs[0]

    @property
    def thrust_expr(self) -> sympy.Expr:
        """sympy.Expr: the reference thrust ``T̄(t) = ‖g z_G − D v̄ − ā‖`` (m/s²)."""
        return self._thrust_expr

    @property
    def thrust_vector_expr(self) -> tuple[sympy.Expr, sympy.Expr, sympy.Expr]:
        """tuple of 3 sympy.Expr: the thrust vector ``g z_G − D v̄ − ā = T̄ z̄_B`` (m/s²)."""
        f = self._thrust_vector_expr
        return (f[0], f[1], f[2])

    @property
    def time_symbol(self) -> sympy.Symbol:
        """sympy.Symbol: the real symbol ``t`` of every expression."""
        return _T

    def derivative_expr(self, order: int) -> tuple[sympy.Expr, sympy.Expr, sympy.Expr]:
        """The symbolic derivative ``d^order p̄ / dt^order``.

        Parameters
        ----------
        order : int
            Derivative order, ``0 <= order <= 4``.

        Returns
        -------
        tuple of 3 sympy.Expr
            The three components.
        """
        e = self._p_exprs[self._check_order(order, _MAX_POSITION_ORDER, "order")]
        return (e[0], e[1], e[2])

    def yaw_derivative_expr(self, order: int) -> sympy.Expr:
        """The symbolic derivative ``d^order ψ̄ / dt^order``.

        Parameters
        ----------
        order : int
            Derivative order, ``0 <= order <= 2``.

        Returns
        -------
        sympy.Expr
            The derivative of the heading.
        """
        return self._yaw_exprs[self._check_order(order, _MAX_YAW_ORDER, "order")]

    # ------------------------------------------------------------------ numeric core
    @staticmethod
    def _run(
        func: _Compiled,
        exprs: Sequence[sympy.Expr],
        times: FloatArray,
        quantity: str,
        labels: Sequence[str],
    ) -> FloatArray:
        """Evaluate a compiled list of expressions; shape (n, k), finite and real."""
        n, k = times.shape[0], len(exprs)
        out = np.empty((n, k), dtype=np.float64)
        with np.errstate(all="ignore"):
            try:
                values = func(times)
            except Exception as exc:
                raise ExpressionError(
                    f"cannot evaluate the {quantity} {[_short(e) for e in exprs]}: "
                    f"{type(exc).__name__}: {exc}"
                ) from exc
            for j, val in enumerate(values):
                arr = np.asarray(val)
                if np.iscomplexobj(arr):
                    arr = np.broadcast_to(arr, (n,))
                    imag = np.abs(arr.imag)
                    bad_imag = imag > _IMAG_TOL * np.maximum(1.0, np.abs(arr.real))
                    if np.any(bad_imag):
                        i = int(np.argmax(bad_imag))
                        raise ExpressionError(
                            f"the {quantity} is complex at t = {float(times[i])!r}: "
                            f"{labels[j]} = {complex(arr[i])!r} (expression {_short(exprs[j])}). "
                            f"The reference must be real-valued."
                        )
                    arr = arr.real
                out[:, j] = arr
        finite = np.isfinite(out)
        if not np.all(finite):
            i, j = (int(x) for x in np.argwhere(~finite)[0])
            raise ExpressionError(
                f"the {quantity} is not finite at t = {float(times[i])!r}: {labels[j]} = "
                f"{float(out[i, j])!r} (expression {_short(exprs[j])}). Restrict t to the domain of the "
                f"expression or change the expression."
            )
        return out

    def _derivative(self, order: int, times: FloatArray) -> FloatArray:
        name = _POSITION_NAMES[order]
        return self._run(
            self._p_funcs[order],
            self._p_exprs[order],
            times,
            name,
            [f"{name}[{i}]" for i in range(3)],
        )

    def _yaw_derivative(self, order: int, times: FloatArray) -> FloatArray:
        name = _YAW_NAMES[order]
        return self._run(
            self._yaw_funcs[order], [self._yaw_exprs[order]], times, name, [name]
        )[:, 0]

