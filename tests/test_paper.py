"""The paper's example (sect. 4): default constants, the printed preset, negated b and k(0) = 0."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from arftc.metrics import max_abs, recovery_time
from arftc.scenarios.paper import paper_arftc_parameters, paper_scenario
from arftc.simulate.result import Status

BOUNDS = {
    1: 0.02,
    2: 0.08,
    3: 0.15,
}  # max |z_1| for t >= 5 s (issue #2; measured 0.0127/0.0567/0.0977)


@pytest.fixture(scope="module")
def default_runs():
    return {case: paper_scenario(case).run() for case in (1, 2, 3)}


@pytest.mark.parametrize("case", [1, 2, 3])
def test_default_constants_track(default_runs, case):
    r = default_runs[case]
    assert r.status is Status.OK
    late = r.t >= 5.0
    assert np.max(np.abs(r.z1[late])) <= BOUNDS[case]
    for name, v in r.signals.items():
        assert np.all(np.isfinite(v)), name
    assert np.min(r["l"]) >= 1.0 - 1e-9
    assert np.max(r["l"]) < 10.0
    assert np.max(np.abs(r["u"])) < 100.0
    assert r.t[-1] == pytest.approx(60.0)


def test_stuck_failure_is_applied(default_runs):
    r = default_runs[2]
    after = r.t > 30.0
    expected = 6.0 + 2.0 * 0.5 * np.sin(r.t[after])
    assert np.allclose(r["u"][after, 0], expected, atol=1e-9)
    onset = r.t >= 30.0  # the onset itself is on the grid and already faulty
    assert np.all(r["fault_mode"][onset, 0] == 2) and np.all(r["fault_mode"][~onset, 0] == 0)
    # the healthy actuator takes over: u2 must cancel ~ b1 beta (6 + sin t) / b2
    assert np.max(np.abs(r["u"][after, 1])) > 15.0


def test_disturbance_makes_case3_harder(default_runs):
    e2 = np.sqrt(np.mean(default_runs[2].z1[default_runs[2].t >= 5] ** 2))
    e3 = np.sqrt(np.mean(default_runs[3].z1[default_runs[3].t >= 5] ** 2))
    assert e3 > e2


@pytest.mark.parametrize("case", [1, 2, 3])
def test_printed_preset_runs_to_the_end(case):
    """The paper's printed values (k(0) = 0, ...) run without solver failure; numbers are reported."""
    r = paper_scenario(case, "printed").run()
    assert r.status is Status.OK, r.failure
    assert r.t[-1] == pytest.approx(60.0)
    assert np.all(np.isfinite(r.z1))


# -- the unknown control sign, start-up included --------------------------------------------
#
# Two starts of the Nussbaum gain on the wrong or neutral side: (a) b negated (b1 = -1,
# b2 = -0.3) with the unchanged controller (same constants, k(0) = pi, where N(pi) = -pi^2 is
# the stabilising side for b > 0 only), (b) the true b with the sign-neutral k(0) = 0
# (N(0) = 0). Every run is bounded over the whole 60 s, the start-up included. Measured
# values (0.01 s output grid, development machine) are in the comments; each bound is about
# 2x the largest measured value of its variant. Settling: the first time after which |z1|
# stays below SETTLE_BAND until the fault at 30 s (Cases 2, 3) or the end (Case 1).

SETTLE_BAND = 0.1
SIGN_BOUNDS = {
    "negated-b": {
        "peak_z1": 18.0,  # measured 8.81 / 8.81 / 8.77 (Cases 1-3)
        "peak_u": 3.5e4,  # measured 1.53e4 / 1.53e4 / 1.30e4 (both actuators, t = 0.14-0.16 s)
        "settle": 3.0,  # measured 1.25 / 1.25 / 1.26 s
        "late_z1": {1: 0.1, 2: 0.1, 3: 0.1},  # max|z1|, t >= 5 s; measured 0.0507 / 0.0507 / 0.0528
    },
    "k0=0": {
        "peak_z1": 4.0,  # measured 1.92 / 1.92 / 2.18
        "peak_u": 1.0e4,  # measured 4.72e3 / 4.72e3 / 4.71e3 (t = 0.61-0.67 s)
        "settle": 12.0,  # measured 5.67 / 5.67 / 5.51 s
        "late_z1": {1: 0.3, 2: 0.4, 3: 0.6},  # measured 0.148 / 0.198 / 0.295
    },
}


def _sign_scenario(variant: str, case: int):
    if variant == "negated-b":  # a stiff start-up (5.5M Adams steps): compiled, and BDF,
        # at the same tolerances: 26 s a run against 60 s (Adams, compiled) and 75 s (BDF,
        # not); the bounds' margins are unchanged (case 1: peak |z1| 8.8102 both, max|z1|
        # for t >= 5 s 0.05071 against 0.05070)
        sc = paper_scenario(case, negate_b=True)
        return replace(sc, options=replace(sc.options, jit=True, multistep="bdf"))
    return paper_scenario(case, params=replace(paper_arftc_parameters(), k0=0.0))


@pytest.mark.parametrize(
    ("variant", "case"),
    # negated b: ~26 s a run (a stiff start-up), so slow; k(0) = 0: ~2 s
    [pytest.param("negated-b", c, marks=pytest.mark.slow) for c in (1, 2, 3)]
    + [("k0=0", c) for c in (1, 2, 3)],
)
def test_unknown_sign_bounded_from_the_start(variant, case):
    """Negated b (k(0) = pi) and a sign-neutral start k(0) = 0: bounded start-up, settling,
    tracking after 5 s, and the Nussbaum gain ends where kappa_m N(k) < 0."""
    sc = _sign_scenario(variant, case)
    bound = SIGN_BOUNDS[variant]
    r = sc.run()
    assert r.status is Status.OK, r.failure
    assert r.t[0] == 0.0 and r.t[-1] == pytest.approx(60.0)
    for name, v in r.signals.items():
        assert np.all(np.isfinite(v)), name
    peak_z1 = max_abs(r.t, r.z1, 0.0, 60.0)
    peak_u = max_abs(r.t, r["u"], 0.0, 60.0)
    until = r.t < 30.0 if case in (2, 3) else np.ones_like(r.t, dtype=bool)
    settle = recovery_time(r.t[until], r.z1[until], 0.0, SETTLE_BAND)
    late = max_abs(r.t, r.z1, 5.0, 60.0)
    print(
        f"{variant} case {case}: peak |z1| {peak_z1:.3g}, peak |u| {peak_u:.3g}, settling "
        f"({SETTLE_BAND}) {settle:.2f} s, max|z1| t>=5 {late:.4f}, N(k_end) {r['N'][-1]:.3g}"
    )
    assert peak_z1 <= bound["peak_z1"]
    assert peak_u <= bound["peak_u"]
    assert settle <= bound["settle"]
    assert late <= bound["late_z1"][case]
    # the Nussbaum gain had to end where kappa_m N(k) < 0; sgn(kappa_m) = sgn(b_m,k), beta_k > 0
    b_m = np.asarray(sc.plant.b, dtype=float)[-1]
    sign = np.sign(b_m[0])
    assert np.all(np.sign(b_m) == sign)
    assert sign * r["N"][-1] < 0
