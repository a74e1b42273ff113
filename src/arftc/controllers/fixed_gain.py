"""Fixed-gain output-feedback backstepping on the K-filters: the template with no adaptation.

The same K-filters (constant observer gain), the same error coordinates and the same
AD-derived known part of ``alpha_{i-1}'`` as :class:`~arftc.controllers.RAC`, but every
estimate is a constant: a nominal ``thetahat`` (``theta_hat0``, never adapted: ``Gamma``
is structurally zero, so no tuning-function term exists) and a fixed estimate
``sign * rho_hat`` of ``1/kappa_m`` with the sign of the high-frequency gain told. What is
left is certainty-equivalence backstepping with the designer's nominal parameters: the
baseline that shows what adaptation buys.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, final

import casadi as ca
import numpy as np

from .._fields import Positive
from ..core.parameters import RuntimeParameters
from .base import register_controller
from .kfilter_backstepping import BuildContext, KFilterBackstepping, KnownSignParameters

__all__ = ["FixedGainBackstepping", "FixedGainParameters"]


@dataclass(frozen=True)
class FixedGainParameters(KnownSignParameters):
    """Design constants of fixed-gain backstepping (every one a runtime parameter but ``q``).

    Parameters
    ----------
    c, d, q, zero_initial_errors, sign, l
        As in :class:`~arftc.controllers.kfilter_backstepping.KnownSignParameters`.
    rho_hat : float
        ``> 0``, the fixed estimate of ``|1/kappa_m|``; the law uses ``sign * rho_hat``.
    theta_hat0 : dict or sequence, optional
        The nominal theta (constant), zeros where not given.
    """

    rho_hat: Positive = 0.77


@final
@register_controller
@dataclass(frozen=True, eq=False)
class FixedGainBackstepping(KFilterBackstepping):
    """Certainty-equivalence output-feedback backstepping with constant estimates.

    With ``r = sign * rho_hat`` and the constant ``thetahat``: ``z_1 = y - y_r``,
    ``z_i = v_{m,i} - r y_r^(i-1) - alpha_{i-1}``,
    ``alpha_1 = r alphabar_1``, ``alphabar_1 = -(c_1 + d_1) z_1 - omega_0 - omegabar^T thetahat``,
    ``alpha_i = -z_{i-1} - (c_i + d_i (d alpha_{i-1}/dy)^2) z_i + (known part of alpha_{i-1}') + ...``
    (``-kappahat_m z_1`` for ``i = 2``), ``u* = alpha_rho - v_{m,rho+1} + r y_r^(rho)``;
    ``thetahat' = 0``. With the true theta and ``r = 1/kappa_m`` and no disturbance,
    ``V = z^T z / 2 + sum_i xtilde^T P xtilde / d_i`` decays at least like ``exp(-2 c_0 t)``
    (Krstic et al. 1995, sect. 7.2; ``c_0 = min c_i``).

    References
    ----------
    Krstic, Kanellakopoulos and Kokotovic, Nonlinear and Adaptive Control Design (1995),
    sects. 7.2 and 10.1 (the non-adaptive observer backstepping); the template of eqs.
    (31)-(53) with every adaptation removed; reading guide sect. 8.
    """

    name: ClassVar[str] = "FGB"
    logged: ClassVar[tuple[str, ...]] = ("theta_hat", "l", "xi")
    adaptive: ClassVar[bool] = False

    params: FixedGainParameters = field(default_factory=FixedGainParameters)

    def _extra_blocks(self) -> tuple[tuple[str, tuple[int, int]], ...]:
        return (("l", (1, 1)),)

    def _runtime(self, ps: RuntimeParameters) -> dict[str, Any]:
        prm = self.params
        return {"r": ps.scalar("sign", prm.sign) * ps.scalar("rho_hat", prm.rho_hat)}

    def _step1(self, ctx: BuildContext) -> ca.SX:
        T, p = self._term, ctx.p
        c, d, z1 = p["c"], p["d"], ctx.z[0]
        abar1 = (
            T("abar1.damping", -(c[0] + d[0]) * z1)
            + T("abar1.omega0", -ctx.omega0)
            + T("abar1.regressor", -ca.dot(ctx.omegabar, ctx.theta))
        )
        ctx.tau = ca.SX.zeros(self.filters.n_theta)  # nothing is adapted
        return T("alpha1.rho_hat", p["r"] * abar1)

    def _z_offset(self, ctx: BuildContext, i: int) -> Any:
        return self._term(f"z{i}.reference", ctx.p["r"] * ctx.yr[i - 1])

    def _u_star_terms(self, ctx: BuildContext) -> Any:
        return self._term("u_star.reference", ctx.p["r"] * ctx.yr[self.model.rho])

    def _estimate_rates(self, ctx: BuildContext) -> dict[str, ca.SX]:
        return {"theta_hat": ca.SX.zeros(self.filters.n_theta), "l": ca.SX(0.0)}

    def _initial_values(self) -> dict[str, Any]:
        """The constant observer gain ``l``."""
        return {"l": self.params.l}

    def _initial_offset(self, i: int, yr0: np.ndarray) -> float:
        """``z_i(0) = v_{m,i} - r y_r^(i-1) - alpha_{i-1} = 0``."""
        return self.params.sign * self.params.rho_hat * float(yr0[i - 1])
