"""Campaigns: spec validation, seeded draws, store, pool/Dask determinism, resume, faults."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import socket
import sqlite3
import subprocess
import sys
import time
import warnings
from contextlib import closing
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from click.testing import CliRunner
from scipy.stats import truncnorm

from arftc import HorizonWarning
from arftc.campaign.draws import Distribution, Draw, draw_run, run_seed
from arftc.campaign.runner import run_campaign
from arftc.campaign.spec import CampaignError, load_spec
from arftc.campaign.store import Store
from arftc.campaign.summary import quantiles, summarize, wilson
from arftc.cli import main
from arftc.config import ScenarioError

RUNS = 4

#: Case 2 family on a short horizon: the stuck failure at a drawn time in [5, 10], t_final 12.
SPEC = """
[campaign]
name = "t-case2"
base = "paper-case2-v1"
seed = 1234
runs = {runs}
chunk_size = {chunk}

[set]
"simulation.t_final" = 12.0

[draws."faults[0].onset"]
dist = "uniform"
low = 5.0
high = 10.0

[draws."faults[0].value"]
dist = "truncnormal"
mean = 6.0
std = 1.5
low = 3.0
high = 9.0

[draws."plant.b[0][1]"]
expr = "s*m"
vars = {{ s = {{ dist = "choice", values = [1] }}, m = {{ dist = "uniform", low = 0.2, high = 0.4 }} }}

{variants}
{extra}
"""

TWO_VARIANTS = """
[variants.ARFTC]

[variants.RAC]
"controller.type" = "RAC"
"""


def write_spec(
    path: Path, *, runs: int = RUNS, chunk: int = 1, variants: str = TWO_VARIANTS, extra: str = ""
) -> Path:
    path.write_text(SPEC.format(runs=runs, chunk=chunk, variants=variants, extra=extra))
    return path


def table(out: Path, *, skip: tuple[str, ...] = ("wall_time", "attempts")) -> list[tuple]:
    """Every stored row (runs, then trajectories) without wall times and attempt counts."""
    con = sqlite3.connect(out / "campaign.sqlite")
    try:
        cols = [r[1] for r in con.execute("PRAGMA table_info(runs)") if r[1] not in skip]
        runs = con.execute(
            f"SELECT {', '.join(cols)} FROM runs ORDER BY run_id, variant"
        ).fetchall()
        traj = con.execute("SELECT * FROM trajectories ORDER BY run_id, variant").fetchall()
    finally:
        con.close()
    return runs + traj


def count(out: Path) -> int:
    p = out / "campaign.sqlite"
    if not p.exists():
        return 0
    try:
        con = sqlite3.connect(p, timeout=1.0)
        try:
            return con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        finally:
            con.close()
    except sqlite3.OperationalError:
        return 0


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie waiting for a reaper does not count)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[Path, Path]:
    """An uninterrupted campaign on the local pool with 2 workers: (spec file, directory)."""
    d = tmp_path_factory.mktemp("reference")
    spec = write_spec(d / "spec.toml")
    out = d / "out"
    rep = run_campaign(load_spec(spec), out, workers=2, progress=False)
    assert rep.done_now == 2 * RUNS
    return spec, out


# ---------------------------------------------------------------------------------------------
# Spec validation
# ---------------------------------------------------------------------------------------------


def _problems(tmp_path: Path, text: str) -> list[tuple[str, str]]:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_spec(p)
    return info.value.problems


_CASE2 = '[campaign]\nbase = "paper-case2-v1"\nseed = 1\n'
"""The head of a campaign over Case 2."""


def _warns_then_not(path: Path, tail: str, bad: str, good: str, warning: type, match: str):
    """load_spec of a Case 2 campaign ending in ``tail`` warns with ``bad`` and not with ``good``."""
    text = _CASE2 + tail
    path.write_text(text.format(bad))
    with pytest.warns(warning, match=match):
        load_spec(path)
    path.write_text(text.format(good))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_spec(path)


def test_a_horizon_that_ends_before_success_is_judged_warns(tmp_path):
    tail = '[set]\n"simulation.t_final" = {}\n'  # 40 s: after the fault (30 s) and settle
    why = r"success.settle = 5 s is not before the runs' t_final = 2 s"
    _warns_then_not(tmp_path / "short.toml", tail, "2.0", "40.0", UserWarning, why)


def test_a_recovery_window_that_covers_what_settle_leaves_warns(tmp_path):
    # fault at 1 s, settle 5 s, recovery 10 s: t_final 8 leaves nothing judged, 12 leaves 11-12
    tail = '[success]\nrecovery = 10.0\n[set]\n"faults[0].onset" = 1.0\n"simulation.t_final" = {}\n'
    why = (
        r"success: in run 0 \(default\), t >= success.settle = 5 s up to t_final = 8 s lies "
        r"inside \[onset, onset \+ success.recovery\) = \[1, 11\) s: nothing is left to judge"
    )
    _warns_then_not(tmp_path / "covered.toml", tail, "8.0", "12.0", HorizonWarning, why)


def test_ok_runs_with_nothing_to_judge_are_counted_in_the_summary(tmp_path):
    spec = tmp_path / "c.toml"
    spec.write_text(
        _CASE2
        + "runs = 2\ntrajectories = false\n[success]\nrecovery = 10.0\n[set]\n"
        + '"faults[0].onset" = 1.0\n"simulation.t_final" = 8.0\n'
    )
    with pytest.warns(HorizonWarning, match="nothing is left to judge"):
        sp = load_spec(spec)
    run_campaign(sp, tmp_path / "out", workers=1, progress=False)
    summ = summarize(tmp_path / "out", plots=False)
    (v,) = summ.variants.values()
    assert v.statuses == {"ok": 2} and v.successes == 0 and v.unjudged == 2
    assert (
        "Not judged: 2 of the 2 ok runs of default had no output time in the success window"
        in summ.table()
    )
    assert "Not judged: 2 of the 2 ok runs" in (tmp_path / "out" / "summary.md").read_text()


def test_a_bad_override_does_not_knock_on_to_later_layers(tmp_path):
    # [set] switches to RAC and misspells a key; the variant's l is RAC's: only cc is wrong
    probs = _problems(
        tmp_path,
        _CASE2
        + """[set]
