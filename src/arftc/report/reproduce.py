"""``arftc reproduce``: the paper's claims under four protocols (constant sets).

Cases 1-3 with ARFTC and RAC under each protocol of :data:`PROTOCOLS`: ``printed`` (the
paper's eq. 64 where usable), ``default`` (constants tuned by hand), ``gain-matched`` (RAC's
step-1 gain matched to ARFTC's) and ``tuned`` (both tuned with equal effort by
``arftc compare``; its constants come from a record, see :mod:`arftc.report.tuned`). Each of
the paper's claims (:data:`CLAIMS`) gets a verdict per protocol; figures, the metrics table,
``claims.json``, ``diagnostics.json`` and ``report.md``, every number and verdict of whose
text is computed from the runs.
"""

from __future__ import annotations

import csv
import datetime as _dt
import json
import math
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from .._validation import ConfigError
from .._version import __version__
from ..config import apply_overrides, scenario_from_dict, scenario_schema, scenario_to_dict
from ..config.errors import split_key_path, value_at, walk
from ..controllers.kfilter_backstepping import AdaptiveParameters, KFilterBackstepping
from ..controllers.rac import RACParameters
from ..core.files import (
    atomic_path,
    cannot_write,
    check_writable,
    write_json_atomic,
    write_text_atomic,
)
from ..metrics import FaultMetrics, fault_metrics
from ..scenarios.paper import PRESET_LABELS, paper_scenario, step1
from ..scenarios.scenario import Scenario
from ..simulate.integrate import SimulationOptions
from ..simulate.result import DEFAULT_FORMATS, Result
from .figures import (
    FIGURE_FORMATS,
    FIGURE_FORMATS_ALLOWED,
    figure1,
    figure2,
    figure_comparison,
    figure_diagnostics,
)
from .html import write_html_report
from .tuned import HOW_TO, TunedConstants, load_tuned

__all__ = [
    "CLAIMS",
    "PROTOCOLS",
    "PROTOCOL_LABELS",
    "Claim",
    "Reproduction",
    "diagnostics",
    "evaluate_claim",
    "reproduce",
    "scenarios",
]

