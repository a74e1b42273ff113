"""Generality: ARFTC beyond the paper's n = rho = 2 example, with faults during the run.

Two plants from ``tests/plants.py`` track ``y_r = 0.5 sin(0.5 t)`` over 24 s with a
loss-of-effectiveness failure at t = 8 s (eta = 0.5) and a stuck actuator at t = 14 s
(``u_k = 0.5 + 0.5 sin t``, the controller's ``stuck_basis`` is ``sin(t)``):

* ``rho3_span_plant()``: n = 3, rho = 3, m = 0, q = 2, F(y) != 0;
* ``rho2_m1_span_plant()``: n = 3, rho = 2, m = 1 (minimum phase), q = 3, F(y) != 0.

Each test checks: status ok over the whole horizon, every logged signal finite, the
faults really act on the actuators, max |u| below a bound, max l and max |thetahat|
bounded, and max |z_1| after the start-up transient (t >= 5 s, so both fault transients
are included) below a bound. Bounds are ~2.5x the values measured on the development
machine (stated beside each bound).

Why the rho = 3 constants look the way they do
----------------------------------------------
The rho = 3 law is very high gain. Along a run (Jacobian of the closed loop, tracked
with ``keep_state=True``) ``d alpha_1/dy ~ N(k) (c_1 + d_1 + psihat/delta_1 + ...)``
stays O(1), but ``d alpha_2/dy`` grows to O(100): its largest part is the
tuning-function term ``(d alpha_1/dtheta) Gamma tau_2`` whose y-derivative is about
``N(k) (1 + (d alpha_1/dy)^2) omega^T Gamma omega``, led by the ``mu``/``nu`` blocks
(``v_mu``, ``v_nu`` reach their O(1) steady states within 2-3 s). At step 3 that
gain is squared: the fastest eigenvalue is about
``-(psihat/delta_3 + d_3) (d alpha_2/dy)^2``: with delta = 0.5 (the default) the
``psihat tanh`` term alone gave -8.7e4 at t = 2.5 s (ratio to ``(d alpha_2/dy)^2``
1.17, psihat/delta 1.16). With ``d_3`` small and no psihat the fast mode is a lightly
damped oscillation between ``u*`` and the mu/nu estimates (e.g. -14 + 981j), which
makes CVODES (Adams or BDF) crawl; ``d_3 = 1`` turns it into a real mode: here
``d alpha_2/dy`` = -61..-137 and the fastest eigenvalue -3.2e3..-1.6e4 after the
start-up, which BDF handles. Since ``d alpha_1/dy`` is itself ~ N, the stiffness grows
up to like ``N^6 Gamma^2``: ``k0`` (hence ``N(k) ~ -2.2`` after start-up; the default
k0 = pi gives N = -9.9 and, with c = 2, d = 0.5, an eigenvalue of -8e7 at t = 0) and
the adaptation gains are the levers; small ``d_1, d_2`` and a wide ``delta`` keep
``d alpha_1/dy`` (~ -1.1) and ``d alpha_2/dy`` small.

Further findings:

* The default K-filter gain ``q = (1, 1, 1)`` is only marginally Hurwitz for n = 3
  (``s^3 + s^2 + s + 1`` has roots +-j; the check passes on -1e-16 real parts) and
  ``A0 + F(y)`` is then unstable for some y (max real part 0.12). Both tests use
  ``q = (3, 4, 2)`` (poles -1, -1 +- j; ``A0 + F(y)`` Hurwitz on [-3, 3] for l in [1, 2]).
  With the default q (and k0 = 1.9) the rho = 3 run tracks well but took 294 s.
* With the default tolerances (rtol 1e-6) BDF occasionally stalls on one 2 s chunk
  (order 2, every other step failing the error test, Jacobian every step: 25-50 s
  instead of 3 s) for some neighbouring constants (k0 = 2.05 or c_1 = 1: ~50 s).
  ``u*`` is so sensitive to the slow states (d u*/d thetahat ~ 1e7) that errors the
  solver accepts in thetahat excite the fast mode. rtol = 1e-8, atol = 1e-10 removes
  the stalls: 2.8-5 s over a sweep of c (0.4, 0.6), d_3 (0.7, 1.5), delta (4),
  Gamma_W (0.4), Gamma_mu = Gamma_nu (2.5, 3.5), k0 (2.05, 2.1), r_psi (1.0).
* Fixed-step RK4 is explicit-unstable unless h |lambda| < 2.8: h = 2.5e-4 s diverges at
  t = 2.6 s; h = 1e-4 s works in 16 s. CVODES Adams works in 15 s (rtol 1e-6) or
  24 s (rtol 1e-8); BDF takes 3 s.
* Fault pattern: the rho = 3 plant has b = (1.0, 0.5). Losing actuator 0 (stuck)
  after halving actuator 1 leaves kappa_m = 0.25 of 1.5, and then |z_1| reaches 0.32
  with |u*| up to 210 while k grows. The test halves the strong actuator 0 instead and
  sticks actuator 1 (kappa_m = 0.5 left).

Wall times measured on the development machine (2 shared cores): rho = 3 about 3 s,
rho = 2 / m = 1 about 0.6 s.
"""

