"""Safe parsing of math expressions from configuration files.

Scenario files contain formulas such as ``3*y^2 + 1.2*y - sin(y)`` or
``0.5*sin(3*t)``. This module turns such text into CasADi expressions with a
small, whitelisted grammar. Nothing is ever handed to ``eval``, ``exec``,
``compile`` or any other code-executing parser: the text is split into tokens by
hand and read by a recursive-descent parser with a bounded nesting depth, giving
an immutable syntax tree (:class:`Num`, :class:`Var`, :class:`Unary`,
:class:`Binary`, :class:`Call`). The tree is then walked iteratively, either
with CasADi operations (:meth:`Expression.to_casadi`) or with plain floats and
the :mod:`math` module (:meth:`Expression.evaluate`).

Grammar (``^`` and ``**`` are synonyms)::

    expr    := product (('+' | '-') product)*
    product := unary (('*' | '/') unary)*
    unary   := ('+' | '-') unary | power
    power   := primary ('^' unary)?          # right-associative
    primary := NUMBER | NAME | NAME '(' expr (',' expr)* ')' | '(' expr ')'

so ``-y^2`` is ``-(y^2)``, ``2^3^2`` is ``2^9`` and ``2^-1`` is ``0.5``.
Numbers are decimal (``3``, ``1.5``, ``.5``, ``1e-3``, ``2.5E+4``) and are read
as floats. Names are ASCII letters, digits and underscores starting with a
letter. The only constants are ``pi`` and ``e``; the only functions are those in
:data:`FUNCTIONS`. Everything else is refused with an :class:`ExpressionError`
whose message says what is wrong and at which character position (0-based).

Examples
--------
>>> import casadi as ca
>>> y = ca.SX.sym("y")
>>> expr = parse("3*y^2 + 1.2*y - sin(y)", ["y"])
>>> sorted(expr.variables)
['y']
>>> expr.evaluate({"y": 0.0})
0.0
>>> compile_expression("1 + abs(y*cos(y))", {"y": y})
SX((1+fabs((y*cos(y)))))
"""

from __future__ import annotations

import math
import numbers
import operator
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, TypeAlias

import casadi as ca

__all__ = [
    "CONSTANTS",
    "FUNCTIONS",
    "MAX_DEPTH",
    "MAX_EXPONENT",
    "MAX_LENGTH",
    "Binary",
    "Call",
    "Expression",
    "ExpressionError",
    "Node",
    "Num",
    "Unary",
    "Var",
    "compile_expression",
    "parse",
]

MAX_LENGTH = 2000
"""Longest accepted expression text, in characters."""

MAX_DEPTH = 64
"""Deepest accepted nesting of parentheses, calls, unary signs and powers."""

MAX_EXPONENT = 1000.0
"""Largest accepted absolute value of a constant exponent."""

CONSTANTS: Mapping[str, float] = {"pi": math.pi, "e": math.e}
"""Named constants that may appear in an expression."""


class ExpressionError(ValueError):
    """An expression text that is refused, or cannot be evaluated.

    Parameters
    ----------
    message : str
        Human-readable reason, including the character position when known.
    position : int or None, optional
        0-based index into the expression text where the problem was found.

    Attributes
    ----------
    position : int or None
        0-based index into the expression text where the problem was found.
    """

    def __init__(self, message: str, position: int | None = None) -> None:
        super().__init__(message)
        self.position = position


def _fail(what: str, position: int, hint: str = "") -> ExpressionError:
    """Build an :class:`ExpressionError` that names the position."""
    message = f"{what} at position {position}"
    if hint:
        message = f"{message}: {hint}"
    return ExpressionError(message, position)


