"""The safe expression language of reference trajectories (mpccert.expressions)."""

from __future__ import annotations

import builtins
import math
import time

import numpy as np
import pytest
import sympy
from hypothesis import given, settings
from hypothesis import strategies as st

from mpccert import expressions as ex
from mpccert.errors import ExpressionError, MpcCertError
from mpccert.expressions import TIME as t
from mpccert.expressions import check_expression, derivatives, expression_size, parse_expression
from mpccert.reference import FlatReference

DRAG = (0.26, 0.28, 0.42)


# ------------------------------------------------------------------ what is accepted
@pytest.mark.parametrize(
    "text, expected",
    [
        ("2*cos(4*t)", 2 * sympy.cos(4 * t)),
        ("-10 + 2*sin(2*t)", -10 + 2 * sympy.sin(2 * t)),
        ("0.2*t", sympy.Float(0.2) * t),
        ("t**2/2", t**2 / 2),
        ("-(t)", -t),
        ("+t", t),
        ("1_000*t", 1000 * t),
        ("1e-3*t", sympy.Float(1e-3) * t),
        ("pi*E*t", sympy.pi * sympy.E * t),
        ("exp(-t**2)*tanh(t)", sympy.exp(-t**2) * sympy.tanh(t)),
        ("sqrt(1 + t**2)", sympy.sqrt(1 + t**2)),
        ("log(2 + t) - atan(t) + asin(t/10) + acos(t/10)",
         sympy.log(2 + t) - sympy.atan(t) + sympy.asin(t / 10) + sympy.acos(t / 10)),
        ("sinh(t) + cosh(t) + tan(t)", sympy.sinh(t) + sympy.cosh(t) + sympy.tan(t)),
        ("1/3", sympy.Rational(1, 3)),
        ("2**-3", sympy.Rational(1, 8)),
        ("t - t", sympy.Integer(0)),
        ("( t )", t),
    ],
)
def test_grammar_accepts(text, expected):
    assert sympy.simplify(parse_expression(text) - expected) == 0


_UNARY = {
    "sin": (math.sin, lambda x: x), "cos": (math.cos, lambda x: x), "atan": (math.atan, lambda x: x),
    "tanh": (math.tanh, lambda x: x), "exp": (math.exp, lambda x: f"sin({x})"),
    "sqrt": (math.sqrt, lambda x: f"(1 + ({x})**2)"), "log": (math.log, lambda x: f"(2 + cos({x}))"),
}


@st.composite
def expression_trees(draw, depth=0):
    """(text, python function of t) pairs from the grammar, evaluated independently with math."""
    if depth >= 4 or draw(st.integers(0, 2)) == 0:
        leaf = draw(st.sampled_from(["t", "2", "0.5", "pi", "E", "3e-1", "7"]))
        if leaf == "t":
            return leaf, lambda tt: tt
        value = {"pi": math.pi, "E": math.e}[leaf] if leaf in ("pi", "E") else float(leaf)
        return leaf, lambda tt, v=value: v
    kind = draw(st.sampled_from(["call", "+", "-", "*", "/", "**", "neg"]))
    a_text, a = draw(expression_trees(depth + 1))
    if kind == "call":
        name = draw(st.sampled_from(sorted(_UNARY)))
        fn, wrap = _UNARY[name]
        inner_text = wrap(a_text)
        if inner_text == a_text:
            return f"{name}({a_text})", lambda tt: fn(a(tt))
        if name == "exp":
            return f"exp(sin({a_text}))", lambda tt: math.exp(math.sin(a(tt)))
        if name == "sqrt":
            return f"sqrt(1 + ({a_text})**2)", lambda tt: math.sqrt(1 + a(tt) ** 2)
        return f"log(2 + cos({a_text}))", lambda tt: math.log(2 + math.cos(a(tt)))
    if kind == "neg":
        return f"-({a_text})", lambda tt: -a(tt)
    b_text, b = draw(expression_trees(depth + 1))
    if kind == "+":
        return f"({a_text}) + ({b_text})", lambda tt: a(tt) + b(tt)
    if kind == "-":
        return f"({a_text}) - ({b_text})", lambda tt: a(tt) - b(tt)
    if kind == "*":
        return f"({a_text})*({b_text})", lambda tt: a(tt) * b(tt)
    if kind == "/":
        return f"({a_text})/(2 + cos({b_text}))", lambda tt: a(tt) / (2 + math.cos(b(tt)))
    n = draw(st.integers(-3, 3))
    return f"({a_text})**{n}" if n >= 0 else f"(2 + sin({a_text}))**({n})", (
        (lambda tt: a(tt) ** n) if n >= 0 else (lambda tt: (2 + math.sin(a(tt))) ** n)
    )


@settings(max_examples=60)
@given(expression_trees())
def test_parsed_expression_has_the_value_of_the_text(tree):
    text, fn = tree
    expr = parse_expression(text)
    f = sympy.lambdify(t, expr, modules="math")
    for tt in (0.0, 0.3, 1.7, -2.2):
        want = fn(tt)
        got = float(f(tt))
        assert math.isclose(got, want, rel_tol=1e-9, abs_tol=1e-9), (text, tt, got, want)


