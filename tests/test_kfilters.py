"""Unit tests of the K-filters (``blocks/kfilters.py``), eqs. (13)-(18) and (31)-(33).

The filters exist to make two identities exact; both are checked point by point at
random states, gains, inputs and times, in every fault phase (healthy, loss of
effectiveness, time-varying stuck on each actuator), for plants with every known and
unknown term on (``phi0``, ``F(y)``, ``beta_k(y)``, ``f`` NOT in the RBF span,
disturbances) and networks missing for some ``f_i``:

* eq. (18): ``xtilde = x - xhat(theta)`` obeys ``xtilde' = (A0(l) + F(y)) xtilde + Delta``
  with ``Delta = f(y) - Phi(y)^T W + d(t, x)``, for ANY weights ``W`` and any ``l``;
* eq. (33): ``y' = omega_0 + omega^T theta + Delta_1 + xtilde_2``.

Both sides come from independent pieces: the left from the plant's true dynamics
(eq. 1) driven by what the actuators really output under the faults, the right from a
hand-built ``A - L q c^T + F(y)``, the plant's true ``f`` and ``d`` and the networks'
basis functions. Further tests pin the input structure of every filter column, the
eigenvalue scaling of ``A0(l)``, the theta bookkeeping and the validation.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from math import comb

import casadi as ca
import numpy as np
import pytest

from arftc._validation import ConfigError
from arftc.blocks.kfilters import KFilters
from arftc.blocks.rbf import RBFNetwork
from arftc.faults import FaultSchedule, LossOfEffectiveness, StuckActuator
from arftc.plant import Plant

RBF_A = RBFNetwork.grid(-2.0, 2.0, 4, 1.1)
RBF_B = RBFNetwork([-1.0, 0.5, 2.0], [0.7, 1.3, 0.9])
SIGNALS = ("sin(1.3*t)", "cos(0.7*t) + 0.2")
SIGNAL_VALUES = {SIGNALS[0]: lambda t: np.sin(1.3 * t), SIGNALS[1]: lambda t: np.cos(0.7 * t) + 0.2}
REL_TOL = 1e-10


def _hurwitz_q(n: int, pole: float = 2.0) -> tuple[float, ...]:
    """Coefficients of (s + pole)^n: A - q c^T has every eigenvalue at -pole."""
    return tuple(float(comb(n, i) * pole**i) for i in range(1, n + 1))


def _F(n: int) -> list[list[object]]:
    F: list[list[object]] = [[0.0] * n for _ in range(n)]
    for i in range(1, n):
        for j in range(1, i + 1):
            F[i][j] = f"{0.1 * (i + j)}*sin({0.3 * j}*y + {0.2 * i})"
    return F


def make_plant(n: int, rho: int, q: int) -> Plant:
    m = n - rho
    base = np.polynomial.polynomial.polypow([1.0, 1.0], m)  # (s + 1)^m, low -> high
    b = np.column_stack([(1.0 - 0.25 * k) * base for k in range(q)])
    betas = ["1 + 0.3*sin(y)^2", "1.2 + 0.2*cos(y)", "0.8 + 0.1*y^2"][:q]
    return Plant(
        n=n,
        rho=rho,
        q=q,
        b=b.tolist(),
        f=[f"{0.4 + 0.1 * i}*sin({1 + 0.2 * i}*y) + {0.2 * (i + 1)}*y^2" for i in range(n)],
        phi0=[f"{0.1 * (i + 1)}*cos(y)" for i in range(n)],
        F=_F(n),
        beta=betas,
        disturbance=[f"{0.2 + 0.05 * i}*sin({2 + i}*t) + 0.05*x{i + 1}" for i in range(n)],
        name=f"kfilter-n{n}-rho{rho}-q{q}",
    )


@dataclass(frozen=True)
class Case:
    n: int
    rho: int
    q: int
    rbf: tuple[RBFNetwork | None, ...]
    signals: tuple[str, ...]

    @property
    def id(self) -> str:
        return f"n{self.n}-rho{self.rho}-q{self.q}-h{len(self.signals)}"


CASES = [
    Case(2, 2, 2, (RBF_A, RBF_B), ()),  # h = 0: no nu block
    Case(3, 2, 2, (RBF_A, None, RBF_B), SIGNALS),  # m = 1, a missing network
    Case(4, 2, 3, (None, RBF_B, RBF_A, RBF_A), SIGNALS[:1]),  # m = 2, q = 3
    Case(3, 3, 1, (RBF_B, RBF_A, None), SIGNALS[1:]),  # m = 0, one actuator
]


def build(case: Case) -> tuple[Plant, KFilters]:
    plant = make_plant(case.n, case.rho, case.q)
    return plant, KFilters(plant.known, case.rbf, case.signals, _hurwitz_q(case.n))


def schedules(case: Case) -> list[tuple[FaultSchedule, list[tuple[str, float, float, tuple]]]]:
    """Fault schedules with each actuator stuck in one of them (q > 1), and their faults.

    Each fault is also returned as ``(kind, actuator, value, amplitudes)`` so the test
    can compute what the actuators output without the library's fault machinery.
    """
    h = len(case.signals)
    amps = tuple(0.3 * (i + 1) for i in range(h))
    out = []
    for stuck in range(case.q):
        loe = (stuck + 1) % case.q
        faults = [LossOfEffectiveness(loe, 1.0, 0.6)]
        kinds = [("loe", loe, 0.6, ())]
        if case.q > 1:  # Assumption 1: at most q - 1 actuators stuck
            faults.append(StuckActuator(stuck, 2.0, 1.5 - stuck, amps, case.signals))
            kinds.append(("stuck", stuck, 1.5 - stuck, amps))
        out.append((FaultSchedule(tuple(faults), case.q), kinds))
    return out


def actuator_outputs(
    case: Case, kinds, t: float, u_star: float, beta: np.ndarray, signals: np.ndarray
) -> np.ndarray:
    """u_k: healthy v_k, LOE eta v_k, stuck ubar + sum dbar_l f_l(t); v_k = u*/beta_k."""
    v = u_star / beta
    u = v.copy()
    onset = {"loe": 1.0, "stuck": 2.0}
    for kind, k, value, amps in sorted(kinds, key=lambda f: onset[f[0]]):
        if t < onset[kind]:
            continue
        u[k] = value * v[k] if kind == "loe" else value + float(np.dot(amps, signals))
    return u


def a0f_by_hand(plant: Plant, q: tuple[float, ...], l: float, y: float) -> np.ndarray:
    n = plant.n
    A = np.diag(np.ones(n - 1), 1)
    Lq = np.array([q[i] * l ** (i + 1) for i in range(n)])
    A[:, 0] -= Lq
    return A + np.array(plant.F.numeric(y)).reshape(n, n)


class Evaluator:
    """Numeric evaluation of the filter's symbolic pieces at given values."""

    def __init__(self, flt: KFilters):
        n = flt.model.n
        self.flt = flt
        self.layout = flt.layout()
        self.s = self.layout.symbols()
        self.y = ca.SX.sym("y")
        self.l = ca.SX.sym("l")
        self.u = ca.SX.sym("u")
        self.t = ca.SX.sym("t")
        self.theta = ca.SX.sym("theta", flt.n_theta)
        d = flt.derivative(self.s, self.y, self.l, self.u, self.t)
        assert set(d) == set(self.layout.names)
        for name in self.layout.names:
            assert d[name].shape == self.layout.shape(name), name
        omega0, omega = flt.regressor(self.s, self.y)
        assert omega.shape == (flt.n_theta, 1)
        ins = [self.layout.flatten(self.s), self.y, self.l, self.u, self.t, self.theta]
        xhat = flt.state_estimate(self.s, self.theta)
        xhat_dot = flt.state_estimate(d, self.theta)  # xhat is linear in the filter states
        assert xhat.shape == (n, 1)
        self.fn = ca.Function(
            "kf",
            ins,
            [xhat, xhat_dot, omega0, omega, self.layout.flatten(d), flt.A0F(self.l, self.y)],
        )

    def __call__(self, s_flat, y, l, u, t, theta):
        return [np.array(v) for v in self.fn(s_flat, y, l, u, t, theta)]


