"""The sliding-mode baseline: the reaching-time bound on a known plant, the filter, the law."""

from __future__ import annotations

import numpy as np
import pytest

from arftc import ClosedLoop, Plant, SimulationOptions, Sinusoid, simulate
from arftc._validation import ConfigError
from arftc.controllers import SMC, SMCParameters

STEP = Sinusoid(amplitude=0.0, omega=0.5, offset=1.0)  # y_r = 1


def double_integrator(b: float = 1.0) -> Plant:
    """y'' = b u (f = 0, F = 0, beta = 1)."""
    return Plant(n=2, rho=2, q=1, b=[[b]], f=[0, 0], name="double-integrator")


def test_reaches_the_boundary_layer_within_the_predicted_time():
    """y'' = u from rest, y_r = 1: e(0) = -1, e'(0) = 0, s(0) = lam e(0) = -S0, S0 = 1.

    With k_s = 0, |u| <= k, so |e''| <= b k and the filter error eps = ehat' - e' (eps(0) = 0,
    eps' = -eps/T - e'') stays within delta = T b k. While |s_true| <= S0, |e| <= |e(0)| and
    |e'| <= |s| + lam |e| <= 2 S0, so outside |s_true| <= phi + delta the measured s has the
    sign of s_true and s_true s_true' <= -(b k - 2 lam S0) |s_true| = -eta |s_true|. Hence
    |s_true| <= phi + delta for t >= t_r = (S0 - phi - delta)/eta, and |s| <= phi + 2 delta.
    """
    lam, k, phi, T, b = 1.0, 10.0, 0.05, 0.01, 1.0
    S0 = lam * 1.0
    eta, delta = b * k - 2 * lam * S0, T * b * k
    t_r = (S0 - phi - delta) / eta
    plant = double_integrator(b)
    ctrl = SMC(plant.known, SMCParameters(lam=lam, k=k, k_s=0.0, phi=phi, t_filter=T))
    r = simulate(ClosedLoop(plant, ctrl, STEP), [0.0, 0.0], SimulationOptions(t_final=3, dt=1e-3))
    assert r.status.value == "ok"
    s, t = r["s"], r.t
    assert abs(s[0] + S0) < 1e-12
    assert np.max(np.abs(s[t >= t_r])) <= phi + 2 * delta
    assert np.max(np.abs(s[t < 0.5 * t_r])) > phi + 2 * delta  # not there from the start
    # inside the layer the sliding dynamics e' = -lam e take over: e(3) ~ 0
    assert abs(r.z1[-1]) < 2 * (phi + 2 * delta) / lam
    # the true sliding variable e' + lam e obeys the same bound
    s_true = r["x"][:, 1] + lam * r.z1  # e' = y' = x2 (f = 0, y_r' = 0)
    assert np.max(np.abs(s_true[t >= t_r])) <= phi + delta


def test_a_switching_gain_too_small_for_the_bound_is_slower():
    """With k = 3 (eta = 1) the layer is not reached by the k = 10 bound time."""
    plant = double_integrator()
    ctrl = SMC(plant.known, SMCParameters(lam=1.0, k=3.0, k_s=0.0, phi=0.05, t_filter=0.01))
    r = simulate(ClosedLoop(plant, ctrl, STEP), [0.0, 0.0], SimulationOptions(t_final=1, dt=1e-3))
    t_r = (1.0 - 0.05 - 0.1) / 8.0
    assert np.max(np.abs(r["s"][r.t >= t_r])) > 0.25


def test_law_and_filter_at_one_sample_rho3():
    """rho = 3: w = (w1, w2), ehat' = w2, ehat'' = (e - w1 - 2 T w2)/T^2,
    s = ehat'' + 2 lam ehat' + lam^2 e, u* = -sign (k_s s + k sat(s/phi))."""
    plant = Plant(n=3, rho=3, q=2, b=[[1.0, 0.5]], f=[0, 0, 0], beta=["1 + y^2", "2"])
    lam, k, ks, phi, T = 1.5, 4.0, 0.7, 0.3, 0.2
    for layer, sign in (("sat", 1), ("tanh", -1)):
        prm = SMCParameters(lam=lam, k=k, k_s=ks, phi=phi, t_filter=T, layer=layer, sign=sign)
        ctrl = SMC(plant.known, prm)
        y, yr = 0.4, np.array([0.1, 0.0, 0.0, 0.0])
        for w in (np.array([0.2, -0.1]), np.array([0.3, 0.05])):
            ds, v = ctrl.derivative(0.0, y, w, yr)
            e = y - yr[0]
            e2 = (e - w[0] - 2 * T * w[1]) / T**2
            s = e2 + 2 * lam * w[1] + lam**2 * e
            sw = np.tanh(s / phi) if layer == "tanh" else np.clip(s / phi, -1, 1)
            u = -sign * (ks * s + k * sw)
            np.testing.assert_allclose(ds, [w[1], e2], rtol=1e-13)
            np.testing.assert_allclose(v, [u / (1 + y**2), u / 2], rtol=1e-13)
    np.testing.assert_allclose(ctrl.init(0.0, 0.4, yr), [0.3, 0.0], rtol=1e-15)


