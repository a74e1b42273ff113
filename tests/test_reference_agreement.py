"""The library's AD-derived ARFTC loop against an independent hand-derived NumPy reference.

``bench/reference_numpy.py`` rebuilds the paper example (n = rho = 2, m = 0, q = 2,
``paper_scenario(case)`` with the default constants) without CasADi: every partial
derivative of ``alpha_1`` is written out by hand. Checks:

(a) right-hand sides: ``reference_rhs`` equals ``loop.rhs`` to 1e-9 (relative, with a
    unit floor) at the initial state and at 20 random states per case, and the
    logged controller signals (``alpha``, ``z``, ``dalpha_dy``, ``u_star``, ``sigma``)
    agree; the hand partials of ``alpha_1`` also match central finite differences
    of the reference's own ``alpha_1`` (a check that does not use the library);
(b) trajectories: the library (CVODES Adams, rtol = 1e-10, atol = 1e-12, 0.01 s output
    grid) and the reference (``solve_ivp`` RK45, rtol = 1e-8, atol = 1e-10, the same
    output grid, restarted at the fault onset t = 30 s) agree in y to 1e-6 over the run.
    Cases 1 and 2 share their reference until the onset (the same loop then), integrated
    once; case 1 restarts there too.

Horizons of (b): one full 60 s run of the reference takes ~17-21 s on the development
machine (2 cores), so case 3 (fault + disturbances, the hardest) runs the full 60 s,
case 2 runs 0..45 s (covers the onset at 30 s and the post-fault transient, where the
y difference peaks near t = 41 s) and case 1 runs 0..35 s. Set ``ARFTC_REFERENCE_FULL=1``
to run all three cases over 60 s. Measured max |y difference| (60 s runs): case 1
1.1e-9, case 2 6.4e-8, case 3 6.9e-8; RK45 at rtol = 1e-7 gives 9e-7 (too close to the
bound) and at 1e-6 gives 1.4e-5, so the tighter reference tolerance is needed.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from arftc.scenarios.paper import paper_scenario  # noqa: E402
from arftc.simulate.integrate import SimulationOptions  # noqa: E402
from arftc.simulate.result import Status  # noqa: E402
from bench import reference_numpy as ref  # noqa: E402

CASES = (1, 2, 3)
RHS_RTOL = 1e-9
LIB_TOL = {"rtol": 1e-10, "atol": 1e-12}
REF_TOL = {"rtol": 1e-8, "atol": 1e-10}
Y_BOUND = 1e-6
FULL = os.environ.get("ARFTC_REFERENCE_FULL", "") not in ("", "0")
HORIZON = {1: 60.0, 2: 60.0, 3: 60.0} if FULL else {1: 35.0, 2: 45.0, 3: 60.0}

_SCENARIOS: dict[int, object] = {}


def scenario(case: int):
    if case not in _SCENARIOS:
        _SCENARIOS[case] = paper_scenario(case)
    return _SCENARIOS[case]


def lib_rhs(case: int, t: float, X: np.ndarray) -> np.ndarray:
    loop = scenario(case).loop
    return np.asarray(loop.rhs(t, X, loop.parameters(t))).ravel()


def lib_signals(case: int, t: float, X: np.ndarray) -> dict[str, np.ndarray]:
    loop = scenario(case).loop
    fn, names = loop.outputs
    vals = fn(t, X, loop.parameters(t))
    return {n: np.asarray(v).ravel() for n, v in zip(names, vals, strict=True)}


def assert_rhs_close(ours: np.ndarray, theirs: np.ndarray, what: str) -> None:
    err = np.abs(ours - theirs) / (1.0 + np.abs(theirs))
    i = int(np.argmax(err))
    block = next(name for name, s in ref.SLICES.items() if s.start <= i < s.stop)
    assert err[i] <= RHS_RTOL, (
        f"{what}: entry {i} ({block}) differs: reference {ours[i]!r}, library {theirs[i]!r}"
    )


def random_states(seed: int, count: int = 20) -> list[tuple[float, np.ndarray]]:
    """Random (t, X): y in [-1.5, 1.5], filters ~ N(0, 1), ||theta_hat|| spread over
    [0, 75] (all three branches of the switching sigma, M = 30), psi_hat in [0, 2],
    k in [-6, 6], l in [1, 3]; t in [0, 60] (both fault modes for cases 2-3)."""
    rng = np.random.default_rng(seed)
    out = []
    for j in range(count):
        X = rng.normal(size=ref.N_STATE)
        X[0] = rng.uniform(-1.5, 1.5)
        th = rng.normal(size=ref.N_THETA)
        X[ref.SLICES["theta_hat"]] = th * (75.0 * j / (count - 1)) / np.linalg.norm(th)
        X[ref.SLICES["psi_hat"]] = rng.uniform(0.0, 2.0)
        X[ref.SLICES["k"]] = rng.uniform(-6.0, 6.0)
        X[ref.SLICES["l"]] = rng.uniform(1.0, 3.0)
        t = rng.uniform(0.0, 30.0) if j % 2 else rng.uniform(30.0, 60.0)
        out.append((t, X))
    return out


# -- (a) right-hand sides -----------------------------------------------------------------


@pytest.mark.parametrize("case", CASES)
def test_initial_state_matches(case: int) -> None:
    X_lib = scenario(case).loop.initial_state((0.0, 1.0))
    X_ref = ref.initial_state((0.0, 1.0))
    assert X_lib.shape == (ref.N_STATE,)
    np.testing.assert_allclose(X_ref, X_lib, rtol=1e-14, atol=1e-14)
    # z_2(0) = 0: v_kappa[1] starts at alpha_1(0) = N(pi) (-y_r'(0)) = pi^2 / 2
    assert X_ref[ref.SLICES["v_kappa"].start + 1] == pytest.approx(np.pi**2 / 2, rel=1e-14)


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("t", [0.0, 30.0, 41.3])
def test_rhs_at_initial_state(case: int, t: float) -> None:
    X = ref.initial_state()
    assert_rhs_close(ref.reference_rhs(t, X, case), lib_rhs(case, t, X), f"case {case}, t = {t}")


@pytest.mark.parametrize("case", CASES)
def test_rhs_at_random_states(case: int) -> None:
    for j, (t, X) in enumerate(random_states(100 + case)):
        ours, theirs = ref.reference_rhs(t, X, case), lib_rhs(case, t, X)
        assert_rhs_close(ours, theirs, f"case {case}, state {j}, t = {t:.3f}")


@pytest.mark.parametrize("case", CASES)
def test_controller_signals_at_random_states(case: int) -> None:
    for t, X in random_states(200 + case):
        ours, theirs = ref.controller(t, X), lib_signals(case, t, X)
        for key in ("alpha", "z", "dalpha_dy", "u_star", "sigma", "N", "taubar1"):
            np.testing.assert_allclose(
                np.atleast_1d(ours[key]), theirs[key], rtol=RHS_RTOL, atol=RHS_RTOL, err_msg=key
            )


def _flat_gradient(g: dict) -> np.ndarray:
    """The hand partials of alpha_1 in the state order (x2 and l do not enter alpha_1)."""
    return np.concatenate(
        [
            [g["y"], 0.0],
            g["xi"],
            g["Xi"].ravel(order="F"),
            g["v_kappa"],
            g["v_mu"].ravel(order="F"),
            g["v_nu"].ravel(order="F"),
            g["theta_hat"],
            [g["psi_hat"], g["k"], g["l"]],
        ]
    )


def test_hand_partials_match_finite_differences() -> None:
    """Central differences of the reference's own alpha_1 (no library involved)."""
    for t, X in random_states(7, count=8):
        yr, yr1 = np.sin(0.5 * t), 0.5 * np.cos(0.5 * t)
        g = ref.alpha1_partials(X, yr, yr1)
        grad = _flat_gradient(g)
        scale = 1.0 + np.max(np.abs(grad))
        for i in range(ref.N_STATE):
            h = 1e-6 * max(1.0, abs(X[i]))
            Xp, Xm = X.copy(), X.copy()
            Xp[i] += h
            Xm[i] -= h
            fd = (ref.alpha1(Xp, yr, yr1) - ref.alpha1(Xm, yr, yr1)) / (2 * h)
            assert abs(fd - grad[i]) <= 1e-6 * scale, f"d alpha1 / d X[{i}]: {fd} vs {grad[i]}"
        for key, dyr, dyr1 in (("yr", 1.0, 0.0), ("yr1", 0.0, 1.0)):
            h = 1e-6
            fd = (
                ref.alpha1(X, yr + h * dyr, yr1 + h * dyr1)
                - ref.alpha1(X, yr - h * dyr, yr1 - h * dyr1)
            ) / (2 * h)
            assert abs(fd - g[key]) <= 1e-6 * scale, f"d alpha1 / d {key}: {fd} vs {g[key]}"


