"""Every registered controller meets the controller contract (`arftc.testing.check_controller`)."""

from __future__ import annotations

import numpy as np
import pytest

from arftc.controllers import (
    ARFTC,
    CONTROLLER_TYPES,
    PID,
    RAC,
    SMC,
    ARFTCParameters,
    FixedGainBackstepping,
    FixedGainParameters,
    PIDParameters,
    RACParameters,
    SMCParameters,
)
from arftc.faults import FaultSchedule, LossOfEffectiveness, StuckActuator
from arftc.reference import Sinusoid
from arftc.testing import check_controller
from tests.plants import GRID, rho2_m1_span_plant, rho2_span_plant, rho3_span_plant

Q3 = (3.0, 4.0, 2.0)  # Hurwitz K-filter gain for n = 3
FACTORIES = {
    "ARFTC": lambda plant: ARFTC(
        plant.known,
        [GRID] * plant.n,
        ARFTCParameters(c=1.0, gamma_mu=2.0, gamma_nu=2.0, k0=2.0, q=Q3 if plant.n == 3 else None),
        stuck_basis=("sin(t)",),
    ),
    "RAC": lambda plant: RAC(
        plant.known,
        [GRID] * plant.n,
        RACParameters(c=1.0, gamma_mu=2.0, gamma_nu=2.0, q=Q3 if plant.n == 3 else None),
        stuck_basis=("sin(t)",),
    ),
    "FGB": lambda plant: FixedGainBackstepping(
        plant.known,
        [GRID] * plant.n,
        FixedGainParameters(c=1.0, q=Q3 if plant.n == 3 else None, theta_hat0={"kappa": 1.0}),
        stuck_basis=("sin(t)",),
    ),
    "PID": lambda plant: PID(plant.known, PIDParameters(kp=2.0, ki=1.0, kd=1.0, u_max=5.0)),
    "SMC": lambda plant: SMC(plant.known, SMCParameters(k=2.0, k_s=1.0, t_filter=0.1)),
}
PLANTS = {"rho2": rho2_span_plant, "rho2_m1": rho2_m1_span_plant, "rho3": rho3_span_plant}


def test_every_registered_controller_has_a_contract_case():
    assert set(CONTROLLER_TYPES) == set(FACTORIES)


@pytest.mark.parametrize("plant_name", list(PLANTS))
@pytest.mark.parametrize("ctrl_name", sorted(CONTROLLER_TYPES))
def test_controller_contract(ctrl_name, plant_name):
    plant = PLANTS[plant_name]()
    faults = FaultSchedule(
        (LossOfEffectiveness(1, 0.5, 0.6), StuckActuator(0, 0.8, 0.5, (0.3,), ("sin(t)",))),
        plant.q,
    )
    check_controller(
        lambda: FACTORIES[ctrl_name](plant),
        plant,
        Sinusoid(0.5, 0.5),
        faults,
        x0=np.linspace(0.1, -0.1, plant.n),
    )


def test_contract_catches_a_wrong_rate():
    """A controller whose alpha' disagrees with its own state flow fails the exactness rule."""
    from dataclasses import replace
    from functools import cached_property

    class Broken(ARFTC):
        @cached_property
        def _expr(self):
            e = self._build()
            wrong = tuple((lambda yd, r=r: 1.01 * r(yd)) for r in e.alpha_rates)
            return replace(e, alpha_rates=wrong)

    plant = rho3_span_plant()
    with pytest.raises(AssertionError, match="alpha'"):
        check_controller(
            lambda: Broken(plant.known, [GRID] * 3, ARFTCParameters(c=1.0, k0=2.0, q=Q3)),
            plant,
            Sinusoid(0.5, 0.5),
            x0=[0.1, 0.0, -0.1],
        )