"controller.type" = "RAC"
"controller.cc" = 1.0
[variants.slow]
"controller.l" = 2.0
""",
    )
    assert [p for p, _ in probs] == ['set."controller.cc"'], probs
    assert "did you mean 'c'" in probs[0][1]


def test_every_layers_problems_at_once_each_named_by_the_key_that_set_it(tmp_path):
    """A key path refused in [set] does not hide the values refused elsewhere; a refused
    value is named by the campaign's key that set it last, the rest of its path kept."""
    probs = _problems(
        tmp_path,
        _CASE2
        + """[set]
"controller.cc" = 1.0
"controller.d" = -3.0
"controller.sigma" = { M = -1.0 }
[draws."faults[0].onset"]
dist = "uniform"
low = -5.0
high = -1.0
[variants.A]
"controller.c" = -1.0
[variants.B]
"controller.d" = -2.0
""",
    )
    lines = [f"{p}: {r}" for p, r in probs]
    assert [p for p, _ in probs][0] == 'set."controller.cc"', lines  # (the layers' first)
    assert 'variants.A."controller.c": must be > 0, got -1 (run 0, A)' in lines, lines
    assert 'set."controller.d": must be > 0, got -3 (run 0, A)' in lines, lines
    assert 'variants.B."controller.d": must be > 0, got -2 (run 0, B)' in lines, lines
    assert any(p == 'set."controller.sigma".M' for p, _ in probs), lines
    assert any(p == 'draws."faults[0].onset"' and "must be >= 0" in r for p, r in probs), lines
    assert not any(p.startswith(("controller", "faults")) for p, _ in probs), lines


def test_a_missing_file_and_an_unknown_variant_are_refused_by_name(tmp_path):
    with pytest.raises(ScenarioError) as info:
        load_spec(tmp_path / "missing.toml", probe=False)
    assert info.value.lines() == [f"{tmp_path / 'missing.toml'}: no such campaign file"]
    spec = load_spec(write_spec(tmp_path / "c.toml"), probe=False)
    with pytest.raises(CampaignError, match=r"no variant 'fast'; have ARFTC, RAC"):
        spec.scenario_doc(0, "fast")


def test_spec_refuses_unknown_keys_and_wrong_types(tmp_path):
    probs = _problems(
        tmp_path,
        """
[campaign]
base = "paper-case2-v1"
seed = "seven"
runz = 3
[draws."faults[0].onset"]
dist = "uniform"
low = 5.0
[draws."faults[0].value"]
dist = "gaussian"
[variants.A]
[extra]
""",
    )
    paths = {p for p, _ in probs}
    text = "\n".join(f"{p}: {r}" for p, r in probs)
    assert "campaign.seed" in paths and "expected an integer" in text
    assert "campaign.runz" in paths and "did you mean 'runs'" in text
    assert '"faults[0].onset".high' in text and "missing" in text
    assert "unknown value 'gaussian'" in text
    assert "extra" in paths


def test_spec_refuses_bad_key_paths_and_values_before_running(tmp_path):
    probs = _problems(
        tmp_path,
        """
[campaign]
base = "paper-case2-v1"
seed = 1
[draws."faults[0].onsett"]
dist = "uniform"
low = 5.0
high = 10.0
[variants.RAC]
"controller.type" = "RAC"
"controller.k0" = 2.0
""",
    )
    text = "\n".join(f"{p}: {r}" for p, r in probs)
    assert "onsett" in text and "did you mean 'onset'" in text
    assert "k0" in text  # an ARFTC-only constant given to RAC


def test_an_oversized_grid_is_refused_before_any_scenario_is_built(tmp_path, monkeypatch):
    """Two grids of 1001 values: over the runs limit. The limit is checked before the probe
    builds a scenario per grid value (that took 36 s for 2 x 2000 values)."""
    from arftc.campaign.spec import CampaignSpec

    def built(*a, **kw):
        raise AssertionError("a scenario was built before the size check")

    monkeypatch.setattr(CampaignSpec, "scenario", built)
    grid = {"dist": "grid", "values": list(range(1001))}
    text = tomli_w.dumps(
        {
            "campaign": {"base": "paper-case2-v1", "seed": 1, "runs": 1},
            "draws": {"faults[0].value": grid, "faults[0].onset": grid},
        }
    )
    probs = _problems(tmp_path, text)
    assert probs[0][0] == "campaign.runs" and "above the limit" in probs[0][1]


