"""`arftc reproduce` end to end: the paper's claims under four protocols.

The README's main job at its own 60 s horizon (marked slow: about 100 s, which the README test
command's 3-minute budget cannot carry; CI runs it with the slow set) covers every protocol
(printed, default, gain-matched and tuned, the last from a tiny `arftc compare` output: 1 trial
per controller, 2 s horizon): its files, its table, each claim's verdict per protocol re-derived
from ``metrics.csv``, and the table cells from the saved results.

Short runs (8 s, `default` only) check that the report's sentences follow the numbers: the
same command with ``--set controller.c=[2.0,12.0]`` changes the numbers, and each changed
sentence carries the new ones; a horizon shorter than the paper's is said in the report; the
`tuned` protocol without a record is skipped, with the commands that produce one.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import re
import tomllib

import numpy as np
import pytest
from click.testing import CliRunner
from matplotlib.image import imread

import arftc.report.tuned as tuned_mod
from arftc import ConfigError
from arftc.cli import main
from arftc.config import ScenarioError
from arftc.metrics import fault_metrics
from arftc.plots import DOUBLE_COLUMN, DPI, SINGLE_COLUMN
from arftc.report.reproduce import CLAIMS, PROTOCOLS, evaluate_claim, reproduce
from arftc.report.tuned import load_tuned, tuned_record, write_tuned_record
from arftc.scenarios.paper import PRESET_LABELS
from arftc.simulate.result import Result
from arftc.tune.compare import load_compare_spec, run_compare

CLAIM_IDS = ("case1-tracking", "case2-stuck", "case3-disturbances")
# (protocol, claim) -> verdict at the paper's 60 s; the tuned record is the tiny comparison below
EXPECTED = {
    ("printed", "case1-tracking"): "does not hold",
    ("printed", "case2-stuck"): "does not hold",
    ("printed", "case3-disturbances"): "does not hold",
    ("default", "case1-tracking"): "holds",
    ("default", "case2-stuck"): "holds",
    ("default", "case3-disturbances"): "does not hold",
    ("gain-matched", "case1-tracking"): "holds",
    ("gain-matched", "case2-stuck"): "holds",
    ("gain-matched", "case3-disturbances"): "does not hold",
    ("tuned", "case1-tracking"): "holds",
    ("tuned", "case2-stuck"): "holds",
    ("tuned", "case3-disturbances"): "does not hold",
}

TINY_COMPARE = """
[compare]
name = "tiny"
base = "paper-case2-v1"
trials = 1
seed = 2
[set]
"simulation.t_final" = 2.0
"simulation.dt" = 0.02
"faults[0].onset" = 1.0
# ARFTC's sign-neutral twin (-b) has a stiff start-up: a small step budget ends it early
"simulation.max_steps" = 3000
"simulation.max_num_steps" = 3000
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
sign_neutral = true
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


def _invoke(out, *args):
    res = CliRunner().invoke(main, ["reproduce", "--out", str(out), *args])
    assert res.exit_code == 0, res.output
    return out, res.output


@pytest.fixture(scope="module")
def compare_dir(tmp_path_factory):
    """A tiny `arftc compare` output (1 trial per controller, 2 s horizon)."""
    d = tmp_path_factory.mktemp("compare")
    (d / "c.toml").write_text(TINY_COMPARE)
    run_compare(load_compare_spec(d / "c.toml"), d / "out", progress=False)
    return d / "out"


@pytest.fixture(scope="module")
def repro(tmp_path_factory, compare_dir):
    """The README's main job at its 60 s horizon, every protocol (tuned: the tiny record),
    writing the files the tests read: PNG figures, each run's .npz and .json (the PDFs,
    .mat and .csv, a third of its time, are checked on the 8 s pair's default files)."""
    out = tmp_path_factory.mktemp("repro")
    return _invoke(out, "--tuned", str(compare_dir), "--figure-format", "png", *LEAN)


