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


@pytest.mark.parametrize(
    ("t0", "y0", "named"),
    [
        (float("nan"), 0.0, "sample time t0 = nan"),
        (float("inf"), 0.0, "sample time t0 = inf"),
        (0.0, float("nan"), "measurement y0 = nan at t0 = 0.0"),
        (0.0, float("-inf"), "measurement y0 = -inf at t0 = 0.0"),
    ],
)
def test_stepwise_refuses_a_non_finite_first_sample(t0, y0, named):
    """A bad first reading is refused, by reset and by a first step, and leaves no state."""
    sc = paper_scenario(1)
    ctl = StepwiseController(sc.controller, sc.reference)
    with pytest.raises(ValueError, match=named):
        ctl.reset(t0, y0)
    first = named.replace("t0", "t").replace("y0", "y")
    with pytest.raises(ValueError, match=first):
        ctl.step(t0, y0)  # the first sample resets: named as step's arguments
    assert ctl.state is None and ctl.t is None and ctl.y is None
    # the next good sample starts the controller as if the bad one never came
    fresh = StepwiseController(sc.controller, sc.reference)
    assert np.array_equal(ctl.step(0.0, 0.1), fresh.step(0.0, 0.1))
    assert np.array_equal(ctl.state, fresh.state)


def test_stepwise_refuses_bad_samples_and_keeps_its_state():
    """A NaN/inf time stamp, a time in the past or a NaN reading: ValueError, state unchanged."""
    sc = paper_scenario(1)
    ctl = StepwiseController(sc.controller, sc.reference)
    ref = StepwiseController(sc.controller, sc.reference)
    for c in (ctl, ref):
        c.reset(0.0, 0.0)
        c.step(1e-3, 0.01)
    assert ctl.state is not None
    kept = (ctl.state.copy(), ctl.t, ctl.y)
    bad = [
        (float("nan"), 0.02, r"non-finite sample time t = nan \(last sample at 0.001\)"),
        (float("inf"), 0.02, "non-finite sample time t = inf"),
        (float("-inf"), 0.02, "non-finite sample time t = -inf"),
        (5e-4, 0.02, "samples must be in time order: t = 0.0005 after 0.001"),
        (2e-3, float("nan"), "non-finite measurement y = nan at t = 0.002"),
        (2e-3, float("inf"), "non-finite measurement y = inf at t = 0.002"),
    ]
    for t, y, named in bad:
        with pytest.raises(ValueError, match=named):
            ctl.step(t, y)
        assert np.array_equal(ctl.state, kept[0]) and (ctl.t, ctl.y) == kept[1:]
    # the loop goes on: the next good sample integrates the whole interval from 0.001
    v = ctl.step(2e-3, 0.02)
    assert np.all(np.isfinite(v))
    assert np.array_equal(v, ref.step(2e-3, 0.02))
    assert np.array_equal(ctl.state, ref.state)


def test_sampled_plant_refuses_bad_samples_and_keeps_its_state():
    """Times in the past or non-finite, commands of the wrong length or non-finite: refused."""
    sc = paper_scenario(2)
    v = np.ones(sc.plant.q)
    plant = SampledPlant(sc.plant, sc.faults, sc.x0)
    ref = SampledPlant(sc.plant, sc.faults, sc.x0)
    for p in (plant, ref):
        p.advance(0.010, v)
    kept = (plant.x.copy(), plant.t)
    bad = [
        (0.005, v, "samples must be in time order: t_next = 0.005 after 0.01"),
        (float("nan"), v, r"non-finite sample time t_next = nan \(plant at t = 0.01\)"),
        (float("inf"), v, "non-finite sample time t_next = inf"),
        (0.020, [1.0, 2.0, 3.0], "commands v must have q = 2 entries .*, got 3"),
        (0.020, [1.0], "commands v must have q = 2 entries .*, got 1"),
        (0.020, [float("nan"), 1.0], r"non-finite commands v = \[nan  1\.\] at t_next = 0.02"),
        (0.020, [1.0, float("-inf")], "non-finite commands v"),
    ]
    for t_next, u, named in bad:
        with pytest.raises(ValueError, match=named):
            plant.advance(t_next, u)
        assert np.array_equal(plant.x, kept[0]) and plant.t == kept[1]
    with pytest.raises(ValueError, match="commands v must have q = 2 entries .*, got 3"):
        plant.actuator_outputs([1.0, 2.0, 3.0])
    # a sample at the plant's own time is no step; then the loop goes on unchanged
    assert plant.advance(0.010, v) == plant.y and np.array_equal(plant.x, kept[0])
    assert plant.advance(0.020, v) == ref.advance(0.020, v)
    assert np.array_equal(plant.x, ref.x) and plant.t == ref.t == 0.020


def test_sampled_plant_keeps_its_state_when_the_integrator_fails_past_a_breakpoint():
    """A failure in the segment after a fault onset leaves x and t as before the call."""
    sc = paper_scenario(2)  # the stuck failure at 30 s is a breakpoint
    v = np.ones(sc.plant.q)
    plant = SampledPlant(sc.plant, sc.faults, sc.x0, t0=29.99)
    kept = (plant.x.copy(), plant.t)
    step, calls = plant._step, []

    def failing(*args):
        calls.append(args)
        if len(calls) == 2:
            raise RuntimeError("CVode returned CV_CONV_FAILURE")
        return step(*args)

    plant._step = failing
    with pytest.raises(RuntimeError, match="CV_CONV_FAILURE"):
        plant.advance(30.01, v)
    assert len(calls) == 2  # [29.99, 30] integrated, then [30, 30.01] failed
    assert np.array_equal(plant.x, kept[0]) and plant.t == kept[1]


def test_compiled_steps_give_the_same_commands():
    """``jit=True``: the compiled step and commands round like the CasADi VM (no FMA)."""
    sc = paper_scenario(1, controller="RAC")
    plain = StepwiseController(sc.controller, sc.reference)
    fast = StepwiseController(sc.controller, sc.reference, jit=True)
    plant = SampledPlant(sc.plant, sc.faults, sc.x0)
    v = plain.reset(0.0, plant.y)
    assert np.array_equal(v, fast.reset(0.0, plant.y))
    for k in range(1, 201):
        t = k * 1e-3
        y = plant.advance(t, v)
        v = plain.step(t, y)
        np.testing.assert_allclose(fast.step(t, y), v, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fast.state, plain.state, rtol=1e-12, atol=1e-12)