# --------------------------------------------------------------------------------------------
# Syntax tree
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Num:
    """A numeric literal or named constant.

    Parameters
    ----------
    value : float
        The finite value.
    pos : int
        0-based position in the source text (ignored by ``==``).
    """

    value: float
    pos: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class Var:
    """A reference to a caller-supplied variable.

    Parameters
    ----------
    name : str
        Variable name.
    pos : int
        0-based position in the source text (ignored by ``==``).
    """

    name: str
    pos: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class Unary:
    """A unary sign, ``-operand`` or ``+operand``.

    Parameters
    ----------
    op : {'-', '+'}
        The sign.
    operand : Node
        The operand.
    pos : int
        0-based position in the source text (ignored by ``==``).
    """

    op: str
    operand: Node
    pos: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class Binary:
    """A binary operation.

    Parameters
    ----------
    op : {'+', '-', '*', '/', '^'}
        The operator (``**`` in the text is stored as ``'^'``).
    left, right : Node
        The operands.
    pos : int
        0-based position of the operator in the source text (ignored by ``==``).
    """

    op: str
    left: Node
    right: Node
    pos: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class Call:
    """A call of a whitelisted function.

    Parameters
    ----------
    name : str
        Function name, a key of :data:`FUNCTIONS`.
    args : tuple of Node
        The arguments.
    pos : int
        0-based position of the function name in the source text (ignored by ``==``).
    """

    name: str
    args: tuple[Node, ...]
    pos: int = field(default=0, compare=False)


Node: TypeAlias = Num | Var | Unary | Binary | Call
"""Any syntax-tree node."""


# --------------------------------------------------------------------------------------------
# Float semantics (IEEE-like, matching what CasADi computes numerically)
# --------------------------------------------------------------------------------------------


def _is_odd_integer(x: float) -> bool:
    return math.isfinite(x) and x.is_integer() and math.fmod(x, 2.0) != 0.0


def _f_div(a: float, b: float) -> float:
    try:
        return a / b
    except ZeroDivisionError:
        if a == 0.0 or math.isnan(a):
            return math.nan
        return math.copysign(math.inf, a) * math.copysign(1.0, b)


def _f_pow(a: float, b: float) -> float:
    try:
        return math.pow(a, b)
    except OverflowError:
        return -math.inf if a < 0.0 and _is_odd_integer(b) else math.inf
    except ValueError:
        if a == 0.0:  # zero to a negative power
            return math.copysign(math.inf, a) if _is_odd_integer(b) else math.inf
        return math.nan  # negative base, non-integer exponent


def _domain(fn: Callable[[float], float]) -> Callable[[float], float]:
    """Wrap a :mod:`math` function so that a domain error gives NaN."""

    def wrapped(x: float) -> float:
        try:
            return fn(x)
        except ValueError:
            return math.nan

    wrapped.__name__ = fn.__name__
    return wrapped


def _f_exp(x: float) -> float:
    try:
        return math.exp(x)
    except OverflowError:
        return math.inf


def _f_sinh(x: float) -> float:
    try:
        return math.sinh(x)
    except OverflowError:
        return math.copysign(math.inf, x)


def _f_cosh(x: float) -> float:
    try:
        return math.cosh(x)
    except OverflowError:
        return math.inf


def _f_log(x: float) -> float:
    if x == 0.0:
        return -math.inf
    if x < 0.0:
        return math.nan
    return math.log(x)


def _f_sqrt(x: float) -> float:
    return math.nan if x < 0.0 else math.sqrt(x)


def _f_sign(x: float) -> float:
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x  # +0.0, -0.0 or nan


def _f_fmin(a: float, b: float) -> float:
    if math.isnan(a):
        return b
    if math.isnan(b):
        return a
    return a if a <= b else b


def _f_fmax(a: float, b: float) -> float:
    if math.isnan(a):
        return b
    if math.isnan(b):
        return a
    return a if a >= b else b


def _f_floor(x: float) -> float:
    if not math.isfinite(x) or x == 0.0:
        return x
    return float(math.floor(x))


def _f_ceil(x: float) -> float:
    if not math.isfinite(x) or x == 0.0:
        return x
    result = float(math.ceil(x))
    return math.copysign(0.0, x) if result == 0.0 else result


@dataclass(frozen=True, slots=True)
class _Function:
    arity: int
    as_float: Callable[..., float]
    as_casadi: Callable[..., Any]


