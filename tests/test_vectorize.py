"""The lane-vectorised C of SX functions equals CasADi's own evaluation, operation by operation."""

from __future__ import annotations

import ctypes
import subprocess

import casadi as ca
import numpy as np
import pytest

from arftc.simulate.dopri5 import LANE_FLAG_SETS
from arftc.simulate.vectorize import LANE_OPS, PRELUDE, lane_kernel, supported

LANES = 4


def _compile(fn: ca.Function, tmp_path, flags: tuple[str, ...], lanes: int = LANES) -> ctypes.CDLL:
    """``fn`` (two inputs, one output) as a lane kernel behind ``int eval(a, b, r)``."""
    src = "\n".join(
        [
            "#include <math.h>",
            "#include <string.h>",
            f"#define LANES {lanes}",
            PRELUDE,
            lane_kernel(fn, "kernel"),
            "int eval(const double *a, const double *b, double *r) {",
            "  const double *arg[2] = {a, b}; double *res[1] = {r};",
            "  kernel(arg, res); return 0; }",
        ]
    )
    c, so = tmp_path / "k.c", tmp_path / f"k{lanes}-{abs(hash(flags))}.so"
    c.write_text(src)
    libs = [f for f in flags if f.startswith("-l")]
    opts = [f for f in flags if not f.startswith("-l")]
    subprocess.run(
        ["gcc", *opts, "-fPIC", "-shared", str(c), "-o", str(so), *libs, "-lm"], check=True
    )
    lib = ctypes.CDLL(str(so))
    dp = ctypes.POINTER(ctypes.c_double)
    lib.eval.argtypes = [dp, dp, dp]
    return lib


def _run(lib: ctypes.CDLL, a: np.ndarray, b: np.ndarray, nout: int) -> np.ndarray:
    """Inputs (n, lanes) lane innermost -> output (nout, lanes)."""
    a, b = np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(b, dtype=float)
    r = np.full((nout, a.shape[1]), 7.0)  # not zero: entries the kernel does not write are zeroed
    dp = ctypes.POINTER(ctypes.c_double)
    lib.eval(a.ctypes.data_as(dp), b.ctypes.data_as(dp), r.ctypes.data_as(dp))
    return r


def _every_op() -> ca.Function:
    """One output per operation of LANE_OPS, on inputs x (2) and y (1)."""
    x, y = ca.SX.sym("x", 2), ca.SX.sym("y")
    a, b = x[0], x[1]
    outs = [
        a + b, a - b, a * b, a / b, -a, ca.exp(a), ca.log(ca.fabs(a) + 0.1), a**b, a**3,
        ca.sqrt(ca.fabs(b)), a**2, 2 * a, ca.sin(a), ca.cos(a), ca.tan(a), ca.asin(ca.tanh(a)),
        ca.acos(ca.tanh(b)), ca.atan(a), a < b, a <= b, a == b, a != b, ca.logic_not(a > 0),
        ca.logic_and(a > 0, b > 0), ca.logic_or(a > 0, b > 0), ca.floor(a), ca.ceil(a),
        ca.fmod(a, b), ca.fabs(a), ca.sign(a), ca.copysign(a, b), ca.if_else(a > b, y, 0.0),
        ca.erf(a), ca.fmin(a, b), ca.fmax(a, b), 1 / b, ca.sinh(a), ca.cosh(a), ca.tanh(a),
        ca.asinh(a), ca.acosh(ca.fabs(a) + 1), ca.atanh(ca.tanh(b) * 0.9), ca.atan2(a, b),
        ca.SX(3.25), y * np.inf, ca.SX(0.0),
    ]  # fmt: skip
    return ca.Function("every_op", [x, y], [ca.vertcat(*outs)])


@pytest.mark.parametrize("flags", LANE_FLAG_SETS, ids=lambda f: " ".join(f[1:3]))
def test_every_operation_matches_casadi_in_every_lane(tmp_path, flags):
    fn = _every_op()
    ops = {fn.instruction_id(k) for k in range(fn.n_instructions())}
    assert len(ops & set(LANE_OPS)) >= 40  # the test covers (nearly) the whole table
    rng = np.random.default_rng(1)
    lib = _compile(fn, tmp_path, flags)
    for _ in range(5):
        X = rng.uniform(-2.0, 2.0, (2, LANES))
        X[:, 0] = [0.0, 1.5]  # sign(0), comparisons with 0
        X[:, 1] = [1.25, 1.25]  # equality
        Y = rng.uniform(-1, 1, (1, LANES))
        got = _run(lib, X, Y, fn.numel_out(0))
        want = np.column_stack([np.asarray(fn(X[:, j], Y[:, j])).ravel() for j in range(LANES)])
        both_nan = np.isnan(got) & np.isnan(want)
        close = np.isclose(got, want, rtol=4e-15, atol=1e-300) | both_nan
        assert close.all(), np.argwhere(~close)


def test_if_else_zero_keeps_zero_where_the_branch_is_nan(tmp_path):
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    fn = ca.Function("f", [x, y], [ca.if_else(x > 0, ca.log(y), 0.0)])
    lib = _compile(fn, tmp_path, LANE_FLAG_SETS[-1])
    got = _run(lib, np.array([[1.0, -1.0, 2.0, -3.0]]), np.array([[-1.0, -1.0, np.e, -1.0]]), 1)
    assert np.isnan(got[0, 0]) and got[0, 1] == 0.0 and got[0, 2] == pytest.approx(1.0)
    assert got[0, 3] == 0.0


def test_lanes_are_independent(tmp_path):
    fn = _every_op()
    lib = _compile(fn, tmp_path, LANE_FLAG_SETS[0])
    rng = np.random.default_rng(2)
    X, Y = rng.uniform(-2, 2, (2, LANES)), rng.uniform(-1, 1, (1, LANES))
    a = _run(lib, X, Y, fn.numel_out(0))
    X2, Y2 = X.copy(), Y.copy()
    X2[:, 1:], Y2[:, 1:] = 1e300, np.nan  # other lanes full of overflow and NaN
    b = _run(lib, X2, Y2, fn.numel_out(0))
    np.testing.assert_array_equal(a[:, 0], b[:, 0])


@pytest.mark.parametrize("flags", LANE_FLAG_SETS, ids=lambda f: " ".join(f[1:3]))
def test_one_lane_and_four_lane_builds_give_the_same_bits(tmp_path, flags):
    fn = _every_op()
    four, one = _compile(fn, tmp_path, flags, 4), _compile(fn, tmp_path, flags, 1)
    rng = np.random.default_rng(3)
    X, Y = rng.uniform(-2, 2, (2, 4)), rng.uniform(-1, 1, (1, 4))
    many = _run(four, X, Y, fn.numel_out(0))
    for j in range(4):
        alone = _run(one, X[:, j : j + 1], Y[:, j : j + 1], fn.numel_out(0))
        np.testing.assert_array_equal(alone[:, 0], many[:, j])


def test_refuses_what_has_no_lane_form():
    x = ca.MX.sym("x")
    assert "not an SX function" in supported(ca.Function("m", [x], [x * 2]))
    s = ca.SX.sym("s", ca.Sparsity.lower(2))
    why = supported(ca.Function("sp", [s], [ca.sum1(ca.sum2(s))]))
    assert why is not None and "sparse" in why
    with pytest.raises(NotImplementedError, match="not an SX function"):
        lane_kernel(ca.Function("m", [x], [x * 2]), "k")
