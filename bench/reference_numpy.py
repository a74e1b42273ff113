"""Independent NumPy reference of the paper example's ARFTC closed loop (no CasADi, no AD).

The plant of eq. (63) (n = 2, rho = 2, m = 0, q = 2) with the default ARFTC design
constants of ``paper_arftc_parameters("default")``, the switching-sigma leakage,
the bounded dynamic-gain law and the Nussbaum gain ``k^2 cos k``. Every partial
derivative of ``alpha_1`` is written out by hand, so this module checks the
library's AD-derived controller (``arftc.controllers.arftc.ARFTC._build``).

State order (172 entries, the library's ``ClosedLoop.layout``)::

    x (2) | xi (2) | Xi (2 x 50, column-major) | v_kappa (2 x 1) | v_mu (2 x 2, col-major)
    | v_nu (2 x 2, col-major) | theta_hat (55) | psi_hat | k | l

with ``theta = [W_1 (25), W_2 (25), kappa_0, mu_1, mu_2, nu_1, nu_2]``.

Closed loop, written in scalar form (``yr = sin(t/2)``, ``l`` the observer gain,
``M(l, y) = [[-q1 l, 1], [-q2 l^2, y]] = A0(l) + F(y)``)::

    filters:  xi' = M xi + [q1 l y, q2 l^2 y],   Xi' = M Xi + Phi^T(y),
              v_kappa' = M v_kappa + e2 u*,      v_mu[:, k]' = M v_mu[:, k] + e2 beta_k(y),
              v_nu[:, k]' = M v_nu[:, k] + e2 beta_k(y) f(t),   f(t) = 0.5 sin t
    regressor: omega0 = xi_2,
              omega = [Phi(y) + Xi[1, :25], Xi[1, 25:], v_kappa[1], v_mu[1, :], v_nu[1, :]],
              omegabar = omega with the kappa_0 entry set to 0
    step 1:   z1 = y - yr,  taubar1 = (c1 + d1) z1 + omega0 + omegabar.theta - yr'
                                     + psi tanh(z1/delta1),
              alpha1 = N(k) taubar1,  k' = z1 taubar1,
              tau1 = omegabar z1 - sigma theta,  taupsi1 = z1 tanh(z1/delta1) - sigma_psi psi
    step 2:   a = d alpha1/dy,  z2 = v_kappa[1] - alpha1,
              tau2 = tau1 - omega a z2 (+ z1 z2 in the kappa_0 entry),
              taupsi2 = taupsi1 + a z2 tanh(a z2/delta2),
              alpha2 = -kappa0_hat z1 - (c2 + d2 a^2) z2 + q2 l^2 v_kappa[0] - y v_kappa[1]
                       + a (omega0 + omega.theta) + B - psi a tanh(a z2/delta2),
              B = sum_s (d alpha1/d s) s'  (theta' = Gamma tau2, psi' = r_psi taupsi2)
                  + (d alpha1/d yr) yr' + (d alpha1/d yr') yr''
    u* = alpha2, actuator commands v_k = u*/beta_k(y), thetahat' = Gamma tau2,
    psi' = r_psi taupsi2, l' = l (kappa (1 - l) + y^2).

Plant: x1' = x2 + f1(y) + Delta1, x2' = y x2 + f2(y) + sum_k b_k beta_k(y) u_k + Delta2,
f1 = 3 y^2 + 1.2 y - sin y, f2 = y^3 + y^2 - y, beta_k = 1 + |y cos y|, b = (1, 0.3).
Case 3 adds Delta = (0.5 sin 3t, 0.3 sin 5t). Cases 2-3: actuator 1 stuck at
``6 + 2 * 0.5 sin t`` from t = 30 s (integrated piecewise, [0, 30] then [30, t_final]).
"""

from __future__ import annotations

import math
from typing import TypedDict

import numpy as np
from scipy.integrate import solve_ivp

__all__ = [
    "N_STATE",
    "SLICES",
    "alpha1",
    "alpha1_partials",
    "controller",
    "initial_state",
    "reference_rhs",
    "simulate_reference",
    "unpack",
]

