"""python-control interop: arftc blocks interconnected in python-control reproduce arftc's run."""

from __future__ import annotations

import numpy as np
import pytest

from arftc.scenarios.paper import paper_scenario
from arftc.simulate.integrate import SimulationOptions
from tests.optional import requires

pytestmark = requires("control")


@pytest.mark.slow  # (python-control's interconnection, ~5 s; CI's slow set)
def test_interconnected_blocks_match_arftc():
    import control

    from arftc.interop.python_control import controller_system, plant_system

    sc = paper_scenario(1)
    T = 1.5
    ref = sc.run(options=SimulationOptions(t_final=T, dt=0.01))
    P = plant_system(sc.plant, sc.faults)
    C = controller_system(sc.controller, sc.reference)
    loop = control.interconnect([P, C], inplist=[], outlist=["plant.y"], name="loop")
    s0 = sc.controller.init(0.0, sc.x0[0], sc.reference(0.0, 2)[:, 0])
    X0 = np.concatenate([sc.x0, s0])
    resp = control.input_output_response(
        loop, ref.t, 0, X0, solve_ivp_method="RK45", solve_ivp_kwargs={"rtol": 1e-8, "atol": 1e-10}
    )
    y = np.asarray(resp.outputs).ravel()
    assert np.max(np.abs(y - ref["y"])) < 1e-4
    assert P.ninputs == 2 and C.noutputs == 2 and C.nstates == s0.size
