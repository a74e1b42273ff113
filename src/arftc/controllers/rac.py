"""The RAC baseline: adaptive output-feedback failure compensation (Tang, Tao and Joshi 2005).

Kanellakopoulos-Krstic-Kokotovic adaptive backstepping with K-filters (constant
observer gain), an estimate ``rhohat`` of ``1/kappa_m`` with the sign of the
high-frequency gain KNOWN, failure-pattern parameters in theta (the same
``kappa``, ``mu``, ``nu`` blocks as ARFTC) with plain integral adaptation: no
robust term, no leakage, no Nussbaum gain. Same plant interface, same
K-filters and the same AD machinery as :class:`~arftc.controllers.ARFTC`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, final

import casadi as ca
import numpy as np

from .._fields import Finite, NonNegative
from ..core.parameters import RuntimeParameters
from .base import register_controller
from .kfilter_backstepping import (
    AdaptiveParameters,
    BuildContext,
    KFilterBackstepping,
    KnownSignParameters,
)

__all__ = ["RAC", "RACParameters"]


@dataclass(frozen=True)
class RACParameters(AdaptiveParameters, KnownSignParameters):
    """Design constants of the RAC baseline.

    Parameters
    ----------
    c, d, q, theta_hat0, zero_initial_errors, gamma_W, gamma_kappa, gamma_mu, gamma_nu, Gamma
        As in :class:`~arftc.controllers.kfilter_backstepping.AdaptiveParameters` (the
        same defaults as ARFTC).
    sign, l
        As in :class:`~arftc.controllers.kfilter_backstepping.KnownSignParameters`.
    gamma_rho : float
        Adaptation gain of ``rhohat``.
    rho_hat0 : float
        Initial estimate of ``1/kappa_m``.
    """

    gamma_rho: NonNegative = 1.0
    rho_hat0: Finite = 0.77


@final
@register_controller
@dataclass(frozen=True, eq=False)
class RAC(KFilterBackstepping):
    """Robust adaptive control baseline (known control sign, plain integral adaptation).

    For ``i = 1..rho``: ``z_1 = y - y_r``, ``z_i = v_{m,i} - rhohat y_r^(i-1) - alpha_{i-1}``;
    ``alpha_1 = rhohat alphabar_1``, ``alphabar_1 = -(c_1 + d_1) z_1 - omega_0 - omegabar^T thetahat``,
    ``rhohat' = -gamma sgn(kappa_m) (y_r' + alphabar_1) z_1``,
    ``tau_1 = (omega - rhohat (y_r' + alphabar_1) e_kappa_m) z_1``,
    ``tau_i = tau_{i-1} - (d alpha_{i-1}/dy) omega z_i``, ``thetahat' = Gamma tau_rho``,
    ``alpha_i = -z_{i-1} - (c_i + d_i (d alpha_{i-1}/dy)^2) z_i + (known part of alpha_{i-1}') + ...``
    (``-kappahat_m z_1`` for ``i = 2``) and ``u* = alpha_rho - v_{m,rho+1} + rhohat y_r^(rho)``.

    References
    ----------
    Tang, Tao and Joshi, Int. J. Adapt. Control Signal Process. 19(6), 2005 (the paper's ref. [19]);
    Krstic, Kanellakopoulos and Kokotovic, Nonlinear and Adaptive Control Design (1995), ch. 10;
    reading guide sect. 8.
    """

    name: ClassVar[str] = "RAC"
    logged: ClassVar[tuple[str, ...]] = ("theta_hat", "rho_hat", "l", "xi")

    params: RACParameters = field(default_factory=RACParameters)

    def _extra_blocks(self) -> tuple[tuple[str, tuple[int, int]], ...]:
        return (("rho_hat", (1, 1)), ("l", (1, 1)))

    def _runtime(self, ps: RuntimeParameters) -> dict[str, Any]:
        prm = self.params
        return {
            "gamma_rho": ps.scalar("gamma_rho", prm.gamma_rho),
            "sign": ps.scalar("sign", prm.sign),
        }

    def _step1(self, ctx: BuildContext) -> ca.SX:
        T, p = self._term, ctx.p
        c, d = p["c"], p["d"]
        rhat, z1, yr = ctx.s["rho_hat"], ctx.z[0], ctx.yr
        abar1 = (
            T("abar1.damping", -(c[0] + d[0]) * z1)
            + T("abar1.omega0", -ctx.omega0)
            + T("abar1.regressor", -ca.dot(ctx.omegabar, ctx.theta))
        )
        e_km = ca.DM.zeros(self.filters.n_theta)
        e_km[ctx.km] = 1.0
        ctx.tau = T("tau1.regressor", ctx.omega * z1) + T(
            "tau1.kappa_m", -rhat * (yr[1] + abar1) * e_km * z1
        )
        ctx.extra["rho_hat_dot"] = T(
            "rho_hat_dot", -p["gamma_rho"] * p["sign"] * (yr[1] + abar1) * z1
        )
        return T("alpha1.rho_hat", rhat * abar1)

    def _z_offset(self, ctx: BuildContext, i: int) -> Any:
        return self._term(f"z{i}.reference", ctx.s["rho_hat"] * ctx.yr[i - 1])

    def _step_terms(self, ctx: BuildContext, i: int, zi: ca.SX, dady: ca.SX) -> dict[str, Any]:
        return {"reference_rate": ctx.yr[i - 1] * ctx.extra["rho_hat_dot"]}

    def _u_star_terms(self, ctx: BuildContext) -> Any:
        rho = self.model.rho
        return self._term("u_star.reference", ctx.s["rho_hat"] * ctx.yr[rho])

    def _estimate_rates(self, ctx: BuildContext) -> dict[str, ca.SX]:
        l = ctx.s["l"]
        return {"theta_hat": ctx.G * ctx.tau, "rho_hat": ctx.extra["rho_hat_dot"], "l": 0 * l}

    def _initial_values(self) -> dict[str, Any]:
        """The configured ``rhohat(0)`` and the constant ``l``."""
        return {"rho_hat": self.params.rho_hat0, "l": self.params.l}

    def _initial_offset(self, i: int, yr0: np.ndarray) -> float:
        """``z_i(0) = v_{m,i} - rhohat y_r^(i-1) - alpha_{i-1} = 0``."""
        return self.params.rho_hat0 * float(yr0[i - 1])
