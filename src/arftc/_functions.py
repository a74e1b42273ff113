"""User functions given as callables, numbers or expression strings, traced into CasADi."""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from dataclasses import field as dataclass_field
from typing import Any

import casadi as ca
import numpy as np

from ._validation import ConfigError

__all__ = ["PYTHON_CALLABLE", "SymbolicFunction", "check_parameter_names"]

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
            hint = ""
            if "unknown identifier" in str(exc) and field.startswith("plant."):
                hint = " (a named coefficient must be declared in the [parameters] table)"
            raise ConfigError(field, str(exc) + hint) from None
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
    parameters: Mapping[str, Any] = dataclass_field(default_factory=dict)
    """Named coefficients the expression strings may use (``a1``): numbers, or CasADi
    symbols when the function is built as part of a compiled loop (see :meth:`bind`)."""
    scalar: bool = False
    """One value (``spec`` a list of one entry), which ``field`` itself names: messages say
    ``reference.expression``, not ``reference.expression[0]`` (no such index in files)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "parameters", dict(self.parameters))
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

    def __repr__(self) -> str:  # what it is; shape, arguments and coefficients follow from it
        named = f", parameters {sorted(self.parameters)}" if self.parameters else ""
        return f"SymbolicFunction({self.field}: {self.spec!r}{named})"

    def bind(self, parameters: Mapping[str, Any]) -> SymbolicFunction:
        """The same function with its named coefficients taken from ``parameters``
        (numbers or CasADi symbols); only the names it already has are bound."""
        return replace(self, parameters={k: parameters[k] for k in self.parameters})

    def used_parameters(self) -> frozenset[str]:
        """The names of :attr:`parameters` that some entry of the function uses."""
        if not self.parameters:
            return frozenset()
        syms = {k: ca.SX.sym(f"__param_{k}") for k in self.parameters}
        args = [ca.SX.sym(a, self.shape[0] if a == "x" else 1) for a in self.argnames]
        expr = self.bind(syms)(*args)
        names = {s.name() for s in ca.symvar(ca.vec(expr))}
        return frozenset(k for k in self.parameters if f"__param_{k}" in names)

    def __call__(self, *args: Any) -> ca.SX:
        env = expression_env(self.argnames, args)
        env.update(self.parameters)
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
                out[i, 0] = _scalar(self.spec[i], env, args, self._entry(i))
            else:
                for j in range(cols):
                    out[i, j] = _scalar(self.spec[i][j], env, args, f"{self.field}[{i}][{j}]")
        return out

    def _entry(self, i: int) -> str:
        """The key path of row ``i`` (the field itself for a scalar)."""
        return self.field if self.scalar else f"{self.field}[{i}]"

    def numeric(self, *args: Any) -> np.ndarray:
        """Evaluate at numbers (via CasADi)."""
        syms = [
            ca.SX.sym(n, np.atleast_1d(a).size) for n, a in zip(self.argnames, args, strict=True)
        ]
        fn = ca.Function("f", syms, [self(*syms)])
        return np.array(fn(*[np.atleast_1d(np.asarray(a, dtype=float)) for a in args]))

    def check_finite(self, samples: dict[str, np.ndarray], where: str) -> None:
        """Evaluate every entry on sample points; refuse one non-finite at all of them.

        Parameters
        ----------
        samples : dict[str, ndarray]
            Per argument name, its sample values: shape (N,) for a scalar argument or
            (size, N) for a vector one (all of the same N).
        where : str
            The sampled domain, for messages (``"y in [-10, 10]"``).

        Raises
        ------
        ConfigError
            On the first entry (``plant.f[1]``) that is NaN or infinite at every point.

        Warns
        -----
        ExpressionWarning
            For an entry that is non-finite at some of the points, with the first of them.
        """
        from ._validation import ExpressionWarning

        cols = [np.atleast_2d(np.asarray(samples[a], dtype=float)) for a in self.argnames]
        npts = cols[0].shape[1]
        syms = [ca.SX.sym(a, c.shape[0]) for a, c in zip(self.argnames, cols, strict=True)]
        expr = self(*syms)
        rows, ncols = self.shape
        fn = ca.Function("check", syms, [ca.vec(expr.T)])
        with np.errstate(all="ignore"):
            vals = np.array(fn.map(npts)(*cols)).reshape(rows * ncols, npts)
        for e in range(rows * ncols):
            i, j = divmod(e, ncols)
            field = self._entry(i)
            field += f"[{j}]" if ncols > 1 else ""
            bad = ~np.isfinite(vals[e])
            if not bad.any():
                continue
            k = int(np.argmax(bad))
            at = ", ".join(
                f"{a} = {_point(c[:, k])}" for a, c in zip(self.argnames, cols, strict=True)
            )
            if bad.all():
                raise ConfigError(
                    field, f"is not finite anywhere on {where} (e.g. {vals[e, k]} at {at})"
                )
            warnings.warn(
                f"{field}: is not finite at {at} ({int(bad.sum())} of {npts} sample points "
                f"on {where}); the run fails if the loop gets there",
                ExpressionWarning,
                stacklevel=2,
            )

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


def check_parameter_names(names: Sequence[str], n: int | None = None) -> None:
    """Refuse a coefficient name that is no identifier of the expression grammar, or that
    is one of its functions, constants or variables (``y``, ``t``, ``x``, ``x1..xn``).

    Raises
    ------
    ConfigError
        Naming ``parameters.NAME`` and the reason.
    """
    import re

    from ._fields import IDENTIFIER_PATTERN, PATTERNS
    from .expressions import CONSTANTS, FUNCTIONS

    for name in names:
        key = f"parameters.{name}"
        if not isinstance(name, str) or not re.fullmatch(IDENTIFIER_PATTERN, name):
            # (in the words of a file's refusal)
            raise ConfigError(key, PATTERNS[IDENTIFIER_PATTERN](str(name)))
        if name in FUNCTIONS:
            raise ConfigError(key, f"{name!r} is a function of the expression grammar")
        if name in CONSTANTS:
            raise ConfigError(key, f"{name!r} is a constant of the expression grammar")
        if name in ("y", "t", "x") or re.fullmatch(r"x[0-9]+", name):
            raise ConfigError(
                key, f"{name!r} is a variable of the expressions (y, t, x, x1..xn are taken)"
            )


def _point(v: np.ndarray) -> str:
    if v.size == 1:
        return f"{v[0]:.6g}"
    return "[" + ", ".join(f"{x:.4g}" for x in v[:6]) + (", ...]" if v.size > 6 else "]")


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
