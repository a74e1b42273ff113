"""Unit tests of ``arftc.controllers``: initial state, configuration, validation, registry, API.

Fast (no simulation): each test builds a controller for a small plant of the class and checks
one property of the code that the exact identities of ``tests/test_identities.py`` do not see
(they hold at any state, so they never look at ``init``, ``to_config`` or the validation).
The plants, controllers and fault schedule are those of the identity tests.
"""

from __future__ import annotations

import dataclasses
import json
import re
from fractions import Fraction
from math import comb
from typing import Any, ClassVar

import casadi as ca
import numpy as np
import pytest

from arftc._limits import set_limit
from arftc._validation import ConfigError
from arftc.blocks.dynamic_gain import DynamicGain
from arftc.blocks.nussbaum import Nussbaum
from arftc.blocks.rbf import RBFNetwork
from arftc.blocks.sigma import SwitchingSigma
from arftc.controllers import _common
from arftc.controllers.ablations import KnownSign
from arftc.controllers.arftc import ARFTC, ARFTCParameters
from arftc.controllers.backstepping import known_rate
from arftc.controllers.base import CONTROLLER_TYPES, register_controller
from arftc.controllers.rac import RAC, RACParameters
from arftc.simulate.closed_loop import ClosedLoop
from tests.test_identities import (
    FAULTS,
    PLANTS,
    RBF,
    REFERENCE,
    STUCK_SIGNAL,
    arftc_controller,
    make_plant,
    rac_controller,
)

BUILD = {"ARFTC": arftc_controller, "RAC": rac_controller}


def _ctrl(kind: str, plant_name: str, **changes: Any) -> Any:
    base = BUILD[kind](make_plant(*PLANTS[plant_name]))
    if not changes:
        return base
    return type(base)(
        base.model, base.rbf, dataclasses.replace(base.params, **changes), base.stuck_basis
    )


def _signals(ctrl: Any, names: list[str]) -> ca.Function:
    e = ctrl.expressions()
    return e.function("sig", [e.signals[k] for k in names])


def _split(ctrl: Any, s: np.ndarray) -> dict[str, np.ndarray]:
    return {k: s[sl] for k, sl in ctrl.layout().slices().items()}


def _yr0(rho: int) -> np.ndarray:
    return np.array([0.4, -0.7, 1.1, 0.9, -1.3, 0.6])[: rho + 1]


THETA0 = {"W": 0.3, "kappa": 1.2, "mu": [0.7], "nu": -0.5}  # one value per block: broadcast


# -- initial state -------------------------------------------------------------------
@pytest.mark.parametrize("plant_name", ["rho2", "rho3", "rho3_m1"])
@pytest.mark.parametrize("kind", ["ARFTC", "RAC"])
def test_zero_initial_errors_start_every_z_i_at_zero(kind, plant_name):
    """``z_2(0) = ... = z_rho(0) = 0`` (RAC: with its ``rhohat y_r^(i-1)`` offsets), z_1 = y - y_r."""
    ctrl = _ctrl(kind, plant_name, theta_hat0=THETA0)
    rho = ctrl.rho
    yr0 = _yr0(rho)
    t0, y0 = 0.3, 1.1
    s0 = ctrl.init(t0, y0, yr0)
    z, alpha = (np.asarray(v).ravel() for v in _signals(ctrl, ["z", "alpha"])(t0, y0, yr0, s0))
    assert z.shape == (rho,)
    assert z[0] == pytest.approx(y0 - yr0[0], abs=1e-15)
    np.testing.assert_allclose(z[1:], 0.0, atol=1e-12)
    # non-vacuous: the alphas (hence the v_m rows) are O(1), not zero
    assert np.all(np.abs(alpha[:-1]) > 1e-2)
    lay = {k: v.reshape(ctrl.layout().shape(k), order="F") for k, v in _split(ctrl, s0).items()}
    vm = lay["v_kappa"][:, 0]
    if kind == "RAC":
        offsets = ctrl.params.rho_hat0 * yr0[1:rho]
    else:
        offsets = np.zeros(rho - 1)
    np.testing.assert_allclose(vm[1:rho], alpha[: rho - 1] + offsets, rtol=1e-12, atol=1e-14)
    # the other rows and every other filter start at zero
    assert vm[0] == 0.0
    assert np.all(vm[rho:] == 0.0)
    assert np.all(lay["v_kappa"][:, 1:] == 0.0)
    for name in ("xi", "Xi", "v_mu", "v_nu"):
        if name in lay:
            assert np.all(lay[name] == 0.0), name


@pytest.mark.parametrize("kind", ["ARFTC", "RAC"])
def test_without_zero_initial_errors_the_filters_start_at_zero(kind):
    ctrl = _ctrl(kind, "rho3", theta_hat0=THETA0, zero_initial_errors=False)
    yr0 = _yr0(3)
    s0 = ctrl.init(0.0, 1.1, yr0)
    lay = ctrl.layout().unflatten(s0)
    for name in ("xi", "Xi", "v_kappa", "v_mu", "v_nu"):
        assert np.all(lay[name] == 0.0), name
    z = np.asarray(_signals(ctrl, ["z"])(0.0, 1.1, yr0, s0)).ravel()
    assert np.all(np.abs(z[1:]) > 1e-2)


