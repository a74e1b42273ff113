"""Lean SX functions: common-subexpression elimination keeps values and removes work."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from arftc.scenarios.paper import paper_scenario
from arftc.simulate.lean import graph_stats, lean, select_outputs


@pytest.fixture(scope="module")
def loop():
    return paper_scenario(3).loop


def _random_inputs(fn: ca.Function, rng: np.random.Generator, scale: float = 1.0) -> list:
    return [scale * rng.standard_normal(fn.size_in(i)) for i in range(fn.n_in())]


def test_graph_stats_counts_the_computing_instructions():
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    # x*y built twice: two nodes until cse merges them
    fn = ca.Function("f", [x, y], [x * y + ca.sin(x), 2.5 * (x * y)])
    st = graph_stats(fn)
    assert st["by_op"] == {"mul": 3, "sin": 1, "add": 1}
    assert st["operations"] == 5
    # two inputs, two outputs and the constant 2.5 are instructions but no operations
    assert st["n_instructions"] == st["operations"] + 2 + 2 + 1
    lf = lean(fn)
    assert graph_stats(lf)["by_op"] == {"mul": 2, "sin": 1, "add": 1}


def test_lean_rhs_equals_the_original_on_random_inputs(loop):
    fn = loop.rhs
    lf = lean(fn)
    assert lf.name() == fn.name()
    assert lf.name_in() == fn.name_in() and lf.name_out() == fn.name_out()
    rng = np.random.default_rng(7)
    for scale in (0.1, 1.0, 3.0):
        for _ in range(5):
            args = _random_inputs(fn, rng, scale)
            a, b = np.asarray(fn(*args)), np.asarray(lf(*args))
            assert np.all(np.isfinite(a))
            np.testing.assert_array_equal(a, b)  # same operations, same order: bitwise


def test_lean_removes_the_repeated_rbf_work(loop):
    before, after = graph_stats(loop.rhs), graph_stats(lean(loop.rhs))
    # measured on the paper's Case 3 loop: 2382 -> 1679 operations, exp 100 -> 25
    assert after["operations"] < 0.8 * before["operations"]
    assert after["by_op"]["exp"] < before["by_op"]["exp"]
    # applying it twice finds nothing more
    assert graph_stats(lean(lean(loop.rhs)))["operations"] == after["operations"]


def test_lean_leaves_non_sx_functions_alone():
    x = ca.MX.sym("x", 2)
    fn = ca.Function("m", [x], [ca.sin(x) * ca.sin(x)])
    assert lean(fn) is fn
    with pytest.raises(TypeError, match="SX function"):
        graph_stats(fn)
    with pytest.raises(TypeError, match="SX function"):
        select_outputs(fn, [0])


def test_select_outputs_keeps_the_chosen_outputs_only(loop):
    fn, names = loop.outputs
    keep = [names.index("u"), names.index("z")]
    sub = select_outputs(fn, keep, "sub")
    assert sub.name() == "sub" and sub.n_out() == 2 and sub.n_in() == fn.n_in()
    rng = np.random.default_rng(3)
    for _ in range(5):
        args = _random_inputs(fn, rng, 0.5)
        full = fn(*args)
        part = sub(*args)
        for j, i in enumerate(keep):
            np.testing.assert_array_equal(np.asarray(part[j]), np.asarray(full[i]))
    # dropping the diagnostic alpha_dot removes operations; z alone needs far fewer
    all_but = [i for i, n in enumerate(names) if n != "alpha_dot"]
    n_all = graph_stats(select_outputs(fn, range(len(names))))["operations"]
    assert graph_stats(select_outputs(fn, all_but))["operations"] < n_all
    assert graph_stats(select_outputs(fn, [names.index("z")]))["operations"] < 0.5 * n_all
    with pytest.raises(IndexError):
        select_outputs(fn, [len(names)])
