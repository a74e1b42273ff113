"""Streamed long runs (simulate/endurance.py) and the endurance scenario (scenarios/endurance.py)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from arftc.metrics import rms
from arftc.scenarios.builtin import get_builtin
from arftc.scenarios.endurance import EVENTS, cycle_faults, endurance_scenario
from arftc.scenarios.paper import paper_scenario, with_params
from arftc.simulate.endurance import run_streaming
from arftc.simulate.integrate import SimulationOptions, simulate


@pytest.fixture(scope="module")
def case2():
    sc = paper_scenario(2)
    opts = SimulationOptions(t_final=40.0, dt=0.01)
    plain = simulate(sc.loop, sc.x0, opts)
    streamed = run_streaming(sc.loop, sc.x0, opts, window=10.0, log_every=0.5)
    return plain, streamed


def test_streaming_matches_one_run(case2):
    """Windows continue the full state: the streamed run is the plain run (to the tolerances)."""
    plain, rec = case2
    assert rec.status.value == "ok" and len(rec.windows) == 4
    assert [w["t0"] for w in rec.windows] == [0.0, 10.0, 20.0, 30.0]
    np.testing.assert_allclose(rec.t, np.arange(0.0, 40.0001, 0.5), atol=1e-9)
    idx = np.searchsorted(plain.t, rec.t)
    np.testing.assert_allclose(rec.log["z1"], plain.z1[idx], atol=1e-4)
    th = np.linalg.norm(plain["theta_hat"].reshape(plain.t.size, -1)[idx], axis=1)
    np.testing.assert_allclose(rec.log["norm_theta_hat"], th, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(rec.log["k"], plain["k"][idx], rtol=1e-4)
    # streamed metrics on the fine grid
    np.testing.assert_allclose(
        rec.max_abs_z1(30.0, 40.0), np.abs(plain.z1[plain.t >= 30.0]).max(), rtol=1e-3
    )
    np.testing.assert_allclose(
        rec.rms_z1(20.0, 40.0), rms(plain.t, plain.z1, 20.0, 40.0), rtol=1e-3
    )
    assert rec.windows[-1]["max_abs_u"] == pytest.approx(
        np.abs(plain["u"][plain.t >= 30.0]).max(), rel=1e-3
    )


def test_state0_continues_a_run():
    sc = paper_scenario(2)
    whole = simulate(sc.loop, sc.x0, SimulationOptions(t_final=36.0), keep_state=True)
    a = simulate(sc.loop, sc.x0, SimulationOptions(t_final=18.0), keep_state=True)
    b = simulate(
        sc.loop,
        sc.x0,
        SimulationOptions(t0=18.0, t_final=36.0),
        keep_state=True,
        state0=a.signals["state"][-1],
    )
    assert b.t[0] == 18.0
    np.testing.assert_allclose(b.signals["state"][0], a.signals["state"][-1])
    np.testing.assert_allclose(
        b.signals["state"][-1], whole.signals["state"][-1], rtol=1e-4, atol=1e-6
    )


def test_streaming_refuses_a_log_spacing_off_the_grid():
    sc = paper_scenario(2)
    with pytest.raises(ValueError, match="multiple"):
        run_streaming(sc.loop, sc.x0, SimulationOptions(t_final=2.0, dt=0.01), log_every=0.015)


def test_endurance_scenario_cycles():
    sc = get_builtin("endurance-cycles-v1")
    assert sc.options.t_final == 3600.0 and sc.options.dt == 0.1
    f = sc.faults.faults
    assert len(f) == 48  # 12 cycles of stuck, repair, LOE, repair
    assert [x.onset for x in f[:5]] == [*EVENTS, 360.0]
    assert [x.kind for x in f[:4]] == ["stuck", "healthy", "loss_of_effectiveness", "healthy"]
    assert sc.faults.mode_flags(100.0)[0] == 2 and sc.faults.mode_flags(150.0)[0] == 0
    assert sc.faults.mode_flags(3500.0)[0] == 1  # 11 * 300 + 200: the LOE phase
    assert len(cycle_faults(700.0).faults) == 9  # cut at the horizon
    yr = sc.reference(np.array([0.0, 600.0]), 0)[0]
    np.testing.assert_allclose(yr, [0.0, np.sin(300.0) + 0.5 * np.sin(np.pi)], atol=1e-12)


def _drift(rec, name):
    """End-of-cycle values of a logged estimate (every 300 s)."""
    ends = np.arange(300.0, rec.t[-1] + 1e-9, 300.0)
    return rec.log[name][np.searchsorted(rec.t, ends, side="right") - 1]


@pytest.mark.slow
def test_first_four_cycles_estimates_stay_bounded():
    """CI's share of the hour: its first 1200 s (four stuck/repair/LOE/repair cycles, about
    11 s; the hour itself, about 6 min of CPU, most of it after the cycle-5 burst, is marked
    ``endurance``). Cycles 2-4 peak below the first post-fault peak (0.343, 0.071, 0.087
    against 0.459 in docs/endurance.md) and the estimates stay inside the hour's bounds."""
    sc = endurance_scenario(1200.0)
    rec = run_streaming(sc.loop, sc.x0, replace(sc.options, dt=0.01), window=60.0)
    assert rec.status.value == "ok"
    first = rec.max_abs_z1(EVENTS[0], EVENTS[1])
    assert max(rec.max_abs_z1(300.0 * j, 300.0 * (j + 1)) for j in (1, 2, 3)) < first
    after = rec.t >= 300.0
    assert rec.log["norm_theta_hat"][after].max() < 10.0
    assert 0.0 <= rec.log["psi_hat"][after].min() and rec.log["psi_hat"][after].max() < 3.0
    assert 3.0 < rec.log["k"][after].min() and rec.log["k"][after].max() < 15.0
    assert 1.0 <= rec.log["l"][after].min() and rec.log["l"][after].max() < 20.0
    th = _drift(rec, "norm_theta_hat")
    assert abs(th[-1] - th[0]) < 2.0, th


