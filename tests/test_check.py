"""``arftc check`` (src/arftc/check): sect. 3.1, Assumptions 1-3, RBF set, sampled loop."""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest
from click.testing import CliRunner

from arftc.blocks.dynamic_gain import DynamicGain
from arftc.check import check_scenario, exit_code, static_findings
from arftc.check.assumptions import check_assumptions
from arftc.check.dynamic_gain import (
    check_dynamic_gain,
    gamma_F_values,
    lyapunov_P,
    sigma_bounds,
)
from arftc.check.rbf_domain import check_rbf_domain, time_outside
from arftc.check.sampled import Linearisation, sampled_map, sampled_period, stepwise_run
from arftc.cli import main
from arftc.controllers.arftc import ARFTC, ARFTCParameters
from arftc.faults import FaultSchedule, LossOfEffectiveness
from arftc.plant import Plant
from arftc.scenarios.builtin import get_builtin
from arftc.scenarios.paper import paper_plant


def by_key(findings):
    return {f.key: f for f in findings}


# -- sect. 3.1 ---------------------------------------------------------------------------
def test_paper_P_and_sigmas_by_hand():
    """q = (1, 1): A - q c^T = [[-1, 1], [-1, 0]]; P and D P + P D + 2 P = [[2, -1.5], [-1.5, 6]]
    (eigenvalues (8 +- 5)/2) worked out by hand."""
    P = lyapunov_P([1.0, 1.0])
    np.testing.assert_allclose(P, [[1.0, -0.5], [-0.5, 1.5]], atol=1e-12)
    Aq = np.array([[-1.0, 1.0], [-1.0, 0.0]])
    np.testing.assert_allclose(P @ Aq + Aq.T @ P, -np.eye(2), atol=1e-12)
    np.testing.assert_allclose(sigma_bounds(P, 1.0), (1.5, 6.5), atol=1e-12)
    with pytest.raises(ValueError, match="Hurwitz"):
        lyapunov_P([-1.0, 1.0])


def test_gamma_F_bounds_L_inverse_F_L_for_every_l():
    """|| L^-1 F(y) L || <= gamma_F(y) for l >= 1 (n = 3, F with an off-diagonal entry), with
    equality at l = 1 for the paper's diagonal F."""
    F = [[0, 0, 0], [0, "y", 0], [0, "2*y^2", "-y"]]
    plant = Plant(n=3, rho=2, q=1, b=[[1.0], [1.0]], F=F)
    ys = np.linspace(-3, 3, 61)
    gF = gamma_F_values(plant.F, 3, ys)
    Ffn = plant.F.numeric
    for j, y in enumerate(ys):
        M = np.asarray(Ffn(y), dtype=float).reshape(3, 3)
        for lv in (1.0, 1.5, 4.0, 100.0):
            L = np.diag([1.0, lv, lv**2])
            assert np.linalg.norm(np.linalg.inv(L) @ M @ L, 2) <= gF[j] * (1 + 1e-12) + 1e-15
    pF = paper_plant(2).F
    np.testing.assert_allclose(gamma_F_values(pF, 2, ys), np.abs(ys), atol=1e-15)


def test_gamma_F_is_the_spectral_norm_of_abs_F_at_each_point():
    """The grid's one stacked SVD is the per-point || |F(y)| ||_2, for a non-symmetric F
    (lower triangular, eq. 12)."""
    F = [["0", "0", "0"], ["0", "1 - y^2", "0"], ["0", "y^3", "sin(y) - 1"]]
    plant = Plant(n=3, rho=2, q=1, b=[[1.0], [1.0]], F=F)
    ys = np.linspace(-2.0, 2.0, 41)
    Ffn = plant.F.numeric
    want = [np.linalg.norm(np.abs(np.asarray(Ffn(y), dtype=float).reshape(3, 3)), 2) for y in ys]
    np.testing.assert_allclose(gamma_F_values(plant.F, 3, ys), want, rtol=1e-14, atol=0)


def _dg(gamma, kappa=0.5, law="bounded"):
    return check_dynamic_gain(
        paper_plant(2).known, (1.0, 1.0), DynamicGain(law, kappa, gamma, 1.0), (-4.0, 4.0)
    )