# -- constants of paper_scenario(case) with the "default" preset ---------------------------
C1, C2 = 1.0, 12.0  # step gains c_i
D1, D2 = 0.5, 0.5  # damping d_i
DELTA1, DELTA2 = 0.5, 0.5  # widths of the robust tanh terms
Q1, Q2 = 1.0, 1.0  # K-filter gains q
N_RBF = 25
CENTERS = np.linspace(-4.0, 4.0, N_RBF)
WIDTH2 = 1.0  # eta^2 (width 1)
N_W = 2 * N_RBF
I_KAPPA = N_W  # index of kappa_0 in theta
N_THETA = N_W + 1 + 2 + 2
GAMMA = np.concatenate([np.full(N_W, 0.5), [1.0], np.full(2, 55.0), np.full(2, 55.0)])
R_PSI = 1.5
SIGMA_PSI = 0.05
SIGMA0, M_THETA = 0.1, 30.0
KAPPA_L = 0.5  # dynamic gain l' = l (kappa (1 - l) + y^2)
K0, PSI0, L0 = np.pi, 0.0, 1.0
B_GAIN = (1.0, 0.3)
STUCK_ONSET, STUCK_VALUE, STUCK_AMP = 30.0, 6.0, 2.0
X0 = (0.0, 1.0)

_sizes = (
    ("x", 2),
    ("xi", 2),
    ("Xi", 2 * N_W),
    ("v_kappa", 2),
    ("v_mu", 4),
    ("v_nu", 4),
    ("theta_hat", N_THETA),
    ("psi_hat", 1),
    ("k", 1),
    ("l", 1),
)
SLICES: dict[str, slice] = {}
_i = 0
for _name, _size in _sizes:
    SLICES[_name] = slice(_i, _i + _size)
    _i += _size
N_STATE = _i  # 172


class FilterBlocks(TypedDict):
    """One value per K-filter block."""

    xi: np.ndarray
    Xi: np.ndarray
    v_kappa: np.ndarray
    v_mu: np.ndarray
    v_nu: np.ndarray


class ControllerBlocks(FilterBlocks):
    """One value per controller block (the K-filters, then the estimates and gains)."""

    theta_hat: np.ndarray
    psi_hat: float
    k: float
    l: float


FilterRates = FilterBlocks
"""Time derivatives of the K-filters with ``u* = 0`` (:func:`_filter_rates`)."""
Rates = ControllerBlocks
"""Time derivatives of every controller block (``controller(...)["rates"]``)."""


class State(ControllerBlocks):
    """The named blocks of a closed-loop state (:func:`unpack`): the plant's and the controller's."""

    x: np.ndarray


class Step1(TypedDict):
    """Regressor, ``taubar_1``, ``alpha_1`` and ``k'`` (:func:`_step1`)."""

    phi: np.ndarray
    dphi: np.ndarray
    omega0: float
    omega: np.ndarray
    omegabar: np.ndarray
    z1: float
    th1: float
    taubar1: float
    N: float
    dN: float
    alpha1: float
    k_dot: float


class Partials(ControllerBlocks):
    """The partial derivatives of ``alpha_1`` (:func:`alpha1_partials`): one per controller
    block, and those in ``y``, ``y_r`` and ``y_r'``."""

    y: float
    yr: float
    yr1: float


class Controller(TypedDict):
    """The ARFTC law and the controller-state derivatives (:func:`controller`)."""

    u_star: float
    z: np.ndarray
    alpha: np.ndarray
    dalpha_dy: float
    sigma: float
    N: float
    taubar1: float
    rates: Rates


def unpack(X: np.ndarray) -> State:
    """Split a flat state into named blocks (matrices column-major, as the library stores them)."""
    X = np.asarray(X, dtype=float)
    s = SLICES
    return {
        "x": X[s["x"]],
        "xi": X[s["xi"]],
        "Xi": X[s["Xi"]].reshape((2, N_W), order="F"),
        "v_kappa": X[s["v_kappa"]],
        "v_mu": X[s["v_mu"]].reshape((2, 2), order="F"),
        "v_nu": X[s["v_nu"]].reshape((2, 2), order="F"),
        "theta_hat": X[s["theta_hat"]],
        "psi_hat": float(X[s["psi_hat"]][0]),
        "k": float(X[s["k"]][0]),
        "l": float(X[s["l"]][0]),
    }


