"""The ablation variants of ARFTC (controllers/ablations.py): each removes exactly its mechanism.

Exact checks at one random state of the rho = 2 contract plant (where the tuning-function
cross terms are empty, so a removed adaptation law changes nothing but its own block's rate):
the frozen block's rate is zero and every other rate and the commands equal the full
scheme's, or differ by the removed term in closed form.
"""

from __future__ import annotations

import numpy as np
import pytest

from arftc._validation import ConfigError
from arftc.config import ScenarioError, apply_overrides, scenario_from_dict, scenario_to_dict
from arftc.controllers import ARFTC, ARFTCParameters
from arftc.controllers.ablations import ABLATIONS, KnownSign, check_ablate
from arftc.scenarios.paper import paper_scenario
from tests.plants import GRID, rho2_span_plant

PLANT = rho2_span_plant()


def make(*ablate: str, **kw) -> ARFTC:
    prm = ARFTCParameters(
        c=1.0,
        gamma_mu=2.0,
        gamma_nu=2.0,
        k0=2.0,
        psi_hat0=0.3,
        sigma=ARFTCParameters().sigma.__class__(0.2, 0.5),  # a small radius: leakage active
        ablate=ablate,
        known_sign=KnownSign(-1, 0.7, 0.4),
        **kw,
    )
    return ARFTC(PLANT.known, [GRID] * 2, prm, stuck_basis=("sin(t)",))


def state_of(ctrl: ARFTC, seed: int = 3) -> np.ndarray:
    """A random state with l >= 1 and ||thetahat|| beyond 2M (so sigma = sigma0)."""
    rng = np.random.default_rng(seed)
    lay = ctrl.layout()
    x = 0.3 * rng.standard_normal(lay.size)
    sl = lay.slices()
    x[sl["l"]] = 1.4
    x[sl["theta_hat"]] += 0.6 * np.sign(x[sl["theta_hat"]])
    return x


T, Y, YR = 0.7, 0.2, np.array([0.3, 0.4, -0.1])


def rates(ctrl: ARFTC, x: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
    ds, v = ctrl.derivative(T, Y, x, YR)
    return {k: ds[s] for k, s in ctrl.layout().slices().items()}, v


def signals(ctrl: ARFTC, x: np.ndarray) -> dict[str, np.ndarray]:
    e = ctrl.expressions()
    names = list(e.signals)
    fn = e.function("sig", [e.signals[n] for n in names])
    return {n: np.asarray(o).ravel() for n, o in zip(names, fn(T, Y, YR, x), strict=True)}


FULL = make()
X = state_of(FULL)
R_FULL, V_FULL = rates(FULL, X)


def test_check_ablate_orders_and_refuses():
    assert check_ablate(["nussbaum", "rbf_learning"]) == ("rbf_learning", "nussbaum")
    assert check_ablate(()) == ()
    with pytest.raises(ConfigError) as e:
        check_ablate(["switching_sigma", "sigma"])
    assert e.value.field == "controller.ablate[1]" and "unknown mechanism 'sigma'" in e.value.reason
    with pytest.raises(ConfigError) as e:
        check_ablate(["nussbaum", "nussbaum"])
    assert e.value.field == "controller.ablate[1]" and "twice" in e.value.reason
    with pytest.raises(ConfigError, match="list of names"):
        check_ablate("nussbaum")
    with pytest.raises(ConfigError, match="list of names"):
        check_ablate(5)  # neither a string nor a list


def test_parameters_keep_the_ablations_in_the_registry_order():
    """Equal sets of ablations are equal parameters (one build, one config), in any order."""
    a = ARFTCParameters(ablate=["switching_sigma", "rbf_learning"])
    assert a.ablate == ("rbf_learning", "switching_sigma")
    assert a == ARFTCParameters(ablate=("rbf_learning", "switching_sigma"))


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"sign": 0}, "controller.known_sign.sign"),
        ({"sign": True}, "controller.known_sign.sign"),
        ({"gamma": -1.0}, "controller.known_sign.gamma"),
        ({"rho_hat0": float("nan")}, "controller.known_sign.rho_hat0"),
    ],
)
def test_known_sign_refuses_bad_values(kw, field):
    with pytest.raises(ConfigError) as e:
        KnownSign(**kw)
    assert e.value.field == field


def test_full_scheme_has_the_same_layout_and_rates_with_no_ablation():
    assert FULL.params.ablate == ()
    assert "rho_hat" not in FULL.layout().names
    assert R_FULL["l"][0] != 0 and R_FULL["k"][0] != 0 and R_FULL["psi_hat"][0] != 0


ESTIMATES = ("theta_hat", "psi_hat", "k", "l")


def known_rate_part(ctrl: ARFTC, x: np.ndarray, r: dict[str, np.ndarray]) -> float:
    """``sum_b (d alpha_1 / d b) b'`` over the estimate blocks: the part of ``alpha_2`` (hence
    of ``u*``) through which a changed adaptation law reaches the commands at rho = 2."""
    import casadi as ca

    e = ctrl.expressions()
    jac = e.function("J", [ca.jacobian(e.signals["alpha"][0], e.state_flat)])
    J = np.asarray(jac(T, Y, YR, x)).ravel()
    sl = ctrl.layout().slices()
    return float(sum(J[sl[b]] @ r[b] for b in ESTIMATES))


