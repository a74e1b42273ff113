"""Reference signals ``y_r(t)`` with exact derivatives (by CasADi AD in ``t``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, cast

import casadi as ca
import numpy as np
from pydantic import Field

from ._fields import CONFIG, Expr, Finite, Positive, check_fields, config_of
from ._functions import SymbolicFunction
from ._validation import ConfigError
from .core.memo import NUMERIC
from .core.parameters import RuntimeParameters

__all__ = [
    "REFERENCE_TYPES",
    "ExpressionReference",
    "Polynomial",
    "Reference",
    "SmoothSteps",
    "Sinusoid",
    "SumOfSinusoids",
]


class Reference:
    """A smooth reference signal; subclasses define :meth:`expression`.

    :meth:`derivatives` returns ``[y_r, y_r', ..., y_r^(order)]`` as exact
    symbolic derivatives of one definition.
    """

    kind: ClassVar[str]
    runtime: ClassVar[tuple[str, ...]] = ()
    """Numeric fields that are runtime parameters of the compiled loop (not its structure)."""

    def __post_init__(self) -> None:
        check_fields(self, "reference")

    def expression(self, t: ca.SX) -> ca.SX:
        """``y_r`` as a CasADi expression in ``t`` (a scalar): every reference defines it."""
        raise NotImplementedError(
            f"{type(self).__name__} must define expression(t): y_r as a CasADi expression in t"
        )

    def lifted(self, ps: RuntimeParameters) -> Reference:
        """A symbolic copy whose :attr:`runtime` fields are parameters in ``ps``."""
        return ps.lift(self, "", self.runtime)

    def derivatives(self, t: ca.SX, order: int) -> ca.SX:
        out = [self.expression(t)]
        for _ in range(order):
            out.append(ca.jacobian(out[-1], t))
        return ca.vertcat(*out)

    def __call__(self, t: Any, order: int = 0) -> np.ndarray:
        """Numeric ``y_r^(j)(t)``, j = 0..order, shape (order + 1, len(t))."""
        fn = self.numeric(order)
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        if tt.size == 1:  # a real loop's one sample: no mapped function to build
            return np.array(fn(tt[0])).reshape(-1, 1)
        return np.array(fn.map(tt.size)(tt.reshape(1, -1)))

    def numeric(self, order: int = 0) -> ca.Function:
        """``t -> [y_r, ..., y_r^(order)]`` as a CasADi function (memoised by value), for
        callers that evaluate it many times (wrap it in :class:`~arftc.core.buffered.Buffered`
        for the least overhead a call)."""
        order = int(order)

        def build() -> ca.Function:
            ts = ca.SX.sym("t")
            return ca.Function("yr", [ts], [self.derivatives(ts, order)])

        return NUMERIC.get("reference", (self, order), build)

    def to_config(self) -> dict[str, Any]:
        return {"type": self.kind, **config_of(self)}


@dataclass(frozen=True)
class Sinusoid(Reference):
    """``y_r = offset + amplitude sin(omega t + phase)``; the paper's is ``sin(0.5 t)``.

    Parameters
    ----------
    amplitude, omega, phase, offset : float
        Amplitude, angular frequency (rad/s), phase (rad) and offset of ``y_r``.
    """

    __pydantic_config__ = CONFIG
    kind: ClassVar[str] = "sinusoid"
    runtime: ClassVar[tuple[str, ...]] = ("amplitude", "omega", "phase", "offset")
    amplitude: Finite = 1.0
    omega: Finite = 0.5
    phase: Finite = 0.0
    offset: Finite = 0.0

    def expression(self, t: ca.SX) -> ca.SX:
        return self.offset + self.amplitude * ca.sin(self.omega * t + self.phase)


@dataclass(frozen=True)
class SumOfSinusoids(Reference):
    """``y_r = offset + sum_j a_j sin(omega_j t + phase_j)``.

    Parameters
    ----------
    amplitudes, omegas : sequence of float
        ``a_j`` and ``omega_j`` (rad/s), one per term.
    phases : sequence of float
        ``phase_j`` (rad), one per term; zeros by default.
    offset : float
        Constant added to the sum.
    """

    __pydantic_config__ = CONFIG
    kind: ClassVar[str] = "sum_of_sinusoids"
    runtime: ClassVar[tuple[str, ...]] = ("amplitudes", "omegas", "phases", "offset")
    amplitudes: Annotated[tuple[Finite, ...], Field(min_length=1)]
    omegas: Annotated[tuple[Finite, ...], Field(min_length=1)]
    phases: tuple[Finite, ...] = ()
    offset: Finite = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        a = self.amplitudes
        object.__setattr__(self, "phases", self.phases or (0.0,) * len(a))
        for name in ("omegas", "phases"):
            if len(getattr(self, name)) != len(a):
                raise ConfigError(
                    f"reference.{name}", f"expected {len(a)} entries (as many as amplitudes)"
                )

    def expression(self, t: ca.SX) -> ca.SX:
        terms = [
            a * ca.sin(w * t + p)
            for a, w, p in zip(self.amplitudes, self.omegas, self.phases, strict=True)
        ]
        return cast(ca.SX, self.offset + sum(terms))  # SX: at least one term


@dataclass(frozen=True)
class SmoothSteps(Reference):
    """Steps smoothed by ``tanh``: ``y_r = offset + sum_j h_j (1 + tanh((t - T_j)/tau))/2``.

    Parameters
    ----------
    times, heights : sequence of float
        Step times ``T_j`` (s) and heights ``h_j``, as many of each.
    tau : float
        Rise time scale of every step (s, > 0).
    offset : float
        Value before the first step.
    """

    __pydantic_config__ = CONFIG
    kind: ClassVar[str] = "smooth_steps"
    runtime: ClassVar[tuple[str, ...]] = ("times", "heights", "tau", "offset")
    times: Annotated[tuple[Finite, ...], Field(min_length=1)]
    heights: Annotated[tuple[Finite, ...], Field(min_length=1)]
    tau: Positive = 0.5
    offset: Finite = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if len(self.times) != len(self.heights):
            raise ConfigError("reference.heights", "times and heights need the same length >= 1")

    def expression(self, t: ca.SX) -> ca.SX:
        steps = [
            h * (1 + ca.tanh((t - T) / self.tau)) / 2
            for T, h in zip(self.times, self.heights, strict=True)
        ]
        return cast(ca.SX, self.offset + sum(steps))  # SX: at least one step


@dataclass(frozen=True)
class Polynomial(Reference):
    """``y_r = sum_j c_j t^j``.

    Parameters
    ----------
    coefficients : sequence of float
        ``c_0, c_1, ...``, lowest order first.
    """

    __pydantic_config__ = CONFIG
    kind: ClassVar[str] = "polynomial"
    runtime: ClassVar[tuple[str, ...]] = ("coefficients",)
    coefficients: Annotated[tuple[Finite, ...], Field(min_length=1)]

    def expression(self, t: ca.SX) -> ca.SX:
        return sum(c * t**j for j, c in enumerate(self.coefficients)) + 0 * t


@dataclass(frozen=True)
class ExpressionReference(Reference):
    """A reference written as an expression in ``t`` (string, parsed safely) or a callable.

    Parameters
    ----------
    spec : str, number or callable
        ``y_r(t)``, e.g. ``"sin(0.5*t) + 0.2*tanh(t - 10)"`` (the key ``expression`` in files).
    """

    __pydantic_config__ = CONFIG
    kind: ClassVar[str] = "expression"
    spec: Annotated[Expr, Field(alias="expression", description="y_r(t), an expression in t")]

    def __post_init__(self) -> None:  # (spec may be a callable: checked by its parse)
        fn = SymbolicFunction([self.spec], (1, 1), ("t",), "reference.expression", scalar=True)
        object.__setattr__(self, "_fn", fn)
        fn(ca.SX.sym("t"))
        fn.check_finite({"t": np.linspace(0.0, 100.0, 401)}, "t in [0, 100]")

    def expression(self, t: ca.SX) -> ca.SX:
        return self._fn(t)[0]  # type: ignore[attr-defined]

    def to_config(self) -> dict[str, Any]:
        cfg = self._fn.to_config()  # type: ignore[attr-defined]
        return {"type": "expression", "expression": cfg[0] if isinstance(cfg, Sequence) else cfg}


REFERENCE_TYPES: dict[str, type[Reference]] = {
    cls.kind: cls
    for cls in (Sinusoid, SumOfSinusoids, SmoothSteps, Polynomial, ExpressionReference)
}
"""The reference types by the ``type`` of configuration files."""
