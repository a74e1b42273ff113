"""The lane integrator on ODEs with known solutions: accuracy, breakpoints, failures, lanes."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from arftc.simulate import dopri5
from arftc.simulate.dopri5 import (
    DIVERGED,
    NONFINITE,
    RUNNING,
    STEP_BUDGET,
    TOO_MANY_STEPS,
    Lane,
    integrate_lanes,
    lane_library,
    lane_rhs,
)


def _fn(name, t, x, p, xdot):
    return ca.Function(name, [t, x, p], [xdot], ["t", "x", "p"], ["ode"])


@pytest.fixture(scope="module")
def oscillator(tmp_path_factory):
    """x'' = -w^2 x (w = p[0]) plus a forcing p[1]: the solution is known in closed form."""
    import os

    os.environ["ARFTC_CACHE_DIR"] = str(tmp_path_factory.mktemp("cache"))
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("p", 2)
    f = _fn("osc", t, x, p, ca.vertcat(x[1], -(p[0] ** 2) * x[0] + p[1]))
    return {L: lane_library(f, "test-osc", L) for L in (1, dopri5.LANES)}


def _lane(t_end, w, force=0.0, x0=(1.0, 0.0), n=101, breaks=()):
    grid = np.unique(np.concatenate([np.linspace(0.0, t_end, n), breaks]))
    seg = np.searchsorted(np.asarray(breaks, dtype=float), grid[1:], side="left")
    params = np.array([[w, force * (s % 2)] for s in range(len(breaks) + 1)], dtype=float)
    return Lane(grid, np.array(x0, dtype=float), params, seg.astype(np.intc))


def _exact(t, w):
    return np.cos(w * t), -w * np.sin(w * t)


def test_the_compiled_right_hand_side_is_the_function(oscillator):
    lib = oscillator[dopri5.LANES]
    L = lib.lanes
    rng = np.random.default_rng(0)
    t, X, P = rng.uniform(0, 1, L), rng.normal(size=(2, L)), rng.uniform(0.5, 2, (2, L))
    got = lane_rhs(lib, t, X, P)
    want = np.column_stack([[X[1, j], -(P[0, j] ** 2) * X[0, j] + P[1, j]] for j in range(L)])
    np.testing.assert_allclose(got, want, rtol=1e-15, atol=1e-15)


@pytest.mark.parametrize("rtol", [1e-6, 1e-9])
def test_accuracy_follows_the_tolerance(oscillator, rtol):
    lanes = [_lane(20.0, w) for w in (0.5, 1.0, 2.0, 3.0)]
    outs, nfev = integrate_lanes(
        oscillator[dopri5.LANES], lanes, rtol=rtol, atol=rtol * 1e-2, max_state=1e8,
        max_interval_steps=100000,
    )  # fmt: skip
    for lane, out in zip(lanes, outs, strict=True):
        assert out.code == RUNNING and out.T.size == lane.grid.size
        xe, ve = _exact(out.T, lane.params[0, 0])
        err = np.max(np.abs(out.X[:, 0] - xe))
        assert err < 300 * rtol  # global error of a tolerance-controlled 5(4) pair
        assert err > 1e-4 * rtol  # and not a lookup of the answer
    assert nfev > 0


def test_a_breakpoint_switches_the_parameters_exactly_there(oscillator):
    """With w = 0 the solution is a polynomial (x'' = F), which the pair integrates exactly."""
    lane = _lane(4.0, 0.0, force=2.0, x0=(0.0, 0.0), breaks=(1.0, 3.0))
    (out,), _ = integrate_lanes(
        oscillator[1], [lane], rtol=1e-8, atol=1e-10, max_state=1e8, max_interval_steps=1000
    )
    t = out.T
    # F = 0 on [0, 1], 2 on (1, 3], 0 on (3, 4]
    v = np.where(t <= 1, 0.0, np.where(t <= 3, 2 * (t - 1), 4.0))
    x = np.where(t <= 1, 0.0, np.where(t <= 3, (t - 1) ** 2, 4.0 + 4.0 * (t - 3)))
    np.testing.assert_allclose(out.X[:, 1], v, atol=1e-12)
    np.testing.assert_allclose(out.X[:, 0], x, atol=1e-12)


def test_a_lane_gives_the_same_bits_in_any_company(oscillator):
    lib = oscillator[dopri5.LANES]
    kw = dict(rtol=1e-7, atol=1e-9, max_state=1e8, max_interval_steps=100000)
    target = _lane(10.0, 1.7, force=0.3, breaks=(4.2,))
    alone, _ = integrate_lanes(lib, [target], **kw)
    others = [_lane(10.0 * (k + 1), 0.3 + k, breaks=(1.0 + k,)) for k in range(6)]
    mixed, _ = integrate_lanes(lib, [*others[:3], target, *others[3:]], chunk=7, **kw)
    np.testing.assert_array_equal(alone[0].X, mixed[3].X)
    assert alone[0].n_steps == mixed[3].n_steps


@pytest.fixture(scope="module")
def blowup(oscillator):
    """x' = p x^2: blows up at t = 1 / (p x0) for p > 0; sqrt(x) - 1 turns NaN below 0."""
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", 1), ca.SX.sym("p", 2)
    f = _fn("blow", t, x, p, p[0] * x**2 + p[1] * ca.sqrt(x))
    return lane_library(f, "test-blow", dopri5.LANES)