_FUNCTIONS: dict[str, _Function] = {
    "sin": _Function(1, _domain(math.sin), ca.sin),
    "cos": _Function(1, _domain(math.cos), ca.cos),
    "tan": _Function(1, _domain(math.tan), ca.tan),
    "asin": _Function(1, _domain(math.asin), ca.asin),
    "acos": _Function(1, _domain(math.acos), ca.acos),
    "atan": _Function(1, math.atan, ca.atan),
    "atan2": _Function(2, math.atan2, ca.atan2),
    "sinh": _Function(1, _f_sinh, ca.sinh),
    "cosh": _Function(1, _f_cosh, ca.cosh),
    "tanh": _Function(1, math.tanh, ca.tanh),
    "exp": _Function(1, _f_exp, ca.exp),
    "log": _Function(1, _f_log, ca.log),
    "sqrt": _Function(1, _f_sqrt, ca.sqrt),
    "abs": _Function(1, math.fabs, ca.fabs),
    "sign": _Function(1, _f_sign, ca.sign),
    "min": _Function(2, _f_fmin, ca.fmin),
    "max": _Function(2, _f_fmax, ca.fmax),
    "pow": _Function(2, _f_pow, ca.power),
    "floor": _Function(1, _f_floor, ca.floor),
    "ceil": _Function(1, _f_ceil, ca.ceil),
}

FUNCTIONS: Mapping[str, int] = {name: spec.arity for name, spec in _FUNCTIONS.items()}
"""Whitelisted function names and the number of arguments each takes."""

_FLOAT_UNARY: dict[str, Callable[[float], float]] = {"-": operator.neg, "+": operator.pos}
_FLOAT_BINARY: dict[str, Callable[[float, float], float]] = {
    "+": operator.add,
    "-": operator.sub,
    "*": operator.mul,
    "/": _f_div,
    "^": _f_pow,
}
_CASADI_UNARY: dict[str, Callable[[Any], Any]] = {"-": operator.neg, "+": lambda a: a}
_CASADI_BINARY: dict[str, Callable[[Any, Any], Any]] = {
    "+": operator.add,
    "-": operator.sub,
    "*": operator.mul,
    "/": operator.truediv,
    "^": ca.power,
}

_RESERVED = frozenset(_FUNCTIONS) | frozenset(CONSTANTS)


# --------------------------------------------------------------------------------------------
# Tokenizer
# --------------------------------------------------------------------------------------------

_DIGITS = frozenset("0123456789")
_LETTERS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ")
_NAME_CHARS = _LETTERS | _DIGITS | {"_"}
_WHITESPACE = frozenset(" \t\r\n")
_QUOTES = frozenset("'\"`")


@dataclass(frozen=True, slots=True)
class _Token:
    kind: str  # 'num', 'name', 'op', '(', ')', ',', 'end'
    text: str
    pos: int
    value: float = 0.0


def _describe(token: _Token) -> str:
    if token.kind == "end":
        return "end of input"
    if token.kind == "num":
        return f"number {token.text!r}"
    if token.kind == "name":
        return f"identifier {token.text!r}"
    if token.kind == "op":
        return f"operator {token.text!r}"
    return repr(token.text)


def _is_valid_name(name: str) -> bool:
    return bool(name) and name[0] in _LETTERS and all(ch in _NAME_CHARS for ch in name)


def _tokenize(text: str) -> list[_Token]:
    """Split checked ASCII ``text`` into tokens, refusing anything outside the grammar."""
    tokens: list[_Token] = []
    n = len(text)
    i = 0
    while i < n:
        ch = text[i]
        if ch in _WHITESPACE:
            i += 1
        elif ch in _DIGITS or (ch == "." and i + 1 < n and text[i + 1] in _DIGITS):
            if ch == "." and tokens and tokens[-1].kind in ("name", ")"):
                raise _fail("attribute access ('.') is not allowed", i)
            tokens.append(_scan_number(text, i))
            i += len(tokens[-1].text)
        elif ch in _LETTERS or ch == "_":
            j = i
            while j < n and text[j] in _NAME_CHARS:
                j += 1
            name = text[i:j]
            if name.startswith("_"):
                raise _fail(
                    f"name {name!r} is not allowed",
                    i,
                    "names starting with an underscore (dunder/private names) are refused",
                )
            tokens.append(_Token("name", name, i))
            i = j
        elif ch == "*":
            if i + 1 < n and text[i + 1] == "*":
                tokens.append(_Token("op", "^", i))
                i += 2
            else:
                tokens.append(_Token("op", "*", i))
                i += 1
        elif ch in "+-/^":
            tokens.append(_Token("op", ch, i))
            i += 1
        elif ch in "(),":
            tokens.append(_Token(ch, ch, i))
            i += 1
        elif ch == ".":
            if tokens and tokens[-1].kind in ("name", ")"):
                raise _fail("attribute access ('.') is not allowed", i)
            raise _fail("character '.' is not allowed", i, "it must be part of a number")
        elif ch in _QUOTES:
            raise _fail(f"quote character {ch!r} is not allowed", i, "strings are not allowed")
        else:
            raise _fail(f"character {ch!r} is not allowed", i)
    tokens.append(_Token("end", "", n))
    return tokens


