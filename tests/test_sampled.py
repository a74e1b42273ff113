"""The sampled-data loop: agreement with the continuous loop, the actuator and sensor models
checked sample by sample against their definitions, honest statuses, seeded noise."""

import warnings

import numpy as np
import pytest

from arftc.config.files import load_scenario
from arftc.simulate.result import Status

G3 = {"controller.gamma_mu": 3.0, "controller.gamma_nu": 3.0}
RK = {"simulation.method": "rk", "simulation.rk_substeps": 2}


def _run(extra, **kw):
    return load_scenario("paper-case2-v1", extra).run(**kw)


def _post_fault_rms(r, onset):
    m = r.t >= onset
    return float(np.sqrt(np.mean(r.z1[m] ** 2)))


def test_sampled_matches_continuous_after_an_early_fault():
    """Gamma_mu = Gamma_nu = 3 is stable at 1 kHz: post-fault RMS z1 within 5% (here 8-16 s)."""
    base = {**G3, "simulation.t_final": 16.0, "faults[0].onset": 8.0}
    cont = _run(base)
    samp = _run({**base, "implementation.sample_rate": 1000.0})
    assert cont.ok and samp.ok
    a, b = _post_fault_rms(cont, 8.0), _post_fault_rms(samp, 8.0)
    assert abs(b - a) / a < 0.05
    assert np.allclose(samp.t, cont.t)  # logged at the sample instants on the output grid
    assert {"y_meas", "u_cmd", "v", "u", "saturated"} <= set(samp.signals)


@pytest.mark.slow  # ~15 s: the paper's Case 2 over 40 s at 1 kHz
def test_sampled_case2_1khz_post_fault_rms_within_5_percent():
    base = {**G3, "simulation.t_final": 40.0}
    cont = _run(base)
    samp = _run({**base, "implementation.sample_rate": 1000.0})
    assert cont.ok and samp.ok
    a, b = _post_fault_rms(cont, 30.0), _post_fault_rms(samp, 30.0)
    assert abs(b - a) / a < 0.05


def test_default_constants_lose_stability_at_1khz_reported_as_such():
    r = _run({"simulation.t_final": 3.0, "implementation.sample_rate": 1000.0, **RK})
    assert r.status is Status.UNSTABLE  # never a generic solver failure
    assert r.failure is not None and 0.5 < r.failure.time < 3.0
    assert "lost stability" in r.failure.message
    info = r.meta["implementation"]
    assert 0.0 <= info["unstable_from"] <= r.failure.time
    assert info["saturated_samples"] == [0, 0]


def test_limits_rate_limits_sample_by_sample():
    h, U, R = 1e-3, 20.0, 5000.0
    r = _run(
        {
            **G3,
            **RK,
            "simulation.t_final": 2.0,
            "simulation.dt": h,  # log every sample
            "implementation.sample_rate": 1 / h,
            "implementation.limits": U,
            "implementation.rate_limits": R,
        }
    )
    v, c, u = r["v"], r["u_cmd"], r["u"]
    assert np.all(np.abs(c) <= U + 1e-12)
    assert np.all(np.abs(np.diff(c, axis=0)) <= R * h * (1 + 1e-9))
    assert np.all(np.abs(c[0]) <= R * h * (1 + 1e-9))  # from rest
    sat = np.abs(v) > U
    info = r.meta["implementation"]
    assert r.t.size == info["samples"]
    assert info["saturated_samples"] == sat.sum(axis=0).tolist()
    assert info["saturated_samples"][0] > 0  # the start-up transient hits the limit
    assert np.allclose(info["saturated_time"], sat.sum(axis=0) * h)
    assert np.array_equal(r["saturated"].astype(bool), sat)
    # where neither limit acts, the held command is the controller's: healthy before the fault
    free = ~sat.any(axis=1)
    free[0] &= bool(np.all(np.abs(c[0]) < R * h * (1 - 1e-6)))
    free[1:] &= np.all(np.abs(np.diff(c, axis=0)) < R * h * (1 - 1e-6), axis=1)
    assert np.allclose(c[free], v[free], rtol=0, atol=1e-12)
    assert np.allclose(u, c)  # no fault before t = 30 s, no lag: applied = held command


def test_first_order_lag_is_exact_for_a_held_command():
    h, tau = 1e-3, 0.004
    r = _run(
        {
            **G3,
            **RK,
            "simulation.t_final": 0.5,
            "simulation.dt": h,
            "implementation.sample_rate": 1 / h,
            "implementation.tau": [tau, 0.0],
        }
    )
    c, u = r["u_cmd"], r["u"]
    a = np.exp(-h / tau)
    # u_1(t_{k+1}) = c_k + (u_1(t_k) - c_k) e^{-h/tau}, from u_1(0) = 0
    assert u[0, 0] == 0.0
    assert np.allclose(u[1:, 0], c[:-1, 0] + (u[:-1, 0] - c[:-1, 0]) * a, rtol=1e-12, atol=1e-12)
    assert np.array_equal(u[:, 1], c[:, 1])  # actuator 2 has no lag


