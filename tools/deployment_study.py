"""The deployment study (docs/deployment.md): success-rate curves from the campaign stores of
examples/deploy_*.toml, the smallest sample rate and actuator limit at which each controller
keeps 90% success, and the measured stability limit (sample rate) of a constant set.

    arftc campaign examples/deploy_rate.toml --out campaigns/deploy_rate --workers 2   # etc.
    python tools/deployment_study.py curves campaigns --out docs/deployment
    python tools/deployment_study.py limit --lo 5000 --hi 10000 --out docs/deployment/limit.json

``curves`` reads ``DIR/deploy_{rate,limit,noise,delay}/campaign.sqlite`` and writes one figure per
axis (``success_<axis>.png``), ``results.json`` and ``results.md`` (the tables of the docs page).
``limit`` bisects the sample rate between an unstable ``lo`` and a stable ``hi`` for the Case 2
scenario with the fault moved to 4 s and a 10 s horizon (``--set`` overrides added): "stable"
means the run ends with status ok.
"""

from __future__ import annotations

import argparse
import json
import sqlite3
import sys
import time
from pathlib import Path
from typing import Literal, TypedDict

import numpy as np

Axis = Literal["rate", "limit", "noise", "delay"]
# axis: (the campaign's parameter, the figure's label, logarithmic x axis)
AXES: dict[Axis, tuple[str, str, bool]] = {
    "rate": ("implementation.sample_rate", "sample rate (Hz)", True),
    "limit": ("implementation.limits[1]", "limit $U_2$ of the healthy actuator", True),
    "noise": ("implementation.noise_std", "noise standard deviation", False),
    "delay": ("implementation.delay", "measurement delay (samples of 1 ms)", False),
}
TARGET = 0.9


class Cell(TypedDict):
    """The runs of one variant at one grid value of an axis (:func:`read_axis`)."""

    n: int
    success: int
    status: dict[str, int]
    sat: list[float]
    wall: float


class BaselineResult(TypedDict):
    """One variant of the continuous baseline campaign (``results["baseline"]``)."""

    success: int
    n: int
    status: dict[str, int]


class AxisResult(TypedDict):
    """One variant's curve along an axis (``results[axis][variant]``)."""

    values: list[float]
    n: list[int]
    success_rate: list[float]
    wilson95: list[tuple[float, float]]
    status: list[dict[str, int]]
    median_saturated_time: list[float]
    wall_time: float
    smallest_keeping_90: float | None


class Results(TypedDict, total=False):
    """What :func:`curves` writes to results.json: the baseline (when its store exists) and
    the axes whose stores exist, in the order of :data:`AXES`."""

    baseline: dict[str, BaselineResult]
    rate: dict[str, AxisResult]
    limit: dict[str, AxisResult]
    noise: dict[str, AxisResult]
    delay: dict[str, AxisResult]


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return (float("nan"), float("nan"))
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def read_axis(store: Path, key: str) -> dict[str, dict[float, Cell]]:
    conn = sqlite3.connect(f"file:{store}?mode=ro", uri=True)
    rows = conn.execute(
        "SELECT variant, params, success, status, saturated_time, wall_time FROM runs"
    ).fetchall()
    out: dict[str, dict[float, Cell]] = {}
    for variant, params, success, status, sat_t, wall in rows:
        x = float(json.loads(params)[key])
        cell = out.setdefault(variant, {}).setdefault(
            x, {"n": 0, "success": 0, "status": {}, "sat": [], "wall": 0.0}
        )
        cell["n"] += 1
        cell["success"] += int(success)
        cell["status"][status] = cell["status"].get(status, 0) + 1
        cell["sat"].append(float("nan") if sat_t is None else sat_t)
        cell["wall"] += wall or 0.0
    return out


def smallest_keeping(cells: dict[float, Cell], target: float) -> float | None:
    """The smallest grid value from which on (every larger value too) the success rate is
    at least ``target``; None when even the largest value misses it."""
    xs = sorted(cells)
    best = None
    for x in reversed(xs):
        c = cells[x]
        if c["success"] / c["n"] >= target:
            best = x
        else:
            break
    return best


def read_baseline(store: Path) -> dict[str, tuple[int, int]]:
    """Successes and runs per variant of the continuous baseline campaign."""
    if not store.exists():
        return {}
    conn = sqlite3.connect(f"file:{store}?mode=ro", uri=True)
    rows = conn.execute("SELECT variant, SUM(success), COUNT(*) FROM runs GROUP BY variant")
    out = {v: (int(k), int(n)) for v, k, n in rows.fetchall()}
    BASE_STATUS.clear()
    for v, st, n in conn.execute("SELECT variant, status, COUNT(*) FROM runs GROUP BY 1, 2"):
        BASE_STATUS.setdefault(v, {})[st] = int(n)
    return out


BASE_STATUS: dict[str, dict[str, int]] = {}


