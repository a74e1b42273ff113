"""Runtime parameters: numeric design constants lifted to symbols.

A symbolic build that reads its constants through :class:`RuntimeParameters`
depends on their values only through one parameter vector, so every value of
the constants shares one serialised structure, one compiled library and one
integrator; a campaign or a tuning study compiles once per structure.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, TypeVar

import casadi as ca
import numpy as np

__all__ = ["RuntimeParameters", "symbolic_copy"]

T = TypeVar("T")


def symbolic_copy(obj: T, **fields: Any) -> T:
    """A shallow copy of a frozen dataclass with some fields replaced, unvalidated.

    Build-time only: the replacements are CasADi symbols, which the class's
    validation (run once, on the numeric original) would reject. Every other
    attribute, including those derived at construction, is kept.
    """
    new = object.__new__(type(obj))
    new.__dict__.update(obj.__dict__)
    for key, value in fields.items():
        object.__setattr__(new, key, value)
    return new


class RuntimeParameters:
    """Named constants of one symbolic build, as SX symbols with their numeric values.

    Parameters
    ----------
    prefix : str
        Key path of the owner (``"controller"``, ``"reference"``): entry names are
        ``"<prefix>.<name>"`` and ``"<prefix>.<name>[i]"``, the key paths of
        scenario files.

    Examples
    --------
    >>> p = RuntimeParameters("controller")
    >>> c = p.vector("c", [1.0, 12.0])
    >>> p.names
    ('controller.c[0]', 'controller.c[1]')
    >>> p.values.tolist()
    [1.0, 12.0]
    """

    def __init__(self, prefix: str = "") -> None:
        self.prefix = prefix
        self._names: list[str] = []
        self._symbols: list[ca.SX] = []
        self._values: list[float] = []

    def _key(self, name: str) -> str:
        return f"{self.prefix}.{name}" if self.prefix else name

    def scalar(self, name: str, value: float) -> ca.SX:
        """One constant as a symbol."""
        key = self._key(name)
        sym = ca.SX.sym(key)
        self._names.append(key)
        self._symbols.append(sym)
        self._values.append(float(value))
        return sym

    def vector(self, name: str, values: Sequence[float] | np.ndarray) -> ca.SX:
        """A vector of constants as a column of symbols (entries ``name[i]``)."""
        arr = np.asarray(values, dtype=float).ravel()
        key = self._key(name)
        syms = [ca.SX.sym(f"{key}[{i}]") for i in range(arr.size)]
        self._names.extend(f"{key}[{i}]" for i in range(arr.size))
        self._symbols.extend(syms)
        self._values.extend(float(v) for v in arr)
        return ca.vertcat(*syms) if syms else ca.SX(0, 1)

    def lift(self, obj: T, path: str, fields: Sequence[str] | Mapping[str, str]) -> T:
        """A symbolic copy of ``obj`` whose numeric ``fields`` are symbols.

        A float field becomes a scalar symbol, a tuple field a tuple of scalar
        symbols (so indexing and iteration keep working). ``fields`` may map a
        field to the name it has in configuration files (``{"q_gain": "q"}``).
        """
        names = dict(fields) if isinstance(fields, Mapping) else {f: f for f in fields}
        new: dict[str, Any] = {}
        for attr, name in names.items():
            value = getattr(obj, attr)
            key = f"{path}.{name}" if path else name
            if isinstance(value, (tuple, list, np.ndarray)):
                col = self.vector(key, value)
                new[attr] = tuple(col[i] for i in range(col.numel()))
            else:
                new[attr] = self.scalar(key, value)
        return symbolic_copy(obj, **new)

    @property
    def symbols(self) -> ca.SX:
        """Every symbol, in the order of :attr:`names`."""
        return ca.vertcat(*self._symbols) if self._symbols else ca.SX(0, 1)

    @property
    def values(self) -> np.ndarray:
        """The numeric values, in the order of :attr:`names`."""
        return np.asarray(self._values, dtype=float)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._names)

    def __len__(self) -> int:
        return len(self._names)
