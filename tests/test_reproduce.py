"""`arftc reproduce` end to end.

The fast run uses the `default` preset (the claims are judged on it) and a short horizon (33 s)
that still contains the failure at 30 s: its files, table and figures, and each claim's verdict
re-derived from ``metrics.csv`` (and the table from the saved results). Over 33 s the
post-failure windows are [30, 33] s, which hold the first RAC deviation after the failure but
not its later burst (near t = 41 s), so the slow tests run the README's main job as it is
(``arftc reproduce``: 60 s, both presets) and assert its files, its 12-row table and the paper's
verdicts at its own horizon.
"""

from __future__ import annotations

import csv
import json
import math
import re

import numpy as np
import pytest
from click.testing import CliRunner
from matplotlib.image import imread

from arftc.cli import main
from arftc.metrics import fault_metrics
from arftc.plots import DOUBLE_COLUMN, DPI, SINGLE_COLUMN
from arftc.report.reproduce import CLAIMS, evaluate_claim
from arftc.simulate.result import Result

CLAIM_IDS = ("case1-tracking", "case2-stuck", "case3-disturbances")
# verdicts on the default preset, (33 s, 60 s); measured numbers in the comments of _derive
EXPECTED = {
    "case1-tracking": ("holds", "holds"),
    "case2-stuck": ("holds", "holds"),
    "case3-disturbances": ("does not hold", "does not hold"),
}


def _invoke(out, *args):
    res = CliRunner().invoke(main, ["reproduce", "--out", str(out), *args])
    assert res.exit_code == 0, res.output
    return out, res.output


