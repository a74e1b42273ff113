"""The controller interface: named integrated state, ``init`` and ``derivative``."""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

from ..core.layout import StateLayout
from ..core.registry import registrar

__all__ = ["CONTROLLER_TYPES", "Controller", "ControllerExpressions", "register_controller"]


@dataclass(frozen=True)
class ControllerExpressions:
    """Symbolic controller: everything as SX in the symbols ``t, y, yr, state``.

    Attributes
    ----------
    t, y : SX
        Time and the measured output.
    yr : SX
        ``[y_r, y_r', ..., y_r^(rho)]``.
    state : dict[str, SX]
        One symbol per named state block.
    state_flat : SX
        The blocks concatenated in layout order.
    derivative : SX
        Time derivative of ``state_flat``.
    u_star : SX
        The control law ``u*``.
    commands : SX
        Actuator commands ``v_k = u* / beta_k(y)``.
    signals : dict[str, SX]
        Named internal signals (z, alpha, N(k), xhat, ...), for logging only.
    alpha_rates : list of callables
        ``alpha_rates[i](ydot)`` gives the total time derivative of ``alpha_{i+1}``
        along the true ``y'`` (diagnostic for the derivative-exactness check).
    params : SX
        The runtime parameters: symbols of the design constants the expressions
        depend on (see :class:`arftc.core.parameters.RuntimeParameters`).
    param_values : ndarray
        Their values for this controller.
    param_names : tuple of str
        Their key paths (``controller.c[1]``, ``controller.sigma.M``, ...).
    """

    t: ca.SX
    y: ca.SX
    yr: ca.SX
    state: dict[str, ca.SX]
    state_flat: ca.SX
    derivative: ca.SX
    u_star: ca.SX
    commands: ca.SX
    signals: dict[str, ca.SX]
    alpha_rates: tuple[Any, ...] = ()
    params: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    param_values: np.ndarray = field(default_factory=lambda: np.zeros(0))
    param_names: tuple[str, ...] = ()

    @cached_property
    def alpha_rate_function(self) -> ca.Function | None:
        """``(t, y, yr, state, p, ydot) -> [d alpha_i / dt]`` along a given ``y'`` (None
        without stabilising functions); built once per build, which campaigns share."""
        if not self.alpha_rates:
            return None
        ydot = ca.SX.sym("ydot")
        rates = ca.vertcat(*[r(ydot) for r in self.alpha_rates])
        inputs = [self.t, self.y, self.yr, self.state_flat, self.params, ydot]
        return ca.Function("alpha_rates", inputs, [rates])

    def function(self, name: str, outputs: list[Any], *, parametric: bool = False) -> ca.Function:
        """``ca.Function`` of ``(t, y, yr, state)`` -> ``outputs`` (the one controller wrapper).

        With ``parametric=True`` the function takes the runtime parameters as a fifth
        input ``p`` (one compiled structure for every value of the constants);
        otherwise this controller's values are substituted.
        """
        inputs = [self.t, self.y, self.yr, self.state_flat, self.params]
        fn = ca.Function(name, inputs, outputs)
        if parametric:
            return fn
        sub = fn(*inputs[:4], ca.DM(self.param_values))
        return ca.Function(name, inputs[:4], list(sub) if isinstance(sub, (list, tuple)) else [sub])


class Controller(abc.ABC):
    """A dynamic output-feedback controller ``s' = f(t, y, s, y_r^(.))``, ``v = g(.)``.

    Subclasses keep every estimate, filter and gain in the integrated state,
    named by :meth:`layout`; none is a hidden mutable attribute.
    """

    @property
    @abc.abstractmethod
    def rho(self) -> int: ...

    @property
    @abc.abstractmethod
    def q(self) -> int: ...

    @abc.abstractmethod
    def layout(self) -> StateLayout:
        """Named blocks of the controller state."""

    @abc.abstractmethod
    def expressions(self) -> ControllerExpressions:
        """The symbolic controller (built once, cached)."""

    @abc.abstractmethod
    def init(self, t0: float, y0: float, yr0: np.ndarray) -> np.ndarray:
        """Initial controller state (flat, layout order)."""

    @abc.abstractmethod
    def to_config(self) -> dict[str, Any]:
        """JSON-serialisable description of the design."""

    def logged_blocks(self) -> tuple[str, ...]:
        """State blocks the simulator logs as signals of the result (estimates, gains)."""
        return ()

    def _term(self, name: str, value: Any) -> Any:
        """Every named term of the law passes through here on its way into the sum.

        The identity of the design is exact term by term; subclasses may override
        this to remove or alter one named term (ablations, and the tests that show a
        wrong sign of any single term breaks the Lyapunov identity). Names are
        ``"<quantity>.<term>"`` with the step number, e.g. ``"alpha3.robust"``.
        """
        return value

    def derivative(
        self, t: float, y: float, state: np.ndarray, yr: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Numeric ``(s', v)`` at one sample (for step-wise use and tests)."""
        e = self.expressions()
        fn = _numeric_fn(self, e)
        ds, v = fn(t, y, yr, state)
        return np.asarray(ds).ravel(), np.asarray(v).ravel()


def _numeric_fn(ctrl: Controller, e: ControllerExpressions) -> ca.Function:
    cache = ctrl.__dict__.setdefault("_numeric_cache", {})
    if "deriv" not in cache:
        cache["deriv"] = e.function("ctrl", [e.derivative, e.commands])
    return cache["deriv"]


CONTROLLER_TYPES: dict[str, type[Controller]] = {}
"""Registered controller types by their configuration ``type`` (the class's ``name``)."""


register_controller = registrar(CONTROLLER_TYPES, "name", "controller")
"""Class decorator: add a controller type to :data:`CONTROLLER_TYPES` under its ``name``."""
