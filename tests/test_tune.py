"""``arftc tune``: the tuning file, the scored runs, the study, its outputs and its resume."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
import typing
from contextlib import closing
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from arftc.cli import main
from arftc.config import ScenarioError, load_scenario
from arftc.tune import evaluate_run, load_tune_spec, run_tune, tune_spec_from_dict
from arftc.tune import study as study_mod
from arftc.tune.objective import RunScore
from arftc.tune.spec import StudyHead

TINY = """
[tune]
name = "tiny"
base = "paper-case2-v1"
trials = {trials}
seed = 3
sign_neutral = {sign}
[set]
"simulation.t_final" = 2.0
"simulation.dt" = 0.02
"faults[0].onset" = 1.0
[space."controller.c[0]"]
low = 0.5
high = 5.0
log = true
[space."controller.gamma_mu"]
low = 1.0
high = 60.0
[train]
seed = 1
runs = {runs}
{draws}
[test]
seed = 2
runs = 2
[constraints]
max_abs_u = 1e6
"""
DRAW = '[train.draws."faults[0].value"]\ndist = "uniform"\nlow = 3.0\nhigh = 9.0\n'


def _write(tmp_path: Path, trials: int = 2, runs: int = 1, draws: str = "", sign: bool = False):
    p = tmp_path / "tune.toml"
    p.write_text(
        TINY.format(trials=trials, runs=runs, draws=draws, sign="true" if sign else "false")
    )
    return p


def _doc(**tables):
    doc = {
        "tune": {"name": "t", "base": "paper-case2-v1"},
        "space": {"controller.k0": {"low": -1.0, "high": 1.0}},
        "train": {"seed": 1, "runs": 2},
    }
    doc.update(tables)
    return doc


@pytest.mark.parametrize(
    ("change", "path"),
    [
        ({"space": {"controller.k0": {"low": 2.0, "high": 1.0}}}, 'space."controller.k0"'),
        ({"space": {"controller.k0": {"low": -1.0}}}, 'space."controller.k0"'),
        ({"space": {"controller.nonsense": {"low": 0.0, "high": 1.0}}}, 'space."controller.non'),
        (
            {"space": {"controller.c[0]": {"low": -1, "high": 1, "log": True}}},
            'space."controller.c',
        ),
        ({"space": {"controller.c[0]": {"low": 0.0, "high": 1.0}}}, 'space."controller.c[0]".low'),
        (
            {"space": {"controller.c[0]": {"low": 1.0, "high": 3.0}}}
            | {"set": {"controller.d": -1}},
            'set."controller.d"',
        ),
        ({"test": {"seed": 1, "runs": 3}}, "test.seed"),
        ({"objective": {"metric": "nope"}}, "objective.metric"),
        ({"tune": {"name": "t", "base": "no-such-scenario"}}, "tune.base"),
        ({"train": {"seed": 1, "runs": 0}}, "train.runs"),
        ({"space": {}}, "space"),
        # were internal errors (exit 3) or refused only after the trials
        ({"space": {"controller.c": {"values": [[1.0, 12.0]]}}}, 'space."controller.c"'),
        ({"space": {"controller.k0": {"values": [1.0, "a"]}}}, 'space."controller.k0".values[1]'),
        ({"space": {"controller.k0": {"low": -1e308, "high": 1e308}}}, 'space."controller.k0"'),
    ],
)
def test_bad_tuning_files_name_the_key(change, path):
    with pytest.raises(ScenarioError) as info:
        tune_spec_from_dict(_doc(**change), source="t.toml")
    text = "\n".join(info.value.lines())
    assert f"t.toml: {path}" in text, text


def test_the_best_scenario_of_a_study_that_draws_is_its_training_run_0(tmp_path):
    """best.toml held the base's values of the drawn keys: a scenario no trial ran (with the
    base's onset past a short horizon, a fault-free one, and a warning saying so)."""
    from arftc.metrics import fault_metrics

    spec = load_tune_spec(_write(tmp_path, trials=1, runs=2, draws=DRAW))
    res = run_tune(spec, tmp_path / "out", progress=False, evaluate=False)
    sc = load_scenario(str(tmp_path / "out" / "best.toml"))
    drawn = spec.train.params(0)["faults[0].value"]
    assert sc.faults.faults[0].value == drawn != spec.train.params(1)["faults[0].value"]
    run0 = evaluate_run(
        spec.train, 0, res.best, objective=spec.objective, constraints=spec.constraints
    )
    result = sc.run()
    fm = fault_metrics(result.t, result.z1, result["u"], sc.faults.first_onset)
    assert fm.rms_z1_after == pytest.approx(run0.score, rel=1e-9, abs=0)
    assert f"#   faults[0].value = {drawn!r}" in (tmp_path / "out" / "best.toml").read_text()


