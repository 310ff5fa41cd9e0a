r"""One notation for text output: printed equation numbers, Unicode symbols, units.

mpccert's results keep ASCII names and the paper's LaTeX labels (they are
stable keys for JSON and for readers of the LaTeX source).  Everything a
person reads — ``Certificate.to_text``, the report, the CLI tables — goes
through this module:

* :func:`cite_text` rewrites every citation ``eq. (label)`` /
  ``eqs. (a), (b)`` to the number the printed paper shows
  (``eq. (h/gam cons)`` → ``eq. (38)``), using
  :data:`mpccert.citations.EQUATION_NUMBERS`;
* :func:`unicode_math` writes the ASCII math of a name in the paper's
  symbols (``rho~+_min`` → ``ρ̃⁺_min``, ``e^{-h/gamma}`` → ``e^{−h/γ}``,
  ``kappa`` → ``κ``, ``||a_d||`` → ``‖a_d‖``, ``A_d'`` → ``A_dᵀ``);
* :func:`display` does both;
* :data:`UNITS` names the unit of every quantity a table prints.

``--json`` output is not rewritten: its keys stay ASCII and its check
records carry both the printed citation (``"equation"``) and the LaTeX
labels (``"equation_labels"``).
"""

from __future__ import annotations

import re
import unicodedata

from .citations import EQUATION_NUMBERS

__all__ = ["cite_text", "citation_labels", "unicode_math", "display", "UNITS", "unit_of", "width", "pad", "describe_initial_error"]

# A citation: "eq." or "eqs." followed by one or more parenthesised labels
# separated by ", " or " and ".  Labels may contain parentheses ("R(t)").
_CITE_HEAD = re.compile(r"\beqs?\.\s+(?=\()")
_PRINTED = re.compile(r"^\d+[a-z]?$")


def _groups(text: str, pos: int) -> list[tuple[int, int]]:
    """Spans (start, end) of consecutive balanced ``(...)`` groups from ``pos``."""
    spans: list[tuple[int, int]] = []
    i = pos
    while i < len(text) and text[i] == "(":
        depth, j = 0, i
        while j < len(text):
            if text[j] == "(":
                depth += 1
            elif text[j] == ")":
                depth -= 1
                if depth == 0:
                    break
            j += 1
        if j >= len(text):
            break
        spans.append((i, j + 1))
        i = j + 1
        for sep in (", ", " and ", ","):
            if text.startswith(sep + "(", i):
                i += len(sep)
                break
        else:
            break
    return spans


def _citation_groups(text: str) -> list[tuple[int, int, str]]:
    out = []
    for m in _CITE_HEAD.finditer(text):
        for a, b in _groups(text, m.end()):
            out.append((a, b, text[a + 1:b - 1]))
    return out


def cite_text(text: str) -> str:
    """Rewrite every ``eq. (label)`` citation in ``text`` to the printed number.

    Parameters
    ----------
    text : str
        Any text; citations already numbered, and parenthesised groups that
        are not a label of the paper, are left as they are.

    Returns
    -------
    str

    Examples
    --------
    >>> cite_text("eq. (h/gam cons), Theorem 2")
    'eq. (38), Theorem 2'
    >>> cite_text("eqs. (R(t)), (R(k))")
    'eqs. (24), (28)'
    """
    out, last = [], 0
    for a, b, inner in _citation_groups(text):
        number = EQUATION_NUMBERS.get(inner.strip())
        if number is not None:
            out += [text[last:a], f"({number})"]
            last = b
    out.append(text[last:])
    return "".join(out)


def citation_labels(text: str) -> tuple[str, ...]:
    """The LaTeX labels of the equations a citation text cites, in order.

    Accepts both forms: ``"eq. (kappa)"`` and ``"eq. (5)"`` give ``("kappa",)``.
    Parenthesised groups that are neither a label nor a printed number are skipped.

    Examples
    --------
    >>> citation_labels("Lemma 4, eqs. (40), (41)")
    ('R*', 'R star bound')
    """
    by_number = {v: k for k, v in EQUATION_NUMBERS.items()}
    labels = []
    for _, _, inner in _citation_groups(text):
        inner = inner.strip()
        if inner in EQUATION_NUMBERS:
            labels.append(inner)
        elif _PRINTED.match(inner) and inner in by_number:
            labels.append(by_number[inner])
    return tuple(labels)


# Ordered rewrite rules of ASCII math into the paper's Unicode symbols.
_RULES: tuple[tuple[re.Pattern[str], str], ...] = tuple(
    (re.compile(p), r) for p, r in (
        (r"rho~\+", "ρ̃⁺"), (r"rho~-", "ρ̃⁻"), (r"rho-\+", "ρ̄⁺"), (r"rho--", "ρ̄⁻"),
        (r"\bp~", "p̃"), (r"\bv~", "ṽ"),
        (r"\|\|", "‖"),
        (r"\bsqrt\((\d+)\)", r"√\1"),
        (r"M_c_hat", "M̂_c"), (r"M_q_hat", "M̂_q"),
        (r"\blambda(?=_|\b)", "λ"), (r"\bkappa(?=_|\b)", "κ"), (r"\bTheta(?=_|\b)", "Θ"),
        (r"\bgamma\b", "γ"), (r"\balpha\b", "α"), (r"\bbeta\b", "β"), (r"\bdelta\b", "δ"),
        (r"\beta\b", "η"), (r"\bomega(?=_|\b)", "ω"), (r"\btau\b", "τ"),
        (r"\brho(?=[_*(\s]|\b)", "ρ"),
        # the set U' of Theorem 2 keeps its prime (it is not a transpose); U'' is left as written
        (r"(?<![A-Za-z0-9_])U'(?!')", "U′"),
        # transpose: a prime after a symbol, not part of a double prime (U'')
        (r"(?<=[A-Za-z0-9_)])'(?!')(?<!'')", "ᵀ"),
        (r"\^T\b", "ᵀ"),
        (r"<=", "≤"), (r">=", "≥"),
        # a minus sign (not a hyphen): after space, "=", "(" or "{" and before a symbol or digit
        (r"(?<=[\s=({])-(?=[\w(ρκλΘγ])", "−"),
        (r"(?<=[\w)]) - (?=[\w(ρκλΘγ])", " − "),
    )
)


