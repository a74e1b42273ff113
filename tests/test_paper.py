"""The paper's example (sect. 4) with the default constants, the printed preset and negated b."""

from __future__ import annotations

import numpy as np
import pytest

from arftc.scenarios.paper import paper_scenario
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


def test_unknown_sign_negated_b():
    """The unchanged controller (same constants, same k(0)) tracks with b1 = -1, b2 = -0.3."""
    r = paper_scenario(1, negate_b=True).run()
    assert r.status is Status.OK, r.failure
    late = r.t >= 5.0
    assert np.max(np.abs(r.z1[late])) <= 0.1
    # the Nussbaum gain had to move to a region where kappa_m N(k) < 0, i.e. N(k) > 0
    assert r["N"][-1] > 0