def _reference(t: float) -> tuple[float, float, float]:
    """``y_r = sin(t/2)`` and its first two derivatives."""
    return math.sin(0.5 * t), 0.5 * math.cos(0.5 * t), -0.25 * math.sin(0.5 * t)


def _rbf(y: float) -> tuple[np.ndarray, np.ndarray]:
    """``Phi(y)`` (25 Gaussians) and ``dPhi/dy``."""
    e = y - CENTERS
    phi = np.exp(-(e**2) / WIDTH2)
    return phi, -2.0 * e / WIDTH2 * phi


def _beta(y: float) -> float:
    return 1.0 + abs(y * math.cos(y))


def _sigma(theta: np.ndarray) -> float:
    """C^1 switching sigma of ``sqrt(max(theta.theta, (M/2)^2))`` (the library's norm floor)."""
    s = math.sqrt(max(float(theta @ theta), (M_THETA / 2) ** 2))
    r = min(max((s - M_THETA) / M_THETA, 0.0), 1.0)
    return SIGMA0 * (3.0 * r**2 - 2.0 * r**3)


def _filter_rates(t: float, y: float, b: State, phi: np.ndarray) -> FilterRates:
    """Time derivatives of the K-filters with ``u* = 0`` (u* enters ``v_kappa``'s row 2 only)."""
    l = b["l"]
    M = np.array([[-Q1 * l, 1.0], [-Q2 * l**2, y]])
    beta = _beta(y)
    fb = 0.5 * math.sin(t)  # the known stuck signal f(t)
    Xi_dot = M @ b["Xi"]
    Xi_dot[0, :N_RBF] += phi  # Phi(y)^T: row i carries Phi_i(y) in block i
    Xi_dot[1, N_RBF:] += phi
    v_mu_dot = M @ b["v_mu"]
    v_mu_dot[1, :] += beta
    v_nu_dot = M @ b["v_nu"]
    v_nu_dot[1, :] += beta * fb
    return {
        "xi": M @ b["xi"] + np.array([Q1 * l * y, Q2 * l**2 * y]),
        "Xi": Xi_dot,
        "v_kappa": M @ b["v_kappa"],
        "v_mu": v_mu_dot,
        "v_nu": v_nu_dot,
    }


def _step1(y: float, yr: float, yr1: float, b: State) -> Step1:
    """Regressor, ``taubar_1``, ``alpha_1`` and ``k'`` (``yr1`` is ``y_r'``)."""
    theta, psi, k = b["theta_hat"], b["psi_hat"], b["k"]
    Xi, vk, vmu, vnu = b["Xi"], b["v_kappa"], b["v_mu"], b["v_nu"]
    phi, dphi = _rbf(y)
    omega0 = b["xi"][1]  # + phi0_1(y) = 0
    omega = np.concatenate([phi + Xi[1, :N_RBF], Xi[1, N_RBF:], [vk[1]], vmu[1, :], vnu[1, :]])
    omegabar = omega.copy()
    omegabar[I_KAPPA] = 0.0
    z1 = y - yr
    th1 = math.tanh(z1 / DELTA1)
    taubar1 = (C1 + D1) * z1 + omega0 + omegabar @ theta - yr1 + psi * th1
    Nk = k**2 * math.cos(k)
    return {
        "phi": phi,
        "dphi": dphi,
        "omega0": omega0,
        "omega": omega,
        "omegabar": omegabar,
        "z1": z1,
        "th1": th1,
        "taubar1": taubar1,
        "N": Nk,
        "dN": 2.0 * k * math.cos(k) - k**2 * math.sin(k),
        "alpha1": Nk * taubar1,
        "k_dot": z1 * taubar1,
    }


