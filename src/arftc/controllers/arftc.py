"""The ARFTC controller of sect. 3.3, eqs. (34)-(53), for any relative degree."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal, final

import casadi as ca
import numpy as np

from .._fields import Finite, NonNegative, PerStep
from ..blocks.dynamic_gain import DynamicGain
from ..blocks.nussbaum import Nussbaum
from ..blocks.sigma import SwitchingSigma
from ..core.parameters import RuntimeParameters
from ._common import per_step
from .ablations import ABLATIONS, Ablation, KnownSign, check_ablate
from .backstepping import partial
from .base import register_controller
from .kfilter_backstepping import AdaptiveParameters, BuildContext, KFilterBackstepping

__all__ = ["ARFTC", "ARFTCParameters"]


@dataclass(frozen=True)
class ARFTCParameters(AdaptiveParameters):
    """Design constants of the ARFTC controller (sect. 3.3 and sect. 4).

    Parameters
    ----------
    c, d, q, theta_hat0, zero_initial_errors, gamma_W, gamma_kappa, gamma_mu, gamma_nu, Gamma
        As in :class:`~arftc.controllers.kfilter_backstepping.AdaptiveParameters`.
    damping : {"constant", "observer_gain_weighted"}
        ``"constant"`` (default): the damping gains are ``d_i``. ``"observer_gain_weighted"``:
        they are ``d_i l^p`` (``p = damping_exponent``), the l-weighted term of eqs. (35), (39)
        with which the Young cross term ``xtilde_2^2 / (4 d_i l^p)`` stays inside the K-filter
        budget ``(l/2) |xbar|^2`` of eq. (26) for every ``l`` (docs/paper-map.md, reading 10).
    damping_exponent : float
        ``p`` of the weighted damping (``2 mu + 1`` with the mu of eq. 19; default 3, mu = 1).
    delta : float or sequence
        ``delta_i > 0``, widths of the robust ``tanh`` terms (eq. 36).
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
    k0, psi_hat0 : float
        Initial Nussbaum argument and robust-bound estimate.
    robust : bool
        Keep the ``psihat tanh`` robust terms (False removes them; ``psihat`` keeps its
        leakage dynamics).
    ablate : sequence of str
        Mechanisms removed, names of :data:`~arftc.controllers.ablations.ABLATIONS`
        (``rbf_learning``, ``robust_term``, ``switching_sigma``, ``dynamic_gain``,
        ``nussbaum``, ``failure_compensation``); any combination, everything else kept.
    known_sign : KnownSign
        Sign, gain and start of the ``rhohat`` estimate that replaces ``N(k)`` when
        ``"nussbaum"`` is ablated (unused otherwise).

    References
    ----------
    Eqs. (28)-(29), (35), (43), (48), (52)-(53), (64); reading guide sects. 6, 7, 9;
    ``docs/ablations.md`` for the ablations.
    """

    damping: Literal["constant", "observer_gain_weighted"] = "constant"
    damping_exponent: NonNegative = 3.0
    delta: PerStep = 0.5
    r_psi: NonNegative = 1.5
    sigma_psi: NonNegative = 0.05
    sigma: SwitchingSigma = field(default_factory=SwitchingSigma)
    nussbaum: Nussbaum = field(default_factory=Nussbaum)
    dynamic_gain: DynamicGain = field(default_factory=DynamicGain)
    k0: Finite = float(np.pi)
    psi_hat0: NonNegative = 0.0
    robust: bool = True
    ablate: tuple[Ablation, ...] = ()
    known_sign: KnownSign = field(default_factory=KnownSign)

    def __post_init__(self) -> None:
        object.__setattr__(self, "ablate", check_ablate(self.ablate))  # (its messages name both)
        super().__post_init__()


@final
@register_controller
@dataclass(frozen=True, eq=False)
class ARFTC(KFilterBackstepping):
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

    ``params.ablate`` removes named mechanisms (:mod:`arftc.controllers.ablations`): a
    removed adaptation law keeps its state block with derivative zero, and the frozen
    entries of ``Gamma`` are zero in the tuning-function cross terms too, so the design's
    identity holds for every variant.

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

    name: ClassVar[str] = "ARFTC"
    logged: ClassVar[tuple[str, ...]] = ("theta_hat", "psi_hat", "k", "l", "xi")

    params: ARFTCParameters = field(default_factory=ARFTCParameters)

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "_delta", per_step("delta", self.params.delta, self.model.rho))

    def _off(self, mechanism: str) -> bool:
        """Whether ``mechanism`` (a name of ``ABLATIONS``) is removed in this variant."""
        assert mechanism in ABLATIONS, mechanism
        return mechanism in self.params.ablate

    def _extra_blocks(self) -> tuple[tuple[str, tuple[int, int]], ...]:
        rho = (("rho_hat", (1, 1)),) if self._off("nussbaum") else ()
        return (("psi_hat", (1, 1)), ("k", (1, 1)), ("l", (1, 1)), *rho)

    def logged_blocks(self) -> tuple[str, ...]:
        return self.logged + (("rho_hat",) if self._off("nussbaum") else ())

    def _frozen_theta(self) -> tuple[str, ...]:
        """Blocks of theta whose adaptation this variant removes."""
        rbf = ("W",) if self._off("rbf_learning") else ()
        fc = ("kappa", "mu", "nu") if self._off("failure_compensation") else ()
        return rbf + fc

    def _lift(self, ps: RuntimeParameters) -> tuple[Any, dict[str, Any]]:
        flt, p = super()._lift(ps)
        frozen = self._frozen_theta()
        if frozen:
            # zero rows of Gamma: thetahat' = 0 there, and the cross terms use the same Gamma
            keep = np.ones(self.filters.n_theta)
            for name, sl in self.theta_slices().items():
                if name in frozen:
                    keep[sl] = 0.0
            G = p["Gamma"]
            p["Gamma"] = ca.vertcat(*[G[i] if keep[i] else 0.0 for i in range(keep.size)])
        return flt, p

    def _runtime(self, ps: RuntimeParameters) -> dict[str, Any]:
        prm = self.params
        out = {
            "delta": ps.vector("delta", self._delta),  # type: ignore[attr-defined]
            "r_psi": ps.scalar("r_psi", prm.r_psi),
            "sigma_psi": ps.scalar("sigma_psi", prm.sigma_psi),
            "sigma": ps.lift(prm.sigma, "sigma", ("sigma0", "M")),
            "dynamic_gain": ps.lift(prm.dynamic_gain, "dynamic_gain", ("kappa",)),
        }
        if prm.damping == "observer_gain_weighted":
            out["damping_exponent"] = ps.scalar("damping_exponent", prm.damping_exponent)
        if self._off("nussbaum"):
            out["known_sign"] = ps.lift(prm.known_sign, "known_sign", ("sign", "gamma"))
        return out

    def _step1(self, ctx: BuildContext) -> ca.SX:
        prm, T, p = self.params, self._term, ctx.p
        c, d, delta = p["c"], p["d"], p["delta"]
        psi, k, theta = ctx.s["psi_hat"], ctx.s["k"], ctx.theta
        robust = 1.0 if prm.robust and not self._off("robust_term") else 0.0
        z1 = ctx.z[0]
        dw = self._damping_weight(ctx)
        taubar1 = (
            T("taubar1.damping", (c[0] + (d[0] if dw is None else d[0] * dw)) * z1)
            + T("taubar1.omega0", ctx.omega0)
            + T("taubar1.regressor", ca.dot(ctx.omegabar, theta))
            + T("taubar1.reference", -ctx.yr[1])
            + T("taubar1.robust", robust * psi * ca.tanh(z1 / delta[0]))
        )
        if self._off("nussbaum"):
            # known sign: alpha_1 = -rhohat taubar_1, rhohat' = gamma sgn(kappa_m) z_1 taubar_1
            ks = p["known_sign"]
            N = -ctx.s["rho_hat"]
            ctx.extra["rho_hat_dot"] = T("rho_hat_dot", ks.gamma * ks.sign * z1 * taubar1)
            k_dot = 0.0 * k
        else:
            N = prm.nussbaum(k)
            k_dot = T("k_dot", z1 * taubar1)
        off_sigma = self._off("switching_sigma")
        sigma = ca.SX(0.0) if off_sigma else p["sigma"].of_vector(theta)
        ctx.tau = T("tau1.regressor", ctx.omegabar * z1) + T("tau1.leakage", -sigma * theta)
        l = ctx.s["l"]
        ctx.extra.update(
            robust=robust,
            k_dot=k_dot,
            l_dot=0.0 * l if self._off("dynamic_gain") else p["dynamic_gain"].derivative(l, ctx.y),
            tau_psi=T("tau_psi1.robust", robust * z1 * ca.tanh(z1 / delta[0]))
            + T("tau_psi1.leakage", -p["sigma_psi"] * psi),
            dpsi=[],  # d alpha_{i-1} / d psihat, per earlier step
        )
        # N: the step-1 gain in use (N(k), or -rhohat in the known-sign variant)
        ctx.signals.update(N=N, sigma=sigma, taubar1=taubar1)
        return T("alpha1.known_sign" if self._off("nussbaum") else "alpha1.nussbaum", N * taubar1)

    def _damping_weight(self, ctx: BuildContext) -> Any:
        """``l^p`` for the observer-gain-weighted damping, None for constant ``d_i``."""
        if self.params.damping == "observer_gain_weighted":
            return ctx.s["l"] ** ctx.p["damping_exponent"]
        return None

    def _step_terms(self, ctx: BuildContext, i: int, zi: ca.SX, dady: ca.SX) -> dict[str, Any]:
        T, ex = self._term, ctx.extra
        psi = ctx.s["psi_hat"]
        w = zi * dady
        th_i = ca.tanh(w / ctx.p["delta"][i - 1])
        if i == 2:
            # kappa_m z_1 z_2 cross term, adapted (guide sect. 7)
            ctx.tau[ctx.km] += T("tau2.kappa_m", ctx.z[0] * zi)
        ex["tau_psi"] = ex["tau_psi"] + T(f"tau_psi{i}.robust", ex["robust"] * w * th_i)
        cross_psi = ca.SX(0.0)
        for j, dps in enumerate(ex["dpsi"]):
            cross_psi += ex["robust"] * ctx.z[j + 1] * dps * ctx.p["r_psi"] * dady * th_i
        ex["dpsi"].append(partial(ctx.alpha[-1], psi))
        return {"robust": -ex["robust"] * psi * dady * th_i, "tuning_psi": cross_psi}

    def _estimate_rates(self, ctx: BuildContext) -> dict[str, ca.SX]:
        ex = ctx.extra
        psi = ctx.s["psi_hat"]
        rates = {
            "theta_hat": ctx.G * ctx.tau,
            "psi_hat": 0.0 * psi if self._off("robust_term") else ctx.p["r_psi"] * ex["tau_psi"],
            "k": ex["k_dot"],
            "l": ex["l_dot"],
        }
        if self._off("nussbaum"):
            rates["rho_hat"] = ex["rho_hat_dot"]
        return rates

    def _initial_values(self) -> dict[str, Any]:
        """The configured ``psihat(0)``, ``k(0)``, ``l(0)`` (and ``rhohat(0)``)."""
        out = {
            "psi_hat": self.params.psi_hat0,
            "k": self.params.k0,
            "l": self.params.dynamic_gain.l0,
        }
        if self._off("nussbaum"):
            out["rho_hat"] = self.params.known_sign.rho_hat0
        return out