LEAN = ("--set", 'outputs.formats=["npz", "json"]')
"""Each run's .npz (its signals, for Result.load) and .json (its metadata) alone."""


def _table(out) -> dict[tuple[str, int, str], dict[str, str]]:
    with (out / "metrics.csv").open() as fh:
        return {(r["protocol"], int(r["case"]), r["controller"]): r for r in csv.DictReader(fh)}


def _derive(protocol: str, cid: str, table) -> tuple[str, dict[str, float]]:
    """The claim's verdict from metrics.csv, by the criterion the issue states (not the library's
    evaluator), and the cells it uses."""

    def c(case: int, ctrl: str, metric: str) -> float:
        return float(table[(protocol, case, ctrl)][metric])

    if cid == "case1-tracking":
        cells = {"arftc_max": c(1, "ARFTC", "max_z1_settled")}
        ok = cells["arftc_max"] < 0.05
    elif cid == "case2-stuck":
        cells = {
            "arftc_after": c(2, "ARFTC", "max_z1_after"),
            "rac_after": c(2, "RAC", "max_z1_after"),
        }
        ok = cells["arftc_after"] < 0.1 and cells["rac_after"] >= 3 * cells["arftc_after"]
    else:
        cells = {
            "arftc_max": c(3, "ARFTC", "max_z1_settled"),
            "rac_rms_after": c(3, "RAC", "rms_z1_after"),
            "rac_rms_after_case2": c(2, "RAC", "rms_z1_after"),
            "arftc_rms_after": c(3, "ARFTC", "rms_z1_after"),
        }
        ok = (
            cells["arftc_max"] < 0.15
            and cells["rac_rms_after"] > cells["rac_rms_after_case2"]
            and cells["rac_rms_after"] > 3 * cells["arftc_rms_after"]
        )
    if not all(math.isfinite(v) for v in cells.values()):
        return "not evaluated", cells
    return ("holds" if ok else "does not hold"), cells


def _claims(out) -> dict[tuple[str, str], dict]:
    doc = json.loads((out / "claims.json").read_text())
    return {(c["protocol"], c["id"]): c for c in doc["claims"]}


def _check_claim(out, output, protocol: str, cid: str, t_final: float, expected: str) -> None:
    doc = json.loads((out / "claims.json").read_text())
    claims, table = _claims(out), _table(out)
    assert [c["id"] for c in doc["claims"] if c["protocol"] == protocol] == list(CLAIM_IDS)
    c = claims[(protocol, cid)]
    derived, cells = _derive(protocol, cid, table)
    # every measured number is the table's cell of this protocol, unrounded
    for name, m in c["measured"].items():
        assert m["protocol"] == protocol
        row = table[(m["protocol"], m["case"], m["controller"])]
        assert m["value"] == float(row[m["metric"]]), (cid, name)
    for name, v in cells.items():
        assert c["measured"][name]["value"] == v, (cid, name)
    # each condition re-evaluated from its own recorded sides
    for cond in c["conditions"]:
        assert cond["left_value"] == c["measured"][cond["left"]]["value"]
        rhs = cond["factor"] * (c["measured"][cond["right"]]["value"] if cond["right"] else 1.0)
        assert cond["right_value"] == rhs
    assert c["verdict"] == derived == expected, (protocol, cid, c["verdict"], derived, cells)
    assert doc["verdicts"][cid][protocol] == c["verdict"]
    # the windows the criterion states are those of the horizon
    assert f"{t_final:g}] s" in c["criterion"]
    # report (its verdict table and its claim line) and console say the same
    text = (out / "report.md").read_text()
    cols = re.search(r"^\| claim \| (.+) \|$", text, flags=re.M).group(1).split(" | ")
    row = next(ln for ln in text.splitlines() if ln.startswith(f"| {cid} |"))
    assert row.split(" | ")[1 + cols.index(f"`{protocol}`")].strip(" |") == c["verdict"]
    assert f"**{c['statement']}** Criterion: {c['criterion']}." in text
    line = f"    - `{protocol}`: **{c['verdict'].capitalize()}.** {c['numbers']}."
    assert any(ln.startswith(line) for ln in text.splitlines()), line
    for v in cells.values():
        assert f"{v:.4f}" in c["numbers"]
    assert f"[{c['verdict']}] {protocol} {cid}: {c['statement']} {c['numbers']}" in output