def _random_weights(case: Case, rng) -> list[np.ndarray | None]:
    return [None if r is None else rng.normal(size=r.size) for r in case.rbf]


def _phi_w(case: Case, y: float, weights) -> np.ndarray:
    """Phi(y)^T W by the networks' own basis functions, row i from network i."""
    return np.array(
        [
            0.0 if r is None else float(r.basis(y) @ w)
            for r, w in zip(case.rbf, weights, strict=True)
        ]
    )


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_eq18_and_eq33_identities_in_every_fault_phase(case):
    plant, flt = build(case)
    ev = Evaluator(flt)
    rng = np.random.default_rng(18 + case.n + 10 * case.q)
    b = np.array(plant.b)
    n = case.n
    checked = 0
    for sched, kinds in schedules(case):
        for t in (0.4, 1.6, 2.7):  # healthy, LOE, LOE + stuck
            for _ in range(3):
                weights = _random_weights(case, rng)
                theta = flt.true_theta(b, sched, t, [w if w is not None else [] for w in weights])
                x = rng.normal(size=n)
                y = float(x[0])
                s_flat = rng.normal(size=ev.layout.size)
                l = float(rng.uniform(1.0, 3.0))
                u_star = float(rng.normal())
                xhat, xhat_dot, omega0, omega, _, _ = ev(s_flat, y, l, u_star, t, theta)
                xhat, xhat_dot = xhat.ravel(), xhat_dot.ravel()
                beta = np.array(plant.beta.numeric(y)).ravel()
                fl = np.array([SIGNAL_VALUES[sg](t) for sg in case.signals])
                u = actuator_outputs(case, kinds, t, u_star, beta, fl)
                x_dot = np.array(ca.evalf(plant.dynamics(t, ca.DM(x), ca.DM(u)))).ravel()
                delta = (
                    np.array(plant.f.numeric(y)).ravel()
                    - _phi_w(case, y, weights)
                    + np.array(plant.disturbance.numeric(t, x)).ravel()
                )
                xt = x - xhat
                # eq. (18)
                lhs = x_dot - xhat_dot
                rhs = a0f_by_hand(plant, flt.q_gain, l, y) @ xt + delta
                scale = max(np.max(np.abs(x_dot)), np.max(np.abs(xhat_dot)), 1.0)
                assert np.max(np.abs(lhs - rhs)) <= REL_TOL * scale, (t, lhs - rhs)
                # eq. (33): y' = omega_0 + omega^T theta + Delta_1 + xtilde_2
                y_dot = float(omega0.item() + omega.ravel() @ theta + delta[0] + xt[1])
                assert y_dot == pytest.approx(x_dot[0], rel=REL_TOL, abs=REL_TOL * scale)
                checked += 1
    assert checked == 9 * case.q


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_filter_inputs_column_by_column(case):
    """Zero filter state: each derivative is the filter's input alone (eqs. 13-16, 31-32)."""
    plant, flt = build(case)
    ev = Evaluator(flt)
    n, m, q, h = case.n, case.n - case.rho, case.q, len(case.signals)
    y, l, u, t = 0.7, 1.8, -1.3, 0.9
    out = ev(np.zeros(ev.layout.size), y, l, u, t, np.zeros(flt.n_theta))
    d = ev.layout.unflatten(out[4].ravel())
    beta = np.array(plant.beta.numeric(y)).ravel()
    fl = np.array([SIGNAL_VALUES[sg](t) for sg in case.signals])
    q_gain = np.array(flt.q_gain)
    xi_in = q_gain * l ** np.arange(1, n + 1) * y + np.array(plant.phi0.numeric(y)).ravel()
    np.testing.assert_allclose(np.ravel(d["xi"]), xi_in, rtol=1e-13)
    # Xi: row i holds Phi_i(y) in network i's block, zero where f_i has no network
    Xi = np.asarray(d["Xi"]).reshape(n, flt.n_weights)
    col = 0
    for i, r in enumerate(case.rbf):
        if r is None:
            continue
        expect = np.zeros((n, r.size))
        expect[i] = r.basis(y)
        np.testing.assert_allclose(Xi[:, col : col + r.size], expect, rtol=1e-13, atol=0)
        col += r.size
    assert col == Xi.shape[1]
    # kappa column j <-> b_{m-j}, input u* at row n - (m - j) (1-based)
    vk = np.asarray(d["v_kappa"]).reshape(n, m + 1)
    vmu = np.asarray(d["v_mu"]).reshape(n, (m + 1) * q)
    for j in range(m + 1):
        e = np.zeros(n)
        e[n - (m - j) - 1] = 1.0
        np.testing.assert_array_equal(vk[:, j], u * e)
        for k in range(q):
            np.testing.assert_allclose(vmu[:, j * q + k], beta[k] * e, rtol=1e-14)
    if h:
        vnu = np.asarray(d["v_nu"]).reshape(n, (m + 1) * q * h)
        for j in range(m + 1):
            e = np.zeros(n)
            e[n - (m - j) - 1] = 1.0
            for k in range(q):
                for li in range(h):
                    np.testing.assert_allclose(
                        vnu[:, (j * q + k) * h + li], beta[k] * fl[li] * e, rtol=1e-13
                    )
    else:
        assert "v_nu" not in d


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_every_filter_is_driven_by_a0f(case):
    """derivative(s) - derivative(0) = (A0(l) + F(y)) s for every block (the homogeneous part)."""
    plant, flt = build(case)
    ev = Evaluator(flt)
    rng = np.random.default_rng(3)
    y, l, u, t = -0.4, 2.2, 0.8, 1.7
    s_flat = rng.normal(size=ev.layout.size)
    with_s = ev.layout.unflatten(ev(s_flat, y, l, u, t, np.zeros(flt.n_theta))[4].ravel())
    no_s = ev.layout.unflatten(
        ev(np.zeros_like(s_flat), y, l, u, t, np.zeros(flt.n_theta))[4].ravel()
    )
    s = ev.layout.unflatten(s_flat)
    M = a0f_by_hand(plant, flt.q_gain, l, y)
    for name in ev.layout.names:
        r, c = ev.layout.shape(name)
        got = (np.asarray(with_s[name]) - np.asarray(no_s[name])).reshape(r, c)
        np.testing.assert_allclose(
            got, M @ np.asarray(s[name]).reshape(r, c), rtol=1e-12, atol=1e-12
        )


