"""``arftc reproduce``: Cases 1-3 with ARFTC and RAC, two parameter sets, figures, table, report."""

from __future__ import annotations

import csv
import datetime as _dt
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from .._version import __version__
from ..config import apply_overrides, scenario_from_dict, scenario_schema, scenario_to_dict
from ..config.errors import split_key_path, walk
from ..controllers.rac import RACParameters
from ..metrics import fault_metrics
from ..scenarios.paper import paper_scenario
from ..scenarios.scenario import Scenario
from ..simulate.integrate import SimulationOptions
from ..simulate.result import Result
from .figures import figure1, figure2, figure_comparison

__all__ = ["Reproduction", "reproduce", "scenarios"]

CONTROLLERS = ("ARFTC", "RAC")
CASES = (1, 2, 3)
ONSET = 30.0
#: columns of the metrics table: (key, header, format)
COLUMNS = (
    ("preset", "preset", "{}"),
    ("case", "case", "{}"),
    ("controller", "controller", "{}"),
    ("status", "status", "{}"),
    ("max_z1_settled", "max abs z1 (t>=5)", "{:.4f}"),
    ("rms_z1_settled", "RMS z1 (t>=5)", "{:.4f}"),
    ("max_z1_before", "max abs z1 [5,30)", "{:.4f}"),
    ("post_fault_peak", "peak abs z1 [30,40]", "{:.4f}"),
    ("rms_z1_after", "RMS z1 [30,60]", "{:.4f}"),
    ("recovery_time", "recovery (s, 0.05)", "{:.2f}"),
    ("iae", "IAE", "{:.3f}"),
    ("itae", "ITAE", "{:.2f}"),
    ("control_energy", "control energy", "{:.4g}"),
    ("max_abs_u1", "max abs u1", "{:.3g}"),
    ("max_abs_u2", "max abs u2", "{:.3g}"),
    ("max_abs_theta_hat", "max abs thetahat", "{:.3g}"),
    ("max_l", "max l", "{:.3g}"),
    ("max_abs_k", "max abs k", "{:.3g}"),
    ("wall_time", "wall (s)", "{:.2f}"),
)


def scenarios(
    presets: tuple[str, ...], options: SimulationOptions, overrides: dict[str, Any]
) -> dict[tuple[str, int, str], Scenario]:
    """The runs' scenarios; each override (a scenario key path) applies to every run whose
    scenario has that key (``controller.l`` only to RAC, ``controller.c`` to both)."""
    root, out, used = scenario_schema(), {}, set()
    for preset in presets:
        for case in CASES:
            for ctrl in CONTROLLERS:
                sc = paper_scenario(case, preset, controller=ctrl, options=options)
                if overrides:
                    doc = scenario_to_dict(sc)
                    mine = {k: v for k, v in overrides.items() if _names_key(k, doc, root)}
                    used |= set(mine)
                    sc = scenario_from_dict(apply_overrides(doc, mine), source=f"--set ({sc.id})")
                out[(preset, case, ctrl)] = sc
    unused = {k: v for k, v in overrides.items() if k not in used}
    if unused:  # names no key of any run: the reason is that of the first run
        apply_overrides(scenario_to_dict(next(iter(out.values()))), unused)
    return out


def _names_key(key: str, doc: dict[str, Any], root: dict[str, Any]) -> bool:
    segs = split_key_path(key)
    return bool(segs) and walk(segs, doc, root)[0] is not None


@dataclass
class Reproduction:
    """Everything ``arftc reproduce`` produced."""

    out: Path
    results: dict[tuple[str, int, str], Result] = field(default_factory=dict)
    rows: list[dict[str, Any]] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    claims: list[dict[str, Any]] = field(default_factory=list)
    wall_time: float = 0.0


def _row(preset: str, case: int, ctrl: str, r: Result) -> dict[str, Any]:
    onset = ONSET if case in (2, 3) else None
    fm = fault_metrics(
        r.t,
        r.z1,
        r["u"],
        onset,
        settle=5.0,
        peak_window=10.0,
        recovery_threshold=0.05,
        theta_hat=r["theta_hat"],
        l=r["l"],
        k=r.signals.get("k"),
    ).as_dict()
    return {
        "preset": preset,
        "case": case,
        "controller": ctrl,
        "status": r.status.value,
        **fm,
        "wall_time": r.meta["wall_time"],
    }


