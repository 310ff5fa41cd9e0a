"""A safe expression language for reference trajectories: data, never code.

A scenario file is something engineers mail to each other, so a reference
expression such as ``"-10 + 2*sin(2*t)"`` must never be executed as Python.
:func:`parse_expression` reads it with :func:`ast.parse` (``mode="eval"``,
which only *parses*) and converts the syntax tree node by node into a sympy
expression, accepting only an explicit whitelist; nothing is passed to
:func:`eval`, :func:`sympy.sympify` or ``parse_expr``.

Grammar (also in ``docs/scenario.md``)::

    expr    := expr ('+' | '-' | '*' | '/' | '**') expr
             | ('+' | '-') expr
             | '(' expr ')'
             | FUNCTION '(' expr ')'
             | NUMBER | 't' | 'pi' | 'E'
    FUNCTION := sin | cos | tan | exp | log | sqrt | sinh | cosh | tanh
              | asin | acos | atan

``NUMBER`` is a Python integer or decimal literal (``2``, ``0.5``, ``1e-3``,
``1_000``).  Everything else is rejected with its position and the offending
token: other names (``x``, ``I``, ``Piecewise``, ``floor``, ``Mod``,
``Abs``, ``Heaviside``, ``__import__``...), attribute access, subscripts,
strings, complex literals (``1j``), keyword arguments, lambdas,
comprehensions, comparisons, ``%``, ``//``, ``^`` and so on.

Limits (each with its own message): :data:`MAX_LENGTH` characters,
:data:`MAX_DEPTH` levels of nesting, :data:`MAX_NODES` syntax-tree nodes,
:data:`MAX_LITERAL_DIGITS` characters per numeric literal, every constant
must fit a float, and a constant exponent is at most :data:`MAX_EXPONENT` in
absolute value.  :func:`check_expression` applies the same function
whitelist (and the size limit) to sympy expressions given through the API.
"""

from __future__ import annotations

import ast
import math
from typing import Any

import sympy

from .errors import ExpressionError

__all__ = [
    "parse_expression",
    "check_expression",
    "expression_size",
    "FUNCTIONS",
    "CONSTANTS",
    "MAX_LENGTH",
    "MAX_DEPTH",
    "MAX_NODES",
    "MAX_LITERAL_DIGITS",
    "MAX_EXPONENT",
    "MAX_DERIVATIVE_NODES",
    "derivatives",
]

#: The time symbol of every reference expression (real).
TIME = sympy.Symbol("t", real=True)

FUNCTIONS: dict[str, Any] = {
    "sin": sympy.sin,
    "cos": sympy.cos,
    "tan": sympy.tan,
    "exp": sympy.exp,
    "log": sympy.log,
    "sqrt": sympy.sqrt,
    "sinh": sympy.sinh,
    "cosh": sympy.cosh,
    "tanh": sympy.tanh,
    "asin": sympy.asin,
    "acos": sympy.acos,
    "atan": sympy.atan,
}
"""The functions an expression may call (each with exactly one argument)."""

CONSTANTS: dict[str, Any] = {"pi": sympy.pi, "E": sympy.E}
"""The named constants an expression may use."""

MAX_LENGTH = 2000
"""Longest accepted expression, in characters."""
MAX_DEPTH = 20
"""Deepest accepted nesting of parentheses, calls, powers and unary signs
(a chain ``a + b - c + ...`` or ``a * b / c * ...`` counts as one level)."""
MAX_NODES = 400
"""Largest accepted expression, in syntax-tree nodes (the paper's ``-10 + 2*sin(2*t)`` has 10)."""
MAX_LITERAL_DIGITS = 30
"""Longest accepted numeric literal, in characters."""
MAX_EXPONENT = 64
"""Largest accepted absolute value of a constant exponent in ``a ** b``."""

MAX_DERIVATIVE_NODES = 1000
"""Largest expression, in nodes, that is differentiated once more: symbolic
derivatives can grow combinatorially (a product of n factors has an n-term
derivative), so :func:`derivatives` stops before the cost runs away."""

#: Classes of sympy nodes a checked expression may contain.
_SYMPY_FUNCTIONS = (
    sympy.sin, sympy.cos, sympy.tan, sympy.exp, sympy.log, sympy.sinh, sympy.cosh,
    sympy.tanh, sympy.asin, sympy.acos, sympy.atan,
)
_FLOAT_MAX = 1.7976931348623157e308
_VALUE_PREVIEW = 80