@pytest.mark.parametrize("n", [2, 3, 4])
def test_a0_eigenvalues_scale_with_l(n):
    """With F = 0, A0(l) = l T A0(1) T^-1 (T = diag(l^-i)): its eigenvalues are l times A - q c^T's."""
    plant = Plant(n=n, rho=n, q=1, b=[[1.0]])
    q = tuple(float(v) for v in np.poly(-np.arange(1.0, n + 1))[1:])  # poles at -1..-n
    flt = KFilters(plant.known, (None,) * n, (), q)
    l = ca.SX.sym("l")
    fn = ca.Function("A0", [l], [flt.A0F(l, 0.3)])
    base = np.sort_complex(np.linalg.eigvals(np.array(fn(1.0))))
    np.testing.assert_allclose(base, -np.arange(n, 0, -1.0), rtol=1e-9)
    for lv in (1.0, 1.7, 3.5):
        eig = np.sort_complex(np.linalg.eigvals(np.array(fn(lv))))
        np.testing.assert_allclose(eig, lv * base, rtol=1e-9)


def test_sizes_slices_and_layout():
    case = CASES[2]  # n = 4, m = 2, q = 3, h = 1
    _, flt = build(case)
    n, m, q, h = 4, 2, 3, 1
    p_w = RBF_B.size + 2 * RBF_A.size
    assert flt.n_weights == p_w
    assert flt.h == h
    assert flt.theta_blocks == {"W": p_w, "kappa": m + 1, "mu": (m + 1) * q, "nu": (m + 1) * q * h}
    assert flt.n_theta == p_w + (m + 1) * (1 + q + q * h)
    sl = flt.theta_slices()
    assert list(sl) == ["W", "kappa", "mu", "nu"]
    bounds = [(s.start, s.stop) for s in sl.values()]
    assert bounds[0][0] == 0 and bounds[-1][1] == flt.n_theta
    assert all(a[1] == b[0] for a, b in zip(bounds, bounds[1:], strict=False))
    assert flt.kappa_m_index == sl["kappa"].start
    assert dict(flt.layout().blocks) == {
        "xi": (n, 1),
        "Xi": (n, p_w),
        "v_kappa": (n, m + 1),
        "v_mu": (n, (m + 1) * q),
        "v_nu": (n, (m + 1) * q * h),
    }
    _, flt0 = build(CASES[0])
    assert flt0.h == 0 and flt0.theta_blocks["nu"] == 0
    assert "v_nu" not in flt0.layout().names
    assert flt0.basis_signals(ca.SX.sym("t")).shape == (0, 1)