def test_spec_cli_exit_code_2(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('[campaign]\nbase = "no-such-scenario"\nseed = 1\n')
    res = CliRunner().invoke(main, ["campaign", str(p), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert "campaign.base" in res.output


def test_spec_distribution_checks(tmp_path):
    probs = _problems(
        tmp_path,
        """
[campaign]
base = "paper-case2-v1"
seed = 1
[draws."faults[0].onset"]
dist = "uniform"
low = 10.0
high = 5.0
[draws."faults[0].value"]
dist = "truncnormal"
mean = 1.0
std = 1.0
[draws."plant.disturbance[0]"]
template = "{A}*sin({w}*t)"
vars = { A = { dist = "uniform", low = 0.0, high = 1.0 } }
""",
    )
    text = "\n".join(f"{p}: {r}" for p, r in probs)
    assert "must be greater than low" in text
    assert "needs low, high or both" in text
    assert "placeholder {w} is not in vars" in text


# ---------------------------------------------------------------------------------------------
# Draws
# ---------------------------------------------------------------------------------------------


def test_draws_are_seeded_per_run_and_per_key():
    a = Draw("faults[0].onset", Distribution("uniform", low=5.0, high=10.0))
    b = Draw("faults[0].value", Distribution("normal", mean=6.0, std=1.0))
    c = Draw("plant.b[0][1]", Distribution("choice", values=(-0.3, 0.3)))
    one = [draw_run(7, [a, b], i) for i in range(20)]
    assert one == [draw_run(7, [a, b], i) for i in range(20)]  # reproducible
    # adding a key leaves the other keys' draws unchanged
    two = [draw_run(7, [a, c, b], i) for i in range(20)]
    assert [d["faults[0].onset"] for d in one] == [d["faults[0].onset"] for d in two]
    assert [d["faults[0].value"] for d in one] == [d["faults[0].value"] for d in two]
    assert {d["plant.b[0][1]"] for d in two} == {-0.3, 0.3}
    assert draw_run(8, [a], 0) != draw_run(7, [a], 0)
    # the run's child is SeedSequence(seed).spawn(n)[i]
    kids = np.random.SeedSequence(7).spawn(5)
    for i, k in enumerate(kids):
        assert int(k.generate_state(1, np.uint64)[0] >> np.uint64(1)) == run_seed(7, i)


def test_grid_multiplies_runs_and_shares_random_values():
    g = Draw("controller.type", Distribution("grid", values=("ARFTC", "RAC")))
    h = Draw("faults[0].eta", Distribution("grid", values=(0.2, 0.5, 0.8)))
    u = Draw("faults[0].onset", Distribution("uniform", low=0.0, high=1.0))
    rows = [draw_run(3, [g, h, u], r) for r in range(12)]
    cells = {(d["controller.type"], d["faults[0].eta"]) for d in rows[:6]}
    assert len(cells) == 6  # first draw index in every cell
    assert len({d["faults[0].onset"] for d in rows[:6]}) == 1  # same random value per draw
    assert rows[6]["faults[0].onset"] != rows[0]["faults[0].onset"]


def test_distributions_stay_in_range():
    rng = np.random.default_rng(0)
    tn = Distribution("truncnormal", mean=0.0, std=1.0, low=2.5, high=3.0)
    xs = [tn.sample(rng) for _ in range(500)]
    assert min(xs) >= 2.5 and max(xs) <= 3.0
    lu = Distribution("loguniform", low=1e-3, high=1e2)
    ys = [lu.sample(rng) for _ in range(500)]
    assert min(ys) >= 1e-3 and max(ys) <= 1e2
    ch = Distribution("choice", values=({"type": "stuck"}, 2), weights=(0.0, 1.0))
    assert all(ch.sample(rng) == 2 for _ in range(50))


def test_truncnormal_far_in_a_tail_draws_its_density_not_a_bound():
    # N(0, 1) on [50, 51] (and its mirror): both bounds' CDFs round to 1 (0) in floats; the
    # density there is ~ exp(-50 d) at a distance d past 50, mean d = 0.01998
    rng = np.random.default_rng(3)
    for lo, hi, sign in [(50.0, 51.0, 1.0), (-51.0, -50.0, -1.0)]:
        d = Distribution("truncnormal", mean=0.0, std=1.0, low=lo, high=hi)
        xs = np.array([d.sample(rng) for _ in range(2000)])
        past = sign * xs - 50.0
        assert past.min() >= 0.0 and past.max() < 0.5, (lo, past.max())
        assert abs(past.mean() - 0.02) < 0.002, (lo, past.mean())
        at = sign * 50.02
        share = d.share_from(at)  # was 0 / 0 (ZeroDivisionError)
        assert abs(share - np.mean(xs >= at)) < 0.03, (lo, share)
    # the quantiles of scipy's truncnorm (upper quantile 1 - u above the mean, as before)
    for lo, hi in [
        (50.0, 51.0),
        (-51.0, -50.0),
        (1e3, None),
        (None, -1e3),
        (2.5, 3.0),
        (-1.0, 4.0),
    ]:
        d = Distribution("truncnormal", mean=0.0, std=1.0, low=lo, high=hi)
        a, b = -np.inf if lo is None else lo, np.inf if hi is None else hi
        for u in (0.01, 0.3, 0.7, 0.99):
            want = truncnorm.isf(u, a, b) if a > 0 else truncnorm.ppf(u, a, b)
            assert d._truncnormal(u) == pytest.approx(want, rel=1e-12), (lo, hi, u)
    # an ordinary window keeps the draws of earlier versions (same seed, same value)
    d = Distribution("truncnormal", mean=6.0, std=1.5, low=3.0, high=9.0)
    assert d.sample(np.random.default_rng(0)) == pytest.approx(6.500680664363448, rel=1e-13)
    up = Distribution("truncnormal", mean=0.0, std=1.0, low=2.5, high=3.0)
    assert up.sample(np.random.default_rng(0)) == pytest.approx(2.616226065284855, rel=1e-13)


@pytest.mark.parametrize(
    ("make", "reason"),
    [
        (lambda: Distribution("uniform", low=2.0, high=1.0), "high must be greater than low = 2"),
        (
            lambda: Distribution("uniform", low=2.0000001, high=2.0),
            "high must be greater than low = 2.0000001, got 2",
        ),
        (lambda: Distribution("loguniform", low=0.0, high=1.0), "low must be > 0"),
        (lambda: Distribution("normal", mean=0.0, std=0.0), "std must be > 0, got 0"),
        (lambda: Distribution("truncnormal", mean=0.0, std=1.0), "needs low, high or both"),
        (lambda: Distribution("normal", mean=0.0), "a normal distribution needs std"),
        (lambda: Distribution("grid"), "a grid distribution needs values"),
        (lambda: Distribution("choice", values=(1, 2), weights=(1.0,)), "expected 2 numbers"),
        (lambda: Distribution("choice", values=(1, 2), weights=(2.0, -1.0)), "numbers >= 0"),
        (lambda: Distribution("gauss", mean=0.0, std=1.0), "unknown distribution 'gauss'"),
        (
            lambda: Distribution("choice", values=(1, 2), weights=(1e308, 1e308)),
            "weights: their sum overflows",
        ),
        (lambda: Draw("x0[0]"), "needs exactly one of dist, template"),
        (lambda: Draw("x0[0]", template="{a}"), "placeholder {a} is not in vars"),
        (lambda: Draw("x0[0]", expr="a +", vars={}), "expr: invalid expression 'a +'"),
        (
            lambda: Draw("x0[0]", expr="a", vars={"a": Distribution("grid", values=(1,))}),
            "a grid cannot be a template variable",
        ),
        (  # was an internal error (exit 3) when the first run was built
            lambda: Draw("x0[0]", expr="s", vars={"s": Distribution("choice", values=(1, "a"))}),
            "vars.s: an expr variable takes numbers, got 'a'",
        ),
    ],
)
def test_distributions_and_draws_are_validated_at_construction(make, reason):
    with pytest.raises(ValueError, match=re.escape(reason)):
        make()


def test_draws_are_built_back_from_their_tables():
    for d in (
        Draw("a", Distribution("choice", values=(1, "x"), weights=(1.0, 3.0))),
        Draw("b", template="{s}*t", vars={"s": Distribution("normal", mean=0.0, std=2.0)}),
    ):
        assert Draw.from_dict(d.key, d.to_dict()) == d


def test_template_and_expr_values():
    t = Draw(
        "plant.disturbance[0]",
        template="{A}*sin({w}*t)",
        vars={
            "A": Distribution("uniform", low=-1.0, high=-0.5),
            "w": Distribution("choice", values=(2,)),
        },
    )
    e = Draw(
        "plant.b[0][1]",
        expr="s*m",
        vars={
            "s": Distribution("choice", values=(-1,)),
            "m": Distribution("uniform", low=0.2, high=0.4),
        },
    )
    d = draw_run(1, [t, e], 0)
    A = d["plant.disturbance[0]:A"]
    assert d["plant.disturbance[0]"] == f"({A!r})*sin(2*t)"
    assert d["plant.b[0][1]"] == -d["plant.b[0][1]:m"]


def test_stats_helpers():
    lo, hi = wilson(9, 10)
    assert 0.5 < lo < 0.9 < hi <= 1.0
    assert quantiles(np.array([1.0, 2.0, math.inf]), (0.0, 1.0)) == [1.0, math.inf]


# ---------------------------------------------------------------------------------------------
# Store
# ---------------------------------------------------------------------------------------------


def test_store_writes_are_atomic_and_unique(tmp_path):
    s = Store(tmp_path)
    rec = {
        "run_id": 0,
        "variant": "A",
        "status": "ok",
        "success": True,
        "params": "{}",
        "seed": 1,
        "attempts": 1,
        "post_fault_peak": math.nan,
        "recovery_time": math.inf,
    }
    assert s.write([rec]) == 1
    with pytest.raises(sqlite3.IntegrityError):
        s.write([{**rec, "run_id": 1}, rec])  # the duplicate rolls back the whole chunk
    assert s.done() == {(0, "A")}
    row = s.rows()[0]
    assert math.isnan(row["post_fault_peak"]) and row["recovery_time"] == math.inf
    s.close()


def test_a_store_interrupted_while_it_is_created_leaves_no_file(tmp_path, monkeypatch):
    def interrupted(self):
        raise KeyboardInterrupt  # Ctrl-C while the tables are made

    monkeypatch.setattr(Store, "_create", interrupted)
    with pytest.raises(KeyboardInterrupt):
        Store(tmp_path)
    assert list(tmp_path.iterdir()) == []  # neither the store nor its temporary (or journal)
    monkeypatch.undo()
    with Store(tmp_path) as s:  # made whole, with its schema version
        assert s.count() == 0 and s.payload is None and s.get_meta("schema_version") == 1


def _tableless_store(out: Path) -> None:
    """What an ``arftc campaign`` interrupted just after it opened its store left when stores
    were created in place: a 4 KiB SQLite file (in WAL mode) without a table."""
    out.mkdir()
    with closing(sqlite3.connect(out / "campaign.sqlite")) as con:
        con.execute("PRAGMA journal_mode=WAL")
    assert (out / "campaign.sqlite").stat().st_size > 0


@pytest.mark.slow  # (two campaigns, one interrupted: ~8 s; CI's slow set)
def test_a_store_file_without_tables_holds_no_work_and_is_made_again(tmp_path):
    spec = write_spec(tmp_path / "spec.toml", runs=1, variants="[variants.ARFTC]\n")
    spec.write_text(spec.read_text().replace("chunk_size = 1", "chunk_size = 1\ntime_limit = 0.01"))
    resumed, rerun = tmp_path / "resumed", tmp_path / "rerun"
    _tableless_store(resumed)
    rep = run_campaign(load_spec(spec), resumed, workers=1, resume=True, progress=False)
    assert rep.done_now == 1 and count(resumed) == 1  # "--resume finishes the campaign"
    _tableless_store(rerun)
    r = CliRunner().invoke(main, ["summarize", str(rerun), "--no-plots"])
    assert r.exit_code == 2 and "no campaign recorded in this store" in r.output, r.output
    r = CliRunner().invoke(main, ["campaign", str(spec), "--out", str(rerun), "--workers", "1"])
    assert r.exit_code == 0 and count(rerun) == 1, r.output


# ---------------------------------------------------------------------------------------------
# Campaigns
# ---------------------------------------------------------------------------------------------


@pytest.mark.slow  # (the reference campaign, built in CI's slow set for the kill tests)
def test_reference_campaign_and_summary(reference):
    spec, out = reference
    rows = Store(out, create=False).rows()
    assert len(rows) == 2 * RUNS
    assert {r["variant"] for r in rows} == {"ARFTC", "RAC"}
    assert all(r["status"] == "ok" for r in rows)
    for r in rows:  # both variants ran on the same draws
        assert 5.0 <= r["params"]["faults[0].onset"] <= 10.0
        assert r["onset"] == r["params"]["faults[0].onset"]
    by = {(r["run_id"], r["variant"]): r for r in rows}
    for i in range(RUNS):
        assert by[(i, "ARFTC")]["params"] == by[(i, "RAC")]["params"]
        assert by[(i, "ARFTC")]["seed"] == by[(i, "RAC")]["seed"]
    s = summarize(out)
    assert set(s.variants) == {"ARFTC", "RAC"}
    assert all(v.n == RUNS for v in s.variants.values())
    names = {p.name for p in s.plots}
    for stem in ("ecdf", "envelope", "scatter_post_fault_peak"):
        assert {f"{stem}.png", f"{stem}.pdf"} <= names
    md = (out / "summary.md").read_text()
    assert "## Success rates" in md and "worst runs" in md and "95%" in md


@pytest.mark.slow  # (the reference campaign, built in CI's slow set for the kill tests)
def test_same_store_on_one_and_two_workers(reference, tmp_path):
    spec, out = reference
    one = tmp_path / "one"
    run_campaign(load_spec(spec), one, workers=1, progress=False)
    assert table(one) == table(out)


@pytest.mark.slow  # (the reference campaign, built in CI's slow set for the kill tests)
def test_existing_store_needs_resume_and_the_same_spec(reference, tmp_path):
    spec, out = reference
    with pytest.raises(CampaignError, match="--resume"):
        run_campaign(load_spec(spec), out, workers=1, progress=False)
    other = write_spec(tmp_path / "other.toml", extra="[success]\nbound = 0.2\n")
    with pytest.raises(CampaignError, match="another campaign"):
        run_campaign(load_spec(other), out, workers=1, resume=True, progress=False)
    rep = run_campaign(load_spec(spec), out, workers=1, resume=True, progress=False)
    assert rep.done_now == 0  # nothing left to do, nothing repeated
    # fewer runs would rewrite the stored spec: the summary and rerun would lose the rest
    sessions = Store(out, create=False).sessions()
    with pytest.raises(CampaignError, match=rf"holds {RUNS} draws .* --runs {RUNS} or more"):
        run_campaign(load_spec(spec, runs=RUNS - 2), out, workers=1, resume=True, progress=False)
    store = Store(out, create=False)
    assert store.payload["spec"]["campaign"]["runs"] == RUNS and store.sessions() == sessions
    store.close()


@pytest.mark.slow  # 5-10 s: processes killed and runs resumed (CI runs the slow set)
def test_resume_after_sigkill_of_the_parent(reference, tmp_path):
    spec_file, ref = reference
    spec = tmp_path / "spec.toml"
    spec.write_text(spec_file.read_text())
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "arftc.cli", "campaign", str(spec), "--out", str(out)]
    proc = subprocess.Popen(
        [*cmd, "--workers", "2", "--no-progress"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 120
        while count(out) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert proc.poll() is None, "the campaign finished before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    n_killed = count(out)
    assert 2 <= n_killed < 2 * RUNS
    # the orphaned workers notice and exit (their pids name their log files)
    pids = [int(f.stem) for f in (out / ".workers").glob("*.log")]
    assert pids
    deadline = time.monotonic() + 15
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(alive(p) for p in pids), "workers outlived the killed campaign"
    res = subprocess.run(
        [*cmd, "--workers", "2", "--resume", "--no-progress"], capture_output=True, text=True
    )
    assert res.returncode == 0, res.stderr
    rows = Store(out, create=False).rows()
    pairs = [(r["run_id"], r["variant"]) for r in rows]
    assert len(pairs) == len(set(pairs)) == 2 * RUNS
    for v in ("ARFTC", "RAC"):
        assert sorted(r for r, vv in pairs if vv == v) == list(range(RUNS))
    assert table(out) == table(ref)


@pytest.mark.slow  # 5-10 s: processes killed and runs resumed (CI runs the slow set)
def test_worker_killed_on_first_attempt_is_retried(reference, tmp_path):
    spec_file, ref = reference
    spec = write_spec(tmp_path / "spec.toml", extra="[debug]\nkill_worker_on_run = 1\n")
    out = tmp_path / "out"
    rep = run_campaign(load_spec(spec), out, workers=2, progress=False)
    assert rep.pool_restarts >= 1
    rows = Store(out, create=False).rows()
    assert all(r["status"] == "ok" for r in rows) and len(rows) == 2 * RUNS
    assert {r["attempts"] for r in rows if r["run_id"] == 1} == {2}
    assert {r["attempts"] for r in rows if r["run_id"] != 1} == {1}
    assert table(out) == table(ref)  # the debug section does not change the results


@pytest.mark.slow  # 5-10 s: processes killed and runs resumed (CI runs the slow set)
def test_worker_killed_every_time_is_recorded(reference, tmp_path):
    spec_file, ref = reference
    extra = '[debug]\nkill_worker_on_run = 2\nkill_worker_attempts = "always"\n'
    spec = write_spec(tmp_path / "spec.toml", runs=3, extra=extra)
    out = tmp_path / "out"
    run_campaign(load_spec(spec), out, workers=2, progress=False)
    rows = Store(out, create=False).rows()
    assert len(rows) == 2 * 3
    died = [r for r in rows if r["run_id"] == 2]
    assert {r["status"] for r in died} == {"worker_died"}
    assert all(r["attempts"] == 2 and not r["success"] for r in died)
    assert "worker process died" in died[0]["failure_message"]
    assert all(r["status"] == "ok" for r in rows if r["run_id"] != 2)


@pytest.mark.slow  # a local Dask cluster and its workers (~7 s): CI's slow set
def test_dask_gives_the_same_store(reference, tmp_path):
    distributed = pytest.importorskip("distributed")
    spec_file, ref = reference
    out = tmp_path / "dask"
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
    ) as cluster:
        rep = run_campaign(
            load_spec(spec_file), out, dask=cluster.scheduler_address, progress=False
        )
    assert rep.backend == "dask"
    assert table(out) == table(ref)


def test_a_dask_address_without_a_scheduler_exits_2_before_anything_is_made(tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr("arftc.core.scheduler.CONNECT_TIMEOUT", 1.0)
    silent = socket.create_server(("127.0.0.1", 0))  # accepts, never answers the handshake
    port = silent.getsockname()[1]
    spec = write_spec(tmp_path / "spec.toml", runs=1)
    cases = [  # (address, a pattern of the tail of "error: --dask: ...")
        ("foo bar", r"'foo bar' is not a scheduler address \(missing port number\)"),
        ("", r"'' is not a scheduler address \(missing port number\)"),
        ("xyz://h:1", r"'xyz://h:1' is not a scheduler address \(unknown address scheme 'xyz'"),
        # the last attempt's reason: refused, or (on a loaded machine) its own timeout
        (
            "tcp://127.0.0.1:1",
            r"cannot connect to the scheduler tcp://127\.0\.0\.1:1 \(.+; gave up after 1 s\)",
        ),
        (
            f"127.0.0.1:{port}",
            rf"cannot connect to the scheduler 127\.0\.0\.1:{port} \(no answer within 2 s\)",
        ),
    ]
    with silent:
        for address, why in cases:
            out = tmp_path / "out"
            t0 = time.perf_counter()
            args = ["campaign", str(spec), "--out", str(out), "--dask", address, "--no-progress"]
            r = CliRunner().invoke(main, args)
            assert r.exit_code == 2 and re.search(f"error: --dask: {why}", r.output), r.output
            assert "Traceback" not in r.output
            assert time.perf_counter() - t0 < 8.0 and not out.exists(), address
            # and from Python: the same reason, before the store is made
            with pytest.raises(CampaignError, match=f"--dask: {why}"):
                run_campaign(load_spec(spec), out, dask=address, progress=False)
            assert not out.exists()


@pytest.mark.slow  # (the reference campaign, built in CI's slow set for the kill tests)
def test_diverging_variant_is_recorded_and_the_other_is_unaffected(reference, tmp_path):
    spec_file, ref = reference
    variants = """
[variants.ARFTC]

[variants.RAC-wrong-sign]
"controller.type" = "RAC"
"controller.sign" = -1
"simulation.max_num_steps" = 5000
"""
    spec = write_spec(tmp_path / "spec.toml", runs=2, variants=variants)
    out = tmp_path / "out"
    run_campaign(load_spec(spec), out, workers=2, progress=False)
    rows = Store(out, create=False).rows()
    bad = [r for r in rows if r["variant"] == "RAC-wrong-sign"]
    assert len(bad) == 2
    for r in bad:
        assert r["status"] in ("diverged", "solver_failure")
        assert math.isfinite(r["failure_time"]) and r["failure_time"] < 12.0
        assert r["failure_signal"] and r["failure_message"]
        assert not r["success"]
    good = {r["run_id"]: r for r in rows if r["variant"] == "ARFTC"}
    ref_rows = {r["run_id"]: r for r in Store(ref, create=False).rows("ARFTC")}
    for i, r in good.items():
        for k in ("status", "success_max_z1", "post_fault_peak", "iae", "params", "seed"):
            assert r[k] == ref_rows[i][k], k


def test_time_limit_stops_runs(tmp_path):
    variants = "[variants.ARFTC]\n"
    spec = write_spec(tmp_path / "spec.toml", runs=2, variants=variants)
    text = spec.read_text().replace("chunk_size = 1", "chunk_size = 1\ntime_limit = 0.01")
    spec.write_text(text)
    out = tmp_path / "out"
    run_campaign(load_spec(spec), out, workers=1, progress=False)
    rows = Store(out, create=False).rows()
    assert [r["status"] for r in rows] == ["timeout", "timeout"]
    assert all(r["failure_signal"] == "wall_clock" for r in rows)
    assert all(r["failure_time"] < 12.0 and r["t_end"] == r["failure_time"] for r in rows)


@pytest.mark.slow  # (the reference campaign, built in CI's slow set for the kill tests)
def test_summarize_and_rerun_cli(reference, tmp_path):
    spec_file, out = reference
    runner = CliRunner()
    res = runner.invoke(main, ["summarize", str(out), "--no-plots"])
    assert res.exit_code == 0, res.output
    assert "Success rates" in res.output
    dest = tmp_path / "rerun"
    res = runner.invoke(main, ["rerun", str(out), "2", "--variant", "RAC", "--out", str(dest)])
    assert res.exit_code == 0, res.output
    assert "matches the stored metrics" in res.output
    files = {p.name for p in dest.iterdir()}
    assert {"t-case2-run2-RAC.npz", "t-case2-run2-RAC.json", "t-case2-run2-RAC.csv"} <= files
    meta = json.loads((dest / "t-case2-run2-RAC.json").read_text())
    stored = Store(out, create=False).row(2, "RAC")
    assert meta["seed"] == stored["seed"]
    res = runner.invoke(main, ["rerun", str(out), "99"])
    assert res.exit_code == 2 and "not in this campaign" in res.output
    res = runner.invoke(main, ["summarize", str(tmp_path / "nothing")])
    assert res.exit_code == 2


@pytest.mark.slow  # (the reference campaign, built in CI's slow set for the kill tests)
def test_rerun_into_an_out_that_cannot_be_a_directory_exits_2(reference, tmp_path):
    _, out = reference
    (tmp_path / "afile").write_text("")
    dest = tmp_path / "afile" / "sub"
    res = CliRunner().invoke(main, ["rerun", str(out), "0", "--out", str(dest)])
    assert res.exit_code == 2, res.output  # was an internal error (exit 3) from mkdir
    assert f"error: {dest}: cannot write the results: " in res.output
    res = CliRunner().invoke(main, ["rerun", str(out), "0", "--out", "/dev/null"])
    assert res.exit_code == 2, res.output  # refused as a device before anything is tried
    assert res.output == "error: --out /dev/null: is a device, not a directory\n"


@pytest.mark.slow  # 10-15 s: a campaign over drawn plant coefficients, two variants
def test_robustness_family_end_to_end(tmp_path):
    """A tiny family over the plant's named coefficients (the robustness example's draws, a
    short horizon): both variants run on the same draws, and the summary gives success
    against each drawn parameter, consistent with the per-variant totals."""
    example = (Path(__file__).parent.parent / "examples" / "robustness_case2.toml").read_text()
    text = example.replace('base = "paper_case2_parameters.toml"', f'base = "{PARAMETERISED_BASE}"')
    text = text.replace("runs = 200", "runs = 3").replace('"simulation.t_final" = 60.0', "")
    text = text.replace("[set]", '[set]\n"simulation.t_final" = 2.0\n"faults[0].onset" = 1.0')
    text = text.replace("settle = 5.0", "settle = 0.5").replace("recovery = 10.0", "recovery = 1.0")
    text = text.replace("jit = true", "jit = false")  # (compiling it is tests/test_jit.py's)
    spec = tmp_path / "family.toml"
    spec.write_text(text)
    out = tmp_path / "out"
    rep = run_campaign(load_spec(spec), out, workers=1, progress=False)
    assert rep.done_now == 6
    rows = Store(out, create=False).rows()
    for r in rows:
        assert 0.2 <= r["params"]["parameters.f_scale"] <= 5.0
        assert 0.4 <= r["params"]["parameters.a1"] <= 4.0
    s = summarize(out)
    keys = [c.key for c in s.curves]
    assert keys[:5] == [f"parameters.{k}" for k in ("a1", "a2", "a3", "a4", "f_scale")]
    assert {"plant.b[0][1]", "faults[0].value"} <= set(keys)
    for c in s.curves:
        assert len(c.edges) == 6 and set(c.variants) == {"ARFTC", "RAC"}
        for name, bins in c.variants.items():
            assert sum(b.n for b in bins) == 3
            assert sum(b.successes for b in bins) == s.variants[name].successes
    md = (out / "summary.md").read_text()
    assert "## Success against each drawn parameter" in md
    assert "### `parameters.f_scale` (5 log-spaced bins on [0.2, 5])" in md
    assert (out / "plots" / "success_by_parameter.png").exists()


PARAMETERISED_BASE = Path(__file__).parent.parent / "examples" / "paper_case2_parameters.toml"


@pytest.mark.parametrize(
    ("sql", "why"),
    [
        ("UPDATE meta SET value = '{' WHERE key = 'payload'", "'payload' is damaged"),
        ("UPDATE meta SET value = '{}' WHERE key = 'payload'", "'payload' is not a campaign's"),
        ("UPDATE meta SET value = '[1]' WHERE key = 'payload'", "'payload' is not a campaign's"),
        ("UPDATE meta SET value = '3' WHERE key = 'sessions'", "'sessions' is not a list"),
        (
            'UPDATE meta SET value = \'[{"finished": "x", "wall_time": "1"}]\' '
            "WHERE key = 'sessions'",
            "session 1 lacks backend, workers",
        ),
        (
            "UPDATE meta SET value = '"
            + "[" * 100_000
            + "]" * 100_000
            + "' WHERE key = 'sessions'",
            "'sessions' is damaged (not JSON: nested too deeply)",
        ),
        ("UPDATE meta SET value = '[1]' WHERE key = 'schema_version'", "is not a number"),
        ("UPDATE runs SET params = '[1' WHERE run_id = 0", "run 0 (ARFTC): column params"),
        ("UPDATE runs SET max_abs_u = 'x' WHERE run_id = 1", "column max_abs_u is damaged"),
        ("UPDATE runs SET status = 'weird' WHERE run_id = 1", "column status is damaged ('weird')"),
        ("UPDATE runs SET success = 'yes' WHERE run_id = 0", "column success is damaged ('yes')"),
        (  # was an internal error: "buffer size must be a multiple of element size"
            "UPDATE trajectories SET t = X'0102' WHERE run_id = 0 AND variant = 'ARFTC'",
            "run 0 (ARFTC): trajectory column t is damaged (2 bytes; its ",
        ),
        (
            "UPDATE trajectories SET u = 'x' WHERE run_id = 1 AND variant = 'RAC'",
            "run 1 (RAC): trajectory column u is damaged (a str, not float32 bytes)",
        ),
        (
            "UPDATE trajectories SET n = -1 WHERE run_id = 2 AND variant = 'ARFTC'",
            "run 2 (ARFTC): trajectory column n is damaged (not a count: -1)",
        ),
    ],
)
def test_a_damaged_store_is_refused_by_name(reference, tmp_path, sql, why):
    import shutil

    _, ref = reference
    out = tmp_path / "damaged"
    shutil.copytree(ref, out)
    con = sqlite3.connect(out / "campaign.sqlite")
    with con:
        con.execute(sql)
    con.close()
    r = CliRunner().invoke(main, ["summarize", str(out)])
    assert r.exit_code == 2 and why in r.output, r.output  # not an internal error (exit 3)


def test_share_from_is_the_probability_of_a_draw_at_or_past_a_value():
    rng = np.random.default_rng(5)
    cases = [
        Distribution("uniform", low=10.0, high=80.0),
        Distribution("loguniform", low=1.0, high=100.0),
        Distribution("normal", mean=50.0, std=10.0),
        Distribution("truncnormal", mean=50.0, std=10.0, low=40.0, high=70.0),
        Distribution("choice", values=(1.0, 70.0, "x"), weights=(1.0, 3.0, 1.0)),
    ]
    for d in cases:
        draws = [d.sample(rng) for _ in range(20000)]
        empirical = np.mean([isinstance(v, float) and v >= 60.0 for v in draws])
        assert abs(d.share_from(60.0) - empirical) < 0.015, d
    assert Distribution("grid", values=(10.0, 60.0, 70.0, 20.0)).share_from(60.0) == 0.5
    assert Distribution("uniform", low=0.0, high=1.0).share_from(5.0) == 0.0


def test_onset_draws_past_the_horizon_warn_with_their_share(tmp_path):
    tail = '[draws."faults[0].onset"]\ndist = "uniform"\nlow = 10.0\nhigh = {}\n'
    why = r'draws\."faults\[0\]\.onset": 28\.6% of the draws are not before'
    _warns_then_not(tmp_path / "late.toml", tail, "80.0", "50.0", HorizonWarning, why)