def test_a_key_both_searched_and_drawn_is_refused():
    """The trial's value replaced the drawn one: every run of a trial was the same run, and
    the held-out table compared the tuned constants on collapsed draws with the base's."""
    onset = {"dist": "uniform", "low": 0.5, "high": 1.0}
    doc = _doc(
        space={
            "faults[0].onset": {"low": 1.2, "high": 1.9},
            "controller.k0": {"low": -1, "high": 1},
        },
        train={"seed": 1, "runs": 2, "draws": {"faults[0].onset": onset}},
        test={"seed": 2, "runs": 2, "draws": {"faults[0]": {"dist": "choice", "values": [1]}}},
    )
    with pytest.raises(ScenarioError) as info:
        tune_spec_from_dict(doc, source="t.toml")
    assert info.value.lines() == [
        't.toml: space."faults[0].onset": is also drawn, in train.draws."faults[0].onset": '
        "search it or draw it",
        't.toml: space."faults[0].onset": is also drawn, in test.draws."faults[0]": '
        "search it or draw it",
    ]


def test_a_long_name_and_a_large_seed_are_accepted_to_the_end():
    """A 64-character name was refused as 'campaign.name' (its draw sets' names are longer);
    a seed >= 2**32 passed validation and then failed in Optuna's sampler (exit 3)."""
    spec = tune_spec_from_dict(
        _doc(tune={"name": "a" * 64, "base": "paper-case2-v1", "seed": 2**40}), source="t.toml"
    )
    assert len(spec.train.name) <= 64 and spec.train.name.endswith("-train")
    assert study_mod._sampler(spec, 3) is not None


@pytest.mark.parametrize(
    "kind", typing.get_args(StudyHead.model_fields["sampler"].annotation), ids=str
)
def test_every_sampler_a_file_may_name_samples_in_the_default_install(kind):
    """`sampler = "cmaes"` passed validation, then the study died at its second trial
    (exit 3): Optuna's CMA-ES needs the cmaes package, now a dependency."""
    import optuna

    spec = tune_spec_from_dict(_doc(tune={"base": "paper-case2-v1", "sampler": kind}), source="t")
    study = optuna.create_study(sampler=study_mod._sampler(spec, 0))
    study.optimize(lambda tr: (tr.suggest_float("a", 0, 1) - 0.3) ** 2, n_trials=4)
    assert len(study.trials) == 4 and all(t.value is not None for t in study.trials)


def test_spec_builds_train_and_test_campaigns(tmp_path):
    spec = load_tune_spec(_write(tmp_path, runs=3, draws=DRAW))
    assert spec.train.runs == 3 and spec.test.runs == 2
    assert spec.train.seed == 1 and spec.test.seed == 2
    # the held-out set reuses the training distributions, with its own seed
    assert [d.key for d in spec.test.draws] == ["faults[0].value"]
    assert spec.train.params(0) != spec.test.params(0)
    assert spec.with_trials(7).trials == 7 and spec.with_trials(7).digest() == spec.digest()