def test_healthy_theta_and_kappa_m():
    """No fault: kappa_i = sum_k b_{i,k}, mu = nu = 0, W as given (networks in order)."""
    case = CASES[1]  # n = 3, m = 1, q = 2, h = 2
    plant, flt = build(case)
    b = np.array(plant.b)
    rng = np.random.default_rng(1)
    weights = _random_weights(case, rng)
    th = flt.true_theta(b, None, 5.0, [w if w is not None else [] for w in weights])
    sl = flt.theta_slices()
    np.testing.assert_array_equal(th[sl["W"]], np.concatenate([weights[0], weights[2]]))
    # the kappa block runs kappa_m, ..., kappa_0
    np.testing.assert_allclose(th[sl["kappa"]], [b[1].sum(), b[0].sum()])
    assert th[flt.kappa_m_index] == pytest.approx(b[1].sum())
    assert np.all(th[sl["mu"]] == 0) and np.all(th[sl["nu"]] == 0)
    # an empty schedule is the same as none
    th2 = flt.true_theta(
        b, FaultSchedule((), case.q), 5.0, [w if w is not None else [] for w in weights]
    )
    np.testing.assert_array_equal(th, th2)


def test_true_theta_without_networks():
    plant = make_plant(2, 2, 1)
    flt = KFilters(plant.known, (None, None), (), (3.0, 2.0))
    assert flt.n_weights == 0
    th = flt.true_theta(np.array(plant.b), None, 0.0, [None, None])
    np.testing.assert_allclose(th, [plant.b[0][0], 0.0])


