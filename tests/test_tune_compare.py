"""``arftc compare``: equal budgets, one table, every number from the studies."""

from __future__ import annotations

import json
import math

import pytest
from click.testing import CliRunner

from arftc.cli import main
from arftc.config import ScenarioError
from arftc.tune import run_tune
from arftc.tune.compare import compare_spec_from_dict, load_compare_spec, run_compare

SPEC = """
[compare]
name = "tiny"
base = "paper-case2-v1"
trials = 1
seed = 2
[set]
"simulation.t_final" = 2.0
"simulation.dt" = 0.02
"faults[0].onset" = 1.0
[train]
seed = 1
runs = 1
[test]
seed = 5
runs = 2
[test.draws."faults[0].value"]
dist = "uniform"
low = 3.0
high = 9.0
[constraints]
max_abs_u = 1e6
[controllers.ARFTC]
sign_neutral = false
[controllers.ARFTC.space."controller.c[0]"]
low = 0.5
high = 5.0
[controllers.RAC]
sign_neutral = false
[controllers.RAC.set]
"controller.type" = "RAC"
[controllers.RAC.space."controller.gamma_rho"]
low = 0.5
high = 5.0
"""


def test_bad_comparison_files_name_the_key():
    with pytest.raises(ScenarioError) as info:
        compare_spec_from_dict(
            {
                "compare": {"base": "paper-case2-v1", "trials": 0},
                "train": {"seed": 1},
                "controllers": {"A": {"space": {"controller.k0": {"low": 1.0, "high": 0.0}}}},
                "extra": {},
            },
            source="c.toml",
        )
    text = "\n".join(info.value.lines())
    assert "c.toml: extra: unknown key; did you mean" in text
    assert "c.toml: compare.trials: must be >= 1" in text  # every table's problems at once
    assert 'c.toml: controllers.A.space."controller.k0": high must be greater' in text
    with pytest.raises(ScenarioError) as info:
        compare_spec_from_dict(
            {
                "compare": {"base": "paper-case2-v1", "trials": 0},
                "train": {"seed": 1},
                "controllers": {"A": {"space": {"controller.k0": {"low": 1.0, "high": 0.0}}}},
            },
            source="c.toml",
        )
    text = "\n".join(info.value.lines())
    assert "c.toml: compare.trials" in text
    assert 'c.toml: controllers.A.space."controller.k0"' in text


def test_the_example_gives_every_controller_the_same_budget_and_draws():
    spec = load_compare_spec("examples/compare_case2.toml")
    a, r = spec.specs["ARFTC"], spec.specs["RAC"]
    assert a.trials == r.trials and a.train.runs == r.train.runs
    assert a.train.params(3) == r.train.params(3) and a.test.params(7) == r.test.params(7)
    assert a.constraints == r.constraints and a.objective == r.objective
    assert a.sign_neutral and not r.sign_neutral  # RAC is told the sign; ARFTC is not
    assert r.train.base_doc == a.train.base_doc
    assert r.doc["set"]["controller.type"] == "RAC"


