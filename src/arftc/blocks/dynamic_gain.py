"""The dynamic observer gain ``l(t)`` of eq. (14)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, Literal

import casadi as ca
import numpy as np
from pydantic import Field

from .._fields import CONFIG, Expr, Positive, check_fields, config_of
from .._functions import SymbolicFunction
from .._validation import ConfigError

__all__ = ["DynamicGain"]


@dataclass(frozen=True)
class DynamicGain:
    """Update law of the observer gain ``l`` in ``L = diag(l, l^2, ..., l^n)``.

    Laws (``gamma(y) >= 0``, ``kappa > 0``):

    * ``"bounded"`` (default): ``l' = l (kappa (1 - l) + gamma(y))``, a Praly-type law
      whose equilibrium is ``1 + gamma(y)/kappa``; the reading of eq. (14) with a
      lost superscript.
    * ``"literal"``: ``l' = -kappa l + kappa + l gamma(y)``, eq. (14) as the OCR prints
      it; it grows without bound whenever ``gamma(y) > kappa`` persists.
    * ``"constant"``: ``l' = 0`` (the constant-gain K-filters of the RAC baseline).

    Both non-constant laws keep ``l >= 1`` from ``l(0) >= 1``.

    Parameters
    ----------
    law : {"bounded", "literal", "constant"}
        One of the laws above.
    kappa : float
        ``kappa`` (> 0).
    gamma : expression string, callable or number
        ``gamma(y)``, must be >= 0 (checked on a grid).
    l0 : float
        Initial gain ``l(0) >= 1``.

    References
    ----------
    Eq. (14); reading guide sect. 4.
    """

    __pydantic_config__ = CONFIG
    law: Literal["bounded", "literal", "constant"] = "bounded"
    kappa: Positive = 0.5
    gamma: Expr = "y^2"
    l0: Annotated[float, Field(ge=1, allow_inf_nan=False)] = 1.0

    def __post_init__(self) -> None:
        check_fields(self, "dynamic_gain", skip=("gamma",))  # (a callable from Python)
        fn = SymbolicFunction([self.gamma], (1, 1), ("y",), "dynamic_gain.gamma", scalar=True)
        object.__setattr__(self, "_gamma_fn", fn)
        y = ca.SX.sym("y")
        g = ca.Function("g", [y], [fn(y)])
        grid = np.linspace(-10, 10, 2001)
        vals = np.array(g.map(grid.size)(grid.reshape(1, -1))).ravel()
        if not np.all(np.isfinite(vals)) or vals.min() < -1e-12:
            raise ConfigError(
                "dynamic_gain.gamma", "gamma(y) must be finite and >= 0 (checked on [-10, 10])"
            )

    def gamma_of(self, y: Any) -> Any:
        return self._gamma_fn(y)[0]  # type: ignore[attr-defined]

    def derivative(self, l: Any, y: Any) -> Any:
        if self.law == "constant":
            return 0 * l
        g = self.gamma_of(y)
        if self.law == "bounded":
            return l * (self.kappa * (1 - l) + g)
        return -self.kappa * l + self.kappa + l * g

    def to_config(self) -> dict[str, Any]:
        gcfg = self._gamma_fn.to_config()  # type: ignore[attr-defined]
        return config_of(self) | {"gamma": gcfg[0] if isinstance(gcfg, list) else gcfg}