def test_true_theta_refuses_mismatched_stuck_signals():
    case = CASES[1]
    plant, flt = build(case)
    sched = FaultSchedule((StuckActuator(0, 1.0, 0.5, (0.1,), ("sin(t)",)),), case.q)
    with pytest.raises(ValueError, match="stuck_basis"):
        flt.true_theta(np.array(plant.b), sched, 2.0, [np.zeros(4), None, np.zeros(3)])
    # a constant stuck value needs no signals
    sched = FaultSchedule((StuckActuator(0, 1.0, 0.5),), case.q)
    th = flt.true_theta(np.array(plant.b), sched, 2.0, [np.zeros(4), None, np.zeros(3)])
    assert np.all(th[flt.theta_slices()["nu"]] == 0)


def test_basis_signals_and_single_string_basis():
    plant = make_plant(2, 2, 1)
    flt = KFilters(plant.known, (None, None), "sin(2*t)", (3.0, 2.0))
    assert flt.stuck_basis == ("sin(2*t)",) and flt.h == 1
    t = ca.SX.sym("t")
    fn = ca.Function("b", [t], [flt.basis_signals(t)])
    assert float(fn(0.3)) == pytest.approx(np.sin(0.6), rel=1e-15)


def test_to_config_round_trip():
    case = CASES[1]
    plant, flt = build(case)
    cfg = flt.to_config()
    assert cfg["stuck_basis"] == list(case.signals)
    assert cfg["q"] == list(_hurwitz_q(3))
    assert cfg["rbf"][1] is None
    rbf = [None if r is None else RBFNetwork.from_config(r) for r in cfg["rbf"]]
    again = KFilters(plant.known, rbf, cfg["stuck_basis"], cfg["q"])
    assert again == flt and again.to_config() == cfg
    _, flt0 = build(CASES[0])
    assert flt0.to_config()["stuck_basis"] == []


