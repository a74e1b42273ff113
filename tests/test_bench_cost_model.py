"""The bench's cost model: the terms of a run add up, the recorder counts CVODES' work."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from arftc.scenarios.paper import paper_scenario  # noqa: E402
from bench import cost_model as cm  # noqa: E402


def test_cost_shares_add_up_with_the_rest_as_python():
    sh = cm.cost_shares({"rhs": 0.5, "cvodes": 0.25}, 1.0)
    assert sh == {"rhs": 0.5, "cvodes": 0.25, "python and the rest": 0.25}
    # a negative term (measurement noise) counts as zero, the rest never below zero
    sh = cm.cost_shares({"rhs": 1.2, "noise": -0.1}, 1.0)
    assert sh["noise"] == 0.0 and sh["python and the rest"] == 0.0


def test_predicted_steps_scale_with_the_fast_mode():
    assert cm.predicted_steps(400.0, 60.0, 0.6) == pytest.approx(40000.0)
    assert cm.predicted_steps(800.0, 60.0, 0.6) == pytest.approx(2 * 40000.0)


def test_run_cost_counts_steps_and_its_terms_sum_to_the_total():
    sc = paper_scenario(3)
    opts = replace(sc.options, t_final=2.0)
    rc = cm.run_cost(sc, opts, c_eval_us=1.0, repeats=1)
    assert rc["nsteps"] > 100 and rc["nfevals"] >= rc["nsteps"]
    assert rc["integrator_calls"] == 1  # 200 output intervals, one chunk
    assert sum(rc["terms_s"].values()) == pytest.approx(rc["cpu_total"])
    assert sum(rc["shares"].values()) == pytest.approx(1.0)
    assert rc["floor_s"] == pytest.approx(rc["nfevals"] * 1e-6)
    # the recorder restored the simulator's functions
    r = sc.run(options=opts)
    assert r.ok and "z" in r.signals
    # the steps counted are those of a direct count over the same segment
    direct = cm.step_count("paper-case3-v1", {"simulation.t_final": 2.0})
    assert direct["nsteps"] == rc["nsteps"]


def test_fast_mode_finds_the_plant_and_input_filter_mode():
    fm = cm.fast_mode("paper-case3-v1", {"simulation.t_final": 2.0}, n=5)
    assert fm["lambda_abs_max"] >= fm["lambda_abs_mean"] > 0
    assert set(fm["eigvec_blocks"]) <= {"x", "v_kappa", "theta_hat", "xi", "Xi", "l", "k"}
    assert "x" in fm["eigvec_blocks"]
    assert np.isfinite(fm["sqrt_abs_dx2dy_mean"])