CONTROLLERS = ("ARFTC", "RAC")
CASES = (1, 2, 3)
ONSET = 30.0
#: the protocols, in the report's order
PROTOCOLS = ("printed", "default", "gain-matched", "tuned")
PROTOCOL_LABELS = {
    "printed": "the paper's printed constants, eq. (64), where usable",
    "default": PRESET_LABELS["default"],
    "gain-matched": PRESET_LABELS["gain-matched"],
    "tuned": "constants tuned with equal effort by `arftc compare` (ARFTC sign-neutral, RAC "
    "told the sign)",
}
#: the paper's printed axes of Figs. 3-4
PAPER_ERROR_AXIS = 0.2
PAPER_U_AXIS = (0.0, 6.0)
#: columns of the metrics table: (key, header, format)
COLUMNS = (
    ("protocol", "protocol", "{}"),
    ("case", "case", "{}"),
    ("controller", "controller", "{}"),
    ("status", "status", "{}"),
    ("max_z1_settled", "max abs z1 (t>=5)", "{:.4f}"),
    ("rms_z1_settled", "RMS z1 (t>=5)", "{:.4f}"),
    ("max_z1_before", "max abs z1 [5,30)", "{:.4f}"),
    ("post_fault_peak", "peak abs z1 [30,40]", "{:.4f}"),
    ("rms_z1_after", "RMS z1 [30,end]", "{:.4f}"),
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


# ---------------------------------------------------------------------------------------------
# Scenarios
# ---------------------------------------------------------------------------------------------


def _suffix(protocol: str) -> str:
    """File-name suffix of a protocol's figures (``default`` has none)."""
    return "" if protocol == "default" else f"_{protocol}"


def _protocol_doc(
    protocol: str, case: int, ctrl: str, options: SimulationOptions, tuned: TunedConstants | None
) -> dict[str, Any]:
    if protocol != "tuned":
        return scenario_to_dict(paper_scenario(case, protocol, controller=ctrl, options=options))
    sc = paper_scenario(case, "default", controller=ctrl, options=options)
    doc = scenario_to_dict(sc)
    tc = tuned.for_type(ctrl) if tuned is not None else None
    if tc is not None:
        doc = apply_overrides(doc, dict(tc.constants))
        what = f"{PROTOCOL_LABELS['tuned']}; {tc.description or tuned.label}"  # type: ignore[union-attr]
    else:
        what = "not in the comparison: the hand-tuned constants"
    doc["id"] = sc.id.replace("-v1", "-tuned-v1")
    doc["description"] = f"Paper example, Case {case}, {ctrl}: {what}"
    return doc


def scenarios(
    protocols: tuple[str, ...],
    options: SimulationOptions,
    overrides: dict[str, Any],
    tuned: TunedConstants | None = None,
) -> dict[tuple[str, int, str], Scenario]:
    """The runs' scenarios; each override (a scenario key path) applies to every run whose
    scenario has that key (``controller.l`` only to RAC, ``controller.c`` to both,
    ``faults[0].value`` to Cases 2 and 3). The
    ``tuned`` protocol is the ``default`` scenarios with the record's constants applied as
    key-path overrides (before the ``overrides``)."""
    root, out, used = scenario_schema(), {}, set()
    for protocol in protocols:
        for case in CASES:
            for ctrl in CONTROLLERS:
                doc = _protocol_doc(protocol, case, ctrl, options, tuned)
                mine = {k: v for k, v in overrides.items() if _names_key(k, doc, root)}
                used |= set(mine)
                if mine:
                    doc = apply_overrides(doc, mine)
                src = f"--set ({doc['id']})" if mine else f"protocol {protocol} ({doc['id']})"
                out[(protocol, case, ctrl)] = scenario_from_dict(doc, source=src)
    unused = {k: v for k, v in overrides.items() if k not in used}
    if unused:  # names no key of any run: the reason is that of the first run
        apply_overrides(scenario_to_dict(next(iter(out.values()))), unused)
    return out


def _names_key(key: str, doc: dict[str, Any], root: dict[str, Any]) -> bool:
    """Does the run's document have the key (an index, an entry it has: Case 1 has no
    ``faults[0]``)?"""
    segs = split_key_path(key)
    if not segs or walk(segs, doc, root)[0] is None:
        return False
    node: Any = doc
    for seg in segs:
        if isinstance(seg, int) and not (isinstance(node, list) and seg < len(node)):
            return False
        node = value_at(node, [seg])
    return True


def _run_key(sc: Scenario) -> str:
    """What a run depends on: its scenario without id and description (equal keys, equal runs)."""
    doc = {k: v for k, v in scenario_to_dict(sc).items() if k not in ("id", "description")}
    return json.dumps(doc, sort_keys=True, default=str)


@dataclass
class Reproduction:
    """Everything ``arftc reproduce`` produced."""

    out: Path
    t_final: float = 60.0
    protocols: tuple[str, ...] = ()
    skipped: dict[str, str] = field(default_factory=dict)
    scenarios: dict[tuple[str, int, str], Scenario] = field(default_factory=dict)
    results: dict[tuple[str, int, str], Result] = field(default_factory=dict)
    rows: list[dict[str, Any]] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    claims: list[dict[str, Any]] = field(default_factory=list)
    diagnostics: dict[str, dict[str, Any]] = field(default_factory=dict)
    tuned: TunedConstants | None = None
    reused: int = 0
    wall_time: float = 0.0

    def verdicts(self) -> dict[str, dict[str, str]]:
        """``claim id -> protocol -> verdict`` (skipped protocols: ``"skipped"``)."""
        out: dict[str, dict[str, str]] = {c.id: {} for c in CLAIMS}
        for c in self.claims:
            out[c["id"]][c["protocol"]] = c["verdict"]
        for p in self.skipped:
            for cid in out:
                out[cid][p] = "skipped"
        return out


def _row(protocol: str, case: int, ctrl: str, r: Result, scenario_id: str) -> dict[str, Any]:
    onset = ONSET if case in (2, 3) else None
    if r.t.size < 2:  # failed at its first step (e.g. a NaN right-hand side): no metrics
        nan = {f.name: math.nan for f in fields(FaultMetrics) if f.name != "max_abs_u"}
        u = r["u"]
        none = FaultMetrics(**nan, max_abs_u=(math.nan,) * (u.shape[1] if u.ndim == 2 else 1))
        return _row_dict(protocol, case, ctrl, r, scenario_id, none.as_dict())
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
    return _row_dict(protocol, case, ctrl, r, scenario_id, fm)


def _row_dict(
    protocol: str, case: int, ctrl: str, r: Result, scenario_id: str, fm: dict[str, float]
) -> dict[str, Any]:
    return {
        "protocol": protocol,
        "case": case,
        "controller": ctrl,
        "scenario": scenario_id,
        "status": r.status.value,
        **fm,
        "wall_time": r.meta["wall_time"],
    }


def reproduce(
    out: str | Path,
    *,
    t_final: float = 60.0,
    protocols: tuple[str, ...] = PROTOCOLS,
    overrides: dict[str, Any] | None = None,
    tuned: str | Path | None = None,
    progress: Any = None,
    figure_formats: tuple[str, ...] | str = FIGURE_FORMATS,
) -> Reproduction:
    """Run the paper's comparison under each protocol and write figures, results, tables,
    ``claims.json``, ``diagnostics.json`` and ``report.md`` under ``out``.

    Parameters
    ----------
    out : path
    t_final : float
        Horizon (the paper's 60 s; shorter for quick checks; the fault is at 30 s).
    protocols : tuple of str
        From :data:`PROTOCOLS`. ``tuned`` needs a record (``tuned`` or the package's
        ``tuned.toml``); without one it is skipped and the report says how to produce it.
    overrides : dict
        Scenario key paths -> values (``{"controller.c": [2, 12], "controller.l": 2.0}``),
        applied to every run whose scenario has the key (see :func:`scenarios`).
    tuned : path, optional
        An ``arftc compare`` output directory or a record file for the ``tuned`` protocol
        (default: the package's ``arftc/report/tuned.toml`` when it exists).
    progress : callable, optional
        Called with one line per run.
    figure_formats : tuple of str, or str
        The files of each figure, from :data:`FIGURE_FORMATS_ALLOWED` (PNG and PDF by
        default); ``png`` is always among them, since the report embeds it.

    Each run's result files are those of its scenario's ``outputs.formats`` (all but HDF5
    by default, as ``arftc run`` writes): ``overrides={"outputs.formats": ["npz"]}``
    writes the ``.npz`` alone, which is enough for :meth:`Result.load`.
    """
    wall0 = time.perf_counter()
    # one format is a string (not read letter by letter)
    fmts = (figure_formats,) if isinstance(figure_formats, str) else tuple(figure_formats)
    bad_fmt = [f for f in fmts if f not in FIGURE_FORMATS_ALLOWED]
    if bad_fmt or "png" not in fmts:
        why = (
            f"unknown format {bad_fmt[0]!r}; choose from {', '.join(FIGURE_FORMATS_ALLOWED)}"
            if bad_fmt
            else "must include png: the report embeds the PNG figures"
        )
        raise ConfigError("figure_formats", why)
    out = Path(out)
    bad = [p for p in protocols if p not in PROTOCOLS]
    if bad:
        raise ValueError(f"unknown protocol {bad[0]!r}; choose from {PROTOCOLS}")
    ov = overrides or {}
    rep = Reproduction(out, t_final)
    wanted = tuple(p for p in PROTOCOLS if p in protocols)
    if "tuned" in wanted:
        rep.tuned = load_tuned(tuned)
        if rep.tuned is None:
            rep.skipped["tuned"] = (
                "no record of tuned constants exists yet (the package's "
                f"arftc/report/tuned.toml is absent); to produce one: {HOW_TO}"
            )
    rep.protocols = tuple(p for p in wanted if p not in rep.skipped)
    if not rep.protocols:
        raise ValueError("no protocol to run: " + "; ".join(rep.skipped.values()))
    rep.scenarios = scenarios(  # validates the overrides: nothing is written before
        rep.protocols, SimulationOptions(t_final=t_final, dt=0.01), ov, rep.tuned
    )
    for sub in ("results", "figures"):  # before the runs: an unwritable out is bad input
        try:
            check_writable(out / sub)
        except OSError as exc:
            raise ConfigError(str(out), cannot_write(exc)) from None
    done: dict[str, Result] = {}
    for key, sc in rep.scenarios.items():
        rk = _run_key(sc)
        reused = rk in done
        r = done[rk] if reused else sc.run()
        rep.reused += reused
        done[rk] = r
        rep.results[key] = r
        formats = (sc.extra.get("outputs") or {}).get("formats", DEFAULT_FORMATS)
        rep.files += r.save(out / "results" / sc.id, tuple(formats))
        rep.rows.append(_row(*key, r, sc.id))
        if progress is not None:
            progress(
                f"{sc.id}: {r.status.value}, max|z1|(t>=5) = {rep.rows[-1]['max_z1_settled']:.4f}"
                + (" (same constants as an earlier run: its result)" if reused else "")
            )
    fig = out / "figures"
    R = rep.results
    for p in rep.protocols:
        sfx = _suffix(p)
        rep.files += figure1(R[(p, 1, "ARFTC")], fig / f"fig1_output{sfx}", fmts)
        rep.files += figure2(R[(p, 1, "ARFTC")], fig / f"fig2_case1{sfx}", fmts)
        for case, name in ((2, "fig3_case2"), (3, "fig4_case3")):
            runs = {c: R[(p, case, c)] for c in CONTROLLERS}
            rep.files += figure_comparison(runs, fig / f"{name}{sfx}", formats=fmts)
            rep.files += figure_comparison(
                runs,
                fig / f"{name}_paper_axes{sfx}",
                error_ylim=PAPER_ERROR_AXIS,
                u_ylim=(-2.0, PAPER_U_AXIS[1]),
                formats=fmts,
            )
        diag, series = diagnostics(rep, p)
        rep.diagnostics[p] = diag
        rep.files += figure_diagnostics(series, fig / f"diag_case2{sfx}", fmts)
    rep.files += _write_table(rep, out)
    rep.claims = _claims(rep)
    rep.files.append(_write_claims(rep, out))
    rep.files.append(write_json_atomic(out / "diagnostics.json", _diag_doc(rep)))
    rep.wall_time = time.perf_counter() - wall0
    report = out / "report.md"
    write_text_atomic(report, _report(rep, ov))
    rep.files.append(report)
    rep.files.append(write_html_report(report))  # the same report as one page (report.html)
    return rep


# ---------------------------------------------------------------------------------------------
# Files
# ---------------------------------------------------------------------------------------------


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


def _get(rep: Reproduction, protocol: str, case: int, ctrl: str, key: str) -> float:
    for r in rep.rows:
        if (r["protocol"], r["case"], r["controller"]) == (protocol, case, ctrl):
            return float(r[key])
    return float("nan")


# ---------------------------------------------------------------------------------------------
# Claims
# ---------------------------------------------------------------------------------------------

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


@dataclass(frozen=True)
class Claim:
    """One of the paper's claims with a criterion on rows of the metrics table.

    ``quantities`` names the table cells used, ``name -> (case, controller, metric)`` of one
    protocol. Each condition ``(left, op, factor, right)`` reads ``left op factor * right``
    (``right`` a quantity name) or ``left op factor`` (``right`` is ``None``). The claim holds
    when every condition does; a NaN cell makes it ``not evaluated``. ``numbers(values,
    windows)`` renders the measured values (``name -> float``) for the report, ``windows``
    giving each metric's window at the run's horizon (``"[30, 60] s"``).
    """

    id: str
    statement: str
    quantities: dict[str, tuple[int, str, str]]
    conditions: tuple[tuple[str, str, float, str | None], ...]
    rationale: str
    numbers: Any


def _ratio(a: float, b: float) -> str:
    return f"{a / b:.1f}x" if b > 0 else "n/a"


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
            f"RAC {v['rac_after']:.4f} (ratio {_ratio(v['rac_after'], v['arftc_after'])})"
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


def evaluate_claim(claim: Claim, cell: Any, t_final: float, protocol: str) -> dict[str, Any]:
    """The verdict of ``claim`` under ``protocol`` on the table
    (``cell(protocol, case, ctrl, metric) -> float``).

    Returns the machine-readable record written to ``claims.json``: id, protocol, statement,
    the criterion (text rendered from the conditions), each condition with both sides' values
    and its own verdict, the measured cells and the claim's verdict (``holds``, ``does not
    hold`` or ``not evaluated`` when a cell is NaN).
    """
    measured = {
        name: {
            "protocol": protocol,
            "case": case,
            "controller": ctrl,
            "metric": metric,
            "label": _label(case, ctrl, metric, t_final),
            "value": cell(protocol, case, ctrl, metric),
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
        "protocol": protocol,
        "statement": claim.statement,
        "criterion": " and ".join(texts) + f" ({claim.rationale})",
        "conditions": conds,
        "measured": measured,
        "verdict": verdict,
        "numbers": claim.numbers(values, _windows(t_final))
        if finite
        else "a metric is NaN (a window is empty at this horizon, or a run failed early)",
    }


def _share(v: Any) -> str:
    return "an unknown share" if v is None or not np.isfinite(v) else f"{v:.0%}"


def _held_out(rep: Reproduction) -> dict[str, Any]:
    """The tuned protocol's held-out evaluation per controller (from the record)."""
    if rep.tuned is None:
        return {}
    out = {}
    for ctrl in CONTROLLERS:
        tc = rep.tuned.for_type(ctrl)
        if tc is not None:
            out[ctrl] = {
                "comparison_name": tc.name,
                "metric": rep.tuned.provenance.get("metric"),
                "aggregate": rep.tuned.provenance.get("aggregate"),
                "draws": rep.tuned.provenance.get("test", {}).get("runs"),
                "sign_neutral": tc.sign_neutral,
                "mean": tc.held_out_mean,
                "ci95": list(tc.held_out_ci95),
                "worst": tc.held_out_worst,
                "max_abs_u": tc.held_out_max_abs_u,
                "feasible": tc.held_out_feasible,
                "training_value": tc.training_value,
                "constants": dict(tc.constants),
            }
    return out


def _claims(rep: Reproduction) -> list[dict[str, Any]]:
    """The paper's three claims, judged under every protocol that ran."""
    recs = []
    for p in rep.protocols:
        for c in CLAIMS:
            rec = evaluate_claim(c, lambda *key: _get(rep, *key), rep.t_final, p)
            if p == "tuned":
                rec["held_out"] = _held_out(rep)
            recs.append(rec)
    return recs


def _write_claims(rep: Reproduction, out: Path) -> Path:
    doc = {
        "t_final": rep.t_final,
        "protocols": list(rep.protocols),
        "labels": {p: PROTOCOL_LABELS[p] for p in (*rep.protocols, *rep.skipped)},
        "skipped": rep.skipped,
        "verdicts": rep.verdicts(),
        "claims": rep.claims,
    }
    if rep.tuned is not None:
        doc["tuned"] = {"source": rep.tuned.source, "provenance": rep.tuned.provenance}
    return write_json_atomic(out / "claims.json", doc)


# ---------------------------------------------------------------------------------------------
# Diagnostics: what the RBF networks learn, the Nussbaum gain, the effective step-1 gains
# ---------------------------------------------------------------------------------------------


def _vector_fn(fn: Any, y: np.ndarray) -> np.ndarray:
    """A ``y -> (n,)`` symbolic function evaluated at every sample of ``y`` (rows)."""
    ys = ca.SX.sym("y")
    f = ca.Function("f", [ys], [fn(ys)])
    return np.array(f.map(int(y.size))(np.asarray(y, dtype=float).reshape(1, -1))).T


def _kf(sc: Scenario) -> KFilterBackstepping:
    """The controller of a reproduction scenario (ARFTC or RAC: both K-filter laws)."""
    assert isinstance(sc.controller, KFilterBackstepping)
    return sc.controller


def _c1d1(params: Any) -> float:
    return step1(params.c) + step1(params.d)


def _learned(r: Result, sc: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """``f_i(y(t))`` (truth) and ``W_i(t)' phi_i(y(t))`` (learned), each ``(N, n)``."""
    y = np.asarray(r["y"], dtype=float)
    truth = _vector_fn(sc.plant.f, y)
    th = np.asarray(r["theta_hat"])
    sl = _kf(sc).theta_slices()["W"]
    W = th[:, sl]
    learned = np.zeros_like(truth)
    j = 0
    for i, net in enumerate(_kf(sc).rbf):
        if net is None:
            continue
        n = net.size
        learned[:, i] = np.sum(W[:, j : j + n] * net.basis(y), axis=1)
        j += n
    return truth, learned


def _final_fit(r: Result, sc: Scenario) -> dict[str, np.ndarray]:
    """The truth and the final learned functions on the range of y the run visited."""
    y = np.asarray(r["y"], dtype=float)
    grid = np.linspace(float(y.min()), float(y.max()), 200)
    truth = _vector_fn(sc.plant.f, grid)
    W = np.asarray(r["theta_hat"])[-1, _kf(sc).theta_slices()["W"]]
    learned = np.zeros_like(truth)
    j = 0
    for i, net in enumerate(_kf(sc).rbf):
        if net is None:
            continue
        learned[:, i] = net.basis(grid) @ W[j : j + net.size]
        j += net.size
    return {"y": grid, "truth": truth, "learned": learned}


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else math.nan


def _stuck(sc: Scenario) -> list[tuple[int, float]]:
    """(actuator, onset) of every stuck failure of the scenario."""
    return [
        (int(f.actuator), float(f.onset)) for f in sc.faults.faults if f.effect().removes_actuator
    ]


def _needed_u(r: Result, sc: Scenario) -> dict[str, Any]:
    """The |u_h| a healthy actuator h needs to cancel the stuck actuators' input alone,
    ``|sum_s b_s beta_s(y) u_s| / |b_h beta_h(y)|``, over the run after the failure."""
    st = _stuck(sc)
    if not st:
        return {}
    onset = min(o for _, o in st)
    after = r.t >= onset
    if not after.any():
        return {}
    b = np.asarray(sc.plant.b, dtype=float)[0]
    y = np.asarray(r["y"], dtype=float)[after]
    beta = _vector_fn(sc.plant.beta, y)
    u = np.asarray(r["u"])[after]
    stuck = sorted({a for a, _ in st})
    healthy = [k for k in range(u.shape[1]) if k not in stuck]
    if not healthy:
        return {}
    h = healthy[0]
    push = np.abs(sum(b[s] * beta[:, s] * u[:, s] for s in stuck))
    need = push / np.abs(b[h] * beta[:, h])
    return {
        "actuator": h + 1,
        "stuck": [s + 1 for s in stuck],
        "onset": onset,
        "b": b.tolist(),
        "min": float(need.min()),
        "max": float(need.max()),
        "measured_max": float(np.abs(u[:, h]).max()),
    }


def diagnostics(rep: Reproduction, protocol: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """The numbers (for the report and ``diagnostics.json``) and the time series (for the
    figure) of one protocol's Case 2 runs: ARFTC's learned ``W_i' phi(y)`` against the true
    ``f_i(y)`` (the plant's, known in simulation) and its error after ``t = 20 s`` (or the
    second half of a shorter run), ``N(k(t))``, the effective step-1 gains ARFTC
    ``|N(k)| (c1 + d1)`` and RAC ``|rhohat| (c1 + d1)`` over time, RAC's ``rhohat`` against
    the true ``1/kappa`` before and after the failure."""
    ra, sa = rep.results[(protocol, 2, "ARFTC")], rep.scenarios[(protocol, 2, "ARFTC")]
    rr, sr = rep.results[(protocol, 2, "RAC")], rep.scenarios[(protocol, 2, "RAC")]
    t = ra.t
    t_from = 20.0 if t[-1] > 20.0 else 0.5 * float(t[-1])
    late = t >= t_from
    truth, learned = _learned(ra, sa)
    err = truth - learned
    rbf = [
        {
            "f": i + 1,
            "rms_error": _rms(err[late, i]),
            "rms_f": _rms(truth[late, i]),
            "max_abs_error": float(np.abs(err[late, i]).max()) if late.any() else math.nan,
        }
        for i in range(truth.shape[1])
    ]
    pa, pr = _kf(sa).params, _kf(sr).params
    N = np.asarray(ra["N"], dtype=float)
    k = np.asarray(ra["k"], dtype=float)
    g_a = np.abs(N) * _c1d1(pa)
    rho = np.asarray(rr["rho_hat"], dtype=float)
    g_r = np.abs(rho) * _c1d1(pr)
    b = np.asarray(sr.plant.b, dtype=float)[0]
    st = _stuck(sr)
    healthy_after = [j for j in range(b.size) if j not in {a for a, _ in st}]
    onset = min((o for _, o in st), default=math.nan)
    after = rr.t >= onset if st else np.zeros_like(rr.t, dtype=bool)
    i_rho = int(np.argmax(np.where(after, rho, -np.inf))) if after.any() else -1
    sgn = np.sign(N)
    arftc = {
        "k0": float(k[0]),
        "k_min": float(k.min()),
        "k_max": float(k.max()),
        "k_end": float(k[-1]),
        "N0": float(N[0]),
        "N_min": float(N.min()),
        "N_max": float(N.max()),
        "N_sign_changes": int(np.count_nonzero(np.diff(sgn[sgn != 0]) != 0)),
        "c1_plus_d1": _c1d1(pa),
        "gain0": float(g_a[0]),
        "gain_median": float(np.median(g_a)),
        "gain_max": float(g_a.max()),
    }
    rac = {
        "rho_hat0": float(rho[0]),
        "rho_hat_max_after": float(rho[i_rho]) if i_rho >= 0 else math.nan,
        "t_rho_hat_max_after": float(rr.t[i_rho]) if i_rho >= 0 else math.nan,
        "inv_kappa_before": 1.0 / float(b.sum()),
        "inv_kappa_after": 1.0 / float(b[healthy_after].sum()) if healthy_after else math.nan,
        "c1_plus_d1": _c1d1(pr),
        "gain0": float(g_r[0]),
        "gain_median": float(np.median(g_r)),
        "gain_max": float(g_r.max()),
    }
    diag = {
        "protocol": protocol,
        "case": 2,
        "window_from": t_from,
        "rbf": rbf,
        "arftc": arftc,
        "rac": rac,
        "gain_ratio0": arftc["gain0"] / rac["gain0"] if rac["gain0"] > 0 else math.nan,
        "needed_u": _needed_u(ra, sa),
    }
    series = {
        "title": f"Case 2, protocol {protocol}",
        "t": t,
        "truth": truth,
        "learned": learned,
        "fit": _final_fit(ra, sa),
        "N": N,
        "t_rac": rr.t,
        "gain_arftc": g_a,
        "gain_rac": g_r,
        "window_from": t_from,
        "onsets": [float(x) for x in ra.meta.get("breakpoints", []) if t[0] < x <= t[-1]],
    }
    return diag, series


def _diag_doc(rep: Reproduction) -> dict[str, Any]:
    return {"t_final": rep.t_final, "protocols": rep.diagnostics}


# ---------------------------------------------------------------------------------------------
# Computed sentences
# ---------------------------------------------------------------------------------------------


def _times(a: float, b: float, name_a: str, name_b: str) -> str:
    """``a`` against ``b`` in words chosen from their ratio."""
    if not (np.isfinite(a) and np.isfinite(b)) or min(a, b) <= 0:
        return f"{name_a} {a:.3g}, {name_b} {b:.3g}"
    r = max(a, b) / min(a, b)
    if r < 1.5:
        return f"of similar size ({name_a} {a:.3g}, {name_b} {b:.3g}, ratio {a / b:.2f})"
    big, small = (name_a, name_b) if a > b else (name_b, name_a)
    return f"{big}'s is {r:.1f} times {small}'s ({name_a} {a:.3g}, {name_b} {b:.3g})"


def _max_abs(x: np.ndarray) -> float:
    return float(np.max(np.abs(x))) if np.size(x) else math.nan


def _control_sizes(rep: Reproduction, p: str) -> str:
    """Case 1 control sizes of ARFTC and RAC, compared, and whether the start-up dominates."""
    parts = []
    ra, rr = rep.results[(p, 1, "ARFTC")], rep.results[(p, 1, "RAC")]
    a, r = _max_abs(ra["u"]), _max_abs(rr["u"])
    parts.append(f"Case 1 max |u| over the run: {_times(a, r, 'ARFTC', 'RAC')}")
    late = []
    for name, res in (("ARFTC", ra), ("RAC", rr)):
        m = res.t >= 5.0
        if m.any():
            u0, u1 = _max_abs(res["u"][~m]), _max_abs(res["u"][m])
            where = "in the first 5 s (start-up)" if u0 >= u1 else "after t = 5 s"
            late.append((name, u1, where))
    if late:
        parts.append(
            "the maximum is reached "
            + ", ".join(f"{n} {w}" for n, _, w in late)
            + "; after t = 5 s: "
            + _times(late[0][1], late[-1][1], late[0][0], late[-1][0])
        )
    return "; ".join(parts) + "."


def _axes_sentence(rep: Reproduction, p: str) -> str:
    """Which runs stay inside the paper's printed axes of Figs. 3-4 (error, control)."""
    inside: list[str] = []
    outside: list[str] = []
    u_in: list[str] = []
    u_out: list[str] = []
    for case in (2, 3):
        for ctrl in CONTROLLERS:
            v = _get(rep, p, case, ctrl, "max_z1_settled")
            (inside if v <= PAPER_ERROR_AXIS else outside).append(f"{ctrl} Case {case} {v:.3f}")
            r = rep.results[(p, case, ctrl)]
            m = r.t >= 5.0
            lo = float(np.min(r["u"][m])) if m.any() else math.nan
            hi = float(np.max(r["u"][m])) if m.any() else math.nan
            ok = PAPER_U_AXIS[0] <= lo and hi <= PAPER_U_AXIS[1]
            (u_in if ok else u_out).append(f"{ctrl} Case {case} [{lo:.3g}, {hi:.3g}]")
    e = PAPER_ERROR_AXIS
    s = f"Error axis +-{e:g} (max|z1| for t >= 5 s): "
    s += f"inside: {', '.join(inside) or 'none'}; outside: {', '.join(outside) or 'none'}. "
    s += f"Control axis {PAPER_U_AXIS[0]:g}..{PAPER_U_AXIS[1]:g} (range of u for t >= 5 s): "
    s += f"inside: {', '.join(u_in) or 'none'}; outside: {', '.join(u_out) or 'none'}."
    return s


def _needed_sentence(d: dict[str, Any]) -> str:
    nu = d.get("needed_u") or {}
    if not nu:
        return "No stuck failure inside the horizon: nothing to cancel."
    h, lo, hi, meas = nu["actuator"], nu["min"], nu["max"], nu["measured_max"]
    axis = PAPER_U_AXIS[1]
    verdict = (
        f"so the paper's 0..{axis:g} control axis cannot hold for this plant as printed"
        if lo > axis
        else f"which the paper's 0..{axis:g} control axis can hold at least part of the time"
    )
    st = ", ".join(f"u{s}" for s in nu["stuck"])
    return (
        f"After {st} sticks (t = {nu['onset']:g} s), cancelling its input alone needs "
        f"|u{h}| = |b_s beta(y) u_s| / |b_{h} beta(y)| between {lo:.1f} and {hi:.1f} over the run "
        f"(b = {', '.join(f'{x:g}' for x in nu['b'])}), {verdict}; ARFTC's measured max |u{h}| "
        f"after the failure is {meas:.1f}."
    )


def _learning_words(e: float, f: float) -> str:
    if not (np.isfinite(e) and np.isfinite(f)) or f <= 0:
        return "not measured"
    r = e / f
    if r > 0.9:
        return "learns little of it"
    if r > 0.5:
        return "learns part of it"
    return "learns most of it"


def _diag_sentences(d: dict[str, Any]) -> list[str]:
    a, r = d["arftc"], d["rac"]
    changes = a["N_sign_changes"]
    moved = (
        f"N(k) changed sign {changes} time{'s' if changes != 1 else ''}"
        if changes
        else "N(k) kept one sign throughout: a fixed-sign gain chosen by k(0), not adapted "
        "across the sign"
        if a["N0"] != 0
        else "N(k) started at 0 and kept one sign afterwards"
    )
    out = [
        f"Nussbaum gain: k(0) = {a['k0']:.3f}, k stayed in [{a['k_min']:.3f}, {a['k_max']:.3f}] "
        f"(end {a['k_end']:.3f}); N(k) in [{a['N_min']:.3g}, {a['N_max']:.3g}], N(k(0)) = "
        f"{a['N0']:.3g}; {moved}.",
        f"Effective step-1 gain (the common factor kappa_m left out): ARFTC |N(k)| (c1 + d1) = "
        f"{a['gain0']:.3g} at t = 0 (median {a['gain_median']:.3g}, max {a['gain_max']:.3g}; "
        f"c1 + d1 = {a['c1_plus_d1']:.3g}); RAC |rhohat| (c1 + d1) = {r['gain0']:.3g} at t = 0 "
        f"(median {r['gain_median']:.3g}, max {r['gain_max']:.3g}; c1 + d1 = "
        f"{r['c1_plus_d1']:.3g}); at t = 0 "
        + _times(a["gain0"], r["gain0"], "ARFTC", "RAC").replace("of similar size", "similar")
        + ".",
    ]
    if np.isfinite(r["rho_hat_max_after"]):
        rr = r["rho_hat_max_after"] / r["inv_kappa_after"]
        out.append(
            f"RAC's rhohat: {r['rho_hat0']:.3g} at t = 0 (true 1/kappa before the failure "
            f"{r['inv_kappa_before']:.3g}); after the failure its maximum is "
            f"{r['rho_hat_max_after']:.3g} at t = {r['t_rho_hat_max_after']:.1f} s against the "
            f"true {r['inv_kappa_after']:.3g} ({rr:.2f} x the true value)."
        )
    for e in d["rbf"]:
        i = e["f"]
        out.append(
            f"RBF network {i}: after t = {d['window_from']:g} s, rms(f{i} - W{i}hat' phi) = "
            f"{e['rms_error']:.3g} against rms f{i} = {e['rms_f']:.3g} (max error "
            f"{e['max_abs_error']:.3g}): the network "
            f"{_learning_words(e['rms_error'], e['rms_f'])}."
        )
    return out


def _peak_after(r: Result) -> tuple[float, float]:
    after = r.t >= ONSET
    if not after.any():
        return math.nan, math.nan
    i = int(np.argmax(np.abs(r.z1[after])))
    return float(np.abs(r.z1[after][i])), float(r.t[after][i])


def _case3_explanation(rep: Reproduction, p: str) -> str:
    """Why claim 3 fails under ``p``: RAC's post-failure peaks (value, time), its RMS with and
    without the disturbances, and where its rhohat peaks, all taken from the runs."""
    (p3, t3), (p2, t2) = (_peak_after(rep.results[(p, c, "RAC")]) for c in (3, 2))
    r3 = _get(rep, p, 3, "RAC", "rms_z1_after")
    r2 = _get(rep, p, 2, "RAC", "rms_z1_after")
    a3 = _get(rep, p, 3, "ARFTC", "rms_z1_after")
    d = rep.diagnostics[p]["rac"]
    s = (
        f"Under `{p}`, RAC's largest error after the failure is |z1| = {p3:.3f} at t = {t3:.1f} s "
        f"in Case 3 and {p2:.3f} at t = {t2:.1f} s in Case 2; its RMS error after the failure is "
        f"{r3:.4f} with the disturbances and {r2:.4f} without (ratio {r3 / r2:.2f}: "
        + ("worse" if r3 > r2 else "not worse")
        + f" with them), against ARFTC's {a3:.4f} in Case 3 ("
        + (f"{r3 / a3:.1f}x" if a3 > 0 else "n/a")
        + ")."
    )
    tr = d["t_rho_hat_max_after"]
    if np.isfinite(tr) and np.isfinite(t2):
        near = abs(tr - t2) <= 2.0
        s += (
            f" In Case 2, rhohat's post-failure maximum ({d['rho_hat_max_after']:.3g} at "
            f"t = {tr:.1f} s) "
            + ("coincides (within 2 s) with" if near else "does not coincide with")
            + " the largest error."
        )
    return s


def _printed_sentence(rep: Reproduction) -> str:
    """What the printed constants do at start-up and after the failure, from the runs."""
    p = "printed"
    r = rep.results[(p, 1, "ARFTC")]
    early = r.t < 5.0
    N = np.asarray(r["N"], dtype=float)
    dt = float(np.median(np.diff(r.t))) if r.t.size > 1 else 0.0
    pos = float(np.count_nonzero(N[early] > 0) * dt)
    k0 = float(np.asarray(r["k"])[0])
    s = (
        f"Under `printed`, k(0) = {k0:g} gives N(k(0)) = {N[0]:.3g}; in the first 5 s of Case 1 "
        f"N(k) is positive (the destabilising side for b > 0) for {pos:.2f} s, max|z1| = "
        f"{_max_abs(r.z1[early]):.3g}, max |u| = {_max_abs(r['u'][early]):.3g}, and the observer "
        f"gain l reaches {float(np.max(r['l'])):.3g} over the run."
    )
    if "default" in rep.protocols:
        a, b = (_get(rep, q, 2, "ARFTC", "max_z1_after") for q in ("printed", "default"))
        if np.isfinite(a) and np.isfinite(b):
            s += (
                f" Case 2 ARFTC max|z1| after the failure: `printed` {a:.4f} against `default` "
                f"{b:.4f} ("
                + (f"{a / b:.1f}x" if b > 0 else "n/a")
                + (" larger" if a > b else " smaller or equal")
                + ")."
            )
    return s


# ---------------------------------------------------------------------------------------------
# The report
# ---------------------------------------------------------------------------------------------

_PRINTED = {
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


def _pval(v: Any) -> str:
    if isinstance(v, (tuple, list, np.ndarray)):
        return str([float(x) if isinstance(x, (int, float, np.floating)) else x for x in v])
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _param_table(rep: Reproduction) -> str:
    ps = rep.protocols
    P: dict[tuple[str, str], Any] = {  # (each controller's own parameters class)
        (p, c): _kf(rep.scenarios[(p, 1, c)]).params for p in ps for c in CONTROLLERS
    }
    lines = [
        "| ARFTC constant | paper (eq. 64, as printed) | "
        + " | ".join(f"`{p}`" for p in ps)
        + " |",
        "|---|---|" + "---|" * len(ps),
    ]
    for key, txt in _PRINTED.items():
        vals = []
        for p in ps:
            a = P[(p, "ARFTC")]
            if key == "sigma0/M_theta":
                v = f"{_pval(a.sigma.sigma0)} / {_pval(a.sigma.M)}"
            elif key == "dynamic gain":
                g = a.dynamic_gain
                v = f"{g.law}, kappa = {_pval(g.kappa)}, gamma = {g.gamma}, l(0) = {_pval(g.l0)}"
            elif key == "nussbaum":
                v = a.nussbaum.kind
            else:
                v = _pval(getattr(a, key))
            vals.append(v)
        lines.append(f"| {key} | {txt} | " + " | ".join(vals) + " |")
    lines.append(
        "| step-1 gain at t = 0, abs(N(k0)) (c1 + d1) | | "
        + " | ".join(f"{rep.diagnostics[p]['arftc']['gain0']:.4g}" for p in ps)
        + " |"
    )
    lines += ["", "| RAC constant | " + " | ".join(f"`{p}`" for p in ps) + " |"]
    lines.append("|---|" + "---|" * len(ps))
    for f in fields(RACParameters):
        vals = [_pval(getattr(P[(p, "RAC")], f.name)) for p in ps]
        lines.append(f"| {f.name} | " + " | ".join(vals) + " |")
    lines.append(
        "| step-1 gain at t = 0, abs(rhohat(0)) (c1 + d1) | "
        + " | ".join(f"{rep.diagnostics[p]['rac']['gain0']:.4g}" for p in ps)
        + " |"
    )
    return "\n".join(lines)


def _fairness(rep: Reproduction) -> str:
    """The shared-constants rule, checked and stated from the scenarios of every protocol."""
    lines = []
    shared = [f.name for f in fields(AdaptiveParameters)]  # the constants both declare
    for p in rep.protocols:
        a = _kf(rep.scenarios[(p, 1, "ARFTC")]).params
        r = _kf(rep.scenarios[(p, 1, "RAC")]).params
        assert isinstance(r, RACParameters)
        same = [k for k in shared if _pval(getattr(a, k)) == _pval(getattr(r, k))]
        diff = [
            f"{k} (ARFTC {_pval(getattr(a, k))}, RAC {_pval(getattr(r, k))})"
            for k in shared
            if k not in same
        ]
        b = np.asarray(rep.scenarios[(p, 1, "RAC")].plant.b, dtype=float)[0]
        inv = 1.0 / float(b.sum())
        rel = "equal to" if abs(r.rho_hat0 - inv) <= 0.01 * inv else "not"
        lines.append(
            f"- `{p}`: shared constants equal in both: {', '.join(same) or 'none'}"
            + (f"; different: {', '.join(diff)}" if diff else "")
            + f". RAC's own: sign {r.sign:+d} (the true sign of b, told), rhohat(0) = "
            f"{r.rho_hat0:.4g} ({rel} the healthy 1/(b1 + b2) = {inv:.4g}), gamma_rho = "
            f"{r.gamma_rho:.4g}, l = {r.l:.4g}. {_control_sizes(rep, p)}"
        )
    return "\n".join(lines)


def _tuned_section(rep: Reproduction) -> str:
    if "tuned" in rep.skipped:
        return (
            "**`tuned`: skipped.** No tuned constants are recorded in this package (the record "
            "`arftc/report/tuned.toml` does not exist), and no constants are invented. To "
            f"produce them: {HOW_TO}. See `docs/comparison.md`."
        )
    if rep.tuned is None:
        return ""
    p = rep.tuned.provenance
    rows = [
        f"**`tuned`**: from `{rep.tuned.source}`; comparison `{p.get('name', '?')}` "
        f"({p.get('comparison', '?')}, sha256 `{p.get('sha256', '?')}`), trials "
        + ", ".join(f"{k} {v}" for k, v in p.get("trials", {}).items())
        + f", {p.get('train', {}).get('runs', '?')} training draws (seed "
        f"{p.get('train', {}).get('seed', '?')}), {p.get('test', {}).get('runs', '?')} held-out "
        f"draws (seed {p.get('test', {}).get('seed', '?')}), objective {p.get('aggregate', '?')} "
        f"of `{p.get('metric', '?')}`. The constants are applied as scenario key paths to the "
        "`default` scenarios of Cases 1-3 (the comparison tuned them on its own draws of the "
        "Case 2 family).",
        "",
        "| controller | told the sign | constants | training value | held-out mean | 95% CI "
        "| worst | max abs u |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for ctrl in CONTROLLERS:
        tc = rep.tuned.for_type(ctrl)
        if tc is None:
            rows.append(f"| {ctrl} | | not in the comparison: `default` constants | | | | | |")
            continue
        consts = ", ".join(f"`{k} = {v:.4g}`" if isinstance(v, float) else f"`{k} = {v}`"
                           for k, v in tc.constants.items())  # fmt: skip
        lo, hi = tc.held_out_ci95
        rows.append(
            f"| {ctrl} | {'no (sign-neutral: b and -b, the worse counts)' if tc.sign_neutral else 'yes (its advantage)'} "
            f"| {consts or '(none)'} | {tc.training_value:.4g} | {tc.held_out_mean:.4g} | "
            f"[{lo:.4g}, {hi:.4g}] | {tc.held_out_worst:.4g} | {tc.held_out_max_abs_u:.4g} |"
        )
    specs = [f"- {tc.name}: {tc.description}" for tc in rep.tuned.controllers.values()]
    if any(tc.description for tc in rep.tuned.controllers.values()):
        rows += ["", "Where each set comes from (the `arftc tune` study and its spec):", "", *specs]
    return "\n".join(rows)


def _verdict_table(rep: Reproduction) -> str:
    cols = [*rep.protocols, *rep.skipped]
    V = rep.verdicts()
    lines = [
        "| claim | " + " | ".join(f"`{p}`" for p in cols) + " |",
        "|---|" + "---|" * len(cols),
    ]
    for c in CLAIMS:
        lines.append(f"| {c.id} | " + " | ".join(V[c.id][p] for p in cols) + " |")
    return "\n".join(lines)


def _claim_details(rep: Reproduction) -> str:
    out = []
    for i, c in enumerate(CLAIMS):
        recs = [r for r in rep.claims if r["id"] == c.id]
        out.append(f"{i + 1}. **{c.statement}** Criterion: {recs[0]['criterion']}.")
        for r in recs:
            line = f"    - `{r['protocol']}`: **{r['verdict'].capitalize()}.** {r['numbers']}."
            if r["protocol"] == "tuned" and r.get("held_out"):
                line += " Held-out (the comparison's draws; a run's score is its metric, or a "
                line += "graded penalty when it fails or breaks a budget): " + "; ".join(
                    f"{k} {h['aggregate']} score of {h['metric']} = {h['mean']:.4g}, 95% CI "
                    f"[{h['ci95'][0]:.4g}, {h['ci95'][1]:.4g}] over {h['draws']} draws, "
                    f"{_share(h.get('feasible'))} of them within the budgets, max |u| "
                    f"{h['max_abs_u']:.3g}"
                    + (" (sign-neutral)" if h["sign_neutral"] else " (told the sign)")
                    for k, h in r["held_out"].items()
                )
                line += "."
            out.append(line)
        for p in rep.skipped:
            out.append(f"    - `{p}`: skipped (see Protocols).")
    return "\n".join(out)


def _summary_sentences(rep: Reproduction) -> str:
    """One computed sentence per claim: under which protocols it holds."""
    V = rep.verdicts()
    out = []
    for c in CLAIMS:
        held = [p for p in rep.protocols if V[c.id][p] == "holds"]
        not_held = [p for p in rep.protocols if V[c.id][p] == "does not hold"]
        ne = [p for p in rep.protocols if V[c.id][p] == "not evaluated"]
        if len(held) == len(rep.protocols):
            s = "holds under every protocol that ran"
        elif not held:
            s = "holds under no protocol that ran"
        else:
            s = "holds under " + ", ".join(f"`{p}`" for p in held)
        if not_held and held:
            s += "; does not hold under " + ", ".join(f"`{p}`" for p in not_held)
        if ne:
            s += "; not evaluated under " + ", ".join(f"`{p}`" for p in ne)
        out.append(f"- `{c.id}` {s}.")
    return "\n".join(out)


def _plant_text(rep: Reproduction) -> str:
    """The plant, reference, initial state and faults of the runs, from their scenario files."""
    p0 = rep.protocols[0]
    docs = {case: scenario_to_dict(rep.scenarios[(p0, case, "ARFTC")]) for case in CASES}
    pl = docs[1]["plant"]
    lines = [
        f"Plant (eq. 63, the reading of the guide): f = `{pl.get('f')}`, b = `{pl.get('b')}`, "
        f"beta = `{pl.get('beta')}`, F = `{pl.get('F')}`, phi0 = `{pl.get('phi0')}` (f, b "
        "unknown to the controllers; F, beta known); reference "
        f"`{json.dumps(docs[1].get('reference'))}`, x(0) = `{docs[1].get('x0')}`."
    ]
    for case in CASES:
        d = docs[case]
        lines.append(  # code spans: expressions such as 3*y^2 are not Markdown emphasis
            f"Case {case}: faults `{json.dumps(d.get('faults', []))}`; disturbance "
            f"`{d['plant'].get('disturbance')}`."
        )
    return " ".join(lines)


def _class_text(rep: Reproduction) -> str:
    """Whether the paper's theorem covers every run's faults (``Result.meta["outside_class"]``)."""
    hit = {k: r.meta.get("outside_class") or [] for k, r in rep.results.items()}
    hit = {k: v for k, v in hit.items() if v}
    if not hit:
        return "Every run's faults lie in the paper's class (eqs. 2-4, Assumption 1)."
    reasons = sorted({why for v in hit.values() for why in v})
    runs = ", ".join(f"Case {c} {ctrl} (`{p}`)" for (p, c, ctrl) in sorted(hit))
    return (
        f"**Outside the paper's class: the theorem does not cover {len(hit)} of "
        f"{len(rep.results)} runs** ({runs}), whose faults were accepted with "
        "`outside_class = true`: " + "; ".join(reasons) + "."
    )


def _report(rep: Reproduction, ov: dict[str, Any]) -> str:
    t_final = rep.t_final
    horizon_note = (
        ""
        if t_final >= 60.0
        else f"\nThe horizon here is {t_final:g} s, shorter than the paper's 60 s, so every "
        f"window ends at {t_final:g} s and the verdicts are about these shorter windows.\n"
    )
    o = rep.scenarios[next(iter(rep.scenarios))].options
    protos = "\n".join(f"- `{p}`: {PROTOCOL_LABELS[p]}." for p in (*rep.protocols, *rep.skipped))
    why = []
    for p in rep.protocols:
        if rep.verdicts()["case3-disturbances"][p] == "does not hold":
            why.append(f"- {_case3_explanation(rep, p)}")
    diag = []
    for p in rep.protocols:
        sfx = _suffix(p)
        diag.append(f"### `{p}`\n")
        diag += [f"- {s}" for s in _diag_sentences(rep.diagnostics[p])]
        diag.append(f"- {_needed_sentence(rep.diagnostics[p])}")
        diag.append(f"- Paper's axes of Figs. 3-4: {_axes_sentence(rep, p)}")
        cap = (
            f"Diagnostics, Case 2, `{p}`: learned W_i' phi(y) at the end against the true f_i(y) "
            "(a), approximation error over time (b), N(k(t)) (c), effective step-1 gains (d)"
        )
        diag.append(f"\n![{cap}](figures/diag_case2{sfx}.png)\n\n*{cap}.*\n")
    if "printed" in rep.protocols:
        diag.append(f"**Start-up under the printed constants.** {_printed_sentence(rep)}\n")
    figs = []
    for p in rep.protocols:
        sfx = _suffix(p)
        figs.append(f"### `{p}`\n")
        for name, cap in (
            ("fig1_output", "Fig. 1: plant output and reference (Case 1, ARFTC)"),
            ("fig2_case1", "Fig. 2: Case 1 control signals (a) and tracking error (b), ARFTC"),
            (
                "fig3_case2",
                "Fig. 3: Case 2, ARFTC vs RAC: tracking error (a), control signals (b, c), "
                "Nussbaum argument k and rhohat (d)",
            ),
            ("fig4_case3", "Fig. 4: Case 3 (Case 2 + disturbances), ARFTC vs RAC"),
            ("fig3_case2_paper_axes", "Fig. 3 on the paper's printed axes"),
            ("fig4_case3_paper_axes", "Fig. 4 on the paper's printed axes"),
        ):
            figs.append(f"![{cap}](figures/{name}{sfx}.png)\n\n*{cap}, `{p}`.*\n")
    tables = "\n\n".join(
        f"### `{p}`\n\n" + _markdown_table([r for r in rep.rows if r["protocol"] == p])
        for p in rep.protocols
    )
    ov_txt = ", ".join(f"`{k} = {v}`" for k, v in ov.items()) or "none"
    n_runs = len(rep.results) - rep.reused
    return f"""# Reproduction of Wu et al. (2014), Sect. 4: ARFTC vs RAC under {len(rep.protocols)} protocols

Produced by `arftc reproduce` (arftc {__version__}) on {_dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")};
horizon {t_final:g} s, output grid {o.dt:g} s, {o.method} ({o.multistep}, rtol {o.rtol:g}, atol {o.atol:g});
{len(rep.results)} runs ({n_runs} simulated, {rep.reused} with the constants of an earlier run reused) in
{rep.wall_time:.1f} s. Overrides: {ov_txt}. Every run's full result (NPZ, MAT, CSV, JSON with its whole
configuration) is under `results/`; the tables below are also in `metrics.csv` and `metrics.md`, the
verdicts with every number in `claims.json`, the diagnostics in `diagnostics.json`. How the protocols
are built and how to read the verdicts: `docs/comparison.md`.

{_class_text(rep)}

{_plant_text(rep)}

## Protocols

Each protocol is one set of design constants for both controllers:

{protos}

{_tuned_section(rep)}

## The paper's claims, per protocol

{_verdict_table(rep)}

{_summary_sentences(rep)}
{horizon_note}
{_claim_details(rep)}
{"" if not why else chr(10) + "Where claim 3 does not hold, the runs show:" + chr(10) + chr(10) + chr(10).join(why) + chr(10)}
## Diagnostics (Case 2)

{chr(10).join(diag)}
## Metrics

Windows: "settled" = t >= 5 s; "before" = [5, 30) s; "after" = [30, end]; post-fault peak over [30, 40] s;
recovery = time after 30 s until |z1| stays below 0.05. IAE and ITAE over the whole run; control energy =
integral of sum_k u_k^2.

{tables}

## Constants of each protocol and the paper's printed values

{_param_table(rep)}

**Fairness rule.** The paper says only that "the controller parameters were chosen such that the control
input profiles would be comparable". The starting rule: every design constant the two schemes share
takes the same value in RAC as in ARFTC; the lines below list, per protocol, which shared constants are
equal and which differ. RAC is told the true sign of the control direction, which ARFTC is not. Change any constant with `--set KEY=VALUE` (a key applies to
every run whose scenario has it: `controller.l` only to RAC).

{_fairness(rep)}

## Figures

{chr(10).join(figs)}
"""