# ------------------------------------------------------------------ what is rejected, where
@pytest.mark.parametrize(
    "text, column, token, why",
    [
        ("__import__('os').system('touch X') + 2*cos(4*t)", 1, "__import__('os').system", "attribute access"),
        ("exec('x = 1') + t", 1, "exec", "undefined function"),
        ("2*eval('1')", 3, "eval", "undefined function"),
        ("t + (lambda: 1)()", 6, "lambda: 1", "a lambda"),
        ("open('f', 'w').write('x')", 1, "open('f', 'w').write", "attribute access"),
        ("().__class__", 1, "().__class__", "attribute access"),
        ("t + [t][0]", 5, "[t][0]", "a subscript"),
        ("[x for x in (1,)]", 1, "[x for x in (1,)]", "a comprehension"),
        ("Piecewise((t, t < 1), (1, True))", 1, "Piecewise", "not allowed"),
        ("2*floor(t)", 3, "floor", "not allowed"),
        ("ceiling(t)", 1, "ceiling", "not allowed"),
        ("Mod(t, 1)", 1, "Mod", "not allowed"),
        ("t + Abs(t)", 5, "Abs", "not allowed"),
        ("Heaviside(t)", 1, "Heaviside", "not allowed"),
        ("0.2*t + I", 9, "I", "unknown symbol"),
        ("t + 1j", 5, "1j", "complex literal"),
        ("2*t + sqrt(-1)", 7, "sqrt(-1)", "complex"),
        ("log(-1)*t", 1, "log(-1)", "complex"),
        ("t + 'a'", 5, "'a'", "a string"),
        ("sin(x=t)", 5, "x=t", "keyword argument"),
        ("sin(t, t)", 1, "sin(t, t)", "exactly one argument"),
        ("t % 2", 3, "%", "operator is not allowed"),
        ("t // 2", 3, "//", "operator is not allowed"),
        ("t ^ 2", 3, "^", "operator is not allowed"),
        ("t > 0", 1, "t > 0", "a comparison"),
        ("t if t else 1", 1, "t if t else 1", "conditional"),
        ("t and 1", 1, "t and 1", "boolean"),
        ("not t", 1, "not", "unary operator"),
        ("~t", 1, "~", "unary operator"),
        ("True*t", 1, "True", "constant True"),
        ("t.real", 1, "t.real", "attribute access"),
        ("sin", 1, "sin", "must be called"),
        ("x*t", 1, "x", "unknown symbol"),
        ("f(t)", 1, "f", "undefined function"),
        ("1/0", 1, "1/0", "division by zero"),
        ("tan(pi/2)", 1, "tan(pi/2)", "infinite"),
        ("1e400*t", 1, "1e400", "does not fit a float"),
        ("1e-400*t", 1, "1e-400", "does not fit a float"),
        ("t**65", 4, "65", "exponent"),
        ("10**10**10", 5, "10**10", "exponent"),
        ("(t, t)", 1, "(t, t)", "a tuple"),
    ],
)
def test_forbidden_construct_is_rejected_with_position_and_token(text, column, token, why):
    with pytest.raises(ExpressionError) as info:
        parse_expression(text, name="reference.position[0]")
    msg = str(info.value)
    assert msg.startswith("reference.position[0]: "), msg
    assert why in msg, msg
    assert f"column {column}: {token!r}" in msg, msg


def test_syntax_errors_name_the_column():
    with pytest.raises(ExpressionError, match=r"cannot parse 'sin\(t'.*column 4"):
        parse_expression("sin(t")
    with pytest.raises(ExpressionError, match=r"explicit \('2\*t'"):
        parse_expression("2t")
    with pytest.raises(ExpressionError, match="empty"):
        parse_expression("  ")
    with pytest.raises(ExpressionError, match="null bytes"):
        parse_expression("t\x00")
    with pytest.raises(ExpressionError, match="must be a string"):
        parse_expression(5)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "text, match",
    [
        ("t+" * 1000 + "t", rf"2001 characters long \(the limit is {ex.MAX_LENGTH}\)"),
        ("sin(" * 30 + "t" + ")" * 30, rf"nesting deeper than {ex.MAX_DEPTH} levels.*column {4 * (ex.MAX_DEPTH + 1)}: .\(."),
        ("-" * 30 + "t", rf"nesting deeper than {ex.MAX_DEPTH}"),
        ("t" + "**t" * 30, rf"nesting deeper than {ex.MAX_DEPTH}"),
        ("+".join(["t*t"] * 150), rf"599 syntax nodes \(the limit is {ex.MAX_NODES}\)"),
        ("9" * 40 + "*t", rf"40 characters \(the limit is {ex.MAX_LITERAL_DIGITS}\)"),
        ("(2**64)**64", "does not fit a float"),
        ("1e308*10", "does not fit a float"),
    ],
)
def test_limits(text, match):
    t0 = time.perf_counter()
    with pytest.raises(ExpressionError, match=match) as info:
        parse_expression(text)
    assert time.perf_counter() - t0 < 2.0
    assert len(str(info.value)) < 700  # the expression is echoed truncated


