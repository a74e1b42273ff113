"""Summaries of a campaign store: success rates, quantiles, worst runs, plots and summary.md.

Success (per run): status ``ok`` and ``success_max_z1 <= success.bound``, where
``success_max_z1`` is ``max |z1|`` over ``t >= success.settle`` without the window
``[onset, onset + success.recovery)`` after the first fault (the recovery transient).

Quantiles (5, 25, 50, 75, 95 %) of every metric are taken over the runs with status
``ok`` (NaN values dropped; an infinite recovery time -- never back under the threshold --
counts as infinite). The worst runs are the failed ones first, then those with the largest
``success_max_z1``; each is listed with its run ID, seed and drawn parameters, ready for
``arftc rerun``.

Plots (PNG and PDF in ``DIR/plots``):

* ``ecdf``: empirical CDFs of the post-fault peak ``|z1|`` and of the recovery time, per
  variant (runs with status ok);
* ``envelope``: median and 5-95 % band of ``z1`` over time per variant, against absolute
  time and against time since the fault onset (from the stored downsampled trajectories);
* ``scatter_<metric>``: the chosen metric (``summary.scatter_metric``) against each
  numeric drawn parameter, per variant (failed runs marked with x);
* ``success_by_parameter``: the success rate against each numeric drawn parameter in
  ``summary.bins`` bins, per variant, with 95 % Wilson intervals (also a table per
  parameter in ``summary.md``; see :mod:`arftc.campaign.binned`).
"""

from __future__ import annotations

import json
import math
import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core.files import write_text_atomic
from .binned import SuccessCurve, curves_markdown, plot_curves, success_curves, wilson
from .spec import CampaignError, CampaignSpec, spec_from_payload
from .store import METRIC_COLUMNS, Store

__all__ = ["QUANTILES", "Summary", "VariantSummary", "quantiles", "summarize", "wilson"]

QUANTILES = (0.05, 0.25, 0.50, 0.75, 0.95)
STATUSES = (
    "ok",
    "diverged",
    "solver_failure",
    "timeout",
    "unstable",
    "saturated",
    "error",
    "worker_died",
)


@dataclass
class VariantSummary:
    name: str
    n: int
    statuses: dict[str, int]
    successes: int
    quantiles: dict[str, tuple[int, list[float]]]  # metric -> (values used, quantiles)
    worst: list[dict[str, Any]]
    outside_class: dict[str, int] = field(default_factory=dict)  # reason -> runs
    unjudged: int = 0
    """Runs that ended ``ok`` with no output time in the success window (no success)."""

    @property
    def success_rate(self) -> float:
        return self.successes / self.n if self.n else math.nan

    @property
    def interval(self) -> tuple[float, float]:
        return wilson(self.successes, self.n)


@dataclass
class Summary:
    out: Path
    spec: CampaignSpec
    variants: dict[str, VariantSummary]
    expected: int
    sessions: list[dict[str, Any]] = field(default_factory=list)
    plots: list[Path] = field(default_factory=list)
    markdown: str = ""
    curves: list[SuccessCurve] = field(default_factory=list)
    """Success against each numeric drawn parameter (:mod:`arftc.campaign.binned`)."""

    def table(self) -> str:
        """The per-variant success table (Markdown)."""
        b = self.spec.success
        lines = [
            f"Success: status ok and max|z1| <= {b['bound']:g} for t >= {b['settle']:g} s"
            + (
                f", not counting the {b['recovery']:g} s after the fault onset"
                if b["recovery"]
                else ""
            )
            + ".",
            "",
            "| variant | runs | success | rate | 95% CI | " + " | ".join(STATUSES) + " |",
            "|---|---:|---:|---:|---|" + "---:|" * len(STATUSES),
        ]
        for v in self.variants.values():
            lo, hi = v.interval
            lines.append(
                f"| {v.name} | {v.n} | {v.successes} | {100 * v.success_rate:.1f}% | "
                f"[{100 * lo:.1f}, {100 * hi:.1f}]% | "
                + " | ".join(str(v.statuses.get(s, 0)) for s in STATUSES)
                + " |"
            )
        lines += [
            f"\nNot judged: {v.unjudged} of the {v.statuses.get('ok', 0)} ok runs of {v.name} "
            "had no output time in the success window (t_final came before settle, or within "
            "the recovery after the onset): they are counted as no success."
            for v in self.variants.values()
            if v.unjudged
        ]
        return "\n".join(lines)


