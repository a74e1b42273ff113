"""The intermittent fault (`arftc.faults.intermittent`): a fault in force on [onset, end) only."""

from __future__ import annotations

import numpy as np
import pytest

from arftc._validation import ConfigError
from arftc.config.errors import ScenarioError
from arftc.config.files import apply_overrides
from arftc.config.scenario import scenario_from_dict, scenario_to_dict
from arftc.faults import FAULT_TYPES, FaultSchedule, LossOfEffectiveness, StuckActuator
from arftc.faults.float import FloatingActuator
from arftc.faults.intermittent import Intermittent
from arftc.simulate.integrate import cache_info
from tests.fault_cases import applied_u, case2

V = [0.8, -2.0]


def test_float_from_onset_to_end_then_healthy():
    f = Intermittent(1, onset=4.0, end=7.0, fault={"type": "float"})
    for t, u1 in ((3.9, -2.0), (4.0, 0.0), (6.99, 0.0), (7.0, -2.0), (20.0, -2.0)):
        np.testing.assert_array_equal(applied_u([f], 2, t, V), [0.8, u1])
    s = FaultSchedule((f,), 2)
    assert s.breakpoints(100.0) == [4.0, 7.0]
    assert s.mode_flags(5.0).tolist() == [0, FloatingActuator.mode] and s.mode_flags(
        7.0
    ).tolist() == [0, 0]
    assert s.first_onset == 4.0 and f.class_violation() is None and s.outside_class == ()


def test_after_the_end_the_covered_fault_or_the_next_one_is_in_force():
    loe = LossOfEffectiveness(1, onset=2.0, eta=0.5)
    blip = Intermittent(1, onset=4.0, end=7.0, fault={"type": "stuck", "value": 3.0})
    assert applied_u([loe, blip], 2, 5.0, V)[1] == 3.0
    assert applied_u([loe, blip], 2, 7.5, V)[1] == -1.0  # 0.5 * v: the LOE is back
    hard = StuckActuator(1, onset=7.0, value=-4.0)
    assert applied_u([blip, hard], 2, 7.0, V)[1] == -4.0  # "then another fault"
    assert applied_u([blip, hard], 2, 6.0, V)[1] == 3.0


def test_the_wrapped_fault_gives_effect_values_and_class():
    f = Intermittent(0, onset=1.0, end=2.0, fault=StuckActuator(5, 99.0, value=2.5))
    assert f.fault == StuckActuator(0, 1.0, value=2.5)  # actuator and onset are the wrapper's
    assert f.values() == (2.5,) and f.effect().offset == 2.5 and f.mode == StuckActuator.mode
    s = FaultSchedule((f,), 2)
    assert s.effects(1.5)[0].removes_actuator and not s.effects(2.0)[0].removes_actuator
    with pytest.raises(ConfigError) as exc:
        Intermittent(0, 1.0, end=2.0, fault={"type": "sign_reversal", "eta": 0.5})
    assert exc.value.field == "fault.outside_class"
    rev = Intermittent(0, 1.0, end=2.0, fault={"type": "sign_reversal"}, outside_class=True)
    assert "sign_reversal" in FaultSchedule((rev,), 2).outside_class[0]


@pytest.mark.parametrize(
    ("kw", "key"),
    [
        ({"end": 1.0}, "fault.end"),
        ({"fault": {"type": "stuck", "valu": 1.0}}, "fault.fault.valu"),
        ({"fault": {"type": "stuck", "onset": 1.0}}, "fault.fault.onset"),
        ({"fault": {"type": "stuck", "value": float("nan")}}, "fault.fault.value"),
        ({"fault": {"type": "healthy"}}, "fault.fault.type"),
        ({"fault": {"type": "nope"}}, "fault.fault.type"),
        ({"fault": 3.0}, "fault.fault"),
    ],
)
def test_bad_input_is_refused_with_its_key(kw, key):
    with pytest.raises(ConfigError) as exc:
        Intermittent(0, **({"onset": 1.0, "end": 2.0} | kw))
    assert exc.value.field == key


def test_file_round_trip_and_key_paths():
    fault = {"type": "intermittent", "actuator": 1, "onset": 3.0, "end": 5.0}
    sc = case2([fault | {"fault": {"type": "stuck", "value": 2.0}}], t_final=6.0)
    out = scenario_to_dict(sc)["faults"][0]
    assert out["fault"] == {"type": "stuck", "value": 2.0, "amplitudes": [], "signals": []}
    assert scenario_to_dict(scenario_from_dict(scenario_to_dict(sc))) == scenario_to_dict(sc)
    assert FAULT_TYPES["intermittent"] is Intermittent
    with pytest.raises(ScenarioError) as exc:
        case2([fault | {"fault": {"type": "stuck", "value": "x"}}], t_final=6.0)
    assert exc.value.problems[0][0] == "faults[0].fault.value"


def test_closed_loop_stuck_on_a_window_then_healthy_and_values_never_rebuild():
    fault = {"type": "intermittent", "actuator": 1, "onset": 3.0, "end": 5.0}
    sc = case2([fault | {"fault": {"type": "stuck", "value": 2.0}}], t_final=7.0)
    r = sc.run()
    assert r.ok and r.meta["breakpoints"] == [3.0, 5.0]
    u, v = np.asarray(r["u"]), np.asarray(r["v"])
    on = (r.t >= 3.0) & (r.t < 5.0)
    assert np.all(u[on, 0] == 2.0) and np.all(u[~on, 0] == v[~on, 0])
    modes = np.asarray(r["fault_mode"])[:, 0]
    assert set(modes[on]) == {StuckActuator.mode} and set(modes[~on]) == {0}
    # the wrapped fault's value is a runtime parameter, addressable as faults[0].fault.value
    before = cache_info()["integrators_built"]
    d = apply_overrides(scenario_to_dict(sc), {"faults[0].fault.value": -3.0})
    r2 = scenario_from_dict(d).run()
    assert np.all(np.asarray(r2["u"])[on, 0] == -3.0)
    assert cache_info()["integrators_built"] == before