def _scan_number(text: str, start: int) -> _Token:
    """Read a decimal number starting at ``start`` (a digit, or '.' then a digit)."""
    n = len(text)
    j = start
    while j < n and text[j] in _DIGITS:
        j += 1
    if j < n and text[j] == ".":
        j += 1
        while j < n and text[j] in _DIGITS:
            j += 1
    if j < n and text[j] in "eE":
        k = j + 1
        if k < n and text[k] in "+-":
            k += 1
        if k >= n or text[k] not in _DIGITS:
            raise _fail(
                f"malformed number {text[start : k + 1]!r}", start, "exponent has no digits"
            )
        while k < n and text[k] in _DIGITS:
            k += 1
        j = k
    literal = text[start:j]
    if j < n and text[j] == ".":
        raise _fail(f"malformed number {text[start : j + 1]!r}", start, "too many '.'")
    if j < n and text[j] in _NAME_CHARS:
        raise _fail(
            f"unexpected character {text[j]!r} after number {literal!r}",
            j,
            "a number must be followed by an operator (implicit multiplication is not supported)",
        )
    value = float(literal)  # literal is digits, '.', 'e'/'E' and a sign only
    if not math.isfinite(value):
        raise _fail(f"number {literal!r} is not finite", start)
    return _Token("num", literal, start, value)


# --------------------------------------------------------------------------------------------
# Parser
# --------------------------------------------------------------------------------------------

_Parsed: TypeAlias = tuple[Node, float | None]
"""A parsed subtree and its value if it contains no variables."""