@pytest.mark.slow  # two tuning studies and their held-out runs (~9 s): CI's slow set
def test_compare_writes_a_table_from_the_studies(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(SPEC)
    spec = load_compare_spec(p)
    results = run_compare(spec, tmp_path / "out", progress=False)
    table = json.loads((tmp_path / "out" / "comparison.json").read_text())
    text = (tmp_path / "out" / "comparison.md").read_text()
    for name, res in results.items():
        row = table["rows"][f"{name} (tuned)"]
        assert row["mean"] == pytest.approx(res.test["mean"], rel=1e-12)
        assert f"{res.test['mean']:.4g}" in text
        assert (tmp_path / "out" / name / "best.toml").exists()
    assert "Told the true sign" in text and "RAC" in text
    assert table["trials"] == {"ARFTC": 1, "RAC": 1} == table["budget"]
    assert "not equal" not in text
    # one study given another trial, then the comparison resumed at its budget: the table
    # says the trials that were run, and that the effort was not equal
    run_tune(spec.specs["ARFTC"].with_trials(2), tmp_path / "out" / "ARFTC", progress=False)
    run_compare(spec, tmp_path / "out", progress=False)
    table = json.loads((tmp_path / "out" / "comparison.json").read_text())
    text = (tmp_path / "out" / "comparison.md").read_text()
    assert table["trials"] == {"ARFTC": 2, "RAC": 1} and table["budget"] == {"ARFTC": 1, "RAC": 1}
    assert "tuned with ARFTC: 2, RAC: 1 trials" in text
    assert "**The effort was not equal**" in text and "`--trials 2`" in text


def test_cli_compare_bad_file_exits_2(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('[compare]\nbase = "paper-case2-v1"\n')
    r = CliRunner().invoke(main, ["compare", str(p), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "controllers" in r.output


# -- the held-out metrics table of compare (mean and CI per column, success rate) -----------


def test_mean_ci_by_hand():
    from arftc.tune.compare import mean_ci

    c = mean_ci([1.0, 2.0, 3.0, float("nan"), float("inf")])  # non-finite values left out
    assert c["n"] == 3 and c["mean"] == 2.0
    half = 4.302652729749464 / 3**0.5  # t_{0.975, 2} * s / sqrt(n), s = 1
    assert c["ci95"] == pytest.approx([2.0 - half, 2.0 + half], rel=1e-12)
    assert mean_ci([])["n"] == 0 and math.isnan(mean_ci([4.0])["ci95"][0])


def test_wilson_interval_by_hand():
    from arftc.tune.compare import wilson

    assert wilson(5, 10) == pytest.approx([0.236593, 0.763407], abs=1e-6)
    assert wilson(10, 10) == pytest.approx([0.722467, 1.0], abs=1e-6)
    assert wilson(0, 10) == pytest.approx([0.0, 0.277533], abs=1e-6)
    assert all(math.isnan(v) for v in wilson(0, 0))


def test_held_out_columns_use_the_feasible_draws_only():
    from arftc.tune.compare import held_out_columns, metrics_table

    ev = {
        "draws": 3,
        "feasible_runs": [True, False, True],
        "rms_z1_after": [0.1, 50.0, 0.3],
        "post_fault_peak": [1.0, 9.0, 3.0],
        "recovery_time": [2.0, 1.0, math.inf],
        "control_energy": [10.0, 1e9, 30.0],
        "max_abs_u": [5.0, 1e5, 7.0],
    }
    c = held_out_columns(ev)
    assert c["rms_z1_after"]["mean"] == pytest.approx(0.2) and c["rms_z1_after"]["n"] == 2
    assert c["post_fault_peak"]["mean"] == 2.0 and c["max_abs_u"]["mean"] == 6.0
    assert c["recovery_time"]["n"] == 1 and c["recovery_time"]["never"] == 1
    assert c["success"]["k"] == 2 and c["success"]["rate"] == pytest.approx(2 / 3)
    rows = {"A (tuned)": {"controller": "A", "constants": "tuned", "columns": c}}
    text = "\n".join(metrics_table({"rows": rows}))
    assert "| A | tuned | 0.2 [" in text and "(1 never)" in text and "| 2/3 [" in text


def test_conclusions_compare_with_the_first_controller():
    from arftc.tune.compare import conclusions

    def row(name, values, ok):
        from arftc.tune.compare import held_out_columns

        ev = {"draws": len(values), "feasible_runs": ok}
        for k in ("rms_z1_after", "post_fault_peak", "control_energy", "max_abs_u"):
            ev[k] = values
        ev["recovery_time"] = values
        return {"controller": name, "columns": held_out_columns(ev)}

    ref = row("ARFTC", [1.0, 1.1, 0.9, 1.0], [True] * 4)
    worse = row("no-x", [10.0, 11.0, 9.0, 10.0], [True, True, True, False])
    same = row("no-y", [0.5, 1.5, 1.0, 1.2], [True] * 4)
    out = "\n".join(conclusions({"ARFTC": ref, "no-x": worse, "no-y": same}))
    assert "Against `ARFTC`" in out
    assert "`no-x`: post-fault RMS z1 10x (higher, the 95% CIs do not overlap)" in out
    assert "success 3/4 against 4/4" in out
    assert "`no-y`: post-fault RMS z1 1.05x (the 95% CIs overlap" in out


def test_verdicts_come_from_finite_confidence_intervals_only():
    from arftc.tune.compare import conclusions, held_out_columns, lowest_mean

    def row(name, values):
        ev = {"draws": len(values), "feasible_runs": [True] * len(values)}
        for k in ("rms_z1_after", "post_fault_peak", "control_energy", "max_abs_u"):
            ev[k] = values
        ev["recovery_time"] = values
        c = held_out_columns(ev)["rms_z1_after"]
        return {"controller": name, "mean": c["mean"], "ci95": c["ci95"],
                "columns": held_out_columns(ev)}  # fmt: skip

    # one held-out draw: no interval, so no claim (a NaN bound compared False: "lies below")
    one = {"A": row("A", [0.01]), "B": row("B", [1510.0])}
    assert lowest_mean(one, 1) == [
        "",
        "Lowest held-out mean after tuning: A (0.01); "
        "not resolved: no 95% confidence interval from 1 held-out draw.",
    ]
    assert "`B`: post-fault RMS z1 1.51e+05x (not resolved: no 95% CI from 1 feasible draw)" in (
        "\n".join(conclusions(one))
    )
    # finite intervals still give both verdicts
    apart = {"A": row("A", [1.0, 1.1, 0.9]), "B": row("B", [10.0, 11.0, 9.0])}
    assert "lies below every other controller's." in lowest_mean(apart, 3)[1]
    close = {"A": row("A", [1.0, 1.5, 0.5]), "B": row("B", [1.2, 1.6, 0.8])}
    assert "intervals overlap" in lowest_mean(close, 3)[1]
    # one row without an interval among finite ones: not resolved, and named
    mixed = {"A": row("A", [1.0, 1.1, 0.9]), "B": row("B", [10.0])}
    assert lowest_mean(mixed, 3)[1].endswith("not resolved: no 95% confidence interval for B.")


def _problems(controllers, shared=None):
    """The problem lines of a comparison of ``controllers`` (and a shared ``[set]``)."""
    doc = {
        "compare": {"name": "probe", "base": "paper-case2-v1"},
        "train": {"seed": 1},
        "controllers": controllers,
        **({"set": shared} if shared else {}),
    }
    with pytest.raises(ScenarioError) as info:
        compare_spec_from_dict(doc, source="c.toml")
    return "\n".join(info.value.lines())


SPACE = {"controller.c[0]": {"low": 1.0, "high": 2.0}}


def test_a_controllers_own_set_problems_are_named_under_its_table():
    own = {"controller.type": "RACX", "controller.zz": 1}
    text = _problems({"A": {"space": SPACE}, "R": {"set": own, "space": SPACE}})
    assert "c.toml: controllers.R.set.\"controller.type\": unknown value 'RACX'" in text, text
    assert "c.toml: controllers.R.set.\"controller.zz\": unknown key 'zz'" in text, text
    assert 'c.toml: set."controller' not in text  # the file has no [set]
    # a shared value stays the shared table's, even when it breaks one controller only
    text = _problems({"R": {"set": {"controller.type": "RAC"}, "space": SPACE}},
                     shared={"controller.l": -1})  # fmt: skip
    assert 'c.toml: set."controller.l": must be >= 1, got -1' in text, text


def test_a_controller_name_that_is_not_allowed_is_named_by_its_key():
    # it joins compare.name in each study's name: that was blamed, as 'probe-a/b'
    assert _problems({"a/b": {"space": SPACE}}) == (
        "c.toml: controllers.\"a/b\": 'a/b' is not allowed: use letters, digits, '.', '_' and '-'"
    )
