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
from functools import cached_property
from typing import Annotated, Any, Literal

import casadi as ca
import numpy as np
from pydantic import Field

from .._fields import CONFIG, Finite, NonNegative, PerStep, ThetaInit
from .._validation import ConfigError
from ..blocks.kfilters import KFilters
from ..blocks.rbf import RBFNetwork
from ..plant import KnownModel
from ..simulate.layout import StateLayout
from ._common import (
    alpha_rates,
    as_list,
    build_filters,
    gamma_diagonal,
    initial_state,
    per_step,
    theta_config,
    theta_vector,
)
from .backstepping import assert_independent, known_rate, partial
from .base import Controller, ControllerExpressions

__all__ = ["RAC", "RACParameters"]


@dataclass(frozen=True)
class RACParameters:
    """Design constants of the RAC baseline.

    Parameters
    ----------
    c, d : float or sequence
        Step gains and nonlinear damping (as in ARFTC).
    gamma_W, gamma_kappa, gamma_mu, gamma_nu : float
        Diagonal of ``Gamma`` per theta block. ``Gamma`` overrides with a full diagonal.
    gamma_rho : float
        Adaptation gain of ``rhohat``.
    sign : {+1, -1}
        The KNOWN sign of ``kappa_m`` (the high-frequency gain).
    rho_hat0 : float
        Initial estimate of ``1/kappa_m``.
    l : float
        Constant observer gain ``l >= 1`` (``L = diag(l, ..., l^n)``).
    q : sequence, optional
        K-filter gain (``A - q c^T`` Hurwitz), default coefficients of ``(s+1)^n``.
    theta_hat0 : dict or sequence, optional
    zero_initial_errors : bool
        Start ``v_m`` so that ``z_2(0) = ... = z_rho(0) = 0``.
    """

    __pydantic_config__ = CONFIG
    c: PerStep = (1.0, 12.0)
    d: PerStep = 0.5
    gamma_W: NonNegative = 0.5
    gamma_kappa: NonNegative = 1.0
    gamma_mu: NonNegative = 55.0
    gamma_nu: NonNegative = 55.0
    Gamma: tuple[NonNegative, ...] | None = None
    gamma_rho: NonNegative = 1.0
    sign: Literal[1, -1] = 1
    rho_hat0: Finite = 0.77
    l: Annotated[float, Field(ge=1, allow_inf_nan=False)] = 3.0
    q: tuple[Finite, ...] | None = None
    theta_hat0: ThetaInit | None = None
    zero_initial_errors: bool = True

    def __post_init__(self) -> None:
        for key in ("gamma_W", "gamma_kappa", "gamma_mu", "gamma_nu", "gamma_rho"):
            v = getattr(self, key)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not np.isfinite(v)
                or v < 0
            ):
                raise ConfigError(f"controller.{key}", f"must be a finite number >= 0, got {v!r}")
        if self.sign not in (1, -1):
            raise ConfigError("controller.sign", "must be +1 or -1 (RAC needs the sign of kappa_m)")
        if not np.isfinite(self.rho_hat0):
            raise ConfigError("controller.rho_hat0", "must be finite")
        if not (np.isfinite(self.l) and self.l >= 1.0):
            raise ConfigError("controller.l", "must be >= 1")

    def to_config(self) -> dict[str, Any]:
        th0 = theta_config(self.theta_hat0)
        return {
            "c": as_list(self.c),
            "d": as_list(self.d),
            "gamma_W": self.gamma_W,
            "gamma_kappa": self.gamma_kappa,
            "gamma_mu": self.gamma_mu,
            "gamma_nu": self.gamma_nu,
            "Gamma": as_list(self.Gamma),
            "gamma_rho": self.gamma_rho,
            "sign": self.sign,
            "rho_hat0": self.rho_hat0,
            "l": self.l,
            "q": as_list(self.q),
            "theta_hat0": th0,
            "zero_initial_errors": self.zero_initial_errors,
        }