@pytest.mark.slow  # the four-protocol reproduction (~100 s): CI's slow set
@pytest.mark.parametrize("protocol", PROTOCOLS)
@pytest.mark.parametrize("cid", CLAIM_IDS)
def test_claim_verdict_follows_from_the_table(repro, protocol, cid):
    """The paper's 60 s horizon, each claim under each protocol."""
    out, output = repro
    _check_claim(out, output, protocol, cid, 60.0, EXPECTED[(protocol, cid)])
    assert "The horizon here is" not in (out / "report.md").read_text()


@pytest.mark.slow  # the four-protocol reproduction (~100 s): CI's slow set
def test_tuned_claims_carry_the_held_out_evaluation(repro, compare_dir):
    out, _ = repro
    table = json.loads((compare_dir / "comparison.json").read_text())
    for cid in CLAIM_IDS:
        rec = _claims(out)[("tuned", cid)]
        for ctrl in ("ARFTC", "RAC"):
            h, row = rec["held_out"][ctrl], table["rows"][f"{ctrl} (tuned)"]
            assert h["mean"] == row["mean"] and h["ci95"] == row["ci95"]
            assert h["sign_neutral"] is row["sign_neutral"]
            assert h["constants"] == row["best"]
    text = (out / "report.md").read_text()
    assert "sign-neutral" in text and "told the sign" in text


@pytest.mark.slow  # the four-protocol reproduction (~100 s): CI's slow set
def test_claim_cells_follow_from_the_saved_results(repro):
    """The table cells the claims use, recomputed from the saved NPZ results."""
    out, _ = repro
    table = _table(out)
    used = {
        (m["protocol"], m["case"], m["controller"])
        for c in _claims(out).values()
        for m in c["measured"].values()
    }
    for key in sorted(used):
        row = table[key]
        r = Result.load(out / "results" / f"{row['scenario']}.npz")
        fm = fault_metrics(r.t, r.z1, r["u"], 30.0 if key[1] > 1 else None).as_dict()
        for metric in (
            "max_z1_settled",
            "rms_z1_settled",
            "max_z1_after",
            "rms_z1_after",
            "post_fault_peak",
        ):
            want, got = fm[metric], float(row[metric])
            assert (math.isnan(want) and math.isnan(got)) or got == pytest.approx(
                want, rel=1e-12
            ), (key, metric)


@pytest.mark.slow  # the four-protocol reproduction (~100 s): CI's slow set
def test_tuned_runs_use_the_recorded_constants(repro, compare_dir):
    out, _ = repro
    best = json.loads((compare_dir / "ARFTC" / "best.json").read_text())["best"]
    r = json.loads((out / "results" / "paper-case2-tuned-v1.json").read_text())
    text = json.dumps(r)
    assert f"{best['controller.c[0]']}" in text  # the tuned c1 is in the run's configuration


@pytest.mark.slow  # the four-protocol reproduction (~100 s): CI's slow set
def test_case3_explanation_numbers_come_from_the_runs(repro):
    out, _ = repro
    text = (out / "report.md").read_text()
    table = _table(out)
    for protocol in PROTOCOLS:
        m = re.search(
            rf"Under `{protocol}`, RAC's largest error after the failure is \|z1\| = ([0-9.]+) "
            r"at t = ([0-9.]+) s in Case 3",
            text,
        )
        assert m, f"claim 3 does not hold under {protocol}: its explanation is there"
        r = Result.load(out / "results" / f"{table[(protocol, 3, 'RAC')]['scenario']}.npz")
        after = r.t >= 30.0
        i = int(np.argmax(np.abs(r.z1[after])))
        assert m.group(1) == f"{abs(r.z1[after][i]):.3f}" and m.group(2) == f"{r.t[after][i]:.1f}"