def reproduce(
    out: str | Path,
    *,
    t_final: float = 60.0,
    presets: tuple[str, ...] = ("default", "printed"),
    overrides: dict[str, Any] | None = None,
    progress: Any = None,
) -> Reproduction:
    """Run the paper's comparison and write figures, results, table and ``report.md`` under ``out``.

    Parameters
    ----------
    out : path
    t_final : float
        Horizon (the paper's 60 s; shorter for quick checks; the fault is at 30 s).
    presets : tuple of str
        Parameter sets: ``"default"`` (tuned) and ``"printed"`` (eq. 64 where usable).
    overrides : dict
        Scenario key paths -> values (``{"controller.c": [2, 12], "controller.l": 2.0}``),
        applied to every run whose scenario has the key (see :func:`scenarios`).
    """
    wall0 = time.perf_counter()
    out = Path(out)
    (out / "results").mkdir(parents=True, exist_ok=True)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    ov = overrides or {}
    rep = Reproduction(out)
    runs = scenarios(presets, SimulationOptions(t_final=t_final, dt=0.01), ov)
    params = {(p, c): runs[(p, 1, c)].controller.params for p in presets for c in CONTROLLERS}
    for preset in presets:
        for case in CASES:
            for ctrl in CONTROLLERS:
                sc = runs[(preset, case, ctrl)]
                r = sc.run()
                rep.results[(preset, case, ctrl)] = r
                rep.files += r.save(out / "results" / sc.id)
                rep.rows.append(_row(preset, case, ctrl, r))
                if progress is not None:
                    progress(
                        f"{sc.id}: {r.status.value}, max|z1|(t>=5) = {rep.rows[-1]['max_z1_settled']:.4f}"
                    )
    for preset in presets:
        sfx = "" if preset == "default" else f"_{preset}"
        R = rep.results
        fig = out / "figures"
        rep.files += figure1(R[(preset, 1, "ARFTC")], fig / f"fig1_output{sfx}")
        rep.files += figure2(R[(preset, 1, "ARFTC")], fig / f"fig2_case1{sfx}")
        for case, name in ((2, "fig3_case2"), (3, "fig4_case3")):
            runs = {c: R[(preset, case, c)] for c in CONTROLLERS}
            rep.files += figure_comparison(runs, fig / f"{name}{sfx}")
            if preset == "default":
                rep.files += figure_comparison(
                    runs, fig / f"{name}_paper_axes", error_ylim=0.2, u_ylim=(-2, 6)
                )
    rep.files += _write_table(rep, out)
    rep.claims = _claims(rep)
    rep.wall_time = time.perf_counter() - wall0
    report = out / "report.md"
    report.write_text(_report(rep, params, t_final, ov))
    rep.files.append(report)
    return rep


def _fmt(v: Any, fmt: str) -> str:
    if isinstance(v, float) and not np.isfinite(v):
        return "-" if np.isnan(v) else "inf"
    return fmt.format(v)


def _write_table(rep: Reproduction, out: Path) -> list[Path]:
    csv_path, md_path = out / "metrics.csv", out / "metrics.md"
    keys = list(rep.rows[0])
    with csv_path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rep.rows)
    md_path.write_text(_markdown_table(rep.rows) + "\n")
    return [csv_path, md_path]


def _markdown_table(rows: list[dict[str, Any]]) -> str:
    head = "| " + " | ".join(h for _, h, _ in COLUMNS) + " |"
    sep = "|" + "|".join("---" for _ in COLUMNS) + "|"
    body = [
        "| " + " | ".join(_fmt(r.get(k, float("nan")), f) for k, _, f in COLUMNS) + " |"
        for r in rows
    ]
    return "\n".join([head, sep, *body])


def _get(rep: Reproduction, preset: str, case: int, ctrl: str, key: str) -> float:
    for r in rep.rows:
        if (r["preset"], r["case"], r["controller"]) == (preset, case, ctrl):
            return float(r[key])
    return float("nan")


