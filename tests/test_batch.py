"""Batched runs of the paper's loop: equal to the one-run paths, independent of the batch."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest

from arftc.faults import FaultSchedule
from arftc.metrics import fault_metrics
from arftc.scenarios.paper import paper_scenario
from arftc.simulate.batch import Job, simulate_batch
from arftc.simulate.dopri5 import LANES
from arftc.simulate.result import Status

T_FINAL = 40.0


@pytest.fixture(scope="module")
def family():
    """Case 2 with the stuck value and onset varied (one structure)."""
    sc = paper_scenario(2)
    f0 = sc.faults.faults[0]
    out = []
    for value, onset in zip((4.0, 5.0, 6.0, 7.0, 8.0), (22.0, 25.0, 28.0, 31.0, 34.0), strict=True):
        fs = FaultSchedule((dc.replace(f0, value=value, onset=onset),), 2)
        out.append(dc.replace(sc, faults=fs))
    return out


def _opts(sc, **kw):
    return dc.replace(sc.options, t_final=T_FINAL, method="dopri5", signals=("z", "u"), **kw)


def _jobs(scs, **kw):
    return [Job(s.loop, np.asarray(s.x0), _opts(s, **kw)) for s in scs]


def _metrics(r, onset):
    return dc.asdict(fault_metrics(r.t, r.z1, r["u"], onset))


def test_a_run_gives_the_same_bits_in_any_batch(family):
    jobs = _jobs(family)
    full = simulate_batch(jobs)
    alone = simulate_batch([jobs[3]])
    other = simulate_batch([jobs[4], jobs[0], jobs[3]])
    np.testing.assert_array_equal(full[3].z1, alone[0].z1)
    np.testing.assert_array_equal(full[3].z1, other[2].z1)
    assert full[3].meta["n_steps"] == alone[0].meta["n_steps"]
    assert [r.meta["batch"]["runs"] for r in (full[0], alone[0])] == [5, 1]
    assert [r.meta["batch"]["lanes"] for r in (full[0], alone[0])] == [LANES, 1]


def test_batched_runs_agree_with_cvodes_within_the_accuracy_class(family):
    batch = simulate_batch(_jobs(family))
    for sc, r in zip(family, batch, strict=True):
        ref = sc.run(options=dc.replace(_opts(sc), method="cvodes", jit=True))
        assert r.status is Status.OK and ref.status is Status.OK
        np.testing.assert_array_equal(r.t, ref.t)  # the same output grid, onset included
        assert np.max(np.abs(r.z1 - ref.z1)) < 1e-4
        onset = sc.faults.first_onset
        m, mr = _metrics(r, onset), _metrics(ref, onset)
        for k in ("rms_z1_after", "max_z1_after", "post_fault_peak", "iae", "control_energy"):
            assert abs(m[k] - mr[k]) <= 1e-3 * max(1.0, abs(mr[k])), k


def test_one_lane_and_many_lane_builds_give_the_same_bits(family):
    """A run alone (simulate: the one-lane build) and in a batch (the many-lane build)."""
    sc = family[1]
    single = sc.run(options=_opts(sc))
    batched = simulate_batch(_jobs([sc, family[0]]))[0]
    assert single.meta["batch"]["lanes"] == 1 and batched.meta["batch"]["lanes"] == LANES > 1
    np.testing.assert_array_equal(single.z1, batched.z1)
    np.testing.assert_array_equal(single["u"], batched["u"])


def test_a_diverging_run_drops_out_and_the_rest_finish(family):
    sc = family[0]
    jobs = _jobs(family[:3])
    bad = Job(sc.loop, np.array([5e7, 0.0]), _opts(sc))  # starts next to max_state = 1e8
    res = simulate_batch([jobs[0], bad, jobs[1], jobs[2]])
    assert res[1].status in (Status.DIVERGED, Status.SOLVER_FAILURE)
    assert res[1].failure is not None and res[1].failure.signal
    assert res[1].t[-1] < T_FINAL
    for r in (res[0], res[2], res[3]):
        assert r.status is Status.OK and r.t[-1] == T_FINAL


def test_other_methods_run_one_by_one_in_order(family):
    sc = family[2]
    jobs = _jobs(family[:2])
    cv = Job(sc.loop, np.asarray(sc.x0), dc.replace(_opts(sc), method="cvodes", jit=True))
    res = simulate_batch([jobs[0], cv, jobs[1]])
    assert "batch" in res[0].meta and "batch" not in res[1].meta and "batch" in res[2].meta
    assert res[1].config["simulation"]["method"] == "cvodes"


def test_the_step_budget_and_time_limit_hold_per_run(family):
    sc = family[0]
    (r,) = simulate_batch([Job(sc.loop, np.asarray(sc.x0), _opts(sc, max_steps=500))])
    assert r.status is Status.TIMEOUT and r.failure.signal == "step_budget"
    assert r.meta["n_steps"] == 500
    (r,) = simulate_batch([Job(sc.loop, np.asarray(sc.x0), _opts(sc, time_limit=1e-4))])
    assert r.status is Status.TIMEOUT and r.failure.signal == "wall_clock"
