"""core.buffered: a CasADi function called through bound buffers equals the plain call."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from arftc.core.buffered import Buffered


def _fn() -> ca.Function:
    x, p = ca.SX.sym("x", 3), ca.SX.sym("p", 2)
    return ca.Function(
        "g", [x, p], [ca.sin(x) * p[0] + p[1], ca.sumsqr(x) * p], ["x", "p"], ["a", "b"]
    )


def test_buffered_call_equals_the_plain_call_and_returns_fresh_arrays():
    f, g = _fn(), Buffered(_fn())
    rng = np.random.default_rng(0)
    first = None
    for _ in range(5):
        x, p = rng.normal(size=3), rng.normal(size=2)
        a, b = g(x, p)
        want = f(x, p)
        assert np.array_equal(a, np.asarray(want[0]).ravel())
        assert np.array_equal(b, np.asarray(want[1]).ravel())
        if first is None:
            first = a
    assert not np.shares_memory(first, a)  # an earlier result is not overwritten


def test_missing_trailing_inputs_are_zero():
    a, b = Buffered(_fn())([1.0, 2.0, 3.0])
    assert np.array_equal(a, np.zeros(3)) and np.array_equal(b, np.zeros(2))


def test_a_wrong_size_names_the_input():
    with pytest.raises(ValueError, match="input 'p' takes 2 values, got 3"):
        Buffered(_fn())(np.ones(3), np.ones(3))
    with pytest.raises(ValueError, match="3 arguments for 2 inputs"):
        Buffered(_fn())(1, 2, 3)


def test_an_integrator_that_fails_raises():
    x, p = ca.SX.sym("x"), ca.SX.sym("p")
    opts = {"max_num_steps": 50}
    plain = ca.integrator("I", "cvodes", {"x": x, "p": p, "ode": p * x**2}, 0.0, 1.0, opts)
    step = Buffered(plain)
    assert step(1.0, (), 0.1)[0][0] == float(plain(x0=1.0, p=0.1)["xf"])
    assert step(1.0, (), 0.1)[0][0] == pytest.approx(1 / 0.9, rel=1e-4)  # x = 1 / (1 - p t)
    with pytest.raises(RuntimeError, match="CV_TOO_MUCH_WORK"):
        step(1.0, (), 10.0)  # blows up at t = 0.1


def test_a_matrix_is_column_major_and_a_sparse_function_is_refused():
    m = ca.SX.sym("m", 2, 3)
    g = Buffered(ca.Function("t", [m], [m.T]))
    a = np.arange(6.0).reshape(2, 3)
    (out,) = g(a)
    assert np.array_equal(out, a.T.ravel(order="F"))  # the nonzeros of m.T, column by column
    x = ca.SX.sym("x", 2)
    with pytest.raises(ValueError, match="d not dense"):
        Buffered(ca.Function("s", [x], [ca.diag(x)], ["x"], ["d"]))