@pytest.mark.parametrize("theta0", ["dict", "vector", None])
def test_arftc_init_puts_each_value_in_its_block(theta0):
    ctrl0 = _ctrl("ARFTC", "rho3_m1")
    p = ctrl0.filters.n_theta
    sl = ctrl0.theta_slices()
    full = np.linspace(-1.0, 1.0, p)
    blocks = {"W": [0.3], "kappa": [1.2, -0.4], "mu": 0.7, "nu": [-0.5]}
    spec = {"dict": blocks, "vector": list(full), None: None}[theta0]
    ctrl = _ctrl(
        "ARFTC",
        "rho3_m1",
        theta_hat0=spec,
        psi_hat0=0.35,
        k0=-2.5,
        dynamic_gain=DynamicGain("bounded", 0.6, "0.5*y^2 + 0.1", 1.7),
        zero_initial_errors=False,
    )
    s0 = ctrl.init(0.0, 0.2, _yr0(3))
    assert s0.shape == (ctrl.layout().size,)
    lay = ctrl.layout().unflatten(s0)
    assert lay["psi_hat"].item() == 0.35
    assert lay["k"].item() == -2.5
    assert lay["l"].item() == 1.7
    th = lay["theta_hat"].ravel()
    if theta0 == "dict":
        want = np.zeros(p)
        want[sl["W"]] = 0.3  # a one-value block is broadcast
        want[sl["kappa"]] = [1.2, -0.4]
        want[sl["mu"]] = 0.7
        want[sl["nu"]] = -0.5
        np.testing.assert_array_equal(th, want)
    elif theta0 == "vector":
        np.testing.assert_array_equal(th, full)
    else:
        np.testing.assert_array_equal(th, np.zeros(p))


def test_rac_init_puts_rho_hat0_and_l_in_their_blocks():
    ctrl = _ctrl("RAC", "rho2", theta_hat0={"kappa": 0.9}, zero_initial_errors=False)
    lay = ctrl.layout().unflatten(ctrl.init(0.0, 0.2, _yr0(2)))
    assert lay["rho_hat"].item() == ctrl.params.rho_hat0 == 0.5
    assert lay["l"].item() == ctrl.params.l == 1.7
    np.testing.assert_array_equal(lay["theta_hat"].ravel()[ctrl.theta_slices()["kappa"]], 0.9)
    assert set(ctrl.layout().names) >= {"theta_hat", "rho_hat", "l"}
    assert "psi_hat" not in ctrl.layout().names


def test_initial_state_coerces_values_and_yr0():
    """Integer values and a list ``yr0`` work (floats in the state)."""
    ctrl = _ctrl("RAC", "rho3", theta_hat0=THETA0)
    e = ctrl.expressions()
    values = {"theta_hat": ctrl._theta0, "rho_hat": 2, "l": 3}
    yr0 = [0, 1, 2, 3]
    x = _common.initial_state(
        ctrl.layout(), values, e, 0.0, 1.0, yr0, lambda i: 2 * float(yr0[i - 1])
    )
    assert x.dtype == np.float64
    z = np.asarray(_signals(ctrl, ["z"])(0.0, 1.0, np.array(yr0, float), x)).ravel()
    # the offset passed in is twice rhohat y_r^(i-1): z_i(0) = (2 - rho_hat) y_r^(i-1) = 0 * ...
    np.testing.assert_allclose(z[1:], 0.0, atol=1e-12)


# -- the controller interface ----------------------------------------------------------
@pytest.mark.parametrize("plant_name", ["rho2", "rho3_m1"])
@pytest.mark.parametrize("kind", ["ARFTC", "RAC"])
def test_controller_derivative_is_the_closed_loop_controller_part(kind, plant_name):
    """``Controller.derivative(t, y, s, y_r)`` = the controller rows of ``X'`` and the commands ``v``."""
    ctrl = _ctrl(kind, plant_name, theta_hat0=THETA0)
    plant = make_plant(*PLANTS[plant_name])
    loop = ClosedLoop(plant, ctrl, REFERENCE, FAULTS)
    rng = np.random.default_rng(1)
    out_fn, out_names = loop.outputs
    for t in (0.2, 0.8, 1.7):
        x = rng.uniform(-1, 1, plant.n)
        s = ctrl.init(t, x[0], REFERENCE(t, ctrl.rho).ravel()) + 0.3 * rng.standard_normal(
            ctrl.layout().size
        )
        X = np.concatenate([x, s])
        P = loop.parameters(t)
        yr = REFERENCE(t, ctrl.rho).ravel()
        ds, v = ctrl.derivative(t, x[0], s, yr)
        Xdot = np.asarray(loop.rhs(t, X, P)).ravel()
        np.testing.assert_allclose(ds, Xdot[plant.n :], rtol=1e-12, atol=1e-12)
        logged = dict(zip(out_names, out_fn(t, X, P), strict=True))
        np.testing.assert_allclose(v, np.asarray(logged["v"]).ravel(), rtol=1e-12, atol=1e-12)
        assert ds.shape == (ctrl.layout().size,) and v.shape == (plant.q,)
        assert np.all(np.abs(ds) > 0) or np.count_nonzero(ds) > ds.size // 2
    # the numeric function is built once and cached
    assert ctrl._numeric_cache["deriv"] is ctrl._numeric_cache["deriv"]
    fn = ctrl._numeric_cache["deriv"]
    ctrl.derivative(0.1, 0.2, s, yr)
    assert ctrl._numeric_cache["deriv"] is fn
    assert fn.n_out() == 2 and fn.n_in() == 4


@pytest.mark.parametrize("kind", ["ARFTC", "RAC"])
def test_gain_l_constant_for_rac_dynamic_for_arftc(kind):
    """RAC's observer gain is constant (``l' = 0``); ARFTC's follows the dynamic-gain law (eq. 14)."""
    ctrl = _ctrl(kind, "rho3", theta_hat0=THETA0)
    sl = ctrl.layout().slices()["l"]
    rng = np.random.default_rng(2)
    for _ in range(4):
        s = ctrl.init(0.5, 0.3, _yr0(3)) + 0.2 * rng.standard_normal(ctrl.layout().size)
        s[sl.start] = rng.uniform(1.2, 3.0)
        y = float(rng.uniform(-1.5, 1.5))
        ds, _ = ctrl.derivative(0.5, y, s, _yr0(3))
        if kind == "RAC":
            assert ds[sl.start] == 0.0
        else:
            want = float(ctrl.params.dynamic_gain.derivative(s[sl.start], y))
            assert abs(want) > 1e-2
            assert ds[sl.start] == pytest.approx(want, rel=1e-13)


