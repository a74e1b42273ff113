"""The float fault (`arftc.faults.float`): u_k = 0, a stuck failure at ubar = 0 (eqs. 2-3)."""

from __future__ import annotations

import numpy as np
import pytest

from arftc._validation import ConfigError
from arftc.faults import FAULT_TYPES, FaultSchedule
from arftc.faults.float import FloatingActuator
from arftc.simulate.closed_loop import ClosedLoop
from tests.fault_cases import applied_u, case2
from tests.test_identities import (
    REFERENCE,
    REL_TOL,
    arftc_controller,
    arftc_identity,
    make_plant,
    residuals,
)


def test_output_is_zero_after_onset_only():
    f = FloatingActuator(1, onset=2.0)
    np.testing.assert_array_equal(applied_u([f], 2, 1.0, [1.5, -3.0]), [1.5, -3.0])
    np.testing.assert_array_equal(applied_u([f], 2, 2.0, [1.5, -3.0]), [1.5, 0.0])
    assert FaultSchedule((f,), 2).mode_flags(5.0).tolist() == [0.0, FloatingActuator.mode]
    assert f.values() == () and f.class_violation() is None


def test_registered_and_rebuilt_from_its_config():
    f = FloatingActuator(0, 1.0)
    cfg = f.to_config()
    assert cfg == {"type": "float", "actuator": 0, "onset": 1.0, "outside_class": False}
    assert FAULT_TYPES[cfg.pop("type")](**cfg) == f


def test_float_removes_the_actuator_from_kappa_and_adds_nothing_to_mu():
    plant = make_plant(2, 2)
    ctrl = arftc_controller(plant)
    s = FaultSchedule((FloatingActuator(1, 0.5),), 2)
    theta = ctrl.filters.true_theta(np.array(plant.b), s, 1.0, [np.zeros(4)] * 2)
    sl = ctrl.filters.theta_slices()
    assert theta[sl["kappa"]].tolist() == pytest.approx([np.array(plant.b)[0, 0]])
    assert theta[sl["mu"]].tolist() == [0.0, 0.0]


def test_lyapunov_identity_holds_with_an_actuator_floating():
    """The declared effect is the true theta: the exact ARFTC identity holds (in class)."""
    plant = make_plant(2, 2)
    loop = ClosedLoop(
        plant, arftc_controller(plant), REFERENCE, FaultSchedule((FloatingActuator(0, 0.5),), 2)
    )
    res = residuals(arftc_identity(loop, np.random.default_rng(5)), np.random.default_rng(8))
    for r, scale, _ in res:
        assert abs(r) <= REL_TOL * scale


def test_all_actuators_floating_breaks_assumption_1_and_needs_outside_class():
    both = (FloatingActuator(0, 1.0), FloatingActuator(1, 2.0))
    with pytest.raises(ConfigError, match="Assumption 1.*outside_class = true"):
        FaultSchedule(both, 2)
    s = FaultSchedule((both[0], FloatingActuator(1, 2.0, outside_class=True)), 2)
    assert len(s.outside_class) == 1 and "Assumption 1" in s.outside_class[0]


def test_closed_loop_applies_zero_and_the_healthy_actuator_takes_over():
    """Case 2's plant and ARFTC with u_1 limp from t = 3: u_1 is exactly 0 from then on."""
    sc = case2([{"type": "float", "actuator": 1, "onset": 3.0}], t_final=8.0)
    r = sc.run()
    assert r.ok and r.meta["outside_class"] == [] and 3.0 in r.meta["breakpoints"]
    u = np.asarray(r["u"])
    after = r.t >= 3.0
    assert np.all(u[after, 0] == 0.0) and np.all(u[~after, 0] == np.asarray(r["v"])[~after, 0])
    assert np.abs(u[after, 1]).max() > 0.1  # the healthy actuator acts
    assert np.abs(r.z1[r.t >= 5.0]).max() < 0.1  # 0.019 measured