def test_a_run_scores_its_metric_and_the_penalty_when_it_breaks_the_budget(tmp_path):
    spec = load_tune_spec(_write(tmp_path))
    kw = {"objective": spec.objective, "constraints": spec.constraints}
    ok = evaluate_run(spec.train, 0, {"controller.c[0]": 2.0}, **kw)
    assert ok.feasible and ok.status == "ok" and ok.score == ok.metric > 0
    tight = {**spec.constraints, "max_abs_u": 0.5 * ok.max_abs_u, "penalty": 77.0}
    over = evaluate_run(
        spec.train, 0, {"controller.c[0]": 2.0}, objective=spec.objective, constraints=tight
    )
    # graded: log10(max|u| / budget) = log10(2) over the budget, the horizon completed
    assert not over.feasible and over.metric == ok.metric
    assert over.score == pytest.approx(77.0 * (1 + math.log10(2.0)), rel=1e-12)
    far = evaluate_run(
        spec.train,
        0,
        {"controller.c[0]": 2.0},
        objective=spec.objective,
        constraints={**tight, "max_abs_u": 1e-3 * ok.max_abs_u},
    )
    assert far.score == 2 * 77.0  # violation capped at 1
    bad = evaluate_run(spec.train, 0, {"controller.c[0]": -1.0}, **kw)  # refused by the model
    assert bad.status == "error" and bad.score == 2 * spec.constraints["penalty"]
    assert "controller" in bad.message
    weighted = evaluate_run(
        spec.train,
        0,
        {"controller.c[0]": 2.0},
        objective={**spec.objective, "control_weight": 0.5},
        constraints=spec.constraints,
    )
    assert weighted.score == pytest.approx(ok.metric + 0.5 * ok.control_energy, rel=1e-12)


def test_sign_neutral_runs_each_draw_with_minus_b_and_keeps_the_worse(tmp_path):
    spec = load_tune_spec(_write(tmp_path, sign=True))
    score, runs = study_mod.draw_scores(spec, "train", {}, 0)
    assert [r.sign for r in runs] == [1, -1]
    assert runs[0].metric != runs[1].metric
    assert score == max(r.score for r in runs)


def test_held_out_statistics(monkeypatch, tmp_path):
    spec = load_tune_spec(_write(tmp_path))
    vals = {0: 1.0, 1: 3.0}

    def fake(spec_, which, overrides, i):
        r = RunScore(i, 1, "ok", vals[i], vals[i], 0.0, 2.0 * i, True, 0.0)
        return vals[i], [r]

    monkeypatch.setattr(study_mod, "draw_scores", fake)
    ev = study_mod.evaluate_constants(spec, {"controller.k0": 0.0})
    assert ev["mean"] == 2.0 and ev["worst"] == 3.0 and ev["draws"] == 2
    half = 12.706204736174707 * math.sqrt(2.0) / math.sqrt(2)  # t_{0.975, 1} * s / sqrt(n)
    assert ev["ci95"] == pytest.approx([2.0 - half, 2.0 + half], rel=1e-9)
    assert ev["max_abs_u"] == [0.0, 2.0]


def test_study_writes_a_best_scenario_that_reruns_exactly(tmp_path):
    spec = load_tune_spec(_write(tmp_path, trials=2, runs=1))
    res = run_tune(spec, tmp_path / "out", progress=False, evaluate=True)
    out = tmp_path / "out"
    for name in ("study.sqlite", "best.toml", "best.json", "trials.csv", "summary.md"):
        assert (out / name).exists(), name
    assert res.counts["complete"] == 2
    assert set(res.best) == {"controller.c[0]", "controller.gamma_mu"}
    info = json.loads((out / "best.json").read_text())
    assert info["trial"] == res.trial and info["best"] == res.best
    # the file validates and reruns the best trial's training run (no draws: the base + [set])
    r = CliRunner().invoke(main, ["validate", str(out / "best.toml")])
    assert r.exit_code == 0, r.output
    sc = load_scenario(str(out / "best.toml"))
    assert sc.controller.params.c[0] == res.best["controller.c[0]"]
    rerun = evaluate_run(
        spec.train, 0, res.best, objective=spec.objective, constraints=spec.constraints
    )
    assert rerun.score == pytest.approx(res.value, rel=1e-9, abs=0)
    from arftc.metrics import fault_metrics

    result = sc.run()
    fm = fault_metrics(result.t, result.z1, result["u"], sc.faults.first_onset)
    assert fm.rms_z1_after == pytest.approx(res.value, rel=1e-9, abs=0)
    # the summary states the study's own numbers
    text = (out / "summary.md").read_text()
    assert f"{res.value:.4g}" in text and f"{res.test['mean']:.4g}" in text
    # rerunning with the same budget does no new trial; a larger budget adds exactly the rest
    again = run_tune(spec.with_trials(3), out, progress=False, evaluate=False)
    assert again.counts["complete"] == 3


