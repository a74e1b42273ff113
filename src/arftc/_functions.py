"""User functions given as callables, numbers or expression strings, traced into CasADi."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ._validation import ConfigError

__all__ = ["PYTHON_CALLABLE", "SymbolicFunction"]

PYTHON_CALLABLE = "<python callable"
"""How :meth:`SymbolicFunction.to_config` writes a Python callable (which no file can hold)."""


def _scalar(item: Any, env: dict[str, Any], args: tuple[Any, ...], field: str) -> Any:
    if isinstance(item, bool):
        raise ConfigError(field, "expected a number, an expression string or a callable")
    if isinstance(item, (int, float)):
        if not np.isfinite(item):
            raise ConfigError(field, "must be finite")
        return float(item)
    if isinstance(item, str):
        from .expressions import ExpressionError, compile_expression

        try:
            return compile_expression(item, env)
        except ExpressionError as exc:
            raise ConfigError(field, str(exc)) from None
    if callable(item):
        return item(*args)
    raise ConfigError(field, f"expected a number, an expression string or a callable, got {item!r}")


@dataclass(frozen=True)
class SymbolicFunction:
    """A vector or matrix function of named scalar/vector arguments.

    ``spec`` is a callable returning the whole value, or a (nested) sequence of
    numbers, expression strings (parsed safely, never eval'd) or scalar callables.
    Calling it with CasADi symbols returns an SX of ``shape``.
    """

    spec: Any
    shape: tuple[int, int]
    argnames: tuple[str, ...]
    field: str

    def __post_init__(self) -> None:
        if not callable(self.spec) and not isinstance(self.spec, Sequence):
            raise ConfigError(self.field, "expected a callable or a list")
        if isinstance(self.spec, str):
            raise ConfigError(
                self.field, f"expected a list of {self.shape[0]} entries, not a string"
            )
        if not callable(self.spec):
            rows, cols = self.shape
            if len(self.spec) != rows:
                raise ConfigError(self.field, f"expected {rows} entries, got {len(self.spec)}")
            if cols > 1:
                for i, row in enumerate(self.spec):
                    if isinstance(row, str) or not isinstance(row, Sequence) or len(row) != cols:
                        raise ConfigError(f"{self.field}[{i}]", f"expected a row of {cols} entries")

    def __call__(self, *args: Any) -> ca.SX:
        env = expression_env(self.argnames, args)
        rows, cols = self.shape
        if callable(self.spec):
            try:
                value = self.spec(*args)
            except Exception as exc:  # user code: report where it came from
                raise ConfigError(self.field, f"calling the function failed: {exc}") from exc
            return _as_sx(value, self.shape, self.field, env)
        out = ca.SX.zeros(rows, cols)
        for i in range(rows):
            if cols == 1:
                out[i, 0] = _scalar(self.spec[i], env, args, f"{self.field}[{i}]")
            else:
                for j in range(cols):
                    out[i, j] = _scalar(self.spec[i][j], env, args, f"{self.field}[{i}][{j}]")
        return out

    def numeric(self, *args: Any) -> np.ndarray:
        """Evaluate at numbers (via CasADi)."""
        syms = [
            ca.SX.sym(n, np.atleast_1d(a).size) for n, a in zip(self.argnames, args, strict=True)
        ]
        fn = ca.Function("f", syms, [self(*syms)])
        return np.array(fn(*[np.atleast_1d(np.asarray(a, dtype=float)) for a in args]))

    def to_config(self) -> Any:
        """The spec as data; a Python callable becomes the text ``<python callable NAME>``."""

        def conv(v: Any) -> Any:
            if isinstance(v, (int, float, str)):
                return v
            if callable(v):
                return f"{PYTHON_CALLABLE} {getattr(v, '__qualname__', repr(v))}>"
            return [conv(x) for x in v]

        return conv(self.spec)

    @property
    def serializable(self) -> bool:
        return PYTHON_CALLABLE not in repr(self.to_config())


def expression_env(argnames: Sequence[str], args: Sequence[Any]) -> dict[str, Any]:
    """Names an expression string may use: each argument, ``x1..xn`` for a vector ``x``
    and ``y = x1`` when the state is an argument."""
    env: dict[str, Any] = {}
    for name, a in zip(argnames, args, strict=True):
        size = a.numel() if isinstance(a, (ca.SX, ca.MX, ca.DM)) else 1
        if size > 1:
            for i in range(size):
                env[f"{name}{i + 1}"] = a[i]
            if name == "x" and "y" not in argnames:
                env["y"] = a[0]
        else:
            env[name] = a
    return env


def _as_sx(value: Any, shape: tuple[int, int], field: str, env: dict[str, Any]) -> ca.SX:
    rows, cols = shape
    if isinstance(value, (ca.SX, ca.DM, int, float, np.ndarray)) and not isinstance(value, bool):
        m = ca.SX(value) if not isinstance(value, np.ndarray) else ca.SX(ca.DM(value))
        if m.shape == (cols, rows) and cols == 1:
            m = m.T
        if m.shape == (1, 1) and shape != (1, 1):
            raise ConfigError(field, f"returned a scalar, expected shape {shape}")
        if m.shape != (rows, cols):
            raise ConfigError(field, f"returned shape {m.shape}, expected {shape}")
        return m
    if isinstance(value, Sequence):
        if len(value) != rows:
            raise ConfigError(field, f"returned {len(value)} entries, expected {rows}")
        out = ca.SX.zeros(rows, cols)
        for i, item in enumerate(value):
            if cols == 1:
                out[i, 0] = _entry(item, f"{field}[{i}]")
            else:
                if not isinstance(item, Sequence) or len(item) != cols:
                    raise ConfigError(f"{field}[{i}]", f"expected a row of {cols} entries")
                for j, v in enumerate(item):
                    out[i, j] = _entry(v, f"{field}[{i}][{j}]")
        return out
    raise ConfigError(field, f"returned {type(value).__name__}, expected shape {shape}")


def _entry(v: Any, field: str) -> Any:
    if isinstance(v, ca.SX):
        if v.shape != (1, 1):
            raise ConfigError(field, f"entry has shape {v.shape}, expected a scalar")
        return v
    if isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool):
        return float(v)
    if isinstance(v, ca.DM):
        return float(v)
    raise ConfigError(field, f"entry {v!r} is not a number or CasADi scalar")