@pytest.mark.slow  # the four-protocol reproduction (~100 s): CI's slow set
def test_diagnostics_numbers_come_from_the_runs(repro):
    """rms(f1 - W1hat' phi) after t = 20 s and the step-1 gains, recomputed from the NPZ."""
    out, _ = repro
    diag = json.loads((out / "diagnostics.json").read_text())["protocols"]
    text = (out / "report.md").read_text()
    table = _table(out)
    for protocol in PROTOCOLS:
        d = diag[protocol]
        r = Result.load(out / "results" / f"{table[(protocol, 2, 'ARFTC')]['scenario']}.npz")
        y = r["y"]
        f1 = 3 * y**2 + 1.2 * y - np.sin(y)
        c = np.linspace(-4, 4, 25)
        w1hat_phi = np.sum(r["theta_hat"][:, :25] * np.exp(-((y[:, None] - c) ** 2)), axis=1)
        late = r.t >= 20.0
        err = np.sqrt(np.mean((f1 - w1hat_phi)[late] ** 2))
        assert d["rbf"][0]["rms_error"] == pytest.approx(err, rel=1e-9)
        assert d["rbf"][0]["rms_f"] == pytest.approx(np.sqrt(np.mean(f1[late] ** 2)), rel=1e-9)
        assert f"rms(f1 - W1hat' phi) = {err:.3g} against rms f1" in text
        g0 = abs(r["N"][0]) * 1.5 if protocol != "tuned" else d["arftc"]["gain0"]
        assert d["arftc"]["gain0"] == pytest.approx(g0, rel=1e-12)
        assert f"ARFTC |N(k)| (c1 + d1) = {d['arftc']['gain0']:.3g} at t = 0" in text
        assert (out / "figures" / f"diag_case2{'' if protocol == 'default' else '_' + protocol}.png").exists()  # fmt: skip
    # gain-matched: the two step-1 gains at t = 0 agree
    assert diag["gain-matched"]["gain_ratio0"] == pytest.approx(1.0, rel=1e-3)


def test_a_wrong_cell_flips_the_verdict():
    """The evaluator on a made-up table: each condition can fail it, a NaN cell suspends it."""
    good = {
        (1, "ARFTC", "max_z1_settled"): 0.01,
        (2, "ARFTC", "max_z1_after"): 0.0625,
        (2, "RAC", "max_z1_after"): 0.5,
        (3, "ARFTC", "max_z1_settled"): 0.1,
        (3, "ARFTC", "rms_z1_after"): 0.02,
        (3, "RAC", "rms_z1_after"): 0.4,
        (2, "RAC", "rms_z1_after"): 0.3,
    }

    def verdicts(change=None):
        cells = {**good, **(change or {})}
        cell = lambda protocol, case, ctrl, metric: cells.get((case, ctrl, metric), 0.0)  # noqa: E731
        return [evaluate_claim(c, cell, 60.0, "default")["verdict"] for c in CLAIMS]

    assert verdicts() == ["holds"] * 3
    assert verdicts({(1, "ARFTC", "max_z1_settled"): 0.05})[0] == "does not hold"  # strict <
    assert verdicts({(2, "RAC", "max_z1_after"): 0.187})[1] == "does not hold"  # < 3 x 0.0625
    assert verdicts({(2, "RAC", "max_z1_after"): 0.1875})[1] == "holds"  # >= 3 x, exactly
    assert verdicts({(2, "RAC", "rms_z1_after"): 0.4})[2] == "does not hold"  # not worse
    assert verdicts({(3, "RAC", "rms_z1_after"): 0.05, (2, "RAC", "rms_z1_after"): 0.01})[2] == (
        "does not hold"
    )  # not 3x ARFTC
    assert verdicts({(3, "ARFTC", "max_z1_settled"): float("nan")})[2] == "not evaluated"


