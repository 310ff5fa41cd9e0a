"""One evaluated hypothesis of the paper (:class:`Check`) and the numerical allowances of the checks (:class:`Tolerances`).

The record every check of mpccert is written in: the certificate's checks
(:mod:`mpccert.float_checks`, :mod:`mpccert.rigorous`), the closed loop's
(:mod:`mpccert.simulate`, :mod:`mpccert.cascade`) and the polytope's.  Also
the JSON helpers the results share (``_num``, ``_jsonable``: an undefined
number is written as ``null``).  Re-exported by :mod:`mpccert.certificate`,
where these names lived.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, Literal

from .notation import citation_labels, cite_text, unicode_math
from .stability import DEFAULT_CIRCLE_TOL, DEFAULT_NORMALITY_TOL

__all__ = ["Check", "Tolerances"]

Relation = Literal["<", "<=", ">", ">="]


def _slug(name: str) -> str:
    """A snake_case key from a check's name (for checks built without an explicit key)."""
    return "_".join(re.findall(r"[a-z0-9]+", name.lower()))[:60] or "check"


@dataclass(frozen=True)
class Check:
    """One hypothesis or inequality of the paper, evaluated for a design.

    Attributes
    ----------
    name : str
        What is checked, in words.
    equation : str
        Where it comes from in the paper, as the printed paper numbers it
        (e.g. ``"eq. (5)"``).  A citation given by LaTeX label
        (``"eq. (kappa)"``) is rewritten to the printed number on
        construction (:func:`mpccert.notation.cite_text`); the labels stay
        available as :attr:`equation_labels`.
    value, bound : float
        The two sides: the check is ``value <relation> bound``.
    relation : {"<", "<=", ">", ">="}
    holds : bool
        ``status`` is ``"holds"`` (float mode) or ``"proved"`` (rigorous mode).
    margin : float
        Signed distance to the bound, positive when the inequality holds
        exactly: ``bound - value`` for ``<``/``<=``, ``value - bound`` for
        ``>``/``>=``.  A numerical allowance is never folded into it (see
        ``tolerance``).
    key : str
        A stable snake_case identifier (e.g. ``"kappa_gain"``), the same in
        float and rigorous mode (rigorous mode adds ``"mc_hat_distance"``);
        select checks by it (:meth:`Certificate.check`), not by their name.
    tolerance : float
        Numerical allowance: the check holds when ``margin >= -tolerance``
        (``> -tolerance`` for a strict relation).  0 for an exact
        inequality.  A negative value demands clearance (the PBH margin must
        exceed round-off).
    status : {"holds", "fails", "proved", "refuted", "undecided"}
        Float mode: ``"holds"``/``"fails"``.  Rigorous mode (see
        :mod:`mpccert.rigorous`): ``"proved"`` when the whole enclosure of the
        margin satisfies the relation, ``"refuted"`` when none of it does,
        ``"undecided"`` otherwise.
    enclosure : (float, float) or None
        Rigorous mode: an interval ``[lo, hi]`` proved to contain the exact
        margin.  ``None`` in float mode.
    reason : str
        Rigorous mode: why the status is what it is (empty when proved
        without remark).
    """

    name: str
    equation: str
    value: float
    bound: float
    relation: Relation
    holds: bool
    margin: float
    key: str = ""
    tolerance: float = 0.0
    status: str = ""
    enclosure: tuple[float, float] | None = None
    reason: str = ""

    def __post_init__(self) -> None:
        # Citations by LaTeX label become the printed numbers (paper note 44).
        object.__setattr__(self, "equation", cite_text(self.equation))
        object.__setattr__(self, "name", cite_text(self.name))
        object.__setattr__(self, "reason", cite_text(self.reason))
        if not self.key:
            object.__setattr__(self, "key", _slug(self.name))
        if not self.status:
            object.__setattr__(self, "status", "holds" if self.holds else "fails")

    @property
    def equation_labels(self) -> tuple[str, ...]:
        """The LaTeX labels of the equations :attr:`equation` cites (e.g. ``("h/gam cons",)``)."""
        return citation_labels(self.equation)

    @property
    def display_name(self) -> str:
        """:attr:`name` in the paper's Unicode notation, as text output prints it."""
        return unicode_math(self.name)

    @staticmethod
    def compare(
        name: str,
        equation: str,
        value: float,
        relation: Relation,
        bound: float,
        *,
        key: str = "",
        tolerance: float = 0.0,
    ) -> "Check":
        """Build a float-mode check from its two sides, relation and allowance.

        The margin is the signed distance ``bound - value`` (``value - bound``
        for ``>``/``>=``); the check holds when ``margin >= -tolerance``
        (strict relations: ``margin > -tolerance``).  A NaN side fails.
        """
        value, bound, tolerance = float(value), float(bound), float(tolerance)
        margin = value - bound if relation in (">", ">=") else bound - value
        strict = relation in ("<", ">")
        # NaN compares False: an undefined quantity is a check that fails.
        holds = margin > -tolerance if strict else margin >= -tolerance
        return Check(name, equation, value, bound, relation, bool(holds), float(margin), key=key, tolerance=tolerance)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict: key, name, equation (printed number), equation_labels (LaTeX labels), value, bound, relation, holds, margin, tolerance, status (and enclosure, reason in rigorous mode)."""
        d: dict[str, Any] = {
            "key": self.key,
            "name": self.name,
            "equation": self.equation,
            "equation_labels": list(self.equation_labels),
            "value": _num(self.value),
            "bound": _num(self.bound),
            "relation": self.relation,
            "holds": self.holds,
            "margin": _num(self.margin),
            "tolerance": _num(self.tolerance),
            "status": self.status,
        }
        if self.enclosure is not None:
            d["enclosure"] = [_num(self.enclosure[0]), _num(self.enclosure[1])]
            d["reason"] = self.reason
        return d


@dataclass(frozen=True)
class Tolerances:
    """Numerical tolerances of the checks, each with its reason.

    Attributes
    ----------
    circle : float
        Unit-circle band for marginal stability
        (:data:`~mpccert.stability.DEFAULT_CIRCLE_TOL`).
    normality : float
        Relative departure from semisimplicity
        (:data:`~mpccert.stability.DEFAULT_NORMALITY_TOL`).
    controllability : float
        Smallest admissible relative PBH margin (1e-10).
    lyapunov : float
        Relative residual allowed in eqs. (Mc) and (Mq) (1e-8: round-off
        for the Lyapunov construction is about 1e-15, an SDP solution is
        accurate to about 1e-9).
    definition : float
        Relative discrepancy allowed when a stored quantity is recomputed
        from its definition (1e-9).
    """

    circle: float = DEFAULT_CIRCLE_TOL
    normality: float = DEFAULT_NORMALITY_TOL
    controllability: float = 1e-10
    lyapunov: float = 1e-8
    definition: float = 1e-9


def _num(x: float) -> float | None:
    """JSON has no NaN or infinity: an undefined number is written as null."""
    x = float(x)
    return x if math.isfinite(x) else None


def _jsonable(obj: Any) -> Any:
    """Replace every non-finite float in a nest of dicts and lists by None."""
    if isinstance(obj, float):
        return _num(obj)
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj


#: Relations as text output prints them.
_REL = {"<": "<", "<=": "≤", ">": ">", ">=": "≥"}
