"""The hard-over fault (`arftc.faults.hard_over`): u_k = side * limit (a stuck value, eq. 2)."""

from __future__ import annotations

import numpy as np
import pytest

from arftc._validation import ConfigError
from arftc.faults import FAULT_TYPES, FaultSchedule
from arftc.faults.hard_over import HardOver
from arftc.simulate.closed_loop import ClosedLoop
from arftc.simulate.integrate import cache_info
from tests.fault_cases import applied_u, case2
from tests.test_identities import (
    REFERENCE,
    REL_TOL,
    arftc_controller,
    arftc_identity,
    make_plant,
    residuals,
)


@pytest.mark.parametrize(("limit", "side", "u1"), [(4.0, 1, 4.0), (2.5, -1, -2.5)])
def test_output_is_the_limit_on_its_side(limit, side, u1):
    f = HardOver(1, onset=2.0, limit=limit, side=side)
    np.testing.assert_array_equal(applied_u([f], 2, 1.9, [0.3, 7.0]), [0.3, 7.0])
    np.testing.assert_array_equal(applied_u([f], 2, 2.0, [0.3, 7.0]), [0.3, u1])
    np.testing.assert_array_equal(applied_u([f], 2, 50.0, [0.3, -7.0]), [0.3, u1])
    assert f.effect().offset == u1 and f.effect().removes_actuator


def test_bad_limit_or_side_is_refused_with_its_key():
    for kw, key in (({"limit": 0.0}, "fault.limit"), ({"side": 0}, "fault.side")):
        with pytest.raises(ConfigError) as exc:
            HardOver(0, 1.0, **kw)
        assert exc.value.field == key
    with pytest.raises(ConfigError, match="fault.side"):
        HardOver(0, 1.0, side=True)


def test_registered_and_rebuilt_from_its_config():
    f = HardOver(0, 1.0, limit=3.0, side=-1)
    cfg = f.to_config()
    assert FAULT_TYPES[cfg.pop("type")](**cfg) == f
    assert f.values() == (3.0, -1.0)


def test_hard_over_enters_mu_with_side_times_limit():
    plant = make_plant(2, 2)
    ctrl = arftc_controller(plant)
    s = FaultSchedule((HardOver(1, 0.5, limit=3.0, side=-1),), 2)
    theta = ctrl.filters.true_theta(np.array(plant.b), s, 1.0, [np.zeros(4)] * 2)
    sl, b = ctrl.filters.theta_slices(), np.array(plant.b)[0]
    assert theta[sl["kappa"]].tolist() == pytest.approx([b[0]])
    assert theta[sl["mu"]].tolist() == pytest.approx([0.0, -3.0 * b[1]])


def test_lyapunov_identity_holds_under_a_hard_over():
    plant = make_plant(2, 2)
    faults = FaultSchedule((HardOver(0, 0.5, limit=2.0, side=-1),), 2)
    loop = ClosedLoop(plant, arftc_controller(plant), REFERENCE, faults)
    res = residuals(arftc_identity(loop, np.random.default_rng(2)), np.random.default_rng(4))
    for r, scale, _ in res:
        assert abs(r) <= REL_TOL * scale


def test_closed_loop_holds_u1_at_the_limit_and_new_values_never_rebuild():
    """Case 2 with u_1 hard over from t = 2: u_1 = side * limit exactly; limit and side are
    runtime parameters, so other values reuse the integrators built for the first."""

    def run(limit, side):
        fault = {"type": "hard_over", "actuator": 1, "onset": 2.0, "limit": limit, "side": side}
        return case2([fault], t_final=5.0).run()

    r = run(3.0, 1)
    assert r.ok and r.meta["outside_class"] == []
    u = np.asarray(r["u"])
    assert np.all(u[r.t >= 2.0, 0] == 3.0) and np.all(u[r.t < 2.0, 0] != 3.0)
    before = cache_info()["integrators_built"]
    for limit, side in ((5.0, -1), (1.5, 1)):
        r2 = run(limit, side)
        assert r2.ok and np.all(np.asarray(r2["u"])[r2.t >= 2.0, 0] == side * limit)
    assert cache_info()["integrators_built"] == before
