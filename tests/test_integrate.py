"""simulate's options: the logged-signal selection and the compiler flags of the JIT path."""

from __future__ import annotations

import importlib
import os
import re
import stat
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from arftc._validation import ConfigError
from arftc.scenarios.paper import paper_scenario
from arftc.simulate.cache import CACHE
from arftc.simulate.integrate import (
    DIAGNOSTICS,
    FLAG_SETS,
    EvaluationError,
    SimulationOptions,
    compile_function,
    evaluate,
    flag_sets,
    flags_tag,
    logged_names,
    simulate,
)
from arftc.simulate.result import Status

# -- logged signals ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def case3():
    sc = paper_scenario(3)
    return sc, replace(sc.options, t_final=2.0)


def test_default_logs_everything_but_the_diagnostics(case3):
    sc, opts = case3
    names = sc.loop.outputs[1]
    assert "alpha_dot" in names and DIAGNOSTICS == ("alpha_dot",)
    r = sc.run(options=opts)
    full = sc.run(options=replace(opts, signals=("all",)))
    assert "alpha_dot" not in r.signals and "alpha_dot" in full.signals
    assert set(full.signals) - set(r.signals) == {"alpha_dot"}
    for k, v in r.signals.items():
        np.testing.assert_array_equal(v, full[k], err_msg=k)
    assert np.all(np.isfinite(full["alpha_dot"])) and np.max(np.abs(full["alpha_dot"])) > 0
    # the default grid, metrics input and state blocks are all there
    for k in ("y", "y_r", "z", "u", "theta_hat", "l", "x", "fault_mode"):
        assert k in r.signals


def test_a_selection_logs_only_the_named_signals(case3):
    sc, opts = case3
    ref = sc.run(options=replace(opts, signals=("all",)))
    r = sc.run(options=replace(opts, signals=("z", "u", "theta_hat")))
    assert set(r.signals) == {"z", "u", "theta_hat"}
    for k in r.signals:
        np.testing.assert_array_equal(r[k], ref[k])
    np.testing.assert_array_equal(r.z1, ref.z1)
    one = sc.run(options=replace(opts, signals=("u",)))  # a single output
    assert set(one.signals) == {"u"} and one["u"].shape == ref["u"].shape
    plus = sc.run(options=replace(opts, signals=("default", "alpha_dot")))
    assert set(plus.signals) == set(ref.signals)


def test_logged_names_resolves_groups_in_the_loops_order():
    names = ("y", "z", "u", "alpha_dot")
    blocks = ("x", "theta_hat", "fault_mode")
    assert logged_names(names, blocks) == (("y", "z", "u"), blocks)
    assert logged_names(names, blocks, ("all",)) == (names, blocks)
    assert logged_names(names, blocks, ("u", "y", "u")) == (("y", "u"), ())
    assert logged_names(names, blocks, ("alpha_dot", "x")) == (("alpha_dot",), ("x",))
    with pytest.raises(ConfigError, match="unknown signal 'nope'"):
        logged_names(names, blocks, ("nope",))


def test_an_unknown_signal_fails_before_integrating(case3, monkeypatch):
    sc, opts = case3
    integ = importlib.import_module("arftc.simulate.integrate")  # arftc.simulate: the function

    def no_integrator(*a, **k):
        raise AssertionError("integrated before checking the signal names")

    monkeypatch.setattr(integ, "_integrator", no_integrator)
    with pytest.raises(ConfigError, match="simulation.signals"):
        sc.run(options=replace(opts, signals=("z", "zz")))


@pytest.mark.parametrize("bad", ["z", ("z", ""), ("z", 3)])
def test_signals_must_be_a_list_of_names(bad):
    with pytest.raises(ConfigError, match="simulation.signals"):
        SimulationOptions(signals=bad)


def test_signals_round_trip_through_the_config():
    opts = SimulationOptions(signals=["default", "alpha_dot"])
    assert opts.signals == ("default", "alpha_dot")
    assert opts.to_config()["signals"] == ["default", "alpha_dot"]
    assert SimulationOptions(**opts.to_config()) == opts


# -- compiler flags ---------------------------------------------------------------------------