def _blow_lane(p, x0=1.0, t_end=2.0):
    grid = np.linspace(0.0, t_end, 201)
    return Lane(grid, np.array([x0]), np.array([p], dtype=float), np.zeros(200, dtype=np.intc))


def test_a_diverging_lane_stops_and_the_others_go_on(blowup):
    lanes = [_blow_lane((1.0, 0.0)), _blow_lane((-1.0, 0.0)), _blow_lane((0.0, 0.0))]
    outs, _ = integrate_lanes(
        blowup, lanes, rtol=1e-8, atol=1e-10, max_state=1e6, max_interval_steps=100000
    )
    bad, good, flat = outs
    assert bad.code == DIVERGED and bad.T[-1] == pytest.approx(0.99)  # the last point before t = 1
    assert np.abs(bad.last).max() > 1e6  # the offending state is kept for the report
    assert good.code == RUNNING and good.T.size == 201
    np.testing.assert_allclose(good.X[:, 0], 1.0 / (1.0 + good.T), rtol=1e-6)
    assert flat.code == RUNNING and np.all(flat.X == 1.0)


def test_a_non_finite_right_hand_side_is_reported(blowup):
    (out,), _ = integrate_lanes(
        blowup, [_blow_lane((0.0, 1.0), x0=-1.0)], rtol=1e-8, atol=1e-10, max_state=1e6,
        max_interval_steps=100000,
    )  # fmt: skip
    assert out.code == NONFINITE and out.T.size == 1


def test_step_limits_and_the_stop_callback(blowup):
    kw = dict(rtol=1e-12, atol=1e-14, max_state=1e6)
    lane = _blow_lane((-1.0, 0.0), t_end=50.0)
    (out,), _ = integrate_lanes(blowup, [lane], max_interval_steps=100000, max_steps=30, **kw)
    assert out.code == STEP_BUDGET and out.n_steps == 30
    (out,), _ = integrate_lanes(blowup, [lane], max_interval_steps=2, **kw)
    assert out.code == TOO_MANY_STEPS
    (out,), _ = integrate_lanes(
        blowup, [lane], max_interval_steps=100000, chunk=10, stop=lambda i, s: True, **kw
    )
    assert out.code == RUNNING and out.T.size == 11  # the first chunk, then stopped


def test_the_library_is_compiled_once_per_structure(oscillator, monkeypatch):
    from arftc.simulate.cache import CACHE

    before = CACHE.stats["jit_compiled"]
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("p", 2)
    f = _fn("osc", t, x, p, ca.vertcat(x[1], -(p[0] ** 2) * x[0] + p[1]))
    again = lane_library(f, "test-osc", dopri5.LANES)
    assert again is oscillator[dopri5.LANES] and CACHE.stats["jit_compiled"] == before