def quantiles(a: np.ndarray, qs: Sequence[float] = QUANTILES) -> list[float]:
    """Linear-interpolation quantiles that keep infinities (``inf - inf`` would give NaN)."""
    if not a.size:
        return []
    big = np.finfo(float).max
    vals = np.quantile(np.clip(a, -big, big), qs)
    return [math.inf if x >= big / 4 else -math.inf if x <= -big / 4 else float(x) for x in vals]


def _metric_values(rows: Sequence[Mapping[str, Any]], name: str) -> np.ndarray:
    if name.startswith("max_abs_u") and name[9:].isdigit():
        j = int(name[9:]) - 1
        vals = [r["max_abs_u"][j] if len(r["max_abs_u"]) > j else math.nan for r in rows]
    else:
        vals = [r[name] for r in rows]
    a = np.asarray(vals, dtype=float)
    return a[~np.isnan(a)]


def _metric_names(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    q = max((len(r["max_abs_u"]) for r in rows), default=0)
    return ["success_max_z1", *METRIC_COLUMNS, *(f"max_abs_u{i + 1}" for i in range(q))]


def _worst(rows: Sequence[Mapping[str, Any]], k: int) -> list[dict[str, Any]]:
    def key(r: Mapping[str, Any]) -> tuple[int, float, int]:
        peak = r["success_max_z1"]
        return (
            0 if r["status"] != "ok" else 1,
            -(peak if math.isfinite(peak) else math.inf),
            r["run_id"],
        )

    return [dict(r) for r in sorted(rows, key=key)[:k]]


def summarize(out: str | Path, *, plots: bool = True) -> Summary:
    """Summarise the store in ``out``; write ``out/summary.md`` and ``out/plots/*``."""
    out = Path(out)
    try:
        store = Store(out, create=False)
    except FileNotFoundError as exc:
        raise CampaignError(str(exc)) from None
    try:
        payload = store.payload
        if payload is None:
            raise CampaignError(f"{store.path}: no campaign recorded in this store")
        spec = spec_from_payload(payload)
        sessions = store.sessions()
        names = list(spec.variant_names) + [v for v in store.variants() if v not in spec.variants]
        by_variant = {v: store.rows(v) for v in names}
        variants = {}
        for v, rows in by_variant.items():
            ok = [r for r in rows if r["status"] == "ok"]
            statuses: dict[str, int] = {}
            for r in rows:
                statuses[r["status"]] = statuses.get(r["status"], 0) + 1
            quant = {}
            for m in _metric_names(rows):
                a = _metric_values(ok, m)
                quant[m] = (int(a.size), quantiles(a))
            variants[v] = VariantSummary(
                v,
                len(rows),
                statuses,
                sum(1 for r in rows if r["success"]),
                quant,
                _worst(rows, int(spec.summary["worst"])),
                _outside(rows),
                sum(1 for r in ok if not _finite(r["success_max_z1"])),
            )
        summ = Summary(out, spec, variants, spec.total_runs, sessions)
        bins = int(spec.summary.get("bins", 5))
        summ.curves = success_curves(by_variant, _numeric_params(by_variant), spec.draws, bins)
        if plots and any(by_variant.values()):
            summ.plots = _plots(store, spec, by_variant, out / "plots", summ.curves)
    finally:
        store.close()
    summ.markdown = _markdown(summ)
    write_text_atomic(out / "summary.md", summ.markdown)
    return summ


def _finite(v: Any) -> bool:
    return v is not None and math.isfinite(float(v))


def _outside(rows: Sequence[Mapping[str, Any]]) -> dict[str, int]:
    """Per reason the paper's theorem does not cover a run, how many runs it concerns."""
    out: dict[str, int] = {}
    for r in rows:
        for reason in r.get("outside_class") or []:
            reason = re.sub(r"t = [-+0-9.e]+", "t = ...", reason)  # drawn times: one line
            out[reason] = out.get(reason, 0) + 1
    return out


def _fmt(x: float) -> str:
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if isinstance(x, float) and math.isnan(x):
        return "nan"
    return f"{x:.4g}"


def _param_text(params: Mapping[str, Any]) -> str:
    parts = []
    for k, v in params.items():
        parts.append(f"{k}={_fmt(v) if isinstance(v, float) else json.dumps(v)}")
    return ", ".join(parts)


def _markdown(s: Summary) -> str:
    spec = s.spec
    n_done = sum(v.n for v in s.variants.values())
    lines = [
        f"# Campaign {spec.name}",
        "",
        f"Base scenario `{spec.base}`, seed {spec.seed}, {spec.runs} draws x {spec.n_cells} "
        f"grid cell(s) = {spec.total_runs} runs per variant, variants: "
        + ", ".join(f"`{v}`" for v in spec.variants)
        + f". Recorded: {n_done} of {spec.total_runs * len(spec.variants)} (run, variant) "
        "simulations.",
        "",
        "Drawn: " + (", ".join(f"`{d.key}` ({_draw_text(d)})" for d in spec.draws) or "nothing"),
        "",
        "## Success rates",
        "",
        s.table(),
        "",
        *curves_markdown(s.curves),
    ]
    outside = [(v.name, v.n, v.outside_class) for v in s.variants.values() if v.outside_class]
    if outside:
        lines += [
            "## Outside the paper's class",
            "",
            "The paper's theorem does not cover these runs (their faults were accepted with "
            "`outside_class = true`): their success rates are measurements, not guarantees.",
            "",
        ]
        for name, n, reasons in outside:
            lines += [f"- `{name}`: {k} of {n} runs: {why}" for why, k in reasons.items()]
        lines.append("")
    for v in s.variants.values():
        lines += [
            f"## {v.name}: quantiles over the runs with status ok",
            "",
            "| metric | n | " + " | ".join(f"{int(100 * q)}%" for q in QUANTILES) + " |",
            "|---|---:|" + "---:|" * len(QUANTILES),
        ]
        for m, (n, qs) in v.quantiles.items():
            cells = " | ".join(_fmt(x) for x in qs) if qs else " | ".join("-" for _ in QUANTILES)
            lines.append(f"| {m} | {n} | {cells} |")
        lines += ["", f"### {v.name}: worst runs", ""]
        if v.worst:
            lines += [
                "| run_id | status | max abs z1 (judged) | post-fault peak | seed | parameters |",
                "|---:|---|---:|---:|---:|---|",
            ]
            for r in v.worst:
                lines.append(
                    f"| {r['run_id']} | {r['status']} | {_fmt(r['success_max_z1'])} | "
                    f"{_fmt(r['post_fault_peak'])} | {r['seed']} | {_param_text(r['params'])} |"
                )
            lines += [
                "",
                f"Re-run one with `arftc rerun {s.out} RUN_ID --variant {v.name}`.",
            ]
            fails = [r for r in v.worst if r["status"] != "ok" and r.get("failure_message")]
            for r in fails[:3]:
                lines.append(
                    f"- run {r['run_id']}: {r['status']} at t = {_fmt(r['failure_time'] or math.nan)}"
                    f" ({r['failure_signal'] or '-'}): {r['failure_message'][:200]}"
                )
        lines.append("")
    if s.plots:
        lines += ["## Plots", ""]
        lines += [f"- [{p.name}](plots/{p.name})" for p in s.plots if p.suffix == ".png"]
        lines.append("")
    if s.sessions:
        lines += [
            "## Sessions",
            "",
            "| finished | backend | workers | simulations | wall (s) | per s | peak RSS parent / child (MiB) | pool restarts |",
            "|---|---|---:|---:|---:|---:|---|---:|",
        ]
        for x in s.sessions:
            lines.append(
                f"| {x['finished']}{' (interrupted)' if x.get('interrupted') else ''} | {x['backend']} | {x['workers']} | {x['done_now']} | "
                f"{x['wall_time']:.1f} | {_fmt(x['rate'])} | {x['maxrss_self_mib']:.0f} / "
                f"{x['maxrss_children_mib']:.0f} | {x['pool_restarts']} |"
            )
        lines.append("")
    return "\n".join(lines)


def _draw_text(d: Any) -> str:
    if d.dist is not None:
        dd = d.dist.to_dict()
        kind = dd.pop("dist")
        return kind + " " + ", ".join(f"{k}={json.dumps(v)}" for k, v in dd.items())
    if d.template is not None:
        return f"template {d.template!r}"
    return f"expr {d.expr!r}"


# ---------------------------------------------------------------------------------------------
# Plots
# ---------------------------------------------------------------------------------------------


def _plots(
    store: Store,
    spec: CampaignSpec,
    rows: Mapping[str, list[dict[str, Any]]],
    outdir: Path,
    curves: list[SuccessCurve] = (),  # type: ignore[assignment]
) -> list[Path]:
    from ..plots import DOUBLE_COLUMN, journal_style, new_figure, save_figure

    files: list[Path] = []
    colors = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000")
    col = {v: colors[i % len(colors)] for i, v in enumerate(rows)}
    with journal_style(), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns of envelopes
        # ECDFs -----------------------------------------------------------------------
        fig = new_figure(DOUBLE_COLUMN, 2.4)
        axes = fig.subplots(1, 2)
        for ax, metric, xlabel in (
            (axes[0], "post_fault_peak", "post-fault peak $|z_1|$"),
            (axes[1], "recovery_time", "recovery time (s)"),
        ):
            for v, rs in rows.items():
                a = np.sort(_metric_values([r for r in rs if r["status"] == "ok"], metric))
                if not a.size:
                    continue
                fin = a[np.isfinite(a)]
                extra = f", {a.size - fin.size} never" if fin.size < a.size else ""
                label = f"{v} (n={a.size}{extra})"
                if not fin.size:
                    ax.plot([], [], color=col[v], label=label)
                    continue
                y = np.arange(0, fin.size + 1) / a.size
                ax.step(np.r_[fin[0], fin], y, where="post", color=col[v], label=label)
            ax.margins(x=0.04)
            ax.set_xlabel(xlabel)
            ax.set_ylabel("fraction of runs")
            ax.set_ylim(0, 1.02)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(loc="lower right")
        files += save_figure(fig, outdir / "ecdf")

        # Envelopes -------------------------------------------------------------------
        env = {v: list(store.trajectories(v)) for v in rows}
        if any(env.values()):
            onset = {v: {r["run_id"]: r["onset"] for r in rs} for v, rs in rows.items()}
            fig = new_figure(DOUBLE_COLUMN, 2.6)
            axes = fig.subplots(1, 2)
            dt = spec.trajectory_dt
            t_all = [tr[1] for trs in env.values() for tr in trs if tr[1].size]
            t0 = min(float(t[0]) for t in t_all)
            t1 = max(float(t[-1]) for t in t_all)
            grid = np.arange(t0, t1 + 1e-9, dt)
            taus = [
                (float(t[0]) - onset[v][rid], float(t[-1]) - onset[v][rid])
                for v, trs in env.items()
                for rid, t, _, _ in trs
                if t.size and math.isfinite(onset[v].get(rid, math.nan))
            ]
            for v, trs in env.items():
                if not trs:
                    continue
                Z = np.array([_on_grid(t, z, grid) for _, t, z, _ in trs])
                _band(axes[0], grid, Z, col[v], f"{v} (n={len(trs)})")
                if taus:
                    tg = np.arange(max(-10.0, min(a for a, _ in taus)), max(b for _, b in taus), dt)
                    Za = np.array(
                        [
                            _on_grid(t - onset[v][rid], z, tg)
                            for rid, t, z, _ in trs
                            if math.isfinite(onset[v].get(rid, math.nan))
                        ]
                    )
                    if Za.size:
                        _band(axes[1], tg, Za, col[v], v)
            axes[0].set_xlabel("$t$ (s)")
            axes[1].set_xlabel("time since the fault onset (s)")
            for ax in axes:
                ax.set_ylabel("$z_1$: median, 5-95 %")
            axes[0].legend(loc="upper right")
            if not taus:
                axes[1].set_visible(False)
            files += save_figure(fig, outdir / "envelope")

        # Scatter ---------------------------------------------------------------------
        metric = spec.summary["scatter_metric"]
        keys = _numeric_params(rows)
        if keys:
            ncols = min(3, len(keys))
            nrows = math.ceil(len(keys) / ncols)
            fig = new_figure(DOUBLE_COLUMN, 2.0 * nrows + 0.3)
            axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
            positive = True
            for ax, k in zip(axes, keys, strict=False):
                for v, rs in rows.items():
                    x = np.array([float(r["params"].get(k, math.nan)) for r in rs])
                    y = np.array([_scalar_metric(r, metric) for r in rs])
                    ok = np.array([r["status"] == "ok" for r in rs])
                    good = np.isfinite(y)
                    positive &= bool(np.all(y[good & ok] > 0)) if (good & ok).any() else True
                    ax.scatter(
                        x[ok & good], y[ok & good], s=4, color=col[v], alpha=0.6, lw=0, label=v
                    )
                    if (~ok & good).any():
                        ax.scatter(
                            x[~ok & good], y[~ok & good], s=10, color=col[v], marker="x", lw=0.6
                        )
                ax.set_xlabel(k)
                ax.set_ylabel(metric.replace("_", " "))
                ax.margins(x=0.05)
            for ax in axes[len(keys) :]:
                ax.set_visible(False)
            if positive:
                for ax in axes[: len(keys)]:
                    lo, hi = ax.get_ylim()
                    if lo > 0 and hi / lo > 30:
                        ax.set_yscale("log")
            axes[0].legend(loc="best", markerscale=2)
            files += save_figure(fig, outdir / f"scatter_{metric}")

        # Success against each drawn parameter -----------------------------------------
        if curves:
            files += save_figure(plot_curves(curves, col), outdir / "success_by_parameter")
    return files


def _scalar_metric(r: Mapping[str, Any], name: str) -> float:
    v = r.get(name, math.nan)
    return float(v) if v is not None else math.nan


def _numeric_params(rows: Mapping[str, list[dict[str, Any]]]) -> list[str]:
    keys: dict[str, set[float]] = {}
    for rs in rows.values():
        for r in rs:
            for k, v in r["params"].items():
                if isinstance(v, (int, float)) and not isinstance(v, bool):
                    keys.setdefault(k, set()).add(float(v))
    return [k for k, vals in keys.items() if len(vals) > 1]


def _on_grid(t: np.ndarray, z: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """``z(t)`` interpolated on ``grid``, NaN outside the run's time span."""
    if not t.size:
        return np.full(grid.shape, np.nan)
    out = np.interp(grid, t, z)
    out[(grid < t[0] - 1e-9) | (grid > t[-1] + 1e-9)] = np.nan
    return out


def _band(ax: Any, t: np.ndarray, Z: np.ndarray, color: str, label: str) -> None:
    lo, med, hi = np.nanquantile(Z, [0.05, 0.5, 0.95], axis=0)
    ax.fill_between(t, lo, hi, color=color, alpha=0.25, lw=0)
    ax.plot(t, med, color=color, label=label)