class _Parser:
    """Recursive-descent parser; every recursion into a nested construct checks the depth."""

    def __init__(self, tokens: list[_Token], allowed: frozenset[str]) -> None:
        self._tokens = tokens
        self._index = 0
        self._allowed = allowed
        self.used: set[str] = set()

    def _peek(self) -> _Token:
        return self._tokens[self._index]

    def _next(self) -> _Token:
        token = self._tokens[self._index]
        if token.kind != "end":
            self._index += 1
        return token

    @staticmethod
    def _enter(depth: int, token: _Token) -> int:
        depth += 1
        if depth > MAX_DEPTH:
            raise _fail(
                f"expression is nested too deep ({_describe(token)})",
                token.pos,
                f"at most {MAX_DEPTH} levels of parentheses, calls, signs and powers",
            )
        return depth

    def parse(self) -> Node:
        node, _ = self._sum(0)
        token = self._peek()
        if token.kind != "end":
            raise self._trailing(token, "expected an operator or the end of the expression")
        return node

    def _trailing(self, token: _Token, expected: str) -> ExpressionError:
        """Error for a token found where an operator (or closing token) was expected."""
        if token.kind == ",":
            return _fail(
                "',' is not allowed here",
                token.pos,
                "commas are only allowed between the arguments of a function call",
            )
        if token.kind == ")":
            return _fail("unmatched ')'", token.pos)
        hint = expected
        if token.kind in ("num", "name", "("):
            hint += " (implicit multiplication is not supported)"
        return _fail(f"unexpected {_describe(token)}", token.pos, hint)

    def _sum(self, depth: int) -> _Parsed:
        left, lval = self._product(depth)
        while (token := self._peek()).kind == "op" and token.text in "+-":
            self._next()
            right, rval = self._product(depth)
            left = Binary(token.text, left, right, token.pos)
            lval = _fold_binary(token.text, lval, rval)
        return left, lval

    def _product(self, depth: int) -> _Parsed:
        left, lval = self._unary(depth)
        while (token := self._peek()).kind == "op" and token.text in "*/":
            self._next()
            right, rval = self._unary(depth)
            left = Binary(token.text, left, right, token.pos)
            lval = _fold_binary(token.text, lval, rval)
        return left, lval

    def _unary(self, depth: int) -> _Parsed:
        token = self._peek()
        if token.kind == "op" and token.text in "+-":
            inner = self._enter(depth, token)
            self._next()
            operand, val = self._unary(inner)
            folded = None if val is None else _FLOAT_UNARY[token.text](val)
            return Unary(token.text, operand, token.pos), folded
        return self._power(depth)

    def _power(self, depth: int) -> _Parsed:
        base, bval = self._primary(depth)
        token = self._peek()
        if token.kind == "op" and token.text == "^":
            inner = self._enter(depth, token)
            self._next()
            exponent, eval_ = self._unary(inner)  # right-associative; allows 2^-1
            _check_power(bval, eval_, token.pos)
            return Binary("^", base, exponent, token.pos), _fold_binary("^", bval, eval_)
        return base, bval

    def _primary(self, depth: int) -> _Parsed:
        token = self._next()
        if token.kind == "num":
            return Num(token.value, token.pos), token.value
        if token.kind == "(":
            inner = self._enter(depth, token)
            node, val = self._sum(inner)
            closing = self._peek()
            if closing.kind != ")":
                if closing.kind == "end":
                    raise _fail(
                        "unexpected end of input",
                        closing.pos,
                        f"missing ')' for the '(' at position {token.pos}",
                    )
                raise self._trailing(closing, "expected an operator or ')'")
            self._next()
            return node, val
        if token.kind == "name":
            if self._peek().kind == "(":
                return self._call(token, depth)
            return self._name(token)
        if token.kind == ",":
            raise self._trailing(token, "")
        if token.kind == "end":
            raise _fail(
                "unexpected end of input",
                token.pos,
                "expected a number, variable, function call or '('",
            )
        raise _fail(
            f"unexpected {_describe(token)}",
            token.pos,
            "expected a number, variable, function call or '('",
        )

    def _name(self, token: _Token) -> _Parsed:
        name = token.text
        if name in self._allowed:
            self.used.add(name)
            return Var(name, token.pos), None
        if name in CONSTANTS:
            return Num(CONSTANTS[name], token.pos), CONSTANTS[name]
        if name in _FUNCTIONS:
            raise _fail(
                f"function {name!r} used without arguments",
                token.pos,
                f"write {name}(...)",
            )
        raise _fail(f"unknown identifier {name!r}", token.pos, self._known_names())

    def _known_names(self) -> str:
        variables = ", ".join(sorted(self._allowed)) or "none"
        constants = ", ".join(sorted(CONSTANTS))
        return f"allowed variables are {variables}; constants are {constants}"

    def _call(self, token: _Token, depth: int) -> _Parsed:
        name = token.text
        spec = _FUNCTIONS.get(name)
        if spec is None:
            if name in self._allowed or name in CONSTANTS:
                what = f"{name!r} is not a function; calling it is not allowed"
            else:
                what = f"call to {name!r} is not allowed"
            raise _fail(what, token.pos, "allowed functions are " + ", ".join(sorted(_FUNCTIONS)))
        opening = self._next()
        inner = self._enter(depth, opening)
        args: list[Node] = []
        values: list[float | None] = []
        if self._peek().kind == ")":
            self._next()
        else:
            while True:
                arg, val = self._sum(inner)
                args.append(arg)
                values.append(val)
                sep = self._next()
                if sep.kind == ")":
                    break
                if sep.kind == ",":
                    continue
                if sep.kind == "end":
                    raise _fail(
                        "unexpected end of input",
                        sep.pos,
                        f"missing ')' for the call of {name!r} at position {token.pos}",
                    )
                raise self._trailing(sep, "expected an operator, ',' or ')'")
        if len(args) != spec.arity:
            expected = f"{spec.arity} argument" + ("s" if spec.arity != 1 else "")
            raise _fail(
                f"wrong number of arguments for {name!r}",
                token.pos,
                f"it takes {expected}, {len(args)} given",
            )
        if name == "pow":
            _check_power(values[0], values[1], token.pos)
        folded: float | None = None
        if all(v is not None for v in values):
            folded = spec.as_float(*values)
        return Call(name, tuple(args), token.pos), folded


def _fold_binary(op: str, left: float | None, right: float | None) -> float | None:
    if left is None or right is None:
        return None
    return _FLOAT_BINARY[op](left, right)


