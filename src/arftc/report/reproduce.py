"""``arftc reproduce``: Cases 1-3 with ARFTC and RAC, two parameter sets, figures, table, report."""

from __future__ import annotations

import csv
import datetime as _dt
import json
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from .._version import __version__
from ..config import apply_overrides, scenario_from_dict, scenario_schema, scenario_to_dict
from ..config.errors import split_key_path, walk
from ..controllers.rac import RACParameters
from ..core.files import atomic_path, write_text_atomic
from ..metrics import fault_metrics
from ..scenarios.paper import paper_scenario
from ..scenarios.scenario import Scenario
from ..simulate.integrate import SimulationOptions
from ..simulate.result import Result
from .figures import figure1, figure2, figure_comparison

__all__ = ["CLAIMS", "Claim", "Reproduction", "evaluate_claim", "reproduce", "scenarios"]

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
    rep.claims = _claims(rep, t_final)
    rep.files.append(_write_claims(rep, out, t_final))
    rep.wall_time = time.perf_counter() - wall0
    report = out / "report.md"
    write_text_atomic(report, _report(rep, params, t_final, ov))
    rep.files.append(report)
    return rep


def _fmt(v: Any, fmt: str) -> str:
    if isinstance(v, float) and not np.isfinite(v):
        return "-" if np.isnan(v) else "inf"
    return fmt.format(v)


def _write_table(rep: Reproduction, out: Path) -> list[Path]:
    csv_path, md_path = out / "metrics.csv", out / "metrics.md"
    keys = list(rep.rows[0])
    with atomic_path(csv_path) as tmp, tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rep.rows)
    write_text_atomic(md_path, _markdown_table(rep.rows) + "\n")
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


#: the report's metric names and the windows they cover, for criteria and claims.json
_METRIC_LABELS = {
    "max_z1_settled": ("max|z1|", "[5, {T}] s"),
    "rms_z1_settled": ("RMS z1", "[5, {T}] s"),
    "max_z1_after": ("max|z1|", "[30, {T}] s"),
    "rms_z1_after": ("RMS z1", "[30, {T}] s"),
    "post_fault_peak": ("peak |z1|", "[30, {T40}] s"),
}
_OPS = {
    "<": lambda a, b: a < b,
    "<=": lambda a, b: a <= b,
    ">": lambda a, b: a > b,
    ">=": lambda a, b: a >= b,
}
#: the preset the paper's claims are judged on
CLAIM_PRESET = "default"


@dataclass(frozen=True)
class Claim:
    """One of the paper's claims with a criterion on rows of the metrics table.

    ``quantities`` names the table cells used, ``name -> (case, controller, metric)`` of the
    ``default`` preset. Each condition ``(left, op, factor, right)`` reads
    ``left op factor * right`` (``right`` a quantity name) or ``left op factor`` (``right`` is
    ``None``). The claim holds when every condition does; a NaN cell makes it ``not evaluated``.
    ``numbers(values, windows)`` renders the measured values (``name -> float``) for the report,
    ``windows`` giving each metric's window at the run's horizon (``"[30, 60] s"``).
    """

    id: str
    statement: str
    quantities: dict[str, tuple[int, str, str]]
    conditions: tuple[tuple[str, str, float, str | None], ...]
    rationale: str
    numbers: Any


