"""Builds memoised by value: equal plain data share a build, anything else never does."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import warnings
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np
import pytest

from arftc._validation import ConfigError
from arftc.blocks.nussbaum import Nussbaum
from arftc.blocks.rbf import RBFNetwork
from arftc.blocks.sigma import SwitchingSigma
from arftc.controllers.arftc import ARFTC, ARFTCParameters
from arftc.core.memo import BUILDS, BuildMemo, Unkeyable, value_key
from arftc.plant import Plant
from arftc.scenarios.paper import paper_scenario
from arftc.simulate.cache import CACHE

GRID = RBFNetwork.grid(-4.0, 4.0, 25, 1.0)


@dataclass(frozen=True)
class _Pair:
    a: object
    b: object = 0.0


@dataclass(frozen=True)
class _OtherPair:
    a: object
    b: object = 0.0


def test_equal_data_give_equal_keys_and_any_difference_a_different_one():
    same = [
        (_Pair((1, 2.5, "x"), np.arange(3.0)), _Pair((1, 2.5, "x"), np.arange(3.0))),
        ({"a": [1.0, None]}, {"a": [1.0, None]}),
    ]
    for x, y in same:
        assert value_key(x) == value_key(y) and hash(value_key(x)) == hash(value_key(y))
    different = [
        (1, 1.0),  # int and float
        (1, True),
        (0.0, -0.0),  # the bits, not ==
        ((1.0,), [1.0]),
        (np.zeros(2), np.zeros(2, dtype=np.float32)),
        (np.zeros((2, 1)), np.zeros((1, 2))),
        (np.array([1.0, 2.0]), np.array([1.0, 2.0 + 1e-15])),
        ({"a": 1, "b": 2}, {"b": 2, "a": 1}),  # order is kept: a build may iterate
        (_Pair(1.0), _OtherPair(1.0)),  # the class is part of the value
        (_Pair(1.0, 2.0), _Pair(1.0, 3.0)),
        (math.pi, math.nextafter(math.pi, 4.0)),
    ]
    for x, y in different:
        assert value_key(x) != value_key(y), (x, y)


@dataclass(frozen=True)
class _Lazy:
    a: float = 1.0
    b: float = field(init=False)  # never set


@pytest.mark.parametrize(
    "obj", [print, lambda y: y, ca.SX.sym("y"), object(), _Pair(len), np.bool_(True), _Lazy()]
)
def test_callables_symbols_and_objects_have_no_key(obj):
    with pytest.raises(Unkeyable):
        value_key(obj)


def test_the_memo_keeps_only_clean_builds():
    memo = BuildMemo(4)
    calls = []

    def build():
        calls.append(1)
        return object()

    first = memo.get("k", (1.0, "a"), build)
    assert memo.get("k", (1.0, "a"), build) is first and len(calls) == 1
    assert memo.get("other", (1.0, "a"), build) is not first  # kinds do not mix
    assert memo.get("k", (1.0, len), build) is not memo.get("k", (1.0, len), build)
    assert memo.stats["k_unkeyable"] == 2

    def failing():
        calls.append(1)
        raise ValueError("refused")

    for _ in range(2):  # a refusal is raised every time, never kept
        with pytest.raises(ValueError, match="refused"):
            memo.get("k", 2.0, failing)

    def warning():
        warnings.warn("look", UserWarning, stacklevel=1)
        return object()

    for _ in range(2):  # a warning is given every time, as without the memo
        with pytest.warns(UserWarning, match="look"):
            memo.get("k", 3.0, warning)
    assert memo.stats["k_built"] == 3  # one clean, two warning; refusals count nothing
    memo.clear()
    assert memo.get("k", (1.0, "a"), build) is not first


def _controller(**kw):
    plant = paper_scenario(2).plant
    return ARFTC(plant.known, [GRID] * plant.n, ARFTCParameters(**kw), stuck_basis=("sin(t)",))


def _numeric(ctrl: ARFTC, seed: int = 0) -> np.ndarray:
    """The law's derivative and u* at random points, from the given build."""
    e = ctrl.expressions()
    f = ca.Function("f", [e.t, e.y, e.yr, e.state_flat, e.params], [e.derivative, e.u_star])
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(3):
        args = [rng.normal(size=v.numel()) for v in (e.t, e.y, e.yr, e.state_flat)]
        out += [np.asarray(v).ravel() for v in f(*args, e.param_values)]
    return np.concatenate(out)


def test_equal_controllers_share_one_build_equal_to_a_fresh_one():
    a, b = _controller(c=[1.0, 12.0]), _controller(c=[1.0, 12.0])
    assert a is not b and a.expressions() is b.expressions()
    fresh = a._build()  # what the memo saves: the same law, built again
    assert fresh is not a.expressions()
    e = a.expressions()
    g = ca.Function("g", [e.t, e.y, e.yr, e.state_flat, e.params], [e.derivative, e.u_star])
    h = ca.Function(
        "h",
        [fresh.t, fresh.y, fresh.yr, fresh.state_flat, fresh.params],
        [fresh.derivative, fresh.u_star],
    )
    rng = np.random.default_rng(1)
    for _ in range(5):
        args = [rng.normal(size=v.numel()) for v in (e.t, e.y, e.yr, e.state_flat)]
        for u, v in zip(g(*args, e.param_values), h(*args, fresh.param_values), strict=True):
            np.testing.assert_array_equal(np.asarray(u), np.asarray(v))
    with pytest.raises(ValueError, match="read-only"):
        e.param_values[0] = 1.0  # shared: nobody may change it