def unicode_math(text: str) -> str:
    """Write the ASCII math of a name in the paper's Unicode notation.

    Examples
    --------
    >>> unicode_math("h/gamma condition: min_k rho(k+1)/rho(k) > e^{-h/gamma}(1+h/gamma)")
    'h/γ condition: min_k ρ(k+1)/ρ(k) > e^{−h/γ}(1+h/γ)'
    >>> unicode_math("kappa lambda_max(B_d' M_c B_d) < 1")
    'κ λ_max(B_dᵀ M_c B_d) < 1'
    """
    for pattern, repl in _RULES:
        text = pattern.sub(repl, text)
    return text


def display(text: str) -> str:
    """:func:`cite_text` and then :func:`unicode_math`: how a name or citation is printed."""
    return unicode_math(cite_text(text))


#: Unit of each quantity a text table prints, by :class:`~mpccert.certificate.Check` key
#: or quantity key.  ``"1"`` marks a dimensionless number; ``"mixed"`` a number
#: built from matrices on the state x = [p̃ ṽ a_d η], whose entries carry m, m/s
#: and m/s² (it has no single unit; docs/paper-notes.md, note 61).
UNITS: dict[str, str] = {
    # certificate quantities
    "alpha": "1", "beta": "1", "mc_condition": "1", "kappa_sup": "mixed", "kappa": "mixed",
    "closed_loop_radius": "1", "mq_lambda_max": "mixed", "rho_min": "m/s²",
    "rho_tilde_plus_min": "m/s²", "rho_bar_plus_min": "m/s²", "rho_star": "m/s²", "u_max": "m/s²",
    "L_u": "s²/m", "lambda": "mixed", "theta": "mixed", "hgamma_bound": "1", "hgamma_min_ratio": "1",
    "hgamma_worst_k": "sample",
    # checks
    "spectral_radius": "1", "unit_semisimple": "1", "controllable": "1", "mc_positive_definite": "mixed",
    "mc_lyapunov": "1", "kappa_gain": "1", "k_definition": "1", "closed_loop_schur": "1",
    "mq_positive_definite": "mixed", "mq_residual": "1", "q_positive_definite": "mixed",
    "r_positive_definite": "mixed", "reference_feasible": "m/s²", "hgamma": "1",
    "rho_star_positive": "m/s²", "rho_star_definition": "1", "saturation_cube": "1", "lu_umax": "1",
    "lambda_definition": "1", "mc_hat_distance": "1",
}


def unit_of(key: str) -> str:
    """The printed unit of a quantity or check key: ``"m/s²"``, ``"1"`` → ``""`` (dimensionless), ``"mixed"``.

    Unknown keys give ``"?"`` so that a missing unit is visible rather than silently blank.
    """
    u = UNITS.get(key, "?")
    return "" if u == "1" else u


def width(text: str) -> int:
    """Printed width of ``text``: combining marks (the tilde of ρ̃) take no column."""
    return sum(0 if unicodedata.combining(ch) else 1 for ch in text)


def pad(text: str, n: int) -> str:
    """``text`` padded with spaces on the right to the printed width ``n``."""
    return text + " " * max(0, n - width(text))


def _vec(v: object) -> str:
    import numpy as np

    a = np.asarray(v, dtype=float) + 0.0   # + 0.0 turns -0.0 into 0.0
    return "(" + ", ".join(f"{x:.4g}".replace("-", "−") for x in a) + ")"


def describe_initial_error(x0: object) -> str:
    """The initial error state x(0) = [p̃ ṽ a_d η] in words, with units.

    Examples
    --------
    >>> describe_initial_error([2, 0, -10, -0.0, 8, 4, 0, 0, 0, 0, 0, 0])
    'position error p̃(0) = p̄(0) − p(0) = (2, 0, −10) m, velocity error ṽ(0) = v̄(0) − v(0) = (0, 8, 4) m/s, desired acceleration a_d(0) = (0, 0, 0) m/s², filter state η(0) = (0, 0, 0) m/s²'
    """
    import numpy as np

    from .layout import ACCELERATION, FILTER, POSITION, STATE_DIM, VELOCITY

    x = np.asarray(x0, dtype=float).reshape(-1)
    if x.size != STATE_DIM:
        raise ValueError(f"x0 must have {STATE_DIM} entries (block order [p~ v~ a_d eta]); got {x.size}.")
    return (f"position error p̃(0) = p̄(0) − p(0) = {_vec(x[POSITION])} m, "
            f"velocity error ṽ(0) = v̄(0) − v(0) = {_vec(x[VELOCITY])} m/s, "
            f"desired acceleration a_d(0) = {_vec(x[ACCELERATION])} m/s², "
            f"filter state η(0) = {_vec(x[FILTER])} m/s²")