def test_dynamic_gain_condition_on_the_paper_example():
    """Required: gamma >= (2 ||P|| / sigma_1) |y| = 2.412 |y| at mu = 1; y^2 fails on (0, 2.41],
    2.42 |y| passes, 2.40 |y| fails; kappa < 1/(2 * 6.5)."""
    f = by_key(_dg("y^2"))
    g = f["dynamic_gain.gamma"]
    coef = 2 * np.linalg.norm(lyapunov_P([1, 1]), 2) / 1.5
    assert g.verdict == "FAIL"
    assert g.numbers["gamma_required_coefficient"] == pytest.approx(coef, rel=1e-12)
    assert coef == pytest.approx(2.4120, abs=1e-4)
    hi = max(b for _, b in g.numbers["fails_on"])
    assert hi == pytest.approx(coef, abs=4e-3)  # y^2 < c |y| exactly for |y| < c
    sm = g.numbers["smallest_coefficients"]
    assert sm["c*abs(y)"] == pytest.approx(coef, rel=1e-6)
    assert sm["c*(1 + y^2)"] == pytest.approx(coef / 2, rel=1e-4)  # (1 + y^2)/2 >= |y|, = at 1
    assert sm["c*y^2"] == np.inf
    assert any("abs(y)" in s for s in g.fix)
    assert by_key(_dg(f"{coef * 1.004}*abs(y)"))["dynamic_gain.gamma"].verdict == "PASS"
    assert by_key(_dg(f"{coef * 0.996}*abs(y)"))["dynamic_gain.gamma"].verdict == "FAIL"
    k = f["dynamic_gain.kappa"]
    assert k.verdict == "FAIL" and k.numbers["kappa_bound"] == pytest.approx(1 / 13, rel=1e-12)
    assert by_key(_dg("y^2", kappa=0.07))["dynamic_gain.kappa"].verdict == "PASS"
    # literal law: kappa o_2 (1 - 1/l) <= l o_2 / 4, so kappa < 2 / o_2
    lit = by_key(_dg("y^2", kappa=0.3, law="literal"))["dynamic_gain.kappa"]
    assert lit.verdict == "PASS" and lit.numbers["kappa_bound"] == pytest.approx(2 / 6.5)


def test_constant_observer_gain_condition():
    """RAC's constant l = 3 against l >= 4 ||P|| |y|: holds for |y| <= 3/(4 * 1.809)."""
    sc = get_builtin("paper-case2-rac-v1")
    f = by_key(static_findings(sc, y_range=(-0.4, 0.4)))["dynamic_gain.constant_l"]
    assert f.verdict == "PASS"
    f = by_key(static_findings(sc, y_range=(-0.5, 0.5)))["dynamic_gain.constant_l"]
    assert f.verdict == "FAIL"
    assert f.numbers["l_required_max"] == pytest.approx(4 * 1.8090169943749475 * 0.5)


# -- Assumptions --------------------------------------------------------------------------
def _m1_plant():
    """m = 1: B_1 = 1 + s, B_2 = -0.5 - 0.05 s (each Hurwitz, healthy sum 0.5 + 0.95 s);
    with eta_1 = 0.4 the sum is -0.1 + 0.35 s: not Hurwitz."""
    return Plant(n=3, rho=2, q=2, b=[[1.0, -0.5], [1.0, -0.05]])


def test_assumption1_every_working_set():
    plant = _m1_plant()
    ctrl = ARFTC(plant.known, (None, None, None), ARFTCParameters())
    ok = FaultSchedule([LossOfEffectiveness(0, onset=1.0, eta=0.9, eta_min=0.9)], q=2)
    f = by_key(check_assumptions(plant, ctrl, ok, (0, 10)))["assumption1"]
    assert f.verdict == "PASS" and f.numbers["combinations"] == 3  # t = 0; eta in {0.9, 1}
    bad = FaultSchedule([LossOfEffectiveness(0, onset=1.0, eta=0.4, eta_min=0.4)], q=2)
    f = by_key(check_assumptions(plant, ctrl, bad, (0, 10)))["assumption1"]
    assert f.verdict == "FAIL"
    assert [x["label"] for x in f.numbers["failing"]] == ["u1:eta=0.4 u2:ok"]
    # no schedule: every set, eta in {0.1, 0.5, 1}: eta_1 = 0.1 or 0.5 with u2 healthy fails
    f = by_key(check_assumptions(plant, ctrl, None, (0, 10)))["assumption1"]
    assert f.verdict == "FAIL" and f.numbers["combinations"] == 9 + 3 + 3
    labels = {x["label"] for x in f.numbers["failing"]}
    assert labels == {"u1:eta=0.1 u2:ok", "u1:eta=0.5 u2:ok", "u1:eta=0.1 u2:eta=0.5"}


