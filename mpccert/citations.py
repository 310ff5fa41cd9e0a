r"""Equations cited as the printed paper numbers them.

The paper's LaTeX source labels its equations with keys such as ``kappa``,
``h/gam cons`` or ``TV dodecahydron``; a reader of the printed paper sees
only numbers, (5) or (10d).  :data:`EQUATION_NUMBERS` maps each label to the
number LaTeX prints for it, and :func:`cite` turns a label into the citation
that mpccert writes in its output (``"eq. (5)"``); the label stays available
as a secondary key (:func:`label_of`) for JSON and for readers of the source.

The table was derived from the LaTeX source by :func:`number_equations`,
which numbers the environments the way amsmath does:

* ``equation`` and ``multline``: one number each (``aligned``, ``split`` and
  ``cases`` inside them do not add numbers);
* ``align``: one number per row (rows split at top-level ``\\``), except
  rows with ``\nonumber`` or ``\notag``;
* ``subequations``: takes the next number N — even when nothing inside it is
  numbered, as in the paper's two ``align*`` blocks inside ``subequations``,
  which consume (14) and (21) unseen — and numbers its rows Na, Nb, ...;
  a ``\label`` directly inside ``subequations`` names N itself;
* starred environments are not numbered.

``tests/test_citations.py`` re-derives the table from the paper when its
source is present and pins a few numbers read off the printed page.
"""

from __future__ import annotations

import re

__all__ = ["EQUATION_NUMBERS", "cite", "label_of", "number_equations"]

#: Printed equation number of every labelled equation of the paper, by LaTeX label.
EQUATION_NUMBERS: dict[str, str] = {
    "sat function": "1",
    "saturated system": "2",
    "Mc": "3",
    "smallgain": "4",
    "kappa": "5",
    "Mq": "6",
    "LyapFunc": "7",
    "lambda eq": "9",
    "dynamics": "10",
    "position": "10a",
    "velocity": "10b",
    "Rotation": "10c",
    "angularvalocity": "10d",
    "constraint": "11",
    "reference": "12",
    "pv ref": "12a",
    "RW ref": "12b",
    "error dynamics": "13",
    "ad virtual": "15",
    "outerloop dynamic": "16",
    "thrust": "17",
    "main ad constraint": "18",
    "Re-we": "19",
    "Re": "19a",
    "we": "19b",
    "tau": "20",
    "Main outerloop dynamics": "22",
    "position error dynamic": "22a",
    "velocity error dynamic": "22b",
    "ad dynamic": "22c",
    "eta dynamic": "22d",
    "TV cons coupled": "23",
    "R(t)": "24",
    "TV dodecahydron": "25",
    "DT system dynamics": "26",
    "MPC problem 2": "27",
    "mpccons-a": "27a",
    "mpccons-b": "27b",
    "mpccons-c": "27c",
    "R(k)": "28",
    "ad dynamics": "29",
    "eta dynamics": "30",
    "R tilde cons": "31",
    "R tilda +-": "32",
    "R bar cons": "33",
    "R bar +-": "34",
    "input set irregular dodecahedron": "35",
    "R-": "36",
    "R+": "37",
    "h/gam cons": "38",
    "Time_invarient input set": "39",
    "R*": "40",
    "R star bound": "41",
    "stable MPC problem 1_final": "42",
    "theta": "43",
    "a(t) coupled": "44",
    "first input const": "45a",
    "second input const": "45b",
    "third input const": "45c",
    "temp1": "46",
    "temp2": "47",
}

_BY_NUMBER = {number: label for label, number in EQUATION_NUMBERS.items()}


def cite(label: str) -> str:
    """The citation ``"eq. (N)"`` of the paper equation with LaTeX label ``label``.

    Parameters
    ----------
    label : str
        A key of :data:`EQUATION_NUMBERS`, e.g. ``"kappa"``.

    Returns
    -------
    str
        ``"eq. (5)"`` for ``"kappa"``.

    Raises
    ------
    KeyError
        For a label the paper does not have; the message lists the close ones.

    Examples
    --------
    >>> cite("h/gam cons")
    'eq. (38)'
    """
    try:
        return f"eq. ({EQUATION_NUMBERS[label]})"
    except KeyError:
        close = [k for k in EQUATION_NUMBERS if k.lower().startswith(label[:2].lower())]
        raise KeyError(
            f"the paper has no equation labelled {label!r}"
            + (f"; did you mean one of {close}?" if close else ".")
        ) from None


