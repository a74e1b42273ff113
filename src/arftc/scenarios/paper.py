"""The paper's application example, sect. 4, eqs. (63)-(65), as built-in scenarios.

Plant (n = 2, m = 0, rho = 2, q = 2)::

    x1' = x2 + f1(y) + a1 y + a2 sin(y) + Delta_1
    x2' = a3 y^2 + a4 y + y x2 + f2(y) + b1 beta1(y) u1 + b2 beta2(y) u2 + Delta_2

with a1 = 1.2, a2 = -1, a3 = 1, a4 = -1, b = (1, 0.3), beta_k = 1 + |y cos y|,
f1 = 3 y^2, f2 = y^3 (readings of the OCR, guide sect. 8). The a-terms are
unknown-parameter times known-basis; here they are part of the unknown
functions the RBF networks learn (phi0 = 0), so the controller knows only
F(y) = [[0, 0], [0, y]] and beta(y). Cases: 1 no failure; 2 u1 stuck at
6 + 2 (0.5 sin t) from t = 30 s; 3 = 2 plus Delta_1 = 0.5 sin 3t,
Delta_2 = 0.3 sin 5t. y_r = sin(0.5 t), x(0) = (0, 1).
"""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any, TypeVar

import numpy as np

from ..blocks.dynamic_gain import DynamicGain
from ..blocks.nussbaum import Nussbaum
from ..blocks.rbf import RBFNetwork
from ..blocks.sigma import SwitchingSigma
from ..controllers.arftc import ARFTC, ARFTCParameters
from ..controllers.kfilter_backstepping import AdaptiveParameters, KFilterBackstepping
from ..controllers.rac import RAC, RACParameters
from ..faults import FaultSchedule, StuckActuator
from ..plant import Plant
from ..reference import Sinusoid
from ..simulate.integrate import SimulationOptions
from .scenario import Scenario

__all__ = [
    "PRESETS",
    "PRESET_LABELS",
    "arftc_step1_gain",
    "paper_arftc_parameters",
    "paper_plant",
    "paper_rac_parameters",
    "paper_scenario",
    "rac_step1_gain",
]

STUCK_SIGNAL = "0.5*sin(t)"
PRESETS = ("default", "printed", "gain-matched")
#: What each constant set is, for labels (``arftc list``/``show``, descriptions, reports).
PRESET_LABELS = {
    "default": "constants tuned by hand, not eq. (64): k(0) = pi, Gamma_mu = Gamma_nu = 55",
    "printed": "the paper's printed constants, eq. (64), where usable",
    "gain-matched": "hand-tuned ARFTC; RAC's step-1 gain matched to ARFTC's |N(k0)| (c1 + d1)",
}


def paper_plant(case: int = 1, *, negate_b: bool = False) -> Plant:
    """The plant of eq. (63); ``case == 3`` adds the disturbances of Fig. 4."""
    sgn = -1.0 if negate_b else 1.0
    dist: list[Any] = ["0.5*sin(3*t)", "0.3*sin(5*t)"] if case == 3 else [0.0, 0.0]
    return Plant(
        n=2,
        rho=2,
        q=2,
        b=[[sgn * 1.0, sgn * 0.3]],
        f=["3*y^2 + 1.2*y - sin(y)", "y^3 + y^2 - y"],
        phi0=[0.0, 0.0],
        F=[[0.0, 0.0], [0.0, "y"]],
        beta=["1 + abs(y*cos(y))", "1 + abs(y*cos(y))"],
        disturbance=dist,
        name="paper-example",
    )


def paper_faults(case: int) -> FaultSchedule:
    """Case 2/3: actuator 1 stuck at ``6 + 2 * 0.5 sin t`` from t = 30 s (eq. 65)."""
    faults = []
    if case in (2, 3):
        faults.append(
            StuckActuator(
                actuator=0, onset=30.0, value=6.0, amplitudes=(2.0,), signals=(STUCK_SIGNAL,)
            )
        )
    return FaultSchedule(tuple(faults), 2)


PAPER_GRID = RBFNetwork.grid(-4.0, 4.0, 25, 1.0)
"""The paper's network per ``f_i``: 25 nodes evenly spaced on [-4, 4], width 1 (sect. 4);
also the default of scenario files."""


def paper_rbf() -> tuple[RBFNetwork, RBFNetwork]:
    """:data:`PAPER_GRID` for each of f1 and f2."""
    return (PAPER_GRID, PAPER_GRID)


def paper_arftc_parameters(preset: str = "default") -> ARFTCParameters:
    """Design constants: the tuned defaults or the paper's as printed (eq. 64).

    ``default`` (reading guide sect. 9): c = (1, 12), d = 0.5, delta = 0.5,
    Gamma_W = 0.5, Gamma_kappa = 1, Gamma_mu = Gamma_nu = 55, r_psi = 1.5,
    sigma_psi = 0.05, sigma0 = 0.1, M = 30, gamma(y) = y^2 (bounded law,
    kappa = 0.5), thetahat(0) = 0, l(0) = 1, k(0) = pi, z_2(0) = 0.

    ``printed``: the values of eq. (64) where they can be used: c = (1, 12),
    delta = (0.5, 5), k(0) = 0, r_psi = 1.5, kappa = 0.5, q = (1, 1),
    gamma(y) = 16 y^2 (the printed "16y" must be >= 0), Gamma mapped as
    W: 0.5, kappa, mu, nu: 1 (the trailing 1s), thetahat(0) mapped as
    kappa_0 = 5, mu = (-0.4, 0.4), nu = (-0.5, 0.5), W = 0, no z_2(0) matching.
    """
    if preset == "default":
        return ARFTCParameters(q=(1.0, 1.0))
    if preset == "printed":
        return ARFTCParameters(
            c=(1.0, 12.0),
            d=0.5,
            delta=(0.5, 5.0),
            gamma_W=0.5,
            gamma_kappa=1.0,
            gamma_mu=1.0,
            gamma_nu=1.0,
            r_psi=1.5,
            sigma_psi=0.05,
            sigma=SwitchingSigma(0.1, 30.0),
            nussbaum=Nussbaum("k2cos"),
            dynamic_gain=DynamicGain("bounded", 0.5, "16*y^2", 1.0),
            q=(1.0, 1.0),
            k0=0.0,
            theta_hat0={"kappa": [5.0], "mu": [-0.4, 0.4], "nu": [-0.5, 0.5]},
            zero_initial_errors=False,
        )
    if preset == "gain-matched":
        return paper_arftc_parameters("default")
    raise ValueError(f"unknown preset {preset!r}; choose from {PRESETS}")


