"""The step-wise controller API against the continuous-time simulation."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from arftc.realtime import SampledPlant, StepwiseController
from arftc.scenarios.paper import paper_arftc_parameters, paper_scenario
from arftc.simulate.integrate import SimulationOptions


@pytest.mark.slow  # ~17 s: 36 000 Python-level controller steps
def test_stepwise_1khz_matches_continuous_case2():
    """Paper Case 2 closed sample by sample at 1 kHz (ZOH): RMS z1 within 5% of continuous.

    Horizon 36 s (the stuck failure is at 30 s). Sampled-data constants Gamma_mu = Gamma_nu = 3:
    with the default 55 the tuning-function term makes d u*/dy ~ 2e6 and no 1 kHz loop is stable
    (docs/stepwise.md). Measured difference 0.01%.
    """
    T, dt = 36.0, 1e-3
    sc = paper_scenario(2, params=replace(paper_arftc_parameters(), gamma_mu=3.0, gamma_nu=3.0))
    cont = sc.run(options=SimulationOptions(t_final=T, dt=dt))
    ctl = StepwiseController(sc.controller, sc.reference)
    plant = SampledPlant(sc.plant, sc.faults, sc.x0)
    t = np.round(np.arange(0.0, T + dt / 2, dt), 9)
    y = np.empty_like(t)
    y[0] = plant.y
    v = ctl.reset(0.0, y[0])
    for k in range(1, t.size):
        y[k] = plant.advance(t[k], v)
        v = ctl.step(t[k], y[k])
    z1 = y - np.sin(0.5 * t)
    late = t >= 5.0
    rms_step = np.sqrt(np.mean(z1[late] ** 2))
    rms_cont = np.sqrt(np.mean(cont.z1[cont.t >= 5.0] ** 2))
    assert rms_step == pytest.approx(rms_cont, rel=0.05)
    assert np.all(np.isfinite(ctl.state))
    est = ctl.estimates()
    assert est["l"] >= 1.0 and set(est) >= {"theta_hat", "k", "psi_hat", "xi"}
    # the stuck actuator really is stuck in the sampled plant
    assert plant.actuator_outputs(v)[0] == pytest.approx(6.0 + np.sin(T))


def test_stepwise_rejects_out_of_order_samples():
    sc = paper_scenario(1)
    ctl = StepwiseController(sc.controller, sc.reference)
    ctl.reset(1.0, 0.0)
    with pytest.raises(ValueError, match="time order"):
        ctl.step(0.5, 0.0)
    with pytest.raises(ValueError, match="non-finite"):
        ctl.step(1.1, float("nan"))


def test_stepwise_commands_before_the_first_sample_say_so():
    sc = paper_scenario(1)
    ctl = StepwiseController(sc.controller, sc.reference)
    for ask in (ctl.commands, ctl.estimates):
        with pytest.raises(RuntimeError, match=r"call reset\(t0, y0\) or step"):
            ask()
    v = ctl.step(0.0, 0.1)  # the first sample resets
    assert v.shape == (sc.plant.q,) and np.all(np.isfinite(v))
    assert np.array_equal(ctl.commands(), v)