def test_assumption3_depends_on_x_is_unknown():
    plant = Plant(n=2, rho=2, q=1, b=[[1.0]], disturbance=["0.5*sin(3*t)", "0.1*x2"])
    ctrl = ARFTC(plant.known, (None, None), ARFTCParameters())
    f = by_key(check_assumptions(plant, ctrl, None, (0, 10)))["assumption3"]
    assert f.verdict == "UNKNOWN" and f.numbers["depends_on_x"]
    plant = Plant(n=2, rho=2, q=1, b=[[1.0]], disturbance=["0.5*sin(3*t)", "0.3*sin(5*t)"])
    f = by_key(check_assumptions(plant, ctrl, None, (0, 10)))["assumption3"]
    assert f.verdict == "PASS"
    np.testing.assert_allclose(f.numbers["sup_sampled"], [0.5, 0.3], rtol=1e-3)


# -- RBF set ------------------------------------------------------------------------------
@dataclasses.dataclass
class _Run:
    t: np.ndarray
    y: np.ndarray

    def __getitem__(self, k):
        return self.y


def test_rbf_domain_fraction_outside():
    t = np.linspace(0, 10, 1001)
    y = 5 * np.sin(2 * np.pi * t / 10)  # |y| > 4 where |sin| > 0.8
    frac = time_outside(t, y, -4, 4)
    exact = 2 * (0.5 - np.arcsin(0.8) / np.pi)  # share of a period with |sin| > 0.8
    assert frac == pytest.approx(exact, abs=2e-3)
    sc = get_builtin("paper-case2-v1")
    f = check_rbf_domain(sc.controller, _Run(t, y))
    assert f.verdict == "FAIL" and f.numbers["fraction_outside"] == pytest.approx(frac)
    assert f.numbers["domain"] == [-4.0, 4.0]
    assert check_rbf_domain(sc.controller, _Run(t, 0.5 * y)).verdict == "PASS"
    assert check_rbf_domain(sc.controller, None).verdict == "UNKNOWN"


# -- sampled loop -------------------------------------------------------------------------
def test_sampled_period_of_a_zoh_integrator_loop():
    """x' = v, v = -K y held: x_{k+1} = (1 - h K) x_k, stable iff h < 2/K (analytic)."""
    K = 100.0
    lin = Linearisation(
        t=0.0,
        A_full=np.array([[-K, 0.0], [0.0, -1.0]]),
        A_p=np.zeros((1, 1)),
        B_p=np.ones((1, 1)),
        A_c=-np.ones((1, 1)),
        b_c=np.zeros(1),
        G_s=np.zeros((1, 1)),
        g_y=np.array([-K]),
    )
    h = 0.015
    ev = np.linalg.eigvals(sampled_map(lin, h))
    x = -h
    rk4 = 1 + x + x**2 / 2 + x**3 / 6 + x**4 / 24
    np.testing.assert_allclose(np.sort(ev.real), np.sort([1 - h * K, rk4]), atol=1e-12)
    # growth tolerance 1/s: boundary where |1 - h K| = e^h, just above 2/K
    assert sampled_period(lin) == pytest.approx(2 / K, rel=0.03)
    assert sampled_period(lin) > 2 / K


def test_exit_code():
    sc = get_builtin("paper-case2-v1")
    fs = check_scenario(sc)
    assert exit_code(fs) == 1
    assert {f.verdict for f in fs if f.key in ("rbf_domain", "sampled")} == {"UNKNOWN"}


# -- CLI ------------------------------------------------------------------------------------
def cli(*args):
    return CliRunner().invoke(main, list(args))


