"""Closed-loop checks of the ARFTC controller: derivative exactness, Lyapunov decrease, K-filter identity."""

from __future__ import annotations

import numpy as np
import pytest

from arftc.blocks.sigma import SwitchingSigma
from arftc.controllers.arftc import ARFTC, ARFTCParameters
from arftc.faults import FaultSchedule, LossOfEffectiveness, StuckActuator
from arftc.reference import Sinusoid
from arftc.simulate.closed_loop import ClosedLoop
from arftc.simulate.integrate import SimulationOptions, simulate
from tests.plants import GRID, W2, W3, rho2_m1_span_plant, rho2_span_plant, rho3_span_plant


def ideal_loop(plant, faults=None, **overrides):
    """No disturbance, exact RBF span, sigma off, psi terms off (the Lyapunov ideal case)."""
    prm = dict(
        c=[1.0] * plant.rho,
        d=0.5,
        delta=0.5,
        gamma_W=0.5,
        gamma_kappa=1.0,
        gamma_mu=1.0,
        gamma_nu=1.0,
        sigma=SwitchingSigma(0.0, 30.0),
        r_psi=0.0,
        robust=False,
        zero_initial_errors=False,
    )
    prm.update(overrides)
    ctrl = ARFTC(plant.known, [GRID] * plant.n, ARFTCParameters(**prm))
    return ClosedLoop(plant, ctrl, Sinusoid(0.5, 0.5), faults)


CASES = {
    # rho = 2 over 3 s; rho = 3 over 0.4 s (its high-gain start-up is stiff: BDF, small steps)
    "rho2": (rho2_span_plant, W2, 3.0, 0.001),
    "rho3": (rho3_span_plant, W3, 0.4, 0.0005),
}


@pytest.fixture(scope="module", params=list(CASES))
def ideal_run(request):
    make, W, T, dt = CASES[request.param]
    plant = make()
    loop = ideal_loop(plant, k0=np.pi)
    opts = SimulationOptions(
        t_final=T, dt=dt, multistep="bdf", rtol=1e-10, atol=1e-12, signals=("default", "alpha_dot")
    )
    r = simulate(loop, [0.0] * plant.n, opts, keep_state=True)
    assert r.ok, r.failure
    return request.param, plant, loop, W, r