def label_of(number: str) -> str:
    """The LaTeX label of the printed equation number ``number`` (e.g. ``"5"`` or ``"10d"``).

    Examples
    --------
    >>> label_of("38")
    'h/gam cons'
    """
    try:
        return _BY_NUMBER[number]
    except KeyError:
        raise KeyError(f"no labelled equation is printed as ({number}).") from None


_ENV = re.compile(r"\\(begin|end)\{([A-Za-z*]+)\}")
_LABEL = re.compile(r"\\label\{([^}]*)\}")
_NUMBERED = {"equation", "multline", "align", "gather", "flalign", "alignat"}
_ROWS = {"align", "gather", "flalign", "alignat"}
_UNNUMBERED_NEST = {"aligned", "split", "cases", "array", "matrix", "pmatrix", "bmatrix", "gathered"}


def _strip_comments(text: str) -> str:
    return re.sub(r"(?<!\\)%.*", "", text)


def _split_rows(body: str) -> list[str]:
    """Split an align body at ``\\`` outside braces and nested environments."""
    rows, depth, nest, start, i = [], 0, 0, 0, 0
    while i < len(body):
        c = body[i]
        if c == "{":
            depth += 1
        elif c == "}":
            depth -= 1
        elif c == "\\":
            if body.startswith(("\\{", "\\}"), i):   # escaped braces are not grouping
                i += 2
                continue
            m = _ENV.match(body, i)
            if m:
                nest += 1 if m.group(1) == "begin" else -1
                i = m.end()
                continue
            if body.startswith("\\\\", i):
                if depth == 0 and nest == 0:
                    rows.append(body[start:i])
                    start = i + 2
                i += 2
                continue
        i += 1
    rows.append(body[start:])
    # A trailing "\\" before \end{align} does not make a numbered row.
    if len(rows) > 1 and not rows[-1].strip():
        rows.pop()
    return rows


def number_equations(latex: str) -> dict[str, str]:
    r"""Number the labelled equations of a LaTeX document as amsmath prints them.

    Parameters
    ----------
    latex : str
        The document source.

    Returns
    -------
    dict
        ``{label: number}``, e.g. ``{"kappa": "5", "position": "10a"}``.

    Notes
    -----
    Only the environments listed in the module docstring are numbered;
    ``\tag`` and ``\setcounter`` are not interpreted (the paper uses neither).
    """
    text = _strip_comments(latex)
    numbers: dict[str, str] = {}
    counter = 0
    parent: int | None = None   # inside subequations: its number
    sub = 0
    pos = 0
    while True:
        m = _ENV.search(text, pos)
        if m is None:
            break
        kind, env = m.group(1), m.group(2)
        pos = m.end()
        if kind == "begin" and env == "subequations":
            counter += 1
            parent, sub = counter, 0
            # a \label before the first inner environment names the parent number
            nxt = _ENV.search(text, pos)
            head = text[pos: nxt.start() if nxt else len(text)]
            for lab in _LABEL.findall(head):
                numbers[lab] = str(parent)
            continue
        if kind == "end" and env == "subequations":
            parent = None
            continue
        if kind != "begin" or env not in _NUMBERED:
            continue
        end = text.find(f"\\end{{{env}}}", pos)
        if end < 0:
            raise ValueError(f"\\begin{{{env}}} at offset {m.start()} has no \\end{{{env}}}.")
        body = text[pos:end]
        pos = end + len(f"\\end{{{env}}}")
        rows = _split_rows(body) if env in _ROWS else [body]
        pending: list[str] = []     # labels on unnumbered rows
        last: str | None = None
        for row in rows:
            labels = _LABEL.findall(row)
            if env in _ROWS and re.search(r"\\(nonumber|notag)\b", row):
                pending += labels
                continue
            if parent is None:
                counter += 1
                last = str(counter)
            else:
                sub += 1
                last = f"{parent}{chr(ord('a') + sub - 1)}"
            for lab in pending + labels:
                numbers[lab] = last
            pending = []
        for lab in pending:   # no numbered row after it: the display's last number, if any
            if last is not None:
                numbers[lab] = last
    return numbers
