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
from arftc.controllers.ablations import ABLATIONS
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


def ablated(*names: str):
    """The ARFTC contract case with ``names`` removed (``theta_hat0`` nonzero, so a frozen
    block is frozen at a value that enters the law)."""

    def make(plant):
        prm = ARFTCParameters(
            c=1.0,
            gamma_mu=2.0,
            gamma_nu=2.0,
            k0=2.0,
            q=Q3 if plant.n == 3 else None,
            psi_hat0=0.1,
            theta_hat0={"W": 0.01, "kappa": 0.5, "mu": 0.1, "nu": 0.1},
            ablate=names,
        )
        return ARFTC(plant.known, [GRID] * plant.n, prm, stuck_basis=("sin(t)",))

    return make


#: Every ablation alone, and all of them at once.
VARIANTS = {name: ablated(name) for name in ABLATIONS} | {"all": ablated(*ABLATIONS)}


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


@pytest.mark.parametrize("plant_name", list(PLANTS))
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_ablation_contract(variant, plant_name):
    """Every ablation variant meets the contract (AD partials exact along the flow, ...)."""
    plant = PLANTS[plant_name]()
    faults = FaultSchedule(
        (LossOfEffectiveness(1, 0.5, 0.6), StuckActuator(0, 0.8, 0.5, (0.3,), ("sin(t)",))),
        plant.q,
    )
    check_controller(
        lambda: VARIANTS[variant](plant),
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


@pytest.mark.slow  # five symbolic builds and a campaign: ~20 s of CPU, minutes on a loaded machine
def test_every_controller_type_runs_from_files_set_and_campaign_variants(tmp_path):
    """Each type by name: `--set controller.type=...` on a built-in, a file round trip
    (`arftc show` output read back), and as a campaign variant (one draw, 2 s)."""
    from click.testing import CliRunner

    from arftc.cli import main
    from arftc.config.files import load_scenario, scenario_toml
    from arftc.config.scenario import scenario_from_dict, scenario_to_dict

    for name in sorted(CONTROLLER_TYPES):
        sc = load_scenario("paper-case2-v1", {"controller.type": name})
        assert sc.controller.to_config()["type"] == name
        d = scenario_to_dict(sc)
        again = scenario_from_dict(d)
        assert scenario_to_dict(again) == d
        assert again.controller.to_config() == sc.controller.to_config()
        (tmp_path / f"{name}.toml").write_text(scenario_toml(sc))
    variants = "\n".join(f'[variants.{n}]\n"controller.type" = "{n}"\n' for n in CONTROLLER_TYPES)
    spec = tmp_path / "camp.toml"
    spec.write_text(
        '[campaign]\nname = "types"\nbase = "paper-case2-v1"\nseed = 1\nruns = 1\njit = false\n'
        '[set]\n"simulation.t_final" = 2.0\n' + variants
    )
    res = CliRunner().invoke(
        main, ["campaign", str(spec), "--out", str(tmp_path / "c"), "--no-progress"]
    )
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(main, ["summarize", str(tmp_path / "c")])
    assert res.exit_code == 0, res.output
    for n in CONTROLLER_TYPES:
        assert n in res.output
    res = CliRunner().invoke(
        main,
        [
            "run",
            str(tmp_path / "PID.toml"),
            "--out",
            str(tmp_path / "r"),
            "--t-final",
            "2",
            "--set",
            "controller.kp=50",
        ],  # fmt: skip
    )
    assert res.exit_code == 0, res.output
