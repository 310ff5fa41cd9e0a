"""Equation numbers as the printed paper shows them (mpccert.citations)."""

from __future__ import annotations

from pathlib import Path

import pytest

from mpccert.citations import EQUATION_NUMBERS, cite, label_of, number_equations

PAPER_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "paper"


def _paper_source() -> str | None:
    files = sorted(PAPER_DIR.glob("*.txt")) if PAPER_DIR.is_dir() else []
    return files[0].read_text(encoding="utf-8") if files else None


@pytest.mark.parametrize(
    ("label", "number"),
    [
        # Read off the printed paper: the Preliminaries number sat (1) ... kappa (5), Mq (6);
        # Theorem 1's align has two numbered rows (7), (8); the dynamics are (10a)-(10d);
        # the align* blocks inside subequations consume (14) and (21) without printing them.
        ("kappa", "5"),
        ("Mq", "6"),
        ("lambda eq", "9"),
        ("angularvalocity", "10d"),
        ("ad virtual", "15"),
        ("tau", "20"),
        ("eta dynamic", "22d"),
        ("h/gam cons", "38"),
        ("R star bound", "41"),
        ("theta", "43"),
    ],
)
def test_pinned_numbers(label: str, number: str) -> None:
    assert EQUATION_NUMBERS[label] == number
    assert cite(label) == f"eq. ({number})"
    assert label_of(number) == label


def test_table_is_derived_from_the_paper() -> None:
    source = _paper_source()
    if source is None:
        pytest.skip(f"the paper's source is not at {PAPER_DIR}")
    assert number_equations(source) == EQUATION_NUMBERS


def test_unknown_label_names_close_ones() -> None:
    with pytest.raises(KeyError, match="did you mean"):
        cite("kap")
    with pytest.raises(KeyError, match="no labelled equation"):
        label_of("99z")


def test_numbering_rules_on_a_small_document() -> None:
    doc = r"""
    \begin{equation} a = b \label{one} \end{equation}      % (1)
    % \begin{equation} commented out \label{ghost} \end{equation}
    \begin{subequations} \begin{align*} x \\ y \end{align*} \end{subequations}  % consumes (2)
    \begin{align}
      p &= \big\{ q \nonumber \\                       % an escaped brace does not group
      s &= t \big\} \label{three} \\                   % (3)
      u &= \begin{cases} 1 \\ 2 \end{cases} \label{four} \\  % (4): cases rows are not rows
    \end{align}
    \begin{subequations}\label{five}
    \begin{align} v \label{fivea} \\ w \nonumber \\ z \label{fiveb} \end{align}
    \end{subequations}
    \begin{align} \label{carried} m \nonumber \\ n \end{align}   % label on an unnumbered row -> (6)
    \begin{equation*} o \end{equation*}
    \begin{multline} a \\ b \label{seven} \end{multline}
    """
    assert number_equations(doc) == {
        "one": "1", "three": "3", "four": "4", "five": "5", "fivea": "5a", "fiveb": "5b",
        "carried": "6", "seven": "7",
    }
