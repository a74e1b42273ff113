"""A small math namespace that works on floats, NumPy arrays and CasADi symbols.

Plant and reference functions written with these names can be evaluated
numerically and also traced symbolically by CasADi, so users never write a
derivative by hand.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

__all__ = [
    "abs",
    "acos",
    "asin",
    "atan",
    "atan2",
    "ceil",
    "cos",
    "cosh",
    "e",
    "exp",
    "floor",
    "fmax",
    "fmin",
    "is_symbolic",
    "log",
    "pi",
    "sign",
    "sin",
    "sinh",
    "sqrt",
    "tan",
    "tanh",
]

pi = float(np.pi)
e = float(np.e)

_SYMBOLIC = (ca.SX, ca.MX, ca.DM)


def is_symbolic(*xs: Any) -> bool:
    """True if any argument is a CasADi SX, MX or DM object."""
    return any(isinstance(x, _SYMBOLIC) for x in xs)


def _unary(ca_fn: Any, np_fn: Any, name: str) -> Any:
    def fn(x: Any) -> Any:
        return ca_fn(x) if is_symbolic(x) else np_fn(x)

    fn.__name__ = name
    fn.__doc__ = f"``{name}`` on floats, arrays or CasADi symbols."
    return fn


sin = _unary(ca.sin, np.sin, "sin")
cos = _unary(ca.cos, np.cos, "cos")
tan = _unary(ca.tan, np.tan, "tan")
asin = _unary(ca.asin, np.arcsin, "asin")
acos = _unary(ca.acos, np.arccos, "acos")
atan = _unary(ca.atan, np.arctan, "atan")
sinh = _unary(ca.sinh, np.sinh, "sinh")
cosh = _unary(ca.cosh, np.cosh, "cosh")
tanh = _unary(ca.tanh, np.tanh, "tanh")
exp = _unary(ca.exp, np.exp, "exp")
log = _unary(ca.log, np.log, "log")
sqrt = _unary(ca.sqrt, np.sqrt, "sqrt")
abs = _unary(ca.fabs, np.abs, "abs")  # noqa: A001 - the field's name
sign = _unary(ca.sign, np.sign, "sign")
floor = _unary(ca.floor, np.floor, "floor")
ceil = _unary(ca.ceil, np.ceil, "ceil")


def atan2(y: Any, x: Any) -> Any:
    """Four-quadrant arctangent on floats, arrays or CasADi symbols."""
    return ca.atan2(y, x) if is_symbolic(y, x) else np.arctan2(y, x)


def fmin(a: Any, b: Any) -> Any:
    """Elementwise minimum on floats, arrays or CasADi symbols."""
    return ca.fmin(a, b) if is_symbolic(a, b) else np.minimum(a, b)


def fmax(a: Any, b: Any) -> Any:
    """Elementwise maximum on floats, arrays or CasADi symbols."""
    return ca.fmax(a, b) if is_symbolic(a, b) else np.maximum(a, b)
