"""Fixed-gain backstepping: the exponential bound with the true parameters, and the law."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve_continuous_lyapunov

from arftc._validation import ConfigError
from arftc.controllers import RAC, FixedGainBackstepping, FixedGainParameters, RACParameters
from arftc.reference import Sinusoid
from arftc.simulate.closed_loop import ClosedLoop
from arftc.simulate.integrate import SimulationOptions, simulate
from tests.plants import F3, GRID, W2, W3, span_plant

Q3 = (3.0, 4.0, 2.0)


def _ideal(sign: int = 1, t_final: float = 12.0):
    """f in the RBF span, F = 0, no fault or disturbance: xtilde' = A0 xtilde exactly."""
    plant = span_plant(2, 2, 2, [[1.0, 0.5]], W2, None, "rho2-span-F0")
    probe = FixedGainBackstepping(plant.known, [GRID, GRID])
    theta = probe.filters.true_theta(np.array(plant.b), None, 0.0, list(W2))
    km = theta[probe.filters.kappa_m_index]
    prm = FixedGainParameters(
        c=(1.0, 1.5), d=(0.5, 0.25), sign=sign, rho_hat=1 / km, l=2.0, theta_hat0=tuple(theta)
    )
    ctrl = FixedGainBackstepping(plant.known, [GRID, GRID], prm)
    loop = ClosedLoop(plant, ctrl, Sinusoid(0.5, 0.5))
    opts = SimulationOptions(
        t_final=t_final, dt=0.01, rtol=1e-10, atol=1e-12, max_state=1e3, max_steps=20000
    )
    return ctrl, simulate(loop, [0.3, -0.2], opts)


def test_true_parameters_give_the_exponential_tracking_bound():
    """With the true theta and r = 1/kappa_m: V = |z|^2/2 + 2 s xtilde' P xtilde,
    s = sum_i 1/(4 d_i), A0' P + P A0 = -I, obeys V' <= -min(2 c_0, 1/(2 lmax(P))) V, so
    |z(t)| <= sqrt(2 V(0)) exp(-gamma t / 2) (c_0 = min c_i)."""
    ctrl, r = _ideal()
    assert r.ok, r.failure
    prm = ctrl.params
    q, l = np.asarray(ctrl.filters.q_gain), prm.l
    A0 = np.diag([1.0], 1) - np.outer(q * l ** np.arange(1, 3), [1.0, 0.0])
    P = solve_continuous_lyapunov(A0.T, -np.eye(2))
    s = sum(1 / (4 * d) for d in prm.d)
    gamma = min(2 * min(prm.c), 1 / (2 * np.max(np.linalg.eigvalsh(P))))
    xt0 = r["x_tilde"][0]
    V0 = 0.5 * np.sum(r["z"][0] ** 2) + 2 * s * xt0 @ P @ xt0
    bound = np.sqrt(2 * V0) * np.exp(-gamma * r.t / 2)
    znorm = np.linalg.norm(r["z"], axis=1)
    assert np.all(znorm <= bound + 1e-9)
    assert np.abs(r.z1[-1]) < 1e-3 * np.abs(r.z1[0])  # and it is not vacuous: z1 -> 0
    # thetahat is constant: nothing is adapted
    np.testing.assert_array_equal(r["theta_hat"][-1], r["theta_hat"][0])


def test_the_wrong_sign_breaks_the_bound():
    """The wrong sign of r: the loop leaves the state bound within 3 s (or z1 grows 10x)."""
    ctrl, r = _ideal(sign=-1, t_final=3.0)
    z0 = np.linalg.norm(r["z"][0])
    assert not r.ok or np.max(np.abs(r.z1)) > 10 * z0


