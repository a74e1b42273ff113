"""Tests for the whitelisted expression parser :mod:`arftc.expressions`."""

from __future__ import annotations

import builtins
import dataclasses
import inspect
import math
import os
import re
from collections.abc import Iterator
from typing import Any

import casadi as ca
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import arftc.expressions as expressions
from arftc.expressions import (
    MAX_DEPTH,
    MAX_LENGTH,
    Binary,
    Call,
    Expression,
    ExpressionError,
    Num,
    Unary,
    Var,
    compile_expression,
    parse,
)

X, Y = 0.7, -1.3
ENV = {"x": X, "y": Y}


def _casadi_value(expr: Expression, env: dict[str, float]) -> float:
    """Evaluate ``expr.to_casadi`` numerically through a ``casadi.Function``."""
    names = sorted(env)
    symbols = [ca.SX.sym(name) for name in names]
    built = expr.to_casadi(dict(zip(names, symbols, strict=True)))
    if isinstance(built, float):
        return built
    function = ca.Function("f", symbols, [built])
    return float(function(*[env[name] for name in names]))


def _same(a: float, b: float, rel: float = 1e-12, abs_: float = 1e-300) -> bool:
    """Equality that treats NaN as equal to NaN and infinities exactly."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return math.isclose(a, b, rel_tol=rel, abs_tol=abs_)


# --------------------------------------------------------------------------------------------
# Valid expressions
# --------------------------------------------------------------------------------------------

VALID = [
    # numbers
    ("3", 3.0),
    ("1.5", 1.5),
    (".5", 0.5),
    ("5.", 5.0),
    ("1e-3", 1e-3),
    ("2.5E+4", 2.5e4),
    ("1E2", 100.0),
    ("007", 7.0),
    # precedence and associativity
    ("1 + 2 * 3", 7.0),
    ("(1 + 2) * 3", 9.0),
    ("1 - 2 - 3", -4.0),
    ("8 / 4 / 2", 1.0),
    ("2 * 3 / 4", 1.5),
    ("2 ^ 3 ^ 2", 512.0),
    ("2 ** 3 ** 2", 512.0),
    ("(2 ^ 3) ^ 2", 64.0),
    ("2^-1", 0.5),
    ("2^-1^2", 0.5),
    ("-2^2", -4.0),
    ("(-2)^2", 4.0),
    ("-y^2", -(Y**2)),
    ("- -y", Y),
    ("--y", Y),
    ("+y", Y),
    ("-+-y", Y),
    ("2*-3", -6.0),
    ("2--3", 5.0),
    ("2^2*3", 12.0),
    ("3*2^2", 12.0),
    ("-2*3^2+1", -17.0),
    ("x*y", X * Y),
    ("x2*y", 2.5 * Y),
    ("  x \t+\n y ", X + Y),
    # spec examples
    ("3*y^2 + 1.2*y - sin(y)", 3 * Y**2 + 1.2 * Y - math.sin(Y)),
    ("1 + abs(y*cos(y))", 1 + abs(Y * math.cos(Y))),
    ("0.5*sin(3*t)", 0.5 * math.sin(3 * 0.25)),
    # functions
    ("sin(y)", math.sin(Y)),
    ("cos(y)", math.cos(Y)),
    ("tan(y)", math.tan(Y)),
    ("asin(x)", math.asin(X)),
    ("acos(x)", math.acos(X)),
    ("atan(y)", math.atan(Y)),
    ("atan2(y, x)", math.atan2(Y, X)),
    ("sinh(y)", math.sinh(Y)),
    ("cosh(y)", math.cosh(Y)),
    ("tanh(y)", math.tanh(Y)),
    ("exp(y)", math.exp(Y)),
    ("log(x)", math.log(X)),
    ("sqrt(x)", math.sqrt(X)),
    ("abs(y)", abs(Y)),
    ("sign(y)", -1.0),
    ("sign(x)", 1.0),
    ("min(x, y)", Y),
    ("max(x, y)", X),
    ("pow(2, 10)", 1024.0),
    ("pow(x, y)", X**Y),
    ("floor(y)", -2.0),
    ("ceil(y)", -1.0),
    ("sin(cos(tanh(x)))", math.sin(math.cos(math.tanh(X)))),
    ("max(min(x, 0), -1)", 0.0),
    # constants
    ("pi", math.pi),
    ("e", math.e),
    ("2*pi", 2 * math.pi),
    ("e^2", math.e**2),
    ("2*e", 2 * math.e),
    ("1e1*e", 10 * math.e),
    # the limits themselves are accepted
    ("2^1000", 2.0**1000),
    ("y^-1000", Y**-1000),
    ("pow(0.5, 1000)", 0.5**1000),
]

VALID_ENV = {"x": X, "y": Y, "t": 0.25, "x2": 2.5}


@pytest.mark.parametrize(("text", "expected"), VALID)
def test_valid_expressions_evaluate(text: str, expected: float) -> None:
    expr = parse(text, VALID_ENV)
    assert math.isclose(expr.evaluate(VALID_ENV), expected, rel_tol=1e-12, abs_tol=1e-300)


@pytest.mark.parametrize(("text", "expected"), VALID)
def test_casadi_agrees_with_evaluate(text: str, expected: float) -> None:
    expr = parse(text, VALID_ENV)
    value = _casadi_value(expr, VALID_ENV)
    assert math.isclose(value, expr.evaluate(VALID_ENV), rel_tol=1e-12, abs_tol=1e-300)
    assert math.isclose(value, expected, rel_tol=1e-12, abs_tol=1e-300)


def test_tree_structure() -> None:
    assert parse("-y^2", ["y"]).tree == Unary("-", Binary("^", Var("y"), Num(2.0)))
    assert parse("2^3^2", []).tree == Binary("^", Num(2.0), Binary("^", Num(3.0), Num(2.0)))
    assert parse("1-2-3", []).tree == Binary("-", Binary("-", Num(1.0), Num(2.0)), Num(3.0))
    assert parse("atan2(y, pi)", ["y"]).tree == Call("atan2", (Var("y"), Num(math.pi)))
    assert parse("2**y", ["y"]).tree == parse("2^y", ["y"]).tree


def test_expression_object() -> None:
    expr = parse("x2*y + sin(t)", ["x2", "y", "t", "unused"])
    assert expr.variables == frozenset({"x2", "y", "t"})
    assert str(expr) == "x2*y + sin(t)"
    assert expr == parse("x2*y + sin(t)", ["x2", "y", "t"])
    assert hash(expr) == hash(parse("x2*y + sin(t)", ["x2", "y", "t"]))
    assert "tree" not in repr(expr)
    with pytest.raises(dataclasses.FrozenInstanceError):
        expr.text = "1"  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        expr.tree.left = Num(1.0)  # type: ignore[union-attr, misc]
    assert parse("pi*e", ["y"]).variables == frozenset()


def test_compile_expression_sx_and_mx() -> None:
    y = ca.SX.sym("y")
    built = compile_expression("3*y^2 + 1.2*y - sin(y)", {"y": y})
    assert isinstance(built, ca.SX)
    f = ca.Function("f", [y], [built])
    assert math.isclose(float(f(Y)), 3 * Y**2 + 1.2 * Y - math.sin(Y), rel_tol=1e-12)

    m = ca.MX.sym("m")
    built_mx = compile_expression("1 + abs(m*cos(m)) + max(m, 0) + floor(m)", {"m": m})
    assert isinstance(built_mx, ca.MX)
    g = ca.Function("g", [m], [built_mx])
    assert math.isclose(float(g(Y)), 1 + abs(Y * math.cos(Y)) + 0.0 - 2.0, rel_tol=1e-12)


def test_to_casadi_with_numbers_and_mixed_env() -> None:
    expr = parse("x*y + 2", ["x", "y"])
    assert isinstance(expr.to_casadi({"x": 2, "y": 3.0}), float)
    assert expr.to_casadi({"x": 2, "y": 3.0}) == 8.0
    y = ca.SX.sym("y")
    built = expr.to_casadi({"x": 2.0, "y": y, "extra": "ignored"})
    assert float(ca.Function("f", [y], [built])(3.0)) == 8.0
    assert isinstance(compile_expression("2*pi", {}), float)


def test_missing_or_bad_values() -> None:
    expr = parse("x + y", ["x", "y"])
    with pytest.raises(ExpressionError, match="no value"):
        expr.evaluate({"x": 1.0})
    with pytest.raises(ExpressionError, match="no value"):
        expr.to_casadi({"y": ca.SX.sym("y")})
    with pytest.raises(ExpressionError, match="real number"):
        expr.evaluate({"x": 1.0, "y": "2"})  # type: ignore[dict-item]
    with pytest.raises(ExpressionError, match="real number"):
        expr.evaluate({"x": 1.0, "y": ca.SX.sym("y")})  # type: ignore[dict-item]
    with pytest.raises(ExpressionError, match="casadi"):
        expr.to_casadi({"x": 1.0, "y": [1.0]})


def test_bad_variable_declarations() -> None:
    with pytest.raises(ExpressionError, match="reserved"):
        parse("sin", ["sin"])
    with pytest.raises(ExpressionError, match="reserved"):
        parse("e", ["e"])
    with pytest.raises(ExpressionError, match="invalid variable name"):
        parse("y", ["_y"])
    with pytest.raises(ExpressionError, match="invalid variable name"):
        parse("y", ["y.z"])
    with pytest.raises(TypeError):
        parse("y", "y")
    with pytest.raises(ExpressionError, match="string"):
        parse(3, ["y"])  # type: ignore[arg-type]


SPECIAL = [
    ("1/y", 0.0),
    ("-1/y", 0.0),
    ("log(y)", 0.0),
    ("log(y)", -1.0),
    ("sqrt(y)", -1.0),
    ("y^0.5", -1.0),
    ("y^x", -8.0),
    ("y^3", -2.0),
    ("y^-1", 0.0),
    ("sign(y)", 0.0),
    ("sign(y)", math.nan),
    ("min(y, 1)", math.nan),
    ("max(y, 1)", math.nan),
    ("floor(y)", math.inf),
    ("floor(y)", math.nan),
    ("ceil(y)", -0.5),
    ("exp(y)", 1000.0),
    ("sinh(y)", -1000.0),
    ("cosh(y)", 1000.0),
    ("asin(y)", 2.0),
    ("acos(y)", -2.0),
    ("sin(y)", math.inf),
    ("atan(y)", math.inf),
    ("pow(y, 401)", -10.0),
    ("y^400", 10.0),
]


@pytest.mark.parametrize(("text", "value"), SPECIAL)
def test_ieee_semantics_match_casadi(text: str, value: float) -> None:
    env = {"x": 1.0 / 3.0, "y": value}
    expr = parse(text, env)
    assert _same(expr.evaluate(env), _casadi_value(expr, env))


def test_ieee_semantics_values() -> None:
    assert parse("1/y", ["y"]).evaluate({"y": 0.0}) == math.inf
    assert parse("log(y)", ["y"]).evaluate({"y": 0.0}) == -math.inf
    assert math.isnan(parse("sqrt(y)", ["y"]).evaluate({"y": -1.0}))
    assert parse("exp(y)", ["y"]).evaluate({"y": 1e4}) == math.inf


def test_long_flat_expressions_do_not_recurse() -> None:
    text = "+".join(["y"] * 900)  # 1799 characters, left-deep tree of height 899
    expr = parse(text, ["y"])
    assert expr.evaluate({"y": 1.0}) == 900.0
    assert _casadi_value(expr, {"y": 1.0}) == 900.0


def test_depth_limit_boundaries() -> None:
    ok_parens = "(" * MAX_DEPTH + "y" + ")" * MAX_DEPTH
    assert parse(ok_parens, ["y"]).evaluate({"y": 2.0}) == 2.0
    assert parse("-" * MAX_DEPTH + "y", ["y"]).evaluate({"y": 2.0}) == 2.0
    assert parse("sin(" * MAX_DEPTH + "y" + ")" * MAX_DEPTH, ["y"]).variables == {"y"}
    for text in (
        "(" * (MAX_DEPTH + 1) + "y" + ")" * (MAX_DEPTH + 1),
        "-" * (MAX_DEPTH + 1) + "y",
        "sin(" * (MAX_DEPTH + 1) + "y" + ")" * (MAX_DEPTH + 1),
        "^".join(["y"] * (MAX_DEPTH + 2)),
        "-(" * 40 + "y" + ")" * 40,
    ):
        with pytest.raises(ExpressionError, match="too deep"):
            parse(text, ["y"])


def test_length_limit_boundary() -> None:
    text = "y" + "+1" * ((MAX_LENGTH - 1) // 2)
    assert len(text) <= MAX_LENGTH
    parse(text, ["y"])
    with pytest.raises(ExpressionError, match="too long"):
        parse(text + "+1", ["y"])


# --------------------------------------------------------------------------------------------
# Hostile input
# --------------------------------------------------------------------------------------------

HOSTILE: list[tuple[str, str | None]] = [
    ("__import__('os')", "dunder"),
    ('__import__("os").system("echo hi")', "dunder"),
    ("_", "underscore"),
    ("y.__class__", "attribute access"),
    ("os.system", "attribute access"),
    ("(y).real", "attribute access"),
    ("y .5", "attribute access"),
    ("lambda: 1", "not allowed"),
    ("lambda", "unknown identifier"),
    ("(lambda x: x)(1)", "not allowed"),
    ("[1,2]", "not allowed"),
    ("{1: 2}", "not allowed"),
    ("'abc'", "string"),
    ('"abc"', "string"),
    ("`y`", "string"),
    ("exec(1)", "not allowed"),
    ("eval(y)", "not allowed"),
    ("open(1)", "not allowed"),
    ("getattr(y, 1)", "not allowed"),
    ("compile(y)", "not allowed"),
    ("print(y)", "not allowed"),
    ("y(1)", "not a function"),
    ("pi(1)", "not a function"),
    ("9^9^9^9", "exponent"),
    ("9**9**9**9", "exponent"),
    ("2^100000", "exponent"),
    ("y^1001", "exponent"),
    ("y^-1001", "exponent"),
    ("pow(y, 5000)", "exponent"),
    ("y^(2*600)", "exponent"),
    ("10^400", "overflow"),
    ("pow(10, 400)", "overflow"),
    ("y^(1/0)", "not finite"),
    ("1e999", "not finite"),
    ("-1e400*y", "not finite"),
    ("1" * 400, "not finite"),
    ("(" * 10000 + "y" + ")" * 10000, "too long"),
    ("-" * 10000 + "y", "too long"),
    ("sin(" * 5000, "too long"),
    ("y+" * 2500 + "y", "too long"),
    ("(" * 900 + "y" + ")" * 900, "too deep"),
    ("-" * 1999 + "y", "too deep"),
    ("sin(" * 499, "too deep"),
    ("\uff53\uff49\uff4e(y)", "non-ASCII"),  # full-width 'sin'
    ("\u0455in(y)", "non-ASCII"),  # Cyrillic dze looks like 's'
    ("y\u200b+1", "non-ASCII"),  # zero-width space
    ("\uff11+y", "non-ASCII"),  # full-width digit one
    ("y\u00a0+1", "non-ASCII"),  # no-break space
    ("y;1", "not allowed"),
    ("y=1", "not allowed"),
    ("y==1", "not allowed"),
    ("y<1", "not allowed"),
    ("y if y else 1", "unexpected identifier"),
    ("y and 1", "unexpected identifier"),
    ("not y", "unknown identifier"),
    ("z", "unknown"),
    ("y + z", "unknown"),
    ("sin(y, y)", "wrong number of arguments"),
    ("atan2(y)", "wrong number of arguments"),
    ("min(y)", "wrong number of arguments"),
    ("sin()", "wrong number of arguments"),
    ("1, 2", "comma"),
    ("(y, 1)", "comma"),
    ("", "empty"),
    ("   ", "empty"),
    ("sin", "without arguments"),
    ("2y", "implicit multiplication"),
    ("2 y", "implicit multiplication"),
    ("y (1)", "not a function"),
    ("1e", "malformed number"),
    ("1e+", "malformed number"),
    ("1.2.3", "malformed number"),
    ("0x10", "implicit multiplication"),
    ("1_000", "implicit multiplication"),
    ("(y", "missing ')'"),
    ("sin(y", "missing ')'"),
    ("y)", "unmatched"),
    ("y +", "end of input"),
    ("* y", "unexpected operator"),
    ("y ^^ 2", "unexpected operator"),
    ("y *** 2", "unexpected operator"),
    ("y\\1", "not allowed"),
    ("y\x00", "not allowed"),
    ("y @ y", "not allowed"),
    ("y | 1", "not allowed"),
    ("~y", "not allowed"),
    ("y % 2", "not allowed"),
    ("y # comment", "not allowed"),
    ("$y", "not allowed"),
    ("y!", "not allowed"),
    ("y?", "not allowed"),
    ("y & 1", "not allowed"),
    ("Sin(y)", "not allowed"),
    ("PI", "unknown"),
    ("inf", "unknown"),
    ("nan", "unknown"),
    ("y" + "+1" * 2000, "too long"),
]


@pytest.mark.parametrize(("text", "reason"), HOSTILE, ids=[repr(t[:24]) for t, _ in HOSTILE])
def test_hostile_input_refused(text: str, reason: str | None) -> None:
    with pytest.raises(ExpressionError) as info:
        parse(text, ["y"])
    message = str(info.value)
    if reason is not None:
        assert reason.lower() in message.lower(), message


@pytest.mark.parametrize(
    ("text", "position"),
    [
        ("y + z", 4),
        ("y;1", 1),
        ("y\u200b+1", 1),
        ("os.system", 2),
        ("exec(1)", 0),
        ("y + __import__('os')", 4),
        ("(" * 65 + "y" + ")" * 65, 64),
    ],
)
def test_error_position(text: str, position: int) -> None:
    with pytest.raises(ExpressionError) as info:
        parse(text, ["y"])
    assert info.value.position == position
    assert f"position {position}" in str(info.value)


@pytest.fixture
def tripwires(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[str]]:
    """Record any use of code-executing builtins, imports of ``os`` or ``os.system``."""
    calls: list[str] = []
    real_import = builtins.__import__

    def recorder(name: str) -> Any:
        def record(*args: Any, **kwargs: Any) -> Any:
            calls.append(name)
            raise AssertionError(f"{name} was called")

        return record

    def watched_import(name: str, *args: Any, **kwargs: Any) -> Any:
        if name in ("os", "subprocess", "sys"):
            calls.append(f"import {name}")
        return real_import(name, *args, **kwargs)

    with monkeypatch.context() as patch:
        for name in ("eval", "exec", "compile", "open"):
            patch.setattr(builtins, name, recorder(name))
        patch.setattr(builtins, "__import__", watched_import)
        patch.setattr(os, "system", recorder("os.system"))
        yield calls


def test_hostile_input_executes_nothing(tripwires: list[str]) -> None:
    for text, _ in HOSTILE:
        try:
            parse(text, ["y"])
        except ExpressionError:
            pass
    assert tripwires == []


def test_module_uses_no_code_executing_parser() -> None:
    source = inspect.getsource(expressions)
    assert not re.search(r"\b(eval|exec|compile|literal_eval|sympify|__import__)\s*\(", source)
    assert not re.search(r"^\s*(import|from)\s+(ast|sympy|importlib)\b", source, re.MULTILINE)


@settings(max_examples=500, deadline=None)
@given(st.text())
def test_random_text_never_crashes(text: str) -> None:
    _parse_or_refuse(text)


_GRAMMAR_ALPHABET = list("xyz0123456789.eE+-*/^(), _") + ["sin", "atan2", "pi", "max", "**"]


@settings(max_examples=1000, deadline=None)
@given(st.lists(st.sampled_from(_GRAMMAR_ALPHABET), max_size=40).map("".join))
def test_random_grammar_soup_never_crashes(text: str) -> None:
    _parse_or_refuse(text)


def _parse_or_refuse(text: str) -> None:
    try:
        expr = parse(text, ["x", "y"])
    except ExpressionError:
        return
    assert isinstance(expr, Expression)
    assert isinstance(expr.evaluate(ENV), float)
    expr.to_casadi({"x": ca.SX.sym("x"), "y": ca.SX.sym("y")})


# --------------------------------------------------------------------------------------------
# Property-based: random trees, rendered to text, against a reference evaluator
# --------------------------------------------------------------------------------------------

# A generated tree is a tuple:
#   ("num", value, literal) | ("var", name) | ("neg", t) | ("bin", op, t, t)
#   | ("div", t, t)  meaning  t / (1 + t^2)  | ("pow", t, k) | ("call", name, t)

_CALLS = ["sin", "cos", "tanh", "exp", "atan", "abs"]


def _literal(text: str) -> tuple[str, float, str]:
    return ("num", float(text), text)


_numbers = st.one_of(
    st.integers(0, 50).map(lambda i: _literal(str(i))),
    st.floats(0, 100, allow_nan=False, allow_infinity=False).map(lambda v: _literal(repr(abs(v)))),
    st.floats(1e-6, 1e3).map(lambda v: _literal(f"{v:.4e}")),
    st.floats(1e-6, 1e3).map(lambda v: _literal(f"{v:.3E}".replace("E+0", "E+"))),
)
_leaves = st.one_of(_numbers, st.sampled_from(["x", "y"]).map(lambda n: ("var", n)))


def _extend(children: st.SearchStrategy[tuple]) -> st.SearchStrategy[tuple]:
    return st.one_of(
        st.tuples(st.just("neg"), children),
        st.tuples(st.just("bin"), st.sampled_from(["+", "-", "*"]), children, children),
        st.tuples(st.just("div"), children, children),
        st.tuples(st.just("pow"), children, st.integers(0, 3)),
        st.tuples(st.just("call"), st.sampled_from(_CALLS), children),
    )


_trees = st.recursive(_leaves, _extend, max_leaves=16)


def _height(tree: tuple) -> int:
    return 1 + max((_height(child) for child in _children(tree)), default=0)


_PREC = {"+": 1, "-": 1, "*": 2, "/": 2}


def _render(tree: tuple, minimal: bool, power: str, space: str) -> tuple[str, int]:
    """Render a tree to text; returns the text and its precedence (5 = atom)."""

    def wrap(text: str, prec: int, needed: bool) -> str:
        return f"({text})" if needed or (not minimal and prec < 5) else text

    kind = tree[0]
    if kind == "num":
        return tree[2], 5
    if kind == "var":
        return tree[1], 5
    if kind == "neg":
        text, prec = _render(tree[1], minimal, power, space)
        return "-" + wrap(text, prec, prec < 3), 3
    if kind == "bin":
        op = tree[1]
        p = _PREC[op]
        left, lp = _render(tree[2], minimal, power, space)
        right, rp = _render(tree[3], minimal, power, space)
        text = f"{wrap(left, lp, lp < p)}{space}{op}{space}{wrap(right, rp, rp <= p)}"
        return text, p
    if kind == "div":
        num, np_ = _render(tree[1], minimal, power, space)
        den, dp = _render(tree[2], minimal, power, space)
        denominator = f"(1{space}+{space}{wrap(den, dp, dp <= 4)}{power}2)"
        return f"{wrap(num, np_, np_ < 2)}{space}/{space}{denominator}", 2
    if kind == "pow":
        base, bp = _render(tree[1], minimal, power, space)
        return f"{wrap(base, bp, bp <= 4)}{power}{tree[2]}", 4
    arg, _ = _render(tree[2], minimal, power, space)
    return f"{tree[1]}({arg})", 5


def _ref_exp(v: float) -> float:
    try:
        return math.exp(v)
    except OverflowError:
        return math.inf


def _ref_pow(a: float, k: int) -> float:
    if k == 0:
        return 1.0  # C pow: x^0 == 1 even for nan and inf
    try:
        return math.pow(a, k)
    except OverflowError:
        return -math.inf if a < 0 and k % 2 == 1 else math.inf


def _ref_sin_cos(fn: Any, v: float) -> float:
    return math.nan if math.isinf(v) else fn(v)


_REF_CALLS = {
    "sin": lambda v: _ref_sin_cos(math.sin, v),
    "cos": lambda v: _ref_sin_cos(math.cos, v),
    "tanh": math.tanh,
    "exp": _ref_exp,
    "atan": math.atan,
    "abs": abs,
}


def _reference(tree: tuple, env: dict[str, float], scale: list[float]) -> float:
    """Evaluate a generated tree directly.

    ``scale[0]`` collects the largest finite magnitude seen, ``scale[1]`` is set to 1
    when any intermediate value is infinite or NaN.
    """
    kind = tree[0]
    if kind == "num":
        value = tree[1]
    elif kind == "var":
        value = env[tree[1]]
    elif kind == "neg":
        value = -_reference(tree[1], env, scale)
    elif kind == "bin":
        a = _reference(tree[2], env, scale)
        b = _reference(tree[3], env, scale)
        value = {"+": a + b, "-": a - b, "*": a * b}[tree[1]]
    elif kind == "div":
        a = _reference(tree[1], env, scale)
        d = _reference(tree[2], env, scale)
        value = a / (1.0 + _ref_pow(d, 2))
    elif kind == "pow":
        value = _ref_pow(_reference(tree[1], env, scale), tree[2])
    else:
        value = _REF_CALLS[tree[1]](_reference(tree[2], env, scale))
    if math.isfinite(value):
        scale[0] = max(scale[0], abs(value))
    else:
        scale[1] = 1.0
    return value


def _children(tree: tuple) -> list[tuple]:
    kind = tree[0]
    if kind in ("num", "var"):
        return []
    if kind == "bin":
        return [tree[2], tree[3]]
    if kind == "div":
        return [tree[1], tree[2]]
    if kind == "call":
        return [tree[2]]
    return [tree[1]]  # neg, pow


def _uses_variables(tree: tuple) -> bool:
    return tree[0] == "var" or any(_uses_variables(child) for child in _children(tree))


def _has_overflowing_constant_power(tree: tuple) -> bool:
    """Whether the parser must refuse the tree: a variable-free power that overflows."""
    powers = {"pow": (1, lambda t: t[2]), "div": (2, lambda t: 2)}
    if tree[0] in powers:
        index, exponent = powers[tree[0]]
        base = tree[index]
        if not _uses_variables(base):
            value = _reference(base, {}, [1.0, 0.0])
            if math.isfinite(value) and not math.isfinite(_ref_pow(value, exponent(tree))):
                return True
    return any(_has_overflowing_constant_power(child) for child in _children(tree))


@settings(max_examples=400, deadline=None)
@given(
    tree=_trees,
    minimal=st.booleans(),
    power=st.sampled_from(["^", "**"]),
    space=st.sampled_from(["", " "]),
    x=st.floats(-3, 3),
    y=st.floats(-3, 3),
)
def test_random_trees_match_reference(
    tree: tuple, minimal: bool, power: str, space: str, x: float, y: float
) -> None:
    assume(_height(tree) <= 18)
    text, _ = _render(tree, minimal, power, space)
    env = {"x": x, "y": y}
    scale = [1.0, 0.0]
    expected = _reference(tree, env, scale)

    if _has_overflowing_constant_power(tree):
        with pytest.raises(ExpressionError, match="overflows"):
            parse(text, ["x", "y"])
        return
    expr = parse(text, ["x", "y"])
    got = expr.evaluate(env)
    assert _same(got, expected, rel=1e-9, abs_=1e-12 * scale[0]), (text, got, expected)

    # The CasADi path simplifies e.g. ``a*0`` symbolically, so compare it where every
    # intermediate value stays finite and moderate.
    if not scale[1] and scale[0] < 1e8:
        via_casadi = _casadi_value(expr, env)
        assert math.isclose(via_casadi, expected, rel_tol=1e-7, abs_tol=1e-9 * scale[0]), (
            text,
            via_casadi,
            expected,
        )


@settings(max_examples=200, deadline=None)
@given(tree=_trees, power=st.sampled_from(["^", "**"]))
def test_minimal_and_full_parentheses_give_the_same_tree(tree: tuple, power: str) -> None:
    assume(_height(tree) <= 18)
    assume(not _has_overflowing_constant_power(tree))
    minimal, _ = _render(tree, True, power, " ")
    full, _ = _render(tree, False, "^", "")
    assert parse(minimal, ["x", "y"]).tree == parse(full, ["x", "y"]).tree