def test_delay_of_whole_samples():
    h, d = 1e-3, 3
    r = _run(
        {
            **G3,
            **RK,
            "simulation.t_final": 0.3,
            "simulation.dt": h,
            "implementation.sample_rate": 1 / h,
            "implementation.delay": d,
        }
    )
    y, ym = r["y"], r["y_meas"]
    assert np.array_equal(ym[d:], y[:-d])
    assert np.all(ym[:d] == y[0])  # until the first delayed reading: the first one


def test_noise_is_identical_across_solver_settings_and_seeded():
    base = {
        **G3,
        "simulation.t_final": 1.0,
        "implementation.sample_rate": 500.0,
        "implementation.noise_std": 0.001,
        "implementation.noise_bandwidth": 40.0,
        "implementation.seed": 3,
    }
    runs = [
        _run({**base, **RK}),
        _run({**base, "simulation.method": "rk", "simulation.rk_substeps": 7}),
        _run({**base, "simulation.rtol": 1e-9, "simulation.atol": 1e-11}),  # CVODES
    ]
    assert all(r.ok for r in runs)
    noise = [r["y_meas"] - r["y"] for r in runs]
    assert 0.0004 < np.std(noise[0]) < 0.002
    for n in noise[1:]:
        assert np.allclose(n, noise[0], rtol=0, atol=1e-15)  # the noise, not the solver
    assert not np.array_equal(runs[0]["y"], runs[2]["y"])  # the solvers did differ
    again = _run({**base, **RK})
    assert np.array_equal(again["y_meas"], runs[0]["y_meas"])  # bit-identical for a seed
    other = _run({**base, **RK, "implementation.seed": 4})
    assert not np.allclose(other["y_meas"] - other["y"], noise[0])
    # a campaign run's seed joins the noise seed (different draws, different noise)
    seeded = _run({**base, **RK}, seed=11)
    assert seeded.meta["implementation"]["noise_seed"] == [3, 11]
    assert not np.allclose(seeded["y_meas"] - seeded["y"], noise[0])


def test_fault_onset_inside_a_sample_interval_is_a_breakpoint():
    base = {**G3, **RK, "simulation.t_final": 3.0, "faults[0].onset": 2.0004}
    r = _run({**base, "implementation.sample_rate": 1000.0, "simulation.dt": 1e-3})
    assert r.ok
    # the stuck actuator's applied output: healthy before the onset, stuck after
    k = np.searchsorted(r.t, 2.0004)
    assert np.allclose(r["u"][:k, 0], r["u_cmd"][:k, 0])
    stuck = 6.0 + 2.0 * 0.5 * np.sin(r.t[k:])
    assert np.allclose(r["u"][k:, 0], stuck, atol=1e-12)


SPEC = """
[campaign]
name = "noisy"
base = "paper-case2-v1"
seed = 5
runs = 2
trajectories = true
trajectory_dt = 0.05

[set]
"simulation.t_final" = 1.0
"controller.gamma_mu" = 3.0
"controller.gamma_nu" = 3.0
"implementation.sample_rate" = 200.0
"implementation.noise_std" = 0.001
"implementation.limits" = [0.0, 30.0]

[draws."implementation.seed"]
dist = "grid"
values = [1, 2]

[variants.ARFTC]

[success]
settle = 0.5   # before t_final (else load_spec warns that no run can be judged)
"""


def _rows(out):
    import sqlite3

    con = sqlite3.connect(out / "campaign.sqlite")
    try:
        cols = [r[1] for r in con.execute("PRAGMA table_info(runs)")]
        cols = [c for c in cols if c not in ("wall_time", "attempts")]
        runs = con.execute(f"SELECT {', '.join(cols)} FROM runs ORDER BY run_id").fetchall()
        traj = con.execute("SELECT * FROM trajectories ORDER BY run_id").fetchall()
    finally:
        con.close()
    return cols, runs + traj


@pytest.mark.slow  # ~20 s: two worker pools
def test_noisy_campaign_is_bit_identical_on_one_and_two_workers(tmp_path):
    from arftc.campaign.runner import run_campaign
    from arftc.campaign.spec import load_spec

    spec = tmp_path / "noisy.toml"
    spec.write_text(SPEC)
    run_campaign(load_spec(spec), tmp_path / "one", workers=1, progress=False)
    run_campaign(load_spec(spec), tmp_path / "two", workers=2, progress=False)
    cols, one = _rows(tmp_path / "one")
    _, two = _rows(tmp_path / "two")
    assert one == two  # every metric and trajectory, bit for bit
    runs = one[:4]
    assert len(runs) == 4 and {r[cols.index("status")] for r in runs} == {"ok"}
    # the saturation columns are filled for a sampled loop
    assert all(r[cols.index("saturated_samples")] is not None for r in runs)
    # runs 0 and 1: the same draw, noise seeds 1 and 2 (grid cells): different noise, runs
    assert runs[0][cols.index("iae")] != runs[1][cols.index("iae")]