def test_cli_check_json_and_exit_codes():
    r = cli("check", "paper-case2-v1", "--json")
    assert r.exit_code == 1, r.output
    doc = json.loads(r.output)
    v = {f["key"]: f["verdict"] for f in doc["findings"]}
    assert v["dynamic_gain.gamma"] == "FAIL" and v["assumption1"] == "PASS"
    good = cli(
        "check",
        "paper-case2-v1",
        "--set",
        "controller.dynamic_gain.gamma=2.42*abs(y)",
        "--set",
        "controller.dynamic_gain.kappa=0.07",
    )
    assert good.exit_code == 0, good.output
    assert "0 FAIL" in good.output
    assert cli("check", "paper-case2-v1", "--y-range", "3,1").exit_code == 2
    assert cli("check", "no-such-scenario").exit_code == 2
    assert cli("check", "paper-case2-v1", "--mu", "0").exit_code == 2


@pytest.fixture(scope="module")
def case2_run(tmp_path_factory):
    """A saved run of paper-case2-v1 (n = 2, rho = 2, q = 2)."""
    d = tmp_path_factory.mktemp("case2")
    get_builtin("paper-case2-v1").run(options={"t_final": 0.5}).save(d / "run", ("npz",))
    return str(d / "run.npz")


def test_a_result_of_another_loop_is_refused_and_another_id_warned_of(case2_run):
    """A run of an n = 2 scenario was checked as one of an n = 3 scenario: PASS findings
    about numbers of another loop."""
    where = f"--result {case2_run}"
    r = cli("check", "gallery-third-order-v1", "--result", case2_run)
    assert r.exit_code == 2 and r.stdout == "", r.output
    assert r.stderr.splitlines() == [
        f"error: {where}: a run of paper-case2-v1, not a run of gallery-third-order-v1's loop",
        f"error: {where}: plant.n: 2 in the run, 3 in the scenario",
        f"error: {where}: plant.rho: 2 in the run, 3 in the scenario",
    ]
    grid = "{low = -4.0, high = 4.0, nodes = 5}"  # the same plant, fewer RBF weights
    r = cli(
        "check",
        "paper-case2-v1",
        "--set",
        f"controller.rbf=[{grid}, {grid}]",
        "--result",
        case2_run,
    )
    assert r.exit_code == 2, r.output
    assert f"error: {where}: state.theta_hat: 55 entries in the run's state, 15 entries" in r.stderr
    with pytest.raises(ValueError, match="no run of scenario gallery-third-order-v1: plant.n"):
        from arftc.simulate.result import Result

        check_scenario(get_builtin("gallery-third-order-v1"), Result.load(case2_run))
    # the same loop under another ID and faults: checked, with warnings (documented in --help)
    r = cli("check", "paper-case1-v1", "--result", case2_run)
    assert r.exit_code in (0, 1) and "PASS" in r.stdout, r.output
    assert r.stderr.splitlines() == [
        f"warning: {where}: a run of paper-case2-v1, checked as one of paper-case1-v1",
        f"warning: {where}: its faults differ from paper-case1-v1's "
        "(the findings of the run describe the run)",
    ]
    assert cli("check", "paper-case2-v1", "--result", case2_run).stderr == ""
    told = "a run under another scenario ID or with other constants is checked, with a warning"
    assert told in " ".join(cli("check", "--help").output.split())


@pytest.mark.parametrize("y_range", ["0,inf", "-inf,0", "-1e308,1e308"])
def test_a_y_range_without_a_finite_width_exits_2(y_range):
    """Sampled by the checks: inf or an overflowing width was a LinAlgError (exit 3)."""
    r = cli("check", "paper-case2-v1", f"--y-range={y_range}")
    assert r.exit_code == 2, r.output
    assert "--y-range: needs finite numbers A < B with a finite width" in r.output


def test_cli_run_records_the_findings(tmp_path):
    r = CliRunner().invoke(
        main, ["run", "paper-case1-v1", "--out", str(tmp_path), "--t-final", "1"]
    )
    assert r.exit_code == 0, r.output
    assert "warning: check dynamic_gain.gamma: FAIL" in r.output
    meta = json.loads((tmp_path / "paper-case1-v1.json").read_text())["meta"]["check"]
    assert {f["key"]: f["verdict"] for f in meta}["rbf_domain"] == "PASS"
    c = cli("check", str(tmp_path))
    assert c.exit_code == 1 and "RBF approximation set" in c.output