def test_a_store_of_another_study_is_refused(tmp_path):
    spec = load_tune_spec(_write(tmp_path, trials=1))
    run_tune(spec, tmp_path / "out", progress=False, evaluate=False)
    other = load_tune_spec(_write(tmp_path, trials=1), sets={"simulation.t_final": 1.5})
    with pytest.raises(study_mod.TuneError, match="another tuning file"):
        run_tune(other, tmp_path / "out", progress=False, evaluate=False)


def test_cli_tune_bad_file_exits_2(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('[tune]\nbase = "paper-case2-v1"\n[train]\nseed = 1\n')
    r = CliRunner().invoke(main, ["tune", str(p), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2
    assert "space" in r.output
    assert not (tmp_path / "o").exists()  # refused before anything is created


def _trial_states(out: Path) -> dict[str, int]:
    try:
        with closing(sqlite3.connect(out / "study.sqlite", timeout=5)) as con:
            q = "select state, count(*) from trials group by state"
            return dict(con.execute(q).fetchall())
    except sqlite3.Error:
        return {}


@pytest.mark.slow  # 10-20 s: two spawned workers, a Ctrl-C, a resume
def test_ctrl_c_stops_a_study_with_workers_at_once(tmp_path):
    """The workers ignore SIGINT and the pool's shutdown waited for them: after Ctrl-C they
    ran the study's whole budget (hours for the example) before the command exited."""
    spec_file = _write(tmp_path, trials=20, runs=1)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "arftc.cli", "tune", str(spec_file), "--out", str(out)]
    cmd += ["--no-progress", "--no-test", "--workers", "2"]
    proc = subprocess.Popen(  # its own process group, as a terminal's job; Ctrl-C is SIGINT
        cmd, start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL)
    )
    deadline = time.time() + 300
    while time.time() < deadline and not _trial_states(out).get("COMPLETE"):
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)
    t0 = time.time()
    assert proc.wait(timeout=60) == 130
    assert time.time() - t0 < 10.0
    states = _trial_states(out)
    assert states.get("COMPLETE", 0) + states.get("PRUNED", 0) < 20, states
    r = subprocess.run([*cmd[:-2], "--trials", "4"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr  # resumed: the trials that were running given back
    assert _trial_states(out).get("RUNNING", 0) == 0 and (out / "best.toml").exists()


@pytest.mark.slow
def test_a_killed_study_resumes_to_its_exact_budget(tmp_path):
    # enough trials that the study is still running when the first one is seen complete
    spec_file = _write(tmp_path, trials=20, runs=2, draws=DRAW)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "arftc.cli", "tune", str(spec_file), "--out", str(out)]
    cmd += ["--no-progress", "--no-test"]
    proc = subprocess.Popen(cmd, start_new_session=True)
    deadline = time.time() + 300
    done = 0
    while time.time() < deadline and done < 1:
        time.sleep(0.1)
        if (out / "study.sqlite").exists():
            try:
                with sqlite3.connect(out / "study.sqlite", timeout=5) as con:
                    done = con.execute(
                        "select count(*) from trials where state = 'COMPLETE'"
                    ).fetchone()[0]
            except sqlite3.Error:
                done = 0
    assert done >= 1, "no trial finished before the deadline"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / "best.toml").exists()  # killed before the end: no final file
    assert not (out / "summary.md").exists()
    assert not list(out.glob(".*.part-*"))  # no temporary file left by a finished write
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    with sqlite3.connect(out / "study.sqlite") as con:
        states = dict(con.execute("select state, count(*) from trials group by state").fetchall())
    assert states.get("COMPLETE", 0) + states.get("PRUNED", 0) == 20
    assert states.get("RUNNING", 0) == 0
    sc = load_scenario(str(out / "best.toml"))
    assert np.isfinite(sc.controller.params.c[0])


def test_cli_tune_unwritable_out_exits_2_before_any_trial(tmp_path):
    spec = _write(tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("")
    r = CliRunner().invoke(main, ["tune", str(spec), "--out", str(blocker / "sub")])
    assert r.exit_code == 2 and "--out" in r.output


def test_cli_tune_refuses_a_dask_address_before_making_out(tmp_path):
    pytest.importorskip("distributed")
    spec = _write(tmp_path)
    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["tune", str(spec), "--out", str(out), "--dask", "foo bar"])
    why = "error: --dask: 'foo bar' is not a scheduler address (missing port number)"
    assert r.exit_code == 2 and why in r.output and not out.exists(), r.output