CLAIMS = (
    Claim(
        id="case1-tracking",
        statement="Case 1 (no failure): y tracks y_r with a small error.",
        quantities={
            "arftc_max": (1, "ARFTC", "max_z1_settled"),
            "arftc_rms": (1, "ARFTC", "rms_z1_settled"),
            "rac_max": (1, "RAC", "max_z1_settled"),
        },
        conditions=(("arftc_max", "<", 0.05, None),),
        rationale="0.05 is 5% of the reference amplitude",
        numbers=lambda v, w: (
            f"ARFTC max|z1| = {v['arftc_max']:.4f}, RMS = {v['arftc_rms']:.4f} "
            f"(RAC: max {v['rac_max']:.4f})"
        ),
    ),
    Claim(
        id="case2-stuck",
        statement="Case 2 (u1 stuck at t = 30 s): ARFTC's error stays close to zero, RAC's "
        "deviates markedly.",
        quantities={
            "arftc_peak": (2, "ARFTC", "post_fault_peak"),
            "rac_peak": (2, "RAC", "post_fault_peak"),
            "arftc_after": (2, "ARFTC", "max_z1_after"),
            "rac_after": (2, "RAC", "max_z1_after"),
        },
        conditions=(
            ("arftc_after", "<", 0.1, None),
            ("rac_after", ">=", 3.0, "arftc_after"),
        ),
        rationale="the error after the failure, where the paper's Fig. 3 shows RAC's deviation",
        numbers=lambda v, w: (
            f"peak |z1| in {w['post_fault_peak']}: ARFTC {v['arftc_peak']:.4f}, RAC "
            f"{v['rac_peak']:.4f}; over {w['max_z1_after']}: ARFTC {v['arftc_after']:.4f}, "
            f"RAC {v['rac_after']:.4f} (ratio {v['rac_after'] / v['arftc_after']:.1f}x)"
        ),
    ),
    Claim(
        id="case3-disturbances",
        statement="Case 3 (failure + disturbances): RAC deteriorates, ARFTC keeps a small error.",
        quantities={
            "arftc_max": (3, "ARFTC", "max_z1_settled"),
            "arftc_after": (3, "ARFTC", "max_z1_after"),
            "arftc_rms_after": (3, "ARFTC", "rms_z1_after"),
            "rac_rms_after": (3, "RAC", "rms_z1_after"),
            "rac_rms_after_case2": (2, "RAC", "rms_z1_after"),
        },
        conditions=(
            ("arftc_max", "<", 0.15, None),
            ("rac_rms_after", ">", 1.0, "rac_rms_after_case2"),
            ("rac_rms_after", ">", 3.0, "arftc_rms_after"),
        ),
        rationale="RAC worse with the disturbances than without them (Case 2), and well above ARFTC",
        numbers=lambda v, w: (
            f"ARFTC max|z1| (t>=5) = {v['arftc_max']:.4f}, max over {w['max_z1_after'][:-2]} = "
            f"{v['arftc_after']:.4f}; RAC RMS {w['rms_z1_after'][:-2]}: Case 3 "
            f"{v['rac_rms_after']:.4f} vs Case 2 {v['rac_rms_after_case2']:.4f}; ARFTC RMS "
            f"{w['rms_z1_after'][:-2]} Case 3 {v['arftc_rms_after']:.4f}"
        ),
    ),
)


def _windows(t_final: float) -> dict[str, str]:
    """Each claim metric's window at horizon ``t_final``, e.g. ``"[30, 60] s"``."""
    T, T40 = f"{t_final:g}", f"{min(40.0, t_final):g}"
    return {k: w.format(T=T, T40=T40) for k, (_, w) in _METRIC_LABELS.items()}


def _label(case: int, ctrl: str, metric: str, t_final: float) -> str:
    return f"{ctrl} Case {case} {_METRIC_LABELS[metric][0]} over {_windows(t_final)[metric]}"


def evaluate_claim(
    claim: Claim, cell: Any, t_final: float, preset: str = CLAIM_PRESET
) -> dict[str, Any]:
    """The verdict of ``claim`` on the table (``cell(preset, case, ctrl, metric) -> float``).

    Returns the machine-readable record written to ``claims.json``: id, statement, the criterion
    (text rendered from the conditions), each condition with both sides' values and its own
    verdict, the measured cells and the claim's verdict (``holds``, ``does not hold`` or
    ``not evaluated`` when a cell is NaN).
    """
    measured = {
        name: {
            "preset": preset,
            "case": case,
            "controller": ctrl,
            "metric": metric,
            "label": _label(case, ctrl, metric, t_final),
            "value": cell(preset, case, ctrl, metric),
        }
        for name, (case, ctrl, metric) in claim.quantities.items()
    }
    values = {name: m["value"] for name, m in measured.items()}
    conds, texts = [], []
    for left, op, factor, right in claim.conditions:
        lhs = values[left]
        rhs = factor * values[right] if right is not None else factor
        rtxt = (
            measured[right]["label"]
            if right is not None and factor == 1.0
            else f"{factor:g} x {measured[right]['label']}"
            if right is not None
            else f"{factor:g}"
        )
        texts.append(f"{measured[left]['label']} {op} {rtxt}")
        ok = bool(np.isfinite(lhs) and np.isfinite(rhs) and _OPS[op](lhs, rhs))
        conds.append(
            {
                "left": left,
                "op": op,
                "factor": factor,
                "right": right,
                "left_value": lhs,
                "right_value": rhs,
                "holds": ok,
            }
        )
    finite = all(np.isfinite(v) for v in values.values())
    verdict = (
        "not evaluated"
        if not finite
        else "holds"
        if all(c["holds"] for c in conds)
        else "does not hold"
    )
    return {
        "id": claim.id,
        "statement": claim.statement,
        "criterion": " and ".join(texts) + f" ({claim.rationale})",
        "conditions": conds,
        "measured": measured,
        "verdict": verdict,
        "numbers": claim.numbers(values, _windows(t_final))
        if finite
        else "a metric is NaN (a run failed early)",
    }


