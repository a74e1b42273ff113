"""Tests of arftc.metrics against hand-computed values on synthetic signals.

Notes on tolerances: the trapezoidal rule integrates piecewise-linear signals
exactly; for a smooth integrand f on a grid of spacing h its error is
(h**2 / 12) * (f'(b) - f'(a)) + O(h**4). A jump between two samples adds an
O(h) term: the trapezoid over the jump interval [t_j, t_j + h] gives
h * (f(t_j) + f(t_j + h)) / 2 instead of the piecewise-exact value.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from arftc.metrics import (
    FaultMetrics,
    Window,
    control_energy,
    fault_metrics,
    iae,
    itae,
    max_abs,
    post_fault_peak,
    recovery_time,
    rms,
)

LN10 = math.log(10.0)


def grid(stop: float, h: float) -> np.ndarray:
    """Uniform grid 0, h, ..., stop; i / (1/h) is exact at integer times for h = 1e-3, 1e-2."""
    n = round(stop / h)
    return np.arange(n + 1) / round(1.0 / h)


# ---------------------------------------------------------------------------
# Window
# ---------------------------------------------------------------------------


def test_window_is_closed_and_frozen() -> None:
    w = Window(1.0, 3.0, "w")
    assert w.duration == 2.0
    assert w.contains(1.0) and w.contains(3.0) and not w.contains(3.5)
    np.testing.assert_array_equal(w.mask([0.0, 1.0, 2.0, 3.0, 4.0]), [0, 1, 1, 1, 0])
    assert Window(0.0, math.inf, "open").duration == math.inf
    with pytest.raises(dataclasses.FrozenInstanceError):
        w.start = 0.0  # type: ignore[misc]


def test_window_validation() -> None:
    with pytest.raises(ValueError, match="start must be <= stop"):
        Window(2.0, 1.0, "bad")
    with pytest.raises(ValueError, match="start must not be NaN"):
        Window(math.nan, 1.0, "bad")
    with pytest.raises(ValueError, match="stop must not be NaN"):
        Window(0.0, math.nan, "bad")


# ---------------------------------------------------------------------------
# unit step x = 0 for t < 1, 1 for t >= 1, h = 1e-3
# ---------------------------------------------------------------------------

H_STEP = 1e-3


@pytest.fixture
def step() -> tuple[np.ndarray, np.ndarray]:
    t = grid(3.0, H_STEP)
    assert t[1000] == 1.0
    return t, (t >= 1.0).astype(float)


def test_step_rms(step: tuple[np.ndarray, np.ndarray]) -> None:
    t, x = step
    # exact sqrt(1/2); the jump interval [1 - h, 1] adds h/2 to the integral of x**2,
    # so the error is about (h/4) / (2 sqrt(1/2)) < h.
    assert rms(t, x, 0.0, 2.0) == pytest.approx(math.sqrt(0.5), abs=H_STEP)
    # discrete value, exactly: (1 + h/2) / 2 under the root
    assert rms(t, x, 0.0, 2.0) == pytest.approx(math.sqrt((1.0 + H_STEP / 2) / 2), rel=1e-12)


def test_step_iae_itae(step: tuple[np.ndarray, np.ndarray]) -> None:
    t, x = step
    # exact 2 and int_1^3 t dt = 4; the jump interval adds h/2 (resp. 1 * h/2) -> tol h
    assert iae(t, x, 0.0, 3.0) == pytest.approx(2.0, abs=H_STEP)
    assert itae(t, x, 0.0, 3.0, t0=0.0) == pytest.approx(4.0, abs=H_STEP)
    # default start=0 -> t0=0
    assert itae(t, x) == pytest.approx(4.0, abs=H_STEP)


# ---------------------------------------------------------------------------
# decaying exponential x = exp(-t) on [0, T], h = 1e-3
# ---------------------------------------------------------------------------

T_EXP = 20.0
H_EXP = 1e-3
# smooth trapezoid error (h^2/12) * |f'(T) - f'(0)| with |f'(0)| <= 2 for all integrands below
TOL_EXP = 2.0 * H_EXP**2 / 12 * 1.1


@pytest.fixture
def expo() -> tuple[np.ndarray, np.ndarray]:
    t = grid(T_EXP, H_EXP)
    return t, np.exp(-t)


def test_exp_iae_itae(expo: tuple[np.ndarray, np.ndarray]) -> None:
    t, x = expo
    T = T_EXP
    assert iae(t, x) == pytest.approx(1.0 - math.exp(-T), abs=TOL_EXP)
    assert itae(t, x) == pytest.approx(1.0 - (T + 1.0) * math.exp(-T), abs=TOL_EXP)
    # sign of x does not matter
    assert iae(t, -x) == pytest.approx(iae(t, x), rel=1e-15)


def test_exp_rms(expo: tuple[np.ndarray, np.ndarray]) -> None:
    t, x = expo
    T = T_EXP
    expected = math.sqrt((1.0 - math.exp(-2.0 * T)) / (2.0 * T))
    # mean square error <= TOL_EXP / T, rms relative error is half the mean-square one
    assert rms(t, x, 0.0, T) == pytest.approx(expected, rel=TOL_EXP / T / expected**2)


def test_exp_recovery_and_peak(expo: tuple[np.ndarray, np.ndarray]) -> None:
    t, x = expo
    # |x| < 0.1 iff t > ln 10: the first sample after the last violation is in (ln10, ln10 + h]
    r = recovery_time(t, x, 0.0, 0.1)
    assert LN10 < r <= LN10 + H_EXP
    assert post_fault_peak(t, x, 0.0) == 1.0
    # onset shifts the reference: result is relative to onset
    assert recovery_time(t, x, 1.0, 0.1) == pytest.approx(r - 1.0, abs=1e-12)


# ---------------------------------------------------------------------------
# sinusoid
# ---------------------------------------------------------------------------


def test_sinusoid_rms_whole_periods() -> None:
    A, omega, n_per = 2.5, 3.0, 50
    period = 2 * math.pi / omega
    t = np.linspace(0.0, 3 * period, 3 * n_per + 1)
    x = A * np.sin(omega * t + 0.3)
    # the trapezoid rule is exact (up to rounding) for trig polynomials of degree < n_per
    # over whole periods; sin^2 has degree 2.
    assert rms(t, x) == pytest.approx(A / math.sqrt(2), rel=1e-12)
    assert rms(t, x, t[n_per], t[3 * n_per]) == pytest.approx(A / math.sqrt(2), rel=1e-12)
    assert max_abs(t, x) == pytest.approx(A, rel=1e-3)  # max over samples <= A


# ---------------------------------------------------------------------------
# control energy
# ---------------------------------------------------------------------------


def test_control_energy_constant() -> None:
    t = np.linspace(0.0, 2.0, 5)
    u = np.tile([[1.0, 2.0]], (t.size, 1))
    # (1 + 4) * 2, exact for a constant integrand
    assert control_energy(t, u) == pytest.approx(10.0, rel=1e-15)
    assert control_energy(t, u, 0.5, 1.5) == pytest.approx(5.0, rel=1e-15)
    # 1-D u is one actuator
    assert control_energy(t, np.full(t.size, 3.0)) == pytest.approx(18.0, rel=1e-15)


# ---------------------------------------------------------------------------
# non-uniform grids, exact trapezoid values
# ---------------------------------------------------------------------------

T_NU = np.array([0.0, 1.0, 3.0, 4.0])
X_NU = np.array([0.0, 2.0, 2.0, 0.0])  # trapezoid pulse, piecewise linear


def test_nonuniform_exact() -> None:
    # |x|: 1*(0+2)/2 + 2*2 + 1*(2+0)/2 = 6
    assert iae(T_NU, X_NU) == 6.0
    # x^2 on the samples [0, 4, 4, 0]: 2 + 8 + 2 = 12 over length 4
    assert rms(T_NU, X_NU) == pytest.approx(math.sqrt(3.0), rel=1e-15)
    # t|x| on the samples [0, 2, 6, 0]: 1 + 8 + 3 = 12
    assert itae(T_NU, X_NU) == 12.0
    # window [0.5, 3.5] keeps samples t = 1, 3 only; divisor is their span 2, not 3
    assert rms(T_NU, X_NU, 0.5, 3.5) == 2.0
    assert iae(T_NU, X_NU, 0.5, 3.5) == 4.0
    assert max_abs(T_NU, X_NU, 3.5, 10.0) == 0.0
    # control energy with u = x: integral of x^2 = 12
    assert control_energy(T_NU, X_NU) == 12.0


def test_nonuniform_random_grid_exponential() -> None:
    rng = np.random.default_rng(12345)
    dt = rng.uniform(0.5e-3, 1.5e-3, size=15000)
    t = np.concatenate([[0.0], np.cumsum(dt)])
    x = np.exp(-t)
    T, h_max = t[-1], dt.max()
    # per-interval error <= h_i^3/12 * max|f''| with |f''| <= e^{-t}: total <= h_max^2/12 (x2)
    tol = h_max**2 / 6
    assert iae(t, x) == pytest.approx(1.0 - math.exp(-T), abs=tol)
    assert itae(t, x) == pytest.approx(1.0 - (T + 1.0) * math.exp(-T), abs=tol)
    r = recovery_time(t, x, 0.0, 0.1)
    assert LN10 < r <= LN10 + h_max
    assert r in set(t.tolist())  # reported on a sample time (onset = 0)


# ---------------------------------------------------------------------------
# itae origin, windows, degenerate windows
# ---------------------------------------------------------------------------


def test_itae_t0_defaults() -> None:
    t = 1.0 + np.arange(201) / 100  # 1 .. 3, t[100] == 2 exactly
    x = np.ones_like(t)
    # linear integrands: exact
    assert itae(t, x, start=-math.inf) == pytest.approx(2.0, rel=1e-12)  # t0 = t[0] = 1
    assert itae(t, x) == pytest.approx(4.0, rel=1e-12)  # start=0 -> t0=0: int_1^3 t dt
    assert itae(t, x, start=2.0) == pytest.approx(0.5, rel=1e-12)  # t0=2: int_2^3 (t-2)
    assert itae(t, x, start=2.0, t0=0.0) == pytest.approx(2.5, rel=1e-12)


def test_degenerate_windows_give_nan() -> None:
    t = np.arange(5.0)
    x = np.ones(5)
    assert math.isnan(rms(t, x, 10.0, 20.0))
    assert math.isnan(rms(t, x, 2.0, 2.0))  # a single sample
    assert max_abs(t, x, 2.0, 2.0) == 1.0
    assert math.isnan(max_abs(t, x, 10.0, 20.0))
    assert math.isnan(iae(t, x, 10.0))
    assert math.isnan(itae(t, x, 10.0))
    assert math.isnan(control_energy(t, x, 10.0))
    assert math.isnan(post_fault_peak(t, x, 10.0))
    assert math.isnan(recovery_time(t, x, 10.0, 0.5))  # no sample after onset


def test_nan_propagates_only_to_windows_containing_it() -> None:
    t = np.arange(11.0)
    x = np.ones(11)
    x[8] = math.nan
    assert rms(t, x, 0.0, 5.0) == 1.0
    assert iae(t, x, 0.0, 5.0) == 5.0
    assert max_abs(t, x, 0.0, 5.0) == 1.0
    assert math.isnan(rms(t, x))
    assert math.isnan(iae(t, x))
    assert math.isnan(max_abs(t, x))
    # NaN counts as a threshold violation: recovery at the next sample, t = 9
    assert recovery_time(t, 0.0 * x, 2.0, 0.5) == 7.0


def test_max_abs_two_dimensional() -> None:
    t = np.arange(3.0)
    x = np.array([[0.0, -5.0], [1.0, 2.0], [-3.0, 0.0]])
    assert max_abs(t, x) == 5.0
    assert max_abs(t, x, 1.0) == 3.0


# ---------------------------------------------------------------------------
# recovery time and post-fault peak, exact
# ---------------------------------------------------------------------------


def test_recovery_time_exact() -> None:
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    x = np.array([5.0, 0.0, -1.0, 0.2, 0.0, 0.0])
    # violation before the onset is ignored; last violation after 0.5 at t=2 -> t=3
    assert recovery_time(t, x, 0.5, 0.5) == 2.5
    # never above after onset
    assert recovery_time(t, x, 2.5, 0.5) == 0.0
    # |x| == threshold is not "below": violation at t=3 -> recovered at t=4
    assert recovery_time(t, x, 0.5, 0.2) == 3.5


def test_recovery_time_inf_and_zero() -> None:
    t = np.linspace(0.0, 10.0, 101)
    assert recovery_time(t, np.ones_like(t), 2.0, 0.5) == math.inf
    assert recovery_time(t, 0.01 * np.ones_like(t), 2.0, 0.05) == 0.0
    # a signal ending above the threshold after a dip is still inf
    x = np.where(t < 9.95, 0.0, 1.0)
    assert recovery_time(t, x, 0.0, 0.5) == math.inf
    # threshold 0: nothing is strictly below 0
    assert recovery_time(t, np.zeros_like(t), 0.0, 0.0) == math.inf


def test_post_fault_peak_window() -> None:
    t = np.arange(11.0)
    x = -t
    assert post_fault_peak(t, x, 2.0, 3.0) == 5.0  # closed window includes t = 5
    assert post_fault_peak(t, x, 2.0) == 10.0
    assert post_fault_peak(t, x, 2.0, 0.0) == 2.0


# ---------------------------------------------------------------------------
# fault_metrics on a constructed record, h = 1e-3, fault at 30 s
# ---------------------------------------------------------------------------
#   z1 = 0.01 + 0.1 (5 - t)             t < 5    (initial transient, linear)
#      = 0.01                           5 <= t < 30
#      = 0.01 + 0.4 exp(-(t - 30)/2)    t >= 30  (burst after the fault, jump at 30)
#   u1 = 1;  u2 = 2 (t < 30), -3 (t >= 30)
#   theta_hat = [0.5 sin t, -1.5 (1 - e^-t)],  l = -2 + 0.05 t,  k = -3 e^-t

H_F = 1e-3
ONSET = 30.0
END = 60.0
Z_JUMP = (0.01, 0.41)  # z1 at 30 - h (approx) and at 30


@pytest.fixture
def record() -> dict[str, np.ndarray]:
    t = grid(END, H_F)
    assert t[30000] == ONSET and t[5000] == 5.0 and t[-1] == END
    s = t - ONSET
    z1 = np.where(t < 5.0, 0.01 + 0.1 * (5.0 - t), 0.01)
    z1 = np.where(t >= ONSET, 0.01 + 0.4 * np.exp(-s / 2), z1)
    u = np.column_stack([np.ones_like(t), np.where(t < ONSET, 2.0, -3.0)])
    theta_hat = np.column_stack([0.5 * np.sin(t), -1.5 * (1.0 - np.exp(-t))])
    return {
        "t": t,
        "z1": z1,
        "u": u,
        "theta_hat": theta_hat,
        "l": -2.0 + 0.05 * t,
        "k": -3.0 * np.exp(-t),
    }


def _after_integral_z2() -> float:
    """int_30^60 z1^2 dt = int_0^30 (1e-4 + 0.008 e^{-s/2} + 0.16 e^{-s}) ds."""
    return 1e-4 * 30 + 0.016 * (1 - math.exp(-15)) + 0.16 * (1 - math.exp(-30))


def test_fault_metrics_record(record: dict[str, np.ndarray]) -> None:
    r = record
    m = fault_metrics(r["t"], r["z1"], r["u"], ONSET, theta_hat=r["theta_hat"], l=r["l"], k=r["k"])
    h = H_F
    lo, hi = Z_JUMP
    # before = [5, 30): z1 = 0.01 at every sample; the 0.41 sample at t = 30 is excluded
    assert m.rms_z1_before == pytest.approx(0.01, rel=1e-9)
    assert m.max_z1_before == pytest.approx(0.01, rel=1e-9)
    # after = [30, 60]: smooth, trapezoid error (h^2/12) * |f'(0)| = 1.4e-8 -> rel 1e-6
    assert m.rms_z1_after == pytest.approx(math.sqrt(_after_integral_z2() / 30), rel=1e-6)
    assert m.max_z1_after == pytest.approx(hi, rel=1e-12)
    # settled = [5, 60]: 0.01^2 * 25 + after integral, plus the jump-interval term
    # h (lo^2 + hi^2)/2 - h lo^2; remaining error is the smooth O(h^2) one (<= 1e-8 / 55)
    ms_settled = (1e-4 * 25 + _after_integral_z2() + h * (hi**2 - lo**2) / 2) / 55
    assert m.rms_z1_settled**2 == pytest.approx(ms_settled, abs=1e-9)
    assert m.max_z1_settled == pytest.approx(hi, rel=1e-12)
    assert m.post_fault_peak == pytest.approx(hi, rel=1e-12)
    # |z1| < 0.05 iff 0.4 e^{-s/2} < 0.04 iff s > 2 ln 10; resolved to the next sample
    assert 2 * LN10 < m.recovery_time <= 2 * LN10 + h
    # iae: int_0^5 (0.51 - 0.1 t) = 1.3 (linear: exact), 0.01 * 25,
    # int_30^60 z1 = 0.3 + 0.8 (1 - e^-15), plus the jump-interval term
    # h (lo + hi)/2 - h lo = 0.2 h; smooth error ~ h^2/12
    iae_exact = 1.3 + 0.25 + 0.3 + 0.8 * (1 - math.exp(-15))
    assert m.iae == pytest.approx(iae_exact + h * (hi - lo) / 2, abs=1e-6)
    # itae (t0 = 0): int_0^5 t (0.51 - 0.1 t) = 6.375 - 12.5/3; int_5^30 0.01 t = 4.375;
    # int_30^60 0.01 t = 13.5; int_0^30 (s + 30) 0.4 e^{-s/2} ds = 0.4 (4 (1 - 16 e^-15) + 60 (1 -
    # e^-15)); jump-interval term: h ((30 - h) lo + 30 hi)/2 - lo h (30 - h/2) = 6 h.
    # Smooth error <= 60 * h^2 / 12 * max|g''| with |g''| < 2 -> 1e-5.
    itae_exact = (
        6.375
        - 12.5 / 3
        + 4.375
        + 13.5
        + 0.4 * (4 * (1 - 16 * math.exp(-15)) + 60 * (1 - math.exp(-15)))
    )
    assert m.itae == pytest.approx(itae_exact + 6.0 * h, abs=1e-5)
    # control energy: (1 + 4) * 30 + (1 + 9) * 30 = 450 (piecewise constant), plus the jump
    # interval h (5 + 10)/2 - 5 h = 2.5 h; exact otherwise
    assert m.control_energy == pytest.approx(450.0 + 2.5 * h, rel=1e-12)
    assert m.max_abs_u == (1.0, 3.0)
    assert m.max_abs_theta_hat == pytest.approx(1.5, rel=1e-12)  # 1.5 (1 - e^-60)
    assert m.max_l == pytest.approx(1.0, rel=1e-12)  # signed max at t = 60 (|l| max is 2)
    assert m.max_abs_k == 3.0


def test_fault_metrics_as_dict(record: dict[str, np.ndarray]) -> None:
    r = record
    m = fault_metrics(r["t"], r["z1"], r["u"], ONSET)
    d = m.as_dict()
    assert list(d) == [
        "rms_z1_before",
        "max_z1_before",
        "rms_z1_after",
        "max_z1_after",
        "rms_z1_settled",
        "max_z1_settled",
        "post_fault_peak",
        "recovery_time",
        "iae",
        "itae",
        "control_energy",
        "max_abs_u1",
        "max_abs_u2",
        "max_abs_theta_hat",
        "max_l",
        "max_abs_k",
    ]
    assert all(type(v) is float for v in d.values())
    assert d["max_abs_u1"] == 1.0 and d["max_abs_u2"] == 3.0
    assert d["iae"] == m.iae
    # estimates not given
    assert math.isnan(d["max_abs_theta_hat"]) and math.isnan(d["max_l"])
    assert math.isnan(d["max_abs_k"])
    assert isinstance(m, FaultMetrics)
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.iae = 0.0  # type: ignore[misc]


def test_fault_metrics_no_fault(record: dict[str, np.ndarray]) -> None:
    r = record
    m = fault_metrics(r["t"], r["z1"], r["u"])
    # before window is [settle, end] = settled window
    assert m.rms_z1_before == m.rms_z1_settled
    assert m.max_z1_before == m.max_z1_settled == pytest.approx(Z_JUMP[1], rel=1e-12)
    for name in ("rms_z1_after", "max_z1_after", "post_fault_peak", "recovery_time"):
        assert math.isnan(getattr(m, name)), name
    # empty onset list means no fault too
    assert fault_metrics(r["t"], r["z1"], r["u"], []).as_dict().keys() == m.as_dict().keys()
    assert math.isnan(fault_metrics(r["t"], r["z1"], r["u"], []).recovery_time)


def test_fault_metrics_parameters(record: dict[str, np.ndarray]) -> None:
    r = record
    t, z1, u = r["t"], r["z1"], r["u"]
    base = fault_metrics(t, z1, u, ONSET)
    # several onsets: the earliest is used
    assert fault_metrics(t, z1, u, [45.0, ONSET]) == base
    # settle at the onset: empty before window
    m = fault_metrics(t, z1, u, ONSET, settle=ONSET)
    assert math.isnan(m.rms_z1_before) and math.isnan(m.max_z1_before)
    assert m.rms_z1_settled == base.rms_z1_after
    # peak window of 0 keeps only the onset sample; 1-D u is a single actuator
    m = fault_metrics(t, z1, u[:, 1], ONSET, peak_window=0.0, recovery_threshold=0.5)
    assert m.post_fault_peak == pytest.approx(0.41, rel=1e-12)
    assert m.recovery_time == 0.0  # |z1| <= 0.41 < 0.5 after the onset
    assert m.max_abs_u == (3.0,)
    # a fault after the end of the record: after windows are empty
    m = fault_metrics(t, z1, u, 100.0)
    assert math.isnan(m.rms_z1_after) and math.isnan(m.recovery_time)
    assert m.rms_z1_before == base.rms_z1_settled


# ---------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------

T_OK = np.arange(4.0)
X_OK = np.ones(4)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: rms(np.ones((2, 2)), np.ones(2)), r"t must be 1-D"),
        (lambda: rms([0.0, math.nan, 2.0], np.ones(3)), r"t must contain only finite"),
        (lambda: rms([0.0, math.inf], np.ones(2)), r"t must contain only finite"),
        (lambda: rms([0.0, 2.0, 1.0], np.ones(3)), r"t must be strictly increasing"),
        (lambda: iae([0.0, 1.0, 1.0], np.ones(3)), r"t must be strictly increasing"),
        (lambda: rms(["a", "b"], np.ones(2)), r"t must be an array of real numbers"),
        (lambda: rms(T_OK, np.ones(3)), r"x must have one row per time sample"),
        (lambda: rms(T_OK, np.ones((4, 2))), r"x must be 1-D"),
        (lambda: iae(T_OK, 1.0), r"x must be 1-D"),
        (lambda: max_abs(T_OK, np.ones((4, 2, 1))), r"x must be 1-D or 2-D"),
        (lambda: rms(T_OK, ["a"] * 4), r"x must be an array of real numbers"),
        (lambda: rms(T_OK, X_OK, 3.0, 1.0), r"start must be <= stop"),
        (lambda: iae(T_OK, X_OK, math.nan), r"start must not be NaN"),
        (lambda: itae(T_OK, X_OK, t0=math.inf), r"t0 must be finite"),
        (lambda: control_energy(T_OK, np.ones((3, 2))), r"u must have one row per time"),
        (lambda: control_energy(T_OK, np.ones((4, 2, 2))), r"u must be 1-D or 2-D"),
        (lambda: control_energy(T_OK, np.ones((4, 0))), r"u must have at least one column"),
        (lambda: recovery_time(T_OK, X_OK, 0.0, -0.1), r"threshold must be non-negative"),
        (lambda: recovery_time(T_OK, X_OK, 0.0, math.nan), r"threshold must not be NaN"),
        (lambda: recovery_time(T_OK, X_OK, math.nan, 0.1), r"onset must not be NaN"),
        (lambda: recovery_time(T_OK, X_OK, -math.inf, 0.1), r"onset must be finite"),
        (lambda: post_fault_peak(T_OK, X_OK, 0.0, -1.0), r"duration must be non-negative"),
        (lambda: post_fault_peak(T_OK, X_OK, "x"), r"onset must be a real number"),
    ],
)
def test_validation_errors(call, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"z1": np.ones(3)}, r"z1 must have one row per time sample"),
        ({"u": np.ones((4, 2))}, r"u must have one row per time sample"),
        ({"t": np.array([0.0])}, r"t must have at least 2 samples"),
        ({"onset": math.nan}, r"onset must contain only finite"),
        ({"onset": [[1.0]]}, r"onset must be a scalar or a 1-D sequence"),
        ({"settle": math.nan}, r"settle must not be NaN"),
        ({"peak_window": -1.0}, r"peak_window must be non-negative"),
        ({"recovery_threshold": -0.05}, r"recovery_threshold must be non-negative"),
        ({"theta_hat": np.ones((3, 2))}, r"theta_hat must have one row per time sample"),
        ({"l": np.ones(6)}, r"l must have one row per time sample"),
        ({"k": np.ones((5, 1, 1))}, r"k must be 1-D or 2-D"),
    ],
)
def test_fault_metrics_validation(kwargs: dict, match: str) -> None:
    args = {"t": np.arange(5.0), "z1": np.zeros(5), "u": np.zeros((5, 2)), "onset": 2.0}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        fault_metrics(**args)


def test_saturated_samples_counts_by_hand():
    from arftc.metrics import saturated_samples

    v = np.array([[1.0, -3.0], [2.5, 0.0], [-2.5, 4.0], [2.0, -4.0]])
    # actuator 1: |v| > 2 at samples 1 and 2 (2.0 itself is not over); actuator 2: no limit
    assert saturated_samples(v, [2.0, 0.0]).tolist() == [2, 0]
    assert saturated_samples(v, [2.0, 3.5]).tolist() == [2, 2]
    assert saturated_samples(v[:, 0], [1.5]).tolist() == [3]
    with pytest.raises(ValueError, match="actuators"):
        saturated_samples(v, [1.0])