def _partials(b: State, s1: Step1) -> Partials:
    theta, psi, Nk = b["theta_hat"], b["psi_hat"], s1["N"]
    sech2 = 1.0 - s1["th1"] ** 2
    # d taubar1 / dy: through z1, the RBF basis Phi_1(y) in omegabar's W_1 block, psi tanh
    dtau_dy = (C1 + D1) + s1["dphi"] @ theta[:N_RBF] + psi * sech2 / DELTA1
    dXi = np.zeros((2, N_W))
    dXi[1, :] = Nk * theta[:N_W]  # row 2 of Xi enters omegabar (both W blocks)
    dvmu = np.zeros((2, 2))
    dvmu[1, :] = Nk * theta[N_W + 1 : N_W + 3]
    dvnu = np.zeros((2, 2))
    dvnu[1, :] = Nk * theta[N_W + 3 : N_W + 5]
    return {
        "y": Nk * dtau_dy,
        "xi": np.array([0.0, Nk]),  # omega0 = xi_2
        "Xi": dXi,
        "v_kappa": np.zeros(2),  # v_kappa[1] sits in the kappa_0 entry omegabar drops
        "v_mu": dvmu,
        "v_nu": dvnu,
        "theta_hat": Nk * s1["omegabar"],
        "psi_hat": Nk * s1["th1"],
        "k": s1["dN"] * s1["taubar1"],
        "l": 0.0,
        # z1 = y - yr also sits inside psi tanh(z1/delta1)
        "yr": -Nk * ((C1 + D1) + psi * sech2 / DELTA1),
        "yr1": -Nk,
    }


def alpha1(X: np.ndarray, yr: float, yr1: float) -> float:
    """``alpha_1 = N(k) taubar_1`` at the closed-loop state ``X`` (``y = X[0]``)."""
    b = unpack(X)
    return float(_step1(float(b["x"][0]), yr, yr1, b)["alpha1"])


def alpha1_partials(X: np.ndarray, yr: float, yr1: float) -> Partials:
    """The hand-derived partial derivatives of :func:`alpha1`.

    Keys: ``y``, ``xi`` (2), ``Xi`` (2 x 50), ``v_kappa`` (2), ``v_mu`` (2 x 2), ``v_nu``
    (2 x 2), ``theta_hat`` (55), ``psi_hat``, ``k``, ``l``, ``yr``, ``yr1`` (d/d y_r').
    """
    b = unpack(X)
    return _partials(b, _step1(float(b["x"][0]), yr, yr1, b))


def controller(t: float, X: np.ndarray) -> Controller:
    """The ARFTC law and the controller-state derivatives at ``(t, X)``.

    Returns ``u_star``, ``z`` (2), ``alpha`` (2), ``dalpha_dy``, ``sigma``, ``N``,
    ``taubar1`` and ``rates`` (derivatives of every controller block, matrices as 2-D arrays).
    """
    b = unpack(X)
    y = float(b["x"][0])
    l, psi, theta = b["l"], b["psi_hat"], b["theta_hat"]
    vk = b["v_kappa"]
    yr, yr1, yr2 = _reference(t)
    s1 = _step1(y, yr, yr1, b)
    z1, omega, omegabar = s1["z1"], s1["omega"], s1["omegabar"]
    sig = _sigma(theta)

    # step 1 tuning functions
    tau = omegabar * z1 - sig * theta
    tau_psi = z1 * s1["th1"] - SIGMA_PSI * psi

    # step 2
    da = _partials(b, s1)
    a = da["y"]
    z2 = vk[1] - s1["alpha1"]
    w = z2 * a
    th2 = math.tanh(w / DELTA2)
    tau = tau - omega * a * z2
    tau[I_KAPPA] += z1 * z2
    tau_psi = tau_psi + w * th2
    theta_dot = GAMMA * tau
    psi_dot = R_PSI * tau_psi
    l_dot = l * (KAPPA_L * (1.0 - l) + y**2)

    # B: the known part of alpha1', filter rates with u* = 0
    filters = _filter_rates(t, y, b, s1["phi"])
    B = (
        da["xi"] @ filters["xi"]
        + np.vdot(da["Xi"], filters["Xi"])
        + da["v_kappa"] @ filters["v_kappa"]
        + np.vdot(da["v_mu"], filters["v_mu"])
        + np.vdot(da["v_nu"], filters["v_nu"])
        + da["theta_hat"] @ theta_dot
        + da["psi_hat"] * psi_dot
        + da["k"] * s1["k_dot"]
        + da["l"] * l_dot
        + da["yr"] * yr1
        + da["yr1"] * yr2
    )
    alpha2 = (
        -theta[I_KAPPA] * z1
        - (C2 + D2 * a**2) * z2
        + Q2 * l**2 * vk[0]
        - y * vk[1]  # (F(y) v_m)_2
        + a * (s1["omega0"] + omega @ theta)
        + B
        - psi * a * th2
    )
    u_star = alpha2  # rho = n: no v_{m, rho+1}
    rates: Rates = {
        **filters,
        "v_kappa": filters["v_kappa"] + np.array([0.0, u_star]),  # e_2 u*
        "theta_hat": theta_dot,
        "psi_hat": psi_dot,
        "k": s1["k_dot"],
        "l": l_dot,
    }
    return {
        "u_star": u_star,
        "z": np.array([z1, z2]),
        "alpha": np.array([s1["alpha1"], alpha2]),
        "dalpha_dy": a,
        "sigma": sig,
        "N": s1["N"],
        "taubar1": s1["taubar1"],
        "rates": rates,
    }