from __future__ import annotations

import numpy as np
import pytest

from arftc.controllers.arftc import ARFTC, ARFTCParameters
from arftc.faults import FaultSchedule, LossOfEffectiveness, StuckActuator
from arftc.reference import Sinusoid
from arftc.simulate.closed_loop import ClosedLoop
from arftc.simulate.integrate import SimulationOptions, simulate
from arftc.simulate.result import Status
from tests.plants import GRID, rho2_m1_span_plant, rho3_span_plant

T_FINAL = 24.0
T_LOE = 8.0
T_STUCK = 14.0
T_TRANSIENT = 5.0  # tracking is judged on t >= 5 s (both fault transients included)
STUCK_VALUE, STUCK_AMPLITUDE = 0.5, 0.5  # u_k = 0.5 + 0.5 sin t after T_STUCK
ETA = 0.5
Q_FILTER = (3.0, 4.0, 2.0)  # A - q c^T Hurwitz (poles -1, -1 +- j); the default is not
REFERENCE = Sinusoid(0.5, 0.5)


def _faults(loe_actuator: int, stuck_actuator: int, q: int) -> FaultSchedule:
    return FaultSchedule(
        (
            LossOfEffectiveness(loe_actuator, T_LOE, ETA),
            StuckActuator(stuck_actuator, T_STUCK, STUCK_VALUE, (STUCK_AMPLITUDE,), ("sin(t)",)),
        ),
        q,
    )


def rho3_case() -> tuple[ClosedLoop, SimulationOptions]:
    """n = 3, rho = 3, q = 2: LOE on actuator 0 (b = 1.0), actuator 1 (b = 0.5) stuck."""
    plant = rho3_span_plant()
    params = ARFTCParameters(
        c=0.5,
        d=(0.01, 0.01, 1.0),  # small d_1, d_2 keep d alpha/dy low; d_3 damps the fast mode
        delta=5.0,  # wide robust tanh terms: psihat/delta enters d alpha/dy
        gamma_W=0.5,
        gamma_mu=3.0,  # mu/nu gains set the stiffness (~Gamma^2) and the post-stuck error
        gamma_nu=3.0,
        k0=2.0,  # N(k0) = -1.66, settles near -2.2: kappa_m N < -1 until the stuck fault
        q=Q_FILTER,
    )
    ctrl = ARFTC(plant.known, [GRID] * plant.n, params, stuck_basis=("sin(t)",))
    loop = ClosedLoop(plant, ctrl, REFERENCE, _faults(0, 1, plant.q))
    opts = SimulationOptions(t_final=T_FINAL, dt=0.01, multistep="bdf", rtol=1e-8, atol=1e-10)
    return loop, opts


def rho2_m1_case() -> tuple[ClosedLoop, SimulationOptions]:
    """n = 3, rho = 2, m = 1, q = 3: LOE on actuator 1, actuator 0 stuck."""
    plant = rho2_m1_span_plant()
    params = ARFTCParameters(
        c=(2.0, 2.0),
        d=0.5,
        delta=0.5,
        gamma_W=0.5,
        gamma_mu=10.0,
        gamma_nu=10.0,
        q=Q_FILTER,
    )  # k0 = pi (default): N = -9.87
    ctrl = ARFTC(plant.known, [GRID] * plant.n, params, stuck_basis=("sin(t)",))
    loop = ClosedLoop(plant, ctrl, REFERENCE, _faults(1, 0, plant.q))
    opts = SimulationOptions(t_final=T_FINAL, dt=0.01)  # CVODES Adams, rtol 1e-6
    return loop, opts


