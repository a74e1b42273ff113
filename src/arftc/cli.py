"""Command-line interface: thin, parses and calls the library."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click
import numpy as np

from . import __version__
from ._validation import ConfigError


def _fail(msg: str, code: int = 2) -> None:
    click.echo(f"error: {msg}", err=True)
    sys.exit(code)


@click.group()
@click.version_option(__version__, prog_name="arftc")
def main() -> None:
    """Adaptive robust fault-tolerant control (ARFTC): simulate, reproduce, compare."""


@main.command("list")
def list_cmd() -> None:
    """List the built-in scenarios."""
    from .scenarios.builtin import BUILTIN

    for sid, make in BUILTIN.items():
        click.echo(f"{sid:28s} {make().description}")


@main.command()
@click.argument("scenario")
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False),
    default="results",
    show_default=True,
    help="Directory for the result files and figure.",
)
@click.option("--t-final", type=float, default=None, help="Override the horizon (s).")
@click.option(
    "--set",
    "sets",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a key of the scenario, e.g. simulation.t_final=31 or faults[0].eta=0.5.",
)
def run(scenario: str, out: str, t_final: float | None, sets: tuple[str, ...]) -> None:
    """Run SCENARIO (a built-in ID, see `arftc list`, or a .toml file) and write its results."""
    from .plots import plot_run
    from .scenarios.schema import OUTPUT_FORMATS

    extra = {} if t_final is None else {"simulation.t_final": t_final}
    sc = _load_scenario_or_exit(scenario, sets, extra)
    outputs = sc.extra.get("outputs") or {}
    try:
        result = sc.run()
    except ConfigError as exc:
        _fail(str(exc))
        return
    outdir = Path(out)
    try:
        files = result.save(outdir / sc.id, tuple(outputs.get("formats", OUTPUT_FORMATS)))
        if outputs.get("figure", True):
            fig_base = outdir / f"{sc.id}_figure"
            plot_run(result, fig_base)
            files += [fig_base.with_suffix(".png"), fig_base.with_suffix(".pdf")]
    except OSError as exc:
        _fail(f"{out}: cannot write the results: {exc.strerror or exc}")
        return
    _summary(sc.id, result)
    click.echo(f"wrote {', '.join(str(f) for f in files)}")
    if not result.ok:
        sys.exit(1)


def _load_scenario_or_exit(
    target: str, sets: tuple[str, ...], extra: dict[str, object] | None = None
):  # type: ignore[no-untyped-def]
    """The scenario of a built-in ID or file with ``--set`` overrides; user errors exit 2."""
    from .scenarios.schema import ScenarioError
    from .scenarios.toml_io import load_scenario

    try:
        overrides = {**(extra or {}), **_parse_sets(sets)}
        return load_scenario(target, overrides)
    except ScenarioError as exc:
        for line in exc.lines():
            click.echo(line, err=True)
        sys.exit(2)
    except ConfigError as exc:
        _fail(str(exc))


@main.command()
@click.argument("scenario")
@click.option(
    "--out",
    "out",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write the TOML to this file instead of stdout.",
)
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE", help="Override a key.")
def show(scenario: str, out: str | None, sets: tuple[str, ...]) -> None:
    """Print SCENARIO (a built-in ID or a .toml file) fully resolved, defaults filled in, as TOML."""
    from .scenarios.schema import ScenarioError
    from .scenarios.toml_io import scenario_toml

    sc = _load_scenario_or_exit(scenario, sets)
    try:
        text = scenario_toml(sc)
    except ScenarioError as exc:
        for line in exc.lines():
            click.echo(line, err=True)
        sys.exit(2)
    if out is None:
        click.echo(text, nl=False)
        return
    try:
        Path(out).write_text(text)
    except OSError as exc:
        _fail(f"{out}: cannot write: {exc.strerror or exc}")
    click.echo(f"wrote {out}")


@main.command()
@click.argument("file")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE", help="Override a key.")
def validate(file: str, sets: tuple[str, ...]) -> None:
    """Check a scenario FILE (or built-in ID) without simulating: 'ok: FILE' or one line per problem."""
    _load_scenario_or_exit(file, sets)
    click.echo(f"ok: {file}")


def _parse_sets(items: tuple[str, ...]) -> dict[str, object]:
    """``key=value`` pairs; values are TOML literals (numbers, arrays, strings, booleans), never code."""
    import tomllib

    out: dict[str, object] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError("--set", f"expected key=value, got {item!r}")
        try:
            out[key] = tomllib.loads(f"v = {raw.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            out[key] = raw.strip()  # a bare word: keep as string (e.g. law=literal)
    return out


@main.command()
@click.option(
    "--out", "out", type=click.Path(file_okay=False), default="results", show_default=True
)
@click.option(
    "--t-final",
    type=float,
    default=60.0,
    show_default=True,
    help="Horizon (s); the fault is at 30 s.",
)
@click.option(
    "--preset",
    "presets",
    multiple=True,
    type=click.Choice(["default", "printed"]),
    help="Parameter set(s) (default: both).",
)
@click.option(
    "--set",
    "sets",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a design constant, e.g. arftc.c=[2.0,12.0] or rac.l=2.0 (repeatable).",
)
def reproduce(out: str, t_final: float, presets: tuple[str, ...], sets: tuple[str, ...]) -> None:
    """Reproduce the paper: Cases 1-3 with ARFTC and RAC, Figs. 1-4, metrics table and report.md."""
    from .report import reproduce as run_reproduction

    try:
        overrides = _parse_sets(sets)
        rep = run_reproduction(
            out,
            t_final=t_final,
            presets=presets or ("default", "printed"),
            overrides=overrides,
            progress=click.echo,
        )
    except ConfigError as exc:
        _fail(str(exc))
        return
    click.echo((Path(out) / "metrics.md").read_text())
    for c in rep.claims:
        click.echo(f"[{c['verdict']}] {c['id']}: {c['statement']} {c['numbers']}")
    click.echo(
        f"wrote {len(rep.files)} files under {out} in {rep.wall_time:.1f} s; see {Path(out) / 'report.md'}"
    )


def _summary(name: str, result) -> None:  # type: ignore[no-untyped-def]
    t, z1 = result.t, result.z1
    m = t >= 5.0
    info = {
        "scenario": name,
        "status": result.status.value,
        "max|z1| (t>=5)": float(np.max(np.abs(z1[m]))) if m.any() else float("nan"),
        "rms z1 (t>=5)": float(np.sqrt(np.mean(z1[m] ** 2))) if m.any() else float("nan"),
        "max|u_k|": np.max(np.abs(result["u"]), axis=0).round(3).tolist(),
        "wall time (s)": round(result.meta["wall_time"], 3),
    }
    if result.failure:
        info["failure"] = result.failure.to_dict()
    click.echo(json.dumps(info, indent=2))


from . import cli_results  # noqa: E402,F401  (registers export, plot)

# ---------------------------------------------------------------------------------------------
# Campaigns (arftc.campaign): campaign, summarize, rerun
# ---------------------------------------------------------------------------------------------


@main.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@click.option(
    "--runs", type=click.IntRange(min=1), default=None, help="Draws (overrides campaign.runs)."
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=None,
    help="Local worker processes (default: all cores).",
)
@click.option(
    "--dask",
    "dask_address",
    default=None,
    metavar="ADDRESS",
    help="Use this distributed scheduler instead.",
)
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False),
    default=None,
    help="Campaign directory (store, plots, summary.md); default campaigns/<name>.",
)
@click.option(
    "--resume", is_flag=True, help="Finish a campaign in --out without repeating its runs."
)
@click.option(
    "--progress/--no-progress", default=True, show_default=True, help="Progress bar on stderr."
)
def campaign(
    spec: str,
    runs: int | None,
    workers: int | None,
    dask_address: str | None,
    out: str | None,
    resume: bool,
    progress: bool,
) -> None:
    """Run the Monte Carlo campaign SPEC (a campaign .toml file) and summarise it."""
    import signal

    from .campaign.runner import run_campaign
    from .campaign.spec import CampaignError, load_spec
    from .campaign.summary import summarize
    from .scenarios.schema import ScenarioError

    try:
        sp = load_spec(spec, runs=runs)
    except ScenarioError as exc:
        for line in exc.lines():
            click.echo(line, err=True)
        sys.exit(2)
    outdir = Path(out) if out is not None else Path("campaigns") / sp.name
    # SIGTERM ends the campaign like Ctrl-C: workers stopped, the session recorded
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))
    try:
        rep = run_campaign(
            sp, outdir, workers=workers, dask=dask_address, resume=resume, progress=progress
        )
        summ = summarize(outdir)
    except CampaignError as exc:
        _fail(str(exc))
        return
    click.echo(
        f"{rep.done_now} simulations in {rep.wall_time:.1f} s ({rep.rate:.3g} per s, "
        f"backend {rep.backend}, {rep.workers or '-'} workers); peak RSS {rep.maxrss_self_mib:.0f} MiB "
        f"(parent), {rep.maxrss_children_mib:.0f} MiB (largest worker)"
    )
    click.echo(summ.table())
    click.echo(
        f"wrote {outdir / 'campaign.sqlite'}, {outdir / 'summary.md'} and {len(summ.plots)} plot files"
    )


@main.command()
@click.argument("directory", type=click.Path(file_okay=False))
@click.option("--no-plots", is_flag=True, help="Only summary.md.")
def summarize(directory: str, no_plots: bool) -> None:
    """Summarise the campaign in DIRECTORY: success rates, quantiles, worst runs, plots, summary.md."""
    from .campaign.spec import CampaignError
    from .campaign.summary import summarize as run_summary

    try:
        summ = run_summary(directory, plots=not no_plots)
    except CampaignError as exc:
        _fail(str(exc))
        return
    click.echo(summ.markdown)
    click.echo(f"wrote {Path(directory) / 'summary.md'} and {len(summ.plots)} plot files")


@main.command()
@click.argument("directory", type=click.Path(file_okay=False))
@click.argument("run_id", type=click.IntRange(min=0))
@click.option("--variant", "variants", multiple=True, help="Variant(s) to re-run (default: all).")
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False),
    default=None,
    help="Directory for the result files (default DIRECTORY/reruns).",
)
def rerun(directory: str, run_id: int, variants: tuple[str, ...], out: str | None) -> None:
    """Re-run RUN_ID of the campaign in DIRECTORY from its stored spec and draws; write its results."""
    from .campaign.runner import rerun as run_again
    from .campaign.spec import CampaignError

    try:
        done = run_again(directory, run_id, variants or None, dest=out)
    except (CampaignError, FileNotFoundError) as exc:
        _fail(str(exc))
        return
    for r in done:
        rec = r.record
        msg = f"run {run_id} {r.variant}: {rec['status']}, success_max_z1 = {rec['success_max_z1']:.4g}"
        if r.stored is None:
            msg += " (not in the store yet)"
        elif r.mismatches():
            msg += f"; differs from the stored run in {', '.join(r.mismatches())}"
        else:
            msg += "; matches the stored metrics"
        click.echo(msg)
        if rec.get("failure_message"):
            click.echo(f"  {rec['failure_message'][:300]}")
        if r.files:
            click.echo(f"  wrote {', '.join(str(f) for f in r.files)}")


if __name__ == "__main__":  # pragma: no cover
    main()
