"""The bias fault (`arftc.faults.bias`): output, effect on theta, and the exact identities."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from arftc._validation import ConfigError
from arftc.faults import FAULT_TYPES, FaultSchedule
from arftc.faults.bias import ActuatorBias
from arftc.simulate.closed_loop import ClosedLoop
from tests.test_identities import (
    REFERENCE,
    REL_TOL,
    arftc_controller,
    arftc_identity,
    make_plant,
    residuals,
)


def test_output_is_command_plus_bias_after_onset():
    s = FaultSchedule((ActuatorBias(1, onset=2.0, bias=-0.7),), 2)
    t, v = ca.SX.sym("t"), ca.SX.sym("v", 2)
    p = ca.SX.sym("p", s.n_params)
    fn = ca.Function("u", [t, v, p], [s.actuator_outputs(t, v, p)])
    for tt, expected in ((1.0, [1.5, 3.0]), (2.0, [1.5, 2.3]), (9.0, [1.5, 2.3])):
        got = np.asarray(fn(tt, [1.5, 3.0], s.parameters(tt))).ravel()
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(s.mode_flags(3.0), [0, ActuatorBias.mode])


def test_registered_and_rebuilt_from_its_config():
    f = ActuatorBias(0, 1.0, 0.25)
    cfg = f.to_config()
    assert FAULT_TYPES[cfg.pop("type")](**cfg) == f
    with pytest.raises(ConfigError, match="fault.bias"):
        ActuatorBias(0, 1.0, float("nan"))


def test_bias_keeps_the_actuator_and_enters_mu():
    plant = make_plant(2, 2)
    ctrl = arftc_controller(plant)
    s = FaultSchedule((ActuatorBias(1, 0.5, 0.8),), 2)
    theta = ctrl.filters.true_theta(np.array(plant.b), s, 1.0, [np.zeros(4)] * 2)
    sl = ctrl.filters.theta_slices()
    b = np.array(plant.b)[0]
    assert theta[sl["kappa"]][0] == pytest.approx(b.sum())  # no loss of authority
    assert theta[sl["mu"]].tolist() == pytest.approx([0.0, 0.8 * b[1]])


@pytest.mark.parametrize("n_rho", [(2, 2), (3, 3)])
def test_lyapunov_identity_holds_under_a_bias_fault(n_rho):
    """The exact ARFTC identity (tests/test_identities.py) with the bias fault in force."""
    plant = make_plant(*n_rho)
    loop = ClosedLoop(
        plant, arftc_controller(plant), REFERENCE, FaultSchedule((ActuatorBias(0, 0.5, 1.3),), 2)
    )
    res = residuals(arftc_identity(loop, np.random.default_rng(11)), np.random.default_rng(3))
    for r, scale, _ in res:
        assert abs(r) <= REL_TOL * scale


def test_closed_loop_adds_the_bias_and_new_values_never_rebuild():
    """Case 2's plant and ARFTC with u_2 = v_2 + bias from t = 2 (the bias is a runtime
    parameter: another value reuses the integrators)."""
    from arftc.simulate.integrate import cache_info
    from tests.fault_cases import case2

    def run(bias):
        return case2([{"type": "bias", "actuator": 2, "onset": 2.0, "bias": bias}], 5.0).run()

    r = run(0.8)
    assert r.ok and r.meta["outside_class"] == []
    u, v, after = np.asarray(r["u"]), np.asarray(r["v"]), r.t >= 2.0
    np.testing.assert_allclose(u[after, 1], v[after, 1] + 0.8, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(u[~after, 1], v[~after, 1])
    before = cache_info()["integrators_built"]
    r2 = run(-1.5)
    u2, v2 = np.asarray(r2["u"]), np.asarray(r2["v"])
    np.testing.assert_allclose(u2[after, 1], v2[after, 1] - 1.5, rtol=0, atol=1e-12)
    assert cache_info()["integrators_built"] == before
