"""The python-control models of ``bench/control_models.py`` against the NumPy reference.

(a) right-hand sides: the single ``nlsys`` and the plant + controller ``interconnect`` give
    exactly ``reference_rhs`` at random states, in both fault modes;
(b) trajectories over a 35 s Case 2 run (healthy to t = 30 s, then actuator 1 stuck):
    ``input_output_response`` (RK45, rtol 1e-6, atol 1e-8, the bench settings) against
    ``simulate_reference`` (RK45, same tolerances, restarted at the onset), max |y diff|
    <= 1e-4. Measured on the development machine: 1.05e-5 for both models with the time
    test ``t >= 30`` inside the plant (the error comes from RK45 stepping over the jump in
    u_1; before the onset 2.8e-8) and exactly 0 for the nlsys integrated in two calls.
    Wall times there: reference ~7 s, nlsys ~9 s, interconnect ~35 s (the controller law
    runs 4 times per right-hand side in an interconnection; twice with the test's memo of
    the last call, which gives the same bits: 10.7 s -> 6.6 s over 3 s).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import reference_numpy as ref  # noqa: E402
from tests.optional import requires  # noqa: E402

pytestmark = requires("control", minversion="0.10")


@pytest.fixture(scope="module")
def cm():
    """``bench/control_models.py`` (imports python-control: here, not at collection)."""
    from bench import control_models

    return control_models


T_FINAL = 35.0
CASE = 2
Y_BOUND = 1e-4


@pytest.fixture(scope="module")
def reference_run() -> tuple[np.ndarray, np.ndarray]:
    return ref.simulate_reference(CASE, T_FINAL)


def _states(seed: int, count: int = 6) -> list[tuple[float, np.ndarray]]:
    rng = np.random.default_rng(seed)
    out = []
    for j in range(count):
        X = ref.initial_state() + 0.1 * rng.normal(size=ref.N_STATE)
        X[0] = rng.uniform(-1.5, 1.5)
        out.append((rng.uniform(0.0, 30.0) if j % 2 else rng.uniform(30.0, 60.0), X))
    return out


@pytest.mark.parametrize("case", (1, 2, 3))
@pytest.mark.parametrize("stuck", (None, False, True))
def test_rhs_equals_reference(case: int, stuck: bool | None, cm) -> None:
    models = [cm.closed_loop_nlsys(case), cm.interconnected(case)]
    for sys_ in models:
        sys_._update_params({"stuck": stuck})  # what input_output_response(params=...) does
    for t, X in _states(10 * case + {None: 0, False: 1, True: 2}[stuck]):
        want = ref.reference_rhs(t, X, case, stuck)
        for sys_ in models:
            np.testing.assert_array_equal(sys_._rhs(t, X, np.zeros(0)), want, err_msg=sys_.name)


def test_interconnect_structure(cm) -> None:
    sys_ = cm.interconnected(CASE)
    assert sys_.nstates == ref.N_STATE
    assert sys_.ninputs == 0
    assert sys_.output_labels == ["y"]
    assert sys_.state_labels[:2] == ["plant_x1", "plant_x2"]
    single = cm.closed_loop_nlsys(CASE)
    assert (single.nstates, single.ninputs, single.noutputs) == (ref.N_STATE, 0, 1)


def _last_call(fn):
    """``fn(t, y, s)`` remembering its last call (copies out: callers may write to them)."""
    last: list = [None, None]

    def call(t, y, s):
        key = (float(t), float(y), np.asarray(s, dtype=float).tobytes())
        if last[0] != key:
            last[:] = [key, fn(t, y, s)]
        return tuple(a.copy() for a in last[1])

    return call


@pytest.mark.slow  # 35 s trajectories: reference ~8 s, nlsys ~8 s, interconnect ~35 s
@pytest.mark.parametrize(
    ("model", "fault"), [("nlsys", "time"), ("nlsys", "split"), ("interconnect", "time")]
)
def test_trajectory_matches_reference(
    model: str, fault: str, reference_run, cm, monkeypatch
) -> None:
    t_ref, X_ref = reference_run
    # python-control evaluates the controller's update and output functions at the same
    # (t, y, s) twice in a row, four calls a right-hand side: the repeat is remembered (a pure
    # function: the same bits), and the interconnection's run takes 40% less time
    monkeypatch.setattr(ref, "controller_block", _last_call(ref.controller_block))
    t, y, X = cm.simulate(model, CASE, T_FINAL, fault=fault)
    np.testing.assert_array_equal(t, t_ref)
    assert X.shape == X_ref.shape
    dy = np.abs(y - X_ref[:, 0])
    print(f"{model}/{fault}: max |dy| = {dy.max():.3e} at t = {t[dy.argmax()]:.2f}")
    assert dy.max() <= Y_BOUND
    np.testing.assert_array_equal(y, X[:, 0])
    if fault == "split":  # the reference's own piecewise scheme: the same RK45 steps
        assert dy.max() <= 1e-12