def _plant_rhs(t: float, x: np.ndarray, u_star: float, case: int, stuck: bool) -> np.ndarray:
    y = float(x[0])
    beta = _beta(y)
    v1 = v2 = u_star / beta  # actuator commands v_k = u*/beta_k(y)
    u1 = STUCK_VALUE + STUCK_AMP * 0.5 * math.sin(t) if stuck else v1
    u2 = v2
    d1, d2 = (0.5 * math.sin(3 * t), 0.3 * math.sin(5 * t)) if case == 3 else (0.0, 0.0)
    f1 = 3 * y**2 + 1.2 * y - math.sin(y)
    f2 = y**3 + y**2 - y
    return np.array(
        [
            x[1] + f1 + d1,
            y * x[1] + f2 + B_GAIN[0] * beta * u1 + B_GAIN[1] * beta * u2 + d2,
        ]
    )


def _check_case(case: int) -> None:
    if case not in (1, 2, 3):
        raise ValueError("case must be 1, 2 or 3")


def reference_rhs(t: float, X: np.ndarray, case: int, stuck: bool | None = None) -> np.ndarray:
    """Closed-loop ``X'`` of the paper example, case 1, 2 or 3.

    ``stuck`` forces the stuck-actuator mode; by default it is on for cases 2-3 when
    ``t >= 30`` (the library's onset rule ``onset <= t``).
    """
    _check_case(case)
    if stuck is None:
        stuck = case in (2, 3) and t >= STUCK_ONSET
    X = np.asarray(X, dtype=float)
    ctrl = controller(t, X)
    r = ctrl["rates"]
    out = np.empty(N_STATE)
    out[SLICES["x"]] = _plant_rhs(t, X[SLICES["x"]], ctrl["u_star"], case, bool(stuck))
    out[SLICES["xi"]] = r["xi"]
    out[SLICES["Xi"]] = r["Xi"].ravel(order="F")
    out[SLICES["v_kappa"]] = r["v_kappa"]
    out[SLICES["v_mu"]] = r["v_mu"].ravel(order="F")
    out[SLICES["v_nu"]] = r["v_nu"].ravel(order="F")
    out[SLICES["theta_hat"]] = r["theta_hat"]
    out[SLICES["psi_hat"]] = r["psi_hat"]
    out[SLICES["k"]] = r["k"]
    out[SLICES["l"]] = r["l"]
    return out


def initial_state(x0: tuple[float, float] = X0, t0: float = 0.0) -> np.ndarray:
    """Zero filters and estimates, ``k = pi``, ``l = 1``, and ``v_kappa[1] = alpha_1(0)``
    so that ``z_2(0) = 0``."""
    X = np.zeros(N_STATE)
    X[SLICES["x"]] = x0
    X[SLICES["psi_hat"]] = PSI0
    X[SLICES["k"]] = K0
    X[SLICES["l"]] = L0
    X[SLICES["v_kappa"].start + 1] = controller(t0, X)["alpha"][0]
    return X