def _check_files(
    out, protocols, figures=("png", "pdf"), results=("npz", "mat", "csv", "json")
) -> None:
    for p in (
        "report.md",
        "report.html",
        "metrics.csv",
        "metrics.md",
        "claims.json",
        "diagnostics.json",
    ):
        assert (out / p).stat().st_size > 0
    for protocol in protocols:
        sfx = "" if protocol == "default" else f"_{protocol}"
        for name in (
            "fig1_output",
            "fig2_case1",
            "fig3_case2",
            "fig4_case3",
            "fig3_case2_paper_axes",
            "diag_case2",
        ):
            for ext in ("png", "pdf", "svg"):
                f = out / "figures" / f"{name}{sfx}.{ext}"
                assert f.stat().st_size > 1000 if ext in figures else not f.exists()
    for row in _table(out).values():
        for ext in ("npz", "mat", "csv", "json", "h5"):
            f = out / "results" / f"{row['scenario']}.{ext}"
            assert f.exists() == (ext in results), f


def _check_table(out, protocols) -> None:
    with (out / "metrics.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    keys = {(r["protocol"], r["case"], r["controller"]) for r in rows}
    assert len(rows) == len(keys) == 6 * len(protocols)
    assert keys == {(p, str(c), k) for p in protocols for c in (1, 2, 3) for k in ("ARFTC", "RAC")}
    assert len({r["scenario"] for r in rows}) == len(rows)  # one result file per run
    md = (out / "metrics.md").read_text().strip().splitlines()
    assert len(md) == 2 + 6 * len(protocols)


@pytest.mark.slow  # the four-protocol reproduction (~100 s): CI's slow set
def test_every_file_exists(repro):
    """Every protocol: 24 runs, figures of each, in the formats asked for."""
    _check_files(repro[0], PROTOCOLS, figures=("png",), results=("npz", "json"))


@pytest.mark.slow  # (short_pair)
def test_by_default_every_figure_has_a_pdf_and_every_run_four_files(short_pair):
    (a, _), (b, _) = short_pair
    _check_files(a, ("default",))
    _check_files(b, ("default",), figures=("png",), results=("npz", "json"))


def test_figure_formats_must_include_the_png_the_report_embeds(tmp_path):
    out = tmp_path / "never"
    with pytest.raises(ConfigError, match="figure_formats: must include png"):
        reproduce(out, figure_formats=("pdf",))
    with pytest.raises(ConfigError, match="figure_formats: unknown format 'gif'"):
        reproduce(out, figure_formats=("png", "gif"))
    with pytest.raises(ConfigError, match="figure_formats: must include png"):
        reproduce(out, figure_formats="pdf")  # one format, not the letters p, d, f
    assert not out.exists()
    # on the command line png is always added
    res = CliRunner().invoke(main, ["reproduce", "--out", str(out), "--figure-format", "gif"])
    assert res.exit_code == 2 and "'gif' is not one of" in res.output


@pytest.mark.slow  # the four-protocol reproduction (~100 s): CI's slow set
def test_metrics_table_has_one_row_per_protocol_case_and_controller(repro):
    _check_table(repro[0], PROTOCOLS)


@pytest.mark.slow  # the four-protocol reproduction (~100 s): CI's slow set
def test_report_embeds_figures_and_states_claims(repro):
    out, output = repro
    text = (out / "report.md").read_text()
    for name in ("fig1_output.png", "fig2_case1.png", "fig3_case2.png", "fig4_case3.png"):
        assert f"figures/{name}" in text
    assert "figures/diag_case2_tuned.png" in text
    assert text.count("Criterion:") == 3
    assert "Fairness rule" in text and "claims.json" in text
    assert sum(f"] {p} {cid}: " in output for cid in CLAIM_IDS for p in PROTOCOLS) == 12
    for p in ("printed", "default", "gain-matched"):
        assert PRESET_LABELS[p] in text  # each constant set named for what it is
    assert "tuned by hand" in text and "eq. (64)" in text


# Phrases of the old, hand-written report that stated numbers or verdicts not taken from the runs.
FIXED_PHRASES = ("l ~ 150", "|z1| ~ 2", "10^3-10^4", "roughly 17-23", "holds for ARFTC",
                 "are of the same size", "re-adaptation of rhohat")  # fmt: skip


@pytest.mark.slow  # the four-protocol reproduction (~100 s): CI's slow set
def test_no_fixed_narrative(repro):
    text = (repro[0] / "report.md").read_text()
    for phrase in FIXED_PHRASES:
        assert phrase not in text, phrase


@pytest.mark.slow  # the four-protocol reproduction (~100 s): CI's slow set
def test_figures_have_the_stated_size(repro):
    out, _ = repro
    for name, width in (
        ("fig1_output", SINGLE_COLUMN),
        ("fig3_case2", DOUBLE_COLUMN),
        ("diag_case2", DOUBLE_COLUMN),
    ):
        img = imread(out / "figures" / f"{name}.png")
        assert img.shape[1] == round(width * DPI)
        assert img.std() > 0.01  # not blank


def test_bad_override_exits_2_before_writing_anything(tmp_path):
    out = tmp_path / "never"
    res = CliRunner().invoke(main, ["reproduce", "--out", str(out), "--set", "controller.nope=1"])
    assert res.exit_code == 2
    assert "controller.nope" in res.output and "Traceback" not in res.output
    assert not out.exists()


# ---------------------------------------------------------------------------------------------
# The report's sentences follow the numbers; the tuned protocol without a record
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def short_pair(tmp_path_factory):
    """The same 8 s reproduction (`default`, and `tuned` with no record) without and with
    ``--set controller.c=[2.0,12.0]``."""
    mp = pytest.MonkeyPatch()
    mp.setattr(tuned_mod, "package_record", lambda: tmp_path_factory.mktemp("none") / "no.toml")
    try:
        a = tmp_path_factory.mktemp("short_a")
        b = tmp_path_factory.mktemp("short_b")
        base = ("--t-final", "8", "--protocol", "default", "--protocol", "tuned")
        out_a = _invoke(a, *base)
        out_b = _invoke(
            b, *base, "--set", "controller.c=[2.0,12.0]", "--figure-format", "png", *LEAN
        )
    finally:
        mp.undo()
    return out_a, out_b


def _line(text: str, start: str) -> str:
    return next(ln for ln in text.splitlines() if start in ln)


@pytest.mark.slow  # the fixture's two 8 s reproductions take 15-25 s
def test_report_text_follows_the_numbers(short_pair):
    (a, _), (b, _) = short_pair
    ta, tb = (p / "report.md" for p in (a, b))
    ta, tb = ta.read_text(), tb.read_text()
    for out, text in ((a, ta), (b, tb)):
        d = json.loads((out / "diagnostics.json").read_text())["protocols"]["default"]
        row = _table(out)
        # the step-1 gain sentence carries this run's gains
        g = _line(text, "Effective step-1 gain")
        assert f"ARFTC |N(k)| (c1 + d1) = {d['arftc']['gain0']:.3g} at t = 0" in g
        assert f"RAC |rhohat| (c1 + d1) = {d['rac']['gain0']:.3g} at t = 0" in g
        assert f"c1 + d1 = {d['arftc']['c1_plus_d1']:.3g}" in g
        # the control-size sentence compares this run's max |u|
        u_a = max(float(row[("default", 1, "ARFTC")][k]) for k in ("max_abs_u1", "max_abs_u2"))
        u_r = max(float(row[("default", 1, "RAC")][k]) for k in ("max_abs_u1", "max_abs_u2"))
        s = _line(text, "`default`: shared constants")
        s = s.split("Case 1 max |u| over the run: ")[1].split(";")[0]
        assert f"ARFTC {u_a:.3g}, RAC {u_r:.3g}" in s
        ratio = max(u_a, u_r) / min(u_a, u_r)
        assert ("of similar size" in s) == (ratio < 1.5)
        # claim 1 with this run's numbers; claims 2 and 3 need the failure (t = 30 s)
        v = float(row[("default", 1, "ARFTC")]["max_z1_settled"])
        assert f"ARFTC max|z1| = {v:.4f}" in _line(text, "    - `default`: **Holds.**")
        assert "The horizon here is 8 s, shorter than the paper's 60 s" in text
        doc = json.loads((out / "claims.json").read_text())
        assert doc["verdicts"]["case2-stuck"]["default"] == "not evaluated"
        assert doc["verdicts"]["case1-tracking"]["tuned"] == "skipped"
    # with c1 = 2, ARFTC's step-1 gain is |N(pi)| (2 + 0.5) instead of |N(pi)| (1 + 0.5)
    da = json.loads((a / "diagnostics.json").read_text())["protocols"]["default"]
    db = json.loads((b / "diagnostics.json").read_text())["protocols"]["default"]
    assert db["arftc"]["gain0"] == pytest.approx(da["arftc"]["gain0"] * 2.5 / 1.5, rel=1e-9)
    for start in ("Effective step-1 gain", "`default`: shared constants", "`default`: **Holds.**"):
        assert _line(ta, start) != _line(tb, start), start
    assert "controller.c = [2.0, 12.0]" in tb


@pytest.mark.slow  # (short_pair)
def test_tuned_without_a_record_is_skipped_with_the_commands(short_pair):
    (a, output), _ = short_pair
    text = (a / "report.md").read_text()
    assert "**`tuned`: skipped.**" in text
    assert "arftc compare examples/compare_case2.toml --out X" in text
    assert "arftc reproduce --tuned X" in text
    doc = json.loads((a / "claims.json").read_text())
    assert doc["protocols"] == ["default"] and "tuned" in doc["skipped"]
    assert not any(c["protocol"] == "tuned" for c in doc["claims"])
    assert "protocol tuned skipped" in output
    assert not list((a / "results").glob("*tuned*"))  # no constants invented, no runs


# ---------------------------------------------------------------------------------------------
# The tuned record
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "content", "why"),
    [
        ("comparison.json", "[1]", "not an `arftc compare` output"),
        ("comparison.json", '{"rows": {"a": 1}}', "not an `arftc compare` output"),
        ("comparison.json", "[" * 100_000 + "]" * 100_000, "nested too deeply"),
        ("rec.toml", "controllers = 3", "not a tuned record"),
        ("rec.toml", '[controllers.A]\nconstants = {a = 1}\ntrial = "x"', "not a tuned record"),
        ("rec.toml", "provenance = 3\n[controllers.A]\nconstants = {a = 1}", "not a tuned"),
    ],
)
def test_a_damaged_tuned_source_is_refused_by_name(name, content, why, tmp_path):
    (tmp_path / name).write_text(content)
    where = tmp_path if name.endswith(".json") else tmp_path / name
    with pytest.raises(ScenarioError, match=re.escape(why)) as exc:
        load_tuned(where)
    assert exc.value.source.endswith(name)
    r = CliRunner().invoke(main, ["reproduce", "--out", str(tmp_path / "o"), "--tuned", str(where)])
    assert r.exit_code == 2 and why in r.output, r.output  # not an internal error (exit 3)


