"""Endurance runs of ARFTC (scenario ``endurance-cycles-v1``) and their report, docs/endurance.md.

    python tools/endurance_report.py run VARIANT --out DIR [--t-final 3600] [--window 60]
    python tools/endurance_report.py memory plain|stream T --out DIR
    python tools/endurance_report.py report DIR --doc docs/endurance.md

``run`` streams one variant (``full``, ``no-switching-sigma``: ``ablate = ["switching_sigma"]``,
``plain-integral``: that and ``sigma_psi = 0``, i.e. no leakage on any estimate) with
:func:`arftc.simulate.endurance.run_streaming` on a 0.01 s grid, and saves
``DIR/VARIANT.npz`` and ``.json`` (peak RSS, wall and CPU time included); ``report`` computes
the drift, per-cycle peaks and bursts from those files and writes the Markdown and a figure.
``memory`` measures the peak RSS of one run of ``T`` seconds in this process: ``plain``
(``Scenario.run``, every state kept on the scenario's 0.1 s grid) or ``stream`` (60 s windows,
0.01 s grid), into ``DIR/memory-MODE-T.json``.
Every number of the report comes from the saved records.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from arftc.scenarios.endurance import EVENTS, endurance_scenario
from arftc.scenarios.paper import with_params
from arftc.simulate.endurance import run_streaming

# the ARFTC constants each variant changes (keyword arguments of with_params)
VARIANTS: dict[str, dict[str, object]] = {
    "full": {},
    "no-switching-sigma": {"ablate": ("switching_sigma",)},
    "plain-integral": {"ablate": ("switching_sigma",), "sigma_psi": 0.0},
}
PERIOD = 300.0
ESTIMATES = ("norm_theta_hat", "psi_hat", "k", "l")


def run(variant: str, out: Path, t_final: float, window: float) -> dict:
    sc = endurance_scenario(t_final)
    if VARIANTS[variant]:
        sc = with_params(sc, **VARIANTS[variant])
    wall0, cpu0 = time.perf_counter(), time.process_time()
    rec = run_streaming(sc.loop, sc.x0, replace(sc.options, dt=0.01), window=window)
    out.mkdir(parents=True, exist_ok=True)
    # allow_pickle given (its default) so that no key of the log can be taken for it
    np.savez(out / f"{variant}.npz", allow_pickle=True, t=rec.t, **rec.log)
    meta = {
        "variant": variant,
        "changes": {
            k: list(v) if isinstance(v, tuple) else v for k, v in VARIANTS[variant].items()
        },
        "t_final": t_final,
        "window": window,
        "dt": 0.01,
        "status": rec.status.value,
        "failure": None if rec.failure is None else rec.failure.message,
        "wall_time": time.perf_counter() - wall0,
        "cpu_time": time.process_time() - cpu0,
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "windows": rec.windows,
        "n_steps": int(sum(w["n_steps"] for w in rec.windows)),
    }
    (out / f"{variant}.json").write_text(json.dumps(meta, indent=1))
    return meta


def memory(mode: str, t_final: float, out: Path) -> dict:
    sc = endurance_scenario(t_final)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    if mode == "plain":
        r = sc.run()
        status, peak = r.status.value, float(np.abs(r.z1[r.t > 50]).max())
    else:
        rec = run_streaming(sc.loop, sc.x0, replace(sc.options, dt=0.01), window=60.0)
        status, peak = rec.status.value, rec.max_abs_z1(60.0, t_final)
    m = {"mode": mode, "T": t_final, "status": status, "max_z1_after50": peak,
         "wall": time.perf_counter() - wall0, "cpu": time.process_time() - cpu0,
         "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    (out / f"memory-{mode}-{t_final:g}.json").write_text(json.dumps(m))
    return m


def analyse(meta: dict, log: dict) -> dict:
    """Per-cycle peaks, the first post-fault peak, bursts and the drift of the estimates."""
    ws = meta["windows"]
    t_end = ws[-1]["t1"]
    n_cycles = int(np.ceil(t_end / PERIOD - 1e-9))  # a run that failed: its partial cycle too

    def peak(a: float, b: float) -> float:
        return max((w["max_abs_z1"] for w in ws if w["t1"] > a + 1e-9 and w["t0"] < b - 1e-9),
                   default=float("nan"))  # fmt: skip

    first = peak(EVENTS[0], EVENTS[1])  # the first stuck phase of the first cycle
    cycles = [peak(j * PERIOD, (j + 1) * PERIOD) for j in range(n_cycles)]
    late = [(j, p) for j, p in enumerate(cycles) if j >= 1 and p > first]
    t = log["t"]
    ends = {}
    for name in ESTIMATES:
        v = log[name]
        ends[name] = [float(v[np.searchsorted(t, (j + 1) * PERIOD, side="right") - 1])
                      for j in range(n_cycles)]  # fmt: skip
    drift = {}
    for name, values in ends.items():
        e = np.asarray(values)
        after = log[name][t >= PERIOD]
        slope = float(np.polyfit(np.arange(1, n_cycles) * PERIOD / 3600.0, e[1:], 1)[0])
        drift[name] = {
            "end_cycle1": float(e[0]),
            "end_last": float(e[-1]),
            "change_after_cycle1": float(e[-1] - e[0]),
            "slope_per_hour": slope,
            "min_after_cycle1": float(after.min()),
            "max_after_cycle1": float(after.max()),
        }
    return {"first_peak": first, "cycles": cycles, "bursts": late, "drift": drift,
            "ends": ends, "n_cycles": n_cycles}  # fmt: skip


def _g(v: float) -> str:
    return f"{v:.4g}"


def report(d: Path, doc: Path) -> None:
    runs = {}
    for v in VARIANTS:
        if (d / f"{v}.json").exists():
            meta = json.loads((d / f"{v}.json").read_text())
            log = dict(np.load(d / f"{v}.npz"))
            runs[v] = (meta, log, analyse(meta, log))
    lines = [
        "# Endurance runs",
        "",
        "<!-- generated by `python tools/endurance_report.py report` from the saved records; "
        "do not edit by hand -->",
        "",
        "Scenario `endurance-cycles-v1` (`src/arftc/scenarios/endurance.py`): the paper's plant "
        "and ARFTC constants, cycles of 300 s on actuator 1: stuck at 6 + 2 (0.5 sin t) at +60 s, "
        "repaired at +120 s, 50% loss of effectiveness at +180 s, repaired at +240 s; "
        "y_r = sin(0.5 t) + 0.5 sin(2 pi t / 1200). No measurement noise (not available in this "
        "branch). Streamed with `arftc.simulate.endurance.run_streaming`: 60 s windows on a 0.01 s "
        "grid, metrics per window, the estimates logged every 1 s.",
        "",
        "Variants: `full` (switching sigma on thetahat, constant leakage sigma_psi on psihat), "
        '`no-switching-sigma` (`ablate = ["switching_sigma"]`), `plain-integral` (that and '
        "`sigma_psi = 0`: no leakage on any estimate).",
        "",
        "## Runs",
        "",
        "| variant | horizon (s) | status | solver steps | wall time (s) | CPU time (s) | peak RSS (MiB) |",
        "|---|---|---|---|---|---|---|",
    ]
    for v, (m, _, _) in runs.items():
        lines.append(f"| {v} | {m['t_final']:g} | {m['status']} | {m['n_steps']} | "
                     f"{m['wall_time']:.0f} | {m['cpu_time']:.0f} | {m['peak_rss_mib']:.0f} |")  # fmt: skip
    mem = sorted((json.loads(f.read_text()) for f in d.glob("memory-*.json")),
                 key=lambda m: (m["mode"], m["T"]))  # fmt: skip
    if mem:
        lines += ["", "Peak RSS of one run in a fresh process (`memory`): `plain` keeps every state "
                  "on the 0.1 s output grid (`Scenario.run`), `stream` keeps one 60 s window of "
                  "the 0.01 s grid.", "",
                  "| mode | horizon (s) | status | peak RSS (MiB) | wall (s) | CPU (s) | max abs z1 after 50 s |",
                  "|---|---|---|---|---|---|---|"]  # fmt: skip
        for m in mem:
            lines.append(f"| {m['mode']} | {m['T']:g} | {m['status']} | {m['maxrss_mb']:.0f} | "
                         f"{m['wall']:.0f} | {m['cpu']:.0f} | {_g(m['max_z1_after50'])} |")  # fmt: skip
    lines += ["", "Wall times on a shared 2-core machine under load (CPU time is this process's).",
              "", "## Drift of the estimates after the first cycle", "",
              "End-of-cycle values: after cycle 1, after the last cycle, their change, the "
              "least-squares slope over the cycle ends 2..N (per hour), and the range over "
              "t >= 300 s.", "",
              "| variant | estimate | end of cycle 1 | end of last | change | slope /h | min | max |",
              "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for v, (_, _, a) in runs.items():
        for name, dr in a["drift"].items():
            lines.append(
                f"| {v} | {name} | {_g(dr['end_cycle1'])} | {_g(dr['end_last'])} | "
                f"{_g(dr['change_after_cycle1'])} | {_g(dr['slope_per_hour'])} | "
                f"{_g(dr['min_after_cycle1'])} | {_g(dr['max_after_cycle1'])} |"
            )
    lines += ["", "## Largest |z1| per cycle and bursts", "",
              "The first post-fault peak is the peak of |z1| during the first stuck phase "
              "(60-120 s); a burst is a later cycle whose peak exceeds it.", ""]  # fmt: skip
    for v, (_, _, a) in runs.items():
        cyc = ", ".join(_g(p) for p in a["cycles"])
        b = a["bursts"]
        verdict = (f"{len(b)} burst(s), in cycles {', '.join(str(j + 1) for j, _ in b)}"
                   if b else "no burst")  # fmt: skip
        end = runs[v][0]["windows"][-1]["t1"]
        lines.append(f"- `{v}` (ran to t = {end:g} s, {runs[v][0]['status']}): first post-fault "
                     f"peak {_g(a['first_peak'])}; per cycle: {cyc}; "
                     f"{verdict}; largest after the first cycle: "
                     f"{_g(max(a['cycles'][1:], default=float('nan')))}.")  # fmt: skip
    if "full" in runs and len(runs) > 1:
        lines += ["", "## Switching sigma against no leakage", ""]
        df = runs["full"][2]["drift"]
        for v, (_, _, a) in runs.items():
            if v == "full":
                continue
            for name in ESTIMATES:
                x, y = a["drift"][name], df[name]
                lines.append(
                    f"- `{v}` vs `full`, {name}: change after cycle 1 {_g(x['change_after_cycle1'])} "
                    f"vs {_g(y['change_after_cycle1'])}; slope {_g(x['slope_per_hour'])}/h vs "
                    f"{_g(y['slope_per_hour'])}/h."
                )
    lines += ["", "![endurance](endurance.png)", ""]
    doc.write_text("\n".join(lines) + "\n")
    _figure(runs, doc.parent / "endurance.png")


def _figure(runs: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(5, 1, figsize=(10, 11), sharex=True)
    for v, (_, log, _) in runs.items():
        t = log["t"] / 60.0
        axes[0].plot(t, np.abs(log["z1"]), lw=0.5, label=v)
        for ax, name in zip(axes[1:], ESTIMATES, strict=True):
            ax.plot(t, log[name], lw=0.8, label=v)
            ax.set_ylabel(name)
    axes[0].set_ylabel("|z1| (1 s samples)")
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t (min)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("variant", choices=list(VARIANTS))
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--t-final", type=float, default=3600.0)
    r.add_argument("--window", type=float, default=60.0)
    mm = sub.add_parser("memory")
    mm.add_argument("mode", choices=["plain", "stream"])
    mm.add_argument("t_final", type=float)
    mm.add_argument("--out", type=Path, required=True)
    p = sub.add_parser("report")
    p.add_argument("dir", type=Path)
    p.add_argument("--doc", type=Path, default=Path("docs/endurance.md"))
    a = ap.parse_args(argv)
    if a.cmd == "memory":
        print(json.dumps(memory(a.mode, a.t_final, a.out)))
    elif a.cmd == "run":
        m = run(a.variant, a.out, a.t_final, a.window)
        print(json.dumps({k: v for k, v in m.items() if k != "windows"}))
    else:
        report(a.dir, a.doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