def _claims(rep: Reproduction, t_final: float) -> list[dict[str, Any]]:
    """The paper's three claims, judged on the default preset by the criteria in :data:`CLAIMS`."""
    return [evaluate_claim(c, lambda *key: _get(rep, *key), t_final) for c in CLAIMS]


def _strict_json(v: Any) -> Any:
    """``v`` with non-finite floats as ``None`` (strict JSON has no NaN or inf)."""
    if isinstance(v, dict):
        return {k: _strict_json(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_strict_json(x) for x in v]
    if isinstance(v, float) and not np.isfinite(v):
        return None
    return v


def _write_claims(rep: Reproduction, out: Path, t_final: float) -> Path:
    path = out / "claims.json"
    doc = {"preset": CLAIM_PRESET, "t_final": t_final, "claims": rep.claims}
    write_text_atomic(path, json.dumps(_strict_json(doc), indent=2, allow_nan=False) + "\n")
    return path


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


def _case3_explanation(rep: Reproduction) -> str:
    """Why claim 3 fails, with RAC's post-failure peak (value, time) taken from the runs."""
    peaks = {}
    for case in (2, 3):
        r = rep.results[(CLAIM_PRESET, case, "RAC")]
        after = r.t >= ONSET
        i = int(np.argmax(np.abs(r.z1[after])))
        peaks[case] = (float(np.abs(r.z1[after][i])), float(r.t[after][i]))
    r3 = _get(rep, CLAIM_PRESET, 3, "RAC", "rms_z1_after")
    r2 = _get(rep, CLAIM_PRESET, 2, "RAC", "rms_z1_after")
    (p3, t3), (p2, t2) = peaks[3], peaks[2]
    return (
        "In Case 3 the RAC error after the failure is dominated by the re-adaptation of rhohat "
        f"towards 1/kappa_0 after the stuck failure (a burst to |z1| = {p3:.2f} at t = {t3:.1f} s; "
        f"Case 2: {p2:.2f} at t = {t2:.1f} s), which the disturbances do not make larger; the "
        "paper's Fig. 4 shows RAC worse with disturbances, our runs show RAC's RMS error after the "
        f"failure at {r3:.4f} with them and {r2:.4f} without (ratio {r3 / r2:.2f})."
    )


def _report(
    rep: Reproduction, params: dict[tuple[str, str], Any], t_final: float, ov: dict[str, Any]
) -> str:
    presets = tuple(dict.fromkeys(r["preset"] for r in rep.rows))
    g = lambda p, case, ctrl, key: _get(rep, p, case, ctrl, key)  # noqa: E731
    u2 = g("default", 2, "ARFTC", "max_abs_u2")
    claims = "\n".join(
        f"{i + 1}. **{c['statement']}** Criterion: {c['criterion']}. "
        f"**{c['verdict'].capitalize()}.** {c['numbers']}."
        for i, c in enumerate(rep.claims)
    )
    not_held = [c for c in rep.claims if c["verdict"] != "holds"]
    why = ""
    if not_held:
        why = (
            "\nWhere a claim does not hold, the numbers above are the evidence: the RAC baseline was not "
            "retuned to lose (it has the same shared constants as ARFTC, see the fairness rule)."
        )
        if any(
            c["id"] == "case3-disturbances" and c["verdict"] == "does not hold" for c in not_held
        ):
            why += " " + _case3_explanation(rep)
        why += "\n"
    horizon_note = (
        ""
        if t_final >= 60.0
        else f"; the horizon here is {t_final:g} s, shorter than the paper's 60 s, so every window "
        f"ends at {t_final:g} s and the verdicts are about these shorter windows"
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

Judged on the `{CLAIM_PRESET}` parameter set by the criteria below (the same records, with every
number and verdict, are in `claims.json`){horizon_note}:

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