# -- configuration ---------------------------------------------------------------------
ARFTC_PARAMS = ARFTCParameters(
    c=(1.5, 2.5),
    d=(0.25, 0.75),
    damping="observer_gain_weighted",
    damping_exponent=2.5,
    delta=0.4,
    gamma_W=0.1,
    gamma_kappa=0.2,
    gamma_mu=0.3,
    gamma_nu=0.4,
    Gamma=(1, 2),
    r_psi=0.6,
    sigma_psi=0.7,
    sigma=SwitchingSigma(0.8, 9.0, False),
    nussbaum=Nussbaum("k2sin"),
    dynamic_gain=DynamicGain("bounded", 0.9, "0.5*y^2", 1.25),
    q=(2.0, 1.0),
    k0=-1.5,
    psi_hat0=0.05,
    theta_hat0={"kappa": [1, 2]},
    zero_initial_errors=False,
    robust=False,
    ablate=("nussbaum", "rbf_learning"),
    known_sign=KnownSign(-1, 0.5, -0.4),
)
ARFTC_CONFIG = {
    "c": [1.5, 2.5],
    "d": [0.25, 0.75],
    "damping": "observer_gain_weighted",
    "damping_exponent": 2.5,
    "delta": 0.4,
    "gamma_W": 0.1,
    "gamma_kappa": 0.2,
    "gamma_mu": 0.3,
    "gamma_nu": 0.4,
    "Gamma": [1.0, 2.0],
    "r_psi": 0.6,
    "sigma_psi": 0.7,
    "sigma": {"sigma0": 0.8, "M": 9.0, "smooth": False},
    "nussbaum": {"kind": "k2sin"},
    "dynamic_gain": {"law": "bounded", "kappa": 0.9, "gamma": "0.5*y^2", "l0": 1.25},
    "q": [2.0, 1.0],
    "k0": -1.5,
    "psi_hat0": 0.05,
    "theta_hat0": {"kappa": [1.0, 2.0]},
    "zero_initial_errors": False,
    "robust": False,
    "ablate": ["rbf_learning", "nussbaum"],  # in the registry's order
    "known_sign": {"sign": -1, "gamma": 0.5, "rho_hat0": -0.4},
}
RAC_PARAMS = RACParameters(
    c=2.0,
    d=(0.25, 0.75),
    gamma_W=0.1,
    gamma_kappa=0.2,
    gamma_mu=0.3,
    gamma_nu=0.4,
    Gamma=(1, 2, 3),
    gamma_rho=0.6,
    sign=-1,
    rho_hat0=-0.3,
    l=2.5,
    q=(3.0, 2.0),
    theta_hat0=[1, 2, 3],
    zero_initial_errors=False,
)
RAC_CONFIG = {
    "c": 2.0,
    "d": [0.25, 0.75],
    "gamma_W": 0.1,
    "gamma_kappa": 0.2,
    "gamma_mu": 0.3,
    "gamma_nu": 0.4,
    "Gamma": [1.0, 2.0, 3.0],
    "gamma_rho": 0.6,
    "sign": -1,
    "rho_hat0": -0.3,
    "l": 2.5,
    "q": [3.0, 2.0],
    "theta_hat0": [1.0, 2.0, 3.0],
    "zero_initial_errors": False,
}


def _same_types(a: Any, b: Any) -> bool:
    if isinstance(a, dict):
        return (
            isinstance(b, dict) and a.keys() == b.keys() and all(_same_types(a[k], b[k]) for k in a)
        )
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(map(_same_types, a, b))
    return type(a) is type(b)


def _arftc_from_config(cfg: dict[str, Any]) -> ARFTCParameters:
    dg = cfg["dynamic_gain"]
    keys = ("c", "d", "delta", "gamma_W", "gamma_kappa", "gamma_mu", "gamma_nu", "Gamma")
    keys += (
        "r_psi",
        "sigma_psi",
        "q",
        "k0",
        "psi_hat0",
        "theta_hat0",
        "damping",
        "damping_exponent",
    )
    return ARFTCParameters(
        **{k: cfg[k] for k in keys},
        sigma=SwitchingSigma(**cfg["sigma"]),
        nussbaum=Nussbaum(**cfg["nussbaum"]),
        dynamic_gain=DynamicGain(dg["law"], dg["kappa"], dg["gamma"], dg["l0"]),
        zero_initial_errors=cfg["zero_initial_errors"],
        robust=cfg["robust"],
        ablate=cfg["ablate"],
        known_sign=KnownSign(**cfg["known_sign"]),
    )


@pytest.mark.parametrize(
    ("params", "expected", "rebuild"),
    [
        (ARFTC_PARAMS, ARFTC_CONFIG, _arftc_from_config),
        (RAC_PARAMS, RAC_CONFIG, lambda cfg: RACParameters(**cfg)),
    ],
    ids=["ARFTC", "RAC"],
)
def test_parameters_to_config_round_trip(params, expected, rebuild):
    """Every field under its own key, with JSON types; config -> parameters -> the same config."""
    cfg = params.to_config()
    assert cfg == expected
    assert _same_types(cfg, expected), cfg
    assert json.loads(json.dumps(cfg)) == cfg
    assert rebuild(json.loads(json.dumps(cfg))).to_config() == cfg