def five_point(f: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Fourth-order central difference on a uniform grid (edges left as NaN-free copies)."""
    h = t[1] - t[0]
    assert np.allclose(np.diff(t), h)
    out = np.gradient(f, t)
    out[2:-2] = (-f[4:] + 8 * f[3:-1] - 8 * f[1:-3] + f[:-4]) / (12 * h)
    return out


def test_alpha_derivative_matches_finite_difference(ideal_run):
    """d alpha_{i-1}/dt from the controller's AD partials = FD of alpha_{i-1} along the run."""
    _, plant, _, _, r = ideal_run
    alpha = r["alpha"]
    rate = r["alpha_dot"].reshape(r.t.size, -1)
    # five-point central differences (O(dt^4)); skip the first 0.1 s of fast start-up
    inner = (r.t >= 0.1) & (r.t <= r.t[-5])
    for i in range(plant.rho - 1):
        fd = five_point(alpha[:, i], r.t)
        scale = np.max(np.abs(rate[inner, i]))
        err = np.max(np.abs(fd[inner] - rate[inner, i]))
        assert scale > 1e-3  # the check is not vacuous
        assert err <= 1e-4 * scale, (i, err, scale)


def test_lyapunov_function_non_increasing(ideal_run):
    """W = sum z_i^2/2 + thetatilde' Gamma^-1 thetatilde / 2 - kappa_m int N dk - k.

    In the ideal case dW/dt = -sum (c_i + d_i (d alpha_{i-1}/dy)^2) z_i^2 <= 0 (sect. 3.3,
    eqs. 38-55, with x - xhat = 0 from x(0) = xhat(0)).
    """
    name, plant, loop, W, r = ideal_run
    ctrl = loop.controller
    theta = ctrl.filters.true_theta(np.array(plant.b), loop.schedule, 0.0, list(W))
    G = ctrl._Gamma
    km = float(theta[ctrl.filters.kappa_m_index])
    z, th, k = r["z"], r["theta_hat"], r["k"]
    nus = ctrl.params.nussbaum
    Wf = 0.5 * np.sum(z**2, axis=1) + 0.5 * np.sum((theta - th) ** 2 / G, axis=1)
    Wf -= km * (nus.antiderivative(k) - nus.antiderivative(k[0])) + (k - k[0])
    scale = np.max(np.abs(Wf))
    assert np.max(np.diff(Wf)) <= 1e-7 * scale
    assert Wf[-1] < Wf[0] - 1e-3 * scale  # it actually decreases
    if name == "rho2":
        a = np.column_stack([np.ones_like(r.t), r["dalpha_dy"]])
        c, d = np.array(ctrl._c), np.array(ctrl._d)
        rate = -np.sum((c + d * a**2) * z**2, axis=1)
        assert Wf[-1] - Wf[0] == pytest.approx(np.trapezoid(rate, r.t), rel=1e-2)


def _xhat_true(loop, r, theta):
    lay = loop.layout
    blocks = lay.unflatten(r["state"])
    flt = loop.controller.filters
    sl = flt.theta_slices()
    xhat = blocks["xi"] + np.einsum("nij,j->ni", blocks["Xi"], theta[sl["W"]])
    xhat += np.einsum("nij,j->ni", blocks["v_kappa"], theta[sl["kappa"]])
    xhat += np.einsum("nij,j->ni", blocks["v_mu"], theta[sl["mu"]])
    if "v_nu" in blocks:
        xhat += np.einsum("nij,j->ni", blocks["v_nu"], theta[sl["nu"]])
    return xhat


def test_kfilter_error_obeys_eq18_and_decays():
    """With theta at its true value, xtilde = x - xhat obeys xtilde' = (A0(l) + F(y)) xtilde (eq. 18)."""
    plant = rho2_m1_span_plant()  # n = 3, m = 1, F(y) != 0
    faults = FaultSchedule((LossOfEffectiveness(1, 1.0, 0.6),), 3)
    loop = ideal_loop(plant, faults, c=[2.0, 2.0], zero_initial_errors=True, k0=np.pi)
    opts = SimulationOptions(t_final=6.0, dt=0.001, rtol=1e-10, atol=1e-12)
    r = simulate(loop, [0.3, -0.2, 0.5], opts, keep_state=True)
    assert r.ok, r.failure
    ctrl = loop.controller
    for seg in ((0.0, 1.0), (1.0, 6.0)):  # theta jumps at the fault
        m = (r.t >= seg[0]) & (r.t <= seg[1])
        theta = ctrl.filters.true_theta(np.array(plant.b), loop.schedule, seg[0] + 1e-9, list(W3))
        xt = (r["x"] - _xhat_true(loop, r, theta))[m]
        t, y, l = r.t[m], r["y"][m], r["l"][m]
        fd = np.gradient(xt, t, axis=0, edge_order=2)
        q = np.asarray(ctrl.filters.q_gain)
        model = np.empty_like(xt)
        for j in range(t.size):
            A0F = np.diag(np.ones(2), 1)
            A0F[:, 0] -= q * l[j] ** np.arange(1, 4)
            A0F += np.array(plant.F.numeric(y[j])).reshape(3, 3)
            model[j] = A0F @ xt[j]
        inner = slice(3, -3)
        scale = np.max(np.abs(fd[inner]))
        assert np.max(np.abs(fd[inner] - model[inner])) <= 1e-3 * scale
    xt_all = r["x"] - _xhat_true(
        loop, r, ctrl.filters.true_theta(np.array(plant.b), loop.schedule, 6.0, list(W3))
    )
    # A0(l) + F(y) is Hurwitz along this run: the error shrinks by > 10x in 5 s (measured 17x)
    assert np.linalg.norm(xt_all[-1]) < 0.1 * np.linalg.norm(xt_all[r.t >= 1.0][0])


def test_stuck_basis_in_theta_and_unknown_actuator():
    """theta carries mu and nu for every (actuator, stuck signal) pair (eq. 33)."""
    plant = rho2_span_plant()
    ctrl = ARFTC(plant.known, [GRID, GRID], ARFTCParameters(), stuck_basis=("sin(t)", "cos(2*t)"))
    tb = ctrl.filters.theta_blocks
    assert tb == {"W": 2 * GRID.size, "kappa": 1, "mu": 2, "nu": 4}
    sched = FaultSchedule((StuckActuator(1, 2.0, 0.5, (0.1, 0.2), ("sin(t)", "cos(2*t)")),), 2)
    th = ctrl.filters.true_theta(np.array(plant.b), sched, 3.0, list(W2))
    sl = ctrl.filters.theta_slices()
    b = np.array(plant.b)[0]
    assert th[sl["kappa"]][0] == pytest.approx(b[0])
    assert th[sl["mu"]].tolist() == pytest.approx([0.0, b[1] * 0.5])
    assert th[sl["nu"]].tolist() == pytest.approx([0.0, 0.0, b[1] * 0.1, b[1] * 0.2])


# -- the damping readings against the K-filter budget of eq. (26) (paper-map reading 10) ---
def _damping_terms(params):
    """The paper plant's ARFTC with the damping terms of its law recorded (named terms)."""
    import casadi as ca

    from arftc.scenarios.paper import paper_plant, paper_rbf

    seen: dict[str, ca.SX] = {}

    class Recording(ARFTC):
        def _term(self, name, value):
            if name.endswith(".damping"):
                seen[name] = value
            return value

    Recording.__name__ = "ARFTC"
    ctrl = Recording(paper_plant(2).known, paper_rbf(), params, stuck_basis=["0.5*sin(t)"])
    e = ctrl.expressions()
    fn = ca.Function(
        "d",
        [e.t, e.y, e.yr, e.state_flat, e.params],
        [seen["taubar1.damping"], seen["alpha2.damping"], e.signals["z"], e.signals["dalpha_dy"]],
    )
    return ctrl, e, fn


def _gains_at(ctrl, e, fn, l_value, seed):
    """``D_1, D_2``: the coefficients of ``-z_1^2`` and ``-(d alpha_1/dy)^2 z_2^2`` in the law,
    read off the controller's own damping terms at a random state with ``l = l_value``."""
    rng = np.random.default_rng(seed)
    s = ctrl.layout().unflatten(rng.normal(scale=0.3, size=ctrl.layout().size))
    s["l"] = np.array([[l_value]])
    x = ctrl.layout().flatten(s)
    y, yr = 0.4, np.array([0.1, 0.3, -0.2])
    t1, t2, z, a = (np.asarray(v).ravel() for v in fn(0.0, y, yr, x, e.param_values))
    c = np.asarray(ctrl.params.c, dtype=float)
    D1 = t1[0] / z[0] - c[0]
    D2 = (-t2[0] / z[1] - c[1]) / a[0] ** 2
    return D1, D2


def _worst_cross_term(D, l_value, mu=1.0):
    """Largest eigenvalue of the quadratic form in ``w = (z_1, a_1 z_2)`` left after the worst
    ``xtilde_2``: ``max_x [(w_1 - w_2) x - sum D_i w_i^2 - beta x^2]`` with the K-filter budget
    ``beta = (1/2) l^-(2 mu + 1)`` (``xtilde_2 = l^(mu+1) xbar_2``, eqs. 19, 26). The proof closes
    iff it is <= 0."""
    beta = 0.5 * l_value ** -(2 * mu + 1)
    k = 1.0 / (4 * beta)
    M = np.array([[k - D[0], -k], [-k, k - D[1]]])
    return float(np.max(np.linalg.eigvalsh(M))), beta


@pytest.mark.parametrize("damping", ["constant", "observer_gain_weighted"])
def test_damping_cross_term_budget(damping):
    """The cross terms ``z_1 xtilde_2 - z_2 (d alpha_1/dy) xtilde_2`` of V' (eqs. 34, 41) are
    absorbed by the damping and the budget of V_x (eq. 26) iff ``1/D_1 + 1/D_2 <= 4 beta(l)``.
    With d = 2 both readings close at l = 1; for constant d_i it fails once l grows, for
    ``d_i l^3`` (mu = 1) it holds for every l."""
    params = ARFTCParameters(q=(1, 1), d=2.0, damping=damping, damping_exponent=3.0)
    ctrl, e, fn = _damping_terms(params)
    worst = {}
    for j, lv in enumerate((1.0, 2.0, 10.0, 100.0)):
        D1, D2 = _gains_at(ctrl, e, fn, lv, seed=j)
        weight = lv**3 if damping == "observer_gain_weighted" else 1.0
        # the gains the law really applies: d_i times the reading's weight
        np.testing.assert_allclose([D1, D2], [2.0 * weight, 2.0 * weight], rtol=1e-9)
        lam, beta = _worst_cross_term((D1, D2), lv)
        # the eigenvalue test and the closed form 1/D_1 + 1/D_2 <= 4 beta agree
        assert (lam <= 1e-12 * abs(1 / (4 * beta))) == (1 / D1 + 1 / D2 <= 4 * beta * (1 + 1e-12))
        worst[lv] = lam
    assert worst[1.0] < 0  # 1/2 + 1/2 = 1 < 4 * 1/2
    if damping == "constant":
        assert worst[2.0] > 0 and worst[10.0] > 0 and worst[100.0] > 0
    else:
        assert max(worst.values()) < 0


def test_damping_option_is_a_runtime_parameter():
    """``damping_exponent`` is a runtime parameter of the weighted reading only; the default
    law keeps its parameter vector."""
    base = ARFTCParameters(q=(1, 1))
    assert base.damping == "constant"
    ctrl, e, _ = _damping_terms(base)
    assert "controller.damping_exponent" not in e.param_names
    w = ARFTCParameters(q=(1, 1), damping="observer_gain_weighted", damping_exponent=2.5)
    _, ew, _ = _damping_terms(w)
    i = ew.param_names.index("controller.damping_exponent")
    assert ew.param_values[i] == 2.5
    cfg = w.to_config()
    assert (cfg["damping"], cfg["damping_exponent"]) == ("observer_gain_weighted", 2.5)
    assert base.to_config()["damping"] == "constant"
    from arftc._validation import ConfigError

    with pytest.raises(ConfigError, match="damping"):
        ARFTCParameters(damping="l_weighted")
    with pytest.raises(ConfigError, match="controller.damping_exponent"):
        ARFTCParameters(damping_exponent=-1.0)