def _preview(text: str, limit: int = _VALUE_PREVIEW) -> str:
    """``repr(text)``, cut to about ``limit`` characters with an ellipsis."""
    r = repr(text)
    return r if len(r) <= limit else r[: limit - 4] + "...'"


def _fits_float(value: sympy.Basic) -> bool:
    """Whether a sympy number is finite and representable as a float (no overflow)."""
    if isinstance(value, sympy.Integer):
        return abs(int(value)) <= _FLOAT_MAX
    if isinstance(value, sympy.Rational):
        p, q = int(value.p), int(value.q)
        # |p/q| must not overflow; an underflow to 0.0 of a tiny rational is round-off
        return abs(p) <= _FLOAT_MAX * q and q.bit_length() <= 4096
    if isinstance(value, sympy.Float):
        try:
            return math.isfinite(float(value))
        except (OverflowError, ValueError):
            return False
    return True


def expression_size(expr: sympy.Basic) -> int:
    """The number of nodes of a sympy expression tree (its size for the limits).

    Parameters
    ----------
    expr : sympy.Basic

    Returns
    -------
    int
        Nodes counted with an explicit stack (no recursion).

    Examples
    --------
    >>> import sympy
    >>> expression_size(sympy.sin(sympy.Symbol("t")) + 1)
    4
    """
    count, stack = 0, [expr]
    while stack:
        node = stack.pop()
        count += 1
        stack.extend(node.args)
    return count