def test_parameters_defaults_to_config():
    """The documented defaults (paper example, sect. 4)."""
    a = ARFTCParameters().to_config()
    assert a["c"] == [1.0, 12.0] and a["d"] == 0.5 and a["delta"] == 0.5
    assert (a["gamma_W"], a["gamma_kappa"], a["gamma_mu"], a["gamma_nu"]) == (0.5, 1.0, 55.0, 55.0)
    assert (a["r_psi"], a["sigma_psi"], a["k0"], a["psi_hat0"]) == (1.5, 0.05, float(np.pi), 0.0)
    assert a["Gamma"] is None and a["q"] is None and a["theta_hat0"] is None
    assert a["zero_initial_errors"] is True and a["robust"] is True
    assert a["nussbaum"] == {"kind": Nussbaum().kind}
    r = RACParameters().to_config()
    assert r["c"] == [1.0, 12.0] and r["d"] == 0.5
    assert (r["gamma_W"], r["gamma_kappa"], r["gamma_mu"], r["gamma_nu"]) == (0.5, 1.0, 55.0, 55.0)
    assert (r["gamma_rho"], r["sign"], r["rho_hat0"], r["l"]) == (1.0, 1, 0.77, 3.0)
    assert r["Gamma"] is None and r["q"] is None and r["theta_hat0"] is None
    assert r["zero_initial_errors"] is True


@pytest.mark.parametrize("kind", ["ARFTC", "RAC"])
def test_controller_to_config(kind):
    ctrl = _ctrl(kind, "rho3")
    cfg = ctrl.to_config()
    assert cfg["type"] == kind == ctrl.name
    assert cfg["q"] == list(ctrl.filters.q_gain)  # the filters' resolved q wins over params.q
    assert cfg["stuck_basis"] == [STUCK_SIGNAL]
    assert cfg["rbf"] == [RBF.to_config()] * 3
    rest = {k: v for k, v in cfg.items() if k not in ("type", "q", "rbf", "stuck_basis")}
    own = ("q", "theta_hat0")  # resolved: the filters' q, theta_hat0 by block
    assert rest.pop("theta_hat0") == {k: 0.0 for k in ("W", "kappa", "mu", "nu")}
    assert rest == {k: v for k, v in ctrl.params.to_config().items() if k not in own}


@pytest.mark.parametrize("kind", ["ARFTC", "RAC"])
def test_controller_config_resolves_theta_hat0_by_block(kind):
    base = _ctrl(kind, "rho3_m1")
    sl = base.theta_slices()
    full = np.linspace(-1.0, 1.0, base.filters.n_theta)
    want = {k: full[s].tolist() if s.stop - s.start > 1 else full[s][0] for k, s in sl.items()}
    assert _ctrl(kind, "rho3_m1", theta_hat0=list(full)).to_config()["theta_hat0"] == want
    blocks = {"kappa": [0.5, 0.5], "mu": 0.25}  # equal values: one number for the block
    cfg = _ctrl(kind, "rho3_m1", theta_hat0=blocks).to_config()["theta_hat0"]
    assert cfg == {"W": 0.0, "kappa": 0.5, "mu": 0.25, "nu": 0.0}
    assert all(type(v) is float for v in cfg.values())
    assert _ctrl(kind, "rho3_m1", theta_hat0=cfg).to_config()["theta_hat0"] == cfg  # round trip
    bare = type(base)(base.model, base.rbf, base.params, ())  # no stuck signals: no nu entries
    assert bare.theta_slices()["nu"] == slice(sl["nu"].start, sl["nu"].start)
    assert list(bare.to_config()["theta_hat0"]) == ["W", "kappa", "mu"]
    json.dumps(cfg)


def test_parameters_config_is_plain_floats_and_lists():
    prm = ARFTCParameters(c=2, Gamma=(1, 2), theta_hat0={"kappa": (1, 2), "mu": 3})
    cfg = prm.to_config()
    assert cfg["c"] == 2.0 and type(cfg["c"]) is float
    assert cfg["Gamma"] == [1.0, 2.0] and all(type(v) is float for v in cfg["Gamma"])
    assert cfg["theta_hat0"] == {"kappa": [1.0, 2.0], "mu": 3.0}
    assert type(cfg["theta_hat0"]["mu"]) is float
    assert cfg["q"] is None and cfg["sigma"] == {"sigma0": 0.1, "M": 30.0, "smooth": True}
    assert list(cfg) == [f.name for f in dataclasses.fields(prm)]  # every field, in order
    assert ARFTCParameters(**{**cfg, "sigma": SwitchingSigma(**cfg["sigma"])}) == prm


# -- validation ----------------------------------------------------------------------
def _field(fn: Any) -> str:
    """The key ``fn``'s ConfigError names, without an entry's index (``c[1]`` is ``c``)."""
    with pytest.raises(ConfigError) as info:
        fn()
    return re.sub(r"\[\d+\]$", "", info.value.field)


@pytest.mark.parametrize("kind", ["ARFTC", "RAC"])
def test_step_gains_are_validated(kind):
    for key in ("c", "d"):
        assert _field(lambda k=key: _ctrl(kind, "rho3", **{k: [1.0, 2.0]})) == f"controller.{key}"
        for bad in (0.0, -1.0, [1.0, 0.0, 1.0], [1.0, float("nan"), 1.0], float("inf")):
            assert _field(lambda k=key, b=bad: _ctrl(kind, "rho3", **{k: b})) == f"controller.{key}"
    ctrl = _ctrl(kind, "rho3", c=2, d=[1, 2, 3])
    assert ctrl._c == (2.0, 2.0, 2.0) and ctrl._d == (1.0, 2.0, 3.0)
    assert all(type(v) is float for v in ctrl._c + ctrl._d)


def test_arftc_delta_is_validated():
    assert _field(lambda: _ctrl("ARFTC", "rho3", delta=[1.0, 2.0])) == "controller.delta"
    assert _field(lambda: _ctrl("ARFTC", "rho3", delta=0.0)) == "controller.delta"
    assert _ctrl("ARFTC", "rho3", delta=0.3)._delta == (0.3, 0.3, 0.3)