def simulate_reference(
    case: int,
    t_final: float = 60.0,
    rtol: float = 1e-6,
    atol: float = 1e-8,
    t_eval: np.ndarray | None = None,
    method: str = "RK45",
    x0: tuple[float, float] = X0,
    start: tuple[float, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the reference closed loop with ``scipy.integrate.solve_ivp``.

    Cases 2-3 are integrated piecewise, ``[0, 30]`` healthy then ``[30, t_final]`` stuck,
    restarting the solver at the onset. Returns ``(t, X)`` with ``X`` of shape
    ``(len(t), 172)``; ``t`` is ``t_eval`` (default: a 0.01 s grid) plus 0, the onset
    and ``t_final``. ``start = (t_a, X_a)`` integrates from the state ``X_a`` at ``t_a``
    instead (``t`` then begins at ``t_a``; ``x0`` is not used).
    """
    _check_case(case)
    t_a, X = (0.0, initial_state(x0)) if start is None else (float(start[0]), start[1])
    if t_eval is None:
        t_eval = np.linspace(0.0, t_final, int(round(t_final / 0.01)) + 1)
    t_eval = np.asarray(t_eval, dtype=float)
    edges = [t_a, t_final]
    if case in (2, 3) and t_a < STUCK_ONSET < t_final:
        edges = [t_a, STUCK_ONSET, t_final]
    inside = t_eval[(t_eval >= t_a) & (t_eval <= t_final)]
    t_eval = np.unique(np.concatenate([[t_a], inside, edges]))
    X = np.array(X, dtype=float)
    ts, Xs = [np.array([t_a])], [X[None, :]]
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        stuck = case in (2, 3) and a >= STUCK_ONSET
        pts = t_eval[(t_eval > a) & (t_eval <= b)]
        sol = solve_ivp(
            lambda t, X, stuck=stuck: reference_rhs(t, X, case, stuck),
            (a, b),
            X,
            method=method,
            t_eval=pts,
            rtol=rtol,
            atol=atol,
        )
        if sol.status != 0:
            raise RuntimeError(f"solve_ivp failed on [{a}, {b}]: {sol.message}")
        ts.append(sol.t)
        Xs.append(sol.y.T)
        X = sol.y[:, -1]  # b is always an output point
    return np.concatenate(ts), np.concatenate(Xs)


# -- plant and controller as separate blocks (for bench/control_models.py) -----------------

N_CTRL = N_STATE - 2  # controller states: everything after x


def controller_block(t: float, y: float, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The controller alone: states ``s`` (170, the closed-loop state without ``x``), input ``y``.

    Returns ``(s', v)`` with the actuator commands ``v_k = u*/beta_k(y)`` (2). The controller
    sees the plant only through ``y`` (``x_2`` never enters it), so ``s'`` equals
    ``reference_rhs(t, [y, x2, s], case)[2:]`` for any ``x2`` and case.
    """
    X = np.concatenate([[float(y), 0.0], np.asarray(s, dtype=float)])
    ctrl = controller(t, X)
    r = ctrl["rates"]
    out = np.empty(N_STATE)
    out[SLICES["xi"]] = r["xi"]
    out[SLICES["Xi"]] = r["Xi"].ravel(order="F")
    out[SLICES["v_kappa"]] = r["v_kappa"]
    out[SLICES["v_mu"]] = r["v_mu"].ravel(order="F")
    out[SLICES["v_nu"]] = r["v_nu"].ravel(order="F")
    out[SLICES["theta_hat"]] = r["theta_hat"]
    out[SLICES["psi_hat"]] = r["psi_hat"]
    out[SLICES["k"]] = r["k"]
    out[SLICES["l"]] = r["l"]
    v = ctrl["u_star"] / _beta(float(y))
    return out[2:], np.array([v, v])


def plant_block(t: float, x: np.ndarray, v: np.ndarray, case: int, stuck: bool) -> np.ndarray:
    """The plant with its actuators: ``x'`` for commands ``v`` (2); ``stuck`` replaces
    actuator 1's output by ``6 + 2 * 0.5 sin t`` (case 3 adds the disturbances)."""
    _check_case(case)
    y = float(x[0])
    beta = _beta(y)
    u1 = STUCK_VALUE + STUCK_AMP * 0.5 * math.sin(t) if stuck else float(v[0])
    u2 = float(v[1])
    d1, d2 = (0.5 * math.sin(3 * t), 0.3 * math.sin(5 * t)) if case == 3 else (0.0, 0.0)
    f1 = 3 * y**2 + 1.2 * y - math.sin(y)
    f2 = y**3 + y**2 - y
    return np.array(
        [
            x[1] + f1 + d1,
            y * x[1] + f2 + B_GAIN[0] * beta * u1 + B_GAIN[1] * beta * u2 + d2,
        ]
    )