class _Converter:
    """Turns a parsed ``ast`` tree into sympy, node by node, checking the whitelist."""

    def __init__(self, name: str, text: str) -> None:
        self.name = name
        self.text = text
        self.lines = text.split("\n")

    # ------------------------------------------------------------ positions
    def _where(self, lineno: int, col_offset: int) -> str:
        line = self.lines[lineno - 1] if 0 < lineno <= len(self.lines) else ""
        col = len(line.encode("utf-8")[:col_offset].decode("utf-8", errors="replace")) + 1
        return f"line {lineno}, column {col}" if len(self.lines) > 1 else f"column {col}"

    def _segment(self, node: ast.AST) -> str:
        seg = ast.get_source_segment(self.text, node) or type(node).__name__
        return seg if len(seg) <= 40 else seg[:37] + "..."

    def fail(self, node: ast.AST, why: str, token: str | None = None, fix: str = "") -> ExpressionError:
        tok = self._segment(node) if token is None else token
        where = self._where(getattr(node, "lineno", 1), getattr(node, "col_offset", 0))
        msg = f"{self.name}: {why} at {where}: {tok!r} in {_preview(self.text)}."
        return ExpressionError(msg + (f" {fix}" if fix else ""))

    def _operator_position(self, node: ast.BinOp) -> ast.AST:
        """A stand-in node located at the operator of ``node`` (ast does not record it)."""
        left, right = node.left, node.right
        line = self.lines[left.end_lineno - 1] if left.end_lineno else ""  # type: ignore[operator]
        raw = line.encode("utf-8")
        i = left.end_col_offset or 0
        if right.lineno == left.end_lineno:
            stop = right.col_offset
        else:
            stop = len(raw)
        while i < stop and raw[i : i + 1] in (b" ", b"\t", b")"):
            i += 1
        marker = ast.Name(id="", lineno=left.end_lineno, col_offset=i)
        return marker

    # ------------------------------------------------------------ conversion
    def convert(self, node: ast.AST, depth: int) -> sympy.Expr:
        if depth > MAX_DEPTH:
            raise self.fail(
                node, f"nesting deeper than {MAX_DEPTH} levels (the limit)",
                fix="Simplify the expression or split it into fewer nested calls.",
            )
        if isinstance(node, ast.Constant):
            return self._constant(node)
        if isinstance(node, ast.Name):
            return self._name(node)
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.USub):
                return self._checked(node, -self.convert(node.operand, depth + 1))
            if isinstance(node.op, ast.UAdd):
                return self.convert(node.operand, depth + 1)
            token = {ast.Not: "not", ast.Invert: "~"}.get(type(node.op), type(node.op).__name__)
            raise self.fail(node, "the unary operator is not allowed", token, "Only + and - are allowed.")
        if isinstance(node, ast.BinOp):
            return self._binop(node, depth)
        if isinstance(node, ast.Call):
            return self._call(node, depth)
        raise self.fail(node, f"{_DESCRIPTIONS.get(type(node), 'this construct')} is not allowed", fix=_ALLOWED)

    def _constant(self, node: ast.Constant) -> sympy.Expr:
        value = node.value
        if isinstance(value, bool) or value is None or value is Ellipsis:
            raise self.fail(node, f"the constant {value!r} is not allowed", fix=_ALLOWED)
        if isinstance(value, (str, bytes)):
            raise self.fail(node, "a string is not allowed", fix=_ALLOWED)
        if isinstance(value, complex):
            raise self.fail(
                node, "a complex literal is not allowed", fix="A reference must be real-valued."
            )
        seg = ast.get_source_segment(self.text, node) or repr(value)
        if len(seg) > MAX_LITERAL_DIGITS:
            raise self.fail(
                node, f"the numeric literal has {len(seg)} characters (the limit is {MAX_LITERAL_DIGITS})",
                fix="Write it with an exponent, e.g. 1.5e12.",
            )
        if isinstance(value, int):
            if abs(value) > _FLOAT_MAX:
                raise self.fail(node, "the number does not fit a float")
            return sympy.Integer(value)
        if isinstance(value, float):
            if not math.isfinite(value):
                raise self.fail(node, "the number does not fit a float (it overflows to infinity)")
            mantissa = seg.lower().replace("_", "").split("e")[0]
            if value == 0.0 and any(c in "123456789" for c in mantissa):
                raise self.fail(node, "the number does not fit a float (it underflows to zero)")
            return sympy.Float(value)
        raise self.fail(node, f"the constant of type {type(value).__name__} is not allowed")  # pragma: no cover

    def _name(self, node: ast.Name) -> sympy.Expr:
        if node.id == "t":
            return TIME
        if node.id in CONSTANTS:
            return CONSTANTS[node.id]
        if node.id in FUNCTIONS:
            raise self.fail(node, f"the function {node.id} must be called", fix=f"Write {node.id}(...).")
        hint = _HINTS.get(node.id, "")
        raise self.fail(
            node, "unknown symbol",
            fix=(hint + " " if hint else "") + "The only variable is t. " + _ALLOWED,
        )

    def _binop(self, node: ast.BinOp, depth: int) -> sympy.Expr:
        op = type(node.op)
        if op in (ast.Add, ast.Sub, ast.Mult, ast.Div):
            # a left-leaning chain a + b - c + ... is one level: walk its spine without recursion
            group = (ast.Add, ast.Sub) if op in (ast.Add, ast.Sub) else (ast.Mult, ast.Div)
            spine: list[ast.BinOp] = []
            cur: ast.AST = node
            while isinstance(cur, ast.BinOp) and isinstance(cur.op, group):
                spine.append(cur)
                cur = cur.left
            acc = self.convert(cur, depth + 1)
            for bin_node in reversed(spine):
                rhs = self.convert(bin_node.right, depth + 1)
                o = type(bin_node.op)
                if o is ast.Add:
                    acc = acc + rhs
                elif o is ast.Sub:
                    acc = acc - rhs
                elif o is ast.Mult:
                    acc = acc * rhs
                else:
                    if rhs == 0:
                        raise self.fail(bin_node, "division by zero: the value is not finite")
                    acc = acc / rhs
                acc = self._checked(bin_node, acc)
            return acc
        if op is ast.Pow:
            base = self.convert(node.left, depth + 1)
            exponent = self.convert(node.right, depth + 1)
            if exponent.is_Number:
                if abs(float(exponent)) > MAX_EXPONENT:
                    raise self.fail(
                        node.right, f"the exponent is larger than {MAX_EXPONENT} in absolute value (the limit)",
                        fix="Write a large constant as a literal (1e30) and fast growth with exp(...).",
                    )
                if base.is_Number and base != 0 and abs(float(exponent)) * abs(math.log10(abs(float(base)))) > 308:
                    raise self.fail(node, "the power does not fit a float")
            if base == 0 and exponent.is_Number and exponent.is_negative:
                raise self.fail(node, "division by zero: the value is not finite")
            return self._checked(node, base**exponent)
        token = _OPERATORS.get(op, type(node.op).__name__)
        fix = "Write powers as '**', not '^'." if op is ast.BitXor else "Allowed operators: + - * / **."
        raise self.fail(self._operator_position(node), "the operator is not allowed", token, fix)

    def _call(self, node: ast.Call, depth: int) -> sympy.Expr:
        func = node.func
        if not isinstance(func, ast.Name):
            raise self.fail(func, f"{_DESCRIPTIONS.get(type(func), 'this construct')} is not allowed", fix=_ALLOWED)
        if func.id not in FUNCTIONS:
            hint = _HINTS.get(func.id, "")
            raise self.fail(
                func, "the function is not allowed" if func.id in _HINTS else "undefined function",
                fix=(hint + " " if hint else "") + "Allowed functions: " + ", ".join(FUNCTIONS) + ".",
            )
        if node.keywords:
            kw = node.keywords[0]
            raise self.fail(kw, "a keyword argument is not allowed", fix=f"{func.id} takes one argument.")
        if len(node.args) != 1:
            raise self.fail(node, f"{func.id} takes exactly one argument, got {len(node.args)}")
        arg = node.args[0]
        if isinstance(arg, ast.Starred):
            raise self.fail(arg, "a starred argument is not allowed")
        inner = self.convert(arg, depth + 1)
        return self._checked(node, FUNCTIONS[func.id](inner))

    def _checked(self, node: ast.AST, value: sympy.Expr) -> sympy.Expr:
        """Reject a result that is complex, infinite or does not fit a float, at the node that made it."""
        if value.has(sympy.zoo, sympy.oo, -sympy.oo, sympy.nan):
            raise self.fail(node, "the value is infinite or undefined", fix="Remove the division by zero or the singularity.")
        if value.has(sympy.I):
            raise self.fail(node, "the value is complex", fix="A reference must be real-valued.")
        if value.is_Number and not _fits_float(value):
            raise self.fail(node, "the number does not fit a float")
        return value