def test_per_step():
    assert _common.per_step("x", [[1, 2]], 2) == (1.0, 2.0)
    assert _common.per_step("x", 3, 1) == (3.0,)
    assert _common.per_step("x", [0.0, 1.0], 2, positive=False) == (0.0, 1.0)
    assert _field(lambda: _common.per_step("x", [-1e-9, 1.0], 2, positive=False)) == "controller.x"
    assert _field(lambda: _common.per_step("x", [0.0, 1.0], 2)) == "controller.x"
    assert _field(lambda: _common.per_step("x", [1e-300, -1e-300], 2)) == "controller.x"
    assert _field(lambda: _common.per_step("x", [1.0, 1.0, 1.0], 2)) == "controller.x"
    assert _field(lambda: _common.per_step("x", [], 2)) == "controller.x"
    assert _field(lambda: _common.per_step("x", float("nan"), 2, positive=False)) == "controller.x"


@pytest.mark.parametrize("kind", ["ARFTC", "RAC"])
def test_gamma_diagonal(kind):
    ctrl = _ctrl(kind, "rho3_m1")
    p, sl = ctrl.filters.n_theta, ctrl.theta_slices()
    G = ctrl._Gamma
    assert G.shape == (p,)
    prm = ctrl.params
    for block, gain in (
        ("W", prm.gamma_W),
        ("kappa", prm.gamma_kappa),
        ("mu", prm.gamma_mu),
        ("nu", prm.gamma_nu),
    ):
        assert sl[block].stop > sl[block].start
        np.testing.assert_array_equal(G[sl[block]], gain)
    full = np.arange(p, dtype=float)  # a zero entry is allowed (>= 0)
    np.testing.assert_array_equal(_ctrl(kind, "rho3_m1", Gamma=list(full))._Gamma, full)
    np.testing.assert_array_equal(_ctrl(kind, "rho3_m1", Gamma=[list(full)])._Gamma, full)
    for bad in (list(full[:-1]), [*full, 1.0], [-1.0, *full[1:]], [float("nan"), *full[1:]]):
        assert _field(lambda b=bad: _ctrl(kind, "rho3_m1", Gamma=b)) == "controller.Gamma"
    assert _field(lambda: _ctrl(kind, "rho3_m1", Gamma=[float("inf"), *full[1:]])) == (
        "controller.Gamma"
    )


@pytest.mark.parametrize("kind", ["ARFTC", "RAC"])
def test_theta_hat0_is_validated(kind):
    ctrl = _ctrl(kind, "rho3_m1")
    p = ctrl.filters.n_theta
    assert _field(lambda: _ctrl(kind, "rho3_m1", theta_hat0={"lambda": [1.0]})) == (
        "controller.theta_hat0.lambda"
    )
    assert _field(lambda: _ctrl(kind, "rho3_m1", theta_hat0=[0.0] * (p + 1))) == (
        "controller.theta_hat0"
    )
    assert _field(lambda: _ctrl(kind, "rho3_m1", theta_hat0=[0.0] * (p - 1))) == (
        "controller.theta_hat0"
    )
    with pytest.raises(ValueError):  # a block value of the wrong size
        _ctrl(kind, "rho3_m1", theta_hat0={"kappa": [1.0, 2.0, 3.0]})
    np.testing.assert_array_equal(_ctrl(kind, "rho3_m1", theta_hat0=[[1.0] * p])._theta0, 1.0)
    v = _common.theta_vector(ctrl.filters, None, "f")
    assert v.shape == (p,) and np.all(v == 0.0)


@pytest.mark.parametrize("kind", ["ARFTC", "RAC"])
def test_k_filter_gain_q(kind):
    """Default ``q``: the coefficients of ``(s + 1)^n``; a non-Hurwitz ``q`` names ``q``."""
    plant = make_plant(*PLANTS["rho3_m1"])
    cls, prm_cls = (ARFTC, ARFTCParameters) if kind == "ARFTC" else (RAC, RACParameters)
    ctrl = cls(plant.known, [RBF] * plant.n, prm_cls(c=1.0, d=1.0), (STUCK_SIGNAL,))
    assert ctrl.filters.q_gain == tuple(float(comb(4, i)) for i in range(1, 5))
    bad = prm_cls(c=1.0, d=1.0, q=(-1.0, 1.0, 1.0, 1.0))
    with pytest.raises(ConfigError) as info:
        cls(plant.known, [RBF] * plant.n, bad, ())
    assert info.value.field.endswith("q")
    with pytest.raises(ConfigError) as info:
        cls(plant, [RBF] * plant.n, prm_cls(c=1.0, d=1.0), ())  # the plant, not its known model
    assert info.value.field == "controller.model"


@pytest.mark.parametrize("kind", ["ARFTC", "RAC"])
def test_a_controller_takes_its_own_parameters_and_a_sequence_of_networks(kind):
    """Another K-filter law's parameters (a sibling class) and an RBF network or a string
    where one per f_i is due are refused at construction, naming what is expected."""
    plant = make_plant(*PLANTS["rho3_m1"])
    cls, prm_cls, other = (
        (ARFTC, ARFTCParameters, RACParameters)
        if kind == "ARFTC"
        else (RAC, RACParameters, ARFTCParameters)
    )
    with pytest.raises(TypeError, match=f"params must be {prm_cls.__name__}, got {other.__name__}"):
        cls(plant.known, [RBF] * plant.n, other(c=1.0, d=1.0), ())
    for rbf in ("none", RBF, 5):
        with pytest.raises(TypeError, match="rbf must be a sequence of RBFNetwork or None"):
            cls(plant.known, rbf, prm_cls(c=1.0, d=1.0), ())


@pytest.mark.parametrize("kind", ["ARFTC", "RAC"])
def test_theta_blocks_of_the_wrong_size_are_refused_by_name(kind):
    sizes = {k: sl.stop - sl.start for k, sl in _ctrl(kind, "rho3_m1").theta_slices().items()}
    assert sizes["kappa"] == 2
    for ok in (0.5, [0.5], [0.5, -0.5]):  # one value for the block, or one per entry
        assert _ctrl(kind, "rho3_m1", theta_hat0={"kappa": ok}).init(0.0, 0.0, _yr0(3)).size
    with pytest.raises(ConfigError) as info:
        _ctrl(kind, "rho3_m1", theta_hat0={"W": 0.0, "kappa": [1.0, 2.0, 3.0]})
    assert info.value.field == "controller.theta_hat0.kappa"
    assert info.value.reason == "expected 1 or 2 values (the size of the kappa block), got 3"


