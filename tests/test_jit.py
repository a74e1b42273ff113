"""The compiled (JIT) path: same trajectories as the symbolic path, compiled once per structure."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from arftc.scenarios.builtin import BUILTIN, get_builtin
from arftc.simulate.cache import CACHE
from arftc.simulate.integrate import cache_info


@pytest.fixture(autouse=True)
def private_cache(request, tmp_path, monkeypatch):
    """An empty disk and process cache for the tests that count compilations; the agreement
    tests share the session's (a structure another test compiled is loaded, not compiled
    again: about 1.5-3 s of gcc apiece on a fresh machine)."""
    if request.node.originalname == "test_compiled_path_agrees_with_default":
        yield
        return
    monkeypatch.setenv("ARFTC_CACHE_DIR", str(tmp_path))
    CACHE.clear()
    yield
    CACHE.clear()


_FAST_JIT = ("paper-case2-v1", "paper-case1-rac-v1", "gallery-redundant-q3-v1")


@pytest.mark.parametrize(
    "sid",
    # slow: the sign sweeps (negated b: ~30 s even over 2 s, a stiff start-up; the gallery's
    # negative gain: ~7 s), the rho = 3 gallery plant (BDF, ~10 s), and the scenarios whose
    # loops repeat another's structure with other constants or faults (2-3 s each, a compile
    # apiece: CI's slow set runs them); the README test command keeps one of each kind
    [s if s in _FAST_JIT else pytest.param(s, marks=pytest.mark.slow) for s in BUILTIN],
)
def test_compiled_path_agrees_with_default(sid):
    """Horizon past the failures (32 s paper, 22 s gallery); 2 s for the slow sign sweeps."""
    sc = get_builtin(sid)
    T = 2.0 if ("negb" in sid or "negative" in sid) else 22.0 if "gallery" in sid else 32.0
    opts = replace(sc.options, t_final=T)
    a = sc.run(options=opts)
    b = sc.run(options=replace(opts, jit=True))
    assert a.status == b.status
    assert np.array_equal(a.t, b.t)
    # With BDF the compiled path's Newton Jacobian is by finite differences (the symbolic one by
    # AD): states agree to tolerance, but u* (d u*/d thetahat ~ 1e7 at rho = 3) is not compared.
    names = ("y", "x") if opts.multistep == "bdf" else ("y", "x", "u", "theta_hat", "z")
    for name in names:
        scale = 1.0 + np.max(np.abs(a[name]))
        # same tolerances, same arithmetic up to the C compiler: far inside rtol = 1e-6
        assert np.max(np.abs(a[name] - b[name])) <= 1e-6 * scale, name


@pytest.mark.slow  # four compilations (~8 s): CI's slow set
def test_second_run_does_not_recompile():
    sc = get_builtin("paper-case2-v1")
    opts = replace(sc.options, t_final=2.0, jit=True)
    before = cache_info()["jit_compiled"]
    sc.run(options=opts)
    after_first = cache_info()["jit_compiled"]
    assert after_first == before + 2  # the right-hand side and the signal function
    get_builtin("paper-case3-v1").run(options=opts)  # new structure (disturbance): compiles
    mid = cache_info()["jit_compiled"]
    assert mid == after_first + 2
    # same structure, new objects: loaded from the disk cache, not compiled
    CACHE.clear()
    get_builtin("paper-case2-v1").run(options=opts)
    assert cache_info()["jit_compiled"] == mid


@pytest.mark.slow  # forty trials and their compilations (~7 s): CI's slow set
def test_a_forty_trial_study_compiles_once_per_structure():
    """Forty distinct sets of design constants and references: one compile of the structure."""
    from arftc import Sinusoid
    from arftc.controllers.arftc import ARFTC
    from arftc.simulate.closed_loop import ClosedLoop
    from arftc.simulate.integrate import simulate

    sc = get_builtin("paper-case2-v1")
    ctrl = sc.controller
    assert isinstance(ctrl, ARFTC)
    opts = replace(sc.options, t_final=0.2, dt=0.05, jit=True)
    rng = np.random.default_rng(7)
    before = cache_info()
    finals = set()
    for _ in range(40):
        prm = replace(
            ctrl.params,
            c=tuple(rng.uniform(0.5, 15.0, 2)),
            gamma_mu=float(rng.uniform(1.0, 60.0)),
            r_psi=float(rng.uniform(0.0, 3.0)),
            sigma=replace(ctrl.params.sigma, M=float(rng.uniform(5.0, 40.0))),
            k0=float(rng.uniform(-3.0, 3.0)),
        )
        loop = ClosedLoop(
            sc.plant,
            ARFTC(ctrl.model, ctrl.rbf, prm, ctrl.stuck_basis),
            Sinusoid(float(rng.uniform(0.5, 1.5)), 0.5),
            sc.faults,
        )
        res = simulate(loop, sc.x0, opts)
        assert res.status.value == "ok"
        finals.add(round(float(res["y"][-1]), 12))
    after = cache_info()
    assert after["jit_compiled"] - before["jit_compiled"] == 2  # right-hand side + signals
    assert after["integrators_built"] - before["integrators_built"] == 1  # one chunk shape
    assert len(finals) == 40  # and every trial's constants did reach the compiled code


@pytest.mark.parametrize(
    ("ctype", "space"),
    [
        ("FGB", {"c[0]": (0.5, 20.0), "c[1]": (1.0, 30.0), "rho_hat": (0.2, 5.0), "l": (1.0, 6.0)}),
        ("PID", {"kp": (1.0, 300.0), "ki": (0.1, 100.0), "kd": (0.5, 50.0), "u_max": (50.0, 5e3)}),
        ("SMC", {"k": (1.0, 300.0), "k_s": (0.1, 50.0), "lam": (0.3, 10.0), "phi": (0.01, 1.0)}),
    ],
)
def test_a_baseline_study_compiles_once_per_structure(ctype, space):
    """Eight distinct constant sets of a baseline, given as `--set` overrides: one compile."""
    from arftc.config.files import load_scenario

    rng = np.random.default_rng(11)
    before = cache_info()
    finals = set()
    for _ in range(8):
        sets = {f"controller.{k}": float(rng.uniform(*lo_hi)) for k, lo_hi in space.items()}
        sc = load_scenario("paper-case2-v1", {"controller.type": ctype, **sets})
        res = sc.run(options=replace(sc.options, t_final=0.2, dt=0.05, jit=True))
        finals.add(round(float(res["y"][-1]), 12))
    after = cache_info()
    assert after["jit_compiled"] - before["jit_compiled"] == 2  # right-hand side + signals
    assert len(finals) == 8  # every set of constants reached the compiled code


@pytest.mark.slow  # a campaign of compiled runs (~5 s each): CI's slow set
@pytest.mark.parametrize("method", ["cvodes", "dopri5"])
def test_a_campaign_drawing_plant_coefficients_compiles_once(tmp_path, method):
    """Six draws of the named coefficients of the plant ([parameters]), of its unknown f and
    of its known F(y) (which the controller shares): one compile."""
    from pathlib import Path

    from arftc.campaign.runner import execute_run
    from arftc.campaign.spec import load_spec

    base = Path(__file__).parent.parent / "examples" / "paper_case2_parameters.toml"
    spec_file = tmp_path / "c.toml"
    spec_file.write_text(
        f"""
