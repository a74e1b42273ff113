"""The runnable scenario (arftc.scenarios): checks made when it is built."""

from __future__ import annotations

import warnings
from dataclasses import replace

import pytest
from click.testing import CliRunner

from arftc import (
    FaultSchedule,
    HorizonWarning,
    LossOfEffectiveness,
    Scenario,
    SimulationOptions,
)
from arftc.cli import main
from arftc.scenarios.builtin import get_builtin


def _with_horizon(t_final: float, loss_first: bool = True) -> Scenario:
    sc = get_builtin("paper-case2-v1")  # u1 stuck from 30 s; a loss of u2 added at 5 s
    loe = LossOfEffectiveness(actuator=1, onset=5.0, eta=0.5)
    given = (loe, *sc.faults.faults) if loss_first else (*sc.faults.faults, loe)
    faults = FaultSchedule(given, sc.plant.q)
    opts = SimulationOptions(**{**sc.options.to_config(), "t_final": t_final})
    return replace(sc, faults=faults, options=opts)


@pytest.mark.parametrize("t_final", [20.0, 30.0])  # at t_final: it would act on no interval
@pytest.mark.parametrize("loss_first", [True, False])  # named as given, not in onset order
def test_a_fault_after_the_horizon_warns_naming_it(t_final, loss_first):
    with pytest.warns(HorizonWarning) as seen:
        _with_horizon(t_final, loss_first)
    assert [str(w.message) for w in seen] == [
        f"faults[{int(loss_first)}].onset = 30 s is not before simulation.t_final = "
        f"{t_final:g} s: this fault never acts"
    ]


def test_faults_inside_the_horizon_do_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _with_horizon(30.5)


@pytest.mark.filterwarnings("default::arftc.HorizonWarning")  # (the suite ignores it)
def test_validate_reports_it_as_a_warning_and_still_accepts_the_file():
    res = CliRunner().invoke(main, ["validate", "paper-case2-v1", "--set", "simulation.t_final=20"])
    assert res.exit_code == 0
    assert "warning: faults[0].onset = 30 s is not before" in res.stderr


def test_a_signal_the_loop_does_not_have_is_refused_when_the_scenario_is_built():
    res = CliRunner().invoke(
        main, ["validate", "paper-case2-v1", "--set", 'simulation.signals=["z", "nope"]']
    )
    assert res.exit_code == 2
    assert "simulation.signals: unknown signal 'nope'; this loop has default, all," in res.output
    ok = CliRunner().invoke(
        main, ["validate", "paper-case2-v1", "--set", 'simulation.signals=["z"]']
    )
    assert ok.exit_code == 0, ok.output


def test_the_repr_is_a_one_line_summary():
    from arftc.scenarios.builtin import get_builtin

    assert repr(get_builtin("paper-case2-v1")) == (
        "Scenario('paper-case2-v1', plant n=2 rho=2 q=2, controller ARFTC, "
        "faults [stuck u1 at 30 s], reference sinusoid, t in [0, 60])"
    )
    long = repr(get_builtin("endurance-cycles-v1"))
    assert long.count(" at ") == 4 and "... (48 in all)" in long and len(long) < 300


def test_the_parts_reprs_show_what_they_are_not_every_centre():
    from arftc.scenarios.builtin import get_builtin

    sc = get_builtin("paper-case2-v1")
    assert "SymbolicFunction(plant.f: ['3*y^2 + 1.2*y - sin(y)', 'y^3 + y^2 - y'])" in repr(
        sc.plant
    )
    ctrl = repr(sc.controller)
    assert ctrl.count("RBFNetwork(25 centres evenly on [-4, 4], width 1)") == 2
    assert "k0=3.14159" in ctrl and len(ctrl) < 1000  # (the 2 x 25 centres made it 2 KB)


def test_a_rac_scenario_describes_its_own_constants():
    """RAC's description says its sign, rho_hat(0) and l (computed from its parameters),
    and that the preset label is that of the ARFTC set whose shared constants it takes."""
    from arftc.scenarios.paper import paper_rac_parameters, paper_scenario

    text = paper_scenario(2, controller="RAC").description
    p = paper_rac_parameters()
    assert f"known sign +1, rho_hat(0) = {p.rho_hat0:g}, l = {p.l:g}" in text
    assert "shared constants from the ARFTC set" in text