def test_controller_memory_is_checked_before_the_build():
    base = _ctrl("ARFTC", "rho3")
    n, rho = base.model.n, base.model.rho
    assert (n, rho) == (3, 3)
    # 256 centres: 4 KiB x 256 x n x rho = exactly 9 MiB of expressions
    big = [RBFNetwork.grid(-4.0, 4.0, k) for k in (86, 85, 85)]

    def make() -> Any:
        return type(base)(base.model, big, base.params, base.stuck_basis)

    set_limit("memory_mib", 8)
    try:
        with pytest.raises(ConfigError) as info:
            make()
        assert info.value.field == "controller.rbf"
        what = "the controller (256 RBF centres, n = 3, rho = 3) needs about 9 MiB"
        assert info.value.reason.startswith(what), info.value.reason
        set_limit("memory_mib", 9)  # the estimate itself is allowed
        assert make().filters.rbf[0].size == 86
    finally:
        set_limit("memory_mib", None)


ARFTC_NONNEG = ("gamma_W", "gamma_kappa", "gamma_mu", "gamma_nu", "r_psi", "sigma_psi", "psi_hat0")
RAC_NONNEG = ("gamma_W", "gamma_kappa", "gamma_mu", "gamma_nu", "gamma_rho")


@pytest.mark.parametrize(
    ("cls", "keys"), [(ARFTCParameters, ARFTC_NONNEG), (RACParameters, RAC_NONNEG)]
)
def test_nonnegative_gains_are_validated(cls, keys):
    for key in keys:
        for bad in (-1e-9, float("nan"), float("inf"), True, "1.0", None, [1.0]):
            assert _field(lambda k=key, b=bad: cls(**{k: b})) == f"controller.{key}", (key, bad)
        assert getattr(cls(**{key: 0}), key) == 0  # zero and ints are fine
        assert getattr(cls(**{key: 0.0}), key) == 0.0


def test_arftc_parameters_are_validated():
    for bad in (float("nan"), float("inf"), -float("inf")):
        assert _field(lambda b=bad: ARFTCParameters(k0=b)) == "controller.k0"
    assert ARFTCParameters(k0=-3.0).k0 == -3.0
    for key, bad in (
        ("sigma", 0.4),
        ("nussbaum", "k2cos"),
        ("dynamic_gain", None),
        ("sigma", Nussbaum()),
        ("nussbaum", DynamicGain()),
        ("dynamic_gain", SwitchingSigma()),
    ):
        assert _field(lambda k=key, b=bad: ARFTCParameters(**{k: b})) == f"controller.{key}"


def test_rac_parameters_are_validated():
    for bad in (0, 2, -2, 0.5):
        assert _field(lambda b=bad: RACParameters(sign=b)) == "controller.sign"
    assert RACParameters(sign=-1).sign == -1
    for bad in (float("nan"), float("inf")):
        assert _field(lambda b=bad: RACParameters(rho_hat0=b)) == "controller.rho_hat0"
    assert RACParameters(rho_hat0=-2.0).rho_hat0 == -2.0
    for bad in (0.999, 0.0, -3.0, float("nan"), float("inf")):
        assert _field(lambda b=bad: RACParameters(l=b)) == "controller.l"
    assert RACParameters(l=1.0).l == 1.0


# -- registry ------------------------------------------------------------------------
def test_register_controller():
    assert CONTROLLER_TYPES["ARFTC"] is ARFTC and CONTROLLER_TYPES["RAC"] is RAC
    assert register_controller(ARFTC) is ARFTC  # the same class again is fine

    class Nameless(RAC):  # inherits RAC's name, has none of its own
        pass

    class Empty(RAC):
        name: ClassVar[str] = ""

    class NotAString(RAC):
        name = 3  # type: ignore[assignment]

    class Twin(RAC):
        name: ClassVar[str] = "RAC"

    class Fresh(RAC):
        name: ClassVar[str] = "test-controllers-fresh"

    for cls in (Nameless, Empty, NotAString, Twin):
        with pytest.raises(TypeError):
            register_controller(cls)
    assert CONTROLLER_TYPES["RAC"] is RAC
    try:
        assert register_controller(Fresh) is Fresh
        assert CONTROLLER_TYPES["test-controllers-fresh"] is Fresh
        assert register_controller(Fresh) is Fresh
    finally:
        CONTROLLER_TYPES.pop("test-controllers-fresh", None)


# -- the named terms of the law are an API ---------------------------------------------
# Names are "<quantity><step>.<term>"; the estimate rates of step 1 (k_dot, rho_hat_dot) are
# single terms named by their quantity alone.
ARFTC_STEP1 = [
    "taubar1.damping",
    "taubar1.omega0",
    "taubar1.regressor",
    "taubar1.reference",
    "taubar1.robust",
    "tau1.regressor",
    "tau1.leakage",
    "k_dot",
    "tau_psi1.robust",
    "tau_psi1.leakage",
    "alpha1.nussbaum",
]
ARFTC_STEP_I = [
    "tau{i}.regressor",
    "tau_psi{i}.robust",
    "alpha{i}.coupling",
    "alpha{i}.damping",
    "alpha{i}.filter_q",
    "alpha{i}.filter_F",
    "alpha{i}.regressor",
    "alpha{i}.known_rate",
    "alpha{i}.robust",
    "alpha{i}.tuning_psi",
    "alpha{i}.tuning_theta",
]
ARFTC_FINAL = ["u_star.next_filter"]
RAC_STEP1 = [
    "abar1.damping",
    "abar1.omega0",
    "abar1.regressor",
    "tau1.regressor",
    "tau1.kappa_m",
    "rho_hat_dot",
    "alpha1.rho_hat",
]
RAC_STEP_I = [
    "z{i}.reference",
    "tau{i}.regressor",
    "alpha{i}.coupling",
    "alpha{i}.damping",
    "alpha{i}.filter_q",
    "alpha{i}.filter_F",
    "alpha{i}.regressor",
    "alpha{i}.known_rate",
    "alpha{i}.reference_rate",
    "alpha{i}.tuning_theta",
]
RAC_FINAL = ["u_star.next_filter", "u_star.reference"]
TERM_NAMES = {
    "ARFTC": (ARFTC_STEP1, ARFTC_STEP_I, ARFTC_FINAL, ["tau2.kappa_m"]),
    "RAC": (RAC_STEP1, RAC_STEP_I, RAC_FINAL, []),
}