# -- (b) trajectories ---------------------------------------------------------------------


_HEADS: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}


def reference_trajectory(case: int, T: float, t_eval: np.ndarray):
    """The reference's RK45 trajectory (rtol 1e-8) on ``t_eval``. Cases 1 and 2 are the same
    loop until the onset (no disturbance, no fault yet): their common ``[0, 30]`` is
    integrated once a process, then each case goes on from its end state (case 1 thus
    restarts at 30 s, as cases 2-3 always do)."""
    onset = ref.STUCK_ONSET
    if case == 3 or T <= onset:
        return ref.simulate_reference(case, T, t_eval=t_eval, method="RK45", **REF_TOL)
    early = t_eval[t_eval <= onset]
    key = early.tobytes()
    if key not in _HEADS:
        _HEADS[key] = ref.simulate_reference(1, onset, t_eval=early, method="RK45", **REF_TOL)
    t_head, X_head = _HEADS[key]
    start = (onset, X_head[-1])
    t_tail, X_tail = ref.simulate_reference(
        case, T, t_eval=t_eval, method="RK45", start=start, **REF_TOL
    )
    return np.concatenate([t_head, t_tail[1:]]), np.concatenate([X_head, X_tail[1:]])


@pytest.mark.slow  # 20-30 s a case (the reference's RK45 at rtol 1e-8)
@pytest.mark.parametrize(
    "case",
    # cases 1 and 2 on one worker: their common reference until the onset is integrated once
    [pytest.param(c, marks=pytest.mark.xdist_group("reference-healthy")) for c in (1, 2)] + [3],
)
def test_trajectory_agreement(case: int, record_property) -> None:
    T = HORIZON[case]
    t0 = time.perf_counter()
    res = scenario(case).run(options=SimulationOptions(t_final=T, dt=0.01, **LIB_TOL))
    t_lib = time.perf_counter() - t0
    assert res.status == Status.OK, res.failure
    t0 = time.perf_counter()
    t_ref, X_ref = reference_trajectory(case, T, res.t)
    t_wall_ref = time.perf_counter() - t0
    np.testing.assert_array_equal(t_ref, res.t)
    dy = np.abs(X_ref[:, 0] - res.signals["y"])
    worst = float(dy.max())
    record_property("max_abs_dy", worst)
    record_property("wall_library_s", t_lib)
    record_property("wall_reference_s", t_wall_ref)
    print(
        f"case {case}, 0..{T:g} s: max |dy| = {worst:.3e} at t = {res.t[dy.argmax()]:.2f}; "
        f"library {t_lib:.1f} s, reference {t_wall_ref:.1f} s"
    )
    assert worst <= Y_BOUND, f"case {case}: max |y_ref - y_lib| = {worst:.3e} > {Y_BOUND:g}"