def _claims(rep: Reproduction) -> list[dict[str, Any]]:
    """The paper's three claims, judged on the default preset by stated criteria."""
    g = lambda case, ctrl, key: _get(rep, "default", case, ctrl, key)  # noqa: E731
    out = []
    a1 = g(1, "ARFTC", "max_z1_settled")
    out.append(
        {
            "claim": "Case 1 (no failure): y tracks y_r with a small error.",
            "criterion": "ARFTC max|z1| for t >= 5 s below 5% of the reference amplitude (0.05)",
            "holds": bool(a1 < 0.05),
            "numbers": f"ARFTC max|z1| = {a1:.4f}, RMS = {g(1, 'ARFTC', 'rms_z1_settled'):.4f} "
            f"(RAC: max {g(1, 'RAC', 'max_z1_settled'):.4f})",
        }
    )
    pa, pr = g(2, "ARFTC", "post_fault_peak"), g(2, "RAC", "post_fault_peak")
    ma, mr = g(2, "ARFTC", "max_z1_after"), g(2, "RAC", "max_z1_after")
    out.append(
        {
            "claim": "Case 2 (u1 stuck at t = 30 s): ARFTC's error stays close to zero, RAC's deviates markedly.",
            "criterion": "ARFTC peak |z1| after the failure < 0.1 and RAC's at least 3x larger (over [30, 60] s)",
            "holds": bool(ma < 0.1 and mr >= 3 * ma),
            "numbers": f"peak |z1| in [30, 40] s: ARFTC {pa:.4f}, RAC {pr:.4f}; over [30, 60] s: ARFTC {ma:.4f}, "
            f"RAC {mr:.4f} (ratio {mr / ma:.1f}x)",
        }
    )
    a3, r3, r2 = (
        g(3, "ARFTC", "max_z1_after"),
        g(3, "RAC", "rms_z1_after"),
        g(2, "RAC", "rms_z1_after"),
    )
    a3s = g(3, "ARFTC", "max_z1_settled")
    out.append(
        {
            "claim": "Case 3 (failure + disturbances): RAC deteriorates, ARFTC keeps a small error.",
            "criterion": "ARFTC max|z1| (t >= 5 s) < 0.15; RAC's RMS error after the failure larger "
            "than without disturbances (Case 2) and > 3x ARFTC's",
            "holds": bool(a3s < 0.15 and r3 > r2 and r3 > 3 * g(3, "ARFTC", "rms_z1_after")),
            "numbers": f"ARFTC max|z1| (t>=5) = {a3s:.4f}, max over [30,60] = {a3:.4f}; RAC RMS [30,60]: "
            f"Case 3 {r3:.4f} vs Case 2 {r2:.4f}; ARFTC RMS [30,60] Case 3 "
            f"{g(3, 'ARFTC', 'rms_z1_after'):.4f}",
        }
    )
    return out


def _param_table(params: dict[tuple[str, str], Any], presets: tuple[str, ...]) -> str:
    printed = {
        "c": "c1 = 1, '= 12' (read c2)",
        "d": "(d1 z1: OCR 'l^? z1', not printed)",
        "delta": "delta1 = 0.5, '= 5' (read delta2)",
        "gamma_W": "Gamma = diag{0.5 0.5 10 10 55 1 1 1 1 1}",
        "gamma_kappa": "(same Gamma)",
        "gamma_mu": "(same Gamma)",
        "gamma_nu": "(same Gamma)",
        "r_psi": "r_psi = 1.5",
        "sigma_psi": "(not printed; 'mu = 1'?)",
        "sigma0/M_theta": "(not printed)",
        "dynamic gain": "kappa = 0.5, gamma(y) = '16y', l(0) = 1",
        "q": "q = [1 1]^T",
        "k0": "k(0) = 0",
        "theta_hat0": "thetahat(0) = {0 0 0 0 0 0 5 -0.4 0.4 -0.5 0.5}",
        "nussbaum": "N(k) = k^2 cos k",
        "zero_initial_errors": "(not stated)",
    }
    lines = [
        "| constant | paper (eq. 64, as printed) | "
        + " | ".join(f"ARFTC {p}" for p in presets)
        + " |",
        "|---|---|" + "---|" * len(presets),
    ]
    for key, txt in printed.items():
        vals = []
        for p in presets:
            a = params[(p, "ARFTC")]
            if key == "sigma0/M_theta":
                v = f"{a.sigma.sigma0:g} / {a.sigma.M:g}"
            elif key == "dynamic gain":
                g = a.dynamic_gain
                v = f"{g.law}, kappa = {g.kappa:g}, gamma = {g.gamma}, l(0) = {g.l0:g}"
            elif key == "nussbaum":
                v = a.nussbaum.kind
            else:
                v = getattr(a, key)
                v = np.asarray(v).tolist() if isinstance(v, (tuple, list, np.ndarray)) else v
            vals.append(str(v))
        lines.append(f"| {key} | {txt} | " + " | ".join(vals) + " |")
    lines += ["", "| RAC constant | " + " | ".join(presets) + " |", "|---|" + "---|" * len(presets)]
    for f in fields(RACParameters):
        vals = []
        for p in presets:
            v = getattr(params[(p, "RAC")], f.name)
            vals.append(str(np.asarray(v).tolist() if isinstance(v, (tuple, list)) else v))
        lines.append(f"| {f.name} | " + " | ".join(vals) + " |")
    return "\n".join(lines)