def _recorded_terms(ctrl: Any) -> list[str]:
    seen: list[str] = []

    class Recording(type(ctrl)):  # type: ignore[misc]
        def _term(self, name: str, value: Any) -> Any:
            seen.append(name)
            return value

    Recording(ctrl.model, ctrl.rbf, ctrl.params, ctrl.stuck_basis).expressions()
    return seen


@pytest.mark.parametrize("plant_name", ["rho3_m1", "rho4"])
@pytest.mark.parametrize("kind", ["ARFTC", "RAC"])
def test_term_names_are_the_documented_list(kind, plant_name):
    ctrl = _ctrl(kind, plant_name)
    step1, step_i, final, step2 = TERM_NAMES[kind]
    expected = list(step1) + list(step2)
    for i in range(2, ctrl.rho + 1):
        expected += [n.format(i=i) for n in step_i]
    expected += final
    seen = _recorded_terms(ctrl)
    assert len(seen) == len(set(seen)), seen  # each name once
    assert sorted(seen) == sorted(expected)
    pattern = re.compile(r"^[a-z_]+[1-9][0-9]*\.[a-z_]+[A-Za-z0-9_]*$|^u_star\.[a-z_]+$")
    for name in seen:
        assert pattern.match(name) or name in ("k_dot", "rho_hat_dot"), name


# -- the symbolic interface ------------------------------------------------------------
SIGNALS = {
    "ARFTC": {"z", "alpha", "u_star", "xhat", "dalpha_dy", "N", "sigma", "taubar1"},
    "RAC": {"z", "alpha", "u_star", "xhat", "dalpha_dy"},
}


@pytest.mark.parametrize("plant_name", ["rho2", "rho3_m1"])
@pytest.mark.parametrize("kind", ["ARFTC", "RAC"])
def test_expressions_interface(kind, plant_name):
    """The documented fields of ``ControllerExpressions``: names, shapes, one symbol per block."""
    ctrl = _ctrl(kind, plant_name)
    e = ctrl.expressions()
    lay = ctrl.layout()
    rho, n = ctrl.rho, ctrl.model.n
    assert set(e.signals) == SIGNALS[kind]
    assert ca.is_equal(e.signals["u_star"], e.u_star)
    assert e.signals["z"].numel() == rho and e.signals["alpha"].numel() == rho
    assert e.signals["dalpha_dy"].numel() == rho - 1
    assert e.signals["xhat"].numel() == n
    assert list(e.state) == list(lay.names)
    for name, (r, c) in lay.blocks:
        assert e.state[name].shape == (r, c) and e.state[name].is_symbolic()
    assert ca.is_equal(e.state_flat, lay.flatten(e.state))
    assert e.yr.numel() == rho + 1 and e.t.is_symbolic() and e.y.is_symbolic()
    assert e.derivative.numel() == lay.size
    assert e.commands.numel() == ctrl.q
    assert len(e.alpha_rates) == rho - 1
    assert ctrl.expressions() is e  # built once
    assert ctrl.logged_blocks() == type(ctrl).logged
    assert set(ctrl.logged_blocks()) <= set(lay.names)


@pytest.mark.parametrize("column", [0, 1])
@pytest.mark.parametrize("kind", ["ARFTC", "RAC"])
def test_the_build_refuses_an_alpha_that_depends_on_an_input_row(kind, column):
    """``alpha_{i-1}`` may not depend on the filter rows ``u*`` enters (structure check)."""
    base = _ctrl(kind, "rho3_m1")  # m = 1: u* enters two filter columns
    m = base.model.m

    class Broken(type(base)):  # type: ignore[misc]
        def _step_terms(self, ctx: Any, i: int, zi: Any, dady: Any) -> dict[str, Any]:
            out = dict(super()._step_terms(ctx, i, zi, dady))
            if i == 2:
                out["bad"] = ctx.s["v_kappa"][self.model.input_row(m - column), column]
            return out

    with pytest.raises(RuntimeError, match=r"alpha_2 depends on"):
        Broken(base.model, base.rbf, base.params, base.stuck_basis).expressions()


# -- exact numbers, complex values, the AD rate --------------------------------------
def test_design_constants_accept_exact_numbers_and_refuse_complex_values():
    """Fractions are read as floats (``c``, ``Gamma``, ``theta_hat0``); a complex value is refused."""
    half = Fraction(1, 2)
    assert _common.per_step("c", [half, 2], 2) == (0.5, 2.0)
    ctrl = _ctrl("RAC", "rho2")
    p = ctrl.filters.n_theta
    G = _common.gamma_diagonal(ctrl.filters, dataclasses.replace(ctrl.params, Gamma=[half] * p))
    assert G.dtype == np.float64 and np.all(G == 0.5)
    G = _common.gamma_diagonal(ctrl.filters, dataclasses.replace(ctrl.params, Gamma=[1] * p))
    assert G.dtype == np.float64
    for spec in ([half] * p, [1] * p):
        th = _common.theta_vector(ctrl.filters, spec, "f")
        assert th.dtype == np.float64 and th.shape == (p,)
    th = _common.theta_vector(ctrl.filters, {"kappa": half}, "f")
    assert th[ctrl.theta_slices()["kappa"]].tolist() == [0.5]
    for spec in ({"kappa": 1 + 2j}, [1 + 2j] * p):
        with pytest.raises(TypeError):
            _common.theta_vector(ctrl.filters, spec, "f")