_ALLOWED = (
    "Allowed: numbers, t, pi, E, + - * / **, parentheses and the functions "
    + ", ".join(FUNCTIONS) + "."
)

_DESCRIPTIONS: dict[type, str] = {
    ast.Attribute: "attribute access",
    ast.Subscript: "a subscript",
    ast.Lambda: "a lambda",
    ast.ListComp: "a comprehension",
    ast.SetComp: "a comprehension",
    ast.DictComp: "a comprehension",
    ast.GeneratorExp: "a comprehension",
    ast.Compare: "a comparison",
    ast.BoolOp: "a boolean operator",
    ast.IfExp: "a conditional expression",
    ast.List: "a list",
    ast.Tuple: "a tuple",
    ast.Set: "a set",
    ast.Dict: "a dict",
    ast.JoinedStr: "an f-string",
    ast.NamedExpr: "an assignment expression",
    ast.Starred: "a starred expression",
    ast.Await: "await",
    ast.Yield: "yield",
    ast.YieldFrom: "yield",
    ast.Slice: "a slice",
}

_OPERATORS: dict[type, str] = {
    ast.Mod: "%", ast.FloorDiv: "//", ast.MatMult: "@", ast.BitXor: "^", ast.BitAnd: "&",
    ast.BitOr: "|", ast.LShift: "<<", ast.RShift: ">>",
}

_HINTS = {
    "Abs": "abs is not smooth; a reference needs 4 continuous derivatives.",
    "abs": "abs is not smooth; a reference needs 4 continuous derivatives.",
    "Piecewise": "A piecewise reference is not smooth; write one smooth closed form.",
    "Heaviside": "A step is not smooth; a reference needs 4 continuous derivatives.",
    "floor": "floor is not smooth; a reference needs 4 continuous derivatives.",
    "ceiling": "ceiling is not smooth; a reference needs 4 continuous derivatives.",
    "Mod": "Mod is not smooth; a reference needs 4 continuous derivatives.",
    "I": "A reference must be real-valued.",
    "j": "A reference must be real-valued.",
    "oo": "A reference must be finite.",
    "e": "Euler's number is E.",
    "Pi": "Write pi.",
    "ln": "The natural logarithm is log.",
    "arcsin": "Write asin.", "arccos": "Write acos.", "arctan": "Write atan.",
}