@pytest.fixture(scope="module")
def repro(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    return _invoke(
        out, "--t-final", "33", "--preset", "default", "--set", "controller.gamma_rho=1.0"
    )


@pytest.fixture(scope="module")
def repro_60(tmp_path_factory):
    """The README's main job: ``arftc reproduce`` with its defaults (60 s, both presets)."""
    return _invoke(tmp_path_factory.mktemp("repro60"))


def _table(out) -> dict[tuple[str, int, str], dict[str, str]]:
    with (out / "metrics.csv").open() as fh:
        return {(r["preset"], int(r["case"]), r["controller"]): r for r in csv.DictReader(fh)}


def _derive(cid: str, table) -> tuple[str, dict[str, float]]:
    """The claim's verdict from metrics.csv, by the criterion the issue states (not the library's
    evaluator), and the cells it uses."""

    def c(case: int, ctrl: str, metric: str) -> float:
        return float(table[("default", case, ctrl)][metric])

    if cid == "case1-tracking":  # measured 0.0127 (33 s and 60 s)
        cells = {"arftc_max": c(1, "ARFTC", "max_z1_settled")}
        ok = cells["arftc_max"] < 0.05
    elif cid == "case2-stuck":  # 33 s: ARFTC 0.0193, RAC 0.435; 60 s: 0.0567, 2.86
        cells = {
            "arftc_after": c(2, "ARFTC", "max_z1_after"),
            "rac_after": c(2, "RAC", "max_z1_after"),
        }
        ok = cells["arftc_after"] < 0.1 and cells["rac_after"] >= 3 * cells["arftc_after"]
    else:  # 33 s: RAC RMS after 0.2015 (Case 3) vs 0.2362 (Case 2); 60 s: 0.2887 vs 0.3110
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


def _claims(out) -> dict[str, dict]:
    doc = json.loads((out / "claims.json").read_text())
    assert doc["preset"] == "default"
    return {c["id"]: c for c in doc["claims"]}


def _check_claim(out, output, cid: str, t_final: float, expected: str) -> None:
    claims, table = _claims(out), _table(out)
    assert tuple(claims) == CLAIM_IDS
    c = claims[cid]
    derived, cells = _derive(cid, table)
    # every measured number is the table's cell, unrounded
    for name, m in c["measured"].items():
        row = table[(m["preset"], m["case"], m["controller"])]
        assert m["value"] == float(row[m["metric"]]), (cid, name)
    for name, v in cells.items():
        assert c["measured"][name]["value"] == v, (cid, name)
    # each condition re-evaluated from its own recorded sides
    for cond in c["conditions"]:
        assert cond["left_value"] == c["measured"][cond["left"]]["value"]
        rhs = cond["factor"] * (c["measured"][cond["right"]]["value"] if cond["right"] else 1.0)
        assert cond["right_value"] == rhs
    assert c["verdict"] == derived == expected, (cid, c["verdict"], derived, cells)
    # the windows the criterion states are those of the horizon
    assert f"{t_final:g}] s" in c["criterion"]
    # report and console say the same verdict with the same numbers
    text = (out / "report.md").read_text()
    i = CLAIM_IDS.index(cid) + 1
    line = next(ln for ln in text.splitlines() if ln.startswith(f"{i}. **"))
    assert f"**{c['statement']}** Criterion: {c['criterion']}." in line
    assert f"**{c['verdict'].capitalize()}.** {c['numbers']}." in line
    for v in cells.values():
        assert f"{v:.4f}" in c["numbers"]
    assert f"[{c['verdict']}] {cid}: {c['statement']} {c['numbers']}" in output


@pytest.mark.parametrize("cid", CLAIM_IDS)
def test_claim_verdict_follows_from_the_table(repro, cid):
    out, output = repro
    _check_claim(out, output, cid, 33.0, EXPECTED[cid][0])


@pytest.mark.slow
@pytest.mark.parametrize("cid", CLAIM_IDS)
def test_paper_horizon_verdicts(repro_60, cid):
    """The paper's 60 s horizon (the claims are judged on the default preset)."""
    out, output = repro_60
    _check_claim(out, output, cid, 60.0, EXPECTED[cid][1])
    assert "the horizon here is" not in (out / "report.md").read_text()


def test_claim_cells_follow_from_the_saved_results(repro):
    """The table cells the claims use, recomputed from the saved NPZ results."""
    out, _ = repro
    table = _table(out)
    used = {
        (m["case"], m["controller"]) for c in _claims(out).values() for m in c["measured"].values()
    }
    for case, ctrl in sorted(used):
        sfx = "" if ctrl == "ARFTC" else "-rac"
        r = Result.load(out / "results" / f"paper-case{case}{sfx}-v1.npz")
        fm = fault_metrics(r.t, r.z1, r["u"], 30.0 if case > 1 else None).as_dict()
        row = table[("default", case, ctrl)]
        for key in (
            "max_z1_settled",
            "rms_z1_settled",
            "max_z1_after",
            "rms_z1_after",
            "post_fault_peak",
        ):
            want, got = fm[key], float(row[key])
            assert (math.isnan(want) and math.isnan(got)) or got == pytest.approx(
                want, rel=1e-12
            ), (case, ctrl, key)


def test_case3_explanation_numbers_come_from_the_runs(repro):
    out, _ = repro
    text = (out / "report.md").read_text()
    m = re.search(r"a burst to \|z1\| = ([0-9.]+) at t = ([0-9.]+) s", text)
    assert m, "claim 3 does not hold at 33 s, so its explanation is in the report"
    r = Result.load(out / "results" / "paper-case3-rac-v1.npz")
    after = r.t >= 30.0
    i = int(np.argmax(np.abs(r.z1[after])))
    assert m.group(1) == f"{abs(r.z1[after][i]):.2f}" and m.group(2) == f"{r.t[after][i]:.1f}"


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
        cell = lambda preset, case, ctrl, metric: cells.get((case, ctrl, metric), 0.0)  # noqa: E731
        return [evaluate_claim(c, cell, 60.0)["verdict"] for c in CLAIMS]

    assert verdicts() == ["holds"] * 3
    assert verdicts({(1, "ARFTC", "max_z1_settled"): 0.05})[0] == "does not hold"  # strict <
    assert verdicts({(2, "RAC", "max_z1_after"): 0.187})[1] == "does not hold"  # < 3 x 0.0625
    assert verdicts({(2, "RAC", "max_z1_after"): 0.1875})[1] == "holds"  # >= 3 x, exactly
    assert verdicts({(2, "RAC", "rms_z1_after"): 0.4})[2] == "does not hold"  # not worse
    assert verdicts({(3, "RAC", "rms_z1_after"): 0.05, (2, "RAC", "rms_z1_after"): 0.01})[2] == (
        "does not hold"
    )  # not 3x ARFTC
    assert verdicts({(3, "ARFTC", "max_z1_settled"): float("nan")})[2] == "not evaluated"


def _check_files(out, presets) -> None:
    for p in ("report.md", "metrics.csv", "metrics.md", "claims.json"):
        assert (out / p).stat().st_size > 0
    for preset in presets:
        preset_sfx = "" if preset == "default" else f"_{preset}"
        for name in ("fig1_output", "fig2_case1", "fig3_case2", "fig4_case3"):
            for ext in ("png", "pdf"):
                assert (out / "figures" / f"{name}{preset_sfx}.{ext}").stat().st_size > 1000
    sfxs = {"default": ("", "-rac"), "printed": ("-printed", "-rac-printed")}
    for case in (1, 2, 3):
        for sfx in (x for p in presets for x in sfxs[p]):
            for ext in ("npz", "mat", "csv", "json"):
                assert (out / "results" / f"paper-case{case}{sfx}-v1.{ext}").exists()


def _check_table(out, presets) -> None:
    with (out / "metrics.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    keys = {(r["preset"], r["case"], r["controller"]) for r in rows}
    assert len(rows) == len(keys) == 6 * len(presets)
    assert keys == {(p, str(c), k) for p in presets for c in (1, 2, 3) for k in ("ARFTC", "RAC")}
    md = (out / "metrics.md").read_text().strip().splitlines()
    assert len(md) == 2 + 6 * len(presets)


def test_every_file_exists(repro):
    _check_files(repro[0], ("default",))


def test_metrics_table_has_one_row_per_case_and_controller(repro):
    _check_table(repro[0], ("default",))


@pytest.mark.slow
def test_main_job_writes_every_file_and_the_full_table(repro_60):
    """Both presets: 12 runs, figures of both, the 12-row table."""
    _check_files(repro_60[0], ("default", "printed"))
    _check_table(repro_60[0], ("default", "printed"))


def test_report_embeds_figures_and_states_claims(repro):
    out, output = repro
    text = (out / "report.md").read_text()
    for name in ("fig1_output.png", "fig2_case1.png", "fig3_case2.png", "fig4_case3.png"):
        assert f"figures/{name}" in text
    assert text.count("Criterion:") == 3
    assert "Fairness rule" in text and "controller.gamma_rho = 1.0" in text
    assert "claims.json" in text and "the horizon here is 33 s" in text
    assert sum(f"] {cid}: " in output for cid in CLAIM_IDS) == 3


def test_figures_have_the_stated_size(repro):
    out, _ = repro
    for name, width in (("fig1_output", SINGLE_COLUMN), ("fig3_case2", DOUBLE_COLUMN)):
        img = imread(out / "figures" / f"{name}.png")
        assert img.shape[1] == round(width * DPI)
        assert img.std() > 0.01  # not blank


def test_bad_override_exits_2():
    res = CliRunner().invoke(
        main, ["reproduce", "--out", "/tmp/never", "--set", "controller.nope=1"]
    )
    assert res.exit_code == 2
    assert "controller.nope" in res.output and "Traceback" not in res.output