@pytest.fixture(scope="module")
def run_without_npz(tmp_path_factory):
    """``arftc run paper-case1-v1 --t-final 1`` saved as .mat and .h5 only (and as .npz in
    another directory, to compare)."""
    d = tmp_path_factory.mktemp("mat_h5")
    base = ["run", "paper-case1-v1", "--t-final", "1", "--set", "outputs.figure=false"]
    for out, formats in ((d / "run", '["mat", "hdf5"]'), (d / "npz", '["npz"]')):
        res = cli(*base, "--set", f"outputs.formats={formats}", "--out", str(out))
        assert res.exit_code == 0, res.output
    return d


@pytest.mark.parametrize("given", ["paper-case1-v1.h5", "paper-case1-v1.mat", "paper-case1-v1", ""])
def test_check_reads_a_result_saved_without_its_npz(run_without_npz, given):
    """``outputs.formats = ["mat", "hdf5"]``: ``check --result`` (and ``check RESULT``) said
    "no result (.npz) there"; the findings are those of the .npz's run. A path without a
    suffix reads the .h5."""
    d = run_without_npz
    path, npz = str(d / "run" / given), str(d / "npz")
    as_target = [[]] if given != "paper-case1-v1" else []  # (TARGET: a file or a directory)
    for args in [["paper-case1-v1", "--result"], *as_target]:
        want = json.loads(cli("check", *args, npz, "--json").stdout)
        assert want["run"] == {"status": "ok"}
        r = cli("check", *args, path, "--json")
        assert r.exit_code == want["exit_code"] and r.stderr == "", r.output
        assert json.loads(r.stdout) == want, args


def test_check_of_a_result_without_a_readable_file_says_what_is_missing(run_without_npz, tmp_path):
    d = run_without_npz
    r = cli("check", "paper-case1-v1", "--result", str(d / "run" / "paper-case1-v1.csv"))
    assert r.exit_code == 2 and r.stdout == "", r.output
    assert r.stderr == (
        f"error: --result {d / 'run' / 'paper-case1-v1.csv'}: a .csv file cannot be read back "
        "as a result: it holds the signals as columns, not the run's status, configuration, "
        "seed, version or the signals' shapes; results are read from .npz, .h5 or .mat files "
        "(paper-case1-v1.h5 is beside it)\n"
    )
    assert cli("check", "paper-case1-v1", "--result", str(tmp_path / "none")).stderr == (
        f"error: --result {tmp_path / 'none'}: no result here (expected "
        f"{tmp_path / 'none.npz'}, none.h5 or none.mat)\n"
    )
    (tmp_path / "run.json").write_text("{}")  # a directory of a run saved as JSON only
    r = cli("check", str(tmp_path))
    assert r.exit_code == 2 and "run.json holds the run's metadata, not its signals" in r.stderr
    assert "written by" not in r.stderr, r.stderr


@pytest.mark.slow
def test_sampled_estimate_confirmed_by_the_stepwise_api():
    """Default constants, Case 2: the frozen-time estimate h_max along the first 3 s is
    confirmed within a factor 2 by the step-wise API (stable at h/2, diverged at 2h)."""
    sc = get_builtin("paper-case2-v1")
    r = sc.run(keep_state=True, options=dataclasses.replace(sc.options, t_final=3.0))
    f = by_key(check_scenario(sc, r))["sampled"]
    h = f.numbers["h_max_estimate"]
    assert 2e-5 < h < 5e-4  # docs/stepwise.md: 1 kHz and 5 kHz diverge
    assert abs(complex(*f.numbers["fastest_mode"])) > 1000
    t_end = f.numbers["h_time"] + 1.0
    assert not stepwise_run(sc, h / 2, t_end)["diverged"]
    assert stepwise_run(sc, 2 * h, t_end)["diverged"]


COMPLEX_ZEROS = """
x0 = [0.1, 0.0, 0.0, 0.0]
[plant]
n = 4
rho = 2
q = 1
b = [[1.0], [1.0], [1.0]]  # B(s) = s^2 + s + 1: zeros -0.5 +- 0.866j, Hurwitz
f = ["0.1*sin(y)", "0", "0", "0"]
beta = ["1"]
[reference]
amplitude = 0.3
[controller]
c = [1.0, 1.0]
rbf = ["none", "none", "none", "none"]
[simulation]
t_final = 0.2
dt = 0.05
[outputs]
formats = ["json"]
figure = false
"""