def step1(v: Any) -> float:
    """The step-1 entry of a per-step constant (``c``, ``d``: a scalar or one value per step)."""
    return float(np.atleast_1d(np.asarray(v, dtype=float)).ravel()[0])


def arftc_step1_gain(p: ARFTCParameters) -> float:
    """ARFTC's step-1 gain at the start, ``|N(k0)| (c1 + d1)`` (``alpha_1 = N(k) taubar_1``)."""
    return abs(float(p.nussbaum(p.k0))) * (step1(p.c) + step1(p.d))


def rac_step1_gain(p: RACParameters) -> float:
    """RAC's step-1 gain at the start, ``|rhohat(0)| (c1 + d1)`` (``alpha_1 = rhohat alphabar_1``)."""
    return abs(float(p.rho_hat0)) * (step1(p.c) + step1(p.d))


def paper_rac_parameters(preset: str = "default") -> RACParameters:
    """RAC constants by the fairness rule: every constant the two designs share (the fields
    of :class:`~arftc.controllers.kfilter_backstepping.AdaptiveParameters`: c, d, q,
    thetahat(0), the Gamma blocks, ``zero_initial_errors``) equals ARFTC's.

    RAC-only: the known sign (+1), rhohat(0) = 1/(b1 + b2) = 0.77 (the healthy 1/kappa_0,
    a generous start), gamma_rho = 1 and the constant observer gain l = 3 (l = 1 was poorly
    damped).
    """
    a = paper_arftc_parameters("default" if preset == "gain-matched" else preset)
    shared = {f.name: getattr(a, f.name) for f in fields(AdaptiveParameters)}
    rac = RACParameters(**shared, gamma_rho=1.0, sign=1, rho_hat0=0.77, l=3.0)
    if preset == "gain-matched":
        c1 = arftc_step1_gain(a) / abs(rac.rho_hat0) - step1(rac.d)
        return replace(rac, c=(c1, *tuple(rac.c)[1:]))
    return rac


def paper_scenario(
    case: int = 1,
    preset: str = "default",
    *,
    controller: str = "ARFTC",
    negate_b: bool = False,
    params: ARFTCParameters | RACParameters | None = None,
    options: SimulationOptions | None = None,
) -> Scenario:
    """A built-in scenario of the paper's example with the ARFTC (or RAC) controller."""
    if case not in (1, 2, 3):
        raise ValueError("case must be 1, 2 or 3")
    plant = paper_plant(case, negate_b=negate_b)
    ctrl: ARFTC | RAC
    what = PRESET_LABELS[preset]
    if controller == "ARFTC":
        prm = params or paper_arftc_parameters(preset)
        assert isinstance(prm, ARFTCParameters)
        ctrl = ARFTC(plant.known, paper_rbf(), prm, stuck_basis=(STUCK_SIGNAL,))
    elif controller == "RAC":
        rprm = params or paper_rac_parameters(preset)
        assert isinstance(rprm, RACParameters)
        ctrl = RAC(plant.known, paper_rbf(), rprm, stuck_basis=(STUCK_SIGNAL,))
        what = (  # (the label names ARFTC's constants: k(0) is none of RAC's)
            f"known sign {rprm.sign:+d}, rho_hat(0) = {rprm.rho_hat0:g}, l = {rprm.l:g}, "
            f"the shared constants from the ARFTC set: {what}"
        )
    else:
        raise ValueError(f"controller must be 'ARFTC' or 'RAC', got {controller!r}")
    suffix = "" if controller == "ARFTC" else "-rac"
    suffix += "" if preset == "default" else f"-{preset}"
    suffix += "-negb" if negate_b else ""
    return Scenario(
        id=f"paper-case{case}{suffix}-v1",
        plant=plant,
        controller=ctrl,
        reference=Sinusoid(1.0, 0.5),
        faults=paper_faults(case),
        x0=(0.0, 1.0),
        options=options or SimulationOptions(t_final=60.0, dt=0.01),
        description=f"Paper example, Case {case}, {controller}: {what}"
        + (" with b negated" if negate_b else ""),
    )


def with_params(s: Scenario, **changes: Any) -> Scenario:
    """A copy of a paper scenario with some ARFTC constants changed."""
    ctrl = s.controller
    assert isinstance(ctrl, (ARFTC, RAC))
    return replace(s, controller=_with_params(ctrl, **changes))


_C = TypeVar("_C", bound=KFilterBackstepping)


def _with_params(ctrl: _C, **changes: Any) -> _C:
    new = replace(ctrl.params, **changes)
    return type(ctrl)(ctrl.model, ctrl.rbf, new, ctrl.stuck_basis)
