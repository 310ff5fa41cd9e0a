"""Shared assertions on text output: citations by printed number, no LaTeX label keys."""

from __future__ import annotations

import re

from mpccert.citations import EQUATION_NUMBERS

_GROUP = re.compile(r"\beqs?\.\s+((?:\([^()]*(?:\([^()]*\))?[^()]*\)(?:, | and |,)?)+)")
# Labels that are ordinary English words could appear in prose in parentheses; the
# citation check above still catches them after "eq.".
_WORDS = {"dynamics", "position", "velocity", "constraint", "reference", "thrust", "tau", "theta", "kappa"}


def latex_label_citations(text: str) -> list[str]:
    """Every citation or parenthesised group in ``text`` that uses a LaTeX label instead of a printed number."""
    bad = []
    for m in _GROUP.finditer(text):
        for inner in re.findall(r"\(((?:[^()]|\([^()]*\))*)\)", m.group(1)):
            if not re.fullmatch(r"\d+[a-z]?", inner.strip()):
                bad.append(f"eq. ({inner})")
    for label in EQUATION_NUMBERS:
        if label not in _WORDS and f"({label})" in text:
            bad.append(f"({label})")
    return bad


def assert_cites_printed_numbers(text: str) -> None:
    """Fail when ``text`` cites an equation by its LaTeX label (e.g. ``eq. (h/gam cons)``)."""
    bad = latex_label_citations(text)
    assert not bad, f"text output cites LaTeX labels: {sorted(set(bad))}"