def _report(
    rep: Reproduction, params: dict[tuple[str, str], Any], t_final: float, ov: dict[str, Any]
) -> str:
    presets = tuple(dict.fromkeys(r["preset"] for r in rep.rows))
    g = lambda p, case, ctrl, key: _get(rep, p, case, ctrl, key)  # noqa: E731
    u2 = g("default", 2, "ARFTC", "max_abs_u2")
    claims = "\n".join(
        f"{i + 1}. **{c['claim']}** Criterion: {c['criterion']}. "
        f"**{'Holds' if c['holds'] else 'Does not hold'}.** {c['numbers']}."
        for i, c in enumerate(rep.claims)
    )
    not_held = [c for c in rep.claims if not c["holds"]]
    why = ""
    if not_held:
        why = (
            "\nWhere a claim does not hold, the numbers above are the evidence: the RAC baseline was not "
            "retuned to lose (it has the same shared constants as ARFTC, see the fairness rule). In Case 3 "
            "the RAC error after the failure is dominated by the re-adaptation of rhohat towards "
            "1/kappa_0 after the stuck failure (a burst near t = 41 s), which the disturbances do not "
            "make larger; the paper's Fig. 4 shows RAC worse with disturbances, our runs show it equally "
            "bad with and without them.\n"
        )
    figs = []
    for p in presets:
        sfx = "" if p == "default" else f"_{p}"
        figs.append(f"### Parameter set `{p}`\n")
        for name, cap in (
            ("fig1_output", "Fig. 1: plant output and reference (Case 1, ARFTC)"),
            ("fig2_case1", "Fig. 2: Case 1 control signals (a) and tracking error (b), ARFTC"),
            (
                "fig3_case2",
                "Fig. 3: Case 2, ARFTC vs RAC: tracking error (a), control signals (b, c), "
                "Nussbaum argument k and rhohat (d)",
            ),
            ("fig4_case3", "Fig. 4: Case 3 (Case 2 + disturbances), ARFTC vs RAC"),
        ):
            figs.append(f"![{cap}](figures/{name}{sfx}.png)\n\n*{cap}.*\n")
    figs.append(
        "### The paper's axes\n\nFigs. 3 and 4 redrawn on the paper's printed axes (error +-0.2, control 0..6; "
        "here -2..6):\n\n![Fig. 3 on the paper's axes](figures/fig3_case2_paper_axes.png)\n\n"
        "![Fig. 4 on the paper's axes](figures/fig4_case3_paper_axes.png)\n"
    )
    tables = "\n\n".join(
        f"### `{p}`\n\n" + _markdown_table([r for r in rep.rows if r["preset"] == p])
        for p in presets
    )
    ov_txt = ", ".join(f"`{k} = {v}`" for k, v in ov.items()) or "none"
    return f"""# Reproduction of Wu et al. (2014), Sect. 4: ARFTC vs RAC

Produced by `arftc reproduce` (arftc {__version__}) on {_dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")};
horizon {t_final:g} s, output grid 0.01 s, CVODES (Adams, rtol 1e-6, atol 1e-8); {len(rep.results)} runs in
{rep.wall_time:.1f} s. Overrides: {ov_txt}. Every run's full result (NPZ, MAT, CSV, JSON with its whole
configuration) is under `results/`; the table below is also in `metrics.csv` and `metrics.md`.

Plant (eq. 63, readings of the guide): a1 = 1.2, a2 = -1, a3 = 1, a4 = -1, b = (1, 0.3),
beta_k = 1 + |y cos y|, f1 = 3 y^2, f2 = y^3, F(y) = [[0, 0], [0, y]]; the a-terms are part of the
unknown functions learned by the RBF networks (25 nodes on [-4, 4], width 1, for each of f1, f2).
y_r = sin(0.5 t), x(0) = (0, 1). Case 2: u1 stuck at 6 + 2 (0.5 sin t) from t = 30 s. Case 3: Case 2 plus
Delta_1 = 0.5 sin 3t, Delta_2 = 0.3 sin 5t.

## The paper's claims

Judged on the `default` parameter set:

{claims}
{why}
## Metrics

Windows: "settled" = t >= 5 s; "before" = [5, 30) s; "after" = [30, end]; post-fault peak over [30, 40] s;
recovery = time after 30 s until |z1| stays below 0.05. IAE and ITAE over the whole run; control energy =
integral of sum_k u_k^2.

{tables}

## Parameters and how they map to the paper's printed values

{_param_table(params, presets)}

**Fairness rule.** The paper says only that "the controller parameters were chosen such that the control
input profiles would be comparable". Rule used here: every design constant the two schemes share (c_i,
d_i, the Gamma blocks, q, thetahat(0)) takes the SAME value in RAC as in ARFTC; RAC's own constants are
its known control sign (+1), rhohat(0) = 0.77 = 1/(b1 + b2) (the healthy 1/kappa_0, which favours RAC),
gamma_rho = 1 and a constant observer gain l = 3 (with l = 1 the RAC loop was poorly damped). Before the
failure the two control profiles are of the same size (Case 1: max |u| ARFTC {g("default", 1, "ARFTC", "max_abs_u1"):.3g},
RAC {g("default", 1, "RAC", "max_abs_u1"):.3g}, both dominated by the start-up). Change any constant with
`arftc reproduce --set controller.c=[2.0,12.0] --set controller.l=2.0` (a key applies to every run whose\nscenario has it: `controller.l` only to RAC).

**Why two parameter sets.** `printed` uses eq. (64) where it can be used: k(0) = 0, delta2 = 5, gamma(y) =
16 y^2 (the printed "16y" would be negative for y < 0), Gamma's trailing 1s for the failure parameters and
thetahat(0) mapped onto kappa_0, mu, nu (the printed vectors have 10 and 11 entries, carried over from a
linearly parameterised design; our theta has 55). From k(0) = 0 the Nussbaum gain must first sweep through
N(k) > 0 (positive feedback, since b > 0): the start-up transient reaches |z1| ~ 2 and |u| ~ 10^3-10^4 and
l ~ 150 with 16 y^2, and with the small failure-parameter gains (1) the fault is compensated slowly
(Case 2 max|z1| after the failure {g(presets[-1], 2, "ARFTC", "max_z1_after"):.3f}). `default` starts the gain at k(0) = pi (N < 0,
the stabilising side for b > 0, reading guide sect. 9), matches z2(0) = 0, uses gamma(y) = y^2 and
Gamma_mu = Gamma_nu = 55; that is what makes the small errors of the `default` table.

**Where the paper's figures cannot be matched.** After u1 sticks at 6 + sin t, the healthy actuator has
b2 = 0.3: cancelling b1 beta(y) (6 + sin t) needs |u2| of roughly 17-23, and we measured max |u2| = {u2:.1f}
(ARFTC, Case 2). The paper's 0..6 control axis in Figs. 3-4 cannot hold for this plant as printed (see
the paper-axes figures, where u2 leaves the frame). Likewise the paper's error axis of +-0.2 holds for
ARFTC but not for RAC here (RAC's burst reaches {g("default", 2, "RAC", "max_z1_after"):.2f}).

## Figures

{chr(10).join(figs)}
"""