def test_trials_run_on_a_dask_cluster_to_the_exact_budget(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = load_tune_spec(_write(tmp_path, trials=3))
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0"
    ) as cluster:
        res = run_tune(
            spec, tmp_path / "out", progress=False, evaluate=False, dask=cluster.scheduler_address
        )
    assert res.counts["complete"] + res.counts["pruned"] == 3
    assert res.counts["running"] == 0
    assert (tmp_path / "out" / "best.toml").exists()


PARAMETERISED = Path(__file__).parent.parent / "examples" / "paper_case2_parameters.toml"


def test_plant_coefficients_in_the_space_and_the_draws(tmp_path):
    """``parameters.*`` key paths work in [space] and in the train/test draws."""
    from arftc.tune.objective import trial_spec

    doc = _doc(
        tune={"name": "t", "base": str(PARAMETERISED)},
        set={"simulation.t_final": 2.0, "faults[0].onset": 1.0},
        space={"controller.k0": {"low": -1.0, "high": 1.0}, "parameters.a1": {"values": [0.5, 2]}},
        train={
            "seed": 1,
            "runs": 2,
            "draws": {"parameters.f_scale": {"dist": "loguniform", "low": 0.5, "high": 1.5}},
        },
    )
    spec = tune_spec_from_dict(doc, source="t.toml")
    drawn = [spec.train.params(i)["parameters.f_scale"] for i in range(2)]
    assert all(0.5 <= v <= 1.5 for v in drawn) and drawn[0] != drawn[1]
    trial = trial_spec(spec.train, {"controller.k0": 0.3, "parameters.a1": 2.0})
    sc = trial.scenario(1, "trial")
    assert sc.plant.parameters["a1"] == 2.0 and sc.plant.parameters["f_scale"] == drawn[1]
    over = {"controller.k0": 0.3, "parameters.a1": 2.0}
    score = evaluate_run(
        spec.train, 1, over, objective=spec.objective, constraints=spec.constraints
    )
    assert score.status == "ok" and np.isfinite(score.score)
    bad = dict(doc, space={"parameters.sin": {"low": 0.5, "high": 2.0}})
    with pytest.raises(ScenarioError) as info:
        tune_spec_from_dict(bad, source="t.toml")
    assert "function of the expression grammar" in "\n".join(info.value.lines())


def test_cli_tune_prints_n_a_for_the_interval_of_one_held_out_draw(tmp_path):
    spec = _write(tmp_path, trials=1)
    spec.write_text(
        spec.read_text().replace("[test]\nseed = 2\nruns = 2", "[test]\nseed = 2\nruns = 1")
    )
    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["tune", str(spec), "--out", str(out), "--no-progress"])
    assert r.exit_code == 0, r.output
    assert "held out (1 draws): mean " in r.output and "[95% CI n/a, n/a]" in r.output, r.output
    assert "nan" not in r.output and "| [n/a, n/a] |" in (out / "summary.md").read_text()


def test_a_damaged_study_store_exits_2_naming_it(tmp_path):
    spec = _write(tmp_path, trials=1)
    out = tmp_path / "out"
    cmd = ["tune", str(spec), "--out", str(out), "--no-progress", "--no-test"]
    assert CliRunner().invoke(main, cmd).exit_code == 0
    with sqlite3.connect(out / "study.sqlite") as con:  # a study attribute that is not JSON
        con.execute("UPDATE study_user_attributes SET value_json = '{'")
    r = CliRunner().invoke(main, cmd)
    assert r.exit_code == 2 and "study.sqlite: not a readable tuning store" in r.output, r.output
    (out / "study.sqlite").write_text("not a database\n")
    r = CliRunner().invoke(main, cmd)
    assert r.exit_code == 2 and "study.sqlite: not a readable tuning store" in r.output, r.output


