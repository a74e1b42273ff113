"""The RAC baseline: known-sign adaptive backstepping with K-filters."""

from __future__ import annotations

import numpy as np
import pytest

from arftc._validation import ConfigError
from arftc.controllers.rac import RAC, RACParameters
from arftc.reference import Sinusoid
from arftc.simulate.closed_loop import ClosedLoop
from arftc.simulate.integrate import SimulationOptions, simulate
from tests.plants import GRID, rho2_span_plant


def test_rac_converges_with_exact_parameterisation():
    """Known sign, no fault, f in the RBF span, no disturbance, x(0) = xhat(0).

    The RAC Lyapunov function V = sum z_i^2/2 + thetatilde' Gamma^-1 thetatilde/2
    + |kappa_m| rhotilde^2/(2 gamma) is non-increasing, and z1 converges towards zero:
    max |z1| over [50, 60] s below 0.05 and below its [5, 15] s value (measured 0.046 vs 0.065;
    convergence of plain adaptive backstepping without excitation is slow).
    """
    from tests.plants import W2

    plant = rho2_span_plant()
    ctrl = RAC(
        plant.known,
        [GRID, GRID],
        RACParameters(
            c=(2.0, 2.0),
            d=0.5,
            gamma_mu=1.0,
            gamma_nu=1.0,
            rho_hat0=0.5,
            l=2.0,
            zero_initial_errors=False,
        ),
    )
    loop = ClosedLoop(plant, ctrl, Sinusoid(0.5, 0.5))
    r = simulate(loop, [0.0, 0.0], SimulationOptions(t_final=60.0, dt=0.01, rtol=1e-9, atol=1e-11))
    assert r.ok, r.failure
    theta = ctrl.filters.true_theta(np.array(plant.b), loop.schedule, 0.0, list(W2))
    km = theta[ctrl.filters.kappa_m_index]
    z, th, rh = r["z"], r["theta_hat"], r["rho_hat"]
    V = 0.5 * np.sum(z**2, 1) + 0.5 * np.sum((theta - th) ** 2 / ctrl._Gamma, 1)
    V += abs(km) * (1 / km - rh) ** 2 / (2 * ctrl.params.gamma_rho)
    assert np.max(np.diff(V)) <= 1e-8 * V[0]
    early = np.max(np.abs(r.z1[(r.t >= 5) & (r.t <= 15)]))
    late = np.max(np.abs(r.z1[r.t >= 50]))
    assert late < 0.05
    assert late < early


def test_rac_wrong_sign_is_refused_at_construction():
    with pytest.raises(ConfigError, match="controller.sign"):
        RACParameters(sign=0)


def test_rac_alpha_derivative_exact():
    """The AD partials of alpha_1 give its true time derivative (five-point FD check)."""
    from tests.test_arftc import five_point

    plant = rho2_span_plant()
    ctrl = RAC(plant.known, [GRID, GRID], RACParameters(c=(2.0, 2.0), rho_hat0=0.5, l=2.0))
    r = simulate(
        ClosedLoop(plant, ctrl, Sinusoid(0.5, 0.5)),
        [0.1, 0.0],
        SimulationOptions(t_final=3.0, dt=0.001, rtol=1e-10, atol=1e-12, signals=("all",)),
    )
    fd = five_point(r["alpha"][:, 0], r.t)
    rate = r["alpha_dot"]
    inner = (r.t >= 0.1) & (r.t <= r.t[-5])
    assert np.max(np.abs(fd[inner] - rate[inner])) <= 1e-4 * np.max(np.abs(rate[inner]))


def _rac_rho3_run():
    """rho = 3 (n = 3, q = 2, F != 0), ideal case (f in span, no disturbance, x(0) = xhat(0))."""
    from tests.plants import rho3_span_plant

    plant = rho3_span_plant()
    ctrl = RAC(
        plant.known,
        [GRID] * 3,
        RACParameters(
            c=(1.0, 1.0, 1.0),
            d=0.5,
            gamma_W=0.5,
            gamma_mu=1.0,
            gamma_nu=1.0,
            rho_hat0=0.5,
            l=1.5,
            q=(3.0, 4.0, 2.0),
            zero_initial_errors=False,
        ),
    )
    loop = ClosedLoop(plant, ctrl, Sinusoid(0.5, 0.5))
    opts = SimulationOptions(
        t_final=2.0, dt=0.001, multistep="bdf", rtol=1e-10, atol=1e-12, signals=("all",)
    )
    r = simulate(loop, [0.0, 0.0, 0.0], opts)
    assert r.ok, r.failure
    return plant, ctrl, loop, r


@pytest.fixture(scope="module")
def rac_rho3():
    return _rac_rho3_run()


def test_rac_rho3_alpha_derivatives_exact(rac_rho3):
    """rho = 3: the AD partials of alpha_1 and alpha_2 give their true time derivatives."""
    from tests.test_arftc import five_point

    _, _, _, r = rac_rho3
    rate = r["alpha_dot"].reshape(r.t.size, -1)
    inner = (r.t >= 0.1) & (r.t <= r.t[-5])
    for i in range(2):
        fd = five_point(r["alpha"][:, i], r.t)
        scale = np.max(np.abs(rate[inner, i]))
        assert scale > 1e-3
        assert np.max(np.abs(fd[inner] - rate[inner, i])) <= 1e-4 * scale, i


def test_rac_rho3_lyapunov_decrease(rac_rho3):
    """rho = 3 ideal case: V decreases at the rate -sum (c_i + d_i a_{i-1}^2) z_i^2 (integrated)."""
    from tests.plants import W3

    plant, ctrl, loop, r = rac_rho3
    theta = ctrl.filters.true_theta(np.array(plant.b), loop.schedule, 0.0, list(W3))
    km = theta[ctrl.filters.kappa_m_index]
    z, th, rh = r["z"], r["theta_hat"], r["rho_hat"]
    V = 0.5 * np.sum(z**2, 1) + 0.5 * np.sum((theta - th) ** 2 / ctrl._Gamma, 1)
    V += abs(km) * (1 / km - rh) ** 2 / (2 * ctrl.params.gamma_rho)
    assert np.max(np.diff(V)) <= 1e-8 * np.max(V)
    assert V[-1] < 0.95 * V[0]  # measured 3.71 -> 3.19 over 2 s; max step -4.5e-6 max V