def parse_expression(text: str, *, name: str = "expression") -> sympy.Expr:
    """Parse a reference expression in ``t`` safely (never executed).

    Parameters
    ----------
    text : str
        The expression, e.g. ``"-10 + 2*sin(2*t)"``; see the module
        docstring for the grammar and the limits.
    name : str, optional
        How error messages name the expression (e.g. ``"reference.position[2]"``).

    Returns
    -------
    sympy.Expr
        The expression in the real symbol ``t``; it has passed
        :func:`check_expression`.

    Raises
    ------
    ExpressionError
        For a syntax error, any construct outside the grammar (the message
        gives the position and the offending token), a value that is
        complex, infinite or does not fit a float, or a limit exceeded.

    Examples
    --------
    >>> parse_expression("-10 + 2*sin(2*t)")
    2*sin(2*t) - 10
    >>> parse_expression("__import__('os')")
    Traceback (most recent call last):
    ...
    mpccert.errors.ExpressionError: expression: undefined function at column 1: '__import__' in "__import__('os')". Allowed functions: sin, cos, tan, exp, log, sqrt, sinh, cosh, tanh, asin, acos, atan.
    """
    if not isinstance(text, str):
        raise ExpressionError(f"{name} must be a string; got {type(text).__name__} {_preview(repr(text))}.")
    if len(text) > MAX_LENGTH:
        raise ExpressionError(
            f"{name} is {len(text)} characters long (the limit is {MAX_LENGTH}): {_preview(text)}. "
            "Simplify the expression."
        )
    if not text.strip():
        raise ExpressionError(f"{name} is empty; write an expression in t such as '0' or '2*sin(t)'.")
    depth = deepest = 0
    for i, ch in enumerate(text):
        if ch in "([{":
            depth += 1
            if depth > MAX_DEPTH and deepest <= MAX_DEPTH:
                raise ExpressionError(
                    f"{name}: nesting deeper than {MAX_DEPTH} levels (the limit) at column {i + 1}: "
                    f"{ch!r} in {_preview(text)}. Simplify the expression."
                )
            deepest = max(deepest, depth)
        elif ch in ")]}":
            depth -= 1
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        hint = " Multiplication must be explicit ('2*t', not '2t')." if exc.msg.startswith("invalid") else ""
        col = f" at column {exc.offset}" if exc.offset else ""
        raise ExpressionError(
            f"{name}: cannot parse {_preview(text)}: {exc.msg}{col}.{hint}"
        ) from exc
    except (ValueError, MemoryError, RecursionError) as exc:  # null bytes, pathological input
        raise ExpressionError(f"{name}: cannot parse {_preview(text)}: {exc}.") from None
    nodes = sum(1 for node in ast.walk(tree) if isinstance(node, (ast.expr, ast.keyword)))
    if nodes > MAX_NODES:
        raise ExpressionError(
            f"{name} has {nodes} syntax nodes (the limit is {MAX_NODES}): {_preview(text)}. "
            "Simplify the expression."
        )
    converter = _Converter(name, text.strip())
    expr = converter.convert(tree.body, 1)
    return check_expression(expr, name=name, source=text)


