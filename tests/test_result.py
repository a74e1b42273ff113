"""Result files open without arftc: NPZ, MAT, CSV, JSON; and load back."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.io import loadmat

from arftc.scenarios.paper import paper_scenario
from arftc.simulate.integrate import SimulationOptions
from arftc.simulate.result import (
    DEFAULT_FORMATS,
    FORMATS,
    SUFFIXES,
    Result,
    Status,
    result_base,
    result_path,
)


@pytest.fixture(scope="module")
def result():
    return paper_scenario(2).run(options=SimulationOptions(t_final=31.0, dt=0.05))


def test_signals_present(result):
    for name in (
        "y",
        "y_r",
        "z",
        "u_star",
        "u",
        "v",
        "theta_hat",
        "k",
        "N",
        "psi_hat",
        "l",
        "xhat",
        "x_tilde",
        "x",
        "fault_mode",
        "alpha",
    ):
        assert name in result.signals, name
    assert result["u"].shape == (result.t.size, 2)
    assert result.theta_block("W").shape[1] == 50
    assert result.theta_block("nu").shape[1] == 2
    assert result.config["id"] == "paper-case2-v1"
    assert result.version


def test_roundtrip_all_formats(result, tmp_path):
    files = result.save(tmp_path / "run")
    assert sorted(f.suffix for f in files) == [".csv", ".json", ".mat", ".npz"]
    back = Result.load(tmp_path / "run.npz")
    assert back.status is Status.OK
    assert np.array_equal(back.t, result.t)
    for k, v in result.signals.items():
        assert np.array_equal(back.signals[k], v), k
    assert back.config == json.loads(json.dumps(back.config))
    assert back.config["faults"][0]["type"] == "stuck"
    mat = loadmat(tmp_path / "run.mat")
    assert np.allclose(mat["u"], result["u"])
    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["status"] == "ok" and meta["config"]["plant"]["b"] == [[1.0, 0.3]]
    with (tmp_path / "run.csv").open() as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    assert header[0] == "t" and "z_1" in header and "u_2" in header
    assert len(rows) == result.t.size + 1
    j = header.index("u_2")
    assert float(rows[-1][j]) == pytest.approx(result["u"][-1, 1])


def test_a_name_with_a_dot_keeps_it_in_every_file(result, tmp_path):
    """Scenario IDs may hold dots (case.2): its files are case.2.npz, ..., not case.npz."""
    files = result.save(tmp_path / "case.2", FORMATS)
    assert sorted(f.name for f in files) == sorted(f"case.2{SUFFIXES[f]}" for f in FORMATS)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f.name for f in files)
    for given in ("case.2", "case.2.npz", "case.2.mat", "case.2.h5"):
        assert np.array_equal(Result.load(tmp_path / given).t, result.t), given
    assert result_base("a/case.2.json") == result_base("a/case.2") == Path("a/case.2")
    assert result_path("case.2", "hdf5") == Path("case.2.h5")
    assert DEFAULT_FORMATS == tuple(f for f in FORMATS if f != "hdf5")
    with pytest.raises(ValueError, match="unknown format 'xls'; use npz, mat, csv, json, hdf5"):
        result.save(tmp_path / "x", ("xls",))


@pytest.mark.slow  # ~7 s: a diverging 60 s run (CI runs the slow set)
def test_divergence_is_structured():
    """A finite-escape plant stops with status, time and offending block, keeping its history."""
    from arftc.controllers.arftc import ARFTC, ARFTCParameters
    from arftc.plant import Plant
    from arftc.reference import Sinusoid
    from arftc.simulate.closed_loop import ClosedLoop
    from arftc.simulate.integrate import simulate

    plant = Plant(n=2, rho=2, q=1, b=[[1.0]], f=["5*y^3", 0.0])  # y' = x2 + 5 y^3 escapes
    ctrl = ARFTC(
        plant.known,
        [None, None],
        ARFTCParameters(c=0.1, d=0.1, gamma_kappa=0.0, gamma_mu=0.0, gamma_nu=0.0),
    )
    loop = ClosedLoop(plant, ctrl, Sinusoid(0.0, 0.5))
    r = simulate(loop, [2.0, 0.0], SimulationOptions(t_final=5.0, dt=0.001, max_state=1e6))
    assert r.status in (Status.DIVERGED, Status.SOLVER_FAILURE)
    assert r.failure is not None and 0.0 < r.failure.time < 0.1
    assert r.failure.signal == "x"
    assert r.t[-1] == pytest.approx(r.failure.time)
    assert r.t.size > 10 and np.all(np.isfinite(r["y"]))


def test_step_budget_stops_a_run_deterministically():
    """``max_steps``: the same budget stops the run at the same point, whatever the load."""
    sc = paper_scenario(2)
    free = sc.run(options=SimulationOptions(t_final=6.0, dt=0.01))
    assert free.status is Status.OK and free.meta["n_steps"] > 1000
    opts = SimulationOptions(t_final=6.0, dt=0.01, chunk=50, max_steps=free.meta["n_steps"] // 3)
    a, b = sc.run(options=opts), sc.run(options=opts)
    assert a.status is Status.TIMEOUT and a.failure is not None
    assert a.failure.signal == "step_budget" and "max_steps" in a.failure.message
    assert a.t[-1] == b.t[-1] < 6.0 and a.meta["n_steps"] == b.meta["n_steps"]
    np.testing.assert_array_equal(a["z"], b["z"])
    # the part before the stop is the unbudgeted run's
    n = a.t.size
    np.testing.assert_allclose(a.z1, free.z1[:n], rtol=0, atol=1e-6)
    with pytest.raises(Exception, match="max_steps"):
        SimulationOptions(max_steps=-1)


def test_the_repr_is_a_summary_and_a_missing_block_is_named(result):
    text = repr(result)
    assert text.startswith(
        "Result('paper-case2-v1', status=ok, t in [0, 31], 621 samples, signals:"
    )
    assert "theta_hat[55]" in text and "u[2]" in text and len(text) < 1000
    with pytest.raises(KeyError, match=r"no theta block 'X'; have \['W', 'kappa', 'mu', 'nu'\]"):
        result.theta_block("X")