@pytest.fixture
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("ARFTC_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("ARFTC_CFLAGS", raising=False)
    CACHE.clear()
    yield tmp_path
    CACHE.clear()


def _small_fn() -> ca.Function:
    x = ca.SX.sym("x", 3)
    return ca.Function("small", [x], [ca.vertcat(ca.exp(x[0]) * x[1], ca.sin(x[2]) + x[0] ** 2)])


def _fake_cc(tmp_path, refuse: str) -> str:
    """A compiler wrapper that fails whenever its command line contains ``refuse``."""
    path = tmp_path / "cc"
    path.write_text(
        f'#!/bin/sh\ncase "$*" in *{refuse}*) echo "no {refuse}" >&2; exit 1;; esac\n'
        'exec gcc "$@"\n'
    )
    path.chmod(path.stat().st_mode | stat.S_IEXEC)
    return str(path)


def _lib_names(root) -> list[str]:
    return sorted(p.name for p in (root / "cache" / "jit").glob("*.so"))


def test_preferred_flags_are_O3_native(private_cache, monkeypatch):
    assert FLAG_SETS[0] == ("-O3", "-march=native", "-ffp-contract=off")
    assert FLAG_SETS[-1] == ("-O1",)
    assert flag_sets() == FLAG_SETS
    monkeypatch.setenv("ARFTC_CFLAGS", "-O2 -fno-math-errno")
    assert flag_sets() == (("-O2", "-fno-math-errno"), *FLAG_SETS)
    # the key tells flag sets and compilers apart
    tags = {flags_tag("gcc", f) for f in FLAG_SETS} | {flags_tag("clang", FLAG_SETS[0])}
    assert len(tags) == len(FLAG_SETS) + 1


def test_compile_falls_back_when_march_native_fails(private_cache, monkeypatch):
    monkeypatch.setenv("CC", _fake_cc(private_cache, "march=native"))
    fn = _small_fn()
    before = CACHE.stats["jit_compiled"]
    compiled = compile_function(fn, "k1")
    assert CACHE.stats["jit_compiled"] == before + 1
    assert CACHE.stats["jit_flags -O3 -ffp-contract=off"] == 1
    tag = flags_tag(os.environ["CC"], FLAG_SETS[1])
    assert _lib_names(private_cache) == [f"small_k1-{ca.__version__}-{tag}.so"]
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = rng.standard_normal(3)
        np.testing.assert_allclose(np.asarray(compiled(x)), np.asarray(fn(x)), rtol=1e-14)
    # a fresh process-level cache loads the library from disk: no second compile
    CACHE.clear()
    compile_function(fn, "k1")
    assert CACHE.stats["jit_compiled"] == before + 1


def test_compile_reports_every_failed_flag_set(private_cache, monkeypatch):
    monkeypatch.setenv("CC", _fake_cc(private_cache, "-O"))
    with pytest.raises(RuntimeError, match="compiling small") as exc:
        compile_function(_small_fn(), "k2")
    for flags in FLAG_SETS:
        assert " ".join(flags) in str(exc.value)
    assert _lib_names(private_cache) == []


def test_compile_uses_march_native_where_it_works(private_cache):
    fn = _small_fn()
    compile_function(fn, "k3")
    tag = flags_tag(os.environ.get("CC", "gcc"), FLAG_SETS[0])
    assert _lib_names(private_cache) == [f"small_k3-{ca.__version__}-{tag}.so"]


# -- evaluation through buffers ---------------------------------------------------------------


def test_evaluate_equals_the_ordinary_call():
    x = ca.SX.sym("x", 3, 2)
    p = ca.SX.sym("p", 2)
    fn = ca.Function(
        "g", [x, p], [ca.mtimes(x, p), ca.sin(x) * p[0], ca.sum1(x)], ["x", "p"], ["a", "b", "c"]
    )
    rng = np.random.default_rng(5)
    X, P = rng.standard_normal((3, 2)), rng.standard_normal(2)
    ref = fn(X, P)
    got = evaluate(fn, {"x": X, 1: P})
    assert [g.shape for g in got] == [(3, 1), (3, 2), (1, 2)]
    for g, r in zip(got, ref, strict=True):
        np.testing.assert_array_equal(g, np.asarray(r))
    # a subset of the outputs, by name; a flat input is read in column-major order
    (b,) = evaluate(fn, {0: X.ravel(order="F"), "p": P}, ["b"])
    np.testing.assert_array_equal(b, np.asarray(ref[1]))
    # inputs not given are zero
    (a,) = evaluate(fn, {"x": X}, ["a"])
    np.testing.assert_array_equal(a, np.zeros((3, 1)))


def test_evaluate_raises_the_solvers_error():
    x, p = ca.SX.sym("x"), ca.SX.sym("p")
    F = ca.integrator("F", "cvodes", {"x": x, "p": p, "ode": p * x**2}, 0.0, [1.0, 2.0])
    st: dict = {}
    (xf,) = evaluate(F, {"x0": 1.0, "p": 0.1}, ["xf"], stats=st)
    np.testing.assert_allclose(xf.ravel(), [1 / 0.9, 1 / 0.8], rtol=1e-5)
    assert st["nsteps"] > 5 and st["nfevals"] >= st["nsteps"]
    with pytest.raises(RuntimeError, match="CV_"):  # blows up at t = 0.2
        evaluate(F, {"x0": 1.0, "p": 5.0}, ["xf"])
    # the error has the states of the output times reached before the failure, NaN after
    G = ca.integrator("G", "cvodes", {"x": x, "p": p, "ode": p * x**2}, 0.0, [0.1, 0.15, 0.3])
    with pytest.raises(EvaluationError, match="CV_") as info:
        evaluate(G, {"x0": 1.0, "p": 5.0}, ["xf"])
    (xf,) = info.value.outputs
    np.testing.assert_allclose(xf[0, :2], [2.0, 4.0], rtol=1e-4)  # 1 / (1 - 5 t)
    assert np.isnan(xf[0, 2])


@pytest.mark.parametrize(
    ("kw", "field", "reason"),
    [
        (
            {"t0": 70.0, "t_final": 60.0},
            "simulation.t_final",
            "must be greater than t0 = 70, got 60",
        ),
        ({"t0": 5.0, "t_final": 5.0}, "simulation.t_final", "must be greater than t0 = 5, got 5"),
        (  # told apart: ":g" printed both as 1e+06
            {"t0": 1000000.5, "t_final": 1000000.25},
            "simulation.t_final",
            "must be greater than t0 = 1000000.5, got 1000000.25",
        ),
        (
            {"t_final": 2.0, "dt": 3.0},
            "simulation.dt",
            "is longer than the horizon t_final - t0 = 2, got 3",
        ),
    ],
)
def test_a_horizon_that_holds_no_step_says_by_how_much(kw, field, reason):
    with pytest.raises(ConfigError) as info:
        SimulationOptions(**kw)
    assert (info.value.field, info.value.reason) == (field, reason)


def test_options_may_be_a_dict_of_the_fields_to_change():
    sc = paper_scenario(1)
    r = sc.run(options={"t_final": 0.5, "dt": 0.05})
    assert r.t[-1] == pytest.approx(0.5) and r.config["simulation"]["dt"] == 0.05
    assert r.config["simulation"]["rtol"] == sc.options.rtol  # the others: the scenario's
    r = simulate(sc.loop, sc.x0, {"t_final": 0.5})
    assert r.t[-1] == pytest.approx(0.5)
    with pytest.raises(ConfigError, match="simulation.t_final"):
        sc.run(options={"t_final": -1.0})
    with pytest.raises(TypeError, match="options: expected SimulationOptions or a dict"):
        simulate(sc.loop, sc.x0, 0.5)  # type: ignore[arg-type]


def test_python_misuse_is_named_where_the_objects_are_built():
    """Arguments of the wrong kind are refused by the constructor that takes them, naming
    the argument (each was an AttributeError or TypeError from deep inside)."""
    from arftc._validation import ConfigError
    from arftc.blocks.rbf import RBFNetwork
    from arftc.controllers import ARFTC
    from arftc.faults import FaultSchedule, StuckActuator
    from arftc.plant import Plant
    from arftc.scenarios.builtin import get_builtin
    from arftc.simulate.closed_loop import ClosedLoop
    from arftc.simulate.integrate import simulate

    sc = get_builtin("paper-case2-v1")
    p, c, r, f = sc.plant, sc.controller, sc.reference, sc.faults
    cases = [
        (
            lambda: Plant(n="2", rho=2, q=2, b=[[1.0, 0.3]]),
            ConfigError,
            "plant.n: expected an integer",
        ),
        (lambda: RBFNetwork.grid(-4.0, 4.0, 5.5), ConfigError, "rbf.nodes: expected an integer"),
        (lambda: ARFTC(p.known, c.rbf, None), TypeError, "params must be ARFTCParameters"),
        (lambda: ARFTC(p.known, None, c.params), TypeError, "rbf must be a sequence"),
        (lambda: FaultSchedule(StuckActuator(0, 1.0), q=2), TypeError, "a sequence of faults"),
        (lambda: FaultSchedule([], q=0), ConfigError, "plant.q: must be an integer >= 1"),
        (lambda: ClosedLoop(c, p, r, f), TypeError, "plant must be a Plant, got ARFTC"),
        (lambda: ClosedLoop(p, c, 1.0, f), TypeError, "reference must be a Reference"),
        (lambda: ClosedLoop(None, c, r, list(f.faults)), TypeError, "plant must be a Plant"),
        (lambda: ClosedLoop(p, c, r, {"a": 1}), TypeError, "faults must be a FaultSchedule"),
        (lambda: simulate(p, (0.0, 1.0)), TypeError, "loop must be a ClosedLoop, got Plant"),
        (
            lambda: simulate(sc.loop, (0.0, 1.0), {"tfinal": 1}),
            ConfigError,
            "did you mean 't_final'",
        ),
    ]
    for make, kind, match in cases:
        with pytest.raises(kind, match=re.escape(match)):
            make()
    loop = ClosedLoop(p, c, r, list(f.faults))  # the faults themselves: their schedule
    assert loop.schedule == f


def test_chunks_of_a_run_with_a_time_limit_double_from_one_point_whatever_the_clock():
    from arftc.simulate.integrate import _next_chunk

    opts = SimulationOptions(time_limit=10.0)  # (chunk = 200 output points at most)
    sizes = [1]
    while sizes[-1] < opts.chunk:
        sizes.append(_next_chunk(opts, sizes[-1]))
    assert sizes == [1, 2, 4, 8, 16, 32, 64, 128, 200]
    assert _next_chunk(SimulationOptions(), 7) == 200  # no limit: chunks of `chunk` points


def test_a_time_limit_stops_a_run_inside_what_was_one_chunk(monkeypatch):
    import types

    from arftc.simulate.result import Status

    integrate = importlib.import_module("arftc.simulate.integrate")  # (arftc.simulate: a function)
    now, evaluate = [0.0], integrate.evaluate

    def stiff(F, args, names, **kw):  # half a second of wall time per output point
        out = evaluate(F, args, names, **kw)
        now[0] += 0.5 * out[0].shape[1]
        return out

    monkeypatch.setattr(integrate, "evaluate", stiff)
    monkeypatch.setattr(integrate, "time", types.SimpleNamespace(perf_counter=lambda: now[0]))
    sc = paper_scenario(1)
    opts = replace(sc.options, t_final=30.0, dt=0.1, time_limit=3.0)
    r = simulate(sc.loop, sc.x0, opts)
    assert r.status is Status.TIMEOUT and r.failure.signal == "wall_clock"
    # chunks of 1, 2 and 4 points: 3.5 s at t = 0.7; before, the limit was first checked
    # after one chunk of 200 points (100 s at t = 20)
    assert r.t[-1] == pytest.approx(0.7) and r.failure.time == r.t[-1]
    assert "(3.5 s of wall time)" in r.failure.message and np.isfinite(r["z"]).all()


# -- solver failures ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def gave_up():
    """paper-case2-v1 on [10, 16] with a per-interval step budget CVODES uses up in [14, 16]."""
    from arftc.scenarios.builtin import get_builtin

    sc = get_builtin("paper-case2-v1")
    return sc, {"t0": 10.0, "t_final": 16.0, "max_num_steps": 60}


def _solver_times(text: str) -> list[float]:
    return [float(v) for v in re.findall(r"At t = ([-+0-9.eE]+)", text)]


def test_solver_messages_give_the_simulation_time(gave_up, capfd):
    # each chunk is integrated on a normalised time in [0, 1]: CVODES said "At t = 0.28" for
    # a run that never went below t = 10
    sc, opts = gave_up
    r = sc.run(options=opts)
    assert r.status is Status.SOLVER_FAILURE
    times = _solver_times(capfd.readouterr().err)
    assert times, "the solver reported nothing"
    span = sc.options.chunk * sc.options.dt  # a chunk's length
    # after the last good point, inside the chunk the run failed in
    assert all(r.failure.time <= t <= r.failure.time + span for t in times), times


def test_a_run_the_solver_gives_up_keeps_what_it_computed(gave_up, capfd):
    # the output times CVODES reached before it gave up are kept: integrating the chunk again,
    # restarting CVODES on each output interval, gave up at 14.01 s when it had reached 14.57 s
    sc, opts = gave_up
    r = sc.run(options=opts, keep_state=True)
    reached = max(_solver_times(capfd.readouterr().err))
    assert r.failure.time <= reached < r.failure.time + sc.options.dt
    # the kept states are the solver's: those of a run with the step budget it needs
    enough = sc.run(
        options={k: v for k, v in opts.items() if k != "max_num_steps"}, keep_state=True
    )
    assert enough.status is Status.OK and enough.t[-1] > r.t[-1]
    X = enough.signals["state"][: r.t.size]
    np.testing.assert_allclose(r.signals["state"], X, rtol=1e-6, atol=1e-9)


def test_a_run_whose_right_hand_side_fails_keeps_no_state_the_solver_did_not_integrate():
    """sqrt(y) with y driven through 0 (y' = x2 ~ -1.16 near t = 1.233 s): CVODES went on
    writing states pinned at y = 0+ (the denormals 2.5e-323 and 4.9e-324, every other state
    frozen) for 20 ms before it gave up, and the run kept them, failing "at 1.25 s"."""
    from arftc import (
        ARFTC,
        ARFTCParameters,
        ClosedLoop,
        FaultSchedule,
        Plant,
        RBFNetwork,
        SimulationOptions,
        Sinusoid,
        simulate,
    )
    from arftc._validation import ExpressionWarning

    with pytest.warns(ExpressionWarning, match="plant.f"):  # (sqrt's domain, said when built)
        plant = Plant(n=2, rho=2, q=2, b=[[1.0, 0.3]], f=["0", "sqrt(y)"], beta=["1"] * 2)
    ctrl = ARFTC(plant.known, [RBFNetwork.grid(-4, 4, 9, 1.0)] * 2, ARFTCParameters(q=(1, 1)))
    loop = ClosedLoop(plant, ctrl, Sinusoid(1.0, 2.0, offset=-0.5), FaultSchedule([], q=2))
    r = simulate(loop, x0=[0.5, 0], options=SimulationOptions(t_final=2.0), keep_state=True)
    assert r.status is Status.SOLVER_FAILURE and r.failure.signal == "plant.f[1]"
    y, x2 = r["x"][:, 0], r["x"][:, 1]
    assert r.failure.time == r.t[-1] < 1.2328  # before y reaches 0
    assert y[-1] > 1e-3 and np.all(np.diff(y[-5:]) < 0)  # still falling, as y' = x2 < 0
    # every kept step is consistent with y' = x2 (trapezoid rule over 10 ms)
    dy, mid = np.diff(y), 0.5 * (x2[1:] + x2[:-1]) * np.diff(r.t)
    np.testing.assert_allclose(dy[-20:], mid[-20:], rtol=0.02, atol=1e-6)
    S = r["state"]
    assert not np.any(S[-1] == S[-2])


def test_fault_mode_before_an_onset_at_zero_when_the_run_starts_earlier():
    """t0 = -1 and a stuck fault at 0: fault_mode said stuck from t = -1 on (the first
    phase's flags were read at t = 0), while u_1 = v_1 there."""
    from arftc import FaultSchedule, SimulationOptions, StuckActuator

    stuck = FaultSchedule([StuckActuator(0, 0.0, 0.5)], q=2)
    sc = replace(paper_scenario(1), faults=stuck)
    r = sc.run(options=SimulationOptions(t0=-1.0, t_final=0.5))
    before, after = r.t < 0, r.t >= 0
    assert np.all(r["fault_mode"][before] == 0)
    np.testing.assert_array_equal(r["u"][before, 0], r["v"][before, 0])
    assert np.all(r["fault_mode"][after, 0] == 2) and np.all(r["fault_mode"][after, 1] == 0)
    np.testing.assert_allclose(r["u"][after, 0], 0.5)


def test_a_controller_with_a_command_short_is_refused_by_name():
    """q - 1 commands: a bare CasADi slice assertion ("stop<=len") when the loop was built."""
    import dataclasses

    from arftc import ClosedLoop

    sc = paper_scenario(1)

    class OneCommand(type(sc.controller)):  # type: ignore[misc]
        def expressions(self):
            e = super().expressions()
            return dataclasses.replace(e, commands=e.commands[:1])

    ctrl = OneCommand(sc.plant.known, sc.controller.rbf, sc.controller.params)
    with pytest.raises(ConfigError, match="controller: OneCommand gives 1 commands for q = 2"):
        _ = ClosedLoop(sc.plant, ctrl, sc.reference, sc.faults).rhs
