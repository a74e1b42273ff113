"""Time-varying effectiveness (`arftc.faults.time_varying_effectiveness`): u_k = eta(t) v_k."""

from __future__ import annotations

import numpy as np
import pytest

from arftc._validation import ConfigError
from arftc.faults import FAULT_TYPES, FaultSchedule
from arftc.faults.time_varying_effectiveness import TimeVaryingEffectiveness as TVE
from tests.fault_cases import applied_u, case2
from tests.test_identities import arftc_controller, make_plant

ETA = "0.7 + 0.2*cos(0.5*t)"


def eta(t):
    return 0.7 + 0.2 * np.cos(0.5 * t)


def test_output_is_eta_of_t_times_v():
    f = TVE(1, onset=2.0, eta=ETA, outside_class=True)
    np.testing.assert_array_equal(applied_u([f], 2, 1.0, [1.0, 2.0]), [1.0, 2.0])
    for t in (2.0, 3.0, 11.7):
        np.testing.assert_allclose(
            applied_u([f], 2, t, [1.0, 2.0]), [1.0, 2.0 * eta(t)], atol=1e-15
        )
        assert f.effect_at(t).gain == pytest.approx(eta(t), abs=1e-15)


def test_varying_eta_is_outside_the_class_a_constant_one_is_not():
    with pytest.raises(ConfigError) as exc:
        TVE(1, onset=2.0, eta=ETA)
    assert exc.value.field == "fault.outside_class" and "kappa" in exc.value.reason
    for const in ("0.6", 0.6, "0.3 + 0.3"):
        f = TVE(1, onset=2.0, eta=const)
        assert f.class_violation() is None and f.effect_at(9.0).gain == pytest.approx(0.6)


@pytest.mark.parametrize(
    ("expr", "bad_t"),
    [("1.2 - 0.1*t", 0.0), ("0.5 + 0.6*sin(t)", None), ("1 - 0.01*t", 100.0), ("1/(t - 50)", None)],
)
def test_eta_outside_0_1_on_the_horizon_is_refused(expr, bad_t):
    with pytest.raises(ConfigError) as exc:
        TVE(0, onset=0.0, eta=expr, horizon=100.0, outside_class=True)
    assert exc.value.field == "fault.eta" and "must lie in (0, 1]" in exc.value.reason
    if bad_t is not None:
        assert f"eta({bad_t:g})" in exc.value.reason
    # a shorter horizon that avoids the bad stretch is accepted (a sampled check)
    if expr == "1 - 0.01*t":
        TVE(0, onset=0.0, eta=expr, horizon=50.0, outside_class=True)


def test_expressions_are_parsed_never_evaluated():
    with pytest.raises(ConfigError) as exc:
        TVE(0, onset=0.0, eta="__import__('os').getpid()", outside_class=True)
    assert exc.value.field == "fault.eta"
    with pytest.raises(ConfigError, match="fault.eta"):
        TVE(0, onset=0.0, eta="0.5 + y", outside_class=True)  # only t is known


def test_registered_rebuilt_and_theta_follows_eta():
    f = TVE(1, 0.5, eta=ETA, outside_class=True)
    cfg = f.to_config()
    assert FAULT_TYPES[cfg.pop("type")](**cfg) == f
    plant = make_plant(2, 2)
    ctrl = arftc_controller(plant)
    s = FaultSchedule((f,), 2)
    b = np.array(plant.b)[0]
    for t in (1.0, 4.0):
        theta = ctrl.filters.true_theta(np.array(plant.b), s, t, [np.zeros(4)] * 2)
        kappa = theta[ctrl.filters.theta_slices()["kappa"]]
        assert kappa.tolist() == pytest.approx([b[0] + eta(t) * b[1]])
    assert "time_varying_effectiveness" in s.outside_class[0]


def test_closed_loop_applies_eta_of_t():
    fault = {"type": "time_varying_effectiveness", "actuator": 2, "onset": 2.0, "eta": ETA}
    r = case2([fault | {"outside_class": True}], t_final=6.0).run()
    assert r.ok and len(r.meta["outside_class"]) == 1
    u, v, after = np.asarray(r["u"]), np.asarray(r["v"]), r.t >= 2.0
    np.testing.assert_allclose(u[after, 1], eta(r.t[after]) * v[after, 1], rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(u[~after, 1], v[~after, 1])
