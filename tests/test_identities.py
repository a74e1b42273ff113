"""Exact Lyapunov-derivative identities of ARFTC and RAC, every term on, for rho = 2, 3, 4.

The design of sect. 3.3 is a chain of exact cancellations: along the true closed-loop
flow, the derivative of the Lyapunov function equals a short closed form made of the
terms the design cannot cancel (damping, leakage, robust and observer-error terms).
These tests evaluate both sides point by point at random states, in a fault phase
with a loss of effectiveness and a time-varying stuck actuator active, with a plant
whose ``f_i`` are NOT in the RBF span and with disturbances on, so every term of the
law is exercised. A wrong sign, a dropped term or a swapped index anywhere in the
law breaks the identity by O(1) relative to its scale, while the code as written
meets it to rounding.

Both sides are computed independently of the controller's internals: the left side
by CasADi AD of ``W(t, X)`` along ``X' = f(t, X, P)`` (the closed loop the simulator
integrates), the right side from the plant's true functions, the true theta of
eq. (33) and the controller's logged ``z``, ``alpha`` and states.

Tolerance: the left side is a sum of products ``(dW/dX_j) X'_j``; its rounding error
is a few ulps of the sum of their magnitudes, ``S``. The test asserts
``|residual| <= 1e-12 S`` (4.5e3 ulps of ``S``, room for the ~1e4-operation AD graphs
of rho = 4; measured: at most 3.5e-16 S). A flipped sign of any single term of the
law leaves at least 2e-8 S at one of the points (:func:`test_a_wrong_sign_anywhere_breaks_the_identity`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import pytest

from arftc.blocks.dynamic_gain import DynamicGain
from arftc.blocks.rbf import RBFNetwork
from arftc.blocks.sigma import SwitchingSigma
from arftc.controllers.arftc import ARFTC, ARFTCParameters
from arftc.controllers.rac import RAC, RACParameters
from arftc.faults import FaultSchedule, LossOfEffectiveness, StuckActuator
from arftc.plant import Plant
from arftc.reference import SumOfSinusoids
from arftc.simulate.closed_loop import ClosedLoop

RBF = RBFNetwork.grid(-2.0, 2.0, 4, 1.2)  # small networks: the identity holds for any size
STUCK_SIGNAL = "0.5*sin(1.3*t)"
T_LOE, T_STUCK = 0.5, 1.0
N_POINTS = 10
REL_TOL = 1e-12


# -- plants of the class (f not in the RBF span, disturbances on, F(y) != 0) -------------
def _F(n: int) -> list[list[Any]]:
    """Lower-triangular F(y) with zero first row and column (eq. 1), every entry nonzero."""
    F: list[list[Any]] = [[0.0] * n for _ in range(n)]
    for i in range(1, n):
        for j in range(1, i + 1):
            F[i][j] = f"{0.1 * (i + j)}*sin({0.3 * j}*y + {0.2 * i})"
    return F


def make_plant(n: int, rho: int) -> Plant:
    m = n - rho
    # B_k(s) Hurwitz: (s + 1)^m scaled per actuator, coefficients low -> high power
    base = np.array([np.polynomial.polynomial.polypow([1.0, 1.0], m)]).ravel()
    b = np.column_stack([1.0 * base, 0.6 * base])  # (m + 1, q = 2), row i <-> s^i
    return Plant(
        n=n,
        rho=rho,
        q=2,
        b=b.tolist(),
        f=[f"{0.4 + 0.1 * i}*sin({1 + 0.2 * i}*y) + {0.2 * (i + 1)}*y^2" for i in range(n)],
        phi0=[f"{0.1 * (i + 1)}*cos(y)" for i in range(n)],
        F=_F(n),
        beta=["1 + 0.3*sin(y)^2", "1.2 + 0.2*cos(y)"],
        disturbance=[f"{0.2 + 0.05 * i}*sin({2 + i}*t) + 0.05*x{i + 1}" for i in range(n)],
        name=f"identity-n{n}-rho{rho}",
    )


FAULTS = FaultSchedule(
    (
        LossOfEffectiveness(0, T_LOE, 0.7),
        StuckActuator(1, T_STUCK, 1.5, (0.8,), (STUCK_SIGNAL,)),
    ),
    2,
)
REFERENCE = SumOfSinusoids(amplitudes=(0.8, 0.3), omegas=(0.7, 1.9), phases=(0.0, 0.4))

PLANTS = {  # (n, rho): m = 0 at rho = 2, 3, 4 and m = 1 at rho = 2, 3
    "rho2": (2, 2),
    "rho2_m1": (3, 2),
    "rho3": (3, 3),
    "rho3_m1": (4, 3),
    "rho4": (4, 4),
}


def arftc_controller(plant: Plant) -> ARFTC:
    rho = plant.rho
    params = ARFTCParameters(
        c=[0.7 + 0.3 * i for i in range(rho)],
        d=[0.4 + 0.1 * i for i in range(rho)],
        delta=[0.6 + 0.2 * i for i in range(rho)],
        gamma_W=0.7,
        gamma_kappa=1.3,
        gamma_mu=2.1,
        gamma_nu=1.7,
        r_psi=1.4,
        sigma_psi=0.3,
        sigma=SwitchingSigma(0.4, 2.0),  # random thetahat straddle M and 2M
        dynamic_gain=DynamicGain("bounded", 0.6, "0.5*y^2 + 0.1"),
        q=list(np.polynomial.polynomial.polyfromroots(-np.arange(1.0, plant.n + 1))[::-1][1:]),
    )
    return ARFTC(plant.known, [RBF] * plant.n, params, stuck_basis=(STUCK_SIGNAL,))


def rac_controller(plant: Plant) -> RAC:
    rho = plant.rho
    params = RACParameters(
        c=[0.7 + 0.3 * i for i in range(rho)],
        d=[0.4 + 0.1 * i for i in range(rho)],
        gamma_W=0.7,
        gamma_kappa=1.3,
        gamma_mu=2.1,
        gamma_nu=1.7,
        gamma_rho=0.9,
        sign=1,
        rho_hat0=0.5,
        l=1.7,
        q=list(np.polynomial.polynomial.polyfromroots(-np.arange(1.0, plant.n + 1))[::-1][1:]),
    )
    return RAC(plant.known, [RBF] * plant.n, params, stuck_basis=(STUCK_SIGNAL,))


# -- the two sides, as CasADi functions of (t, X, P) -----------------------------------
@dataclass
class Identity:
    loop: ClosedLoop
    theta: np.ndarray  # the true theta of eq. (33) in the evaluated phase
    lhs: ca.Function  # (t, X, P) -> (W', S): AD derivative along the flow, its fp scale
    rhs: ca.Function  # (t, X, P) -> named closed-form terms
    names: tuple[str, ...]


def _common(loop: ClosedLoop, rng: np.random.Generator):
    plant, ctrl = loop.plant, loop.controller
    sym = loop._symbolic
    t, X, P, Xdot = sym["t"], sym["X"], sym["P"], sym["Xdot"]
    sig = sym["signals"]
    blocks = loop.layout.unflatten_symbolic(X)
    flt = ctrl.filters
    # any ideal weights and any psi* work: the identity holds for every choice
    W_true = [0.5 * rng.standard_normal(RBF.size) for _ in range(plant.n)]
    theta = flt.true_theta(np.array(plant.b), loop.schedule, T_STUCK + 1.0, W_true)
    x = blocks["x"]
    y = x[0]
    W1 = ca.DM(W_true[0])
    delta1 = plant.f(y)[0] - ca.dot(W1, RBF.basis(y)) + plant.disturbance(t, x)[0]
    xtilde = x - flt.state_estimate(blocks, ca.DM(theta))
    z = sig["z"]
    alpha = sig["alpha"]
    # a_{i-1} = d alpha_{i-1} / dy, by AD of the logged alpha in x_1 (s held fixed)
    a = [ca.jacobian(alpha[i], x)[0] for i in range(plant.rho - 1)]
    return t, X, P, Xdot, blocks, theta, z, a, delta1, xtilde


def _lhs(W: ca.SX, t: ca.SX, X: ca.SX, P: ca.SX, Xdot: ca.SX) -> ca.Function:
    gradW = ca.jacobian(W, X)
    dWdt = ca.jacobian(W, t)
    Wdot = ca.mtimes(gradW, Xdot) + dWdt
    scale = ca.mtimes(ca.fabs(gradW), ca.fabs(Xdot)) + ca.fabs(dWdt)
    return ca.Function("lhs", [t, X, P], [Wdot, scale])


def arftc_identity(loop: ClosedLoop, rng: np.random.Generator) -> Identity:
    """ARFTC, sect. 3.3 (eqs. 34-55) with every term on.

    With ``thetatilde = theta - thetahat``, ``psitilde = psi* - psihat`` (any psi*),
    ``a_0 = 1``, ``a_{i-1} = d alpha_{i-1}/dy``, ``w_i = a_{i-1} z_i``,
    ``Delta_1 = f_1 - W_1^T Phi_1 + d_1`` and ``xtilde = x - xhat(theta)`` (eq. 17)::

        W = sum z_i^2 / 2 + thetatilde' Gamma^-1 thetatilde / 2 + psitilde^2 / (2 r_psi)
            - kappa_m int_0^k N(s) ds - k

        W' = - sum (c_i + d_i a_{i-1}^2) z_i^2                         (35), (43), (48)
             + sigma(||thetahat||) thetatilde' thetahat                 (28)-(29)
             + sigma_psi psitilde psihat
             - psi* sum w_i tanh(w_i / delta_i)                         (36)
             + (z_1 - sum_{i>=2} a_{i-1} z_i) (Delta_1 + xtilde_2)       (32)

    The Nussbaum term cancels ``(kappa_m N(k) + 1) k'`` of step 1 (eq. 5), the
    ``kappahat_m z_1`` coupling and the ``z_1 z_2`` entry of ``tau_2`` cancel
    ``kappa_m z_1 z_2``, ``z_{i-1}`` couplings cancel pairwise, and the tuning
    functions with their cross terms cancel every ``thetatilde``, ``psihat`` and
    ``(tau_rho - tau_i)`` residue.
    """
    ctrl: ARFTC = loop.controller  # type: ignore[assignment]
    prm = ctrl.params
    t, X, P, Xdot, blocks, theta, z, a, delta1, xtilde = _common(loop, rng)
    km = ctrl.filters.kappa_m_index
    kappa_m = float(theta[km])
    psi_star = 0.8
    G = np.asarray(ctrl._Gamma)
    th_hat, psi_hat, k = blocks["theta_hat"], blocks["psi_hat"], blocks["k"]
    th_tilde = ca.DM(theta) - th_hat
    psi_tilde = psi_star - psi_hat
    nus = prm.nussbaum
    W = 0.5 * ca.sumsqr(z) + 0.5 * ca.dot(th_tilde, th_tilde / ca.DM(G))
    W += 0.5 * psi_tilde**2 / prm.r_psi - kappa_m * nus.antiderivative(k) - k

    c, d, delta = ctrl._c, ctrl._d, ctrl._delta
    if prm.damping == "observer_gain_weighted":  # d_i l^p (paper-map reading 10)
        d = [di * blocks["l"] ** prm.damping_exponent for di in d]
    aa = [ca.SX(1.0), *a]
    w = [aa[i] * z[i] for i in range(ctrl.rho)]
    terms = {
        "damping": -sum((c[i] + d[i] * aa[i] ** 2) * z[i] ** 2 for i in range(ctrl.rho)),
        "theta_leakage": prm.sigma.of_vector(th_hat) * ca.dot(th_tilde, th_hat),
        "psi_leakage": prm.sigma_psi * psi_tilde * psi_hat,
        "robust": -psi_star * sum(w[i] * ca.tanh(w[i] / delta[i]) for i in range(ctrl.rho)),
        "observer": (z[0] - sum(a[i - 1] * z[i] for i in range(1, ctrl.rho)))
        * (delta1 + xtilde[1]),
    }
    names = tuple(terms)
    rhs = ca.Function("rhs", [t, X, P], [terms[k] for k in names])
    return Identity(loop, theta, _lhs(W, t, X, P, Xdot), rhs, names)


def rac_identity(loop: ClosedLoop, rng: np.random.Generator) -> Identity:
    """RAC (KKK adaptive backstepping with K-filters, known sign), any rho.

    With ``rhotilde = 1/kappa_m - rhohat`` and the rest as for ARFTC::

        W  = sum z_i^2 / 2 + thetatilde' Gamma^-1 thetatilde / 2
             + |kappa_m| rhotilde^2 / (2 gamma_rho)
        W' = - sum (c_i + d_i a_{i-1}^2) z_i^2 + (z_1 - sum_{i>=2} a_{i-1} z_i)(Delta_1 + xtilde_2)

    ``rhohat' = -gamma_rho sgn(kappa_m) (y_r' + alphabar_1) z_1`` cancels the
    ``kappa_m rhotilde (y_r' + alphabar_1) z_1`` residue of step 1; no leakage, no
    robust term (reading guide sect. 8).
    """
    ctrl: RAC = loop.controller  # type: ignore[assignment]
    prm = ctrl.params
    t, X, P, Xdot, blocks, theta, z, a, delta1, xtilde = _common(loop, rng)
    kappa_m = float(theta[ctrl.filters.kappa_m_index])
    assert np.sign(kappa_m) == prm.sign
    G = np.asarray(ctrl._Gamma)
    th_tilde = ca.DM(theta) - blocks["theta_hat"]
    rho_tilde = 1.0 / kappa_m - blocks["rho_hat"]
    W = 0.5 * ca.sumsqr(z) + 0.5 * ca.dot(th_tilde, th_tilde / ca.DM(G))
    W += abs(kappa_m) * rho_tilde**2 / (2 * prm.gamma_rho)
    c, d = ctrl._c, ctrl._d
    aa = [ca.SX(1.0), *a]
    terms = {
        "damping": -sum((c[i] + d[i] * aa[i] ** 2) * z[i] ** 2 for i in range(ctrl.rho)),
        "observer": (z[0] - sum(a[i - 1] * z[i] for i in range(1, ctrl.rho)))
        * (delta1 + xtilde[1]),
    }
    names = tuple(terms)
    rhs = ca.Function("rhs", [t, X, P], [terms[k] for k in names])
    return Identity(loop, theta, _lhs(W, t, X, P, Xdot), rhs, names)


def _z_and_slopes(loop: ClosedLoop) -> ca.Function:
    """``(t, X, P) -> (z, [d alpha_1/dy, ..., d alpha_{rho-1}/dy])``."""
    sym = loop._symbolic
    X, alpha = sym["X"], sym["signals"]["alpha"]
    a = ca.vertcat(*[ca.jacobian(alpha[i], X)[0] for i in range(loop.plant.rho - 1)])
    return ca.Function("za", [sym["t"], X, sym["P"]], [sym["signals"]["z"], a])


def random_states(
    loop: ClosedLoop, rng: np.random.Generator, n: int
) -> list[tuple[float, np.ndarray]]:
    """``(t, X)`` in the last fault phase, every block O(1), ``z_i`` O(1).

    Filters and estimates are random; ``thetahat`` norms fall below ``M``, in
    ``(M, 2M)`` and beyond ``2M`` (every branch of sigma); ``l`` in ``[1, 3]``. Rows
    ``2..rho`` of ``v_m`` are then shifted in turn (``z_i`` is ``v_{m,i}`` minus terms
    of the earlier rows only) so that ``w_i = a_{i-1} z_i`` is a chosen O(1) value
    for ``|a_{i-1}| > 1`` and ``z_i`` is, otherwise. At plain random states
    ``z_i ~ alpha_{i-1}`` and ``a_{i-1}`` grow geometrically with ``i`` (the law is
    high gain), and the damping term ``d_i a_{i-1}^2 z_i^2`` would set a rounding
    floor far above the low-order terms (1e30 at rho = 4).
    """
    lay = loop.layout
    ctrl = loop.controller
    za = _z_and_slopes(loop)
    vm = lay.slices()["v_kappa"].start + 1  # flat index of v_{m,2} (column 0 is v_m)
    out = []
    for j in range(n):
        t = float(rng.uniform(T_STUCK + 0.5, T_STUCK + 8.0))
        gentle = j % 2 == 1  # half the points near the origin, where a_i = O(1)
        spread = 0.2 if gentle else 0.6
        parts = {name: spread * rng.standard_normal(shape) for name, shape in lay.blocks}
        th = rng.standard_normal(parts["theta_hat"].shape)
        # M = 2 (ARFTC): norms 1.0, 2.2, 3.4, 4.6, 5.8 cycle through every sigma branch,
        # at wide and gentle points alike (5 norms against 2 kinds of point)
        parts["theta_hat"] = th / np.linalg.norm(th) * (1.0 + 1.2 * (j % 5))
        if isinstance(ctrl, ARFTC):
            parts["psi_hat"] = np.abs(parts["psi_hat"]) + 0.1
            kmax, lmax = (1.5, 1.3) if gentle else (4.0, 3.0)
            parts["k"] = rng.uniform(-kmax, kmax, (1, 1))
            parts["l"] = rng.uniform(1.0, lmax, (1, 1))
        else:
            parts["rho_hat"] = rng.uniform(0.2, 2.0, (1, 1))
            parts["l"] = np.full((1, 1), ctrl.params.l)
        X = lay.flatten(parts)
        P = loop.parameters(t)
        for i in range(1, ctrl.rho):
            z, a = (np.asarray(v).ravel() for v in za(t, X, P))
            target = rng.uniform(-1.0, 1.0) / max(1.0, abs(a[i - 1]))
            X[vm + i - 1] += target - z[i]
        out.append((t, X))
    return out


def residuals(ident: Identity, rng: np.random.Generator) -> list[tuple[float, float, dict]]:
    """``(W' - sum(terms), S, terms)`` at random states and times in the last fault phase."""
    loop = ident.loop
    out = []
    for t, X in random_states(loop, rng, N_POINTS):
        P = loop.parameters(t)
        wdot, scale = (float(v) for v in ident.lhs(t, X, P))
        terms = {k: float(v) for k, v in zip(ident.names, ident.rhs(t, X, P), strict=True)}
        out.append((wdot - sum(terms.values()), scale, terms))
    return out


BUILD = {"ARFTC": (arftc_controller, arftc_identity), "RAC": (rac_controller, rac_identity)}


# Function scope on purpose: mutmut maps tests to the functions they run by tracing, and code
# run in a shared fixture's setup would be attributed to the first test only (the others would
# never run against mutants of the controller's build). Building costs about 0.1 s per case.
@pytest.fixture(params=[(c, p) for c in BUILD for p in PLANTS], ids=str)
def identity(request):
    ctrl_name, plant_name = request.param
    make_ctrl, make_identity = BUILD[ctrl_name]
    plant = make_plant(*PLANTS[plant_name])
    loop = ClosedLoop(plant, make_ctrl(plant), REFERENCE, FAULTS)
    return make_identity(loop, np.random.default_rng(11))


def test_lyapunov_identity_holds_with_every_term_on(identity):
    """W' along the closed-loop flow equals the closed form, point by point."""
    res = residuals(identity, np.random.default_rng(3))
    for r, scale, terms in res:
        assert scale > 1e-3  # non-vacuous: the flow moves W
        assert abs(r) <= REL_TOL * scale, (r, scale, terms)
    # every term of the closed form is exercised (nonzero somewhere)
    for name in identity.names:
        assert max(abs(t[name]) for _, _, t in res) > 1e-3, name


@pytest.mark.parametrize("plant_name", ["rho2", "rho3_m1", "rho4"])
def test_weighted_damping_identity(plant_name):
    """The same identity for ``damping = "observer_gain_weighted"``: the damping gains are
    ``d_i l^p`` at every state (l varies over the random states)."""
    plant = make_plant(*PLANTS[plant_name])
    base = arftc_controller(plant)
    params = dataclasses.replace(
        base.params, damping="observer_gain_weighted", damping_exponent=1.7
    )
    ctrl = ARFTC(plant.known, base.rbf, params, stuck_basis=base.stuck_basis)
    identity = arftc_identity(ClosedLoop(plant, ctrl, REFERENCE, FAULTS), np.random.default_rng(11))
    res = residuals(identity, np.random.default_rng(3))
    for r, scale, terms in res:
        assert scale > 1e-3
        assert abs(r) <= REL_TOL * scale, (r, scale, terms)
    ls = [
        identity.loop.layout.unflatten(X)["l"].item()
        for _, X in random_states(identity.loop, np.random.default_rng(3), 5)
    ]
    assert max(ls) - min(ls) > 0.1 and max(ls) > 1.2


def test_kfilter_error_identity_pointwise(identity):
    """xtilde' = (A0(l) + F(y)) xtilde + Delta exactly, Delta_i = f_i - W_i^T Phi_i + d_i (eq. 18)."""
    loop = identity.loop
    plant, flt = loop.plant, loop.controller.filters
    sym = loop._symbolic
    t, X, P, Xdot = sym["t"], sym["X"], sym["P"], sym["Xdot"]
    blocks = loop.layout.unflatten_symbolic(X)
    sl = flt.theta_slices()
    W_true = ca.DM(identity.theta[sl["W"]])
    x = blocks["x"]
    y = x[0]
    xt = x - flt.state_estimate(blocks, ca.DM(identity.theta))
    J, dt = ca.jacobian(xt, X), ca.jacobian(xt, t)
    xt_dot = ca.mtimes(J, Xdot) + dt
    Phi_W = ca.mtimes(flt.Phi_T(y), W_true)
    Delta = plant.f(y) - Phi_W + plant.disturbance(t, x)
    model = ca.mtimes(flt.A0F(blocks["l"], y), xt) + Delta
    # fp scale: the magnitudes of the summands of xtilde' (u* cancels between plant and filter)
    scale = ca.mtimes(ca.fabs(J), ca.fabs(Xdot)) + ca.fabs(dt) + ca.fabs(model)
    fn = ca.Function("kf", [t, X, P], [xt_dot - model, scale])
    rng = np.random.default_rng(5)
    for tv, Xv in random_states(loop, rng, N_POINTS):
        r, s = (np.asarray(v).ravel() for v in fn(tv, Xv, loop.parameters(tv)))
        assert np.all(np.abs(r) <= REL_TOL * s), (r, s)


def _pointwise(loop: ClosedLoop, outputs: list[ca.SX], rng_seed: int) -> list[list[np.ndarray]]:
    """``outputs`` (SX in t, X, P) evaluated at the random states of the last fault phase."""
    sym = loop._symbolic
    fn = ca.Function("pw", [sym["t"], sym["X"], sym["P"]], outputs)
    out = []
    for tv, Xv in random_states(loop, np.random.default_rng(rng_seed), N_POINTS):
        out.append([np.asarray(v, dtype=float).ravel() for v in fn(tv, Xv, loop.parameters(tv))])
    return out


def test_logged_alpha_dot_is_the_derivative_of_alpha_along_the_flow(identity):
    """``alpha_dot`` (the logged diagnostic) = jacobian(alpha, X) X' + d alpha / dt, rows 1..rho-1."""
    loop = identity.loop
    sym = loop._symbolic
    t, X, Xdot, sig = sym["t"], sym["X"], sym["Xdot"], sym["signals"]
    rho = loop.plant.rho
    alpha = sig["alpha"][: rho - 1]
    J, dt = ca.jacobian(alpha, X), ca.jacobian(alpha, t)
    total = ca.mtimes(J, Xdot) + dt
    scale = ca.mtimes(ca.fabs(J), ca.fabs(Xdot)) + ca.fabs(dt)
    for logged, ad, s in _pointwise(loop, [sig["alpha_dot"], total, scale], 7):
        assert logged.shape == (rho - 1,)
        assert np.all(s > 1e-3)
        assert np.all(np.abs(logged - ad) <= REL_TOL * s), (logged, ad, s)


def test_commands_are_u_star_over_beta(identity):
    """Each actuator command is ``v_k = u* / beta_k(y)`` (the logged ``v``, ``u_star``)."""
    loop = identity.loop
    sym = loop._symbolic
    sig = sym["signals"]
    beta = loop.controller.model.beta(sig["y"])
    for v, u_star, b in _pointwise(loop, [sig["v"], sig["u_star"], ca.vec(beta)], 9):
        assert v.shape == (loop.plant.q,)
        assert abs(u_star[0]) > 1e-3
        np.testing.assert_allclose(v * b, np.full(loop.plant.q, u_star[0]), rtol=1e-13)


def _arftc_step1_signals(loop: ClosedLoop) -> list[ca.SX]:
    """The logged ``N``, ``sigma``, ``taubar1`` and their definitions (sect. 3.3, step 1)."""
    ctrl: ARFTC = loop.controller  # type: ignore[assignment]
    prm = ctrl.params
    sym = loop._symbolic
    sig = sym["signals"]
    blocks = loop.layout.unflatten_symbolic(sym["X"])
    y = blocks["x"][0]
    omega0, omega = ctrl.filters.regressor(blocks, y)
    km = ctrl.filters.kappa_m_index
    omegabar = ca.vertcat(omega[:km], 0, omega[km + 1 :])
    th = blocks["theta_hat"]
    z1 = y - sig["y_r"]
    yr1 = REFERENCE.derivatives(sym["t"], 1)[1]
    robust = 1.0 if prm.robust else 0.0
    taubar1 = (
        (ctrl._c[0] + ctrl._d[0]) * z1
        + omega0
        + ca.dot(omegabar, th)
        - yr1
        + robust * blocks["psi_hat"] * ca.tanh(z1 / ctrl._delta[0])
    )
    return [
        ca.vertcat(sig["N"], sig["sigma"], sig["taubar1"]),
        ca.vertcat(prm.nussbaum(blocks["k"]), prm.sigma.of_vector(th), taubar1),
    ]


@pytest.mark.parametrize("plant_name", ["rho2", "rho3_m1"])
def test_arftc_step1_signals_are_logged_with_their_definitions(plant_name):
    """``N = N(k)``, ``sigma = sigma(||thetahat||)``, ``taubar1`` of eq. (35), pointwise."""
    plant = make_plant(*PLANTS[plant_name])
    loop = ClosedLoop(plant, arftc_controller(plant), REFERENCE, FAULTS)
    vals = _pointwise(loop, _arftc_step1_signals(loop), 13)
    for logged, ref in vals:
        np.testing.assert_allclose(logged, ref, rtol=1e-12, atol=1e-12)
    # every branch of sigma and a non-trivial N(k) occur among the points
    sig = np.array([lg[1] for lg, _ in vals])
    assert np.any(sig == 0) and np.any(sig > 0)
    assert np.all(np.abs([lg[0] for lg, _ in vals]) > 0)


@pytest.mark.parametrize("plant_name", ["rho2", "rho3", "rho3_m1"])
def test_arftc_identity_without_robust_terms(plant_name):
    """``robust=False``: the robust terms vanish from ``W'``; ``psihat' = -r_psi sigma_psi psihat``.

    The closed form is that of :func:`arftc_identity` without its ``robust`` term, and
    ``taubar1`` loses its ``psihat tanh`` term (checked on the logged signal).
    """
    plant = make_plant(*PLANTS[plant_name])
    base = arftc_controller(plant)
    params = dataclasses.replace(base.params, robust=False)
    ctrl = ARFTC(base.model, base.rbf, params, base.stuck_basis)
    loop = ClosedLoop(plant, ctrl, REFERENCE, FAULTS)
    ident = arftc_identity(loop, np.random.default_rng(11))
    for r, scale, terms in residuals(ident, np.random.default_rng(3)):
        r_norob = r + terms["robust"]  # W' - (closed form without the robust term)
        assert abs(terms["robust"]) > 1e3 * REL_TOL * scale  # the term would matter
        assert abs(r_norob) <= REL_TOL * scale, (r_norob, scale, terms)
    sym = loop._symbolic
    sl = loop.layout.slices()["psi_hat"]
    psi_rate = sym["Xdot"][sl.start]
    leak = -params.r_psi * params.sigma_psi * sym["X"][sl.start]
    for rate, ref in _pointwise(loop, [psi_rate, leak], 17):
        np.testing.assert_allclose(rate, ref, rtol=1e-14, atol=1e-15)
        assert abs(ref[0]) > 1e-3
    for logged, ref in _pointwise(loop, _arftc_step1_signals(loop), 19):
        np.testing.assert_allclose(logged, ref, rtol=1e-12, atol=1e-12)


# -- a wrong sign of any single term of the law breaks the identity --------------------
def _with_term(cls: type, flip: str | None, record: dict | None = None) -> type:
    """``cls`` with the named term ``flip`` negated (and every term name recorded)."""

    class Mutated(cls):  # type: ignore[misc, valid-type]
        def _term(self, name: str, value: Any) -> Any:
            if record is not None:
                zero = isinstance(value, ca.SX) and value.is_zero()
                record[name] = record.get(name, False) or not zero
            return -value if name == flip else value

    Mutated.__name__ = cls.__name__
    return Mutated


def _rebuild(ctrl: Any, cls: type) -> Any:
    return cls(ctrl.model, ctrl.rbf, ctrl.params, ctrl.stuck_basis)


def _term_names(ctrl_name: str, plant_name: str) -> list[str]:
    """The named terms of one law that are not identically zero."""
    make_ctrl, _ = BUILD[ctrl_name]
    ctrl = make_ctrl(make_plant(*PLANTS[plant_name]))
    seen: dict[str, bool] = {}
    _rebuild(ctrl, _with_term(type(ctrl), None, seen)).expressions()
    return [n for n, nonzero in seen.items() if nonzero]


SIGN_CASES = [
    (c, p, name) for c in BUILD for p in ("rho3_m1", "rho4") for name in _term_names(c, p)
]


def test_the_sign_test_covers_every_kind_of_term():
    """Step 1, the couplings, the robust, tuning-function and cross terms are all named."""
    names = {
        (c, name.split(".")[0].rstrip("0123456789"), name.split(".")[-1])
        for c, _, name in SIGN_CASES
    }
    expected_arftc = {
        ("ARFTC", "taubar", "robust"),
        ("ARFTC", "alpha", "nussbaum"),
        ("ARFTC", "k_dot", "k_dot"),
        ("ARFTC", "tau", "leakage"),
        ("ARFTC", "tau", "regressor"),
        ("ARFTC", "tau", "kappa_m"),
        ("ARFTC", "tau_psi", "robust"),
        ("ARFTC", "tau_psi", "leakage"),
        ("ARFTC", "alpha", "coupling"),
        ("ARFTC", "alpha", "robust"),
        ("ARFTC", "alpha", "tuning_theta"),
        ("ARFTC", "alpha", "tuning_psi"),
        ("ARFTC", "alpha", "known_rate"),
        ("ARFTC", "u_star", "next_filter"),
    }
    expected_rac = {
        ("RAC", "alpha", "rho_hat"),
        ("RAC", "rho_hat_dot", "rho_hat_dot"),
        ("RAC", "tau", "kappa_m"),
        ("RAC", "alpha", "coupling"),
        ("RAC", "alpha", "tuning_theta"),
        ("RAC", "z", "reference"),
        ("RAC", "u_star", "reference"),
        ("RAC", "alpha", "reference_rate"),
    }
    assert expected_arftc | expected_rac <= names
    assert len(SIGN_CASES) > 120


@pytest.mark.parametrize(
    ("ctrl_name", "plant_name", "term"),
    # every term on the rho = 3, m = 1 plant in the README test command; the rho = 4 plant's
    # (its AD graphs the largest: about 0.3 s a case, 20 s in all) in CI's slow set
    [pytest.param(*c, marks=pytest.mark.slow) if c[1] == "rho4" else c for c in SIGN_CASES],
    ids=str,
)
def test_a_wrong_sign_anywhere_breaks_the_identity(ctrl_name, plant_name, term):
    """Negating one named term of the law leaves a residual far above rounding."""
    make_ctrl, make_identity = BUILD[ctrl_name]
    plant = make_plant(*PLANTS[plant_name])
    base = make_ctrl(plant)
    ctrl = _rebuild(base, _with_term(type(base), term))
    loop = ClosedLoop(plant, ctrl, REFERENCE, FAULTS)
    res = residuals(make_identity(loop, np.random.default_rng(11)), np.random.default_rng(3))
    worst = max(abs(r) / scale for r, scale, _ in res)
    assert worst > 1e3 * REL_TOL, worst