@pytest.mark.slow  # (the tiny comparison, built in CI's slow set for the reproduction)
def test_tuned_record_copies_the_comparison(compare_dir, tmp_path):
    text = tuned_record(compare_dir)
    doc = tomllib.loads(text)
    prov = doc["provenance"]
    raw = (compare_dir / "comparison.json").read_bytes()
    assert prov["sha256"] == hashlib.sha256(raw).hexdigest()
    assert prov["comparison"].endswith("comparison.json") and prov["name"] == "tiny"
    assert prov["trials"] == {"ARFTC": 1, "RAC": 1}
    table = json.loads(raw)
    for name in ("ARFTC", "RAC"):
        c, row = doc["controllers"][name], table["rows"][f"{name} (tuned)"]
        best = json.loads((compare_dir / name / "best.json").read_text())
        assert c["type"] == name
        assert c["constants"] == best["best"] == row["best"]
        assert c["training_value"] == best["value"]
        assert c["held_out_mean"] == row["mean"] and c["held_out_ci95"] == row["ci95"]
        assert c["held_out_worst"] == row["worst"]
        assert c["held_out_max_abs_u"] == row["max_abs_u"]
        assert c["sign_neutral"] is row["sign_neutral"]
    assert (
        doc["controllers"]["ARFTC"]["sign_neutral"]
        and not doc["controllers"]["RAC"]["sign_neutral"]
    )
    # written to a file and read back: the same constants as from the directory
    path = write_tuned_record(compare_dir, tmp_path / "tuned.toml")
    a, b = load_tuned(path), load_tuned(compare_dir)
    assert a is not None and b is not None
    assert {k: v.constants for k, v in a.controllers.items()} == {
        k: v.constants for k, v in b.controllers.items()
    }
    assert a.for_type("RAC").held_out_ci95 == tuple(table["rows"]["RAC (tuned)"]["ci95"])