def test_long_chains_are_one_level():
    # a sum or a product of many terms is not "deep": no recursion limit, no depth error
    expr = parse_expression("+".join(f"{k}*t" for k in range(100)))  # 399 syntax nodes
    assert sympy.simplify(expr - sum(range(100)) * t) == 0


def test_parser_never_evaluates(monkeypatch, tmp_path):
    # eval/exec and sympy's string parsers are never used: make them explode
    def boom(*args, **kwargs):
        raise AssertionError("evaluated!")

    monkeypatch.setattr(builtins, "eval", boom)
    monkeypatch.setattr(builtins, "exec", boom)
    monkeypatch.setattr(sympy, "sympify", boom)
    import sympy.parsing.sympy_parser as sp

    monkeypatch.setattr(sp, "parse_expr", boom)
    canary = tmp_path / "canary"
    assert parse_expression("2*cos(4*t) + sqrt(2)") == 2 * sympy.cos(4 * t) + sympy.sqrt(2)
    with pytest.raises(ExpressionError):
        parse_expression(f"__import__('os').system('touch {canary}') + 2*cos(4*t)")
    assert not canary.exists()


# ------------------------------------------------------------------ sympy expressions through the API
@pytest.mark.parametrize(
    "expr, match",
    [
        (sympy.Piecewise((t, t < 1), (2 * t - 1, True)), "Piecewise"),
        (sympy.floor(t), "floor"),
        (sympy.ceiling(t), "ceiling"),
        (sympy.Mod(t, 1), "Mod"),
        (sympy.Abs(t - 1), "Abs"),
        (sympy.Heaviside(t - 1), "Heaviside"),
        (sympy.sign(t), "sign"),
        (0.2 * t + sympy.I, "complex"),
        (t + sympy.sqrt(-1), "complex"),
        (sympy.Function("f")(t), "undefined function f"),
        (t + sympy.oo, "not finite"),
        (sympy.Integer(10) ** 400 * t, "does not fit a float"),
        (sympy.Derivative(sympy.sin(t), t, evaluate=False), "Derivative"),
        (sympy.Eq(t, 1), "not a real-valued expression"),
    ],
)
def test_check_expression_rejects(expr, match):
    with pytest.raises(ExpressionError, match=match):
        check_expression(expr, name="yaw")
    with pytest.raises(ExpressionError, match=match):
        FlatReference([expr, 0, -10], drag=DRAG)


def test_check_expression_accepts_the_whitelist():
    e = sympy.sin(t) * sympy.exp(-t) + sympy.sqrt(1 + t**2) - sympy.atan(t) / sympy.pi + sympy.E
    assert check_expression(e) is e
    ref = FlatReference([e, 0, -10], drag=DRAG)
    assert ref.position_expr[0] == e


def test_number_inputs():
    ref = FlatReference([0, 0.5, -10], 0, drag=DRAG)
    assert ref.position(0.0)[0].tolist() == [0.0, 0.5, -10.0]
    with pytest.raises(ExpressionError, match="not finite"):
        FlatReference([float("nan"), 0, -10], drag=DRAG)
    with pytest.raises(ExpressionError, match="does not fit a float"):
        FlatReference([10**400, 0, -10], drag=DRAG)
    with pytest.raises(ExpressionError, match="boolean"):
        FlatReference([True, 0, -10], drag=DRAG)


def test_sqrt_of_square_is_rejected_as_abs():
    # sympy rewrites sqrt(t**2) into Abs(t) for the real t: that is not smooth
    with pytest.raises(ExpressionError, match="Abs"):
        parse_expression("sqrt(t**2)")


# ------------------------------------------------------------------ bounded differentiation
def test_derivatives():
    assert derivatives(t**3, 2) == [t**3, 3 * t**2, 6 * t]
    assert expression_size(sympy.sin(t) + 1) == 4


def test_derivative_blow_up_is_stopped_quickly():
    text = "*".join(f"sin({k}*t)" for k in range(1, 31))
    t0 = time.perf_counter()
    with pytest.raises(ExpressionError, match=rf"the limit is {ex.MAX_DERIVATIVE_NODES} nodes"):
        FlatReference([text, "0", "-10"], drag=DRAG)
    assert time.perf_counter() - t0 < 20.0


def test_errors_are_mpccert_errors():
    with pytest.raises(MpcCertError):
        parse_expression("floor(t)")
    with pytest.raises(ValueError):
        parse_expression("floor(t)")


def test_paper_reference_unchanged():
    ref = FlatReference.paper()
    tt = np.linspace(0, 3, 7)
    np.testing.assert_allclose(ref.position(tt)[:, 0], 2 * np.cos(4 * tt), rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(ref.yaw(tt), 0.2 * tt, rtol=1e-14, atol=1e-14)