[campaign]
name = "coefficients"
base = "{base}"
seed = 11
runs = 6
jit = true
method = "{method}"

[set]
"simulation.t_final" = 0.2
"simulation.dt" = 0.05
"plant.F[1][1]" = "k*y"     # a coefficient of a known function: the controller's too
"parameters.k" = 1.0

[draws."parameters.a1"]
dist = "loguniform"
low = 0.4
high = 4.0

[draws."parameters.f_scale"]
dist = "loguniform"
low = 0.2
high = 5.0

[draws."parameters.k"]
dist = "uniform"
low = 0.5
high = 2.0

[variants.ARFTC]

[success]
settle = 0.1   # before t_final (else load_spec warns that no run can be judged)
"""
    )
    spec = load_spec(spec_file)
    before = cache_info()
    finals, drawn = set(), set()
    for run_id in range(spec.runs):
        for variant in ("ARFTC",):  # (RAC lifts through the same template)
            rec, res, sc = execute_run(spec, run_id, variant)
            assert rec["status"] == "ok", rec["failure_message"]
            assert sc is not None and res is not None
            assert sc.plant.parameters["a1"] == rec_params(rec)["parameters.a1"]
            k = rec_params(rec)["parameters.k"]
            assert sc.controller.model.parameters == {"k": k}  # known, and only this one
            drawn.add(sc.loop.structure_key)
            finals.add((variant, round(float(res["y"][-1]), 12)))
    after = cache_info()
    assert len(drawn) == 1  # one structure for every draw
    assert after["jit_compiled"] - before["jit_compiled"] == 2  # right-hand side + signals
    built = after["integrators_built"] - before["integrators_built"]
    assert built == (1 if method == "cvodes" else 0)  # dopri5: its own compiled integrator
    assert len(finals) == spec.runs  # and every draw's coefficients reached the compiled code


def rec_params(rec: dict) -> dict:
    import json

    return json.loads(rec["params"])


@pytest.mark.slow  # (the batched twin of the study below, ~6 s; CI's slow set)
def test_a_forty_trial_batched_study_compiles_once_per_structure():
    """Forty trials of two draws each, batched (``method = "dopri5"``): the structure's
    lane builds (4 lanes, and 1 for the last run of a batch) and the signal function,
    compiled once each, however many trials."""
    from arftc import Sinusoid
    from arftc.controllers.arftc import ARFTC
    from arftc.simulate.batch import Job, simulate_batch
    from arftc.simulate.closed_loop import ClosedLoop

    sc = get_builtin("paper-case2-v1")
    ctrl = sc.controller
    opts = replace(sc.options, t_final=0.2, dt=0.05, method="dopri5")
    rng = np.random.default_rng(8)
    before = cache_info()
    finals = set()
    for _ in range(40):
        prm = replace(ctrl.params, c=tuple(rng.uniform(0.5, 15.0, 2)), k0=rng.uniform(-3, 3))
        law = ARFTC(ctrl.model, ctrl.rbf, prm, ctrl.stuck_basis)
        jobs = [
            Job(ClosedLoop(sc.plant, law, Sinusoid(float(a), 0.5), sc.faults), sc.x0, opts)
            for a in rng.uniform(0.5, 1.5, 2)
        ]
        for res in simulate_batch(jobs):
            assert res.status.value == "ok"
            finals.add(round(float(res["y"][-1]), 12))
    after = cache_info()
    assert after["jit_compiled"] - before["jit_compiled"] == 3  # 2 lane builds + signals
    assert len(finals) == 80