def test_a_missing_compare_directory_exits_2(tmp_path):
    (tmp_path / "empty").mkdir()
    res = CliRunner().invoke(
        main,
        ["reproduce", "--out", str(tmp_path / "o"), "--t-final", "2", "--tuned", str(tmp_path / "empty")],
    )  # fmt: skip
    assert res.exit_code == 2 and "comparison.json" in res.output


def test_reproduce_rejects_an_unknown_protocol(tmp_path):
    with pytest.raises(ValueError, match="unknown protocol"):
        reproduce(tmp_path, t_final=1.0, protocols=("nope",))


def test_list_and_show_name_each_constant_set():
    res = CliRunner().invoke(main, ["list"])
    assert res.exit_code == 0
    for label in PRESET_LABELS.values():
        assert label in res.output
    res = CliRunner().invoke(main, ["show", "paper-case2-printed-v1"])
    head = "\n".join(res.output.splitlines()[:3])
    assert "# Description: " in head and PRESET_LABELS["printed"] in head


def test_report_says_when_the_theorem_does_not_cover_a_run(tmp_path):
    """The report's class sentence is computed from each result's meta["outside_class"]."""
    from arftc.report.reproduce import Reproduction, _class_text
    from arftc.simulate.result import Status

    def res(outside):
        return Result(np.zeros(1), {}, Status.OK, None, {}, None, "", {"outside_class": outside})

    rep = Reproduction(out=tmp_path)
    rep.results = {("default", 1, "ARFTC"): res([]), ("default", 2, "ARFTC"): res([])}
    assert _class_text(rep).startswith("Every run's faults lie in the paper's class")
    rep.results[("default", 2, "RAC")] = res(["faults[0] (drift): a drift (rate = 0.2) ..."])
    text = _class_text(rep)
    assert "the theorem does not cover 1 of 3 runs** (Case 2 RAC (`default`))" in text
    assert "faults[0] (drift): a drift (rate = 0.2)" in text


def test_a_run_that_fails_at_its_first_step_gets_a_row_of_nans():
    """--set controller.l=1e308 makes RAC's right-hand side NaN at t = 0: its result has one
    sample, and fault_metrics' ValueError (at least 2 samples) was an internal error."""
    from arftc.report.reproduce import _row
    from arftc.simulate.result import Result, Status

    one = {"z": np.zeros((1, 2)), "u": np.zeros((1, 2)), "theta_hat": np.zeros((1, 3))}
    r = Result(
        t=np.zeros(1), signals={**one, "l": np.ones(1)}, status=Status("diverged"),
        meta={"wall_time": 0.1},
    )  # fmt: skip
    row = _row("printed", 2, "RAC", r, "paper-case2-rac-printed-v1")
    assert row["status"] == "diverged"
    assert math.isnan(row["max_z1_settled"]) and math.isnan(row["max_abs_u2"])