def test_complex_zeros_are_recorded_as_pairs_by_run_and_by_check_json(tmp_path):
    spec = tmp_path / "cz.toml"
    spec.write_text(COMPLEX_ZEROS)
    r = CliRunner().invoke(main, ["run", str(spec), "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output  # was an internal error: complex is no JSON
    meta = json.loads((tmp_path / "cz.json").read_text())["meta"]["check"]
    (zeros,) = {f["key"]: f for f in meta}["assumption2"]["numbers"]["zeros"]
    np.testing.assert_allclose(sorted(zeros), [[-0.5, -(3**0.5) / 2], [-0.5, 3**0.5 / 2]])
    c = CliRunner().invoke(main, ["check", str(spec), "--json"])
    assert c.exit_code in (0, 1), c.output
    found = {f["key"]: f for f in json.loads(c.stdout)["findings"]}
    assert found["assumption2"]["verdict"] == "PASS"
    assert "zeros: B_1: -0.5+0.866j, -0.5-0.866j" in found["assumption2"]["summary"]


def test_a_suggested_gamma_applied_as_printed_passes_the_check():
    """The coefficients of the fixes are rounded up: 2.41202 printed as 2.412 failed the
    check it was suggested for (and the report said chosen 9.648, required 9.648)."""
    r = CliRunner().invoke(main, ["check", "paper-case2-v1", "--json"])
    found = {f["key"]: f for f in json.loads(r.stdout)["findings"]}
    gamma = found["dynamic_gain.gamma"]
    suggested = [m for fix in gamma["fix"] for m in re.findall(r'gamma = "([^"]+)"', fix)]
    assert gamma["verdict"] == "FAIL" and len(suggested) == 2, gamma["fix"]
    for g in suggested:
        r = CliRunner().invoke(
            main,
            ["check", "paper-case2-v1", "--json", "--set", f'controller.dynamic_gain.gamma="{g}"'],
        )
        after = {f["key"]: f for f in json.loads(r.stdout)["findings"]}["dynamic_gain.gamma"]
        assert after["verdict"] == "PASS", (g, after["summary"])


def test_the_suggested_kappa_with_its_gamma_and_mu_passes_both_conditions():
    r = CliRunner().invoke(main, ["check", "paper-case2-v1", "--json"])
    fix = {f["key"]: f for f in json.loads(r.stdout)["findings"]}["dynamic_gain.kappa"]["fix"]
    m = re.search(
        r"kappa = ([\d.]+), provable with mu = ([\d.]+), where gamma\(y\) >= ([\d.]+)", fix[0]
    )
    assert m and f"check with --mu {m[2]}" in fix[0], fix
    kappa, mu, c = m.groups()
    args = [
        "check",
        "paper-case2-v1",
        "--json",
        "--mu",
        mu,
        "--set",
        f"controller.dynamic_gain.kappa={kappa}",
    ]
    args += ["--set", f'controller.dynamic_gain.gamma="{c}*abs(y)"']
    found = {f["key"]: f for f in json.loads(CliRunner().invoke(main, args).stdout)["findings"]}
    assert (
        found["dynamic_gain.kappa"]["verdict"] == found["dynamic_gain.gamma"]["verdict"] == "PASS"
    )


def test_bounds_are_printed_rounded_up_and_close_numbers_apart():
    from arftc.check.report import fmt_apart, fmt_up

    assert fmt_up(2.412022659) == "2.413" and fmt_up(1.206011) == "1.207"
    assert fmt_up(2.412) == "2.412" and fmt_up(0.00012344) == "0.0001235"
    assert fmt_up(9.99995) == "10" and fmt_up(-2.41202) == "-2.412"  # (-2.412 >= -2.41202)
    assert all(float(fmt_up(v)) >= v for v in np.random.default_rng(0).uniform(-1e3, 1e3, 500))
    assert fmt_apart(9.648090, 9.648091) == ("9.64809", "9.648091")
    assert fmt_apart(1.5, 2.5) == ("1.5", "2.5") and fmt_apart(3.0, 3.0) == ("3", "3")
