"""The sign reversal (`arftc.faults.sign_reversal`): u_k = -eta v_k, outside the paper's class."""

from __future__ import annotations

import numpy as np
import pytest

from arftc._validation import ConfigError
from arftc.config.errors import ScenarioError
from arftc.faults import FAULT_TYPES, FaultSchedule
from arftc.faults.sign_reversal import SignReversal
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


def test_refused_without_outside_class():
    with pytest.raises(ConfigError) as exc:
        SignReversal(1, onset=2.0, eta=0.5)
    assert exc.value.field == "fault.outside_class"
    assert "eq. (4)" in exc.value.reason and "set outside_class = true" in exc.value.reason


def test_refused_in_a_file_with_the_key_path():
    with pytest.raises(ScenarioError) as exc:
        case2([{"type": "sign_reversal", "actuator": 2, "onset": 3.0, "eta": 0.5}], t_final=4.0)
    ((path, reason),) = exc.value.problems
    assert path == "faults[0].outside_class" and "theorem does not cover" in reason


def test_output_is_minus_eta_v():
    f = SignReversal(1, onset=2.0, eta=0.4, outside_class=True)
    np.testing.assert_allclose(applied_u([f], 2, 1.0, [1.0, 2.5]), [1.0, 2.5], rtol=0, atol=0)
    np.testing.assert_allclose(applied_u([f], 2, 3.0, [1.0, 2.5]), [1.0, -1.0], rtol=0, atol=1e-15)
    assert f.effect().gain == -0.4 and not f.effect().removes_actuator


def test_registered_rebuilt_and_eta_checked():
    f = SignReversal(0, 1.0, 0.7, outside_class=True)
    cfg = f.to_config()
    assert cfg["outside_class"] is True
    assert FAULT_TYPES[cfg.pop("type")](**cfg) == f
    with pytest.raises(ConfigError, match="fault.eta"):
        SignReversal(0, 1.0, 1.5, outside_class=True)


def test_kappa_is_entered_with_the_reversed_gain():
    plant = make_plant(2, 2)
    ctrl = arftc_controller(plant)
    s = FaultSchedule((SignReversal(1, 0.5, 0.5, outside_class=True),), 2)
    theta = ctrl.filters.true_theta(np.array(plant.b), s, 1.0, [np.zeros(4)] * 2)
    b = np.array(plant.b)[0]
    assert theta[ctrl.filters.theta_slices()["kappa"]].tolist() == pytest.approx(
        [b[0] - 0.5 * b[1]]
    )
    assert s.outside_class[0].startswith("faults[0] (sign_reversal): a sign reversal")


def test_identity_still_holds_with_the_declared_negative_gain():
    """The algebra of eq. (33) does not care about the sign: with kappa entered as declared,
    the ARFTC identity is exact; what fails is the theorem's sign argument, not the model."""
    plant = make_plant(2, 2)
    faults = FaultSchedule((SignReversal(0, 0.5, 0.8, outside_class=True),), 2)
    loop = ClosedLoop(plant, arftc_controller(plant), REFERENCE, faults)
    res = residuals(arftc_identity(loop, np.random.default_rng(6)), np.random.default_rng(9))
    for r, scale, _ in res:
        assert abs(r) <= REL_TOL * scale


def test_closed_loop_runs_and_says_the_theorem_does_not_cover_it():
    fault = {"type": "sign_reversal", "actuator": 2, "onset": 2.0, "eta": 0.5}
    r = case2([fault | {"outside_class": True}], t_final=5.0).run()
    assert r.t[-1] > 2.0 and len(r.meta["outside_class"]) == 1
    u, v = np.asarray(r["u"]), np.asarray(r["v"])
    after = r.t >= 2.0
    np.testing.assert_allclose(u[after, 1], -0.5 * v[after, 1], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(u[~after, 1], v[~after, 1])