def _check_power(base: float | None, exponent: float | None, pos: int) -> None:
    """Refuse constant exponents beyond :data:`MAX_EXPONENT` and overflowing constant powers."""
    if exponent is None:
        return
    if not math.isfinite(exponent):
        raise _fail("constant exponent is not finite", pos)
    if abs(exponent) > MAX_EXPONENT:
        raise _fail(
            f"constant exponent {exponent:g} is too large",
            pos,
            f"its absolute value must not exceed {MAX_EXPONENT:g}",
        )
    if base is not None and math.isfinite(base):
        if not math.isfinite(_f_pow(base, exponent)):
            raise _fail(f"constant power {base:g}^{exponent:g} overflows or is not finite", pos)


# --------------------------------------------------------------------------------------------
# Evaluation
# --------------------------------------------------------------------------------------------


def _fold(
    tree: Node,
    leaf: Callable[[Num | Var], Any],
    combine: Callable[[Unary | Binary | Call, list[Any]], Any],
) -> Any:
    """Post-order walk of ``tree`` with an explicit stack (no recursion)."""
    stack: list[tuple[Node, bool]] = [(tree, False)]
    values: list[Any] = []
    while stack:
        node, expanded = stack.pop()
        if isinstance(node, (Num, Var)):
            values.append(leaf(node))
            continue
        if isinstance(node, Unary):
            children: tuple[Node, ...] = (node.operand,)
        elif isinstance(node, Binary):
            children = (node.left, node.right)
        else:
            children = node.args
        if expanded:
            count = len(children)
            args = values[len(values) - count :]
            del values[len(values) - count :]
            values.append(combine(node, args))
        else:
            stack.append((node, True))
            stack.extend((child, False) for child in reversed(children))
    return values[0]


def _float_combine(node: Unary | Binary | Call, args: list[float]) -> float:
    if isinstance(node, Unary):
        return _FLOAT_UNARY[node.op](args[0])
    if isinstance(node, Binary):
        return _FLOAT_BINARY[node.op](args[0], args[1])
    return _FUNCTIONS[node.name].as_float(*args)


def _casadi_combine(node: Unary | Binary | Call, args: list[Any]) -> Any:
    if all(isinstance(a, float) for a in args):
        return _float_combine(node, args)
    if isinstance(node, Unary):
        return _CASADI_UNARY[node.op](args[0])
    if isinstance(node, Binary):
        return _CASADI_BINARY[node.op](args[0], args[1])
    return _FUNCTIONS[node.name].as_casadi(*args)


@dataclass(frozen=True)
class Expression:
    """A parsed, validated expression.

    Build instances with :func:`parse`; the constructor does no checking.

    Parameters
    ----------
    text : str
        The original expression text.
    variables : frozenset of str
        Names of the variables the expression actually uses.
    tree : Node
        The syntax tree (not shown in ``repr`` and ignored by ``==``).
    """

    text: str
    variables: frozenset[str]
    tree: Node = field(repr=False, compare=False)

    def __str__(self) -> str:
        return self.text

    def _lookup(self, env: Mapping[str, object], convert: Callable[[str, object], Any]) -> dict:
        values: dict[str, Any] = {}
        for name in sorted(self.variables):
            if name not in env:
                raise ExpressionError(f"no value given for variable {name!r} in {self.text!r}")
            values[name] = convert(name, env[name])
        return values

    def to_casadi(self, env: Mapping[str, object]) -> ca.SX | ca.MX | ca.DM | float:
        """Build the expression with CasADi operations.

        Parameters
        ----------
        env : Mapping[str, object]
            Maps every used variable name to a CasADi ``SX``/``MX``/``DM`` or a
            real number. Extra entries are ignored.

        Returns
        -------
        casadi.SX or casadi.MX or casadi.DM or float
            The expression; a plain float when no variable is symbolic.

        Raises
        ------
        ExpressionError
            If a used variable is missing from ``env`` or has an unsupported type.

        Notes
        -----
        ``abs`` maps to ``casadi.fabs``, ``min``/``max`` to ``casadi.fmin``/``fmax``
        and ``^``/``pow`` to ``casadi.power``. CasADi simplifies some patterns
        (e.g. ``y*0`` to ``0``), so results may differ from :meth:`evaluate`
        when a variable is infinite or NaN.
        """
        values = self._lookup(env, _as_casadi_operand)

        def leaf(node: Num | Var) -> Any:
            return node.value if isinstance(node, Num) else values[node.name]

        return _fold(self.tree, leaf, _casadi_combine)

    def evaluate(self, env: Mapping[str, float]) -> float:
        """Evaluate with plain floats and the :mod:`math` module (no CasADi).

        Parameters
        ----------
        env : Mapping[str, float]
            Maps every used variable name to a real number. Extra entries are ignored.

        Returns
        -------
        float
            The value. Follows IEEE/C semantics like CasADi does: ``1/0`` is
            ``inf``, ``log(0)`` is ``-inf``, ``sqrt(-1)`` is ``nan``, overflow gives
            ``inf``; no exception is raised for such values.

        Raises
        ------
        ExpressionError
            If a used variable is missing from ``env`` or is not a real number.
        """
        values = self._lookup(env, _as_float)

        def leaf(node: Num | Var) -> float:
            return node.value if isinstance(node, Num) else values[node.name]

        return float(_fold(self.tree, leaf, _float_combine))