def test_q_gain_stored_as_floats():
    plant = make_plant(2, 2, 1)
    flt = KFilters(plant.known, (None, None), (), [Fraction(3), np.int64(2)])
    assert flt.q_gain == (3.0, 2.0) and all(type(v) is float for v in flt.q_gain)


# -- validation ---------------------------------------------------------------------------
def test_rejects_wrong_number_of_networks():
    plant = make_plant(3, 2, 1)
    with pytest.raises(ConfigError) as exc:
        KFilters(plant.known, (RBF_A, None), (), _hurwitz_q(3))
    assert exc.value.field == "controller.rbf"


def test_rejects_non_network_entry():
    plant = make_plant(3, 2, 1)
    with pytest.raises(ConfigError) as exc:
        KFilters(plant.known, (RBF_A, None, "rbf"), (), _hurwitz_q(3))
    assert exc.value.field == "controller.rbf[2]"


@pytest.mark.parametrize(
    "q",
    [
        (1.0, 2.0),  # wrong length
        (3.0, np.nan, 1.0),
        (3.0, np.inf, 1.0),
        (-3.0, 3.0, 1.0),  # s^3 - 3 s^2 + 3 s + 1: unstable
        (0.0, 1.0, 0.0),  # s^3 + s: marginal (eigenvalues 0, +-i)
        (1.0, 1.0, 1.0),  # s^3 + s^2 + s + 1 = (s + 1)(s^2 + 1): eigenvalues on the axis
    ],
)
def test_rejects_bad_q(q):
    plant = make_plant(3, 2, 1)
    with pytest.raises(ConfigError) as exc:
        KFilters(plant.known, (None, None, None), (), q)
    assert exc.value.field == "controller.q"


def test_a_q_of_the_wrong_length_is_refused_saying_what_it_got():
    plant = make_plant(3, 2, 1)
    with pytest.raises(ConfigError) as exc:
        KFilters(plant.known, (None, None, None), (), (3, 2))  # integers, as a file may give
    assert exc.value.reason == "expected 3 finite gains (n = 3), got [3.0, 2.0]"


def test_accepts_hurwitz_q_close_to_the_axis():
    """s^2 + 1e-6 s + 1 is Hurwitz (real parts -5e-7): accepted."""
    plant = make_plant(2, 2, 1)
    KFilters(plant.known, (None, None), (), (1e-6, 1.0))


def test_rejects_bad_stuck_basis():
    plant = make_plant(2, 2, 1)
    with pytest.raises(ConfigError) as exc:
        KFilters(plant.known, (None, None), ("sin(y)",), (3.0, 2.0))
    assert exc.value.field.startswith("controller.stuck_basis")


def test_true_theta_refuses_weights_of_the_wrong_count():
    """One weight vector per f_i (None entries included): a short list is an error, not a truncation."""
    case = CASES[1]
    plant, flt = build(case)
    with pytest.raises(ValueError):
        flt.true_theta(np.array(plant.b), None, 0.0, [np.zeros(4), None])


def test_true_theta_coerces_exact_numbers_to_float():
    """Gains and weights given as Decimals or Fractions give the float theta."""
    from decimal import Decimal

    case = CASES[1]
    plant, flt = build(case)
    sched = schedules(case)[0][0]
    rng = np.random.default_rng(5)
    weights = [rng.normal(size=4), None, rng.normal(size=3)]
    ref = flt.true_theta(np.array(plant.b), sched, 2.5, weights)
    b_dec = [[Decimal(repr(v)) for v in row] for row in plant.b]
    w_frac = [None if w is None else [Fraction(v) for v in w] for w in weights]
    got = flt.true_theta(b_dec, sched, 2.5, w_frac)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, ref)