def _check_run(loop: ClosedLoop, r, loe_actuator: int, stuck_actuator: int) -> None:
    """Status, finiteness, and that both faults act on the actuators as scheduled."""
    assert r.status is Status.OK, r.failure
    assert r.t[-1] == T_FINAL
    for name, sig in r.signals.items():
        assert np.all(np.isfinite(sig)), name
    u, v, t = r["u"], r["v"], r.t
    after_loe = (t > T_LOE + 1e-9) & (t < T_STUCK)
    np.testing.assert_allclose(u[after_loe, loe_actuator], ETA * v[after_loe, loe_actuator])
    after_stuck = t > T_STUCK + 1e-9
    np.testing.assert_allclose(
        u[after_stuck, stuck_actuator], STUCK_VALUE + STUCK_AMPLITUDE * np.sin(t[after_stuck])
    )
    # the healthy period really is healthy
    before = t < T_LOE
    np.testing.assert_allclose(u[before], v[before])


@pytest.mark.slow  # (a 24 s rho = 3 run with BDF at rtol 1e-8, ~5 s; CI's slow set)
def test_rho3_tracks_sinusoid_through_loe_and_stuck_faults():
    """n = 3, rho = 3, q = 2 (m = 0, F != 0): bounded signals and good tracking after t = 5 s."""
    loop, opts = rho3_case()
    r = simulate(loop, [0.0] * 3, opts)
    _check_run(loop, r, loe_actuator=0, stuck_actuator=1)
    # measured: max|u| 7.74 (start-up, t = 0.72 s), max|u*| after t = 5 s 2.47
    assert np.max(np.abs(r["u"])) < 20.0
    assert np.max(np.abs(r["u_star"][r.t >= T_TRANSIENT])) < 7.0
    # measured: max l 1.40, max|thetahat| 0.173, k in [2.0, 2.11], max psihat 0.044
    assert np.max(r["l"]) < 3.0
    assert np.max(np.abs(r["theta_hat"])) < 0.5
    assert np.max(r["k"]) < 2.6  # N(2.6) = -5.8: k grows a little, no drift
    assert np.max(np.abs(r["psi_hat"])) < 0.15
    # measured: max|z1| 0.246 in the start-up, 0.0064 on [5, 8], 0.0041 on [8, 14]
    # (LOE), 0.0164 on [14, 24] (stuck; kappa_m down to 1/3 of its healthy value)
    z1 = np.abs(r.z1)
    assert np.max(z1) < 0.6
    assert np.max(z1[(r.t >= T_TRANSIENT) & (r.t < T_STUCK)]) < 0.02
    assert np.max(z1[r.t >= T_TRANSIENT]) < 0.04


def test_rho2_m1_tracks_sinusoid_through_loe_and_stuck_faults():
    """n = 3, rho = 2, m = 1 (minimum phase), q = 3, F != 0: bounded, tracks after t = 5 s."""
    loop, opts = rho2_m1_case()
    r = simulate(loop, [0.0] * 3, opts)
    _check_run(loop, r, loe_actuator=1, stuck_actuator=0)
    # measured: max|u| 13.7 (the initial command, t = 0.01 s), max|u*| after t = 5 s 1.34
    assert np.max(np.abs(r["u"])) < 35.0
    assert np.max(np.abs(r["u_star"][r.t >= T_TRANSIENT])) < 4.0
    # measured: max l 1.39, max|thetahat| 0.089, k in [3.142, 3.145], max psihat 0.020
    assert np.max(r["l"]) < 3.0
    assert np.max(np.abs(r["theta_hat"])) < 0.25
    assert np.max(r["k"]) < 3.5
    assert np.max(np.abs(r["psi_hat"])) < 0.06
    # measured: max|z1| 0.0197 in the start-up, 2.8e-4 on [5, 8], 3.7e-4 on [8, 14],
    # 0.0033 on [14, 24] (stuck)
    z1 = np.abs(r.z1)
    assert np.max(z1) < 0.05
    assert np.max(z1[(r.t >= T_TRANSIENT) & (r.t < T_STUCK)]) < 0.001
    assert np.max(z1[r.t >= T_TRANSIENT]) < 0.01