def check_only_rates_changed(
    ctrl: ARFTC, x: np.ndarray, changed: dict[str, np.ndarray], reaches_u: bool = True
) -> None:
    """The estimate rates equal the full scheme's except ``changed`` (block -> expected rate),
    the filter rates that do not carry u* are equal, and u* differs from the full scheme's by
    exactly the changed rates' effect through ``alpha_1``'s known rate."""
    r, v = rates(ctrl, x)
    rf, vf = rates(FULL, x)
    for name in rf:
        if name == "v_kappa":  # carries u*
            continue
        want = changed.get(name, rf[name])
        np.testing.assert_allclose(r[name], want, rtol=1e-12, atol=1e-14, err_msg=name)
    for name, want in changed.items():
        assert not np.allclose(rf[name], want), f"{name}: the ablation changes nothing here"
    du = known_rate_part(ctrl, x, r) - known_rate_part(FULL, x, rf)
    u, uf = signals(ctrl, x)["u_star"][0], signals(FULL, x)["u_star"][0]
    assert (abs(du) > 1e-6) == reaches_u
    np.testing.assert_allclose(u - uf, du, rtol=1e-9, atol=1e-12)
    beta = 1 + 0.5 * np.sin(Y) ** 2  # the contract plant's beta_k(y)
    np.testing.assert_allclose(v, u / beta, rtol=1e-12)


def test_rbf_learning_freezes_exactly_the_weights():
    ctrl = make("rbf_learning")
    w = ctrl.theta_slices()["W"]
    th = R_FULL["theta_hat"].copy()
    th[w] = 0.0
    check_only_rates_changed(ctrl, X, {"theta_hat": th})


def test_failure_compensation_freezes_kappa_mu_nu():
    ctrl = make("failure_compensation")
    th = R_FULL["theta_hat"].copy()
    th[ctrl.theta_slices()["W"].stop :] = 0.0  # kappa, mu, nu follow W
    assert ctrl.theta_slices()["nu"].stop == th.size
    check_only_rates_changed(ctrl, X, {"theta_hat": th})


def test_dynamic_gain_keeps_l_constant():
    # alpha_1 does not contain l itself (only the filters do): u* is the full scheme's
    check_only_rates_changed(make("dynamic_gain"), X, {"l": np.zeros(1)}, reaches_u=False)


def test_switching_sigma_removes_exactly_the_leakage():
    ctrl = make("switching_sigma")
    th = X[ctrl.layout().slices()["theta_hat"]]
    assert np.linalg.norm(th) > 2 * 0.5  # beyond 2M: sigma = sigma0 = 0.2
    G = ctrl._Gamma  # type: ignore[attr-defined]
    check_only_rates_changed(ctrl, X, {"theta_hat": R_FULL["theta_hat"] + G * 0.2 * th})
    assert signals(ctrl, X)["sigma"][0] == 0.0 and signals(FULL, X)["sigma"][0] == 0.2


def test_robust_term_removes_the_tanh_terms_and_freezes_psihat():
    ctrl = make("robust_term")
    r, v = rates(ctrl, X)
    assert r["psi_hat"][0] == 0.0
    # the commands no longer depend on psihat
    x2 = X.copy()
    x2[ctrl.layout().slices()["psi_hat"]] += 1.0
    np.testing.assert_allclose(rates(ctrl, x2)[1], v, rtol=1e-12)
    # at psihat = 0 every robust term of the full scheme vanishes: only psihat' differs
    x0 = X.copy()
    x0[ctrl.layout().slices()["psi_hat"]] = 0.0
    check_only_rates_changed(ctrl, x0, {"psi_hat": np.zeros(1)})


def test_nussbaum_is_replaced_by_the_known_sign_estimate():
    ctrl = make("nussbaum")
    lay = ctrl.layout()
    assert lay.names[: len(FULL.layout().names)] == FULL.layout().names
    assert lay.names[-1] == "rho_hat" and "rho_hat" in ctrl.logged_blocks()
    x = np.concatenate([X, [0.45]])
    r, _ = rates(ctrl, x)
    s = signals(ctrl, x)
    assert r["k"][0] == 0.0
    assert s["N"][0] == -0.45  # the step-1 gain: alpha_1 = -rhohat taubar_1
    np.testing.assert_allclose(s["alpha"][0], -0.45 * s["taubar1"][0], rtol=1e-12)
    z1 = Y - YR[0]
    # rhohat' = gamma sgn(kappa_m) z_1 taubar_1 with gamma = 0.7, sign = -1
    np.testing.assert_allclose(r["rho_hat"][0], 0.7 * -1 * z1 * s["taubar1"][0], rtol=1e-12)
    assert ctrl.init(0.0, 0.0, YR)[lay.slices()["rho_hat"]][0] == 0.4
    assert "controller.known_sign.gamma" in ctrl.expressions().param_names


def test_every_ablation_at_once_builds_and_freezes_every_law():
    ctrl = make(*ABLATIONS)
    x = np.concatenate([X, [0.45]])
    r, v = rates(ctrl, x)
    assert r["k"][0] == r["l"][0] == r["psi_hat"][0] == 0.0
    assert np.all(r["theta_hat"] == 0.0)  # W, kappa, mu and nu all frozen
    assert r["rho_hat"][0] != 0.0 and np.all(np.isfinite(v))


def test_ablate_from_a_scenario_file_and_set():
    doc = scenario_to_dict(paper_scenario(2))
    assert doc["controller"]["ablate"] == []
    sc = scenario_from_dict(apply_overrides(doc, {"controller.ablate": ["switching_sigma"]}))
    assert sc.controller.params.ablate == ("switching_sigma",)
    assert scenario_to_dict(sc)["controller"]["ablate"] == ["switching_sigma"]
    with pytest.raises(ScenarioError) as e:
        scenario_from_dict(apply_overrides(doc, {"controller.ablate": ["sigma"]}))
    assert any(p.startswith("controller.ablate") for p, _ in e.value.problems)
