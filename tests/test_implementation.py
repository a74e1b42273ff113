"""The [implementation] section: validation, defaults and the band-limited noise."""

import warnings

import numpy as np
import pytest
from scipy import signal

from arftc._validation import ConfigError, HorizonWarning
from arftc.config.errors import ScenarioError
from arftc.config.files import load_scenario
from arftc.config.scenario import scenario_to_dict
from arftc.simulate.implementation import Implementation, band_limited_noise


def test_defaults_are_the_continuous_loop():
    impl = Implementation()
    assert not impl.active
    assert impl.per_actuator("limits", 3).tolist() == [0.0, 0.0, 0.0]


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"sample_rate": -1.0}, "implementation.sample_rate"),
        ({"sample_rate": 100.0, "limits": (1.0, -2.0)}, "implementation.limits[1]"),
        ({"sample_rate": 100.0, "tau": float("inf")}, "implementation.tau"),
        ({"sample_rate": 100.0, "delay": -1}, "implementation.delay"),
        ({"sample_rate": 100.0, "noise_bandwidth": 0.0}, "implementation.noise_bandwidth"),
        ({"sample_rate": 100.0, "hold": "cubic"}, "implementation.hold"),
        ({"limits": 5.0}, "implementation.limits"),  # an actuator model needs a sampled loop
        ({"noise_std": 0.1}, "implementation.noise_std"),
        ({"delay": 2}, "implementation.delay"),
    ],
)
def test_bad_values_name_their_key(kw, field):
    with pytest.raises(ConfigError) as exc:
        Implementation(**kw)
    assert exc.value.field == field


def test_a_delay_reaching_the_horizon_warns_that_the_loop_runs_open():
    """A delay of d samples hands the controller y(t0) until t_d: with t_d at or past the
    last sample, no later reading ever arrives."""
    impl = Implementation(sample_rate=100.0, delay=200)
    with pytest.warns(HorizonWarning, match=r"implementation\.delay: 200 samples \(2 s\)"):
        impl.check_samples(0.0, 2.0)  # 200 samples: the last one still sees y(t0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        impl.check_samples(0.0, 2.01)  # 201 samples: the last one sees y(t_1)
        Implementation(sample_rate=100.0).check_samples(0.0, 2.0)


def test_per_actuator_broadcast_and_length():
    impl = Implementation(sample_rate=100.0, limits=(3.0,), rate_limits=2.0, tau=(0.1, 0.0))
    assert impl.per_actuator("limits", 2).tolist() == [3.0, 3.0]
    assert impl.per_actuator("rate_limits", 2).tolist() == [2.0, 2.0]
    assert impl.per_actuator("tau", 2).tolist() == [0.1, 0.0]
    with pytest.raises(ConfigError, match="expected 1 or 3 values"):
        impl.check(3)


def test_scenario_file_keys_and_round_trip():
    sc = load_scenario(
        "paper-case2-v1",
        {"implementation.sample_rate": 500, "implementation.limits": [0.0, 40.0]},
    )
    assert sc.implementation.sample_rate == 500.0
    assert sc.implementation.per_actuator("limits", 2).tolist() == [0.0, 40.0]
    d = scenario_to_dict(sc)
    assert d["implementation"]["limits"] == [0.0, 40.0]
    # the continuous scenario's configuration has no implementation entry: results unchanged
    assert "implementation" not in load_scenario("paper-case2-v1").config()


def test_wrong_length_is_refused_by_key_path():
    with pytest.raises(ScenarioError) as exc:
        load_scenario(
            "paper-case2-v1",
            {"implementation.sample_rate": 500, "implementation.limits": [1.0, 2.0, 3.0]},
        )
    assert any("implementation.limits" in p for p, _ in exc.value.problems)


def test_unknown_key_is_refused():
    with pytest.raises(ScenarioError) as exc:
        load_scenario("paper-case2-v1", {"implementation.samplerate": 500})
    assert any("implementation" in p for p, _ in exc.value.problems)


def test_noise_std_band_and_seed():
    t, n = band_limited_noise(0.2, 10.0, 0.0, 400.0, (7,))
    assert np.all(np.diff(t) > 0) and t[1] - t[0] == pytest.approx(1 / 200.0)
    assert np.std(n) == pytest.approx(0.2, rel=0.05)  # the stationary std, from the filter gain
    f, p = signal.welch(n, fs=200.0, nperseg=1024)
    assert p[f > 30.0].sum() < 1e-3 * p[f < 10.0].sum()  # band-limited at 10 Hz (4th order)
    t2, n2 = band_limited_noise(0.2, 10.0, 0.0, 400.0, (7,))
    assert np.array_equal(n, n2)
    _, n3 = band_limited_noise(0.2, 10.0, 0.0, 400.0, (8,))
    assert not np.allclose(n, n3)
    # a longer horizon extends the same record (the grid depends on t0 and B only)
    _, n4 = band_limited_noise(0.2, 10.0, 0.0, 500.0, (7,))
    assert np.array_equal(n4[: n.size], n)