@dataclass(frozen=True, eq=False)
class RAC(Controller):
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

    model: KnownModel
    rbf: tuple[RBFNetwork | None, ...]
    params: RACParameters = field(default_factory=RACParameters)
    stuck_basis: tuple[Any, ...] = ()
    filters: KFilters = field(init=False, repr=False)

    def __post_init__(self) -> None:
        rho = self.model.rho
        flt = build_filters(self.model, self.rbf, self.stuck_basis, self.params.q)
        object.__setattr__(self, "filters", flt)
        object.__setattr__(self, "_c", per_step("c", self.params.c, rho))
        object.__setattr__(self, "_d", per_step("d", self.params.d, rho))
        object.__setattr__(self, "_Gamma", gamma_diagonal(flt, self.params))
        object.__setattr__(
            self, "_theta0", theta_vector(flt, self.params.theta_hat0, "controller.theta_hat0")
        )

    @property
    def rho(self) -> int:
        return self.model.rho

    @property
    def q(self) -> int:
        return self.model.q

    def theta_slices(self) -> dict[str, slice]:
        return self.filters.theta_slices()

    def layout(self) -> StateLayout:
        extra = (("theta_hat", (self.filters.n_theta, 1)), ("rho_hat", (1, 1)), ("l", (1, 1)))
        return StateLayout(self.filters.layout().blocks + extra)

    @cached_property
    def _expr(self) -> ControllerExpressions:
        return self._build()

    def expressions(self) -> ControllerExpressions:
        return self._expr

    def _build(self) -> ControllerExpressions:
        prm, flt, model = self.params, self.filters, self.model
        n, m, rho = model.n, model.m, model.rho
        c, d = self._c, self._d  # type: ignore[attr-defined]
        G = ca.DM(self._Gamma)  # type: ignore[attr-defined]
        layout = self.layout()
        s = layout.symbols()
        t, y = ca.SX.sym("t"), ca.SX.sym("y")
        yr = ca.SX.sym("yr", rho + 1)
        theta, rhat, l = s["theta_hat"], s["rho_hat"], s["l"]
        omega0, omega = flt.regressor(s, y)
        km = flt.kappa_m_index
        omegabar = ca.vertcat(omega[:km], 0, omega[km + 1 :])
        filt0 = flt.derivative(s, y, l, 0.0, t)
        Fvm = ca.mtimes(model.F(y), s["v_kappa"][:, 0])
        vm = s["v_kappa"][:, 0]
        u_rows = [s["v_kappa"][model.input_row(m - j), j] for j in range(m + 1)]

        T = self._term
        z1 = y - yr[0]
        abar1 = (
            T("abar1.damping", -(c[0] + d[0]) * z1)
            + T("abar1.omega0", -omega0)
            + T("abar1.regressor", -ca.dot(omegabar, theta))
        )
        alpha = [T("alpha1.rho_hat", rhat * abar1)]
        rhat_dot = T("rho_hat_dot", -prm.gamma_rho * prm.sign * (yr[1] + abar1) * z1)
        e_km = ca.DM.zeros(flt.n_theta)
        e_km[km] = 1.0
        tau = T("tau1.regressor", omega * z1) + T(
            "tau1.kappa_m", -rhat * (yr[1] + abar1) * e_km * z1
        )
        z = [z1]
        dtheta: list[ca.SX] = []
        for i in range(2, rho + 1):
            a_prev = alpha[-1]
            assert_independent(a_prev, u_rows, f"alpha_{i - 1}")
            zi = vm[i - 1] - T(f"z{i}.reference", rhat * yr[i - 1]) - a_prev
            dady = partial(a_prev, y)
            tau = tau + T(f"tau{i}.regressor", -omega * dady * zi)
            rates = dict(filt0)
            rates.update({"theta_hat": G * tau, "rho_hat": rhat_dot, "l": 0 * l})
            B = known_rate(a_prev, s, rates, yr[: i + 1], t)
            B_rho = yr[i - 1] * rhat_dot
            coupling = theta[km] * z1 if i == 2 else z[-1]
            cross_theta = ca.SX(0.0)
            for j, dth in enumerate(dtheta):
                cross_theta -= z[j + 1] * ca.mtimes(dth, G * omega) * dady
            dtheta.append(partial(a_prev, theta))
            row = i - 1
            alpha_i = (
                T(f"alpha{i}.coupling", -coupling)
                - T(f"alpha{i}.damping", (c[i - 1] + d[i - 1] * dady**2) * zi)
                + T(f"alpha{i}.filter_q", flt.q_gain[row] * l ** (row + 1) * vm[0])
                - T(f"alpha{i}.filter_F", Fvm[row])
                + T(f"alpha{i}.regressor", dady * (omega0 + ca.dot(omega, theta)))
                + T(f"alpha{i}.known_rate", B)
                + T(f"alpha{i}.reference_rate", B_rho)
                + T(f"alpha{i}.tuning_theta", cross_theta)
            )
            z.append(zi)
            alpha.append(alpha_i)
        u_star = (
            alpha[-1]
            - T("u_star.next_filter", vm[rho] if rho < n else ca.SX(0.0))
            + T("u_star.reference", rhat * yr[rho])
        )
        rates = dict(flt.derivative(s, y, l, u_star, t))
        rates.update({"theta_hat": G * tau, "rho_hat": rhat_dot, "l": 0 * l})
        beta = model.beta(y)
        commands = ca.vertcat(*[u_star / beta[k] for k in range(model.q)])
        signals = {
            "z": ca.vertcat(*z),
            "alpha": ca.vertcat(*alpha),
            "u_star": u_star,
            "xhat": flt.state_estimate(s, theta),
        }

        return ControllerExpressions(
            t=t,
            y=y,
            yr=yr,
            state=s,
            state_flat=layout.flatten(s),
            derivative=layout.flatten(rates),
            u_star=u_star,
            commands=commands,
            signals=signals,
            alpha_rates=alpha_rates(alpha, y, s, rates, yr, t),
        )

    def init(self, t0: float, y0: float, yr0: np.ndarray) -> np.ndarray:
        """Initial state; with ``zero_initial_errors``, ``z_i(0) = v_{m,i} - rhohat y_r^(i-1) - alpha_{i-1} = 0``."""
        values = {"theta_hat": self._theta0, "rho_hat": self.params.rho_hat0, "l": self.params.l}  # type: ignore[attr-defined]
        match = self.expressions() if self.params.zero_initial_errors else None
        yr = np.asarray(yr0, dtype=float).ravel()
        return initial_state(
            self.layout(), values, match, t0, y0, yr, lambda i: self.params.rho_hat0 * yr[i - 1]
        )

    def to_config(self) -> dict[str, Any]:
        return {"type": "RAC", **self.params.to_config(), **self.filters.to_config()}