def curves(root: Path, out: Path) -> Results:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    out.mkdir(parents=True, exist_ok=True)
    results: Results = {}
    base = read_baseline(root / "deploy_baseline" / "campaign.sqlite")
    if base:
        results["baseline"] = {
            v: {"success": k, "n": n, "status": BASE_STATUS.get(v, {})}
            for v, (k, n) in base.items()
        }
    for axis, (key, label, logx) in AXES.items():
        store = root / f"deploy_{axis}" / "campaign.sqlite"
        if not store.exists():
            continue
        data = read_axis(store, key)
        if not data:
            continue
        fig = Figure(figsize=(5.0, 3.0))
        ax = fig.subplots()
        res_axis: dict[str, AxisResult] = {}
        for variant in sorted(data):
            cells = data[variant]
            xs = sorted(cells)
            rates = [cells[x]["success"] / cells[x]["n"] for x in xs]
            ci = [wilson(cells[x]["success"], cells[x]["n"]) for x in xs]
            xp = xs
            line = ax.plot(xp, rates, marker="o", label=variant)[0]
            if variant in base:  # the continuous ideal loop on the same draws
                k, n = base[variant]
                ax.axhline(k / n, color=line.get_color(), lw=0.8, ls=":")
            ax.fill_between(
                xp, [c[0] for c in ci], [c[1] for c in ci], color=line.get_color(), alpha=0.12
            )
            res_axis[variant] = {
                "values": xs,
                "n": [cells[x]["n"] for x in xs],
                "success_rate": rates,
                "wilson95": ci,
                "status": [cells[x]["status"] for x in xs],
                "median_saturated_time": [float(np.nanmedian(cells[x]["sat"])) for x in xs],
                "wall_time": float(sum(cells[x]["wall"] for x in xs)),
                "smallest_keeping_90": smallest_keeping(cells, TARGET)
                if axis in ("rate", "limit")
                else None,
            }
        if logx:
            ax.set_xscale("log")
        elif axis == "noise":
            ax.set_xscale("symlog", linthresh=1e-3)
        ax.axhline(TARGET, color="0.5", lw=0.7, ls="--")
        ax.set_ylim(-0.03, 1.03)
        ax.set_xlabel(label)
        ax.set_ylabel("success rate")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(out / f"success_{axis}.png", dpi=150)
        results[axis] = res_axis
    (out / "results.json").write_text(json.dumps(results, indent=1))
    (out / "results.md").write_text(markdown(results))
    return results


def markdown(results: Results) -> str:
    lines = []
    base = results.get("baseline")
    if base:
        summary = ", ".join(
            f"{v} {b['success'] / b['n']:.0%} ({b['n']}; "
            + ", ".join(f"{k} {c}" for k, c in sorted(b.get("status", {}).items()))
            + ")"
            for v, b in sorted(base.items())
        )
        lines.append(
            f"**Baseline**, the continuous ideal loop on the same draws (dotted lines in the "
            f"figures), success rate (runs): {summary}.\n"
        )
    for axis in AXES:  # results holds the axes in this order, after the baseline
        if axis not in results:
            continue
        res = results[axis]
        key, label, _ = AXES[axis]
        variants = sorted(res)
        xs = res[variants[0]]["values"]
        lines.append(f"**{label}** (`{key}`), success rate (runs per cell):\n")
        lines.append("| variant | " + " | ".join(f"{x:g}" for x in xs) + " |")
        lines.append("|---|" + "---:|" * len(xs))
        for v in variants:
            r = res[v]
            cells = [f"{p:.0%} ({n})" for p, n in zip(r["success_rate"], r["n"], strict=True)]
            lines.append(f"| {v} | " + " | ".join(cells) + " |")
        lines.append("")
        lines.append("| variant | " + " | ".join(f"{x:g}" for x in xs) + " |")
        lines.append("|---|" + "---:|" * len(xs))
        for v in variants:
            st = res[v]["status"]
            cells = [", ".join(f"{k} {c}" for k, c in sorted(s.items())) for s in st]
            lines.append(f"| {v} statuses | " + " | ".join(cells) + " |")
        lines.append("")
        if axis in ("rate", "limit"):
            for v in variants:
                smallest = res[v]["smallest_keeping_90"]
                txt = (
                    f"{smallest:g}"
                    if smallest is not None
                    else f"none of the values up to {xs[-1]:g}"
                )
                lines.append(f"- {v}: smallest {label} keeping >= 90% success: **{txt}**")
            lines.append("")
        wall = sum(res[v]["wall_time"] for v in variants)
        lines.append(f"Simulated wall time of this campaign's runs: {wall:.0f} s.\n")
    return "\n".join(lines)


BEGIN = "<!-- results: written by tools/deployment_study.py, do not edit -->"
END = "<!-- end of results -->"


