"""Failures explained (arftc.simulate.diagnose): capped solver output, and a non-finite
right-hand side blamed on the first non-finite signal in data-flow order by key path; the
solver's times put on the simulation's time axis."""

from __future__ import annotations

import io
import re
import sys
import warnings

import numpy as np
import pytest

from arftc.config import load_scenario
from arftc.simulate.diagnose import (
    CappedOutput,
    capped_output,
    locate_nonfinite,
    simulation_times,
    solver_clock,
)
from arftc.simulate.result import Status


def test_capped_output_passes_the_first_lines_and_counts_the_rest(capsys):
    with capped_output(limit=3) as err:
        for i in range(1000):
            print(f"line {i}", file=sys.stderr)
        print("NaN detected for output ode", file=sys.stderr)
    captured = capsys.readouterr().err.splitlines()
    assert captured[:3] == ["line 0", "line 1", "line 2"]
    assert captured[3:] == ["arftc: 998 more solver message lines not shown (first 3 shown)"]
    assert err.suppressed == 998 and err.nonfinite


def test_capped_output_restores_the_streams():
    old = sys.stderr, sys.stdout
    with capped_output():
        assert isinstance(sys.stderr, CappedOutput)
    assert (sys.stderr, sys.stdout) == old
    buf = io.StringIO()
    s = CappedOutput(buf, 1)
    s.write("a\nb\n")
    s.write("c\n")
    assert buf.getvalue() == "a\nb\n" and s.suppressed == 1


def test_solver_times_are_put_on_the_simulation_axis():
    # the chunk [14, 16] integrated on normalised time: 0.284669 of it is 14.569338 s
    at = simulation_times("At t = 0.284669, mxstep steps taken before reaching tout.", 14.0, 2.0)
    assert at == "At t = 14.569338, mxstep steps taken before reaching tout."
    # times at their real place, step sizes scaled; the words around them kept
    msg = simulation_times(
        "At t = 0.5 and h = 1e-08, the error test failed repeatedly or with |h| = hmin.", 10.0, 4.0
    )
    t, h = re.match(r"At t = (\S+) and h = (\S+), the error test .* \|h\| = hmin\.$", msg).groups()
    assert float(t) == 12.0 and float(h) == pytest.approx(4e-8)
    msg = simulation_times("t = 0.25 is not between tcur - hu = 0.2 and tcur = 0.3.", 1.0, 2.0)
    assert [float(v) for v in re.findall(r"= ([0-9]+(?:\.[0-9]+)?)", msg)] == [1.5, 1.4, 1.6]
    assert simulation_times("Internal t + h = t on the next step", 3.0, 2.0).endswith(
        "t + h = t on the next step"
    )
    # the digits the solver gave are kept, on the longer number
    fine = simulation_times("At t = 0.828793, mxstep", 14.01, 0.01)
    assert float(fine.split()[3].rstrip(",")) == pytest.approx(14.01 + 0.828793 * 0.01, abs=1e-10)


def test_solver_clock_rewrites_whole_lines_and_restores_the_streams(capsys):
    old = sys.stderr, sys.stdout
    with capped_output(), solver_clock(100.0, 10.0):
        sys.stderr.write("At t = 0.1")  # CasADi writes the message, then its newline
        sys.stderr.write(", mxstep steps taken before reaching tout.")
        sys.stderr.write("\n")
        print("tout = 0.5 unfinished", end="")
    assert (sys.stderr, sys.stdout) == old
    got = capsys.readouterr()
    assert got.err == "At t = 101, mxstep steps taken before reaching tout.\n"
    assert got.out == "tout = 105 unfinished"


def _run(overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = load_scenario("paper-case1-v1", {"simulation.t_final": 2.0, **overrides})
    return sc, sc.run()


def test_nan_from_a_plant_expression_names_it_not_a_controller_state(capfd):
    sc, r = _run({"plant.f": ["log(y)", 0]})  # y(0) = 0: -inf at the first call
    assert r.status is Status.SOLVER_FAILURE
    assert r.failure.signal == "plant.f[0]"
    assert r.failure.message.startswith("plant.f[0] = -inf at t = 0, y = 0")
    assert "v_kappa" not in r.failure.signal


def test_nan_reached_later_is_traced_to_the_plant_expression():
    # sqrt(y + 0.5) is NaN once y < -0.5, which this start reaches within 0.02 s; the
    # solver's own report blames the largest state (v_kappa)
    sc, r = _run(
        {"plant.f": ["sqrt(y + 0.5)", 0], "x0": [-0.45, -5.0], "simulation.max_num_steps": 5000}
    )
    assert r.status is Status.SOLVER_FAILURE
    assert r.failure.signal == "plant.f[0]", r.failure
    assert r.failure.message.startswith("plant.f[0] = nan at t = ")
    y = float(r.failure.message.split("y = ")[1].split(" ")[0])
    assert y < -0.5


def test_locate_nonfinite_follows_data_flow_order():
    sc = load_scenario("paper-case2-v1", {"simulation.t_final": 1.0})
    loop = sc.loop
    X = loop.initial_state(np.asarray(sc.x0), 0.0)
    P = loop.parameters(0.0)
    assert locate_nonfinite(loop, 0.0, X, P) is None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        bad = load_scenario(
            "paper-case2-v1", {"plant.beta": ["1 + abs(y*cos(y))", "abs(1/(y - 0.2501)) + 5"]}
        )
    # beta is checked on [-10, 10] only at its sample points; at y = 0.2501 it is inf
    X = bad.loop.initial_state(np.asarray([0.2501, 1.0]), 0.0)
    where = locate_nonfinite(bad.loop, 0.0, X, bad.loop.parameters(0.0))
    assert where is not None and where.startswith("plant.beta[1] = inf")


def test_an_escape_whose_nonfinite_point_is_not_found_names_the_solver_row():
    sc, r = _run(
        {
            "plant.f": ["5*y^3", 0],
            "x0": [2.0, 0.0],
            "simulation.max_state": 1e6,
            "simulation.t_final": 0.1,
            "simulation.max_num_steps": 5000,
        }
    )
    assert r.status in (Status.DIVERGED, Status.SOLVER_FAILURE)
    # CVODES reports the Inf in row 1 (x2'), which is the plant's, not a controller state's
    assert r.failure.signal == "x", r.failure
    assert r.failure.message.startswith("plant (x2') = non-finite after t = ")
