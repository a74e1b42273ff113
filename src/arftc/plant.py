"""The plant class of eq. (1): output-feedback form with unknown functions and gains."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, TypeAlias

import casadi as ca
import numpy as np
import numpy.typing as npt
from pydantic import Field

from ._fields import INTEGER, Finite, check_fields
from ._functions import SymbolicFunction, check_parameter_names
from ._limits import check_limit, memory_mib
from ._validation import ConfigError, ExpressionWarning
from .core.memo import BUILDS
from .core.parameters import RuntimeParameters

__all__ = ["KnownModel", "Plant"]


def _zeros(n: int) -> list[float]:
    return [0.0] * n


@dataclass(frozen=True)
class KnownModel:
    """What the designer knows of the plant: structure and known functions.

    Controllers are built from this object only; the true ``f_i``, ``b_{i,k}``
    and disturbances of :class:`Plant` are never reachable from it.

    Attributes
    ----------
    n, rho, q : int
        Order, relative degree, number of actuators; ``m = n - rho``.
    phi0 : SymbolicFunction
        Known ``phi0(y)`` (n-vector).
    F : SymbolicFunction
        Known lower-triangular ``F(y)`` (n x n), entry (i, j) = ``f_{j,i}(y)``.
    beta : SymbolicFunction
        Known actuator functions ``beta_k(y)`` (q-vector), nonzero.
    """

    n: int
    rho: int
    q: int
    phi0: SymbolicFunction
    F: SymbolicFunction
    beta: SymbolicFunction

    @property
    def m(self) -> int:
        """Relative order of the zeros, ``m = n - rho``."""
        return self.n - self.rho

    def input_row(self, i: int) -> int:
        """0-based state row where ``b_i`` enters: ``e_{n-i}`` (1-based row n - i)."""
        return self.n - i - 1

    @property
    def parameters(self) -> dict[str, float]:
        """The named coefficients of the known functions (``[parameters]`` entries that
        ``phi0``, ``F`` or ``beta`` use), with their values."""
        out: dict[str, float] = {}
        for fn in (self.phi0, self.F, self.beta):
            out.update(fn.parameters)
        return out

    def lifted(self, ps: RuntimeParameters) -> KnownModel:
        """A copy whose named coefficients are runtime parameters of ``ps`` (entries
        ``<prefix>.known.NAME``), so a controller built from it compiles once for every
        value of them; ``self`` when it has none."""
        values = self.parameters
        if not values:
            return self
        syms = {k: ps.scalar(f"known.{k}", values[k]) for k in sorted(values)}
        return replace(
            self, phi0=self.phi0.bind(syms), F=self.F.bind(syms), beta=self.beta.bind(syms)
        )


FunctionSpec: TypeAlias = SymbolicFunction | Callable[..., Any] | Sequence[Any] | None
"""What a function of :class:`Plant` may be given as (``None``: its default)."""


@dataclass(frozen=True)
class Plant:
    """A plant of the class of eq. (1).

    ``x' = A x + phi0(y) + f(y) + F(y) x + sum_i e_{n-i} sum_k b_{i,k} beta_k(y) u_k + d(t, x)``,
    ``y = x_1``, with ``A`` the shift matrix. Every function may be a callable
    (using :mod:`arftc.math`, called with CasADi symbols), or a list of numbers
    and expression strings in ``y`` (``t``, ``x1..xn`` for disturbances).

    Parameters
    ----------
    n, rho, q : int
        Order, relative degree (``2 <= rho <= n``) and number of actuators.
    b : array_like, shape (m + 1, q)
        True input gains, ``b[i][k] = b_{i,k}``, the coefficient of ``s^i`` in
        actuator k's numerator ``B_k(s)``; any signs. Hidden from controllers.
    f : callable or list, optional
        True unknown functions ``f_i(y)`` (hidden from controllers).
    phi0, F, beta : callable or list, optional
        Known functions (``phi0 = 0``, ``F = 0``, ``beta = 1`` by default).
    disturbance : callable or list, optional
        ``d_i(t, x)`` (hidden from controllers).
    name : str
        A label for results.
    parameters : mapping of str to float, optional
        Named numeric coefficients the expression strings may use
        (``{"a1": 1.2}`` and ``f = ["a1*y + 3*y^2", ...]``). In a compiled loop they
        are runtime parameters (entries ``parameters.a1`` of ``P``), so changing them
        never recompiles. Those used by the known functions (``phi0``, ``F``,
        ``beta``) are known to the designer: :attr:`known` carries their values and
        nothing else; those used only by ``f`` and ``disturbance`` stay unknown.

    References
    ----------
    Eq. (1), eq. (11)-(12) (matrix form), Assumptions 1-3.
    """

    n: Annotated[int, Field(ge=2, description="the order"), INTEGER]
    rho: Annotated[int, Field(ge=2, description="the relative degree, 2 <= rho <= n"), INTEGER]
    q: Annotated[int, Field(ge=1, description="the number of actuators"), INTEGER]
    b: Annotated[tuple[tuple[Finite, ...], ...], Field(description="(m + 1) x q gains, row i: s^i")]
    f: SymbolicFunction = field(default=None)  # type: ignore[assignment]
    phi0: SymbolicFunction = field(default=None)  # type: ignore[assignment]
    F: SymbolicFunction = field(default=None)  # type: ignore[assignment]
    beta: SymbolicFunction = field(default=None)  # type: ignore[assignment]
    disturbance: SymbolicFunction = field(default=None)  # type: ignore[assignment]
    name: str = "plant"
    parameters: Mapping[str, float] = field(default_factory=dict)
    unchecked: ClassVar[tuple[str, ...]] = (
        "b",
        "f",
        "phi0",
        "F",
        "beta",
        "disturbance",
        "parameters",
    )
    """Fields Python may give as what no annotation says (arrays, callables), checked below."""

    if TYPE_CHECKING:  # what the constructor takes; the fields are what __post_init__ makes

        def __init__(
            self,
            n: int,
            rho: int,
            q: int,
            b: npt.ArrayLike,
            f: FunctionSpec = None,
            phi0: FunctionSpec = None,
            F: FunctionSpec = None,
            beta: FunctionSpec = None,
            disturbance: FunctionSpec = None,
            name: str = "plant",
            parameters: Mapping[str, float] = ...,
        ) -> None: ...

    def __post_init__(self) -> None:
        if not isinstance(self.parameters, Mapping):
            raise ConfigError("parameters", "expected a table of name = number")
        check_parameter_names(list(self.parameters))
        params: dict[str, float] = {}
        for key, v in self.parameters.items():
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise ConfigError(f"parameters.{key}", f"expected a number, got {v!r}")
            if not np.isfinite(v):
                raise ConfigError(f"parameters.{key}", "must be finite")
            params[key] = float(v)
        object.__setattr__(self, "parameters", params)
        check_fields(self, "plant", skip=self.unchecked)
        n, rho, q = self.n, self.rho, self.q
        if rho > n:
            raise ConfigError("plant.rho", f"must satisfy 2 <= rho <= n = {n}, got {rho}")
        # before anything of size n (the default n x n F) is allocated
        check_limit("plant.n", "n", n)
        check_limit("plant.q", "q", q)
        memory_mib("plant.n", 400.0 * n * n, f"the n x n matrix F(y) (n = {n})")
        m = n - rho
        rows = self.b if isinstance(self.b, (list, tuple)) and len(self.b) == m + 1 else ()
        for i, row in enumerate(rows):  # a ragged b: name the row that is off
            if isinstance(row, (list, tuple)) and len(row) != q:
                raise ConfigError(
                    f"plant.b[{i}]", f"expected {q} entries (q = {q}), got {len(row)}"
                )
        b = np.asarray(self.b, dtype=float) if not isinstance(self.b, str) else None
        if b is None or b.ndim != 2 or b.shape != (m + 1, q):
            raise ConfigError(
                "plant.b", f"expected shape (m + 1, q) = ({m + 1}, {q}), got {np.shape(self.b)}"
            )
        if not np.all(np.isfinite(b)):
            raise ConfigError("plant.b", "must be finite")
        object.__setattr__(self, "b", tuple(tuple(float(v) for v in row) for row in b))

        def fn(value: Any, default: Any, shape: tuple[int, int], args: tuple[str, ...], key: str):
            if isinstance(value, SymbolicFunction):
                return replace(value, parameters=params) if params else value
            return SymbolicFunction(
                default if value is None else value, shape, args, f"plant.{key}", params
            )

        object.__setattr__(self, "f", fn(self.f, _zeros(n), (n, 1), ("y",), "f"))
        object.__setattr__(self, "phi0", fn(self.phi0, _zeros(n), (n, 1), ("y",), "phi0"))
        object.__setattr__(
            self, "F", fn(self.F, [_zeros(n) for _ in range(n)], (n, n), ("y",), "F")
        )
        object.__setattr__(self, "beta", fn(self.beta, [1.0] * q, (q, 1), ("y",), "beta"))
        object.__setattr__(
            self, "disturbance", fn(self.disturbance, _zeros(n), (n, 1), ("t", "x"), "disturbance")
        )
        # the same functions (every run of a campaign) are checked once: b is not involved
        funcs = (n, q, *(getattr(self, k) for k in _FUNCTIONS))
        used = BUILDS.get("plant functions", funcs, self._check_functions)
        self._check_gains()
        for key in params:
            if key not in used:
                warnings.warn(
                    f"parameters.{key}: is used by no expression of the plant",
                    ExpressionWarning,
                    stacklevel=3,
                )

    # -- validation -----------------------------------------------------------------
    def _check_functions(self) -> frozenset[str]:
        """Check the functions' arguments, F's structure and their values on sample points;
        the named coefficients they use."""
        n, q = self.n, self.q
        y = ca.SX.sym("y")
        for key in ("f", "phi0", "F", "beta"):
            expr = getattr(self, key)(y)
            bad = [s for s in ca.symvar(expr) if s.name() != "y"]
            if bad:
                raise ConfigError(f"plant.{key}", f"may depend on y only, found {bad}")
        Fy = self.F(y)
        for i in range(n):
            for j in range(n):
                must_zero = j > i or i == 0 or j == 0
                if must_zero and not Fy[i, j].is_zero():
                    raise ConfigError(
                        f"plant.F[{i}][{j}]",
                        "F(y) must be lower triangular with zero first row and column (eq. 12)",
                    )
        t = ca.SX.sym("t")
        x = ca.SX.sym("x", n)
        d = self.disturbance(t, x)
        bad = [s for s in ca.symvar(d) if not (s.name() == "t" or s.name().startswith("x"))]
        if bad:
            raise ConfigError("plant.disturbance", f"may depend on t and x only, found {bad}")
        ys = np.linspace(-10.0, 10.0, 401)
        for key in ("f", "phi0", "F"):
            getattr(self, key).check_finite({"y": ys}, "y in [-10, 10]")
        ts = np.linspace(0.0, 100.0, 401)
        xs = np.stack([np.roll(ys, 37 * i) for i in range(n)])
        self.disturbance.check_finite({"t": ts, "x": xs}, "t in [0, 100], x in [-10, 10]^n")
        beta_fn = ca.Function("beta", [y], [self.beta(y)])
        grid = np.linspace(-10.0, 10.0, 4001)
        values = np.array(beta_fn.map(grid.size)(grid.reshape(1, -1)))
        for k in range(q):
            vk = values[k]
            if not np.all(np.isfinite(vk)):
                raise ConfigError(f"plant.beta[{k}]", "is not finite on y in [-10, 10]")
            if np.min(np.abs(vk)) < 1e-9 or (vk.min() < 0 < vk.max()):
                raise ConfigError(
                    f"plant.beta[{k}]", "must be nonzero for all y (checked on [-10, 10])"
                )
        return frozenset().union(*(getattr(self, k).used_parameters() for k in _FUNCTIONS))

    def _check_gains(self) -> None:
        """The leading gains and Hurwitz B(s) of Assumption 2."""
        b = np.asarray(self.b)
        m, q = self.m, self.q
        for k in range(q):
            if b[m, k] == 0.0:
                raise ConfigError(
                    f"plant.b[{m}][{k}]",
                    f"the leading gain b_m of actuator {k + 1} must be nonzero (relative degree rho)",
                )
            if not _hurwitz(b[:, k]):
                raise ConfigError(
                    "plant.b",
                    f"actuator {k + 1}: B(s) = {_poly_str(b[:, k])} is not Hurwitz "
                    "(the plant must be minimum phase, Assumption 2)",
                )
        total = b.sum(axis=1)
        if total[m] == 0.0 or not _hurwitz(total):
            raise ConfigError(
                "plant.b", "the healthy combined B(s) = sum_k B_k(s) must be Hurwitz (Assumption 2)"
            )

    # -- structure --------------------------------------------------------------------
    @property
    def m(self) -> int:
        """``m = n - rho``, the degree of B(s)."""
        return self.n - self.rho

    @property
    def known(self) -> KnownModel:
        """The designer's model: structure and known functions only.

        Each known function keeps only the named coefficients it uses, with their
        values; a coefficient used only by ``f`` or ``disturbance`` is not reachable.
        """
        kept = {}
        for key in ("phi0", "F", "beta"):
            fn = getattr(self, key)
            used = fn.used_parameters()
            drop = set(fn.parameters) - used
            kept[key] = replace(fn, parameters={k: fn.parameters[k] for k in used}) if drop else fn
        return KnownModel(self.n, self.rho, self.q, kept["phi0"], kept["F"], kept["beta"])

    def dynamics(
        self,
        t: Any,
        x: Any,
        u: Any,
        b: Any | None = None,
        parameters: Mapping[str, Any] | None = None,
    ) -> ca.SX:
        """Right-hand side of eq. (1) for actual actuator outputs ``u`` (q-vector).

        ``b`` may be a symbolic (m + 1) x q matrix (so campaigns can vary gains
        without rebuilding); defaults to the plant's own ``b``. ``parameters`` maps
        the names of :attr:`parameters` to values or symbols (the same purpose for
        the named coefficients of the expressions); defaults to their values.
        """
        n, m = self.n, self.m
        y = x[0]
        bm = ca.DM(np.asarray(self.b)) if b is None else b
        fns = {k: getattr(self, k) for k in _FUNCTIONS}
        if parameters is not None:
            fns = {k: fn.bind(parameters) for k, fn in fns.items()}
        beta = fns["beta"](y)
        dx = ca.SX.zeros(n, 1)
        for i in range(n - 1):
            dx[i] = x[i + 1]
        dx += fns["phi0"](y) + fns["f"](y) + ca.mtimes(fns["F"](y), x) + fns["disturbance"](t, x)
        for i in range(m + 1):
            row = n - i - 1
            dx[row] += sum(bm[i, k] * beta[k] * u[k] for k in range(self.q))
        return dx

    def to_config(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "n": self.n,
            "rho": self.rho,
            "q": self.q,
            "b": [list(r) for r in self.b],
            "f": self.f.to_config(),
            "phi0": self.phi0.to_config(),
            "F": self.F.to_config(),
            "beta": self.beta.to_config(),
            "disturbance": self.disturbance.to_config(),
            **({"parameters": dict(self.parameters)} if self.parameters else {}),
        }


_FUNCTIONS = ("f", "phi0", "F", "beta", "disturbance")


def _hurwitz(coeffs_low_to_high: np.ndarray) -> bool:
    c = np.trim_zeros(np.asarray(coeffs_low_to_high, dtype=float), "b")
    if c.size <= 1:
        return c.size == 1 and c[0] != 0.0
    roots = np.roots(c[::-1])
    return bool(np.all(roots.real < 0))


def _poly_str(c: np.ndarray) -> str:
    return " + ".join(f"{v:g} s^{i}" for i, v in enumerate(c) if v != 0.0) or "0"