def limit_markdown(res: dict) -> str:
    sets = ", ".join(f"`{k} = {v}`" for k, v in res["sets"].items()) or "the default constants"
    rows = "\n".join(
        f"| {e['rate']:g} | {e['status']} | {e['t_end']:g} |"
        for e in sorted(res["log"], key=lambda e: e["rate"])
    )
    return (
        f"**Stability limit ({sets})**, bisection on Case 2 with the fault at 4 s, 10 s, "
        f"linear hold, plant by RK4 (2 steps per sample): unstable at "
        f"**{res['unstable_at']:g} Hz**, stable at **{res['stable_at']:g} Hz** "
        f"({res['wall_time']:.0f} s of wall time).\n\n| sample rate (Hz) | status | t reached (s) |"
        f"\n|---:|---|---:|\n{rows}\n"
    )


def stable_at(rate: float, sets: dict[str, object]) -> tuple[bool, str, float]:
    from arftc.config.files import load_scenario

    over = {
        "faults[0].onset": 4.0,
        "simulation.t_final": 10.0,
        "simulation.method": "rk",
        "simulation.rk_substeps": 2,
        "simulation.jit": True,
        **sets,
        "implementation.sample_rate": float(rate),
    }
    r = load_scenario("paper-case2-v1", over).run()
    return r.ok, r.status.value, float(r.t[-1])


def limit(lo: float, hi: float, step: float, sets: dict[str, object], out: Path) -> dict:
    t0 = time.perf_counter()
    log = []
    for rate in (lo, hi):
        ok, status, t_end = stable_at(rate, sets)
        log.append({"rate": rate, "ok": ok, "status": status, "t_end": t_end})
        print(json.dumps(log[-1]), flush=True)
    if log[0]["ok"] or not log[1]["ok"]:
        res: dict[str, object] = {"error": "lo must be unstable and hi stable", "log": log}
    else:
        while hi - lo > step:
            mid = round((lo + hi) / 2 / step) * step
            if mid in (lo, hi):
                break
            ok, status, t_end = stable_at(mid, sets)
            log.append({"rate": mid, "ok": ok, "status": status, "t_end": t_end})
            print(json.dumps(log[-1]), flush=True)
            lo, hi = (lo, mid) if ok else (mid, hi)
        res = {"unstable_at": lo, "stable_at": hi, "log": log}
    res |= {"sets": sets, "wall_time": time.perf_counter() - t0}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1))
    return res


EXAMPLE = {
    "controller.gamma_mu": 3.0,
    "controller.gamma_nu": 3.0,
    "simulation.t_final": 40.0,
    "simulation.method": "rk",
    "simulation.rk_substeps": 2,
    "implementation.sample_rate": 1000.0,
    "implementation.limits": [0.0, 40.0],
    "implementation.noise_std": 0.0005,
}


def figure(out: Path) -> dict:
    """One sampled run of Case 2 with every option on, drawn by arftc.plots.plot_run."""
    from arftc.config.files import load_scenario
    from arftc.plots import plot_run

    r = load_scenario("paper-case2-v1", EXAMPLE).run()
    out.parent.mkdir(parents=True, exist_ok=True)
    plot_run(r, out, signals=("y", "z1", "u"), title="Case 2, sampled at 1 kHz (see EXAMPLE)")
    info = r.meta["implementation"]
    return {"status": r.status.value, "t_end": float(r.t[-1]), **info}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("curves")
    c.add_argument("root", type=Path)
    c.add_argument("--out", type=Path, default=Path("docs/deployment"))
    c.add_argument("--limit", type=Path, help="the JSON of `limit`, quoted on the page")
    c.add_argument("--page", type=Path, help="rewrite the block between the results markers")
    m = sub.add_parser("limit")
    m.add_argument("--lo", type=float, required=True)
    m.add_argument("--hi", type=float, required=True)
    m.add_argument("--step", type=float, default=250.0)
    m.add_argument("--set", action="append", default=[], help="KEY=JSON_VALUE")
    m.add_argument("--out", type=Path, required=True)
    f = sub.add_parser("figure")
    f.add_argument("--out", type=Path, default=Path("docs/deployment/example_run.png"))
    a = ap.parse_args(argv)
    if a.cmd == "figure":
        print(json.dumps(figure(a.out), indent=1))
    elif a.cmd == "curves":
        res = curves(a.root, a.out)
        text = markdown(res)
        if a.limit is not None:
            text = limit_markdown(json.loads(a.limit.read_text())) + "\n" + text
        print(text)
        if a.page is not None:
            page = a.page.read_text()
            head, rest = page.split(BEGIN, 1)
            _, tail = rest.split(END, 1)
            a.page.write_text(f"{head}{BEGIN}\n{text}\n{END}{tail}")
    else:
        sets = {k: json.loads(v) for k, v in (s.split("=", 1) for s in a.set)}
        print(json.dumps(limit(a.lo, a.hi, a.step, sets, a.out), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