def test_a_study_interrupted_while_its_store_is_created_leaves_no_store(tmp_path, monkeypatch):
    from optuna.storages._rdb.models import BaseModel

    def interrupted(engine, **kw):  # Ctrl-C once Optuna has made its first table
        BaseModel.metadata.tables["studies"].create(engine)
        raise KeyboardInterrupt

    spec = load_tune_spec(_write(tmp_path, trials=1))
    out = tmp_path / "out"
    monkeypatch.setattr(BaseModel.metadata, "create_all", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_tune(spec, out, progress=False, evaluate=False)
    assert not [p.name for p in out.iterdir() if "study" in p.name]  # nor temporary, journal
    monkeypatch.undo()
    assert run_tune(spec, out, progress=False, evaluate=False).counts["complete"] == 1


def test_a_store_with_part_of_the_schema_and_no_row_is_made_again(tmp_path):
    """What a study interrupted while Optuna made its schema left when stores were created
    in place: some of its tables and no row. It holds no work; with a row, it is refused."""
    spec = _write(tmp_path, trials=1)
    out = tmp_path / "out"
    out.mkdir()
    cmd = ["tune", str(spec), "--out", str(out), "--no-progress", "--no-test"]
    studies = "CREATE TABLE studies (study_id INTEGER PRIMARY KEY, study_name VARCHAR(512));"
    with closing(sqlite3.connect(out / "study.sqlite")) as con, con:
        con.executescript(studies)
    r = CliRunner().invoke(main, cmd)
    assert r.exit_code == 0, r.output
    with closing(sqlite3.connect(out / "study.sqlite")) as con:
        assert con.execute("SELECT COUNT(*) FROM trials").fetchone()[0] == 1
    (out / "study.sqlite").unlink()
    with closing(sqlite3.connect(out / "study.sqlite")) as con, con:
        con.executescript(studies + "INSERT INTO studies VALUES (1, 'tiny');")
    r = CliRunner().invoke(main, cmd)
    assert r.exit_code == 2 and "not a readable tuning store (missing table(s) " in r.output


# ---------------------------------------------------------------------------------------------
# A store that opens but holds damaged rows: refused by name (exit 2), before any trial
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tuned_store(tmp_path_factory) -> tuple[list[str], Path]:
    """A finished two-trial study: (the CLI arguments after ``--out``, its directory)."""
    d = tmp_path_factory.mktemp("store")
    out = d / "out"
    args = [str(_write(d, trials=2)), "--no-progress", "--no-test"]
    r = CliRunner().invoke(main, ["tune", *args[:1], "--out", str(out), *args[1:]])
    assert r.exit_code == 0, r.output
    return args, out


T1 = "(SELECT trial_id FROM trials WHERE number = 1)"  # the second trial's row id
C0 = f"trial_id = {T1} AND param_name = 'controller.c[0]'"
FEASIBLE = "UPDATE trial_user_attributes SET value_json = '{v}' " + (
    f"WHERE key = 'feasible' AND trial_id = {T1}"
)
DAMAGES = {
    # what used to end in an internal error (exit 3) on resuming or reporting
    "attribute not JSON": (FEASIBLE.format(v="{"), "Expecting property name"),
    "distribution of the wrong shape": (
        f"UPDATE trial_params SET distribution_json = '[1]' WHERE {C0}",
        "list indices",
    ),
    "distribution unknown": (
        f"""UPDATE trial_params SET distribution_json = '{{"name": "No", "attributes": {{}}}}'
        WHERE {C0}""",
        "Unknown distribution class: No",
    ),
    "value NULL": (
        f"UPDATE trial_values SET value = NULL WHERE trial_id = {T1}",
        "a row Optuna cannot decode: AssertionError",
    ),
    "value text": (
        f"UPDATE trial_values SET value = 'abc' WHERE trial_id = {T1}",
        "trial 1: value ['abc'] is not one finite number",
    ),
    "value missing": (
        f"DELETE FROM trial_values WHERE trial_id = {T1}",
        "trial 1: value None is not one finite number",
    ),
    "two values": (
        "INSERT INTO trial_values (trial_id, objective, value, value_type) "
        f"VALUES ({T1}, 1, 1.0, 'FINITE')",
        "trial 1: value [",
    ),
    "value type unknown": (
        f"UPDATE trial_values SET value_type = 'WEIRD' WHERE trial_id = {T1}",
        "'WEIRD' is not among the defined enum values",
    ),
    "state unknown": (
        f"UPDATE trials SET state = 'WEIRD' WHERE trial_id = {T1}",
        "'WEIRD' is not among the defined enum values",
    ),
    "number repeated": (
        f"UPDATE trials SET number = 0 WHERE trial_id = {T1}",
        "trial numbers [0, 0] are not 0, 1, 2, ...",
    ),
    "datetime": (
        f"UPDATE trials SET datetime_start = 'x' WHERE trial_id = {T1}",
        "Invalid isoformat string",
    ),
    "intermediate value type": (
        "UPDATE trial_intermediate_values SET intermediate_value_type = 'WEIRD'",
        "'WEIRD' is not among the defined enum values",
    ),
    "direction unknown": (
        "UPDATE study_directions SET direction = 'SIDEWAYS'",
        "'SIDEWAYS' is not among",
    ),
    "attribute too deep": (
        FEASIBLE.format(v="[" * 100_000 + "]" * 100_000),
        "maximum recursion depth exceeded",
    ),
    # what used to be read as if it were right (exit 0, wrong outputs)
    "feasible a string": (
        FEASIBLE.format(v='"yes"'),
        "trial 1: user attribute 'feasible' = 'yes' is not true or false",
    ),
    "feasible a list": (
        FEASIBLE.format(v="[1]"),
        "trial 1: user attribute 'feasible' = [1] is not true or false",
    ),
    "parameter outside [space]": (
        f"UPDATE trial_params SET param_value = 99 WHERE {C0}",
        "trial 1: parameter 'controller.c[0]' = 99.0 is outside [space]",
    ),
    "parameter of another distribution": (
        f"""UPDATE trial_params SET distribution_json = '{{"name": "FloatDistribution",
        "attributes": {{"step": null, "low": 0.1, "high": 200.0, "log": false}}}}' WHERE {C0}""",
        "trial 1: parameter 'controller.c[0]' has the distribution FloatDistribution(",
    ),
    "parameter missing": (f"DELETE FROM trial_params WHERE {C0}", "trial 1: no parameter"),
    "value infinite": (
        f"UPDATE trial_values SET value = NULL, value_type = 'INF_NEG' WHERE trial_id = {T1}",
        "trial 1: value [-inf] is not one finite number",
    ),
    "direction maximize": (
        "UPDATE study_directions SET direction = 'MAXIMIZE'",
        "the study's direction is maximize, not minimize",
    ),
    "digest a number": (
        "UPDATE study_user_attributes SET value_json = '3' WHERE key = 'digest'",
        "study attribute 'digest' = 3 is not a string",
    ),
    "digest missing": (
        "DELETE FROM study_user_attributes WHERE key = 'digest'",
        "2 trial(s) but no study attribute 'digest'",
    ),
    "table dropped": ("DROP TABLE trial_values", "missing table(s) trial_values"),
}


@pytest.mark.parametrize("damage", list(DAMAGES))
def test_a_store_with_damaged_rows_exits_2_naming_it_and_the_problem(tuned_store, tmp_path, damage):
    args, made = tuned_store
    out = tmp_path / "out"
    shutil.copytree(made, out)
    sql, why = DAMAGES[damage]
    with closing(sqlite3.connect(out / "study.sqlite")) as con, con:
        con.executescript(sql)
    before = (out / "study.sqlite").read_bytes()
    r = CliRunner().invoke(main, ["tune", args[0], "--out", str(out), *args[1:]])
    lines = r.output.strip().splitlines()
    assert r.exit_code == 2 and len(lines) == 1, r.output
    assert lines[0].startswith(f"error: {out / 'study.sqlite'}: not a readable tuning store (")
    assert why in lines[0], lines[0]
    assert (out / "study.sqlite").read_bytes() == before  # refused before anything is written


def test_an_undamaged_copy_of_the_store_resumes(tuned_store, tmp_path):
    """The damage tests' control: their copy of the store is read and reported as it is."""
    args, made = tuned_store
    out = tmp_path / "out"
    shutil.copytree(made, out)
    r = CliRunner().invoke(main, ["tune", args[0], "--out", str(out), *args[1:]])
    assert r.exit_code == 0, r.output
    assert (out / "best.toml").read_text() == (made / "best.toml").read_text()