def test_the_filter_has_unit_dc_gain_and_the_sign_flips_the_law():
    """A constant e: the filter settles on w1 = e, its derivatives 0; b -> -b with sign -1
    gives the same output."""
    plant = double_integrator()
    ctrl = SMC(plant.known, SMCParameters(lam=2.0, k=5.0, k_s=1.0, phi=0.2, t_filter=0.05))
    ds, _ = ctrl.derivative(0.0, 0.3, np.array([0.3]), np.array([0.0, 0.0, 0.0]))
    np.testing.assert_allclose(ds, [0.0], atol=1e-15)
    opts = SimulationOptions(t_final=5, dt=0.01)
    a = simulate(ClosedLoop(plant, ctrl, STEP), [0.0, 0.0], opts)
    mp = double_integrator(-1.0)
    m = SMC(mp.known, SMCParameters(lam=2.0, k=5.0, k_s=1.0, phi=0.2, t_filter=0.05, sign=-1))
    mr = simulate(ClosedLoop(mp, m, STEP), [0.0, 0.0], opts)
    np.testing.assert_allclose(mr["y"], a["y"], atol=1e-6)
    assert abs(a.z1[-1]) < 0.2


def test_constants_are_runtime_parameters():
    plant = double_integrator()
    a = ClosedLoop(plant, SMC(plant.known, SMCParameters()), STEP)
    b = ClosedLoop(plant, SMC(plant.known, SMCParameters(lam=1.0, k=3.0, phi=0.5)), STEP)
    assert a.structure_key == b.structure_key
    # the boundary-layer shape is a law, not a constant
    c = ClosedLoop(plant, SMC(plant.known, SMCParameters(layer="tanh")), STEP)
    assert c.structure_key != a.structure_key


@pytest.mark.parametrize(
    ("key", "value"),
    [("lam", 0.0), ("k", -1.0), ("k_s", float("inf")), ("phi", 0.0), ("t_filter", -0.1),
     ("sign", 2), ("layer", "sign")],
)  # fmt: skip
def test_bad_constants_are_refused_by_key_path(key, value):
    with pytest.raises(ConfigError, match=f"controller.{key}"):
        SMCParameters(**{key: value})


TERMS = ("s.e0", "s.e1", "s.e2", "u.sign", "u.linear", "u.switching")


@pytest.mark.parametrize("term", TERMS)
def test_every_named_term_enters_the_law(term):
    """Removing any one named term (Controller._term) changes the command (rho = 3)."""

    class Without(SMC):
        def _term(self, name, value):
            return 0 * value if name == term else value

    plant = Plant(n=3, rho=3, q=1, b=[[1.0]], f=[0, 0, 0])
    prm = SMCParameters(lam=1.5, k=4.0, k_s=0.7, phi=3.0, t_filter=0.2)
    args = (0.0, 0.4, np.array([0.2, -0.1]), np.array([0.1, 0.0, 0.0, 0.0]))
    full = SMC(plant.known, prm).derivative(*args)[1]
    cut = Without(plant.known, prm).derivative(*args)[1]
    assert np.max(np.abs(full - cut)) > 1e-3


def test_to_config_lists_every_field():
    from dataclasses import asdict

    prm = SMCParameters(lam=1.5, k=4.0, k_s=0.7, phi=0.3, t_filter=0.2, layer="tanh", sign=-1)
    cfg = SMC(double_integrator().known, prm).to_config()
    assert cfg == {"type": "SMC", **asdict(prm)}
    assert SMCParameters(**{k: v for k, v in cfg.items() if k != "type"}) == prm


def test_named_coefficients_of_beta_are_runtime_parameters():
    """beta's coefficient g ([parameters]) is `controller.known.g`: same structure, new value."""
    plants = [
        Plant(n=2, rho=2, q=1, b=[[1.0]], f=[0, 0], beta=["1 + g*y^2"], parameters={"g": g})
        for g in (1.0, 3.0)
    ]
    prm = SMCParameters(lam=1.0, k=0.0, k_s=1.0)
    ctrls = [SMC(p.known, prm) for p in plants]
    assert "controller.known.g" in ctrls[0].expressions().param_names
    keys = {ClosedLoop(p, c, STEP).structure_key for p, c in zip(plants, ctrls, strict=True)}
    assert len(keys) == 1
    v = [c.derivative(0.0, 0.5, np.array([0.5]), np.array([0.0, 0.0, 0.0]))[1] for c in ctrls]
    np.testing.assert_allclose(np.concatenate(v), [-0.5 / 1.25, -0.5 / 1.75], rtol=1e-14)