@pytest.mark.parametrize("rho", [2, 3])
def test_it_is_rac_with_every_adaptation_gain_zero(rho):
    """The same law as RAC with Gamma = 0 and gamma_rho = 0, at random states."""
    if rho == 2:
        plant = span_plant(2, 2, 2, [[1.0, 0.5]], W2, [[0, 0], [0, "0.5*sin(y)"]], "p2")
        q = None
    else:
        plant = span_plant(3, 3, 2, [[1.0, 0.5]], W3, F3, "p3")
        q = Q3
    rbf, basis = [GRID] * plant.n, ("sin(t)",)
    th0 = {"W": 0.1, "kappa": 1.2, "mu": [0.3, -0.2], "nu": [0.1, 0.4]}
    fg = FixedGainBackstepping(
        plant.known,
        rbf,
        FixedGainParameters(
            c=(1.3, 2.0, 0.7)[:rho],
            d=(0.4, 0.9, 0.6)[:rho],
            sign=-1,
            rho_hat=0.6,
            l=1.7,
            q=q,
            theta_hat0=th0,
        ),  # fmt: skip (d per step: each step reads its own d_i)
        basis,
    )
    n = fg.filters.n_theta
    rac = RAC(
        plant.known,
        rbf,
        RACParameters(
            c=(1.3, 2.0, 0.7)[:rho],
            d=(0.4, 0.9, 0.6)[:rho],
            Gamma=(0.0,) * n,
            gamma_rho=0.0,
            sign=-1,
            rho_hat0=-0.6,
            l=1.7,
            q=q,
            theta_hat0=th0,
        ),  # fmt: skip
        basis,
    )
    rng = np.random.default_rng(3)
    yr = np.array([0.4, -0.3, 0.2, 0.1])[: rho + 1]
    s0 = fg.init(0.0, 0.2, yr)
    r0 = rac.init(0.0, 0.2, yr)
    np.testing.assert_allclose(np.delete(r0, -2), s0, rtol=1e-13, atol=1e-13)
    for _ in range(3):
        x = s0 + 0.3 * rng.standard_normal(s0.size)
        xr = np.insert(x, x.size - 1, -0.6)
        ds, v = fg.derivative(0.7, 0.25, x, yr)
        dr, vr = rac.derivative(0.7, 0.25, xr, yr)
        np.testing.assert_allclose(v, vr, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(ds, np.delete(dr, -2), rtol=1e-10, atol=1e-12)
        assert np.all(ds[fg.layout().slices()["theta_hat"]] == 0.0)


def test_no_adaptation_gain_and_constants_are_runtime_parameters():
    plant = span_plant(2, 2, 2, [[1.0, 0.5]], W2, None, "p")
    a = FixedGainBackstepping(plant.known, [GRID, GRID])
    b = FixedGainBackstepping(
        plant.known, [GRID, GRID], FixedGainParameters(c=(3.0, 4.0), rho_hat=0.2, sign=-1, l=5.0)
    )
    names = a.expressions().param_names
    assert not any("Gamma" in k for k in names)
    assert {"controller.c[1]", "controller.sign", "controller.rho_hat"} <= set(names)
    ref = Sinusoid(0.5, 0.5)
    assert ClosedLoop(plant, a, ref).structure_key == ClosedLoop(plant, b, ref).structure_key
    assert a.to_config()["type"] == "FGB" and "gamma_rho" not in a.to_config()


@pytest.mark.parametrize(
    ("key", "value"), [("sign", 0), ("rho_hat", 0.0), ("rho_hat", float("nan")), ("l", 0.5)]
)
def test_bad_constants_are_refused_by_key_path(key, value):
    with pytest.raises(ConfigError, match=f"controller.{key}"):
        FixedGainParameters(**{key: value})


TERMS = (
    "abar1.damping",
    "abar1.omega0",
    "abar1.regressor",
    "alpha1.rho_hat",
    "z2.reference",
    "z3.reference",
    "u_star.reference",
)


@pytest.mark.parametrize("term", TERMS)
def test_every_named_term_enters_the_law(term):
    """Removing any one of FGB's own named terms changes the command (rho = 3)."""

    class Without(FixedGainBackstepping):
        def _term(self, name, value):
            return 0 * value if name == term else value

    plant = span_plant(3, 3, 2, [[1.0, 0.5]], W3, F3, "p3")
    prm = FixedGainParameters(c=1.2, d=0.4, rho_hat=0.6, l=1.7, q=Q3, theta_hat0={"W": 0.1})
    rbf = [GRID] * 3
    yr = np.array([0.4, -0.3, 0.2, 0.1])
    ctrl = FixedGainBackstepping(plant.known, rbf, prm)
    x = ctrl.init(0.0, 0.2, yr) + 0.3 * np.random.default_rng(5).standard_normal(ctrl.layout().size)
    full = ctrl.derivative(0.7, 0.25, x, yr)[1]
    cut = Without(plant.known, rbf, prm).derivative(0.7, 0.25, x, yr)[1]
    assert np.max(np.abs(full - cut)) > 1e-6


def test_to_config_lists_every_field():
    prm = FixedGainParameters(c=(1.0, 2.0), d=0.3, sign=-1, rho_hat=0.4, l=2.5, q=(2.0, 1.0),
                              theta_hat0={"kappa": 1.1}, zero_initial_errors=False)  # fmt: skip
    plant = span_plant(2, 2, 2, [[1.0, 0.5]], W2, None, "p")
    cfg = FixedGainBackstepping(plant.known, [GRID, GRID], prm).to_config()
    assert cfg["type"] == "FGB"
    expect = {"c": [1.0, 2.0], "d": 0.3, "sign": -1, "rho_hat": 0.4, "l": 2.5, "q": [2.0, 1.0],
              "zero_initial_errors": False}  # fmt: skip
    assert {k: cfg[k] for k in expect} == expect
    theta = cfg["theta_hat0"]  # resolved by block: the given kappa, the other blocks zero
    assert theta.pop("kappa") == 1.1 and theta and set(theta.values()) == {0.0}