def test_initial_state_refuses_a_value_of_the_wrong_size():
    ctrl = _ctrl("RAC", "rho2")
    lay = ctrl.layout()
    p = ctrl.filters.n_theta
    x = _common.initial_state(lay, {"theta_hat": np.ones(p)}, None, 0.0, 0.0, [0, 0, 0], float)
    assert x.shape == (lay.size,)
    with pytest.raises(ValueError):
        _common.initial_state(lay, {"theta_hat": np.ones(p + 1)}, None, 0.0, 0.0, [0, 0, 0], float)


def test_initial_state_reads_an_exact_reference():
    """``yr0`` given as exact numbers (Fractions) is read as floats."""
    ctrl = _ctrl("ARFTC", "rho3", theta_hat0=THETA0)
    yr0 = [Fraction(2, 5), Fraction(-7, 10), Fraction(11, 10), Fraction(9, 10)]
    values = {"theta_hat": ctrl._theta0, **ctrl._initial_values()}
    x = _common.initial_state(
        ctrl.layout(), values, ctrl.expressions(), 0.3, 1.1, yr0, lambda i: 0.0
    )
    np.testing.assert_array_equal(x, ctrl.init(0.3, 1.1, _yr0(3)))


def test_known_rate_is_the_total_derivative_but_the_y_term():
    """``known_rate`` = sum (d a/d s_j) s_j' + sum (d a/d y_r^(j)) y_r^(j+1) + d a/dt (eq. 42)."""
    t, y = ca.SX.sym("t"), ca.SX.sym("y")
    s = {"p": ca.SX.sym("p", 2, 1), "q": ca.SX.sym("q")}
    rates = {"p": ca.vertcat(y * t, 3.0), "q": s["q"] ** 2}
    for nyr in (1, 2, 3):
        yr = ca.SX.sym("yr", nyr)
        a = ca.sin(t) * s["p"][0] + s["p"][1] * s["q"] + y**3 + ca.sum1(yr**2) * t
        got = known_rate(a, s, rates, yr, t)
        want = (
            ca.sin(t) * y * t
            + s["q"] * 3.0
            + s["p"][1] * s["q"] ** 2
            + sum(2 * yr[j] * t * yr[j + 1] for j in range(nyr - 1))
            + ca.cos(t) * s["p"][0]
            + ca.sum1(yr**2)
        )
        fn = ca.Function("f", [t, y, s["p"], s["q"], yr], [got - want, want])
        rng = np.random.default_rng(nyr)
        for _ in range(5):
            diff, ref = (
                float(v)
                for v in fn(
                    *rng.uniform(-2, 2, 2),
                    rng.uniform(-2, 2, 2),
                    rng.uniform(-2, 2),
                    rng.uniform(-2, 2, nyr),
                )
            )
            assert abs(diff) <= 1e-13 * max(1.0, abs(ref)), (nyr, diff)


@pytest.mark.parametrize("kind", ["ARFTC", "RAC"])
def test_the_memory_check_sees_each_new_alpha_as_it_is_built(kind, monkeypatch):
    """The check is given the graph of every alpha_i once, as step i adds it: each step
    differentiates the last one, so the sizes rise strictly, one per step."""
    import arftc.controllers.kfilter_backstepping as kb

    seen: list[list[int]] = []
    monkeypatch.setattr(kb, "_check_graph", lambda sizes, rho, states: seen.append(list(sizes)))
    ctrl = _ctrl(kind, "rho3_m1")
    ctrl._build()  # (not the memo's shared build: this one is watched)
    assert [len(s) for s in seen] == [2, 3] and seen[0] == seen[1][:2]
    assert all(np.diff(seen[-1]) > 0), seen


def test_the_law_graph_projection_is_the_last_growth_plus_three_per_step():
    """From steps of 100, 1000 and 4600 nodes (growth g = 4.6), a rho = 6 law is projected
    to 4600 (g + 3)(g + 6)(g + 9) nodes, each costing 330 + 40 x states bytes, and refused
    exactly when that exceeds the memory limit; with fewer than 3 steps (rho > 2) nothing
    is projected, and a finished law is its own size."""
    from arftc._limits import set_limit
    from arftc._validation import ConfigError
    from arftc.controllers.kfilter_backstepping import GRAPH_BYTES, _check_graph

    nodes = 4600 * 7.6 * 10.6 * 13.6
    states = 10
    mib = nodes * (GRAPH_BYTES[0] + GRAPH_BYTES[1] * states) / 2**20
    assert GRAPH_BYTES == (330.0, 40.0)
    try:
        set_limit("memory_mib", int(mib) + 1)
        _check_graph([100, 1000, 4600], 6, states)  # just under
        set_limit("memory_mib", int(mib))
        with pytest.raises(
            ConfigError, match=re.escape(f"about {nodes:.3g} expression nodes, 10 st")
        ) as info:
            _check_graph([100, 1000, 4600], 6, states)
        assert info.value.field == "plant.rho"  # what makes the law large
        # tiny graphs of a huge state (40 MB a node): the growth of the last step is 5 / 1,
        # 40 nodes projected (1526 MiB); 5 / 2 would be 27.5 nodes (1049 MiB)
        set_limit("memory_mib", 1300)
        with pytest.raises(ConfigError, match="about 40 expression nodes"):
            _check_graph([1, 1, 5], 4, 10**6)
        _check_graph([100, 10**9], 6, states)  # two steps: no projection yet
        with pytest.raises(ConfigError, match=r"rho = 2 backstepping steps: about 1e\+09"):
            _check_graph([100, 10**9], 2, states)  # the whole law
    finally:
        set_limit("memory_mib", None)