@pytest.mark.endurance  # ~6 min of CPU: `pytest -m endurance` (not in CI's 15-minute budget)
def test_one_hour_estimates_stay_bounded():
    """One hour of stuck/repair/LOE/repair cycles (docs/endurance.md, measured there with the same
    code: ||thetahat|| <= 4.42, psihat <= 1.72, k in [3.43, 10.3], l in [1.19, 11.6] after the
    first cycle; one burst, 6.10 in cycle 5, where k jumps from 3.9 to 10.3; every cycle from the
    6th on peaks below 0.067, under the first post-fault peak 0.459). Bounds with margin."""
    sc = endurance_scenario(3600.0)
    rec = run_streaming(sc.loop, sc.x0, replace(sc.options, dt=0.01), window=60.0)
    assert rec.status.value == "ok"
    first = rec.max_abs_z1(EVENTS[0], EVENTS[1])
    cycles = [rec.max_abs_z1(300.0 * j, 300.0 * (j + 1)) for j in range(12)]
    assert max(cycles[1:]) < 10.0, cycles  # the one burst (cycle 5) stays bounded
    assert max(cycles[5:]) < first, (first, cycles)  # and the later cycles recover from it
    after = rec.t >= 300.0
    assert rec.log["norm_theta_hat"][after].max() < 10.0  # far inside M = 30: sigma never acts
    assert 0.0 <= rec.log["psi_hat"][after].min() and rec.log["psi_hat"][after].max() < 3.0
    assert 3.0 < rec.log["k"][after].min() and rec.log["k"][after].max() < 15.0
    assert 1.0 <= rec.log["l"][after].min() and rec.log["l"][after].max() < 20.0
    th = _drift(rec, "norm_theta_hat")
    assert abs(th[-1] - th[0]) < 2.0, th  # measured 0.49 between the ends of cycles 1 and 12


@pytest.mark.endurance  # ~2.5 min of CPU until the solver gives up at t = 1318 s
def test_without_any_leakage_thetahat_drifts_and_the_run_bursts():
    """No leakage on any estimate (``ablate = ["switching_sigma"]`` and ``sigma_psi = 0``):
    measured in docs/endurance.md, psihat creeps up every cycle (0.68 -> 1.13 over cycles 1-4),
    then ||thetahat|| runs away (1.3 -> 26.4), |z1| reaches 7.96 and CVODES gives up at
    t = 1318 s. (``ablate = ["switching_sigma"]`` alone is identical to the full scheme over the
    hour: ||thetahat|| never reaches M = 30, and psihat keeps its leakage.)"""
    sc = with_params(endurance_scenario(3600.0), ablate=("switching_sigma",), sigma_psi=0.0)
    rec = run_streaming(sc.loop, sc.x0, replace(sc.options, dt=0.01), window=60.0)
    psi = _drift(rec, "psi_hat")
    assert np.all(np.diff(psi[:4]) > 0), psi  # integral creep, cycle after cycle
    assert rec.log["norm_theta_hat"].max() > 10.0  # beyond anything the full scheme reaches
    assert (
        rec.status.value != "ok"
        or max(rec.max_abs_z1(300.0 * j, 300.0 * (j + 1)) for j in range(1, 12)) > 1.0
    )