def check_expression(expr: Any, *, name: str = "expression", source: Any = None) -> sympy.Expr:
    """Check that a sympy expression uses only the expression language.

    The same whitelist as :func:`parse_expression`: the symbol ``t``,
    numbers that fit a float, ``pi``, ``E``, sums, products, powers and the
    functions of :data:`FUNCTIONS`.  Used for sympy expressions passed
    through the API, and on the result of parsing (sympy may rewrite, e.g.
    ``sqrt(t**2)`` into ``Abs(t)``, which is not smooth).

    Parameters
    ----------
    expr : sympy.Expr
    name : str, optional
        How error messages name the expression.
    source : object, optional
        What the user wrote (for the message); default ``expr``.

    Returns
    -------
    sympy.Expr
        ``expr`` unchanged.

    Raises
    ------
    ExpressionError
        For a node outside the whitelist (``Piecewise``, ``floor``, ``Abs``,
        ``Heaviside``, ``I``, an undefined function...), a number that is
        complex, infinite or does not fit a float, or an expression with more
        than ``4 * MAX_NODES`` nodes.  Symbols are not checked here (the
        caller names unknown symbols).
    """
    shown = _preview(str(source if source is not None else expr))
    if not isinstance(expr, sympy.Expr):
        raise ExpressionError(
            f"{name}: {shown} is a {type(expr).__name__}, not a real-valued expression in t."
        )
    size = expression_size(expr)
    if size > 4 * MAX_NODES:
        raise ExpressionError(
            f"{name} has {size} nodes (the limit is {4 * MAX_NODES}): {shown}. Simplify the expression."
        )
    stack = [expr]
    while stack:
        node = stack.pop()
        if node in (sympy.zoo, sympy.oo, -sympy.oo, sympy.nan) or isinstance(node, (sympy.core.numbers.Infinity, sympy.core.numbers.NegativeInfinity, sympy.core.numbers.NaN, sympy.core.numbers.ComplexInfinity)):
            raise ExpressionError(
                f"{name}: {shown} is not finite. Remove the division by zero or the infinity."
            )
        if node is sympy.I or isinstance(node, sympy.core.numbers.ImaginaryUnit):
            raise ExpressionError(f"{name}: {shown} is complex (contains I). A reference must be real-valued.")
        if isinstance(node, (sympy.Symbol, sympy.core.numbers.Pi, sympy.core.numbers.Exp1)):
            continue
        if isinstance(node, sympy.Number):
            if not _fits_float(node):
                raise ExpressionError(f"{name}: {shown} contains a number that does not fit a float.")
            continue
        if isinstance(node, (sympy.Add, sympy.Mul, sympy.Pow)) or isinstance(node, _SYMPY_FUNCTIONS):
            if isinstance(node, sympy.Pow) and node.exp.is_Number and abs(float(node.exp)) > MAX_EXPONENT:
                raise ExpressionError(
                    f"{name}: {shown} has the exponent {node.exp} (the limit is {MAX_EXPONENT} in absolute value)."
                )
            stack.extend(node.args)
            continue
        kind = type(node).__name__
        if isinstance(node, sympy.core.function.AppliedUndef):
            why = f"calls the undefined function {node.func}"
        else:
            why = f"uses {kind}, which is not allowed"
        hint = _HINTS.get(kind, "")
        raise ExpressionError(
            f"{name}: {shown} {why}. {hint + ' ' if hint else ''}"
            f"Allowed: numbers, t, pi, E, + - * / ** and {', '.join(FUNCTIONS)}."
        )
    return expr


def derivatives(expr: sympy.Expr, order: int, *, name: str = "expression") -> list[sympy.Expr]:
    """``[expr, d expr/dt, ..., d^order expr/dt^order]`` with a bounded cost.

    Parameters
    ----------
    expr : sympy.Expr
        An expression in :data:`TIME` (the real symbol ``t``).
    order : int
        Highest derivative, ``>= 0``.
    name : str, optional
        How error messages name the expression.

    Returns
    -------
    list of sympy.Expr
        ``order + 1`` expressions.

    Raises
    ------
    ExpressionError
        A derivative of order ``< order`` has more than
        :data:`MAX_DERIVATIVE_NODES` nodes (differentiating it again could
        take minutes); the message names the order and the size.

    Examples
    --------
    >>> derivatives(TIME**3, 2)
    [t**3, 3*t**2, 6*t]
    """
    out = [expr]
    sizes = [expression_size(expr)]
    for k in range(order):
        # the next derivative is predicted from the growth of the last step (a product of n
        # factors grows about n-fold per step), so the expensive step is never started
        predicted = sizes[-1] if k == 0 else sizes[-1] * sizes[-1] / max(sizes[-2], 1)
        if sizes[-1] > MAX_DERIVATIVE_NODES or predicted > MAX_DERIVATIVE_NODES:
            what = "the expression" if k == 0 else f"its derivative of order {k}"
            raise ExpressionError(
                f"{name}: {what} has {sizes[-1]} nodes and the next one would have about {int(predicted)} "
                f"(the limit is {MAX_DERIVATIVE_NODES} nodes), too large to differentiate up to order "
                f"{order}: {_preview(str(expr))}. Simplify the expression (fewer factors in a product, less nesting)."
            )
        out.append(sympy.diff(out[-1], TIME))
        sizes.append(expression_size(out[-1]))
    if sizes[-1] > MAX_DERIVATIVE_NODES:
        raise ExpressionError(
            f"{name}: its derivative of order {order} has {sizes[-1]} nodes (the limit is "
            f"{MAX_DERIVATIVE_NODES}): {_preview(str(expr))}. Simplify the expression."
        )
    return out
