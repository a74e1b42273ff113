"""The drift fault (`arftc.faults.drift`): u_k = clip(value + rate (t - onset), +-max)."""

from __future__ import annotations

import numpy as np
import pytest

from arftc._validation import ConfigError
from arftc.campaign.runner import run_campaign
from arftc.campaign.spec import load_spec
from arftc.campaign.store import Store
from arftc.campaign.summary import summarize
from arftc.faults import FAULT_TYPES, FaultSchedule
from arftc.faults.drift import Drift
from arftc.simulate.integrate import cache_info
from tests.fault_cases import applied_u, case2


def drift(**kw):
    return Drift(1, **({"onset": 2.0, "value": 1.0, "rate": 0.5, "outside_class": True} | kw))


@pytest.mark.parametrize(
    ("kw", "t", "u1"),
    [
        ({}, 4.0, 2.0),  # 1 + 0.5 * 2
        ({}, 40.0, 20.0),  # no max: it keeps ramping
        ({"max": 3.0}, 5.0, 2.5),
        ({"max": 3.0}, 6.0, 3.0),  # saturates at t = 2 + (3 - 1) / 0.5 = 6
        ({"max": 3.0}, 30.0, 3.0),
        ({"rate": -1.0, "max": 2.0}, 4.0, -1.0),
        ({"rate": -1.0, "max": 2.0}, 9.0, -2.0),  # at -max from t = 2 + 3 = 5
    ],
)
def test_output_ramps_and_saturates_by_hand(kw, t, u1):
    f = drift(**kw)
    np.testing.assert_allclose(applied_u([f], 2, t, [0.7, -9.0]), [0.7, u1], rtol=0, atol=1e-14)
    np.testing.assert_array_equal(applied_u([f], 2, 1.5, [0.7, -9.0]), [0.7, -9.0])
    assert f.effect_at(t).offset == pytest.approx(u1) and f.effect_at(t).removes_actuator


def test_saturation_time_is_a_breakpoint():
    assert FaultSchedule((drift(max=3.0),), 2).breakpoints(100.0) == [2.0, 6.0]
    assert FaultSchedule((drift(rate=-1.0, max=2.0),), 2).breakpoints(100.0) == [2.0, 5.0]
    assert FaultSchedule((drift(),), 2).breakpoints(100.0) == [2.0]


def test_a_ramp_is_outside_the_class_a_constant_is_not():
    with pytest.raises(ConfigError) as exc:
        drift(outside_class=False)
    assert exc.value.field == "fault.outside_class" and "known basis" in exc.value.reason
    flat = drift(rate=0.0, outside_class=False)  # the constant stuck failure of eq. (2)
    assert flat.class_violation() is None and FaultSchedule((flat,), 2).outside_class == ()


def test_bad_fields_are_refused_with_their_keys():
    with pytest.raises(ConfigError, match="fault.value"):
        drift(value=4.0, max=3.0)
    with pytest.raises(ConfigError, match="fault.max"):
        drift(max=-1.0)
    with pytest.raises(ConfigError, match="fault.rate"):
        drift(rate=float("inf"))


def test_registered_rebuilt_and_its_numbers_are_runtime_parameters():
    f = drift(max=3.0)
    cfg = f.to_config()
    assert FAULT_TYPES[cfg.pop("type")](**cfg) == f
    assert f.values() == (1.0, 0.5, 2.0, 3.0)


def test_closed_loop_applies_the_drift_and_reports_it_outside_the_class():
    fault = {"type": "drift", "actuator": 1, "onset": 2.0, "value": 1.0, "rate": 0.5}
    r = case2([fault | {"max": 3.0, "outside_class": True}], t_final=8.0).run()
    assert r.ok and r.meta["breakpoints"] == [2.0, 6.0]
    assert r.meta["outside_class"][0].startswith("faults[0] (drift): a drift (rate != 0)")
    u, after = np.asarray(r["u"]), r.t >= 2.0
    np.testing.assert_allclose(
        u[after, 0], np.minimum(1.0 + 0.5 * (r.t[after] - 2.0), 3.0), rtol=0, atol=1e-12
    )
    # value and rate are runtime parameters: other numbers reuse the integrators
    before = cache_info()["integrators_built"]
    for value, rate in ((-2.0, 0.25), (0.5, -0.4)):
        r2 = case2([fault | {"value": value, "rate": rate, "outside_class": True}], 4.0).run()
        u2, a2 = np.asarray(r2["u"]), r2.t >= 2.0
        np.testing.assert_allclose(u2[a2, 0], value + rate * (r2.t[a2] - 2.0), atol=1e-12)
    after_runs = cache_info()["integrators_built"]
    r3 = case2([fault | {"outside_class": True}], 4.0).run()  # same horizon, first numbers
    assert r3.ok and cache_info()["integrators_built"] == after_runs
    assert after_runs - before <= 1  # at most the 4 s horizon's own grid, once


CAMPAIGN = """
[campaign]
name = "drift-rates"
base = "paper-case2-v1"
seed = 7
runs = 3
jit = false

[set]
"simulation.t_final" = 5.0
"faults[0]" = {{ type = "drift", actuator = 1, onset = 2.0, value = 1.0, rate = 0.1, outside_class = true }}

[draws."faults[0].rate"]
dist = "uniform"
low = -1.0
high = 1.0

[success]
settle = 3.0   # before t_final (else load_spec warns that no run can be judged)
"""


def test_a_campaign_draws_the_rate(tmp_path):
    spec = tmp_path / "c.toml"
    spec.write_text(CAMPAIGN.format())
    run_campaign(load_spec(spec), tmp_path / "out", workers=1, progress=False)
    store = Store(tmp_path / "out", create=False)
    try:
        (variant,) = store.variants()
        rows = store.rows(variant)
    finally:
        store.close()
    rates = [r["params"]["faults[0].rate"] for r in rows]
    assert len(rows) == 3 and len(set(rates)) == 3 and all(-1 <= x <= 1 for x in rates)
    assert all(r["status"] == "ok" for r in rows)
    assert all(r["outside_class"][0].startswith("faults[0] (drift)") for r in rows)
    text = summarize(tmp_path / "out", plots=False).markdown
    assert "## Outside the paper's class" in text
    assert "- `default`: 3 of 3 runs: faults[0] (drift): a drift (rate != 0)" in text