@pytest.mark.parametrize(
    "change",
    [
        {"c": [1.0, 12.5]},
        {"r_psi": 2.0},
        {"sigma": SwitchingSigma(sigma0=0.2)},
        {"nussbaum": Nussbaum(kind="exp_cos")},
        {"ablate": ["switching_sigma"]},
        {"theta_hat0": {"kappa": 0.1}},
    ],
)
def test_any_changed_constant_is_a_build_of_its_own(change):
    base = _controller()
    other = _controller(**change)
    assert other.expressions() is not base.expressions()
    assert other.to_config() != base.to_config()


def test_changed_networks_stuck_signals_and_subclasses_are_builds_of_their_own():
    base = _controller()
    plant = paper_scenario(2).plant
    net = RBFNetwork.grid(-4.0, 4.0, 25, 1.1)
    others = [
        ARFTC(plant.known, [net, GRID], ARFTCParameters(), stuck_basis=("sin(t)",)),
        ARFTC(plant.known, [GRID] * 2, ARFTCParameters(), stuck_basis=("cos(t)",)),
    ]

    @dataclass(frozen=True, eq=False)
    class Flipped(ARFTC):  # a wrong-sign term, as the theory tests build them
        def _term(self, name, value):
            return -value if name == "taubar1.robust" else value

    flipped = Flipped(plant.known, [GRID] * 2, ARFTCParameters(), stuck_basis=("sin(t)",))
    for o in [*others, flipped]:
        assert o.expressions() is not base.expressions()
    assert not np.allclose(_numeric(flipped), _numeric(base))


def test_a_python_stuck_signal_is_never_shared():
    plant = paper_scenario(2).plant
    before = BUILDS.stats["controller_unkeyable"]
    mk = [
        ARFTC(plant.known, [GRID] * 2, ARFTCParameters(), stuck_basis=(lambda t: ca.sin(t),))
        for _ in range(2)
    ]
    assert mk[0].expressions() is not mk[1].expressions()
    assert BUILDS.stats["controller_unkeyable"] == before + 2


def test_plant_checks_are_shared_but_every_gain_is_still_checked():
    base = paper_scenario(2).plant
    kw = dict(n=base.n, rho=base.rho, q=base.q, f=["-y^2", "0"], phi0=[0, 0])
    Plant(b=[[1.0, 0.3]], **kw)
    before = BUILDS.stats["plant functions_reused"]
    Plant(b=[[1.0, 0.6]], **kw)  # another b: the functions' checks are reused
    assert BUILDS.stats["plant functions_reused"] == before + 1
    with pytest.raises(ConfigError, match="must be nonzero"):
        Plant(b=[[0.0, 0.6]], **kw)  # ... and b's own checks still run
    for _ in range(2):  # a refused function is refused every time
        with pytest.raises(ConfigError, match=r"plant\.f"):
            Plant(b=[[1.0, 0.3]], **{**kw, "f": ["y/0", "0"]})


def test_a_scenario_rebuilt_from_its_file_runs_like_the_first(tmp_path):
    from arftc.config import scenario_from_dict, scenario_to_dict

    sc = paper_scenario(2)
    d = scenario_to_dict(sc)
    d["simulation"]["t_final"] = 5.0
    r1 = scenario_from_dict(d).run()
    CACHE.clear()  # nothing shared: controller, plant checks and integrators rebuilt
    r2 = scenario_from_dict(d).run()
    assert r1.ok and r2.ok
    for name in ("z", "u", "theta_hat"):
        np.testing.assert_array_equal(r1[name], r2[name])  # the same computation, bit for bit
    info = CACHE.info()
    assert "controller_built" in info and "controller_reused" in info


def test_replace_gives_a_new_controller_with_its_own_build():
    a = _controller()
    b = replace(a, params=replace(a.params, r_psi=a.params.r_psi * 2))
    assert b.expressions() is not a.expressions()
    assert not np.array_equal(a.expressions().param_values, b.expressions().param_values)


def test_the_switch_turns_the_memo_off_in_a_new_process():
    code = (
        "from arftc.core.memo import BUILDS\n"
        "from arftc.scenarios.paper import paper_scenario\n"
        "a, b = paper_scenario(2).controller, paper_scenario(2).controller\n"
        "print(a.expressions() is b.expressions(), BUILDS.enabled)\n"
    )
    for value, shared in (("0", "False False"), ("1", "True True")):
        env = {**os.environ, "ARFTC_BUILD_MEMO": value}
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
        assert out.stdout.split() == shared.split(), out.stderr


def test_signal_sizes_are_shared_by_loops_that_differ_in_runtime_values_only():
    """A campaign's probe sizes each grid run from the memo; the sizes are the loop's own."""
    from arftc.simulate.closed_loop import ClosedLoop

    base = paper_scenario(2)
    BUILDS.clear()
    BUILDS.stats.clear()
    sizes = base.loop.signal_sizes
    fn, names = base.loop.outputs
    assert sizes == tuple((k, fn.numel_out(i)) for i, k in enumerate(names))
    late = replace(base.faults.faults[0], onset=35.0)  # a runtime parameter: same sizes
    other = ClosedLoop(
        base.plant, base.controller, base.reference, replace(base.faults, faults=(late,))
    )
    assert other.signal_sizes == sizes and "_symbolic" not in vars(other)
    assert BUILDS.stats["signal sizes_reused"] == 1
    rac = paper_scenario(2, controller="RAC")  # another controller: its own sizes
    assert dict(rac.loop.signal_sizes).keys() != dict(sizes).keys()
    assert BUILDS.stats["signal sizes_built"] == 2