def _as_float(name: str, value: object) -> float:
    if isinstance(value, numbers.Real):
        return float(value)
    raise ExpressionError(
        f"value for variable {name!r} must be a real number, got {type(value).__name__}"
    )


def _as_casadi_operand(name: str, value: object) -> Any:
    if isinstance(value, (ca.SX, ca.MX, ca.DM)):
        return value
    if isinstance(value, numbers.Real):
        return float(value)
    raise ExpressionError(
        f"value for variable {name!r} must be a casadi SX, MX or DM or a real number, "
        f"got {type(value).__name__}"
    )


# --------------------------------------------------------------------------------------------
# Public entry points
# --------------------------------------------------------------------------------------------


def _check_text(text: object) -> str:
    if not isinstance(text, str):
        raise ExpressionError(f"expression must be a string, got {type(text).__name__}")
    if len(text) > MAX_LENGTH:
        raise ExpressionError(
            f"expression is too long ({len(text)} characters; at most {MAX_LENGTH} allowed)"
        )
    for index, ch in enumerate(text):
        if ord(ch) > 127:
            raise _fail(
                f"non-ASCII character {ch!r} (U+{ord(ch):04X}) is not allowed",
                index,
                "only ASCII letters, digits, operators, parentheses and commas may be used",
            )
    if not text.strip():
        raise ExpressionError("expression is empty", 0)
    return text


def _check_variables(variables: Iterable[str]) -> frozenset[str]:
    if isinstance(variables, str):
        raise TypeError("variables must be an iterable of names, not a single string")
    allowed = frozenset(variables)
    for name in allowed:
        if not isinstance(name, str) or not _is_valid_name(name):
            raise ExpressionError(
                f"invalid variable name {name!r}: use ASCII letters, digits and underscores, "
                "starting with a letter"
            )
        if name in _RESERVED:
            raise ExpressionError(f"variable name {name!r} is reserved for a function or constant")
    return allowed


def parse(text: str, variables: Iterable[str]) -> Expression:
    """Parse and validate an expression.

    Parameters
    ----------
    text : str
        Expression text, at most :data:`MAX_LENGTH` ASCII characters.
    variables : iterable of str
        Names the expression may use (need not all be used). Names must be
        identifiers starting with a letter and must not be a function or
        constant name.

    Returns
    -------
    Expression
        The parsed expression; ``variables`` holds the names actually used.

    Raises
    ------
    ExpressionError
        If the text is not a valid expression of the grammar, or uses anything
        that is not whitelisted; the message says what and where.
    TypeError
        If ``variables`` is a single string instead of an iterable of names.

    Examples
    --------
    >>> parse("-y^2 + 2^3^2", ["y", "t"]).evaluate({"y": 3.0})
    503.0
    """
    allowed = _check_variables(variables)
    checked = _check_text(text)
    parser = _Parser(_tokenize(checked), allowed)
    tree = parser.parse()
    return Expression(checked, frozenset(parser.used), tree)


def compile_expression(text: str, env: Mapping[str, object]) -> ca.SX | ca.MX | ca.DM | float:
    """Parse ``text`` allowing the names in ``env`` and build it with CasADi.

    Parameters
    ----------
    text : str
        Expression text.
    env : Mapping[str, object]
        Variable names mapped to CasADi symbols or real numbers.

    Returns
    -------
    casadi.SX or casadi.MX or casadi.DM or float
        Equivalent to ``parse(text, env.keys()).to_casadi(env)``.

    Raises
    ------
    ExpressionError
        If the text is refused by :func:`parse` or a value in ``env`` is unusable.
    """
    return parse(text, env.keys()).to_casadi(env)