@pytest.mark.slow  # ~15 s: 20 s at 1 kHz
def test_zero_order_hold_of_y_in_the_discretisation_loses_stability_where_linear_does_not():
    base = {**G3, **RK, "simulation.t_final": 20.0, "implementation.sample_rate": 1000.0}
    zoh = _run({**base, "implementation.hold": "zoh"})
    lin = _run(base)
    assert zoh.status is Status.UNSTABLE and zoh.failure.time < 20.0
    assert lin.ok


def test_lost_at_the_actuator_limit_is_reported_saturated():
    """RAC's post-fault burst needs |u_2| of several hundred; at U_2 = 50 control is lost."""
    r = _run(
        {
            **RK,
            "controller.type": "RAC",
            "faults[0].onset": 6.0,
            "simulation.t_final": 12.0,
            "implementation.sample_rate": 1000.0,
            "implementation.limits": [0.0, 50.0],
        }
    )
    assert r.status is Status.SATURATED
    info = r.meta["implementation"]
    assert 6.0 <= info["unstable_from"] <= r.failure.time < 12.0
    assert info["saturated_samples"][0] == 0 < info["saturated_samples"][1]
    assert info["saturated_fraction_during_growth"] >= 0.25
    assert "saturated" in r.failure.message and "held at its limit" in r.failure.message
    assert np.all(np.abs(r["u_cmd"][:, 1]) <= 50.0)


def test_a_loop_that_fails_in_its_first_sample_keeps_the_initial_state():
    """Noise of 1e300 makes the first reading overflow the plant's integrator: a structured
    failure at t0 with the initial state kept (it was an IndexError on an empty block)."""
    r = _run(
        {
            "simulation.t_final": 1.0,
            "implementation.sample_rate": 100.0,
            "implementation.noise_std": 1e300,
        }
    )
    assert r.status is Status.UNSTABLE and r.failure is not None
    assert r.failure.time == 0.0 and "failed in its first sample" in r.failure.message
    assert r.t.tolist() == [0.0] and r["x"].tolist() == [[0.0, 1.0]]
    assert np.isnan(r["u"]).all()  # never computed, not zeros
    # no sample tells when it grew: None, which files keep (a NaN was saved as "nan", and
    # `arftc plot` of the saved run was an internal error)
    assert r.meta["implementation"]["unstable_from"] is None


def test_a_run_failed_in_its_first_sample_is_saved_loaded_and_plotted(tmp_path):
    from arftc.plots import plot_run
    from arftc.simulate.result import Result

    r = _run(
        {
            "simulation.t_final": 1.0,
            "implementation.sample_rate": 100.0,
            "implementation.noise_std": 1e300,
        }
    )
    r.save(tmp_path / "run", formats=("npz", "mat", "hdf5"))
    for suffix in ("npz", "h5", "mat"):
        back = Result.load(tmp_path / f"run.{suffix}")
        assert back.meta == r.meta, suffix
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no singular x limits for the one sample
            plot_run(back, tmp_path / f"fig_{suffix}.png", signals=("y",))


def test_a_sample_period_beyond_the_horizon_is_refused_and_a_cut_horizon_warned():
    from arftc.config import ScenarioError

    with pytest.raises(ScenarioError, match=r"implementation.sample_rate: its period .* = 2 s"):
        load_scenario(
            "paper-case2-v1", {"simulation.t_final": 1.0, "implementation.sample_rate": 0.5}
        )
    with pytest.warns(
        UserWarning, match=r"ends at its last sample, t = 1 s, before t_final = 1.0005"
    ):
        load_scenario(
            "paper-case2-v1", {"simulation.t_final": 1.0005, "implementation.sample_rate": 1000.0}
        )


def test_the_plant_integrator_of_a_sampled_loop_is_recorded():
    """dopri5 (the campaigns' default) runs CVODES between samples: the result said dopri5
    with output bit-identical to a cvodes run, and nothing told which integrator ran."""
    base = {"simulation.t_final": 0.2, "implementation.sample_rate": 200.0}
    runs = {m: _run({**base, "simulation.method": m}) for m in ("dopri5", "cvodes", "rk")}
    used = {m: r.meta["implementation"]["plant_integrator"] for m, r in runs.items()}
    assert used == {"dopri5": "cvodes", "cvodes": "cvodes", "rk": "rk4"}
    np.testing.assert_array_equal(runs["dopri5"].z1, runs["cvodes"].z1)
