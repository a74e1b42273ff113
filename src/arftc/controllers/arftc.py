"""The ARFTC controller of sect. 3.3, eqs. (34)-(53), for any relative degree."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

from .._fields import CONFIG, Finite, NonNegative, PerStep, ThetaInit
from .._validation import ConfigError
from ..blocks.dynamic_gain import DynamicGain
from ..blocks.kfilters import KFilters
from ..blocks.nussbaum import Nussbaum
from ..blocks.rbf import RBFNetwork
from ..blocks.sigma import SwitchingSigma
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

__all__ = ["ARFTC", "ARFTCParameters"]


@dataclass(frozen=True)
class ARFTCParameters:
    """Design constants of the ARFTC controller (sect. 3.3 and sect. 4).

    Parameters
    ----------
    c : float or sequence
        ``c_i > 0``, step gains (eqs. 35, 43, 48).
    d : float or sequence
        ``d_i > 0``, damping of the observer error (``d_1 z_1``; ``d_i (d alpha/dy)^2 z_i``).
    delta : float or sequence
        ``delta_i > 0``, widths of the robust ``tanh`` terms (eq. 36).
    gamma_W, gamma_kappa, gamma_mu, gamma_nu : float
        Diagonal adaptation gains ``Gamma`` for the blocks of theta (eq. 33).
    Gamma : sequence of float, optional
        Full diagonal of ``Gamma`` (overrides the block gains).
    r_psi : float
        Adaptation gain of ``psihat`` (>= 0; 0 freezes it).
    sigma_psi : float
        Constant leakage on ``psihat`` (>= 0).
    sigma : SwitchingSigma
        Switching-sigma leakage on ``thetahat`` (eqs. 28-29).
    nussbaum : Nussbaum
        ``N(k)`` (eq. 5); ``k^2 cos k`` by default.
    dynamic_gain : DynamicGain
        Observer-gain law (eq. 14).
    q : sequence of float, optional
        K-filter gain with ``A - q c^T`` Hurwitz; default: the coefficients of
        ``(s + 1)^n`` (the paper's example sets ``q = (1, 1)``).
    k0, psi_hat0 : float
        Initial Nussbaum argument and robust-bound estimate.
    theta_hat0 : dict or sequence, optional
        Initial ``thetahat``: a full vector, or a dict of block values
        (``{"kappa": [1.0]}``); zeros elsewhere.
    zero_initial_errors : bool
        Start the ``v_m`` filter so that ``z_2(0) = ... = z_rho(0) = 0``.
    robust : bool
        Keep the ``psihat tanh`` robust terms (False removes them).

    References
    ----------
    Eqs. (28)-(29), (35), (43), (48), (52)-(53), (64); reading guide sects. 6, 7, 9.
    """

    __pydantic_config__ = CONFIG
    c: PerStep = (1.0, 12.0)
    d: PerStep = 0.5
    delta: PerStep = 0.5
    gamma_W: NonNegative = 0.5
    gamma_kappa: NonNegative = 1.0
    gamma_mu: NonNegative = 55.0
    gamma_nu: NonNegative = 55.0
    Gamma: tuple[NonNegative, ...] | None = None
    r_psi: NonNegative = 1.5
    sigma_psi: NonNegative = 0.05
    sigma: SwitchingSigma = field(default_factory=SwitchingSigma)
    nussbaum: Nussbaum = field(default_factory=Nussbaum)
    dynamic_gain: DynamicGain = field(default_factory=DynamicGain)
    q: tuple[Finite, ...] | None = None
    k0: Finite = float(np.pi)
    psi_hat0: NonNegative = 0.0
    theta_hat0: ThetaInit | None = None
    zero_initial_errors: bool = True
    robust: bool = True

    def __post_init__(self) -> None:
        for key in (
            "gamma_W",
            "gamma_kappa",
            "gamma_mu",
            "gamma_nu",
            "r_psi",
            "sigma_psi",
            "psi_hat0",
        ):
            v = getattr(self, key)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not np.isfinite(v)
                or v < 0
            ):
                raise ConfigError(f"controller.{key}", f"must be a finite number >= 0, got {v!r}")
        if not np.isfinite(self.k0):
            raise ConfigError("controller.k0", "must be finite")
        for key, typ in (
            ("sigma", SwitchingSigma),
            ("nussbaum", Nussbaum),
            ("dynamic_gain", DynamicGain),
        ):
            if not isinstance(getattr(self, key), typ):
                raise ConfigError(f"controller.{key}", f"must be a {typ.__name__}")

    def to_config(self) -> dict[str, Any]:
        th0 = theta_config(self.theta_hat0)
        return {
            "c": as_list(self.c),
            "d": as_list(self.d),
            "delta": as_list(self.delta),
            "gamma_W": self.gamma_W,
            "gamma_kappa": self.gamma_kappa,
            "gamma_mu": self.gamma_mu,
            "gamma_nu": self.gamma_nu,
            "Gamma": as_list(self.Gamma),
            "r_psi": self.r_psi,
            "sigma_psi": self.sigma_psi,
            "sigma0": self.sigma.sigma0,
            "M_theta": self.sigma.M,
            "sigma_smooth": self.sigma.smooth,
            "nussbaum": self.nussbaum.kind,
            "dynamic_gain": self.dynamic_gain.to_config(),
            "q": as_list(self.q),
            "k0": self.k0,
            "psi_hat0": self.psi_hat0,
            "theta_hat0": th0,
            "zero_initial_errors": self.zero_initial_errors,
            "robust": self.robust,
        }


@dataclass(frozen=True, eq=False)
class ARFTC(Controller):
    """Adaptive robust fault-tolerant controller (output feedback, unknown control sign).

    Backstepping over ``rho`` steps with K-filters (dynamic gain), RBF networks
    for the unknown ``f_i``, a Nussbaum gain at step 1, tuning functions for
    ``thetahat`` and ``psihat``, switching-sigma leakage and robust ``tanh`` terms:

    * step 1: ``alpha_1 = N(k) taubar_1``, ``k' = z_1 taubar_1``,
      ``taubar_1 = (c_1 + d_1) z_1 + omega_0 + omegabar^T thetahat - y_r' + psihat tanh(z_1/delta_1)``;
    * step i: ``z_i = v_{m,i} - alpha_{i-1}``, ``alpha_i`` cancels the known part of
      ``alpha_{i-1}'`` (by AD), damps ``(d alpha_{i-1}/dy)^2 z_i``, robustifies with
      ``psihat (d alpha_{i-1}/dy) tanh(z_i (d alpha_{i-1}/dy)/delta_i)``;
    * ``u* = alpha_rho - v_{m,rho+1}``, ``thetahat' = Gamma tau_rho``, ``psihat' = r_psi tau_rho,psi``;
      each actuator gets ``v_k = u*/beta_k(y)``.

    Parameters
    ----------
    model : KnownModel
        The designer's knowledge of the plant (never the true f, b, d).
    rbf : sequence of RBFNetwork or None
        One network per ``f_i``.
    params : ARFTCParameters
    stuck_basis : sequence
        Known signals of time-varying stuck failures (eq. 3), strings in ``t`` or callables.

    References
    ----------
    Sect. 3.3, eqs. (34)-(53); eq. (33) for theta; reading guide sect. 7.
    """

    model: KnownModel
    rbf: tuple[RBFNetwork | None, ...]
    params: ARFTCParameters = field(default_factory=ARFTCParameters)
    stuck_basis: tuple[Any, ...] = ()

    def __post_init__(self) -> None:
        rho = self.model.rho
        flt = build_filters(self.model, self.rbf, self.stuck_basis, self.params.q)
        object.__setattr__(self, "filters", flt)
        object.__setattr__(self, "_c", per_step("c", self.params.c, rho))
        object.__setattr__(self, "_d", per_step("d", self.params.d, rho))
        object.__setattr__(self, "_delta", per_step("delta", self.params.delta, rho))
        object.__setattr__(self, "_Gamma", gamma_diagonal(flt, self.params))
        object.__setattr__(
            self, "_theta0", theta_vector(flt, self.params.theta_hat0, "controller.theta_hat0")
        )

    filters: KFilters = field(init=False, repr=False)

    @property
    def rho(self) -> int:
        return self.model.rho

    @property
    def q(self) -> int:
        return self.model.q

    def theta_slices(self) -> dict[str, slice]:
        """Blocks of ``thetahat``: ``W``, ``kappa`` (``kappa_m..kappa_0``), ``mu``, ``nu``."""
        return self.filters.theta_slices()

    def layout(self) -> StateLayout:
        extra = (
            ("theta_hat", (self.filters.n_theta, 1)),
            ("psi_hat", (1, 1)),
            ("k", (1, 1)),
            ("l", (1, 1)),
        )
        return StateLayout(self.filters.layout().blocks + extra)

    @cached_property
    def _expr(self) -> ControllerExpressions:
        return self._build()

    def expressions(self) -> ControllerExpressions:
        return self._expr

    def _build(self) -> ControllerExpressions:
        prm, flt, model = self.params, self.filters, self.model
        n, m, rho = model.n, model.m, model.rho
        c, d, delta = self._c, self._d, self._delta  # type: ignore[attr-defined]
        G = ca.DM(self._Gamma)  # type: ignore[attr-defined]
        layout = self.layout()
        s = layout.symbols()
        t, y = ca.SX.sym("t"), ca.SX.sym("y")
        yr = ca.SX.sym("yr", rho + 1)
        theta, psi, k, l = s["theta_hat"], s["psi_hat"], s["k"], s["l"]
        robust = 1.0 if prm.robust else 0.0

        omega0, omega = flt.regressor(s, y)
        km = flt.kappa_m_index
        omegabar = ca.vertcat(omega[:km], 0, omega[km + 1 :])
        sigma = prm.sigma.of_vector(theta)
        filt0 = flt.derivative(s, y, l, 0.0, t)  # u* enters no alpha_{i-1}: checked below
        l_dot = prm.dynamic_gain.derivative(l, y)
        Fv = model.F(y)
        vm = s["v_kappa"][:, 0]
        Fvm = ca.mtimes(Fv, vm)
        u_rows = [s["v_kappa"][model.input_row(m - j), j] for j in range(m + 1)]

        T = self._term
        z1 = y - yr[0]
        taubar1 = (
            T("taubar1.damping", (c[0] + d[0]) * z1)
            + T("taubar1.omega0", omega0)
            + T("taubar1.regressor", ca.dot(omegabar, theta))
            + T("taubar1.reference", -yr[1])
            + T("taubar1.robust", robust * psi * ca.tanh(z1 / delta[0]))
        )
        N = prm.nussbaum(k)
        alpha = [T("alpha1.nussbaum", N * taubar1)]
        k_dot = T("k_dot", z1 * taubar1)
        tau = T("tau1.regressor", omegabar * z1) + T("tau1.leakage", -sigma * theta)
        tau_psi = T("tau_psi1.robust", robust * z1 * ca.tanh(z1 / delta[0])) + T(
            "tau_psi1.leakage", -prm.sigma_psi * psi
        )
        z = [z1]
        dtheta: list[ca.SX] = []  # d alpha_{i-1} / d thetahat, per earlier step
        dpsi: list[ca.SX] = []
        dady_all: list[ca.SX] = []
        for i in range(2, rho + 1):
            a_prev = alpha[-1]
            assert_independent(a_prev, u_rows, f"alpha_{i - 1}")
            zi = vm[i - 1] - a_prev
            dady = partial(a_prev, y)
            dady_all.append(dady)
            w = zi * dady
            th_i = ca.tanh(w / delta[i - 1])
            tau = tau + T(f"tau{i}.regressor", -omega * dady * zi)
            if i == 2:
                # kappa_m z_1 z_2 cross term, adapted (guide sect. 7)
                tau[km] += T("tau2.kappa_m", z1 * zi)
            tau_psi = tau_psi + T(f"tau_psi{i}.robust", robust * w * th_i)
            rates = {name: filt0[name] for name in filt0}
            rates.update(
                {"theta_hat": G * tau, "psi_hat": prm.r_psi * tau_psi, "k": k_dot, "l": l_dot}
            )
            B = known_rate(a_prev, s, rates, yr[: i + 1], t)
            coupling = theta[km] * z1 if i == 2 else z[-1]
            # tuning-function cross terms from the earlier steps' estimate derivatives
            cross_theta, cross_psi = ca.SX(0.0), ca.SX(0.0)
            for j, (dth, dps) in enumerate(zip(dtheta, dpsi, strict=True)):
                zj = z[j + 1]
                cross_theta -= zj * ca.mtimes(dth, G * omega) * dady
                cross_psi += robust * zj * dps * prm.r_psi * dady * th_i
            dtheta.append(partial(a_prev, theta))
            dpsi.append(partial(a_prev, psi))
            row = i - 1
            alpha_i = (
                T(f"alpha{i}.coupling", -coupling)
                - T(f"alpha{i}.damping", (c[i - 1] + d[i - 1] * dady**2) * zi)
                + T(f"alpha{i}.filter_q", flt.q_gain[row] * l ** (row + 1) * vm[0])
                - T(f"alpha{i}.filter_F", Fvm[row])
                + T(f"alpha{i}.regressor", dady * (omega0 + ca.dot(omega, theta)))
                + T(f"alpha{i}.known_rate", B)
                - T(f"alpha{i}.robust", robust * psi * dady * th_i)
                + T(f"alpha{i}.tuning_theta", cross_theta)
                + T(f"alpha{i}.tuning_psi", cross_psi)
            )
            z.append(zi)
            alpha.append(alpha_i)
        u_star = alpha[-1] - T("u_star.next_filter", vm[rho] if rho < n else ca.SX(0.0))

        filt = flt.derivative(s, y, l, u_star, t)
        rates = dict(filt)
        rates.update({"theta_hat": G * tau, "psi_hat": prm.r_psi * tau_psi, "k": k_dot, "l": l_dot})
        derivative = layout.flatten(rates)
        beta = model.beta(y)
        commands = ca.vertcat(*[u_star / beta[kk] for kk in range(model.q)])
        xhat = flt.state_estimate(s, theta)
        signals = {
            "z": ca.vertcat(*z),
            "alpha": ca.vertcat(*alpha),
            "u_star": u_star,
            "N": N,
            "xhat": xhat,
            "sigma": sigma,
            "taubar1": taubar1,
        }
        if dady_all:
            signals["dalpha_dy"] = ca.vertcat(*dady_all)

        return ControllerExpressions(
            t=t,
            y=y,
            yr=yr,
            state=s,
            state_flat=layout.flatten(s),
            derivative=derivative,
            u_star=u_star,
            commands=commands,
            signals=signals,
            alpha_rates=alpha_rates(alpha, y, s, rates, yr, t),
        )

    def init(self, t0: float, y0: float, yr0: np.ndarray) -> np.ndarray:
        """Initial state: zero filters, the configured estimates, ``l(0)``, ``k(0)``.

        With ``zero_initial_errors`` the ``v_m`` filter starts so that ``z_2(0) = ... = 0``.
        """
        values = {
            "theta_hat": self._theta0,  # type: ignore[attr-defined]
            "psi_hat": self.params.psi_hat0,
            "k": self.params.k0,
            "l": self.params.dynamic_gain.l0,
        }
        match = self.expressions() if self.params.zero_initial_errors else None
        return initial_state(self.layout(), values, match, t0, y0, yr0, lambda i: 0.0)

    def to_config(self) -> dict[str, Any]:
        return {
            "type": "ARFTC",
            **self.params.to_config(),
            **self.filters.to_config(),
        }
